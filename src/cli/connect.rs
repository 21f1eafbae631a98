//! Opening the bus for the bus subcommands: the serial port named by [`BusOptions`]
//! and a driver on it, plus the few lines of output they share.

use std::time::Duration;

use anyhow::Context;
use tendon::bus::serial::SerialTransport;
use tendon::bus::{Instant, Transport, TransportError};
use tendon::dynamixel::{Client, ClientConfig, Protocol, StaleReply, ONE_SHOT_MARGIN_US};
use tendon::ops::{self, Identity};

use super::BusOptions;

/// The bus and one servo on it: what the single-servo subcommands (`read`, `write`, `dump`,
/// `reboot`, `factory-reset`) take first.
#[derive(Debug, Clone, clap::Args)]
pub struct ServoArgs {
    #[command(flatten)]
    pub bus: BusOptions,
    /// Servo ID (0-252).
    #[arg(value_parser = ops::parse_id)]
    pub id: u8,
}

impl ServoArgs {
    /// The bus opened as [`open`] does.
    pub fn open(&self, verbose: u8) -> anyhow::Result<Client<Logged<SerialTransport>>> {
        open(&self.bus, verbose)
    }
}

/// The port opened at the given baud with a driver speaking the given protocol; with
/// `verbose` > 0 every byte sent and received is logged on stderr.
pub fn open(bus: &BusOptions, verbose: u8) -> anyhow::Result<Client<Logged<SerialTransport>>> {
    let (transport, config) =
        port_and_config(bus, ClientConfig { margin_us: ONE_SHOT_MARGIN_US, ..ClientConfig::default() })?;
    let mut client = Client::with_config(Logged { inner: transport, log: verbose > 0 }, config);
    if verbose > 0 {
        client.set_stale_hook(Some(log_stale));
    }
    Ok(client)
}

/// The port opened with a driver configured as `config` says, but for the protocol (from
/// `bus`) and the reply margin (`config`'s plus what the port's adapter may hold back).
pub fn open_client(bus: &BusOptions, config: ClientConfig) -> anyhow::Result<Client<SerialTransport>> {
    let (transport, config) = port_and_config(bus, config)?;
    Ok(Client::with_config(transport, config))
}

/// Every subcommand opens its port here: one place warns about a slow USB adapter and
/// widens the reply deadlines to match it.
fn port_and_config(
    bus: &BusOptions,
    config: ClientConfig,
) -> anyhow::Result<(SerialTransport, ClientConfig)> {
    let protocol = Protocol::from_number(bus.protocol)
        .with_context(|| format!("protocol {} does not exist (1 or 2)", bus.protocol))?;
    bus.check()?;
    let transport = SerialTransport::open(&bus.port, bus.baud)?;
    if let Some(warning) = transport.latency_warning() {
        eprintln!("warning: {warning}");
    }
    let margin_us = margin_with_latency_timer_us(config.margin_us, transport.latency_timer_ms());
    Ok((transport, ClientConfig { protocol, margin_us, ..config }))
}

/// A USB adapter holds received bytes for up to its latency timer before passing them on:
/// a reply is that much later than its wire time, on top of the usual margin.
fn margin_with_latency_timer_us(margin_us: u32, latency_timer_ms: Option<u32>) -> u32 {
    margin_us.saturating_add(latency_timer_ms.map_or(0, |ms| ms.saturating_mul(1000)))
}

/// `-v`: a status packet skipped because it did not fit the request in flight.
fn log_stale(s: &StaleReply) {
    eprintln!(
        "-- skipped stale reply from ID {} ({} data bytes) to {} awaiting ID {} ({} data bytes)",
        s.id, s.len, s.instruction, s.expected_id, s.expected_len
    );
}

/// `ID 1: XC330-T288 (model number 1220), firmware 52`.
pub fn describe(identity: &Identity) -> String {
    format!(
        "ID {}: {} (model number {}), firmware {}",
        identity.id,
        identity.model_name(),
        identity.model_number,
        identity.firmware_version
    )
}

/// Says so on stderr when a reply carried the alert bit.
pub fn warn_alert(id: u8, alert: bool) {
    if alert {
        eprintln!(
            "warning: ID {id} has a hardware error latched (alert bit); \
             `tendon read {id} hardware_error_status` says which, `tendon reboot {id}` clears it"
        );
    }
}

/// A transport that logs the bytes it moves (`-v`), as `-> FF FF FD ...` and `<- ...`.
pub struct Logged<T> {
    inner: T,
    log: bool,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect::<Vec<_>>().join(" ")
}

impl<T: Transport> Transport for Logged<T> {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn baud_rate(&self) -> u32 {
        self.inner.baud_rate()
    }
    fn set_baud_rate(&mut self, baud: u32) -> Result<(), TransportError> {
        if self.log {
            eprintln!("-- {baud} bit/s");
        }
        self.inner.set_baud_rate(baud)
    }
    fn write_all(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        if self.log {
            eprintln!("-> {}", hex(bytes));
        }
        self.inner.write_all(bytes)
    }
    fn read(&mut self, buf: &mut [u8], deadline: Instant) -> Result<usize, TransportError> {
        let n = self.inner.read(buf, deadline)?;
        if self.log && n > 0 {
            eprintln!("<- {}", hex(&buf[..n]));
        }
        Ok(n)
    }
    fn discard_input(&mut self) -> Result<(), TransportError> {
        self.inner.discard_input()
    }
    fn now(&self) -> Instant {
        self.inner.now()
    }
    fn sleep(&mut self, duration: Duration) {
        self.inner.sleep(duration)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_adapters_latency_timer_widens_the_reply_margin() {
        assert_eq!(margin_with_latency_timer_us(1_500, None), 1_500, "a pty or a native UART");
        assert_eq!(margin_with_latency_timer_us(1_500, Some(1)), 2_500);
        assert_eq!(margin_with_latency_timer_us(ONE_SHOT_MARGIN_US, Some(16)), 26_000, "the FTDI default");
        assert_eq!(margin_with_latency_timer_us(u32::MAX, Some(16)), u32::MAX);
    }
}
