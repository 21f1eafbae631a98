//! The typing hand on a real hand model: each digit of a [`KeyboardLayout`] mapped to a
//! chain of the hand, fingertip IK ([`solve::reach()`]) as the plan's reach check, and the
//! plan's phases solved to joint poses, one minimum-jerk segment each, for the loop.
//!
//! Keys a finger cannot reach are reported by the plan ([`crate::control::keyboard::SkipReason::Unreachable`]),
//! with the IK's distance. With a wrist chain the keyboard is fixed in the forearm frame
//! (the hand frame at zero wrist angles): a key out of the finger's reach from the home
//! wrist pose is reached by moving the wrist first (a search over the wrist's range for the
//! pose that lets the finger's IK reach both the point above the key and the pressed
//! point), then the finger. The wrist holds that one pose from the key's approach to its
//! release, so the press is the finger's alone.

use glam::{DAffine3, DVec3};

use crate::control::keyboard::{
    plan_typing_within_reach, Assignment, Digit, FingertipReach, Fingertips, KeyboardLayout, Stroke,
    StrokeTiming, TypingPlan,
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
/// finger cannot reach it from the wrist angles of `start` (see [`stroke_reach`]).
/// Returns the pose, the error and whether the wrist moved.
pub fn reach_digit_with_wrist(
    hand: &Hand,
    chain: usize,
    target_mm: DVec3,
    start: &[f64],
) -> (Vec<f64>, f64, bool) {
    let r = stroke_reach(hand, chain, &[target_mm], start);
    let (q, error) = reach_digit_from_wrist(hand, chain, target_mm, &r.pose_rad);
    (q, error, r.wrist_moved)
}

/// Where the wrist stays for one keystroke, and how well the finger reaches from there.
#[derive(Debug, Clone, PartialEq)]
pub struct StrokeReach {
    /// `start` with the wrist joints at the keystroke's pose (the fingers as in `start`).
    pub pose_rad: Vec<f64>,
    /// The finger's IK error for the worst of the targets from that wrist pose (mm).
    pub error_mm: f64,
    /// Whether the wrist pose differs from `start`'s.
    pub wrist_moved: bool,
}

/// An IK error (mm) below which two wrist poses count as reaching equally well.
const REACHED_MM: f64 = 0.01;

/// One wrist pose from which the finger of `chain` reaches every one of `targets_mm` (in
/// the forearm frame): a key's above and pressed points, so that the wrist holds still
/// while the finger approaches, presses and releases (a wrist that moves during the short
/// press lags, and the press falls short). The wrist of `start` when the finger reaches
/// every target from there; otherwise a search over the wrist's range (a grid, then
/// refined around the best) for the pose whose worst target error is least and, among
/// poses that reach them all, nearest to `start`'s (the shortest wrist move).
pub fn stroke_reach(hand: &Hand, chain: usize, targets_mm: &[DVec3], start: &[f64]) -> StrokeReach {
    let worst = |from: &[f64]| {
        targets_mm.iter().map(|&t| reach_digit_from_wrist(hand, chain, t, from).1).fold(0.0, f64::max)
    };
    let error = worst(start);
    let unmoved = StrokeReach { pose_rad: start.to_vec(), error_mm: error, wrist_moved: false };
    let Some(w) = hand.wrist else { return unmoved };
    if error <= REACH_TOLERANCE_MM {
        return unmoved;
    }
    let r = hand.chain_joints(w);
    let joints = &hand.chains[w].model.joints;
    let home = &start[r.clone()];
    let distance = |q: &[f64]| q[r.clone()].iter().zip(home).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
    // Lower worst error first; among poses that reach every target, the nearer one.
    let better = |e: f64, q: &[f64], best_e: f64, best_q: &[f64]| {
        if e <= REACHED_MM && best_e <= REACHED_MM {
            distance(q) < distance(best_q) - 1e-12
        } else {
            e < best_e - 1e-9
        }
    };
    let mut best = (start.to_vec(), error);
    let mut centre: Vec<f64> = home.to_vec();
    let mut span: Vec<f64> = (0..r.len()).map(|j| 0.5 * (joints[j].max_rad - joints[j].min_rad)).collect();
    let steps = 4i32;
    for _round in 0..3 {
        let mut grid = vec![0i32; r.len()];
        let mut trial = start.to_vec();
        loop {
            for (j, g) in grid.iter().enumerate() {
                let a = centre[j] + span[j] * f64::from(*g - steps) / f64::from(steps);
                trial[r.start + j] = a.clamp(joints[j].min_rad, joints[j].max_rad);
            }
            let e = worst(&trial);
            if better(e, &trial, best.1, &best.0) {
                best = (trial.clone(), e);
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
        centre = best.0[r.clone()].to_vec();
        span.iter_mut().for_each(|s| *s /= f64::from(steps));
    }
    let wrist_moved = best.0[r.clone()].iter().zip(home).any(|(a, b)| (a - b).abs() > 1e-6);
    StrokeReach { pose_rad: best.0, error_mm: best.1, wrist_moved }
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
    let reach = HandReach { hand, chains: digit_chains(hand), start: typing_start(hand) };
    plan_typing_within_reach(layout, text, assignment, timing, &reach, REACH_TOLERANCE_MM)
}

/// The plan's reach check on a hand: fingertip IK from the typing start, a keystroke's
/// targets reached from one wrist pose ([`stroke_reach`]).
struct HandReach<'h> {
    hand: &'h Hand,
    chains: [Option<usize>; 5],
    start: Vec<f64>,
}

impl FingertipReach for HandReach<'_> {
    fn reach_error_mm(&self, digit: Digit, target_mm: DVec3) -> f64 {
        self.stroke_error(digit, &[target_mm])
    }

    fn stroke_reach_error_mm(&self, digit: Digit, above_mm: DVec3, pressed_mm: DVec3) -> f64 {
        self.stroke_error(digit, &[above_mm, pressed_mm])
    }
}

impl HandReach<'_> {
    fn stroke_error(&self, digit: Digit, targets_mm: &[DVec3]) -> f64 {
        match self.chains[digit.index()] {
            Some(chain) => stroke_reach(self.hand, chain, targets_mm, &self.start).error_mm,
            None => f64::INFINITY,
        }
    }
}

/// The wrist pose (the whole typing start with the wrist set) that `stroke` keeps from its
/// approach to its release, and whether it differs from the home wrist pose.
pub fn stroke_wrist_pose(hand: &Hand, stroke: &Stroke) -> (Vec<f64>, bool) {
    let start = typing_start(hand);
    match digit_chains(hand)[stroke.digit.index()] {
        Some(chain) => {
            let r = stroke_reach(hand, chain, &[stroke.above_mm, stroke.pressed_mm], &start);
            (r.pose_rad, r.wrist_moved)
        }
        None => (start, false),
    }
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
    let mut rest = typing_start(hand);
    for d in Digit::ALL {
        if let Some(chain) = chains[d.index()] {
            rest = reach_digit_from_wrist(hand, chain, plan.rest_mm[d], &rest).0;
        }
    }
    // One wrist pose per keystroke, from its approach to its release (home when the finger
    // reaches the key from there), home between keys. The typing finger is solved from it;
    // a finger at rest keeps its rest joint angles and rides with the hand (holding its
    // rest point in the forearm frame instead would bend it to its limits, its tendons
    // slack, for a wrist that has moved).
    let stroke_wrists: Vec<Vec<f64>> = plan.strokes.iter().map(|s| stroke_wrist_pose(hand, s).0).collect();
    let solve_all = |targets: &Fingertips, stroke: Option<usize>, q: &mut Vec<f64>| {
        if let Some(w) = hand.wrist {
            let r = hand.chain_joints(w);
            let wrist = stroke.and_then(|i| stroke_wrists.get(i)).unwrap_or(&rest);
            q[r.clone()].copy_from_slice(&wrist[r]);
        }
        for d in Digit::ALL {
            let Some(chain) = chains[d.index()] else { continue };
            if targets[d] == plan.rest_mm[d] {
                let r = hand.chain_joints(chain);
                q[r.clone()].copy_from_slice(&rest[r]);
            } else {
                *q = reach_digit_from_wrist(hand, chain, targets[d], q).0;
            }
        }
    };
    let mut q = rest.clone();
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

/// Whether the wrist moves for `stroke` (its finger cannot reach the key's above and
/// pressed points from the home wrist pose).
pub fn stroke_uses_wrist(hand: &Hand, stroke: &Stroke) -> bool {
    stroke_wrist_pose(hand, stroke).1
}

/// How far `stroke`'s fingertip is from the key's pressed point (mm, in the forearm frame
/// the keyboard is fixed in) at pose `q`: the miss of a press as the hand was estimated;
/// `None` when the hand has no chain for the stroke's digit or the pose does not fit it.
pub fn fingertip_miss_mm(hand: &Hand, stroke: &Stroke, q: &[f64]) -> Option<f64> {
    let chain = digit_chains(hand)[stroke.digit.index()]?;
    let tip = solve::fingertip(hand, chain, q).ok()?;
    Some((forearm_from_hand(hand, q).transform_point3(tip) - stroke.pressed_mm).length())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_press_misses_by_the_fingertips_distance_from_the_key() {
        let hand = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/robot-hand.ron")).unwrap();
        let layout = KeyboardLayout::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/keyboards/qwerty.ron"
        )))
        .unwrap();
        let plan = plan_text(&hand, &layout, "j", &StrokeTiming::default()).unwrap();
        let stroke = &plan.strokes[0];
        let chain = digit_chains(&hand)[stroke.digit.index()].unwrap();
        let (q, error_mm) = reach_digit(&hand, chain, stroke.pressed_mm, &typing_start(&hand));
        let miss = fingertip_miss_mm(&hand, stroke, &q).unwrap();
        assert!((miss - error_mm).abs() < 1e-6 && miss < REACH_TOLERANCE_MM, "{miss} vs {error_mm}");
        let far = fingertip_miss_mm(&hand, stroke, &hand.rest_pose()).unwrap();
        assert!(far > miss, "at rest the fingertip is off the key: {far} mm");
        assert_eq!(fingertip_miss_mm(&hand, stroke, &[]), None, "a pose that does not fit the hand");
    }
}
