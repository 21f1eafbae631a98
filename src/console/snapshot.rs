//! The live state as the loop's observer leaves it each cycle: buffers sized once, copied
//! into (no allocation per cycle), read by the server to build `state` messages.

use crate::control::run::CycleView;
use crate::spool::SpoolMap;

use super::protocol::LoopStats;

/// Cycle periods kept for the loop statistics.
pub const PERIODS_KEPT: usize = 512;

/// The loop's latest cycle.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Loop time since the console's first run (s).
    pub t_s: f64,
    /// Cycles since the console started.
    pub cycles: u64,
    /// Joint targets after the limits (rad).
    pub target_rad: Vec<f64>,
    /// Joint estimate (rad).
    pub estimated_rad: Vec<f64>,
    /// Commanded tendon lengths (mm).
    pub commanded_mm: Vec<f64>,
    /// Tendon lengths from the spools (mm).
    pub estimated_mm: Vec<f64>,
    /// Tensions (N).
    pub tension_n: Vec<f64>,
    /// Currents (mA; NaN: no reading).
    pub current_ma: Vec<f64>,
    /// Whether any cycle has been seen.
    pub live: bool,
    periods_ms: Box<[f64; PERIODS_KEPT]>,
    periods_next: usize,
    periods_len: usize,
    /// The loop time at the start of the run now going (s).
    run_origin_s: f64,
    last_time_s: Option<f64>,
}

impl Snapshot {
    /// Buffers for a hand at `rest_rad`, its tendons at `rest_mm` (until the first cycle).
    pub fn new(rest_rad: &[f64], rest_mm: &[f64]) -> Snapshot {
        let tendons = rest_mm.len();
        Snapshot {
            t_s: 0.0,
            cycles: 0,
            target_rad: rest_rad.to_vec(),
            estimated_rad: rest_rad.to_vec(),
            commanded_mm: rest_mm.to_vec(),
            estimated_mm: rest_mm.to_vec(),
            tension_n: vec![0.0; tendons],
            current_ma: vec![f64::NAN; tendons],
            live: false,
            periods_ms: Box::new([0.0; PERIODS_KEPT]),
            periods_next: 0,
            periods_len: 0,
            run_origin_s: 0.0,
            last_time_s: None,
        }
    }

    /// A new run starts: its times count on from the last one's.
    pub fn begin_run(&mut self) {
        self.run_origin_s = self.t_s;
        self.last_time_s = None;
    }

    /// One cycle, as the observer sees it (`spools`: the loop's spool maps, tendon order).
    pub fn record(&mut self, v: &CycleView<'_>, spools: &[SpoolMap]) {
        let t_s = self.run_origin_s + v.time_s;
        if let Some(last) = self.last_time_s {
            self.periods_ms[self.periods_next] = (v.time_s - last) * 1e3;
            self.periods_next = (self.periods_next + 1) % PERIODS_KEPT;
            self.periods_len = (self.periods_len + 1).min(PERIODS_KEPT);
        }
        self.last_time_s = Some(v.time_s);
        self.t_s = t_s;
        self.cycles += 1;
        self.live = true;
        self.target_rad.copy_from_slice(v.target_rad);
        self.estimated_rad.copy_from_slice(v.estimated_rad);
        self.tension_n.copy_from_slice(v.tension_n);
        for (i, s) in spools.iter().enumerate() {
            self.commanded_mm[i] = s.available_string_length_mm(v.commanded_ticks[i]);
            if let Some(t) = v.measured_ticks[i] {
                self.estimated_mm[i] = s.available_string_length_mm(t);
            }
            self.current_ma[i] = v.current_ma[i].unwrap_or(f64::NAN);
        }
    }

    /// Rate and cycle-period percentiles over the last cycles.
    pub fn loop_stats(&self) -> LoopStats {
        let n = self.periods_len;
        if n == 0 {
            return LoopStats { cycles: self.cycles, ..LoopStats::default() };
        }
        let mut p: Vec<f64> = self.periods_ms[..n.min(PERIODS_KEPT)].to_vec();
        if n < PERIODS_KEPT {
            p.truncate(n);
        }
        p.sort_by(f64::total_cmp);
        let mean = p.iter().sum::<f64>() / p.len() as f64;
        let at = |q: f64| p[((q * (p.len() - 1) as f64).round() as usize).min(p.len() - 1)];
        LoopStats {
            rate_hz: if mean > 0.0 { 1e3 / mean } else { 0.0 },
            p50_ms: at(0.5),
            p99_ms: at(0.99),
            cycles: self.cycles,
        }
    }
}
