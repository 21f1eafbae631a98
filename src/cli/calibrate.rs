//! `tendon calibrate`: measures every spool's zero offset and radius on the bus and saves
//! `calib/<hand>.ron` after each tendon, with a progress bar; `--plot` draws the result.
//! However it ends (done, a failure, a signal, a lost port) the servos are turned off and
//! read back, and it says what was saved.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tendon::calib::procedure::{
    calibrate, CalibrateOptions, CalibrationRun, Progress, RunStop, TendonReport,
};
use tendon::calib::select::{self, Selection};
use tendon::calib::{CalibError, CalibStatus, Recorded, SaveOptions};
use tendon::dynamixel::ClientConfig;

use super::common::{FirmwareConfigArg, HandOnBusArgs};
use super::exit;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub on: HandOnBusArgs,
    /// Calibrate only these tendons (repeat); default: all.
    #[arg(long = "tendon")]
    pub tendons: Vec<String>,
    /// Calibration file to update; default calib/<hand>.ron.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write each tendon's points against its fit as SVG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub firmware: FirmwareConfigArg,
    /// Replace a calibration file that does not load (kept as .ron.corrupt).
    #[arg(long)]
    pub overwrite_corrupt: bool,
    /// Quick re-zero: the taut search only, keeping the radii of the calibration file and
    /// moving its zero offsets (after tendons crept or were re-tensioned).
    #[arg(long)]
    pub quick: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let hand = args.on.load()?;
    let out = args.out.clone().unwrap_or_else(|| select::default_path(&hand));
    let stop = tendon::control::interrupt::install();
    // The spools are about to be measured: only the firmware config says what models they are.
    let expected = args.firmware.bus_expectation(&hand, &Selection::nominal(&hand))?;
    let mut client = super::connect::open_client(
        &args.on.bus,
        ClientConfig { margin_us: 50_000, ..ClientConfig::default() },
    )?;
    tendon::control::bring_up::check_bus(&mut client, &expected)?;
    let options = CalibrateOptions {
        tendons: args.tendons.clone(),
        out: Some(out.clone()),
        save: SaveOptions { overwrite_corrupt: args.overwrite_corrupt, ..SaveOptions::default() },
        measured_over: select::measured_over(&args.on.bus.port),
        stop: Some(stop),
        quick: args.quick,
        ..CalibrateOptions::default()
    };
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}% {elapsed_precise} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut on_progress = |p: &Progress| {
        bar.set_position((p.fraction * 1000.0).round() as u64);
        bar.set_message(format!("{} ({}/{}): {}", p.tendon, p.index + 1, p.count, p.stage));
        if let Some(report) = &p.finished {
            // Each tendon as it is saved, so that a stopped run has said what it kept.
            bar.suspend(|| println!("{}", tendon_line(report)));
        }
    };
    let outcome = calibrate(&mut client, &hand, &options, &mut on_progress);
    bar.finish_and_clear();
    let (run, stopped) = match outcome {
        Ok(run) => (run, None),
        Err(CalibError::Stopped { stop, run }) => (*run, Some(stop)),
        Err(CalibError::Interrupted) => {
            let cause = tendon::control::interrupt::requested()
                .unwrap_or(tendon::control::interrupt::StopCause::Signal(libc::SIGINT));
            eprintln!("stopped by {cause} before any servo was driven");
            return Ok(ExitCode::from(cause.exit_code()));
        }
        Err(e) => return Err(e.into()),
    };
    for r in &run.released {
        let left = if r.still_pulling { "; it still pulls: free it by hand, power off" } else { "" };
        println!(
            "released {}: paid out {:.0} mm of string that held the hand off its rest pose{left}",
            r.tendon, r.paid_out_mm
        );
    }
    for t in &run.tendons {
        let agreed = t
            .calib
            .model_check
            .iter()
            .flat_map(|c| &c.flags)
            .filter(|f| f.contains(tendon::calib::check::AGREED_ACROSS_TENDONS));
        for f in agreed {
            println!("{}: FLAGGED, across tendons: {f}", t.calib.tendon);
        }
    }
    println!("{}", saved_line(&run, &out));
    if let Some(stop) = &stopped {
        eprintln!("error: calibration {stop}");
        eprintln!(
            "note: the hand may be left off its rest pose; the next `tendon calibrate` first pays out the string that holds it there"
        );
    }
    let safe = &run.safe;
    if safe.verified() {
        println!("{safe}");
    } else {
        eprintln!("{safe}");
    }
    let mut code = match (&stopped, safe.verified()) {
        (_, false) => exit::NOT_SAFE,
        (Some(RunStop::Interrupted(cause)), true) => cause.exit_code(),
        (Some(_), true) => exit::FAULT_SAFE,
        (None, true) if run.failed().next().is_some() => exit::FAULT_SAFE,
        (None, true) => 0,
    };
    if let Some(plot) = &args.plot {
        match write_plot(&out, plot) {
            Ok(()) => println!("plot {}", plot.display()),
            Err(e) => {
                eprintln!("error: {}", super::error_chain(&e));
                if code == 0 {
                    code = 1;
                }
            }
        }
    }
    Ok(ExitCode::from(code))
}

fn write_plot(out: &Path, plot: &Path) -> anyhow::Result<()> {
    let file = tendon::calib::file::load(out)?;
    std::fs::write(plot, tendon::calib::svg::plot_svg(&file))
        .with_context(|| format!("writing {}", plot.display()))
}

/// One tendon's outcome as saved.
fn tendon_line(t: &TendonReport) -> String {
    let c = &t.calib;
    match (c.measured(), &c.status) {
        (Some(m), _) => {
            let mut line = format!(
                "{} (ID {}): zero offset {} ticks, radius {:.3} mm, winding {}, residual {:.4} mm rms, {} points{}",
                c.tendon,
                c.servo_id,
                m.zero_offset_ticks,
                m.radius_mm,
                i8::from(m.direction),
                c.residual_mm_rms.unwrap_or(f64::NAN),
                c.point_count,
                if t.redrives > 0 { format!(", {} re-drive(s)", t.redrives) } else { String::new() }
            );
            if let Some(shift) = t.rezero_shift_ticks {
                line.push_str(&format!(
                    ", re-zeroed: moved {shift:+} ticks ({:+.2} mm of string{}), radius kept",
                    f64::from(shift) * m.radius_mm * tendon::spool::RAD_PER_TICK,
                    if shift > 0 { " of slack gained" } else { "" }
                ));
            }
            if let Some(check) = &c.model_check {
                line.push_str(&format!(
                    ", miss at the reference pose {:+.3} mm",
                    check.reference_residual_mm
                ));
                for f in &check.flags {
                    line.push_str(&format!("\n  FLAGGED: {f}; kept in use, `tendon move` warns"));
                }
                for n in &check.notes {
                    line.push_str(&format!("\n  note: {n}"));
                }
            }
            line
        }
        (None, CalibStatus::Failed { reason }) => match &t.recorded {
            Some(Recorded::KeptEarlier { measured_at }) => format!(
                "{} (ID {}): FAILED: {reason}; its earlier measurement{} is kept and stays in use",
                c.tendon,
                c.servo_id,
                measured_at.as_ref().map(|d| format!(" (of {d})")).unwrap_or_default()
            ),
            _ => format!("{} (ID {}): FAILED: {reason}", c.tendon, c.servo_id),
        },
        (None, CalibStatus::Ok) => format!("{} (ID {}): no measurement", c.tendon, c.servo_id),
    }
}

/// "saved 3 of 5 tendons to calib/x.ron; not measured: ..."
fn saved_line(run: &CalibrationRun, out: &Path) -> String {
    let total = run.tendons.len() + run.unfinished.len();
    let mut line = format!("saved {} of {total} tendons to {}", run.measured().count(), out.display());
    let mut missing: Vec<String> = run
        .failed()
        .map(|t| match &t.recorded {
            Some(Recorded::KeptEarlier { .. }) => {
                format!("{} (failed; earlier measurement kept)", t.calib.tendon)
            }
            _ => format!("{} (failed)", t.calib.tendon),
        })
        .collect();
    missing.extend(run.unfinished.iter().map(|name| format!("{name} (not reached)")));
    if !missing.is_empty() {
        line.push_str(&format!("; not measured: {}", missing.join(", ")));
    }
    line
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;

    #[test]
    fn calibrate_parses() {
        let cli = Cli::try_parse_from([
            "tendon",
            "calibrate",
            "--hand",
            "hands/test-finger.ron",
            "--port",
            "/dev/ttyUSB0",
            "--tendon",
            "fdp",
            "--tendon",
            "edc",
            "--plot",
            "calib.svg",
        ])
        .unwrap();
        let Command::Calibrate(args) = cli.command else { panic!() };
        assert_eq!(args.tendons, vec!["fdp", "edc"]);
        assert_eq!(args.plot.unwrap().to_str(), Some("calib.svg"));
        assert!(args.out.is_none());
        assert!(Cli::try_parse_from(["tendon", "calibrate", "--port", "p"]).is_err(), "--hand is required");
    }
}
