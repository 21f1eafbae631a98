//! Control Table Backup (0x20): store the EEPROM area, gains and profile in the
//! servo's backup, or restore from it (the servo then reboots). Torque must be off,
//! else Result Fail. Never retried.

use super::{check_target, parse_ack, Ack, Instruction, Protocol, Replies, ReplyLevel};
use crate::dynamixel::error::ProtocolError;

/// What Control Table Backup does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BackupOperation {
    /// Store the control table in the backup (option 0x01).
    Store,
    /// Restore the control table from the backup (option 0x02); the servo reboots.
    Restore,
}

/// Control Table Backup: store or restore one servo's control table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControlTableBackup {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
    /// Store or restore.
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
