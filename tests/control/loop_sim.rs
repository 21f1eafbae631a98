//! The control loop on the simulated bus: poses reached, limits clamped before anything is
//! sent, faults ending in the safe state, typing.

use crate::indirect::{layout, set_their_layout, their_layout};
use crate::rig::{assert_pressed, powered_at_taut};
use crate::support::paths::repo_path;
use crate::support::true_spools::true_spool;

use tendon::bus::Transport;
use tendon::control::bring_up::BusMismatch;
use tendon::control::fault::{FaultKind, SafeState};
use tendon::control::run::{self, Controller, CycleView, LoopOptions};
use tendon::control::safe_state::Found;
use tendon::control::trajectory::Trajectory;
use tendon::control::ControlError;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::status::HardwareErrorStatus;
use tendon::dynamixel::{Client, ClientConfig};
use tendon::hand::Hand;
use tendon::sim::faults::{Fault, FaultInjector};
use tendon::sim::{Scenario, SimBus};
use tendon::solve::{Equilibrium, SimultaneousMode, SimultaneousOptions};
use tendon::spool::{MeasuredSpool, SpoolMap};

fn robot_hand() -> Hand {
    Hand::load(repo_path("hands/robot-hand.ron")).unwrap()
}

fn client_config() -> ClientConfig {
    ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() }
}

/// 20 XC330-T288 spools at 3 Mbit/s, return delay 0, no hand behind them.
fn bare_bus(hand: &Hand) -> SimBus {
    let mut bus = SimBus::with_servos(3_000_000, Model::Xc330T288, 1..=hand.tendon_count() as u8).unwrap();
    for id in 1..=hand.tendon_count() as u8 {
        bus.servo_mut(id).unwrap().configure("return_delay_time", 0).unwrap();
    }
    bus
}

fn no_plant_options() -> LoopOptions {
    LoopOptions { expect_taut: false, ..LoopOptions::default() }
}

fn ignore(_: &CycleView<'_>) -> Result<(), ControlError> {
    Ok(())
}

#[test]
fn every_shipped_pose_is_reached_within_a_degree_as_estimated_from_the_spools() {
    let hand = robot_hand();
    for pose in &hand.poses {
        let mut client = Client::with_config(bare_bus(&hand), client_config());
        let measured = vec![None; hand.tendon_count()];
        let report = run::run_move(
            &mut client,
            &hand,
            &measured,
            &pose.joints_rad,
            0.6,
            no_plant_options(),
            &mut ignore,
        )
        .unwrap_or_else(|e| panic!("pose {}: {e}", pose.name));
        // 0.6 s move + 0.3 s settle at 200 Hz, on the virtual clock.
        assert!((175..=185).contains(&report.cycles), "{} cycles", report.cycles);
        assert_eq!(report.frozen_cycles, 0, "{:?}", report.notices);
        for (j, (est, want)) in report.estimated_rad.iter().zip(&pose.joints_rad).enumerate() {
            let err = (est - want).abs().to_degrees();
            assert!(err < 1.0, "pose {} joint {}: {err:.3} deg off", pose.name, hand.joints[j].name);
        }
        // Every servo was set up: mode 5, torque on, the watchdog armed.
        let bus = client.transport_mut();
        for id in 1..=hand.tendon_count() as u8 {
            let s = bus.servo_mut(id).unwrap();
            assert_eq!(s.register_value("operating_mode"), Some(5));
            assert_eq!(s.register_value("torque_enable"), Some(1));
            assert_eq!(s.register_value("bus_watchdog"), Some(5));
        }
    }
}

#[test]
fn a_target_past_a_joint_limit_is_clamped_before_anything_is_sent() {
    let hand = robot_hand();
    let mut client = Client::with_config(bare_bus(&hand), client_config());
    let measured = vec![None; hand.tendon_count()];
    let mut controller = Controller::start(&mut client, &hand, &measured, no_plant_options()).unwrap();
    let flex = hand.joint_index("index.mcp_flex").unwrap();
    let limit = hand.chains[0].model.joints[1].max_rad;
    let mut target = hand.rest_pose();
    target[flex] = limit + 40f64.to_radians();
    // Record the highest flexion target the loop ever commanded.
    let mut highest = f64::MIN;
    let mut commanded = Vec::new();
    let (trajectory, clamps) = controller.plan_move(&target, 0.4).unwrap();
    assert!(clamps.iter().any(|c| c.index == flex), "{clamps:?}");
    controller
        .run(&trajectory, &mut |v: &CycleView<'_>| {
            highest = highest.max(v.target_rad[flex]);
            commanded = v.commanded_ticks.to_vec();
            Ok(())
        })
        .unwrap();
    assert!(highest <= limit + 1e-12, "commanded {highest} past the limit {limit}");
    // The goal positions the servos received are those of the clamped pose.
    let mut clamped = target.clone();
    controller.clamp_pose(&mut clamped).unwrap();
    let mut pre = tendon::solve::PretensionedLengths::new(&hand);
    tendon::solve::lengths_for_pose(&hand, &clamped, LoopOptions::default().pretension_n, &mut pre).unwrap();
    let servos = controller.servos().to_vec();
    let bus = client.transport_mut();
    for (i, s) in servos.iter().enumerate() {
        let t = &hand.tendons[i];
        let limits = tendon::spool::LengthLimits::new(t.min_length_mm, t.max_length_mm).unwrap();
        let want = s.spool.ticks_for_length(&t.name, pre.lengths_mm[i], limits).unwrap();
        let got = bus.servo_mut(s.id).unwrap().register_value("goal_position").unwrap();
        assert_eq!(got, i64::from(want), "servo {}", s.id);
        assert_eq!(commanded[i], want);
    }
}

/// The robot-hand scenario with every spool started where its tendon is just taut at the
/// reference pose (the hand put at rest before the controller starts), and the spool
/// parameters a perfect calibration would find (zero offset, radius, direction: from the
/// plant's hidden truth; calibration's own accuracy is the calibration tests' business).
/// The controller does not see the true tendon stiffness or slack.
fn robot_hand_plant() -> (SimBus, Vec<Option<MeasuredSpool>>) {
    powered_at_taut(Scenario::load(&repo_path("sim/robot-hand.ron")).unwrap(), &robot_hand())
}

/// The robot-hand scenario as shipped (every spool powered on 3 mm of string short of taut,
/// its count within one turn) with a perfect calibration in the frame the servos count in.
fn robot_hand_as_shipped() -> (SimBus, Vec<Option<MeasuredSpool>>) {
    let path = repo_path("sim/robot-hand.ron");
    let scenario = Scenario::load(&path).unwrap();
    let mut bus = scenario.build_bus().unwrap();
    let tendons = bus.tendon_plant().unwrap().tendons().to_vec();
    let measured = tendons
        .iter()
        .map(|t| {
            let frame = bus.servo_mut(t.servo_id).unwrap().count_frame_ticks();
            Some(true_spool(t, frame))
        })
        .collect();
    (bus, measured)
}

/// Moves `client`'s hand to `pose` by a controller of its own (as each `tendon move` is)
/// and checks every joint within a degree of it as estimated from the spools and as the
/// plant's truth says; the worst (estimate deg, truth deg, joint). The watchdog is left to
/// trip, as when the command exits.
fn move_within_a_degree(
    client: &mut Client<SimBus>,
    hand: &Hand,
    measured: &[Option<MeasuredSpool>],
    pose: &str,
    duration_s: f64,
) -> (f64, f64, String) {
    let options = LoopOptions { settle_s: 0.5, ..LoopOptions::default() };
    let want = hand.pose(pose).unwrap();
    let report = run::run_move(&mut *client, hand, measured, want, duration_s, options, &mut ignore)
        .unwrap_or_else(|e| panic!("pose {pose}: {e}"));
    let truth = client.transport().tendon_plant().unwrap().joint_angles_rad().to_vec();
    let mut worst = (0.0f64, 0.0f64, String::new());
    for (j, want) in want.iter().enumerate() {
        let est = (report.estimated_rad[j] - want).abs().to_degrees();
        let tru = (truth[j] - want).abs().to_degrees();
        if est.max(tru) > worst.0.max(worst.1) {
            worst = (est, tru, hand.joints[j].name.clone());
        }
    }
    assert!(worst.0 < 1.0 && worst.1 < 1.0, "pose {pose}: {worst:?}; notices {:?}", report.notices);
    client.transport_mut().sleep(std::time::Duration::from_millis(300));
    worst
}

#[test]
fn every_shipped_pose_is_reached_within_a_degree_by_the_plants_truth_and_the_estimate() {
    every_pose_within_a_degree(&robot_hand(), robot_hand_plant);
}

/// Each shipped pose of `hand` from a fresh `bus()`, within a degree by the estimate and
/// the plant's truth ([`move_within_a_degree`]).
fn every_pose_within_a_degree(hand: &Hand, bus: impl Fn() -> (SimBus, Vec<Option<MeasuredSpool>>)) {
    for pose in &hand.poses {
        let (bus, measured) = bus();
        let mut client = Client::with_config(bus, client_config());
        let worst = move_within_a_degree(&mut client, hand, &measured, &pose.name, 0.8);
        eprintln!(
            "{} pose {}: worst joint {} estimate {:.3} deg, truth {:.3} deg off",
            hand.name, pose.name, worst.2, worst.0, worst.1
        );
    }
}

/// A fist leaves the middle finger's flexor spool more than half a turn of string from its
/// zero offset and still inside the turn it counted from at power-on: the next controller
/// must see that it is pulling (taut), not take the turn nearest its zero offset (a slack
/// string that would send the finger the wrong way).
#[test]
fn a_controller_after_a_fist_keeps_the_turn_of_a_spool_that_is_pulling() {
    let hand = robot_hand();
    let (bus, measured) = robot_hand_as_shipped();
    let mut client = Client::with_config(bus, client_config());
    for pose in ["fist", "open", "fist", "point", "open"] {
        move_within_a_degree(&mut client, &hand, &measured, pose, 1.5);
    }
}

/// Planning between the start and the run (typing plans fingertip IK for every key, the
/// wrist's too) may take longer than the Bus Watchdog: the run arms it afresh, so the
/// servos take its goals.
#[test]
fn a_run_long_after_the_start_still_moves_the_hand() {
    let (bus, measured) = fault_bus(|_| false, false);
    let hand = test_finger();
    let mut client = Client::with_config(bus, client_config());
    let mut controller = Controller::start(&mut client, &hand, &measured, LoopOptions::default()).unwrap();
    // A long plan: nothing on the bus for longer than the watchdog (100 ms).
    controller.client_mut().transport_mut().sleep(std::time::Duration::from_millis(400));
    let target = hand
        .pose_from_degrees(&[("index.mcp_flex", 40.0), ("index.pip", 30.0), ("index.dip", 15.0)])
        .unwrap();
    let (trajectory, _) = controller.plan_move(&target, 0.8).unwrap();
    let report = controller.run(&trajectory, &mut ignore).unwrap_or_else(|e| panic!("{e}"));
    let truth = client.transport().tendon_plant().unwrap().joint_angles_rad().to_vec();
    for (j, want) in target.iter().enumerate() {
        let off_deg = (truth[j] - want).abs().to_degrees();
        assert!(off_deg < 1.0, "{}: {off_deg:.2} deg off; notices {:?}", hand.joints[j].name, report.notices);
    }
}

fn test_finger() -> Hand {
    Hand::load(repo_path("hands/test-finger.ron")).unwrap()
}

/// The fault scenario with only the faults `keep` selects (and the XL330's over-voltage
/// supply only when `over_voltage`), spools started at their taut ticks, as
/// [`robot_hand_plant`].
fn fault_bus(keep: impl Fn(&Fault) -> bool, over_voltage: bool) -> (SimBus, Vec<Option<MeasuredSpool>>) {
    fault_bus_with(|f| keep(&f).then_some(f), over_voltage)
}

fn fault_bus_with(
    map: impl Fn(Fault) -> Option<Fault>,
    over_voltage: bool,
) -> (SimBus, Vec<Option<MeasuredSpool>>) {
    let path = repo_path("sim/faults.ron");
    let mut scenario = Scenario::load(&path).unwrap();
    scenario.faults = scenario.faults.drain(..).filter_map(map).collect();
    if !over_voltage {
        for s in &mut scenario.servos {
            s.supply_voltage_v = None;
        }
    }
    powered_at_taut(scenario, &test_finger())
}

/// Holds the finger slightly flexed for `seconds`, returning how the loop ended.
fn hold_finger(
    bus: SimBus,
    measured: &[Option<MeasuredSpool>],
    seconds: f64,
) -> (Result<run::RunReport, ControlError>, SimBus) {
    let hand = test_finger();
    let mut client = Client::with_config(bus, client_config());
    let target = hand
        .pose_from_degrees(&[("index.mcp_flex", 20.0), ("index.pip", 20.0), ("index.dip", 10.0)])
        .unwrap();
    let options = LoopOptions { settle_s: seconds, ..LoopOptions::default() };
    let result = match Controller::start(&mut client, &hand, measured, options) {
        Ok(mut c) => c.plan_move(&target, 0.5).and_then(|(t, _)| c.run(&t, &mut ignore)),
        Err(e) => Err(e),
    };
    (result, client.into_transport())
}

/// The faults that sent the hand to its safe state (servo and kind), and the whole message.
fn safe_state_faults(result: &Result<run::RunReport, ControlError>) -> (Vec<(u8, FaultKind)>, String) {
    match result {
        Err(e @ ControlError::Fault { faults, .. }) => {
            (faults.iter().map(|f| (f.id, f.kind.clone())).collect(), e.to_string())
        }
        Err(e) => panic!("expected the safe state, got another error: {e}"),
        Ok(r) => panic!("expected the safe state, the move ended normally: {:?}", r.notices),
    }
}

#[test]
fn the_test_finger_holds_a_pose_without_faults() {
    let (bus, measured) = fault_bus(|_| false, false);
    let (result, _) = hold_finger(bus, &measured, 3.0);
    let report = result.unwrap();
    assert_eq!(report.frozen_cycles, 0, "{:?}", report.notices);
}

#[test]
fn a_second_move_starts_after_the_first_controller_left_the_watchdog_to_trip() {
    let (bus, measured) = fault_bus(|_| false, false);
    let (first, mut bus) = hold_finger(bus, &measured, 0.5);
    first.unwrap();
    // The controller is gone: nothing talks to the servos for longer than the watchdog.
    bus.sleep(std::time::Duration::from_millis(500));
    for id in 1..=5u8 {
        let watchdog = bus.servo_mut(id).unwrap().register_value("bus_watchdog");
        assert_eq!(watchdog, Some(-1), "servo {id}: the watchdog tripped (reads 0xFF)");
    }
    let (second, _) = hold_finger(bus, &measured, 0.5);
    let report = second.unwrap();
    assert_eq!(report.frozen_cycles, 0, "{:?}", report.notices);
}

#[test]
fn a_snapped_tendon_ends_in_the_safe_state_naming_its_servo() {
    let (bus, measured) = fault_bus(|f| matches!(f, Fault::TendonSnap { .. }), false);
    let (result, mut bus) = hold_finger(bus, &measured, 12.0);
    let (faults, text) = safe_state_faults(&result);
    assert!(faults.iter().any(|f| matches!(f, (1, FaultKind::UnexpectedSlack { .. }))), "{text}");
    let safe = result.as_ref().unwrap_err().safe_report().unwrap();
    assert_eq!(safe.state, SafeState::HoldLowCurrent { current_ma: 20.0 }, "{text}");
    assert!(
        safe.servos.iter().all(
            |s| matches!(s.found, Found::Holding { goal_current_ma } if (goal_current_ma - 20.0).abs() <= 1.0)
        ),
        "every servo read back holding at 20 mA: {text}"
    );
    // The safe state: every spool at the hold current, nothing more.
    for id in 1..=5u8 {
        let s = bus.servo_mut(id).unwrap();
        assert_eq!(s.register_value("goal_current"), Some(20), "servo {id}");
    }
}

#[test]
fn an_over_voltage_servo_ends_in_the_safe_state_at_once() {
    let (bus, measured) = fault_bus(|_| false, true);
    let (result, mut bus) = hold_finger(bus, &measured, 2.0);
    // Latched before the start: refused with nothing written, every torque still off.
    let Err(e @ ControlError::HardwareErrorAtStart { .. }) = result else { panic!("{result:?}") };
    let ControlError::HardwareErrorAtStart { faults } = &e else { unreachable!() };
    // Bit 0 of Hardware Error Status: input voltage.
    assert!(
        faults.iter().any(|f| f.id == 5 && f.kind == FaultKind::HardwareError(HardwareErrorStatus(0x01))),
        "{e}"
    );
    for id in 1..=5u8 {
        assert_eq!(bus.servo_mut(id).unwrap().register_value("torque_enable"), Some(0), "servo {id}");
    }
}

#[test]
fn a_stalled_spool_ends_in_the_safe_state_naming_its_servo() {
    let hand = test_finger();
    let (bus, measured) = fault_bus(|f| matches!(f, Fault::StalledSpool { .. }), false);
    let mut client = Client::with_config(bus, client_config());
    let mut c = Controller::start(&mut client, &hand, &measured, LoopOptions::default()).unwrap();
    // Abduct one way, wait past the jam (5 s), abduct the other way: spool 3 cannot follow.
    let one = hand.pose_from_degrees(&[("index.mcp_abd", 12.0), ("index.mcp_flex", 10.0)]).unwrap();
    let other = hand.pose_from_degrees(&[("index.mcp_abd", -12.0), ("index.mcp_flex", 10.0)]).unwrap();
    let mut t = Trajectory::new(c.estimate_rad().to_vec()).unwrap();
    t.move_to(one, 0.5, "one").unwrap().hold(5.5, "wait").unwrap().move_to(other, 0.5, "other").unwrap();
    t.hold(20.0, "hold").unwrap();
    let result = c.run(&t, &mut ignore);
    let (faults, text) = safe_state_faults(&result);
    // Its Goal Current caps its pull below the tendon's limit: the jam shows as a spool
    // that stays off its goal.
    assert!(faults.iter().any(|f| matches!(f, (3, FaultKind::NotFollowing { .. }))), "{text}");
}

#[test]
fn a_servo_that_never_answers_stops_the_start_before_anything_is_sent() {
    let (bus, measured) = fault_bus(|f| matches!(f, Fault::NoReply { .. }), false);
    let (result, mut bus) = hold_finger(bus, &measured, 1.0);
    let err = result.expect_err("the start is refused");
    let ControlError::WrongBus(wrong) = &err else { panic!("{err}") };
    assert!(matches!(&wrong.problems[..], [BusMismatch::Missing { id: 4, .. }]), "{err}");
    for id in [1u8, 2, 3, 5] {
        assert_eq!(bus.servo_mut(id).unwrap().register_value("torque_enable"), Some(0), "servo {id}");
    }
}

#[test]
fn a_servo_that_stops_answering_mid_move_ends_in_the_safe_state_within_its_miss_budget() {
    let hand = test_finger();
    let (bus, measured) = fault_bus(|_| false, false);
    let mut client = Client::with_config(bus, client_config());
    let options = LoopOptions { settle_s: 0.2, ..LoopOptions::default() };
    let mut c = Controller::start(&mut client, &hand, &measured, options).unwrap();
    let target = hand.pose_from_degrees(&[("index.mcp_flex", 20.0)]).unwrap();
    let (t, _) = c.plan_move(&target, 0.3).unwrap();
    c.run(&t, &mut ignore).unwrap();
    c.client_mut().transport_mut().set_faults(FaultInjector::new(1, vec![Fault::NoReply { id: 4 }]));
    let (t, _) = c.plan_move(&hand.rest_pose(), 0.3).unwrap();
    let mut cycles = 0;
    let result = c.run(&t, &mut |_: &CycleView<'_>| {
        cycles += 1;
        Ok(())
    });
    let (faults, text) = safe_state_faults(&result);
    // Frozen while silent, safe once silent for 100 ms: some 20 cycles at 200 Hz, as a
    // cycle waiting out the silent servo's reply runs long and the next ones catch it up
    // (22 with one exchange a cycle; the direct read's temperature sweep, reading the silent
    // servo alone every fifth cycle, waits out that read too and fits fewer).
    let missed = faults
        .iter()
        .find_map(|f| match f {
            (4, FaultKind::NoReply { missed_cycles }) => Some(*missed_cycles),
            _ => None,
        })
        .unwrap_or_else(|| panic!("{text}"));
    assert!((10..=22).contains(&missed), "{text}");
    assert_eq!(cycles, missed - 1, "every missed cycle but the last frozen, the last one safe");
    // The silent servo cannot be read back: the report says so, the others are safe.
    let Err(e) = &result else { unreachable!() };
    let safe = e.safe_report().unwrap();
    assert_eq!(safe.unsafe_servos().map(|s| s.id).collect::<Vec<_>>(), [4], "{safe}");
    assert!(
        safe.unsafe_servos().all(|s| matches!(s.found, Found::NoAnswer { .. })),
        "its state is unknown, not energised: {text}"
    );
    // Nor can its indirect addresses be put back: said, not tried again.
    assert_eq!(safe.indirect_unrestored, [(4, "no answer".to_string())], "{text}");
}

#[test]
fn an_overheating_servo_is_held_at_zero_current_while_it_cools() {
    // The scenario's overheating servo, heating 200 times faster still so that a modest
    // holding current takes it past its limit within seconds.
    let (bus, measured) = fault_bus_with(
        |f| match f {
            Fault::Overheat { id, heating_factor } => {
                Some(Fault::Overheat { id, heating_factor: heating_factor * 200.0 })
            }
            _ => None,
        },
        false,
    );
    let hand = test_finger();
    // A servo that heats and cools ten times faster than the model's 30 s, to keep the
    // test short (the plant is slow to solve while a spool is limp).
    let mut bus = bus;
    let servo = bus.servo_mut(2).unwrap();
    let physics = tendon::sim::servo::ServoPhysics { thermal_time_constant_s: 3.0, ..*servo.physics() };
    servo.set_physics(physics);
    let mut client = Client::with_config(bus, client_config());
    // 50 Hz keeps it quick.
    let options = LoopOptions { rate_hz: 50.0, settle_s: 4.0, ..LoopOptions::default() };
    let mut c = Controller::start(&mut client, &hand, &measured, options).unwrap();
    let target = hand
        .pose_from_degrees(&[("index.mcp_flex", 20.0), ("index.pip", 20.0), ("index.dip", 10.0)])
        .unwrap();
    let (t, _) = c.plan_move(&target, 0.5).unwrap();
    let result = c.run(&t, &mut ignore);
    let notices = match &result {
        Ok(r) => r.notices.clone(),
        Err(e) => panic!("{e}"),
    };
    let held = notices.iter().position(|n| n.starts_with("servo 2:") && n.contains("held at zero current"));
    let cooled = notices.iter().position(|n| n.starts_with("servo 2: cooled"));
    assert!(held.is_some() && cooled > held, "{notices:?}");
    assert!(notices.iter().any(|n| n.starts_with("servo 2: restored after reboot")), "{notices:?}");
}

#[test]
fn typing_the_quick_brown_fox_presses_every_reachable_key() {
    use tendon::control::keyboard::{KeyboardLayout, SkipReason, StrokeTiming};
    use tendon::control::typing;
    let hand = robot_hand();
    let layout = KeyboardLayout::load(&repo_path("keyboards/qwerty.ron")).unwrap();
    let text = "the quick brown fox";
    let plan = typing::plan_text(&hand, &layout, text, &StrokeTiming::default()).unwrap();
    // Every character has a key and a finger; the ones left out are out of reach, among
    // them the little finger's top-row keys (the paper's finding).
    assert!(
        plan.skipped.iter().all(|s| matches!(s.reason, SkipReason::Unreachable { .. })),
        "{:?}",
        plan.skipped
    );
    assert!(plan.skipped.iter().any(|s| matches!(&s.reason, SkipReason::Unreachable { key, digit, .. }
        if *digit == tendon::control::keyboard::Digit::Little && layout.key(key).unwrap().position_mm.y > 110.0)));
    assert_eq!(plan.strokes.len() + plan.skipped.len(), text.chars().count());
    assert!(plan.strokes.len() >= 10, "{} keys typed", plan.strokes.len());

    let (bus, measured) = robot_hand_plant();
    let mut client = Client::with_config(bus, client_config());
    let mut c = Controller::start(&mut client, &hand, &measured, LoopOptions::default()).unwrap();
    let lead_in = 0.8;
    let (trajectory, _) = typing::typing_trajectory(&hand, &plan, c.estimate_rad(), lead_in).unwrap();
    let press_at: Vec<f64> = plan.strokes.iter().map(|s| lead_in + s.pressed_at_s).collect();
    let mut at_press: Vec<Option<Vec<f64>>> = vec![None; press_at.len()];
    let report = c
        .run(&trajectory, &mut |v: &CycleView<'_>| {
            for (k, &t) in press_at.iter().enumerate() {
                if at_press[k].is_none() && v.trajectory_s >= t {
                    at_press[k] = Some(v.estimated_rad.to_vec());
                }
            }
            Ok(())
        })
        .unwrap();
    eprintln!(
        "typed {} keys in {} cycles ({:.2} s)",
        plan.strokes.len(),
        report.cycles,
        report.timing.span_s
    );
    assert!(report.timing.span_s >= trajectory.duration_s() - 0.01);
    let chains = typing::digit_chains(&hand);
    for (k, s) in plan.strokes.iter().enumerate() {
        let q = at_press[k].as_ref().unwrap();
        let tip = tendon::solve::fingertip(&hand, chains[s.digit.index()].unwrap(), q).unwrap();
        let key = layout.key(&s.key).unwrap();
        assert_pressed(s.ch, tip, key);
    }
}

#[test]
fn an_overloaded_servo_is_rebooted_within_its_budget_then_the_hand_goes_safe() {
    let hand = robot_hand();
    let (mut bus, measured) = robot_hand_plant();
    // Spool 1 (the index flexor) jams; the loop drives it at its Current Limit, so the
    // servo latches Overload. Each reboot restores it, it jams again. At 450 mA the stall
    // tension (about 69 N) stays under the tendon's 80 N.
    bus.servo_mut(1).unwrap().configure("current_limit", 450).unwrap();
    bus.servo_mut(1).unwrap().set_spool_locked(true);
    // Another program's indirect addresses: a reboot resets the loop's (RAM), which maps
    // them again before it reads the servo through them, and the safe state puts these back.
    set_their_layout(&mut bus, 1..=20);
    let mut client = Client::with_config(bus, client_config());
    let options = LoopOptions { goal_current_ma: 450.0, expect_taut: false, ..LoopOptions::default() };
    let mut c = Controller::start(&mut client, &hand, &measured, options).unwrap();
    // A small flexion: the jammed flexor's servo pushes up to its limit and stays there.
    let flex = hand.pose_from_degrees(&[("index.mcp_flex", 10.0)]).unwrap();
    let (mut t, _) = c.plan_move(&flex, 0.5).unwrap();
    t.hold(30.0, "hold").unwrap();
    let mut jammed_ticks = Vec::new();
    let result = c.run(&t, &mut |v: &CycleView<'_>| {
        jammed_ticks.extend(v.measured_ticks[0]);
        Ok(())
    });
    let (faults, text) = safe_state_faults(&result);
    let notices = c.take_notices();
    assert!(faults.contains(&(1, FaultKind::RebootBudgetSpent { reboots: 5 })), "{text}; {notices:?}");
    let reboots = notices.iter().filter(|n| n.starts_with("servo 1: overload, reboot")).count();
    let restored = notices.iter().filter(|n| n.starts_with("servo 1: restored after reboot")).count();
    assert_eq!((reboots, restored), (5, 5), "{notices:?}");
    // Never a reading through reset addresses (Indirect Data would read 0 ticks): the
    // jammed spool reads where it jammed throughout.
    let first = jammed_ticks[0];
    assert!(jammed_ticks.iter().all(|&t| (t - first).abs() < 400), "{first}: {jammed_ticks:?}");
    let safe = result.as_ref().unwrap_err().safe_report().unwrap();
    assert!(safe.indirect_unrestored.is_empty(), "{safe}");
    drop(c);
    for id in 1..=20 {
        assert_eq!(layout(client.transport_mut(), id), their_layout(id), "servo {id}");
    }
}

/// Loads a calibration file into the controller's spool parameters as `tendon move
/// --calib FILE` does: each tendon of the file to the hand's tendon of that name, the
/// measured spool where the calibration succeeded (nominal otherwise).
fn measured_from_file(hand: &Hand, path: &std::path::Path) -> Vec<Option<MeasuredSpool>> {
    let file = tendon::calib::file::load(path).unwrap();
    assert_eq!(file.hand, hand.name);
    let mut out = vec![None; hand.tendon_count()];
    for t in &file.tendons {
        out[hand.tendon_index(&t.tendon).unwrap()] = t.measured();
    }
    out
}

/// The test finger's poses in the order the calibrated test visits them (each from the
/// one before; `moves_by_controllers_of_their_own...` and `..._straight_from_rest` take
/// other orders).
const FINGER_POSE_ORDER: [&str; 5] = ["open", "hook", "point", "fist", "rest"];

#[test]
fn after_its_own_calibration_the_test_finger_reaches_every_shipped_pose_within_a_degree() {
    use tendon::calib::procedure::{calibrate, CalibrateOptions};
    let hand = test_finger();
    let mut names: Vec<&str> = hand.poses.iter().map(|p| p.name.as_str()).collect();
    names.sort_unstable();
    let mut order = FINGER_POSE_ORDER.to_vec();
    order.sort_unstable();
    assert_eq!(names, order, "every shipped pose is visited");

    // A plant whose hidden spools are not the hand file's: radii, zero offsets, tendon
    // stiffness and slack drawn from the seed; the spools start wherever they are.
    let path = repo_path("sim/test-finger.ron");
    let scenario = Scenario::load(&path).unwrap().with_plant_seed(21);
    let mut client = Client::with_config(scenario.build_bus().unwrap(), client_config());
    let radius_off: Vec<f64> = {
        let plant = client.transport().tendon_plant().unwrap();
        hand.tendons
            .iter()
            .map(|t| (plant.tendon(&t.name).unwrap().radius_mm / t.spool.radius_mm - 1.0).abs())
            .collect()
    };
    assert!(radius_off.iter().any(|&d| d > 0.01), "true radii {radius_off:?} off nominal");

    // The real procedure on the bus, saved to a file of its own (never the repo's calib/),
    // read back as `tendon move --calib` reads it.
    let dir = std::env::temp_dir().join(format!("tendon-control-calib-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("test-finger.ron");
    let options = CalibrateOptions { out: Some(out.clone()), ..CalibrateOptions::default() };
    let run = calibrate(&mut client, &hand, &options, &mut |_| {}).unwrap();
    let failed: Vec<_> = run.failed().map(|t| (&t.calib.tendon, &t.calib.status)).collect();
    assert!(failed.is_empty(), "{failed:?}");
    let measured = measured_from_file(&hand, &out);
    let _ = std::fs::remove_dir_all(&dir);
    let plant = client.transport().tendon_plant().unwrap();
    for (t, m) in hand.tendons.iter().zip(&measured) {
        let (m, truth) = (m.expect("calibrated"), plant.tendon(&t.name).unwrap());
        eprintln!(
            "{}: radius {:.3} mm (true {:.3}), zero offset {} ticks (true {:.1})",
            t.name,
            m.radius_mm,
            truth.radius_mm,
            m.zero_offset_ticks,
            truth.taut_ticks()
        );
    }

    // Then the loop, from where calibration left the finger (at rest, every spool a few
    // mm short of taut), to every pose in turn.
    let options = LoopOptions { settle_s: 0.5, ..LoopOptions::default() };
    let mut c = Controller::start(&mut client, &hand, &measured, options).unwrap();
    let mut worst = (0.0f64, 0.0f64);
    for name in FINGER_POSE_ORDER {
        let want = hand.pose(name).unwrap();
        let (t, _) = c.plan_move(want, 1.5).unwrap();
        let report = c
            .run(&t, &mut ignore)
            .unwrap_or_else(|e| panic!("pose {name}: {e}; notices {:?}", c.take_notices()));
        let truth = c.client().transport().tendon_plant().unwrap().joint_angles_rad().to_vec();
        for (j, want) in want.iter().enumerate() {
            let est = (report.estimated_rad[j] - want).abs().to_degrees();
            let tru = (truth[j] - want).abs().to_degrees();
            assert!(
                est < 1.0 && tru < 1.0,
                "pose {name} joint {}: estimate {est:.3} deg, truth {tru:.3} deg off",
                hand.joints[j].name
            );
            worst = (worst.0.max(est), worst.1.max(tru));
        }
    }
    eprintln!("after calibration, worst joint error: estimate {:.3} deg, truth {:.3} deg", worst.0, worst.1);
}

/// Straight from rest to each shipped pose of the test finger, hook and fist included:
/// poses the chain cannot hold with all five tendons pulling are planned with the
/// tendons they need no pull from let go slack, and no spool pulls past its tendon's limit.
#[test]
fn the_test_finger_reaches_each_shipped_pose_straight_from_rest() {
    let hand = test_finger();
    for pose in &hand.poses {
        let (bus, measured) = fault_bus(|_| false, false);
        let mut client = Client::with_config(bus, client_config());
        let worst = move_within_a_degree(&mut client, &hand, &measured, &pose.name, 1.5);
        eprintln!(
            "test finger, rest -> {}: worst joint {} estimate {:.3} deg, truth {:.3} deg off",
            pose.name, worst.2, worst.0, worst.1
        );
        for (i, t) in hand.tendons.iter().enumerate() {
            let servo = client.transport_mut().servo_mut(t.spool.servo_id).unwrap();
            let goal_ma = servo.register_value("goal_current").unwrap() as f64;
            let kt = Model::Xc330T288.motor().torque_constant_nm_per_a();
            let radius_mm = measured[i].unwrap().radius_mm;
            let stall_n = goal_ma * 1e-3 * kt / (radius_mm * 1e-3);
            assert!(
                stall_n <= t.max_tension_n,
                "{}: Goal Current {goal_ma} mA pulls {stall_n:.1} N at stall",
                t.name
            );
        }
    }
}

/// Each `tendon move` is a controller of its own, starting from where the last one left
/// the finger: a fist leaves the flexor spools most of a turn from their zero offsets,
/// and the next start must keep the servos' own turn count rather than match the nearest
/// turn (which curled the finger onto its stops on the way to `point`).
#[test]
fn moves_by_controllers_of_their_own_start_from_where_the_last_left_the_finger() {
    let hand = test_finger();
    let (bus, measured) = fault_bus(|_| false, false);
    let mut client = Client::with_config(bus, client_config());
    for name in ["fist", "point", "hook", "fist", "open", "fist", "rest"] {
        move_within_a_degree(&mut client, &hand, &measured, name, 1.5);
    }
}

/// A reboot (as a power cycle) restarts each servo's count within one turn of its Homing
/// Offset, with the finger open (unpowered, the spools hold it there): the turns the first
/// controller matched at power-on stay in the Homing Offsets, the next controller matches
/// them again, and the controllers after it, the finger left in a fist, find the servos in
/// the calibration's frame.
#[test]
fn after_a_reboot_the_turns_are_matched_and_kept_in_the_homing_offset() {
    let hand = test_finger();
    let (bus, measured) = fault_bus(|_| false, false);
    let mut client = Client::with_config(bus, client_config());
    let reach = |client: &mut Client<SimBus>, name: &str| {
        move_within_a_degree(client, &hand, &measured, name, 1.5);
    };
    reach(&mut client, "open");
    let before: Vec<i64> = (1..=5u8)
        .map(|id| client.transport_mut().servo_mut(id).unwrap().register_value("present_position").unwrap())
        .collect();
    for id in 1..=5u8 {
        client.reboot(id).unwrap();
    }
    client.transport_mut().sleep(std::time::Duration::from_millis(500));
    let after: Vec<i64> = (1..=5u8)
        .map(|id| client.transport_mut().servo_mut(id).unwrap().register_value("present_position").unwrap())
        .collect();
    for id in 1..=5u8 {
        let servo = client.transport_mut().servo_mut(id).unwrap();
        let homing = servo.register_value("homing_offset").unwrap();
        let (b, a) = (before[usize::from(id) - 1], after[usize::from(id) - 1]);
        assert!(
            (homing..homing + 4096).contains(&a),
            "servo {id}: count {a} restarts within a turn of {homing}"
        );
        assert!((a - b).abs() <= 3, "servo {id}: the unpowered spool held the open finger: {b} -> {a}");
    }
    reach(&mut client, "fist");
    let homing: Vec<i64> = (1..=5u8)
        .map(|id| client.transport_mut().servo_mut(id).unwrap().register_value("homing_offset").unwrap())
        .collect();
    assert!(homing.iter().any(|&h| h != 0) && homing.iter().all(|h| h % 4096 == 0), "{homing:?}");
    reach(&mut client, "point");
    reach(&mut client, "fist");
    reach(&mut client, "open");
}

/// The loop prepares each cycle's command while the previous reply is on the wire: every
/// cycle must still send the (limited) targets of its own trajectory instant.
#[test]
fn every_cycle_sends_the_targets_of_its_own_trajectory_instant() {
    let hand = robot_hand();
    let mut client = Client::with_config(bare_bus(&hand), client_config());
    let measured = vec![None; hand.tendon_count()];
    let mut controller = Controller::start(&mut client, &hand, &measured, no_plant_options()).unwrap();
    assert!(controller.uses_fast_sync_read());
    let (trajectory, _) = controller.plan_move(&hand.poses[1].joints_rad, 0.4).unwrap();
    let mut sent: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut observe = |view: &CycleView<'_>| -> Result<(), ControlError> {
        if view.sent {
            sent.push((view.trajectory_s, view.target_rad.to_vec()));
        }
        Ok(())
    };
    let report = controller.run(&trajectory, &mut observe).unwrap();
    assert_eq!(report.frozen_cycles, 0);
    assert!(sent.len() > 100, "{} cycles sent", sent.len());
    for (k, (t_s, target)) in sent.iter().enumerate() {
        let mut want = trajectory.sample(t_s.min(trajectory.duration_s())).position_rad;
        controller.clamp_pose(&mut want).unwrap();
        let off = want.iter().zip(target).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(off < 1e-9, "cycle {k} at {t_s} s: targets {off} rad off");
    }
}

/// Each cycle's joint estimate and row are made while the next cycle is on the wire: still
/// one row per cycle, in order, and the last row (made after the loop) is the estimate the
/// run reports.
#[test]
fn every_cycle_gets_its_row_and_the_last_row_is_the_reported_estimate() {
    let hand = robot_hand();
    let (bus, measured) = robot_hand_plant();
    let mut client = Client::with_config(bus, client_config());
    let options = LoopOptions { settle_s: 0.5, ..LoopOptions::default() };
    let mut rows: Vec<(f64, Vec<f64>, Vec<Option<i32>>)> = Vec::new();
    let mut observe = |v: &CycleView<'_>| -> Result<(), ControlError> {
        rows.push((v.time_s, v.estimated_rad.to_vec(), v.measured_ticks.to_vec()));
        Ok(())
    };
    let want = hand.pose("fist").unwrap();
    let report = run::run_move(&mut client, &hand, &measured, want, 0.8, options, &mut observe).unwrap();
    assert_eq!(rows.len() as u64, report.cycles);
    assert!(rows.windows(2).all(|w| w[1].0 > w[0].0), "rows in cycle order");
    let (_, last_estimate, _) = rows.last().unwrap();
    assert_eq!(last_estimate, &report.estimated_rad);
    // The finger moved: the estimates change with the readings along the way.
    let changed = rows.windows(2).filter(|w| w[1].2 != w[0].2 && w[1].1 != w[0].1).count();
    assert!(changed > rows.len() / 4, "{changed} of {} rows moved", rows.len());
    // Each row's estimate is the one of that row's own readings: the same solve, from the
    // previous row's estimate, on the string the row's ticks leave.
    let mut rest_mm = vec![0.0; hand.tendon_count()];
    tendon::solve::tendon_lengths(&hand, &hand.rest_pose(), &mut rest_mm).unwrap();
    let spools: Vec<SpoolMap> = measured
        .iter()
        .zip(&rest_mm)
        .map(|(m, &rest)| {
            let m = m.unwrap();
            SpoolMap::new(m.zero_offset_ticks, m.radius_mm, m.direction, rest).unwrap()
        })
        .collect();
    let solve = SimultaneousOptions {
        mode: SimultaneousMode::Spring,
        max_iterations: 50,
        step_tolerance_rad: 1e-9,
        length_tolerance_mm: 0.05,
        pretension_n: options.pretension_n,
    };
    let mut eq = Equilibrium::new(&hand);
    for (k, w) in rows.windows(2).enumerate() {
        let ((_, before, _), (_, estimate, ticks)) = (&w[0], &w[1]);
        let lengths: Vec<f64> =
            spools.iter().zip(ticks).map(|(s, t)| s.available_string_length_mm(t.unwrap())).collect();
        eq.joints_rad.clone_from(before);
        let _ = tendon::solve::solve_lengths(&hand, &lengths, &solve, &mut eq);
        let off = eq.joints_rad.iter().zip(estimate).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(off < 1e-9, "row {}: estimate {off} rad from the one of its own readings", k + 1);
    }
}

/// The setup's exchanges wait as one-shot commands do: replies 3 ms late (a busy machine,
/// a simulator short of CPU) do not stop the start, and the loop gets its own, short margin
/// back, so the same late replies count as missed there.
#[test]
fn replies_late_for_the_loop_still_set_the_hand_up_and_the_loop_keeps_its_margin() {
    let hand = robot_hand();
    let mut bus = bare_bus(&hand);
    bus.set_faults(FaultInjector::new(7, vec![Fault::LateReplies { probability: 1.0, delay_us: 3_000 }]));
    let mut client = Client::with_config(bus, client_config());
    let measured = vec![None; hand.tendon_count()];
    let mut controller = Controller::start(&mut client, &hand, &measured, no_plant_options())
        .unwrap_or_else(|e| panic!("start with 3 ms late replies: {e}"));
    assert_eq!(
        controller.client().config().margin_us,
        client_config().margin_us,
        "the loop's margin is back"
    );
    let mut trajectory = Trajectory::new(controller.estimate_rad().to_vec()).unwrap();
    trajectory.hold(0.05, "hold").unwrap();
    let result = controller.run(&trajectory, &mut ignore);
    match &result {
        Err(ControlError::Fault { faults, .. }) => {
            assert!(faults.iter().any(|f| matches!(f.kind, FaultKind::NoReply { .. })), "{result:?}")
        }
        // The run's notices are text: no variant to match.
        Ok(r) => assert!(r.notices.iter().any(|n| n.contains("no reply")), "{r:?}"),
        Err(e) => panic!("expected late replies to count as missed, got {e:?}"),
    }
}

/// The coupled robot hand (`hands/robot-hand-coupled.ron`, `sim/robot-hand-coupled.ron`):
/// servo 9 pulls the ring and little flexors through one whiffletree. The loop drives it as
/// one servo from the mean of the two paths; the plant's truth says where the fingers went.
#[test]
fn the_coupled_robot_hand_reaches_every_shipped_pose_with_one_spool_for_two_flexors() {
    let hand = Hand::load(repo_path("hands/robot-hand-coupled.ron")).unwrap();
    assert!(hand.tendons[hand.tendon_index("flex_ring_little").unwrap()].splits());
    every_pose_within_a_degree(&hand, || {
        powered_at_taut(Scenario::load(&repo_path("sim/robot-hand-coupled.ron")).unwrap(), &hand)
    });
}

/// A pose the whiffletree can hold with the two fingers apart: the ring curled, the little
/// half open, both held by their extensors against the one flexor's shared pull.
#[test]
fn the_coupled_robot_hand_holds_the_ring_curled_and_the_little_half_open() {
    let hand = Hand::load(repo_path("hands/robot-hand-coupled.ron")).unwrap();
    let want = hand
        .pose_from_degrees(&[
            ("ring.mcp_flex", 70.0),
            ("ring.pip", 80.0),
            ("little.mcp_flex", 20.0),
            ("little.pip", 30.0),
        ])
        .unwrap();
    let scenario = Scenario::load(&repo_path("sim/robot-hand-coupled.ron")).unwrap();
    let (bus, measured) = powered_at_taut(scenario, &hand);
    let mut client = Client::with_config(bus, client_config());
    let options = LoopOptions { settle_s: 0.5, ..LoopOptions::default() };
    let report = run::run_move(&mut client, &hand, &measured, &want, 0.8, options, &mut ignore).unwrap();
    let truth = client.transport().tendon_plant().unwrap().joint_angles_rad().to_vec();
    for (j, w) in want.iter().enumerate() {
        let (est, tru) =
            ((report.estimated_rad[j] - w).abs().to_degrees(), (truth[j] - w).abs().to_degrees());
        assert!(
            est < 1.0 && tru < 1.0,
            "{}: estimate {est:.3} deg, truth {tru:.3} deg off",
            hand.joints[j].name
        );
    }
}

/// `hand_ron` with each joint named in `scales` (`mcp_flex`, `pip`, ...) `scale` times as
/// stiff, in every chain.
fn with_joint_stiffness(hand_ron: &str, scales: &[(&str, f64)]) -> String {
    let mut out = String::with_capacity(hand_ron.len());
    let mut rest = hand_ron;
    const KEY: &str = "stiffness_nmm_per_rad: ";
    while let Some(at) = rest.find("(name: \"") {
        let (head, tail) = rest.split_at(at + 8);
        out.push_str(head);
        let name = &tail[..tail.find('"').unwrap()];
        let next_entry = tail.find("(name: \"").unwrap_or(tail.len());
        match (scales.iter().find(|(j, _)| *j == name), tail[..next_entry].find(KEY)) {
            (Some(&(_, scale)), Some(k)) => {
                let from = k + KEY.len();
                let len = tail[from..].find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap();
                let value: f64 = tail[from..from + len].parse().unwrap();
                out.push_str(&tail[..from]);
                out.push_str(&format!("{:.4}", value * scale));
                rest = &tail[from + len..];
            }
            _ => rest = tail,
        }
    }
    out.push_str(rest);
    out
}

/// The scenario `file` with its plant on `hand_file`'s joints scaled by `scales` (written to
/// `plant_hand`), powered on at taut for `hand`: the bus and a perfect calibration.
fn on_joints_scaled(
    file: &str,
    hand_file: &str,
    hand: &Hand,
    scales: &[(&str, f64)],
    plant_hand: &std::path::Path,
) -> (SimBus, Vec<Option<MeasuredSpool>>) {
    let source = std::fs::read_to_string(repo_path(hand_file)).unwrap();
    let changed = with_joint_stiffness(&source, scales);
    assert_ne!(changed, source);
    std::fs::write(plant_hand, changed).unwrap();
    let mut scenario = Scenario::load(&repo_path(file)).unwrap();
    scenario.plant.as_mut().unwrap().hand = Some(plant_hand.display().to_string());
    powered_at_taut(scenario, hand)
}

/// The fist on joints up to 20 % softer and stiffer than the hand file says, joint by
/// joint (the plant's hidden truth; the controller plans with the file's): every tendon
/// the plan leaves pulling is clear of the slack threshold by a margin, so no slack
/// fault, and the fist is reached by the estimate and by the plant's truth on both hands.
/// (A fist planned with the test finger's interossei a tick above slack faulted on an MCP
/// 18 % softer than its file's.)
#[test]
fn the_fist_holds_on_joints_a_fifth_softer_or_stiffer_than_the_model() {
    let dir = std::env::temp_dir().join(format!("tendon-stiffness-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let patterns: [&[(&str, f64)]; 4] = [
        &[("mcp_flex", 0.8)],
        &[("mcp_flex", 1.2)],
        &[("mcp_flex", 0.8), ("mcp_abd", 0.8), ("pip", 0.8), ("dip", 0.8), ("cmc_flex", 0.8), ("ip", 0.8)],
        &[("mcp_flex", 1.2), ("mcp_abd", 1.2), ("pip", 1.2), ("dip", 1.2), ("cmc_flex", 1.2), ("ip", 1.2)],
    ];
    for (file, hand_file, hand) in [
        ("sim/test-finger.ron", "hands/test-finger.ron", test_finger()),
        ("sim/robot-hand.ron", "hands/robot-hand.ron", robot_hand()),
    ] {
        for (k, scales) in patterns.iter().enumerate() {
            let plant_hand = dir.join(format!("{}-{k}.ron", hand.name));
            let (bus, measured) = on_joints_scaled(file, hand_file, &hand, scales, &plant_hand);
            let mut client = Client::with_config(bus, client_config());
            let worst = move_within_a_degree(&mut client, &hand, &measured, "fist", 1.5);
            eprintln!(
                "{}, joint stiffness {scales:?}, fist: worst joint {} estimate {:.3} deg, truth {:.3} deg off",
                hand.name, worst.2, worst.0, worst.1
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// On joints that are softer and stiffer than the file's by turns (each up to 20 %), a
/// fist the move calls reached is within the tolerance by the plant's truth; where the
/// spools cannot tell (a joint their taut tendons do not pin), the end of the move says so
/// and does not claim it.
#[test]
fn a_fist_claimed_reached_on_joints_unlike_the_model_is_there_by_the_plants_truth() {
    use tendon::control::target::EndOfMove;
    let dir = std::env::temp_dir().join(format!("tendon-claims-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let patterns: [&[(&str, f64)]; 2] = [
        &[("mcp_flex", 0.8), ("pip", 1.2), ("dip", 0.8), ("mcp_abd", 1.2), ("cmc_flex", 0.8), ("ip", 1.2)],
        &[("mcp_flex", 1.2), ("pip", 0.8), ("dip", 1.2), ("mcp_abd", 0.8), ("cmc_flex", 1.2), ("ip", 0.8)],
    ];
    const TOLERANCE_DEG: f64 = 2.0;
    let mut doubted = 0;
    for (file, hand_file, hand) in [
        ("sim/test-finger.ron", "hands/test-finger.ron", test_finger()),
        ("sim/robot-hand.ron", "hands/robot-hand.ron", robot_hand()),
    ] {
        for (k, scales) in patterns.iter().enumerate() {
            let plant_hand = dir.join(format!("{}-{k}.ron", hand.name));
            let (bus, measured) = on_joints_scaled(file, hand_file, &hand, scales, &plant_hand);
            let mut client = Client::with_config(bus, client_config());
            let options = LoopOptions { settle_s: 0.5, ..LoopOptions::default() };
            let want = hand.pose("fist").unwrap();
            let report = run::run_move(&mut client, &hand, &measured, want, 1.5, options, &mut ignore)
                .unwrap_or_else(|e| panic!("{}: {e}", hand.name));
            let truth = client.transport().tendon_plant().unwrap().joint_angles_rad().to_vec();
            let end = EndOfMove::judge(
                &hand,
                &report.estimated_rad,
                &report.tensions_n,
                want,
                options.slack_below_n,
            );
            let truth_off = tendon::control::target::worst_joint(&truth, want);
            eprintln!(
                "{} {scales:?}: estimate {:.2} deg off ({}), truth {:.2} deg off ({}); reached {}; {:?}",
                hand.name,
                end.worst.off_deg,
                hand.joints[end.worst.joint].name,
                truth_off.off_deg,
                hand.joints[truth_off.joint].name,
                end.reached(TOLERANCE_DEG),
                end.doubts(&hand)
            );
            if end.reached(TOLERANCE_DEG) {
                assert!(
                    truth_off.within(TOLERANCE_DEG),
                    "{}: claimed reached, truth {truth_off:?}",
                    hand.name
                );
            } else {
                doubted += 1;
                assert!(!end.doubts(&hand).is_empty() || !end.worst.within(TOLERANCE_DEG));
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("{doubted} of 4 fists not claimed");
}
