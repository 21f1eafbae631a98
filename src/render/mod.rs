//! Drawings of a hand at a pose: [`svg`] draws it from the palm side and from the side, bones
//! as thick lines with joint circles and tendons as thin coloured lines along their paths.
//! One frame is an SVG `<g>`, so a sequence of poses makes an animation.

pub mod svg;

pub use svg::{animated_document, document, draw_frame, Layout};

/// Errors of the render layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// The solver refused the pose.
    #[error(transparent)]
    Solve(#[from] crate::solve::SolveError),
    /// An animation without frames or with a frame time that is not positive.
    #[error("an animation needs at least one frame and a positive frame time (got {frames} frames, {frame_time_s} s)")]
    EmptyAnimation {
        /// The frames given.
        frames: usize,
        /// The frame time given, in seconds.
        frame_time_s: f64,
    },
}
