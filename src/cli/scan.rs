//! `tendon scan`: every servo on a bus, with its model, firmware and baud rate.

use std::ops::RangeInclusive;
use std::process::ExitCode;

use tendon::dynamixel::control_table::BAUD_RATES;
use tendon::ops::{self, table::scan_table};

use super::{connect, BusOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub bus: BusOptions,
    /// Try every Dynamixel baud rate (9600 to 4.5M bit/s) instead of --baud.
    #[arg(long, conflicts_with = "baud")]
    pub all_bauds: bool,
    /// IDs to look for: FIRST-LAST or one ID.
    #[arg(long, default_value = "0-252", value_parser = ops::parse_id_range)]
    pub ids: RangeInclusive<u8>,
}

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let mut client = connect::open(&args.bus, verbose)?;
    let bauds: Vec<u32> = if args.all_bauds { BAUD_RATES.to_vec() } else { vec![args.bus.baud] };
    let report = ops::scan(&mut client, args.ids.clone(), &bauds)?;
    for baud in &report.unsupported_bauds {
        eprintln!("warning: {} cannot be set to {baud} bit/s; not scanned at that rate", args.bus.port);
    }
    let found = report.found;
    let (first, last) = (args.ids.start(), args.ids.end());
    if found.is_empty() {
        let rates: Vec<String> = bauds.iter().map(u32::to_string).collect();
        eprintln!(
            "no servo answered on {} at {} bit/s (IDs {first}-{last}, protocol {})",
            args.bus.port,
            rates.join(", "),
            args.bus.protocol
        );
        return Ok(ExitCode::FAILURE);
    }
    print!("{}", scan_table(&found));
    for f in &found {
        connect::warn_alert(f.identity.id, f.identity.alert);
    }
    println!(
        "{} servo(s) on {} (IDs {first}-{last}, protocol {})",
        found.len(),
        args.bus.port,
        args.bus.protocol
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;

    #[test]
    fn parses_scan() {
        let args = parse_args!(Scan, ["scan", "--port", "/dev/ttyUSB0", "--ids", "1-20", "--protocol", "1"]);
        assert_eq!(args.bus.port, "/dev/ttyUSB0");
        assert_eq!(args.bus.baud, 1_000_000, "the default baud");
        assert_eq!(args.bus.protocol, 1);
        assert_eq!(args.ids, 1..=20);
        assert!(!args.all_bauds);
        let args = parse_args!(Scan, ["scan", "--port", "p", "--all-bauds"]);
        assert!(args.all_bauds);
        assert_eq!(args.ids, 0..=252);
        let args = parse_args!(Scan, ["scan", "--port", "p", "--baud", "57600"]);
        assert_eq!(args.bus.baud, 57_600);
    }

    #[test]
    fn refuses_bad_scan_options() {
        let bad = |argv: &[&str]| Cli::try_parse_from(argv).unwrap_err().to_string();
        assert!(bad(&["tendon", "scan"]).contains("--port"));
        assert!(bad(&["tendon", "scan", "--port", "p", "--baud", "57600", "--all-bauds"])
            .contains("cannot be used"));
        for ids in ["0-253", "9-3"] {
            let refused = |e: &OpsError| matches!(e, OpsError::BadIdRange { text, .. } if text == ids);
            assert!(refused_by_ops(&["tendon", "scan", "--port", "p", "--ids", ids], refused), "{ids}");
        }
        assert!(bad(&["tendon", "scan", "--port", "p", "--protocol", "3"]).contains("3"));
        assert!(bad(&["tendon", "scan", "--port", "p", "--baud", "fast"]).contains("fast"));
    }
}
