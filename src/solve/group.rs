//! Coupled groups of chains ([`crate::hand::ChainGroup`]): fingers joined by a tendon that
//! splits into slips (one spool pulling several strings through a whiffletree) or by elastic
//! links between strings (the juncturae tendinum). Their energy does not split by chain, so
//! the spring equilibrium, the solve under constant tensions, the exact length solve and the
//! static balance of a pose run over the whole group, on the chains' free coordinates laid
//! end to end (fixed-size, as for one chain; nothing allocates).
//!
//! The model, written once here:
//! - A tendon's length is `l_m = sum_s w_s l_s(q)` over its slips (weights sum to 1; one slip
//!   of weight 1 for a tendon that does not split), its moment arms `sum_s w_s a_s`; its
//!   tension `T_m` pulls slip `s` with `w_s T_m`. The string's elasticity is the tendon's:
//!   `T_m = k_m max(0, l_m - L_m)`, `L_m` the string the spool leaves.
//! - A link between strings `a` and `b` adds `k/2 band(dl_a - dl_b)^2`, `dl` a string's path
//!   length minus its length at the hand's rest pose; its force `F = k band(d)` pulls `b`
//!   along `a`'s excursion and `a` back.
//! - Energy: `E(q) = sum_j K_j/2 (q_j - rest_j)^2 + sum_m k_m/2 max(0, l_m - L_m)^2 +
//!   sum_links k/2 band(d)^2`, least within the joint limits and constraints (projected
//!   Gauss-Newton with Levenberg-Marquardt damping); at the minimum
//!   `sum_m T_m A_m = K (q - rest) - sum_links F (a_a - a_b)`, `A_m` the tendon's arms.

use crate::hand::{Hand, MAX_GROUP_CHAINS, MAX_GROUP_TENDONS, MAX_JOINTS, MAX_TENDONS};

use super::forward::ChainForward;
use super::linalg::{cholesky_solve_sized, Free, Outcome, Stop};

/// Most free coordinates of a group.
pub(crate) const MAX_FREE: usize = MAX_GROUP_CHAINS * MAX_JOINTS;

type GMat = [[f64; MAX_FREE]; MAX_FREE];
type GroupPose = [[f64; MAX_JOINTS]; MAX_GROUP_CHAINS];

/// A group's chains, coordinates, tendons and links, indexed for the solves.
pub(crate) struct Layout<'a> {
    pub hand: &'a Hand,
    /// Chains of the group (hand indices).
    pub chains: &'a [usize],
    /// Tendons acting on the group (hand indices).
    pub tendons: &'a [usize],
    free: [Free; MAX_GROUP_CHAINS],
    /// Offset of each chain's free coordinates.
    offset: [usize; MAX_GROUP_CHAINS],
    /// How many free coordinates the group has.
    pub n: usize,
    /// Per chain and local string: the group tendon it belongs to and its weight.
    string_tendon: [[usize; MAX_TENDONS]; MAX_GROUP_CHAINS],
    string_weight: [[f64; MAX_TENDONS]; MAX_GROUP_CHAINS],
    /// Each group tendon's stiffness (its first slip's chain model's, which the plant may set).
    pub stiffness_n_per_mm: [f64; MAX_GROUP_TENDONS],
    /// Per link of the group: (group chain, local) of strings a and b, stiffness, slack,
    /// and the two strings' lengths at the rest pose.
    links: [LinkAt; MAX_TENDONS],
    link_count: usize,
}

#[derive(Clone, Copy, Default)]
struct LinkAt {
    a: (usize, usize),
    b: (usize, usize),
    link: usize,
    rest_a_mm: f64,
    rest_b_mm: f64,
}

/// Lengths and arms of a group at one pose, in group coordinates.
pub(crate) struct GroupForward {
    /// Each group tendon's length (`sum_s w_s l_s`).
    pub length_mm: [f64; MAX_GROUP_TENDONS],
    /// Each group tendon's moment arms on the free coordinates (`sum_s w_s a_s`).
    pub arm: [[f64; MAX_FREE]; MAX_GROUP_TENDONS],
    /// Each link's excursion difference `dl_a - dl_b` (mm).
    pub link_d_mm: [f64; MAX_TENDONS],
    /// `a_a - a_b` of each link on the free coordinates.
    pub link_arm: [[f64; MAX_FREE]; MAX_TENDONS],
}

impl<'a> Layout<'a> {
    pub(crate) fn new(hand: &'a Hand, group: usize) -> Layout<'a> {
        let g = &hand.groups[group];
        let mut layout = Layout {
            hand,
            chains: &g.chains,
            tendons: &g.tendons,
            free: [Free { joint: [0; MAX_JOINTS], n: 0 }; MAX_GROUP_CHAINS],
            offset: [0; MAX_GROUP_CHAINS],
            n: 0,
            string_tendon: [[0; MAX_TENDONS]; MAX_GROUP_CHAINS],
            string_weight: [[0.0; MAX_TENDONS]; MAX_GROUP_CHAINS],
            stiffness_n_per_mm: [0.0; MAX_GROUP_TENDONS],
            links: [LinkAt::default(); MAX_TENDONS],
            link_count: 0,
        };
        for (gc, &c) in g.chains.iter().enumerate() {
            let chain = &hand.chains[c];
            layout.free[gc] = Free::new(&chain.model);
            layout.offset[gc] = layout.n;
            layout.n += layout.free[gc].n;
            for (local, (&t, &slip)) in chain.tendon_ids.iter().zip(&chain.tendon_slips).enumerate() {
                let gt = g.tendons.iter().position(|&x| x == t).unwrap_or(0);
                layout.string_tendon[gc][local] = gt;
                layout.string_weight[gc][local] = hand.tendons[t].slips[slip].weight;
            }
        }
        for (gt, &t) in g.tendons.iter().enumerate() {
            let s = &hand.tendons[t].slips[0];
            layout.stiffness_n_per_mm[gt] = hand.chains[s.chain].model.tendon_stiffness_n_per_mm[s.local];
        }
        for (k, &l) in g.links.iter().enumerate() {
            let link = &hand.links[l];
            // A string's length at its chain's rest pose (as `Hand::rest_pose`, without
            // allocating it).
            let at = |s: crate::hand::StringRef| {
                let slip = hand.slip(s);
                let gc = g.chains.iter().position(|&c| c == slip.chain).unwrap_or(0);
                let m = &hand.chains[slip.chain].model;
                let mut rest = [0.0; MAX_JOINTS];
                for j in 0..m.joint_count {
                    rest[j] = m.joints[j].rest_rad;
                }
                m.apply_coupling(&mut rest[..m.joint_count]);
                let f = ChainForward::new(m, &rest);
                ((gc, slip.local), f.length_mm[slip.local])
            };
            let (a, rest_a_mm) = at(link.a);
            let (b, rest_b_mm) = at(link.b);
            layout.links[k] = LinkAt { a, b, link: l, rest_a_mm, rest_b_mm };
        }
        layout.link_count = g.links.len();
        layout
    }

    /// The group's chains' joints from the hand's joint vector.
    pub(crate) fn gather(&self, q: &[f64]) -> GroupPose {
        let mut out = [[0.0; MAX_JOINTS]; MAX_GROUP_CHAINS];
        for (gc, &c) in self.chains.iter().enumerate() {
            let r = self.hand.chain_joints(c);
            out[gc][..r.len()].copy_from_slice(&q[r]);
        }
        out
    }

    /// Writes the group's chains' joints back into the hand's joint vector.
    pub(crate) fn scatter(&self, gq: &GroupPose, q: &mut [f64]) {
        for (gc, &c) in self.chains.iter().enumerate() {
            let r = self.hand.chain_joints(c);
            let n = r.len();
            q[r].copy_from_slice(&gq[gc][..n]);
        }
    }

    /// Lengths and arms of the group's tendons and links at `gq`.
    pub(crate) fn forward(&self, gq: &GroupPose) -> GroupForward {
        let mut out = GroupForward {
            length_mm: [0.0; MAX_GROUP_TENDONS],
            arm: [[0.0; MAX_FREE]; MAX_GROUP_TENDONS],
            link_d_mm: [0.0; MAX_TENDONS],
            link_arm: [[0.0; MAX_FREE]; MAX_TENDONS],
        };
        let mut strings = [[(0.0, [0.0; MAX_JOINTS]); MAX_TENDONS]; MAX_GROUP_CHAINS];
        for (gc, &c) in self.chains.iter().enumerate() {
            let m = &self.hand.chains[c].model;
            let f = ChainForward::new(m, &gq[gc]);
            for local in 0..m.tendon_count {
                let arms = self.free[gc].project(m, &f.arm_mm[local]);
                strings[gc][local] = (f.length_mm[local], arms);
                let (gt, w) = (self.string_tendon[gc][local], self.string_weight[gc][local]);
                out.length_mm[gt] += w * f.length_mm[local];
                for i in 0..self.free[gc].n {
                    out.arm[gt][self.offset[gc] + i] += w * arms[i];
                }
            }
        }
        for k in 0..self.link_count {
            let l = &self.links[k];
            let (sa, sb) = (strings[l.a.0][l.a.1], strings[l.b.0][l.b.1]);
            out.link_d_mm[k] = (sa.0 - l.rest_a_mm) - (sb.0 - l.rest_b_mm);
            for i in 0..self.free[l.a.0].n {
                out.link_arm[k][self.offset[l.a.0] + i] += sa.1[i];
            }
            for i in 0..self.free[l.b.0].n {
                out.link_arm[k][self.offset[l.b.0] + i] -= sb.1[i];
            }
        }
        out
    }

    /// Link `k`'s force (N) at excursion difference `d_mm`, and whether it pulls.
    fn link_force(&self, k: usize, d_mm: f64) -> f64 {
        self.hand.links[self.links[k].link].force_n(d_mm)
    }

    /// The passive joint torques `K (q - rest)` on the free coordinates, less the links' pull
    /// `sum F (a_a - a_b)`: what the tendons' tensions must balance.
    pub(crate) fn torque_to_balance(&self, gq: &GroupPose, f: &GroupForward) -> [f64; MAX_FREE] {
        let mut tau = [0.0; MAX_FREE];
        for (gc, &c) in self.chains.iter().enumerate() {
            let m = &self.hand.chains[c].model;
            let mut torque = [0.0; MAX_JOINTS];
            for j in 0..m.joint_count {
                torque[j] = m.joints[j].stiffness_nmm_per_rad * (gq[gc][j] - m.joints[j].rest_rad);
            }
            let projected = self.free[gc].project(m, &torque);
            for i in 0..self.free[gc].n {
                tau[self.offset[gc] + i] = projected[i];
            }
        }
        for k in 0..self.link_count {
            let force = self.link_force(k, f.link_d_mm[k]);
            for i in 0..self.n {
                tau[i] -= force * f.link_arm[k][i];
            }
        }
        tau
    }

    /// `(chain in group, free coordinate in chain)` of group coordinate `i`.
    fn coordinate(&self, i: usize) -> (usize, usize) {
        let gc = (0..self.chains.len()).rev().find(|&gc| self.offset[gc] <= i).unwrap_or(0);
        (gc, i - self.offset[gc])
    }

    pub(crate) fn clamp_pose(&self, gq: &mut GroupPose) {
        for (gc, &c) in self.chains.iter().enumerate() {
            let m = &self.hand.chains[c].model;
            m.clamp(&mut gq[gc][..m.joint_count]);
        }
    }
}

/// What a group solve minimises.
pub(crate) struct Terms {
    /// The joints' passive springs and the links (the physics); without them (`Exact`) only
    /// `1/2 sum_m (l_m - L_m)^2`.
    pub physics: bool,
    /// Each group tendon's string `L_m` (mm).
    pub length_mm: [f64; MAX_GROUP_TENDONS],
    /// Each group tendon's spring (N/mm); one-sided with `physics`, 1 and two-sided without.
    pub stiffness_n_per_mm: [f64; MAX_GROUP_TENDONS],
}

impl Terms {
    /// The energy at `gq`, with its gradient and Gauss-Newton Hessian on the free
    /// coordinates when asked.
    fn eval(&self, layout: &Layout, gq: &GroupPose, grad: Option<(&mut [f64; MAX_FREE], &mut GMat)>) -> f64 {
        let f = layout.forward(gq);
        let n = layout.n;
        let mut cost = 0.0;
        let mut g = [0.0; MAX_FREE];
        let want = grad.is_some();
        let mut h: GMat = [[0.0; MAX_FREE]; MAX_FREE];
        let rank_one = |h: &mut GMat, g: &mut [f64; MAX_FREE], k: f64, r: f64, a: &[f64; MAX_FREE]| {
            // Term k/2 r^2 with dr/dz = -a.
            for i in 0..n {
                g[i] -= k * r * a[i];
                for j in 0..=i {
                    h[i][j] += k * a[i] * a[j];
                }
            }
        };
        if self.physics {
            for (gc, &c) in layout.chains.iter().enumerate() {
                let m = &layout.hand.chains[c].model;
                for i in 0..layout.free[gc].n {
                    let col = layout.offset[gc] + i;
                    // d(K_j/2 (q_j - rest_j)^2)/dz_i over the joints z_i moves.
                    for j in 0..m.joint_count {
                        let d = layout.free[gc].dq_dz(m, j, i);
                        if d != 0.0 {
                            let joint = &m.joints[j];
                            g[col] += joint.stiffness_nmm_per_rad * (gq[gc][j] - joint.rest_rad) * d;
                            h[col][col] += joint.stiffness_nmm_per_rad * d * d;
                        }
                    }
                }
                for j in 0..m.joint_count {
                    let joint = &m.joints[j];
                    cost += 0.5 * joint.stiffness_nmm_per_rad * (gq[gc][j] - joint.rest_rad).powi(2);
                }
            }
            for k in 0..layout.link_count {
                let link = &layout.hand.links[layout.links[k].link];
                let d = f.link_d_mm[k];
                let band = d.signum() * (d.abs() - link.slack_mm).max(0.0);
                cost += 0.5 * link.stiffness_n_per_mm * band * band;
                if band != 0.0 && want {
                    rank_one(&mut h, &mut g, link.stiffness_n_per_mm, band, &f.link_arm[k]);
                }
            }
        }
        for gt in 0..layout.tendons.len() {
            let r = f.length_mm[gt] - self.length_mm[gt];
            if self.physics && r <= 0.0 {
                continue;
            }
            let k = self.stiffness_n_per_mm[gt];
            cost += 0.5 * k * r * r;
            if want {
                rank_one(&mut h, &mut g, k, r, &f.arm[gt]);
            }
        }
        if let Some((go, ho)) = grad {
            for i in 0..n {
                for j in 0..i {
                    h[j][i] = h[i][j];
                }
            }
            *go = g;
            *ho = h;
        }
        cost
    }
}

/// Bounded Gauss-Newton with Levenberg-Marquardt damping over the group's free coordinates,
/// from `gq` (clamped first) in place: as [`super::linalg::minimize`] for one chain.
pub(crate) fn minimize(layout: &Layout, terms: &Terms, gq: &mut GroupPose, stop: Stop) -> Outcome {
    let n = layout.n;
    layout.clamp_pose(gq);
    let mut g = [0.0; MAX_FREE];
    let mut h: GMat = [[0.0; MAX_FREE]; MAX_FREE];
    let mut cost = terms.eval(layout, gq, Some((&mut g, &mut h)));
    let mut mu = 0.0;
    let mut outcome = Outcome { iterations: 0, converged: false, cost, projected_gradient: f64::INFINITY };
    for it in 0..stop.max_iterations {
        outcome.iterations = it + 1;
        let mut active = [false; MAX_FREE];
        let mut pg = 0.0;
        for i in 0..n {
            let (gc, fi) = layout.coordinate(i);
            let m = &layout.hand.chains[layout.chains[gc]].model;
            let (lo, hi) = layout.free[gc].bounds(m, fi, &gq[gc]);
            let v = gq[gc][layout.free[gc].joint[fi]];
            active[i] = (v <= lo + 1e-12 && g[i] > 0.0) || (v >= hi - 1e-12 && g[i] < 0.0);
            if !active[i] {
                pg += g[i] * g[i];
            }
        }
        outcome.projected_gradient = pg.sqrt();
        let curvature = (0..n).map(|a| h[a][a]).fold(0.0, f64::max);
        if cost <= stop.cost || outcome.projected_gradient <= stop.step_rad * curvature {
            outcome.converged = true;
            break;
        }
        let mut map = [0usize; MAX_FREE];
        let mut nr = 0;
        for i in (0..n).filter(|&i| !active[i]) {
            map[nr] = i;
            nr += 1;
        }
        if nr == 0 {
            outcome.converged = true;
            break;
        }
        let scale = (0..nr).map(|a| h[map[a]][map[a]]).fold(0.0, f64::max).max(1e-300);
        let mut accepted = false;
        let mut step = 0.0;
        for _ in 0..12 {
            let mut hr: GMat = [[0.0; MAX_FREE]; MAX_FREE];
            let mut gr = [0.0; MAX_FREE];
            for a in 0..nr {
                gr[a] = -g[map[a]];
                for b in 0..nr {
                    hr[a][b] = h[map[a]][map[b]];
                }
                hr[a][a] += mu * (h[map[a]][map[a]] + 1e-9 * scale) + 1e-14 * scale;
            }
            let Some(delta) = cholesky_solve_sized(&hr, &gr, nr) else {
                mu = if mu == 0.0 { 1e-6 } else { mu * 10.0 };
                continue;
            };
            let mut trial = *gq;
            for a in 0..nr {
                let (gc, fi) = layout.coordinate(map[a]);
                trial[gc][layout.free[gc].joint[fi]] += delta[a];
            }
            for (gc, &c) in layout.chains.iter().enumerate() {
                let m = &layout.hand.chains[c].model;
                m.apply_coupling(&mut trial[gc][..m.joint_count]);
            }
            layout.clamp_pose(&mut trial);
            let cost_new = terms.eval(layout, &trial, None);
            if cost_new <= cost * (1.0 + 1e-14) + 1e-300 {
                step = 0.0;
                for gc in 0..layout.chains.len() {
                    for j in 0..MAX_JOINTS {
                        step = f64::max(step, (trial[gc][j] - gq[gc][j]).abs());
                    }
                }
                *gq = trial;
                cost = terms.eval(layout, gq, Some((&mut g, &mut h)));
                mu *= 0.1;
                if mu < 1e-12 {
                    mu = 0.0;
                }
                accepted = true;
                break;
            }
            mu = if mu == 0.0 { 1e-6 } else { mu * 10.0 };
        }
        outcome.cost = cost;
        if !accepted || step < stop.step_rad {
            outcome.converged = true;
            break;
        }
    }
    outcome.cost = cost;
    outcome
}

/// Most sets of tendons held at the floor [`balance`] tries before it gives up.
const MAX_BALANCE_SETS: usize = 50_000;

/// Tensions of the group's tendons (by group index) balancing the pose `gq`: the set
/// closest to the plan's target with every tension at least its floor, as
/// [`super::simultaneous`]'s balance for one chain (every set of tendons held at the floor,
/// at most as many as the tendons beyond the free coordinates, is tried). The error names
/// the group tendon furthest below the floor in the least-change solution, and its tension.
pub(crate) fn balance(
    layout: &Layout,
    gq: &GroupPose,
    target_n: f64,
    floor_n: f64,
) -> Result<[f64; MAX_GROUP_TENDONS], (usize, f64)> {
    let f = layout.forward(gq);
    let tau = layout.torque_to_balance(gq, &f);
    let n = layout.n;
    let nt = layout.tendons.len();
    let mut best: Option<(f64, [f64; MAX_GROUP_TENDONS])> = None;
    let mut worst = (0, f64::NAN);
    let mut held = [false; MAX_GROUP_TENDONS];
    let mut tried = 0;
    // `A^T A` over every tendon; a set held at the floor takes its own out.
    let mut ata_all: GMat = [[0.0; MAX_FREE]; MAX_FREE];
    for t in 0..nt {
        for a in 0..n {
            for c in 0..n {
                ata_all[a][c] += f.arm[t][a] * f.arm[t][c];
            }
        }
    }
    for size in 0..=nt.saturating_sub(n) {
        // Every set of `size` tendons, as increasing index lists.
        let mut pick: [usize; MAX_GROUP_TENDONS] = [0; MAX_GROUP_TENDONS];
        for (k, p) in pick.iter_mut().enumerate().take(size) {
            *p = k;
        }
        loop {
            tried += 1;
            if tried > MAX_BALANCE_SETS {
                return best.map(|(_, t)| t).ok_or(worst);
            }
            held.iter_mut().for_each(|h| *h = false);
            for &p in &pick[..size] {
                held[p] = true;
            }
            let mut b = tau;
            let mut ata = ata_all;
            for t in 0..nt {
                let level = if held[t] { floor_n } else { target_n };
                for i in 0..n {
                    b[i] -= f.arm[t][i] * level;
                }
                if held[t] {
                    for a in 0..n {
                        for c in 0..n {
                            ata[a][c] -= f.arm[t][a] * f.arm[t][c];
                        }
                    }
                }
            }
            if let Some(y) = cholesky_solve_sized(&ata, &b, n) {
                let mut tension = [0.0; MAX_GROUP_TENDONS];
                let mut lowest = (f64::INFINITY, 0);
                let mut distance = 0.0;
                for t in 0..nt {
                    tension[t] = if held[t] {
                        floor_n
                    } else {
                        target_n + (0..n).map(|i| f.arm[t][i] * y[i]).sum::<f64>()
                    };
                    distance += (tension[t] - target_n).powi(2);
                    if tension[t] < lowest.0 {
                        lowest = (tension[t], t);
                    }
                }
                if size == 0 {
                    worst = (lowest.1, lowest.0);
                }
                if lowest.0 >= floor_n - 1e-9 && best.map_or(true, |(d, _)| distance < d) {
                    best = Some((distance, tension));
                }
            }
            // Next combination.
            let mut k = size;
            while k > 0 && pick[k - 1] == nt - size + k - 1 {
                k -= 1;
            }
            if k == 0 {
                break;
            }
            pick[k - 1] += 1;
            for i in k..size {
                pick[i] = pick[i - 1] + 1;
            }
        }
    }
    best.map(|(_, t)| t).ok_or(worst)
}
