//! Simultaneous inverse: all tendon lengths at once -> the pose, which tendons are taut, and
//! the tensions that hold it. Two formulations, chosen by [`SimultaneousMode`]:
//!
//! - **`Spring`** (the physics; the simulator's plant uses it): a tendon only pulls, as a
//!   one-sided spring of stiffness `k_i` on the string available, `L_i`. The chain settles at
//!   the minimum of `E(q) = sum_j K_j/2 (q_j - rest_j)^2 + sum_i k_i/2 max(0, l_i(q) - L_i)^2`
//!   within the joint limits and constraints (projected Gauss-Newton, the Hessian
//!   `K + sum_taut k_i a_i a_i^T` with `a_i` the moment arms; near the minimum Newton, adding
//!   `sum_taut T_i d^2 l_i/dq^2`, each tension times its path's curvature). Tensions are
//!   `k_i max(0, l_i - L_i)`; taut means tension > 0. At the minimum the tendons' torques
//!   balance the passive joints: `R^T T = K (q - rest)` (plus limit reactions).
//! - **`Exact`** (the commanded lengths as hard constraints, every tendon of the chain taut):
//!   least squares `l(q) = L` within the limits (bounded Gauss-Newton / Levenberg-Marquardt).
//!   For a chain whose moment-arm matrix has full column rank, lengths computed from a pose
//!   give back exactly that pose. The reported tensions are the static balance of the passive
//!   joints: the set closest to the pretension in [`SimultaneousOptions::pretension_n`] with
//!   `R^T T = K (q - rest)` and every tension at least half of it (none when that is
//!   infeasible; the pose is reported all the same).
//!
//! Commanding a pose with the spring model in mind: [`lengths_for_pose`] picks tensions for
//! the pose (the same static balance) and shortens each string by its stretch,
//! `L_i = l_i(q) - T_i / k_i`. Solving those lengths in `Spring` mode returns the pose and the
//! tensions (round trip, tested), wherever the chain is fully controllable at that pose.
//!
//! Each chain solves alone, except the chains of a coupled group (tendons that split into
//! slips, links between strings): those solve together in the same formulations, on the
//! energy and balance written in the `group` module (a tendon's length the weighted mean of
//! its slips', each slip pulled with its share of the tension, the links' springs added).
//!
//! When no pose satisfies the lengths ([`SolveError::Unsatisfiable`]): in `Exact` mode the
//! tendons whose path cannot match its length (residual above the tolerance); in `Spring`
//! mode the tendons whose tension would exceed their maximum. The closest pose is in the
//! output either way.

use crate::hand::{Chain, ChainModel, Hand, Routing, MAX_GROUP_TENDONS, MAX_JOINTS, MAX_TENDONS};

use super::forward::{check_len, ChainForward};
use super::group::{self, Layout, Terms};
use super::linalg::{cholesky_solve, minimize, Free, Mat, Outcome, Problem, Residuals, Stop};
use super::SolveError;

/// Which formulation [`solve_lengths`] uses (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SimultaneousMode {
    /// Tendons as one-sided springs: the pose where the chain's energy is least.
    #[default]
    Spring,
    /// Commanded lengths as hard constraints, every tendon taut.
    Exact,
}

/// The settings of [`solve_lengths`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimultaneousOptions {
    /// Which formulation to solve.
    pub mode: SimultaneousMode,
    /// The most Gauss-Newton iterations per chain.
    pub max_iterations: usize,
    /// Joint step (rad) below which the solve has converged.
    pub step_tolerance_rad: f64,
    /// `Exact`: largest |l_i(q) - L_i| (mm) still counted as satisfied.
    pub length_tolerance_mm: f64,
    /// `Exact`: the pretension the reported tensions stay close to (N).
    pub pretension_n: f64,
}

impl Default for SimultaneousOptions {
    fn default() -> Self {
        SimultaneousOptions {
            mode: SimultaneousMode::Spring,
            max_iterations: 200,
            step_tolerance_rad: 1e-12,
            length_tolerance_mm: 1e-6,
            pretension_n: 5.0,
        }
    }
}

/// A tendon that over-constrains the closest pose.
#[derive(Debug, Clone, PartialEq)]
pub struct OverConstraint {
    /// The tendon's name.
    pub tendon: String,
    /// Path length minus commanded length at the closest pose (mm).
    pub excess_mm: f64,
    /// Its tension at the closest pose, in newtons.
    pub tension_n: f64,
}

impl std::fmt::Display for OverConstraint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` {:+.4} mm at {:.3} N", self.tendon, self.excess_mm, self.tension_n)
    }
}

/// The outcome of a simultaneous solve. Sized once for a hand; `joints_rad` is also the warm
/// start of the next solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Equilibrium {
    /// The pose, one angle per joint of the hand (radians).
    pub joints_rad: Vec<f64>,
    /// Each tendon's tension, in newtons.
    pub tensions_n: Vec<f64>,
    /// Whether each tendon is taut (tension above 0).
    pub taut: Vec<bool>,
    /// Path length of each tendon at the pose.
    pub path_lengths_mm: Vec<f64>,
    /// Path length minus commanded length.
    pub residual_mm: Vec<f64>,
    /// Largest iteration count over the chains.
    pub iterations: usize,
}

impl Equilibrium {
    /// Buffers for `hand`, starting from its rest pose.
    pub fn new(hand: &Hand) -> Equilibrium {
        let nt = hand.tendon_count();
        Equilibrium {
            joints_rad: hand.rest_pose(),
            tensions_n: vec![0.0; nt],
            taut: vec![false; nt],
            path_lengths_mm: vec![0.0; nt],
            residual_mm: vec![0.0; nt],
            iterations: 0,
        }
    }

    /// Sized for `hand`, as [`Self::new`] makes it: a solve refuses another hand's buffers.
    fn check_size(&self, hand: &Hand) -> Result<(), SolveError> {
        check_len("equilibrium joints", hand.joint_count(), self.joints_rad.len())?;
        check_len("equilibrium tendons", hand.tendon_count(), self.tensions_n.len())
    }
}

struct SpringProblem<'a> {
    m: &'a ChainModel,
    free: Free,
    lengths_mm: [f64; MAX_TENDONS],
    /// Each tendon's spring; the chain's own unless a constant tension is emulated.
    stiffness_n_per_mm: [f64; MAX_TENDONS],
}

impl Problem for SpringProblem<'_> {
    fn eval(&self, q: &[f64; MAX_JOINTS], out: &mut Residuals) {
        let m = self.m;
        let f = ChainForward::new(m, q);
        let mut k = 0;
        for j in 0..m.joint_count {
            let joint = &m.joints[j];
            let s = joint.stiffness_nmm_per_rad.sqrt();
            out.r[k] = s * (q[j] - joint.rest_rad);
            for i in 0..self.free.n {
                out.jac[k][i] = s * self.free.dq_dz(m, j, i);
            }
            k += 1;
        }
        for t in 0..m.tendon_count {
            let stretch = f.length_mm[t] - self.lengths_mm[t];
            let s = self.stiffness_n_per_mm[t].sqrt();
            if stretch > 0.0 {
                out.r[k] = s * stretch;
                let arms = self.free.project(m, &f.arm_mm[t]);
                for i in 0..self.free.n {
                    out.jac[k][i] = -s * arms[i];
                }
            } else {
                out.r[k] = 0.0;
                out.jac[k] = [0.0; MAX_JOINTS];
            }
            k += 1;
        }
        out.m = k;
    }

    /// `sum_taut T_i d^2 l_i / dz^2 = -sum_taut T_i d a_i / dz`: a taut tendon's tension
    /// times the curvature of its path, which Gauss-Newton leaves out. Pulley paths are
    /// straight in joint space (constant arms) and add nothing; for the others the analytic
    /// arms are differenced along each free coordinate.
    fn add_curvature(&self, q: &[f64; MAX_JOINTS], res: &Residuals, h: &mut Mat) -> bool {
        let m = self.m;
        let n = self.free.n;
        let mut tension = [0.0; MAX_TENDONS];
        let mut any = false;
        for t in 0..m.tendon_count {
            let r = res.r[m.joint_count + t];
            if r > 0.0 && matches!(m.tendons[t], Routing::Path { .. }) {
                tension[t] = self.stiffness_n_per_mm[t].sqrt() * r;
                any = true;
            }
        }
        if !any {
            return false;
        }
        const DZ_RAD: f64 = 1e-7;
        let f = ChainForward::new(m, q);
        let mut arms = [[0.0; MAX_JOINTS]; MAX_TENDONS];
        for t in 0..m.tendon_count {
            if tension[t] > 0.0 {
                arms[t] = self.free.project(m, &f.arm_mm[t]);
            }
        }
        let mut s: Mat = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        for i in 0..n {
            let mut qh = *q;
            qh[self.free.joint[i]] += DZ_RAD;
            m.apply_coupling(&mut qh[..m.joint_count]);
            let fh = ChainForward::new(m, &qh);
            for t in 0..m.tendon_count {
                if tension[t] > 0.0 {
                    let moved = self.free.project(m, &fh.arm_mm[t]);
                    for a in 0..n {
                        s[a][i] -= tension[t] * (moved[a] - arms[t][a]) / DZ_RAD;
                    }
                }
            }
        }
        for a in 0..n {
            for b in 0..n {
                h[a][b] += 0.5 * (s[a][b] + s[b][a]);
            }
        }
        true
    }
}

struct ExactProblem<'a> {
    m: &'a ChainModel,
    free: Free,
    lengths_mm: [f64; MAX_TENDONS],
}

impl Problem for ExactProblem<'_> {
    fn eval(&self, q: &[f64; MAX_JOINTS], out: &mut Residuals) {
        let m = self.m;
        let f = ChainForward::new(m, q);
        for t in 0..m.tendon_count {
            out.r[t] = f.length_mm[t] - self.lengths_mm[t];
            let arms = self.free.project(m, &f.arm_mm[t]);
            for i in 0..self.free.n {
                out.jac[t][i] = -arms[i];
            }
        }
        out.m = m.tendon_count;
    }
}

/// All tendon lengths (mm) -> pose, taut/slack, tensions, into `out` (whose pose is the warm
/// start). Errors after filling `out` with the closest pose: `Unsatisfiable`, `NoConvergence`.
pub fn solve_lengths(
    hand: &Hand,
    lengths_mm: &[f64],
    options: &SimultaneousOptions,
    out: &mut Equilibrium,
) -> Result<(), SolveError> {
    check_len("tendon lengths", hand.tendon_count(), lengths_mm.len())?;
    out.check_size(hand)?;
    let stop =
        Stop { max_iterations: options.max_iterations, step_rad: options.step_tolerance_rad, cost: 0.0 };
    let all_converged = per_chain(hand, out, |ci, chain, q, out| {
        let m = &chain.model;
        let mut commanded = [0.0; MAX_TENDONS];
        for (local, &t) in chain.tendon_ids.iter().enumerate() {
            commanded[local] = lengths_mm[t];
        }
        let free = Free::new(m);
        let outcome = match options.mode {
            SimultaneousMode::Spring => {
                let stiffness_n_per_mm = m.tendon_stiffness_n_per_mm;
                minimize(m, &SpringProblem { m, free, lengths_mm: commanded, stiffness_n_per_mm }, q, stop)
            }
            SimultaneousMode::Exact => {
                let stop = Stop { cost: 0.5 * (0.01 * options.length_tolerance_mm).powi(2), ..stop };
                let problem = ExactProblem { m, free, lengths_mm: commanded };
                let satisfied = |cost: f64| (2.0 * cost).sqrt() <= options.length_tolerance_mm;
                let mut outcome = minimize(m, &problem, q, stop);
                // Least squares on paths is not convex: when the warm start leads to a
                // false minimum, try the other starts and keep the best.
                let mut k = 0;
                while !satisfied(outcome.cost) {
                    let Some(mut start) = super::linalg::alternative_start(hand, ci, k) else { break };
                    k += 1;
                    let trial = minimize(m, &problem, &mut start, stop);
                    if trial.cost < outcome.cost {
                        outcome = trial;
                        *q = start;
                    }
                }
                // In deep flexion abduction barely changes the paths, nearly evenly either
                // way: a false minimum mirrors the answer, and every start above sits at
                // zero abduction, between the two. Try the best pose mirrored.
                if let Some(a) = m.abduction_limit.filter(|_| !satisfied(outcome.cost)) {
                    let mut start = *q;
                    start[a.abduction] = -start[a.abduction];
                    m.clamp(&mut start[..m.joint_count]);
                    let trial = minimize(m, &problem, &mut start, stop);
                    if trial.cost < outcome.cost {
                        outcome = trial;
                        *q = start;
                    }
                }
                outcome
            }
        };
        let f = ChainForward::new(m, q);
        let tensions = match options.mode {
            SimultaneousMode::Spring => {
                let mut t = [0.0; MAX_TENDONS];
                for local in 0..m.tendon_count {
                    t[local] =
                        m.tendon_stiffness_n_per_mm[local] * (f.length_mm[local] - commanded[local]).max(0.0);
                }
                Some(t)
            }
            SimultaneousMode::Exact => {
                balance_tensions(m, q, &f, &Pretension::taut(options.pretension_n)).ok()
            }
        };
        for (local, &t) in chain.tendon_ids.iter().enumerate() {
            out.path_lengths_mm[t] = f.length_mm[local];
            out.residual_mm[t] = f.length_mm[local] - commanded[local];
            out.tensions_n[t] = tensions.map_or(0.0, |x| x[local]);
            out.taut[t] = match options.mode {
                SimultaneousMode::Spring => out.tensions_n[t] > 0.0,
                SimultaneousMode::Exact => true,
            };
        }
        outcome
    });
    let mut all_converged = all_converged;
    for gi in 0..hand.groups.len() {
        let layout = Layout::new(hand, gi);
        let mut terms = Terms {
            physics: options.mode == SimultaneousMode::Spring,
            length_mm: [0.0; MAX_GROUP_TENDONS],
            stiffness_n_per_mm: [1.0; MAX_GROUP_TENDONS],
        };
        for (gt, &t) in layout.tendons.iter().enumerate() {
            terms.length_mm[gt] = lengths_mm[t];
            if terms.physics {
                terms.stiffness_n_per_mm[gt] = layout.stiffness_n_per_mm[gt];
            }
        }
        let mut gq = layout.gather(&out.joints_rad);
        let group_stop = match options.mode {
            SimultaneousMode::Spring => stop,
            SimultaneousMode::Exact => {
                Stop { cost: 0.5 * (0.01 * options.length_tolerance_mm).powi(2), ..stop }
            }
        };
        let mut outcome = group::minimize(&layout, &terms, &mut gq, group_stop);
        if options.mode == SimultaneousMode::Exact {
            // As for one chain: from a false minimum, the other starts, then each chain's
            // abduction mirrored; the best kept.
            let satisfied = |cost: f64| (2.0 * cost).sqrt() <= options.length_tolerance_mm;
            let mut k = 0;
            while !satisfied(outcome.cost) {
                let mut start = gq;
                let mut any = false;
                for (gc, &c) in layout.chains.iter().enumerate() {
                    if let Some(q) = super::linalg::alternative_start(hand, c, k) {
                        start[gc] = q;
                        any = true;
                    }
                }
                if !any {
                    break;
                }
                k += 1;
                let trial = group::minimize(&layout, &terms, &mut start, group_stop);
                if trial.cost < outcome.cost {
                    outcome = trial;
                    gq = start;
                }
            }
            for (gc, &c) in layout.chains.iter().enumerate() {
                let m = &hand.chains[c].model;
                let Some(a) = m.abduction_limit.filter(|_| !satisfied(outcome.cost)) else { continue };
                let mut start = gq;
                start[gc][a.abduction] = -start[gc][a.abduction];
                let trial = group::minimize(&layout, &terms, &mut start, group_stop);
                if trial.cost < outcome.cost {
                    outcome = trial;
                    gq = start;
                }
            }
        }
        all_converged &= outcome.converged;
        out.iterations = out.iterations.max(outcome.iterations);
        layout.scatter(&gq, &mut out.joints_rad);
        let f = layout.forward(&gq);
        let exact_tensions = match options.mode {
            SimultaneousMode::Spring => None,
            SimultaneousMode::Exact => {
                let p = Pretension::taut(options.pretension_n);
                group::balance(&layout, &gq, p.target_n, p.floor_n).ok()
            }
        };
        for (gt, &t) in layout.tendons.iter().enumerate() {
            out.path_lengths_mm[t] = f.length_mm[gt];
            out.residual_mm[t] = f.length_mm[gt] - lengths_mm[t];
            out.tensions_n[t] = match options.mode {
                SimultaneousMode::Spring => layout.stiffness_n_per_mm[gt] * out.residual_mm[t].max(0.0),
                SimultaneousMode::Exact => exact_tensions.map_or(0.0, |x| x[gt]),
            };
            out.taut[t] = match options.mode {
                SimultaneousMode::Spring => out.tensions_n[t] > 0.0,
                SimultaneousMode::Exact => true,
            };
        }
    }
    let over = over_constraints(hand, options, out);
    if !over.is_empty() {
        return Err(SolveError::Unsatisfiable { closest_pose_rad: out.joints_rad.clone(), tendons: over });
    }
    if !all_converged {
        let worst = out.residual_mm.iter().fold(0.0f64, |a, r| a.max(r.abs()));
        return Err(SolveError::NoConvergence {
            what: "simultaneous solve",
            iterations: out.iterations,
            residual: worst,
        });
    }
    Ok(())
}

/// String over which [`solve_tensions`] spreads a constant tension: a spring this much longer
/// than any path change (a few tens of mm) holds its tension to within a part in several thousand.
const SOFT_STRETCH_MM: f64 = 1e5;

/// The pose where each tendon pulls with a constant tension (N; zero leaves it slack), as a
/// spool stalled at its Goal Current pulls: the joints settle against their passive
/// stiffness, limits and constraints. `out.joints_rad` is the warm start; `out.tensions_n`
/// are the tensions asked. Errors after filling `out` with the pose reached: `NoConvergence`.
pub fn solve_tensions(
    hand: &Hand,
    tensions_n: &[f64],
    options: &SimultaneousOptions,
    out: &mut Equilibrium,
) -> Result<(), SolveError> {
    check_len("tendon tensions", hand.tendon_count(), tensions_n.len())?;
    out.check_size(hand)?;
    if let Some((t, &tension_n)) = tensions_n.iter().enumerate().find(|(_, t)| !(t.is_finite() && **t >= 0.0))
    {
        return Err(SolveError::NotAPull { tendon: hand.tendons[t].name.clone(), tension_n });
    }
    let stop =
        Stop { max_iterations: options.max_iterations, step_rad: options.step_tolerance_rad, cost: 0.0 };
    let all_converged = per_chain(hand, out, |_, chain, q, out| {
        let m = &chain.model;
        let mut local_n = [0.0; MAX_TENDONS];
        for (local, &t) in chain.tendon_ids.iter().enumerate() {
            local_n[local] = tensions_n[t];
        }
        let outcome = chain_under_tensions(m, &local_n, q, stop);
        let f = ChainForward::new(m, q);
        for (local, &t) in chain.tendon_ids.iter().enumerate() {
            out.path_lengths_mm[t] = f.length_mm[local];
            out.residual_mm[t] = 0.0;
            out.tensions_n[t] = tensions_n[t];
            out.taut[t] = tensions_n[t] > 0.0;
        }
        outcome
    });
    let mut all_converged = all_converged;
    for gi in 0..hand.groups.len() {
        let layout = Layout::new(hand, gi);
        let mut gq = layout.gather(&out.joints_rad);
        layout.clamp_pose(&mut gq);
        let start = layout.forward(&gq);
        // A constant tension as a soft spring, as for one chain.
        let mut terms = Terms {
            physics: true,
            length_mm: [0.0; MAX_GROUP_TENDONS],
            stiffness_n_per_mm: [0.0; MAX_GROUP_TENDONS],
        };
        for (gt, &t) in layout.tendons.iter().enumerate() {
            terms.length_mm[gt] = start.length_mm[gt] - SOFT_STRETCH_MM;
            terms.stiffness_n_per_mm[gt] = tensions_n[t] / SOFT_STRETCH_MM;
        }
        let outcome = group::minimize(&layout, &terms, &mut gq, stop);
        all_converged &= outcome.converged;
        out.iterations = out.iterations.max(outcome.iterations);
        layout.scatter(&gq, &mut out.joints_rad);
        let f = layout.forward(&gq);
        for (gt, &t) in layout.tendons.iter().enumerate() {
            out.path_lengths_mm[t] = f.length_mm[gt];
            out.residual_mm[t] = 0.0;
            out.tensions_n[t] = tensions_n[t];
            out.taut[t] = tensions_n[t] > 0.0;
        }
    }
    if !all_converged {
        return Err(SolveError::NoConvergence {
            what: "solve under constant tensions",
            iterations: out.iterations,
            residual: 0.0,
        });
    }
    Ok(())
}

/// One chain settled under constant tensions (N, by local tendon), from its warm start `q`
/// (clamped first), in place.
pub(crate) fn chain_under_tensions(
    m: &ChainModel,
    tensions_n: &[f64; MAX_TENDONS],
    q: &mut [f64; MAX_JOINTS],
    stop: Stop,
) -> Outcome {
    m.clamp(&mut q[..m.joint_count]);
    let start = ChainForward::new(m, q);
    let mut lengths_mm = [0.0; MAX_TENDONS];
    let mut stiffness_n_per_mm = [0.0; MAX_TENDONS];
    for local in 0..m.tendon_count {
        lengths_mm[local] = start.length_mm[local] - SOFT_STRETCH_MM;
        stiffness_n_per_mm[local] = tensions_n[local] / SOFT_STRETCH_MM;
    }
    let free = Free::new(m);
    minimize(m, &SpringProblem { m, free, lengths_mm, stiffness_n_per_mm }, q, stop)
}

/// Solves each chain of `hand` in no coupled group from its warm start in `out.joints_rad`: `solve_chain` gets
/// the chain's index, the chain and its joints (to solve in place) and fills its tendons'
/// results in `out`; the joints go back into `out`. Whether every chain converged.
fn per_chain(
    hand: &Hand,
    out: &mut Equilibrium,
    mut solve_chain: impl FnMut(usize, &Chain, &mut [f64; MAX_JOINTS], &mut Equilibrium) -> Outcome,
) -> bool {
    let mut all_converged = true;
    out.iterations = 0;
    for (ci, chain) in hand.chains.iter().enumerate() {
        if chain.group.is_some() {
            continue; // solved with its group
        }
        let n = chain.model.joint_count;
        let range = chain.first_joint..chain.first_joint + n;
        let mut q = [0.0; MAX_JOINTS];
        q[..n].copy_from_slice(&out.joints_rad[range.clone()]);
        let outcome = solve_chain(ci, chain, &mut q, out);
        all_converged &= outcome.converged;
        out.iterations = out.iterations.max(outcome.iterations);
        out.joints_rad[range].copy_from_slice(&q[..n]);
    }
    all_converged
}

fn over_constraints(hand: &Hand, options: &SimultaneousOptions, out: &Equilibrium) -> Vec<OverConstraint> {
    let mut over: Vec<OverConstraint> = hand
        .tendons
        .iter()
        .enumerate()
        .filter(|(t, td)| match options.mode {
            SimultaneousMode::Exact => out.residual_mm[*t].abs() > options.length_tolerance_mm,
            SimultaneousMode::Spring => out.tensions_n[*t] > td.max_tension_n,
        })
        .map(|(t, td)| OverConstraint {
            tendon: td.name.clone(),
            excess_mm: out.residual_mm[t],
            tension_n: out.tensions_n[t],
        })
        .collect();
    over.sort_by(|a, b| b.excess_mm.abs().total_cmp(&a.excess_mm.abs()));
    over
}

/// Tensions balancing the passive joint torques at `q`: the set closest to the target
/// with `A^T T = tau` (free coordinates) and every tension at least the floor, an
/// exact small QP: every set of tendons held at the floor is tried (at most the number of
/// tendons beyond the free joints), the feasible one closest to the pretension wins.
/// The error names the tendon furthest below the floor in the least-change solution.
fn balance_tensions(
    m: &ChainModel,
    q: &[f64; MAX_JOINTS],
    f: &ChainForward,
    plan: &Pretension,
) -> Result<[f64; MAX_TENDONS], (usize, f64)> {
    let pretension_n = plan.target_n;
    let free = Free::new(m);
    let n = free.n;
    let nt = m.tendon_count;
    let mut torque = [0.0; MAX_JOINTS];
    for j in 0..m.joint_count {
        torque[j] = m.joints[j].stiffness_nmm_per_rad * (q[j] - m.joints[j].rest_rad);
    }
    let tau = free.project(m, &torque);
    let mut arms = [[0.0; MAX_JOINTS]; MAX_TENDONS];
    for t in 0..nt {
        arms[t] = free.project(m, &f.arm_mm[t]);
    }
    let floor = plan.floor_n;
    let mut best: Option<(f64, [f64; MAX_TENDONS])> = None;
    let mut worst = (0, f64::NAN);
    // Tendons held taut at a floor above zero may leave fewer free tendons than free
    // joints: that balances only where the joints they cannot reach need no more torque
    // from them (two abductors held equal at abduction rest), so a rank-deficient system
    // is solved regularised and kept only when it balances. Slack plans keep one free
    // tendon per free joint.
    let balance_tol = 1e-6 * (1.0 + tau[..n].iter().fold(0.0f64, |m, t| m.max(t.abs())));
    for mask in 0u32..(1 << nt) {
        let held = mask.count_ones() as usize;
        if held + n > nt && (floor <= 0.0 || held == nt) {
            continue;
        }
        // Free tendons at pretension + delta, delta = A_F (A_F^T A_F)^-1 b: the least change.
        let mut b = tau;
        let mut ata: Mat = [[0.0; MAX_JOINTS]; MAX_JOINTS];
        for t in 0..nt {
            let fixed = mask & (1 << t) != 0;
            let level = if fixed { floor } else { pretension_n };
            for i in 0..n {
                b[i] -= arms[t][i] * level;
            }
            if !fixed {
                for a in 0..n {
                    for c in 0..n {
                        ata[a][c] += arms[t][a] * arms[t][c];
                    }
                }
            }
        }
        let y = match cholesky_solve(&ata, &b, n) {
            Some(y) => y,
            None if held + n > nt => {
                let scale = (0..n).fold(0.0f64, |m, i| m.max(ata[i][i]));
                if scale <= 0.0 {
                    continue;
                }
                for i in 0..n {
                    ata[i][i] += 1e-9 * scale;
                }
                let Some(y) = cholesky_solve(&ata, &b, n) else { continue };
                y
            }
            None => continue,
        };
        let mut tension = [0.0; MAX_TENDONS];
        let mut lowest = (f64::INFINITY, 0);
        let mut distance = 0.0;
        for t in 0..nt {
            tension[t] = if mask & (1 << t) != 0 {
                floor
            } else {
                pretension_n + (0..n).map(|i| arms[t][i] * y[i]).sum::<f64>()
            };
            distance += (tension[t] - pretension_n).powi(2);
            if tension[t] < lowest.0 {
                lowest = (tension[t], t);
            }
        }
        if mask == 0 {
            worst = (lowest.1, lowest.0);
        }
        if held + n > nt {
            let balanced = (0..n).all(|i| {
                let torque: f64 = (0..nt).map(|t| arms[t][i] * tension[t]).sum();
                (torque - tau[i]).abs() <= balance_tol
            });
            if !balanced {
                continue;
            }
        }
        if lowest.0 >= floor - 1e-9 && best.map_or(true, |(d, _)| distance < d) {
            best = Some((distance, tension));
        }
    }
    best.map(|(_, t)| t).ok_or(worst)
}

/// Commanded lengths for a pose, pretensioned: `lengths_mm`, the tensions they will hold
/// (spring model) and the bare path lengths.
#[derive(Debug, Clone, PartialEq)]
pub struct PretensionedLengths {
    /// The lengths to command, one per tendon, in mm.
    pub lengths_mm: Vec<f64>,
    /// The tensions they will hold (spring model), in newtons.
    pub tensions_n: Vec<f64>,
    /// Each tendon's path length at the pose, in mm.
    pub path_lengths_mm: Vec<f64>,
}

impl PretensionedLengths {
    /// Buffers sized for `hand`.
    pub fn new(hand: &Hand) -> PretensionedLengths {
        let nt = hand.tendon_count();
        PretensionedLengths {
            lengths_mm: vec![0.0; nt],
            tensions_n: vec![0.0; nt],
            path_lengths_mm: vec![0.0; nt],
        }
    }
}

/// How [`lengths_for_pose_with`] sets the tensions of a pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pretension {
    /// Tension each tendon stays as close to as the balance allows (N).
    pub target_n: f64,
    /// Least tension (N). Zero lets tendons go slack where the pose needs no pull from them.
    pub floor_n: f64,
    /// How much longer than its path a slack (zero-tension) tendon's string is commanded.
    pub slack_mm: f64,
}

impl Pretension {
    /// Every tendon taut: floor at half the target.
    pub fn taut(target_n: f64) -> Pretension {
        Pretension { target_n, floor_n: 0.5 * target_n, slack_mm: 0.0 }
    }
}

/// [`lengths_for_pose_with`] with every tendon taut ([`Pretension::taut`]).
pub fn lengths_for_pose(
    hand: &Hand,
    q: &[f64],
    pretension_n: f64,
    out: &mut PretensionedLengths,
) -> Result<(), SolveError> {
    lengths_for_pose_with(hand, q, &Pretension::taut(pretension_n), out)
}

/// A pose (checked against limits and constraints) -> the lengths to command so that, with
/// tendons as springs, the hand holds that pose, its tendons near the target pretension (or
/// slack, when the plan's floor is zero and the pose needs no pull from them).
/// Refuses poses a chain cannot hold with all tendons pulling (`TensionInfeasible`) and
/// lengths outside a tendon's limits (`LengthOutOfLimits`).
pub fn lengths_for_pose_with(
    hand: &Hand,
    q: &[f64],
    plan: &Pretension,
    out: &mut PretensionedLengths,
) -> Result<(), SolveError> {
    hand.check_pose(q)?;
    check_len("tendon lengths", hand.tendon_count(), out.lengths_mm.len())?;
    for chain in hand.chains.iter().filter(|c| c.group.is_none()) {
        let m = &chain.model;
        let mut qc = [0.0; MAX_JOINTS];
        qc[..m.joint_count].copy_from_slice(&q[chain.first_joint..chain.first_joint + m.joint_count]);
        let f = ChainForward::new(m, &qc);
        let tensions = balance_tensions(m, &qc, &f, plan).map_err(|(worst, tension_n)| {
            SolveError::TensionInfeasible {
                chain: chain.name.clone(),
                tendon: hand.tendons[chain.tendon_ids[worst]].name.clone(),
                tension_n,
            }
        })?;
        for (local, &t) in chain.tendon_ids.iter().enumerate() {
            let k = m.tendon_stiffness_n_per_mm[local];
            pretensioned_length(hand, t, f.length_mm[local], tensions[local], k, plan, out)?;
        }
    }
    for gi in 0..hand.groups.len() {
        let layout = Layout::new(hand, gi);
        let gq = layout.gather(q);
        let f = layout.forward(&gq);
        let tensions =
            group::balance(&layout, &gq, plan.target_n, plan.floor_n).map_err(|(worst, tension_n)| {
                let names: Vec<&str> = layout.chains.iter().map(|&c| hand.chains[c].name.as_str()).collect();
                SolveError::TensionInfeasible {
                    chain: names.join("+"),
                    tendon: hand.tendons[layout.tendons[worst]].name.clone(),
                    tension_n,
                }
            })?;
        for (gt, &t) in layout.tendons.iter().enumerate() {
            let k = layout.stiffness_n_per_mm[gt];
            pretensioned_length(hand, t, f.length_mm[gt], tensions[gt], k, plan, out)?;
        }
    }
    Ok(())
}

/// Tendon `t`'s commanded length for a path of `path_mm` at `tension_n` (its stretch at
/// `stiffness_n_per_mm` taken off, or the plan's slack added when it pulls nothing),
/// checked against its limits, into `out`.
fn pretensioned_length(
    hand: &Hand,
    t: usize,
    path_mm: f64,
    tension_n: f64,
    stiffness_n_per_mm: f64,
    plan: &Pretension,
    out: &mut PretensionedLengths,
) -> Result<(), SolveError> {
    let td = &hand.tendons[t];
    let length =
        if tension_n > 0.0 { path_mm - tension_n / stiffness_n_per_mm } else { path_mm + plan.slack_mm };
    if tension_n > td.max_tension_n {
        return Err(SolveError::TensionAboveLimit {
            tendon: td.name.clone(),
            tension_n,
            max_n: td.max_tension_n,
        });
    }
    if length < td.min_length_mm || length > td.max_length_mm {
        return Err(SolveError::LengthOutOfLimits {
            tendon: td.name.clone(),
            length_mm: length,
            min_mm: td.min_length_mm,
            max_mm: td.max_length_mm,
        });
    }
    out.lengths_mm[t] = length;
    out.tensions_n[t] = tension_n;
    out.path_lengths_mm[t] = path_mm;
    Ok(())
}
