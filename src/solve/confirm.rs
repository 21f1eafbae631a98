//! What the spools can confirm of a pose estimate made from them.
//!
//! The loop estimates the joints from the string each spool leaves out, through the hand
//! file's model: tendons as springs against the joints' passive springs. A joint is
//! *pinned* when the tendons that pull (read taut from their currents) fix it by their
//! lengths alone: its free coordinate lies in the row space of their moment arms. A joint
//! they leave free (its tendons slack, or the taut ones moving it only together with
//! another joint) is placed by the file's joint stiffness and rest angle, which a rig need
//! not share: that estimate is the model's, not the spools', and a pose "reached" there
//! is not confirmed.
//!
//! The tensions read from the currents must also balance the file's joint springs at the
//! estimate. Where they do not, the hand differs from its file there (a joint stiffer or
//! softer, a moment arm off, a stop the model does not have, a tendon dragging in its
//! sheath): the joint is named with the torque left over. Chains are judged one by one: a
//! slip pulls with its share of its tendon's tension, and a link between strings (its
//! torque not counted here) can leave a linked joint unbalanced.

// Parallel fixed-size arrays are indexed together; index loops read clearer than zips.
#![allow(clippy::needless_range_loop)]

use super::forward::ChainForward;
use super::linalg::{symmetric_eigen, Free};
use crate::hand::{Hand, MAX_JOINTS};

/// Relative size under which a direction of the taut tendons' arm matrix counts as not
/// pinned (eigenvalue of `AᵀA` over its largest, mm² over mm²).
const PINNED_BELOW_RELATIVE: f64 = 1e-3;
/// Share of a joint's coordinate in the unpinned directions above which the joint is named.
const UNPINNED_SHARE: f64 = 0.05;

/// Torque left over at a joint above which it counts as unbalanced: this share of the
/// torques acting there, and at least [`UNBALANCED_LEAST_NMM`].
pub const UNBALANCED_SHARE: f64 = 0.35;
/// The least torque left over (N·mm) that counts as unbalanced: a few tenths of a newton
/// read from a current over a moment arm of a few millimetres.
pub const UNBALANCED_LEAST_NMM: f64 = 3.0;

/// A joint the taut tendons do not pin.
#[derive(Debug, Clone, PartialEq)]
pub struct Unpinned {
    /// Global joint index.
    pub joint: usize,
    /// Tendons of its chain read slack (global indices).
    pub slack_tendons: Vec<usize>,
}

/// A joint whose read tensions do not balance the file's joint spring at the estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct Unbalanced {
    /// Global joint index.
    pub joint: usize,
    /// The tendons' torque less the joint spring's (N·mm; positive: the tendons pull it
    /// harder towards larger angles than the spring resists).
    pub left_over_nmm: f64,
    /// The joint spring's torque at the estimate (N·mm).
    pub spring_nmm: f64,
}

/// What the spools confirm of an estimate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Confirmation {
    /// Joints placed by the file's joint stiffness rather than by taut tendons.
    pub unpinned: Vec<Unpinned>,
    /// Joints where the read tensions do not balance the model.
    pub unbalanced: Vec<Unbalanced>,
}

impl Confirmation {
    /// Whether every joint is pinned and balanced.
    pub fn is_confirmed(&self) -> bool {
        self.unpinned.is_empty() && self.unbalanced.is_empty()
    }

    /// Whether global joint `j` is pinned by taut tendons.
    pub fn pinned(&self, j: usize) -> bool {
        !self.unpinned.iter().any(|u| u.joint == j)
    }
}

/// Judges the estimate `q` (rad, every joint) with the tensions read (N, every tendon): a
/// tendon under `slack_below_n` counts as slack.
pub fn confirm(hand: &Hand, q: &[f64], tensions_n: &[f64], slack_below_n: f64) -> Confirmation {
    let mut out = Confirmation::default();
    if q.len() != hand.joint_count() || tensions_n.len() != hand.tendon_count() {
        return out;
    }
    for (ci, chain) in hand.chains.iter().enumerate() {
        let m = &chain.model;
        let range = hand.chain_joints(ci);
        let mut qc = [0.0; MAX_JOINTS];
        qc[..m.joint_count].copy_from_slice(&q[range.clone()]);
        let f = ChainForward::new(m, &qc);
        let free = Free::new(m);
        let n = free.n;
        // A slip carries its share of its tendon's tension.
        let local_tension_n = |t: usize| {
            let tendon = &hand.tendons[chain.tendon_ids[t]];
            let weight = tendon.slips.get(chain.tendon_slips[t]).map_or(1.0, |s| s.weight);
            tensions_n[chain.tendon_ids[t]] * weight
        };
        // A tendon that splits pins none of its chains: its spool gives only the weighted
        // mean of its slips' paths (the safe side: its chain may be called unpinned where the
        // other chains' strings would pin it).
        let taut: Vec<usize> = (0..m.tendon_count)
            .filter(|&t| {
                let id = chain.tendon_ids[t];
                tensions_n[id] >= slack_below_n && !hand.tendons[id].splits()
            })
            .collect();
        let arms: Vec<[f64; MAX_JOINTS]> =
            (0..m.tendon_count).map(|t| free.project(m, &f.arm_mm[t])).collect();

        // Pinned: the null space of the taut arms, by the eigenvectors of AᵀA.
        let mut ata = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        for &t in &taut {
            for a in 0..n {
                for b in 0..n {
                    ata[a][b] += arms[t][a] * arms[t][b];
                }
            }
        }
        let (values, vectors) = symmetric_eigen(ata, n);
        let largest = values[..n].iter().fold(0.0f64, |m, v| m.max(*v));
        let mut share = [0.0; MAX_JOINTS];
        for k in 0..n {
            if largest <= 0.0 || values[k] < PINNED_BELOW_RELATIVE * largest {
                for i in 0..n {
                    share[i] += vectors[i][k] * vectors[i][k];
                }
            }
        }
        let slack: Vec<usize> =
            (0..m.tendon_count).filter(|t| !taut.contains(t)).map(|t| chain.tendon_ids[t]).collect();
        for i in 0..n {
            if share[i] > UNPINNED_SHARE {
                out.unpinned
                    .push(Unpinned { joint: range.start + free.joint[i], slack_tendons: slack.clone() });
            }
        }

        // Balanced: the read tensions against the joint springs, joints off their stops.
        let mut spring = [0.0; MAX_JOINTS];
        for j in 0..m.joint_count {
            spring[j] = m.joints[j].stiffness_nmm_per_rad * (qc[j] - m.joints[j].rest_rad);
        }
        let spring = free.project(m, &spring);
        for i in 0..n {
            let j = free.joint[i];
            let (lo, hi) = m.bounds(j, &qc);
            if qc[j] <= lo + 1e-3 || qc[j] >= hi - 1e-3 {
                continue;
            }
            let mut pulled = 0.0;
            let mut acting = spring[i].abs();
            for t in 0..m.tendon_count {
                let torque = local_tension_n(t) * arms[t][i];
                pulled += torque;
                acting += torque.abs();
            }
            let left_over = pulled - spring[i];
            if left_over.abs() > (UNBALANCED_SHARE * 0.5 * acting).max(UNBALANCED_LEAST_NMM) {
                out.unbalanced.push(Unbalanced {
                    joint: range.start + j,
                    left_over_nmm: left_over,
                    spring_nmm: spring[i],
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn finger() -> Hand {
        Hand::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hands/test-finger.ron")).unwrap()
    }

    #[test]
    fn every_tendon_taut_pins_every_joint_and_slack_ones_leave_theirs_to_the_model() {
        let hand = finger();
        let q = hand.pose("point").unwrap().to_vec();
        let mut pre = crate::solve::PretensionedLengths::new(&hand);
        crate::solve::lengths_for_pose(&hand, &q, 6.0, &mut pre).unwrap();
        // The tensions the plan holds balance the springs: confirmed.
        let c = confirm(&hand, &q, &pre.tensions_n, 0.2);
        assert!(c.is_confirmed(), "{c:?}");
        // Both interossei slack: abduction is the model's alone, and the read tensions no
        // longer balance the joints they pulled on.
        let mut t = pre.tensions_n.clone();
        for name in ["radial_interosseous", "ulnar_interosseous"] {
            t[hand.tendon_index(name).unwrap()] = 0.0;
        }
        let c = confirm(&hand, &q, &t, 0.2);
        let abd = hand.joint_index("index.mcp_abd").unwrap();
        assert!(!c.pinned(abd), "{c:?}");
        assert!(c.unpinned.iter().all(|u| u.slack_tendons.len() == 2), "{c:?}");
        assert!(c.unbalanced.iter().any(|u| u.joint == hand.joint_index("index.mcp_flex").unwrap()), "{c:?}");
        // The deep flexor pulling twice what balances: the joints it crosses unbalanced.
        let mut t = pre.tensions_n.clone();
        t[hand.tendon_index("fdp").unwrap()] *= 2.0;
        let c = confirm(&hand, &q, &t, 0.2);
        assert!(c.unpinned.is_empty(), "{c:?}");
        assert!(c.unbalanced.iter().any(|u| u.joint == hand.joint_index("index.dip").unwrap()), "{c:?}");
    }
}
