//! The control loop's thread: it owns the [`Controller`] and runs it on the live source,
//! run after run (each at most [`LiveLimits::run_s`], the motion going on across them),
//! until the stop flag (E-STOP, the last client gone, a signal) puts the hand in its safe
//! state; the `safe` message carries the read-back. A re-arm starts a new controller on the
//! same bus; the end of the console ends the thread with the hand safe.

use std::sync::atomic::Ordering;
use std::sync::{mpsc, Arc};
use std::time::Duration;

use crate::bus::Transport;
use crate::control::live::{LiveLimits, LiveSource};
use crate::control::run::{Controller, CycleView};
use crate::control::safe_state::{Found, SafeReport};
use crate::control::ControlError;
use crate::dynamixel::Client;
use crate::spool::{MeasuredSpool, SpoolMap};

use super::protocol::{SafeServoInfo, ServerMessage};
use super::session::{Console, ConsoleConfig};
use super::sim_clock::SimTruth;
use super::ConsoleError;

/// What the server asks of the loop's thread.
#[derive(Debug, Clone, PartialEq)]
pub enum WorkerCommand {
    /// Bring the hand up again (a new controller start).
    Rearm,
    /// Drive without these tendons (one flag per tendon).
    SetLost(Vec<bool>),
    /// End: the hand safe, the thread done.
    Shutdown,
}

/// The console and its loop's thread.
pub struct Running {
    /// The console (shared with the server).
    pub console: Arc<Console>,
    /// The loop's thread: ends with the last safe report, once shut down.
    pub thread: std::thread::JoinHandle<Option<SafeReport>>,
}

/// Starts the console: the loop's thread on `client` (the controller started there), the
/// shared side returned at once (the hand reads `estop` until the first start is done).
pub fn spawn<T: Transport + Send + 'static>(
    client: Client<T>,
    config: ConsoleConfig,
    sim_truth: Option<Arc<std::sync::Mutex<SimTruth>>>,
) -> Result<Running, ConsoleError> {
    let limits = LiveLimits::default();
    let (source, input) = LiveSource::new(&config.hand.rest_pose(), limits)?;
    let (tx, rx) = mpsc::channel();
    let console = Arc::new(Console::new(&config, input, tx, sim_truth)?);
    let shared = console.clone();
    let thread = std::thread::Builder::new()
        .name("control-loop".into())
        .spawn(move || run_loop(client, &config, &shared, &source, &rx))
        .map_err(|e| ConsoleError::Server(format!("starting the control loop's thread: {e}")))?;
    Ok(Running { console, thread })
}

/// The thread's body: start, run until stopped, report safe, wait for a re-arm.
fn run_loop<T: Transport>(
    mut client: Client<T>,
    config: &ConsoleConfig,
    console: &Console,
    source: &LiveSource,
    rx: &mpsc::Receiver<WorkerCommand>,
) -> Option<SafeReport> {
    let hand = console.hand();
    let mut last = None;
    loop {
        console.stop.store(false, Ordering::SeqCst);
        let mut shutdown = false;
        match Controller::start(&mut client, hand, &config.measured, config.options) {
            Ok(mut controller) => {
                controller.set_stop_flag(console.stop);
                let (report, ended) = armed(&mut controller, console, source, rx, &config.measured);
                shutdown = ended;
                let _ = controller.client_mut();
                last = Some(report);
            }
            Err(e) => {
                console.broadcast(&ServerMessage::error(format!("the hand did not come up: {e}")));
                if let Some(safe) = e.safe_report() {
                    publish_safe(console, safe);
                    last = Some(safe.clone());
                }
            }
        }
        console.estop.store(true, Ordering::SeqCst);
        if shutdown {
            return last;
        }
        // In the safe state: wait for a re-arm (or the end).
        loop {
            match rx.recv() {
                Ok(WorkerCommand::Rearm) => break,
                Ok(WorkerCommand::SetLost(lost)) => *lock(&console.lost) = lost,
                Ok(WorkerCommand::Shutdown) | Err(_) => return last,
            }
        }
    }
}

fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Runs the live source until the stop flag ends a run: the safe report, and whether the
/// console is shutting down.
fn armed<C: crate::control::run::ClientHandle>(
    controller: &mut Controller<'_, C>,
    console: &Console,
    source: &LiveSource,
    rx: &mpsc::Receiver<WorkerCommand>,
    measured: &[Option<MeasuredSpool>],
) -> (SafeReport, bool) {
    let hand = console.hand();
    let spools: Vec<SpoolMap> = controller.servos().iter().map(|s| s.spool).collect();
    // From where the hand is: the setpoint is the estimate.
    let _ = source.restart(controller.estimate_rad(), false);
    let mut shutdown = false;
    console.estop.store(false, Ordering::SeqCst);
    loop {
        while let Ok(command) = rx.try_recv() {
            match command {
                WorkerCommand::SetLost(lost) => *lock(&console.lost) = lost,
                WorkerCommand::Shutdown => shutdown = true,
                WorkerCommand::Rearm => {}
            }
        }
        if shutdown {
            let safe = controller.finish();
            publish_safe(console, &safe);
            return (safe, true);
        }
        let lost = lock(&console.lost).clone();
        if let Err(e) = controller.set_lost_tendons(&lost) {
            console.broadcast(&ServerMessage::error(e.to_string()));
        }
        source.begin_run();
        lock(&console.snapshot).begin_run();
        let mut observer = |v: &CycleView<'_>| {
            lock(&console.snapshot).record(v, &spools);
            // A signal to the process stops the loop as E-STOP does.
            if crate::control::interrupt::requested().is_some() {
                console.stop.store(true, Ordering::SeqCst);
            }
            Ok(())
        };
        match controller.run(source, &mut observer) {
            // The run's length, or a change between runs: the next run goes on.
            Ok(_) => continue,
            Err(e) => {
                for f in faults_of(&e) {
                    console.broadcast(&fault_message(hand, measured, &e, f));
                }
                let safe = match e.safe_report() {
                    Some(s) => s.clone(),
                    None => controller.finish(),
                };
                if !matches!(e, ControlError::Interrupted { .. }) {
                    console.broadcast(&ServerMessage::error(format!("the loop stopped: {e}")));
                }
                publish_safe(console, &safe);
                let signalled = crate::control::interrupt::requested().is_some();
                return (safe, signalled || matches!(rx.try_recv(), Ok(WorkerCommand::Shutdown)));
            }
        }
    }
}

fn faults_of(e: &ControlError) -> &[crate::control::fault::Fault] {
    match e {
        ControlError::Fault { faults, .. } => faults,
        _ => &[],
    }
}

fn fault_message(
    hand: &crate::hand::Hand,
    measured: &[Option<MeasuredSpool>],
    e: &ControlError,
    f: &crate::control::fault::Fault,
) -> ServerMessage {
    let tendon = hand.tendons.iter().find(|t| t.spool.servo_id == f.id).map(|t| t.name.clone());
    let hints = crate::control::hint::hints(hand, measured, e);
    ServerMessage::Fault {
        servo_id: Some(f.id),
        tendon,
        reason: f.to_string(),
        hint: (!hints.is_empty()).then(|| hints.join(" ")),
    }
}

/// The `safe` message of `safe`, to every client; the E-STOP it answers is done.
fn publish_safe(console: &Console, safe: &SafeReport) {
    let elapsed = lock(&console.estop_at).take().map_or(0.0, |t| t.elapsed().as_secs_f64() * 1e3);
    console.estop.store(true, Ordering::SeqCst);
    console.broadcast(&safe_message(safe, elapsed));
}

/// A safe report as the `safe` message.
pub fn safe_message(safe: &SafeReport, elapsed_ms: f64) -> ServerMessage {
    ServerMessage::Safe {
        safe: safe.verified(),
        report: safe.to_string(),
        servos: safe
            .servos
            .iter()
            .map(|s| {
                let (torque_on, goal_current_ma) = match &s.found {
                    Found::Holding { goal_current_ma } => (Some(true), Some(*goal_current_ma)),
                    Found::Energised { goal_current_ma } => (Some(true), Some(*goal_current_ma)),
                    Found::TorqueOff => (Some(false), None),
                    Found::NoAnswer { .. } => (None, None),
                };
                SafeServoInfo {
                    id: s.id,
                    torque_on,
                    hardware_error: s.hardware_error.map(|h| h.0),
                    watchdog: s.watchdog_tripped,
                    goal_current_ma,
                }
            })
            .collect(),
        elapsed_ms,
    }
}

/// How long an E-STOP may wait for the loop's read-back before the server says the loop
/// is stalled.
pub const STALL_AFTER: Duration = Duration::from_millis(200);
