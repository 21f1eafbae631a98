//! Scenario files (`sim/*.ron`): which servos sit on which IDs and baud, their
//! settings, the faults and their seed, and the plant with its hidden "true"
//! parameters. Parsing is strict (unknown fields are errors, with line and column),
//! and everything is checked before a bus is built: a bad scenario starts nothing.

use std::collections::BTreeMap;
use std::path::Path;

use super::faults::{at_least, Fault, FaultInjector};
use super::plant::{SpringStop, SpringStopPlant};
use super::servo::{ServoPhysics, VirtualServo};
use super::tendon_plant::TendonPlant;
use super::{SimBus, SimError};
use crate::dynamixel::control_table::{check_baud, Area, Model, BAUD_RATE, ID, PROTOCOL_TYPE};
use crate::ron_file::{self, Optionals};

fn default_baud() -> u32 {
    1_000_000
}

/// A simulated bus and what hangs on it.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The scenario's name, for messages.
    pub name: String,
    /// The bus baud rate (bit/s); servos configured for another rate hear nothing.
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Seed of the fault dice.
    #[serde(default)]
    pub seed: u64,
    /// The servos on the bus.
    pub servos: Vec<ServoSpec>,
    #[serde(default)]
    /// Faults to inject.
    pub faults: Vec<Fault>,
    /// Springs and hard stops on spools (the test plant).
    #[serde(default)]
    pub springs: Vec<SpringStop>,
    /// The hand behind the spools and its hidden true parameters.
    #[serde(default)]
    pub plant: Option<PlantSpec>,
    /// Answer packets with a bad CRC with a CRC error status (default: silent).
    #[serde(default)]
    pub answer_crc_errors: bool,
    /// Firmware turnaround added to each reply's return delay (µs).
    #[serde(default)]
    pub processing_latency_us: u32,
}

/// One servo of a scenario.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ServoSpec {
    /// The servo ID.
    pub id: u8,
    /// Model name, e.g. "XC330-T288".
    pub model: String,
    /// The servo's baud rate (bit/s); default: the bus's.
    #[serde(default)]
    pub baud: Option<u32>,
    #[serde(default)]
    /// The firmware version a ping reports; default: the simulator's.
    pub firmware_version: Option<u8>,
    /// The protocol the servo answers, 1 or 2 (its Protocol Type); default 2.
    #[serde(default)]
    pub protocol: Option<u8>,
    /// Control-table items set before power-on, by name, in raw units. EEPROM items
    /// persist over reboots, RAM items do not.
    #[serde(default)]
    pub settings: BTreeMap<String, i64>,
    #[serde(default)]
    /// The supply voltage, in V; default: the model's nominal voltage.
    pub supply_voltage_v: Option<f64>,
    /// Spool angle at power-on (degrees, physical).
    #[serde(default)]
    pub initial_angle_deg: Option<f64>,
}

pub use super::tendon_plant::{PlantSpec, TrueSpool};

impl Scenario {
    /// Parses a scenario; `origin` names the text in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Scenario, SimError> {
        let scenario: Scenario = ron_file::parse(text, Optionals::Bare).map_err(|e| SimError::Parse {
            path: origin.to_string(),
            line: e.line,
            column: e.column,
            message: e.message,
        })?;
        scenario.validate(origin)?;
        Ok(scenario)
    }

    /// Reads and parses a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, SimError> {
        let origin = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| SimError::Io { path: origin.clone(), source })?;
        let mut scenario = Scenario::parse(&text, &origin)?;
        scenario.resolve_hand_path(path.parent().unwrap_or(Path::new(".")));
        Ok(scenario)
    }

    /// Checks everything a bus needs, so that building it cannot fail half way.
    pub fn validate(&self, origin: &str) -> Result<(), SimError> {
        let bad = |message: String| SimError::Invalid { path: origin.to_string(), message };
        if self.baud == 0 {
            return Err(bad("baud must be > 0".into()));
        }
        let mut seen = [false; 256];
        for s in &self.servos {
            if s.id > crate::dynamixel::packet::MAX_ID {
                return Err(bad(format!("servo ID {} is above 252", s.id)));
            }
            if std::mem::replace(&mut seen[usize::from(s.id)], true) {
                return Err(bad(format!("servo ID {} appears twice", s.id)));
            }
            let model = Model::from_name(&s.model).map_err(|e| bad(format!("servo {}: {e}", s.id)))?;
            let table = model.table();
            if let Some(baud) = s.baud {
                let code = check_baud(baud).map_err(|e| bad(format!("servo {}: {e}", s.id)))?;
                BAUD_RATE
                    .row(model)
                    .and_then(|r| r.check(i64::from(code)))
                    .map_err(|_| bad(format!("servo {}: {model} does not support {baud} bit/s", s.id)))?;
            }
            if let Some(p) = s.protocol {
                if p != 1 && p != 2 {
                    return Err(bad(format!("servo {}: protocol {p} is not 1 or 2", s.id)));
                }
                PROTOCOL_TYPE
                    .row(model)
                    .and_then(|r| r.check(i64::from(p)))
                    .map_err(|_| bad(format!("servo {}: {model} does not speak protocol {p}", s.id)))?;
                if s.settings.contains_key(PROTOCOL_TYPE.name()) {
                    return Err(bad(format!(
                        "servo {}: set the protocol with the `protocol` field or protocol_type, not both",
                        s.id
                    )));
                }
            }
            for (name, &value) in &s.settings {
                let reg = table.try_register(name).map_err(|e| bad(format!("servo {}: {e}", s.id)))?;
                if name == ID.name() || name == BAUD_RATE.name() {
                    return Err(bad(format!(
                        "servo {}: set {name} with the `id`/`baud` fields, not settings",
                        s.id
                    )));
                }
                if !reg.is_writable() {
                    return Err(bad(format!("servo {}: {name} is read-only", s.id)));
                }
                reg.check(value).map_err(|e| bad(format!("servo {}: {e}", s.id)))?;
            }
            if let Some(v) = s.supply_voltage_v {
                if !(v >= 0.0 && v.is_finite()) {
                    return Err(bad(format!("servo {}: supply_voltage_v {v} must be >= 0", s.id)));
                }
            }
        }
        let known = |id: u8| self.servos.iter().any(|s| s.id == id);
        for f in &self.faults {
            f.validate().map_err(|m| bad(format!("fault {f:?}: {m}")))?;
            if let Some(id) = f.id() {
                if !known(id) {
                    return Err(bad(format!(
                        "fault {f:?} names servo {id}, which the scenario does not have"
                    )));
                }
            }
        }
        for s in &self.springs {
            if !known(s.id) {
                return Err(bad(format!("spring on servo {}, which the scenario does not have", s.id)));
            }
            if !at_least(s.stop_max_rad, s.stop_min_rad) {
                return Err(bad(format!("spring on servo {}: stop_min_rad > stop_max_rad", s.id)));
            }
        }
        if let Some(plant) = &self.plant {
            plant.validate(origin, known)?;
            if plant.hand.is_some() && !self.springs.is_empty() {
                return Err(bad("a scenario has springs or a hand behind its spools, not both".into()));
            }
        }
        Ok(())
    }

    /// Builds the bus this scenario describes: the tendon plant if it names a hand (read
    /// from `plant.hand`), the spring plant if it has springs, free spools otherwise.
    pub fn build_bus(&self) -> Result<SimBus, SimError> {
        self.validate(&self.name)?;
        let tendon_plant = TendonPlant::for_scenario(self)?;
        let mut bus = SimBus::new(self.baud);
        for spec in &self.servos {
            let model = Model::from_name(&spec.model)
                .map_err(|e| SimError::Invalid { path: self.name.clone(), message: e.to_string() })?;
            let mut servo = VirtualServo::new(model, spec.id);
            let mut physics = ServoPhysics::for_model(model);
            if let Some(v) = spec.supply_voltage_v {
                physics.supply_voltage_v = v;
            }
            if let Some(rad) = self.power_on_angle_rad(spec, tendon_plant.as_ref()) {
                physics.initial_angle_rad = rad;
            }
            servo.set_physics(physics);
            if let Some(fw) = spec.firmware_version {
                servo.set_firmware_version(fw);
            }
            let baud = spec.baud.unwrap_or(self.baud);
            let mut settings: Vec<(&str, i64)> = Vec::new();
            if let Ok(code) = check_baud(baud) {
                settings.push((BAUD_RATE.name(), i64::from(code)));
            }
            if let Some(p) = spec.protocol {
                settings.push((PROTOCOL_TYPE.name(), i64::from(p)));
            }
            // EEPROM first: RAM settings would be lost to the power-on an EEPROM one implies.
            let table = model.table();
            let mut ordered: Vec<(&String, &i64)> = spec.settings.iter().collect();
            ordered.sort_by_key(|(name, _)| table.register(name).map(|r| r.area == Area::Ram));
            settings.extend(ordered.into_iter().map(|(n, &v)| (n.as_str(), v)));
            for (name, value) in settings {
                servo.configure(name, value).map_err(|e| SimError::Invalid {
                    path: self.name.clone(),
                    message: format!("servo {}: {e}", spec.id),
                })?;
            }
            bus.add_servo(servo)?;
        }
        if let Some(plant) = tendon_plant {
            bus.set_plant(Box::new(plant));
        } else if !self.springs.is_empty() {
            bus.set_plant(Box::new(SpringStopPlant::new(self.springs.clone())));
        }
        bus.set_faults(FaultInjector::new(self.seed, self.faults.clone()));
        bus.set_answer_crc_errors(self.answer_crc_errors);
        bus.set_processing_latency(std::time::Duration::from_micros(u64::from(self.processing_latency_us)));
        Ok(bus)
    }
}

impl SimBus {
    /// The bus a scenario describes ([`Scenario::build_bus`]).
    pub fn from_scenario(scenario: &Scenario) -> Result<SimBus, SimError> {
        scenario.build_bus()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What a scenario refused after parsing says, checked to name its file: the
    /// scenario's checks carry their reason as text (`SimError::Invalid`, no variant each).
    fn invalid(text: &str) -> String {
        match Scenario::parse(text, "s.ron") {
            Err(SimError::Invalid { path, message }) if path == "s.ron" => message,
            other => panic!("expected s.ron refused as invalid, got {other:?}"),
        }
    }

    #[test]
    fn errors_carry_line_and_column() {
        let text = "(\n  name: \"x\",\n  servos: [],\n  colour: 3,\n)";
        let err = Scenario::parse(text, "bad.ron").unwrap_err();
        let SimError::Parse { path, line, column, .. } = &err else { panic!("{err}") };
        assert_eq!((path.as_str(), *line), ("bad.ron", 4), "{err}");
        assert!(*column >= 3, "{err}");
        // The simulator's one wording check: the message starts with file and line.
        assert!(err.to_string().starts_with("bad.ron:4:"), "{err}");
    }

    #[test]
    fn bad_settings_are_named() {
        let text = r#"(name: "x", servos: [(id: 1, model: "XC330-T288", settings: {"goal_positon": 5})])"#;
        let err = invalid(text);
        assert!(err.contains("goal_positon") && err.contains("servo 1"), "{err}");
        let text =
            r#"(name: "x", servos: [(id: 1, model: "XC330-T288", settings: {"current_limit": 5000})])"#;
        let err = invalid(text);
        assert!(err.contains("current_limit") && err.contains("5000"), "{err}");
        let text = r#"(name: "x", servos: [(id: 1, model: "XC330-T281")])"#;
        assert!(invalid(text).contains("XC330-T281"));
        let text = r#"(name: "x", servos: [(id: 1, model: "XC330-T288", baud: 4500000)])"#;
        let err = invalid(text);
        assert!(err.contains("4500000"), "{err}");
        let text = r#"(name: "x", servos: [(id: 1, model: "XC330-T288")], faults: [NoReply(id: 2)])"#;
        assert!(invalid(text).contains("servo 2"));
    }

    #[test]
    fn a_servo_can_be_set_to_protocol_1() {
        let text = r#"(name: "x", servos: [
            (id: 1, model: "XM430-W350", protocol: 1),
            (id: 2, model: "XM430-W350"),
        ])"#;
        let bus = Scenario::parse(text, "s.ron").unwrap().build_bus().unwrap();
        assert_eq!(bus.servo(1).unwrap().protocol(), crate::dynamixel::Protocol::V1);
        assert_eq!(bus.servo(2).unwrap().protocol(), crate::dynamixel::Protocol::V2);
        // The X330 models answer 2.0 only.
        let text = r#"(name: "x", servos: [(id: 4, model: "XC330-T288", protocol: 1)])"#;
        let err = invalid(text);
        assert!(err.contains("servo 4") && err.contains("protocol 1"), "{err}");
        let text = r#"(name: "x", servos: [(id: 1, model: "XM430-W350", protocol: 3)])"#;
        assert!(invalid(text).contains("protocol 3"));
    }

    #[test]
    fn settings_reach_the_servos() {
        let text = r#"(name: "x", baud: 2000000, servos: [
            (id: 3, model: "XL330-M288", settings: {"return_delay_time": 0, "operating_mode": 5, "goal_current": 100}),
        ])"#;
        let scenario = Scenario::parse(text, "s.ron").unwrap();
        let mut bus = scenario.build_bus().unwrap();
        let s = bus.servo_mut(3).unwrap();
        assert_eq!(s.register_value("baud_rate"), Some(4));
        assert_eq!(s.register_value("return_delay_time"), Some(0));
        assert_eq!(s.register_value("operating_mode"), Some(5));
        assert_eq!(s.register_value("goal_current"), Some(100));
    }
}
