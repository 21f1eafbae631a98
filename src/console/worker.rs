//! The control loop's thread: it owns the [`Controller`] and runs it on the live source,
//! run after run (each at most [`LiveLimits::run_s`], the motion going on across them),
//! until the stop flag (E-STOP, the last client gone, a signal) puts the hand in its safe
//! state; the `safe` message carries the read-back. A re-arm starts a new controller on the
//! same bus; the end of the console ends the thread with the hand safe.
//!
//! The bus is shared ([`SharedTransport`]) with the console's emergency path: when the loop
//! does not answer an E-STOP within [`STALL_AFTER`], the server puts the servos in their
//! safe state itself ([`Console::safe_from_server`]).

use std::sync::atomic::Ordering;
use std::sync::{mpsc, Arc};
use std::time::Duration;

use crate::bus::shared::SharedTransport;
use crate::bus::Transport;
use crate::control::fault::SafeState;
use crate::control::live::{LiveLimits, LiveSource};
use crate::control::run::{ClientHandle, Controller, CycleView};
use crate::control::safe_state::{self, Found, SafeReport};
use crate::control::ControlError;
use crate::dynamixel::Client;
use crate::spool::{MeasuredSpool, SpoolMap};

use super::protocol::{SafeServoInfo, ServerMessage};
use super::session::{lock, Console, ConsoleConfig, Emergency, TruthFn};
use super::sim_clock::SimTruth;
use super::ConsoleError;

/// How long an E-STOP may wait for the loop's read-back before the server says the loop
/// is stalled and puts the hand safe itself.
pub const STALL_AFTER: Duration = Duration::from_millis(200);

/// What the server asks of the loop's thread.
#[derive(Debug, Clone, PartialEq)]
pub enum WorkerCommand {
    /// Bring the hand up again (a new controller start).
    Rearm,
    /// Drive without these tendons (one flag per tendon), from the next run on.
    SetLost(Vec<bool>),
    /// End: the hand safe, the thread done.
    Shutdown,
}

/// Who read the safe state back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafeBy {
    /// The control loop, at its next cycle.
    Loop,
    /// The server, the loop not answering (or not running).
    Server,
}

impl SafeBy {
    fn name(self) -> &'static str {
        match self {
            SafeBy::Loop => "loop",
            SafeBy::Server => "server",
        }
    }
}

/// The console and its loop's thread.
pub struct Running {
    /// The console (shared with the server).
    pub console: Arc<Console>,
    /// The loop's thread: ends with the last safe report, once shut down.
    pub thread: std::thread::JoinHandle<Option<SafeReport>>,
}

/// Starts the console: the loop's thread on `client`'s bus (the controller started there),
/// the shared side returned at once (`estop` reads true until the first start is done).
/// `sim_truth` reads a simulator's truth off the bus for `/api/sim`.
pub fn spawn<T: Transport + Send + 'static>(
    client: Client<T>,
    config: ConsoleConfig,
    sim_truth: Option<fn(&mut T) -> SimTruth>,
) -> Result<Running, ConsoleError> {
    let client_config = *client.config();
    let shared = SharedTransport::new(client.into_transport());
    let truth_bus = shared.clone();
    let sim_truth = sim_truth.map(|read| -> TruthFn { Box::new(move || read(&mut truth_bus.lock())) });
    let loop_client = Client::with_config(shared.clone(), client_config);
    // The emergency path: a second client on the same bus, one-shot margins.
    let mut emergency_client = Client::with_config(shared, client_config);
    emergency_client.config_mut().margin_us = client_config.margin_us.max(EMERGENCY_MARGIN_US);
    let emergency: Emergency =
        Box::new(move |servos| safe_state::enter(&mut emergency_client, servos, SafeState::TorqueOff));
    let (source, input) = LiveSource::new(&config.hand.rest_pose(), LiveLimits::default())?;
    let (tx, rx) = mpsc::channel();
    let console = Arc::new(Console::new(&config, input, tx, sim_truth, emergency)?);
    let shared = console.clone();
    let thread = std::thread::Builder::new()
        .name("control-loop".into())
        .spawn(move || run_loop(loop_client, &config, &shared, &source, &rx))
        .map_err(|e| ConsoleError::Server(format!("starting the control loop's thread: {e}")))?;
    Ok(Running { console, thread })
}

/// Reply margin of the emergency path's reads (µs), as one-shot commands have.
const EMERGENCY_MARGIN_US: u32 = 5_000;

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
        console.loop_running.store(true, Ordering::SeqCst);
        let mut shutdown = false;
        match Controller::start(&mut client, hand, &config.measured, config.options) {
            Ok(mut controller) => {
                controller.set_stop_flag(console.stop);
                let (report, ended) = armed(&mut controller, console, source, rx, &config.measured);
                shutdown = ended;
                last = Some(report);
            }
            Err(e) => {
                console.broadcast(&ServerMessage::error(format!("the hand did not come up: {e}")));
                if let Some(safe) = e.safe_report() {
                    console.publish_safe(safe, SafeBy::Loop);
                    last = Some(safe.clone());
                }
            }
        }
        console.estop.store(true, Ordering::SeqCst);
        console.loop_running.store(false, Ordering::SeqCst);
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

/// Runs the live source until the stop flag ends a run: the safe report, and whether the
/// console is shutting down.
fn armed<C: ClientHandle>(
    controller: &mut Controller<'_, C>,
    console: &Console,
    source: &LiveSource,
    rx: &mpsc::Receiver<WorkerCommand>,
    measured: &[Option<MeasuredSpool>],
) -> (SafeReport, bool) {
    let hand = console.hand();
    let spools: Vec<SpoolMap> = controller.servos().iter().map(|s| s.spool).collect();
    // From where the hand is: the setpoint is the estimate.
    if let Err(e) = source.restart(controller.estimate_rad(), false) {
        console.broadcast(&ServerMessage::error(e.to_string()));
    }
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
            console.publish_safe(&safe, SafeBy::Loop);
            return (safe, true);
        }
        let lost = lock(&console.lost).clone();
        if let Err(e) = controller.set_lost_tendons(&lost) {
            console.broadcast(&ServerMessage::error(e.to_string()));
        }
        *lock(&console.safe_servos) = controller.safe_servos();
        source.begin_run();
        lock(&console.snapshot).begin_run();
        let mut observer = |v: &CycleView<'_>| {
            lock(&console.snapshot).record(v, &spools);
            if let Some(stall) = lock(&console.stall_next_cycle).take() {
                // Fault injection: the loop's thread does not come back for `stall`.
                std::thread::sleep(stall);
            }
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
                console.publish_safe(&safe, SafeBy::Loop);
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

/// A safe report as the `safe` message.
pub fn safe_message(safe: &SafeReport, elapsed_ms: f64, by: SafeBy) -> ServerMessage {
    ServerMessage::Safe {
        safe: safe.verified(),
        report: safe.to_string(),
        servos: safe
            .servos
            .iter()
            .map(|s| {
                let (torque_on, goal_current_ma) = match &s.found {
                    Found::Holding { goal_current_ma } | Found::Energised { goal_current_ma } => {
                        (Some(true), Some(*goal_current_ma))
                    }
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
        by: by.name().to_owned(),
    }
}
