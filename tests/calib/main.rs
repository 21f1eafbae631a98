//! Calibration (`calib`): the pure pipeline, the procedure against the tendon plant's
//! hidden truth, and runs that end early.
//!
//! `cargo test --test calib calibrate_sim -- --nocapture` prints the recovered figures.

mod calibrate_interrupt;
mod calibrate_sim;
mod pipeline;
