//! Calibration against the tendon plant of the one-finger rig: the hidden true zero
//! offsets (taut ticks at the reference pose) and radii are read from the plant of the
//! scenario, never from the controller, and must be recovered within 0.2 mm of tendon and
//! 1 % for several seeds; a snapped tendon fails alone.

use crate::support::paths::repo_path;

use tendon::calib::file as calib_file;
use tendon::calib::procedure::{calibrate, CalibrateOptions, CalibrationRun, Progress};
use tendon::calib::{CalibError, CalibStatus, MeasuredOver};
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::dynamixel::{Client, Protocol};
use tendon::hand::Hand;
use tendon::sim::{Scenario, SimBus};

fn finger() -> Hand {
    Hand::load(repo_path("hands/test-finger.ron")).unwrap()
}

/// The one-finger rig of plant seed `seed` with `fault` injected, and its hand.
fn finger_rig_with(seed: u64, fault: tendon::sim::faults::Fault) -> (Hand, Client<SimBus>) {
    let mut scenario = finger_scenario().with_plant_seed(seed);
    scenario.faults.push(fault);
    (finger(), rig(&scenario))
}

fn rig(scenario: &Scenario) -> Client<SimBus> {
    let bus = scenario.build_bus().unwrap();
    let mut client = Client::new(bus, Protocol::V2);
    client.config_mut().return_delay_us = 0;
    client
}

/// (tendon, zero error mm, radius error %) per tendon, against the plant's truth.
fn errors(client: &mut Client<SimBus>, run: &CalibrationRun) -> Vec<(String, f64, f64)> {
    let mut out = Vec::new();
    for t in &run.tendons {
        let Some(m) = t.calib.measured() else { continue };
        let frame = client.transport_mut().servo_mut(t.calib.servo_id).expect("a servo").count_frame_ticks();
        let plant = client.transport().tendon_plant().expect("a tendon plant");
        let truth = plant.tendon(&t.calib.tendon).unwrap();
        let zero_mm = (f64::from(m.zero_offset_ticks) - (truth.taut_ticks() + frame)).abs()
            * truth.radius_mm
            * RAD_PER_PULSE;
        let radius_pct = (m.radius_mm / truth.radius_mm - 1.0).abs() * 100.0;
        if let Some(c) = &t.calib.model_check {
            let taut_mm = (f64::from(c.taut_ticks) - (truth.taut_ticks() + frame))
                * truth.direction()
                * truth.radius_mm
                * RAD_PER_PULSE;
            eprintln!(
                "{}: taut search {taut_mm:+.3} mm past the true taut point, miss at reference {:+.3} mm, flags {:?}",
                t.calib.tendon, c.reference_residual_mm, c.flags
            );
        }
        out.push((t.calib.tendon.clone(), zero_mm, radius_pct));
    }
    out
}

fn check_recovers(scenario: &Scenario, label: &str) {
    check_recovers_on(&finger(), scenario, label);
}

/// Calibrates every tendon of `hand` on `scenario`'s plant: each within 0.2 mm of its true
/// zero offset and 1 % of its true radius, the progress only going forward.
fn check_recovers_on(hand: &Hand, scenario: &Scenario, label: &str) {
    let mut client = rig(scenario);
    let mut stages = Vec::new();
    let mut progress = |p: &Progress| stages.push((p.tendon.clone(), p.stage, p.fraction));
    let run = calibrate(&mut client, hand, &CalibrateOptions::default(), &mut progress).unwrap();
    assert_eq!(run.tendons.len(), hand.tendon_count());
    for t in &run.tendons {
        assert_eq!(t.calib.status, CalibStatus::Ok, "{label}: {}: {:?}", t.calib.tendon, t.calib.status);
    }
    let errs = errors(&mut client, &run);
    for (name, zero_mm, radius_pct) in &errs {
        eprintln!("{label}: {name}: zero offset off by {zero_mm:.3} mm, radius by {radius_pct:.3} %");
    }
    // The plant is the model: no tendon is flagged as not fitting it.
    for t in &run.tendons {
        let check = t.calib.model_check.as_ref().expect("a model check with every fit");
        assert!(!check.flagged(), "{label}: {}: a false alarm: {:?}", t.calib.tendon, check.flags);
    }
    for (name, zero_mm, radius_pct) in &errs {
        assert!(*zero_mm < 0.2, "{label}: {name}: zero offset off by {zero_mm:.3} mm");
        assert!(*radius_pct < 1.0, "{label}: {name}: radius off by {radius_pct:.3} %");
    }
    let names: Vec<&str> = errs.iter().map(|(n, _, _)| n.as_str()).collect();
    let expected: Vec<&str> = hand.tendons.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, expected, "{label}");
    assert!(stages.windows(2).all(|w| w[0].2 <= w[1].2), "progress only goes forward");
    assert_eq!(stages.last().unwrap().2, 1.0);
}

fn finger_scenario() -> Scenario {
    Scenario::load(&repo_path("sim/test-finger.ron")).unwrap()
}

/// Why tendon `name` failed in `run` ("calibrated" if it did not).
fn failure_reason(run: &CalibrationRun, name: &str) -> String {
    match &run.tendons.iter().find(|t| t.calib.tendon == name).unwrap().calib.status {
        CalibStatus::Failed { reason } => reason.clone(),
        CalibStatus::Ok => "calibrated".to_string(),
    }
}

#[test]
fn calibration_recovers_the_listed_truth() {
    check_recovers(&finger_scenario(), "listed truth");
}

#[test]
fn calibration_recovers_the_listed_truth_from_spools_far_from_taut() {
    // Every spool at angle 0: 18 to 40 mm of string from taut, some beyond half a turn.
    let mut scenario = finger_scenario();
    scenario.plant.as_mut().unwrap().power_on_short_of_taut_mm = None;
    check_recovers(&scenario, "far from taut");
}

#[test]
fn calibration_recovers_seeded_truths() {
    for seed in [1u64, 2, 3] {
        check_recovers(&finger_scenario().with_plant_seed(seed), &format!("seed {seed}"));
    }
}

#[test]
fn a_snapped_tendon_fails_alone_and_the_others_are_calibrated_and_saved() {
    let (hand, mut client) = finger_rig_with(7, tendon::sim::faults::Fault::TendonSnap { id: 5, at_s: 0.0 });
    let dir = std::env::temp_dir().join(format!("tendon-calib-snap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("test-finger.ron");
    // Over a pty, as `tendon calibrate` says of the simulator's link.
    let options = CalibrateOptions {
        out: Some(out.clone()),
        measured_over: MeasuredOver::PseudoTerminal,
        ..CalibrateOptions::default()
    };
    let run = calibrate(&mut client, &hand, &options, &mut |_| {}).unwrap();
    assert!(client.transport().tendon_plant().unwrap().is_snapped("fds"));
    let failed: Vec<&str> = run.failed().map(|t| t.calib.tendon.as_str()).collect();
    assert_eq!(failed, vec!["fds"]);
    let fds = run.tendons.iter().find(|t| t.calib.tendon == "fds").unwrap();
    match &fds.calib.status {
        CalibStatus::Failed { reason } => assert!(reason.contains("never taut"), "{reason}"),
        other => panic!("{other:?}"),
    }
    // The others are calibrated: the extensor is held flexed by the deep flexor alone.
    for (name, zero_mm, radius_pct) in errors(&mut client, &run) {
        eprintln!("snapped fds: {name}: zero {zero_mm:.3} mm, radius {radius_pct:.3} %");
        assert!(zero_mm < 0.2 && radius_pct < 1.0, "{name}: {zero_mm} mm, {radius_pct} %");
    }
    // Saved after each tendon: the file holds all five, the failure with its reason.
    let file = calib_file::load(&out).unwrap();
    assert_eq!(file.tendons.len(), 5);
    assert!(file.tendon("fds").unwrap().measured().is_none());
    assert!(file.tendons.iter().all(|t| t.measured_over == MeasuredOver::PseudoTerminal), "{file:?}");
    assert_eq!(errors(&mut client, &run).len(), 4);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_spool_that_does_not_move_fails_with_its_reason_and_the_tendons_it_holds_say_so() {
    let (hand, mut client) =
        finger_rig_with(11, tendon::sim::faults::Fault::StalledSpool { id: 3, from_s: 0.0 });
    let run = calibrate(&mut client, &hand, &CalibrateOptions::default(), &mut |_| {}).unwrap();
    let reason = |name: &str| failure_reason(&run, name);
    assert!(
        reason("radial_interosseous").contains("spool did not move"),
        "{}",
        reason("radial_interosseous")
    );
    // The ulnar interosseous needs the radial one to hold its abduction stop.
    let ulnar = reason("ulnar_interosseous");
    assert!(ulnar.contains("radial_interosseous not found taut"), "{ulnar}");
    for (name, zero_mm, radius_pct) in errors(&mut client, &run) {
        eprintln!("stalled radial: {name}: zero {zero_mm:.3} mm, radius {radius_pct:.3} %");
        assert!(zero_mm < 0.2 && radius_pct < 1.0, "{name}: {zero_mm} mm, {radius_pct} %");
    }
    assert_eq!(errors(&mut client, &run).len(), 3, "fdp, fds and edc calibrated");
}

#[test]
fn only_the_named_tendons_are_calibrated() {
    let scenario = finger_scenario().with_plant_seed(5);
    let hand = finger();
    let mut client = rig(&scenario);
    let options =
        CalibrateOptions { tendons: vec!["edc".into(), "fdp".into()], ..CalibrateOptions::default() };
    let run = calibrate(&mut client, &hand, &options, &mut |_| {}).unwrap();
    let names: Vec<&str> = run.tendons.iter().map(|t| t.calib.tendon.as_str()).collect();
    assert_eq!(names, vec!["edc", "fdp"]);
    assert_eq!(errors(&mut client, &run).len(), 2);
    let bad = CalibrateOptions { tendons: vec!["fdq".into()], ..CalibrateOptions::default() };
    let err = calibrate(&mut client, &hand, &bad, &mut |_| {}).unwrap_err();
    let CalibError::UnknownTendon { tendon, known, .. } = &err else { panic!("{err}") };
    assert_eq!(tendon, "fdq");
    assert!(known.split(", ").any(|t| t == "fdp"), "the known tendons are listed: {err}");
}

#[test]
fn calibration_keeps_a_configured_bus_watchdog_fed() {
    // The shipped configuration sets Bus Watchdog to 100 ms (5 x 20 ms); the long waits of
    // calibration must not trip it.
    let mut scenario = finger_scenario().with_plant_seed(2);
    for s in &mut scenario.servos {
        s.settings.insert("bus_watchdog".into(), 5);
    }
    let hand = finger();
    let mut client = rig(&scenario);
    let run = calibrate(&mut client, &hand, &CalibrateOptions::default(), &mut |_| {}).unwrap();
    assert!(run.failed().next().is_none(), "{:?}", run.failed().map(|t| &t.calib.status).collect::<Vec<_>>());
    for id in 1..=5u8 {
        let servo = client.transport_mut().servo_mut(id).unwrap();
        assert_eq!(servo.register_value("bus_watchdog"), Some(5), "servo {id}: not tripped");
    }
    let total: f64 = run.tendons.iter().map(|t| t.elapsed.as_secs_f64()).sum();
    eprintln!("bus time per tendon: {:.1} s on average", total / run.tendons.len() as f64);
}

#[test]
fn a_short_self_pull_is_driven_again_at_a_higher_current_then_reported() {
    // Too little current to pull the finger into its stops: the first drive falls short.
    let scenario = finger_scenario().with_plant_seed(3);
    let hand = finger();
    let mut client = rig(&scenario);
    let options = CalibrateOptions {
        tendons: vec!["fdp".into()],
        self_pull_currents_ma: [5.0, 20.0, 35.0],
        ..CalibrateOptions::default()
    };
    let run = calibrate(&mut client, &hand, &options, &mut |_| {}).unwrap();
    assert!(run.tendons[0].redrives >= 1, "{:?}", run.tendons[0]);
    let errs = errors(&mut client, &run);
    assert_eq!(errs.len(), 1, "{:?}", run.tendons[0].calib.status);
    assert!(errs[0].1 < 0.2 && errs[0].2 < 1.0, "{errs:?}");

    // A Current Limit too low to pull it anywhere: reported, not calibrated wrongly.
    let mut scenario = finger_scenario().with_plant_seed(3);
    scenario.servos[0].settings.insert("current_limit".into(), 30);
    let mut client = rig(&scenario);
    let options = CalibrateOptions { tendons: vec!["fdp".into()], ..CalibrateOptions::default() };
    let run = calibrate(&mut client, &hand, &options, &mut |_| {}).unwrap();
    match &run.tendons[0].calib.status {
        CalibStatus::Failed { reason } => assert!(reason.contains("Current Limit 30 mA"), "{reason}"),
        other => panic!("{other:?}"),
    }
    let limit = client.transport_mut().servo_mut(1).unwrap().register_value("goal_current").unwrap();
    assert!(limit <= 30, "Goal Current {limit} mA above the 30 mA Current Limit");
}

#[test]
fn a_silent_servo_fails_its_tendon_and_the_ones_it_holds_not_the_run() {
    let (hand, mut client) = finger_rig_with(4, tendon::sim::faults::Fault::NoReply { id: 4 });
    let run = calibrate(&mut client, &hand, &CalibrateOptions::default(), &mut |_| {}).unwrap();
    let reason = |name: &str| failure_reason(&run, name);
    assert!(reason("ulnar_interosseous").contains("no reply from ID 4"), "{}", reason("ulnar_interosseous"));
    assert!(
        reason("radial_interosseous").contains("ulnar_interosseous"),
        "{}",
        reason("radial_interosseous")
    );
    let errs = errors(&mut client, &run);
    assert_eq!(errs.len(), 3, "{errs:?}");
    for (name, zero_mm, radius_pct) in errs {
        assert!(zero_mm < 0.2 && radius_pct < 1.0, "{name}: {zero_mm} mm, {radius_pct} %");
    }
}

#[test]
fn the_fault_scenario_ends_with_each_tendon_failed_for_its_own_reason() {
    // sim/faults.ron: a noisy line with late replies, servo 4 silent, 2 overheating, 3
    // jammed after 5 s, the deep flexor snapping at 8 s, servo 5 over its supply limit.
    let scenario = Scenario::load(&repo_path("sim/faults.ron")).unwrap();
    let hand = finger();
    let mut client = rig(&scenario);
    let run = calibrate(&mut client, &hand, &CalibrateOptions::default(), &mut |_| {}).unwrap();
    let reason = |name: &str| failure_reason(&run, name);
    assert!(reason("fdp").contains("never taut"), "{}", reason("fdp"));
    assert!(client.transport().tendon_plant().unwrap().is_snapped("fdp"));
    assert!(reason("fds").contains("ID 5 refused Write at address 64"), "{}", reason("fds"));
    assert!(reason("ulnar_interosseous").contains("no reply from ID 4"), "{}", reason("ulnar_interosseous"));
    assert!(
        reason("radial_interosseous").contains("spool did not move"),
        "{}",
        reason("radial_interosseous")
    );
    // The extensor's antagonists all failed: no pose holds its joints flexed.
    assert!(reason("edc").contains("no antagonist"), "{}", reason("edc"));
}

#[test]
fn every_robot_hand_tendon_is_calibrated_for_three_seeded_truths() {
    // The thumb's IP follows its MCP (0.9): the MCP's extension stop is where the IP meets
    // its own, which the known poses must count as a stop. Its abductor and adductor span
    // the MCP with a 1 mm arm, too weak to pin it: another tendon holds it for them.
    let hand = Hand::load(repo_path("hands/robot-hand.ron")).unwrap();
    let shipped = Scenario::load(&repo_path("sim/robot-hand.ron")).unwrap();
    for seed in [2u64, 5, 9] {
        check_recovers_on(&hand, &shipped.clone().with_plant_seed(seed), &format!("robot hand, seed {seed}"));
    }
}
