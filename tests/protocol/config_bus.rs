//! Servo configuration against the simulated bus: apply then diff, refusals, dry runs,
//! pull round trips, ID and baud changes. The truth is read from the virtual servos.

use crate::support::paths::repo_path;

use std::path::Path;

use crate::support::tampered::{Tamper, Tampered};
use tendon::bus::{Transport, TransportError};
use tendon::config::bus::{
    apply, change_id, diff, pull, AddressChange, ApplyOptions, Presence, ServoOutcome,
};
use tendon::config::ServoConfigFile;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::packet::{self, Decode};
use tendon::dynamixel::status::StatusError;
use tendon::dynamixel::{Client, Protocol};
use tendon::sim::SimBus;

const WRITE: u8 = 0x03;
/// Protocol 2.0 error number: Data Range Error.
const DATA_RANGE: u8 = 0x04;

fn finger_config() -> ServoConfigFile {
    ServoConfigFile::load(&repo_path("firmware-config/test-finger.ron")).unwrap()
}

/// A filter that counts Write instructions and can make one servo refuse writes at one
/// address with a Data Range error, as a servo whose firmware takes a narrower range would.
#[derive(Default)]
struct Filtered {
    refuse: Option<(u8, u16)>,
    writes_seen: usize,
}

impl Tamper for Filtered {
    fn write(&mut self, _: &mut SimBus, bytes: &[u8], inject: &mut Vec<u8>) -> Result<bool, TransportError> {
        let mut params = Vec::new();
        if let Decode::Packet(info) = packet::decode(bytes, &mut params) {
            if info.instruction == WRITE {
                self.writes_seen += 1;
                let address = u16::from_le_bytes([params[0], params[1]]);
                if self.refuse == Some((info.id, address)) {
                    packet::encode_status(info.id, DATA_RANGE, &[], inject);
                    return Ok(false);
                }
            }
        }
        Ok(true)
    }
}

fn client_on(ids: std::ops::RangeInclusive<u8>) -> Client<Tampered<Filtered>> {
    let bus = SimBus::with_servos(1_000_000, Model::Xc330T288, ids).unwrap();
    Client::new(Tampered::new(bus, Filtered::default()), Protocol::V2)
}

/// Every configuration register of every servo, as the virtual servos hold them.
fn snapshot(client: &mut Client<Tampered<Filtered>>, ids: &[u8]) -> Vec<Vec<u8>> {
    ids.iter()
        .map(|&id| client.transport_mut().bus.servo_mut(id).unwrap().memory()[7..116].to_vec())
        .collect()
}

#[test]
fn apply_then_diff_shows_no_difference() {
    let file = finger_config();
    let mut client = client_on(1..=5);
    // Servo 2 has torque on: EEPROM needs it off, and it must come back on.
    client.write_at::<u8>(2, 64, 1).unwrap();
    let before = diff(&mut client, &file).unwrap();
    assert!(before.iter().all(|d| matches!(d.presence, Presence::Found { .. })));
    let op = before[0].registers.iter().find(|r| r.register.name == "operating_mode").unwrap();
    assert_eq!(
        (op.wanted_shown.as_str(), op.actual_shown.as_str()),
        ("CurrentBasedPosition (raw 5)", "Position (raw 3)")
    );
    let cl = before[0].registers.iter().find(|r| r.register.name == "return_delay_time").unwrap();
    assert_eq!(cl.actual_shown, "500 µs (raw 250)");

    let report = apply(&mut client, &file, &ApplyOptions::default()).unwrap();
    assert!(report.ok(), "{report:#?}");
    assert!(
        report
            .servos
            .iter()
            .all(|s| matches!(&s.outcome, ServoOutcome::Applied { writes } if writes.len() >= 4)),
        "{report:#?}"
    );
    let s2 = report.servos.iter().find(|s| s.id == 2).unwrap();
    assert_eq!((s2.torque_before, s2.torque_after), (Some(true), Some(true)));
    assert_eq!(report.servos[0].torque_after, Some(false));

    let after = diff(&mut client, &file).unwrap();
    assert!(after.iter().all(|d| d.matches()), "{after:#?}");
    for id in 1..=5u8 {
        let servo = client.transport_mut().bus.servo_mut(id).unwrap();
        assert_eq!(servo.register_value("operating_mode"), Some(5), "servo {id}");
        assert_eq!(servo.register_value("return_delay_time"), Some(0), "servo {id}");
        assert_eq!(servo.register_value("bus_watchdog"), Some(5), "servo {id}");
        assert_eq!(servo.torque_enabled(), id == 2, "servo {id}");
    }
    // A second apply has nothing to write.
    let writes_before = client.transport().writes_seen;
    let again = apply(&mut client, &file, &ApplyOptions::default()).unwrap();
    assert!(again.ok());
    assert_eq!(again.writes_made(), 0);
    assert_eq!(client.transport().writes_seen, writes_before, "nothing differs, nothing written");
}

#[test]
fn a_refused_value_is_reported_and_every_servo_is_left_as_it_was() {
    let file = finger_config();
    let mut client = client_on(1..=5);
    client.write_at::<u8>(3, 64, 1).unwrap();
    let ids = [1, 2, 3, 4, 5];
    let before = snapshot(&mut client, &ids);
    // Servo 3 refuses its Current Limit (address 38).
    client.transport_mut().refuse = Some((3, 38));
    let report = apply(&mut client, &file, &ApplyOptions::default()).unwrap();
    assert!(!report.ok());
    let s3 = report.servos.iter().find(|s| s.id == 3).unwrap();
    match &s3.outcome {
        ServoOutcome::Refused { register, raw, shown, error, status, restored, not_restored } => {
            assert_eq!((*register, *raw), ("current_limit", 500));
            assert_eq!(shown, "500 mA (raw 500)");
            assert_eq!(*status, Some(StatusError::DataRange));
            // The one wording check of the refusal: the report names the servo, the address and why.
            assert_eq!(
                error,
                "ID 3 refused Write at address 38: data range error (0x04): value outside the item's range"
            );
            assert!(
                restored.contains(&"operating_mode") && restored.contains(&"return_delay_time"),
                "{restored:?}"
            );
            assert!(not_restored.is_empty());
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(s3.torque_after, Some(true), "torque restored on the refusing servo");
    for s in &report.servos {
        match s.id {
            1 | 2 => assert!(
                matches!(s.outcome, ServoOutcome::RolledBack { writes_undone, .. } if writes_undone > 0),
                "{s:?}"
            ),
            4 | 5 => assert_eq!(s.outcome, ServoOutcome::Skipped),
            _ => {}
        }
    }
    let after = snapshot(&mut client, &ids);
    assert_eq!(after, before, "every servo's configuration registers as before");
    assert!(client.transport_mut().bus.servo(3).unwrap().torque_enabled());
}

#[test]
fn keep_going_applies_the_others_and_restores_the_refusing_servo() {
    let file = finger_config();
    let mut client = client_on(1..=5);
    let before3 = snapshot(&mut client, &[3]);
    client.transport_mut().refuse = Some((3, 38));
    let options = ApplyOptions { keep_going: true, ..ApplyOptions::default() };
    let report = apply(&mut client, &file, &options).unwrap();
    assert!(matches!(report.servos[2].outcome, ServoOutcome::Refused { register: "current_limit", .. }));
    assert_eq!(snapshot(&mut client, &[3]), before3);
    client.transport_mut().refuse = None;
    let d = diff(&mut client, &file).unwrap();
    for s in &d {
        assert_eq!(s.matches(), s.id != 3, "servo {}: {:?}", s.id, s.registers);
    }
}

#[test]
fn dry_run_writes_nothing() {
    let file = finger_config();
    let mut client = client_on(1..=5);
    let before = snapshot(&mut client, &[1, 2, 3, 4, 5]);
    let options = ApplyOptions { dry_run: true, ..ApplyOptions::default() };
    let report = apply(&mut client, &file, &options).unwrap();
    assert_eq!(client.transport().writes_seen, 0);
    assert_eq!(snapshot(&mut client, &[1, 2, 3, 4, 5]), before);
    for s in &report.servos {
        let ServoOutcome::WouldWrite { writes } = &s.outcome else { panic!("{s:?}") };
        let op = writes.iter().find(|w| w.register.name == "operating_mode").unwrap();
        assert_eq!((op.before_raw, op.raw), (3, 5));
    }
}

#[test]
fn pull_then_apply_round_trips() {
    let file = finger_config();
    let mut a = client_on(1..=5);
    assert!(apply(&mut a, &file, &ApplyOptions::default()).unwrap().ok());
    // Make the servos differ from each other and from the file.
    a.write_at::<u8>(4, 64, 0).unwrap();
    a.write_at::<u16>(4, 38, 300).unwrap();
    a.write_at::<u16>(2, 84, 1200).unwrap();
    a.write_at::<u8>(5, 98, 10).unwrap();
    let (pulled, skipped) = pull(&mut a, "test-finger", 0..=20).unwrap();
    assert!(skipped.is_empty(), "{skipped:?}");
    assert_eq!(pulled.servos.len(), 5);
    assert_eq!(pulled.servo(4).unwrap().current_limit_ma, 300.0);
    assert_eq!(pulled.servo(2).unwrap().gains.position_p, 1200);
    assert_eq!(pulled.servo(5).unwrap().bus_watchdog_ms, 200);
    // The pulled file is a valid file, as text too.
    let text = pulled.to_text().unwrap();
    let reparsed = ServoConfigFile::parse(&text, Path::new("pulled.ron")).unwrap();
    assert_eq!(reparsed, pulled);
    assert!(diff(&mut a, &reparsed).unwrap().iter().all(|d| d.matches()));

    let mut b = client_on(1..=5);
    assert!(apply(&mut b, &reparsed, &ApplyOptions::default()).unwrap().ok());
    assert!(diff(&mut b, &reparsed).unwrap().iter().all(|d| d.matches()));
    let (again, _) = pull(&mut b, "test-finger", 0..=20).unwrap();
    assert_eq!(again, pulled);
}

#[test]
fn an_id_change_never_lands_on_an_id_that_answers() {
    let mut client = client_on(1..=3);
    let taken = change_id(&mut client, 1, 2).unwrap();
    assert!(
        matches!(taken, AddressChange::IdTaken { from: 1, to: 2, model_number: Some(1220) }),
        "{taken:?}"
    );
    assert_eq!(client.transport().writes_seen, 0);
    assert!(client.transport().bus.servo(1).is_some());
    assert_eq!(change_id(&mut client, 9, 10).unwrap(), AddressChange::IdNotFound { from: 9 });
    assert_eq!(change_id(&mut client, 1, 7).unwrap(), AddressChange::IdChanged { from: 1, to: 7 });
    assert!(client.ping(7).is_ok());
    assert!(client.ping(1).is_err());

    // Through apply: the change comes first, then the file's servo is found at its new ID.
    let mut file = finger_config();
    file.servos.truncate(1);
    file.servos[0].id = 9;
    let options = ApplyOptions { id_changes: vec![(7, 9)], ..ApplyOptions::default() };
    let report = apply(&mut client, &file, &options).unwrap();
    assert!(report.ok(), "{report:#?}");
    assert!(client.transport_mut().bus.servo_mut(9).unwrap().register_value("operating_mode") == Some(5));
    let refused =
        apply(&mut client, &file, &ApplyOptions { id_changes: vec![(2, 3)], ..ApplyOptions::default() })
            .unwrap();
    assert!(!refused.ok());
    assert!(matches!(refused.address_changes[0], AddressChange::IdTaken { .. }));
    assert!(refused.servos.iter().all(|s| s.outcome == ServoOutcome::Skipped));
}

#[test]
fn a_baud_change_is_confirmed_at_the_new_baud() {
    let mut file = finger_config();
    file.servos.truncate(2);
    file.servos[1].baud = 2_000_000;
    let mut client = client_on(1..=2);
    let report = apply(&mut client, &file, &ApplyOptions::default()).unwrap();
    assert!(report.ok(), "{report:#?}");
    assert_eq!(
        report.baud_changes,
        vec![AddressChange::BaudChanged { id: 2, from: 1_000_000, to: 2_000_000 }]
    );
    assert_eq!(client.transport().bus.servo(2).unwrap().baud_bps(), 2_000_000);
    assert_eq!(client.transport().baud_rate(), 1_000_000, "the port is back at the others' baud");
    assert!(client.ping(2).is_err());
    client.transport_mut().set_baud_rate(2_000_000).unwrap();
    assert!(client.ping(2).is_ok());
    // At the new baud, servo 2 is as configured; diff sees the baud as matching.
    let d = diff(&mut client, &file).unwrap();
    assert!(d[1].matches(), "{:?}", d[1]);
    assert_eq!(d[0].presence, Presence::Missing);

    // A servo that refuses the baud write stays where it was, and says so.
    let mut client = client_on(1..=1);
    client.transport_mut().refuse = Some((1, 8));
    let mut one = finger_config();
    one.servos.truncate(1);
    one.servos[0].baud = 3_000_000;
    let report = apply(&mut client, &one, &ApplyOptions::default()).unwrap();
    assert_eq!(
        report.baud_changes,
        vec![AddressChange::BaudNotConfirmed { id: 1, from: 1_000_000, to: 3_000_000, answers_at_old: true }]
    );
    assert!(!report.ok());
}

#[test]
fn a_missing_or_wrong_servo_stops_apply_before_anything_is_written() {
    let file = finger_config();
    // Servo 5 is absent and servo 4 is an XL330 where the file says XC330.
    let mut bus = SimBus::with_servos(1_000_000, Model::Xc330T288, 1..=3).unwrap();
    let mut xl = tendon::sim::VirtualServo::new(Model::Xl330M288, 4);
    xl.configure("baud_rate", 3).unwrap(); // 1 Mbps (it ships at 57600)
    bus.add_servo(xl).unwrap();
    let mut client = Client::new(Tampered::new(bus, Filtered::default()), Protocol::V2);
    let report = apply(&mut client, &file, &ApplyOptions::default()).unwrap();
    assert!(!report.ok());
    assert_eq!(client.transport().writes_seen, 0);
    assert_eq!(report.servos[4].outcome, ServoOutcome::Missing);
    assert!(
        matches!(
        &report.servos[3].outcome,
        ServoOutcome::WrongModel { expected, found_model_number: Some(1200) } if expected == "XC330-T288"
        ),
        "{:?}",
        report.servos[3]
    );
    assert!(report.servos[..3].iter().all(|s| s.outcome == ServoOutcome::Skipped));
    let d = diff(&mut client, &file).unwrap();
    assert_eq!(d[4].presence, Presence::Missing);
    assert!(!d[3].matches());
}
