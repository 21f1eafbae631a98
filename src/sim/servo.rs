//! One virtual X-series servo: its model's whole control table (EEPROM and RAM) with
//! the manufacturer's defaults, the instruction semantics and refusals of the real
//! firmware, and the physics of the motor and spool behind it.
//!
//! The servo knows nothing of the bus: [`VirtualServo::execute`] takes a decoded
//! request and says what to answer; [`VirtualServo::step`] advances the physics by one
//! step given the external torque a plant puts on the spool.
//!
//! Physics, per step: a profile generator (trapezoid from Profile Velocity and
//! Acceleration, or time-based), a PD position loop or PI velocity loop producing a
//! current demand, capped by Goal Current (current and current-based position modes)
//! and Current Limit, then a DC motor model from the spec sheet (torque per amp = stall
//! torque / stall current, back-EMF = supply / no-load speed, resistance = supply /
//! stall current) whose voltage is capped by Goal PWM and PWM Limit, and a spool with
//! reflected inertia. Temperature follows a first-order model driven by current².
//!
//! Powered, the spec sheet's constants already carry the gear train's losses (its torque
//! per amp is measured at the output). Unpowered (torque off by a write or by a hardware
//! error's shutdown) the spool is what a 288:1 train makes it, hardly back-drivable: it
//! does not turn until the load on it passes the model's back-drive friction
//! ([`crate::dynamixel::control_table::MotorSpec::backdrive_friction_nm`], 0.39 N·m for
//! an XC330-T288: a tendon pulling 47 N on an 8 mm spool), and past that it turns
//! slowly, against the same friction plus the motor's speed-torque slope on the
//! reflected inertia. A tendon held by its joints' passive stiffness (a few N) therefore
//! leaves the spool where it was, and a slack string (no load) stops it.

use crate::dynamixel::control_table::regs::*;
use crate::dynamixel::control_table::{
    Access, Area, ControlTable, Limit, Model, Register, BAUD_RATES, BUS_WATCHDOG_TRIPPED, RAD_PER_PULSE,
    RAD_S2_PER_ACCELERATION_LSB, RAD_S_PER_VELOCITY_LSB,
};
use crate::dynamixel::device::{status, DeviceRequest, FactoryResetMode, BACKUP_KEY, CLEAR_MULTI_TURN};
use crate::dynamixel::status::HardwareErrorStatus;

const PULSES_PER_REV: f64 = 4096.0;
/// Position error (rad) at which the position loop asks for stall torque.
const FULL_TORQUE_ERROR_RAD: f64 = 0.1;
/// Damping ratio of the position loop.
const POSITION_DAMPING_RATIO: f64 = 0.8;
/// Position window (pulses) of Moving Status' In-Position bit.
const IN_POSITION_PULSES: f64 = 16.0;
/// Below this speed (rad/s) a spool counts as stalled for the overload detector.
const STALL_SPEED_RAD_S: f64 = 0.05;

/// Physical parameters of a virtual servo that the control table does not hold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoPhysics {
    /// Supply voltage at the servo (V).
    pub supply_voltage_v: f64,
    /// Ambient temperature (°C).
    pub ambient_c: f64,
    /// Temperature rise (K) a continuous stall current would settle at.
    pub stall_temperature_rise_c: f64,
    /// Thermal time constant (s).
    pub thermal_time_constant_s: f64,
    /// Multiplies the heating (a fault: a servo that overheats).
    pub heating_factor: f64,
    /// Mechanical time constant of motor + spool (s): sets the reflected inertia.
    pub mechanical_time_constant_s: f64,
    /// Viscous friction at the output (N·m·s/rad).
    pub friction_nm_s_per_rad: f64,
    /// How long the output may stay saturated on a stalled spool before Overload (s).
    pub overload_time_s: f64,
    /// Spool angle at power-on (rad, physical, multi-turn).
    pub initial_angle_rad: f64,
}

impl ServoPhysics {
    /// Defaults for `model` at its recommended supply voltage.
    pub fn for_model(model: Model) -> Self {
        ServoPhysics {
            supply_voltage_v: model.motor().nominal_voltage_v,
            ambient_c: 25.0,
            stall_temperature_rise_c: 110.0,
            thermal_time_constant_s: 30.0,
            heating_factor: 1.0,
            mechanical_time_constant_s: 0.01,
            friction_nm_s_per_rad: 0.0,
            overload_time_s: 1.0,
            initial_angle_rad: 0.0,
        }
    }
}

/// What a servo answers to a request addressed to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Answer {
    /// Nothing (Status Return Level, broadcast, secondary ID).
    Silent,
    /// A status packet with this error byte (alert bit included); for reads the data
    /// were appended to the caller's buffer.
    Status(u8),
}

/// How a packet reached the servo.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Addressed {
    /// To its own ID: executed and answered per Status Return Level.
    Own,
    /// To the broadcast ID: executed, never answered (except the read family, which the
    /// bus handles).
    Broadcast,
    /// To its Secondary ID: RAM-area instructions executed, never answered.
    Secondary,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
enum ProfileKind {
    #[default]
    None,
    Rectangular,
    Triangular,
    Trapezoidal,
}

impl ProfileKind {
    fn bits(self) -> u8 {
        match self {
            ProfileKind::None => 0,
            ProfileKind::Rectangular => 0x10,
            ProfileKind::Triangular => 0x20,
            ProfileKind::Trapezoidal => 0x30,
        }
    }
}

/// One virtual servo.
#[derive(Clone, Debug)]
pub struct VirtualServo {
    model: Model,
    table: &'static ControlTable,
    mem: Vec<u8>,
    registered: Option<(u16, Vec<u8>)>,
    backup: Option<Vec<u8>>,
    physics: ServoPhysics,
    // Mechanics, physical frame.
    angle_rad: f64,
    velocity_rad_s: f64,
    load_torque_nm: f64,
    spool_locked: bool,
    // Electrics.
    current_a: f64,
    pwm_fraction: f64,
    temperature_c: f64,
    // Control, servo frame (reverse bit applied, turn offset removed, no homing offset).
    turn_offset_pulses: f64,
    goal_rad: f64,
    traj_pos_rad: f64,
    traj_vel_rad_s: f64,
    profile_vmax_rad_s: f64,
    profile_acc_rad_s2: f64,
    profile_kind: ProfileKind,
    velocity_target_rad_s: f64,
    velocity_integral_nm: f64,
    // Timers.
    since_boot_s: f64,
    saturated_stall_s: f64,
    watchdog_idle_s: f64,
    watchdog_tripped: bool,
}

impl VirtualServo {
    /// A factory-fresh servo of `model` (ID 1, 57600 baud, firmware 52), then given `id`.
    pub fn new(model: Model, id: u8) -> Self {
        let table = model.table();
        let physics = ServoPhysics::for_model(model);
        let mut servo = VirtualServo {
            model,
            table,
            mem: table.defaults().to_vec(),
            registered: None,
            backup: None,
            physics,
            angle_rad: physics.initial_angle_rad,
            velocity_rad_s: 0.0,
            load_torque_nm: 0.0,
            spool_locked: false,
            current_a: 0.0,
            pwm_fraction: 0.0,
            temperature_c: physics.ambient_c,
            turn_offset_pulses: 0.0,
            goal_rad: 0.0,
            traj_pos_rad: 0.0,
            traj_vel_rad_s: 0.0,
            profile_vmax_rad_s: 0.0,
            profile_acc_rad_s2: 0.0,
            profile_kind: ProfileKind::None,
            velocity_target_rad_s: 0.0,
            velocity_integral_nm: 0.0,
            since_boot_s: 0.0,
            saturated_stall_s: 0.0,
            watchdog_idle_s: 0.0,
            watchdog_tripped: false,
        };
        servo.set(ID, id);
        servo.power_on();
        servo
    }

    /// Replaces the physical parameters (the spool keeps its present angle unless
    /// `initial_angle_rad` differs from the old one, in which case it is moved there and
    /// the servo powers on again).
    pub fn set_physics(&mut self, physics: ServoPhysics) {
        let moved = physics.initial_angle_rad != self.physics.initial_angle_rad;
        self.physics = physics;
        if moved {
            self.angle_rad = physics.initial_angle_rad;
            self.velocity_rad_s = 0.0;
            self.power_on();
        }
    }

    /// The motor, spool and supply model the servo simulates.
    pub fn physics(&self) -> &ServoPhysics {
        &self.physics
    }

    /// Sets the firmware version the servo reports (address 6, ping).
    pub fn set_firmware_version(&mut self, version: u8) {
        self.set(FIRMWARE_VERSION, version);
    }

    /// Sets an item as if configured before power-on (EEPROM or RAM, torque ignored),
    /// checked against its range. RAM items are lost at the next reboot.
    pub fn configure(
        &mut self,
        name: &str,
        raw: i64,
    ) -> Result<(), crate::dynamixel::control_table::ControlTableError> {
        let reg = *self.table.try_register(name)?;
        reg.check(raw)?;
        if reg.area == Area::Eeprom {
            self.put(&reg, raw);
            self.power_on();
        } else {
            // With the side effects of a bus write (torque on, goals), minus its checks.
            let mut bytes = [0u8; 4];
            reg.encode(raw, &mut bytes);
            self.apply_write(reg.address, &bytes[..usize::from(reg.size)]);
        }
        Ok(())
    }

    // ---- identity and bus-facing state -------------------------------------------

    /// The model the servo simulates.
    pub fn model(&self) -> Model {
        self.model
    }

    /// Its ID (control-table item `id`).
    pub fn id(&self) -> u8 {
        self.value(ID)
    }

    /// The firmware version the servo reports.
    pub fn firmware_version(&self) -> u8 {
        self.value(FIRMWARE_VERSION)
    }

    /// Its Secondary ID; `None` when unset (above 252).
    pub fn secondary_id(&self) -> Option<u8> {
        let id = self.value(SECONDARY_ID);
        (id <= crate::dynamixel::packet::MAX_ID).then_some(id)
    }

    /// The baud rate the servo listens at (bit/s).
    pub fn baud_bps(&self) -> u32 {
        BAUD_RATES.get(usize::from(self.value(BAUD_RATE))).copied().unwrap_or(57_600)
    }

    /// Return Delay Time in nanoseconds (2 µs per LSB).
    pub fn return_delay_ns(&self) -> u64 {
        u64::from(self.value(RETURN_DELAY_TIME)) * 2_000
    }

    /// The protocol the servo answers (Protocol Type, address 13): 1.0 when it is 1,
    /// 2.0 otherwise.
    pub fn protocol(&self) -> crate::dynamixel::Protocol {
        match self.value(PROTOCOL_TYPE) {
            1 => crate::dynamixel::Protocol::V1,
            _ => crate::dynamixel::Protocol::V2,
        }
    }

    /// Whether packets of `protocol` at `baud` reach this servo.
    pub fn listens(&self, baud: u32, protocol: crate::dynamixel::Protocol) -> bool {
        self.baud_bps() == baud && self.protocol() == protocol
    }

    /// Its Status Return Level (0: ping only, 1: reads, 2: all).
    pub fn status_return_level(&self) -> u8 {
        self.value(STATUS_RETURN_LEVEL)
    }

    /// Its Hardware Error Status bits (0: no error latched).
    pub fn hardware_error_status(&self) -> u8 {
        self.value(HARDWARE_ERROR_STATUS)
    }

    /// The alert bit every status packet carries while a hardware error is latched.
    pub fn alert(&self) -> u8 {
        if self.hardware_error_status() != 0 {
            status::ALERT
        } else {
            0
        }
    }

    /// Whether Torque Enable is on.
    pub fn torque_enabled(&self) -> bool {
        self.value(TORQUE_ENABLE) != 0
    }

    /// Its Operating Mode, raw.
    pub fn operating_mode(&self) -> u8 {
        self.value(OPERATING_MODE)
    }

    /// The operating mode (a write takes only the modes there are).
    fn mode(&self) -> Option<OperatingMode> {
        OperatingMode::from_raw(self.operating_mode())
    }

    /// Whether a Reg Write is waiting for Action.
    pub fn has_registered_write(&self) -> bool {
        self.registered.is_some()
    }

    /// The raw value of the item `name` as a read would return it now.
    pub fn register_value(&mut self, name: &str) -> Option<i64> {
        let reg = *self.table.register(name)?;
        self.sync_present();
        Some(self.get(&reg))
    }

    /// The whole memory image as a read would see it now (indirect data not mapped).
    pub fn memory(&mut self) -> &[u8] {
        self.sync_present();
        &self.mem
    }

    // ---- hidden truth, for tests --------------------------------------------------

    /// Physical spool angle (rad, multi-turn, never reset by reboots).
    pub fn spool_angle_rad(&self) -> f64 {
        self.angle_rad
    }

    /// Ticks the servo's Present Position stands off the physical spool angle's raw ticks:
    /// whole turns (its count restarts within one turn at power-on) plus its Homing Offset.
    /// What calibration measures is in the count's frame; the plant's truth is in raw ticks.
    pub fn count_frame_ticks(&mut self) -> f64 {
        let count = self.register_value("present_position").unwrap_or(0) as f64;
        let physical = self.direction() * self.angle_rad / RAD_PER_PULSE;
        ((count - physical) / PULSES_PER_REV).round() * PULSES_PER_REV
    }

    /// Spool angular velocity (rad/s, sign of the servo's direction).
    pub fn spool_velocity_rad_s(&self) -> f64 {
        self.velocity_rad_s
    }

    /// Motor current (A, sign of the servo's direction).
    pub fn current_a(&self) -> f64 {
        self.current_a
    }

    /// The external torque the plant put on the spool in the last step (N·m).
    pub fn load_torque_nm(&self) -> f64 {
        self.load_torque_nm
    }

    /// Output torque of the motor in the last step (N·m, physical frame).
    pub fn motor_torque_nm(&self) -> f64 {
        self.direction() * self.model.motor().torque_constant_nm_per_a() * self.current_a
    }

    /// Internal temperature (°C).
    pub fn temperature_c(&self) -> f64 {
        self.temperature_c
    }

    /// Locks (or frees) the spool mechanically: a jammed spool.
    pub fn set_spool_locked(&mut self, locked: bool) {
        self.spool_locked = locked;
        if locked {
            self.velocity_rad_s = 0.0;
        }
    }

    /// Whether the spool is mechanically locked (jammed).
    pub fn spool_locked(&self) -> bool {
        self.spool_locked
    }

    /// Changes the supply voltage (brown-out, over-voltage).
    pub fn set_supply_voltage(&mut self, volts: f64) {
        self.physics.supply_voltage_v = volts;
    }

    /// Multiplies the heating (1 = normal).
    pub fn set_heating_factor(&mut self, factor: f64) {
        self.physics.heating_factor = factor;
    }

    /// Tells the servo an instruction packet was heard (feeds the Bus Watchdog).
    pub fn heard_packet(&mut self) {
        self.watchdog_idle_s = 0.0;
    }

    // ---- memory helpers -----------------------------------------------------------

    /// The value of a typed item in memory.
    fn value<T: RegValue>(&self, reg: Reg<T>) -> T {
        reg.decode(&self.mem[usize::from(reg.address())..usize::from(reg.end())])
    }

    fn set<T: RegValue>(&mut self, reg: Reg<T>, v: T) {
        let a = usize::from(reg.address());
        self.mem[a..usize::from(reg.end())].copy_from_slice(&v.to_bytes()[..usize::from(T::SIZE)]);
    }

    fn get(&self, reg: &Register) -> i64 {
        reg.decode(&self.mem[usize::from(reg.address)..usize::from(reg.end())])
    }

    fn put(&mut self, reg: &Register, raw: i64) {
        let (a, e) = (usize::from(reg.address), usize::from(reg.end()));
        reg.encode(raw, &mut self.mem[a..e]);
    }

    fn direction(&self) -> f64 {
        if self.value(DRIVE_MODE) & 0x01 != 0 {
            -1.0
        } else {
            1.0
        }
    }

    fn time_based_profile(&self) -> bool {
        self.value(DRIVE_MODE) & 0x04 != 0
    }

    fn is_position_mode(&self) -> bool {
        matches!(
            self.mode(),
            Some(
                OperatingMode::Position
                    | OperatingMode::ExtendedPosition
                    | OperatingMode::CurrentBasedPosition
            )
        )
    }

    /// Present position in the servo frame without homing offset (pulses, fractional).
    fn position_pulses(&self) -> f64 {
        self.direction() * self.angle_rad / RAD_PER_PULSE - self.turn_offset_pulses
    }

    fn position_rad(&self) -> f64 {
        self.position_pulses() * RAD_PER_PULSE
    }

    fn velocity_servo_rad_s(&self) -> f64 {
        self.direction() * self.velocity_rad_s
    }

    fn homing_offset(&self) -> i32 {
        self.value(HOMING_OFFSET)
    }

    fn current_limit_a(&self) -> f64 {
        f64::from(self.value(CURRENT_LIMIT)) * self.model.current_a_per_lsb()
    }

    // ---- power-on, reboot, resets -------------------------------------------------

    /// RAM back to defaults, as at power-on or after Reboot.
    fn power_on(&mut self) {
        let ram = usize::from(RAM_START);
        let defaults = self.table.defaults();
        self.mem[ram..].copy_from_slice(&defaults[ram..]);
        let pwm_limit = self.value(PWM_LIMIT) as i16;
        let current_limit = self.value(CURRENT_LIMIT) as i16;
        self.set(GOAL_PWM, pwm_limit);
        self.set(GOAL_CURRENT, current_limit);
        self.registered = None;
        self.watchdog_tripped = false;
        self.watchdog_idle_s = 0.0;
        self.saturated_stall_s = 0.0;
        self.since_boot_s = 0.0;
        self.velocity_integral_nm = 0.0;
        self.current_a = 0.0;
        self.pwm_fraction = 0.0;
        self.set(BACKUP_READY, u8::from(self.backup.is_some()));
        if self.value(STARTUP_CONFIGURATION) & 0x02 != 0 {
            self.restore_ram_backup();
        }
        self.reset_turns();
        self.hold_here();
        if self.value(STARTUP_CONFIGURATION) & 0x01 != 0 {
            self.set(TORQUE_ENABLE, 1);
        }
    }

    /// Present Position back within one turn (0..4095, then + Homing Offset).
    fn reset_turns(&mut self) {
        let old = self.turn_offset_pulses;
        let raw = self.direction() * self.angle_rad / RAD_PER_PULSE;
        self.turn_offset_pulses = (raw / PULSES_PER_REV).floor() * PULSES_PER_REV;
        let shift = (self.turn_offset_pulses - old) * RAD_PER_PULSE;
        self.goal_rad -= shift;
        self.traj_pos_rad -= shift;
    }

    /// Goal and trajectory at the present position, at rest.
    fn hold_here(&mut self) {
        let pos = self.position_rad();
        self.goal_rad = pos;
        self.traj_pos_rad = pos;
        self.traj_vel_rad_s = 0.0;
        self.velocity_target_rad_s = 0.0;
        self.profile_kind = ProfileKind::None;
        let goal = (pos / RAD_PER_PULSE).round() + f64::from(self.homing_offset());
        self.set(GOAL_POSITION, goal.clamp(-1_048_575.0, 1_048_575.0) as i32);
    }

    fn latch_hardware_error(&mut self, bit: u8) {
        if self.value(SHUTDOWN) & bit == 0 {
            return;
        }
        let hw = self.hardware_error_status() | bit;
        self.set(HARDWARE_ERROR_STATUS, hw);
        self.set(TORQUE_ENABLE, 0);
    }

    // ---- instructions ---------------------------------------------------------------

    /// Executes `request`, appending any read data to `data`.
    pub fn execute(&mut self, request: &DeviceRequest<'_>, via: Addressed, data: &mut Vec<u8>) -> Answer {
        let secondary = via == Addressed::Secondary;
        let result: Result<(), u8> = match *request {
            DeviceRequest::Ping => {
                data.extend_from_slice(&self.model.number().to_le_bytes());
                data.push(self.firmware_version());
                Ok(())
            }
            DeviceRequest::Read { address, length } => {
                if via != Addressed::Own {
                    return Answer::Silent;
                }
                self.read_into(address, length, data)
            }
            DeviceRequest::Write { address, data: bytes } => self.write(address, bytes, secondary),
            DeviceRequest::RegWrite { address, data: bytes } => self.reg_write(address, bytes, secondary),
            DeviceRequest::Action => self.action(),
            DeviceRequest::FactoryReset(mode) => {
                if secondary || (via == Addressed::Broadcast && mode == FactoryResetMode::All) {
                    return Answer::Silent;
                }
                // The status goes out (as the servo was) before the reset takes effect.
                let answer = self.answer(request, via, Ok(()), self.alert());
                self.factory_reset(mode);
                return answer;
            }
            DeviceRequest::Reboot => {
                if secondary {
                    return Answer::Silent;
                }
                let answer = self.answer(request, via, Ok(()), self.alert());
                self.power_on();
                return answer;
            }
            DeviceRequest::Clear { option, key } => {
                if secondary {
                    return Answer::Silent;
                }
                self.clear(option, key)
            }
            DeviceRequest::ControlTableBackup { option, key } => {
                if secondary {
                    return Answer::Silent;
                }
                self.backup(option, key)
            }
            // The read and write families addressed to one servo come here only from
            // the bus, which handles their per-servo parts itself.
            DeviceRequest::SyncRead { .. }
            | DeviceRequest::FastSyncRead { .. }
            | DeviceRequest::BulkRead { .. }
            | DeviceRequest::FastBulkRead { .. }
            | DeviceRequest::SyncWrite { .. }
            | DeviceRequest::BulkWrite { .. } => return Answer::Silent,
        };
        let alert = self.alert();
        self.answer(request, via, result, alert)
    }

    fn answer(
        &self,
        request: &DeviceRequest<'_>,
        via: Addressed,
        result: Result<(), u8>,
        alert: u8,
    ) -> Answer {
        if via != Addressed::Own {
            return Answer::Silent;
        }
        let srl = self.status_return_level();
        let answers = match request {
            DeviceRequest::Ping => true,
            r if r.is_read() => srl >= 1,
            _ => srl >= 2,
        };
        if !answers {
            return Answer::Silent;
        }
        Answer::Status(result.err().unwrap_or(0) | alert)
    }

    /// Answers a malformed request addressed to this servo.
    pub fn refuse(&self, error: u8) -> Answer {
        if self.status_return_level() >= 2 {
            Answer::Status(error | self.alert())
        } else {
            Answer::Silent
        }
    }

    /// Reads `length` bytes from `address` for a reply (Read, Sync/Bulk Read). Beyond
    /// the table: Access Error and no data. Gaps inside the table read as zero.
    pub fn read_into(&mut self, address: u16, length: u16, data: &mut Vec<u8>) -> Result<(), u8> {
        let end = usize::from(address) + usize::from(length);
        if length == 0 || end > self.mem.len() {
            return Err(status::ACCESS);
        }
        self.sync_present();
        let start = data.len();
        data.extend_from_slice(&self.mem[usize::from(address)..end]);
        for block in self.table.indirect_blocks() {
            let (ds, de) = (usize::from(block.data_start), usize::from(block.data_start) + block.count);
            let (lo, hi) = (usize::from(address).max(ds), end.min(de));
            for a in lo..hi {
                let slot = block.address_start as usize + 2 * (a - ds);
                let target = usize::from(u16::from_le_bytes([self.mem[slot], self.mem[slot + 1]]));
                data[start + a - usize::from(address)] = self.mem.get(target).copied().unwrap_or(0);
            }
        }
        Ok(())
    }

    /// Checks a write of `bytes` at `address` as the firmware does, without applying it.
    fn check_write(&self, address: u16, bytes: &[u8], secondary: bool) -> Result<(), u8> {
        let end = usize::from(address) + bytes.len();
        if end > self.mem.len() {
            return Err(status::ACCESS);
        }
        let mut a = address;
        // Item by item: access first, then length, range, limit.
        while usize::from(a) < end {
            let Some(reg) = self.table.at(a) else { return Err(status::ACCESS) };
            if reg.access != Access::RW {
                return Err(status::ACCESS);
            }
            if reg.area == Area::Eeprom && (self.torque_enabled() || secondary) {
                return Err(status::ACCESS);
            }
            if reg.address < address || usize::from(reg.end()) > end {
                return Err(status::DATA_LENGTH);
            }
            let off = usize::from(reg.address - address);
            let raw = reg.decode(&bytes[off..off + usize::from(reg.size)]);
            if reg.check(raw).is_err() {
                return Err(status::DATA_RANGE);
            }
            if let Some(limit) = reg.limit {
                if self.watchdog_tripped {
                    return Err(status::DATA_RANGE);
                }
                if !self.within_limit(limit, raw) {
                    return Err(status::DATA_LIMIT);
                }
            }
            if reg.address == TORQUE_ENABLE.address() && raw == 1 && self.hardware_error_status() != 0 {
                // A latched hardware error keeps the output off until Reboot.
                return Err(status::RESULT_FAIL);
            }
            a = reg.end();
        }
        Ok(())
    }

    fn within_limit(&self, limit: Limit, raw: i64) -> bool {
        match limit {
            Limit::Symmetric(item) => {
                let bound = self.table.starting_at(item.address).map_or(i64::MAX, |r| self.get(r));
                raw.abs() <= bound
            }
            Limit::PositionWindow => {
                self.mode() != Some(OperatingMode::Position)
                    || (i64::from(self.value(MIN_POSITION_LIMIT))..=i64::from(self.value(MAX_POSITION_LIMIT)))
                        .contains(&raw)
            }
        }
    }

    /// A Write: checked as a whole, then applied with its side effects.
    pub fn write(&mut self, address: u16, bytes: &[u8], secondary: bool) -> Result<(), u8> {
        self.check_write(address, bytes, secondary)?;
        self.apply_write(address, bytes);
        Ok(())
    }

    fn apply_write(&mut self, address: u16, bytes: &[u8]) {
        let old_torque = self.torque_enabled();
        let old_mode = self.operating_mode();
        let start = usize::from(address);
        self.mem[start..start + bytes.len()].copy_from_slice(bytes);
        let end = address + bytes.len() as u16;
        // Indirect data write through to their targets.
        let mut touched_indirect = false;
        for block in self.table.indirect_blocks() {
            let (ds, de) = (block.data_start, block.data_start + block.count as u16);
            for a in address.max(ds)..end.min(de) {
                let slot = usize::from(block.address_start) + 2 * usize::from(a - ds);
                let target = usize::from(u16::from_le_bytes([self.mem[slot], self.mem[slot + 1]]));
                if let Some(reg) = self.table.at(target as u16) {
                    if reg.access == Access::RW && reg.area == Area::Ram {
                        self.mem[target] = bytes[usize::from(a - address)];
                        touched_indirect = true;
                    }
                }
            }
        }
        if self.operating_mode() != old_mode {
            self.mode_changed();
        }
        if !old_torque && self.torque_enabled() {
            self.torque_switched_on();
        }
        if touched_indirect {
            self.after_write(RAM_START, self.mem.len() as u16);
        } else {
            self.after_write(address, end);
        }
    }

    /// Side effects of items in `address..end` having been written.
    fn after_write(&mut self, address: u16, end: u16) {
        let touches = |a: u16, size: u16| address < a + size && a < end;
        if touches(BUS_WATCHDOG.address(), 1) && self.value(BUS_WATCHDOG) == 0 {
            self.watchdog_tripped = false;
        }
        let goal_written = touches(GOAL_POSITION.address(), 4)
            || touches(GOAL_VELOCITY.address(), 4)
            || touches(GOAL_CURRENT.address(), 2)
            || touches(GOAL_PWM.address(), 2);
        if goal_written && !self.torque_enabled() && self.value(DRIVE_MODE) & 0x08 != 0 {
            // Drive Mode bit 3: "Torque On by Goal Update".
            if self.hardware_error_status() == 0 {
                self.set(TORQUE_ENABLE, 1);
                self.torque_switched_on_keep_goal();
            }
        }
        if touches(GOAL_POSITION.address(), 4)
            || touches(PROFILE_VELOCITY.address(), 4)
            || touches(PROFILE_ACCELERATION.address(), 4)
        {
            self.plan_profile();
        }
    }

    fn torque_switched_on(&mut self) {
        if self.mode() == Some(OperatingMode::Position) {
            self.reset_turns();
        }
        // The servo takes its present position as the goal, so it does not jump.
        self.hold_here();
        self.velocity_integral_nm = 0.0;
        self.watchdog_idle_s = 0.0;
    }

    fn torque_switched_on_keep_goal(&mut self) {
        if self.mode() == Some(OperatingMode::Position) {
            self.reset_turns();
        }
        let pos = self.position_rad();
        self.traj_pos_rad = pos;
        self.traj_vel_rad_s = 0.0;
        self.velocity_integral_nm = 0.0;
        self.plan_profile();
    }

    fn mode_changed(&mut self) {
        let defaults = self.table.defaults();
        for a in
            [VELOCITY_I_GAIN.address(), VELOCITY_P_GAIN.address(), 80, 82, POSITION_P_GAIN.address(), 88, 90]
        {
            let a = usize::from(a);
            self.mem[a..a + 2].copy_from_slice(&defaults[a..a + 2]);
        }
        self.set(PROFILE_ACCELERATION, 0);
        self.set(PROFILE_VELOCITY, 0);
        let pwm_limit = self.value(PWM_LIMIT) as i16;
        let current_limit = self.value(CURRENT_LIMIT) as i16;
        self.set(GOAL_PWM, pwm_limit);
        self.set(GOAL_CURRENT, current_limit);
        self.set(GOAL_VELOCITY, 0);
        if self.mode() == Some(OperatingMode::Position) {
            self.reset_turns();
        }
        self.hold_here();
    }

    fn reg_write(&mut self, address: u16, bytes: &[u8], secondary: bool) -> Result<(), u8> {
        self.check_write(address, bytes, secondary)?;
        self.registered = Some((address, bytes.to_vec()));
        self.set(REGISTERED_INSTRUCTION, 1);
        Ok(())
    }

    fn action(&mut self) -> Result<(), u8> {
        let Some((address, bytes)) = self.registered.take() else { return Err(status::INSTRUCTION) };
        self.set(REGISTERED_INSTRUCTION, 0);
        // Checked again: torque or limits may have changed since it was registered.
        self.write(address, &bytes, false)
    }

    fn factory_reset(&mut self, mode: FactoryResetMode) {
        let id = self.value(ID);
        let baud = self.value(BAUD_RATE);
        let identity: Vec<u8> = self.mem[..usize::from(ID.address())].to_vec();
        let eeprom = usize::from(RAM_START);
        self.mem[..eeprom].copy_from_slice(&self.table.defaults()[..eeprom]);
        self.mem[..usize::from(ID.address())].copy_from_slice(&identity);
        if mode != FactoryResetMode::All {
            self.set(ID, id);
        }
        if mode == FactoryResetMode::ExceptIdAndBaud {
            self.set(BAUD_RATE, baud);
        }
        self.power_on();
    }

    fn clear(&mut self, option: u8, key: [u8; 4]) -> Result<(), u8> {
        if (option, key) != CLEAR_MULTI_TURN {
            return Err(status::DATA_RANGE);
        }
        if self.is_moving() {
            return Err(status::RESULT_FAIL);
        }
        self.reset_turns();
        if self.torque_enabled() {
            let pos = self.position_rad();
            self.goal_rad = pos;
            self.traj_pos_rad = pos;
        } else {
            self.hold_here();
        }
        Ok(())
    }

    fn backup(&mut self, option: u8, key: [u8; 4]) -> Result<(), u8> {
        if key != BACKUP_KEY || !(1..=2).contains(&option) {
            return Err(status::DATA_RANGE);
        }
        if self.torque_enabled() {
            return Err(status::RESULT_FAIL);
        }
        if option == 1 {
            self.backup = Some(self.mem.clone());
            self.set(BACKUP_READY, 1);
            return Ok(());
        }
        let Some(saved) = self.backup.clone() else { return Err(status::RESULT_FAIL) };
        let eeprom = usize::from(RAM_START);
        self.mem[usize::from(ID.address())..eeprom]
            .copy_from_slice(&saved[usize::from(ID.address())..eeprom]);
        self.power_on();
        Ok(())
    }

    /// Startup Configuration bit 1: the RAM items a backup keeps (gains, profile,
    /// indirect addresses) come back from it at power-on.
    fn restore_ram_backup(&mut self) {
        let Some(saved) = self.backup.as_ref() else { return };
        let mut ranges = vec![(76usize, 92usize), (108, 116)];
        ranges.extend(self.table.indirect_blocks().iter().map(|b| {
            let start = usize::from(b.address_start);
            (start, start + 2 * b.count)
        }));
        for (a, e) in ranges {
            self.mem[a..e].copy_from_slice(&saved[a..e]);
        }
    }

    fn is_moving(&self) -> bool {
        let threshold = f64::from(self.value(MOVING_THRESHOLD)) * RAD_S_PER_VELOCITY_LSB;
        self.velocity_rad_s.abs() > threshold || self.profile_ongoing()
    }

    fn profile_ongoing(&self) -> bool {
        self.torque_enabled()
            && self.is_position_mode()
            && (self.traj_vel_rad_s != 0.0 || (self.traj_pos_rad - self.goal_rad).abs() > 1e-12)
    }

    // ---- profile --------------------------------------------------------------------

    /// Takes Goal Position and the profile items into the trajectory generator.
    fn plan_profile(&mut self) {
        if !self.is_position_mode() {
            return;
        }
        let goal = f64::from(self.value(GOAL_POSITION) - self.homing_offset());
        self.goal_rad = goal * RAD_PER_PULSE;
        if !self.torque_enabled() {
            return;
        }
        let pv = f64::from(self.value(PROFILE_VELOCITY));
        let pa = f64::from(self.value(PROFILE_ACCELERATION));
        let velocity_limit = f64::from(self.value(VELOCITY_LIMIT)) * RAD_S_PER_VELOCITY_LSB;
        let distance = (self.goal_rad - self.traj_pos_rad).abs();
        let (vmax, acc) = if self.time_based_profile() {
            // Profile Velocity is the total time, Profile Acceleration the ramp time (ms).
            let total = pv / 1000.0;
            let ramp = (pa / 1000.0).min(total / 2.0);
            if total <= 0.0 {
                (0.0, 0.0)
            } else {
                let v = distance / (total - ramp).max(1e-6);
                (v, if ramp > 0.0 { v / ramp } else { 0.0 })
            }
        } else {
            (pv * RAD_S_PER_VELOCITY_LSB, pa * RAD_S2_PER_ACCELERATION_LSB)
        };
        let vmax = if vmax > 0.0 && velocity_limit > 0.0 { vmax.min(velocity_limit) } else { vmax };
        self.profile_vmax_rad_s = vmax;
        self.profile_acc_rad_s2 = acc;
        self.profile_kind = if vmax <= 0.0 {
            ProfileKind::None
        } else if acc <= 0.0 {
            ProfileKind::Rectangular
        } else if distance >= vmax * vmax / acc {
            ProfileKind::Trapezoidal
        } else {
            ProfileKind::Triangular
        };
    }

    fn step_profile(&mut self, dt: f64) {
        let d = self.goal_rad - self.traj_pos_rad;
        match self.profile_kind {
            ProfileKind::None => {
                self.traj_pos_rad = self.goal_rad;
                self.traj_vel_rad_s = 0.0;
            }
            ProfileKind::Rectangular => {
                let step = self.profile_vmax_rad_s * dt;
                if d.abs() <= step {
                    self.traj_pos_rad = self.goal_rad;
                    self.traj_vel_rad_s = 0.0;
                } else {
                    self.traj_vel_rad_s = d.signum() * self.profile_vmax_rad_s;
                    self.traj_pos_rad += self.traj_vel_rad_s * dt;
                }
            }
            ProfileKind::Triangular | ProfileKind::Trapezoidal => {
                let (a, v) = (self.profile_acc_rad_s2, self.traj_vel_rad_s);
                if d.abs() < 1e-9 && v.abs() <= a * dt {
                    self.traj_pos_rad = self.goal_rad;
                    self.traj_vel_rad_s = 0.0;
                    return;
                }
                // Fastest speed from which the goal can still be reached braking at `a`.
                let reachable = (2.0 * a * d.abs()).sqrt();
                let v_want = d.signum() * self.profile_vmax_rad_s.min(reachable);
                let v_new = v + (v_want - v).clamp(-a * dt, a * dt);
                let moved = 0.5 * (v + v_new) * dt;
                if (d - moved) * d <= 0.0 && v_new.abs() <= a * dt * 2.0 {
                    self.traj_pos_rad = self.goal_rad;
                    self.traj_vel_rad_s = 0.0;
                } else {
                    self.traj_pos_rad += moved;
                    self.traj_vel_rad_s = v_new;
                }
            }
        }
    }

    // ---- physics ----------------------------------------------------------------------

    /// Advances the servo by `dt` seconds under the external spool torque `load_nm`
    /// (physical frame, see [`crate::sim::plant`]).
    pub fn step(&mut self, dt: f64, load_nm: f64) {
        self.since_boot_s += dt;
        self.load_torque_nm = load_nm;
        let motor = self.model.motor();
        let kt = motor.torque_constant_nm_per_a();
        let ke = motor.back_emf_v_per_rad_s();
        let r = motor.resistance_ohm();
        let supply = self.physics.supply_voltage_v.max(0.0);
        let inertia = self.physics.mechanical_time_constant_s * kt * ke / r;

        self.check_supply();
        self.step_watchdog(dt);

        let vel_s = self.velocity_servo_rad_s();
        let mut saturated = false;
        if self.torque_enabled() {
            let pwm_cap = f64::from(self.value(PWM_LIMIT).min(self.value(GOAL_PWM).unsigned_abs())) / 885.0;
            let limit_a = self.current_limit_a();
            let u = match self.mode() {
                Some(OperatingMode::Pwm) => {
                    let u = f64::from(self.value(GOAL_PWM)) / 885.0;
                    let cap = f64::from(self.value(PWM_LIMIT)) / 885.0;
                    saturated = u.abs() >= cap;
                    u.clamp(-cap, cap)
                }
                m => {
                    let demand_a = match m {
                        Some(OperatingMode::Current) => {
                            f64::from(self.value(GOAL_CURRENT)) * self.model.current_a_per_lsb()
                        }
                        Some(OperatingMode::Velocity) => self.velocity_loop(dt, vel_s, inertia) / kt,
                        _ => self.position_loop(dt, vel_s, inertia) / kt,
                    };
                    let cap_a =
                        if matches!(m, Some(OperatingMode::Current | OperatingMode::CurrentBasedPosition)) {
                            (f64::from(self.value(GOAL_CURRENT).unsigned_abs())
                                * self.model.current_a_per_lsb())
                            .min(limit_a)
                        } else {
                            limit_a
                        };
                    let i = demand_a.clamp(-cap_a, cap_a);
                    if supply <= 0.0 {
                        0.0
                    } else {
                        let u = (r * i + ke * vel_s) / supply;
                        // Stalled "at the current limit": the limit itself, not a lower
                        // Goal Current, or the voltage run out.
                        saturated = u.abs() > pwm_cap || (limit_a > 0.0 && i.abs() >= limit_a * 0.95);
                        u.clamp(-pwm_cap, pwm_cap)
                    }
                }
            };
            self.pwm_fraction = u;
            self.current_a = (u * supply - ke * vel_s) / r;
            let limit = self.current_limit_a();
            if limit > 0.0 && self.current_a.abs() > limit && self.mode() != Some(OperatingMode::Pwm) {
                self.current_a = self.current_a.clamp(-limit, limit);
            }
        } else {
            self.pwm_fraction = 0.0;
            self.current_a = 0.0;
            self.traj_pos_rad = self.position_rad();
            self.traj_vel_rad_s = 0.0;
        }

        // Spool: J dω/dt = motor + load - friction.
        if self.spool_locked {
            self.velocity_rad_s = 0.0;
        } else if self.torque_enabled() {
            let torque = self.direction() * kt * self.current_a + load_nm
                - self.physics.friction_nm_s_per_rad * self.velocity_rad_s;
            self.velocity_rad_s += torque / inertia * dt;
            self.angle_rad += self.velocity_rad_s * dt;
        } else {
            self.back_drive(dt, load_nm, inertia);
        }

        // Overload: output saturated on a stalled spool for too long.
        if self.torque_enabled() && saturated && self.velocity_rad_s.abs() < STALL_SPEED_RAD_S {
            self.saturated_stall_s += dt;
            if self.saturated_stall_s >= self.physics.overload_time_s {
                self.latch_hardware_error(HardwareErrorStatus::OVERLOAD);
            }
        } else {
            self.saturated_stall_s = 0.0;
        }

        // First-order thermal model driven by current².
        let stall = motor.stall_current_a;
        let rise = self.physics.stall_temperature_rise_c
            * self.physics.heating_factor
            * (self.current_a / stall).powi(2);
        let target = self.physics.ambient_c + rise;
        self.temperature_c +=
            (target - self.temperature_c) * (dt / self.physics.thermal_time_constant_s).min(1.0);
        if self.temperature_c > f64::from(self.value(TEMPERATURE_LIMIT)) {
            self.latch_hardware_error(HardwareErrorStatus::OVERHEATING);
        }
    }

    /// The unpowered spool: the gear train holds it against up to the model's
    /// back-drive friction; past that it turns against the same friction plus the
    /// motor's speed-torque slope (implicit, so any step is stable), and friction only
    /// ever stops it, never turns it back.
    fn back_drive(&mut self, dt: f64, load_nm: f64, inertia: f64) {
        let motor = self.model.motor();
        let holds_nm = motor.backdrive_friction_nm();
        let omega = self.velocity_rad_s;
        if omega == 0.0 && load_nm.abs() <= holds_nm {
            return;
        }
        let way = if omega != 0.0 { omega.signum() } else { load_nm.signum() };
        let damping = motor.speed_torque_slope_nm_s_per_rad() + self.physics.friction_nm_s_per_rad;
        let next = (inertia * omega + (load_nm - way * holds_nm) * dt) / (inertia + damping * dt);
        self.velocity_rad_s = if next * way > 0.0 { next } else { 0.0 };
        self.angle_rad += self.velocity_rad_s * dt;
    }

    fn position_loop(&mut self, dt: f64, vel_s: f64, inertia: f64) -> f64 {
        if self.watchdog_tripped {
            self.traj_vel_rad_s = 0.0;
        } else {
            self.step_profile(dt);
        }
        let motor = self.model.motor();
        let gain = f64::from(self.value(POSITION_P_GAIN)) / self.default_gain(POSITION_P_GAIN);
        let kp = motor.stall_torque_nm / FULL_TORQUE_ERROR_RAD * gain;
        let kd = 2.0 * POSITION_DAMPING_RATIO * (kp * inertia).sqrt();
        kp * (self.traj_pos_rad - self.position_rad()) + kd * (self.traj_vel_rad_s - vel_s)
    }

    fn velocity_loop(&mut self, dt: f64, vel_s: f64, inertia: f64) -> f64 {
        let goal = if self.watchdog_tripped {
            0.0
        } else {
            f64::from(self.value(GOAL_VELOCITY)) * RAD_S_PER_VELOCITY_LSB
        };
        let acc = f64::from(self.value(PROFILE_ACCELERATION)) * RAD_S2_PER_ACCELERATION_LSB;
        self.velocity_target_rad_s = if acc > 0.0 {
            self.velocity_target_rad_s + (goal - self.velocity_target_rad_s).clamp(-acc * dt, acc * dt)
        } else {
            goal
        };
        let motor = self.model.motor();
        let p = f64::from(self.value(VELOCITY_P_GAIN)) / self.default_gain(VELOCITY_P_GAIN);
        let i = f64::from(self.value(VELOCITY_I_GAIN)) / self.default_gain(VELOCITY_I_GAIN);
        // Nominal velocity loop: critically damped on the reflected inertia at 20 ms.
        let kv = inertia / 0.02 * p;
        let ki = kv / 0.05 * i;
        let err = self.velocity_target_rad_s - vel_s;
        let max = motor.stall_torque_nm;
        self.velocity_integral_nm = (self.velocity_integral_nm + ki * err * dt).clamp(-max, max);
        kv * err + self.velocity_integral_nm
    }

    /// The shipped value of a gain item (never zero, it divides).
    fn default_gain(&self, reg: Reg<u16>) -> f64 {
        f64::from(reg.decode_in(self.table.defaults(), 0).unwrap_or(1).max(1))
    }

    fn check_supply(&mut self) {
        let decivolts = self.physics.supply_voltage_v * 10.0;
        let (lo, hi) = (f64::from(self.value(MIN_VOLTAGE_LIMIT)), f64::from(self.value(MAX_VOLTAGE_LIMIT)));
        if decivolts < lo || decivolts > hi {
            self.latch_hardware_error(HardwareErrorStatus::INPUT_VOLTAGE);
        }
    }

    fn step_watchdog(&mut self, dt: f64) {
        let wd = self.value(BUS_WATCHDOG);
        if self.watchdog_tripped || !self.torque_enabled() || wd <= 0 {
            return;
        }
        self.watchdog_idle_s += dt;
        if self.watchdog_idle_s > f64::from(wd) * 0.02 {
            self.watchdog_tripped = true;
            self.set(BUS_WATCHDOG, BUS_WATCHDOG_TRIPPED as i8);
            let pos = self.position_rad();
            self.goal_rad = pos;
            self.traj_pos_rad = pos;
            self.traj_vel_rad_s = 0.0;
            self.velocity_target_rad_s = 0.0;
        }
    }

    /// Writes the measured items into memory, as the firmware does each cycle.
    fn sync_present(&mut self) {
        let lsb_a = self.model.current_a_per_lsb();
        let homing = f64::from(self.homing_offset());
        let pos = (self.position_pulses() + homing).round();
        let vel = (self.velocity_servo_rad_s() / RAD_S_PER_VELOCITY_LSB).round();
        let clamp_i32 = |x: f64| x.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        self.set(PRESENT_PWM, (self.pwm_fraction * 885.0).round() as i16);
        self.set(PRESENT_CURRENT, (self.current_a / lsb_a).round().clamp(-32768.0, 32767.0) as i16);
        self.set(PRESENT_VELOCITY, clamp_i32(vel));
        self.set(PRESENT_POSITION, clamp_i32(pos));
        let traj_vel = if self.is_position_mode() { self.traj_vel_rad_s } else { self.velocity_target_rad_s };
        self.set(VELOCITY_TRAJECTORY, clamp_i32((traj_vel / RAD_S_PER_VELOCITY_LSB).round()));
        self.set(POSITION_TRAJECTORY, clamp_i32((self.traj_pos_rad / RAD_PER_PULSE + homing).round()));
        self.set(PRESENT_INPUT_VOLTAGE, (self.physics.supply_voltage_v * 10.0).round() as u16);
        self.set(PRESENT_TEMPERATURE, self.temperature_c.round().clamp(0.0, 255.0) as u8);
        let tick = ((self.since_boot_s * 1000.0) as u64 % 32768) as u16;
        self.set(REALTIME_TICK, tick);
        let moving = self.is_moving();
        self.set(MOVING, u8::from(moving));
        let ongoing = self.profile_ongoing();
        let in_position = self.is_position_mode()
            && !ongoing
            && (self.goal_rad - self.position_rad()).abs() / RAD_PER_PULSE <= IN_POSITION_PULSES;
        let status = u8::from(in_position) | (u8::from(ongoing) << 1) | self.profile_kind.bits();
        self.set(MOVING_STATUS, status);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo() -> VirtualServo {
        let mut s = VirtualServo::new(Model::Xc330T288, 1);
        s.configure("return_delay_time", 0).unwrap();
        s
    }

    /// Writes `reg` as a Write instruction would (with its checks).
    fn write_reg<V: RegValue>(s: &mut VirtualServo, reg: Reg<V>, value: V) {
        s.write(reg.address(), &value.to_bytes()[..usize::from(V::SIZE)], false).unwrap();
    }

    /// A servo in `mode`, torque on.
    fn torque_on_in(mode: OperatingMode) -> VirtualServo {
        let mut s = servo();
        write_reg(&mut s, OPERATING_MODE, mode.raw());
        write_reg(&mut s, TORQUE_ENABLE, 1);
        s
    }

    /// A move to `goal` on a profile of `velocity` and `acceleration` (raw units).
    fn move_on_profile(s: &mut VirtualServo, velocity: u32, acceleration: u32, goal: i32) {
        write_reg(s, PROFILE_VELOCITY, velocity);
        write_reg(s, PROFILE_ACCELERATION, acceleration);
        write_reg(s, GOAL_POSITION, goal);
    }

    fn run(s: &mut VirtualServo, seconds: f64, load: f64) {
        let dt = 0.0005;
        for _ in 0..(seconds / dt) as usize {
            s.step(dt, load);
        }
    }

    #[test]
    fn a_fresh_servo_reads_the_manufacturers_defaults() {
        let mut s = servo();
        assert_eq!(s.register_value("model_number"), Some(1220));
        assert_eq!(s.register_value("firmware_version"), Some(52));
        assert_eq!(s.register_value("goal_current"), Some(910), "goal current starts at the limit");
        assert_eq!(s.register_value("present_input_voltage"), Some(111));
        assert_eq!(s.register_value("present_temperature"), Some(25));
    }

    #[test]
    fn position_mode_reaches_the_goal_on_a_trapezoid() {
        let mut s = servo();
        write_reg(&mut s, TORQUE_ENABLE, 1);
        move_on_profile(&mut s, 100, 50, 3000);
        assert_eq!(s.register_value("moving_status").map(|v| v & 0x30), Some(0x30), "trapezoidal");
        run(&mut s, 0.2, 0.0);
        assert_eq!(s.register_value("moving"), Some(1));
        let v = s.register_value("present_velocity").unwrap();
        assert!(v > 50 && v <= 102, "cruising near 100 x 0.229 rpm, got {v}");
        run(&mut s, 3.0, 0.0);
        let p = s.register_value("present_position").unwrap();
        assert!((p - 3000).abs() <= 3, "{p}");
        assert_eq!(s.register_value("moving"), Some(0));
        assert_eq!(s.register_value("moving_status").map(|v| v & 1), Some(1), "in position");
    }

    #[test]
    fn present_current_follows_the_load() {
        let mut s = servo();
        write_reg(&mut s, TORQUE_ENABLE, 1);
        let load = -0.46; // half the stall torque
        run(&mut s, 1.0, load);
        let kt = Model::Xc330T288.motor().torque_constant_nm_per_a();
        let expect_ma = -load / kt * 1000.0;
        let got = s.register_value("present_current").unwrap() as f64;
        assert!((got - expect_ma).abs() < 5.0, "present current {got} mA, expected {expect_ma:.1}");
    }

    #[test]
    fn current_based_position_yields_at_goal_current() {
        let mut s = servo();
        let mut physics = *s.physics();
        physics.friction_nm_s_per_rad = 0.5;
        s.set_physics(physics);
        write_reg(&mut s, OPERATING_MODE, OperatingMode::CurrentBasedPosition.raw());
        write_reg(&mut s, GOAL_CURRENT, 200);
        write_reg(&mut s, TORQUE_ENABLE, 1);
        run(&mut s, 1.0, -0.5);
        let got = s.register_value("present_current").unwrap();
        assert!((got - 200).abs() <= 2, "capped at goal current, got {got}");
        assert!(s.spool_velocity_rad_s() < -0.1, "the load wins and back-drives the spool");
    }

    #[test]
    fn velocity_mode_holds_the_goal_velocity_under_load() {
        let mut s = torque_on_in(OperatingMode::Velocity);
        write_reg(&mut s, GOAL_VELOCITY, 150);
        run(&mut s, 1.0, -0.2);
        let v = s.register_value("present_velocity").unwrap();
        assert!((v - 150).abs() <= 2, "{v}");
    }

    #[test]
    fn pwm_mode_runs_at_a_fraction_of_no_load_speed() {
        let mut s = torque_on_in(OperatingMode::Pwm);
        write_reg(&mut s, GOAL_PWM, 442);
        run(&mut s, 0.5, 0.0);
        let half = Model::Xc330T288.motor().no_load_speed_rad_s() * 442.0 / 885.0;
        assert!((s.spool_velocity_rad_s() - half).abs() < 0.05 * half, "{}", s.spool_velocity_rad_s());
        assert_eq!(s.register_value("present_pwm"), Some(442));
    }

    #[test]
    fn a_time_based_profile_arrives_on_time() {
        let mut s = servo();
        write_reg(&mut s, DRIVE_MODE, 0x04);
        write_reg(&mut s, TORQUE_ENABLE, 1);
        move_on_profile(&mut s, 1000, 250, 2048); // 1 s in all, 0.25 s ramps
        run(&mut s, 0.5, 0.0);
        let mid = s.register_value("position_trajectory").unwrap();
        assert!((mid - 1024).abs() <= 10, "half way at half time: {mid}");
        run(&mut s, 0.55, 0.0);
        assert_eq!(s.register_value("position_trajectory"), Some(2048));
        assert_eq!(s.register_value("moving_status").map(|m| m & 0x02), Some(0), "profile done");
    }

    #[test]
    fn reverse_drive_mode_mirrors_the_position() {
        let mut s = servo();
        s.set_physics(ServoPhysics { initial_angle_rad: 1.0, ..*s.physics() });
        let forward = s.register_value("present_position").unwrap();
        write_reg(&mut s, DRIVE_MODE, 0x01);
        write_reg(&mut s, OPERATING_MODE, OperatingMode::ExtendedPosition.raw());
        let reverse = s.register_value("present_position").unwrap();
        assert_eq!(forward, (1.0 / RAD_PER_PULSE).round() as i64);
        assert_eq!(reverse, -forward, "extended mode keeps the sign: no reset within a turn");
    }

    #[test]
    fn goal_pwm_and_velocity_limit_cap_a_position_move() {
        let mut s = torque_on_in(OperatingMode::ExtendedPosition);
        write_reg(&mut s, GOAL_PWM, 221); // a quarter
        write_reg(&mut s, GOAL_POSITION, 40_000);
        run(&mut s, 0.5, 0.0);
        let quarter = Model::Xc330T288.motor().no_load_speed_rad_s() * 221.0 / 885.0;
        assert!((s.spool_velocity_rad_s() - quarter).abs() < 0.05 * quarter, "{}", s.spool_velocity_rad_s());
        // With a profile, Velocity Limit caps Profile Velocity.
        let mut s = servo();
        write_reg(&mut s, OPERATING_MODE, OperatingMode::ExtendedPosition.raw());
        write_reg(&mut s, VELOCITY_LIMIT, 100);
        write_reg(&mut s, TORQUE_ENABLE, 1);
        write_reg(&mut s, PROFILE_VELOCITY, 300);
        write_reg(&mut s, GOAL_POSITION, 40_000);
        run(&mut s, 0.5, 0.0);
        let v = s.register_value("present_velocity").unwrap();
        assert!((v - 100).abs() <= 2, "{v}");
    }
}
