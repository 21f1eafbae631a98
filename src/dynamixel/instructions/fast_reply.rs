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
    Truncated {
        /// The block's position in request order, from 0.
        index: usize,
    },
    /// The block of `index` fails its running CRC.
    BadCrc {
        /// The block's position in request order, from 0.
        index: usize,
        /// The CRC carried in the block.
        claimed: u16,
        /// The running CRC computed through the block's data.
        computed: u16,
    },
    /// The block of `index` passed its CRC but came from another servo.
    WrongId {
        /// The block's position in request order, from 0.
        index: usize,
        /// The servo ID due at that position.
        expected: u8,
        /// The servo ID in the block.
        actual: u8,
    },
    /// The bytes do not start with a combined-reply header.
    NotFastReply,
    /// LEN disagrees with the request's layout.
    Length {
        /// The LEN the request's layout gives.
        expected: usize,
        /// The LEN in the packet.
        actual: usize,
    },
}

/// How far a walk got: `blocks` blocks checked and handed over, `consumed` bytes of the
/// packet used (all of it when complete), and the fault that stopped it, if any.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastOutcome {
    /// Blocks checked and handed over.
    pub blocks: usize,
    /// Bytes of the packet used (all of it when complete).
    pub consumed: usize,
    /// Why the walk stopped, if it did.
    pub fault: Option<FastFault>,
}

impl FastOutcome {
    /// Whether every block came, with good CRCs.
    pub fn is_complete(&self) -> bool {
        self.fault.is_none()
    }
}

/// The packet's LEN for `count` blocks of the lengths `layout` gives.
pub fn expected_len_field(count: usize, layout: impl Fn(usize) -> (u8, usize)) -> usize {
    1 + (0..count).map(|i| layout(i).1 + 4).sum::<usize>()
}

/// The first 8 bytes must be `FF FF FD 00 FE LEN LEN 55`; a shorter `wire` must be a
/// prefix of that. `None` when they are there.
fn check_prefix(wire: &[u8]) -> Option<FastOutcome> {
    const PREFIX: [u8; 8] = [HEADER[0], HEADER[1], HEADER[2], HEADER[3], BROADCAST_ID, 0, 0, STATUS];
    for (i, &b) in wire.iter().take(8).enumerate() {
        if (i < 5 || i == 7) && b != PREFIX[i] {
            return Some(FastOutcome { blocks: 0, consumed: 0, fault: Some(FastFault::NotFastReply) });
        }
    }
    if wire.len() < 8 {
        return Some(FastOutcome {
            blocks: 0,
            consumed: wire.len(),
            fault: Some(FastFault::Truncated { index: 0 }),
        });
    }
    None
}

/// Walks `wire` (starting at the packet's first header byte), checking each block's
/// CRC and ID against `layout(index) = (id, data length)`, handing each good block to
/// `sink(index, id, error byte, data)`.
#[inline]
pub fn walk(
    wire: &[u8],
    count: usize,
    layout: impl Fn(usize) -> (u8, usize),
    mut sink: impl FnMut(usize, u8, u8, &[u8]),
) -> FastOutcome {
    if let Some(stopped) = check_prefix(wire) {
        return stopped;
    }
    let expected = expected_len_field(count, &layout);
    let actual = usize::from(u16::from_le_bytes([wire[5], wire[6]]));
    if actual != expected {
        return FastOutcome { blocks: 0, consumed: 0, fault: Some(FastFault::Length { expected, actual }) };
    }
    let header_crc = crc::update(0, &wire[..8]);
    let mut previous_claimed = None;
    let mut pos = 8;
    for index in 0..count {
        let (id, len) = layout(index);
        let end = pos + 2 + len;
        let stop = |fault| FastOutcome { blocks: index, consumed: pos, fault: Some(fault) };
        if wire.len() < end + 2 {
            return stop(FastFault::Truncated { index });
        }
        // Each block's CRC continues from the previous block's CRC, which has already
        // been checked equal to the claimed one: start from the claimed bytes, so the
        // blocks do not wait on each other (the same check, without the serial chain).
        let start = previous_claimed.map_or(header_crc, crc::update_over_itself);
        let computed = crc::update(start, &wire[pos..end]);
        let claimed = u16::from_le_bytes([wire[end], wire[end + 1]]);
        if claimed != computed {
            return stop(FastFault::BadCrc { index, claimed, computed });
        }
        if wire[pos + 1] != id {
            return stop(FastFault::WrongId { index, expected: id, actual: wire[pos + 1] });
        }
        sink(index, id, wire[pos], &wire[pos + 2..end]);
        previous_claimed = Some(claimed);
        pos = end + 2;
    }
    FastOutcome { blocks: count, consumed: pos, fault: None }
}

/// [`walk`] for blocks of one length (Fast Sync Read), writing each block's data and
/// error byte straight into `data_out` (`ids.len() * len` bytes) and `errors_out`.
/// The same checks, without per-block bounds checks or calls: the control loop's path.
pub fn walk_uniform(
    wire: &[u8],
    ids: &[u8],
    len: usize,
    data_out: &mut [u8],
    errors_out: &mut [u8],
) -> FastOutcome {
    // The sizes a control loop reads, with the block size known at compile time.
    match len {
        2 => walk_fixed::<2, 4>(wire, ids, data_out, errors_out),
        4 => walk_fixed::<4, 6>(wire, ids, data_out, errors_out),
        10 => walk_fixed::<10, 12>(wire, ids, data_out, errors_out),
        _ => walk_any(wire, ids, len, data_out, errors_out),
    }
}

/// [`walk_uniform`] for `L` data bytes per block, `B = L + 2` checked bytes.
fn walk_fixed<const L: usize, const B: usize>(
    wire: &[u8],
    ids: &[u8],
    data_out: &mut [u8],
    errors_out: &mut [u8],
) -> FastOutcome {
    let count = ids.len();
    if let Some(stopped) = check_prefix(wire) {
        return stopped;
    }
    let expected = 1 + count * (L + 4);
    let actual = usize::from(u16::from_le_bytes([wire[5], wire[6]]));
    if actual != expected {
        return FastOutcome { blocks: 0, consumed: 0, fault: Some(FastFault::Length { expected, actual }) };
    }
    let stride = L + 4;
    let mut start = crc::update(0, &wire[..8]);
    let mut done = 0;
    for (index, ((block, &id), (out, error_out))) in wire[8..]
        .chunks_exact(stride)
        .zip(ids)
        .zip(data_out.chunks_exact_mut(L).zip(errors_out.iter_mut()))
        .enumerate()
    {
        let body: [u8; B] = block[..B].try_into().unwrap_or([0; B]);
        let computed = crc::step(start, body);
        let claimed = u16::from_le_bytes([block[B], block[B + 1]]);
        if claimed != computed || body[1] != id {
            let pos = 8 + index * stride;
            let fault = if claimed != computed {
                FastFault::BadCrc { index, claimed, computed }
            } else {
                FastFault::WrongId { index, expected: id, actual: body[1] }
            };
            return FastOutcome { blocks: index, consumed: pos, fault: Some(fault) };
        }
        *error_out = body[0];
        out.copy_from_slice(&body[2..]);
        start = crc::update_over_itself(claimed);
        done = index + 1;
    }
    let consumed = 8 + done * stride;
    if done < count {
        return FastOutcome { blocks: done, consumed, fault: Some(FastFault::Truncated { index: done }) };
    }
    FastOutcome { blocks: count, consumed, fault: None }
}

fn walk_any(wire: &[u8], ids: &[u8], len: usize, data_out: &mut [u8], errors_out: &mut [u8]) -> FastOutcome {
    let count = ids.len();
    if let Some(stopped) = check_prefix(wire) {
        return stopped;
    }
    let expected = 1 + count * (len + 4);
    let actual = usize::from(u16::from_le_bytes([wire[5], wire[6]]));
    if actual != expected {
        return FastOutcome { blocks: 0, consumed: 0, fault: Some(FastFault::Length { expected, actual }) };
    }
    let stride = len + 4;
    let mut start = crc::update(0, &wire[..8]);
    let blocks = wire[8..].chunks_exact(stride);
    let mut done = 0;
    for ((((block, &id), out), error_out), index) in
        blocks.zip(ids).zip(data_out.chunks_exact_mut(len.max(1))).zip(errors_out.iter_mut()).zip(0..)
    {
        let (body, crc_bytes) = block.split_at(len + 2);
        let computed = crc::update(start, body);
        let claimed = u16::from_le_bytes([crc_bytes[0], crc_bytes[1]]);
        let pos = 8 + index * stride;
        if claimed != computed {
            return FastOutcome {
                blocks: index,
                consumed: pos,
                fault: Some(FastFault::BadCrc { index, claimed, computed }),
            };
        }
        if body[1] != id {
            let fault = FastFault::WrongId { index, expected: id, actual: body[1] };
            return FastOutcome { blocks: index, consumed: pos, fault: Some(fault) };
        }
        *error_out = body[0];
        super::sync_read::copy_small(out, &body[2..]);
        start = crc::update_over_itself(claimed);
        done = index + 1;
    }
    let consumed = 8 + done * stride;
    if done < count {
        return FastOutcome { blocks: done, consumed, fault: Some(FastFault::Truncated { index: done }) };
    }
    FastOutcome { blocks: count, consumed, fault: None }
}
