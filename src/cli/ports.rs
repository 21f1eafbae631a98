//! `tendon ports`: the serial ports this machine has.

use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    let ports = tendon::bus::serial::available_ports();
    if ports.is_empty() {
        println!("no serial ports found (start a simulated bus with `tendon sim --link PATH`)");
    }
    for port in ports {
        println!("{port}");
    }
    Ok(ExitCode::SUCCESS)
}
