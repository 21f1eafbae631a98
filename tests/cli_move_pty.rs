//! `tendon move` end to end, as a user runs it: `tendon sim` on a pty with the one-finger
//! rig, its spools powered on a few mm short of taut at the rest pose, and one `tendon move`
//! process per pose, each taking `calib/test-finger.ron` (what calibration measured on this
//! scenario) by default, each ending with "reached". The second and later moves start where
//! the one before left the finger, with its Bus Watchdog tripped.

mod pty_support;

use pty_support::{repo_path, tendon, SimProcess};
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::sim::tendon_plant::TendonPlant;
use tendon::sim::Scenario;

/// The shipped scenario with every spool starting `short_mm` of tendon short of taut.
fn scenario_near_taut(short_mm: f64) -> std::path::PathBuf {
    let mut scenario = Scenario::load(&repo_path("sim/test-finger.ron")).unwrap();
    let plant = TendonPlant::for_scenario(&scenario).unwrap().unwrap();
    for t in plant.tendons() {
        let spec = scenario.servos.iter_mut().find(|s| s.id == t.servo_id).unwrap();
        let ticks = t.taut_ticks() - t.direction() * short_mm / (t.radius_mm * RAD_PER_PULSE);
        spec.initial_angle_deg = Some((ticks * RAD_PER_PULSE).to_degrees());
    }
    let hand = repo_path("hands/test-finger.ron");
    scenario.plant.as_mut().unwrap().hand = Some(hand.to_str().unwrap().to_owned());
    let path = std::env::temp_dir().join(format!("tendon-cli-move-{}.ron", std::process::id()));
    std::fs::write(&path, ron::ser::to_string_pretty(&scenario, Default::default()).unwrap()).unwrap();
    path
}

#[test]
fn each_tendon_move_reaches_its_pose_over_the_pty() {
    let scenario = scenario_near_taut(3.0);
    let sim = SimProcess::start_path("cli-move", &scenario, &[]);
    for pose in ["fist", "point", "hook", "open"] {
        let (ok, out, err) =
            tendon(&["move", "--hand", "hands/test-finger.ron", "--port", sim.link_str(), "--pose", pose]);
        assert!(ok, "move to {pose}: {out}\n{err}");
        assert!(err.contains("calibration: calib/test-finger.ron"), "{err}");
        assert!(out.contains("reached: every joint within"), "move to {pose}: {out}");
    }
    // A target past a joint limit is clamped before anything is sent, and still reached.
    let (ok, out, err) = tendon(&[
        "move",
        "--hand",
        "hands/test-finger.ron",
        "--port",
        sim.link_str(),
        "--joints",
        "index.pip=130",
    ]);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("clamped") && out.contains("reached"), "{out}");
    let _ = std::fs::remove_file(&scenario);
}
