//! `tendon calibrate` over the simulator's pty, stopped by a signal mid-run: it ends in
//! the safe state (every servo read back torque off from the simulator), exits 128+N, and
//! the file holds every tendon it measured before the signal.

use std::io::{BufRead, BufReader, Read};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use crate::support::paths::repo_path;
use crate::support::sim_process::{tendon, SimProcess};
use tendon::calib::file as calib_file;
use tendon::calib::CalibStatus;

#[test]
fn sigterm_mid_calibration_ends_torque_off_with_what_was_saved() {
    let sim = SimProcess::start("cli-calibrate-sigterm", "sim/test-finger.ron", &[]);
    let dir = std::env::temp_dir().join(format!("tendon-cli-calibrate-out-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("test-finger.ron");
    let hand = repo_path("hands/test-finger.ron");
    let mut child = Command::new(env!("CARGO_BIN_EXE_tendon"))
        .arg("calibrate")
        .arg("--hand")
        .arg(&hand)
        .args(["--port", sim.link_str()])
        .arg("--out")
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn tendon calibrate");
    let stdout = child.stdout.take().unwrap();
    let (lines_tx, lines) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = lines_tx.send(line);
        }
    });
    let mut stderr = child.stderr.take().unwrap();
    let stderr_reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });

    // Each tendon's line comes as it is saved: signal once the first one is in.
    let mut before = Vec::new();
    let deadline = std::time::Instant::now() + Duration::from_secs(600);
    while before.is_empty() {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) if line.contains("zero offset") => before.push(line),
            Ok(_) => {}
            Err(e) => {
                let _ = child.kill();
                panic!("no tendon saved ({e}): {}", stderr_reader.join().unwrap());
            }
        }
    }
    // SAFETY: kill(2) of our own child process by its ID.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    reader.join().unwrap();
    let rest: Vec<String> = lines.try_iter().collect();
    let err = stderr_reader.join().unwrap();
    let text = format!("stdout (after the first line): {rest:#?}\nstderr: {err}");

    assert_eq!(status.code(), Some(143), "{status}: {text}");
    assert!(rest.iter().any(|l| l == "safe: 5 servos torque off"), "{text}");
    assert!(rest.iter().any(|l| l.starts_with("saved ") && l.contains(" of 5 tendons to ")), "{text}");
    assert!(err.contains("calibration stopped by SIGTERM"), "{text}");
    for id in 1..=5 {
        let (ok, read, read_err) =
            tendon(&["read", &id.to_string(), "torque_enable", "--port", sim.link_str()]);
        assert!(ok, "{read_err}");
        assert!(read.contains("torque_enable") && read.contains(" = 0 "), "servo {id}: {read}");
    }
    let file = calib_file::load(&out).unwrap();
    for line in &before {
        let name = line.split_whitespace().next().unwrap();
        let t = file.tendon(name).unwrap_or_else(|| panic!("{name} not saved: {text}"));
        assert_eq!(t.status, CalibStatus::Ok, "{name}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_quick_re_zero_without_a_calibration_is_refused_before_anything_moves() {
    let sim = SimProcess::start("cli-calibrate-quick-refused", "sim/test-finger.ron", &[]);
    let dir = std::env::temp_dir().join(format!("tendon-cli-calibrate-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("test-finger.ron");
    let hand = repo_path("hands/test-finger.ron");
    let output = Command::new(env!("CARGO_BIN_EXE_tendon"))
        .arg("calibrate")
        .arg("--quick")
        .arg("--hand")
        .arg(&hand)
        .args(["--port", sim.link_str()])
        .arg("--out")
        .arg(&out)
        .stdin(Stdio::null())
        .output()
        .expect("run tendon calibrate --quick");
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{err}");
    assert!(err.contains("nothing to re-zero (there is no calibration file)"), "{err}");
    assert!(err.contains("run `tendon calibrate` in full first"), "{err}");
    assert!(!out.exists(), "no file written");
    // Nothing was driven: every servo is as it powered on, torque off.
    for id in 1..=5 {
        let (ok, read, read_err) =
            tendon(&["read", &id.to_string(), "torque_enable", "--port", sim.link_str()]);
        assert!(ok, "{read_err}");
        assert!(read.contains(" = 0 "), "servo {id}: {read}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
