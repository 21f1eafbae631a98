//! IDs, ID ranges and register values as people type them (`90deg`, `1.5rad`, `300mA`,
//! `0.3A`, `12V`, `57600bps`, or a raw integer), checked against a control-table item
//! before anything is sent; and register values shown in their units.

use std::f64::consts::{PI, TAU};
use std::ops::RangeInclusive;

use super::OpsError;
use crate::dynamixel::control_table::{
    ControlTable, ControlTableError, Register, Unit, BAUD_RATES, BUS_WATCHDOG, BUS_WATCHDOG_TRIPPED,
};
use crate::dynamixel::packet::MAX_ID;

/// A servo ID (0..=252) as typed; decimal or `0x` hex.
pub fn parse_id(text: &str) -> Result<u8, OpsError> {
    let bad = |reason: String| OpsError::BadId { text: text.to_string(), reason };
    let value = parse_integer(text.trim()).map_err(|reason| bad(reason.to_string()))?;
    if value < 0 || value > i64::from(MAX_ID) {
        return Err(bad(format!(
            "servo IDs are 0..={MAX_ID} ({} is the broadcast ID, {} is reserved)",
            crate::dynamixel::packet::BROADCAST_ID,
            MAX_ID + 1
        )));
    }
    Ok(value as u8)
}

/// `FIRST-LAST` (also `FIRST..LAST` or `FIRST..=LAST`, both ends included) or one ID.
pub fn parse_id_range(text: &str) -> Result<RangeInclusive<u8>, OpsError> {
    let bad = |reason: String| OpsError::BadIdRange { text: text.to_string(), reason };
    let t = text.trim();
    let (first, last) = match t.split_once("..=").or_else(|| t.split_once("..")).or_else(|| t.split_once('-'))
    {
        Some((a, b)) => (a, b),
        None => (t, t),
    };
    let first = parse_id(first).map_err(|e| bad(e.to_string()))?;
    let last = parse_id(last).map_err(|e| bad(e.to_string()))?;
    if first > last {
        return Err(bad(format!("{first} is above {last}")));
    }
    Ok(first..=last)
}

/// A control-table item as typed: its name, or its address (decimal or `0x` hex).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Item {
    /// A name, e.g. `goal_position`.
    Name(String),
    /// A control-table address.
    Address(u16),
}

/// `goal_position` or `116` / `0x74`.
pub fn parse_item(text: &str) -> Result<Item, OpsError> {
    let t = text.trim();
    if !t.starts_with(|c: char| c.is_ascii_digit()) {
        return Ok(Item::Name(t.to_string()));
    }
    let bad = |reason: &str| OpsError::BadItem { text: text.to_string(), reason: reason.to_string() };
    let value = parse_integer(t).map_err(bad)?;
    u16::try_from(value).map(Item::Address).map_err(|_| bad("addresses are 0..=65535"))
}

/// An integer: decimal, `0x` hex or `0b` binary, with an optional sign.
fn parse_integer(text: &str) -> Result<i64, &'static str> {
    let (negative, digits) = match text.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, text.strip_prefix('+').unwrap_or(text)),
    };
    let lower = digits.to_ascii_lowercase();
    let parsed = if let Some(hex) = lower.strip_prefix("0x") {
        i64::from_str_radix(&hex.replace('_', ""), 16)
    } else if let Some(bin) = lower.strip_prefix("0b") {
        i64::from_str_radix(&bin.replace('_', ""), 2)
    } else {
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return Err("not a whole number");
        }
        digits.parse::<i64>()
    };
    let value = parsed.map_err(|_| "not a whole number (or too large)")?;
    Ok(if negative { -value } else { value })
}

/// The suffixes a unit accepts, each with its factor to the unit's SI value
/// ([`Unit::to_si`]). Empty: plain numbers only.
fn suffixes(unit: Unit) -> &'static [(&'static str, f64)] {
    const DEG: f64 = PI / 180.0;
    const RPM: f64 = TAU / 60.0;
    match unit {
        Unit::Raw | Unit::Bits => &[],
        Unit::Pulse => &[("rad", 1.0), ("deg", DEG), ("°", DEG), ("rev", TAU)],
        Unit::Rpm0229 => &[("rad/s", 1.0), ("deg/s", DEG), ("rpm", RPM), ("rev/min", RPM)],
        Unit::Amperes(_) => &[("A", 1.0), ("mA", 1e-3)],
        Unit::Volts(_) => &[("V", 1.0), ("mV", 1e-3)],
        Unit::Celsius => &[("°C", 1.0), ("degC", 1.0), ("C", 1.0)],
        Unit::PwmPercent => &[("%", 1.0)],
        Unit::Seconds(_) => &[("s", 1.0), ("ms", 1e-3), ("us", 1e-6), ("µs", 1e-6)],
        Unit::ProfileAcceleration => &[
            ("rad/s^2", 1.0),
            ("rad/s2", 1.0),
            ("rad/s²", 1.0),
            ("deg/s^2", DEG),
            ("deg/s2", DEG),
            ("deg/s²", DEG),
            ("rev/min^2", TAU / 3600.0),
            ("rev/min2", TAU / 3600.0),
        ],
        Unit::VoltsPerSecond(_) => &[("V/s", 1.0)],
        Unit::BaudCode => &[("bps", 1.0), ("bit/s", 1.0), ("baud", 1.0), ("kbps", 1e3), ("Mbps", 1e6)],
    }
}

/// Splits `text` into the longest leading decimal number and the rest.
fn split_number(text: &str) -> (&str, &str) {
    let b = text.as_bytes();
    let mut i = 0;
    if i < b.len() && (b[i] == b'+' || b[i] == b'-') {
        i += 1;
    }
    while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
        i += 1;
    }
    // An exponent only when digits follow it: `1e3`, `2.5e-3`.
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        let mut j = i + 1;
        if j < b.len() && (b[j] == b'+' || b[j] == b'-') {
            j += 1;
        }
        if j < b.len() && b[j].is_ascii_digit() {
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            i = j;
        }
    }
    (&text[..i], &text[i..])
}

/// The raw register value for `text`, checked against the item's range and allowed
/// values. A number with a unit is converted (rounded to the nearest LSB); a number
/// without one is the raw value and must be whole.
pub fn parse_value(register: &Register, text: &str) -> Result<i64, OpsError> {
    let bad = |reason: String| OpsError::BadValue { register: register.name, text: text.to_string(), reason };
    let accepted = suffixes(register.unit);
    let listing = || {
        let names: Vec<&str> = accepted.iter().map(|(s, _)| *s).collect();
        format!("{} takes {} or a raw integer", register.name, names.join(", "))
    };
    let t = text.trim();
    let lower = t.trim_start_matches(['+', '-']).to_ascii_lowercase();
    let raw = if lower.starts_with("0x") || lower.starts_with("0b") {
        parse_integer(t).map_err(|r| bad(r.to_string()))?
    } else {
        let (number, unit) = split_number(t);
        let unit = unit.trim();
        if number.is_empty() || number == "+" || number == "-" {
            return Err(bad("no number".to_string()));
        }
        if unit.is_empty() {
            parse_integer(number).map_err(|_| {
                if accepted.is_empty() {
                    bad(format!("{} takes whole numbers only", register.name))
                } else {
                    bad(format!("a raw value must be a whole number; {}", listing()))
                }
            })?
        } else {
            if accepted.is_empty() {
                return Err(bad(format!("{} takes plain numbers, not {unit:?}", register.name)));
            }
            let Some(&(_, factor)) = accepted.iter().find(|(s, _)| s.eq_ignore_ascii_case(unit)) else {
                return Err(bad(format!("unknown unit {unit:?}; {}", listing())));
            };
            let x: f64 = number.parse().map_err(|_| bad(format!("{number:?} is not a number")))?;
            let si = x * factor;
            match register.unit.from_si(si) {
                Some(raw) => raw,
                None if register.unit == Unit::BaudCode => {
                    return Err(bad(format!(
                        "{si} bit/s has no baud-rate code; the rates are {BAUD_RATES:?}"
                    )))
                }
                None => return Err(bad(format!("{x} {unit} is not a finite value"))),
            }
        }
    };
    match register.check(raw) {
        Ok(()) => Ok(raw),
        Err(ControlTableError::NotAllowed { allowed, .. }) => {
            Err(OpsError::NotAllowed { register: register.name, raw, allowed })
        }
        Err(_) => {
            let has_unit = register.unit != Unit::Raw && register.unit != Unit::Bits;
            let si = |v: i64| has_unit.then(|| format_value(register, v));
            Err(OpsError::OutOfRange {
                register: register.name,
                text: t.to_string(),
                raw,
                min: register.min,
                max: register.max,
                si_min: si(register.min),
                si_max: si(register.max),
            })
        }
    }
}

/// A write checked against a model's control table: nothing about it is left for
/// the servo to refuse but what depends on its state (torque on, limit items).
#[derive(Clone, Debug, PartialEq)]
pub struct WritePlan {
    /// The item written.
    pub register: Register,
    /// The value in the item's raw units.
    pub raw: i64,
    /// The little-endian bytes of the Write instruction.
    pub bytes: Vec<u8>,
}

/// Checks a write of `text` to the item `name` of `table`: the item exists, may be
/// written, and the value fits its range.
pub fn plan_write(table: &ControlTable, name: &str, text: &str) -> Result<WritePlan, OpsError> {
    let register = *table.try_register(name)?;
    if !register.is_writable() {
        return Err(OpsError::ReadOnly { model: table.model(), register: register.name });
    }
    let raw = parse_value(&register, text)?;
    let mut bytes = vec![0; usize::from(register.size)];
    register.encode(raw, &mut bytes);
    Ok(WritePlan { register, raw, bytes })
}

/// `x` with up to `digits` significant digits, trailing zeros dropped.
pub fn significant(x: f64, digits: i32) -> String {
    if !x.is_finite() {
        return x.to_string();
    }
    if x == 0.0 {
        return "0".to_string();
    }
    let magnitude = x.abs().log10().floor() as i32;
    let decimals = (digits - 1 - magnitude).clamp(0, 12) as usize;
    let s = format!("{x:.decimals$}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    if s == "-0" {
        "0".to_string()
    } else {
        s
    }
}

/// The value of `raw` in the item's units, for people: `1.5708 rad = 90°`, `0.3 A`,
/// `1000000 bit/s`, `0x35 = 0b00110101`; plain numbers as they are.
pub fn format_value(register: &Register, raw: i64) -> String {
    if register.item() == BUS_WATCHDOG.item() && raw == BUS_WATCHDOG_TRIPPED {
        return "tripped (-1): the servo stopped and refuses goals until 0 is written".into();
    }
    let si = register.to_si(raw);
    match register.unit {
        Unit::Raw => raw.to_string(),
        Unit::Bits => {
            let width = usize::from(register.size) * 8;
            let bits = (raw as u64) & (u64::MAX >> (64 - width));
            format!("{bits:#0w$x} = {bits:#0b$b}", w = 2 + width / 4, b = 2 + width)
        }
        Unit::BaudCode if si.is_nan() => format!("code {raw} (not a baud-rate code)"),
        Unit::Pulse => format!("{} rad = {}°", significant(si, 6), significant(si.to_degrees(), 6)),
        Unit::Rpm0229 => {
            format!("{} rad/s = {} rpm", significant(si, 6), significant(si * 60.0 / TAU, 6))
        }
        unit => format!("{} {}", significant(si, 6), unit.symbol()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamixel::control_table::Model;

    fn reg(model: Model, name: &str) -> Register {
        *model.table().register(name).unwrap()
    }

    /// The reason a typed value was refused, after checking the variant names the
    /// register and the text: the reasons are text, with no variant of their own.
    fn bad_value(result: Result<i64, OpsError>, register: &str, text: &str) -> String {
        match result {
            Err(OpsError::BadValue { register: r, text: t, reason }) if r == register && t == text => reason,
            other => panic!("expected {register}: {text:?} refused as a bad value, got {other:?}"),
        }
    }

    #[test]
    fn ids_and_ranges() {
        assert_eq!(parse_id("0").unwrap(), 0);
        assert_eq!(parse_id("252").unwrap(), 252);
        assert_eq!(parse_id("0x10").unwrap(), 16);
        for bad in ["253", "254", "-1", "1000", "one", ""] {
            let err = parse_id(bad).unwrap_err();
            assert!(matches!(&err, OpsError::BadId { text, .. } if text == bad), "{err:?}");
        }
        // Why an argument is refused is text (no variant per reason): the range it names.
        assert!(matches!(parse_id("253"), Err(OpsError::BadId { reason, .. }) if reason.contains("0..=252")));
        assert_eq!(parse_id_range("1-20").unwrap(), 1..=20);
        assert_eq!(parse_id_range("3..=7").unwrap(), 3..=7);
        assert_eq!(parse_id_range("3..7").unwrap(), 3..=7);
        assert_eq!(parse_id_range("9").unwrap(), 9..=9);
        let err = parse_id_range("5-2").unwrap_err();
        assert!(
            matches!(&err, OpsError::BadIdRange { text, reason } if text == "5-2" && reason == "5 is above 2"),
            "{err:?}"
        );
        let err = parse_id_range("0-253").unwrap_err();
        assert!(
            matches!(&err, OpsError::BadIdRange { text, reason } if text == "0-253" && reason.contains("\"253\"")),
            "the end at fault: {err:?}"
        );
    }

    #[test]
    fn items_by_name_or_address() {
        assert_eq!(parse_item("goal_position").unwrap(), Item::Name("goal_position".into()));
        assert_eq!(parse_item("116").unwrap(), Item::Address(116));
        assert_eq!(parse_item("0x74").unwrap(), Item::Address(116));
        let err = parse_item("70000").unwrap_err();
        assert!(
            matches!(&err, OpsError::BadItem { text, reason } if text == "70000" && reason.contains("0..=65535")),
            "{err:?}"
        );
        assert!(matches!(parse_item("12abc"), Err(OpsError::BadItem { text, .. }) if text == "12abc"));
    }

    #[test]
    fn angles_in_degrees_radians_and_revolutions() {
        let gp = reg(Model::Xc330T288, "goal_position");
        assert_eq!(parse_value(&gp, "90deg").unwrap(), 1024);
        assert_eq!(parse_value(&gp, "90 deg").unwrap(), 1024);
        assert_eq!(parse_value(&gp, "-90°").unwrap(), -1024);
        assert_eq!(parse_value(&gp, "1.5rad").unwrap(), (1.5 / (TAU / 4096.0)).round() as i64);
        assert_eq!(parse_value(&gp, "2rev").unwrap(), 8192);
        assert_eq!(parse_value(&gp, "2048").unwrap(), 2048);
        assert_eq!(parse_value(&gp, "0x800").unwrap(), 2048);
        assert!(bad_value(parse_value(&gp, "1e3"), "goal_position", "1e3").contains("whole number"));
        let reason = bad_value(parse_value(&gp, "90degs"), "goal_position", "90degs");
        assert!(reason.contains("unknown unit \"degs\"") && reason.contains("deg, °"), "{reason}");
        let reason = bad_value(parse_value(&gp, "1.5"), "goal_position", "1.5");
        assert!(reason.contains("whole number") && reason.contains("rad"), "{reason}");
    }

    #[test]
    fn currents_follow_the_models_lsb() {
        let xc = reg(Model::Xc330T288, "goal_current");
        assert_eq!(parse_value(&xc, "300mA").unwrap(), 300);
        assert_eq!(parse_value(&xc, "0.3A").unwrap(), 300);
        assert_eq!(parse_value(&xc, "0.3a").unwrap(), 300, "units are matched without case");
        assert_eq!(parse_value(&xc, "-250mA").unwrap(), -250);
        let xm = reg(Model::Xm430W350, "goal_current");
        assert_eq!(parse_value(&xm, "269mA").unwrap(), 100, "2.69 mA per LSB");
        assert_eq!(parse_value(&xm, "0.3A").unwrap(), (300.0f64 / 2.69).round() as i64);
        let err = parse_value(&xc, "2A").unwrap_err();
        let OpsError::OutOfRange { register, text, raw, min, max, si_min, si_max } = err else {
            panic!("{err:?}")
        };
        assert_eq!((register, text.as_str(), raw, min, max), ("goal_current", "2A", 2000, -910, 910));
        assert_eq!((si_min.as_deref(), si_max.as_deref()), (Some("-0.91 A"), Some("0.91 A")));
        let reason = bad_value(parse_value(&xc, "12V"), "goal_current", "12V");
        assert!(reason.contains("unknown unit \"V\"") && reason.contains("A, mA"), "{reason}");
    }

    #[test]
    fn voltages_times_speeds_and_baud_rates() {
        let max_v = reg(Model::Xm430W350, "max_voltage_limit");
        assert_eq!(parse_value(&max_v, "12V").unwrap(), 120);
        assert_eq!(parse_value(&max_v, "11100mV").unwrap(), 111);
        let rdt = reg(Model::Xc330T288, "return_delay_time");
        assert_eq!(parse_value(&rdt, "500us").unwrap(), 250);
        assert_eq!(parse_value(&rdt, "0.1ms").unwrap(), 50);
        assert!(parse_value(&rdt, "1ms").is_err(), "500 LSB is beyond 254");
        let vel = reg(Model::Xc330T288, "goal_velocity");
        assert_eq!(parse_value(&vel, "22.9rpm").unwrap(), 100);
        let baud = reg(Model::Xc330T288, "baud_rate");
        assert_eq!(parse_value(&baud, "57600bps").unwrap(), 1);
        assert_eq!(parse_value(&baud, "1Mbps").unwrap(), 3);
        assert_eq!(parse_value(&baud, "3").unwrap(), 3, "a raw integer is the code");
        assert!(parse_value(&baud, "4.5Mbps").is_err(), "X330 stops at 4 Mbit/s");
        let reason = bad_value(parse_value(&baud, "12345bps"), "baud_rate", "12345bps");
        assert!(reason.contains("no baud-rate code"), "{reason}");
        let pwm = reg(Model::Xc330T288, "goal_pwm");
        assert_eq!(parse_value(&pwm, "100%").unwrap(), 885);
        let temp = reg(Model::Xc330T288, "temperature_limit");
        assert_eq!(parse_value(&temp, "70C").unwrap(), 70);
    }

    #[test]
    fn plain_items_take_plain_numbers_and_allowed_values() {
        let id = reg(Model::Xc330T288, "id");
        assert_eq!(parse_value(&id, "7").unwrap(), 7);
        assert!(bad_value(parse_value(&id, "7deg"), "id", "7deg").contains("plain numbers"));
        assert!(matches!(parse_value(&id, "253"), Err(OpsError::OutOfRange { max: 252, .. })));
        let mode = reg(Model::Xc330T288, "operating_mode");
        assert!(matches!(parse_value(&mode, "2"), Err(OpsError::NotAllowed { raw: 2, .. })));
        assert_eq!(parse_value(&mode, "16").unwrap(), 16);
        let shutdown = reg(Model::Xc330T288, "shutdown");
        assert_eq!(parse_value(&shutdown, "0b110101").unwrap(), 0x35);
        assert_eq!(bad_value(parse_value(&shutdown, ""), "shutdown", ""), "no number");
    }

    #[test]
    fn a_write_plan_refuses_unknown_read_only_and_out_of_range() {
        let table = Model::Xc330T288.table();
        let plan = plan_write(table, "goal_position", "90deg").unwrap();
        assert_eq!((plan.register.address, plan.raw, plan.bytes.clone()), (116, 1024, vec![0, 4, 0, 0]));
        let plan = plan_write(table, "goal_current", "-1mA").unwrap();
        assert_eq!(plan.bytes, vec![0xFF, 0xFF]);
        let err = plan_write(table, "goal_positon", "1").unwrap_err();
        assert!(
            matches!(&err, OpsError::Table(ControlTableError::UnknownRegister { model: Model::Xc330T288, name })
                if name == "goal_positon"),
            "{err:?}"
        );
        let err = plan_write(table, "present_position", "1").unwrap_err();
        assert!(
            matches!(err, OpsError::ReadOnly { model: Model::Xc330T288, register: "present_position" }),
            "{err:?}"
        );
        assert!(plan_write(table, "torque_enable", "2").is_err());
        assert!(
            plan_write(Model::Xm430W350.table(), "pwm_slope", "1").is_err(),
            "the XM430 has no PWM slope"
        );
    }

    #[test]
    fn values_are_shown_in_their_units() {
        let xc = Model::Xc330T288;
        assert_eq!(format_value(&reg(xc, "goal_position"), 1024), "1.5708 rad = 90°");
        assert_eq!(format_value(&reg(xc, "present_current"), 300), "0.3 A");
        assert_eq!(format_value(&reg(Model::Xm430W350, "present_current"), 100), "0.269 A");
        assert_eq!(format_value(&reg(xc, "present_current"), -5), "-0.005 A");
        assert_eq!(format_value(&reg(xc, "baud_rate"), 3), "1000000 bit/s");
        assert_eq!(format_value(&reg(xc, "baud_rate"), 9), "code 9 (not a baud-rate code)");
        assert_eq!(format_value(&reg(xc, "shutdown"), 0x35), "0x35 = 0b00110101");
        assert_eq!(format_value(&reg(xc, "id"), 1), "1");
        assert_eq!(format_value(&reg(xc, "present_input_voltage"), 120), "12 V");
        assert_eq!(format_value(&reg(xc, "present_velocity"), 100), "2.39808 rad/s = 22.9 rpm");
        assert_eq!(format_value(&reg(xc, "return_delay_time"), 250), "0.0005 s");
        assert_eq!(significant(0.0, 6), "0");
        assert_eq!(significant(-1e-9, 3), "-0.000000001");
    }
}
