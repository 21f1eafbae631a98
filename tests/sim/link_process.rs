//! `tendon sim --link PATH` over a real pseudo-terminal, driven with the serial
//! transport: ping through it, stop it with SIGINT, and the link is gone.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use crate::support::packets::{decode_all, Status, PING};
use tendon::bus::serial::SerialTransport;
use tendon::bus::Transport;
use tendon::dynamixel::packet;

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tendon-sim-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn spawn_sim(link: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_tendon"))
        .args(["sim", "--link"])
        .arg(link)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn tendon sim")
}

fn wait_for_link(link: &Path, child: &mut Child) {
    for _ in 0..400 {
        if std::fs::symlink_metadata(link).is_ok() {
            return;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("tendon sim exited early: {status}");
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    let _ = child.kill();
    panic!("{} never appeared", link.display());
}

fn wait_exit(child: &mut Child) -> std::process::ExitStatus {
    for _ in 0..400 {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    let _ = child.kill();
    panic!("tendon sim did not stop on SIGINT");
}

fn transact(
    port: &mut SerialTransport,
    id: u8,
    instruction: u8,
    params: &[u8],
    expect: usize,
) -> Vec<Status> {
    transact_within(port, id, instruction, params, expect, Duration::from_secs(2))
}

fn transact_within(
    port: &mut SerialTransport,
    id: u8,
    instruction: u8,
    params: &[u8],
    expect: usize,
    wait: Duration,
) -> Vec<Status> {
    let mut out = Vec::new();
    packet::encode_instruction(id, instruction, params, &mut out);
    port.discard_input().unwrap();
    port.write_all(&out).unwrap();
    let deadline = port.now() + wait;
    let mut wire = Vec::new();
    let mut buf = [0u8; 256];
    while decode_all(&wire).len() < expect {
        let n = port.read(&mut buf, deadline).unwrap();
        if n == 0 {
            break;
        }
        wire.extend_from_slice(&buf[..n]);
    }
    decode_all(&wire)
}

#[test]
fn pings_over_the_pty_and_removes_the_link_on_sigint() {
    let dir = temp_dir("pty");
    let link = dir.join("bus");
    let mut child = spawn_sim(&link, &["--realtime", "-v"]);
    wait_for_link(&link, &mut child);
    let mut port = SerialTransport::open(link.to_str().unwrap(), 1_000_000).expect("open the link");
    let got = transact(&mut port, 1, PING, &[], 1);
    assert_eq!(got.len(), 1, "one ping reply");
    assert_eq!((got[0].id, got[0].error), (1, 0));
    assert_eq!(u16::from_le_bytes([got[0].data[0], got[0].data[1]]), 1220, "XC330-T288");
    let got = transact(&mut port, 0xFE, PING, &[], 5);
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), vec![1, 2, 3, 4, 5]);
    // Read Present Temperature of ID 3.
    let got = transact(&mut port, 3, 0x02, &[146, 0, 1, 0], 1);
    assert_eq!(got[0].data, vec![25]);
    // The bus follows the client's baud rate: at 57600 the 1 Mbit/s servos hear nothing.
    port.set_baud_rate(57_600).unwrap();
    assert!(transact_within(&mut port, 0xFE, PING, &[], 4, Duration::from_millis(300)).is_empty());
    port.set_baud_rate(1_000_000).unwrap();
    assert_eq!(transact(&mut port, 2, PING, &[], 1).len(), 1);
    drop(port);
    // SAFETY: plain kill(2) of our own child.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) }, 0);
    let status = wait_exit(&mut child);
    assert!(status.success(), "{status}");
    assert!(std::fs::symlink_metadata(&link).is_err(), "the link is removed on exit");
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(stderr.contains("-> FF FF FD 00 01 03 00 01 19 4E"), "the ping is logged at -v: {stderr}");
    assert!(stderr.contains("<- FF FF FD 00 01 07 00 55 00 C4 04 34"), "and its reply: {stderr}");
    assert!(stderr.contains("removed"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// At a rate no Dynamixel can be set to, the simulator answers nothing, as servos on a
/// wire would not: whether it follows the client's rate or was given a fixed one.
#[test]
fn answers_nothing_at_a_baud_no_servo_can_be_set_to() {
    let dir = temp_dir("odd-baud");
    for (tag, extra) in [("follow", &[][..]), ("fixed", &["--baud", "1000000"][..])] {
        let link = dir.join(tag);
        let mut child = spawn_sim(&link, extra);
        wait_for_link(&link, &mut child);
        let mut port = SerialTransport::open(link.to_str().unwrap(), 1_000_000).expect("open the link");
        assert_eq!(transact(&mut port, 1, PING, &[], 1).len(), 1, "{tag}: at 1 Mbit/s servo 1 answers");
        for odd in [123, 250_000] {
            port.set_baud_rate(odd).unwrap();
            let got = transact_within(&mut port, 0xFE, PING, &[], 1, Duration::from_millis(300));
            assert!(got.is_empty(), "{tag}: at {odd} bit/s nothing answers: {got:?}");
        }
        port.set_baud_rate(1_000_000).unwrap();
        assert_eq!(transact(&mut port, 1, PING, &[], 1).len(), 1, "{tag}: back at 1 Mbit/s");
        drop(port);
        // SAFETY: plain kill(2) of our own child.
        assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) }, 0);
        assert!(wait_exit(&mut child).success());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_fixed_baud_must_be_a_dynamixel_rate() {
    let dir = temp_dir("bad-fixed-baud");
    let link = dir.join("bus");
    let mut child = spawn_sim(&link, &["--baud", "123"]);
    // Refused at once; a simulator that took the rate serves until stopped.
    let started = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("tendon sim took --baud 123 and served");
        }
        std::thread::sleep(Duration::from_millis(25));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("123 bit/s is not a Dynamixel baud rate") && stderr.contains("57600"),
        "{stderr}"
    );
    assert!(std::fs::symlink_metadata(&link).is_err(), "no link made");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn refuses_a_link_path_that_is_not_its_own() {
    let dir = temp_dir("taken");
    let link = dir.join("bus");
    std::fs::write(&link, b"not a link").unwrap();
    let mut child = spawn_sim(&link, &[]);
    let status = wait_exit(&mut child);
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("refusing"), "{stderr}");
    assert_eq!(std::fs::read(&link).unwrap(), b"not a link", "left alone");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_malformed_scenario_is_reported_with_line_and_column() {
    let dir = temp_dir("badscenario");
    let scenario = dir.join("bad.ron");
    std::fs::write(&scenario, "(\n  name: \"x\",\n  servos: [(id: 1, model: \"XC330-T288\", colour: 2)],\n)")
        .unwrap();
    let link = dir.join("bus");
    let mut child = spawn_sim(&link, &["--scenario", scenario.to_str().unwrap()]);
    let status = wait_exit(&mut child);
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("bad.ron:3:"), "{stderr}");
    assert!(std::fs::symlink_metadata(&link).is_err(), "nothing started");
    std::fs::remove_dir_all(&dir).unwrap();
}
