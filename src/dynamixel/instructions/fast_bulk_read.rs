//! Fast Bulk Read (0x9A): Bulk Read answered by one combined packet (see
//! [`super::fast_reply`]), blocks of each servo's own length in list order.

use super::bulk_read::BulkReadRequest;

/// Fast Bulk Read: a Bulk Read answered in one combined packet.
pub type FastBulkRead<'a> = BulkReadRequest<'a, true>;
