//! Fault injection: the controller stalled, signalled, cut off from its servos and on a
//! noisy line, and after each what the servos truly hold, read from the simulator's own
//! memory (not over the bus, not from the controller's word).
//!
//! Over the pty: `tendon sim --truth FILE` (the servos' torque, goal current and the
//! plant's true joints, written by the simulator), and `tendon move` / `tendon type` run as
//! processes, SIGSTOP/SIGCONT at random instants (50-500 ms stalls), SIGTERM, SIGINT or
//! SIGHUP at a random instant, the simulator killed mid-move, 1 % of reply bytes corrupted
//! and 1 % dropped. In-process: the same on the virtual clock with the plant's truth at
//! hand (stalls of the transport, a stop at a random cycle, the noisy line).
//!
//! After each run:
//! - a command that said "safe: ..." left every servo safe by the simulator's truth (torque
//!   off, or holding at no more than the hold current); a command that said "NOT SAFE"
//!   named every servo the truth finds unsafe; a command that said neither left none
//!   unsafe;
//! - a move that said "reached" is within 3° of its target on every joint by the plant's
//!   truth (the estimate's tolerance is 2°).
//!
//! Each test prints one line of figures (runs, faults injected, safe states verified, false
//! claims): false claims must be zero.
//!
//! A test binary of its own: cargo runs one test binary at a time, and the tests of one
//! binary on parallel threads; its CPU-load test loads the whole machine and its pty tests
//! judge timing (stalls, signals at random instants), so no test of another layer may run
//! beside them. Within it, `MACHINE` keeps the CPU-load test apart from its pty tests.

#[path = "../support"]
mod support {
    pub mod paths;
    // The pty simulator is shared with the cli binary; fault injection starts and kills it
    // but runs the controller its own way (not `tendon()`, no SIGINT to the simulator, no SDK).
    #[allow(dead_code)]
    pub mod sim_process;
    pub mod tampered;
    pub mod true_spools;
}

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::paths::repo_path;
use crate::support::sim_process::SimProcess;
use tendon::hand::Hand;
use tendon::sim::faults::{Fault, SplitMix64};

/// The CPU-load test loads the whole machine: the other pty tests of this file wait for it
/// (and it for them), so that each judges the fault it injects and no other.
static MACHINE: std::sync::RwLock<()> = std::sync::RwLock::new(());

fn sharing_the_machine() -> std::sync::RwLockReadGuard<'static, ()> {
    MACHINE.read().unwrap_or_else(|e| e.into_inner())
}

/// The hold current of the default safe state (mA) and one XC330 LSB (1 mA) of rounding.
const HOLD_RAW_MAX: i64 = 21;
/// How far the plant's truth may be from a target a move said it reached (deg).
const TRUTH_TOLERANCE_DEG: f64 = 3.0;

#[derive(Debug)]
struct Tally {
    runs: u32,
    faults: u32,
    verified: u32,
    not_safe_named: u32,
    false_claims: Vec<String>,
    /// Good calibrated tendons a run lost.
    data_lost: usize,
    /// The hold the last command left the servos in (raw Goal Current at most).
    hold_raw_max: i64,
}

impl Default for Tally {
    fn default() -> Self {
        Tally {
            runs: 0,
            faults: 0,
            verified: 0,
            not_safe_named: 0,
            false_claims: Vec::new(),
            data_lost: 0,
            hold_raw_max: HOLD_RAW_MAX,
        }
    }
}

impl Tally {
    fn line(&self, what: &str) -> String {
        format!(
            "fault injection ({what}): {} runs, {} faults injected, {} safe states verified, {} NOT SAFE said with the right servos, {} false claims, {} good tendons lost",
            self.runs,
            self.faults,
            self.verified,
            self.not_safe_named,
            self.false_claims.len(),
            self.data_lost
        )
    }

    /// Prints the figures past the test harness's capture, then fails on a false claim.
    fn finish(&self, what: &str) {
        let _ = writeln!(std::io::stderr(), "{}", self.line(what));
        assert!(self.false_claims.is_empty(), "{}: {:#?}", self.line(what), self.false_claims);
        assert_eq!(self.data_lost, 0, "{}", self.line(what));
        assert!(self.runs > 0 && self.faults > 0, "{}", self.line(what));
    }
}

#[derive(Debug, serde::Deserialize)]
struct Truth {
    physics_time_s: f64,
    servos: Vec<ServoTruth>,
    joints_deg: Vec<(String, f64)>,
}

#[derive(Debug, serde::Deserialize)]
struct ServoTruth {
    id: u8,
    torque_enabled: bool,
    goal_current_raw: i64,
    #[allow(dead_code)]
    bus_watchdog_raw: i64,
    #[allow(dead_code)]
    hardware_error_status: u8,
}

impl ServoTruth {
    /// Torque off, or holding at no more than `hold_raw_max` of Goal Current.
    fn is_safe(&self, hold_raw_max: i64) -> bool {
        !self.torque_enabled || self.goal_current_raw.abs() <= hold_raw_max
    }
}

/// The most Goal Current (raw, 1 mA on an XC330) a "safe: ... holding at 20 mA" or
/// "holding the pose at up to 86 mA" line allows, one LSB of rounding included; without
/// such a line (a command refused before it wrote anything) what the command before left.
fn said_hold_raw_max(said: &str, before: i64) -> i64 {
    said.lines()
        // "safe: ..." and the "(read back safe: ...)" of a NOT SAFE line alike.
        .filter(|l| l.contains("safe: "))
        .filter_map(|l| {
            let after = l.split("holding ").nth(1)?;
            let before_ma = after.split(" mA").next()?;
            before_ma.rsplit(' ').next()?.parse::<f64>().ok()
        })
        .map(|ma| ma.round() as i64 + 1)
        .max()
        .unwrap_or(before)
}

/// A simulator over a pty that keeps its truth in a file.
struct TruthSim {
    sim: SimProcess,
    truth_path: PathBuf,
}

impl TruthSim {
    fn start(tag: &str, scenario: &Path) -> TruthSim {
        let truth_path = std::env::temp_dir().join(format!("tendon-truth-{tag}-{}.json", std::process::id()));
        let _ = std::fs::remove_file(&truth_path);
        let sim = SimProcess::start_path(tag, scenario, &["--truth", truth_path.to_str().unwrap()]);
        TruthSim { sim, truth_path }
    }

    /// The truth written after `after_s` of physics time at the earliest (the simulator
    /// rewrites it every 50 ms while idle): call it with a time read after the command
    /// ended.
    fn truth_after(&self, after_s: f64) -> Truth {
        let until = Instant::now() + Duration::from_secs(5);
        loop {
            if let Ok(text) = std::fs::read_to_string(&self.truth_path) {
                if let Ok(t) = serde_json::from_str::<Truth>(&text) {
                    if t.physics_time_s >= after_s {
                        return t;
                    }
                }
            }
            assert!(Instant::now() < until, "no fresh truth in {}", self.truth_path.display());
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn now_s(&self) -> f64 {
        std::fs::read_to_string(&self.truth_path)
            .ok()
            .and_then(|t| serde_json::from_str::<Truth>(&t).ok())
            .map_or(0.0, |t| t.physics_time_s)
    }
}

/// A command's end as a user sees it.
#[derive(Debug)]
struct Ended {
    what: String,
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_tendon"))
        .args(args)
        .current_dir(repo_path(""))
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn tendon")
}

fn signal(child: &Child, sig: libc::c_int) {
    // SAFETY: kill(2) on our own child's PID.
    unsafe {
        libc::kill(child.id() as libc::pid_t, sig);
    }
}

fn running(child: &mut Child) -> bool {
    matches!(child.try_wait(), Ok(None))
}

fn wait(what: String, child: Child) -> Ended {
    let out = child.wait_with_output().expect("wait for tendon");
    Ended {
        what,
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Checks what `ended` said against `truth`; `target` is the move's target (deg) by joint.
fn judge(tally: &mut Tally, ended: &Ended, truth: &Truth, target: Option<&[(String, f64)]>) {
    tally.runs += 1;
    let said = format!("{}\n{}", ended.stdout, ended.stderr);
    let hold_max = said_hold_raw_max(&said, tally.hold_raw_max);
    tally.hold_raw_max = hold_max;
    let unsafe_ids: Vec<u8> = truth.servos.iter().filter(|s| !s.is_safe(hold_max)).map(|s| s.id).collect();
    let not_safe_line = said.lines().find(|l| l.contains("NOT SAFE"));
    let safe_said = said.lines().any(|l| l.contains("safe: ") && !l.contains("NOT SAFE"));
    let mut claim = |why: String| tally.false_claims.push(format!("{}: {why}\n{said}", ended.what));
    match not_safe_line {
        Some(line) => {
            let unnamed: Vec<u8> =
                unsafe_ids.iter().copied().filter(|id| !line.contains(&format!("servo {id} "))).collect();
            if !unnamed.is_empty() {
                claim(format!("NOT SAFE said without servos {unnamed:?}, unsafe by the truth"));
            } else {
                tally.not_safe_named += 1;
            }
            if ended.code != Some(5) {
                claim(format!("NOT SAFE with exit status {:?}, not 5", ended.code));
            }
        }
        None if !unsafe_ids.is_empty() => {
            claim(format!("servos {unsafe_ids:?} unsafe by the truth, and the command did not say so"));
        }
        None if safe_said => tally.verified += 1,
        None => {}
    }
    if let Some(target) = target {
        if ended.stdout.contains("reached: every joint") {
            for (name, want) in target {
                let Some((_, got)) = truth.joints_deg.iter().find(|(n, _)| n == name) else { continue };
                if (got - want).abs() > TRUTH_TOLERANCE_DEG {
                    claim(format!("said reached, but {name} is {got:.2} deg by the truth, target {want:.2}"));
                }
            }
        }
    }
}

fn finger() -> Hand {
    Hand::load(repo_path("hands/test-finger.ron")).unwrap()
}

/// A pose's joints in degrees, by name.
fn pose_deg(hand: &Hand, pose: &str) -> Vec<(String, f64)> {
    let q = hand.pose(pose).unwrap();
    hand.joints.iter().zip(q).map(|(j, q)| (j.name.clone(), q.to_degrees())).collect()
}

fn move_args<'a>(sim: &'a TruthSim, pose: &'a str) -> Vec<&'a str> {
    vec!["move", "--hand", "hands/test-finger.ron", "--port", sim.sim.link_str(), "--pose", pose]
}

/// A scenario file: the shipped test finger with `faults`.
fn finger_scenario(tag: &str, faults: Vec<Fault>) -> PathBuf {
    let mut scenario = tendon::sim::Scenario::load(&repo_path("sim/test-finger.ron")).unwrap();
    scenario.faults.extend(faults);
    let path = std::env::temp_dir().join(format!("tendon-fi-{tag}-{}.ron", std::process::id()));
    std::fs::write(&path, ron::ser::to_string_pretty(&scenario, Default::default()).unwrap()).unwrap();
    path
}

const POSES: [&str; 4] = ["fist", "point", "hook", "open"];

#[test]
fn stalls_of_the_controller_end_safe_and_never_in_a_false_claim() {
    let _machine = sharing_the_machine();
    let sim = TruthSim::start("fi-stall", &repo_path("sim/test-finger.ron"));
    let hand = finger();
    let mut rng = SplitMix64::new(0x0057_4111);
    let mut tally = Tally::default();
    let mut longest_ridden_ms = 0.0f64;
    for k in 0..6 {
        let pose = POSES[k % POSES.len()];
        let mut child = spawn(&move_args(&sim, pose));
        // Stalls while it runs: SIGSTOP for 50-500 ms, some 0.1-0.6 s apart.
        let mut stalls = 0;
        std::thread::sleep(Duration::from_millis(300 + rng.below(300) as u64));
        while running(&mut child) && stalls < 3 {
            let stall_ms = 50 + rng.below(451) as u64;
            signal(&child, libc::SIGSTOP);
            std::thread::sleep(Duration::from_millis(stall_ms));
            signal(&child, libc::SIGCONT);
            stalls += 1;
            tally.faults += 1;
            std::thread::sleep(Duration::from_millis(100 + rng.below(500) as u64));
        }
        let ended = wait(format!("move {pose} with {stalls} stall(s)"), child);
        let truth = sim.truth_after(sim.now_s() + 0.06);
        if ended.code == Some(0) {
            for l in ended.stdout.lines().filter(|l| l.contains("the loop stalled")) {
                if let Some(ms) = l.split("stalled ").nth(1).and_then(|r| r.split(' ').next()) {
                    longest_ridden_ms = longest_ridden_ms.max(ms.parse().unwrap_or(0.0));
                }
            }
        }
        // A stall is never blamed on a spool.
        assert!(!ended.stderr.contains("jammed"), "{ended:?}");
        judge(&mut tally, &ended, &truth, Some(&pose_deg(&hand, pose)));
    }
    let _ = writeln!(
        std::io::stderr(),
        "fault injection: the longest stall a move rode out: {longest_ridden_ms:.0} ms"
    );
    tally.finish("controller stalls over the pty");
}

#[test]
fn a_signal_at_any_instant_of_a_move_or_typing_ends_in_the_verified_safe_state() {
    let _machine = sharing_the_machine();
    let sim = TruthSim::start("fi-signal", &repo_path("sim/test-finger.ron"));
    let hand = finger();
    let mut rng = SplitMix64::new(0x0051_614e);
    let mut tally = Tally::default();
    let signals = [(libc::SIGTERM, 143), (libc::SIGINT, 130), (libc::SIGHUP, 129)];
    for k in 0..6 {
        let (sig, code) = signals[k % signals.len()];
        let pose = POSES[rng.below(POSES.len())];
        let typing = k % 2 == 1;
        let args: Vec<&str> = if typing {
            // Keys the one finger reaches: a text with nothing to type is refused before the bus.
            vec![
                "type",
                "thy",
                "--assign",
                "reach",
                "--hand",
                "hands/test-finger.ron",
                "--port",
                sim.sim.link_str(),
            ]
        } else {
            move_args(&sim, pose)
        };
        let mut child = spawn(&args);
        let at_ms = 150 + rng.below(1500) as u64;
        std::thread::sleep(Duration::from_millis(at_ms));
        let signalled = running(&mut child);
        if signalled {
            signal(&child, sig);
            // A second one while the safe state is entered does not cut it short.
            std::thread::sleep(Duration::from_millis(2));
            signal(&child, sig);
            tally.faults += 1;
        }
        let what = format!("{} signal {sig} at {at_ms} ms", if typing { "type" } else { "move" });
        let ended = wait(what, child);
        let truth = sim.truth_after(sim.now_s() + 0.06);
        if signalled && ended.code != Some(0) && ended.code != Some(3) {
            // Stopped by it: the shell's status for the signal, the hand safe (or NOT SAFE).
            assert!(ended.code == Some(code) || ended.code == Some(5) || ended.code.is_none(), "{ended:?}");
        }
        judge(&mut tally, &ended, &truth, (!typing).then(|| pose_deg(&hand, pose)).as_deref());
    }
    tally.finish("signals over the pty");
}

#[test]
fn the_simulator_killed_mid_move_is_reported_not_safe_with_every_servo() {
    let _machine = sharing_the_machine();
    let mut tally = Tally::default();
    let mut rng = SplitMix64::new(0xdead);
    for k in 0..2 {
        let sim = TruthSim::start(&format!("fi-kill-{k}"), &repo_path("sim/test-finger.ron"));
        let child = spawn(&move_args(&sim, "fist"));
        std::thread::sleep(Duration::from_millis(700 + rng.below(600) as u64));
        let truth_before = sim.truth_after(0.0);
        let mut sim = sim;
        sim.sim.kill();
        tally.faults += 1;
        let ended = wait(format!("move fist, simulator killed (run {k})"), child);
        tally.runs += 1;
        // Nothing answers any more: every servo is named as not known safe.
        assert_eq!(ended.code, Some(5), "{ended:?}");
        let line =
            ended.stderr.lines().find(|l| l.contains("NOT SAFE")).unwrap_or_else(|| panic!("{ended:?}"));
        for s in &truth_before.servos {
            assert!(line.contains(&format!("servo {} ", s.id)), "servo {} not named: {line}", s.id);
        }
        assert!(!ended.stdout.contains("safe: "), "{ended:?}");
        // The cause is the port, said at once, not a silence waited out servo by servo.
        assert!(ended.stderr.contains("error: the port") && ended.stderr.contains("is gone"), "{ended:?}");
        tally.not_safe_named += 1;
    }
    tally.finish("simulator killed over the pty");
}

#[test]
fn on_a_noisy_line_every_move_ends_reached_or_safe_and_never_in_a_false_claim() {
    let _machine = sharing_the_machine();
    let scenario = finger_scenario(
        "noisy",
        vec![Fault::CorruptBytes { probability: 0.01 }, Fault::DropBytes { probability: 0.01 }],
    );
    let sim = TruthSim::start("fi-noisy", &scenario);
    let hand = finger();
    let mut tally = Tally::default();
    for pose in ["fist", "open", "hook"] {
        let ended = wait(format!("move {pose} on a noisy line"), spawn(&move_args(&sim, pose)));
        tally.faults += 1;
        let truth = sim.truth_after(sim.now_s() + 0.06);
        judge(&mut tally, &ended, &truth, Some(&pose_deg(&hand, pose)));
    }
    let _ = std::fs::remove_file(&scenario);
    tally.finish("1 % of reply bytes corrupted and 1 % dropped, over the pty");
}

/// In-process: the simulated bus behind a transport that stalls (the controller not run
/// for 50-500 ms: nothing goes out meanwhile, the servos' clock runs on) and raises the
/// stop flag at one random write.
mod in_process {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::Duration;

    use crate::support::tampered::{Tamper, Tampered};
    use crate::support::true_spools::true_spool;
    use tendon::bus::{Transport, TransportError};
    use tendon::control::fault::FaultKind;
    use tendon::control::run::{Controller, LoopOptions};
    use tendon::control::safe_state::{Found, SafeReport};
    use tendon::control::ControlError;
    use tendon::dynamixel::{Client, ClientConfig};
    use tendon::sim::faults::{Fault, FaultInjector, SplitMix64};
    use tendon::sim::tendon_plant::TendonPlant;
    use tendon::sim::{Scenario, SimBus};
    use tendon::spool::MeasuredSpool;

    use super::{finger, repo_path, Tally, TRUTH_TOLERANCE_DEG};

    /// A controller not run for a while (a stall before a write), a stop flag set at one
    /// write, or a panic in the middle of one.
    struct Faulty {
        rng: SplitMix64,
        stall_chance: f64,
        stop_at_write: Option<u64>,
        stop: &'static AtomicBool,
        writes: u64,
        stalls: u32,
        /// A bug in the controller, as it would show: a panic in the middle of a write.
        panic_at_write: Option<u64>,
    }

    impl Tamper for Faulty {
        fn write(&mut self, bus: &mut SimBus, _: &[u8], _: &mut Vec<u8>) -> Result<bool, TransportError> {
            self.writes += 1;
            if self.panic_at_write == Some(self.writes) {
                panic!("injected panic at write {}", self.writes);
            }
            if self.stop_at_write == Some(self.writes) {
                self.stop.store(true, Ordering::SeqCst);
            }
            if self.stall_chance > 0.0 && self.rng.next_f64() < self.stall_chance {
                self.stalls += 1;
                let stall = Duration::from_millis(50 + self.rng.below(451) as u64);
                bus.sleep(stall);
            }
            Ok(true)
        }
    }

    fn finger_bus() -> (SimBus, Vec<Option<MeasuredSpool>>) {
        let scenario = Scenario::load(&repo_path("sim/test-finger.ron")).unwrap();
        let plant = TendonPlant::for_scenario(&scenario).unwrap().unwrap();
        let hand = finger();
        let mut measured = vec![None; hand.tendon_count()];
        for t in plant.tendons() {
            let i = hand.tendon_index(&t.name).unwrap();
            measured[i] = Some(true_spool(t, 0.0));
        }
        (scenario.build_bus().unwrap(), measured)
    }

    /// Servos unsafe by the simulator's memory: torque on with more Goal Current than the
    /// report says it holds at (the default hold's where it says nothing of the servo).
    fn unsafe_by_truth(bus: &mut SimBus, safe: &SafeReport) -> Vec<u8> {
        let ids: Vec<u8> = bus.servos().iter().map(|s| s.id()).collect();
        ids.into_iter()
            .filter(|&id| {
                let said = safe.servos.iter().find(|s| s.id == id).and_then(|s| match s.found {
                    Found::Holding { goal_current_ma } => Some(goal_current_ma.round() as i64 + 1),
                    _ => None,
                });
                let s = bus.servo_mut(id).unwrap();
                s.torque_enabled()
                    && s.register_value("goal_current").unwrap().abs() > said.unwrap_or(super::HOLD_RAW_MAX)
            })
            .collect()
    }

    #[test]
    fn stalls_stops_and_a_noisy_line_on_the_virtual_clock_never_end_in_a_false_claim() {
        let hand = finger();
        let mut rng = SplitMix64::new(0x1f1f);
        let mut tally = Tally::default();
        let mut longest_ridden_s = 0.0f64;
        for run in 0..12u64 {
            let (mut bus, measured) = finger_bus();
            let noisy = run % 3 == 2;
            if noisy {
                bus.set_faults(FaultInjector::new(
                    run,
                    vec![Fault::CorruptBytes { probability: 0.01 }, Fault::DropBytes { probability: 0.01 }],
                ));
            }
            let stop: &'static AtomicBool = Box::leak(Box::new(AtomicBool::new(false)));
            let stop_at_write = (run % 3 == 1).then(|| 30 + rng.below(600) as u64);
            let faulty = Faulty {
                rng: SplitMix64::new(run),
                stall_chance: if run % 3 == 0 { 1.0 / 150.0 } else { 0.0 },
                stop_at_write,
                stop,
                writes: 0,
                stalls: 0,
                panic_at_write: None,
            };
            let transport = Tampered::new(bus, faulty);
            let config = ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() };
            let mut client = Client::with_config(transport, config);
            let pose = super::POSES[rng.below(super::POSES.len())];
            let target = hand.pose(pose).unwrap().to_vec();
            let what = format!("in-process run {run}: move {pose}");
            let options = LoopOptions::default();
            let mut controller = match Controller::start(&mut client, &hand, &measured, options) {
                Ok(c) => c,
                Err(e) => {
                    // The noisy line can defeat the start's pings (three tries each): then
                    // nothing was written, or what was is in the safe state read back.
                    tally.runs += 1;
                    tally.faults += 1;
                    let truly_unsafe = match e.safe_report() {
                        Some(safe) => unsafe_by_truth(&mut client.transport_mut().bus, safe),
                        None => unsafe_by_truth(
                            &mut client.transport_mut().bus,
                            &SafeReport::untouched(options.policy.safe_state),
                        ),
                    };
                    if !truly_unsafe.is_empty() {
                        tally
                            .false_claims
                            .push(format!("{what}: start failed ({e}), servos {truly_unsafe:?} left unsafe"));
                    }
                    continue;
                }
            };
            controller.set_stop_flag(stop);
            let (trajectory, _) = controller.plan_move(&target, 1.0).unwrap();
            let result = controller.run(&trajectory, &mut |_| Ok(()));
            let faults = controller.client().transport().stalls
                + u32::from(stop.load(std::sync::atomic::Ordering::SeqCst))
                + u32::from(noisy);
            tally.faults += faults;
            tally.runs += 1;
            let mut claim = |why: String| tally.false_claims.push(format!("{what}: {why}"));
            let safe = match &result {
                Ok(report) => {
                    longest_ridden_s = longest_ridden_s.max(report.longest_stall_s);
                    // "Reached" by the estimate: the plant's truth must agree.
                    let estimate_off = report
                        .estimated_rad
                        .iter()
                        .zip(trajectory.end_rad())
                        .map(|(e, t)| (e - t).abs().to_degrees())
                        .fold(0.0, f64::max);
                    if estimate_off <= 2.0 {
                        let truth = controller
                            .client()
                            .transport()
                            .bus
                            .tendon_plant()
                            .unwrap()
                            .joint_angles_rad()
                            .to_vec();
                        for ((j, q), t) in hand.joints.iter().zip(&truth).zip(trajectory.end_rad()) {
                            if (q - t).abs().to_degrees() > TRUTH_TOLERANCE_DEG {
                                claim(format!(
                                    "reached by the estimate, but {} is {:.2} deg by the truth, target {:.2}",
                                    j.name,
                                    q.to_degrees(),
                                    t.to_degrees()
                                ));
                            }
                        }
                    }
                    controller.finish()
                }
                Err(e) => match e.safe_report() {
                    Some(s) => s.clone(),
                    None => panic!("{what}: an error without a safe state: {e}"),
                },
            };
            let truly_unsafe = unsafe_by_truth(&mut client.transport_mut().bus, &safe);
            if safe.verified() {
                if truly_unsafe.is_empty() {
                    tally.verified += 1;
                } else {
                    claim(format!("said {safe}, but servos {truly_unsafe:?} are not"));
                }
            } else {
                let said: Vec<u8> = safe.unsafe_servos().map(|s| s.id).collect();
                if truly_unsafe.iter().all(|id| said.contains(id)) {
                    tally.not_safe_named += 1;
                } else {
                    claim(format!("said {safe}, but the truth has {truly_unsafe:?} unsafe"));
                }
            }
            if let Err(e @ ControlError::Fault { faults, .. }) = &result {
                // A spool off its goal is what reads as "jammed".
                assert!(
                    faults.iter().all(|f| !matches!(f.kind, FaultKind::NotFollowing { .. })),
                    "{what}: a stall is no jam: {e}"
                );
            }
        }
        let _ = std::io::Write::write_all(
            &mut std::io::stderr(),
            format!(
                "fault injection (in-process): the longest stall a move rode out: {:.0} ms\n",
                longest_ridden_s * 1e3
            )
            .as_bytes(),
        );
        tally.finish("stalls, stops and a noisy line, in-process");
    }

    #[test]
    fn a_panic_in_the_start_or_the_run_still_leaves_every_servo_safe_read_back() {
        let hand = finger();
        let mut tally = Tally::default();
        // Writes 12 and 30 fall in the start (pings, then each servo's set-up); 300 in the run.
        for at in [12u64, 30, 300] {
            let (bus, measured) = finger_bus();
            let stop: &'static AtomicBool = Box::leak(Box::new(AtomicBool::new(false)));
            let faulty = Faulty {
                rng: SplitMix64::new(at),
                stall_chance: 0.0,
                stop_at_write: None,
                stop,
                writes: 0,
                stalls: 0,
                panic_at_write: Some(at),
            };
            let transport = Tampered::new(bus, faulty);
            let config = ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() };
            let mut client = Client::with_config(transport, config);
            let what = format!("panic at write {at}");
            let result =
                Controller::start(&mut client, &hand, &measured, LoopOptions::default()).and_then(|mut c| {
                    let (t, _) = c.plan_move(hand.pose("fist").unwrap(), 1.0)?;
                    c.run(&t, &mut |_| Ok(()))
                });
            tally.runs += 1;
            tally.faults += 1;
            let Err(ControlError::Panicked { safe, message }) = &result else {
                panic!("{what}: not caught as a panic: {result:?}")
            };
            assert!(message.contains("injected panic"), "{what}: {message}");
            let truly_unsafe = unsafe_by_truth(&mut client.transport_mut().bus, safe);
            if safe.verified() && truly_unsafe.is_empty() {
                tally.verified += 1;
            } else {
                tally.false_claims.push(format!("{what}: said {safe}, truth unsafe {truly_unsafe:?}"));
            }
        }
        // And one in the planning between the start and the run (a command's own code).
        let (bus, measured) = finger_bus();
        let mut client = Client::with_config(
            bus,
            ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() },
        );
        let mut controller =
            Controller::start(&mut client, &hand, &measured, LoopOptions::default()).unwrap();
        let result: Result<(), ControlError> = controller.guard(|_| panic!("injected panic in the planning"));
        tally.runs += 1;
        tally.faults += 1;
        let Err(ControlError::Panicked { safe, .. }) = &result else { panic!("not caught: {result:?}") };
        let truly_unsafe = unsafe_by_truth(client.transport_mut(), safe);
        if safe.verified() && truly_unsafe.is_empty() {
            tally.verified += 1;
        } else {
            tally
                .false_claims
                .push(format!("panic in the planning: said {safe}, truth unsafe {truly_unsafe:?}"));
        }
        tally.finish("a panic in the start, the planning or the run, in-process");
    }
}

#[test]
fn the_readme_pose_sequence_under_cpu_load_reaches_or_says_the_true_cause() {
    let _machine = MACHINE.write().unwrap_or_else(|e| e.into_inner());
    // Two busy loops, one per core, for as long as the sequence runs.
    let busy = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let spinners: Vec<_> = (0..2)
        .map(|_| {
            let busy = busy.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while busy.load(std::sync::atomic::Ordering::Relaxed) {
                    x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
                    std::hint::black_box(x);
                }
            })
        })
        .collect();
    let sim = TruthSim::start("fi-load", &repo_path("sim/test-finger.ron"));
    let hand = finger();
    let mut tally = Tally::default();
    let mut reached = 0;
    let mut stopped = Vec::new();
    for pose in ["open", "hook", "open", "fist", "point", "hook", "rest", "fist", "open"] {
        let ended = wait(format!("move {pose} under load"), spawn(&move_args(&sim, pose)));
        tally.faults += 1;
        let truth = sim.truth_after(sim.now_s() + 0.06);
        judge(&mut tally, &ended, &truth, Some(&pose_deg(&hand, pose)));
        if ended.code == Some(0) {
            reached += 1;
        } else {
            // Not reached, or stopped: never a stall blamed on a spool, always the hand safe.
            assert!(!ended.stderr.contains("jammed"), "{ended:?}");
            // 1: a servo did not answer the start in time (the machine too loaded to run
            // the simulator), named, with nothing written (the truth is checked above).
            let start_unanswered = ended.code == Some(1) && ended.stderr.contains("no reply from ID");
            assert!(matches!(ended.code, Some(3) | Some(4)) || start_unanswered, "{ended:?}");
            stopped.push(
                ended
                    .stderr
                    .lines()
                    .find(|l| l.starts_with("error") || l.starts_with("not reached"))
                    .unwrap_or("")
                    .to_string(),
            );
        }
    }
    busy.store(false, std::sync::atomic::Ordering::Relaxed);
    for s in spinners {
        s.join().unwrap();
    }
    let _ = writeln!(
        std::io::stderr(),
        "fault injection (CPU load): {reached} of 9 poses reached; the others: {stopped:?}"
    );
    tally.finish("the README's pose sequence with two busy loops on the two cores");
}

#[test]
fn a_signal_at_any_instant_of_a_calibration_loses_no_good_tendon_and_ends_torque_off() {
    let _machine = sharing_the_machine();
    let sim = TruthSim::start("fi-calibrate", &repo_path("sim/test-finger.ron"));
    let mut rng = SplitMix64::new(0xca1b);
    let mut tally = Tally::default();
    let dir = std::env::temp_dir().join(format!("tendon-fi-calib-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("test-finger.ron");
    // A good calibration to keep: the shipped one, every tendon Ok.
    std::fs::copy(repo_path("calib/test-finger.ron"), &out).unwrap();
    let good = |path: &Path| -> Vec<String> {
        let file = tendon::calib::file::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        file.tendons.iter().filter(|t| t.measured().is_some()).map(|t| t.tendon.clone()).collect()
    };
    let before = good(&out);
    assert_eq!(before.len(), 5);
    for (k, sig) in [libc::SIGTERM, libc::SIGINT, libc::SIGHUP].into_iter().enumerate() {
        let mut child = spawn(&[
            "calibrate",
            "--hand",
            "hands/test-finger.ron",
            "--port",
            sim.sim.link_str(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let at_ms = 300 + rng.below(6000) as u64;
        std::thread::sleep(Duration::from_millis(at_ms));
        if running(&mut child) {
            signal(&child, sig);
            tally.faults += 1;
        }
        let ended = wait(format!("calibrate, signal {sig} at {at_ms} ms (run {k})"), child);
        let truth = sim.truth_after(sim.now_s() + 0.06);
        judge(&mut tally, &ended, &truth, None);
        let after = good(&out);
        let missing: Vec<&String> = before.iter().filter(|t| !after.contains(t)).collect();
        if !missing.is_empty() {
            tally.data_lost += missing.len();
            tally.false_claims.push(format!("{}: good tendons lost {missing:?}", ended.what));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    tally.finish("signals during calibration over the pty");
}

#[test]
fn a_closed_stdout_does_not_leave_the_hand_energised() {
    let _machine = sharing_the_machine();
    let sim = TruthSim::start("fi-stdout", &repo_path("sim/test-finger.ron"));
    let mut tally = Tally::default();
    let mut child = spawn(&move_args(&sim, "fist"));
    // The reader goes away (`tendon move ... | head -0`): the command's printing fails.
    drop(child.stdout.take());
    tally.faults += 1;
    let ended = wait("move fist, stdout closed".into(), child);
    tally.runs += 1;
    let truth = sim.truth_after(sim.now_s() + 0.06);
    // Nothing printed can say what it held: the pose hold is far below the moving Goal
    // Currents (194-400 mA here), which a skipped safe state would have left.
    let energised: Vec<u8> = truth.servos.iter().filter(|s| !s.is_safe(100)).map(|s| s.id).collect();
    if energised.is_empty() {
        tally.verified += 1;
    } else {
        tally.false_claims.push(format!("{}: servos {energised:?} left energised ({ended:?})", ended.what));
    }
    tally.finish("stdout closed under a move, over the pty");
}
