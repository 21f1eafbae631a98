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
    /// A servo ID above 252 (253 is reserved, 254 is broadcast).
    #[error("ID {id} is not a servo ID (0..=252)")]
    IdOutOfRange {
        /// The ID given.
        id: u8,
    },
    /// An instruction that needs one addressed servo was given the broadcast ID.
    #[error("{instruction} cannot be broadcast")]
    BroadcastNotAllowed {
        /// The instruction's name.
        instruction: &'static str,
    },
    /// An instruction with nothing to carry (no servos, no bytes).
    #[error("{instruction} needs at least one {what}")]
    Empty {
        /// The instruction's name.
        instruction: &'static str,
        /// What it needs at least one of (e.g. "servo ID", "byte").
        what: &'static str,
    },
    /// The same servo ID twice in one multi-servo instruction.
    #[error("ID {id} appears more than once in {instruction}")]
    DuplicateId {
        /// The instruction's name.
        instruction: &'static str,
        /// The repeated servo ID.
        id: u8,
    },
    /// A Sync Write whose servos carry data of different lengths.
    #[error("{instruction}: ID {id} has {actual} data bytes, the others {expected}")]
    UnequalLength {
        /// The instruction's name.
        instruction: &'static str,
        /// The servo whose data differs in length.
        id: u8,
        /// The data length of the other servos, in bytes.
        expected: usize,
        /// This servo's data length, in bytes.
        actual: usize,
    },
    /// A length or count that does not fit its field in the packet.
    #[error("{instruction}: {what} {value} does not fit in {bits} bits")]
    TooLarge {
        /// The instruction's name.
        instruction: &'static str,
        /// Which quantity (e.g. "data length").
        what: &'static str,
        /// The value that does not fit.
        value: usize,
        /// The width of the field, in bits.
        bits: u8,
    },
    /// A parameter outside its allowed range.
    #[error("{what} {value} is outside {min}..={max}")]
    OutOfRange {
        /// Which parameter.
        what: &'static str,
        /// The value given.
        value: u32,
        /// The smallest allowed value.
        min: u32,
        /// The largest allowed value.
        max: u32,
    },
    /// An instruction that the protocol version lacks (e.g. Fast Sync Read in Protocol 1.0).
    #[error("{instruction} does not exist in Protocol {protocol}")]
    Unsupported {
        /// The instruction's name.
        instruction: &'static str,
        /// The protocol version (1 or 2).
        protocol: u8,
    },
    /// A multi-servo read answered by a different number of status packets than servos asked.
    #[error("expected {expected} status packets, got {actual}")]
    ReplyCount {
        /// The number of servos asked.
        expected: usize,
        /// The number of status packets received.
        actual: usize,
    },
    /// A status packet out of order: not from the servo whose reply was due at that place.
    #[error("reply {index} came from ID {actual}, expected ID {expected}")]
    UnexpectedId {
        /// The position of the reply among the replies, from 0.
        index: usize,
        /// The servo ID due at that position.
        expected: u8,
        /// The servo ID the reply came from.
        actual: u8,
    },
    /// A status packet whose data is not as long as the read asked for.
    #[error("reply from ID {id} has {actual} data bytes, expected {expected}")]
    DataLength {
        /// The servo ID the reply came from.
        id: u8,
        /// The number of data bytes asked for.
        expected: usize,
        /// The number of data bytes received.
        actual: usize,
    },
    /// A Fast Sync/Bulk Read's combined status packet that cannot be split into servo blocks
    /// (the reason is in the text).
    #[error("combined reply: {0}")]
    FastReply(String),
    /// A baud rate that is not in the Dynamixel table of rates.
    #[error(
        "{baud} bit/s is not a Dynamixel baud rate (the rates: {})",
        super::control_table::BAUD_RATES.map(|b| b.to_string()).join(", ")
    )]
    NotABaudRate {
        /// The rate given, in bit/s.
        baud: u32,
    },
    /// A return delay that the Return Delay Time item cannot hold.
    #[error(
        "a return delay of {us} µs is not an even number of µs in 0..={} (Return Delay Time: 0..=254 units of {} µs)",
        super::control_table::MAX_RETURN_DELAY_US,
        super::control_table::RETURN_DELAY_UNIT_US
    )]
    NotAReturnDelay {
        /// The delay given, in µs.
        us: u32,
    },
}

/// What went wrong running an instruction on the bus.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DriverError {
    /// The port failed (write, read, timeout or a closed port).
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Refused before anything was sent.
    #[error("{instruction} not sent: {source}")]
    Invalid {
        /// The instruction's name.
        instruction: &'static str,
        /// Why the codec refused it.
        #[source]
        source: ProtocolError,
    },
    /// With this Status Return Level the servos would not answer, so there is nothing to read.
    #[error("{instruction} not sent: servos at Status Return Level {status_return_level} do not answer it")]
    NotAnswered {
        /// The instruction's name.
        instruction: &'static str,
        /// The Status Return Level the driver was set to (0: answer Ping only, 1: reads only).
        status_return_level: u8,
    },
    /// No status packet came within the timeout, after every attempt.
    #[error("no reply from ID {id} to {instruction} on {port} at {baud} bps (waited {waited:?} per attempt, {attempts} attempt(s))")]
    NoReply {
        /// The instruction's name.
        instruction: &'static str,
        /// The servo ID that did not answer.
        id: u8,
        /// The serial port's name.
        port: String,
        /// The bus speed, in bit/s.
        baud: u32,
        /// The reply timeout of one attempt.
        waited: Duration,
        /// How many times the request was sent.
        attempts: u32,
    },
    /// A status packet from another servo than the one asked.
    #[error("reply to {instruction} on {port} came from ID {actual}, expected ID {expected}")]
    WrongId {
        /// The instruction's name.
        instruction: &'static str,
        /// The servo ID asked.
        expected: u8,
        /// The servo ID the reply came from.
        actual: u8,
        /// The serial port's name.
        port: String,
    },
    /// Only a status packet that does not fit the request came from the right ID (a late
    /// reply to an earlier request, most likely): skipped, and nothing fitting followed.
    #[error("reply to {instruction} on {port}: only a stale or mismatched reply came, from ID {id} with {actual} data bytes (expected {expected})")]
    MismatchedReply {
        /// The instruction's name.
        instruction: &'static str,
        /// The servo ID the reply came from.
        id: u8,
        /// The number of data bytes asked for.
        expected: usize,
        /// The number of data bytes in the reply.
        actual: usize,
        /// The serial port's name.
        port: String,
    },
    /// A status packet whose CRC does not match its bytes.
    #[error("reply to {instruction} for ID {id} on {port} failed its CRC: packet says {claimed:#06x}, computed {computed:#06x}")]
    BadCrc {
        /// The instruction's name.
        instruction: &'static str,
        /// The servo ID asked.
        id: u8,
        /// The serial port's name.
        port: String,
        /// The CRC carried in the packet.
        claimed: u16,
        /// The CRC computed over the bytes received.
        computed: u16,
    },
    /// The servo answered with a Protocol 2.0 error number.
    #[error("ID {id} refused {instruction}{}: {error}", at(.address))]
    Status {
        /// The instruction's name.
        instruction: &'static str,
        /// The servo ID that refused.
        id: u8,
        /// The control-table address written or read, if the instruction has one.
        address: Option<u16>,
        /// The error the servo reported.
        error: StatusError,
    },
    /// The servo answered with Protocol 1.0 error bits that mean the instruction failed.
    #[error("ID {id} refused {instruction}{}: {error}", at(.address))]
    Status1 {
        /// The instruction's name.
        instruction: &'static str,
        /// The servo ID that refused.
        id: u8,
        /// The control-table address written or read, if the instruction has one.
        address: Option<u16>,
        /// The error bits the servo reported.
        error: Status1Error,
    },
    /// A status packet that does not parse or does not fit the request.
    #[error("malformed reply to {instruction} on {port}: {source}")]
    BadReply {
        /// The instruction's name.
        instruction: &'static str,
        /// The serial port's name.
        port: String,
        /// What is wrong with the reply.
        #[source]
        source: ProtocolError,
    },
    /// A Fast Sync/Bulk Read reply stopped short: `received` servos' blocks passed
    /// their running CRC, the block of `missing_id` never came (or came corrupt).
    #[error("{instruction} on {port} at {baud} bps: no block from ID {missing_id} ({received} servo(s) before it answered)")]
    FastReplyIncomplete {
        /// The instruction's name.
        instruction: &'static str,
        /// The first servo ID whose block is missing.
        missing_id: u8,
        /// The number of servo blocks received intact before it.
        received: usize,
        /// The serial port's name.
        port: String,
        /// The bus speed, in bit/s.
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
