//! One servo at a time over the driver: who it is (its model from a ping), its items
//! read and written by name, its whole control table, and the scan of a bus.

use std::ops::RangeInclusive;

use super::value::{format_value, plan_write, WritePlan};
use super::{known_models, OpsError};
use crate::bus::{Transport, TransportError};
use crate::dynamixel::control_table::{
    Area, ControlTable, Limit, Model, OperatingMode, Register, BUS_WATCHDOG, BUS_WATCHDOG_TRIPPED,
    FIRMWARE_VERSION, MAX_POSITION_LIMIT, MIN_POSITION_LIMIT, MODEL_NUMBER, OPERATING_MODE,
    STATUS_RETURN_LEVEL, TORQUE_ENABLE,
};
use crate::dynamixel::instructions::{PingReply, Protocol, ResetMode};
use crate::dynamixel::status::StatusError;
use crate::dynamixel::{Client, DriverError};

/// Model number (2 bytes at 0) through Firmware Version (1 byte at 6).
const IDENTITY_BYTES: u16 = FIRMWARE_VERSION.end();
/// Bytes per Read when dumping a control table.
const DUMP_CHUNK: u16 = 128;
/// Protocol 1.0 addresses are one byte.
const PROTOCOL1_ADDRESS_END: u16 = 256;

/// Who answered on an ID.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Identity {
    /// The servo ID.
    pub id: u8,
    /// The model number it reported.
    pub model_number: u16,
    /// Its firmware version.
    pub firmware_version: u8,
    /// `None` for a model number this crate has no control table for.
    pub model: Option<Model>,
    /// The alert bit was set in its reply: a hardware error is latched.
    pub alert: bool,
}

impl Identity {
    /// The model's name, or the number when the model is not known.
    pub fn model_name(&self) -> String {
        match self.model {
            Some(m) => m.name().to_string(),
            None => format!("unknown ({})", self.model_number),
        }
    }

    /// The model's control table; an unknown model is an error that names the number.
    pub fn table(&self) -> Result<&'static ControlTable, OpsError> {
        match self.model {
            Some(m) => Ok(m.table()),
            None => {
                Err(OpsError::UnknownModel { id: self.id, number: self.model_number, known: known_models() })
            }
        }
    }
}

/// Pings `id` and names its model. Protocol 1.0 pings carry no model, so the model
/// number and firmware are read from the control table then.
pub fn identify<T: Transport>(client: &mut Client<T>, id: u8) -> Result<Identity, OpsError> {
    let reply = client.ping(id)?;
    identity_of(client, &reply)
}

/// The identity a ping reply gives, completed from the control table when the reply
/// carries no model (Protocol 1.0).
fn identity_of<T: Transport>(client: &mut Client<T>, reply: &PingReply) -> Result<Identity, OpsError> {
    let (model_number, firmware_version, alert) = match (reply.model_number, reply.firmware_version) {
        (Some(number), Some(fw)) => (number, fw, reply.alert),
        _ => {
            let r = client.read_bytes(reply.id, MODEL_NUMBER.address(), IDENTITY_BYTES)?;
            let firmware = FIRMWARE_VERSION.decode(&r.value[usize::from(FIRMWARE_VERSION.address())..]);
            (MODEL_NUMBER.decode(&r.value), firmware, reply.alert || r.alert)
        }
    };
    Ok(Identity {
        id: reply.id,
        model_number,
        firmware_version,
        model: Model::from_number(model_number),
        alert,
    })
}

/// A servo found by a scan, and the baud rate it answered at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Found {
    /// Who answered.
    pub identity: Identity,
    /// The baud rate it answered at, in bit/s.
    pub baud: u32,
}

/// What a scan found, and the baud rates the port could not be set to.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ScanReport {
    /// In baud then ID order.
    pub found: Vec<Found>,
    /// Rates the transport refused (an adapter that stops below 4.5 Mbit/s); skipped.
    pub unsupported_bauds: Vec<u32>,
}

/// Every servo in `ids` that answers at each of `bauds`. The transport is left at its
/// original rate.
pub fn scan<T: Transport>(
    client: &mut Client<T>,
    ids: RangeInclusive<u8>,
    bauds: &[u32],
) -> Result<ScanReport, OpsError> {
    let original = client.transport().baud_rate();
    let mut report = ScanReport::default();
    let result = scan_into(client, ids, bauds, &mut report);
    let restored = client.transport_mut().set_baud_rate(original).map_err(DriverError::from);
    result?;
    restored?;
    Ok(report)
}

fn scan_into<T: Transport>(
    client: &mut Client<T>,
    ids: RangeInclusive<u8>,
    bauds: &[u32],
    report: &mut ScanReport,
) -> Result<(), OpsError> {
    for &baud in bauds {
        match client.transport_mut().set_baud_rate(baud) {
            Ok(()) => {}
            Err(TransportError::UnsupportedBaud { .. }) => {
                report.unsupported_bauds.push(baud);
                continue;
            }
            Err(e) => return Err(DriverError::from(e).into()),
        }
        for reply in client.scan(ids.clone())? {
            let identity = identity_of(client, &reply)?;
            report.found.push(Found { identity, baud });
        }
    }
    Ok(())
}

/// One item read from a servo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reading {
    /// The servo ID.
    pub id: u8,
    /// The item read.
    pub register: Register,
    /// The value in the item's raw units.
    pub raw: i64,
    /// A hardware error is latched (read Hardware Error Status).
    pub alert: bool,
}

impl Reading {
    /// The value in the item's units ([`format_value`]).
    pub fn value_text(&self) -> String {
        format_value(&self.register, self.raw)
    }
}

/// Reads the item `name` of the servo's model (the model from a ping).
pub fn read_named<T: Transport>(client: &mut Client<T>, id: u8, name: &str) -> Result<Reading, OpsError> {
    let identity = identify(client, id)?;
    let register = *identity.table()?.try_register(name)?;
    read_register(client, id, register).map_err(|e| match e {
        OpsError::Driver(source @ DriverError::NoReply { .. }) => OpsError::PingOnly { id, source },
        e => e,
    })
}

/// Reads one item whose register is known.
pub fn read_register<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    register: Register,
) -> Result<Reading, OpsError> {
    let r = client.read_bytes(id, register.address, u16::from(register.size))?;
    Ok(Reading { id, register, raw: register.decode(&r.value), alert: r.alert })
}

/// Raw bytes read at an address.
#[derive(Clone, Debug, PartialEq)]
pub struct RawRead {
    /// The servo ID.
    pub id: u8,
    /// The control-table address of the first byte.
    pub address: u16,
    /// The bytes read.
    pub bytes: Vec<u8>,
    /// A hardware error is latched (read Hardware Error Status).
    pub alert: bool,
    /// The item starting at `address`, when the length was taken from it.
    pub register: Option<Register>,
}

/// Reads `len` bytes at `address`; without a length, the item that starts there (its
/// size from the servo's model).
pub fn read_address<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    address: u16,
    len: Option<u16>,
) -> Result<RawRead, OpsError> {
    let register = match len {
        Some(_) => None,
        None => {
            let identity = identify(client, id)?;
            let table =
                identity.table().map_err(|e| OpsError::LengthNeeded { address, reason: e.to_string() })?;
            let register = table.starting_at(address).ok_or_else(|| OpsError::LengthNeeded {
                address,
                reason: format!("no item of {} starts there", table.model()),
            })?;
            Some(*register)
        }
    };
    let len = len.or(register.map(|r| u16::from(r.size))).unwrap_or(1);
    let r = client.read_bytes(id, address, len)?;
    Ok(RawRead { id, address, bytes: r.value, alert: r.alert, register })
}

/// A write that went out.
#[derive(Clone, Debug, PartialEq)]
pub struct WriteOutcome {
    /// Who the write went to.
    pub identity: Identity,
    /// What was written.
    pub plan: WritePlan,
    /// Whether the servo acknowledged it (Status Return Level 2).
    pub acknowledged: bool,
    /// A hardware error is latched (from the acknowledgement).
    pub alert: bool,
}

/// Writes `text` to the item `name`. Checked before the Write is sent: the item exists
/// on the servo's model (from a ping), it is writable, the value fits its range and
/// the limit item that bounds it (Current Limit for Goal Current, the position limits
/// in Position mode). An EEPROM item refused while torque is on is named as such. The
/// acknowledgement is awaited only when the servo's Status Return Level sends one.
pub fn write_named<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    name: &str,
    text: &str,
) -> Result<WriteOutcome, OpsError> {
    let identity = identify(client, id)?;
    let table = identity.table()?;
    let plan = plan_write(table, name, text)?;
    // Await an acknowledgement only if the servo sends one: a Write left waiting for a
    // status that never comes would be retried, and reported failed though applied.
    let level = status_return_level(client, id, table)?;
    // A servo at level 0 answers no reads: its limit items cannot be compared here, and
    // the servo's own refusal (it checks them too) cannot be seen.
    if let (Some(limit), 1..) = (plan.register.limit, level) {
        check_limit(client, id, table, &plan, text, limit)?;
    }
    let assumed = client.config().status_return_level;
    client.set_status_return_level(level)?;
    let written = client.write_bytes(id, plan.register.address, &plan.bytes);
    client.config_mut().status_return_level = assumed;
    match written {
        Ok(ack) => Ok(WriteOutcome {
            identity,
            acknowledged: ack.is_some(),
            alert: ack.is_some_and(|a| a.alert),
            plan,
        }),
        Err(source @ DriverError::Status { error: StatusError::Access, .. })
            if plan.register.area == Area::Eeprom =>
        {
            let torque = TORQUE_ENABLE.row(table.model())?;
            match read_register(client, id, *torque) {
                Ok(r) if r.raw != 0 => {
                    Err(OpsError::EepromLocked { id, register: plan.register.name, source })
                }
                _ => Err(source.into()),
            }
        }
        // A goal item refused as out of range although within it: a tripped watchdog?
        Err(source @ DriverError::Status { error: StatusError::DataRange, .. })
            if plan.register.limit.is_some() =>
        {
            let watchdog = BUS_WATCHDOG.row(table.model())?;
            match read_register(client, id, *watchdog) {
                Ok(r) if r.raw == BUS_WATCHDOG_TRIPPED => {
                    Err(OpsError::WatchdogTripped { id, register: plan.register.name, source })
                }
                _ => Err(source.into()),
            }
        }
        Err(e) => Err(e.into()),
    }
}

/// The servo's Status Return Level: read, or 0 when it answers a ping but not a read.
fn status_return_level<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    table: &ControlTable,
) -> Result<u8, OpsError> {
    match read_register(client, id, *STATUS_RETURN_LEVEL.row(table.model())?) {
        Ok(r) => Ok(r.raw.clamp(0, 2) as u8),
        Err(OpsError::Driver(DriverError::NoReply { .. })) => Ok(0),
        Err(e) => Err(e),
    }
}

fn check_limit<T: Transport>(
    client: &mut Client<T>,
    id: u8,
    table: &ControlTable,
    plan: &WritePlan,
    text: &str,
    limit: Limit,
) -> Result<(), OpsError> {
    let beyond = |limit: &Reading| OpsError::BeyondLimit {
        id,
        register: plan.register.name,
        text: text.to_string(),
        raw: plan.raw,
        limit: limit.register.name,
        limit_raw: limit.raw,
        limit_value: limit.value_text(),
    };
    match limit {
        Limit::Symmetric(item) => {
            let bound = read_register(client, id, *item.row(table.model())?)?;
            if plan.raw.abs() > bound.raw {
                return Err(beyond(&bound));
            }
        }
        Limit::PositionWindow => {
            let mode = read_register(client, id, *OPERATING_MODE.row(table.model())?)?;
            if mode.raw == i64::from(OperatingMode::Position.raw()) {
                let min = read_register(client, id, *MIN_POSITION_LIMIT.row(table.model())?)?;
                let max = read_register(client, id, *MAX_POSITION_LIMIT.row(table.model())?)?;
                if plan.raw < min.raw {
                    return Err(beyond(&min));
                }
                if plan.raw > max.raw {
                    return Err(beyond(&max));
                }
            }
        }
    }
    Ok(())
}

/// A whole control table as read from a servo.
#[derive(Clone, Debug, PartialEq)]
pub struct Dump {
    /// Who the table was read from.
    pub identity: Identity,
    /// Every item read, in address order, with its raw value.
    pub rows: Vec<(Register, i64)>,
    /// Items not reachable with the protocol in use (Protocol 1.0 stops at address 255).
    pub unreachable: Vec<Register>,
}

/// Reads every item of the servo's control table, in reads of at most 128 bytes.
pub fn dump<T: Transport>(client: &mut Client<T>, id: u8) -> Result<Dump, OpsError> {
    let identity = identify(client, id)?;
    let table = identity.table()?;
    let end = match client.protocol() {
        Protocol::V1 => table.size_bytes().min(PROTOCOL1_ADDRESS_END),
        Protocol::V2 => table.size_bytes(),
    };
    let mut memory = Vec::with_capacity(usize::from(end));
    while (memory.len() as u16) < end {
        let address = memory.len() as u16;
        let len = DUMP_CHUNK.min(end - address);
        memory.extend_from_slice(&client.read_bytes(id, address, len)?.value);
    }
    let (reachable, unreachable): (Vec<&Register>, Vec<&Register>) =
        table.iter().partition(|r| r.end() <= end);
    let rows = reachable
        .into_iter()
        .map(|r| (*r, r.decode(&memory[usize::from(r.address)..usize::from(r.end())])))
        .collect();
    Ok(Dump { identity, rows, unreachable: unreachable.into_iter().copied().collect() })
}

/// The Factory Reset mode that keeps what is asked: nothing, the ID, or the ID and the
/// baud rate (no mode keeps the baud rate alone).
pub fn reset_mode(keep_id: bool, keep_baud: bool) -> Result<ResetMode, OpsError> {
    match (keep_id, keep_baud) {
        (false, false) => Ok(ResetMode::All),
        (true, false) => Ok(ResetMode::KeepId),
        (true, true) => Ok(ResetMode::KeepIdAndBaud),
        (false, true) => Err(OpsError::BadKeep {
            text: "baud".to_string(),
            reason: "no reset mode keeps the baud rate without the ID; use --keep id,baud".to_string(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_modes_from_what_is_kept() {
        assert_eq!(reset_mode(false, false).unwrap(), ResetMode::All);
        assert_eq!(reset_mode(true, false).unwrap(), ResetMode::KeepId);
        assert_eq!(reset_mode(true, true).unwrap(), ResetMode::KeepIdAndBaud);
        let err = reset_mode(false, true).unwrap_err();
        assert!(
            matches!(&err, OpsError::BadKeep { text, reason } if text == "baud" && reason.contains("--keep id,baud")),
            "{err:?}"
        );
    }

    #[test]
    fn an_unknown_model_is_named_by_number() {
        let identity =
            Identity { id: 4, model_number: 1030, firmware_version: 45, model: None, alert: false };
        assert_eq!(identity.model_name(), "unknown (1030)");
        let err = identity.table().unwrap_err();
        assert!(
            matches!(&err, OpsError::UnknownModel { id: 4, number: 1030, known } if known.contains("XC330-T288 = 1220")),
            "{err:?}"
        );
    }
}
