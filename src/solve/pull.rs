//! Strings pulled to given lengths, the rest of their finger giving: the pose they settle
//! to. This is what a front end (`tendon move --lengths`, a console slider, a ROS topic)
//! asks when it commands tendon lengths rather than joint angles.

use super::{simultaneous, tendon_lengths, Equilibrium, SimultaneousOptions, SolveError};
use crate::hand::Hand;

/// String a tendon that gives is let out by (mm): more than any path changes, so it hangs
/// slack and the named tendons alone set the pose.
pub const GIVING_SLACK_MM: f64 = 100.0;

/// The pose `commanded` lengths (by tendon index, as [`super::commanded_lengths`] gives
/// them) settle to: each commanded tendon at its length, the other tendons of its chain
/// slack (as antagonists paying out would be), the other chains' tendons at their rest
/// lengths; the spring model against the joints' passive stiffness.
pub fn pose_for_lengths(hand: &Hand, commanded: &[Option<f64>]) -> Result<Vec<f64>, SolveError> {
    if commanded.len() != hand.tendon_count() {
        return Err(SolveError::WrongLength {
            what: "commanded lengths",
            expected: hand.tendon_count(),
            actual: commanded.len(),
        });
    }
    let mut l = vec![0.0; hand.tendon_count()];
    tendon_lengths(hand, &hand.rest_pose(), &mut l)?;
    for i in 0..hand.tendon_count() {
        let chain_commanded =
            commanded.iter().enumerate().any(|(k, mm)| mm.is_some() && hand.share_a_chain(i, k));
        if chain_commanded {
            l[i] += GIVING_SLACK_MM;
        }
    }
    for (slot, mm) in l.iter_mut().zip(commanded) {
        if let Some(mm) = mm {
            *slot = *mm;
        }
    }
    let mut eq = Equilibrium::new(hand);
    simultaneous::solve_lengths(hand, &l, &SimultaneousOptions::default(), &mut eq)?;
    Ok(eq.joints_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::commanded_lengths;

    #[test]
    fn a_tendon_length_pulls_its_finger_and_the_rest_of_the_hand_stays_at_rest() {
        let hand = Hand::load(concat!(env!("CARGO_MANIFEST_DIR"), "/hands/robot-hand.ron")).unwrap();
        let commanded = commanded_lengths(&hand, &[("flex_index", 240.0)]).unwrap();
        let q = pose_for_lengths(&hand, &commanded).unwrap();
        let mut l = vec![0.0; hand.tendon_count()];
        tendon_lengths(&hand, &q, &mut l).unwrap();
        let flex = hand.tendon_index("flex_index").unwrap();
        // Shorter than at rest (250 mm) by the 10 mm asked, less the stretch its pull makes.
        assert!((l[flex] - 240.0).abs() < 0.5, "flex_index path {} mm", l[flex]);
        let index = hand.chain_index("index").unwrap();
        let flexed = hand.chain_joints(index).any(|j| q[j] > 5f64.to_radians());
        assert!(flexed, "the index flexes: {q:?}");
        for (j, joint) in hand.joints.iter().enumerate() {
            if !hand.chain_joints(index).contains(&j) {
                assert!((q[j] - hand.rest_pose()[j]).abs() < 1e-6, "{} moved", joint.name);
            }
        }
        assert!(matches!(
            commanded_lengths(&hand, &[("flex_pinky", 240.0)]),
            Err(SolveError::UnknownTendon { .. })
        ));
        assert!(matches!(pose_for_lengths(&hand, &[]), Err(SolveError::WrongLength { .. })));
    }
}
