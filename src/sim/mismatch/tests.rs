// Indexing parallel joint and tendon vectors reads clearer than zips here.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::solve;

fn test_finger() -> Hand {
    Hand::from_ron_str(include_str!("../../../hands/test-finger.ron")).unwrap()
}

fn robot_hand() -> Hand {
    Hand::from_ron_str(include_str!("../../../hands/robot-hand.ron")).unwrap()
}

fn drawn(hand: &Hand, seed: u64) -> Mismatch {
    MismatchSpec { seed: Some(seed), ..Default::default() }.resolve(hand, "s.ron").unwrap()
}

/// Moment arm of every tendon at every joint by central differences of the path lengths.
fn arms_by_differences(hand: &Hand, q: &[f64]) -> Vec<Vec<f64>> {
    let h = 1e-6;
    let mut arms = vec![vec![0.0; hand.joint_count()]; hand.tendon_count()];
    let (mut up, mut down) = (vec![0.0; hand.tendon_count()], vec![0.0; hand.tendon_count()]);
    for j in 0..hand.joint_count() {
        let mut qp = q.to_vec();
        qp[j] += h;
        let mut qm = q.to_vec();
        qm[j] -= h;
        solve::tendon_lengths(hand, &qp, &mut up).unwrap();
        solve::tendon_lengths(hand, &qm, &mut down).unwrap();
        for t in 0..hand.tendon_count() {
            arms[t][j] = -(up[t] - down[t]) / (2.0 * h);
        }
    }
    arms
}

/// Poses spread over the joint ranges (couplings ignored: the lengths are defined anyway);
/// with `abduct` false the narrower joint of two on one bone (an abduction) stays at 0.
fn poses(hand: &Hand, n: usize, abduct: bool) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(11);
    let range = |j: &crate::hand::Joint| j.max_rad - j.min_rad;
    let narrower = |info: &crate::hand::JointInfo| {
        let m = &hand.chains[info.chain].model;
        let j = &m.joints[info.local];
        (0..m.joint_count)
            .any(|k| k != info.local && m.joints[k].segment == j.segment && range(&m.joints[k]) > range(j))
    };
    let mut out = if abduct { vec![hand.rest_pose()] } else { Vec::new() };
    for _ in 0..n {
        let q = hand
            .joints
            .iter()
            .map(|info| {
                let j = hand.joint(info);
                if narrower(info) && !abduct {
                    0.0
                } else {
                    j.min_rad + range(j) * rng.next_f64()
                }
            })
            .collect();
        out.push(q);
    }
    out
}

/// Worst relative error of the plant's moment arms (by differences) against the hand
/// file's times the factors, over `poses`, where the hand file's arm is over `least_mm`.
fn worst_arm_error(hand: &Hand, m: &Mismatch, poses: &[Vec<f64>], least_mm: f64) -> f64 {
    let plant = m.apply(hand, "s.ron").unwrap();
    let mut worst: f64 = 0.0;
    for q in poses {
        let nominal = arms_by_differences(hand, q);
        let perturbed = arms_by_differences(&plant, q);
        for t in 0..hand.tendon_count() {
            for &g in &hand.tendons[t].crossed {
                if nominal[t][g].abs() > least_mm {
                    let want = m.arm_factor(hand, t, g) * nominal[t][g];
                    worst = worst.max(((perturbed[t][g] - want) / want).abs());
                }
            }
        }
    }
    worst
}

#[test]
fn path_moment_arms_scale_by_their_factors_over_the_range() {
    let hand = test_finger();
    for seed in 1..=5 {
        let m = drawn(&hand, seed);
        // At zero abduction, over the whole flexion range: exact but for the differences.
        let flexing = worst_arm_error(&hand, &m, &poses(&hand, 40, false), 0.5);
        assert!(flexing < 1e-3, "seed {seed}: {flexing}");
        // Abducted, an MCP's two factors mix (they are drawn within 5 % of each other).
        let abducting = worst_arm_error(&hand, &m, &poses(&hand, 40, true), 1.0);
        assert!(abducting < SHARED_CENTRE_ARM_SPREAD, "seed {seed}: {abducting}");
    }
}

#[test]
fn pulley_moment_arms_scale_exactly() {
    let hand = robot_hand();
    let m = drawn(&hand, 3);
    let worst = worst_arm_error(&hand, &m, &poses(&hand, 10, true), 0.5);
    assert!(worst < 1e-6, "{worst}");
    // Every crossed joint has a factor, and some of them are well off 1.
    let off = m.tendons.iter().flat_map(|t| &t.arm_factors).filter(|a| (a.factor - 1.0).abs() > 0.03).count();
    assert!(off > 20, "{off}");
}

#[test]
fn the_drawn_mismatch_is_deterministic_and_within_its_bounds() {
    for hand in [test_finger(), robot_hand()] {
        let a = drawn(&hand, 5);
        assert_eq!(a, drawn(&hand, 5), "{}: same seed, same mismatch", hand.name);
        let b = drawn(&hand, 6);
        assert_ne!(a, b, "{}", hand.name);
        for (t, tm) in hand.tendons.iter().zip(&a.tendons) {
            assert_eq!(t.name, tm.tendon);
            assert_eq!(tm.arm_factors.len(), t.crossed.len(), "{}", t.name);
            let fs: Vec<f64> = tm.arm_factors.iter().map(|a| a.factor).collect();
            assert!(fs.iter().all(|f| (f - 1.0).abs() <= ARM_FACTOR_BOUND + 1e-12), "{}: {fs:?}", t.name);
            let spread =
                fs.iter().cloned().fold(f64::MIN, f64::max) - fs.iter().cloned().fold(f64::MAX, f64::min);
            if fs.len() > 1 {
                assert!(spread >= MIN_DRAWN_ARM_SPREAD, "{}: not a radius error in disguise: {fs:?}", t.name);
            }
        }
        let mut shifted = 0;
        for (info, jm) in hand.joints.iter().zip(&a.joints) {
            let j = hand.joint(info);
            assert_eq!(jm.joint, info.name);
            assert!((jm.nominal_min_deg - j.min_rad.to_degrees()).abs() < 1e-12);
            for (got, nominal) in [(jm.min_deg, jm.nominal_min_deg), (jm.max_deg, jm.nominal_max_deg)] {
                assert!((got - nominal).abs() <= STOP_SHIFT_BOUND_DEG, "{}: {got} vs {nominal}", info.name);
                shifted += usize::from((got - nominal).abs() > 1.0);
            }
            assert!((jm.stiffness_scale - 1.0).abs() <= JOINT_STIFFNESS_BOUND, "{}", info.name);
        }
        assert!(shifted >= hand.joint_count() / 2, "{}: stops a few degrees off: {shifted}", hand.name);
        for n in &a.narrowing {
            assert!((n.k - n.nominal_k).abs() <= NARROWING_K_BOUND + 1e-12 && (0.0..=1.0).contains(&n.k));
        }
        // The plant's hand carries it.
        let plant = a.apply(&hand, "s.ron").unwrap();
        for (g, info) in plant.joints.iter().enumerate() {
            let j = plant.joint(info);
            assert!((j.min_rad.to_degrees() - a.joints[g].min_deg).abs() < 1e-9);
            assert!((j.max_rad.to_degrees() - a.joints[g].max_deg).abs() < 1e-9);
            let nominal = hand.joint(&hand.joints[g]).stiffness_nmm_per_rad;
            assert!((j.stiffness_nmm_per_rad - nominal * a.joints[g].stiffness_scale).abs() < 1e-9);
        }
        // Amplitude 0 is the hand file itself.
        let none = MismatchSpec { seed: Some(5), amplitude: Some(0.0), ..Default::default() };
        assert_eq!(none.resolve(&hand, "s.ron").unwrap().apply(&hand, "s.ron").unwrap(), hand);
    }
}

fn refused(spec: &str) -> String {
    let spec: MismatchSpec = crate::ron_file::parse(spec, crate::ron_file::Optionals::Bare).unwrap();
    match spec.resolve(&test_finger(), "s.ron") {
        Err(SimError::Invalid { path, message }) if path == "s.ron" => message,
        other => panic!("expected s.ron refused, got {other:?}"),
    }
}

#[test]
fn listed_values_win_and_bad_ones_are_named() {
    let hand = test_finger();
    let spec: MismatchSpec = crate::ron_file::parse(
        r#"(seed: 5, moment_arms: [(tendon: "fdp", joint: "index.pip", factor: 0.93)],
            stops: [(joint: "index.mcp_abd", max_shift_deg: -3.0)],
            joint_stiffness: [(joint: "index.mcp_flex", scale: 0.82)],
            narrowing: [(chain: "index", k: 0.5)])"#,
        crate::ron_file::Optionals::Bare,
    )
    .unwrap();
    let m = spec.resolve(&hand, "s.ron").unwrap();
    let d = drawn(&hand, 5);
    let fdp = hand.tendon_index("fdp").unwrap();
    let pip = hand.joint_index("index.pip").unwrap();
    let dip = hand.joint_index("index.dip").unwrap();
    let abd = hand.joint_index("index.mcp_abd").unwrap();
    assert_eq!(m.arm_factor(&hand, fdp, pip), 0.93);
    assert_eq!(m.arm_factor(&hand, fdp, dip), d.arm_factor(&hand, fdp, dip), "the rest drawn as before");
    assert_eq!(m.joints[abd].max_deg, 17.0);
    assert_eq!(m.joints[abd].min_deg, d.joints[abd].min_deg, "an unlisted shift is drawn");
    assert_eq!(m.joints[hand.joint_index("index.mcp_flex").unwrap()].stiffness_scale, 0.82);
    assert_eq!(m.narrowing[0].k, 0.5);
    // Without a seed only the listed values differ from the hand file.
    let spec = MismatchSpec { seed: None, ..spec };
    let m = spec.resolve(&hand, "s.ron").unwrap();
    assert_eq!(m.arm_factor(&hand, fdp, dip), 1.0);
    assert_eq!(m.joints[abd].min_deg, -20.0);

    let err = refused(r#"(moment_arms: [(tendon: "fdq", joint: "index.pip", factor: 1.0)])"#);
    assert!(err.contains("fdq") && err.contains("fds"), "{err}");
    let err = refused(r#"(moment_arms: [(tendon: "fds", joint: "index.dip", factor: 1.05)])"#);
    assert!(err.contains("does not cross `index.dip`") && err.contains("index.pip"), "{err}");
    let err = refused(r#"(moment_arms: [(tendon: "fds", joint: "index.pip", factor: 2.0)])"#);
    assert!(err.contains("factor 2") && err.contains("[0.5, 1.5]"), "{err}");
    let err = refused(r#"(stops: [(joint: "index.pipp", min_shift_deg: 1.0)])"#);
    assert!(err.contains("index.pipp") && err.contains("index.dip"), "{err}");
    let err = refused(r#"(stops: [(joint: "index.pip", min_shift_deg: 20.0)])"#);
    assert!(err.contains("20 deg") && err.contains("±15"), "{err}");
    let err = refused(r#"(joint_stiffness: [(joint: "index.pip", scale: 0.0)])"#);
    assert!(err.contains("scale 0") && err.contains("index.pip"), "{err}");
    let err = refused(r#"(narrowing: [(chain: "middle", k: 0.5)])"#);
    assert!(err.contains("`middle`") && err.contains("index"), "{err}");
    let err = refused(r#"(amplitude: 2.0)"#);
    assert!(err.contains("amplitude 2") && err.contains("[0, 1]"), "{err}");
}

#[test]
fn every_shipped_hand_takes_a_drawn_mismatch() {
    for source in [
        include_str!("../../../hands/human.ron"),
        include_str!("../../../hands/robot-hand-wrist.ron"),
        include_str!("../../../hands/test-finger.ron"),
        include_str!("../../../hands/robot-hand.ron"),
    ] {
        let hand = Hand::from_ron_str(source).unwrap();
        let m = drawn(&hand, 9);
        // Flexing, the arms hold their factors (an MCP's mix abducted, and a little where a
        // stretch runs along the flexion axis, as the human hand's interossei do).
        let flexing = worst_arm_error(&hand, &m, &poses(&hand, 10, false), 1.0);
        assert!(flexing < 0.01, "{}: {flexing}", hand.name);
        let off = m.tendons.iter().flat_map(|t| &t.arm_factors).filter(|a| a.factor != 1.0).count();
        assert!(
            off * 2 > m.tendons.iter().map(|t| t.arm_factors.len()).sum::<usize>(),
            "{}: {off}",
            hand.name
        );
    }
}
