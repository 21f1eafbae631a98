//! Control Table Backup (0x20): store the EEPROM area, gains and profile in the
//! servo's backup, or restore from it (the servo then reboots). Torque must be off,
//! else Result Fail. Never retried.

use super::{check_target, parse_ack, Ack, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BackupOperation {
    Store,
    Restore,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControlTableBackup {
    pub id: u8,
    pub operation: BackupOperation,
}

impl Instruction for ControlTableBackup {
    const CODE: u8 = 0x20;
    const NAME: &'static str = "Control Table Backup";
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
        out.push(match self.operation {
            BackupOperation::Store => 0x01,
            BackupOperation::Restore => 0x02,
        });
        out.extend_from_slice(b"CTRL");
    }
    fn parse_reply(&self, replies: &Replies, _protocol: Protocol) -> Result<Self::Reply, ProtocolError> {
        parse_ack(replies, self.id)
    }
}
