//! The driver and the `tendon` bus subcommands over a real pseudo-terminal: the
//! simulator runs as `tendon sim --link` in its own process, and the controller talks
//! to it through the serial transport, as it would to a USB adapter.

use std::time::Duration;

use crate::support::sim_process::{tendon, tendon_exit, SimProcess};
use tendon::bus::serial::SerialTransport;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::{Client, ClientConfig, DriverError};
use tendon::ops::{self, OpsError};

const SCENARIO: &str = "sim/test-finger.ron";
const GOAL_POSITION: u16 = 116;
const PRESENT_POSITION: u16 = 132;
const TORQUE_ENABLE: u16 = 64;

/// The serial transport on the link, with deadlines that tolerate a busy machine
/// (the pty's round trip goes through two processes and the scheduler).
fn open(sim: &SimProcess) -> Client<SerialTransport> {
    let port = SerialTransport::open(sim.link_str(), 1_000_000).expect("open the link");
    Client::with_config(port, ClientConfig { margin_us: 50_000, ..ClientConfig::default() })
}

#[test]
fn the_driver_over_the_pty_link() {
    let mut sim = SimProcess::start_slack("pty-driver", SCENARIO);
    let mut c = open(&sim);

    let reply = c.ping(1).unwrap();
    assert_eq!((reply.id, reply.model_number, reply.firmware_version), (1, Some(1220), Some(52)));
    let found = c.scan(0..=252).unwrap();
    assert_eq!(
        found.iter().map(|r| r.id).collect::<Vec<_>>(),
        vec![1, 2, 3, 4, 5],
        "every servo, in ID order"
    );
    assert!(found.iter().all(|r| r.model_number == Some(Model::Xc330T288.number())));

    // By name, with units, through the ops layer the CLI uses.
    ops::write_named(&mut c, 2, "goal_current", "250mA").unwrap();
    let r = ops::read_named(&mut c, 2, "goal_current").unwrap();
    assert_eq!((r.raw, r.value_text().as_str()), (250, "0.25 A"));
    let err = ops::write_named(&mut c, 2, "goal_current", "5A").unwrap_err();
    assert!(matches!(err, OpsError::OutOfRange { register: "goal_current", .. }), "{err:?}");
    assert_eq!(ops::read_named(&mut c, 2, "goal_current").unwrap().raw, 250, "nothing was written");

    // Sync Write the goals of all five, then one Fast Sync Read of where they are.
    let ids = [1u8, 2, 3, 4];
    let torque: Vec<(u8, [u8; 1])> = ids.iter().map(|&id| (id, [1])).collect();
    c.sync_write(TORQUE_ENABLE, &torque).unwrap();
    let goals: Vec<(u8, [u8; 4])> = ids.iter().map(|&id| (id, (512 * i32::from(id)).to_le_bytes())).collect();
    c.sync_write(GOAL_POSITION, &goals).unwrap();
    let data = c.sync_read(GOAL_POSITION, 4, &ids).unwrap();
    for (index, &id) in ids.iter().enumerate() {
        assert_eq!(data.i32_at(index, 0), Some(512 * i32::from(id)), "ID {id} holds its goal");
    }
    // The pty bus runs on the wall clock: give the spools time to get there.
    let mut settled = false;
    for _ in 0..40 {
        std::thread::sleep(Duration::from_millis(100));
        let data = c.fast_sync_read(PRESENT_POSITION, 4, &ids).unwrap();
        assert!(data.is_complete());
        settled = ids
            .iter()
            .enumerate()
            .all(|(index, &id)| (data.i32_at(index, 0).unwrap() - 512 * i32::from(id)).abs() <= 3);
        if settled {
            break;
        }
    }
    assert!(settled, "every spool reached its goal, as the fast sync read reports");

    // A servo that is not there is named with ID, port and baud.
    let err = c.ping(9).unwrap_err();
    assert!(
        matches!(&err, DriverError::NoReply { id: 9, baud: 1_000_000, port, .. } if port == sim.link_str()),
        "{err:?}"
    );

    drop(c);
    let status = sim.interrupt();
    assert!(status.success(), "{status}: {}", sim.stderr());
    assert!(std::fs::symlink_metadata(&sim.link).is_err(), "the link is removed on exit");
}

#[test]
fn the_bus_subcommands_over_the_pty_link() {
    let mut sim = SimProcess::start_slack("pty-cli", SCENARIO);
    let port = sim.link_str().to_string();

    let (ok, out, err) = tendon(&["scan", "--port", &port]);
    assert!(ok, "{err}");
    for id in 1..=5 {
        let row = out.lines().find(|l| l.split_whitespace().next() == Some(&id.to_string()));
        let row = row.unwrap_or_else(|| panic!("ID {id} missing from:\n{out}"));
        let cells: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cells, vec![id.to_string().as_str(), "XC330-T288", "1220", "52", "1000000"], "{out}");
    }
    assert!(out.contains("5 servo(s)"), "{out}");
    let (ok, out, _) = tendon(&["scan", "--port", &port, "--ids", "3-9"]);
    assert!(ok);
    let ids: Vec<&str> = out.lines().skip(1).filter_map(|l| l.split_whitespace().next()).collect();
    assert_eq!(&ids[..2], ["3", "4"], "{out}");

    let (ok, out, err) = tendon(&["write", "3", "goal_position", "45deg", "--port", &port]);
    assert!(ok, "{err}");
    assert!(out.contains("goal_position (address 116) = 512"), "{out}");
    let (ok, out, _) = tendon(&["read", "3", "goal_position", "--port", &port]);
    assert!(ok && out.contains("= 512 (0.785398 rad = 45°)"), "{out}");
    let (ok, out, _) = tendon(&["read", "3", "116", "4", "--port", &port]);
    assert!(ok && out.contains("00 02 00 00"), "{out}");
    let (code, _, err) = tendon_exit(&["write", "3", "goal_position", "-45deg", "--port", &port]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("beyond min_position_limit = 0"), "position mode keeps to the limits: {err}");
    let (ok, out, err) = tendon(&["write", "3", "goal_current", "-300mA", "--port", &port]);
    assert!(ok && out.contains("= -300 (-0.3 A)"), "{out}{err}");
    let (ok, _, err) = tendon(&["-v", "read", "2", "present_temperature", "--port", &port]);
    assert!(ok, "{err}");
    assert!(err.contains("-> FF FF FD 00 02 03 00 01"), "-v logs the ping that names the model:\n{err}");
    assert!(err.contains("<- FF FF FD 00 02"), "and its reply:\n{err}");
    let (ok, out, _) = tendon(&["ping", "--port", &port]);
    assert!(ok && out.lines().count() == 6, "a header and five servos:\n{out}");

    let (ok, out, err) = tendon(&["dump", "1", "--port", &port]);
    assert!(ok, "{err}");
    assert!(out.starts_with("ID 1: XC330-T288 (model number 1220), firmware 52"), "{out}");
    let rows = out.lines().filter(|l| l.trim_start().starts_with(|c: char| c.is_ascii_digit())).count();
    assert_eq!(rows, Model::Xc330T288.table().len(), "one row per item:\n{out}");
    assert!(out.lines().any(|l| l.contains("baud_rate") && l.contains("1000000 bit/s")), "{out}");

    // Failures: a non-zero exit (2: refused as usage, before the port is opened), the
    // reason on stderr, nothing written.
    let refusals: [(&[&str], i32, &[&str]); 6] = [
        (&["write", "3", "goal_current", "2A", "--port", &port], 1, &["outside its range"]),
        (&["write", "3", "present_position", "0", "--port", &port], 1, &["read-only"]),
        (&["write", "3", "goal_postion", "0", "--port", &port], 1, &["no register named \"goal_postion\""]),
        (&["read", "253", "goal_position", "--port", &port], 2, &["\"253\" is not a servo ID"]),
        (&["read", "9", "goal_position", "--port", &port], 1, &["ID 9", &port, "1000000"]),
        (&["scan", "--port", "/dev/tendon-no-such-port"], 1, &["/dev/tendon-no-such-port", "ports found"]),
    ];
    for (args, status, says) in refusals {
        let (code, _, err) = tendon_exit(args);
        assert_eq!(code, Some(status), "{args:?}: {err}");
        assert!(says.iter().all(|s| err.contains(s)), "{args:?}: expected {says:?} in: {err}");
    }
    let (ok, out, _) = tendon(&["read", "3", "goal_current", "--port", &port]);
    assert!(ok && out.contains("= -300"), "the refused writes changed nothing: {out}");

    let (ok, out, err) = tendon(&["reboot", "3", "--port", &port]);
    assert!(ok && out.contains("rebooting"), "{out}{err}");
    let (ok, out, _) = tendon(&["read", "3", "goal_position", "--port", &port]);
    assert!(ok && out.contains("= 0 "), "RAM back to defaults after reboot: {out}");
    let (ok, out, err) = tendon(&["factory-reset", "4", "--keep", "id,baud", "--port", &port]);
    assert!(ok && out.contains("ID and baud rate kept"), "{out}{err}");
    let (ok, out, _) = tendon(&["read", "4", "return_delay_time", "--port", &port]);
    assert!(ok && out.contains("= 250"), "EEPROM back to the factory's: {out}");

    let status = sim.interrupt();
    assert!(status.success(), "{status}: {}", sim.stderr());
    assert!(std::fs::symlink_metadata(&sim.link).is_err(), "the link is removed on exit");
    let (code, _, err) = tendon_exit(&["scan", "--port", &port]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("does not exist"), "{err}");
}
