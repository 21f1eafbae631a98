//! The hand file as written on disk (RON). Strict: every struct denies unknown fields.
//! Angles are in degrees and lengths in millimetres here; loading converts and checks them.
//! The format is documented in `docs/hand-format.md`.

use serde::Deserialize;

use crate::spool::Winding;

/// A whole hand file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Hand")]
pub struct HandFile {
    /// The hand's name: letters, digits, `-`, `_`, `.` (its calibration is `calib/<name>.ron`).
    pub name: String,
    /// The fingers and the thumb, in order.
    pub fingers: Vec<FingerFile>,
    /// The wrist, if the hand has one.
    #[serde(default)]
    pub wrist: Option<WristFile>,
    /// Every tendon.
    pub tendons: Vec<TendonFile>,
    /// Elastic links between the excursions of two strings (juncturae tendinum).
    #[serde(default)]
    pub links: Vec<LinkFile>,
    /// Named poses (`open`, `fist`, ...).
    #[serde(default)]
    pub poses: Vec<PoseFile>,
}

/// Finger or thumb; informational (the chain's segments and joints say what it is).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
pub enum ChainKind {
    /// A finger.
    #[default]
    Finger,
    /// The thumb.
    Thumb,
    /// The wrist.
    Wrist,
}

/// A finger or the thumb: a chain of segments from its base.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Finger")]
pub struct FingerFile {
    /// The chain's name (`"index"`), the first part of its joints' and bodies' names.
    pub name: String,
    /// Finger or thumb (default finger).
    #[serde(default)]
    pub kind: ChainKind,
    /// Where the chain's base frame sits in the hand frame.
    pub base: TransformFile,
    /// The bones, proximal first.
    pub segments: Vec<SegmentFile>,
    /// The abduction range's dependence on flexion, if any.
    #[serde(default)]
    pub abduction_limit: Option<AbductionLimitFile>,
    /// A joint that follows another, if any.
    #[serde(default)]
    pub coupling: Option<CouplingFile>,
}

/// The optional wrist: a chain whose base is fixed in the forearm and whose last segment
/// carries the hand frame at its end.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Wrist")]
pub struct WristFile {
    /// Where the wrist's base frame sits in the forearm frame.
    pub base: TransformFile,
    /// The bones, proximal first.
    pub segments: Vec<SegmentFile>,
}

/// A rigid transform: rotate about z, then the new y, then the new x, then translate.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransformFile {
    /// The translation, in mm.
    pub translation_mm: (f64, f64, f64),
    /// The rotations about z, y and x, in degrees (default none).
    #[serde(default)]
    pub rotation_zyx_deg: (f64, f64, f64),
}

/// A bone. Its frame's +x runs along it; it ends `length_mm` down its +x.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Segment")]
pub struct SegmentFile {
    /// The bone's name, unique in its chain (body `chain.segment`).
    pub name: String,
    /// The bone's length, in mm.
    pub length_mm: f64,
    /// Joints at the segment's base, applied in order (the second axis is in the frame the
    /// first one has rotated).
    #[serde(default)]
    pub joints: Vec<JointFile>,
}

/// A revolute joint at a segment's base.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Joint")]
pub struct JointFile {
    /// The joint's name, unique in its chain (full name `chain.joint`).
    pub name: String,
    /// Rotation axis in the parent segment's frame (normalised on load).
    pub axis: (f64, f64, f64),
    /// (min, max) in degrees.
    pub limits_deg: (f64, f64),
    /// Passive stiffness about the rest angle, N·mm/rad.
    pub stiffness_nmm_per_rad: f64,
    /// The angle its spring rests at, in degrees (default 0).
    #[serde(default)]
    pub rest_deg: f64,
}

/// The abduction range shrinks as MCP flexion grows:
/// limits scaled by `1 - k * clamp(flex, 0, flex_max) / flex_max`, `flex_max` the flexion
/// joint's upper limit.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AbductionLimitFile {
    /// The abduction joint's name in the chain (`"mcp_abd"`).
    pub abduction: String,
    /// The flexion joint's name in the chain (`"mcp_flex"`).
    pub flexion: String,
    /// How much of the abduction range is lost at full flexion (0 to 1).
    pub k: f64,
}

/// `follower = ratio * leader` (e.g. DIP = 2/3 PIP).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingFile {
    /// The coupled joint's name in the chain.
    pub follower: String,
    /// The name of the joint it follows in the chain.
    pub leader: String,
    /// How far the follower turns per degree of the leader.
    pub ratio: f64,
}

/// A tendon: its spool, limits and routing.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Tendon")]
pub struct TendonFile {
    /// The tendon's name, unique in the hand.
    pub name: String,
    /// The spool it is wound on.
    pub spool: SpoolFile,
    /// (min, max) path length in mm the controller may command.
    pub length_limits_mm: (f64, f64),
    /// The highest tension allowed, in newtons.
    pub max_tension_n: f64,
    /// One-sided spring: tension = stiffness * max(0, path length - available string).
    pub stiffness_n_per_mm: f64,
    /// Where it runs across the joints: one routing, or `Slips` to several fingers.
    pub routing: RoutingFile,
    /// Joints (full names) flexed one at a time by the puppet solve; default: the joints it
    /// crosses, distal first. With slips each slip gives its own.
    #[serde(default)]
    pub puppet_order: Vec<String>,
}

/// The spool a tendon is wound on.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpoolFile {
    /// The ID of the servo turning it (unique in the hand).
    pub servo_id: u8,
    /// Its radius, in mm.
    pub radius_mm: f64,
    /// Which servo rotation winds the tendon on; written by name (`Positive`, `Negative`),
    /// where calibration files write it as `1` or `-1`.
    #[serde(with = "WindingByName")]
    pub winding: Winding,
}

/// [`Winding`] as the hand file writes it: by the variant's name.
#[derive(Deserialize)]
#[serde(remote = "Winding", rename = "Winding")]
enum WindingByName {
    Positive,
    Negative,
}

/// How a tendon runs across its joints.
#[derive(Debug, Clone, Deserialize)]
pub enum RoutingFile {
    /// Straight segments between points fixed in bodies, origin first, insertion last.
    Path(PathFile),
    /// Pulleys of fixed signed radius per joint: `l = length_at_zero_mm - sum r_j q_j`.
    Pulleys(PulleysFile),
    /// One spool, several strings through a whiffletree: each slip a routing of its own
    /// onto its own chain; the spool's string is the weighted mean of the slips' paths and
    /// every slip carries its weight's share of the spool's tension.
    Slips(Vec<SlipFile>),
}

/// One slip of a tendon that splits: a string to one chain.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Slip")]
pub struct SlipFile {
    /// The slip's name, unique among tendons and slips (links and errors name it).
    pub name: String,
    /// The slip's share of the whiffletree (its lever, relative to the others'); all slips
    /// of a tendon give one or none (then equal shares). Normalised to sum 1 on load.
    #[serde(default)]
    pub weight: Option<f64>,
    /// Where the slip runs: `Path` or `Pulleys`.
    pub routing: RoutingFile,
    /// As the tendon's `puppet_order`, for this slip's joints.
    #[serde(default)]
    pub puppet_order: Vec<String>,
}

/// A spring between the excursions of two strings (tendons or slips, by name) from the hand's
/// rest pose: energy `k/2 * band(dl_a - dl_b)^2`, `band(d) = sign(d) max(0, |d| - slack_mm)`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Link")]
pub struct LinkFile {
    /// The two strings it joins (a tendon's name for a tendon that does not split).
    pub between: (String, String),
    /// Its stiffness, in N/mm.
    pub stiffness_n_per_mm: f64,
    /// Difference in excursion (mm) either way it takes before it pulls; default 0.
    #[serde(default)]
    pub slack_mm: f64,
}

/// A tendon path through points on bodies.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathFile {
    /// When set, the muscle lies far from the first point in this direction (in the first
    /// point's body frame, which must be fixed): the first segment's length is measured as
    /// the projection of the second point onto the line, `(p2 - p1) . (-toward)`.
    #[serde(default)]
    pub muscle_toward: Option<(f64, f64, f64)>,
    /// The path's points, origin first, insertion last.
    pub points: Vec<PointFile>,
}

/// A tendon path point on a body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Point")]
pub struct PointFile {
    /// `palm`, `forearm` (with a wrist) or `finger.segment`.
    pub body: String,
    /// The point in the body's frame, in mm.
    pub at_mm: (f64, f64, f64),
}

/// A tendon routed over pulleys of fixed radius.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PulleysFile {
    /// The tendon's length with every joint at zero, in mm.
    pub length_at_zero_mm: f64,
    /// (joint full name, signed radius mm); positive: flexing the joint shortens the path.
    pub radii_mm: Vec<(String, f64)>,
}

/// A named pose.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, rename = "Pose")]
pub struct PoseFile {
    /// The pose's name.
    pub name: String,
    /// (joint full name, degrees); unnamed joints stay at rest.
    pub joints_deg: Vec<(String, f64)>,
}
