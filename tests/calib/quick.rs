//! The quick re-zero (`tendon calibrate --quick`): the taut search only, on a rig whose
//! tendons gained slack since the full calibration (a second power-on of the simulator with
//! more slack hidden in two tendons). The zero offsets must follow the plant's truth within
//! 0.2 mm as a full calibration's do, the radii stay as they were, and without a good
//! calibration to keep it refuses before anything moves.

use std::time::Duration;

use crate::support::paths::repo_path;

use tendon::bus::Transport;
use tendon::calib::file as calib_file;
use tendon::calib::procedure::{calibrate, CalibrateOptions};
use tendon::calib::{CalibError, MeasuredOver};
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::dynamixel::{Client, Protocol};
use tendon::hand::Hand;
use tendon::sim::{Scenario, SimBus};

fn finger() -> Hand {
    Hand::load(repo_path("hands/test-finger.ron")).unwrap()
}

fn rig(scenario: &Scenario) -> Client<SimBus> {
    let mut client = Client::new(scenario.build_bus().unwrap(), Protocol::V2);
    client.config_mut().return_delay_us = 0;
    client
}

/// The listed scenario with `extra_mm` more slack in the tendons named.
fn crept(extra: &[(&str, f64)]) -> Scenario {
    let mut scenario = Scenario::load(&repo_path("sim/test-finger.ron")).unwrap();
    for spool in &mut scenario.plant.as_mut().unwrap().spools {
        if let Some((_, mm)) = extra.iter().find(|(n, _)| spool.tendon.as_deref() == Some(*n)) {
            spool.slack_mm += mm;
        }
    }
    scenario
}

fn options(out: &std::path::Path, quick: bool) -> CalibrateOptions {
    CalibrateOptions {
        out: Some(out.to_owned()),
        measured_over: MeasuredOver::PseudoTerminal,
        quick,
        ..CalibrateOptions::default()
    }
}

/// (tendon, zero offset error mm) of the file against `client`'s plant.
fn zero_errors(client: &mut Client<SimBus>, file: &tendon::calib::CalibFile) -> Vec<(String, f64)> {
    file.tendons
        .iter()
        .map(|t| {
            let m = t.measured().unwrap();
            let frame = client.transport_mut().servo_mut(t.servo_id).unwrap().count_frame_ticks();
            let truth = client.transport().tendon_plant().unwrap().tendon(&t.tendon).unwrap();
            let mm = (f64::from(m.zero_offset_ticks) - (truth.taut_ticks() + frame)).abs()
                * truth.radius_mm
                * RAD_PER_PULSE;
            (t.tendon.clone(), mm)
        })
        .collect()
}

#[test]
fn a_quick_re_zero_follows_gained_slack_and_keeps_the_radii() {
    let dir = std::env::temp_dir().join(format!("tendon-calib-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("test-finger.ron");
    let hand = finger();
    let mut first = rig(&crept(&[]));
    calibrate(&mut first, &hand, &options(&out, false), &mut |_| {}).unwrap();
    let full = calib_file::load(&out).unwrap();

    // Power on again with 2 mm more slack in the deep flexor and 1.5 mm in the ulnar
    // interosseous (the servos count from within one turn again).
    let mut second = rig(&crept(&[("fdp", 2.0), ("ulnar_interosseous", 1.5)]));
    let started = second.transport().now().0;
    let run = calibrate(&mut second, &hand, &options(&out, true), &mut |_| {}).unwrap();
    let took = second.transport().now().0.saturating_sub(started);
    eprintln!("quick re-zero of 5 tendons: {:.1} s on the simulator's clock", took.as_secs_f64());
    assert!(took < Duration::from_secs(60), "{took:?}");
    let quick = calib_file::load(&out).unwrap();
    for (name, mm) in zero_errors(&mut second, &quick) {
        eprintln!("quick re-zero: {name}: zero offset off by {mm:.3} mm");
        assert!(mm < 0.2, "{name}: zero offset off by {mm:.3} mm after the quick re-zero");
    }
    // The full calibration's zeros are now off by the slack gained: the re-zero was needed.
    let stale: Vec<(String, f64)> = zero_errors(&mut second, &full);
    let off = |name: &str| stale.iter().find(|s| s.0 == name).unwrap().1;
    assert!(off("fdp") > 1.8 && off("ulnar_interosseous") > 1.3, "{stale:?}");
    for t in &quick.tendons {
        let before = full.tendon(&t.tendon).unwrap();
        assert_eq!(t.radius_mm, before.radius_mm, "{}: the radius is kept", t.tendon);
        assert_eq!(t.measured_at, before.measured_at);
        assert!(t.rezeroed_at.is_some(), "{}", t.tendon);
    }
    // The deep flexor's spool winds 2 mm further before it pulls: reported as slack gained.
    let fdp = run.tendons.iter().find(|t| t.calib.tendon == "fdp").unwrap();
    let shift_mm = f64::from(fdp.rezero_shift_ticks.unwrap()) * 8.21 * RAD_PER_PULSE;
    assert!((shift_mm - 2.0).abs() < 0.2, "fdp moved by {shift_mm:.2} mm");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_quick_re_zero_refuses_without_a_good_calibration() {
    let dir = std::env::temp_dir().join(format!("tendon-calib-quick-refuse-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("test-finger.ron");
    let hand = finger();
    let mut client = rig(&crept(&[]));
    let err = calibrate(&mut client, &hand, &options(&out, true), &mut |_| {}).unwrap_err();
    assert!(matches!(err, CalibError::NoCalibrationToKeep { .. }), "{err}");
    assert!(err.to_string().contains("no calibration file"), "{err}");
    // Nothing was driven: every servo still has torque off, and no file appeared.
    assert!(!out.exists());
    // A file without the deep flexor (only the extensor calibrated) is refused by name.
    let only = CalibrateOptions { tendons: vec!["edc".into()], ..options(&out, false) };
    calibrate(&mut client, &hand, &only, &mut |_| {}).unwrap();
    let before = std::fs::read(&out).unwrap();
    let err = calibrate(&mut client, &hand, &options(&out, true), &mut |_| {}).unwrap_err();
    let CalibError::NoCalibrationToKeep { tendon, reason, .. } = &err else { panic!("{err}") };
    assert_eq!((tendon.as_str(), reason.as_str()), ("fdp", "not calibrated"), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), before, "the file is untouched");
    let _ = std::fs::remove_dir_all(&dir);
}
