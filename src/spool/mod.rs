//! Tendon length <-> servo ticks for one spool.
//!
//! A spool winds its tendon as the servo turns: the string still available to the
//! finger is the length at the calibrated zero tick minus what the spool has wound,
//! `length_at_zero_mm - radius_mm * angle_rad * direction`. Servos run in extended
//! position (multi-turn) mode, so ticks are signed multi-turn counts, 4096 a turn.
//!
//! The parameters come from two places: nominal ones from the hand file (radius and
//! winding direction; the zero offset is unknown until measured) and measured ones from
//! `calib/`. [`SpoolMap::resolve`] picks the measured ones when they exist.

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Encoder ticks per spool revolution on X-series servos.
pub const TICKS_PER_TURN: i32 = 4096;
/// Largest goal position in extended position and current-based position modes.
pub const MAX_EXTENDED_TICKS: i32 = 1_048_575;
/// Smallest goal position in extended position and current-based position modes.
pub const MIN_EXTENDED_TICKS: i32 = -1_048_575;
/// Spool angle per tick.
pub const RAD_PER_TICK: f64 = TAU / TICKS_PER_TURN as f64;

/// Errors of the spool layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SpoolError {
    /// A requested length lies outside the tendon's length limits.
    #[error("tendon {tendon}: length {length_mm:.3} mm is outside its limits [{min_mm:.3}, {max_mm:.3}] mm")]
    LengthOutOfLimits {
        /// The tendon's name.
        tendon: String,
        /// The length asked, in mm.
        length_mm: f64,
        /// The shortest allowed length, in mm.
        min_mm: f64,
        /// The longest allowed length, in mm.
        max_mm: f64,
    },
    /// The length maps to a spool position the servo cannot reach in multi-turn mode.
    #[error(
        "tendon {tendon}: length {length_mm:.3} mm needs spool position {ticks} ticks, outside the \
         multi-turn range [{MIN_EXTENDED_TICKS}, {MAX_EXTENDED_TICKS}]"
    )]
    TicksOutOfRange {
        /// The tendon's name.
        tendon: String,
        /// The length asked, in mm.
        length_mm: f64,
        /// The spool position it needs, in ticks.
        ticks: i64,
    },
    /// A length or parameter that is NaN or infinite.
    #[error("tendon {tendon}: {what} is not a finite number ({value})")]
    NotFinite {
        /// The tendon's name.
        tendon: String,
        /// Which quantity.
        what: &'static str,
        /// The value found.
        value: f64,
    },
    /// A spool radius that is zero, negative or not finite.
    #[error("spool radius {radius_mm} mm is not a positive finite number")]
    BadRadius {
        /// The radius given, in mm.
        radius_mm: f64,
    },
    /// A zero offset outside the multi-turn range.
    #[error("zero offset {zero_offset_ticks} ticks is outside the multi-turn range [{MIN_EXTENDED_TICKS}, {MAX_EXTENDED_TICKS}]")]
    BadZeroOffset {
        /// The offset given, in ticks.
        zero_offset_ticks: i32,
    },
    /// A reference-pose tendon length that is NaN or infinite.
    #[error("tendon length at the zero offset ({length_mm}) is not a finite number")]
    BadLengthAtZero {
        /// The length given, in mm.
        length_mm: f64,
    },
    /// A winding direction other than +1 or -1 in a file.
    #[error("winding direction must be 1 or -1, found {found}")]
    BadDirection {
        /// The value in the file.
        found: i8,
    },
    /// Tendon length limits with min > max or not finite.
    #[error("length limits [{min_mm}, {max_mm}] mm are not an ordered pair of finite numbers")]
    BadLimits {
        /// The lower limit given, in mm.
        min_mm: f64,
        /// The upper limit given, in mm.
        max_mm: f64,
    },
}

/// Which way the spool winds its tendon. `Positive`: increasing ticks wind the tendon on
/// (less string available). Written as `1` or `-1` in files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "i8", into = "i8")]
pub enum Winding {
    /// Increasing ticks wind the tendon on (`1` in files).
    Positive,
    /// Increasing ticks unwind the tendon (`-1` in files).
    Negative,
}

impl Winding {
    /// +1.0 or -1.0.
    pub fn sign(self) -> f64 {
        match self {
            Winding::Positive => 1.0,
            Winding::Negative => -1.0,
        }
    }

    /// The winding whose sign is that of `value` (positive for zero).
    pub fn from_sign_of(value: f64) -> Winding {
        if value < 0.0 {
            Winding::Negative
        } else {
            Winding::Positive
        }
    }
}

impl TryFrom<i8> for Winding {
    type Error = SpoolError;
    fn try_from(found: i8) -> Result<Self, SpoolError> {
        match found {
            1 => Ok(Winding::Positive),
            -1 => Ok(Winding::Negative),
            found => Err(SpoolError::BadDirection { found }),
        }
    }
}

impl From<Winding> for i8 {
    fn from(w: Winding) -> i8 {
        match w {
            Winding::Positive => 1,
            Winding::Negative => -1,
        }
    }
}

/// A tendon's allowed length range (from the hand file).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LengthLimits {
    /// The shortest allowed length, in mm.
    pub min_mm: f64,
    /// The longest allowed length, in mm.
    pub max_mm: f64,
}

impl LengthLimits {
    /// Limits from `min_mm` to `max_mm`; refused unless both are finite and ordered.
    pub fn new(min_mm: f64, max_mm: f64) -> Result<Self, SpoolError> {
        if !(min_mm.is_finite() && max_mm.is_finite() && min_mm <= max_mm) {
            return Err(SpoolError::BadLimits { min_mm, max_mm });
        }
        Ok(LengthLimits { min_mm, max_mm })
    }
}

/// Spool parameters as the hand file gives them: the zero offset is not known.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NominalSpool {
    /// The spool's radius to the tendon's centre line, in mm.
    pub radius_mm: f64,
    /// Which way it winds.
    pub direction: Winding,
}

/// Spool parameters as calibration measured them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasuredSpool {
    /// The tick at which the tendon is just taut at the reference pose.
    pub zero_offset_ticks: i32,
    /// The spool's radius to the tendon's centre line, in mm.
    pub radius_mm: f64,
    /// Which way it winds.
    pub direction: Winding,
}

/// Where the parameters of a [`SpoolMap`] came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpoolSource {
    /// Measured by calibration.
    Measured,
    /// Nominal radius and direction; the zero offset is a placeholder (0 ticks), so
    /// absolute lengths mean nothing until the spool is calibrated.
    Nominal,
}

/// The outcome of [`SpoolMap::resolve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResolvedSpool {
    /// The map to use.
    pub map: SpoolMap,
    /// Whether its parameters were measured or nominal.
    pub source: SpoolSource,
    /// Calibration found the opposite winding to the hand file's: the hand file (or the
    /// build) is wrong and should be looked at.
    pub direction_differs_from_nominal: bool,
}

/// Tendon length <-> ticks for one spool.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpoolMap {
    zero_offset_ticks: i32,
    radius_mm: f64,
    direction: Winding,
    length_at_zero_mm: f64,
}

impl SpoolMap {
    /// `length_at_zero_mm`: the tendon's path length at the hand's reference pose, where
    /// the tendon is just taut at `zero_offset_ticks`.
    pub fn new(
        zero_offset_ticks: i32,
        radius_mm: f64,
        direction: Winding,
        length_at_zero_mm: f64,
    ) -> Result<Self, SpoolError> {
        if !(radius_mm.is_finite() && radius_mm > 0.0) {
            return Err(SpoolError::BadRadius { radius_mm });
        }
        if !(MIN_EXTENDED_TICKS..=MAX_EXTENDED_TICKS).contains(&zero_offset_ticks) {
            return Err(SpoolError::BadZeroOffset { zero_offset_ticks });
        }
        if !length_at_zero_mm.is_finite() {
            return Err(SpoolError::BadLengthAtZero { length_mm: length_at_zero_mm });
        }
        Ok(SpoolMap { zero_offset_ticks, radius_mm, direction, length_at_zero_mm })
    }

    /// Measured parameters win over nominal ones when present.
    pub fn resolve(
        nominal: NominalSpool,
        measured: Option<MeasuredSpool>,
        length_at_zero_mm: f64,
    ) -> Result<ResolvedSpool, SpoolError> {
        match measured {
            Some(m) => Ok(ResolvedSpool {
                map: SpoolMap::new(m.zero_offset_ticks, m.radius_mm, m.direction, length_at_zero_mm)?,
                source: SpoolSource::Measured,
                direction_differs_from_nominal: m.direction != nominal.direction,
            }),
            None => Ok(ResolvedSpool {
                map: SpoolMap::new(0, nominal.radius_mm, nominal.direction, length_at_zero_mm)?,
                source: SpoolSource::Nominal,
                direction_differs_from_nominal: false,
            }),
        }
    }

    /// The tick at which the tendon is just taut at the reference pose.
    pub fn zero_offset_ticks(&self) -> i32 {
        self.zero_offset_ticks
    }
    /// The spool's radius, in mm.
    pub fn radius_mm(&self) -> f64 {
        self.radius_mm
    }
    /// Which way it winds.
    pub fn direction(&self) -> Winding {
        self.direction
    }
    /// The tendon's length at the zero offset (the reference pose), in mm.
    pub fn length_at_zero_mm(&self) -> f64 {
        self.length_at_zero_mm
    }

    /// Millimetres of tendon one tick winds.
    pub fn mm_per_tick(&self) -> f64 {
        self.radius_mm * RAD_PER_TICK
    }

    /// Spool angle from the zero offset.
    pub fn angle_rad(&self, ticks: i32) -> f64 {
        (i64::from(ticks) - i64::from(self.zero_offset_ticks)) as f64 * RAD_PER_TICK
    }

    /// String available to the finger with the spool at `ticks`.
    pub fn available_string_length_mm(&self, ticks: i32) -> f64 {
        self.length_at_zero_mm - self.radius_mm * self.angle_rad(ticks) * self.direction.sign()
    }

    /// The tick (rounded to nearest) at which `length_mm` of string is available. Refuses
    /// lengths outside `limits` and positions outside the multi-turn range.
    pub fn ticks_for_length(
        &self,
        tendon: &str,
        length_mm: f64,
        limits: LengthLimits,
    ) -> Result<i32, SpoolError> {
        if !length_mm.is_finite() {
            return Err(SpoolError::NotFinite {
                tendon: tendon.to_owned(),
                what: "length",
                value: length_mm,
            });
        }
        if length_mm < limits.min_mm || length_mm > limits.max_mm {
            return Err(SpoolError::LengthOutOfLimits {
                tendon: tendon.to_owned(),
                length_mm,
                min_mm: limits.min_mm,
                max_mm: limits.max_mm,
            });
        }
        let angle_rad = (self.length_at_zero_mm - length_mm) / (self.radius_mm * self.direction.sign());
        let ticks = f64::from(self.zero_offset_ticks) + (angle_rad / RAD_PER_TICK).round();
        // Compare as f64 first: a huge length would saturate an integer cast.
        if ticks < f64::from(MIN_EXTENDED_TICKS) || ticks > f64::from(MAX_EXTENDED_TICKS) {
            return Err(SpoolError::TicksOutOfRange {
                tendon: tendon.to_owned(),
                length_mm,
                ticks: ticks.clamp(i64::MIN as f64, i64::MAX as f64) as i64,
            });
        }
        Ok(ticks as i32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wide_limits() -> LengthLimits {
        LengthLimits::new(-1e9, 1e9).unwrap()
    }

    #[test]
    fn one_turn_winds_two_pi_radius() {
        let map = SpoolMap::new(1000, 5.0, Winding::Positive, 200.0).unwrap();
        assert_eq!(map.available_string_length_mm(1000), 200.0);
        let after_turn = map.available_string_length_mm(1000 + TICKS_PER_TURN);
        assert!((after_turn - (200.0 - TAU * 5.0)).abs() < 1e-12, "{after_turn}");
        let neg = SpoolMap::new(1000, 5.0, Winding::Negative, 200.0).unwrap();
        assert!((neg.available_string_length_mm(1000 + TICKS_PER_TURN) - (200.0 + TAU * 5.0)).abs() < 1e-12);
    }

    #[test]
    fn ticks_for_length_rounds_to_nearest() {
        let map = SpoolMap::new(0, 5.0, Winding::Positive, 100.0).unwrap();
        let mm = map.mm_per_tick();
        // 10.4 ticks of winding -> 10, 10.6 -> 11 (truncation would give 10 both times).
        assert_eq!(map.ticks_for_length("t", 100.0 - 10.4 * mm, wide_limits()).unwrap(), 10);
        assert_eq!(map.ticks_for_length("t", 100.0 - 10.6 * mm, wide_limits()).unwrap(), 11);
        assert_eq!(map.ticks_for_length("t", 100.0 + 10.6 * mm, wide_limits()).unwrap(), -11);
    }

    #[test]
    fn length_outside_limits_is_refused_with_the_tendon_named() {
        let map = SpoolMap::new(0, 5.0, Winding::Positive, 100.0).unwrap();
        let limits = LengthLimits::new(90.0, 110.0).unwrap();
        let err = map.ticks_for_length("fdp_index", 120.0, limits).unwrap_err();
        assert_eq!(
            err,
            SpoolError::LengthOutOfLimits {
                tendon: "fdp_index".into(),
                length_mm: 120.0,
                min_mm: 90.0,
                max_mm: 110.0
            }
        );
        assert!(err.to_string().contains("fdp_index"));
        assert!(map.ticks_for_length("fdp_index", 110.0, limits).is_ok());
        assert!(map.ticks_for_length("fdp_index", f64::NAN, limits).is_err());
    }

    #[test]
    fn positions_beyond_the_multi_turn_range_are_refused() {
        let map = SpoolMap::new(1_000_000, 5.0, Winding::Positive, 100.0).unwrap();
        // 60_000 ticks more than zero would be 1_060_000 > 1_048_575.
        let length = 100.0 - 60_000.0 * map.mm_per_tick();
        match map.ticks_for_length("edc", length, wide_limits()) {
            Err(SpoolError::TicksOutOfRange { tendon, ticks, .. }) => {
                assert_eq!(tendon, "edc");
                assert_eq!(ticks, 1_060_000);
            }
            other => panic!("expected TicksOutOfRange, got {other:?}"),
        }
        let edge = 100.0 - 48_575.0 * map.mm_per_tick();
        assert_eq!(map.ticks_for_length("edc", edge, wide_limits()).unwrap(), MAX_EXTENDED_TICKS);
        assert!(matches!(
            map.ticks_for_length("edc", -1e300, wide_limits()),
            Err(SpoolError::LengthOutOfLimits { .. })
        ));
        let huge = LengthLimits::new(-1e300, 1e300).unwrap();
        assert!(matches!(map.ticks_for_length("edc", -1e300, huge), Err(SpoolError::TicksOutOfRange { .. })));
    }

    #[test]
    fn bad_parameters_are_refused() {
        assert_eq!(
            SpoolMap::new(0, 0.0, Winding::Positive, 1.0).unwrap_err(),
            SpoolError::BadRadius { radius_mm: 0.0 }
        );
        assert!(SpoolMap::new(0, f64::NAN, Winding::Positive, 1.0).is_err());
        assert_eq!(
            SpoolMap::new(2_000_000, 1.0, Winding::Positive, 1.0).unwrap_err(),
            SpoolError::BadZeroOffset { zero_offset_ticks: 2_000_000 }
        );
        assert!(LengthLimits::new(2.0, 1.0).is_err());
        assert_eq!(Winding::try_from(0).unwrap_err(), SpoolError::BadDirection { found: 0 });
    }

    #[test]
    fn measured_parameters_win_over_nominal() {
        let nominal = NominalSpool { radius_mm: 6.0, direction: Winding::Positive };
        let measured =
            MeasuredSpool { zero_offset_ticks: 5123, radius_mm: 6.21, direction: Winding::Positive };
        let r = SpoolMap::resolve(nominal, Some(measured), 150.0).unwrap();
        assert_eq!(r.source, SpoolSource::Measured);
        assert_eq!(r.map.zero_offset_ticks(), 5123);
        assert_eq!(r.map.radius_mm(), 6.21);
        assert!(!r.direction_differs_from_nominal);

        let r = SpoolMap::resolve(nominal, None, 150.0).unwrap();
        assert_eq!(r.source, SpoolSource::Nominal);
        assert_eq!(r.map.radius_mm(), 6.0);
        assert_eq!(r.map.zero_offset_ticks(), 0);

        let flipped = MeasuredSpool { direction: Winding::Negative, ..measured };
        let r = SpoolMap::resolve(nominal, Some(flipped), 150.0).unwrap();
        assert_eq!(r.map.direction(), Winding::Negative);
        assert!(r.direction_differs_from_nominal);

        let broken = MeasuredSpool { radius_mm: -1.0, ..measured };
        assert!(SpoolMap::resolve(nominal, Some(broken), 150.0).is_err());
    }

    #[test]
    fn winding_reads_and_writes_as_plus_or_minus_one() {
        assert_eq!(ron::from_str::<Winding>("-1").unwrap(), Winding::Negative);
        assert_eq!(ron::from_str::<Winding>("1").unwrap(), Winding::Positive);
        assert!(ron::from_str::<Winding>("2").is_err());
        assert_eq!(ron::to_string(&Winding::Negative).unwrap(), "-1");
    }

    proptest! {
        #[test]
        fn length_ticks_length_round_trip_within_half_a_tick(
            zero in -500_000i32..500_000,
            radius_mm in 1.0f64..30.0,
            negative in any::<bool>(),
            length_at_zero_mm in 50.0f64..400.0,
            turns in -20.0f64..20.0,
        ) {
            let direction = if negative { Winding::Negative } else { Winding::Positive };
            let map = SpoolMap::new(zero, radius_mm, direction, length_at_zero_mm).unwrap();
            let length = length_at_zero_mm + turns * TAU * radius_mm;
            let ticks = map.ticks_for_length("t", length, wide_limits()).unwrap();
            let back = map.available_string_length_mm(ticks);
            let half_tick_mm = radius_mm * RAD_PER_TICK / 2.0;
            prop_assert!((back - length).abs() <= half_tick_mm * (1.0 + 1e-9),
                "{} -> {} -> {} (half tick {})", length, ticks, back, half_tick_mm);
        }

        #[test]
        fn ticks_length_ticks_is_identity(
            zero in -500_000i32..500_000,
            radius_mm in 1.0f64..30.0,
            ticks in -500_000i32..500_000,
        ) {
            let map = SpoolMap::new(zero, radius_mm, Winding::Positive, 100.0).unwrap();
            let length = map.available_string_length_mm(ticks);
            prop_assert_eq!(map.ticks_for_length("t", length, wide_limits()).unwrap(), ticks);
        }
    }
}
