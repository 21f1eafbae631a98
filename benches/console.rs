//! The hand console's costs, on the robot hand's in-process simulator in real time (the loop
//! at 200 Hz, its default), served on 127.0.0.1:
//!
//! 1. the loop's rate (cycles counted over wall time) with no client, then with one WebSocket
//!    client taking every `state`, and their ratio;
//! 2. the `state` messages that client receives a second;
//! 3. the process's resident memory (VmRSS) over a long session: one client connected,
//!    moving the hand (a joint slider swept, a pose, a fingertip target) every half second,
//!    sampled every 10 s.
//!
//! `cargo bench --bench console` (or `--profile test` for a quicker build) (`CONSOLE_BENCH_SECONDS` per rate phase, default 10;
//! `CONSOLE_BENCH_SESSION_SECONDS` for the session, default 60: 600 is the ten minutes).

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::json;
use tendon::console::protocol::ServerMessage;
use tendon::console::sim_clock::{sim_setup, RealTimeSim};
use tendon::console::{worker, Console, ConsoleConfig};
use tendon::control::keyboard::KeyboardLayout;
use tendon::control::run::LoopOptions;
use tendon::hand::Hand;
use tokio_tungstenite::tungstenite::Message;

fn seconds(var: &str, default: u64) -> Duration {
    Duration::from_secs(std::env::var(var).ok().and_then(|v| v.parse().ok()).unwrap_or(default))
}

fn cycles(console: &Console) -> u64 {
    match console.state() {
        ServerMessage::State(s) => s.loop_stats.cycles,
        _ => 0,
    }
}

/// Loop cycles a second over `span`.
async fn loop_rate(console: &Console, span: Duration) -> f64 {
    let (c0, t0) = (cycles(console), Instant::now());
    tokio::time::sleep(span).await;
    (cycles(console) - c0) as f64 / t0.elapsed().as_secs_f64()
}

fn rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // `cargo bench` passes `--bench`; `cargo test --all-targets` runs this once as a check
    // that it works, in a few seconds.
    let measuring = std::env::args().any(|a| a == "--bench");
    let phase = seconds("CONSOLE_BENCH_SECONDS", if measuring { 10 } else { 1 });
    let session = seconds("CONSOLE_BENCH_SESSION_SECONDS", if measuring { 60 } else { 2 });
    let hand = Hand::load(root.join("hands/robot-hand.ron")).unwrap();
    let sim = sim_setup(&hand, &root.join("sim/robot-hand.ron"), None).unwrap();
    let out_dir = std::env::temp_dir().join(format!("tendon-console-bench-{}", std::process::id()));
    let config = ConsoleConfig {
        hand: hand.clone(),
        measured: sim.measured,
        options: LoopOptions::default(),
        source: sim.source,
        calibration: sim.calibration,
        layout: Some(KeyboardLayout::load(&root.join("keyboards/qwerty.ron")).unwrap()),
        out_dir: out_dir.clone(),
    };
    let rate_hz = config.options.rate_hz;
    let running = worker::spawn(sim.client, config, Some(RealTimeSim::truth)).unwrap();
    let console: Arc<Console> = running.console.clone();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(tendon::console::server::serve(console.clone(), listener, async {
        let _ = stop_rx.await;
    }));
    while cycles(&console) < 100 {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    println!("console bench: robot hand, loop asked {rate_hz} Hz, {} s per phase", phase.as_secs());

    let alone = loop_rate(&console, phase).await;
    let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws")).await.unwrap();
    let (mut sink, mut stream) = ws.split();
    let states = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let counted = states.clone();
    let reader = tokio::spawn(async move {
        while let Some(Ok(m)) = stream.next().await {
            if let Message::Text(t) = m {
                if t.starts_with("{\"type\":\"state\"") {
                    counted.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
            }
        }
    });
    tokio::time::sleep(Duration::from_millis(500)).await;
    let s0 = states.load(std::sync::atomic::Ordering::Relaxed);
    let t0 = Instant::now();
    let with_client = loop_rate(&console, phase).await;
    let received =
        (states.load(std::sync::atomic::Ordering::Relaxed) - s0) as f64 / t0.elapsed().as_secs_f64();
    println!("state then: {}", &console.state().to_json()[..200]);
    println!("loop rate, no client:        {alone:.1} Hz");
    println!("loop rate, one client:       {with_client:.1} Hz");
    println!("ratio (one client / none):   {:.3}", with_client / alone);
    println!("states received by a client: {received:.1} /s");

    // The long session: the client commands the hand every half second.
    let send = |m: serde_json::Value| Message::Text(m.to_string().into());
    sink.send(send(json!({"type": "take_control", "name": "bench"}))).await.unwrap();
    let start = Instant::now();
    let mut next_sample = Duration::ZERO;
    let mut samples = Vec::new();
    let mut step = 0u64;
    while start.elapsed() < session {
        if start.elapsed() >= next_sample {
            samples.push((start.elapsed().as_secs(), rss_kib()));
            next_sample += Duration::from_secs(10);
        }
        let command = match step % 4 {
            0 => json!({"type": "joints", "deg": {"index.pip": 20.0 + (step % 20) as f64 * 3.0}}),
            1 => json!({"type": "pose", "name": if step % 8 == 1 { "fist" } else { "open" }}),
            2 => json!({"type": "fingertip", "chain": "index", "target_mm": [40.0, 20.0, 120.0]}),
            _ => json!({"type": "muscles", "mode": "puppet", "lengths_mm": {"flex_middle": 244.0}}),
        };
        sink.send(send(command)).await.unwrap();
        step += 1;
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    samples.push((start.elapsed().as_secs(), rss_kib()));
    let (first, last) = (samples[0].1, samples[samples.len() - 1].1);
    let max = samples.iter().map(|s| s.1).max().unwrap_or(0);
    println!(
        "RSS over a {} s session ({step} commands): first {first} KiB, max {max} KiB, last {last} KiB ({:+} KiB)",
        session.as_secs(),
        last as i64 - first as i64
    );
    println!(
        "  samples (s, KiB): {}",
        samples.iter().map(|(t, k)| format!("{t}:{k}")).collect::<Vec<_>>().join(" ")
    );
    println!("state after the session: {}", &console.state().to_json()[..120]);
    drop(sink);
    reader.abort();
    console.shutdown();
    let _ = stop_tx.send(());
    let _ = server.await;
    let safe = tokio::task::spawn_blocking(move || running.thread.join().unwrap()).await.unwrap();
    println!("end: {}", safe.map_or("no servo touched".to_owned(), |s| s.to_string()));
    let _ = std::fs::remove_dir_all(out_dir);
}
