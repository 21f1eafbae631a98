//! The manufacturer's Python SDK (`dynamixel-sdk`, installed by scripts/test.sh) as a
//! Protocol 1.0 and 2.0 client of `tendon sim` over a pty, on sim/mixed-protocols.ron:
//! each protocol finds only its own servos; 1.0 reads, writes, a range refusal, Reg
//! Write/Action, Sync Write and Bulk Read come out as the SDK expects them.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::json;

fn sdk_available() -> bool {
    Command::new("python3")
        .args(["-c", "import dynamixel_sdk"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn the_manufacturers_sdk_speaks_1_0_to_the_simulated_bus() {
    if !sdk_available() {
        assert!(std::env::var_os("CI").is_none(), "dynamixel_sdk is not installed in CI");
        eprintln!(
            "skipped: python3 with dynamixel_sdk not found (pip install -r tests/python/requirements.txt)"
        );
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("tendon-sim-sdk1-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("bus");
    let mut sim = Command::new(env!("CARGO_BIN_EXE_tendon"))
        .args(["sim", "--link"])
        .arg(&link)
        .arg("--scenario")
        .arg(root.join("sim/mixed-protocols.ron"))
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
    let script = root.join("tests/python/sdk_client_protocol1.py");
    let output = Command::new("python3").arg(&script).arg(&link).arg("1000000").output().unwrap();
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(sim.id() as libc::pid_t, libc::SIGINT) };
    let status = sim.wait().unwrap();
    assert!(output.status.success(), "sdk client failed: {}", String::from_utf8_lossy(&output.stderr));
    assert!(status.success(), "tendon sim: {status}");
    let v: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let ok = v["comm_success"].clone();
    // Each protocol answers its own servos (model number 1020, XM430-W350; 1220, XC330-T288).
    for (id, model) in [("1", 1020), ("2", 1020)] {
        assert_eq!(v["v1_ping"][id], json!({"result": ok, "error": 0, "model": model}), "1.0 ping {id}");
        assert_ne!(v["v2_ping"][id]["result"], ok, "2.0 ping {id}: {}", v["v2_ping"][id]);
    }
    for (id, model) in [("3", 1020), ("4", 1220)] {
        assert_eq!(v["v2_ping"][id], json!({"result": ok, "error": 0, "model": model}), "2.0 ping {id}");
        assert_ne!(v["v1_ping"][id]["result"], ok, "1.0 ping {id}: {}", v["v1_ping"][id]);
    }
    assert_eq!(v["v1_read_id"], json!({"result": ok, "error": 0, "value": 2}));
    assert_eq!(v["v1_out_of_range"]["result"], ok);
    assert_eq!(v["v1_out_of_range"]["error"], 0x08, "{}", v["v1_out_of_range"]);
    assert!(v["v1_out_of_range"]["text"].as_str().unwrap().contains("range"), "{}", v["v1_out_of_range"]);
    assert_eq!(v["v1_write"], json!({"result": ok, "error": 0}));
    assert_eq!(v["v1_read_back"]["value"], 0);
    assert_eq!(v["v1_reg_write"], json!({"result": ok, "error": 0}));
    assert_eq!(v["v1_action"], json!({"before": 0, "after": 1, "result": ok}));
    assert_eq!(v["v1_sync_write"]["result"], ok);
    assert_eq!(
        v["v1_bulk_read"],
        json!({"result": ok, "replies": [[ok, 0, [0x20, 0x03, 0, 0]], [ok, 0, [0xFC, 0x03]]]}),
        "Bulk Read: goal 800 from ID 2, then model 1020 from ID 1"
    );
    assert!(std::fs::symlink_metadata(&link).is_err(), "link removed");
    std::fs::remove_dir_all(&dir).unwrap();
}
