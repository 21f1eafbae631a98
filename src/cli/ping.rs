//! `tendon ping`: one servo's model and firmware, or every servo (broadcast ping).

use std::process::ExitCode;

use tendon::ops::{self, table::scan_table, Found};

use super::{connect, BusOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub bus: BusOptions,
    /// Servo ID (0-252); without it, a broadcast ping lists every servo that answers.
    #[arg(value_parser = ops::parse_id)]
    pub id: Option<u8>,
}

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let mut client = connect::open(&args.bus, verbose)?;
    match args.id {
        Some(id) => {
            let identity = ops::identify(&mut client, id)?;
            println!("{}", connect::describe(&identity));
            connect::warn_alert(id, identity.alert);
        }
        None => {
            let found: Vec<Found> = ops::scan(&mut client, 0..=252, &[args.bus.baud])?.found;
            if found.is_empty() {
                eprintln!(
                    "no servo answered a broadcast ping on {} at {} bit/s",
                    args.bus.port, args.bus.baud
                );
                return Ok(ExitCode::FAILURE);
            }
            print!("{}", scan_table(&found));
            for f in &found {
                connect::warn_alert(f.identity.id, f.identity.alert);
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;

    #[test]
    fn parses_ping_of_one_servo_or_all() {
        let args = parse_args!(Ping, ["ping", "7", "--port", "/tmp/bus", "--baud", "57600"]);
        assert_eq!((args.id, args.bus.baud, args.bus.protocol), (Some(7), 57_600, 2));
        let args = parse_args!(Ping, ["ping", "--port", "/tmp/bus"]);
        assert_eq!(args.id, None, "no ID: broadcast");
    }

    #[test]
    fn refuses_ids_that_are_not_servo_ids() {
        // `-1` reads as an option: clap refuses it before the library's parser sees it.
        let err = Cli::try_parse_from(["tendon", "ping", "-1", "--port", "p"]).unwrap_err();
        assert_eq!(err.kind(), clap::error::ErrorKind::UnknownArgument, "{err}");
        for id in ["253", "254", "300", "x"] {
            let refused = |e: &OpsError| matches!(e, OpsError::BadId { text, .. } if text == id);
            assert!(refused_by_ops(&["tendon", "ping", id, "--port", "p"], refused), "{id}");
        }
        // The one wording check of the family: the message says what the IDs are.
        let err = Cli::try_parse_from(["tendon", "ping", "253", "--port", "p"]).unwrap_err().to_string();
        assert!(err.contains("0..=252"), "{err}");
    }
}
