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
    /// A servo ID argument that does not parse or is out of range.
    #[error("{text:?} is not a servo ID: {reason}")]
    BadId {
        /// The text given.
        text: String,
        /// Why it is refused.
        reason: String,
    },
    /// An ID range argument that does not parse.
    #[error("{text:?} is not an ID range (expected FIRST-LAST, e.g. 1-20, or one ID): {reason}")]
    BadIdRange {
        /// The text given.
        text: String,
        /// Why it is refused.
        reason: String,
    },
    /// An item argument that is neither a known name nor an address.
    #[error("{text:?} is neither a register name nor an address: {reason}")]
    BadItem {
        /// The text given.
        text: String,
        /// Why it is refused.
        reason: String,
    },
    /// A value argument that does not parse for its item.
    #[error("{register}: {text:?} is not a value: {reason}")]
    BadValue {
        /// The item's name.
        register: &'static str,
        /// The text given.
        text: String,
        /// Why it is refused.
        reason: String,
    },
    /// A value outside the item's range.
    #[error("{register} = {text} (raw {raw}) is outside its range {min}..={max}{}", si_range(.si_min, .si_max))]
    OutOfRange {
        /// The item's name.
        register: &'static str,
        /// The value as given.
        text: String,
        /// The value in the item's raw units.
        raw: i64,
        /// The smallest raw value.
        min: i64,
        /// The largest raw value.
        max: i64,
        /// The smallest value with its unit, for items that have one.
        si_min: Option<String>,
        /// The largest value with its unit, for items that have one.
        si_max: Option<String>,
    },
    /// A value the item does not take (it takes only a list of codes).
    #[error("{register} = {raw} is not one of the values it takes: {allowed:?}")]
    NotAllowed {
        /// The item's name.
        register: &'static str,
        /// The raw value given.
        raw: i64,
        /// The raw values it takes.
        allowed: &'static [i64],
    },
    /// A value beyond the limit item the servo holds (e.g. Goal Position past Max Position Limit).
    #[error("{register} = {text} (raw {raw}) is beyond {limit} = {limit_raw} ({limit_value}) on ID {id}")]
    BeyondLimit {
        /// The servo ID.
        id: u8,
        /// The item's name.
        register: &'static str,
        /// The value as given.
        text: String,
        /// The value in raw units.
        raw: i64,
        /// The limit item's name.
        limit: &'static str,
        /// The limit as read from the servo, in raw units.
        limit_raw: i64,
        /// The limit with its unit.
        limit_value: String,
    },
    /// A write to an item the model only reads.
    #[error("{register} is read-only on {model}")]
    ReadOnly {
        /// The servo's model.
        model: Model,
        /// The item's name.
        register: &'static str,
    },
    /// The control table refused the item or value.
    #[error(transparent)]
    Table(#[from] ControlTableError),
    /// A model number with no control table here, so items cannot be named.
    #[error("ID {id} reports model number {number}, whose control table is not known (known: {known}); use a register address instead of a name")]
    UnknownModel {
        /// The servo ID.
        id: u8,
        /// The model number it reported.
        number: u16,
        /// The known models with their numbers, as text.
        known: String,
    },
    /// A read at a bare address without a length.
    #[error("give a length to read at address {address} (ADDR LEN): {reason}")]
    LengthNeeded {
        /// The control-table address given.
        address: u16,
        /// Why no length could be taken.
        reason: String,
    },
    /// An EEPROM write refused because torque is on.
    #[error(
        "ID {id}: {register} is in EEPROM, which is locked while torque is on; write torque_enable 0 first"
    )]
    EepromLocked {
        /// The servo ID.
        id: u8,
        /// The item's name.
        register: &'static str,
        /// The servo's refusal.
        #[source]
        source: DriverError,
    },
    /// A goal refused because the servo's Bus Watchdog has tripped.
    #[error("ID {id} refused {register}: its Bus Watchdog has tripped (reads -1), and a tripped servo refuses every goal; clear it with `tendon write {id} bus_watchdog 0`")]
    WatchdogTripped {
        /// The servo ID.
        id: u8,
        /// The item's name.
        register: &'static str,
        /// The servo's refusal.
        #[source]
        source: DriverError,
    },
    /// A servo that answers pings but no reads (Status Return Level 0).
    #[error("ID {id} answers a ping but not a read: its Status Return Level is probably 0 (write status_return_level 2)")]
    PingOnly {
        /// The servo ID.
        id: u8,
        /// The read's failure.
        #[source]
        source: DriverError,
    },
    /// A `--keep` argument of factory reset that names no reset mode.
    #[error("{text:?} is not what --keep takes: {reason}")]
    BadKeep {
        /// The text given.
        text: String,
        /// Why it is refused.
        reason: String,
    },
    /// The bus exchange failed.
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
