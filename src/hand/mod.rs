//! The hand description: chains of bones (fingers, thumb, optional wrist), their joints and
//! limits, the constraints between joints, and the tendons with their routing and spools.
//! Loaded from RON (`hands/*.ron`, format in `docs/hand-format.md`) and checked once, so the
//! solver works on plain fixed-size data.
//!
//! # Frames (written once)
//!
//! - **Hand frame**: origin at the base of the palm (the wrist centre when there is a wrist),
//!   +y distal (towards the fingertips of the extended middle finger), +z dorsal (out of the
//!   back of the hand), +x = y × z (towards the little finger of a right hand).
//! - **Chain base frame** (one per finger, placed by the finger's `base` transform in the hand
//!   frame): +x along the metacarpal towards the fingertip with all joints at zero, +z dorsal,
//!   +y = z × x (towards the thumb side for a right hand). A finger pointing distally has base
//!   rotation 90° about z.
//! - **Segment frame**: each bone's frame has its origin at the bone's base joint and +x along
//!   the bone; the bone ends `length_mm` down +x, where the next segment's frame starts. Joints
//!   belong to the segment they move and rotate it about their axis, given in the frame of the
//!   segment before it (two joints on one segment: the second axis is in the frame the first
//!   one rotated). Angles are right-handed about the axis.
//! - **Positive directions** in the shipped files: flexion is a positive rotation about +y (the
//!   bone swings from +x towards -z, into the palm); abduction is a positive rotation about +z
//!   (towards +y, the thumb side). Extension and hyperextension are negative flexion.
//! - **Wrist** (optional): a chain fixed in the forearm frame; the hand frame sits at the end
//!   of its last segment, with that segment's axes.
//! - Moment arm of a tendon at a joint: `-dl/dq` (mm); positive means pulling the tendon
//!   drives the joint to larger angles (flexion, abduction).
//!
//! Joints are named `chain.joint` (`index.mcp_flex`, `thumb.cmc_abd`, `wrist.flex`), bodies
//! `chain.segment` plus `palm` (the hand frame) and, with a wrist, `forearm`.

// Parallel fixed-size arrays are indexed together; index loops read clearer than zips.
#![allow(clippy::needless_range_loop)]

mod error;
pub mod file;
mod load;
pub mod ranges;

use glam::{DAffine3, DVec3};

pub use crate::spool::Winding;
pub use error::{FilePos, HandError};
pub use file::ChainKind;

/// Most joints in one chain (finger MCP 2 + PIP + DIP, thumb CMC 2 + MCP 2 + IP).
pub const MAX_JOINTS: usize = 5;
/// Most segments in one chain.
pub const MAX_SEGMENTS: usize = 5;
/// Most tendons acting on one chain.
pub const MAX_TENDONS: usize = 8;
/// Most points on one tendon path.
pub const MAX_POINTS: usize = 10;
/// Most slips of one tendon that splits.
pub const MAX_SLIPS: usize = 5;
/// Most chains in one coupled group (see [`ChainGroup`]).
pub const MAX_GROUP_CHAINS: usize = 5;
/// Most tendons acting on one coupled group.
pub const MAX_GROUP_TENDONS: usize = 32;

/// One revolute joint of a chain, in radians and N·mm/rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// Unit axis in the frame of the segment before the joint.
    pub axis: DVec3,
    /// The segment this joint moves (local index in the chain).
    pub segment: usize,
    /// The lowest angle allowed, in radians.
    pub min_rad: f64,
    /// The highest angle allowed, in radians.
    pub max_rad: f64,
    /// The joint's passive spring stiffness, in N·mm/rad.
    pub stiffness_nmm_per_rad: f64,
    /// The angle the spring rests at, in radians.
    pub rest_rad: f64,
}

/// One bone of a chain.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Segment {
    /// The bone's length along its +x, in mm.
    pub length_mm: f64,
    /// Local index of the first joint moving this segment.
    pub first_joint: usize,
    /// How many joints move this segment.
    pub joint_count: usize,
}

/// A tendon path point: on a segment of the chain (coordinates in that segment's frame) or
/// fixed (`segment: None`, coordinates in the chain's base frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathPoint {
    /// The segment the point is on (local index); `None` for a point fixed in the chain's base frame.
    pub segment: Option<usize>,
    /// The point, in mm, in that segment's frame (or the base frame).
    pub point_mm: DVec3,
}

/// How a tendon runs across its chain's joints.
// Fixed-size on purpose: chains are `Copy` and the solver never allocates.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Routing {
    /// Straight segments through `points[..count]`. With `muscle_toward` (unit, chain base
    /// frame; the first point is then fixed) the first segment is measured as the projection
    /// `(p2 - p1) . (-muscle_toward)`: the muscle is far away along that line.
    Path {
        /// The path points, proximal first; only `..count` are used.
        points: [PathPoint; MAX_POINTS],
        /// How many points the path has.
        count: usize,
        /// The direction the muscle lies in (unit, chain base frame), if far away.
        muscle_toward: Option<DVec3>,
    },
    /// `l = length_at_zero_mm - sum_j radius_mm[j] * q_j` over the chain's local joints.
    Pulleys {
        /// The tendon's length with every joint at zero, in mm.
        length_at_zero_mm: f64,
        /// The pulley radius at each local joint, in mm (0: not crossed).
        radius_mm: [f64; MAX_JOINTS],
    },
}

/// Abduction limits scaled by `1 - k * clamp(flex, 0, flex_max) / flex_max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AbductionLimit {
    /// Local joint indices.
    pub abduction: usize,
    /// Local index of the flexion joint the range depends on.
    pub flexion: usize,
    /// How much of the abduction range is lost at full flexion (0 to 1).
    pub k: f64,
}

/// `q[follower] = ratio * q[leader]` (local joint indices).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coupling {
    /// Local index of the coupled joint.
    pub follower: usize,
    /// Local index of the joint it follows.
    pub leader: usize,
    /// How far the follower turns per radian of the leader.
    pub ratio: f64,
}

/// The numbers of one chain, `Copy` and fixed-size so the solver never allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainModel {
    /// Hand frame from the chain base frame (forearm frame from it, for the wrist).
    pub parent_from_base: DAffine3,
    /// The bones, proximal first; only `..segment_count` are used.
    pub segments: [Segment; MAX_SEGMENTS],
    /// How many bones the chain has.
    pub segment_count: usize,
    /// The joints, proximal first; only `..joint_count` are used.
    pub joints: [Joint; MAX_JOINTS],
    /// How many joints the chain has.
    pub joint_count: usize,
    /// Routing of the tendons acting on this chain (local tendon index).
    pub tendons: [Routing; MAX_TENDONS],
    /// Stiffness of each local tendon, N/mm.
    pub tendon_stiffness_n_per_mm: [f64; MAX_TENDONS],
    /// How many tendons act on the chain.
    pub tendon_count: usize,
    /// The abduction range's dependence on flexion, if the chain has one.
    pub abduction_limit: Option<AbductionLimit>,
    /// A joint that follows another, if the chain has one.
    pub coupling: Option<Coupling>,
}

/// A finger, the thumb or the wrist.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The chain's name (`"index"`, `"thumb"`, `"wrist"`).
    pub name: String,
    /// Finger, thumb or wrist.
    pub kind: ChainKind,
    /// The bones' names, proximal first (body `chain.segment`).
    pub segment_names: Vec<String>,
    /// Global index of the chain's first joint; its joints are contiguous.
    pub first_joint: usize,
    /// Global indices of the tendons acting on the chain, by local index (a tendon that
    /// splits appears in the chain of each of its slips).
    pub tendon_ids: Vec<usize>,
    /// Which of its tendon's slips each local string is, by local index (0 for a tendon
    /// that does not split).
    pub tendon_slips: Vec<usize>,
    /// The coupled group ([`Hand::groups`]) the chain is in, if a split tendon or a link
    /// joins it to another string: its solves run over the whole group.
    pub group: Option<usize>,
    /// The chain's numbers, for the solver.
    pub model: ChainModel,
}

/// A joint in the hand-wide joint vector.
#[derive(Debug, Clone, PartialEq)]
pub struct JointInfo {
    /// `chain.joint`.
    pub name: String,
    /// Index of its chain in [`Hand::chains`].
    pub chain: usize,
    /// Its index among the chain's joints.
    pub local: usize,
}

/// The spool a tendon is wound on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spool {
    /// The ID of the servo turning the spool.
    pub servo_id: u8,
    /// The spool's radius, in mm.
    pub radius_mm: f64,
    /// Which servo rotation winds the tendon on.
    pub winding: Winding,
}

/// One string of a tendon, routed on one chain: the tendon's only one, or one of the slips
/// a tendon that splits sends to several fingers.
#[derive(Debug, Clone, PartialEq)]
pub struct Slip {
    /// The slip's name (the tendon's own for a tendon that does not split).
    pub name: String,
    /// Index of the chain it acts on in [`Hand::chains`].
    pub chain: usize,
    /// Index among its chain's tendons (its routing is `chains[chain].model.tendons[local]`).
    pub local: usize,
    /// Its share of the whiffletree (the slips' weights sum to 1): the spool's string is
    /// `sum_s weight_s * path_s`, and slip `s` carries `weight_s` times the spool's tension.
    pub weight: f64,
    /// Global joints it crosses, proximal first.
    pub crossed: Vec<usize>,
    /// Global joints in the order the puppet solve flexes them.
    pub puppet_order: Vec<usize>,
    /// Body name of each path point as written in the file (empty for pulleys).
    pub point_bodies: Vec<String>,
}

/// A string of the hand: tendon `tendon`'s slip `slip` (slip 0 for a tendon that does not
/// split).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StringRef {
    /// Index in [`Hand::tendons`].
    pub tendon: usize,
    /// Index in that tendon's [`Tendon::slips`].
    pub slip: usize,
}

/// An elastic link between the excursions of two strings from the hand's rest pose (the
/// juncturae tendinum between the extensor slips): energy `k/2 * band(dl_a - dl_b)^2`,
/// `dl` a string's path length minus its length at [`Hand::rest_pose`], and
/// `band(d) = sign(d) * max(0, |d| - slack_mm)`. It pulls the string that lags along with
/// the one that moves: flexing one finger lengthens its extensor slip, and the link lengthens
/// the neighbour's, which flexes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// One string.
    pub a: StringRef,
    /// The other.
    pub b: StringRef,
    /// Its stiffness, in N/mm.
    pub stiffness_n_per_mm: f64,
    /// Excursion difference (mm) it takes up before it pulls.
    pub slack_mm: f64,
}

impl Link {
    /// The link's force (N) at an excursion difference `d_mm = dl_a - dl_b`: positive when
    /// it pulls `b` along `a`'s excursion.
    pub fn force_n(&self, d_mm: f64) -> f64 {
        self.stiffness_n_per_mm * d_mm.signum() * (d_mm.abs() - self.slack_mm).max(0.0)
    }
}

/// Chains that one solve must take together: joined by tendons that split over them or by
/// links (a single chain with a link between its own strings is a group too).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChainGroup {
    /// The chains, in hand order.
    pub chains: Vec<usize>,
    /// Every tendon acting on them, in hand order.
    pub tendons: Vec<usize>,
    /// The links between their strings (indices in [`Hand::links`]).
    pub links: Vec<usize>,
}

/// One tendon: its spool, limits and where it runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Tendon {
    /// The tendon's name, unique in the hand.
    pub name: String,
    /// The spool it is wound on.
    pub spool: Spool,
    /// The shortest length allowed, in mm.
    pub min_length_mm: f64,
    /// The longest length allowed, in mm.
    pub max_length_mm: f64,
    /// The highest tension allowed, in newtons.
    pub max_tension_n: f64,
    /// The tendon's elastic stiffness, in N/mm.
    pub stiffness_n_per_mm: f64,
    /// Index of the chain it acts on in [`Hand::chains`] (its first slip's, for a tendon
    /// that splits: see [`Tendon::slips`]).
    pub chain: usize,
    /// Index among its chain's tendons (of its first slip).
    pub local: usize,
    /// Global joints the tendon crosses (path: between its first and last moving point;
    /// pulleys: nonzero radius), proximal first; every slip's, for a tendon that splits.
    pub crossed: Vec<usize>,
    /// Global joints in the order the puppet solve flexes them (its first slip's).
    pub puppet_order: Vec<usize>,
    /// Body name of each path point as written in the file (empty for pulleys; its first
    /// slip's).
    pub point_bodies: Vec<String>,
    /// Its strings: one for a tendon that does not split (named as the tendon, weight 1),
    /// else one per slip, each on its own chain.
    pub slips: Vec<Slip>,
}

impl Tendon {
    /// Whether the tendon splits into slips to several chains.
    pub fn splits(&self) -> bool {
        self.slips.len() > 1
    }

    /// Whether one of its strings acts on `chain`.
    pub fn acts_on(&self, chain: usize) -> bool {
        self.slips.iter().any(|s| s.chain == chain)
    }

    /// Whether `length_mm` is within the tendon's length limits (NaN is not).
    pub fn within_length_limits(&self, length_mm: f64) -> bool {
        length_mm >= self.min_length_mm && length_mm <= self.max_length_mm
    }
}

/// A named pose (`open`, `fist`, ...): every joint of the hand, radians.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedPose {
    /// The pose's name.
    pub name: String,
    /// One angle per joint of the hand, in joint order.
    pub joints_rad: Vec<f64>,
}

/// A checked hand.
#[derive(Debug, Clone, PartialEq)]
pub struct Hand {
    /// The hand's name (also its calibration's file name).
    pub name: String,
    /// Fingers in file order, then the wrist if any.
    pub chains: Vec<Chain>,
    /// Every joint, in joint-vector order (chain by chain).
    pub joints: Vec<JointInfo>,
    /// Every tendon, in file order.
    pub tendons: Vec<Tendon>,
    /// The named poses, in file order.
    pub poses: Vec<NamedPose>,
    /// Chain index of the wrist.
    pub wrist: Option<usize>,
    /// The elastic links between strings, in file order.
    pub links: Vec<Link>,
    /// The coupled groups of chains (see [`ChainGroup`]); chains in none solve alone.
    pub groups: Vec<ChainGroup>,
}

impl Hand {
    /// Reads and checks a hand file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Hand, HandError> {
        let path = path.as_ref();
        let source = std::fs::read_to_string(path)
            .map_err(|source| HandError::Io { path: path.display().to_string(), source })?;
        Self::from_ron_str(&source)
    }

    /// Parses and checks a hand description.
    pub fn from_ron_str(source: &str) -> Result<Hand, HandError> {
        load::load(source)
    }

    /// The hand without finger dependence: every slip of a tendon that splits a tendon of
    /// its own (named as the slip, on the same spool, with the tendon's limits), and no
    /// links: the paper's model of independent muscles, to compare against. A model only
    /// (slips of one tendon share a servo ID), not a hand to drive.
    pub fn with_independent_slips(&self) -> Hand {
        let mut out = self.clone();
        out.tendons.clear();
        out.links.clear();
        out.groups.clear();
        let mut new_index = Vec::new();
        for t in &self.tendons {
            let mut ids = Vec::new();
            for slip in &t.slips {
                ids.push(out.tendons.len());
                let alone = Slip { weight: 1.0, name: slip.name.clone(), ..slip.clone() };
                out.tendons.push(Tendon {
                    name: slip.name.clone(),
                    chain: slip.chain,
                    local: slip.local,
                    crossed: slip.crossed.clone(),
                    puppet_order: slip.puppet_order.clone(),
                    point_bodies: slip.point_bodies.clone(),
                    slips: vec![alone],
                    ..t.clone()
                });
            }
            new_index.push(ids);
        }
        for c in &mut out.chains {
            c.group = None;
            for (local, t) in c.tendon_ids.iter_mut().enumerate() {
                *t = new_index[*t][c.tendon_slips[local]];
            }
            c.tendon_slips.iter_mut().for_each(|s| *s = 0);
        }
        out
    }

    /// How many joints the hand has.
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// How many tendons the hand has.
    pub fn tendon_count(&self) -> usize {
        self.tendons.len()
    }

    /// Global index of `chain.joint`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Index of the tendon named `name`.
    pub fn tendon_index(&self, name: &str) -> Option<usize> {
        self.tendons.iter().position(|t| t.name == name)
    }

    /// The string named `name`: a slip, or a tendon that does not split.
    pub fn string_named(&self, name: &str) -> Option<StringRef> {
        self.tendons.iter().enumerate().find_map(|(tendon, t)| {
            let slip = t.slips.iter().position(|s| s.name == name)?;
            Some(StringRef { tendon, slip })
        })
    }

    /// The slip behind a string.
    pub fn slip(&self, s: StringRef) -> &Slip {
        &self.tendons[s.tendon].slips[s.slip]
    }

    /// Whether two tendons act on a chain in common (a spool held or lost takes the pull off
    /// every tendon of its chains).
    pub fn share_a_chain(&self, a: usize, b: usize) -> bool {
        self.tendons[a].slips.iter().any(|s| self.tendons[b].acts_on(s.chain))
    }

    /// Index of the chain named `name`.
    pub fn chain_index(&self, name: &str) -> Option<usize> {
        self.chains.iter().position(|c| c.name == name)
    }

    /// The global joint range of a chain.
    pub fn chain_joints(&self, chain: usize) -> std::ops::Range<usize> {
        let c = &self.chains[chain];
        c.first_joint..c.first_joint + c.model.joint_count
    }

    /// Every joint at its rest angle, with couplings applied.
    pub fn rest_pose(&self) -> Vec<f64> {
        let mut q: Vec<f64> = self.joints.iter().map(|j| self.joint(j).rest_rad).collect();
        for (ci, c) in self.chains.iter().enumerate() {
            let r = self.chain_joints(ci);
            c.model.apply_coupling(&mut q[r]);
        }
        q
    }

    /// The joint model behind a global joint.
    pub fn joint(&self, info: &JointInfo) -> &Joint {
        &self.chains[info.chain].model.joints[info.local]
    }

    /// A named pose from the file.
    pub fn pose(&self, name: &str) -> Option<&[f64]> {
        self.poses.iter().find(|p| p.name == name).map(|p| p.joints_rad.as_slice())
    }

    /// A named pose from the file, or the error that names the poses it has.
    pub fn named_pose(&self, name: &str) -> Result<&[f64], PoseError> {
        self.pose(name).ok_or_else(|| PoseError::UnknownPose {
            hand: self.name.clone(),
            pose: name.to_string(),
            known: self.poses.iter().map(|p| p.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }

    /// The chain (a finger, the thumb, the wrist) named `name`, or the error that names the
    /// chains there are.
    pub fn chain_named(&self, name: &str) -> Result<usize, PoseError> {
        self.chain_index(name).ok_or_else(|| PoseError::UnknownChain {
            hand: self.name.clone(),
            chain: name.to_string(),
            known: self.chains.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }

    /// A pose from `(joint name, degrees)` pairs; unnamed joints at rest, couplings applied
    /// (a coupled follower may not be named). Checked against limits and constraints.
    pub fn pose_from_degrees(&self, joints_deg: &[(&str, f64)]) -> Result<Vec<f64>, PoseError> {
        self.pose_from_degrees_on(None, joints_deg)
    }

    /// As [`Hand::pose_from_degrees`], from the named pose `base` instead of the rest pose:
    /// the joints named override it, couplings are applied again and the whole pose checked.
    pub fn pose_from_degrees_on(
        &self,
        base: Option<&str>,
        joints_deg: &[(&str, f64)],
    ) -> Result<Vec<f64>, PoseError> {
        let start = match base {
            Some(name) => self.named_pose(name)?.to_vec(),
            None => self.rest_pose(),
        };
        let q = self.set_degrees(start, joints_deg)?;
        self.check_pose(&q)?;
        Ok(q)
    }

    /// Joint targets from `(joint name, degrees)` pairs, for a controller that clamps them to
    /// the limits itself: as [`Hand::pose_from_degrees`] (each joint known, named once and
    /// finite, no coupled follower), but not checked against the limits.
    pub fn targets_from_degrees(&self, joints_deg: &[(&str, f64)]) -> Result<Vec<f64>, PoseError> {
        self.set_degrees(self.rest_pose(), joints_deg)
    }

    /// `q` with the named joints set (each known, named once, finite, no coupled follower)
    /// and the couplings applied.
    fn set_degrees(&self, mut q: Vec<f64>, joints_deg: &[(&str, f64)]) -> Result<Vec<f64>, PoseError> {
        for (k, &(name, deg)) in joints_deg.iter().enumerate() {
            let Some(i) = self.joint_index(name) else {
                return Err(PoseError::UnknownJoint {
                    joint: name.to_string(),
                    known: self.joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", "),
                });
            };
            if joints_deg[..k].iter().any(|&(other, _)| other == name) {
                return Err(PoseError::GivenTwice { joint: name.to_string() });
            }
            if !deg.is_finite() {
                return Err(PoseError::NotFinite { joint: name.to_string(), value_deg: deg });
            }
            let info = &self.joints[i];
            if let Some(c) = self.chains[info.chain].model.coupling {
                if c.follower == info.local {
                    let leader = &self.joints[self.chains[info.chain].first_joint + c.leader].name;
                    return Err(PoseError::CoupledJoint { joint: name.to_string(), leader: leader.clone() });
                }
            }
            q[i] = deg.to_radians();
        }
        for (ci, c) in self.chains.iter().enumerate() {
            let r = self.chain_joints(ci);
            c.model.apply_coupling(&mut q[r]);
        }
        Ok(q)
    }

    /// Checks a full joint vector against joint limits, the abduction limit and couplings.
    pub fn check_pose(&self, q: &[f64]) -> Result<(), PoseError> {
        if q.len() != self.joints.len() {
            return Err(PoseError::WrongLength { expected: self.joints.len(), actual: q.len() });
        }
        const TOL: f64 = 1e-9;
        for (ci, c) in self.chains.iter().enumerate() {
            let r = self.chain_joints(ci);
            let qc = &q[r.clone()];
            for (local, &v) in qc.iter().enumerate() {
                let (lo, hi) = c.model.bounds(local, qc);
                if !(v >= lo - TOL && v <= hi + TOL) {
                    return Err(PoseError::OutOfLimits {
                        joint: self.joints[r.start + local].name.clone(),
                        value_deg: v.to_degrees(),
                        min_deg: lo.to_degrees(),
                        max_deg: hi.to_degrees(),
                    });
                }
            }
            if let Some(cp) = c.model.coupling {
                let expected = cp.ratio * qc[cp.leader];
                if (qc[cp.follower] - expected).abs() > 1e-9 {
                    return Err(PoseError::CouplingBroken {
                        joint: self.joints[r.start + cp.follower].name.clone(),
                        value_deg: qc[cp.follower].to_degrees(),
                        expected_deg: expected.to_degrees(),
                    });
                }
            }
        }
        Ok(())
    }
}

/// A joint vector that does not fit the hand.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// No pose of that name in the hand file.
    #[error("hand `{hand}` has no pose `{pose}` (poses: {known})")]
    UnknownPose {
        /// The hand's name.
        hand: String,
        /// The name asked for.
        pose: String,
        /// The hand's poses, comma-separated.
        known: String,
    },
    /// No chain (finger, thumb, wrist) of that name.
    #[error("hand `{hand}` has no finger `{chain}` (fingers: {known})")]
    UnknownChain {
        /// The hand's name.
        hand: String,
        /// The name asked for.
        chain: String,
        /// The hand's chains, comma-separated.
        known: String,
    },
    /// A joint name the hand does not have.
    #[error("no joint named `{joint}` (joints: {known})")]
    UnknownJoint {
        /// The name given.
        joint: String,
        /// The hand's joints, comma-separated.
        known: String,
    },
    /// A coupled joint set directly instead of through its leader.
    #[error("joint `{joint}` follows `{leader}` by a coupling; set `{leader}` instead")]
    CoupledJoint {
        /// The coupled joint.
        joint: String,
        /// The joint it follows.
        leader: String,
    },
    /// An angle outside the joint's limits.
    #[error("joint `{joint}` at {value_deg:.4} deg is outside [{min_deg:.4}, {max_deg:.4}] deg")]
    OutOfLimits {
        /// The joint's name.
        joint: String,
        /// The angle given, in degrees.
        value_deg: f64,
        /// Its lower limit, in degrees.
        min_deg: f64,
        /// Its upper limit, in degrees.
        max_deg: f64,
    },
    /// A coupled joint's angle that is not its leader's times the ratio.
    #[error("joint `{joint}` at {value_deg:.4} deg breaks its coupling (expected {expected_deg:.4} deg)")]
    CouplingBroken {
        /// The coupled joint.
        joint: String,
        /// The angle given, in degrees.
        value_deg: f64,
        /// The angle the coupling gives, in degrees.
        expected_deg: f64,
    },
    /// A joint vector of the wrong length.
    #[error("joint vector has {actual} values, the hand has {expected} joints")]
    WrongLength {
        /// The hand's joint count.
        expected: usize,
        /// The values given.
        actual: usize,
    },
    /// A joint given twice.
    #[error("joint `{joint}` is given twice")]
    GivenTwice {
        /// The joint's name.
        joint: String,
    },
    /// An angle that is not a finite number.
    #[error("joint `{joint}`: {value_deg} deg is not a finite angle")]
    NotFinite {
        /// The joint's name.
        joint: String,
        /// The value given, in degrees.
        value_deg: f64,
    },
}

impl ChainModel {
    /// Bounds of local joint `j` given the rest of the chain's pose (the abduction range
    /// depends on the flexion angle).
    #[inline]
    pub fn bounds(&self, j: usize, q: &[f64]) -> (f64, f64) {
        let joint = &self.joints[j];
        if let Some(a) = self.abduction_limit {
            if a.abduction == j {
                let s = self.abduction_scale(q[a.flexion]);
                return (joint.min_rad * s, joint.max_rad * s);
            }
        }
        (joint.min_rad, joint.max_rad)
    }

    /// `1 - k * clamp(flex, 0, flex_max) / flex_max`.
    #[inline]
    pub fn abduction_scale(&self, flex_rad: f64) -> f64 {
        match self.abduction_limit {
            Some(a) => {
                let flex_max = self.joints[a.flexion].max_rad;
                if flex_max <= 0.0 {
                    return 1.0;
                }
                1.0 - a.k * (flex_rad.clamp(0.0, flex_max) / flex_max)
            }
            None => 1.0,
        }
    }

    /// Sets a coupled follower from its leader.
    #[inline]
    pub fn apply_coupling(&self, q: &mut [f64]) {
        if let Some(c) = self.coupling {
            q[c.follower] = c.ratio * q[c.leader];
        }
    }

    /// Clamps a chain pose into its limits and constraints (flexion before the abduction it
    /// scales, couplings last).
    pub fn clamp(&self, q: &mut [f64]) {
        for j in 0..self.joint_count {
            let is_abd = self.abduction_limit.is_some_and(|a| a.abduction == j);
            if !is_abd {
                q[j] = q[j].clamp(self.joints[j].min_rad, self.joints[j].max_rad);
            }
        }
        if let Some(a) = self.abduction_limit {
            let (lo, hi) = self.bounds(a.abduction, q);
            q[a.abduction] = q[a.abduction].clamp(lo, hi);
        }
        if let Some(c) = self.coupling {
            let f = &self.joints[c.follower];
            let (lo, hi) = ordered(f.min_rad / c.ratio, f.max_rad / c.ratio);
            q[c.leader] = q[c.leader]
                .clamp(lo.max(self.joints[c.leader].min_rad), hi.min(self.joints[c.leader].max_rad));
            q[c.follower] = c.ratio * q[c.leader];
        }
    }

    /// Length of the chain from its base to the fingertip with all joints straight.
    pub fn reach_mm(&self) -> f64 {
        self.segments[..self.segment_count].iter().map(|s| s.length_mm).sum()
    }
}

fn ordered(a: f64, b: f64) -> (f64, f64) {
    if a <= b {
        (a, b)
    } else {
        (b, a)
    }
}

#[cfg(test)]
mod pose_tests;
#[cfg(test)]
pub(crate) mod tests;
