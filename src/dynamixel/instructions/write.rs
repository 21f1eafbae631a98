//! Write (0x03): bytes into one servo's control table (or every servo's, broadcast).
//!
//! Retry-safe: writing the same bytes twice leaves the table as writing them once.

acknowledged! {
    /// Write: bytes into one servo's control table, applied at once.
    write pub struct Write<'a>;
    code: 0x03, name: "Write", retry_safe: true;
}
