//! Reg Write (0x04): a write the servo holds until Action; sets Registered Instruction.
//!
//! Never retried: a repeat after a lost reply would re-register it, and an Action
//! between the two would apply it twice.

use super::Acknowledged;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RegWrite<'a> {
    pub id: u8,
    pub address: u16,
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
