//! The `tendon solve`, `render` and `export` subcommands end to end: the binary's output
//! against the library's answers, and its errors on bad input.

use crate::support::paths::repo_path;
use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;
use tendon::hand::Hand;
use tendon::solve::{self, Forward};

/// A repository file's path as an argument.
fn manifest(rel: &str) -> String {
    repo_path(rel).display().to_string()
}

fn tendon(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tendon")).args(args).output().unwrap()
}

fn json(out: &Output) -> Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Equal up to JSON's decimal round trip.
fn close(a: f64, b: f64) {
    assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{a} vs {b}");
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("tendon-cli-{}-{name}", std::process::id()))
}

#[test]
fn solve_lengths_prints_the_forward_solve_of_the_named_pose() {
    let hand_path = manifest("hands/test-finger.ron");
    let out = tendon(&[
        "solve",
        "lengths",
        "--hand",
        &hand_path,
        "--joints",
        "index.mcp_flex=30,index.pip=45",
        "--json",
    ]);
    let v = json(&out);
    let hand = Hand::load(&hand_path).unwrap();
    let q = hand.pose_from_degrees(&[("index.mcp_flex", 30.0), ("index.pip", 45.0)]).unwrap();
    let mut f = Forward::new(&hand);
    solve::forward(&hand, &q, &mut f).unwrap();
    let tendons = v["tendons"].as_array().unwrap();
    assert_eq!(tendons.len(), hand.tendon_count());
    for (t, tv) in tendons.iter().enumerate() {
        assert_eq!(tv["name"], hand.tendons[t].name.as_str());
        close(tv["length_mm"].as_f64().unwrap(), f.lengths_mm[t]);
        for (j, info) in hand.joints.iter().enumerate() {
            close(tv["moment_arms_mm"][&info.name].as_f64().unwrap(), f.moment_arms.get(t, j));
        }
    }
    close(v["joints_deg"]["index.dip"].as_f64().unwrap(), 10.0); // unnamed joints stay at rest

    let table = tendon(&["solve", "lengths", "--hand", &hand_path, "--joints", "index.mcp_flex=30"]);
    let text = String::from_utf8_lossy(&table.stdout);
    assert_eq!(table.status.code(), Some(0), "{}", String::from_utf8_lossy(&table.stderr));
    assert!(text.contains("moment arms") && text.contains("fdp") && text.contains("mcp_flex"), "{text}");
}

#[test]
fn an_angle_outside_its_limits_fails_naming_the_joint_and_its_limits() {
    let out = tendon(&[
        "solve",
        "lengths",
        "--hand",
        &manifest("hands/test-finger.ron"),
        "--joints",
        "index.pip=130",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("index.pip") && err.contains("130") && err.contains("100.0000"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn solve_joints_exact_gives_back_the_pose_the_lengths_came_from() {
    let hand_path = manifest("hands/robot-hand.ron");
    let hand = Hand::load(&hand_path).unwrap();
    let q = hand
        .pose_from_degrees(&[("index.mcp_flex", 40.0), ("index.pip", 30.0), ("index.mcp_abd", 5.0)])
        .unwrap();
    let mut lengths = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(&hand, &q, &mut lengths).unwrap();
    let arg: Vec<String> = hand.chains[hand.chain_index("index").unwrap()]
        .tendon_ids
        .iter()
        .map(|&t| format!("{}={:.12}", hand.tendons[t].name, lengths[t]))
        .collect();
    let out = tendon(&[
        "solve",
        "joints",
        "--hand",
        &hand_path,
        "--lengths",
        &arg.join(","),
        "--mode",
        "exact",
        "--json",
    ]);
    let v = json(&out);
    assert_eq!(v["solved"], true);
    for (j, info) in hand.joints.iter().enumerate() {
        let got = v["joints_deg"][&info.name].as_f64().unwrap();
        assert!((got - q[j].to_degrees()).abs() < 1e-4, "{}: {got} vs {}", info.name, q[j].to_degrees());
    }
    for t in v["tendons"].as_array().unwrap() {
        assert!(t["tension_n"].as_f64().unwrap() >= 0.0);
    }
}

#[test]
fn solve_joints_puppet_flexes_the_dip_first() {
    let out = tendon(&[
        "solve",
        "joints",
        "--hand",
        &manifest("hands/test-finger.ron"),
        "--lengths",
        "fdp=105",
        "--mode",
        "puppet",
        "--json",
    ]);
    let v = json(&out);
    let t = &v["tendons"][0];
    assert_eq!(t["joints_at_limit"][0], "index.dip");
    assert_eq!(t["moving_joint"], "index.pip");
    assert!((t["path_length_mm"].as_f64().unwrap() - 105.0).abs() < 1e-6);
    close(v["joints_deg"]["index.dip"].as_f64().unwrap(), 80.0);
}

#[test]
fn solve_joints_refuses_a_length_outside_its_limits_or_an_unknown_tendon() {
    let hand = manifest("hands/test-finger.ron");
    let out = tendon(&["solve", "joints", "--hand", &hand, "--lengths", "fdp=500"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("fdp") && err.contains("500") && err.contains("160"), "{err}");
    let out = tendon(&["solve", "joints", "--hand", &hand, "--lengths", "fpd=100"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("fpd") && err.contains("fdp"), "{err}");
}

#[test]
fn solve_reach_reaches_a_reachable_point_and_reports_the_nearest_for_an_unreachable_one() {
    let hand_path = manifest("hands/robot-hand.ron");
    let hand = Hand::load(&hand_path).unwrap();
    let index = hand.chain_index("index").unwrap();
    let q = hand.pose_from_degrees(&[("index.mcp_flex", 35.0), ("index.pip", 50.0)]).unwrap();
    let tip = solve::fingertip(&hand, index, &q).unwrap();
    let target = format!("{},{},{}", tip.x, tip.y, tip.z);
    let v = json(&tendon(&[
        "solve", "reach", "--hand", &hand_path, "--finger", "index", "--target", &target, "--json",
    ]));
    assert_eq!(v["reached"], true);
    assert!(v["error_mm"].as_f64().unwrap() < 1e-6);
    assert_eq!(v["tendon_lengths_mm"].as_object().unwrap().len(), hand.chains[index].tendon_ids.len());

    let out = tendon(&["solve", "reach", "--hand", &hand_path, "--finger", "index", "--target", "-30,400,0"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(text.contains("OUT OF REACH") && text.contains("nearest reachable point"), "{text}");
}

#[test]
fn render_and_export_write_files_that_parse() {
    let svg = temp("pose.svg");
    let out = tendon(&[
        "render",
        "--hand",
        &manifest("hands/robot-hand.ron"),
        "--pose",
        "fist",
        "--joints",
        "index.pip=20",
        "-o",
        svg.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(roxmltree::Document::parse(&text).is_ok());
    let _ = std::fs::remove_file(&svg);

    let xml = temp("hand.xml");
    let out =
        tendon(&["export", "mjcf", "--hand", &manifest("hands/human.ron"), "-o", xml.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&xml).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    assert_eq!(doc.root_element().tag_name().name(), "mujoco");
    let _ = std::fs::remove_file(&xml);

    let out =
        tendon(&["render", "--hand", &manifest("hands/robot-hand.ron"), "--pose", "nope", "-o", "/dev/null"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("nope") && err.contains("fist"), "{err}");
}
