//! The calibration file `calib/<hand>.ron`: what was measured for each tendon's spool,
//! when, on which servo, and how well the model fitted.
//!
//! Saving never leaves a partial file behind: the new content goes to a temporary file
//! in the same directory, is fsynced, then renamed over the target, and the directory is
//! fsynced. The previous version is kept as `<name>.ron.bak` (or, with [`Backup::Keep`],
//! the backup is left as it is: a calibration run makes it once, of the file as it was
//! before the run). A target that does not parse is never replaced unless the caller says
//! so ([`SaveOptions::overwrite_corrupt`]), and then it is kept as `<name>.ron.corrupt`.
//!
//! A good measurement is never lost to a failed one: [`CalibFile::record`] keeps a
//! tendon's `Ok` calibration when a later run fails it, and writes the failure beside it
//! (`last_failure`); only a newer good measurement replaces it.

use super::check::ModelCheck;
use super::fit::SpoolFit;
use super::{CalibError, CalibPoint};
use crate::ron_file::{self, Optionals, RonError};
use crate::spool::{MeasuredSpool, Winding, MAX_EXTENDED_TICKS, MIN_EXTENDED_TICKS};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::ffi::OsString;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The calibration of one hand.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibFile {
    /// The hand's name, as in its hand file.
    pub hand: String,
    /// When the file was last written, UTC ISO-8601 (`2026-12-13T05:12:10Z`).
    pub date: String,
    /// One entry per tendon calibrated (or tried).
    pub tendons: Vec<TendonCalib>,
}

/// The calibration of one tendon's spool.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TendonCalib {
    /// The tendon's name in the hand file.
    pub tendon: String,
    /// The ID of the servo turning its spool.
    pub servo_id: u8,
    /// The servo's model number, as read.
    pub model_number: u16,
    /// The servo's firmware version, as read.
    pub firmware_version: u8,
    /// The tick at which the tendon is just taut at the reference pose.
    pub zero_offset_ticks: Option<i32>,
    /// Effective radius: mm of tendon per spool radian.
    pub radius_mm: Option<f64>,
    /// Which servo rotation winds the tendon on (as fitted).
    pub direction: Option<Winding>,
    /// Root-mean-square residual of the radius fit.
    pub residual_mm_rms: Option<f64>,
    /// Number of measured points; equals `points.len()`.
    pub point_count: usize,
    /// The measured points.
    pub points: Vec<CalibPoint>,
    /// Whether the calibration succeeded.
    pub status: CalibStatus,
    /// What kind of port it was measured over (files without it: a serial device).
    #[serde(default)]
    pub measured_over: MeasuredOver,
    /// When the measurement above was made, UTC ISO-8601 (absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_at: Option<String>,
    /// A later run's failure that did not replace the good measurement above (status
    /// `Ok`): the measurement stays in use until a newer good one replaces it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_failure: Option<FailedAttempt>,
    /// Whether the hand model fits what was measured (absent in older files: not checked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_check: Option<ModelCheck>,
    /// When a quick re-zero (`tendon calibrate --quick`) last moved the zero offset, UTC
    /// ISO-8601; the radius is still the one measured at `measured_at`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rezeroed_at: Option<String>,
}

/// A run that failed a tendon whose earlier good calibration was kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailedAttempt {
    /// Why it failed.
    pub reason: String,
    /// When it failed, UTC ISO-8601.
    pub at: String,
}

/// The kind of port a calibration was measured over. A pseudo-terminal is the simulator
/// (or a bridge to a bus elsewhere): its spools are not the ones on a local serial device.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MeasuredOver {
    /// A serial device (a real bus).
    #[default]
    SerialDevice,
    /// A pseudo-terminal: the simulator, or a bridge to a bus elsewhere.
    PseudoTerminal,
}

/// Whether a tendon's calibration succeeded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum CalibStatus {
    /// Measured and fitted.
    Ok,
    /// Not measured: the guard or fit that stopped it.
    Failed {
        /// Why it failed.
        reason: String,
    },
}

/// The servo a spool is on, as read from the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ServoInfo {
    /// The servo's ID.
    pub servo_id: u8,
    /// Its model number.
    pub model_number: u16,
    /// Its firmware version.
    pub firmware_version: u8,
}

impl TendonCalib {
    /// A successful calibration from a fit and the points it was made from.
    pub fn calibrated(
        tendon: &str,
        servo: ServoInfo,
        fit: &SpoolFit,
        points: Vec<CalibPoint>,
    ) -> TendonCalib {
        TendonCalib {
            zero_offset_ticks: Some(fit.zero_offset_ticks),
            radius_mm: Some(fit.radius_mm),
            direction: Some(fit.direction),
            residual_mm_rms: Some(fit.residual_mm_rms),
            ..TendonCalib::unfitted(tendon, servo, CalibStatus::Ok, points)
        }
    }

    /// A failed calibration; `points` are whatever was measured before it stopped.
    pub fn failed(
        tendon: &str,
        servo: ServoInfo,
        reason: impl std::fmt::Display,
        points: Vec<CalibPoint>,
    ) -> TendonCalib {
        TendonCalib::unfitted(tendon, servo, CalibStatus::Failed { reason: reason.to_string() }, points)
    }

    /// The servo, the points and the status of a run, with nothing fitted.
    fn unfitted(tendon: &str, servo: ServoInfo, status: CalibStatus, points: Vec<CalibPoint>) -> TendonCalib {
        TendonCalib {
            tendon: tendon.to_owned(),
            servo_id: servo.servo_id,
            model_number: servo.model_number,
            firmware_version: servo.firmware_version,
            zero_offset_ticks: None,
            radius_mm: None,
            direction: None,
            residual_mm_rms: None,
            point_count: points.len(),
            points,
            status,
            measured_over: MeasuredOver::default(),
            measured_at: None,
            last_failure: None,
            model_check: None,
            rezeroed_at: None,
        }
    }

    /// The measured spool parameters, only when calibration succeeded.
    pub fn measured(&self) -> Option<MeasuredSpool> {
        match (&self.status, self.zero_offset_ticks, self.radius_mm, self.direction) {
            (CalibStatus::Ok, Some(zero_offset_ticks), Some(radius_mm), Some(direction)) => {
                Some(MeasuredSpool { zero_offset_ticks, radius_mm, direction })
            }
            _ => None,
        }
    }

    fn check(&self) -> Result<(), String> {
        if self.point_count != self.points.len() {
            return Err(format!(
                "point_count is {} but {} points are listed",
                self.point_count,
                self.points.len()
            ));
        }
        if self.servo_id > crate::dynamixel::packet::MAX_ID {
            return Err(format!("servo_id {} is above {}", self.servo_id, crate::dynamixel::packet::MAX_ID));
        }
        if let Some(z) = self.zero_offset_ticks {
            if !(MIN_EXTENDED_TICKS..=MAX_EXTENDED_TICKS).contains(&z) {
                return Err(format!(
                    "zero_offset_ticks {z} is outside [{MIN_EXTENDED_TICKS}, {MAX_EXTENDED_TICKS}]"
                ));
            }
        }
        if let Some(r) = self.radius_mm {
            if !(r.is_finite() && r > 0.0) {
                return Err(format!("radius_mm {r} is not a positive finite number"));
            }
        }
        if let Some(e) = self.residual_mm_rms {
            if !(e.is_finite() && e >= 0.0) {
                return Err(format!("residual_mm_rms {e} is not a non-negative finite number"));
            }
        }
        if let Some(i) = self.points.iter().position(|p| !p.length_change_mm.is_finite()) {
            return Err(format!("point {i} has a non-finite length_change_mm"));
        }
        match &self.status {
            CalibStatus::Ok => {
                let missing: Vec<&str> = [
                    ("zero_offset_ticks", self.zero_offset_ticks.is_none()),
                    ("radius_mm", self.radius_mm.is_none()),
                    ("direction", self.direction.is_none()),
                    ("residual_mm_rms", self.residual_mm_rms.is_none()),
                ]
                .into_iter()
                .filter_map(|(name, absent)| absent.then_some(name))
                .collect();
                if !missing.is_empty() {
                    return Err(format!("status is Ok but {} missing", missing.join(", ")));
                }
            }
            CalibStatus::Failed { reason } if reason.trim().is_empty() => {
                return Err("status is Failed with an empty reason".into());
            }
            CalibStatus::Failed { .. } if self.last_failure.is_some() => {
                return Err("status is Failed and a last_failure is given: a last_failure sits only beside an Ok measurement".into());
            }
            CalibStatus::Failed { .. } => {}
        }
        if let Some(at) = &self.measured_at {
            if parse_iso8601_utc(at).is_none() {
                return Err(format!("measured_at `{at}` is not UTC ISO-8601 (YYYY-MM-DDTHH:MM:SSZ)"));
            }
        }
        if let Some(at) = &self.rezeroed_at {
            if parse_iso8601_utc(at).is_none() {
                return Err(format!("rezeroed_at `{at}` is not UTC ISO-8601 (YYYY-MM-DDTHH:MM:SSZ)"));
            }
        }
        if let Some(c) = &self.model_check {
            if !(c.reference_residual_mm.is_finite() && c.radius_share_of_nominal.is_finite()) {
                return Err("model_check has a non-finite number".into());
            }
            if c.flags.iter().chain(&c.notes).any(|f| f.trim().is_empty()) {
                return Err("model_check has an empty flag or note".into());
            }
        }
        if let Some(f) = &self.last_failure {
            if f.reason.trim().is_empty() {
                return Err("last_failure has an empty reason".into());
            }
            if parse_iso8601_utc(&f.at).is_none() {
                return Err(format!("last_failure at `{}` is not UTC ISO-8601 (YYYY-MM-DDTHH:MM:SSZ)", f.at));
            }
        }
        Ok(())
    }
}

/// What [`CalibFile::record`] did with a tendon's result.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Recorded {
    /// A good measurement, now in use.
    Measured,
    /// A failure, with no earlier good measurement to keep.
    Failed,
    /// A failure written beside the earlier good measurement (made at `measured_at`, when
    /// the file says), which stays in use.
    KeptEarlier {
        /// When the kept measurement was made, UTC ISO-8601 (if the file says).
        measured_at: Option<String>,
    },
}

impl CalibFile {
    /// An empty calibration of `hand`, dated now.
    pub fn new(hand: impl Into<String>, now: SystemTime) -> CalibFile {
        CalibFile { hand: hand.into(), date: iso8601_utc(now), tendons: Vec::new() }
    }

    /// The calibration of the tendon named `name`.
    pub fn tendon(&self, name: &str) -> Option<&TendonCalib> {
        self.tendons.iter().find(|t| t.tendon == name)
    }

    /// Records one run's result for a tendon, at `now`: a good measurement replaces what
    /// was there; a failure replaces only a failure, and beside a good measurement it is
    /// kept as `last_failure` while the measurement stays in use. (A good measurement of
    /// another servo, or over another kind of port, the simulator's, is not this spool's:
    /// a failure replaces it.)
    pub fn record(&mut self, mut tendon: TendonCalib, now: SystemTime) -> Recorded {
        let at = iso8601_utc(now);
        let slot = self.tendons.iter_mut().find(|t| t.tendon == tendon.tendon);
        let same_spool = |good: &TendonCalib| {
            good.measured().is_some()
                && good.servo_id == tendon.servo_id
                && good.measured_over == tendon.measured_over
        };
        match (tendon.status.clone(), slot) {
            (CalibStatus::Failed { reason }, Some(good)) if same_spool(good) => {
                good.last_failure = Some(FailedAttempt { reason, at });
                Recorded::KeptEarlier { measured_at: good.measured_at.clone() }
            }
            (status, _) => {
                let outcome = match status {
                    CalibStatus::Ok => {
                        tendon.measured_at.get_or_insert(at);
                        Recorded::Measured
                    }
                    CalibStatus::Failed { .. } => Recorded::Failed,
                };
                tendon.last_failure = None;
                self.upsert(tendon);
                outcome
            }
        }
    }

    /// Replace the tendon of the same name, or append it (whatever either holds: see
    /// [`CalibFile::record`] for a run's results).
    pub fn upsert(&mut self, tendon: TendonCalib) {
        match self.tendons.iter_mut().find(|t| t.tendon == tendon.tendon) {
            Some(slot) => *slot = tendon,
            None => self.tendons.push(tendon),
        }
    }

    /// Checks what serde cannot: consistency within each tendon, unique names, the date.
    pub fn validate(&self, path: &Path) -> Result<(), CalibError> {
        let invalid = |tendon: &str, reason: String| CalibError::Invalid {
            path: path.to_owned(),
            tendon: tendon.to_owned(),
            reason,
        };
        if parse_iso8601_utc(&self.date).is_none() {
            return Err(CalibError::BadDate { path: path.to_owned(), date: self.date.clone() });
        }
        let mut seen = HashSet::new();
        for t in &self.tendons {
            if !seen.insert(t.tendon.as_str()) {
                return Err(invalid(&t.tendon, "listed twice".into()));
            }
            t.check().map_err(|reason| invalid(&t.tendon, reason))?;
        }
        Ok(())
    }

    /// Parses and validates; `path` is only used in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<CalibFile, CalibError> {
        let file: CalibFile = ron_file::parse(text, Optionals::Bare).map_err(parse_error(path))?;
        file.validate(path)?;
        Ok(file)
    }

    /// Like [`CalibFile::parse`], for raw file content: bytes that are not UTF-8 are a
    /// parse error at their line and column.
    pub fn parse_bytes(bytes: &[u8], path: &Path) -> Result<CalibFile, CalibError> {
        CalibFile::parse(ron_file::text(bytes).map_err(parse_error(path))?, path)
    }

    /// The file's text as `save` writes it.
    pub fn to_text(&self) -> Result<String, CalibError> {
        let pretty = ron::ser::PrettyConfig::new().depth_limit(3).struct_names(false);
        let body = ron_file::options(Optionals::Bare)
            .to_string_pretty(self, pretty)
            .map_err(|e| CalibError::Serialize { message: e.to_string() })?;
        Ok(format!(
            "// Spool calibration of hand `{}`, written by `tendon calibrate`.\n\
             // Saved atomically; the file as it was before the run is kept as <name>.ron.bak.\n\
             // Status Ok: the measurement is in use (a later failure, if any, is its last_failure).\n{body}\n",
            self.hand
        ))
    }
}

/// A RON error in the calibration file at `path`.
fn parse_error(path: &Path) -> impl Fn(RonError) -> CalibError + '_ {
    |e| CalibError::Parse(e.in_file(path))
}

/// What to do when the target does not parse, and with the previous version.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SaveOptions {
    /// Replace a corrupt target (kept as `<name>.ron.corrupt`) instead of refusing.
    pub overwrite_corrupt: bool,
    /// What becomes of the previous version.
    pub backup: Backup,
}

/// What becomes of `<name>.ron.bak` when a valid target is replaced.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Backup {
    /// The version being replaced becomes the backup.
    #[default]
    Previous,
    /// The backup is left as it is (a run's later saves keep the file as it was before
    /// the run).
    Keep,
}

/// What `save` did besides writing the target.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SaveReport {
    /// Where the previous version went, if there was one.
    pub previous_kept_as: Option<PathBuf>,
}

/// The file-system operations saving needs, so that tests can make any one of them fail.
pub trait CalibFs {
    /// The file's bytes, `None` if it does not exist.
    fn read(&mut self, path: &Path) -> io::Result<Option<Vec<u8>>>;
    /// Create or truncate `path`, write all of `bytes`, fsync it.
    fn write_synced(&mut self, path: &Path, bytes: &[u8]) -> io::Result<()>;
    /// Atomically replace `to` with `from`.
    fn rename(&mut self, from: &Path, to: &Path) -> io::Result<()>;
    /// Fsync a directory so that a rename in it is durable.
    fn sync_dir(&mut self, dir: &Path) -> io::Result<()>;
    /// Remove `path`.
    fn remove_file(&mut self, path: &Path) -> io::Result<()>;
}

/// The real file system.
#[derive(Clone, Copy, Debug, Default)]
pub struct RealFs;

impl CalibFs for RealFs {
    fn read(&mut self, path: &Path) -> io::Result<Option<Vec<u8>>> {
        match std::fs::read(path) {
            Ok(s) => Ok(Some(s)),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }
    fn write_synced(&mut self, path: &Path, bytes: &[u8]) -> io::Result<()> {
        let mut f = std::fs::File::create(path)?;
        f.write_all(bytes)?;
        f.sync_all()
    }
    fn rename(&mut self, from: &Path, to: &Path) -> io::Result<()> {
        std::fs::rename(from, to)
    }
    fn sync_dir(&mut self, dir: &Path) -> io::Result<()> {
        std::fs::File::open(dir)?.sync_all()
    }
    fn remove_file(&mut self, path: &Path) -> io::Result<()> {
        std::fs::remove_file(path)
    }
}

/// Loads and validates a calibration file.
pub fn load(path: &Path) -> Result<CalibFile, CalibError> {
    match load_if_present(path)? {
        Some(file) => Ok(file),
        None => Err(CalibError::Io {
            action: "reading",
            path: path.to_owned(),
            source: io::Error::from(io::ErrorKind::NotFound),
        }),
    }
}

/// Like [`load`], but a missing file is `None` (the hand is not calibrated yet); a
/// corrupt one is still an error.
pub fn load_if_present(path: &Path) -> Result<Option<CalibFile>, CalibError> {
    let bytes = RealFs.read(path).map_err(|source| CalibError::Io {
        action: "reading",
        path: path.to_owned(),
        source,
    })?;
    bytes.map(|b| CalibFile::parse_bytes(&b, path)).transpose()
}

/// Saves atomically to `path` on the real file system, creating its directory if
/// needed. See [`save_with`].
pub fn save(path: &Path, file: &CalibFile, options: SaveOptions) -> Result<SaveReport, CalibError> {
    create_parent(path)?;
    save_with(&mut RealFs, path, file, options)
}

fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

fn create_parent(path: &Path) -> Result<(), CalibError> {
    let dir = parent_dir(path);
    std::fs::create_dir_all(dir).map_err(|source| CalibError::Io {
        action: "creating directory",
        path: dir.to_owned(),
        source,
    })
}

/// `<path><suffix>`, e.g. `test-finger.ron.bak`.
fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s: OsString = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// Saves atomically: validate, write a temporary file beside the target and fsync it,
/// keep the previous version as `.bak` (written the same way), rename over the target,
/// fsync the directory. Any failure before the final rename leaves the target as it was
/// and removes the temporary files.
pub fn save_with(
    fs: &mut dyn CalibFs,
    path: &Path,
    file: &CalibFile,
    options: SaveOptions,
) -> Result<SaveReport, CalibError> {
    file.validate(path)?;
    let text = file.to_text()?;
    // Never write what we could not read back.
    CalibFile::parse(&text, path)?;

    let io_err = |action: &'static str, p: &Path| {
        let p = p.to_owned();
        move |source| CalibError::Io { action, path: p, source }
    };
    let previous = fs.read(path).map_err(io_err("reading", path))?;
    let keep = match previous {
        None => None,
        Some(old) => match CalibFile::parse_bytes(&old, path) {
            Ok(_) if options.backup == Backup::Keep => None,
            Ok(_) => Some((with_suffix(path, ".bak"), old)),
            Err(problem) => {
                if !options.overwrite_corrupt {
                    return Err(CalibError::CorruptTarget {
                        path: path.to_owned(),
                        problem: Box::new(problem),
                    });
                }
                Some((with_suffix(path, ".corrupt"), old))
            }
        },
    };

    let tag = format!(".tmp-{}", std::process::id());
    let tmp = with_suffix(path, &tag);
    let result = (|| {
        fs.write_synced(&tmp, text.as_bytes()).map_err(io_err("writing", &tmp))?;
        if let Some((kept, old)) = &keep {
            let kept_tmp = with_suffix(kept, &tag);
            let written = fs
                .write_synced(&kept_tmp, old)
                .map_err(io_err("writing", &kept_tmp))
                .and_then(|()| fs.rename(&kept_tmp, kept).map_err(io_err("renaming to", kept)));
            if written.is_err() {
                let _ = fs.remove_file(&kept_tmp);
            }
            written?;
        }
        fs.rename(&tmp, path).map_err(io_err("renaming to", path))
    })();
    if let Err(e) = result {
        let _ = fs.remove_file(&tmp);
        return Err(e);
    }
    let dir = parent_dir(path);
    fs.sync_dir(dir).map_err(io_err("syncing directory", dir))?;
    Ok(SaveReport { previous_kept_as: keep.map(|(p, _)| p) })
}

/// Records one tendon's result in the file at `path` (created, with its directory, if
/// missing) as [`CalibFile::record`] does (a failure never replaces a good measurement)
/// and saves it atomically; called after each tendon so that an interrupted run keeps
/// what it did. Returns the file as saved and what became of the result.
pub fn upsert_tendon(
    path: &Path,
    hand: &str,
    tendon: TendonCalib,
    now: SystemTime,
    options: SaveOptions,
) -> Result<(CalibFile, Recorded), CalibError> {
    create_parent(path)?;
    let fs = &mut RealFs;
    let mut file = existing_target(fs, path, hand, options)?.unwrap_or_else(|| CalibFile::new(hand, now));
    let recorded = file.record(tendon, now);
    file.date = iso8601_utc(now);
    save_with(fs, path, &file, options)?;
    Ok((file, recorded))
}

/// The calibration of `hand` at `path` as saving would extend it: `None` when there is
/// none (or a corrupt one `options` says to replace); a corrupt file or another hand's is
/// an error.
fn existing_target(
    fs: &mut dyn CalibFs,
    path: &Path,
    hand: &str,
    options: SaveOptions,
) -> Result<Option<CalibFile>, CalibError> {
    let existing = fs.read(path).map_err(|source| CalibError::Io {
        action: "reading",
        path: path.to_owned(),
        source,
    })?;
    let file = match existing {
        None => return Ok(None),
        Some(bytes) => match CalibFile::parse_bytes(&bytes, path) {
            Ok(file) => file,
            Err(_) if options.overwrite_corrupt => return Ok(None),
            Err(problem) => {
                return Err(CalibError::CorruptTarget { path: path.to_owned(), problem: Box::new(problem) })
            }
        },
    };
    if file.hand != hand {
        return Err(CalibError::HandMismatch {
            path: path.to_owned(),
            expected: hand.into(),
            found: file.hand,
        });
    }
    Ok(Some(file))
}

/// Checks, before a run measures anything, that its results can be saved at `path`: a
/// file there parses (else [`CalibError::CorruptTarget`] with its line and column, unless
/// `options.overwrite_corrupt`) and is the calibration of `hand`, and its directory
/// (created if missing) takes a new file. Returns the calibration there, if any.
pub fn check_target(path: &Path, hand: &str, options: SaveOptions) -> Result<Option<CalibFile>, CalibError> {
    let existing = existing_target(&mut RealFs, path, hand, options)?;
    create_parent(path)?;
    // Saving writes a temporary file beside the target and renames it: try the first.
    let probe = with_suffix(path, &format!(".tmp-{}-probe", std::process::id()));
    let created = std::fs::OpenOptions::new().write(true).create_new(true).open(&probe);
    match created {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(existing)
        }
        Err(source) => Err(CalibError::Io {
            action: "creating a file in the directory of",
            path: path.to_owned(),
            source,
        }),
    }
}

/// `YYYY-MM-DDTHH:MM:SSZ` for a time at or after 1970 (earlier times print as 1970).
pub fn iso8601_utc(t: SystemTime) -> String {
    let secs = t.duration_since(UNIX_EPOCH).unwrap_or(Duration::ZERO).as_secs();
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

/// Seconds since 1970 for `YYYY-MM-DDTHH:MM:SSZ`, `None` if malformed or out of range.
pub fn parse_iso8601_utc(s: &str) -> Option<u64> {
    let b = s.as_bytes();
    if b.len() != 20 || b[4] != b'-' || b[7] != b'-' || b[10] != b'T' || b[13] != b':' || b[16] != b':' {
        return None;
    }
    if b[19] != b'Z' {
        return None;
    }
    let num = |r: std::ops::Range<usize>| -> Option<i64> {
        let part = s.get(r)?;
        part.bytes().all(|c| c.is_ascii_digit()).then(|| part.parse().ok())?
    };
    let (y, mo, d, h, mi, se) =
        (num(0..4)?, num(5..7)?, num(8..10)?, num(11..13)?, num(14..16)?, num(17..19)?);
    if y < 1970 || !(1..=12).contains(&mo) || d < 1 || h > 23 || mi > 59 || se > 59 {
        return None;
    }
    let days = days_from_civil(y, mo, d);
    if civil_from_days(days) != (y, mo, d) {
        return None; // e.g. February 30th
    }
    Some((days * 86_400 + h * 3600 + mi * 60 + se) as u64)
}

// Proleptic Gregorian calendar <-> days since 1970-01-01 (H. Hinnant's algorithms).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y.rem_euclid(400);
    let mp = if m > 2 { m - 3 } else { m + 9 };
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ron_file::FileParseError;
    use std::sync::atomic::{AtomicUsize, Ordering};

    fn scratch_dir(name: &str) -> PathBuf {
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "tendon-calib-{name}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn at(secs: u64) -> SystemTime {
        UNIX_EPOCH + Duration::from_secs(secs)
    }

    fn ok_tendon(name: &str, id: u8, zero: i32) -> TendonCalib {
        let points = vec![
            CalibPoint { ticks: zero, length_change_mm: 0.0 },
            CalibPoint { ticks: zero + 1000, length_change_mm: -9.2 },
        ];
        TendonCalib {
            tendon: name.into(),
            servo_id: id,
            model_number: 1220,
            firmware_version: 52,
            zero_offset_ticks: Some(zero),
            radius_mm: Some(6.0),
            direction: Some(Winding::Positive),
            residual_mm_rms: Some(0.01),
            point_count: points.len(),
            points,
            status: CalibStatus::Ok,
            measured_over: MeasuredOver::SerialDevice,
            measured_at: None,
            last_failure: None,
            model_check: None,
            rezeroed_at: None,
        }
    }

    fn sample() -> CalibFile {
        let mut f = CalibFile::new("test-finger", at(1_797_000_000));
        f.upsert(ok_tendon("fdp", 1, 1234));
        f.upsert(TendonCalib {
            zero_offset_ticks: None,
            radius_mm: None,
            direction: None,
            residual_mm_rms: None,
            point_count: 0,
            points: vec![],
            status: CalibStatus::Failed { reason: "never taut after 2 turns".into() },
            ..ok_tendon("edc", 2, 0)
        });
        f
    }

    #[test]
    fn dates_are_utc_iso8601() {
        assert_eq!(iso8601_utc(at(0)), "1970-01-01T00:00:00Z");
        assert_eq!(iso8601_utc(at(951_782_400)), "2000-02-29T00:00:00Z");
        assert_eq!(iso8601_utc(at(1_797_000_000)), "2026-12-11T14:40:00Z");
        assert_eq!(iso8601_utc(at(4_107_542_399)), "2100-02-28T23:59:59Z");
        for secs in [0, 951_782_400, 1_797_000_000, 4_107_542_399, 1_234_567_890] {
            assert_eq!(parse_iso8601_utc(&iso8601_utc(at(secs))), Some(secs));
        }
        assert_eq!(parse_iso8601_utc("2026-02-30T00:00:00Z"), None);
        assert_eq!(parse_iso8601_utc("2026-12-13 05:12:10Z"), None);
        assert_eq!(parse_iso8601_utc("2026-12-13T05:12:10+01"), None);
        assert_eq!(parse_iso8601_utc("2026-12-13T25:12:10Z"), None);
    }

    #[test]
    fn text_round_trips() {
        let f = sample();
        let text = f.to_text().unwrap();
        assert_eq!(CalibFile::parse(&text, Path::new("x.ron")).unwrap(), f);
        assert_eq!(f.tendon("fdp").unwrap().measured().unwrap().zero_offset_ticks, 1234);
        assert_eq!(f.tendon("edc").unwrap().measured(), None);
    }

    #[test]
    fn unknown_fields_and_syntax_errors_report_line_and_column() {
        let text = sample().to_text().unwrap().replace("servo_id: 2,", "servo_id: 2,\n            spool: 3,");
        match CalibFile::parse(&text, Path::new("calib/x.ron")) {
            Err(CalibError::Parse(FileParseError { line, column: col, message, .. })) => {
                assert!(message.contains("spool"), "{message}");
                let bad_line = text.lines().position(|l| l.contains("spool: 3")).unwrap() + 1;
                assert_eq!(line, bad_line);
                assert!(col > 1);
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
        let err = CalibFile::parse("(hand: \"x\", date: ", Path::new("calib/x.ron")).unwrap_err();
        assert!(
            matches!(&err, CalibError::Parse(FileParseError { path, line: 1, .. }) if path == Path::new("calib/x.ron")),
            "{err}"
        );
    }

    #[test]
    fn inconsistent_content_is_rejected_naming_the_tendon() {
        let mut f = sample();
        f.tendons[0].point_count = 5;
        let err = f.validate(Path::new("c.ron")).unwrap_err();
        assert!(
            matches!(&err, CalibError::Invalid { path, tendon, reason }
            if path == Path::new("c.ron") && tendon == "fdp" && reason == "point_count is 5 but 2 points are listed"),
            "{err}"
        );
        // The one wording check of the family: the message names the file, the tendon and why.
        assert_eq!(err.to_string(), "c.ron: tendon fdp: point_count is 5 but 2 points are listed");

        let mut f = sample();
        f.tendons[0].radius_mm = None;
        let err = f.validate(Path::new("c.ron")).unwrap_err();
        assert!(
            matches!(&err, CalibError::Invalid { tendon, reason, .. }
            if tendon == "fdp" && reason == "status is Ok but radius_mm missing"),
            "{err}"
        );

        let mut f = sample();
        f.tendons[1].tendon = "fdp".into();
        let err = f.validate(Path::new("c.ron")).unwrap_err();
        assert!(
            matches!(&err, CalibError::Invalid { tendon, reason, .. } if tendon == "fdp" && reason == "listed twice"),
            "{err}"
        );

        let mut f = sample();
        f.date = "yesterday".into();
        assert!(f.validate(Path::new("c.ron")).is_err());

        let mut f = sample();
        f.tendons[0].zero_offset_ticks = Some(2_000_000);
        assert!(f.validate(Path::new("c.ron")).is_err());
    }

    #[test]
    fn save_keeps_the_previous_version_as_bak() {
        let dir = scratch_dir("bak");
        let path = dir.join("test-finger.ron");
        let first = sample();
        assert_eq!(save(&path, &first, SaveOptions::default()).unwrap().previous_kept_as, None);
        let mut second = first.clone();
        second.tendons[0].radius_mm = Some(6.5);
        let report = save(&path, &second, SaveOptions::default()).unwrap();
        assert_eq!(report.previous_kept_as, Some(dir.join("test-finger.ron.bak")));
        assert_eq!(load(&path).unwrap(), second);
        assert_eq!(load(&dir.join("test-finger.ron.bak")).unwrap(), first);
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "no temporary files left: {names:?}");
    }

    #[test]
    fn a_corrupt_file_is_never_overwritten_silently() {
        let dir = scratch_dir("corrupt");
        let path = dir.join("h.ron");
        let garbage = "(hand: \"h\", date: \"2026-12-13T05:12:10Z\", tendons: [ (tendon: \"x\",";
        std::fs::write(&path, garbage).unwrap();
        let err = save(&path, &sample(), SaveOptions::default()).unwrap_err();
        match &err {
            CalibError::CorruptTarget { path: target, problem } => {
                assert_eq!(target, &path);
                assert!(
                    matches!(**problem, CalibError::Parse(FileParseError { line: 1, column, .. }) if column > 1),
                    "{problem}"
                )
            }
            other => panic!("{other}"),
        }
        assert!(err.to_string().contains("h.ron:1:"), "{err}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), garbage);
        let err =
            upsert_tendon(&path, "h", ok_tendon("fdp", 1, 0), at(0), SaveOptions::default()).unwrap_err();
        assert!(matches!(err, CalibError::CorruptTarget { .. }), "{err}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), garbage);
        assert!(load_if_present(&path).is_err());

        let report =
            save(&path, &sample(), SaveOptions { overwrite_corrupt: true, ..SaveOptions::default() })
                .unwrap();
        assert_eq!(report.previous_kept_as, Some(dir.join("h.ron.corrupt")));
        assert_eq!(std::fs::read_to_string(dir.join("h.ron.corrupt")).unwrap(), garbage);
        assert_eq!(load(&path).unwrap(), sample());
    }

    /// The real file system, except that the `fail_at`-th operation (counting from 0)
    /// fails; a failing write leaves half of its bytes behind, as a crash would.
    struct FailingFs {
        ops: usize,
        fail_at: usize,
    }

    impl FailingFs {
        fn step(&mut self) -> io::Result<()> {
            let n = self.ops;
            self.ops += 1;
            if n == self.fail_at {
                Err(io::Error::other(format!("injected failure at operation {n}")))
            } else {
                Ok(())
            }
        }
    }

    impl CalibFs for FailingFs {
        fn read(&mut self, path: &Path) -> io::Result<Option<Vec<u8>>> {
            self.step()?;
            RealFs.read(path)
        }
        fn write_synced(&mut self, path: &Path, bytes: &[u8]) -> io::Result<()> {
            if let Err(e) = self.step() {
                std::fs::write(path, &bytes[..bytes.len() / 2])?;
                return Err(e);
            }
            RealFs.write_synced(path, bytes)
        }
        fn rename(&mut self, from: &Path, to: &Path) -> io::Result<()> {
            self.step()?;
            RealFs.rename(from, to)
        }
        fn sync_dir(&mut self, dir: &Path) -> io::Result<()> {
            self.step()?;
            RealFs.sync_dir(dir)
        }
        fn remove_file(&mut self, path: &Path) -> io::Result<()> {
            // Cleanup is not counted: it must work for the test to mean anything.
            RealFs.remove_file(path)
        }
    }

    #[test]
    fn a_failure_at_any_step_leaves_the_old_file_intact() {
        // Operations of a save over an existing file: read, write tmp, write bak tmp,
        // rename bak, rename target, sync dir.
        for fail_at in 0..6 {
            let dir = scratch_dir("inject");
            let path = dir.join("test-finger.ron");
            let old = sample();
            save(&path, &old, SaveOptions::default()).unwrap();
            let old_text = std::fs::read_to_string(&path).unwrap();
            let mut new = old.clone();
            new.upsert(ok_tendon("fds", 3, 777));

            let mut fs = FailingFs { ops: 0, fail_at };
            let err = save_with(&mut fs, &path, &new, SaveOptions::default()).unwrap_err();
            assert!(matches!(err, CalibError::Io { .. }), "step {fail_at}: {err}");
            assert!(
                matches!(&err, CalibError::Io { source, .. }
                if source.to_string() == format!("injected failure at operation {fail_at}")),
                "{err}"
            );
            let now = std::fs::read_to_string(&path).unwrap();
            if fail_at < 5 {
                assert_eq!(now, old_text, "failure at step {fail_at} changed the file");
            } else {
                // The rename happened; only its durability is in doubt. The file is whole.
                assert_eq!(CalibFile::parse(&now, &path).unwrap(), new);
            }
            let mut names: Vec<String> = std::fs::read_dir(&dir)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            names.sort();
            assert!(names.iter().all(|n| !n.contains(".tmp")), "step {fail_at}: temporaries left: {names:?}");
            if let Some(bak) = names.iter().find(|n| n.ends_with(".bak")) {
                assert_eq!(load(&dir.join(bak)).unwrap(), old, "step {fail_at}: the backup is whole");
            }
        }
    }

    #[test]
    fn a_binary_file_is_corrupt_not_an_io_error() {
        let dir = scratch_dir("binary");
        let path = dir.join("h.ron");
        let junk = b"(hand: \"h\",\n  da\xff\xfete".to_vec();
        std::fs::write(&path, &junk).unwrap();
        match load(&path) {
            Err(CalibError::Parse(FileParseError { line: 2, column: 5, message, .. })) => {
                assert!(message.contains("UTF-8"))
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            save(&path, &sample(), SaveOptions::default()),
            Err(CalibError::CorruptTarget { .. })
        ));
        save(&path, &sample(), SaveOptions { overwrite_corrupt: true, ..SaveOptions::default() }).unwrap();
        assert_eq!(std::fs::read(dir.join("h.ron.corrupt")).unwrap(), junk, "kept byte for byte");
        assert_eq!(load(&path).unwrap(), sample());
    }

    #[test]
    fn a_partial_temporary_from_a_crash_does_not_disturb_loading() {
        let dir = scratch_dir("crash");
        let path = dir.join("h.ron");
        save(&path, &sample(), SaveOptions::default()).unwrap();
        std::fs::write(dir.join("h.ron.tmp-99999"), "(hand: \"h\", da").unwrap();
        assert_eq!(load(&path).unwrap(), sample());
    }

    #[test]
    fn upsert_replaces_one_tendon_and_keeps_the_others() {
        let dir = scratch_dir("upsert");
        let path = dir.join("calib").join("test-finger.ron");
        let (f, _) =
            upsert_tendon(&path, "test-finger", ok_tendon("fdp", 1, 10), at(100), SaveOptions::default())
                .unwrap();
        assert_eq!(f.tendons.len(), 1);
        upsert_tendon(&path, "test-finger", ok_tendon("edc", 2, 20), at(200), SaveOptions::default())
            .unwrap();
        let (f, recorded) =
            upsert_tendon(&path, "test-finger", ok_tendon("fdp", 1, 30), at(300), SaveOptions::default())
                .unwrap();
        assert_eq!(recorded, Recorded::Measured);
        let loaded = load(&path).unwrap();
        assert_eq!(loaded, f);
        assert_eq!(loaded.date, iso8601_utc(at(300)));
        let zeros: Vec<_> = loaded.tendons.iter().map(|t| (t.tendon.as_str(), t.zero_offset_ticks)).collect();
        assert_eq!(zeros, [("fdp", Some(30)), ("edc", Some(20))]);
        assert_eq!(loaded.tendon("fdp").unwrap().measured_at.as_deref(), Some(iso8601_utc(at(300)).as_str()));
        let err = upsert_tendon(&path, "robot-hand", ok_tendon("x", 1, 0), at(0), SaveOptions::default())
            .unwrap_err();
        assert!(matches!(err, CalibError::HandMismatch { .. }), "{err}");
        assert_eq!(load(&path).unwrap(), f);
    }

    #[test]
    fn an_invalid_tendon_is_refused_before_anything_is_written() {
        let dir = scratch_dir("invalid");
        let path = dir.join("h.ron");
        let mut bad = ok_tendon("fdp", 1, 0);
        bad.radius_mm = Some(-2.0);
        let err = upsert_tendon(&path, "h", bad, at(0), SaveOptions::default()).unwrap_err();
        assert!(matches!(err, CalibError::Invalid { .. }), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn records_built_from_a_fit_and_from_a_guard_are_valid() {
        use crate::calib::fit::{fit_spool, Guards};
        let servo = ServoInfo { servo_id: 4, model_number: 1220, firmware_version: 52 };
        let points = ok_tendon("x", 1, 500).points;
        let fit = fit_spool(&points).unwrap();
        let ok = TendonCalib::calibrated("fdp", servo, &fit, points.clone());
        let guard = Guards::default().check_taut_search(9000, false).unwrap_err();
        let failed = TendonCalib::failed("edc", servo, &guard, vec![]);
        let mut f = CalibFile::new("h", at(0));
        f.upsert(ok.clone());
        f.upsert(failed.clone());
        f.validate(Path::new("h.ron")).unwrap();
        let m = ok.measured().unwrap();
        assert_eq!((m.zero_offset_ticks, m.direction), (500, Winding::Positive));
        assert!((m.radius_mm - 9.2 / (1000.0 * crate::spool::RAD_PER_TICK)).abs() < 1e-9);
        assert_eq!(failed.measured(), None);
        // The recorded reason is the guard's own message, evidence and all.
        assert_eq!(failed.status, CalibStatus::Failed { reason: guard.to_string() });
    }

    fn failed_tendon(name: &str, id: u8, reason: &str) -> TendonCalib {
        let servo = ServoInfo { servo_id: id, model_number: 1220, firmware_version: 52 };
        TendonCalib::failed(name, servo, reason, vec![])
    }

    #[test]
    fn a_failure_is_written_beside_a_good_measurement_which_stays_in_use() {
        let dir = scratch_dir("keep-good");
        let path = dir.join("test-finger.ron");
        let opts = SaveOptions::default();
        upsert_tendon(&path, "test-finger", ok_tendon("fdp", 1, 10), at(100), opts).unwrap();
        let (f, recorded) =
            upsert_tendon(&path, "test-finger", failed_tendon("fdp", 1, "never taut"), at(200), opts)
                .unwrap();
        assert_eq!(recorded, Recorded::KeptEarlier { measured_at: Some(iso8601_utc(at(100))) });
        let loaded = load(&path).unwrap();
        assert_eq!(loaded, f);
        let fdp = loaded.tendon("fdp").unwrap();
        assert_eq!(fdp.status, CalibStatus::Ok);
        assert_eq!(fdp.measured().unwrap().zero_offset_ticks, 10, "the good value is what `move` reads");
        assert_eq!(
            fdp.last_failure,
            Some(FailedAttempt { reason: "never taut".into(), at: iso8601_utc(at(200)) })
        );
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("last_failure") && text.contains("never taut"), "{text}");
        // A newer good measurement replaces it, the failure with it.
        upsert_tendon(&path, "test-finger", ok_tendon("fdp", 1, 30), at(300), opts).unwrap();
        let fdp = load(&path).unwrap().tendon("fdp").unwrap().clone();
        assert_eq!((fdp.zero_offset_ticks, fdp.last_failure), (Some(30), None));
        // A failure with no good value before it is recorded as the failure.
        let (_, recorded) =
            upsert_tendon(&path, "test-finger", failed_tendon("edc", 2, "jammed"), at(400), opts).unwrap();
        assert_eq!(recorded, Recorded::Failed);
        let (_, recorded) =
            upsert_tendon(&path, "test-finger", failed_tendon("edc", 2, "snapped"), at(500), opts).unwrap();
        assert_eq!(recorded, Recorded::Failed);
        let edc = load(&path).unwrap().tendon("edc").unwrap().clone();
        assert!(matches!(&edc.status, CalibStatus::Failed { reason } if reason == "snapped"));
        // The simulator's measurement is not a real spool's to keep.
        let mut failed_on_rig = failed_tendon("fdp", 1, "never taut");
        failed_on_rig.measured_over = MeasuredOver::PseudoTerminal;
        let (_, recorded) = upsert_tendon(&path, "test-finger", failed_on_rig, at(600), opts).unwrap();
        assert_eq!(recorded, Recorded::Failed);
    }

    #[test]
    fn a_last_failure_beside_a_failed_status_or_with_a_bad_date_is_invalid() {
        let mut f = sample();
        f.tendons[1].last_failure = Some(FailedAttempt { reason: "x".into(), at: iso8601_utc(at(0)) });
        let err = f.validate(Path::new("c.ron")).unwrap_err();
        assert!(matches!(&err, CalibError::Invalid { tendon, .. } if tendon == "edc"), "{err}");
        let mut f = sample();
        f.tendons[0].last_failure = Some(FailedAttempt { reason: "x".into(), at: "soon".into() });
        assert!(f.validate(Path::new("c.ron")).is_err());
        let mut f = sample();
        f.tendons[0].measured_at = Some("yesterday".into());
        assert!(f.validate(Path::new("c.ron")).is_err());
    }

    #[test]
    fn with_backup_keep_the_bak_stays_the_file_before_the_first_save() {
        let dir = scratch_dir("bak-keep");
        let path = dir.join("test-finger.ron");
        save(&path, &sample(), SaveOptions::default()).unwrap();
        let before = std::fs::read_to_string(&path).unwrap();
        let mut second = sample();
        second.tendons[0].radius_mm = Some(6.5);
        save(&path, &second, SaveOptions::default()).unwrap();
        let bak = dir.join("test-finger.ron.bak");
        assert_eq!(std::fs::read_to_string(&bak).unwrap(), before);
        let run_start = std::fs::read_to_string(&path).unwrap();
        let keep = SaveOptions { backup: Backup::Keep, ..SaveOptions::default() };
        let mut third = second.clone();
        third.tendons[0].radius_mm = Some(7.0);
        let report = save(&path, &third, keep).unwrap();
        assert_eq!(report.previous_kept_as, None);
        assert_eq!(std::fs::read_to_string(&bak).unwrap(), before, "left as it was");
        assert_ne!(std::fs::read_to_string(&path).unwrap(), run_start);
    }

    #[test]
    fn the_target_is_checked_before_a_run() {
        let dir = scratch_dir("check");
        let path = dir.join("sub").join("test-finger.ron");
        assert_eq!(check_target(&path, "test-finger", SaveOptions::default()).unwrap(), None);
        let names: Vec<_> = std::fs::read_dir(dir.join("sub")).unwrap().collect();
        assert!(names.is_empty(), "the probe is removed: {names:?}");
        save(&path, &sample(), SaveOptions::default()).unwrap();
        assert_eq!(check_target(&path, "test-finger", SaveOptions::default()).unwrap(), Some(sample()));
        let err = check_target(&path, "robot-hand", SaveOptions::default()).unwrap_err();
        assert!(matches!(err, CalibError::HandMismatch { .. }), "{err}");
        std::fs::write(&path, "(hand: \"test-finger\",\n date: 3").unwrap();
        match check_target(&path, "test-finger", SaveOptions::default()).unwrap_err() {
            CalibError::CorruptTarget { problem, .. } => {
                assert!(matches!(*problem, CalibError::Parse(FileParseError { line: 2, .. })), "{problem}")
            }
            other => panic!("{other}"),
        }
        let overwrite = SaveOptions { overwrite_corrupt: true, ..SaveOptions::default() };
        assert_eq!(check_target(&path, "test-finger", overwrite).unwrap(), None);
        // A directory that cannot be made (a file stands where it would be).
        let blocked = dir.join("plain-file");
        std::fs::write(&blocked, "x").unwrap();
        let err = check_target(&blocked.join("h.ron"), "h", SaveOptions::default()).unwrap_err();
        assert!(matches!(err, CalibError::Io { .. }), "{err}");
    }

    #[test]
    fn every_shipped_calibration_parses() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib");
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "ron") {
                let f = load(&path).unwrap_or_else(|e| panic!("{e}"));
                assert!(f.tendons.iter().all(|t| t.last_failure.is_none() && t.measured_at.is_none()));
            }
        }
    }

    proptest::proptest! {
        /// A damaged file is an error, never a panic; what still parses still validates.
        #[test]
        fn damaged_calib_text_never_panics(cut in 0usize..5000, byte in proptest::prelude::any::<u8>()) {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/test-finger.ron");
            let mut text = std::fs::read(&path).unwrap();
            let at = cut % text.len();
            text[at] = byte;
            if let Ok(file) = CalibFile::parse(&String::from_utf8_lossy(&text), &path) {
                proptest::prop_assert!(file.validate(&path).is_ok());
                proptest::prop_assert!(file.to_text().is_ok());
            }
        }
    }

    #[test]
    fn the_shipped_sample_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("calib/test-finger.ron");
        let f = load(&path).unwrap();
        assert_eq!(f.hand, "test-finger");
        assert!(f.tendons.iter().any(|t| t.measured().is_some()));
    }
}
