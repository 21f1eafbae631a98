//! Does the hand model fit the rig? The consistency check of one tendon's calibration.
//!
//! The fit draws one line through the spool positions at the tendon's two known poses
//! (its own stops and its antagonists'): two poses always fit a line, so a stop that is
//! not where the model puts it, or a moment arm that is off at one joint, only bends the
//! radius and the zero offset, with no residual. The taut search gives a third pose, the
//! reference (rest) pose, where the model's length change is zero by definition, measured
//! with the joints free rather than on a stop: the line must pass through the taut
//! position there. How far it misses ([`ModelCheck::reference_residual_mm`]) is what the
//! model gets wrong between the poses, in mm of string.
//!
//! A miss is traced to its likely cause by asking, for each joint the tendon spans, how
//! far that joint's stops (both of them, moved together) would have to sit from the
//! model's, or how far its moment arm would have to be off, to make the miss: the
//! smallest plausible explanation is named. A shift of one joint's stops biases every
//! tendon crossing it the same way; [`agree_on_stops`] names the stop where two tendons
//! across the same joint point at it alike.
//!
//! What the check cannot see, by physics: a moment arm off by the same share at every joint
//! a tendon crosses is, to the spool, a different radius; the fit takes it into the radius
//! and the spool map stays right (the fitted radius then sits off the hand file's, which
//! [`RADIUS_NOTE_SHARE`] notes without flagging). A miss smaller than the taut search's
//! repeatability ([`FLAG_RESIDUAL_MM`]) is not flagged either.

use serde::{Deserialize, Serialize};

use crate::hand::Hand;
use crate::solve;

/// A miss at the reference pose above this (mm of string) flags the tendon: on the
/// simulator's model-true plants (listed truth and seeds 1-3) the refined taut search and
/// the zero-current extrapolation agree within 0.075 mm, and the flag must not fire there.
pub const FLAG_RESIDUAL_MM: f64 = 0.12;

/// A fitted radius further than this share from the hand file's is named in the check
/// (not a flag: it is either the spool or moment arms off alike at every joint, and the
/// fit is right for both).
pub const RADIUS_NOTE_SHARE: f64 = 0.06;

/// The model check of one tendon's calibration, as the calibration file keeps it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelCheck {
    /// Spool position where the taut search found tension at the reference pose (ticks,
    /// the calibration's frame): the fitted line's zero should be here.
    pub taut_ticks: i32,
    /// The fitted line's length change at `taut_ticks` (mm): zero when the model's
    /// poses and moment arms agree with the rig.
    pub reference_residual_mm: f64,
    /// The fitted radius over the hand file's.
    pub radius_share_of_nominal: f64,
    /// Why the fit is not to be trusted, each with its likely cause; empty: it fits.
    pub flags: Vec<String>,
    /// Notes that do not make the fit wrong (a radius far from the hand file's).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

impl ModelCheck {
    /// Whether the model does not fit this tendon.
    pub fn flagged(&self) -> bool {
        !self.flags.is_empty()
    }
}

/// The measurements behind the check of one tendon.
#[derive(Clone, Debug)]
pub struct CheckInput<'a> {
    /// The tendon's index in the hand.
    pub tendon: usize,
    /// The pose the tendon pulled itself into (rad).
    pub self_pull_rad: &'a [f64],
    /// The pose its antagonists held (rad).
    pub held_rad: &'a [f64],
    /// Spool position where the taut search found tension at the reference pose (ticks).
    pub taut_ticks: i32,
    /// The fitted radius (mm).
    pub radius_mm: f64,
}

/// One way the model could be off that would explain the miss.
#[derive(Clone, Debug, PartialEq)]
pub enum Cause {
    /// Both stops of a joint sit this far from the model's (rad, positive: towards higher angles).
    Stop {
        /// The joint (hand index).
        joint: usize,
        /// The shift (rad).
        shift_rad: f64,
    },
    /// The tendon's moment arm at a joint is off by this share.
    MomentArm {
        /// The joint (hand index).
        joint: usize,
        /// True over model, minus one.
        share: f64,
    },
}

impl Cause {
    /// How implausible the cause is: its size over what a printed rig is typically off by
    /// (3 degrees of stop, 8 % of moment arm).
    fn score(&self) -> f64 {
        match self {
            Cause::Stop { shift_rad, .. } => shift_rad.abs() / 3f64.to_radians(),
            Cause::MomentArm { share, .. } => share.abs() / 0.08,
        }
    }

    /// Within what a rig can be off by at all (15 degrees, 30 %).
    fn plausible(&self) -> bool {
        match self {
            Cause::Stop { shift_rad, .. } => shift_rad.abs() <= 15f64.to_radians(),
            Cause::MomentArm { share, .. } => share.abs() <= 0.3,
        }
    }

    /// "stop of index.mcp_abd about +3.1° from the model's".
    pub fn describe(&self, hand: &Hand) -> String {
        match *self {
            Cause::Stop { joint, shift_rad } => {
                format!(
                    "stops of {} about {:+.1}° from the model's",
                    hand.joints[joint].name,
                    shift_rad.to_degrees()
                )
            }
            Cause::MomentArm { joint, share } => {
                format!("moment arm at {} about {:+.0} % off", hand.joints[joint].name, share * 100.0)
            }
        }
    }
}

/// The check's result with the causes still as numbers (for [`agree_on_stops`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Checked {
    /// As the file keeps it.
    pub check: ModelCheck,
    /// The plausible causes of the miss, likeliest first (empty when it fits).
    pub causes: Vec<Cause>,
}

/// `points`: (spool position in ticks, model length change in mm) of the two known poses
/// (the fit's points); `predicted_mm` the fitted line's length change at a tick.
pub fn check_tendon(
    hand: &Hand,
    input: &CheckInput<'_>,
    predicted_mm: impl Fn(i32) -> f64,
    held_dl_mm: f64,
    self_dl_mm: f64,
) -> Result<Checked, String> {
    let t = input.tendon;
    let residual = predicted_mm(input.taut_ticks);
    let nominal = hand.tendons[t].spool.radius_mm;
    let share = input.radius_mm / nominal;
    let mut notes = Vec::new();
    if (share - 1.0).abs() > RADIUS_NOTE_SHARE {
        notes.push(format!(
            "radius {:.3} mm is {:+.1} % from the hand file's {nominal} mm: another spool, or the moment arms \
             off alike at every joint (the fit is right for both)",
            input.radius_mm,
            (share - 1.0) * 100.0
        ));
    }
    let mut causes = Vec::new();
    let mut flags = Vec::new();
    if residual.abs() > FLAG_RESIDUAL_MM {
        causes = likely_causes(hand, input, residual, held_dl_mm, self_dl_mm)?;
        let likely = match causes.as_slice() {
            [] => "no single stop or moment arm explains it".to_string(),
            [one] => format!("likely cause: {}", one.describe(hand)),
            [one, two, ..] => {
                format!("likely cause: {}, or {}", one.describe(hand), two.describe(hand))
            }
        };
        flags.push(format!(
            "the fitted line misses the taut position at the reference pose by {residual:+.2} mm: the model's \
             stops or routing differ from the rig's ({likely}); radius and zero offset are biased"
        ));
    }
    Ok(Checked {
        check: ModelCheck {
            taut_ticks: input.taut_ticks,
            reference_residual_mm: residual,
            radius_share_of_nominal: share,
            flags,
            notes,
        },
        causes,
    })
}

/// Joints a tendon spans (moment arm above half a millimetre at rest).
fn spanned(hand: &Hand, tendon: usize) -> Result<Vec<usize>, String> {
    let mut fwd = solve::Forward::new(hand);
    solve::forward(hand, &hand.rest_pose(), &mut fwd).map_err(|e| e.to_string())?;
    Ok((0..hand.joint_count()).filter(|&j| fwd.moment_arms.get(tendon, j).abs() > 0.5).collect())
}

fn length_mm(hand: &Hand, tendon: usize, q: &[f64]) -> Result<f64, String> {
    let mut l = vec![0.0; hand.tendon_count()];
    solve::tendon_lengths(hand, q, &mut l).map_err(|e| e.to_string())?;
    Ok(l[tendon])
}

/// How far joint `j`'s stop moves at pose `q` per radian its base range moves: an
/// abduction range that narrows with flexion narrows its shift alike.
fn stop_scale(hand: &Hand, j: usize, q: &[f64]) -> f64 {
    let info = &hand.joints[j];
    let chain = &hand.chains[info.chain];
    match chain.model.abduction_limit {
        Some(a) if a.abduction == info.local => chain.model.abduction_scale(q[chain.first_joint + a.flexion]),
        _ => 1.0,
    }
}

/// For each joint the tendon spans, the stop shift and the moment-arm error that would
/// make the line miss the reference by `residual_mm`; the plausible ones, likeliest first.
///
/// With `e_s`, `e_h` the true minus the model's length change at the self-pull and held
/// poses and `x = dl + e` the true ones, the line through both misses the reference by
/// `(dl_h e_s - dl_s e_h) / (x_s - x_h)`; each hypothesis gives `e` per unit of its size.
fn likely_causes(
    hand: &Hand,
    input: &CheckInput<'_>,
    residual_mm: f64,
    held_dl_mm: f64,
    self_dl_mm: f64,
) -> Result<Vec<Cause>, String> {
    let t = input.tendon;
    let rest = hand.rest_pose();
    let rest_mm = length_mm(hand, t, &rest)?;
    let travel_mm = self_dl_mm - held_dl_mm;
    let miss_per = |e_self: f64, e_held: f64| (held_dl_mm * e_self - self_dl_mm * e_held) / travel_mm;
    let mut causes = Vec::new();
    for j in spanned(hand, t)? {
        // Stops: the length change per radian of shift at each pose (central difference).
        let h = 1e-4;
        let slope_at = |q: &[f64]| -> Result<f64, String> {
            let mut a = q.to_vec();
            let mut b = q.to_vec();
            a[j] += h;
            b[j] -= h;
            Ok((length_mm(hand, t, &a)? - length_mm(hand, t, &b)?) / (2.0 * h))
        };
        let e_self = slope_at(input.self_pull_rad)? * stop_scale(hand, j, input.self_pull_rad);
        let e_held = slope_at(input.held_rad)? * stop_scale(hand, j, input.held_rad);
        let per_rad = miss_per(e_self, e_held);
        if per_rad.abs() > 1e-9 {
            causes.push(Cause::Stop { joint: j, shift_rad: residual_mm / per_rad });
        }
        // Moment arm: the length change due to this joint alone, from rest to each pose.
        let alone = |q: &[f64]| -> Result<f64, String> {
            let mut p = rest.clone();
            p[j] = q[j];
            Ok(length_mm(hand, t, &p)? - rest_mm)
        };
        let per_share = miss_per(alone(input.self_pull_rad)?, alone(input.held_rad)?);
        if per_share.abs() > 1e-9 {
            causes.push(Cause::MomentArm { joint: j, share: residual_mm / per_share });
        }
    }
    causes.retain(Cause::plausible);
    causes.sort_by(|a, b| a.score().total_cmp(&b.score()));
    Ok(causes)
}

/// Tendons flagged in one run that cross the same joint and each explain their miss by a
/// shift of its stops of the same sign and within a factor of two: the stop, not their
/// spools or routing, is the likely cause. Returns, per tendon (same order as `checked`),
/// the agreed cause to name first, if any.
pub fn agree_on_stops(checked: &[Option<&Checked>]) -> Vec<Option<Cause>> {
    let stops = |c: &Checked| -> Vec<(usize, f64)> {
        c.causes
            .iter()
            .filter_map(|k| match *k {
                Cause::Stop { joint, shift_rad } => Some((joint, shift_rad)),
                Cause::MomentArm { .. } => None,
            })
            .collect()
    };
    let mut out = vec![None; checked.len()];
    for (i, a) in checked.iter().enumerate() {
        let Some(a) = a.filter(|c| c.check.flagged()) else { continue };
        for (joint, shift) in stops(a) {
            let agrees = checked.iter().enumerate().any(|(k, b)| {
                k != i
                    && b.filter(|c| c.check.flagged()).is_some_and(|b| {
                        stops(b).iter().any(|&(jb, sb)| {
                            jb == joint && sb * shift > 0.0 && (sb / shift) > 0.5 && (sb / shift) < 2.0
                        })
                    })
            });
            if agrees {
                out[i] = Some(Cause::Stop { joint, shift_rad: shift });
                break;
            }
        }
    }
    out
}

/// What a flag whose cause two tendons agree on says of it.
pub const AGREED_ACROSS_TENDONS: &str = "as another tendon across the joint shows";

/// The flag's text with `cause` named as the likely one, agreed across tendons.
pub fn with_agreed_cause(hand: &Hand, checked: &mut Checked, cause: &Cause) {
    let named = cause.describe(hand);
    for f in &mut checked.check.flags {
        if let Some(at) = f.find(" (likely cause: ") {
            let tail = f[at..].find("); ").map(|e| f[at + e + 1..].to_string()).unwrap_or_default();
            *f = format!("{} (likely cause: {named}, {AGREED_ACROSS_TENDONS}){tail}", &f[..at]);
        }
    }
}
