//! Forward solve on the shipped hands: analytic moment arms against finite differences,
//! fingertip kinematics against hand-computed geometry.

use crate::support::hands::{load, SHIPPED};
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
    assert!(lf[i("edc")] > lo[i("edc")] + 15.0);
}

#[test]
fn wrong_sized_inputs_are_refused() {
    let hand = load("test-finger.ron");
    let mut f = Forward::new(&hand);
    let err = solve::forward(&hand, &[0.0; 3], &mut f).unwrap_err();
    assert_eq!(err, solve::SolveError::WrongLength { what: "joint angles", expected: 4, actual: 3 });
}

const WITH_WRIST: &str = r#"Hand(
    name: "wrist-rig",
    fingers: [
        Finger(
            name: "index",
            base: (translation_mm: (0.0, 0.0, 0.0), rotation_zyx_deg: (90.0, 0.0, 0.0)),
            segments: [
                (name: "metacarpal", length_mm: 60.0),
                (name: "proximal", length_mm: 40.0, joints: [
                    (name: "mcp_flex", axis: (0.0, 1.0, 0.0), limits_deg: (-20.0, 90.0), stiffness_nmm_per_rad: 40.0),
                ]),
            ],
        ),
    ],
    wrist: (
        base: (translation_mm: (0.0, 0.0, 0.0)),
        segments: [(name: "carpus", length_mm: 0.0, joints: [
            (name: "flex", axis: (-1.0, 0.0, 0.0), limits_deg: (-70.0, 75.0), stiffness_nmm_per_rad: 500.0),
            (name: "dev", axis: (0.0, 0.0, 1.0), limits_deg: (-35.0, 20.0), stiffness_nmm_per_rad: 500.0),
        ])],
    ),
    tendons: [
        (
            name: "finger_flexor",
            spool: (servo_id: 1, radius_mm: 8.0, winding: Positive),
            length_limits_mm: (1.0, 200.0), max_tension_n: 50.0, stiffness_n_per_mm: 50.0,
            routing: Path((points: [
                (body: "index.metacarpal", at_mm: (45.0, 0.0, -8.0)),
                (body: "index.proximal", at_mm: (15.0, 0.0, -8.0)),
            ])),
        ),
        (
            name: "wrist_flexor",
            spool: (servo_id: 2, radius_mm: 8.0, winding: Positive),
            length_limits_mm: (1.0, 200.0), max_tension_n: 50.0, stiffness_n_per_mm: 50.0,
            routing: Path((points: [
                (body: "forearm", at_mm: (0.0, -80.0, -15.0)),
                (body: "palm", at_mm: (5.0, 30.0, -10.0)),
            ])),
        ),
        (
            name: "wrist_extensor",
            spool: (servo_id: 3, radius_mm: 8.0, winding: Positive),
            length_limits_mm: (1.0, 200.0), max_tension_n: 50.0, stiffness_n_per_mm: 50.0,
            routing: Path((points: [
                (body: "forearm", at_mm: (0.0, -80.0, 15.0)),
                (body: "index.metacarpal", at_mm: (20.0, 0.0, 10.0)),
            ])),
        ),
    ],
)"#;

#[test]
fn a_wrist_is_its_own_chain_with_tendons_from_the_forearm() {
    let hand = Hand::from_ron_str(WITH_WRIST).unwrap();
    let wrist = hand.wrist.unwrap();
    assert_eq!(hand.chains[wrist].name, "wrist");
    assert_eq!(hand.joint_index("wrist.flex"), Some(1));
    let flexor = hand.tendon_index("wrist_flexor").unwrap();
    assert_eq!(hand.tendons[flexor].chain, wrist);
    assert_eq!(hand.tendons[hand.tendon_index("wrist_extensor").unwrap()].chain, wrist);
    for u in [0.1, 0.5, 0.9] {
        let q: Vec<f64> = hand
            .joints
            .iter()
            .map(|i| {
                let j = hand.joint(i);
                j.min_rad + u * (j.max_rad - j.min_rad)
            })
            .collect();
        check_fd(&hand, &q);
    }
    // Flexing the wrist (about -x: the palm swings to -z, palmar) shortens the palmar flexor.
    let mut q = hand.rest_pose();
    let mut f0 = Forward::new(&hand);
    solve::forward(&hand, &q, &mut f0).unwrap();
    q[1] = 0.5;
    let mut f1 = Forward::new(&hand);
    solve::forward(&hand, &q, &mut f1).unwrap();
    assert!(f1.lengths_mm[flexor] < f0.lengths_mm[flexor] - 5.0);
    assert!(f0.moment_arms.get(flexor, 1) > 5.0 && f0.moment_arms.get(flexor, 0) == 0.0);
    // Fingertips are in the hand frame: the wrist does not move them there.
    let tip0 = solve::fingertip(&hand, 0, &hand.rest_pose()).unwrap();
    let tip1 = solve::fingertip(&hand, 0, &q).unwrap();
    assert!((tip0 - tip1).length() < 1e-12);
}

#[test]
fn every_tendon_of_the_shipped_hands_stays_within_its_length_limits_over_the_joint_range() {
    for name in SHIPPED {
        let hand = load(name);
        let mut l = vec![0.0; hand.tendon_count()];
        for s in 0..200u64 {
            let u: Vec<f64> = (0..32).map(|i| ((s * 7919 + i * 104_729) % 1000) as f64 / 1000.0).collect();
            let q = crate::support::poses::pose_inside(&hand, &u, 0.0);
            solve::tendon_lengths(&hand, &q, &mut l).unwrap();
            for (t, td) in hand.tendons.iter().enumerate() {
                assert!(
                    l[t] >= td.min_length_mm && l[t] <= td.max_length_mm,
                    "{name}: {} at {} mm outside [{}, {}]",
                    td.name,
                    l[t],
                    td.min_length_mm,
                    td.max_length_mm
                );
            }
        }
    }
}
