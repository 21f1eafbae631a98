//! Creep: a tendon that gained slack after its calibration (2 mm more hidden in the deep
//! flexor at the next power-on) is noticed by the next move (here it ends slack-faulted: the
//! notice names the tendon, at least how much, and what to do), the quick re-zero
//! (`tendon calibrate --quick`) measures the 2 mm, and the same rig then moves without a
//! fault or the notice. A move right after the calibration says nothing of slack.

use crate::support::paths::repo_path;

use tendon::bus::Transport;
use tendon::calib::file as calib_file;
use tendon::calib::procedure::{calibrate, CalibrateOptions};
use tendon::calib::select::{self, SelectOptions};
use tendon::calib::MeasuredOver;
use tendon::control::run::{Controller, CycleView, LoopOptions};
use tendon::control::ControlError;
use tendon::dynamixel::{Client, ClientConfig};
use tendon::hand::Hand;
use tendon::sim::{Scenario, SimBus};
use tendon::spool::MeasuredSpool;

fn finger() -> Hand {
    Hand::load(repo_path("hands/test-finger.ron")).unwrap()
}

/// The listed one-finger scenario (every spool 3 mm short of taut at power-on) with
/// `extra_mm` more slack hidden in the deep flexor.
fn rig(extra_mm: f64) -> Client<SimBus> {
    let mut scenario = Scenario::load(&repo_path("sim/test-finger.ron")).unwrap();
    for spool in &mut scenario.plant.as_mut().unwrap().spools {
        if spool.tendon.as_deref() == Some("fdp") {
            spool.slack_mm += extra_mm;
        }
    }
    let config = ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() };
    Client::with_config(scenario.build_bus().unwrap(), config)
}

fn spools(path: &std::path::Path, hand: &Hand) -> Vec<Option<MeasuredSpool>> {
    let file = calib_file::load(path).unwrap();
    let options = SelectOptions { port: Some(MeasuredOver::PseudoTerminal), ..SelectOptions::default() };
    select::for_hand(&file, path, hand, &options).unwrap().measured
}

fn ignore(_: &CycleView<'_>) -> Result<(), ControlError> {
    Ok(())
}

/// The notices of a move to `pose` that say a tendon gained slack.
fn slack_notices(
    client: &mut Client<SimBus>,
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    pose: &str,
) -> (bool, Vec<String>) {
    let options = LoopOptions { settle_s: 0.5, ..LoopOptions::default() };
    let want = hand.pose(pose).unwrap();
    let mut controller = Controller::start(&mut *client, hand, measured, options).unwrap();
    let (trajectory, _) = controller.plan_move(want, 1.0).unwrap();
    let outcome = controller.run(&trajectory, &mut ignore);
    let ended = outcome.is_ok();
    let notices = match outcome {
        Ok(report) => report.notices,
        // A fault ends the move; its notices are still there.
        Err(e) => {
            eprintln!("the move ended in a fault: {e}");
            controller.take_notices()
        }
    };
    drop(controller);
    eprintln!("move notices: {notices:?}");
    client.transport_mut().sleep(std::time::Duration::from_millis(300));
    (ended, notices.into_iter().filter(|n| n.contains("gained")).collect())
}

/// A fresh scratch directory and the calibration file in it.
fn scratch(label: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("{label}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("test-finger.ron");
    (dir, out)
}

/// A run saved to `out`, over the simulator's pty, full or `quick`.
fn over_pty(out: &std::path::Path, quick: bool) -> CalibrateOptions {
    CalibrateOptions {
        out: Some(out.to_owned()),
        measured_over: MeasuredOver::PseudoTerminal,
        quick,
        ..CalibrateOptions::default()
    }
}

#[test]
fn slack_gained_since_calibration_is_noticed_and_a_quick_re_zero_clears_it() {
    let (dir, out) = scratch("tendon-calib-creep");
    let hand = finger();
    let options = |quick| over_pty(&out, quick);
    // Calibrated as the rig was; a move right after says nothing of slack.
    let mut fresh = rig(0.0);
    calibrate(&mut fresh, &hand, &options(false), &mut |_| {}).unwrap();
    let (ended, quiet) = slack_notices(&mut fresh, &hand, &spools(&out, &hand), "open");
    assert!(ended, "the calibrated rig moves");
    assert!(quiet.is_empty(), "a false alarm on the calibrated rig: {quiet:?}");

    // Powered on again after the deep flexor crept by 2 mm.
    let mut crept = rig(2.0);
    let (_, said) = slack_notices(&mut crept, &hand, &spools(&out, &hand), "open");
    eprintln!("after 2 mm of creep: {said:?}");
    assert_eq!(said.len(), 1, "{said:?}");
    let line = &said[0];
    assert!(line.contains("fdp (servo 1)") && line.contains("tendon calibrate --quick"), "{line}");
    // The move ends slack-faulted, the tendon slack: how much is at least what the tensions
    // show; the quick re-zero measures it.
    let mm: f64 = line.split(" mm of slack").next().unwrap().rsplit(' ').next().unwrap().parse().unwrap();
    assert!(line.contains("at least") && mm > 0.0 && mm <= 2.2, "{line}");

    // Re-zeroed: the same rig moves without the notice.
    let run = calibrate(&mut crept, &hand, &options(true), &mut |_| {}).unwrap();
    let fdp = run.tendons.iter().find(|t| t.calib.tendon == "fdp").unwrap();
    let shift_mm = f64::from(fdp.rezero_shift_ticks.unwrap()) * 8.21 * tendon::spool::RAD_PER_TICK;
    assert!((shift_mm - 2.0).abs() < 0.2, "the re-zero measured {shift_mm:.2} mm of gained slack");
    let (ended, after) = slack_notices(&mut crept, &hand, &spools(&out, &hand), "open");
    assert!(ended, "the re-zeroed rig moves");
    assert!(after.is_empty(), "still noticed after the quick re-zero: {after:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_shipped_creep_scenario_is_noticed_and_cleared_by_a_quick_re_zero() {
    // sim/test-finger-creep.ron: the deep flexor and the radial interosseous 1.5 mm longer
    // since calibration, and creeping on under tension.
    let (dir, out) = scratch("tendon-calib-creep-shipped");
    let hand = finger();
    let options = |quick| over_pty(&out, quick);
    calibrate(&mut rig(0.0), &hand, &options(false), &mut |_| {}).unwrap();
    let scenario = Scenario::load(&repo_path("sim/test-finger-creep.ron")).unwrap();
    let config = ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() };
    let mut crept = Client::with_config(scenario.build_bus().unwrap(), config);
    let (_, said) = slack_notices(&mut crept, &hand, &spools(&out, &hand), "open");
    eprintln!("shipped creep scenario: {said:?}");
    assert!(
        said.iter().any(|l| l.contains("tendon fdp") || l.contains("tendon radial_interosseous")),
        "{said:?}"
    );
    let run = calibrate(&mut crept, &hand, &options(true), &mut |_| {}).unwrap();
    for t in &run.tendons {
        eprintln!("re-zero: {}: {:?} ticks", t.calib.tendon, t.rezero_shift_ticks);
    }
    let (ended, after) = slack_notices(&mut crept, &hand, &spools(&out, &hand), "open");
    assert!(ended && after.is_empty(), "after the quick re-zero: ended {ended}, {after:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
