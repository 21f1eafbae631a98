//! The tendon-driven hand behind the virtual servos: a [`Plant`] built from a hand
//! description and hidden "true" parameters of every spool and tendon (radius, zero
//! offset, tendon stiffness, slack) that the controller does not know and has to
//! calibrate.
//!
//! Each physics step, each spool's angle gives its tendon's available string,
//! `L = l_ref + slack - r * dir * (angle - zero_angle)`, with `l_ref` the tendon's path
//! length at the reference pose (the hand's rest pose unless the scenario names one).
//! The finger then takes the pose of the spring equilibrium of the solver
//! ([`crate::solve::solve_lengths`], tendons as one-sided springs, joint limits as hard
//! stops), with the joints' passive damping as one implicit-Euler step per physics step:
//! minimising `E(q) + c/(2 dt) |q - q_prev|^2` is the spring solve with stiffness
//! `K + c/dt` about a rest moved towards the previous pose, so the finger lags towards
//! equilibrium with time constant `c / K_effective`, unconditionally stable, warm-started
//! from the previous pose (a few Newton iterations a step). A taut tendon pulls
//! `k * (stretch + tau * stretch rate)` (never less than zero: its internal damping lets
//! a spool driven into a finger at its hard stops come to rest), and each spool carries
//! `-dir * tension * r` (N·m): a tendon that pulls resists winding, and never pushes.
//! A slack tendon pulls nothing, so its spool feels no torque at all; a spool whose servo
//! is unpowered is held by its gear train ([`super::servo`]), so the finger stays where
//! its tendons left it.
//!
//! A scenario's `mismatch` ([`super::mismatch`]) builds the plant on a perturbed copy of the
//! hand (moment arms, stops, joint stiffness) and adds what no hand file describes: sheath
//! friction, with each side of the sheath a spring of twice the tendon's stiffness and the
//! string sliding in it only beyond the capstan band (the finger solved on the string past
//! the sheath, the spool pulled by its side), and creep, which lets out string by the slack
//! gained. Without a mismatch none of this runs and the plant steps as it always did.
//!
//! Ticks in the truth are raw spool ticks: the physical angle over one encoder pulse, as
//! Present Position reads with Drive Mode's reverse bit clear, no Homing Offset and the
//! turn count never cleared.

use std::path::{Path, PathBuf};

use super::faults::SplitMix64;
use super::mismatch::{Mismatch, MismatchSpec};
use super::plant::{Plant, SpoolState};
use super::scenario::{Scenario, ServoSpec};
use super::{SimBus, SimError};
use crate::dynamixel::control_table::RAD_PER_PULSE;
use crate::hand::{Hand, Winding};
use crate::solve::{self, Equilibrium, SimultaneousOptions};

/// Default passive time constant of the joints with every tendon slack (s).
pub const DEFAULT_JOINT_TIME_CONSTANT_S: f64 = 0.05;
/// Default tendon damping over tendon stiffness (s): enough internal loss that a spool
/// driven into a finger at its hard stops comes to rest instead of bouncing for ever.
pub const DEFAULT_TENDON_DAMPING_S: f64 = 0.02;
/// Least joint damping (N·mm·s/rad), so that a joint without stiffness still lags.
const MIN_DAMPING_NMM_S_PER_RAD: f64 = 1e-3;
/// Largest zero offset a servo can reach in extended position mode (ticks).
const MAX_ZERO_OFFSET_TICKS: u64 = 1_048_575;
/// Available string of a snapped tendon or one whose spool is missing: never taut.
const NEVER_TAUT_MM: f64 = 1e9;

/// The plant section of a scenario: the hand behind the spools and its hidden truth.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// Path of the hand description (RON), relative to the scenario file (to the working
    /// directory for a scenario parsed from a string). None: no tendon plant.
    #[serde(default)]
    pub hand: Option<String>,
    /// Named pose of the hand at which zero offsets are defined; default: its rest pose.
    #[serde(default)]
    pub reference_pose: Option<String>,
    /// Seed from which the truth of tendons not listed in `spools` is drawn (radius
    /// within ±4 % of the hand file's, stiffness within ±20 %, zero offset 800..3200
    /// ticks in the winding direction, slack 0..2 mm). Without it every tendon must be
    /// listed.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Passive time constant of each joint with its tendons slack (s): damping is this
    /// times the joint's stiffness. Default [`DEFAULT_JOINT_TIME_CONSTANT_S`].
    #[serde(default)]
    pub joint_time_constant_s: Option<f64>,
    /// Scales every joint's passive stiffness from the hand file (default 1).
    #[serde(default)]
    pub joint_stiffness_scale: Option<f64>,
    /// Tendon damping over tendon stiffness (s): a taut tendon pulls
    /// `k * (stretch + this * stretch rate)`. Default [`DEFAULT_TENDON_DAMPING_S`].
    #[serde(default)]
    pub tendon_damping_s: Option<f64>,
    /// The hidden truth per spool, by servo ID.
    #[serde(default)]
    pub spools: Vec<TrueSpool>,
    /// Tendons of the hand attached to no spool on this bus (a rig with fewer servos
    /// fitted): they hang slack. Every other tendon's servo must be on the bus.
    #[serde(default)]
    pub unattached: Vec<String>,
    /// Every spool powers on this much string (mm) short of taut at the reference pose, as
    /// a rig is left once its tendons are threaded and wound up by hand (a servo's own
    /// `initial_angle_deg` wins). Default: each spool at its `initial_angle_deg`, else 0.
    #[serde(default)]
    pub power_on_short_of_taut_mm: Option<f64>,
    /// Model error hidden from the controller: the plant runs on a perturbed copy of the
    /// hand ([`super::mismatch`]). None: the hand file as it is.
    #[serde(default)]
    pub mismatch: Option<MismatchSpec>,
}

/// The hidden truth about one spool and its tendon, as a scenario writes it.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct TrueSpool {
    /// Servo driving this spool.
    pub id: u8,
    /// Name of the tendon in the hand file; default: the tendon the hand puts on `id`.
    #[serde(default)]
    pub tendon: Option<String>,
    /// The spool's true effective radius (mm of tendon per radian).
    pub radius_mm: f64,
    /// Raw spool ticks at which the string, less its slack, matches the tendon's path
    /// at the reference pose (just taut there when `slack_mm` is 0; see
    /// [`TrueTendon::taut_ticks`]).
    pub zero_offset_ticks: i64,
    /// Tendon stiffness (N/mm); default: the hand file's.
    #[serde(default)]
    pub tendon_stiffness_n_per_mm: Option<f64>,
    /// String (mm) to take up beyond the zero offset before the tendon pulls.
    #[serde(default)]
    pub slack_mm: f64,
    /// +1 if positive rotation winds the tendon, -1 if it unwinds it; default: the hand
    /// file's winding.
    #[serde(default)]
    pub direction: Option<i8>,
}

impl PlantSpec {
    /// Checks what can be checked without the hand; `known` says whether a servo ID is
    /// on the bus.
    pub fn validate(&self, origin: &str, known: impl Fn(u8) -> bool) -> Result<(), SimError> {
        let bad = |message: String| SimError::Invalid { path: origin.to_string(), message };
        if let Some(mm) = self.power_on_short_of_taut_mm {
            if !mm.is_finite() {
                return Err(bad(format!("power_on_short_of_taut_mm {mm} must be a number of mm")));
            }
        }
        for t in &self.spools {
            if !known(t.id) {
                return Err(bad(format!("true spool for servo {}, which the scenario does not have", t.id)));
            }
            if !(t.radius_mm.is_finite() && t.radius_mm > 0.0) {
                return Err(bad(format!("true spool {}: radius_mm {} must be > 0", t.id, t.radius_mm)));
            }
            if let Some(k) = t.tendon_stiffness_n_per_mm {
                if !(k.is_finite() && k > 0.0) {
                    return Err(bad(format!(
                        "true spool {}: tendon_stiffness_n_per_mm {k} must be > 0",
                        t.id
                    )));
                }
            }
            if !(t.slack_mm.is_finite() && t.slack_mm >= 0.0) {
                return Err(bad(format!("true spool {}: slack_mm {} must be >= 0", t.id, t.slack_mm)));
            }
            if let Some(d) = t.direction {
                if d != 1 && d != -1 {
                    return Err(bad(format!("true spool {}: direction {d} must be 1 or -1", t.id)));
                }
            }
            if t.zero_offset_ticks.unsigned_abs() > MAX_ZERO_OFFSET_TICKS {
                return Err(bad(format!(
                    "true spool {}: zero_offset_ticks {} is outside the multi-turn range ±{MAX_ZERO_OFFSET_TICKS}",
                    t.id, t.zero_offset_ticks
                )));
            }
        }
        for (i, a) in self.spools.iter().enumerate() {
            if self.spools[..i].iter().any(|b| b.id == a.id) {
                return Err(bad(format!("true spool {} is listed twice", a.id)));
            }
        }
        if let Some(tc) = self.joint_time_constant_s {
            if !(tc.is_finite() && tc >= 0.0) {
                return Err(bad(format!("joint_time_constant_s {tc} must be >= 0")));
            }
        }
        if let Some(s) = self.joint_stiffness_scale {
            if !(s.is_finite() && s > 0.0) {
                return Err(bad(format!("joint_stiffness_scale {s} must be > 0")));
            }
        }
        if let Some(tc) = self.tendon_damping_s {
            if !(tc.is_finite() && tc >= 0.0) {
                return Err(bad(format!("tendon_damping_s {tc} must be >= 0")));
            }
        }
        Ok(())
    }

    /// The truth of every tendon of `hand`, in hand order: the listed spools, the rest
    /// drawn from the seed. `servo_ids` are the servos on the bus.
    pub fn resolve_truth(
        &self,
        hand: &Hand,
        servo_ids: &[u8],
        origin: &str,
    ) -> Result<Vec<TrueTendon>, SimError> {
        let bad = |message: String| SimError::Invalid { path: origin.to_string(), message };
        let reference = self.reference_pose(hand, origin)?;
        let mut lengths = vec![0.0; hand.tendon_count()];
        solve::tendon_lengths(hand, &reference, &mut lengths)
            .map_err(|e| bad(format!("reference pose: {e}")))?;
        let mut attached = vec![true; hand.tendon_count()];
        for name in &self.unattached {
            let i = hand.tendon_index(name).ok_or_else(|| {
                bad(format!(
                    "unattached tendon `{name}`: hand `{}` has no such tendon (tendons: {})",
                    hand.name,
                    tendon_names(hand)
                ))
            })?;
            attached[i] = false;
        }
        let mut listed: Vec<Option<&TrueSpool>> = vec![None; hand.tendon_count()];
        for spec in &self.spools {
            let index = match &spec.tendon {
                Some(name) => {
                    let i = hand.tendon_index(name).ok_or_else(|| {
                        bad(format!(
                            "true spool {}: hand `{}` has no tendon `{name}` (tendons: {})",
                            spec.id,
                            hand.name,
                            tendon_names(hand)
                        ))
                    })?;
                    let on = hand.tendons[i].spool.servo_id;
                    if on != spec.id {
                        return Err(bad(format!(
                            "true spool {}: tendon `{name}` is on servo {on} in hand `{}`",
                            spec.id, hand.name
                        )));
                    }
                    i
                }
                None => hand.tendons.iter().position(|t| t.spool.servo_id == spec.id).ok_or_else(|| {
                    bad(format!(
                        "true spool {}: hand `{}` has no tendon on servo {}",
                        spec.id, hand.name, spec.id
                    ))
                })?,
            };
            if listed[index].replace(spec).is_some() {
                return Err(bad(format!("tendon `{}` has two true spools", hand.tendons[index].name)));
            }
            if !attached[index] {
                return Err(bad(format!(
                    "true spool {}: tendon `{}` is listed as unattached",
                    spec.id, hand.tendons[index].name
                )));
            }
        }
        let mut truth = Vec::with_capacity(hand.tendon_count());
        for (i, tendon) in hand.tendons.iter().enumerate() {
            let id = tendon.spool.servo_id;
            if !attached[i] {
                let mut t = match self.seed {
                    Some(seed) => TrueTendon::drawn(hand, i, seed, lengths[i]),
                    None => TrueTendon::nominal(hand, i, lengths[i]),
                };
                t.attached = false;
                truth.push(t);
                continue;
            }
            if !servo_ids.contains(&id) {
                return Err(bad(format!(
                    "tendon `{}` is wound on servo {id}, which the scenario does not have \
                     (list it under plant.unattached if the rig has no spool for it)",
                    tendon.name
                )));
            }
            let t = match (listed[i], self.seed) {
                (Some(spec), _) => TrueTendon {
                    name: tendon.name.clone(),
                    servo_id: id,
                    radius_mm: spec.radius_mm,
                    zero_offset_ticks: spec.zero_offset_ticks,
                    winding: match spec.direction {
                        Some(1) => Winding::Positive,
                        Some(_) => Winding::Negative,
                        None => tendon.spool.winding,
                    },
                    stiffness_n_per_mm: spec.tendon_stiffness_n_per_mm.unwrap_or(tendon.stiffness_n_per_mm),
                    slack_mm: spec.slack_mm,
                    length_at_zero_mm: lengths[i],
                    attached: true,
                },
                (None, Some(seed)) => TrueTendon::drawn(hand, i, seed, lengths[i]),
                (None, None) => {
                    return Err(bad(format!(
                        "tendon `{}` (servo {id}) has no true parameters: list it under plant.spools or give plant.seed",
                        tendon.name
                    )))
                }
            };
            truth.push(t);
        }
        Ok(truth)
    }

    fn reference_pose(&self, hand: &Hand, origin: &str) -> Result<Vec<f64>, SimError> {
        match &self.reference_pose {
            None => Ok(hand.rest_pose()),
            Some(name) => hand.pose(name).map(<[f64]>::to_vec).ok_or_else(|| SimError::Invalid {
                path: origin.to_string(),
                message: format!(
                    "reference_pose `{name}`: hand `{}` has no such pose (poses: {})",
                    hand.name,
                    hand.poses.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", ")
                ),
            }),
        }
    }

    fn passive(&self) -> Passive {
        Passive {
            joint_time_constant_s: self.joint_time_constant_s.unwrap_or(DEFAULT_JOINT_TIME_CONSTANT_S),
            joint_stiffness_scale: self.joint_stiffness_scale.unwrap_or(1.0),
            tendon_damping_s: self.tendon_damping_s.unwrap_or(DEFAULT_TENDON_DAMPING_S),
        }
    }
}

fn tendon_names(hand: &Hand) -> String {
    hand.tendons.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")
}

/// The hidden truth about one tendon and its spool, resolved against the hand.
#[derive(Clone, Debug, PartialEq)]
pub struct TrueTendon {
    /// Tendon name in the hand file.
    pub name: String,
    /// Servo driving the spool.
    pub servo_id: u8,
    /// Effective spool radius (mm of tendon per radian).
    pub radius_mm: f64,
    /// Raw spool ticks where the string, less its slack, matches the reference pose.
    pub zero_offset_ticks: i64,
    /// Which spool rotation winds the tendon on (physical frame).
    pub winding: Winding,
    /// The tendon's true elastic stiffness, in N/mm.
    pub stiffness_n_per_mm: f64,
    /// String to take up past the zero offset before the tendon pulls (mm).
    pub slack_mm: f64,
    /// The tendon's path length at the reference pose (mm).
    pub length_at_zero_mm: f64,
    /// Wound on its spool; `false`: attached to nothing, it hangs slack.
    pub attached: bool,
}

impl TrueTendon {
    /// Truth drawn from `seed` for tendon `index` of `hand` (deterministic, independent
    /// of the other tendons).
    pub fn drawn(hand: &Hand, index: usize, seed: u64, length_at_zero_mm: f64) -> TrueTendon {
        let tendon = &hand.tendons[index];
        let mut rng = SplitMix64::new(seed ^ (index as u64 + 1).wrapping_mul(0xA076_1D64_78BD_642F));
        let radius_mm = tendon.spool.radius_mm * (1.0 + 0.08 * (rng.next_f64() - 0.5));
        let offset = 800.0 + 2400.0 * rng.next_f64();
        let stiffness_n_per_mm = tendon.stiffness_n_per_mm * (0.8 + 0.4 * rng.next_f64());
        let slack_mm = 2.0 * rng.next_f64();
        TrueTendon {
            name: tendon.name.clone(),
            servo_id: tendon.spool.servo_id,
            radius_mm,
            zero_offset_ticks: (tendon.spool.winding.sign() * offset).round() as i64,
            winding: tendon.spool.winding,
            stiffness_n_per_mm,
            slack_mm,
            length_at_zero_mm,
            attached: true,
        }
    }

    /// The hand file's nominal values for tendon `index`, zero offset 0 and no slack.
    pub fn nominal(hand: &Hand, index: usize, length_at_zero_mm: f64) -> TrueTendon {
        let tendon = &hand.tendons[index];
        TrueTendon {
            name: tendon.name.clone(),
            servo_id: tendon.spool.servo_id,
            radius_mm: tendon.spool.radius_mm,
            zero_offset_ticks: 0,
            winding: tendon.spool.winding,
            stiffness_n_per_mm: tendon.stiffness_n_per_mm,
            slack_mm: 0.0,
            length_at_zero_mm,
            attached: true,
        }
    }

    /// +1 when positive rotation winds the tendon on.
    pub fn direction(&self) -> f64 {
        self.winding.sign()
    }

    /// Spool angle of the zero offset (rad, physical).
    pub fn zero_angle_rad(&self) -> f64 {
        self.zero_offset_ticks as f64 * RAD_PER_PULSE
    }

    /// String available to the finger with the spool at `angle_rad` (physical).
    pub fn available_length_mm(&self, angle_rad: f64) -> f64 {
        self.length_at_zero_mm + self.slack_mm
            - self.radius_mm * self.direction() * (angle_rad - self.zero_angle_rad())
    }

    /// [`Self::available_length_mm`] at raw spool ticks.
    pub fn available_length_at_ticks_mm(&self, ticks: f64) -> f64 {
        self.available_length_mm(ticks * RAD_PER_PULSE)
    }

    /// Raw ticks (fractional) where the tendon is just taut at the reference pose, its
    /// slack taken up: the zero offset a calibration should find.
    pub fn taut_ticks(&self) -> f64 {
        self.zero_offset_ticks as f64 + self.direction() * self.slack_mm / (self.radius_mm * RAD_PER_PULSE)
    }

    /// Physical spool angle (rad) that leaves `short_mm` of string short of taut at the
    /// reference pose.
    pub fn angle_short_of_taut_rad(&self, short_mm: f64) -> f64 {
        (self.taut_ticks() - self.direction() * short_mm / (self.radius_mm * RAD_PER_PULSE)) * RAD_PER_PULSE
    }
}

/// One tendon's present state in the plant ([`TendonPlant::tendon_states`]).
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct TendonState {
    /// The tendon.
    pub tendon: String,
    /// Tension the spool feels (N), damping included.
    pub spool_tension_n: f64,
    /// Tension at the finger, past the sheath (N).
    pub finger_tension_n: f64,
    /// Slack gained by creep and since calibration (mm).
    pub extra_slack_mm: f64,
    /// Stiffness now, relaxed by creep (N/mm).
    pub stiffness_n_per_mm: f64,
    /// Time under tension so far (s).
    pub under_tension_s: f64,
}

/// Passive joint parameters of the plant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Passive {
    /// Joint damping over joint stiffness (s).
    pub joint_time_constant_s: f64,
    /// Multiplies the hand file's joint stiffness.
    pub joint_stiffness_scale: f64,
    /// Tendon damping over tendon stiffness (s).
    pub tendon_damping_s: f64,
}

impl Default for Passive {
    fn default() -> Self {
        Passive {
            joint_time_constant_s: DEFAULT_JOINT_TIME_CONSTANT_S,
            joint_stiffness_scale: 1.0,
            tendon_damping_s: DEFAULT_TENDON_DAMPING_S,
        }
    }
}

/// The tendon-driven hand: true parameters, present pose and tensions.
#[derive(Clone, Debug)]
pub struct TendonPlant {
    /// The hand with the true joint and tendon stiffness (no tension limit: the plant
    /// holds whatever the spools pull).
    truth_hand: Hand,
    /// The same, with each step's damping folded into joint stiffness and rest.
    work: Hand,
    tendons: Vec<TrueTendon>,
    snapped: Vec<bool>,
    damping_nmm_s_per_rad: Vec<f64>,
    tendon_damping_s: f64,
    /// Pose, path lengths and the elastic part of the tensions.
    state: Equilibrium,
    /// Tension with the tendon's damping (what the spool feels), N.
    tension_n: Vec<f64>,
    stretch_mm: Vec<f64>,
    available_mm: Vec<f64>,
    previous_joints_rad: Vec<f64>,
    /// Index into the step's spools of each tendon's servo (a cache, checked by ID).
    slot: Vec<Option<usize>>,
    options: SimultaneousOptions,
    steps: u64,
    unconverged_steps: u64,
    /// The model error the plant was built with, if any.
    mismatch: Option<Mismatch>,
    /// e^(μθ) of each tendon's sheath; None: no sheath friction.
    sheath_e: Vec<Option<f64>>,
    /// String available on the finger side of each tendon's sheath (mm): what the finger's
    /// solve gets (the spool's available string for a tendon without sheath friction).
    finger_side_mm: Vec<f64>,
    /// Each tendon's time under tension (s), which its creep follows.
    under_tension_s: Vec<f64>,
    /// Each tendon's stiffness now (N/mm), relaxed by creep.
    stiffness_now: Vec<f64>,
}

/// Puts the hand of `scenario` at its reference pose with every tendon just taut (each
/// servo's initial angle) and returns the spool maps a perfect calibration would find there,
/// by tendon (`None` for a tendon the plant does not drive): what a front end on the
/// simulator (`tendon demo`, `tendon console --sim`) uses instead of a calibration run.
/// Uncalibrated, the hand file's nominal radii are a few per cent off, and on tendons this
/// stiff that is newtons of pretension error. The tendons' stiffness and slack stay hidden.
pub fn taut_with_true_spools(
    scenario: &mut Scenario,
    hand: &Hand,
) -> Result<Vec<Option<crate::spool::MeasuredSpool>>, SimError> {
    let plant = TendonPlant::for_scenario_with_hand(scenario, hand)?;
    let mut measured = vec![None; hand.tendon_count()];
    for t in plant.tendons() {
        if let Some(spec) = scenario.servos.iter_mut().find(|s| s.id == t.servo_id) {
            spec.initial_angle_deg = Some((t.taut_ticks() * RAD_PER_PULSE).to_degrees());
        }
        if let Some(i) = hand.tendon_index(&t.name) {
            measured[i] = Some(crate::spool::MeasuredSpool {
                zero_offset_ticks: t.taut_ticks().round() as i32,
                radius_mm: t.radius_mm,
                direction: if t.direction() > 0.0 { Winding::Positive } else { Winding::Negative },
            });
        }
    }
    Ok(measured)
}

impl TendonPlant {
    /// A plant for `hand` with one truth per tendon, in hand order.
    pub fn new(hand: &Hand, tendons: Vec<TrueTendon>, passive: Passive) -> Result<TendonPlant, SimError> {
        let bad = |message: String| SimError::Invalid { path: hand.name.clone(), message };
        if tendons.len() != hand.tendon_count() {
            return Err(bad(format!(
                "{} true tendons for a hand with {} tendons",
                tendons.len(),
                hand.tendon_count()
            )));
        }
        for (t, truth) in hand.tendons.iter().zip(&tendons) {
            if t.name != truth.name {
                return Err(bad(format!("true tendon `{}` in the place of `{}`", truth.name, t.name)));
            }
            if !(truth.radius_mm > 0.0 && truth.stiffness_n_per_mm > 0.0 && truth.slack_mm >= 0.0) {
                return Err(bad(format!(
                    "true tendon `{}`: radius and stiffness must be > 0, slack >= 0",
                    truth.name
                )));
            }
        }
        if !(passive.joint_time_constant_s >= 0.0
            && passive.joint_stiffness_scale > 0.0
            && passive.tendon_damping_s >= 0.0)
        {
            return Err(bad(format!("passive parameters {passive:?} must be >= 0 and > 0")));
        }
        let mut truth_hand = hand.clone();
        for (t, truth) in truth_hand.tendons.iter_mut().zip(&tendons) {
            t.stiffness_n_per_mm = truth.stiffness_n_per_mm;
            t.max_tension_n = f64::INFINITY;
        }
        let tendon_stiffness: Vec<f64> = tendons.iter().map(|t| t.stiffness_n_per_mm).collect();
        let mut damping = vec![0.0; hand.joint_count()];
        for chain in &mut truth_hand.chains {
            let m = &mut chain.model;
            for j in 0..m.joint_count {
                m.joints[j].stiffness_nmm_per_rad *= passive.joint_stiffness_scale;
                damping[chain.first_joint + j] = (passive.joint_time_constant_s
                    * m.joints[j].stiffness_nmm_per_rad)
                    .max(MIN_DAMPING_NMM_S_PER_RAD);
            }
            for (local, &t) in chain.tendon_ids.iter().enumerate() {
                m.tendon_stiffness_n_per_mm[local] = tendon_stiffness[t];
            }
        }
        let nt = hand.tendon_count();
        let state = Equilibrium::new(&truth_hand);
        let mut plant = TendonPlant {
            work: truth_hand.clone(),
            truth_hand,
            tendons,
            snapped: vec![false; nt],
            damping_nmm_s_per_rad: damping,
            tendon_damping_s: passive.tendon_damping_s,
            state,
            tension_n: vec![0.0; nt],
            stretch_mm: vec![0.0; nt],
            available_mm: vec![NEVER_TAUT_MM; nt],
            previous_joints_rad: vec![0.0; hand.joint_count()],
            slot: vec![None; nt],
            options: SimultaneousOptions {
                max_iterations: 50,
                step_tolerance_rad: 1e-10,
                ..Default::default()
            },
            steps: 0,
            unconverged_steps: 0,
            mismatch: None,
            sheath_e: vec![None; nt],
            finger_side_mm: vec![NEVER_TAUT_MM; nt],
            under_tension_s: vec![0.0; nt],
            stiffness_now: tendon_stiffness.clone(),
        };
        // Start at rest with every tendon slack; the first step finds the real state.
        solve::tendon_lengths(&plant.truth_hand, &plant.state.joints_rad, &mut plant.state.path_lengths_mm)
            .map_err(|e| bad(e.to_string()))?;
        Ok(plant)
    }

    /// The plant a scenario describes, if it names a hand; the hand file is read from the
    /// path in the scenario.
    pub fn for_scenario(scenario: &Scenario) -> Result<Option<TendonPlant>, SimError> {
        let Some(spec) = &scenario.plant else { return Ok(None) };
        let Some(path) = &spec.hand else { return Ok(None) };
        let hand = Hand::load(path).map_err(|e| SimError::Invalid {
            path: scenario.name.clone(),
            message: format!("hand {path}: {e}"),
        })?;
        Self::for_scenario_with_hand(scenario, &hand).map(Some)
    }

    /// The plant of a scenario's truth on `hand` (whatever hand file the scenario names).
    pub fn for_scenario_with_hand(scenario: &Scenario, hand: &Hand) -> Result<TendonPlant, SimError> {
        let spec = scenario.plant.clone().unwrap_or_default();
        let ids: Vec<u8> = scenario.servos.iter().map(|s| s.id).collect();
        spec.validate(&scenario.name, |id| ids.contains(&id))?;
        let Some(mismatch) = &spec.mismatch else {
            let truth = spec.resolve_truth(hand, &ids, &scenario.name)?;
            return TendonPlant::new(hand, truth, spec.passive());
        };
        let mismatch = mismatch.resolve(hand, &scenario.name)?;
        // The reference lengths, and so the zero offsets, are the perturbed hand's: the
        // string matches the rig's path there, not the hand file's.
        let plant_hand = mismatch.apply(hand, &scenario.name)?;
        let truth = spec.resolve_truth(&plant_hand, &ids, &scenario.name)?;
        let mut plant = TendonPlant::new(&plant_hand, truth, spec.passive())?;
        plant.install(mismatch);
        Ok(plant)
    }

    /// The hand the plant runs on: the hand file, perturbed by the scenario's mismatch, with
    /// the true stiffnesses (joint and tendon), for solving as the plant does.
    pub fn true_hand(&self) -> &Hand {
        &self.truth_hand
    }

    /// The model error hidden from the controller, if the scenario has one.
    pub fn mismatch(&self) -> Option<&Mismatch> {
        self.mismatch.as_ref()
    }

    /// Takes on the friction and creep of `mismatch` (its geometry is in the hand already).
    fn install(&mut self, mismatch: Mismatch) {
        for (i, m) in mismatch.tendons.iter().enumerate().take(self.tendons.len()) {
            if m.mu_theta > 0.0 {
                self.sheath_e[i] = Some(m.mu_theta.exp());
                self.set_solver_stiffness(i);
            }
        }
        self.mismatch = Some(mismatch);
    }

    /// Puts tendon `i`'s present stiffness into the hands the finger is solved on: the finger
    /// side of a sheath, halfway along the tendon's compliance, is twice as stiff.
    fn set_solver_stiffness(&mut self, i: usize) {
        let k = self.stiffness_now[i] * if self.sheath_e[i].is_some() { 2.0 } else { 1.0 };
        let (chain, local) = (self.truth_hand.tendons[i].chain, self.truth_hand.tendons[i].local);
        for hand in [&mut self.truth_hand, &mut self.work] {
            hand.tendons[i].stiffness_n_per_mm = k;
            hand.chains[chain].model.tendon_stiffness_n_per_mm[local] = k;
        }
    }

    /// Tension of every tendon at the finger, past its sheath (N; the elastic part): the
    /// spool's tension times e^(∓μθ) while the tendon slides in its sheath, the spool's
    /// elastic tension without sheath friction.
    pub fn finger_tensions_n(&self) -> &[f64] {
        &self.state.tensions_n
    }

    /// Slack every tendon has gained by creep, and since calibration (mm).
    pub fn extra_slack_mm(&self) -> Vec<f64> {
        (0..self.tendons.len()).map(|i| self.creep_slack_mm(i)).collect()
    }

    /// Every tendon's time under tension (s): the clock its creep runs on.
    pub fn under_tension_s(&self) -> &[f64] {
        &self.under_tension_s
    }

    /// Every tendon's stiffness now (N/mm, the whole tendon's): relaxed by creep.
    pub fn stiffness_now_n_per_mm(&self) -> &[f64] {
        &self.stiffness_now
    }

    /// Every tendon's state as the plant holds it, hand order: for checking a controller
    /// from outside (`tendon sim --truth`).
    pub fn tendon_states(&self) -> Vec<TendonState> {
        let slack = self.extra_slack_mm();
        self.tendons
            .iter()
            .enumerate()
            .map(|(i, t)| TendonState {
                tendon: t.name.clone(),
                spool_tension_n: self.tension_n[i],
                finger_tension_n: self.state.tensions_n[i],
                extra_slack_mm: slack[i],
                stiffness_n_per_mm: self.stiffness_now[i],
                under_tension_s: self.under_tension_s[i],
            })
            .collect()
    }

    fn creep_slack_mm(&self, i: usize) -> f64 {
        match self.mismatch.as_ref().and_then(|m| m.tendons.get(i)).filter(|m| m.creeps()) {
            Some(m) => m.extra_slack_mm(self.under_tension_s[i]),
            None => 0.0,
        }
    }

    /// Every tendon's truth, in hand order.
    pub fn tendons(&self) -> &[TrueTendon] {
        &self.tendons
    }

    /// The truth of the tendon named `name`.
    pub fn tendon(&self, name: &str) -> Option<&TrueTendon> {
        self.tendons.iter().find(|t| t.name == name)
    }

    /// The tendon wound on servo `id`.
    pub fn tendon_on(&self, id: u8) -> Option<&TrueTendon> {
        self.tendons.iter().find(|t| t.servo_id == id && t.attached)
    }

    /// Present joint angles (global joint vector, rad).
    pub fn joint_angles_rad(&self) -> &[f64] {
        &self.state.joints_rad
    }

    /// Present tension of every tendon (N), hand order: what the spool feels, the
    /// tendon's damping included (the elastic part alone in steady state).
    pub fn tensions_n(&self) -> &[f64] {
        &self.tension_n
    }

    /// Present tension of the tendon named `name` (N), as in [`TendonPlant::tensions_n`].
    pub fn tension_n(&self, name: &str) -> Option<f64> {
        self.truth_hand.tendon_index(name).map(|i| self.tension_n[i])
    }

    /// The elastic part of every tendon's tension (N): stiffness x stretch, at the finger
    /// (the same as [`TendonPlant::finger_tensions_n`]).
    pub fn elastic_tensions_n(&self) -> &[f64] {
        &self.state.tensions_n
    }

    /// Available string of every tendon at the last step, from its spool (mm; huge when
    /// snapped), any slack gained by creep included.
    pub fn available_lengths_mm(&self) -> &[f64] {
        &self.available_mm
    }

    /// Path length of every tendon at the present pose (mm).
    pub fn path_lengths_mm(&self) -> &[f64] {
        &self.state.path_lengths_mm
    }

    /// Whether the tendon named `name` has snapped.
    pub fn is_snapped(&self, name: &str) -> bool {
        self.truth_hand.tendon_index(name).is_some_and(|i| self.snapped[i])
    }

    /// Damping of every joint (N·mm·s/rad).
    pub fn joint_damping_nmm_s_per_rad(&self) -> &[f64] {
        &self.damping_nmm_s_per_rad
    }

    /// Steps taken, and how many of them ended before the solver converged.
    pub fn step_counts(&self) -> (u64, u64) {
        (self.steps, self.unconverged_steps)
    }

    /// Advances by `dt_s` with each tendon's spool at the angle `spool_angle_rad` gives
    /// it (`None`: no spool, the tendon hangs slack); tensions and pose follow.
    pub fn step_angles(&mut self, dt_s: f64, spool_angle_rad: impl Fn(usize, &TrueTendon) -> Option<f64>) {
        for (i, t) in self.tendons.iter().enumerate() {
            self.available_mm[i] = match spool_angle_rad(i, t) {
                Some(angle) if t.attached && !self.snapped[i] => t.available_length_mm(angle),
                _ => NEVER_TAUT_MM,
            };
        }
        if self.mismatch.is_none() {
            self.finger_side_mm.copy_from_slice(&self.available_mm);
            self.relax(dt_s);
            return;
        }
        for i in 0..self.tendons.len() {
            let Some(m) = self.mismatch.as_ref().and_then(|m| m.tendons.get(i)).filter(|m| m.creeps()) else {
                continue;
            };
            if self.available_mm[i] < NEVER_TAUT_MM {
                self.available_mm[i] += m.extra_slack_mm(self.under_tension_s[i]);
            }
            if m.stiffness_loss > 0.0 {
                self.stiffness_now[i] =
                    self.tendons[i].stiffness_n_per_mm * m.stiffness_left(self.under_tension_s[i]);
                self.set_solver_stiffness(i);
            }
        }
        for i in 0..self.tendons.len() {
            self.finger_side_mm[i] = match self.sheath_e[i] {
                Some(e) => self.slide_sheath(i, e),
                None => self.available_mm[i],
            };
        }
        self.relax(dt_s);
        for i in 0..self.tendons.len() {
            if self.tension_n[i] > 0.0 {
                self.under_tension_s[i] += dt_s.max(0.0);
            }
        }
    }

    /// Where tendon `i`'s string stands in its sheath this step (the string on the finger side,
    /// mm), for a sheath of e^(μθ) = `e`. Each side is a spring of twice the tendon's
    /// stiffness: finger side `T_f = 2k (path - x)`, spool side `T_s = 2k (x - available)`.
    /// The string sticks while `T_s / e <= T_f <= T_s e`; outside the band it slides (the
    /// finger held as it is this step) until the band's edge: `T_f = T_s e^(-μθ)` pulled in,
    /// `T_f = T_s e^(+μθ)` paid out.
    fn slide_sheath(&self, i: usize, e: f64) -> f64 {
        let available = self.available_mm[i];
        let mut x = self.finger_side_mm[i];
        if available >= NEVER_TAUT_MM || x >= NEVER_TAUT_MM {
            // Hanging free, or just caught: the string starts unstrained.
            return available;
        }
        let path = self.state.path_lengths_mm[i];
        let finger = (path - x).max(0.0);
        let spool = (x - available).max(0.0);
        let ratio = if finger < spool / e {
            Some(1.0 / e)
        } else if finger > spool * e {
            Some(e)
        } else {
            None
        };
        if let Some(c) = ratio {
            // (path - x) = c (x - available), both sides taut; or both slack, x where it was.
            x = if path > available { (path + c * available) / (1.0 + c) } else { x.clamp(path, available) };
        }
        x
    }

    /// One implicit step of the damped joints towards the spring equilibrium.
    fn relax(&mut self, dt_s: f64) {
        let dt = dt_s.max(1e-9);
        for (ci, chain) in self.truth_hand.chains.iter().enumerate() {
            let m = &chain.model;
            let w = &mut self.work.chains[ci].model;
            for j in 0..m.joint_count {
                let g = chain.first_joint + j;
                let k = m.joints[j].stiffness_nmm_per_rad;
                let c = self.damping_nmm_s_per_rad[g] / dt;
                w.joints[j].stiffness_nmm_per_rad = k + c;
                w.joints[j].rest_rad = (k * m.joints[j].rest_rad + c * self.state.joints_rad[g]) / (k + c);
            }
        }
        self.previous_joints_rad.copy_from_slice(&self.state.joints_rad);
        // The pose and tensions are filled even when the solve stops short; a solve that
        // ends short only delays the equilibrium by a step.
        let result = solve::solve_lengths(&self.work, &self.finger_side_mm, &self.options, &mut self.state);
        self.steps += 1;
        if result.is_err() {
            self.unconverged_steps += 1;
        }
        if self.state.joints_rad.iter().any(|q| !q.is_finite()) {
            self.state.joints_rad.copy_from_slice(&self.previous_joints_rad);
        }
        for i in 0..self.tendons.len() {
            let (elastic, k, stretch) = if self.sheath_e[i].is_some() {
                // The spool feels its side of the sheath.
                let k = 2.0 * self.stiffness_now[i];
                let stretch = (self.finger_side_mm[i] - self.available_mm[i]).max(0.0);
                (k * stretch, k, stretch)
            } else {
                let elastic = self.state.tensions_n[i];
                let k = self.stiffness_now[i];
                (elastic, k, if elastic.is_finite() { elastic / k } else { 0.0 })
            };
            let rate = (stretch - self.stretch_mm[i]) / dt;
            self.stretch_mm[i] = stretch;
            // A tendon only pulls: its damping may slacken it, never make it push.
            self.tension_n[i] = if self.snapped[i] || stretch <= 0.0 {
                0.0
            } else {
                (elastic + k * self.tendon_damping_s * rate).max(0.0)
            };
        }
    }
}

impl Plant for TendonPlant {
    fn step(&mut self, dt_s: f64, spools: &[SpoolState], torques_nm: &mut [f64]) {
        for (i, t) in self.tendons.iter().enumerate() {
            let cached = self.slot[i].filter(|&k| spools.get(k).is_some_and(|s| s.id == t.servo_id));
            self.slot[i] =
                cached.or_else(|| spools.iter().position(|s| s.id == t.servo_id)).filter(|_| t.attached);
        }
        let slot = std::mem::take(&mut self.slot);
        self.step_angles(dt_s, |i, _| slot[i].map(|k| spools[k].angle_rad));
        self.slot = slot;
        torques_nm.fill(0.0);
        for (i, t) in self.tendons.iter().enumerate() {
            if let Some(k) = self.slot[i] {
                if let Some(torque) = torques_nm.get_mut(k) {
                    // N·mm -> N·m; winding against a pulling tendon is resisted.
                    *torque -= t.direction() * self.tension_n[i] * t.radius_mm * 1e-3;
                }
            }
        }
    }

    fn snap_tendon(&mut self, id: u8) -> bool {
        let mut found = false;
        for (i, t) in self.tendons.iter().enumerate() {
            if t.servo_id == id && t.attached {
                self.snapped[i] = true;
                self.tension_n[i] = 0.0;
                self.state.tensions_n[i] = 0.0;
                found = true;
            }
        }
        found
    }

    fn as_any(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }

    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        Some(self)
    }
}

impl SimBus {
    /// The tendon plant behind the spools, if the bus has one (its hidden truth).
    pub fn tendon_plant(&self) -> Option<&TendonPlant> {
        self.plant().as_any().and_then(|a| a.downcast_ref())
    }

    /// The tendon plant behind the spools, mutable (to change its hidden truth).
    pub fn tendon_plant_mut(&mut self) -> Option<&mut TendonPlant> {
        self.plant_mut().as_any_mut().and_then(|a| a.downcast_mut())
    }
}

impl Scenario {
    /// The scenario with the plant's truth drawn from `seed` for every tendon (the listed
    /// spools dropped): one hand, many hidden truths, for calibration tests.
    pub fn with_plant_seed(&self, seed: u64) -> Scenario {
        let mut s = self.clone();
        if let Some(p) = s.plant.as_mut() {
            p.seed = Some(seed);
            p.spools.clear();
        }
        s
    }

    /// The scenario with the plant's mismatch drawn from `seed` (its listed values kept,
    /// amplitude as it was; a scenario without one gets one): one hand file, many hidden
    /// model errors.
    pub fn with_mismatch_seed(&self, seed: u64) -> Scenario {
        let mut s = self.clone();
        if let Some(p) = s.plant.as_mut() {
            p.mismatch.get_or_insert_with(MismatchSpec::default).seed = Some(seed);
        }
        s
    }

    /// Where `servo`'s spool is at power-on (rad, physical): its own `initial_angle_deg`,
    /// else short of taut as the plant says, else nowhere in particular (None).
    pub(crate) fn power_on_angle_rad(&self, servo: &ServoSpec, plant: Option<&TendonPlant>) -> Option<f64> {
        if let Some(deg) = servo.initial_angle_deg {
            return Some(deg.to_radians());
        }
        let short_mm = self.plant.as_ref()?.power_on_short_of_taut_mm?;
        let tendon = plant?.tendons().iter().find(|t| t.servo_id == servo.id && t.attached)?;
        Some(tendon.angle_short_of_taut_rad(short_mm))
    }

    /// The bus, with the tendon plant built on `hand` rather than on the file the
    /// scenario names (for a scenario compiled into the binary).
    pub fn build_bus_with_hand(&self, hand: &Hand) -> Result<SimBus, SimError> {
        let plant = TendonPlant::for_scenario_with_hand(self, hand)?;
        let mut without = self.clone();
        for spec in &mut without.servos {
            spec.initial_angle_deg = self.power_on_angle_rad(spec, Some(&plant)).map(f64::to_degrees);
        }
        if let Some(p) = without.plant.as_mut() {
            p.hand = None;
        }
        let mut bus = without.build_bus()?;
        bus.set_plant(Box::new(plant));
        Ok(bus)
    }

    /// Makes a relative hand path relative to `dir` (the scenario file's folder).
    pub(crate) fn resolve_hand_path(&mut self, dir: &Path) {
        if let Some(hand) = self.plant.as_mut().and_then(|p| p.hand.as_mut()) {
            let path = PathBuf::from(&*hand);
            if path.is_relative() {
                *hand = dir.join(path).display().to_string();
            }
        }
    }
}

#[cfg(test)]
mod tests;
