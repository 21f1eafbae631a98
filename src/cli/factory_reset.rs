//! `tendon factory-reset`: a servo's control table back to factory values, keeping
//! its ID, or its ID and baud rate, when asked.

use std::process::ExitCode;

use tendon::dynamixel::instructions::ResetMode;
use tendon::ops;

use super::connect::ServoArgs;

/// What a factory reset may keep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Keep {
    Id,
    Baud,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub servo: ServoArgs,
    /// What to keep: `id`, or `id,baud`. Without it everything is reset: the servo
    /// then answers on ID 1 at 57600 bit/s.
    #[arg(long, value_enum, value_delimiter = ',')]
    pub keep: Vec<Keep>,
}

impl Args {
    pub fn mode(&self) -> Result<ResetMode, ops::OpsError> {
        ops::reset_mode(self.keep.contains(&Keep::Id), self.keep.contains(&Keep::Baud))
    }
}

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let mode = args.mode()?;
    let mut client = args.servo.open(verbose)?;
    let ack = client.factory_reset(args.servo.id, mode)?;
    let kept = match mode {
        ResetMode::All => "nothing kept: it now answers on ID 1 at 57600 bit/s",
        ResetMode::KeepId => "ID kept; baud rate back to 57600 bit/s",
        ResetMode::KeepIdAndBaud => "ID and baud rate kept",
    };
    let sent = if ack.is_some() { "factory reset" } else { "sent a factory reset (not acknowledged)" };
    println!("ID {} {sent}: {kept}", args.servo.id);
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::test_support::*;

    fn mode(argv: &[&str]) -> Result<ResetMode, ops::OpsError> {
        let cli = Cli::try_parse_from(argv).unwrap();
        let Command::FactoryReset(args) = cli.command else { panic!("not factory-reset") };
        args.mode()
    }

    #[test]
    fn parses_the_three_modes() {
        assert_eq!(mode(&["tendon", "factory-reset", "3", "--port", "p"]).unwrap(), ResetMode::All);
        assert_eq!(
            mode(&["tendon", "factory-reset", "3", "--port", "p", "--keep", "id"]).unwrap(),
            ResetMode::KeepId
        );
        assert_eq!(
            mode(&["tendon", "factory-reset", "3", "--port", "p", "--keep", "id,baud"]).unwrap(),
            ResetMode::KeepIdAndBaud
        );
        assert_eq!(
            mode(&["tendon", "factory-reset", "3", "--port", "p", "--keep", "baud", "--keep", "id"]).unwrap(),
            ResetMode::KeepIdAndBaud
        );
        assert!(mode(&["tendon", "factory-reset", "3", "--port", "p", "--keep", "baud"]).is_err());
    }

    #[test]
    fn refuses_bad_resets() {
        let bad = |argv: &[&str]| Cli::try_parse_from(argv).unwrap_err().to_string();
        assert!(bad(&["tendon", "factory-reset", "3", "--port", "p", "--keep", "gains"]).contains("gains"));
        assert!(refused_by_ops(&["tendon", "factory-reset", "253", "--port", "p"], |e| matches!(
            e,
            OpsError::BadId { text, .. } if text == "253"
        )));
    }
}
