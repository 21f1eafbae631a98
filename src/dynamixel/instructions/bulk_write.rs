//! Bulk Write (0x93): a different item and value for each servo in one broadcast
//! packet; no servo answers. Each ID may appear once.

use super::{check_ids, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;

/// What to write to one servo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkWriteEntry<'a> {
    /// The servo ID.
    pub id: u8,
    /// The control-table address of the first byte.
    pub address: u16,
    /// The bytes to write.
    pub data: &'a [u8],
}

/// Bulk Write: a different item to each servo, in one broadcast packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkWrite<'a> {
    /// One entry per servo.
    pub writes: &'a [BulkWriteEntry<'a>],
}

impl Instruction for BulkWrite<'_> {
    const CODE: u8 = 0x93;
    const NAME: &'static str = "Bulk Write";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::All;
    const RETRY_SAFE: bool = false;
    type Reply = ();

    fn packet_id(&self) -> u8 {
        BROADCAST_ID
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_ids(Self::NAME, self.writes.iter().map(|w| w.id))?;
        for w in self.writes {
            if w.data.is_empty() {
                return Err(ProtocolError::Empty { instruction: Self::NAME, what: "data byte per servo" });
            }
            if w.data.len() > usize::from(u16::MAX) {
                let value = w.data.len();
                return Err(ProtocolError::TooLarge {
                    instruction: Self::NAME,
                    what: "data length",
                    value,
                    bits: 16,
                });
            }
        }
        Ok(())
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        for w in self.writes {
            out.push(w.id);
            out.extend_from_slice(&w.address.to_le_bytes());
            out.extend_from_slice(&(w.data.len() as u16).to_le_bytes());
            out.extend_from_slice(w.data);
        }
    }
    fn reply_count(&self) -> usize {
        0
    }
    fn expected_reply(&self, _index: usize, _protocol: Protocol) -> (u8, usize) {
        (BROADCAST_ID, 0)
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<(), ProtocolError> {
        match replies.len() {
            0 => Ok(()),
            n => Err(ProtocolError::ReplyCount { expected: 0, actual: n }),
        }
    }
}
