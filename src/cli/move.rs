//! `tendon move`: one move of the hand on the bus (a named pose, joint angles, a fingertip
//! target or raw tendon lengths), the loop timing at the end, non-zero exit on a fault.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use glam::DVec3;
use tendon::bus::serial::is_pseudo_terminal;
use tendon::bus::serial::SerialTransport;
use tendon::calib::select::{self, SelectOptions, Selection};
use tendon::calib::{CalibError, MeasuredOver};
use tendon::config::ServoConfigFile;
use tendon::control::bring_up::{self, BusExpectation};
use tendon::control::check::{check_move_duration_s, check_tolerance_deg};
use tendon::control::fault::SafeState;
use tendon::control::log::{CycleLog, CycleRecord, LogColumns};
use tendon::control::run::{ClientHandle, Controller, CycleView, LoopOptions};
use tendon::control::ControlError;
use tendon::dynamixel::control_table::return_delay_code;
use tendon::dynamixel::{Client, ClientConfig};
use tendon::hand::Hand;
use tendon::solve::{self, ReachTarget, SimultaneousOptions};
use tendon::spool::MeasuredSpool;

use crate::cli::BusOptions;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The hand description (RON).
    #[arg(long)]
    pub hand: PathBuf,
    #[command(flatten)]
    pub bus: BusOptions,
    #[command(flatten)]
    pub target: TargetArgs,
    #[command(flatten)]
    pub loop_args: LoopArgs,
    /// Largest joint error (deg, estimated from the spools) at the end that counts as the
    /// target reached, in (0, 180]; beyond it the joint is named and the exit is non-zero.
    #[arg(long, default_value_t = 2.0)]
    pub tolerance_deg: f64,
}

#[derive(Debug, clap::Args)]
#[group(required = true, multiple = false)]
pub struct TargetArgs {
    /// A pose named in the hand file (open, fist, point, ...).
    #[arg(long)]
    pub pose: Option<String>,
    /// Joint angles in degrees, `chain.joint=deg,...`, each joint once; unnamed joints at
    /// rest. Values past a limit are clamped to it before anything is sent.
    #[arg(long, value_delimiter = ',', value_parser = crate::cli::solve::parse_assignment)]
    pub joints: Option<Vec<(String, f64)>>,
    /// A fingertip target, `FINGER=x,y,z` (mm, hand frame).
    #[arg(long, value_parser = parse_fingertip)]
    pub fingertip: Option<(String, DVec3)>,
    /// Tendon lengths in mm, `tendon=mm,...`, each within the tendon's length limits (as
    /// `tendon solve joints` takes them), as strings pulled or paid out: the other
    /// tendons of their fingers give, other fingers keep their rest lengths. The pose they
    /// settle to against the joints' passive stiffness (spring model) is the target.
    #[arg(long, value_delimiter = ',', value_parser = crate::cli::solve::parse_assignment)]
    pub lengths: Option<Vec<(String, f64)>>,
}

/// Options of the control loop, shared with `tendon type`.
#[derive(Debug, clap::Args)]
pub struct LoopArgs {
    /// Move duration (s), positive.
    #[arg(long, default_value_t = 1.5)]
    pub duration: f64,
    /// Loop rate (Hz), in (0, 10000].
    #[arg(long, default_value_t = 200.0)]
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
    /// The hand's servo configuration (IDs and models the bus must hold); default
    /// `firmware-config/<hand>.ron` when it exists.
    #[arg(long, value_name = "FILE")]
    pub firmware_config: Option<PathBuf>,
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
    #[arg(long, default_value = "hold", value_parser = ["hold", "torque-off"])]
    pub safe_state: String,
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
}

fn parse_fingertip(s: &str) -> Result<(String, DVec3), String> {
    let (finger, xyz) = s.split_once('=').ok_or_else(|| format!("`{s}` is not FINGER=x,y,z"))?;
    Ok((finger.trim().to_owned(), crate::cli::solve::parse_vec3(xyz)?))
}

impl LoopArgs {
    /// Every option checked against `hand`, before the port is opened.
    pub fn check(&self, hand: &Hand) -> anyhow::Result<()> {
        tendon::control::check::check_rate_hz(self.rate)?;
        self.options().check(hand)?;
        check_move_duration_s(self.duration).context("--duration")?;
        return_delay_code(self.return_delay_us).context("--return-delay-us")?;
        Ok(())
    }

    pub fn options(&self) -> LoopOptions {
        let mut o = LoopOptions {
            rate_hz: self.rate,
            pretension_n: self.pretension,
            goal_current_ma: self.goal_current,
            watchdog_ms: self
                .watchdog_ms
                .unwrap_or_else(|| tendon::control::run::default_watchdog_ms(self.rate)),
            ..LoopOptions::default()
        };
        if self.safe_state == "torque-off" {
            o.policy.safe_state = SafeState::TorqueOff;
        }
        o
    }

    /// The calibration to use: `--calib`, else `calib/<hand>.ron` where it exists (measured
    /// spools win over nominal ones), none with `--no-calib`.
    pub fn calib_path(&self, hand: &Hand) -> Option<PathBuf> {
        if self.no_calib {
            return None;
        }
        self.calib.clone().or_else(|| {
            let default = PathBuf::from("calib").join(format!("{}.ron", hand.name));
            default.exists().then_some(default)
        })
    }

    /// The spools to drive, per tendon, for a bus on `port`: the calibration checked against
    /// the hand ([`tendon::calib::select::for_hand`]), each refused tendon named, or none.
    pub fn spools(&self, hand: &Hand, port: &str) -> anyhow::Result<Selection> {
        let path = self.calib_path(hand);
        let Some(path) = path else {
            eprintln!(
                "calibration: none (nominal spool radii; present positions at start as zero offsets: the hand must be at its rest pose)"
            );
            return Ok(Selection::nominal(hand));
        };
        eprintln!("calibration: {}", path.display());
        let file = tendon::calib::file::load(&path).with_context(|| format!("loading {}", path.display()))?;
        // A port that is not there is for the open to name, with the ports that are.
        let port_kind = Path::new(port).exists().then(|| {
            if is_pseudo_terminal(port) {
                MeasuredOver::PseudoTerminal
            } else {
                MeasuredOver::SerialDevice
            }
        });
        let options = SelectOptions {
            port: port_kind,
            chosen: self.calib.is_some(),
            allow_nominal: self.allow_uncalibrated.clone(),
        };
        let selection = select::for_hand(&file, &path, hand, &options).map_err(|e| match &e {
            CalibError::OtherRig { .. } => anyhow::anyhow!(
                "{e}. Calibrate this rig (`tendon calibrate --hand FILE --port {port}`), or pass --calib FILE to use it anyway, or --no-calib"
            ),
            CalibError::NotForHand { refused, .. } => anyhow::anyhow!(
                "{e}\ncalibrate them again (`tendon calibrate --hand FILE --port {port} --tendon NAME`), or pass \
                 --allow-uncalibrated {} to drive them on their nominal spools",
                select::names(refused)
            ),
            _ => e.into(),
        })?;
        for w in selection.warnings(&path) {
            eprintln!("warning: {w}");
        }
        Ok(selection)
    }
}

/// The hand's firmware config: `explicit`, else `firmware-config/<hand>.ron` where it exists.
pub fn firmware_config(
    hand: &Hand,
    explicit: Option<&Path>,
) -> anyhow::Result<Option<(ServoConfigFile, PathBuf)>> {
    let path = match explicit {
        Some(p) => p.to_owned(),
        None => {
            let default = PathBuf::from("firmware-config").join(format!("{}.ron", hand.name));
            if !default.exists() {
                eprintln!("firmware config: none (servo models checked against the calibration only)");
                return Ok(None);
            }
            default
        }
    };
    eprintln!("firmware config: {}", path.display());
    Ok(Some((ServoConfigFile::load(&path)?, path)))
}

/// What the bus must hold for `hand`: its firmware config and the models `spools` were
/// calibrated on.
pub fn bus_expectation(
    hand: &Hand,
    explicit_config: Option<&Path>,
    spools: &Selection,
) -> anyhow::Result<BusExpectation> {
    let config = firmware_config(hand, explicit_config)?;
    Ok(BusExpectation::for_hand(hand, config.as_ref().map(|(c, p)| (c, p.as_path())), &spools.model_numbers)?)
}

/// A joint vector from names and degrees, without the limit check (the loop clamps).
pub fn joints_from_degrees(hand: &Hand, joints: &[(String, f64)]) -> anyhow::Result<Vec<f64>> {
    let pairs: Vec<(&str, f64)> = joints.iter().map(|(n, d)| (n.as_str(), *d)).collect();
    hand.targets_from_degrees(&pairs).with_context(|| format!("--joints for hand `{}`", hand.name))
}

fn target(hand: &Hand, t: &TargetArgs) -> anyhow::Result<Vec<f64>> {
    if let Some(name) = &t.pose {
        let known: Vec<&str> = hand.poses.iter().map(|p| p.name.as_str()).collect();
        return hand.pose(name).map(<[f64]>::to_vec).with_context(|| {
            format!("hand `{}` has no pose `{name}` (poses: {})", hand.name, known.join(", "))
        });
    }
    if let Some(joints) = &t.joints {
        return joints_from_degrees(hand, joints);
    }
    if let Some((finger, p)) = &t.fingertip {
        let chain = hand
            .chain_index(finger)
            .with_context(|| format!("hand `{}` has no finger `{finger}`", hand.name))?;
        let mut q = tendon::control::typing::typing_start(hand);
        solve::reach(hand, chain, &ReachTarget::position(*p), &mut q)?;
        return Ok(q);
    }
    if let Some(lengths) = &t.lengths {
        return pose_for_lengths(hand, lengths);
    }
    bail!("no target: give --pose, --joints, --fingertip or --lengths")
}

/// String a tendon that gives is let out by in the solve (mm): more than any path changes,
/// so it hangs slack.
const GIVING_SLACK_MM: f64 = 100.0;

/// The pose `lengths` (tendon, mm) settle to: each named tendon at its length, the other
/// tendons of its chain slack (as antagonists paying out would be), the other chains'
/// tendons at their rest lengths; the spring model against the joints' passive stiffness.
fn pose_for_lengths(hand: &Hand, lengths: &[(String, f64)]) -> anyhow::Result<Vec<f64>> {
    let rest = hand.rest_pose();
    let mut l = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &rest, &mut l)?;
    let commanded = solve::commanded_lengths(hand, lengths)
        .with_context(|| format!("--lengths for hand `{}`", hand.name))?;
    let named: Vec<(usize, f64)> =
        commanded.iter().enumerate().filter_map(|(i, mm)| mm.map(|mm| (i, mm))).collect();
    for (i, t) in hand.tendons.iter().enumerate() {
        if named.iter().any(|&(k, _)| hand.tendons[k].chain == t.chain) {
            l[i] += GIVING_SLACK_MM;
        }
    }
    for &(i, mm) in &named {
        l[i] = mm;
    }
    let mut eq = solve::Equilibrium::new(hand);
    solve::solve_lengths(hand, &l, &SimultaneousOptions::default(), &mut eq)?;
    Ok(eq.joints_rad)
}

/// Says which servos' Goal Current the set-up capped below `--goal-current`.
pub fn print_caps<C: ClientHandle>(controller: &Controller<'_, C>) {
    for cap in controller.goal_current_caps() {
        eprintln!("note: {cap}");
    }
}

/// Opens the bus for the loop.
pub fn open(bus: &BusOptions, return_delay_us: u32) -> anyhow::Result<Client<SerialTransport>> {
    crate::cli::connect::open_client(
        bus,
        ClientConfig { return_delay_us, margin_us: 1500, ..ClientConfig::default() },
    )
}

/// The CSV log as a cycle observer.
pub fn log_observer(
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

pub fn write_row<W: std::io::Write>(log: &mut CycleLog<W>, v: &CycleView<'_>) -> Result<(), ControlError> {
    log.write(&CycleRecord {
        time_s: v.time_s,
        target_rad: v.target_rad,
        commanded_ticks: v.commanded_ticks,
        measured_ticks: v.measured_ticks,
        current_ma: v.current_ma,
        estimated_rad: v.estimated_rad,
        tension_n: v.tension_n,
    })
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let hand = crate::cli::solve::load(&args.hand)?;
    // Every argument is checked before the port is opened.
    args.bus.check()?;
    args.loop_args.check(&hand)?;
    check_tolerance_deg(args.tolerance_deg).context("--tolerance-deg")?;
    let target = target(&hand, &args.target)?;
    let spools = args.loop_args.spools(&hand, &args.bus.port)?;
    let measured = &spools.measured;
    let expected = bus_expectation(&hand, args.loop_args.firmware_config.as_deref(), &spools)?;
    let mut log = log_observer(&hand, args.loop_args.log.as_ref())?;
    let stop = tendon::control::interrupt::install();
    let mut client = open(&args.bus, args.loop_args.return_delay_us)?;
    let mut controller =
        match bring_up::start(&mut client, &hand, &expected, measured, args.loop_args.options()) {
            Ok(c) => c,
            Err(e) => return stopped(&hand, measured, e),
        };
    controller.set_stop_flag(stop);
    let outcome = controller.guard(|controller| {
        print_caps(controller);
        let (trajectory, clamps) = controller.plan_move(&target, args.loop_args.duration)?;
        for c in &clamps {
            println!("clamped: {c}");
        }
        let result = controller.run(&trajectory, &mut |v| match log.as_mut() {
            Some(l) => write_row(l, v),
            None => Ok(()),
        });
        result.map(|r| (r, trajectory))
    });
    finish_run(&hand, measured, &mut controller, log.as_mut(), outcome, |r, trajectory| {
        reached(&hand, &r.estimated_rad, trajectory.end_rad(), args.tolerance_deg)
    })
}

/// Exit statuses of the commands that drive the hand (README, `--help`): besides 0 (done;
/// safe state verified), 1 (refused or failed before anything moved) and 2 (usage).
pub mod exit {
    /// The move ended and the hand is safe, but the target was not reached (or, typing,
    /// keys were left untyped).
    pub const NOT_REACHED: u8 = 3;
    /// A fault stopped the hand; every servo read back safe.
    pub const FAULT_SAFE: u8 = 4;
    /// The safe state could not be verified on every servo: power the servos off.
    pub const NOT_SAFE: u8 = 5;
    /// What `--help` says of them.
    pub const HELP: &str = "Exit status: 0 done, hand safe (read back); 1 refused before anything moved; 2 usage; \
3 target not reached (type: keys left untyped), hand safe; 4 fault, hand safe; 5 safe state NOT verified (power the servos off); \
128+N stopped by signal N (130 Ctrl-C, 143 SIGTERM), hand safe.";
}

/// The end of a command that ran the loop: on success `done` says how it went (reached or
/// not), then the hand goes to its safe state and is read back; an error carries its own
/// safe state. Notices, the safe state and the exit status are printed here.
pub fn finish_run<C: ClientHandle, R, W: std::io::Write>(
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    controller: &mut Controller<'_, C>,
    log: Option<&mut CycleLog<W>>,
    outcome: Result<(tendon::control::run::RunReport, R), ControlError>,
    done: impl FnOnce(&tendon::control::run::RunReport, &R) -> ExitCode,
) -> anyhow::Result<ExitCode> {
    let flushed = log.map_or(Ok(()), |l| l.flush());
    match outcome {
        Ok((report, extra)) => {
            // Safe first: printing can panic too (a closed stdout), and nothing is left
            // for it to skip then.
            let safe = controller.finish();
            print_report(hand, &report);
            let code = done(&report, &extra);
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
/// read back, and returns its exit status.
pub fn stopped(hand: &Hand, measured: &[Option<MeasuredSpool>], e: ControlError) -> anyhow::Result<ExitCode> {
    let Some(safe) = e.safe_report() else {
        // Nothing was written to a servo: an ordinary error.
        return Err(e.into());
    };
    let verified = safe.verified();
    eprintln!("error: {e}");
    if let Some(hint) = uncalibrated_slack_hint(hand, measured, &e) {
        eprintln!("hint: {hint}");
    }
    if let ControlError::Fault { faults, .. } = &e {
        if tendon::control::fault::every_servo_silent(faults, hand.tendon_count()) {
            eprintln!(
                "hint: every servo went silent at once: the port, the adapter, the bus power or \
                 the machine (too loaded to serve the link in time), not the servos one by one"
            );
        }
    }
    Ok(ExitCode::from(match (&e, verified) {
        (_, false) => exit::NOT_SAFE,
        (ControlError::Interrupted { cause, .. }, true) => cause.exit_code(),
        (_, true) => exit::FAULT_SAFE,
    }))
}

/// A finished run: its notices, the estimated pose and the loop timing.
fn print_report(hand: &Hand, r: &tendon::control::run::RunReport) {
    for n in &r.notices {
        println!("note: {n}");
    }
    println!("estimated pose (deg):");
    for (j, q) in hand.joints.iter().zip(&r.estimated_rad) {
        println!("  {:<20} {:8.2}", j.name, q.to_degrees());
    }
    println!("{}", r.timing);
}

/// Says whether the estimate is within `tolerance_deg` of the (clamped) target on every
/// joint; a joint further off is named and the exit is non-zero.
fn reached(hand: &Hand, estimate_rad: &[f64], target_rad: &[f64], tolerance_deg: f64) -> ExitCode {
    let (worst, off_deg) = estimate_rad
        .iter()
        .zip(target_rad)
        .map(|(e, t)| (e - t).abs().to_degrees())
        .enumerate()
        .fold((0, 0.0f64), |w, (j, d)| if d > w.1 { (j, d) } else { w });
    if off_deg <= tolerance_deg {
        println!(
            "reached: every joint within {off_deg:.2} deg of the target (tolerance {tolerance_deg} deg)"
        );
        ExitCode::SUCCESS
    } else {
        eprintln!(
            "not reached: {} is {off_deg:.2} deg from its target {:.2} deg (tolerance {tolerance_deg} deg)",
            hand.joints[worst].name,
            target_rad[worst].to_degrees()
        );
        ExitCode::from(exit::NOT_REACHED)
    }
}

/// What to do about a slack fault of spools without a calibration: their zero offsets were
/// the present positions at the start, right only for a hand that started at its rest pose
/// with every tendon just taut.
fn uncalibrated_slack_hint(
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    e: &ControlError,
) -> Option<String> {
    let ControlError::Fault { faults, .. } = e else { return None };
    let ids: Vec<String> = faults
        .iter()
        .filter(|f| matches!(f.kind, tendon::control::fault::FaultKind::UnexpectedSlack { .. }))
        .filter(|f| hand.tendons.iter().zip(measured).any(|(t, m)| t.spool.servo_id == f.id && m.is_none()))
        .map(|f| f.id.to_string())
        .collect();
    let servos = match ids.as_slice() {
        [] => return None,
        [one] => format!("servo {one} has"),
        many => format!("servos {} have", many.join(", ")),
    };
    Some(format!(
        "{servos} no calibration, so the present positions at the start were taken as the tendons \
         just taut at the rest pose; `tendon calibrate --hand FILE --port PATH` measures the spools \
         (or start at the rest pose with every tendon just taut)"
    ))
}

#[cfg(test)]
mod tests {
    use serialport::SerialPort;

    use super::*;

    #[test]
    fn a_tendon_length_pulls_its_finger_and_the_rest_of_the_hand_stays_at_rest() {
        let hand = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/robot-hand.ron")).unwrap();
        let q = pose_for_lengths(&hand, &[("flex_index".into(), 240.0)]).unwrap();
        let mut l = vec![0.0; hand.tendon_count()];
        solve::tendon_lengths(&hand, &q, &mut l).unwrap();
        let flex = hand.tendon_index("flex_index").unwrap();
        // Shorter than at rest (250 mm) by the 10 mm asked, less the stretch its pull makes.
        assert!((l[flex] - 240.0).abs() < 0.5, "flex_index path {} mm", l[flex]);
        let index = hand.chain_index("index").unwrap();
        let flexed = hand.chain_joints(index).any(|j| q[j] > 5f64.to_radians());
        assert!(flexed, "the index flexes: {q:?}");
        for (j, joint) in hand.joints.iter().enumerate() {
            if !hand.chain_joints(index).contains(&j) {
                assert!((q[j] - hand.rest_pose()[j]).abs() < 1e-6, "{} moved", joint.name);
            }
        }
        assert!(pose_for_lengths(&hand, &[("flex_pinky".into(), 240.0)]).is_err());
    }

    #[test]
    fn a_slack_fault_of_uncalibrated_spools_says_to_calibrate() {
        use tendon::control::fault::{Fault, FaultKind};
        let hand = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/test-finger.ron")).unwrap();
        let slack = |id| Fault { id, kind: FaultKind::UnexpectedSlack { cycles: 26 } };
        let fault = |faults| ControlError::Fault {
            safe: tendon::control::safe_state::SafeReport::untouched(SafeState::HoldLowCurrent {
                current_ma: 20.0,
            }),
            faults,
        };
        let none = vec![None; hand.tendon_count()];
        let hint = uncalibrated_slack_hint(&hand, &none, &fault(vec![slack(2)])).unwrap();
        assert!(
            hint.starts_with("servo 2 has no calibration") && hint.contains("tendon calibrate"),
            "{hint}"
        );
        let hint = uncalibrated_slack_hint(&hand, &none, &fault(vec![slack(2), slack(5)])).unwrap();
        assert!(hint.starts_with("servos 2, 5 have"), "{hint}");
        // Calibrated spools, or another fault: no hint.
        let (_master, pty) = serialport::TTYPort::pair().unwrap();
        let all = parse(&[]).unwrap().loop_args.spools(&hand, &pty.name().unwrap()).unwrap().measured;
        assert_eq!(uncalibrated_slack_hint(&hand, &all, &fault(vec![slack(2)])), None);
        let other = Fault { id: 2, kind: FaultKind::NoReply { missed_cycles: 3 } };
        assert_eq!(uncalibrated_slack_hint(&hand, &none, &fault(vec![other])), None);
    }

    /// `tendon move --hand h.ron --port p --pose fist` and `extra`, parsed.
    fn parse(extra: &[&str]) -> Result<Args, clap::Error> {
        use clap::Parser;
        let mut argv = vec!["tendon", "move", "--hand", "h.ron", "--port", "p", "--pose", "fist"];
        argv.extend_from_slice(extra);
        let crate::cli::Command::Move(args) = crate::cli::Cli::try_parse_from(argv)?.command else {
            panic!("not a move")
        };
        Ok(args)
    }

    #[test]
    fn a_move_counts_as_reached_only_within_the_tolerance() {
        let hand = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/test-finger.ron")).unwrap();
        let target = hand.pose("hook").unwrap().to_vec();
        let mut estimate = target.clone();
        estimate[2] += 1.5f64.to_radians();
        assert_eq!(reached(&hand, &estimate, &target, 2.0), ExitCode::SUCCESS);
        assert_eq!(reached(&hand, &estimate, &target, 1.0), ExitCode::from(exit::NOT_REACHED));
    }

    #[test]
    fn the_calibration_defaults_to_the_hands_file_in_calib() {
        let hand = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/test-finger.ron")).unwrap();
        let args = |extra: &[&str]| parse(extra).unwrap();
        // Cargo runs unit tests in the package root, where calib/test-finger.ron is.
        assert_eq!(args(&[]).loop_args.calib_path(&hand), Some(PathBuf::from("calib/test-finger.ron")));
        assert_eq!(args(&["--no-calib"]).loop_args.calib_path(&hand), None);
        let explicit = args(&["--calib", "/tmp/x.ron"]).loop_args.calib_path(&hand);
        assert_eq!(explicit, Some(PathBuf::from("/tmp/x.ron")));
        let (_master, pty) = serialport::TTYPort::pair().unwrap();
        let pty = pty.name().unwrap();
        assert!(args(&[]).loop_args.spools(&hand, &pty).unwrap().measured.iter().all(Option::is_some));
        // Measured on the simulator: not taken by default for a serial device.
        let refused = args(&[]).loop_args.spools(&hand, "/dev/null").unwrap_err().to_string();
        assert!(
            refused.contains("measured over a pseudo-terminal") && refused.contains("/dev/null"),
            "{refused}"
        );
        assert!(refused.contains("tendon calibrate") && refused.contains("--calib"), "{refused}");
        let asked = args(&["--calib", "calib/test-finger.ron"]).loop_args.spools(&hand, "/dev/null").unwrap();
        assert!(asked.measured.iter().all(Option::is_some) && asked.other_rig, "used when asked for");
        let other = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/human.ron")).unwrap();
        assert_eq!(args(&[]).loop_args.calib_path(&other), None, "no calib/human.ron");
        let wrong = args(&["--calib", "calib/test-finger.ron"]).loop_args.spools(&other, &pty).unwrap_err();
        assert!(
            matches!(wrong.downcast_ref(), Some(CalibError::HandMismatch { expected, .. }) if expected == "human"),
            "{wrong}"
        );
        assert!(parse(&["--calib", "c.ron", "--no-calib"]).is_err());
    }

    #[test]
    fn the_tolerance_parses() {
        assert_eq!(parse(&["--tolerance-deg", "0.5"]).unwrap().tolerance_deg, 0.5);
    }
}
