//! The simulator: virtual Dynamixel servos that answer real packets byte for byte, on
//! an in-process bus with a virtual clock ([`bus::SimBus`], a
//! [`crate::bus::Transport`]) or on a pseudo-terminal ([`pty`]), with the mechanical
//! plant behind the spools ([`plant`]; the tendon-driven hand: [`tendon_plant`]),
//! deterministic faults ([`faults`]), the model error a plant may hide ([`mismatch`]) and
//! scenario files ([`scenario`]).
//!
//! Servos answer Protocol 2.0, or 1.0 when their Protocol Type (address 13) is 1; a
//! bus can carry both, each servo hearing only its own protocol.
//!
//! It knows nothing of the controller that talks to it: tests check the controller
//! against the hidden truth the servos and the plant keep ([`bus::SimBus::servo`]).
//!
//! ```
//! use std::time::Duration;
//! use tendon::bus::Transport;
//! use tendon::dynamixel::control_table::Model;
//! use tendon::dynamixel::packet::{self, Decode};
//! use tendon::sim::SimBus;
//!
//! let mut bus = SimBus::with_servos(1_000_000, Model::Xc330T288, 1..=4).unwrap();
//! let mut ping = Vec::new();
//! packet::encode_instruction(3, 0x01, &[], &mut ping);
//! let sent_at = bus.now();
//! bus.write_all(&ping).unwrap();
//! let mut buf = [0u8; 64];
//! let n = bus.read(&mut buf, sent_at + Duration::from_millis(5)).unwrap();
//! let mut params = Vec::new();
//! let Decode::Packet(info) = packet::decode(&buf[..n], &mut params) else { panic!() };
//! assert_eq!((info.id, params[0]), (3, 0)); // ID 3, no error
//! assert_eq!(u16::from_le_bytes([params[1], params[2]]), 1220); // XC330-T288
//! // 10 bytes out, 500 µs return delay, 14 bytes back, at 10 µs a byte:
//! assert_eq!(bus.now() - sent_at, Duration::from_micros(100 + 500 + 140));
//! // The hidden truth behind the reply:
//! assert_eq!(bus.servo(3).unwrap().spool_angle_rad(), 0.0);
//! ```

pub mod bus;
pub mod faults;
pub mod mismatch;
pub mod plant;
pub mod pty;
pub mod scenario;
pub mod servo;
pub mod tendon_plant;

pub use bus::SimBus;
pub use mismatch::{Mismatch, MismatchSpec};
pub use plant::{NoLoad, Plant, SpoolState, SpringStop, SpringStopPlant};
pub use scenario::Scenario;
pub use servo::VirtualServo;
pub use tendon_plant::{TendonPlant, TendonState, TrueTendon};

/// Errors of the simulator layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A scenario file that is not valid RON for a scenario.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        /// The file's path.
        path: String,
        /// The line of the error, from 1.
        line: usize,
        /// The column of the error, from 1.
        column: usize,
        /// What the parser says.
        message: String,
    },
    /// A scenario that parses but cannot be built.
    #[error("{path}: {message}")]
    Invalid {
        /// The file's path.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// Two servos with one ID on a bus.
    #[error("two servos with ID {id} on one bus")]
    DuplicateId {
        /// The repeated servo ID.
        id: u8,
    },
    /// A file or device that could not be read, written or made.
    #[error("{path}: {source}")]
    Io {
        /// The path concerned.
        path: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The link path is taken by something that is not our link.
    #[error("{path} exists and is not a link made by `tendon sim` ({what}); refusing to replace it")]
    LinkExists {
        /// The link's path.
        path: String,
        /// What is there instead.
        what: String,
    },
    /// The pseudo-terminal could not be made (the system's reason).
    #[error("pseudo-terminal: {0}")]
    Pty(String),
}
