//! The per-cycle CSV log (`--log FILE`): one row per control cycle with the time, the
//! joint targets, the commanded and measured ticks, the present currents, the estimated
//! joints and the tensions, under a header that names every column with its unit.
//!
//! Generic over [`std::io::Write`]. A row is checked whole before anything is written, so
//! a bad row leaves the log as it was. A value that is missing (a servo that did not
//! answer) is an empty field.

use std::fmt::Write as _;
use std::io;

use crate::control::ControlError;

/// The names behind the columns: joints, servos, tendons.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogColumns {
    /// The joints' names, in the order of the joint columns.
    pub joints: Vec<String>,
    /// The servos' IDs, in the order of the tick and current columns.
    pub servo_ids: Vec<u8>,
    /// The tendons' names, in the order of the tension columns.
    pub tendons: Vec<String>,
}

/// One cycle as the loop's observer sees it and the log records it (borrowed from the
/// loop's buffers).
#[derive(Debug, Clone, Copy)]
pub struct CycleView<'a> {
    /// Since the start of the run (transport clock).
    pub time_s: f64,
    /// Trajectory time (stops while frozen).
    pub trajectory_s: f64,
    /// Joint targets after the limits (the last ones sent).
    pub target_rad: &'a [f64],
    /// One per servo (tendon order).
    pub commanded_ticks: &'a [i32],
    /// Present positions read this cycle (ticks), one per servo; `None`: no reading.
    pub measured_ticks: &'a [Option<i32>],
    /// Present currents read this cycle (mA), one per servo; `None`: no reading.
    pub current_ma: &'a [Option<f64>],
    /// Joint estimate from the spools (rad), one per joint.
    pub estimated_rad: &'a [f64],
    /// From the present currents (N), one per tendon.
    pub tension_n: &'a [f64],
    /// Whether goals were sent this cycle.
    pub sent: bool,
}

/// Writes the header on creation, then one row per [`CycleLog::write`].
#[derive(Debug)]
pub struct CycleLog<W: io::Write> {
    out: W,
    columns: LogColumns,
    row: String,
    rows: u64,
}

fn check_name(name: &str) -> Result<(), ControlError> {
    if name.is_empty() || name.contains([',', '"', '\n', '\r']) {
        Err(ControlError::BadColumnName { name: name.to_owned() })
    } else {
        Ok(())
    }
}

fn check_len(what: &'static str, expected: usize, actual: usize) -> Result<(), ControlError> {
    if expected == actual {
        Ok(())
    } else {
        Err(ControlError::LengthMismatch { what, expected, actual })
    }
}

fn push_f64(row: &mut String, v: f64) {
    row.push(',');
    if v.is_finite() {
        let _ = write!(row, "{v}");
    }
}

/// One column per name, `prefix`, the name and `suffix` (the unit).
fn push_columns<N: std::fmt::Display>(header: &mut String, prefix: &str, names: &[N], suffix: &str) {
    for name in names {
        let _ = write!(header, ",{prefix}{name}{suffix}");
    }
}

impl<W: io::Write> CycleLog<W> {
    /// Starts a log: checks the names and writes the header.
    pub fn new(mut out: W, columns: LogColumns) -> Result<Self, ControlError> {
        for name in columns.joints.iter().chain(&columns.tendons) {
            check_name(name)?;
        }
        let mut header = String::from("time_s");
        let (joints, ids, tendons) = (&columns.joints, &columns.servo_ids, &columns.tendons);
        push_columns(&mut header, "target_", joints, "_rad");
        push_columns(&mut header, "commanded_ticks_", ids, "");
        push_columns(&mut header, "measured_ticks_", ids, "");
        push_columns(&mut header, "current_", ids, "_ma");
        push_columns(&mut header, "estimated_", joints, "_rad");
        push_columns(&mut header, "tension_", tendons, "_n");
        header.push('\n');
        out.write_all(header.as_bytes())?;
        Ok(Self { out, columns, row: String::new(), rows: 0 })
    }

    /// Appends one cycle. Lengths must match the columns; on error nothing is written.
    pub fn write(&mut self, r: &CycleView<'_>) -> Result<(), ControlError> {
        let (joints, servos, tendons) =
            (self.columns.joints.len(), self.columns.servo_ids.len(), self.columns.tendons.len());
        check_len("logged joint targets", joints, r.target_rad.len())?;
        check_len("logged commanded ticks", servos, r.commanded_ticks.len())?;
        check_len("logged measured ticks", servos, r.measured_ticks.len())?;
        check_len("logged currents", servos, r.current_ma.len())?;
        check_len("logged estimated joints", joints, r.estimated_rad.len())?;
        check_len("logged tensions", tendons, r.tension_n.len())?;
        if !r.time_s.is_finite() {
            return Err(ControlError::NotFinite { what: "log time", name: "time_s".into(), value: r.time_s });
        }

        let row = &mut self.row;
        row.clear();
        let _ = write!(row, "{}", r.time_s);
        for &v in r.target_rad {
            push_f64(row, v);
        }
        for t in r.commanded_ticks {
            let _ = write!(row, ",{t}");
        }
        for t in r.measured_ticks {
            row.push(',');
            if let Some(t) = t {
                let _ = write!(row, "{t}");
            }
        }
        for c in r.current_ma {
            match c {
                Some(c) => push_f64(row, *c),
                None => row.push(','),
            }
        }
        for &v in r.estimated_rad.iter().chain(r.tension_n) {
            push_f64(row, v);
        }
        row.push('\n');
        self.out.write_all(row.as_bytes())?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written so far (the header not counted).
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes the writer.
    pub fn flush(&mut self) -> Result<(), ControlError> {
        Ok(self.out.flush()?)
    }

    /// The writer, with everything written so far.
    pub fn into_inner(self) -> W {
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn columns() -> LogColumns {
        LogColumns {
            joints: vec!["mcp".into(), "pip".into()],
            servo_ids: vec![1, 2],
            tendons: vec!["fdp".into(), "edc".into()],
        }
    }

    fn record<'a>(measured: &'a [Option<i32>], current: &'a [Option<f64>]) -> CycleView<'a> {
        CycleView {
            time_s: 0.01,
            trajectory_s: 0.01,
            sent: true,
            target_rad: &[0.5, 1.25],
            commanded_ticks: &[2048, -300],
            measured_ticks: measured,
            current_ma: current,
            estimated_rad: &[0.49, 1.2],
            tension_n: &[2.5, 0.0],
        }
    }

    #[test]
    fn the_header_names_every_column_with_its_unit() {
        let log = CycleLog::new(Vec::new(), columns()).unwrap();
        let text = String::from_utf8(log.into_inner()).unwrap();
        assert_eq!(
            text,
            "time_s,target_mcp_rad,target_pip_rad,commanded_ticks_1,commanded_ticks_2,\
             measured_ticks_1,measured_ticks_2,current_1_ma,current_2_ma,\
             estimated_mcp_rad,estimated_pip_rad,tension_fdp_n,tension_edc_n\n"
        );
    }

    #[test]
    fn rows_read_back_as_the_values_written_with_gaps_where_a_servo_was_silent() {
        let mut log = CycleLog::new(Vec::new(), columns()).unwrap();
        log.write(&record(&[Some(2040), None], &[Some(112.5), None])).unwrap();
        log.write(&CycleView { time_s: 0.02, ..record(&[Some(2041), Some(-299)], &[Some(-3.0), Some(8.0)]) })
            .unwrap();
        assert_eq!(log.rows(), 2);
        let text = String::from_utf8(log.into_inner()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        let width = lines[0].split(',').count();
        assert_eq!(lines[1], "0.01,0.5,1.25,2048,-300,2040,,112.5,,0.49,1.2,2.5,0");
        let second: Vec<f64> = lines[2].split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(second.len(), width);
        assert_eq!(second[0], 0.02);
        assert_eq!(second[6], -299.0);
        assert_eq!(second[7], -3.0);
    }

    #[test]
    fn a_row_of_the_wrong_shape_is_refused_and_nothing_is_written() {
        let mut log = CycleLog::new(Vec::new(), columns()).unwrap();
        let before = log.out.len();
        let bad = record(&[Some(1)], &[None, None]);
        let err = log.write(&bad).unwrap_err();
        assert!(matches!(
            err,
            ControlError::LengthMismatch { what: "logged measured ticks", expected: 2, actual: 1 }
        ));
        let nan_time = CycleView { time_s: f64::NAN, ..record(&[None, None], &[None, None]) };
        assert!(log.write(&nan_time).is_err());
        assert_eq!(log.out.len(), before);
        assert_eq!(log.rows(), 0);
    }

    #[test]
    fn names_that_would_break_the_csv_are_refused() {
        for bad in ["a,b", "say \"x\"", "two\nlines", ""] {
            let mut c = columns();
            c.tendons[0] = bad.into();
            let err = CycleLog::new(Vec::new(), c).unwrap_err();
            assert!(matches!(err, ControlError::BadColumnName { .. }), "{bad:?}: {err}");
        }
    }

    #[derive(Debug)]
    struct Broken;

    impl io::Write for Broken {
        fn write(&mut self, _: &[u8]) -> io::Result<usize> {
            Err(io::Error::other("disk full"))
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_failing_writer_is_an_error_not_a_panic() {
        let err = CycleLog::new(Broken, columns()).unwrap_err();
        assert!(
            matches!(&err, ControlError::Io(e) if e.kind() == io::ErrorKind::Other && e.to_string() == "disk full"),
            "{err}"
        );
    }
}
