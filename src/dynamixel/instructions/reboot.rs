//! Reboot (0x08): restart the servo; RAM returns to its defaults (torque off) and a
//! latched hardware error clears. Allow about 0.3 s before talking to it again. Never
//! retried: a repeat could land while the servo is booting.

use super::Acknowledged;

/// Reboot: restart one servo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reboot {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
}

impl Acknowledged for Reboot {
    const CODE: u8 = 0x08;
    const NAME: &'static str = "Reboot";
    const RETRY_SAFE: bool = false;

    fn id(&self) -> u8 {
        self.id
    }
}
