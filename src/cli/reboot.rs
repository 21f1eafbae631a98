//! `tendon reboot`: restarts a servo (RAM items back to defaults, torque off, a
//! latched hardware error cleared).

use std::process::ExitCode;

use super::connect::ServoArgs;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub servo: ServoArgs,
}

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let mut client = args.servo.open(verbose)?;
    let ack = client.reboot(args.servo.id)?;
    println!(
        "ID {} {}: RAM items back to their defaults, torque off",
        args.servo.id,
        if ack.is_some() { "rebooting" } else { "sent a reboot (not acknowledged)" }
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use crate::cli::{Cli, Command};
    use clap::Parser;

    #[test]
    fn parses_reboot() {
        let cli = Cli::try_parse_from(["tendon", "reboot", "4", "--port", "p", "--baud", "3000000"]).unwrap();
        let Command::Reboot(args) = cli.command else { panic!("not reboot") };
        assert_eq!((args.servo.id, args.servo.bus.baud), (4, 3_000_000));
        assert!(Cli::try_parse_from(["tendon", "reboot", "254", "--port", "p"]).is_err());
    }
}
