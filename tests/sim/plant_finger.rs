//! The one-finger test rig (sim/test-finger.ron) driven in raw packets through the
//! SimBus transport, checked against the plant's hidden truth: the finger flexes as the
//! hand model predicts for the true parameters, present current follows tension x true
//! radius through the servo's torque constant, hard stops hold, tendons never push.

use crate::support::plant::*;
use tendon::dynamixel::control_table::Model;
use tendon::sim::{SimBus, TrueTendon};
use tendon::solve::{self, Equilibrium, SimultaneousOptions};

/// The rig's spools (the superficial flexor is not fitted).
const IDS: [u8; 4] = [1, 2, 3, 4];

/// Every spool held where it is (torque on), the deep flexor in current-based position
/// mode with `goal_current_ma`.
fn rig(goal_current_ma: i16) -> SimBus {
    let mut bus = bus_for("test-finger.ron");
    for id in 2..=4 {
        hold(&mut bus, id);
    }
    current_based(&mut bus, 1, goal_current_ma);
    bus
}

/// Output torque constant of the rig's servos (N·m/A).
fn kt() -> f64 {
    Model::Xc330T288.motor().torque_constant_nm_per_a()
}

#[test]
fn winding_the_deep_flexor_flexes_the_finger_as_the_true_model_predicts() {
    let mut bus = rig(300);
    let fdp = truth(&bus, "fdp");
    let rest = plant(&bus).joint_angles_rad().to_vec();
    goal(&mut bus, 1, ticks_winding(&fdp, 12.0));
    settle(&mut bus, 1500);

    // What the controller would see: spool positions on the wire.
    let ticks = sync_positions(&mut bus, &IDS);
    let p = plant(&bus);
    let hand = p.true_hand();
    // The true model's prediction from those positions alone.
    let lengths: Vec<f64> = hand
        .tendons
        .iter()
        .map(|t| {
            let truth = p.tendon(&t.name).unwrap();
            match IDS.iter().position(|&id| id == t.spool.servo_id) {
                Some(k) if truth.attached => truth.available_length_at_ticks_mm(f64::from(ticks[k])),
                _ => 1e9, // not fitted: never taut
            }
        })
        .collect();
    let mut predicted = Equilibrium::new(hand);
    solve::solve_lengths(hand, &lengths, &SimultaneousOptions::default(), &mut predicted).unwrap();
    for (j, info) in hand.joints.iter().enumerate() {
        let (got, want) = (p.joint_angles_rad()[j], predicted.joints_rad[j]);
        assert!((got - want).abs() < 2e-3, "{}: plant {got:.5} rad, model {want:.5} rad", info.name);
    }
    for (i, t) in hand.tendons.iter().enumerate() {
        let (got, want) = (p.tensions_n()[i], predicted.tensions_n[i]);
        assert!((got - want).abs() < 0.05 + 0.02 * want, "{}: plant {got:.4} N, model {want:.4} N", t.name);
    }
    // And it is a flexion: the deep flexor bends every joint it crosses.
    for name in ["index.mcp_flex", "index.pip", "index.dip"] {
        let j = hand.joint_index(name).unwrap();
        assert!(
            p.joint_angles_rad()[j] > rest[j] + 0.1,
            "{name}: {} rad from {}",
            p.joint_angles_rad()[j],
            rest[j]
        );
    }
    assert!(p.tension_n("fdp").unwrap() > 0.0);
}

/// The fdp spool's Present Current (mA), the plant's true fdp tension (N), and the current
/// that tension predicts through the true radius and the torque constant (mA).
fn fdp_current(bus: &mut SimBus, fdp: &TrueTendon) -> (f64, f64, f64) {
    let current_ma = f64::from(present_current_ma(bus, 1));
    let tension_n = plant(bus).tension_n("fdp").unwrap();
    (current_ma, tension_n, tension_n * fdp.radius_mm * 1e-3 / kt() * 1e3)
}

#[test]
fn present_current_follows_tension_times_the_true_radius() {
    for goal_current_ma in [60i16, 120, 240] {
        let mut bus = rig(goal_current_ma);
        let fdp = truth(&bus, "fdp");
        // Far past what the finger allows: the spool stalls against the hard stops at
        // the goal current.
        goal(&mut bus, 1, ticks_winding(&fdp, 80.0));
        settle(&mut bus, 2000);
        let (current_ma, tension_n, predicted_ma) = fdp_current(&mut bus, &fdp);
        eprintln!("goal {goal_current_ma} mA: present {current_ma} mA, tension {tension_n:.3} N -> {predicted_ma:.2} mA");
        assert!(
            (current_ma - predicted_ma).abs() <= 1.0 + 0.02 * predicted_ma,
            "goal {goal_current_ma} mA: present {current_ma} mA, tension {tension_n:.3} N x {} mm -> {predicted_ma:.2} mA",
            fdp.radius_mm
        );
        assert!(current_ma > 0.0, "winding positive against the tendon");
        assert!(
            (current_ma - f64::from(goal_current_ma)).abs() <= 0.05 * f64::from(goal_current_ma),
            "capped by Goal Current"
        );
    }
    // Holding a pose inside the range: current follows the (smaller) tension too.
    let mut bus = rig(400);
    let fdp = truth(&bus, "fdp");
    goal(&mut bus, 1, ticks_winding(&fdp, 15.0));
    settle(&mut bus, 1500);
    let (current_ma, tension_n, predicted_ma) = fdp_current(&mut bus, &fdp);
    eprintln!("holding: present {current_ma} mA, tension {tension_n:.3} N -> {predicted_ma:.2} mA");
    assert!(tension_n > 0.2, "{tension_n}");
    assert!((current_ma - predicted_ma).abs() <= 1.0 + 0.02 * predicted_ma, "{current_ma} vs {predicted_ma}");
}

#[test]
fn hard_stops_hold_against_a_strong_pull() {
    let mut bus = rig(700);
    let fdp = truth(&bus, "fdp");
    goal(&mut bus, 1, ticks_winding(&fdp, 80.0));
    let mut max_tension: f64 = 0.0;
    for _ in 0..400 {
        settle(&mut bus, 5);
        let p = plant(&bus);
        p.true_hand().check_pose(p.joint_angles_rad()).unwrap_or_else(|e| panic!("{e}"));
        max_tension = max_tension.max(p.tension_n("fdp").unwrap());
    }
    let p = plant(&bus);
    let hand = p.true_hand();
    let at_limit: Vec<&str> = hand
        .joints
        .iter()
        .enumerate()
        .filter(|(j, info)| (p.joint_angles_rad()[*j] - hand.joint(info).max_rad).abs() < 1e-6)
        .map(|(_, info)| info.name.as_str())
        .collect();
    eprintln!("at limit: {at_limit:?}, tension {max_tension:.2} N, q {:?}", p.joint_angles_rad());
    for name in ["index.pip", "index.dip"] {
        assert!(at_limit.contains(&name), "{name} at its hard stop: {at_limit:?}");
    }
    // The spool has stalled against the stops and pulls what its current gives.
    let servo = bus.servo(1).unwrap();
    assert!(servo.spool_velocity_rad_s().abs() < 0.01, "{}", servo.spool_velocity_rad_s());
    let tension = plant(&bus).tension_n("fdp").unwrap();
    let from_current = servo.current_a() * kt() / (fdp.radius_mm * 1e-3);
    assert!(tension > 40.0, "a strong pull: {tension} N");
    assert!((tension - from_current).abs() < 0.02 * tension, "{tension} N vs {from_current} N");
}

#[test]
fn tendons_never_push() {
    let mut bus = rig(300);
    let fdp = truth(&bus, "fdp");
    let rest = plant(&bus).joint_angles_rad().to_vec();
    let fdp_index = plant(&bus).true_hand().tendon_index("fdp").unwrap();
    let mut saw_taut = false;
    let mut saw_slack = false;
    // Wind, then unwind well past slack.
    for (wound_mm, ms) in [(15.0, 800), (-20.0, 1500)] {
        goal(&mut bus, 1, ticks_winding(&fdp, wound_mm));
        for _ in 0..ms / 4 {
            settle(&mut bus, 4);
            let p = plant(&bus);
            for (i, &t) in p.tensions_n().iter().enumerate() {
                assert!(t >= 0.0, "tension {t} N");
                let (path, string) = (p.path_lengths_mm()[i], p.available_lengths_mm()[i]);
                if string > path {
                    assert_eq!(t, 0.0, "slack by {} mm yet pulling", string - path);
                }
            }
            for id in IDS {
                let tendon = p.tendon_on(id).unwrap();
                let load = bus.servo(id).unwrap().load_torque_nm();
                assert!(load * tendon.direction() <= 0.0, "spool {id} pushed towards winding: {load} N·m");
            }
            let t = p.tensions_n()[fdp_index];
            saw_taut |= t > 1.0;
            saw_slack |= t == 0.0 && wound_mm < 0.0;
        }
    }
    assert!(saw_taut && saw_slack);
    // Unwound past slack: the finger is back at rest, not pushed past it.
    let q = plant(&bus).joint_angles_rad();
    for (j, (&a, &b)) in q.iter().zip(&rest).enumerate() {
        assert!((a - b).abs() < 1e-3, "joint {j}: {a} vs rest {b}");
    }
    assert!(present_current_ma(&mut bus, 1).abs() <= 2);
    assert!(ticks_winding(&fdp, -20.0).abs_diff(present_position(&mut bus, 1)) <= 20);
}
