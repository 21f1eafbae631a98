//! Control: the parts of moving a hand that are pure computation.
//!
//! Scope: minimum-jerk trajectories in joint space ([`trajectory`]); safety limits as
//! clamping decorators over whatever receives the commands ([`safety`]); the fault policy
//! that turns each cycle's servo readings into "continue", "freeze" or "go to the safe
//! state" ([`fault`]); the per-cycle CSV log ([`log`]); loop timing statistics
//! ([`timing`]); the typing hand's keyboard layout and press/release plan
//! ([`keyboard`]) and its fingertip IK on a hand model ([`typing`]); one cycle's command from trajectory to limited tendon lengths
//! ([`cycle`]); and the checks of a move's options against the hand, made before anything
//! reaches the bus ([`check`]); a move's target from what a front end names ([`target`]), and the
//! remedies shown under an error that stopped the hand ([`hint`]).
//!
//! Before it, [`bring_up`] checks that the bus is the hand's. The loop that joins these to the bus is [`run`] ([`run::run_move`], [`run::Controller`]):
//! generic over [`crate::bus::Transport`], timed on the transport's clock (virtual on the
//! simulator). [`interrupt`] is its stop flag (SIGINT, SIGTERM, SIGHUP, SIGQUIT, a panic), and
//! [`safe_state`] the one way every command leaves the servos, read back. Everything else here is pure: generic over
//! the small traits below (or over closures), tested without hardware. Nothing here reads
//! the wall clock: time is passed in, from a [`Clock`] or the transport.

pub mod bring_up;
pub mod check;
pub mod cycle;
pub mod error;
pub mod fault;
pub mod hint;
pub mod interrupt;
pub mod keyboard;
pub mod log;
pub mod notices;
pub mod run;
pub mod safe_state;
pub mod safety;
pub mod target;
pub mod timing;
pub mod trajectory;
pub mod typing;

use std::time::Duration;

pub use error::ControlError;

/// A monotonic clock: the wall clock on hardware, the simulator's virtual clock in tests.
pub trait Clock {
    /// Time since the clock's epoch.
    fn now(&self) -> Duration;
}

/// A clock that only moves when told to (tests, offline planning).
#[derive(Debug, Default)]
pub struct ManualClock {
    now: std::cell::Cell<Duration>,
}

impl ManualClock {
    /// A clock reading `start`.
    pub fn new(start: Duration) -> Self {
        Self { now: std::cell::Cell::new(start) }
    }

    /// Moves the clock on by `by`.
    pub fn advance(&self, by: Duration) {
        self.now.set(self.now.get() + by);
    }

    /// Sets the clock to `to` (backwards too).
    pub fn set(&self, to: Duration) {
        self.now.set(to);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        self.now.get()
    }
}

pub use cycle::TendonModel;

/// Where the loop's commands go once the limiters have passed them: joint targets, tendon
/// lengths or goal currents, one value per channel. The solver, the spool mapping and the
/// bus sit behind implementations of this; [`safety::Limited`] wraps one in a limiter.
pub trait CommandSink {
    /// Why a send failed.
    type Error;
    /// Sends one command: one value per channel, in the sink's order and unit.
    fn send(&mut self, values: &[f64]) -> Result<(), Self::Error>;
}
