//! Inverse solves on the shipped hands: the simultaneous round trip in both formulations,
//! limits never violated, over-constrained lengths, fingertip IK from perturbed starts.

use crate::support::hands::{load, SHIPPED};
use crate::support::poses::{energy, is_stable_minimum, pose_inside, well_reaches};
use proptest::prelude::*;
use tendon::solve::{
    self, Equilibrium, Pretension, PretensionedLengths, ReachTarget, SimultaneousMode, SimultaneousOptions,
    SolveError,
};

const DEG: f64 = 1e-4 * std::f64::consts::PI / 180.0;

fn assert_pose_close(hand: &tendon::hand::Hand, got: &[f64], want: &[f64]) {
    for (j, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() < DEG,
            "{}: got {} deg, want {} deg",
            hand.joints[j].name,
            g.to_degrees(),
            w.to_degrees()
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Lengths from a pose, with the designed pretension, solved as one-sided springs,
    /// give back the pose and the tensions. The robot hand holds every pose.
    #[test]
    fn spring_round_trip_on_the_robot_hand(u in proptest::collection::vec(0.0..1.0f64, 20)) {
        let hand = load("robot-hand.ron");
        let q = pose_inside(&hand, &u, 0.02);
        let mut cmd = PretensionedLengths::new(&hand);
        solve::lengths_for_pose(&hand, &q, 5.0, &mut cmd).unwrap();
        let mut eq = Equilibrium::new(&hand);
        solve::solve_lengths(&hand, &cmd.lengths_mm, &SimultaneousOptions::default(), &mut eq).unwrap();
        assert_pose_close(&hand, &eq.joints_rad, &q);
        for t in 0..hand.tendon_count() {
            prop_assert!((eq.path_lengths_mm[t] - cmd.path_lengths_mm[t]).abs() < 1e-6);
            prop_assert!((eq.tensions_n[t] - cmd.tensions_n[t]).abs() < 1e-4, "{}", hand.tendons[t].name);
            prop_assert!(eq.taut[t]);
        }
    }

    /// The same on the path-routed hands, with tendons allowed to go slack where the pose
    /// needs no pull from them (their strings 1 mm longer than their paths): the human hand
    /// has no lumbricals and cannot hold most poses with every tendon taut. Poses no set of
    /// pulling tendons can hold are refused by `lengths_for_pose_with` and skipped. Moment
    /// arms change with the pose and the spring energy can have more than one minimum, so the
    /// solve starts a few degrees away, as a plant stepping in time or a controller tracking
    /// its last pose does. Some minima are strict yet so shallow that the energy turns down
    /// a fraction of a degree away along their softest direction (a barrier of 1e-7 N mm has
    /// been seen): a start beyond that lies in another basin, and the solve rightly settles
    /// elsewhere. There the claim is the weaker one: the solve converges, downhill from the
    /// start. From the pose itself the round trip always holds.
    #[test]
    fn spring_round_trip_on_path_routed_hands(
        u in proptest::collection::vec(0.0..1.0f64, 20),
        p in proptest::collection::vec(-1.0..1.0f64, 20),
        which in 0..2usize,
    ) {
        let hand = load(["test-finger.ron", "human.ron"][which]);
        let q = pose_inside(&hand, &u, 0.02);
        let mut cmd = PretensionedLengths::new(&hand);
        let plan = Pretension { target_n: 5.0, floor_n: 0.0, slack_mm: 1.0 };
        match solve::lengths_for_pose_with(&hand, &q, &plan, &mut cmd) {
            Err(SolveError::TensionInfeasible { .. } | SolveError::TensionAboveLimit { .. }) => return Ok(()),
            other => other.unwrap(),
        }
        // Strings pulling over a joint can balance it unstably (a saddle of the energy): no
        // minimiser returns such a pose, and the hand would not stay there either.
        if !is_stable_minimum(&hand, &q, &cmd.lengths_mm) {
            return Ok(());
        }
        let start: Vec<f64> = q.iter().zip(&p).map(|(x, p)| x + 0.05 * p).collect(); // up to ~3 degrees away
        let radius_rad = q.iter().zip(&start).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        let in_the_well = well_reaches(&hand, &q, &cmd.lengths_mm, radius_rad);
        for from in [&q, &start] {
            let mut eq = Equilibrium::new(&hand);
            eq.joints_rad.copy_from_slice(from);
            solve::solve_lengths(&hand, &cmd.lengths_mm, &SimultaneousOptions::default(), &mut eq).unwrap();
            hand.check_pose(&eq.joints_rad).unwrap();
            if from == &start && !in_the_well {
                let settled = energy(&hand, &eq.joints_rad, &cmd.lengths_mm);
                let started = energy(&hand, &start, &cmd.lengths_mm);
                prop_assert!(settled <= started + 1e-9, "{} N mm from {}", settled, started);
                continue;
            }
            assert_pose_close(&hand, &eq.joints_rad, &q);
            for t in 0..hand.tendon_count() {
                prop_assert!((eq.path_lengths_mm[t] - cmd.path_lengths_mm[t]).abs() < 1e-6);
                prop_assert!((eq.tensions_n[t] - cmd.tensions_n[t]).abs() < 1e-3, "{}", hand.tendons[t].name);
                prop_assert_eq!(eq.taut[t], cmd.tensions_n[t] > 0.0);
            }
        }
    }

    /// Path lengths of a pose, solved as hard constraints from the rest pose, give back the
    /// pose: every shipped hand, every pose inside the limits.
    #[test]
    fn exact_round_trip_on_every_shipped_hand(
        u in proptest::collection::vec(0.0..1.0f64, 20),
        which in 0..3usize,
    ) {
        let hand = load(SHIPPED[which]);
        let q = pose_inside(&hand, &u, 0.02);
        let mut lengths = vec![0.0; hand.tendon_count()];
        solve::tendon_lengths(&hand, &q, &mut lengths).unwrap();
        let mut eq = Equilibrium::new(&hand);
        let options = SimultaneousOptions { mode: SimultaneousMode::Exact, ..SimultaneousOptions::default() };
        solve::solve_lengths(&hand, &lengths, &options, &mut eq).unwrap();
        assert_pose_close(&hand, &eq.joints_rad, &q);
        for t in 0..hand.tendon_count() {
            prop_assert!(eq.residual_mm[t].abs() < 1e-6);
        }
    }

    /// Whatever lengths are commanded, the equilibrium stays within the joint limits, the
    /// abduction range and the couplings.
    #[test]
    fn limits_are_never_violated(s in proptest::collection::vec(0.0..1.0f64, 27), which in 0..3usize, exact in any::<bool>()) {
        let hand = load(SHIPPED[which]);
        let rest = hand.rest_pose();
        let mut lengths = vec![0.0; hand.tendon_count()];
        solve::tendon_lengths(&hand, &rest, &mut lengths).unwrap();
        // Random commands: up to 30 mm shorter or 10 mm longer than at rest.
        for (l, s) in lengths.iter_mut().zip(&s) {
            *l += -30.0 + 40.0 * s;
        }
        let mode = if exact { SimultaneousMode::Exact } else { SimultaneousMode::Spring };
        let options = SimultaneousOptions { mode, ..SimultaneousOptions::default() };
        let mut eq = Equilibrium::new(&hand);
        match solve::solve_lengths(&hand, &lengths, &options, &mut eq) {
            Ok(()) | Err(SolveError::Unsatisfiable { .. }) | Err(SolveError::NoConvergence { .. }) => {}
            Err(other) => panic!("{other}"),
        }
        hand.check_pose(&eq.joints_rad).unwrap();
    }

    /// Fingertip IK from a start perturbed away from a pose reaches that pose's fingertip,
    /// within limits, and a coupled DIP stays coupled.
    #[test]
    fn reach_converges_from_perturbed_starts(
        u in proptest::collection::vec(0.0..1.0f64, 20),
        p in proptest::collection::vec(-1.0..1.0f64, 20),
        which in 0..3usize,
    ) {
        let hand = load(SHIPPED[which]);
        let goal = pose_inside(&hand, &u, 0.05);
        for chain in 0..hand.chains.len() {
            let target = solve::fingertip(&hand, chain, &goal).unwrap();
            let mut q = goal.clone();
            for j in hand.chain_joints(chain) {
                q[j] += 0.2 * p[j]; // up to ~11 degrees away
            }
            let range = hand.chain_joints(chain);
            hand.chains[chain].model.clamp(&mut q[range]);
            let result = solve::reach(&hand, chain, &ReachTarget::position(target), &mut q).unwrap();
            prop_assert!(result.position_error_mm < 1e-6);
            hand.check_pose(&q).unwrap();
            let tip = solve::fingertip(&hand, chain, &q).unwrap();
            prop_assert!((tip - target).length() < 1e-6);
        }
    }
}

#[test]
fn a_target_out_of_reach_gives_the_nearest_point_and_the_joint_at_its_limit() {
    let hand = load("test-finger.ron");
    let mut q = hand.rest_pose();
    // Straight ahead, 50 mm beyond the fingertip of the extended finger.
    let target = glam::DVec3::new(0.0, 60.0 + 42.0 + 26.0 + 20.0 + 50.0, 0.0);
    let err = solve::reach(&hand, 0, &ReachTarget::position(target), &mut q).unwrap_err();
    let SolveError::OutOfReach(o) = &err else { panic!("{err}") };
    assert_eq!(o.finger, "index");
    assert!((o.distance_mm - 50.0).abs() < 1e-3, "{err}");
    assert!((glam::DVec3::from(o.nearest_mm) - glam::DVec3::new(0.0, 148.0, 0.0)).length() < 1e-3, "{err}");
    assert!(o.joints_at_limit.contains(&"index.pip".to_string()), "{err}");
    assert!(o.joints_at_limit.contains(&"index.dip".to_string()), "{err}");
    // The solver's one wording check: the message names the finger, the gap and the limits.
    let msg = err.to_string();
    assert!(msg.contains("out of reach of `index`") && msg.contains("50.000 mm away"), "{msg}");
    assert!(msg.contains("at its limit: ") && msg.contains("index.pip"), "{msg}");
}

#[test]
fn reach_with_a_direction_sets_the_distal_phalanx() {
    let hand = load("test-finger.ron");
    let goal = hand
        .pose_from_degrees(&[("index.mcp_flex", 30.0), ("index.pip", 40.0), ("index.dip", 20.0)])
        .unwrap();
    let tip = solve::fingertip(&hand, 0, &goal).unwrap();
    let frames = solve::segment_frames(&hand, 0, &goal).unwrap();
    let dir = frames[3].matrix3.x_axis;
    let mut q = hand.rest_pose();
    let r = solve::reach(&hand, 0, &ReachTarget::position(tip).with_direction(dir), &mut q).unwrap();
    assert!(r.position_error_mm < 1e-6 && r.direction_error_rad < 1e-6, "{r:?}");
    // Position and direction fix the planar chain: the pose comes back.
    assert_pose_close(&hand, &q, &goal);
}

#[test]
fn contradictory_lengths_name_the_tendons_that_over_constrain_the_pose() {
    let hand = load("robot-hand.ron");
    let q = hand.pose("fist").unwrap().to_vec();
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &q, &mut lengths).unwrap();
    let flex = hand.tendon_index("flex_index").unwrap();
    let ext = hand.tendon_index("ext_index").unwrap();
    // Both sides of the index shortened: no pose has both paths that short.
    lengths[flex] -= 5.0;
    lengths[ext] -= 5.0;
    let options = SimultaneousOptions { mode: SimultaneousMode::Exact, ..SimultaneousOptions::default() };
    let mut eq = Equilibrium::new(&hand);
    let err = solve::solve_lengths(&hand, &lengths, &options, &mut eq).unwrap_err();
    let SolveError::Unsatisfiable { tendons, closest_pose_rad } = &err else { panic!("{err}") };
    let names: Vec<&str> = tendons.iter().map(|t| t.tendon.as_str()).collect();
    assert!(names.contains(&"flex_index") && names.contains(&"ext_index"), "{err}");
    assert!(names.iter().all(|n| n.ends_with("_index")), "only the index is over-constrained: {err}");
    hand.check_pose(closest_pose_rad).unwrap();
    // The other fingers still reach their pose.
    let middle = hand.chain_joints(hand.chain_index("middle").unwrap());
    assert_pose_close(&hand, &eq.joints_rad[middle.clone()], &q[middle]);
}

#[test]
fn slack_tendons_carry_no_tension_and_the_finger_rests() {
    let hand = load("test-finger.ron");
    let rest = hand.rest_pose();
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &rest, &mut lengths).unwrap();
    for l in &mut lengths {
        *l += 5.0; // every string 5 mm longer than its path
    }
    let mut eq = Equilibrium::new(&hand);
    eq.joints_rad = hand.pose("fist").unwrap().to_vec(); // start far away
    solve::solve_lengths(&hand, &lengths, &SimultaneousOptions::default(), &mut eq).unwrap();
    assert_pose_close(&hand, &eq.joints_rad, &rest);
    assert!(eq.taut.iter().all(|t| !t) && eq.tensions_n.iter().all(|&t| t == 0.0));
}

#[test]
fn pulling_one_flexor_against_slack_antagonists_balances_the_passive_joints() {
    let hand = load("robot-hand.ron");
    let rest = hand.rest_pose();
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &rest, &mut lengths).unwrap();
    for l in &mut lengths {
        *l += 50.0;
    }
    let flex = hand.tendon_index("flex_index").unwrap();
    lengths[flex] -= 50.0 + 10.0; // 10 mm shorter than at rest
    let mut eq = Equilibrium::new(&hand);
    solve::solve_lengths(&hand, &lengths, &SimultaneousOptions::default(), &mut eq).unwrap();
    assert!(eq.taut[flex]);
    let t = eq.tensions_n[flex];
    // Static balance at each joint of the index: radius * tension = stiffness * angle.
    for (name, r) in [("index.mcp_flex", 8.0), ("index.pip", 6.0)] {
        let j = hand.joint_index(name).unwrap();
        let joint = hand.joint(&hand.joints[j]);
        let torque = joint.stiffness_nmm_per_rad * (eq.joints_rad[j] - joint.rest_rad);
        let dip = hand.joint_index("index.dip").unwrap();
        let follower = if name == "index.pip" {
            let d = hand.joint(&hand.joints[dip]);
            0.8 * (d.stiffness_nmm_per_rad * eq.joints_rad[dip] - 4.0 * t)
        } else {
            0.0
        };
        assert!((r * t - torque - follower).abs() < 1e-6, "{name}: {} vs {}", r * t, torque + follower);
    }
}

#[test]
fn lengths_that_would_stretch_a_tendon_past_its_maximum_tension_are_refused_with_the_closest_pose() {
    let hand = load("robot-hand.ron");
    let q = hand.rest_pose();
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &q, &mut lengths).unwrap();
    let flex = hand.tendon_index("flex_middle").unwrap();
    let ext = hand.tendon_index("ext_middle").unwrap();
    // Flexor and extensor both 3 mm short of their paths: they fight, the springs stretch.
    lengths[flex] -= 3.0;
    lengths[ext] -= 3.0;
    let mut eq = Equilibrium::new(&hand);
    let err = solve::solve_lengths(&hand, &lengths, &SimultaneousOptions::default(), &mut eq).unwrap_err();
    let SolveError::Unsatisfiable { tendons, closest_pose_rad } = &err else { panic!("{err}") };
    let names: Vec<&str> = tendons.iter().map(|t| t.tendon.as_str()).collect();
    assert!(names.contains(&"flex_middle") && names.contains(&"ext_middle"), "{err}");
    assert!(tendons.iter().all(|t| t.tension_n > 80.0), "{err}");
    hand.check_pose(closest_pose_rad).unwrap();
    assert_eq!(&eq.joints_rad, closest_pose_rad);
}

#[test]
fn pretensioned_lengths_refuse_poses_outside_the_limits() {
    let hand = load("robot-hand.ron");
    let mut q = hand.rest_pose();
    q[hand.joint_index("index.mcp_flex").unwrap()] = 2.0; // 115 deg, limit 95
    let mut cmd = PretensionedLengths::new(&hand);
    let err = solve::lengths_for_pose(&hand, &q, 5.0, &mut cmd).unwrap_err();
    assert!(
        matches!(&err, SolveError::Pose(tendon::hand::PoseError::OutOfLimits { joint, .. }) if joint == "index.mcp_flex"),
        "{err}"
    );
}

#[test]
fn a_barely_stable_pose_is_held_from_a_start_a_degree_away() {
    // Human middle finger: MCP 46 deg, PIP 6 deg, DIP 78 deg, the deep flexor near its
    // maximum. The taut tendons' paths curve enough that the energy's softest direction
    // (PIP against DIP) is 100 times softer than the moment arms alone say: steps that
    // leave out the tendons' curvature crawl along it and run out of iterations.
    let hand = load("human.ron");
    let mut u = vec![0.0; 20];
    u[2] = 0.887;
    u[5] = 0.6395;
    u[6] = 0.043;
    u[7] = 0.9963;
    u[8] = 0.8408;
    u[10] = 0.2984;
    u[13] = 0.2925;
    u[14] = 0.9345;
    u[18] = 0.6401;
    let q = pose_inside(&hand, &u, 0.02);
    let mut cmd = PretensionedLengths::new(&hand);
    let plan = Pretension { target_n: 5.0, floor_n: 0.0, slack_mm: 1.0 };
    solve::lengths_for_pose_with(&hand, &q, &plan, &mut cmd).unwrap();
    assert!(is_stable_minimum(&hand, &q, &cmd.lengths_mm));
    let dip = hand.joint_index("middle.dip").unwrap();
    let mut eq = Equilibrium::new(&hand);
    eq.joints_rad.copy_from_slice(&q);
    eq.joints_rad[dip] += 1f64.to_radians();
    solve::solve_lengths(&hand, &cmd.lengths_mm, &SimultaneousOptions::default(), &mut eq).unwrap();
    assert!(eq.iterations < 50, "{} iterations", eq.iterations);
    assert_pose_close(&hand, &eq.joints_rad, &q);
    for t in 0..hand.tendon_count() {
        assert!((eq.tensions_n[t] - cmd.tensions_n[t]).abs() < 1e-3, "{}", hand.tendons[t].name);
    }
}

/// Pulling with constant tensions, the pose balances them against the passive joints:
/// `sum_i T_i a_ij = K_j (q_j - rest_j)` at every joint off its limits (uncoupled ones
/// checked), on path-routed and pulley-routed hands.
#[test]
fn constant_tensions_settle_where_their_torques_balance_the_passive_joints() {
    for (file, pulls) in [
        ("test-finger.ron", vec![("fdp", 1.5), ("edc", 0.5)]),
        ("robot-hand.ron", vec![("flex_index", 2.0), ("ext_index", 1.0), ("abd_thumb", 3.0)]),
    ] {
        let hand = load(file);
        let mut tensions = vec![0.0; hand.tendon_count()];
        for (name, t) in &pulls {
            tensions[hand.tendon_index(name).unwrap()] = *t;
        }
        let mut eq = Equilibrium::new(&hand);
        solve::solve_tensions(&hand, &tensions, &SimultaneousOptions::default(), &mut eq).unwrap();
        let mut fwd = solve::Forward::new(&hand);
        solve::forward(&hand, &eq.joints_rad, &mut fwd).unwrap();
        let mut checked = 0;
        for (chain_index, chain) in hand.chains.iter().enumerate() {
            let m = &chain.model;
            let local = &eq.joints_rad[chain.first_joint..chain.first_joint + m.joint_count];
            for j in 0..m.joint_count {
                let coupled = m.coupling.is_some_and(|c| c.leader == j || c.follower == j);
                let limited = m.abduction_limit.is_some_and(|a| a.abduction == j || a.flexion == j);
                let (lo, hi) = m.bounds(j, local);
                if coupled || limited || local[j] - lo < 1e-6 || hi - local[j] < 1e-6 {
                    continue;
                }
                let g = chain.first_joint + j;
                let torque: f64 =
                    (0..hand.tendon_count()).map(|t| tensions[t] * fwd.moment_arms.get(t, g)).sum();
                let passive = m.joints[j].stiffness_nmm_per_rad * (local[j] - m.joints[j].rest_rad);
                assert!(
                    (torque - passive).abs() < 1e-3 * (1.0 + passive.abs()),
                    "{file} chain {chain_index} {}: tendons {torque} N mm, joint {passive} N mm",
                    hand.joints[g].name
                );
                if torque.abs() > 1e-6 {
                    checked += 1;
                }
            }
        }
        assert!(checked >= 1, "{file}: no loaded joint was free to check");
        for (name, t) in &pulls {
            assert_eq!(eq.tensions_n[hand.tendon_index(name).unwrap()], *t);
        }
    }
}

/// A strong pull drives the joints it spans onto their stops; one too weak for a joint's
/// passive stiffness leaves it between: the thumb abductor's 1 mm arm at the MCP.
#[test]
fn a_constant_tension_reaches_the_stops_only_when_strong_enough() {
    let hand = load("robot-hand.ron");
    let abd = hand.tendon_index("abd_thumb").unwrap();
    let ext = hand.tendon_index("ext_thumb").unwrap();
    let joint = |name: &str| hand.joints.iter().position(|j| j.name == name).unwrap();
    let (cmc_abd, mcp) = (joint("thumb.cmc_abd"), joint("thumb.mcp"));
    let mut tensions = vec![0.0; hand.tendon_count()];
    tensions[abd] = 20.0;
    let mut eq = Equilibrium::new(&hand);
    solve::solve_tensions(&hand, &tensions, &SimultaneousOptions::default(), &mut eq).unwrap();
    assert!(
        (eq.joints_rad[cmc_abd].to_degrees() - 55.0).abs() < 1e-6,
        "{}",
        eq.joints_rad[cmc_abd].to_degrees()
    );
    let mcp_deg = eq.joints_rad[mcp].to_degrees();
    assert!(mcp_deg > 5.0 && mcp_deg < 80.0, "MCP at {mcp_deg} degrees");
    // The extensor pinning the MCP and IP extended while the abductor pulls.
    tensions[ext] = 50.0;
    let mut eq = Equilibrium::new(&hand);
    solve::solve_tensions(&hand, &tensions, &SimultaneousOptions::default(), &mut eq).unwrap();
    assert!((eq.joints_rad[cmc_abd].to_degrees() - 55.0).abs() < 1e-6);
    assert!(
        (eq.joints_rad[mcp].to_degrees() + 22.0 / 0.9).abs() < 1e-6,
        "{}",
        eq.joints_rad[mcp].to_degrees()
    );
    tensions[ext] = -1.0;
    let err = solve::solve_tensions(&hand, &tensions, &SimultaneousOptions::default(), &mut eq).unwrap_err();
    assert!(matches!(&err, SolveError::NotAPull { tendon, .. } if tendon == "ext_thumb"), "{err}");
}
