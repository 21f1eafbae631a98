//! The protocol's hot path in a control loop: encoding one Sync Write of goal positions
//! for 20 servos, and decoding one Fast Sync Read reply from 20 servos (4 bytes each:
//! Present Position; and 10 bytes each: Present Current + Velocity + Position from
//! address 126). Buffers are reused, as the loop reuses them: no allocation.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use tendon::dynamixel::instructions::{encode_packet, FastSyncRead, SyncReadData, SyncWrite};
use tendon::dynamixel::packet::{self, FastBlock};

const SERVOS: u8 = 20;

fn sync_write(c: &mut Criterion) {
    let writes: Vec<(u8, [u8; 4])> =
        (1..=SERVOS).map(|id| (id, (2048 + i32::from(id) * 37).to_le_bytes())).collect();
    let mut out = Vec::with_capacity(256);
    c.bench_function("encode sync write goal position x20", |b| {
        b.iter(|| {
            out.clear();
            encode_packet(&SyncWrite { address: 116, writes: black_box(&writes) }, &mut out);
            black_box(out.len())
        })
    });
}

fn fast_reply(ids: &[u8], len: usize) -> Vec<u8> {
    let data: Vec<Vec<u8>> =
        ids.iter().map(|&id| (0..len).map(|k| id.wrapping_mul(31).wrapping_add(k as u8)).collect()).collect();
    let blocks: Vec<FastBlock<'_>> =
        ids.iter().zip(&data).map(|(&id, d)| FastBlock { id, error: 0, data: d }).collect();
    let mut wire = Vec::new();
    packet::encode_fast_status(&blocks, &mut wire);
    wire
}

fn fast_sync_read(c: &mut Criterion) {
    let ids: Vec<u8> = (1..=SERVOS).collect();
    for (address, len, what) in [(132u16, 4u16, "position"), (126, 10, "current+velocity+position")] {
        let wire = fast_reply(&ids, usize::from(len));
        let request = FastSyncRead { address, len, ids: &ids };
        let mut out = SyncReadData::new();
        assert!(request.decode_into(&wire, &mut out).is_complete());
        c.bench_function(
            &format!("decode fast sync read x20 {what} ({len} B each, {} B packet)", wire.len()),
            |b| {
                b.iter(|| {
                    let outcome = request.decode_into(black_box(&wire), &mut out);
                    black_box((outcome.blocks, out.u32_at(19, 0)))
                })
            },
        );
    }
}

criterion_group!(benches, sync_write, fast_sync_read);
criterion_main!(benches);
