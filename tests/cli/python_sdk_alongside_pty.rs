//! The manufacturer's Python SDK (`dynamixel-sdk`, from tests/python/requirements.txt)
//! and the tendon driver and CLI as two clients of one `tendon sim` over a pty: each
//! sees the servos the other sees and reads back what the other wrote, and `tendon
//! dump` agrees byte for byte with the SDK's read of the whole control table.
//!
//! Without python3 and the package the test fails when `CI` is set and is skipped,
//! loudly, otherwise.

use std::time::Duration;

use crate::support::sim_process::{run_sdk_script, skip_without_sdk, tendon, SimProcess};
use serde_json::{json, Value};
use tendon::bus::serial::SerialTransport;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::{Client, ClientConfig};

const GOAL_POSITION: u16 = 116;
const PRESENT_POSITION: u16 = 132;
const IDS: [u8; 4] = [1, 2, 3, 4];

/// Runs `steps` through the SDK on the link; every step must succeed on the wire.
fn sdk(sim: &SimProcess, steps: Value) -> Vec<Value> {
    let v = run_sdk_script("sdk_crosscheck.py", sim, &["1000000", &steps.to_string()]);
    let steps_out = v["steps"].as_array().expect("steps").clone();
    for (step, got) in steps.as_array().unwrap().iter().zip(&steps_out) {
        assert_eq!(got["result"], v["comm_success"], "SDK step {step}: {got}");
        assert_eq!(got["error"], 0, "SDK step {step}: status error {got}");
    }
    steps_out
}

fn driver(sim: &SimProcess) -> Client<SerialTransport> {
    let port = SerialTransport::open(sim.link_str(), 1_000_000).expect("open the link");
    Client::with_config(port, ClientConfig { margin_us: 50_000, ..ClientConfig::default() })
}

/// Polls present positions with the tendon driver until each is within 3 ticks of its goal.
fn wait_until_at(c: &mut Client<SerialTransport>, goals: &[i32]) -> Vec<i32> {
    let mut seen = Vec::new();
    for _ in 0..50 {
        let data = c.fast_sync_read(PRESENT_POSITION, 4, &IDS).unwrap();
        seen = (0..IDS.len()).map(|i| data.i32_at(i, 0).unwrap()).collect();
        if seen.iter().zip(goals).all(|(s, g)| (s - g).abs() <= 3) {
            return seen;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("the spools did not reach {goals:?}: {seen:?}");
}

#[test]
fn the_manufacturers_sdk_and_the_tendon_driver_agree_on_one_simulated_bus() {
    if skip_without_sdk("pty_sdk") {
        return;
    }
    let mut sim = SimProcess::start_slack("pty-sdk", "sim/test-finger.ron");

    // The SDK finds the servos, turns torque on and Sync Writes the goals.
    let mut steps: Vec<Value> = IDS.iter().map(|&id| json!(["ping", id])).collect();
    steps.extend(IDS.iter().map(|&id| json!(["write1", id, 64, 1])));
    steps.push(json!(["sync_write4", GOAL_POSITION, [[1, 300], [2, 600], [3, 900], [4, 1200]]]));
    let got = sdk(&sim, Value::Array(steps));
    for (i, &id) in IDS.iter().enumerate() {
        assert_eq!(got[i]["value"], Model::Xc330T288.number(), "the SDK's ping of ID {id}");
    }

    // The tendon driver reads back what the SDK wrote, and writes its own goals.
    let mut c = driver(&sim);
    let goals = c.fast_sync_read(GOAL_POSITION, 4, &IDS).unwrap();
    let written: Vec<i32> = (0..4).map(|i| goals.i32_at(i, 0).unwrap()).collect();
    assert_eq!(written, vec![300, 600, 900, 1200]);
    let ours = wait_until_at(&mut c, &written);
    let goals: Vec<(u8, [u8; 4])> =
        IDS.iter().map(|&id| (id, (1900 + 100 * i32::from(id)).to_le_bytes())).collect();
    c.sync_write(GOAL_POSITION, &goals).unwrap();
    let moved = wait_until_at(&mut c, &[2000, 2100, 2200, 2300]);
    drop(c);

    // The SDK sees the tendon driver's goals and the positions it read.
    let mut steps =
        vec![json!(["sync_read4", GOAL_POSITION, IDS]), json!(["sync_read4", PRESENT_POSITION, IDS])];
    steps.extend(IDS.iter().map(|&id| json!(["read4", id, PRESENT_POSITION])));
    let got = sdk(&sim, Value::Array(steps));
    assert_eq!(got[0]["value"], json!([2000, 2100, 2200, 2300]), "GroupSyncRead of the goals");
    for (i, &id) in IDS.iter().enumerate() {
        let sync = got[1]["value"][i].as_i64().unwrap();
        let single = got[2 + i]["value"].as_i64().unwrap();
        assert!((sync - i64::from(moved[i])).abs() <= 3, "ID {id}: SDK {sync}, tendon {}", moved[i]);
        assert!((single - sync).abs() <= 3, "ID {id}: read4 {single}, GroupSyncRead {sync}");
    }
    assert!(ours.iter().zip([300, 600, 900, 1200]).all(|(o, g)| (o - g).abs() <= 3));

    // A CLI write with units, read by the SDK as raw bytes.
    let (ok, out, err) = tendon(&["write", "2", "goal_current", "123mA", "--port", sim.link_str()]);
    assert!(ok, "{out}{err}");
    let (ok, out, err) = tendon(&["write", "3", "goal_position", "90deg", "--port", sim.link_str()]);
    assert!(ok, "{out}{err}");
    let got = sdk(&sim, json!([["read", 2, 102, 2], ["read4", 3, GOAL_POSITION], ["read", 1, 0, 228]]));
    assert_eq!(got[0]["value"], json!([123, 0]));
    assert_eq!(got[1]["value"], 1024, "90deg is 1024 ticks to the SDK too");

    // `tendon dump 1` against the SDK's read of the whole table.
    let table_bytes: Vec<u8> =
        got[2]["value"].as_array().unwrap().iter().map(|b| b.as_u64().unwrap() as u8).collect();
    let (ok, out, err) = tendon(&["dump", "1", "--port", sim.link_str()]);
    assert!(ok, "{err}");
    let table = Model::Xc330T288.table();
    let mut compared = 0;
    for line in out.lines().skip(2) {
        let cells: Vec<&str> = line.split_whitespace().collect();
        let (Some(address), Some(name), Some(raw)) = (cells.first(), cells.get(1), cells.get(5)) else {
            continue;
        };
        let register = table.register(name).unwrap_or_else(|| panic!("dump row {line:?}"));
        assert_eq!(address.parse::<u16>().unwrap(), register.address, "{line}");
        let measured = ["present_", "realtime_tick", "moving", "velocity_trajectory", "position_trajectory"];
        if measured.iter().any(|m| name.starts_with(m)) {
            continue;
        }
        let start = usize::from(register.address);
        let sdk_raw = register.decode(&table_bytes[start..start + usize::from(register.size)]);
        assert_eq!(raw.parse::<i64>().unwrap(), sdk_raw, "{name}: tendon dump vs the SDK's bytes");
        compared += 1;
    }
    assert!(compared > 60, "compared {compared} items");

    let status = sim.interrupt();
    assert!(status.success(), "{status}: {}", sim.stderr());
    assert!(std::fs::symlink_metadata(&sim.link).is_err(), "the link is removed on exit");
}
