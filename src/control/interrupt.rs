//! Every way a user or the system can ask a command that drives servos to stop: SIGINT
//! (Ctrl-C), SIGTERM (`kill`, `timeout`, a service manager), SIGHUP (a closed terminal),
//! SIGQUIT (Ctrl-\), and a panic in any thread. Each only sets an atomic flag, which the
//! loop (and calibration) checks once per cycle and answers with a stop in the safe state.
//!
//! The handlers stay installed while the safe state is entered: a second signal sets the
//! flag again and cannot end the process before the servos are safe and read back.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::Once;

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
/// The last signal received (0: none; -1: a panic).
static CAUSE: AtomicI32 = AtomicI32::new(0);
static PANIC_HOOK: Once = Once::new();

/// The signals that stop a command in its safe state.
pub const STOP_SIGNALS: [libc::c_int; 4] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP, libc::SIGQUIT];

/// The [`CAUSE`] value of a panic.
const PANIC: i32 = -1;

extern "C" fn on_signal(signal: libc::c_int) {
    CAUSE.store(signal, Ordering::SeqCst);
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Why a stop was asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopCause {
    /// A signal, by number (`SIGINT` = 2, ...).
    Signal(i32),
    /// A thread panicked.
    Panic,
}

impl StopCause {
    /// The signal's name (`SIGTERM`), or `panic`.
    pub fn name(self) -> &'static str {
        match self {
            StopCause::Signal(libc::SIGINT) => "SIGINT (Ctrl-C)",
            StopCause::Signal(libc::SIGTERM) => "SIGTERM",
            StopCause::Signal(libc::SIGHUP) => "SIGHUP",
            StopCause::Signal(libc::SIGQUIT) => "SIGQUIT",
            StopCause::Signal(_) => "a signal",
            StopCause::Panic => "a panic",
        }
    }

    /// The exit status a shell gives a process ended by this signal (128 + n); 101 for a
    /// panic, as Rust's own.
    pub fn exit_code(self) -> u8 {
        match self {
            StopCause::Signal(n) => (128 + n.clamp(0, 127)) as u8,
            StopCause::Panic => 101,
        }
    }
}

impl std::fmt::Display for StopCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Installs the handlers for [`STOP_SIGNALS`] and a panic hook that sets the same flag
/// (idempotent); returns the flag. The previous panic hook still prints the panic.
pub fn install() -> &'static AtomicBool {
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    for signal in STOP_SIGNALS {
        // SAFETY: the handler only stores to atomics, which is async-signal-safe.
        unsafe {
            libc::signal(signal, handler);
        }
    }
    PANIC_HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            CAUSE.store(PANIC, Ordering::SeqCst);
            INTERRUPTED.store(true, Ordering::SeqCst);
            previous(info);
        }));
    });
    &INTERRUPTED
}

/// Whether a stop was asked for, and why.
pub fn requested() -> Option<StopCause> {
    if !INTERRUPTED.load(Ordering::SeqCst) {
        return None;
    }
    Some(match CAUSE.load(Ordering::SeqCst) {
        PANIC => StopCause::Panic,
        n => StopCause::Signal(n),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn causes_have_names_and_shell_exit_codes() {
        assert_eq!(StopCause::Signal(libc::SIGTERM).exit_code(), 143);
        assert_eq!(StopCause::Signal(libc::SIGINT).exit_code(), 130);
        assert_eq!(StopCause::Signal(libc::SIGHUP).name(), "SIGHUP");
        assert_eq!(StopCause::Panic.exit_code(), 101);
    }
}
