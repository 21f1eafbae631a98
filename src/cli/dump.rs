//! `tendon dump`: a servo's whole control table, item by item, raw and in units.

use std::process::ExitCode;

use tendon::ops::{self, table::dump_table};

use super::connect::{self, ServoArgs};

/// The bus and the servo: nothing else.
pub type Args = ServoArgs;

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let mut client = args.open(verbose)?;
    let dump = ops::dump(&mut client, args.id)?;
    println!("{}", connect::describe(&dump.identity));
    print!("{}", dump_table(&dump));
    if !dump.unreachable.is_empty() {
        let names: Vec<&str> = dump.unreachable.iter().map(|r| r.name).collect();
        println!(
            "not read ({} item(s) beyond address 255, out of reach of Protocol 1.0): {}",
            names.len(),
            names.join(", ")
        );
    }
    connect::warn_alert(args.id, dump.identity.alert);
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;

    #[test]
    fn parses_dump() {
        let args = parse_args!(Dump, ["dump", "12", "--port", "p", "--protocol", "2"]);
        assert_eq!(args.id, 12);
        assert!(Cli::try_parse_from(["tendon", "dump", "253", "--port", "p"]).is_err());
        assert!(Cli::try_parse_from(["tendon", "dump", "--port", "p"]).is_err(), "the ID is required");
    }
}
