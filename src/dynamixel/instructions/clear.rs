//! Clear (0x10): reset the multi-turn revolution count (Present Position comes back
//! within one turn; only while stopped, else Result Fail), or clear errors on devices
//! that support it. Never retried: a spool that moved between the two would lose turns.

use super::{check_target, parse_ack, Ack, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;

/// What to clear.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ClearKind {
    /// `01 'DXL"'`: the multi-turn revolution count.
    MultiTurn,
    /// `02 'ERCL'`: latched errors, on devices that support it.
    Errors,
}

impl ClearKind {
    /// The five parameter bytes.
    pub fn params(self) -> [u8; 5] {
        match self {
            ClearKind::MultiTurn => [0x01, 0x44, 0x58, 0x4C, 0x22],
            ClearKind::Errors => [0x02, 0x45, 0x52, 0x43, 0x4C],
        }
    }
}

/// Clear: the multi-turn count or latched errors of one servo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Clear {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
    /// What to clear.
    pub kind: ClearKind,
}

impl Instruction for Clear {
    const CODE: u8 = 0x10;
    const NAME: &'static str = "Clear";
    const ANSWERED_AT: ReplyLevel = ReplyLevel::All;
    const RETRY_SAFE: bool = false;
    type Reply = Option<Ack>;

    fn packet_id(&self) -> u8 {
        self.id
    }
    fn validate(&self) -> Result<(), ProtocolError> {
        check_target(self.id)
    }
    fn encode_params(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.kind.params());
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        parse_ack(replies, self.id)
    }
}
