//! The bus is the hand it should be, over the pty, as a user runs `tendon move`: a hand file
//! for another rig is refused on the robot hand's bus before anything is written; a servo of
//! another model than the firmware config says is refused; a calibration that does not fit
//! the hand (a tendon on another servo, an implausible radius, a failed tendon) is refused by
//! name, and used with those tendons nominal only when `--allow-uncalibrated` says so.

use crate::support::paths::repo_path;
use crate::support::sim_process::{tendon, tendon_exit, SimProcess};
use tendon::calib::{CalibStatus, SaveOptions};

/// `tendon move` on `sim` with `args`: (exit code, stdout, stderr).
fn move_on(sim: &SimProcess, args: &[&str]) -> (Option<i32>, String, String) {
    tendon_exit(&[&["move", "--port", sim.link_str()], args].concat())
}

/// A register of servo `id` read back through `tendon read`.
fn read(sim: &SimProcess, baud: &str, id: &str, register: &str) -> String {
    let (ok, out, err) = tendon(&["read", "--port", sim.link_str(), "--baud", baud, id, register]);
    assert!(ok, "{err}");
    out
}

#[test]
fn a_hand_file_for_another_rig_is_refused_on_the_robot_hands_bus_and_nothing_is_written() {
    let sim = SimProcess::start("cli-identity-other-hand", "sim/robot-hand.ron", &[]);
    let before: Vec<String> = ["torque_enable", "goal_current", "bus_watchdog"]
        .iter()
        .map(|r| read(&sim, "3000000", "1", r))
        .collect();
    let (code, out, err) =
        move_on(&sim, &["--hand", "hands/test-finger.ron", "--baud", "3000000", "--pose", "fist"]);
    assert_eq!(code, Some(1), "refused before anything moved: {out}\n{err}");
    assert!(err.contains("is not hand `test-finger`'s"), "{err}");
    assert!(err.contains("servos 6-20 answer too") && err.contains("found: 1-20 XC330-T288"), "{err}");
    let after: Vec<String> = ["torque_enable", "goal_current", "bus_watchdog"]
        .iter()
        .map(|r| read(&sim, "3000000", "1", r))
        .collect();
    assert_eq!(after, before, "nothing was written");
    // The right hand file moves.
    let (code, out, err) =
        move_on(&sim, &["--hand", "hands/robot-hand.ron", "--baud", "3000000", "--pose", "open"]);
    assert_eq!(code, Some(0), "{out}\n{err}");
}

#[test]
fn a_servo_of_another_model_than_the_firmware_config_says_is_refused() {
    let mut scenario = tendon::sim::Scenario::load(&repo_path("sim/test-finger.ron")).unwrap();
    scenario.servos.iter_mut().find(|s| s.id == 5).unwrap().model = "XL330-M288".into();
    let path = std::env::temp_dir().join(format!("tendon-identity-model-{}.ron", std::process::id()));
    // (Loading made the plant's hand path absolute.)
    std::fs::write(&path, ron::ser::to_string_pretty(&scenario, Default::default()).unwrap()).unwrap();
    let sim = SimProcess::start_path("cli-identity-model", &path, &[]);
    let (code, out, err) = move_on(&sim, &["--hand", "hands/test-finger.ron", "--pose", "fist"]);
    let _ = std::fs::remove_file(&path);
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(
        err.contains(
            "servo 5 (tendon `fds`) is an XL330-M288 but firmware-config/test-finger.ron says XC330-T288"
        ),
        "{err}"
    );
    assert!(read(&sim, "1000000", "5", "torque_enable").contains("= 0"), "nothing was written");
}

fn entry<'a>(f: &'a mut tendon::calib::CalibFile, tendon: &str) -> &'a mut tendon::calib::TendonCalib {
    f.tendons.iter_mut().find(|t| t.tendon == tendon).unwrap()
}

#[test]
fn a_calibration_that_does_not_fit_the_hand_is_refused_by_name_unless_allowed() {
    let sim = SimProcess::start("cli-identity-calib", "sim/test-finger.ron", &[]);
    let mut file = tendon::calib::file::load(&repo_path("calib/test-finger.ron")).unwrap();
    entry(&mut file, "fdp").servo_id = 9;
    entry(&mut file, "edc").radius_mm = Some(800.0);
    let fds = entry(&mut file, "fds");
    fds.status = CalibStatus::Failed { reason: "tendon never went taut".into() };
    fds.zero_offset_ticks = None;
    fds.radius_mm = None;
    fds.direction = None;
    fds.residual_mm_rms = None;
    let dir = std::env::temp_dir().join(format!("tendon-identity-calib-{}", std::process::id()));
    let calib = dir.join("test-finger.ron");
    tendon::calib::file::save(&calib, &file, SaveOptions::default()).unwrap();
    let calib = calib.to_str().unwrap();

    let (code, out, err) =
        move_on(&sim, &["--hand", "hands/test-finger.ron", "--calib", calib, "--pose", "fist"]);
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(
        err.contains("tendon `fdp`: calibrated on servo 9, but the hand drives it with servo 1"),
        "{err}"
    );
    assert!(err.contains("tendon `fds`: its calibration failed (tendon never went taut)"), "{err}");
    assert!(
        err.contains("tendon `edc`: measured radius 800 mm is outside 6.00..10.00 mm (nominal 8 mm ± 25 %)"),
        "{err}"
    );
    assert!(err.contains("--allow-uncalibrated fdp,fds,edc"), "{err}");
    assert!(read(&sim, "1000000", "1", "torque_enable").contains("= 0"), "nothing was written");

    // Allowed: those three nominal, each said aloud; the other two measured.
    let (code, out, err) = move_on(
        &sim,
        &[
            "--hand",
            "hands/test-finger.ron",
            "--calib",
            calib,
            "--allow-uncalibrated",
            "fdp,fds,edc",
            "--pose",
            "open",
        ],
    );
    for t in ["fdp", "fds", "edc"] {
        assert!(
            err.contains(&format!("warning: tendon `{t}`: ")) && err.contains("driven on its nominal spool"),
            "{t}: {err}"
        );
    }
    assert!(!err.contains("does not fit"), "{out}\n{err}");
    assert!(out.contains("safe:") || err.contains("safe:"), "the move ran: {out}\n{err}");
    assert!(matches!(code, Some(0 | 3 | 4)), "the move ran and ended safe: {code:?}\n{out}\n{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
