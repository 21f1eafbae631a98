//! Exports of a checked hand to other tools' formats, so their kinematics can be compared
//! with ours and the hand can be simulated or viewed there.
//!
//! - [`mod@mjcf`]: a MuJoCo model (bodies, hinge joints with limits, the abduction range
//!   narrowing with flexion, couplings, spatial tendons through sites and fixed tendons for
//!   pulley routing, slips through a whiffletree, links as springs, tendon actuators that
//!   only pull).

pub mod mjcf;

pub use mjcf::{mjcf, MJCF_METRES_PER_MM, MUSCLE_SITE_DISTANCE_M};
