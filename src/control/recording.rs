//! A session's joint commands, recorded and read back: CSV rows of a time (s, from the
//! first row) and every joint's target (deg, the hand file's joint names as the header),
//! written by a front end that commands the hand live (the console) and played by
//! `tendon move --replay FILE` through [`crate::control::run::Controller::plan_replay`].
//!
//! Scope: the file format, once: [`Recorder`] writes it, [`parse_recording`] and
//! [`load_recording`] read it, checked against the hand (header, finite values, times
//! increasing) before anything moves.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::control::ControlError;
use crate::hand::Hand;

/// The first column's name.
pub const TIME_COLUMN: &str = "t_s";
/// Rows closer in time than this are one (s).
pub const MIN_STEP_S: f64 = 1e-4;

/// One row: time from the first row (s) and the joint targets (rad).
pub type Row = (f64, Vec<f64>);

/// A recording being written.
#[derive(Debug)]
pub struct Recorder {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    first_t_s: Option<f64>,
    last_t_s: f64,
}

fn write_error(path: &Path) -> impl FnOnce(std::io::Error) -> ControlError + '_ {
    move |source| ControlError::WriteFile { path: path.display().to_string(), source }
}

fn header(hand: &Hand) -> Vec<String> {
    std::iter::once(TIME_COLUMN.to_owned())
        .chain(hand.joints.iter().map(|j| format!("{}_deg", j.name)))
        .collect()
}

impl Recorder {
    /// A new file `out_dir/<prefix>-<unix time in ms>.csv`, its header written.
    pub fn create(out_dir: &Path, prefix: &str, hand: &Hand) -> Result<Recorder, ControlError> {
        std::fs::create_dir_all(out_dir).map_err(write_error(out_dir))?;
        let stamp =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis());
        let path = out_dir.join(format!("{prefix}-{stamp}.csv"));
        let file = std::fs::File::create(&path).map_err(write_error(&path))?;
        let mut file = std::io::BufWriter::new(file);
        writeln!(file, "{}", header(hand).join(",")).map_err(write_error(&path))?;
        Ok(Recorder { path, file, first_t_s: None, last_t_s: f64::NEG_INFINITY })
    }

    /// Where it writes.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// One row at `t_s` (any clock; the file counts from the first row) of the joint
    /// targets (rad, written in deg). A row within [`MIN_STEP_S`] of the last is dropped.
    pub fn row(&mut self, t_s: f64, target_rad: &[f64]) -> Result<(), ControlError> {
        if t_s < self.last_t_s + MIN_STEP_S {
            return Ok(());
        }
        self.last_t_s = t_s;
        let t0 = *self.first_t_s.get_or_insert(t_s);
        let mut line = format!("{:.4}", t_s - t0);
        for q in target_rad {
            line.push_str(&format!(",{:.4}", q.to_degrees()));
        }
        writeln!(self.file, "{line}").map_err(write_error(&self.path))
    }

    /// Flushes and closes the file; returns its path.
    pub fn finish(mut self) -> Result<PathBuf, ControlError> {
        self.file.flush().map_err(write_error(&self.path))?;
        Ok(self.path)
    }
}

/// The rows of the recording at `path`, checked against `hand`.
pub fn load_recording(hand: &Hand, path: &Path) -> Result<Vec<Row>, ControlError> {
    let text = std::fs::read_to_string(path)
        .map_err(|source| ControlError::ReadFile { path: path.display().to_string(), source })?;
    parse_recording(hand, &text, &path.display().to_string())
}

/// The rows of a recording (time in s, joints in rad), checked against `hand`: the header
/// names every joint of the hand in order, every value is finite, times increase.
pub fn parse_recording(hand: &Hand, text: &str, origin: &str) -> Result<Vec<Row>, ControlError> {
    let bad =
        |line: usize, message: String| ControlError::Recording { path: origin.to_owned(), line, message };
    let mut lines = text.lines().enumerate();
    let (_, first) = lines.next().ok_or_else(|| bad(1, "empty recording".into()))?;
    let expected = header(hand);
    let columns: Vec<&str> = first.split(',').map(str::trim).collect();
    if columns != expected {
        return Err(bad(
            1,
            format!("header is `{first}`; hand `{}` needs `{}`", hand.name, expected.join(",")),
        ));
    }
    let mut rows = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let values: Result<Vec<f64>, _> = line.split(',').map(|v| v.trim().parse::<f64>()).collect();
        let values = values.map_err(|e| bad(i + 1, format!("{e} in `{line}`")))?;
        if values.len() != expected.len() || values.iter().any(|v| !v.is_finite()) {
            return Err(bad(i + 1, format!("{} finite values expected, got `{line}`", expected.len())));
        }
        if values[0] <= last_t {
            return Err(bad(i + 1, format!("time {} s does not increase", values[0])));
        }
        last_t = values[0];
        rows.push((values[0], values[1..].iter().map(|d| d.to_radians()).collect()));
    }
    if rows.is_empty() {
        return Err(bad(2, "no rows".into()));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_reads_back_as_written_and_a_broken_one_is_refused_at_its_line() {
        let hand = Hand::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/test-finger.ron")).unwrap();
        let dir = std::env::temp_dir().join(format!("tendon-recording-{}", std::process::id()));
        let mut r = Recorder::create(&dir, "test", &hand).unwrap();
        let rest = hand.rest_pose();
        let mut bent = rest.clone();
        bent[1] += 0.3;
        r.row(10.0, &rest).unwrap();
        r.row(10.00001, &bent).unwrap();
        r.row(10.5, &bent).unwrap();
        let path = r.finish().unwrap();
        let rows = load_recording(&hand, &path).unwrap();
        assert_eq!(rows.len(), 2, "the row within MIN_STEP_S is dropped");
        assert_eq!(rows[0].0, 0.0);
        assert!((rows[1].0 - 0.5).abs() < 1e-9);
        assert!((rows[1].1[1] - bent[1]).abs() < 1e-4);
        let text = std::fs::read_to_string(&path).unwrap();
        let broken = text.replacen("0.5000", "0.0000", 1);
        let err = parse_recording(&hand, &broken, "x.csv").unwrap_err();
        assert!(matches!(err, ControlError::Recording { line: 3, .. }), "{err}");
        let other = text.replacen("t_s", "time", 1);
        assert!(matches!(parse_recording(&hand, &other, "x"), Err(ControlError::Recording { line: 1, .. })));
        let nan = text.replacen("0.5000", "NaN", 1);
        assert!(matches!(parse_recording(&hand, &nan, "x"), Err(ControlError::Recording { line: 3, .. })));
        std::fs::remove_dir_all(dir).unwrap();
    }
}
