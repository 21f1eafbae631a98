//! `tendon console`: the controller and its web console in one process. Parses, starts the
//! library's console (`tendon::console`) on the bus or the in-process simulator, prints the
//! URL, serves until a signal, and prints the safe state read back.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use tendon::calib::select;
use tendon::console::session::calibration_in_use;
use tendon::console::sim_clock::{sim_setup, RealTimeSim};
use tendon::console::{worker, ConsoleConfig};
use tendon::control::keyboard::KeyboardLayout;
use tendon::dynamixel::ClientConfig;
use tendon::spool::MeasuredSpool;

use super::common::HandArg;
use super::drive::LoopArgs;
use super::{exit, BusOptions};

const LAYOUT: &str = include_str!("../../keyboards/qwerty.ron");

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub hand: HandArg,
    /// Serial port of the bus.
    #[arg(long, conflicts_with = "sim", required_unless_present = "sim")]
    pub port: Option<String>,
    /// Baud rate of the bus (bit/s).
    #[arg(long, default_value_t = 1_000_000, requires = "port")]
    pub baud: u32,
    /// Run on the in-process simulator of this scenario (RON) instead of a bus.
    #[arg(long)]
    pub sim: Option<PathBuf>,
    /// Address to listen on (default 127.0.0.1 and a free port).
    #[arg(long, default_value = "127.0.0.1:0")]
    pub listen: std::net::SocketAddr,
    /// The keyboard layout typing uses (RON); default the shipped QWERTY.
    #[arg(long)]
    pub layout: Option<PathBuf>,
    /// Where recordings go.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// The loop's options, as `tendon move` takes them (`--duration` and `--log` unused).
    #[command(flatten)]
    pub loop_args: LoopArgs,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let hand = args.hand.load()?;
    args.loop_args.check(&hand)?;
    let layout = match &args.layout {
        Some(p) => KeyboardLayout::load(p)?,
        None => KeyboardLayout::from_ron_str(LAYOUT, "keyboards/qwerty.ron")?,
    };
    let options = args.loop_args.options();
    let stop = tendon::control::interrupt::install();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the server's runtime")?;
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(args.listen))
        .with_context(|| format!("listening on {}", args.listen))?;
    let addr = listener.local_addr()?;
    let config = |measured: Vec<Option<MeasuredSpool>>, source: String, calibration| ConsoleConfig {
        hand: hand.clone(),
        measured,
        options,
        source,
        calibration,
        layout: Some(layout.clone()),
        out_dir: args.out.clone(),
    };
    let running = if let Some(path) = &args.sim {
        // The hand's calibration as `tendon move` picks it (`--calib`, else calib/<hand>.ron),
        // measured on this simulator; `--no-calib`: the plant's truth.
        let source = select::source(&hand, args.loop_args.calib.as_deref(), args.loop_args.no_calib);
        let file = match &source {
            Some(s) => Some((s.path(), tendon::calib::file::load(s.path())?)),
            None => None,
        };
        let sim = sim_setup(&hand, path, file.as_ref().map(|(p, f)| (*p, f)))?;
        match &source {
            Some(s) => eprintln!("calibration: {}", s.path().display()),
            None => eprintln!("calibration: none; the simulator's true spools (--no-calib)"),
        }
        worker::spawn(
            sim.client,
            config(sim.measured, sim.source, sim.calibration),
            Some(RealTimeSim::truth),
        )?
    } else {
        let port = args.port.clone().context("--port or --sim")?;
        let bus = BusOptions { port: port.clone(), baud: args.baud, protocol: 2 };
        bus.check()?;
        let spools = args.loop_args.spools(&hand, &port)?;
        let source = select::source(&hand, args.loop_args.calib.as_deref(), args.loop_args.no_calib);
        let file = match &source {
            Some(s) => Some((s.path(), tendon::calib::file::load(s.path())?)),
            None => None,
        };
        let calibration = calibration_in_use(&hand, file.as_ref().map(|(p, f)| (*p, f)), &spools.measured);
        let client = super::connect::open_client(
            &bus,
            ClientConfig {
                return_delay_us: args.loop_args.return_delay_us,
                margin_us: 1500,
                ..ClientConfig::default()
            },
        )?;
        worker::spawn(
            client,
            config(spools.measured.clone(), format!("port {port} @ {}", args.baud), calibration),
            None,
        )?
    };
    say(&format_args!("console: http://{addr}/"));
    let console = running.console.clone();
    let shutdown = async move {
        while !stop.load(std::sync::atomic::Ordering::SeqCst) {
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
    };
    runtime.block_on(tendon::console::server::serve(console.clone(), listener, shutdown))?;
    console.shutdown();
    let safe = running.thread.join().map_err(|_| anyhow::anyhow!("the control loop's thread panicked"))?;
    let cause = tendon::control::interrupt::requested();
    match safe {
        Some(safe) if safe.verified() => {
            say(&safe);
            Ok(cause.map_or(ExitCode::SUCCESS, |c| ExitCode::from(c.exit_code())))
        }
        Some(safe) => {
            eprintln!("{safe}");
            Ok(ExitCode::from(exit::NOT_SAFE))
        }
        None => {
            say(&"no servo was touched");
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// A line on stdout; where stdout is gone (its reader closed it before shutdown), on stderr
/// instead of a panic, so the safe state read back is still said somewhere.
fn say(line: &dyn std::fmt::Display) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if writeln!(out, "{line}").and_then(|()| out.flush()).is_err() {
        let _ = writeln!(std::io::stderr(), "{line}");
    }
}
