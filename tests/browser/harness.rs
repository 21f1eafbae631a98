//! What the browser tests stand on: one chromedriver per test binary, a `tendon console
//! --sim` child process per test (its URL read from its output), a headless Chromium session
//! on the page, and the simulator's truth read from `/api/sim` over plain HTTP. Everything on
//! 127.0.0.1.

use std::future::Future;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::unix::process::CommandExt;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use fantoccini::actions::{InputSource, MouseActions, PointerAction, MOUSE_BUTTON_LEFT};
use fantoccini::{Client, ClientBuilder, Locator};
use futures_util::FutureExt;
use serde::Deserialize;
use serde_json::{json, Value};

pub const CHROMIUM: &str = "/usr/bin/chromium";
pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
/// The browser window (CSS px): the page's three columns side by side.
pub const WINDOW: (u32, u32) = (1400, 1000);
/// The page's drawing rate (`?fps=`): enough to watch, little enough for software WebGL.
pub const PAGE_FPS: u32 = 10;

/// A hand and its scenario.
#[derive(Debug, Clone, Copy)]
pub struct Rig {
    pub hand: &'static str,
    pub sim: &'static str,
}

/// One finger, five servos: the quickest rig.
pub const FINGER: Rig = Rig { hand: "hands/test-finger.ron", sim: "sim/test-finger.ron" };
/// The five-finger hand on a wrist: the one that types "hello" whole.
pub const WRIST_HAND: Rig = Rig { hand: "hands/robot-hand-wrist.ron", sim: "sim/robot-hand-wrist.ron" };

pub fn repo_path(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// Whether Chromium and its driver are installed; where they are not, the tests say so
/// loudly and skip, except on CI, where they must run.
pub fn browser_available(test: &str) -> bool {
    let missing: Vec<&str> =
        [CHROMIUM, CHROMEDRIVER].into_iter().filter(|p| !Path::new(p).exists()).collect();
    if missing.is_empty() {
        return true;
    }
    let message = format!(
        "no chromium: {} missing (scripts/test.sh installs the Debian packages chromium and chromium-driver)",
        missing.join(", ")
    );
    if std::env::var_os("CI").is_some() {
        panic!("{test}: {message}; on CI the browser tests must run");
    }
    println!("SKIPPED: {test}: {message}");
    eprintln!("SKIPPED: {test}: {message}");
    false
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port")
}

/// Makes the child die with the thread that started it (the tests' processes never outlive
/// the test binary, even when it is killed).
fn die_with_parent(command: &mut Command) {
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        command.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
}

/// The test binary's one chromedriver: started by the first test that needs it, from a
/// thread that lives as long as the binary (the driver dies with it).
fn chromedriver() -> u16 {
    static PORT: OnceLock<u16> = OnceLock::new();
    *PORT.get_or_init(|| {
        let port = free_port();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name("chromedriver".into())
            .spawn(move || {
                let mut command = Command::new(CHROMEDRIVER);
                command
                    .arg(format!("--port={port}"))
                    .arg("--allowed-ips=127.0.0.1")
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(Stdio::null());
                die_with_parent(&mut command);
                let started = command.spawn();
                let ok = started.is_ok();
                let _ = tx.send(started.map(|_| ()).map_err(|e| e.to_string()));
                if ok {
                    // The thread stays: the driver's parent-death signal is tied to it.
                    loop {
                        std::thread::park();
                    }
                }
            })
            .expect("the chromedriver thread");
        rx.recv().expect("chromedriver thread").unwrap_or_else(|e| panic!("starting {CHROMEDRIVER}: {e}"));
        wait_for_port(port, Duration::from_secs(20), "chromedriver");
        port
    })
}

fn wait_for_port(port: u16, timeout: Duration, what: &str) {
    let until = Instant::now() + timeout;
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < until, "{what} did not listen on 127.0.0.1:{port} within {timeout:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `tendon console --hand H --sim S` as a child process, listening on a free port.
pub struct ConsoleProcess {
    child: Child,
    pub addr: SocketAddr,
    pub url: String,
    out_dir: PathBuf,
}

impl ConsoleProcess {
    pub fn start(tag: &str, rig: Rig) -> ConsoleProcess {
        let out_dir = std::env::temp_dir().join(format!("tendon-browser-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out_dir);
        std::fs::create_dir_all(&out_dir).unwrap();
        let mut command = Command::new(env!("CARGO_BIN_EXE_tendon"));
        command
            .current_dir(repo_path(""))
            .args(["console", "--hand", rig.hand, "--sim", rig.sim, "--listen", "127.0.0.1:0", "--out"])
            .arg(&out_dir)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::from(std::fs::File::create(out_dir.join("stderr")).unwrap()));
        die_with_parent(&mut command);
        let mut child = command.spawn().expect("starting tendon console");
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        // Reads the URL line, then drains the rest (the safe report at the end).
        std::thread::spawn(move || {
            let mut lines = BufReader::new(stdout).lines();
            for line in lines.by_ref().map_while(Result::ok) {
                if let Some(url) = line.strip_prefix("console: ") {
                    let _ = tx.send(url.trim().to_owned());
                    break;
                }
            }
            for _ in lines {}
        });
        let url = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(url) => url,
            Err(_) => {
                let _ = child.kill();
                let err = std::fs::read_to_string(out_dir.join("stderr")).unwrap_or_default();
                panic!("tendon console printed no URL within 60 s; stderr:\n{err}");
            }
        };
        let hostport = url.trim_start_matches("http://").trim_end_matches('/');
        let addr: SocketAddr = hostport.parse().unwrap_or_else(|e| panic!("URL {url}: {e}"));
        assert!(addr.ip().is_loopback(), "the console listens on {addr}, not on loopback");
        ConsoleProcess { child, addr, url, out_dir }
    }

    /// `GET path` as JSON.
    pub fn get_json(&self, path: &str) -> Value {
        let body = http_get(self.addr, path).unwrap_or_else(|e| panic!("GET {path}: {e}"));
        serde_json::from_str(&body).unwrap_or_else(|e| panic!("GET {path}: {e}: {body}"))
    }

    /// The simulator's truth.
    pub fn sim(&self) -> Sim {
        serde_json::from_value(self.get_json("/api/sim")).expect("/api/sim as the contract writes it")
    }

    /// The server's latest `state`.
    pub fn state(&self) -> Value {
        self.get_json("/api/state")
    }

    /// Waits until the loop runs (the hand out of its safe state, cycles counting).
    pub fn wait_armed(&self) {
        wait_until(Duration::from_secs(60), "the hand armed and the loop running", || {
            let s = self.state();
            (s["estop"] == false && s["loop"]["cycles"].as_u64().unwrap_or(0) > 10).then_some(())
        });
    }

    /// Waits until the plant's joints hold still (moving less than 0.2 deg in 0.3 s).
    pub fn wait_settled(&self, timeout: Duration) -> Sim {
        let mut last = self.sim();
        let until = Instant::now() + timeout;
        loop {
            std::thread::sleep(Duration::from_millis(300));
            let now = self.sim();
            let moved =
                now.joints_deg.iter().zip(&last.joints_deg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            if moved < 0.2 || Instant::now() > until {
                return now;
            }
            last = now;
        }
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(self.out_dir.join("stderr")).unwrap_or_default()
    }
}

impl Drop for ConsoleProcess {
    fn drop(&mut self) {
        // SIGINT: the console goes safe and ends as it does for a user.
        unsafe {
            libc::kill(self.child.id() as i32, libc::SIGINT);
        }
        let until = Instant::now() + Duration::from_secs(5);
        while Instant::now() < until {
            if let Ok(Some(_)) = self.child.try_wait() {
                let _ = std::fs::remove_dir_all(&self.out_dir);
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The simulator's truth as `/api/sim` gives it.
#[derive(Debug, Clone, Deserialize)]
pub struct Sim {
    pub servos: Vec<ServoTruth>,
    pub joints_deg: Vec<f64>,
    pub fingertips_mm: Vec<[f64; 3]>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ServoTruth {
    pub id: u8,
    pub goal_position: i64,
    pub torque_on: bool,
    pub goal_current: i64,
}

impl Sim {
    pub fn servo(&self, id: u8) -> &ServoTruth {
        self.servos.iter().find(|s| s.id == id).unwrap_or_else(|| panic!("no servo {id} in /api/sim"))
    }

    pub fn joints_rad(&self) -> Vec<f64> {
        self.joints_deg.iter().map(|d| d.to_radians()).collect()
    }
}

/// A plain HTTP/1.1 GET on loopback (the console answers with a Content-Length).
pub fn http_get(addr: SocketAddr, path: &str) -> Result<String, String> {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5)).map_err(|e| e.to_string())?;
    s.set_read_timeout(Some(Duration::from_secs(10))).map_err(|e| e.to_string())?;
    write!(s, "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n")
        .map_err(|e| e.to_string())?;
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).map_err(|e| e.to_string())?;
    let text = String::from_utf8(raw).map_err(|e| e.to_string())?;
    let (head, body) = text.split_once("\r\n\r\n").ok_or("no HTTP header")?;
    let status = head.lines().next().unwrap_or_default();
    if !status.contains(" 200 ") {
        return Err(format!("{status}: {body}"));
    }
    if head.to_ascii_lowercase().contains("transfer-encoding: chunked") {
        return Err("chunked reply: not expected from the console".into());
    }
    Ok(body.to_owned())
}

/// Polls `f` until it gives a value, at most `timeout`.
pub fn wait_until<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let until = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < until, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(40));
    }
}

/// A headless Chromium session on the console's page.
#[derive(Clone)]
pub struct Page {
    pub client: Client,
}

impl Page {
    /// A new browser on `url`, once the page has its `hello` and a `state`.
    pub async fn open(url: &str) -> Page {
        let port = chromedriver();
        let mut caps = serde_json::Map::new();
        caps.insert("browserName".into(), json!("chrome"));
        caps.insert(
            "goog:chromeOptions".into(),
            json!({
                "binary": CHROMIUM,
                "args": [
                    "--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                    // WebGL on the CPU: the 3D view is drawn, not the 2D fallback.
                    "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                    format!("--window-size={},{}", WINDOW.0, WINDOW.1),
                    "--hide-scrollbars", "--no-first-run", "--disable-extensions",
                    "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
                ],
            }),
        );
        let client = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
            .capabilities(caps)
            .connect(&format!("http://127.0.0.1:{port}"))
            .await
            .expect("a chromium session from chromedriver");
        let sep = if url.contains('?') { '&' } else { '?' };
        client.goto(&format!("{url}{sep}fps={PAGE_FPS}")).await.expect("the console's page");
        let page = Page { client };
        page.wait_js(Duration::from_secs(30), "the page connected, with hello and a state",
            "return !!(window.consoleHello && window.consoleState) && document.getElementById('link').classList.contains('ok')")
            .await;
        // What the page sends, as it sends it (the tests check the hand against the request).
        page.js("if (!window.sentLog) { window.sentLog = []; const send = WebSocket.prototype.send; \
                 WebSocket.prototype.send = function (d) { window.sentLog.push(JSON.parse(d)); return send.call(this, d); }; } \
                 return true;")
            .await;
        page
    }

    pub async fn js(&self, script: &str) -> Value {
        self.client.execute(script, vec![]).await.unwrap_or_else(|e| panic!("script failed: {e}\n{script}"))
    }

    /// Polls a script until it returns true.
    pub async fn wait_js(&self, timeout: Duration, what: &str, script: &str) {
        let until = Instant::now() + timeout;
        loop {
            if self.js(script).await == Value::Bool(true) {
                return;
            }
            assert!(Instant::now() < until, "timed out after {timeout:?} waiting in the page for {what}");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    pub async fn find(&self, css: &str) -> fantoccini::elements::Element {
        self.client.find(Locator::Css(css)).await.unwrap_or_else(|e| panic!("no {css} on the page: {e}"))
    }

    pub async fn text(&self, css: &str) -> String {
        self.find(css).await.text().await.unwrap_or_default()
    }

    pub async fn has_class(&self, css: &str, class: &str) -> bool {
        let c = self.find(css).await.attr("class").await.ok().flatten().unwrap_or_default();
        c.split_whitespace().any(|x| x == class)
    }

    /// Waits until the page has enabled `css` (it greys every control until a `state` says
    /// the hand is armed and this page may move it; a loaded machine renders late).
    pub async fn wait_enabled(&self, css: &str) {
        let script = format!("const e = document.querySelector('{css}'); return !!e && !e.disabled;");
        self.wait_js(Duration::from_secs(30), &format!("{css} enabled"), &script).await;
    }

    pub async fn click(&self, css: &str) {
        self.wait_enabled(css).await;
        self.find(css).await.click().await.unwrap_or_else(|e| panic!("clicking {css}: {e}"));
    }

    /// Types a name and presses "Take control"; waits until the page says it has it.
    pub async fn take_control(&self, name: &str) {
        self.wait_enabled("#control-name").await;
        let field = self.find("#control-name").await;
        field.clear().await.unwrap();
        field.send_keys(name).await.unwrap();
        self.click("#take-control").await;
        self.wait_js(
            Duration::from_secs(30),
            "control granted",
            "return document.getElementById('owner').classList.contains('me')",
        )
        .await;
    }

    /// The messages of `type` the page sent.
    pub async fn sent(&self, kind: &str) -> Vec<Value> {
        let any = format!("return (window.sentLog || []).some((m) => m.type === '{kind}');");
        self.wait_js(Duration::from_secs(10), &format!("a {kind} message sent"), &any).await;
        let v = self.js(&format!("return (window.sentLog || []).filter((m) => m.type === '{kind}');")).await;
        v.as_array().cloned().unwrap_or_default()
    }

    /// Presses the mouse at `from` (viewport px), moves in steps to `to`, releases.
    pub async fn drag(&self, from: (f64, f64), to: (f64, f64)) {
        let steps = 8;
        let mut mouse = MouseActions::new("mouse".into())
            .then(PointerAction::MoveTo { duration: None, x: from.0.round(), y: from.1.round() })
            .then(PointerAction::Down { button: MOUSE_BUTTON_LEFT });
        for i in 1..=steps {
            let f = i as f64 / steps as f64;
            mouse = mouse.then(PointerAction::MoveTo {
                duration: Some(Duration::from_millis(30)),
                x: (from.0 + (to.0 - from.0) * f).round(),
                y: (from.1 + (to.1 - from.1) * f).round(),
            });
        }
        mouse = mouse.then(PointerAction::Up { button: MOUSE_BUTTON_LEFT });
        self.client.perform_actions(mouse).await.expect("pointer actions");
        let _ = self.client.release_actions().await;
    }

    /// Drags a range input's thumb to `value` (what the browser makes of the pixel is read
    /// back from what the page sent).
    pub async fn drag_slider(&self, css: &str, value: f64) {
        self.wait_enabled(css).await;
        let r = self
            .js(&format!(
                "const e = document.querySelector('{css}'); const r = e.getBoundingClientRect(); \
                 return [r.left, r.top, r.width, r.height, +e.min, +e.max, +e.value];"
            ))
            .await;
        let v: Vec<f64> = r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let (left, top, width, height, min, max, now) = (v[0], v[1], v[2], v[3], v[4], v[5], v[6]);
        // Chromium's thumb is about 16 px wide; its centre runs over the rest of the track.
        let thumb = 16.0;
        let x_of =
            |val: f64| left + thumb / 2.0 + (val.clamp(min, max) - min) / (max - min) * (width - thumb);
        let y = top + height / 2.0;
        // The pointer actions can return before the page has handled them: done when the
        // slider's `change` (the release) has run, after the page's own handler.
        self.js(&format!(
            "const e = document.querySelector('{css}'); window.sliderReleased = false; \
             e.addEventListener('change', () => setTimeout(() => {{ window.sliderReleased = true; }}), {{ once: true }}); \
             return true;"
        ))
        .await;
        self.drag((x_of(now), y), (x_of(value), y)).await;
        self.wait_js(
            Duration::from_secs(10),
            &format!("{css} released"),
            "return window.sliderReleased === true;",
        )
        .await;
    }

    /// A PNG of the window, into `docs/img/<name>` when `TENDON_SCREENSHOTS` is set.
    pub async fn screenshot(&self, name: &str) {
        if std::env::var_os("TENDON_SCREENSHOTS").is_none() {
            return;
        }
        // A renderer busy drawing on the CPU may miss chromedriver's 10 s: tried again, and
        // a screenshot not taken is said, not failed on.
        let mut png = None;
        for _ in 0..3 {
            match self.client.screenshot().await {
                Ok(p) => {
                    png = Some(p);
                    break;
                }
                Err(e) => eprintln!("screenshot {name}: {e}"),
            }
        }
        let Some(png) = png else {
            println!("screenshot {name} NOT taken: the renderer did not answer");
            return;
        };
        let path = repo_path(&format!("docs/img/{name}"));
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, png).unwrap();
        println!("screenshot: {}", path.display());
    }

    pub async fn close(self) {
        let _ = self.client.close().await;
    }
}

/// One test: a console on `rig`, a page on it, `body`; the browser closed and the console
/// stopped whatever the body did (a failed assertion included).
pub async fn with_console<F, Fut>(test: &str, rig: Rig, body: F)
where
    F: FnOnce(Arc<ConsoleProcess>, Page) -> Fut,
    Fut: Future<Output = ()>,
{
    if !browser_available(test) {
        return;
    }
    // One browser at a time: software WebGL and a real-time simulator each want a core, and
    // tests side by side starve each other into timeouts (tokio's lock: no poisoning, so a
    // failed test does not fail the next).
    static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    let _turn = ONE_AT_A_TIME.lock().await;
    // The body runs on the test's own thread (block_on), the session's tasks on the
    // runtime's workers: the body may block on the console's HTTP and sleep.
    let console = Arc::new(ConsoleProcess::start(test, rig));
    console.wait_armed();
    let page = Page::open(&console.url).await;
    let kept = page.client.clone();
    let result = AssertUnwindSafe(body(console.clone(), page)).catch_unwind().await;
    let _ = kept.close().await;
    if let Err(panic) = result {
        eprintln!("console stderr:\n{}", console.stderr());
        std::panic::resume_unwind(panic);
    }
}
