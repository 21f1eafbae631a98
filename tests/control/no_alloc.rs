//! The control loop's hot paths do not allocate once their buffers have grown: the
//! solver's forward, simultaneous and reach solves, encoding a Sync Write, decoding a Fast
//! Sync Read reply, both through the Client, and the loop's whole steady-state cycle over
//! the in-process simulated bus. Allocations are counted per thread by a wrapping global
//! allocator.

use crate::support::paths::repo_path;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::Duration;

use tendon::bus::{wire_time, Instant, Transport, TransportError};
use tendon::control::run::{Controller, CycleView, LoopOptions};
use tendon::control::ControlError;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::instructions::{encode_packet, FastSyncRead, SyncReadData, SyncWrite};
use tendon::dynamixel::packet::{self, FastBlock};
use tendon::dynamixel::{Client, ClientConfig, Protocol};
use tendon::hand::Hand;
use tendon::sim::SimBus;
use tendon::solve::{self, Equilibrium, Forward, PretensionedLengths, ReachTarget, SimultaneousOptions};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    /// Set while the simulated bus runs: its allocations are not the loop's.
    static NOT_COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if !NOT_COUNTING.with(Cell::get) {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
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
        // Sync Write (0x83) gets no reply; Fast Sync Read (0x8A) does, also right behind
        // a Sync Write in the same write.
        self.pending = 0;
        let mut packet = bytes;
        while packet.len() > 7 {
            if packet[7] == 0x8A {
                self.pending = self.reply.len();
            }
            let len = usize::from(u16::from_le_bytes([packet[5], packet[6]]));
            packet = &packet[(7 + len).min(packet.len())..];
        }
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
        client.sync_read_into(&FastSyncRead { address: 126, len: 10, ids: &ids }, data).unwrap();
    };
    cycle(&mut client, &mut data);
    let writes_alloc = allocations_in(|| client.sync_write(116, &writes).unwrap());
    let reads_alloc = allocations_in(|| {
        client.sync_read_into(&FastSyncRead { address: 126, len: 10, ids: &ids }, &mut data).unwrap()
    });
    assert_eq!((writes_alloc, reads_alloc), (0, 0));
    let n = allocations_in(|| {
        for _ in 0..100 {
            cycle(&mut client, &mut data);
        }
    });
    assert_eq!(n, 0);
    assert!(data.is_complete());
    // Both requests in one write, as the loop sends them.
    let n = allocations_in(|| {
        for _ in 0..100 {
            let write = SyncWrite { address: 116, writes: &writes };
            let read = FastSyncRead { address: 126, len: 10, ids: &ids };
            client.sync_write_fast_sync_read_into(&write, &read, &mut data).unwrap();
        }
    });
    assert_eq!(n, 0);
    assert!(data.is_complete());
}

/// The in-process bus with its own allocations left out of the count.
struct Uncounted(SimBus);

fn uncounted<R>(f: impl FnOnce() -> R) -> R {
    NOT_COUNTING.with(|c| c.set(true));
    let out = f();
    NOT_COUNTING.with(|c| c.set(false));
    out
}

impl Transport for Uncounted {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn baud_rate(&self) -> u32 {
        self.0.baud_rate()
    }
    fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError> {
        uncounted(|| self.0.set_baud_rate(baud))
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        uncounted(|| self.0.write_all(bytes))
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        uncounted(|| self.0.read(buf, deadline))
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        uncounted(|| self.0.discard_input())
    }
    fn now(&self) -> Instant {
        self.0.now()
    }
    fn sleep(&mut self, duration: Duration) {
        uncounted(|| self.0.sleep(duration))
    }
}

fn loop_allocations_per_cycle(options: LoopOptions) -> Vec<usize> {
    let hand = Hand::load(repo_path("hands/robot-hand.ron")).unwrap();
    let n = hand.tendon_count();
    let mut bus = SimBus::with_servos(3_000_000, Model::Xc330T288, 1..=n as u8).unwrap();
    for id in 1..=n as u8 {
        bus.servo_mut(id).unwrap().configure("return_delay_time", 0).unwrap();
    }
    let config = ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() };
    let mut client = Client::with_config(Uncounted(bus), config);
    let mut controller = Controller::start(&mut client, &hand, &vec![None; n], options).unwrap();
    // A move to a shipped pose (the forward and pretension solves at every cycle), then
    // the settle hold.
    let (trajectory, _) = controller.plan_move(&hand.poses[0].joints_rad, 0.3).unwrap();
    let mut counts = Vec::with_capacity(1000);
    let mut observe = |_: &CycleView<'_>| -> Result<(), ControlError> {
        counts.push(ALLOCATIONS.with(|a| a.get()));
        Ok(())
    };
    let report = controller.run(&trajectory, &mut observe).unwrap();
    assert!(report.cycles > 100 && report.frozen_cycles == 0, "{report:?}");
    assert!(counts.len() < counts.capacity(), "the observer's own buffer did not grow");
    counts.windows(2).map(|w| w[1] - w[0]).collect()
}

#[test]
fn the_control_loop_cycle_does_not_allocate_in_the_steady_state() {
    for (what, options) in [
        (
            "one Sync Write and one Fast Sync Read",
            LoopOptions { expect_taut: false, temperature_sweep: false, ..LoopOptions::default() },
        ),
        ("with the temperature sweep", LoopOptions { expect_taut: false, ..LoopOptions::default() }),
    ] {
        let per_cycle = loop_allocations_per_cycle(options);
        // The first cycles grow the buffers; after that, nothing.
        let late = &per_cycle[5..];
        assert!(late.iter().all(|&n| n == 0), "{what}: allocations per cycle {late:?}");
    }
}

#[test]
fn forward_simultaneous_and_reach_do_not_allocate() {
    for name in crate::support::hands::SHIPPED {
        let hand = crate::support::hands::load(name);
        let pose = hand.pose("pinch").unwrap_or(hand.pose("fist").unwrap()).to_vec();
        let mut forward = Forward::new(&hand);
        let mut lengths = vec![0.0; hand.tendon_count()];
        let mut cmd = PretensionedLengths::new(&hand);
        let plan = solve::Pretension { target_n: 5.0, floor_n: 0.0, slack_mm: 1.0 };
        solve::lengths_for_pose_with(&hand, &pose, &plan, &mut cmd).unwrap();
        let mut eq = Equilibrium::new(&hand);
        eq.joints_rad.copy_from_slice(&pose);
        let options = SimultaneousOptions::default();
        let target = ReachTarget::position(solve::fingertip(&hand, 0, &pose).unwrap());
        let mut q = hand.rest_pose();
        let rest = hand.rest_pose();
        let n = allocations_in(|| {
            solve::forward(&hand, &pose, &mut forward).unwrap();
            solve::tendon_lengths(&hand, &pose, &mut lengths).unwrap();
            solve::solve_lengths(&hand, &cmd.lengths_mm, &options, &mut eq).unwrap();
            // From rest: many iterations, Newton steps with the paths' curvature among them.
            eq.joints_rad.copy_from_slice(&rest);
            solve::solve_lengths(&hand, &cmd.lengths_mm, &options, &mut eq).unwrap();
            solve::reach(&hand, 0, &target, &mut q).unwrap();
        });
        assert_eq!(n, 0, "{name}: {n} allocations");
    }
}
