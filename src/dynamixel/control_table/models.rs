//! What differs between the three models: their defaults, ranges and units where the
//! shared X-series layout leaves room, and the motor figures the simulator needs.
//! Figures are the manufacturer's (e-manual control tables and spec sheets).

/// Per-model columns of the X-series control table: `(default, min, max)` triples.
#[derive(Clone, Copy, Debug)]
pub(super) struct Columns {
    pub model_number: i64,
    pub baud_rate_max: i64,
    pub protocol_type: (i64, i64, i64),
    pub temperature_limit: i64,
    pub max_voltage_limit: (i64, i64, i64),
    pub min_voltage_limit: (i64, i64, i64),
    pub current_limit_max: i64,
    pub velocity_limit: (i64, i64, i64),
    /// PWM Slope (62): absent on XM430; default and V/s per LSB.
    pub pwm_slope: Option<(i64, f64)>,
    pub shutdown: i64,
    pub velocity_i_gain: i64,
    pub velocity_p_gain: i64,
    pub position_p_gain: i64,
    /// Amperes per LSB of Goal/Present Current and Current Limit.
    pub current_a_per_lsb: f64,
    /// Indirect address blocks: (first item number, address of the first address
    /// item, count, address of the first data item).
    pub indirect: &'static [(usize, u16, usize, u16)],
    /// Highest address an indirect address item may point at.
    pub indirect_target_max: i64,
}

/// The motor behind the output shaft, as the spec sheet gives it at the recommended
/// supply voltage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorSpec {
    /// Gear ratio (motor turns per output turn).
    pub gear_ratio: f64,
    /// Output stall torque at `nominal_voltage_v` (N·m).
    pub stall_torque_nm: f64,
    /// Stall current at `nominal_voltage_v` (A).
    pub stall_current_a: f64,
    /// Output no-load speed at `nominal_voltage_v` (rpm).
    pub no_load_speed_rpm: f64,
    /// Recommended supply voltage (V).
    pub nominal_voltage_v: f64,
    /// Highest operating temperature (°C).
    pub max_operating_temperature_c: f64,
    /// Mass (g).
    pub mass_g: f64,
}

impl MotorSpec {
    /// Output-shaft torque per ampere: stall torque over stall current. It folds the
    /// motor's torque constant, the gear ratio and the gearbox efficiency together.
    pub fn torque_constant_nm_per_a(&self) -> f64 {
        self.stall_torque_nm / self.stall_current_a
    }

    /// The motor's own torque constant (N·m/A at the rotor), from the output figure
    /// and the gear ratio.
    pub fn rotor_torque_constant_nm_per_a(&self) -> f64 {
        self.torque_constant_nm_per_a() / self.gear_ratio
    }

    /// Back-EMF per output rad/s: supply voltage over no-load speed.
    pub fn back_emf_v_per_rad_s(&self) -> f64 {
        self.nominal_voltage_v / self.no_load_speed_rad_s()
    }

    /// Winding resistance seen from the supply: voltage over stall current (Ω).
    pub fn resistance_ohm(&self) -> f64 {
        self.nominal_voltage_v / self.stall_current_a
    }

    /// No-load speed in rad/s.
    pub fn no_load_speed_rad_s(&self) -> f64 {
        self.no_load_speed_rpm * std::f64::consts::TAU / 60.0
    }

    /// The motor's speed-torque slope at the output: stall torque over no-load speed
    /// (N·m per rad/s; the same as torque constant x back-EMF / resistance).
    pub fn speed_torque_slope_nm_s_per_rad(&self) -> f64 {
        self.stall_torque_nm / self.no_load_speed_rad_s()
    }

    /// Torque at the output (N·m) that an unpowered servo's gear train holds without
    /// turning: back-driving it takes more, and once turning the train resists with this
    /// much plus [`Self::speed_torque_slope_nm_s_per_rad`] per rad/s.
    ///
    /// No spec sheet gives it; it is read from the spec's own figures. In a lossless motor
    /// and gear train the output torque per ampere equals the back-EMF per output rad/s
    /// (both are N x the rotor's constant, in SI units). The spec's stall torque per
    /// stall current is some 70 % of its supply over no-load speed (XC330-T288: 1.15
    /// N·m/A against 1.63 V·s/rad); the difference at stall,
    /// `stall torque x (back-EMF constant / torque constant - 1)`, is what the 288:1
    /// spur train and the motor's own friction take: 0.39 N·m for the XC330-T288, 0.16
    /// N·m for the XL330-M288 (plastic gears, smaller motor), 1.6 N·m for the
    /// XM430-W350. Taking all of it as load-independent friction reads the loss at its
    /// highest: a real train's mesh friction grows with the torque it carries, so it
    /// holds a little less when lightly loaded. The order is what matters here: tenths
    /// of a N·m for the 330s, while the joints' passive stiffness pulls a tendon a few
    /// N, a few hundredths of a N·m on a 7-8 mm spool.
    pub fn backdrive_friction_nm(&self) -> f64 {
        self.stall_torque_nm * (self.back_emf_v_per_rad_s() / self.torque_constant_nm_per_a() - 1.0)
    }
}

pub(super) const XM430_W350: Columns = Columns {
    model_number: 1020,
    baud_rate_max: 7,
    protocol_type: (2, 1, 2),
    temperature_limit: 80,
    max_voltage_limit: (160, 95, 160),
    min_voltage_limit: (95, 95, 160),
    current_limit_max: 1193,
    velocity_limit: (200, 0, 1023),
    pwm_slope: None,
    shutdown: 0x34,
    velocity_i_gain: 1920,
    velocity_p_gain: 100,
    position_p_gain: 800,
    current_a_per_lsb: 2.69e-3,
    indirect: &[(1, 168, 28, 224), (29, 578, 28, 634)],
    indirect_target_max: 661,
};

pub(super) const XL330_M288: Columns = Columns {
    model_number: 1200,
    baud_rate_max: 6,
    protocol_type: (2, 2, 22),
    temperature_limit: 70,
    max_voltage_limit: (70, 31, 70),
    min_voltage_limit: (35, 31, 70),
    current_limit_max: 1750,
    velocity_limit: (445, 0, 2047),
    pwm_slope: Some((140, 1.977)),
    shutdown: 0x35,
    velocity_i_gain: 1600,
    velocity_p_gain: 180,
    position_p_gain: 400,
    current_a_per_lsb: 1e-3,
    indirect: &[(1, 168, 20, 208)],
    indirect_target_max: 227,
};

/// The XC330-T288 shares the X330 layout of the XL330-M288 (baud rates, protocol
/// types, temperature limit, current unit, indirect blocks); the rest is its own.
pub(super) const XC330_T288: Columns = Columns {
    model_number: 1220,
    max_voltage_limit: (140, 55, 140),
    min_voltage_limit: (55, 55, 140),
    current_limit_max: 910,
    velocity_limit: (320, 0, 2047),
    pwm_slope: Some((255, 3.955)),
    shutdown: 0x34,
    velocity_i_gain: 1200,
    velocity_p_gain: 40,
    position_p_gain: 900,
    ..XL330_M288
};

pub(super) const XM430_W350_MOTOR: MotorSpec = MotorSpec {
    gear_ratio: 353.5,
    stall_torque_nm: 4.1,
    stall_current_a: 2.3,
    no_load_speed_rpm: 46.0,
    nominal_voltage_v: 12.0,
    max_operating_temperature_c: 80.0,
    mass_g: 82.0,
};

pub(super) const XL330_M288_MOTOR: MotorSpec = MotorSpec {
    gear_ratio: 288.4,
    stall_torque_nm: 0.52,
    stall_current_a: 1.47,
    no_load_speed_rpm: 103.0,
    nominal_voltage_v: 5.0,
    max_operating_temperature_c: 60.0,
    mass_g: 18.0,
};

pub(super) const XC330_T288_MOTOR: MotorSpec = MotorSpec {
    gear_ratio: 288.35,
    stall_torque_nm: 0.92,
    stall_current_a: 0.80,
    no_load_speed_rpm: 65.0,
    nominal_voltage_v: 11.1,
    max_operating_temperature_c: 60.0,
    mass_g: 23.0,
};
