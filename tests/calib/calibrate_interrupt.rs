//! Calibration that ends early or over a file that already holds good measurements, on
//! the one-finger rig's tendon plant: a stop flag set mid-drive, a link that dies as a
//! killed process's would, a panic, a failing tendon, an output file that cannot take the
//! result. However a run ends its servos end torque off (read back) or the run says they
//! are not; no good measurement is ever lost; the run after a stopped or killed one
//! returns the hand to its rest pose and measures every tendon again.

use crate::support::paths::repo_path;

use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::support::tampered::{Tamper, Tampered};
use tendon::bus::{Instant, Transport, TransportError};
use tendon::calib::file as calib_file;
use tendon::calib::procedure::{calibrate, CalibrateOptions, CalibrationRun, Progress, RunStop};
use tendon::calib::{CalibError, CalibStatus, Recorded};
use tendon::control::safe_state::Found;
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::dynamixel::{Client, Protocol};
use tendon::hand::Hand;
use tendon::sim::{Scenario, SimBus};

fn finger() -> Hand {
    Hand::load(repo_path("hands/test-finger.ron")).unwrap()
}

fn finger_scenario() -> Scenario {
    Scenario::load(&repo_path("sim/test-finger.ron")).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tendon-calib-interrupt-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// What the wire does once its countdown of writes runs out.
#[derive(Clone, Copy)]
enum Then {
    /// The link goes dead, as a killed controller's does: the servos keep what they had.
    Die,
    /// The stop flag is set, as a signal would.
    Stop(&'static AtomicBool),
}

/// A countdown of host writes, armed from a test's progress callback; when it acts it
/// notes the time.
struct Wire {
    countdown: Rc<Cell<Option<u32>>>,
    then: Then,
    acted_at: Rc<Cell<Option<Duration>>>,
    dead: bool,
}

fn gone() -> TransportError {
    TransportError::Disconnected { port: "wire".into() }
}

impl Tamper for Wire {
    fn write(&mut self, bus: &mut SimBus, _: &[u8], _: &mut Vec<u8>) -> Result<bool, TransportError> {
        if self.dead {
            return Err(gone());
        }
        match self.countdown.get() {
            Some(0) => {
                self.countdown.set(None);
                self.acted_at.set(Some(bus.now().0));
                match self.then {
                    Then::Die => {
                        self.dead = true;
                        return Err(gone());
                    }
                    Then::Stop(flag) => flag.store(true, Ordering::SeqCst),
                }
            }
            Some(n) => self.countdown.set(Some(n - 1)),
            None => {}
        }
        Ok(true)
    }
    fn read(&mut self, bus: &mut SimBus, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        if self.dead {
            return Err(gone());
        }
        bus.read(buf, deadline)
    }
}

struct Rig {
    client: Client<Tampered<Wire>>,
    countdown: Rc<Cell<Option<u32>>>,
    acted_at: Rc<Cell<Option<Duration>>>,
}

fn rig(scenario: &Scenario, then: Then) -> Rig {
    let countdown = Rc::new(Cell::new(None));
    let acted_at = Rc::new(Cell::new(None));
    let wire = Wire { countdown: countdown.clone(), then, acted_at: acted_at.clone(), dead: false };
    let mut client = Client::new(Tampered::new(scenario.build_bus().unwrap(), wire), Protocol::V2);
    client.config_mut().return_delay_us = 0;
    Rig { client, countdown, acted_at }
}

fn bus(rig: &mut Rig) -> &mut SimBus {
    &mut rig.client.transport_mut().bus
}

fn options(out: &Path) -> CalibrateOptions {
    CalibrateOptions { out: Some(out.to_owned()), ..CalibrateOptions::default() }
}

/// The tendons the file holds a good measurement of.
fn good_in_file(out: &Path) -> Vec<String> {
    match calib_file::load_if_present(out).unwrap() {
        Some(f) => f.tendons.iter().filter(|t| t.measured().is_some()).map(|t| t.tendon.clone()).collect(),
        None => Vec::new(),
    }
}

/// Every tendon measured within 0.2 mm of its true zero offset and 1 % of its radius.
fn assert_accurate(rig: &mut Rig, run: &CalibrationRun, label: &str) {
    assert_eq!(run.tendons.len(), 5, "{label}");
    for t in &run.tendons {
        assert_eq!(t.calib.status, CalibStatus::Ok, "{label}: {}: {:?}", t.calib.tendon, t.calib.status);
        let m = t.calib.measured().unwrap();
        let frame = bus(rig).servo_mut(t.calib.servo_id).unwrap().count_frame_ticks();
        let truth = bus(rig).tendon_plant().unwrap().tendon(&t.calib.tendon).unwrap().clone();
        let zero_mm = (f64::from(m.zero_offset_ticks) - (truth.taut_ticks() + frame)).abs()
            * truth.radius_mm
            * RAD_PER_PULSE;
        let radius_pct = (m.radius_mm / truth.radius_mm - 1.0).abs() * 100.0;
        assert!(
            zero_mm < 0.2 && radius_pct < 1.0,
            "{label}: {}: {zero_mm:.3} mm, {radius_pct:.3} %",
            t.calib.tendon
        );
    }
}

fn assert_all_torque_off(rig: &mut Rig, label: &str) {
    for id in 1..=5u8 {
        assert!(!bus(rig).servo_mut(id).unwrap().torque_enabled(), "{label}: servo {id} still torque-on");
    }
}

/// A full run, checking at each saved tendon that the file has not lost a good one.
fn full_run(rig: &mut Rig, out: &Path, label: &str) -> CalibrationRun {
    let before = good_in_file(out);
    let mut lost = Vec::new();
    let mut on = |p: &Progress| {
        if p.stage == "done" {
            let now = good_in_file(out);
            lost.extend(before.iter().filter(|t| !now.contains(t)).cloned());
        }
    };
    let run = calibrate(&mut rig.client, &finger(), &options(out), &mut on)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    assert!(lost.is_empty(), "{label}: good measurements lost mid-run: {lost:?}");
    assert!(run.safe.verified(), "{label}: {}", run.safe);
    // Servo order follows the hand's tendons, not the IDs.
    let mut found: Vec<(u8, &Found)> = run.safe.servos.iter().map(|s| (s.id, &s.found)).collect();
    found.sort_by_key(|&(id, _)| id);
    assert_eq!(found, (1..=5).map(|id| (id, &Found::TorqueOff)).collect::<Vec<_>>(), "{label}: {}", run.safe);
    assert_all_torque_off(rig, label);
    run
}

#[test]
fn a_stop_flag_set_mid_drive_stops_the_run_torque_off_and_the_next_run_measures_every_tendon() {
    static STOP: AtomicBool = AtomicBool::new(false);
    let dir = scratch("flag");
    let out = dir.join("test-finger.ron");
    let mut rig = rig(&finger_scenario().with_plant_seed(6), Then::Stop(&STOP));
    let first = full_run(&mut rig, &out, "first run");
    assert_accurate(&mut rig, &first, "first run");
    assert_eq!(good_in_file(&out).len(), 5);

    // Stop in the middle of the third tendon's known poses, between two writes of a drive.
    let countdown = rig.countdown.clone();
    let mut on = |p: &Progress| {
        if p.stage == "known poses" && p.index == 2 {
            countdown.set(Some(40));
        }
    };
    let options = CalibrateOptions { stop: Some(&STOP), ..options(&out) };
    let err = calibrate(&mut rig.client, &finger(), &options, &mut on).unwrap_err();
    let CalibError::Stopped { stop: RunStop::Interrupted(_), run } = err else { panic!("{err}") };
    let stopped_at = rig.acted_at.get().expect("the flag was set mid-run");
    let stopped_for = rig.client.transport().now().0 - stopped_at;
    // The readings wait seconds at a time: a run that looked only between tendons or
    // between waits would take that long.
    assert!(stopped_for < Duration::from_millis(300), "stopped {stopped_for:?} after the flag");
    let names: Vec<&str> = run.tendons.iter().map(|t| t.calib.tendon.as_str()).collect();
    assert_eq!(names, ["fdp", "fds"]);
    assert_eq!(run.unfinished, ["edc", "radial_interosseous", "ulnar_interosseous"]);
    assert!(run.safe.verified(), "{}", run.safe);
    assert!(run.safe.servos.iter().all(|s| s.found == Found::TorqueOff));
    assert_all_torque_off(&mut rig, "stopped run");
    assert_eq!(good_in_file(&out).len(), 5, "the stopped run kept every good tendon");

    // The next run first pays out what holds the finger (stopped here, before it measures):
    // the finger is back at its rest pose, no tendon pulling.
    STOP.store(false, Ordering::SeqCst);
    rig.client.transport_mut().sleep(Duration::from_secs(2));
    let countdown = rig.countdown.clone();
    let mut on = |p: &Progress| {
        if p.stage == "taut search at the reference pose" && p.index == 0 {
            countdown.set(Some(0));
        }
    };
    let err = calibrate(&mut rig.client, &finger(), &options, &mut on).unwrap_err();
    let CalibError::Stopped { run, .. } = err else { panic!("{err}") };
    assert!(run.tendons.is_empty() && run.safe.verified(), "{run:?}");
    let plant = bus(&mut rig).tendon_plant().unwrap();
    let rest = finger().rest_pose();
    for (j, (q, r)) in plant.joint_angles_rad().iter().zip(&rest).enumerate() {
        assert!((q - r).abs() < 0.01, "joint {j} at {q:.3} rad, rest {r:.3}; released {:?}", run.released);
    }
    assert!(plant.tensions_n().iter().all(|&t| t < 0.05), "{:?}", plant.tensions_n());
    assert_eq!(good_in_file(&out).len(), 5);

    STOP.store(false, Ordering::SeqCst);
    let again = full_run(&mut rig, &out, "run after the stop");
    assert_accurate(&mut rig, &again, "run after the stop");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_killed_midway_leaves_the_next_run_to_release_the_hand_and_measure_every_tendon() {
    let dir = scratch("killed");
    let out = dir.join("test-finger.ron");
    let mut rig = rig(&finger_scenario(), Then::Die);
    full_run(&mut rig, &out, "first run");

    // The link dies while the superficial flexor's antagonists hold the finger: the
    // servos stay torque-on, tendons wound in, the finger off its rest pose.
    let countdown = rig.countdown.clone();
    let mut on = |p: &Progress| {
        if p.stage == "known poses" && p.index == 1 {
            countdown.set(Some(150));
        }
    };
    let err = calibrate(&mut rig.client, &finger(), &options(&out), &mut on).unwrap_err();
    let CalibError::Stopped { stop: RunStop::Bus(_), run } = err else { panic!("{err}") };
    // Nothing could be read back: the run says so, servo by servo.
    assert!(!run.safe.verified());
    assert!(
        run.safe.servos.iter().all(|s| matches!(s.found, Found::NoAnswer { .. })),
        "every servo's state unknown: {}",
        run.safe
    );
    assert_eq!(run.safe.unsafe_servos().next().map(|s| s.id), Some(1), "{}", run.safe);
    let plant = bus(&mut rig).tendon_plant().unwrap();
    let flexed = plant.joint_angles_rad().iter().any(|q| q.abs() > 0.1);
    let pulling = plant.tensions_n().iter().any(|&t| t > 5.0);
    assert!(flexed && pulling, "the finger is left held off its rest pose: {:?}", plant.joint_angles_rad());
    assert_eq!(good_in_file(&out).len(), 5);

    // The controller comes back on the same servos.
    rig.client.transport_mut().dead = false;
    rig.client.transport_mut().sleep(Duration::from_secs(2));
    let saved = std::fs::read_to_string(&out).unwrap();
    let again = full_run(&mut rig, &out, "run after the kill");
    eprintln!("released: {:?}", again.released);
    assert!(!again.released.is_empty(), "the wound-in tendons were paid out first");
    assert!(again.released.iter().all(|r| !r.still_pulling), "{:?}", again.released);
    assert_accurate(&mut rig, &again, "run after the kill");
    // Its backup is the file as it was before it started, not its own previous save.
    let bak = std::fs::read_to_string(dir.join("test-finger.ron.bak")).unwrap();
    assert_eq!(bak, saved);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_panic_in_the_run_still_turns_every_servo_off() {
    let mut rig = rig(&finger_scenario().with_plant_seed(2), Then::Die);
    let mut on = |p: &Progress| {
        if p.stage == "known poses" && p.index == 1 {
            panic!("injected by the test");
        }
    };
    let err = calibrate(&mut rig.client, &finger(), &CalibrateOptions::default(), &mut on).unwrap_err();
    let CalibError::Stopped { stop: RunStop::Panicked(message), run } = err else { panic!("{err}") };
    assert!(message.contains("injected"), "{message}");
    assert!(run.safe.verified(), "{}", run.safe);
    assert_eq!(run.tendons.len(), 1);
    assert_all_torque_off(&mut rig, "after a panic");
}

#[test]
fn a_failed_tendon_keeps_its_earlier_good_measurement_in_use() {
    let dir = scratch("keep");
    let out = dir.join("test-finger.ron");
    let mut good = rig(&finger_scenario().with_plant_seed(7), Then::Die);
    full_run(&mut good, &out, "first run");
    let before = calib_file::load(&out).unwrap();
    let before_text = std::fs::read_to_string(&out).unwrap();

    // The same rig with its superficial flexor snapped.
    let mut scenario = finger_scenario().with_plant_seed(7);
    scenario.faults.push(tendon::sim::faults::Fault::TendonSnap { id: 5, at_s: 0.0 });
    let mut snapped = rig(&scenario, Then::Die);
    let run = calibrate(&mut snapped.client, &finger(), &options(&out), &mut |_| {}).unwrap();
    let fds = run.tendons.iter().find(|t| t.calib.tendon == "fds").unwrap();
    assert!(fds.calib.measured().is_none());
    assert!(matches!(fds.recorded, Some(Recorded::KeptEarlier { .. })), "{:?}", fds.recorded);
    let after = calib_file::load(&out).unwrap();
    let kept = after.tendon("fds").unwrap();
    assert_eq!(kept.status, CalibStatus::Ok);
    assert_eq!(kept.measured(), before.tendon("fds").unwrap().measured(), "the earlier value stays in use");
    let failure = kept.last_failure.as_ref().expect("the failure is recorded beside it");
    assert!(failure.reason.contains("never taut"), "{}", failure.reason);
    assert_eq!(good_in_file(&out).len(), 5);
    // Five saves in the run; the backup is the file before it.
    assert_eq!(std::fs::read_to_string(dir.join("test-finger.ron.bak")).unwrap(), before_text);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_output_file_that_cannot_take_the_result_is_refused_before_anything_is_sent() {
    let dir = scratch("refuse");
    let hand = finger();
    let refused = |out: PathBuf| {
        let mut rig = rig(&finger_scenario(), Then::Die);
        let err = calibrate(&mut rig.client, &hand, &options(&out), &mut |_| {}).unwrap_err();
        assert_eq!(bus(&mut rig).packets_heard(), 0, "{err}: nothing reaches the bus");
        err
    };
    let corrupt = dir.join("corrupt.ron");
    let text = "(\n    hand: \"test-finger\",\n    date: 12,\n";
    std::fs::write(&corrupt, text).unwrap();
    match refused(corrupt.clone()) {
        CalibError::CorruptTarget { problem, .. } => {
            assert!(
                matches!(*problem, CalibError::Parse(tendon::ron_file::FileParseError { line: 3, .. })),
                "{problem}"
            )
        }
        other => panic!("{other}"),
    }
    assert_eq!(std::fs::read_to_string(&corrupt).unwrap(), text, "left as it was");

    let other_hand = dir.join("other.ron");
    let mut file = calib_file::load(&repo_path("calib/robot-hand.ron")).unwrap();
    file.tendons.truncate(1);
    calib_file::save(&other_hand, &file, Default::default()).unwrap();
    assert!(matches!(refused(other_hand), CalibError::HandMismatch { .. }));

    let blocked = dir.join("a-file");
    std::fs::write(&blocked, "").unwrap();
    assert!(matches!(refused(blocked.join("test-finger.ron")), CalibError::Io { .. }));
    let _ = std::fs::remove_dir_all(&dir);
}
