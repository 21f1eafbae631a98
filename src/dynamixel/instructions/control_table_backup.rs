//! Control Table Backup (0x20): store the EEPROM area, gains and profile in the
//! servo's backup, or restore from it (the servo then reboots). Torque must be off,
//! else Result Fail. Never retried.

use super::Acknowledged;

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

impl Acknowledged for ControlTableBackup {
    const CODE: u8 = 0x20;
    const NAME: &'static str = "Control Table Backup";
    const RETRY_SAFE: bool = false;

    fn id(&self) -> u8 {
        self.id
    }
    fn params(&self, out: &mut Vec<u8>) {
        out.push(match self.operation {
            BackupOperation::Store => 0x01,
            BackupOperation::Restore => 0x02,
        });
        out.extend_from_slice(b"CTRL");
    }
}
