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
//!
//! # Moving a finger on the simulator
//!
//! The one-finger test rig, simulated in-process on a virtual clock: calibrate its spools,
//! then move the finger to its `fist` pose through the control loop, which ends with the
//! hand in its safe state, read back from the servos. With a real hand, the transport is a
//! [`bus::serial::SerialTransport`] instead of the [`SimBus`]; nothing else changes.
//!
//! ```
//! use tendon::calib::procedure::{calibrate, CalibrateOptions};
//! use tendon::{Client, Controller, Hand, LoopOptions, Protocol, Scenario};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
//! let hand = Hand::load(root.join("hands/test-finger.ron"))?;
//! let scenario = Scenario::load(&root.join("sim/test-finger.ron"))?;
//! let mut client = Client::new(scenario.build_bus()?, Protocol::V2);
//!
//! // Each tendon's zero offset and spool radius, measured on the bus.
//! let calibration = calibrate(&mut client, &hand, &CalibrateOptions::default(), &mut |_| {})?;
//! let mut measured = vec![None; hand.tendon_count()];
//! for t in &calibration.tendons {
//!     measured[hand.tendon_index(&t.calib.tendon).unwrap()] = t.calib.measured();
//! }
//!
//! let fist = hand.named_pose("fist")?.to_vec();
//! let mut controller = Controller::start(&mut client, &hand, &measured, LoopOptions::default())?;
//! let (trajectory, _clamped) = controller.plan_move(&fist, 1.0)?;
//! let report = controller.run(&trajectory, &mut |_cycle| Ok(()))?;
//! assert!(controller.finish().verified());
//!
//! // The estimate from the spools, and the simulated plant's true joint angles.
//! let truth = client.transport().tendon_plant().unwrap().joint_angles_rad();
//! for j in 0..hand.joint_count() {
//!     assert!((report.estimated_rad[j] - fist[j]).abs().to_degrees() < 1.0);
//!     assert!((truth[j] - fist[j]).abs().to_degrees() < 1.0);
//! }
//! # Ok(())
//! # }
//! ```
//!
//! More in `examples/`: `solve_pose` (the solver without a bus), `read_servo` (typed
//! control-table reads), `calibrate_and_move`.

#![warn(missing_docs)]

pub mod bus;
pub mod calib;
pub mod config;
#[cfg(feature = "console")]
pub mod console;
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

pub use bus::Transport;
pub use calib::{CalibError, TendonCalib};
pub use control::run::{Controller, CycleView, LoopOptions, RunReport};
pub use control::safe_state::SafeReport;
pub use control::ControlError;
pub use dynamixel::control_table::Model;
pub use dynamixel::{Client, ClientConfig, DriverError, Protocol};
pub use hand::{Hand, HandError};
pub use sim::{Scenario, SimBus};
pub use solve::SolveError;
pub use spool::{MeasuredSpool, SpoolMap, Winding};
