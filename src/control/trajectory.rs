//! Minimum-jerk trajectories in joint space: one segment between two joint vectors, and
//! sequences of segments (moves and holds) such as the press/release strokes of typing.
//!
//! A minimum-jerk move follows `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` with `τ = t / T`: it starts and
//! ends at rest (zero velocity and acceleration), never overshoots, and peaks at
//! `1.875 · distance / T` halfway through. Times are seconds from the start of the
//! trajectory, so the same trajectory can be sampled on a virtual or a wall clock.

use crate::control::ControlError;

/// Position, velocity and acceleration of every joint at one instant.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointSample {
    /// Every joint's angle, in radians.
    pub position_rad: Vec<f64>,
    /// Every joint's velocity, in rad/s.
    pub velocity_rad_s: Vec<f64>,
    /// Every joint's acceleration, in rad/s².
    pub acceleration_rad_s2: Vec<f64>,
}

impl JointSample {
    fn resize(&mut self, len: usize) {
        self.position_rad.resize(len, 0.0);
        self.velocity_rad_s.resize(len, 0.0);
        self.acceleration_rad_s2.resize(len, 0.0);
    }
}

/// The normalised minimum-jerk profile at `tau` in [0, 1]: (s, ds/dτ, d²s/dτ²).
/// `tau` outside [0, 1] is clamped (at rest at either end).
#[must_use]
pub fn min_jerk_profile(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let t3 = t2 * t;
    let s = t3 * (10.0 - 15.0 * t + 6.0 * t2);
    let ds = 30.0 * t2 * (1.0 - 2.0 * t + t2);
    let dds = 60.0 * t * (1.0 - 3.0 * t + 2.0 * t2);
    (s, ds, dds)
}

/// Peak speed of a minimum-jerk move over `distance` in `duration_s`, as a factor of the
/// mean speed.
pub const PEAK_SPEED_FACTOR: f64 = 1.875;

/// The shortest duration for which a minimum-jerk move over `distance` stays within
/// `max_speed` (same unit per second).
#[must_use]
pub fn duration_for_peak_speed(distance: f64, max_speed: f64) -> f64 {
    PEAK_SPEED_FACTOR * distance.abs() / max_speed
}

fn check_finite(what: &'static str, values: &[f64]) -> Result<(), ControlError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(ControlError::NotFinite { what, name: format!("joint {i}"), value: values[i] }),
        None => Ok(()),
    }
}

fn check_duration(duration_s: f64) -> Result<(), ControlError> {
    if duration_s.is_finite() && duration_s > 0.0 {
        Ok(())
    } else {
        Err(ControlError::NotPositive { what: "segment duration (s)", value: duration_s })
    }
}

/// One minimum-jerk move from `start_rad` to `end_rad` over `duration_s`.
#[derive(Debug, Clone, PartialEq)]
pub struct MinimumJerk {
    start_rad: Vec<f64>,
    end_rad: Vec<f64>,
    duration_s: f64,
}

impl MinimumJerk {
    /// A move between two joint vectors of equal length, finite values, positive duration.
    pub fn new(start_rad: Vec<f64>, end_rad: Vec<f64>, duration_s: f64) -> Result<Self, ControlError> {
        if start_rad.len() != end_rad.len() {
            return Err(ControlError::LengthMismatch {
                what: "minimum-jerk end joints",
                expected: start_rad.len(),
                actual: end_rad.len(),
            });
        }
        check_finite("start joint angle", &start_rad)?;
        check_finite("end joint angle", &end_rad)?;
        check_duration(duration_s)?;
        Ok(Self { start_rad, end_rad, duration_s })
    }

    /// The joint angles it starts at, in radians.
    pub fn start_rad(&self) -> &[f64] {
        &self.start_rad
    }

    /// The joint angles it ends at, in radians.
    pub fn end_rad(&self) -> &[f64] {
        &self.end_rad
    }

    /// How long it lasts, in seconds.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The state at `t_s` seconds after the start (clamped to [0, duration]), in `out`'s
    /// buffers (no allocation once sized); [`Trajectory::sample`] gives a new one.
    pub fn sample_into(&self, t_s: f64, out: &mut JointSample) {
        let (s, ds, dds) = min_jerk_profile(t_s / self.duration_s);
        let inv_t = 1.0 / self.duration_s;
        out.resize(self.start_rad.len());
        for (i, (a, b)) in self.start_rad.iter().zip(&self.end_rad).enumerate() {
            let d = b - a;
            out.position_rad[i] = a + d * s;
            out.velocity_rad_s[i] = d * ds * inv_t;
            out.acceleration_rad_s2[i] = d * dds * inv_t * inv_t;
        }
        if t_s >= self.duration_s {
            // Land exactly on the target, whatever the rounding of `a + d * 1.0`.
            out.position_rad.copy_from_slice(&self.end_rad);
        }
    }
}

/// What a segment of a [`Trajectory`] does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentKind {
    /// A minimum-jerk move to new joint angles.
    Move,
    /// Standing still (e.g. a key held down).
    Hold,
}

/// One segment of a [`Trajectory`], with a label for reports ("press h").
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// A move or a hold.
    pub kind: SegmentKind,
    /// What it is for, in reports (`"press h"`).
    pub label: String,
    /// When it starts, in seconds from the trajectory's start.
    pub start_s: f64,
    /// Its motion (a hold is a move to where it starts).
    pub motion: MinimumJerk,
}

/// A sequence of minimum-jerk moves and holds, each starting where the last one ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    start_rad: Vec<f64>,
    segments: Vec<Segment>,
    duration_s: f64,
}

impl Trajectory {
    /// An empty trajectory resting at `start_rad`.
    pub fn new(start_rad: Vec<f64>) -> Result<Self, ControlError> {
        check_finite("start joint angle", &start_rad)?;
        Ok(Self { start_rad, segments: Vec::new(), duration_s: 0.0 })
    }

    /// Joint angles at the end of the trajectory so far.
    pub fn end_rad(&self) -> &[f64] {
        self.segments.last().map_or(&self.start_rad, |s| s.motion.end_rad())
    }

    /// Appends a minimum-jerk move to `target_rad` lasting `duration_s`.
    pub fn move_to(
        &mut self,
        target_rad: Vec<f64>,
        duration_s: f64,
        label: impl Into<String>,
    ) -> Result<&mut Self, ControlError> {
        let motion = MinimumJerk::new(self.end_rad().to_vec(), target_rad, duration_s)?;
        self.push(SegmentKind::Move, label.into(), motion);
        Ok(self)
    }

    /// Appends a hold at the present end position lasting `duration_s`.
    pub fn hold(&mut self, duration_s: f64, label: impl Into<String>) -> Result<&mut Self, ControlError> {
        let here = self.end_rad().to_vec();
        let motion = MinimumJerk::new(here.clone(), here, duration_s)?;
        self.push(SegmentKind::Hold, label.into(), motion);
        Ok(self)
    }

    fn push(&mut self, kind: SegmentKind, label: String, motion: MinimumJerk) {
        let start_s = self.duration_s;
        self.duration_s += motion.duration_s();
        self.segments.push(Segment { kind, label, start_s, motion });
    }

    /// The segments, in order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The whole trajectory's length, in seconds.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// How many joints each sample has.
    pub fn joint_count(&self) -> usize {
        self.start_rad.len()
    }

    /// Index of the segment running at `t_s` (a boundary belongs to the later segment;
    /// past the end, the last one). `None` for an empty trajectory.
    #[must_use]
    pub fn segment_at(&self, t_s: f64) -> Option<usize> {
        if self.segments.is_empty() {
            return None;
        }
        let after = self.segments.partition_point(|s| s.start_s <= t_s);
        Some(after.saturating_sub(1))
    }

    /// The state at `t_s` seconds from the start; before the start and after the end the
    /// joints rest at the first and last positions.
    #[must_use]
    pub fn sample(&self, t_s: f64) -> JointSample {
        let mut out = JointSample::default();
        self.sample_into(t_s, &mut out);
        out
    }

    /// As [`Self::sample`], reusing `out`'s buffers.
    pub fn sample_into(&self, t_s: f64, out: &mut JointSample) {
        match self.segment_at(t_s) {
            None => {
                out.resize(self.start_rad.len());
                out.position_rad.copy_from_slice(&self.start_rad);
                out.velocity_rad_s.fill(0.0);
                out.acceleration_rad_s2.fill(0.0);
            }
            Some(i) => {
                let seg = &self.segments[i];
                seg.motion.sample_into(t_s - seg.start_s, out);
            }
        }
    }

    /// Samples at a fixed rate from 0 to the end: `t_k = k / rate_hz`, the last sample
    /// exactly at the end (so it lands on the final target).
    pub fn sample_times(&self, rate_hz: f64) -> Result<SampleTimes, ControlError> {
        SampleTimes::new(self.duration_s, rate_hz)
    }
}

/// The sample times of a fixed-rate loop over a duration (see [`Trajectory::sample_times`]).
#[derive(Debug, Clone)]
pub struct SampleTimes {
    period_s: f64,
    duration_s: f64,
    next: u64,
    count: u64,
}

impl SampleTimes {
    /// The sample times over `duration_s` at `rate_hz`; refuses a rate that is not positive or a negative
    /// duration.
    pub fn new(duration_s: f64, rate_hz: f64) -> Result<Self, ControlError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(ControlError::NotPositive { what: "sample rate (Hz)", value: rate_hz });
        }
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(ControlError::NotPositive { what: "trajectory duration (s)", value: duration_s });
        }
        let period_s = 1.0 / rate_hz;
        // Steps to cover the duration, tolerant of rounding (2.0 s at 100 Hz is 200 steps).
        let steps = (duration_s * rate_hz - 1e-9).ceil().max(0.0) as u64;
        Ok(Self { period_s, duration_s, next: 0, count: steps + 1 })
    }
}

impl Iterator for SampleTimes {
    type Item = f64;

    fn next(&mut self) -> Option<f64> {
        if self.next >= self.count {
            return None;
        }
        let t = (self.next as f64 * self.period_s).min(self.duration_s);
        self.next += 1;
        Some(t)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = (self.count - self.next) as usize;
        (left, Some(left))
    }
}

impl ExactSizeIterator for SampleTimes {}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// A move's state at `t_s`, as a new sample.
    trait Sampled {
        fn sample(&self, t_s: f64) -> JointSample;
    }

    impl Sampled for MinimumJerk {
        fn sample(&self, t_s: f64) -> JointSample {
            let mut out = JointSample::default();
            self.sample_into(t_s, &mut out);
            out
        }
    }

    fn two_joint_move() -> MinimumJerk {
        MinimumJerk::new(vec![0.1, -0.4], vec![1.3, 0.2], 0.8).unwrap()
    }

    #[test]
    fn a_move_starts_and_ends_at_rest_on_its_endpoints() {
        let m = two_joint_move();
        let s0 = m.sample(0.0);
        let s1 = m.sample(0.8);
        assert_eq!(s0.position_rad, vec![0.1, -0.4]);
        assert_eq!(s1.position_rad, vec![1.3, 0.2]);
        for s in [&s0, &s1] {
            assert!(s.velocity_rad_s.iter().all(|v| v.abs() < 1e-12), "{s:?}");
            assert!(s.acceleration_rad_s2.iter().all(|a| a.abs() < 1e-9), "{s:?}");
        }
        // Outside the move the joints rest at the ends.
        assert_eq!(m.sample(-1.0).position_rad, s0.position_rad);
        assert_eq!(m.sample(5.0).position_rad, s1.position_rad);
        assert_eq!(m.sample(5.0).velocity_rad_s, vec![0.0, 0.0]);
    }

    #[test]
    fn a_move_is_point_symmetric_about_its_midpoint() {
        let m = two_joint_move();
        let mid = m.sample(0.4);
        assert!(close(mid.position_rad[0], 0.7, 1e-12), "{mid:?}");
        assert!(close(mid.position_rad[1], -0.1, 1e-12), "{mid:?}");
        for k in 0..=40 {
            let t = 0.8 * k as f64 / 40.0;
            let a = m.sample(t);
            let b = m.sample(0.8 - t);
            for j in 0..2 {
                let (s, e) = (m.start_rad()[j], m.end_rad()[j]);
                assert!(close(a.position_rad[j] - s, e - b.position_rad[j], 1e-12));
                assert!(close(a.velocity_rad_s[j], b.velocity_rad_s[j], 1e-12));
                assert!(close(a.acceleration_rad_s2[j], -b.acceleration_rad_s2[j], 1e-9));
            }
        }
    }

    #[test]
    fn peak_velocity_is_1_875_times_distance_over_duration_at_the_midpoint() {
        let m = MinimumJerk::new(vec![0.0], vec![0.9], 1.5).unwrap();
        let (mut peak, mut peak_t) = (0.0, 0.0);
        for k in 0..=3000 {
            let t = 1.5 * k as f64 / 3000.0;
            let v = m.sample(t).velocity_rad_s[0];
            if v > peak {
                (peak, peak_t) = (v, t);
            }
        }
        assert!(close(peak, 1.875 * 0.9 / 1.5, 1e-9), "peak {peak}");
        assert!(close(peak_t, 0.75, 1e-9), "at {peak_t}");
        assert!(close(duration_for_peak_speed(0.9, peak), 1.5, 1e-9));
    }

    #[test]
    fn velocity_and_acceleration_are_the_derivatives_of_position() {
        let m = two_joint_move();
        let h = 1e-6;
        for k in 1..20 {
            let t = 0.8 * k as f64 / 20.0;
            let (a, b, c) = (m.sample(t - h), m.sample(t), m.sample(t + h));
            for j in 0..2 {
                let v = (c.position_rad[j] - a.position_rad[j]) / (2.0 * h);
                let acc = (c.velocity_rad_s[j] - a.velocity_rad_s[j]) / (2.0 * h);
                assert!(close(v, b.velocity_rad_s[j], 1e-6), "t {t} j {j}: {v} vs {}", b.velocity_rad_s[j]);
                assert!(close(acc, b.acceleration_rad_s2[j], 1e-4));
            }
        }
    }

    #[test]
    fn bad_moves_are_refused_with_the_evidence() {
        let err = MinimumJerk::new(vec![0.0, 1.0], vec![0.0], 1.0).unwrap_err();
        assert!(matches!(err, ControlError::LengthMismatch { expected: 2, actual: 1, .. }), "{err}");
        let err = MinimumJerk::new(vec![0.0], vec![f64::NAN], 1.0).unwrap_err();
        assert!(matches!(err, ControlError::NotFinite { .. }), "{err}");
        for d in [0.0, -1.0, f64::INFINITY, f64::NAN] {
            let err = MinimumJerk::new(vec![0.0], vec![1.0], d).unwrap_err();
            assert!(matches!(err, ControlError::NotPositive { .. }), "{d}: {err}");
        }
    }

    fn press_release() -> Trajectory {
        let mut t = Trajectory::new(vec![0.0, 0.0]).unwrap();
        t.move_to(vec![0.2, 0.3], 0.5, "approach")
            .unwrap()
            .move_to(vec![0.5, 0.6], 0.2, "press")
            .unwrap()
            .hold(0.1, "hold")
            .unwrap()
            .move_to(vec![0.2, 0.3], 0.2, "release")
            .unwrap();
        t
    }

    #[test]
    fn a_sequence_is_continuous_and_at_rest_at_every_boundary() {
        let t = press_release();
        assert!(close(t.duration_s(), 1.0, 1e-12));
        let ends = [(0.5, [0.2, 0.3]), (0.7, [0.5, 0.6]), (0.8, [0.5, 0.6]), (1.0, [0.2, 0.3])];
        for (at, expect) in ends {
            for eps in [-1e-9, 0.0, 1e-9] {
                let s = t.sample(at + eps);
                for (j, want) in expect.iter().enumerate() {
                    assert!(close(s.position_rad[j], *want, 1e-6), "t {at}{eps:+}: {s:?}");
                    assert!(s.velocity_rad_s[j].abs() < 1e-4, "t {at}{eps:+}: {s:?}");
                }
            }
        }
        let labels: Vec<_> = t.segments().iter().map(|s| s.label.as_str()).collect();
        assert_eq!(labels, ["approach", "press", "hold", "release"]);
        assert_eq!(t.segments()[2].kind, SegmentKind::Hold);
        assert_eq!(t.segment_at(0.0), Some(0));
        assert_eq!(t.segment_at(0.6), Some(1));
        assert_eq!(t.segment_at(0.75), Some(2));
        assert_eq!(t.segment_at(0.7), Some(2), "a boundary belongs to the later segment");
        assert_eq!(t.segment_at(9.0), Some(3));
        assert_eq!(t.end_rad(), &[0.2, 0.3]);
    }

    #[test]
    fn an_empty_trajectory_rests_at_its_start() {
        let t = Trajectory::new(vec![0.4, -0.1]).unwrap();
        assert_eq!(t.segment_at(0.0), None);
        let s = t.sample(3.0);
        assert_eq!(s.position_rad, vec![0.4, -0.1]);
        assert_eq!(s.velocity_rad_s, vec![0.0, 0.0]);
        assert_eq!(t.sample_times(100.0).unwrap().collect::<Vec<_>>(), vec![0.0]);
    }

    #[test]
    fn a_failed_append_leaves_the_trajectory_unchanged() {
        let mut t = press_release();
        let before = t.clone();
        assert!(t.move_to(vec![1.0], 0.5, "wrong length").is_err());
        assert!(t.hold(-0.5, "negative").is_err());
        assert_eq!(t, before);
    }

    #[test]
    fn fixed_rate_samples_cover_the_trajectory_and_end_on_it() {
        let t = press_release();
        let times: Vec<f64> = t.sample_times(100.0).unwrap().collect();
        assert_eq!(times.len(), 101);
        assert_eq!(times[0], 0.0);
        assert!(close(times[37], 0.37, 1e-12));
        assert_eq!(*times.last().unwrap(), t.duration_s());
        // A duration off the grid: the last step is short and lands on the end.
        let odd: Vec<f64> = SampleTimes::new(0.255, 100.0).unwrap().collect();
        assert_eq!(odd.len(), 27);
        assert!(close(odd[25], 0.25, 1e-12));
        assert_eq!(odd[26], 0.255);
        assert!(SampleTimes::new(1.0, 0.0).is_err());
        assert!(SampleTimes::new(-1.0, 10.0).is_err());
    }

    proptest! {
        #[test]
        fn a_move_never_leaves_the_span_of_its_endpoints(
            a in -3.0f64..3.0, b in -3.0f64..3.0, d in 0.01f64..5.0, f in 0.0f64..1.0,
        ) {
            let m = MinimumJerk::new(vec![a], vec![b], d).unwrap();
            let s = m.sample(f * d);
            let (lo, hi) = (a.min(b), a.max(b));
            prop_assert!(s.position_rad[0] >= lo - 1e-12 && s.position_rad[0] <= hi + 1e-12);
            prop_assert!(s.velocity_rad_s[0] * (b - a) >= -1e-12, "never moves backwards");
            prop_assert!(s.velocity_rad_s[0].abs() <= PEAK_SPEED_FACTOR * (b - a).abs() / d + 1e-9);
        }
    }
}
