//! The fixed-rate control loop on the bus: joint-space trajectories in, spools turning,
//! state read back, the hand safe on every fault.
//!
//! [`Controller::start`] sets the servos up (current-based position mode, Goal Current
//! within the Current Limit, the Bus Watchdog so the hand stops if this process dies,
//! torque on) and maps each tendon to its spool: measured spool parameters when given,
//! else the hand file's nominal radius and winding with the zero offset read at start
//! (the present position, taken as the tick where the tendon is just taut with the hand at
//! its reference pose, the rest pose of the hand file).
//!
//! [`Controller::run`] plays a [`Trajectory`]; each cycle, timed on the transport's
//! clock (virtual on the simulator):
//! 1. the trajectory at this instant, clamped to the joint limits and constraints, the
//!    pretensioned forward solve ([`solve::lengths_for_pose`]) gives tendon lengths,
//!    clamped to their length limits, the spool mapping gives ticks, one Sync Write sends
//!    every goal position;
//! 2. one Fast Sync Read (Sync Read where a servo's firmware lacks it) of 10 bytes from
//!    Present Current: current, velocity, position; with Fast Sync Read, the Sync Write
//!    and the read go out in one write to the port;
//! 3. the simultaneous inverse (`Spring`, or `Exact` with the measured stretch) estimates
//!    the joint angles, the tensions come from the present currents;
//! 4. the [`FaultMonitor`] decides: continue, freeze (no goal is sent from a stale or
//!    missing reading; the trajectory clock stops), or the safe state, entered in this
//!    same cycle; reboots (overload) are issued and the servo's mode, goal current,
//!    watchdog and torque restored; overheated spools are held at zero current.
//! 5. the observer (the CSV log, the demo's animation) sees the cycle; [`LoopTiming`]
//!    records it.
//!
//! The first move starts with a take-up: spools that start with their tendons slack (as
//! calibration leaves them) are wound in along a ramp rather than in one step.
//!
//! Each start puts the spool readings in the frame of the calibration: a servo keeps its
//! turn count while powered, so a reading outside its power-on turn that leaves a plausible
//! string is kept (a finger the last move left flexed); after a power cycle the count
//! restarts within one turn, the hand is taken to be within half a turn of string of its
//! reference pose, and the turn found is written into the servo's Homing Offset so that
//! the next controller finds it in the calibration's frame.
//!
//! The steady-state cycle does not allocate: its buffers are the controller's, reused.
//!
//! Ctrl-C (the flag of [`crate::control::interrupt`]) is checked every cycle and ends
//! in the safe state too.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::bus::{Instant, Transport};
use crate::control::check::{goal_current_caps, GoalCurrentCap};
use crate::control::fault::{
    Action, Fault, FaultKind, FaultMonitor, FaultPolicy, HardwareErrorStatus, SafeState, ServoGuard,
    ServoReading, ServoStatus,
};
use crate::control::interrupt::StopCause;
use crate::control::notices::Notices;
use crate::control::safe_state::{self, SafeReport, SafeServo};
use crate::control::safety::{
    AbductionConstraint, Clamped, Coupling, JointLimiter, LengthLimiter, Limiter, NamedRange,
};
use crate::control::timing::{FixedRate, LoopTiming, TimingReport};
use crate::control::trajectory::{JointSample, Trajectory};
use crate::control::ControlError;
use crate::dynamixel::control_table::Model;
use crate::dynamixel::instructions::SyncReadData;
use crate::dynamixel::{Client, DriverError, ONE_SHOT_MARGIN_US};
use crate::hand::Hand;
use crate::solve::{
    self, Equilibrium, Pretension, PretensionedLengths, SimultaneousMode, SimultaneousOptions,
};
use crate::spool::{LengthLimits, MeasuredSpool, SpoolMap};

/// Control-table addresses shared by the X-series models this controller drives
/// (checked against every model's table in the tests).
pub mod address {
    pub const OPERATING_MODE: u16 = 11;
    pub const HOMING_OFFSET: u16 = 20;
    pub const TEMPERATURE_LIMIT: u16 = 31;
    pub const CURRENT_LIMIT: u16 = 38;
    pub const TORQUE_ENABLE: u16 = 64;
    pub const HARDWARE_ERROR_STATUS: u16 = 70;
    pub const BUS_WATCHDOG: u16 = 98;
    pub const GOAL_CURRENT: u16 = 102;
    pub const GOAL_POSITION: u16 = 116;
    pub const PRESENT_CURRENT: u16 = 126;
    pub const PRESENT_POSITION: u16 = 132;
    pub const PRESENT_TEMPERATURE: u16 = 146;
}

/// Operating Mode 5: current-based position control.
pub const CURRENT_BASED_POSITION: u8 = 5;
/// Bytes read back each cycle from Present Current: current (2), velocity (4), position (4).
pub const STATE_BYTES: u16 = 10;
/// Fast Sync Read needs firmware 45 or later.
pub const FAST_READ_FIRMWARE: u8 = 45;
/// Cycles whose timing [`Controller::run`] makes room for at most, and the rate it
/// assumes at most when planning them (a free-running loop asks for any rate).
const MAX_RESERVED_CYCLES: usize = 1 << 16;
const MAX_PLANNED_RATE_HZ: f64 = 5000.0;
/// How far from a cycle's trajectory instant a command prepared for it may be and still
/// be sent (a cycle that starts later than foreseen computes its own).
const PREPARED_WITHIN: Duration = Duration::from_micros(100);
/// The most a cycle advances the trajectory (besides four periods): see [`Controller::run`].
const MAX_TRAJECTORY_STEP: Duration = Duration::from_millis(20);
/// One Bus Watchdog unit.
pub const WATCHDOG_UNIT_MS: u32 = 20;
/// What a tripped Bus Watchdog reads (-1), as the byte on the wire.
pub const WATCHDOG_TRIPPED: u8 = crate::dynamixel::control_table::BUS_WATCHDOG_TRIPPED as i8 as u8;

/// The Bus Watchdog a loop at `rate_hz` gets unless told otherwise (ms): twenty loop
/// periods, at least 100 ms (a loop that misses that many cycles in a row has stopped),
/// in whole 20 ms units, at most 2540 ms.
pub fn default_watchdog_ms(rate_hz: f64) -> u32 {
    let periods_ms = if rate_hz.is_finite() && rate_hz > 0.0 { 20.0 * 1e3 / rate_hz } else { 0.0 };
    let units = (periods_ms.max(100.0) / f64::from(WATCHDOG_UNIT_MS)).ceil().min(127.0) as u32;
    units * WATCHDOG_UNIT_MS
}

/// How the loop runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopOptions {
    pub rate_hz: f64,
    /// Tension every tendon is commanded to hold (N). One encoder tick of a 7.5 mm spool
    /// stretches a 60 N/mm tendon by 0.7 N: the pretension must be several ticks' worth
    /// or the antagonists hover near slack.
    pub pretension_n: f64,
    /// Goal Current while moving (mA); each servo gets at most its Current Limit.
    pub goal_current_ma: f64,
    /// Bus Watchdog (ms, a multiple of 20 up to 2540; 0 leaves it off).
    pub watchdog_ms: u32,
    /// How joint angles are estimated from the spools.
    pub estimator: SimultaneousMode,
    pub policy: FaultPolicy,
    /// A tendon whose tension (from its present current) is below this is slack (N).
    pub slack_below_n: f64,
    /// Whether every tendon is expected taut (the pretension keeps antagonists taut);
    /// `false` turns the slack check off (a bus without a hand behind it).
    pub expect_taut: bool,
    /// Hold after the end of a move so the hand settles (s).
    pub settle_s: f64,
    /// The slack check runs only while every joint's planned speed is below this
    /// (rad/s): a position-controlled spool under load lags its unloaded antagonist in a
    /// fast move, and the antagonist goes briefly slack.
    pub slack_check_below_rad_s: f64,
    /// Stalls as long as the Bus Watchdog a run rides out (watchdog cleared and re-armed,
    /// the move resumed); one more ends it in the safe state.
    pub stalls_allowed: u32,
    /// Read one servo's temperature per cycle, round robin (alerting and cooling servos are
    /// read regardless). Off, a cycle is exactly one Sync Write and one Fast Sync Read.
    pub temperature_sweep: bool,
}

impl Default for LoopOptions {
    fn default() -> Self {
        LoopOptions {
            rate_hz: 200.0,
            pretension_n: 6.0,
            goal_current_ma: 400.0,
            watchdog_ms: 100,
            estimator: SimultaneousMode::Spring,
            // A tendon goes briefly slack while the finger lags a fast move: 0.125 s at
            // 200 Hz before slack is a fault (a snapped tendon stays slack).
            policy: FaultPolicy {
                missed_cycles_allowed: 2,
                // A loaded host delays a few replies in a row (the simulator's, a USB
                // adapter's): a servo is lost once silent for 100 ms, the hand frozen
                // meanwhile (no goal is sent from a missing reading).
                min_silence_s: 0.1,
                slack_cycles_allowed: 25,
                // A spool off its goal for 0.1 s at 200 Hz is stuck (before its antagonists,
                // let go, count as slack).
                following_cycles_allowed: 20,
                ..FaultPolicy::default()
            },
            slack_below_n: 0.2,
            expect_taut: true,
            settle_s: 0.3,
            slack_check_below_rad_s: 0.5,
            temperature_sweep: true,
            stalls_allowed: 5,
        }
    }
}

/// One servo as the loop drives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoSetup {
    pub id: u8,
    pub model: Model,
    pub firmware_version: Option<u8>,
    pub current_limit_ma: f64,
    pub goal_current_ma: f64,
    pub temperature_limit_c: f64,
    pub spool: SpoolMap,
    /// Whether the spool map came from calibration.
    pub calibrated: bool,
}

/// What the observer sees each cycle (borrowed from the loop's buffers).
#[derive(Debug, Clone, Copy)]
pub struct CycleView<'a> {
    /// Since the start of the run (transport clock).
    pub time_s: f64,
    /// Trajectory time (stops while frozen).
    pub trajectory_s: f64,
    /// Joint targets after the limits (the last ones sent).
    pub target_rad: &'a [f64],
    /// One per servo (tendon order).
    pub commanded_ticks: &'a [i32],
    pub measured_ticks: &'a [Option<i32>],
    pub current_ma: &'a [Option<f64>],
    pub estimated_rad: &'a [f64],
    /// From the present currents (N), one per tendon.
    pub tension_n: &'a [f64],
    /// Whether goals were sent this cycle.
    pub sent: bool,
}

/// What a [`CycleView`] of a cycle carries besides the controller's buffers.
#[derive(Debug, Clone, Copy)]
struct PendingCycle {
    time_s: f64,
    trajectory_s: f64,
    sent: bool,
}

/// The end of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport {
    pub timing: TimingReport,
    pub cycles: u64,
    /// Cycles in which nothing was sent (stale or missing readings, reboots, cooling).
    pub frozen_cycles: u64,
    pub estimated_rad: Vec<f64>,
    pub tensions_n: Vec<f64>,
    /// Everything the limiters clamped in the first cycle that clamped (evidence of what a
    /// target asked for).
    pub first_clamps: Vec<Clamped>,
    /// Notices of the fault policy and the loop, in order ([`Notices`]: a count that runs
    /// up cycle after cycle is one line per servo, its longest run).
    pub notices: Vec<String>,
    /// Stalls of the loop as long as the Bus Watchdog (or that tripped it), ridden out.
    pub stalls: u32,
    /// The longest gap between two cycles of at least half the watchdog (s; 0 if none).
    pub longest_stall_s: f64,
}

/// A command computed ahead for a trajectory instant (its targets and ticks are in the
/// controller's `next_` buffers).
#[derive(Debug)]
struct PreparedCommand {
    trajectory_s: f64,
    clamps: Vec<Clamped>,
    moving: bool,
}

/// The loop's state across moves: servo setup, spool maps, limiters, fault monitor,
/// estimate and buffers.
pub struct Controller<'h> {
    hand: &'h Hand,
    options: LoopOptions,
    servos: Vec<ServoSetup>,
    ids: Vec<u8>,
    use_fast_read: bool,
    joint_limiter: JointLimiter,
    length_limiter: LengthLimiter,
    length_limits: Vec<LengthLimits>,
    monitor: FaultMonitor,
    read: SyncReadData,
    eq: Equilibrium,
    pre: PretensionedLengths,
    /// Multi-turn correction per servo (a reboot loses the turn count).
    turn_offset_ticks: Vec<i64>,
    measured_ticks: Vec<Option<i32>>,
    current_ma: Vec<Option<f64>>,
    read_at: Vec<Option<Duration>>,
    hardware_error: Vec<u8>,
    temperature_c: Vec<f64>,
    tension_n: Vec<f64>,
    available_mm: Vec<f64>,
    commanded_ticks: Vec<i32>,
    /// The Sync Write of goal positions, reused from cycle to cycle.
    goal_writes: Vec<(u8, [u8; 4])>,
    /// Scratch tendon lengths (mm): the command's, then the estimate's.
    lengths_mm: Vec<f64>,
    /// The next cycle's command, prepared while this cycle's reply is on the wire, and
    /// its buffers (swapped in when it is used).
    prepared: Option<PreparedCommand>,
    next_target_rad: Vec<f64>,
    next_commanded_ticks: Vec<i32>,
    readings: Vec<ServoReading>,
    /// The last cycle, whose joint estimate and observer row are made while the next
    /// cycle's request and reply are on the wire, and the command it sent.
    pending: Option<PendingCycle>,
    pending_target_rad: Vec<f64>,
    pending_commanded_ticks: Vec<i32>,
    target_rad: Vec<f64>,
    held: Vec<bool>,
    pending_restore: Vec<bool>,
    sweep: usize,
    moving: bool,
    notices: Notices,
    /// Bus Watchdog of every servo while a run goes (20 ms units; 0: off).
    watchdog_units: u8,
    /// Inside a stretch of targets the pretension cannot hold (noted once per stretch).
    pretension_unheld: bool,
    /// Tendons the plan of this cycle's target lets go slack: no slack fault for them.
    planned_slack: Vec<bool>,
    /// Each spool's present speed, from the state read.
    speed_rad_s: Vec<f64>,
    next_planned_slack: Vec<bool>,
    stop: Option<&'static AtomicBool>,
    started_at: Instant,
    /// Where the spools were at start, until the first move has wound them in.
    take_up: Option<TakeUp>,
    /// The port, where a read found it gone (unplugged, the simulator ended): the run ends.
    port_gone: Option<String>,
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

/// Peak string speed of the take-up (mm/s).
pub const TAKE_UP_MM_PER_S: f64 = 20.0;
/// Less than this much string (mm) between a spool and its first goal needs no take-up.
pub const TAKE_UP_MIN_MM: f64 = 0.5;

fn bus(during: impl Into<String>) -> impl FnOnce(DriverError) -> ControlError {
    let during = during.into();
    move |source| ControlError::Bus { during, source }
}

/// Pretensioned lengths for pose `q`, the first plan that holds it: every tendon taut at
/// the configured pretension; then tendons the pose needs no pull from let go slack
/// (a pose the chain cannot hold with all of them pulling: a hook, a fist); then, where a
/// tendon would pass its tension limit, at a half and a quarter of the pretension (less
/// pull on the antagonists leaves less for the agonists to overcome).
fn pretensioned(
    hand: &Hand,
    q: &[f64],
    pretension_n: f64,
    out: &mut PretensionedLengths,
) -> Result<(), solve::SolveError> {
    let slack = |target_n: f64| Pretension { target_n, floor_n: 0.0, slack_mm: PLANNED_SLACK_MM };
    let plans = [
        Pretension::taut(pretension_n),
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

/// What a caught panic said.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

/// The tension (N) a spool of `radius_mm` pulls with at `current_ma` (either sign).
fn tension_from_current_n(model: Model, current_ma: f64, radius_mm: f64) -> f64 {
    current_ma.abs() * 1e-3 * model.motor().torque_constant_nm_per_a() / (radius_mm * 1e-3)
}

/// The current (mA) a spool of `radius_mm` needs to pull with `tension_n`: the inverse.
fn current_for_tension_ma(model: Model, tension_n: f64, radius_mm: f64) -> f64 {
    tension_n * radius_mm * 1e-3 / model.motor().torque_constant_nm_per_a() * 1e3
}

/// Whether servo `id`'s spool pulls its tendon as the last controller left it: torque on,
/// and the tension its current makes at least `slack_below_n`.
fn pulls_its_tendon<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    model: Model,
    radius_mm: f64,
    slack_below_n: f64,
) -> Result<bool, DriverError> {
    if client.read_u8(id, address::TORQUE_ENABLE)?.value == 0 {
        return Ok(false);
    }
    let current_ma =
        f64::from(client.read_i16(id, address::PRESENT_CURRENT)?.value) * model.current_a_per_lsb() * 1e3;
    Ok(tension_from_current_n(model, current_ma, radius_mm) >= slack_below_n)
}

/// Whole turns to add to a spool's present position (ticks; the servo's Homing Offset
/// `homing_ticks`) to put it in the frame of its calibrated zero offset. At power-on a
/// servo's count restarts within one turn of its Homing Offset; a reading outside that turn
/// means the servo has been powered since a controller put it in the calibration's frame,
/// and is kept where the string it leaves is one the finger can take up (`path_range_mm`, up
/// to half a turn of slack): a finger the last move left flexed may be most of a turn from
/// its zero offset. Otherwise the nearest turn to the zero offset (the hand taken to be
/// within half a turn of string of its reference pose) where that is plausible, else the
/// plausible turn nearest to it, else the nearest. A spool `pulling` its tendon (as the last
/// controller left it) has no slack: only a string within the tendon's path range is
/// plausible, which tells a flexed finger inside its power-on turn from a slack one.
fn matching_turns(
    spool: &SpoolMap,
    present_ticks: i32,
    homing_ticks: i32,
    path_range_mm: (f64, f64),
    pulling: bool,
) -> i64 {
    let plausible = |turns: i64| {
        let ticks = i64::from(present_ticks) + turns * 4096;
        let Ok(ticks) = i32::try_from(ticks) else { return false };
        let string_mm = spool.available_string_length_mm(ticks);
        // Slack up to half a turn of string (as much as the nearest turn could take up),
        // none on a pulling spool beyond what the estimate may be off.
        let slack_mm = if pulling { TURN_MATCH_TAUT_MM } else { std::f64::consts::PI * spool.radius_mm() };
        string_mm >= path_range_mm.0 - TURN_MATCH_TAUT_MM && string_mm <= path_range_mm.1 + slack_mm
    };
    let since_power_on = i64::from(present_ticks) - i64::from(homing_ticks);
    if !(0..4096).contains(&since_power_on) && plausible(0) {
        return 0;
    }
    let nearest = ((f64::from(spool.zero_offset_ticks()) - f64::from(present_ticks)) / 4096.0).round() as i64;
    if plausible(nearest) {
        return nearest;
    }
    (nearest - 2..=nearest + 2)
        .filter(|&k| plausible(k))
        .min_by_key(|k| (k - nearest).abs())
        .unwrap_or(nearest)
}

/// Largest Homing Offset the X-series take (ticks).
const MAX_HOMING_OFFSET_TICKS: u32 = 1_044_479;

/// How much shorter than its shortest path a string may read (its stretch under tension)
/// for a spool reading to be plausible.
const TURN_MATCH_TAUT_MM: f64 = 3.0;

/// Each tendon's shortest and longest path over its chain's joint ranges, sampled at
/// each joint's limits and middle (limits and constraints applied).
fn path_ranges_mm(hand: &Hand) -> Result<Vec<(f64, f64)>, ControlError> {
    let mut ranges = vec![(f64::INFINITY, f64::NEG_INFINITY); hand.tendon_count()];
    let mut lengths = vec![0.0; hand.tendon_count()];
    for (ci, chain) in hand.chains.iter().enumerate() {
        let m = &chain.model;
        let n = m.joint_count;
        let mut q = hand.rest_pose();
        for code in 0..3usize.pow(n as u32) {
            let local = &mut q[hand.chain_joints(ci)];
            let mut c = code;
            for (v, joint) in local.iter_mut().zip(&m.joints[..n]) {
                let (lo, hi) = (joint.min_rad, joint.max_rad);
                *v = [lo, 0.5 * (lo + hi), hi][c % 3];
                c /= 3;
            }
            m.clamp(local);
            solve::tendon_lengths(hand, &q, &mut lengths)?;
            for &t in &chain.tendon_ids {
                ranges[t] = (ranges[t].0.min(lengths[t]), ranges[t].1.max(lengths[t]));
            }
        }
    }
    Ok(ranges)
}

/// Below this a spool counts as standing still (about 2 rpm, 8 velocity units).
const STUCK_BELOW_RAD_S: f64 = 0.2;

/// How much more than a spool pulls at the end of a move its pose hold allows.
const POSE_HOLD_MARGIN: f64 = 1.25;

/// Share of a tendon's tension limit its spool's Goal Current allows at stall.
const TENSION_CAP_SHARE: f64 = 0.95;

/// String left over a tendon the plan lets go slack (mm): clear of the path, not so much
/// that taking it up again is slow.
const PLANNED_SLACK_MM: f64 = 1.0;

/// `ma` in a model's Goal Current units (raw, rounded, within the register's range).
pub(crate) fn current_raw(model: Model, ma: f64) -> i16 {
    let lsb_ma = model.current_a_per_lsb() * 1e3;
    (ma / lsb_ma).round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

impl<'h> Controller<'h> {
    /// Sets up every servo the hand's tendons name and reads the starting state.
    /// `measured[t]`: calibrated spool parameters of tendon `t`, if any.
    pub fn start<T: Transport>(
        client: &mut Client<T>,
        hand: &'h Hand,
        measured: &[Option<MeasuredSpool>],
        options: LoopOptions,
    ) -> Result<Controller<'h>, ControlError> {
        // A slow answer during setup (a busy machine, a simulator short of CPU) is no
        // missed deadline of the loop: the setup waits as one-shot commands do, and the
        // loop then gets its own margin back.
        let loop_margin_us = client.config().margin_us;
        client.config_mut().margin_us = loop_margin_us.max(ONE_SHOT_MARGIN_US);
        let mut touched = None;
        // A panic in the set-up is caught as the run's is: the servos still go safe.
        let started = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            Self::set_up(client, hand, measured, options, &mut touched)
        }));
        // A start that fails once it has written to the servos leaves them in the safe
        // state, read back (a servo set up before the one that failed is torque-on).
        let started = match (started, touched) {
            (Ok(Err(e)), Some(servos)) => {
                let safe = safe_state::enter(client, &servos, options.policy.safe_state);
                Err(ControlError::Stopped { source: Box::new(e), safe })
            }
            (Ok(started), _) => started,
            (Err(panic), servos) => {
                let safe = safe_state::enter(client, &servos.unwrap_or_default(), options.policy.safe_state);
                Err(ControlError::Panicked { message: panic_message(panic.as_ref()), safe })
            }
        };
        client.config_mut().margin_us = loop_margin_us;
        started
    }

    /// `touched` is set, to every servo the hand names, before the first write to any.
    fn set_up<T: Transport>(
        client: &mut Client<T>,
        hand: &'h Hand,
        measured: &[Option<MeasuredSpool>],
        options: LoopOptions,
        touched: &mut Option<Vec<SafeServo>>,
    ) -> Result<Controller<'h>, ControlError> {
        options.check(hand)?;
        let nt = hand.tendon_count();
        if measured.len() != nt {
            return Err(ControlError::LengthMismatch {
                what: "measured spools vs tendons",
                expected: nt,
                actual: measured.len(),
            });
        }
        for (i, t) in hand.tendons.iter().enumerate() {
            if let Some(o) = hand.tendons[..i].iter().find(|o| o.spool.servo_id == t.spool.servo_id) {
                return Err(ControlError::SharedServo {
                    id: t.spool.servo_id,
                    first: o.name.clone(),
                    second: t.name.clone(),
                });
            }
        }
        let watchdog_units = options.watchdog_ms.div_ceil(WATCHDOG_UNIT_MS);
        if watchdog_units > 127 {
            return Err(ControlError::NotPositive {
                what: "bus watchdog (ms, at most 2540)",
                value: f64::from(options.watchdog_ms),
            });
        }
        let rest = hand.rest_pose();
        let mut rest_lengths = vec![0.0; nt];
        solve::tendon_lengths(hand, &rest, &mut rest_lengths)?;
        // Only calibrated spools have turns to match.
        let path_ranges =
            if measured.iter().any(Option::is_some) { path_ranges_mm(hand)? } else { Vec::new() };

        // Every servo must answer before any is touched: a missing one leaves the hand as it was.
        let mut pings = Vec::with_capacity(nt);
        for tendon in &hand.tendons {
            let id = tendon.spool.servo_id;
            pings.push(
                client.ping(id).map_err(bus(format!("looking for the servo of tendon `{}`", tendon.name)))?,
            );
        }
        // A servo with a latched hardware error refuses torque: report it and touch nothing.
        let mut faults = Vec::new();
        for p in &pings {
            let status = client
                .read_u8(p.id, address::HARDWARE_ERROR_STATUS)
                .map_err(bus(format!("reading servo {}'s hardware error status", p.id)))?;
            if status.value != 0 {
                faults.push(Fault {
                    id: p.id,
                    kind: FaultKind::HardwareError(HardwareErrorStatus(status.value)),
                });
            }
        }
        if !faults.is_empty() {
            return Err(ControlError::HardwareErrorAtStart { faults });
        }
        let models = pings
            .iter()
            .map(|p| {
                let number = p.model_number.unwrap_or(0);
                Model::from_number(number)
                    .ok_or(ControlError::UnknownModel { id: p.id, model_number: number })
            })
            .collect::<Result<Vec<_>, _>>()?;
        *touched = Some(
            pings
                .iter()
                .zip(&models)
                .map(|(p, &model)| SafeServo {
                    id: p.id,
                    model,
                    // Not read yet: the hold current is low anyway.
                    current_limit_ma: f64::INFINITY,
                    hold_ticks: None,
                    hold_ma: None,
                })
                .collect(),
        );
        let mut servos = Vec::with_capacity(nt);
        let mut turn_offsets = Vec::with_capacity(nt);
        let mut start_ticks = Vec::with_capacity(nt);
        for (t, tendon) in hand.tendons.iter().enumerate() {
            let id = tendon.spool.servo_id;
            let ping = pings[t];
            let model = models[t];
            let during = |what: &str| format!("setting up servo {id} (tendon `{}`): {what}", tendon.name);
            // Whether the spool pulls its tendon as the last controller left it (torque on,
            // current flowing): its string is taut then, which decides its turn below.
            let pulling = match measured[t] {
                Some(m) => pulls_its_tendon(client, id, model, m.radius_mm, options.slack_below_n)
                    .map_err(bus(during("torque enable and present current")))?,
                // Uncalibrated spools have no turns to match.
                None => false,
            };
            client.write_u8(id, address::TORQUE_ENABLE, 0).map_err(bus(during("torque off")))?;
            // A watchdog that tripped when the last controller went away refuses every goal
            // (Range Error) until it is cleared.
            client.write_u8(id, address::BUS_WATCHDOG, 0).map_err(bus(during("bus watchdog clear")))?;
            let mode = client.read_u8(id, address::OPERATING_MODE).map_err(bus(during("operating mode")))?;
            if mode.value != CURRENT_BASED_POSITION {
                client
                    .write_u8(id, address::OPERATING_MODE, CURRENT_BASED_POSITION)
                    .map_err(bus(during("operating mode 5 (current-based position)")))?;
            }
            let limit = client.read_u16(id, address::CURRENT_LIMIT).map_err(bus(during("current limit")))?;
            let current_limit_ma = f64::from(limit.value) * model.current_a_per_lsb() * 1e3;
            // Nor may a stalled spool pull its tendon past the tendon's own limit.
            let radius_mm = measured[t].map_or(tendon.spool.radius_mm, |m| m.radius_mm);
            let by_tension_ma =
                TENSION_CAP_SHARE * current_for_tension_ma(model, tendon.max_tension_n, radius_mm);
            let goal_current_ma = options.goal_current_ma.min(current_limit_ma).min(by_tension_ma);
            let temp_limit =
                client.read_u8(id, address::TEMPERATURE_LIMIT).map_err(bus(during("temperature limit")))?;
            let mut present = client
                .read_i32(id, address::PRESENT_POSITION)
                .map_err(bus(during("present position")))?
                .value;
            let (spool, calibrated) = match measured[t] {
                Some(m) => {
                    (SpoolMap::new(m.zero_offset_ticks, m.radius_mm, m.direction, rest_lengths[t])?, true)
                }
                None => (
                    SpoolMap::new(present, tendon.spool.radius_mm, tendon.spool.winding, rest_lengths[t])?,
                    false,
                ),
            };
            // Put the servo's own position in the calibration's frame of turns, in its
            // Homing Offset (torque is off): the next controller finds it there for as long
            // as the servo stays powered.
            let mut turn_offset = 0i64;
            if calibrated {
                let homing =
                    client.read_i32(id, address::HOMING_OFFSET).map_err(bus(during("homing offset")))?.value;
                let turns = matching_turns(&spool, present, homing, path_ranges[t], pulling);
                if turns != 0 {
                    let shifted = i64::from(homing) + turns * 4096;
                    let written = i32::try_from(shifted)
                        .ok()
                        .filter(|h| h.unsigned_abs() <= MAX_HOMING_OFFSET_TICKS)
                        .map(|h| client.write_i32(id, address::HOMING_OFFSET, h));
                    match written {
                        Some(Ok(_)) => {
                            present = client
                                .read_i32(id, address::PRESENT_POSITION)
                                .map_err(bus(during("present position after the homing offset")))?
                                .value;
                        }
                        // Out of the register's range or refused: the loop adds the turns itself.
                        _ => turn_offset = turns * 4096,
                    }
                }
            }
            client
                .write_i32(id, address::GOAL_POSITION, present)
                .map_err(bus(during("goal position = present")))?;
            client
                .write(id, address::GOAL_CURRENT, &current_raw(model, goal_current_ma).to_le_bytes())
                .map_err(bus(during("goal current")))?;
            // The watchdog is armed by each run, right before its first command.
            client.write_u8(id, address::TORQUE_ENABLE, 1).map_err(bus(during("torque on")))?;
            turn_offsets.push(turn_offset);
            start_ticks.push((i64::from(present) + turn_offset) as i32);
            servos.push(ServoSetup {
                id,
                model,
                firmware_version: ping.firmware_version,
                current_limit_ma,
                goal_current_ma,
                temperature_limit_c: f64::from(temp_limit.value),
                spool,
                calibrated,
            });
        }
        let temperature_c = Vec::new();
        let ids: Vec<u8> = servos.iter().map(|s| s.id).collect();
        let use_fast_read =
            servos.iter().all(|s| !matches!(s.firmware_version, Some(v) if v < FAST_READ_FIRMWARE));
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
        let monitor = FaultMonitor::new(options.policy, guards)?;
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
        let mut c = Controller {
            hand,
            options,
            joint_limiter: joint_limiter(hand)?,
            length_limiter,
            length_limits,
            monitor,
            read: SyncReadData::new(),
            eq: Equilibrium::new(hand),
            pre: PretensionedLengths::new(hand),
            turn_offset_ticks: turn_offsets,
            measured_ticks: vec![None; nt],
            current_ma: vec![None; nt],
            read_at: vec![None; nt],
            hardware_error: vec![0; nt],
            temperature_c,
            tension_n: vec![0.0; nt],
            available_mm: rest_lengths,
            commanded_ticks: servos.iter().map(|s| s.spool.zero_offset_ticks()).collect(),
            goal_writes: Vec::with_capacity(nt),
            lengths_mm: Vec::with_capacity(nt),
            prepared: None,
            next_target_rad: Vec::with_capacity(hand.joint_count()),
            next_commanded_ticks: vec![0; nt],
            readings: Vec::with_capacity(nt),
            pending: None,
            pending_target_rad: Vec::with_capacity(hand.joint_count()),
            pending_commanded_ticks: Vec::with_capacity(nt),
            target_rad: rest,
            held: vec![false; nt],
            pending_restore: vec![false; nt],
            sweep: 0,
            moving: false,
            notices: Notices::default(),
            watchdog_units: watchdog_units as u8,
            pretension_unheld: false,
            planned_slack: vec![false; hand.tendon_count()],
            speed_rad_s: vec![0.0; hand.tendon_count()],
            next_planned_slack: vec![false; hand.tendon_count()],
            stop: None,
            started_at: client.transport().now(),
            take_up: Some(TakeUp { from_ticks: start_ticks, duration_s: None }),
            port_gone: None,
            servos,
            ids,
            use_fast_read,
        };
        c.temperature_c = vec![0.0; nt];
        for i in 0..nt {
            let id = c.ids[i];
            let t = client
                .read_u8(id, address::PRESENT_TEMPERATURE)
                .map_err(bus(format!("reading servo {id}'s temperature")))?;
            c.temperature_c[i] = f64::from(t.value);
        }
        c.read_state(client);
        c.estimate_tensions();
        c.estimate_joints();
        if let Some(q) = c.measured_ticks.iter().all(Option::is_some).then(|| c.eq.joints_rad.clone()) {
            c.target_rad = q;
        }
        for (i, s) in c.servos.iter().enumerate() {
            if let Some(ticks) = c.measured_ticks[i] {
                c.commanded_ticks[i] = ticks;
            } else {
                c.commanded_ticks[i] = s.spool.zero_offset_ticks();
            }
        }
        Ok(c)
    }

    /// Checks `stop` every cycle: when set, the loop ends in the safe state.
    pub fn set_stop_flag(&mut self, stop: &'static AtomicBool) {
        self.stop = Some(stop);
    }

    pub fn servos(&self) -> &[ServoSetup] {
        &self.servos
    }

    /// The servos whose Goal Current the set-up capped below the one asked for (by the
    /// Current Limit or the tendon's tension limit), to be said aloud.
    pub fn goal_current_caps(&self) -> Vec<GoalCurrentCap> {
        goal_current_caps(self.hand, &self.servos, self.options.goal_current_ma)
    }

    pub fn uses_fast_sync_read(&self) -> bool {
        self.use_fast_read
    }

    /// The present joint estimate (rad).
    pub fn estimate_rad(&self) -> &[f64] {
        &self.eq.joints_rad
    }

    /// The joint limits and constraints every target passes through.
    pub fn joint_limiter(&self) -> &JointLimiter {
        &self.joint_limiter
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

    /// Joint limits, abduction range and couplings; returns what changed.
    pub fn clamp_pose(&self, q: &mut [f64]) -> Result<Vec<Clamped>, ControlError> {
        let clamps = self.joint_limiter.limit(q)?;
        for (ci, chain) in self.hand.chains.iter().enumerate() {
            chain.model.clamp(&mut q[self.hand.chain_joints(ci)]);
        }
        Ok(clamps)
    }

    /// Plays `trajectory` on the bus. `observer` sees every cycle (the CSV log, the
    /// demo's animation); its error stops the loop in the safe state, as does every other
    /// error: an error of a run always carries the [`SafeReport`] of what the servos read
    /// back ([`ControlError::safe_report`]).
    pub fn run<T: Transport>(
        &mut self,
        client: &mut Client<T>,
        trajectory: &Trajectory,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<RunReport, ControlError> {
        // A panic in the loop (or the observer) is caught here so that the hand still goes
        // to its safe state; the panic hook has printed it already.
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            self.run_trajectory(client, trajectory, observer)
        }));
        match result {
            Ok(Err(e)) if e.safe_report().is_none() => {
                let safe = self.go_safe(client, self.options.policy.safe_state);
                Err(ControlError::Stopped { source: Box::new(e), safe })
            }
            Ok(result) => result,
            Err(panic) => {
                let safe = self.go_safe(client, self.options.policy.safe_state);
                Err(ControlError::Panicked { message: panic_message(panic.as_ref()), safe })
            }
        }
    }

    /// Runs `work` (planning and running moves) so that a panic anywhere in it, not only in
    /// the loop, still ends with every servo in the safe state, read back.
    pub fn guard<T: Transport, R>(
        &mut self,
        client: &mut Client<T>,
        work: impl FnOnce(&mut Self, &mut Client<T>) -> Result<R, ControlError>,
    ) -> Result<R, ControlError> {
        let done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&mut *self, &mut *client)));
        done.unwrap_or_else(|panic| {
            let safe = self.go_safe(client, self.options.policy.safe_state);
            Err(ControlError::Panicked { message: panic_message(panic.as_ref()), safe })
        })
    }

    /// The end of a command that drives the hand: every servo in the policy's safe state,
    /// read back. A hold keeps the pose the move reached: each spool at what it pulls now
    /// and a quarter more (at least the state's hold current, at most its moving Goal
    /// Current), so the hand neither sags nor pulls harder than the pose needs.
    pub fn finish<T: Transport>(&mut self, client: &mut Client<T>) -> SafeReport {
        let state = self.options.policy.safe_state;
        let mut servos = self.safe_servos();
        if let SafeState::HoldLowCurrent { current_ma } = state {
            for (i, s) in servos.iter_mut().enumerate() {
                // The last tension read (a reading lost to the line keeps the one before).
                let setup = &self.servos[i];
                let pulls_ma =
                    current_for_tension_ma(setup.model, self.tension_n[i], setup.spool.radius_mm())
                        * POSE_HOLD_MARGIN;
                s.hold_ma =
                    Some(pulls_ma.max(current_ma).min(self.servos[i].goal_current_ma.max(current_ma)));
            }
        }
        self.enter_safe_state(client, &servos, state)
    }

    fn run_trajectory<T: Transport>(
        &mut self,
        client: &mut Client<T>,
        trajectory: &Trajectory,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<RunReport, ControlError> {
        let nj = self.hand.joint_count();
        if trajectory.joint_count() != nj {
            return Err(ControlError::LengthMismatch {
                what: "trajectory joints vs hand joints",
                expected: nj,
                actual: trajectory.joint_count(),
            });
        }
        let start = client.transport().now();
        self.started_at = start;
        let rate = FixedRate::new(start.0, self.options.rate_hz)?;
        let period = rate.period();
        let mut timing = LoopTiming::new(self.options.rate_hz)?;
        // Room for the planned cycles (up to a cap; a free-running loop has no plan), so
        // that the steady-state cycle does not allocate.
        let planned = trajectory.duration_s() * self.options.rate_hz.min(MAX_PLANNED_RATE_HZ);
        timing.reserve((planned.ceil() as usize).saturating_add(2).min(MAX_RESERVED_CYCLES));
        let mut sample = JointSample::default();
        let mut traj_s = 0.0;
        let mut last_cycle: Option<Duration> = None;
        let mut proceed = true;
        let mut cycles = 0u64;
        let mut frozen = 0u64;
        let mut first_clamps = Vec::new();
        let mut stalls = 0u32;
        let mut longest_stall = Duration::ZERO;
        let watchdog = Duration::from_millis(u64::from(self.watchdog_units) * u64::from(WATCHDOG_UNIT_MS));
        // The trajectory's clock runs at most this far in one cycle: a stall does not make
        // the goals jump, the move goes on from where the hand was.
        let max_step = (4 * period).max(MAX_TRAJECTORY_STEP);
        let mut held_before = self.held.clone();
        self.notices.clear();
        // A command prepared in an earlier run belongs to another trajectory.
        self.prepared = None;
        self.arm_watchdog(client)?;
        loop {
            let now = client.transport().now().0;
            let (_, slot) = rate.next_slot(now);
            if slot > now {
                client.transport_mut().sleep(slot - now);
            }
            let cycle_start = client.transport().now().0;
            let deadline = slot + period;
            if self.stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
                let safe = self.go_safe(client, self.options.policy.safe_state);
                // The hand is safe first; the last cycle's row is still logged.
                let _ = self.finish_pending(observer);
                let cause = crate::control::interrupt::requested().unwrap_or(StopCause::Signal(libc::SIGINT));
                return Err(ControlError::Interrupted { cause, safe });
            }
            // A stall (the process not run: a loaded host, SIGSTOP) may have outlasted the
            // servos' Bus Watchdog, which then stopped them and refuses goals: read it,
            // clear and re-arm it, and go on; too many stalls end the run with that cause.
            if let Some(gap) = last_cycle.map(|last| cycle_start - last) {
                if !watchdog.is_zero() && gap >= watchdog / 2 {
                    let tripped = self.rearm_after_stall(client)?;
                    longest_stall = longest_stall.max(gap);
                    if gap >= watchdog || tripped > 0 {
                        stalls += 1;
                        self.notices.push(format!(
                            "the loop stalled {:.0} ms (the servos' Bus Watchdog is {} ms): {tripped} servo(s) read tripped and had stopped; cleared, re-armed, the move resumed from where the hand was",
                            gap.as_secs_f64() * 1e3,
                            watchdog.as_millis()
                        ));
                    }
                    if stalls > self.options.stalls_allowed {
                        let safe = self.go_safe(client, self.options.policy.safe_state);
                        return Err(ControlError::LoopStalled {
                            stalls,
                            longest_ms: longest_stall.as_secs_f64() * 1e3,
                            watchdog_ms: watchdog.as_millis() as u32,
                            safe,
                        });
                    }
                }
            }
            // 1. Command (only from a fresh, healthy decision), 2. read back.
            let sent = if proceed {
                let mut period = None;
                if let Some(last) = last_cycle {
                    let p = cycle_start - last;
                    period = Some(p);
                    traj_s += p.min(max_step).as_secs_f64();
                }
                let t_s = traj_s.min(trajectory.duration_s());
                let clamps = match self.prepared.take() {
                    // Prepared while the last reply was on the wire, for about this instant.
                    Some(p) if (p.trajectory_s - t_s).abs() <= PREPARED_WITHIN.as_secs_f64() => {
                        self.swap_next_command();
                        self.moving = p.moving;
                        p.clamps
                    }
                    _ => {
                        trajectory.sample_into(t_s, &mut sample);
                        self.moving = self.is_moving(&sample);
                        self.command(&sample.position_rad)?
                    }
                };
                if first_clamps.is_empty() && !clamps.is_empty() {
                    first_clamps = clamps;
                }
                if self.take_up_step(traj_s) {
                    // Loose string is expected while it is wound in.
                    self.moving = true;
                }
                self.goal_writes.clear();
                self.goal_writes.extend(
                    self.ids.iter().zip(&self.commanded_ticks).zip(&self.turn_offset_ticks).map(
                        |((&id, &ticks), &turns)| (id, ((i64::from(ticks) - turns) as i32).to_le_bytes()),
                    ),
                );
                // The next cycle's command, if it starts one period from now.
                let next =
                    period.map(|p| (trajectory, (traj_s + p.as_secs_f64()).min(trajectory.duration_s())));
                self.send_goals_and_read_state(client, next, &mut sample, observer)
            } else {
                frozen += 1;
                self.prepared = None;
                self.finish_pending(observer).map(|()| {
                    self.read_state(client);
                    false
                })
            };
            let sent = match sent {
                Ok(sent) => sent,
                Err(e) => return Err(self.observer_failed(client, e)),
            };
            last_cycle = Some(cycle_start);
            // 3. Estimate: the tensions now (the fault policy needs them), the joints while
            // the next cycle's request and reply are on the wire.
            self.estimate_tensions();
            // A port that is gone answers no more: no silence to wait out.
            if let Some(port) = self.port_gone.take() {
                let safe = self.go_safe(client, self.options.policy.safe_state);
                return Err(ControlError::PortGone { port, safe });
            }
            // 4. Decide.
            let now = client.transport().now().0;
            self.gather_readings();
            let decision = self.monitor.check(now, &self.readings)?;
            for n in &decision.notices {
                self.notices.push_notice(n);
            }
            match &decision.action {
                Action::Safe { state, faults } => {
                    let faults = self.attribute_to_watchdog(client, faults);
                    let safe = self.go_safe(client, *state);
                    return Err(ControlError::Fault { safe, faults });
                }
                Action::Freeze => proceed = false,
                Action::Continue => proceed = true,
            }
            for &id in &decision.reboot {
                if let Some(i) = self.ids.iter().position(|&x| x == id) {
                    match client.reboot(id) {
                        Ok(_) => self.pending_restore[i] = true,
                        Err(e) => self.notices.push(format!("servo {id}: reboot failed: {e}")),
                    }
                }
            }
            for h in self.held.iter_mut() {
                *h = false;
            }
            for &id in &decision.held_at_zero_current {
                if let Some(i) = self.ids.iter().position(|&x| x == id) {
                    self.held[i] = true;
                }
            }
            if self.held != held_before {
                self.write_goal_currents(client);
                held_before.clone_from(&self.held);
            }
            self.restore_rebooted(client);
            cycles += 1;
            self.pending_target_rad.clone_from(&self.target_rad);
            self.pending_commanded_ticks.clone_from(&self.commanded_ticks);
            self.pending = Some(PendingCycle {
                time_s: (cycle_start - start.0).as_secs_f64(),
                trajectory_s: traj_s,
                sent,
            });
            timing.record(cycle_start, client.transport().now().0, deadline);
            if sent && traj_s >= trajectory.duration_s() {
                break;
            }
        }
        if let Err(e) = self.finish_pending(observer) {
            return Err(self.observer_failed(client, e));
        }
        Ok(RunReport {
            timing: timing.report(),
            cycles,
            frozen_cycles: frozen,
            estimated_rad: self.eq.joints_rad.clone(),
            tensions_n: self.tension_n.clone(),
            first_clamps,
            notices: self.notices.take(),
            stalls,
            longest_stall_s: longest_stall.as_secs_f64(),
        })
    }

    /// The take-up ramp at `elapsed_s` into the first move: blends the commanded ticks
    /// from the start positions; whether it is still on.
    fn take_up_step(&mut self, elapsed_s: f64) -> bool {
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
                .zip(take_up.from_ticks.iter().zip(&self.commanded_ticks))
                .map(|(s, (&from, &to))| (f64::from(to) - f64::from(from)).abs() * s.spool.mm_per_tick())
                .fold(0.0, f64::max);
            take_up.duration_s = Some(if largest_mm <= TAKE_UP_MIN_MM {
                0.0
            } else {
                crate::control::trajectory::duration_for_peak_speed(largest_mm, TAKE_UP_MM_PER_S)
            });
        }
        let duration_s = take_up.duration_s.unwrap_or(0.0);
        if elapsed_s >= duration_s {
            self.take_up = None;
            return false;
        }
        let (s, _, _) = crate::control::trajectory::min_jerk_profile(elapsed_s / duration_s);
        for (c, &from) in self.commanded_ticks.iter_mut().zip(&take_up.from_ticks) {
            *c = (f64::from(from) + s * (f64::from(*c) - f64::from(from))).round() as i32;
        }
        true
    }

    /// Target pose -> limited joints -> pretensioned lengths -> limited lengths -> ticks.
    fn command(&mut self, q: &[f64]) -> Result<Vec<Clamped>, ControlError> {
        self.target_rad.clear();
        self.target_rad.extend_from_slice(q);
        let mut clamps = self.joint_limiter.limit(&mut self.target_rad)?;
        for (ci, chain) in self.hand.chains.iter().enumerate() {
            chain.model.clamp(&mut self.target_rad[self.hand.chain_joints(ci)]);
        }
        // The scratch buffer is put back at the end (an error drops it: the loop stops).
        let mut lengths = std::mem::take(&mut self.lengths_mm);
        lengths.clear();
        match pretensioned(self.hand, &self.target_rad, self.options.pretension_n, &mut self.pre) {
            Ok(()) => {
                self.pretension_unheld = false;
                for (slack, &t) in self.planned_slack.iter_mut().zip(&self.pre.tensions_n) {
                    *slack = t <= 0.0;
                }
                lengths.extend_from_slice(&self.pre.lengths_mm);
            }
            Err(e) => {
                // No plan holds the pose (a tendon past its limit even at a quarter of the
                // pretension): command the bare paths, shortened by the pretension's
                // stretch, and let the length limits and the tension watch act.
                self.planned_slack.iter_mut().for_each(|s| *s = false);
                if !self.pretension_unheld {
                    self.pretension_unheld = true;
                    self.notices.push(format!("pretension: {e} (said once until a pose is held again)"));
                }
                lengths.resize(self.hand.tendon_count(), 0.0);
                solve::tendon_lengths(self.hand, &self.target_rad, &mut lengths)?;
                for (l, t) in lengths.iter_mut().zip(&self.hand.tendons) {
                    *l -= self.options.pretension_n / t.stiffness_n_per_mm;
                }
            }
        }
        clamps.extend(self.length_limiter.limit(&mut lengths)?);
        for (i, s) in self.servos.iter().enumerate() {
            let name = &self.hand.tendons[i].name;
            self.commanded_ticks[i] = s.spool.ticks_for_length(name, lengths[i], self.length_limits[i])?;
        }
        self.lengths_mm = lengths;
        Ok(clamps)
    }

    fn is_moving(&self, sample: &JointSample) -> bool {
        let speed = sample.velocity_rad_s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        speed >= self.options.slack_check_below_rad_s
    }

    /// The command buffers and the `next_` ones trade places.
    fn swap_next_command(&mut self) {
        std::mem::swap(&mut self.target_rad, &mut self.next_target_rad);
        std::mem::swap(&mut self.commanded_ticks, &mut self.next_commanded_ticks);
        std::mem::swap(&mut self.planned_slack, &mut self.next_planned_slack);
    }

    /// The command for `trajectory_s` into the `next_` buffers, kept in `self.prepared`
    /// (nothing is kept on an error: the cycle that needs it computes it again).
    fn prepare_command(&mut self, trajectory: &Trajectory, trajectory_s: f64, sample: &mut JointSample) {
        trajectory.sample_into(trajectory_s, sample);
        let moving = self.is_moving(sample);
        self.swap_next_command();
        let result = self.command(&sample.position_rad);
        self.swap_next_command();
        self.prepared = result.ok().map(|clamps| PreparedCommand { trajectory_s, clamps, moving });
    }

    /// Sends the goals in `goal_writes` and reads the state back: with Fast Sync Read, both
    /// requests in one write to the port, and, while they and the reply are on the wire,
    /// the command for `next` (a trajectory and an instant on it) prepared and the last
    /// cycle finished ([`Self::finish_pending`]). Returns whether the goals went out; an
    /// error is `observer`'s.
    fn send_goals_and_read_state<T: Transport>(
        &mut self,
        client: &mut Client<T>,
        next: Option<(&Trajectory, f64)>,
        sample: &mut JointSample,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<bool, ControlError> {
        if !self.use_fast_read {
            self.finish_pending(observer)?;
            let sent = match client.sync_write(address::GOAL_POSITION, &self.goal_writes) {
                Ok(()) => true,
                Err(e) => {
                    self.notices.push(format!("sync write of goal positions failed: {e}"));
                    false
                }
            };
            self.read_state(client);
            return Ok(sent);
        }
        // Lent out for the call, so that the preparation may use the controller meanwhile.
        let writes = std::mem::take(&mut self.goal_writes);
        let ids = std::mem::take(&mut self.ids);
        let mut read = std::mem::take(&mut self.read);
        let mut finished = Ok(());
        let result = client.sync_write_fast_sync_read_into_while(
            address::GOAL_POSITION,
            &writes,
            address::PRESENT_CURRENT,
            STATE_BYTES,
            &ids,
            &mut read,
            &mut || {
                if let Some((trajectory, t_s)) = next {
                    self.prepare_command(trajectory, t_s, sample);
                }
                finished = self.finish_pending(observer);
            },
        );
        self.goal_writes = writes;
        self.ids = ids;
        self.read = read;
        // Refused before sending, or the port failed: the goals may not have gone out.
        let sent = !matches!(
            result,
            Err(DriverError::Invalid { .. } | DriverError::NotAnswered { .. } | DriverError::Transport(_))
        );
        if let (false, Err(e)) = (sent, &result) {
            self.notices.push(format!("sync write of goal positions failed: {e}"));
        }
        // Before the next reading replaces them, should the request have gone out
        // without its wait (a port that failed at once).
        if finished.is_ok() {
            finished = self.finish_pending(observer);
        }
        self.take_state(client, result);
        finished.map(|()| sent)
    }

    /// The observer's error `e`, after the hand went to its safe state.
    fn observer_failed<T: Transport>(&mut self, client: &mut Client<T>, e: ControlError) -> ControlError {
        let safe = self.go_safe(client, self.options.policy.safe_state);
        ControlError::Observer { safe, message: e.to_string() }
    }

    /// The last cycle's joint estimate and its row for `observer`.
    fn finish_pending(
        &mut self,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<(), ControlError> {
        let Some(p) = self.pending.take() else { return Ok(()) };
        self.estimate_joints();
        observer(&CycleView {
            time_s: p.time_s,
            trajectory_s: p.trajectory_s,
            target_rad: &self.pending_target_rad,
            commanded_ticks: &self.pending_commanded_ticks,
            measured_ticks: &self.measured_ticks,
            current_ma: &self.current_ma,
            estimated_rad: &self.eq.joints_rad,
            tension_n: &self.tension_n,
            sent: p.sent,
        })
    }

    /// One Fast Sync Read (or Sync Read) of current, velocity and position, then
    /// [`Self::take_state`].
    fn read_state<T: Transport>(&mut self, client: &mut Client<T>) {
        let result = if self.use_fast_read {
            client.fast_sync_read_into(address::PRESENT_CURRENT, STATE_BYTES, &self.ids, &mut self.read)
        } else {
            client.sync_read_into(address::PRESENT_CURRENT, STATE_BYTES, &self.ids, &mut self.read)
        };
        self.take_state(client, result);
    }

    /// The state read into `self.read` (`result`: how the read went); the Hardware
    /// Error Status of servos raising the alert; the temperature of one servo per cycle
    /// (and of every alerting or cooling one).
    fn take_state<T: Transport>(&mut self, client: &mut Client<T>, result: Result<(), DriverError>) {
        let now = client.transport().now().0;
        if let Err(e) = result {
            if let DriverError::Transport(crate::bus::TransportError::Disconnected { port }) = &e {
                self.port_gone = Some(port.clone());
            }
            self.notices.push(format!("state read: {e}"));
        }
        let mut alerting = Vec::new();
        for i in 0..self.ids.len() {
            let id = self.ids[i];
            let Some(data) = self.read.get(id) else {
                self.measured_ticks[i] = None;
                self.current_ma[i] = None;
                continue;
            };
            if data.len() < usize::from(STATE_BYTES) {
                self.measured_ticks[i] = None;
                self.current_ma[i] = None;
                continue;
            }
            let raw_current = i16::from_le_bytes([data[0], data[1]]);
            let raw_velocity = i32::from_le_bytes([data[2], data[3], data[4], data[5]]);
            let raw_position = i32::from_le_bytes([data[6], data[7], data[8], data[9]]);
            let model = self.servos[i].model;
            self.speed_rad_s[i] =
                f64::from(raw_velocity) * crate::dynamixel::control_table::RAD_S_PER_VELOCITY_LSB;
            self.current_ma[i] = Some(f64::from(raw_current) * model.current_a_per_lsb() * 1e3);
            self.measured_ticks[i] = Some((i64::from(raw_position) + self.turn_offset_ticks[i]) as i32);
            self.read_at[i] = Some(now);
            let index = self.read.ids().iter().position(|&x| x == id);
            if index.is_some_and(|k| self.read.alert(k)) {
                alerting.push(i);
            } else {
                self.hardware_error[i] = 0;
            }
        }
        for &i in &alerting {
            let id = self.ids[i];
            match client.read_u8(id, address::HARDWARE_ERROR_STATUS) {
                Ok(r) => self.hardware_error[i] = r.value,
                Err(e) => self.notices.push(format!("servo {id}: hardware error status: {e}")),
            }
        }
        let n = self.ids.len();
        let swept = self.sweep % n.max(1);
        self.sweep = self.sweep.wrapping_add(1);
        for i in 0..n {
            let cooling = self.monitor.is_cooling(self.ids[i]).unwrap_or(false);
            if (self.options.temperature_sweep && i == swept) || alerting.contains(&i) || cooling {
                if let Ok(t) = client.read_u8(self.ids[i], address::PRESENT_TEMPERATURE) {
                    self.temperature_c[i] = f64::from(t.value);
                }
            }
        }
    }

    /// Tensions from the currents, string lengths from the spools.
    fn estimate_tensions(&mut self) {
        for (i, s) in self.servos.iter().enumerate() {
            self.tension_n[i] = match self.current_ma[i] {
                Some(ma) => tension_from_current_n(s.model, ma, s.spool.radius_mm()),
                None => self.tension_n[i],
            };
            if let Some(ticks) = self.measured_ticks[i] {
                self.available_mm[i] = s.spool.available_string_length_mm(ticks);
            }
        }
    }

    /// Joint angles from the string lengths (and, exactly, the stretch the tensions make).
    fn estimate_joints(&mut self) {
        let mut lengths = std::mem::take(&mut self.lengths_mm);
        lengths.clear();
        lengths.extend_from_slice(&self.available_mm);
        let mode = self.options.estimator;
        if mode == SimultaneousMode::Exact {
            // The string is stretched by its tension: the path is that much longer.
            for (i, t) in self.hand.tendons.iter().enumerate() {
                lengths[i] += self.tension_n[i] / t.stiffness_n_per_mm;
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
        let _ = solve::solve_lengths(self.hand, &lengths, &options, &mut self.eq);
        self.lengths_mm = lengths;
    }

    /// This cycle's readings for the fault policy, into `self.readings`.
    fn gather_readings(&mut self) {
        // A spool held at zero current takes the pull off its chain's other tendons too.
        let held_chain = |i: usize| {
            let chain = self.hand.tendons[i].chain;
            (0..self.ids.len()).any(|k| self.held[k] && self.hand.tendons[k].chain == chain)
        };
        let readings = (0..self.ids.len()).map(|i| ServoReading {
            id: self.ids[i],
            status: self.measured_ticks[i].map(|measured| ServoStatus {
                read_at: self.read_at[i].unwrap_or_default(),
                hardware_error: HardwareErrorStatus(self.hardware_error[i]),
                present_current_ma: self.current_ma[i].unwrap_or(0.0),
                temperature_c: self.temperature_c[i],
                tension_n: self.tension_n[i],
                slack: self.tension_n[i] < self.options.slack_below_n,
                expected_taut: self.options.expect_taut
                    && !held_chain(i)
                    && !self.moving
                    && !self.planned_slack[i],
                // A spool still turning is catching up; one at a standstill off its goal is stuck.
                following_error_mm: (!self.moving
                    && !held_chain(i)
                    && self.take_up.is_none()
                    && self.speed_rad_s[i].abs() < STUCK_BELOW_RAD_S)
                    .then(|| {
                        f64::from(self.commanded_ticks[i] - measured).abs()
                            * self.servos[i].spool.mm_per_tick()
                    }),
            }),
        });
        let mut out = std::mem::take(&mut self.readings);
        out.clear();
        out.extend(readings);
        self.readings = out;
    }

    /// The Bus Watchdog of every servo cleared and armed afresh: planning since the start
    /// or the last run (typing's IK for every key) may have outlasted it, and a tripped
    /// watchdog refuses every goal.
    fn arm_watchdog<T: Transport>(&self, client: &mut Client<T>) -> Result<(), ControlError> {
        if self.watchdog_units == 0 {
            return Ok(());
        }
        for value in [0, self.watchdog_units] {
            let writes: Vec<(u8, [u8; 1])> = self.ids.iter().map(|&id| (id, [value])).collect();
            client.sync_write(address::BUS_WATCHDOG, &writes).map_err(bus("arming the bus watchdogs"))?;
        }
        Ok(())
    }

    /// After a stall: how many servos read their watchdog tripped; every watchdog is
    /// cleared and armed again.
    fn rearm_after_stall<T: Transport>(&mut self, client: &mut Client<T>) -> Result<usize, ControlError> {
        let mut read = SyncReadData::new();
        // A lost reply only lowers the count; the clear and re-arm go out regardless.
        let _ = client.sync_read_into(address::BUS_WATCHDOG, 1, &self.ids, &mut read);
        let tripped = self
            .ids
            .iter()
            .filter(|&&id| read.get(id).is_some_and(|d| d.first() == Some(&WATCHDOG_TRIPPED)))
            .count();
        self.arm_watchdog(client)?;
        Ok(tripped)
    }

    fn write_goal_currents<T: Transport>(&mut self, client: &mut Client<T>) {
        let writes: Vec<(u8, [u8; 2])> = self
            .servos
            .iter()
            .zip(&self.held)
            .map(|(s, &held)| {
                let ma = if held { 0.0 } else { s.goal_current_ma };
                (s.id, current_raw(s.model, ma).to_le_bytes())
            })
            .collect();
        if let Err(e) = client.sync_write(address::GOAL_CURRENT, &writes) {
            self.notices.push(format!("sync write of goal currents failed: {e}"));
        }
    }

    /// After a reboot: RAM is back to defaults and the turn count lost. Goal position at
    /// the present one (corrected by whole turns), mode, goal current, watchdog, torque.
    fn restore_rebooted<T: Transport>(&mut self, client: &mut Client<T>) {
        for i in 0..self.ids.len() {
            if !self.pending_restore[i] {
                continue;
            }
            let s = self.servos[i];
            let id = s.id;
            let Ok(present) = client.read_i32(id, address::PRESENT_POSITION) else { continue };
            if let Some(before) = self.measured_ticks[i] {
                let turns = (f64::from(before) - f64::from(present.value)) / 4096.0;
                self.turn_offset_ticks[i] = turns.round() as i64 * 4096;
            }
            let ma = if self.held[i] { 0.0 } else { s.goal_current_ma };
            let steps = client
                .write_u8(id, address::TORQUE_ENABLE, 0)
                .and_then(|_| client.write_u8(id, address::BUS_WATCHDOG, 0))
                .and_then(|_| client.write_u8(id, address::OPERATING_MODE, CURRENT_BASED_POSITION))
                .and_then(|_| client.write_i32(id, address::GOAL_POSITION, present.value))
                .and_then(|_| {
                    client.write(id, address::GOAL_CURRENT, &current_raw(s.model, ma).to_le_bytes())
                })
                .and_then(|_| client.write_u8(id, address::TORQUE_ENABLE, 1))
                .and_then(|_| client.write_u8(id, address::BUS_WATCHDOG, self.watchdog_units));
            match steps {
                Ok(_) => {
                    self.pending_restore[i] = false;
                    self.notices
                        .push(format!("servo {id}: restored after reboot (mode 5, {ma:.0} mA, torque on)"));
                }
                Err(e) => {
                    self.notices.push(format!("servo {id}: restore after reboot failed, retrying: {e}"))
                }
            }
        }
    }

    /// Every servo as the safe state needs it: held where it was last read.
    fn safe_servos(&self) -> Vec<SafeServo> {
        self.servos
            .iter()
            .enumerate()
            .map(|(i, s)| SafeServo {
                id: s.id,
                model: s.model,
                current_limit_ma: s.current_limit_ma,
                hold_ma: None,
                hold_ticks: Some(
                    (i64::from(self.measured_ticks[i].unwrap_or(self.commanded_ticks[i]))
                        - self.turn_offset_ticks[i]) as i32,
                ),
            })
            .collect()
    }

    /// Puts every servo in `state` and reads them back ([`safe_state::enter`]).
    fn go_safe<T: Transport>(&mut self, client: &mut Client<T>, state: SafeState) -> SafeReport {
        let servos = self.safe_servos();
        self.enter_safe_state(client, &servos, state)
    }

    fn enter_safe_state<T: Transport>(
        &mut self,
        client: &mut Client<T>,
        servos: &[SafeServo],
        state: SafeState,
    ) -> SafeReport {
        // The loop's reply margin is tight; the safe state waits as one-shot commands do.
        let loop_margin_us = client.config().margin_us;
        client.config_mut().margin_us = loop_margin_us.max(ONE_SHOT_MARGIN_US);
        let report = safe_state::enter(client, servos, state);
        client.config_mut().margin_us = loop_margin_us;
        report
    }

    /// `faults` with a spool that did not follow its goal put down to its Bus Watchdog
    /// where that read tripped: a tripped servo stops and refuses goals, which looks like
    /// a jammed spool but is not one.
    fn attribute_to_watchdog<T: Transport>(
        &mut self,
        client: &mut Client<T>,
        faults: &[Fault],
    ) -> Vec<Fault> {
        let watchdog_ms = u32::from(self.watchdog_units) * WATCHDOG_UNIT_MS;
        faults
            .iter()
            .map(|f| match f.kind {
                FaultKind::NotFollowing { .. } | FaultKind::UnexpectedSlack { .. } if watchdog_ms > 0 => {
                    match client.read_u8(f.id, address::BUS_WATCHDOG) {
                        Ok(r) if r.value == WATCHDOG_TRIPPED => {
                            Fault { id: f.id, kind: FaultKind::WatchdogTripped { watchdog_ms } }
                        }
                        _ => f.clone(),
                    }
                }
                _ => f.clone(),
            })
            .collect()
    }

    /// Notices gathered since the last run ended (setup, safe-state writes).
    pub fn take_notices(&mut self) -> Vec<String> {
        self.notices.take()
    }
}

/// The hand's joint limits, couplings and shrinking abduction ranges as a limiter.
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

/// Sets up the servos and moves the hand from its present estimate to `target_rad` in
/// `duration_s` (plus the settle hold). The target is clamped to the limits before
/// anything is sent.
pub fn run_move<T: Transport>(
    client: &mut Client<T>,
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    target_rad: &[f64],
    duration_s: f64,
    options: LoopOptions,
    observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
) -> Result<RunReport, ControlError> {
    let mut controller = Controller::start(client, hand, measured, options)?;
    let (trajectory, _) = controller.plan_move(target_rad, duration_s)?;
    controller.run(client, &trajectory, observer)
}

/// Wire-time limit of one cycle: a Sync Write of 4-byte goals to `servos` servos plus a
/// Fast Sync Read of [`STATE_BYTES`] from each (instruction and combined reply), at `baud`,
/// with the return delay paid once. Bytes × 10 / baud.
pub fn wire_limit_hz(servos: usize, baud: u32, return_delay_us: u32) -> f64 {
    let n = servos;
    let x = usize::from(STATE_BYTES);
    let sync_write = 14 + 5 * n;
    let read_instruction = 14 + n;
    let fast_reply = 8 + n * (x + 4);
    let bytes = sync_write + read_instruction + fast_reply;
    let seconds = bytes as f64 * 10.0 / f64::from(baud) + f64::from(return_delay_us) * 1e-6;
    1.0 / seconds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spool::Winding;

    #[test]
    fn a_spool_reading_keeps_its_turn_count_while_powered_and_is_matched_after_power_on() {
        // 8 mm spool, zero offset 1431 ticks at 250 mm; paths between 205 and 255 mm.
        let spool = SpoolMap::new(1431, 8.0, Winding::Positive, 250.0).unwrap();
        let range = (205.0, 255.0);
        // Wound most of a turn in (a fist), outside the power-on turn: kept, though the
        // nearest turn to the zero offset is another.
        let flexed = 1431 + 3400;
        assert!((spool.available_string_length_mm(flexed) - 250.0 + 41.7).abs() < 0.1);
        assert_eq!(matching_turns(&spool, flexed, 0, range, false), 0);
        // The same reading after a power cycle with the Homing Offset a turn on: within the
        // power-on turn, so matched to the nearest turn.
        assert_eq!(matching_turns(&spool, flexed, 4096, range, false), -1);
        // Unless the spool is pulling its tendon (the last controller left it holding the
        // fist, the servo stayed powered): a pulling string has no slack to explain the
        // nearest turn's 3.6 mm past the longest path.
        assert_eq!(matching_turns(&spool, flexed, 4096, range, true), 0);
        // Calibrated in the second turn, powered on in the first at the reference pose.
        let second = SpoolMap::new(5000, 8.0, Winding::Positive, 250.0).unwrap();
        assert_eq!(matching_turns(&second, 5000 - 4096, 0, range, false), 1);
        // The nearest turn would leave more string than any pose and half a turn of slack
        // take: the plausible one next to it.
        let tight = (200.0, 210.0);
        assert_eq!(matching_turns(&spool, 1431 + 2100, 0, tight, false), 0);
        // Nothing plausible: the nearest turn to the zero offset.
        assert_eq!(matching_turns(&spool, 1431 - 3 * 4096, 0, (249.0, 249.5), false), 3);
    }

    #[test]
    fn path_ranges_cover_the_shipped_poses() {
        let hand = Hand::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/test-finger.ron"))
            .unwrap();
        let ranges = path_ranges_mm(&hand).unwrap();
        let mut lengths = vec![0.0; hand.tendon_count()];
        for pose in &hand.poses {
            solve::tendon_lengths(&hand, &pose.joints_rad, &mut lengths).unwrap();
            for (t, (&l, &(lo, hi))) in lengths.iter().zip(&ranges).enumerate() {
                assert!(
                    l >= lo - 1e-9 && l <= hi + 1e-9,
                    "{} at {}: {l} outside {lo}..{hi}",
                    hand.tendons[t].name,
                    pose.name
                );
            }
        }
        assert!(ranges.iter().all(|(lo, hi)| hi - lo > 5.0), "{ranges:?}");
    }
}
