//! The mismatch scenarios: the plant runs on a perturbed copy of the hand file (moment
//! arms, stops, narrowing, joint stiffness) that the controller never reads; the truth
//! says by how much, and the plant on the bus holds to it.

use crate::support::paths::repo_path;
use crate::support::plant::*;
use tendon::hand::Hand;
use tendon::solve;

fn arms(hand: &Hand, q: &[f64]) -> solve::Forward {
    let mut f = solve::Forward::new(hand);
    solve::forward(hand, q, &mut f).unwrap();
    f
}

#[test]
fn the_mismatch_scenarios_hide_a_hand_off_the_file_by_the_truth() {
    for (file, hand_file) in [
        ("test-finger-mismatch.ron", "hands/test-finger.ron"),
        ("robot-hand-mismatch.ron", "hands/robot-hand.ron"),
    ] {
        let bus = bus_for(file);
        let p = plant(&bus);
        let m = p.mismatch().unwrap_or_else(|| panic!("{file}: a mismatch"));
        let file_hand = Hand::load(repo_path(hand_file)).unwrap();
        let q = file_hand.rest_pose();
        let (nominal, plant_arms) = (arms(&file_hand, &q), arms(p.true_hand(), &q));
        let mut off = 0;
        for (t, tendon) in file_hand.tendons.iter().enumerate() {
            for &g in &tendon.crossed {
                let want = m.arm_factor(&file_hand, t, g) * nominal.moment_arms.get(t, g);
                let got = plant_arms.moment_arms.get(t, g);
                assert!((got - want).abs() < 1e-3 * want.abs().max(1.0), "{file}: {} at {g}", tendon.name);
                off += usize::from((got / nominal.moment_arms.get(t, g) - 1.0).abs() > 0.02);
            }
        }
        assert!(off >= 4, "{file}: moment arms off the file's: {off}");
        // Stops and stiffness as the truth says, none of it in the file the controller reads.
        for (g, jm) in m.joints.iter().enumerate() {
            let j = p.true_hand().joint(&p.true_hand().joints[g]);
            assert!((j.max_rad.to_degrees() - jm.max_deg).abs() < 1e-9, "{file}: {}", jm.joint);
            assert!((j.min_rad.to_degrees() - jm.min_deg).abs() < 1e-9, "{file}: {}", jm.joint);
            let nominal = file_hand.joint(&file_hand.joints[g]);
            assert!((nominal.max_rad.to_degrees() - jm.nominal_max_deg).abs() < 1e-9);
        }
        // The spools' truth is the scenario's list, as in the scenario without the mismatch.
        let plain = bus_for(&file.replace("-mismatch", ""));
        for (a, b) in p.tendons().iter().zip(plant(&plain).tendons()) {
            assert_eq!(
                (a.radius_mm, a.zero_offset_ticks, a.slack_mm),
                (b.radius_mm, b.zero_offset_ticks, b.slack_mm)
            );
        }
        assert!(plant(&plain).mismatch().is_none());
    }
}

#[test]
fn a_flexor_pulls_the_finger_into_the_shifted_stops_not_the_files() {
    let mut bus = bus_for("test-finger-mismatch.ron");
    let fdp = truth(&bus, "fdp");
    current_based(&mut bus, fdp.servo_id, 600);
    goal(&mut bus, fdp.servo_id, ticks_winding(&fdp, 45.0));
    settle(&mut bus, 1500);
    let p = plant(&bus);
    let m = p.mismatch().unwrap();
    let hand = p.true_hand();
    let q = p.joint_angles_rad();
    assert!(p.tension_n("fdp").unwrap() > 5.0, "{:?}", p.tensions_n());
    for name in ["index.pip", "index.dip"] {
        let g = hand.joint_index(name).unwrap();
        let jm = &m.joints[g];
        let got = q[g].to_degrees();
        assert!((jm.max_deg - jm.nominal_max_deg).abs() > 0.5, "{name}: the seed shifts this stop");
        assert!(
            (got - jm.max_deg).abs() < 0.01,
            "{name} at {got} deg, its true stop {} deg (file {})",
            jm.max_deg,
            jm.nominal_max_deg
        );
    }
}

#[test]
fn the_creep_scenario_has_gained_slack_on_two_tendons_since_calibration() {
    // What a calibration before the creep found: the same spools as on test-finger.ron.
    let hand = Hand::load(repo_path("hands/test-finger.ron")).unwrap();
    let mut before = scenario("test-finger.ron");
    let mut after = scenario("test-finger-creep.ron");
    let calibrated = tendon::sim::tendon_plant::taut_with_true_spools(&mut before, &hand).unwrap();
    assert_eq!(tendon::sim::tendon_plant::taut_with_true_spools(&mut after, &hand).unwrap(), calibrated);
    for name in ["fdp", "edc", "radial_interosseous", "ulnar_interosseous", "fds"] {
        // Wound 1 mm past where that calibration has it taut, the others hanging free.
        let mut bus = bus_for("test-finger-creep.ron");
        let t = truth(&bus, name);
        current_based(&mut bus, t.servo_id, 300);
        goal(&mut bus, t.servo_id, ticks_winding(&t, 1.0));
        // Up to two thirds of a turn from power-on at 0 ticks.
        settle(&mut bus, 1200);
        let p = plant(&bus);
        let gained = p.extra_slack_mm()[p.true_hand().tendon_index(name).unwrap()];
        let tension = p.tension_n(name).unwrap();
        if name == "fdp" || name == "radial_interosseous" {
            assert!((gained - 1.5).abs() < 1e-6, "{name}: {gained} mm, a slack tendon does not creep");
            assert_eq!(tension, 0.0, "{name}: still 0.5 mm slack");
        } else {
            assert_eq!(gained, 0.0, "{name}");
            assert!(tension > 0.05, "{name}: taut, {tension} N");
        }
    }
}

#[test]
fn tendon_sim_writes_the_mismatch_and_the_true_joints_to_its_truth_file() {
    let dir = std::env::temp_dir().join(format!("tendon-mismatch-truth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (link, truth_path) = (dir.join("bus"), dir.join("truth.json"));
    let scenario = repo_path("sim/test-finger-mismatch.ron");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_tendon"))
        .args(["sim", "--link"])
        .arg(&link)
        .arg("--scenario")
        .arg(&scenario)
        .arg("--truth")
        .arg(&truth_path)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut text = None;
    for _ in 0..400 {
        if let Ok(t) = std::fs::read_to_string(&truth_path) {
            text = Some(t);
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "tendon sim exited early");
        std::thread::sleep(std::time::Duration::from_millis(25));
    }
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    child.wait().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let truth: serde_json::Value = serde_json::from_str(&text.expect("a truth file")).unwrap();
    // What the file says is what the same scenario builds in process.
    let bus = bus_for("test-finger-mismatch.ron");
    let p = plant(&bus);
    let written: tendon::sim::Mismatch = serde_json::from_value(truth["mismatch"].clone()).unwrap();
    same_to_the_last_digits(&truth["mismatch"], &serde_json::to_value(p.mismatch().unwrap()).unwrap());
    assert!(written.tendons.iter().all(|t| t.mu_theta > 0.0 && !t.arm_factors.is_empty()));
    let joints = truth["joints_deg"].as_array().unwrap();
    assert_eq!(joints.len(), 4);
    assert_eq!(joints[3][0], "index.dip");
    let tendons: Vec<tendon::sim::TendonState> = serde_json::from_value(truth["tendons"].clone()).unwrap();
    assert_eq!(
        tendons.iter().map(|t| t.tendon.as_str()).collect::<Vec<_>>(),
        ["fdp", "fds", "edc", "radial_interosseous", "ulnar_interosseous"]
    );
    assert!(tendons.iter().all(|t| t.spool_tension_n == 0.0), "nothing pulls at power-on");
}

/// The same JSON but for the last digit or so of each number (the parser's rounding).
fn same_to_the_last_digits(a: &serde_json::Value, b: &serde_json::Value) {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0), "{x} vs {y}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len());
            x.iter().zip(y).for_each(|(x, y)| same_to_the_last_digits(x, y));
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>());
            x.iter().zip(y.values()).for_each(|((_, x), y)| same_to_the_last_digits(x, y));
        }
        _ => assert_eq!(a, b),
    }
}

#[test]
fn a_mismatch_seed_draws_another_hidden_hand_and_keeps_the_listed_values() {
    let base = scenario("test-finger-creep.ron");
    let build = |s: &tendon::sim::Scenario| {
        let bus = s.build_bus().unwrap();
        plant(&bus).mismatch().unwrap().clone()
    };
    let (a, b) = (build(&base.with_mismatch_seed(1)), build(&base.with_mismatch_seed(2)));
    assert_eq!(a, build(&base.with_mismatch_seed(1)));
    assert_ne!(a.joints, b.joints);
    assert_ne!(a.tendons[0].arm_factors, b.tendons[0].arm_factors);
    for m in [&a, &b] {
        // The scenario's listed creep stays over the drawn one.
        assert_eq!(
            (m.tendons[0].tendon.as_str(), m.tendons[0].gained_mm, m.tendons[0].tau_min),
            ("fdp", 1.5, 20.0)
        );
    }
    // A scenario without a mismatch gets one.
    let plain = scenario("test-finger.ron").with_mismatch_seed(1);
    assert_eq!(plain.plant.as_ref().unwrap().mismatch.as_ref().unwrap().seed, Some(1));
}
