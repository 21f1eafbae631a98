//! `tendon type` over the pty, as a user runs it: a text typed only in part exits non-zero
//! and says which keys were left and what to try; a text with nothing typeable is refused
//! before the bus is touched.

use crate::support::sim_process::{tendon_exit, SimProcess};

#[test]
fn a_text_typed_in_part_exits_non_zero_naming_the_keys_left_and_what_to_try() {
    let sim = SimProcess::start("cli-type-part", "sim/robot-hand.ron", &[]);
    let typing = |text: &str| {
        tendon_exit(&[
            "type",
            text,
            "--hand",
            "hands/robot-hand.ron",
            "--port",
            sim.link_str(),
            "--baud",
            "3000000",
        ])
    };
    // Nothing typeable: refused before the bus is touched.
    let (code, out, err) = typing("ooo");
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(
        err.contains(
            "typed 0 of 3 keys; not typed: o o o (out of reach with --assign nearest; try --assign reach)"
        ),
        "{err}"
    );
    assert!(!err.contains("calibration:"), "nothing opened: {err}");
    // Typed in part: the rest is typed, the hand left safe, the exit is a target not reached.
    let (code, out, err) = typing("hello world");
    assert_eq!(code, Some(3), "{out}\n{err}");
    assert!(
        err.contains("typed 6 of 11 keys; not typed: l l o o l (out of reach with --assign nearest; try --assign reach)"),
        "{err}"
    );
    assert!(out.contains("safe: 20 servos"), "{out}");
}
