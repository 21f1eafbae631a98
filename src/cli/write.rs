//! `tendon write`: one control-table item by name, the value in its unit or raw.
//! Everything that can be refused is refused before the Write is sent.

use std::process::ExitCode;

use tendon::ops;

use super::connect::{self, ServoArgs};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub servo: ServoArgs,
    /// Register name as in the control table (`goal_position`, `goal_current`, ...).
    pub name: String,
    /// The value: with a unit where the item has one (`90deg`, `1.5rad`, `300mA`,
    /// `0.3A`, `12V`, `57600bps`, `500us`, `50%`), or a raw integer.
    #[arg(allow_hyphen_values = true)]
    pub value: String,
}

pub fn run(args: Args, verbose: u8) -> anyhow::Result<ExitCode> {
    let mut client = args.servo.open(verbose)?;
    let w = ops::write_named(&mut client, args.servo.id, &args.name, &args.value)?;
    let r = &w.plan.register;
    println!(
        "ID {} {} (address {}) = {} ({}): {}",
        w.identity.id,
        r.name,
        r.address,
        w.plan.raw,
        ops::format_value(r, w.plan.raw),
        if w.acknowledged { "written" } else { "sent (not acknowledged at this Status Return Level)" }
    );
    connect::warn_alert(w.identity.id, w.alert || w.identity.alert);
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use crate::cli::test_support::*;
    use tendon::dynamixel::control_table::ControlTableError;
    use tendon::ops::OpsError;

    #[test]
    fn parses_write_with_units_and_negative_values() {
        let args = parse_args!(Write, ["write", "2", "goal_position", "90deg", "--port", "p"]);
        assert_eq!((args.servo.id, args.name.as_str(), args.value.as_str()), (2, "goal_position", "90deg"));
        let args = parse_args!(Write, ["write", "--port", "p", "2", "goal_current", "-300mA"]);
        assert_eq!(args.value, "-300mA");
    }

    #[test]
    fn refuses_bad_writes() {
        let bad = |argv: &[&str]| Cli::try_parse_from(argv).unwrap_err().to_string();
        assert!(refused_by_ops(
            &["tendon", "write", "253", "goal_position", "0", "--port", "p"],
            |e| matches!(
                e,
                OpsError::BadId { text, .. } if text == "253"
            )
        ));
        assert!(bad(&["tendon", "write", "1", "goal_position", "--port", "p"]).contains("VALUE"));
    }

    /// What the model decides (an unknown register, a read-only one, a value out of
    /// range) is refused by the library before anything is sent; see `tendon::ops`.
    #[test]
    fn an_unknown_register_or_value_is_refused_by_the_plan() {
        let table = tendon::dynamixel::control_table::Model::Xc330T288.table();
        let err = tendon::ops::plan_write(table, "goal_postion", "90deg").unwrap_err();
        assert!(
            matches!(&err, OpsError::Table(ControlTableError::UnknownRegister { name, .. }) if name == "goal_postion"),
            "{err}"
        );
        let err = tendon::ops::plan_write(table, "goal_position", "90 dgr").unwrap_err();
        assert!(
            matches!(&err, OpsError::BadValue { register: "goal_position", text, .. } if text == "90 dgr"),
            "{err}"
        );
    }
}
