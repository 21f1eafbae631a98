//! The control loop's protocol path does not allocate once its buffers have grown:
//! encoding a Sync Write, decoding a Fast Sync Read reply, and both through the Client.
//! Allocations are counted per thread by a wrapping global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::Duration;

use tendon::bus::{wire_time, Instant, Transport, TransportError};
use tendon::dynamixel::instructions::{encode_packet, FastSyncRead, SyncReadData, SyncWrite};
use tendon::dynamixel::packet::{self, FastBlock};
use tendon::dynamixel::{Client, Protocol};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(|a| a.get());
    f();
    ALLOCATIONS.with(|a| a.get()) - before
}

fn fast_reply(ids: &[u8], len: usize) -> Vec<u8> {
    let data: Vec<Vec<u8>> = ids.iter().map(|&id| vec![id; len]).collect();
    let blocks: Vec<FastBlock<'_>> =
        ids.iter().zip(&data).map(|(&id, d)| FastBlock { id, error: 0, data: d }).collect();
    let mut wire = Vec::new();
    packet::encode_fast_status(&blocks, &mut wire);
    wire
}

#[test]
fn encoding_and_decoding_reuse_their_buffers() {
    let ids: Vec<u8> = (1..=20).collect();
    let writes: Vec<(u8, [u8; 4])> =
        ids.iter().map(|&id| (id, (i32::from(id) * 100).to_le_bytes())).collect();
    let wire = fast_reply(&ids, 10);
    let request = FastSyncRead { address: 126, len: 10, ids: &ids };
    let mut out = Vec::new();
    let mut data = SyncReadData::new();
    // Warm up: buffers grow once.
    encode_packet(&SyncWrite { address: 116, writes: &writes }, &mut out);
    request.decode_into(&wire, &mut data);
    let n = allocations_in(|| {
        for _ in 0..100 {
            out.clear();
            encode_packet(&SyncWrite { address: 116, writes: &writes }, &mut out);
            assert!(request.decode_into(&wire, &mut data).is_complete());
        }
    });
    assert_eq!(n, 0);
    assert_eq!(data.data(19), Some(&[20u8; 10][..]));
}

/// Answers every write with the same canned reply, allocating nothing itself.
struct Canned {
    reply: Vec<u8>,
    pending: usize,
    now: Duration,
}

impl Transport for Canned {
    fn name(&self) -> &str {
        "canned"
    }
    fn baud_rate(&self) -> u32 {
        4_000_000
    }
    fn set_baud_rate(&mut self, _baud: u32) -> Result<(), TransportError> {
        Ok(())
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.now += wire_time(bytes.len(), 4_000_000);
        // Sync Write (0x83) gets no reply; Fast Sync Read does.
        self.pending = if bytes[7] == 0x8A { self.reply.len() } else { 0 };
        Ok(())
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        if self.pending == 0 {
            self.now = self.now.max(deadline.0);
            return Ok(0);
        }
        let start = self.reply.len() - self.pending;
        let n = self.pending.min(buf.len());
        buf[..n].copy_from_slice(&self.reply[start..start + n]);
        self.pending -= n;
        Ok(n)
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        Ok(())
    }
    fn now(&self) -> Instant {
        Instant(self.now)
    }
    fn sleep(&mut self, duration: Duration) {
        self.now += duration;
    }
}

#[test]
fn a_client_control_cycle_does_not_allocate() {
    let ids: Vec<u8> = (1..=20).collect();
    let writes: Vec<(u8, [u8; 4])> =
        ids.iter().map(|&id| (id, (i32::from(id) * 100).to_le_bytes())).collect();
    let mut client =
        Client::new(Canned { reply: fast_reply(&ids, 10), pending: 0, now: Duration::ZERO }, Protocol::V2);
    let mut data = SyncReadData::new();
    let cycle = |client: &mut Client<Canned>, data: &mut SyncReadData| {
        client.sync_write(116, &writes).unwrap();
        client.fast_sync_read_into(126, 10, &ids, data).unwrap();
    };
    cycle(&mut client, &mut data);
    let writes_alloc = allocations_in(|| client.sync_write(116, &writes).unwrap());
    let reads_alloc = allocations_in(|| client.fast_sync_read_into(126, 10, &ids, &mut data).unwrap());
    assert_eq!((writes_alloc, reads_alloc), (0, 0));
    let n = allocations_in(|| {
        for _ in 0..100 {
            cycle(&mut client, &mut data);
        }
    });
    assert_eq!(n, 0);
    assert!(data.is_complete());
}
