//! Small fixed-size numerics for one chain: a Cholesky solve and a bounded Newton /
//! Gauss-Newton / Levenberg-Marquardt minimiser of `1/2 |r(q)|^2` in the chain's free joints
//! (couplings eliminated, limits and the flexion-dependent abduction range enforced by
//! projection).

use crate::hand::{ChainModel, Hand, MAX_JOINTS, MAX_TENDONS};

/// Most residuals of one chain problem: a passive term per joint plus one per tendon.
pub(crate) const MAX_RES: usize = MAX_JOINTS + MAX_TENDONS;

pub(crate) type Mat = [[f64; MAX_JOINTS]; MAX_JOINTS];

/// Solves `a x = b` for symmetric positive definite `a` (leading `n` x `n`).
pub(crate) fn cholesky_solve(a: &Mat, b: &[f64; MAX_JOINTS], n: usize) -> Option<[f64; MAX_JOINTS]> {
    cholesky_solve_sized(a, b, n)
}

/// [`cholesky_solve`] on `N` x `N` storage (a coupled group's coordinates are more than one
/// chain's).
pub(crate) fn cholesky_solve_sized<const N: usize>(
    a: &[[f64; N]; N],
    b: &[f64; N],
    n: usize,
) -> Option<[f64; N]> {
    let mut l = [[0.0; N]; N];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                // Relative pivot test: a rank-deficient system is refused, not solved wildly.
                if s.is_nan() || s <= 1e-12 * a[i][i].abs() || s <= 0.0 {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0; N];
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s / l[i][i];
    }
    let mut x = [0.0; N];
    for i in (0..n).rev() {
        let mut s = y[i];
        for k in i + 1..n {
            s -= l[k][i] * x[k];
        }
        x[i] = s / l[i][i];
    }
    Some(x)
}

/// The free joints of a chain (every joint but a coupled follower), and the map from free
/// coordinates to joint angles.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Free {
    pub joint: [usize; MAX_JOINTS],
    pub n: usize,
}

impl Free {
    pub(crate) fn new(m: &ChainModel) -> Free {
        let mut f = Free { joint: [0; MAX_JOINTS], n: 0 };
        for j in 0..m.joint_count {
            if m.coupling.is_some_and(|c| c.follower == j) {
                continue;
            }
            f.joint[f.n] = j;
            f.n += 1;
        }
        f
    }

    /// `d q_joint / d z_i`: 1 for the free joint itself, the ratio for a coupled follower.
    #[inline]
    pub(crate) fn dq_dz(&self, m: &ChainModel, joint: usize, i: usize) -> f64 {
        let own = self.joint[i];
        if joint == own {
            return 1.0;
        }
        match m.coupling {
            Some(c) if c.follower == joint && c.leader == own => c.ratio,
            _ => 0.0,
        }
    }

    /// Derivative of a per-joint quantity projected on free coordinates:
    /// `out[i] = sum_j per_joint[j] dq_j/dz_i`.
    #[inline]
    pub(crate) fn project(&self, m: &ChainModel, per_joint: &[f64; MAX_JOINTS]) -> [f64; MAX_JOINTS] {
        let mut out = [0.0; MAX_JOINTS];
        for i in 0..self.n {
            let j = self.joint[i];
            out[i] = per_joint[j];
            if let Some(c) = m.coupling {
                if c.leader == j {
                    out[i] += c.ratio * per_joint[c.follower];
                }
            }
        }
        out
    }

    /// Bounds of free coordinate `i` at pose `q`.
    #[inline]
    pub(crate) fn bounds(&self, m: &ChainModel, i: usize, q: &[f64]) -> (f64, f64) {
        let j = self.joint[i];
        let (mut lo, mut hi) = m.bounds(j, q);
        if let Some(c) = m.coupling {
            if c.leader == j {
                let f = &m.joints[c.follower];
                let (a, b) = (f.min_rad / c.ratio, f.max_rad / c.ratio);
                lo = lo.max(a.min(b));
                hi = hi.min(a.max(b));
            }
        }
        (lo, hi)
    }
}

/// Residuals and their Jacobian in free coordinates.
pub(crate) struct Residuals {
    pub r: [f64; MAX_RES],
    pub jac: [[f64; MAX_JOINTS]; MAX_RES],
    pub m: usize,
}

impl Residuals {
    pub(crate) fn new() -> Residuals {
        Residuals { r: [0.0; MAX_RES], jac: [[0.0; MAX_JOINTS]; MAX_RES], m: 0 }
    }
    fn cost(&self) -> f64 {
        0.5 * self.r[..self.m].iter().map(|x| x * x).sum::<f64>()
    }
}

/// A least-squares problem on one chain.
pub(crate) trait Problem {
    /// Residuals at chain pose `q` (coupling applied), with the Jacobian in free coordinates.
    fn eval(&self, q: &[f64; MAX_JOINTS], out: &mut Residuals);

    /// Adds the second-order part of the Hessian, `sum_k r_k d^2 r_k / dz^2`, at `q` (whose
    /// residuals are `res`) to `h` (free coordinates). Returns whether it added anything;
    /// by default nothing (Gauss-Newton), right for residuals that vanish at the solution.
    fn add_curvature(&self, _q: &[f64; MAX_JOINTS], _res: &Residuals, _h: &mut Mat) -> bool {
        false
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Outcome {
    pub iterations: usize,
    pub converged: bool,
    pub cost: f64,
    /// Norm of the gradient over the coordinates not held by a bound.
    pub projected_gradient: f64,
}

/// Largest Gauss-Newton step (rad) after which [`minimize`] takes Newton steps.
const NEWTON_NEAR_RAD: f64 = 1e-4;

/// Stopping rules of [`minimize`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct Stop {
    pub max_iterations: usize,
    /// Largest joint step (rad) that counts as converged.
    pub step_rad: f64,
    /// Cost below which the problem is solved outright.
    pub cost: f64,
}

/// Bounded Newton (Gauss-Newton plus the problem's curvature term, when it has one and the
/// result is positive definite on the free coordinates; Gauss-Newton otherwise) with
/// Levenberg-Marquardt damping when a step fails to lower the cost. Gauss-Newton alone
/// converges only linearly, at a rate set by how much curvature it misses: near an
/// equilibrium that is barely stable it crawls. Coordinates held at a bound by the gradient
/// are frozen for the step; every trial point is projected into the limits.
pub(crate) fn minimize(m: &ChainModel, p: &impl Problem, q: &mut [f64; MAX_JOINTS], stop: Stop) -> Outcome {
    let free = Free::new(m);
    let n = free.n;
    m.clamp(&mut q[..m.joint_count]);
    let mut res = Residuals::new();
    p.eval(q, &mut res);
    let mut cost = res.cost();
    let mut mu = 0.0;
    let mut trial = Residuals::new();
    let mut last_step = f64::INFINITY;
    let mut outcome = Outcome { iterations: 0, converged: false, cost, projected_gradient: f64::INFINITY };
    for it in 0..stop.max_iterations {
        outcome.iterations = it + 1;
        let mut g = [0.0; MAX_JOINTS];
        let mut h: Mat = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        for k in 0..res.m {
            let row = &res.jac[k];
            for a in 0..n {
                g[a] += row[a] * res.r[k];
                for b in 0..=a {
                    h[a][b] += row[a] * row[b];
                }
            }
        }
        for a in 0..n {
            for b in 0..a {
                h[b][a] = h[a][b];
            }
        }
        let h_gn = h;
        // Newton only once Gauss-Newton steps are short: further out the full Hessian can be
        // barely positive and its long steps cross into another basin, where Gauss-Newton's
        // overestimated curvature keeps the steps short and downhill, as the chain settles.
        let mut newton = last_step < NEWTON_NEAR_RAD && p.add_curvature(q, &res, &mut h);
        let mut active = [false; MAX_JOINTS];
        let mut pg = 0.0;
        for i in 0..n {
            let (lo, hi) = free.bounds(m, i, q);
            let v = q[free.joint[i]];
            active[i] = (v <= lo + 1e-12 && g[i] > 0.0) || (v >= hi - 1e-12 && g[i] < 0.0);
            if !active[i] {
                pg += g[i] * g[i];
            }
        }
        outcome.projected_gradient = pg.sqrt();
        // A Newton step of about `step_rad` or less: nothing left to gain.
        let curvature = (0..n).map(|a| h_gn[a][a]).fold(0.0, f64::max);
        if cost <= stop.cost || outcome.projected_gradient <= stop.step_rad * curvature {
            outcome.converged = true;
            break;
        }
        // Reduced system over the coordinates not held by a bound.
        let mut map = [0usize; MAX_JOINTS];
        let mut nr = 0;
        for i in 0..n {
            if !active[i] {
                map[nr] = i;
                nr += 1;
            }
        }
        if nr == 0 {
            outcome.converged = true;
            break;
        }
        let scale = (0..nr).map(|a| h_gn[map[a]][map[a]]).fold(0.0, f64::max).max(1e-300);
        let mut accepted = false;
        let mut step = 0.0;
        for _ in 0..12 {
            let hess = if newton { &h } else { &h_gn };
            let mut hr: Mat = [[0.0; MAX_JOINTS]; MAX_JOINTS];
            let mut gr = [0.0; MAX_JOINTS];
            for a in 0..nr {
                gr[a] = -g[map[a]];
                for b in 0..nr {
                    hr[a][b] = hess[map[a]][map[b]];
                }
                hr[a][a] += mu * (h_gn[map[a]][map[a]] + 1e-9 * scale) + 1e-14 * scale;
            }
            let Some(delta) = cholesky_solve(&hr, &gr, nr) else {
                if newton {
                    // Not positive definite here (away from a stable minimum): Gauss-Newton.
                    newton = false;
                } else {
                    mu = if mu == 0.0 { 1e-6 } else { mu * 10.0 };
                }
                continue;
            };
            let mut qn = *q;
            for a in 0..nr {
                qn[free.joint[map[a]]] += delta[a];
            }
            m.apply_coupling(&mut qn[..m.joint_count]);
            m.clamp(&mut qn[..m.joint_count]);
            p.eval(&qn, &mut trial);
            let cost_new = trial.cost();
            if cost_new <= cost * (1.0 + 1e-14) + 1e-300 {
                step = (0..m.joint_count).map(|j| (qn[j] - q[j]).abs()).fold(0.0, f64::max);
                *q = qn;
                cost = cost_new;
                std::mem::swap(&mut res, &mut trial);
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
        last_step = step;
        if !accepted || step < stop.step_rad {
            // No step lowers the cost any more, or the last one was negligible.
            outcome.converged = true;
            break;
        }
    }
    outcome.cost = cost;
    outcome
}

/// The `k`-th fallback start for chain `chain`: its rest pose, the middle of its ranges,
/// then the chain's part of each named pose.
pub(crate) fn alternative_start(hand: &Hand, chain: usize, k: usize) -> Option<[f64; MAX_JOINTS]> {
    let c = &hand.chains[chain];
    let m = &c.model;
    let mut q = [0.0; MAX_JOINTS];
    match k {
        0 => {
            for j in 0..m.joint_count {
                q[j] = m.joints[j].rest_rad;
            }
        }
        1 => {
            for j in 0..m.joint_count {
                q[j] = 0.5 * (m.joints[j].min_rad + m.joints[j].max_rad);
            }
        }
        _ => {
            let pose = hand.poses.get(k - 2)?;
            q[..m.joint_count].copy_from_slice(&pose.joints_rad[hand.chain_joints(chain)]);
        }
    }
    m.apply_coupling(&mut q[..m.joint_count]);
    m.clamp(&mut q[..m.joint_count]);
    Some(q)
}

/// Eigenvalues and eigenvectors (columns) of the symmetric `n`×`n` matrix `a`, by cyclic
/// Jacobi rotations: a few sweeps for the 5×5 of a chain.
pub(crate) fn symmetric_eigen(
    mut a: [[f64; MAX_JOINTS]; MAX_JOINTS],
    n: usize,
) -> ([f64; MAX_JOINTS], [[f64; MAX_JOINTS]; MAX_JOINTS]) {
    let mut v = [[0.0; MAX_JOINTS]; MAX_JOINTS];
    for i in 0..n {
        v[i][i] = 1.0;
    }
    for _sweep in 0..50 {
        let off: f64 = (0..n)
            .flat_map(|p| (0..n).filter(move |&q| q != p).map(move |q| (p, q)))
            .map(|(p, q)| a[p][q] * a[p][q])
            .sum();
        let scale: f64 = (0..n).map(|p| a[p][p] * a[p][p]).sum::<f64>().max(1e-300);
        if off <= 1e-24 * scale {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k][p], v[k][q]);
                    v[k][p] = c * vkp - s * vkq;
                    v[k][q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut values = [0.0; MAX_JOINTS];
    for i in 0..n {
        values[i] = a[i][i];
    }
    (values, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eigen_decomposition_rebuilds_its_matrix() {
        let mut a = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        let rows =
            [[2.0, -1.0, 0.5, 0.0], [-1.0, 3.0, 0.2, 0.1], [0.5, 0.2, 1.0, -0.3], [0.0, 0.1, -0.3, 0.5]];
        for i in 0..4 {
            a[i][..4].copy_from_slice(&rows[i]);
        }
        let (values, v) = symmetric_eigen(a, 4);
        for i in 0..4 {
            for j in 0..4 {
                let rebuilt: f64 = (0..4).map(|k| v[i][k] * values[k] * v[j][k]).sum();
                assert!((rebuilt - a[i][j]).abs() < 1e-9, "{i},{j}: {rebuilt} vs {}", a[i][j]);
            }
        }
    }
}
