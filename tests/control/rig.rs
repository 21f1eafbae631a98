//! The control tests' rig: a scenario's spools powered on at their true taut ticks, with
//! the calibration that is exactly true; what a press of a key is.

use crate::support::true_spools::true_spool;
use glam::DVec3;
use tendon::control::keyboard::Key;
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::hand::Hand;
use tendon::sim::tendon_plant::TendonPlant;
use tendon::sim::{Scenario, SimBus};
use tendon::spool::MeasuredSpool;

/// `scenario`'s bus with every spool powered on at its true taut tick, and the true spool
/// maps in `hand`'s tendon order.
pub fn powered_at_taut(mut scenario: Scenario, hand: &Hand) -> (SimBus, Vec<Option<MeasuredSpool>>) {
    let plant = TendonPlant::for_scenario(&scenario).unwrap().unwrap();
    let mut measured = vec![None; hand.tendon_count()];
    for t in plant.tendons() {
        let spec = scenario.servos.iter_mut().find(|s| s.id == t.servo_id).unwrap();
        spec.initial_angle_deg = Some((t.taut_ticks() * RAD_PER_PULSE).to_degrees());
        measured[hand.tendon_index(&t.name).unwrap()] = Some(true_spool(t, 0.0));
    }
    (scenario.build_bus().unwrap(), measured)
}

/// The fingertip at `tip_mm` presses `key` (typing `ch`): below the key top, within it
/// sideways and in depth.
pub fn assert_pressed(ch: char, tip_mm: DVec3, key: &Key) {
    let at = key.position_mm;
    assert!(tip_mm.z < at.z, "{ch:?}: fingertip at z {:.2}, key top {:.2}", tip_mm.z, at.z);
    assert!((tip_mm.x - at.x).abs() < key.size_mm.1 / 2.0, "{ch:?}: x {:.2} vs {:.2}", tip_mm.x, at.x);
    assert!((tip_mm.y - at.y).abs() < key.size_mm.0 / 2.0, "{ch:?}: y {:.2} vs {:.2}", tip_mm.y, at.y);
}
