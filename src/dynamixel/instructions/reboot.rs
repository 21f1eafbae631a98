//! Reboot (0x08): restart the servo; RAM returns to its defaults (torque off) and a
//! latched hardware error clears. Allow about 0.3 s before talking to it again. Never
//! retried: a repeat could land while the servo is booting.

use super::{check_target, parse_ack, Ack, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;

/// Reboot: restart one servo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reboot {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
}

impl Instruction for Reboot {
    const CODE: u8 = 0x08;
    const NAME: &'static str = "Reboot";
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
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        parse_ack(replies, self.id)
    }
}
