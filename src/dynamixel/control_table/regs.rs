//! The X-series items as typed constants: each item's name, address, value type (so its
//! size and signedness), access and area, written here once. The per-model tables are
//! built from these constants (`super::layout`), so a constant and its table row cannot
//! disagree; [`Reg::row`] gives the row (range, default, unit) of a model.
//!
//! A read through [`crate::dynamixel::Client::read`] returns the constant's value type;
//! a write takes it.

use std::fmt;
use std::marker::PhantomData;

use serde::{Deserialize, Serialize};

use super::{Access, Area, ControlTableError, Model, Register};

mod sealed {
    pub trait Sealed {}
}

/// A value type an item holds on the wire: little-endian, 1, 2 or 4 bytes, two's
/// complement when signed.
pub trait RegValue: Copy + fmt::Debug + PartialEq + sealed::Sealed + 'static {
    /// Bytes on the wire.
    const SIZE: u8;
    /// Whether the bytes hold a two's-complement signed value.
    const SIGNED: bool;
    /// The value held by the first [`Self::SIZE`] bytes of `bytes` (missing bytes read 0).
    fn from_bytes(bytes: &[u8]) -> Self;
    /// The value's bytes; the first [`Self::SIZE`] are the item's.
    fn to_bytes(self) -> [u8; 4];
    /// The value widened to the table's raw numbers.
    fn to_raw(self) -> i64;
    /// The table's raw number as this type, if it fits.
    fn from_raw(raw: i64) -> Option<Self>;
}

macro_rules! reg_value {
    ($($t:ty => $signed:expr),* $(,)?) => {$(
        impl sealed::Sealed for $t {}
        impl RegValue for $t {
            const SIZE: u8 = std::mem::size_of::<$t>() as u8;
            const SIGNED: bool = $signed;
            fn from_bytes(bytes: &[u8]) -> Self {
                let mut b = [0u8; std::mem::size_of::<$t>()];
                let n = b.len().min(bytes.len());
                b[..n].copy_from_slice(&bytes[..n]);
                <$t>::from_le_bytes(b)
            }
            fn to_bytes(self) -> [u8; 4] {
                let mut out = [0u8; 4];
                out[..std::mem::size_of::<$t>()].copy_from_slice(&self.to_le_bytes());
                out
            }
            fn to_raw(self) -> i64 {
                i64::from(self)
            }
            fn from_raw(raw: i64) -> Option<Self> {
                <$t>::try_from(raw).ok()
            }
        }
    )*};
}

reg_value!(u8 => false, i8 => true, u16 => false, i16 => true, u32 => false, i32 => true);

/// An item without its value type: what lists of mixed items (a configuration's writes)
/// and byte-level code (the simulator's memory) use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Item {
    /// The manufacturer's name in snake_case (`goal_position`).
    pub name: &'static str,
    /// The address of its first byte.
    pub address: u16,
    /// Size in bytes: 1, 2 or 4.
    pub size: u8,
    /// Whether the bytes hold a two's-complement signed value.
    pub signed: bool,
    /// Who may access it over the bus.
    pub access: Access,
    /// EEPROM or RAM.
    pub area: Area,
}

impl Item {
    /// One past the last byte of the item.
    pub const fn end(self) -> u16 {
        self.address + self.size as u16
    }

    /// The item's row in `model`'s table: its range, default and unit there.
    pub fn row(self, model: Model) -> Result<&'static Register, ControlTableError> {
        model
            .table()
            .starting_at(self.address)
            .filter(|r| r.name == self.name)
            .ok_or_else(|| ControlTableError::UnknownRegister { model, name: self.name.to_string() })
    }
}

/// A control-table item whose value is a `T` (see the constants of this module).
pub struct Reg<T> {
    item: Item,
    value: PhantomData<fn() -> T>,
}

impl<T> Clone for Reg<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Reg<T> {}
impl<T> PartialEq for Reg<T> {
    fn eq(&self, other: &Self) -> bool {
        self.item == other.item
    }
}
impl<T> Eq for Reg<T> {}
impl<T> fmt::Debug for Reg<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.item.name, self.item.address)
    }
}

impl<T: RegValue> Reg<T> {
    const fn new(name: &'static str, address: u16, access: Access, area: Area) -> Self {
        Reg {
            item: Item { name, address, size: T::SIZE, signed: T::SIGNED, access, area },
            value: PhantomData,
        }
    }

    /// The value `bytes` hold (little-endian, the item's size).
    pub fn decode(self, bytes: &[u8]) -> T {
        T::from_bytes(bytes)
    }

    /// The item's value within `block`, bytes read from address `start` on (one read of
    /// several neighbouring items); `None` if the block does not hold all of it.
    pub fn decode_in(self, block: &[u8], start: u16) -> Option<T> {
        let at = usize::from(self.item.address.checked_sub(start)?);
        block.get(at..at + usize::from(T::SIZE)).map(T::from_bytes)
    }
}

impl<T> Reg<T> {
    /// The item without its value type.
    pub const fn item(self) -> Item {
        self.item
    }
    /// The manufacturer's name in snake_case.
    pub const fn name(self) -> &'static str {
        self.item.name
    }
    /// Its first byte's address.
    pub const fn address(self) -> u16 {
        self.item.address
    }
    /// Its size in bytes, as a read's length.
    pub const fn len(self) -> u16 {
        self.item.size as u16
    }
    /// Always false: every item holds at least one byte.
    pub const fn is_empty(self) -> bool {
        false
    }
    /// One past its last byte.
    pub const fn end(self) -> u16 {
        self.item.end()
    }
    /// Its row in `model`'s table: range, default, unit.
    pub fn row(self, model: Model) -> Result<&'static Register, ControlTableError> {
        self.item.row(model)
    }
}

use Access::{R, RW};
use Area::{Eeprom as E, Ram as M};

macro_rules! regs {
    ($($(#[$doc:meta])* $name:ident: $t:ty = ($item:literal, $address:literal, $access:ident, $area:ident);)*) => {
        $($(#[$doc])* pub const $name: Reg<$t> = Reg::new($item, $address, $access, $area);)*
        /// Every item of the shared X-series layout (indirect items aside), in address order.
        pub const ITEMS: &[Item] = &[$($name.item()),*];
    };
}

regs! {
    /// Model Number: what a ping reports.
    MODEL_NUMBER: u16 = ("model_number", 0, R, E);
    /// Model Information.
    MODEL_INFORMATION: u32 = ("model_information", 2, R, E);
    /// Firmware Version.
    FIRMWARE_VERSION: u8 = ("firmware_version", 6, R, E);
    /// ID.
    ID: u8 = ("id", 7, RW, E);
    /// Baud Rate code ([`super::BAUD_RATES`]).
    BAUD_RATE: u8 = ("baud_rate", 8, RW, E);
    /// Return Delay Time, 2 µs units.
    RETURN_DELAY_TIME: u8 = ("return_delay_time", 9, RW, E);
    /// Drive Mode bits.
    DRIVE_MODE: u8 = ("drive_mode", 10, RW, E);
    /// Operating Mode ([`OperatingMode`]).
    OPERATING_MODE: u8 = ("operating_mode", 11, RW, E);
    /// Secondary (shadow) ID.
    SECONDARY_ID: u8 = ("secondary_id", 12, RW, E);
    /// Protocol Type (1 or 2).
    PROTOCOL_TYPE: u8 = ("protocol_type", 13, RW, E);
    /// Homing Offset, pulses.
    HOMING_OFFSET: i32 = ("homing_offset", 20, RW, E);
    /// Moving Threshold, 0.229 rpm.
    MOVING_THRESHOLD: u32 = ("moving_threshold", 24, RW, E);
    /// Temperature Limit, °C.
    TEMPERATURE_LIMIT: u8 = ("temperature_limit", 31, RW, E);
    /// Max Voltage Limit, 0.1 V.
    MAX_VOLTAGE_LIMIT: u16 = ("max_voltage_limit", 32, RW, E);
    /// Min Voltage Limit, 0.1 V.
    MIN_VOLTAGE_LIMIT: u16 = ("min_voltage_limit", 34, RW, E);
    /// PWM Limit (885 = 100 %).
    PWM_LIMIT: u16 = ("pwm_limit", 36, RW, E);
    /// Current Limit, the model's current unit.
    CURRENT_LIMIT: u16 = ("current_limit", 38, RW, E);
    /// Velocity Limit, 0.229 rpm.
    VELOCITY_LIMIT: u32 = ("velocity_limit", 44, RW, E);
    /// Max Position Limit, pulses.
    MAX_POSITION_LIMIT: u32 = ("max_position_limit", 48, RW, E);
    /// Min Position Limit, pulses.
    MIN_POSITION_LIMIT: u32 = ("min_position_limit", 52, RW, E);
    /// Startup Configuration bits.
    STARTUP_CONFIGURATION: u8 = ("startup_configuration", 60, RW, E);
    /// PWM Slope (absent on the XM430).
    PWM_SLOPE: u8 = ("pwm_slope", 62, RW, E);
    /// Shutdown: which hardware errors drop torque.
    SHUTDOWN: u8 = ("shutdown", 63, RW, E);
    /// Torque Enable: the first RAM item.
    TORQUE_ENABLE: u8 = ("torque_enable", 64, RW, M);
    /// LED.
    LED: u8 = ("led", 65, RW, M);
    /// Status Return Level ([`StatusReturnLevel`]).
    STATUS_RETURN_LEVEL: u8 = ("status_return_level", 68, RW, M);
    /// Registered Instruction: a Reg Write awaits its Action.
    REGISTERED_INSTRUCTION: u8 = ("registered_instruction", 69, R, M);
    /// Hardware Error Status bits ([`crate::dynamixel::status::HardwareErrorStatus`]).
    HARDWARE_ERROR_STATUS: u8 = ("hardware_error_status", 70, R, M);
    /// Velocity I Gain.
    VELOCITY_I_GAIN: u16 = ("velocity_i_gain", 76, RW, M);
    /// Velocity P Gain.
    VELOCITY_P_GAIN: u16 = ("velocity_p_gain", 78, RW, M);
    /// Position D Gain.
    POSITION_D_GAIN: u16 = ("position_d_gain", 80, RW, M);
    /// Position I Gain.
    POSITION_I_GAIN: u16 = ("position_i_gain", 82, RW, M);
    /// Position P Gain.
    POSITION_P_GAIN: u16 = ("position_p_gain", 84, RW, M);
    /// Feedforward 2nd Gain.
    FEEDFORWARD_2ND_GAIN: u16 = ("feedforward_2nd_gain", 88, RW, M);
    /// Feedforward 1st Gain.
    FEEDFORWARD_1ST_GAIN: u16 = ("feedforward_1st_gain", 90, RW, M);
    /// Bus Watchdog, 20 ms units; reads -1 once tripped ([`super::BUS_WATCHDOG_TRIPPED`]).
    BUS_WATCHDOG: i8 = ("bus_watchdog", 98, RW, M);
    /// Goal PWM.
    GOAL_PWM: i16 = ("goal_pwm", 100, RW, M);
    /// Goal Current, the model's current unit.
    GOAL_CURRENT: i16 = ("goal_current", 102, RW, M);
    /// Goal Velocity, 0.229 rpm.
    GOAL_VELOCITY: i32 = ("goal_velocity", 104, RW, M);
    /// Profile Acceleration.
    PROFILE_ACCELERATION: u32 = ("profile_acceleration", 108, RW, M);
    /// Profile Velocity.
    PROFILE_VELOCITY: u32 = ("profile_velocity", 112, RW, M);
    /// Goal Position, pulses.
    GOAL_POSITION: i32 = ("goal_position", 116, RW, M);
    /// Realtime Tick, ms.
    REALTIME_TICK: u16 = ("realtime_tick", 120, R, M);
    /// Moving.
    MOVING: u8 = ("moving", 122, R, M);
    /// Moving Status bits.
    MOVING_STATUS: u8 = ("moving_status", 123, R, M);
    /// Present PWM.
    PRESENT_PWM: i16 = ("present_pwm", 124, R, M);
    /// Present Current, the model's current unit.
    PRESENT_CURRENT: i16 = ("present_current", 126, R, M);
    /// Present Velocity, 0.229 rpm.
    PRESENT_VELOCITY: i32 = ("present_velocity", 128, R, M);
    /// Present Position, pulses.
    PRESENT_POSITION: i32 = ("present_position", 132, R, M);
    /// Velocity Trajectory, 0.229 rpm.
    VELOCITY_TRAJECTORY: i32 = ("velocity_trajectory", 136, R, M);
    /// Position Trajectory, pulses.
    POSITION_TRAJECTORY: i32 = ("position_trajectory", 140, R, M);
    /// Present Input Voltage, 0.1 V.
    PRESENT_INPUT_VOLTAGE: u16 = ("present_input_voltage", 144, R, M);
    /// Present Temperature, °C.
    PRESENT_TEMPERATURE: u8 = ("present_temperature", 146, R, M);
    /// Backup Ready: a control-table backup is stored.
    BACKUP_READY: u8 = ("backup_ready", 147, R, M);
}

/// The first RAM address: EEPROM is everything below it.
pub const RAM_START: u16 = TORQUE_ENABLE.address();

/// Operating Mode (address 11) values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum OperatingMode {
    /// 0: Goal Current drives the motor.
    Current,
    /// 1: Goal Velocity, through the velocity loop.
    Velocity,
    /// 3: Goal Position within one turn, between the position limits.
    Position,
    /// 4: Goal Position over many turns.
    ExtendedPosition,
    /// 5: Goal Position over many turns with the current capped at Goal Current.
    CurrentBasedPosition,
    /// 16: Goal PWM drives the motor directly.
    Pwm,
}

impl OperatingMode {
    /// Every mode, in raw-value order.
    pub const ALL: [OperatingMode; 6] = [
        OperatingMode::Current,
        OperatingMode::Velocity,
        OperatingMode::Position,
        OperatingMode::ExtendedPosition,
        OperatingMode::CurrentBasedPosition,
        OperatingMode::Pwm,
    ];

    /// The raw values of [`Self::ALL`]: the only ones Operating Mode takes.
    pub(super) const RAW_VALUES: [i64; 6] = {
        let mut out = [0i64; 6];
        let mut i = 0;
        while i < 6 {
            out[i] = Self::ALL[i].raw() as i64;
            i += 1;
        }
        out
    };

    /// The value written to Operating Mode.
    pub const fn raw(self) -> u8 {
        match self {
            OperatingMode::Current => 0,
            OperatingMode::Velocity => 1,
            OperatingMode::Position => 3,
            OperatingMode::ExtendedPosition => 4,
            OperatingMode::CurrentBasedPosition => 5,
            OperatingMode::Pwm => 16,
        }
    }

    /// The mode of a raw Operating Mode value, if it is one.
    pub fn from_raw(raw: u8) -> Option<OperatingMode> {
        Self::ALL.into_iter().find(|m| m.raw() == raw)
    }

    /// Multi-turn modes, the only ones a spool can use: a spool's range crosses the
    /// 0/4095 wrap of single-turn position mode.
    pub fn suits_a_spool(self) -> bool {
        matches!(self, OperatingMode::ExtendedPosition | OperatingMode::CurrentBasedPosition)
    }
}

/// Status Return Level (address 68): the lowest level at which servos answer an
/// instruction: 0 answers only Ping, 1 also the read family, 2 everything.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum StatusReturnLevel {
    /// Replies to Ping only.
    PingOnly = 0,
    /// Replies to Ping and reads.
    Read = 1,
    /// Replies to every instruction.
    All = 2,
}

impl StatusReturnLevel {
    /// The value written to Status Return Level.
    pub fn raw(self) -> u8 {
        self as u8
    }
    /// The level of a raw value, if it is one.
    pub fn from_raw(raw: u8) -> Option<StatusReturnLevel> {
        [StatusReturnLevel::PingOnly, StatusReturnLevel::Read, StatusReturnLevel::All]
            .get(usize::from(raw))
            .copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_typed_item_is_its_row_in_every_models_table() {
        for model in Model::ALL {
            for item in ITEMS {
                let Ok(row) = item.row(model) else {
                    assert!(
                        model == Model::Xm430W350 && *item == PWM_SLOPE.item(),
                        "{model} lacks {}",
                        item.name
                    );
                    continue;
                };
                assert_eq!(
                    (row.address, row.size, row.signed),
                    (item.address, item.size, item.signed),
                    "{model}"
                );
                assert_eq!((row.access, row.area), (item.access, item.area), "{model} {}", item.name);
            }
            let fixed = model.table().iter().filter(|r| !r.name.starts_with("indirect_")).count();
            let typed = ITEMS.iter().filter(|i| i.row(model).is_ok()).count();
            assert_eq!(fixed, typed, "{model}: every item but the indirect ones has a constant");
        }
        for pair in ITEMS.windows(2) {
            assert!(pair[0].end() <= pair[1].address, "{} overlaps {}", pair[0].name, pair[1].name);
        }
    }

    #[test]
    fn typed_values_round_trip_through_their_bytes() {
        assert_eq!(PRESENT_CURRENT.decode(&[0xFF, 0xFF]), -1i16);
        assert_eq!(BUS_WATCHDOG.decode(&[0xFF]), -1i8);
        assert_eq!(VELOCITY_LIMIT.decode(&[0xFF, 0xFF, 0xFF, 0xFF]), u32::MAX);
        assert_eq!((-131_073i32).to_bytes(), [0xFF, 0xFF, 0xFD, 0xFF]);
        assert_eq!(GOAL_POSITION.decode(&(-131_073i32).to_bytes()), -131_073);
        assert_eq!(u8::from_raw(256), None);
        assert_eq!(i16::from_raw(-32768), Some(i16::MIN));
    }

    #[test]
    fn modes_and_levels_round_trip_through_their_raw_values() {
        for m in OperatingMode::ALL {
            assert_eq!(OperatingMode::from_raw(m.raw()), Some(m));
        }
        assert_eq!(OperatingMode::from_raw(2), None);
        assert_eq!(OperatingMode::CurrentBasedPosition.raw(), 5);
        for l in [StatusReturnLevel::PingOnly, StatusReturnLevel::Read, StatusReturnLevel::All] {
            assert_eq!(StatusReturnLevel::from_raw(l.raw()), Some(l));
        }
        assert_eq!(StatusReturnLevel::from_raw(3), None);
    }
}
