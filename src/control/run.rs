//! The fixed-rate control loop on the bus: joint-space trajectories in, spools turning,
//! state read back, the hand safe on every fault.
//!
//! [`Controller`] is the runner: it owns the bus (a [`Client`], or one lent to it, through
//! [`ClientHandle`]) and the loop's buffers; what each cycle computes is the
//! [`ControlCore`]'s (no I/O). The runner does the timing, the pipelining (the next command
//! and the last cycle's estimate made while the reply is on the wire), the watchdogs,
//! stalls, reboots, the observer and the safe state.
//!
//! [`Controller::start`] sets the servos up (current-based position mode, Goal Current
//! within the Current Limit, the Bus Watchdog so the hand stops if this process dies,
//! the state read mapped on the indirect addresses, torque on) and maps each tendon to
//! its spool: measured spool parameters when given,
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
//! 2. one Fast Sync Read (Sync Read where a servo's firmware lacks it) of the state
//!    ([`crate::control::payload`]): 7 bytes through the indirect addresses the start
//!    mapped (current, position, temperature; whether a spool turns from its positions),
//!    or 10 bytes from Present Current
//!    (current, velocity, position) and one servo's temperature; with Fast Sync Read, the
//!    Sync Write and the read go out in one write to the port;
//! 3. the simultaneous inverse (`Spring`, or `Exact` with the measured stretch) estimates
//!    the joint angles, the tensions come from the present currents;
//! 4. the fault policy ([`crate::control::fault`]) decides: continue, freeze (no goal is sent from a stale or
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
//! The steady-state cycle does not allocate: its buffers are the runner's and the core's, reused.
//!
//! Ctrl-C (the flag of [`crate::control::interrupt`]) is checked every cycle and ends
//! in the safe state too.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::bus::Transport;
use crate::control::bring_up::{self, FoundServo, ServoBringUp};
use crate::control::check::{goal_current_caps, GoalCurrentCap};
use crate::control::core::{current_for_tension_ma, tension_from_current_n, Command, ControlCore, Readings};
use crate::control::fault::{Action, Fault, FaultKind, FaultPolicy, HardwareErrorStatus, SafeState};
use crate::control::interrupt::StopCause;
use crate::control::live::JointSource;
use crate::control::notices::Notices;
use crate::control::payload::{CyclePayload, IndirectAddresses, SpeedFromTicks, StateRead};
use crate::control::safe_state::{self, SafeReport, SafeServo};
use crate::control::safety::{Clamped, JointLimiter};
use crate::control::timing::{LoopTiming, Schedule, TimingReport, WakeLead, FLAT_OUT_HZ};
use crate::control::trajectory::{JointSample, Trajectory};
use crate::control::ControlError;
use crate::dynamixel::control_table::{
    Model, BUS_WATCHDOG, BUS_WATCHDOG_TRIPPED, CURRENT_LIMIT, GOAL_CURRENT, GOAL_POSITION,
    HARDWARE_ERROR_STATUS, HOMING_OFFSET, PRESENT_CURRENT, PRESENT_POSITION, PRESENT_TEMPERATURE,
    TEMPERATURE_LIMIT, TORQUE_ENABLE,
};
use crate::dynamixel::instructions::{FastSyncRead, SyncRead, SyncReadData, SyncWrite};
use crate::dynamixel::{Client, DriverError, Protocol, ONE_SHOT_MARGIN_US};
use crate::hand::Hand;
use crate::solve::{self, SimultaneousMode};
use crate::spool::{MeasuredSpool, SpoolMap};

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
    /// Control loop rate (Hz).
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
    /// How the loop reacts to faults: where the hand goes, what counts as a missed reading.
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
    /// With the direct read, read one servo's temperature per cycle, round robin (alerting
    /// and cooling servos are read regardless). Off, a cycle is exactly one Sync Write and
    /// one Fast Sync Read. The indirect read carries every servo's temperature.
    pub temperature_sweep: bool,
    /// Read the state through the servos' indirect addresses where every servo can
    /// ([`StateRead::indirect_for`], Protocol 2.0 with Fast Sync Read): fewer bytes, the
    /// same values. Off: the direct read.
    pub indirect_read: bool,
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
            indirect_read: true,
            stalls_allowed: 5,
        }
    }
}

/// The loop rate the fault policy's cycle budgets of [`LoopOptions::default`] are counted
/// at (Hz): 25 slack cycles are 0.125 s there.
pub const BUDGET_RATE_HZ: f64 = 200.0;

impl LoopOptions {
    /// These options for a loop that runs `cycles_hz` cycles a second: the fault policy's
    /// slack and following budgets, counted in cycles at [`BUDGET_RATE_HZ`], get as many
    /// more cycles as a faster loop runs in the same time (never fewer), so that a fault is
    /// called after as long at any rate. ([`Controller::start`] applies it, with the rate
    /// asked or, flat out, the wire limit.)
    #[must_use]
    pub fn budgets_at(mut self, cycles_hz: f64) -> LoopOptions {
        let scale = cycles_hz / BUDGET_RATE_HZ;
        if scale.is_finite() && scale > 1.0 {
            let up = |n: u32| ((f64::from(n) * scale).ceil() as u32).max(n);
            self.policy.slack_cycles_allowed = up(self.policy.slack_cycles_allowed);
            self.policy.following_cycles_allowed = up(self.policy.following_cycles_allowed);
        }
        self
    }

    /// The defaults at `rate_hz` ([`FLAT_OUT_HZ`]: flat out), the Bus Watchdog
    /// [`default_watchdog_ms`] for it: `tendon move --rate R` with no other option, and the
    /// loop benchmark.
    pub fn at_rate(rate_hz: f64) -> LoopOptions {
        LoopOptions { rate_hz, watchdog_ms: default_watchdog_ms(rate_hz), ..LoopOptions::default() }
    }
}

pub use crate::control::core::{joint_limiter, ServoSetup, TAKE_UP_MIN_MM, TAKE_UP_MM_PER_S};

pub use crate::control::log::CycleView;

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
    /// Loop rate and cycle-time statistics.
    pub timing: TimingReport,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles in which nothing was sent (stale or missing readings, reboots, cooling).
    pub frozen_cycles: u64,
    /// Joint estimate at the end (rad), one per joint.
    pub estimated_rad: Vec<f64>,
    /// Tendon tensions at the end (N), one per tendon.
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
/// controller's `next` command).
#[derive(Debug)]
struct PreparedCommand {
    trajectory_s: f64,
    clamps: Vec<Clamped>,
}

/// The bus a [`Controller`] drives: a [`Client`] it owns (given back by
/// [`Controller::into_client`]), or one lent to it (`&mut Client`), which stays the
/// caller's however the start ends.
pub trait ClientHandle {
    /// The transport under the client.
    type Transport: Transport;
    /// The client, to look at.
    fn client(&self) -> &Client<Self::Transport>;
    /// The client, to talk on the bus with.
    fn client_mut(&mut self) -> &mut Client<Self::Transport>;
}

impl<T: Transport> ClientHandle for Client<T> {
    type Transport = T;
    fn client(&self) -> &Client<T> {
        self
    }
    fn client_mut(&mut self) -> &mut Client<T> {
        self
    }
}

impl<T: Transport> ClientHandle for &mut Client<T> {
    type Transport = T;
    fn client(&self) -> &Client<T> {
        self
    }
    fn client_mut(&mut self) -> &mut Client<T> {
        self
    }
}

/// The loop's side of the bus: who is on it, the requests and replies reused from cycle
/// to cycle, what each servo read, and what the bus needs done (restores, the sweep).
struct BusState {
    ids: Vec<u8>,
    use_fast_read: bool,
    /// What each cycle reads.
    state_read: StateRead,
    /// Each servo's indirect addresses as the start found them, put back by the safe state
    /// (`None` with the direct read).
    indirect_saved: Vec<Option<IndirectAddresses>>,
    /// Whether a servo's indirect addresses are the loop's now (a reboot or the safe state
    /// put them back): a block read through them otherwise is no reading.
    indirect_mapped: Vec<bool>,
    /// The Sync Write of goal positions, reused from cycle to cycle.
    goal_writes: Vec<(u8, i32)>,
    read: SyncReadData,
    readings: Readings,
    /// Multi-turn correction per servo (a reboot loses the turn count).
    turn_offset_ticks: Vec<i64>,
    /// Bus Watchdog of every servo while a run goes (20 ms units; 0: off).
    watchdog_units: u8,
    /// Servos rebooted whose set-up is still to be restored.
    pending_restore: Vec<bool>,
    sweep: usize,
    /// Each spool's speed from its positions, where the read carries no Present Velocity.
    speed_from_ticks: Vec<SpeedFromTicks>,
    /// The port, where a read found it gone (unplugged, the simulator ended): the run ends.
    port_gone: Option<String>,
}

/// The last cycle, whose joint estimate and observer row are made while the next cycle's
/// request and reply are on the wire, and the command it sent.
#[derive(Default)]
struct Pending {
    cycle: Option<PendingCycle>,
    target_rad: Vec<f64>,
    goal_ticks: Vec<i32>,
}

/// The runner: owns the bus (a [`ClientHandle`]) and the loop's buffers, drives the
/// [`ControlCore`] at a fixed rate, and leaves the hand in its safe state however a run
/// ends.
pub struct Controller<'h, C> {
    client: C,
    core: ControlCore<'h>,
    bus: BusState,
    /// The command of this cycle (the last one sent).
    command: Command,
    /// The next cycle's command, prepared while this cycle's reply is on the wire.
    next: Command,
    prepared: Option<PreparedCommand>,
    pending: Pending,
    notices: Notices,
    stop: Option<&'static AtomicBool>,
}

/// What the start hands the runner besides the client.
struct Started<'h> {
    core: ControlCore<'h>,
    bus: BusState,
    command: Command,
    notices: Notices,
}

fn bus(during: impl Into<String>) -> impl FnOnce(DriverError) -> ControlError {
    let during = during.into();
    move |source| ControlError::Bus { during, source }
}

/// What a caught panic said.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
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
    if client.read(id, TORQUE_ENABLE)?.value == 0 {
        return Ok(false);
    }
    let current_ma = f64::from(client.read(id, PRESENT_CURRENT)?.value) * model.current_a_per_lsb() * 1e3;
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
/// each joint's limits and middle (limits and constraints applied); for a tendon that splits,
/// the weighted sums of its slips' shortest and longest.
pub(crate) fn path_ranges_mm(hand: &Hand) -> Result<Vec<(f64, f64)>, ControlError> {
    let mut strings: Vec<Vec<(f64, f64)>> =
        hand.tendons.iter().map(|t| vec![(f64::INFINITY, f64::NEG_INFINITY); t.slips.len()]).collect();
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
            let lengths = solve::string_lengths(hand, &q)?;
            for (&t, &s) in chain.tendon_ids.iter().zip(&chain.tendon_slips) {
                let r = &mut strings[t][s];
                *r = (r.0.min(lengths[t][s]), r.1.max(lengths[t][s]));
            }
        }
    }
    Ok(hand
        .tendons
        .iter()
        .zip(&strings)
        .map(|(t, r)| {
            let sum =
                |f: fn(&(f64, f64)) -> f64| t.slips.iter().zip(r).map(|(s, x)| s.weight * f(x)).sum::<f64>();
            (sum(|x| x.0), sum(|x| x.1))
        })
        .collect())
}

/// Share of a tendon's tension limit its spool's Goal Current allows at stall.
const TENSION_CAP_SHARE: f64 = 0.95;

/// `ma` in a model's Goal Current units (raw, rounded, within the register's range).
pub(crate) fn current_raw(model: Model, ma: f64) -> i16 {
    let lsb_ma = model.current_a_per_lsb() * 1e3;
    (ma / lsb_ma).round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// The start's checks of its arguments, before the bus: returns the Bus Watchdog in
/// 20 ms units.
fn check_start(
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    options: &LoopOptions,
) -> Result<u8, ControlError> {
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
    Ok(watchdog_units as u8)
}

/// Every servo of the hand as the start-up found it ([`bring_up`]: one broadcast ping,
/// before any is touched; a missing one leaves the hand as it was), in tendon order, with
/// its model; a servo with a latched hardware error refuses torque: it is reported and
/// nothing is touched.
fn hand_servos<T: Transport>(
    client: &mut Client<T>,
    hand: &Hand,
    found: Option<&[FoundServo]>,
) -> Result<Vec<(FoundServo, Model)>, ControlError> {
    let servos = match found {
        Some(found) => bring_up::servos_of_hand(client, hand, found)?,
        None => bring_up::find_hand_servos(client, hand)?,
    };
    let mut faults = Vec::new();
    for p in &servos {
        let status = client
            .read(p.id, HARDWARE_ERROR_STATUS)
            .map_err(bus(format!("reading servo {}'s hardware error status", p.id)))?;
        if status.value != 0 {
            faults
                .push(Fault { id: p.id, kind: FaultKind::HardwareError(HardwareErrorStatus(status.value)) });
        }
    }
    if !faults.is_empty() {
        return Err(ControlError::HardwareErrorAtStart { faults });
    }
    servos
        .into_iter()
        .map(|p| {
            let number = p.model_number.unwrap_or(0);
            let model = Model::from_number(number)
                .ok_or(ControlError::UnknownModel { id: p.id, model_number: number })?;
            Ok((p, model))
        })
        .collect()
}

/// One servo after its set-up: how the loop drives it, the turns the loop adds to its
/// readings, and where its spool starts (calibration frame).
struct ServoStart {
    setup: ServoSetup,
    turn_offset_ticks: i64,
    start_ticks: i32,
}

/// What the set-up of one servo needs to know of its tendon.
struct TendonStart<'a> {
    tendon: &'a crate::hand::Tendon,
    measured: Option<MeasuredSpool>,
    rest_length_mm: f64,
    /// The tendon's shortest and longest path (a calibrated spool's turns are matched to it).
    path_range_mm: (f64, f64),
}

/// Servo `id`'s set-up: released ([`bring_up::release_servo`]), its limits read, its
/// spool mapped and put in the calibration's frame of turns, held where it is at its Goal
/// Current, torque on ([`bring_up::engage_servo`]; the watchdog is armed by each run,
/// right before its first command).
fn set_up_servo<T: Transport>(
    client: &mut Client<T>,
    (found, model): (FoundServo, Model),
    t: &TendonStart<'_>,
    options: &LoopOptions,
) -> Result<ServoStart, ControlError> {
    let (id, tendon) = (found.id, t.tendon);
    let during = |what: &str| format!("setting up servo {id} (tendon `{}`): {what}", tendon.name);
    let step =
        |f: bring_up::BringUpFailed| ControlError::Bus { during: during(f.step.what()), source: f.source };
    // Whether the spool pulls its tendon as the last controller left it (torque on,
    // current flowing): its string is taut then, which decides its turn below.
    let pulling = match t.measured {
        Some(m) => pulls_its_tendon(client, id, model, m.radius_mm, options.slack_below_n)
            .map_err(bus(during("torque enable and present current")))?,
        // Uncalibrated spools have no turns to match.
        None => false,
    };
    bring_up::release_servo(client, id).map_err(step)?;
    let limit = client.read(id, CURRENT_LIMIT).map_err(bus(during("current limit")))?;
    let current_limit_ma = f64::from(limit.value) * model.current_a_per_lsb() * 1e3;
    // Nor may a stalled spool pull its tendon past the tendon's own limit.
    let radius_mm = t.measured.map_or(tendon.spool.radius_mm, |m| m.radius_mm);
    let by_tension_ma = TENSION_CAP_SHARE * current_for_tension_ma(model, tendon.max_tension_n, radius_mm);
    let goal_current_ma = options.goal_current_ma.min(current_limit_ma).min(by_tension_ma);
    let temp_limit = client.read(id, TEMPERATURE_LIMIT).map_err(bus(during("temperature limit")))?;
    let present = client.read(id, PRESENT_POSITION).map_err(bus(during("present position")))?.value;
    let spool = match t.measured {
        Some(m) => SpoolMap::new(m.zero_offset_ticks, m.radius_mm, m.direction, t.rest_length_mm)?,
        None => SpoolMap::new(present, tendon.spool.radius_mm, tendon.spool.winding, t.rest_length_mm)?,
    };
    let (present, turn_offset_ticks) = match t.measured {
        Some(_) => into_calibration_turns(client, id, &spool, present, t.path_range_mm, pulling, &during)?,
        None => (present, 0),
    };
    let to = ServoBringUp {
        id,
        goal_ticks: present,
        goal_current_raw: current_raw(model, goal_current_ma),
        watchdog_raw: 0,
    };
    bring_up::engage_servo(client, &to).map_err(step)?;
    Ok(ServoStart {
        setup: ServoSetup {
            id,
            model,
            firmware_version: found.firmware_version,
            current_limit_ma,
            goal_current_ma,
            temperature_limit_c: f64::from(temp_limit.value),
            spool,
            calibrated: t.measured.is_some(),
        },
        turn_offset_ticks,
        start_ticks: (i64::from(present) + turn_offset_ticks) as i32,
    })
}

/// Puts a calibrated servo's own position (`present`) in the calibration's frame of
/// turns, in its Homing Offset (torque is off): the next controller finds it there for as
/// long as the servo stays powered. Returns the present position after, and the turns
/// the loop adds itself where the register cannot take them.
fn into_calibration_turns<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    spool: &SpoolMap,
    present: i32,
    path_range_mm: (f64, f64),
    pulling: bool,
    during: &dyn Fn(&str) -> String,
) -> Result<(i32, i64), ControlError> {
    let homing = client.read(id, HOMING_OFFSET).map_err(bus(during("homing offset")))?.value;
    let turns = matching_turns(spool, present, homing, path_range_mm, pulling);
    if turns == 0 {
        return Ok((present, 0));
    }
    let shifted = i64::from(homing) + turns * 4096;
    let written = i32::try_from(shifted)
        .ok()
        .filter(|h| h.unsigned_abs() <= MAX_HOMING_OFFSET_TICKS)
        .map(|h| client.write(id, HOMING_OFFSET, h));
    match written {
        Some(Ok(_)) => {
            let after = client
                .read(id, PRESENT_POSITION)
                .map_err(bus(during("present position after the homing offset")))?;
            Ok((after.value, 0))
        }
        // Out of the register's range or refused: the loop adds the turns itself.
        _ => Ok((present, turns * 4096)),
    }
}

/// The start's bus work: `touched` is set, to every servo the hand names, before the
/// first write to any.
fn set_up<'h, T: Transport>(
    client: &mut Client<T>,
    hand: &'h Hand,
    found: Option<&[FoundServo]>,
    measured: &[Option<MeasuredSpool>],
    options: LoopOptions,
    touched: &mut Option<Vec<SafeServo>>,
) -> Result<Started<'h>, ControlError> {
    let watchdog_units = check_start(hand, measured, &options)?;
    let nt = hand.tendon_count();
    let mut rest_lengths = vec![0.0; nt];
    solve::tendon_lengths(hand, &hand.rest_pose(), &mut rest_lengths)?;
    // Only calibrated spools have turns to match.
    let path_ranges = if measured.iter().any(Option::is_some) { path_ranges_mm(hand)? } else { Vec::new() };
    let found = hand_servos(client, hand, found)?;
    *touched = Some(
        found
            .iter()
            .map(|&(p, model)| SafeServo {
                id: p.id,
                model,
                // Not read yet: the hold current is low anyway.
                current_limit_ma: f64::INFINITY,
                hold_ticks: None,
                hold_ma: None,
                indirect: None,
            })
            .collect(),
    );
    // The firmware's answer to a ping says whether it has Fast Sync Read (Protocol 1.0
    // has no firmware in its ping and no Fast Sync Read to offer).
    let use_fast_read =
        found.iter().all(|(p, _)| !matches!(p.firmware_version, Some(v) if v < FAST_READ_FIRMWARE));
    let state_read = match StateRead::indirect_for(found.iter().map(|&(_, m)| m)) {
        Some(indirect)
            if options.indirect_read && use_fast_read && client.config().protocol == Protocol::V2 =>
        {
            indirect
        }
        _ => StateRead::Direct,
    };
    // The rate against what this bus's servos let a cycle read, before the first write.
    WireLimit::on_client(client, nt, state_read.payload(options.temperature_sweep)).check(options.rate_hz)?;
    let mut indirect_saved = vec![None; nt];
    let mut starts = Vec::with_capacity(nt);
    for (t, &servo) in found.iter().enumerate() {
        if matches!(state_read, StateRead::Indirect { .. }) {
            let id = servo.0.id;
            let before = bring_up::read_indirect(client, id)
                .map_err(bus(format!("setting up servo {id}: reading its indirect addresses")))?;
            // Known before the first write: a start that fails puts them back.
            if let Some(s) = touched.as_mut().and_then(|servos| servos.get_mut(t)) {
                s.indirect = Some(before);
            }
            indirect_saved[t] = Some(before);
            bring_up::map_indirect(client, id)?;
        }
        let tendon = TendonStart {
            tendon: &hand.tendons[t],
            measured: measured[t],
            rest_length_mm: rest_lengths[t],
            path_range_mm: path_ranges.get(t).copied().unwrap_or((f64::NEG_INFINITY, f64::INFINITY)),
        };
        starts.push(set_up_servo(client, servo, &tendon, &options)?);
    }
    let servos: Vec<ServoSetup> = starts.iter().map(|s| s.setup).collect();
    let ids: Vec<u8> = servos.iter().map(|s| s.id).collect();
    let start_ticks = starts.iter().map(|s| s.start_ticks).collect();
    let core = ControlCore::new(hand, options, servos, start_ticks, rest_lengths)?;
    let bus = BusState {
        goal_writes: Vec::with_capacity(nt),
        read: SyncReadData::new(),
        readings: Readings::new(nt),
        turn_offset_ticks: starts.iter().map(|s| s.turn_offset_ticks).collect(),
        watchdog_units,
        pending_restore: vec![false; nt],
        sweep: 0,
        speed_from_ticks: vec![SpeedFromTicks::default(); nt],
        port_gone: None,
        ids,
        use_fast_read,
        state_read,
        indirect_mapped: indirect_saved.iter().map(Option::is_some).collect(),
        indirect_saved,
    };
    read_start_state(client, core, bus)
}

/// The state the loop starts from: every servo's temperature, one state read, the
/// estimate from it, and a command that holds every spool where it was read.
fn read_start_state<'h, T: Transport>(
    client: &mut Client<T>,
    mut core: ControlCore<'h>,
    mut state: BusState,
) -> Result<Started<'h>, ControlError> {
    for i in 0..state.ids.len() {
        let id = state.ids[i];
        let t =
            client.read(id, PRESENT_TEMPERATURE).map_err(bus(format!("reading servo {id}'s temperature")))?;
        state.readings.temperature_c[i] = f64::from(t.value);
    }
    let mut notices = Notices::default();
    state.read_state(client, &core, &mut notices);
    core.estimate_tensions(&state.readings);
    core.estimate_joints();
    let ticks = &state.readings.ticks;
    let target_rad = if ticks.iter().all(Option::is_some) {
        core.estimate_rad().to_vec()
    } else {
        core.hand().rest_pose()
    };
    let goal_ticks =
        core.servos().iter().zip(ticks).map(|(s, t)| t.unwrap_or(s.spool.zero_offset_ticks())).collect();
    Ok(Started { core, bus: state, command: Command::holding(target_rad, goal_ticks), notices })
}

impl BusState {
    /// `goal_ticks` (calibration frame) as the Sync Write of goal positions (each servo's
    /// own frame).
    fn set_goals(&mut self, goal_ticks: &[i32]) {
        self.goal_writes.clear();
        self.goal_writes.extend(
            self.ids
                .iter()
                .zip(goal_ticks)
                .zip(&self.turn_offset_ticks)
                .map(|((&id, &ticks), &turns)| (id, (i64::from(ticks) - turns) as i32)),
        );
    }

    /// One Fast Sync Read (or Sync Read) of the state ([`StateRead`]), then
    /// [`Self::take_state`].
    fn read_state<T: Transport>(
        &mut self,
        client: &mut Client<T>,
        core: &ControlCore<'_>,
        notices: &mut Notices,
    ) {
        let (address, len, ids) = (self.state_read.address(), self.state_read.len(), &self.ids[..]);
        let result = if self.use_fast_read {
            client.sync_read_into(&FastSyncRead { address, len, ids }, &mut self.read)
        } else {
            client.sync_read_into(&SyncRead { address, len, ids }, &mut self.read)
        };
        self.take_state(client, core, notices, result);
    }

    /// The state read into `self.read` (`result`: how the read went) into the readings;
    /// the Hardware Error Status of servos raising the alert; with the direct read, the
    /// temperature of one servo per cycle (and of every alerting or cooling one).
    fn take_state<T: Transport>(
        &mut self,
        client: &mut Client<T>,
        core: &ControlCore<'_>,
        notices: &mut Notices,
        result: Result<(), DriverError>,
    ) {
        let now = client.transport().now().0;
        if let Err(e) = result {
            if let DriverError::Transport(crate::bus::TransportError::Disconnected { port }) = &e {
                self.port_gone = Some(port.clone());
            }
            notices.push(format!("state read: {e}"));
        }
        let r = &mut self.readings;
        let mut alerting = Vec::new();
        for (i, &id) in self.ids.iter().enumerate() {
            let index = self.read.ids().iter().position(|&x| x == id);
            let read = &self.read;
            // Read through addresses that are not the loop's (a reboot reset them): no reading.
            let mapped = !matches!(self.state_read, StateRead::Indirect { .. }) || self.indirect_mapped[i];
            let state =
                index.and_then(|k| read.data(k)).filter(|_| mapped).and_then(|b| self.state_read.decode(b));
            let Some(state) = state else {
                r.lost(i);
                self.speed_from_ticks[i].reset();
                continue;
            };
            let model = core.servos()[i].model;
            let ticks = i64::from(state.position_raw) + self.turn_offset_ticks[i];
            r.speed_rad_s[i] = match state.velocity_raw {
                Some(v) => f64::from(v) * crate::dynamixel::control_table::RAD_S_PER_VELOCITY_LSB,
                None => self.speed_from_ticks[i].update(ticks, now),
            };
            r.current_ma[i] = Some(f64::from(state.current_raw) * model.current_a_per_lsb() * 1e3);
            r.ticks[i] = Some(ticks as i32);
            r.read_at[i] = Some(now);
            if let Some(c) = state.temperature_c {
                r.temperature_c[i] = f64::from(c);
            }
            if index.is_some_and(|k| self.read.alert(k)) {
                alerting.push(i);
            } else {
                r.hardware_error[i] = 0;
            }
        }
        for &i in &alerting {
            let id = self.ids[i];
            match client.read(id, HARDWARE_ERROR_STATUS) {
                Ok(status) => r.hardware_error[i] = status.value,
                Err(e) => notices.push(format!("servo {id}: hardware error status: {e}")),
            }
        }
        if self.state_read.has_temperature() {
            return;
        }
        let n = self.ids.len();
        let swept = self.sweep % n.max(1);
        self.sweep = self.sweep.wrapping_add(1);
        for (i, &id) in self.ids.iter().enumerate() {
            if (core.options().temperature_sweep && i == swept)
                || alerting.contains(&i)
                || core.is_cooling(id)
            {
                if let Ok(t) = client.read(id, PRESENT_TEMPERATURE) {
                    r.temperature_c[i] = f64::from(t.value);
                }
            }
        }
    }

    /// The loop's indirect addresses on every servo that does not have them (the safe
    /// state of an earlier run put the servo's own back).
    fn map_indirect<T: Transport>(&mut self, client: &mut Client<T>) -> Result<(), ControlError> {
        for i in 0..self.ids.len() {
            if self.indirect_saved[i].is_some() && !self.indirect_mapped[i] {
                bring_up::map_indirect(client, self.ids[i])?;
                self.indirect_mapped[i] = true;
            }
        }
        Ok(())
    }

    /// The Bus Watchdog of every servo cleared and armed afresh: planning since the start
    /// or the last run (typing's IK for every key) may have outlasted it, and a tripped
    /// watchdog refuses every goal.
    fn arm_watchdog<T: Transport>(&self, client: &mut Client<T>) -> Result<(), ControlError> {
        if self.watchdog_units == 0 {
            return Ok(());
        }
        // At most 127, checked at the start.
        for value in [0, self.watchdog_units as i8] {
            let writes: Vec<(u8, i8)> = self.ids.iter().map(|&id| (id, value)).collect();
            client.sync_write_reg(BUS_WATCHDOG, &writes).map_err(bus("arming the bus watchdogs"))?;
        }
        Ok(())
    }

    /// After a stall: how many servos read their watchdog tripped; every watchdog is
    /// cleared and armed again.
    fn rearm_after_stall<T: Transport>(&mut self, client: &mut Client<T>) -> Result<usize, ControlError> {
        let mut read = SyncReadData::new();
        // A lost reply only lowers the count; the clear and re-arm go out regardless.
        let request = SyncRead { address: BUS_WATCHDOG.address(), len: BUS_WATCHDOG.len(), ids: &self.ids };
        let _ = client.sync_read_into(&request, &mut read);
        let tripped =
            read.values(BUS_WATCHDOG).filter(|r| i64::from(r.value) == BUS_WATCHDOG_TRIPPED).count();
        self.arm_watchdog(client)?;
        Ok(tripped)
    }

    /// Every servo's Goal Current as the core has it now (zero for a held spool).
    fn write_goal_currents<T: Transport>(
        &self,
        client: &mut Client<T>,
        core: &ControlCore<'_>,
        notices: &mut Notices,
    ) {
        let writes: Vec<(u8, i16)> = core
            .servos()
            .iter()
            .enumerate()
            .map(|(i, s)| (s.id, current_raw(s.model, core.goal_current_ma(i))))
            .collect();
        if let Err(e) = client.sync_write_reg(GOAL_CURRENT, &writes) {
            notices.push(format!("sync write of goal currents failed: {e}"));
        }
    }

    /// After a reboot: RAM is back to defaults and the turn count lost. The turns from the
    /// last reading, then the bring-up ([`bring_up::bring_up_servo`]) holding the present
    /// position, the watchdog armed.
    fn restore_rebooted<T: Transport>(
        &mut self,
        client: &mut Client<T>,
        core: &ControlCore<'_>,
        notices: &mut Notices,
    ) {
        for i in 0..self.ids.len() {
            if !self.pending_restore[i] {
                continue;
            }
            let s = core.servos()[i];
            let id = s.id;
            let Ok(present) = client.read(id, PRESENT_POSITION) else { continue };
            if let Some(before) = self.readings.ticks[i] {
                let turns = (f64::from(before) - f64::from(present.value)) / 4096.0;
                self.turn_offset_ticks[i] = turns.round() as i64 * 4096;
            }
            let ma = core.goal_current_ma(i);
            let to = ServoBringUp {
                id,
                goal_ticks: present.value,
                goal_current_raw: current_raw(s.model, ma),
                watchdog_raw: self.watchdog_units as i8, // at most 127, checked at the start
            };
            // The reboot put the indirect addresses back to their defaults (RAM).
            if self.indirect_saved[i].is_some() {
                match bring_up::map_indirect(client, id) {
                    Ok(()) => self.indirect_mapped[i] = true,
                    Err(e) => {
                        notices.push(format!("servo {id}: indirect addresses after reboot, retrying: {e}"));
                        continue;
                    }
                }
            }
            match bring_up::bring_up_servo(client, &to) {
                Ok(()) => {
                    self.pending_restore[i] = false;
                    notices
                        .push(format!("servo {id}: restored after reboot (mode 5, {ma:.0} mA, torque on)"));
                }
                Err(e) => notices.push(format!("servo {id}: restore after reboot failed, retrying: {e}")),
            }
        }
    }
}

impl Pending {
    /// The last cycle's joint estimate and its row for `observer`.
    fn finish(
        &mut self,
        core: &mut ControlCore<'_>,
        readings: &Readings,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<(), ControlError> {
        let Some(p) = self.cycle.take() else { return Ok(()) };
        core.estimate_joints();
        observer(&CycleView {
            time_s: p.time_s,
            trajectory_s: p.trajectory_s,
            target_rad: &self.target_rad,
            commanded_ticks: &self.goal_ticks,
            measured_ticks: &readings.ticks,
            current_ma: &readings.current_ma,
            estimated_rad: core.estimate_rad(),
            tension_n: core.tension_n(),
            sent: p.sent,
        })
    }
}

/// The command for `trajectory_s` into `next` (`None` on an error: the cycle that needs
/// it computes it again).
fn prepare_command(
    core: &mut ControlCore<'_>,
    next: &mut Command,
    notices: &mut Notices,
    (trajectory, trajectory_s): (&dyn JointSource, f64),
    sample: &mut JointSample,
) -> Option<PreparedCommand> {
    trajectory.sample_into(trajectory_s, sample);
    core.command(sample, next, notices).ok().map(|clamps| PreparedCommand { trajectory_s, clamps })
}

/// One run's clock and counts.
struct RunState {
    schedule: Schedule,
    wake_lead: WakeLead,
    start: Duration,
    timing: LoopTiming,
    watchdog: Duration,
    /// The trajectory's clock runs at most this far in one cycle: a stall does not make
    /// the goals jump, the move goes on from where the hand was.
    max_step: Duration,
    sample: JointSample,
    traj_s: f64,
    last_cycle: Option<Duration>,
    proceed: bool,
    cycles: u64,
    frozen: u64,
    first_clamps: Vec<Clamped>,
    stalls: u32,
    longest_stall: Duration,
    held_before: Vec<bool>,
}

impl<'h, C: ClientHandle> Controller<'h, C> {
    /// Finds the hand's servos on the bus ([`bring_up::find_hand_servos`]), sets up every
    /// servo the hand's tendons name and reads the starting state; the controller then
    /// owns `client` (lend it as `&mut Client` to keep it whatever happens).
    /// `measured[t]`: calibrated spool parameters of tendon `t`, if any.
    pub fn start(
        client: C,
        hand: &'h Hand,
        measured: &[Option<MeasuredSpool>],
        options: LoopOptions,
    ) -> Result<Self, ControlError> {
        Self::start_on(client, hand, None, measured, options)
    }

    /// [`Self::start`] on the servos a bus check found ([`bring_up::check_bus`]): the bus
    /// is not asked again which servos it holds; a servo of the hand not among `found` is
    /// refused before any is written.
    pub fn start_found(
        client: C,
        hand: &'h Hand,
        found: &[FoundServo],
        measured: &[Option<MeasuredSpool>],
        options: LoopOptions,
    ) -> Result<Self, ControlError> {
        Self::start_on(client, hand, Some(found), measured, options)
    }

    fn start_on(
        mut client: C,
        hand: &'h Hand,
        found: Option<&[FoundServo]>,
        measured: &[Option<MeasuredSpool>],
        options: LoopOptions,
    ) -> Result<Self, ControlError> {
        // A slow answer during setup (a busy machine, a simulator short of CPU) is no
        // missed deadline of the loop: the setup waits as one-shot commands do, and the
        // loop then gets its own margin back.
        // A rate the wire cannot carry is refused before the first byte.
        let limit = WireLimit::of_bus(hand, client.client(), &options);
        limit.check(options.rate_hz)?;
        let options = options.budgets_at(options.rate_hz.min(limit.hz));
        let loop_margin_us = client.client().config().margin_us;
        client.client_mut().config_mut().margin_us = loop_margin_us.max(ONE_SHOT_MARGIN_US);
        let mut touched = None;
        // A panic in the set-up is caught as the run's is: the servos still go safe.
        let started = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            set_up(client.client_mut(), hand, found, measured, options, &mut touched)
        }));
        // A start that fails once it has written to the servos leaves them in the safe
        // state, read back (a servo set up before the one that failed is torque-on).
        let state = options.policy.safe_state;
        let started = match (started, touched) {
            (Ok(Err(e)), Some(servos)) => {
                let safe = safe_state::enter(client.client_mut(), &servos, state);
                Err(ControlError::Stopped { source: Box::new(e), safe })
            }
            (Ok(started), _) => started,
            (Err(panic), servos) => {
                let safe = safe_state::enter(client.client_mut(), &servos.unwrap_or_default(), state);
                Err(ControlError::Panicked { message: panic_message(panic.as_ref()), safe })
            }
        };
        client.client_mut().config_mut().margin_us = loop_margin_us;
        let Started { core, bus, command, notices } = started?;
        let next = command.clone();
        Ok(Controller {
            client,
            core,
            bus,
            command,
            next,
            prepared: None,
            pending: Pending::default(),
            notices,
            stop: None,
        })
    }

    /// The bus.
    pub fn client(&self) -> &Client<C::Transport> {
        self.client.client()
    }

    /// The bus, for what a command does between runs (not while the hand moves).
    pub fn client_mut(&mut self) -> &mut Client<C::Transport> {
        self.client.client_mut()
    }

    /// The client back (the servos as the last run or [`Self::finish`] left them).
    pub fn into_client(self) -> C {
        self.client
    }

    /// The control core: limits, spool maps, fault policy, estimate.
    pub fn core(&self) -> &ControlCore<'h> {
        &self.core
    }

    /// Tendons whose muscle is lost (`lost[t]`): from the next command on, their spools
    /// pay out past the tendon's longest path ([`ControlCore::paid_out_mm`]) and the slack
    /// check leaves their chains alone.
    pub fn set_lost_tendons(&mut self, lost: &[bool]) -> Result<(), ControlError> {
        self.core.set_lost(lost)
    }

    /// Checks `stop` every cycle: when set, the loop ends in the safe state.
    pub fn set_stop_flag(&mut self, stop: &'static AtomicBool) {
        self.stop = Some(stop);
    }

    /// The servos the loop drives, in tendon order.
    pub fn servos(&self) -> &[ServoSetup] {
        self.core.servos()
    }

    /// The servos whose Goal Current the set-up capped below the one asked for (by the
    /// Current Limit or the tendon's tension limit), to be said aloud.
    pub fn goal_current_caps(&self) -> Vec<GoalCurrentCap> {
        goal_current_caps(self.core.hand(), self.core.servos(), self.core.options().goal_current_ma)
    }

    /// Whether readings use Fast Sync Read (every servo's firmware supports it).
    pub fn uses_fast_sync_read(&self) -> bool {
        self.bus.use_fast_read
    }

    /// What each cycle reads.
    pub fn state_read(&self) -> StateRead {
        self.bus.state_read
    }

    /// What each cycle puts on the wire ([`wire_limit_hz`] of it is this bus's limit).
    pub fn payload(&self) -> CyclePayload {
        self.bus.state_read.payload(self.core.options().temperature_sweep)
    }

    /// The most cycles per second this bus's wire carries with this loop's payload.
    pub fn wire_limit(&self) -> WireLimit {
        WireLimit::on_client(self.client.client(), self.bus.ids.len(), self.payload())
    }

    /// The present joint estimate (rad).
    pub fn estimate_rad(&self) -> &[f64] {
        self.core.estimate_rad()
    }

    /// The joint limits and constraints every target passes through.
    pub fn joint_limiter(&self) -> &JointLimiter {
        self.core.joint_limiter()
    }

    /// A minimum-jerk move from the present estimate to `target_rad` (clamped to the
    /// limits first), then the settle hold.
    pub fn plan_move(
        &self,
        target_rad: &[f64],
        duration_s: f64,
    ) -> Result<(Trajectory, Vec<Clamped>), ControlError> {
        self.core.plan_move(target_rad, duration_s)
    }

    /// A recording's rows played from the present estimate ([`ControlCore::plan_replay`]).
    pub fn plan_replay(
        &self,
        rows: &[crate::control::recording::Row],
        lead_in_s: f64,
    ) -> Result<(Trajectory, Vec<Clamped>), ControlError> {
        self.core.plan_replay(rows, lead_in_s)
    }

    /// Joint limits, abduction range and couplings; returns what changed.
    pub fn clamp_pose(&self, q: &mut [f64]) -> Result<Vec<Clamped>, ControlError> {
        self.core.clamp_pose(q)
    }

    /// Notices gathered since the last run ended (setup, safe-state writes).
    pub fn take_notices(&mut self) -> Vec<String> {
        self.notices.take()
    }

    /// Plays `trajectory` on the bus (a [`Trajectory`], or a live source the hand follows
    /// until stopped: [`crate::control::live`]). `observer` sees every cycle (the CSV log, the
    /// demo's animation); its error stops the loop in the safe state, as does every other
    /// error: an error of a run always carries the [`SafeReport`] of what the servos read
    /// back ([`ControlError::safe_report`]).
    pub fn run(
        &mut self,
        trajectory: &dyn JointSource,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<RunReport, ControlError> {
        // A panic in the loop (or the observer) is caught here so that the hand still goes
        // to its safe state; the panic hook has printed it already.
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            self.run_trajectory(trajectory, observer)
        }));
        match result {
            Ok(Err(e)) if e.safe_report().is_none() => {
                let safe = self.go_safe(self.core.options().policy.safe_state);
                Err(ControlError::Stopped { source: Box::new(e), safe })
            }
            Ok(result) => result,
            Err(panic) => {
                let safe = self.go_safe(self.core.options().policy.safe_state);
                Err(ControlError::Panicked { message: panic_message(panic.as_ref()), safe })
            }
        }
    }

    /// Runs `work` (planning and running moves) so that a panic anywhere in it, not only in
    /// the loop, still ends with every servo in the safe state, read back.
    pub fn guard<R>(
        &mut self,
        work: impl FnOnce(&mut Self) -> Result<R, ControlError>,
    ) -> Result<R, ControlError> {
        let done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&mut *self)));
        done.unwrap_or_else(|panic| {
            let safe = self.go_safe(self.core.options().policy.safe_state);
            Err(ControlError::Panicked { message: panic_message(panic.as_ref()), safe })
        })
    }

    /// The end of a command that drives the hand: every servo in the policy's safe state,
    /// read back. A hold keeps the pose the move reached: each spool at what it pulls now
    /// and a quarter more (at least the state's hold current, at most its moving Goal
    /// Current), so the hand neither sags nor pulls harder than the pose needs.
    pub fn finish(&mut self) -> SafeReport {
        let state = self.core.options().policy.safe_state;
        let mut servos = self.safe_servos();
        if let SafeState::HoldLowCurrent { current_ma } = state {
            for (i, s) in servos.iter_mut().enumerate() {
                // The last tension read (a reading lost to the line keeps the one before).
                s.hold_ma = Some(self.core.pose_hold_ma(i, current_ma));
            }
        }
        self.enter_safe_state(&servos, state)
    }

    fn run_trajectory(
        &mut self,
        trajectory: &dyn JointSource,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<RunReport, ControlError> {
        let mut run = self.begin_run(trajectory)?;
        loop {
            let (cycle_start, deadline) = self.wait_for_slot(&mut run);
            if self.stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
                return Err(self.interrupted(observer));
            }
            self.ride_out_stall(&mut run, cycle_start)?;
            // 1. Command (only from a fresh, healthy decision), 2. read back.
            let sent = if run.proceed {
                self.send_command(&mut run, trajectory, cycle_start, observer)
            } else {
                run.frozen += 1;
                self.read_frozen(observer)
            };
            let sent = match sent {
                Ok(sent) => sent,
                Err(e) => return Err(self.observer_failed(e)),
            };
            run.last_cycle = Some(cycle_start);
            // 3. Estimate: the tensions now (the fault policy needs them), the joints while
            // the next cycle's request and reply are on the wire.
            self.core.estimate_tensions(&self.bus.readings);
            // A port that is gone answers no more: no silence to wait out.
            if let Some(port) = self.bus.port_gone.take() {
                let safe = self.go_safe(self.core.options().policy.safe_state);
                return Err(ControlError::PortGone { port, safe });
            }
            // 4. Decide.
            run.proceed = self.decide(&mut run.held_before)?;
            run.cycles += 1;
            self.keep_pending(PendingCycle {
                time_s: (cycle_start - run.start).as_secs_f64(),
                trajectory_s: run.traj_s,
                sent,
            });
            run.timing.record(cycle_start, self.client.client().transport().now().0, deadline);
            if sent && run.traj_s >= trajectory.duration_s() {
                break;
            }
        }
        let Self { core, bus, pending, .. } = self;
        if let Err(e) = pending.finish(core, &bus.readings, observer) {
            return Err(self.observer_failed(e));
        }
        Ok(self.report(run))
    }

    /// A frozen cycle: nothing is sent (the trajectory's clock stops), the last cycle is
    /// finished and the state read again. An error is `observer`'s.
    fn read_frozen(
        &mut self,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<bool, ControlError> {
        self.prepared = None;
        let Self { client, core, bus, pending, notices, .. } = self;
        pending.finish(core, &bus.readings, observer)?;
        bus.read_state(client.client_mut(), core, notices);
        Ok(false)
    }

    /// This cycle, with the command it sent, for the observer (the row is made while the
    /// next cycle's request and reply are on the wire).
    fn keep_pending(&mut self, cycle: PendingCycle) {
        self.pending.target_rad.clone_from(&self.command.target_rad);
        self.pending.goal_ticks.clone_from(&self.command.goal_ticks);
        self.pending.cycle = Some(cycle);
    }

    /// The end of a run that went to its end.
    fn report(&mut self, run: RunState) -> RunReport {
        for g in self.core.gained_slack() {
            self.notices.push(g.to_string());
        }
        RunReport {
            timing: run.timing.report(),
            cycles: run.cycles,
            frozen_cycles: run.frozen,
            estimated_rad: self.core.estimate_rad().to_vec(),
            tensions_n: self.core.tension_n().to_vec(),
            first_clamps: run.first_clamps,
            notices: self.notices.take(),
            stalls: run.stalls,
            longest_stall_s: run.longest_stall.as_secs_f64(),
        }
    }

    /// A run's clock and counts, its timing's room reserved; the watchdogs armed.
    fn begin_run(&mut self, trajectory: &dyn JointSource) -> Result<RunState, ControlError> {
        let nj = self.core.hand().joint_count();
        if trajectory.joint_count() != nj {
            return Err(ControlError::LengthMismatch {
                what: "trajectory joints vs hand joints",
                expected: nj,
                actual: trajectory.joint_count(),
            });
        }
        let rate_hz = self.core.options().rate_hz;
        let mut timing = LoopTiming::new(rate_hz, self.wire_limit().hz)?;
        self.bus.map_indirect(self.client.client_mut())?;
        self.bus.arm_watchdog(self.client.client_mut())?;
        // The first slot after the arming's writes: they are no part of a cycle.
        let start = self.client.client().transport().now().0;
        let schedule = Schedule::new(start, rate_hz)?;
        let period = schedule.period();
        // Room for the planned cycles (up to a cap; a free-running loop has no plan), so
        // that the steady-state cycle does not allocate.
        let planned = trajectory.duration_s() * rate_hz.min(MAX_PLANNED_RATE_HZ);
        timing.reserve((planned.ceil() as usize).saturating_add(2).min(MAX_RESERVED_CYCLES));
        self.notices.clear();
        // A command prepared in an earlier run belongs to another trajectory.
        self.prepared = None;
        Ok(RunState {
            schedule,
            wake_lead: WakeLead::new(period),
            start,
            timing,
            watchdog: Duration::from_millis(u64::from(self.bus.watchdog_units) * u64::from(WATCHDOG_UNIT_MS)),
            max_step: (4 * period).max(MAX_TRAJECTORY_STEP),
            sample: JointSample::default(),
            traj_s: 0.0,
            last_cycle: None,
            proceed: true,
            cycles: 0,
            frozen: 0,
            first_clamps: Vec::new(),
            stalls: 0,
            longest_stall: Duration::ZERO,
            held_before: self.core.held().to_vec(),
        })
    }

    /// Waits for the cycle's slot on the transport's clock (none when the loop is behind:
    /// [`Schedule`]; woken the sleeps' overshoot early, [`WakeLead`]): the cycle's start
    /// and deadline (none flat out).
    fn wait_for_slot(&mut self, run: &mut RunState) -> (Duration, Option<Duration>) {
        let transport = self.client.client_mut().transport_mut();
        let now = transport.now().0;
        let slot = run.schedule.next_cycle(now);
        let wake_at = run.wake_lead.wake_at(slot.start);
        if wake_at > now {
            transport.sleep(wake_at - now);
            run.wake_lead.woke(wake_at, transport.now().0);
        }
        (transport.now().0, slot.deadline)
    }

    /// The stop flag is set: the hand is safe first; the last cycle's row is still logged.
    fn interrupted(
        &mut self,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> ControlError {
        let safe = self.go_safe(self.core.options().policy.safe_state);
        let _ = self.pending.finish(&mut self.core, &self.bus.readings, observer);
        let cause = crate::control::interrupt::requested().unwrap_or(StopCause::Signal(libc::SIGINT));
        ControlError::Interrupted { cause, safe }
    }

    /// A stall (the process not run: a loaded host, SIGSTOP) may have outlasted the
    /// servos' Bus Watchdog, which then stopped them and refuses goals: read it, clear and
    /// re-arm it, and go on; too many stalls end the run with that cause.
    fn ride_out_stall(&mut self, run: &mut RunState, cycle_start: Duration) -> Result<(), ControlError> {
        let Some(gap) = run.last_cycle.map(|last| cycle_start - last) else { return Ok(()) };
        if run.watchdog.is_zero() || gap < run.watchdog / 2 {
            return Ok(());
        }
        let tripped = self.bus.rearm_after_stall(self.client.client_mut())?;
        run.longest_stall = run.longest_stall.max(gap);
        if gap >= run.watchdog || tripped > 0 {
            run.stalls += 1;
            self.notices.push(format!(
                "the loop stalled {:.0} ms (the servos' Bus Watchdog is {} ms): {tripped} servo(s) read tripped and had stopped; cleared, re-armed, the move resumed from where the hand was",
                gap.as_secs_f64() * 1e3,
                run.watchdog.as_millis()
            ));
        }
        if run.stalls > self.core.options().stalls_allowed {
            let safe = self.go_safe(self.core.options().policy.safe_state);
            return Err(ControlError::LoopStalled {
                stalls: run.stalls,
                longest_ms: run.longest_stall.as_secs_f64() * 1e3,
                watchdog_ms: run.watchdog.as_millis() as u32,
                safe,
            });
        }
        Ok(())
    }

    /// This cycle's command (the one prepared during the last reply when it is for about
    /// this instant), the take-up, the goals sent and the state read back. Returns whether
    /// the goals went out; an error is the command's or `observer`'s.
    fn send_command(
        &mut self,
        run: &mut RunState,
        trajectory: &dyn JointSource,
        cycle_start: Duration,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<bool, ControlError> {
        let period = run.last_cycle.map(|last| cycle_start - last);
        if let Some(p) = period {
            run.traj_s += p.min(run.max_step).as_secs_f64();
        }
        let t_s = run.traj_s.min(trajectory.duration_s());
        let clamps = match self.prepared.take() {
            // Prepared while the last reply was on the wire, for about this instant.
            Some(p) if (p.trajectory_s - t_s).abs() <= PREPARED_WITHIN.as_secs_f64() => {
                std::mem::swap(&mut self.command, &mut self.next);
                p.clamps
            }
            _ => {
                trajectory.sample_into(t_s, &mut run.sample);
                self.core.command(&run.sample, &mut self.command, &mut self.notices)?
            }
        };
        if run.first_clamps.is_empty() && !clamps.is_empty() {
            run.first_clamps = clamps;
        }
        self.core.take_up(run.traj_s, &mut self.command);
        self.bus.set_goals(&self.command.goal_ticks);
        // The next cycle's command, if it starts one period from now.
        let next = period.map(|p| (trajectory, (run.traj_s + p.as_secs_f64()).min(trajectory.duration_s())));
        self.send_goals_and_read_state(next, &mut run.sample, observer)
    }

    /// Sends the goals and reads the state back: with Fast Sync Read, both requests in
    /// one write to the port, and, while they and the reply are on the wire, the command
    /// for `next` (a trajectory and an instant on it) prepared and the last cycle finished
    /// ([`Pending::finish`]). Returns whether the goals went out; an error is `observer`'s.
    fn send_goals_and_read_state(
        &mut self,
        next: Option<(&dyn JointSource, f64)>,
        sample: &mut JointSample,
        observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
    ) -> Result<bool, ControlError> {
        let Self { client, core, bus, next: next_command, prepared, pending, notices, .. } = self;
        let client = client.client_mut();
        if !bus.use_fast_read {
            pending.finish(core, &bus.readings, observer)?;
            let sent = match client.sync_write_reg(GOAL_POSITION, &bus.goal_writes) {
                Ok(()) => true,
                Err(e) => {
                    notices.push(format!("sync write of goal positions failed: {e}"));
                    false
                }
            };
            bus.read_state(client, core, notices);
            return Ok(sent);
        }
        let mut finished = Ok(());
        let result = client.sync_write_fast_sync_read_into_while(
            &SyncWrite::of(GOAL_POSITION, &bus.goal_writes),
            &FastSyncRead { address: bus.state_read.address(), len: bus.state_read.len(), ids: &bus.ids },
            &mut bus.read,
            &mut || {
                if let Some(next) = next {
                    *prepared = prepare_command(core, next_command, notices, next, sample);
                }
                finished = pending.finish(core, &bus.readings, observer);
            },
        );
        // Refused before sending, or the port failed: the goals may not have gone out.
        let sent = !matches!(
            result,
            Err(DriverError::Invalid { .. } | DriverError::NotAnswered { .. } | DriverError::Transport(_))
        );
        if let (false, Err(e)) = (sent, &result) {
            notices.push(format!("sync write of goal positions failed: {e}"));
        }
        // Before the next reading replaces them, should the request have gone out
        // without its wait (a port that failed at once).
        if finished.is_ok() {
            finished = pending.finish(core, &bus.readings, observer);
        }
        bus.take_state(client, core, notices, result);
        finished.map(|()| sent)
    }

    /// The fault policy's decision on this cycle's readings, acted on: the safe state
    /// (an error), reboots, the Goal Currents of spools held at zero (`held_before`: as
    /// they were written last), restores. Returns whether the next cycle may command.
    fn decide(&mut self, held_before: &mut Vec<bool>) -> Result<bool, ControlError> {
        let now = self.client.client().transport().now().0;
        let decision = self.core.decide(now, &self.bus.readings, &self.command)?;
        for n in &decision.notices {
            self.notices.push_notice(n);
        }
        let proceed = match &decision.action {
            Action::Safe { state, faults } => {
                let faults = self.attribute_to_watchdog(faults);
                let safe = self.go_safe(*state);
                // Safe first; then what the last readings say of slack gained (a slack
                // tendon the plan pulls is often one that crept).
                for g in self.core.gained_slack() {
                    self.notices.push(g.to_string());
                }
                return Err(ControlError::Fault { safe, faults });
            }
            Action::Freeze => false,
            Action::Continue => true,
        };
        let client = self.client.client_mut();
        for &id in &decision.reboot {
            if let Some(i) = self.bus.ids.iter().position(|&x| x == id) {
                match client.reboot(id) {
                    Ok(_) => {
                        self.bus.pending_restore[i] = true;
                        self.bus.indirect_mapped[i] = false;
                    }
                    Err(e) => self.notices.push(format!("servo {id}: reboot failed: {e}")),
                }
            }
        }
        if self.core.held() != held_before.as_slice() {
            self.bus.write_goal_currents(client, &self.core, &mut self.notices);
            held_before.clone_from_slice(self.core.held());
        }
        self.bus.restore_rebooted(client, &self.core, &mut self.notices);
        Ok(proceed)
    }

    /// The observer's error `e`, after the hand went to its safe state.
    fn observer_failed(&mut self, e: ControlError) -> ControlError {
        let safe = self.go_safe(self.core.options().policy.safe_state);
        ControlError::Observer { safe, message: e.to_string() }
    }

    /// Every servo as the safe state needs it: held where it was last read (what a second
    /// thread needs to put the hand safe when this loop does not answer).
    pub fn safe_servos(&self) -> Vec<SafeServo> {
        self.core
            .servos()
            .iter()
            .enumerate()
            .map(|(i, s)| SafeServo {
                id: s.id,
                model: s.model,
                current_limit_ma: s.current_limit_ma,
                hold_ma: None,
                hold_ticks: Some(
                    (i64::from(self.bus.readings.ticks[i].unwrap_or(self.command.goal_ticks[i]))
                        - self.bus.turn_offset_ticks[i]) as i32,
                ),
                indirect: self.bus.indirect_saved[i],
            })
            .collect()
    }

    /// Puts every servo in `state` and reads them back ([`safe_state::enter`]).
    fn go_safe(&mut self, state: SafeState) -> SafeReport {
        let servos = self.safe_servos();
        self.enter_safe_state(&servos, state)
    }

    fn enter_safe_state(&mut self, servos: &[SafeServo], state: SafeState) -> SafeReport {
        let client = self.client.client_mut();
        // The loop's reply margin is tight; the safe state waits as one-shot commands do.
        let loop_margin_us = client.config().margin_us;
        client.config_mut().margin_us = loop_margin_us.max(ONE_SHOT_MARGIN_US);
        let report = safe_state::enter(client, servos, state);
        client.config_mut().margin_us = loop_margin_us;
        // The servos' own indirect addresses are back (or may be): the next run maps its own.
        self.bus.indirect_mapped.fill(false);
        report
    }

    /// `faults` with a spool that did not follow its goal put down to its Bus Watchdog
    /// where that read tripped: a tripped servo stops and refuses goals, which looks like
    /// a jammed spool but is not one.
    fn attribute_to_watchdog(&mut self, faults: &[Fault]) -> Vec<Fault> {
        let watchdog_ms = u32::from(self.bus.watchdog_units) * WATCHDOG_UNIT_MS;
        let client = self.client.client_mut();
        faults
            .iter()
            .map(|f| match f.kind {
                FaultKind::NotFollowing { .. } | FaultKind::UnexpectedSlack { .. } if watchdog_ms > 0 => {
                    match client.read(f.id, BUS_WATCHDOG) {
                        Ok(r) if i64::from(r.value) == BUS_WATCHDOG_TRIPPED => {
                            Fault { id: f.id, kind: FaultKind::WatchdogTripped { watchdog_ms } }
                        }
                        _ => f.clone(),
                    }
                }
                _ => f.clone(),
            })
            .collect()
    }
}

/// Sets up the servos and moves the hand from its present estimate to `target_rad` in
/// `duration_s` (plus the settle hold). The target is clamped to the limits before
/// anything is sent.
pub fn run_move<C: ClientHandle>(
    client: C,
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    target_rad: &[f64],
    duration_s: f64,
    options: LoopOptions,
    observer: &mut dyn FnMut(&CycleView<'_>) -> Result<(), ControlError>,
) -> Result<RunReport, ControlError> {
    let mut controller = Controller::start(client, hand, measured, options)?;
    let (trajectory, _) = controller.plan_move(target_rad, duration_s)?;
    controller.run(&trajectory, observer)
}

/// Wire-time limit of one cycle of `payload` ([`Controller::payload`]; a Sync Write of
/// goals to `servos` servos, a Fast Sync Read from each, the extra reads) at `baud`, with
/// the return delay paid once per exchange: [`CyclePayload::wire_limit_hz`].
pub fn wire_limit_hz(servos: usize, baud: u32, return_delay_us: u32, payload: CyclePayload) -> f64 {
    payload.wire_limit_hz(servos, baud, return_delay_us)
}

/// The most cycles per second a bus's wire carries ([`wire_limit_hz`]), with what it is
/// computed from: what a refused rate names, and what the timing report compares with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireLimit {
    /// Servos on the loop (one per tendon).
    pub servos: usize,
    /// The bus's baud rate (bit/s).
    pub baud: u32,
    /// The servos' Return Delay Time (µs).
    pub return_delay_us: u32,
    /// What each cycle writes and reads.
    pub payload: CyclePayload,
    /// Cycles per second.
    pub hz: f64,
}

impl WireLimit {
    /// The limit of a cycle of `payload` for `servos` servos at `baud` with
    /// `return_delay_us`.
    pub fn of(servos: usize, baud: u32, return_delay_us: u32, payload: CyclePayload) -> WireLimit {
        WireLimit {
            servos,
            baud,
            return_delay_us,
            payload,
            hz: wire_limit_hz(servos, baud, return_delay_us, payload),
        }
    }

    /// The highest limit `hand`'s loop can have on `client`'s bus (its baud rate, return
    /// delay and protocol; [`CyclePayload::fewest`]): what is known before the bus is asked
    /// which servos it holds. The start checks the rate again, before its first write,
    /// against the payload the servos found allow.
    pub fn of_bus<T: Transport>(hand: &Hand, client: &Client<T>, options: &LoopOptions) -> WireLimit {
        let fewest =
            CyclePayload::fewest(client.config().protocol, options.indirect_read, options.temperature_sweep);
        WireLimit::on_client(client, hand.tendon_count(), fewest)
    }

    /// The limit of a cycle of `payload` for `servos` servos on `client`'s bus (its baud
    /// rate and return delay).
    pub fn on_client<T: Transport>(client: &Client<T>, servos: usize, payload: CyclePayload) -> WireLimit {
        WireLimit::of(servos, client.transport().baud_rate(), client.config().return_delay_us, payload)
    }

    /// `rate_hz` refused above the limit ([`FLAT_OUT_HZ`] runs at it).
    pub fn check(&self, rate_hz: f64) -> Result<(), ControlError> {
        if rate_hz != FLAT_OUT_HZ && rate_hz > self.hz {
            return Err(ControlError::RateAboveWireLimit { rate_hz, limit: *self });
        }
        Ok(())
    }
}

impl std::fmt::Display for WireLimit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = self.payload;
        write!(
            f,
            "{:.1} Hz ({} servos at {} bit/s, return delay {} µs, {} bytes read per servo: one Sync \
             Write of goal positions and one Fast Sync Read a cycle",
            self.hz, self.servos, self.baud, self.return_delay_us, p.read_bytes
        )?;
        if p.extra_reads > 0 {
            write!(f, ", plus {} one-servo Read(s) of {} byte(s)", p.extra_reads, p.extra_read_bytes)?;
        }
        write!(f, ")")
    }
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
    fn a_runner_that_owns_its_client_gives_it_back_with_the_hand_safe() {
        use crate::dynamixel::ClientConfig;
        use crate::sim::SimBus;
        let hand = Hand::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/test-finger.ron"))
            .unwrap();
        let n = hand.tendon_count();
        let mut bus = SimBus::with_servos(3_000_000, Model::Xc330T288, 1..=n as u8).unwrap();
        for id in 1..=n as u8 {
            bus.servo_mut(id).unwrap().configure("return_delay_time", 0).unwrap();
        }
        let config = ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() };
        let options = LoopOptions { expect_taut: false, ..LoopOptions::default() };
        // No hand on this bus: the tendons read slack, which is not checked.
        let mut controller =
            Controller::start(Client::with_config(bus, config), &hand, &vec![None; n], options).unwrap();
        let (trajectory, _) = controller.plan_move(&hand.rest_pose(), 0.1).unwrap();
        let report = controller.run(&trajectory, &mut |_| Ok(())).unwrap();
        assert!(report.cycles > 10 && report.frozen_cycles == 0, "{report:?}");
        let safe = controller.finish();
        assert!(safe.verified(), "{safe}");
        let mut client = controller.into_client();
        for id in 1..=n as u8 {
            let torque = client.read(id, TORQUE_ENABLE).unwrap().value;
            let goal_current = client.read(id, GOAL_CURRENT).unwrap().value;
            assert!(torque == 0 || goal_current < current_raw(Model::Xc330T288, 100.0), "servo {id}");
        }
    }

    #[test]
    fn a_faster_loop_gets_as_many_more_slack_and_following_cycles_as_it_runs_in_their_time() {
        let d = LoopOptions::default();
        let fast = d.budgets_at(600.0).policy;
        assert_eq!((fast.slack_cycles_allowed, fast.following_cycles_allowed), (75, 60));
        let slow = d.budgets_at(50.0).policy;
        assert_eq!((slow.slack_cycles_allowed, slow.following_cycles_allowed), (25, 20), "never fewer");
        assert_eq!(fast.missed_cycles_allowed, d.policy.missed_cycles_allowed, "silence has its own time");
        // 688.1 Hz: 0.125 s of slack is 86.01 cycles, rounded up.
        assert_eq!(d.budgets_at(688.1).policy.slack_cycles_allowed, 87);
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
