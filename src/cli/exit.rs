//! Exit statuses of the commands that drive the hand (README, `--help`), in one place:
//! besides 0 (done; safe state verified), 1 (refused or failed before anything moved) and 2
//! (usage); 128+N for a stop by signal N comes from the library
//! (`tendon::control::interrupt::StopCause::exit_code`).

/// The move ended and the hand is safe, but the target was not reached (or, typing, keys
/// were left untyped).
pub const NOT_REACHED: u8 = 3;
/// A fault stopped the hand; every servo read back safe.
pub const FAULT_SAFE: u8 = 4;
/// The safe state could not be verified on every servo: power the servos off.
pub const NOT_SAFE: u8 = 5;

/// What `--help` of `move` and `type` says of them.
pub const HELP: &str = "Exit status: 0 done, hand safe (read back); 1 refused before anything moved; 2 usage; \
3 target not reached (type: keys left untyped), hand safe; 4 fault, hand safe; 5 safe state NOT verified (power the servos off); \
128+N stopped by signal N (130 Ctrl-C, 143 SIGTERM), hand safe.";

/// What `--help` of `calibrate` says of them.
pub const CALIBRATE_HELP: &str =
    "Exit status: 0 every tendon measured, hand safe (read back torque off); 1 refused \
before anything moved (the output file is checked first); 2 usage; 4 a tendon or the run failed, hand safe; \
5 safe state NOT verified (power the servos off); 128+N stopped by signal N (130 Ctrl-C, 143 SIGTERM), hand \
safe. A failed tendon never replaces its earlier good measurement, which stays in use.";
