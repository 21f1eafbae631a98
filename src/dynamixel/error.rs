//! Errors of the Dynamixel layer: [`ProtocolError`] for what the sans-I/O codec refuses
//! (bad requests, replies of the wrong shape) and [`DriverError`], the driver's error,
//! which adds the context of the exchange: instruction, servo ID, port and baud.

use std::time::Duration;

use super::protocol1::Status1Error;
use super::status::StatusError;
use crate::bus::TransportError;

/// A request that cannot be encoded, or a reply that does not fit its request.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum ProtocolError {
    #[error("ID {id} is not a servo ID (0..=252)")]
    IdOutOfRange { id: u8 },
    #[error("{instruction} cannot be broadcast")]
    BroadcastNotAllowed { instruction: &'static str },
    #[error("{instruction} needs at least one {what}")]
    Empty { instruction: &'static str, what: &'static str },
    #[error("ID {id} appears more than once in {instruction}")]
    DuplicateId { instruction: &'static str, id: u8 },
    #[error("{instruction}: ID {id} has {actual} data bytes, the others {expected}")]
    UnequalLength { instruction: &'static str, id: u8, expected: usize, actual: usize },
    #[error("{instruction}: {what} {value} does not fit in {bits} bits")]
    TooLarge { instruction: &'static str, what: &'static str, value: usize, bits: u8 },
    #[error("{what} {value} is outside {min}..={max}")]
    OutOfRange { what: &'static str, value: u32, min: u32, max: u32 },
    #[error("{instruction} does not exist in Protocol {protocol}")]
    Unsupported { instruction: &'static str, protocol: u8 },
    #[error("expected {expected} status packets, got {actual}")]
    ReplyCount { expected: usize, actual: usize },
    #[error("reply {index} came from ID {actual}, expected ID {expected}")]
    UnexpectedId { index: usize, expected: u8, actual: u8 },
    #[error("reply from ID {id} has {actual} data bytes, expected {expected}")]
    DataLength { id: u8, expected: usize, actual: usize },
    #[error("combined reply: {0}")]
    FastReply(String),
    #[error(
        "{baud} bit/s is not a Dynamixel baud rate (the rates: {})",
        super::control_table::BAUD_RATES.map(|b| b.to_string()).join(", ")
    )]
    NotABaudRate { baud: u32 },
    #[error(
        "a return delay of {us} µs is not an even number of µs in 0..={} (Return Delay Time: 0..=254 units of {} µs)",
        super::control_table::MAX_RETURN_DELAY_US,
        super::control_table::RETURN_DELAY_UNIT_US
    )]
    NotAReturnDelay { us: u32 },
}

/// What went wrong running an instruction on the bus.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Refused before anything was sent.
    #[error("{instruction} not sent: {source}")]
    Invalid {
        instruction: &'static str,
        #[source]
        source: ProtocolError,
    },
    /// With this Status Return Level the servos would not answer, so there is nothing to read.
    #[error("{instruction} not sent: servos at Status Return Level {status_return_level} do not answer it")]
    NotAnswered { instruction: &'static str, status_return_level: u8 },
    #[error("no reply from ID {id} to {instruction} on {port} at {baud} bps (waited {waited:?} per attempt, {attempts} attempt(s))")]
    NoReply { instruction: &'static str, id: u8, port: String, baud: u32, waited: Duration, attempts: u32 },
    #[error("reply to {instruction} on {port} came from ID {actual}, expected ID {expected}")]
    WrongId { instruction: &'static str, expected: u8, actual: u8, port: String },
    /// Only a status packet that does not fit the request came from the right ID (a late
    /// reply to an earlier request, most likely): skipped, and nothing fitting followed.
    #[error("reply to {instruction} on {port}: only a stale or mismatched reply came, from ID {id} with {actual} data bytes (expected {expected})")]
    MismatchedReply { instruction: &'static str, id: u8, expected: usize, actual: usize, port: String },
    #[error("reply to {instruction} for ID {id} on {port} failed its CRC: packet says {claimed:#06x}, computed {computed:#06x}")]
    BadCrc { instruction: &'static str, id: u8, port: String, claimed: u16, computed: u16 },
    /// The servo answered with a Protocol 2.0 error number.
    #[error("ID {id} refused {instruction}{}: {error}", at(.address))]
    Status { instruction: &'static str, id: u8, address: Option<u16>, error: StatusError },
    /// The servo answered with Protocol 1.0 error bits that mean the instruction failed.
    #[error("ID {id} refused {instruction}{}: {error}", at(.address))]
    Status1 { instruction: &'static str, id: u8, address: Option<u16>, error: Status1Error },
    #[error("malformed reply to {instruction} on {port}: {source}")]
    BadReply {
        instruction: &'static str,
        port: String,
        #[source]
        source: ProtocolError,
    },
    /// A Fast Sync/Bulk Read reply stopped short: `received` servos' blocks passed
    /// their running CRC, the block of `missing_id` never came (or came corrupt).
    #[error("{instruction} on {port} at {baud} bps: no block from ID {missing_id} ({received} servo(s) before it answered)")]
    FastReplyIncomplete {
        instruction: &'static str,
        missing_id: u8,
        received: usize,
        port: String,
        baud: u32,
    },
}

fn at(address: &Option<u16>) -> String {
    match address {
        Some(a) => format!(" at address {a}"),
        None => String::new(),
    }
}

impl DriverError {
    /// Whether trying the same read again could succeed (a lost or damaged reply).
    pub fn is_transient(&self) -> bool {
        matches!(
            self,
            DriverError::NoReply { .. }
                | DriverError::WrongId { .. }
                | DriverError::MismatchedReply { .. }
                | DriverError::BadCrc { .. }
                | DriverError::FastReplyIncomplete { .. }
                | DriverError::Status { error: StatusError::Crc, .. }
        )
    }
}
