//! Before anything is written, the bus must be the hand's (`control::bring_up`), on the
//! in-process simulated bus: the one-finger rig's hand on the five-finger hand's bus, a
//! servo of another model than the firmware config or the calibration says, a servo
//! missing; nothing is written to a bus that is refused; and the start-up asks the bus once
//! which servos it holds.

use crate::support::paths::repo_path;

use tendon::bus::Transport;
use tendon::calib::select::{self, SelectOptions};
use tendon::config::ServoConfigFile;
use tendon::control::bring_up::{self, BusExpectation, BusMismatch, ConfigMismatch, ModelSource};
use tendon::control::run::{Controller, LoopOptions};
use tendon::control::ControlError;
use tendon::dynamixel::control_table::regs as address;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::instructions::{
    Acknowledged, BulkWrite, Instruction, Ping, RegWrite, SyncWrite, Write,
};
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
fn bare_bus(ids: impl IntoIterator<Item = u8> + Clone) -> SimBus {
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

/// Pings the servos heard: (broadcast, addressed to one servo).
fn pings_heard(c: &Client<SimBus>) -> (u64, u64) {
    let bus = c.transport();
    (bus.instructions_heard(Ping::CODE, true), bus.instructions_heard(Ping::CODE, false))
}

/// Every instruction that writes a control table the servos heard, broadcast or not.
fn writes_heard(c: &Client<SimBus>) -> u64 {
    let codes = [
        <Write<'_> as Acknowledged>::CODE,
        <RegWrite<'_> as Acknowledged>::CODE,
        <SyncWrite<'_, &[u8]> as Instruction>::CODE,
        <BulkWrite<'_> as Instruction>::CODE,
    ];
    codes
        .iter()
        .map(|&code| {
            c.transport().instructions_heard(code, true) + c.transport().instructions_heard(code, false)
        })
        .sum()
}

/// A start on a bus with no hand behind it: the tendons read slack, which is not checked.
fn bare_start_options() -> LoopOptions {
    LoopOptions { expect_taut: false, ..LoopOptions::default() }
}

#[test]
fn the_start_asks_the_bus_once_which_servos_it_holds() {
    let finger = hand("test-finger");
    let measured = vec![None; finger.tendon_count()];
    // Started alone: one broadcast ping finds the hand's servos, none is pinged again.
    let mut c = client(bare_bus(1..=5));
    let controller = Controller::start(&mut c, &finger, &measured, bare_start_options()).unwrap();
    let in_tendon_order: Vec<u8> = finger.tendons.iter().map(|t| t.spool.servo_id).collect();
    assert_eq!(controller.servos().iter().map(|s| s.id).collect::<Vec<_>>(), in_tendon_order);
    drop(controller);
    assert_eq!(pings_heard(&c), (1, 0));
    // After the bus check: the check's broadcast ping is the start's too.
    let (cfg, path) = config("test-finger");
    let expected = BusExpectation::for_hand(&finger, Some((&cfg, &path)), &[None; 5]).unwrap();
    let mut c = client(bare_bus(1..=5));
    let controller = bring_up::start(&mut c, &finger, &expected, &measured, bare_start_options()).unwrap();
    let firmware: Vec<Option<u8>> = controller.servos().iter().map(|s| s.firmware_version).collect();
    assert!(firmware.iter().all(Option::is_some), "{firmware:?}");
    drop(controller);
    assert_eq!(pings_heard(&c), (1, 0));
}

#[test]
fn a_servo_missing_at_the_start_is_named_with_its_port_before_anything_is_written() {
    let finger = hand("test-finger");
    let measured = vec![None; finger.tendon_count()];
    let mut c = client(bare_bus([1, 2, 3, 5]));
    let e = Controller::start(&mut c, &finger, &measured, bare_start_options()).err().unwrap();
    let text = e.to_string();
    let ControlError::WrongBus(wrong) = e else { panic!("{text}") };
    let tendon = finger.tendons.iter().find(|t| t.spool.servo_id == 4).unwrap().name.clone();
    assert_eq!(wrong.problems, [BusMismatch::Missing { id: 4, tendon }]);
    assert_eq!(wrong.port, c.transport().name());
    assert!(text.contains("servo 4 (tendon `") && text.contains(&format!("on {} at", wrong.port)), "{text}");
    // The broadcast missed it, so it was asked alone (each try of the driver's); nothing
    // was written.
    assert_eq!(pings_heard(&c), (1, u64::from(c.config().read_retries) + 1));
    assert_eq!(writes_heard(&c), 0);
    // Started on a list a check found without it: refused the same way, the bus not asked.
    let found = bring_up::find_hand_servos(&mut client(bare_bus(1..=5)), &finger).unwrap();
    let mut c = client(bare_bus(1..=5));
    let e =
        Controller::start_found(&mut c, &finger, &found[..3], &measured, bare_start_options()).err().unwrap();
    assert!(matches!(&e, ControlError::WrongBus(w) if w.problems.len() == 2), "{e}");
    assert_eq!((pings_heard(&c), writes_heard(&c)), ((0, 0), 0));
}
