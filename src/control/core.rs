//! The control core: one cycle's computation with no I/O.
//!
//! Scope: from a trajectory sample to the goals the servos get (joint limits applied once,
//! the pretensioned forward solve, the tendon length limits, the spool map, the first
//! move's take-up), and from the servos' readings to the joint and tension estimate and
//! the fault policy's decision. Its state (the estimate, the fault policy's counters, the
//! limiters, the take-up, the spools held at zero current) is in [`ControlCore`]; what the
//! bus brings in is a [`Readings`], what goes out a [`Command`]. The runner
//! ([`crate::control::run::Controller`]) owns the bus: the fixed rate, the pipelining,
//! watchdogs, reboots and the safe state.
//!
//! Nothing here allocates once the buffers have grown (the loop's steady state).

use std::time::Duration;

use crate::control::fault::{
    Decision, FaultMonitor, HardwareErrorStatus, ServoGuard, ServoReading, ServoStatus,
};
use crate::control::notices::Notices;
use crate::control::run::LoopOptions;
use crate::control::safety::{
    AbductionConstraint, Clamped, Coupling, JointLimiter, LengthLimiter, Limiter, NamedRange,
};
use crate::control::trajectory::{self, JointSample, Trajectory};
use crate::control::ControlError;
use crate::dynamixel::control_table::Model;
use crate::hand::Hand;
use crate::solve::{
    self, Equilibrium, Pretension, PretensionedLengths, SimultaneousMode, SimultaneousOptions,
};
use crate::spool::{LengthLimits, SpoolMap};

/// One servo as the loop drives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoSetup {
    /// The servo ID on the bus.
    pub id: u8,
    /// The model it reported.
    pub model: Model,
    /// Firmware version from its ping reply; `None` in Protocol 1.0.
    pub firmware_version: Option<u8>,
    /// Its Current Limit, as read at start (mA).
    pub current_limit_ma: f64,
    /// The Goal Current it is driven with (mA), at most its Current Limit.
    pub goal_current_ma: f64,
    /// Its Temperature Limit, as read at start (°C).
    pub temperature_limit_c: f64,
    /// Spool ticks to tendon length for this servo's tendon.
    pub spool: SpoolMap,
    /// Whether the spool map came from calibration.
    pub calibrated: bool,
}

/// What the servos said in one cycle, one entry per servo (tendon order). Ticks are in the
/// calibration's frame of turns (the runner adds the turns a servo lost).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Readings {
    /// Present position; `None`: no (or a short) reply this cycle.
    pub ticks: Vec<Option<i32>>,
    /// Present current (mA); `None` as `ticks`.
    pub current_ma: Vec<Option<f64>>,
    /// Present velocity of the spool (rad/s).
    pub speed_rad_s: Vec<f64>,
    /// When the last good reply came (transport clock).
    pub read_at: Vec<Option<Duration>>,
    /// Hardware Error Status (read when a reply raises its alert bit; 0 otherwise).
    pub hardware_error: Vec<u8>,
    /// Present temperature (degrees C), read one servo per cycle and for alerting or
    /// cooling ones.
    pub temperature_c: Vec<f64>,
}

impl Readings {
    /// Nothing read yet from `servos` servos.
    pub fn new(servos: usize) -> Self {
        Readings {
            ticks: vec![None; servos],
            current_ma: vec![None; servos],
            speed_rad_s: vec![0.0; servos],
            read_at: vec![None; servos],
            hardware_error: vec![0; servos],
            temperature_c: vec![0.0; servos],
        }
    }

    /// Servo `i` did not answer this cycle.
    pub fn lost(&mut self, i: usize) {
        self.ticks[i] = None;
        self.current_ma[i] = None;
    }
}

/// One cycle's command: what the servos are sent. Buffers are reused from cycle to cycle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Command {
    /// Joint targets after the limits (rad).
    pub target_rad: Vec<f64>,
    /// Goal positions (ticks, calibration frame), one per servo.
    pub goal_ticks: Vec<i32>,
    /// Tendons the plan of this target lets go slack: no slack fault for them.
    pub planned_slack: Vec<bool>,
    /// Whether the hand moves fast enough (or winds in slack) that the slack and
    /// following checks wait.
    pub moving: bool,
}

impl Command {
    /// A command holding every spool at `goal_ticks` and the joints at `target_rad`.
    pub fn holding(target_rad: Vec<f64>, goal_ticks: Vec<i32>) -> Self {
        let planned_slack = vec![false; goal_ticks.len()];
        Command { target_rad, goal_ticks, planned_slack, moving: false }
    }
}

/// Peak string speed of the take-up (mm/s).
pub const TAKE_UP_MM_PER_S: f64 = 20.0;
/// Less than this much string (mm) between a spool and its first goal needs no take-up.
pub const TAKE_UP_MIN_MM: f64 = 0.5;
/// Below this a spool counts as standing still (about 2 rpm, 8 velocity units).
const STUCK_BELOW_RAD_S: f64 = 0.2;
/// How much more than a spool pulls at the end of a move its pose hold allows.
const POSE_HOLD_MARGIN: f64 = 1.25;
/// String left over a tendon the plan lets go slack (mm): clear of the path, not so much
/// that taking it up again is slow.
const PLANNED_SLACK_MM: f64 = 1.0;
/// Ticks of stretch above the slack check's threshold that a tendon the plan leaves
/// pulling keeps at least: a joint 20 % softer than the hand file's, a tick of goal
/// rounding and the servo's dead band each take about one off, so a pose planned with
/// a tendon a tick above slack (the interossei of a fist) faults where the hand is fine.
const TAUT_MARGIN_TICKS: f64 = 4.0;
/// String a lost muscle's spool leaves beyond the longest path its chain can give the
/// tendon (mm): slack at every pose whatever the other tendons do, with room for a spool's
/// calibration error; no more, so the loose string stays in the spool's groove and is
/// quickly taken up again when the muscle is switched back on.
pub const LOST_SLACK_MM: f64 = 5.0;

/// Tensions off the spring model's by more than this RMS (N) over a chain start the search
/// for gained slack ([`ControlCore::gained_slack`]).
pub const CREEP_TENSION_RMS_N: f64 = 0.8;
/// The most gained slack searched for (mm).
pub const CREEP_SEARCH_MM: f64 = 8.0;
/// Gained slack above this (mm of string) is said: a calibrated zero is good to about
/// 0.2 mm, and ORCA's tendons gained 10-20 degrees of spool (1.5-3 mm on an 8 mm spool)
/// within an hour.
pub const CREEP_NOTICE_MM: f64 = 0.5;

/// A tendon that seems to have gained slack since its calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct GainedSlack {
    /// The tendon.
    pub tendon: String,
    /// Its spool's servo.
    pub id: u8,
    /// String its spool leaves out beyond what the calibration says (mm).
    pub gained_mm: f64,
    /// The same in the spool's ticks.
    pub ticks: i64,
    /// The chain's tensions off the model's (RMS, N): as calibrated, and with the slack.
    pub tensions_rms_n: (f64, f64),
    /// The tendon read slack: it has gained at least this much.
    pub at_least: bool,
}

impl std::fmt::Display for GainedSlack {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "tendon {} (servo {}) seems to have gained {}{:.1} mm of slack since calibration ({} ticks of its spool; \
             the tensions are {:.1} N RMS off the model's, {:.1} N with it): {}",
            self.tendon,
            self.id,
            if self.at_least { "at least " } else { "" },
            self.gained_mm,
            self.ticks,
            self.tensions_rms_n.0,
            self.tensions_rms_n.1,
            if self.at_least {
                "re-zero with `tendon calibrate --quick` (it measures how much), or re-tension it"
            } else {
                "re-tension it by that much, or re-zero with `tendon calibrate --quick`"
            }
        )
    }
}

/// The first move's take-up of slack string: a spool that starts with its tendon slack
/// (after a calibration, which leaves every spool a few mm short of taut, or a hand put
/// down) is wound to its first goal along a minimum-jerk ramp in ticks instead of one
/// step, which would run its current into the limit (read as tension above the limit)
/// and trip the slack check while the string is still loose.
#[derive(Debug, Clone)]
struct TakeUp {
    from_ticks: Vec<i32>,
    /// Set at the first command: long enough for the largest take-up at
    /// [`TAKE_UP_MM_PER_S`] peak; zero when no spool has more than [`TAKE_UP_MIN_MM`] to go.
    duration_s: Option<f64>,
}

/// The loop's pure state: limits, spool maps, fault policy, estimate.
pub struct ControlCore<'h> {
    hand: &'h Hand,
    options: LoopOptions,
    servos: Vec<ServoSetup>,
    joint_limiter: JointLimiter,
    length_limiter: LengthLimiter,
    length_limits: Vec<LengthLimits>,
    monitor: FaultMonitor,
    eq: Equilibrium,
    pre: PretensionedLengths,
    /// Scratch tendon lengths (mm): the command's, then the estimate's.
    lengths_mm: Vec<f64>,
    /// String each spool leaves out (mm), from its last reading.
    available_mm: Vec<f64>,
    tension_n: Vec<f64>,
    /// Spools the fault policy holds at zero current (overheated).
    held: Vec<bool>,
    /// Inside a stretch of targets the pretension cannot hold (noted once per stretch).
    pretension_unheld: bool,
    /// Every tendon's least tension in the margin's plan (N): the slack threshold and
    /// [`TAUT_MARGIN_TICKS`] of the stiffest tendon's stretch per tick.
    least_taut_n: f64,
    /// The target `pre` was last planned for (empty before the first), and how that went.
    planned_for_rad: Vec<f64>,
    planned: Result<(), solve::SolveError>,
    /// Where the spools were at start, until the first move has wound them in.
    take_up: Option<TakeUp>,
    readings: Vec<ServoReading>,
    /// Tendons whose muscle is lost: commanded slack.
    lost: Vec<bool>,
    /// Where a lost tendon's spool is commanded (mm): its longest path over its chain's
    /// joint ranges and [`LOST_SLACK_MM`], within its length limits.
    paid_out_mm: Vec<f64>,
}

impl<'h> ControlCore<'h> {
    /// The core for `servos` (one per tendon of `hand`, in tendon order), each spool at
    /// `start_ticks` and leaving `available_mm` of string (the take-up starts there).
    pub fn new(
        hand: &'h Hand,
        options: LoopOptions,
        servos: Vec<ServoSetup>,
        start_ticks: Vec<i32>,
        available_mm: Vec<f64>,
    ) -> Result<Self, ControlError> {
        let nt = hand.tendon_count();
        for (what, actual) in [
            ("servos vs tendons", servos.len()),
            ("start ticks vs tendons", start_ticks.len()),
            ("string lengths vs tendons", available_mm.len()),
        ] {
            if actual != nt {
                return Err(ControlError::LengthMismatch { what, expected: nt, actual });
            }
        }
        let guards = hand
            .tendons
            .iter()
            .zip(&servos)
            .map(|(t, s)| ServoGuard {
                id: s.id,
                max_current_ma: s.current_limit_ma,
                max_tension_n: t.max_tension_n,
                temperature_limit_c: s.temperature_limit_c,
            })
            .collect();
        let length_limits = hand
            .tendons
            .iter()
            .map(|t| LengthLimits::new(t.min_length_mm, t.max_length_mm))
            .collect::<Result<Vec<_>, _>>()?;
        let length_limiter = LengthLimiter::new(
            hand.tendons
                .iter()
                .map(|t| NamedRange { name: t.name.clone(), min: t.min_length_mm, max: t.max_length_mm })
                .collect(),
        )?;
        let paid_out_mm = crate::control::run::path_ranges_mm(hand)?
            .iter()
            .zip(&hand.tendons)
            .map(|(&(_, longest), t)| (longest + LOST_SLACK_MM).clamp(t.min_length_mm, t.max_length_mm))
            .collect();
        let least_taut_n = options.slack_below_n
            + TAUT_MARGIN_TICKS
                * hand
                    .tendons
                    .iter()
                    .zip(&servos)
                    .map(|(t, s)| t.stiffness_n_per_mm * s.spool.mm_per_tick())
                    .fold(0.0, f64::max);
        Ok(ControlCore {
            hand,
            options,
            least_taut_n,
            planned_for_rad: Vec::with_capacity(hand.joint_count()),
            planned: Ok(()),
            joint_limiter: joint_limiter(hand)?,
            length_limiter,
            length_limits,
            monitor: FaultMonitor::new(options.policy, guards)?,
            eq: Equilibrium::new(hand),
            pre: PretensionedLengths::new(hand),
            lengths_mm: Vec::with_capacity(nt),
            available_mm,
            tension_n: vec![0.0; nt],
            held: vec![false; nt],
            pretension_unheld: false,
            take_up: Some(TakeUp { from_ticks: start_ticks, duration_s: None }),
            readings: Vec::with_capacity(nt),
            lost: vec![false; nt],
            paid_out_mm,
            servos,
        })
    }

    /// Marks tendons whose muscle is lost (`lost[t]`, one per tendon): their spools are
    /// paid out ([`Self::paid_out_mm`]) and planned slack, and no tendon of their chains is
    /// expected taut any more (the chain's pretension plan assumed the lost one pulling).
    pub fn set_lost(&mut self, lost: &[bool]) -> Result<(), ControlError> {
        if lost.len() != self.lost.len() {
            return Err(ControlError::LengthMismatch {
                what: "lost tendons vs tendons",
                expected: self.lost.len(),
                actual: lost.len(),
            });
        }
        self.lost.copy_from_slice(lost);
        Ok(())
    }

    /// The tendons marked lost.
    pub fn lost(&self) -> &[bool] {
        &self.lost
    }

    /// Where each tendon's spool goes once its muscle is lost (mm): the longest path its
    /// chain can give it plus [`LOST_SLACK_MM`], so the string pulls at no pose, within
    /// the tendon's length limits.
    pub fn paid_out_mm(&self) -> &[f64] {
        &self.paid_out_mm
    }

    /// The hand it drives.
    pub fn hand(&self) -> &'h Hand {
        self.hand
    }

    /// The loop's options it was made with.
    pub fn options(&self) -> &LoopOptions {
        &self.options
    }

    /// Every servo, in tendon order.
    pub fn servos(&self) -> &[ServoSetup] {
        &self.servos
    }

    /// The joint limits and constraints every target passes through.
    pub fn joint_limiter(&self) -> &JointLimiter {
        &self.joint_limiter
    }

    /// The present joint estimate (rad).
    pub fn estimate_rad(&self) -> &[f64] {
        &self.eq.joints_rad
    }

    /// The tensions from the last currents read (N), one per tendon; a reading lost keeps
    /// the one before.
    pub fn tension_n(&self) -> &[f64] {
        &self.tension_n
    }

    /// Which spools the fault policy holds at zero current.
    pub fn held(&self) -> &[bool] {
        &self.held
    }

    /// Whether servo `id` is held to cool down.
    pub fn is_cooling(&self, id: u8) -> bool {
        self.monitor.is_cooling(id).unwrap_or(false)
    }

    /// Servo `i`'s Goal Current now (mA): zero while it is held.
    pub fn goal_current_ma(&self, i: usize) -> f64 {
        if self.held[i] {
            0.0
        } else {
            self.servos[i].goal_current_ma
        }
    }

    /// Servo `i`'s current for a hold of the pose the hand is in: what it pulls now and a
    /// quarter more, at least `floor_ma`, at most its moving Goal Current (or `floor_ma`).
    pub fn pose_hold_ma(&self, i: usize, floor_ma: f64) -> f64 {
        let s = &self.servos[i];
        let pulls_ma =
            current_for_tension_ma(s.model, self.tension_n[i], s.spool.radius_mm()) * POSE_HOLD_MARGIN;
        pulls_ma.max(floor_ma).min(s.goal_current_ma.max(floor_ma))
    }

    /// Joint limits, abduction range and couplings; returns what changed.
    pub fn clamp_pose(&self, q: &mut [f64]) -> Result<Vec<Clamped>, ControlError> {
        self.joint_limiter.limit(q)
    }

    /// A minimum-jerk move from the present estimate to `target_rad` (clamped to the
    /// limits first), then the settle hold.
    pub fn plan_move(
        &self,
        target_rad: &[f64],
        duration_s: f64,
    ) -> Result<(Trajectory, Vec<Clamped>), ControlError> {
        let mut start = self.eq.joints_rad.clone();
        self.clamp_pose(&mut start)?;
        let mut target = target_rad.to_vec();
        let clamps = self.clamp_pose(&mut target)?;
        let mut trajectory = Trajectory::new(start)?;
        trajectory.move_to(target, duration_s, "move")?;
        if self.options.settle_s > 0.0 {
            trajectory.hold(self.options.settle_s, "settle")?;
        }
        Ok((trajectory, clamps))
    }

    /// A recording's rows ([`crate::control::recording`]) as a trajectory: from the present
    /// estimate to the first row in `lead_in_s`, then row to row in the recorded time (a row
    /// equal to the last is a hold), each row clamped to the limits first; then the settle
    /// hold. Returns what the limits clamped.
    pub fn plan_replay(
        &self,
        rows: &[crate::control::recording::Row],
        lead_in_s: f64,
    ) -> Result<(Trajectory, Vec<Clamped>), ControlError> {
        let mut start = self.eq.joints_rad.clone();
        self.clamp_pose(&mut start)?;
        let mut trajectory = Trajectory::new(start)?;
        let mut clamps = Vec::new();
        let mut last_t_s = None;
        for (t_s, q) in rows {
            let step_s = last_t_s.map_or(lead_in_s, |last| t_s - last);
            last_t_s = Some(*t_s);
            let mut target = q.clone();
            clamps.extend(self.clamp_pose(&mut target)?);
            if target == trajectory.end_rad() {
                trajectory.hold(step_s, "replay")?;
            } else {
                trajectory.move_to(target, step_s, "replay")?;
            }
        }
        if self.options.settle_s > 0.0 {
            trajectory.hold(self.options.settle_s, "settle")?;
        }
        Ok((trajectory, clamps))
    }

    /// The command for `sample`: limited joints -> pretensioned lengths -> limited
    /// lengths -> ticks, into `out`; returns what the limits clamped. A pose no plan holds
    /// is said in `notices`, once per stretch of such poses.
    pub fn command(
        &mut self,
        sample: &JointSample,
        out: &mut Command,
        notices: &mut Notices,
    ) -> Result<Vec<Clamped>, ControlError> {
        let speed = sample.velocity_rad_s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        out.moving = speed >= self.options.slack_check_below_rad_s;
        out.target_rad.clear();
        out.target_rad.extend_from_slice(&sample.position_rad);
        let mut clamps = self.joint_limiter.limit(&mut out.target_rad)?;
        out.planned_slack.resize(self.servos.len(), false);
        self.lengths_mm.clear();
        // A held target is planned once: the plan depends on the target alone, and a pose
        // held by a slack plan tries every plan before it each time.
        let plan = if self.planned_for_rad == out.target_rad {
            self.planned.clone()
        } else {
            self.planned = pretensioned(
                self.hand,
                &out.target_rad,
                self.options.pretension_n,
                self.least_taut_n,
                &mut self.pre,
            );
            self.planned_for_rad.clone_from(&out.target_rad);
            self.planned.clone()
        };
        match plan {
            Ok(()) => {
                self.pretension_unheld = false;
                // A tendon the plan leaves pulling less than the margin (a pose no plan with
                // the margin holds) can read slack where the plan is met: on a joint softer
                // than the hand file's, after a tick of the goal's rounding or in the servo's
                // dead band. It is not expected taut.
                for (slack, &t) in out.planned_slack.iter_mut().zip(&self.pre.tensions_n) {
                    *slack = t < self.least_taut_n - 1e-9;
                }
                self.lengths_mm.extend_from_slice(&self.pre.lengths_mm);
            }
            Err(e) => {
                // No plan holds the pose (a tendon past its limit even at a quarter of the
                // pretension): command the bare paths, shortened by the pretension's
                // stretch, and let the length limits and the tension watch act.
                out.planned_slack.iter_mut().for_each(|s| *s = false);
                if !self.pretension_unheld {
                    self.pretension_unheld = true;
                    notices.push(format!("pretension: {e} (said once until a pose is held again)"));
                }
                self.lengths_mm.resize(self.hand.tendon_count(), 0.0);
                solve::tendon_lengths(self.hand, &out.target_rad, &mut self.lengths_mm)?;
                for (l, t) in self.lengths_mm.iter_mut().zip(&self.hand.tendons) {
                    *l -= self.options.pretension_n / t.stiffness_n_per_mm;
                }
            }
        }
        // A lost muscle pulls nothing: its spool pays out past any path the tendon can take.
        for (i, _) in self.lost.iter().enumerate().filter(|(_, &l)| l) {
            self.lengths_mm[i] = self.paid_out_mm[i];
            out.planned_slack[i] = true;
        }
        clamps.extend(self.length_limiter.limit(&mut self.lengths_mm)?);
        out.goal_ticks.resize(self.servos.len(), 0);
        for (i, s) in self.servos.iter().enumerate() {
            let name = &self.hand.tendons[i].name;
            out.goal_ticks[i] = s.spool.ticks_for_length(name, self.lengths_mm[i], self.length_limits[i])?;
        }
        Ok(clamps)
    }

    /// The take-up ramp at `elapsed_s` into the first move: blends `out`'s goals from the
    /// start positions (and marks it moving); whether it is still on.
    pub fn take_up(&mut self, elapsed_s: f64, out: &mut Command) -> bool {
        let Some(take_up) = self.take_up.as_mut() else { return false };
        if take_up.duration_s.is_none() {
            // The ramp starts inside the length limits: a spool beyond them is taken to
            // the nearest limit at once.
            for (i, from) in take_up.from_ticks.iter_mut().enumerate() {
                let (spool, limits, name) =
                    (&self.servos[i].spool, self.length_limits[i], &self.hand.tendons[i].name);
                if let (Ok(a), Ok(b)) = (
                    spool.ticks_for_length(name, limits.min_mm, limits),
                    spool.ticks_for_length(name, limits.max_mm, limits),
                ) {
                    *from = (*from).clamp(a.min(b), a.max(b));
                }
            }
            let largest_mm = self
                .servos
                .iter()
                .zip(take_up.from_ticks.iter().zip(&out.goal_ticks))
                .map(|(s, (&from, &to))| (f64::from(to) - f64::from(from)).abs() * s.spool.mm_per_tick())
                .fold(0.0, f64::max);
            take_up.duration_s = Some(if largest_mm <= TAKE_UP_MIN_MM {
                0.0
            } else {
                trajectory::duration_for_peak_speed(largest_mm, TAKE_UP_MM_PER_S)
            });
        }
        let duration_s = take_up.duration_s.unwrap_or(0.0);
        if elapsed_s >= duration_s {
            self.take_up = None;
            return false;
        }
        let (s, _, _) = trajectory::min_jerk_profile(elapsed_s / duration_s);
        for (c, &from) in out.goal_ticks.iter_mut().zip(&take_up.from_ticks) {
            *c = (f64::from(from) + s * (f64::from(*c) - f64::from(from))).round() as i32;
        }
        // Loose string is expected while it is wound in.
        out.moving = true;
        true
    }

    /// Tendons that seem to have gained slack since calibration, from the last readings
    /// (call where the hand holds a pose: the end of a move, a fault). Creep makes a tendon
    /// longer than its spool map says; its antagonists then pull the finger until it is taut
    /// again, so it shows less as slack than as tensions that do not match the string the
    /// spools leave out. In each chain whose tensions are off the spring model's (RMS over
    /// [`CREEP_TENSION_RMS_N`]), each calibrated tendon is given extra string in turn
    /// (0 to [`CREEP_SEARCH_MM`]): the tendon and length that explain the tensions best, if
    /// they explain at least three quarters of the mismatch and exceed
    /// [`CREEP_NOTICE_MM`] (or the tendon reads slack: then it is "at least", and the quick
    /// re-zero measures how much), are said.
    pub fn gained_slack(&self) -> Vec<GainedSlack> {
        let hand = self.hand;
        let options = SimultaneousOptions {
            mode: SimultaneousMode::Spring,
            max_iterations: 100,
            step_tolerance_rad: 1e-9,
            length_tolerance_mm: 1e-6,
            pretension_n: self.options.pretension_n,
        };
        let mut eq = self.eq.clone();
        let mut lengths = self.available_mm.clone();
        // The mismatch of each chain's tensions with the string `lengths` leave out.
        let mut mismatch = |lengths: &[f64], chain: usize| -> Option<f64> {
            solve::solve_lengths(hand, lengths, &options, &mut eq).ok()?;
            let tendons = &hand.chains[chain].tendon_ids;
            let sum: f64 = tendons.iter().map(|&t| (eq.tensions_n[t] - self.tension_n[t]).powi(2)).sum();
            Some((sum / tendons.len().max(1) as f64).sqrt())
        };
        let mut out = Vec::new();
        for chain in 0..hand.chains.len() {
            let Some(base) = mismatch(&lengths, chain) else { continue };
            if base < CREEP_TENSION_RMS_N {
                continue;
            }
            let mut best: Option<(f64, usize, f64)> = None;
            for &t in &hand.chains[chain].tendon_ids {
                if !self.servos[t].calibrated || self.lost[t] {
                    continue;
                }
                let mut try_at = |extra: f64| {
                    lengths[t] = self.available_mm[t] + extra;
                    let m = mismatch(&lengths, chain);
                    lengths[t] = self.available_mm[t];
                    m.unwrap_or(f64::INFINITY)
                };
                // A coarse scan, then a golden-section refinement about its best.
                let step = 0.25;
                let (mut at, mut low) = (0.0, base);
                for k in 1..=(CREEP_SEARCH_MM / step) as usize {
                    let m = try_at(k as f64 * step);
                    if m < low {
                        (at, low) = (k as f64 * step, m);
                    }
                }
                let (mut a, mut b) = ((at - step).max(0.0), at + step);
                for _ in 0..12 {
                    let (c, d) = (b - 0.618 * (b - a), a + 0.618 * (b - a));
                    if try_at(c) < try_at(d) {
                        b = d;
                    } else {
                        a = c;
                    }
                }
                let refined = 0.5 * (a + b);
                let m = try_at(refined);
                let (at, low) = if m < low { (refined, m) } else { (at, low) };
                if best.map_or(true, |b| low < b.2) {
                    best = Some((at, t, low));
                }
            }
            if let Some((gained_mm, t, low)) = best {
                // A tendon read slack where its plan pulls has gained at least the string
                // found: any more explains the readings as well.
                let slack = self.tension_n[t] < self.options.slack_below_n;
                if gained_mm > 0.0 && (gained_mm > CREEP_NOTICE_MM || slack) && low < 0.25 * base {
                    out.push(GainedSlack {
                        tendon: hand.tendons[t].name.clone(),
                        id: self.servos[t].id,
                        gained_mm,
                        ticks: (gained_mm / self.servos[t].spool.mm_per_tick()).round() as i64,
                        tensions_rms_n: (base, low),
                        at_least: slack,
                    });
                }
            }
        }
        out
    }

    /// The tensions from the currents read, the string out from the spools' positions
    /// (what the fault policy needs at once; the joints wait for [`Self::estimate_joints`]).
    pub fn estimate_tensions(&mut self, readings: &Readings) {
        for (i, s) in self.servos.iter().enumerate() {
            if let Some(ma) = readings.current_ma[i] {
                self.tension_n[i] = tension_from_current_n(s.model, ma, s.spool.radius_mm());
            }
            if let Some(ticks) = readings.ticks[i] {
                self.available_mm[i] = s.spool.available_string_length_mm(ticks);
            }
        }
    }

    /// Joint angles from the string lengths (and, exactly, the stretch the tensions make).
    pub fn estimate_joints(&mut self) {
        self.lengths_mm.clear();
        self.lengths_mm.extend_from_slice(&self.available_mm);
        let mode = self.options.estimator;
        if mode == SimultaneousMode::Exact {
            // The string is stretched by its tension: the path is that much longer.
            for (i, t) in self.hand.tendons.iter().enumerate() {
                self.lengths_mm[i] += self.tension_n[i] / t.stiffness_n_per_mm;
            }
        }
        let options = SimultaneousOptions {
            mode,
            max_iterations: 50,
            step_tolerance_rad: 1e-9,
            length_tolerance_mm: 0.05,
            pretension_n: self.options.pretension_n,
        };
        // On an unsatisfiable set the closest pose is kept as the estimate.
        let _ = solve::solve_lengths(self.hand, &self.lengths_mm, &options, &mut self.eq);
    }

    /// The fault policy on this cycle's `readings` (at `now`, transport clock) against the
    /// `command` sent: continue, freeze or the safe state, reboots, spools to hold at zero
    /// current (kept: [`Self::held`]).
    pub fn decide(
        &mut self,
        now: Duration,
        readings: &Readings,
        command: &Command,
    ) -> Result<Decision, ControlError> {
        self.gather_readings(readings, command);
        let decision = self.monitor.check(now, &self.readings)?;
        for h in self.held.iter_mut() {
            *h = false;
        }
        for &id in &decision.held_at_zero_current {
            if let Some(i) = self.servos.iter().position(|s| s.id == id) {
                self.held[i] = true;
            }
        }
        Ok(decision)
    }

    /// This cycle's readings for the fault policy, into `self.readings`.
    fn gather_readings(&mut self, r: &Readings, command: &Command) {
        let hand = self.hand;
        let (held, lost) = (&self.held, &self.lost);
        let chain_has =
            |marks: &[bool], i: usize| (0..marks.len()).any(|k| marks[k] && hand.share_a_chain(i, k));
        // A spool held at zero current takes the pull off its chain's other tendons too.
        let held_chain = |i: usize| chain_has(held, i);
        // A lost muscle leaves its chain where the other tendons and the joints' springs
        // settle it, not at the pose whose pretension was planned with it pulling: its
        // other tendons may go slack there.
        let lost_chain = |i: usize| chain_has(lost, i);
        let options = &self.options;
        let settled = !command.moving;
        let taken_up = self.take_up.is_none();
        let servos = &self.servos;
        let tension_n = &self.tension_n;
        self.readings.clear();
        self.readings.extend((0..servos.len()).map(|i| ServoReading {
            id: servos[i].id,
            status: r.ticks[i].map(|measured| {
                ServoStatus {
                    read_at: r.read_at[i].unwrap_or_default(),
                    hardware_error: HardwareErrorStatus(r.hardware_error[i]),
                    present_current_ma: r.current_ma[i].unwrap_or(0.0),
                    temperature_c: r.temperature_c[i],
                    tension_n: tension_n[i],
                    slack: tension_n[i] < options.slack_below_n,
                    expected_taut: options.expect_taut
                        && !held_chain(i)
                        && !lost_chain(i)
                        && settled
                        && !command.planned_slack[i],
                    // A spool still turning is catching up; one at a standstill off its goal is stuck.
                    following_error_mm: (settled
                        && !held_chain(i)
                        && taken_up
                        && r.speed_rad_s[i].abs() < STUCK_BELOW_RAD_S)
                        .then(|| {
                            f64::from(command.goal_ticks[i] - measured).abs() * servos[i].spool.mm_per_tick()
                        }),
                }
            }),
        }));
    }
}

/// The hand's joint limits, couplings and shrinking abduction ranges as one limiter. A
/// coupling's leader is held to the range its follower allows (`follower / ratio`), so
/// that a limited pose keeps every coupling as the chain's linkage does.
pub fn joint_limiter(hand: &Hand) -> Result<JointLimiter, ControlError> {
    let mut ranges = Vec::with_capacity(hand.joint_count());
    let mut couplings = Vec::new();
    let mut abduction = Vec::new();
    for (ci, chain) in hand.chains.iter().enumerate() {
        let first = hand.chain_joints(ci).start;
        let m = &chain.model;
        for j in 0..m.joint_count {
            let joint = &m.joints[j];
            ranges.push(NamedRange {
                name: hand.joints[first + j].name.clone(),
                min: joint.min_rad,
                max: joint.max_rad,
            });
        }
        if let Some(c) = m.coupling {
            let f = &m.joints[c.follower];
            let (lo, hi) = ordered(f.min_rad / c.ratio, f.max_rad / c.ratio);
            let leader = &mut ranges[first + c.leader];
            // The hand file's check makes the two overlap.
            if lo.max(leader.min) <= hi.min(leader.max) {
                leader.min = lo.max(leader.min);
                leader.max = hi.min(leader.max);
            }
            couplings.push(Coupling {
                follower: first + c.follower,
                leader: first + c.leader,
                ratio: c.ratio,
                offset_rad: 0.0,
            });
        }
        if let Some(a) = m.abduction_limit {
            let abd = &m.joints[a.abduction];
            let flex_max = m.joints[a.flexion].max_rad;
            if flex_max > 0.0 {
                abduction.push(AbductionConstraint::linear(
                    first + a.abduction,
                    first + a.flexion,
                    abd.min_rad,
                    abd.max_rad,
                    flex_max,
                    1.0 - a.k,
                ));
            }
        }
    }
    JointLimiter::new(ranges, couplings, abduction)
}

fn ordered(a: f64, b: f64) -> (f64, f64) {
    if a <= b {
        (a, b)
    } else {
        (b, a)
    }
}

/// Pretensioned lengths for pose `q`, the first plan that holds it: every tendon taut at
/// the configured pretension; then tendons the pose needs no pull from let go slack
/// (a pose the chain cannot hold with all of them pulling: a hook, a fist); then, where a
/// tendon would pass its tension limit, at a half and a quarter of the pretension (less
/// pull on the antagonists leaves less for the agonists to overcome). Between the first
/// two, every tendon taut at `least_taut_n` at least.
fn pretensioned(
    hand: &Hand,
    q: &[f64],
    pretension_n: f64,
    least_taut_n: f64,
    out: &mut PretensionedLengths,
) -> Result<(), solve::SolveError> {
    let slack = |target_n: f64| Pretension { target_n, floor_n: 0.0, slack_mm: PLANNED_SLACK_MM };
    // Every tendon taut at the pretension's floor; else at the margin over the slack
    // threshold; else the pose (the test finger's fist and hook: its balance leaves the
    // superficial flexor under a newton whatever the rest pull) is planned with tendons
    // let go, and those under the margin are not expected taut ([`ControlCore::command`]).
    let at_margin =
        Pretension { floor_n: least_taut_n.min(0.5 * pretension_n), ..Pretension::taut(pretension_n) };
    let plans = [
        Pretension::taut(pretension_n),
        at_margin,
        slack(pretension_n),
        slack(0.5 * pretension_n),
        slack(0.25 * pretension_n),
    ];
    let mut result = Ok(());
    for plan in &plans {
        result = solve::lengths_for_pose_with(hand, q, plan, out);
        if !matches!(
            result,
            Err(solve::SolveError::TensionAboveLimit { .. } | solve::SolveError::TensionInfeasible { .. })
        ) {
            break;
        }
    }
    result
}

/// The tension (N) a spool of `radius_mm` pulls with at `current_ma` (either sign).
pub(crate) fn tension_from_current_n(model: Model, current_ma: f64, radius_mm: f64) -> f64 {
    current_ma.abs() * 1e-3 * model.motor().torque_constant_nm_per_a() / (radius_mm * 1e-3)
}

/// The current (mA) a spool of `radius_mm` needs to pull with `tension_n`: the inverse.
pub(crate) fn current_for_tension_ma(model: Model, tension_n: f64, radius_mm: f64) -> f64 {
    tension_n * radius_mm * 1e-3 / model.motor().torque_constant_nm_per_a() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::fault::{Action, FaultKind};
    use crate::control::safety::{Channel, Limit};

    fn finger() -> Hand {
        Hand::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/test-finger.ron")).unwrap()
    }

    fn robot_hand() -> Hand {
        Hand::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/robot-hand.ron")).unwrap()
    }

    /// A core for `hand` with nominal spools zeroed at 2048 ticks, every tendon at its
    /// rest length, and the take-up already done.
    fn core(hand: &Hand, options: LoopOptions) -> ControlCore<'_> {
        let mut rest = vec![0.0; hand.tendon_count()];
        solve::tendon_lengths(hand, &hand.rest_pose(), &mut rest).unwrap();
        let servos: Vec<ServoSetup> = hand
            .tendons
            .iter()
            .zip(&rest)
            .map(|(t, &l)| ServoSetup {
                id: t.spool.servo_id,
                model: Model::Xc330T288,
                firmware_version: Some(52),
                current_limit_ma: 910.0,
                goal_current_ma: 400.0,
                temperature_limit_c: 70.0,
                spool: SpoolMap::new(2048, t.spool.radius_mm, t.spool.winding, l).unwrap(),
                calibrated: false,
            })
            .collect();
        let start = vec![2048; servos.len()];
        let mut c = ControlCore::new(hand, options, servos, start, rest).unwrap();
        c.take_up = None;
        c
    }

    /// What the servos would read holding `command` exactly, pulling `tension_n` each.
    fn readings_at(c: &ControlCore<'_>, command: &Command, tension_n: f64, at: Duration) -> Readings {
        let mut r = Readings::new(c.servos.len());
        for (i, s) in c.servos.iter().enumerate() {
            r.ticks[i] = Some(command.goal_ticks[i]);
            r.current_ma[i] = Some(current_for_tension_ma(s.model, tension_n, s.spool.radius_mm()));
            r.read_at[i] = Some(at);
            r.temperature_c[i] = 35.0;
        }
        r
    }

    /// [`core`] and its command for pose `q`, at rest.
    fn commanding<'h>(hand: &'h Hand, q: &[f64]) -> (ControlCore<'h>, Command) {
        let mut c = core(hand, LoopOptions::default());
        let mut cmd = Command::default();
        c.command(&sample(q), &mut cmd, &mut Notices::default()).unwrap();
        (c, cmd)
    }

    fn sample(q: &[f64]) -> JointSample {
        JointSample { position_rad: q.to_vec(), velocity_rad_s: vec![0.0; q.len()], ..JointSample::default() }
    }

    #[test]
    fn a_held_pose_gives_goals_an_estimate_back_at_the_pose_and_no_fault() {
        let hand = finger();
        let mut c = core(&hand, LoopOptions::default());
        let pose = hand.pose("fist").unwrap().to_vec();
        let mut cmd = Command::default();
        let mut notices = Notices::default();
        let clamps = c.command(&sample(&pose), &mut cmd, &mut notices).unwrap();
        assert!(clamps.is_empty(), "{clamps:?}");
        assert_eq!(cmd.goal_ticks.len(), hand.tendon_count());
        assert!(!cmd.moving);
        // The spools report the goals, each pulling the pretension.
        let r = readings_at(&c, &cmd, 6.0, Duration::from_millis(5));
        c.estimate_tensions(&r);
        c.estimate_joints();
        for (t, &n) in c.tension_n().iter().enumerate() {
            assert!((n - 6.0).abs() < 1e-9, "tendon {t}: {n} N");
        }
        for (j, (e, q)) in c.estimate_rad().iter().zip(&pose).enumerate() {
            assert!((e - q).abs().to_degrees() < 2.0, "joint {j}: estimate {e}, pose {q}");
        }
        let d = c.decide(Duration::from_millis(5), &r, &cmd).unwrap();
        assert_eq!(d.action, Action::Continue, "{d:?}");
        assert!(c.held().iter().all(|&h| !h));
    }

    #[test]
    fn every_tendon_a_plan_leaves_pulling_is_clear_of_the_slack_threshold() {
        // The fist, the other named poses and the abduction range's narrowed ends at full
        // flexion: each tendon is planned slack or pulling at least the threshold and
        // TAUT_MARGIN_TICKS of stretch, never a hair above zero where a softer joint or a
        // tick of rounding reads slack.
        for hand in [finger(), robot_hand()] {
            let mut poses: Vec<(String, Vec<f64>)> =
                hand.poses.iter().map(|p| (p.name.clone(), p.joints_rad.clone())).collect();
            if let Some(ci) = hand.chain_index("index") {
                for abd_deg in [-8.0f64, -4.0, 0.0, 4.0, 8.0] {
                    let mut q = hand.rest_pose();
                    for (name, deg) in [
                        ("index.mcp_abd", abd_deg),
                        ("index.mcp_flex", 90.0),
                        ("index.pip", 100.0),
                        ("index.dip", 10.0),
                    ] {
                        q[hand.joint_index(name).unwrap()] = deg.to_radians();
                    }
                    hand.chains[ci].model.clamp(&mut q[hand.chain_joints(ci)]);
                    poses.push((format!("index flexed, abducted {abd_deg} deg"), q));
                }
            }
            for (name, q) in &poses {
                let (c, cmd) = commanding(&hand, q);
                let least = c.least_taut_n;
                assert!(least > LoopOptions::default().slack_below_n + 1.0, "{least} N");
                for (i, (&t, &planned_slack)) in c.pre.tensions_n.iter().zip(&cmd.planned_slack).enumerate() {
                    let tendon = &hand.tendons[i].name;
                    // Under the margin only where no plan with it holds the pose (the test
                    // finger's fist and hook), and then not expected taut.
                    assert_eq!(planned_slack, t < least - 1e-9, "{}, {name}: {tendon} at {t} N", hand.name);
                    if hand.name == "robot-hand" {
                        assert!(
                            t == 0.0 || t >= least - 1e-9,
                            "{name}: {tendon} pulls {t} N, least {least} N"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_tendon_planned_slack_reads_slack_without_a_fault() {
        // Full flexion at the end of the narrowed abduction range (8 deg): the plan lets the
        // ulnar interosseous go slack; read slack for longer than a slack fault takes, it is
        // no fault.
        let hand = finger();
        let mut q = hand.rest_pose();
        for (name, deg) in
            [("index.mcp_abd", 8.0f64), ("index.mcp_flex", 90.0), ("index.pip", 100.0), ("index.dip", 10.0)]
        {
            q[hand.joint_index(name).unwrap()] = deg.to_radians();
        }
        let (mut c, cmd) = commanding(&hand, &q);
        let slack: Vec<usize> = (0..hand.tendon_count()).filter(|&i| cmd.planned_slack[i]).collect();
        assert!(!slack.is_empty(), "{:?}", c.pre.tensions_n);
        for k in 1..=40u64 {
            let at = Duration::from_millis(5 * k);
            let mut r = readings_at(&c, &cmd, 6.0, at);
            for &i in &slack {
                r.current_ma[i] = Some(0.0);
            }
            c.estimate_tensions(&r);
            let d = c.decide(at, &r, &cmd).unwrap();
            assert_eq!(d.action, Action::Continue, "cycle {k}: {d:?}");
        }
        // Straight, every tendon pulls its share: all expected taut.
        let (_, cmd) = commanding(&hand, &hand.rest_pose());
        assert!(cmd.planned_slack.iter().all(|&s| !s), "{:?}", cmd.planned_slack);
    }

    #[test]
    fn every_goal_of_a_target_past_the_limits_is_within_them() {
        // The case of the limited command sink and the pure cycle chain before them: what
        // reaches the servos is within every limit, however the target was produced.
        let hand = robot_hand();
        let mut c = core(&hand, LoopOptions::default());
        let mut far = hand.rest_pose();
        for q in far.iter_mut() {
            *q = 3.0;
        }
        let mut cmd = Command::default();
        let clamps = c.command(&sample(&far), &mut cmd, &mut Notices::default()).unwrap();
        assert!(!clamps.is_empty());
        for (ci, chain) in hand.chains.iter().enumerate() {
            let m = &chain.model;
            let q = &cmd.target_rad[hand.chain_joints(ci)];
            for (j, joint) in m.joints[..m.joint_count].iter().enumerate() {
                assert!(q[j] >= joint.min_rad - 1e-12 && q[j] <= joint.max_rad + 1e-12, "{ci}/{j}: {}", q[j]);
            }
            // The chain's own clamp finds nothing left to do: limits applied once suffice.
            let mut again = q.to_vec();
            m.clamp(&mut again);
            for (a, b) in again.iter().zip(q) {
                assert!((a - b).abs() < 1e-12, "chain {ci}: {again:?} vs {q:?}");
            }
        }
        for (i, s) in c.servos.iter().enumerate() {
            let t = &hand.tendons[i];
            let mm = s.spool.available_string_length_mm(cmd.goal_ticks[i]);
            let tick_mm = s.spool.mm_per_tick();
            assert!(
                mm >= t.min_length_mm - tick_mm && mm <= t.max_length_mm + tick_mm,
                "{}: {mm} mm outside {}..{}",
                t.name,
                t.min_length_mm,
                t.max_length_mm
            );
        }
        // A NaN target is refused and nothing is commanded from it.
        let before = cmd.clone();
        let mut nan = hand.rest_pose();
        nan[0] = f64::NAN;
        let err = c.command(&sample(&nan), &mut cmd, &mut Notices::default()).unwrap_err();
        assert!(matches!(err, ControlError::NotFinite { .. }), "{err}");
        assert_eq!(cmd.goal_ticks, before.goal_ticks);
    }

    #[test]
    fn a_coupled_leader_is_held_where_its_follower_can_follow() {
        let hand = robot_hand();
        let limiter = joint_limiter(&hand).unwrap();
        // The thumb's IP follows its MCP by 0.9 and stops at -22 deg: the MCP at -25 deg
        // is held at -22 / 0.9.
        let mcp = hand.joints.iter().position(|j| j.name == "thumb.mcp").unwrap();
        let ip = hand.joints.iter().position(|j| j.name == "thumb.ip").unwrap();
        let mut q = hand.rest_pose();
        q[mcp] = (-25.0f64).to_radians();
        let clamps = limiter.limit(&mut q).unwrap();
        assert!((q[mcp] - (-22.0f64).to_radians() / 0.9).abs() < 1e-12, "{}", q[mcp].to_degrees());
        assert!((q[ip] - 0.9 * q[mcp]).abs() < 1e-12);
        let c = clamps.iter().find(|c| c.index == mcp).unwrap();
        assert_eq!(c.channel, Channel::Joint("thumb.mcp".into()));
        assert!(matches!(c.limit, Limit::Min(_)), "{c}");
    }

    #[test]
    fn a_spool_off_its_goal_at_a_standstill_ends_in_the_safe_state() {
        let hand = finger();
        let options = LoopOptions::default();
        let (mut c, cmd) = commanding(&hand, hand.pose("fist").unwrap());
        let mut action = Action::Continue;
        let mut cycles = 0;
        // Tendon 0's spool stays 200 ticks short of its goal, not turning.
        while action == Action::Continue && cycles < 100 {
            cycles += 1;
            let at = Duration::from_millis(5 * cycles);
            let mut r = readings_at(&c, &cmd, 6.0, at);
            r.ticks[0] = Some(cmd.goal_ticks[0] - 200);
            c.estimate_tensions(&r);
            action = c.decide(at, &r, &cmd).unwrap().action;
        }
        let Action::Safe { faults, .. } = action else { panic!("no fault in {cycles} cycles: {action:?}") };
        assert_eq!(cycles, u64::from(options.policy.following_cycles_allowed) + 1);
        assert_eq!(faults.len(), 1, "{faults:?}");
        assert_eq!(faults[0].id, hand.tendons[0].spool.servo_id);
        assert!(matches!(faults[0].kind, FaultKind::NotFollowing { .. }), "{:?}", faults[0]);
    }

    #[test]
    fn a_missing_reply_freezes_and_keeps_the_last_tension() {
        let hand = finger();
        let (mut c, cmd) = commanding(&hand, &hand.rest_pose());
        let at = Duration::from_millis(5);
        let r = readings_at(&c, &cmd, 6.0, at);
        c.estimate_tensions(&r);
        assert_eq!(c.decide(at, &r, &cmd).unwrap().action, Action::Continue);
        let mut lost = r.clone();
        lost.lost(1);
        c.estimate_tensions(&lost);
        assert!((c.tension_n()[1] - 6.0).abs() < 1e-9, "a lost reading keeps the tension before");
        let d = c.decide(Duration::from_millis(10), &lost, &cmd).unwrap();
        assert_eq!(d.action, Action::Freeze, "{d:?}");
    }

    #[test]
    fn the_first_move_winds_slack_in_along_a_ramp() {
        let hand = finger();
        let (mut c, mut cmd) = commanding(&hand, &hand.rest_pose());
        let goals = cmd.goal_ticks.clone();
        // Spool 0 starts 400 ticks (about 4.6 mm of a 7.5 mm spool) off its goal.
        let mut from = goals.clone();
        from[0] -= 400;
        c.take_up = Some(TakeUp { from_ticks: from, duration_s: None });
        assert!(c.take_up(0.0, &mut cmd));
        assert!(cmd.moving, "slack is expected while it is wound in");
        // The ramp starts within the length limits.
        let from = c.take_up.as_ref().unwrap().from_ticks.clone();
        assert!(from[0] < goals[0]);
        assert_eq!(cmd.goal_ticks, from);
        let duration_s = c.take_up.as_ref().unwrap().duration_s.unwrap();
        assert!(duration_s > 0.2, "{duration_s}");
        let mut half = Command { goal_ticks: goals.clone(), ..cmd.clone() };
        assert!(c.take_up(0.5 * duration_s, &mut half));
        assert_eq!(half.goal_ticks[0], (f64::from(from[0] + goals[0]) / 2.0).round() as i32);
        let mut done = Command { goal_ticks: goals.clone(), moving: false, ..cmd.clone() };
        assert!(!c.take_up(duration_s, &mut done));
        assert_eq!(done.goal_ticks, goals);
        assert!(!done.moving);
    }
}
