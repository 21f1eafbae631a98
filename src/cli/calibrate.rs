//! `tendon calibrate`: measures every spool's zero offset and radius on the bus and saves
//! `calib/<hand>.ron` after each tendon, with a progress bar; `--plot` draws the result.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tendon::calib::procedure::{calibrate, CalibrateOptions, Progress};
use tendon::calib::{CalibStatus, MeasuredOver, SaveOptions};
use tendon::dynamixel::ClientConfig;
use tendon::hand::Hand;

use super::BusOptions;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Hand description (RON).
    #[arg(long)]
    pub hand: PathBuf,
    #[command(flatten)]
    pub bus: BusOptions,
    /// Calibrate only these tendons (repeat); default: all.
    #[arg(long = "tendon")]
    pub tendons: Vec<String>,
    /// Calibration file to update; default calib/<hand>.ron.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write each tendon's points against its fit as SVG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Replace a calibration file that does not load (kept as .ron.corrupt).
    #[arg(long)]
    pub overwrite_corrupt: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let hand = Hand::load(&args.hand).with_context(|| format!("hand {}", args.hand.display()))?;
    args.bus.check()?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("calib").join(format!("{}.ron", hand.name)));
    let mut client = super::connect::open_client(
        &args.bus,
        ClientConfig { margin_us: 50_000, ..ClientConfig::default() },
    )?;
    let options = CalibrateOptions {
        tendons: args.tendons.clone(),
        out: Some(out.clone()),
        save: SaveOptions { overwrite_corrupt: args.overwrite_corrupt },
        measured_over: if tendon::bus::serial::is_pseudo_terminal(&args.bus.port) {
            MeasuredOver::PseudoTerminal
        } else {
            MeasuredOver::SerialDevice
        },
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
    };
    let run = calibrate(&mut client, &hand, &options, &mut on_progress)?;
    bar.finish_and_clear();
    for t in &run.tendons {
        let c = &t.calib;
        match (c.measured(), &c.status) {
            (Some(m), _) => println!(
                "{} (ID {}): zero offset {} ticks, radius {:.3} mm, winding {}, residual {:.4} mm rms, {} points{}",
                c.tendon,
                c.servo_id,
                m.zero_offset_ticks,
                m.radius_mm,
                i8::from(m.direction),
                c.residual_mm_rms.unwrap_or(f64::NAN),
                c.point_count,
                if t.redrives > 0 { format!(", {} re-drive(s)", t.redrives) } else { String::new() }
            ),
            (None, CalibStatus::Failed { reason }) => println!("{} (ID {}): FAILED: {reason}", c.tendon, c.servo_id),
            (None, CalibStatus::Ok) => println!("{} (ID {}): no measurement", c.tendon, c.servo_id),
        }
    }
    println!("saved {}", out.display());
    if let Some(plot) = &args.plot {
        let file = tendon::calib::file::load(&out)?;
        std::fs::write(plot, tendon::calib::svg::plot_svg(&file))
            .with_context(|| format!("writing {}", plot.display()))?;
        println!("plot {}", plot.display());
    }
    Ok(if run.failed().next().is_some() { ExitCode::from(1) } else { ExitCode::SUCCESS })
}

#[cfg(test)]
mod tests {
    use super::super::{Cli, Command};
    use clap::Parser;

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
