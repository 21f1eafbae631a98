//! The ranges a hand file's numbers must lie in to describe a hand that can exist: a
//! number outside them is a typo (`1e200`, a lost decimal point), refused on load with its
//! field, rather than passed to the solver, where it overflows.
//!
//! Each range is wide enough for any hand a Dynamixel spool drives (every shipped hand is
//! well inside) and narrow enough that no product of two of them overflows.

use std::fmt;

/// An inclusive range with its unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicalRange {
    /// The smallest value allowed.
    pub min: f64,
    /// The largest value allowed.
    pub max: f64,
    /// The values' unit as printed (`"mm"`; empty for a ratio).
    pub unit: &'static str,
}

impl PhysicalRange {
    /// Whether `value` is in the range (NaN is not).
    pub fn contains(&self, value: f64) -> bool {
        value >= self.min && value <= self.max
    }
}

impl fmt::Display for PhysicalRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}..={}", self.min, self.max)?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// A number as a person reads it: `501`, `0.5`, but `1e200` rather than 201 digits.
pub(crate) fn readable(value: &f64) -> String {
    let magnitude = value.abs();
    if magnitude != 0.0 && !(1e-4..1e7).contains(&magnitude) {
        format!("{value:e}")
    } else {
        value.to_string()
    }
}

/// A bone (`length_mm`; a wrist's carpus may be 0).
pub const SEGMENT_LENGTH_MM: PhysicalRange = PhysicalRange { min: 0.0, max: 500.0, unit: "mm" };
/// A joint limit, a rest angle (`limits_deg`, `rest_deg`).
pub const JOINT_ANGLE_DEG: PhysicalRange = PhysicalRange { min: -180.0, max: 180.0, unit: "deg" };
/// A joint's passive stiffness (`stiffness_nmm_per_rad`; 0: none).
pub const JOINT_STIFFNESS_NMM_PER_RAD: PhysicalRange =
    PhysicalRange { min: 0.0, max: 100_000.0, unit: "N·mm/rad" };
/// A chain's base rotation (`rotation_zyx_deg`).
pub const BASE_ROTATION_DEG: PhysicalRange = PhysicalRange { min: -360.0, max: 360.0, unit: "deg" };
/// A coordinate of a base or a path point in its body's frame (`translation_mm`, `at_mm`).
pub const COORDINATE_MM: PhysicalRange = PhysicalRange { min: -1000.0, max: 1000.0, unit: "mm" };
/// A coupling's follower-to-leader ratio (`ratio`).
pub const COUPLING_RATIO: PhysicalRange = PhysicalRange { min: 0.01, max: 10.0, unit: "" };
/// A spool's radius (`spool.radius_mm`).
pub const SPOOL_RADIUS_MM: PhysicalRange = PhysicalRange { min: 1.0, max: 50.0, unit: "mm" };
/// A tendon's path length: its limits and a pulley routing's length at zero
/// (`length_limits_mm`, `length_at_zero_mm`).
pub const TENDON_LENGTH_MM: PhysicalRange = PhysicalRange { min: 1.0, max: 2000.0, unit: "mm" };
/// A tendon's tension limit (`max_tension_n`).
pub const TENSION_LIMIT_N: PhysicalRange = PhysicalRange { min: 1.0, max: 5000.0, unit: "N" };
/// A tendon's stiffness (`stiffness_n_per_mm`): an elastic cord to a steel cable.
pub const TENDON_STIFFNESS_N_PER_MM: PhysicalRange =
    PhysicalRange { min: 0.01, max: 100_000.0, unit: "N/mm" };
/// A link's stiffness (zero: a link that pulls nothing, to compare a hand without it).
pub const LINK_STIFFNESS_N_PER_MM: PhysicalRange = PhysicalRange { min: 0.0, max: 10_000.0, unit: "N/mm" };
/// A link's slack band.
pub const LINK_SLACK_MM: PhysicalRange = PhysicalRange { min: 0.0, max: 100.0, unit: "mm" };
/// A slip's whiffletree weight, before the slips' weights are normalised.
pub const SLIP_WEIGHT: PhysicalRange = PhysicalRange { min: 0.01, max: 100.0, unit: "" };
/// A pulley routing's moment arm at a joint (`radii_mm`; signed, 0: the joint is not crossed).
pub const MOMENT_ARM_MM: PhysicalRange = PhysicalRange { min: -50.0, max: 50.0, unit: "mm" };

/// Longest hand name (it names the calibration file, `calib/<name>.ron`).
pub const MAX_NAME_LEN: usize = 64;

/// Whether `name` is safe as a file name on its own: 1 to [`MAX_NAME_LEN`] letters,
/// digits, `-`, `_` and `.`, not starting with `.` (no path separator, no `..`, not hidden).
pub fn is_safe_file_name(name: &str) -> bool {
    (1..=MAX_NAME_LEN).contains(&name.len())
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_safe_file_name_has_no_path_in_it() {
        for good in ["robot-hand", "test_finger", "hand.v2", "A1"] {
            assert!(is_safe_file_name(good), "{good}");
        }
        let long = "x".repeat(MAX_NAME_LEN + 1);
        for bad in ["", "../../tmp/x", "a/b", ".hidden", "..", "a b", "hand\0", "é", long.as_str()] {
            assert!(!is_safe_file_name(bad), "{bad:?}");
        }
    }

    #[test]
    fn a_range_refuses_nan_and_says_its_bounds() {
        assert!(SEGMENT_LENGTH_MM.contains(0.0) && SEGMENT_LENGTH_MM.contains(500.0));
        assert!(!SEGMENT_LENGTH_MM.contains(1e200) && !SEGMENT_LENGTH_MM.contains(f64::NAN));
        assert_eq!(SPOOL_RADIUS_MM.to_string(), "1..=50 mm");
        assert_eq!(COUPLING_RATIO.to_string(), "0.01..=10");
        let shown: Vec<String> = [501.0, 0.5, -8e9, 1e200, 0.0, f64::NAN].iter().map(readable).collect();
        assert_eq!(shown, ["501", "0.5", "-8e9", "1e200", "0", "NaN"]);
    }
}
