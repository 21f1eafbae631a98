//! The hand console: the controller and a web page that drives it live, in one process.
//!
//! Scope: the decisions a console makes, whatever front end carries its messages (the web
//! server here, a ROS node elsewhere): who holds control ([`session`]), what each request
//! does to the hand and which are refused before anything moves ([`Console::handle`]), the
//! live state the loop's observer fills without allocating ([`snapshot`]), the control loop on
//! its own thread owning the [`crate::control::run::Controller`] and following a live joint
//! source ([`worker`]: E-STOP through the loop's stop flag, the safe state read back, re-arm),
//! the messages as serde structs ([`protocol`], the contract of `docs/console.md`), recording
//! the session's commands ([`crate::control::recording`]), the simulator paced on the wall clock
//! ([`sim_clock`]) and the HTTP and WebSocket server ([`server`], axum on tokio, 127.0.0.1).

pub mod protocol;
pub mod server;
pub mod session;
pub mod sim_clock;
pub mod snapshot;
pub mod worker;

pub use session::{Console, ConsoleConfig};

/// What the console refuses or fails at, with the evidence.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// A request names something the hand does not have.
    #[error("no {what} named `{name}` (known: {known})")]
    UnknownName {
        /// What kind of thing (joint, tendon, pose, chain).
        what: &'static str,
        /// The name asked for.
        name: String,
        /// The names there are.
        known: String,
    },
    /// A value out of its range.
    #[error("{what} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// What (`tendon fdp length (mm)`).
        what: String,
        /// The value.
        value: f64,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
    },
    /// Another client holds control.
    #[error("control is held by `{name}` (client {client_id})")]
    NotOwner {
        /// The owner's id.
        client_id: u32,
        /// The owner's name.
        name: String,
    },
    /// Nobody holds control: take it first.
    #[error("take control first (nobody holds it)")]
    NoOwner,
    /// The hand is in its safe state.
    #[error("the hand is in its safe state: re-arm it first")]
    NotArmed,
    /// A request that cannot be carried out as asked.
    #[error("{0}")]
    Refused(String),
    /// The controller refused.
    #[error(transparent)]
    Control(#[from] crate::control::ControlError),
    /// The solver refused.
    #[error(transparent)]
    Solve(#[from] crate::solve::SolveError),
    /// The hand refused (a pose or chain name).
    #[error(transparent)]
    Pose(#[from] crate::hand::PoseError),
    /// The simulator refused its scenario.
    #[error(transparent)]
    Sim(#[from] crate::sim::SimError),
    /// The calibration file refused (wrong hand, a tendon that does not fit).
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
    /// The server could not listen or serve.
    #[error("server: {0}")]
    Server(String),
}
