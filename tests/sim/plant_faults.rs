//! Plant faults through the SimBus transport: a tendon that snaps (its tension goes to
//! zero, the finger falls back to rest, the spool's current drops), the faults scenario
//! (sim/faults.ron) with its snapped deep flexor, stalled spool and silent ID, and spools
//! whose torque goes off (by a write or an overload shutdown) held by their gear trains.

use std::time::Duration;

use crate::support::packets::{exchange_n, read, write, WRITE};
use crate::support::plant::*;
use tendon::bus::Transport;
use tendon::dynamixel::control_table::regs as addr;
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::dynamixel::status::HardwareErrorStatus;
use tendon::sim::faults::Fault;
use tendon::sim::SimBus;

fn flexion(bus: &SimBus) -> [f64; 3] {
    let p = plant(bus);
    let h = p.true_hand();
    ["index.mcp_flex", "index.pip", "index.dip"].map(|n| p.joint_angles_rad()[h.joint_index(n).unwrap()])
}

#[test]
fn a_snapped_tendon_drops_its_tension_and_the_finger_falls_back() {
    let mut scenario = scenario("test-finger.ron");
    scenario.faults.push(Fault::TendonSnap { id: 1, at_s: 1.0 });
    let mut bus = scenario.build_bus().unwrap();
    let rest = flexion(&bus);
    for id in 2..=4 {
        hold(&mut bus, id);
    }
    current_based(&mut bus, 1, 200);
    let fdp = truth(&bus, "fdp");
    let target = ticks_winding(&fdp, 25.0);
    goal(&mut bus, 1, target);
    settle(&mut bus, 900);
    let before = plant(&bus).tension_n("fdp").unwrap();
    let flexed = flexion(&bus);
    assert!(before > 2.0, "taut before the snap: {before} N");
    assert!(flexed.iter().zip(&rest).all(|(f, r)| f - r > 0.2), "{flexed:?} from {rest:?}");
    assert!(present_current_ma(&mut bus, 1) > 10);

    // Snaps at 1 s; 1.5 s later (30 joint time constants) the finger is back at rest.
    while bus.now().0 < Duration::from_millis(2500) {
        settle(&mut bus, 5);
        assert!(bus.now().0 < Duration::from_millis(1000) || plant(&bus).tension_n("fdp") == Some(0.0));
    }
    let p = plant(&bus);
    assert!(p.is_snapped("fdp"));
    assert_eq!(p.tension_n("fdp"), Some(0.0));
    let fallen = flexion(&bus);
    for (f, r) in fallen.iter().zip(&rest) {
        assert!((f - r).abs() < 1e-3, "fell back: {fallen:?} vs rest {rest:?}");
    }
    // The controller sees it too: the spool wound on freely to its goal and draws nothing.
    let at = present_position(&mut bus, 1);
    assert!((at - target).abs() <= 16, "at {at}, goal {target}");
    assert!(present_current_ma(&mut bus, 1).abs() <= 2);
    // The other tendons are intact.
    assert!(!plant(&bus).is_snapped("edc"));
}

/// Writes through a noisy line: retried until acknowledged without error.
fn write_retrying(bus: &mut SimBus, id: u8, address: u16, data: &[u8]) {
    for _ in 0..20 {
        if write(bus, id, address, data).is_some_and(|s| s.error & 0x7F == 0) {
            return;
        }
    }
    panic!("servo {id}: write to {address} never acknowledged");
}

fn read_position_retrying(bus: &mut SimBus, id: u8) -> i32 {
    (0..20)
        .find_map(|_| {
            read(bus, id, addr::PRESENT_POSITION.address(), 4).filter(|s| s.data.len() == 4).map(|s| s.i32())
        })
        .unwrap_or_else(|| panic!("servo {id}: no position"))
}

#[test]
fn the_faults_scenario_snaps_the_deep_flexor_jams_a_spool_and_silences_one_id() {
    let mut bus = bus_for("faults.ron");
    // The truth was drawn from the plant's seed, and differs from the hand file.
    let fdp = truth(&bus, "fdp");
    let nominal = plant(&bus).true_hand().tendons[0].spool.radius_mm;
    assert!((fdp.radius_mm - nominal).abs() > 1e-6 && (fdp.radius_mm / nominal - 1.0).abs() <= 0.04);
    // The deep flexor in current-based position mode, wound well past taut.
    write_retrying(&mut bus, 1, addr::OPERATING_MODE.address(), &[5]);
    write_retrying(&mut bus, 1, addr::GOAL_CURRENT.address(), &150i16.to_le_bytes());
    write_retrying(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    write_retrying(&mut bus, 1, addr::GOAL_POSITION.address(), &ticks_winding(&fdp, 20.0).to_le_bytes());
    // Servo 4 executes what it hears but never answers.
    let mut p = 65u16.to_le_bytes().to_vec(); // LED
    p.push(1);
    let (replies, _) = exchange_n(&mut bus, 4, WRITE, &p, 1, Duration::from_millis(20));
    assert!(replies.is_empty(), "{replies:?}");
    assert_eq!(bus.servo_mut(4).unwrap().register_value("led"), Some(1));

    settle(&mut bus, 4000);
    let taut = plant(&bus).tension_n("fdp").unwrap();
    assert!(taut > 1.0, "{taut} N");
    // Spool 3 (the radial interosseous) jams at 5 s: commanded after that, it does not turn.
    settle(&mut bus, 1500);
    let jammed_at = read_position_retrying(&mut bus, 3);
    write_retrying(&mut bus, 3, addr::TORQUE_ENABLE.address(), &[1]);
    write_retrying(&mut bus, 3, addr::GOAL_POSITION.address(), &(jammed_at + 2000).to_le_bytes());
    settle(&mut bus, 1000);
    assert_eq!(read_position_retrying(&mut bus, 3), jammed_at, "a jammed spool stays put");
    assert!(plant(&bus).tension_n("fdp").unwrap() > 1.0, "still taut at 6.5 s");
    // The deep flexor snaps at 8 s.
    settle(&mut bus, 2000);
    assert!(plant(&bus).is_snapped("fdp"));
    assert_eq!(plant(&bus).tension_n("fdp"), Some(0.0));
}

/// The spool's hidden truth: where it physically is (raw ticks) and how fast it turns.
fn spool_ticks(bus: &SimBus, id: u8) -> f64 {
    bus.servo(id).unwrap().spool_angle_rad() / RAD_PER_PULSE
}

fn joints(bus: &SimBus) -> Vec<f64> {
    plant(bus).joint_angles_rad().to_vec()
}

fn largest_change(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn an_unpowered_spool_holds_against_its_taut_tendon() {
    let mut bus = bus_for("test-finger.ron");
    let rest = joints(&bus);
    current_based(&mut bus, 1, 200);
    let fdp = truth(&bus, "fdp");
    goal(&mut bus, 1, ticks_winding(&fdp, 25.0));
    settle(&mut bus, 900);
    let pulling = plant(&bus).tension_n("fdp").unwrap();
    assert!(pulling > 2.0, "taut: {pulling} N");
    let flexed = joints(&bus);
    assert!(largest_change(&flexed, &rest) > 0.2, "flexed: {flexed:?} from {rest:?}");

    write_ok(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[0]);
    let off_at = spool_ticks(&bus, 1);
    for _ in 0..40 {
        settle(&mut bus, 50);
        let moved = spool_ticks(&bus, 1) - off_at;
        assert!(moved.abs() <= 3.0, "the unpowered spool turned {moved:.0} ticks at {:?}", bus.now().0);
    }
    assert!(largest_change(&joints(&bus), &flexed) < 0.01, "the finger stays flexed");
    assert!(plant(&bus).tension_n("fdp").unwrap() > 0.5 * pulling, "still pulled by the finger");
    assert_eq!(present_current_ma(&mut bus, 1), 0);
}

#[test]
fn a_slack_string_stops_an_unpowered_spool() {
    let mut bus = bus_for("test-finger.ron");
    let fdp = truth(&bus, "fdp");
    // Paying out string at full speed, away from taut: the string stays slack.
    write_ok(&mut bus, 1, addr::OPERATING_MODE.address(), &[4]);
    write_ok(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    goal(&mut bus, 1, ticks_winding(&fdp, -200.0));
    settle(&mut bus, 300);
    let speed = bus.servo(1).unwrap().spool_velocity_rad_s();
    assert!(speed.abs() > 1.0, "paying out at {speed} rad/s");
    assert_eq!(plant(&bus).tension_n("fdp"), Some(0.0), "slack");

    write_ok(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[0]);
    settle(&mut bus, 100);
    let stopped_at = spool_ticks(&bus, 1);
    settle(&mut bus, 2000);
    assert_eq!(spool_ticks(&bus, 1), stopped_at, "a slack string holds nothing, nothing turns the spool");
    assert_eq!(bus.servo(1).unwrap().spool_velocity_rad_s(), 0.0);
    assert_eq!(plant(&bus).tension_n("fdp"), Some(0.0));
}

#[test]
fn an_overload_shutdown_leaves_the_finger_where_it_was() {
    let mut bus = bus_for("test-finger.ron");
    let rest = joints(&bus);
    let fdp = truth(&bus, "fdp");
    // Winding the deep flexor far past what the finger allows: the spool stalls at its
    // current limit against the flexed finger until the servo shuts down on Overload.
    write_ok(&mut bus, 1, addr::OPERATING_MODE.address(), &[4]);
    write_ok(&mut bus, 1, addr::TORQUE_ENABLE.address(), &[1]);
    goal(&mut bus, 1, ticks_winding(&fdp, 150.0));
    while bus.servo(1).unwrap().torque_enabled() {
        assert!(bus.now().0 < Duration::from_secs(10), "no overload");
        settle(&mut bus, 5);
    }
    let r = read(&mut bus, 1, addr::HARDWARE_ERROR_STATUS.address(), 1).unwrap();
    assert_eq!(r.data, vec![HardwareErrorStatus::OVERLOAD], "shut down on overload");
    let shut_down = joints(&bus);
    assert!(largest_change(&shut_down, &rest) > 0.5, "flexed hard: {shut_down:?} from {rest:?}");

    settle(&mut bus, 2000);
    let after = joints(&bus);
    let drift = largest_change(&after, &shut_down);
    assert!(drift < 0.05, "the finger moved {drift:.3} rad after the shutdown: {after:?} from {shut_down:?}");
    assert!(plant(&bus).tension_n("fdp").unwrap() > 5.0, "the train still holds the tendon");
}
