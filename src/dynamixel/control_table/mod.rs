//! Control tables as data, per servo model: every item's manufacturer name
//! (snake_case), address, size, access, area, range, shipped default and unit, with
//! conversions between raw register values and SI units.
//!
//! The three supported models share the X-series layout; `models` holds what
//! differs (defaults, ranges, the current unit, indirect-address blocks) and the motor
//! figures. An unknown model number is reported by number, never mapped to a guess.

mod indirect;
mod models;
pub mod regs;

use std::f64::consts::TAU;
use std::fmt;
use std::sync::OnceLock;

use models::Columns;
pub use models::MotorSpec;
pub use regs::*;

/// Errors of control-table lookups and conversions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlTableError {
    /// A Model Number (address 0) this crate has no control table for.
    #[error("unknown model number {number} (known: {})", known_models())]
    UnknownModel {
        /// The model number read or asked for.
        number: u16,
    },
    /// A model name this crate has no control table for.
    #[error("unknown model name {name:?} (known: {})", known_models())]
    UnknownModelName {
        /// The name asked for.
        name: String,
    },
    /// No item of that name in the model's control table.
    #[error("{model} has no register named {name:?}")]
    UnknownRegister {
        /// The model whose table was searched.
        model: Model,
        /// The item name asked for.
        name: String,
    },
    /// No item covers that address in the model's control table.
    #[error("{model} has no register at address {address}")]
    UnknownAddress {
        /// The model whose table was searched.
        model: Model,
        /// The control-table address asked for.
        address: u16,
    },
    /// A raw value outside the item's range.
    #[error("{name} = {value} is outside its range {min}..={max}")]
    OutOfRange {
        /// The item's name.
        name: &'static str,
        /// The raw value refused.
        value: i64,
        /// Smallest raw value the item takes.
        min: i64,
        /// Largest raw value the item takes.
        max: i64,
    },
    /// A raw value that is not one of the item's allowed codes.
    #[error("{name} = {value} is not one of {allowed:?}")]
    NotAllowed {
        /// The item's name.
        name: &'static str,
        /// The raw value refused.
        value: i64,
        /// The raw values the item takes.
        allowed: &'static [i64],
    },
    /// A value in SI units that no raw value of the item stands for.
    #[error("{value} {unit} is not a value {name} can hold")]
    NotRepresentable {
        /// The item's name.
        name: &'static str,
        /// The value refused, in `unit`.
        value: f64,
        /// The unit of `value`.
        unit: &'static str,
    },
}

fn known_models() -> String {
    Model::ALL.iter().map(|m| format!("{} = {}", m.name(), m.number())).collect::<Vec<_>>().join(", ")
}

/// A servo model this crate knows the control table of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Model {
    /// XM430-W350 (model number 1020).
    Xm430W350,
    /// XL330-M288 (model number 1200).
    Xl330M288,
    /// XC330-T288 (model number 1220).
    Xc330T288,
}

impl Model {
    /// Every known model.
    pub const ALL: [Model; 3] = [Model::Xm430W350, Model::Xl330M288, Model::Xc330T288];

    /// The model with this model number (address 0), if this crate knows it.
    pub fn from_number(number: u16) -> Option<Model> {
        Model::ALL.into_iter().find(|m| m.number() == number)
    }

    /// Like [`Model::from_number`], as an error that names the number.
    pub fn try_from_number(number: u16) -> Result<Model, ControlTableError> {
        Model::from_number(number).ok_or(ControlTableError::UnknownModel { number })
    }

    /// The model named `name` ("XC330-T288", case and `-`/`_` insensitive).
    pub fn from_name(name: &str) -> Result<Model, ControlTableError> {
        let norm = |s: &str| s.to_ascii_uppercase().replace('_', "-");
        Model::ALL
            .into_iter()
            .find(|m| norm(m.name()) == norm(name))
            .ok_or_else(|| ControlTableError::UnknownModelName { name: name.to_string() })
    }

    /// The model number the servo reports at address 0 and in a ping reply.
    pub fn number(self) -> u16 {
        self.columns().model_number as u16
    }

    /// The manufacturer's model name.
    pub fn name(self) -> &'static str {
        match self {
            Model::Xm430W350 => "XM430-W350",
            Model::Xl330M288 => "XL330-M288",
            Model::Xc330T288 => "XC330-T288",
        }
    }

    /// The model's control table.
    pub fn table(self) -> &'static ControlTable {
        static TABLES: [OnceLock<ControlTable>; 3] = [OnceLock::new(), OnceLock::new(), OnceLock::new()];
        TABLES[self as usize].get_or_init(|| ControlTable::build(self))
    }

    /// The motor figures at the recommended supply voltage.
    pub fn motor(self) -> MotorSpec {
        match self {
            Model::Xm430W350 => models::XM430_W350_MOTOR,
            Model::Xl330M288 => models::XL330_M288_MOTOR,
            Model::Xc330T288 => models::XC330_T288_MOTOR,
        }
    }

    /// Amperes per LSB of the current items (2.69 mA on XM430, 1 mA on the X330s).
    pub fn current_a_per_lsb(self) -> f64 {
        self.columns().current_a_per_lsb
    }

    fn columns(self) -> &'static Columns {
        match self {
            Model::Xm430W350 => &models::XM430_W350,
            Model::Xl330M288 => &models::XL330_M288,
            Model::Xc330T288 => &models::XC330_T288,
        }
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Who may access an item over the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Access {
    /// Read-only.
    R,
    /// Read and write.
    RW,
}

/// Where an item lives: EEPROM (kept over power cycles, writable only with torque off)
/// or RAM (reset to defaults at power-on and reboot).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Area {
    /// Non-volatile; writable only with torque off.
    Eeprom,
    /// Volatile; reset to defaults at power-on and reboot.
    Ram,
}

/// A bound on a goal item set by another item, checked on every write (a value
/// outside it is a Data Limit error, not a Data Range error).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// `-value..=value` of this item.
    Symmetric(Item),
    /// Between Min and Max Position Limit, in (single-turn) Position mode only.
    PositionWindow,
}

/// The unit of one LSB, and how it converts to SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unit {
    /// A plain number: IDs, modes, gains, flags.
    Raw,
    /// A bit field.
    Bits,
    /// A baud-rate code (0 = 9600 … 7 = 4.5 Mbit/s); SI value in bit/s.
    BaudCode,
    /// Encoder pulses: 2π/4096 rad.
    Pulse,
    /// 0.229 rpm, in rad/s.
    Rpm0229,
    /// Amperes per LSB.
    Amperes(f64),
    /// Volts per LSB.
    Volts(f64),
    /// Degrees Celsius.
    Celsius,
    /// 0.113 % of full PWM (885 = 100 %), in percent.
    PwmPercent,
    /// Seconds per LSB.
    Seconds(f64),
    /// 214.577 rev/min², in rad/s² (velocity-based profiles).
    ProfileAcceleration,
    /// Volts per second per LSB.
    VoltsPerSecond(f64),
}

/// Baud rate codes of the Baud Rate item (address 8), in bit/s.
pub const BAUD_RATES: [u32; 8] =
    [9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000];

/// The baud-rate code for `bps`, if there is one.
pub fn baud_code(bps: u32) -> Option<u8> {
    BAUD_RATES.iter().position(|&b| b == bps).map(|c| c as u8)
}

/// `bps` checked to be a rate the servos can be set to (a port at another rate reaches
/// none of them), with its code; checked before a port is opened.
pub fn check_baud(bps: u32) -> Result<u8, crate::dynamixel::ProtocolError> {
    baud_code(bps).ok_or(crate::dynamixel::ProtocolError::NotABaudRate { baud: bps })
}

/// One Return Delay Time unit (µs), and the largest delay (254 units).
pub const RETURN_DELAY_UNIT_US: u32 = 2;
/// Largest Return Delay Time, in µs (254 units of 2 µs).
pub const MAX_RETURN_DELAY_US: u32 = 508;

/// The Return Delay Time raw value for `us`: an even number of µs in 0..=508.
pub fn return_delay_code(us: u32) -> Result<u8, crate::dynamixel::ProtocolError> {
    if us <= MAX_RETURN_DELAY_US && us % RETURN_DELAY_UNIT_US == 0 {
        Ok((us / RETURN_DELAY_UNIT_US) as u8)
    } else {
        Err(crate::dynamixel::ProtocolError::NotAReturnDelay { us })
    }
}

/// Radians per encoder pulse.
pub const RAD_PER_PULSE: f64 = TAU / 4096.0;
/// rad/s per LSB of the velocity items (0.229 rpm).
pub const RAD_S_PER_VELOCITY_LSB: f64 = 0.229 * TAU / 60.0;
/// What a tripped Bus Watchdog reads (raw, signed): the servo stopped and refuses every
/// goal write (Data Range Error) until 0 is written.
pub const BUS_WATCHDOG_TRIPPED: i64 = -1;
/// rad/s² per LSB of Profile Acceleration (214.577 rev/min²).
pub const RAD_S2_PER_ACCELERATION_LSB: f64 = 214.577 * TAU / 3600.0;
/// Percent per LSB of the PWM items.
pub const PERCENT_PER_PWM_LSB: f64 = 100.0 / 885.0;

impl Unit {
    /// The SI (or customary) symbol of [`Unit::to_si`]'s result; empty for plain numbers.
    pub fn symbol(self) -> &'static str {
        match self {
            Unit::Raw | Unit::Bits => "",
            Unit::BaudCode => "bit/s",
            Unit::Pulse => "rad",
            Unit::Rpm0229 => "rad/s",
            Unit::Amperes(_) => "A",
            Unit::Volts(_) => "V",
            Unit::Celsius => "°C",
            Unit::PwmPercent => "%",
            Unit::Seconds(_) => "s",
            Unit::ProfileAcceleration => "rad/s²",
            Unit::VoltsPerSecond(_) => "V/s",
        }
    }

    /// SI value of one LSB, for the linear units.
    fn scale(self) -> Option<f64> {
        match self {
            Unit::Raw | Unit::Bits | Unit::Celsius => Some(1.0),
            Unit::BaudCode => None,
            Unit::Pulse => Some(RAD_PER_PULSE),
            Unit::Rpm0229 => Some(RAD_S_PER_VELOCITY_LSB),
            Unit::Amperes(a) => Some(a),
            Unit::Volts(v) => Some(v),
            Unit::PwmPercent => Some(PERCENT_PER_PWM_LSB),
            Unit::Seconds(s) => Some(s),
            Unit::ProfileAcceleration => Some(RAD_S2_PER_ACCELERATION_LSB),
            Unit::VoltsPerSecond(v) => Some(v),
        }
    }

    /// Converts a raw register value to SI; a baud code outside the table gives NaN.
    pub fn to_si(self, raw: i64) -> f64 {
        match self.scale() {
            Some(scale) => raw as f64 * scale,
            None => {
                usize::try_from(raw).ok().and_then(|c| BAUD_RATES.get(c)).map_or(f64::NAN, |&b| f64::from(b))
            }
        }
    }

    /// The raw value nearest to `si`; `None` for a baud rate that has no code.
    pub fn from_si(self, si: f64) -> Option<i64> {
        if !si.is_finite() {
            return None;
        }
        match self.scale() {
            Some(scale) => Some((si / scale).round() as i64),
            None => BAUD_RATES.iter().position(|&b| f64::from(b) == si).map(|c| c as i64),
        }
    }
}

/// One item of a control table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Register {
    /// The manufacturer's name in snake_case (`goal_position`).
    pub name: &'static str,
    /// Control-table address of the first byte.
    pub address: u16,
    /// Size in bytes: 1, 2 or 4.
    pub size: u8,
    /// Read-only or read-write.
    pub access: Access,
    /// EEPROM or RAM.
    pub area: Area,
    /// Whether the bytes hold a two's-complement signed value.
    pub signed: bool,
    /// The range a write must fall in (Data Range error outside it).
    pub min: i64,
    /// Largest raw value a write may carry.
    pub max: i64,
    /// The value as shipped (for measured items: what a fresh servo reads).
    pub default: i64,
    /// What one raw count stands for.
    pub unit: Unit,
    /// A bound set by another item (Data Limit error outside it).
    pub limit: Option<Limit>,
    /// When not empty, the only values a write may carry (Operating Mode).
    pub values: &'static [i64],
}

impl Register {
    /// The row of `item` with its `(default, min, max)` and unit; no limit, any value.
    fn of(item: Item, (default, min, max): (i64, i64, i64), unit: Unit) -> Register {
        let Item { name, address, size, signed, access, area } = item;
        Register {
            name,
            address,
            size,
            access,
            area,
            signed,
            min,
            max,
            default,
            unit,
            limit: None,
            values: &[],
        }
    }

    /// The item without its range and unit.
    pub fn item(&self) -> Item {
        let Register { name, address, size, signed, access, area, .. } = *self;
        Item { name, address, size, signed, access, area }
    }

    /// One past the last byte of the item.
    pub fn end(&self) -> u16 {
        self.address + u16::from(self.size)
    }

    /// Whether the item covers byte `address`.
    pub fn contains(&self, address: u16) -> bool {
        (self.address..self.end()).contains(&address)
    }

    /// Whether the item can be written (access RW).
    pub fn is_writable(&self) -> bool {
        self.access == Access::RW
    }

    /// Converts a raw value to SI ([`Register::unit`]).
    pub fn to_si(&self, raw: i64) -> f64 {
        self.unit.to_si(raw)
    }

    /// The raw value for `si`, checked against the item's range.
    pub fn from_si(&self, si: f64) -> Result<i64, ControlTableError> {
        let raw = self.unit.from_si(si).ok_or(ControlTableError::NotRepresentable {
            name: self.name,
            value: si,
            unit: self.unit.symbol(),
        })?;
        self.check(raw)?;
        Ok(raw)
    }

    /// Checks `raw` against the item's range and allowed values.
    pub fn check(&self, raw: i64) -> Result<(), ControlTableError> {
        if raw < self.min || raw > self.max {
            return Err(ControlTableError::OutOfRange {
                name: self.name,
                value: raw,
                min: self.min,
                max: self.max,
            });
        }
        if !self.values.is_empty() && !self.values.contains(&raw) {
            return Err(ControlTableError::NotAllowed { name: self.name, value: raw, allowed: self.values });
        }
        Ok(())
    }

    /// The value held by `bytes` (little-endian, `size` bytes, sign-extended when signed).
    pub fn decode(&self, bytes: &[u8]) -> i64 {
        let mut le = [0u8; 8];
        let n = usize::from(self.size).min(bytes.len()).min(8);
        le[..n].copy_from_slice(&bytes[..n]);
        let unsigned = u64::from_le_bytes(le);
        if self.signed && n > 0 && n < 8 {
            let shift = 64 - 8 * n as u32;
            ((unsigned << shift) as i64) >> shift
        } else {
            unsigned as i64
        }
    }

    /// Writes `raw` as `size` little-endian bytes into `out` (truncating to the size).
    pub fn encode(&self, raw: i64, out: &mut [u8]) {
        let bytes = raw.to_le_bytes();
        let n = usize::from(self.size).min(out.len());
        out[..n].copy_from_slice(&bytes[..n]);
    }
}

/// A model's control table: its items in address order.
#[derive(Debug)]
pub struct ControlTable {
    model: Model,
    registers: Vec<Register>,
    /// For each byte address, 1 + the index of the item covering it (0 = gap).
    by_address: Vec<u16>,
    defaults: Vec<u8>,
    indirect: Vec<IndirectBlock>,
}

/// A block of indirect address items and the indirect data items they serve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IndirectBlock {
    /// Number of the first item (indirect_address_N / indirect_data_N).
    pub first_number: usize,
    /// Number of address/data item pairs in the block.
    pub count: usize,
    /// Address of indirect_address_{first_number}; items are 2 bytes each.
    pub address_start: u16,
    /// Address of indirect_data_{first_number}; items are 1 byte each.
    pub data_start: u16,
}

impl ControlTable {
    /// The model this table belongs to.
    pub fn model(&self) -> Model {
        self.model
    }

    /// The item named `name`.
    pub fn register(&self, name: &str) -> Option<&Register> {
        self.registers.iter().find(|r| r.name == name)
    }

    /// Like [`ControlTable::register`], as an error that names the model and the name.
    pub fn try_register(&self, name: &str) -> Result<&Register, ControlTableError> {
        self.register(name)
            .ok_or_else(|| ControlTableError::UnknownRegister { model: self.model, name: name.to_string() })
    }

    /// The item that covers byte `address` (not only the one starting there).
    pub fn at(&self, address: u16) -> Option<&Register> {
        let slot = *self.by_address.get(usize::from(address))?;
        (slot != 0).then(|| &self.registers[usize::from(slot - 1)])
    }

    /// The item starting exactly at `address`.
    pub fn starting_at(&self, address: u16) -> Option<&Register> {
        self.at(address).filter(|r| r.address == address)
    }

    /// Index into [`ControlTable::iter`] of the item covering `address`.
    pub fn index_at(&self, address: u16) -> Option<usize> {
        let slot = *self.by_address.get(usize::from(address))?;
        (slot != 0).then_some(usize::from(slot - 1))
    }

    /// Every item, in address order.
    pub fn iter(&self) -> std::slice::Iter<'_, Register> {
        self.registers.iter()
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.registers.len()
    }

    /// Whether the table has no items.
    pub fn is_empty(&self) -> bool {
        self.registers.is_empty()
    }

    /// One past the highest address of the table: reads beyond it are refused.
    pub fn size_bytes(&self) -> u16 {
        self.defaults.len() as u16
    }

    /// The memory image of a factory-fresh servo (gaps are zero).
    pub fn defaults(&self) -> &[u8] {
        &self.defaults
    }

    /// The indirect address blocks.
    pub fn indirect_blocks(&self) -> &[IndirectBlock] {
        &self.indirect
    }

    fn build(model: Model) -> ControlTable {
        let registers = layout(model);
        let size = registers.iter().map(|r| r.end()).max().unwrap_or(0);
        let mut by_address = vec![0u16; usize::from(size)];
        let mut defaults = vec![0u8; usize::from(size)];
        for (i, r) in registers.iter().enumerate() {
            for a in r.address..r.end() {
                by_address[usize::from(a)] = i as u16 + 1;
            }
            r.encode(r.default, &mut defaults[usize::from(r.address)..usize::from(r.end())]);
        }
        let indirect = model
            .columns()
            .indirect
            .iter()
            .map(|&(first_number, address_start, count, data_start)| IndirectBlock {
                first_number,
                count,
                address_start,
                data_start,
            })
            .collect();
        ControlTable { model, registers, by_address, defaults, indirect }
    }
}

impl<'a> IntoIterator for &'a ControlTable {
    type Item = &'a Register;
    type IntoIter = std::slice::Iter<'a, Register>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

/// The X-series layout with `model`'s columns filled in (e-manual control tables): each
/// typed item of [`regs`] with its `(default, min, max)` and unit on this model.
fn layout(model: Model) -> Vec<Register> {
    let c = model.columns();
    let amps = Unit::Amperes(c.current_a_per_lsb);
    let i32_min = i64::from(i32::MIN);
    let i32_max = i64::from(i32::MAX);
    fn row<T>(reg: Reg<T>, (default, min, max): (i64, i64, i64), unit: Unit) -> Register {
        Register::of(reg.item(), (default, min, max), unit)
    }
    let limited = |r: Register, limit: Limit| Register { limit: Some(limit), ..r };
    let mut regs = vec![
        row(MODEL_NUMBER, (c.model_number, 0, 65535), Unit::Raw),
        row(MODEL_INFORMATION, (0, 0, i64::from(u32::MAX)), Unit::Raw),
        row(FIRMWARE_VERSION, (52, 0, 255), Unit::Raw),
        row(ID, (1, 0, 252), Unit::Raw),
        row(BAUD_RATE, (1, 0, c.baud_rate_max), Unit::BaudCode),
        row(RETURN_DELAY_TIME, (250, 0, 254), Unit::Seconds(2e-6)),
        // The printed range is 0–5; bit 3 (torque on by goal update) postdates it.
        row(DRIVE_MODE, (0, 0, 13), Unit::Bits),
        Register {
            values: &OperatingMode::RAW_VALUES,
            ..row(OPERATING_MODE, (OperatingMode::Position.raw().into(), 0, 16), Unit::Raw)
        },
        row(SECONDARY_ID, (255, 0, 255), Unit::Raw),
        row(PROTOCOL_TYPE, c.protocol_type, Unit::Raw),
        row(HOMING_OFFSET, (0, -1_044_479, 1_044_479), Unit::Pulse),
        row(MOVING_THRESHOLD, (10, 0, 1023), Unit::Rpm0229),
        row(TEMPERATURE_LIMIT, (c.temperature_limit, 0, 100), Unit::Celsius),
        row(MAX_VOLTAGE_LIMIT, c.max_voltage_limit, Unit::Volts(0.1)),
        row(MIN_VOLTAGE_LIMIT, c.min_voltage_limit, Unit::Volts(0.1)),
        row(PWM_LIMIT, (885, 0, 885), Unit::PwmPercent),
        row(CURRENT_LIMIT, (c.current_limit_max, 0, c.current_limit_max), amps),
        row(VELOCITY_LIMIT, c.velocity_limit, Unit::Rpm0229),
        row(MAX_POSITION_LIMIT, (4095, 0, 4095), Unit::Pulse),
        row(MIN_POSITION_LIMIT, (0, 0, 4095), Unit::Pulse),
        row(STARTUP_CONFIGURATION, (0, 0, 3), Unit::Bits),
    ];
    if let Some((default, volts_per_s)) = c.pwm_slope {
        regs.push(row(PWM_SLOPE, (default, 1, 255), Unit::VoltsPerSecond(volts_per_s)));
    }
    let velocity_max = c.velocity_limit.2;
    let current_max = c.current_limit_max;
    regs.extend([
        row(SHUTDOWN, (c.shutdown, 0, 255), Unit::Bits),
        row(TORQUE_ENABLE, (0, 0, 1), Unit::Raw),
        row(LED, (0, 0, 1), Unit::Raw),
        row(STATUS_RETURN_LEVEL, (2, 0, 2), Unit::Raw),
        row(REGISTERED_INSTRUCTION, (0, 0, 1), Unit::Raw),
        row(HARDWARE_ERROR_STATUS, (0, 0, 255), Unit::Bits),
        row(VELOCITY_I_GAIN, (c.velocity_i_gain, 0, 16383), Unit::Raw),
        row(VELOCITY_P_GAIN, (c.velocity_p_gain, 0, 16383), Unit::Raw),
        row(POSITION_D_GAIN, (0, 0, 16383), Unit::Raw),
        row(POSITION_I_GAIN, (0, 0, 16383), Unit::Raw),
        row(POSITION_P_GAIN, (c.position_p_gain, 0, 16383), Unit::Raw),
        row(FEEDFORWARD_2ND_GAIN, (0, 0, 16383), Unit::Raw),
        row(FEEDFORWARD_1ST_GAIN, (0, 0, 16383), Unit::Raw),
        // Reads -1 once tripped; writes take 0 (off, and clears a trip) to 127.
        row(BUS_WATCHDOG, (0, 0, 127), Unit::Seconds(0.02)),
        limited(row(GOAL_PWM, (885, -885, 885), Unit::PwmPercent), Limit::Symmetric(PWM_LIMIT.item())),
        limited(
            row(GOAL_CURRENT, (current_max, -current_max, current_max), amps),
            Limit::Symmetric(CURRENT_LIMIT.item()),
        ),
        limited(
            row(GOAL_VELOCITY, (0, -velocity_max, velocity_max), Unit::Rpm0229),
            Limit::Symmetric(VELOCITY_LIMIT.item()),
        ),
        row(PROFILE_ACCELERATION, (0, 0, 32767), Unit::ProfileAcceleration),
        row(PROFILE_VELOCITY, (0, 0, 32767), Unit::Rpm0229),
        limited(row(GOAL_POSITION, (0, -1_048_575, 1_048_575), Unit::Pulse), Limit::PositionWindow),
        row(REALTIME_TICK, (0, 0, 32767), Unit::Seconds(0.001)),
        row(MOVING, (0, 0, 1), Unit::Raw),
        row(MOVING_STATUS, (0, 0, 255), Unit::Bits),
        row(PRESENT_PWM, (0, -885, 885), Unit::PwmPercent),
        row(PRESENT_CURRENT, (0, -32768, 32767), amps),
        row(PRESENT_VELOCITY, (0, i32_min, i32_max), Unit::Rpm0229),
        row(PRESENT_POSITION, (0, i32_min, i32_max), Unit::Pulse),
        row(VELOCITY_TRAJECTORY, (0, i32_min, i32_max), Unit::Rpm0229),
        row(POSITION_TRAJECTORY, (0, i32_min, i32_max), Unit::Pulse),
        row(PRESENT_INPUT_VOLTAGE, (0, 0, 65535), Unit::Volts(0.1)),
        row(PRESENT_TEMPERATURE, (0, 0, 255), Unit::Celsius),
        row(BACKUP_READY, (0, 0, 1), Unit::Raw),
    ]);
    for &(first, address_start, count, data_start) in c.indirect {
        for k in 0..count {
            let n = first + k;
            let item = Item {
                name: indirect::INDIRECT_ADDRESS[n - 1],
                address: address_start + 2 * k as u16,
                size: 2,
                signed: false,
                access: Access::RW,
                area: Area::Ram,
            };
            let target = i64::from(data_start) + k as i64;
            regs.push(Register::of(item, (target, i64::from(RAM_START), c.indirect_target_max), Unit::Raw));
        }
        for k in 0..count {
            let n = first + k;
            let item = Item {
                name: indirect::INDIRECT_DATA[n - 1],
                address: data_start + k as u16,
                size: 1,
                signed: false,
                access: Access::RW,
                area: Area::Ram,
            };
            regs.push(Register::of(item, (0, 0, 255), Unit::Raw));
        }
    }
    regs.sort_by_key(|r| r.address);
    regs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_numbers_map_both_ways_and_unknown_ones_are_reported_by_number() {
        for m in Model::ALL {
            assert_eq!(Model::from_number(m.number()), Some(m));
            assert_eq!(Model::from_name(m.name()).unwrap(), m);
        }
        assert_eq!(Model::from_number(1030), None, "XM430-W210 is a different model");
        let err = Model::try_from_number(1030).unwrap_err();
        assert!(err.to_string().contains("1030"), "{err}");
        assert!(Model::from_name("xc330_t288").is_ok());
    }

    #[test]
    fn a_baud_and_a_return_delay_are_the_ones_every_models_table_takes() {
        for m in Model::ALL {
            let rdt = m.table().register("return_delay_time").unwrap();
            assert_eq!(rdt.max, i64::from(MAX_RETURN_DELAY_US / RETURN_DELAY_UNIT_US), "{m}");
            assert!((rdt.to_si(1) - f64::from(RETURN_DELAY_UNIT_US) * 1e-6).abs() < 1e-15, "{m}");
            assert!(m.table().register("baud_rate").unwrap().max < BAUD_RATES.len() as i64, "{m}");
        }
        assert_eq!(return_delay_code(0), Ok(0));
        assert_eq!(return_delay_code(508), Ok(254));
        for us in [1, 509, 510, u32::MAX] {
            assert_eq!(return_delay_code(us), Err(crate::dynamixel::ProtocolError::NotAReturnDelay { us }));
        }
        assert_eq!(check_baud(57_600), Ok(1));
        for baud in [0, 123, 250_000, u32::MAX] {
            let err = check_baud(baud).unwrap_err();
            assert_eq!(err, crate::dynamixel::ProtocolError::NotABaudRate { baud });
            assert!(err.to_string().contains("9600, 57600, 115200, 1000000"), "{err}");
        }
    }

    #[test]
    fn items_do_not_overlap_and_defaults_fit_their_ranges() {
        for m in Model::ALL {
            let t = m.table();
            for pair in t.registers.windows(2) {
                assert!(pair[0].end() <= pair[1].address, "{m}: {} overlaps {}", pair[0].name, pair[1].name);
            }
            for r in t.iter() {
                assert!(matches!(r.size, 1 | 2 | 4), "{m}: {}", r.name);
                assert!(r.min <= r.default && r.default <= r.max, "{m}: {} default {}", r.name, r.default);
                assert_eq!(r.area == Area::Eeprom, r.address < 64, "{m}: {}", r.name);
                assert_eq!(t.register(r.name), Some(r));
                assert_eq!(t.starting_at(r.address), Some(r));
            }
        }
    }

    #[test]
    fn the_manuals_addresses_and_defaults() {
        let xc = Model::Xc330T288.table();
        let gp = xc.register("goal_position").unwrap();
        assert_eq!(
            (gp.address, gp.size, gp.access, gp.area, gp.signed),
            (116, 4, Access::RW, Area::Ram, true)
        );
        assert_eq!(xc.register("current_limit").unwrap().default, 910);
        assert_eq!(xc.register("return_delay_time").unwrap().default, 250);
        assert_eq!(xc.at(134).unwrap().name, "present_position");
        assert!(xc.at(14).is_none(), "14-19 is a gap");
        assert_eq!(xc.register("indirect_address_20").unwrap().address, 206);
        assert_eq!(xc.register("indirect_address_20").unwrap().default, 227);
        assert!(xc.register("indirect_address_21").is_none());
        assert_eq!(xc.size_bytes(), 228);
        let xm = Model::Xm430W350.table();
        assert!(xm.register("pwm_slope").is_none());
        assert_eq!(xm.register("indirect_data_56").unwrap().address, 661);
        assert_eq!(xm.register("indirect_address_29").unwrap().address, 578);
        assert_eq!(xm.register("velocity_limit").unwrap().default, 200);
        assert_eq!(xm.register("baud_rate").unwrap().max, 7);
        assert_eq!(Model::Xl330M288.table().register("baud_rate").unwrap().max, 6);
        assert_eq!(Model::Xl330M288.table().register("shutdown").unwrap().default, 0x35);
    }

    #[test]
    fn conversions_to_and_from_si() {
        let xm = Model::Xm430W350.table();
        let xc = Model::Xc330T288.table();
        let pos = xc.register("present_position").unwrap();
        assert!((pos.to_si(4096) - TAU).abs() < 1e-12);
        assert!((xm.register("present_current").unwrap().to_si(100) - 0.269).abs() < 1e-12);
        assert!((xc.register("present_current").unwrap().to_si(100) - 0.1).abs() < 1e-12);
        assert!((xc.register("present_velocity").unwrap().to_si(1) - 0.023980823).abs() < 1e-8);
        assert!((xc.register("present_input_voltage").unwrap().to_si(111) - 11.1).abs() < 1e-12);
        assert!((xc.register("return_delay_time").unwrap().to_si(250) - 500e-6).abs() < 1e-15);
        assert_eq!(xc.register("baud_rate").unwrap().to_si(3), 1_000_000.0);
        assert_eq!(xc.register("baud_rate").unwrap().from_si(4_000_000.0), Ok(6));
        assert!(xc.register("baud_rate").unwrap().from_si(4_500_000.0).is_err(), "no 4.5 Mbit/s on X330");
        assert!(xc.register("baud_rate").unwrap().from_si(12_345.0).is_err());
        let gc = xc.register("goal_current").unwrap();
        assert_eq!(gc.from_si(0.3), Ok(300));
        assert!(matches!(gc.from_si(2.0), Err(ControlTableError::OutOfRange { value: 2000, .. })));
        let om = xc.register("operating_mode").unwrap();
        assert!(matches!(om.check(2), Err(ControlTableError::NotAllowed { .. })));
        assert!(om.check(16).is_ok());
    }

    #[test]
    fn signed_items_round_trip_through_bytes() {
        let xc = Model::Xc330T288.table();
        let cur = xc.register("present_current").unwrap();
        let mut b = [0u8; 2];
        cur.encode(-1, &mut b);
        assert_eq!(b, [0xFF, 0xFF]);
        assert_eq!(cur.decode(&b), -1);
        let limit = xc.register("velocity_limit").unwrap();
        assert_eq!(limit.decode(&[0xFF, 0xFF, 0xFF, 0xFF]), 4_294_967_295, "unsigned stays unsigned");
        let pos = xc.register("goal_position").unwrap();
        let mut b = [0u8; 4];
        pos.encode(-131_073, &mut b);
        assert_eq!(b, [0xFF, 0xFF, 0xFD, 0xFF]);
        assert_eq!(pos.decode(&b), -131_073);
    }

    #[test]
    fn motor_constants_follow_from_the_spec_sheet() {
        let m = Model::Xc330T288.motor();
        assert!((m.torque_constant_nm_per_a() - 1.15).abs() < 1e-9);
        assert!((m.rotor_torque_constant_nm_per_a() - 1.15 / 288.35).abs() < 1e-12);
        assert!((m.resistance_ohm() - 13.875).abs() < 1e-9);
        assert!(
            (m.speed_torque_slope_nm_s_per_rad() - 0.92 / (65.0 * std::f64::consts::TAU / 60.0)).abs()
                < 1e-12
        );
    }

    #[test]
    fn an_unpowered_gear_train_holds_tenths_of_a_newton_metre() {
        let holds = |m: Model| m.motor().backdrive_friction_nm();
        assert!((holds(Model::Xc330T288) - 0.385).abs() < 0.005, "{}", holds(Model::Xc330T288));
        assert!((holds(Model::Xl330M288) - 0.161).abs() < 0.005, "{}", holds(Model::Xl330M288));
        assert!((holds(Model::Xm430W350) - 1.63).abs() < 0.01, "{}", holds(Model::Xm430W350));
        // Each below its stall torque: a servo can still wind against its own train.
        for m in Model::ALL {
            assert!(holds(m) < 0.5 * m.motor().stall_torque_nm, "{m:?}");
        }
    }
}
