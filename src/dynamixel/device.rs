//! The device side of Protocol 2.0: an instruction packet's (instruction, parameters),
//! as [`packet::decode`] delivers them, turned into a typed
//! [`DeviceRequest`] a servo (real or simulated) can execute. Borrowing, no allocation:
//! the per-servo entries of the sync and bulk instructions are iterated in place.
//!
//! Malformed parameters are a [`RequestError`] that says what was wrong and maps to
//! the status error code a servo answers with. The Protocol 1.0 subset is in
//! [`protocol1`].

pub mod protocol1;

use super::packet;

/// Instruction codes of Protocol 2.0.
pub mod code {
    /// Ping: the servo answers with its model number and firmware version.
    pub const PING: u8 = 0x01;
    /// Read: bytes of the control table.
    pub const READ: u8 = 0x02;
    /// Write: bytes to the control table, applied at once.
    pub const WRITE: u8 = 0x03;
    /// Reg Write: a write held until Action.
    pub const REG_WRITE: u8 = 0x04;
    /// Action: applies the held Reg Write.
    pub const ACTION: u8 = 0x05;
    /// Factory Reset: the control table back to its defaults.
    pub const FACTORY_RESET: u8 = 0x06;
    /// Reboot.
    pub const REBOOT: u8 = 0x08;
    /// Clear: the multi-turn count, or latched errors.
    pub const CLEAR: u8 = 0x10;
    /// Control Table Backup: store or restore the control table.
    pub const CONTROL_TABLE_BACKUP: u8 = 0x20;
    /// Sync Read: the same item from several servos, one status packet each.
    pub const SYNC_READ: u8 = 0x82;
    /// Sync Write: the same item to several servos.
    pub const SYNC_WRITE: u8 = 0x83;
    /// Fast Sync Read: a Sync Read answered in one combined status packet.
    pub const FAST_SYNC_READ: u8 = 0x8A;
    /// Bulk Read: a different item from each of several servos.
    pub const BULK_READ: u8 = 0x92;
    /// Bulk Write: a different item to each of several servos.
    pub const BULK_WRITE: u8 = 0x93;
    /// Fast Bulk Read: a Bulk Read answered in one combined status packet.
    pub const FAST_BULK_READ: u8 = 0x9A;
}

/// Status error numbers a servo answers with (the driver's, [`super::status::number`]).
pub use super::status::number as status;

/// What Factory Reset resets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FactoryResetMode {
    /// 0xFF: everything.
    All,
    /// 0x01: everything but the ID.
    ExceptId,
    /// 0x02: everything but the ID and the baud rate.
    ExceptIdAndBaud,
}

impl FactoryResetMode {
    /// The mode for an option byte; `None` for a byte that is no mode.
    pub fn from_byte(byte: u8) -> Option<Self> {
        match byte {
            0xFF => Some(Self::All),
            0x01 => Some(Self::ExceptId),
            0x02 => Some(Self::ExceptIdAndBaud),
            _ => None,
        }
    }

    /// The option byte of this mode.
    pub fn byte(self) -> u8 {
        match self {
            Self::All => 0xFF,
            Self::ExceptId => 0x01,
            Self::ExceptIdAndBaud => 0x02,
        }
    }
}

/// Clear option 0x01: reset the multi-turn count; key "DXL\"".
pub const CLEAR_MULTI_TURN: (u8, [u8; 4]) = (0x01, *b"DXL\"");
/// Clear option 0x02: clear errors (newer devices); key "ERCL".
pub const CLEAR_ERRORS: (u8, [u8; 4]) = (0x02, *b"ERCL");
/// Control Table Backup key "CTRL" (option 1 store, 2 restore).
pub const BACKUP_KEY: [u8; 4] = *b"CTRL";

/// A decoded instruction, borrowing the packet's parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceRequest<'a> {
    /// Answer with the model number and firmware version.
    Ping,
    /// Answer with `length` bytes from `address`.
    Read {
        /// The control-table address of the first byte.
        address: u16,
        /// The number of bytes.
        length: u16,
    },
    /// Write `data` at `address` now.
    Write {
        /// The control-table address of the first byte.
        address: u16,
        /// The bytes to write.
        data: &'a [u8],
    },
    /// Hold a write of `data` at `address` until Action.
    RegWrite {
        /// The control-table address of the first byte.
        address: u16,
        /// The bytes to write.
        data: &'a [u8],
    },
    /// Apply the held Reg Write.
    Action,
    /// Reset the control table to its defaults.
    FactoryReset(FactoryResetMode),
    /// Restart the servo.
    Reboot,
    /// Reset the multi-turn count or clear errors ([`CLEAR_MULTI_TURN`], [`CLEAR_ERRORS`]).
    Clear {
        /// What to clear (0x01 multi-turn, 0x02 errors).
        option: u8,
        /// The 4-byte key that must go with the option.
        key: [u8; 4],
    },
    /// Store or restore the control table ([`BACKUP_KEY`]).
    ControlTableBackup {
        /// 1: store, 2: restore.
        option: u8,
        /// The 4-byte key, "CTRL".
        key: [u8; 4],
    },
    /// The same `length` bytes at `address` from each of `ids`, one status packet each.
    SyncRead {
        /// The control-table address of the first byte.
        address: u16,
        /// The number of bytes per servo.
        length: u16,
        /// The servos asked, in answering order.
        ids: &'a [u8],
    },
    /// The same item written to several servos, each with its own data.
    SyncWrite {
        /// The control-table address of the first byte.
        address: u16,
        /// The number of data bytes per servo.
        length: u16,
        /// Each servo's ID and data.
        entries: SyncWriteEntries<'a>,
    },
    /// A Sync Read answered in one combined status packet.
    FastSyncRead {
        /// The control-table address of the first byte.
        address: u16,
        /// The number of bytes per servo.
        length: u16,
        /// The servos asked, in answering order.
        ids: &'a [u8],
    },
    /// A different item from each servo, one status packet each.
    BulkRead {
        /// Each servo's ID, address and length, in answering order.
        entries: BulkReadEntries<'a>,
    },
    /// A different item written to each servo.
    BulkWrite {
        /// Each servo's ID, address and data.
        entries: BulkWriteEntries<'a>,
    },
    /// A Bulk Read answered in one combined status packet.
    FastBulkRead {
        /// Each servo's ID, address and length, in answering order.
        entries: BulkReadEntries<'a>,
    },
}

/// Why an instruction's parameters could not be decoded.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RequestError {
    /// An instruction code the protocol does not define.
    #[error("unknown instruction 0x{instruction:02X}")]
    UnknownInstruction {
        /// The instruction code.
        instruction: u8,
    },
    /// Parameters of a length the instruction cannot have.
    #[error("instruction 0x{instruction:02X} takes {expected} parameter bytes, got {actual}")]
    WrongLength {
        /// The instruction code.
        instruction: u8,
        /// The parameter lengths it takes, as text (e.g. "at least 3 (address, data)").
        expected: &'static str,
        /// The number of parameter bytes received.
        actual: usize,
    },
    /// A Factory Reset option byte that is no mode.
    #[error("factory reset option 0x{option:02X} is not 0xFF, 0x01 or 0x02")]
    BadResetMode {
        /// The option byte received.
        option: u8,
    },
    /// The same servo ID twice in one multi-servo instruction.
    #[error("ID {id} appears more than once in instruction 0x{instruction:02X}")]
    DuplicateId {
        /// The instruction code.
        instruction: u8,
        /// The repeated servo ID.
        id: u8,
    },
    /// A listed ID above the protocol's highest servo ID.
    #[error("ID {id} in instruction 0x{instruction:02X} is not a servo ID (0-252)")]
    BadId {
        /// The instruction code.
        instruction: u8,
        /// The ID listed.
        id: u8,
    },
    /// A multi-servo instruction that lists no servo.
    #[error("instruction 0x{instruction:02X} lists no servo")]
    NoEntries {
        /// The instruction code.
        instruction: u8,
    },
}

impl RequestError {
    /// The status error number a servo answers this with.
    pub fn status_error(&self) -> u8 {
        match self {
            RequestError::UnknownInstruction { .. } => status::INSTRUCTION,
            RequestError::WrongLength { .. } | RequestError::NoEntries { .. } => status::DATA_LENGTH,
            RequestError::BadResetMode { .. }
            | RequestError::DuplicateId { .. }
            | RequestError::BadId { .. } => status::DATA_RANGE,
        }
    }
}

/// The per-servo blocks of a Sync Write: `[ID][length data bytes]` each.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyncWriteEntries<'a> {
    raw: &'a [u8],
    length: usize,
}

impl<'a> SyncWriteEntries<'a> {
    /// `(id, data)` for each servo, in packet order.
    pub fn iter(&self) -> impl Iterator<Item = (u8, &'a [u8])> + 'a {
        let raw: &'a [u8] = self.raw;
        raw.chunks_exact(self.length + 1).map(|c| (c[0], &c[1..]))
    }

    /// The data for `id`, if the packet has an entry for it.
    pub fn for_id(&self, id: u8) -> Option<&'a [u8]> {
        self.iter().find(|&(i, _)| i == id).map(|(_, d)| d)
    }

    /// The number of servos.
    pub fn len(&self) -> usize {
        self.raw.len() / (self.length + 1)
    }

    /// Whether no servo is listed.
    pub fn is_empty(&self) -> bool {
        self.raw.is_empty()
    }
}

/// One servo's entry of a Bulk Read or Fast Bulk Read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkReadEntry {
    /// The servo ID.
    pub id: u8,
    /// The control-table address of the first byte to read.
    pub address: u16,
    /// The number of bytes to read.
    pub length: u16,
}

/// The entries of a Bulk Read: `[ID][addr LE16][len LE16]` each in Protocol 2.0,
/// `[length][ID][address]` (one byte apiece) in 1.0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkReadEntries<'a> {
    raw: &'a [u8],
    v1: bool,
}

impl<'a> BulkReadEntries<'a> {
    /// Bytes per entry.
    fn stride(&self) -> usize {
        if self.v1 {
            3
        } else {
            5
        }
    }

    /// The entries, in packet order.
    pub fn iter(&self) -> impl Iterator<Item = BulkReadEntry> + 'a {
        let (raw, v1): (&'a [u8], bool) = (self.raw, self.v1);
        raw.chunks_exact(self.stride()).map(move |c| {
            if v1 {
                BulkReadEntry { id: c[1], address: u16::from(c[2]), length: u16::from(c[0]) }
            } else {
                let le = |at: usize| u16::from_le_bytes([c[at], c[at + 1]]);
                BulkReadEntry { id: c[0], address: le(1), length: le(3) }
            }
        })
    }

    /// The number of servos.
    pub fn len(&self) -> usize {
        self.raw.len() / self.stride()
    }

    /// Whether no servo is listed.
    pub fn is_empty(&self) -> bool {
        self.raw.is_empty()
    }
}

/// One servo's entry of a Bulk Write (the instruction's own type).
pub use crate::dynamixel::instructions::BulkWriteEntry;

/// The entries of a Bulk Write: `[ID][addr LE16][len LE16][len data bytes]` each,
/// validated when decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkWriteEntries<'a> {
    raw: &'a [u8],
}

impl<'a> BulkWriteEntries<'a> {
    /// The entries, in packet order (a truncated last entry ends the iteration).
    pub fn iter(&self) -> BulkWriteIter<'a> {
        BulkWriteIter { rest: self.raw }
    }

    /// The entry for `id`, if the packet has one.
    pub fn for_id(&self, id: u8) -> Option<BulkWriteEntry<'a>> {
        self.iter().find(|e| e.id == id)
    }
}

/// Iterator over [`BulkWriteEntries`].
#[derive(Clone, Debug)]
pub struct BulkWriteIter<'a> {
    rest: &'a [u8],
}

impl<'a> Iterator for BulkWriteIter<'a> {
    type Item = BulkWriteEntry<'a>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.rest.len() < 5 {
            return None;
        }
        let id = self.rest[0];
        let address = u16::from_le_bytes([self.rest[1], self.rest[2]]);
        let length = usize::from(u16::from_le_bytes([self.rest[3], self.rest[4]]));
        let data = self.rest.get(5..5 + length)?;
        self.rest = &self.rest[5 + length..];
        Some(BulkWriteEntry { id, address, data })
    }
}

fn le16(p: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([p[at], p[at + 1]])
}

fn wrong(instruction: u8, expected: &'static str, actual: usize) -> RequestError {
    RequestError::WrongLength { instruction, expected, actual }
}

/// `actual` parameter bytes where the instruction takes exactly `want`.
fn exact(instruction: u8, actual: usize, want: usize, expected: &'static str) -> Result<(), RequestError> {
    if actual == want {
        Ok(())
    } else {
        Err(wrong(instruction, expected, actual))
    }
}

/// IDs 0 to `max_id` (the protocol's highest servo ID), each once, at least one.
fn check_ids(instruction: u8, max_id: u8, ids: impl Iterator<Item = u8>) -> Result<(), RequestError> {
    let mut seen = [false; 256];
    let mut any = false;
    for id in ids {
        any = true;
        if id > max_id {
            return Err(RequestError::BadId { instruction, id });
        }
        if std::mem::replace(&mut seen[usize::from(id)], true) {
            return Err(RequestError::DuplicateId { instruction, id });
        }
    }
    if any {
        Ok(())
    } else {
        Err(RequestError::NoEntries { instruction })
    }
}

/// The `[ID][length data bytes]` blocks of a Sync Write, after its address and length;
/// `expected` is the parameter count the error names.
fn sync_write_entries<'a>(
    instruction: u8,
    raw: &'a [u8],
    length: usize,
    expected: &'static str,
    actual: usize,
    max_id: u8,
) -> Result<SyncWriteEntries<'a>, RequestError> {
    if length == 0 || raw.is_empty() || raw.len() % (length + 1) != 0 {
        return Err(wrong(instruction, expected, actual));
    }
    let entries = SyncWriteEntries { raw, length };
    check_ids(instruction, max_id, entries.iter().map(|(id, _)| id))?;
    Ok(entries)
}

impl<'a> DeviceRequest<'a> {
    /// Decodes an instruction packet's instruction code and (de-stuffed) parameters.
    pub fn decode(instruction: u8, params: &'a [u8]) -> Result<DeviceRequest<'a>, RequestError> {
        let n = params.len();
        let exact = |want: usize, what: &'static str| exact(instruction, n, want, what);
        match instruction {
            code::PING => {
                exact(0, "0")?;
                Ok(DeviceRequest::Ping)
            }
            code::READ => {
                exact(4, "4 (address, length)")?;
                Ok(DeviceRequest::Read { address: le16(params, 0), length: le16(params, 2) })
            }
            code::WRITE | code::REG_WRITE => {
                if n < 3 {
                    return Err(wrong(instruction, "at least 3 (address, data)", n));
                }
                let (address, data) = (le16(params, 0), &params[2..]);
                Ok(if instruction == code::WRITE {
                    DeviceRequest::Write { address, data }
                } else {
                    DeviceRequest::RegWrite { address, data }
                })
            }
            code::ACTION => {
                exact(0, "0")?;
                Ok(DeviceRequest::Action)
            }
            code::FACTORY_RESET => {
                exact(1, "1 (option)")?;
                FactoryResetMode::from_byte(params[0])
                    .map(DeviceRequest::FactoryReset)
                    .ok_or(RequestError::BadResetMode { option: params[0] })
            }
            code::REBOOT => {
                exact(0, "0")?;
                Ok(DeviceRequest::Reboot)
            }
            code::CLEAR | code::CONTROL_TABLE_BACKUP => {
                exact(5, "5 (option, 4-byte key)")?;
                let option = params[0];
                let key = [params[1], params[2], params[3], params[4]];
                Ok(if instruction == code::CLEAR {
                    DeviceRequest::Clear { option, key }
                } else {
                    DeviceRequest::ControlTableBackup { option, key }
                })
            }
            code::SYNC_READ | code::FAST_SYNC_READ => {
                if n < 5 {
                    return Err(wrong(instruction, "4 (address, length) + at least one ID", n));
                }
                let (address, length, ids) = (le16(params, 0), le16(params, 2), &params[4..]);
                check_ids(instruction, packet::MAX_ID, ids.iter().copied())?;
                Ok(if instruction == code::SYNC_READ {
                    DeviceRequest::SyncRead { address, length, ids }
                } else {
                    DeviceRequest::FastSyncRead { address, length, ids }
                })
            }
            code::SYNC_WRITE => {
                if n < 4 {
                    return Err(wrong(instruction, "4 (address, length) + entries", n));
                }
                let (address, length, raw) = (le16(params, 0), le16(params, 2), &params[4..]);
                let what = "4 + a multiple of (1 + length)";
                let entries = sync_write_entries(instruction, raw, length.into(), what, n, packet::MAX_ID)?;
                Ok(DeviceRequest::SyncWrite { address, length, entries })
            }
            code::BULK_READ | code::FAST_BULK_READ => {
                if n == 0 || n % 5 != 0 {
                    return Err(wrong(instruction, "a multiple of 5 (ID, address, length)", n));
                }
                let entries = BulkReadEntries { raw: params, v1: false };
                check_ids(instruction, packet::MAX_ID, entries.iter().map(|e| e.id))?;
                Ok(if instruction == code::BULK_READ {
                    DeviceRequest::BulkRead { entries }
                } else {
                    DeviceRequest::FastBulkRead { entries }
                })
            }
            code::BULK_WRITE => {
                // Walk the variable-length entries once so iteration can trust them.
                let mut rest = params;
                while !rest.is_empty() {
                    if rest.len() < 5 {
                        return Err(wrong(instruction, "whole (ID, address, length, data) entries", n));
                    }
                    let length = usize::from(le16(rest, 3));
                    if length == 0 || rest.len() < 5 + length {
                        return Err(wrong(instruction, "whole (ID, address, length, data) entries", n));
                    }
                    rest = &rest[5 + length..];
                }
                let entries = BulkWriteEntries { raw: params };
                check_ids(instruction, packet::MAX_ID, entries.iter().map(|e| e.id))?;
                Ok(DeviceRequest::BulkWrite { entries })
            }
            _ => Err(RequestError::UnknownInstruction { instruction }),
        }
    }

    /// The instruction code.
    pub fn instruction(&self) -> u8 {
        match self {
            DeviceRequest::Ping => code::PING,
            DeviceRequest::Read { .. } => code::READ,
            DeviceRequest::Write { .. } => code::WRITE,
            DeviceRequest::RegWrite { .. } => code::REG_WRITE,
            DeviceRequest::Action => code::ACTION,
            DeviceRequest::FactoryReset(_) => code::FACTORY_RESET,
            DeviceRequest::Reboot => code::REBOOT,
            DeviceRequest::Clear { .. } => code::CLEAR,
            DeviceRequest::ControlTableBackup { .. } => code::CONTROL_TABLE_BACKUP,
            DeviceRequest::SyncRead { .. } => code::SYNC_READ,
            DeviceRequest::SyncWrite { .. } => code::SYNC_WRITE,
            DeviceRequest::FastSyncRead { .. } => code::FAST_SYNC_READ,
            DeviceRequest::BulkRead { .. } => code::BULK_READ,
            DeviceRequest::BulkWrite { .. } => code::BULK_WRITE,
            DeviceRequest::FastBulkRead { .. } => code::FAST_BULK_READ,
        }
    }

    /// Whether this is one of the read family (answered at Status Return Level 1).
    pub fn is_read(&self) -> bool {
        matches!(
            self,
            DeviceRequest::Read { .. }
                | DeviceRequest::SyncRead { .. }
                | DeviceRequest::FastSyncRead { .. }
                | DeviceRequest::BulkRead { .. }
                | DeviceRequest::FastBulkRead { .. }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamixel::packet::{decode, encode_instruction, Decode};

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
    }

    fn request_of(wire: &str, params: &mut Vec<u8>) -> (u8, u8) {
        let Decode::Packet(info) = decode(&hex(wire), params) else { panic!("not a packet: {wire}") };
        (info.id, info.instruction)
    }

    #[test]
    fn decodes_the_manuals_instruction_packets() {
        let mut p = Vec::new();
        let (id, inst) = request_of("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", &mut p);
        assert_eq!(id, 1);
        assert_eq!(DeviceRequest::decode(inst, &p), Ok(DeviceRequest::Read { address: 132, length: 4 }));

        let (_, inst) = request_of("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", &mut p);
        assert_eq!(
            DeviceRequest::decode(inst, &p),
            Ok(DeviceRequest::Write { address: 116, data: &[0, 2, 0, 0] })
        );

        let (_, inst) = request_of("FF FF FD 00 01 04 00 06 01 A1 E6", &mut p);
        assert_eq!(
            DeviceRequest::decode(inst, &p),
            Ok(DeviceRequest::FactoryReset(FactoryResetMode::ExceptId))
        );

        let (_, inst) = request_of("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC", &mut p);
        assert_eq!(
            DeviceRequest::decode(inst, &p),
            Ok(DeviceRequest::Clear { option: CLEAR_MULTI_TURN.0, key: CLEAR_MULTI_TURN.1 })
        );

        let (id, inst) = request_of("FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2", &mut p);
        assert_eq!(id, 0xFE);
        assert_eq!(
            DeviceRequest::decode(inst, &p),
            Ok(DeviceRequest::FastSyncRead { address: 132, length: 4, ids: &[3, 7, 4] })
        );

        let (_, inst) =
            request_of("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87", &mut p);
        let Ok(DeviceRequest::SyncWrite { address: 116, length: 4, entries }) =
            DeviceRequest::decode(inst, &p)
        else {
            panic!()
        };
        let got: Vec<_> = entries.iter().collect();
        assert_eq!(got, vec![(1, &150u32.to_le_bytes()[..]), (2, &170u32.to_le_bytes()[..])]);
        assert_eq!(entries.for_id(2), Some(&170u32.to_le_bytes()[..]));

        let (_, inst) = request_of("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05", &mut p);
        let Ok(DeviceRequest::BulkRead { entries }) = DeviceRequest::decode(inst, &p) else { panic!() };
        let got: Vec<_> = entries.iter().collect();
        assert_eq!(
            got,
            vec![
                BulkReadEntry { id: 1, address: 144, length: 2 },
                BulkReadEntry { id: 2, address: 146, length: 1 }
            ]
        );

        let (_, inst) =
            request_of("FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68", &mut p);
        let Ok(DeviceRequest::BulkWrite { entries }) = DeviceRequest::decode(inst, &p) else { panic!() };
        let got: Vec<_> = entries.iter().collect();
        assert_eq!(
            got,
            vec![
                BulkWriteEntry { id: 1, address: 32, data: &[0xA0, 0x00] },
                BulkWriteEntry { id: 2, address: 31, data: &[0x50] }
            ]
        );
    }

    #[test]
    fn malformed_parameters_are_refused_with_their_status_code() {
        let cases: [(u8, &[u8], u8); 9] = [
            (code::READ, &[0x84, 0, 4], status::DATA_LENGTH),
            (code::PING, &[1], status::DATA_LENGTH),
            (code::WRITE, &[0x74, 0], status::DATA_LENGTH),
            (code::FACTORY_RESET, &[0x03], status::DATA_RANGE),
            (code::SYNC_READ, &[0x84, 0, 4, 0], status::DATA_LENGTH),
            (code::SYNC_READ, &[0x84, 0, 4, 0, 1, 1], status::DATA_RANGE),
            (code::SYNC_WRITE, &[0x74, 0, 4, 0, 1, 0, 0, 0], status::DATA_LENGTH),
            (code::BULK_WRITE, &[1, 0x20, 0, 2, 0, 0xA0], status::DATA_LENGTH),
            (0x07, &[], status::INSTRUCTION),
        ];
        for (inst, params, want) in cases {
            let err = DeviceRequest::decode(inst, params).unwrap_err();
            assert_eq!(err.status_error(), want, "0x{inst:02X} {params:?}: {err}");
        }
    }

    #[test]
    fn every_request_reports_its_own_code() {
        let mut out = Vec::new();
        let mut params = Vec::new();
        for (inst, p) in [
            (code::PING, vec![]),
            (code::REBOOT, vec![]),
            (code::ACTION, vec![]),
            (code::REG_WRITE, vec![104, 0, 200, 0, 0, 0]),
            (code::CONTROL_TABLE_BACKUP, vec![1, b'C', b'T', b'R', b'L']),
            (code::FAST_BULK_READ, vec![3, 132, 0, 4, 0]),
        ] {
            out.clear();
            encode_instruction(1, inst, &p, &mut out);
            let Decode::Packet(info) = decode(&out, &mut params) else { panic!() };
            assert_eq!(DeviceRequest::decode(info.instruction, &params).unwrap().instruction(), inst);
        }
    }
}
