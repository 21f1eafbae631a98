//! The typing hand on a real hand model: each digit of a [`KeyboardLayout`] mapped to a
//! chain of the hand, fingertip IK ([`solve::reach`]) as the plan's reach check, and the
//! plan's phases solved to joint poses, one minimum-jerk segment each, for the loop.
//!
//! Keys a finger cannot reach are reported by the plan ([`SkipReason::Unreachable`]),
//! with the IK's distance. A hand with a wrist chain would let the wrist move the fingers'
//! base; the shipped robot hand has none, so with it those keys stay out of reach.

use glam::DVec3;

use crate::control::keyboard::{
    plan_typing_within_reach, Assignment, Digit, KeyboardLayout, StrokeTiming, TypingPlan,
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
        let r = hand.chain_joints(ci);
        for j in 0..c.model.joint_count {
            let joint = &c.model.joints[j];
            q[r.start + j] = (0.25 * joint.max_rad.max(0.0)).clamp(joint.min_rad, joint.max_rad);
        }
        c.model.clamp(&mut q[r]);
    }
    q
}

/// The plan for `text`, keys out of reach left out and reported.
pub fn plan_text(
    hand: &Hand,
    layout: &KeyboardLayout,
    text: &str,
    timing: &StrokeTiming,
) -> Result<TypingPlan, ControlError> {
    let chains = digit_chains(hand);
    let start = typing_start(hand);
    let reach = |digit: Digit, target: DVec3| match chains[digit.index()] {
        Some(chain) => reach_digit(hand, chain, target, &start).1,
        None => f64::INFINITY,
    };
    plan_typing_within_reach(layout, text, Assignment::OneHandByPosition, timing, &reach, REACH_TOLERANCE_MM)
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
    let solve_all = |targets: &crate::control::keyboard::Fingertips, q: &mut Vec<f64>| {
        for d in Digit::ALL {
            if let Some(chain) = chains[d.index()] {
                let (next, _) = reach_digit(hand, chain, targets[d], q);
                *q = next;
            }
        }
    };
    solve_all(&plan.rest_mm, &mut q);
    let mut trajectory = Trajectory::new(start_rad.to_vec())?;
    trajectory.move_to(q.clone(), lead_in_s, "to the home keys")?;
    let mut poses = Vec::with_capacity(plan.phases.len());
    for phase in &plan.phases {
        solve_all(&phase.fingertips_mm, &mut q);
        trajectory.move_to(q.clone(), phase.duration_s, format!("{:?}", phase.kind))?;
        poses.push(q.clone());
    }
    Ok((trajectory, poses))
}
