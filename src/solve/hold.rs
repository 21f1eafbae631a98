//! What a hand can still hold when some of its tendons pull nothing (a lost muscle, a
//! broken string): the physics behind the muscle-loss report.
//!
//! A pose is held when the tendons that still pull, each with a tension between zero and
//! its limit (`max_tension_n`), balance the joints' passive springs there: the equilibrium
//! of [`super::solve_tensions`], settled from the rest pose (muscles start relaxed) within
//! the joint limits and constraints. A lost tendon's tension is zero. So a lost deep flexor
//! leaves the DIP at or below its rest angle unless another tendon crossing it can flex it,
//! and a lost tendon costs no range where another tendon does its job.
//!
//! - [`held_ranges`]: each joint's lowest and highest angle over every held pose. The
//!   extremes are searched over the tensions: every corner of the tension box (each tendon
//!   slack or at its limit), then, where no corner puts the joint at its static limit
//!   (an abduction range that narrows as the MCP flexes), a coordinate search over each
//!   tension from the best corner.
//! - [`nearest_held_pose`]: the held pose closest to a target (least squares in joint
//!   angles), by projected Levenberg-Marquardt over the tensions.
//! - [`hand_within`]: the hand with its joint limits narrowed to given ranges, for fingertip
//!   IK that may only use what the remaining tendons can hold.
//!
//! Everything runs chain by chain; a chain keeps its static limits where its tendons can
//! drive it there. A tendon that splits pulls each slip with its share of its tension, so
//! each chain's held ranges stand as they are; but the search here lets a split tendon take
//! a different tension in each of its chains (in [`nearest_held_pose`] the tension reported
//! is the last chain's), and it leaves out links between strings.

use crate::hand::{ChainModel, Hand, MAX_JOINTS, MAX_TENDONS};

use super::forward::check_len;
use super::linalg::Stop;
use super::simultaneous::chain_under_tensions;
use super::SolveError;

/// The lowest and highest angle a joint can be held at (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldRange {
    /// The lowest angle held, in radians.
    pub min_rad: f64,
    /// The highest angle held, in radians.
    pub max_rad: f64,
}

impl HeldRange {
    /// How wide the range is, in radians.
    pub fn span_rad(&self) -> f64 {
        self.max_rad - self.min_rad
    }
}

/// A held pose and the tensions that hold it.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldPose {
    /// The pose, one angle per joint of the hand (radians).
    pub joints_rad: Vec<f64>,
    /// Each tendon's tension, in newtons (zero for a lost tendon).
    pub tensions_n: Vec<f64>,
}

/// The lost-tendon mask (by tendon index) of `without`: each index a tendon of the hand,
/// given once.
pub fn lost_tendons(hand: &Hand, without: &[usize]) -> Result<Vec<bool>, SolveError> {
    let mut lost = vec![false; hand.tendon_count()];
    for &t in without {
        let slot =
            lost.get_mut(t).ok_or(SolveError::NoSuchTendon { index: t, count: hand.tendon_count() })?;
        if std::mem::replace(slot, true) {
            return Err(SolveError::TendonGivenTwice { tendon: hand.tendons[t].name.clone() });
        }
    }
    Ok(lost)
}

/// The settle of a constant-tension solve: enough iterations for joints driven to their
/// limits by tensions far above what the passive springs resist.
const SETTLE: Stop = Stop { max_iterations: 200, step_rad: 1e-12, cost: 0.0 };

/// One chain with the tendons that still pull.
struct ChainHold<'a> {
    m: &'a ChainModel,
    /// Local indices of the tendons that pull.
    pulling: Vec<usize>,
    /// Each local tendon's tension limit (N).
    max_n: [f64; MAX_TENDONS],
    rest: [f64; MAX_JOINTS],
}

impl<'a> ChainHold<'a> {
    fn new(hand: &'a Hand, chain: usize, lost: &[bool]) -> ChainHold<'a> {
        let c = &hand.chains[chain];
        let m = &c.model;
        let mut max_n = [0.0; MAX_TENDONS];
        let mut pulling = Vec::new();
        for (local, &t) in c.tendon_ids.iter().enumerate() {
            // A slip pulls its share of its tendon's tension.
            max_n[local] =
                hand.tendons[t].max_tension_n * hand.tendons[t].slips[c.tendon_slips[local]].weight;
            if !lost[t] {
                pulling.push(local);
            }
        }
        let mut rest = [0.0; MAX_JOINTS];
        for j in 0..m.joint_count {
            rest[j] = m.joints[j].rest_rad;
        }
        m.apply_coupling(&mut rest[..m.joint_count]);
        ChainHold { m, pulling, max_n, rest }
    }

    /// The pose the chain settles to under `tensions_n` (by local tendon), from rest.
    fn settle(&self, tensions_n: &[f64; MAX_TENDONS]) -> [f64; MAX_JOINTS] {
        let mut q = self.rest;
        chain_under_tensions(self.m, tensions_n, &mut q, SETTLE);
        q
    }

    /// Every corner of the tension box: each pulling tendon slack or at its limit.
    fn corners(&self) -> Vec<([f64; MAX_TENDONS], [f64; MAX_JOINTS])> {
        (0u32..1 << self.pulling.len())
            .map(|mask| {
                let mut t = [0.0; MAX_TENDONS];
                for (k, &local) in self.pulling.iter().enumerate() {
                    if mask & (1 << k) != 0 {
                        t[local] = self.max_n[local];
                    }
                }
                (t, self.settle(&t))
            })
            .collect()
    }

    /// The tensions that maximise `score` of the settled pose, from `start`: one 1-D
    /// search per tendon in turn (a geometric grid over `[0, max]`, then golden section
    /// around the best grid point), a few sweeps.
    fn climb(
        &self,
        start: [f64; MAX_TENDONS],
        score: &dyn Fn(&[f64; MAX_JOINTS]) -> f64,
    ) -> [f64; MAX_TENDONS] {
        let mut t = start;
        let mut best = score(&self.settle(&t));
        for _sweep in 0..3 {
            let before = best;
            for &i in &self.pulling {
                let at = |x: f64, t: &[f64; MAX_TENDONS]| {
                    let mut trial = *t;
                    trial[i] = x;
                    score(&self.settle(&trial))
                };
                let max = self.max_n[i];
                let mut grid: Vec<f64> = (0..=12).map(|k| max * 0.5f64.powi(12 - k)).collect();
                grid.insert(0, 0.0);
                let values: Vec<f64> = grid.iter().map(|&x| at(x, &t)).collect();
                let b = (0..grid.len()).fold(0, |b, k| if values[k] > values[b] { k } else { b });
                let (mut lo, mut hi) = (grid[b.saturating_sub(1)], grid[(b + 1).min(grid.len() - 1)]);
                let (mut x_best, mut v_best) = (grid[b], values[b]);
                const PHI: f64 = 0.618_033_988_749_894_9;
                let (mut x1, mut x2) = (hi - PHI * (hi - lo), lo + PHI * (hi - lo));
                let (mut v1, mut v2) = (at(x1, &t), at(x2, &t));
                for _ in 0..30 {
                    if v1 >= v2 {
                        hi = x2;
                        (x2, v2) = (x1, v1);
                        x1 = hi - PHI * (hi - lo);
                        v1 = at(x1, &t);
                    } else {
                        lo = x1;
                        (x1, v1) = (x2, v2);
                        x2 = lo + PHI * (hi - lo);
                        v2 = at(x2, &t);
                    }
                }
                for (x, v) in [(x1, v1), (x2, v2)] {
                    if v > v_best {
                        (x_best, v_best) = (x, v);
                    }
                }
                if v_best > best {
                    best = v_best;
                    t[i] = x_best;
                }
            }
            if best <= before + 1e-12 {
                break;
            }
        }
        t
    }

    /// Each local joint's held range.
    fn ranges(&self) -> [HeldRange; MAX_JOINTS] {
        let m = self.m;
        let corners = self.corners();
        let mut out = [HeldRange { min_rad: 0.0, max_rad: 0.0 }; MAX_JOINTS];
        for j in 0..m.joint_count {
            let (lo, hi) = static_limits(m, j);
            let mut range = HeldRange { min_rad: f64::INFINITY, max_rad: f64::NEG_INFINITY };
            for sign in [-1.0, 1.0] {
                let score = |q: &[f64; MAX_JOINTS]| sign * q[j];
                let (t, q) = corners
                    .iter()
                    .max_by(|a, b| score(&a.1).total_cmp(&score(&b.1)))
                    .copied()
                    .unwrap_or(([0.0; MAX_TENDONS], self.rest));
                let static_limit = if sign > 0.0 { hi } else { lo };
                let mut value = q[j];
                if (q[j] - static_limit).abs() > 1e-9 && !self.pulling.is_empty() {
                    let climbed = self.settle(&self.climb(t, &score))[j];
                    if sign * climbed > sign * value {
                        value = climbed;
                    }
                }
                if sign > 0.0 {
                    range.max_rad = value;
                } else {
                    range.min_rad = value;
                }
            }
            out[j] = range;
        }
        out
    }

    /// The tensions whose settled pose is closest to `target` (least squares over the
    /// chain's joints): projected Levenberg-Marquardt from slack tendons, with a
    /// forward-difference Jacobian (the settled pose is piecewise smooth in the tensions:
    /// its kinks are joints arriving at their limits), then coordinate sweeps to step off
    /// a kink, then Levenberg-Marquardt again.
    fn nearest(&self, target: &[f64; MAX_JOINTS]) -> ([f64; MAX_TENDONS], [f64; MAX_JOINTS]) {
        let nj = self.m.joint_count;
        let cost_of = |q: &[f64; MAX_JOINTS]| 0.5 * (0..nj).map(|j| (q[j] - target[j]).powi(2)).sum::<f64>();
        let mut t = self.lm([0.0; MAX_TENDONS], target);
        if cost_of(&self.settle(&t)) > 1e-14 {
            t = self.climb(t, &|q| -cost_of(q));
            t = self.lm(t, target);
        }
        (t, self.settle(&t))
    }

    fn lm(&self, start: [f64; MAX_TENDONS], target: &[f64; MAX_JOINTS]) -> [f64; MAX_TENDONS] {
        let nj = self.m.joint_count;
        let np = self.pulling.len();
        let residual = |q: &[f64; MAX_JOINTS]| {
            let mut r = [0.0; MAX_JOINTS];
            for j in 0..nj {
                r[j] = q[j] - target[j];
            }
            r
        };
        let cost_of = |r: &[f64; MAX_JOINTS]| 0.5 * r[..nj].iter().map(|x| x * x).sum::<f64>();
        let mut t = start;
        let mut r = residual(&self.settle(&t));
        let mut cost = cost_of(&r);
        let mut mu = 1e-3;
        for _ in 0..60 {
            if cost < 1e-16 {
                break;
            }
            // Jacobian of the residual in the pulling tensions.
            let mut jac = [[0.0; MAX_TENDONS]; MAX_JOINTS];
            for (k, &i) in self.pulling.iter().enumerate() {
                let h = 1e-6 * self.max_n[i].max(1.0);
                let step = if t[i] + h <= self.max_n[i] { h } else { -h };
                let mut trial = t;
                trial[i] += step;
                let q = self.settle(&trial);
                for j in 0..nj {
                    jac[j][k] = (q[j] - target[j] - r[j]) / step;
                }
            }
            let mut g = [0.0; MAX_TENDONS];
            let mut h = [[0.0; MAX_TENDONS]; MAX_TENDONS];
            for a in 0..np {
                for j in 0..nj {
                    g[a] += jac[j][a] * r[j];
                }
                for b in 0..np {
                    h[a][b] = (0..nj).map(|j| jac[j][a] * jac[j][b]).sum();
                }
            }
            // Tensions held at a bound by the gradient do not move this step.
            let free: Vec<usize> = (0..np)
                .filter(|&a| {
                    let i = self.pulling[a];
                    !((t[i] <= 0.0 && g[a] > 0.0) || (t[i] >= self.max_n[i] && g[a] < 0.0))
                })
                .collect();
            if free.is_empty() {
                break;
            }
            let mut accepted = false;
            for _ in 0..10 {
                let Some(delta) = damped_solve(&h, &g, &free, mu) else {
                    mu *= 10.0;
                    continue;
                };
                let mut trial = t;
                for (k, &a) in free.iter().enumerate() {
                    let i = self.pulling[a];
                    trial[i] = (t[i] + delta[k]).clamp(0.0, self.max_n[i]);
                }
                let rn = residual(&self.settle(&trial));
                let cn = cost_of(&rn);
                if cn < cost {
                    let moved = (0..MAX_TENDONS).map(|i| (trial[i] - t[i]).abs()).fold(0.0, f64::max);
                    (t, r, cost) = (trial, rn, cn);
                    mu = (mu * 0.1).max(1e-12);
                    accepted = moved > 1e-12;
                    break;
                }
                mu *= 10.0;
            }
            if !accepted {
                break;
            }
        }
        t
    }
}

/// A joint's limits with its coupling applied (a leader limited by its follower's range,
/// a follower by its leader's): what no tension can exceed.
fn static_limits(m: &ChainModel, j: usize) -> (f64, f64) {
    let own = (m.joints[j].min_rad, m.joints[j].max_rad);
    let Some(c) = m.coupling else { return own };
    let (l, f) = (&m.joints[c.leader], &m.joints[c.follower]);
    let by_follower = ordered(f.min_rad / c.ratio, f.max_rad / c.ratio);
    let leader = (l.min_rad.max(by_follower.0), l.max_rad.min(by_follower.1));
    if j == c.leader {
        leader
    } else if j == c.follower {
        let (a, b) = ordered(c.ratio * leader.0, c.ratio * leader.1);
        (a.max(own.0), b.min(own.1))
    } else {
        own
    }
}

fn ordered(a: f64, b: f64) -> (f64, f64) {
    if a <= b {
        (a, b)
    } else {
        (b, a)
    }
}

/// Solves `(H + mu diag(H)) x = -g` on the coordinates `free` (Gaussian elimination with
/// partial pivoting; `None` when singular).
fn damped_solve(
    h: &[[f64; MAX_TENDONS]; MAX_TENDONS],
    g: &[f64; MAX_TENDONS],
    free: &[usize],
    mu: f64,
) -> Option<Vec<f64>> {
    let n = free.len();
    let scale = free.iter().map(|&a| h[a][a]).fold(0.0, f64::max).max(1e-300);
    let mut a: Vec<Vec<f64>> = free
        .iter()
        .map(|&r| {
            let mut row: Vec<f64> = free.iter().map(|&c| h[r][c]).collect();
            row.push(-g[r]);
            row
        })
        .collect();
    for (k, &r) in free.iter().enumerate() {
        a[k][k] += mu * (h[r][r] + 1e-9 * scale);
    }
    for col in 0..n {
        let p = (col..n).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[p][col].abs() < 1e-300 {
            return None;
        }
        a.swap(col, p);
        for row in col + 1..n {
            let f = a[row][col] / a[col][col];
            for c in col..=n {
                a[row][c] -= f * a[col][c];
            }
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|c| a[row][c] * x[c]).sum();
        x[row] = (a[row][n] - s) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Each joint's held range (global joint order) with the tendons of `lost` (by tendon
/// index) pulling nothing.
pub fn held_ranges(hand: &Hand, lost: &[bool]) -> Result<Vec<HeldRange>, SolveError> {
    let mut out = Vec::with_capacity(hand.joint_count());
    for ci in 0..hand.chains.len() {
        out.extend(chain_held_ranges(hand, ci, lost)?);
    }
    Ok(out)
}

/// The held range of each joint of chain `chain` (in the chain's joint order), with the
/// tendons of `lost` (by tendon index) pulling nothing: [`held_ranges`] for one chain.
pub fn chain_held_ranges(hand: &Hand, chain: usize, lost: &[bool]) -> Result<Vec<HeldRange>, SolveError> {
    check_len("lost tendons", hand.tendon_count(), lost.len())?;
    let c =
        hand.chains.get(chain).ok_or(SolveError::NoSuchChain { index: chain, count: hand.chains.len() })?;
    Ok(ChainHold::new(hand, chain, lost).ranges()[..c.model.joint_count].to_vec())
}

/// The held pose nearest `target_rad` (least squares in joint angles), with the tendons of
/// `lost` pulling nothing, and the tensions that hold it. Only the chains listed in `chains`
/// are solved; the others keep `target_rad` (and report zero tensions).
pub fn nearest_held_pose(
    hand: &Hand,
    target_rad: &[f64],
    lost: &[bool],
    chains: &[usize],
) -> Result<HeldPose, SolveError> {
    check_len("target pose", hand.joint_count(), target_rad.len())?;
    check_len("lost tendons", hand.tendon_count(), lost.len())?;
    let mut out = HeldPose { joints_rad: target_rad.to_vec(), tensions_n: vec![0.0; hand.tendon_count()] };
    for &ci in chains {
        let c = hand.chains.get(ci).ok_or(SolveError::NoSuchChain { index: ci, count: hand.chains.len() })?;
        let range = hand.chain_joints(ci);
        let mut target = [0.0; MAX_JOINTS];
        target[..range.len()].copy_from_slice(&target_rad[range.clone()]);
        let (t, q) = ChainHold::new(hand, ci, lost).nearest(&target);
        out.joints_rad[range.clone()].copy_from_slice(&q[..range.len()]);
        for (local, &g) in c.tendon_ids.iter().enumerate() {
            out.tensions_n[g] = t[local] / hand.tendons[g].slips[c.tendon_slips[local]].weight;
        }
    }
    Ok(out)
}

/// `hand` with each joint's limits narrowed to `ranges` (global joint order, as
/// [`held_ranges`] gives them). An abduction range that narrows with MCP flexion narrows as
/// before over the flexion still held (its `k` is rescaled to the new flexion limit).
pub fn hand_within(hand: &Hand, ranges: &[HeldRange]) -> Result<Hand, SolveError> {
    check_len("joint ranges", hand.joint_count(), ranges.len())?;
    let mut out = hand.clone();
    for ci in 0..out.chains.len() {
        let first = out.chains[ci].first_joint;
        let m = &mut out.chains[ci].model;
        let old_flex_max = m.abduction_limit.map(|a| m.joints[a.flexion].max_rad);
        for j in 0..m.joint_count {
            let r = ranges[first + j];
            let joint = &mut m.joints[j];
            joint.min_rad = r.min_rad.max(joint.min_rad);
            joint.max_rad = r.max_rad.min(joint.max_rad).max(joint.min_rad);
            joint.rest_rad = joint.rest_rad.clamp(joint.min_rad, joint.max_rad);
        }
        if let (Some(a), Some(old)) = (m.abduction_limit.as_mut(), old_flex_max) {
            let new = m.joints[a.flexion].max_rad;
            // The scale `1 - k f / f_max` kept for every flexion still held.
            if old > 0.0 && new > 0.0 {
                a.k *= new / old;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hand(name: &str) -> Hand {
        Hand::load(format!("{}/hands/{name}.ron", env!("CARGO_MANIFEST_DIR"))).unwrap()
    }

    #[test]
    fn the_intact_robot_hand_holds_every_joint_over_its_static_limits() {
        let h = hand("robot-hand");
        let ranges = held_ranges(&h, &vec![false; h.tendon_count()]).unwrap();
        for (j, r) in ranges.iter().enumerate() {
            let info = &h.joints[j];
            let (lo, hi) = static_limits(&h.chains[info.chain].model, info.local);
            assert!((r.min_rad - lo).abs() < 1e-6, "{}: {r:?}", info.name);
            assert!((r.max_rad - hi).abs() < 1e-6, "{}: {r:?}", info.name);
        }
        // The thumb's MCP stops where its coupled IP does: -22 / 0.9 degrees.
        let mcp = h.joint_index("thumb.mcp").unwrap();
        assert!((ranges[mcp].min_rad.to_degrees() + 22.0 / 0.9).abs() < 1e-6);
    }

    #[test]
    fn a_held_pose_is_found_exactly_and_a_lost_flexor_leaves_the_pip_straight() {
        let h = hand("robot-hand");
        let index = h.chain_index("index").unwrap();
        let pose = h.pose_from_degrees(&[("index.mcp_flex", 30.0), ("index.pip", 40.0)]).unwrap();
        let intact = nearest_held_pose(&h, &pose, &vec![false; h.tendon_count()], &[index]).unwrap();
        for j in h.chain_joints(index) {
            assert!((intact.joints_rad[j] - pose[j]).abs() < 1e-6, "{}", h.joints[j].name);
        }
        let lost = lost_tendons(&h, &[h.tendon_index("flex_index").unwrap()]).unwrap();
        let held = nearest_held_pose(&h, &pose, &lost, &[index]).unwrap();
        let pip = h.joint_index("index.pip").unwrap();
        // Only the extensor crosses the PIP now: it can straighten it, not flex it.
        assert!(held.joints_rad[pip] <= 1e-9, "{}", held.joints_rad[pip].to_degrees());
        assert_eq!(held.tensions_n[h.tendon_index("flex_index").unwrap()], 0.0);
        assert!(matches!(lost_tendons(&h, &[99]), Err(SolveError::NoSuchTendon { .. })));
        assert!(matches!(lost_tendons(&h, &[0, 0]), Err(SolveError::TendonGivenTwice { .. })));
    }

    /// Each joint's lowest and highest settled angle over a grid of `levels` tensions per
    /// pulling tendon (every combination): the range search done by brute force.
    fn grid_ranges(hand: &Hand, chain: usize, lost: &[bool], levels: usize) -> Vec<(f64, f64)> {
        let hold = ChainHold::new(hand, chain, lost);
        let n = hold.m.joint_count;
        let mut out = vec![(f64::INFINITY, f64::NEG_INFINITY); n];
        let count = levels.pow(hold.pulling.len() as u32);
        for mut code in 0..count {
            let mut t = [0.0; MAX_TENDONS];
            for &local in &hold.pulling {
                t[local] = hold.max_n[local] * (code % levels) as f64 / (levels - 1) as f64;
                code /= levels;
            }
            let q = hold.settle(&t);
            for j in 0..n {
                out[j] = (out[j].0.min(q[j]), out[j].1.max(q[j]));
            }
        }
        out
    }

    #[test]
    fn held_ranges_agree_with_a_brute_force_grid_over_the_tensions() {
        let h = hand("test-finger");
        let idx = |n: &str| h.tendon_index(n).unwrap();
        for without in [vec![], vec![idx("fdp")], vec![idx("radial_interosseous")], vec![idx("edc")]] {
            let lost = lost_tendons(&h, &without).unwrap();
            let held = chain_held_ranges(&h, 0, &lost).unwrap();
            let grid = grid_ranges(&h, 0, &lost, 5);
            for (j, (r, g)) in held.iter().zip(&grid).enumerate() {
                let name = &h.joints[j].name;
                // The search finds at least what the grid does, and not much more: the
                // grid's 15 N steps leave at most a degree or two between its points.
                assert!(
                    r.min_rad <= g.0 + 1e-6 && r.max_rad >= g.1 - 1e-6,
                    "{without:?} {name}: {r:?} vs {g:?}"
                );
                assert!(
                    g.0 - r.min_rad < 2f64.to_radians() && r.max_rad - g.1 < 2f64.to_radians(),
                    "{without:?} {name}: {r:?} vs {g:?}"
                );
            }
        }
    }

    #[test]
    fn a_held_pose_balances_the_tensions_against_the_joint_springs() {
        // The equilibrium checked from the moment arms, outside the solver: at every joint
        // strictly inside its limits, the tendons' torque equals the passive spring's (to
        // the settle's soft-spring tension, which drifts a part in a few thousand).
        let h = hand("test-finger");
        let m = &h.chains[0].model;
        let lost = lost_tendons(&h, &[h.tendon_index("fds").unwrap()]).unwrap();
        let mut inside = 0;
        for pose in &h.poses {
            let held = nearest_held_pose(&h, &pose.joints_rad, &lost, &[0]).unwrap();
            let q = &held.joints_rad;
            let mut f = crate::solve::Forward::new(&h);
            crate::solve::forward(&h, q, &mut f).unwrap();
            for j in 0..m.joint_count {
                let (lo, hi) = m.bounds(j, q);
                if q[j] < lo + 1e-4 || q[j] > hi - 1e-4 {
                    continue;
                }
                inside += 1;
                let tendon_nmm: f64 =
                    (0..h.tendon_count()).map(|t| held.tensions_n[t] * f.moment_arms.get(t, j)).sum();
                let spring_nmm = m.joints[j].stiffness_nmm_per_rad * (q[j] - m.joints[j].rest_rad);
                assert!(
                    (tendon_nmm - spring_nmm).abs() < 5e-3 * (1.0 + spring_nmm.abs()),
                    "{} {}: tendons {tendon_nmm} N mm, spring {spring_nmm} N mm",
                    pose.name,
                    h.joints[j].name
                );
            }
        }
        assert!(inside > 3, "only {inside} joints inside their limits: the check checked little");
    }
}
