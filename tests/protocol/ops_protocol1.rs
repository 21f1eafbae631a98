//! The bus operations in Protocol 1.0, against the simulator's XM430-W350s set to
//! Protocol Type 1 (the X330 models speak 2.0 only): what the operations do differently
//! in 1.0 (the model number read from the table, one-byte addresses, per-ID scans).

use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::{Client, DriverError, Protocol};
use tendon::ops::{self, OpsError};
use tendon::sim::{SimBus, VirtualServo};

const BAUD: u32 = 1_000_000;

/// XM430-W350s on `ids` answering Protocol 1.0 at 1 Mbit/s, all else as shipped.
fn client(ids: &[u8]) -> Client<SimBus> {
    let mut bus = SimBus::new(BAUD);
    for &id in ids {
        let mut s = VirtualServo::new(Model::Xm430W350, id);
        s.configure("baud_rate", 3).unwrap();
        s.configure("protocol_type", 1).unwrap();
        bus.add_servo(s).unwrap();
    }
    Client::new(bus, Protocol::V1)
}

#[test]
fn identify_reads_the_model_number_a_protocol1_ping_does_not_carry() {
    let mut c = client(&[3]);
    let ping = c.ping(3).unwrap();
    assert_eq!(ping.model_number, None, "a 1.0 status packet has no data");
    let identity = ops::identify(&mut c, 3).unwrap();
    assert_eq!(
        (identity.model, identity.model_number, identity.firmware_version),
        (Some(Model::Xm430W350), 1020, 52)
    );
}

#[test]
fn a_protocol1_scan_pings_each_id_and_names_the_models() {
    let mut c = client(&[4, 1]);
    let found = ops::scan(&mut c, 0..=6, &[1_000_000]).unwrap().found;
    let seen: Vec<(u8, &str)> =
        found.iter().map(|f| (f.identity.id, f.identity.model.unwrap().name())).collect();
    assert_eq!(seen, vec![(1, "XM430-W350"), (4, "XM430-W350")]);
    // One ping per ID (a silent ID is not retried), then a read of each model number.
    assert_eq!(c.transport().packets_heard(), 7 + 2);
}

#[test]
fn items_by_name_and_a_dump_within_one_byte_addresses() {
    let mut c = client(&[2]);
    ops::write_named(&mut c, 2, "goal_position", "180deg").unwrap();
    assert_eq!(ops::read_named(&mut c, 2, "goal_position").unwrap().raw, 2048);
    let err = ops::write_named(&mut c, 2, "goal_current", "5A").unwrap_err();
    assert!(matches!(err, OpsError::OutOfRange { register: "goal_current", .. }), "{err:?}");
    let dump = ops::dump(&mut c, 2).unwrap();
    assert!(dump.rows.iter().all(|(r, _)| r.end() <= 256));
    assert!(dump.rows.iter().any(|(r, raw)| r.name == "goal_position" && *raw == 2048));
    let unreachable: Vec<&str> = dump.unreachable.iter().map(|r| r.name).collect();
    assert!(
        unreachable.contains(&"indirect_data_56") && !unreachable.contains(&"goal_position"),
        "{unreachable:?}"
    );
    assert_eq!(dump.rows.len() + dump.unreachable.len(), Model::Xm430W350.table().len());
    // An address beyond 255 cannot be put in a 1.0 packet: refused before sending.
    let sent = c.transport().packets_heard();
    assert!(matches!(c.read_bytes(2, 600, 1), Err(DriverError::Invalid { .. })));
    assert_eq!(c.transport().packets_heard(), sent);
}
