//! Property tests of the framing: encode then decode is the identity (parameters full
//! of `FF FF FD` included), the receive path never panics on arbitrary bytes and always
//! makes progress, and it finds the next valid packet after garbage.

use proptest::collection::vec;
use proptest::prelude::*;

use tendon::dynamixel::instructions::{encode_packet, FastSyncRead, SyncReadData, SyncWrite, Write};
use tendon::dynamixel::packet::{self, Decode, FastBlock, BROADCAST_ID, MAX_ID, STATUS};
use tendon::dynamixel::protocol1::{self, Decode1};

/// Bytes rich in the header's bytes, so stuffing and false headers are exercised.
fn tricky_byte() -> impl Strategy<Value = u8> {
    prop_oneof![3 => Just(0xFF), 2 => Just(0xFD), 1 => Just(0x00), 2 => any::<u8>()]
}

fn tricky_bytes(max: usize) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        vec(tricky_byte(), 0..max),
        // The header pattern itself, repeated, with bytes between.
        vec(
            prop_oneof![
                Just(vec![0xFF, 0xFF, 0xFD]),
                Just(vec![0xFF, 0xFF, 0xFD, 0xFD]),
                vec(any::<u8>(), 0..3)
            ],
            0..max / 3
        )
        .prop_map(|parts| parts.concat()),
    ]
}

fn servo_id() -> impl Strategy<Value = u8> {
    0..=MAX_ID
}

/// Every packet found in `wire` by the 2.0 decoder, decoding as a receiver does:
/// (start, end, id, instruction, params).
fn decode_all_v2(wire: &[u8]) -> Vec<(usize, usize, u8, u8, Vec<u8>)> {
    let mut found = Vec::new();
    let mut at = 0;
    let mut params = Vec::new();
    while at < wire.len() {
        match packet::decode(&wire[at..], &mut params) {
            Decode::Packet(info) => {
                assert!(info.consumed > 0);
                found.push((
                    at + info.garbage,
                    at + info.consumed,
                    info.id,
                    info.instruction,
                    params.clone(),
                ));
                at += info.consumed;
            }
            Decode::BadCrc { consumed, .. } => {
                assert!(consumed > 0);
                at += consumed;
            }
            Decode::Incomplete { garbage } => {
                if garbage == 0 {
                    break;
                }
                at += garbage;
            }
        }
    }
    found
}

fn decode_all_v1(wire: &[u8]) -> Vec<(usize, usize, u8, u8, Vec<u8>)> {
    let mut found = Vec::new();
    let mut at = 0;
    let mut params = Vec::new();
    while at < wire.len() {
        match protocol1::decode(&wire[at..], &mut params) {
            Decode1::Packet(p) => {
                assert!(p.consumed > 0);
                found.push((at + p.garbage, at + p.consumed, p.id, p.code, params.clone()));
                at += p.consumed;
            }
            Decode1::BadChecksum { consumed, .. } => {
                assert!(consumed > 0);
                at += consumed;
            }
            Decode1::Incomplete { garbage } => {
                if garbage == 0 {
                    break;
                }
                at += garbage;
            }
        }
    }
    found
}

proptest! {
    #[test]
    fn instruction_packets_round_trip(
        id in prop_oneof![servo_id(), Just(BROADCAST_ID)],
        instruction in any::<u8>().prop_filter("not a status", |&i| i != STATUS),
        params in tricky_bytes(64),
    ) {
        let mut wire = Vec::new();
        packet::encode_instruction(id, instruction, &params, &mut wire);
        prop_assert!(!wire[4..].windows(4).any(|w| w == packet::HEADER), "a header inside the packet: {wire:02X?}");
        let mut decoded = Vec::new();
        let Decode::Packet(info) = packet::decode(&wire, &mut decoded) else { panic!("{wire:02X?} does not decode") };
        prop_assert_eq!((info.consumed, info.garbage, info.id, info.instruction), (wire.len(), 0, id, instruction));
        prop_assert_eq!(decoded, params);
    }

    #[test]
    fn status_packets_round_trip(id in servo_id(), error in any::<u8>(), data in tricky_bytes(64)) {
        let mut wire = Vec::new();
        packet::encode_status(id, error, &data, &mut wire);
        let mut decoded = Vec::new();
        let Decode::Packet(info) = packet::decode(&wire, &mut decoded) else { panic!("{wire:02X?} does not decode") };
        prop_assert_eq!((info.consumed, info.id, info.instruction), (wire.len(), id, STATUS));
        prop_assert_eq!(decoded[0], error);
        prop_assert_eq!(&decoded[1..], &data[..]);
    }

    /// The instruction encoder that stuffs in place agrees with the framing encoder.
    #[test]
    fn typed_encoding_equals_the_framing(id in servo_id(), address in any::<u16>(), data in tricky_bytes(40)) {
        prop_assume!(!data.is_empty());
        let mut typed = Vec::new();
        encode_packet(&Write { id, address, data: &data }, &mut typed);
        let mut params = address.to_le_bytes().to_vec();
        params.extend_from_slice(&data);
        let mut framed = Vec::new();
        packet::encode_instruction(id, 0x03, &params, &mut framed);
        prop_assert_eq!(typed, framed);
    }

    #[test]
    fn sync_write_decodes_to_its_writes(goals in vec(any::<i32>(), 1..30)) {
        let writes: Vec<(u8, [u8; 4])> = goals.iter().enumerate().map(|(i, g)| (i as u8, g.to_le_bytes())).collect();
        let mut wire = Vec::new();
        encode_packet(&SyncWrite { address: 116, writes: &writes }, &mut wire);
        let mut params = Vec::new();
        let Decode::Packet(info) = packet::decode(&wire, &mut params) else { panic!() };
        prop_assert_eq!((info.id, info.instruction), (BROADCAST_ID, 0x83));
        prop_assert_eq!(&params[..4], &[116, 0, 4, 0]);
        for (i, chunk) in params[4..].chunks(5).enumerate() {
            prop_assert_eq!(chunk[0], i as u8);
            prop_assert_eq!(i32::from_le_bytes(chunk[1..].try_into().unwrap()), goals[i]);
        }
    }

    /// A combined fast reply decodes to its blocks; cut anywhere, the blocks wholly
    /// before the cut survive and the first missing servo is named.
    #[test]
    fn fast_replies_round_trip_and_keep_their_prefix(
        values in vec(vec(tricky_byte(), 4), 1..12),
        cut in any::<prop::sample::Index>(),
    ) {
        let ids: Vec<u8> = (0..values.len() as u8).map(|i| i * 3 + 1).collect();
        let blocks: Vec<FastBlock<'_>> =
            values.iter().zip(&ids).map(|(v, &id)| FastBlock { id, error: 0, data: v }).collect();
        let mut wire = Vec::new();
        packet::encode_fast_status(&blocks, &mut wire);
        let request = FastSyncRead { address: 132, len: 4, ids: &ids };
        let mut out = SyncReadData::new();
        let outcome = request.decode_into(&wire, &mut out);
        prop_assert!(outcome.is_complete(), "{:?}", outcome);
        for (i, v) in values.iter().enumerate() {
            prop_assert_eq!(out.data(i), Some(&v[..]));
        }
        let cut = cut.index(wire.len());
        let outcome = request.decode_into(&wire[..cut], &mut out);
        let whole_blocks = if cut < 8 { 0 } else { ((cut - 8) / 8).min(values.len()) };
        prop_assert_eq!(out.received(), whole_blocks);
        prop_assert_eq!(outcome.blocks, whole_blocks);
        if whole_blocks < values.len() {
            prop_assert_eq!(out.missing(), Some(ids[whole_blocks]));
        }
    }

    /// The Fast Sync Read walker and the general one agree on damaged replies.
    #[test]
    fn the_uniform_walker_agrees_with_the_general_one(
        count in 1usize..8,
        len in 1usize..12,
        flip in any::<prop::sample::Index>(),
        mask in any::<u8>(),
        cut in any::<prop::sample::Index>(),
    ) {
        let ids: Vec<u8> = (0..count as u8).map(|i| 10 + i).collect();
        let data: Vec<Vec<u8>> = (0..count).map(|i| vec![i as u8 ^ 0xFD; len]).collect();
        let blocks: Vec<FastBlock<'_>> = ids.iter().zip(&data).map(|(&id, d)| FastBlock { id, error: 0x80, data: d }).collect();
        let mut wire = Vec::new();
        packet::encode_fast_status(&blocks, &mut wire);
        let at = flip.index(wire.len());
        wire[at] ^= mask;
        let wire = &wire[..cut.index(wire.len() + 1)];
        let request = FastSyncRead { address: 0, len: len as u16, ids: &ids };
        let mut out = SyncReadData::new();
        let uniform = request.decode_into(wire, &mut out);
        let mut seen = Vec::new();
        let general = tendon::dynamixel::instructions::fast_reply::walk(wire, count, |i| (ids[i], len), |i, _, e, d| {
            seen.push((i, e, d.to_vec()))
        });
        prop_assert_eq!(uniform, general);
        prop_assert_eq!(out.received(), seen.len());
        for (i, e, d) in seen {
            prop_assert_eq!(out.data(i), Some(&d[..]));
            prop_assert_eq!(out.error_byte(i), Some(e));
        }
    }

    #[test]
    fn the_receive_path_never_panics(bytes in vec(tricky_byte(), 0..600)) {
        decode_all_v2(&bytes);
        decode_all_v1(&bytes);
        let ids = [1, 2, 3];
        let mut out = SyncReadData::new();
        FastSyncRead { address: 132, len: 4, ids: &ids }.decode_into(&bytes, &mut out);
    }

    #[test]
    fn v2_resynchronises_on_the_next_packet_after_garbage(
        garbage in tricky_bytes(80),
        id in servo_id(),
        error in any::<u8>(),
        data in tricky_bytes(20),
    ) {
        let mut packet_bytes = Vec::new();
        packet::encode_status(id, error, &data, &mut packet_bytes);
        let mut wire = garbage.clone();
        wire.extend_from_slice(&packet_bytes);
        let found = decode_all_v2(&wire);
        let mut expected = vec![error];
        expected.extend_from_slice(&data);
        let last = found.last().cloned();
        prop_assert_eq!(last, Some((garbage.len(), wire.len(), id, STATUS, expected)), "{:02X?}", wire);
    }

    #[test]
    fn v1_packets_round_trip_and_resynchronise(
        garbage in tricky_bytes(60),
        id in 0u8..=0xFD,
        code in any::<u8>(),
        params in vec(any::<u8>(), 0..40),
    ) {
        let mut packet_bytes = Vec::new();
        protocol1::encode_instruction(id, code, &params, &mut packet_bytes).unwrap();
        let alone = decode_all_v1(&packet_bytes);
        prop_assert_eq!(alone, vec![(0, packet_bytes.len(), id, code, params.clone())]);
        let mut wire = garbage.clone();
        wire.extend_from_slice(&packet_bytes);
        let found = decode_all_v1(&wire);
        let real = (garbage.len(), wire.len(), id, code, params);
        // An 8-bit checksum lets a false packet in the garbage pass 1 time in 256; it may
        // then swallow the start of the real one. Anything else must find the real one.
        let swallowed = found.iter().any(|f| f.0 < garbage.len() && f.1 > garbage.len());
        prop_assert!(found.contains(&real) || swallowed, "{:02X?} -> {:?}", wire, found);
    }
}
