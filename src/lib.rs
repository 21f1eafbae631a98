//! `tendon`: a controller for tendon-driven robot hands whose tendons are wound on
//! ROBOTIS Dynamixel servo spools.
//!
//! Layers, each knowing only the ones below it (see `DESIGN.md` in the repository):
//!
//! - [`control`]: trajectories, the fixed-rate loop, safety checks, logging.
//! - [`solve`]: joint angles <-> tendon lengths, moment arms, fingertip IK.
//! - [`export`]: the hand as a MuJoCo model (MJCF).
//! - [`render`]: SVG drawings of the hand at a pose (palm side and side views).
//! - [`hand`]: the hand description (RON): bodies, joints, limits, tendon routing.
//! - [`spool`]: tendon length <-> servo ticks.
//! - [`calib`]: spool calibration and its file format.
//! - [`config`]: servo configuration files and the register writes that apply them.
//! - [`dynamixel`]: Protocol 2.0 and 1.0 packets, instructions, control tables, the driver.
//! - [`bus`]: the [`bus::Transport`] trait and the serial port behind it.
//! - [`ops`]: bus operations on single servos: scan, identify, items by name with units, dump.
//! - [`sim`]: virtual servos that answer real packets, and the tendon plant behind them.
//!
//! Conventions, written once: lengths in millimetres and angles in radians inside the
//! library (degrees only at the edges: files and the command line), right-handed frames,
//! transforms named `parent_from_child`, points named `thing_in_frame`.

pub mod bus;
pub mod calib;
pub mod config;
pub mod control;
pub mod dynamixel;
pub mod export;
pub mod hand;
pub mod ops;
pub mod render;
pub mod sim;
pub mod solve;
pub mod spool;
pub mod xml;
