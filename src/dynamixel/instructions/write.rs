//! Write (0x03): bytes into one servo's control table (or every servo's, broadcast).
//!
//! Retry-safe: writing the same bytes twice leaves the table as writing them once.

use super::Acknowledged;

/// Write: bytes into one servo's control table, applied at once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Write<'a> {
    /// The servo ID, or 254 to broadcast.
    pub id: u8,
    /// The control-table address of the first byte.
    pub address: u16,
    /// The bytes to write.
    pub data: &'a [u8],
}

impl Acknowledged for Write<'_> {
    const CODE: u8 = 0x03;
    const NAME: &'static str = "Write";
    const RETRY_SAFE: bool = true;

    fn id(&self) -> u8 {
        self.id
    }
    fn written(&self) -> Option<(u16, &[u8])> {
        Some((self.address, self.data))
    }
}
