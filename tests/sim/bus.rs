//! The in-process bus: who answers, in which order, and when, on the virtual clock;
//! garbage, missing servos, baud changes, faults, and the plant behind the spools.

use std::time::Duration;

use crate::support::packets::*;
use tendon::bus::Transport;
use tendon::dynamixel::control_table::regs as addr;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::packet;
use tendon::sim::faults::{Fault, FaultInjector};
use tendon::sim::servo::ServoPhysics;
use tendon::sim::{SimBus, SpringStop, SpringStopPlant};

const BAUD: u32 = 1_000_000;

#[test]
fn broadcast_ping_answers_in_id_order() {
    let mut bus = SimBus::new(BAUD);
    for (id, model) in [(5, Model::Xm430W350), (2, Model::Xl330M288), (9, Model::Xc330T288)] {
        bus.add_servo(servo(model, id)).unwrap();
    }
    let (got, elapsed) = exchange(&mut bus, 0xFE, PING, &[], WAIT);
    let ids: Vec<u8> = got.iter().map(|s| s.id).collect();
    assert_eq!(ids, vec![2, 5, 9]);
    let models: Vec<u16> = got.iter().map(|s| u16::from_le_bytes([s.data[0], s.data[1]])).collect();
    assert_eq!(models, vec![1200, 1020, 1220]);
    // Instruction 10 bytes, three replies of 14 bytes back to back (return delay 0).
    assert_eq!(elapsed, wire_time(10 + 3 * 14, BAUD));
}

#[test]
fn a_read_takes_exactly_the_wire_time_plus_the_return_delay() {
    let mut bus = bus_with(1);
    let (got, elapsed) = exchange_n(&mut bus, 1, READ, &[132, 0, 4, 0], 1, WAIT);
    assert_eq!(got.len(), 1);
    assert_eq!(elapsed, wire_time(14 + 15, BAUD));
    write(&mut bus, 1, addr::RETURN_DELAY_TIME.address(), &[250]);
    let (_, elapsed) = exchange_n(&mut bus, 1, READ, &[132, 0, 4, 0], 1, WAIT);
    assert_eq!(elapsed, wire_time(14 + 15, BAUD) + Duration::from_micros(500));
}

#[test]
fn sync_read_replies_in_the_order_asked_one_after_another() {
    let mut bus = bus_with(3);
    for id in 1..=3 {
        write(&mut bus, id, addr::RETURN_DELAY_TIME.address(), &[50]); // 100 µs each
    }
    let params = [132, 0, 4, 0, 3, 1, 2];
    let (got, elapsed) = exchange_n(&mut bus, 0xFE, SYNC_READ, &params, 3, WAIT);
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), vec![3, 1, 2]);
    // 14 + N instruction bytes, then N x (return delay + 15 bytes).
    let expect = wire_time(14 + 3, BAUD) + 3 * (Duration::from_micros(100) + wire_time(15, BAUD));
    assert_eq!(elapsed, expect);
}

#[test]
fn fast_sync_read_is_one_combined_reply_on_the_wire_time() {
    let mut bus = bus_with(3);
    for (id, goal) in [(1, 100i32), (2, 2000), (3, 4000)] {
        write(&mut bus, id, addr::TORQUE_ENABLE.address(), &[1]);
        write(&mut bus, id, addr::GOAL_POSITION.address(), &goal.to_le_bytes());
    }
    bus.sleep(Duration::from_secs(2));
    let params = [132, 0, 4, 0, 2, 3, 1];
    let (got, elapsed) = exchange_n(&mut bus, 0xFE, FAST_SYNC_READ, &params, 1, WAIT);
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].id, 0xFE);
    assert_eq!(elapsed, wire_time(14 + 3, BAUD) + wire_time(8 + 8 * 3, BAUD));
    // Blocks: [ERR][ID][4 data][CRC2], the last CRC is the packet's own.
    let body = &got[0].data;
    let blocks: Vec<(u8, i32)> =
        body.chunks(8).map(|b| (b[1], i32::from_le_bytes([b[2], b[3], b[4], b[5]]))).collect();
    assert_eq!(blocks.iter().map(|b| b.0).collect::<Vec<_>>(), vec![2, 3, 1]);
    for ((_, pos), goal) in blocks.iter().zip([2000, 4000, 100]) {
        assert!((pos - goal).abs() <= 3, "{pos} vs {goal}");
    }
}

#[test]
fn bulk_read_and_fast_bulk_read_follow_the_entries() {
    let mut bus = bus_with(2);
    // ID 2: present temperature (146, 1 byte); ID 1: present input voltage (144, 2).
    let params = [2, 146, 0, 1, 0, 1, 144, 0, 2, 0];
    let (got, _) = exchange_n(&mut bus, 0xFE, BULK_READ, &params, 2, WAIT);
    assert_eq!(
        got.iter().map(|s| (s.id, s.data.clone())).collect::<Vec<_>>(),
        vec![(2, vec![25]), (1, vec![111, 0])]
    );
    let (got, elapsed) = exchange_n(&mut bus, 0xFE, FAST_BULK_READ, &params, 1, WAIT);
    // [ERR ID temp CRC CRC][ERR ID volt volt]: the final CRC belongs to the packet.
    let body = &got[0].data;
    assert_eq!(body.len(), (2 + 1 + 2) + (2 + 2));
    assert_eq!((body[1], body[2], body[6], body[7]), (2, 25, 1, 111));
    assert_eq!(elapsed, wire_time(10 + 10, BAUD) + wire_time(8 + 5 + 6, BAUD));
}

#[test]
fn sync_write_and_bulk_write_are_silent_and_applied() {
    let mut bus = bus_with(3);
    let mut params = vec![65, 0, 1, 0];
    for id in [1, 3] {
        params.extend_from_slice(&[id, 1]);
    }
    let (got, _) = exchange(&mut bus, 0xFE, SYNC_WRITE, &params, WAIT);
    assert!(got.is_empty());
    let leds: Vec<u8> = (1..=3).map(|id| read(&mut bus, id, 65, 1).unwrap().data[0]).collect();
    assert_eq!(leds, vec![1, 0, 1]);
    let params = [2, 65, 0, 1, 0, 1, 3, 9, 0, 1, 0, 7];
    let (got, _) = exchange(&mut bus, 0xFE, BULK_WRITE, &params, WAIT);
    assert!(got.is_empty());
    assert_eq!(read(&mut bus, 2, 65, 1).unwrap().data, vec![1]);
    assert_eq!(bus.servo(3).unwrap().return_delay_ns(), 14_000);
}

#[test]
fn a_missing_servo_silences_the_rest_of_a_sync_chain() {
    let mut bus = bus_with(3);
    let (got, _) = exchange(&mut bus, 0xFE, SYNC_READ, &[132, 0, 4, 0, 1, 7, 2, 3], WAIT);
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), vec![1]);
    // The fast reply is cut after the present servo's block: its CRC still checks.
    let mut out = Vec::new();
    packet::encode_instruction(0xFE, FAST_SYNC_READ, &[132, 0, 4, 0, 1, 2, 7, 3], &mut out);
    bus.write_all(&out).unwrap();
    let deadline = bus.now() + WAIT;
    let mut wire = Vec::new();
    let mut buf = [0u8; 256];
    loop {
        let n = bus.read(&mut buf, deadline).unwrap();
        if n == 0 {
            break;
        }
        wire.extend_from_slice(&buf[..n]);
    }
    assert_eq!(wire.len(), 8 + 2 * 8, "header and two of four blocks");
    let len = u16::from_le_bytes([wire[5], wire[6]]);
    assert_eq!(usize::from(len), 1 + 4 * 8, "LEN still claims all four");
    let crc = tendon::dynamixel::crc::checksum(&wire[..wire.len() - 2]);
    assert_eq!(crc.to_le_bytes(), [wire[wire.len() - 2], wire[wire.len() - 1]], "running CRC of the prefix");
    assert_eq!(wire[8 + 8 + 1], 2, "second block is ID 2");
}

#[test]
fn garbage_is_ignored_and_the_next_packet_answered() {
    let mut bus = bus_with(1);
    let mut wire =
        vec![0x00, 0xFF, 0xFF, 0xFD, 0x13, 0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00];
    packet::encode_instruction(1, PING, &[], &mut wire);
    let (got, _) = exchange_until(&mut bus, &wire, 1, WAIT);
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].data, vec![0xC4, 0x04, 52]);
}

#[test]
fn a_bad_crc_is_dropped_silently_or_answered_when_asked() {
    let mut bus = bus_with(1);
    let mut wire = Vec::new();
    packet::encode_instruction(1, PING, &[], &mut wire);
    let last = wire.len() - 1;
    wire[last] ^= 0x01;
    assert!(exchange_raw(&mut bus, &wire, WAIT).0.is_empty());
    bus.set_answer_crc_errors(true);
    let (got, _) = exchange_raw(&mut bus, &wire, WAIT);
    assert_eq!((got[0].id, got[0].error), (1, 0x03));
}

#[test]
fn a_packet_split_by_a_long_gap_is_dropped() {
    let mut bus = bus_with(1);
    let mut wire = Vec::new();
    packet::encode_instruction(1, PING, &[], &mut wire);
    bus.write_all(&wire[..5]).unwrap();
    bus.sleep(Duration::from_millis(2));
    let (got, _) = exchange_raw(&mut bus, &wire[5..], WAIT);
    assert!(got.is_empty(), "more than 1.5 ms between bytes");
    bus.write_all(&wire[..5]).unwrap();
    bus.sleep(Duration::from_micros(500));
    let (got, _) = exchange_raw(&mut bus, &wire[5..], WAIT);
    assert_eq!(got.len(), 1);
}

#[test]
fn changing_a_servos_baud_rate_is_observable() {
    let mut bus = bus_with(2);
    assert_eq!(
        write(&mut bus, 2, addr::BAUD_RATE.address(), &[4]).unwrap().error,
        0,
        "answered at the old rate"
    );
    let (got, _) = exchange(&mut bus, 0xFE, PING, &[], WAIT);
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), vec![1]);
    bus.set_baud_rate(2_000_000).unwrap();
    let (got, elapsed) = exchange(&mut bus, 0xFE, PING, &[], WAIT);
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), vec![2]);
    assert_eq!(elapsed, wire_time(10 + 14, 2_000_000));
}

#[test]
fn secondary_id_executes_silently() {
    let mut bus = bus_with(2);
    for id in [1, 2] {
        write(&mut bus, id, addr::SECONDARY_ID.address(), &[100]);
    }
    let (got, _) = exchange(&mut bus, 100, WRITE, &[65, 0, 1], WAIT);
    assert!(got.is_empty());
    assert_eq!(read(&mut bus, 1, 65, 1).unwrap().data, vec![1]);
    assert_eq!(read(&mut bus, 2, 65, 1).unwrap().data, vec![1]);
    exchange(&mut bus, 100, WRITE, &[addr::RETURN_DELAY_TIME.address() as u8, 0, 9], WAIT);
    assert_eq!(bus.servo(1).unwrap().return_delay_ns(), 0, "EEPROM is not writable through it");
}

/// Servo 1 against a spring of `stiffness_nm_per_rad` (rest at 0) between hard stops at
/// ±`stop_rad`.
fn spring_on_servo_1(bus: &mut SimBus, stiffness_nm_per_rad: f64, stop_rad: f64) {
    let spring = SpringStop {
        id: 1,
        stiffness_nm_per_rad,
        rest_angle_rad: 0.0,
        stop_min_rad: -stop_rad,
        stop_max_rad: stop_rad,
    };
    bus.set_plant(Box::new(SpringStopPlant::new(vec![spring])));
}

#[test]
fn present_current_follows_a_spring_load() {
    let mut bus = bus_with(1);
    spring_on_servo_1(&mut bus, 0.2, 10.0);
    write(&mut bus, 1, addr::OPERATING_MODE.address(), &[4]);
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    write(&mut bus, 1, addr::GOAL_POSITION.address(), &2048i32.to_le_bytes()); // half a turn: pi rad
    bus.sleep(Duration::from_secs(2));
    let servo = bus.servo(1).unwrap();
    let load = servo.load_torque_nm();
    assert!((load + 0.2 * servo.spool_angle_rad()).abs() < 1e-9, "the plant's torque is what the servo felt");
    let kt = Model::Xc330T288.motor().torque_constant_nm_per_a();
    let r = read(&mut bus, 1, addr::PRESENT_CURRENT.address(), 2).unwrap();
    let ma = f64::from(i16::from_le_bytes([r.data[0], r.data[1]]));
    assert!((ma / 1000.0 * kt + load).abs() < 0.01, "present current {ma} mA carries the {load:.3} N·m load");
}

#[test]
fn a_hard_stop_stalls_the_spool_into_overload() {
    let mut bus = bus_with(1);
    spring_on_servo_1(&mut bus, 0.0, 1.0);
    write(&mut bus, 1, addr::OPERATING_MODE.address(), &[4]);
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    write(&mut bus, 1, addr::GOAL_POSITION.address(), &4000i32.to_le_bytes());
    bus.sleep(Duration::from_millis(500));
    assert_eq!(read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap().data, vec![0], "not yet");
    let angle = bus.servo(1).unwrap().spool_angle_rad();
    assert!(angle > 1.0 && angle < 1.1, "held at the stop: {angle}");
    bus.sleep(Duration::from_millis(1000));
    let r = read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap();
    assert_eq!((r.error, r.data[0]), (0x80, 0x20));
    assert!(!bus.servo(1).unwrap().torque_enabled());
}

#[test]
fn a_load_past_the_gear_friction_back_drives_an_unpowered_spool_slowly() {
    let mut bus = bus_with(1);
    let servo = bus.servo_mut(1).unwrap();
    servo.set_physics(ServoPhysics { initial_angle_rad: 5.0, ..*servo.physics() });
    // A spring wound 5 rad: 1 N·m on the spool, past what the gear train holds.
    spring_on_servo_1(&mut bus, 0.2, 10.0);
    let motor = Model::Xc330T288.motor();
    let holds_nm = motor.backdrive_friction_nm();
    // No faster than the excess torque over the train's damping allows.
    let top_speed = (1.0 - holds_nm) / motor.speed_torque_slope_nm_s_per_rad();
    let mut fastest: f64 = 0.0;
    for _ in 0..500 {
        bus.sleep(Duration::from_millis(10));
        let servo = bus.servo(1).unwrap();
        assert!(!servo.torque_enabled());
        fastest = fastest.max(servo.spool_velocity_rad_s().abs());
        assert!(servo.spool_velocity_rad_s() <= 0.0, "turned only by the spring, never back");
    }
    assert!(
        fastest > 0.5 && fastest <= top_speed,
        "back-driven at up to {fastest} rad/s (bound {top_speed})"
    );
    // It yields until the spring no longer passes the friction, and stops there.
    let held_at = holds_nm / 0.2;
    let angle = bus.servo(1).unwrap().spool_angle_rad();
    assert!(
        angle > held_at && angle < held_at + 0.05,
        "came to rest at {angle} rad, friction holds below {held_at}"
    );
}

#[test]
fn faults_are_deterministic_from_the_seed() {
    let run = |seed| {
        let mut bus = bus_with(4);
        bus.set_faults(FaultInjector::new(
            seed,
            vec![
                Fault::CorruptBits { probability: 0.2 },
                Fault::DropBytes { probability: 0.01 },
                Fault::NoReply { id: 3 },
            ],
        ));
        let mut answered = Vec::new();
        for _ in 0..50 {
            let (got, _) = exchange(&mut bus, 0xFE, PING, &[], WAIT);
            answered.push(got.iter().map(|s| s.id).collect::<Vec<_>>());
        }
        (answered, bus.faults().counts())
    };
    let (a, counts) = run(11);
    assert_eq!(run(11).0, a);
    assert_ne!(run(12).0, a);
    assert!(a.iter().all(|ids| !ids.contains(&3)), "ID 3 never answers");
    assert!(a.iter().any(|ids| ids.len() < 3), "some replies were lost to corruption");
    assert!(
        counts.corrupted_replies + counts.corrupted_requests > 0 && counts.dropped_bytes > 0,
        "{counts:?}"
    );
}

#[test]
fn late_replies_arrive_late() {
    let mut bus = bus_with(1);
    bus.set_faults(FaultInjector::new(1, vec![Fault::LateReplies { probability: 1.0, delay_us: 3000 }]));
    let (got, elapsed) = exchange_n(&mut bus, 1, PING, &[], 1, WAIT);
    assert_eq!(got.len(), 1);
    assert_eq!(elapsed, wire_time(10 + 14, BAUD) + Duration::from_millis(3));
    let (got, _) = exchange_n(&mut bus, 1, PING, &[], 1, Duration::from_millis(1));
    assert!(got.is_empty(), "a short deadline misses it");
    bus.sleep(Duration::from_millis(5));
    bus.discard_input().unwrap();
    let (got, _) = exchange_n(&mut bus, 1, PING, &[], 1, WAIT);
    assert_eq!(got.len(), 1, "discarding dropped the stale reply, not the new one");
}

#[test]
fn a_stalled_spool_fault_fires_at_its_time() {
    let mut bus = bus_with(1);
    bus.set_faults(FaultInjector::new(1, vec![Fault::StalledSpool { id: 1, from_s: 0.5 }]));
    write(&mut bus, 1, addr::OPERATING_MODE.address(), &[1]);
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    write(&mut bus, 1, addr::GOAL_VELOCITY.address(), &100i32.to_le_bytes());
    bus.sleep(Duration::from_millis(400));
    assert!(bus.servo(1).unwrap().spool_velocity_rad_s() > 2.0);
    bus.sleep(Duration::from_millis(200));
    assert!(bus.servo(1).unwrap().spool_locked());
    assert_eq!(bus.servo(1).unwrap().spool_velocity_rad_s(), 0.0);
}

#[test]
fn two_servos_with_one_id_collide_on_the_wire() {
    let mut bus = bus_with(2);
    write(&mut bus, 2, addr::RETURN_DELAY_TIME.address(), &[0]);
    assert_eq!(write(&mut bus, 2, addr::ID.address(), &[1]).unwrap().error, 0, "ID 2 becomes 1");
    assert_eq!(bus.servos().iter().filter(|s| s.id() == 1).count(), 2);
    // Both answer at once. Identical replies (same temperature) overlay intact...
    let (got, _) = exchange_raw(&mut bus, &packet_read(146, 1), WAIT);
    assert_eq!(got.len(), 1);
    // A broadcast ping hears one (identical) reply for ID 1, then ID 3.
    bus.add_servo(servo(Model::Xc330T288, 3)).unwrap();
    let (got, _) = exchange(&mut bus, 0xFE, PING, &[], WAIT);
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), vec![1, 3]);
    bus.servo_mut(1).unwrap().set_firmware_version(46);
    let (got, _) = exchange(&mut bus, 0xFE, PING, &[], WAIT);
    assert_eq!(
        got.iter().map(|s| s.id).collect::<Vec<_>>(),
        vec![3],
        "different firmware: ID 1's slot is garbage"
    );
    // ...different ones (one servo's supply changed) garble each other.
    bus.servo_mut(1).unwrap().set_supply_voltage(12.0);
    let (got, _) = exchange_raw(&mut bus, &packet_read(144, 2), WAIT);
    assert!(got.is_empty(), "different replies garble each other: {got:?}");
}

fn packet_read(address: u16, length: u16) -> Vec<u8> {
    let mut out = Vec::new();
    let mut p = address.to_le_bytes().to_vec();
    p.extend_from_slice(&length.to_le_bytes());
    packet::encode_instruction(1, 0x02, &p, &mut out);
    out
}

#[test]
fn replies_are_byte_stuffed_when_their_data_holds_a_header() {
    let mut bus = bus_with(1);
    write(&mut bus, 1, addr::OPERATING_MODE.address(), &[4]);
    // -131073 = FF FF FD FF little-endian: the header pattern inside the data.
    let r = write(&mut bus, 1, addr::GOAL_POSITION.address(), &(-131_073i32).to_le_bytes()).unwrap();
    assert_eq!(r.error, 0);
    let request = packet_read(addr::GOAL_POSITION.address(), 4);
    bus.write_all(&request).unwrap();
    let deadline = bus.now() + WAIT;
    let mut wire = Vec::new();
    let mut buf = [0u8; 64];
    loop {
        let n = bus.read(&mut buf, deadline).unwrap();
        if n == 0 {
            break;
        }
        wire.extend_from_slice(&buf[..n]);
    }
    assert_eq!(&wire[9..14], &[0xFF, 0xFF, 0xFD, 0xFD, 0xFF], "stuffed on the wire");
    assert_eq!(wire.len(), 15 + 1, "one stuffing byte more");
    let got = decode_all(&wire);
    assert_eq!(got[0].i32(), -131_073, "and read back whole");
}
