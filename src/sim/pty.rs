//! (pty server: below)
