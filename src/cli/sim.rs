//! `tendon sim`: serves a simulated servo bus on a pseudo-terminal until interrupted.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use tendon::sim::pty::{self, Direction, PtyServer};
use tendon::sim::Scenario;

/// The scenario served when none is given: the one-finger test rig.
const DEFAULT_SCENARIO: &str = include_str!("../../sim/test-finger.ron");
/// The hand behind the built-in scenario's spools.
const DEFAULT_HAND: &str = include_str!("../../hands/test-finger.ron");

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Path of the link to create to the pty (e.g. /tmp/tendon-bus); must not exist,
    /// unless it is a stale link left by an earlier `tendon sim`.
    #[arg(long)]
    pub link: PathBuf,
    /// Scenario file (RON, see sim/*.ron); default: the one-finger test rig.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Fix the bus baud rate (bit/s, a Dynamixel rate); servos set to another rate hear nothing.
    /// Default: follow the rate the client sets on the port (the scenario's until it
    /// sets a Dynamixel rate).
    #[arg(long)]
    pub baud: Option<u32>,
    /// Send replies when their last byte would arrive on a real wire.
    #[arg(long)]
    pub realtime: bool,
    /// Draw the plant's hidden truth (spool radii, zero offsets, ...) from this seed
    /// instead of the scenario's list.
    #[arg(long)]
    pub plant_seed: Option<u64>,
    /// Draw the model error the plant hides (moment arms, stops, joint stiffness, sheath
    /// friction, creep; see README "What the simulated plant hides") from this seed; the
    /// scenario's listed values stay.
    #[arg(long)]
    pub mismatch_seed: Option<u64>,
    /// Keep the simulator's hidden truth in this JSON file (rewritten every 50 ms while
    /// idle and at the end, by rename): each servo's torque, goal current and watchdog as
    /// the servo holds them, the plant's true joint angles, each tendon's tensions at the
    /// spool and the finger and its slack gained, and the scenario's model error (moment-arm
    /// factors, shifted stops, joint stiffness, sheath μθ, creep). For checking a controller
    /// from outside.
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

/// What `--truth` writes.
#[derive(Debug, serde::Serialize)]
struct Truth {
    physics_time_s: f64,
    servos: Vec<ServoTruth>,
    /// By joint name, degrees; empty without a plant.
    joints_deg: Vec<(String, f64)>,
    /// Each tendon's state, hand order; empty without a plant.
    tendons: Vec<tendon::sim::TendonState>,
    /// The model error the plant hides; null without one.
    mismatch: Option<tendon::sim::Mismatch>,
}

#[derive(Debug, serde::Serialize)]
struct ServoTruth {
    id: u8,
    torque_enabled: bool,
    goal_current_raw: i64,
    bus_watchdog_raw: i64,
    hardware_error_status: u8,
}

fn truth_of(bus: &mut tendon::sim::SimBus) -> Truth {
    let ids: Vec<u8> = bus.servos().iter().map(|s| s.id()).collect();
    let servos = ids
        .iter()
        .filter_map(|&id| {
            let s = bus.servo_mut(id)?;
            Some(ServoTruth {
                id,
                torque_enabled: s.torque_enabled(),
                goal_current_raw: s.register_value("goal_current").unwrap_or(0),
                bus_watchdog_raw: s.register_value("bus_watchdog").unwrap_or(0),
                hardware_error_status: s.hardware_error_status(),
            })
        })
        .collect();
    let joints_deg = bus
        .tendon_plant()
        .map(|p| {
            p.true_hand()
                .joints
                .iter()
                .zip(p.joint_angles_rad())
                .map(|(j, q)| (j.name.clone(), q.to_degrees()))
                .collect()
        })
        .unwrap_or_default();
    let plant = bus.tendon_plant();
    Truth {
        physics_time_s: bus.physics_time().as_secs_f64(),
        servos,
        joints_deg,
        tendons: plant.map(|p| p.tendon_states()).unwrap_or_default(),
        mismatch: plant.and_then(|p| p.mismatch().cloned()),
    }
}

/// Writes `truth` to `path` whole (a temporary file renamed over it).
fn write_truth(path: &std::path::Path, truth: &Truth) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, serde_json::to_vec(truth).map_err(std::io::Error::other)?)?;
    std::fs::rename(&tmp, path)
}

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let (mut scenario, built_in) = match &args.scenario {
        Some(path) => (Scenario::load(path)?, false),
        None => (Scenario::parse(DEFAULT_SCENARIO, "sim/test-finger.ron (built in)")?, true),
    };
    if let Some(seed) = args.plant_seed {
        scenario = scenario.with_plant_seed(seed);
    }
    if let Some(seed) = args.mismatch_seed {
        scenario = scenario.with_mismatch_seed(seed);
    }
    let mut bus = if built_in {
        let hand = tendon::hand::Hand::from_ron_str(DEFAULT_HAND).context("the built-in hand")?;
        scenario.build_bus_with_hand(&hand)?
    } else {
        scenario.build_bus()?
    };
    if let Some(baud) = args.baud {
        tendon::dynamixel::control_table::check_baud(baud).context("--baud")?;
        tendon::bus::Transport::set_baud_rate(&mut bus, baud).context("setting the bus baud rate")?;
    }
    let baud = tendon::bus::Transport::baud_rate(&bus);
    if let Some(plant) = bus.tendon_plant() {
        let hand = plant.true_hand();
        eprintln!(
            "tendon sim: hand {:?} behind the spools ({} tendons, {} joints)",
            hand.name,
            hand.tendon_count(),
            hand.joint_count()
        );
    }
    let servos: Vec<(u8, String)> = bus.servos().iter().map(|s| (s.id(), s.model().to_string())).collect();
    let stop = pty::install_stop_signals();
    let mut server = PtyServer::open_with(bus, &args.link, args.realtime, args.baud.is_none())?;
    eprintln!(
        "tendon sim: scenario {:?}, {} servos [{}] at {baud} bit/s{} on {} -> {}{}; Ctrl-C to stop",
        scenario.name,
        servos.len(),
        servo_summary(&servos),
        if args.baud.is_none() { " (following the client's rate)" } else { "" },
        args.link.display(),
        server.slave_path().display(),
        if args.realtime { ", real-time pacing" } else { "" }
    );
    let mut log = |dir: Direction, bytes: &[u8]| {
        if verbose > 0 {
            let arrow = if dir == Direction::ToServos { "->" } else { "<-" };
            eprintln!("{arrow} {}", pty::hex(bytes));
        }
    };
    let mut last_truth: Option<std::time::Instant> = None;
    let truth_path = args.truth.clone();
    let mut watch = |bus: &mut tendon::sim::SimBus| {
        let Some(path) = &truth_path else { return };
        let due = last_truth.map_or(true, |t| t.elapsed() >= std::time::Duration::from_millis(50))
            || stop.load(std::sync::atomic::Ordering::SeqCst);
        if due {
            last_truth = Some(std::time::Instant::now());
            if let Err(e) = write_truth(path, &truth_of(bus)) {
                eprintln!("tendon sim: writing {}: {e}", path.display());
            }
        }
    };
    let result = server.serve_watched(stop, &mut log, &mut watch);
    let link = server.link().display().to_string();
    drop(server);
    result?;
    eprintln!("tendon sim: stopped, removed {link}");
    Ok(ExitCode::SUCCESS)
}

/// Servo IDs and models, runs of consecutive IDs of one model as a range:
/// `1-20 (XC330-T288)`, `1 (XM430-W350), 2-3 (XL330-M288)`.
fn servo_summary(servos: &[(u8, String)]) -> String {
    let mut sorted = servos.to_vec();
    sorted.sort();
    let mut runs: Vec<(u8, u8, &str)> = Vec::new();
    for (id, model) in &sorted {
        match runs.last_mut() {
            Some((_, last, m)) if *m == model.as_str() && u16::from(*last) + 1 == u16::from(*id) => {
                *last = *id
            }
            _ => runs.push((*id, *id, model)),
        }
    }
    let run = |&(first, last, model): &(u8, u8, &str)| {
        if first == last {
            format!("{first} ({model})")
        } else {
            format!("{first}-{last} ({model})")
        }
    };
    runs.iter().map(run).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    #[test]
    fn servo_ids_of_one_model_in_a_row_are_a_range() {
        let s = |list: &[(u8, &str)]| {
            super::servo_summary(&list.iter().map(|&(id, m)| (id, m.to_string())).collect::<Vec<_>>())
        };
        let twenty: Vec<(u8, &str)> = (1..=20).map(|id| (id, "XC330-T288")).collect();
        assert_eq!(s(&twenty), "1-20 (XC330-T288)");
        assert_eq!(
            s(&[(3, "XL330-M288"), (1, "XM430-W350"), (2, "XL330-M288"), (7, "XL330-M288")]),
            "1 (XM430-W350), 2-3 (XL330-M288), 7 (XL330-M288)"
        );
        assert_eq!(s(&[]), "");
    }

    use crate::cli::test_support::*;

    #[test]
    fn parses_the_sim_command_line() {
        let cli = Cli::try_parse_from([
            "tendon",
            "-v",
            "sim",
            "--link",
            "/tmp/bus",
            "--baud",
            "3000000",
            "--realtime",
        ])
        .unwrap();
        let Command::Sim(args) = cli.command else { panic!("not sim") };
        assert_eq!(args.link, std::path::PathBuf::from("/tmp/bus"));
        assert_eq!(args.baud, Some(3_000_000));
        assert!(args.realtime && args.scenario.is_none());
        assert_eq!(cli.verbose, 1);
        assert!(Cli::try_parse_from(["tendon", "sim"]).is_err(), "--link is required");
    }

    #[test]
    fn parses_a_plant_seed() {
        let cli = Cli::try_parse_from(["tendon", "sim", "--link", "/tmp/bus", "--plant-seed", "7"]).unwrap();
        let Command::Sim(args) = cli.command else { panic!("not sim") };
        assert_eq!(args.plant_seed, Some(7));
        assert!(Cli::try_parse_from(["tendon", "sim", "--link", "/tmp/bus", "--plant-seed", "x"]).is_err());
        let cli =
            Cli::try_parse_from(["tendon", "sim", "--link", "/tmp/bus", "--mismatch-seed", "3"]).unwrap();
        let Command::Sim(args) = cli.command else { panic!("not sim") };
        assert_eq!((args.plant_seed, args.mismatch_seed), (None, Some(3)));
    }

    #[test]
    fn the_built_in_scenario_parses() {
        let scenario = tendon::sim::Scenario::parse(super::DEFAULT_SCENARIO, "built in").unwrap();
        let hand = tendon::hand::Hand::from_ron_str(super::DEFAULT_HAND).unwrap();
        let bus = scenario.build_bus_with_hand(&hand).unwrap();
        assert!(bus.tendon_plant().is_some(), "the built-in rig has its finger");
    }
}
