//! The control loop on the simulated bus: poses reached, limits clamped before anything is
//! sent, faults ending in the safe state, typing.

use tendon::control::run::{self, address, Controller, CycleView, LoopOptions};
use tendon::control::ControlError;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::control_table::RAD_PER_PULSE;
use tendon::dynamixel::{Client, ClientConfig};
use tendon::hand::Hand;
use tendon::sim::tendon_plant::TendonPlant;
use tendon::sim::{Scenario, SimBus};
use tendon::spool::{MeasuredSpool, Winding};

fn robot_hand() -> Hand {
    Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/robot-hand.ron")).unwrap()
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
fn register_addresses_match_every_model_table() {
    for model in [Model::Xc330T288, Model::Xl330M288, Model::Xm430W350] {
        let t = model.table();
        for (name, addr) in [
            ("operating_mode", address::OPERATING_MODE),
            ("temperature_limit", address::TEMPERATURE_LIMIT),
            ("current_limit", address::CURRENT_LIMIT),
            ("torque_enable", address::TORQUE_ENABLE),
            ("hardware_error_status", address::HARDWARE_ERROR_STATUS),
            ("bus_watchdog", address::BUS_WATCHDOG),
            ("goal_current", address::GOAL_CURRENT),
            ("goal_position", address::GOAL_POSITION),
            ("present_current", address::PRESENT_CURRENT),
            ("present_position", address::PRESENT_POSITION),
            ("present_temperature", address::PRESENT_TEMPERATURE),
        ] {
            assert_eq!(t.register(name).map(|r| r.address), Some(addr), "{} {name}", model.name());
        }
    }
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
        .run(&mut client, &trajectory, &mut |v: &CycleView<'_>| {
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
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sim/robot-hand.ron");
    let mut scenario = Scenario::load(&path).unwrap();
    let plant = TendonPlant::for_scenario(&scenario).unwrap().unwrap();
    let mut measured = Vec::new();
    for t in plant.tendons() {
        let spec = scenario.servos.iter_mut().find(|s| s.id == t.servo_id).unwrap();
        spec.initial_angle_deg = Some((t.taut_ticks() * RAD_PER_PULSE).to_degrees());
        measured.push(Some(MeasuredSpool {
            zero_offset_ticks: t.taut_ticks().round() as i32,
            radius_mm: t.radius_mm,
            direction: if t.direction() > 0.0 { Winding::Positive } else { Winding::Negative },
        }));
    }
    (scenario.build_bus().unwrap(), measured)
}

#[test]
fn every_shipped_pose_is_reached_within_a_degree_by_the_plants_truth_and_the_estimate() {
    let hand = robot_hand();
    for pose in &hand.poses {
        let (bus, measured) = robot_hand_plant();
        let mut client = Client::with_config(bus, client_config());
        let options = LoopOptions { settle_s: 0.5, ..LoopOptions::default() };
        let report =
            run::run_move(&mut client, &hand, &measured, &pose.joints_rad, 0.8, options, &mut ignore)
                .unwrap_or_else(|e| panic!("pose {}: {e}", pose.name));
        let truth = client.transport().tendon_plant().unwrap().joint_angles_rad().to_vec();
        let mut worst = (0.0f64, 0.0f64, String::new());
        for (j, want) in pose.joints_rad.iter().enumerate() {
            let est = (report.estimated_rad[j] - want).abs().to_degrees();
            let tru = (truth[j] - want).abs().to_degrees();
            if est.max(tru) > worst.0.max(worst.1) {
                worst = (est, tru, hand.joints[j].name.clone());
            }
        }
        eprintln!(
            "pose {}: worst joint {} estimate {:.3} deg, truth {:.3} deg off",
            pose.name, worst.2, worst.0, worst.1
        );
        assert!(
            worst.0 < 1.0 && worst.1 < 1.0,
            "pose {}: {worst:?}; notices {:?}",
            pose.name,
            report.notices
        );
    }
}
