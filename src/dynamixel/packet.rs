//! Protocol 2.0 framing: header, ID, length, instruction, parameters, CRC, with byte
//! stuffing. Sans-I/O: encoders append to a caller's buffer, the decoder reads from a
//! byte slice and writes de-stuffed parameters into a caller's buffer, so a reused
//! buffer makes the hot path allocation-free.
//!
//! Wire layout: `FF FF FD 00 | ID | LEN_L LEN_H | INST | params… | CRC_L CRC_H`, where
//! LEN counts INST, the stuffed parameters and the CRC. A status packet is an
//! instruction packet whose INST is [`STATUS`] and whose first parameter is the error
//! byte. The combined replies of Fast Sync Read and Fast Bulk Read are the one
//! exception to stuffing: they are sent, and must be read, unstuffed.

use super::{crc, stuffing};

/// The four header bytes of every Protocol 2.0 packet.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The ID every servo listens to.
pub const BROADCAST_ID: u8 = 0xFE;
/// The highest ID a servo can have.
pub const MAX_ID: u8 = 0xFC;
/// The instruction byte of a status (reply) packet.
pub const STATUS: u8 = 0x55;
/// Bytes before the instruction: header, ID, two length bytes.
pub const PREFIX_LEN: usize = 7;
/// Bytes a packet adds around its parameters: prefix, instruction, CRC.
pub const OVERHEAD: usize = PREFIX_LEN + 1 + 2;
/// Larger LEN fields are taken as a corrupt header rather than waited for.
pub const MAX_LEN_FIELD: usize = 4096;

/// Appends an instruction packet to `out`.
pub fn encode_instruction(id: u8, instruction: u8, params: &[u8], out: &mut Vec<u8>) {
    encode(id, instruction, None, params, out);
}

/// Appends a status packet (a servo's reply) to `out`.
pub fn encode_status(id: u8, error: u8, params: &[u8], out: &mut Vec<u8>) {
    encode(id, STATUS, Some(error), params, out);
}

fn encode(id: u8, instruction: u8, error: Option<u8>, params: &[u8], out: &mut Vec<u8>) {
    let start = out.len();
    out.extend_from_slice(&HEADER);
    out.push(id);
    out.extend_from_slice(&[0, 0]);
    let body_start = out.len();
    // The stuffing window runs over the whole body, instruction and error byte included.
    let mut head = [instruction, 0];
    let head = match error {
        Some(e) => {
            head[1] = e;
            &head[..]
        }
        None => &head[..1],
    };
    stuff_body(head, params, out);
    let len = out.len() - body_start + 2;
    out[start + 5..start + 7].copy_from_slice(&(len as u16).to_le_bytes());
    let crc = crc::checksum(&out[start..]);
    out.extend_from_slice(&crc.to_le_bytes());
}

fn stuff_body(head: &[u8], params: &[u8], out: &mut Vec<u8>) {
    // Stuffing is stateful across the join of head and params; the head bytes
    // (instruction, error) can end a pattern only in degenerate cases, so stuff the
    // concatenation through a small stack buffer for the head and continue.
    if params.is_empty() {
        stuffing::stuff_into(head, out);
        return;
    }
    if head.iter().all(|&b| b != 0xFF && b != 0xFD) {
        out.extend_from_slice(head);
        stuffing::stuff_into(params, out);
    } else {
        let mut joined = Vec::with_capacity(head.len() + params.len());
        joined.extend_from_slice(head);
        joined.extend_from_slice(params);
        stuffing::stuff_into(&joined, out);
    }
}

/// One block of a Fast Sync Read / Fast Bulk Read combined reply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastBlock<'a> {
    /// The servo ID.
    pub id: u8,
    /// The servo's error byte (as in a status packet).
    pub error: u8,
    /// The data read.
    pub data: &'a [u8],
}

/// Appends a combined Fast Sync/Bulk Read reply: ID 0xFE, one block per servo
/// `[ERR][ID][data…][CRC]`, each CRC the running CRC of the packet so far, unstuffed.
/// The first block's error byte sits where a normal status packet's error sits.
pub fn encode_fast_status(blocks: &[FastBlock<'_>], out: &mut Vec<u8>) {
    let start = out.len();
    let len: usize = 1 + blocks.iter().map(|b| b.data.len() + 4).sum::<usize>();
    out.extend_from_slice(&HEADER);
    out.push(BROADCAST_ID);
    out.extend_from_slice(&(len as u16).to_le_bytes());
    out.push(STATUS);
    let mut crc = crc::update(0, &out[start..]);
    for block in blocks {
        let block_start = out.len();
        out.push(block.error);
        out.push(block.id);
        out.extend_from_slice(block.data);
        crc = crc::update(crc, &out[block_start..]);
        let crc_bytes = crc.to_le_bytes();
        out.extend_from_slice(&crc_bytes);
        // The next block's running CRC covers this one's CRC bytes too, so the last
        // block's CRC is the CRC of the whole packet, as for any other packet.
        crc = crc::update(crc, &crc_bytes);
    }
    if blocks.is_empty() {
        out.extend_from_slice(&crc.to_le_bytes());
    }
}

/// What the decoder found at the front of a byte buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decode {
    /// A whole packet with a good CRC. Its parameters, de-stuffed (or raw, for a
    /// combined fast reply), are in the caller's buffer.
    Packet(PacketInfo),
    /// No whole packet yet. The first `garbage` bytes can never start one and may be
    /// dropped; keep the rest and read more.
    Incomplete {
        /// Bytes that can never start a packet.
        garbage: usize,
    },
    /// A header whose packet fails its CRC. Drop `consumed` bytes and decode again:
    /// the decoder resynchronises on the next header.
    BadCrc {
        /// Bytes to drop before decoding again.
        consumed: usize,
        /// The ID in the packet.
        id: u8,
        /// The CRC carried in the packet.
        claimed: u16,
        /// The CRC computed over the bytes received.
        computed: u16,
    },
}

/// Where a decoded packet sat in the buffer, and its routing fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PacketInfo {
    /// Bytes from the buffer's start through the packet's CRC: drop these to go on.
    pub consumed: usize,
    /// Bytes of garbage before the header.
    pub garbage: usize,
    /// The servo ID.
    pub id: u8,
    /// The instruction code of an instruction packet, 0x55 (Status) for a status packet.
    pub instruction: u8,
}

impl PacketInfo {
    /// Whether this is a combined Fast Sync/Bulk Read reply (not stuffed, ID 0xFE).
    pub fn is_fast_status(&self) -> bool {
        self.id == BROADCAST_ID && self.instruction == STATUS
    }
}

/// Finds the first packet in `buf`. On [`Decode::Packet`], `params` holds its
/// parameters (for a status packet: the error byte, then the data; for a combined fast
/// reply: everything after INST through the last block's data, inner CRCs included).
pub fn decode(buf: &[u8], params: &mut Vec<u8>) -> Decode {
    decode_from(buf, 0, params, true)
}

fn decode_from(buf: &[u8], mut from: usize, params: &mut Vec<u8>, look_ahead: bool) -> Decode {
    loop {
        let Some(start) = find_header(buf, from) else {
            // Keep a tail that could be the start of a header.
            let keep = partial_header_tail(buf);
            return Decode::Incomplete { garbage: buf.len() - keep };
        };
        if buf.len() < start + PREFIX_LEN {
            return Decode::Incomplete { garbage: start };
        }
        let id = buf[start + 4];
        let len = usize::from(u16::from_le_bytes([buf[start + 5], buf[start + 6]]));
        if !(3..=MAX_LEN_FIELD).contains(&len) || (id > MAX_ID && id != BROADCAST_ID) {
            // Not a plausible header: look again one byte further.
            from = start + 1;
            continue;
        }
        let total = PREFIX_LEN + len;
        if buf.len() < start + total {
            // Either a packet still arriving or a false header in garbage whose LEN
            // swallows what follows; a whole valid packet after it shows the latter.
            if !look_ahead {
                from = start + 1;
                continue;
            }
            if let found @ Decode::Packet(_) = decode_from(buf, start + 1, params, false) {
                return found;
            }
            return Decode::Incomplete { garbage: start };
        }
        let packet = &buf[start..start + total];
        let computed = crc::checksum(&packet[..total - 2]);
        let claimed = u16::from_le_bytes([packet[total - 2], packet[total - 1]]);
        if computed != claimed {
            if !look_ahead {
                from = start + 1;
                continue;
            }
            return Decode::BadCrc { consumed: start + HEADER.len(), id, claimed, computed };
        }
        let instruction = packet[PREFIX_LEN];
        let body = &packet[PREFIX_LEN + 1..total - 2];
        params.clear();
        let info = PacketInfo { consumed: start + total, garbage: start, id, instruction };
        if info.is_fast_status() {
            params.extend_from_slice(body);
        } else {
            // Stuffing's look-behind starts at INST, so INST primes the window.
            stuffing::unstuff_after(&[instruction], body, params);
        }
        return Decode::Packet(info);
    }
}

fn find_header(buf: &[u8], from: usize) -> Option<usize> {
    if buf.len() < from + HEADER.len() {
        return None;
    }
    buf[from..].windows(HEADER.len()).position(|w| w == HEADER).map(|p| p + from)
}

/// Length of the longest suffix of `buf` that is a proper prefix of the header.
fn partial_header_tail(buf: &[u8]) -> usize {
    (1..HEADER.len()).rev().find(|&k| buf.len() >= k && buf[buf.len() - k..] == HEADER[..k]).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
    }

    #[test]
    fn encodes_the_manuals_ping() {
        let mut out = Vec::new();
        encode_instruction(1, 0x01, &[], &mut out);
        assert_eq!(out, hex("FF FF FD 00 01 03 00 01 19 4E"));
    }

    #[test]
    fn encodes_a_stuffed_goal_position() {
        let mut out = Vec::new();
        encode_instruction(1, 0x03, &hex("74 00 FF FF FD FF"), &mut out);
        assert_eq!(out, hex("FF FF FD 00 01 0A 00 03 74 00 FF FF FD FD FF 23 E5"));
    }

    #[test]
    fn decodes_a_stuffed_status_after_garbage() {
        let mut wire = hex("00 FF 13 FF FF");
        wire.extend(hex("FF FF FD 00 01 0F 00 55 00 FF FF FD FD 00 00 00 00 08 00 00 61 00"));
        let mut params = Vec::new();
        let Decode::Packet(info) = decode(&wire, &mut params) else { panic!("no packet") };
        assert_eq!((info.id, info.instruction, info.garbage), (1, STATUS, 5));
        assert_eq!(info.consumed, wire.len());
        assert_eq!(params, hex("00 FF FF FD 00 00 00 00 08 00 00"));
    }

    #[test]
    fn fast_reply_round_trips_the_manuals_bytes() {
        let blocks = [
            FastBlock { id: 3, error: 0, data: &166u32.to_le_bytes() },
            FastBlock { id: 7, error: 0, data: &2079u32.to_le_bytes() },
            FastBlock { id: 4, error: 0, data: &1023u32.to_le_bytes() },
        ];
        let mut out = Vec::new();
        encode_fast_status(&blocks, &mut out);
        assert_eq!(
            out,
            hex("FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E")
        );
        let mut params = Vec::new();
        let Decode::Packet(info) = decode(&out, &mut params) else { panic!("no packet") };
        assert!(info.is_fast_status());
        assert_eq!(params.len(), 3 * 8 - 2);
    }

    #[test]
    fn waits_for_the_rest_and_keeps_a_partial_header() {
        let mut params = Vec::new();
        assert_eq!(decode(&hex("12 34 FF FF"), &mut params), Decode::Incomplete { garbage: 2 });
        assert_eq!(decode(&hex("FF FF FD 00 01 03"), &mut params), Decode::Incomplete { garbage: 0 });
    }

    #[test]
    fn a_false_header_with_a_long_length_does_not_hide_the_next_packet() {
        // Garbage that looks like the start of a 4000-byte packet, then a real reply.
        let mut wire = hex("FF FF FD 00 01 A0 0F 55");
        wire.extend(hex("FF FF FD 00 01 04 00 55 00 A1 0C"));
        let mut params = Vec::new();
        let Decode::Packet(info) = decode(&wire, &mut params) else {
            panic!("{:?}", decode(&wire, &mut params))
        };
        assert_eq!((info.garbage, info.consumed, info.id), (8, wire.len(), 1));
        assert_eq!(params, [0x00]);
    }

    #[test]
    fn the_instruction_byte_counts_for_stuffing() {
        // INST FF then params FF FD: the body holds FF FF FD, so an FD is stuffed after it.
        let mut out = Vec::new();
        encode_instruction(0, 0xFF, &[0xFF, 0xFD], &mut out);
        assert_eq!(&out[7..11], [0xFF, 0xFF, 0xFD, 0xFD]);
        let mut params = Vec::new();
        assert!(matches!(decode(&out, &mut params), Decode::Packet(_)));
        assert_eq!(params, [0xFF, 0xFD]);
    }

    #[test]
    fn a_bad_crc_is_reported_and_skipped() {
        let mut wire = hex("FF FF FD 00 01 03 00 01 19 4F");
        wire.extend(hex("FF FF FD 00 01 03 00 01 19 4E"));
        let mut params = Vec::new();
        let Decode::BadCrc { consumed, id, .. } = decode(&wire, &mut params) else { panic!() };
        assert_eq!(id, 1);
        let Decode::Packet(info) = decode(&wire[consumed..], &mut params) else { panic!() };
        assert_eq!(info.instruction, 0x01);
    }
}
