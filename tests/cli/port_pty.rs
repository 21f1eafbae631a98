//! Honest messages about the port, over the pty: a second controller on a link the first
//! holds says the port is in use, and by which process; a port that vanishes mid-command
//! (the simulator killed) is "gone", not an I/O error.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::sim_process::{tendon_exit, SimProcess};

/// `tendon move` of the finger in the background, its stderr piped.
fn spawn_move(sim: &SimProcess, duration_s: &str) -> Child {
    Command::new(env!("CARGO_BIN_EXE_tendon"))
        .args(["move", "--hand", "hands/test-finger.ron", "--port", sim.link_str(), "--pose", "fist"])
        .args(["--duration", duration_s])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn tendon move")
}

/// Waits until process `pid` holds a lock (the port it opened), at most 20 s.
fn wait_for_lock(pid: u32) {
    let until = Instant::now() + Duration::from_secs(20);
    while Instant::now() < until {
        let locks = std::fs::read_to_string("/proc/locks").unwrap();
        if locks.lines().any(|l| !l.contains("->") && l.split_whitespace().nth(4) == Some(&pid.to_string())) {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("process {pid} never locked its port");
}

fn finish(child: Child) -> (Option<i32>, String, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_second_controller_on_a_held_link_says_it_is_in_use_and_by_whom() {
    let sim = SimProcess::start("cli-port-busy", "sim/test-finger.ron", &[]);
    let first = spawn_move(&sim, "4");
    let pid = first.id();
    wait_for_lock(pid);
    let (code, out, err) = tendon_exit(&["read", "--port", sim.link_str(), "1", "present_position"]);
    assert_eq!(code, Some(1), "{out}\n{err}");
    assert!(err.contains("is in use by process") && err.contains(&pid.to_string()), "{err}");
    assert!(err.contains("tendon move"), "the holder's command: {err}");
    assert!(!err.contains("does not exist"), "{err}");
    let (code, out, err) =
        tendon_exit(&["move", "--hand", "hands/test-finger.ron", "--port", sim.link_str(), "--pose", "open"]);
    assert_eq!(code, Some(1), "refused before anything moved: {out}\n{err}");
    assert!(err.contains("is in use by process") && err.contains(&pid.to_string()), "{err}");
    // The first controller was not disturbed.
    let (code, out, err) = finish(first);
    assert_eq!(code, Some(0), "{out}\n{err}");
    assert!(out.contains("reached"), "{out}");
}

#[test]
fn the_simulator_killed_mid_move_leaves_the_port_gone() {
    let mut sim = SimProcess::start("cli-port-gone-move", "sim/test-finger.ron", &[]);
    let mv = spawn_move(&sim, "6");
    wait_for_lock(mv.id());
    // Well into the move (the start takes a fraction of a second).
    std::thread::sleep(Duration::from_millis(1500));
    sim.kill();
    let (code, out, err) = finish(mv);
    // No servo can be read back once the port is gone: the safe state is not verified.
    assert_eq!(code, Some(5), "{out}\n{err}");
    assert!(err.contains("is gone"), "{err}");
    assert!(!err.contains("I/O error"), "{err}");
}

#[test]
fn the_simulator_killed_under_a_read_loop_leaves_the_port_gone_or_missing_never_an_io_error() {
    // Reads in a loop (`read`, and `dump`: a read of every item), one at a time as a user's
    // loop runs them; the simulator killed under them. A read that had opened the port
    // finds it gone; one that opens it after finds none. Until a kill lands mid-read.
    let mut gone_seen = false;
    let mut failures = Vec::new();
    for round in 0..30u64 {
        let mut sim = SimProcess::start(&format!("cli-port-gone-read-{round}"), "sim/test-finger.ron", &[]);
        let link = sim.link_str().to_owned();
        let killed = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let reader = {
            let killed = killed.clone();
            std::thread::spawn(move || {
                let until = Instant::now() + Duration::from_secs(10);
                for k in 0.. {
                    let args: &[&str] = if k % 2 == 0 {
                        &["read", "--port", &link, "1", "present_position"]
                    } else {
                        &["dump", "1", "--port", &link]
                    };
                    let (code, _, err) = tendon_exit(args);
                    // A read that failed before the kill (a slow simulator on a loaded
                    // machine) is not what this is about.
                    let after_kill = killed.load(std::sync::atomic::Ordering::SeqCst);
                    if (code != Some(0) && after_kill) || Instant::now() > until {
                        return (code, err);
                    }
                }
                unreachable!()
            })
        };
        std::thread::sleep(Duration::from_millis(200 + 17 * round));
        killed.store(true, std::sync::atomic::Ordering::SeqCst);
        sim.kill();
        failures.push(reader.join().unwrap());
        gone_seen = failures.iter().any(|(_, e)| e.contains("is gone"));
        if gone_seen {
            break;
        }
    }
    // Once the simulator is gone its pty number is free, and the link may lead to another
    // process's new pty: "in use" (or no reply) is then the truth about that one.
    for (code, err) in &failures {
        assert_eq!(*code, Some(1), "{err}");
        let honest = ["is gone", "does not exist", "no reply", "is in use by"];
        assert!(honest.iter().any(|h| err.contains(h)), "{err}");
        assert!(!err.contains("I/O error"), "{err}");
    }
    assert!(gone_seen, "no kill landed mid-read in 30 rounds: {failures:?}");
}
