// Indexing parallel joint and tendon vectors reads clearer than zips here.
#![allow(clippy::needless_range_loop)]

use super::*;

fn robot_hand() -> Hand {
    Hand::from_ron_str(include_str!("../../../hands/robot-hand.ron")).unwrap()
}

fn plant_for(hand: &Hand, seed: u64, passive: Passive) -> TendonPlant {
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &hand.rest_pose(), &mut lengths).unwrap();
    let truth = (0..hand.tendon_count()).map(|i| TrueTendon::drawn(hand, i, seed, lengths[i])).collect();
    TendonPlant::new(hand, truth, passive).unwrap()
}

/// Spool angle that leaves `wound_mm` less string than the reference length (slack taken
/// up first).
fn angle_for(t: &TrueTendon, wound_mm: f64) -> f64 {
    t.angle_short_of_taut_rad(-wound_mm)
}

#[test]
fn drawn_truth_is_deterministic_and_near_the_hand_file() {
    let hand = robot_hand();
    let a = plant_for(&hand, 3, Passive::default());
    let b = plant_for(&hand, 3, Passive::default());
    let c = plant_for(&hand, 4, Passive::default());
    assert_eq!(a.tendons(), b.tendons());
    assert_ne!(a.tendons(), c.tendons());
    for (t, nominal) in a.tendons().iter().zip(&hand.tendons) {
        let ratio = t.radius_mm / nominal.spool.radius_mm;
        assert!((0.96..=1.04).contains(&ratio), "{}: radius {ratio}", t.name);
        assert_eq!(t.winding, nominal.spool.winding);
        assert_eq!(t.zero_offset_ticks.signum() as f64, t.direction(), "{}", t.name);
        assert!((800..=3200).contains(&t.zero_offset_ticks.abs()), "{}", t.name);
        // At the taut tick the string is exactly the reference path.
        let at_taut = t.available_length_at_ticks_mm(t.taut_ticks());
        assert!((at_taut - t.length_at_zero_mm).abs() < 1e-9, "{}", t.name);
        // At power-on (0 ticks) every tendon hangs slack.
        assert!(t.available_length_mm(0.0) > t.length_at_zero_mm + 5.0, "{}", t.name);
    }
}

#[test]
fn a_wound_flexor_balances_the_passive_joints_through_its_pulleys() {
    let hand = robot_hand();
    let mut plant = plant_for(&hand, 5, Passive::default());
    let flex = hand.tendon_index("flex_index").unwrap();
    let flex_truth = plant.tendons()[flex].clone();
    let angle = angle_for(&flex_truth, 10.0);
    // 0.5 s in 0.5 ms steps: ten time constants of the slowest joint.
    for _ in 0..1000 {
        plant.step_angles(0.0005, |i, t| if i == flex { Some(angle) } else { Some(angle_for(t, -20.0)) });
    }
    let q = plant.joint_angles_rad();
    let tension = plant.tensions_n()[flex];
    assert!(tension > 0.5, "taut: {tension} N");
    for (i, &t) in plant.tensions_n().iter().enumerate() {
        if i != flex {
            assert_eq!(t, 0.0, "{} stays slack", hand.tendons[i].name);
        }
    }
    // Pulleys 8, 6, 4 mm at MCP, PIP, DIP (DIP = 0.8 PIP); stiffness 30, 20, 10 N mm/rad.
    let mcp = hand.joint_index("index.mcp_flex").unwrap();
    let pip = hand.joint_index("index.pip").unwrap();
    let dip = hand.joint_index("index.dip").unwrap();
    assert!((tension * 8.0 - 30.0 * q[mcp]).abs() < 1e-3 * tension, "MCP balance");
    let pip_torque = 20.0 * q[pip] + 0.8 * 10.0 * q[dip];
    assert!((tension * (6.0 + 0.8 * 4.0) - pip_torque).abs() < 1e-3 * tension, "PIP+DIP balance");
    // The string is as long as the path plus the tendon's stretch.
    let path_change = 8.0 * q[mcp] + 6.0 * q[pip] + 4.0 * q[dip];
    let stretch = tension / flex_truth.stiffness_n_per_mm;
    assert!((path_change + stretch - 10.0).abs() < 1e-3, "{path_change} + {stretch}");
    // Other fingers untouched.
    let middle = hand.joint_index("middle.mcp_flex").unwrap();
    assert!(q[middle].abs() < 1e-9);
}

#[test]
fn a_released_joint_falls_back_with_its_time_constant() {
    let hand = robot_hand();
    let passive = Passive { joint_time_constant_s: 0.04, ..Passive::default() };
    let mut plant = plant_for(&hand, 6, passive);
    let flex = hand.tendon_index("flex_index").unwrap();
    let angle = angle_for(&plant.tendons()[flex], 10.0);
    for _ in 0..1000 {
        plant.step_angles(0.0005, |i, _| (i == flex).then_some(angle));
    }
    let mcp = hand.joint_index("index.mcp_flex").unwrap();
    let q0 = plant.joint_angles_rad()[mcp];
    assert!(q0 > 0.2, "{q0}");
    // Let go: no spool holds the tendon any more. 80 steps of 0.5 ms = one time constant.
    for _ in 0..80 {
        plant.step_angles(0.0005, |_, _| None);
    }
    let ratio = plant.joint_angles_rad()[mcp] / q0;
    assert!((ratio - (-1.0f64).exp()).abs() < 0.02, "after one time constant: {ratio}");
    assert_eq!(plant.tensions_n()[flex], 0.0);
}

#[test]
fn spool_torque_resists_winding_and_a_snapped_tendon_carries_nothing() {
    let hand = robot_hand();
    let mut plant = plant_for(&hand, 7, Passive::default());
    let ext = hand.tendon_index("ext_index").unwrap();
    let truth = plant.tendons()[ext].clone();
    assert_eq!(truth.winding, Winding::Negative);
    let spools: Vec<SpoolState> = plant
        .tendons()
        .iter()
        .enumerate()
        .map(|(i, t)| SpoolState {
            id: t.servo_id,
            angle_rad: if i == ext { angle_for(t, 5.0) } else { 0.0 },
            velocity_rad_s: 0.0,
        })
        .collect();
    let mut torques = vec![0.0; spools.len()];
    for _ in 0..200 {
        plant.step(0.0005, &spools, &mut torques);
    }
    let tension = plant.tensions_n()[ext];
    assert!(tension > 0.1, "{tension}");
    // Winding is a negative rotation for this spool, so the tendon pulls it positive.
    let expected = tension * truth.radius_mm * 1e-3;
    assert!((torques[ext] - expected).abs() < 1e-12, "{} vs {expected}", torques[ext]);
    assert!(torques.iter().enumerate().all(|(i, &t)| i == ext || t == 0.0));
    assert!(plant.snap_tendon(truth.servo_id));
    assert!(!plant.snap_tendon(99));
    plant.step(0.0005, &spools, &mut torques);
    assert_eq!(plant.tensions_n()[ext], 0.0);
    assert_eq!(torques[ext], 0.0);
    assert!(plant.is_snapped("ext_index"));
}

#[test]
fn bad_truth_is_refused_with_its_name() {
    let hand = robot_hand();
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &hand.rest_pose(), &mut lengths).unwrap();
    let mut truth: Vec<TrueTendon> =
        (0..hand.tendon_count()).map(|i| TrueTendon::drawn(&hand, i, 1, lengths[i])).collect();
    truth[3].radius_mm = 0.0;
    // The plant's checks carry their reason as text (no variant each); the hand is named.
    let message = |result: Result<TendonPlant, SimError>| match result {
        Err(SimError::Invalid { path, message }) if path == hand.name => message,
        Err(other) => panic!("expected {} refused as invalid, got {other:?}", hand.name),
        Ok(_) => panic!("accepted"),
    };
    let err = message(TendonPlant::new(&hand, truth.clone(), Passive::default()));
    assert!(err.contains("abd_ulnar_index"), "{err}");
    truth.pop();
    let err = message(TendonPlant::new(&hand, truth, Passive::default()));
    assert!(err.contains("19 true tendons") && err.contains("20 tendons"), "{err}");
}

#[test]
fn a_rig_powers_on_as_short_of_taut_as_its_scenario_says() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/test-finger.ron");
    let scenario = Scenario::load(&path).unwrap();
    assert_eq!(scenario.plant.as_ref().unwrap().power_on_short_of_taut_mm, Some(3.0));
    let mut bus = scenario.build_bus().unwrap();
    let tendons = bus.tendon_plant().unwrap().tendons().to_vec();
    let mut past_a_turn = 0;
    for t in &tendons {
        let servo = bus.servo_mut(t.servo_id).unwrap();
        // 3 mm more string out than the tendon's path at the reference pose.
        let string_mm = t.available_length_mm(servo.spool_angle_rad());
        assert!((string_mm - t.length_at_zero_mm - 3.0).abs() < 1e-9, "{}: {string_mm} mm", t.name);
        let count = servo.register_value("present_position").unwrap();
        assert!((0..4096).contains(&count), "{}: counts from within one turn: {count}", t.name);
        past_a_turn += usize::from(servo.spool_angle_rad() < 0.0);
    }
    assert!(past_a_turn > 0, "a spool whose count is a turn off its angle");
    // A servo's own power-on angle wins.
    let mut own = scenario.clone();
    own.servos[0].initial_angle_deg = Some(10.0);
    let bus = own.build_bus().unwrap();
    let angle = bus.servo(own.servos[0].id).unwrap().spool_angle_rad();
    assert!((angle - 10f64.to_radians()).abs() < 1e-12, "{angle}");
}

/// The test rig's plant (listed spool truth) with `mismatch` (RON of a `plant.mismatch`).
fn finger_with(mismatch: &str) -> TendonPlant {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/test-finger.ron");
    let mut scenario = Scenario::load(&path).unwrap();
    let spec = crate::ron_file::parse(mismatch, crate::ron_file::Optionals::Bare).unwrap();
    scenario.plant.as_mut().unwrap().mismatch = Some(spec);
    TendonPlant::for_scenario(&scenario).unwrap().unwrap()
}

/// Steps `plant` for `steps` of 0.5 ms with tendon `i` wound `wound_mm(step)` past taut and
/// every other tendon hanging free.
fn drive(plant: &mut TendonPlant, i: usize, steps: usize, wound_mm: impl Fn(usize) -> f64) {
    for n in 0..steps {
        let angle = angle_for(&plant.tendons()[i], wound_mm(n));
        plant.step_angles(0.0005, |k, _| (k == i).then_some(angle));
    }
}

#[test]
fn sheath_friction_holds_the_finger_side_tension_by_the_capstan_factor_either_way() {
    let mut plant = finger_with(r#"(friction: [(tendon: "fdp", mu: 0.1, wrap_deg: 90.0)])"#);
    let hand = plant.true_hand().clone();
    let fdp = hand.tendon_index("fdp").unwrap();
    let dip = hand.joint_index("index.dip").unwrap();
    let e = (0.1 * std::f64::consts::FRAC_PI_2).exp();
    let m = plant.mismatch().unwrap().tendons[fdp].clone();
    assert!((m.mu_theta - e.ln()).abs() < 1e-12);
    // The tension at the joint: only the deep flexor crosses the DIP, so the DIP's spring
    // holds its finger-side tension times its moment arm there.
    let at_joint = |plant: &TendonPlant| {
        let mut f = solve::Forward::new(&hand);
        solve::forward(&hand, plant.joint_angles_rad(), &mut f).unwrap();
        let j = hand.joint(&hand.joints[dip]);
        j.stiffness_nmm_per_rad * (plant.joint_angles_rad()[dip] - j.rest_rad) / f.moment_arms.get(fdp, dip)
    };
    // Pulled in over 2 s, then held.
    drive(&mut plant, fdp, 4000, |n| 12.0 * n as f64 / 4000.0);
    drive(&mut plant, fdp, 1000, |_| 12.0);
    let (spool, finger) = (plant.tensions_n()[fdp], plant.finger_tensions_n()[fdp]);
    assert!(spool > 1.0, "{spool} N");
    assert!((finger / spool - 1.0 / e).abs() < 0.01 / e, "pulled in: {finger} / {spool} N");
    assert!((at_joint(&plant) / finger - 1.0).abs() < 0.01, "{} vs {finger}", at_joint(&plant));
    // A few µm paid out (less than the band, some 7 µm of the spool side's stretch here):
    // the string sticks, both tensions drop, their ratio inside the band.
    drive(&mut plant, fdp, 1000, |_| 11.997);
    let (spool_stuck, finger_stuck) = (plant.tensions_n()[fdp], plant.finger_tensions_n()[fdp]);
    assert!(spool_stuck < spool, "{spool_stuck} N");
    let r = finger_stuck / spool_stuck;
    assert!(r > 1.0 / e + 1e-3 && r < e - 1e-3, "stuck: {r}");
    // Paid out by 4 mm over 1 s, then held: the finger pulls string through.
    drive(&mut plant, fdp, 2000, |n| 11.997 - 4.0 * (n as f64 / 2000.0));
    drive(&mut plant, fdp, 1000, |_| 7.997);
    let (spool, finger) = (plant.tensions_n()[fdp], plant.finger_tensions_n()[fdp]);
    assert!(finger > 1.0, "{finger} N");
    assert!((finger / spool - e).abs() < 0.01 * e, "paid out: {finger} / {spool} N");
    assert!((at_joint(&plant) / finger - 1.0).abs() < 0.01, "{} vs {finger}", at_joint(&plant));
}

#[test]
fn a_tendon_under_tension_creeps_and_relaxes_as_its_time_constant_says() {
    let mut plant = finger_with(
        r#"(creep: [(tendon: "fdp", gained_mm: 0.5, creep_mm: 1.0, tau_min: 1.0, stiffness_loss: 0.2),
                    (tendon: "edc", creep_mm: 1.0, tau_min: 1.0)])"#,
    );
    let fdp = plant.true_hand().tendon_index("fdp").unwrap();
    let edc = plant.true_hand().tendon_index("edc").unwrap();
    let truth = plant.tendons()[fdp].clone();
    let k0 = truth.stiffness_n_per_mm;
    let angle = angle_for(&truth, 6.0);
    // The gained slack is there from the start; the creep follows the time under tension.
    let mut first = None;
    for minute in 1..=3 {
        for _ in 0..6000 {
            plant.step_angles(0.01, |k, _| (k == fdp).then_some(angle));
        }
        let t = plant.under_tension_s()[fdp];
        assert!((t - 60.0 * minute as f64).abs() < 0.05, "taut from the first step: {t} s");
        let progress = 1.0 - (-t / 60.0).exp();
        let slack = plant.extra_slack_mm()[fdp];
        assert!((slack - (0.5 + progress)).abs() < 1e-9, "minute {minute}: {slack} mm");
        // The last step ran on the slack and stiffness at its start, 10 ms of pull before.
        let progress = 1.0 - (-(t - 0.01) / 60.0).exp();
        let string = truth.available_length_mm(angle) + 0.5 + progress;
        assert!((plant.available_lengths_mm()[fdp] - string).abs() < 1e-9);
        let k = plant.stiffness_now_n_per_mm()[fdp];
        assert!((k - k0 * (1.0 - 0.2 * progress)).abs() < 1e-9, "minute {minute}: {k} N/mm");
        let tension = plant.tensions_n()[fdp];
        assert!(tension > 0.5 && first.is_none_or(|f| tension < f), "minute {minute}: {tension} N");
        first.get_or_insert(tension);
    }
    // The extensor hung slack all along: it has not crept.
    assert_eq!(plant.under_tension_s()[edc], 0.0);
    assert_eq!(plant.extra_slack_mm()[edc], 0.0);
}

#[test]
fn a_plant_without_mismatch_steps_exactly_as_one_with_an_empty_mismatch() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/test-finger.ron");
    let scenario = Scenario::load(&path).unwrap();
    let mut plain = TendonPlant::for_scenario(&scenario).unwrap().unwrap();
    let mut empty = finger_with("()");
    assert!(plain.mismatch().is_none() && empty.mismatch().is_some());
    for n in 0..400 {
        let wound = 8.0 * (n as f64 / 400.0);
        for p in [&mut plain, &mut empty] {
            let angles: Vec<f64> = p.tendons().iter().map(|t| angle_for(t, wound)).collect();
            p.step_angles(0.0005, |k, _| Some(angles[k]));
        }
    }
    assert_eq!(plain.joint_angles_rad(), empty.joint_angles_rad());
    assert_eq!(plain.tensions_n(), empty.tensions_n());
    assert!(plain.tensions_n().iter().any(|&t| t > 1.0));
}
