//! Config loading on arbitrary input: the hand loader, the simulator's scenario
//! parser, the servo config parser and the calibration file parser. None may panic;
//! what parses must also hold up to its next step (a scenario builds its bus, servo
//! config and calibration files survive being written out and read back). The same
//! checks run in CI as a property test, `tests/config_fuzz.rs`.
//!
//! Run with `cargo +nightly fuzz run config` from the crate root; seed the corpus with
//! the sample files (`hands/`, `sim/`, `firmware-config/`, `calib/`).

#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use tendon::calib::file::CalibFile;
use tendon::config::ServoConfigFile;
use tendon::hand::Hand;
use tendon::sim::Scenario;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.ron");
    // Raw bytes: not UTF-8 is a parse error with a position, never a panic.
    let _ = CalibFile::parse_bytes(data, path);
    let Ok(text) = std::str::from_utf8(data) else { return };

    if let Ok(hand) = Hand::from_ron_str(text) {
        let rest = hand.rest_pose();
        assert_eq!(rest.len(), hand.joint_count());
        assert!(rest.iter().all(|q| q.is_finite()), "rest pose {rest:?}");
    }
    if let Ok(scenario) = Scenario::parse(text, "fuzz.ron") {
        // Validation promises that building cannot fail half way (the tendon plant
        // reads its hand file, which fuzzed text rarely names: skipped).
        if scenario.plant.is_none() {
            if let Err(e) = scenario.build_bus() {
                panic!("a scenario that parsed failed to build: {e}");
            }
        }
    }
    if let Ok(file) = ServoConfigFile::parse(text, path) {
        let written = file.to_text().expect("a parsed servo config can be written");
        let back = ServoConfigFile::parse(&written, path).expect("a written servo config parses");
        assert_eq!(back, file);
    }
    if let Ok(file) = CalibFile::parse(text, path) {
        let written = file.to_text().expect("a parsed calibration can be written");
        let back = CalibFile::parse(&written, path).expect("a written calibration parses");
        assert_eq!(back, file);
    }
});
