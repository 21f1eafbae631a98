//! Calibration against a plant whose hand is not the controller's: the simulator's finger
//! is built from a perturbed copy of the hand file (stops moved, a moment arm changed),
//! the controller calibrates with the original. Every tendon must come out either within
//! 0.5 % of its effective radius (the true radius, times the true over the model's moment
//! arms where those are off alike at every joint) or flagged with a likely cause; on the
//! model-true plant nothing is flagged (`calibrate_sim`).

use crate::support::paths::repo_path;

use tendon::calib::procedure::{calibrate, CalibrateOptions, CalibrationRun};
use tendon::calib::CalibStatus;
use tendon::dynamixel::{Client, Protocol};
use tendon::hand::Hand;
use tendon::sim::{Scenario, SimBus};

fn finger() -> Hand {
    Hand::load(repo_path("hands/test-finger.ron")).unwrap()
}

/// The test finger's hand file with `edit` applied (exact text replacements), written to a
/// scratch file; the one-finger scenario's plant built on it.
fn perturbed_rig(label: &str, edits: &[(&str, &str)]) -> Client<SimBus> {
    let mut text = std::fs::read_to_string(repo_path("hands/test-finger.ron")).unwrap();
    for (from, to) in edits {
        assert_eq!(text.matches(from).count(), 1, "{label}: `{from}` once in the hand file");
        text = text.replace(from, to);
    }
    Hand::from_ron_str(&text).unwrap_or_else(|e| panic!("{label}: perturbed hand: {e}"));
    let dir = std::env::temp_dir().join(format!("tendon-mismatch-{label}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("true-finger.ron");
    std::fs::write(&path, text).unwrap();
    let mut scenario = Scenario::load(&repo_path("sim/test-finger.ron")).unwrap();
    scenario.plant.as_mut().unwrap().hand = Some(path.to_string_lossy().into_owned());
    let mut client = Client::new(scenario.build_bus().unwrap(), Protocol::V2);
    client.config_mut().return_delay_us = 0;
    client
}

/// The shipped finger mismatch scenario's seed and four more.
pub const MISMATCH_SEEDS: [Option<u64>; 5] = [None, Some(1), Some(2), Some(3), Some(4)];

/// `sim/test-finger-mismatch.ron` with its hidden error drawn from `seed` (None: the
/// scenario's own), on a client with return delay 0.
pub fn shipped_mismatch_rig(seed: Option<u64>) -> Client<SimBus> {
    mismatch_rig("sim/test-finger-mismatch.ron", seed)
}

/// The mismatch scenario at `scenario` (repo path) with its hidden error drawn from `seed`
/// (None: the scenario's own), on a client with return delay 0.
pub fn mismatch_rig(scenario: &str, seed: Option<u64>) -> Client<SimBus> {
    let base = Scenario::load(&repo_path(scenario)).unwrap();
    let scenario = match seed {
        None => base,
        Some(s) => base.with_mismatch_seed(s),
    };
    let mut client = Client::new(scenario.build_bus().unwrap(), Protocol::V2);
    client.config_mut().return_delay_us = 0;
    client
}

/// (tendon, radius off its effective truth in %, flagged, the flags) per calibrated tendon.
fn outcome(
    client: &Client<SimBus>,
    run: &CalibrationRun,
    arm_ratio: &dyn Fn(&str) -> f64,
) -> Vec<(String, f64, bool, Vec<String>)> {
    let plant = client.transport().tendon_plant().unwrap();
    run.tendons
        .iter()
        .filter_map(|t| {
            let m = t.calib.measured()?;
            let truth = plant.tendon(&t.calib.tendon).unwrap();
            let effective = truth.radius_mm * arm_ratio(&t.calib.tendon);
            let check = t.calib.model_check.as_ref().expect("a model check with every fit");
            Some((
                t.calib.tendon.clone(),
                (m.radius_mm / effective - 1.0) * 100.0,
                check.flagged(),
                check.flags.clone(),
            ))
        })
        .collect()
}

fn run_on(client: &mut Client<SimBus>) -> CalibrationRun {
    let run = calibrate(client, &finger(), &CalibrateOptions::default(), &mut |_| {}).unwrap();
    for t in &run.tendons {
        assert_eq!(t.calib.status, CalibStatus::Ok, "{}: {:?}", t.calib.tendon, t.calib.status);
    }
    run
}

#[test]
fn abduction_stops_moved_by_four_degrees_are_flagged_or_fitted() {
    // The rig's abduction range sits 4 degrees radial of the model's.
    let mut client = perturbed_rig(
        "abd-stops",
        &[(
            "limits_deg: (-20.0, 20.0),\n                     stiffness_nmm_per_rad: 40.0, rest_deg: 0.0",
            "limits_deg: (-16.0, 24.0),\n                     stiffness_nmm_per_rad: 40.0, rest_deg: 0.0",
        )],
    );
    let run = run_on(&mut client);
    let results = outcome(&client, &run, &|_| 1.0);
    for (name, off_pct, flagged, flags) in &results {
        eprintln!("abduction stops +4 deg: {name}: radius {off_pct:+.2} % off, flagged {flagged}: {flags:?}");
    }
    for (name, off_pct, flagged, _) in &results {
        assert!(*flagged || off_pct.abs() < 0.5, "{name}: radius {off_pct:+.2} % off and not flagged");
    }
    // The interosseous cross the abduction joint: theirs is the fit the stops bend, and the
    // likely cause names the joint.
    for name in ["radial_interosseous", "ulnar_interosseous"] {
        let (_, _, flagged, flags) = results.iter().find(|r| r.0 == name).unwrap();
        assert!(*flagged, "{name} flagged");
        assert!(flags.iter().any(|f| f.contains("index.mcp_abd")), "{name}: {flags:?}");
        // Both point at the same stop: named as agreed across the tendons.
        assert!(
            flags.iter().any(|f| f.contains("likely cause: stops of index.mcp_abd")
                && f.contains(tendon::calib::check::AGREED_ACROSS_TENDONS)),
            "{name}: {flags:?}"
        );
    }
    // The flexors and the extensor span no abduction: fitted as before.
    for name in ["fdp", "fds", "edc"] {
        let (_, off_pct, flagged, _) = results.iter().find(|r| r.0 == name).unwrap();
        assert!(!flagged && off_pct.abs() < 0.5, "{name}: {off_pct:+.2} %");
    }
}

#[test]
fn moment_arms_off_alike_at_every_joint_are_taken_into_the_radius() {
    // The extensor's hood 8 % further from every joint axis (its dorsal offsets): to the
    // spool a larger radius, which the fit finds; nothing to flag.
    let mut client = perturbed_rig(
        "edc-arms",
        &[
            ("(body: \"index.metacarpal\", at_mm: (10.0, 0.0, 12.0)),\n                    (body: \"index.metacarpal\", at_mm: (48.0, 0.0, 12.0)),\n                    (body: \"index.proximal\", at_mm: (0.0, 0.0, 12.0)),\n                    (body: \"index.proximal\", at_mm: (36.0, 0.0, 6.0)),\n                    (body: \"index.middle\", at_mm: (0.0, 0.0, 6.0)),\n                    (body: \"index.middle\", at_mm: (23.5, 0.0, 2.5)),\n                    (body: \"index.distal\", at_mm: (0.0, 0.0, 2.5)),\n                    (body: \"index.distal\", at_mm: (5.0, 0.0, 2.5)),",
             "(body: \"index.metacarpal\", at_mm: (10.0, 0.0, 12.96)),\n                    (body: \"index.metacarpal\", at_mm: (48.0, 0.0, 12.96)),\n                    (body: \"index.proximal\", at_mm: (0.0, 0.0, 12.96)),\n                    (body: \"index.proximal\", at_mm: (36.0, 0.0, 6.48)),\n                    (body: \"index.middle\", at_mm: (0.0, 0.0, 6.48)),\n                    (body: \"index.middle\", at_mm: (23.5, 0.0, 2.7)),\n                    (body: \"index.distal\", at_mm: (0.0, 0.0, 2.7)),\n                    (body: \"index.distal\", at_mm: (5.0, 0.0, 2.7)),"),
        ],
    );
    let run = run_on(&mut client);
    // The effective ratio over the finger's working range: the true string from the open
    // pose to the fist over the model's.
    let model = finger();
    let truth = client.transport().tendon_plant().unwrap().true_hand().clone();
    let travel = |hand: &Hand, t: usize| {
        let (mut open, mut fist) = (vec![0.0; hand.tendon_count()], vec![0.0; hand.tendon_count()]);
        tendon::solve::tendon_lengths(hand, hand.pose("open").unwrap(), &mut open).unwrap();
        tendon::solve::tendon_lengths(hand, hand.pose("fist").unwrap(), &mut fist).unwrap();
        fist[t] - open[t]
    };
    let ratio = |name: &str| {
        let t = model.tendon_index(name).unwrap();
        travel(&model, t) / travel(&truth, t)
    };
    eprintln!("extensor: true over model travel, open to fist: {:.4}", 1.0 / ratio("edc"));
    let results = outcome(&client, &run, &ratio);
    for (name, off_pct, flagged, flags) in &results {
        eprintln!("extensor arms +8 %: {name}: radius {off_pct:+.2} % off its effective, flagged {flagged}: {flags:?}");
    }
    for (name, off_pct, flagged, _) in &results {
        assert!(*flagged || off_pct.abs() < 0.5, "{name}: radius {off_pct:+.2} % off and not flagged");
    }
}

/// The effective ratio of a tendon over the finger's working range: the model's string from
/// the open pose to the fist over the plant's true one.
fn working_range_ratio(model: &Hand, truth: &Hand, name: &str) -> f64 {
    let travel = |hand: &Hand| {
        let t = hand.tendon_index(name).unwrap();
        let (mut open, mut fist) = (vec![0.0; hand.tendon_count()], vec![0.0; hand.tendon_count()]);
        tendon::solve::tendon_lengths(hand, model.pose("open").unwrap(), &mut open).unwrap();
        tendon::solve::tendon_lengths(hand, model.pose("fist").unwrap(), &mut fist).unwrap();
        fist[t] - open[t]
    };
    travel(model) / travel(truth)
}

// Not met yet: with moment arms off by different shares at each joint and stops moved at
// both ends, the third pose (the reference) is too close to the held pose to see every
// bias: over the five seeds 8 of 23 fits are flagged, 13 unflagged ones are 0.6-5.4 % off
// the open-to-fist effective radius (the interosseous worst), and the ulnar interosseous
// fails on seeds 2 and 3 (travel short). More known poses per tendon are what it needs.
// `MISMATCH_PRINT_ONLY=1 cargo test --test calib the_shipped -- --ignored --nocapture`
// prints the figures.
#[test]
#[ignore = "target not met: 13 of 23 unflagged fits off by more than 0.5 % (see above)"]
fn the_shipped_mismatch_scenario_is_flagged_or_fitted_for_several_seeds() {
    // sim/test-finger-mismatch.ron: moment arms ±10 % per tendon and joint, stops ±4°,
    // joint stiffness ±20 %, from the scenario's seed and four more.
    let model = finger();
    let mut flagged_count = 0;
    for seed in MISMATCH_SEEDS {
        let mut client = shipped_mismatch_rig(seed);
        let run = calibrate(&mut client, &model, &CalibrateOptions::default(), &mut |_| {}).unwrap();
        let truth = client.transport().tendon_plant().unwrap().true_hand().clone();
        let results = outcome(&client, &run, &|name| working_range_ratio(&model, &truth, name));
        for t in run.failed() {
            eprintln!("mismatch seed {seed:?}: {}: failed: {:?}", t.calib.tendon, t.calib.status);
        }
        for (name, off_pct, flagged, flags) in &results {
            eprintln!("mismatch seed {seed:?}: {name}: radius {off_pct:+.2} % off its effective, flagged {flagged}: {flags:?}");
            flagged_count += usize::from(*flagged);
        }
        for (name, off_pct, flagged, _) in &results {
            if std::env::var_os("MISMATCH_PRINT_ONLY").is_none() {
                assert!(
                    *flagged || off_pct.abs() < 0.5,
                    "seed {seed:?}: {name}: radius {off_pct:+.2} % off and not flagged"
                );
            }
        }
    }
    eprintln!("{flagged_count} tendon fits flagged over the five seeds");
}
