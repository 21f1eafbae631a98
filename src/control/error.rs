//! The control layer's one error type.

/// Errors of the control layer. Each names what is at fault and carries the evidence.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// Two vectors that must match in length do not.
    #[error("{what}: expected {expected} values, got {actual}")]
    LengthMismatch { what: &'static str, expected: usize, actual: usize },
    /// A value that must be a finite number is not.
    #[error("{what} `{name}` is not a finite number: {value}")]
    NotFinite { what: &'static str, name: String, value: f64 },
    /// A duration or rate that must be positive is not.
    #[error("{what} must be positive and finite, got {value}")]
    NotPositive { what: &'static str, value: f64 },
    /// A number outside the range `(min, max]` it must be in.
    #[error("{what} must be in ({min}, {max}], got {value}")]
    OutOfRange { what: &'static str, value: f64, min: f64, max: f64 },
    /// A pretension no tendon of the hand could hold: at or above the lowest tension limit.
    #[error(
        "pretension {pretension_n} N must be in (0, {max_tension_n}) N: below the tension limit \
         of tendon `{tendon}`, the lowest of the hand"
    )]
    PretensionOutOfRange { pretension_n: f64, tendon: String, max_tension_n: f64 },
    /// A range whose minimum lies above its maximum.
    #[error("{what} `{name}`: minimum {min} is above maximum {max}")]
    EmptyRange { what: &'static str, name: String, min: f64, max: f64 },
    /// An index into the joint vector that does not exist.
    #[error("{what} refers to joint index {index}, but there are {count} joints")]
    NoSuchJoint { what: &'static str, index: usize, count: usize },
    /// A table that must be sorted by its first column is not.
    #[error("{what}: row {row} ({value}) is not above the row before it ({previous})")]
    NotSorted { what: &'static str, row: usize, value: f64, previous: f64 },
    /// The same name or servo ID given twice.
    #[error("{what} `{name}` is given twice")]
    Duplicate { what: &'static str, name: String },
    /// A servo ID that was not configured.
    #[error("servo {id} has no configured limits")]
    UnknownServo { id: u8 },
    /// A name that cannot appear in a CSV header.
    #[error("column name `{name}` contains a comma, quote or line break")]
    BadColumnName { name: String },
    /// A key label the layout does not have.
    #[error("keyboard layout has no key `{label}`")]
    NoSuchKey { label: String },
    /// A keyboard layout file that is not valid RON for the layout format.
    #[error("keyboard layout {source_name}:{line}:{column}: {message}")]
    Layout { source_name: String, line: usize, column: usize, message: String },
    /// A keyboard layout that parses but does not make sense.
    #[error("keyboard layout {source_name}: {message}")]
    BadLayout { source_name: String, message: String },
    /// A file could not be read.
    #[error("reading {path}: {source}")]
    ReadFile { path: String, source: std::io::Error },
    /// Writing the log failed.
    #[error("writing the cycle log: {0}")]
    Io(#[from] std::io::Error),
    /// The bus failed while setting up or running the loop.
    #[error("{during}: {source}")]
    Bus { during: String, source: crate::dynamixel::DriverError },
    /// A servo answered with a model number the controller does not know.
    #[error("servo {id} is an unknown model (number {model_number})")]
    UnknownModel { id: u8, model_number: u16 },
    /// Two tendons of the hand name the same servo.
    #[error("servo {id} drives both `{first}` and `{second}`")]
    SharedServo { id: u8, first: String, second: String },
    /// The solver refused a target or a pose.
    #[error(transparent)]
    Solve(#[from] crate::solve::SolveError),
    /// The spool mapping refused a length.
    #[error(transparent)]
    Spool(#[from] crate::spool::SpoolError),
    /// The fault policy sent the hand to its safe state; every fault names its servo, and
    /// the report says what the servos read back.
    #[error("stopped: {}; {safe}", faults.iter().map(|f| f.to_string()).collect::<Vec<_>>().join("; "))]
    Fault { safe: crate::control::safe_state::SafeReport, faults: Vec<crate::control::fault::Fault> },
    /// A signal or a panic stopped the loop; the hand was put in its safe state.
    #[error("stopped by {cause}; {safe}")]
    Interrupted { cause: crate::control::interrupt::StopCause, safe: crate::control::safe_state::SafeReport },
    /// The cycle observer (the log) failed; the hand was put in its safe state.
    #[error("cycle observer failed: {message}; {safe}")]
    Observer { safe: crate::control::safe_state::SafeReport, message: String },
    /// Anything else that ended a run or a start once servos had been written to: the hand
    /// was put in its safe state.
    #[error("{source}; {safe}")]
    Stopped { source: Box<ControlError>, safe: crate::control::safe_state::SafeReport },
    /// The loop stalled (the process was not run) longer than the servos' Bus Watchdog
    /// more often than a run rides out.
    #[error("the loop stalled {stalls} times longer than the servos' {watchdog_ms} ms Bus Watchdog (the longest {longest_ms:.0} ms; a loaded or suspended host); {safe}")]
    LoopStalled {
        stalls: u32,
        longest_ms: f64,
        watchdog_ms: u32,
        safe: crate::control::safe_state::SafeReport,
    },
    /// The port went away during the run (unplugged, the simulator ended); the safe state
    /// was tried and its report says what could be read back (nothing, most likely).
    #[error("the port {port} is gone (unplugged, or the simulator ended); {safe}")]
    PortGone { port: String, safe: crate::control::safe_state::SafeReport },
    /// The loop panicked (a bug): the hand was put in its safe state.
    #[error("the control loop panicked: {message}; {safe}")]
    Panicked { message: String, safe: crate::control::safe_state::SafeReport },
    /// Servos with a latched hardware error at the start: nothing was written to any servo.
    #[error("{}: nothing was written (a reboot clears it: `tendon reboot ID`, once the cause is fixed)", faults.iter().map(|f| f.to_string()).collect::<Vec<_>>().join("; "))]
    HardwareErrorAtStart { faults: Vec<crate::control::fault::Fault> },
    /// The hand's firmware config disagrees with the hand or its calibration (found before
    /// the bus is asked).
    #[error(
        "{} does not fit hand `{hand}`: {}",
        path.display(),
        crate::control::bring_up::config_mismatch_text(problems)
    )]
    FirmwareConfigMismatch {
        path: std::path::PathBuf,
        hand: String,
        problems: Vec<crate::control::bring_up::ConfigMismatch>,
    },
    /// The bus is not the hand's: what does not fit, and every servo that answered.
    #[error("{0}")]
    WrongBus(Box<crate::control::bring_up::WrongBus>),
}

impl ControlError {
    /// What the servos read back in the safe state this error ended in, if it did.
    pub fn safe_report(&self) -> Option<&crate::control::safe_state::SafeReport> {
        match self {
            ControlError::Fault { safe, .. }
            | ControlError::Interrupted { safe, .. }
            | ControlError::Observer { safe, .. }
            | ControlError::Stopped { safe, .. }
            | ControlError::LoopStalled { safe, .. }
            | ControlError::Panicked { safe, .. }
            | ControlError::PortGone { safe, .. } => Some(safe),
            _ => None,
        }
    }
}
