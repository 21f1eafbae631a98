//! Loop timing: the fixed-rate schedule, and the statistics printed at the end of a move
//! (achieved rate, cycle-time percentiles, missed deadlines).
//!
//! Times are [`Duration`]s on the loop's own [`Clock`] (virtual in the simulator), so the
//! statistics of a simulated run mean the same as those of a real one.

use std::fmt;
use std::time::Duration;

use crate::control::{Clock, ControlError};

fn period_of(rate_hz: f64) -> Result<Duration, ControlError> {
    if rate_hz.is_finite() && rate_hz > 0.0 && 1.0 / rate_hz >= 1e-9 {
        Ok(Duration::from_secs_f64(1.0 / rate_hz))
    } else {
        Err(ControlError::NotPositive { what: "loop rate (Hz)", value: rate_hz })
    }
}

/// The slots of a fixed-rate loop: slot `k` starts at `start + k * period`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FixedRate {
    start: Duration,
    period: Duration,
}

impl FixedRate {
    /// Slots at `rate_hz` from `start`; refuses a rate that is not positive and finite.
    pub fn new(start: Duration, rate_hz: f64) -> Result<Self, ControlError> {
        Ok(Self { start, period: period_of(rate_hz)? })
    }

    /// The time between two slots.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Start of slot `k`; its deadline is the start of slot `k + 1`.
    #[must_use]
    pub fn slot(&self, k: u64) -> Duration {
        let ns = self.period.as_nanos().saturating_mul(u128::from(k));
        let secs = u64::try_from(ns / 1_000_000_000).unwrap_or(u64::MAX);
        let nanos = u32::try_from(ns % 1_000_000_000).unwrap_or(0);
        self.start.saturating_add(Duration::new(secs, nanos))
    }

    /// The first slot starting at or after `now`, with its index: a loop that overran
    /// skips the slots it missed rather than running late ones back to back.
    #[must_use]
    pub fn next_slot(&self, now: Duration) -> (u64, Duration) {
        let since = now.saturating_sub(self.start).as_nanos();
        let p = self.period.as_nanos();
        let k = since.div_ceil(p);
        let k = u64::try_from(k).unwrap_or(u64::MAX);
        (k, self.slot(k))
    }
}

/// Collects each cycle's start, end and deadline.
#[derive(Debug, Clone)]
pub struct LoopTiming {
    period: Duration,
    cycle_ns: Vec<u64>,
    first_start: Option<Duration>,
    last_start: Duration,
    missed: u64,
}

impl LoopTiming {
    /// Statistics for a loop meant to run at `rate_hz`.
    pub fn new(rate_hz: f64) -> Result<Self, ControlError> {
        Ok(Self {
            period: period_of(rate_hz)?,
            cycle_ns: Vec::new(),
            first_start: None,
            last_start: Duration::ZERO,
            missed: 0,
        })
    }

    /// Makes room for `cycles` more cycles, so that recording them does not allocate.
    pub fn reserve(&mut self, cycles: usize) {
        self.cycle_ns.reserve(cycles);
    }

    /// A cycle that started at `start`, finished at `end` and was due by `deadline`.
    pub fn record(&mut self, start: Duration, end: Duration, deadline: Duration) {
        let ns = end.saturating_sub(start).as_nanos();
        self.cycle_ns.push(u64::try_from(ns).unwrap_or(u64::MAX));
        self.first_start.get_or_insert(start);
        self.last_start = start;
        if end > deadline {
            self.missed += 1;
        }
    }

    /// Runs `work` as one cycle timed on `clock`, due by `deadline`.
    pub fn measure<C: Clock + ?Sized, T>(
        &mut self,
        clock: &C,
        deadline: Duration,
        work: impl FnOnce() -> T,
    ) -> T {
        let start = clock.now();
        let out = work();
        self.record(start, clock.now(), deadline);
        out
    }

    /// Cycles measured so far.
    pub fn cycles(&self) -> usize {
        self.cycle_ns.len()
    }

    /// The statistics so far.
    #[must_use]
    pub fn report(&self) -> TimingReport {
        let mut sorted = self.cycle_ns.clone();
        sorted.sort_unstable();
        let pick = |p: f64| percentile_ns(&sorted, p).map(|ns| Duration::from_nanos(ns).as_secs_f64());
        let span_s = self.first_start.map_or(0.0, |f| self.last_start.saturating_sub(f).as_secs_f64());
        let cycles = sorted.len();
        let achieved_rate_hz = (cycles >= 2 && span_s > 0.0).then(|| (cycles - 1) as f64 / span_s);
        TimingReport {
            cycles,
            span_s,
            target_rate_hz: 1.0 / self.period.as_secs_f64(),
            achieved_rate_hz,
            p50_s: pick(50.0),
            p90_s: pick(90.0),
            p99_s: pick(99.0),
            max_s: sorted.last().map(|&ns| Duration::from_nanos(ns).as_secs_f64()),
            missed_deadlines: self.missed,
        }
    }
}

/// Nearest-rank percentile of sorted values: the smallest value with at least `p` % of
/// the values at or below it.
fn percentile_ns(sorted: &[u64], p: f64) -> Option<u64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    Some(sorted[rank.clamp(1, sorted.len()) - 1])
}

/// Loop timing at the end of a move. Cycle time is a cycle's start to the end of its work.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingReport {
    /// Cycles measured.
    pub cycles: usize,
    /// From the first cycle's start to the last one's.
    pub span_s: f64,
    /// The rate the loop was asked for, in Hz.
    pub target_rate_hz: f64,
    /// Cycles per second between the first and last start; `None` under two cycles.
    pub achieved_rate_hz: Option<f64>,
    /// The median cycle time, in seconds; `None` without cycles.
    pub p50_s: Option<f64>,
    /// The 90th-percentile cycle time, in seconds.
    pub p90_s: Option<f64>,
    /// The 99th-percentile cycle time, in seconds.
    pub p99_s: Option<f64>,
    /// The longest cycle time, in seconds.
    pub max_s: Option<f64>,
    /// Cycles whose work ended after their deadline.
    pub missed_deadlines: u64,
}

impl TimingReport {
    /// Achieved rate as a fraction of `limit_hz` (the target, or a wire-time limit).
    #[must_use]
    pub fn ratio_to(&self, limit_hz: f64) -> Option<f64> {
        self.achieved_rate_hz.map(|r| r / limit_hz)
    }
}

impl fmt::Display for TimingReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "loop: {} cycles in {:.3} s", self.cycles, self.span_s)?;
        match self.achieved_rate_hz {
            Some(r) => writeln!(
                f,
                ", {r:.1} Hz achieved of {:.1} Hz target ({:.1} %)",
                self.target_rate_hz,
                100.0 * r / self.target_rate_hz
            )?,
            None => writeln!(f, ", {:.1} Hz target", self.target_rate_hz)?,
        }
        let ms = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |s| format!("{:.3} ms", s * 1e3));
        writeln!(
            f,
            "cycle time: p50 {}, p90 {}, p99 {}, max {}",
            ms(self.p50_s),
            ms(self.p90_s),
            ms(self.p99_s),
            ms(self.max_s)
        )?;
        let share =
            if self.cycles == 0 { 0.0 } else { 100.0 * self.missed_deadlines as f64 / self.cycles as f64 };
        write!(f, "missed deadlines: {} ({share:.1} %)", self.missed_deadlines)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ManualClock;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn percentiles_of_1_to_100_ms_are_the_nearest_ranks() {
        let mut t = LoopTiming::new(10.0).unwrap();
        // Cycle times 1..=100 ms, shuffled, each started on its 100 ms slot.
        for (k, c) in (1..=100u64).map(|c| (c * 37) % 100 + 1).enumerate() {
            let start = ms(100 * k as u64);
            t.record(start, start + ms(c), start + ms(100));
        }
        let r = t.report();
        assert_eq!(r.cycles, 100);
        let close = |a: Option<f64>, b: f64| (a.unwrap() - b).abs() < 1e-12;
        assert!(close(r.p50_s, 0.050) && close(r.p90_s, 0.090) && close(r.p99_s, 0.099));
        assert!(close(r.max_s, 0.100));
        assert_eq!(r.missed_deadlines, 0, "100 ms of work in a 100 ms slot meets its deadline");
        assert!((r.achieved_rate_hz.unwrap() - 10.0).abs() < 1e-9);
        assert!((r.span_s - 9.9).abs() < 1e-9);
    }

    #[test]
    fn overruns_count_as_missed_deadlines_and_lower_the_achieved_rate() {
        let clock = ManualClock::new(ms(0));
        let rate = FixedRate::new(clock.now(), 100.0).unwrap();
        let mut timing = LoopTiming::new(100.0).unwrap();
        // Work of 4 ms per cycle, except every tenth cycle takes 25 ms.
        let mut k = 0;
        for cycle in 0..50u64 {
            let deadline = rate.slot(k + 1);
            timing.measure(&clock, deadline, || clock.advance(ms(if cycle % 10 == 9 { 25 } else { 4 })));
            let (next, at) = rate.next_slot(clock.now());
            assert!(at >= clock.now());
            clock.set(at);
            k = next;
        }
        let r = timing.report();
        assert_eq!(r.cycles, 50);
        assert_eq!(r.missed_deadlines, 5);
        // Each 25 ms cycle costs 3 slots: 45 one-slot cycles and 5 three-slot ones.
        let expected_span_s = (45.0 + 15.0 - 3.0) * 0.01; // the last cycle's slots are not in the span
        assert!((r.span_s - expected_span_s).abs() < 1e-9, "{}", r.span_s);
        assert!((r.achieved_rate_hz.unwrap() - 49.0 / expected_span_s).abs() < 1e-6);
        assert!(r.ratio_to(100.0).unwrap() < 0.9);
        assert!((r.p50_s.unwrap() - 0.004).abs() < 1e-12);
        assert!((r.p90_s.unwrap() - 0.004).abs() < 1e-12);
        assert!((r.p99_s.unwrap() - 0.025).abs() < 1e-12);
    }

    #[test]
    fn the_schedule_skips_slots_it_missed() {
        let r = FixedRate::new(ms(1000), 250.0).unwrap();
        assert_eq!(r.period(), ms(4));
        assert_eq!(r.slot(3), ms(1012));
        assert_eq!(r.slot(5_000_000_000), ms(1000) + Duration::from_secs(20_000_000), "past u32 slots");
        assert_eq!(r.next_slot(ms(1000)), (0, ms(1000)));
        assert_eq!(r.next_slot(ms(1001)), (1, ms(1004)));
        assert_eq!(r.next_slot(ms(1004)), (1, ms(1004)));
        assert_eq!(r.next_slot(ms(1013)), (4, ms(1016)));
        assert_eq!(r.next_slot(ms(10)), (0, ms(1000)), "before the start: the first slot");
        for bad in [0.0, -5.0, f64::NAN, f64::INFINITY] {
            assert!(FixedRate::new(ms(0), bad).is_err());
            assert!(LoopTiming::new(bad).is_err());
        }
    }

    #[test]
    fn the_report_reads_as_a_summary_of_the_move() {
        let mut t = LoopTiming::new(200.0).unwrap();
        for k in 0..4u64 {
            let start = ms(5 * k);
            let work = if k == 2 { ms(6) } else { Duration::from_micros(1500) };
            t.record(start, start + work, start + ms(5));
        }
        assert_eq!(
            t.report().to_string(),
            "loop: 4 cycles in 0.015 s, 200.0 Hz achieved of 200.0 Hz target (100.0 %)\n\
             cycle time: p50 1.500 ms, p90 6.000 ms, p99 6.000 ms, max 6.000 ms\n\
             missed deadlines: 1 (25.0 %)"
        );
        let empty = LoopTiming::new(100.0).unwrap().report();
        assert_eq!(empty.achieved_rate_hz, None);
        assert_eq!(
            empty.to_string(),
            "loop: 0 cycles in 0.000 s, 100.0 Hz target\ncycle time: p50 -, p90 -, p99 -, max -\nmissed deadlines: 0 (0.0 %)"
        );
    }
}
