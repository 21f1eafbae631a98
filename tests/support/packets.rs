//! Raw-packet helpers for the simulator tests: build instructions with the real
//! encoder, push them through the SimBus transport, decode whatever comes back.

use std::time::Duration;

use tendon::bus::Transport;
use tendon::dynamixel::control_table::Model;
use tendon::dynamixel::packet::{self, Decode};
use tendon::sim::{SimBus, VirtualServo};

pub const PING: u8 = 0x01;
pub const READ: u8 = 0x02;
pub const WRITE: u8 = 0x03;
pub const REG_WRITE: u8 = 0x04;
pub const ACTION: u8 = 0x05;
pub const FACTORY_RESET: u8 = 0x06;
pub const REBOOT: u8 = 0x08;
pub const CLEAR: u8 = 0x10;
pub const SYNC_READ: u8 = 0x82;
pub const SYNC_WRITE: u8 = 0x83;
pub const FAST_SYNC_READ: u8 = 0x8A;
pub const BULK_READ: u8 = 0x92;
pub const BULK_WRITE: u8 = 0x93;
pub const FAST_BULK_READ: u8 = 0x9A;

/// One status packet as received: ID, error byte, data (for a fast reply: raw body).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Status {
    pub id: u8,
    pub error: u8,
    pub data: Vec<u8>,
}

impl Status {
    pub fn u32(&self) -> u32 {
        u32::from_le_bytes(self.data[..4].try_into().unwrap())
    }
    pub fn i32(&self) -> i32 {
        self.u32() as i32
    }
}

/// A bus at 1 Mbit/s with `count` XC330-T288s on IDs 1..=count, return delay 0.
pub fn bus_with(count: u8) -> SimBus {
    let mut bus = SimBus::new(1_000_000);
    for id in 1..=count {
        bus.add_servo(servo(Model::Xc330T288, id)).unwrap();
    }
    bus
}

pub fn servo(model: Model, id: u8) -> VirtualServo {
    let mut s = VirtualServo::new(model, id);
    s.configure("baud_rate", 3).unwrap();
    s.configure("return_delay_time", 0).unwrap();
    s
}

/// Sends one instruction and collects every status packet that arrives within `wait`.
/// Returns the packets and the time from the write to the last byte received.
pub fn exchange(
    bus: &mut SimBus,
    id: u8,
    instruction: u8,
    params: &[u8],
    wait: Duration,
) -> (Vec<Status>, Duration) {
    let mut out = Vec::new();
    packet::encode_instruction(id, instruction, params, &mut out);
    exchange_raw(bus, &out, wait)
}

pub fn exchange_raw(bus: &mut SimBus, bytes: &[u8], wait: Duration) -> (Vec<Status>, Duration) {
    exchange_until(bus, bytes, usize::MAX, wait)
}

/// Like [`exchange`], but stops as soon as `expect` packets are in (as a driver does).
pub fn exchange_n(
    bus: &mut SimBus,
    id: u8,
    instruction: u8,
    params: &[u8],
    expect: usize,
    wait: Duration,
) -> (Vec<Status>, Duration) {
    let mut out = Vec::new();
    packet::encode_instruction(id, instruction, params, &mut out);
    exchange_until(bus, &out, expect, wait)
}

pub fn exchange_until(
    bus: &mut SimBus,
    bytes: &[u8],
    expect: usize,
    wait: Duration,
) -> (Vec<Status>, Duration) {
    let t0 = bus.now();
    bus.write_all(bytes).unwrap();
    let deadline = t0 + wait;
    let mut wire = Vec::new();
    let mut last = t0;
    let mut buf = [0u8; 512];
    loop {
        let n = bus.read(&mut buf, deadline).unwrap();
        if n == 0 {
            break;
        }
        last = bus.now();
        wire.extend_from_slice(&buf[..n]);
        if decode_all(&wire).len() >= expect {
            break;
        }
    }
    (decode_all(&wire), last - t0)
}

pub fn decode_all(mut wire: &[u8]) -> Vec<Status> {
    let mut got = Vec::new();
    let mut params = Vec::new();
    loop {
        match packet::decode(wire, &mut params) {
            Decode::Packet(info) => {
                assert_eq!(info.instruction, packet::STATUS, "only status packets come back");
                if info.is_fast_status() {
                    got.push(Status { id: info.id, error: params[0], data: params.clone() });
                } else {
                    got.push(Status { id: info.id, error: params[0], data: params[1..].to_vec() });
                }
                wire = &wire[info.consumed..];
            }
            Decode::BadCrc { consumed, .. } => wire = &wire[consumed..],
            Decode::Incomplete { .. } => return got,
        }
    }
}

pub const WAIT: Duration = Duration::from_millis(20);

/// Write helper: `(address, data)` to `id`, returns the reply (if any).
pub fn write(bus: &mut SimBus, id: u8, address: u16, data: &[u8]) -> Option<Status> {
    let mut p = address.to_le_bytes().to_vec();
    p.extend_from_slice(data);
    exchange_n(bus, id, WRITE, &p, 1, WAIT).0.into_iter().next()
}

pub fn read(bus: &mut SimBus, id: u8, address: u16, length: u16) -> Option<Status> {
    let mut p = address.to_le_bytes().to_vec();
    p.extend_from_slice(&length.to_le_bytes());
    exchange_n(bus, id, READ, &p, 1, WAIT).0.into_iter().next()
}

pub fn wire_time(bytes: usize, baud: u32) -> Duration {
    tendon::bus::wire_time(bytes, baud)
}
