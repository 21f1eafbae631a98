//! Which calibrated spools a hand's controller may use: a calibration file checked against
//! the hand before anything moves.
//!
//! Every tendon of the hand must have a calibration that fits it: recorded on the servo the
//! hand drives it with, its status `Ok`, its measured radius within
//! [`RADIUS_BAND_SHARE`] of the hand file's nominal one (a spool several times too large or
//! small is another rig's, or a fit gone wrong, and would command several times the
//! string). A tendon that does not fit is refused by name ([`CalibError::NotForHand`]),
//! unless the caller allows it on its nominal spool ([`SelectOptions::allow_nominal`]).
//! The servo models the calibration recorded come back with the spools, for the bus check
//! at start (`crate::control::bring_up`).
//!
//! Which file: the one the user names ([`Source::Chosen`]), else the hand's own
//! `calib/<hand>.ron` where it exists ([`Source::Default`]), else none (every spool nominal);
//! [`source`] decides, [`SelectOptions::for_run`] says what the port it will drive is.

use std::fmt;
use std::path::{Path, PathBuf};

use super::{CalibError, CalibFile, CalibStatus, MeasuredOver};
use crate::hand::Hand;
use crate::spool::MeasuredSpool;

/// How far a measured spool radius may be from the hand file's nominal one, as a share of
/// the nominal: string winding over itself or a spool of another size changes the radius by
/// a few per cent; a quarter off is a wrong spool, a wrong unit or a failed fit.
pub const RADIUS_BAND_SHARE: f64 = 0.25;

/// Why one tendon's calibration cannot be used for this hand.
#[derive(Clone, Debug, PartialEq)]
pub enum TendonProblem {
    /// The file has no entry for the tendon.
    Missing,
    /// Calibration of this tendon failed.
    Failed {
        /// Why the calibration failed, as the file records it.
        reason: String,
    },
    /// Measured on another servo than the one the hand drives the tendon with.
    WrongServo {
        /// The servo ID the tendon was calibrated on.
        calibrated_id: u8,
        /// The servo ID the hand drives the tendon with.
        hand_id: u8,
    },
    /// The measured radius is outside [`RADIUS_BAND_SHARE`] of the nominal one.
    ImplausibleRadius {
        /// The measured spool radius, in mm.
        radius_mm: f64,
        /// The hand model's nominal spool radius, in mm.
        nominal_mm: f64,
    },
}

impl TendonProblem {
    /// The radius range that counts as plausible for a nominal radius (mm).
    pub fn radius_band_mm(nominal_mm: f64) -> (f64, f64) {
        (nominal_mm * (1.0 - RADIUS_BAND_SHARE), nominal_mm * (1.0 + RADIUS_BAND_SHARE))
    }
}

impl fmt::Display for TendonProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TendonProblem::Missing => write!(f, "not calibrated"),
            TendonProblem::Failed { reason } => write!(f, "its calibration failed ({reason})"),
            TendonProblem::WrongServo { calibrated_id, hand_id } => {
                write!(f, "calibrated on servo {calibrated_id}, but the hand drives it with servo {hand_id}")
            }
            TendonProblem::ImplausibleRadius { radius_mm, nominal_mm } => {
                let (lo, hi) = TendonProblem::radius_band_mm(*nominal_mm);
                write!(
                    f,
                    "measured radius {radius_mm} mm is outside {lo:.2}..{hi:.2} mm (nominal {nominal_mm} mm ± {:.0} %)",
                    RADIUS_BAND_SHARE * 100.0
                )
            }
        }
    }
}

/// One tendon refused, by name.
#[derive(Clone, Debug, PartialEq)]
pub struct RefusedTendon {
    /// The tendon's name in the hand model.
    pub tendon: String,
    /// Why its calibration is refused.
    pub problem: TendonProblem,
}

impl fmt::Display for RefusedTendon {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "tendon `{}`: {}", self.tendon, self.problem)
    }
}

/// Where a hand's calibration is kept unless another file is named: `calib/<hand>.ron`,
/// relative to the working directory (where `tendon calibrate` saves it).
pub fn default_path(hand: &Hand) -> PathBuf {
    PathBuf::from("calib").join(format!("{}.ron", hand.name))
}

/// Where the calibration of a run comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// Named by the user: used even when measured over another kind of port (with a warning).
    Chosen(PathBuf),
    /// The hand's own file ([`default_path`]), found.
    Default(PathBuf),
}

impl Source {
    /// The file.
    pub fn path(&self) -> &Path {
        match self {
            Source::Chosen(p) | Source::Default(p) => p,
        }
    }
}

/// The calibration to use: `chosen`, else [`default_path`] where it exists (measured
/// spools win over nominal ones); none when `ignore` (every spool nominal).
pub fn source(hand: &Hand, chosen: Option<&Path>, ignore: bool) -> Option<Source> {
    if ignore {
        return None;
    }
    match chosen {
        Some(path) => Some(Source::Chosen(path.to_owned())),
        None => {
            let default = default_path(hand);
            default.exists().then_some(Source::Default(default))
        }
    }
}

/// The kind of port `port` is: a pseudo-terminal (the simulator, a bridge) or a serial
/// device.
pub fn measured_over(port: &str) -> MeasuredOver {
    if crate::bus::serial::is_pseudo_terminal(port) {
        MeasuredOver::PseudoTerminal
    } else {
        MeasuredOver::SerialDevice
    }
}

/// What the caller says about the calibration.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SelectOptions {
    /// The kind of port the spools will be driven over; `None` when that is not known (a
    /// port that does not exist, for the open to name).
    pub port: Option<MeasuredOver>,
    /// The file was named by the user rather than found by default: one measured over a
    /// pseudo-terminal may then drive a serial device (with a warning).
    pub chosen: bool,
    /// Tendons to drive on their nominal spools where their calibration does not fit (each
    /// comes back in [`Selection::nominal`], for a warning).
    pub allow_nominal: Vec<String>,
}

impl SelectOptions {
    /// The options of a run that drives the hand over `port` with the file from `source`,
    /// `allow_nominal` as the user allows. A port that is not there is of no kind: the open
    /// names it, with the ports that are.
    pub fn for_run(port: &str, source: &Source, allow_nominal: Vec<String>) -> SelectOptions {
        SelectOptions {
            port: Path::new(port).exists().then(|| measured_over(port)),
            chosen: matches!(source, Source::Chosen(_)),
            allow_nominal,
        }
    }
}

/// The spools a hand's controller uses, per tendon of the hand.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Selection {
    /// Measured spool parameters; `None`: the nominal spool (the hand file's radius and
    /// winding, the present position at start as the zero offset).
    pub measured: Vec<Option<MeasuredSpool>>,
    /// The servo model number the calibration recorded, where it is used.
    pub model_numbers: Vec<Option<u16>>,
    /// Tendons on their nominal spools because the caller allowed it, and why.
    pub nominal: Vec<RefusedTendon>,
    /// A calibration measured over a pseudo-terminal drives a serial device, as asked.
    pub other_rig: bool,
    /// Tendons whose calibration the model check flagged (kept in use, with a warning at
    /// start and beside a move's "reached"), each with what it found.
    pub model_flagged: Vec<String>,
    /// The indices of those tendons in the hand.
    pub model_flagged_tendons: Vec<usize>,
}

impl Selection {
    /// Every tendon on its nominal spool (no calibration file).
    pub fn nominal(hand: &Hand) -> Selection {
        let n = hand.tendon_count();
        Selection { measured: vec![None; n], model_numbers: vec![None; n], ..Selection::default() }
    }

    /// What the caller should say aloud about the spools used.
    pub fn warnings(&self, path: &Path) -> Vec<String> {
        let mut out: Vec<String> = self
            .nominal
            .iter()
            .map(|r| {
                format!(
                    "{r}: driven on its nominal spool as allowed (the hand file's radius, its present position at \
                     start as its zero offset: the hand must be at its rest pose)"
                )
            })
            .collect();
        out.extend(self.model_flagged.iter().cloned());
        if self.other_rig {
            out.push(format!(
                "{} was measured over a pseudo-terminal (the simulator, or a bridge) and drives a serial device, \
                 as asked",
                path.display()
            ));
        }
        out
    }
}

/// The spools of `file` (read from `path`) for `hand`, each tendon checked; see the
/// module's documentation. Every tendon that does not fit and is not allowed is named in
/// one [`CalibError::NotForHand`].
pub fn for_hand(
    file: &CalibFile,
    path: &Path,
    hand: &Hand,
    options: &SelectOptions,
) -> Result<Selection, CalibError> {
    if file.hand != hand.name {
        return Err(CalibError::HandMismatch {
            path: path.to_owned(),
            expected: hand.name.clone(),
            found: file.hand.clone(),
        });
    }
    for name in &options.allow_nominal {
        if hand.tendon_index(name).is_none() {
            let known: Vec<&str> = hand.tendons.iter().map(|t| t.name.as_str()).collect();
            return Err(CalibError::UnknownTendon {
                hand: hand.name.clone(),
                tendon: name.clone(),
                known: known.join(", "),
            });
        }
    }
    if let Some(t) = file.tendons.iter().find(|t| hand.tendon_index(&t.tendon).is_none()) {
        return Err(CalibError::NotInHand {
            path: path.to_owned(),
            tendon: t.tendon.clone(),
            hand: hand.name.clone(),
        });
    }
    let over_pty = file.tendons.iter().any(|t| t.measured_over == MeasuredOver::PseudoTerminal);
    let other_rig = over_pty && options.port == Some(MeasuredOver::SerialDevice);
    if other_rig && !options.chosen {
        return Err(CalibError::OtherRig { path: path.to_owned() });
    }
    let mut selection = Selection { other_rig, ..Selection::nominal(hand) };
    let mut refused = Vec::new();
    for (i, tendon) in hand.tendons.iter().enumerate() {
        let problem = match file.tendon(&tendon.name) {
            None => Some(TendonProblem::Missing),
            Some(c) => problem_of(c, tendon),
        };
        match problem {
            None => {
                let c = file.tendon(&tendon.name).expect("checked above");
                selection.measured[i] = c.measured();
                if let Some(check) = c.model_check.as_ref().filter(|k| k.flagged()) {
                    selection.model_flagged_tendons.push(i);
                    selection.model_flagged.push(format!(
                        "tendon `{}`: its calibration does not fit the hand model ({}); its spool is used as \
                         measured, and what the estimate says of the joints it moves rests on that model",
                        tendon.name,
                        check.flags.join("; ")
                    ));
                }
                selection.model_numbers[i] = Some(c.model_number);
            }
            Some(problem) => {
                let r = RefusedTendon { tendon: tendon.name.clone(), problem };
                if options.allow_nominal.contains(&tendon.name) {
                    selection.nominal.push(r);
                } else {
                    refused.push(r);
                }
            }
        }
    }
    if !refused.is_empty() {
        return Err(CalibError::NotForHand { path: path.to_owned(), hand: hand.name.clone(), refused });
    }
    Ok(selection)
}

fn problem_of(c: &super::TendonCalib, tendon: &crate::hand::Tendon) -> Option<TendonProblem> {
    if c.servo_id != tendon.spool.servo_id {
        return Some(TendonProblem::WrongServo { calibrated_id: c.servo_id, hand_id: tendon.spool.servo_id });
    }
    if let CalibStatus::Failed { reason } = &c.status {
        return Some(TendonProblem::Failed { reason: reason.clone() });
    }
    // `validate` makes an `Ok` entry carry every measured value.
    let measured = c.measured()?;
    let nominal_mm = tendon.spool.radius_mm;
    let (lo, hi) = TendonProblem::radius_band_mm(nominal_mm);
    if !(lo..=hi).contains(&measured.radius_mm) {
        return Some(TendonProblem::ImplausibleRadius { radius_mm: measured.radius_mm, nominal_mm });
    }
    None
}

/// The refused tendons' names, comma-separated (as a list option takes them).
pub fn names(refused: &[RefusedTendon]) -> String {
    refused.iter().map(|r| r.tendon.as_str()).collect::<Vec<_>>().join(",")
}

/// For [`CalibError::NotForHand`]'s message.
pub(super) fn list(refused: &[RefusedTendon]) -> String {
    refused.iter().map(|r| r.to_string()).collect::<Vec<_>>().join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::file;
    use std::path::PathBuf;

    fn finger() -> Hand {
        Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/test-finger.ron")).unwrap()
    }

    fn sample() -> (CalibFile, PathBuf) {
        let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/calib/test-finger.ron"));
        (file::load(&path).unwrap(), path)
    }

    fn refused(e: CalibError) -> Vec<RefusedTendon> {
        match e {
            CalibError::NotForHand { refused, .. } => refused,
            other => panic!("{other}"),
        }
    }

    #[test]
    fn a_chosen_file_wins_the_hands_own_is_the_default_and_none_can_be_asked_for() {
        // Cargo runs unit tests in the package root, where calib/test-finger.ron is.
        let hand = finger();
        assert_eq!(default_path(&hand), PathBuf::from("calib/test-finger.ron"));
        assert_eq!(source(&hand, None, false), Some(Source::Default(default_path(&hand))));
        assert_eq!(source(&hand, None, true), None);
        let chosen = Path::new("/tmp/x.ron");
        assert_eq!(source(&hand, Some(chosen), false), Some(Source::Chosen(chosen.to_owned())));
        assert_eq!(source(&hand, Some(chosen), false).unwrap().path(), chosen);
        let human = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/human.ron")).unwrap();
        assert_eq!(source(&human, None, false), None, "no calib/human.ron");
    }

    #[test]
    fn a_runs_options_say_the_kind_of_port_and_whether_the_file_was_chosen() {
        let default = Source::Default(PathBuf::from("calib/test-finger.ron"));
        let o = SelectOptions::for_run("/dev/null", &default, vec!["fdp".into()]);
        assert_eq!(o.port, Some(MeasuredOver::SerialDevice));
        assert!(!o.chosen && o.allow_nominal == ["fdp"]);
        assert_eq!(SelectOptions::for_run("/dev/not-there", &default, vec![]).port, None);
        let chosen = Source::Chosen(PathBuf::from("c.ron"));
        assert!(SelectOptions::for_run("/dev/null", &chosen, vec![]).chosen);
        assert_eq!(measured_over("/dev/null"), MeasuredOver::SerialDevice);
    }

    #[test]
    fn the_shipped_calibration_fits_its_hand() {
        let (f, path) = sample();
        let s = for_hand(&f, &path, &finger(), &SelectOptions::default()).unwrap();
        assert!(s.measured.iter().all(Option::is_some));
        assert!(s.model_numbers.iter().all(|m| *m == Some(1220)), "{:?}", s.model_numbers);
        assert!(s.nominal.is_empty() && !s.other_rig);
    }

    fn entry<'a>(f: &'a mut CalibFile, tendon: &str) -> &'a mut crate::calib::TendonCalib {
        f.tendons.iter_mut().find(|t| t.tendon == tendon).unwrap()
    }

    #[test]
    fn a_tendon_on_another_servo_with_an_implausible_radius_or_failed_is_refused_by_name() {
        let hand = finger();
        let (mut f, path) = sample();
        entry(&mut f, "fdp").servo_id = 9;
        entry(&mut f, "edc").radius_mm = Some(800.0);
        let reason = "never taut".to_string();
        entry(&mut f, "fds").status = CalibStatus::Failed { reason: reason.clone() };
        let r = refused(for_hand(&f, &path, &hand, &SelectOptions::default()).unwrap_err());
        // In the hand's order: fdp, fds, edc.
        let expected = [
            ("fdp", TendonProblem::WrongServo { calibrated_id: 9, hand_id: 1 }),
            ("fds", TendonProblem::Failed { reason }),
            ("edc", TendonProblem::ImplausibleRadius { radius_mm: 800.0, nominal_mm: 8.0 }),
        ]
        .map(|(t, problem)| RefusedTendon { tendon: t.into(), problem });
        assert_eq!(r, expected);
        // The one wording check of the family: the message names the tendon, the radius and the band.
        assert_eq!(
            r[2].to_string(),
            "tendon `edc`: measured radius 800 mm is outside 6.00..10.00 mm (nominal 8 mm ± 25 %)"
        );

        // Allowed: those tendons go nominal, the others stay measured.
        let allow = SelectOptions {
            allow_nominal: vec!["fdp".into(), "fds".into(), "edc".into()],
            ..SelectOptions::default()
        };
        let s = for_hand(&f, &path, &hand, &allow).unwrap();
        let used: Vec<bool> = s.measured.iter().map(Option::is_some).collect();
        assert_eq!(used, [false, false, false, true, true], "hand order: fdp fds edc radial ulnar");
        assert_eq!(s.model_numbers[..3], [None, None, None]);
        assert_eq!(s.nominal, r);
        assert_eq!(s.warnings(&path).len(), 3);
    }

    #[test]
    fn a_radius_within_the_band_is_used() {
        let hand = finger();
        let (mut f, path) = sample();
        entry(&mut f, "fdp").radius_mm = Some(8.0 * 1.24);
        entry(&mut f, "edc").radius_mm = Some(8.0 * 0.76);
        assert!(for_hand(&f, &path, &hand, &SelectOptions::default()).is_ok());
        entry(&mut f, "edc").radius_mm = Some(8.0 * 0.74);
        assert_eq!(refused(for_hand(&f, &path, &hand, &SelectOptions::default()).unwrap_err()).len(), 1);
    }

    #[test]
    fn a_tendon_missing_from_the_file_is_refused_unless_allowed() {
        let hand = finger();
        let (mut f, path) = sample();
        let gone = f.tendons.remove(4).tendon;
        let r = refused(for_hand(&f, &path, &hand, &SelectOptions::default()).unwrap_err());
        assert_eq!(r, [RefusedTendon { tendon: gone.clone(), problem: TendonProblem::Missing }]);
        let allow = SelectOptions { allow_nominal: vec![gone], ..SelectOptions::default() };
        let s = for_hand(&f, &path, &hand, &allow).unwrap();
        assert_eq!(s.measured.iter().filter(|m| m.is_none()).count(), 1);
    }

    #[test]
    fn another_hands_file_an_unknown_tendon_or_an_unknown_allowance_is_refused() {
        let hand = finger();
        let (mut f, path) = sample();
        let human = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/human.ron")).unwrap();
        let e = for_hand(&f, &path, &human, &SelectOptions::default()).unwrap_err();
        assert!(matches!(e, CalibError::HandMismatch { ref found, .. } if found == "test-finger"), "{e}");
        let allow = SelectOptions { allow_nominal: vec!["thumb".into()], ..SelectOptions::default() };
        let e = for_hand(&f, &path, &hand, &allow).unwrap_err();
        assert!(matches!(e, CalibError::UnknownTendon { ref tendon, .. } if tendon == "thumb"), "{e}");
        f.tendons[0].tendon = "thumb".into();
        let e = for_hand(&f, &path, &hand, &SelectOptions::default()).unwrap_err();
        assert!(matches!(e, CalibError::NotInHand { ref tendon, .. } if tendon == "thumb"), "{e}");
    }

    #[test]
    fn a_calibration_from_a_pseudo_terminal_drives_a_serial_device_only_when_chosen() {
        let hand = finger();
        let (f, path) = sample();
        let serial = SelectOptions { port: Some(MeasuredOver::SerialDevice), ..SelectOptions::default() };
        let e = for_hand(&f, &path, &hand, &serial).unwrap_err();
        assert!(matches!(e, CalibError::OtherRig { .. }), "{e}");
        let chosen = SelectOptions { chosen: true, ..serial };
        let s = for_hand(&f, &path, &hand, &chosen).unwrap();
        assert!(s.other_rig && s.measured.iter().all(Option::is_some));
        assert_eq!(s.warnings(&path).len(), 1);
        let pty = SelectOptions { port: Some(MeasuredOver::PseudoTerminal), ..SelectOptions::default() };
        assert!(!for_hand(&f, &path, &hand, &pty).unwrap().other_rig);
    }
}
