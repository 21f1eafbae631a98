//! The real driver (`tendon::dynamixel::Client`) and the bus operations behind the CLI
//! (`tendon::ops`) against the in-process simulator (`tendon::sim::SimBus`), through
//! the real codec on both sides: what a controller sees of a bus of servos, checked
//! against the simulator's hidden truth.

use std::time::Duration;

use crate::support::tampered::{Tamper, Tampered};
use tendon::bus::{Instant, Transport, TransportError};
use tendon::dynamixel::control_table::{self as ct, ControlTableError, Model};
use tendon::dynamixel::instructions::{
    BulkReadEntry, ClearKind, FastSyncRead, ResetMode, Response, SyncReadData, SyncWrite,
};
use tendon::dynamixel::packet;
use tendon::dynamixel::status::StatusError;
use tendon::dynamixel::{Client, ClientConfig, DriverError, Protocol, ProtocolError};
use tendon::ops::{self, OpsError};
use tendon::sim::faults::{Fault, FaultInjector};
use tendon::sim::{Scenario, SimBus, VirtualServo};

const BAUD: u32 = 1_000_000;
const GOAL_POSITION: u16 = 116;
const PRESENT_POSITION: u16 = 132;
const TORQUE_ENABLE: u16 = 64;
const OPERATING_MODE: u16 = 11;

/// A servo at 1 Mbit/s (they ship at 57600) with return delay 0.
fn servo(model: Model, id: u8) -> VirtualServo {
    let mut s = VirtualServo::new(model, id);
    s.configure("baud_rate", 3).unwrap();
    s.configure("return_delay_time", 0).unwrap();
    s
}

/// XC330-T288s on `ids`, return delay 0, at 1 Mbit/s.
fn bus_with(ids: impl IntoIterator<Item = u8>) -> SimBus {
    let mut bus = SimBus::new(BAUD);
    for id in ids {
        bus.add_servo(servo(Model::Xc330T288, id)).unwrap();
    }
    bus
}

fn client(bus: SimBus) -> Client<SimBus> {
    Client::with_config(bus, ClientConfig { return_delay_us: 0, ..ClientConfig::default() })
}

/// The simulator's own view of an item, without going over the bus.
fn truth(client: &mut Client<SimBus>, id: u8, name: &str) -> i64 {
    client.transport_mut().servo_mut(id).unwrap().register_value(name).unwrap()
}

fn settle(client: &mut Client<SimBus>, d: Duration) {
    client.transport_mut().sleep(d);
}

#[test]
fn ping_names_model_and_firmware() {
    let mut bus = SimBus::new(BAUD);
    bus.add_servo(servo(Model::Xm430W350, 3)).unwrap();
    let mut c = client(bus);
    let reply = c.ping(3).unwrap();
    assert_eq!((reply.id, reply.model_number, reply.firmware_version), (3, Some(1020), Some(52)));
    assert!(!reply.alert);
    let identity = ops::identify(&mut c, 3).unwrap();
    assert_eq!(identity.model, Some(Model::Xm430W350));
    assert_eq!(identity.model_name(), "XM430-W350");
}

#[test]
fn scan_lists_every_servo_in_id_order_with_its_model() {
    let mut bus = SimBus::new(BAUD);
    for (id, model) in
        [(15, Model::Xm430W350), (2, Model::Xl330M288), (7, Model::Xc330T288), (1, Model::Xc330T288)]
    {
        bus.add_servo(servo(model, id)).unwrap();
    }
    let mut c = client(bus);
    let found = c.scan(0..=252).unwrap();
    let ids: Vec<u8> = found.iter().map(|r| r.id).collect();
    assert_eq!(ids, vec![1, 2, 7, 15]);
    let models: Vec<Option<u16>> = found.iter().map(|r| r.model_number).collect();
    assert_eq!(models, vec![Some(1220), Some(1200), Some(1220), Some(1020)]);
    let narrow = c.scan(2..=7).unwrap();
    assert_eq!(narrow.iter().map(|r| r.id).collect::<Vec<_>>(), vec![2, 7], "only the range asked for");
}

#[test]
fn a_scan_over_several_baud_rates_finds_each_servo_at_its_own() {
    let mut bus = bus_with([1, 4]);
    let mut slow = servo(Model::Xl330M288, 9);
    slow.configure("baud_rate", 1).unwrap(); // 57600
    bus.add_servo(slow).unwrap();
    let mut c = client(bus);
    // 0 bit/s stands for a rate the port refuses: skipped and reported, not fatal.
    let report = ops::scan(&mut c, 0..=252, &[57_600, 0, 1_000_000]).unwrap();
    assert_eq!(report.unsupported_bauds, vec![0]);
    let found = report.found;
    let seen: Vec<(u8, u32, &str)> =
        found.iter().map(|f| (f.identity.id, f.baud, f.identity.model.unwrap().name())).collect();
    assert_eq!(
        seen,
        vec![(9, 57_600, "XL330-M288"), (1, 1_000_000, "XC330-T288"), (4, 1_000_000, "XC330-T288")]
    );
    assert_eq!(c.transport().baud_rate(), BAUD, "the transport is back at its own rate");
}

#[test]
fn read_and_write_by_name_with_units() {
    let mut c = client(bus_with([1]));
    ops::write_named(&mut c, 1, "torque_enable", "1").unwrap();
    let w = ops::write_named(&mut c, 1, "goal_position", "90deg").unwrap();
    assert!(w.acknowledged);
    assert_eq!((w.plan.register.address, w.plan.raw), (GOAL_POSITION, 1024));
    assert_eq!(truth(&mut c, 1, "goal_position"), 1024, "the servo holds what was written");
    settle(&mut c, Duration::from_secs(1));
    let r = ops::read_named(&mut c, 1, "present_position").unwrap();
    assert!((r.raw - 1024).abs() <= 2, "reached the goal: {}", r.raw);
    assert_eq!(r.raw, truth(&mut c, 1, "present_position"));
    assert!(r.value_text().ends_with('°'), "{}", r.value_text());
    ops::write_named(&mut c, 1, "goal_current", "300mA").unwrap();
    assert_eq!(truth(&mut c, 1, "goal_current"), 300);
    let r = ops::read_named(&mut c, 1, "goal_current").unwrap();
    assert_eq!((r.raw, r.value_text().as_str()), (300, "0.3 A"));
    let raw = ops::read_address(&mut c, 1, GOAL_POSITION, Some(4)).unwrap();
    assert_eq!(raw.bytes, vec![0x00, 0x04, 0x00, 0x00]);
    let by_item = ops::read_address(&mut c, 1, PRESENT_POSITION, None).unwrap();
    assert_eq!(by_item.register.map(|r| r.name), Some("present_position"));
    assert!(matches!(
        ops::read_address(&mut c, 1, 133, None),
        Err(OpsError::LengthNeeded { address: 133, .. })
    ));
}

#[test]
fn sync_write_then_fast_sync_read_of_sixteen_servos() {
    let ids: Vec<u8> = (1..=16).collect();
    let mut c = client(bus_with(ids.clone()));
    let torque: Vec<(u8, [u8; 1])> = ids.iter().map(|&id| (id, [1])).collect();
    c.sync_write(TORQUE_ENABLE, &torque).unwrap();
    let goals: Vec<(u8, [u8; 4])> = ids.iter().map(|&id| (id, (100 * i32::from(id)).to_le_bytes())).collect();
    c.sync_write(GOAL_POSITION, &goals).unwrap();
    for &id in &ids {
        assert_eq!(truth(&mut c, id, "goal_position"), 100 * i64::from(id), "ID {id} got its own goal");
    }
    settle(&mut c, Duration::from_secs(1));
    let data = c.fast_sync_read(PRESENT_POSITION, 4, &ids).unwrap();
    assert!(data.is_complete());
    assert_eq!(data.ids(), &ids[..]);
    for (index, &id) in ids.iter().enumerate() {
        let seen = i64::from(data.i32_at(index, 0).unwrap());
        assert!((seen - 100 * i64::from(id)).abs() <= 2, "ID {id} at {seen}");
        assert_eq!(
            seen,
            truth(&mut c, id, "present_position"),
            "ID {id}: the reply is the servo's own value"
        );
    }
    // The plain Sync Read agrees, in request order whatever that order is.
    let reversed: Vec<u8> = ids.iter().rev().copied().collect();
    let slow = c.sync_read(PRESENT_POSITION, 4, &reversed).unwrap();
    for (index, &id) in reversed.iter().enumerate() {
        assert_eq!(slow.i32_at(index, 0), data.i32_at(usize::from(id - 1), 0));
    }
}

#[test]
fn bulk_read_takes_a_different_item_from_each_servo() {
    let mut c = client(bus_with([1, 2, 3]));
    c.write_at::<u32>(2, GOAL_POSITION, 777).unwrap();
    let reads = [
        BulkReadEntry { id: 3, address: 0, len: 2 },
        BulkReadEntry { id: 2, address: GOAL_POSITION, len: 4 },
        BulkReadEntry { id: 1, address: 146, len: 1 },
    ];
    let replies = c.bulk_read(&reads).unwrap();
    let ids: Vec<u8> = replies.iter().map(|r| r.id).collect();
    assert_eq!(ids, vec![3, 2, 1], "in the order asked");
    assert_eq!(replies[0].data, 1220u16.to_le_bytes());
    assert_eq!(replies[1].data, 777u32.to_le_bytes());
    assert_eq!(i64::from(replies[2].data[0]), truth(&mut c, 1, "present_temperature"));
    let fast = c.fast_bulk_read(&reads).unwrap();
    assert_eq!(
        fast.iter().map(|r| r.data.clone()).collect::<Vec<_>>(),
        replies.iter().map(|r| r.data.clone()).collect::<Vec<_>>()
    );
}

#[test]
fn reg_write_waits_for_action() {
    let mut c = client(bus_with([1, 2]));
    for id in [1, 2] {
        c.write_at::<u8>(id, TORQUE_ENABLE, 1).unwrap();
        c.reg_write(id, GOAL_POSITION, &(500 * i32::from(id)).to_le_bytes()).unwrap();
    }
    assert_eq!(truth(&mut c, 1, "goal_position"), 0, "registered, not applied");
    assert_eq!(c.read_at::<u8>(1, 69).unwrap().value, 1, "Registered Instruction says so");
    c.action(packet::BROADCAST_ID).unwrap();
    assert_eq!((truth(&mut c, 1, "goal_position"), truth(&mut c, 2, "goal_position")), (500, 1000));
    assert_eq!(c.read_at::<u8>(1, 69).unwrap().value, 0);
    let err = c.action(1).unwrap_err();
    assert!(
        matches!(err, DriverError::Status { id: 1, error: StatusError::Instruction, .. }),
        "an Action with nothing registered: {err}"
    );
}

#[test]
fn reboot_turns_torque_off_and_restores_ram_but_keeps_eeprom() {
    let mut c = client(bus_with([1]));
    ops::write_named(&mut c, 1, "operating_mode", "5").unwrap();
    ops::write_named(&mut c, 1, "torque_enable", "1").unwrap();
    ops::write_named(&mut c, 1, "goal_current", "200mA").unwrap();
    assert!(c.transport().servo(1).unwrap().torque_enabled());
    c.reboot(1).unwrap();
    assert!(!c.transport().servo(1).unwrap().torque_enabled());
    settle(&mut c, Duration::from_millis(10));
    assert_eq!(ops::read_named(&mut c, 1, "torque_enable").unwrap().raw, 0);
    assert_eq!(ops::read_named(&mut c, 1, "goal_current").unwrap().raw, 910, "RAM back to its default");
    assert_eq!(ops::read_named(&mut c, 1, "operating_mode").unwrap().raw, 5, "EEPROM kept");
}

#[test]
fn factory_reset_modes_keep_what_they_say() {
    let configured = |id: u8| {
        let mut s = servo(Model::Xc330T288, id);
        s.configure("baud_rate", 3).unwrap();
        s.configure("operating_mode", 4).unwrap();
        s
    };
    let mut bus = SimBus::new(BAUD);
    for id in [5, 6, 7] {
        bus.add_servo(configured(id)).unwrap();
    }
    let mut c = client(bus);

    c.factory_reset(5, ResetMode::KeepIdAndBaud).unwrap();
    assert_eq!(ops::read_named(&mut c, 5, "operating_mode").unwrap().raw, 3, "EEPROM back to the factory's");
    assert_eq!(ops::read_named(&mut c, 5, "return_delay_time").unwrap().raw, 250);
    c.config_mut().return_delay_us = 500;

    c.factory_reset(6, ResetMode::KeepId).unwrap();
    assert!(matches!(c.ping(6), Err(DriverError::NoReply { id: 6, .. })), "now at 57600 bit/s");
    c.transport_mut().set_baud_rate(57_600).unwrap();
    assert_eq!(c.ping(6).unwrap().id, 6, "same ID at the factory baud rate");

    c.transport_mut().set_baud_rate(BAUD).unwrap();
    c.factory_reset(7, ResetMode::All).unwrap();
    c.transport_mut().set_baud_rate(57_600).unwrap();
    let found = c.scan(0..=252).unwrap();
    let at_57600: Vec<u8> = found.iter().map(|r| r.id).collect();
    assert_eq!(at_57600, vec![1, 6], "ID 7 is ID 1 now, beside ID 6");
    assert!(
        matches!(c.factory_reset(packet::BROADCAST_ID, ResetMode::All), Err(DriverError::Invalid { .. })),
        "a broadcast reset of everything would put every servo on ID 1"
    );
}

#[test]
fn clear_resets_the_multi_turn_count() {
    let mut c = client(bus_with([1]));
    ops::write_named(&mut c, 1, "operating_mode", "4").unwrap();
    ops::write_named(&mut c, 1, "torque_enable", "1").unwrap();
    ops::write_named(&mut c, 1, "goal_position", "2.5rev").unwrap();
    settle(&mut c, Duration::from_secs(3));
    let before = ops::read_named(&mut c, 1, "present_position").unwrap().raw;
    assert!((before - 10_240).abs() <= 3, "two and a half turns: {before}");
    c.clear(1, ClearKind::MultiTurn).unwrap();
    let after = ops::read_named(&mut c, 1, "present_position").unwrap().raw;
    assert!((0..4096).contains(&after), "within one turn after Clear: {after}");
    assert!((after - before.rem_euclid(4096)).abs() <= 3, "same place on the turn: {after} vs {before}");
}

#[test]
fn an_eeprom_write_with_torque_on_is_refused_with_the_access_error() {
    let mut c = client(bus_with([1]));
    c.write_at::<u8>(1, TORQUE_ENABLE, 1).unwrap();
    let err = c.write_at::<u8>(1, OPERATING_MODE, 4).unwrap_err();
    assert!(
        matches!(err, DriverError::Status { id: 1, address: Some(11), error: StatusError::Access, .. }),
        "{err}"
    );
    let err = ops::write_named(&mut c, 1, "operating_mode", "4").unwrap_err();
    assert!(
        matches!(
            err,
            OpsError::EepromLocked {
                id: 1,
                register: "operating_mode",
                source: DriverError::Status { error: StatusError::Access, .. }
            }
        ),
        "{err:?}"
    );
    assert_eq!(truth(&mut c, 1, "operating_mode"), 3, "nothing changed");
    c.write_at::<u8>(1, TORQUE_ENABLE, 0).unwrap();
    ops::write_named(&mut c, 1, "operating_mode", "4").unwrap();
    assert_eq!(truth(&mut c, 1, "operating_mode"), 4);
}

#[test]
fn out_of_range_unknown_and_read_only_are_refused_before_the_write() {
    let mut c = client(bus_with([1]));
    let heard = |c: &Client<SimBus>| c.transport().packets_heard();
    type Case = (&'static str, &'static str, fn(&OpsError) -> bool);
    let cases: [Case; 6] = [
        ("goal_current", "2A", |e| matches!(e, OpsError::OutOfRange { register: "goal_current", .. })),
        ("goal_position", "2000rev", |e| matches!(e, OpsError::OutOfRange { register: "goal_position", .. })),
        (
            "goal_positon",
            "1",
            |e| matches!(e, OpsError::Table(ControlTableError::UnknownRegister { name, .. }) if name == "goal_positon"),
        ),
        ("present_position", "1", |e| matches!(e, OpsError::ReadOnly { register: "present_position", .. })),
        ("operating_mode", "2", |e| {
            matches!(e, OpsError::NotAllowed { register: "operating_mode", raw: 2, .. })
        }),
        // An unknown unit has no variant of its own: a bad value whose reason names the unit.
        (
            "goal_position",
            "90 degrees",
            |e| matches!(e, OpsError::BadValue { register: "goal_position", text, .. } if text == "90 degrees"),
        ),
    ];
    for (name, value, is_expected) in cases {
        let before = heard(&c);
        let err = ops::write_named(&mut c, 1, name, value).unwrap_err();
        assert!(is_expected(&err), "{name} {value}: {err:?}");
        assert_eq!(heard(&c) - before, 1, "{name} {value}: only the ping that named the model went out");
    }
    assert_eq!(truth(&mut c, 1, "goal_current"), 910);
    // The limit item bounds the goal too: read, compared, not sent.
    c.write_at::<u16>(1, 38, 500).unwrap(); // Current Limit 500 mA
    let before = heard(&c);
    let err = ops::write_named(&mut c, 1, "goal_current", "600mA").unwrap_err();
    assert!(matches!(err, OpsError::BeyondLimit { limit_raw: 500, raw: 600, .. }), "{err}");
    assert_eq!(heard(&c) - before, 3, "a ping, the read of the status return level and of current_limit");
    // Had it been sent, the servo would have refused it.
    let err = c.write_at::<u16>(1, 102, 600).unwrap_err();
    assert!(matches!(err, DriverError::Status { error: StatusError::DataLimit, .. }), "{err}");
    let err = c.write_at::<u16>(1, 102, 2000).unwrap_err();
    assert!(matches!(err, DriverError::Status { error: StatusError::DataRange, .. }), "{err}");
}

#[test]
fn a_missing_servo_is_named_with_id_port_and_baud() {
    let mut c = client(bus_with([1]));
    let err = c.ping(9).unwrap_err();
    let DriverError::NoReply { id, ref port, baud, attempts, .. } = err else { panic!("{err}") };
    assert_eq!((id, port.as_str(), baud, attempts), (9, "sim", BAUD, 3));
    let err = ops::read_named(&mut c, 9, "present_position").unwrap_err();
    assert!(matches!(err, OpsError::Driver(DriverError::NoReply { id: 9, baud: BAUD, .. })), "{err}");
    // A servo that hears but never answers looks the same.
    let mut bus = bus_with([1, 2]);
    bus.set_faults(FaultInjector::new(0, vec![Fault::NoReply { id: 2 }]));
    let mut c = client(bus);
    assert!(matches!(c.read_at::<u32>(2, PRESENT_POSITION), Err(DriverError::NoReply { id: 2, .. })));
    assert_eq!(c.read_at::<u32>(1, PRESENT_POSITION).unwrap().value, 0);
    let err = c.fast_sync_read(PRESENT_POSITION, 4, &[1, 2]).unwrap_err();
    assert!(matches!(err, DriverError::FastReplyIncomplete { missing_id: 2, received: 1, .. }), "{err}");
}

/// A line that puts `garbage` before the first bytes of every reply, or flips a bit in the
/// reply byte at `flip`: line noise and corruption, deterministically.
#[derive(Default)]
struct Noisy {
    garbage: Vec<u8>,
    flip: Option<usize>,
    offset: usize,
}

impl Tamper for Noisy {
    fn write(&mut self, _: &mut SimBus, _: &[u8], inject: &mut Vec<u8>) -> Result<bool, TransportError> {
        inject.clone_from(&self.garbage);
        self.offset = 0;
        Ok(true)
    }
    fn read(&mut self, bus: &mut SimBus, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        let n = bus.read(buf, deadline)?;
        if let Some(at) = self.flip {
            if (self.offset..self.offset + n).contains(&at) {
                buf[at - self.offset] ^= 0x10;
            }
        }
        self.offset += n;
        Ok(n)
    }
}

#[test]
fn garbage_on_the_line_then_a_good_reply_is_read() {
    // Noise with a false header and a status-looking fragment in it.
    let garbage = vec![0x00, 0x13, 0xFF, 0xFF, 0xFD, 0x00, 0x01, 0xFF, 0xFF, 0x7E];
    let noisy = Tampered::new(bus_with([1]), Noisy { garbage, ..Noisy::default() });
    let mut c = Client::new(noisy, Protocol::V2);
    c.write_at::<u32>(1, GOAL_POSITION, 3000).unwrap();
    assert_eq!(c.read_at::<u32>(1, GOAL_POSITION).unwrap().value, 3000);
    assert_eq!(c.ping(1).unwrap().model_number, Some(1220));
    // Noise on the way to the servos: they skip it and answer the packet after it.
    c.transport_mut().garbage.clear();
    c.transport_mut().write_all(&[0xFF, 0x00, 0xFD, 0xFF, 0xFF]).unwrap();
    assert_eq!(c.read_at::<u32>(1, GOAL_POSITION).unwrap().value, 3000);
}

#[test]
fn a_corrupted_reply_is_reported_as_a_crc_failure_never_taken_as_data() {
    // The first data byte of a Read reply.
    let noisy = Tampered::new(bus_with([1]), Noisy { flip: Some(9), ..Noisy::default() });
    let mut c = Client::with_config(noisy, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    let err = c.read_at::<u32>(1, GOAL_POSITION).unwrap_err();
    let DriverError::BadCrc { id, claimed, computed, .. } = err else { panic!("{err}") };
    assert_eq!(id, 1);
    assert_ne!(claimed, computed);
    c.transport_mut().flip = None;
    assert_eq!(c.read_at::<u32>(1, GOAL_POSITION).unwrap().value, 0, "the next clean reply is read");
}

#[test]
fn injected_bit_flips_give_crc_errors_or_true_values_and_nothing_else() {
    let mut bus = bus_with([1]);
    bus.set_faults(FaultInjector::new(11, vec![Fault::CorruptBits { probability: 0.3 }]));
    let mut c = Client::with_config(bus, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    let mut bad_crc = 0;
    let mut good = 0;
    for _ in 0..200 {
        match c.read_at::<u16>(1, 0) {
            Ok(r) => {
                assert_eq!(r.value, 1220, "a reply taken as data is the true model number");
                good += 1;
            }
            Err(DriverError::BadCrc { id: 1, .. }) => bad_crc += 1,
            Err(DriverError::NoReply { .. } | DriverError::WrongId { .. }) => {}
            Err(e) => panic!("unexpected: {e}"),
        }
    }
    let counts = c.transport().faults().counts();
    assert!(counts.corrupted_replies > 0 && counts.corrupted_requests > 0, "{counts:?}");
    assert!(bad_crc > 0, "corrupted replies are reported as CRC failures ({counts:?})");
    assert!(good > 100, "{good} clean exchanges of 200");
}

#[test]
fn retries_recover_from_dropped_bytes() {
    let run = |retries: u32| {
        let mut bus = bus_with([1, 2]);
        bus.set_faults(FaultInjector::new(5, vec![Fault::DropBytes { probability: 0.01 }]));
        let mut c =
            Client::with_config(bus, ClientConfig { read_retries: retries, ..ClientConfig::default() });
        let mut failures = 0;
        for i in 0..300 {
            let id = 1 + (i % 2) as u8;
            match c.read_at::<u16>(id, 0) {
                Ok(r) => assert_eq!(r.value, 1220),
                Err(e) => {
                    assert!(e.is_transient(), "{e}");
                    failures += 1;
                }
            }
        }
        (failures, c.transport().faults().counts().dropped_bytes)
    };
    let (without, dropped) = run(0);
    assert!(without > 0 && dropped > 0, "bytes were lost ({dropped}) and reads failed ({without})");
    let (with, dropped) = run(3);
    assert!(dropped > 0);
    assert_eq!(with, 0, "three retries recover every read ({dropped} bytes dropped)");
}

#[test]
fn the_present_current_read_carries_the_springs_hidden_torque() {
    let scenario = Scenario::parse(
        r#"(
            name: "spring",
            servos: [(id: 1, model: "XC330-T288", settings: {"return_delay_time": 0, "operating_mode": 5})],
            springs: [(id: 1, stiffness_nm_per_rad: 0.25)],
        )"#,
        "spring scenario",
    )
    .unwrap();
    let mut c = client(scenario.build_bus().unwrap());
    ops::write_named(&mut c, 1, "torque_enable", "1").unwrap();
    let kt = Model::Xc330T288.motor().torque_constant_nm_per_a();
    for goal in ["90deg", "180deg", "-120deg"] {
        ops::write_named(&mut c, 1, "goal_position", goal).unwrap();
        settle(&mut c, Duration::from_secs(2));
        let current = ops::read_named(&mut c, 1, "present_current").unwrap();
        let position = ops::read_named(&mut c, 1, "present_position").unwrap();
        let current_a = current.register.to_si(current.raw);
        let angle_rad = position.register.to_si(position.raw);
        // The controller's view: the motor's torque balances the spring at the angle it reads.
        let hidden_load = c.transport().servo(1).unwrap().load_torque_nm();
        let lsb_nm = Model::Xc330T288.current_a_per_lsb() * kt;
        assert!(
            (current_a * kt + hidden_load).abs() <= 5.0 * lsb_nm,
            "{goal}: {current_a} A x {kt} N·m/A against the plant's {hidden_load} N·m"
        );
        assert!((hidden_load + 0.25 * angle_rad).abs() < 0.005, "{goal}: the spring at the angle read");
        assert!((current_a * kt - 0.25 * angle_rad).abs() < 0.01, "{goal}: current and position agree");
    }
}

#[test]
fn dump_reads_every_item_as_the_servo_holds_it() {
    let mut bus = SimBus::new(BAUD);
    bus.add_servo(servo(Model::Xm430W350, 2)).unwrap();
    let mut c = client(bus);
    c.write_at::<u32>(2, GOAL_POSITION, 1234).unwrap();
    let dump = ops::dump(&mut c, 2).unwrap();
    let table = Model::Xm430W350.table();
    assert_eq!(dump.rows.len(), table.len(), "every item of the XM430's table");
    assert!(dump.unreachable.is_empty());
    let memory = c.transport_mut().servo_mut(2).unwrap().memory().to_vec();
    for (register, raw) in &dump.rows {
        if register.name.starts_with("present_") || register.name == "realtime_tick" {
            continue; // measured, moves on
        }
        let start = usize::from(register.address);
        assert_eq!(
            *raw,
            register.decode(&memory[start..start + usize::from(register.size)]),
            "{}",
            register.name
        );
    }
    let gp = dump.rows.iter().find(|(r, _)| r.name == "goal_position").unwrap();
    assert_eq!(gp.1, 1234);
    let text = ops::table::dump_table(&dump).to_string();
    assert!(text.lines().any(|l| l.contains("indirect_data_56")), "the second indirect block is there");
}

#[test]
fn writing_the_id_moves_the_servo_to_it() {
    let mut c = client(bus_with([1]));
    ops::write_named(&mut c, 1, "id", "42").unwrap();
    assert!(matches!(c.ping(1), Err(DriverError::NoReply { .. })));
    assert_eq!(ops::identify(&mut c, 42).unwrap().model, Some(Model::Xc330T288));
}

#[test]
fn reboot_loses_the_multi_turn_count() {
    let mut c = client(bus_with([1]));
    ops::write_named(&mut c, 1, "operating_mode", "4").unwrap();
    ops::write_named(&mut c, 1, "torque_enable", "1").unwrap();
    ops::write_named(&mut c, 1, "goal_position", "-1.25rev").unwrap();
    settle(&mut c, Duration::from_secs(2));
    let before = ops::read_named(&mut c, 1, "present_position").unwrap().raw;
    assert!((before + 5120).abs() <= 3, "a turn and a quarter back: {before}");
    c.reboot(1).unwrap();
    settle(&mut c, Duration::from_millis(10));
    let after = ops::read_named(&mut c, 1, "present_position").unwrap().raw;
    assert!((0..4096).contains(&after), "the revolution count starts again at power-on: {after}");
    assert!((after - before.rem_euclid(4096)).abs() <= 3, "same place on the turn: {after} vs {before}");
}

#[test]
fn values_that_contain_the_header_pattern_survive_stuffing_both_ways() {
    let mut c = client(bus_with([1, 2]));
    for id in [1, 2] {
        ops::write_named(&mut c, id, "operating_mode", "4").unwrap();
    }
    // -131073 is FF FF FD FF on the wire: the write is stuffed by the driver, the
    // status packet by the servo, and the fast reply is not stuffed at all.
    ops::write_named(&mut c, 1, "goal_position", "-131073").unwrap();
    assert!(c.last_sent().windows(4).any(|w| w == [0xFF, 0xFF, 0xFD, 0xFD]), "{:02X?}", c.last_sent());
    assert_eq!(truth(&mut c, 1, "goal_position"), -131_073);
    assert_eq!(ops::read_named(&mut c, 1, "goal_position").unwrap().raw, -131_073);
    c.sync_write(GOAL_POSITION, &[(2, (-131_073i32).to_le_bytes())]).unwrap();
    let data = c.fast_sync_read(GOAL_POSITION, 4, &[1, 2]).unwrap();
    assert_eq!((data.i32_at(0, 0), data.i32_at(1, 0)), (Some(-131_073), Some(-131_073)));
    let data = c.sync_read(GOAL_POSITION, 4, &[2, 1]).unwrap();
    assert_eq!((data.i32_at(0, 0), data.i32_at(1, 0)), (Some(-131_073), Some(-131_073)));
}

#[test]
fn a_latched_overload_is_an_alert_on_every_reply_until_reboot() {
    let scenario = Scenario::parse(
        r#"(
            name: "stall",
            servos: [(id: 1, model: "XC330-T288", settings: {"return_delay_time": 0, "operating_mode": 5})],
            springs: [(id: 1, stop_min_rad: -0.5, stop_max_rad: 0.5)],
        )"#,
        "stall scenario",
    )
    .unwrap();
    let mut c = client(scenario.build_bus().unwrap());
    ops::write_named(&mut c, 1, "torque_enable", "1").unwrap();
    ops::write_named(&mut c, 1, "goal_position", "180deg").unwrap();
    settle(&mut c, Duration::from_secs(3));
    let identity = ops::identify(&mut c, 1).unwrap();
    assert!(identity.alert, "the ping carries the alert");
    let status = ops::read_named(&mut c, 1, "hardware_error_status").unwrap();
    assert!(status.alert, "a read succeeds, with the alert flag");
    assert_eq!(status.raw, 0x20, "overload: {}", status.value_text());
    assert_eq!(
        ops::read_named(&mut c, 1, "torque_enable").unwrap().raw,
        0,
        "torque dropped by the Shutdown mask"
    );
    c.reboot(1).unwrap();
    settle(&mut c, Duration::from_millis(10));
    let status = ops::read_named(&mut c, 1, "hardware_error_status").unwrap();
    assert_eq!((status.raw, status.alert), (0, false), "Reboot clears it");
}

#[test]
fn a_scan_finds_servos_at_the_shipped_return_delay_up_to_id_252() {
    let mut bus = SimBus::new(BAUD);
    for id in [252, 3, 100, 101, 102] {
        let mut s = VirtualServo::new(Model::Xl330M288, id);
        s.configure("baud_rate", 3).unwrap(); // return delay left at 250 (500 µs)
        bus.add_servo(s).unwrap();
    }
    let mut c = Client::new(bus, Protocol::V2);
    let found = ops::scan(&mut c, 0..=252, &[BAUD]).unwrap().found;
    let ids: Vec<u8> = found.iter().map(|f| f.identity.id).collect();
    assert_eq!(ids, vec![3, 100, 101, 102, 252]);
    assert_eq!(c.scan(101..=102).unwrap().len(), 2);
}

#[test]
fn writes_follow_the_servos_status_return_level() {
    let mut c = client(bus_with([1, 2]));
    let set_level = |c: &mut Client<SimBus>, id: u8, level: i64| {
        c.transport_mut().servo_mut(id).unwrap().configure("status_return_level", level).unwrap();
    };
    set_level(&mut c, 1, 1); // reads answered, writes not
    let before = c.transport().packets_heard();
    let w = ops::write_named(&mut c, 1, "goal_position", "45deg").unwrap();
    assert!(!w.acknowledged, "no status was awaited");
    assert_eq!(truth(&mut c, 1, "goal_position"), 512);
    // Ping, the level, Operating Mode and the two position limits, then one Write: no retries.
    assert_eq!(c.transport().packets_heard() - before, 6);
    assert_eq!(ops::read_named(&mut c, 1, "goal_position").unwrap().raw, 512);

    set_level(&mut c, 2, 0); // only pings answered
    let w = ops::write_named(&mut c, 2, "goal_position", "90deg").unwrap();
    assert!(!w.acknowledged);
    assert_eq!(truth(&mut c, 2, "goal_position"), 1024);
    let err = ops::read_named(&mut c, 2, "goal_position").unwrap_err();
    assert!(
        matches!(err, OpsError::PingOnly { id: 2, source: DriverError::NoReply { id: 2, .. } }),
        "{err:?}"
    );
    assert_eq!(c.config().status_return_level, tendon::dynamixel::instructions::ReplyLevel::All, "restored");
}

#[test]
fn a_late_reply_to_an_earlier_read_is_not_taken_for_the_next_one() {
    // Return Delay Time 500 µs on both sides.
    let bus = SimBus::with_servos(BAUD, Model::Xc330T288, [6]).unwrap();
    let mut c = Client::with_config(bus, ClientConfig { read_retries: 0, ..ClientConfig::default() });
    // The 1-byte reply misses its deadline and lands while the 4-byte read is in flight.
    c.transport_mut()
        .set_faults(FaultInjector::new(1, vec![Fault::LateReplies { probability: 1.0, delay_us: 2600 }]));
    assert!(matches!(c.read_at::<u8>(6, TORQUE_ENABLE), Err(DriverError::NoReply { id: 6, .. })));
    c.transport_mut().set_faults(FaultInjector::default());
    let goal = c.read_at::<i32>(6, GOAL_POSITION).unwrap();
    assert_eq!(goal.value as i64, truth(&mut c, 6, "goal_position"));
    assert_eq!(c.stale_replies(), 1, "the late reply was seen and skipped");
    assert_eq!(c.transport().packets_heard(), 2, "answered without a retry");
}

#[test]
fn a_tripped_watchdog_reads_as_tripped_and_a_refused_goal_says_how_to_clear_it() {
    let mut c = client(bus_with([1]));
    ops::write_named(&mut c, 1, "bus_watchdog", "100ms").unwrap();
    ops::write_named(&mut c, 1, "torque_enable", "1").unwrap();
    // Nothing heard for longer than the watchdog: it trips.
    settle(&mut c, Duration::from_millis(300));
    let r = ops::read_named(&mut c, 1, "bus_watchdog").unwrap();
    assert_eq!(r.raw, -1);
    assert!(r.value_text().starts_with("tripped"), "{}", r.value_text());
    let err = ops::write_named(&mut c, 1, "goal_position", "90deg").unwrap_err();
    assert!(matches!(err, OpsError::WatchdogTripped { id: 1, register: "goal_position", .. }), "{err}");
    // The one check of the bus operations' wording: the refusal says how to clear the trip.
    assert!(err.to_string().contains("tendon write 1 bus_watchdog 0"), "{err}");
    // Cleared, the same goal is taken.
    ops::write_named(&mut c, 1, "bus_watchdog", "0").unwrap();
    ops::write_named(&mut c, 1, "goal_position", "90deg").unwrap();
    // A goal out of its limit with the watchdog fine is still the servo's own refusal.
    assert!(!matches!(
        ops::write_named(&mut c, 1, "goal_current", "5A"),
        Err(OpsError::WatchdogTripped { .. })
    ));
}

/// The typed sync calls: each servo's value goes out as the item's own type and comes back
/// as it (sign and width kept), in request order, the plain and the fast read agreeing.
#[test]
fn typed_sync_write_and_read_round_trip_each_servos_value() {
    let ids = [3u8, 1, 2];
    let mut c = client(bus_with(ids));
    // Extended Position mode: goals beyond one turn and below zero.
    c.sync_write_reg(ct::OPERATING_MODE, &[(3, 4), (1, 4), (2, 4)]).unwrap();
    let goals = [(3u8, -131_073i32), (1, 1_000_000), (2, 7)];
    c.sync_write_reg(ct::GOAL_POSITION, &goals).unwrap();
    let currents = [(3u8, -300i16), (1, 0), (2, 450)];
    c.sync_write_reg(ct::GOAL_CURRENT, &currents).unwrap();
    for (&(id, goal), &(_, current)) in goals.iter().zip(&currents) {
        assert_eq!(truth(&mut c, id, "goal_position"), i64::from(goal), "ID {id}'s goal position");
        assert_eq!(truth(&mut c, id, "goal_current"), i64::from(current), "ID {id}'s goal current");
    }
    let read = c.sync_read_reg(ct::GOAL_POSITION, &ids).unwrap();
    assert_eq!(read.iter().map(|r| (r.id, r.value)).collect::<Vec<_>>(), goals);
    let fast = c.fast_sync_read_reg(ct::GOAL_CURRENT, &ids).unwrap();
    assert_eq!(fast.iter().map(|r| (r.id, r.value)).collect::<Vec<_>>(), currents);
    assert!(read.iter().all(|r| !r.alert) && fast.iter().all(|r| !r.alert));
}

/// One read of neighbouring items (the control loop's current, velocity and position),
/// each taken out as its type; an item the read did not cover is `None`, not a guess.
#[test]
fn items_are_taken_out_of_a_block_read_by_their_constants() {
    let ids = [1u8, 2];
    let mut c = client(bus_with(ids));
    c.sync_write_reg(ct::TORQUE_ENABLE, &[(1, 1), (2, 1)]).unwrap();
    c.sync_write_reg(ct::GOAL_POSITION, &[(1, 1000), (2, 3000)]).unwrap();
    settle(&mut c, Duration::from_secs(1));
    let len = ct::PRESENT_POSITION.end() - ct::PRESENT_CURRENT.address();
    let mut block = SyncReadData::new();
    c.sync_read_into(&FastSyncRead { address: ct::PRESENT_CURRENT.address(), len, ids: &ids }, &mut block)
        .unwrap();
    for (k, &id) in ids.iter().enumerate() {
        let position = block.value(k, ct::PRESENT_POSITION).unwrap();
        assert_eq!(i64::from(position), truth(&mut c, id, "present_position"), "ID {id}");
        assert_eq!(
            block.value(k, ct::PRESENT_CURRENT).map(i64::from),
            Some(truth(&mut c, id, "present_current"))
        );
        assert_eq!(
            block.value(k, ct::PRESENT_VELOCITY).map(i64::from),
            Some(truth(&mut c, id, "present_velocity"))
        );
        assert_eq!(block.value(k, ct::PRESENT_TEMPERATURE), None, "after the block");
        assert_eq!(block.value(k, ct::GOAL_POSITION), None, "before the block");
    }
    let positions: Vec<(u8, i32)> = block.values(ct::PRESENT_POSITION).map(|r| (r.id, r.value)).collect();
    assert!((positions[0].1 - 1000).abs() <= 2 && (positions[1].1 - 3000).abs() <= 2, "{positions:?}");
    // Half an item is not an item: Present Velocity's last two bytes are past this read.
    let short = c.sync_read(ct::PRESENT_CURRENT.address(), 4, &ids).unwrap();
    assert_eq!(
        (short.value(0, ct::PRESENT_CURRENT).is_some(), short.value(0, ct::PRESENT_VELOCITY)),
        (true, None)
    );
    // Bulk Read: a different item from each servo, taken out by the same constants.
    let entries = [BulkReadEntry::of(1, ct::PRESENT_POSITION), BulkReadEntry::of(2, ct::GOAL_POSITION)];
    let replies = c.bulk_read(&entries).unwrap();
    assert_eq!(replies[0].value(ct::PRESENT_POSITION), Some(positions[0].1));
    assert_eq!(replies[1].value(ct::GOAL_POSITION), Some(3000));
    assert_eq!(replies[1].value(ct::PRESENT_POSITION), None);
}

/// Bad IDs and unequal sizes are refused with the variant that says which, before a byte
/// goes on the bus.
#[test]
fn typed_sync_calls_refuse_bad_ids_and_sizes_before_sending() {
    let mut c = client(bus_with([1, 2]));
    let refused = |result: Result<(), DriverError>| match result {
        Err(DriverError::Invalid { source, .. }) => source,
        other => panic!("not refused: {other:?}"),
    };
    let dropped = |result: Result<Vec<Response<i32>>, DriverError>| refused(result.map(drop));
    assert!(matches!(
        refused(c.sync_write_reg(ct::GOAL_POSITION, &[(1, 5), (1, 6)])),
        ProtocolError::DuplicateId { id: 1, .. }
    ));
    assert!(matches!(
        refused(c.sync_write_reg(ct::LED, &[(1, 1), (253, 1)])),
        ProtocolError::IdOutOfRange { id: 253 }
    ));
    assert!(matches!(refused(c.sync_write_reg::<u8>(ct::LED, &[])), ProtocolError::Empty { .. }));
    assert!(matches!(dropped(c.sync_read_reg(ct::PRESENT_POSITION, &[])), ProtocolError::Empty { .. }));
    assert!(matches!(
        dropped(c.fast_sync_read_reg(ct::PRESENT_POSITION, &[1, 254])),
        ProtocolError::IdOutOfRange { id: 254 }
    ));
    assert!(matches!(
        refused(c.sync_write(ct::GOAL_POSITION.address(), &[(1, vec![0u8; 4]), (2, vec![0; 2])])),
        ProtocolError::UnequalLength { id: 2, expected: 4, actual: 2, .. }
    ));
    // Both requests of a cycle are checked before either goes out.
    let mut out = SyncReadData::new();
    let read = FastSyncRead { address: ct::PRESENT_POSITION.address(), len: 4, ids: &[1, 2] };
    let goals = [(1u8, 5i32), (2, 5), (1, 6)];
    assert!(matches!(
        refused(c.sync_write_fast_sync_read_into(&SyncWrite::of(ct::GOAL_POSITION, &goals), &read, &mut out)),
        ProtocolError::DuplicateId { id: 1, .. }
    ));
    assert_eq!(c.transport().packets_heard(), 0, "nothing reached the bus");
}

/// A servo that does not answer a typed sync read is named, with the port.
#[test]
fn a_typed_sync_read_names_the_servo_that_did_not_answer() {
    let mut bus = bus_with([1, 2, 3]);
    bus.set_faults(FaultInjector::new(0, vec![Fault::NoReply { id: 2 }]));
    let mut c = client(bus);
    let port = c.transport().name().to_string();
    match c.sync_read_reg(ct::PRESENT_POSITION, &[1, 2, 3]) {
        Err(DriverError::NoReply { id: 2, port: p, .. }) => assert_eq!(p, port),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        c.fast_sync_read_reg(ct::PRESENT_POSITION, &[1, 2, 3]),
        Err(DriverError::FastReplyIncomplete { missing_id: 2, .. })
    ));
    assert_eq!(c.sync_read_reg(ct::PRESENT_POSITION, &[3, 1]).unwrap().len(), 2);
}
