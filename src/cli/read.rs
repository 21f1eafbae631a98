//! `tendon read`: one control-table item by name (raw and in its unit), or raw bytes
//! by address.

use std::process::ExitCode;

use tendon::ops::{self, Item};

use super::connect::{self, ServoArgs};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub servo: ServoArgs,
    /// Register name as in the control table (`present_position`) or an address (`132`, `0x84`).
    #[arg(value_parser = ops::parse_item)]
    pub item: Item,
    /// Bytes to read at an address (default: the size of the item starting there).
    #[arg(value_parser = clap::value_parser!(u16).range(1..))]
    pub len: Option<u16>,
}

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let mut client = args.servo.open(verbose)?;
    match &args.item {
        Item::Name(name) => {
            if args.len.is_some() {
                anyhow::bail!("a length goes with an address, not with a register name ({name})");
            }
            let r = ops::read_named(&mut client, args.servo.id, name)?;
            println!(
                "ID {} {} (address {}, {} byte(s)) = {} ({})",
                r.id,
                r.register.name,
                r.register.address,
                r.register.size,
                r.raw,
                r.value_text()
            );
            connect::warn_alert(r.id, r.alert);
        }
        Item::Address(address) => {
            let r = ops::read_address(&mut client, args.servo.id, *address, args.len)?;
            let hex: Vec<String> = r.bytes.iter().map(|b| format!("{b:02X}")).collect();
            let named = match r.register {
                Some(reg) => {
                    let raw = reg.decode(&r.bytes);
                    format!(" = {} {} ({})", reg.name, raw, ops::format_value(&reg, raw))
                }
                None => String::new(),
            };
            println!(
                "ID {} address {} ({} byte(s)): {}{named}",
                r.id,
                r.address,
                r.bytes.len(),
                hex.join(" ")
            );
            connect::warn_alert(r.id, r.alert);
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;
    use tendon::ops::Item;

    #[test]
    fn parses_read_by_name_and_by_address() {
        let args = parse_args!(Read, ["read", "1", "present_position", "--port", "p"]);
        assert_eq!((args.servo.id, args.item, args.len), (1, Item::Name("present_position".into()), None));
        let args = parse_args!(Read, ["read", "--port", "p", "3", "0x84", "4"]);
        assert_eq!((args.servo.id, args.item, args.len), (3, Item::Address(132), Some(4)));
    }

    #[test]
    fn refuses_bad_reads() {
        let bad = |argv: &[&str]| Cli::try_parse_from(argv).unwrap_err().to_string();
        assert!(refused_by_ops(&["tendon", "read", "253", "present_position", "--port", "p"], |e| matches!(
            e,
            OpsError::BadId { text, .. } if text == "253"
        )));
        assert!(bad(&["tendon", "read", "1", "--port", "p"]).contains("ITEM"));
        assert!(bad(&["tendon", "read", "1", "132", "0", "--port", "p"]).contains("0"));
        assert!(refused_by_ops(&["tendon", "read", "1", "99999", "--port", "p"], |e| matches!(
            e,
            OpsError::BadItem { text, .. } if text == "99999"
        )));
        assert!(bad(&["tendon", "read", "1", "present_position"]).contains("--port"));
    }
}
