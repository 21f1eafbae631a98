//! Servo configuration (`firmware-config/<hand>.ron`): the settings every spool servo of
//! a hand must carry, in the units people think in, checked against each model's limits,
//! and turned into the register writes that put them on a servo.
//!
//! - [`models`]: the per-model maxima and units this needs.
//! - [`registers`]: settings -> ordered (register, raw value) writes, and back.
//!
//! - [`bus`]: diff, apply (verified) and pull over a live bus.

pub mod bus;
pub mod models;
pub mod registers;

use models::{baud_code, find_model, ModelLimits, MODELS};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub use crate::dynamixel::control_table::{OperatingMode, StatusReturnLevel};
pub use registers::{
    diff_registers, register_writes, servo_config_from_registers, RegisterDiff, RegisterWrite,
};

/// A bus failure while talking to one servo: which servo, what was being done, the
/// driver's error. The configuration and calibration layers both carry it.
#[derive(Debug, thiserror::Error)]
#[error("servo {id}: {action}: {source}")]
pub struct ServoBusError {
    /// The servo ID being talked to.
    pub id: u8,
    /// What was being done (`pinging`, `reading Current Limit`, ...).
    pub action: &'static str,
    /// The driver's error.
    #[source]
    pub source: crate::dynamixel::DriverError,
}

impl ServoBusError {
    /// For `map_err`: the driver's error of `action` on servo `id` (`?` turns it into
    /// the layer's error).
    pub fn of(id: u8, action: &'static str) -> impl FnOnce(crate::dynamixel::DriverError) -> ServoBusError {
        move |source| ServoBusError { id, action, source }
    }
}

/// Errors of the configuration layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// Not valid RON for this format.
    #[error(transparent)]
    Parse(#[from] crate::ron_file::FileParseError),
    /// A value that no servo of that model accepts, or that breaks a rule of the file.
    #[error("{}: servo {id}: {field}: {reason}", path.display())]
    Invalid {
        /// The file holding the value.
        path: PathBuf,
        /// The servo ID whose entry holds the value.
        id: u8,
        /// The configuration field at fault (`baud`, `gains`, ...).
        field: &'static str,
        /// Why the value is refused.
        reason: String,
    },
    /// The file as a whole is unusable (no servos, no hand name).
    #[error("{}: {reason}", path.display())]
    Empty {
        /// The unusable file.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// The file could not be read.
    #[error("reading {}: {source}", path.display())]
    Io {
        /// The file that could not be read.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The configuration could not be turned into RON text.
    #[error("could not write the configuration as RON: {message}")]
    Serialize {
        /// What the RON serializer reported.
        message: String,
    },
    /// A register value read from a servo that the configuration cannot express.
    #[error("servo {id}: register {register} holds {raw}, which {reason}")]
    BadRegister {
        /// The servo ID the register was read from.
        id: u8,
        /// The register's control-table name.
        register: &'static str,
        /// The raw value the register holds.
        raw: u32,
        /// Why the configuration cannot express it.
        reason: String,
    },
    /// A register needed to describe a servo was not supplied.
    #[error("servo {id}: register {register} was not read")]
    MissingRegister {
        /// The servo ID being described.
        id: u8,
        /// The control-table name of the missing register.
        register: &'static str,
    },
    /// The bus failed (not a refusal of one value, which an apply report carries).
    #[error(transparent)]
    Bus(#[from] ServoBusError),
}

/// The servo configuration of one hand.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfigFile {
    /// Name of the hand this file configures (not empty).
    pub hand: String,
    /// One entry per spool servo; IDs are unique.
    pub servos: Vec<ServoConfig>,
}

/// Everything configured on one servo.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfig {
    /// Servo ID on the bus (0..=252).
    pub id: u8,
    /// Model name as the manufacturer writes it: `XC330-T288`.
    pub model: String,
    /// Baud rate in bps; must be one the model supports.
    pub baud: u32,
    /// Return Delay Time, in µs (the register counts 2 µs).
    pub return_delay_us: u32,
    /// Drive Mode bits (direction, torque-on by goal update).
    pub drive_mode: DriveMode,
    /// Operating Mode; must be a multi-turn mode that can drive a spool.
    pub operating_mode: OperatingMode,
    /// Current Limit in mA: the ceiling on Goal Current, so on tendon tension.
    pub current_limit_ma: f64,
    /// Min/Max Position Limit (used by single-turn position mode only).
    pub position_limits: PositionLimits,
    /// Position and velocity controller gains.
    pub gains: Gains,
    /// The servo's own motion profile.
    pub profile: Profile,
    /// Which instructions the servo answers with a status packet.
    pub status_return_level: StatusReturnLevel,
    /// Conditions that latch a hardware error and drop torque.
    pub shutdown: Vec<ShutdownCondition>,
    /// Bus Watchdog in ms (multiples of 20; 0 = off): the servo stops when the controller
    /// goes quiet this long.
    pub bus_watchdog_ms: u32,
}

/// Drive Mode bits other than the profile type, which [`Profile`] sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveMode {
    /// Bit 0: reverse the direction of position and velocity.
    pub reverse: bool,
    /// Bit 3: a goal written with torque off turns torque on.
    pub torque_on_by_goal_update: bool,
}

/// Min/Max Position Limit, in encoder ticks (0..=4095, min <= max).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionLimits {
    /// Min Position Limit, in ticks.
    pub min_ticks: u32,
    /// Max Position Limit, in ticks.
    pub max_ticks: u32,
}

/// Controller gains, raw as the servo takes them (0..=16383).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// Position P Gain.
    pub position_p: u16,
    /// Position I Gain.
    pub position_i: u16,
    /// Position D Gain.
    pub position_d: u16,
    /// Velocity P Gain.
    pub velocity_p: u16,
    /// Velocity I Gain.
    pub velocity_i: u16,
}

/// The servo's own motion profile; `Off` when the controller streams its own trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Profile {
    /// No profile: each goal is taken at once.
    Off,
    /// Speed and acceleration caps (0.229 rpm and 214.577 rev/min² units on the servo).
    VelocityBased {
        /// Profile Velocity cap in rpm (> 0).
        velocity_rpm: f64,
        /// Profile Acceleration cap in rev/min² (0 = rectangular velocity profile).
        acceleration_rev_per_min2: f64,
    },
    /// Each move takes `duration_ms`, accelerating for `acceleration_ms`.
    TimeBased {
        /// Time each move takes, in ms (1..=32767).
        duration_ms: u32,
        /// Time spent accelerating, in ms (at most half of `duration_ms`).
        acceleration_ms: u32,
    },
}

/// A hardware fault that, when enabled in Shutdown, latches an error and drops torque.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ShutdownCondition {
    /// Input voltage outside the allowed range.
    InputVoltage,
    /// Internal temperature above the Temperature Limit.
    Overheating,
    /// Motor encoder fault.
    MotorEncoder,
    /// Electrical shock on the circuit, or too little power to drive the motor.
    ElectricalShock,
    /// Persistent load above the servo's maximum output.
    Overload,
}

impl ShutdownCondition {
    /// Every condition, in bit order.
    pub const ALL: [ShutdownCondition; 5] = [
        ShutdownCondition::InputVoltage,
        ShutdownCondition::Overheating,
        ShutdownCondition::MotorEncoder,
        ShutdownCondition::ElectricalShock,
        ShutdownCondition::Overload,
    ];

    /// Its bit in the Shutdown and Hardware Error Status registers.
    pub fn mask(self) -> u8 {
        use crate::dynamixel::status::HardwareErrorStatus as H;
        match self {
            ShutdownCondition::InputVoltage => H::INPUT_VOLTAGE,
            ShutdownCondition::Overheating => H::OVERHEATING,
            ShutdownCondition::MotorEncoder => H::MOTOR_ENCODER,
            ShutdownCondition::ElectricalShock => H::ELECTRICAL_SHOCK,
            ShutdownCondition::Overload => H::OVERLOAD,
        }
    }
}

/// Largest raw gain.
pub const MAX_GAIN: u16 = 16_383;
/// Largest raw Profile Velocity / Profile Acceleration.
pub const MAX_PROFILE_RAW: u32 = 32_767;
/// Largest Return Delay Time in µs (254 units of 2 µs).
pub use crate::dynamixel::control_table::MAX_RETURN_DELAY_US;
/// Largest Bus Watchdog in ms (127 units of 20 ms).
pub const MAX_BUS_WATCHDOG_MS: u32 = 2540;
/// Largest single-turn position.
pub const MAX_SINGLE_TURN_TICKS: u32 = 4095;

impl ServoConfig {
    /// Checks every value against `model`'s limits; the error names servo and field.
    pub fn validate(&self, path: &Path, model: &ModelLimits) -> Result<(), ConfigError> {
        let bad = |field: &'static str, reason: String| ConfigError::Invalid {
            path: path.to_owned(),
            id: self.id,
            field,
            reason,
        };
        if self.id > crate::dynamixel::packet::MAX_ID {
            return Err(bad(
                "id",
                format!("{} is above {}, the largest servo ID", self.id, crate::dynamixel::packet::MAX_ID),
            ));
        }
        if baud_code(model, self.baud).is_none() {
            let supported: Vec<String> = models::BAUD_RATES[..=usize::from(model.max_baud_code)]
                .iter()
                .map(|b| b.to_string())
                .collect();
            return Err(bad(
                "baud",
                format!(
                    "{} cannot run at {} bps; it supports {}",
                    model.name,
                    self.baud,
                    supported.join(", ")
                ),
            ));
        }
        if crate::dynamixel::control_table::return_delay_code(self.return_delay_us).is_err() {
            return Err(bad(
                "return_delay_us",
                format!(
                    "{} µs is not an even number of µs in 0..={MAX_RETURN_DELAY_US}",
                    self.return_delay_us
                ),
            ));
        }
        if !self.operating_mode.suits_a_spool() {
            return Err(bad(
                "operating_mode",
                format!(
                    "{:?} cannot drive a spool: use ExtendedPosition or CurrentBasedPosition (multi-turn)",
                    self.operating_mode
                ),
            ));
        }
        let max_ma = model.current_limit_max_ma();
        if !(self.current_limit_ma.is_finite() && self.current_limit_ma >= 0.0) {
            return Err(bad(
                "current_limit_ma",
                format!("{} is not a non-negative number", self.current_limit_ma),
            ));
        }
        if registers::current_raw(self.current_limit_ma, model) > u32::from(model.current_limit_max_raw) {
            return Err(bad(
                "current_limit_ma",
                format!("{} mA is above the {} maximum of {max_ma:.0} mA", self.current_limit_ma, model.name),
            ));
        }
        let PositionLimits { min_ticks, max_ticks } = self.position_limits;
        if max_ticks > MAX_SINGLE_TURN_TICKS || min_ticks > max_ticks {
            return Err(bad(
                "position_limits",
                format!("min {min_ticks}, max {max_ticks}: need min <= max <= {MAX_SINGLE_TURN_TICKS}"),
            ));
        }
        let g = self.gains;
        for (name, v) in [
            ("position_p", g.position_p),
            ("position_i", g.position_i),
            ("position_d", g.position_d),
            ("velocity_p", g.velocity_p),
            ("velocity_i", g.velocity_i),
        ] {
            if v > MAX_GAIN {
                return Err(bad("gains", format!("{name} {v} is above {MAX_GAIN}")));
            }
        }
        match self.profile {
            Profile::Off => {}
            Profile::VelocityBased { velocity_rpm, acceleration_rev_per_min2 } => {
                if !(velocity_rpm.is_finite() && velocity_rpm > 0.0) {
                    return Err(bad(
                        "profile",
                        format!("velocity_rpm {velocity_rpm} must be positive (use Off for no profile)"),
                    ));
                }
                for (what, v, unit) in [
                    ("velocity_rpm", velocity_rpm, registers::PROFILE_VELOCITY_UNIT_RPM),
                    (
                        "acceleration_rev_per_min2",
                        acceleration_rev_per_min2,
                        registers::PROFILE_ACCELERATION_UNIT,
                    ),
                ] {
                    // Acceleration 0 is a rectangular velocity profile.
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(bad("profile", format!("{what} {v} must be a non-negative number")));
                    }
                    if (v / unit).round() > f64::from(MAX_PROFILE_RAW) {
                        return Err(bad(
                            "profile",
                            format!(
                                "{what} {v} is above the maximum {:.1}",
                                f64::from(MAX_PROFILE_RAW) * unit
                            ),
                        ));
                    }
                }
            }
            Profile::TimeBased { duration_ms, acceleration_ms } => {
                if duration_ms == 0 || duration_ms > MAX_PROFILE_RAW {
                    return Err(bad(
                        "profile",
                        format!("duration_ms {duration_ms} is not in 1..={MAX_PROFILE_RAW}"),
                    ));
                }
                if acceleration_ms > duration_ms / 2 {
                    return Err(bad(
                        "profile",
                        format!("acceleration_ms {acceleration_ms} is more than half of duration_ms {duration_ms}"),
                    ));
                }
            }
        }
        let mut seen = Vec::new();
        for c in &self.shutdown {
            if seen.contains(c) {
                return Err(bad("shutdown", format!("{c:?} is listed twice")));
            }
            seen.push(*c);
        }
        if self.bus_watchdog_ms > MAX_BUS_WATCHDOG_MS || self.bus_watchdog_ms % 20 != 0 {
            return Err(bad(
                "bus_watchdog_ms",
                format!(
                    "{} ms is not a multiple of 20 ms in 0..={MAX_BUS_WATCHDOG_MS}",
                    self.bus_watchdog_ms
                ),
            ));
        }
        Ok(())
    }
}

impl ServoConfigFile {
    /// Validates against the built-in model table.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        self.validate_with(path, &*MODELS)
    }

    /// Validates against `models` (a control-table module can supply its own).
    pub fn validate_with(&self, path: &Path, models: &[ModelLimits]) -> Result<(), ConfigError> {
        if self.hand.trim().is_empty() {
            return Err(ConfigError::Empty { path: path.to_owned(), reason: "hand name is empty".into() });
        }
        if self.servos.is_empty() {
            return Err(ConfigError::Empty { path: path.to_owned(), reason: "no servos listed".into() });
        }
        let mut first_entry: HashMap<u8, usize> = HashMap::new();
        for (i, servo) in self.servos.iter().enumerate() {
            if let Some(prev) = first_entry.insert(servo.id, i) {
                return Err(ConfigError::Invalid {
                    path: path.to_owned(),
                    id: servo.id,
                    field: "id",
                    reason: format!("duplicate: entries {} and {} both use it", prev + 1, i + 1),
                });
            }
            let model = find_model(models, &servo.model).ok_or_else(|| ConfigError::Invalid {
                path: path.to_owned(),
                id: servo.id,
                field: "model",
                reason: format!(
                    "unknown model `{}`; known: {}",
                    servo.model,
                    models.iter().map(|m| m.name).collect::<Vec<_>>().join(", ")
                ),
            })?;
            servo.validate(path, model)?;
        }
        Ok(())
    }

    /// Parses and validates; `path` is only used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<ServoConfigFile, ConfigError> {
        let file: ServoConfigFile = crate::ron_file::parse(text, crate::ron_file::Optionals::Wrapped)
            .map_err(|e| ConfigError::Parse(e.in_file(path)))?;
        file.validate(path)?;
        Ok(file)
    }

    /// Reads, parses and validates the file at `path`.
    pub fn load(path: &Path) -> Result<ServoConfigFile, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Io { path: path.to_owned(), source })?;
        Self::parse(&text, path)
    }

    /// The file as RON text (for `config pull`).
    pub fn to_text(&self) -> Result<String, ConfigError> {
        let pretty = ron::ser::PrettyConfig::new().depth_limit(4);
        ron::ser::to_string_pretty(self, pretty)
            .map(|s| s + "\n")
            .map_err(|e| ConfigError::Serialize { message: e.to_string() })
    }

    /// The entry for servo `id`, if listed.
    pub fn servo(&self, id: u8) -> Option<&ServoConfig> {
        self.servos.iter().find(|s| s.id == id)
    }
}

/// Where the servo configuration of hand `hand_name` is kept unless another file is named:
/// `firmware-config/<hand>.ron`, relative to the working directory.
pub fn default_path(hand_name: &str) -> PathBuf {
    PathBuf::from("firmware-config").join(format!("{hand_name}.ron"))
}

/// The servo configuration a run of hand `hand_name` checks the bus against: `chosen`, else
/// [`default_path`] where it exists; none otherwise (the servo models are then checked
/// against the calibration only).
pub fn source(hand_name: &str, chosen: Option<&Path>) -> Option<PathBuf> {
    match chosen {
        Some(path) => Some(path.to_owned()),
        None => Some(default_path(hand_name)).filter(|p| p.exists()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_configuration_wins_else_the_hands_own_where_it_exists() {
        // Tests run in the package root, where the shipped configurations are.
        assert_eq!(source("test-finger", None), Some(PathBuf::from("firmware-config/test-finger.ron")));
        assert_eq!(source("no-such-hand", None), None);
        let named = Path::new("elsewhere/x.ron");
        assert_eq!(source("test-finger", Some(named)), Some(named.to_owned()), "named, used even if absent");
    }

    pub(crate) fn spool_servo(id: u8) -> ServoConfig {
        ServoConfig {
            id,
            model: "XC330-T288".into(),
            baud: 1_000_000,
            return_delay_us: 0,
            drive_mode: DriveMode { reverse: false, torque_on_by_goal_update: false },
            operating_mode: OperatingMode::CurrentBasedPosition,
            current_limit_ma: 500.0,
            position_limits: PositionLimits { min_ticks: 0, max_ticks: 4095 },
            gains: Gains { position_p: 900, position_i: 0, position_d: 0, velocity_p: 40, velocity_i: 1200 },
            profile: Profile::Off,
            status_return_level: StatusReturnLevel::All,
            shutdown: vec![
                ShutdownCondition::Overheating,
                ShutdownCondition::ElectricalShock,
                ShutdownCondition::Overload,
            ],
            bus_watchdog_ms: 100,
        }
    }

    fn file_of(servos: Vec<ServoConfig>) -> ServoConfigFile {
        ServoConfigFile { hand: "h".into(), servos }
    }

    fn invalid_field(file: &ServoConfigFile) -> (u8, &'static str, String) {
        match file.validate(Path::new("f.ron")) {
            Err(ConfigError::Invalid { id, field, reason, .. }) => (id, field, reason),
            other => panic!("expected Invalid, got {other:?}"),
        }
    }

    #[test]
    fn a_good_file_round_trips_through_text() {
        let file = file_of(vec![spool_servo(1), spool_servo(2)]);
        file.validate(Path::new("f.ron")).unwrap();
        let text = file.to_text().unwrap();
        assert_eq!(ServoConfigFile::parse(&text, Path::new("f.ron")).unwrap(), file);
    }

    #[test]
    fn duplicate_and_out_of_range_ids_are_refused() {
        let (id, field, reason) =
            invalid_field(&file_of(vec![spool_servo(3), spool_servo(4), spool_servo(3)]));
        assert_eq!((id, field), (3, "id"));
        assert_eq!(reason, "duplicate: entries 1 and 3 both use it");
        let (id, field, _) = invalid_field(&file_of(vec![spool_servo(253)]));
        assert_eq!((id, field), (253, "id"));
    }

    #[test]
    fn values_beyond_the_model_are_refused() {
        let mut s = spool_servo(1);
        s.current_limit_ma = 911.0;
        let (_, field, reason) = invalid_field(&file_of(vec![s.clone()]));
        assert_eq!(field, "current_limit_ma");
        assert_eq!(reason, "911 mA is above the XC330-T288 maximum of 910 mA");
        // The same current is fine on an XM430 (2.69 mA units, up to 3209 mA).
        s.model = "XM430-W350".into();
        file_of(vec![s.clone()]).validate(Path::new("f.ron")).unwrap();
        s.current_limit_ma = 3300.0;
        assert_eq!(invalid_field(&file_of(vec![s])).1, "current_limit_ma");

        let mut s = spool_servo(1);
        s.baud = 4_500_000;
        let (_, field, reason) = invalid_field(&file_of(vec![s]));
        assert_eq!(field, "baud");
        assert_eq!(reason, "XC330-T288 cannot run at 4500000 bps; it supports 9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000");

        type Breaker = fn(&mut ServoConfig);
        let cases: Vec<(Breaker, &str)> = vec![
            (|s| s.model = "XH540".into(), "model"),
            (|s| s.return_delay_us = 3, "return_delay_us"),
            (|s| s.return_delay_us = 510, "return_delay_us"),
            (|s| s.operating_mode = OperatingMode::Position, "operating_mode"),
            (|s| s.current_limit_ma = f64::NAN, "current_limit_ma"),
            (|s| s.position_limits = PositionLimits { min_ticks: 10, max_ticks: 5 }, "position_limits"),
            (|s| s.position_limits.max_ticks = 4096, "position_limits"),
            (|s| s.gains.position_d = 16_384, "gains"),
            (
                |s| {
                    s.profile = Profile::VelocityBased { velocity_rpm: 0.0, acceleration_rev_per_min2: 100.0 }
                },
                "profile",
            ),
            (
                |s| {
                    s.profile =
                        Profile::VelocityBased { velocity_rpm: 8000.0, acceleration_rev_per_min2: 100.0 }
                },
                "profile",
            ),
            (|s| s.profile = Profile::TimeBased { duration_ms: 100, acceleration_ms: 60 }, "profile"),
            (|s| s.shutdown.push(ShutdownCondition::Overload), "shutdown"),
            (|s| s.bus_watchdog_ms = 30, "bus_watchdog_ms"),
            (|s| s.bus_watchdog_ms = 2560, "bus_watchdog_ms"),
        ];
        for (break_it, expected_field) in cases {
            let mut s = spool_servo(7);
            break_it(&mut s);
            let (id, field, reason) = invalid_field(&file_of(vec![s]));
            assert_eq!((id, field), (7, expected_field), "{reason}");
        }
    }

    #[test]
    fn model_maxima_can_come_from_the_caller() {
        let strict = [ModelLimits { current_limit_max_raw: 300, ..MODELS[2] }];
        let file = file_of(vec![spool_servo(1)]);
        assert!(file.validate(Path::new("f.ron")).is_ok());
        assert!(matches!(
            file.validate_with(Path::new("f.ron"), &strict),
            Err(ConfigError::Invalid { field: "current_limit_ma", .. })
        ));
    }

    #[test]
    fn parse_errors_carry_line_and_column() {
        let text = file_of(vec![spool_servo(1)]).to_text().unwrap().replace("baud:", "baud_rate:");
        match ServoConfigFile::parse(&text, Path::new("firmware-config/x.ron")) {
            Err(ConfigError::Parse(crate::ron_file::FileParseError {
                line, column: col, message, ..
            })) => {
                let expected = text.lines().position(|l| l.contains("baud_rate")).unwrap() + 1;
                assert_eq!(line, expected, "{message}");
                assert!(col > 1);
                assert!(message.contains("baud_rate"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        assert!(ServoConfigFile::parse("(hand: \"h\", servos: [])", Path::new("x")).is_err());
    }

    #[test]
    fn the_shipped_configurations_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config");
        let finger = ServoConfigFile::load(&dir.join("test-finger.ron")).unwrap();
        assert_eq!(finger.hand, "test-finger");
        assert_eq!(finger.servos.iter().map(|s| s.id).collect::<Vec<_>>(), (1..=5).collect::<Vec<_>>());
        let hand = ServoConfigFile::load(&dir.join("robot-hand.ron")).unwrap();
        assert_eq!(hand.hand, "robot-hand");
        assert_eq!(hand.servos.iter().map(|s| s.id).collect::<Vec<_>>(), (1..=20).collect::<Vec<_>>());
        for s in finger.servos.iter().chain(&hand.servos) {
            assert_eq!(s.model, "XC330-T288");
            assert!(s.operating_mode.suits_a_spool());
            assert!(s.bus_watchdog_ms > 0, "servo {}: the watchdog must be set", s.id);
            register_writes(s).unwrap();
        }
    }
}
