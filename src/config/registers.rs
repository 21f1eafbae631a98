//! Servo settings <-> control-table registers: the ordered writes that apply a
//! [`ServoConfig`], the unit conversions, and the way back from register values (for
//! pulling a configuration off a bus and for diffing).
//!
//! Order matters. Torque goes off first (EEPROM is locked while it is on), then EEPROM
//! items, the operating mode before anything it resets (gains, profile), then RAM items,
//! the Status Return Level last (it may silence the replies that confirm the others).
//! The ID and the baud rate are not in the list: they are the servo's address on the bus,
//! and changing them needs its own procedure (no two servos on one ID, the new baud
//! confirmed); [`baud_code`] gives the value to write.

use super::models::{baud_code, baud_from_code, find_model, ModelLimits, MODELS};
use super::{
    ConfigError, DriveMode, Gains, OperatingMode, PositionLimits, Profile, ServoConfig, ShutdownCondition,
    StatusReturnLevel,
};
use crate::dynamixel::control_table::{
    Item, BAUD_RATE, BUS_WATCHDOG, CURRENT_LIMIT, DRIVE_MODE, ID, MAX_POSITION_LIMIT, MIN_POSITION_LIMIT,
    OPERATING_MODE, POSITION_D_GAIN, POSITION_I_GAIN, POSITION_P_GAIN, PROFILE_ACCELERATION,
    PROFILE_VELOCITY, RETURN_DELAY_TIME, SHUTDOWN, STATUS_RETURN_LEVEL, TORQUE_ENABLE, VELOCITY_I_GAIN,
    VELOCITY_P_GAIN,
};
use std::path::Path;

/// rpm per Profile Velocity unit (velocity-based profile).
pub const PROFILE_VELOCITY_UNIT_RPM: f64 = 0.229;
/// rev/min² per Profile Acceleration unit (velocity-based profile).
pub const PROFILE_ACCELERATION_UNIT: f64 = 214.577;
/// µs per Return Delay Time unit.
pub use crate::dynamixel::control_table::RETURN_DELAY_UNIT_US;
/// ms per Bus Watchdog unit.
pub const BUS_WATCHDOG_UNIT_MS: u32 = 20;

const DRIVE_REVERSE: u32 = 0x01;
const DRIVE_TIME_BASED: u32 = 0x04;
const DRIVE_TORQUE_ON_BY_GOAL: u32 = 0x08;

/// Every register a [`ServoConfig`] covers, in write order (ID and baud rate first, for
/// reading; [`register_writes`] leaves them out).
pub const CONFIG_REGISTERS: [Item; 17] = [
    ID.item(),
    BAUD_RATE.item(),
    RETURN_DELAY_TIME.item(),
    DRIVE_MODE.item(),
    OPERATING_MODE.item(),
    CURRENT_LIMIT.item(),
    MAX_POSITION_LIMIT.item(),
    MIN_POSITION_LIMIT.item(),
    SHUTDOWN.item(),
    VELOCITY_I_GAIN.item(),
    VELOCITY_P_GAIN.item(),
    POSITION_D_GAIN.item(),
    POSITION_I_GAIN.item(),
    POSITION_P_GAIN.item(),
    PROFILE_ACCELERATION.item(),
    PROFILE_VELOCITY.item(),
    BUS_WATCHDOG.item(),
];

/// One write: which register, the raw value, and the value in its units for people.
#[derive(Clone, Debug, PartialEq)]
pub struct RegisterWrite {
    /// The control-table item written.
    pub register: Item,
    /// The raw value, in the register's own units.
    pub raw: u32,
    /// E.g. `500 mA (raw 500)`.
    pub shown: String,
}

impl RegisterWrite {
    /// The little-endian bytes the Write instruction carries.
    pub fn data(&self) -> Vec<u8> {
        self.raw.to_le_bytes()[..usize::from(self.register.size)].to_vec()
    }
}

/// Raw Current Limit / Goal Current for `ma` on `model` (rounded to nearest).
pub fn current_raw(ma: f64, model: &ModelLimits) -> u32 {
    (ma / model.current_unit_ma).round().clamp(0.0, f64::from(u32::MAX)) as u32
}

/// The value of `register` at `raw` in its units; `time_based` says how to read the
/// profile registers.
pub fn describe(register: Item, raw: u32, model: &ModelLimits, time_based: bool) -> String {
    let is = |reg: Item| register == reg;
    let profile = is(PROFILE_VELOCITY.item()) || is(PROFILE_ACCELERATION.item());
    let shown = match raw {
        _ if is(BAUD_RATE.item()) => match baud_from_code(raw.min(255) as u8) {
            Some(b) => format!("{b} bps"),
            None => "unknown code".into(),
        },
        _ if is(RETURN_DELAY_TIME.item()) => format!("{} µs", raw * RETURN_DELAY_UNIT_US),
        _ if is(CURRENT_LIMIT.item()) => format!("{:.0} mA", f64::from(raw) * model.current_unit_ma),
        0 if is(BUS_WATCHDOG.item()) => "off".into(),
        128.. if is(BUS_WATCHDOG.item()) => "tripped".into(),
        _ if is(BUS_WATCHDOG.item()) => format!("{} ms", raw * BUS_WATCHDOG_UNIT_MS),
        _ if is(OPERATING_MODE.item()) => match OperatingMode::from_raw(raw.min(255) as u8) {
            Some(m) => format!("{m:?}"),
            None => "unknown mode".into(),
        },
        _ if is(STATUS_RETURN_LEVEL.item()) => match StatusReturnLevel::from_raw(raw.min(255) as u8) {
            Some(l) => format!("{l:?}"),
            None => "unknown level".into(),
        },
        _ if is(SHUTDOWN.item()) => {
            let names: Vec<String> = ShutdownCondition::ALL
                .iter()
                .filter(|c| raw & u32::from(c.mask()) != 0)
                .map(|c| format!("{c:?}"))
                .collect();
            format!("[{}]", names.join(", "))
        }
        _ if is(DRIVE_MODE.item()) => format!("0x{raw:02X}"),
        0 if profile => "0 (no limit)".into(),
        _ if profile && time_based => format!("{raw} ms"),
        _ if is(PROFILE_VELOCITY.item()) => format!("{:.3} rpm", f64::from(raw) * PROFILE_VELOCITY_UNIT_RPM),
        _ if is(PROFILE_ACCELERATION.item()) => {
            format!("{:.3} rev/min²", f64::from(raw) * PROFILE_ACCELERATION_UNIT)
        }
        _ if is(MAX_POSITION_LIMIT.item()) || is(MIN_POSITION_LIMIT.item()) => format!("{raw} ticks"),
        _ => return format!("{raw}"),
    };
    format!("{shown} (raw {raw})")
}

/// `servo`'s model in the built-in table.
fn model_of(servo: &ServoConfig) -> Result<&'static ModelLimits, ConfigError> {
    find_model(&*MODELS, &servo.model).ok_or_else(|| ConfigError::Invalid {
        path: "(servo configuration)".into(),
        id: servo.id,
        field: "model",
        reason: format!("unknown model `{}`", servo.model),
    })
}

/// The writes that put `servo` on the wire, in order, after validating it against the
/// built-in model table.
pub fn register_writes(servo: &ServoConfig) -> Result<Vec<RegisterWrite>, ConfigError> {
    let model = model_of(servo)?;
    register_writes_with(servo, model)
}

/// [`register_writes`] against a given model.
pub fn register_writes_with(
    servo: &ServoConfig,
    model: &ModelLimits,
) -> Result<Vec<RegisterWrite>, ConfigError> {
    servo.validate(Path::new("(servo configuration)"), model)?;
    let (drive_profile_bit, velocity_raw, acceleration_raw) = match servo.profile {
        Profile::Off => (0, 0, 0),
        Profile::VelocityBased { velocity_rpm, acceleration_rev_per_min2 } => (
            0,
            (velocity_rpm / PROFILE_VELOCITY_UNIT_RPM).round() as u32,
            (acceleration_rev_per_min2 / PROFILE_ACCELERATION_UNIT).round() as u32,
        ),
        Profile::TimeBased { duration_ms, acceleration_ms } => {
            (DRIVE_TIME_BASED, duration_ms, acceleration_ms)
        }
    };
    let time_based = drive_profile_bit != 0;
    let mut drive = drive_profile_bit;
    if servo.drive_mode.reverse {
        drive |= DRIVE_REVERSE;
    }
    if servo.drive_mode.torque_on_by_goal_update {
        drive |= DRIVE_TORQUE_ON_BY_GOAL;
    }
    let shutdown = servo.shutdown.iter().fold(0u32, |m, c| m | u32::from(c.mask()));
    let g = servo.gains;
    let items: [(Item, u32); 17] = [
        (TORQUE_ENABLE.item(), 0),
        (RETURN_DELAY_TIME.item(), servo.return_delay_us / RETURN_DELAY_UNIT_US),
        (DRIVE_MODE.item(), drive),
        (OPERATING_MODE.item(), u32::from(servo.operating_mode.raw())),
        (CURRENT_LIMIT.item(), current_raw(servo.current_limit_ma, model)),
        (MAX_POSITION_LIMIT.item(), servo.position_limits.max_ticks),
        (MIN_POSITION_LIMIT.item(), servo.position_limits.min_ticks),
        (SHUTDOWN.item(), shutdown),
        (VELOCITY_I_GAIN.item(), u32::from(g.velocity_i)),
        (VELOCITY_P_GAIN.item(), u32::from(g.velocity_p)),
        (POSITION_D_GAIN.item(), u32::from(g.position_d)),
        (POSITION_I_GAIN.item(), u32::from(g.position_i)),
        (POSITION_P_GAIN.item(), u32::from(g.position_p)),
        (PROFILE_ACCELERATION.item(), acceleration_raw),
        (PROFILE_VELOCITY.item(), velocity_raw),
        (BUS_WATCHDOG.item(), servo.bus_watchdog_ms / BUS_WATCHDOG_UNIT_MS),
        (STATUS_RETURN_LEVEL.item(), u32::from(servo.status_return_level.raw())),
    ];
    Ok(items
        .into_iter()
        .map(|(register, raw)| RegisterWrite {
            register,
            raw,
            shown: describe(register, raw, model, time_based),
        })
        .collect())
}

/// One register whose value on the servo is not the configured one.
#[derive(Clone, Debug, PartialEq)]
pub struct RegisterDiff {
    /// The control-table item that differs.
    pub register: Item,
    /// The raw value the configuration asks for.
    pub wanted_raw: u32,
    /// `None`: the register was not read (no reply, or not asked).
    pub actual_raw: Option<u32>,
    /// Both values in their units, for people.
    pub wanted_shown: String,
    /// The value read from the servo, in its units (`not read` when there is none).
    pub actual_shown: String,
}

/// The registers of `servo`'s configuration whose values `read` (raw values from the
/// bus, by register name) does not match; empty when the servo is as configured. Torque
/// Enable is a state, not configuration, and is not compared. Used by `config diff` and
/// by `config apply` to verify what it wrote.
pub fn diff_registers(
    servo: &ServoConfig,
    read: &dyn Fn(&'static str) -> Option<u32>,
) -> Result<Vec<RegisterDiff>, ConfigError> {
    let model = model_of(servo)?;
    let writes = register_writes_with(servo, model)?;
    let wanted_time_based =
        writes.iter().any(|w| w.register == DRIVE_MODE.item() && w.raw & DRIVE_TIME_BASED != 0);
    let actual_time_based = read(DRIVE_MODE.name()).map_or(wanted_time_based, |d| d & DRIVE_TIME_BASED != 0);
    Ok(writes
        .into_iter()
        .filter(|w| w.register != TORQUE_ENABLE.item())
        .filter_map(|w| {
            let actual = read(w.register.name);
            (actual != Some(w.raw)).then(|| RegisterDiff {
                register: w.register,
                wanted_raw: w.raw,
                actual_raw: actual,
                wanted_shown: w.shown,
                actual_shown: match actual {
                    Some(raw) => describe(w.register, raw, model, actual_time_based),
                    None => "not read".into(),
                },
            })
        })
        .collect())
}

/// Keeps pulled files readable (807 mA, not 807.0000000000001); far below one register
/// unit, so the raw values round-trip.
fn round_to_thousandths(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// The configuration a servo holds, from its register values (`read` returns the raw
/// value of a register by name, `None` if it was not read). For `config pull` and for
/// diffing a file against a bus.
pub fn servo_config_from_registers(
    model: &ModelLimits,
    read: &dyn Fn(&'static str) -> Option<u32>,
) -> Result<ServoConfig, ConfigError> {
    let id_raw = read(ID.name()).ok_or(ConfigError::MissingRegister { id: 0, register: ID.name() })?;
    let id = u8::try_from(id_raw).map_err(|_| ConfigError::BadRegister {
        id: 0,
        register: ID.name(),
        raw: id_raw,
        reason: "is not a byte".into(),
    })?;
    let get = |r: Item| read(r.name).ok_or(ConfigError::MissingRegister { id, register: r.name });
    let bad = |r: Item, raw: u32, reason: &str| ConfigError::BadRegister {
        id,
        register: r.name,
        raw,
        reason: reason.to_owned(),
    };
    let small = |r: Item, max: u32| -> Result<u32, ConfigError> {
        let raw = get(r)?;
        if raw > max {
            return Err(bad(r, raw, &format!("is above {max}")));
        }
        Ok(raw)
    };

    let baud_raw = get(BAUD_RATE.item())?;
    let baud = u8::try_from(baud_raw)
        .ok()
        .filter(|c| *c <= model.max_baud_code)
        .and_then(baud_from_code)
        .ok_or_else(|| bad(BAUD_RATE.item(), baud_raw, &format!("is not a baud code of {}", model.name)))?;
    debug_assert!(baud_code(model, baud).is_some());

    let drive = get(DRIVE_MODE.item())?;
    if drive & !(DRIVE_REVERSE | DRIVE_TIME_BASED | DRIVE_TORQUE_ON_BY_GOAL) != 0 {
        return Err(bad(DRIVE_MODE.item(), drive, "has bits this configuration does not describe"));
    }
    let mode_raw = get(OPERATING_MODE.item())?;
    let operating_mode = u8::try_from(mode_raw)
        .ok()
        .and_then(OperatingMode::from_raw)
        .ok_or_else(|| bad(OPERATING_MODE.item(), mode_raw, "is not an operating mode"))?;
    let srl_raw = get(STATUS_RETURN_LEVEL.item())?;
    let status_return_level = u8::try_from(srl_raw)
        .ok()
        .and_then(StatusReturnLevel::from_raw)
        .ok_or_else(|| bad(STATUS_RETURN_LEVEL.item(), srl_raw, "is not a status return level"))?;
    let shutdown_raw = get(SHUTDOWN.item())?;
    let shutdown: Vec<ShutdownCondition> =
        ShutdownCondition::ALL.into_iter().filter(|c| shutdown_raw & u32::from(c.mask()) != 0).collect();
    let watchdog = small(BUS_WATCHDOG.item(), 127)?;

    let velocity = small(PROFILE_VELOCITY.item(), super::MAX_PROFILE_RAW)?;
    let acceleration = small(PROFILE_ACCELERATION.item(), super::MAX_PROFILE_RAW)?;
    let profile = if velocity == 0 {
        Profile::Off
    } else if drive & DRIVE_TIME_BASED != 0 {
        Profile::TimeBased { duration_ms: velocity, acceleration_ms: acceleration }
    } else {
        Profile::VelocityBased {
            velocity_rpm: round_to_thousandths(f64::from(velocity) * PROFILE_VELOCITY_UNIT_RPM),
            acceleration_rev_per_min2: round_to_thousandths(
                f64::from(acceleration) * PROFILE_ACCELERATION_UNIT,
            ),
        }
    };
    let gain = |r: Item| small(r, u32::from(super::MAX_GAIN)).map(|v| v as u16);

    Ok(ServoConfig {
        id,
        model: model.name.to_owned(),
        baud,
        return_delay_us: small(RETURN_DELAY_TIME.item(), 254)? * RETURN_DELAY_UNIT_US,
        drive_mode: DriveMode {
            reverse: drive & DRIVE_REVERSE != 0,
            torque_on_by_goal_update: drive & DRIVE_TORQUE_ON_BY_GOAL != 0,
        },
        operating_mode,
        current_limit_ma: round_to_thousandths(
            f64::from(small(CURRENT_LIMIT.item(), u32::from(model.current_limit_max_raw))?)
                * model.current_unit_ma,
        ),
        position_limits: PositionLimits {
            min_ticks: small(MIN_POSITION_LIMIT.item(), super::MAX_SINGLE_TURN_TICKS)?,
            max_ticks: small(MAX_POSITION_LIMIT.item(), super::MAX_SINGLE_TURN_TICKS)?,
        },
        gains: Gains {
            position_p: gain(POSITION_P_GAIN.item())?,
            position_i: gain(POSITION_I_GAIN.item())?,
            position_d: gain(POSITION_D_GAIN.item())?,
            velocity_p: gain(VELOCITY_P_GAIN.item())?,
            velocity_i: gain(VELOCITY_I_GAIN.item())?,
        },
        profile,
        status_return_level,
        shutdown,
        bus_watchdog_ms: watchdog * BUS_WATCHDOG_UNIT_MS,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::tests::spool_servo;
    use crate::dynamixel::control_table::Area;
    use std::collections::HashMap;

    fn by_name(writes: &[RegisterWrite]) -> HashMap<&'static str, u32> {
        writes.iter().map(|w| (w.register.name, w.raw)).collect()
    }

    #[test]
    fn writes_go_torque_off_then_eeprom_then_ram() {
        let writes = register_writes(&spool_servo(1)).unwrap();
        assert_eq!(writes[0].register.name, "torque_enable");
        assert_eq!(writes[0].raw, 0);
        let areas: Vec<Area> = writes[1..].iter().map(|w| w.register.area).collect();
        let first_ram = areas.iter().position(|a| *a == Area::Ram).unwrap();
        assert!(first_ram > 0 && areas[first_ram..].iter().all(|a| *a == Area::Ram), "{areas:?}");
        let pos = |n: &str| writes.iter().position(|w| w.register.name == n).unwrap();
        assert!(pos("operating_mode") < pos("position_p_gain"), "mode change resets gains");
        assert!(pos("drive_mode") < pos("profile_velocity"));
        assert_eq!(writes.last().unwrap().register.name, "status_return_level");
        assert!(writes.iter().all(|w| w.register.name != "id" && w.register.name != "baud_rate"));
        let names: std::collections::HashSet<_> = writes.iter().map(|w| w.register.name).collect();
        assert_eq!(names.len(), writes.len(), "each register once");
    }

    #[test]
    fn units_are_converted() {
        let mut s = spool_servo(1);
        s.return_delay_us = 250;
        s.bus_watchdog_ms = 100;
        s.current_limit_ma = 500.0;
        s.shutdown = vec![ShutdownCondition::Overload, ShutdownCondition::Overheating];
        s.profile = Profile::VelocityBased { velocity_rpm: 22.9, acceleration_rev_per_min2: 2145.77 };
        s.drive_mode.reverse = true;
        let w = by_name(&register_writes(&s).unwrap());
        assert_eq!(w["return_delay_time"], 125);
        assert_eq!(w["bus_watchdog"], 5);
        assert_eq!(w["current_limit"], 500, "X330: 1 mA per unit");
        assert_eq!(w["shutdown"], 0x24);
        assert_eq!(w["profile_velocity"], 100);
        assert_eq!(w["profile_acceleration"], 10);
        assert_eq!(w["drive_mode"], 0x01);
        assert_eq!(w["operating_mode"], 5);
        assert_eq!(w["status_return_level"], 2);

        s.model = "XM430-W350".into();
        s.current_limit_ma = 1000.0;
        s.profile = Profile::TimeBased { duration_ms: 800, acceleration_ms: 200 };
        s.drive_mode.torque_on_by_goal_update = true;
        let writes = register_writes(&s).unwrap();
        let w = by_name(&writes);
        assert_eq!(w["current_limit"], 372, "XM430: 2.69 mA per unit, rounded");
        assert_eq!(w["drive_mode"], 0x0D);
        assert_eq!((w["profile_velocity"], w["profile_acceleration"]), (800, 200));
        let cl = writes.iter().find(|w| w.register.name == "current_limit").unwrap();
        assert_eq!(cl.shown, "1001 mA (raw 372)");
        assert_eq!(cl.data(), vec![0x74, 0x01]);
        let pv = writes.iter().find(|w| w.register.name == "profile_velocity").unwrap();
        assert_eq!(pv.shown, "800 ms (raw 800)");
        assert_eq!(pv.data().len(), 4);
    }

    #[test]
    fn invalid_settings_produce_no_writes() {
        let mut s = spool_servo(1);
        s.current_limit_ma = 2000.0;
        assert!(matches!(register_writes(&s), Err(ConfigError::Invalid { field: "current_limit_ma", .. })));
        s.model = "nope".into();
        assert!(matches!(register_writes(&s), Err(ConfigError::Invalid { field: "model", .. })));
    }

    #[test]
    fn registers_read_back_give_the_same_configuration() {
        let mut variants = vec![spool_servo(9)];
        let mut s = spool_servo(10);
        s.profile = Profile::TimeBased { duration_ms: 500, acceleration_ms: 100 };
        s.drive_mode = DriveMode { reverse: true, torque_on_by_goal_update: true };
        s.baud = 4_000_000;
        s.status_return_level = StatusReturnLevel::Read;
        variants.push(s);
        let mut s = spool_servo(11);
        s.model = "XM430-W350".into();
        s.current_limit_ma = 2.69 * 300.0;
        s.profile = Profile::VelocityBased { velocity_rpm: 0.229 * 40.0, acceleration_rev_per_min2: 0.0 };
        s.baud = 4_500_000;
        variants.push(s);
        for servo in variants {
            let model = find_model(&*MODELS, &servo.model).unwrap();
            let mut regs = by_name(&register_writes(&servo).unwrap());
            regs.insert("id", u32::from(servo.id));
            regs.insert("baud_rate", u32::from(baud_code(model, servo.baud).unwrap()));
            let back = servo_config_from_registers(model, &|name| regs.get(name).copied()).unwrap();
            // Float fields come back through the register units; compare those raw.
            assert_eq!(
                register_writes(&back).unwrap(),
                register_writes(&servo).unwrap(),
                "servo {}",
                servo.id
            );
            assert_eq!(back.id, servo.id);
            assert_eq!(back.baud, servo.baud);
            assert_eq!(back.shutdown, servo.shutdown);
            assert_eq!(back.drive_mode, servo.drive_mode);
        }
    }

    #[test]
    fn diff_lists_only_the_registers_that_differ_with_units() {
        let servo = spool_servo(5);
        let mut regs = by_name(&register_writes(&servo).unwrap());
        regs.insert("torque_enable", 1);
        assert_eq!(diff_registers(&servo, &|n| regs.get(n).copied()).unwrap(), vec![]);
        regs.insert("current_limit", 910);
        regs.insert("return_delay_time", 250);
        regs.remove("bus_watchdog");
        let diff = diff_registers(&servo, &|n| regs.get(n).copied()).unwrap();
        let rows: Vec<(&str, String, String)> =
            diff.iter().map(|d| (d.register.name, d.wanted_shown.clone(), d.actual_shown.clone())).collect();
        assert_eq!(
            rows,
            vec![
                ("return_delay_time", "0 µs (raw 0)".to_string(), "500 µs (raw 250)".to_string()),
                ("current_limit", "500 mA (raw 500)".to_string(), "910 mA (raw 910)".to_string()),
                ("bus_watchdog", "100 ms (raw 5)".to_string(), "not read".to_string()),
            ]
        );
        assert_eq!(diff[2].actual_raw, None);
    }

    #[test]
    fn unreadable_or_strange_registers_are_reported() {
        let model = &MODELS[2];
        let servo = spool_servo(3);
        let mut regs = by_name(&register_writes(&servo).unwrap());
        regs.insert("id", 3);
        regs.insert("baud_rate", 3);
        let mut missing = regs.clone();
        missing.remove("position_p_gain");
        assert!(matches!(
            servo_config_from_registers(model, &|n| missing.get(n).copied()),
            Err(ConfigError::MissingRegister { id: 3, register: "position_p_gain" })
        ));
        let mut strange = regs.clone();
        strange.insert("baud_rate", 7);
        let err = servo_config_from_registers(model, &|n| strange.get(n).copied()).unwrap_err();
        assert!(
            matches!(&err, ConfigError::BadRegister { id: 3, register: "baud_rate", raw: 7, .. }),
            "{err}"
        );
        // The one wording check of the family: the message names servo, register, value and model.
        assert_eq!(
            err.to_string(),
            "servo 3: register baud_rate holds 7, which is not a baud code of XC330-T288"
        );
        let mut tripped = regs.clone();
        tripped.insert("bus_watchdog", 0xFF);
        assert!(matches!(
            servo_config_from_registers(model, &|n| tripped.get(n).copied()),
            Err(ConfigError::BadRegister { register: "bus_watchdog", raw: 255, .. })
        ));
        assert_eq!(describe(BUS_WATCHDOG.item(), 255, model, false), "tripped (raw 255)");
    }
}

#[cfg(test)]
mod properties {
    use super::*;
    use crate::config::tests::spool_servo;
    use proptest::prelude::*;
    use std::collections::HashMap;

    fn any_profile() -> impl Strategy<Value = Profile> {
        prop_oneof![
            Just(Profile::Off),
            (-10.0f64..8000.0, prop_oneof![Just(0.0), -10.0f64..8_000_000.0]).prop_map(
                |(velocity_rpm, acceleration_rev_per_min2)| {
                    Profile::VelocityBased { velocity_rpm, acceleration_rev_per_min2 }
                }
            ),
            (0u32..40_000, 0u32..20_000).prop_map(|(duration_ms, acceleration_ms)| Profile::TimeBased {
                duration_ms,
                acceleration_ms
            }),
        ]
    }

    fn any_servo() -> impl Strategy<Value = ServoConfig> {
        (
            // Biased towards valid values so that both outcomes are common.
            (
                prop_oneof![3 => 0u8..=252, 1 => any::<u8>()],
                prop_oneof![6 => 0usize..3, 1 => Just(3usize)],
                prop_oneof![6 => 0usize..7, 1 => 7usize..9],
                prop_oneof![4 => (0u32..=254).prop_map(|x| x * 2), 1 => 0u32..600],
                any::<bool>(),
                any::<bool>(),
                prop_oneof![6 => 4u8..=5, 1 => 0u8..17],
            ),
            (
                prop_oneof![4 => 0.0f64..900.0, 1 => -10.0f64..4000.0],
                0u32..4200,
                prop_oneof![3 => 4000u32..4096, 1 => 0u32..5000],
                prop::array::uniform5(prop_oneof![6 => 0u16..=16_383, 1 => 0u16..17_000]),
            ),
            (
                any_profile(),
                0u8..3,
                prop::collection::vec(0usize..5, 0..3),
                prop_oneof![4 => (0u32..=127).prop_map(|x| x * 20), 1 => 0u32..3000],
            ),
        )
            .prop_map(
                |((id, model, baud, rdt, reverse, goal, mode), (ma, lo, hi, g), (profile, srl, sd, wd))| {
                    let mut s = spool_servo(id);
                    s.model = ["XM430-W350", "XL330-M288", "XC330-T288", "XH430"][model].into();
                    s.baud = [
                        9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000, 4_500_000,
                        250_000,
                    ][baud];
                    s.return_delay_us = rdt;
                    s.drive_mode = DriveMode { reverse, torque_on_by_goal_update: goal };
                    s.operating_mode =
                        OperatingMode::from_raw(mode).unwrap_or(OperatingMode::CurrentBasedPosition);
                    s.current_limit_ma = ma;
                    s.position_limits = PositionLimits { min_ticks: lo, max_ticks: hi };
                    s.gains = Gains {
                        position_p: g[0],
                        position_i: g[1],
                        position_d: g[2],
                        velocity_p: g[3],
                        velocity_i: g[4],
                    };
                    s.profile = profile;
                    s.status_return_level = StatusReturnLevel::from_raw(srl).unwrap();
                    s.shutdown = sd.into_iter().map(|i| ShutdownCondition::ALL[i]).collect();
                    s.bus_watchdog_ms = wd;
                    s
                },
            )
    }

    proptest! {
        /// Whatever passes validation can be written: every raw value fits its register,
        /// nothing exceeds the model's current limit, and reading it back gives the same writes.
        #[test]
        fn valid_settings_always_produce_writes_that_fit_and_read_back(servo in any_servo()) {
            let valid = crate::config::ServoConfigFile { hand: "h".into(), servos: vec![servo.clone()] }
                .validate(Path::new("p"))
                .is_ok();
            let writes = register_writes(&servo);
            prop_assert_eq!(valid, writes.is_ok());
            if let Ok(writes) = writes {
                let model = find_model(&*MODELS, &servo.model).unwrap();
                for w in &writes {
                    let bits = 8 * u32::from(w.register.size);
                    prop_assert!(u64::from(w.raw) < 1u64 << bits, "{} = {}", w.register.name, w.raw);
                    if w.register == CURRENT_LIMIT.item() {
                        prop_assert!(w.raw <= u32::from(model.current_limit_max_raw));
                    }
                }
                let mut regs: HashMap<&str, u32> = writes.iter().map(|w| (w.register.name, w.raw)).collect();
                regs.insert("id", u32::from(servo.id));
                regs.insert("baud_rate", u32::from(baud_code(model, servo.baud).unwrap()));
                let back = servo_config_from_registers(model, &|n| regs.get(n).copied()).unwrap();
                let again = register_writes(&back).unwrap();
                prop_assert_eq!(again, writes);
            }
        }

        /// Damaged files give an error, never a panic, and anything that still parses is valid.
        #[test]
        fn damaged_config_text_never_panics(cut in 0usize..4000, byte in any::<u8>()) {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware-config/test-finger.ron");
            let mut text = std::fs::read(&path).unwrap();
            let at = cut % text.len();
            text[at] = byte;
            let text = String::from_utf8_lossy(&text);
            if let Ok(file) = crate::config::ServoConfigFile::parse(&text, &path) {
                for s in &file.servos {
                    prop_assert!(register_writes(s).is_ok());
                }
            }
        }
    }
}
