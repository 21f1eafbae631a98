//! `tendon render --hand FILE [--joints ...|--pose NAME] -o pose.svg`: the hand at a pose,
//! drawn from the palm side and from the side, tendons as lines.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use tendon::render::{document, Layout};

use super::common::{pairs, parse_assignment, HandArg};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub hand: HandArg,
    /// Joint angles in degrees, `chain.joint=deg` separated by commas; unnamed joints stay at
    /// rest (or at the `--pose`).
    #[arg(long, value_delimiter = ',', value_parser = parse_assignment)]
    pub joints: Vec<(String, f64)>,
    /// Start from a named pose of the hand file (`open`, `fist`, ...).
    #[arg(long)]
    pub pose: Option<String>,
    /// Where to write the SVG.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Drawing scale, pixels per mm.
    #[arg(long, default_value_t = 2.0)]
    pub px_per_mm: f64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !(args.px_per_mm.is_finite() && args.px_per_mm > 0.0) {
        bail!("--px-per-mm must be positive, got {}", args.px_per_mm);
    }
    let hand = args.hand.load()?;
    // Named joints override the pose; couplings and limits are checked again.
    let q = hand.pose_from_degrees_on(args.pose.as_deref(), &pairs(&args.joints))?;
    let layout = Layout::for_hand(&hand, args.px_per_mm);
    let title = match &args.pose {
        Some(p) => format!("{} — {p}", hand.name),
        None => hand.name.clone(),
    };
    let svg = document(&hand, &q, &layout, &title)?;
    std::fs::write(&args.output, svg).with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!("wrote {} ({:.0} x {:.0} px)", args.output.display(), layout.width_px, layout.height_px);
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;

    #[test]
    fn render_parses_joints_pose_and_output() {
        let cli = Cli::try_parse_from([
            "tendon",
            "render",
            "--hand",
            "hands/robot-hand.ron",
            "--joints",
            "index.pip=45,thumb.mcp=10",
            "--pose",
            "fist",
            "-o",
            "pose.svg",
        ])
        .unwrap();
        let Command::Render(a) = cli.command else { panic!("not render") };
        assert_eq!(a.joints.len(), 2);
        assert_eq!(a.pose.as_deref(), Some("fist"));
        assert_eq!(a.output.to_str(), Some("pose.svg"));
        assert_eq!(a.px_per_mm, 2.0);
        assert!(Cli::try_parse_from(["tendon", "render", "--hand", "h.ron"]).is_err(), "-o is required");
    }
}
