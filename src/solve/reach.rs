//! Fingertip IK: a target fingertip position (optionally the distal phalanx direction) ->
//! the chain's joint angles within limits and constraints. Damped least squares
//! (Levenberg-Marquardt on the fingertip error) in the chain's free joints, so a coupled DIP
//! follows its PIP; every iterate is clamped into the limits and the flexion-dependent
//! abduction range. A target no pose reaches gives [`SolveError::OutOfReach`] with the
//! nearest reachable point, the joints at a limit there and that pose.
//!
//! Tendon lengths for the result: [`super::lengths_for_pose`] (pretensioned, for the spring
//! model) or [`super::tendon_lengths`] (bare path lengths).

use glam::DVec3;

use crate::hand::{Hand, MAX_JOINTS};

use super::forward::{check_len, ChainKinematics};
use super::linalg::{alternative_start, minimize, Free, Problem, Residuals, Stop};
use super::{OutOfReach, SolveError};

/// Where the fingertip should be, in the hand frame (the forearm frame for the wrist chain).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachTarget {
    /// The fingertip's target position, in mm.
    pub position_mm: DVec3,
    /// Wanted direction of the last segment (unit vector, same frame), if any.
    pub distal_direction: Option<DVec3>,
    /// Weight of the direction error, mm per unit of direction error.
    pub direction_weight_mm: f64,
    /// Position error (mm) still counted as reached.
    pub tolerance_mm: f64,
    /// The most iterations the IK may take.
    pub max_iterations: usize,
}

impl ReachTarget {
    /// A position target with default tolerance (1e-6 mm).
    pub fn position(position_mm: DVec3) -> ReachTarget {
        ReachTarget {
            position_mm,
            distal_direction: None,
            direction_weight_mm: 20.0,
            tolerance_mm: 1e-6,
            max_iterations: 100,
        }
    }

    /// Also asks for the direction of the last segment.
    pub fn with_direction(mut self, direction: DVec3) -> ReachTarget {
        self.distal_direction = Some(direction.normalize());
        self
    }
}

/// How the IK went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachResult {
    /// The iterations the IK took.
    pub iterations: usize,
    /// From the fingertip to the target, in mm.
    pub position_error_mm: f64,
    /// Angle between the last segment and the wanted direction (0 when none was asked).
    pub direction_error_rad: f64,
}

struct ReachProblem<'a> {
    m: &'a crate::hand::ChainModel,
    free: Free,
    target_in_base: DVec3,
    direction_in_base: Option<DVec3>,
    weight: f64,
}

impl Problem for ReachProblem<'_> {
    fn eval(&self, q: &[f64; MAX_JOINTS], out: &mut Residuals) {
        let m = self.m;
        let k = ChainKinematics::new(m, q);
        let last = m.segment_count - 1;
        let d = k.rotation[last].x_axis;
        let e = k.tip_mm - self.target_in_base;
        out.r[..3].copy_from_slice(&e.to_array());
        let mut rows = 3;
        if let Some(want) = self.direction_in_base {
            let de = (d - want) * self.weight;
            out.r[3..6].copy_from_slice(&de.to_array());
            rows = 6;
        }
        for r in 0..rows {
            out.jac[r] = [0.0; MAX_JOINTS];
        }
        for j in 0..m.joint_count {
            let w = k.joint_axis[j];
            let dtip = w.cross(k.tip_mm - k.origin_mm[m.joints[j].segment]);
            let ddir = w.cross(d) * self.weight;
            for i in 0..self.free.n {
                let c = self.free.dq_dz(m, j, i);
                if c == 0.0 {
                    continue;
                }
                for r in 0..3 {
                    out.jac[r][i] += c * dtip[r];
                }
                if rows == 6 {
                    for r in 0..3 {
                        out.jac[3 + r][i] += c * ddir[r];
                    }
                }
            }
        }
        out.m = rows;
    }
}

/// Moves chain `chain` of the global pose `q` (warm start in, result out; other chains are
/// untouched) so its fingertip reaches `target`.
pub fn reach(
    hand: &Hand,
    chain: usize,
    target: &ReachTarget,
    q: &mut [f64],
) -> Result<ReachResult, SolveError> {
    check_len("joint angles", hand.joint_count(), q.len())?;
    let c =
        hand.chains.get(chain).ok_or(SolveError::NoSuchChain { index: chain, count: hand.chains.len() })?;
    let m = &c.model;
    let range = hand.chain_joints(chain);
    let base_from_parent = m.parent_from_base.inverse();
    let problem = ReachProblem {
        m,
        free: Free::new(m),
        target_in_base: base_from_parent.transform_point3(target.position_mm),
        direction_in_base: target.distal_direction.map(|d| base_from_parent.transform_vector3(d).normalize()),
        weight: target.direction_weight_mm,
    };
    let mut qc = [0.0; MAX_JOINTS];
    qc[..m.joint_count].copy_from_slice(&q[range.clone()]);
    let tol = target.tolerance_mm;
    let stop =
        Stop { max_iterations: target.max_iterations, step_rad: 1e-13, cost: 0.5 * (0.01 * tol).powi(2) };
    let mut outcome = minimize(m, &problem, &mut qc, stop);
    // A bound can hold the search in a false minimum; try the other starts, keep the best.
    let mut k = 0;
    while (2.0 * outcome.cost).sqrt() > tol {
        let Some(mut start) = alternative_start(hand, chain, k) else { break };
        k += 1;
        let trial = minimize(m, &problem, &mut start, stop);
        if trial.cost < outcome.cost {
            outcome = trial;
            qc = start;
        }
    }
    q[range.clone()].copy_from_slice(&qc[..m.joint_count]);
    let k = ChainKinematics::new(m, &qc);
    let position_error_mm = (k.tip_mm - problem.target_in_base).length();
    let direction_error_rad = problem
        .direction_in_base
        .map_or(0.0, |want| k.rotation[m.segment_count - 1].x_axis.angle_between(want));
    let result = ReachResult { iterations: outcome.iterations, position_error_mm, direction_error_rad };
    let direction_missed =
        problem.direction_in_base.is_some() && direction_error_rad * target.direction_weight_mm > tol;
    if position_error_mm > tol || direction_missed {
        let free = Free::new(m);
        let joints_at_limit = (0..free.n)
            .filter(|&i| {
                let (lo, hi) = free.bounds(m, i, &qc);
                let v = qc[free.joint[i]];
                // Near a straight chain the error is flat in the joint, so "at the limit" is
                // judged to a thousandth of a radian.
                v <= lo + 1e-3 || v >= hi - 1e-3
            })
            .map(|i| hand.joints[range.start + free.joint[i]].name.clone())
            .collect();
        let nearest = m.parent_from_base.transform_point3(k.tip_mm);
        return Err(SolveError::OutOfReach(Box::new(OutOfReach {
            finger: c.name.clone(),
            target_mm: target.position_mm.to_array(),
            nearest_mm: nearest.to_array(),
            distance_mm: (nearest - target.position_mm).length(),
            joints_at_limit,
            nearest_pose_rad: q.to_vec(),
        })));
    }
    Ok(result)
}
