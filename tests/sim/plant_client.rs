//! The driver (`Client`) against the tendon plant of the one-finger rig, checked with
//! the scenario's hidden truth: the present current it reads is the tension the plant
//! computed times the true radius through the servo's torque constant, and winding until
//! that current rises finds the true taut tick (what calibration has to recover), for the
//! listed truth and three seeded ones.

use crate::support::paths::repo_path;

use std::time::Duration;

use tendon::bus::Transport;
use tendon::dynamixel::control_table::regs as addr;
use tendon::dynamixel::control_table::{Model, RAD_PER_PULSE};
use tendon::dynamixel::{Client, Protocol};
use tendon::sim::{Scenario, SimBus};

fn client() -> Client<SimBus> {
    client_seeded(None)
}

/// The rig with its listed truth, or one drawn from `seed`; its spools power on at angle
/// 0, well slack, where the servos count in the plant's frame of ticks.
fn client_seeded(seed: Option<u64>) -> Client<SimBus> {
    let path = repo_path("sim/test-finger.ron");
    let mut scenario = Scenario::load(&path).unwrap();
    scenario.plant.as_mut().unwrap().power_on_short_of_taut_mm = None;
    if let Some(seed) = seed {
        scenario = scenario.with_plant_seed(seed);
    }
    let bus = scenario.build_bus().unwrap();
    let mut client = Client::new(bus, Protocol::V2);
    client.config_mut().return_delay_us = 0;
    client
}

/// Servo `id` in current-based position mode at `goal_current_ma`, holding where it is.
fn current_based(client: &mut Client<SimBus>, id: u8, goal_current_ma: u16) -> i32 {
    client.write(id, addr::TORQUE_ENABLE, 0).unwrap();
    client.write(id, addr::OPERATING_MODE, 5).unwrap();
    client.write_at::<u16>(id, addr::GOAL_CURRENT.address(), goal_current_ma).unwrap();
    let here = client.read(id, addr::PRESENT_POSITION).unwrap().value;
    client.write(id, addr::GOAL_POSITION, here).unwrap();
    client.write(id, addr::TORQUE_ENABLE, 1).unwrap();
    here
}

fn settle(client: &mut Client<SimBus>, ms: u64) {
    client.transport_mut().sleep(Duration::from_millis(ms));
}

#[test]
fn the_driver_reads_present_current_that_follows_the_hidden_tension() {
    let mut client = client();
    current_based(&mut client, 1, 180);
    let fdp = client.transport().tendon_plant().unwrap().tendon("fdp").unwrap().clone();
    let far = fdp.taut_ticks() + 60.0 / (fdp.radius_mm * RAD_PER_PULSE);
    client.write(1, addr::GOAL_POSITION, far.round() as i32).unwrap();
    settle(&mut client, 2000);
    let current_ma = f64::from(client.read(1, addr::PRESENT_CURRENT).unwrap().value);
    let tension_n = client.transport().tendon_plant().unwrap().tension_n("fdp").unwrap();
    let kt = Model::Xc330T288.motor().torque_constant_nm_per_a();
    let predicted_ma = tension_n * fdp.radius_mm / kt;
    assert!(tension_n > 10.0, "{tension_n} N");
    assert!(
        (current_ma - predicted_ma).abs() <= 1.0 + 0.02 * predicted_ma,
        "{current_ma} mA vs {predicted_ma} mA"
    );
}

#[test]
fn winding_until_the_current_rises_finds_the_hidden_taut_tick() {
    for seed in [None, Some(1), Some(2), Some(3)] {
        let mut client = client_seeded(seed);
        let fdp = client.transport().tendon_plant().unwrap().tendon("fdp").unwrap().clone();
        let start = current_based(&mut client, 1, 100);
        assert!(f64::from(start) < fdp.taut_ticks() - 300.0, "powered on slack");
        // Wind in 8-tick steps from well slack, each given 100 ms to come to rest (a
        // servo reads braking current while it still moves); note where current flows.
        let mut points = Vec::new();
        let mut goal = (fdp.taut_ticks() - 200.0).round() as i32;
        client.write(1, addr::GOAL_POSITION, goal).unwrap();
        settle(&mut client, 500);
        let rise = loop {
            goal += 8;
            client.write(1, addr::GOAL_POSITION, goal).unwrap();
            settle(&mut client, 100);
            let ticks = f64::from(client.read(1, addr::PRESENT_POSITION).unwrap().value);
            let current = client.read(1, addr::PRESENT_CURRENT).unwrap().value;
            points.push((ticks, current));
            if current >= 1 {
                break ticks;
            }
            assert!(points.len() < 200, "seed {seed:?}: never got taut: {points:?}");
        };
        // Slack, nothing; taut, current: the rise comes just past the hidden taut tick
        // (1 mA of current is a fraction of a millimetre of winding on this finger).
        let mm_per_tick = fdp.radius_mm * RAD_PER_PULSE;
        let late_mm = (rise - fdp.taut_ticks()) * mm_per_tick;
        assert!(
            (0.0..0.4).contains(&late_mm),
            "seed {seed:?}: current rose at {rise} ticks, truth {:.1}: {late_mm:.3} mm late; {points:?}",
            fdp.taut_ticks()
        );
        // Winding on, the current keeps rising with the tension the plant computes.
        goal += (20.0 / mm_per_tick) as i32;
        client.write(1, addr::GOAL_POSITION, goal).unwrap();
        settle(&mut client, 1000);
        let current_ma = f64::from(client.read(1, addr::PRESENT_CURRENT).unwrap().value);
        let tension_n = client.transport().tendon_plant().unwrap().tension_n("fdp").unwrap();
        let kt = Model::Xc330T288.motor().torque_constant_nm_per_a();
        assert!(current_ma > 5.0, "seed {seed:?}: {current_ma} mA");
        assert!((current_ma - tension_n * fdp.radius_mm / kt).abs() <= 1.0 + 0.02 * current_ma);
    }
}
