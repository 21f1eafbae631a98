//! Safety limits as clamping decorators: joint ranges and the paper's joint constraints,
//! tendon length ranges, and per-servo current limits.
//!
//! Each limiter takes a command vector, clamps it in place and reports every value it
//! changed (name, requested, applied, which limit). Bad input (wrong length, a NaN) is an
//! error and changes nothing. [`Limited`] wraps any [`CommandSink`] in a limiter, so the
//! loop cannot send a value past a limit however the target was produced.
//!
//! The fault policy (safe state, reboot budget, thermal hold) is in
//! [`fault`](crate::control::fault).

use std::fmt;

use crate::control::{CommandSink, ControlError};

/// What a clamped value is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Channel {
    /// A joint, by name (values in radians).
    Joint(String),
    /// A tendon, by name (lengths in mm).
    Tendon(String),
    /// A servo, by ID (goal currents in mA).
    Servo(u8),
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Channel::Joint(name) => write!(f, "joint {name}"),
            Channel::Tendon(name) => write!(f, "tendon {name}"),
            Channel::Servo(id) => write!(f, "servo {id}"),
        }
    }
}

/// Which limit moved a value.
#[derive(Debug, Clone, PartialEq)]
pub enum Limit {
    /// The channel's own minimum.
    Min(f64),
    /// The channel's own maximum.
    Max(f64),
    /// A coupled joint set from its leader: `follower = ratio * leader + offset`.
    Coupling {
        /// The leader joint's name.
        leader: String,
    },
    /// The abduction range allowed at the present MCP flexion.
    Abduction {
        /// The MCP flexion the range was taken at, in radians.
        flexion_rad: f64,
        /// The lowest abduction allowed there, in radians.
        min_rad: f64,
        /// The highest abduction allowed there, in radians.
        max_rad: f64,
    },
}

/// One value a limiter changed.
#[derive(Debug, Clone, PartialEq)]
pub struct Clamped {
    /// The value's index in the command vector.
    pub index: usize,
    /// What the value is.
    pub channel: Channel,
    /// The value asked for (rad, mm or mA, as the channel).
    pub requested: f64,
    /// The value sent instead.
    pub applied: f64,
    /// The limit that moved it.
    pub limit: Limit,
}

impl fmt::Display for Clamped {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: requested {:.4}, applied {:.4} (", self.channel, self.requested, self.applied)?;
        match &self.limit {
            Limit::Min(v) => write!(f, "minimum {v:.4})"),
            Limit::Max(v) => write!(f, "maximum {v:.4})"),
            Limit::Coupling { leader } => write!(f, "coupled to {leader})"),
            Limit::Abduction { flexion_rad, min_rad, max_rad } => {
                write!(f, "abduction range [{min_rad:.4}, {max_rad:.4}] at MCP flexion {flexion_rad:.4})")
            }
        }
    }
}

/// Something that clamps a command vector in place and reports what it changed.
pub trait Limiter {
    /// Clamps `values`; on error nothing is changed.
    fn limit(&self, values: &mut [f64]) -> Result<Vec<Clamped>, ControlError>;
}

/// An inclusive range `[min, max]` with a name.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct NamedRange {
    /// The joint's or tendon's name.
    pub name: String,
    /// The lowest value allowed (rad for joints, mm for tendons).
    pub min: f64,
    /// The highest value allowed (rad for joints, mm for tendons).
    pub max: f64,
}

fn check_ranges(what: &'static str, ranges: &[NamedRange]) -> Result<(), ControlError> {
    for (i, r) in ranges.iter().enumerate() {
        for v in [r.min, r.max] {
            if !v.is_finite() {
                return Err(ControlError::NotFinite { what, name: r.name.clone(), value: v });
            }
        }
        if r.min > r.max {
            return Err(ControlError::EmptyRange { what, name: r.name.clone(), min: r.min, max: r.max });
        }
        if ranges[..i].iter().any(|o| o.name == r.name) {
            return Err(ControlError::Duplicate { what, name: r.name.clone() });
        }
    }
    Ok(())
}

fn check_input(what: &'static str, names: &[String], values: &[f64]) -> Result<(), ControlError> {
    if values.len() != names.len() {
        return Err(ControlError::LengthMismatch { what, expected: names.len(), actual: values.len() });
    }
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(ControlError::NotFinite { what, name: names[i].clone(), value: values[i] }),
        None => Ok(()),
    }
}

fn clamp_one(
    index: usize,
    channel: impl FnOnce() -> Channel,
    value: &mut f64,
    min: f64,
    max: f64,
) -> Option<Clamped> {
    let requested = *value;
    let limit = if requested < min {
        Limit::Min(min)
    } else if requested > max {
        Limit::Max(max)
    } else {
        return None;
    };
    *value = requested.clamp(min, max);
    Some(Clamped { index, channel: channel(), requested, applied: *value, limit })
}

/// The value the caller asked for at `index`: from an earlier report if one exists.
fn original(reports: &[Clamped], index: usize, present: f64) -> f64 {
    reports.iter().find(|k| k.index == index).map_or(present, |k| k.requested)
}

/// The allowed abduction range at one MCP flexion angle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AbductionPoint {
    /// The MCP flexion angle, in radians.
    pub flexion_rad: f64,
    /// The lowest abduction allowed at it, in radians.
    pub min_rad: f64,
    /// The highest abduction allowed at it, in radians.
    pub max_rad: f64,
}

/// The paper's MCP constraint: the abduction range shrinks as MCP flexion grows. Given as
/// a table over flexion, interpolated linearly and held constant past either end.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AbductionConstraint {
    /// Index of the abduction joint in the joint vector.
    pub abduction: usize,
    /// Index of the MCP flexion joint.
    pub flexion: usize,
    /// Sorted by strictly increasing `flexion_rad`.
    pub table: Vec<AbductionPoint>,
}

impl AbductionConstraint {
    /// A range that narrows linearly from `[min, max]` at zero flexion to
    /// `[min, max] * scale_at_full` at `full_flexion_rad` and beyond.
    pub fn linear(
        abduction: usize,
        flexion: usize,
        min_rad: f64,
        max_rad: f64,
        full_flexion_rad: f64,
        scale_at_full: f64,
    ) -> Self {
        let table = vec![
            AbductionPoint { flexion_rad: 0.0, min_rad, max_rad },
            AbductionPoint {
                flexion_rad: full_flexion_rad,
                min_rad: min_rad * scale_at_full,
                max_rad: max_rad * scale_at_full,
            },
        ];
        Self { abduction, flexion, table }
    }

    /// The allowed `(min, max)` abduction at `flexion_rad`.
    #[must_use]
    pub fn range_at(&self, flexion_rad: f64) -> (f64, f64) {
        let t = &self.table;
        let after = t.partition_point(|p| p.flexion_rad <= flexion_rad);
        if after == 0 {
            return (t[0].min_rad, t[0].max_rad);
        }
        if after == t.len() {
            let last = t[t.len() - 1];
            return (last.min_rad, last.max_rad);
        }
        let (a, b) = (t[after - 1], t[after]);
        let f = (flexion_rad - a.flexion_rad) / (b.flexion_rad - a.flexion_rad);
        (a.min_rad + f * (b.min_rad - a.min_rad), a.max_rad + f * (b.max_rad - a.max_rad))
    }

    fn check(&self, count: usize) -> Result<(), ControlError> {
        for index in [self.abduction, self.flexion] {
            if index >= count {
                return Err(ControlError::NoSuchJoint { what: "abduction constraint", index, count });
            }
        }
        if self.table.is_empty() {
            return Err(ControlError::LengthMismatch {
                what: "abduction table rows",
                expected: 1,
                actual: 0,
            });
        }
        for (row, p) in self.table.iter().enumerate() {
            let name = format!("abduction table row {row}");
            for v in [p.flexion_rad, p.min_rad, p.max_rad] {
                if !v.is_finite() {
                    return Err(ControlError::NotFinite { what: "abduction table", name, value: v });
                }
            }
            if p.min_rad > p.max_rad {
                return Err(ControlError::EmptyRange {
                    what: "abduction table",
                    name,
                    min: p.min_rad,
                    max: p.max_rad,
                });
            }
            if row > 0 && p.flexion_rad <= self.table[row - 1].flexion_rad {
                return Err(ControlError::NotSorted {
                    what: "abduction table",
                    row,
                    value: p.flexion_rad,
                    previous: self.table[row - 1].flexion_rad,
                });
            }
        }
        Ok(())
    }
}

/// Coupled interphalangeal joints: `follower = ratio * leader + offset_rad` (DIP following
/// PIP in fingers built with a linkage).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Coupling {
    /// Index of the coupled joint in the joint vector.
    pub follower: usize,
    /// Index of the joint it follows.
    pub leader: usize,
    /// How far the follower turns per radian of the leader.
    pub ratio: f64,
    /// The follower's angle when the leader is at zero, in radians.
    pub offset_rad: f64,
}

/// Clamps joint targets: each joint to its range, coupled joints to their leaders, and
/// abduction to the range its MCP flexion allows. Order: ranges, then couplings (followers
/// clamped again to their own range: the limit wins over the coupling), then abduction
/// from the clamped flexion.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLimiter {
    names: Vec<String>,
    ranges: Vec<NamedRange>,
    couplings: Vec<Coupling>,
    abduction: Vec<AbductionConstraint>,
}

impl JointLimiter {
    /// A limiter over the joints named by `ranges` (radians), in that order; refuses a bad range, a coupling
    /// or constraint naming no joint, or a chain of couplings.
    pub fn new(
        ranges: Vec<NamedRange>,
        couplings: Vec<Coupling>,
        abduction: Vec<AbductionConstraint>,
    ) -> Result<Self, ControlError> {
        check_ranges("joint range (rad)", &ranges)?;
        let count = ranges.len();
        for c in &couplings {
            for index in [c.follower, c.leader] {
                if index >= count {
                    return Err(ControlError::NoSuchJoint { what: "joint coupling", index, count });
                }
            }
            for v in [c.ratio, c.offset_rad] {
                if !v.is_finite() {
                    let name = ranges[c.follower].name.clone();
                    return Err(ControlError::NotFinite { what: "joint coupling", name, value: v });
                }
            }
            if couplings.iter().any(|o| o.leader == c.follower) {
                // A chain of couplings would depend on the order they are applied in.
                let name = ranges[c.follower].name.clone();
                return Err(ControlError::Duplicate { what: "coupling follower used as a leader", name });
            }
        }
        for (i, c) in couplings.iter().enumerate() {
            if couplings[..i].iter().any(|o| o.follower == c.follower) {
                let name = ranges[c.follower].name.clone();
                return Err(ControlError::Duplicate { what: "coupled joint", name });
            }
        }
        for a in &abduction {
            a.check(count)?;
        }
        let names = ranges.iter().map(|r| r.name.clone()).collect();
        Ok(Self { names, ranges, couplings, abduction })
    }

    /// The joints' names, in command order.
    pub fn joint_names(&self) -> &[String] {
        &self.names
    }
}

impl Limiter for JointLimiter {
    fn limit(&self, joints_rad: &mut [f64]) -> Result<Vec<Clamped>, ControlError> {
        check_input("joint targets (rad)", &self.names, joints_rad)?;
        let mut out = Vec::new();
        let joint = |i: usize| Channel::Joint(self.names[i].clone());
        for (i, r) in self.ranges.iter().enumerate() {
            out.extend(clamp_one(i, || joint(i), &mut joints_rad[i], r.min, r.max));
        }
        for c in &self.couplings {
            let requested = original(&out, c.follower, joints_rad[c.follower]);
            let r = &self.ranges[c.follower];
            let coupled = c.ratio * joints_rad[c.leader] + c.offset_rad;
            let applied = coupled.clamp(r.min, r.max);
            // The range clamp above may already have reported this joint; one report per
            // joint and cause, so drop it in favour of the coupling's.
            out.retain(|k| k.index != c.follower);
            joints_rad[c.follower] = applied;
            if (applied - requested).abs() > 1e-12 {
                let limit = if coupled < r.min {
                    Limit::Min(r.min)
                } else if coupled > r.max {
                    Limit::Max(r.max)
                } else {
                    Limit::Coupling { leader: self.names[c.leader].clone() }
                };
                out.push(Clamped {
                    index: c.follower,
                    channel: joint(c.follower),
                    requested,
                    applied,
                    limit,
                });
            }
        }
        for a in &self.abduction {
            let flexion_rad = joints_rad[a.flexion];
            let (min_rad, max_rad) = a.range_at(flexion_rad);
            let i = a.abduction;
            let present = joints_rad[i];
            if present < min_rad || present > max_rad {
                let requested = original(&out, i, present);
                joints_rad[i] = present.clamp(min_rad, max_rad);
                out.retain(|k| k.index != i);
                let limit = Limit::Abduction { flexion_rad, min_rad, max_rad };
                out.push(Clamped { index: i, channel: joint(i), requested, applied: joints_rad[i], limit });
            }
        }
        Ok(out)
    }
}

/// Clamps commanded tendon lengths (mm) to each tendon's range.
#[derive(Debug, Clone, PartialEq)]
pub struct LengthLimiter {
    names: Vec<String>,
    ranges: Vec<NamedRange>,
}

impl LengthLimiter {
    /// `ranges_mm`: one range per tendon, in mm.
    pub fn new(ranges_mm: Vec<NamedRange>) -> Result<Self, ControlError> {
        check_ranges("tendon length range (mm)", &ranges_mm)?;
        let names = ranges_mm.iter().map(|r| r.name.clone()).collect();
        Ok(Self { names, ranges: ranges_mm })
    }

    /// The tendons' names, in command order.
    pub fn tendon_names(&self) -> &[String] {
        &self.names
    }
}

impl Limiter for LengthLimiter {
    fn limit(&self, lengths_mm: &mut [f64]) -> Result<Vec<Clamped>, ControlError> {
        check_input("tendon lengths (mm)", &self.names, lengths_mm)?;
        let mut out = Vec::new();
        for (i, r) in self.ranges.iter().enumerate() {
            let channel = || Channel::Tendon(r.name.clone());
            out.extend(clamp_one(i, channel, &mut lengths_mm[i], r.min, r.max));
        }
        Ok(out)
    }
}

/// A servo's current limit: goal currents are held within `±max_current_ma`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct CurrentLimit {
    /// The servo's ID on the bus.
    pub id: u8,
    /// The largest goal current allowed either way, in mA.
    pub max_current_ma: f64,
}

/// Clamps goal currents (mA, signed) to each servo's limit.
#[derive(Debug, Clone, PartialEq)]
pub struct CurrentLimiter {
    names: Vec<String>,
    limits: Vec<CurrentLimit>,
}

impl CurrentLimiter {
    /// A limiter over the servos of `limits`, in that order; refuses a negative limit or a servo twice.
    pub fn new(limits: Vec<CurrentLimit>) -> Result<Self, ControlError> {
        for (i, l) in limits.iter().enumerate() {
            if !(l.max_current_ma.is_finite() && l.max_current_ma >= 0.0) {
                return Err(ControlError::NotPositive {
                    what: "current limit (mA)",
                    value: l.max_current_ma,
                });
            }
            if limits[..i].iter().any(|o| o.id == l.id) {
                return Err(ControlError::Duplicate { what: "servo", name: l.id.to_string() });
            }
        }
        let names = limits.iter().map(|l| format!("servo {}", l.id)).collect();
        Ok(Self { names, limits })
    }

    /// The servos' IDs, in command order.
    pub fn servo_ids(&self) -> impl Iterator<Item = u8> + '_ {
        self.limits.iter().map(|l| l.id)
    }
}

impl Limiter for CurrentLimiter {
    fn limit(&self, currents_ma: &mut [f64]) -> Result<Vec<Clamped>, ControlError> {
        check_input("goal currents (mA)", &self.names, currents_ma)?;
        let mut out = Vec::new();
        for (i, l) in self.limits.iter().enumerate() {
            let m = l.max_current_ma;
            out.extend(clamp_one(i, || Channel::Servo(l.id), &mut currents_ma[i], -m, m));
        }
        Ok(out)
    }
}

/// Errors of a [`Limited`] sink: the limiter refused the input, or the sink failed.
#[derive(Debug, thiserror::Error)]
pub enum LimitedError<E> {
    /// The limiter refused the command (wrong length, not a number).
    #[error(transparent)]
    Limit(ControlError),
    /// The wrapped sink failed.
    #[error(transparent)]
    Sink(E),
}

/// A [`CommandSink`] behind a [`Limiter`]: every command is clamped before it is sent,
/// and what was clamped is kept for the caller to report.
#[derive(Debug)]
pub struct Limited<S, L> {
    inner: S,
    limiter: L,
    buffer: Vec<f64>,
    last_clamped: Vec<Clamped>,
}

impl<S: CommandSink, L: Limiter> Limited<S, L> {
    /// `inner` behind `limiter`.
    pub fn new(inner: S, limiter: L) -> Self {
        Self { inner, limiter, buffer: Vec::new(), last_clamped: Vec::new() }
    }

    /// What the last successful [`CommandSink::send`] clamped.
    pub fn last_clamped(&self) -> &[Clamped] {
        &self.last_clamped
    }

    /// The wrapped sink.
    pub fn inner(&self) -> &S {
        &self.inner
    }

    /// The wrapped sink, unwrapped.
    pub fn into_inner(self) -> S {
        self.inner
    }
}

impl<S: CommandSink, L: Limiter> CommandSink for Limited<S, L> {
    type Error = LimitedError<S::Error>;

    fn send(&mut self, values: &[f64]) -> Result<(), Self::Error> {
        self.buffer.clear();
        self.buffer.extend_from_slice(values);
        let clamped = self.limiter.limit(&mut self.buffer).map_err(LimitedError::Limit)?;
        self.inner.send(&self.buffer).map_err(LimitedError::Sink)?;
        self.last_clamped = clamped;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn range(name: &str, min: f64, max: f64) -> NamedRange {
        NamedRange { name: name.into(), min, max }
    }

    /// One finger: 0 MCP abduction, 1 MCP flexion, 2 PIP, 3 DIP (DIP = 2/3 PIP).
    fn finger() -> JointLimiter {
        JointLimiter::new(
            vec![
                range("mcp_abd", -0.35, 0.35),
                range("mcp", -0.2, 1.6),
                range("pip", 0.0, 1.9),
                range("dip", 0.0, 1.2),
            ],
            vec![Coupling { follower: 3, leader: 2, ratio: 2.0 / 3.0, offset_rad: 0.0 }],
            vec![AbductionConstraint::linear(0, 1, -0.35, 0.35, 1.5, 0.2)],
        )
        .unwrap()
    }

    #[test]
    fn targets_within_every_limit_pass_unchanged() {
        let mut q = [0.1, 0.5, 0.9, 0.6];
        let clamped = finger().limit(&mut q).unwrap();
        assert!(clamped.is_empty(), "{clamped:?}");
        assert_eq!(q, [0.1, 0.5, 0.9, 0.6]);
    }

    #[test]
    fn joints_past_their_range_are_clamped_and_reported() {
        let mut q = [0.0, 2.0, -0.3, 0.0];
        let clamped = finger().limit(&mut q).unwrap();
        assert_eq!(q[1], 1.6);
        assert_eq!(q[2], 0.0);
        let mcp = clamped.iter().find(|c| c.index == 1).unwrap();
        assert_eq!(mcp.channel, Channel::Joint("mcp".into()));
        assert_eq!((mcp.requested, mcp.applied, &mcp.limit), (2.0, 1.6, &Limit::Max(1.6)));
        let pip = clamped.iter().find(|c| c.index == 2).unwrap();
        assert_eq!(pip.limit, Limit::Min(0.0));
        assert_eq!(mcp.to_string(), "joint mcp: requested 2.0000, applied 1.6000 (maximum 1.6000)");
    }

    #[test]
    fn a_coupled_joint_follows_its_leader_but_never_past_its_own_limit() {
        let mut q = [0.0, 0.0, 0.9, 0.1];
        let clamped = finger().limit(&mut q).unwrap();
        assert!((q[3] - 0.6).abs() < 1e-12);
        assert_eq!(clamped.len(), 1);
        assert_eq!(clamped[0].limit, Limit::Coupling { leader: "pip".into() });
        assert_eq!(clamped[0].requested, 0.1);

        // ratio 1 from a PIP at 1.9 would put the DIP at 1.9, past its 1.2 maximum.
        let steep = JointLimiter::new(
            vec![range("pip", 0.0, 1.9), range("dip", 0.0, 1.2)],
            vec![Coupling { follower: 1, leader: 0, ratio: 1.0, offset_rad: 0.0 }],
            vec![],
        )
        .unwrap();
        let mut q = [1.9, 1.9];
        let clamped = steep.limit(&mut q).unwrap();
        assert_eq!(q, [1.9, 1.2]);
        assert_eq!(clamped.len(), 1, "one report for the DIP: {clamped:?}");
        assert_eq!(clamped[0].limit, Limit::Max(1.2));
        assert_eq!(clamped[0].requested, 1.9, "the report keeps what the caller asked for");
    }

    #[test]
    fn the_abduction_range_shrinks_with_mcp_flexion() {
        let c = AbductionConstraint::linear(0, 1, -0.35, 0.35, 1.5, 0.2);
        assert_eq!(c.range_at(-0.1), (-0.35, 0.35));
        let (lo, hi) = c.range_at(0.75);
        assert!((hi - 0.21).abs() < 1e-12 && (lo + 0.21).abs() < 1e-12, "{lo} {hi}");
        let (lo, hi) = c.range_at(3.0);
        assert!((hi - 0.07).abs() < 1e-12 && (lo + 0.07).abs() < 1e-12);

        // Open hand: 0.3 rad of abduction is allowed; in a fist it is cut to 0.07.
        let mut open = [0.3, 0.0, 0.0, 0.0];
        assert!(finger().limit(&mut open).unwrap().is_empty());
        let mut fist = [0.3, 1.5, 1.5, 1.0];
        let clamped = finger().limit(&mut fist).unwrap();
        assert!((fist[0] - 0.07).abs() < 1e-12);
        let abd = clamped.iter().find(|c| c.index == 0).unwrap();
        assert!(matches!(abd.limit, Limit::Abduction { flexion_rad, .. } if flexion_rad == 1.5));
        // The flexion used is the clamped one: an MCP target of 3 rad counts as 1.6.
        let mut far = [-0.3, 3.0, 0.0, 0.0];
        let clamped = finger().limit(&mut far).unwrap();
        assert!((far[0] + 0.07).abs() < 1e-12);
        assert_eq!(clamped.len(), 2, "{clamped:?}");
    }

    #[test]
    fn bad_joint_input_is_refused_and_changes_nothing() {
        let mut q = [5.0, f64::NAN, 0.0, 0.0];
        let err = finger().limit(&mut q).unwrap_err();
        assert!(matches!(&err, ControlError::NotFinite { name, .. } if name == "mcp"), "{err}");
        assert_eq!(q[0], 5.0);
        let mut short = [0.0; 3];
        let err = finger().limit(&mut short).unwrap_err();
        assert!(matches!(err, ControlError::LengthMismatch { expected: 4, actual: 3, .. }));
    }

    #[test]
    fn bad_limit_definitions_are_refused() {
        let err = JointLimiter::new(vec![range("pip", 1.0, 0.0)], vec![], vec![]).unwrap_err();
        assert!(matches!(err, ControlError::EmptyRange { .. }), "{err}");
        let err = JointLimiter::new(vec![range("pip", 0.0, 1.0), range("pip", 0.0, 1.0)], vec![], vec![])
            .unwrap_err();
        assert!(matches!(err, ControlError::Duplicate { .. }), "{err}");
        let bad_coupling = Coupling { follower: 1, leader: 4, ratio: 1.0, offset_rad: 0.0 };
        let err =
            JointLimiter::new(vec![range("a", 0.0, 1.0), range("b", 0.0, 1.0)], vec![bad_coupling], vec![])
                .unwrap_err();
        assert!(matches!(err, ControlError::NoSuchJoint { index: 4, count: 2, .. }), "{err}");
        let chain = vec![
            Coupling { follower: 1, leader: 0, ratio: 1.0, offset_rad: 0.0 },
            Coupling { follower: 2, leader: 1, ratio: 1.0, offset_rad: 0.0 },
        ];
        let three = vec![range("a", 0.0, 1.0), range("b", 0.0, 1.0), range("c", 0.0, 1.0)];
        assert!(JointLimiter::new(three, chain, vec![]).is_err());
        let mut unsorted = AbductionConstraint::linear(0, 1, -0.3, 0.3, 1.0, 0.5);
        unsorted.table.swap(0, 1);
        let err =
            JointLimiter::new(vec![range("abd", -1.0, 1.0), range("mcp", 0.0, 1.0)], vec![], vec![unsorted])
                .unwrap_err();
        assert!(matches!(err, ControlError::NotSorted { row: 1, .. }), "{err}");
    }

    #[test]
    fn tendon_lengths_are_held_within_their_range() {
        let l = LengthLimiter::new(vec![range("fdp", 180.0, 200.0), range("edc", 170.0, 195.0)]).unwrap();
        let mut mm = [205.0, 169.0];
        let clamped = l.limit(&mut mm).unwrap();
        assert_eq!(mm, [200.0, 170.0]);
        assert_eq!(clamped.len(), 2);
        assert_eq!(clamped[0].channel, Channel::Tendon("fdp".into()));
        assert_eq!(clamped[1].limit, Limit::Min(170.0));
        let mut ok = [190.0, 180.0];
        assert!(l.limit(&mut ok).unwrap().is_empty());
    }

    #[test]
    fn goal_currents_are_held_within_each_servos_limit_both_ways() {
        let l = CurrentLimiter::new(vec![
            CurrentLimit { id: 1, max_current_ma: 300.0 },
            CurrentLimit { id: 7, max_current_ma: 910.0 },
        ])
        .unwrap();
        let mut ma = [-450.0, 900.0];
        let clamped = l.limit(&mut ma).unwrap();
        assert_eq!(ma, [-300.0, 900.0]);
        assert_eq!(clamped.len(), 1);
        assert_eq!(clamped[0].channel, Channel::Servo(1));
        assert_eq!(
            clamped[0].to_string(),
            "servo 1: requested -450.0000, applied -300.0000 (minimum -300.0000)"
        );
        assert!(CurrentLimiter::new(vec![CurrentLimit { id: 1, max_current_ma: -1.0 }]).is_err());
        let twice =
            vec![CurrentLimit { id: 1, max_current_ma: 1.0 }, CurrentLimit { id: 1, max_current_ma: 2.0 }];
        assert!(matches!(CurrentLimiter::new(twice), Err(ControlError::Duplicate { .. })));
    }

    #[derive(Default)]
    struct Recorder(Vec<Vec<f64>>);

    impl CommandSink for Recorder {
        type Error = std::convert::Infallible;
        fn send(&mut self, values: &[f64]) -> Result<(), Self::Error> {
            self.0.push(values.to_vec());
            Ok(())
        }
    }

    #[test]
    fn a_limited_sink_only_ever_receives_clamped_commands() {
        let limiter = LengthLimiter::new(vec![range("fdp", 180.0, 200.0)]).unwrap();
        let mut sink = Limited::new(Recorder::default(), limiter);
        sink.send(&[250.0]).unwrap();
        assert_eq!(sink.last_clamped().len(), 1);
        sink.send(&[190.0]).unwrap();
        assert!(sink.last_clamped().is_empty());
        assert!(matches!(sink.send(&[f64::NAN]), Err(LimitedError::Limit(_))));
        assert!(matches!(sink.send(&[1.0, 2.0]), Err(LimitedError::Limit(_))));
        assert_eq!(sink.into_inner().0, vec![vec![200.0], vec![190.0]], "refused commands are not sent");
    }

    proptest! {
        #[test]
        fn no_joint_target_leaves_its_limits(q in proptest::array::uniform4(-10.0f64..10.0)) {
            let lim = finger();
            let mut q = q;
            lim.limit(&mut q).unwrap();
            for (v, r) in q.iter().zip(&lim.ranges) {
                prop_assert!(*v >= r.min && *v <= r.max, "{v} outside {r:?}");
            }
            let (lo, hi) = lim.abduction[0].range_at(q[1]);
            prop_assert!(q[0] >= lo - 1e-12 && q[0] <= hi + 1e-12);
            // Clamping twice changes nothing: the result satisfies every constraint at once.
            let again = q;
            prop_assert!(lim.limit(&mut q).unwrap().is_empty());
            prop_assert_eq!(q, again);
        }
    }
}
