//! The tendon solver: joint angles <-> tendon lengths on a checked [`crate::hand::Hand`].
//!
//! - [`confirm`]: what the spools confirm of a pose estimate: the joints taut tendons pin,
//!   and whether the tensions read balance the model's joint springs.
//! - [`mod@forward`]: joint angles -> every tendon's path length, the moment-arm matrix
//!   (`-dl/dq`, analytic), fingertips and segment frames.
//! - [`mod@puppet`]: the one-string mode: one tendon's length -> joint angles, the joints it
//!   crosses flexing one at a time in its configured order, each until its limit.
//! - [`simultaneous`]: all tendon lengths at once, two formulations (see that module):
//!   `Spring` (tendons as one-sided springs, lowest energy within the limits: the physics) and
//!   `Exact` (the commanded lengths as hard constraints on taut tendons, least squares).
//! - [`hold`]: what the tendons still pulling can hold when others are lost: each joint's
//!   held range, the held pose nearest a target, the hand narrowed to those ranges.
//! - [`pull`]: tendons pulled to given lengths, the rest of their fingers giving -> the pose
//!   they settle to.
//! - [`mod@reach`]: fingertip IK, a target position (optionally the distal direction) -> joint
//!   angles within limits and constraints -> tendon lengths.
//!
//! Chains (fingers, thumb, wrist) solve one by one on fixed-size arrays, except those a
//! tendon that splits into slips or an elastic link couples: those solve as one group
//! (module `group`, where the model of slips and links is written); the hot paths do not allocate.

// Parallel fixed-size arrays are indexed together; index loops read clearer than zips.
#![allow(clippy::needless_range_loop)]

pub mod confirm;
pub mod forward;
mod group;
pub mod hold;
mod linalg;
pub mod pull;
pub mod puppet;
pub mod reach;
pub mod simultaneous;

pub use forward::{
    fingertip, forward, segment_frames, slip_path_points, string_lengths, tendon_lengths, tendon_path_points,
    Forward, MomentArms,
};
pub use hold::{
    chain_held_ranges, hand_within, held_ranges, lost_tendons, nearest_held_pose, HeldPose, HeldRange,
};
pub use pull::pose_for_lengths;
pub use puppet::{puppet, PuppetResult};
pub use reach::{reach, ReachResult, ReachTarget};
pub use simultaneous::{
    lengths_for_pose, lengths_for_pose_with, solve_lengths, solve_tensions, Equilibrium, OverConstraint,
    Pretension, PretensionedLengths, SimultaneousMode, SimultaneousOptions,
};

use crate::hand::{Hand, PoseError};

/// The index of the tendon named `name`, or the error that lists the hand's tendons.
pub fn tendon_named(hand: &Hand, name: &str) -> Result<usize, SolveError> {
    hand.tendon_index(name).ok_or_else(|| {
        let known: Vec<&str> = hand.tendons.iter().map(|t| t.name.as_str()).collect();
        SolveError::UnknownTendon { tendon: name.to_string(), known: known.join(", ") }
    })
}

/// Commanded lengths by tendon index from `(tendon name, mm)` pairs: each tendon known,
/// named once and within its length limits (a NaN is not).
pub fn commanded_lengths<S: AsRef<str>>(
    hand: &Hand,
    given: &[(S, f64)],
) -> Result<Vec<Option<f64>>, SolveError> {
    let mut out = vec![None; hand.tendon_count()];
    for (name, mm) in given {
        let name = name.as_ref();
        let t = tendon_named(hand, name)?;
        let td = &hand.tendons[t];
        if !td.within_length_limits(*mm) {
            return Err(SolveError::LengthOutOfLimits {
                tendon: name.to_string(),
                length_mm: *mm,
                min_mm: td.min_length_mm,
                max_mm: td.max_length_mm,
            });
        }
        if out[t].replace(*mm).is_some() {
            return Err(SolveError::TendonGivenTwice { tendon: name.to_string() });
        }
    }
    Ok(out)
}

/// A fingertip target no pose within the limits reaches.
#[derive(Debug, Clone, PartialEq)]
pub struct OutOfReach {
    /// The chain whose fingertip was asked to reach it.
    pub finger: String,
    /// The target, in mm, in the hand frame (the forearm frame for the wrist).
    pub target_mm: [f64; 3],
    /// The nearest reachable point.
    pub nearest_mm: [f64; 3],
    /// From the nearest reachable point to the target, in mm.
    pub distance_mm: f64,
    /// Joints at a limit in the nearest pose (full names).
    pub joints_at_limit: Vec<String>,
    /// The nearest pose (global joint vector, rad).
    pub nearest_pose_rad: Vec<f64>,
}

impl std::fmt::Display for OutOfReach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [tx, ty, tz] = self.target_mm;
        let [nx, ny, nz] = self.nearest_mm;
        write!(
            f,
            "target ({tx:.3}, {ty:.3}, {tz:.3}) mm is out of reach of `{}`: nearest reachable point \
             ({nx:.3}, {ny:.3}, {nz:.3}) mm, {:.3} mm away",
            self.finger, self.distance_mm
        )?;
        if !self.joints_at_limit.is_empty() {
            write!(f, "; at its limit: {}", self.joints_at_limit.join(", "))?;
        }
        Ok(())
    }
}

/// Errors of the solver layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// A vector of the wrong length.
    #[error("{what}: expected {expected} values, got {actual}")]
    WrongLength {
        /// What the vector is (e.g. "joint angles").
        what: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        actual: usize,
    },
    /// A chain index the hand does not have.
    #[error("no chain {index} (the hand has {count})")]
    NoSuchChain {
        /// The index given.
        index: usize,
        /// How many chains the hand has.
        count: usize,
    },
    /// A tendon index the hand does not have.
    #[error("no tendon {index} (the hand has {count})")]
    NoSuchTendon {
        /// The index given.
        index: usize,
        /// How many tendons the hand has.
        count: usize,
    },
    /// A joint vector that does not fit the hand.
    #[error(transparent)]
    Pose(#[from] PoseError),
    /// A commanded tendon length outside the tendon's limits.
    #[error(
        "tendon `{tendon}`: commanded length {length_mm:.4} mm is outside its limits \
         [{min_mm:.4}, {max_mm:.4}] mm"
    )]
    LengthOutOfLimits {
        /// The tendon's name.
        tendon: String,
        /// The length commanded, in mm.
        length_mm: f64,
        /// Its shortest length allowed, in mm.
        min_mm: f64,
        /// Its longest length allowed, in mm.
        max_mm: f64,
    },
    /// A tendon name the hand does not have.
    #[error("no tendon named `{tendon}` (tendons: {known})")]
    UnknownTendon {
        /// The name given.
        tendon: String,
        /// The hand's tendons, comma-separated.
        known: String,
    },
    /// A tendon given twice.
    #[error("tendon `{tendon}` is given twice")]
    TendonGivenTwice {
        /// The tendon's name.
        tendon: String,
    },
    /// A fingertip target out of reach: the nearest point and pose.
    #[error("{0}")]
    OutOfReach(Box<OutOfReach>),
    /// No pose gives the commanded lengths: the tendons over-constrain it.
    #[error(
        "no pose satisfies the commanded lengths; closest pose leaves: {}",
        tendons.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(", ")
    )]
    Unsatisfiable {
        /// The closest pose (global joint vector, rad).
        closest_pose_rad: Vec<f64>,
        /// The tendons that over-constrain it, worst first.
        tendons: Vec<OverConstraint>,
    },
    /// A pose a chain cannot hold with every tendon taut.
    #[error(
        "chain `{chain}` cannot hold this pose with every tendon taut (tendon `{tendon}` would \
         need {tension_n:.3} N, below the pretension floor); the chain is not fully controllable here"
    )]
    TensionInfeasible {
        /// The chain's name.
        chain: String,
        /// The tendon that would go slack.
        tendon: String,
        /// The tension it would need, in newtons (below the pretension floor).
        tension_n: f64,
    },
    /// A pose that needs a tension above a tendon's limit.
    #[error("tendon `{tendon}` would need {tension_n:.3} N to hold this pose, above its maximum {max_n} N")]
    TensionAboveLimit {
        /// The tendon's name.
        tendon: String,
        /// The tension it would need, in newtons.
        tension_n: f64,
        /// Its tension limit, in newtons.
        max_n: f64,
    },
    /// A tension that is not a pull (negative or not a number).
    #[error("tendon `{tendon}`: a tension of {tension_n} N is not a pull (finite and at least 0)")]
    NotAPull {
        /// The tendon's name.
        tendon: String,
        /// The tension given, in newtons.
        tension_n: f64,
    },
    /// An iterative solve that did not converge.
    #[error("{what} did not converge in {iterations} iterations (residual {residual:e})")]
    NoConvergence {
        /// Which solve (e.g. "simultaneous solve").
        what: &'static str,
        /// The iterations it ran.
        iterations: usize,
        /// The worst residual left (mm of tendon for the simultaneous solve).
        residual: f64,
    },
}
