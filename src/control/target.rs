//! A move's target as a front end names it, turned into joint targets, and the judgment at
//! the end of whether the hand reached it: the estimate within the tolerance of the target
//! on every joint, and every joint pinned by taut tendons ([`solve::confirm`]); a joint the
//! spools leave to the hand file's joint springs is not confirmed, so not reached. Named poses and joint angles come from
//! [`Hand::named_pose`] and [`Hand::targets_from_degrees`], tendon lengths from
//! [`solve::pose_for_lengths`]; a fingertip target is solved here, from the typing start.

use glam::DVec3;

use crate::control::typing::typing_start;
use crate::hand::Hand;
use crate::solve::{self, ReachTarget, SolveError};

/// The joint targets that put `chain`'s fingertip at `position_mm` (hand frame): fingertip
/// IK from the typing start (a slight curl, from which it converges), other chains there.
pub fn fingertip_targets(hand: &Hand, chain: usize, position_mm: DVec3) -> Result<Vec<f64>, SolveError> {
    let mut q = typing_start(hand);
    solve::reach(hand, chain, &ReachTarget::position(position_mm), &mut q)?;
    Ok(q)
}

/// The joint furthest from its target at the end of a move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorstJoint {
    /// Global joint index.
    pub joint: usize,
    /// How far the estimate is from the target (deg, at least 0).
    pub off_deg: f64,
}

impl WorstJoint {
    /// Whether every joint is within `tolerance_deg` of its target.
    pub fn within(&self, tolerance_deg: f64) -> bool {
        self.off_deg <= tolerance_deg
    }
}

/// The joint whose estimate is furthest from its target (the first of equals; joint 0 at
/// 0 deg for empty vectors).
pub fn worst_joint(estimate_rad: &[f64], target_rad: &[f64]) -> WorstJoint {
    estimate_rad.iter().zip(target_rad).map(|(e, t)| (e - t).abs().to_degrees()).enumerate().fold(
        WorstJoint { joint: 0, off_deg: 0.0 },
        |w, (joint, off_deg)| if off_deg > w.off_deg { WorstJoint { joint, off_deg } } else { w },
    )
}

/// The end of a move judged: how far off the estimate is, and what the spools confirm.
#[derive(Clone, Debug, PartialEq)]
pub struct EndOfMove {
    /// The joint furthest from its target by the estimate.
    pub worst: WorstJoint,
    /// Joints the taut tendons pin, and the model's balance at the estimate.
    pub confirmation: solve::confirm::Confirmation,
    /// Tendons whose calibration found the model not to fit (hand indices).
    pub model_flagged_tendons: Vec<usize>,
    /// The joints they cross (global indices).
    pub model_flagged_joints: Vec<usize>,
}

impl EndOfMove {
    /// Judges `estimate_rad` against `target_rad` with the tensions read at the end (a
    /// tendon under `slack_below_n` counts as slack).
    pub fn judge(
        hand: &Hand,
        estimate_rad: &[f64],
        tensions_n: &[f64],
        target_rad: &[f64],
        slack_below_n: f64,
    ) -> EndOfMove {
        EndOfMove {
            worst: worst_joint(estimate_rad, target_rad),
            confirmation: solve::confirm::confirm(hand, estimate_rad, tensions_n, slack_below_n),
            model_flagged_tendons: Vec::new(),
            model_flagged_joints: Vec::new(),
        }
    }

    /// With the tendons (hand indices) whose calibration found the model not to fit: the
    /// joints they cross are the model's word, not confirmed.
    pub fn with_model_flagged(mut self, hand: &Hand, flagged: &[usize]) -> EndOfMove {
        for &t in flagged {
            for &j in &hand.tendons[t].crossed {
                if !self.model_flagged_joints.contains(&j) {
                    self.model_flagged_joints.push(j);
                }
            }
            self.model_flagged_tendons.push(t);
        }
        self.model_flagged_joints.sort_unstable();
        self
    }

    /// Reached: every joint within `tolerance_deg` by the estimate, pinned by taut tendons
    /// (an estimate the model's joint springs made is not the spools' word), and no
    /// joint moved by a tendon whose calibration found the model not to fit.
    pub fn reached(&self, tolerance_deg: f64) -> bool {
        self.worst.within(tolerance_deg)
            && self.confirmation.unpinned.is_empty()
            && self.model_flagged_joints.is_empty()
    }

    /// Lines that say what the spools cannot confirm, for the front ends to print.
    pub fn doubts(&self, hand: &Hand) -> Vec<String> {
        let c = &self.confirmation;
        let mut lines = Vec::new();
        if !c.unpinned.is_empty() {
            let joints: Vec<&str> = c.unpinned.iter().map(|u| hand.joints[u.joint].name.as_str()).collect();
            let mut slack: Vec<&str> = c
                .unpinned
                .iter()
                .flat_map(|u| u.slack_tendons.iter().map(|&t| hand.tendons[t].name.as_str()))
                .collect();
            slack.sort_unstable();
            slack.dedup();
            lines.push(format!(
                "not confirmed: {} placed by the hand file's joint springs, not by the spools ({} slack): \
                 the rig's joints may sit elsewhere",
                joints.join(", "),
                if slack.is_empty() { "tendons pulling together".to_string() } else { slack.join(", ") }
            ));
        }
        if !self.model_flagged_joints.is_empty() {
            let joints: Vec<&str> =
                self.model_flagged_joints.iter().map(|&j| hand.joints[j].name.as_str()).collect();
            let tendons: Vec<&str> =
                self.model_flagged_tendons.iter().map(|&t| hand.tendons[t].name.as_str()).collect();
            lines.push(format!(
                "not confirmed: {} moved by {}, whose calibration found the hand model not to fit: the estimate \
                 there rests on that model",
                joints.join(", "),
                tendons.join(", ")
            ));
        }
        for u in &c.unbalanced {
            lines.push(format!(
                "model mismatch: at {} the tensions read leave {:+.1} N·mm that the hand file's joint spring \
                 ({:.1} N·mm) does not balance: the joint's stiffness, a moment arm or a stop differs from the \
                 file's, or a tendon drags in its sheath",
                hand.joints[u.joint].name, u.left_over_nmm, u.spring_nmm
            ));
        }
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hand(name: &str) -> Hand {
        Hand::load(format!("{}/hands/{name}.ron", env!("CARGO_MANIFEST_DIR"))).unwrap()
    }

    #[test]
    fn a_move_counts_as_reached_only_within_the_tolerance() {
        let hand = hand("test-finger");
        let target = hand.pose("hook").unwrap().to_vec();
        let mut estimate = target.clone();
        estimate[2] += 1.5f64.to_radians();
        let worst = worst_joint(&estimate, &target);
        assert_eq!(worst.joint, 2);
        assert!((worst.off_deg - 1.5).abs() < 1e-9);
        assert!(worst.within(2.0) && !worst.within(1.0));
        assert_eq!(worst_joint(&target, &target), WorstJoint { joint: 0, off_deg: 0.0 });
    }

    #[test]
    fn a_fingertip_target_is_reached_or_refused_as_out_of_reach() {
        let hand = hand("robot-hand");
        let index = hand.chain_named("index").unwrap();
        let rest_tip = solve::fingertip(&hand, index, &typing_start(&hand)).unwrap();
        let target = rest_tip + DVec3::new(0.0, -5.0, -5.0);
        let q = fingertip_targets(&hand, index, target).unwrap();
        let tip = solve::fingertip(&hand, index, &q).unwrap();
        assert!((tip - target).length() < 0.1, "{tip} for {target}");
        let far = fingertip_targets(&hand, index, DVec3::new(500.0, 130.0, -40.0));
        assert!(matches!(far, Err(SolveError::OutOfReach(_))), "{far:?}");
    }
}
