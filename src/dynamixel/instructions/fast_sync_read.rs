//! Fast Sync Read (0x8A): like Sync Read, but the servos answer together in one
//! combined packet (see [`super::fast_reply`]), which saves a header and a return delay
//! per servo. X430/540 firmware 45+, X330 firmware 46+.

use super::fast_reply::{self, FastOutcome};
use super::sync_read::{SyncReadData, SyncReadRequest};

/// Fast Sync Read: a Sync Read answered in one combined packet.
pub type FastSyncRead<'a> = SyncReadRequest<'a, true>;

impl FastSyncRead<'_> {
    /// Decodes a combined reply (`wire` from its first header byte) into `out`,
    /// reusing `out`'s buffers: no allocation once `out` has grown to size. On a fault,
    /// `out` holds the blocks before it ([`SyncReadData::received`]).
    pub fn decode_into(&self, wire: &[u8], out: &mut SyncReadData) -> FastOutcome {
        out.reset(self.address, self.len, self.ids);
        out.fill_from(|data, errors| {
            fast_reply::walk_uniform(wire, self.ids, usize::from(self.len), data, errors)
        })
    }
}
