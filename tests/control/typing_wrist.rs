//! The typing hand with a wrist: the robot hand on a two-axis wrist (hands/robot-hand-wrist.ron,
//! sim/robot-hand-wrist.ron) reaches keys no finger reaches from the home wrist pose, and the
//! demo's path (reach-aware assignment, the wrist hand, the shipped calibration, the control
//! loop on the simulator) presses every key of "hello world".

use crate::rig::{assert_pressed, powered_at_taut};
use crate::support::paths::repo_path;

use tendon::calib::select::{self, SelectOptions};
use tendon::control::keyboard::{Assignment, Digit, KeyboardLayout, SkipReason, StrokeTiming, TypingPlan};
use tendon::control::run::{ClientHandle, Controller, CycleView, LoopOptions};
use tendon::control::trajectory::Trajectory;
use tendon::control::typing;
use tendon::dynamixel::{Client, ClientConfig};
use tendon::hand::Hand;
use tendon::sim::tendon_plant::TendonPlant;
use tendon::sim::{Scenario, SimBus};
use tendon::solve;
use tendon::spool::MeasuredSpool;

fn wrist_hand() -> Hand {
    Hand::load(repo_path("hands/robot-hand-wrist.ron")).unwrap()
}

fn qwerty() -> KeyboardLayout {
    KeyboardLayout::load(&repo_path("keyboards/qwerty.ron")).unwrap()
}

/// The wrist hand's plant, the servos at the taut position, spools calibrated from the truth.
fn wrist_hand_plant(hand: &Hand) -> (SimBus, Vec<Option<MeasuredSpool>>) {
    powered_at_taut(Scenario::load(&repo_path("sim/robot-hand-wrist.ron")).unwrap(), hand)
}

#[test]
fn the_wrist_hand_is_the_robot_hand_plus_a_two_axis_wrist_on_servos_21_to_24() {
    let hand = wrist_hand();
    let plain = Hand::load(repo_path("hands/robot-hand.ron")).unwrap();
    let w = hand.wrist.expect("a wrist chain");
    assert_eq!(hand.chains[w].name, "wrist");
    let wrist_joints: Vec<&str> = hand.joints[hand.chain_joints(w)].iter().map(|j| j.name.as_str()).collect();
    assert_eq!(wrist_joints, ["wrist.flex", "wrist.dev"]);
    assert_eq!(hand.joint_count(), plain.joint_count() + 2);
    assert_eq!(hand.tendon_count(), plain.tendon_count() + 4);
    let mut ids: Vec<u8> = hand.tendons.iter().map(|t| t.spool.servo_id).collect();
    ids.sort_unstable();
    assert_eq!(ids, (1..=24).collect::<Vec<u8>>());
    for j in hand.chain_joints(w) {
        let joint = hand.joint(&hand.joints[j]);
        assert!(joint.min_rad < 0.0 && joint.max_rad > 0.0, "{}", hand.joints[j].name);
    }
    // At zero wrist angles the hand frame is the forearm frame.
    let q = hand.rest_pose();
    assert!(typing::forearm_from_hand(&hand, &q).abs_diff_eq(glam::DAffine3::IDENTITY, 1e-12));
    // The scenario parses and puts the plant's wrist tendons on servos 21..24.
    let scenario = Scenario::load(&repo_path("sim/robot-hand-wrist.ron")).unwrap();
    assert_eq!(scenario.servos.len(), 24);
    let plant = TendonPlant::for_scenario(&scenario).unwrap().unwrap();
    for (name, id) in
        [("wrist_flexor", 21), ("wrist_extensor", 22), ("wrist_radial", 23), ("wrist_ulnar", 24)]
    {
        assert_eq!(plant.tendons().iter().find(|t| t.name == name).unwrap().servo_id, id, "{name}");
    }
}

#[test]
fn the_wrist_reaches_a_key_the_fingers_alone_cannot() {
    let hand = wrist_hand();
    let layout = qwerty();
    let start = typing::typing_start(&hand);
    let o = layout.key("o").unwrap();
    let target = o.position_mm - glam::DVec3::Z * o.press_depth_mm;
    let chains = typing::digit_chains(&hand);
    // From the home wrist pose no finger presses `o` (the paper's finding for the top row).
    for d in [Digit::Index, Digit::Middle, Digit::Ring, Digit::Little] {
        let (_, error) = typing::reach_digit_from_wrist(&hand, chains[d.index()].unwrap(), target, &start);
        assert!(error > typing::REACH_TOLERANCE_MM, "{d} reaches o from home: {error}");
    }
    let little = chains[Digit::Little.index()].unwrap();
    let (_, from_home) = typing::reach_digit_from_wrist(&hand, little, target, &start);
    let ring = chains[Digit::Ring.index()].unwrap();
    let (q, error, moved) = typing::reach_digit_with_wrist(&hand, ring, target, &start);
    assert!(moved && error <= typing::REACH_TOLERANCE_MM, "moved {moved}, error {error}");
    let w = hand.chain_joints(hand.wrist.unwrap());
    assert!(q[w.clone()].iter().zip(&start[w.clone()]).any(|(a, b)| (a - b).abs() > 1e-3));
    hand.check_pose(&q).unwrap();
    let tip =
        typing::forearm_from_hand(&hand, &q).transform_point3(solve::fingertip(&hand, ring, &q).unwrap());
    assert!((tip - target).length() <= typing::REACH_TOLERANCE_MM, "{tip} vs {target}");
    // The same key planned: under the nearest-finger assignment the little finger is
    // still reported (it cannot reach even with the wrist), under the reach-aware one the
    // ring types it, the wrist moved.
    let timing = StrokeTiming::default();
    let nearest = typing::plan_text(&hand, &layout, "o", &timing).unwrap();
    assert!(
        matches!(&nearest.skipped[..], [s] if matches!(&s.reason, SkipReason::Unreachable { digit: Digit::Little, error_mm, .. } if *error_mm < from_home)),
        "{:?}",
        nearest.skipped
    );
    let reach = typing::plan_text_with(&hand, &layout, "o", &timing, Assignment::OneHandWithinReach).unwrap();
    assert_eq!(reach.strokes.len(), 1);
    assert_eq!(reach.strokes[0].digit, Digit::Ring);
    assert!(typing::stroke_uses_wrist(&hand, &reach.strokes[0]));
}

#[test]
fn the_demo_path_types_every_character_of_hello_world_on_the_simulator() {
    let hand = wrist_hand();
    let layout = qwerty();
    let text = "hello world";
    let plan = typing::plan_text_with(
        &hand,
        &layout,
        text,
        &StrokeTiming::default(),
        Assignment::OneHandWithinReach,
    )
    .unwrap();
    assert!(plan.skipped.is_empty(), "{:?}", plan.skipped);
    let typed: String = plan.strokes.iter().map(|s| s.ch).collect();
    assert_eq!(typed, text);
    let uses_wrist: Vec<char> =
        plan.strokes.iter().filter(|s| typing::stroke_uses_wrist(&hand, s)).map(|s| s.ch).collect();
    assert!(uses_wrist.contains(&'o') && !uses_wrist.contains(&'h'), "{uses_wrist:?}");

    // As the demo runs: the scenario as shipped (its spools powered on short of taut) and
    // the calibration `tendon calibrate` measured on it; the plant's truth only judges.
    let scenario = Scenario::load(&repo_path("sim/robot-hand-wrist.ron")).unwrap();
    let calib_path = repo_path("calib/robot-hand-wrist.ron");
    let file = tendon::calib::file::load(&calib_path).unwrap();
    let measured = select::for_hand(&file, &calib_path, &hand, &SelectOptions::default()).unwrap().measured;
    let (mut client, truth) = tapped(scenario.build_bus_with_hand(&hand).unwrap(), hand.joint_count());
    let options = LoopOptions { settle_s: 0.2, ..LoopOptions::default() };
    let mut c = Controller::start(&mut client, &hand, &measured, options).unwrap();
    let lead_in = 0.8;
    let (trajectory, _) = typing::typing_trajectory(&hand, &plan, c.estimate_rad(), lead_in).unwrap();
    let at_press = play_and_take_presses(&mut c, &trajectory, &plan, lead_in, &truth);
    let chains = typing::digit_chains(&hand);
    let w = hand.chain_joints(hand.wrist.unwrap());
    for (k, s) in plan.strokes.iter().enumerate() {
        let (est, tru) = at_press[k].as_ref().expect("a cycle at the press");
        let chain = chains[s.digit.index()].unwrap();
        let tip_at = |q: &[f64]| {
            typing::forearm_from_hand(&hand, q).transform_point3(solve::fingertip(&hand, chain, q).unwrap())
        };
        let key = layout.key(&s.key).unwrap();
        eprintln!(
            "{:?}: fingertip miss at the press {:.2} mm estimated, {:.2} mm true",
            s.ch,
            (tip_at(est) - s.pressed_mm).length(),
            (tip_at(tru) - s.pressed_mm).length()
        );
        // Pressed, as estimated from the calibrated spools and truly, the keys the wrist
        // moved for too.
        assert_pressed(s.ch, tip_at(est), key);
        assert_pressed(s.ch, tip_at(tru), key);
        if s.ch == 'o' {
            assert!(
                tru[w.clone()].iter().any(|a| a.abs() > 0.02),
                "{:?}: wrist at {:?}",
                s.ch,
                &tru[w.clone()]
            );
        }
    }
}

/// Plays `trajectory` (the typing of `plan` after `lead_in_s`): at each stroke's press, the
/// joints as estimated from the spools and as the plant truly has them.
fn play_and_take_presses<C: ClientHandle>(
    c: &mut Controller<'_, C>,
    trajectory: &Trajectory,
    plan: &TypingPlan,
    lead_in_s: f64,
    truth: &std::cell::RefCell<Vec<f64>>,
) -> Vec<Option<(Vec<f64>, Vec<f64>)>> {
    let press_at: Vec<f64> = plan.strokes.iter().map(|s| lead_in_s + s.pressed_at_s).collect();
    let mut at_press: Vec<Option<(Vec<f64>, Vec<f64>)>> = vec![None; press_at.len()];
    c.run(trajectory, &mut |v: &CycleView<'_>| {
        for (k, &t) in press_at.iter().enumerate() {
            if at_press[k].is_none() && v.trajectory_s >= t {
                at_press[k] = Some((v.estimated_rad.to_vec(), truth.borrow().clone()));
            }
        }
        Ok(())
    })
    .unwrap();
    at_press
}

/// A client on `bus` through a [`TruthTap`] (for `joints` joints), and the truth it keeps.
fn tapped(bus: SimBus, joints: usize) -> (Client<TruthTap>, std::rc::Rc<std::cell::RefCell<Vec<f64>>>) {
    let truth = std::rc::Rc::new(std::cell::RefCell::new(vec![0.0; joints]));
    let tap = TruthTap { bus, truth_rad: truth.clone() };
    let config = ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() };
    (Client::with_config(tap, config), truth)
}

/// A transport that keeps the plant's true joint angles as of its last read, so that a
/// cycle observer sees the truth next to the estimate.
struct TruthTap {
    bus: SimBus,
    truth_rad: std::rc::Rc<std::cell::RefCell<Vec<f64>>>,
}

impl tendon::bus::Transport for TruthTap {
    fn name(&self) -> &str {
        self.bus.name()
    }
    fn baud_rate(&self) -> u32 {
        self.bus.baud_rate()
    }
    fn set_baud_rate(&mut self, baud: u32) -> Result<(), tendon::bus::TransportError> {
        self.bus.set_baud_rate(baud)
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), tendon::bus::TransportError> {
        self.bus.write_all(bytes)
    }
    fn read(
        &mut self,
        buf: &mut [u8],
        deadline: tendon::bus::Instant,
    ) -> Result<usize, tendon::bus::TransportError> {
        let n = self.bus.read(buf, deadline)?;
        if let Some(p) = self.bus.tendon_plant() {
            self.truth_rad.borrow_mut().clone_from_slice(p.joint_angles_rad());
        }
        Ok(n)
    }
    fn discard_input(&mut self) -> Result<(), tendon::bus::TransportError> {
        self.bus.discard_input()
    }
    fn now(&self) -> tendon::bus::Instant {
        self.bus.now()
    }
    fn sleep(&mut self, duration: std::time::Duration) {
        self.bus.sleep(duration)
    }
}

#[test]
fn every_key_of_hello_world_is_pressed_to_its_point_with_one_wrist_pose_per_key() {
    let hand = wrist_hand();
    let layout = qwerty();
    let timing = StrokeTiming::default();
    let plan = typing::plan_text_with(&hand, &layout, "hello world", &timing, Assignment::OneHandWithinReach)
        .unwrap();
    assert!(plan.skipped.is_empty(), "{:?}", plan.skipped);
    let (bus, measured) = wrist_hand_plant(&hand);
    let (mut client, truth) = tapped(bus, hand.joint_count());
    let options = LoopOptions { settle_s: 0.2, ..LoopOptions::default() };
    let mut c = Controller::start(&mut client, &hand, &measured, options).unwrap();
    let lead_in = 0.8;
    let (trajectory, poses) = typing::typing_trajectory(&hand, &plan, c.estimate_rad(), lead_in).unwrap();

    // Planned: the wrist holds one pose through each key's approach, press, hold and release.
    let w = hand.chain_joints(hand.wrist.unwrap());
    for (k, s) in plan.strokes.iter().enumerate() {
        let wrists: Vec<&[f64]> = plan
            .phases
            .iter()
            .zip(&poses)
            .filter(|(ph, _)| ph.stroke == Some(k))
            .map(|(_, q)| &q[w.clone()])
            .collect();
        assert_eq!(wrists.len(), 4, "{:?}", s.ch);
        for q in &wrists[1..] {
            let moved = q.iter().zip(wrists[0]).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(moved < 1e-9, "{:?}: the wrist moves {:.4} rad within the stroke", s.ch, moved);
        }
    }

    let at_press = play_and_take_presses(&mut c, &trajectory, &plan, lead_in, &truth);
    let chains = typing::digit_chains(&hand);
    let tip_at = |chain: usize, q: &[f64]| {
        typing::forearm_from_hand(&hand, q).transform_point3(solve::fingertip(&hand, chain, q).unwrap())
    };
    let mut misses = Vec::new();
    for (k, s) in plan.strokes.iter().enumerate() {
        let (est, tru) = at_press[k].as_ref().expect("a cycle at the press");
        let chain = chains[s.digit.index()].unwrap();
        let est_mm = (tip_at(chain, est) - s.pressed_mm).length();
        let tru_mm = (tip_at(chain, tru) - s.pressed_mm).length();
        let moved = typing::stroke_uses_wrist(&hand, s);
        eprintln!(
            "{:?} {:<6} wrist {:<5}: fingertip miss at the press {est_mm:.2} mm estimated, {tru_mm:.2} mm true",
            s.ch,
            s.digit.name(),
            if moved { "moved" } else { "home" }
        );
        misses.push((s.ch, moved, est_mm, tru_mm));
        // The fingers at rest ride with the hand and stay clear of the key tops.
        let top_z = layout.key(&s.key).unwrap().position_mm.z;
        for d in Digit::ALL.into_iter().filter(|&d| d != s.digit) {
            let z = tip_at(chains[d.index()].unwrap(), tru).z;
            assert!(z > top_z, "{:?}: the resting {d} at z {z:.2}, key tops at {top_z:.2}", s.ch);
        }
    }
    assert!(misses.iter().any(|m| m.1), "some key needs the wrist");
    for (ch, moved, est_mm, tru_mm) in misses {
        assert!(
            est_mm < 2.0 && tru_mm < 2.0,
            "{ch:?} (wrist moved: {moved}): {est_mm:.2} mm estimated, {tru_mm:.2} mm true"
        );
    }
}
