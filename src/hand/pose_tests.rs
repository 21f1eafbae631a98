//! Poses from names and degrees: the parsing every front end (the command line, a console,
//! a ROS node) shares.

use super::{Hand, PoseError};

fn hand(name: &str) -> Hand {
    Hand::load(format!("{}/hands/{name}.ron", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

#[test]
fn a_named_pose_is_found_and_an_unknown_one_lists_the_poses() {
    let h = hand("test-finger");
    assert_eq!(h.named_pose("hook").unwrap(), h.pose("hook").unwrap());
    let err = h.named_pose("nope").unwrap_err();
    assert!(
        matches!(&err, PoseError::UnknownPose { pose, known, .. } if pose == "nope" && known.contains("hook"))
    );
    assert_eq!(
        err.to_string(),
        "hand `test-finger` has no pose `nope` (poses: open, rest, fist, point, hook)"
    );
}

#[test]
fn a_chain_is_found_by_name_and_an_unknown_one_lists_the_chains() {
    let h = hand("test-finger");
    assert_eq!(h.chain_named("index").unwrap(), 0);
    let err = h.chain_named("pinky").unwrap_err();
    assert!(
        matches!(&err, PoseError::UnknownChain { chain, known, .. } if chain == "pinky" && known == "index")
    );
}

#[test]
fn joints_named_in_degrees_override_a_named_pose_and_the_coupling_follows() {
    let h = hand("robot-hand");
    let pip = h.joint_index("index.pip").unwrap();
    let dip = h.joint_index("index.dip").unwrap();
    let q = h.pose_from_degrees_on(Some("fist"), &[("index.pip", 30.0)]).unwrap();
    assert!((q[pip].to_degrees() - 30.0).abs() < 1e-9);
    assert!((q[dip].to_degrees() - 24.0).abs() < 1e-9, "the dip follows the pip: {}", q[dip].to_degrees());
    let fist = h.pose("fist").unwrap();
    let middle = h.joint_index("middle.pip").unwrap();
    assert!((q[middle] - fist[middle]).abs() < 1e-12, "other joints keep the pose");
    // No base: the rest pose, as pose_from_degrees.
    assert_eq!(
        h.pose_from_degrees_on(None, &[("index.pip", 30.0)]),
        h.pose_from_degrees(&[("index.pip", 30.0)])
    );
}

#[test]
fn a_pose_from_degrees_is_checked_and_targets_are_not() {
    let h = hand("robot-hand");
    let err = h.pose_from_degrees(&[("index.pip", 130.0)]).unwrap_err();
    assert!(matches!(&err, PoseError::OutOfLimits { joint, .. } if joint == "index.pip"), "{err}");
    let q = h.targets_from_degrees(&[("index.pip", 130.0)]).unwrap();
    assert!((q[h.joint_index("index.pip").unwrap()].to_degrees() - 130.0).abs() < 1e-9, "the loop clamps");
    for bad in [
        h.targets_from_degrees(&[("index.knuckle", 1.0)]),
        h.targets_from_degrees(&[("index.pip", 1.0), ("index.pip", 2.0)]),
        h.targets_from_degrees(&[("index.pip", f64::NAN)]),
        h.targets_from_degrees(&[("index.dip", 1.0)]),
        h.pose_from_degrees_on(Some("nope"), &[]),
    ] {
        assert!(
            matches!(
                bad,
                Err(PoseError::UnknownJoint { .. }
                    | PoseError::GivenTwice { .. }
                    | PoseError::NotFinite { .. }
                    | PoseError::CoupledJoint { .. }
                    | PoseError::UnknownPose { .. })
            ),
            "{bad:?}"
        );
    }
}
