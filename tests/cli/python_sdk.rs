//! The manufacturer's own Python SDK (`dynamixel-sdk`, installed by scripts/test.sh from
//! tests/python/requirements.txt) as a client of `tendon sim` over a pty: ping,
//! broadcast ping, reads, writes, refusals, sync/fast sync/bulk reads, reboot.

use crate::support::sim_process::{run_sdk_script, skip_without_sdk, SimProcess};

#[test]
fn the_manufacturers_sdk_talks_to_the_simulated_bus() {
    if skip_without_sdk("sim_sdk") {
        return;
    }
    let mut sim = SimProcess::start_with("sim-sdk", &[]);
    let v = run_sdk_script("sdk_client.py", &sim, &["1000000"]);
    let status = sim.interrupt();
    assert!(status.success(), "tendon sim: {status}");
    assert!(std::fs::symlink_metadata(&sim.link).is_err(), "link removed");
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
}
