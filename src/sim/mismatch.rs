//! Model error the plant hides from the controller (a scenario's `plant.mismatch`): the
//! tendon plant then runs on its own perturbed copy of the hand file, so that a closed loop
//! on the simulator can catch a hand file that does not fit the rig.
//!
//! What is perturbed, each value listed in the scenario or drawn from `mismatch.seed` within
//! the bounds below (times `amplitude`, default 1; a listed value wins over the drawn one):
//!
//! - **Moment arms**, per tendon and per joint it crosses, by a factor within
//!   ±[`ARM_FACTOR_BOUND`]. Pulleys: the joint's `radius_mm` is scaled (exact). Paths: the
//!   two points of the straight stretch that crosses the joint are moved about the joint
//!   centre (at q = 0, in the segment frames), their offsets from it scaled by the factor:
//!   the scaling commutes with the joint's rotation, so the stretch is the factor times as
//!   long at every angle, and so is its moment arm (exact).
//!   Where two square axes share a centre (an MCP: abduction, then flexion), the offset along
//!   the first axis takes the second's factor, the offset along the second the first's, and
//!   the offset along the bone the factor of the joint with the wider range: exact over the
//!   flexion range at zero abduction; abducted, the two factors mix, and the arms stay within
//!   5 % of theirs (measured on the test finger, five seeds). Drawn, the factor of the
//!   narrower joint at such a centre is within ±[`SHARED_CENTRE_ARM_SPREAD`] of the wider
//!   one's. The drawn factors of one tendon are drawn anew until they spread by at least
//!   [`MIN_DRAWN_ARM_SPREAD`]: one factor over every joint of a tendon is, to its spool, the
//!   same as a spool radius error, which calibration fits and no check can notice. A
//!   stretch that crosses the joints of two bones in one straight line (a thumb tendon from
//!   the base past the CMC and the MCP), or shares a point with another crossing stretch,
//!   cannot be scaled apart: its joints are drawn at factor 1 and refuse any other listed.
//! - **Joint stops**: each joint's min and max shifted independently within
//!   ±[`STOP_SHIFT_BOUND_DEG`]. The abduction range that narrows with flexion narrows from
//!   the shifted stops, and its `k` is shifted within ±[`NARROWING_K_BOUND`] (kept in [0, 1]).
//! - **Joint stiffness** per joint, scaled within ±[`JOINT_STIFFNESS_BOUND`] (on top of the
//!   scenario's global `joint_stiffness_scale`).
//! - **Sheath friction** per tendon (capstan): the tendon runs through a sheath of friction
//!   coefficient μ wrapped through θ, halfway along its compliance (each side twice the
//!   tendon's stiffness). While the spool pulls it in, the finger-side tension is the
//!   spool-side one times e^(−μθ); while it pays out (the finger pulls string through),
//!   times e^(+μθ); between the two the string sticks in the sheath and the tensions keep
//!   any ratio in the band: hysteresis. Drawn: μ in [`FRICTION_MU`] (times `amplitude`),
//!   θ in [`FRICTION_WRAP_DEG`].
//! - **Creep and relaxation** per tendon: extra slack `gained_mm + creep_mm·(1 − e^(−t/τ))`
//!   and stiffness `k·(1 − stiffness_loss·(1 − e^(−t/τ)))`, t the tendon's time under
//!   tension in this plant (summed while it pulls; a slack tendon does not creep), τ in
//!   minutes. `gained_mm` is slack gained since the rig was calibrated, there from power-on,
//!   so that a test of it needs no hour: the spools power on where they would without it,
//!   and the perfect calibration of the front ends on the simulator
//!   ([`super::tendon_plant::taut_with_true_spools`]) leaves it out, as does one made on the
//!   same scenario without the creep; a calibration run on the rig finds it. Drawn: `creep_mm` in
//!   [`CREEP_MM`] (times `amplitude`), τ in [`CREEP_TAU_MIN`], `stiffness_loss` up to
//!   [`CREEP_STIFFNESS_LOSS`] (times `amplitude`), `gained_mm` 0.
//!
//! The resolved values ([`Mismatch`]) are the truth tests outside the controller judge by
//! (`tendon sim --truth`).

// Parallel fixed-size arrays are indexed together; index loops read clearer than zips.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;

use super::faults::SplitMix64;
use super::SimError;
use crate::hand::{ChainModel, Hand, Routing, MAX_SEGMENTS};

/// Largest drawn deviation of a moment arm from the hand file's (fraction).
pub const ARM_FACTOR_BOUND: f64 = 0.10;
/// Least spread (max - min) of the drawn factors of a tendon crossing several joints.
pub const MIN_DRAWN_ARM_SPREAD: f64 = 0.04;
/// Largest drawn difference between the factors of two joints sharing a centre (an MCP's
/// abduction and flexion): the map that scales them apart is exact only at zero abduction.
pub const SHARED_CENTRE_ARM_SPREAD: f64 = 0.05;
/// Largest drawn shift of a joint stop (degrees).
pub const STOP_SHIFT_BOUND_DEG: f64 = 4.0;
/// Largest drawn change of the narrowing abduction range's `k`.
pub const NARROWING_K_BOUND: f64 = 0.10;
/// Largest drawn deviation of a joint's stiffness (fraction).
pub const JOINT_STIFFNESS_BOUND: f64 = 0.20;

/// Range of the drawn sheath friction coefficient.
pub const FRICTION_MU: (f64, f64) = (0.05, 0.12);
/// Range of the drawn sheath wrap angle (degrees).
pub const FRICTION_WRAP_DEG: (f64, f64) = (60.0, 120.0);
/// Range of the drawn creep over a long time under tension (mm).
pub const CREEP_MM: (f64, f64) = (0.5, 2.0);
/// Range of the drawn creep time constant (minutes).
pub const CREEP_TAU_MIN: (f64, f64) = (10.0, 30.0);
/// Largest drawn loss of tendon stiffness to relaxation (fraction).
pub const CREEP_STIFFNESS_LOSS: f64 = 0.10;

/// Listed values beyond these are refused: a hand file this far off is not a mismatch.
const LISTED_ARM_FACTOR: (f64, f64) = (0.5, 1.5);
const LISTED_STOP_SHIFT_DEG: f64 = 15.0;
const LISTED_STIFFNESS_SCALE: (f64, f64) = (0.25, 4.0);
/// Least range a joint keeps once its stops are shifted (degrees).
const MIN_RANGE_DEG: f64 = 1.0;
const LISTED_MU_THETA: f64 = 2.0;
const LISTED_SLACK_MM: f64 = 20.0;
const LISTED_STIFFNESS_LOSS: f64 = 0.9;

/// The `plant.mismatch` section of a scenario.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct MismatchSpec {
    /// Seed of every value not listed; without it an unlisted value is the hand file's.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Scales every drawn deviation (0 to 1; default 1: the documented bounds).
    #[serde(default)]
    pub amplitude: Option<f64>,
    /// Moment-arm factors by tendon and joint.
    #[serde(default)]
    pub moment_arms: Vec<ArmSpec>,
    /// Stop shifts by joint.
    #[serde(default)]
    pub stops: Vec<StopSpec>,
    /// The narrowing abduction range's `k`, by finger.
    #[serde(default)]
    pub narrowing: Vec<NarrowingSpec>,
    /// Stiffness factors by joint.
    #[serde(default)]
    pub joint_stiffness: Vec<JointStiffnessSpec>,
    /// Sheath friction by tendon.
    #[serde(default)]
    pub friction: Vec<FrictionSpec>,
    /// Creep and relaxation by tendon.
    #[serde(default)]
    pub creep: Vec<CreepSpec>,
}

/// Listed sheath friction of one tendon.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionSpec {
    /// The tendon.
    pub tendon: String,
    /// Friction coefficient of the sheath.
    pub mu: f64,
    /// Angle the sheath wraps the tendon through (degrees).
    pub wrap_deg: f64,
}

/// Listed creep and relaxation of one tendon (a field not given is 0).
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct CreepSpec {
    /// The tendon.
    pub tendon: String,
    /// Slack gained since calibration, there from power-on (mm).
    #[serde(default)]
    pub gained_mm: f64,
    /// Slack the tendon gains over a long time under tension (mm).
    #[serde(default)]
    pub creep_mm: f64,
    /// Time constant of creep and relaxation (minutes); needed with either.
    #[serde(default)]
    pub tau_min: Option<f64>,
    /// Fraction of its stiffness the tendon loses over a long time under tension.
    #[serde(default)]
    pub stiffness_loss: f64,
}

/// A listed moment-arm factor.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    /// The tendon.
    pub tendon: String,
    /// A joint it crosses (`chain.joint`).
    pub joint: String,
    /// The plant's moment arm over the hand file's.
    pub factor: f64,
}

/// Listed stop shifts of one joint (degrees, + towards larger angles); a shift not given is
/// drawn (or 0 without a seed).
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct StopSpec {
    /// The joint (`chain.joint`).
    pub joint: String,
    /// Shift of the lower stop (degrees).
    #[serde(default)]
    pub min_shift_deg: Option<f64>,
    /// Shift of the upper stop (degrees).
    #[serde(default)]
    pub max_shift_deg: Option<f64>,
}

/// The listed `k` of a finger's narrowing abduction range.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct NarrowingSpec {
    /// The finger (chain name).
    pub chain: String,
    /// How much of the abduction range is lost at full flexion (0 to 1).
    pub k: f64,
}

/// A listed joint stiffness factor.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct JointStiffnessSpec {
    /// The joint (`chain.joint`).
    pub joint: String,
    /// The plant's joint stiffness over the hand file's.
    pub scale: f64,
}

/// The model error a plant runs with, resolved against its hand: what `tendon sim --truth`
/// writes and what tests judge the controller by.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct Mismatch {
    /// The seed the unlisted values were drawn from.
    pub seed: Option<u64>,
    /// Per tendon, hand order.
    pub tendons: Vec<TendonMismatch>,
    /// Per joint, hand order.
    pub joints: Vec<JointMismatch>,
    /// Per finger with a narrowing abduction range.
    pub narrowing: Vec<NarrowingMismatch>,
}

/// One tendon's hidden error.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct TendonMismatch {
    /// The tendon.
    pub tendon: String,
    /// Moment-arm factor at each joint it crosses, proximal first.
    pub arm_factors: Vec<ArmFactor>,
    /// Sheath friction coefficient (0: no sheath friction).
    pub mu: f64,
    /// Sheath wrap angle (degrees).
    pub wrap_deg: f64,
    /// μθ: the finger-side tension is e^(∓μθ) times the spool-side one while sliding.
    pub mu_theta: f64,
    /// Slack gained since calibration, there from power-on (mm).
    pub gained_mm: f64,
    /// Slack gained over a long time under tension (mm).
    pub creep_mm: f64,
    /// Time constant of creep and relaxation (minutes; 0 with neither).
    pub tau_min: f64,
    /// Fraction of stiffness lost over a long time under tension.
    pub stiffness_loss: f64,
}

impl TendonMismatch {
    /// Whether the tendon creeps, relaxes or has gained slack.
    pub fn creeps(&self) -> bool {
        self.gained_mm != 0.0 || self.creep_mm != 0.0 || self.stiffness_loss != 0.0
    }

    /// How far creep and relaxation have gone after `under_tension_s` of pull (0 to 1).
    pub fn creep_progress(&self, under_tension_s: f64) -> f64 {
        if self.tau_min > 0.0 {
            1.0 - (-under_tension_s / (60.0 * self.tau_min)).exp()
        } else {
            0.0
        }
    }

    /// Slack gained (mm) after `under_tension_s` of pull: `gained + creep·(1 − e^(−t/τ))`.
    pub fn extra_slack_mm(&self, under_tension_s: f64) -> f64 {
        self.gained_mm + self.creep_mm * self.creep_progress(under_tension_s)
    }

    /// Stiffness left (fraction of the tendon's own) after `under_tension_s` of pull.
    pub fn stiffness_left(&self, under_tension_s: f64) -> f64 {
        1.0 - self.stiffness_loss * self.creep_progress(under_tension_s)
    }
}

/// The plant's moment arm of a tendon at a joint over the hand file's.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct ArmFactor {
    /// The joint (`chain.joint`).
    pub joint: String,
    /// The factor.
    pub factor: f64,
}

/// One joint's hidden error.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct JointMismatch {
    /// The joint (`chain.joint`).
    pub joint: String,
    /// The plant's lower stop (degrees; before any narrowing).
    pub min_deg: f64,
    /// The plant's upper stop (degrees; before any narrowing).
    pub max_deg: f64,
    /// The hand file's lower stop (degrees).
    pub nominal_min_deg: f64,
    /// The hand file's upper stop (degrees).
    pub nominal_max_deg: f64,
    /// The plant's joint stiffness over the hand file's (the scenario's global scale apart).
    pub stiffness_scale: f64,
}

/// One finger's narrowing abduction range.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct NarrowingMismatch {
    /// The finger.
    pub chain: String,
    /// The plant's `k`.
    pub k: f64,
    /// The hand file's `k`.
    pub nominal_k: f64,
}

/// Independent dice for item `index` of one kind: a value drawn for one tendon or joint
/// does not depend on what else the hand has.
fn dice(seed: u64, kind: u64, index: usize) -> SplitMix64 {
    SplitMix64::new(
        seed.wrapping_add(kind.wrapping_mul(0x9E37_79B9_7F4A_7C15))
            ^ (index as u64 + 1).wrapping_mul(0xE703_7ED1_A0B4_28DB),
    )
}

/// For each of `crossed` (global joints), the index in `crossed` of the joint of widest range
/// on the same bone (itself if it is that one).
fn site_leads(hand: &Hand, crossed: &[usize]) -> Vec<usize> {
    let bone = |g: usize| {
        let info = &hand.joints[g];
        (info.chain, hand.chains[info.chain].model.joints[info.local].segment)
    };
    let range = |g: usize| {
        let j = hand.joint(&hand.joints[g]);
        j.max_rad - j.min_rad
    };
    crossed
        .iter()
        .map(|&g| {
            (0..crossed.len())
                .filter(|&k| bone(crossed[k]) == bone(g))
                .fold(None, |best: Option<usize>, k| match best {
                    Some(b) if range(crossed[b]) >= range(crossed[k]) => Some(b),
                    _ => Some(k),
                })
                .unwrap_or(0)
        })
        .collect()
}

/// Uniform in [-1, 1).
fn symmetric(rng: &mut SplitMix64) -> f64 {
    2.0 * rng.next_f64() - 1.0
}

const KIND_TENDON: u64 = 1;
const KIND_JOINT: u64 = 2;
const KIND_CHAIN: u64 = 3;
const KIND_TENDON_SHEATH: u64 = 4;

impl MismatchSpec {
    /// The mismatch on `hand`: the listed values, the rest drawn from the seed (or the hand
    /// file's without one). Every name and value is checked; `origin` names the scenario.
    pub fn resolve(&self, hand: &Hand, origin: &str) -> Result<Mismatch, SimError> {
        let bad = |message: String| SimError::Invalid { path: origin.to_string(), message };
        let amplitude = self.amplitude.unwrap_or(1.0);
        if !(0.0..=1.0).contains(&amplitude) {
            return Err(bad(format!("mismatch amplitude {amplitude} must be in [0, 1]")));
        }
        let joint_named = |name: &str| {
            hand.joint_index(name).ok_or_else(|| {
                let known: Vec<&str> = hand.joints.iter().map(|j| j.name.as_str()).collect();
                bad(format!(
                    "mismatch: no joint `{name}` in hand `{}` (joints: {})",
                    hand.name,
                    known.join(", ")
                ))
            })
        };
        let tendon_named = |name: &str| {
            hand.tendon_index(name).ok_or_else(|| {
                let known: Vec<&str> = hand.tendons.iter().map(|t| t.name.as_str()).collect();
                bad(format!(
                    "mismatch: no tendon `{name}` in hand `{}` (tendons: {})",
                    hand.name,
                    known.join(", ")
                ))
            })
        };
        let mut out = Mismatch { seed: self.seed, ..Mismatch::default() };

        // Tendons: drawn factors, then the listed ones over them.
        for (i, t) in hand.tendons.iter().enumerate() {
            let mut factors = vec![1.0; t.crossed.len()];
            if let Some(seed) = self.seed {
                let mut rng = dice(seed, KIND_TENDON, i);
                let lead = site_leads(hand, &t.crossed);
                let chain = &hand.chains[t.chain];
                let scalable = scalable_joints(&chain.model, &chain.model.tendons[t.local]);
                let free: Vec<bool> = t.crossed.iter().map(|&g| scalable[g - chain.first_joint]).collect();
                for _ in 0..1000 {
                    for f in &mut factors {
                        *f = 1.0 + amplitude * ARM_FACTOR_BOUND * symmetric(&mut rng);
                    }
                    for (k, &l) in lead.iter().enumerate() {
                        if l != k {
                            let f = factors[l] + amplitude * SHARED_CENTRE_ARM_SPREAD * symmetric(&mut rng);
                            factors[k] = f.clamp(1.0 - ARM_FACTOR_BOUND, 1.0 + ARM_FACTOR_BOUND);
                        }
                    }
                    for (f, &free) in factors.iter_mut().zip(&free) {
                        if !free {
                            *f = 1.0;
                        }
                    }
                    let drawn = || factors.iter().zip(&free).filter(|(_, &free)| free).map(|(&f, _)| f);
                    let spread =
                        drawn().fold(f64::NEG_INFINITY, f64::max) - drawn().fold(f64::INFINITY, f64::min);
                    if drawn().count() < 2 || spread >= amplitude * MIN_DRAWN_ARM_SPREAD {
                        break;
                    }
                }
            }
            let arm_factors = t
                .crossed
                .iter()
                .zip(factors)
                .map(|(&g, factor)| ArmFactor { joint: hand.joints[g].name.clone(), factor })
                .collect();
            let mut m = TendonMismatch { tendon: t.name.clone(), arm_factors, ..TendonMismatch::default() };
            if let Some(seed) = self.seed {
                // Dice of their own, so that the factors' redraws leave these alone.
                let mut rng = dice(seed, KIND_TENDON_SHEATH, i);
                let within = |(lo, hi): (f64, f64), rng: &mut SplitMix64| lo + (hi - lo) * rng.next_f64();
                m.mu = amplitude * within(FRICTION_MU, &mut rng);
                m.wrap_deg = within(FRICTION_WRAP_DEG, &mut rng);
                m.creep_mm = amplitude * within(CREEP_MM, &mut rng);
                m.tau_min = within(CREEP_TAU_MIN, &mut rng);
                m.stiffness_loss = amplitude * CREEP_STIFFNESS_LOSS * rng.next_f64();
            }
            out.tendons.push(m);
        }
        for (n, f) in self.friction.iter().enumerate() {
            let i = tendon_named(&f.tendon)?;
            let mu_theta = f.mu * f.wrap_deg.to_radians();
            if !(f.mu >= 0.0 && f.wrap_deg >= 0.0 && mu_theta <= LISTED_MU_THETA) {
                return Err(bad(format!(
                    "mismatch: friction of `{}`: mu {} and wrap_deg {} must be >= 0 with mu·θ (rad) at \
                     most {LISTED_MU_THETA}",
                    f.tendon, f.mu, f.wrap_deg
                )));
            }
            if self.friction[..n].iter().any(|b| b.tendon == f.tendon) {
                return Err(bad(format!("mismatch: friction of `{}` listed twice", f.tendon)));
            }
            out.tendons[i].mu = f.mu;
            out.tendons[i].wrap_deg = f.wrap_deg;
        }
        for (n, c) in self.creep.iter().enumerate() {
            let i = tendon_named(&c.tendon)?;
            let name = &c.tendon;
            for (what, mm) in [("gained_mm", c.gained_mm), ("creep_mm", c.creep_mm)] {
                if !(0.0..=LISTED_SLACK_MM).contains(&mm) {
                    return Err(bad(format!(
                        "mismatch: creep of `{name}`: {what} {mm} is outside [0, {LISTED_SLACK_MM}] mm"
                    )));
                }
            }
            if !(0.0..=LISTED_STIFFNESS_LOSS).contains(&c.stiffness_loss) {
                return Err(bad(format!(
                    "mismatch: creep of `{name}`: stiffness_loss {} is outside [0, {LISTED_STIFFNESS_LOSS}]",
                    c.stiffness_loss
                )));
            }
            let tau_min = match c.tau_min {
                Some(tau) if tau.is_finite() && tau > 0.0 => tau,
                Some(tau) => {
                    return Err(bad(format!("mismatch: creep of `{name}`: tau_min {tau} must be > 0")))
                }
                None if c.creep_mm == 0.0 && c.stiffness_loss == 0.0 => 0.0,
                None => {
                    return Err(bad(format!(
                        "mismatch: creep of `{name}`: creep_mm or stiffness_loss needs tau_min (minutes)"
                    )))
                }
            };
            if self.creep[..n].iter().any(|b| &b.tendon == name) {
                return Err(bad(format!("mismatch: creep of `{name}` listed twice")));
            }
            let m = &mut out.tendons[i];
            (m.gained_mm, m.creep_mm, m.tau_min, m.stiffness_loss) =
                (c.gained_mm, c.creep_mm, tau_min, c.stiffness_loss);
        }
        for m in &mut out.tendons {
            m.mu_theta = m.mu * m.wrap_deg.to_radians();
        }
        for (n, a) in self.moment_arms.iter().enumerate() {
            let i = tendon_named(&a.tendon)?;
            let g = joint_named(&a.joint)?;
            let (lo, hi) = LISTED_ARM_FACTOR;
            if !(a.factor >= lo && a.factor <= hi) {
                return Err(bad(format!(
                    "mismatch: moment arm of `{}` at `{}`: factor {} is outside [{lo}, {hi}]",
                    a.tendon, a.joint, a.factor
                )));
            }
            if self.moment_arms[..n].iter().any(|b| b.tendon == a.tendon && b.joint == a.joint) {
                return Err(bad(format!(
                    "mismatch: moment arm of `{}` at `{}` listed twice",
                    a.tendon, a.joint
                )));
            }
            let Some(k) = hand.tendons[i].crossed.iter().position(|&c| c == g) else {
                let crossed: Vec<&str> =
                    hand.tendons[i].crossed.iter().map(|&c| hand.joints[c].name.as_str()).collect();
                return Err(bad(format!(
                    "mismatch: tendon `{}` does not cross `{}` (it crosses {})",
                    a.tendon,
                    a.joint,
                    crossed.join(", ")
                )));
            };
            out.tendons[i].arm_factors[k].factor = a.factor;
        }

        // Joints: stops and stiffness.
        for name in self.stops.iter().map(|s| &s.joint).chain(self.joint_stiffness.iter().map(|s| &s.joint)) {
            joint_named(name)?;
        }
        for (g, info) in hand.joints.iter().enumerate() {
            let j = hand.joint(info);
            let (mut min_shift, mut max_shift, mut scale) = (0.0, 0.0, 1.0);
            if let Some(seed) = self.seed {
                let mut rng = dice(seed, KIND_JOINT, g);
                min_shift = amplitude * STOP_SHIFT_BOUND_DEG * symmetric(&mut rng);
                max_shift = amplitude * STOP_SHIFT_BOUND_DEG * symmetric(&mut rng);
                scale = 1.0 + amplitude * JOINT_STIFFNESS_BOUND * symmetric(&mut rng);
            }
            let listed: Vec<&StopSpec> = self.stops.iter().filter(|s| s.joint == info.name).collect();
            if listed.len() > 1 {
                return Err(bad(format!("mismatch: stops of `{}` listed twice", info.name)));
            }
            if let Some(s) = listed.first() {
                for shift in [s.min_shift_deg, s.max_shift_deg].into_iter().flatten() {
                    if shift.is_nan() || shift.abs() > LISTED_STOP_SHIFT_DEG {
                        return Err(bad(format!(
                            "mismatch: stop shift {shift} deg of `{}` is outside ±{LISTED_STOP_SHIFT_DEG} deg",
                            info.name
                        )));
                    }
                }
                min_shift = s.min_shift_deg.unwrap_or(min_shift);
                max_shift = s.max_shift_deg.unwrap_or(max_shift);
            }
            let listed: Vec<&JointStiffnessSpec> =
                self.joint_stiffness.iter().filter(|s| s.joint == info.name).collect();
            if listed.len() > 1 {
                return Err(bad(format!("mismatch: joint stiffness of `{}` listed twice", info.name)));
            }
            if let Some(s) = listed.first() {
                let (lo, hi) = LISTED_STIFFNESS_SCALE;
                if !(s.scale >= lo && s.scale <= hi) {
                    return Err(bad(format!(
                        "mismatch: joint stiffness scale {} of `{}` is outside [{lo}, {hi}]",
                        s.scale, info.name
                    )));
                }
                scale = s.scale;
            }
            let (nominal_min_deg, nominal_max_deg) = (j.min_rad.to_degrees(), j.max_rad.to_degrees());
            let (min_deg, max_deg) = (nominal_min_deg + min_shift, nominal_max_deg + max_shift);
            if max_deg - min_deg < MIN_RANGE_DEG {
                return Err(bad(format!(
                    "mismatch: `{}` with its stops shifted to [{min_deg:.3}, {max_deg:.3}] deg keeps less \
                     than {MIN_RANGE_DEG} deg of range",
                    info.name
                )));
            }
            out.joints.push(JointMismatch {
                joint: info.name.clone(),
                min_deg,
                max_deg,
                nominal_min_deg,
                nominal_max_deg,
                stiffness_scale: scale,
            });
        }

        // Fingers with a narrowing abduction range.
        for (c, chain) in hand.chains.iter().enumerate() {
            let Some(limit) = chain.model.abduction_limit else { continue };
            let mut k = limit.k;
            if let Some(seed) = self.seed {
                let mut rng = dice(seed, KIND_CHAIN, c);
                k = (k + amplitude * NARROWING_K_BOUND * symmetric(&mut rng)).clamp(0.0, 1.0);
            }
            out.narrowing.push(NarrowingMismatch { chain: chain.name.clone(), k, nominal_k: limit.k });
        }
        for (n, s) in self.narrowing.iter().enumerate() {
            let Some(entry) = out.narrowing.iter_mut().find(|e| e.chain == s.chain) else {
                let known: Vec<&str> = hand
                    .chains
                    .iter()
                    .filter(|c| c.model.abduction_limit.is_some())
                    .map(|c| c.name.as_str())
                    .collect();
                return Err(bad(format!(
                    "mismatch: narrowing of `{}`: no finger of that name with a narrowing abduction range \
                     (those with one: {})",
                    s.chain,
                    known.join(", ")
                )));
            };
            if !(0.0..=1.0).contains(&s.k) {
                return Err(bad(format!("mismatch: narrowing k {} of `{}` must be in [0, 1]", s.k, s.chain)));
            }
            if self.narrowing[..n].iter().any(|b| b.chain == s.chain) {
                return Err(bad(format!("mismatch: narrowing of `{}` listed twice", s.chain)));
            }
            entry.k = s.k;
        }
        // A stretch that cannot carry its factors is refused now, not when the bus is built.
        out.apply(hand, origin)?;
        Ok(out)
    }
}

impl Mismatch {
    /// The moment-arm factor of tendon `tendon` (hand index) at global joint `joint`; 1 for
    /// a joint it does not cross.
    pub fn arm_factor(&self, hand: &Hand, tendon: usize, joint: usize) -> f64 {
        let name = &hand.joints[joint].name;
        self.tendons
            .get(tendon)
            .and_then(|t| t.arm_factors.iter().find(|a| &a.joint == name))
            .map_or(1.0, |a| a.factor)
    }

    /// The plant's copy of `hand`: moment arms, stops, narrowing and joint stiffness as this
    /// mismatch says. `origin` names the scenario in errors.
    pub fn apply(&self, hand: &Hand, origin: &str) -> Result<Hand, SimError> {
        let bad = |message: String| SimError::Invalid { path: origin.to_string(), message };
        let mut out = hand.clone();
        for (g, info) in hand.joints.iter().enumerate() {
            let Some(m) = self.joints.get(g).filter(|m| m.joint == info.name) else { continue };
            let j = &mut out.chains[info.chain].model.joints[info.local];
            if m.min_deg != m.nominal_min_deg {
                j.min_rad = m.min_deg.to_radians();
            }
            if m.max_deg != m.nominal_max_deg {
                j.max_rad = m.max_deg.to_radians();
            }
            j.stiffness_nmm_per_rad *= m.stiffness_scale;
        }
        for n in &self.narrowing {
            if let Some(c) = out.chain_index(&n.chain) {
                if let Some(limit) = out.chains[c].model.abduction_limit.as_mut() {
                    limit.k = n.k;
                }
            }
        }
        for (i, t) in hand.tendons.iter().enumerate() {
            let Some(m) = self.tendons.get(i).filter(|m| m.tendon == t.name) else { continue };
            if m.arm_factors.iter().all(|a| a.factor == 1.0) {
                continue;
            }
            let chain = &hand.chains[t.chain];
            let mut local_factor = [1.0; crate::hand::MAX_JOINTS];
            for (&g, a) in t.crossed.iter().zip(&m.arm_factors) {
                local_factor[g - chain.first_joint] = a.factor;
            }
            let routing = &mut out.chains[t.chain].model.tendons[t.local];
            scale_routing(&chain.model, routing, &local_factor)
                .map_err(|why| bad(format!("mismatch: tendon `{}`: {why}", t.name)))?;
        }
        Ok(out)
    }
}

/// Which local joints a routing's moment arms can be scaled at: every joint a pulley crosses;
/// on a path, the joints of a straight stretch that crosses one bone's joints only, neither of
/// its points ending another stretch that crosses joints.
fn scalable_joints(m: &ChainModel, routing: &Routing) -> [bool; crate::hand::MAX_JOINTS] {
    let mut out = [false; crate::hand::MAX_JOINTS];
    match routing {
        Routing::Pulleys { .. } => out = [true; crate::hand::MAX_JOINTS],
        Routing::Path { points, count, .. } => {
            let seg = |s: Option<usize>| s.map_or(-1, |s| s as i64);
            let sites: Vec<Vec<usize>> = (0..count.saturating_sub(1))
                .map(|i| {
                    let (a, b) = (seg(points[i].segment), seg(points[i + 1].segment));
                    (0..m.joint_count)
                        .filter(|&j| {
                            (a.min(b)..=a.max(b)).contains(&(m.joints[j].segment as i64))
                                && a.min(b) < m.joints[j].segment as i64
                        })
                        .collect()
                })
                .collect();
            let mut ends = [0usize; crate::hand::MAX_POINTS];
            for (i, site) in sites.iter().enumerate() {
                if !site.is_empty() {
                    ends[i] += 1;
                    ends[i + 1] += 1;
                }
            }
            for (i, site) in sites.iter().enumerate() {
                let one_bone = site.iter().all(|&j| m.joints[j].segment == m.joints[site[0]].segment);
                if !site.is_empty() && one_bone && ends[i] == 1 && ends[i + 1] == 1 {
                    site.iter().for_each(|&j| out[j] = true);
                }
            }
        }
    }
    out
}

/// Scales a routing's moment arm at each local joint by `factor[j]` (see the module docs).
fn scale_routing(m: &ChainModel, routing: &mut Routing, factor: &[f64]) -> Result<(), String> {
    match routing {
        Routing::Pulleys { radius_mm, .. } => {
            for j in 0..m.joint_count {
                radius_mm[j] *= factor[j];
            }
            Ok(())
        }
        Routing::Path { points, count, .. } => {
            // Segment origins at q = 0, where every segment frame is the base frame shifted.
            let mut origin = [DVec3::ZERO; MAX_SEGMENTS];
            let mut x = 0.0;
            for s in 0..m.segment_count {
                origin[s] = DVec3::new(x, 0.0, 0.0);
                x += m.segments[s].length_mm;
            }
            let seg = |s: Option<usize>| s.map_or(-1, |s| s as i64);
            let mut moved = [false; crate::hand::MAX_POINTS];
            for i in 0..count.saturating_sub(1) {
                let (a, b) = (seg(points[i].segment), seg(points[i + 1].segment));
                let (lo, hi) = (a.min(b), a.max(b));
                let site: Vec<usize> = (0..m.joint_count)
                    .filter(|&j| {
                        let s = m.joints[j].segment as i64;
                        lo < s && s <= hi
                    })
                    .collect();
                if site.iter().all(|&j| factor[j] == 1.0) {
                    continue;
                }
                let bone = m.joints[site[0]].segment;
                if site.iter().any(|&j| m.joints[j].segment != bone) {
                    return Err(format!(
                        "its straight stretch from point {} to point {} crosses joints of more than one \
                         bone; their moment arms cannot be scaled apart",
                        i + 1,
                        i + 2
                    ));
                }
                let map = site_map(m, &site, factor)?;
                let centre = origin[bone];
                for p in [i, i + 1] {
                    if std::mem::replace(&mut moved[p], true) {
                        return Err(format!(
                            "point {} ends two stretches that cross joints; its offsets cannot be \
                             scaled for both",
                            p + 1
                        ));
                    }
                    let at = points[p].segment.map_or(DVec3::ZERO, |s| origin[s]);
                    let in_base = at + points[p].point_mm;
                    points[p].point_mm = centre + map(in_base - centre) - at;
                }
            }
            Ok(())
        }
    }
}

/// The linear map about a joint centre that scales the moment arms of the `site`'s joints
/// (one bone's joints, local indices) by their factors.
fn site_map(m: &ChainModel, site: &[usize], factor: &[f64]) -> Result<impl Fn(DVec3) -> DVec3, String> {
    let axis = |j: usize| m.joints[j].axis.normalize();
    let range = |j: usize| m.joints[j].max_rad - m.joints[j].min_rad;
    // Components (unit direction, factor): the map is sum of factor * (d . v) v.
    let parts: [(DVec3, f64); 3] = match *site {
        // One joint: scaled about its centre alike in every direction, which commutes with
        // its rotation, so the stretch is the factor times as long at every angle.
        [j] => [(DVec3::X, factor[j]), (DVec3::Y, factor[j]), (DVec3::Z, factor[j])],
        [j1, j2] if axis(j1).dot(axis(j2)).abs() < 1e-9 => {
            let (a1, a2) = (axis(j1), axis(j2));
            let wide = if range(j1) > range(j2) { factor[j1] } else { factor[j2] };
            [(a1, factor[j2]), (a2, factor[j1]), (a1.cross(a2), wide)]
        }
        _ if site.iter().all(|&j| factor[j] == factor[site[0]]) => {
            let f = factor[site[0]];
            [(DVec3::X, f), (DVec3::Y, f), (DVec3::Z, f)]
        }
        _ => {
            return Err(format!(
                "it crosses {} joints of one bone whose axes are not square to each other; only a \
                 common factor can scale them",
                site.len()
            ))
        }
    };
    Ok(move |d: DVec3| parts.iter().map(|&(v, f)| f * d.dot(v) * v).sum())
}

#[cfg(test)]
mod tests;
