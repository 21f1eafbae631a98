//! Scenarios with a hand behind the spools: every shipped one builds its tendon plant
//! with a hidden truth off the hand file's nominal values; seeds draw other truths
//! deterministically; bad plant sections are refused with the name at fault; the robot
//! hand flexes one finger at 3 Mbit/s; `tendon sim --scenario sim/robot-hand.ron` serves
//! it on a pty.

use crate::support::paths::repo_path;

use std::process::{Command, Stdio};
use std::time::Duration;

use crate::support::packets::{decode_all, PING};
use crate::support::plant::*;
use tendon::bus::serial::SerialTransport;
use tendon::bus::Transport;
use tendon::dynamixel::packet;
use tendon::sim::{Scenario, SimError, TrueTendon};

#[test]
fn every_plant_scenario_hides_a_truth_off_the_hand_file() {
    for file in ["test-finger.ron", "robot-hand.ron", "faults.ron"] {
        let bus = bus_for(file);
        let p = plant(&bus);
        let hand = p.true_hand();
        assert_eq!(p.tendons().len(), hand.tendon_count(), "{file}");
        let mut off = 0;
        for (t, nominal) in p.tendons().iter().zip(&hand.tendons) {
            assert_eq!(t.name, nominal.name);
            if !t.attached {
                assert!(bus.servo(t.servo_id).is_none() || file == "faults.ron", "{file}: {}", t.name);
                continue;
            }
            assert_eq!(t.servo_id, nominal.spool.servo_id);
            assert!(bus.servo(t.servo_id).is_some(), "{file}: {} on a servo of the bus", t.name);
            let ratio = t.radius_mm / nominal.spool.radius_mm;
            assert!((0.95..=1.05).contains(&ratio), "{file}: {} radius {}", t.name, t.radius_mm);
            off += usize::from((ratio - 1.0).abs() > 0.005);
            assert_ne!(t.zero_offset_ticks, 0, "{file}: {}", t.name);
            // Powered on at 0 ticks, every tendon hangs slack: calibration has to find it.
            assert!(t.available_length_mm(0.0) > t.length_at_zero_mm + 1.0, "{file}: {}", t.name);
        }
        assert!(off * 2 >= p.tendons().len(), "{file}: most radii a few % off nominal");
        let unattached: Vec<&str> =
            p.tendons().iter().filter(|t| !t.attached).map(|t| t.name.as_str()).collect();
        let expected: &[&str] = &[];
        assert_eq!(unattached, expected, "{file}");
        // The finger starts at rest with nothing pulling.
        assert_eq!(p.joint_angles_rad(), hand.rest_pose().as_slice(), "{file}");
        assert!(p.tensions_n().iter().all(|&t| t == 0.0));
    }
}

#[test]
fn the_listed_truth_is_what_the_plant_holds() {
    let scenario = scenario("robot-hand.ron");
    let bus = scenario.build_bus().unwrap();
    let listed = &scenario.plant.as_ref().unwrap().spools;
    assert_eq!(listed.len(), 20);
    for spec in listed {
        let t = plant(&bus).tendon_on(spec.id).unwrap();
        assert_eq!(Some(t.name.as_str()), spec.tendon.as_deref());
        assert_eq!(t.radius_mm, spec.radius_mm);
        assert_eq!(t.zero_offset_ticks, spec.zero_offset_ticks);
        assert_eq!(Some(t.stiffness_n_per_mm), spec.tendon_stiffness_n_per_mm);
        assert_eq!(t.slack_mm, spec.slack_mm);
    }
}

fn truth_of(scenario: &Scenario) -> Vec<TrueTendon> {
    let bus = scenario.build_bus().unwrap();
    plant(&bus).tendons().to_vec()
}

#[test]
fn seeds_draw_different_truths_deterministically() {
    let base = scenario("test-finger.ron");
    let truths: Vec<Vec<TrueTendon>> =
        [1u64, 2, 3].iter().map(|&s| truth_of(&base.with_plant_seed(s))).collect();
    assert_eq!(truths[0], truth_of(&base.with_plant_seed(1)), "same seed, same truth");
    for a in 0..3 {
        for b in a + 1..3 {
            for (x, y) in truths[a].iter().zip(&truths[b]) {
                assert_ne!(x.radius_mm, y.radius_mm, "{}", x.name);
                assert_ne!(x.zero_offset_ticks, y.zero_offset_ticks, "{}", x.name);
            }
        }
    }
    assert_ne!(truths[0], truth_of(&base), "a seed replaces the listed truth");
    // A seed fills in only what the list leaves out.
    let mut partial = base.clone();
    let plant_spec = partial.plant.as_mut().unwrap();
    plant_spec.spools.retain(|s| s.id == 1);
    plant_spec.seed = Some(9);
    let mixed = truth_of(&partial);
    assert_eq!(mixed[0], truth_of(&base)[0]);
    assert_eq!(mixed[1], truth_of(&base.with_plant_seed(9))[1]);
}

fn refused(text: &str) -> SimError {
    match Scenario::parse(text, "bad.ron").and_then(|s| s.build_bus()) {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => e,
    }
}

/// What a scenario refused by the plant's checks says: they have no variant of their own
/// (`SimError::Invalid` carries the reason as text), so the text is the evidence.
fn invalid(text: &str) -> String {
    match refused(text) {
        SimError::Invalid { message, .. } => message,
        other => panic!("expected an invalid plant, got {other:?}"),
    }
}

fn finger_scenario(plant: &str) -> String {
    let hand = repo_path("hands/test-finger.ron");
    let plant = plant.replace("HAND", &hand.display().to_string());
    format!(
        r#"(name: "x", servos: [
            (id: 1, model: "XC330-T288"), (id: 2, model: "XC330-T288"), (id: 3, model: "XC330-T288"),
            (id: 4, model: "XC330-T288"), (id: 5, model: "XC330-T288"),
        ], plant: {plant})"#
    )
}

#[test]
fn bad_plant_sections_are_refused_with_the_name_at_fault() {
    let ok = finger_scenario(r#"(hand: "HAND", seed: 4)"#);
    let bus = Scenario::parse(&ok, "ok.ron").unwrap().build_bus().unwrap();
    assert!(bus.tendon_plant().is_some());

    let err = invalid(&finger_scenario(r#"(hand: "HAND")"#));
    assert!(err.contains("fdp") && err.contains("seed"), "no truth, no seed: {err}");
    let err = invalid(&finger_scenario(
        r#"(hand: "HAND", seed: 1, spools: [(id: 1, tendon: "fdq", radius_mm: 8.0, zero_offset_ticks: 100)])"#,
    ));
    assert!(err.contains("fdq") && err.contains("fds"), "unknown tendon, with the known ones: {err}");
    let err = invalid(&finger_scenario(
        r#"(hand: "HAND", seed: 1, spools: [(id: 2, tendon: "fdp", radius_mm: 8.0, zero_offset_ticks: 100)])"#,
    ));
    assert!(err.contains("fdp") && err.contains("servo 1"), "tendon on another servo: {err}");
    let err = invalid(&finger_scenario(
        r#"(hand: "HAND", seed: 1, spools: [(id: 1, radius_mm: -8.0, zero_offset_ticks: 100)])"#,
    ));
    assert!(err.contains("radius_mm") && err.contains("-8"), "{err}");
    let err = invalid(&finger_scenario(
        r#"(hand: "HAND", seed: 1, spools: [(id: 1, radius_mm: 8.0, zero_offset_ticks: 100, direction: 2)])"#,
    ));
    assert!(err.contains("direction 2"), "{err}");
    let err = invalid(&finger_scenario(r#"(hand: "HAND", seed: 1, reference_pose: "claw")"#));
    assert!(err.contains("claw") && err.contains("fist"), "{err}");
    let err = invalid(&finger_scenario(r#"(hand: "HAND", seed: 1, joint_time_constant_s: -1.0)"#));
    assert!(err.contains("joint_time_constant_s"), "{err}");
    let err = invalid(&finger_scenario(r#"(hand: "/nonexistent/hand.ron", seed: 1)"#));
    assert!(err.contains("/nonexistent/hand.ron"), "{err}");
    let err = refused(&finger_scenario(r#"(hand: "HAND", seed: 1, stiffness: 3.0)"#));
    assert!(
        matches!(&err, SimError::Parse { path, message, .. } if path == "bad.ron" && message.contains("stiffness")),
        "unknown field: {err:?}"
    );
    // A servo missing for one of the hand's tendons.
    let hand = repo_path("hands/test-finger.ron");
    let four = format!(
        r#"(name: "x", servos: [(id: 1, model: "XC330-T288"), (id: 2, model: "XC330-T288"),
            (id: 3, model: "XC330-T288"), (id: 4, model: "XC330-T288")],
            plant: (hand: "{}", seed: 1))"#,
        hand.display()
    );
    let err = invalid(&four);
    assert!(err.contains("`fds`") && err.contains("servo 5") && err.contains("unattached"), "{err}");
    // ... unless the scenario says the rig has no spool for it.
    let fitted = four.replace("seed: 1)", r#"seed: 1, unattached: ["fds"])"#);
    let bus = Scenario::parse(&fitted, "fitted.ron").unwrap().build_bus().unwrap();
    assert!(!plant(&bus).tendon("fds").unwrap().attached);
    assert!(plant(&bus).tendon_on(5).is_none());
    let err = invalid(&four.replace("seed: 1)", r#"seed: 1, unattached: ["fsd"])"#));
    assert!(err.contains("unattached tendon `fsd`") && err.contains("fds"), "{err}");
    let err = invalid(&finger_scenario(
        r#"(hand: "HAND", unattached: ["fds"], seed: 1, spools: [(id: 5, radius_mm: 8.0, zero_offset_ticks: 100)])"#,
    ));
    assert!(err.contains("fds") && err.contains("unattached"), "{err}");
    // Springs and a hand cannot both hang on the spools.
    let both = ok.replace("plant:", "springs: [(id: 1, stiffness_nm_per_rad: 0.1)], plant:");
    assert!(invalid(&both).contains("springs"));
}

#[test]
fn the_robot_hand_flexes_one_finger_at_three_megabits() {
    let mut bus = bus_for("robot-hand.ron");
    assert_eq!(bus.baud_rate(), 3_000_000);
    let flex = truth(&bus, "flex_middle");
    current_based(&mut bus, flex.servo_id, 200);
    goal(&mut bus, flex.servo_id, ticks_winding(&flex, 8.0));
    settle(&mut bus, 1000);
    let p = plant(&bus);
    let hand = p.true_hand();
    let q = p.joint_angles_rad();
    for (j, info) in hand.joints.iter().enumerate() {
        let moved = (q[j] - hand.rest_pose()[j]).abs() > 0.05;
        let in_middle = info.name.starts_with("middle.") && info.name != "middle.mcp_abd";
        assert_eq!(moved, in_middle, "{}: {} rad", info.name, q[j]);
    }
    assert!(p.tension_n("flex_middle").unwrap() > 0.5);
    assert!(p
        .tensions_n()
        .iter()
        .enumerate()
        .all(|(i, &t)| t == 0.0 || hand.tendons[i].name == "flex_middle"));
}

#[test]
fn tendon_sim_serves_the_robot_hand_with_its_plant() {
    let dir = std::env::temp_dir().join(format!("tendon-plant-pty-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("bus");
    let scenario = repo_path("sim/robot-hand.ron");
    let mut child = Command::new(env!("CARGO_BIN_EXE_tendon"))
        .args(["sim", "--link"])
        .arg(&link)
        .arg("--scenario")
        .arg(&scenario)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    for _ in 0..400 {
        if std::fs::symlink_metadata(&link).is_ok() {
            break;
        }
        assert!(child.try_wait().unwrap().is_none(), "tendon sim exited early");
        std::thread::sleep(Duration::from_millis(25));
    }
    let mut port = SerialTransport::open(link.to_str().unwrap(), 3_000_000).expect("open the link");
    let mut out = Vec::new();
    packet::encode_instruction(0xFE, PING, &[], &mut out);
    port.write_all(&out).unwrap();
    let deadline = port.now() + Duration::from_secs(3);
    let mut wire = Vec::new();
    let mut buf = [0u8; 512];
    while decode_all(&wire).len() < 20 {
        let n = port.read(&mut buf, deadline).unwrap();
        if n == 0 {
            break;
        }
        wire.extend_from_slice(&buf[..n]);
    }
    let ids: Vec<u8> = decode_all(&wire).iter().map(|s| s.id).collect();
    drop(port);
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(ids, (1..=20).collect::<Vec<u8>>(), "{stderr}");
    assert!(status.success(), "{status}: {stderr}");
    assert!(stderr.contains("hand \"robot-hand\"") && stderr.contains("20 tendons"), "{stderr}");
}
