//! The instructions, one file each: a typed request that encodes its parameters and
//! the typed reply it parses from the status packet(s) the servos send back.
//!
//! Requests are sans-I/O: [`Instruction::encode_params`] appends to a caller's buffer
//! and [`Instruction::parse_reply`] reads status packets the driver has already
//! checked for CRC, ID and error byte. The driver ([`super::client::Client::run`]) is
//! the one place that sends them and attaches context to errors.

/// Declares a one-servo instruction answered by a bare acknowledgement, the one way
/// such an instruction is written: the struct (its first field the target `id`, then its
/// own fields) and its [`Acknowledged`] impl from the code, the name, whether it may be
/// retried, and whatever it says beyond the defaults (parameters, checks). The write
/// family (`write pub struct ...<'a>;`) has its address and bytes as parameters.
macro_rules! acknowledged {
    (
        $(#[$attr:meta])*
        write pub struct $name:ident<$lt:lifetime>;
        code: $code:expr, name: $text:expr, retry_safe: $retry:expr;
    ) => {
        acknowledged! {
            $(#[$attr])*
            pub struct $name<$lt> {
                /// The control-table address of the first byte.
                pub address: u16,
                /// The bytes to write.
                pub data: &$lt [u8],
            }
            code: $code, name: $text, retry_safe: $retry;

            fn written(&self) -> Option<(u16, &[u8])> {
                Some((self.address, self.data))
            }
        }
    };
    (
        $(#[$attr:meta])*
        pub struct $name:ident $(<$lt:lifetime>)? { $($fields:tt)* }
        code: $code:expr, name: $text:expr, retry_safe: $retry:expr;
        $($body:tt)*
    ) => {
        $(#[$attr])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub struct $name $(<$lt>)? {
            /// The servo ID, or 254 to broadcast.
            pub id: u8,
            $($fields)*
        }

        impl $(<$lt>)? $crate::dynamixel::instructions::Acknowledged for $name $(<$lt>)? {
            const CODE: u8 = $code;
            const NAME: &'static str = $text;
            const RETRY_SAFE: bool = $retry;

            fn id(&self) -> u8 {
                self.id
            }
            $($body)*
        }
    };
}

pub mod action;
pub mod bulk_read;
pub mod bulk_write;
pub mod clear;
pub mod control_table_backup;
pub mod factory_reset;
pub mod fast_bulk_read;
pub mod fast_reply;
pub mod fast_sync_read;
pub mod ping;
pub mod read;
pub mod reboot;
pub mod reg_write;
pub mod sync_read;
pub mod sync_write;
pub mod write;

pub use action::Action;
pub use bulk_read::{BulkRead, BulkReadEntry, BulkReadReply, BulkReadRequest};
pub use bulk_write::{BulkWrite, BulkWriteEntry};
pub use clear::{Clear, ClearKind};
pub use control_table_backup::{BackupOperation, ControlTableBackup};
pub use factory_reset::{FactoryReset, ResetMode};
pub use fast_bulk_read::FastBulkRead;
pub use fast_reply::{FastFault, FastOutcome};
pub use fast_sync_read::FastSyncRead;
pub use ping::{Ping, PingReply};
pub use read::Read;
pub use reboot::Reboot;
pub use reg_write::RegWrite;
pub use sync_read::{SyncRead, SyncReadData, SyncReadRequest};
pub use sync_write::{SlotData, SyncWrite};
pub use write::Write;

use super::crc;
use super::error::ProtocolError;
use super::packet::{BROADCAST_ID, HEADER, MAX_ID};

/// Protocol version spoken on the bus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Protocol {
    /// Protocol 1.0: `FF FF` header, 8-bit checksum, 8-bit addresses.
    V1,
    /// Protocol 2.0: `FF FF FD 00` header, CRC-16, byte stuffing, 16-bit addresses.
    #[default]
    V2,
}

impl Protocol {
    /// 1 or 2.
    pub fn number(self) -> u8 {
        match self {
            Protocol::V1 => 1,
            Protocol::V2 => 2,
        }
    }
    /// The version with this number.
    pub fn from_number(number: u8) -> Option<Protocol> {
        match number {
            1 => Some(Protocol::V1),
            2 => Some(Protocol::V2),
            _ => None,
        }
    }
}

/// The lowest Status Return Level at which servos answer an instruction (the control
/// table's own type).
pub use super::control_table::StatusReturnLevel as ReplyLevel;

/// How the servos answer: one status packet each, or one combined packet (Fast reads).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReplyForm {
    /// One status packet per servo.
    Statuses,
    /// One combined status packet for all servos (Fast Sync/Bulk Read).
    Combined,
}

/// One wire instruction: its code, its parameters, and the reply it expects.
pub trait Instruction {
    /// The instruction byte.
    const CODE: u8;
    /// The instruction's name in messages.
    const NAME: &'static str;
    /// The Status Return Level from which servos answer it.
    const ANSWERED_AT: ReplyLevel;
    /// Whether sending it twice has the effect of sending it once, so a lost reply may
    /// be retried.
    const RETRY_SAFE: bool;
    /// One status packet per servo, or one combined packet.
    const FORM: ReplyForm = ReplyForm::Statuses;
    /// What a successful exchange returns.
    type Reply;

    /// The packet ID: the target servo, or [`BROADCAST_ID`].
    fn packet_id(&self) -> u8;
    /// The control-table address concerned, for messages.
    fn address(&self) -> Option<u16> {
        None
    }
    /// Refuses requests that cannot be sent as they are (IDs, lengths, duplicates).
    fn validate(&self) -> Result<(), ProtocolError> {
        check_target(self.packet_id())
    }
    /// Appends the Protocol 2.0 parameters.
    fn encode_params(&self, out: &mut Vec<u8>);
    /// Appends the Protocol 1.0 parameters, if the instruction exists there.
    fn encode_params_v1(&self, _out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        Err(ProtocolError::Unsupported { instruction: Self::NAME, protocol: 1 })
    }
    /// How many servos answer when their Status Return Level allows it. By default the
    /// addressed servo, with none on broadcast (the acknowledged one-servo instructions).
    fn reply_count(&self) -> usize {
        usize::from(self.packet_id() != BROADCAST_ID)
    }
    /// Who sends the `index`-th reply and how many data bytes it carries. By default the
    /// addressed servo, with no data.
    fn expected_reply(&self, _index: usize, _protocol: Protocol) -> (u8, usize) {
        (self.packet_id(), 0)
    }
    /// The typed reply from the checked status packets, in the order they came.
    fn parse_reply(&self, replies: &Replies, protocol: Protocol) -> Result<Self::Reply, ProtocolError>;
}

/// A one-servo instruction answered by a bare acknowledgement (Write, Reg Write, Action,
/// Reboot, Clear, Factory Reset, Control Table Backup). Its [`Instruction`] follows from
/// what is said here: the target is checked, the reply is `parse_ack`'s, and a write's
/// parameters are its address and bytes.
pub trait Acknowledged {
    /// The instruction byte.
    const CODE: u8;
    /// The instruction's name in messages.
    const NAME: &'static str;
    /// See [`Instruction::RETRY_SAFE`].
    const RETRY_SAFE: bool;
    /// The target servo, or [`BROADCAST_ID`].
    fn id(&self) -> u8;
    /// The write family: the address and the bytes written (never empty).
    fn written(&self) -> Option<(u16, &[u8])> {
        None
    }
    /// Checks beyond the target ID and a write's bytes.
    fn check(&self) -> Result<(), ProtocolError> {
        Ok(())
    }
    /// The Protocol 2.0 parameters of an instruction that is not a write.
    fn params(&self, _out: &mut Vec<u8>) {}
    /// The Protocol 1.0 parameters of an instruction that is not a write, if it exists there.
    fn params_v1(&self, _out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        Err(ProtocolError::Unsupported { instruction: Self::NAME, protocol: 1 })
    }
}

impl<A: Acknowledged> Instruction for A {
    const CODE: u8 = <A as Acknowledged>::CODE;
    const NAME: &'static str = <A as Acknowledged>::NAME;
    const ANSWERED_AT: ReplyLevel = ReplyLevel::All;
    const RETRY_SAFE: bool = <A as Acknowledged>::RETRY_SAFE;
    type Reply = Option<Ack>;

    fn packet_id(&self) -> u8 {
        self.id()
    }
    fn address(&self) -> Option<u16> {
        self.written().map(|(address, _)| address)
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_target(self.id())?;
        if self.written().is_some_and(|(_, data)| data.is_empty()) {
            return Err(ProtocolError::Empty { instruction: Self::NAME, what: "byte" });
        }
        self.check()
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        match self.written() {
            Some((address, data)) => {
                out.extend_from_slice(&address.to_le_bytes());
                out.extend_from_slice(data);
            }
            None => self.params(out),
        }
    }
    fn encode_params_v1(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        match self.written() {
            Some((address, data)) => {
                v1_address(Self::NAME, address, out)?;
                out.extend_from_slice(data);
                Ok(())
            }
            None => self.params_v1(out),
        }
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        parse_ack(replies, self.id())
    }
}

/// Appends a whole Protocol 2.0 instruction packet for `request` to `out`: parameters
/// written in place, stuffed in place (no scratch buffer), then LEN and CRC.
pub fn encode_packet<I: Instruction>(request: &I, out: &mut Vec<u8>) {
    let start = out.len();
    out.extend_from_slice(&HEADER);
    out.push(request.packet_id());
    out.extend_from_slice(&[0, 0]);
    let body_start = out.len();
    out.push(I::CODE);
    request.encode_params(out);
    stuff_in_place(out, body_start);
    let len = out.len() - body_start + 2;
    out[start + 5..start + 7].copy_from_slice(&(len as u16).to_le_bytes());
    let crc = crc::checksum(&out[start..]);
    out.extend_from_slice(&crc.to_le_bytes());
}

/// Whether `body` contains `FF FF FD`. The pattern needs an `FD`, which goals and
/// positions rarely contain: scan 8 bytes at a time for one, and look closer only then.
fn needs_stuffing(body: &[u8]) -> bool {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGHS: u64 = 0x8080_8080_8080_8080;
    let has_fd = |chunk: &[u8]| {
        let mut word = [0u8; 8];
        word[..chunk.len()].copy_from_slice(chunk);
        let x = u64::from_le_bytes(word) ^ (0xFD * ONES);
        // A zero byte in x (an FD in the chunk) sets its high bit here; padding bytes are 0 ^ FD, never zero.
        (x.wrapping_sub(ONES) & !x & HIGHS) != 0
    };
    let mut start = 0;
    while start < body.len() {
        let end = (start + 8).min(body.len());
        if has_fd(&body[start..end]) {
            let from = start.saturating_sub(2);
            if body[from..end].windows(3).any(|w| w == [0xFF, 0xFF, 0xFD]) {
                return true;
            }
        }
        start = end;
    }
    false
}

/// Stuffs `out[from..]` in place: an `FD` after every `FF FF FD` of the original bytes.
fn stuff_in_place(out: &mut Vec<u8>, from: usize) {
    if !needs_stuffing(&out[from..]) {
        return;
    }
    let mut window = 0u32;
    let mut i = from;
    while i < out.len() {
        window = ((window << 8) | u32::from(out[i])) & 0x00FF_FFFF;
        if window == 0x00FF_FFFD {
            out.insert(i + 1, 0xFD);
            i += 1;
            window = 0;
        }
        i += 1;
    }
}

/// Appends a whole Protocol 1.0 instruction packet for `request` to `out`.
pub fn encode_packet_v1<I: Instruction>(request: &I, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    let mut params = Vec::new();
    request.encode_params_v1(&mut params)?;
    super::protocol1::encode_instruction(request.packet_id(), I::CODE, &params, out)
}

/// A servo ID or broadcast.
pub fn check_target(id: u8) -> Result<(), ProtocolError> {
    if id <= MAX_ID || id == BROADCAST_ID {
        Ok(())
    } else {
        Err(ProtocolError::IdOutOfRange { id })
    }
}

/// A single servo's ID (not broadcast).
pub fn check_id(id: u8) -> Result<(), ProtocolError> {
    if id <= MAX_ID {
        Ok(())
    } else {
        Err(ProtocolError::IdOutOfRange { id })
    }
}

/// Every ID valid and listed once.
pub fn check_ids(instruction: &'static str, ids: impl Iterator<Item = u8>) -> Result<(), ProtocolError> {
    let mut seen = [0u64; 4];
    let mut any = false;
    for id in ids {
        check_id(id)?;
        let (word, bit) = (usize::from(id) / 64, id % 64);
        if seen[word] & (1 << bit) != 0 {
            return Err(ProtocolError::DuplicateId { instruction, id });
        }
        seen[word] |= 1 << bit;
        any = true;
    }
    if any {
        Ok(())
    } else {
        Err(ProtocolError::Empty { instruction, what: "servo ID" })
    }
}

/// A read's length: at least one byte.
pub(crate) fn check_read_len(instruction: &'static str, len: u16) -> Result<(), ProtocolError> {
    if len == 0 {
        return Err(ProtocolError::Empty { instruction, what: "byte" });
    }
    Ok(())
}

/// A read's address and length as Protocol 2.0 parameters.
pub(crate) fn encode_span(address: u16, len: u16, out: &mut Vec<u8>) {
    out.extend_from_slice(&address.to_le_bytes());
    out.extend_from_slice(&len.to_le_bytes());
}

pub(crate) fn u8_field(
    instruction: &'static str,
    what: &'static str,
    value: usize,
) -> Result<u8, ProtocolError> {
    u8::try_from(value).map_err(|_| ProtocolError::TooLarge { instruction, what, value, bits: 8 })
}

/// A reply carrying a value, with the servo's alert flag (a latched hardware error:
/// read Hardware Error Status; the instruction still ran).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Response<T> {
    /// The servo ID that answered.
    pub id: u8,
    /// A hardware error is latched (read Hardware Error Status).
    pub alert: bool,
    /// The value read.
    pub value: T,
}

/// The empty status packet that acknowledges a write-like instruction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ack {
    /// The servo ID that answered.
    pub id: u8,
    /// A hardware error is latched (read Hardware Error Status).
    pub alert: bool,
}

/// One checked status packet: who sent it, its alert flag, its data.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Status<'a> {
    /// The servo ID that sent it.
    pub id: u8,
    /// A hardware error is latched (read Hardware Error Status).
    pub alert: bool,
    /// The packet's data (its parameters after the error byte).
    pub data: &'a [u8],
}

#[derive(Clone, Copy, Debug)]
struct Entry {
    id: u8,
    alert: bool,
    start: usize,
    end: usize,
}

/// The status packets of one exchange, kept in one reusable buffer.
#[derive(Clone, Debug, Default)]
pub struct Replies {
    data: Vec<u8>,
    entries: Vec<Entry>,
}

impl Replies {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }
    /// Forgets every packet, keeping the buffer.
    pub fn clear(&mut self) {
        self.data.clear();
        self.entries.clear();
    }
    /// Adds one servo's status packet.
    pub fn push(&mut self, id: u8, alert: bool, data: &[u8]) {
        let start = self.data.len();
        self.data.extend_from_slice(data);
        self.entries.push(Entry { id, alert, start, end: self.data.len() });
    }
    /// The number of packets.
    pub fn len(&self) -> usize {
        self.entries.len()
    }
    /// Whether there is no packet.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
    /// The `index`-th packet, in arrival order.
    pub fn get(&self, index: usize) -> Option<Status<'_>> {
        self.entries.get(index).map(|e| Status { id: e.id, alert: e.alert, data: &self.data[e.start..e.end] })
    }
    /// Every packet, in arrival order.
    pub fn iter(&self) -> impl Iterator<Item = Status<'_>> {
        (0..self.len()).filter_map(|i| self.get(i))
    }
}

/// The `index`-th reply, checked against who should have sent it and its length.
pub(crate) fn expect_status<'a>(
    replies: &'a Replies,
    index: usize,
    id: u8,
    len: usize,
) -> Result<Status<'a>, ProtocolError> {
    let status =
        replies.get(index).ok_or(ProtocolError::ReplyCount { expected: index + 1, actual: replies.len() })?;
    if status.id != id {
        return Err(ProtocolError::UnexpectedId { index, expected: id, actual: status.id });
    }
    if status.data.len() != len {
        return Err(ProtocolError::DataLength { id, expected: len, actual: status.data.len() });
    }
    Ok(status)
}

/// Parses the optional empty acknowledgement of a write-like instruction.
/// The reply of a broadcast no servo answers (Sync Write, Bulk Write): none.
pub(crate) fn parse_unanswered(replies: &Replies) -> Result<(), ProtocolError> {
    match replies.len() {
        0 => Ok(()),
        n => Err(ProtocolError::ReplyCount { expected: 0, actual: n }),
    }
}

pub(crate) fn parse_ack(replies: &Replies, id: u8) -> Result<Option<Ack>, ProtocolError> {
    match replies.len() {
        0 => Ok(None),
        1 => {
            let s = expect_status(replies, 0, id, 0)?;
            Ok(Some(Ack { id: s.id, alert: s.alert }))
        }
        n => Err(ProtocolError::ReplyCount { expected: 1, actual: n }),
    }
}

/// Writes the Protocol 1.0 form of an address and data length, refusing what does not
/// fit in a byte.
pub(crate) fn v1_address(
    instruction: &'static str,
    address: u16,
    out: &mut Vec<u8>,
) -> Result<(), ProtocolError> {
    out.push(u8_field(instruction, "address", usize::from(address))?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamixel::packet;

    #[test]
    fn in_place_stuffing_matches_the_framing_encoder() {
        let data = [0x74, 0x00, 0xFF, 0xFF, 0xFD, 0xFF];
        let mut expected = Vec::new();
        packet::encode_instruction(1, <Write as Instruction>::CODE, &data, &mut expected);
        let mut out = Vec::new();
        encode_packet(&Write { id: 1, address: 0x74, data: &data[2..] }, &mut out);
        assert_eq!(out, expected);
    }

    #[test]
    fn duplicate_and_invalid_ids_are_refused() {
        assert_eq!(
            check_ids("Sync Read", [1, 2, 1].into_iter()),
            Err(ProtocolError::DuplicateId { instruction: "Sync Read", id: 1 })
        );
        assert_eq!(
            check_ids("Sync Read", [1, 253].into_iter()),
            Err(ProtocolError::IdOutOfRange { id: 253 })
        );
        assert!(matches!(check_ids("Sync Read", [].into_iter()), Err(ProtocolError::Empty { .. })));
        assert_eq!(check_ids("Sync Read", [0, 252, 64, 63].into_iter()), Ok(()));
    }
}
