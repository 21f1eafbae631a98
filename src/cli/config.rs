//! `tendon config diff | apply | pull`: a servo configuration file against the bus.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use tendon::bus::serial::SerialTransport;
use tendon::config::bus::{self as on_bus, AddressChange, ApplyOptions, Presence, ServoOutcome};
use tendon::config::ServoConfigFile;
use tendon::dynamixel::{Client, ClientConfig, ONE_SHOT_MARGIN_US};

use super::{connect, BusOptions};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub action: Action,
}

#[derive(Debug, clap::Subcommand)]
pub enum Action {
    /// What differs between the file and the bus, register by register. Writes nothing.
    Diff {
        #[arg(long)]
        config: PathBuf,
        #[command(flatten)]
        bus: BusOptions,
    },
    /// Put the file on the servos, read every register back, restore torque.
    Apply {
        #[arg(long)]
        config: PathBuf,
        #[command(flatten)]
        bus: BusOptions,
        /// Show what would be written; write nothing.
        #[arg(long)]
        dry_run: bool,
        /// After a refusal, go on with the other servos instead of putting everything back.
        #[arg(long)]
        keep_going: bool,
        /// Move a servo to a new ID first (OLD:NEW); refused if NEW already answers.
        #[arg(long = "set-id", value_parser = parse_id_change)]
        set_id: Vec<(u8, u8)>,
    },
    /// Print a configuration file for what answers on the bus.
    Pull {
        #[command(flatten)]
        bus: BusOptions,
        /// Hand name written in the file.
        #[arg(long, default_value = "pulled")]
        hand: String,
        /// Highest ID scanned.
        #[arg(long, default_value_t = 252)]
        max_id: u8,
    },
}

fn parse_id_change(s: &str) -> Result<(u8, u8), String> {
    let (a, b) = s.split_once(':').ok_or_else(|| format!("`{s}`: expected OLD:NEW, e.g. 1:7"))?;
    let id = |x: &str| x.trim().parse::<u8>().map_err(|e| format!("`{x}` in `{s}`: {e}"));
    Ok((id(a)?, id(b)?))
}

fn open(bus: &BusOptions) -> anyhow::Result<Client<SerialTransport>> {
    connect::open_client(bus, ClientConfig { margin_us: ONE_SHOT_MARGIN_US, ..ClientConfig::default() })
}

fn load(path: &std::path::Path) -> anyhow::Result<ServoConfigFile> {
    ServoConfigFile::load(path).with_context(|| format!("servo configuration {}", path.display()))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    match args.action {
        Action::Diff { config, bus } => {
            let file = load(&config)?;
            let mut client = open(&bus)?;
            let diffs = on_bus::diff(&mut client, &file)?;
            let mut same = true;
            for d in &diffs {
                match &d.presence {
                    Presence::Missing => println!("ID {}: no reply at {} bps", d.id, bus.baud),
                    Presence::WrongModel { expected, found_model_number } => {
                        println!(
                            "ID {}: expected {expected}, found model number {found_model_number:?}",
                            d.id
                        )
                    }
                    Presence::Found { .. } if d.registers.is_empty() => {
                        println!("ID {}: as configured", d.id)
                    }
                    Presence::Found { .. } => {
                        for r in &d.registers {
                            println!(
                                "ID {}: {} (address {}): bus {} -> file {}",
                                d.id, r.register.name, r.register.address, r.actual_shown, r.wanted_shown
                            );
                        }
                    }
                }
                same &= d.matches();
            }
            Ok(if same { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Action::Apply { config, bus, dry_run, keep_going, set_id } => {
            let file = load(&config)?;
            let mut client = open(&bus)?;
            let options = ApplyOptions { dry_run, keep_going, id_changes: set_id };
            let report = on_bus::apply(&mut client, &file, &options)?;
            for c in report.address_changes.iter() {
                println!("{}", address_change(c));
            }
            for s in &report.servos {
                print_outcome(s.id, &s.outcome, dry_run);
                if let (Some(before), Some(after)) = (s.torque_before, s.torque_after) {
                    if before != after {
                        println!("ID {}: torque was {}, is {}", s.id, on_off(before), on_off(after));
                    }
                }
            }
            for c in &report.baud_changes {
                println!("{}", address_change(c));
            }
            Ok(if report.ok() { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Action::Pull { bus, hand, max_id } => {
            let mut client = open(&bus)?;
            let (file, skipped) = on_bus::pull(&mut client, &hand, 0..=max_id.min(252))?;
            for s in &skipped {
                eprintln!("ID {}: not pulled: {}", s.id, s.reason);
            }
            if file.servos.is_empty() {
                anyhow::bail!(
                    "no servo this controller configures answered on {} at {} bps",
                    bus.port,
                    bus.baud
                );
            }
            if let Err(e) = file.validate(std::path::Path::new("(pulled)")) {
                eprintln!("warning: the bus holds a configuration the file format refuses: {e}");
            }
            print!("{}", file.to_text()?);
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn on_off(on: bool) -> &'static str {
    if on {
        "on"
    } else {
        "off"
    }
}

fn address_change(c: &AddressChange) -> String {
    match c {
        AddressChange::IdChanged { from, to } => format!("ID {from} -> {to}: done"),
        AddressChange::IdTaken { from, to, model_number } => {
            format!("ID {from} -> {to}: refused, ID {to} already answers (model number {model_number:?})")
        }
        AddressChange::IdNotFound { from } => format!("ID {from}: no reply, nothing to renumber"),
        AddressChange::IdNotConfirmed { from, to, error } => {
            format!("ID {from} -> {to}: not confirmed: {error}")
        }
        AddressChange::BaudChanged { id, from, to } => {
            format!("ID {id}: baud {from} -> {to} bps, answers at {to}")
        }
        AddressChange::BaudNotConfirmed { id, from, to, answers_at_old } => format!(
            "ID {id}: baud {from} -> {to} bps NOT confirmed (no reply at {to}); {}",
            if *answers_at_old {
                format!("still answers at {from}")
            } else {
                format!("no reply at {from} either")
            }
        ),
    }
}

fn print_outcome(id: u8, outcome: &ServoOutcome, dry_run: bool) {
    match outcome {
        ServoOutcome::Applied { writes } | ServoOutcome::WouldWrite { writes } => {
            if writes.is_empty() {
                println!("ID {id}: as configured, nothing to write");
            }
            for w in writes {
                let verb = if dry_run { "would write" } else { "wrote, verified" };
                println!("ID {id}: {} {}: {} -> {}", w.register.name, verb, w.before_shown, w.shown);
            }
        }
        ServoOutcome::Refused { register, shown, error, restored, not_restored, .. } => {
            println!("ID {id}: REFUSED {register} = {shown}: {error}");
            if !restored.is_empty() {
                println!("ID {id}: restored {}", restored.join(", "));
            }
            if !not_restored.is_empty() {
                println!("ID {id}: COULD NOT restore {}", not_restored.join(", "));
            }
        }
        ServoOutcome::VerifyFailed { mismatches } => {
            for m in mismatches {
                println!(
                    "ID {id}: {} reads back {}, wrote {}",
                    m.register.name, m.actual_shown, m.wanted_shown
                );
            }
        }
        ServoOutcome::RolledBack { writes_undone, not_restored } => {
            println!("ID {id}: put back ({writes_undone} register(s)) after the refusal");
            if !not_restored.is_empty() {
                println!("ID {id}: COULD NOT restore {}", not_restored.join(", "));
            }
        }
        ServoOutcome::Skipped => println!("ID {id}: not touched"),
        ServoOutcome::Missing => println!("ID {id}: no reply"),
        ServoOutcome::WrongModel { expected, found_model_number } => {
            println!("ID {id}: expected {expected}, found model number {found_model_number:?}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::test_support::{Cli, Parser};

    #[test]
    fn config_subcommands_parse() {
        let cli = Cli::try_parse_from([
            "tendon",
            "config",
            "apply",
            "--config",
            "f.ron",
            "--port",
            "/dev/ttyUSB0",
            "--dry-run",
            "--set-id",
            "1:7",
        ])
        .unwrap();
        let super::super::Command::Config(Args { action: Action::Apply { dry_run, set_id, bus, .. } }) =
            cli.command
        else {
            panic!()
        };
        assert!(dry_run);
        assert_eq!(set_id, vec![(1, 7)]);
        assert_eq!(bus.baud, 1_000_000);
        assert!(Cli::try_parse_from(["tendon", "config", "diff", "--config", "f.ron", "--port", "p"]).is_ok());
        assert!(Cli::try_parse_from(["tendon", "config", "pull", "--port", "p", "--baud", "4000000"]).is_ok());
        assert!(Cli::try_parse_from([
            "tendon", "config", "apply", "--config", "f", "--port", "p", "--set-id", "1-7"
        ])
        .is_err());
        assert!(
            Cli::try_parse_from(["tendon", "config", "diff", "--port", "p"]).is_err(),
            "--config is required"
        );
    }
}
