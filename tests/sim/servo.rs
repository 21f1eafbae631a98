//! Virtual servos answer raw Protocol 2.0 packets as real X-series servos do: the
//! refusals and their codes, Reg Write/Action, Reboot, Factory Reset, Clear, Status
//! Return Level, hardware errors and the Bus Watchdog.

use std::time::Duration;

use crate::support::packets::*;
use tendon::bus::Transport;
use tendon::dynamixel::control_table::regs as addr;
use tendon::dynamixel::control_table::Model;
use tendon::sim::SimBus;

const ACCESS: u8 = 0x07;
const DATA_LENGTH: u8 = 0x05;
const DATA_RANGE: u8 = 0x04;
const DATA_LIMIT: u8 = 0x06;
const INSTRUCTION: u8 = 0x02;
const RESULT_FAIL: u8 = 0x01;
const ALERT: u8 = 0x80;

#[test]
fn eeprom_is_locked_while_torque_is_on() {
    let mut bus = bus_with(1);
    assert_eq!(write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]).unwrap().error, 0);
    let r = write(&mut bus, 1, addr::RETURN_DELAY_TIME.address(), &[10]).unwrap();
    assert_eq!(r.error, ACCESS);
    assert_eq!(
        read(&mut bus, 1, addr::RETURN_DELAY_TIME.address(), 1).unwrap().data,
        vec![0],
        "nothing changed"
    );
    assert_eq!(write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[0]).unwrap().error, 0);
    assert_eq!(write(&mut bus, 1, addr::RETURN_DELAY_TIME.address(), &[10]).unwrap().error, 0);
    assert_eq!(read(&mut bus, 1, addr::RETURN_DELAY_TIME.address(), 1).unwrap().data, vec![10]);
}

#[test]
fn each_refusal_has_its_code_and_changes_nothing() {
    let mut bus = bus_with(1);
    let before = read(&mut bus, 1, 0, 148).unwrap().data;
    // Read-only item, undefined address (gap 14-19), partial write of a 4-byte item.
    assert_eq!(write(&mut bus, 1, addr::PRESENT_POSITION.address(), &[0, 0, 0, 0]).unwrap().error, ACCESS);
    assert_eq!(write(&mut bus, 1, 14, &[1]).unwrap().error, ACCESS);
    assert_eq!(write(&mut bus, 1, addr::GOAL_POSITION.address(), &[0, 2]).unwrap().error, DATA_LENGTH);
    assert_eq!(write(&mut bus, 1, addr::GOAL_POSITION.address() + 1, &[0, 2, 0]).unwrap().error, DATA_LENGTH);
    // Out of the item's range: an operating mode that does not exist, torque 2.
    assert_eq!(write(&mut bus, 1, addr::OPERATING_MODE.address(), &[2]).unwrap().error, DATA_RANGE);
    assert_eq!(write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[2]).unwrap().error, DATA_RANGE);
    // Outside a limit register: Goal Position past Max Position Limit in Position mode,
    // Goal Current past a lowered Current Limit.
    assert_eq!(
        write(&mut bus, 1, addr::GOAL_POSITION.address(), &5000i32.to_le_bytes()).unwrap().error,
        DATA_LIMIT
    );
    assert_eq!(write(&mut bus, 1, addr::CURRENT_LIMIT.address(), &500u16.to_le_bytes()).unwrap().error, 0);
    assert_eq!(
        write(&mut bus, 1, addr::GOAL_CURRENT.address(), &600i16.to_le_bytes()).unwrap().error,
        DATA_LIMIT
    );
    assert_eq!(
        write(&mut bus, 1, addr::GOAL_CURRENT.address(), &(-600i16).to_le_bytes()).unwrap().error,
        DATA_LIMIT
    );
    // A multi-item write that is bad in its second item applies nothing at all.
    let mut both = 0u32.to_le_bytes().to_vec(); // profile acceleration
    both.extend_from_slice(&40000u32.to_le_bytes()); // profile velocity: range 0..=32767
    assert_eq!(write(&mut bus, 1, addr::PROFILE_ACCELERATION.address(), &both).unwrap().error, DATA_RANGE);
    let after = read(&mut bus, 1, 0, 148).unwrap().data;
    let differs: Vec<usize> = (0..148).filter(|&a| before[a] != after[a]).collect();
    // Only Current Limit (38-39), which was written legally, and the clock (120-121).
    assert!(differs.iter().all(|a| [38, 39, 120, 121].contains(a)), "changed: {differs:?}");
    // Reads beyond the table: Access Error and no data.
    let r = read(&mut bus, 1, 200, 40).unwrap();
    assert_eq!((r.error, r.data.len()), (ACCESS, 0));
    // An instruction the servo does not have.
    let (got, _) = exchange(&mut bus, 1, 0x07, &[], WAIT);
    assert_eq!(got[0].error, INSTRUCTION);
    // Action without Reg Write.
    let (got, _) = exchange(&mut bus, 1, ACTION, &[], WAIT);
    assert_eq!(got[0].error, INSTRUCTION);
}

#[test]
fn reg_write_waits_for_action() {
    let mut bus = bus_with(2);
    for id in [1, 2] {
        write(&mut bus, id, addr::TORQUE_ENABLE.address(), &[1]);
        let mut p = addr::GOAL_POSITION.address().to_le_bytes().to_vec();
        p.extend_from_slice(&1000i32.to_le_bytes());
        let (got, _) = exchange(&mut bus, id, REG_WRITE, &p, WAIT);
        assert_eq!(got[0].error, 0);
    }
    assert_eq!(read(&mut bus, 1, 69, 1).unwrap().data, vec![1], "registered instruction");
    assert_eq!(read(&mut bus, 1, addr::GOAL_POSITION.address(), 4).unwrap().i32(), 0, "not applied yet");
    let (got, _) = exchange(&mut bus, 0xFE, ACTION, &[], WAIT);
    assert!(got.is_empty(), "broadcast action is silent");
    for id in [1, 2] {
        assert_eq!(read(&mut bus, id, addr::GOAL_POSITION.address(), 4).unwrap().i32(), 1000);
        assert_eq!(read(&mut bus, id, 69, 1).unwrap().data, vec![0]);
    }
    bus.sleep(Duration::from_secs(2));
    let pos = read(&mut bus, 2, addr::PRESENT_POSITION.address(), 4).unwrap().i32();
    assert!((pos - 1000).abs() <= 3, "moved to the goal: {pos}");
    let (got, _) = exchange(&mut bus, 1, ACTION, &[], WAIT);
    assert_eq!(got[0].error, INSTRUCTION, "a second Action has nothing to execute");
}

#[test]
fn reboot_restores_ram_and_clears_the_latch() {
    let mut bus = bus_with(1);
    write(&mut bus, 1, 65, &[1]); // LED
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    bus.servo_mut(1).unwrap().set_spool_locked(true);
    write(&mut bus, 1, addr::GOAL_POSITION.address(), &3000i32.to_le_bytes());
    bus.sleep(Duration::from_millis(1500));
    let r = read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap();
    assert_eq!(r.error, ALERT, "alert bit, no error number");
    assert_eq!(r.data, vec![0x20], "overload");
    assert_eq!(read(&mut bus, 1, addr::TORQUE_ENABLE.address(), 1).unwrap().data, vec![0], "torque dropped");
    assert_eq!(write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]).unwrap().error, ALERT | RESULT_FAIL);
    let (got, _) = exchange(&mut bus, 1, REBOOT, &[], WAIT);
    assert_eq!(got[0].error, ALERT, "the reboot's own status still carries the alert");
    let r = read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap();
    assert_eq!((r.error, r.data[0]), (0, 0));
    assert_eq!(read(&mut bus, 1, 65, 1).unwrap().data, vec![0], "LED back to default");
    assert_eq!(read(&mut bus, 1, addr::RETURN_DELAY_TIME.address(), 1).unwrap().data, vec![0], "EEPROM kept");
}

/// One servo in Extended Position mode (4, multi-turn), torque on.
fn one_servo_torque_on_multi_turn() -> SimBus {
    let mut bus = bus_with(1);
    write(&mut bus, 1, addr::OPERATING_MODE.address(), &[4]);
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    bus
}

#[test]
fn reboot_brings_a_multi_turn_position_back_within_one_turn() {
    let mut bus = one_servo_torque_on_multi_turn();
    write(&mut bus, 1, addr::GOAL_POSITION.address(), &10_000i32.to_le_bytes());
    bus.sleep(Duration::from_secs(3));
    let before = read(&mut bus, 1, addr::PRESENT_POSITION.address(), 4).unwrap().i32();
    assert!((before - 10_000).abs() <= 3, "{before}");
    exchange(&mut bus, 1, REBOOT, &[], WAIT);
    let after = read(&mut bus, 1, addr::PRESENT_POSITION.address(), 4).unwrap().i32();
    assert_eq!(after, before.rem_euclid(4096), "turn count lost, angle within the turn kept");
    let angle = bus.servo(1).unwrap().spool_angle_rad();
    assert!((angle - 10_000.0 * std::f64::consts::TAU / 4096.0).abs() < 0.01, "the spool did not move");
}

#[test]
fn factory_reset_keeps_what_its_mode_says_and_ignores_a_broadcast_reset_all() {
    let mut bus = bus_with(1);
    write(&mut bus, 1, addr::RETURN_DELAY_TIME.address(), &[0]);
    let (got, _) = exchange(&mut bus, 0xFE, FACTORY_RESET, &[0xFF], WAIT);
    assert!(got.is_empty());
    assert!(bus.servo(1).is_some(), "broadcast reset-all is ignored");
    // Keep ID and baud: return delay goes back to 250, after the reply (sent at 0).
    let (got, elapsed) = exchange_n(&mut bus, 1, FACTORY_RESET, &[0x02], 1, WAIT);
    assert_eq!(got[0].error, 0);
    assert_eq!(elapsed, wire_time(11 + 11, 1_000_000), "answered with the old return delay");
    assert_eq!(bus.servo(1).unwrap().return_delay_ns(), 500_000);
    assert_eq!(bus.servo(1).unwrap().baud_bps(), 1_000_000);
    // Keep ID only: the servo falls back to 57600 and hears nothing at 1 Mbit/s.
    let (got, _) = exchange(&mut bus, 1, FACTORY_RESET, &[0x01], WAIT);
    assert_eq!(got.len(), 1);
    assert_eq!(bus.servo(1).unwrap().baud_bps(), 57_600);
    assert!(exchange(&mut bus, 1, PING, &[], WAIT).0.is_empty());
    bus.set_baud_rate(57_600).unwrap();
    let (got, _) = exchange(&mut bus, 1, PING, &[], WAIT);
    assert_eq!(got[0].data, vec![0xC4, 0x04, 52], "model 1220, firmware 52");
    // Everything: the ID becomes 1 again (it was 1 already; use a second servo).
    let mut bus = bus_with(0);
    bus.add_servo(servo(Model::Xm430W350, 7)).unwrap();
    exchange(&mut bus, 7, FACTORY_RESET, &[0xFF], WAIT);
    assert!(bus.servo(7).is_none());
    assert_eq!(bus.servo(1).unwrap().model(), Model::Xm430W350);
}

#[test]
fn clear_refuses_while_moving() {
    let mut bus = one_servo_torque_on_multi_turn();
    write(&mut bus, 1, addr::PROFILE_VELOCITY.address(), &50u32.to_le_bytes());
    write(&mut bus, 1, addr::GOAL_POSITION.address(), &9000i32.to_le_bytes());
    bus.sleep(Duration::from_millis(200));
    let clear = [0x01, 0x44, 0x58, 0x4C, 0x22];
    let (got, _) = exchange(&mut bus, 1, CLEAR, &clear, WAIT);
    assert_eq!(got[0].error, RESULT_FAIL);
    bus.sleep(Duration::from_secs(15));
    let (got, _) = exchange(&mut bus, 1, CLEAR, &clear, WAIT);
    assert_eq!(got[0].error, 0);
    let pos = read(&mut bus, 1, addr::PRESENT_POSITION.address(), 4).unwrap().i32();
    assert!((0..4096).contains(&pos) && (pos - 9000 % 4096).abs() <= 3, "{pos}");
}

#[test]
fn status_return_level_decides_who_hears_back() {
    let mut bus = bus_with(1);
    write(&mut bus, 1, addr::STATUS_RETURN_LEVEL.address(), &[1]);
    assert!(write(&mut bus, 1, 65, &[1]).is_none(), "level 1: writes are silent");
    assert_eq!(read(&mut bus, 1, 65, 1).unwrap().data, vec![1], "level 1: reads answered, the write applied");
    write(&mut bus, 1, addr::STATUS_RETURN_LEVEL.address(), &[0]);
    assert!(read(&mut bus, 1, 65, 1).is_none(), "level 0: reads are silent");
    assert_eq!(exchange(&mut bus, 1, PING, &[], WAIT).0.len(), 1, "ping is always answered");
    assert!(write(&mut bus, 1, 65, &[0]).is_none());
    assert_eq!(bus.servo_mut(1).unwrap().register_value("led"), Some(0));
}

#[test]
fn overheating_latches_and_drops_torque() {
    let mut bus = bus_with(1);
    write(&mut bus, 1, addr::OPERATING_MODE.address(), &[0]); // current control
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    let s = bus.servo_mut(1).unwrap();
    s.set_spool_locked(true);
    s.set_heating_factor(30.0);
    write(&mut bus, 1, addr::GOAL_CURRENT.address(), &450i16.to_le_bytes());
    bus.sleep(Duration::from_millis(300));
    let cur = read(&mut bus, 1, addr::PRESENT_CURRENT.address(), 2).unwrap();
    assert_eq!(
        i16::from_le_bytes([cur.data[0], cur.data[1]]),
        450,
        "holds the goal current on a stalled spool"
    );
    let mut t = 0;
    while read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap().data[0] == 0 {
        bus.sleep(Duration::from_millis(100));
        t += 100;
        assert!(t < 60_000, "never overheated");
    }
    let r = read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap();
    assert_eq!((r.error, r.data[0]), (ALERT, 0x04), "overheating, not overload");
    let temp = read(&mut bus, 1, addr::PRESENT_TEMPERATURE.address(), 1).unwrap().data[0];
    assert!(temp >= 70, "above the 70 °C limit: {temp}");
    assert_eq!(bus.servo(1).unwrap().current_a(), 0.0, "torque off, no current");
    // It cools down, but the latch holds until Reboot.
    bus.sleep(Duration::from_secs(120));
    assert!(bus.servo(1).unwrap().temperature_c() < 40.0);
    assert_eq!(read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap().error, ALERT);
}

#[test]
fn input_voltage_outside_the_limits_is_latched_only_where_shutdown_says() {
    let mut bus = bus_with(0);
    bus.add_servo(servo(Model::Xl330M288, 1)).unwrap(); // shutdown 0x35: voltage enabled
    bus.add_servo(servo(Model::Xc330T288, 2)).unwrap(); // shutdown 0x34: not
    bus.servo_mut(1).unwrap().set_supply_voltage(8.0);
    bus.servo_mut(2).unwrap().set_supply_voltage(15.0);
    bus.sleep(Duration::from_millis(5));
    let r = read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap();
    assert_eq!((r.error, r.data[0]), (ALERT, 0x01));
    let r = read(&mut bus, 2, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap();
    assert_eq!((r.error, r.data[0]), (0, 0));
    assert_eq!(read(&mut bus, 2, addr::PRESENT_INPUT_VOLTAGE.address(), 2).unwrap().data, vec![150, 0]);
}

#[test]
fn bus_watchdog_trips_and_refuses_goals_until_cleared() {
    let mut bus = bus_with(1);
    write(&mut bus, 1, addr::OPERATING_MODE.address(), &[1]); // velocity
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    write(&mut bus, 1, addr::BUS_WATCHDOG.address(), &[5]); // 100 ms
    write(&mut bus, 1, addr::GOAL_VELOCITY.address(), &100i32.to_le_bytes());
    bus.sleep(Duration::from_millis(90));
    assert_eq!(read(&mut bus, 1, addr::BUS_WATCHDOG.address(), 1).unwrap().data, vec![5], "fed in time");
    bus.sleep(Duration::from_millis(150));
    assert_eq!(
        read(&mut bus, 1, addr::BUS_WATCHDOG.address(), 1).unwrap().data,
        vec![0xFF],
        "tripped: reads -1"
    );
    assert_eq!(
        write(&mut bus, 1, addr::GOAL_VELOCITY.address(), &100i32.to_le_bytes()).unwrap().error,
        DATA_RANGE
    );
    bus.sleep(Duration::from_millis(300));
    assert!(bus.servo(1).unwrap().spool_velocity_rad_s().abs() < 0.05, "stopped");
    assert_eq!(write(&mut bus, 1, addr::BUS_WATCHDOG.address(), &[0]).unwrap().error, 0);
    assert_eq!(write(&mut bus, 1, addr::GOAL_VELOCITY.address(), &100i32.to_le_bytes()).unwrap().error, 0);
}

#[test]
fn mode_change_resets_profile_and_goal_limits() {
    let mut bus = bus_with(1);
    write(&mut bus, 1, addr::PROFILE_VELOCITY.address(), &100u32.to_le_bytes());
    write(&mut bus, 1, addr::GOAL_CURRENT.address(), &100i16.to_le_bytes());
    write(&mut bus, 1, addr::OPERATING_MODE.address(), &[5]);
    assert_eq!(read(&mut bus, 1, addr::PROFILE_VELOCITY.address(), 4).unwrap().u32(), 0);
    assert_eq!(
        read(&mut bus, 1, addr::GOAL_CURRENT.address(), 2).unwrap().data,
        910u16.to_le_bytes().to_vec()
    );
    // Extended position: goals beyond one turn are fine now.
    assert_eq!(write(&mut bus, 1, addr::GOAL_POSITION.address(), &50_000i32.to_le_bytes()).unwrap().error, 0);
}

#[test]
fn indirect_addresses_map_reads_and_writes() {
    let mut bus = bus_with(1);
    // Indirect Address 1-4 -> Present Position (132-135), 5-8 -> Goal Position (116-119).
    let mut map = Vec::new();
    for target in (132u16..136).chain(116..120) {
        map.extend_from_slice(&target.to_le_bytes());
    }
    assert_eq!(write(&mut bus, 1, 168, &map).unwrap().error, 0);
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    assert_eq!(
        write(&mut bus, 1, 212, &1500i32.to_le_bytes()).unwrap().error,
        0,
        "goal through indirect data 5-8"
    );
    assert_eq!(read(&mut bus, 1, addr::GOAL_POSITION.address(), 4).unwrap().i32(), 1500);
    bus.sleep(Duration::from_secs(2));
    let direct = read(&mut bus, 1, addr::PRESENT_POSITION.address(), 4).unwrap().i32();
    let indirect = read(&mut bus, 1, 208, 8).unwrap();
    assert_eq!(indirect.i32(), direct, "present position through indirect data 1-4");
    assert!((direct - 1500).abs() <= 3);
    // An indirect address outside RAM is a range error.
    assert_eq!(write(&mut bus, 1, 168, &10u16.to_le_bytes()).unwrap().error, DATA_RANGE);
}

#[test]
fn realtime_tick_counts_milliseconds_and_wraps() {
    let mut bus = bus_with(1);
    let tick = |bus: &mut tendon::sim::SimBus| {
        let r = read(bus, 1, addr::REALTIME_TICK.address(), 2).unwrap();
        u16::from_le_bytes([r.data[0], r.data[1]])
    };
    let a = tick(&mut bus);
    bus.sleep(Duration::from_millis(250));
    let b = tick(&mut bus);
    assert!((249..=251).contains(&(b - a)), "{a} -> {b}");
    bus.sleep(Duration::from_millis(32_768));
    let c = tick(&mut bus);
    assert!(c < 32_768 && c.abs_diff(b) <= 1, "wrapped back to about {b}: {c}");
}

#[test]
fn control_table_backup_restores_gains_at_startup_when_asked() {
    let mut bus = bus_with(1);
    write(&mut bus, 1, addr::POSITION_P_GAIN.address(), &1234u16.to_le_bytes());
    write(&mut bus, 1, addr::STARTUP_CONFIGURATION.address(), &[0x02]);
    let store = [0x01, b'C', b'T', b'R', b'L'];
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    let (got, _) = exchange(&mut bus, 1, 0x20, &store, WAIT);
    assert_eq!(got[0].error, RESULT_FAIL, "not with torque on");
    write(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[0]);
    let (got, _) = exchange(&mut bus, 1, 0x20, &store, WAIT);
    assert_eq!(got[0].error, 0);
    assert_eq!(read(&mut bus, 1, 147, 1).unwrap().data, vec![1], "backup ready");
    write(&mut bus, 1, addr::POSITION_P_GAIN.address(), &100u16.to_le_bytes());
    exchange(&mut bus, 1, REBOOT, &[], WAIT);
    assert_eq!(
        read(&mut bus, 1, addr::POSITION_P_GAIN.address(), 2).unwrap().data,
        1234u16.to_le_bytes().to_vec()
    );
    write(&mut bus, 1, addr::STARTUP_CONFIGURATION.address(), &[0]);
    exchange(&mut bus, 1, REBOOT, &[], WAIT);
    assert_eq!(
        read(&mut bus, 1, addr::POSITION_P_GAIN.address(), 2).unwrap().data,
        900u16.to_le_bytes().to_vec(),
        "default"
    );
}
