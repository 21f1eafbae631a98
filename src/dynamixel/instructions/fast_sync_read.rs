//! Fast Sync Read (0x8A): like Sync Read, but the servos answer together in one
//! combined packet (see [`super::fast_reply`]), which saves a header and a return delay
//! per servo. X430/540 firmware 45+, X330 firmware 46+.

use super::fast_reply::{self, FastOutcome};
use super::sync_read::{encode_sync_read_params, parse_sync_reply, validate_sync_read, SyncReadData};
use super::{Instruction, Protocol, Replies, ReplyForm, ReplyLevel};
use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;

/// Fast Sync Read: a Sync Read answered in one combined packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastSyncRead<'a> {
    /// The control-table address of the first byte.
    pub address: u16,
    /// The number of bytes per servo.
    pub len: u16,
    /// The servos asked, in answering order.
    pub ids: &'a [u8],
}

impl FastSyncRead<'_> {
    /// Decodes a combined reply (`wire` from its first header byte) into `out`,
    /// reusing `out`'s buffers: no allocation once `out` has grown to size. On a fault,
    /// `out` holds the blocks before it ([`SyncReadData::received`]).
    pub fn decode_into(&self, wire: &[u8], out: &mut SyncReadData) -> FastOutcome {
        out.reset(self.address, self.len, self.ids);
        out.fill_from(|data, errors| {
            fast_reply::walk_uniform(wire, self.ids, usize::from(self.len), data, errors)
        })
    }
}

impl Instruction for FastSyncRead<'_> {
    const CODE: u8 = 0x8A;
    const NAME: &'static str = "Fast Sync Read";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::Read;
    const RETRY_SAFE: bool = true;
    const FORM: ReplyForm = ReplyForm::Combined;
    type Reply = SyncReadData;

    fn packet_id(&self) -> u8 {
        BROADCAST_ID
    }
    fn address(&self) -> Option<u16> {
        Some(self.address)
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        validate_sync_read(Self::NAME, self.len, self.ids)
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        encode_sync_read_params(self.address, self.len, self.ids, out);
    }
    fn reply_count(&self) -> usize {
        self.ids.len()
    }
    fn expected_reply(&self, index: usize, _protocol: Protocol) -> (u8, usize) {
        (self.ids[index], usize::from(self.len))
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<SyncReadData, ProtocolError> {
        let mut out = SyncReadData::new();
        parse_sync_reply(self.address, self.len, self.ids, replies, &mut out)?;
        Ok(out)
    }
}
