//! Protocol 1.0 framing, sans-I/O like [`super::packet`]: `FF FF | ID | LEN | INST or
//! ERR | params… | CHK`, LEN = params + 2, CHK = !(ID + LEN + INST + Σparams). No
//! reserved byte, no stuffing, 8-bit addresses. The instructions that exist in 1.0
//! (Ping, Read, Write, Reg Write, Action, Reset, Sync Write, Bulk Read) share their
//! codes with 2.0 and encode their 1.0 parameters in
//! [`super::instructions::Instruction::encode_params_v1`].
//!
//! The status error byte is a bit field. Instruction, checksum, range and angle-limit
//! bits mean this instruction failed; overload, overheating and input voltage are
//! hardware conditions, which the driver reports like 2.0's alert.

use std::fmt;

use super::error::ProtocolError;
use super::status::error_bits;

/// The two bytes that start every packet.
pub const HEADER: [u8; 2] = [0xFF, 0xFF];
/// The ID every servo obeys and none answers.
pub const BROADCAST_ID: u8 = 0xFE;
/// Bytes a packet adds around its parameters: header, ID, LEN, INST/ERR, checksum.
pub const OVERHEAD: usize = 6;

/// The checksum over ID, LEN, INST/ERR and parameters.
pub fn checksum(bytes: &[u8]) -> u8 {
    !bytes.iter().fold(0u8, |acc, &b| acc.wrapping_add(b))
}

/// Appends an instruction packet; refuses more parameters than LEN can count.
pub fn encode_instruction(
    id: u8,
    instruction: u8,
    params: &[u8],
    out: &mut Vec<u8>,
) -> Result<(), ProtocolError> {
    encode(id, instruction, params, out)
}

/// Appends a status packet (a servo's reply).
pub fn encode_status(id: u8, error: u8, params: &[u8], out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    encode(id, error, params, out)
}

fn encode(id: u8, code: u8, params: &[u8], out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    let len = u8::try_from(params.len() + 2).map_err(|_| ProtocolError::TooLarge {
        instruction: "Protocol 1.0 packet",
        what: "parameter count",
        value: params.len(),
        bits: 8,
    })?;
    let start = out.len();
    out.extend_from_slice(&HEADER);
    out.extend_from_slice(&[id, len, code]);
    out.extend_from_slice(params);
    let chk = checksum(&out[start + 2..]);
    out.push(chk);
    Ok(())
}

/// What the decoder found at the front of a byte buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decode1 {
    /// A whole packet with a good checksum; its parameters are in the caller's buffer.
    Packet(Packet1),
    /// No whole packet yet; the first `garbage` bytes can be dropped.
    Incomplete {
        /// Bytes that can never start a packet.
        garbage: usize,
    },
    /// A packet failing its checksum: drop `consumed` bytes and decode again.
    BadChecksum {
        /// Bytes to drop before decoding again.
        consumed: usize,
        /// The ID in the packet.
        id: u8,
        /// The checksum carried in the packet.
        claimed: u8,
        /// The checksum computed over the bytes received.
        computed: u8,
    },
}

/// Where a decoded packet sat, and its fields.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Packet1 {
    /// Bytes from the buffer's start through the packet's checksum: drop these to go on.
    pub consumed: usize,
    /// Bytes of garbage before the header.
    pub garbage: usize,
    /// The servo ID.
    pub id: u8,
    /// The instruction of an instruction packet, the error byte of a status packet.
    pub code: u8,
}

/// Finds the first packet in `buf`, its parameters into `params`.
pub fn decode(buf: &[u8], params: &mut Vec<u8>) -> Decode1 {
    decode_from(buf, 0, params, true)
}

fn decode_from(buf: &[u8], mut from: usize, params: &mut Vec<u8>, look_ahead: bool) -> Decode1 {
    loop {
        let Some(start) =
            buf.get(from..).and_then(|b| b.windows(2).position(|w| w == HEADER)).map(|p| p + from)
        else {
            let keep = usize::from(buf.last() == Some(&0xFF));
            return Decode1::Incomplete { garbage: buf.len() - keep };
        };
        if buf.len() < start + 4 {
            return Decode1::Incomplete { garbage: start };
        }
        let id = buf[start + 2];
        let len = usize::from(buf[start + 3]);
        if id == 0xFF || len < 2 {
            // `FF FF FF`: the header may start one byte later.
            from = start + 1;
            continue;
        }
        let total = 4 + len;
        if buf.len() < start + total {
            // Either a packet still arriving or a false header in garbage; a whole valid
            // packet after it shows it was the latter.
            if !look_ahead {
                from = start + 1;
                continue;
            }
            if let found @ Decode1::Packet(_) = decode_from(buf, start + 1, params, false) {
                return found;
            }
            return Decode1::Incomplete { garbage: start };
        }
        let computed = checksum(&buf[start + 2..start + total - 1]);
        let claimed = buf[start + total - 1];
        if computed != claimed {
            if !look_ahead {
                from = start + 1;
                continue;
            }
            return Decode1::BadChecksum { consumed: start + 2, id, claimed, computed };
        }
        params.clear();
        params.extend_from_slice(&buf[start + 5..start + total - 1]);
        return Decode1::Packet(Packet1 {
            consumed: start + total,
            garbage: start,
            id,
            code: buf[start + 4],
        });
    }
}

/// A Protocol 1.0 status error byte.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Status1Error(pub u8);

error_bits! {
    Status1Error {
        /// The supply voltage is outside the limits.
        INPUT_VOLTAGE = 0x01, input_voltage, "input voltage error";
        /// A goal position outside the angle limits.
        ANGLE_LIMIT = 0x02, angle_limit, "angle limit error";
        /// The internal temperature is above its limit.
        OVERHEATING = 0x04, overheating, "overheating error";
        /// An instruction parameter out of range.
        RANGE = 0x08, range, "range error";
        /// The instruction packet's checksum did not match.
        CHECKSUM = 0x10, checksum, "checksum error";
        /// The load exceeds the maximum torque.
        OVERLOAD = 0x20, overload, "overload error";
        /// An undefined instruction, or Action without a Reg Write.
        INSTRUCTION = 0x40, instruction, "instruction error";
    }
}

impl Status1Error {
    /// The bits that say this instruction failed.
    pub const FAILURES: u8 = Self::ANGLE_LIMIT | Self::RANGE | Self::CHECKSUM | Self::INSTRUCTION;
    /// The bits that report a hardware condition.
    pub const HARDWARE: u8 = Self::INPUT_VOLTAGE | Self::OVERHEATING | Self::OVERLOAD;

    /// The failure bits, if any is set.
    pub fn failure(self) -> Option<Status1Error> {
        let bits = self.0 & Self::FAILURES;
        (bits != 0).then_some(Status1Error(bits))
    }
    /// A hardware condition is reported (the 1.0 counterpart of 2.0's alert).
    pub fn hardware(self) -> bool {
        self.0 & Self::HARDWARE != 0
    }
}

impl fmt::Display for Status1Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0 == 0 {
            return f.write_str("no error");
        }
        let names: Vec<&str> = self.names().collect();
        write!(f, "{} ({:#04x})", names.join(", "), self.0)
    }
}

impl std::error::Error for Status1Error {}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
    }

    #[test]
    fn encodes_the_manuals_sync_write_and_bulk_read() {
        let mut out = Vec::new();
        encode_instruction(0xFE, 0x83, &hex("1E 04 00 10 00 50 01 01 20 02 60 03"), &mut out).unwrap();
        assert_eq!(out, hex("FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67"));
        out.clear();
        encode_instruction(0xFE, 0x92, &hex("00 02 01 1E 02 02 24"), &mut out).unwrap();
        assert_eq!(out, hex("FF FF FE 09 92 00 02 01 1E 02 02 24 1D"));
    }

    #[test]
    fn decodes_after_garbage_and_a_false_header() {
        let mut wire = hex("00 FF FF 07 F0 12");
        wire.extend(hex("FF FF 01 04 00 00 80 7A"));
        let mut params = Vec::new();
        let Decode1::Packet(p) = decode(&wire, &mut params) else {
            panic!("no packet: {:?}", decode(&wire, &mut params))
        };
        assert_eq!((p.id, p.code, p.consumed), (1, 0, wire.len()));
        assert_eq!(params, [0x00, 0x80]);
    }

    #[test]
    fn several_false_headers_do_not_hide_the_packet_after_them() {
        let wire = hex("FF FF FF FD FF FF FD FF FF FF 00 02 00 FD");
        let mut params = Vec::new();
        let Decode1::Packet(p) = decode(&wire, &mut params) else {
            panic!("{:?}", decode(&wire, &mut params))
        };
        assert_eq!((p.garbage, p.id, p.consumed), (8, 0, wire.len()));
    }

    #[test]
    fn a_bad_checksum_is_reported_then_skipped() {
        let mut wire = hex("FF FF 01 02 00 FD");
        wire.extend(hex("FF FF 01 02 00 FC"));
        let mut params = Vec::new();
        let Decode1::BadChecksum { consumed, claimed, computed, .. } = decode(&wire, &mut params) else {
            panic!()
        };
        assert_eq!((claimed, computed), (0xFD, 0xFC));
        assert!(matches!(decode(&wire[consumed..], &mut params), Decode1::Packet(_)));
    }

    #[test]
    fn error_bits_split_into_failures_and_hardware() {
        let e = Status1Error(0x24);
        assert!(e.overload() && e.overheating() && e.hardware());
        assert_eq!(e.failure(), None);
        assert_eq!(Status1Error(0x48).failure(), Some(Status1Error(0x48)));
        assert_eq!(Status1Error(0x24).to_string(), "overheating error, overload error (0x24)");
    }

    #[test]
    fn too_many_parameters_are_refused() {
        let mut out = Vec::new();
        assert!(encode_instruction(1, 3, &[0; 254], &mut out).is_err());
        assert!(out.is_empty());
    }
}
