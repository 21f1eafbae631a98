//! Fast Bulk Read (0x9A): Bulk Read answered by one combined packet (see
//! [`super::fast_reply`]), blocks of each servo's own length in list order.

use super::bulk_read::{
    encode_bulk_read_params, parse_bulk_reply, validate_bulk_read, BulkReadEntry, BulkReadReply,
};
use super::{Instruction, Protocol, Replies, ReplyForm, ReplyLevel};
use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;

/// Fast Bulk Read: a Bulk Read answered in one combined packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastBulkRead<'a> {
    /// One entry per servo, in answering order.
    pub reads: &'a [BulkReadEntry],
}

impl Instruction for FastBulkRead<'_> {
    const CODE: u8 = 0x9A;
    const NAME: &'static str = "Fast Bulk Read";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::Read;
    const RETRY_SAFE: bool = true;
    const FORM: ReplyForm = ReplyForm::Combined;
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
