//! Ctrl-C for the control loop: a SIGINT handler that only sets an atomic flag, which the
//! loop checks once per cycle and answers with a clean stop in the safe state.

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_signal: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
}

/// Installs the SIGINT handler (idempotent) and returns the flag it sets.
pub fn install_sigint() -> &'static AtomicBool {
    let handler = on_sigint as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, handler);
    }
    &INTERRUPTED
}
