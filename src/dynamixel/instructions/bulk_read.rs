//! Bulk Read (0x92): a different item from each servo, one status packet each in
//! list order. Each ID may appear once. The request is Fast Bulk Read's too
//! ([`BulkReadRequest`]); only the reply differs.

use super::{
    check_ids, encode_span, expect_status, u8_field, v1_address, Instruction, Protocol, Replies, ReplyForm,
    ReplyLevel,
};
use crate::dynamixel::control_table::{Reg, RegValue};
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

impl BulkReadEntry {
    /// `reg` from servo `id`.
    pub fn of<V: RegValue>(id: u8, reg: Reg<V>) -> Self {
        BulkReadEntry { id, address: reg.address(), len: reg.len() }
    }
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

impl BulkReadReply {
    /// `reg`'s value in the bytes read, if the entry covered it.
    pub fn value<V: RegValue>(&self, reg: Reg<V>) -> Option<V> {
        reg.decode_in(&self.data, self.address)
    }
}

/// A Bulk Read request: each entry's bytes from its servo. One request and one reply
/// layout for both forms: each servo's status packet (`FAST` false, [`BulkRead`]) or one
/// combined packet (`FAST` true, [`super::FastBulkRead`], Protocol 2.0 only).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BulkReadRequest<'a, const FAST: bool> {
    /// One entry per servo, in answering order.
    pub reads: &'a [BulkReadEntry],
}

/// Bulk Read: a different item from each servo, one status packet each.
pub type BulkRead<'a> = BulkReadRequest<'a, false>;

impl<const FAST: bool> Instruction for BulkReadRequest<'_, FAST> {
    const CODE: u8 = if FAST { 0x9A } else { 0x92 };
    const NAME: &'static str = if FAST { "Fast Bulk Read" } else { "Bulk Read" };
    const ANSWERED_AT: ReplyLevel = ReplyLevel::Read;
    const RETRY_SAFE: bool = true;
    const FORM: ReplyForm = if FAST { ReplyForm::Combined } else { ReplyForm::Statuses };
    type Reply = Vec<BulkReadReply>;

    fn packet_id(&self) -> u8 {
        BROADCAST_ID
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_ids(Self::NAME, self.reads.iter().map(|r| r.id))?;
        if self.reads.iter().any(|r| r.len == 0) {
            return Err(ProtocolError::Empty { instruction: Self::NAME, what: "byte per servo" });
        }
        Ok(())
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        for r in self.reads {
            out.push(r.id);
            encode_span(r.address, r.len, out);
        }
    }
    /// Protocol 1.0 (Bulk Read only): `00`, then per servo its length, ID and address,
    /// one byte each.
    fn encode_params_v1(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        if FAST {
            return Err(ProtocolError::Unsupported { instruction: Self::NAME, protocol: 1 });
        }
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
        if replies.len() != self.reads.len() {
            return Err(ProtocolError::ReplyCount { expected: self.reads.len(), actual: replies.len() });
        }
        self.reads
            .iter()
            .enumerate()
            .map(|(index, r)| {
                let s = expect_status(replies, index, r.id, usize::from(r.len))?;
                Ok(BulkReadReply { id: r.id, address: r.address, alert: s.alert, data: s.data.to_vec() })
            })
            .collect()
    }
}
