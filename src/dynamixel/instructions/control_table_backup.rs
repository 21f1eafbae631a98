//! Control Table Backup (0x20): store the EEPROM area, gains and profile in the
//! servo's backup, or restore from it (the servo then reboots). Torque must be off,
//! else Result Fail. Never retried.

use super::Acknowledged;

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
