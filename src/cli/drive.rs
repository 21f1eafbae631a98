//! What `move` and `type` share: the options of the control loop, the choice of spools, and
//! the one place the controller is started and run on the bus ([`drive`], through the
//! library's [`start_and_run`]), with the end of the run (the safe state, the report, the
//! exit status; [`stopped`] ends `demo`'s too).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use tendon::bus::serial::SerialTransport;
use tendon::calib::select::{self, SelectOptions, Selection};
use tendon::calib::CalibError;
use tendon::control::check::check_move_duration_s;
use tendon::control::drive::{client_config, start_and_run, Drive};
use tendon::control::fault::SafeState;
use tendon::control::log::{CycleLog, LogColumns};
use tendon::control::payload::CyclePayload;
use tendon::control::run::{Controller, CycleView, LoopOptions, RunReport, WireLimit};
use tendon::control::timing::FLAT_OUT_HZ;
use tendon::control::trajectory::Trajectory;
use tendon::control::ControlError;
use tendon::dynamixel::control_table::return_delay_code;
use tendon::dynamixel::{Client, Protocol};
use tendon::hand::Hand;
use tendon::spool::MeasuredSpool;

use super::common::FirmwareConfigArg;
use super::{exit, BusOptions};

/// Options of the control loop, shared by `tendon move` and `tendon type`.
#[derive(Debug, clap::Args)]
pub struct LoopArgs {
    /// Move duration (s), positive.
    #[arg(long, default_value_t = 1.5)]
    pub duration: f64,
    /// Loop rate (Hz), in (0, 10000] and at most the bus's wire limit (for this hand's
    /// servo count, the baud and the return delay; a rate above it is refused naming it,
    /// before the port is opened), or `max`: flat out, each cycle as soon as the last ends.
    #[arg(long, default_value = "200", value_parser = parse_rate)]
    pub rate: f64,
    /// Every cycle as CSV (time, targets, ticks, currents, estimate, tensions).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Calibration file; default `calib/<hand>.ron` when it exists (not for a serial device
    /// when it was measured over a pseudo-terminal, the simulator's). Without one, the nominal
    /// spool radii and the present positions at start as zero offsets (the hand must be at
    /// its rest pose, every tendon just taut).
    #[arg(long, conflicts_with = "no_calib")]
    pub calib: Option<PathBuf>,
    /// Ignore `calib/<hand>.ron`: nominal spools.
    #[arg(long)]
    pub no_calib: bool,
    #[command(flatten)]
    pub firmware: FirmwareConfigArg,
    /// Tendons to drive on their nominal spools where the calibration does not fit them
    /// (missing, failed, on another servo, a radius more than 25 % off nominal), with a
    /// warning; without it such a tendon is refused by name.
    #[arg(long, value_name = "TENDON", value_delimiter = ',', conflicts_with = "no_calib")]
    pub allow_uncalibrated: Vec<String>,
    /// Tension every tendon holds (N), below every tendon's tension limit. One encoder tick
    /// of a 7.5 mm spool stretches a 60 N/mm tendon by 0.7 N: a few ticks' worth keeps
    /// antagonists clear of slack.
    #[arg(long, default_value_t = 6.0)]
    pub pretension: f64,
    /// Goal Current while moving (mA), positive; a servo whose Current Limit (or its
    /// tendon's tension limit) is lower gets that, and a note says so.
    #[arg(long, default_value_t = 400.0)]
    pub goal_current: f64,
    /// Safe state on a fault or Ctrl-C: `hold` (low current) or `torque-off`.
    #[arg(long, value_enum, default_value_t = SafeStateArg::Hold)]
    pub safe_state: SafeStateArg,
    /// Bus Watchdog of every servo while the loop runs (ms, whole 20 ms units, 20..2540):
    /// a servo that hears nothing for that long stops. Default: 20 loop periods, at least
    /// 100 ms. A stall longer than it is ridden out (cleared, re-armed, resumed) up to 5
    /// times in a run.
    #[arg(long, value_parser = clap::value_parser!(u32).range(20..=2540))]
    pub watchdog_ms: Option<u32>,
    /// Return Delay Time the servos use (µs; sets reply deadlines): an even number in
    /// 0..=508, as the register takes.
    #[arg(long, default_value_t = 0)]
    pub return_delay_us: u32,
    /// Read the servos' state directly (10 bytes from Present Current a cycle, the servos'
    /// velocity included, and one servo's temperature in a Read of its own) rather than
    /// through their indirect addresses (7 bytes: current, position, temperature): for
    /// servos whose indirect addresses something else uses. Slower; every check the same.
    #[arg(long)]
    pub direct_read: bool,
}

/// `--rate`: a number of Hz (checked by [`LoopArgs::check`]), or `max`.
fn parse_rate(s: &str) -> Result<f64, String> {
    if s.eq_ignore_ascii_case("max") {
        return Ok(FLAT_OUT_HZ);
    }
    s.trim().parse().map_err(|_| format!("`{s}` is neither a rate in Hz nor `max`"))
}

/// `--safe-state`. (Plain comments on the variants: a doc comment would change `--help`.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SafeStateArg {
    // The fault policy's hold at low current.
    Hold,
    // Torque off.
    TorqueOff,
}

impl LoopArgs {
    /// Every option checked against `hand`, before the port is opened.
    pub fn check(&self, hand: &Hand) -> anyhow::Result<()> {
        if self.rate != FLAT_OUT_HZ {
            tendon::control::check::check_rate_hz(self.rate)?;
        }
        self.options().check(hand)?;
        check_move_duration_s(self.duration).context("--duration")?;
        return_delay_code(self.return_delay_us).context("--return-delay-us")?;
        Ok(())
    }

    /// The rate against the wire limit of `bus` for `hand` (the hand file gives the servo
    /// count), before the port is opened.
    pub fn check_on_bus(&self, hand: &Hand, bus: &BusOptions) -> anyhow::Result<()> {
        let protocol = Protocol::from_number(bus.protocol)
            .with_context(|| format!("protocol {} does not exist (1 or 2)", bus.protocol))?;
        let o = self.options();
        let payload = CyclePayload::fewest(protocol, o.indirect_read, o.temperature_sweep);
        WireLimit::of(hand.tendon_count(), bus.baud, self.return_delay_us, payload)
            .check(self.rate)
            .context("--rate (`--rate max` runs flat out, at the wire limit)")
    }

    /// The loop's options as the flags set them.
    pub fn options(&self) -> LoopOptions {
        let at_rate = LoopOptions::at_rate(self.rate);
        let mut o = LoopOptions {
            pretension_n: self.pretension,
            goal_current_ma: self.goal_current,
            watchdog_ms: self.watchdog_ms.unwrap_or(at_rate.watchdog_ms),
            indirect_read: !self.direct_read,
            ..at_rate
        };
        if self.safe_state == SafeStateArg::TorqueOff {
            o.policy.safe_state = SafeState::TorqueOff;
        }
        o
    }

    /// The spools to drive, per tendon, for a bus on `port`: the calibration the library
    /// chooses ([`select::source`]) checked against the hand ([`select::for_hand`]), each
    /// refused tendon named with what to do, or none; says on stderr which.
    pub fn spools(&self, hand: &Hand, port: &str) -> anyhow::Result<Selection> {
        let Some(source) = select::source(hand, self.calib.as_deref(), self.no_calib) else {
            eprintln!(
                "calibration: none (nominal spool radii; present positions at start as zero offsets: the hand must be at its rest pose)"
            );
            return Ok(Selection::nominal(hand));
        };
        let path = source.path();
        eprintln!("calibration: {}", path.display());
        let file = tendon::calib::file::load(path).with_context(|| format!("loading {}", path.display()))?;
        let options = SelectOptions::for_run(port, &source, self.allow_uncalibrated.clone());
        let selection = select::for_hand(&file, path, hand, &options).map_err(|e| with_remedy(e, port))?;
        for w in selection.warnings(path) {
            eprintln!("warning: {w}");
        }
        Ok(selection)
    }
}

/// A refused calibration with the flags that get past it.
fn with_remedy(e: CalibError, port: &str) -> anyhow::Error {
    match &e {
        CalibError::OtherRig { .. } => anyhow::anyhow!(
            "{e}. Calibrate this rig (`tendon calibrate --hand FILE --port {port}`), or pass --calib FILE to use it anyway, or --no-calib"
        ),
        CalibError::NotForHand { refused, .. } => anyhow::anyhow!(
            "{e}\ncalibrate them again (`tendon calibrate --hand FILE --port {port} --tendon NAME`), or pass \
             --allow-uncalibrated {} to drive them on their nominal spools",
            select::names(refused)
        ),
        _ => e.into(),
    }
}

/// The controller as `move` and `type` run it: on the serial port, lent to it.
pub type LoopController<'h, 'c> = Controller<'h, &'c mut Client<SerialTransport>>;

/// Drives `hand` over `bus` through one trajectory (its options checked already,
/// [`LoopArgs::check`] and [`LoopArgs::check_on_bus`]): the spools, the log, the stop flag,
/// the port; then the library's start and run ([`start_and_run`], what the loop benchmark
/// runs too), `plan` making the trajectory from the started controller; then the end
/// ([`finish_run`]), `done` judging a run that ended. The one place `move` and `type` start
/// and run the controller.
pub fn drive(
    hand: &Hand,
    bus: &BusOptions,
    loop_args: &LoopArgs,
    plan: impl FnOnce(&LoopController<'_, '_>) -> Result<Trajectory, ControlError>,
    done: impl FnOnce(&RunReport, &Trajectory, &Selection) -> ExitCode,
) -> anyhow::Result<ExitCode> {
    let spools = loop_args.spools(hand, &bus.port)?;
    let measured = &spools.measured;
    let expected = loop_args.firmware.bus_expectation(hand, &spools)?;
    let mut log = log_observer(hand, loop_args.log.as_ref())?;
    let stop = tendon::control::interrupt::install();
    let mut client = open(bus, loop_args.return_delay_us)?;
    let plan = |controller: &LoopController<'_, '_>| {
        print_caps(controller);
        plan(controller)
    };
    let mut observer = |v: &CycleView<'_>| match log.as_mut() {
        Some(l) => l.write(v),
        None => Ok(()),
    };
    let options = loop_args.options();
    let started =
        start_and_run(&mut client, hand, Some(&expected), measured, options, Some(stop), plan, &mut observer);
    let Drive { mut controller, outcome } = match started {
        Ok(d) => d,
        Err(e) => return stopped(hand, measured, e),
    };
    // A "reached" from a model the calibration found not to fit says so again.
    let done = |report: &RunReport, trajectory: &Trajectory| {
        let code = done(report, trajectory, &spools);
        for f in &spools.model_flagged {
            eprintln!("warning: {f}");
        }
        code
    };
    finish_run(hand, measured, &mut controller, log.as_mut(), outcome, done)
}

/// Says which servos' Goal Current the set-up capped below `--goal-current`.
fn print_caps(controller: &LoopController<'_, '_>) {
    for cap in controller.goal_current_caps() {
        eprintln!("note: {cap}");
    }
}

/// Opens the bus for the loop.
fn open(bus: &BusOptions, return_delay_us: u32) -> anyhow::Result<Client<SerialTransport>> {
    super::connect::open_client(bus, client_config(return_delay_us))
}

/// The CSV log as a cycle observer.
fn log_observer(
    hand: &Hand,
    path: Option<&PathBuf>,
) -> anyhow::Result<Option<CycleLog<std::io::BufWriter<std::fs::File>>>> {
    let Some(path) = path else { return Ok(None) };
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let columns = LogColumns {
        joints: hand.joints.iter().map(|j| j.name.clone()).collect(),
        servo_ids: hand.tendons.iter().map(|t| t.spool.servo_id).collect(),
        tendons: hand.tendons.iter().map(|t| t.name.clone()).collect(),
    };
    Ok(Some(CycleLog::new(std::io::BufWriter::new(file), columns)?))
}

/// The end of a command that ran the loop: on success `done` says how it went (reached or
/// not), then the hand goes to its safe state and is read back; an error carries its own
/// safe state. Notices, the safe state and the exit status are printed here.
fn finish_run<W: std::io::Write>(
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    controller: &mut LoopController<'_, '_>,
    log: Option<&mut CycleLog<W>>,
    outcome: Result<(RunReport, Trajectory), ControlError>,
    done: impl FnOnce(&RunReport, &Trajectory) -> ExitCode,
) -> anyhow::Result<ExitCode> {
    let flushed = log.map_or(Ok(()), |l| l.flush());
    match outcome {
        Ok((report, trajectory)) => {
            // Safe first: printing can panic too (a closed stdout), and nothing is left
            // for it to skip then.
            let safe = controller.finish();
            print_report(hand, &report);
            let code = done(&report, &trajectory);
            if let Err(e) = &flushed {
                eprintln!("error: {e}");
            }
            if !safe.verified() {
                eprintln!("{safe}");
                return Ok(ExitCode::from(exit::NOT_SAFE));
            }
            println!("{safe}");
            Ok(if flushed.is_err() { non_zero(code) } else { code })
        }
        Err(e) => {
            if let Err(e) = &flushed {
                eprintln!("error: {e}");
            }
            for n in controller.take_notices() {
                eprintln!("note: {n}");
            }
            stopped(hand, measured, e)
        }
    }
}

/// `code` if it is a failure already, else the generic one.
fn non_zero(code: ExitCode) -> ExitCode {
    if code == ExitCode::SUCCESS {
        ExitCode::FAILURE
    } else {
        code
    }
}

/// Prints an error that ended a command that drives the hand, with what its safe state
/// read back and the library's hints, and returns its exit status.
pub fn stopped(hand: &Hand, measured: &[Option<MeasuredSpool>], e: ControlError) -> anyhow::Result<ExitCode> {
    let Some(safe) = e.safe_report() else {
        // Nothing was written to a servo: an ordinary error.
        return Err(e.into());
    };
    let verified = safe.verified();
    eprintln!("error: {e}");
    for hint in tendon::control::hint::hints(hand, measured, &e) {
        eprintln!("hint: {hint}");
    }
    Ok(ExitCode::from(match (&e, verified) {
        (_, false) => exit::NOT_SAFE,
        (ControlError::Interrupted { cause, .. }, true) => cause.exit_code(),
        (_, true) => exit::FAULT_SAFE,
    }))
}

/// A finished run: its notices, the estimated pose and the loop timing.
fn print_report(hand: &Hand, r: &RunReport) {
    for n in &r.notices {
        println!("note: {n}");
    }
    println!("estimated pose (deg):");
    for (j, q) in hand.joints.iter().zip(&r.estimated_rad) {
        println!("  {:<20} {:8.2}", j.name, q.to_degrees());
    }
    println!("{}", r.timing);
}

#[cfg(test)]
mod tests {
    use serialport::SerialPort;
    use tendon::calib::MeasuredOver;

    use super::*;
    use crate::cli::test_support::{parse_move_fist as parse, shipped_hand};

    #[test]
    fn the_calibration_defaults_to_the_hands_file_in_calib() {
        let hand = shipped_hand("test-finger");
        let args = |extra: &[&str]| parse(extra).unwrap().loop_args;
        let (_master, pty) = serialport::TTYPort::pair().unwrap();
        let pty = pty.name().unwrap();
        assert_eq!(select::measured_over(&pty), MeasuredOver::PseudoTerminal);
        assert!(args(&[]).spools(&hand, &pty).unwrap().measured.iter().all(Option::is_some));
        assert!(args(&["--no-calib"]).spools(&hand, &pty).unwrap().measured.iter().all(Option::is_none));
        // Measured on the simulator: not taken by default for a serial device.
        let refused = args(&[]).spools(&hand, "/dev/null").unwrap_err().to_string();
        assert!(
            refused.contains("measured over a pseudo-terminal") && refused.contains("/dev/null"),
            "{refused}"
        );
        assert!(refused.contains("tendon calibrate") && refused.contains("--calib"), "{refused}");
        let asked = args(&["--calib", "calib/test-finger.ron"]).spools(&hand, "/dev/null").unwrap();
        assert!(asked.measured.iter().all(Option::is_some) && asked.other_rig, "used when asked for");
        let other = shipped_hand("human");
        let wrong = args(&["--calib", "calib/test-finger.ron"]).spools(&other, &pty).unwrap_err();
        assert!(
            matches!(wrong.downcast_ref(), Some(CalibError::HandMismatch { expected, .. }) if expected == "human"),
            "{wrong}"
        );
        assert!(parse(&["--calib", "c.ron", "--no-calib"]).is_err());
    }

    #[test]
    fn the_safe_state_is_hold_unless_torque_off_is_asked_for_and_a_bad_one_names_both() {
        let hold = parse(&[]).unwrap().loop_args;
        assert_eq!(hold.safe_state, SafeStateArg::Hold);
        assert_eq!(hold.options().policy.safe_state, LoopOptions::default().policy.safe_state);
        let off = parse(&["--safe-state", "torque-off"]).unwrap().loop_args;
        assert_eq!(off.options().policy.safe_state, SafeState::TorqueOff);
        let err = parse(&["--safe-state", "off"]).unwrap_err().to_string();
        assert!(err.contains("hold") && err.contains("torque-off"), "{err}");
    }
}
