//! Command-line interface: one module per subcommand, each with an `Args` struct
//! (clap derive) and a `run` function that calls the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod calibrate;
mod config;
mod export;
mod ports;
mod render;
mod sim;
mod solve;

/// Options every bus subcommand takes.
#[derive(Debug, Clone, clap::Args)]
pub struct BusOptions {
    /// Serial port of the bus (e.g. /dev/ttyUSB0, or the link made by `tendon sim`).
    #[arg(long)]
    pub port: String,
    /// Baud rate in bit/s.
    #[arg(long, default_value_t = 1_000_000)]
    pub baud: u32,
    /// Dynamixel protocol version.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub protocol: u8,
}

/// A controller for tendon-driven robot hands on Dynamixel servo spools.
#[derive(Debug, Parser)]
#[command(name = "tendon", version, about)]
pub struct Cli {
    /// More output (-v: each bus exchange).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the serial ports on this machine.
    Ports(ports::Args),
    /// Serve a simulated servo bus on a pseudo-terminal.
    Sim(sim::Args),
    /// Measure every spool's zero offset and radius; saves calib/<hand>.ron after each tendon.
    Calibrate(calibrate::Args),
    /// Servo configuration files against the bus: diff, apply, pull.
    Config(config::Args),
    /// Write the hand in another tool's format (MuJoCo MJCF).
    Export(export::Args),
    /// Joint angles <-> tendon lengths, fingertip targets.
    Solve(solve::Args),
    /// Draw the hand at a pose (palm side and side views) as SVG.
    Render(render::Args),
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Ports(args) => ports::run(args),
        Command::Sim(args) => sim::run(args, cli.verbose),
        Command::Config(args) => config::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Export(args) => export::run(args),
        Command::Solve(args) => solve::run(args),
        Command::Render(args) => render::run(args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_definition_is_consistent() {
        Cli::command().debug_assert();
    }
}
