//! Forward solve on the shipped hands: analytic moment arms against finite differences,
//! fingertip kinematics against hand-computed geometry.

mod common;

use common::{load, SHIPPED};
use proptest::prelude::*;
use tendon::hand::Hand;
use tendon::solve::{self, Forward};

/// A pose within joint limits (ignoring couplings: forward does not need them).
fn pose_from_unit(hand: &Hand, u: &[f64]) -> Vec<f64> {
    hand.joints
        .iter()
        .zip(u)
        .map(|(info, &s)| {
            let j = hand.joint(info);
            j.min_rad + s * (j.max_rad - j.min_rad)
        })
        .collect()
}

fn check_fd(hand: &Hand, q: &[f64]) {
    let mut f = Forward::new(hand);
    solve::forward(hand, q, &mut f).unwrap();
    let h = 1e-6;
    let mut plus = vec![0.0; hand.tendon_count()];
    let mut minus = vec![0.0; hand.tendon_count()];
    for j in 0..hand.joint_count() {
        let mut qp = q.to_vec();
        qp[j] += h;
        let mut qm = q.to_vec();
        qm[j] -= h;
        solve::tendon_lengths(hand, &qp, &mut plus).unwrap();
        solve::tendon_lengths(hand, &qm, &mut minus).unwrap();
        for t in 0..hand.tendon_count() {
            let fd = -(plus[t] - minus[t]) / (2.0 * h);
            let analytic = f.moment_arms.get(t, j);
            assert!(
                (fd - analytic).abs() < 1e-5 * (1.0 + fd.abs()),
                "{}: tendon {} joint {}: analytic {analytic} fd {fd}",
                hand.name,
                hand.tendons[t].name,
                hand.joints[j].name
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    #[test]
    fn moment_arms_match_finite_differences(u in proptest::collection::vec(0.0..1.0f64, 32), which in 0..3usize) {
        let hand = load(SHIPPED[which]);
        let q = pose_from_unit(&hand, &u[..hand.joint_count()]);
        check_fd(&hand, &q);
    }
}

#[test]
fn straight_finger_tip_is_the_sum_of_its_segments() {
    let hand = load("test-finger.ron");
    let q = vec![0.0; hand.joint_count()];
    let tip = solve::fingertip(&hand, 0, &q).unwrap();
    // Base rotated 90 deg about z: the finger points along +y of the hand frame.
    assert!((tip - glam::DVec3::new(0.0, 60.0 + 42.0 + 26.0 + 20.0, 0.0)).length() < 1e-9, "{tip}");
}

#[test]
fn flexing_the_mcp_by_90_degrees_points_the_finger_into_the_palm() {
    let hand = load("test-finger.ron");
    let q =
        hand.pose_from_degrees(&[("index.mcp_flex", 90.0), ("index.pip", 0.0), ("index.dip", 0.0)]).unwrap();
    let tip = solve::fingertip(&hand, 0, &q).unwrap();
    // Palmar is -z; the rest of the finger (42 + 26 + 20 mm) hangs down from the MCP.
    let expected = glam::DVec3::new(0.0, 60.0, -(42.0 + 26.0 + 20.0));
    assert!((tip - expected).length() < 1e-9, "{tip}");
}

#[test]
fn pulleys_give_constant_moment_arms() {
    let hand = load("robot-hand.ron");
    let q = hand.pose("fist").unwrap().to_vec();
    let mut f = Forward::new(&hand);
    solve::forward(&hand, &q, &mut f).unwrap();
    let t = hand.tendon_index("flex_index").unwrap();
    let j = hand.joint_index("index.pip").unwrap();
    assert_eq!(f.moment_arms.get(t, j), 6.0);
    // l = 250 - 8 * mcp - 6 * pip - 4 * dip
    let expected = 250.0 - 8.0 * q[j - 1] - 6.0 * q[j] - 4.0 * q[j + 1];
    assert!((f.lengths_mm[t] - expected).abs() < 1e-12);
}

#[test]
fn flexors_shorten_and_extensors_lengthen_when_the_finger_flexes() {
    let hand = load("test-finger.ron");
    let open = hand.pose("open").unwrap().to_vec();
    let fist = hand.pose("fist").unwrap().to_vec();
    let mut lo = vec![0.0; 5];
    let mut lf = vec![0.0; 5];
    solve::tendon_lengths(&hand, &open, &mut lo).unwrap();
    solve::tendon_lengths(&hand, &fist, &mut lf).unwrap();
    let i = |n| hand.tendon_index(n).unwrap();
    assert!(lf[i("fdp")] < lo[i("fdp")] - 20.0);
    assert!(lf[i("fds")] < lo[i("fds")] - 15.0);
    assert!(lf[i("ext")] > lo[i("ext")] + 15.0);
}

#[test]
fn wrong_sized_inputs_are_refused() {
    let hand = load("test-finger.ron");
    let mut f = Forward::new(&hand);
    let err = solve::forward(&hand, &[0.0; 3], &mut f).unwrap_err();
    assert_eq!(err, solve::SolveError::WrongLength { what: "joint angles", expected: 4, actual: 3 });
}
