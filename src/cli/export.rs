//! `tendon export mjcf --hand FILE [-o FILE]`: the hand as a MuJoCo model.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use super::common::HandArg;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub format: Format,
}

#[derive(Debug, clap::Subcommand)]
pub enum Format {
    /// A MuJoCo model (MJCF, metres): bodies, hinge joints with limits, the abduction range
    /// narrowing with flexion, couplings, tendons through sites (path routing) or over joints
    /// (pulley routing), slips through a whiffletree, links as springs.
    Mjcf(MjcfArgs),
}

#[derive(Debug, clap::Args)]
pub struct MjcfArgs {
    #[command(flatten)]
    pub hand: HandArg,
    /// Where to write the model; standard output when absent.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.format {
        Format::Mjcf(a) => {
            let hand = a.hand.load()?;
            let xml = tendon::export::mjcf(&hand);
            match &a.output {
                Some(path) => {
                    std::fs::write(path, xml).with_context(|| format!("writing {}", path.display()))?;
                    eprintln!(
                        "wrote {} ({} joints, {} tendons)",
                        path.display(),
                        hand.joint_count(),
                        hand.tendon_count()
                    );
                }
                None => super::common::emit(&xml)?,
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;

    #[test]
    fn export_mjcf_parses_its_hand_and_output() {
        let cli =
            Cli::try_parse_from(["tendon", "export", "mjcf", "--hand", "hands/human.ron", "-o", "h.xml"])
                .unwrap();
        let Command::Export(args) = cli.command else { panic!("not export") };
        let super::Format::Mjcf(a) = args.format;
        assert_eq!(a.hand.path.to_str(), Some("hands/human.ron"));
        assert_eq!(a.output.as_deref().and_then(|p| p.to_str()), Some("h.xml"));
        assert!(Cli::try_parse_from(["tendon", "export", "mjcf"]).is_err(), "--hand is required");
        assert!(Cli::try_parse_from(["tendon", "export", "urdf", "--hand", "x"]).is_err());
    }
}
