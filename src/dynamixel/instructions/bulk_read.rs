//! Bulk Read (0x92): a different item from each servo, one status packet each in
//! list order. Each ID may appear once.

use super::{check_ids, expect_status, u8_field, v1_address, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;

/// What to read from one servo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkReadEntry {
    /// The servo ID.
    pub id: u8,
    /// The control-table address of the first byte.
    pub address: u16,
    /// The number of bytes.
    pub len: u16,
}

/// What one servo answered.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BulkReadReply {
    /// The servo ID.
    pub id: u8,
    /// The control-table address read.
    pub address: u16,
    /// A hardware error is latched (read Hardware Error Status).
    pub alert: bool,
    /// The bytes read.
    pub data: Vec<u8>,
}

/// Bulk Read: a different item from each servo, one status packet each.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkRead<'a> {
    /// One entry per servo, in answering order.
    pub reads: &'a [BulkReadEntry],
}

pub(crate) fn validate_bulk_read(name: &'static str, reads: &[BulkReadEntry]) -> Result<(), ProtocolError> {
    check_ids(name, reads.iter().map(|r| r.id))?;
    if reads.iter().any(|r| r.len == 0) {
        return Err(ProtocolError::Empty { instruction: name, what: "byte per servo" });
    }
    Ok(())
}

pub(crate) fn encode_bulk_read_params(reads: &[BulkReadEntry], out: &mut Vec<u8>) {
    for r in reads {
        out.push(r.id);
        out.extend_from_slice(&r.address.to_le_bytes());
        out.extend_from_slice(&r.len.to_le_bytes());
    }
}

pub(crate) fn parse_bulk_reply(
    reads: &[BulkReadEntry],
    replies: &Replies,
) -> Result<Vec<BulkReadReply>, ProtocolError> {
    if replies.len() != reads.len() {
        return Err(ProtocolError::ReplyCount { expected: reads.len(), actual: replies.len() });
    }
    reads
        .iter()
        .enumerate()
        .map(|(index, r)| {
            let s = expect_status(replies, index, r.id, usize::from(r.len))?;
            Ok(BulkReadReply { id: r.id, address: r.address, alert: s.alert, data: s.data.to_vec() })
        })
        .collect()
}

impl Instruction for BulkRead<'_> {
    const CODE: u8 = 0x92;
    const NAME: &'static str = "Bulk Read";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::Read;
    const RETRY_SAFE: bool = true;
    type Reply = Vec<BulkReadReply>;

    fn packet_id(&self) -> u8 {
        BROADCAST_ID
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        validate_bulk_read(Self::NAME, self.reads)
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        encode_bulk_read_params(self.reads, out);
    }
    /// Protocol 1.0: `00`, then per servo its length, ID and address, one byte each.
    fn encode_params_v1(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        out.push(0x00);
        for r in self.reads {
            out.push(u8_field(Self::NAME, "length", usize::from(r.len))?);
            out.push(r.id);
            v1_address(Self::NAME, r.address, out)?;
        }
        Ok(())
    }
    fn reply_count(&self) -> usize {
        self.reads.len()
    }
    fn expected_reply(&self, index: usize, _protocol: Protocol) -> (u8, usize) {
        (self.reads[index].id, usize::from(self.reads[index].len))
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        parse_bulk_reply(self.reads, replies)
    }
}
