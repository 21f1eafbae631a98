//! Control Table Backup (0x20): store the EEPROM area, gains and profile in the
//! servo's backup, or restore from it (the servo then reboots). Torque must be off,
//! else Result Fail. Never retried.

/// What Control Table Backup does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BackupOperation {
    /// Store the control table in the backup (option 0x01).
    Store,
    /// Restore the control table from the backup (option 0x02); the servo reboots.
    Restore,
}

acknowledged! {
    /// Control Table Backup: store or restore one servo's control table.
    pub struct ControlTableBackup {
        /// Store or restore.
        pub operation: BackupOperation,
    }
    code: 0x20, name: "Control Table Backup", retry_safe: false;

    fn params(&self, out: &mut Vec<u8>) {
        out.push(match self.operation {
            BackupOperation::Store => 0x01,
            BackupOperation::Restore => 0x02,
        });
        out.extend_from_slice(b"CTRL");
    }
}
