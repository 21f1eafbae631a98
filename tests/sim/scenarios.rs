//! Every scenario file in `sim/` parses, builds a bus, and that bus answers as the
//! file says.

use crate::support::paths::repo_path;
use crate::support::ron_files::ron_files;

use crate::support::packets::*;
use tendon::bus::Transport;
use tendon::sim::Scenario;

fn scenario_files() -> Vec<std::path::PathBuf> {
    ron_files("sim")
}

#[test]
fn every_scenario_file_parses_and_builds() {
    let files = scenario_files();
    let names: Vec<String> =
        files.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    for expected in [
        "faults.ron",
        "robot-hand.ron",
        "test-finger.ron",
        "test-finger-mismatch.ron",
        "robot-hand-mismatch.ron",
    ] {
        assert!(names.iter().any(|n| n == expected), "sim/{expected} is missing: {names:?}");
    }
    for path in files {
        let scenario = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut bus = scenario.build_bus().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(bus.baud_rate(), scenario.baud);
        let (got, _) = exchange(&mut bus, 0xFE, PING, &[], WAIT);
        // A 2.0 broadcast ping: servos set to Protocol 1.0 do not hear it.
        let mut expect: Vec<u8> =
            scenario.servos.iter().filter(|s| s.protocol != Some(1)).map(|s| s.id).collect();
        expect.sort();
        if scenario.name == "faults" {
            expect.retain(|&id| id != 4); // NoReply
        }
        let ids: Vec<u8> = got.iter().map(|s| s.id).collect();
        // The faults scenario's noisy line may lose a reply; the others may not.
        if scenario.name == "faults" {
            assert!(ids.iter().all(|id| expect.contains(id)), "{ids:?}");
        } else {
            assert_eq!(ids, expect, "{}", path.display());
        }
    }
}

#[test]
fn the_robot_hand_has_twenty_spools_with_hidden_truth() {
    let scenario = Scenario::load(&repo_path("sim/robot-hand.ron")).unwrap();
    assert_eq!(scenario.servos.len(), 20);
    let plant = scenario.plant.as_ref().unwrap();
    assert_eq!(plant.spools.len(), 20);
    assert!(plant.spools.iter().all(|s| s.radius_mm > 7.0 && s.radius_mm < 9.0));
    let mut bus = scenario.build_bus().unwrap();
    assert_eq!(bus.servo_mut(20).unwrap().register_value("operating_mode"), Some(5));
    assert_eq!(bus.servo_mut(20).unwrap().register_value("baud_rate"), Some(5), "3 Mbit/s");
}

#[test]
fn the_faults_scenario_latches_its_voltage_fault() {
    let scenario = Scenario::load(&repo_path("sim/faults.ron")).unwrap();
    let mut bus = scenario.build_bus().unwrap();
    bus.sleep(std::time::Duration::from_millis(10));
    assert_eq!(bus.servo(5).unwrap().hardware_error_status(), 0x01);
    bus.sleep(std::time::Duration::from_secs(6));
    assert!(bus.servo(3).unwrap().spool_locked(), "the jam fires at 5 s");
}
