//! Reg Write (0x04): a write the servo holds until Action; sets Registered Instruction.
//!
//! Never retried: a repeat after a lost reply would re-register it, and an Action
//! between the two would apply it twice.

use super::{check_target, parse_ack, v1_address, Ack, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;
use crate::dynamixel::packet::BROADCAST_ID;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RegWrite<'a> {
    pub id: u8,
    pub address: u16,
    pub data: &'a [u8],
}

impl Instruction for RegWrite<'_> {
    const CODE: u8 = 0x04;
    const NAME: &'static str = "Reg Write";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::All;
    const RETRY_SAFE: bool = false;
    type Reply = Option<Ack>;

    fn packet_id(&self) -> u8 {
        self.id
    }
    fn address(&self) -> Option<u16> {
        Some(self.address)
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_target(self.id)?;
        if self.data.is_empty() {
            return Err(ProtocolError::Empty { instruction: Self::NAME, what: "byte" });
        }
        Ok(())
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.address.to_le_bytes());
        out.extend_from_slice(self.data);
    }
    fn encode_params_v1(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        v1_address(Self::NAME, self.address, out)?;
        out.extend_from_slice(self.data);
        Ok(())
    }
    fn reply_count(&self) -> usize {
        usize::from(self.id != BROADCAST_ID)
    }
    fn expected_reply(&self, _index: usize, _protocol: Protocol) -> (u8, usize) {
        (self.id, 0)
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        parse_ack(replies, self.id)
    }
}
