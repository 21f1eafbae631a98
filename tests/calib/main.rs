//! Calibration (`calib`): the pure pipeline, the procedure against the tendon plant's
//! hidden truth, and runs that end early.
//!
//! `cargo test --test calib calibrate_sim -- --nocapture` prints the recovered figures.

#[path = "../support"]
mod support {
    pub mod paths;
    pub mod tampered;
}

mod calibrate_interrupt;
mod calibrate_sim;
mod claims;
mod creep;
mod mismatch;
mod pipeline;
mod quick;
