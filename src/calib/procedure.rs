//! The calibration procedure on a live bus: per tendon, the zero offset and the effective
//! radius of its spool, in current-based position mode (5) at low Goal Current, waiting
//! on the transport's clock. Generic over [`Transport`], so the simulator runs it as a
//! serial port would.
//!
//! 1. Taut search at the reference pose: every spool slack, the spool under test winds in
//!    small goal-position steps until present current shows tension (coarse, then fine
//!    from a little before). Never taut within a bounded travel, or a spool that does not
//!    follow its goal, fails that tendon.
//! 2. Known poses: joints held at their hard stops, where the model gives the path length
//!    exactly. Two per tendon: pulled by the tendon itself (its joints into the stops it
//!    pulls towards; the spool stalls there on current), and held at the opposite stops
//!    by its antagonists at a higher current while the tendon pulls lightly. At each, the
//!    spool position is read at three Goal Currents: with the joints pinned only the
//!    tendon stretches, linearly in tension, so the positions extrapolated to zero
//!    current are where the unstretched tendon sits at that pose. A self-pull whose
//!    travel falls well short of the model's is driven again at a higher current a
//!    bounded number of times ([`RedrivePolicy`]).
//! 3. Least squares ([`fit_spool`]) of the stretch-corrected positions against the model's
//!    length change from the reference pose: radius, winding and the zero offset (the
//!    fitted position at the reference length), with the residual.
//!
//! Each tendon is saved as soon as it is done ([`super::file::upsert_tendon`]), failures
//! too, with their reason, beside the tendon's earlier good measurement when it has one
//! (which stays in use); one tendon failing never stops the others. The backup of the
//! file is the file as it was before the run.
//!
//! Before anything moves the output file is checked (it parses, it is this hand's, its
//! directory takes a file). Before measuring, every spool that holds tension (a run
//! stopped midway, or a move, left a tendon wound in and the finger off its rest pose)
//! pays out string in steps until none pulls, so the hand is back at rest, limp.
//!
//! The run checks the stop flag ([`CalibrateOptions::stop`]) at every step and wait of its
//! drive loops. However it ends (done, a tendon's failure, a stop, the bus lost, a panic)
//! every servo it wrote to goes through [`safe_state::enter`] with torque off, and the
//! read-back is in the result.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, SystemTime};

use super::check::{check_tendon, CheckInput, Checked};
use super::file::{Backup, MeasuredOver, Recorded};
use super::fit::{fit_spool, taut_tick, GuardFailure, Guards, RedriveDecision, RedrivePolicy, TautDetector};
use super::{CalibError, CalibPoint, SaveOptions, ServoInfo, TendonCalib};
use crate::bus::Transport;
use crate::control::bring_up::{bring_up_servo, BringUpStep, ServoBringUp};
use crate::control::fault::SafeState;
use crate::control::interrupt::StopCause;
use crate::control::safe_state::{self, SafeReport, SafeServo};
use crate::dynamixel::control_table::{
    Model, BUS_WATCHDOG, CURRENT_LIMIT, GOAL_CURRENT, GOAL_POSITION, LED, PRESENT_CURRENT, PRESENT_POSITION,
    TORQUE_ENABLE,
};
use crate::dynamixel::{Client, DriverError};
use crate::hand::Hand;
use crate::solve::{self, Equilibrium, Forward, SimultaneousOptions};
use crate::spool::RAD_PER_TICK;

/// Settings of a run.
#[derive(Clone, Debug)]
pub struct CalibrateOptions {
    /// Tendons to calibrate, by name; empty: all of the hand's.
    pub tendons: Vec<String>,
    /// Where to save after each tendon; `None`: keep in memory only.
    pub out: Option<PathBuf>,
    /// How saving treats a corrupt file and the previous version.
    pub save: SaveOptions,
    /// Limits that abort a tendon's measurement (travel, time, current).
    pub guards: Guards,
    /// Goal Current while searching for tautness (mA).
    pub search_current_ma: f64,
    /// Present current that counts as taut in the coarse search (mA).
    pub coarse_threshold_ma: f64,
    /// Present current that counts as taut in the fine search (mA).
    pub fine_threshold_ma: f64,
    /// Goal Currents at which the spool position is read at a pose the tendon holds itself (mA).
    pub self_pull_currents_ma: [f64; 3],
    /// Goal Currents of the tendon while its antagonists hold the opposite stops (mA).
    pub light_pull_currents_ma: [f64; 3],
    /// Goal Current of the antagonists holding the opposite stops (mA).
    pub hold_current_ma: f64,
    /// Time to let the finger settle at each reading.
    pub settle: Duration,
    /// What kind of port the bus is on, recorded with each tendon.
    pub measured_over: MeasuredOver,
    /// Set (by a signal: [`crate::control::interrupt::install`]) to stop the run at its
    /// next step; `None`: it runs to the end.
    pub stop: Option<&'static AtomicBool>,
    /// Quick re-zero: the taut search only, each tendon's radius and model check kept from
    /// the calibration in `out` (which must hold a good one for every tendon of the run)
    /// and its zero offset moved by as much as the taut position has.
    pub quick: bool,
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        CalibrateOptions {
            tendons: Vec::new(),
            out: None,
            save: SaveOptions::default(),
            guards: Guards { time_limit: Duration::from_secs(120), ..Guards::default() },
            search_current_ma: 120.0,
            coarse_threshold_ma: 2.0,
            fine_threshold_ma: 1.0,
            self_pull_currents_ma: [110.0, 145.0, 180.0],
            light_pull_currents_ma: [40.0, 65.0, 90.0],
            hold_current_ma: 330.0,
            settle: Duration::from_millis(500),
            measured_over: MeasuredOver::default(),
            stop: None,
            quick: false,
        }
    }
}

/// Where the run is, for a progress bar.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// Name of the tendon being calibrated.
    pub tendon: String,
    /// Tendon number (0-based) and how many there are.
    pub index: usize,
    /// Number of tendons in the run.
    pub count: usize,
    /// What the run is doing, e.g. `known poses` or `done`.
    pub stage: &'static str,
    /// Fraction of the whole run done, 0..=1.
    pub fraction: f64,
    /// At stage `done`: the tendon's outcome, as saved.
    pub finished: Option<TendonReport>,
}

/// One tendon's outcome, with what the file does not keep.
#[derive(Clone, Debug, PartialEq)]
pub struct TendonReport {
    /// The tendon's calibration, as saved to the file.
    pub calib: TendonCalib,
    /// Where the taut search found tension at the reference pose (ticks).
    pub taut_search_ticks: Option<i32>,
    /// Re-drives of the self-pull.
    pub redrives: u32,
    /// Transport time the tendon took.
    pub elapsed: Duration,
    /// What the file made of it (`None`: no file): a failure beside an earlier good
    /// measurement keeps that one in use.
    pub recorded: Option<Recorded>,
    /// A quick re-zero: how far the zero offset moved (ticks, winding direction positive:
    /// the tendon had gained that much slack).
    pub rezero_shift_ticks: Option<i32>,
}

/// A spool that held tension at the start and paid out string until it did not.
#[derive(Clone, Debug, PartialEq)]
pub struct Released {
    /// Name of the tendon the spool drives.
    pub tendon: String,
    /// String paid out before it went slack, in mm.
    pub paid_out_mm: f64,
    /// Still pulling after paying out all the string the hand model allows it.
    pub still_pulling: bool,
}

/// The outcome of a run (complete, or as far as it got when it stopped).
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationRun {
    /// The tendons done (measured or failed, and saved when there is a file), in order.
    pub tendons: Vec<TendonReport>,
    /// The tendons asked for that the run stopped before.
    pub unfinished: Vec<String>,
    /// Spools that held the hand off its rest pose at the start.
    pub released: Vec<Released>,
    /// Every servo the run wrote to, read back after torque off.
    pub safe: SafeReport,
}

impl CalibrationRun {
    fn new() -> CalibrationRun {
        CalibrationRun {
            tendons: Vec::new(),
            unfinished: Vec::new(),
            released: Vec::new(),
            safe: SafeReport::untouched(SafeState::TorqueOff),
        }
    }

    /// The tendons whose calibration failed in this run.
    pub fn failed(&self) -> impl Iterator<Item = &TendonReport> {
        self.tendons.iter().filter(|t| t.calib.measured().is_none())
    }

    /// The tendons measured by this run.
    pub fn measured(&self) -> impl Iterator<Item = &TendonReport> {
        self.tendons.iter().filter(|t| t.calib.measured().is_some())
    }
}

/// Why a run ended before its last tendon.
#[derive(Debug)]
pub enum RunStop {
    /// The stop flag was set: a signal (or a panic in another thread).
    Interrupted(StopCause),
    /// The bus failed (a port gone, a servo that stopped answering mid-run).
    Bus(Box<CalibError>),
    /// The procedure panicked (a bug); the panic hook has printed it.
    Panicked(String),
}

impl std::fmt::Display for RunStop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunStop::Interrupted(cause) => write!(f, "stopped by {cause}"),
            RunStop::Bus(e) => write!(f, "the bus failed: {e}"),
            RunStop::Panicked(message) => write!(f, "the procedure panicked: {message}"),
        }
    }
}

/// Why a step of one tendon stopped: a guard (recorded as its failure) or the bus.
enum Stop {
    Guard(String),
    Bus(CalibError),
}

impl From<GuardFailure> for Stop {
    fn from(g: GuardFailure) -> Self {
        Stop::Guard(g.to_string())
    }
}

impl From<CalibError> for Stop {
    fn from(e: CalibError) -> Self {
        Stop::Bus(e)
    }
}

/// Control-table addresses and units of one servo.
#[derive(Clone, Copy, Debug)]
struct Servo {
    id: u8,
    info: ServoInfo,
    model: Model,
    ma_per_lsb: f64,
    /// The servo's Current Limit (mA): Goal Current stays below it.
    current_limit_ma: f64,
    torque_constant_nm_per_a: f64,
}

/// A spool's tendon as the procedure needs it.
#[derive(Clone, Debug)]
struct Spool {
    tendon: usize,
    servo: Servo,
    /// +1 when increasing ticks wind the tendon on (hand file's winding).
    direction: f64,
    nominal_radius_mm: f64,
    max_tension_n: f64,
    /// Where the spool was at the start: slack.
    start_ticks: i32,
    /// Taut at the reference pose (from the search), once known.
    taut_ticks: Option<i32>,
    /// The Bus Watchdog the servo had (raw, 20 ms units), put back at the end.
    watchdog_raw: i8,
    /// Why the servo is not used: it did not answer, or refused to be driven.
    silent: Option<String>,
}

impl Spool {
    fn caps(&self) -> SpoolCaps {
        SpoolCaps {
            current_limit_ma: self.servo.current_limit_ma,
            max_tension_n: self.max_tension_n,
            radius_mm: self.nominal_radius_mm,
            torque_constant_nm_per_a: self.servo.torque_constant_nm_per_a,
        }
    }
}

/// What turns a spool's Goal Current into tendon tension, and caps it.
#[derive(Clone, Copy, Debug)]
struct SpoolCaps {
    current_limit_ma: f64,
    max_tension_n: f64,
    radius_mm: f64,
    torque_constant_nm_per_a: f64,
}

impl SpoolCaps {
    /// Goal Current capped below the Current Limit and below the tendon's tension limit.
    fn safe_current_ma(&self, ma: f64) -> f64 {
        let by_tension = self.max_tension_n * self.radius_mm * 1e-3 / self.torque_constant_nm_per_a * 1000.0;
        ma.min(0.9 * self.current_limit_ma).min(0.9 * by_tension).max(0.0)
    }

    /// Tension (N) at Goal Current `ma`, capped as sent.
    fn tension_n(&self, ma: f64) -> f64 {
        self.safe_current_ma(ma) * 1e-3 * self.torque_constant_nm_per_a / (self.radius_mm * 1e-3)
    }
}

fn bus_err(id: u8, action: &'static str) -> impl FnOnce(DriverError) -> CalibError {
    move |source| crate::config::ServoBusError { id, action, source }.into()
}

/// Tries a bus exchange again after a lost, damaged or stale reply (a late reply to an
/// earlier request can sit in the input): waits for stragglers, drops them, retries.
fn with_retries<T: Transport, R>(
    client: &mut Client<T>,
    mut exchange: impl FnMut(&mut Client<T>) -> Result<R, DriverError>,
) -> Result<R, DriverError> {
    let mut attempt = 0;
    loop {
        match exchange(client) {
            Err(e)
                if attempt < BUS_RETRIES
                    && (e.is_transient() || matches!(e, DriverError::BadReply { .. })) =>
            {
                attempt += 1;
                client.transport_mut().sleep(Duration::from_millis(5));
                let _ = client.transport_mut().discard_input();
            }
            other => return other,
        }
    }
}

/// Retries of one exchange before the run gives up.
const BUS_RETRIES: u32 = 3;

struct Rig<'a, T: Transport> {
    client: &'a mut Client<T>,
    hand: &'a Hand,
    spools: Vec<Spool>,
    options: &'a CalibrateOptions,
}

impl<T: Transport> Rig<'_, T> {
    fn now(&self) -> Duration {
        self.client.transport().now().0
    }

    /// [`CalibError::Interrupted`] once the stop flag is set.
    fn check_stop(&self) -> Result<(), CalibError> {
        match self.options.stop {
            Some(flag) if flag.load(Ordering::SeqCst) => Err(CalibError::Interrupted),
            _ => Ok(()),
        }
    }

    /// Waits on the transport's clock, talking to every spool servo at least every
    /// [`KEEP_ALIVE`] so that a Bus Watchdog set by the configuration does not trip, and
    /// looking at the stop flag as often.
    fn sleep(&mut self, d: Duration) -> Result<(), CalibError> {
        let mut left = d;
        while !left.is_zero() {
            self.check_stop()?;
            let chunk = left.min(KEEP_ALIVE);
            self.client.transport_mut().sleep(chunk);
            left -= chunk;
            if !left.is_zero() || d >= KEEP_ALIVE {
                // A Sync Write (LED off) feeds every watchdog and asks no reply, so nothing
                // late can be mistaken for the answer to what comes next.
                let items: Vec<(u8, u8)> =
                    self.spools.iter().filter(|s| s.silent.is_none()).map(|s| (s.servo.id, 0)).collect();
                let _ = self.client.sync_write_reg(LED, &items);
            }
        }
        self.check_stop()
    }

    fn safe_current_ma(&self, s: usize, ma: f64) -> f64 {
        self.spools[s].caps().safe_current_ma(ma)
    }

    fn set_current(&mut self, s: usize, ma: f64) -> Result<(), CalibError> {
        let ma = self.safe_current_ma(s, ma);
        let sv = self.spools[s].servo;
        let raw = (ma / sv.ma_per_lsb).round().clamp(0.0, f64::from(i16::MAX)) as i16;
        with_retries(self.client, |c| c.write(sv.id, GOAL_CURRENT, raw))
            .map_err(bus_err(sv.id, "writing Goal Current"))?;
        Ok(())
    }

    fn set_goal(&mut self, s: usize, ticks: i32) -> Result<(), CalibError> {
        self.check_stop()?;
        let sv = self.spools[s].servo;
        with_retries(self.client, |c| c.write(sv.id, GOAL_POSITION, ticks))
            .map_err(bus_err(sv.id, "writing Goal Position"))?;
        Ok(())
    }

    fn position(&mut self, s: usize) -> Result<i32, CalibError> {
        let sv = self.spools[s].servo;
        Ok(with_retries(self.client, |c| c.read(sv.id, PRESENT_POSITION))
            .map_err(bus_err(sv.id, "reading Present Position"))?
            .value)
    }

    /// Present current as tension sees it: positive when the tendon pulls.
    fn pull_current_ma(&mut self, s: usize) -> Result<f64, CalibError> {
        let sv = self.spools[s].servo;
        let raw = with_retries(self.client, |c| c.read(sv.id, PRESENT_CURRENT))
            .map_err(bus_err(sv.id, "reading Present Current"))?
            .value;
        Ok(f64::from(raw) * sv.ma_per_lsb * self.spools[s].direction)
    }

    /// Present pull current averaged over a few readings (mA).
    fn mean_pull_ma(&mut self, s: usize) -> Result<f64, CalibError> {
        let mut sum = 0.0;
        for _ in 0..4 {
            sum += self.pull_current_ma(s)?;
            self.sleep(Duration::from_millis(5))?;
        }
        Ok(sum / 4.0)
    }

    /// Current-based position control at the search current, holding where it is: the
    /// servo bring-up ([`bring_up_servo`]), retried whole after a lost reply.
    fn prepare(&mut self, s: usize) -> Result<i32, CalibError> {
        let sv = self.spools[s].servo;
        let id = sv.id;
        // A configured Bus Watchdog stays on, widened to a second for the run: a loaded
        // host may pause longer than 100 ms, and a tripped servo refuses every goal.
        let watchdog = self.client.read(id, BUS_WATCHDOG).map_err(bus_err(id, "reading Bus Watchdog"))?.value;
        self.spools[s].watchdog_raw = watchdog;
        let ma = self.safe_current_ma(s, self.options.search_current_ma);
        let here = self.position(s)?;
        self.check_stop()?;
        let to = ServoBringUp {
            id,
            goal_ticks: here,
            goal_current_raw: (ma / sv.ma_per_lsb).round() as i16,
            watchdog_raw: if watchdog != 0 { CALIBRATION_WATCHDOG_RAW } else { 0 },
        };
        let mut failed = BringUpStep::TorqueOff;
        with_retries(self.client, |c| {
            bring_up_servo(c, &to).map_err(|f| {
                failed = f.step;
                f.source
            })
        })
        .map_err(bus_err(id, failed.what()))?;
        Ok(here)
    }

    fn ticks_for_mm(&self, s: usize, mm: f64) -> f64 {
        mm / (self.spools[s].nominal_radius_mm * RAD_PER_TICK)
    }

    /// Winds spool `s` from where it is in steps of `step` ticks until the detector fires;
    /// returns the position where tension began. `budget` ticks of travel at most. With
    /// `refine_steps`, up to that many steps more are wound and the position is where the
    /// current's rise extrapolates back to the slack level ([`taut_tick`]): the joints at
    /// rest give under the pull, so the threshold is crossed only after the finger has
    /// moved (tenths of a millimetre of string past the point where the tendon got taut).
    #[allow(clippy::too_many_arguments)]
    fn wind_until_taut(
        &mut self,
        s: usize,
        step: i32,
        dwell: Duration,
        threshold_ma: f64,
        budget: i64,
        started: Duration,
        refine_steps: usize,
    ) -> Result<i32, Stop> {
        let dir = self.spools[s].direction as i32;
        let start = self.position(s)?;
        let mut goal = start;
        let mut detector = TautDetector::new(threshold_ma, 2);
        let mut positions = Vec::new();
        let mut currents = Vec::new();
        let mut moved_checked = false;
        loop {
            goal += dir * step;
            self.set_goal(s, goal)?;
            self.sleep(dwell)?;
            let here = self.position(s)?;
            let current = self.pull_current_ma(s)?;
            positions.push(here);
            currents.push(current.max(0.0));
            // Only a pull counts: braking after a step reads the other way.
            if let Some(onset) = detector.push(current.max(0.0)) {
                // Barely taut, a spool still follows its goal; one that lags by a step is
                // jammed, and its current is the position loop pushing, not tension.
                if (i64::from(goal) - i64::from(here)).abs() > i64::from(step / 2) {
                    self.options.guards.check_spool_moved(i64::from(goal) - i64::from(start), start, here)?;
                }
                // Present Current counts in whole units: wind on until the rise spans
                // several of them, so that the line through it is not one step of the staircase.
                for _ in 0..refine_steps {
                    if currents.iter().rev().take(3).filter(|&&c| c >= REFINE_RISE * threshold_ma).count()
                        == 3
                    {
                        break;
                    }
                    goal += dir * step;
                    self.set_goal(s, goal)?;
                    self.sleep(dwell)?;
                    positions.push(self.position(s)?);
                    currents.push(self.pull_current_ma(s)?.max(0.0));
                }
                let refined = (refine_steps > 0)
                    .then(|| taut_tick(&positions, &currents, onset))
                    .flatten()
                    .filter(|t| t.is_finite());
                return Ok(refined.map_or(positions[onset.first_index], |t| t.round() as i32));
            }
            let commanded = i64::from(goal) - i64::from(start);
            if !moved_checked && commanded.abs() >= 10 * self.options.guards.min_motion_ticks {
                self.options.guards.check_spool_moved(commanded, start, here)?;
                moved_checked = true;
            }
            self.options.guards.check_taut_search(i64::from(here) - i64::from(start), false)?;
            if commanded.abs() > budget + 8 * i64::from(step) {
                return Err(
                    GuardFailure::NeverTaut { travel_ticks: commanded.abs(), limit_ticks: budget }.into()
                );
            }
            self.options.guards.check_time(self.now().saturating_sub(started))?;
        }
    }

    /// Moves spool `s` to `ticks` at the search current and waits for it.
    fn move_to(&mut self, s: usize, ticks: i32) -> Result<(), CalibError> {
        self.set_current(s, self.options.search_current_ma)?;
        self.set_goal(s, ticks)
    }

    fn pulls(&self) -> Pulls {
        let caps: Vec<SpoolCaps> = self.spools.iter().map(Spool::caps).collect();
        Pulls::new(self.options, &caps)
    }

    /// Tendons `holding` pull at the hold current, their goals far enough past taut at the
    /// pose (path lengths `at_pose`) that their spools stall on current.
    fn hold(&mut self, holding: &[usize], at_pose: &[f64], reference: &[f64]) -> Result<(), CalibError> {
        for &t in holding {
            // Spools are in hand order: spool `t` winds tendon `t`.
            let sp = &self.spools[t];
            let base = sp.taut_ticks.unwrap_or(sp.start_ticks);
            let goal_mm = reference[t] - at_pose[t] + 15.0;
            let goal = (f64::from(base) + sp.direction * self.ticks_for_mm(t, goal_mm)).round() as i32;
            self.set_current(t, self.options.hold_current_ma)?;
            self.set_goal(t, goal)?;
        }
        Ok(())
    }

    /// Tendons `holding` back to slack at either pose.
    fn release(
        &mut self,
        holding: &[usize],
        at_held: &[f64],
        at_self: &[f64],
        reference: &[f64],
    ) -> Result<(), CalibError> {
        for &t in holding {
            let ticks = slack_ticks(self, t, at_held[t].max(at_self[t]), reference[t]);
            self.move_to(t, ticks)?;
        }
        Ok(())
    }

    /// Spool position at each of `currents` with the goal `beyond` ticks past `taut_guess`
    /// (so the spool stalls on tension): (current read, position) pairs.
    fn readings(&mut self, s: usize, currents: &[f64], goal: i32) -> Result<Vec<(f64, f64)>, CalibError> {
        let mut out = Vec::with_capacity(currents.len());
        // The finger first travels into the pose (its joints are damped): wait that out.
        if let Some(&first) = currents.first() {
            self.set_current(s, first)?;
            self.set_goal(s, goal)?;
            self.sleep(4 * self.options.settle)?;
        }
        for &ma in currents {
            self.set_current(s, ma)?;
            self.set_goal(s, goal)?;
            self.sleep(self.options.settle)?;
            let (mut p, mut c) = (0.0, 0.0);
            for _ in 0..4 {
                p += f64::from(self.position(s)?);
                c += self.pull_current_ma(s)?;
                self.sleep(Duration::from_millis(5))?;
            }
            out.push((c / 4.0, p / 4.0));
        }
        Ok(out)
    }
}

/// The two known poses of a tendon and the tendons that hold them.
#[derive(Clone, Debug)]
struct KnownPoses {
    /// The tendon pulling its joints into their stops.
    self_pull_rad: Vec<f64>,
    /// Tendons pinning, during the self-pull, joints the tendon is too weak to drive onto
    /// a stop itself (a thumb abductor's millimetre of arm at the MCP).
    helpers: Vec<usize>,
    /// The antagonists holding them at the opposite stops.
    held_rad: Vec<f64>,
    antagonists: Vec<usize>,
}

/// Tensions (N) the run's Goal Currents give each tendon: the statics of the known poses
/// are solved at the pulls the procedure really makes, not at an idealised strong one.
#[derive(Clone, Debug)]
struct Pulls {
    /// Antagonists and helpers holding a pose.
    hold_n: Vec<f64>,
    /// The tendon under test pulling lightly against its antagonists: its least and most.
    light_least_n: Vec<f64>,
    light_n: Vec<f64>,
    /// The tendon under test pulling into its stops: at its first readings' least current,
    /// at the least of the highest readings re-drives reach (with a margin for what the
    /// model leaves out: friction, a stiffer joint), and at the most it may pull.
    self_first_n: Vec<f64>,
    self_redriven_n: Vec<f64>,
    self_most_n: Vec<f64>,
    /// The Goal Currents (mA) behind `self_first_n` and `self_most_n`, for the reasons given.
    self_first_ma: Vec<f64>,
    self_most_ma: Vec<f64>,
}

impl Pulls {
    fn new(options: &CalibrateOptions, caps: &[SpoolCaps]) -> Pulls {
        let each = |ma: &dyn Fn(&SpoolCaps) -> f64| caps.iter().map(|c| c.tension_n(ma(c))).collect();
        let currents = options.self_pull_currents_ma;
        let least = currents.iter().copied().fold(f64::INFINITY, f64::min);
        let light = options.light_pull_currents_ma.iter().copied().fold(0.0, f64::max);
        let light_least = options.light_pull_currents_ma.iter().copied().fold(f64::INFINITY, f64::min);
        let policy = RedrivePolicy::with_max_current(f64::INFINITY);
        let redriven = |c: &SpoolCaps| {
            let top = c.safe_current_ma(f64::INFINITY);
            // The highest readings whose currents still span enough to tell stretch from travel.
            let first = (least + f64::from(policy.max_redrives) * policy.current_step_ma)
                .min(top - MIN_CURRENT_SPAN_MA)
                .max(least);
            REDRIVE_MARGIN * first
        };
        Pulls {
            hold_n: each(&|_| options.hold_current_ma),
            light_least_n: each(&|_| light_least),
            light_n: each(&|_| light),
            self_first_n: each(&|_| least),
            self_redriven_n: each(&redriven),
            self_most_n: each(&|_| f64::INFINITY),
            self_first_ma: caps.iter().map(|c| c.safe_current_ma(least)).collect(),
            self_most_ma: caps.iter().map(|c| c.safe_current_ma(f64::INFINITY)).collect(),
        }
    }
}

/// Share of the re-driven current the model may count on to reach the stops.
const REDRIVE_MARGIN: f64 = 0.8;

/// Longest silence towards a servo while waiting (the shipped Bus Watchdog is 100 ms).
const KEEP_ALIVE: Duration = Duration::from_millis(40);

/// Bus Watchdog during a run (raw, 20 ms units): 1 s.
const CALIBRATION_WATCHDOG_RAW: i8 = 50;

/// Moment arms below this (mm) do not count as spanning a joint.
const MIN_ARM_MM: f64 = 0.5;

/// The tendon's known poses, from the hand model at the run's pulls; `Err` says why there
/// are none.
fn known_poses(
    hand: &Hand,
    tendon: usize,
    usable: &dyn Fn(usize) -> bool,
    pulls: &Pulls,
) -> Result<KnownPoses, String> {
    let rest = hand.rest_pose();
    let mut fwd = Forward::new(hand);
    solve::forward(hand, &rest, &mut fwd).map_err(|e| e.to_string())?;
    let nj = hand.joint_count();
    let spanned: Vec<usize> =
        (0..nj).filter(|&j| fwd.moment_arms.get(tendon, j).abs() > MIN_ARM_MM).collect();
    if spanned.is_empty() {
        return Err("the tendon spans no joint at the rest pose".into());
    }
    let opposing = |o: usize| {
        o != tendon
            && spanned.iter().any(|&j| {
                let (a, b) = (fwd.moment_arms.get(tendon, j), fwd.moment_arms.get(o, j));
                b.abs() > MIN_ARM_MM && a * b < 0.0
            })
    };
    let unusable: Vec<String> = (0..hand.tendon_count())
        .filter(|&o| opposing(o) && !usable(o))
        .map(|o| hand.tendons[o].name.clone())
        .collect();
    let antagonists: Vec<usize> = (0..hand.tendon_count()).filter(|&o| opposing(o) && usable(o)).collect();
    let pose_under = |pulling: &[(usize, f64)]| -> Vec<f64> {
        let mut tensions = vec![0.0; hand.tendon_count()];
        for &(t, n) in pulling {
            tensions[t] = n;
        }
        let mut eq = Equilibrium::new(hand);
        let options = SimultaneousOptions { max_iterations: 400, ..SimultaneousOptions::default() };
        // A solve stopping short still leaves the pose it reached; the stop check decides.
        let _ = solve::solve_tensions(hand, &tensions, &options, &mut eq);
        eq.joints_rad
    };
    let at_stops = |q: &[f64]| -> Vec<String> {
        spanned
            .iter()
            .filter(|&&g| {
                let Some(chain) = hand
                    .chains
                    .iter()
                    .find(|c| (c.first_joint..c.first_joint + c.model.joint_count).contains(&g))
                else {
                    return true;
                };
                let local = &q[chain.first_joint..chain.first_joint + chain.model.joint_count];
                let on_stop = |j: usize| {
                    let (lo, hi) = chain.model.bounds(j, local);
                    (local[j] - lo).abs() <= 1e-3 || (local[j] - hi).abs() <= 1e-3
                };
                let j = g - chain.first_joint;
                // A coupled pair is one degree of freedom: it is on a stop when either joint
                // is (the thumb's MCP extension ends where its IP follower meets its own stop).
                let partner = chain.model.coupling.and_then(|c| {
                    if c.leader == j {
                        Some(c.follower)
                    } else if c.follower == j {
                        Some(c.leader)
                    } else {
                        None
                    }
                });
                !on_stop(j) && !partner.is_some_and(on_stop)
            })
            .map(|&g| hand.joints[g].name.clone())
            .collect()
    };
    let missing = if unusable.is_empty() {
        String::new()
    } else {
        format!(" ({} not found taut at the reference pose)", unusable.join(", "))
    };
    if antagonists.is_empty() {
        return Err(format!("no antagonist to hold its joints at the opposite stops{missing}"));
    }
    // Held at the least and the most of the tendon's light pull: the readings span both.
    let mut held_rad = Vec::new();
    for light_n in [pulls.light_n[tendon], pulls.light_least_n[tendon]] {
        let mut holding: Vec<(usize, f64)> = antagonists.iter().map(|&a| (a, pulls.hold_n[a])).collect();
        holding.push((tendon, light_n));
        held_rad = pose_under(&holding);
        let free = at_stops(&held_rad);
        if !free.is_empty() {
            return Err(format!(
                "its antagonists at {:.0} N leave {} off their stops{missing}: no known pose",
                antagonists.iter().map(|&a| pulls.hold_n[a]).fold(f64::INFINITY, f64::min),
                free.join(", ")
            ));
        }
    }
    let length = |q: &[f64]| -> Result<f64, String> {
        let mut l = vec![0.0; hand.tendon_count()];
        solve::tendon_lengths(hand, q, &mut l).map_err(|e| e.to_string())?;
        Ok(l[tendon])
    };
    let held_mm = length(&held_rad)?;
    // Pulled into its stops at `own` and at the most it pulls, with `helpers` holding;
    // `Err`: the joints left off their stops.
    let self_pull = |helpers: &[usize], own_n: f64| -> Result<Vec<f64>, Vec<String>> {
        let mut pose = Vec::new();
        for own in [pulls.self_most_n[tendon], own_n] {
            let mut pulling: Vec<(usize, f64)> = helpers.iter().map(|&h| (h, pulls.hold_n[h])).collect();
            pulling.push((tendon, own));
            pose = pose_under(&pulling);
            let free = at_stops(&pose);
            if !free.is_empty() {
                return Err(free);
            }
        }
        Ok(pose)
    };
    // Alone at the first readings' current; alone once re-drives have raised it; with
    // another tendon holding what this one cannot (the helper leaving the longest travel
    // between the poses: one pinning the tendon's own joint would leave none).
    let mut alone_free = Vec::new();
    for (k, own_n) in [pulls.self_first_n[tendon], pulls.self_redriven_n[tendon]].into_iter().enumerate() {
        match self_pull(&[], own_n) {
            Ok(self_pull_rad) => {
                return Ok(KnownPoses { self_pull_rad, helpers: Vec::new(), held_rad, antagonists });
            }
            Err(free) if k == 0 => alone_free = free,
            Err(_) => {}
        }
    }
    for own_n in [pulls.self_first_n[tendon], pulls.self_redriven_n[tendon]] {
        let mut best: Option<(f64, usize, Vec<f64>)> = None;
        for h in (0..hand.tendon_count()).filter(|&h| h != tendon && usable(h)) {
            let Ok(pose) = self_pull(&[h], own_n) else { continue };
            let travel_mm = held_mm - length(&pose)?;
            if travel_mm > MIN_HELPED_TRAVEL_MM && best.as_ref().map_or(true, |b| travel_mm > b.0) {
                best = Some((travel_mm, h, pose));
            }
        }
        if let Some((_, h, self_pull_rad)) = best {
            return Ok(KnownPoses { self_pull_rad, helpers: vec![h], held_rad, antagonists });
        }
    }
    Err(format!(
        "pulling it alone at {:.0} to {:.0} mA ({:.0} to {:.0} N) leaves {} off their stops, and no other tendon holds them there{missing}: no known pose",
        pulls.self_first_ma[tendon],
        pulls.self_most_ma[tendon],
        pulls.self_first_n[tendon],
        pulls.self_most_n[tendon],
        alone_free.join(", ")
    ))
}

/// Least travel (mm) between the poses for a self-pull held by a helper to be of use.
const MIN_HELPED_TRAVEL_MM: f64 = 3.0;

/// Calibrates the tendons of `hand` on the bus. What concerns one tendon is its failure in
/// the run (and in the file); what ends the run early (a stop, the bus, a panic) is
/// [`CalibError::Stopped`] with the run as far as it got. Every servo the run wrote to is
/// then put torque off and read back (`run.safe`). Errors before anything was written to a
/// servo (an unknown tendon, an output file that cannot take the result, no servo
/// answering) are plain errors.
pub fn calibrate<T: Transport>(
    client: &mut Client<T>,
    hand: &Hand,
    options: &CalibrateOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<CalibrationRun, CalibError> {
    let selected = selected_tendons(hand, options)?;
    let existing = match &options.out {
        Some(path) => super::file::check_target(path, &hand.name, options.save)?,
        None => None,
    };
    let kept =
        if options.quick { quick_bases(hand, &selected, options, existing.as_ref())? } else { Vec::new() };
    let mut session = Session { servos: Vec::new(), watchdogs: Vec::new(), run: CalibrationRun::new() };
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        measure(client, hand, options, &selected, &kept, progress, &mut session)
    }));
    let stop = match outcome {
        Ok(Ok(())) => None,
        Ok(Err(CalibError::Interrupted)) => Some(RunStop::Interrupted(
            crate::control::interrupt::requested().unwrap_or(StopCause::Signal(libc::SIGINT)),
        )),
        Ok(Err(e)) => Some(RunStop::Bus(Box::new(e))),
        Err(payload) if session.servos.is_empty() => std::panic::resume_unwind(payload),
        Err(payload) => Some(RunStop::Panicked(
            payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into()),
        )),
    };
    let Session { servos, watchdogs, mut run } = session;
    if servos.is_empty() {
        // Nothing was written to a servo: nothing to make safe.
        return match stop {
            None => Ok(run),
            Some(RunStop::Bus(e)) => Err(*e),
            Some(RunStop::Interrupted(_)) | Some(RunStop::Panicked(_)) => Err(CalibError::Interrupted),
        };
    }
    run.safe = safe_state::enter(client, &servos, SafeState::TorqueOff);
    // Each servo's own Bus Watchdog back (the safe state cleared it); with torque off it
    // stops nothing, and a servo that does not take it is already in the report.
    for (id, raw) in watchdogs {
        let _ = client.write(id, BUS_WATCHDOG, raw);
    }
    run.unfinished = selected
        .iter()
        .map(|&s| hand.tendons[s].name.clone())
        .filter(|name| !run.tendons.iter().any(|t| &t.calib.tendon == name))
        .collect();
    match stop {
        None => Ok(run),
        Some(stop) => Err(CalibError::Stopped { stop, run: Box::new(run) }),
    }
}

/// For a quick re-zero, the good calibration of each selected tendon that it keeps (in
/// `selected` order): refused, before anything moves, without a file, or for a tendon
/// whose calibration is not good, is of another servo, or predates the stored taut
/// position.
fn quick_bases(
    hand: &Hand,
    selected: &[usize],
    options: &CalibrateOptions,
    existing: Option<&super::CalibFile>,
) -> Result<Vec<TendonCalib>, CalibError> {
    let path = options.out.clone().unwrap_or_default();
    let refuse = |tendon: &str, reason: &str| CalibError::NoCalibrationToKeep {
        path: path.clone(),
        tendon: tendon.to_owned(),
        reason: reason.to_owned(),
    };
    let Some(file) = existing else {
        let name = selected.first().map_or("", |&s| hand.tendons[s].name.as_str());
        return Err(refuse(name, "there is no calibration file"));
    };
    selected
        .iter()
        .map(|&s| {
            let t = &hand.tendons[s];
            let Some(c) = file.tendon(&t.name) else { return Err(refuse(&t.name, "not calibrated")) };
            if c.measured().is_none() {
                return Err(refuse(&t.name, "its calibration failed"));
            }
            if c.servo_id != t.spool.servo_id {
                return Err(refuse(&t.name, "calibrated on another servo"));
            }
            if c.measured_over != options.measured_over {
                return Err(refuse(&t.name, "measured over another kind of port"));
            }
            if c.model_check.is_none() {
                return Err(refuse(&t.name, "its calibration predates the stored taut position"));
            }
            Ok(c.clone())
        })
        .collect()
}

/// `kept` with its zero offset (and points) moved by as much as the taut position at the
/// reference pose moved since: `taut` from this run's search (`None`: failed, and `kept`
/// is not touched). The shift is measured in the servo's present frame of turns on both
/// sides (the zero is the new taut position plus the calibration's own offset from it), so
/// a power cycle between the runs does not matter.
fn rezeroed(
    kept: &TendonCalib,
    taut: Option<i32>,
    info: ServoInfo,
    now: SystemTime,
) -> (TendonCalib, Option<i32>) {
    let (Some(taut), Some(check), Some(zero)) = (taut, kept.model_check.as_ref(), kept.zero_offset_ticks)
    else {
        let reason = "taut search failed: the earlier calibration is kept";
        return (TendonCalib::failed(&kept.tendon, info, reason, Vec::new()), None);
    };
    let new_zero = taut + (zero - check.taut_ticks);
    let shift = new_zero - zero;
    let mut calib = kept.clone();
    calib.zero_offset_ticks = Some(new_zero);
    for p in &mut calib.points {
        p.ticks += shift;
    }
    if let Some(c) = calib.model_check.as_mut() {
        c.taut_ticks = taut;
    }
    calib.firmware_version = info.firmware_version;
    calib.last_failure = None;
    calib.rezeroed_at = Some(super::file::iso8601_utc(now));
    let direction = kept.direction.map_or(1, |d| d.sign() as i32);
    (calib, Some(shift * direction))
}

/// What the safe state at the end of a run needs, kept outside the procedure so that a
/// panic in it leaves it behind.
struct Session {
    /// Every servo written to, from its first write.
    servos: Vec<SafeServo>,
    /// (ID, address, raw) of each servo's own Bus Watchdog, put back at the end.
    watchdogs: Vec<(u8, i8)>,
    run: CalibrationRun,
}

/// The tendons `options` names (all when none), as hand indices.
fn selected_tendons(hand: &Hand, options: &CalibrateOptions) -> Result<Vec<usize>, CalibError> {
    if options.tendons.is_empty() {
        return Ok((0..hand.tendon_count()).collect());
    }
    options
        .tendons
        .iter()
        .map(|name| {
            hand.tendon_index(name).ok_or_else(|| CalibError::UnknownTendon {
                hand: hand.name.clone(),
                tendon: name.clone(),
                known: hand.tendons.iter().map(|t| t.name.clone()).collect::<Vec<_>>().join(", "),
            })
        })
        .collect()
}

/// The run itself: the servos found, the hand released to its rest pose, the two phases,
/// each tendon saved as it is done, every spool left slack near the reference pose.
#[allow(clippy::too_many_arguments)]
fn measure<T: Transport>(
    client: &mut Client<T>,
    hand: &Hand,
    options: &CalibrateOptions,
    selected: &[usize],
    kept: &[TendonCalib],
    progress: &mut dyn FnMut(&Progress),
    session: &mut Session,
) -> Result<(), CalibError> {
    let mut spools = Vec::with_capacity(hand.tendon_count());
    let mut silent: Vec<(usize, String)> = Vec::new();
    for (i, t) in hand.tendons.iter().enumerate() {
        let id = t.spool.servo_id;
        let ping = match client.ping(id) {
            Ok(p) => p,
            // A silent servo fails its tendon (and those it holds), not the run.
            Err(e @ DriverError::NoReply { .. }) => {
                silent.push((i, e.to_string()));
                continue;
            }
            Err(e) => return Err(bus_err(id, "pinging")(e)),
        };
        let model_number = ping.model_number.unwrap_or(0);
        let model = Model::from_number(model_number).ok_or(CalibError::UnknownModel { id, model_number })?;
        let ma_per_lsb = model.current_a_per_lsb() * 1000.0;
        let limit_raw = client.read(id, CURRENT_LIMIT).map_err(bus_err(id, "reading Current Limit"))?.value;
        let servo = Servo {
            id,
            info: ServoInfo {
                servo_id: id,
                model_number,
                firmware_version: ping.firmware_version.unwrap_or(0),
            },
            model,
            ma_per_lsb,
            current_limit_ma: f64::from(limit_raw) * ma_per_lsb,
            torque_constant_nm_per_a: model.motor().torque_constant_nm_per_a(),
        };
        let direction = t.spool.winding.sign();
        spools.push(Spool {
            tendon: i,
            servo,
            direction,
            nominal_radius_mm: t.spool.radius_mm,
            max_tension_n: t.max_tension_n,
            start_ticks: 0,
            taut_ticks: None,
            watchdog_raw: 0,
            silent: None,
        });
    }
    // Silent servos keep their place (spool index = tendon index) and are never addressed.
    let Some(template) = spools.first().cloned() else {
        let (i, reason) = &silent[0];
        return Err(CalibError::NoServo {
            hand: hand.name.clone(),
            first: hand.tendons[*i].spool.servo_id,
            reason: reason.clone(),
        });
    };
    for (i, reason) in silent {
        let t = &hand.tendons[i];
        let mut spool = template.clone();
        spool.tendon = i;
        spool.servo.id = t.spool.servo_id;
        spool.servo.info = ServoInfo { servo_id: t.spool.servo_id, model_number: 0, firmware_version: 0 };
        spool.direction = t.spool.winding.sign();
        spool.nominal_radius_mm = t.spool.radius_mm;
        spool.max_tension_n = t.max_tension_n;
        spool.silent = Some(reason);
        spools.insert(i, spool);
    }
    let mut rig = Rig { client, hand, spools, options };
    for s in 0..rig.spools.len() {
        if rig.spools[s].silent.is_none() {
            let sv = rig.spools[s].servo;
            session.servos.push(SafeServo {
                id: sv.id,
                model: sv.model,
                current_limit_ma: sv.current_limit_ma,
                hold_ticks: None,
                hold_ma: None,
                indirect: None,
            });
            let prepared = rig.prepare(s);
            let raw = rig.spools[s].watchdog_raw;
            if (1..=127).contains(&raw) {
                session.watchdogs.push((sv.id, raw));
            }
            match prepared {
                Ok(ticks) => rig.spools[s].start_ticks = ticks,
                // A servo that refuses (a latched hardware error keeps torque off) is left
                // alone like a silent one.
                Err(e) => {
                    let _ = rig.client.write(sv.id, TORQUE_ENABLE, 0);
                    rig.spools[s].silent = Some(format!("it cannot be driven: {e}"));
                }
            }
        }
    }
    let count = selected.len();
    if let Some(&first) = selected.first() {
        progress(&Progress {
            tendon: hand.tendons[first].name.clone(),
            index: 0,
            count,
            stage: "paying out string that holds the hand off its rest pose",
            fraction: 0.0,
            finished: None,
        });
    }
    session.run.released = release_to_rest(&mut rig)?;
    let mut reports: Vec<Option<TendonReport>> = vec![None; count];
    let mut elapsed = vec![Duration::ZERO; count];
    let mut taut_found = vec![None; count];
    // Phase 1: taut search at the reference pose, every other spool slack. Every tendon
    // of the hand takes part (the selected ones' antagonists must be known to hold
    // poses); only the selected ones are reported.
    // (A quick re-zero holds no poses: its tendons alone.)
    let others = (0..rig.spools.len()).filter(|s| !selected.contains(s) && !options.quick);
    let order: Vec<usize> = selected.iter().copied().chain(others).collect();
    for &s in &order {
        let name = hand.tendons[s].name.clone();
        let k = selected.iter().position(|&x| x == s);
        if let Some(k) = k {
            progress(&Progress {
                tendon: name.clone(),
                index: k,
                count,
                stage: "taut search at the reference pose",
                fraction: k as f64 / (2 * count) as f64,
                finished: None,
            });
        }
        let started = rig.now();
        let searched = match &rig.spools[s].silent {
            Some(reason) => Err(Stop::Guard(format!("servo not usable: {reason}"))),
            None => taut_search(&mut rig, s, started),
        };
        match searched {
            Ok(ticks) => {
                rig.spools[s].taut_ticks = Some(ticks);
                if let Some(k) = k {
                    taut_found[k] = Some(ticks);
                }
            }
            Err(Stop::Guard(reason)) => {
                if let Some(k) = k {
                    let calib = TendonCalib::failed(&name, rig.spools[s].servo.info, reason, Vec::new());
                    reports[k] = Some(TendonReport {
                        calib,
                        taut_search_ticks: None,
                        redrives: 0,
                        elapsed: Duration::ZERO,
                        recorded: None,
                        rezero_shift_ticks: None,
                    });
                }
            }
            Err(Stop::Bus(e)) => return Err(e),
        }
        // Back to slack for the next one.
        if rig.spools[s].silent.is_none() {
            let back = rig.spools[s].start_ticks;
            rig.move_to(s, back)?;
            rig.sleep(Duration::from_millis(300))?;
        }
        if let Some(k) = k {
            elapsed[k] = rig.now().saturating_sub(started);
        }
    }
    // A quick re-zero: each tendon's zero offset follows its taut position.
    if options.quick {
        for (k, &s) in selected.iter().enumerate() {
            if reports[k].is_none() {
                let (calib, shift) =
                    rezeroed(&kept[k], taut_found[k], rig.spools[s].servo.info, SystemTime::now());
                reports[k] = Some(TendonReport {
                    calib,
                    taut_search_ticks: taut_found[k],
                    redrives: 0,
                    elapsed: elapsed[k],
                    recorded: None,
                    rezero_shift_ticks: shift,
                });
            }
        }
    }
    // Phase 2: the known poses and the fit.
    let mut save = options.save;
    let mut checks: Vec<Option<Checked>> = vec![None; count];
    for (k, &s) in selected.iter().enumerate() {
        let name = hand.tendons[s].name.clone();
        if reports[k].is_none() {
            progress(&Progress {
                tendon: name.clone(),
                index: k,
                count,
                stage: "known poses",
                fraction: (count + k) as f64 / (2 * count) as f64,
                finished: None,
            });
            let started = rig.now() - elapsed[k];
            let mut redrives = 0;
            let outcome = known_pose_fit(&mut rig, s, started, &mut redrives);
            let info = rig.spools[s].servo.info;
            let calib = match outcome {
                Ok((fit, points, checked)) => {
                    let mut calib = TendonCalib::calibrated(&name, info, &fit, points);
                    calib.model_check = Some(checked.check.clone());
                    checks[k] = Some(checked);
                    calib
                }
                Err(Stop::Guard(reason)) => TendonCalib::failed(&name, info, reason, Vec::new()),
                Err(Stop::Bus(e)) => return Err(e),
            };
            reports[k] = Some(TendonReport {
                calib,
                taut_search_ticks: taut_found[k],
                redrives,
                elapsed: rig.now().saturating_sub(started),
                recorded: None,
                rezero_shift_ticks: None,
            });
        }
        let Some(mut report) = reports[k].take() else { continue };
        report.calib.measured_over = options.measured_over;
        if let Some(path) = &options.out {
            let (_, recorded) =
                super::file::upsert_tendon(path, &hand.name, report.calib.clone(), SystemTime::now(), save)?;
            report.recorded = Some(recorded);
            // The backup is the file as it was before this run: later saves leave it.
            save.backup = Backup::Keep;
        }
        session.run.tendons.push(report.clone());
        progress(&Progress {
            tendon: name,
            index: k,
            count,
            stage: "done",
            fraction: (count + k + 1) as f64 / (2 * count) as f64,
            finished: Some(report),
        });
    }
    // A stop shifted on the rig bends every tendon across its joint alike: where two
    // flagged tendons agree on it, it is named as the likely cause, and saved again.
    let agreed = super::check::agree_on_stops(&checks.iter().map(Option::as_ref).collect::<Vec<_>>());
    for (k, cause) in agreed.into_iter().enumerate() {
        let (Some(cause), Some(checked)) = (cause, checks[k].as_mut()) else { continue };
        super::check::with_agreed_cause(hand, checked, &cause);
        let name = &hand.tendons[selected[k]].name;
        let Some(report) = session.run.tendons.iter_mut().find(|t| &t.calib.tendon == name) else { continue };
        report.calib.model_check = Some(checked.check.clone());
        if let Some(path) = &options.out {
            super::file::upsert_tendon(path, &hand.name, report.calib.clone(), SystemTime::now(), save)?;
        }
    }
    // Leave every spool slack near the reference pose: a few mm of string short of taut
    // where that was found (after a power cycle the control loop matches the spool's turn
    // to its zero offset by the string it leaves), where it started otherwise. Wait until
    // they are there; the safe state then turns them off.
    let mut reference = vec![0.0; hand.tendon_count()];
    let rest = hand.rest_pose();
    let have_reference = solve::tendon_lengths(hand, &rest, &mut reference).is_ok();
    for s in 0..rig.spools.len() {
        if rig.spools[s].silent.is_some() {
            continue;
        }
        let t = rig.spools[s].tendon;
        let back = if have_reference {
            slack_ticks(&rig, s, reference[t], reference[t])
        } else {
            rig.spools[s].start_ticks
        };
        rig.move_to(s, back)?;
    }
    rig.sleep(2 * rig.options.settle)?;
    Ok(())
}

/// String paid out per step while releasing (mm).
const RELEASE_STEP_MM: f64 = 3.0;
/// String paid out beyond the tendon's travel from its rest length to its shortest before
/// a spool that still pulls is given up on (mm).
const RELEASE_MARGIN_MM: f64 = 10.0;
/// String a released spool pays out once it no longer pulls, so that it does not hold the
/// finger short of its rest pose by the little tension a weak passive stiffness leaves (mm).
const RELEASE_SLACK_MM: f64 = 5.0;
/// Wait after each step of paying out: the finger's joints are damped.
const RELEASE_SETTLE: Duration = Duration::from_millis(400);
/// Wait before a release is confirmed: the finger is still moving back.
const RELEASE_CONFIRM: Duration = Duration::from_millis(2000);

/// Returns the hand to its rest pose, limp: every spool holding tension (its tendon wound
/// in by a run that was stopped or killed, or by a move) pays out string in steps until
/// none pulls (present current below the coarse taut threshold), then a few mm more, and
/// the finger is left to settle; at most its tendon's travel (rest length down to its
/// shortest) plus a margin. Spools already slack do not move.
fn release_to_rest<T: Transport>(rig: &mut Rig<'_, T>) -> Result<Vec<Released>, CalibError> {
    let hand = rig.hand;
    let mut rest_mm = vec![0.0; hand.tendon_count()];
    let have_rest = solve::tendon_lengths(hand, &hand.rest_pose(), &mut rest_mm).is_ok();
    let n = rig.spools.len();
    let budget_mm: Vec<f64> = (0..n)
        .map(|s| {
            let t = rig.spools[s].tendon;
            let travel = if have_rest { (rest_mm[t] - hand.tendons[t].min_length_mm).max(0.0) } else { 0.0 };
            travel + RELEASE_MARGIN_MM
        })
        .collect();
    let usable: Vec<usize> = (0..n).filter(|&s| rig.spools[s].silent.is_none()).collect();
    let threshold_ma = rig.options.coarse_threshold_ma;
    let mut paid_mm = vec![0.0; n];
    let mut slackened = vec![false; n];
    let mut given_up = vec![false; n];
    loop {
        let mut pulling = Vec::new();
        for &s in &usable {
            if !given_up[s] && rig.mean_pull_ma(s)? > threshold_ma {
                pulling.push(s);
            }
        }
        // Each spool to pay out, and by how much.
        let steps: Vec<(usize, f64)> = if pulling.is_empty() {
            // None pulls: the released ones let go a little more, once, and the finger
            // settles; done when a reading after that still finds none pulling.
            usable
                .iter()
                .filter(|&&s| paid_mm[s] > 0.0 && !slackened[s])
                .map(|&s| (s, RELEASE_SLACK_MM))
                .collect()
        } else {
            pulling.iter().map(|&s| (s, RELEASE_STEP_MM)).collect()
        };
        if steps.is_empty() {
            break;
        }
        let mut stepped = false;
        for (s, mm) in steps {
            if pulling.contains(&s) && paid_mm[s] + mm > budget_mm[s] {
                given_up[s] = true;
                continue;
            }
            let here = rig.position(s)?;
            let goal = (f64::from(here) - rig.spools[s].direction * rig.ticks_for_mm(s, mm)).round();
            rig.set_goal(s, goal as i32)?;
            paid_mm[s] += mm;
            slackened[s] = pulling.is_empty();
            stepped = true;
        }
        if !stepped {
            break;
        }
        rig.sleep(if pulling.is_empty() { RELEASE_CONFIRM } else { RELEASE_SETTLE })?;
    }
    // Where each spool is now is where it is slack.
    for &s in usable.iter().filter(|&&s| paid_mm[s] > 0.0) {
        rig.spools[s].start_ticks = rig.position(s)?;
    }
    Ok((0..n)
        .filter(|&s| paid_mm[s] > 0.0 || given_up[s])
        .map(|s| Released {
            tendon: hand.tendons[rig.spools[s].tendon].name.clone(),
            paid_out_mm: paid_mm[s],
            still_pulling: given_up[s],
        })
        .collect())
}

/// String the fine taut search starts short of where the coarse one found tension (mm).
const FINE_BACK_OFF_MM: f64 = 2.5;
/// Most steps wound past the fine search's threshold to find where the current's rise began.
const REFINE_STEPS: usize = 40;
/// The refinement winds on until the current reaches this many times the fine threshold.
const REFINE_RISE: f64 = 2.0;

fn taut_search<T: Transport>(rig: &mut Rig<'_, T>, s: usize, started: Duration) -> Result<i32, Stop> {
    let budget = rig.options.guards.max_travel_before_taut_ticks;
    let o = rig.options;
    // A spool reads current until it has settled to well within a tick (the position loop
    // is stiff), so every reading waits for that.
    let coarse =
        rig.wind_until_taut(s, 48, Duration::from_millis(120), o.coarse_threshold_ma, budget, started, 0)?;
    // Back off and come again slowly: the coarse search stops a step or two past taut
    // (about a millimetre), and the fine one needs slack samples before it.
    let dir = rig.spools[s].direction;
    let back = (f64::from(coarse) - dir * rig.ticks_for_mm(s, FINE_BACK_OFF_MM)).round() as i32;
    rig.set_goal(s, back)?;
    rig.sleep(Duration::from_millis(500))?;
    let fine_budget = rig.ticks_for_mm(s, 10.0) as i64;
    rig.wind_until_taut(
        s,
        6,
        Duration::from_millis(100),
        o.fine_threshold_ma,
        fine_budget,
        started,
        REFINE_STEPS,
    )
}

/// Where spool `s` leaves its tendon slack at a pose where its path is
/// `path_at_pose_mm` (reference path `reference_mm`): 5 mm of string to spare. A spool
/// whose taut position is unknown stays where it started (slack at power-on).
fn slack_ticks<T: Transport>(rig: &Rig<'_, T>, s: usize, path_at_pose_mm: f64, reference_mm: f64) -> i32 {
    let sp = &rig.spools[s];
    match sp.taut_ticks {
        Some(taut) => {
            let extra_mm = (path_at_pose_mm - reference_mm).max(0.0) + 5.0;
            (f64::from(taut) - sp.direction * rig.ticks_for_mm(s, extra_mm)).round() as i32
        }
        None => sp.start_ticks,
    }
}

/// (stretch-corrected positions, length changes) at the known poses, fitted.
fn known_pose_fit<T: Transport>(
    rig: &mut Rig<'_, T>,
    s: usize,
    started: Duration,
    redrives: &mut u32,
) -> Result<(super::fit::SpoolFit, Vec<CalibPoint>, Checked), Stop> {
    let hand = rig.hand;
    let tendon = rig.spools[s].tendon;
    let usable: Vec<bool> = rig.spools.iter().map(|sp| sp.taut_ticks.is_some()).collect();
    let pulls = rig.pulls();
    let poses = known_poses(hand, tendon, &|o| usable[o], &pulls).map_err(Stop::Guard)?;
    let mut reference = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &hand.rest_pose(), &mut reference).map_err(|e| Stop::Guard(e.to_string()))?;
    let mut at_self = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &poses.self_pull_rad, &mut at_self)
        .map_err(|e| Stop::Guard(e.to_string()))?;
    let mut at_held = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, &poses.held_rad, &mut at_held).map_err(|e| Stop::Guard(e.to_string()))?;
    let taut = rig.spools[s].taut_ticks.ok_or_else(|| Stop::Guard("no taut position".into()))?;
    let dir = rig.spools[s].direction;

    // Held at the opposite stops by the antagonists.
    let others: Vec<usize> =
        (0..rig.spools.len()).filter(|&o| o != s && rig.spools[o].silent.is_none()).collect();
    for &o in &others {
        let t = rig.spools[o].tendon;
        let ticks = slack_ticks(rig, o, at_held[t].max(at_self[t]), reference[t]);
        rig.move_to(o, ticks)?;
    }
    rig.sleep(Duration::from_millis(300))?;
    rig.hold(&poses.antagonists, &at_held, &reference)?;
    rig.sleep(Duration::from_millis(600))?;
    let held_dl = at_held[tendon] - reference[tendon];
    let goal = (f64::from(taut) - dir * rig.ticks_for_mm(s, held_dl - 12.0)).round() as i32;
    let held = rig.readings(s, &rig.options.light_pull_currents_ma.clone(), goal)?;
    let span_ma = |r: &[(f64, f64)]| {
        r.iter().map(|x| x.0).fold(f64::MIN, f64::max) - r.iter().map(|x| x.0).fold(f64::MAX, f64::min)
    };
    if span_ma(&held) < MIN_CURRENT_SPAN_MA {
        return Err(Stop::Guard(format!(
            "the readings span only {:.0} mA of current (Current Limit {:.0} mA): too little to tell stretch from travel",
            span_ma(&held),
            rig.spools[s].servo.current_limit_ma
        )));
    }
    // Antagonists let go; helpers, if any, pin what the tendon cannot pull onto its stops.
    rig.release(&poses.antagonists, &at_held, &at_self, &reference)?;
    rig.options.guards.check_time(rig.now().saturating_sub(started))?;
    if !poses.helpers.is_empty() {
        rig.hold(&poses.helpers, &at_self, &reference)?;
        rig.sleep(Duration::from_millis(600))?;
    }

    // Pulled into its own stops, re-driven at a higher current if it falls short.
    let self_dl = at_self[tendon] - reference[tendon];
    let goal = (f64::from(taut) - dir * rig.ticks_for_mm(s, self_dl - 12.0)).round() as i32;
    let max_ma = rig.safe_current_ma(s, f64::INFINITY);
    let policy = RedrivePolicy::with_max_current(max_ma);
    let mut currents = rig.options.self_pull_currents_ma;
    let held_zero = zero_current_position(&held);
    let pulled = loop {
        let pulled = rig.readings(s, &currents, goal)?;
        let measured_mm = (zero_current_position(&pulled) - held_zero)
            * dir
            * rig.spools[s].nominal_radius_mm
            * RAD_PER_TICK;
        let predicted_mm = held_dl - self_dl;
        // Pinned joints leave only the tendon's stretch: position against current as steep
        // as at the held pose. Steeper means the joints still moved (not on their stops),
        // which counts as travel short of the stops.
        let pinned = pinned_like(&held, &pulled);
        let measured_mm = if pinned { measured_mm } else { measured_mm.min(0.5 * predicted_mm) };
        match policy.decide(*redrives, measured_mm, predicted_mm, currents[0]) {
            RedriveDecision::Accept => break pulled,
            RedriveDecision::Redrive { redrive, current_ma } => {
                *redrives = redrive;
                let step = current_ma - currents[0];
                currents = currents.map(|c| (c + step).min(max_ma));
            }
            RedriveDecision::GiveUp(g) => return Err(g.into()),
        }
        rig.options.guards.check_time(rig.now().saturating_sub(started))?;
    };
    rig.release(&poses.helpers, &at_held, &at_self, &reference)?;
    let back = rig.spools[s].start_ticks;
    rig.move_to(s, back)?;
    rig.options
        .guards
        .check_limit_span(held_zero.round() as i32, zero_current_position(&pulled).round() as i32)?;

    // Stretch is linear in current with the joints pinned: one slope for both poses.
    let slope = pooled_slope(&[&held, &pulled]);
    let mut points = Vec::with_capacity(6);
    for (readings, dl) in [(&held, held_dl), (&pulled, self_dl)] {
        for &(current, position) in readings.iter() {
            let unstretched = position - slope * current;
            points.push(CalibPoint { ticks: unstretched.round() as i32, length_change_mm: dl });
        }
    }
    let fit = fit_spool(&points).map_err(|e| Stop::Guard(e.to_string()))?;
    let expected = if dir > 0.0 { crate::spool::Winding::Positive } else { crate::spool::Winding::Negative };
    if fit.direction != expected {
        return Err(Stop::Guard(format!(
            "winding measured {:?}, the hand file says {:?}: tendon on the wrong spool or wound the other way",
            fit.direction, expected
        )));
    }
    rig.options.guards.check_time(rig.now().saturating_sub(started))?;
    // The third pose: the taut search's, at the reference, where the line must pass.
    let input = CheckInput {
        tendon,
        self_pull_rad: &poses.self_pull_rad,
        held_rad: &poses.held_rad,
        taut_ticks: taut,
        radius_mm: fit.radius_mm,
    };
    let checked = check_tendon(hand, &input, |t| fit.predicted_length_change_mm(t), held_dl, self_dl)
        .map_err(Stop::Guard)?;
    Ok((fit, points, checked))
}

/// Least spread of Goal Current over one pose's readings (mA).
const MIN_CURRENT_SPAN_MA: f64 = 20.0;

/// Whether `pulled` is as stiff (ticks per mA) as `held`, within a margin: a finger still
/// moving under the pull gives a much steeper line, or, with the currents capped, none.
fn pinned_like(held: &[(f64, f64)], pulled: &[(f64, f64)]) -> bool {
    let spread = pulled.iter().map(|r| r.0).fold(f64::MIN, f64::max)
        - pulled.iter().map(|r| r.0).fold(f64::MAX, f64::min);
    if spread < MIN_CURRENT_SPAN_MA {
        return false;
    }
    let (h, p) = (pooled_slope(&[held]).abs(), pooled_slope(&[pulled]).abs());
    p <= 1.6 * h + 0.1
}

/// Position extrapolated to zero current along the readings' line.
fn zero_current_position(readings: &[(f64, f64)]) -> f64 {
    let slope = pooled_slope(&[readings]);
    let n = readings.len() as f64;
    let mc = readings.iter().map(|r| r.0).sum::<f64>() / n;
    let mp = readings.iter().map(|r| r.1).sum::<f64>() / n;
    mp - slope * mc
}

/// Least-squares slope of position on current, shared by every group (each its own offset).
fn pooled_slope(groups: &[&[(f64, f64)]]) -> f64 {
    let (mut scc, mut scp) = (0.0, 0.0);
    for g in groups {
        let n = g.len() as f64;
        if g.is_empty() {
            continue;
        }
        let mc = g.iter().map(|r| r.0).sum::<f64>() / n;
        let mp = g.iter().map(|r| r.1).sum::<f64>() / n;
        for &(c, p) in g.iter() {
            scc += (c - mc) * (c - mc);
            scp += (c - mc) * (p - mp);
        }
    }
    if scc > 0.0 {
        scp / scc
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default run's pulls with the simulated hands' spools: XC330-T288 at a 500 mA
    /// Current Limit (the shipped firmware configurations).
    fn pulls(hand: &Hand) -> Pulls {
        let kt = Model::Xc330T288.motor().torque_constant_nm_per_a();
        let caps: Vec<SpoolCaps> = hand
            .tendons
            .iter()
            .map(|t| SpoolCaps {
                current_limit_ma: 500.0,
                max_tension_n: t.max_tension_n,
                radius_mm: t.spool.radius_mm,
                torque_constant_nm_per_a: kt,
            })
            .collect();
        Pulls::new(&CalibrateOptions::default(), &caps)
    }

    #[test]
    fn pooled_slope_and_zero_current_extrapolation() {
        // Two groups on one slope (2 ticks per mA) with different offsets.
        let a: Vec<(f64, f64)> = [10.0, 20.0, 30.0].iter().map(|&c| (c, 100.0 + 2.0 * c)).collect();
        let b: Vec<(f64, f64)> = [50.0, 80.0, 110.0].iter().map(|&c| (c, -300.0 + 2.0 * c)).collect();
        assert!((pooled_slope(&[&a, &b]) - 2.0).abs() < 1e-12);
        assert!((zero_current_position(&a) - 100.0).abs() < 1e-9);
        assert!((zero_current_position(&b) + 300.0).abs() < 1e-9);
        assert_eq!(pooled_slope(&[&[(5.0, 1.0), (5.0, 3.0)]]), 0.0);
    }

    #[test]
    fn the_test_finger_has_two_known_poses_per_tendon() {
        let hand = Hand::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/test-finger.ron"))
            .unwrap();
        for t in 0..hand.tendon_count() {
            let poses = known_poses(&hand, t, &|_| true, &pulls(&hand))
                .unwrap_or_else(|e| panic!("{}: {e}", hand.tendons[t].name));
            let mut a = vec![0.0; hand.tendon_count()];
            let mut b = vec![0.0; hand.tendon_count()];
            solve::tendon_lengths(&hand, &poses.self_pull_rad, &mut a).unwrap();
            solve::tendon_lengths(&hand, &poses.held_rad, &mut b).unwrap();
            // The tendon is shorter when it pulls than when its antagonists do, by millimetres.
            assert!(b[t] - a[t] > 3.0, "{}: {} vs {}", hand.tendons[t].name, a[t], b[t]);
            assert!(!poses.antagonists.contains(&t));
        }
        let edc = hand.tendon_index("edc").unwrap();
        let fdp = hand.tendon_index("fdp").unwrap();
        assert!(known_poses(&hand, fdp, &|_| true, &pulls(&hand)).unwrap().antagonists.contains(&edc));
        // Without the extensor nothing holds the flexors' joints extended.
        let err = known_poses(&hand, fdp, &|o| o != edc, &pulls(&hand)).unwrap_err();
        assert!(err.contains("edc not found taut"), "{err}");
        // The extensor is held flexed by the deep flexor alone when the superficial one is gone.
        let fds = hand.tendon_index("fds").unwrap();
        let held = known_poses(&hand, edc, &|o| o != fds, &pulls(&hand)).unwrap();
        assert!(!held.antagonists.contains(&fds) && held.antagonists.contains(&fdp));
    }

    #[test]
    fn the_thumb_abductor_and_adductor_need_another_tendon_to_pin_the_mcp() {
        let hand = Hand::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/robot-hand.ron"))
            .unwrap();
        let pulls = pulls(&hand);
        let thumb = |name: &str| hand.tendon_index(name).unwrap();
        for name in ["abd_thumb", "add_thumb"] {
            let t = thumb(name);
            let poses = known_poses(&hand, t, &|_| true, &pulls).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(poses.helpers.len(), 1, "{name}");
            let helper = poses.helpers[0];
            assert!(helper != t && !poses.antagonists.is_empty());
            // The extensor pins the MCP extended, and the CMC extension adds to the travel.
            assert_eq!(hand.tendons[helper].name, "ext_thumb", "{name}");
            let mut a = vec![0.0; hand.tendon_count()];
            let mut b = vec![0.0; hand.tendon_count()];
            solve::tendon_lengths(&hand, &poses.self_pull_rad, &mut a).unwrap();
            solve::tendon_lengths(&hand, &poses.held_rad, &mut b).unwrap();
            assert!(b[t] - a[t] > MIN_HELPED_TRAVEL_MM, "{name}: {} mm of travel", b[t] - a[t]);
            // The pair alone pins the MCP in neither pose.
            let pair = |o: usize| o == thumb("abd_thumb") || o == thumb("add_thumb");
            let err = known_poses(&hand, t, &pair, &pulls).unwrap_err();
            assert!(err.contains("thumb.mcp") && err.contains("no known pose"), "{name}: {err}");
        }
        // The long flexor pulls its own joints onto their stops.
        assert!(known_poses(&hand, thumb("flex_thumb"), &|_| true, &pulls).unwrap().helpers.is_empty());
    }

    #[test]
    fn the_coupled_thumb_mcp_counts_as_on_its_stop_where_its_ip_meets_its_own() {
        let hand = Hand::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/robot-hand.ron"))
            .unwrap();
        let mcp = hand.joints.iter().position(|j| j.name == "thumb.mcp").unwrap();
        for name in ["flex_thumb", "ext_thumb", "abd_thumb", "add_thumb"] {
            let t = hand.tendon_index(name).unwrap();
            let poses =
                known_poses(&hand, t, &|_| true, &pulls(&hand)).unwrap_or_else(|e| panic!("{name}: {e}"));
            // Extended, the MCP stops short of its own -25 degrees: IP = 0.9 MCP meets -22 first.
            let extended = poses.self_pull_rad[mcp].min(poses.held_rad[mcp]).to_degrees();
            assert!((extended + 22.0 / 0.9).abs() < 1e-2, "{name}: MCP extended to {extended} degrees");
        }
    }
}
