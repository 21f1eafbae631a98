//! `tendon move`: one move of the hand on the bus (a named pose, joint angles, a fingertip
//! target, raw tendon lengths, or a recording of joint commands replayed), the loop timing
//! at the end, non-zero exit on a fault.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use glam::DVec3;
use tendon::control::check::check_tolerance_deg;
use tendon::control::recording::load_recording;
use tendon::control::target::{fingertip_targets, EndOfMove};
use tendon::hand::Hand;

use super::common::{pairs, parse_assignment, parse_fingertip, HandOnBusArgs};
use super::drive::{drive, LoopArgs};
use super::exit;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub on: HandOnBusArgs,
    #[command(flatten)]
    pub target: TargetArgs,
    #[command(flatten)]
    pub loop_args: LoopArgs,
    /// Largest joint error (deg, estimated from the spools) at the end that counts as the
    /// target reached, in (0, 180]; beyond it the joint is named and the exit is non-zero.
    #[arg(long, default_value_t = 2.0)]
    pub tolerance_deg: f64,
}

#[derive(Debug, clap::Args)]
#[group(required = true, multiple = false)]
pub struct TargetArgs {
    /// A pose named in the hand file (open, fist, point, ...).
    #[arg(long)]
    pub pose: Option<String>,
    /// Joint angles in degrees, `chain.joint=deg,...`, each joint once; unnamed joints at
    /// rest. Values past a limit are clamped to it before anything is sent.
    #[arg(long, value_delimiter = ',', value_parser = parse_assignment)]
    pub joints: Option<Vec<(String, f64)>>,
    /// A fingertip target, `FINGER=x,y,z` (mm, hand frame).
    #[arg(long, value_parser = parse_fingertip)]
    pub fingertip: Option<(String, DVec3)>,
    /// Tendon lengths in mm, `tendon=mm,...`, each within the tendon's length limits (as
    /// `tendon solve joints` takes them), as strings pulled or paid out: the other
    /// tendons of their fingers give, other fingers keep their rest lengths. The pose they
    /// settle to against the joints' passive stiffness (spring model) is the target.
    #[arg(long, value_delimiter = ',', value_parser = parse_assignment)]
    pub lengths: Option<Vec<(String, f64)>>,
    /// A recording of joint commands (CSV: `t_s` and one `<joint>_deg` column per joint, as
    /// `tendon console` records them) played in its own time, after a lead-in of
    /// `--duration` to its first row; every row clamped to the limits.
    #[arg(long, value_name = "FILE")]
    pub replay: Option<PathBuf>,
}

/// The joint targets of the move: the library's reading of what the user named.
fn target(hand: &Hand, t: &TargetArgs) -> anyhow::Result<Vec<f64>> {
    if let Some(name) = &t.pose {
        return Ok(hand.named_pose(name)?.to_vec());
    }
    if let Some(joints) = &t.joints {
        // Not checked against the limits: the loop clamps (and says so).
        return hand
            .targets_from_degrees(&pairs(joints))
            .with_context(|| format!("--joints for hand `{}`", hand.name));
    }
    if let Some((finger, p)) = &t.fingertip {
        return Ok(fingertip_targets(hand, hand.chain_named(finger)?, *p)?);
    }
    if let Some(lengths) = &t.lengths {
        let commanded = tendon::solve::commanded_lengths(hand, lengths)
            .with_context(|| format!("--lengths for hand `{}`", hand.name))?;
        return Ok(tendon::solve::pose_for_lengths(hand, &commanded)?);
    }
    bail!("no target: give --pose, --joints, --fingertip, --lengths or --replay")
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // Every argument is checked before the port is opened.
    let hand = args.on.load()?;
    args.loop_args.check(&hand)?;
    args.loop_args.check_on_bus(&hand, &args.on.bus)?;
    check_tolerance_deg(args.tolerance_deg).context("--tolerance-deg")?;
    let duration_s = args.loop_args.duration;
    let (target, replay) = match &args.target.replay {
        Some(path) => (Vec::new(), Some(load_recording(&hand, path)?)),
        None => (target(&hand, &args.target)?, None),
    };
    let plan = |controller: &crate::cli::drive::LoopController<'_, '_>| {
        let (trajectory, clamps) = match &replay {
            Some(rows) => controller.plan_replay(rows, duration_s)?,
            None => controller.plan_move(&target, duration_s)?,
        };
        for c in &clamps {
            println!("clamped: {c}");
        }
        Ok(trajectory)
    };
    let slack_below_n = args.loop_args.options().slack_below_n;
    drive(&hand, &args.on.bus, &args.loop_args, plan, |r, trajectory, spools| {
        let end =
            EndOfMove::judge(&hand, &r.estimated_rad, &r.tensions_n, trajectory.end_rad(), slack_below_n)
                .with_model_flagged(&hand, &spools.model_flagged_tendons);
        reached(&hand, &end, trajectory.end_rad(), args.tolerance_deg)
    })
}

/// Says whether the estimate is within `tolerance_deg` of the (clamped) target on every
/// joint and the spools confirm it; a joint further off is named, what the spools cannot
/// confirm is said, and the exit is non-zero.
fn reached(hand: &Hand, end: &EndOfMove, target_rad: &[f64], tolerance_deg: f64) -> ExitCode {
    let worst = end.worst;
    let off_deg = worst.off_deg;
    for line in end.doubts(hand) {
        eprintln!("{line}");
    }
    if end.reached(tolerance_deg) {
        println!(
            "reached: every joint within {off_deg:.2} deg of the target (tolerance {tolerance_deg} deg)"
        );
        ExitCode::SUCCESS
    } else if worst.within(tolerance_deg) {
        eprintln!(
            "not reached: every joint within {off_deg:.2} deg of the target by the estimate, which the spools do \
             not confirm (tolerance {tolerance_deg} deg)"
        );
        ExitCode::from(exit::NOT_REACHED)
    } else {
        eprintln!(
            "not reached: {} is {off_deg:.2} deg from its target {:.2} deg (tolerance {tolerance_deg} deg)",
            hand.joints[worst.joint].name,
            target_rad[worst.joint].to_degrees()
        );
        ExitCode::from(exit::NOT_REACHED)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::test_support::*;

    #[test]
    fn a_move_short_of_its_target_or_not_confirmed_exits_as_not_reached() {
        let hand = shipped_hand("test-finger");
        let target = hand.pose("point").unwrap().to_vec();
        let mut pre = tendon::solve::PretensionedLengths::new(&hand);
        tendon::solve::lengths_for_pose(&hand, &target, 6.0, &mut pre).unwrap();
        let mut off = target.clone();
        off[2] += 1.5f64.to_radians();
        let end = |q: &[f64], t: &[f64]| EndOfMove::judge(&hand, q, t, &target, 0.2);
        assert_eq!(reached(&hand, &end(&off, &pre.tensions_n), &target, 2.0), ExitCode::SUCCESS);
        assert_eq!(
            reached(&hand, &end(&off, &pre.tensions_n), &target, 1.0),
            ExitCode::from(exit::NOT_REACHED)
        );
        // On target by the estimate, but with the interossei slack the abduction is the
        // model's word, not the spools'.
        let mut slack = pre.tensions_n.clone();
        slack[hand.tendon_index("radial_interosseous").unwrap()] = 0.0;
        slack[hand.tendon_index("ulnar_interosseous").unwrap()] = 0.0;
        let e = end(&target, &slack);
        assert!(
            e.doubts(&hand).iter().any(|l| l.starts_with("not confirmed: index.mcp_abd")),
            "{:?}",
            e.doubts(&hand)
        );
        assert_eq!(reached(&hand, &e, &target, 2.0), ExitCode::from(exit::NOT_REACHED));
    }

    #[test]
    fn each_kind_of_target_is_read_by_the_library() {
        let hand = shipped_hand("robot-hand");
        let t = |extra: &[&str]| target(&hand, &parse_move(extra).unwrap().target);
        assert_eq!(t(&["--pose", "fist"]).unwrap(), hand.pose("fist").unwrap());
        let err = t(&["--pose", "nope"]).unwrap_err().to_string();
        assert!(err.starts_with("hand `robot-hand` has no pose `nope` (poses: "), "{err}");
        let err = format!("{:#}", t(&["--joints", "index.knuckle=3"]).unwrap_err());
        assert!(err.starts_with("--joints for hand `robot-hand`: no joint named `index.knuckle`"), "{err}");
        let err = t(&["--fingertip", "pinky=1,2,3"]).unwrap_err().to_string();
        assert!(err.starts_with("hand `robot-hand` has no finger `pinky`"), "{err}");
        let err = format!("{:#}", t(&["--lengths", "flex_pinky=240"]).unwrap_err());
        assert!(err.starts_with("--lengths for hand `robot-hand`: no tendon named `flex_pinky`"), "{err}");
        let q = t(&["--lengths", "flex_index=240"]).unwrap();
        assert!(q[hand.joint_index("index.pip").unwrap()] > 1f64.to_radians(), "{q:?}");
    }

    #[test]
    fn a_recording_is_a_target_of_its_own() {
        let args = parse_move(&["--replay", "out/console-1.csv"]).unwrap();
        assert_eq!(args.target.replay.as_deref(), Some(std::path::Path::new("out/console-1.csv")));
        assert!(parse_move(&["--replay", "a.csv", "--pose", "fist"]).is_err(), "one target at a time");
    }

    #[test]
    fn the_tolerance_parses() {
        assert_eq!(parse_move_fist(&["--tolerance-deg", "0.5"]).unwrap().tolerance_deg, 0.5);
    }
}
