//! The pure math of spool calibration: no servos here, only numbers in and decisions out.
//!
//! With the tendon kept just taut, the spool position `t` at a known pose and the model's
//! predicted path-length change `dl` at that pose satisfy
//! `dl = -direction * radius_mm * RAD_PER_TICK * (t - zero_offset_ticks)`: a straight
//! line in `t`. Least squares on that line gives the radius, the winding direction and
//! (when not fixed by taut detection) the zero offset, with the residual as the quality.

use super::{CalibError, CalibPoint};
use crate::spool::{Winding, RAD_PER_TICK, TICKS_PER_TURN};
use std::time::Duration;

/// The spool parameters a fit found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpoolFit {
    /// The spool's fitted radius, in mm.
    pub radius_mm: f64,
    /// Which servo rotation winds the tendon on.
    pub direction: Winding,
    /// The fitted zero offset, rounded to the nearest tick.
    pub zero_offset_ticks: i32,
    /// The fitted zero offset before rounding.
    pub zero_offset_exact_ticks: f64,
    /// Root-mean-square of the length residuals.
    pub residual_mm_rms: f64,
    /// How many points were fitted.
    pub point_count: usize,
}

impl SpoolFit {
    /// The model's length change at `ticks`.
    pub fn predicted_length_change_mm(&self, ticks: i32) -> f64 {
        -self.direction.sign()
            * self.radius_mm
            * RAD_PER_TICK
            * (f64::from(ticks) - self.zero_offset_exact_ticks)
    }
}

fn check_points(points: &[CalibPoint], needed: usize) -> Result<(), CalibError> {
    if points.len() < needed {
        return Err(CalibError::TooFewPoints { needed, found: points.len() });
    }
    if let Some((index, p)) = points.iter().enumerate().find(|(_, p)| !p.length_change_mm.is_finite()) {
        return Err(CalibError::NotFinite { index, value: p.length_change_mm });
    }
    Ok(())
}

fn finish(slope_mm_per_tick: f64, zero_exact: f64, sum_sq: f64, n: usize) -> Result<SpoolFit, CalibError> {
    // A slope this small is below a micrometre of tendon per turn: no spool winds like that.
    let per_turn_mm = slope_mm_per_tick.abs() * f64::from(TICKS_PER_TURN);
    if per_turn_mm.is_nan() || per_turn_mm <= 1e-3 {
        return Err(CalibError::FlatFit { slope_mm_per_tick });
    }
    let zero_offset_ticks = zero_exact.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
    Ok(SpoolFit {
        radius_mm: slope_mm_per_tick.abs() / RAD_PER_TICK,
        direction: Winding::from_sign_of(-slope_mm_per_tick),
        zero_offset_ticks,
        zero_offset_exact_ticks: zero_exact,
        residual_mm_rms: (sum_sq / n as f64).sqrt(),
        point_count: n,
    })
}

/// Fits radius, direction and zero offset (slope and intercept of the line).
pub fn fit_spool(points: &[CalibPoint]) -> Result<SpoolFit, CalibError> {
    check_points(points, 2)?;
    let n = points.len() as f64;
    // Centre on the means: ticks can be ~1e6, and raw sums of squares would lose digits.
    let mean_t = points.iter().map(|p| f64::from(p.ticks)).sum::<f64>() / n;
    let mean_l = points.iter().map(|p| p.length_change_mm).sum::<f64>() / n;
    let (mut stt, mut stl) = (0.0, 0.0);
    for p in points {
        let dt = f64::from(p.ticks) - mean_t;
        stt += dt * dt;
        stl += dt * (p.length_change_mm - mean_l);
    }
    if stt == 0.0 {
        return Err(CalibError::NoSpoolMotion { ticks: points[0].ticks });
    }
    let slope = stl / stt;
    let sum_sq: f64 = points
        .iter()
        .map(|p| {
            let r = p.length_change_mm - (mean_l + slope * (f64::from(p.ticks) - mean_t));
            r * r
        })
        .sum();
    // dl = slope * (t - zero)  =>  zero = mean_t - mean_l / slope.
    finish(slope, mean_t - mean_l / slope, sum_sq, points.len())
}

/// Fits radius and direction with the zero offset fixed (found by taut detection).
pub fn fit_radius_with_zero(points: &[CalibPoint], zero_offset_ticks: i32) -> Result<SpoolFit, CalibError> {
    check_points(points, 1)?;
    let z = f64::from(zero_offset_ticks);
    let (mut stt, mut stl) = (0.0, 0.0);
    for p in points {
        let dt = f64::from(p.ticks) - z;
        stt += dt * dt;
        stl += dt * p.length_change_mm;
    }
    if stt == 0.0 {
        return Err(CalibError::NoSpoolMotion { ticks: zero_offset_ticks });
    }
    let slope = stl / stt;
    let sum_sq: f64 = points
        .iter()
        .map(|p| {
            let r = p.length_change_mm - slope * (f64::from(p.ticks) - z);
            r * r
        })
        .sum();
    finish(slope, z, sum_sq, points.len())
}

/// Where a current series shows the tendon taut.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TautOnset {
    /// The first sample of the run that confirmed it: where tension began.
    pub first_index: usize,
    /// The sample at which the run reached the debounce count.
    pub confirmed_index: usize,
}

/// Taut detection on a stream of present-current samples: taut once `debounce`
/// consecutive samples have a magnitude at or above `threshold_ma` (the sign depends on
/// the winding). A sample below the threshold, or not finite, restarts the count, so a
/// single spike never counts.
#[derive(Clone, Copy, Debug)]
pub struct TautDetector {
    threshold_ma: f64,
    debounce: usize,
    index: usize,
    run_start: Option<usize>,
}

impl TautDetector {
    /// `debounce` of 0 is taken as 1.
    pub fn new(threshold_ma: f64, debounce: usize) -> TautDetector {
        TautDetector { threshold_ma, debounce: debounce.max(1), index: 0, run_start: None }
    }

    /// Feeds one sample; `Some` from the sample that confirms tautness on.
    pub fn push(&mut self, current_ma: f64) -> Option<TautOnset> {
        let i = self.index;
        self.index += 1;
        if current_ma.is_finite() && current_ma.abs() >= self.threshold_ma {
            let start = *self.run_start.get_or_insert(i);
            if i + 1 - start >= self.debounce {
                return Some(TautOnset { first_index: start, confirmed_index: i });
            }
        } else {
            self.run_start = None;
        }
        None
    }
}

/// [`TautDetector`] over a whole series.
pub fn detect_taut(currents_ma: &[f64], threshold_ma: f64, debounce: usize) -> Option<TautOnset> {
    let mut d = TautDetector::new(threshold_ma, debounce);
    currents_ma.iter().find_map(|&c| d.push(c))
}

/// Refines a taut onset to the spool position where tension began, to a fraction of a
/// tick: the line fitted to |current| against ticks from the onset on, intersected with
/// the slack level (mean |current| before it), repeated with the split moved to that
/// intersection (the samples between the true start of tension and the threshold
/// crossing would otherwise raise the slack level). Pass the series up to where the
/// spool stalled; samples that did not advance the spool are skipped. `None` when there
/// is no slack level before the onset or no rise after it.
pub fn taut_tick(ticks: &[i32], currents_ma: &[f64], onset: TautOnset) -> Option<f64> {
    let n = ticks.len().min(currents_ma.len());
    if onset.first_index == 0 || onset.first_index >= n {
        return None;
    }
    let winding = (i64::from(ticks[n - 1]) - i64::from(ticks[0])).signum() as f64;
    let mut split = onset.first_index;
    let mut estimate = knee(&ticks[..n], &currents_ma[..n], split)?;
    for _ in 0..4 {
        let next = (1..n).find(|&i| (f64::from(ticks[i]) - estimate) * winding >= 0.0).unwrap_or(split);
        if next == split || next + 2 > n {
            break;
        }
        split = next;
        estimate = knee(&ticks[..n], &currents_ma[..n], split)?;
    }
    Some(estimate)
}

/// Slack level from samples before `split`, rising line from `split` on, intersected.
fn knee(ticks: &[i32], currents_ma: &[f64], split: usize) -> Option<f64> {
    let slack: Vec<f64> = currents_ma[..split].iter().filter(|c| c.is_finite()).map(|c| c.abs()).collect();
    if slack.is_empty() {
        return None;
    }
    let slack_ma = slack.iter().sum::<f64>() / slack.len() as f64;
    let mut rise: Vec<(f64, f64)> = Vec::new();
    let mut last = ticks[split - 1];
    for (&t, &c) in ticks[split..].iter().zip(&currents_ma[split..]) {
        if t != last && c.is_finite() {
            rise.push((f64::from(t), c.abs()));
            last = t;
        }
    }
    if rise.len() < 2 {
        return None;
    }
    let m = rise.len() as f64;
    let (mt, mc) = (rise.iter().map(|p| p.0).sum::<f64>() / m, rise.iter().map(|p| p.1).sum::<f64>() / m);
    let (stt, stc) =
        rise.iter().fold((0.0, 0.0), |(a, b), (t, c)| (a + (t - mt) * (t - mt), b + (t - mt) * (c - mc)));
    if stt == 0.0 || stc == 0.0 {
        return None;
    }
    Some(mt + (slack_ma - mc) / (stc / stt))
}

/// Why one tendon's calibration stopped; its `Display` is the reason in the file.
/// Not an error of the program: an outcome recorded as the tendon's `Failed` status.
#[derive(Clone, Debug, PartialEq)]
pub enum GuardFailure {
    /// The spool travelled its limit without the tendon getting taut: slack, snapped or unhooked.
    NeverTaut {
        /// The spool travel so far, in ticks.
        travel_ticks: i64,
        /// The travel allowed, in ticks.
        limit_ticks: i64,
    },
    /// The spool moved less than commanded: stalled, latched or blocked.
    SpoolDidNotMove {
        /// The motion commanded, in ticks.
        commanded_ticks: i64,
        /// The motion measured, in ticks.
        moved_ticks: i64,
        /// The least motion that counts as moving, in ticks.
        min_motion_ticks: i64,
    },
    /// The spool positions at a joint's two stops are implausibly close.
    LimitsTooClose {
        /// The spool travel between the stops, in radians.
        span_rad: f64,
        /// The least travel expected, in radians.
        min_span_rad: f64,
    },
    /// The tendon took longer than its time limit.
    TimedOut {
        /// The time spent.
        elapsed: Duration,
        /// The time allowed.
        limit: Duration,
    },
    /// The joint's travel stayed much shorter than predicted after every re-drive.
    TravelShort {
        /// The length change measured, in mm.
        measured_mm: f64,
        /// The length change the model predicts, in mm.
        predicted_mm: f64,
        /// The re-drives tried.
        redrives: u32,
        /// The current of the last drive, in mA.
        current_ma: f64,
    },
}

impl std::fmt::Display for GuardFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GuardFailure::NeverTaut { travel_ticks, limit_ticks } => write!(
                f,
                "never taut after {travel_ticks} ticks of spool travel (limit {limit_ticks}): slack, snapped or unhooked"
            ),
            GuardFailure::SpoolDidNotMove { commanded_ticks, moved_ticks, min_motion_ticks } => write!(
                f,
                "spool did not move: commanded {commanded_ticks} ticks, moved {moved_ticks} (less than \
                 {min_motion_ticks}): stalled, latched or blocked"
            ),
            GuardFailure::LimitsTooClose { span_rad, min_span_rad } => write!(
                f,
                "limits closer than plausible: {span_rad:.4} rad of spool travel between the stops, at least \
                 {min_span_rad} rad expected"
            ),
            GuardFailure::TimedOut { elapsed, limit } => {
                write!(f, "time limit: {:.1} s spent, limit {:.1} s", elapsed.as_secs_f64(), limit.as_secs_f64())
            }
            GuardFailure::TravelShort { measured_mm, predicted_mm, redrives, current_ma } => write!(
                f,
                "travel much shorter than predicted: {measured_mm:.2} mm measured vs {predicted_mm:.2} mm predicted \
                 after {redrives} re-drive(s), last at {current_ma:.0} mA: over-tensioned or sticking tendon"
            ),
        }
    }
}

/// Bounds that fail one tendon with a clear reason while the others go on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Guards {
    /// Spool travel without getting taut after which the tendon counts as slack or broken.
    pub max_travel_before_taut_ticks: i64,
    /// Below this the spool counts as not having moved.
    pub min_motion_ticks: i64,
    /// The smallest plausible spool travel between a joint's two stops.
    pub min_limit_span_rad: f64,
    /// Wall-clock limit per tendon.
    pub time_limit: Duration,
}

impl Default for Guards {
    fn default() -> Self {
        Guards {
            max_travel_before_taut_ticks: 2 * i64::from(TICKS_PER_TURN),
            min_motion_ticks: 20,
            min_limit_span_rad: 0.05,
            time_limit: Duration::from_secs(30),
        }
    }
}

impl Guards {
    /// While winding in search of tautness: `travel_ticks` wound so far from the start.
    pub fn check_taut_search(&self, travel_ticks: i64, taut: bool) -> Result<(), GuardFailure> {
        if !taut && travel_ticks.abs() >= self.max_travel_before_taut_ticks {
            return Err(GuardFailure::NeverTaut {
                travel_ticks: travel_ticks.abs(),
                limit_ticks: self.max_travel_before_taut_ticks,
            });
        }
        Ok(())
    }

    /// After a commanded move: did the spool follow at all?
    pub fn check_spool_moved(
        &self,
        commanded_ticks: i64,
        start_ticks: i32,
        end_ticks: i32,
    ) -> Result<(), GuardFailure> {
        let moved_ticks = (i64::from(end_ticks) - i64::from(start_ticks)).abs();
        if commanded_ticks.abs() >= self.min_motion_ticks && moved_ticks < self.min_motion_ticks {
            return Err(GuardFailure::SpoolDidNotMove {
                commanded_ticks,
                moved_ticks,
                min_motion_ticks: self.min_motion_ticks,
            });
        }
        Ok(())
    }

    /// The spool positions at a joint's two stops must be plausibly far apart.
    pub fn check_limit_span(
        &self,
        first_stop_ticks: i32,
        second_stop_ticks: i32,
    ) -> Result<(), GuardFailure> {
        let span_rad =
            (i64::from(second_stop_ticks) - i64::from(first_stop_ticks)).abs() as f64 * RAD_PER_TICK;
        if span_rad < self.min_limit_span_rad {
            return Err(GuardFailure::LimitsTooClose { span_rad, min_span_rad: self.min_limit_span_rad });
        }
        Ok(())
    }

    /// Fails once `elapsed` is past the time limit.
    pub fn check_time(&self, elapsed: Duration) -> Result<(), GuardFailure> {
        if elapsed > self.time_limit {
            return Err(GuardFailure::TimedOut { elapsed, limit: self.time_limit });
        }
        Ok(())
    }
}

/// When a joint's measured travel is much shorter than the model predicts, drive it again
/// at a higher current, a bounded number of times, never above `max_current_ma`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RedrivePolicy {
    /// Travel below this fraction of the predicted counts as short.
    pub short_fraction: f64,
    /// The most re-drives of one joint.
    pub max_redrives: u32,
    /// How much the current rises per re-drive, in mA.
    pub current_step_ma: f64,
    /// The servo's configured current limit: never exceeded.
    pub max_current_ma: f64,
}

impl RedrivePolicy {
    /// Defaults of the reference procedure (25 % short, +50 mA, 3 tries) under a limit.
    pub fn with_max_current(max_current_ma: f64) -> RedrivePolicy {
        RedrivePolicy { short_fraction: 0.75, max_redrives: 3, current_step_ma: 50.0, max_current_ma }
    }
}

/// What to do after a drive to a joint's stop.
#[derive(Clone, Debug, PartialEq)]
pub enum RedriveDecision {
    /// The travel is plausible: use the measurement.
    Accept,
    /// Drive again at `current_ma`; this will be re-drive number `redrive`.
    Redrive {
        /// The re-drive's number (1 for the first).
        redrive: u32,
        /// The current to drive at, in mA.
        current_ma: f64,
    },
    /// Out of attempts (or of current): fail this tendon with the reason.
    GiveUp(GuardFailure),
}

impl RedrivePolicy {
    /// `redrives_done`: how many re-drives already happened for this joint; `current_ma`:
    /// the current of the drive just measured.
    pub fn decide(
        &self,
        redrives_done: u32,
        measured_travel_mm: f64,
        predicted_travel_mm: f64,
        current_ma: f64,
    ) -> RedriveDecision {
        if measured_travel_mm.abs() >= self.short_fraction * predicted_travel_mm.abs() {
            return RedriveDecision::Accept;
        }
        let next_ma = (current_ma + self.current_step_ma).min(self.max_current_ma);
        if redrives_done < self.max_redrives && next_ma > current_ma {
            return RedriveDecision::Redrive { redrive: redrives_done + 1, current_ma: next_ma };
        }
        RedriveDecision::GiveUp(GuardFailure::TravelShort {
            measured_mm: measured_travel_mm,
            predicted_mm: predicted_travel_mm,
            redrives: redrives_done,
            current_ma,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Fixed-seed Gaussian noise.
    use crate::sim::faults::SplitMix64 as Noise;

    /// Points a taut tendon would give: poses spread over `span_mm` of predicted length
    /// change, spool positions from the true parameters, noise on the length.
    fn synthetic(
        seed: u64,
        zero: i32,
        radius_mm: f64,
        direction: Winding,
        sigma_mm: f64,
        n: usize,
    ) -> Vec<CalibPoint> {
        let mut noise = Noise::new(seed);
        let span_mm = 30.0;
        (0..n)
            .map(|i| {
                let dl = -span_mm * i as f64 / (n - 1) as f64;
                let ticks = f64::from(zero) - dl / (direction.sign() * radius_mm * RAD_PER_TICK);
                CalibPoint { ticks: ticks.round() as i32, length_change_mm: dl + noise.gaussian(sigma_mm) }
            })
            .collect()
    }

    #[test]
    fn recovers_radius_direction_and_zero_from_noisy_points() {
        let cases = [
            (1u64, 2113, 6.02, Winding::Positive),
            (2, -180_000, 4.5, Winding::Negative),
            (3, 950_000, 9.8, Winding::Positive),
            (4, 0, 3.0, Winding::Negative),
        ];
        for (seed, zero, radius_mm, direction) in cases {
            let points = synthetic(seed, zero, radius_mm, direction, 0.05, 12);
            let fit = fit_spool(&points).unwrap();
            assert_eq!(fit.direction, direction, "seed {seed}");
            assert!(
                (fit.radius_mm / radius_mm - 1.0).abs() < 0.01,
                "seed {seed}: radius {} vs {radius_mm}",
                fit.radius_mm
            );
            let zero_err_mm =
                (fit.zero_offset_exact_ticks - f64::from(zero)).abs() * radius_mm * RAD_PER_TICK;
            assert!(zero_err_mm < 0.2, "seed {seed}: zero off by {zero_err_mm} mm");
            assert!(
                fit.residual_mm_rms > 0.02 && fit.residual_mm_rms < 0.1,
                "seed {seed}: rms {}",
                fit.residual_mm_rms
            );
            assert_eq!(fit.point_count, 12);

            let fixed = fit_radius_with_zero(&points, zero).unwrap();
            assert!((fixed.radius_mm / radius_mm - 1.0).abs() < 0.01, "seed {seed}: {}", fixed.radius_mm);
            assert_eq!(fixed.zero_offset_ticks, zero);
        }
    }

    #[test]
    fn noiseless_points_fit_exactly() {
        let points = synthetic(9, 5000, 7.0, Winding::Positive, 0.0, 5);
        let fit = fit_spool(&points).unwrap();
        // Only the rounding of ticks remains: under half a tick of length per point.
        assert!(fit.residual_mm_rms < 7.0 * RAD_PER_TICK / 2.0, "{}", fit.residual_mm_rms);
        assert!((fit.radius_mm - 7.0).abs() < 1e-3);
        assert!((fit.predicted_length_change_mm(5000)).abs() < 0.01);
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        assert!(matches!(fit_spool(&[]), Err(CalibError::TooFewPoints { needed: 2, found: 0 })));
        let same =
            [CalibPoint { ticks: 7, length_change_mm: 0.0 }, CalibPoint { ticks: 7, length_change_mm: -3.0 }];
        assert!(matches!(fit_spool(&same), Err(CalibError::NoSpoolMotion { ticks: 7 })));
        assert!(matches!(fit_radius_with_zero(&same, 7), Err(CalibError::NoSpoolMotion { .. })));
        let flat = [
            CalibPoint { ticks: 0, length_change_mm: 1.0 },
            CalibPoint { ticks: 4000, length_change_mm: 1.0 },
        ];
        assert!(matches!(fit_spool(&flat), Err(CalibError::FlatFit { .. })));
        let nan = [
            CalibPoint { ticks: 0, length_change_mm: 0.0 },
            CalibPoint { ticks: 1, length_change_mm: f64::NAN },
        ];
        assert!(matches!(fit_spool(&nan), Err(CalibError::NotFinite { index: 1, .. })));
    }

    #[test]
    fn taut_needs_a_debounced_run_above_threshold() {
        // A spike at 3 (one sample) is ignored; the rise from 7 is confirmed at 9.
        let currents = [5.0, 6.0, 4.0, 90.0, 8.0, 7.0, 9.0, 62.0, -75.0, 80.0, 85.0];
        assert_eq!(detect_taut(&currents, 60.0, 3), Some(TautOnset { first_index: 7, confirmed_index: 9 }));
        assert_eq!(detect_taut(&currents, 60.0, 1), Some(TautOnset { first_index: 3, confirmed_index: 3 }));
        assert_eq!(detect_taut(&currents, 100.0, 1), None);
        assert_eq!(
            detect_taut(&[70.0, f64::NAN, 70.0, 70.0], 60.0, 2),
            Some(TautOnset { first_index: 2, confirmed_index: 3 })
        );
    }

    #[test]
    fn taut_detection_in_a_noisy_ramp() {
        // Current flat near 10 mA, then rising 2 mA per sample from sample 200; noise 5 mA.
        let mut noise = Noise::new(42);
        let series: Vec<f64> =
            (0..400).map(|i| 10.0 + 2.0 * (i as f64 - 200.0).max(0.0) + noise.gaussian(5.0)).collect();
        let onset = detect_taut(&series, 60.0, 5).unwrap();
        // 60 mA is crossed at about sample 225.
        assert!((220..=232).contains(&onset.first_index), "{onset:?}");
        assert_eq!(onset.confirmed_index, onset.first_index + 4);
    }

    #[test]
    fn the_taut_tick_is_found_below_the_threshold_crossing() {
        // Slack at 10 mA until tick 1000, then +0.5 mA per tick; winding towards lower
        // ticks this time, 3 ticks a sample, noise 2 mA.
        let mut noise = Noise::new(7);
        let ticks: Vec<i32> = (0..300).map(|i| 1300 - 3 * i).collect();
        let currents: Vec<f64> = ticks
            .iter()
            .map(|&t| -(10.0 + 0.5 * f64::from((1000 - t).max(0)) + noise.gaussian(2.0)))
            .collect();
        let onset = detect_taut(&currents, 40.0, 3).unwrap();
        let crossing = ticks[onset.first_index];
        assert!(
            (930..=950).contains(&crossing),
            "threshold crossed near 940, not at the taut point: {crossing}"
        );
        let taut = taut_tick(&ticks, &currents, onset).unwrap();
        assert!((taut - 1000.0).abs() < 2.0, "{taut}");
        assert_eq!(taut_tick(&ticks, &currents, TautOnset { first_index: 0, confirmed_index: 2 }), None);
        // A stall after the onset (the spool stops, current saturates) does not bias it.
        let mut stalled_ticks = ticks[..onset.first_index + 40].to_vec();
        let mut stalled_currents = currents[..onset.first_index + 40].to_vec();
        stalled_ticks.extend([*stalled_ticks.last().unwrap(); 50]);
        stalled_currents.extend([-200.0; 50]);
        let taut = taut_tick(&stalled_ticks, &stalled_currents, onset).unwrap();
        assert!((taut - 1000.0).abs() < 2.0, "{taut}");
    }

    #[test]
    fn guards_fail_with_reasons() {
        let g = Guards::default();
        assert!(g.check_taut_search(8000, false).is_ok());
        assert!(g.check_taut_search(9000, true).is_ok());
        let e = g.check_taut_search(-8192, false).unwrap_err();
        assert_eq!(e, GuardFailure::NeverTaut { travel_ticks: 8192, limit_ticks: 8192 });
        // The one wording check of the family: the message names the travel, the limit and the likely causes.
        assert_eq!(
            e.to_string(),
            "never taut after 8192 ticks of spool travel (limit 8192): slack, snapped or unhooked"
        );

        assert!(g.check_spool_moved(500, 100, 580).is_ok());
        assert!(g.check_spool_moved(5, 100, 100).is_ok(), "a tiny command is not a test of motion");
        let e = g.check_spool_moved(500, 100, 103).unwrap_err();
        assert!(matches!(e, GuardFailure::SpoolDidNotMove { moved_ticks: 3, .. }), "{e}");

        assert!(g.check_limit_span(1000, 1100).is_ok());
        let e = g.check_limit_span(1000, 1020).unwrap_err();
        assert!(
            matches!(e, GuardFailure::LimitsTooClose { span_rad, .. } if (span_rad - 20.0 * RAD_PER_TICK).abs() < 1e-12)
        );

        assert!(g.check_time(Duration::from_secs(29)).is_ok());
        assert_eq!(
            g.check_time(Duration::from_secs(31)),
            Err(GuardFailure::TimedOut { elapsed: Duration::from_secs(31), limit: g.time_limit })
        );
    }

    #[test]
    fn short_travel_is_redriven_a_bounded_number_of_times() {
        let p = RedrivePolicy::with_max_current(400.0);
        assert_eq!(p.decide(0, 19.0, 20.0, 250.0), RedriveDecision::Accept);
        assert_eq!(p.decide(0, -16.0, -20.0, 250.0), RedriveDecision::Accept);
        assert_eq!(
            p.decide(0, 10.0, 20.0, 250.0),
            RedriveDecision::Redrive { redrive: 1, current_ma: 300.0 }
        );
        assert_eq!(
            p.decide(2, 10.0, 20.0, 350.0),
            RedriveDecision::Redrive { redrive: 3, current_ma: 400.0 }
        );
        match p.decide(3, 10.0, 20.0, 400.0) {
            RedriveDecision::GiveUp(GuardFailure::TravelShort { redrives: 3, .. }) => {}
            other => panic!("{other:?}"),
        }
        // Capped at the limit, and no re-drive when already at it.
        assert_eq!(p.decide(0, 1.0, 20.0, 380.0), RedriveDecision::Redrive { redrive: 1, current_ma: 400.0 });
        assert!(matches!(p.decide(1, 1.0, 20.0, 400.0), RedriveDecision::GiveUp(_)));
        // Simulate the loop: a tendon that frees up at 350 mA is accepted at the 2nd re-drive.
        let (mut current, mut done) = (250.0, 0);
        let outcome = loop {
            let travel = if current >= 350.0 { 19.5 } else { 9.0 };
            match p.decide(done, travel, 20.0, current) {
                RedriveDecision::Redrive { redrive, current_ma } => (done, current) = (redrive, current_ma),
                other => break other,
            }
        };
        assert_eq!((outcome, done, current), (RedriveDecision::Accept, 2, 350.0));
    }
}
