//! The simulator: virtual Dynamixel servos that answer real packets byte for byte, on
//! an in-process bus with a virtual clock ([`bus::SimBus`], a
//! [`crate::bus::Transport`]) or on a pseudo-terminal ([`pty`]), with the mechanical
//! plant behind the spools ([`plant`]), deterministic faults ([`faults`]) and
//! scenario files ([`scenario`]).
//!
//! It knows nothing of the controller that talks to it: tests check the controller
//! against the hidden truth the servos and the plant keep ([`bus::SimBus::servo`]).

pub mod bus;
pub mod faults;
pub mod plant;
pub mod pty;
pub mod scenario;
pub mod servo;

pub use bus::SimBus;
pub use plant::{NoLoad, Plant, SpoolState, SpringStop, SpringStopPlant};
pub use scenario::Scenario;
pub use servo::VirtualServo;

/// Errors of the simulator layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A scenario file that is not valid RON for a scenario.
    #[error("{path}:{line}:{column}: {message}")]
    Parse { path: String, line: usize, column: usize, message: String },
    /// A scenario that parses but cannot be built.
    #[error("{path}: {message}")]
    Invalid { path: String, message: String },
    /// Two servos with one ID on a bus.
    #[error("two servos with ID {id} on one bus")]
    DuplicateId { id: u8 },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The link path is taken by something that is not our link.
    #[error("{path} exists and is not a link made by `tendon sim` ({what}); refusing to replace it")]
    LinkExists { path: String, what: String },
    #[error("pseudo-terminal: {0}")]
    Pty(String),
}
