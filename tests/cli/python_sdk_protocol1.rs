//! The manufacturer's Python SDK (`dynamixel-sdk`, installed by scripts/test.sh) as a
//! Protocol 1.0 and 2.0 client of `tendon sim` over a pty, on sim/mixed-protocols.ron:
//! each protocol finds only its own servos; 1.0 reads, writes, a range refusal, Reg
//! Write/Action, Sync Write and Bulk Read come out as the SDK expects them.

use crate::support::sim_process::{run_sdk_script, skip_without_sdk, SimProcess};

use serde_json::json;

#[test]
fn the_manufacturers_sdk_speaks_1_0_to_the_simulated_bus() {
    if skip_without_sdk("sim_sdk_protocol1") {
        return;
    }
    let mut sim = SimProcess::start("sim-sdk1", "sim/mixed-protocols.ron", &[]);
    let v = run_sdk_script("sdk_client_protocol1.py", &sim, &["1000000"]);
    let status = sim.interrupt();
    assert!(status.success(), "tendon sim: {status}");
    assert!(std::fs::symlink_metadata(&sim.link).is_err(), "link removed");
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
}
