//! Property tests: no packet makes a virtual servo or the bus panic, and a refused
//! write changes nothing at all.

use std::time::Duration;

use proptest::prelude::*;
use tendon::bus::Transport;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::packet;
use tendon::sim::{SimBus, VirtualServo};

fn model() -> impl Strategy<Value = Model> {
    prop_oneof![Just(Model::Xm430W350), Just(Model::Xl330M288), Just(Model::Xc330T288)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn a_refused_write_changes_nothing(
        model in model(),
        writes in prop::collection::vec((0u16..700, prop::collection::vec(any::<u8>(), 1..9), any::<bool>()), 1..40),
    ) {
        let mut servo = VirtualServo::new(model, 1);
        for (address, data, torque) in writes {
            servo.write(64, &[u8::from(torque)], false).ok();
            let before = servo.memory().to_vec();
            if let Err(code) = servo.write(address, &data, false) {
                prop_assert!((1..=7).contains(&code), "error code {code}");
                prop_assert_eq!(servo.memory(), &before[..], "write at {} of {:?} refused with {} but changed memory", address, data, code);
            }
            servo.step(0.0005, 0.0);
        }
    }

    #[test]
    fn no_packet_panics_the_bus(
        model in model(),
        packets in prop::collection::vec(
            (prop_oneof![Just(1u8), Just(0xFE), 0u8..=0xFF], any::<u8>(), prop::collection::vec(any::<u8>(), 0..24), any::<bool>()),
            1..30,
        ),
    ) {
        let mut bus = SimBus::with_servos(1_000_000, model, [1, 2, 3]).unwrap();
        let mut wire = Vec::new();
        let mut buf = [0u8; 512];
        for (id, instruction, params, garbage) in packets {
            wire.clear();
            if garbage {
                wire.extend_from_slice(&params);
            } else {
                packet::encode_instruction(id.min(0xFE), instruction, &params, &mut wire);
            }
            bus.write_all(&wire).unwrap();
            let deadline = bus.now() + Duration::from_millis(3);
            while bus.read(&mut buf, deadline).unwrap() > 0 {}
        }
    }
}
