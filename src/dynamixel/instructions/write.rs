//! Write (0x03): bytes into one servo's control table (or every servo's, broadcast).
//!
//! Retry-safe: writing the same bytes twice leaves the table as writing them once.

use super::{parse_ack, write_body, Ack, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;

/// Write: bytes into one servo's control table, applied at once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Write<'a> {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
    /// The control-table address of the first byte.
    pub address: u16,
    /// The bytes to write.
    pub data: &'a [u8],
}

impl Instruction for Write<'_> {
    const CODE: u8 = 0x03;
    const NAME: &'static str = "Write";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::All;
    const RETRY_SAFE: bool = true;
    type Reply = Option<Ack>;

    fn packet_id(&self) -> u8 {
        self.id
    }
    fn address(&self) -> Option<u16> {
        Some(self.address)
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        write_body::validate(Self::NAME, self.id, self.data)
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        write_body::encode(self.address, self.data, out);
    }
    fn encode_params_v1(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        write_body::encode_v1(Self::NAME, self.address, self.data, out)
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        parse_ack(replies, self.id)
    }
}
