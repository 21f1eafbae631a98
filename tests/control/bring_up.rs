//! Before anything is written, the bus must be the hand's (`control::bring_up`), on the
//! in-process simulated bus: the one-finger rig's hand on the five-finger hand's bus, a
//! servo of another model than the firmware config or the calibration says, a servo
//! missing; and nothing is written to a bus that is refused.

use crate::support::paths::repo_path;

use tendon::calib::select::{self, SelectOptions};
use tendon::config::ServoConfigFile;
use tendon::control::bring_up::{self, BusExpectation, BusMismatch, ConfigMismatch, ModelSource};
use tendon::control::run::LoopOptions;
use tendon::control::ControlError;
use tendon::dynamixel::control_table::regs as address;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::{Client, ClientConfig};
use tendon::hand::Hand;
use tendon::sim::{Scenario, SimBus};

const XC330: u16 = 1220;
const XL330: u16 = 1200;

fn hand(name: &str) -> Hand {
    Hand::load(repo_path(&format!("hands/{name}.ron"))).unwrap()
}

fn config(name: &str) -> (ServoConfigFile, std::path::PathBuf) {
    let path = repo_path(&format!("firmware-config/{name}.ron"));
    (ServoConfigFile::load(&path).unwrap(), path)
}

fn client(bus: SimBus) -> Client<SimBus> {
    Client::with_config(bus, ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() })
}

/// `ids`, all XC330-T288 at 1 Mbit/s, return delay 0.
fn bare_bus(ids: std::ops::RangeInclusive<u8>) -> SimBus {
    let mut bus = SimBus::with_servos(1_000_000, Model::Xc330T288, ids.clone()).unwrap();
    for id in ids {
        bus.servo_mut(id).unwrap().configure("return_delay_time", 0).unwrap();
    }
    bus
}

/// The shipped scenario of `name`, with servo `id` of `model`.
fn scenario_bus(name: &str, with: Option<(u8, &str)>) -> SimBus {
    let mut s = Scenario::load(&repo_path(&format!("sim/{name}.ron"))).unwrap();
    if let Some((id, model)) = with {
        s.servos.iter_mut().find(|sv| sv.id == id).unwrap().model = model.into();
    }
    s.build_bus().unwrap()
}

/// Torque Enable, Bus Watchdog and Goal Current of every servo `ids`, read back.
fn written_state(c: &mut Client<SimBus>, ids: impl IntoIterator<Item = u8>) -> Vec<(u8, i8, i16)> {
    ids.into_iter()
        .map(|id| {
            (
                c.read(id, address::TORQUE_ENABLE).unwrap().value,
                c.read(id, address::BUS_WATCHDOG).unwrap().value,
                c.read(id, address::GOAL_CURRENT).unwrap().value,
            )
        })
        .collect()
}

fn wrong_bus(e: ControlError) -> Vec<BusMismatch> {
    match e {
        ControlError::WrongBus(w) => w.problems,
        other => panic!("{other}"),
    }
}

#[test]
fn the_finger_rigs_hand_is_refused_on_the_robot_hands_bus_and_nothing_is_written() {
    let finger = hand("test-finger");
    let (cfg, path) = config("test-finger");
    let expected = BusExpectation::for_hand(&finger, Some((&cfg, &path)), &[None; 5]).unwrap();
    let mut c = client(bare_bus(1..=20));
    let before = written_state(&mut c, 1..=20);
    let measured = vec![None; finger.tendon_count()];
    let e = bring_up::start(&mut c, &finger, &expected, &measured, LoopOptions::default()).err().unwrap();
    let ControlError::WrongBus(wrong) = e else { panic!("{e:?}") };
    assert_eq!(wrong.hand, "test-finger");
    assert_eq!(wrong.problems, [BusMismatch::Extra { ids: (6..=20).collect() }]);
    let found: Vec<(u8, Option<u16>)> = wrong.found.iter().map(|f| (f.id, f.model_number)).collect();
    assert_eq!(found, (1..=20).map(|id| (id, Some(Model::Xc330T288.number()))).collect::<Vec<_>>());
    assert_eq!(written_state(&mut c, 1..=20), before, "nothing written");

    // Without a firmware config, the hand alone says which servos belong.
    let expected = BusExpectation::for_hand(&finger, None, &[None; 5]).unwrap();
    assert_eq!(wrong_bus(bring_up::check_bus(&mut c, &expected).unwrap_err()).len(), 1);
}

#[test]
fn the_robot_hand_on_the_finger_rigs_bus_misses_its_servos() {
    let robot = hand("robot-hand");
    let (cfg, path) = config("robot-hand");
    let expected = BusExpectation::for_hand(&robot, Some((&cfg, &path)), &[None; 20]).unwrap();
    let mut c = client(bare_bus(1..=5));
    let problems = wrong_bus(bring_up::check_bus(&mut c, &expected).unwrap_err());
    let missing: Vec<u8> = problems
        .iter()
        .map(|p| match p {
            BusMismatch::Missing { id, .. } => *id,
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(missing, (6..=20).collect::<Vec<u8>>());
}

#[test]
fn a_servo_of_another_model_than_the_firmware_config_says_is_refused() {
    let finger = hand("test-finger");
    let (cfg, path) = config("test-finger");
    let expected = BusExpectation::for_hand(&finger, Some((&cfg, &path)), &[None; 5]).unwrap();
    let mut c = client(scenario_bus("test-finger", Some((5, "XL330-M288"))));
    let e = bring_up::check_bus(&mut c, &expected).unwrap_err();
    assert_eq!(
        wrong_bus(e),
        [BusMismatch::WrongModel {
            id: 5,
            tendon: "fds".into(),
            found: XL330,
            expected: XC330,
            source: ModelSource::FirmwareConfig(path.clone()),
        }]
    );
    // The shipped rig passes, and every servo is listed.
    let found = bring_up::check_bus(&mut client(scenario_bus("test-finger", None)), &expected).unwrap();
    assert_eq!(found.iter().map(|f| f.id).collect::<Vec<_>>(), [1, 2, 3, 4, 5]);
}

#[test]
fn a_servo_of_another_model_than_its_calibration_was_measured_on_is_refused() {
    let finger = hand("test-finger");
    let calib_path = repo_path("calib/test-finger.ron");
    let file = tendon::calib::file::load(&calib_path).unwrap();
    let spools = select::for_hand(&file, &calib_path, &finger, &SelectOptions::default()).unwrap();
    // No firmware config: the calibration's models are the expectation.
    let expected = BusExpectation::for_hand(&finger, None, &spools.model_numbers).unwrap();
    let mut c = client(scenario_bus("test-finger", Some((2, "XL330-M288"))));
    let problems = wrong_bus(bring_up::check_bus(&mut c, &expected).unwrap_err());
    assert!(
        matches!(
            &problems[..],
            [BusMismatch::WrongModel {
                id: 2,
                found: XL330,
                expected: XC330,
                source: ModelSource::Calibration,
                ..
            }]
        ),
        "{problems:?}"
    );
}

#[test]
fn a_firmware_config_that_disagrees_with_the_hand_or_its_calibration_is_refused_before_the_bus() {
    let finger = hand("test-finger");
    let (mut cfg, path) = config("test-finger");
    // The calibration says servo 1 was an XL330-M288.
    let mut models = [Some(XC330); 5];
    models[0] = Some(XL330);
    let e = BusExpectation::for_hand(&finger, Some((&cfg, &path)), &models).unwrap_err();
    let ControlError::FirmwareConfigMismatch { problems, .. } = e else { panic!("{e}") };
    assert_eq!(
        problems,
        [ConfigMismatch::CalibrationModel { id: 1, tendon: "fdp".into(), config: XC330, calibration: XL330 }]
    );
    // A config without servo 3, for another hand.
    cfg.servos.retain(|s| s.id != 3);
    cfg.hand = "robot-hand".into();
    let e = BusExpectation::for_hand(&finger, Some((&cfg, &path)), &[None; 5]).unwrap_err();
    let ControlError::FirmwareConfigMismatch { problems, .. } = e else { panic!("{e}") };
    assert_eq!(
        problems,
        [
            ConfigMismatch::OtherHand { config_hand: "robot-hand".into() },
            ConfigMismatch::NotListed { id: 3, tendon: "radial_interosseous".into() },
        ]
    );
}

#[test]
fn a_servo_the_firmware_config_lists_beside_the_hands_may_answer() {
    let finger = hand("test-finger");
    let (mut cfg, path) = config("test-finger");
    let mut sixth = cfg.servos[0].clone();
    sixth.id = 6;
    cfg.servos.push(sixth);
    let expected = BusExpectation::for_hand(&finger, Some((&cfg, &path)), &[None; 5]).unwrap();
    let mut c = client(bare_bus(1..=7));
    assert_eq!(
        wrong_bus(bring_up::check_bus(&mut c, &expected).unwrap_err()),
        [BusMismatch::Extra { ids: vec![7] }]
    );
    let mut c = client(bare_bus(1..=6));
    assert_eq!(bring_up::check_bus(&mut c, &expected).unwrap().len(), 6);
}
