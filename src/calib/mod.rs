//! Spool calibration: the calibration file format (`calib/<hand>.ron`), the pure math
//! that turns measurements into spool parameters, and the plot of the result.
//!
//! - [`mod@file`]: the strict RON format, atomic saving with a backup, per-tendon upsert
//!   that never replaces a good measurement with a failure.
//! - [`check`]: whether the hand model fits what was measured (a third pose), and the
//!   likely cause when it does not.
//! - [`fit`]: least-squares radius and zero offset, taut detection, the guards that fail
//!   one tendon with a clear reason, and the bounded re-drive decision.
//! - [`svg`]: each tendon's measured points against its fitted model.
//!
//! - [`procedure`]: the calibration run on a bus (generic over the transport).
//! - [`select`]: a calibration checked against the hand before its spools are used.

pub mod check;
pub mod file;
pub mod fit;
pub mod procedure;
pub mod select;
pub mod svg;

use std::path::PathBuf;

pub use file::{
    Backup, CalibFile, CalibStatus, FailedAttempt, MeasuredOver, Recorded, SaveOptions, ServoInfo,
    TendonCalib,
};

/// One measurement: the spool position reached with the hand at a known pose, and the
/// tendon model's predicted path-length change at that pose relative to the reference
/// pose (negative when the path got shorter).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibPoint {
    /// The spool position reached, in the servo's ticks.
    pub ticks: i32,
    /// The predicted path-length change from the reference pose, in mm.
    pub length_change_mm: f64,
}

/// Errors of the calibration layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibError {
    /// The file is not valid RON for this format.
    #[error(transparent)]
    Parse(#[from] crate::ron_file::FileParseError),
    /// The file parses but its content is inconsistent.
    #[error("{}: tendon {tendon}: {reason}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The tendon whose entry is inconsistent.
        tendon: String,
        /// What is inconsistent.
        reason: String,
    },
    /// Saving would replace a file that does not load (`problem` says where and why:
    /// a [`CalibError::Parse`] with line and column, or [`CalibError::Invalid`]).
    #[error(
        "refusing to overwrite {}: it is corrupt ({problem}); fix or move it, or save with overwrite_corrupt \
         (it is then kept as .ron.corrupt)",
        path.display()
    )]
    CorruptTarget {
        /// The file that would be replaced.
        path: PathBuf,
        /// Why it does not load.
        #[source]
        problem: Box<CalibError>,
    },
    /// The date is not UTC ISO-8601.
    #[error("{}: date `{date}` is not UTC ISO-8601 (YYYY-MM-DDTHH:MM:SSZ)", path.display())]
    BadDate {
        /// The file.
        path: PathBuf,
        /// The date as written.
        date: String,
    },
    /// The file on disk belongs to another hand.
    #[error("{} holds the calibration of hand `{found}`, not `{expected}`", path.display())]
    HandMismatch {
        /// The file.
        path: PathBuf,
        /// The hand the calibration was asked for.
        expected: String,
        /// The hand the file is for.
        found: String,
    },
    /// A file-system operation failed; nothing was replaced.
    #[error("{action} {}: {source}", path.display())]
    Io {
        /// What was being done (`"writing"`, `"renaming"`, ...).
        action: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Serialising the file failed (a bug, or a value RON cannot write).
    #[error("could not write the calibration as RON: {message}")]
    Serialize {
        /// The serialiser's message.
        message: String,
    },
    /// A fit was given fewer usable points than it needs.
    #[error("fit needs at least {needed} points, got {found}")]
    TooFewPoints {
        /// The points the fit needs.
        needed: usize,
        /// The usable points given.
        found: usize,
    },
    /// Every point has the same spool position: nothing to fit a slope to.
    #[error("spool did not move: every point is at {ticks} ticks")]
    NoSpoolMotion {
        /// The spool position of every point.
        ticks: i32,
    },
    /// The predicted length changes do not change with the spool position.
    #[error(
        "predicted length change does not vary with spool position (slope {slope_mm_per_tick:e} mm/tick)"
    )]
    FlatFit {
        /// The fitted slope, in mm per tick.
        slope_mm_per_tick: f64,
    },
    /// The bus failed during a run (not one tendon's failure, which the file records).
    #[error(transparent)]
    Bus(#[from] crate::config::ServoBusError),
    /// A tendon name the hand does not have.
    #[error("hand `{hand}` has no tendon `{tendon}` (tendons: {known})")]
    UnknownTendon {
        /// The hand's name.
        hand: String,
        /// The name given.
        tendon: String,
        /// The hand's tendons, comma-separated.
        known: String,
    },
    /// No servo of the hand answered.
    #[error("no servo of hand `{hand}` answers (servo {first}: {reason})")]
    NoServo {
        /// The hand's name.
        hand: String,
        /// The first servo asked.
        first: u8,
        /// Why it did not answer (the driver's error).
        reason: String,
    },
    /// A servo whose model has no control table here.
    #[error("servo {id}: model number {model_number} is not a model this controller knows")]
    UnknownModel {
        /// The servo's ID.
        id: u8,
        /// The model number it answered.
        model_number: u16,
    },
    /// The stop flag was set (a signal): the run stops at its next step.
    #[error("the calibration was asked to stop")]
    Interrupted,
    /// The run ended before its last tendon; `run` has what it did (saved as it went) and
    /// what the servos read back after torque off.
    #[error("calibration {stop} after {} of {} tendons; {}", run.tendons.len(), run.tendons.len() + run.unfinished.len(), run.safe)]
    Stopped {
        /// Why the run stopped.
        stop: procedure::RunStop,
        /// What the run did, and what the servos read back.
        run: Box<procedure::CalibrationRun>,
    },
    /// A calibration entry for a tendon the hand does not have.
    #[error("{}: tendon `{tendon}` is not in hand `{hand}`", path.display())]
    NotInHand {
        /// The calibration file.
        path: PathBuf,
        /// The tendon's name.
        tendon: String,
        /// The hand's name.
        hand: String,
    },
    /// Tendons whose calibration does not fit the hand, each named with why.
    #[error("{} does not fit hand `{hand}`: {}", path.display(), select::list(refused))]
    NotForHand {
        /// The calibration file.
        path: PathBuf,
        /// The hand's name.
        hand: String,
        /// Every tendon refused, with why.
        refused: Vec<select::RefusedTendon>,
    },
    /// A calibration measured over a pseudo-terminal, for a serial device, not chosen.
    #[error(
        "{} was measured over a pseudo-terminal (the simulator, or a bridge) and the port is a serial device: \
         its zero offsets are not this rig's",
        path.display()
    )]
    OtherRig {
        /// The calibration file.
        path: PathBuf,
    },
    /// A quick re-zero without a good calibration to keep the radius of.
    #[error(
        "{}: tendon `{tendon}`: nothing to re-zero ({reason}); run `tendon calibrate` in full first",
        path.display()
    )]
    NoCalibrationToKeep {
        /// The calibration file.
        path: PathBuf,
        /// The tendon.
        tendon: String,
        /// Why its calibration cannot be kept.
        reason: String,
    },
    /// A point with a NaN or infinite value.
    #[error("point {index} has a non-finite length change ({value})")]
    NotFinite {
        /// The point's index (0-based).
        index: usize,
        /// The value found.
        value: f64,
    },
}
