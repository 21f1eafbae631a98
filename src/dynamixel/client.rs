//! The driver: runs instructions over a [`Transport`] and waits for the replies.
//!
//! Every exchange is the same: refuse bad requests before anything is sent, drop
//! stale input, send, then read status packets until each expected one has come or
//! its deadline has passed. Deadlines are computed per reply from the baud rate, the
//! reply's length and the servos' return delay plus a small margin (never a fixed
//! padding), so a silent servo costs about one reply time, not tens of milliseconds.
//! Garbage, echoes and stale packets (another ID, or another data length: a late reply
//! to an earlier request) are skipped; if nothing right came, the error says what did
//! (a wrong ID, a stale reply, a CRC failure) rather than taking it as data. In 1.0 a
//! copy of the packet sent is an echo only on a line that echoes: a Ping's reply with
//! the input voltage bit is the Ping byte for byte.
//!
//! Reads, and plain Write (writing the same bytes twice is writing them once), are
//! retried on a lost or damaged reply; Reg Write, Action, Clear, Reboot and Factory
//! Reset never are, since a repeat could apply them twice.

use std::ops::RangeInclusive;
use std::time::Duration;

use super::control_table::{Reg, RegValue, HARDWARE_ERROR_STATUS};
use super::error::{DriverError, ProtocolError};
use super::instructions::FastFault;
use super::instructions::{
    self, check_id, encode_packet, encode_packet_v1, fast_reply, Ack, Action, BackupOperation, BulkRead,
    BulkReadEntry, BulkReadReply, BulkWrite, BulkWriteEntry, Clear, ClearKind, ControlTableBackup,
    FactoryReset, FastBulkRead, FastSyncRead, Instruction, Ping, PingReply, Protocol, Read, Reboot, RegWrite,
    Replies, ReplyForm, ReplyLevel, ResetMode, Response, SlotData, SyncRead, SyncReadData, SyncReadRequest,
    SyncWrite, Write,
};
use super::packet::{self, Decode, BROADCAST_ID, STATUS};
use super::protocol1::{self, Decode1, Status1Error};
use super::status::{HardwareErrorStatus, StatusByte, StatusError, ALERT};
use crate::bus::{wire_time, Instant, Transport};

/// How the driver talks to the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClientConfig {
    /// Protocol 1.0 or 2.0.
    pub protocol: Protocol,
    /// The Return Delay Time the client assumes the servos use, in µs (register 9 × 2).
    /// Default 500 µs, as servos ship.
    pub return_delay_us: u32,
    /// Slack added to every reply deadline, in µs, for adapter and OS latency
    /// (a USB-serial latency timer at 1 ms needs at least that).
    pub margin_us: u32,
    /// How many times a read, or a plain Write, is tried again after a lost or
    /// damaged reply.
    pub read_retries: u32,
    /// The servos' Status Return Level (register 68): which instructions they answer.
    pub status_return_level: ReplyLevel,
}

/// A reply margin (µs, for [`ClientConfig::margin_us`]) for exchanges outside a control
/// loop's deadlines (a command, a controller's setup): a silent servo costs a few ms more
/// than the default, and a busy machine does not make a present servo look absent.
pub const ONE_SHOT_MARGIN_US: u32 = 10_000;

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            protocol: Protocol::V2,
            return_delay_us: 500,
            margin_us: 2000,
            read_retries: 2,
            status_return_level: ReplyLevel::All,
        }
    }
}

/// What a typed sync read gives: each servo's value with its alert flag, in request order.
type SyncValues<V> = Result<Vec<Response<V>>, DriverError>;

/// A Dynamixel bus master over a transport.
pub struct Client<T: Transport> {
    transport: T,
    config: ClientConfig,
    tx: Vec<u8>,
    rx: Vec<u8>,
    params: Vec<u8>,
    replies: Replies,
    stale_replies: u64,
    on_stale: Option<fn(&StaleReply)>,
    /// Protocol 1.0: whether the line echoes what the client sends, once known.
    line_echoes: Option<bool>,
    /// How early to stop sleeping before a combined reply can be complete.
    wake_lead: Duration,
}

/// A status packet skipped because it did not fit the request in flight (its ID or its
/// data length): most often a late reply to an earlier request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StaleReply {
    /// The instruction in flight when the packet came.
    pub instruction: &'static str,
    /// The servo ID the request expected a reply from.
    pub expected_id: u8,
    /// The data length (bytes) the request expected.
    pub expected_len: usize,
    /// The servo ID the skipped packet carried.
    pub id: u8,
    /// The data length (bytes) the skipped packet carried.
    pub len: usize,
}

impl<T: Transport + std::fmt::Debug> std::fmt::Debug for Client<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client").field("transport", &self.transport).field("config", &self.config).finish()
    }
}

/// What the front of the receive buffer holds, in either protocol.
enum Frame {
    Status {
        consumed: usize,
        id: u8,
        error: u8,
    },
    /// Protocol 1.0: byte for byte the packet just sent (an echo, or a reply that looks
    /// like one, as a Ping's reply with the input voltage bit does).
    Copy {
        consumed: usize,
        id: u8,
        error: u8,
    },
    Other {
        consumed: usize,
    },
    Bad {
        consumed: usize,
        id: u8,
        claimed: u16,
        computed: u16,
    },
    Incomplete {
        garbage: usize,
    },
}

/// How long before the earliest possible end of a combined reply the client stops
/// sleeping and starts reading, at least and at most: it covers a sleep that wakes late,
/// and follows the latest oversleeps (jumping to the worst, decaying slowly).
const WAKE_LEAD_MIN: Duration = Duration::from_micros(50);
const WAKE_LEAD_MAX: Duration = Duration::from_micros(500);

/// Bytes on the wire of a status packet with `len` data bytes (worst-case stuffing).
fn status_bytes(protocol: Protocol, len: usize) -> usize {
    match protocol {
        Protocol::V1 => protocol1::OVERHEAD + len,
        Protocol::V2 => packet::OVERHEAD + 1 + len + len / 3,
    }
}

impl<T: Transport> Client<T> {
    /// A client with the default configuration for `protocol`.
    pub fn new(transport: T, protocol: Protocol) -> Self {
        Self::with_config(transport, ClientConfig { protocol, ..ClientConfig::default() })
    }

    /// A client with `config`.
    pub fn with_config(transport: T, config: ClientConfig) -> Self {
        Client {
            transport,
            config,
            tx: Vec::new(),
            rx: Vec::new(),
            params: Vec::new(),
            replies: Replies::new(),
            stale_replies: 0,
            on_stale: None,
            line_echoes: None,
            wake_lead: WAKE_LEAD_MIN,
        }
    }

    /// The client's configuration.
    pub fn config(&self) -> &ClientConfig {
        &self.config
    }
    /// The client's configuration, to change (takes effect on the next request).
    pub fn config_mut(&mut self) -> &mut ClientConfig {
        &mut self.config
    }
    /// The protocol the client speaks.
    pub fn protocol(&self) -> Protocol {
        self.config.protocol
    }
    /// Sets the Status Return Level the servos are known to use (0, 1 or 2).
    pub fn set_status_return_level(&mut self, level: u8) -> Result<(), DriverError> {
        self.config.status_return_level = match level {
            0 => ReplyLevel::PingOnly,
            1 => ReplyLevel::Read,
            2 => ReplyLevel::All,
            _ => {
                return Err(DriverError::Invalid {
                    instruction: "Status Return Level",
                    source: ProtocolError::OutOfRange {
                        what: "Status Return Level",
                        value: level.into(),
                        min: 0,
                        max: 2,
                    },
                })
            }
        };
        Ok(())
    }
    /// The bus transport.
    pub fn transport(&self) -> &T {
        &self.transport
    }
    /// The bus transport, mutably.
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }
    /// Gives back the transport, dropping the client.
    pub fn into_transport(self) -> T {
        self.transport
    }
    /// Status packets skipped so far because they did not fit the request in flight.
    pub fn stale_replies(&self) -> u64 {
        self.stale_replies
    }
    /// Called with each skipped stale packet (the CLI prints them at `-v`).
    pub fn set_stale_hook(&mut self, hook: Option<fn(&StaleReply)>) {
        self.on_stale = hook;
    }
    /// The bytes of the last instruction packet sent (for logging).
    pub fn last_sent(&self) -> &[u8] {
        &self.tx
    }

    /// How long to wait for a reply of `reply_bytes` bytes once the request has left:
    /// return delay + the reply's wire time + margin.
    pub fn reply_window(&self, reply_bytes: usize) -> Duration {
        Duration::from_micros(u64::from(self.config.return_delay_us) + u64::from(self.config.margin_us))
            + wire_time(reply_bytes, self.transport.baud_rate())
    }

    /// Runs any instruction: the one place that sends, waits and attaches context.
    pub fn run<I: Instruction>(&mut self, request: &I) -> Result<I::Reply, DriverError> {
        self.run_tries(request, self.config.read_retries)
    }

    /// As [`Self::run`], with `retries` in place of the configured retry count.
    fn run_tries<I: Instruction>(&mut self, request: &I, retries: u32) -> Result<I::Reply, DriverError> {
        self.run_raw_tries(request, retries)?;
        request.parse_reply(&self.replies, self.config.protocol).map_err(|source| self.bad_reply::<I>(source))
    }

    fn bad_reply<I: Instruction>(&self, source: ProtocolError) -> DriverError {
        DriverError::BadReply { instruction: I::NAME, port: self.transport.name().to_string(), source }
    }

    /// Sends `request` (retrying where safe) and leaves the checked replies in `self.replies`.
    fn run_raw<I: Instruction>(&mut self, request: &I) -> Result<(), DriverError> {
        self.run_raw_tries(request, self.config.read_retries)
    }

    fn run_raw_tries<I: Instruction>(&mut self, request: &I, retries: u32) -> Result<(), DriverError> {
        let count = self.prepare(request)?;
        self.send_tries(request, count, retries, 0, &mut || {})
    }

    /// Sends `self.tx`, the packet of `request` at its end, and awaits `count` replies,
    /// trying again where safe. The first `once` bytes (packets that must not be repeated
    /// with the retry) go out with the first attempt only, and `while_waiting` runs once,
    /// after the first write.
    fn send_tries<I: Instruction>(
        &mut self,
        request: &I,
        count: usize,
        retries: u32,
        once: usize,
        while_waiting: &mut dyn FnMut(),
    ) -> Result<(), DriverError> {
        let attempts = if I::RETRY_SAFE && count > 0 { 1 + retries } else { 1 };
        let mut attempt = 1;
        loop {
            let result = if attempt == 1 {
                self.exchange(request, count, while_waiting)
            } else {
                self.exchange(request, count, &mut || {})
            };
            if attempt == 1 && once > 0 {
                self.tx.drain(..once);
            }
            match result {
                Ok(()) => return Ok(()),
                Err(e) if e.is_transient() && attempt < attempts => attempt += 1,
                Err(DriverError::NoReply { instruction, id, port, baud, waited, .. }) => {
                    return Err(DriverError::NoReply {
                        instruction,
                        id,
                        port,
                        baud,
                        waited,
                        attempts: attempt,
                    })
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// Validates and encodes into `self.tx`; returns how many replies to await.
    fn prepare<I: Instruction>(&mut self, request: &I) -> Result<usize, DriverError> {
        self.tx.clear();
        self.prepare_appended(request)
    }

    /// As [`Self::prepare`], after what `self.tx` already holds.
    fn prepare_appended<I: Instruction>(&mut self, request: &I) -> Result<usize, DriverError> {
        let invalid = |source| DriverError::Invalid { instruction: I::NAME, source };
        request.validate().map_err(invalid)?;
        let answered = I::ANSWERED_AT <= self.config.status_return_level;
        if !answered && I::ANSWERED_AT == ReplyLevel::Read {
            return Err(DriverError::NotAnswered {
                instruction: I::NAME,
                status_return_level: self.config.status_return_level as u8,
            });
        }
        match self.config.protocol {
            Protocol::V2 => encode_packet(request, &mut self.tx),
            Protocol::V1 => {
                if I::FORM == ReplyForm::Combined {
                    return Err(invalid(ProtocolError::Unsupported { instruction: I::NAME, protocol: 1 }));
                }
                encode_packet_v1(request, &mut self.tx).map_err(invalid)?
            }
        }
        Ok(if answered { request.reply_count() } else { 0 })
    }

    /// One attempt: drop stale input, send `self.tx`, run `while_waiting`, await the replies.
    fn exchange<I: Instruction>(
        &mut self,
        request: &I,
        count: usize,
        while_waiting: &mut dyn FnMut(),
    ) -> Result<(), DriverError> {
        self.transport.discard_input()?;
        self.rx.clear();
        self.replies.clear();
        let writing_at = self.transport.now();
        self.transport.write_all(&self.tx)?;
        while_waiting();
        if count == 0 {
            return Ok(());
        }
        let sent_at = self.transport.now();
        let baud = self.transport.baud_rate();
        let request_time = wire_time(self.tx.len(), baud);
        let protocol = self.config.protocol;
        match I::FORM {
            ReplyForm::Statuses => {
                for index in 0..count {
                    let (id, len) = request.expected_reply(index, protocol);
                    let mut wait = self.reply_window(status_bytes(protocol, len));
                    if index == 0 {
                        wait += request_time;
                    }
                    self.receive_status::<I>(id, len, wait, request.address())?;
                }
                Ok(())
            }
            ReplyForm::Combined => {
                let layout = |i| request.expected_reply(i, protocol);
                let total = packet::PREFIX_LEN + fast_reply::expected_len_field(count, layout);
                let wait = request_time + self.reply_window(total);
                // The whole reply cannot be back before the wire has carried the request
                // and the reply: sleep until shortly before that instead of in a read, so
                // that the reply is taken as it lands rather than a wake-up later. (Counted
                // from before the write: a port may return from it only once it has sent.)
                let earliest = writing_at + request_time + wire_time(total, baud);
                let now = self.transport.now();
                if earliest > now + self.wake_lead {
                    let wake = Instant(earliest.0 - self.wake_lead);
                    self.transport.sleep(wake - now);
                    let overslept = self.transport.now().saturating_since(wake);
                    let decayed = self.wake_lead - self.wake_lead / 16;
                    self.wake_lead =
                        decayed.max(overslept + WAKE_LEAD_MIN / 2).clamp(WAKE_LEAD_MIN, WAKE_LEAD_MAX);
                }
                self.receive_combined::<I>(count, &layout, wait, sent_at + wait, request.address())
            }
        }
    }

    /// Reads more input until `deadline`; 0 means it passed. A read that returns
    /// nothing early (an interrupted system call) is tried again.
    fn fill(&mut self, deadline: Instant) -> Result<usize, DriverError> {
        let old = self.rx.len();
        self.rx.resize(old + 512, 0);
        loop {
            match self.transport.read(&mut self.rx[old..], deadline) {
                Ok(0) if self.transport.now() < deadline => continue,
                Ok(n) => {
                    self.rx.truncate(old + n);
                    return Ok(n);
                }
                Err(e) => {
                    self.rx.truncate(old);
                    return Err(e.into());
                }
            }
        }
    }

    fn frame(&mut self) -> Frame {
        match self.config.protocol {
            Protocol::V2 => match packet::decode(&self.rx, &mut self.params) {
                Decode::Packet(info) if info.instruction == STATUS && !info.is_fast_status() => {
                    match self.params.first() {
                        Some(&error) => Frame::Status { consumed: info.consumed, id: info.id, error },
                        None => Frame::Other { consumed: info.consumed },
                    }
                }
                Decode::Packet(info) => Frame::Other { consumed: info.consumed },
                Decode::BadCrc { consumed, id, claimed, computed } => {
                    Frame::Bad { consumed, id, claimed, computed }
                }
                Decode::Incomplete { garbage } => Frame::Incomplete { garbage },
            },
            Protocol::V1 => match protocol1::decode(&self.rx, &mut self.params) {
                // An adapter that echoes our own packet back: not a reply.
                Decode1::Packet(p) if self.rx[p.garbage..p.consumed] == self.tx[..] => {
                    Frame::Copy { consumed: p.consumed, id: p.id, error: p.code }
                }
                Decode1::Packet(p) => Frame::Status { consumed: p.consumed, id: p.id, error: p.code },
                Decode1::BadChecksum { consumed, id, claimed, computed } => {
                    Frame::Bad { consumed, id, claimed: claimed.into(), computed: computed.into() }
                }
                Decode1::Incomplete { garbage } => Frame::Incomplete { garbage },
            },
        }
    }

    /// Waits up to `wait` for a status packet from `id` with `len` data bytes and stores
    /// it in `self.replies`. A packet from another ID, or of another length without a
    /// refusal in its error byte, is stale (a late reply to an earlier request): skipped
    /// and counted, and the wait goes on for the real one until the deadline.
    fn receive_status<I: Instruction>(
        &mut self,
        id: u8,
        len: usize,
        wait: Duration,
        address: Option<u16>,
    ) -> Result<(), DriverError> {
        let deadline = self.transport.now() + wait;
        let mut stale = None;
        let mut bad_crc = None;
        // Protocol 1.0 echoes: whether one was skipped, and a copy that would fit as the
        // reply, held until it is clear whether it was one.
        let mut echoed = false;
        let mut held = None;
        loop {
            let frame = match self.frame() {
                Frame::Copy { consumed, id: from, error } => {
                    let fits =
                        from == id && self.params.len() == len && Status1Error(error).failure().is_none();
                    if !fits || (held.is_none() && self.line_echoes != Some(false)) {
                        self.rx.drain(..consumed);
                        if fits {
                            held = Some(error);
                        } else {
                            self.line_echoes = Some(true);
                        }
                        echoed = true;
                        continue;
                    }
                    Frame::Status { consumed, id: from, error }
                }
                frame => frame,
            };
            match frame {
                Frame::Status { consumed, id: from, error } => {
                    self.rx.drain(..consumed);
                    let data_start = usize::from(self.config.protocol == Protocol::V2);
                    let data_len = self.params.len() - data_start;
                    if from == id {
                        // A refusal carries no data: it answers this request whatever its length.
                        let alert = self.check_error::<I>(id, error, address)?;
                        if data_len == len {
                            self.replies.push(id, alert, &self.params[data_start..]);
                            if self.config.protocol == Protocol::V1 {
                                self.line_echoes = Some(echoed);
                            }
                            return Ok(());
                        }
                    }
                    let skipped = StaleReply {
                        instruction: I::NAME,
                        expected_id: id,
                        expected_len: len,
                        id: from,
                        len: data_len,
                    };
                    self.stale_replies += 1;
                    if let Some(hook) = self.on_stale {
                        hook(&skipped);
                    }
                    stale = Some(skipped);
                    continue;
                }
                Frame::Other { consumed } => {
                    self.rx.drain(..consumed);
                    continue;
                }
                Frame::Bad { consumed, id: from, claimed, computed } => {
                    self.rx.drain(..consumed);
                    bad_crc = Some((from, claimed, computed));
                    continue;
                }
                Frame::Copy { consumed, .. } => {
                    self.rx.drain(..consumed);
                    continue;
                }
                Frame::Incomplete { garbage } => {
                    self.rx.drain(..garbage);
                }
            }
            if self.fill(deadline)? == 0 {
                // Only a copy that fits: the reply on a line that does not echo, or an
                // echo with no reply behind it. A line not yet known is asked.
                if let Some(error) = held {
                    if self.line_echoes.is_none() {
                        let echoes = self.probe_echo(id)?;
                        self.line_echoes = Some(echoes);
                    }
                    if self.line_echoes == Some(false) {
                        self.replies.push(id, Status1Error(error).hardware(), &[]);
                        return Ok(());
                    }
                }
                return Err(self.timeout::<I>(id, wait, stale, bad_crc));
            }
        }
    }

    /// Protocol 1.0: whether the line echoes, found by sending a harmless 1-byte Read
    /// of `id`'s ID (whose reply can never equal it) and watching for a copy of it.
    fn probe_echo(&mut self, id: u8) -> Result<bool, DriverError> {
        let sent = std::mem::take(&mut self.tx);
        protocol1::encode_instruction(id, Read::CODE, &[3, 1], &mut self.tx)
            .map_err(|source| DriverError::Invalid { instruction: Read::NAME, source })?;
        self.transport.discard_input()?;
        self.rx.clear();
        self.transport.write_all(&self.tx)?;
        let wait = wire_time(self.tx.len(), self.transport.baud_rate())
            + self.reply_window(self.tx.len() + status_bytes(Protocol::V1, 1));
        let deadline = self.transport.now() + wait;
        let mut echoes = false;
        while !echoes && self.fill(deadline)? > 0 {
            echoes = self.rx.windows(self.tx.len()).any(|w| w == &self.tx[..]);
        }
        self.tx = sent;
        self.rx.clear();
        Ok(echoes)
    }

    /// Whether the line is known to echo what is sent (Protocol 1.0), learned from the
    /// replies so far.
    pub fn line_echoes(&self) -> Option<bool> {
        self.line_echoes
    }

    /// Maps a status error byte to an error, or to the alert flag.
    fn check_error<I: Instruction>(
        &self,
        id: u8,
        error: u8,
        address: Option<u16>,
    ) -> Result<bool, DriverError> {
        match self.config.protocol {
            Protocol::V2 => match StatusByte(error).error() {
                Some(error) => Err(DriverError::Status { instruction: I::NAME, id, address, error }),
                None => Ok(error & ALERT != 0),
            },
            Protocol::V1 => match Status1Error(error).failure() {
                Some(_) => Err(DriverError::Status1 {
                    instruction: I::NAME,
                    id,
                    address,
                    error: Status1Error(error),
                }),
                None => Ok(Status1Error(error).hardware()),
            },
        }
    }

    fn timeout<I: Instruction>(
        &self,
        id: u8,
        wait: Duration,
        stale: Option<StaleReply>,
        bad_crc: Option<(u8, u16, u16)>,
    ) -> DriverError {
        let port = self.transport.name().to_string();
        if let Some((_, claimed, computed)) = bad_crc {
            return DriverError::BadCrc { instruction: I::NAME, id, port, claimed, computed };
        }
        match stale {
            Some(s) if s.id != id => {
                return DriverError::WrongId { instruction: I::NAME, expected: id, actual: s.id, port }
            }
            Some(s) => {
                return DriverError::MismatchedReply {
                    instruction: I::NAME,
                    id,
                    expected: s.expected_len,
                    actual: s.len,
                    port,
                }
            }
            None => {}
        }
        DriverError::NoReply {
            instruction: I::NAME,
            id,
            port,
            baud: self.transport.baud_rate(),
            waited: wait,
            attempts: 1,
        }
    }

    /// Waits for one combined Fast Sync/Bulk Read reply and stores its checked blocks
    /// in `self.replies`; on a fault the good prefix stays there.
    fn receive_combined<I: Instruction>(
        &mut self,
        count: usize,
        layout: &dyn Fn(usize) -> (u8, usize),
        wait: Duration,
        mut deadline: Instant,
        address: Option<u16>,
    ) -> Result<(), DriverError> {
        let first_id = layout(0).0;
        let mut extensions = 0;
        let mut stale = None;
        let mut bad_crc = None;
        loop {
            match packet::decode(&self.rx, &mut self.params) {
                Decode::Packet(info) if info.is_fast_status() => {
                    let start = info.garbage;
                    let wire = &self.rx[start..info.consumed];
                    let walked = walk_into(wire, count, layout, &mut self.replies);
                    self.rx.drain(..info.consumed);
                    return self.finish_combined::<I>(walked, count, layout, address);
                }
                Decode::Packet(info) => {
                    if info.instruction == STATUS {
                        stale = Some(StaleReply {
                            instruction: I::NAME,
                            expected_id: first_id,
                            expected_len: layout(0).1,
                            id: info.id,
                            len: self.params.len().saturating_sub(1),
                        });
                    }
                    self.rx.drain(..info.consumed);
                    continue;
                }
                Decode::BadCrc { consumed, id, claimed, computed } => {
                    if id == BROADCAST_ID {
                        // A corrupt combined reply: keep what passes and name the bad block.
                        let start = consumed - packet::HEADER.len();
                        let (outcome, _) = walk_into(&self.rx[start..], count, layout, &mut self.replies);
                        if let Some(FastFault::BadCrc { index, claimed, computed }) = outcome.fault {
                            let id = layout(index).0;
                            let port = self.transport.name().to_string();
                            return Err(DriverError::BadCrc {
                                instruction: I::NAME,
                                id,
                                port,
                                claimed,
                                computed,
                            });
                        }
                    }
                    bad_crc = Some((id, claimed, computed));
                    self.rx.drain(..consumed);
                    continue;
                }
                Decode::Incomplete { garbage } => {
                    self.rx.drain(..garbage);
                }
            }
            let before = self.rx.len();
            if self.fill(deadline)? == 0 {
                // A combined reply cut short (a servo missing): salvage the blocks that
                // passed their CRC and name the first missing one.
                let fast_start = self
                    .rx
                    .windows(8)
                    .position(|w| w[..4] == packet::HEADER && w[4] == BROADCAST_ID && w[7] == STATUS);
                if let Some(start) = fast_start {
                    let walked = walk_into(&self.rx[start..], count, layout, &mut self.replies);
                    if walked.0.fault.is_some() {
                        return self.finish_combined::<I>(walked, count, layout, address);
                    }
                }
                return Err(self.timeout::<I>(first_id, wait, stale, bad_crc));
            }
            // Servos append their blocks one after another: while the reply grows,
            // allow the rest of it its wire time again (once per block at most).
            if before > 0 && extensions < count {
                extensions += 1;
                let remaining = packet::PREFIX_LEN + fast_reply::expected_len_field(count, layout);
                let extended =
                    self.transport.now() + self.reply_window(remaining.saturating_sub(self.rx.len()));
                deadline = deadline.max(extended);
            }
        }
    }

    fn finish_combined<I: Instruction>(
        &self,
        (outcome, refused): (fast_reply::FastOutcome, Option<(usize, StatusError)>),
        count: usize,
        layout: &dyn Fn(usize) -> (u8, usize),
        address: Option<u16>,
    ) -> Result<(), DriverError> {
        // A servo that refused the read: its error, even if later blocks are fine.
        if let Some((index, error)) = refused {
            return Err(DriverError::Status { instruction: I::NAME, id: layout(index).0, address, error });
        }
        let Some(fault) = outcome.fault else { return Ok(()) };
        let port = self.transport.name().to_string();
        let baud = self.transport.baud_rate();
        match fault {
            FastFault::Truncated { index } => Err(DriverError::FastReplyIncomplete {
                instruction: I::NAME,
                missing_id: layout(index).0,
                received: index,
                port,
                baud,
            }),
            FastFault::BadCrc { index, claimed, computed } => Err(DriverError::BadCrc {
                instruction: I::NAME,
                id: layout(index).0,
                port,
                claimed,
                computed,
            }),
            FastFault::WrongId { expected, actual, .. } => {
                Err(DriverError::WrongId { instruction: I::NAME, expected, actual, port })
            }
            fault => Err(DriverError::BadReply {
                instruction: I::NAME,
                port,
                source: ProtocolError::FastReply(format!("{fault:?} (expected {count} blocks)")),
            }),
        }
    }
}

/// Walks a combined reply into `replies`; also returns the first block whose error
/// byte says the servo refused the read.
fn walk_into(
    wire: &[u8],
    count: usize,
    layout: &dyn Fn(usize) -> (u8, usize),
    replies: &mut Replies,
) -> (fast_reply::FastOutcome, Option<(usize, StatusError)>) {
    replies.clear();
    let mut refused = None;
    let outcome = fast_reply::walk(wire, count, layout, |index, id, error, data| {
        if let (None, Some(e)) = (refused, StatusError::from_byte(error)) {
            refused = Some((index, e));
        }
        replies.push(id, error & ALERT != 0, data);
    });
    (outcome, refused)
}

/// The instructions by name: thin wrappers over [`Client::run`].
impl<T: Transport> Client<T> {
    /// Pings one servo: its model number and firmware (Protocol 2.0).
    pub fn ping(&mut self, id: u8) -> Result<PingReply, DriverError> {
        self.run(&Ping { id })
    }

    /// Every servo in `ids` that answers, in ID order. Protocol 2.0 sends one
    /// broadcast ping and listens for a reply slot per possible ID (each reply seen
    /// extends the window by one slot); Protocol 1.0 pings each ID in turn, once, and
    /// again only IDs whose reply came damaged.
    pub fn scan(&mut self, ids: RangeInclusive<u8>) -> Result<Vec<PingReply>, DriverError> {
        let (first, last) = (*ids.start(), *ids.end());
        let invalid = |source| DriverError::Invalid { instruction: "Scan", source };
        check_id(first).map_err(invalid)?;
        check_id(last).map_err(invalid)?;
        let mut found: Vec<PingReply> = Vec::new();
        if self.config.protocol == Protocol::V1 {
            // One ping per ID: a silent ID costs one reply window. Only IDs whose reply
            // came damaged (something is there) are pinged again, up to the retry count.
            let mut damaged = Vec::new();
            for id in ids {
                match self.run_tries(&Ping { id }, 0) {
                    Ok(reply) => found.push(reply),
                    Err(DriverError::NoReply { .. }) => {}
                    Err(e) if e.is_transient() => damaged.push(id),
                    Err(e) => return Err(e),
                }
            }
            for id in damaged {
                for _ in 0..self.config.read_retries {
                    match self.run_tries(&Ping { id }, 0) {
                        Ok(reply) => {
                            found.push(reply);
                            break;
                        }
                        Err(e) if e.is_transient() => {}
                        Err(e) => return Err(e),
                    }
                }
            }
            found.sort_by_key(|r| r.id);
            return Ok(found);
        }
        for _attempt in 0..=self.config.read_retries {
            self.tx.clear();
            packet::encode_instruction(BROADCAST_ID, Ping::CODE, &[], &mut self.tx);
            self.transport.discard_input()?;
            self.rx.clear();
            self.transport.write_all(&self.tx)?;
            let slot = self.reply_window(status_bytes(Protocol::V2, 3))
                - Duration::from_micros(u64::from(self.config.margin_us));
            let margin = Duration::from_micros(u64::from(self.config.margin_us));
            let baud = self.transport.baud_rate();
            let mut deadline =
                self.transport.now() + wire_time(self.tx.len(), baud) + slot * (u32::from(last) + 1) + margin;
            let mut corrupt = 0;
            loop {
                match packet::decode(&self.rx, &mut self.params) {
                    Decode::Packet(info) => {
                        self.rx.drain(..info.consumed);
                        if info.instruction != STATUS || !(first..=last).contains(&info.id) {
                            continue;
                        }
                        let Some((&error, data)) = self.params.split_first() else { continue };
                        if let Ok(reply) =
                            PingReply::from_status(info.id, error & ALERT != 0, data, Protocol::V2)
                        {
                            if !found.iter().any(|f| f.id == reply.id) {
                                found.push(reply);
                            }
                        }
                        deadline = deadline.max(self.transport.now() + slot + margin);
                        continue;
                    }
                    Decode::BadCrc { consumed, .. } => {
                        corrupt += 1;
                        self.rx.drain(..consumed);
                        continue;
                    }
                    Decode::Incomplete { garbage } => {
                        self.rx.drain(..garbage);
                    }
                }
                if self.fill(deadline)? == 0 {
                    break;
                }
            }
            if corrupt == 0 {
                break;
            }
        }
        found.sort_by_key(|r| r.id);
        Ok(found)
    }

    /// Hardware Error Status: what a reply's alert flag is about.
    pub fn read_hardware_error_status(&mut self, id: u8) -> Result<HardwareErrorStatus, DriverError> {
        Ok(HardwareErrorStatus(self.read(id, HARDWARE_ERROR_STATUS)?.value))
    }

    /// One item, as its value type: `client.read(1, PRESENT_CURRENT)` gives an `i16`.
    pub fn read<V: RegValue>(&mut self, id: u8, reg: Reg<V>) -> Result<Response<V>, DriverError> {
        self.read_at(id, reg.address())
    }

    /// Writes one item. `None` when no acknowledgement was awaited (broadcast, or
    /// Status Return Level below 2).
    pub fn write<V: RegValue>(&mut self, id: u8, reg: Reg<V>, value: V) -> Result<Option<Ack>, DriverError> {
        self.write_at(id, reg.address(), value)
    }

    /// A `V` at `address`, for items without a constant (indirect data, another
    /// layout): `client.read_at::<u32>(1, 132)`.
    pub fn read_at<V: RegValue>(&mut self, id: u8, address: u16) -> Result<Response<V>, DriverError> {
        let mut b = [0u8; 4];
        let bytes = &mut b[..usize::from(V::SIZE)];
        let alert = self.read_into(id, address, bytes)?;
        Ok(Response { id, alert, value: V::from_bytes(bytes) })
    }

    /// Writes a `V` at `address` (see [`Self::read_at`]).
    pub fn write_at<V: RegValue>(
        &mut self,
        id: u8,
        address: u16,
        value: V,
    ) -> Result<Option<Ack>, DriverError> {
        self.write_bytes(id, address, &value.to_bytes()[..usize::from(V::SIZE)])
    }

    /// `len` bytes from `address`.
    pub fn read_bytes(&mut self, id: u8, address: u16, len: u16) -> Result<Response<Vec<u8>>, DriverError> {
        self.run(&Read { id, address, len })
    }

    /// Fills `buf` from `address`, without allocating; returns the alert flag.
    pub fn read_into(&mut self, id: u8, address: u16, buf: &mut [u8]) -> Result<bool, DriverError> {
        let len = u16::try_from(buf.len()).map_err(|_| DriverError::Invalid {
            instruction: Read::NAME,
            source: ProtocolError::TooLarge {
                instruction: Read::NAME,
                what: "length",
                value: buf.len(),
                bits: 16,
            },
        })?;
        self.run_raw(&Read { id, address, len })?;
        let status = instructions::expect_status(&self.replies, 0, id, buf.len())
            .map_err(|e| self.bad_reply::<Read>(e))?;
        buf.copy_from_slice(status.data);
        Ok(status.alert)
    }

    /// Writes `data` at `address`. `None` when no acknowledgement was awaited
    /// (broadcast, or Status Return Level below 2).
    pub fn write_bytes(&mut self, id: u8, address: u16, data: &[u8]) -> Result<Option<Ack>, DriverError> {
        self.run(&Write { id, address, data })
    }

    /// Registers a write of `data` at `address`, applied on the next Action.
    pub fn reg_write(&mut self, id: u8, address: u16, data: &[u8]) -> Result<Option<Ack>, DriverError> {
        self.run(&RegWrite { id, address, data })
    }
    /// Applies the writes registered with Reg Write.
    pub fn action(&mut self, id: u8) -> Result<Option<Ack>, DriverError> {
        self.run(&Action { id })
    }
    /// Reboots the servo (clears a latched hardware error; RAM returns to defaults).
    pub fn reboot(&mut self, id: u8) -> Result<Option<Ack>, DriverError> {
        self.run(&Reboot { id })
    }
    /// Resets the control table to factory defaults, keeping the ID (and baud) as `mode` says.
    pub fn factory_reset(&mut self, id: u8, mode: ResetMode) -> Result<Option<Ack>, DriverError> {
        self.run(&FactoryReset { id, mode })
    }
    /// Clears the state `kind` names (e.g. the multi-turn revolution count).
    pub fn clear(&mut self, id: u8, kind: ClearKind) -> Result<Option<Ack>, DriverError> {
        self.run(&Clear { id, kind })
    }
    /// Resets the multi-turn revolution count.
    pub fn clear_multi_turn(&mut self, id: u8) -> Result<Option<Ack>, DriverError> {
        self.clear(id, ClearKind::MultiTurn)
    }
    /// Stores the control table to, or restores it from, the servo's backup area.
    pub fn control_table_backup(
        &mut self,
        id: u8,
        operation: BackupOperation,
    ) -> Result<Option<Ack>, DriverError> {
        self.run(&ControlTableBackup { id, operation })
    }

    /// The same `len` bytes at `address` from each of `ids`.
    pub fn sync_read(&mut self, address: u16, len: u16, ids: &[u8]) -> Result<SyncReadData, DriverError> {
        self.run(&SyncRead { address, len, ids })
    }
    /// As [`Self::sync_read`], with all replies in one combined status packet.
    pub fn fast_sync_read(
        &mut self,
        address: u16,
        len: u16,
        ids: &[u8],
    ) -> Result<SyncReadData, DriverError> {
        self.run(&FastSyncRead { address, len, ids })
    }
    /// A Sync Read or a Fast Sync Read (`request`) into `out`, without allocating once `out`
    /// and the client's buffers have grown: what came is kept even when the exchange
    /// failed. On error `out` holds the servos that answered before the failure (of a
    /// Fast Sync Read, the blocks that passed their CRC before the missing servo).
    pub fn sync_read_into<const FAST: bool>(
        &mut self,
        request: &SyncReadRequest<'_, FAST>,
        out: &mut SyncReadData,
    ) -> Result<(), DriverError> {
        let result = self.run_raw(request);
        self.keep_sync_reply(request, result, out)
    }
    /// The end of every Sync Read: the replies parsed into `out` whatever `result` was,
    /// then the exchange's error first, else the parse's.
    fn keep_sync_reply<const FAST: bool>(
        &mut self,
        request: &SyncReadRequest<'_, FAST>,
        result: Result<(), DriverError>,
        out: &mut SyncReadData,
    ) -> Result<(), DriverError> {
        let parsed = request.parse_reply_into(&self.replies, out);
        result?;
        parsed.map_err(|e| self.bad_reply::<SyncReadRequest<'_, FAST>>(e))
    }
    /// A Sync Write and then a Fast Sync Read in one write to the port: one system call,
    /// and the line carries the read right after the goals (a control loop's cycle). The
    /// reply goes into `out` as with [`Self::sync_read_into`]. Both requests are
    /// checked before anything is sent; a retry of the read does not repeat the Sync Write.
    pub fn sync_write_fast_sync_read_into<D: SlotData>(
        &mut self,
        write: &SyncWrite<'_, D>,
        read: &FastSyncRead<'_>,
        out: &mut SyncReadData,
    ) -> Result<(), DriverError> {
        self.sync_write_fast_sync_read_into_while(write, read, out, &mut || {})
    }
    /// As [`Self::sync_write_fast_sync_read_into`], running `while_waiting` once the
    /// requests have been written, while they and the reply are on the wire (it may not
    /// send: a control loop prepares its next command there). It runs only if the
    /// requests went out.
    pub fn sync_write_fast_sync_read_into_while<D: SlotData>(
        &mut self,
        write: &SyncWrite<'_, D>,
        read: &FastSyncRead<'_>,
        out: &mut SyncReadData,
        while_waiting: &mut dyn FnMut(),
    ) -> Result<(), DriverError> {
        self.prepare(write)?;
        let once = self.tx.len();
        let count = self.prepare_appended(read)?;
        let result = self.send_tries(read, count, self.config.read_retries, once, while_waiting);
        self.keep_sync_reply(read, result, out)
    }
    /// One item written to many servos: `(id, bytes)` each, all the same length.
    pub fn sync_write<D: SlotData>(&mut self, address: u16, writes: &[(u8, D)]) -> Result<(), DriverError> {
        self.run(&SyncWrite { address, writes })
    }
    /// One item from each of `ids`, as its value type, in request order:
    /// `client.sync_read_reg(PRESENT_POSITION, &[1, 2])` gives each servo's `i32`.
    pub fn sync_read_reg<V: RegValue>(&mut self, reg: Reg<V>, ids: &[u8]) -> SyncValues<V> {
        Ok(self.sync_read(reg.address(), reg.len(), ids)?.values(reg).collect())
    }
    /// As [`Self::sync_read_reg`], with all replies in one combined status packet.
    pub fn fast_sync_read_reg<V: RegValue>(&mut self, reg: Reg<V>, ids: &[u8]) -> SyncValues<V> {
        Ok(self.fast_sync_read(reg.address(), reg.len(), ids)?.values(reg).collect())
    }
    /// One item written to many servos as its value type, `(id, value)` each:
    /// `client.sync_write_reg(GOAL_POSITION, &[(1, 2048), (2, 1024)])`.
    pub fn sync_write_reg<V: RegValue>(
        &mut self,
        reg: Reg<V>,
        writes: &[(u8, V)],
    ) -> Result<(), DriverError> {
        self.run(&SyncWrite::of(reg, writes))
    }
    /// Each entry's bytes (its own address and length) from its servo.
    pub fn bulk_read(&mut self, reads: &[BulkReadEntry]) -> Result<Vec<BulkReadReply>, DriverError> {
        self.run(&BulkRead { reads })
    }
    /// Each entry's bytes written at its own address on its servo, in one packet.
    pub fn bulk_write(&mut self, writes: &[BulkWriteEntry<'_>]) -> Result<(), DriverError> {
        self.run(&BulkWrite { writes })
    }
    /// As [`Self::bulk_read`], with all replies in one combined status packet.
    pub fn fast_bulk_read(&mut self, reads: &[BulkReadEntry]) -> Result<Vec<BulkReadReply>, DriverError> {
        self.run(&FastBulkRead { reads })
    }
}
