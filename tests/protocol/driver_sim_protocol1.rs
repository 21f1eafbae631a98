//! The driver speaking Protocol 1.0 to simulated X-series servos set to Protocol Type 1:
//! ping, scan, reads and writes by address, Reg Write/Action, Sync Write, Bulk Read,
//! refusals as 1.0 error bits, hardware bits, a missing servo, garbage, and a bus that
//! carries both protocols at once.

use crate::support::paths::repo_path;

use std::time::Duration;

use crate::support::tampered::{Tamper, Tampered};
use tendon::bus::{wire_time, Transport, TransportError};
use tendon::dynamixel::control_table::regs as addr;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::instructions::{BulkReadEntry, ResetMode};
use tendon::dynamixel::protocol1::{self, Decode1};
use tendon::dynamixel::{Client, DriverError, Protocol};
use tendon::sim::faults::{Fault, FaultInjector};
use tendon::sim::{Scenario, SimBus, VirtualServo};

const BAUD: u32 = 1_000_000;
/// LED (RAM, one byte).
const LED: u16 = 65;
const STATUS_RETURN_LEVEL: u16 = 68;
const SECONDARY_ID: u16 = 12;

/// An XM430-W350 on `id` at 1 Mbit/s answering `protocol`, all else as shipped
/// (Return Delay Time 500 µs).
fn servo(id: u8, protocol: u8) -> VirtualServo {
    let mut s = VirtualServo::new(Model::Xm430W350, id);
    s.configure("baud_rate", 3).unwrap();
    s.configure("protocol_type", i64::from(protocol)).unwrap();
    s
}

fn bus_v1(ids: &[u8]) -> SimBus {
    let mut bus = SimBus::new(BAUD);
    for &id in ids {
        bus.add_servo(servo(id, 1)).unwrap();
    }
    bus
}

fn client(ids: &[u8]) -> Client<SimBus> {
    Client::new(bus_v1(ids), Protocol::V1)
}

fn refused_bits(result: Result<impl std::fmt::Debug, DriverError>) -> u8 {
    match result {
        Err(DriverError::Status1 { error, .. }) => error.0,
        other => panic!("expected a 1.0 refusal, got {other:?}"),
    }
}

#[test]
fn ping_answers_in_1_0_with_the_wire_time_and_return_delay() {
    let mut c = client(&[1]);
    let before = c.transport().now();
    let reply = c.ping(1).unwrap();
    assert_eq!((reply.id, reply.alert, reply.model_number, reply.firmware_version), (1, false, None, None));
    // FF FF 01 02 01 FB out, 500 µs return delay, FF FF 01 02 00 FC back.
    assert_eq!(
        c.transport().now() - before,
        wire_time(6, BAUD) + Duration::from_micros(500) + wire_time(6, BAUD)
    );
    assert_eq!(c.last_sent(), [0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB]);
}

#[test]
fn scan_lists_the_servos_in_the_range_in_id_order() {
    let mut c = client(&[9, 2, 5, 14]);
    let ids: Vec<u8> = c.scan(0..=10).unwrap().iter().map(|r| r.id).collect();
    assert_eq!(ids, [2, 5, 9]);
}

#[test]
fn read_and_write_by_address_reach_the_control_table() {
    let mut c = client(&[1]);
    assert_eq!(c.read(1, addr::MODEL_NUMBER).unwrap().value, 1020);
    let before = c.transport().now();
    assert_eq!(c.read(1, addr::RETURN_DELAY_TIME).unwrap().value, 250);
    // Read: 8 bytes out, 500 µs, 7 bytes back (one data byte).
    assert_eq!(c.transport().now() - before, wire_time(8 + 7, BAUD) + Duration::from_micros(500));

    assert!(c.write(1, addr::TORQUE_ENABLE, 1).unwrap().is_some());
    c.write(1, addr::GOAL_POSITION, 3000).unwrap();
    c.transport_mut().sleep(Duration::from_secs(2));
    let present = c.read(1, addr::PRESENT_POSITION).unwrap().value;
    assert!((present - 3000).abs() <= 20, "present position {present}");
    assert_eq!(c.transport_mut().servo_mut(1).unwrap().register_value("goal_position"), Some(3000));
}

#[test]
fn reg_write_waits_for_action() {
    let mut c = client(&[1, 2]);
    c.write(1, addr::TORQUE_ENABLE, 1).unwrap();
    c.reg_write(1, addr::GOAL_POSITION.address(), &2500u32.to_le_bytes()).unwrap();
    assert_eq!(c.read(1, addr::REGISTERED_INSTRUCTION).unwrap().value, 1);
    assert_ne!(c.read(1, addr::GOAL_POSITION).unwrap().value, 2500);
    // A broadcast Action: executed by all, answered by none.
    assert_eq!(c.action(0xFE).unwrap(), None);
    assert_eq!(c.read(1, addr::GOAL_POSITION).unwrap().value, 2500);
    assert_eq!(c.read(1, addr::REGISTERED_INSTRUCTION).unwrap().value, 0);
    // Action with nothing registered: the instruction bit.
    let bits = refused_bits(c.action(2));
    assert_eq!(bits, protocol1::Status1Error::INSTRUCTION);
}

#[test]
fn sync_write_sets_each_listed_servo() {
    let mut c = client(&[1, 2, 3]);
    let writes = [(1u8, 1000u32.to_le_bytes()), (3, 3000u32.to_le_bytes())];
    c.sync_write(addr::GOAL_POSITION.address(), &writes).unwrap();
    let bus = c.transport_mut();
    assert_eq!(bus.servo_mut(1).unwrap().register_value("goal_position"), Some(1000));
    assert_eq!(bus.servo_mut(3).unwrap().register_value("goal_position"), Some(3000));
    let untouched = bus.servo(2).unwrap().model().table().register("goal_position").unwrap().default;
    assert_eq!(bus.servo_mut(2).unwrap().register_value("goal_position"), Some(untouched));
}

#[test]
fn bulk_read_replies_in_the_order_asked() {
    let mut c = client(&[1, 2, 3]);
    c.write(2, addr::RETURN_DELAY_TIME, 10).unwrap();
    let reads = [
        BulkReadEntry { id: 3, address: addr::MODEL_NUMBER.address(), len: 2 },
        BulkReadEntry { id: 1, address: addr::ID.address(), len: 1 },
        BulkReadEntry { id: 2, address: addr::RETURN_DELAY_TIME.address(), len: 1 },
    ];
    let before = c.transport().now();
    let replies = c.bulk_read(&reads).unwrap();
    let got: Vec<(u8, u16, Vec<u8>)> = replies.iter().map(|r| (r.id, r.address, r.data.clone())).collect();
    assert_eq!(got, [(3, 0, 1020u16.to_le_bytes().to_vec()), (1, 7, vec![1]), (2, 9, vec![10])]);
    // 16 bytes out; then each servo after the one before: 500 + 500 + 20 µs of return
    // delay and 8 + 7 + 7 bytes back.
    let expected = wire_time(16 + 8 + 7 + 7, BAUD) + Duration::from_micros(500 + 500 + 20);
    assert_eq!(c.transport().now() - before, expected);
}

#[test]
fn refusals_are_reported_as_1_0_error_bits_and_change_nothing() {
    let mut c = client(&[1]);
    // Return Delay Time is 0..=254.
    assert_eq!(refused_bits(c.write(1, addr::RETURN_DELAY_TIME, 255)), 0x08);
    assert_eq!(c.read(1, addr::RETURN_DELAY_TIME).unwrap().value, 250);
    // Read-only Model Number, half of a 4-byte item, a locked EEPROM: range too.
    assert_eq!(refused_bits(c.write(1, addr::MODEL_NUMBER, 7)), 0x08);
    assert_eq!(refused_bits(c.write_at::<u16>(1, addr::GOAL_POSITION.address(), 7)), 0x08);
    c.write(1, addr::TORQUE_ENABLE, 1).unwrap();
    assert_eq!(refused_bits(c.write(1, addr::OPERATING_MODE, 1)), 0x08);
    // A Goal Position past Max Position Limit: the angle limit bit.
    let err = c.write(1, addr::GOAL_POSITION, 5000).unwrap_err();
    assert!(matches!(err, DriverError::Status1 { id: 1, error, .. } if error.angle_limit()), "{err:?}");
    assert_eq!(refused_bits(Err::<(), _>(err)), 0x02);
    assert_ne!(c.read(1, addr::GOAL_POSITION).unwrap().value, 5000);
    // More than a 1.0 status packet can carry (LEN is one byte): refused, no data.
    assert_eq!(refused_bits(c.read_bytes(1, 0, 255)), 0x08);
}

#[test]
fn a_latched_hardware_error_sets_its_bit_but_the_data_still_come() {
    let mut c = client(&[1]);
    let s = c.transport_mut().servo_mut(1).unwrap();
    s.configure("shutdown", 0x35).unwrap(); // input voltage enabled
    s.set_supply_voltage(5.0);
    c.transport_mut().sleep(Duration::from_millis(5));
    let reply = c.read(1, addr::MODEL_NUMBER).unwrap();
    assert!(reply.alert, "the input voltage bit counts as 1.0's alert");
    assert_eq!(reply.value, 1020);
    assert_eq!(c.read_hardware_error_status(1).unwrap().0, 0x01);
    let ack = c.write_at::<u8>(1, LED, 1).unwrap().expect("acknowledged");
    assert!(ack.alert);
}

#[test]
fn a_ping_answered_with_the_input_voltage_bit_is_a_reply_not_an_echo() {
    // The reply, FF FF 01 02 01 FB, is the Ping itself byte for byte.
    for first_exchange in [true, false] {
        let mut c = client(&[1, 2]);
        if !first_exchange {
            c.ping(2).unwrap();
            assert_eq!(c.line_echoes(), Some(false), "learned from a plain reply");
        }
        let s = c.transport_mut().servo_mut(1).unwrap();
        s.configure("shutdown", 0x35).unwrap();
        s.set_supply_voltage(5.0);
        c.transport_mut().sleep(Duration::from_millis(5));
        let reply = c.ping(1).unwrap();
        assert_eq!((reply.id, reply.alert), (1, true), "first exchange: {first_exchange}");
        assert_eq!(c.last_sent(), [0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB]);
        assert_eq!(c.line_echoes(), Some(false));
        // A silent ID is still silent.
        assert!(matches!(c.ping(7), Err(DriverError::NoReply { id: 7, .. })));
    }
}

#[test]
fn a_missing_servo_is_named_with_id_port_and_baud() {
    let mut c = client(&[1]);
    let err = c.ping(7).unwrap_err();
    let DriverError::NoReply { id, ref port, baud, .. } = err else { panic!("{err:?}") };
    assert_eq!((id, port.as_str(), baud), (7, "sim", BAUD));
    // Reads of a missing servo fail the same way, after their retries.
    assert!(matches!(c.read(7, addr::ID), Err(DriverError::NoReply { id: 7, attempts: 3, .. })));
}

/// A line that delivers `garbage` before each reply.
struct Noisy {
    garbage: Vec<u8>,
}

impl Tamper for Noisy {
    fn write(&mut self, _: &mut SimBus, _: &[u8], inject: &mut Vec<u8>) -> Result<bool, TransportError> {
        inject.clone_from(&self.garbage);
        Ok(true)
    }
}

#[test]
fn garbage_before_a_reply_is_skipped() {
    // Noise, a false header claiming a long packet, and a packet with a bad checksum.
    for garbage in
        [vec![0x00, 0x13, 0xFF], vec![0xFF, 0xFF, 0x01, 0x09, 0x00], vec![0xFF, 0xFF, 0x01, 0x02, 0x00, 0x00]]
    {
        let mut c =
            Client::new(Tampered::new(bus_v1(&[1]), Noisy { garbage: garbage.clone() }), Protocol::V1);
        assert_eq!(c.read(1, addr::MODEL_NUMBER).unwrap().value, 1020, "after {garbage:02X?}");
        assert_eq!(c.ping(1).unwrap().id, 1);
    }
}

#[test]
fn garbage_on_the_line_is_ignored_by_the_servos() {
    let mut c = client(&[1]);
    // A 2.0 ping, stray bytes, and a 1.0 header with a bad checksum: none is for a 1.0 servo.
    let mut noise = Vec::new();
    tendon::dynamixel::packet::encode_instruction(1, 0x01, &[], &mut noise);
    noise.extend([0x00, 0xFF, 0x42, 0xFF, 0xFF, 0x01, 0x02, 0x01, 0x00]);
    c.transport_mut().write_all(&noise).unwrap();
    assert_eq!(c.read(1, addr::ID).unwrap().value, 1);
}

fn raw_exchange(bus: &mut SimBus, packet: &[u8]) -> Vec<u8> {
    bus.write_all(packet).unwrap();
    let deadline = bus.now() + Duration::from_millis(5);
    let mut buf = [0u8; 64];
    let mut got = Vec::new();
    loop {
        let n = bus.read(&mut buf, deadline).unwrap();
        if n == 0 {
            return got;
        }
        got.extend_from_slice(&buf[..n]);
    }
}

#[test]
fn a_bad_checksum_is_silent_or_answered_with_the_checksum_bit() {
    let mut bus = bus_v1(&[1]);
    let bad = [0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFA];
    assert!(raw_exchange(&mut bus, &bad).is_empty());
    bus.set_answer_crc_errors(true);
    let reply = raw_exchange(&mut bus, &bad);
    let mut params = Vec::new();
    let Decode1::Packet(p) = protocol1::decode(&reply, &mut params) else { panic!("{reply:02X?}") };
    assert_eq!((p.id, p.code, params.len()), (1, 0x10, 0));
    // The manual's vectors, byte for byte: ping, and read of a one-byte item.
    assert_eq!(
        raw_exchange(&mut bus, &[0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB]),
        [0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC]
    );
}

#[test]
fn instructions_1_0_lacks_get_the_instruction_bit() {
    let mut bus = bus_v1(&[1]);
    let mut reboot = Vec::new();
    protocol1::encode_instruction(1, 0x08, &[], &mut reboot).unwrap();
    let reply = raw_exchange(&mut bus, &reboot);
    let mut params = Vec::new();
    let Decode1::Packet(p) = protocol1::decode(&reply, &mut params) else { panic!("{reply:02X?}") };
    assert_eq!((p.id, p.code), (1, 0x40));
    // And the driver refuses to send the 2.0-only ones in 1.0 at all.
    let mut c = Client::new(bus, Protocol::V1);
    assert!(matches!(c.reboot(1), Err(DriverError::Invalid { .. })));
    assert!(matches!(c.sync_read(132, 4, &[1]), Err(DriverError::Invalid { .. })));
}

#[test]
fn a_1_0_reset_restores_the_factory_protocol() {
    let mut c = client(&[3]);
    c.write(3, addr::RETURN_DELAY_TIME, 0).unwrap();
    assert!(c.factory_reset(3, ResetMode::All).unwrap().is_some());
    let s = c.transport().servo(1).expect("the reset servo is ID 1 again");
    // ID 1, 57600 bit/s, Protocol Type 2: it no longer hears this bus or this protocol.
    assert_eq!((s.protocol(), s.baud_bps(), s.return_delay_ns()), (Protocol::V2, 57_600, 500_000));
    assert!(matches!(c.ping(3), Err(DriverError::NoReply { .. })));
    assert!(matches!(c.factory_reset(1, ResetMode::KeepId), Err(DriverError::Invalid { .. })));
}

const MIXED: &str = r#"(
    name: "mixed",
    baud: 1000000,
    servos: [
        (id: 1, model: "XM430-W350", protocol: 1),
        (id: 2, model: "XM430-W350", protocol: 1),
        (id: 3, model: "XC330-T288"),
        (id: 4, model: "XM430-W350", protocol: 2),
    ],
)"#;

#[test]
fn on_a_mixed_bus_each_protocol_sees_only_its_own_servos() {
    let bus = Scenario::parse(MIXED, "mixed.ron").unwrap().build_bus().unwrap();
    let mut v1 = Client::new(bus, Protocol::V1);
    let ids: Vec<u8> = v1.scan(0..=10).unwrap().iter().map(|r| r.id).collect();
    assert_eq!(ids, [1, 2]);
    assert!(matches!(v1.ping(3), Err(DriverError::NoReply { id: 3, .. })));
    // A 1.0 write to a 2.0 servo's ID goes nowhere.
    assert!(v1.write(4, addr::RETURN_DELAY_TIME, 0).is_err());

    let mut v2 = Client::new(v1.into_transport(), Protocol::V2);
    let found: Vec<(u8, Option<u16>)> =
        v2.scan(0..=10).unwrap().iter().map(|r| (r.id, r.model_number)).collect();
    assert_eq!(found, [(3, Some(1220)), (4, Some(1020))]);
    assert_eq!(v2.read(4, addr::RETURN_DELAY_TIME).unwrap().value, 250);
    assert!(matches!(v2.ping(1), Err(DriverError::NoReply { id: 1, .. })));

    // Servo 4 switched to 1.0 over 2.0: acknowledged in 2.0, then heard only in 1.0.
    assert!(v2.write(4, addr::PROTOCOL_TYPE, 1).unwrap().is_some());
    assert!(matches!(v2.ping(4), Err(DriverError::NoReply { .. })));
    // The X330 models answer 2.0 only: a range refusal, and it stays on 2.0.
    assert!(matches!(v2.write(3, addr::PROTOCOL_TYPE, 1), Err(DriverError::Status { id: 3, .. })));
    let mut v1 = Client::new(v2.into_transport(), Protocol::V1);
    let ids: Vec<u8> = v1.scan(0..=10).unwrap().iter().map(|r| r.id).collect();
    assert_eq!(ids, [1, 2, 4]);
    // A Bulk Read over the 1.0 servos; the 2.0 one in the list silences the rest.
    let reads = [
        BulkReadEntry { id: 4, address: addr::ID.address(), len: 1 },
        BulkReadEntry { id: 2, address: addr::ID.address(), len: 1 },
    ];
    let replies = v1.bulk_read(&reads).unwrap();
    assert_eq!(replies.iter().map(|r| r.data[0]).collect::<Vec<_>>(), [4, 2]);
    let reads = [
        BulkReadEntry { id: 3, address: addr::ID.address(), len: 1 },
        BulkReadEntry { id: 2, address: addr::ID.address(), len: 1 },
    ];
    assert!(matches!(v1.bulk_read(&reads), Err(DriverError::NoReply { id: 3, .. })));
}

#[test]
fn the_mixed_sample_scenario_splits_by_protocol() {
    let path = repo_path("sim/mixed-protocols.ron");
    let bus = Scenario::load(&path).unwrap().build_bus().unwrap();
    let mut v1 = Client::new(bus, Protocol::V1);
    let ids: Vec<u8> = v1.scan(0..=252).unwrap().iter().map(|r| r.id).collect();
    assert_eq!(ids, [1, 2]);
    let mut v2 = Client::new(v1.into_transport(), Protocol::V2);
    let ids: Vec<u8> = v2.scan(0..=252).unwrap().iter().map(|r| r.id).collect();
    assert_eq!(ids, [3, 4]);
}

#[test]
fn status_return_level_decides_what_is_answered() {
    let mut c = client(&[1]);
    // The write that lowers the level is itself answered at the new level: not at all.
    c.set_status_return_level(1).unwrap();
    assert_eq!(c.write_at::<u8>(1, STATUS_RETURN_LEVEL, 1).unwrap(), None);
    // Writes go unanswered (and the driver does not wait for them); reads and pings answer.
    assert_eq!(c.write(1, addr::RETURN_DELAY_TIME, 0).unwrap(), None);
    assert_eq!(c.read(1, addr::RETURN_DELAY_TIME).unwrap().value, 0);
    c.set_status_return_level(0).unwrap();
    assert_eq!(c.write_at::<u8>(1, STATUS_RETURN_LEVEL, 0).unwrap(), None);
    assert_eq!(c.ping(1).unwrap().id, 1);
    assert!(matches!(c.read(1, addr::ID), Err(DriverError::NotAnswered { .. })));
    // A client that still expects acknowledgements hears none.
    c.set_status_return_level(2).unwrap();
    assert!(matches!(c.write_at::<u8>(1, LED, 1), Err(DriverError::NoReply { id: 1, .. })));
    assert_eq!(c.transport_mut().servo_mut(1).unwrap().register_value("led"), Some(1));
}

#[test]
fn a_silent_servo_in_a_bulk_read_silences_the_ones_after_it() {
    let mut bus = bus_v1(&[1, 2, 3]);
    bus.set_faults(FaultInjector::new(7, vec![Fault::NoReply { id: 2 }]));
    let mut c = Client::new(bus, Protocol::V1);
    let reads: Vec<BulkReadEntry> =
        [1, 2, 3].iter().map(|&id| BulkReadEntry { id, address: addr::ID.address(), len: 1 }).collect();
    let err = c.bulk_read(&reads).unwrap_err();
    assert!(matches!(err, DriverError::NoReply { id: 2, .. }), "{err:?}");
    // It still executes what it is sent.
    c.write_at::<u8>(2, LED, 1).unwrap_err();
    assert_eq!(c.transport_mut().servo_mut(2).unwrap().register_value("led"), Some(1));
    assert_eq!(c.read(3, addr::ID).unwrap().value, 3);
}

#[test]
fn a_secondary_id_executes_silently_in_1_0_too() {
    let mut c = client(&[1, 2]);
    c.write_at::<u8>(2, SECONDARY_ID, 9).unwrap();
    assert!(matches!(c.write_at::<u8>(9, LED, 1), Err(DriverError::NoReply { id: 9, .. })));
    assert_eq!(c.read_at::<u8>(2, LED).unwrap().value, 1);
    assert_eq!(c.read_at::<u8>(1, LED).unwrap().value, 0);
    // EEPROM stays out of reach through it.
    let _ = c.write(9, addr::RETURN_DELAY_TIME, 0);
    assert_eq!(c.read(2, addr::RETURN_DELAY_TIME).unwrap().value, 250);
}
