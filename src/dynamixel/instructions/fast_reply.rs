//! Walking the combined reply of Fast Sync Read and Fast Bulk Read.
//!
//! Layout: `FF FF FD 00 FE LEN 55`, then per servo in request order
//! `[ERR][ID][data…][CRC_L CRC_H]`, where each CRC is the running CRC of the packet from
//! its first byte through that block's data (earlier CRC bytes included). The packet is
//! not byte-stuffed. Checking every block's CRC keeps the good prefix when a later
//! servo is missing, and names the first servo that is.

use crate::dynamixel::crc;
use crate::dynamixel::packet::{BROADCAST_ID, HEADER, STATUS};

/// Why a walk stopped before the last block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FastFault {
    /// The bytes end inside the block of `index`: more may come, or that servo is silent.
    Truncated { index: usize },
    /// The block of `index` fails its running CRC.
    BadCrc { index: usize, claimed: u16, computed: u16 },
    /// The block of `index` passed its CRC but came from another servo.
    WrongId { index: usize, expected: u8, actual: u8 },
    /// The bytes do not start with a combined-reply header.
    NotFastReply,
    /// LEN disagrees with the request's layout.
    Length { expected: usize, actual: usize },
}

/// How far a walk got: `blocks` blocks checked and handed over, `consumed` bytes of the
/// packet used (all of it when complete), and the fault that stopped it, if any.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastOutcome {
    pub blocks: usize,
    pub consumed: usize,
    pub fault: Option<FastFault>,
}

impl FastOutcome {
    pub fn is_complete(&self) -> bool {
        self.fault.is_none()
    }
}

/// The packet's LEN for `count` blocks of the lengths `layout` gives.
pub fn expected_len_field(count: usize, layout: impl Fn(usize) -> (u8, usize)) -> usize {
    1 + (0..count).map(|i| layout(i).1 + 4).sum::<usize>()
}

/// Walks `wire` (starting at the packet's first header byte), checking each block's
/// CRC and ID against `layout(index) = (id, data length)`, handing each good block to
/// `sink(index, id, error byte, data)`.
pub fn walk(
    wire: &[u8],
    count: usize,
    layout: impl Fn(usize) -> (u8, usize),
    mut sink: impl FnMut(usize, u8, u8, &[u8]),
) -> FastOutcome {
    const PREFIX: [u8; 8] = [HEADER[0], HEADER[1], HEADER[2], HEADER[3], BROADCAST_ID, 0, 0, STATUS];
    let fail = |fault, consumed| FastOutcome { blocks: 0, consumed, fault: Some(fault) };
    for (i, &b) in wire.iter().take(8).enumerate() {
        if (i < 5 || i == 7) && b != PREFIX[i] {
            return fail(FastFault::NotFastReply, 0);
        }
    }
    if wire.len() < 8 {
        return fail(FastFault::Truncated { index: 0 }, wire.len());
    }
    let expected = expected_len_field(count, &layout);
    let actual = usize::from(u16::from_le_bytes([wire[5], wire[6]]));
    if actual != expected {
        return fail(FastFault::Length { expected, actual }, 0);
    }
    let mut crc = crc::update(0, &wire[..8]);
    let mut pos = 8;
    for index in 0..count {
        let (id, len) = layout(index);
        let end = pos + 2 + len;
        let stop = |fault| FastOutcome { blocks: index, consumed: pos, fault: Some(fault) };
        if wire.len() < end + 2 {
            return stop(FastFault::Truncated { index });
        }
        crc = crc::update(crc, &wire[pos..end]);
        let claimed = u16::from_le_bytes([wire[end], wire[end + 1]]);
        if claimed != crc {
            return stop(FastFault::BadCrc { index, claimed, computed: crc });
        }
        if wire[pos + 1] != id {
            return stop(FastFault::WrongId { index, expected: id, actual: wire[pos + 1] });
        }
        sink(index, id, wire[pos], &wire[pos + 2..end]);
        crc = crc::update(crc, &wire[end..end + 2]);
        pos = end + 2;
    }
    FastOutcome { blocks: count, consumed: pos, fault: None }
}
