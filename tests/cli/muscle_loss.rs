//! Muscle loss on the command line: `tendon solve reach --without` prints the library's
//! report (joints' held ranges, poses' nearest held poses, keys still reached) and `tendon
//! type --without --plan-only` marks the keys the loss costs; unknown tendons are refused
//! before anything is solved.

use std::process::{Command, Output};

use serde_json::Value;
use tendon::control::keyboard::KeyboardLayout;
use tendon::control::loss;
use tendon::hand::Hand;

use crate::support::paths::repo_path;

fn tendon(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tendon")).args(args).current_dir(repo_path(".")).output().unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// `a` and `b` alike, numbers within 1e-9 (relative).
fn same(a: &Value, b: &Value, at: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() <= 1e-9 * (1.0 + y.abs()), "{at}: {x} vs {y}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                same(x, y, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>(), "{at}");
            for (k, x) in x {
                same(x, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn solve_reach_without_a_flexor_prints_the_library_s_report() {
    let args = [
        "solve",
        "reach",
        "--hand",
        "hands/robot-hand.ron",
        "--without",
        "flex_index",
        "--layout",
        "keyboards/qwerty.ron",
    ];
    let out = tendon(&[&args[..], &["--json"]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let hand = Hand::load(repo_path("hands/robot-hand.ron")).unwrap();
    let layout = KeyboardLayout::load(&repo_path("keyboards/qwerty.ron")).unwrap();
    let r = loss::muscle_loss(&hand, Some(&layout), &["flex_index"]).unwrap();
    assert_eq!(v["without"], serde_json::json!(["flex_index"]));
    // The same report as the library's, field for field (numbers to rounding).
    same(&v, &serde_json::to_value(&r).unwrap(), "");
    // And the physics they say: the index PIP cannot flex, `w` is lost, `f` is not.
    let pip = v["joints"].as_array().unwrap().iter().find(|j| j["joint"] == "index.pip").unwrap();
    assert!(
        pip["max_deg"].as_f64().unwrap().abs() < 1e-6 && pip["lost_deg"].as_f64().unwrap() > 99.0,
        "{pip}"
    );
    let key =
        |label: &str| v["keys"].as_array().unwrap().iter().find(|k| k["label"] == label).unwrap().clone();
    assert_eq!(
        (key("w")["reachable"].as_bool(), key("w")["reachable_intact"].as_bool()),
        (Some(false), Some(true))
    );
    assert!(key("w")["error_mm"].as_f64().unwrap() > 1.0);
    assert_eq!(key("f")["reachable"], true);

    // The tables say the same.
    let out = tendon(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(s.contains("hand `robot-hand` without flex_index"), "{s}");
    let line =
        |start: &str| s.lines().find(|l| l.starts_with(start)).unwrap_or_else(|| panic!("{start}: {s}"));
    assert!(line("index.pip ").contains("-10.00..0.00") && line("index.pip ").ends_with("LOST"), "{s}");
    assert!(line("fist ").contains("no") && line("fist ").contains("index.pip 0.00 (pose 90.00)"), "{s}");
    assert!(line("w ").contains("out of reach by") && line("w ").ends_with("LOST"), "{s}");
    assert!(line("f ").contains("reached"), "{s}");
}

#[test]
fn an_unknown_tendon_is_refused_naming_the_known_ones_before_anything_is_solved() {
    let out = tendon(&["solve", "reach", "--hand", "hands/test-finger.ron", "--without", "fdp,fpl"]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("no tendon named `fpl`") && err.contains("fdp, fds, edc"), "{err}");
    assert!(out.stdout.is_empty(), "{}", text(&out.stdout));
    // Refused before the layout is read: a missing layout file is not what is reported.
    let out = tendon(&[
        "solve",
        "reach",
        "--hand",
        "hands/test-finger.ron",
        "--without",
        "fpl",
        "--layout",
        "keyboards/missing.ron",
    ]);
    assert!(text(&out.stderr).contains("no tendon named `fpl`"), "{}", text(&out.stderr));
    let out = tendon(&["type", "hi", "--hand", "hands/robot-hand.ron", "--without", "fpl", "--plan-only"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("flex_index, ext_index"), "{}", text(&out.stderr));
    // Muscle loss is planned, never driven: with --port it is a usage error.
    let out = tendon(&[
        "type",
        "hi",
        "--hand",
        "hands/robot-hand.ron",
        "--without",
        "flex_index",
        "--port",
        "/dev/null",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
}

#[test]
fn type_without_a_flexor_marks_the_keys_it_costs_and_exits_as_for_keys_out_of_reach() {
    let typing = |extra: &[&str]| {
        // Each key to the nearest finger that reaches it: a key is lost only when none does.
        let mut args =
            vec!["type", "few", "--hand", "hands/robot-hand.ron", "--plan-only", "--assign", "reach"];
        args.extend_from_slice(extra);
        tendon(&args)
    };
    // Intact, the middle and index fingers type all three keys.
    let out = typing(&[]);
    assert_eq!(out.status.code(), Some(0), "{}{}", text(&out.stdout), text(&out.stderr));
    // Without the index flexor no finger reaches `e` and `w` any more; `f` (middle) is typed.
    let out = typing(&["--without", "flex_index"]);
    let s = text(&out.stdout);
    assert_eq!(out.status.code(), Some(3), "{s}{}", text(&out.stderr));
    assert!(s.contains("without flex_index"), "{s}");
    assert!(s.contains("lost with the muscles: character 1 ('e')"), "{s}");
    assert!(s.contains("lost with the muscles: character 2 ('w')"), "{s}");
    assert!(!s.contains("character 0 ('f')"), "{s}");
    assert!(text(&out.stderr).contains("typed 1 of 3 keys"), "{}", text(&out.stderr));
}
