//! Every packet the manufacturer publishes, from `../shared/vectors/*.tsv`, read at test
//! time: each instruction is built from its meaning and must encode to exactly those
//! bytes, each status must decode to its meaning, each `reject` must be refused.

use std::collections::BTreeSet;
use std::path::PathBuf;

use tendon::dynamixel::instructions::{
    encode_packet, encode_packet_v1, Action, BackupOperation, BulkRead, BulkReadEntry, BulkWrite,
    BulkWriteEntry, Clear, ClearKind, ControlTableBackup, FactoryReset, FastBulkRead, FastSyncRead,
    Instruction, Ping, Protocol, Read, Reboot, RegWrite, Replies, ResetMode, SyncRead, SyncReadData,
    SyncWrite, Write,
};
use tendon::dynamixel::packet::{self, Decode, BROADCAST_ID, STATUS};
use tendon::dynamixel::protocol1::{self, Decode1, Status1Error};
use tendon::dynamixel::status::StatusByte;

struct Vector {
    line: usize,
    name: String,
    kind: String,
    bytes: Vec<u8>,
    meaning: String,
}

/// `shared/vectors` beside the crate (`../shared/vectors`), or beside an ancestor of it
/// (a worktree one level deeper).
fn vectors_dir() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    root.ancestors()
        .skip(1)
        .map(|a| a.join("shared").join("vectors"))
        .find(|p| p.is_dir())
        .unwrap_or_else(|| {
            panic!(
                "test vectors not found: expected a directory {} (the manufacturer's packets, protocol1.tsv and protocol2.tsv)",
                root.join("../shared/vectors").display()
            )
        })
}

fn load(file: &str) -> Vec<Vector> {
    let path = vectors_dir().join(file);
    let text =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut vectors = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() || line.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = line.split('\t').collect();
        assert_eq!(
            cols.len(),
            4,
            "{}:{}: expected 4 tab-separated columns, got {}",
            path.display(),
            i + 1,
            cols.len()
        );
        let bytes = cols[2]
            .split_whitespace()
            .map(|b| {
                u8::from_str_radix(b, 16)
                    .unwrap_or_else(|e| panic!("{}:{}: bad hex {b:?}: {e}", path.display(), i + 1))
            })
            .collect();
        vectors.push(Vector {
            line: i + 1,
            name: cols[0].into(),
            kind: cols[1].into(),
            bytes,
            meaning: cols[3].into(),
        });
    }
    assert!(!vectors.is_empty(), "{} holds no vectors", path.display());
    vectors
}

fn v2<I: Instruction>(request: I) -> Vec<u8> {
    let mut out = Vec::new();
    encode_packet(&request, &mut out);
    out
}

fn v1<I: Instruction>(request: I) -> Vec<u8> {
    let mut out = Vec::new();
    encode_packet_v1(&request, &mut out).expect("encodes in Protocol 1.0");
    out
}

/// The Protocol 2.0 instruction each named vector means.
fn instruction_v2(name: &str) -> Option<Vec<u8>> {
    let b = |v: u32| v.to_le_bytes();
    Some(match name {
        "ping_id1" => v2(Ping { id: 1 }),
        "ping_broadcast" => {
            // Broadcast ping is the scan; the framing is the same as any instruction.
            let mut out = Vec::new();
            packet::encode_instruction(BROADCAST_ID, Ping::CODE, &[], &mut out);
            out
        }
        "read_id1_present_position" => v2(Read { id: 1, address: 132, len: 4 }),
        "write_id1_goal_position_512" => v2(Write { id: 1, address: 116, data: &b(512) }),
        "reg_write_id1_goal_velocity_200" => v2(RegWrite { id: 1, address: 104, data: &b(200) }),
        "action_id1" => v2(Action { id: 1 }),
        "factory_reset_id1_keep_id" => v2(FactoryReset { id: 1, mode: ResetMode::KeepId }),
        "reboot_id1" => v2(Reboot { id: 1 }),
        "clear_multiturn_id1" => v2(Clear { id: 1, kind: ClearKind::MultiTurn }),
        "backup_store_id1" => v2(ControlTableBackup { id: 1, operation: BackupOperation::Store }),
        "backup_restore_id1" => v2(ControlTableBackup { id: 1, operation: BackupOperation::Restore }),
        "sync_read_present_position_ids_1_2" => v2(SyncRead { address: 132, len: 4, ids: &[1, 2] }),
        "sync_write_goal_position_1_150_2_170" => {
            v2(SyncWrite { address: 116, writes: &[(1, b(150)), (2, b(170))] })
        }
        "fast_sync_read_present_position_ids_3_7_4" => {
            v2(FastSyncRead { address: 132, len: 4, ids: &[3, 7, 4] })
        }
        "bulk_read_1_voltage_2_temperature" => v2(BulkRead {
            reads: &[
                BulkReadEntry { id: 1, address: 144, len: 2 },
                BulkReadEntry { id: 2, address: 146, len: 1 },
            ],
        }),
        "bulk_write_1_addr32_160_2_addr31_80" => v2(BulkWrite {
            writes: &[
                BulkWriteEntry { id: 1, address: 32, data: &160u16.to_le_bytes() },
                BulkWriteEntry { id: 2, address: 31, data: &[80] },
            ],
        }),
        "fast_bulk_read_3_7_4" => v2(FastBulkRead {
            reads: &[
                BulkReadEntry { id: 3, address: 132, len: 4 },
                BulkReadEntry { id: 7, address: 124, len: 2 },
                BulkReadEntry { id: 4, address: 146, len: 1 },
            ],
        }),
        _ => return None,
    })
}

/// Decodes one Protocol 2.0 status packet that must fill the whole vector.
fn one_status(v: &Vector) -> (u8, StatusByte, Vec<u8>) {
    let mut params = Vec::new();
    let Decode::Packet(info) = packet::decode(&v.bytes, &mut params) else {
        panic!("line {} {}: does not decode: {:?}", v.line, v.name, packet::decode(&v.bytes, &mut params))
    };
    assert_eq!(
        (info.consumed, info.garbage, info.instruction),
        (v.bytes.len(), 0, STATUS),
        "line {} {}",
        v.line,
        v.name
    );
    (info.id, StatusByte(params[0]), params[1..].to_vec())
}

fn replies_of(v: &Vector) -> Replies {
    let (id, status, data) = one_status(v);
    assert_eq!(status.error(), None, "{}", v.name);
    let mut replies = Replies::new();
    replies.push(id, status.alert(), &data);
    replies
}

fn check_status_v2(v: &Vector) {
    let p = Protocol::V2;
    match v.name.as_str() {
        "ping_reply_id1" | "ping_reply_id2" => {
            let id = if v.name.ends_with('1') { 1 } else { 2 };
            let reply = Ping { id }.parse_reply(&replies_of(v), p).unwrap();
            assert_eq!(
                (reply.id, reply.model_number, reply.firmware_version, reply.alert),
                (id, Some(1030), Some(38), false)
            );
        }
        "read_reply_id1_166" | "sync_read_reply_id1_166" => {
            let reply = Read { id: 1, address: 132, len: 4 }.parse_reply(&replies_of(v), p).unwrap();
            assert_eq!(u32::from_le_bytes(reply.value.try_into().unwrap()), 166);
        }
        "sync_read_reply_id2_2079" => {
            let reply = Read { id: 2, address: 132, len: 4 }.parse_reply(&replies_of(v), p).unwrap();
            assert_eq!(u32::from_le_bytes(reply.value.try_into().unwrap()), 2079);
        }
        "ok_reply_id1" => {
            let ack = Write { id: 1, address: 116, data: &[0; 4] }.parse_reply(&replies_of(v), p).unwrap();
            assert_eq!(ack.map(|a| (a.id, a.alert)), Some((1, false)));
        }
        "bulk_read_reply_id1_voltage_119" => {
            let (id, status, data) = one_status(v);
            assert_eq!((id, status.error(), u16::from_le_bytes([data[0], data[1]])), (1, None, 119));
        }
        "bulk_read_reply_id2_temperature_36" => {
            let (id, status, data) = one_status(v);
            assert_eq!((id, status.error(), data), (2, None, vec![36]));
        }
        "fast_sync_read_reply_3_7_4" => {
            let request = FastSyncRead { address: 132, len: 4, ids: &[3, 7, 4] };
            let mut out = SyncReadData::new();
            let outcome = request.decode_into(&v.bytes, &mut out);
            assert!(outcome.is_complete(), "{outcome:?}");
            assert_eq!(outcome.consumed, v.bytes.len());
            let values: Vec<u32> = (0..3).map(|i| out.u32_at(i, 0).unwrap()).collect();
            assert_eq!(values, [166, 2079, 1023]);
            assert_eq!(out.get(7), Some(&2079u32.to_le_bytes()[..]));
        }
        "fast_bulk_read_reply_3_7_4" => {
            let layout = [(3u8, 4usize), (7, 2), (4, 1)];
            let mut blocks = Vec::new();
            let outcome = tendon::dynamixel::instructions::fast_reply::walk(
                &v.bytes,
                3,
                |i| layout[i],
                |_, id, err, data| blocks.push((id, err, data.to_vec())),
            );
            assert!(outcome.is_complete(), "{outcome:?}");
            assert_eq!(
                blocks,
                [
                    (3, 0, 166u32.to_le_bytes().to_vec()),
                    (7, 0, 421u16.to_le_bytes().to_vec()),
                    (4, 0, vec![31])
                ]
            );
        }
        other => panic!(
            "line {}: status vector {other:?} ({}) has no meaning in this test; add it",
            v.line, v.meaning
        ),
    }
}

#[test]
fn every_protocol2_vector_encodes_decodes_or_is_refused_as_published() {
    let vectors = load("protocol2.tsv");
    let mut seen = BTreeSet::new();
    for v in &vectors {
        match v.kind.as_str() {
            "instruction" => {
                let built = instruction_v2(&v.name).unwrap_or_else(|| {
                    panic!(
                        "line {}: instruction vector {:?} ({}) has no meaning in this test; add it",
                        v.line, v.name, v.meaning
                    )
                });
                assert_eq!(built, v.bytes, "line {} {}: {}", v.line, v.name, v.meaning);
                let mut params = Vec::new();
                let Decode::Packet(info) = packet::decode(&v.bytes, &mut params) else {
                    panic!("{} does not decode", v.name)
                };
                assert_eq!(
                    (info.consumed, info.id, info.instruction),
                    (v.bytes.len(), v.bytes[4], v.bytes[7])
                );
            }
            "status" => check_status_v2(v),
            "reject" => {
                let mut params = Vec::new();
                match packet::decode(&v.bytes, &mut params) {
                    Decode::BadCrc { claimed, computed, .. } => assert_ne!(claimed, computed),
                    other => {
                        panic!("line {} {}: a misprinted packet was accepted: {other:?}", v.line, v.name)
                    }
                }
            }
            other => panic!("line {}: unknown kind {other:?}", v.line),
        }
        seen.insert(v.name.clone());
    }
    assert_eq!(seen.len(), vectors.len(), "duplicate vector names");
}

/// The two Sync Read replies, back to back, parse as the Sync Read asked.
#[test]
fn protocol2_sync_read_replies_parse_together() {
    let vectors = load("protocol2.tsv");
    let mut replies = Replies::new();
    for name in ["sync_read_reply_id1_166", "sync_read_reply_id2_2079"] {
        let v = vectors.iter().find(|v| v.name == name).unwrap_or_else(|| panic!("vector {name} missing"));
        let (id, status, data) = one_status(v);
        replies.push(id, status.alert(), &data);
    }
    let data = SyncRead { address: 132, len: 4, ids: &[1, 2] }.parse_reply(&replies, Protocol::V2).unwrap();
    assert_eq!((data.u32_at(0, 0), data.u32_at(1, 0)), (Some(166), Some(2079)));
    // In the wrong order they are refused, not swapped.
    let wrong = SyncRead { address: 132, len: 4, ids: &[2, 1] }.parse_reply(&replies, Protocol::V2);
    assert!(wrong.is_err());
}

fn instruction_v1(name: &str) -> Option<Vec<u8>> {
    Some(match name {
        "write_id1_addr12_100_170" => v1(Write { id: 1, address: 12, data: &[100, 170] }),
        "ping_id1" => v1(Ping { id: 1 }),
        "read_id1_addr43_1" => v1(Read { id: 1, address: 43, len: 1 }),
        "write_broadcast_id_1" => v1(Write { id: BROADCAST_ID, address: 3, data: &[1] }),
        "reg_write_id1_addr30_500" => v1(RegWrite { id: 1, address: 30, data: &500u16.to_le_bytes() }),
        "action_broadcast" => v1(Action { id: BROADCAST_ID }),
        "reset_id0" => v1(FactoryReset { id: 0, mode: ResetMode::All }),
        _ => return None,
    })
}

fn status_v1(v: &Vector) -> (u8, Status1Error, Vec<u8>) {
    let mut params = Vec::new();
    let Decode1::Packet(p) = protocol1::decode(&v.bytes, &mut params) else {
        panic!("line {} {}: does not decode", v.line, v.name)
    };
    assert_eq!((p.consumed, p.garbage), (v.bytes.len(), 0), "{}", v.name);
    (p.id, Status1Error(p.code), params)
}

#[test]
fn every_protocol1_vector_encodes_decodes_or_is_refused_as_published() {
    let vectors = load("protocol1.tsv");
    for v in &vectors {
        match v.kind.as_str() {
            "instruction" => {
                let built = instruction_v1(&v.name).unwrap_or_else(|| {
                    panic!(
                        "line {}: instruction vector {:?} ({}) has no meaning in this test; add it",
                        v.line, v.name, v.meaning
                    )
                });
                assert_eq!(built, v.bytes, "line {} {}: {}", v.line, v.name, v.meaning);
            }
            "status" => {
                let (id, error, data) = status_v1(v);
                match v.name.as_str() {
                    "ping_reply_id1" => {
                        assert_eq!((id, error, data.len()), (1, Status1Error(0), 0));
                        let mut replies = Replies::new();
                        replies.push(id, false, &data);
                        let reply = Ping { id: 1 }.parse_reply(&replies, Protocol::V1).unwrap();
                        assert_eq!(reply.model_number, None);
                    }
                    "read_reply_id1_32" => assert_eq!((id, error, data), (1, Status1Error(0), vec![32])),
                    "reset_reply_id0" => assert_eq!((id, error, data.len()), (0, Status1Error(0), 0)),
                    "status_overload_overheat" => {
                        assert_eq!((id, data.len()), (1, 0));
                        assert!(error.overload() && error.overheating());
                        assert!(!error.instruction() && !error.checksum() && !error.range());
                        assert!(!error.angle_limit() && !error.input_voltage());
                        assert_eq!(
                            error.failure(),
                            None,
                            "hardware bits are not a failure of the instruction"
                        );
                    }
                    other => panic!(
                        "line {}: status vector {other:?} ({}) has no meaning in this test",
                        v.line, v.meaning
                    ),
                }
            }
            "reject" => {
                let mut params = Vec::new();
                assert!(
                    matches!(protocol1::decode(&v.bytes, &mut params), Decode1::BadChecksum { .. }),
                    "line {} {}: accepted",
                    v.line,
                    v.name
                );
            }
            other => panic!("line {}: unknown kind {other:?}", v.line),
        }
    }
}

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
}

/// Further packets from the protocol reference beside the vectors (a user's packet, a
/// non-X device's fast read, constructed stuffing and clear-errors packets, and the
/// 1.0 Sync Write and Bulk Read), built from their meaning.
#[test]
fn reference_packets_beyond_the_vector_files() {
    let cases: [(Vec<u8>, &str); 7] = [
        (
            v2(Write { id: 3, address: 112, data: &170u32.to_le_bytes() }),
            "FF FF FD 00 03 09 00 03 70 00 AA 00 00 00 FF 21",
        ),
        (
            v2(FastSyncRead { address: 580, len: 4, ids: &[1, 2] }),
            "FF FF FD 00 FE 09 00 8A 44 02 04 00 01 02 72 F2",
        ),
        (
            v2(Write { id: 1, address: 116, data: &(-131_073i32).to_le_bytes() }),
            "FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD FF 23 E5",
        ),
        (v2(Read { id: 1, address: 0, len: 2 }), "FF FF FD 00 01 07 00 02 00 00 02 00 21 51"),
        (v2(Clear { id: 1, kind: ClearKind::Errors }), "FF FF FD 00 01 08 00 10 02 45 52 43 4C D5 EB"),
        (
            v1(SyncWrite {
                address: 30,
                writes: &[(0, [0x10, 0x00, 0x50, 0x01]), (1, [0x20, 0x02, 0x60, 0x03])],
            }),
            "FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67",
        ),
        (
            v1(BulkRead {
                reads: &[
                    BulkReadEntry { id: 1, address: 30, len: 2 },
                    BulkReadEntry { id: 2, address: 36, len: 2 },
                ],
            }),
            "FF FF FE 09 92 00 02 01 1E 02 02 24 1D",
        ),
    ];
    for (built, expected) in cases {
        assert_eq!(built, hex(expected), "{expected}");
    }
    // The constructed stuffed status: current -1, velocity 253, position 2048.
    let mut params = Vec::new();
    let wire = hex("FF FF FD 00 01 0F 00 55 00 FF FF FD FD 00 00 00 00 08 00 00 61 00");
    let Decode::Packet(info) = packet::decode(&wire, &mut params) else { panic!() };
    assert_eq!(info.consumed, wire.len());
    let data = &params[1..];
    assert_eq!(i16::from_le_bytes([data[0], data[1]]), -1);
    assert_eq!(i32::from_le_bytes(data[2..6].try_into().unwrap()), 253);
    assert_eq!(i32::from_le_bytes(data[6..10].try_into().unwrap()), 2048);
    // Factory reset modes and the broadcast-everything refusal.
    assert_eq!(v2(FactoryReset { id: 1, mode: ResetMode::All })[8], 0xFF);
    assert_eq!(v2(FactoryReset { id: 1, mode: ResetMode::KeepIdAndBaud })[8], 0x02);
    assert!(FactoryReset { id: BROADCAST_ID, mode: ResetMode::All }.validate().is_err());
    assert!(FactoryReset { id: BROADCAST_ID, mode: ResetMode::KeepId }.validate().is_ok());
}
