//! The console started in-process on a simulated hand and served on 127.0.0.1:0, and a
//! WebSocket client that talks to it as the page does.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tendon::console::sim_clock::{sim_setup, RealTimeSim, SimTruth};
use tendon::console::{worker, Console, ConsoleConfig};
use tendon::control::keyboard::KeyboardLayout;
use tendon::control::run::LoopOptions;
use tendon::hand::Hand;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

use crate::support::paths::repo_path;

pub struct Served {
    pub console: Arc<Console>,
    pub hand: Hand,
    pub addr: SocketAddr,
    pub out_dir: std::path::PathBuf,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    server: Option<tokio::task::JoinHandle<()>>,
    thread: Option<std::thread::JoinHandle<Option<tendon::SafeReport>>>,
}

/// `hands/<hand>.ron` on `sim/<hand>.ron`, served; the loop at 100 Hz, typing on QWERTY.
pub async fn serve(hand: &str) -> Served {
    serve_on(hand, &repo_path(&format!("sim/{hand}.ron"))).await
}

/// `hands/<hand>.ron` on the scenario at `scenario`, served.
pub async fn serve_on(hand: &str, scenario: &std::path::Path) -> Served {
    let hand = Hand::load(repo_path(&format!("hands/{hand}.ron"))).unwrap();
    let sim = sim_setup(&hand, scenario, None).unwrap();
    let layout = KeyboardLayout::load(&repo_path("keyboards/qwerty.ron")).unwrap();
    let out_dir = std::env::temp_dir().join(format!("tendon-console-{}-{}", hand.name, unique()));
    let config = ConsoleConfig {
        hand: hand.clone(),
        measured: sim.measured,
        options: LoopOptions { rate_hz: 100.0, ..LoopOptions::default() },
        source: sim.source,
        calibration: sim.calibration,
        layout: Some(layout),
        out_dir: out_dir.clone(),
    };
    let running = worker::spawn(sim.client, config, Some(RealTimeSim::truth)).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let console = running.console.clone();
    let server = tokio::spawn(async move {
        tendon::console::server::serve(console, listener, async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    let served = Served {
        console: running.console,
        hand,
        addr,
        out_dir,
        stop: Some(tx),
        server: Some(server),
        thread: Some(running.thread),
    };
    // Up: the first controller started and the loop running.
    served
        .wait_for(Duration::from_secs(20), "the hand armed", |c| !c.state_json()["estop"].as_bool().unwrap())
        .await;
    served
}

fn unique() -> u64 {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    u64::from(std::process::id()) * 1000 + N.fetch_add(1, std::sync::atomic::Ordering::SeqCst)
}

impl Served {
    /// The simulator's truth now.
    pub fn truth(&self) -> SimTruth {
        self.console.sim_truth().unwrap()
    }

    /// The `state` message now, as JSON.
    pub fn state_json(&self) -> Value {
        serde_json::from_str(&self.console.state().to_json()).unwrap()
    }

    /// Polls `ok` every 20 ms until it holds; panics naming `what` after `timeout`.
    pub async fn wait_for(&self, timeout: Duration, what: &str, mut ok: impl FnMut(&Served) -> bool) {
        let start = Instant::now();
        while !ok(self) {
            assert!(start.elapsed() < timeout, "{what}: not within {timeout:?}; state {}", self.state_json());
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    pub fn joint(&self, name: &str) -> usize {
        self.hand.joint_index(name).unwrap()
    }

    pub fn tendon(&self, name: &str) -> usize {
        self.hand.tendon_index(name).unwrap()
    }

    /// A WebSocket client, its `hello` read.
    pub async fn client(&self) -> (Client, Value) {
        let (ws, _) = tokio_tungstenite::connect_async(format!("ws://{}/ws", self.addr)).await.unwrap();
        let mut c = Client { ws };
        let hello = c.next_of("hello", Duration::from_secs(5)).await;
        (c, hello)
    }

    /// Ends the server and the loop's thread: the hand's last safe report.
    pub async fn shutdown(mut self) -> Option<tendon::SafeReport> {
        self.console.shutdown();
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(server) = self.server.take() {
            let _ = tokio::time::timeout(Duration::from_secs(5), server).await;
        }
        let thread = self.thread.take().unwrap();
        let report = tokio::task::spawn_blocking(move || thread.join().unwrap()).await.unwrap();
        let _ = std::fs::remove_dir_all(&self.out_dir);
        report
    }
}

pub struct Client {
    pub ws: WebSocketStream<MaybeTlsStream<TcpStream>>,
}

impl Client {
    pub async fn send(&mut self, msg: Value) {
        self.ws.send(Message::Text(msg.to_string().into())).await.unwrap();
    }

    /// The next message of any type, within `timeout`.
    pub async fn next(&mut self, timeout: Duration) -> Option<Value> {
        loop {
            match tokio::time::timeout(timeout, self.ws.next()).await {
                Ok(Some(Ok(Message::Text(t)))) => return Some(serde_json::from_str(&t).unwrap()),
                Ok(Some(Ok(_))) => continue,
                _ => return None,
            }
        }
    }

    /// The next message of type `kind` (others skipped), within `timeout`.
    pub async fn next_of(&mut self, kind: &str, timeout: Duration) -> Value {
        let until = Instant::now() + timeout;
        let mut seen = Vec::new();
        loop {
            let left = until.saturating_duration_since(Instant::now());
            let Some(m) = self.next(left).await else {
                panic!("no `{kind}` message within {timeout:?}; other types seen: {seen:?}");
            };
            if m["type"] == kind {
                return m;
            }
            if m["type"] != "state" {
                seen.push(m.to_string());
            }
        }
    }

    /// Reads for `within`: panics on an `error` (a command refused).
    pub async fn no_error(&mut self, within: Duration) {
        let until = Instant::now() + within;
        while let Some(m) = self.next(until.saturating_duration_since(Instant::now())).await {
            assert_ne!(m["type"], "error", "refused: {m}");
        }
    }

    /// Sends `msg`, which must be refused: the `error` message's text.
    pub async fn refused(&mut self, msg: Value) -> String {
        self.send(msg).await;
        let e = self.next_of("error", Duration::from_secs(2)).await;
        e["message"].as_str().unwrap_or_else(|| panic!("an error without a message: {e}")).to_owned()
    }

    /// Takes control under `name`: whether granted.
    pub async fn take_control(&mut self, name: &str) -> Value {
        self.send(json!({"type": "take_control", "name": name})).await;
        self.next_of("control", Duration::from_secs(5)).await
    }
}

/// The console of `hand` served, and a client holding control under `owner` (granted), its
/// `hello` read.
pub async fn serve_owned(hand: &str, owner: &str) -> (Served, Client, Value) {
    let served = serve(hand).await;
    let (mut c, hello) = served.client().await;
    assert_eq!(c.take_control(owner).await["granted"], true, "control for {owner}");
    (served, c, hello)
}

/// Degrees from a JSON array at `i`.
pub fn at(v: &Value, i: usize) -> f64 {
    v[i].as_f64().unwrap()
}
