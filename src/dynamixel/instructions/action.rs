//! Action (0x05): apply the writes registered by Reg Write; usually broadcast so many
//! servos start together. Never retried: a second Action after a lost reply finds no
//! registered write (Instruction Error) or applies a newer one.

use super::{check_target, parse_ack, Ack, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;

/// Action: apply the writes held by Reg Write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Action {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
}

impl Instruction for Action {
    const CODE: u8 = 0x05;
    const NAME: &'static str = "Action";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::All;
    const RETRY_SAFE: bool = false;
    type Reply = Option<Ack>;

    fn packet_id(&self) -> u8 {
        self.id
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_target(self.id)
    }
    fn encode_params(&self, _out: &mut Vec<u8>) {}
    fn encode_params_v1(&self, _out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        Ok(())
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        parse_ack(replies, self.id)
    }
}
