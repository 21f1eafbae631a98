//! Shared helpers of the solver tests.
#![allow(dead_code)]

use tendon::hand::Hand;

pub const SHIPPED: [&str; 3] = ["test-finger.ron", "robot-hand.ron", "human.ron"];

pub fn load(name: &str) -> Hand {
    Hand::load(format!("{}/hands/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// A pose strictly inside the limits and constraints from numbers in [0, 1): each free joint
/// within its range shrunk by `margin` at both ends, the abduction inside its flexion-scaled
/// range, couplings applied.
pub fn pose_inside(hand: &Hand, u: &[f64], margin: f64) -> Vec<f64> {
    let mut q = hand.rest_pose();
    for (ci, chain) in hand.chains.iter().enumerate() {
        let m = &chain.model;
        let first = chain.first_joint;
        let mut order: Vec<usize> = (0..m.joint_count).collect();
        if let Some(a) = m.abduction_limit {
            // Flexion first: it sets the abduction range.
            order.retain(|&j| j != a.abduction);
            order.push(a.abduction);
        }
        for j in order {
            if m.coupling.is_some_and(|c| c.follower == j) {
                continue;
            }
            let qc = &q[hand.chain_joints(ci)];
            let (mut lo, mut hi) = m.bounds(j, qc);
            if let Some(c) = m.coupling.filter(|c| c.leader == j) {
                let f = &m.joints[c.follower];
                lo = lo.max(f.min_rad / c.ratio);
                hi = hi.min(f.max_rad / c.ratio);
            }
            let span = hi - lo;
            q[first + j] = lo + span * (margin + (1.0 - 2.0 * margin) * u[first + j]);
        }
        m.apply_coupling(&mut q[hand.chain_joints(ci)]);
    }
    q
}
