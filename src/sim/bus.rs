//! The in-process bus: virtual servos behind a [`Transport`] on a virtual clock.
//!
//! Timing is the wire's: every byte costs 10 bits at the bus baud. An instruction the
//! host writes reaches the servos when its last byte has crossed the line; each reply
//! starts after the servo's Return Delay Time (and after the previous reply, for sync
//! and bulk reads) and its bytes arrive one byte time apart. [`SimBus::read`] hands
//! over what has arrived by the deadline and moves the clock; tests never sleep.
//!
//! The servos' physics and the [`Plant`] step with the virtual clock in fixed steps.

use std::collections::VecDeque;
use std::time::Duration;

use super::faults::{FaultInjector, TimedFault};
use super::plant::{NoLoad, Plant, SpoolState};
use super::servo::{Addressed, Answer, VirtualServo};
use super::SimError;
use crate::bus::{Instant, Transport, TransportError};
use crate::dynamixel::device::{self, BulkReadEntry, DeviceRequest, RequestError, SyncWriteEntries};
use crate::dynamixel::packet::{self, Decode, FastBlock, BROADCAST_ID};
use crate::dynamixel::Protocol::{self, V1, V2};

/// Servos set to Protocol Type 1 hear the line through their own decoder.
mod protocol1;

/// Physics step (ns): 0.5 ms.
pub const PHYSICS_STEP_NS: u64 = 500_000;
/// A gap longer than this between bytes of an instruction makes servos drop it.
const INTER_BYTE_TIMEOUT_NS: u64 = 1_500_000;

#[derive(Clone, Copy, Debug)]
struct Chunk {
    /// Index of the chunk's first byte in `rx`, and one past its last.
    origin: usize,
    end: usize,
    /// When the chunk starts on the wire: byte `origin + k` arrives at
    /// `start_ns + (k + 1) * byte_ns`.
    start_ns: u64,
    byte_ns: u64,
}

impl Chunk {
    fn arrival_ns(&self, index: usize) -> u64 {
        self.start_ns + (index - self.origin + 1) as u64 * self.byte_ns
    }

    fn last_arrival_ns(&self) -> u64 {
        self.arrival_ns(self.end - 1)
    }

    /// One past the last index that has arrived by `t_ns`.
    fn arrived_end(&self, t_ns: u64) -> usize {
        let n = if t_ns <= self.start_ns { 0 } else { ((t_ns - self.start_ns) / self.byte_ns) as usize };
        (self.origin + n).min(self.end)
    }
}

/// A bus of virtual servos.
pub struct SimBus {
    name: String,
    baud: u32,
    now_ns: u64,
    physics_ns: u64,
    servos: Vec<VirtualServo>,
    plant: Box<dyn Plant>,
    faults: FaultInjector,
    answer_crc_errors: bool,
    processing_ns: u64,
    // Host to servos.
    line: Vec<u8>,
    /// The same bytes as seen by servos on Protocol 1.0.
    line1: Vec<u8>,
    line_last_ns: u64,
    line_free_ns: u64,
    params: Vec<u8>,
    // Servos to host.
    rx: Vec<u8>,
    rx_head: usize,
    chunks: VecDeque<Chunk>,
    // Scratch.
    reply: Vec<u8>,
    data: Vec<u8>,
    spools: Vec<SpoolState>,
    torques: Vec<f64>,
    due: Vec<TimedFault>,
    packets_heard: u64,
    /// Packets decoded per instruction code: `[code][0]` addressed to one ID, `[code][1]`
    /// broadcast.
    heard_by_instruction: Box<[[u64; 2]; 256]>,
}

impl std::fmt::Debug for SimBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimBus")
            .field("baud", &self.baud)
            .field("now_ns", &self.now_ns)
            .field("servos", &self.servos.iter().map(|s| s.id()).collect::<Vec<_>>())
            .finish()
    }
}

impl SimBus {
    /// An empty bus at `baud`, with nothing attached to the spools.
    pub fn new(baud: u32) -> Self {
        SimBus {
            name: "sim".to_string(),
            baud,
            now_ns: 0,
            physics_ns: 0,
            servos: Vec::new(),
            plant: Box::new(NoLoad),
            faults: FaultInjector::default(),
            answer_crc_errors: false,
            processing_ns: 0,
            line: Vec::with_capacity(256),
            line1: Vec::new(),
            line_last_ns: 0,
            line_free_ns: 0,
            params: Vec::with_capacity(256),
            rx: Vec::with_capacity(1024),
            rx_head: 0,
            chunks: VecDeque::new(),
            reply: Vec::with_capacity(256),
            data: Vec::with_capacity(256),
            spools: Vec::new(),
            torques: Vec::new(),
            due: Vec::new(),
            packets_heard: 0,
            heard_by_instruction: Box::new([[0; 2]; 256]),
        }
    }

    /// A bus at `baud` with one `model` servo per ID in `ids`, each set to listen at
    /// `baud` (factory-fresh servos listen at 57600), all else as shipped (Return Delay
    /// Time 250 = 500 µs).
    pub fn with_servos(
        baud: u32,
        model: crate::dynamixel::control_table::Model,
        ids: impl IntoIterator<Item = u8>,
    ) -> Result<SimBus, SimError> {
        let code = crate::dynamixel::control_table::baud_code(baud).ok_or_else(|| SimError::Invalid {
            path: "sim bus".into(),
            message: format!("{baud} bit/s is not a Dynamixel baud rate"),
        })?;
        let mut bus = SimBus::new(baud);
        for id in ids {
            let mut servo = VirtualServo::new(model, id);
            servo.configure("baud_rate", i64::from(code)).map_err(|e| SimError::Invalid {
                path: "sim bus".into(),
                message: format!("servo {id}: {e}"),
            })?;
            bus.add_servo(servo)?;
        }
        Ok(bus)
    }

    /// Adds a servo; its ID must be free.
    pub fn add_servo(&mut self, servo: VirtualServo) -> Result<(), SimError> {
        if self.servos.iter().any(|s| s.id() == servo.id()) {
            return Err(SimError::DuplicateId { id: servo.id() });
        }
        self.servos.push(servo);
        self.servos.sort_by_key(|s| s.id());
        Ok(())
    }

    /// Puts `plant` behind the spools.
    pub fn set_plant(&mut self, plant: Box<dyn Plant>) {
        self.plant = plant;
    }

    /// The plant behind the spools.
    pub fn plant(&self) -> &dyn Plant {
        self.plant.as_ref()
    }

    /// The plant behind the spools, to change.
    pub fn plant_mut(&mut self) -> &mut dyn Plant {
        self.plant.as_mut()
    }

    /// Replaces the fault injector.
    pub fn set_faults(&mut self, faults: FaultInjector) {
        self.faults = faults;
    }

    /// The fault injector.
    pub fn faults(&self) -> &FaultInjector {
        &self.faults
    }

    /// The fault injector, to add faults while running.
    pub fn faults_mut(&mut self) -> &mut FaultInjector {
        &mut self.faults
    }

    /// Whether servos answer a packet that fails its CRC with a CRC error status
    /// (real firmware's behaviour is undocumented; the default is to stay silent).
    pub fn set_answer_crc_errors(&mut self, answer: bool) {
        self.answer_crc_errors = answer;
    }

    /// Per-reply firmware turnaround added to every Return Delay Time.
    pub fn set_processing_latency(&mut self, latency: Duration) {
        self.processing_ns = latency.as_nanos() as u64;
    }

    /// The servo whose ID is `id` now (hidden state included).
    pub fn servo(&self, id: u8) -> Option<&VirtualServo> {
        self.servos.iter().find(|s| s.id() == id)
    }

    /// The servo whose ID is `id` now, to change.
    pub fn servo_mut(&mut self, id: u8) -> Option<&mut VirtualServo> {
        self.servos.iter_mut().find(|s| s.id() == id)
    }

    /// Every servo on the bus.
    pub fn servos(&self) -> &[VirtualServo] {
        &self.servos
    }

    /// Instruction packets the servos have decoded so far.
    pub fn packets_heard(&self) -> u64 {
        self.packets_heard
    }

    /// Instruction packets with code `instruction` the servos have decoded so far, sent to
    /// one ID or, with `broadcast`, to all: what a host asked of the bus.
    pub fn instructions_heard(&self, instruction: u8, broadcast: bool) -> u64 {
        self.heard_by_instruction[usize::from(instruction)][usize::from(broadcast)]
    }

    /// Simulated time of the physics (may run ahead of [`Transport::now`] while an
    /// instruction is still on the wire).
    pub fn physics_time(&self) -> Duration {
        Duration::from_nanos(self.physics_ns)
    }

    /// Moves the clock forward to `t` (never back), stepping the physics.
    pub fn advance_to(&mut self, t: Instant) {
        let t = t.0.as_nanos() as u64;
        if t > self.now_ns {
            self.now_ns = t;
        }
        self.run_physics_until(self.now_ns);
    }

    /// Moves every byte still on its way to the host into `out`, whatever its arrival
    /// time, and returns when the last of them arrives (for the pty server, which
    /// paces them on the wall clock itself).
    pub fn take_output(&mut self, out: &mut Vec<u8>) -> Option<Instant> {
        let last = self.chunks.back().map(|c| c.last_arrival_ns());
        out.extend_from_slice(&self.rx[self.rx_head..]);
        self.rx.clear();
        self.rx_head = 0;
        self.chunks.clear();
        last.map(|ns| Instant(Duration::from_nanos(ns)))
    }

    /// When the next unread byte arrives, if one is on its way.
    pub fn next_arrival(&self) -> Option<Instant> {
        self.chunks.front().map(|c| Instant(Duration::from_nanos(c.arrival_ns(self.rx_head.max(c.origin)))))
    }

    /// Runs one physics step regardless of the clock (for benchmarks).
    pub fn step_physics(&mut self) {
        self.physics_step();
        self.now_ns = self.now_ns.max(self.physics_ns);
    }

    fn run_physics_until(&mut self, t_ns: u64) {
        while self.physics_ns + PHYSICS_STEP_NS <= t_ns {
            self.physics_step();
        }
    }

    fn physics_step(&mut self) {
        let dt = PHYSICS_STEP_NS as f64 * 1e-9;
        self.physics_ns += PHYSICS_STEP_NS;
        let t_s = self.physics_ns as f64 * 1e-9;
        if self.faults.next_due_s().is_some_and(|due| due <= t_s) {
            self.apply_due_faults(t_s);
        }
        self.spools.clear();
        self.spools.extend(self.servos.iter().map(|s| SpoolState {
            id: s.id(),
            angle_rad: s.spool_angle_rad(),
            velocity_rad_s: s.spool_velocity_rad_s(),
        }));
        self.torques.clear();
        self.torques.resize(self.servos.len(), 0.0);
        self.plant.step(dt, &self.spools, &mut self.torques);
        for (servo, &torque) in self.servos.iter_mut().zip(&self.torques) {
            servo.step(dt, torque);
        }
    }

    fn apply_due_faults(&mut self, t_s: f64) {
        let mut due = std::mem::take(&mut self.due);
        due.clear();
        self.faults.due(t_s, &mut due);
        for fault in &due {
            match *fault {
                TimedFault::Overheat { id, heating_factor } => {
                    if let Some(s) = self.servo_mut(id) {
                        s.set_heating_factor(heating_factor);
                    }
                }
                TimedFault::StalledSpool { id } => {
                    if let Some(s) = self.servo_mut(id) {
                        s.set_spool_locked(true);
                    }
                }
                TimedFault::SupplyVoltage { id, volts } => {
                    if let Some(s) = self.servo_mut(id) {
                        s.set_supply_voltage(volts);
                    }
                }
                TimedFault::TendonSnap { id } => {
                    self.plant.snap_tendon(id);
                }
            }
        }
        self.due = due;
    }

    fn byte_ns(&self) -> u64 {
        10_000_000_000 / u64::from(self.baud.max(1))
    }

    /// Bytes after `rx_head` that have arrived by `t_ns`.
    fn arrived_by(&self, t_ns: u64) -> usize {
        let mut end = self.rx_head;
        for c in &self.chunks {
            let e = c.arrived_end(t_ns);
            end = end.max(e);
            if e < c.end {
                break;
            }
        }
        end - self.rx_head
    }

    /// Drops `n` read bytes from the front of the input.
    fn consume(&mut self, n: usize) {
        self.rx_head += n;
        while self.chunks.front().is_some_and(|c| c.end <= self.rx_head) {
            self.chunks.pop_front();
        }
        if self.chunks.is_empty() {
            self.rx.clear();
            self.rx_head = 0;
        }
    }

    /// Queues `self.reply` to start at `start_ns`; returns when it ends as sent
    /// (the next reply of a chain follows it, whatever a fault did to it).
    fn queue_reply(&mut self, start_ns: u64) -> u64 {
        let byte_ns = self.byte_ns();
        let sent_end = start_ns + self.reply.len() as u64 * byte_ns;
        let extra = if self.faults.touches_wire() { self.faults.mangle_reply(&mut self.reply) } else { 0 };
        if !self.reply.is_empty() {
            let origin = self.rx.len();
            self.rx.extend_from_slice(&self.reply);
            let chunk = Chunk { origin, end: self.rx.len(), start_ns: start_ns + extra, byte_ns };
            self.line_free_ns = self.line_free_ns.max(chunk.last_arrival_ns());
            self.chunks.push_back(chunk);
        }
        self.line_free_ns = self.line_free_ns.max(sent_end);
        sent_end
    }

    /// Index of the servo that answers `protocol` packets to `id` at this bus's baud.
    fn hearing(&self, id: u8, protocol: Protocol) -> Option<usize> {
        self.servos.iter().position(|s| s.id() == id && s.listens(self.baud, protocol))
    }

    /// Index of the servo that answers a read from `id`: hearing it, not silenced by a
    /// fault, at Status Return Level 1 or more.
    fn answering(&self, id: u8, protocol: Protocol) -> Option<usize> {
        self.hearing(id, protocol)
            .filter(|&k| !self.faults.is_silent(id) && self.servos[k].status_return_level() >= 1)
    }

    /// Decodes and executes every whole packet on the line, each at the time its last
    /// byte arrived. `first_ns` is when byte `self.line[old_len]` finished arriving
    /// minus one byte time, with `old_len` bytes already there before this write.
    fn process_line(&mut self, old_len: usize, start_ns: u64) {
        let byte_ns = self.byte_ns();
        let mut pos = 0;
        loop {
            let mut params = std::mem::take(&mut self.params);
            let decoded = packet::decode(&self.line[pos..], &mut params);
            match decoded {
                Decode::Packet(info) => {
                    let last = pos + info.consumed - 1;
                    let end_ns = start_ns + (last + 1).saturating_sub(old_len) as u64 * byte_ns;
                    pos += info.consumed;
                    if info.instruction != packet::STATUS {
                        self.execute_packet(info.id, info.instruction, &params, end_ns);
                    }
                    self.params = params;
                }
                Decode::BadCrc { consumed, id, .. } => {
                    self.params = params;
                    if self.answer_crc_errors && id != BROADCAST_ID {
                        let end_ns = start_ns + (pos + consumed).saturating_sub(old_len) as u64 * byte_ns;
                        self.answer_crc_error(V2, id, end_ns);
                    }
                    pos += consumed;
                }
                Decode::Incomplete { garbage } => {
                    self.params = params;
                    pos += garbage;
                    break;
                }
            }
        }
        self.line.drain(..pos);
    }

    /// Answers a packet to `id` that failed its CRC (checksum, in 1.0).
    fn answer_crc_error(&mut self, protocol: Protocol, id: u8, end_ns: u64) {
        let Some(k) = self.hearing(id, protocol) else { return };
        let s = &self.servos[k];
        if self.faults.is_silent(id) || s.status_return_level() < 2 {
            return;
        }
        let status = Status {
            id,
            request: None,
            error: device::status::CRC | s.alert(),
            hardware_error_status: s.hardware_error_status(),
            data: &[],
        };
        let start = end_ns + s.return_delay_ns() + self.processing_ns;
        status.encode(protocol, &mut self.reply);
        self.queue_reply(start);
    }

    /// A whole `protocol` packet of `instruction` to `id` has arrived at `end_ns`: the
    /// physics catch up with it and the servos listening for that protocol note it.
    fn hear_packet(&mut self, protocol: Protocol, id: u8, instruction: u8, end_ns: u64) {
        self.packets_heard += 1;
        self.heard_by_instruction[usize::from(instruction)][usize::from(id == BROADCAST_ID)] += 1;
        self.run_physics_until(end_ns);
        let baud = self.baud;
        for s in self.servos.iter_mut().filter(|s| s.listens(baud, protocol)) {
            s.heard_packet();
        }
    }

    fn execute_packet(&mut self, id: u8, instruction: u8, params: &[u8], end_ns: u64) {
        self.hear_packet(V2, id, instruction, end_ns);
        let request = DeviceRequest::decode(instruction, params);
        if id == BROADCAST_ID {
            if let Ok(request) = request {
                self.execute_broadcast(&request, end_ns);
            }
            return;
        }
        self.execute_addressed(V2, id, &request, end_ns);
    }

    /// Executes a `protocol` request addressed to `id`, or refuses it when it did not
    /// decode, and queues the answer of the servos with that ID.
    fn execute_addressed(
        &mut self,
        protocol: Protocol,
        id: u8,
        request: &Result<DeviceRequest<'_>, RequestError>,
        end_ns: u64,
    ) {
        let baud = self.baud;
        // Servos that carry `id` as their Secondary ID act silently.
        if let Ok(request) = request {
            for k in 0..self.servos.len() {
                let s = &self.servos[k];
                if s.id() != id && s.secondary_id() == Some(id) && s.listens(baud, protocol) {
                    self.data.clear();
                    let mut data = std::mem::take(&mut self.data);
                    self.servos[k].execute(request, Addressed::Secondary, &mut data);
                    self.data = data;
                }
            }
        }
        // Usually one servo; two with one ID (a classic after unboxing) both execute
        // and answer at once, and their bytes collide on the wire.
        let mut collided: Option<Vec<u8>> = None;
        let mut start_ns = None;
        for k in 0..self.servos.len() {
            if self.servos[k].id() != id || !self.servos[k].listens(baud, protocol) {
                continue;
            }
            // Taken before executing: a reboot or reset answers with the old settings.
            let delay = self.servos[k].return_delay_ns();
            let hardware_before = self.servos[k].hardware_error_status();
            self.data.clear();
            let mut data = std::mem::take(&mut self.data);
            let answer = match request {
                Ok(request) => self.servos[k].execute(request, Addressed::Own, &mut data),
                Err(e) => self.servos[k].refuse(e.status_error()),
            };
            if let (Answer::Status(error), false) = (answer, self.faults.is_silent(id)) {
                let status = Status {
                    id,
                    request: request.as_ref().ok(),
                    error,
                    hardware_error_status: hardware_before | self.servos[k].hardware_error_status(),
                    data: &data,
                };
                status.encode(protocol, &mut self.reply);
                start_ns.get_or_insert(end_ns + delay + self.processing_ns);
                collided = Some(match collided.take() {
                    None => self.reply.clone(),
                    Some(other) => collide(&other, &self.reply),
                });
            }
            self.data = data;
        }
        if let (Some(bytes), Some(start)) = (collided, start_ns) {
            self.reply = bytes;
            self.queue_reply(start);
        }
    }

    fn execute_broadcast(&mut self, request: &DeviceRequest<'_>, end_ns: u64) {
        let baud = self.baud;
        match *request {
            DeviceRequest::Ping => {
                // IDs can have changed since the servos were added; answer in ID order.
                self.servos.sort_by_key(|s| s.id());
                let mut t = end_ns;
                // Servos sharing an ID answer in the same slot: their replies collide.
                let mut pending: Option<(u8, Vec<u8>, u64)> = None;
                for k in 0..self.servos.len() {
                    let s = &self.servos[k];
                    if !s.listens(baud, V2) || self.faults.is_silent(s.id()) {
                        continue;
                    }
                    let model = s.model().number().to_le_bytes();
                    let mut reply = Vec::with_capacity(14);
                    packet::encode_status(
                        s.id(),
                        s.alert(),
                        &[model[0], model[1], s.firmware_version()],
                        &mut reply,
                    );
                    let delay = s.return_delay_ns();
                    let id = s.id();
                    match pending.take() {
                        Some((pid, previous, start)) if pid == id => {
                            pending = Some((id, collide(&previous, &reply), start));
                        }
                        Some((_, previous, start)) => {
                            self.reply = previous;
                            t = self.queue_reply(start.max(t));
                            pending = Some((id, reply, end_ns + delay + self.processing_ns));
                        }
                        None => pending = Some((id, reply, end_ns + delay + self.processing_ns)),
                    }
                }
                if let Some((_, previous, start)) = pending {
                    self.reply = previous;
                    self.queue_reply(start.max(t));
                }
            }
            DeviceRequest::SyncRead { address, length, ids } => {
                let entries = ids.iter().map(|&id| BulkReadEntry { id, address, length });
                self.chain_replies(V2, entries, end_ns);
            }
            DeviceRequest::BulkRead { entries } => self.chain_replies(V2, entries.iter(), end_ns),
            DeviceRequest::FastSyncRead { address, length, ids } => {
                let entries: Vec<(u8, u16, u16)> = ids.iter().map(|&id| (id, address, length)).collect();
                self.fast_reply(&entries, end_ns);
            }
            DeviceRequest::FastBulkRead { entries } => {
                let entries: Vec<(u8, u16, u16)> =
                    entries.iter().map(|e| (e.id, e.address, e.length)).collect();
                self.fast_reply(&entries, end_ns);
            }
            DeviceRequest::SyncWrite { address, entries, .. } => self.sync_write(V2, address, entries),
            DeviceRequest::BulkWrite { entries } => {
                for e in entries.iter() {
                    if let Some(k) = self.hearing(e.id, V2) {
                        let _ = self.servos[k].write(e.address, e.data, false);
                    }
                }
            }
            _ => self.execute_on_all(V2, request),
        }
    }

    /// A broadcast Sync Write: each listed servo hearing `protocol` writes its bytes.
    fn sync_write(&mut self, protocol: Protocol, address: u16, entries: SyncWriteEntries<'_>) {
        for (id, data) in entries.iter() {
            if let Some(k) = self.hearing(id, protocol) {
                let _ = self.servos[k].write(address, data, false);
            }
        }
    }

    /// A broadcast every servo hearing `protocol` executes and none answers.
    fn execute_on_all(&mut self, protocol: Protocol, request: &DeviceRequest<'_>) {
        let baud = self.baud;
        let mut data = std::mem::take(&mut self.data);
        for s in self.servos.iter_mut().filter(|s| s.listens(baud, protocol)) {
            data.clear();
            s.execute(request, Addressed::Broadcast, &mut data);
        }
        self.data = data;
    }

    /// The replies to a Sync/Bulk Read, each listed servo after the one before, the
    /// first after the instruction ended at `end_ns`.
    fn chain_replies(
        &mut self,
        protocol: Protocol,
        entries: impl Iterator<Item = BulkReadEntry>,
        end_ns: u64,
    ) {
        let mut t = end_ns;
        for entry in entries {
            match self.chain_reply(protocol, entry, t) {
                Some(end) => t = end,
                None => break,
            }
        }
    }

    /// One servo's reply in a Sync/Bulk Read chain, after its predecessor ended at
    /// `after_ns`. `None` when it does not answer (which silences the rest).
    fn chain_reply(&mut self, protocol: Protocol, entry: BulkReadEntry, after_ns: u64) -> Option<u64> {
        let BulkReadEntry { id, address, length } = entry;
        let k = self.answering(id, protocol)?;
        self.data.clear();
        let mut data = std::mem::take(&mut self.data);
        let error = match self.servos[k].read_into(address, length, &mut data) {
            Ok(()) => 0,
            Err(e) => {
                data.clear();
                e
            }
        } | self.servos[k].alert();
        let s = &self.servos[k];
        let status = Status {
            id,
            request: Some(&DeviceRequest::Read { address, length }),
            error,
            hardware_error_status: s.hardware_error_status(),
            data: &data,
        };
        status.encode(protocol, &mut self.reply);
        self.data = data;
        let start = after_ns + s.return_delay_ns() + self.processing_ns;
        Some(self.queue_reply(start))
    }

    /// The combined Fast Sync/Bulk Read reply, cut short where a servo is missing.
    fn fast_reply(&mut self, entries: &[(u8, u16, u16)], end_ns: u64) {
        let mut data = std::mem::take(&mut self.data);
        data.clear();
        let mut spans = Vec::with_capacity(entries.len());
        let mut errors = Vec::with_capacity(entries.len());
        let mut present = entries.len();
        let mut first_delay = None;
        for (i, &(id, address, length)) in entries.iter().enumerate() {
            let start = data.len();
            let error = match self.answering(id, V2) {
                Some(k) if present == entries.len() => {
                    first_delay.get_or_insert(self.servos[k].return_delay_ns());
                    match self.servos[k].read_into(address, length, &mut data) {
                        Ok(()) => self.servos[k].alert(),
                        Err(e) => {
                            data.truncate(start);
                            data.resize(start + usize::from(length), 0);
                            e | self.servos[k].alert()
                        }
                    }
                }
                _ => {
                    present = present.min(i);
                    data.resize(start + usize::from(length), 0);
                    0
                }
            };
            spans.push((start, data.len()));
            errors.push(error);
        }
        if present > 0 {
            let blocks: Vec<FastBlock<'_>> = entries
                .iter()
                .zip(&spans)
                .zip(&errors)
                .map(|((&(id, _, _), &(a, b)), &error)| FastBlock { id, error, data: &data[a..b] })
                .collect();
            self.reply.clear();
            packet::encode_fast_status(&blocks, &mut self.reply);
            let keep = 8 + entries[..present].iter().map(|e| usize::from(e.2) + 4).sum::<usize>();
            self.reply.truncate(keep);
            let start = end_ns + first_delay.unwrap_or(0) + self.processing_ns;
            self.queue_reply(start);
        }
        self.data = data;
    }
}

/// One servo's answer, before a protocol frames it as a status packet.
struct Status<'a> {
    id: u8,
    /// What it answers; `None` for a refusal of a packet that did not decode.
    request: Option<&'a DeviceRequest<'a>>,
    /// The 2.0 error number, alert bit included.
    error: u8,
    /// Hardware Error Status before and after executing, together (the alert bit can
    /// come from either: a reboot answers as the servo was).
    hardware_error_status: u8,
    /// Read data, or Ping's model number and firmware version.
    data: &'a [u8],
}

impl Status<'_> {
    /// Encodes the answer into `reply` as `protocol` frames it.
    fn encode(&self, protocol: Protocol, reply: &mut Vec<u8>) {
        reply.clear();
        match protocol {
            V2 => {
                // A refusal carries no parameters.
                let data = if self.error & !device::status::ALERT != 0 { &[][..] } else { self.data };
                packet::encode_status(self.id, self.error, data, reply);
            }
            V1 => self.encode1(reply),
        }
    }
}

/// Two replies sent at once: a TTL bus line is low when either driver pulls it low,
/// so the host sees the bitwise AND (the longer reply's tail survives).
fn collide(a: &[u8], b: &[u8]) -> Vec<u8> {
    let (long, short) = if a.len() >= b.len() { (a, b) } else { (b, a) };
    let mut out = long.to_vec();
    for (o, s) in out.iter_mut().zip(short) {
        *o &= s;
    }
    out
}

impl Transport for SimBus {
    fn name(&self) -> &str {
        &self.name
    }

    fn baud_rate(&self) -> u32 {
        self.baud
    }

    fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError> {
        if baud == 0 {
            return Err(TransportError::UnsupportedBaud { port: self.name.clone(), baud });
        }
        self.baud = baud;
        // Whatever was half-received at the old rate is noise now.
        self.line.clear();
        self.line1.clear();
        Ok(())
    }

    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        if bytes.is_empty() {
            return Ok(());
        }
        let start_ns = self.now_ns.max(self.line_free_ns);
        if start_ns.saturating_sub(self.line_last_ns) > INTER_BYTE_TIMEOUT_NS {
            self.line.clear();
            self.line1.clear();
        }
        let old_len = self.line.len();
        self.line.extend_from_slice(bytes);
        if self.faults.touches_wire() {
            let (faults, line) = (&mut self.faults, &mut self.line);
            faults.mangle_request(&mut line[old_len..]);
        }
        let end_ns = start_ns + bytes.len() as u64 * self.byte_ns();
        self.line_last_ns = end_ns;
        self.line_free_ns = end_ns;
        let old_len1 = self.line1.len();
        let hears_v1 = self.hears_protocol1();
        if hears_v1 {
            let (line, line1) = (&self.line, &mut self.line1);
            line1.extend_from_slice(&line[old_len..]);
        }
        self.process_line(old_len, start_ns);
        if hears_v1 {
            self.process_line1(old_len1, start_ns);
        }
        Ok(())
    }

    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        if buf.is_empty() {
            return Ok(0);
        }
        let deadline_ns = deadline.0.as_nanos() as u64;
        let mut avail = self.arrived_by(self.now_ns);
        if avail == 0 {
            let next =
                self.chunks.front().map(|c| (c.arrival_ns(self.rx_head.max(c.origin)), c.last_arrival_ns()));
            match next {
                Some((first, last)) if first <= deadline_ns => {
                    // Wait as a USB adapter would: until the packet is in, or the deadline.
                    let until = last.min(deadline_ns).max(self.now_ns);
                    self.now_ns = until;
                    avail = self.arrived_by(until);
                }
                _ => {
                    self.now_ns = self.now_ns.max(deadline_ns);
                    self.run_physics_until(self.now_ns);
                    return Ok(0);
                }
            }
        }
        self.run_physics_until(self.now_ns);
        let n = avail.min(buf.len());
        buf[..n].copy_from_slice(&self.rx[self.rx_head..self.rx_head + n]);
        self.consume(n);
        Ok(n)
    }

    fn discard_input(&mut self) -> Result<(), TransportError> {
        let n = self.arrived_by(self.now_ns);
        self.consume(n);
        Ok(())
    }

    fn now(&self) -> Instant {
        Instant(Duration::from_nanos(self.now_ns))
    }

    fn sleep(&mut self, duration: Duration) {
        self.now_ns += duration.as_nanos() as u64;
        self.run_physics_until(self.now_ns);
    }
}
