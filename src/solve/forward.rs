//! Forward: joint angles -> segment frames, fingertips, every tendon's path length and its
//! moment arms (`-dl/dq`, analytic). Per chain on fixed-size arrays; nothing allocates.

use glam::{DAffine3, DMat3, DVec3};

use crate::hand::{ChainModel, Hand, Routing, MAX_JOINTS, MAX_POINTS, MAX_SEGMENTS, MAX_TENDONS};

use super::SolveError;

/// One chain's kinematics at one pose, in the chain base frame.
#[derive(Debug, Clone, Copy)]
pub struct ChainKinematics {
    /// `base_from_segment` rotation of each segment.
    pub rotation: [DMat3; MAX_SEGMENTS],
    /// Origin (base joint) of each segment.
    pub origin_mm: [DVec3; MAX_SEGMENTS],
    /// Each joint's axis, in the base frame.
    pub joint_axis: [DVec3; MAX_JOINTS],
    /// The end of the last segment.
    pub tip_mm: DVec3,
}

impl ChainKinematics {
    /// Frames of a chain at local joint angles `q` (`q.len() >= joint_count`).
    #[inline]
    pub fn new(m: &ChainModel, q: &[f64]) -> ChainKinematics {
        let mut k = ChainKinematics {
            rotation: [DMat3::IDENTITY; MAX_SEGMENTS],
            origin_mm: [DVec3::ZERO; MAX_SEGMENTS],
            joint_axis: [DVec3::ZERO; MAX_JOINTS],
            tip_mm: DVec3::ZERO,
        };
        let mut rot = DMat3::IDENTITY;
        let mut origin = DVec3::ZERO;
        for s in 0..m.segment_count {
            let seg = &m.segments[s];
            for j in seg.first_joint..seg.first_joint + seg.joint_count {
                let axis = m.joints[j].axis;
                k.joint_axis[j] = rot * axis;
                rot *= DMat3::from_axis_angle(axis, q[j]);
            }
            k.rotation[s] = rot;
            k.origin_mm[s] = origin;
            origin += rot.x_axis * seg.length_mm;
        }
        k.tip_mm = origin;
        k
    }

    /// `base_from_segment` as an affine transform.
    pub fn base_from_segment(&self, segment: usize) -> DAffine3 {
        DAffine3 { matrix3: self.rotation[segment], translation: self.origin_mm[segment] }
    }
}

/// Length and moment arms (`-dl/dq_j`, mm) of local tendon `t` of a chain.
#[inline]
pub fn tendon_length_and_arms(
    m: &ChainModel,
    k: &ChainKinematics,
    q: &[f64],
    t: usize,
) -> (f64, [f64; MAX_JOINTS]) {
    let mut arms = [0.0; MAX_JOINTS];
    match &m.tendons[t] {
        Routing::Pulleys { length_at_zero_mm, radius_mm } => {
            let mut length = *length_at_zero_mm;
            for j in 0..m.joint_count {
                length -= radius_mm[j] * q[j];
            }
            arms[..m.joint_count].copy_from_slice(&radius_mm[..m.joint_count]);
            (length, arms)
        }
        Routing::Path { points, count, muscle_toward } => {
            let (count, muscle_toward) = (*count, *muscle_toward);
            let mut p = [DVec3::ZERO; MAX_POINTS];
            let mut seg = [-1i64; MAX_POINTS];
            for i in 0..count {
                let pt = &points[i];
                match pt.segment {
                    Some(s) => {
                        p[i] = k.origin_mm[s] + k.rotation[s] * pt.point_mm;
                        seg[i] = s as i64;
                    }
                    None => p[i] = pt.point_mm,
                }
            }
            // u[i]: unit direction of segment i (p[i] -> p[i+1]).
            let mut u = [DVec3::ZERO; MAX_POINTS];
            let mut length = 0.0;
            for i in 0..count - 1 {
                let d = p[i + 1] - p[i];
                if i == 0 {
                    if let Some(toward) = muscle_toward {
                        u[0] = -toward;
                        length += d.dot(-toward);
                        continue;
                    }
                }
                let l = d.length();
                length += l;
                if l > 1e-12 {
                    u[i] = d / l;
                }
            }
            // dl/dq_j = w_j . sum over points moved by j of (p - o_j) x f, f = u[i-1] - u[i].
            // Suffix sums by segment make it one pass.
            let mut moment = [DVec3::ZERO; MAX_SEGMENTS]; // sum p x f of points on segment s
            let mut force = [DVec3::ZERO; MAX_SEGMENTS]; // sum f
            for i in 0..count {
                if seg[i] < 0 {
                    continue;
                }
                let f = if i > 0 { u[i - 1] } else { DVec3::ZERO }
                    - if i + 1 < count { u[i] } else { DVec3::ZERO };
                let s = seg[i] as usize;
                moment[s] += p[i].cross(f);
                force[s] += f;
            }
            for s in (0..m.segment_count.saturating_sub(1)).rev() {
                moment[s] += moment[s + 1];
                force[s] += force[s + 1];
            }
            for j in 0..m.joint_count {
                let s = m.joints[j].segment;
                let o = k.origin_mm[s];
                let dl = k.joint_axis[j].dot(moment[s] - o.cross(force[s]));
                arms[j] = -dl;
            }
            (length, arms)
        }
    }
}

/// Lengths and moment arms of all of a chain's tendons at local joint angles `q`.
#[derive(Debug, Clone, Copy)]
pub struct ChainForward {
    /// Each local tendon's path length, in mm.
    pub length_mm: [f64; MAX_TENDONS],
    /// `arm_mm[t][j] = -dl_t/dq_j`.
    pub arm_mm: [[f64; MAX_JOINTS]; MAX_TENDONS],
}

impl ChainForward {
    /// The lengths and moment arms of `m`'s tendons at local joint angles `q` (radians).
    #[inline]
    pub fn new(m: &ChainModel, q: &[f64]) -> ChainForward {
        let mut kinematics = None;
        let mut out =
            ChainForward { length_mm: [0.0; MAX_TENDONS], arm_mm: [[0.0; MAX_JOINTS]; MAX_TENDONS] };
        for t in 0..m.tendon_count {
            let (l, arms) = length_and_arms_lazy(m, &mut kinematics, q, t);
            out.length_mm[t] = l;
            out.arm_mm[t] = arms;
        }
        out
    }
}

/// The moment-arm matrix of a hand: one row per tendon, one column per joint, mm.
#[derive(Debug, Clone, PartialEq)]
pub struct MomentArms {
    tendons: usize,
    joints: usize,
    data: Vec<f64>,
}

impl MomentArms {
    /// A zero matrix sized for `hand`.
    pub fn new(hand: &Hand) -> MomentArms {
        MomentArms {
            tendons: hand.tendon_count(),
            joints: hand.joint_count(),
            data: vec![0.0; hand.tendon_count() * hand.joint_count()],
        }
    }
    /// `-dl_tendon/dq_joint`, mm (global indices).
    pub fn get(&self, tendon: usize, joint: usize) -> f64 {
        self.data[tendon * self.joints + joint]
    }
    /// One tendon's row.
    pub fn row(&self, tendon: usize) -> &[f64] {
        &self.data[tendon * self.joints..(tendon + 1) * self.joints]
    }
    /// Rows: tendons of the hand.
    pub fn tendon_count(&self) -> usize {
        self.tendons
    }
    /// Columns: joints of the hand.
    pub fn joint_count(&self) -> usize {
        self.joints
    }
}

/// Every tendon's length and the moment-arm matrix of a hand at one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Forward {
    /// Each tendon's path length, in mm.
    pub lengths_mm: Vec<f64>,
    /// Each tendon's moment arm at each joint.
    pub moment_arms: MomentArms,
}

impl Forward {
    /// Buffers sized for `hand`; reuse them so the forward solve does not allocate.
    pub fn new(hand: &Hand) -> Forward {
        Forward { lengths_mm: vec![0.0; hand.tendon_count()], moment_arms: MomentArms::new(hand) }
    }
}

pub(crate) fn check_len(what: &'static str, expected: usize, actual: usize) -> Result<(), SolveError> {
    if expected == actual {
        Ok(())
    } else {
        Err(SolveError::WrongLength { what, expected, actual })
    }
}

/// Joint angles (global vector, rad) -> every tendon's length and the moment-arm matrix.
/// `out` must have been made for this hand ([`Forward::new`]): entries outside a tendon's
/// chain are never written and stay zero.
pub fn forward(hand: &Hand, q: &[f64], out: &mut Forward) -> Result<(), SolveError> {
    check_len("joint angles", hand.joint_count(), q.len())?;
    check_len("tendon lengths", hand.tendon_count(), out.lengths_mm.len())?;
    check_len("moment-arm rows", hand.tendon_count(), out.moment_arms.tendons)?;
    check_len("moment-arm columns", hand.joint_count(), out.moment_arms.joints)?;
    let nj = out.moment_arms.joints;
    zero_split(hand, &mut out.lengths_mm);
    for chain in &hand.chains {
        let m = &chain.model;
        let first = chain.first_joint;
        let qc = &q[first..first + m.joint_count];
        let mut k = None;
        for (local, (&t, &slip)) in chain.tendon_ids.iter().zip(&chain.tendon_slips).enumerate() {
            let (length, arms) = length_and_arms_lazy(m, &mut k, qc, local);
            let td = &hand.tendons[t];
            // A tendon that splits: the weighted mean of its slips' paths and arms.
            let w = td.slips[slip].weight;
            if td.splits() {
                out.lengths_mm[t] += w * length;
            } else {
                out.lengths_mm[t] = length;
            }
            let row = t * nj + first;
            for j in 0..m.joint_count {
                out.moment_arms.data[row + j] = w * arms[j];
            }
        }
    }
    Ok(())
}

/// Zeroes the lengths of the tendons that split, which their slips then add up.
fn zero_split(hand: &Hand, lengths_mm: &mut [f64]) {
    for (t, td) in hand.tendons.iter().enumerate() {
        if td.splits() {
            lengths_mm[t] = 0.0;
        }
    }
}

/// [`tendon_length_and_arms`], computing the chain's frames only when a path needs them
/// (pulleys need no trigonometry).
#[inline]
fn length_and_arms_lazy(
    m: &ChainModel,
    k: &mut Option<ChainKinematics>,
    q: &[f64],
    t: usize,
) -> (f64, [f64; MAX_JOINTS]) {
    if let Routing::Pulleys { length_at_zero_mm, radius_mm } = &m.tendons[t] {
        let mut length = *length_at_zero_mm;
        let mut arms = [0.0; MAX_JOINTS];
        for j in 0..m.joint_count {
            length -= radius_mm[j] * q[j];
            arms[j] = radius_mm[j];
        }
        return (length, arms);
    }
    let k = k.get_or_insert_with(|| ChainKinematics::new(m, q));
    tendon_length_and_arms(m, k, q, t)
}

/// Joint angles -> every tendon's path length (mm), into `lengths_mm`.
pub fn tendon_lengths(hand: &Hand, q: &[f64], lengths_mm: &mut [f64]) -> Result<(), SolveError> {
    check_len("joint angles", hand.joint_count(), q.len())?;
    check_len("tendon lengths", hand.tendon_count(), lengths_mm.len())?;
    zero_split(hand, lengths_mm);
    for chain in &hand.chains {
        let m = &chain.model;
        let f = ChainForward::new(m, &q[chain.first_joint..chain.first_joint + m.joint_count]);
        for (local, (&t, &slip)) in chain.tendon_ids.iter().zip(&chain.tendon_slips).enumerate() {
            let td = &hand.tendons[t];
            if td.splits() {
                lengths_mm[t] += td.slips[slip].weight * f.length_mm[local];
            } else {
                lengths_mm[t] = f.length_mm[local];
            }
        }
    }
    Ok(())
}

/// Every string's path length (mm) at `q`: by tendon, then slip (one for a tendon that does
/// not split), as [`crate::hand::Tendon::slips`] lists them.
pub fn string_lengths(hand: &Hand, q: &[f64]) -> Result<Vec<Vec<f64>>, SolveError> {
    check_len("joint angles", hand.joint_count(), q.len())?;
    let mut out: Vec<Vec<f64>> = hand.tendons.iter().map(|t| vec![0.0; t.slips.len()]).collect();
    for chain in &hand.chains {
        let m = &chain.model;
        let f = ChainForward::new(m, &q[chain.first_joint..chain.first_joint + m.joint_count]);
        for (local, (&t, &slip)) in chain.tendon_ids.iter().zip(&chain.tendon_slips).enumerate() {
            out[t][slip] = f.length_mm[local];
        }
    }
    Ok(out)
}

/// A chain's fingertip (end of its last segment) in the hand frame (the forearm frame for the
/// wrist chain), from the global joint vector.
pub fn fingertip(hand: &Hand, chain: usize, q: &[f64]) -> Result<DVec3, SolveError> {
    check_len("joint angles", hand.joint_count(), q.len())?;
    let c =
        hand.chains.get(chain).ok_or(SolveError::NoSuchChain { index: chain, count: hand.chains.len() })?;
    let k = ChainKinematics::new(&c.model, &q[hand.chain_joints(chain)]);
    Ok(c.model.parent_from_base.transform_point3(k.tip_mm))
}

/// `hand_from_segment` (forearm frame for the wrist chain) of every segment of a chain, for
/// drawing and export; the tip is the end of the last one.
pub fn segment_frames(hand: &Hand, chain: usize, q: &[f64]) -> Result<Vec<DAffine3>, SolveError> {
    check_len("joint angles", hand.joint_count(), q.len())?;
    let c =
        hand.chains.get(chain).ok_or(SolveError::NoSuchChain { index: chain, count: hand.chains.len() })?;
    let k = ChainKinematics::new(&c.model, &q[hand.chain_joints(chain)]);
    Ok((0..c.model.segment_count).map(|s| c.model.parent_from_base * k.base_from_segment(s)).collect())
}

/// Every point of a tendon's path in the hand frame (forearm frame for wrist tendons);
/// empty for pulley-routed tendons. For a tendon that splits, its first slip's
/// ([`slip_path_points`] gives each).
pub fn tendon_path_points(hand: &Hand, tendon: usize, q: &[f64]) -> Result<Vec<DVec3>, SolveError> {
    slip_path_points(hand, tendon, 0, q)
}

/// Every point of slip `slip` of a tendon's path, as [`tendon_path_points`].
pub fn slip_path_points(
    hand: &Hand,
    tendon: usize,
    slip: usize,
    q: &[f64],
) -> Result<Vec<DVec3>, SolveError> {
    check_len("joint angles", hand.joint_count(), q.len())?;
    let t = hand
        .tendons
        .get(tendon)
        .and_then(|t| t.slips.get(slip))
        .ok_or(SolveError::NoSuchTendon { index: tendon, count: hand.tendon_count() })?;
    let c = &hand.chains[t.chain];
    let k = ChainKinematics::new(&c.model, &q[hand.chain_joints(t.chain)]);
    Ok(match c.model.tendons[t.local] {
        Routing::Pulleys { .. } => Vec::new(),
        Routing::Path { points, count, .. } => points[..count]
            .iter()
            .map(|pt| {
                let in_base = match pt.segment {
                    Some(s) => k.origin_mm[s] + k.rotation[s] * pt.point_mm,
                    None => pt.point_mm,
                };
                c.model.parent_from_base.transform_point3(in_base)
            })
            .collect(),
    })
}
