//! Bus operations on single servos, as the bus subcommands use them: find the servos
//! on a bus, name a servo's model, read and write control-table items by name with
//! values in units, dump a whole control table, reboot and factory-reset.
//!
//! Everything that can be checked without the bus is checked before anything is sent:
//! IDs, register names against the servo's model, read-only items, value ranges.
//! The model always comes from the servo itself (a ping), never from a guess.

pub mod servo;
pub mod table;
pub mod value;

pub use servo::{dump, identify, read_address, read_named, read_register, reset_mode, scan, write_named};
pub use servo::{Dump, Found, Identity, RawRead, Reading, ScanReport, WriteOutcome};
pub use value::{
    format_value, parse_id, parse_id_range, parse_item, parse_value, plan_write, Item, WritePlan,
};

use crate::dynamixel::control_table::{ControlTableError, Model};
use crate::dynamixel::DriverError;

/// What a bus operation refuses or runs into.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OpsError {
    #[error("{text:?} is not a servo ID: {reason}")]
    BadId { text: String, reason: String },
    #[error("{text:?} is not an ID range (expected FIRST-LAST, e.g. 1-20, or one ID): {reason}")]
    BadIdRange { text: String, reason: String },
    #[error("{text:?} is neither a register name nor an address: {reason}")]
    BadItem { text: String, reason: String },
    #[error("{register}: {text:?} is not a value: {reason}")]
    BadValue { register: &'static str, text: String, reason: String },
    #[error("{register} = {text} (raw {raw}) is outside its range {min}..={max}{}", si_range(.si_min, .si_max))]
    OutOfRange {
        register: &'static str,
        text: String,
        raw: i64,
        min: i64,
        max: i64,
        si_min: Option<String>,
        si_max: Option<String>,
    },
    #[error("{register} = {raw} is not one of the values it takes: {allowed:?}")]
    NotAllowed { register: &'static str, raw: i64, allowed: &'static [i64] },
    #[error("{register} = {text} (raw {raw}) is beyond {limit} = {limit_raw} ({limit_value}) on ID {id}")]
    BeyondLimit {
        id: u8,
        register: &'static str,
        text: String,
        raw: i64,
        limit: &'static str,
        limit_raw: i64,
        limit_value: String,
    },
    #[error("{register} is read-only on {model}")]
    ReadOnly { model: Model, register: &'static str },
    #[error(transparent)]
    Table(#[from] ControlTableError),
    #[error("ID {id} reports model number {number}, whose control table is not known (known: {known}); use a register address instead of a name")]
    UnknownModel { id: u8, number: u16, known: String },
    #[error("give a length to read at address {address} (ADDR LEN): {reason}")]
    LengthNeeded { address: u16, reason: String },
    #[error(
        "ID {id}: {register} is in EEPROM, which is locked while torque is on; write torque_enable 0 first"
    )]
    EepromLocked {
        id: u8,
        register: &'static str,
        #[source]
        source: DriverError,
    },
    #[error("ID {id} refused {register}: its Bus Watchdog has tripped (reads -1), and a tripped servo refuses every goal; clear it with `tendon write {id} bus_watchdog 0`")]
    WatchdogTripped {
        id: u8,
        register: &'static str,
        #[source]
        source: DriverError,
    },
    #[error("ID {id} answers a ping but not a read: its Status Return Level is probably 0 (write status_return_level 2)")]
    PingOnly {
        id: u8,
        #[source]
        source: DriverError,
    },
    #[error("{text:?} is not what --keep takes: {reason}")]
    BadKeep { text: String, reason: String },
    #[error(transparent)]
    Driver(#[from] DriverError),
}

fn si_range(min: &Option<String>, max: &Option<String>) -> String {
    match (min, max) {
        (Some(a), Some(b)) => format!(" ({a}..={b})"),
        _ => String::new(),
    }
}

fn known_models() -> String {
    Model::ALL.iter().map(|m| format!("{} = {}", m.name(), m.number())).collect::<Vec<_>>().join(", ")
}
