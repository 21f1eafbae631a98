//! `tendon`: a controller for tendon-driven robot hands whose tendons are wound on
//! ROBOTIS Dynamixel servo spools.
//!
//! Layers, each knowing only the ones below it (`docs/ARCHITECTURE.md` in the repository
//! gives the data flow of a cycle and where each fact lives), top to bottom:
//!
//! - [`calib`]: spool calibration, its file format, the calibration chosen for a hand.
//! - [`control`]: trajectories, the fixed-rate loop, limits, the fault policy, the checks
//!   before the bus, bring-up, the verified safe state, stop signals, logging.
//! - [`export`]: the hand as a MuJoCo model (MJCF).
//! - [`render`]: SVG drawings of the hand at a pose (palm side and side views).
//! - [`solve`]: joint angles <-> tendon lengths, moment arms, fingertip IK.
//! - [`config`]: servo configuration files and the register writes that apply them.
//! - [`ops`]: bus operations on single servos: scan, identify, items by name with units, dump.
//! - [`hand`]: the hand description (RON): bodies, joints, limits, tendon routing.
//! - [`spool`]: tendon length <-> servo ticks.
//! - [`dynamixel`]: Protocol 2.0 and 1.0 packets, instructions, control tables, the driver.
//! - [`bus`]: the [`bus::Transport`] trait and the serial port behind it.
//! - [`sim`]: virtual servos that answer real packets, and the tendon plant behind them.
//! - [`xml`], [`ron_file`]: below every layer: XML escaping; reading RON files, their
//!   errors at a line and column.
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
pub mod ron_file;
pub mod sim;
pub mod solve;
pub mod spool;
pub mod xml;
