//! From the hand file's text to a checked [`Hand`], in steps taken in file order:
//!
//! 1. [`parse`]: the RON text into a [`HandFile`] (syntax, unknown fields), then
//!    [`check_name`] (the hand name is a file name).
//! 2. [`build_chains`]: fingers, then the wrist; per chain [`check_chain`] (base, name,
//!    segment count) and [`build_chain`] (segments and joints, degrees to radians).
//! 3. [`constrain`]: each finger's abduction limit and coupling, joint names resolved in the
//!    finger.
//! 4. [`Bodies::of`]: every body a tendon point may name, fixed in the hand or moving.
//! 5. [`build_tendon`]: per tendon its numbers, its strings ([`strings_of`]: the tendon, or
//!    its slips) each resolved onto one chain ([`path_routing`], [`pulley_routing`]), then
//!    [`attach`] and [`puppet_order`].
//! 6. [`check_string_names`], [`build_link`] per link, [`group_chains`]: the chains that
//!    split tendons and links couple, solved together.
//! 7. [`build_pose`]: the named poses, checked against the finished hand.
//!
//! Every inconsistency is reported with its place: serde keeps no spans, so [`Places`] finds
//! the nth occurrence of a name, counting the names in the order the steps meet them.

use std::collections::{BTreeSet, HashMap};

use glam::{DAffine3, DQuat, DVec3, EulerRot};

use super::error::{FilePos, HandError, Locator};
use super::file::{
    AbductionLimitFile, ChainKind, CouplingFile, FingerFile, HandFile, JointFile, LinkFile, PathFile,
    PoseFile, PulleysFile, RoutingFile, SegmentFile, TendonFile, TransformFile,
};
use super::ranges::{self, PhysicalRange};
use super::{
    AbductionLimit, Chain, ChainGroup, ChainModel, Coupling, Hand, Joint, JointInfo, Link, NamedPose,
    PathPoint, Routing, Segment, Slip, Spool, Tendon, MAX_GROUP_CHAINS, MAX_GROUP_TENDONS, MAX_JOINTS,
    MAX_POINTS, MAX_SEGMENTS, MAX_SLIPS, MAX_TENDONS,
};
use crate::ron_file::{self, Optionals};

pub(super) fn load(source: &str) -> Result<Hand, HandError> {
    let file = parse(source)?;
    let mut places = Places::new(source);
    check_name(&file.name, &places)?;
    let mut built = build_chains(&chain_specs(&file), &mut places)?;
    constrain(&file.fingers, &mut built, &places)?;
    let wrist = file.wrist.as_ref().map(|_| built.chains.len() - 1);
    let bodies = Bodies::of(&built.chains, wrist.is_some());
    let mut tendons: Vec<Tendon> = Vec::new();
    for tf in &file.tendons {
        let tendon = build_tendon(tf, &tendons, &bodies, wrist, &mut built, &mut places)?;
        tendons.push(tendon);
    }
    check_string_names(&tendons, &places)?;
    let Chains { chains, joints, .. } = built;
    let mut hand = Hand {
        name: file.name.clone(),
        chains,
        joints,
        tendons,
        poses: Vec::new(),
        wrist,
        links: Vec::new(),
        groups: Vec::new(),
    };
    for lf in &file.links {
        let link = build_link(lf, &hand, &mut places)?;
        hand.links.push(link);
    }
    group_chains(&mut hand, &places)?;
    for pf in &file.poses {
        let pose = build_pose(pf, &hand, &mut places)?;
        hand.poses.push(pose);
    }
    Ok(hand)
}

// ---- Step 1: the text ----

/// The RON text as a [`HandFile`].
fn parse(source: &str) -> Result<HandFile, HandError> {
    // Optional fields may be written bare (`muscle_toward: (-1.0, 0.0, 0.0)`) or as `Some(..)`.
    ron_file::parse(source, Optionals::Bare)
        .map_err(|e| HandError::Parse { at: FilePos { line: e.line, column: e.column }, message: e.message })
}

/// The default calibration is `calib/<name>.ron`: the name must stay inside `calib/`.
fn check_name(name: &str, places: &Places) -> Result<(), HandError> {
    if ranges::is_safe_file_name(name) {
        Ok(())
    } else {
        Err(HandError::UnsafeName { at: places.first("name", name), name: name.to_string() })
    }
}

// ---- Step 2: chains, segments, joints ----

/// A chain as the file gives it: a finger (or the thumb) or the wrist.
struct ChainSpec<'f> {
    name: &'f str,
    kind: ChainKind,
    base: &'f TransformFile,
    segments: &'f [SegmentFile],
}

/// Fingers in file order, then the wrist.
fn chain_specs(file: &HandFile) -> Vec<ChainSpec<'_>> {
    let fingers = file.fingers.iter().map(|f| ChainSpec {
        name: &f.name,
        kind: f.kind,
        base: &f.base,
        segments: &f.segments,
    });
    let wrist = file.wrist.iter().map(|w| ChainSpec {
        name: "wrist",
        kind: ChainKind::Wrist,
        base: &w.base,
        segments: &w.segments,
    });
    fingers.chain(wrist).collect()
}

/// The chains built so far, the hand-wide joints, and where each chain is named.
struct Chains {
    chains: Vec<Chain>,
    joints: Vec<JointInfo>,
    at: Vec<FilePos>,
}

fn build_chains(specs: &[ChainSpec], places: &mut Places) -> Result<Chains, HandError> {
    let mut built = Chains { chains: Vec::new(), joints: Vec::new(), at: Vec::new() };
    for (ci, spec) in specs.iter().enumerate() {
        let at = if spec.kind == ChainKind::Wrist {
            places.next("", "wrist")
        } else {
            places.next("name", spec.name)
        };
        check_chain(spec, at, &built.chains)?;
        let chain = build_chain(ci, spec, &mut built.joints, places)?;
        built.chains.push(chain);
        built.at.push(at);
    }
    Ok(built)
}

/// A chain's base, its name (not reserved, no `.`, not taken by an `earlier` chain) and its
/// segment count.
fn check_chain(spec: &ChainSpec, at: FilePos, earlier: &[Chain]) -> Result<(), HandError> {
    let name = spec.name;
    in_range3(ranges::COORDINATE_MM, at, name, "base.translation_mm", spec.base.translation_mm)?;
    in_range3(ranges::BASE_ROTATION_DEG, at, name, "base.rotation_zyx_deg", spec.base.rotation_zyx_deg)?;
    if spec.kind != ChainKind::Wrist && ["palm", "forearm", "wrist"].contains(&name) {
        return Err(invalid(at, name, "is a reserved name (palm, forearm, wrist)"));
    }
    if name.contains('.') || name.is_empty() {
        return Err(invalid(at, name, "chain names must be non-empty and contain no '.'"));
    }
    if earlier.iter().any(|c| c.name == name) {
        return Err(HandError::DuplicateName { at, what: "finger", name: name.to_string() });
    }
    let count = spec.segments.len();
    if count == 0 || count > MAX_SEGMENTS {
        return Err(invalid(at, name, format!("needs 1 to {MAX_SEGMENTS} segments, has {count}")));
    }
    Ok(())
}

/// Chain `ci`'s segments and joints; its joints join the hand-wide `joints`.
fn build_chain(
    ci: usize,
    spec: &ChainSpec,
    joints: &mut Vec<JointInfo>,
    places: &mut Places,
) -> Result<Chain, HandError> {
    let mut model = empty_model(transform(spec.base), spec.segments.len());
    let first_joint = joints.len();
    let mut segment_names: Vec<String> = Vec::new();
    for (si, seg) in spec.segments.iter().enumerate() {
        let at = places.next("name", &seg.name);
        if segment_names.contains(&seg.name) {
            let name = format!("{}.{}", spec.name, seg.name);
            return Err(HandError::DuplicateName { at, what: "segment", name });
        }
        in_range(ranges::SEGMENT_LENGTH_MM, at, &seg.name, "length_mm", seg.length_mm)?;
        model.segments[si] = Segment {
            length_mm: seg.length_mm,
            first_joint: model.joint_count,
            joint_count: seg.joints.len(),
        };
        for jf in &seg.joints {
            let at = places.next("name", &jf.name);
            let full = format!("{}.{}", spec.name, jf.name);
            if joints.iter().any(|j| j.name == full) {
                return Err(HandError::DuplicateName { at, what: "joint", name: full });
            }
            if model.joint_count == MAX_JOINTS {
                return Err(invalid(at, &full, format!("a chain has at most {MAX_JOINTS} joints")));
            }
            model.joints[model.joint_count] = build_joint(jf, si, at, &full)?;
            joints.push(JointInfo { name: full, chain: ci, local: model.joint_count });
            model.joint_count += 1;
        }
        segment_names.push(seg.name.clone());
    }
    Ok(Chain {
        name: spec.name.to_string(),
        kind: spec.kind,
        segment_names,
        first_joint,
        tendon_ids: Vec::new(),
        tendon_slips: Vec::new(),
        group: None,
        model,
    })
}

/// A chain model with its base and segment count, before its segments, joints, tendons and
/// constraints are filled in.
fn empty_model(parent_from_base: DAffine3, segment_count: usize) -> ChainModel {
    let joint = Joint {
        axis: DVec3::Y,
        segment: 0,
        min_rad: 0.0,
        max_rad: 0.0,
        stiffness_nmm_per_rad: 0.0,
        rest_rad: 0.0,
    };
    ChainModel {
        parent_from_base,
        segments: [Segment::default(); MAX_SEGMENTS],
        segment_count,
        joints: [joint; MAX_JOINTS],
        joint_count: 0,
        tendons: [Routing::Pulleys { length_at_zero_mm: 0.0, radius_mm: [0.0; MAX_JOINTS] }; MAX_TENDONS],
        tendon_stiffness_n_per_mm: [0.0; MAX_TENDONS],
        tendon_count: 0,
        abduction_limit: None,
        coupling: None,
    }
}

/// The joint `full` (`chain.joint`) on local segment `segment`: its axis, limits, stiffness
/// and rest angle checked, in radians.
fn build_joint(jf: &JointFile, segment: usize, at: FilePos, full: &str) -> Result<Joint, HandError> {
    let Some(axis) = direction(jf.axis) else {
        return Err(invalid(at, full, format!("axis {:?} must be finite and nonzero", jf.axis)));
    };
    let (min_deg, max_deg) = jf.limits_deg;
    in_range(ranges::JOINT_ANGLE_DEG, at, full, "limits_deg", min_deg)?;
    in_range(ranges::JOINT_ANGLE_DEG, at, full, "limits_deg", max_deg)?;
    if min_deg > max_deg {
        return Err(HandError::LimitInverted { at, joint: full.to_string(), min_deg, max_deg });
    }
    let stiffness = jf.stiffness_nmm_per_rad;
    in_range(ranges::JOINT_STIFFNESS_NMM_PER_RAD, at, full, "stiffness_nmm_per_rad", stiffness)?;
    if !(jf.rest_deg >= min_deg && jf.rest_deg <= max_deg) {
        let problem = format!("rest angle {} deg is outside [{min_deg}, {max_deg}] deg", jf.rest_deg);
        return Err(invalid(at, full, problem));
    }
    Ok(Joint {
        axis,
        segment,
        min_rad: min_deg.to_radians(),
        max_rad: max_deg.to_radians(),
        stiffness_nmm_per_rad: stiffness,
        rest_rad: jf.rest_deg.to_radians(),
    })
}

// ---- Step 3: constraints (fingers only; the wrist has none) ----

fn constrain(fingers: &[FingerFile], built: &mut Chains, places: &Places) -> Result<(), HandError> {
    let Chains { chains, joints, at } = built;
    for (ci, f) in fingers.iter().enumerate() {
        let first_joint = chains[ci].first_joint;
        let finger = Finger { name: &f.name, chain: ci, first_joint, joints, at: at[ci], places };
        let model = &mut chains[ci].model;
        if let Some(a) = &f.abduction_limit {
            model.abduction_limit = Some(finger.abduction_limit(a)?);
        }
        if let Some(c) = &f.coupling {
            model.coupling = Some(finger.coupling(c, model)?);
        }
    }
    Ok(())
}

/// A finger as its constraints see it: joints by short name (`mcp_flex`), errors at `at`.
struct Finger<'a> {
    name: &'a str,
    chain: usize,
    first_joint: usize,
    joints: &'a [JointInfo],
    at: FilePos,
    places: &'a Places<'a>,
}

impl Finger<'_> {
    /// The local index of the finger's joint `short`.
    fn local(&self, short: &str) -> Result<usize, HandError> {
        let full = format!("{}.{short}", self.name);
        let global = self.joints.iter().position(|j| j.name == full);
        global.map(|g| g - self.first_joint).ok_or_else(|| HandError::UnknownJoint {
            at: self.places.first("", short),
            owner: self.name.to_string(),
            joint: short.to_string(),
            known: joint_list(self.joints, self.chain),
        })
    }

    /// Two distinct joints, `k` in [0, 1].
    fn abduction_limit(&self, a: &AbductionLimitFile) -> Result<AbductionLimit, HandError> {
        let abduction = self.local(&a.abduction)?;
        let flexion = self.local(&a.flexion)?;
        if !(0.0..=1.0).contains(&a.k) || abduction == flexion {
            let problem = format!("abduction limit k = {} must be in [0, 1], joints distinct", a.k);
            return Err(invalid(self.at, self.name, problem));
        }
        Ok(AbductionLimit { abduction, flexion, k: a.k })
    }

    /// Two distinct joints whose ranges overlap under the ratio, the follower not in the
    /// abduction limit already in `model`.
    fn coupling(&self, c: &CouplingFile, model: &ChainModel) -> Result<Coupling, HandError> {
        let follower = self.local(&c.follower)?;
        let leader = self.local(&c.leader)?;
        let refuse = |problem: &str| Err(invalid(self.at, self.name, problem));
        in_range(ranges::COUPLING_RATIO, self.at, self.name, "coupling.ratio", c.ratio)?;
        if follower == leader {
            return refuse("a coupling needs two distinct joints");
        }
        let (f, l) = (&model.joints[follower], &model.joints[leader]);
        let (fl, fh) = (f.min_rad / c.ratio, f.max_rad / c.ratio);
        if fl.max(l.min_rad) > fh.min(l.max_rad) {
            return refuse("the coupled joints' ranges do not overlap");
        }
        if model.abduction_limit.is_some_and(|a| [a.abduction, a.flexion].contains(&follower)) {
            return refuse("a coupled follower cannot be in the abduction limit");
        }
        Ok(Coupling { follower, leader, ratio: c.ratio })
    }
}

// ---- Step 4: bodies ----

/// Where a body is, for resolving tendon points.
#[derive(Clone, Copy, Debug)]
enum Body {
    /// Fixed in the hand frame: `hand_from_body`.
    Hand(DAffine3),
    /// The forearm frame (only with a wrist).
    Forearm,
    /// A segment that moves with its chain's joints.
    Moving { chain: usize, segment: usize },
}

/// The bodies tendon points may name: `palm`, `forearm` (with a wrist) and every
/// `chain.segment`; a finger's segments before its first joint are fixed in the hand.
struct Bodies(Vec<(String, Body)>);

impl Bodies {
    fn of(chains: &[Chain], has_wrist: bool) -> Bodies {
        let mut bodies = vec![("palm".to_string(), Body::Hand(DAffine3::IDENTITY))];
        if has_wrist {
            bodies.push(("forearm".to_string(), Body::Forearm));
        }
        for (ci, c) in chains.iter().enumerate() {
            let mut offset_mm = 0.0;
            let mut fixed = c.kind != ChainKind::Wrist;
            for (si, sname) in c.segment_names.iter().enumerate() {
                let seg = &c.model.segments[si];
                fixed &= seg.joint_count == 0;
                let body = if fixed {
                    Body::Hand(c.model.parent_from_base * DAffine3::from_translation(DVec3::X * offset_mm))
                } else {
                    Body::Moving { chain: ci, segment: si }
                };
                bodies.push((format!("{}.{sname}", c.name), body));
                offset_mm += seg.length_mm;
            }
        }
        Bodies(bodies)
    }

    fn find(&self, name: &str) -> Option<Body> {
        self.0.iter().find(|b| b.0 == name).map(|b| b.1)
    }

    /// Every body's name, for an error.
    fn known(&self) -> String {
        self.0.iter().map(|b| b.0.as_str()).collect::<Vec<_>>().join(", ")
    }
}

// ---- Step 5: tendons ----

/// Tendon `tf` (named after the `earlier` ones), each of its strings routed onto its chain
/// in `built`.
fn build_tendon(
    tf: &TendonFile,
    earlier: &[Tendon],
    bodies: &Bodies,
    wrist: Option<usize>,
    built: &mut Chains,
    places: &mut Places,
) -> Result<Tendon, HandError> {
    let at = places.next("name", &tf.name);
    if earlier.iter().any(|t| t.name == tf.name) {
        return Err(HandError::DuplicateName { at, what: "tendon", name: tf.name.clone() });
    }
    check_tendon_numbers(tf, at)?;
    let strings = strings_of(tf, at, places)?;
    let global = earlier.len();
    let mut slips: Vec<Slip> = Vec::new();
    for (slip_index, (sf, weight, sat)) in strings.iter().enumerate() {
        let routed = match &sf.routing {
            RoutingFile::Path(p) => path_routing(sf, p, *sat, bodies, wrist, &built.chains, places)?,
            RoutingFile::Pulleys(p) => pulley_routing(sf, p, *sat, &built.chains, &built.joints, places)?,
            RoutingFile::Slips(_) => return Err(invalid(*sat, &sf.name, "a slip cannot split again")),
        };
        if routed.crossed_local.is_empty() {
            return Err(HandError::CrossesNoJoint { at: *sat, tendon: sf.name.clone() });
        }
        if slips.iter().any(|s| s.chain == routed.chain) {
            let problem =
                format!("two slips of `{}` on chain `{}`", tf.name, built.chains[routed.chain].name);
            return Err(invalid(*sat, &sf.name, problem));
        }
        let chain = &mut built.chains[routed.chain];
        let local = attach(sf, &routed, global, slip_index, chain, *sat)?;
        let crossed: Vec<usize> = routed.crossed_local.iter().map(|&j| chain.first_joint + j).collect();
        let puppet_order = puppet_order(sf, &crossed, &built.joints, places)?;
        slips.push(Slip {
            name: sf.name.clone(),
            chain: routed.chain,
            local,
            weight: *weight,
            crossed,
            puppet_order,
            point_bodies: routed.point_bodies,
        });
    }
    let (min_length_mm, max_length_mm) = tf.length_limits_mm;
    let first = &slips[0];
    Ok(Tendon {
        name: tf.name.clone(),
        spool: Spool {
            servo_id: tf.spool.servo_id,
            radius_mm: tf.spool.radius_mm,
            winding: tf.spool.winding,
        },
        min_length_mm,
        max_length_mm,
        max_tension_n: tf.max_tension_n,
        stiffness_n_per_mm: tf.stiffness_n_per_mm,
        chain: first.chain,
        local: first.local,
        crossed: slips.iter().flat_map(|s| s.crossed.iter().copied()).collect(),
        puppet_order: first.puppet_order.clone(),
        point_bodies: first.point_bodies.clone(),
        slips,
    })
}

/// A tendon's strings as tendons of their own (a slip's name, routing and puppet order in
/// the tendon's numbers), with their normalised weights and where each is named: the tendon
/// itself at weight 1, or its slips.
fn strings_of(
    tf: &TendonFile,
    at: FilePos,
    places: &mut Places,
) -> Result<Vec<(TendonFile, f64, FilePos)>, HandError> {
    let RoutingFile::Slips(slips) = &tf.routing else {
        return Ok(vec![(tf.clone(), 1.0, at)]);
    };
    if slips.len() < 2 || slips.len() > MAX_SLIPS {
        return Err(invalid(at, &tf.name, format!("a tendon that splits has 2 to {MAX_SLIPS} slips")));
    }
    if !tf.puppet_order.is_empty() {
        return Err(invalid(at, &tf.name, "a tendon that splits gives each slip its own puppet_order"));
    }
    let given = slips.iter().filter(|s| s.weight.is_some()).count();
    if given != 0 && given != slips.len() {
        return Err(invalid(at, &tf.name, "give every slip a weight, or none (equal shares)"));
    }
    let mut out = Vec::new();
    for sf in slips {
        let sat = places.next("name", &sf.name);
        if sf.name == tf.name || out.iter().any(|(o, _, _): &(TendonFile, f64, FilePos)| o.name == sf.name) {
            return Err(HandError::DuplicateName { at: sat, what: "slip", name: sf.name.clone() });
        }
        let weight = sf.weight.unwrap_or(1.0);
        in_range(ranges::SLIP_WEIGHT, sat, &sf.name, "weight", weight)?;
        let string = TendonFile {
            name: sf.name.clone(),
            routing: sf.routing.clone(),
            puppet_order: sf.puppet_order.clone(),
            ..tf.clone()
        };
        out.push((string, weight, sat));
    }
    let total: f64 = out.iter().map(|s| s.1).sum();
    for s in &mut out {
        s.1 /= total;
    }
    Ok(out)
}

/// The tendon's length limits, tension limit, stiffness and spool.
fn check_tendon_numbers(tf: &TendonFile, at: FilePos) -> Result<(), HandError> {
    let name = &tf.name;
    let (min_mm, max_mm) = tf.length_limits_mm;
    in_range(ranges::TENDON_LENGTH_MM, at, name, "length_limits_mm", min_mm)?;
    in_range(ranges::TENDON_LENGTH_MM, at, name, "length_limits_mm", max_mm)?;
    if min_mm > max_mm {
        return Err(HandError::LengthLimitInverted { at, tendon: name.clone(), min_mm, max_mm });
    }
    in_range(ranges::TENSION_LIMIT_N, at, name, "max_tension_n", tf.max_tension_n)?;
    in_range(ranges::TENDON_STIFFNESS_N_PER_MM, at, name, "stiffness_n_per_mm", tf.stiffness_n_per_mm)?;
    in_range(ranges::SPOOL_RADIUS_MM, at, name, "spool.radius_mm", tf.spool.radius_mm)?;
    let max_id = crate::dynamixel::packet::MAX_ID;
    if tf.spool.servo_id > max_id {
        return Err(invalid(at, name, format!("servo ID {} is above {max_id}", tf.spool.servo_id)));
    }
    Ok(())
}

/// A tendon's routing resolved onto the one chain whose joints it crosses.
#[derive(Debug)]
struct Routed {
    chain: usize,
    routing: Routing,
    /// Local joints crossed, proximal first.
    crossed_local: Vec<usize>,
    /// Body name of each path point as written (empty for pulleys).
    point_bodies: Vec<String>,
}

/// A path point with its body found.
struct ResolvedPoint {
    body: Body,
    point_mm: DVec3,
    at: FilePos,
}

/// A path routing (tendon named at `at`): points into the chain's frames.
fn path_routing(
    tf: &TendonFile,
    p: &PathFile,
    at: FilePos,
    bodies: &Bodies,
    wrist: Option<usize>,
    chains: &[Chain],
    places: &mut Places,
) -> Result<Routed, HandError> {
    let resolved = resolve_points(tf, p, bodies, places)?;
    if resolved.len() < 2 || resolved.len() > MAX_POINTS {
        return Err(invalid(at, &tf.name, format!("a path needs 2 to {MAX_POINTS} points")));
    }
    let ci = path_chain(tf, &resolved, at, wrist, chains)?;
    let m = &chains[ci].model;
    let (points, base_from_first_body) = points_in_chain(m, &resolved, Some(ci) == wrist);
    let muscle_toward = match p.muscle_toward {
        None => None,
        Some(d) => Some(muscle_direction(tf, d, base_from_first_body, resolved[0].at, at)?),
    };
    Ok(Routed {
        chain: ci,
        routing: Routing::Path { points, count: resolved.len(), muscle_toward },
        crossed_local: crossed_by_path(m, &points[..resolved.len()]),
        point_bodies: p.points.iter().map(|pt| pt.body.clone()).collect(),
    })
}

/// Each point's body by name, its coordinates in range.
fn resolve_points(
    tf: &TendonFile,
    p: &PathFile,
    bodies: &Bodies,
    places: &mut Places,
) -> Result<Vec<ResolvedPoint>, HandError> {
    let mut resolved = Vec::new();
    for pt in &p.points {
        let at = places.next("body", &pt.body);
        let Some(body) = bodies.find(&pt.body) else {
            return Err(HandError::UnknownBody {
                at,
                tendon: tf.name.clone(),
                body: pt.body.clone(),
                known: bodies.known(),
            });
        };
        in_range3(ranges::COORDINATE_MM, at, &tf.name, "at_mm", pt.at_mm)?;
        resolved.push(ResolvedPoint { body, point_mm: DVec3::from(pt.at_mm), at });
    }
    Ok(resolved)
}

/// The one chain a path's moving points ride on (the forearm moves with the wrist).
fn path_chain(
    tf: &TendonFile,
    resolved: &[ResolvedPoint],
    at: FilePos,
    wrist: Option<usize>,
    chains: &[Chain],
) -> Result<usize, HandError> {
    let mut movers: BTreeSet<usize> = BTreeSet::new();
    for point in resolved {
        match point.body {
            Body::Moving { chain, .. } => {
                movers.insert(chain);
            }
            Body::Forearm => movers.extend(wrist),
            Body::Hand(_) => {}
        }
    }
    if movers.len() > 1 {
        let names: Vec<&str> = movers.iter().map(|&c| chains[c].name.as_str()).collect();
        return Err(HandError::CouplesChains { at, tendon: tf.name.clone(), chains: names.join(", ") });
    }
    movers.first().copied().ok_or_else(|| HandError::CrossesNoJoint { at, tendon: tf.name.clone() })
}

/// The points in chain `m`'s frames (segment frames, or its base frame for fixed points), and
/// the chain base frame from the first point's body when that body is fixed.
fn points_in_chain(
    m: &ChainModel,
    resolved: &[ResolvedPoint],
    is_wrist: bool,
) -> ([PathPoint; MAX_POINTS], Option<DAffine3>) {
    let base_from_parent = m.parent_from_base.inverse();
    let last = m.segment_count - 1;
    let mut points = [PathPoint::default(); MAX_POINTS];
    let mut base_from_first_body = None;
    for (k, point) in resolved.iter().enumerate() {
        let p = point.point_mm;
        let (in_chain, base_from_body) = match point.body {
            Body::Moving { segment, .. } => (PathPoint { segment: Some(segment), point_mm: p }, None),
            Body::Forearm => {
                // Forearm coordinates; the wrist chain's parent is the forearm.
                let base_from_body = base_from_parent;
                (
                    PathPoint { segment: None, point_mm: base_from_body.transform_point3(p) },
                    Some(base_from_body),
                )
            }
            Body::Hand(hand_from_body) if is_wrist => {
                // The hand frame rides at the end of the wrist's last segment.
                let seg_from_body =
                    DAffine3::from_translation(DVec3::X * m.segments[last].length_mm) * hand_from_body;
                (PathPoint { segment: Some(last), point_mm: seg_from_body.transform_point3(p) }, None)
            }
            Body::Hand(hand_from_body) => {
                let base_from_body = base_from_parent * hand_from_body;
                (
                    PathPoint { segment: None, point_mm: base_from_body.transform_point3(p) },
                    Some(base_from_body),
                )
            }
        };
        if k == 0 {
            base_from_first_body = base_from_body;
        }
        points[k] = in_chain;
    }
    (points, base_from_first_body)
}

/// `muscle_toward` (in the first point's body frame, which must be fixed: `first_at`) as a
/// unit vector in the chain base frame.
fn muscle_direction(
    tf: &TendonFile,
    toward: (f64, f64, f64),
    base_from_first_body: Option<DAffine3>,
    first_at: FilePos,
    at: FilePos,
) -> Result<DVec3, HandError> {
    let Some(base_from_body) = base_from_first_body else {
        return Err(invalid(first_at, &tf.name, "muscle_toward needs the first point on a fixed body"));
    };
    let Some(v) = direction(toward) else {
        return Err(invalid(at, &tf.name, "muscle_toward must be finite and nonzero"));
    };
    Ok(base_from_body.transform_vector3(v).normalize())
}

/// The local joints a path crosses: those on segments after its most proximal point and up
/// to its most distal one (a fixed point counts as before every segment).
fn crossed_by_path(m: &ChainModel, points: &[PathPoint]) -> Vec<usize> {
    let seg_index = |pp: &PathPoint| pp.segment.map_or(-1, |s| s as i64);
    let lo = points.iter().map(seg_index).min().unwrap_or(-1);
    let hi = points.iter().map(seg_index).max().unwrap_or(-1);
    (0..m.joint_count)
        .filter(|&j| {
            let s = m.joints[j].segment as i64;
            lo < s && s <= hi
        })
        .collect()
}

/// A pulley routing (tendon named at `at`): radii by full joint name, all in one chain.
fn pulley_routing(
    tf: &TendonFile,
    p: &PulleysFile,
    at: FilePos,
    chains: &[Chain],
    joints: &[JointInfo],
    places: &mut Places,
) -> Result<Routed, HandError> {
    let mut chain: Option<usize> = None;
    let mut radius_mm = [0.0; MAX_JOINTS];
    let mut named: Vec<usize> = Vec::new();
    for (jname, r) in &p.radii_mm {
        let jat = places.next("", jname);
        let Some(g) = joints.iter().position(|j| &j.name == jname) else {
            return Err(HandError::UnknownJoint {
                at: jat,
                owner: tf.name.clone(),
                joint: jname.clone(),
                known: joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", "),
            });
        };
        if named.contains(&g) {
            return Err(invalid(jat, &tf.name, format!("joint `{jname}` listed twice")));
        }
        named.push(g);
        let info = &joints[g];
        if let Some(c) = chain.filter(|&c| c != info.chain) {
            let names = format!("{}, {}", chains[c].name, chains[info.chain].name);
            return Err(HandError::CouplesChains { at, tendon: tf.name.clone(), chains: names });
        }
        in_range(ranges::MOMENT_ARM_MM, jat, &tf.name, "radii_mm", *r)?;
        chain = Some(info.chain);
        radius_mm[info.local] = *r;
    }
    in_range(ranges::TENDON_LENGTH_MM, at, &tf.name, "length_at_zero_mm", p.length_at_zero_mm)?;
    let crossed_local: Vec<usize> = (0..MAX_JOINTS).filter(|&j| radius_mm[j] != 0.0).collect();
    let Some(ci) = chain.filter(|_| !crossed_local.is_empty()) else {
        return Err(HandError::CrossesNoJoint { at, tendon: tf.name.clone() });
    };
    Ok(Routed {
        chain: ci,
        routing: Routing::Pulleys { length_at_zero_mm: p.length_at_zero_mm, radius_mm },
        crossed_local,
        point_bodies: Vec::new(),
    })
}

/// Adds the routing to its chain as slip `slip` of tendon `global` of the hand; its index
/// in the chain.
fn attach(
    tf: &TendonFile,
    routed: &Routed,
    global: usize,
    slip: usize,
    chain: &mut Chain,
    at: FilePos,
) -> Result<usize, HandError> {
    let m = &mut chain.model;
    if m.tendon_count == MAX_TENDONS {
        let problem = format!("chain `{}` already has {MAX_TENDONS} tendons", chain.name);
        return Err(invalid(at, &tf.name, problem));
    }
    let local = m.tendon_count;
    m.tendons[local] = routed.routing;
    m.tendon_stiffness_n_per_mm[local] = tf.stiffness_n_per_mm;
    m.tendon_count += 1;
    chain.tendon_ids.push(global);
    chain.tendon_slips.push(slip);
    Ok(local)
}

/// The order the puppet solve flexes the `crossed` joints: as written (each one crossed), or
/// distal first.
fn puppet_order(
    tf: &TendonFile,
    crossed: &[usize],
    joints: &[JointInfo],
    places: &Places,
) -> Result<Vec<usize>, HandError> {
    if tf.puppet_order.is_empty() {
        return Ok(crossed.iter().rev().copied().collect());
    }
    let known = || {
        let names: Vec<&str> = crossed.iter().map(|&g| joints[g].name.as_str()).collect();
        format!("joints the tendon crosses: {}", names.join(", "))
    };
    tf.puppet_order
        .iter()
        .map(|jname| {
            let g = joints.iter().position(|j| &j.name == jname).filter(|g| crossed.contains(g));
            g.ok_or_else(|| HandError::UnknownJoint {
                at: places.first("", jname),
                owner: tf.name.clone(),
                joint: jname.clone(),
                known: known(),
            })
        })
        .collect()
}

// ---- Step 6: links and coupled groups ----

/// Every string's name (a slip's, or a tendon's that does not split) names one string: a
/// slip may not take a tendon's name, nor another slip's.
fn check_string_names(tendons: &[Tendon], places: &Places) -> Result<(), HandError> {
    let mut seen: Vec<&str> = Vec::new();
    for t in tendons {
        let names = t.slips.iter().map(|s| s.name.as_str());
        let names: Vec<&str> = if t.splits() {
            std::iter::once(t.name.as_str()).chain(names).collect()
        } else {
            names.collect()
        };
        for name in names {
            if seen.contains(&name) {
                let at = places.locator.find("name", name, 1);
                return Err(HandError::DuplicateName { at, what: "tendon or slip", name: name.to_string() });
            }
            seen.push(name);
        }
    }
    Ok(())
}

/// A link between two distinct strings, by name (a tendon that splits is named by a slip).
fn build_link(lf: &LinkFile, hand: &Hand, places: &mut Places) -> Result<Link, HandError> {
    let (a_name, b_name) = (&lf.between.0, &lf.between.1);
    let at = places.next("", a_name);
    let find = |name: &String, at: FilePos| {
        hand.string_named(name).ok_or_else(|| {
            let known: Vec<&str> =
                hand.tendons.iter().flat_map(|t| t.slips.iter().map(|s| s.name.as_str())).collect();
            invalid(at, name, format!("a link names no such string (strings: {})", known.join(", ")))
        })
    };
    let a = find(a_name, at)?;
    let b_at = places.next("", b_name);
    let b = find(b_name, b_at)?;
    if a == b {
        return Err(invalid(at, a_name, "a link joins two different strings"));
    }
    let name = format!("{a_name}-{b_name}");
    in_range(ranges::LINK_STIFFNESS_N_PER_MM, at, &name, "stiffness_n_per_mm", lf.stiffness_n_per_mm)?;
    in_range(ranges::LINK_SLACK_MM, at, &name, "slack_mm", lf.slack_mm)?;
    Ok(Link { a, b, stiffness_n_per_mm: lf.stiffness_n_per_mm, slack_mm: lf.slack_mm })
}

/// The chains joined by tendons that split or by links, as groups one solve takes
/// together; within the solver's sizes.
fn group_chains(hand: &mut Hand, places: &Places) -> Result<(), HandError> {
    let n = hand.chains.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut c: usize) -> usize {
        while parent[c] != c {
            parent[c] = parent[parent[c]];
            c = parent[c];
        }
        c
    }
    let mut coupled = vec![false; n];
    let mut joins: Vec<(usize, usize)> = Vec::new();
    for t in hand.tendons.iter().filter(|t| t.splits()) {
        for s in &t.slips {
            joins.push((t.slips[0].chain, s.chain));
        }
    }
    for l in &hand.links {
        joins.push((hand.slip(l.a).chain, hand.slip(l.b).chain));
    }
    for &(a, b) in &joins {
        coupled[a] = true;
        coupled[b] = true;
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        parent[ra] = rb;
    }
    let mut groups: Vec<ChainGroup> = Vec::new();
    let mut group_of_root: HashMap<usize, usize> = HashMap::new();
    for c in (0..n).filter(|&c| coupled[c]) {
        let r = root(&mut parent, c);
        let g = *group_of_root.entry(r).or_insert_with(|| {
            groups.push(ChainGroup::default());
            groups.len() - 1
        });
        groups[g].chains.push(c);
        hand.chains[c].group = Some(g);
    }
    for g in &mut groups {
        g.tendons = (0..hand.tendons.len())
            .filter(|&t| g.chains.iter().any(|&c| hand.tendons[t].acts_on(c)))
            .collect();
        g.links =
            (0..hand.links.len()).filter(|&l| g.chains.contains(&hand.slip(hand.links[l].a).chain)).collect();
        if g.chains.len() > MAX_GROUP_CHAINS
            || g.tendons.len() > MAX_GROUP_TENDONS
            || g.links.len() > MAX_TENDONS
        {
            let names: Vec<&str> = g.chains.iter().map(|&c| hand.chains[c].name.as_str()).collect();
            let at = places.first("name", &hand.chains[g.chains[0]].name);
            let problem = format!(
                "the chains {} are coupled by split tendons or links into one solve of {} chains, {} tendons \
                 and {} links; at most {MAX_GROUP_CHAINS}, {MAX_GROUP_TENDONS} and {MAX_TENDONS}",
                names.join(", "),
                g.chains.len(),
                g.tendons.len(),
                g.links.len()
            );
            return Err(invalid(at, &hand.chains[g.chains[0]].name, problem));
        }
    }
    hand.groups = groups;
    Ok(())
}

// ---- Step 7: poses ----

/// A named pose, checked against the hand's joints, limits and constraints.
fn build_pose(pf: &PoseFile, hand: &Hand, places: &mut Places) -> Result<NamedPose, HandError> {
    let at = places.next("name", &pf.name);
    if hand.poses.iter().any(|p| p.name == pf.name) {
        return Err(HandError::DuplicateName { at, what: "pose", name: pf.name.clone() });
    }
    let pairs: Vec<(&str, f64)> = pf.joints_deg.iter().map(|(n, d)| (n.as_str(), *d)).collect();
    let joints_rad = hand.pose_from_degrees(&pairs).map_err(|e| match e {
        super::PoseError::UnknownJoint { joint, known } => {
            HandError::UnknownJoint { at: places.first("", &joint), owner: pf.name.clone(), joint, known }
        }
        other => invalid(at, &pf.name, other.to_string()),
    })?;
    Ok(NamedPose { name: pf.name.clone(), joints_rad })
}

// ---- Shared by the steps ----

/// Counts occurrences of `key: "name"` in file order so an error can point at the right one.
struct Places<'a> {
    locator: Locator<'a>,
    seen: HashMap<(&'static str, String), usize>,
}

impl<'a> Places<'a> {
    fn new(source: &'a str) -> Self {
        Places { locator: Locator::new(source), seen: HashMap::new() }
    }

    /// Where the next `key: "name"` not yet met is (the bare `"name"` when `key` is empty).
    fn next(&mut self, key: &'static str, name: &str) -> FilePos {
        let n = self.seen.entry((key, name.to_string())).or_insert(0);
        let nth = *n;
        *n += 1;
        self.locator.find(key, name, nth)
    }

    /// Where the first `key: "name"` is, without counting it as met.
    fn first(&self, key: &str, name: &str) -> FilePos {
        self.locator.find(key, name, 0)
    }
}

fn invalid(at: FilePos, name: &str, problem: impl Into<String>) -> HandError {
    HandError::Invalid { at, name: name.to_string(), problem: problem.into() }
}

fn transform(t: &TransformFile) -> DAffine3 {
    let (z, y, x) = t.rotation_zyx_deg;
    let rotation = DQuat::from_euler(EulerRot::ZYX, z.to_radians(), y.to_radians(), x.to_radians());
    DAffine3::from_rotation_translation(rotation, DVec3::from(t.translation_mm))
}

fn finite3(v: (f64, f64, f64)) -> bool {
    v.0.is_finite() && v.1.is_finite() && v.2.is_finite()
}

/// `value` of `field` of the item `name` at `at`, checked against `range`.
fn in_range(
    range: PhysicalRange,
    at: FilePos,
    name: &str,
    field: &'static str,
    value: f64,
) -> Result<(), HandError> {
    if range.contains(value) {
        Ok(())
    } else {
        Err(HandError::OutOfRange { at, name: name.to_string(), field, value, range })
    }
}

/// Each coordinate of `v` checked against `range`.
fn in_range3(
    range: PhysicalRange,
    at: FilePos,
    name: &str,
    field: &'static str,
    v: (f64, f64, f64),
) -> Result<(), HandError> {
    [v.0, v.1, v.2].into_iter().try_for_each(|c| in_range(range, at, name, field, c))
}

/// A direction: finite, nonzero, and of a length that normalises (no overflow).
fn direction(v: (f64, f64, f64)) -> Option<DVec3> {
    let d = DVec3::from(v);
    let length = d.length();
    (finite3(v) && length.is_finite() && length >= 1e-9).then(|| d / length)
}

/// The joints of chain `chain`, for an error.
fn joint_list(joints: &[JointInfo], chain: usize) -> String {
    joints.iter().filter(|j| j.chain == chain).map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests;
