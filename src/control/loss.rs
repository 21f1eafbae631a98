//! Muscle loss (the paper's use for medical students and rehabilitation): switch tendons
//! off as if their muscles were lost and report what the hand can no longer reach, by how
//! much: each joint's range still held, each hand-file pose's nearest held pose, each key
//! of a keyboard layout.
//!
//! The physics is the solver's ([`crate::solve::hold`]): a pose is reachable when the
//! tendons still pulling, with tensions between zero and their limits, hold it against the
//! joints' passive springs. Keys are checked by fingertip IK on the hand narrowed to the
//! held joint ranges ([`crate::solve::hand_within`]), with the finger the assignment picks
//! (the typing plan's own reach check, [`crate::control::typing`]). The held ranges are
//! each joint's own extremes, so the narrowed hand bounds what the tendons hold from
//! outside: a key out of its reach is out of reach of the remaining tendons; a key it
//! reaches may still need two joints at angles the tendons cannot hold together (poses
//! are checked against held poses themselves, by the nearest one).
//!
//! The report's field names are the console's `loss` message (docs/console.md); angles in
//! degrees there, as on every front end.

use serde::Serialize;

use crate::control::keyboard::{Assignment, KeyboardLayout, SkipReason, StrokeTiming, TypingPlan};
use crate::control::typing;
use crate::control::ControlError;
use crate::hand::Hand;
use crate::solve;

/// A pose's joint error (radians) still counted as reaching it: half a degree.
pub const POSE_TOLERANCE_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// Degrees of range below which a joint counts as having lost none (numerical noise of the
/// range search).
const NO_LOSS_DEG: f64 = 1e-6;

/// What the hand can still reach without some of its tendons.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LossReport {
    /// The tendons lost, by name.
    pub without: Vec<String>,
    /// Every joint's range still held.
    pub joints: Vec<JointLoss>,
    /// Every pose of the hand file, and how near the hand still gets to it.
    pub poses: Vec<PoseLoss>,
    /// Every key of the layout (empty without one), and how near its finger still gets.
    pub keys: Vec<KeyLoss>,
}

/// One joint's range still held.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointLoss {
    /// The joint's full name (`index.dip`).
    pub joint: String,
    /// The lowest angle still held, in degrees.
    pub min_deg: f64,
    /// The highest angle still held, in degrees.
    pub max_deg: f64,
    /// Degrees of the intact hand's held range no longer held.
    pub lost_deg: f64,
}

/// One hand-file pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseLoss {
    /// The pose's name.
    pub pose: String,
    /// Whether the nearest held pose is within [`POSE_TOLERANCE_RAD`] of it at every joint.
    pub reachable: bool,
    /// Whether the intact hand holds it (a pose out of reach anyway is not a loss).
    pub reachable_intact: bool,
    /// The largest joint error of the nearest held pose, in degrees.
    pub error_deg: f64,
    /// The joint furthest off (`None` when the pose is reachable).
    pub joint: Option<String>,
    /// The nearest held pose where it misses the pose by more than [`POSE_TOLERANCE_RAD`],
    /// furthest off first (empty when reachable).
    pub off: Vec<JointOff>,
}

/// A joint where the nearest held pose misses the pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JointOff {
    /// The joint's full name.
    pub joint: String,
    /// The pose's angle, in degrees.
    pub pose_deg: f64,
    /// The nearest held pose's angle, in degrees.
    pub held_deg: f64,
}

/// One key of the layout.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeyLoss {
    /// The key's label.
    pub label: String,
    /// Whether its finger still reaches it (above the key and pressed).
    pub reachable: bool,
    /// Whether the intact hand reaches it (a key out of reach anyway is not a loss).
    pub reachable_intact: bool,
    /// How far the fingertip stays from the key, in mm (`None`: no finger of the hand takes it).
    pub error_mm: Option<f64>,
    /// The finger the assignment picks (`None`: none of this hand).
    pub finger: Option<String>,
}

/// The keys' assignment to fingers: the nearest finger that still reaches the key, so a
/// key counts as lost only when no finger of the hand reaches it any more.
pub const KEY_ASSIGNMENT: Assignment = Assignment::OneHandWithinReach;

/// The lost-tendon mask (by tendon index) of the tendons named in `without`: each a tendon
/// of the hand (an unknown name is refused with the hand's tendons listed), named once.
pub fn lost_named<S: AsRef<str>>(hand: &Hand, without: &[S]) -> Result<Vec<bool>, ControlError> {
    let indices =
        without.iter().map(|n| solve::tendon_named(hand, n.as_ref())).collect::<Result<Vec<_>, _>>()?;
    Ok(solve::lost_tendons(hand, &indices)?)
}

/// `hand` narrowed to what it can still hold without the tendons named in `without`: each
/// joint's limits are its held range ([`solve::hand_within`]). Fingertip IK on it (the
/// typing plan's reach check) uses only angles the remaining tendons hold.
pub fn hand_without<S: AsRef<str>>(hand: &Hand, without: &[S]) -> Result<Hand, ControlError> {
    let lost = lost_named(hand, without)?;
    Ok(solve::hand_within(hand, &solve::held_ranges(hand, &lost)?)?)
}

/// What `hand` can still reach with the tendons named in `without` lost: its joints, the
/// hand file's poses and, given a layout, its keys (each given to the nearest finger that
/// reaches it, [`KEY_ASSIGNMENT`]). Names are checked before anything is solved.
pub fn muscle_loss<S: AsRef<str>>(
    hand: &Hand,
    layout: Option<&KeyboardLayout>,
    without: &[S],
) -> Result<LossReport, ControlError> {
    let lost = lost_named(hand, without)?;
    let intact_mask = vec![false; hand.tendon_count()];
    // Chains that lost a tendon; the others hold what they held intact.
    let chains: Vec<usize> =
        (0..hand.chains.len()).filter(|&c| hand.chains[c].tendon_ids.iter().any(|&t| lost[t])).collect();
    let mut held = Vec::with_capacity(hand.joint_count());
    let mut intact = Vec::with_capacity(hand.joint_count());
    for ci in 0..hand.chains.len() {
        let now = solve::chain_held_ranges(hand, ci, &lost)?;
        if chains.contains(&ci) {
            intact.extend(solve::chain_held_ranges(hand, ci, &intact_mask)?);
        } else {
            intact.extend_from_slice(&now);
        }
        held.extend(now);
    }
    let joints = hand
        .joints
        .iter()
        .enumerate()
        .map(|(j, info)| {
            let lost_deg = (intact[j].span_rad() - held[j].span_rad()).to_degrees().max(0.0);
            JointLoss {
                joint: info.name.clone(),
                min_deg: held[j].min_rad.to_degrees(),
                max_deg: held[j].max_rad.to_degrees(),
                lost_deg: if lost_deg < NO_LOSS_DEG { 0.0 } else { lost_deg },
            }
        })
        .collect();
    let worst = |near: &[f64], target: &[f64]| {
        near.iter().zip(target).map(|(a, b)| (a - b).abs()).enumerate().fold((0, 0.0), |best, (j, e)| {
            if e > best.1 {
                (j, e)
            } else {
                best
            }
        })
    };
    let mut poses = Vec::with_capacity(hand.poses.len());
    for p in &hand.poses {
        let near = solve::nearest_held_pose(hand, &p.joints_rad, &lost, &chains)?;
        let (j, error_rad) = worst(&near.joints_rad, &p.joints_rad);
        let reachable = error_rad <= POSE_TOLERANCE_RAD;
        let reachable_intact = reachable || {
            let near = solve::nearest_held_pose(hand, &p.joints_rad, &intact_mask, &chains)?;
            worst(&near.joints_rad, &p.joints_rad).1 <= POSE_TOLERANCE_RAD
        };
        let mut off: Vec<JointOff> = (0..hand.joint_count())
            .filter(|&j| (near.joints_rad[j] - p.joints_rad[j]).abs() > POSE_TOLERANCE_RAD)
            .map(|j| JointOff {
                joint: hand.joints[j].name.clone(),
                pose_deg: p.joints_rad[j].to_degrees(),
                held_deg: near.joints_rad[j].to_degrees(),
            })
            .collect();
        off.sort_by(|a, b| (b.held_deg - b.pose_deg).abs().total_cmp(&(a.held_deg - a.pose_deg).abs()));
        poses.push(PoseLoss {
            pose: p.name.clone(),
            reachable,
            reachable_intact,
            error_deg: error_rad.to_degrees(),
            joint: (!reachable).then(|| hand.joints[j].name.clone()),
            off,
        });
    }
    let keys = match layout {
        Some(layout) => key_losses(hand, &solve::hand_within(hand, &held)?, layout)?,
        None => Vec::new(),
    };
    Ok(LossReport { without: without.iter().map(|n| n.as_ref().to_string()).collect(), joints, poses, keys })
}

/// A text's typing plan without some tendons, against the intact hand's.
#[derive(Debug, Clone, PartialEq)]
pub struct TypingLoss {
    /// The plan on the hand narrowed to what its remaining tendons hold ([`hand_without`]).
    pub plan: TypingPlan,
    /// The text positions (in characters) of the keys the intact hand types and this plan
    /// does not: the keys lost with the muscles.
    pub lost: Vec<usize>,
}

/// `text` planned on `hand` without the tendons named in `without` (names checked first),
/// and which of its keys the loss costs.
pub fn plan_text_without<S: AsRef<str>>(
    hand: &Hand,
    layout: &KeyboardLayout,
    text: &str,
    timing: &StrokeTiming,
    assignment: Assignment,
    without: &[S],
) -> Result<TypingLoss, ControlError> {
    let within = hand_without(hand, without)?;
    let plan = typing::plan_text_with(&within, layout, text, timing, assignment)?;
    let intact = typing::plan_text_with(hand, layout, text, timing, assignment)?;
    let lost = plan
        .skipped
        .iter()
        .map(|s| s.text_index)
        .filter(|i| !intact.skipped.iter().any(|s| s.text_index == *i))
        .collect();
    Ok(TypingLoss { plan, lost })
}

/// Every key of `layout`, planned alone on `within` (the hand narrowed to its held ranges),
/// and whether the intact `hand` reaches it.
fn key_losses(hand: &Hand, within: &Hand, layout: &KeyboardLayout) -> Result<Vec<KeyLoss>, ControlError> {
    let mut out = Vec::with_capacity(layout.keys.len());
    for key in &layout.keys {
        let Some(ch) = key.chars.chars().next() else {
            out.push(KeyLoss {
                label: key.label.clone(),
                reachable: false,
                reachable_intact: false,
                error_mm: None,
                finger: None,
            });
            continue;
        };
        let (reachable, error_mm, finger) = key_reach(within, layout, ch)?;
        out.push(KeyLoss {
            label: key.label.clone(),
            reachable,
            reachable_intact: reachable || key_reach(hand, layout, ch)?.0,
            error_mm,
            finger,
        });
    }
    Ok(out)
}

/// Whether `hand` types `ch` on `layout`, the finger's reach error (mm; `None`: no finger
/// takes it) and the finger.
fn key_reach(
    hand: &Hand,
    layout: &KeyboardLayout,
    ch: char,
) -> Result<(bool, Option<f64>, Option<String>), ControlError> {
    let plan =
        typing::plan_text_with(hand, layout, &ch.to_string(), &StrokeTiming::default(), KEY_ASSIGNMENT)?;
    Ok(match (plan.strokes.first(), plan.skipped.first().map(|s| &s.reason)) {
        (Some(stroke), _) => (true, stroke.reach_error_mm, Some(stroke.digit.name().to_string())),
        (None, Some(SkipReason::Unreachable { digit, error_mm, .. })) => {
            (false, Some(*error_mm), Some(digit.name().to_string()))
        }
        (None, _) => (false, None, None),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::typing::REACH_TOLERANCE_MM;

    fn hand(name: &str) -> Hand {
        Hand::load(format!("{}/hands/{name}.ron", env!("CARGO_MANIFEST_DIR"))).unwrap()
    }

    fn qwerty() -> KeyboardLayout {
        KeyboardLayout::load(std::path::Path::new(&format!(
            "{}/keyboards/qwerty.ron",
            env!("CARGO_MANIFEST_DIR")
        )))
        .unwrap()
    }

    fn joint<'r>(r: &'r LossReport, name: &str) -> &'r JointLoss {
        r.joints.iter().find(|j| j.joint == name).unwrap()
    }

    fn pose<'r>(r: &'r LossReport, name: &str) -> &'r PoseLoss {
        r.poses.iter().find(|p| p.pose == name).unwrap()
    }

    #[test]
    fn without_the_deep_flexor_the_dip_flexes_no_further_than_its_rest() {
        // Only the FDP flexes the DIP of the test finger; the extensor crossing it can only
        // straighten it. So the DIP is held between straight and its rest angle (10 deg).
        let h = hand("test-finger");
        let r = muscle_loss(&h, None, &["fdp"]).unwrap();
        let dip = joint(&r, "index.dip");
        assert!(dip.min_deg.abs() < 1e-6 && (dip.max_deg - 10.0).abs() < 1e-6, "{dip:?}");
        assert!((dip.lost_deg - 70.0).abs() < 1e-6, "{dip:?}");
        // The superficial flexor still flexes the PIP and the MCP all the way.
        for name in ["index.pip", "index.mcp_flex"] {
            assert_eq!(joint(&r, name).lost_deg, 0.0, "{:?}", joint(&r, name));
        }
        let fist = pose(&r, "fist");
        assert!(!fist.reachable && fist.reachable_intact, "{fist:?}");
        assert_eq!(fist.joint.as_deref(), Some("index.dip"));
        assert!((fist.error_deg - 60.0).abs() < 0.5, "{fist:?}");
        // The human index likewise: the FDP is the only flexor of its DIP (rest 10 deg).
        let human = hand("human");
        let lost = lost_named(&human, &["fdp_index"]).unwrap();
        let held = solve::held_ranges(&human, &lost).unwrap();
        let dip = held[human.joint_index("index.dip").unwrap()];
        assert!(dip.min_rad.abs() < 1e-9 && (dip.max_rad.to_degrees() - 10.0).abs() < 1e-6, "{dip:?}");
        // Straightening needs no flexor: held as before.
        let open = pose(&r, "open");
        assert!(open.reachable && open.reachable_intact, "{open:?}");
    }

    #[test]
    fn without_the_radial_interosseous_the_abduction_side_of_the_range_is_lost() {
        let h = hand("test-finger");
        let r = muscle_loss(&h, None, &["radial_interosseous"]).unwrap();
        let abd = joint(&r, "index.mcp_abd");
        // Nothing else pulls the finger radially: the range stops at rest (0 deg).
        assert!((abd.min_deg + 20.0).abs() < 1e-6 && abd.max_deg.abs() < 1e-6, "{abd:?}");
        assert!((abd.lost_deg - 20.0).abs() < 1e-6);
        // The human hand's first dorsal interosseous likewise.
        let h = hand("human");
        let r = muscle_loss(&h, None, &["di1"]).unwrap();
        let abd = joint(&r, "index.mcp_abd");
        assert!((abd.min_deg + 20.0).abs() < 1e-6 && abd.max_deg.abs() < 1e-6, "{abd:?}");
        let spread = pose(&r, "spread");
        assert!(!spread.reachable && spread.joint.as_deref() == Some("index.mcp_abd"), "{spread:?}");
    }

    #[test]
    fn without_a_tendon_with_a_redundant_partner_nothing_is_lost() {
        // The extensor indicis extends the index alongside the EDC: losing it loses no
        // range, and every pose the intact hand holds is still held.
        let h = hand("human");
        let r = muscle_loss(&h, Some(&qwerty()), &["extensor_indicis"]).unwrap();
        for j in &r.joints {
            assert_eq!(j.lost_deg, 0.0, "{j:?}");
        }
        for p in &r.poses {
            assert_eq!(p.reachable, p.reachable_intact, "{p:?}");
        }
        for k in &r.keys {
            assert_eq!(k.reachable, k.reachable_intact, "{k:?}");
        }
        assert!(r.keys.iter().any(|k| k.reachable), "no key reached at all");
    }

    #[test]
    fn without_every_flexor_of_a_finger_none_of_its_keys_is_typed_by_it() {
        let h = hand("robot-hand");
        let layout = qwerty();
        let intact = muscle_loss(&h, Some(&layout), &[] as &[&str]).unwrap();
        let r = muscle_loss(&h, Some(&layout), &["flex_index"]).unwrap();
        assert_eq!(r.without, ["flex_index"]);
        assert!(joint(&r, "index.pip").max_deg.abs() < 1e-6 && joint(&r, "index.dip").max_deg.abs() < 1e-6);
        // The index typed keys intact; now it types none, and the keys no other finger
        // takes over are lost, with the distance the index still falls short.
        let by_index: Vec<&KeyLoss> =
            intact.keys.iter().filter(|k| k.reachable && k.finger.as_deref() == Some("index")).collect();
        assert!(by_index.len() > 3, "{by_index:?}");
        assert!(!r.keys.iter().any(|k| k.reachable && k.finger.as_deref() == Some("index")));
        let lost: Vec<&KeyLoss> = r.keys.iter().filter(|k| k.reachable_intact && !k.reachable).collect();
        assert!(!lost.is_empty());
        for k in &lost {
            assert!(k.error_mm.unwrap() > REACH_TOLERANCE_MM, "{k:?}");
        }
        // The intact report loses nothing and agrees with itself.
        for k in &intact.keys {
            assert_eq!(k.reachable, k.reachable_intact, "{k:?}");
        }
        assert!(intact.joints.iter().all(|j| j.lost_deg == 0.0));
    }

    #[test]
    fn an_unknown_or_repeated_tendon_is_refused_with_the_hand_s_tendons() {
        let h = hand("test-finger");
        let err = muscle_loss(&h, None, &["fpl"]).unwrap_err().to_string();
        assert!(err.contains("fpl") && err.contains("fdp, fds, edc"), "{err}");
        let err = muscle_loss(&h, None, &["fdp", "fdp"]).unwrap_err().to_string();
        assert!(err.contains("fdp") && err.contains("twice"), "{err}");
    }
}
