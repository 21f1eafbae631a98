//! `tendon reboot`: restarts a servo (RAM items back to defaults, torque off, a
//! latched hardware error cleared).

use std::process::ExitCode;

use super::connect::ServoArgs;

/// The bus and the servo: nothing else.
pub type Args = ServoArgs;

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let mut client = args.open(verbose)?;
    let ack = client.reboot(args.id)?;
    println!(
        "ID {} {}: RAM items back to their defaults, torque off",
        args.id,
        if ack.is_some() { "rebooting" } else { "sent a reboot (not acknowledged)" }
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;

    #[test]
    fn parses_reboot() {
        let args = parse_args!(Reboot, ["reboot", "4", "--port", "p", "--baud", "3000000"]);
        assert_eq!((args.id, args.bus.baud), (4, 3_000_000));
        assert!(Cli::try_parse_from(["tendon", "reboot", "254", "--port", "p"]).is_err());
    }
}
