//! The in-process simulator paced on the wall clock, for the console: the virtual bus
//! answers at once, so a loop on it would run as fast as the machine goes; a person
//! watching needs the hand to move in real time. [`RealTimeSim`] is the [`SimBus`] with its
//! clock held to the wall clock (never behind it) and the plant's truth read for
//! `/api/sim` ([`RealTimeSim::truth`]); [`sim_setup`] builds it from a scenario file, as `tendon console --sim` does.

use std::sync::Arc;
use std::time::Duration;

use serde::Serialize;

use crate::bus::{Instant, Transport, TransportError};
use crate::dynamixel::{Client, ClientConfig};
use crate::hand::Hand;
use crate::sim::tendon_plant::taut_with_true_spools;
use crate::sim::{Scenario, SimBus};
use crate::spool::MeasuredSpool;

use super::protocol::CalibrationInfo;
use super::session::calibration_in_use;
use super::ConsoleError;
use crate::calib::file::CalibFile;
use crate::calib::select::{self, SelectOptions};
use crate::solve;

/// One servo as the simulator has it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ServoTruth {
    /// Its ID.
    pub id: u8,
    /// Goal Position (raw ticks).
    pub goal_position: i64,
    /// Present Position (raw ticks).
    pub present_position: i64,
    /// Torque Enable.
    pub torque_on: bool,
    /// Goal Current (raw).
    pub goal_current: i64,
}

/// The simulator's truth, as `/api/sim` gives it.
#[derive(Debug, Clone, Serialize, Default, PartialEq)]
pub struct SimTruth {
    /// The simulator's clock (s).
    pub t_s: f64,
    /// Every servo.
    pub servos: Vec<ServoTruth>,
    /// The plant's true joint angles (deg), per joint.
    pub joints_deg: Vec<f64>,
    /// The fingertips at the true angles (mm), per chain.
    pub fingertips_mm: Vec<[f64; 3]>,
}

/// A [`SimBus`] whose clock follows the wall clock.
pub struct RealTimeSim {
    bus: SimBus,
    origin: std::time::Instant,
    hand: Arc<Hand>,
}

impl RealTimeSim {
    /// `bus` from now on in real time (joints and fingertips of its truth on `hand`, the
    /// one the plant is built on).
    pub fn new(bus: SimBus, hand: Arc<Hand>) -> RealTimeSim {
        RealTimeSim { bus, origin: std::time::Instant::now(), hand }
    }

    fn wall(&self) -> Instant {
        Instant(self.origin.elapsed())
    }

    /// The bus's clock brought up to the wall clock.
    fn catch_up(&mut self) {
        let wall = self.wall();
        self.bus.advance_to(wall);
    }

    /// The simulator's truth now (its clock caught up with the wall clock first, so a hand
    /// no loop drives still settles as it would).
    pub fn truth(&mut self) -> SimTruth {
        self.catch_up();
        let ids: Vec<u8> = self.bus.servos().iter().map(|s| s.id()).collect();
        let mut servos = Vec::with_capacity(ids.len());
        for id in ids {
            if let Some(s) = self.bus.servo_mut(id) {
                servos.push(ServoTruth {
                    id,
                    goal_position: s.register_value("goal_position").unwrap_or(0),
                    present_position: s.register_value("present_position").unwrap_or(0),
                    torque_on: s.torque_enabled(),
                    goal_current: s.register_value("goal_current").unwrap_or(0),
                });
            }
        }
        let q = self.bus.tendon_plant().map(|p| p.joint_angles_rad().to_vec()).unwrap_or_default();
        let fingertips_mm = if q.len() == self.hand.joint_count() {
            (0..self.hand.chains.len())
                .filter_map(|c| solve::fingertip(&self.hand, c, &q).ok().map(|p| p.to_array()))
                .collect()
        } else {
            Vec::new()
        };
        SimTruth {
            t_s: self.bus.now().0.as_secs_f64(),
            servos,
            joints_deg: q.iter().map(|r| r.to_degrees()).collect(),
            fingertips_mm,
        }
    }
}

impl Transport for RealTimeSim {
    fn name(&self) -> &str {
        self.bus.name()
    }
    fn baud_rate(&self) -> u32 {
        self.bus.baud_rate()
    }
    fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError> {
        self.bus.set_baud_rate(baud)
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.catch_up();
        self.bus.write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        self.bus.read(buf, deadline)
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        self.bus.discard_input()
    }
    fn now(&self) -> Instant {
        self.bus.now().max(self.wall())
    }
    fn sleep(&mut self, duration: Duration) {
        let until = self.now().0 + duration;
        let wall = self.wall().0;
        if until > wall {
            std::thread::sleep(until - wall);
        }
        self.bus.advance_to(Instant(until));
    }
}

/// The in-process simulator of a scenario, ready for [`super::worker::spawn`] (with
/// [`RealTimeSim::truth`] for `/api/sim`).
pub struct SimSetup {
    /// A client on the real-time simulator.
    pub client: Client<RealTimeSim>,
    /// The spools: as the calibration measured them, or from the plant's truth.
    pub measured: Vec<Option<MeasuredSpool>>,
    /// The calibration in use per tendon, as `hello` says it.
    pub calibration: Vec<CalibrationInfo>,
    /// `sim <scenario>`.
    pub source: String,
}

/// The scenario at `path` simulated for `hand` in real time.
///
/// With a calibration (`calib`: its path and contents, as `tendon calibrate` measured it on
/// this simulator), the spools are driven as it measured them from where the simulator powers
/// them on, as on a rig: the plant's true spool parameters stay hidden. Without one, the hand
/// is put at its reference pose with every tendon just taut and the spools are taken from the
/// plant's truth ([`taut_with_true_spools`]), and `hello` says "plant truth".
pub fn sim_setup(
    hand: &Hand,
    path: &std::path::Path,
    calib: Option<(&std::path::Path, &CalibFile)>,
) -> Result<SimSetup, ConsoleError> {
    let mut scenario = Scenario::load(path)?;
    let (measured, calibration) = match calib {
        Some((calib_path, file)) => {
            let spools = select::for_hand(file, calib_path, hand, &SelectOptions::default())?;
            let calibration = calibration_in_use(hand, Some((calib_path, file)), &spools.measured);
            (spools.measured, calibration)
        }
        None => {
            let measured = taut_with_true_spools(&mut scenario, hand)?;
            let calibration = hand
                .tendons
                .iter()
                .map(|t| CalibrationInfo {
                    tendon: t.name.clone(),
                    file: path.display().to_string(),
                    date: String::new(),
                    measured_over: "plant truth".into(),
                })
                .collect();
            (measured, calibration)
        }
    };
    let bus = scenario.build_bus_with_hand(hand)?;
    let sim = RealTimeSim::new(bus, Arc::new(hand.clone()));
    // The simulator answers at once: the loop's reply margin can be tight.
    let client = Client::with_config(
        sim,
        ClientConfig { return_delay_us: 0, margin_us: 300, ..ClientConfig::default() },
    );
    Ok(SimSetup { client, measured, calibration, source: format!("sim {}", path.display()) })
}
