//! The transport layer: moving bytes to and from a half-duplex Dynamixel bus.
//!
//! [`Transport`] is deliberately small and carries its own notion of time, so that the
//! in-process simulator can run on a virtual clock and tests never sleep on the wall
//! clock. The serial implementation over the `serialport` crate lives in [`serial`]; [`shared`] lends one transport to two threads.

pub mod serial;
pub mod shared;

use std::fmt;
use std::ops::{Add, Sub};
use std::time::Duration;

/// A point in time on a transport's own clock (the wall clock for a serial port, a
/// virtual clock for the simulator), counted from that clock's epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Instant(pub Duration);

impl Instant {
    /// Time elapsed since `earlier`, zero if `earlier` is later.
    pub fn saturating_since(self, earlier: Instant) -> Duration {
        self.0.saturating_sub(earlier.0)
    }
}

impl Add<Duration> for Instant {
    type Output = Instant;
    fn add(self, rhs: Duration) -> Instant {
        Instant(self.0 + rhs)
    }
}

impl Sub<Instant> for Instant {
    type Output = Duration;
    fn sub(self, rhs: Instant) -> Duration {
        self.saturating_since(rhs)
    }
}

impl fmt::Display for Instant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:.6} s", self.0.as_secs_f64())
    }
}

/// Errors of the transport layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TransportError {
    /// The port could not be opened; `available` lists the ports that do exist.
    #[error("serial port {port} does not exist; ports found: {}", list_or_none(.available))]
    NoSuchPort {
        /// The port's name.
        port: String,
        /// The serial ports found.
        available: Vec<String>,
    },
    /// The port exists but this user may not open it.
    #[error("permission denied opening {port}: add your user to the `{group}` group (sudo usermod -aG {group} $USER, then log in again)")]
    PermissionDenied {
        /// The port's name.
        port: String,
        /// The group that may open it (e.g. `dialout`).
        group: String,
    },
    /// The baud rate is not one the port or the bus supports.
    #[error("baud rate {baud} is not supported by {port}")]
    UnsupportedBaud {
        /// The port's name.
        port: String,
        /// The rate asked, in bit/s.
        baud: u32,
    },
    /// An operating-system error on the port.
    #[error("I/O error on {port}: {source}")]
    Io {
        /// The port's name.
        port: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The port is held by another process (locked): `holders` are the processes the
    /// operating system says hold it, where it says.
    #[error("serial port {port} is in use by {}: stop it first, or use another port", holders_or_another(.holders))]
    InUse {
        /// The port's name.
        port: String,
        /// The processes holding it, as far as known.
        holders: Vec<PortHolder>,
    },
    /// The port went away while open: the other end closed (the simulator stopped, a
    /// bridge ended) or the adapter was unplugged.
    #[error("{port} is gone: the other end closed (the simulator stopped?) or the adapter was unplugged")]
    Disconnected {
        /// The port's name.
        port: String,
    },
}

/// A process that holds a serial port open.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PortHolder {
    /// Its process ID.
    pub pid: u32,
    /// Its command line (or name), as the operating system shows it.
    pub command: String,
}

fn holders_or_another(holders: &[PortHolder]) -> String {
    if holders.is_empty() {
        return "another process (it is locked)".to_string();
    }
    let each: Vec<String> = holders.iter().map(|h| format!("process {} (`{}`)", h.pid, h.command)).collect();
    each.join(", ")
}

fn list_or_none(ports: &[String]) -> String {
    if ports.is_empty() {
        "none".to_string()
    } else {
        ports.join(", ")
    }
}

/// A half-duplex byte link to a bus of servos.
pub trait Transport {
    /// What to call this link in messages: the port path, or the simulator's name.
    fn name(&self) -> &str;
    /// The current baud rate in bit/s.
    fn baud_rate(&self) -> u32;
    /// Changes the baud rate.
    fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError>;
    /// Sends all of `bytes`.
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError>;
    /// Reads what has arrived into `buf`, waiting until at least one byte is there or
    /// `deadline` passes. Returns the number of bytes read: 0 means the deadline passed.
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError>;
    /// Drops whatever has been received and not yet read (stale or late replies).
    fn discard_input(&mut self) -> Result<(), TransportError>;
    /// The present time on this transport's clock.
    fn now(&self) -> Instant;
    /// Lets `duration` pass on this transport's clock (the simulator advances its
    /// virtual clock, a serial port sleeps).
    fn sleep(&mut self, duration: Duration);
}

/// A transport behind a pointer (`&mut`, `Box`) is that transport: every method forwards.
macro_rules! forward_transport {
    ($($pointer:ty),*) => {$(
        impl<T: Transport + ?Sized> Transport for $pointer {
            fn name(&self) -> &str {
                (**self).name()
            }
            fn baud_rate(&self) -> u32 {
                (**self).baud_rate()
            }
            fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError> {
                (**self).set_baud_rate(baud)
            }
            fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
                (**self).write_all(bytes)
            }
            fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
                (**self).read(buf, deadline)
            }
            fn discard_input(&mut self) -> Result<(), TransportError> {
                (**self).discard_input()
            }
            fn now(&self) -> Instant {
                (**self).now()
            }
            fn sleep(&mut self, duration: Duration) {
                (**self).sleep(duration)
            }
        }
    )*};
}

forward_transport!(&mut T, Box<T>);

/// Time one byte takes on the wire at `baud`: a start bit, 8 data bits, a stop bit.
pub fn byte_time(baud: u32) -> Duration {
    wire_time(1, baud)
}

/// Time `bytes` bytes take on the wire at `baud`.
pub fn wire_time(bytes: usize, baud: u32) -> Duration {
    Duration::from_nanos((bytes as u64) * 10_000_000_000 / u64::from(baud.max(1)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_time_is_ten_bits_per_byte() {
        assert_eq!(wire_time(100, 1_000_000), Duration::from_micros(1000));
        assert_eq!(byte_time(4_000_000), Duration::from_nanos(2500));
    }
}
