//! Reg Write (0x04): a write the servo holds until Action; sets Registered Instruction.
//!
//! Never retried: a repeat after a lost reply would re-register it, and an Action
//! between the two would apply it twice.

use super::Acknowledged;

/// Reg Write: a write one servo holds until Action.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RegWrite<'a> {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
    /// The control-table address of the first byte.
    pub address: u16,
    /// The bytes to write.
    pub data: &'a [u8],
}

impl Acknowledged for RegWrite<'_> {
    const CODE: u8 = 0x04;
    const NAME: &'static str = "Reg Write";
    const RETRY_SAFE: bool = false;

    fn id(&self) -> u8 {
        self.id
    }
    fn written(&self) -> Option<(u16, &[u8])> {
        Some((self.address, self.data))
    }
}
