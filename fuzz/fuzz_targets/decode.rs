//! The receive path on arbitrary bytes: the Protocol 2.0 and 1.0 decoders and the
//! fast-reply walker, in the resynchronising loop a receiver runs. None may panic, and
//! every step must consume at least one byte and stay inside the buffer.
//!
//! Run with `cargo +nightly fuzz run decode` from the crate root.

#![no_main]

use libfuzzer_sys::fuzz_target;
use tendon::dynamixel::instructions::{fast_reply, FastSyncRead, SyncReadData};
use tendon::dynamixel::packet::{self, Decode};
use tendon::dynamixel::protocol1::{self, Decode1};

fuzz_target!(|data: &[u8]| {
    let mut params = Vec::new();

    let mut at = 0;
    while at < data.len() {
        let step = match packet::decode(&data[at..], &mut params) {
            Decode::Packet(info) => {
                assert!(info.garbage + packet::OVERHEAD <= info.consumed);
                info.consumed
            }
            Decode::BadCrc { consumed, claimed, computed, .. } => {
                assert_ne!(claimed, computed);
                consumed
            }
            Decode::Incomplete { garbage } if garbage == 0 => break,
            Decode::Incomplete { garbage } => garbage,
        };
        assert!(step > 0 && at + step <= data.len(), "no progress at {at}: step {step}");
        at += step;
    }

    let mut at = 0;
    while at < data.len() {
        let step = match protocol1::decode(&data[at..], &mut params) {
            Decode1::Packet(p) => {
                assert_eq!(p.consumed - p.garbage, params.len() + protocol1::OVERHEAD);
                p.consumed
            }
            Decode1::BadChecksum { consumed, .. } => consumed,
            Decode1::Incomplete { garbage } if garbage == 0 => break,
            Decode1::Incomplete { garbage } => garbage,
        };
        assert!(step > 0 && at + step <= data.len(), "no progress at {at}: step {step}");
        at += step;
    }

    // The fast-reply walkers on whatever follows the first header, for a few layouts.
    if let Some(start) = data.windows(4).position(|w| w == packet::HEADER) {
        let wire = &data[start..];
        let ids = [1, 2, 3, 4];
        let mut out = SyncReadData::new();
        for len in [1u16, 4, 10] {
            let uniform = FastSyncRead { address: 0, len, ids: &ids }.decode_into(wire, &mut out);
            let general = fast_reply::walk(wire, ids.len(), |i| (ids[i], usize::from(len)), |_, _, _, _| {});
            assert_eq!(uniform, general);
            assert!(uniform.consumed <= wire.len());
            assert_eq!(out.received(), uniform.blocks);
        }
    }
});
