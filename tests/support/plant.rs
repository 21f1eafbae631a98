//! Helpers for the tendon-plant tests: scenarios from `sim/`, spool set-up and reads in
//! raw packets through the SimBus transport, and the hidden truth the tests compare with.

use crate::support::paths::repo_path;

use std::time::Duration;

use crate::support::packets::{exchange_n, read, write, SYNC_READ};
use tendon::bus::Transport;
use tendon::dynamixel::control_table::regs as addr;
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::sim::{Scenario, SimBus, TendonPlant, TrueTendon};

/// A shipped scenario with its spools powered on at angle 0, where the servos count in the
/// plant's frame of raw ticks (the frame these tests command and check in).
pub fn scenario(file: &str) -> Scenario {
    let mut scenario = Scenario::load(&repo_path("sim").join(file)).unwrap_or_else(|e| panic!("{e}"));
    if let Some(plant) = scenario.plant.as_mut() {
        plant.power_on_short_of_taut_mm = None;
    }
    scenario
}

pub fn bus_for(file: &str) -> SimBus {
    scenario(file).build_bus().unwrap_or_else(|e| panic!("{e}"))
}

pub fn plant(bus: &SimBus) -> &TendonPlant {
    bus.tendon_plant().expect("the scenario has a tendon plant")
}

pub fn truth(bus: &SimBus, tendon: &str) -> TrueTendon {
    plant(bus).tendon(tendon).unwrap_or_else(|| panic!("no tendon {tendon}")).clone()
}

/// Writes and checks the servo acknowledged it without error.
pub fn write_ok(bus: &mut SimBus, id: u8, address: u16, data: &[u8]) {
    let reply = write(bus, id, address, data).unwrap_or_else(|| panic!("servo {id} did not answer"));
    assert_eq!(reply.error & 0x7F, 0, "servo {id} refused a write to {address}: {:#04x}", reply.error);
}

/// Current-based position mode (5) with `goal_current_ma`, torque on, holding where it is.
pub fn current_based(bus: &mut SimBus, id: u8, goal_current_ma: i16) {
    write_ok(bus, id, addr::TORQUE_ENABLE.address(), &[0]);
    write_ok(bus, id, addr::OPERATING_MODE.address(), &[5]);
    write_ok(bus, id, addr::GOAL_CURRENT.address(), &goal_current_ma.to_le_bytes());
    let here = present_position(bus, id);
    write_ok(bus, id, addr::GOAL_POSITION.address(), &here.to_le_bytes());
    write_ok(bus, id, addr::TORQUE_ENABLE.address(), &[1]);
}

/// Torque on in the mode the servo is in, holding its present position.
pub fn hold(bus: &mut SimBus, id: u8) {
    let here = present_position(bus, id);
    write_ok(bus, id, addr::GOAL_POSITION.address(), &here.to_le_bytes());
    write_ok(bus, id, addr::TORQUE_ENABLE.address(), &[1]);
}

pub fn goal(bus: &mut SimBus, id: u8, ticks: i32) {
    write_ok(bus, id, addr::GOAL_POSITION.address(), &ticks.to_le_bytes());
}

pub fn present_position(bus: &mut SimBus, id: u8) -> i32 {
    let s = read(bus, id, addr::PRESENT_POSITION.address(), 4)
        .unwrap_or_else(|| panic!("servo {id} did not answer"));
    s.i32()
}

/// Present Current in mA (signed).
pub fn present_current_ma(bus: &mut SimBus, id: u8) -> i16 {
    let s = read(bus, id, addr::PRESENT_CURRENT.address(), 2)
        .unwrap_or_else(|| panic!("servo {id} did not answer"));
    i16::from_le_bytes([s.data[0], s.data[1]])
}

/// Present Position of every ID in one Sync Read.
pub fn sync_positions(bus: &mut SimBus, ids: &[u8]) -> Vec<i32> {
    let mut p = addr::PRESENT_POSITION.address().to_le_bytes().to_vec();
    p.extend_from_slice(&4u16.to_le_bytes());
    p.extend_from_slice(ids);
    let (got, _) = exchange_n(bus, 0xFE, SYNC_READ, &p, ids.len(), Duration::from_millis(20));
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), ids, "every servo answers the sync read");
    got.iter().map(|s| s.i32()).collect()
}

pub fn settle(bus: &mut SimBus, ms: u64) {
    bus.sleep(Duration::from_millis(ms));
}

/// The tick that leaves `wound_mm` less string than the reference path (slack taken up).
pub fn ticks_winding(t: &TrueTendon, wound_mm: f64) -> i32 {
    (t.taut_ticks() + t.direction() * wound_mm / (t.radius_mm * RAD_PER_PULSE)).round() as i32
}
