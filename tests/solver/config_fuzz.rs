//! Config loading on hostile text, in CI: the hand loader, the scenario parser, the
//! servo config parser and the calibration file parser get random text, RON-like token
//! soup, and the repository's sample files with random edits (cuts, insertions, odd
//! numbers, duplicated spans). None may panic; every refusal is an error with a message,
//! and a syntax error says where; what parses must hold up to its next step. The same
//! checks run unbounded in the fuzz target `fuzz/fuzz_targets/config.rs`.

use std::path::Path;

use proptest::prelude::*;
use tendon::calib::file::CalibFile;
use tendon::calib::CalibError;
use tendon::config::{ConfigError, ServoConfigFile};
use tendon::hand::{Hand, HandError};
use tendon::ron_file::FileParseError;
use tendon::sim::{Scenario, SimError};

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Hand,
    Scenario,
    ServoConfig,
    Calib,
}

const SAMPLES: &[(Kind, &str, &str)] = &[
    (Kind::Hand, "hands/test-finger.ron", include_str!("../../hands/test-finger.ron")),
    (Kind::Hand, "hands/robot-hand.ron", include_str!("../../hands/robot-hand.ron")),
    (Kind::Hand, "hands/human.ron", include_str!("../../hands/human.ron")),
    (Kind::Hand, "hands/robot-hand-wrist.ron", include_str!("../../hands/robot-hand-wrist.ron")),
    (Kind::Scenario, "sim/test-finger.ron", include_str!("../../sim/test-finger.ron")),
    (Kind::Scenario, "sim/robot-hand.ron", include_str!("../../sim/robot-hand.ron")),
    (Kind::Scenario, "sim/robot-hand-wrist.ron", include_str!("../../sim/robot-hand-wrist.ron")),
    (Kind::Scenario, "sim/faults.ron", include_str!("../../sim/faults.ron")),
    (Kind::Scenario, "sim/mixed-protocols.ron", include_str!("../../sim/mixed-protocols.ron")),
    (
        Kind::ServoConfig,
        "firmware-config/test-finger.ron",
        include_str!("../../firmware-config/test-finger.ron"),
    ),
    (
        Kind::ServoConfig,
        "firmware-config/robot-hand.ron",
        include_str!("../../firmware-config/robot-hand.ron"),
    ),
    (
        Kind::ServoConfig,
        "firmware-config/robot-hand-wrist.ron",
        include_str!("../../firmware-config/robot-hand-wrist.ron"),
    ),
    (Kind::Calib, "calib/test-finger.ron", include_str!("../../calib/test-finger.ron")),
    (Kind::Calib, "calib/robot-hand.ron", include_str!("../../calib/robot-hand.ron")),
    (Kind::Calib, "calib/robot-hand-wrist.ron", include_str!("../../calib/robot-hand-wrist.ron")),
];

/// Pieces that make RON (and trouble): delimiters, odd numbers, option forms,
/// comments, non-ASCII.
const TOKENS: &[&str] = &[
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "\"",
    "-",
    "1e309",
    "-1e309",
    "NaN",
    "inf",
    "-inf",
    "-0.0",
    "0",
    "-1",
    "255",
    "256",
    "65536",
    "4294967296",
    "-9223372036854775809",
    "18446744073709551616",
    "1.5",
    "Some(",
    "None",
    "true",
    "false",
    "()",
    "//",
    "/*",
    "*/",
    "\n",
    "r#\"",
    "'a'",
    "\u{feff}",
    "é",
    "0x",
    "1_000",
    "x: 1,",
    "\"\"",
    "#![enable(implicit_some)]",
];

const NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1e309",
    "-1e309",
    "NaN",
    "inf",
    "-0.0",
    "1e-320",
    "255",
    "256",
    "253",
    "254",
    "65535",
    "65536",
    "4294967295",
    "4294967296",
    "-2147483649",
    "18446744073709551616",
    "0.5",
    "-0.5",
    "1000000000",
];

fn path() -> &'static Path {
    Path::new("fuzz.ron")
}

/// Parses `text` as `kind` and checks what came out.
fn check(kind: Kind, text: &str) {
    match kind {
        Kind::Hand => match Hand::from_ron_str(text) {
            Ok(hand) => {
                let rest = hand.rest_pose();
                assert_eq!(rest.len(), hand.joint_count());
                assert!(rest.iter().all(|q| q.is_finite()), "rest pose {rest:?}");
            }
            Err(e) => {
                assert!(!e.to_string().is_empty());
                if let HandError::Parse { at, .. } = &e {
                    assert!(at.line >= 1, "{e}");
                }
            }
        },
        Kind::Scenario => match Scenario::parse(text, "fuzz.ron") {
            // Validation promises that building cannot fail half way (the tendon
            // plant reads its hand file, which a fuzzed path rarely names: skipped).
            Ok(scenario) if scenario.plant.is_none() => {
                if let Err(e) = scenario.build_bus() {
                    panic!("a scenario that parsed failed to build: {e}\n{text}");
                }
            }
            Ok(_) => {}
            Err(e) => {
                // Every refusal of a scenario names its file.
                match &e {
                    SimError::Parse { path, line, .. } => assert!(path == "fuzz.ron" && *line >= 1, "{e:?}"),
                    SimError::Invalid { path, .. } | SimError::Io { path, .. } => {
                        assert_eq!(path, "fuzz.ron", "{e:?}")
                    }
                    other => panic!("a scenario refused without its file: {other:?}"),
                }
            }
        },
        Kind::ServoConfig => match ServoConfigFile::parse(text, path()) {
            Ok(file) => {
                let written = file.to_text().expect("a parsed servo config can be written");
                let back = ServoConfigFile::parse(&written, path())
                    .unwrap_or_else(|e| panic!("a written servo config does not parse: {e}\n{written}"));
                assert_eq!(back, file);
            }
            Err(e) => {
                assert!(!e.to_string().is_empty());
                if let ConfigError::Parse(FileParseError { line, .. }) = e {
                    assert!(line >= 1);
                }
            }
        },
        Kind::Calib => match CalibFile::parse(text, path()) {
            Ok(file) => {
                let written = file.to_text().expect("a parsed calibration can be written");
                let back = CalibFile::parse(&written, path())
                    .unwrap_or_else(|e| panic!("a written calibration does not parse: {e}\n{written}"));
                assert_eq!(back, file);
            }
            Err(e) => {
                assert!(!e.to_string().is_empty());
                if let CalibError::Parse(FileParseError { line, .. }) = e {
                    assert!(line >= 1);
                }
            }
        },
    }
}

fn check_all(text: &str) {
    for kind in [Kind::Hand, Kind::Scenario, Kind::ServoConfig, Kind::Calib] {
        check(kind, text);
    }
}

/// One edit of a sample; positions are fractions of the text's length at the time.
#[derive(Clone, Debug)]
enum Edit {
    Delete { at: f64, len: usize },
    Insert { at: f64, token: &'static str },
    Number { nth: usize, value: &'static str },
    Duplicate { from: f64, len: usize, to: f64 },
    Truncate { at: f64 },
}

fn edit() -> impl Strategy<Value = Edit> {
    let frac = 0.0..1.0f64;
    prop_oneof![
        1 => (frac.clone(), 1..40usize).prop_map(|(at, len)| Edit::Delete { at, len }),
        1 => (frac.clone(), prop::sample::select(TOKENS)).prop_map(|(at, token)| Edit::Insert { at, token }),
        4 => (0..400usize, prop::sample::select(NUMBERS)).prop_map(|(nth, value)| Edit::Number { nth, value }),
        1 => (frac.clone(), 1..200usize, frac.clone()).prop_map(|(from, len, to)| Edit::Duplicate { from, len, to }),
        1 => frac.prop_map(|at| Edit::Truncate { at }),
    ]
}

fn apply(text: &str, edit: &Edit) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    let at = |f: f64, n: usize| ((f * n as f64) as usize).min(n);
    match *edit {
        Edit::Delete { at: f, len } => {
            let start = at(f, chars.len());
            let end = (start + len).min(chars.len());
            chars.drain(start..end);
        }
        Edit::Insert { at: f, token } => {
            let i = at(f, chars.len());
            chars.splice(i..i, token.chars());
        }
        Edit::Number { nth, value } => {
            // The nth run of digits (with its sign and fraction) becomes `value`.
            let mut runs = Vec::new();
            let mut i = 0;
            while i < chars.len() {
                if chars[i].is_ascii_digit() {
                    let start = if i > 0 && chars[i - 1] == '-' { i - 1 } else { i };
                    while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                        i += 1;
                    }
                    runs.push((start, i));
                } else {
                    i += 1;
                }
            }
            if !runs.is_empty() {
                let (s, e) = runs[nth % runs.len()];
                chars.splice(s..e, value.chars());
            }
        }
        Edit::Duplicate { from, len, to } => {
            let start = at(from, chars.len());
            let end = (start + len).min(chars.len());
            let copy: Vec<char> = chars[start..end].to_vec();
            let i = at(to, chars.len());
            chars.splice(i..i, copy);
        }
        Edit::Truncate { at: f } => {
            let n = at(f, chars.len());
            chars.truncate(n);
        }
    }
    chars.into_iter().collect()
}

#[test]
fn every_sample_parses_as_what_it_is() {
    for &(kind, name, text) in SAMPLES {
        let ok = match kind {
            Kind::Hand => Hand::from_ron_str(text).map(|_| ()).map_err(|e| e.to_string()),
            Kind::Scenario => Scenario::parse(text, name).map(|_| ()).map_err(|e| e.to_string()),
            Kind::ServoConfig => {
                ServoConfigFile::parse(text, Path::new(name)).map(|_| ()).map_err(|e| e.to_string())
            }
            Kind::Calib => CalibFile::parse(text, Path::new(name)).map(|_| ()).map_err(|e| e.to_string()),
        };
        assert_eq!(ok, Ok(()), "{name}");
        // And the checks hold for it, under every parser.
        check_all(text);
    }
}

#[test]
fn a_cut_sample_is_refused_with_its_position() {
    let (_, _, text) = SAMPLES[3];
    let cut = &text[..text.len() / 2];
    let err = Scenario::parse(cut, "cut.ron").unwrap_err();
    let SimError::Parse { line, .. } = err else { panic!("{err}") };
    assert!(line > 1, "a syntax error half way down is not on line 1");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn edited_samples_never_panic(
        sample in 0..SAMPLES.len(),
        edits in prop::collection::vec(edit(), 1..6),
    ) {
        let (kind, _, original) = SAMPLES[sample];
        let mut text = original.to_string();
        for e in &edits {
            text = apply(&text, e);
        }
        check(kind, &text);
    }

    #[test]
    fn random_text_never_panics(text in "\\PC{0,300}") {
        check_all(&text);
    }

    #[test]
    fn token_soup_never_panics(tokens in prop::collection::vec(prop::sample::select(TOKENS), 0..80)) {
        check_all(&tokens.concat());
    }
}
