//! The manufacturer's own Python SDK (`dynamixel-sdk`, installed by scripts/test.sh from
//! tests/python/requirements.txt) as a client of `tendon sim` over a pty: ping,
//! broadcast ping, reads, writes, refusals, sync/fast sync/bulk reads, reboot.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn sdk_available() -> bool {
    Command::new("python3")
        .args(["-c", "import dynamixel_sdk"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn the_manufacturers_sdk_talks_to_the_simulated_bus() {
    if !sdk_available() {
        // CI installs it (scripts/test.sh); a bare `cargo test` may not have it.
        assert!(std::env::var_os("CI").is_none(), "dynamixel_sdk is not installed in CI");
        eprintln!(
            "skipped: python3 with dynamixel_sdk not found (pip install -r tests/python/requirements.txt)"
        );
        return;
    }
    let dir = std::env::temp_dir().join(format!("tendon-sim-sdk-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("bus");
    let mut sim = Command::new(env!("CARGO_BIN_EXE_tendon"))
        .args(["sim", "--link"])
        .arg(&link)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    for _ in 0..400 {
        if std::fs::symlink_metadata(&link).is_ok() {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/sdk_client.py");
    let output = Command::new("python3").arg(&script).arg(&link).arg("1000000").output().unwrap();
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(sim.id() as libc::pid_t, libc::SIGINT) };
    let status = sim.wait().unwrap();
    assert!(output.status.success(), "sdk client failed: {}", String::from_utf8_lossy(&output.stderr));
    assert!(status.success(), "tendon sim: {status}");
    let v: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let ok = v["comm_success"].clone();
    for key in [
        "broadcast_ping",
        "ping",
        "torque_on",
        "goal",
        "present_position",
        "sync_write",
        "sync_read_led",
        "fast_sync_read_position",
        "bulk_read",
        "reboot",
        "torque_after_reboot",
    ] {
        assert_eq!(v[key]["result"], ok, "{key}: {}", v[key]);
    }
    assert_eq!(v["broadcast_ping"]["ids"], serde_json::json!([1, 2, 3, 4, 5]));
    assert_eq!(v["broadcast_ping"]["models"], serde_json::json!([1220, 1220, 1220, 1220, 1220]));
    assert_eq!(v["ping"]["model"], 1220);
    assert_eq!(v["eeprom_with_torque"]["error"], 7, "access error while torque is on");
    let pos = v["present_position"]["value"].as_i64().unwrap();
    assert!((pos - 1000).abs() <= 3, "{pos}");
    assert_eq!(v["sync_read_led"]["values"], serde_json::json!([0, 1, 1, 0]));
    let fast = v["fast_sync_read_position"]["values"].as_array().unwrap();
    assert!((fast[0].as_i64().unwrap() - 1000).abs() <= 3, "{fast:?}");
    assert_eq!(v["bulk_read"]["temperature"], 25);
    assert_eq!(v["bulk_read"]["voltage"], 111);
    assert_eq!(v["torque_after_reboot"]["value"], 0);
    assert!(std::fs::symlink_metadata(&link).is_err(), "link removed");
    std::fs::remove_dir_all(&dir).unwrap();
}
