//! The control tests' rig: a scenario's spools powered on at their true taut ticks, with
//! the calibration that is exactly true.

use crate::support::true_spools::true_spool;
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
