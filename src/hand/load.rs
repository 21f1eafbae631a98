//! From the parsed file to a checked [`Hand`]: names resolved to indices, degrees to
//! radians, points into chain frames, and every inconsistency reported with its place.

use std::collections::{BTreeSet, HashMap};

use glam::{DAffine3, DQuat, DVec3, EulerRot};

use super::error::{FilePos, HandError, Locator};
use super::file::{ChainKind, HandFile, RoutingFile, SegmentFile, TransformFile};
use super::ranges::{self, PhysicalRange};
use super::{
    AbductionLimit, Chain, ChainModel, Coupling, Hand, Joint, JointInfo, NamedPose, PathPoint, Routing,
    Segment, Spool, Tendon, MAX_JOINTS, MAX_POINTS, MAX_SEGMENTS, MAX_TENDONS,
};

/// Counts occurrences of `key: "name"` in file order so an error can point at the right one.
struct Places<'a> {
    locator: Locator<'a>,
    seen: HashMap<(&'static str, String), usize>,
}

#[derive(Clone)]
struct Mark {
    key: &'static str,
    name: String,
    nth: usize,
}

impl<'a> Places<'a> {
    fn mark(&mut self, key: &'static str, name: &str) -> Mark {
        let n = self.seen.entry((key, name.to_string())).or_insert(0);
        let nth = *n;
        *n += 1;
        Mark { key, name: name.to_string(), nth }
    }
    fn at(&self, m: &Mark) -> FilePos {
        self.locator.find(m.key, &m.name, m.nth)
    }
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

/// Where a body is, for resolving tendon points.
#[derive(Clone, Copy)]
enum Body {
    /// Fixed in the hand frame: `hand_from_body`.
    Hand(DAffine3),
    /// The forearm frame (only with a wrist).
    Forearm,
    /// A segment that moves with its chain's joints.
    Moving { chain: usize, segment: usize },
}

pub(super) fn load(source: &str) -> Result<Hand, HandError> {
    // Optional fields may be written bare (`muscle_toward: (-1.0, 0.0, 0.0)`) or as `Some(..)`.
    let options = ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
    let file: HandFile = options.from_str(source).map_err(|e| HandError::Parse {
        at: FilePos { line: e.position.line, column: e.position.col },
        message: e.code.to_string(),
    })?;
    let mut places = Places { locator: Locator::new(source), seen: HashMap::new() };
    let invalid =
        |at: FilePos, name: &str, problem: String| HandError::Invalid { at, name: name.to_string(), problem };
    // The default calibration is calib/<name>.ron: the name must stay inside calib/.
    if !ranges::is_safe_file_name(&file.name) {
        return Err(HandError::UnsafeName {
            at: places.locator.find("name", &file.name, 0),
            name: file.name.clone(),
        });
    }

    // Chains: fingers in file order, then the wrist.
    let mut chains: Vec<Chain> = Vec::new();
    let mut joints: Vec<JointInfo> = Vec::new();
    let mut chain_marks: Vec<Mark> = Vec::new();
    let mut finger_specs: Vec<(&str, ChainKind, &TransformFile, &[SegmentFile])> =
        file.fingers.iter().map(|f| (f.name.as_str(), f.kind, &f.base, f.segments.as_slice())).collect();
    if let Some(w) = &file.wrist {
        finger_specs.push(("wrist", ChainKind::Wrist, &w.base, w.segments.as_slice()));
    }
    for (ci, &(name, kind, base, segments)) in finger_specs.iter().enumerate() {
        let mark =
            if kind == ChainKind::Wrist { places.mark("", "wrist") } else { places.mark("name", name) };
        let at = places.at(&mark);
        in_range3(ranges::COORDINATE_MM, at, name, "base.translation_mm", base.translation_mm)?;
        in_range3(ranges::BASE_ROTATION_DEG, at, name, "base.rotation_zyx_deg", base.rotation_zyx_deg)?;
        let parent_from_base = transform(base);
        if kind != ChainKind::Wrist && ["palm", "forearm", "wrist"].contains(&name) {
            return Err(invalid(at, name, "is a reserved name (palm, forearm, wrist)".into()));
        }
        if name.contains('.') || name.is_empty() {
            return Err(invalid(at, name, "chain names must be non-empty and contain no '.'".into()));
        }
        if chains.iter().any(|c| c.name == name) {
            return Err(HandError::DuplicateName { at, what: "finger", name: name.to_string() });
        }
        if segments.is_empty() || segments.len() > MAX_SEGMENTS {
            return Err(invalid(
                at,
                name,
                format!("needs 1 to {MAX_SEGMENTS} segments, has {}", segments.len()),
            ));
        }
        let mut model = ChainModel {
            parent_from_base,
            segments: [Segment::default(); MAX_SEGMENTS],
            segment_count: segments.len(),
            joints: [Joint {
                axis: DVec3::Y,
                segment: 0,
                min_rad: 0.0,
                max_rad: 0.0,
                stiffness_nmm_per_rad: 0.0,
                rest_rad: 0.0,
            }; MAX_JOINTS],
            joint_count: 0,
            tendons: [Routing::Pulleys { length_at_zero_mm: 0.0, radius_mm: [0.0; MAX_JOINTS] }; MAX_TENDONS],
            tendon_stiffness_n_per_mm: [0.0; MAX_TENDONS],
            tendon_count: 0,
            abduction_limit: None,
            coupling: None,
        };
        let first_joint = joints.len();
        let mut segment_names: Vec<String> = Vec::new();
        for (si, seg) in segments.iter().enumerate() {
            let smark = places.mark("name", &seg.name);
            let sat = places.at(&smark);
            if segment_names.contains(&seg.name) {
                return Err(HandError::DuplicateName {
                    at: sat,
                    what: "segment",
                    name: format!("{name}.{}", seg.name),
                });
            }
            in_range(ranges::SEGMENT_LENGTH_MM, sat, &seg.name, "length_mm", seg.length_mm)?;
            model.segments[si] = Segment {
                length_mm: seg.length_mm,
                first_joint: model.joint_count,
                joint_count: seg.joints.len(),
            };
            for jf in &seg.joints {
                let jmark = places.mark("name", &jf.name);
                let jat = places.at(&jmark);
                let full = format!("{name}.{}", jf.name);
                if joints.iter().any(|j| j.name == full) {
                    return Err(HandError::DuplicateName { at: jat, what: "joint", name: full });
                }
                if model.joint_count == MAX_JOINTS {
                    return Err(invalid(jat, &full, format!("a chain has at most {MAX_JOINTS} joints")));
                }
                let Some(axis) = direction(jf.axis) else {
                    return Err(invalid(
                        jat,
                        &full,
                        format!("axis {:?} must be finite and nonzero", jf.axis),
                    ));
                };
                let (min_deg, max_deg) = jf.limits_deg;
                in_range(ranges::JOINT_ANGLE_DEG, jat, &full, "limits_deg", min_deg)?;
                in_range(ranges::JOINT_ANGLE_DEG, jat, &full, "limits_deg", max_deg)?;
                if min_deg > max_deg {
                    return Err(HandError::LimitInverted { at: jat, joint: full, min_deg, max_deg });
                }
                in_range(
                    ranges::JOINT_STIFFNESS_NMM_PER_RAD,
                    jat,
                    &full,
                    "stiffness_nmm_per_rad",
                    jf.stiffness_nmm_per_rad,
                )?;
                if !(jf.rest_deg >= min_deg && jf.rest_deg <= max_deg) {
                    return Err(invalid(
                        jat,
                        &full,
                        format!("rest angle {} deg is outside [{min_deg}, {max_deg}] deg", jf.rest_deg),
                    ));
                }
                model.joints[model.joint_count] = Joint {
                    axis,
                    segment: si,
                    min_rad: min_deg.to_radians(),
                    max_rad: max_deg.to_radians(),
                    stiffness_nmm_per_rad: jf.stiffness_nmm_per_rad,
                    rest_rad: jf.rest_deg.to_radians(),
                };
                joints.push(JointInfo { name: full, chain: ci, local: model.joint_count });
                model.joint_count += 1;
            }
            segment_names.push(seg.name.clone());
        }
        chains.push(Chain {
            name: name.to_string(),
            kind,
            segment_names,
            first_joint,
            tendon_ids: Vec::new(),
            model,
        });
        chain_marks.push(mark);
    }

    // Constraints (fingers only; the wrist has none).
    for (ci, f) in file.fingers.iter().enumerate() {
        let at = places.at(&chain_marks[ci]);
        let local = |chains: &[Chain], short: &str| -> Result<usize, HandError> {
            let full = format!("{}.{short}", f.name);
            joints.iter().position(|j| j.name == full).map(|g| g - chains[ci].first_joint).ok_or_else(|| {
                HandError::UnknownJoint {
                    at: places.locator.find("", short, 0),
                    owner: f.name.clone(),
                    joint: short.to_string(),
                    known: joint_list(&joints, ci),
                }
            })
        };
        if let Some(a) = &f.abduction_limit {
            let abduction = local(&chains, &a.abduction)?;
            let flexion = local(&chains, &a.flexion)?;
            if !(0.0..=1.0).contains(&a.k) || abduction == flexion {
                return Err(invalid(
                    at,
                    &f.name,
                    format!("abduction limit k = {} must be in [0, 1], joints distinct", a.k),
                ));
            }
            chains[ci].model.abduction_limit = Some(AbductionLimit { abduction, flexion, k: a.k });
        }
        if let Some(c) = &f.coupling {
            let follower = local(&chains, &c.follower)?;
            let leader = local(&chains, &c.leader)?;
            in_range(ranges::COUPLING_RATIO, at, &f.name, "coupling.ratio", c.ratio)?;
            if follower == leader {
                return Err(invalid(at, &f.name, "a coupling needs two distinct joints".into()));
            }
            let m = &chains[ci].model;
            let (fl, fh) = (m.joints[follower].min_rad / c.ratio, m.joints[follower].max_rad / c.ratio);
            let (ll, lh) = (m.joints[leader].min_rad, m.joints[leader].max_rad);
            if fl.max(ll) > fh.min(lh) {
                return Err(invalid(at, &f.name, "the coupled joints' ranges do not overlap".into()));
            }
            if let Some(a) = m.abduction_limit {
                if [a.abduction, a.flexion].contains(&follower) {
                    return Err(invalid(
                        at,
                        &f.name,
                        "a coupled follower cannot be in the abduction limit".into(),
                    ));
                }
            }
            chains[ci].model.coupling = Some(Coupling { follower, leader, ratio: c.ratio });
        }
    }

    // Bodies.
    let mut bodies: Vec<(String, Body)> = vec![("palm".to_string(), Body::Hand(DAffine3::IDENTITY))];
    if file.wrist.is_some() {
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
    let known_bodies = || bodies.iter().map(|b| b.0.as_str()).collect::<Vec<_>>().join(", ");
    let wrist_chain = file.wrist.as_ref().map(|_| chains.len() - 1);

    // Tendons.
    let mut tendons: Vec<Tendon> = Vec::new();
    for tf in &file.tendons {
        let tmark = places.mark("name", &tf.name);
        let tat = places.at(&tmark);
        if tendons.iter().any(|t| t.name == tf.name) {
            return Err(HandError::DuplicateName { at: tat, what: "tendon", name: tf.name.clone() });
        }
        let (min_mm, max_mm) = tf.length_limits_mm;
        in_range(ranges::TENDON_LENGTH_MM, tat, &tf.name, "length_limits_mm", min_mm)?;
        in_range(ranges::TENDON_LENGTH_MM, tat, &tf.name, "length_limits_mm", max_mm)?;
        if min_mm > max_mm {
            return Err(HandError::LengthLimitInverted { at: tat, tendon: tf.name.clone(), min_mm, max_mm });
        }
        in_range(ranges::TENSION_LIMIT_N, tat, &tf.name, "max_tension_n", tf.max_tension_n)?;
        in_range(
            ranges::TENDON_STIFFNESS_N_PER_MM,
            tat,
            &tf.name,
            "stiffness_n_per_mm",
            tf.stiffness_n_per_mm,
        )?;
        in_range(ranges::SPOOL_RADIUS_MM, tat, &tf.name, "spool.radius_mm", tf.spool.radius_mm)?;
        if tf.spool.servo_id > crate::dynamixel::packet::MAX_ID {
            return Err(invalid(
                tat,
                &tf.name,
                format!("servo ID {} is above {}", tf.spool.servo_id, crate::dynamixel::packet::MAX_ID),
            ));
        }
        let (chain, routing, crossed_local, point_bodies) = match &tf.routing {
            RoutingFile::Path(p) => {
                let mut resolved: Vec<(Body, DVec3, Mark)> = Vec::new();
                for pt in &p.points {
                    let bmark = places.mark("body", &pt.body);
                    let Some(&(_, body)) = bodies.iter().find(|b| b.0 == pt.body) else {
                        return Err(HandError::UnknownBody {
                            at: places.at(&bmark),
                            tendon: tf.name.clone(),
                            body: pt.body.clone(),
                            known: known_bodies(),
                        });
                    };
                    in_range3(ranges::COORDINATE_MM, places.at(&bmark), &tf.name, "at_mm", pt.at_mm)?;
                    resolved.push((body, DVec3::from(pt.at_mm), bmark));
                }
                if resolved.len() < 2 || resolved.len() > MAX_POINTS {
                    return Err(invalid(tat, &tf.name, format!("a path needs 2 to {MAX_POINTS} points")));
                }
                let mut movers: BTreeSet<usize> = BTreeSet::new();
                for (b, _, _) in &resolved {
                    match *b {
                        Body::Moving { chain, .. } => {
                            movers.insert(chain);
                        }
                        Body::Forearm => {
                            movers.extend(wrist_chain);
                        }
                        Body::Hand(_) => {}
                    }
                }
                if movers.len() > 1 {
                    let names: Vec<&str> = movers.iter().map(|&c| chains[c].name.as_str()).collect();
                    return Err(HandError::CouplesChains {
                        at: tat,
                        tendon: tf.name.clone(),
                        chains: names.join(", "),
                    });
                }
                let Some(&ci) = movers.iter().next() else {
                    return Err(HandError::CrossesNoJoint { at: tat, tendon: tf.name.clone() });
                };
                let m = &chains[ci].model;
                let base_from_parent = m.parent_from_base.inverse();
                let is_wrist = Some(ci) == wrist_chain;
                let last = m.segment_count - 1;
                let mut points = [PathPoint::default(); MAX_POINTS];
                // Rotation from the first point's body frame to the chain base frame.
                let mut first_rotation = None;
                for (k, (b, p, _)) in resolved.iter().enumerate() {
                    let (pp, rot) = match *b {
                        Body::Moving { segment, .. } => {
                            (PathPoint { segment: Some(segment), point_mm: *p }, None)
                        }
                        Body::Forearm => {
                            // Forearm coordinates; the wrist chain's parent is the forearm.
                            let into_base = base_from_parent;
                            (
                                PathPoint { segment: None, point_mm: into_base.transform_point3(*p) },
                                Some(into_base),
                            )
                        }
                        Body::Hand(hand_from_body) if is_wrist => {
                            // The hand frame rides at the end of the wrist's last segment.
                            let seg_from_body =
                                DAffine3::from_translation(DVec3::X * m.segments[last].length_mm)
                                    * hand_from_body;
                            (
                                PathPoint {
                                    segment: Some(last),
                                    point_mm: seg_from_body.transform_point3(*p),
                                },
                                None,
                            )
                        }
                        Body::Hand(hand_from_body) => {
                            let base_from_body = base_from_parent * hand_from_body;
                            (
                                PathPoint { segment: None, point_mm: base_from_body.transform_point3(*p) },
                                Some(base_from_body),
                            )
                        }
                    };
                    if k == 0 {
                        first_rotation = rot;
                    }
                    points[k] = pp;
                }
                let muscle_toward = match p.muscle_toward {
                    None => None,
                    Some(d) => {
                        let Some(base_from_body) = first_rotation else {
                            return Err(invalid(
                                places.at(&resolved[0].2),
                                &tf.name,
                                "muscle_toward needs the first point on a fixed body".into(),
                            ));
                        };
                        let Some(v) = direction(d) else {
                            return Err(invalid(
                                tat,
                                &tf.name,
                                "muscle_toward must be finite and nonzero".into(),
                            ));
                        };
                        Some(base_from_body.transform_vector3(v).normalize())
                    }
                };
                // Crossed: joints on segments after the most proximal point and up to the most
                // distal one.
                let seg_index = |pp: &PathPoint| pp.segment.map_or(-1, |s| s as i64);
                let lo = points[..resolved.len()].iter().map(seg_index).min().unwrap_or(-1);
                let hi = points[..resolved.len()].iter().map(seg_index).max().unwrap_or(-1);
                let crossed: Vec<usize> = (0..m.joint_count)
                    .filter(|&j| {
                        let s = m.joints[j].segment as i64;
                        lo < s && s <= hi
                    })
                    .collect();
                let names = p.points.iter().map(|pt| pt.body.clone()).collect();
                (ci, Routing::Path { points, count: resolved.len(), muscle_toward }, crossed, names)
            }
            RoutingFile::Pulleys(p) => {
                let mut chain: Option<usize> = None;
                let mut radius_mm = [0.0; MAX_JOINTS];
                let mut named: Vec<usize> = Vec::new();
                for (jname, r) in &p.radii_mm {
                    let jmark = places.mark("", jname);
                    let Some(g) = joints.iter().position(|j| &j.name == jname) else {
                        return Err(HandError::UnknownJoint {
                            at: places.at(&jmark),
                            owner: tf.name.clone(),
                            joint: jname.clone(),
                            known: joints.iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", "),
                        });
                    };
                    if named.contains(&g) {
                        return Err(invalid(
                            places.at(&jmark),
                            &tf.name,
                            format!("joint `{jname}` listed twice"),
                        ));
                    }
                    named.push(g);
                    let info = &joints[g];
                    if chain.is_some_and(|c| c != info.chain) {
                        let names =
                            format!("{}, {}", chains[chain.unwrap_or(0)].name, chains[info.chain].name);
                        return Err(HandError::CouplesChains {
                            at: tat,
                            tendon: tf.name.clone(),
                            chains: names,
                        });
                    }
                    in_range(ranges::MOMENT_ARM_MM, places.at(&jmark), &tf.name, "radii_mm", *r)?;
                    chain = Some(info.chain);
                    radius_mm[info.local] = *r;
                }
                in_range(ranges::TENDON_LENGTH_MM, tat, &tf.name, "length_at_zero_mm", p.length_at_zero_mm)?;
                let crossed: Vec<usize> = (0..MAX_JOINTS).filter(|&j| radius_mm[j] != 0.0).collect();
                let Some(ci) = chain.filter(|_| !crossed.is_empty()) else {
                    return Err(HandError::CrossesNoJoint { at: tat, tendon: tf.name.clone() });
                };
                (
                    ci,
                    Routing::Pulleys { length_at_zero_mm: p.length_at_zero_mm, radius_mm },
                    crossed,
                    Vec::new(),
                )
            }
        };
        if crossed_local.is_empty() {
            return Err(HandError::CrossesNoJoint { at: tat, tendon: tf.name.clone() });
        }
        let c = &mut chains[chain];
        if c.model.tendon_count == MAX_TENDONS {
            return Err(invalid(
                tat,
                &tf.name,
                format!("chain `{}` already has {MAX_TENDONS} tendons", c.name),
            ));
        }
        let local = c.model.tendon_count;
        c.model.tendons[local] = routing;
        c.model.tendon_stiffness_n_per_mm[local] = tf.stiffness_n_per_mm;
        c.model.tendon_count += 1;
        c.tendon_ids.push(tendons.len());
        let crossed: Vec<usize> = crossed_local.iter().map(|&j| c.first_joint + j).collect();
        let puppet_order = if tf.puppet_order.is_empty() {
            crossed.iter().rev().copied().collect()
        } else {
            let mut order = Vec::new();
            for jname in &tf.puppet_order {
                let g = joints.iter().position(|j| &j.name == jname).filter(|g| crossed.contains(g));
                let Some(g) = g else {
                    return Err(HandError::UnknownJoint {
                        at: places.locator.find("", jname, 0),
                        owner: tf.name.clone(),
                        joint: jname.clone(),
                        known: format!(
                            "joints the tendon crosses: {}",
                            crossed.iter().map(|&g| joints[g].name.as_str()).collect::<Vec<_>>().join(", ")
                        ),
                    });
                };
                order.push(g);
            }
            order
        };
        tendons.push(Tendon {
            name: tf.name.clone(),
            spool: Spool {
                servo_id: tf.spool.servo_id,
                radius_mm: tf.spool.radius_mm,
                winding: tf.spool.winding,
            },
            min_length_mm: min_mm,
            max_length_mm: max_mm,
            max_tension_n: tf.max_tension_n,
            stiffness_n_per_mm: tf.stiffness_n_per_mm,
            chain,
            local,
            crossed,
            puppet_order,
            point_bodies,
        });
    }

    let mut hand =
        Hand { name: file.name.clone(), chains, joints, tendons, poses: Vec::new(), wrist: wrist_chain };

    // Poses.
    for pf in &file.poses {
        let pmark = places.mark("name", &pf.name);
        let pat = places.at(&pmark);
        if hand.poses.iter().any(|p| p.name == pf.name) {
            return Err(HandError::DuplicateName { at: pat, what: "pose", name: pf.name.clone() });
        }
        let pairs: Vec<(&str, f64)> = pf.joints_deg.iter().map(|(n, d)| (n.as_str(), *d)).collect();
        let q = hand.pose_from_degrees(&pairs).map_err(|e| match e {
            super::PoseError::UnknownJoint { joint, known } => HandError::UnknownJoint {
                at: places.locator.find("", &joint, 0),
                owner: pf.name.clone(),
                joint,
                known,
            },
            other => invalid(pat, &pf.name, other.to_string()),
        })?;
        hand.poses.push(NamedPose { name: pf.name.clone(), joints_rad: q });
    }
    Ok(hand)
}

fn joint_list(joints: &[JointInfo], chain: usize) -> String {
    joints.iter().filter(|j| j.chain == chain).map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
}
