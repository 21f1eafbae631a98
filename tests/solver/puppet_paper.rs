//! Puppet mode against the muscle-control paper's own formulas: the three FDP cases
//! (DIP, then PIP, then MCP flexing) and the second dorsal interosseous (cosine rule).
//!
//! The finger is the paper's line model (bones as segments on one line, joints at their
//! ends); the FDP string runs from the base of the metacarpal to the middle of the distal
//! phalanx, its muscle far down the metacarpal axis; the interosseous string runs from the
//! middle of the neighbouring metacarpal to the middle of the proximal phalanx. The
//! expected angles are computed here from the paper's construction (points E, vectors e, f,
//! b, c and their dot products), independently of the solver, which only root-finds on the
//! path length.

use crate::support::paths::repo_path;

use glam::DVec3;
use tendon::hand::Hand;
use tendon::solve;

const META: f64 = 60.0;
const PROX: f64 = 40.0;
const MID: f64 = 25.0;
const DIST: f64 = 20.0;
const DIP_MAX: f64 = 80.0;
const PIP_MAX: f64 = 100.0;
const MCP_MAX: f64 = 90.0;

fn line_finger() -> Hand {
    let src = format!(
        r#"Hand(
    name: "paper-finger",
    fingers: [
        Finger(
            name: "f",
            base: (translation_mm: (0.0, 0.0, 0.0)),
            segments: [
                (name: "metacarpal", length_mm: {META}),
                (name: "proximal", length_mm: {PROX}, joints: [
                    (name: "mcp", axis: (0.0, 1.0, 0.0), limits_deg: (0.0, {MCP_MAX}), stiffness_nmm_per_rad: 1.0),
                ]),
                (name: "middle", length_mm: {MID}, joints: [
                    (name: "pip", axis: (0.0, 1.0, 0.0), limits_deg: (0.0, {PIP_MAX}), stiffness_nmm_per_rad: 1.0),
                ]),
                (name: "distal", length_mm: {DIST}, joints: [
                    (name: "dip", axis: (0.0, 1.0, 0.0), limits_deg: (0.0, {DIP_MAX}), stiffness_nmm_per_rad: 1.0),
                ]),
            ],
        ),
    ],
    tendons: [
        (
            name: "fdp",
            spool: (servo_id: 1, radius_mm: 8.0, winding: Positive),
            length_limits_mm: (1.0, 200.0),
            max_tension_n: 50.0,
            stiffness_n_per_mm: 50.0,
            routing: Path((
                muscle_toward: (-1.0, 0.0, 0.0),
                points: [
                    (body: "f.metacarpal", at_mm: (0.0, 0.0, 0.0)),
                    (body: "f.distal", at_mm: ({half}, 0.0, 0.0)),
                ],
            )),
            puppet_order: ["f.dip", "f.pip", "f.mcp"],
        ),
    ],
)"#,
        half = DIST / 2.0
    );
    Hand::from_ron_str(&src).unwrap()
}

fn angle_deg(u: DVec3, v: DVec3) -> f64 {
    (u.dot(v) / (u.length() * v.length())).clamp(-1.0, 1.0).acos().to_degrees()
}

/// A point flexed in the x-z plane: `from + len * (cos t, 0, -sin t)`, t the cumulative flexion.
fn along(from: DVec3, len: f64, t_deg: f64) -> DVec3 {
    let t = t_deg.to_radians();
    from + len * DVec3::new(t.cos(), 0.0, -t.sin())
}

/// The paper's `180 - (beta + omega + alpha)` at `joint`: `a` the string left after the bones
/// proximal to the joint, `b` the joint-to-midpoint distance, `alpha` from vectors b and c.
fn paper_angle(p: f64, cp: DVec3, joint: DVec3, midpoint: DVec3, next_joint: Option<DVec3>) -> f64 {
    let a = p - (joint - cp).length();
    let b = (midpoint - joint).length();
    let beta = (a / b).asin().to_degrees();
    let h = (b * b - a * a).sqrt();
    let e_point = DVec3::new(joint.x, joint.y, -h);
    let e = e_point - joint;
    let f = cp - joint;
    let omega = angle_deg(e, f);
    let alpha = next_joint.map_or(0.0, |c| angle_deg(midpoint - joint, c - joint));
    180.0 - (beta + omega + alpha)
}

#[test]
fn case_1_the_dip_flexes_first() {
    let hand = line_finger();
    let cp = DVec3::ZERO;
    let dip = DVec3::new(META + PROX + MID, 0.0, 0.0);
    for p in [134.0, 131.0, 128.0, 127.0] {
        // The midpoint of the distal phalanx before flexion, as the paper's vectors need a
        // configuration: E and f do not depend on phi; b (the half distal) is its length.
        let midpoint = dip + DVec3::new(DIST / 2.0, 0.0, 0.0);
        let phi = paper_angle(p, cp, dip, midpoint, None);
        let mut q = vec![0.0; 3];
        let r = solve::puppet(&hand, 0, p, &[0.0; 3], &mut q).unwrap();
        assert_eq!(r.moving_joint, Some(2), "p = {p}");
        assert!(r.at_limit.is_empty());
        assert!(
            (q[2].to_degrees() - phi).abs() < 1e-9,
            "p = {p}: dip {} deg, paper {phi} deg",
            q[2].to_degrees()
        );
        assert_eq!((q[0], q[1]), (0.0, 0.0));
        assert!((r.path_length_mm - p).abs() < 1e-9);
    }
}

#[test]
fn case_2_the_pip_flexes_once_the_dip_is_at_its_limit() {
    let hand = line_finger();
    let cp = DVec3::ZERO;
    let pip = DVec3::new(META + PROX, 0.0, 0.0);
    let dip = along(pip, MID, 0.0);
    let midpoint = along(dip, DIST / 2.0, DIP_MAX);
    for p in [126.0, 118.0, 110.0, 100.0] {
        let gamma = paper_angle(p, cp, pip, midpoint, Some(dip));
        assert!(gamma > 0.0 && gamma < PIP_MAX, "{gamma}");
        let mut q = vec![0.0; 3];
        let r = solve::puppet(&hand, 0, p, &[0.0; 3], &mut q).unwrap();
        assert_eq!(r.moving_joint, Some(1), "p = {p}");
        assert_eq!(r.at_limit, vec![2]);
        assert!((q[2].to_degrees() - DIP_MAX).abs() < 1e-12);
        assert!(
            (q[1].to_degrees() - gamma).abs() < 1e-9,
            "p = {p}: pip {} deg, paper {gamma} deg",
            q[1].to_degrees()
        );
        assert_eq!(q[0], 0.0);
    }
}

#[test]
fn case_3_the_mcp_flexes_once_both_ip_joints_are_at_their_limits() {
    let hand = line_finger();
    let cp = DVec3::ZERO;
    let mcp = DVec3::new(META, 0.0, 0.0);
    let pip = along(mcp, PROX, 0.0);
    let dip = along(pip, MID, PIP_MAX);
    let midpoint = along(dip, DIST / 2.0, PIP_MAX + DIP_MAX);
    // The string when the PIP reaches its limit, and when the MCP does.
    let p_start = (midpoint - cp).x;
    let mut q_full = vec![(MCP_MAX).to_radians(), PIP_MAX.to_radians(), DIP_MAX.to_radians()];
    let mut l = vec![0.0];
    solve::tendon_lengths(&hand, &q_full, &mut l).unwrap();
    let p_end = l[0];
    for s in [0.1, 0.4, 0.7, 0.95] {
        let p = p_start + s * (p_end - p_start);
        let theta = paper_angle(p, cp, mcp, midpoint, Some(pip));
        assert!(theta > 0.0 && theta < MCP_MAX, "{theta}");
        let mut q = vec![0.0; 3];
        let r = solve::puppet(&hand, 0, p, &[0.0; 3], &mut q).unwrap();
        assert_eq!(r.moving_joint, Some(0), "p = {p}");
        assert_eq!(r.at_limit, vec![2, 1]);
        assert!(
            (q[0].to_degrees() - theta).abs() < 1e-9,
            "p = {p}: mcp {} deg, paper {theta} deg",
            q[0].to_degrees()
        );
    }
    // Shorter than the fully flexed finger allows: everything at its limit.
    let r = solve::puppet(&hand, 0, p_end - 1.0, &[0.0; 3], &mut q_full).unwrap();
    assert!(r.fully_flexed && r.moving_joint.is_none());
    assert_eq!(r.at_limit, vec![2, 1, 0]);
    // Longer than the straight finger: the string is slack and nothing moves.
    let mut q = vec![0.0; 3];
    let r = solve::puppet(&hand, 0, 140.0, &[0.0; 3], &mut q).unwrap();
    assert!(r.slack);
    assert_eq!(q, vec![0.0; 3]);
}

#[test]
fn the_second_dorsal_interosseous_abducts_by_the_cosine_rule() {
    // Finger 1 along +x from the origin; finger 2 beside it, 20 mm towards +y. C: the middle
    // of finger 2's metacarpal; A: the middle of finger 1's proximal phalanx.
    let src = r#"Hand(
    name: "paper-interosseous",
    fingers: [
        Finger(
            name: "one",
            base: (translation_mm: (0.0, 0.0, 0.0)),
            segments: [
                (name: "metacarpal", length_mm: 60.0),
                (name: "proximal", length_mm: 40.0, joints: [
                    (name: "mcp_abd", axis: (0.0, 0.0, 1.0), limits_deg: (-30.0, 30.0), stiffness_nmm_per_rad: 1.0),
                    (name: "mcp_flex", axis: (0.0, 1.0, 0.0), limits_deg: (0.0, 90.0), stiffness_nmm_per_rad: 1.0),
                ]),
            ],
        ),
        Finger(
            name: "two",
            base: (translation_mm: (0.0, 20.0, 0.0)),
            segments: [(name: "metacarpal", length_mm: 60.0)],
        ),
    ],
    tendons: [
        (
            name: "di2",
            spool: (servo_id: 1, radius_mm: 8.0, winding: Positive),
            length_limits_mm: (1.0, 200.0),
            max_tension_n: 50.0,
            stiffness_n_per_mm: 50.0,
            routing: Path((points: [
                (body: "two.metacarpal", at_mm: (30.0, 0.0, 0.0)),
                (body: "one.proximal", at_mm: (20.0, 0.0, 0.0)),
            ])),
            puppet_order: ["one.mcp_abd"],
        ),
    ],
)"#;
    let hand = Hand::from_ron_str(src).unwrap();
    let mcp = DVec3::new(60.0, 0.0, 0.0);
    let c = DVec3::new(30.0, 20.0, 0.0);
    let base = DVec3::ZERO;
    let a = 20.0f64;
    let b = (mcp - c).length();
    for p in [53.0, 51.0, 49.0, 47.0] {
        // The paper: theta = 180 - [(180/pi) acos((p^2 - a^2 - b^2) / (-2ab)) + (e . f)].
        let alpha = (180.0 / std::f64::consts::PI) * ((p * p - a * a - b * b) / (-2.0 * a * b)).acos();
        let beta = angle_deg(c - mcp, base - mcp);
        let theta = 180.0 - (alpha + beta);
        let mut q = vec![0.0; 2];
        let r = solve::puppet(&hand, 0, p, &[0.0; 2], &mut q).unwrap();
        if theta <= 30.0 {
            assert_eq!(r.moving_joint, Some(0));
            assert!(
                (q[0].to_degrees() - theta).abs() < 1e-9,
                "p = {p}: abd {} deg, paper {theta} deg",
                q[0].to_degrees()
            );
        } else {
            // Past the limit: placed at the maximum, the finger fully abducted.
            assert_eq!(r.at_limit, vec![0]);
            assert!(r.fully_flexed);
            assert!((q[0].to_degrees() - 30.0).abs() < 1e-12);
        }
        assert_eq!(q[1], 0.0, "flexion untouched");
    }
}

#[test]
fn the_shipped_human_fdp_flexes_dip_then_pip_then_mcp() {
    let hand = Hand::load(repo_path("hands/human.ron")).unwrap();
    let t = hand.tendon_index("fdp_index").unwrap();
    let open = hand.pose("open").unwrap().to_vec();
    let mut l = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &open, &mut l).unwrap();
    let (dip, pip, mcp) = (
        hand.joint_index("index.dip").unwrap(),
        hand.joint_index("index.pip").unwrap(),
        hand.joint_index("index.mcp_flex").unwrap(),
    );
    let mut q = open.clone();
    let mut stages = Vec::new();
    for pull_mm in [2.0, 8.0, 15.0, 25.0, 60.0] {
        let r = solve::puppet(&hand, t, l[t] - pull_mm, &open, &mut q).unwrap();
        hand.check_pose(&q).unwrap();
        stages.push(r.moving_joint);
        if r.moving_joint.is_some() {
            assert!((r.path_length_mm - (l[t] - pull_mm)).abs() < 1e-9);
        }
    }
    assert_eq!(stages[0], Some(dip));
    assert!(stages.contains(&Some(pip)) && stages.contains(&Some(mcp)), "{stages:?}");
    // Only the index moved.
    for (j, (a, b)) in q.iter().zip(&open).enumerate() {
        if ![dip, pip, mcp].contains(&j) {
            assert_eq!(a, b, "{}", hand.joints[j].name);
        }
    }
}

#[test]
fn on_a_coupled_finger_the_leader_takes_the_stage_and_drags_its_follower() {
    let hand = Hand::load(repo_path("hands/robot-hand.ron")).unwrap();
    let t = hand.tendon_index("flex_index").unwrap();
    let rest = hand.rest_pose();
    let mut l = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &rest, &mut l).unwrap();
    let (mcp, pip, dip) = (
        hand.joint_index("index.mcp_flex").unwrap(),
        hand.joint_index("index.pip").unwrap(),
        hand.joint_index("index.dip").unwrap(),
    );
    let mut q = rest.clone();
    // Pulleys: l = 250 - 8 mcp - 6 pip - 4 dip, dip = 0.8 pip: the PIP stage shortens the
    // path by 9.2 mm per radian.
    let r = solve::puppet(&hand, t, l[t] - 9.2, &rest, &mut q).unwrap();
    assert_eq!(r.moving_joint, Some(pip));
    assert!((q[pip] - 1.0).abs() < 1e-12 && (q[dip] - 0.8).abs() < 1e-12 && q[mcp] == 0.0, "{q:?}");
    // Past the PIP's limit (100 deg; the DIP's 80 deg allows exactly that) the MCP moves.
    let pip_max = 100f64.to_radians();
    let r = solve::puppet(&hand, t, l[t] - 9.2 * pip_max - 8.0 * 0.5, &rest, &mut q).unwrap();
    assert_eq!((r.moving_joint, r.at_limit.clone()), (Some(mcp), vec![pip]));
    assert!((q[mcp] - 0.5).abs() < 1e-12, "{}", q[mcp]);
    hand.check_pose(&q).unwrap();
}
