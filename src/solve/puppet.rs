//! Puppet mode (one string pulled): a tendon's length -> joint angles. Starting from a pose,
//! the joints the tendon crosses move one at a time in its configured order (for a deep
//! flexor: DIP, then PIP, then MCP), each in the direction that shortens the path, until
//! the path is exactly the commanded length or the joint reaches its limit, when the next
//! joint takes over. Each stage is solved exactly: a bracketed 1-D root find on the path
//! length (Newton steps with the analytic moment arm, bisection as the safeguard). For a
//! straight string this is the cosine rule of the dorsal-interosseous model; for a string
//! whose muscle is far along the metacarpal it is the deep-flexor construction (both
//! reproduced in the tests).
//!
//! A tendon that splits into slips pulls them all through its whiffletree: each slip's
//! path shortens by the same amount, its own joints in its order, until a slip's finger is
//! at its limits; the others go on (`puppet_split`).
//!
//! A coupled follower is not moved on its own: it follows its leader's stage. Moving a flexion
//! joint shrinks the abduction range; the abduction is clamped into it after the stage.

use crate::hand::{Hand, Slip, MAX_JOINTS};

use super::forward::{check_len, tendon_length_and_arms, ChainKinematics};
use super::linalg::Free;
use super::SolveError;

/// What the puppet solve did.
#[derive(Debug, Clone, PartialEq)]
pub struct PuppetResult {
    /// The joint that took up the string (global index), if any.
    pub moving_joint: Option<usize>,
    /// Joints driven to their limit on the way, in order (global indices).
    pub at_limit: Vec<usize>,
    /// The path was already no longer than the length at the start pose: nothing moved.
    pub slack: bool,
    /// Every joint in the order is at its limit and the path is still longer than the length.
    pub fully_flexed: bool,
    /// Path length at the resulting pose.
    pub path_length_mm: f64,
}

/// One tendon's commanded length -> joint angles, from `start` (global joint vector, within
/// limits), into `out`. Joints the tendon does not cross keep their start values.
pub fn puppet(
    hand: &Hand,
    tendon: usize,
    length_mm: f64,
    start: &[f64],
    out: &mut [f64],
) -> Result<PuppetResult, SolveError> {
    check_len("start pose", hand.joint_count(), start.len())?;
    check_len("output pose", hand.joint_count(), out.len())?;
    let td = hand
        .tendons
        .get(tendon)
        .ok_or(SolveError::NoSuchTendon { index: tendon, count: hand.tendon_count() })?;
    hand.check_pose(start)?;
    out.copy_from_slice(start);
    if td.splits() {
        return puppet_split(hand, tendon, length_mm, start, out);
    }
    Ok(puppet_slip(hand, &td.slips[0], length_mm, start, out))
}

/// A tendon that splits, pulled to `length_mm` from `start` (checked) into `out` (a copy of
/// `start`): the whiffletree shares the pull, so every slip's path shortens by the same
/// `delta` (each slip a puppet solve of its own) until a slip's joints are all at their
/// limits; its path stops there and the others go on. `delta` is the one at which the
/// weighted mean of the slips' paths is the length (bisection; the mean falls with `delta`).
fn puppet_split(
    hand: &Hand,
    tendon: usize,
    length_mm: f64,
    start: &[f64],
    out: &mut [f64],
) -> Result<PuppetResult, SolveError> {
    let td = &hand.tendons[tendon];
    let mut lengths = vec![0.0; hand.tendon_count()];
    super::tendon_lengths(hand, start, &mut lengths)?;
    let strings = super::string_lengths(hand, start)?;
    let start_mm = &strings[tendon];
    let mut result = PuppetResult {
        moving_joint: None,
        at_limit: Vec::new(),
        slack: false,
        fully_flexed: false,
        path_length_mm: lengths[tendon],
    };
    if result.path_length_mm <= length_mm {
        result.slack = true;
        return Ok(result);
    }
    // Each slip pulled `delta` shorter than at the start; the pose and the mean path.
    let pull = |delta: f64, out: &mut [f64]| {
        let mut mean_mm = 0.0;
        let mut stages = Vec::new();
        for (s, slip) in td.slips.iter().enumerate() {
            let r = puppet_slip(hand, slip, start_mm[s] - delta, start, out);
            mean_mm += slip.weight * r.path_length_mm;
            stages.push(r);
        }
        (mean_mm, stages)
    };
    let mut work = start.to_vec();
    let mut hi = start_mm.iter().fold(0.0f64, |a, &b| a.max(b));
    let (mean_hi, _) = pull(hi, &mut work);
    if mean_hi > length_mm {
        work.copy_from_slice(start);
        let (mean_mm, stages) = pull(hi, out);
        result.at_limit = stages.iter().flat_map(|r| r.at_limit.iter().copied()).collect();
        result.fully_flexed = true;
        result.path_length_mm = mean_mm;
        return Ok(result);
    }
    let mut lo = 0.0;
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        work.copy_from_slice(start);
        let (mean_mm, _) = pull(mid, &mut work);
        if mean_mm > length_mm {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 {
            break;
        }
    }
    let (mean_mm, stages) = pull(hi, out);
    result.moving_joint = stages.iter().find_map(|r| r.moving_joint);
    result.at_limit = stages.iter().flat_map(|r| r.at_limit.iter().copied()).collect();
    result.path_length_mm = mean_mm;
    Ok(result)
}

/// One string (a tendon's slip) pulled to `length_mm` from `start` (checked); its chain's
/// joints into `out`, the rest of `out` untouched.
fn puppet_slip(hand: &Hand, td: &Slip, length_mm: f64, start: &[f64], out: &mut [f64]) -> PuppetResult {
    let chain = &hand.chains[td.chain];
    let m = &chain.model;
    let first = chain.first_joint;
    let mut q = [0.0; MAX_JOINTS];
    q[..m.joint_count].copy_from_slice(&start[first..first + m.joint_count]);
    let length_at = |q: &[f64; MAX_JOINTS]| {
        let k = ChainKinematics::new(m, q);
        tendon_length_and_arms(m, &k, q, td.local)
    };
    let free = Free::new(m);
    let mut result = PuppetResult {
        moving_joint: None,
        at_limit: Vec::new(),
        slack: false,
        fully_flexed: false,
        path_length_mm: length_at(&q).0,
    };
    if result.path_length_mm <= length_mm {
        result.slack = true;
        out[first..first + m.joint_count].copy_from_slice(&q[..m.joint_count]);
        return result;
    }
    for &g in &td.puppet_order {
        let j = g - first;
        let Some(i) = (0..free.n).find(|&i| free.joint[i] == j) else { continue };
        let (l_now, arms) = length_at(&q);
        if l_now <= length_mm {
            continue;
        }
        let set = |q: &mut [f64; MAX_JOINTS], x: f64| {
            q[j] = x;
            m.apply_coupling(&mut q[..m.joint_count]);
        };
        // The stage moves towards the limit that shortens the path: the moment arm's sign
        // (a leader drags its follower), or, where the arm vanishes (a string straight over
        // the joint), whichever limit leaves the shorter path.
        let arm = free.project(m, &arms)[i];
        let (lo, hi) = free.bounds(m, i, &q);
        let mut at_hi = q;
        set(&mut at_hi, hi);
        let mut at_lo = q;
        set(&mut at_lo, lo);
        let (l_hi, l_lo) = (length_at(&at_hi).0, length_at(&at_lo).0);
        let towards_hi = if arm.abs() > 1e-9 { arm > 0.0 } else { l_hi < l_lo };
        let (bound, at_bound, l_bound) = if towards_hi { (hi, at_hi, l_hi) } else { (lo, at_lo, l_lo) };
        if l_bound >= l_now {
            continue; // this joint cannot shorten the path
        }
        if l_bound > length_mm {
            q = at_bound;
            m.clamp(&mut q[..m.joint_count]);
            result.at_limit.push(g);
            continue;
        }
        // Bracket [a, b] with l(a) > L >= l(b); Newton inside it, bisection when it leaves.
        let (mut a, mut b) = (q[j], bound);
        let mut x = q[j];
        for _ in 0..200 {
            let mut trial = q;
            set(&mut trial, x);
            let (l, arms) = length_at(&trial);
            let r = l - length_mm;
            if r.abs() < 1e-12 {
                break;
            }
            if r > 0.0 {
                a = x;
            } else {
                b = x;
            }
            let slope = -free.project(m, &arms)[i];
            let newton = if slope != 0.0 { x - r / slope } else { f64::NAN };
            let inside = (newton - a) * (newton - b) < 0.0;
            x = if inside { newton } else { 0.5 * (a + b) };
            if (a - b).abs() < 1e-15 {
                break;
            }
        }
        set(&mut q, x);
        m.clamp(&mut q[..m.joint_count]);
        result.moving_joint = Some(g);
        break;
    }
    result.path_length_mm = length_at(&q).0;
    result.fully_flexed = result.moving_joint.is_none() && result.path_length_mm > length_mm;
    out[first..first + m.joint_count].copy_from_slice(&q[..m.joint_count]);
    result
}
