//! The typing hand on a real hand model: each digit of a [`KeyboardLayout`] mapped to a
//! chain of the hand, fingertip IK ([`solve::reach`]) as the plan's reach check, and the
//! plan's phases solved to joint poses, one minimum-jerk segment each, for the loop.
//!
//! Keys a finger cannot reach are reported by the plan ([`SkipReason::Unreachable`]),
//! with the IK's distance. With a wrist chain the keyboard is fixed in the forearm frame
//! (the hand frame at zero wrist angles): a key out of the finger's reach from the home
//! wrist pose is reached by moving the wrist first (a search over the wrist's range for the
//! pose that lets the finger's IK reach it best), then the finger.

use glam::{DAffine3, DVec3};

use crate::control::keyboard::{
    plan_typing_within_reach, Assignment, Digit, Fingertips, KeyboardLayout, Stroke, StrokeTiming, TypingPlan,
};
use crate::control::trajectory::Trajectory;
use crate::control::ControlError;
use crate::hand::Hand;
use crate::solve::{self, ReachTarget, SolveError};

/// Fingertip error (mm) still counted as reaching a key.
pub const REACH_TOLERANCE_MM: f64 = 0.5;

/// Which chain of the hand each digit is (by name: `thumb`, `index`, ...).
pub fn digit_chains(hand: &Hand) -> [Option<usize>; 5] {
    Digit::ALL.map(|d| hand.chain_index(d.name()))
}

/// The hand frame in the forearm frame at the wrist angles of `q` (identity without a
/// wrist: the keyboard is then in the hand frame).
pub fn forearm_from_hand(hand: &Hand, q: &[f64]) -> DAffine3 {
    let Some(w) = hand.wrist else { return DAffine3::IDENTITY };
    let Ok(frames) = solve::segment_frames(hand, w, q) else { return DAffine3::IDENTITY };
    let c = &hand.chains[w].model;
    match frames.last() {
        Some(f) => *f * DAffine3::from_translation(DVec3::X * c.segments[c.segment_count - 1].length_mm),
        None => DAffine3::IDENTITY,
    }
}

/// Fingertip IK for one digit to a target in the forearm frame, the wrist held where `start`
/// has it.
pub fn reach_digit_from_wrist(hand: &Hand, chain: usize, target_mm: DVec3, start: &[f64]) -> (Vec<f64>, f64) {
    let in_hand = forearm_from_hand(hand, start).inverse().transform_point3(target_mm);
    reach_digit(hand, chain, in_hand, start)
}

/// Fingertip IK for one digit to a target in the forearm frame, moving the wrist when the
/// finger cannot reach it from the wrist angles of `start`: the wrist pose (on a grid over
/// its range, then refined around the best) from which the finger's IK gets closest. Returns
/// the pose, the error and whether the wrist moved.
pub fn reach_digit_with_wrist(
    hand: &Hand,
    chain: usize,
    target_mm: DVec3,
    start: &[f64],
) -> (Vec<f64>, f64, bool) {
    let (q, error) = reach_digit_from_wrist(hand, chain, target_mm, start);
    let Some(w) = hand.wrist else { return (q, error, false) };
    if error <= REACH_TOLERANCE_MM {
        return (q, error, false);
    }
    let r = hand.chain_joints(w);
    let joints = &hand.chains[w].model.joints;
    let mut best = (q, error);
    let mut centre: Vec<f64> = start[r.clone()].to_vec();
    let mut span: Vec<f64> = (0..r.len()).map(|j| 0.5 * (joints[j].max_rad - joints[j].min_rad)).collect();
    for _round in 0..3 {
        let steps = 4i32;
        let mut found = centre.clone();
        let mut grid = vec![0i32; r.len()];
        loop {
            let mut trial = best.0.clone();
            trial[r.clone()].copy_from_slice(&start[r.clone()]);
            for (j, g) in grid.iter().enumerate() {
                let a = centre[j] + span[j] * f64::from(*g - steps) / f64::from(steps);
                trial[r.start + j] = a.clamp(joints[j].min_rad, joints[j].max_rad);
            }
            // The fingers start from `start`, only the wrist changes.
            let mut from = start.to_vec();
            from[r.clone()].copy_from_slice(&trial[r.clone()]);
            let (qq, e) = reach_digit_from_wrist(hand, chain, target_mm, &from);
            let better = e < best.1 - 1e-9;
            if better {
                found = qq[r.clone()].to_vec();
                best = (qq, e);
            }
            // Next grid point (odometer over 2 * steps + 1 values per wrist joint).
            let mut k = 0;
            while k < grid.len() {
                grid[k] += 1;
                if grid[k] <= 2 * steps {
                    break;
                }
                grid[k] = 0;
                k += 1;
            }
            if k == grid.len() {
                break;
            }
        }
        if best.1 <= 1e-3 {
            break;
        }
        centre = found;
        span.iter_mut().for_each(|s| *s /= steps as f64);
    }
    let moved = best.0[r.clone()].iter().zip(&start[r]).any(|(a, b)| (a - b).abs() > 1e-6);
    (best.0, best.1, moved)
}

/// Fingertip IK for one digit from `start` (the whole joint vector; only that chain moves):
/// the pose and the distance still to go (0 when reached).
pub fn reach_digit(hand: &Hand, chain: usize, target_mm: DVec3, start: &[f64]) -> (Vec<f64>, f64) {
    let mut q = start.to_vec();
    let target = ReachTarget { tolerance_mm: 1e-3, max_iterations: 100, ..ReachTarget::position(target_mm) };
    match solve::reach(hand, chain, &target, &mut q) {
        Ok(r) => (q, r.position_error_mm),
        Err(SolveError::OutOfReach(o)) => (o.nearest_pose_rad.clone(), o.distance_mm),
        Err(_) => (q, f64::INFINITY),
    }
}

/// A warm start that curls every finger a little toward the keys (IK from straight
/// fingers at their limits converges poorly).
pub fn typing_start(hand: &Hand) -> Vec<f64> {
    let mut q = hand.rest_pose();
    for (ci, c) in hand.chains.iter().enumerate() {
        if Some(ci) == hand.wrist {
            continue; // the wrist stays at rest: the keyboard is placed for it there
        }
        let r = hand.chain_joints(ci);
        for j in 0..c.model.joint_count {
            let joint = &c.model.joints[j];
            q[r.start + j] = (0.25 * joint.max_rad.max(0.0)).clamp(joint.min_rad, joint.max_rad);
        }
        c.model.clamp(&mut q[r]);
    }
    q
}

/// The plan for `text`, each key to the finger nearest it sideways
/// ([`Assignment::OneHandByPosition`]), keys out of that finger's reach left out and
/// reported.
pub fn plan_text(
    hand: &Hand,
    layout: &KeyboardLayout,
    text: &str,
    timing: &StrokeTiming,
) -> Result<TypingPlan, ControlError> {
    plan_text_with(hand, layout, text, timing, Assignment::OneHandByPosition)
}

/// The plan for `text` under `assignment`, with fingertip IK from the typing start as the
/// reach check; keys out of reach left out and reported.
pub fn plan_text_with(
    hand: &Hand,
    layout: &KeyboardLayout,
    text: &str,
    timing: &StrokeTiming,
    assignment: Assignment,
) -> Result<TypingPlan, ControlError> {
    let chains = digit_chains(hand);
    let start = typing_start(hand);
    let reach = |digit: Digit, target: DVec3| match chains[digit.index()] {
        Some(chain) => reach_digit_with_wrist(hand, chain, target, &start).1,
        None => f64::INFINITY,
    };
    plan_typing_within_reach(layout, text, assignment, timing, &reach, REACH_TOLERANCE_MM)
}

/// The plan's phases as one joint-space trajectory from `start_rad`: a lead-in move to
/// the resting fingertips, then one segment per phase. Returns the trajectory and the
/// pose at each phase's end (for the report).
pub fn typing_trajectory(
    hand: &Hand,
    plan: &TypingPlan,
    start_rad: &[f64],
    lead_in_s: f64,
) -> Result<(Trajectory, Vec<Vec<f64>>), ControlError> {
    let chains = digit_chains(hand);
    let mut q = typing_start(hand);
    let home = q.clone();
    // The wrist goes where the typing digit needs it for this phase's target (home when the
    // finger reaches from there); then every finger is solved from that wrist pose.
    let solve_all = |targets: &Fingertips, stroke: Option<usize>, q: &mut Vec<f64>| {
        if let Some(w) = hand.wrist {
            let r = hand.chain_joints(w);
            q[r.clone()].copy_from_slice(&home[r.clone()]);
            let digit = stroke.and_then(|i| plan.strokes.get(i)).map(|s| s.digit);
            if let Some((d, chain)) = digit.and_then(|d| chains[d.index()].map(|c| (d, c))) {
                let (next, _, _) = reach_digit_with_wrist(hand, chain, targets[d], q);
                q[r.clone()].copy_from_slice(&next[r]);
            }
        }
        for d in Digit::ALL {
            if let Some(chain) = chains[d.index()] {
                let (next, _) = reach_digit_from_wrist(hand, chain, targets[d], q);
                *q = next;
            }
        }
    };
    solve_all(&plan.rest_mm, None, &mut q);
    let mut trajectory = Trajectory::new(start_rad.to_vec())?;
    trajectory.move_to(q.clone(), lead_in_s, "to the home keys")?;
    let mut poses = Vec::with_capacity(plan.phases.len());
    for phase in &plan.phases {
        solve_all(&phase.fingertips_mm, phase.stroke, &mut q);
        trajectory.move_to(q.clone(), phase.duration_s, format!("{:?}", phase.kind))?;
        poses.push(q.clone());
    }
    Ok((trajectory, poses))
}

/// Whether the wrist moves for `stroke` (its finger cannot press the key from the home
/// wrist pose).
pub fn stroke_uses_wrist(hand: &Hand, stroke: &Stroke) -> bool {
    let Some(chain) = digit_chains(hand)[stroke.digit.index()] else { return false };
    reach_digit_with_wrist(hand, chain, stroke.pressed_mm, &typing_start(hand)).2
}
