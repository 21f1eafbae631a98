//! The fault policy: each cycle's servo readings in, this cycle's action out.
//!
//! [`FaultMonitor`] is a pure state machine driven by the time passed to it (no wall
//! clock). Per cycle it answers [`Action::Continue`], [`Action::Freeze`] (send nothing
//! new: a reading is missing or stale, or a servo is being rebooted or cooled) or
//! [`Action::Safe`] (go to the configured [`SafeState`] now; the faults name the servo
//! and why). Once safe it stays safe: a fault is not cleared by a later good reading.
//!
//! The policy:
//! - No reply, or a reading older than `max_reading_age_s`, is a missed cycle: the loop
//!   freezes, and after `missed_cycles_allowed` consecutive misses spanning at least
//!   `min_silence_s` (a loaded host delays a few replies; a dead servo stays silent) it
//!   goes safe. Nothing
//!   is decided from a stale reading (no reboot, no resume).
//! - Overload (hardware error bit 5) is answered by a reboot: never more often than
//!   `reboot_min_interval_s` per servo, a warning from the `reboot_warn_after`-th reboot
//!   on, and once `reboot_give_up_after` reboots have not cured it, the safe state.
//!   Within `reboot_grace_s` of a reboot a silent or slack servo is expected.
//! - Overheating (bit 2, or a temperature at its limit) holds that spool at zero current
//!   until it reads `cool_margin_c` below its limit, then (rebooting once to clear a
//!   latched error bit) resumes. With [`ThermalHold::Hand`] the rest of the hand freezes
//!   meanwhile; with [`ThermalHold::Spool`] it carries on.
//! - Any other hardware error (input voltage, encoder, electrical shock), a tension above
//!   the servo's limit, a present current above its limit, or a tendon slack where it
//!   should be taut (for more than `slack_cycles_allowed` cycles), a spool that stays more
//!   than `max_following_error_mm` of tendon from its goal, standing still, while the plan is slow (for
//!   more than `following_cycles_allowed` cycles: jammed, blocked, or pulling at its
//!   tension cap): the safe state.

use std::fmt;
use std::time::Duration;

use crate::control::ControlError;
pub use crate::dynamixel::status::HardwareErrorStatus;

/// Where the hand goes on a fault.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub enum SafeState {
    /// Every spool held at a low goal current, so tendons stay taut but cannot pull hard.
    HoldLowCurrent {
        /// The goal current each spool is held at, in mA.
        current_ma: f64,
    },
    /// Torque off on every servo: the hand goes limp.
    TorqueOff,
}

impl fmt::Display for SafeState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SafeState::HoldLowCurrent { current_ma } => write!(f, "holding at {current_ma} mA"),
            SafeState::TorqueOff => write!(f, "torque off"),
        }
    }
}

/// While a spool cools, does the rest of the hand wait or carry on?
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
pub enum ThermalHold {
    /// The whole hand freezes until the spool has cooled.
    Hand,
    /// Only the cooling spool waits; the rest of the hand carries on.
    Spool,
}

/// The policy's settings (see the module docs). Seconds and degrees Celsius, as in files.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultPolicy {
    /// Where the hand goes on a fault.
    pub safe_state: SafeState,
    /// A reading older than this (s) counts as a missed cycle.
    pub max_reading_age_s: f64,
    /// Consecutive missed cycles ridden out (frozen) before the safe state.
    pub missed_cycles_allowed: u32,
    /// A run of missed cycles is a fault only once it has lasted this long (s) too.
    pub min_silence_s: f64,
    /// Cycles a tendon may read slack where it should be taut before the safe state.
    pub slack_cycles_allowed: u32,
    /// How far (mm of tendon) a still spool may stay from its goal while the plan is slow.
    pub max_following_error_mm: f64,
    /// Cycles a spool may stay beyond `max_following_error_mm` before the safe state.
    pub following_cycles_allowed: u32,
    /// The shortest time (s) between two overload reboots of one servo.
    pub reboot_min_interval_s: f64,
    /// From this overload reboot of a servo on, each one is reported with a warning.
    pub reboot_warn_after: u32,
    /// After this many overload reboots of a servo without a cure, the safe state.
    pub reboot_give_up_after: u32,
    /// For this long (s) after a reboot, a silent or slack servo is expected.
    pub reboot_grace_s: f64,
    /// How far (°C) below its limit an overheated servo must cool before it resumes.
    pub cool_margin_c: f64,
    /// Whether the rest of the hand waits while a spool cools.
    pub thermal_hold: ThermalHold,
}

impl Default for FaultPolicy {
    fn default() -> Self {
        Self {
            safe_state: SafeState::HoldLowCurrent { current_ma: 20.0 },
            max_reading_age_s: 0.05,
            missed_cycles_allowed: 0,
            min_silence_s: 0.0,
            slack_cycles_allowed: 0,
            max_following_error_mm: 2.0,
            following_cycles_allowed: 0,
            reboot_min_interval_s: 2.0,
            reboot_warn_after: 3,
            reboot_give_up_after: 5,
            reboot_grace_s: 0.5,
            cool_margin_c: 10.0,
            thermal_hold: ThermalHold::Hand,
        }
    }
}

impl FaultPolicy {
    pub(crate) fn check(&self) -> Result<(), ControlError> {
        let seconds = [
            ("maximum reading age (s)", self.max_reading_age_s),
            ("minimum reboot interval (s)", self.reboot_min_interval_s),
            ("reboot grace (s)", self.reboot_grace_s),
            ("minimum silence (s)", self.min_silence_s),
            ("cooling margin (°C)", self.cool_margin_c),
        ];
        for (what, value) in seconds {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ControlError::NotPositive { what, value });
            }
        }
        if let SafeState::HoldLowCurrent { current_ma } = self.safe_state {
            if !(current_ma.is_finite() && current_ma >= 0.0) {
                return Err(ControlError::NotPositive {
                    what: "safe-state hold current (mA)",
                    value: current_ma,
                });
            }
        }
        Ok(())
    }
}

/// The limits the monitor holds one servo to.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServoGuard {
    /// The servo's ID on the bus.
    pub id: u8,
    /// The present current above which the servo is at fault, in mA.
    pub max_current_ma: f64,
    /// The tendon tension above which the servo is at fault, in newtons.
    pub max_tension_n: f64,
    /// The temperature at which the servo is held to cool, in °C.
    pub temperature_limit_c: f64,
}

/// What one servo reported this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoReading {
    /// The servo's ID on the bus.
    pub id: u8,
    /// `None`: the servo did not answer this cycle.
    pub status: Option<ServoStatus>,
}

/// A servo's answer, and what the estimator made of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoStatus {
    /// When it was read, on the loop's clock.
    pub read_at: Duration,
    /// The servo's Hardware Error Status.
    pub hardware_error: HardwareErrorStatus,
    /// Its Present Current, in mA.
    pub present_current_ma: f64,
    /// Its Present Temperature, in °C.
    pub temperature_c: f64,
    /// Estimated tension of the tendon on this spool.
    pub tension_n: f64,
    /// The estimator found this tendon slack.
    pub slack: bool,
    /// The plan (pretension, antagonists) wants this tendon taut now.
    pub expected_taut: bool,
    /// How far the spool is from its goal, in mm of tendon; `None` while it is not
    /// expected to keep up (a fast move, a take-up, a held chain) or still turning.
    pub following_error_mm: Option<f64>,
}

/// Why the hand went to its safe state.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultKind {
    /// The servo did not answer.
    NoReply {
        /// Consecutive cycles without a reply.
        missed_cycles: u32,
    },
    /// The servo's readings were too old to use.
    Stale {
        /// The age of the last reading, in seconds.
        age_s: f64,
        /// The policy's `max_reading_age_s`.
        max_age_s: f64,
        /// Consecutive cycles without a fresh reading.
        missed_cycles: u32,
    },
    /// A hardware error no reboot or cooling cures (input voltage, encoder, electrical shock).
    HardwareError(HardwareErrorStatus),
    /// Overload reboots did not cure the servo: `reboot_give_up_after` were spent.
    RebootBudgetSpent {
        /// How many overload reboots were issued.
        reboots: u32,
    },
    /// The present current was above the servo's limit.
    Overcurrent {
        /// The present current, in mA.
        present_ma: f64,
        /// The servo's current limit, in mA.
        max_ma: f64,
    },
    /// The tendon's tension was above the servo's limit.
    TensionOverLimit {
        /// The estimated tension, in newtons.
        tension_n: f64,
        /// The servo's tension limit, in newtons.
        max_n: f64,
    },
    /// The tendon was slack where the plan wants it taut, for too long.
    UnexpectedSlack {
        /// Consecutive cycles it was slack.
        cycles: u32,
    },
    /// The spool stayed away from its goal, standing still, while the plan was slow.
    NotFollowing {
        /// How far the spool was from its goal, in mm of tendon.
        error_mm: f64,
        /// The policy's `max_following_error_mm`.
        limit_mm: f64,
        /// Consecutive cycles it stayed that far.
        cycles: u32,
    },
    /// The servo's Bus Watchdog tripped (read -1): it stopped and refuses goals.
    WatchdogTripped {
        /// The Bus Watchdog the servo was armed with, in milliseconds.
        watchdog_ms: u32,
    },
}

/// A fault on one servo.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// The servo's ID on the bus.
    pub id: u8,
    /// What went wrong.
    pub kind: FaultKind,
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "servo {}: ", self.id)?;
        match &self.kind {
            FaultKind::NoReply { missed_cycles } => write!(f, "no reply for {missed_cycles} cycle(s)"),
            FaultKind::Stale { age_s, max_age_s, missed_cycles } => write!(
                f,
                "reading {:.1} ms old (limit {:.1} ms), {missed_cycles} cycle(s) without a fresh one",
                age_s * 1e3,
                max_age_s * 1e3
            ),
            FaultKind::HardwareError(e) => write!(f, "hardware error 0x{:02X}: {e}", e.0),
            FaultKind::RebootBudgetSpent { reboots } => {
                write!(f, "overload persists after {reboots} reboots")
            }
            FaultKind::Overcurrent { present_ma, max_ma } => {
                write!(f, "present current {present_ma:.0} mA above its limit {max_ma:.0} mA")
            }
            FaultKind::TensionOverLimit { tension_n, max_n } => {
                write!(f, "tension {tension_n:.2} N above its limit {max_n:.2} N")
            }
            FaultKind::UnexpectedSlack { cycles } => {
                write!(f, "tendon slack for {cycles} cycle(s) where it should be taut")
            }
            FaultKind::NotFollowing { error_mm, limit_mm, cycles } => write!(
                f,
                "spool {error_mm:.1} mm of tendon from its goal for {cycles} cycle(s) (limit {limit_mm:.1} mm): jammed, blocked or at its tension cap"
            ),
            FaultKind::WatchdogTripped { watchdog_ms } => write!(
                f,
                "its {watchdog_ms} ms Bus Watchdog tripped (the loop was silent longer than that): the servo stopped and refused goals"
            ),

        }
    }
}

/// Whether `faults` are every one of `servo_count` servos gone silent at once: the bus
/// itself (port, adapter, power, a host too loaded to serve it), not one servo.
pub fn every_servo_silent(faults: &[Fault], servo_count: usize) -> bool {
    let silent = faults.iter().filter(|f| matches!(f.kind, FaultKind::NoReply { .. })).count();
    servo_count > 1 && silent == servo_count
}

/// Why a servo is rebooted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RebootReason {
    /// Overload (hardware error bit 5): a reboot clears it.
    Overload,
    /// The servo has cooled: a reboot clears its latched overheating bit.
    ClearOverheating,
}

/// Things worth telling the user that are not (yet) faults.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// The servo did not answer; the loop froze.
    NoReply {
        /// The servo's ID.
        id: u8,
        /// Consecutive cycles without a reply so far.
        missed_cycles: u32,
    },
    /// The servo's reading was too old to use; the loop froze.
    Stale {
        /// The servo's ID.
        id: u8,
        /// The reading's age, in seconds.
        age_s: f64,
    },
    /// The servo is silent because it is rebooting (within its grace time).
    AwaitingReboot {
        /// The servo's ID.
        id: u8,
    },
    /// The servo is rebooted this cycle.
    Rebooting {
        /// The servo's ID.
        id: u8,
        /// Why it is rebooted.
        reason: RebootReason,
        /// Overload reboots of this servo so far, this one included.
        overload_reboots: u32,
    },
    /// An overload reboot waits for the shortest interval since the last one.
    RebootDeferred {
        /// The servo's ID.
        id: u8,
        /// How long until the next reboot is allowed, in seconds.
        wait_s: f64,
    },
    /// A servo has been rebooted for overload often; it gives up soon.
    RebootWarning {
        /// The servo's ID.
        id: u8,
        /// Overload reboots of this servo so far.
        overload_reboots: u32,
        /// The policy's `reboot_give_up_after`.
        give_up_after: u32,
    },
    /// A spool overheated: it is held at zero current until it cools.
    Cooling {
        /// The servo's ID.
        id: u8,
        /// Its temperature, in °C.
        temperature_c: f64,
        /// The temperature it resumes at, in °C.
        resume_at_c: f64,
    },
    /// A cooled spool resumes.
    Cooled {
        /// The servo's ID.
        id: u8,
        /// Its temperature, in °C.
        temperature_c: f64,
    },
    /// A tendon is slack where it should be taut (not yet a fault).
    Slack {
        /// The servo's ID.
        id: u8,
        /// Consecutive cycles slack so far.
        cycles: u32,
    },
}

impl fmt::Display for Notice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Notice::NoReply { id, missed_cycles } => {
                write!(f, "servo {id}: no reply, up to {missed_cycles} cycle(s) in a row")
            }
            Notice::Stale { id, age_s } => write!(f, "servo {id}: reading {:.1} ms old, not used", age_s * 1e3),
            Notice::AwaitingReboot { id } => write!(f, "servo {id}: rebooting"),
            Notice::Rebooting { id, reason, overload_reboots } => match reason {
                RebootReason::Overload => write!(f, "servo {id}: overload, reboot {overload_reboots}"),
                RebootReason::ClearOverheating => write!(f, "servo {id}: cooled, reboot to clear overheating"),
            },
            Notice::RebootDeferred { id, wait_s } => {
                write!(f, "servo {id}: overload, next reboot allowed in {wait_s:.2} s")
            }
            Notice::RebootWarning { id, overload_reboots, give_up_after } => write!(
                f,
                "WARNING servo {id}: rebooted {overload_reboots} times for overload (gives up after {give_up_after})"
            ),
            Notice::Cooling { id, temperature_c, resume_at_c } => write!(
                f,
                "servo {id}: {temperature_c:.0} °C, spool held at zero current until {resume_at_c:.0} °C"
            ),
            Notice::Cooled { id, temperature_c } => write!(f, "servo {id}: cooled to {temperature_c:.0} °C, resuming"),
            Notice::Slack { id, cycles } => write!(f, "servo {id}: tendon slack, up to {cycles} cycle(s) in a row"),
        }
    }
}

impl Notice {
    /// For a notice whose count runs up each cycle its condition lasts: what runs, on
    /// which servo, and for how many cycles so far.
    pub fn running(&self) -> Option<(&'static str, u8, u32)> {
        match *self {
            Notice::Slack { id, cycles } => Some(("slack", id, cycles)),
            Notice::NoReply { id, missed_cycles } => Some(("no reply", id, missed_cycles)),
            _ => None,
        }
    }
}

/// This cycle's action for the whole hand.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// All readings fresh and healthy: command the next target.
    Continue,
    /// Send no new target this cycle (the servos hold their last goals).
    Freeze,
    /// Go to `state` now and stop; `faults` is never empty.
    Safe {
        /// The safe state to enter.
        state: SafeState,
        /// The faults, each naming its servo.
        faults: Vec<Fault>,
    },
}

/// The monitor's answer for one cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// What the whole hand does this cycle.
    pub action: Action,
    /// Servos to reboot this cycle (then restore their mode and torque).
    pub reboot: Vec<u8>,
    /// Spools to hold at zero goal current this cycle (cooling).
    pub held_at_zero_current: Vec<u8>,
    /// What to tell the user this cycle.
    pub notices: Vec<Notice>,
}

#[derive(Debug, Clone, Default)]
struct ServoState {
    missed: u32,
    /// When the present run of missed cycles began.
    silent_since: Option<Duration>,
    slack: u32,
    lagging: u32,
    overload_reboots: u32,
    last_reboot_at: Option<Duration>,
    grace_until: Option<Duration>,
    cooling: bool,
}

/// The fault policy's state machine (see the module docs).
#[derive(Debug, Clone)]
pub struct FaultMonitor {
    policy: FaultPolicy,
    guards: Vec<ServoGuard>,
    states: Vec<ServoState>,
    latched: Option<Action>,
    /// This cycle's readings in guard order, reused from cycle to cycle.
    by_guard: Vec<Option<ServoStatus>>,
}

impl FaultMonitor {
    /// A monitor holding each servo of `guards` to `policy`; refuses a bad policy, a servo twice, or a limit
    /// that is not a number.
    pub fn new(policy: FaultPolicy, guards: Vec<ServoGuard>) -> Result<Self, ControlError> {
        policy.check()?;
        for (i, g) in guards.iter().enumerate() {
            if guards[..i].iter().any(|o| o.id == g.id) {
                return Err(ControlError::Duplicate { what: "servo", name: g.id.to_string() });
            }
            for (what, value) in [
                ("maximum current (mA)", g.max_current_ma),
                ("maximum tension (N)", g.max_tension_n),
                ("temperature limit (°C)", g.temperature_limit_c),
            ] {
                if !value.is_finite() {
                    return Err(ControlError::NotFinite { what, name: format!("servo {}", g.id), value });
                }
            }
        }
        let states = vec![ServoState::default(); guards.len()];
        let by_guard = vec![None; guards.len()];
        Ok(Self { policy, guards, states, latched: None, by_guard })
    }

    /// The policy the monitor applies.
    pub fn policy(&self) -> &FaultPolicy {
        &self.policy
    }

    /// Overload reboots issued so far for servo `id`.
    pub fn overload_reboots(&self, id: u8) -> Option<u32> {
        self.index_of(id).map(|i| self.states[i].overload_reboots)
    }

    /// Whether servo `id` is being held at zero current to cool.
    pub fn is_cooling(&self, id: u8) -> Option<bool> {
        self.index_of(id).map(|i| self.states[i].cooling)
    }

    fn index_of(&self, id: u8) -> Option<usize> {
        self.guards.iter().position(|g| g.id == id)
    }

    /// Judges this cycle's readings at time `now`. A configured servo missing from
    /// `readings` counts as not answering. Readings for an unknown servo, or two for one
    /// servo, are an error and change nothing.
    pub fn check(&mut self, now: Duration, readings: &[ServoReading]) -> Result<Decision, ControlError> {
        let mut by_guard = std::mem::take(&mut self.by_guard);
        by_guard.clear();
        by_guard.resize(self.guards.len(), None);
        for (k, r) in readings.iter().enumerate() {
            let i = self.index_of(r.id).ok_or(ControlError::UnknownServo { id: r.id })?;
            if readings[..k].iter().any(|o| o.id == r.id) {
                return Err(ControlError::Duplicate { what: "reading for servo", name: r.id.to_string() });
            }
            by_guard[i] = r.status;
        }
        if let Some(action) = &self.latched {
            return Ok(Decision {
                action: action.clone(),
                reboot: Vec::new(),
                held_at_zero_current: Vec::new(),
                notices: Vec::new(),
            });
        }

        let p = self.policy;
        let mut faults = Vec::new();
        let mut notices = Vec::new();
        let mut reboot = Vec::new();
        let mut held = Vec::new();
        let mut freeze = false;

        for (i, &status) in by_guard.iter().enumerate() {
            let g = self.guards[i];
            let st = &mut self.states[i];
            let id = g.id;
            let in_grace = st.grace_until.is_some_and(|until| now < until);
            if !in_grace {
                st.grace_until = None;
            }
            if st.cooling {
                // Held at zero current until a fresh reading says otherwise.
                held.push(id);
            }

            // A missed cycle: no answer, or an answer too old to act on.
            let fresh = match status {
                None => Err(None),
                Some(s) => {
                    let age_s = now.saturating_sub(s.read_at).as_secs_f64();
                    if age_s > p.max_reading_age_s {
                        Err(Some(age_s))
                    } else {
                        Ok(s)
                    }
                }
            };
            let s = match fresh {
                Ok(s) => s,
                Err(stale_age) => {
                    freeze = true;
                    if in_grace {
                        notices.push(Notice::AwaitingReboot { id });
                        continue;
                    }
                    st.missed += 1;
                    let missed_cycles = st.missed;
                    let silent_s = now.saturating_sub(*st.silent_since.get_or_insert(now)).as_secs_f64();
                    if missed_cycles > p.missed_cycles_allowed && silent_s >= p.min_silence_s {
                        let kind = match stale_age {
                            None => FaultKind::NoReply { missed_cycles },
                            Some(age_s) => {
                                FaultKind::Stale { age_s, max_age_s: p.max_reading_age_s, missed_cycles }
                            }
                        };
                        faults.push(Fault { id, kind });
                    } else {
                        notices.push(match stale_age {
                            None => Notice::NoReply { id, missed_cycles },
                            Some(age_s) => Notice::Stale { id, age_s },
                        });
                    }
                    continue;
                }
            };
            st.missed = 0;
            st.silent_since = None;

            let hw = s.hardware_error;
            if !hw.fatal().is_clear() {
                faults.push(Fault { id, kind: FaultKind::HardwareError(hw) });
                continue;
            }
            let may_reboot = |st: &ServoState| {
                st.last_reboot_at
                    .map_or(true, |at| now.saturating_sub(at).as_secs_f64() >= p.reboot_min_interval_s)
            };
            let wait_s = |st: &ServoState| {
                st.last_reboot_at
                    .map_or(0.0, |at| p.reboot_min_interval_s - now.saturating_sub(at).as_secs_f64())
            };

            let resume_at_c = g.temperature_limit_c - p.cool_margin_c;
            if !st.cooling && (hw.overheating() || s.temperature_c >= g.temperature_limit_c) {
                st.cooling = true;
                held.push(id);
                notices.push(Notice::Cooling { id, temperature_c: s.temperature_c, resume_at_c });
            } else if st.cooling && s.temperature_c <= resume_at_c {
                if hw.overheating() {
                    // Cool enough, but the error bit is latched until a reboot clears it.
                    if in_grace {
                        notices.push(Notice::AwaitingReboot { id });
                    } else if may_reboot(st) {
                        st.last_reboot_at = Some(now);
                        st.grace_until = Some(now + Duration::from_secs_f64(p.reboot_grace_s));
                        reboot.push(id);
                        let overload_reboots = st.overload_reboots;
                        notices.push(Notice::Rebooting {
                            id,
                            reason: RebootReason::ClearOverheating,
                            overload_reboots,
                        });
                    } else {
                        notices.push(Notice::RebootDeferred { id, wait_s: wait_s(st) });
                    }
                } else {
                    st.cooling = false;
                    held.retain(|h| *h != id);
                    notices.push(Notice::Cooled { id, temperature_c: s.temperature_c });
                }
            }
            if st.cooling {
                if p.thermal_hold == ThermalHold::Hand {
                    freeze = true;
                }
            } else if hw.overload() {
                // The servo has shut its output off; nothing it reports means anything now.
                freeze = true;
                if in_grace {
                    notices.push(Notice::AwaitingReboot { id });
                } else if st.overload_reboots >= p.reboot_give_up_after {
                    let reboots = st.overload_reboots;
                    faults.push(Fault { id, kind: FaultKind::RebootBudgetSpent { reboots } });
                } else if may_reboot(st) {
                    st.overload_reboots += 1;
                    st.last_reboot_at = Some(now);
                    st.grace_until = Some(now + Duration::from_secs_f64(p.reboot_grace_s));
                    reboot.push(id);
                    let overload_reboots = st.overload_reboots;
                    notices.push(Notice::Rebooting { id, reason: RebootReason::Overload, overload_reboots });
                    if overload_reboots >= p.reboot_warn_after {
                        let give_up_after = p.reboot_give_up_after;
                        notices.push(Notice::RebootWarning { id, overload_reboots, give_up_after });
                    }
                } else {
                    notices.push(Notice::RebootDeferred { id, wait_s: wait_s(st) });
                }
                continue;
            }

            if s.tension_n > g.max_tension_n {
                faults.push(Fault {
                    id,
                    kind: FaultKind::TensionOverLimit { tension_n: s.tension_n, max_n: g.max_tension_n },
                });
            }
            if s.present_current_ma.abs() > g.max_current_ma {
                faults.push(Fault {
                    id,
                    kind: FaultKind::Overcurrent {
                        present_ma: s.present_current_ma,
                        max_ma: g.max_current_ma,
                    },
                });
            }
            // A cooling spool is slack on purpose; a rebooted one until its torque is back.
            if s.slack && s.expected_taut && !st.cooling && !in_grace {
                st.slack += 1;
                if st.slack > p.slack_cycles_allowed {
                    faults.push(Fault { id, kind: FaultKind::UnexpectedSlack { cycles: st.slack } });
                } else {
                    notices.push(Notice::Slack { id, cycles: st.slack });
                }
            } else {
                st.slack = 0;
            }
            match s.following_error_mm {
                Some(error_mm) if error_mm > p.max_following_error_mm && !st.cooling && !in_grace => {
                    st.lagging += 1;
                    if st.lagging > p.following_cycles_allowed {
                        faults.push(Fault {
                            id,
                            kind: FaultKind::NotFollowing {
                                error_mm,
                                limit_mm: p.max_following_error_mm,
                                cycles: st.lagging,
                            },
                        });
                    }
                }
                _ => st.lagging = 0,
            }
        }
        self.by_guard = by_guard;

        if !faults.is_empty() {
            let action = Action::Safe { state: p.safe_state, faults };
            self.latched = Some(action.clone());
            return Ok(Decision { action, reboot: Vec::new(), held_at_zero_current: Vec::new(), notices });
        }
        let action = if freeze { Action::Freeze } else { Action::Continue };
        Ok(Decision { action, reboot, held_at_zero_current: held, notices })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LIMIT_C: f64 = 70.0;

    fn guards() -> Vec<ServoGuard> {
        [1u8, 2, 3]
            .map(|id| ServoGuard {
                id,
                max_current_ma: 900.0,
                max_tension_n: 20.0,
                temperature_limit_c: LIMIT_C,
            })
            .to_vec()
    }

    fn monitor(policy: FaultPolicy) -> FaultMonitor {
        FaultMonitor::new(policy, guards()).unwrap()
    }

    fn secs(s: f64) -> Duration {
        Duration::from_secs_f64(s)
    }

    fn healthy(read_at: Duration) -> ServoStatus {
        ServoStatus {
            read_at,
            hardware_error: HardwareErrorStatus(0),
            present_current_ma: 120.0,
            temperature_c: 40.0,
            tension_n: 3.0,
            slack: false,
            expected_taut: true,
            following_error_mm: Some(0.2),
        }
    }

    /// Readings of all three servos at `t`, servo `id` changed by `edit`.
    fn cycle(t: f64, id: u8, edit: impl FnOnce(&mut Option<ServoStatus>)) -> Vec<ServoReading> {
        let mut out: Vec<ServoReading> =
            [1u8, 2, 3].iter().map(|&i| ServoReading { id: i, status: Some(healthy(secs(t))) }).collect();
        edit(&mut out[usize::from(id - 1)].status);
        out
    }

    fn all_healthy(t: f64) -> Vec<ServoReading> {
        cycle(t, 1, |_| {})
    }

    fn with_error(bits: u8) -> impl FnOnce(&mut Option<ServoStatus>) {
        move |s| s.as_mut().unwrap().hardware_error = HardwareErrorStatus(bits)
    }

    fn faults(d: &Decision) -> &[Fault] {
        match &d.action {
            Action::Safe { faults, .. } => faults,
            other => panic!("expected the safe state, got {other:?}"),
        }
    }

    #[test]
    fn healthy_fresh_readings_continue() {
        let mut m = monitor(FaultPolicy::default());
        for k in 0..10 {
            let d = m.check(secs(k as f64 * 0.01), &all_healthy(k as f64 * 0.01)).unwrap();
            assert_eq!(d.action, Action::Continue);
            assert!(
                d.reboot.is_empty() && d.held_at_zero_current.is_empty() && d.notices.is_empty(),
                "{d:?}"
            );
        }
    }

    #[test]
    fn a_servo_that_stops_answering_sends_the_hand_to_the_safe_state_at_once() {
        let mut m = monitor(FaultPolicy::default());
        let d = m.check(secs(0.0), &cycle(0.0, 2, |s| *s = None)).unwrap();
        let f = faults(&d);
        assert_eq!(f, [Fault { id: 2, kind: FaultKind::NoReply { missed_cycles: 1 } }]);
        assert!(matches!(
            d.action,
            Action::Safe { state: SafeState::HoldLowCurrent { current_ma: 20.0 }, .. }
        ));
        // A servo left out of the readings altogether is as silent as one that did not answer.
        let mut m = monitor(FaultPolicy::default());
        let mut two = all_healthy(0.0);
        two.remove(0);
        assert_eq!(faults(&m.check(secs(0.0), &two).unwrap())[0].id, 1);
    }

    #[test]
    fn missed_cycles_within_the_allowance_freeze_then_fault() {
        let policy =
            FaultPolicy { missed_cycles_allowed: 2, safe_state: SafeState::TorqueOff, ..Default::default() };
        let mut m = monitor(policy);
        for k in 1..=2 {
            let d = m.check(secs(0.01 * k as f64), &cycle(0.01 * k as f64, 3, |s| *s = None)).unwrap();
            assert_eq!(d.action, Action::Freeze);
            assert_eq!(d.notices, [Notice::NoReply { id: 3, missed_cycles: k }]);
        }
        // An answer in between resets the count.
        assert_eq!(m.check(secs(0.03), &all_healthy(0.03)).unwrap().action, Action::Continue);
        for k in 4..=5 {
            assert_eq!(
                m.check(secs(0.01 * k as f64), &cycle(0.0, 3, |s| *s = None)).unwrap().action,
                Action::Freeze
            );
        }
        let d = m.check(secs(0.06), &cycle(0.06, 3, |s| *s = None)).unwrap();
        assert!(matches!(&d.action, Action::Safe { state: SafeState::TorqueOff, .. }));
        assert_eq!(faults(&d)[0].kind, FaultKind::NoReply { missed_cycles: 3 });
    }

    #[test]
    fn a_stale_reading_is_never_acted_on() {
        let mut m = monitor(FaultPolicy { missed_cycles_allowed: 1, ..Default::default() });
        // Servo 1 reports an overload, but in a reading 200 ms old: no reboot, no move.
        let stale_overload = |s: &mut Option<ServoStatus>| {
            let st = s.as_mut().unwrap();
            st.read_at = secs(0.8);
            st.hardware_error = HardwareErrorStatus(HardwareErrorStatus::OVERLOAD);
        };
        let d = m.check(secs(1.0), &cycle(1.0, 1, stale_overload)).unwrap();
        assert_eq!(d.action, Action::Freeze);
        assert!(d.reboot.is_empty());
        assert!(matches!(d.notices[..], [Notice::Stale { id: 1, age_s }] if (age_s - 0.2).abs() < 1e-9));
        assert_eq!(m.overload_reboots(1), Some(0));
        let d = m.check(secs(1.01), &cycle(1.01, 1, stale_overload)).unwrap();
        let f = faults(&d);
        assert!(
            matches!(f[0], Fault { id: 1, kind: FaultKind::Stale { missed_cycles: 2, age_s, max_age_s } }
                if (age_s - 0.21).abs() < 1e-9 && max_age_s == 0.05),
            "{f:?}"
        );
        // A reading exactly at the age limit is still fresh.
        let mut m = monitor(FaultPolicy::default());
        let edge = cycle(0.0, 1, |_| {});
        assert_eq!(m.check(secs(0.05), &edge).unwrap().action, Action::Continue);
    }

    #[test]
    fn hardware_errors_no_reboot_cures_go_to_the_safe_state_naming_the_error() {
        for bits in [
            HardwareErrorStatus::INPUT_VOLTAGE,
            HardwareErrorStatus::MOTOR_ENCODER,
            HardwareErrorStatus::ELECTRICAL_SHOCK,
        ] {
            let mut m = monitor(FaultPolicy::default());
            let d =
                m.check(secs(0.0), &cycle(0.0, 2, with_error(bits | HardwareErrorStatus::OVERLOAD))).unwrap();
            let f = faults(&d);
            assert_eq!(f.len(), 1);
            assert_eq!(
                f[0].kind,
                FaultKind::HardwareError(HardwareErrorStatus(bits | HardwareErrorStatus::OVERLOAD))
            );
            assert!(d.reboot.is_empty(), "a fatal error is not rebooted away");
        }
        // The faults' one wording check: the line names the servo and each bit set.
        let shock = Fault { id: 2, kind: FaultKind::HardwareError(HardwareErrorStatus(0x30)) };
        assert_eq!(shock.to_string(), "servo 2: hardware error 0x30: electrical shock error, overload error");
        let odd = Fault { id: 3, kind: FaultKind::HardwareError(HardwareErrorStatus(0x42)) };
        assert_eq!(odd.to_string(), "servo 3: hardware error 0x42: undefined bits 0x42");
    }

    #[test]
    fn overload_is_rebooted_at_most_every_2_s_warned_after_3_and_given_up_after_5() {
        let mut m = monitor(FaultPolicy::default());
        let overload = || with_error(HardwareErrorStatus::OVERLOAD);
        let mut reboots_at = Vec::new();
        let mut warned = Vec::new();
        let mut t = 0.0;
        let outcome = loop {
            let d = m.check(secs(t), &cycle(t, 2, overload())).unwrap();
            if let Action::Safe { faults, .. } = &d.action {
                break (t, faults.clone());
            }
            assert_eq!(d.action, Action::Freeze, "t {t}");
            if !d.reboot.is_empty() {
                assert_eq!(d.reboot, [2]);
                reboots_at.push(t);
            }
            for n in &d.notices {
                if let Notice::RebootWarning { overload_reboots, .. } = n {
                    warned.push(*overload_reboots);
                }
            }
            t += 0.25;
        };
        assert_eq!(reboots_at, [0.0, 2.0, 4.0, 6.0, 8.0], "no reboot sooner than 2 s after the last");
        assert_eq!(warned, [3, 4, 5]);
        assert_eq!(outcome.0, 8.5, "the overload still there once the fifth reboot's grace is over");
        assert_eq!(outcome.1, [Fault { id: 2, kind: FaultKind::RebootBudgetSpent { reboots: 5 } }]);
    }

    #[test]
    fn a_rebooted_servo_may_be_silent_during_the_grace_period_only() {
        let mut m = monitor(FaultPolicy::default());
        let d = m.check(secs(0.0), &cycle(0.0, 1, with_error(HardwareErrorStatus::OVERLOAD))).unwrap();
        assert_eq!(d.reboot, [1]);
        assert_eq!(
            d.notices,
            [Notice::Rebooting { id: 1, reason: RebootReason::Overload, overload_reboots: 1 }]
        );
        let d = m.check(secs(0.2), &cycle(0.2, 1, |s| *s = None)).unwrap();
        assert_eq!(d.action, Action::Freeze);
        assert_eq!(d.notices, [Notice::AwaitingReboot { id: 1 }]);
        // Back, torque not yet restored: slack is expected too.
        let slack = |s: &mut Option<ServoStatus>| s.as_mut().unwrap().slack = true;
        assert_eq!(m.check(secs(0.3), &cycle(0.3, 1, slack)).unwrap().action, Action::Continue);
        assert_eq!(m.check(secs(0.4), &all_healthy(0.4)).unwrap().action, Action::Continue);
        // After the grace period, silence is a fault again.
        let d = m.check(secs(0.6), &cycle(0.6, 1, |s| *s = None)).unwrap();
        assert_eq!(faults(&d)[0].kind, FaultKind::NoReply { missed_cycles: 1 });
    }

    #[test]
    fn an_overheated_spool_is_held_at_zero_current_until_well_below_its_limit() {
        let mut m = monitor(FaultPolicy { missed_cycles_allowed: 1, ..Default::default() });
        let hot = |temp: f64, bits: u8, read_at: f64| {
            move |s: &mut Option<ServoStatus>| {
                let st = s.as_mut().unwrap();
                st.temperature_c = temp;
                st.hardware_error = HardwareErrorStatus(bits);
                st.read_at = secs(read_at);
                st.slack = true; // at zero current the tendon goes slack; not a fault
            }
        };
        let oh = HardwareErrorStatus::OVERHEATING;
        let d = m.check(secs(0.0), &cycle(0.0, 3, hot(72.0, oh, 0.0))).unwrap();
        assert_eq!(d.action, Action::Freeze);
        assert_eq!(d.held_at_zero_current, [3]);
        assert_eq!(d.notices, [Notice::Cooling { id: 3, temperature_c: 72.0, resume_at_c: 60.0 }]);
        assert_eq!(m.is_cooling(3), Some(true));
        // Below the limit but not 10 °C below: still held.
        let d = m.check(secs(10.0), &cycle(10.0, 3, hot(65.0, oh, 10.0))).unwrap();
        assert_eq!((d.action, d.held_at_zero_current), (Action::Freeze, vec![3]));
        // Cool enough, but the reading is stale: nothing is decided from it.
        let d = m.check(secs(20.0), &cycle(20.0, 3, hot(55.0, 0, 19.0))).unwrap();
        assert_eq!((d.action, d.held_at_zero_current.clone()), (Action::Freeze, vec![3]));
        assert!(d.notices.iter().all(|n| !matches!(n, Notice::Cooled { .. })), "{:?}", d.notices);
        // Fresh and cool, error bit still latched: one reboot to clear it, not counted as overload.
        let d = m.check(secs(21.0), &cycle(21.0, 3, hot(59.0, oh, 21.0))).unwrap();
        assert_eq!(d.reboot, [3]);
        assert_eq!(d.held_at_zero_current, [3]);
        assert_eq!(m.overload_reboots(3), Some(0));
        let d = m.check(secs(21.3), &cycle(21.3, 3, hot(58.0, 0, 21.3))).unwrap();
        assert_eq!(d.action, Action::Continue);
        assert!(d.held_at_zero_current.is_empty());
        assert_eq!(d.notices, [Notice::Cooled { id: 3, temperature_c: 58.0 }]);
        assert_eq!(m.is_cooling(3), Some(false));
    }

    #[test]
    fn a_temperature_at_its_limit_without_the_error_bit_cools_and_resumes_without_a_reboot() {
        let mut m = monitor(FaultPolicy { thermal_hold: ThermalHold::Spool, ..Default::default() });
        let temp = |c: f64| move |s: &mut Option<ServoStatus>| s.as_mut().unwrap().temperature_c = c;
        let d = m.check(secs(0.0), &cycle(0.0, 1, temp(70.0))).unwrap();
        assert_eq!(d.action, Action::Continue, "only the spool is held");
        assert_eq!(d.held_at_zero_current, [1]);
        let d = m.check(secs(1.0), &cycle(1.0, 1, temp(60.5))).unwrap();
        assert_eq!(d.held_at_zero_current, [1]);
        let d = m.check(secs(2.0), &cycle(2.0, 1, temp(60.0))).unwrap();
        assert!(d.held_at_zero_current.is_empty() && d.reboot.is_empty(), "{d:?}");
        assert_eq!(d.action, Action::Continue);
    }

    #[test]
    fn tension_current_and_unexpected_slack_faults_carry_their_numbers() {
        let mut m = monitor(FaultPolicy::default());
        let d = m.check(secs(0.0), &cycle(0.0, 1, |s| s.as_mut().unwrap().tension_n = 25.5)).unwrap();
        assert_eq!(
            faults(&d),
            [Fault { id: 1, kind: FaultKind::TensionOverLimit { tension_n: 25.5, max_n: 20.0 } }]
        );

        let mut m = monitor(FaultPolicy::default());
        let d =
            m.check(secs(0.0), &cycle(0.0, 2, |s| s.as_mut().unwrap().present_current_ma = -950.0)).unwrap();
        assert_eq!(
            faults(&d),
            [Fault { id: 2, kind: FaultKind::Overcurrent { present_ma: -950.0, max_ma: 900.0 } }]
        );

        let mut m = monitor(FaultPolicy { slack_cycles_allowed: 1, ..Default::default() });
        let slack = |taut: bool| {
            move |s: &mut Option<ServoStatus>| {
                let st = s.as_mut().unwrap();
                st.slack = true;
                st.expected_taut = taut;
            }
        };
        // Slack where the plan lets it go slack is fine.
        for k in 0..5 {
            assert_eq!(
                m.check(secs(k as f64), &cycle(k as f64, 3, slack(false))).unwrap().action,
                Action::Continue
            );
        }
        let d = m.check(secs(5.0), &cycle(5.0, 3, slack(true))).unwrap();
        assert_eq!((d.action, d.notices), (Action::Continue, vec![Notice::Slack { id: 3, cycles: 1 }]));
        let d = m.check(secs(6.0), &cycle(6.0, 3, slack(true))).unwrap();
        assert_eq!(faults(&d), [Fault { id: 3, kind: FaultKind::UnexpectedSlack { cycles: 2 } }]);
    }

    #[test]
    fn a_spool_that_stays_off_its_goal_goes_safe_after_its_allowance_unless_not_judged() {
        let mut m = monitor(FaultPolicy { following_cycles_allowed: 2, ..Default::default() });
        let off =
            |mm: Option<f64>| move |s: &mut Option<ServoStatus>| s.as_mut().unwrap().following_error_mm = mm;
        // A fast move (not judged) and a lag within the limit are fine, however long.
        for k in 0..5 {
            let mm = if k % 2 == 0 { None } else { Some(1.9) };
            assert_eq!(
                m.check(secs(k as f64), &cycle(k as f64, 2, off(mm))).unwrap().action,
                Action::Continue
            );
        }
        for k in 5..7 {
            assert_eq!(
                m.check(secs(k as f64), &cycle(k as f64, 2, off(Some(4.0)))).unwrap().action,
                Action::Continue
            );
        }
        let d = m.check(secs(7.0), &cycle(7.0, 2, off(Some(4.25)))).unwrap();
        assert_eq!(
            faults(&d),
            [Fault { id: 2, kind: FaultKind::NotFollowing { error_mm: 4.25, limit_mm: 2.0, cycles: 3 } }]
        );
    }

    #[test]
    fn the_safe_state_is_latched_and_lists_every_fault_of_the_cycle() {
        let mut m = monitor(FaultPolicy::default());
        let mut readings = cycle(0.0, 1, |s| *s = None);
        readings[2].status.as_mut().unwrap().tension_n = 30.0;
        let d = m.check(secs(0.0), &readings).unwrap();
        let ids: Vec<u8> = faults(&d).iter().map(|f| f.id).collect();
        assert_eq!(ids, [1, 3]);
        let later = m.check(secs(1.0), &all_healthy(1.0)).unwrap();
        assert_eq!(later.action, d.action, "a good reading does not clear a fault");
    }

    #[test]
    fn readings_for_unknown_or_repeated_servos_are_refused_and_change_nothing() {
        let mut m = monitor(FaultPolicy::default());
        let mut readings = all_healthy(0.0);
        readings[0].status = None;
        readings.push(ServoReading { id: 9, status: None });
        assert!(matches!(m.check(secs(0.0), &readings), Err(ControlError::UnknownServo { id: 9 })));
        let mut twice = all_healthy(0.0);
        twice.push(twice[1]);
        assert!(matches!(m.check(secs(0.0), &twice), Err(ControlError::Duplicate { .. })));
        assert_eq!(m.check(secs(0.0), &all_healthy(0.0)).unwrap().action, Action::Continue);
    }

    #[test]
    fn bad_policies_and_guards_are_refused() {
        let bad = FaultPolicy { reboot_min_interval_s: -1.0, ..Default::default() };
        assert!(matches!(FaultMonitor::new(bad, guards()), Err(ControlError::NotPositive { .. })));
        let mut twice = guards();
        twice[1].id = 1;
        assert!(matches!(
            FaultMonitor::new(FaultPolicy::default(), twice),
            Err(ControlError::Duplicate { .. })
        ));
        let mut nan = guards();
        nan[0].max_tension_n = f64::NAN;
        assert!(FaultMonitor::new(FaultPolicy::default(), nan).is_err());
    }

    #[test]
    fn a_policy_reads_from_ron_strictly_with_defaults_for_what_is_left_out() {
        let p: FaultPolicy = ron::from_str("(safe_state: TorqueOff, missed_cycles_allowed: 1)").unwrap();
        assert_eq!(p.safe_state, SafeState::TorqueOff);
        assert_eq!(p.missed_cycles_allowed, 1);
        assert_eq!(p.reboot_min_interval_s, 2.0);
        let text = "(safe_state: TorqueOff, reboot_interval: 1.0)";
        let err =
            crate::ron_file::parse::<FaultPolicy>(text, crate::ron_file::Optionals::Wrapped).unwrap_err();
        assert_eq!((err.line, err.column), (1, 40), "{err}");
        let p: FaultPolicy = ron::from_str("(safe_state: HoldLowCurrent(current_ma: 35.0))").unwrap();
        assert_eq!(p.safe_state, SafeState::HoldLowCurrent { current_ma: 35.0 });
    }

    #[derive(Debug, Clone)]
    enum Event {
        Healthy,
        Silent,
        Stale,
        Overload,
        Hot,
    }

    fn event() -> impl Strategy<Value = Event> {
        prop_oneof![
            4 => Just(Event::Healthy),
            1 => Just(Event::Silent),
            1 => Just(Event::Stale),
            3 => Just(Event::Overload),
            1 => Just(Event::Hot),
        ]
    }

    proptest! {
        #[test]
        fn under_any_sequence_of_readings_the_policy_keeps_its_promises(
            events in proptest::collection::vec((0u8..3, event()), 1..200),
        ) {
            let policy = FaultPolicy { missed_cycles_allowed: 3, ..Default::default() };
            let mut m = monitor(policy);
            let mut last_reboot: [Option<f64>; 3] = [None; 3];
            let mut overload_reboots = [0u32; 3];
            let mut safe = false;
            for (k, (servo, ev)) in events.iter().enumerate() {
                let t = 10.0 + k as f64 * 0.1;
                let readings = cycle(t, servo + 1, |s| match ev {
                    Event::Healthy => {}
                    Event::Silent => *s = None,
                    Event::Stale => s.as_mut().unwrap().read_at = secs(t - 1.0),
                    Event::Overload => s.as_mut().unwrap().hardware_error = HardwareErrorStatus(HardwareErrorStatus::OVERLOAD),
                    Event::Hot => s.as_mut().unwrap().temperature_c = 80.0,
                });
                let d = m.check(secs(t), &readings).unwrap();
                let all_fresh_and_clean = matches!(ev, Event::Healthy);
                if !all_fresh_and_clean {
                    prop_assert_ne!(&d.action, &Action::Continue, "t {}: {:?}", t, ev);
                }
                if matches!(ev, Event::Stale | Event::Silent) {
                    prop_assert!(d.reboot.is_empty(), "no reboot from a missing or stale reading");
                }
                for id in &d.reboot {
                    let i = usize::from(id - 1);
                    if let Some(at) = last_reboot[i] {
                        prop_assert!(t - at >= 2.0 - 1e-9, "servo {} rebooted at {} and {}", id, at, t);
                    }
                    last_reboot[i] = Some(t);
                    if matches!(ev, Event::Overload) {
                        overload_reboots[i] += 1;
                    }
                }
                prop_assert!(overload_reboots.iter().all(|&n| n <= 5));
                if safe {
                    prop_assert!(matches!(d.action, Action::Safe { .. }), "the safe state is latched");
                }
                safe |= matches!(d.action, Action::Safe { .. });
            }
        }
    }

    #[test]
    fn the_whole_bus_silent_is_told_from_one_servo_silent() {
        let silent = |id| Fault { id, kind: FaultKind::NoReply { missed_cycles: 20 } };
        assert!(every_servo_silent(&[silent(1), silent(2), silent(3)], 3));
        assert!(!every_servo_silent(&[silent(1), silent(3)], 3));
        let slack = Fault { id: 2, kind: FaultKind::UnexpectedSlack { cycles: 30 } };
        assert!(!every_servo_silent(&[silent(1), slack, silent(3)], 3));
        assert!(!every_servo_silent(&[silent(1)], 1), "one servo is one servo");
    }
}
