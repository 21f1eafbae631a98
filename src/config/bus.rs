//! A servo configuration against a live bus: what differs ([`diff`]), putting it on the
//! servos with every register read back ([`apply`]), and reading one off a bus ([`pull`]).
//! Generic over [`Transport`], so the simulator runs the same code as a serial port.
//!
//! Apply works servo by servo and writes only registers that differ (EEPROM wears). Torque
//! goes off only when an EEPROM item must change, and comes back as it was. A servo that
//! refuses a write gets its earlier writes undone; by default the whole run then stops and
//! the servos already applied are put back too, so a refusal leaves the bus as it was.
//! ID and baud changes have their own guarded steps: an ID never moves onto an ID that
//! answers, and a new baud counts only once the servo answers a ping at it.

use std::collections::HashMap;
use std::ops::RangeInclusive;
use std::time::Duration;

use super::models::{baud_code, baud_from_code, find_model, find_model_number, MODELS};
use super::registers::{describe, register_writes, CONFIG_REGISTERS};
use super::{diff_registers, servo_config_from_registers, ConfigError, RegisterDiff, ServoConfig};
use super::{ServoBusError, ServoConfigFile, StatusReturnLevel};
use crate::bus::Transport;
use crate::dynamixel::control_table::{
    Area, Item, RegValue, BAUD_RATE, ID, PROFILE_VELOCITY, STATUS_RETURN_LEVEL, TORQUE_ENABLE,
};
use crate::dynamixel::status::StatusError;
use crate::dynamixel::{Client, DriverError};

/// First and one-past-last address of the block holding every configuration register.
const BLOCK_START: u16 = ID.address();
const BLOCK_END: u16 = PROFILE_VELOCITY.end();

/// Time a servo takes to come back after an EEPROM write of its ID or baud rate.
const SETTLE: Duration = Duration::from_millis(20);

/// Raw register values of one servo, by register name.
pub type RegisterValues = HashMap<&'static str, u32>;

/// Reads every configuration register (and Torque Enable) of `id` in one Read.
pub fn read_registers<T: Transport>(client: &mut Client<T>, id: u8) -> Result<RegisterValues, ConfigError> {
    let reply = client
        .read_bytes(id, BLOCK_START, BLOCK_END - BLOCK_START)
        .map_err(ServoBusError::of(id, "reading the configuration registers"))?;
    let block = reply.value;
    let mut values = RegisterValues::new();
    for r in CONFIG_REGISTERS.iter().chain([&TORQUE_ENABLE.item(), &STATUS_RETURN_LEVEL.item()]) {
        let at = usize::from(r.address - BLOCK_START);
        let Some(bytes) = block.get(at..at + usize::from(r.size)) else {
            return Err(ConfigError::MissingRegister { id, register: r.name });
        };
        values.insert(r.name, u32::from_bytes(bytes));
    }
    Ok(values)
}

/// How a configured servo was found on the bus.
#[derive(Clone, Debug, PartialEq)]
pub enum Presence {
    /// It answered, with the configured model.
    Found {
        /// The model number it reported.
        model_number: u16,
        /// Its firmware version (`None` in Protocol 1.0).
        firmware_version: Option<u8>,
    },
    /// Nothing answered at its ID (at the port's baud).
    Missing,
    /// Something else answers at its ID.
    WrongModel {
        /// The configured model's name.
        expected: String,
        /// The model number that answered, if known.
        found_model_number: Option<u16>,
    },
}

fn find_servo<T: Transport>(client: &mut Client<T>, servo: &ServoConfig) -> Result<Presence, ConfigError> {
    let limits = model_of(servo)?;
    match client.ping(servo.id) {
        Ok(reply) if reply.model_number == Some(limits.model_number) => Ok(Presence::Found {
            model_number: limits.model_number,
            firmware_version: reply.firmware_version,
        }),
        Ok(reply) => {
            Ok(Presence::WrongModel { expected: servo.model.clone(), found_model_number: reply.model_number })
        }
        Err(DriverError::NoReply { .. }) => Ok(Presence::Missing),
        Err(source) => Err(ServoBusError { id: servo.id, action: "pinging", source }.into()),
    }
}

fn model_of(servo: &ServoConfig) -> Result<&'static super::models::ModelLimits, ConfigError> {
    find_model(&*MODELS, &servo.model).ok_or_else(|| ConfigError::Invalid {
        path: "(servo configuration)".into(),
        id: servo.id,
        field: "model",
        reason: format!("unknown model `{}`", servo.model),
    })
}

/// The registers in which a servo present on the bus differs from its configuration,
/// including the baud rate (the file's against the port's, where the servo answered).
fn differences(
    servo: &ServoConfig,
    values: &RegisterValues,
    port_baud: u32,
) -> Result<Vec<RegisterDiff>, ConfigError> {
    let mut diffs = diff_registers(servo, &|name| values.get(name).copied())?;
    if servo.baud != port_baud {
        let limits = model_of(servo)?;
        let wanted = u32::from(baud_code(limits, servo.baud).unwrap_or(u8::MAX));
        let actual = values.get(BAUD_RATE.name()).copied();
        diffs.insert(
            0,
            RegisterDiff {
                register: BAUD_RATE.item(),
                wanted_raw: wanted,
                actual_raw: actual,
                wanted_shown: describe(BAUD_RATE.item(), wanted, limits, false),
                actual_shown: actual
                    .map_or("not read".into(), |a| describe(BAUD_RATE.item(), a, limits, false)),
            },
        );
    }
    Ok(diffs)
}

/// One servo of a diff.
#[derive(Clone, Debug, PartialEq)]
pub struct ServoDiff {
    /// The servo ID.
    pub id: u8,
    /// Whether it answered, and as what.
    pub presence: Presence,
    /// Registers that differ (empty when the servo is as configured or was not found).
    pub registers: Vec<RegisterDiff>,
}

impl ServoDiff {
    /// As configured: present, right model, no register differs.
    pub fn matches(&self) -> bool {
        matches!(self.presence, Presence::Found { .. }) && self.registers.is_empty()
    }
}

/// Compares every servo of `file` with the bus, register by register. Writes nothing.
pub fn diff<T: Transport>(
    client: &mut Client<T>,
    file: &ServoConfigFile,
) -> Result<Vec<ServoDiff>, ConfigError> {
    let port_baud = client.transport().baud_rate();
    let mut out = Vec::with_capacity(file.servos.len());
    for servo in &file.servos {
        let presence = find_servo(client, servo)?;
        let registers = match presence {
            Presence::Found { .. } => differences(servo, &read_registers(client, servo.id)?, port_baud)?,
            _ => Vec::new(),
        };
        out.push(ServoDiff { id: servo.id, presence, registers });
    }
    Ok(out)
}

/// How to apply.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ApplyOptions {
    /// Report what would be written; write nothing.
    pub dry_run: bool,
    /// On a refusal, go on with the other servos (the refusing one is still restored);
    /// by default the run stops and every servo already changed is put back.
    pub keep_going: bool,
    /// ID changes `(from, to)` done first, each refused if `to` already answers.
    pub id_changes: Vec<(u8, u8)>,
}

/// One register write that was done (or would be, in a dry run).
#[derive(Clone, Debug, PartialEq)]
pub struct WriteDone {
    /// The item written.
    pub register: Item,
    /// The value before, raw.
    pub before_raw: u32,
    /// The value written, raw.
    pub raw: u32,
    /// The value before, with its unit.
    pub before_shown: String,
    /// The value written, with its unit.
    pub shown: String,
}

/// What happened to one servo.
#[derive(Clone, Debug, PartialEq)]
pub enum ServoOutcome {
    /// Every differing register written and read back equal (empty: nothing differed).
    Applied {
        /// The writes, in order.
        writes: Vec<WriteDone>,
    },
    /// Dry run: these writes would be made.
    WouldWrite {
        /// The writes, in order.
        writes: Vec<WriteDone>,
    },
    /// The servo refused (or did not confirm) a write; `restored` lists the earlier writes
    /// undone, `not_restored` those that could not be.
    Refused {
        /// The item refused.
        register: &'static str,
        /// The value refused, raw.
        raw: u32,
        /// The value refused, with its unit.
        shown: String,
        /// The refusal, as text.
        error: String,
        /// The servo's error number, when it answered with one (`None`: it did not answer,
        /// or the exchange failed otherwise).
        status: Option<StatusError>,
        /// The items put back to their earlier values.
        restored: Vec<&'static str>,
        /// The items that could not be put back.
        not_restored: Vec<&'static str>,
    },
    /// Written, but reading back disagrees.
    VerifyFailed {
        /// The items whose read-back differs.
        mismatches: Vec<RegisterDiff>,
    },
    /// Put back to its previous values because another servo refused.
    RolledBack {
        /// How many writes were undone.
        writes_undone: usize,
        /// The items that could not be put back.
        not_restored: Vec<&'static str>,
    },
    /// Not touched because an earlier servo refused.
    Skipped,
    /// Nothing answered at its ID.
    Missing,
    /// Something else answers at its ID.
    WrongModel {
        /// The configured model's name.
        expected: String,
        /// The model number that answered, if known.
        found_model_number: Option<u16>,
    },
}

/// The outcome of an ID or baud change.
#[derive(Clone, Debug, PartialEq)]
pub enum AddressChange {
    /// The servo now answers at its new ID.
    IdChanged {
        /// The old ID.
        from: u8,
        /// The new ID.
        to: u8,
    },
    /// Refused: the target ID already answers (two servos would share it).
    IdTaken {
        /// The old ID.
        from: u8,
        /// The ID asked for.
        to: u8,
        /// The model number of the servo already there, if known.
        model_number: Option<u16>,
    },
    /// Nothing answers at `from`.
    IdNotFound {
        /// The ID that did not answer.
        from: u8,
    },
    /// The servo wrote the new ID but does not answer at it.
    IdNotConfirmed {
        /// The old ID.
        from: u8,
        /// The ID written.
        to: u8,
        /// The failure at the new ID, as text.
        error: String,
    },
    /// The servo now answers at its new baud rate.
    BaudChanged {
        /// The servo ID.
        id: u8,
        /// The old rate, in bit/s.
        from: u32,
        /// The new rate, in bit/s.
        to: u32,
    },
    /// The servo did not answer at the new baud; `answers_at_old` says whether it still
    /// answers at the old one (the write did not take).
    BaudNotConfirmed {
        /// The servo ID.
        id: u8,
        /// The old rate, in bit/s.
        from: u32,
        /// The rate written, in bit/s.
        to: u32,
        /// Whether it still answers at the old rate.
        answers_at_old: bool,
    },
}

impl AddressChange {
    /// Whether the change took (the servo answers at its new ID or baud).
    pub fn ok(&self) -> bool {
        matches!(self, AddressChange::IdChanged { .. } | AddressChange::BaudChanged { .. })
    }
}

/// One servo of an apply.
#[derive(Clone, Debug, PartialEq)]
pub struct ServoApply {
    /// The servo ID.
    pub id: u8,
    /// What happened to it.
    pub outcome: ServoOutcome,
    /// Whether torque was on before, and whether it is on now.
    pub torque_before: Option<bool>,
    /// Whether torque is on after the apply (`None`: not read).
    pub torque_after: Option<bool>,
}

/// The outcome of [`apply`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ApplyReport {
    /// Whether nothing was written (a dry run).
    pub dry_run: bool,
    /// The ID changes, done first.
    pub address_changes: Vec<AddressChange>,
    /// Each configured servo's outcome, in file order.
    pub servos: Vec<ServoApply>,
    /// Baud changes, done after every servo's registers.
    pub baud_changes: Vec<AddressChange>,
}

impl ApplyReport {
    /// Everything asked was done and verified.
    pub fn ok(&self) -> bool {
        self.address_changes.iter().chain(&self.baud_changes).all(AddressChange::ok)
            && self
                .servos
                .iter()
                .all(|s| matches!(s.outcome, ServoOutcome::Applied { .. } | ServoOutcome::WouldWrite { .. }))
    }

    /// Registers actually written on the bus.
    pub fn writes_made(&self) -> usize {
        self.servos
            .iter()
            .map(|s| match &s.outcome {
                ServoOutcome::Applied { writes } => writes.len(),
                _ => 0,
            })
            .sum()
    }
}

/// The error number a servo answered with, if the failure was that answer.
fn status_of(e: &DriverError) -> Option<StatusError> {
    match e {
        DriverError::Status { error, .. } => Some(*error),
        _ => None,
    }
}

fn write_raw<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    register: Item,
    raw: u32,
) -> Result<(), DriverError> {
    let bytes = raw.to_le_bytes();
    client.write_bytes(id, register.address, &bytes[..usize::from(register.size)]).map(|_| ())
}

/// Writes back `done` in reverse order (torque must be off for EEPROM items); returns
/// (restored, not restored).
fn undo<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    done: &[WriteDone],
) -> (Vec<&'static str>, Vec<&'static str>) {
    let (mut restored, mut failed) = (Vec::new(), Vec::new());
    if done.iter().any(|w| w.register.area == Area::Eeprom) && client.write(id, TORQUE_ENABLE, 0).is_err() {
        failed.extend(done.iter().map(|w| w.register.name));
        return (restored, failed);
    }
    for w in done.iter().rev() {
        match write_raw(client, id, w.register, w.before_raw) {
            Ok(()) => restored.push(w.register.name),
            Err(_) => failed.push(w.register.name),
        }
    }
    (restored, failed)
}

/// Turns torque back on if it was on and is now off; returns the state read back.
fn restore_torque<T: Transport>(client: &mut Client<T>, id: u8, was_on: bool) -> Option<bool> {
    let now_on = client.read(id, TORQUE_ENABLE).ok().map(|r| r.value == 1);
    if was_on && now_on == Some(false) {
        let _ = client.write(id, TORQUE_ENABLE, 1);
        return client.read(id, TORQUE_ENABLE).ok().map(|r| r.value == 1);
    }
    now_on
}

/// What `servo` needs written, against the values read from it (baud and ID excluded).
fn planned_writes(servo: &ServoConfig, values: &RegisterValues) -> Result<Vec<WriteDone>, ConfigError> {
    let limits = model_of(servo)?;
    let time_based_before = values.get("drive_mode").is_some_and(|d| d & 0x04 != 0);
    Ok(register_writes(servo)?
        .into_iter()
        .filter(|w| w.register != TORQUE_ENABLE.item())
        .filter_map(|w| {
            let before = values.get(w.register.name).copied()?;
            (before != w.raw).then(|| WriteDone {
                register: w.register,
                before_raw: before,
                raw: w.raw,
                before_shown: describe(w.register, before, limits, time_based_before),
                shown: w.shown,
            })
        })
        .collect())
}

/// Puts `file` on the bus: ID changes first, then each servo's registers (read back and
/// verified), then baud changes. Bad settings in the file are an error before anything
/// is sent; a refusal on the bus is reported in the [`ApplyReport`].
pub fn apply<T: Transport>(
    client: &mut Client<T>,
    file: &ServoConfigFile,
    options: &ApplyOptions,
) -> Result<ApplyReport, ConfigError> {
    file.validate(std::path::Path::new(&file.hand))?;
    let mut report = ApplyReport { dry_run: options.dry_run, ..ApplyReport::default() };
    for &(from, to) in &options.id_changes {
        let change =
            if options.dry_run { check_id_change(client, from, to)? } else { change_id(client, from, to)? };
        let ok = change.ok() || (options.dry_run && change == AddressChange::IdChanged { from, to });
        report.address_changes.push(change);
        if !ok {
            for servo in &file.servos {
                report.servos.push(ServoApply {
                    id: servo.id,
                    outcome: ServoOutcome::Skipped,
                    torque_before: None,
                    torque_after: None,
                });
            }
            return Ok(report);
        }
    }
    // Every servo must be there before anything is written.
    let mut presence = Vec::with_capacity(file.servos.len());
    for servo in &file.servos {
        presence.push(find_servo(client, servo)?);
    }
    if !options.keep_going && presence.iter().any(|p| !matches!(p, Presence::Found { .. })) {
        for (servo, p) in file.servos.iter().zip(presence) {
            let outcome = match p {
                Presence::Found { .. } => ServoOutcome::Skipped,
                Presence::Missing => ServoOutcome::Missing,
                Presence::WrongModel { expected, found_model_number } => {
                    ServoOutcome::WrongModel { expected, found_model_number }
                }
            };
            report.servos.push(ServoApply { id: servo.id, outcome, torque_before: None, torque_after: None });
        }
        return Ok(report);
    }
    let port_baud = client.transport().baud_rate();
    // Servo index -> writes made, for rolling back after a refusal.
    let mut applied: Vec<(usize, Vec<WriteDone>, bool)> = Vec::new();
    let mut stopped = false;
    for (servo, presence) in file.servos.iter().zip(presence) {
        if stopped {
            report.servos.push(ServoApply {
                id: servo.id,
                outcome: ServoOutcome::Skipped,
                torque_before: None,
                torque_after: None,
            });
            continue;
        }
        let outcome = match presence {
            Presence::Missing => ServoOutcome::Missing,
            Presence::WrongModel { expected, found_model_number } => {
                ServoOutcome::WrongModel { expected, found_model_number }
            }
            Presence::Found { .. } => {
                let values = read_registers(client, servo.id)?;
                let torque_on = values.get(TORQUE_ENABLE.name()) == Some(&1);
                let writes = planned_writes(servo, &values)?;
                if options.dry_run {
                    report.servos.push(ServoApply {
                        id: servo.id,
                        outcome: ServoOutcome::WouldWrite { writes },
                        torque_before: Some(torque_on),
                        torque_after: Some(torque_on),
                    });
                    continue;
                }
                let (outcome, torque_after) = apply_servo(client, servo, writes, torque_on, port_baud)?;
                if let ServoOutcome::Applied { writes } = &outcome {
                    applied.push((report.servos.len(), writes.clone(), torque_on));
                } else if !options.keep_going {
                    stopped = true;
                }
                report.servos.push(ServoApply {
                    id: servo.id,
                    outcome,
                    torque_before: Some(torque_on),
                    torque_after,
                });
                continue;
            }
        };
        if !options.keep_going {
            stopped = true;
        }
        report.servos.push(ServoApply { id: servo.id, outcome, torque_before: None, torque_after: None });
    }
    if stopped && !options.dry_run {
        for (index, writes, torque_on) in applied {
            let id = report.servos[index].id;
            if writes.is_empty() {
                continue;
            }
            let (_, not_restored) = undo(client, id, &writes);
            report.servos[index].torque_after = restore_torque(client, id, torque_on);
            report.servos[index].outcome =
                ServoOutcome::RolledBack { writes_undone: writes.len(), not_restored };
        }
        return Ok(report);
    }
    for servo in &file.servos {
        if servo.baud == port_baud {
            continue;
        }
        let change = if options.dry_run {
            AddressChange::BaudChanged { id: servo.id, from: port_baud, to: servo.baud }
        } else {
            change_baud(client, servo.id, servo, port_baud)?
        };
        report.baud_changes.push(change);
    }
    Ok(report)
}

/// Writes one servo's registers with torque off where EEPROM needs it, verifies them, and
/// restores torque; a refusal undoes this servo's earlier writes.
fn apply_servo<T: Transport>(
    client: &mut Client<T>,
    servo: &ServoConfig,
    writes: Vec<WriteDone>,
    torque_on: bool,
    port_baud: u32,
) -> Result<(ServoOutcome, Option<bool>), ConfigError> {
    let id = servo.id;
    let needs_torque_off = torque_on && writes.iter().any(|w| w.register.area == Area::Eeprom);
    if needs_torque_off {
        if let Err(e) = client.write(id, TORQUE_ENABLE, 0) {
            return Ok((
                ServoOutcome::Refused {
                    register: TORQUE_ENABLE.name(),
                    raw: 0,
                    shown: "off".into(),
                    error: e.to_string(),
                    status: status_of(&e),
                    restored: Vec::new(),
                    not_restored: Vec::new(),
                },
                Some(torque_on),
            ));
        }
    }
    // The Status Return Level goes last: it may silence the replies confirming the rest.
    let (mut main, last): (Vec<WriteDone>, Vec<WriteDone>) =
        writes.into_iter().partition(|w| w.register != STATUS_RETURN_LEVEL.item());
    main.extend(last);
    let mut done: Vec<WriteDone> = Vec::new();
    for w in main {
        let level_change = w.register == STATUS_RETURN_LEVEL.item();
        let result = write_raw(client, id, w.register, w.raw);
        if let Err(e) = result {
            let (restored, not_restored) = undo(client, id, &done);
            let torque_after = restore_torque(client, id, torque_on);
            return Ok((
                ServoOutcome::Refused {
                    register: w.register.name,
                    raw: w.raw,
                    shown: w.shown.clone(),
                    error: e.to_string(),
                    status: status_of(&e),
                    restored,
                    not_restored,
                },
                torque_after,
            ));
        }
        if level_change {
            let level = StatusReturnLevel::from_raw(w.raw as u8).map_or(2, StatusReturnLevel::raw);
            client
                .set_status_return_level(level)
                .map_err(ServoBusError::of(id, "following the new status return level"))?;
        }
        done.push(w);
    }
    let torque_after = restore_torque(client, id, torque_on);
    let values = match read_registers(client, id) {
        Ok(v) => v,
        Err(e) if servo.status_return_level == StatusReturnLevel::PingOnly => {
            // A servo that answers pings only cannot be read back.
            let _ = e;
            client.set_status_return_level(2).ok();
            return Ok((ServoOutcome::Applied { writes: done }, torque_after));
        }
        Err(e) => return Err(e),
    };
    client.set_status_return_level(2).ok();
    let mismatches = differences(&ServoConfig { baud: port_baud, ..servo.clone() }, &values, port_baud)?;
    if !mismatches.is_empty() {
        return Ok((ServoOutcome::VerifyFailed { mismatches }, torque_after));
    }
    Ok((ServoOutcome::Applied { writes: done }, torque_after))
}

fn check_id_change<T: Transport>(
    client: &mut Client<T>,
    from: u8,
    to: u8,
) -> Result<AddressChange, ConfigError> {
    if from == to {
        return Ok(AddressChange::IdChanged { from, to });
    }
    match client.ping(to) {
        Ok(reply) => return Ok(AddressChange::IdTaken { from, to, model_number: reply.model_number }),
        Err(DriverError::NoReply { .. }) => {}
        Err(source) => return Err(ServoBusError { id: to, action: "pinging the new ID", source }.into()),
    }
    match client.ping(from) {
        Ok(_) => Ok(AddressChange::IdChanged { from, to }),
        Err(DriverError::NoReply { .. }) => Ok(AddressChange::IdNotFound { from }),
        Err(source) => Err(ServoBusError { id: from, action: "pinging", source }.into()),
    }
}

/// Moves a servo from ID `from` to `to`, refusing if `to` already answers (two servos
/// would share it) and confirming with a ping at the new ID.
pub fn change_id<T: Transport>(
    client: &mut Client<T>,
    from: u8,
    to: u8,
) -> Result<AddressChange, ConfigError> {
    if to > crate::dynamixel::packet::MAX_ID {
        return Err(ConfigError::Invalid {
            path: "(ID change)".into(),
            id: from,
            field: "id",
            reason: format!("{to} is above {}, the largest servo ID", crate::dynamixel::packet::MAX_ID),
        });
    }
    let check = check_id_change(client, from, to)?;
    if !check.ok() || from == to {
        return Ok(check);
    }
    let torque =
        client.read(from, TORQUE_ENABLE).map_err(ServoBusError::of(from, "reading torque enable"))?.value;
    let step = |client: &mut Client<T>| -> Result<(), DriverError> {
        client.write(from, TORQUE_ENABLE, 0).map(|_| ())?;
        client.write(from, ID, to).map(|_| ())
    };
    if let Err(e) = step(client) {
        return Ok(AddressChange::IdNotConfirmed { from, to, error: e.to_string() });
    }
    client.transport_mut().sleep(SETTLE);
    match client.ping(to) {
        Ok(_) => {
            if torque == 1 {
                let _ = client.write(to, TORQUE_ENABLE, 1);
            }
            Ok(AddressChange::IdChanged { from, to })
        }
        Err(e) => Ok(AddressChange::IdNotConfirmed { from, to, error: e.to_string() }),
    }
}

/// Moves servo `id` from the port's baud to `servo.baud`: write, switch the port, ping at
/// the new baud; the port is switched back afterwards for the servos still at the old one.
fn change_baud<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    servo: &ServoConfig,
    port_baud: u32,
) -> Result<AddressChange, ConfigError> {
    let limits = model_of(servo)?;
    let code = baud_code(limits, servo.baud).ok_or_else(|| ConfigError::Invalid {
        path: "(baud change)".into(),
        id,
        field: "baud",
        reason: format!("{} cannot run at {} bps", limits.name, servo.baud),
    })?;
    let torque = client.read(id, TORQUE_ENABLE).map(|r| r.value == 1).unwrap_or(false);
    let wrote =
        client.write(id, TORQUE_ENABLE, 0).and_then(|_| client.write(id, BAUD_RATE, code)).map(|_| ());
    let switch = |client: &mut Client<T>, baud: u32| {
        client.transport_mut().set_baud_rate(baud).map_err(|e| {
            ConfigError::from(ServoBusError {
                id,
                action: "switching the port baud",
                source: DriverError::Transport(e),
            })
        })
    };
    let not_confirmed = |client: &mut Client<T>| -> Result<AddressChange, ConfigError> {
        switch(client, port_baud)?;
        let answers_at_old = client.ping(id).is_ok();
        if answers_at_old && torque {
            let _ = client.write(id, TORQUE_ENABLE, 1);
        }
        Ok(AddressChange::BaudNotConfirmed { id, from: port_baud, to: servo.baud, answers_at_old })
    };
    if wrote.is_err() {
        return not_confirmed(client);
    }
    client.transport_mut().sleep(SETTLE);
    switch(client, servo.baud)?;
    let confirmed = client.ping(id).is_ok();
    if !confirmed {
        return not_confirmed(client);
    }
    if torque {
        let _ = client.write(id, TORQUE_ENABLE, 1);
    }
    switch(client, port_baud)?;
    Ok(AddressChange::BaudChanged { id, from: port_baud, to: servo.baud })
}

/// Servos seen by [`pull`] that it could not describe.
#[derive(Clone, Debug, PartialEq)]
pub struct Unpulled {
    /// The servo ID.
    pub id: u8,
    /// Why it could not be described.
    pub reason: String,
}

/// A configuration file from what answers on the bus in `ids` (at the port's baud).
pub fn pull<T: Transport>(
    client: &mut Client<T>,
    hand: &str,
    ids: RangeInclusive<u8>,
) -> Result<(ServoConfigFile, Vec<Unpulled>), ConfigError> {
    let found = client.scan(ids).map_err(ServoBusError::of(0, "scanning"))?;
    let mut servos = Vec::new();
    let mut skipped = Vec::new();
    for reply in found {
        let Some(limits) = reply.model_number.and_then(|n| find_model_number(&*MODELS, n)) else {
            skipped.push(Unpulled {
                id: reply.id,
                reason: format!(
                    "model number {:?} is not one this controller configures",
                    reply.model_number
                ),
            });
            continue;
        };
        let values = read_registers(client, reply.id)?;
        match servo_config_from_registers(limits, &|name| values.get(name).copied()) {
            Ok(mut servo) => {
                // The port's baud is the one it answered at, whatever the register says.
                if let Some(code) = values.get(BAUD_RATE.name()).and_then(|&c| u8::try_from(c).ok()) {
                    servo.baud = baud_from_code(code).unwrap_or(servo.baud);
                }
                servos.push(servo);
            }
            Err(e) => skipped.push(Unpulled { id: reply.id, reason: e.to_string() }),
        }
    }
    Ok((ServoConfigFile { hand: hand.to_owned(), servos }, skipped))
}
