//! What the server serves: the page and its assets compiled in, the 2D drawing, the state
//! and the simulator's truth as JSON, `hello` and a stream of `state` at 30 a second or more.

use std::time::{Duration, Instant};

use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use crate::harness::serve;

/// `GET path` over plain HTTP/1.0: (status, content type, body).
pub async fn get(addr: std::net::SocketAddr, path: &str) -> (u16, String, Vec<u8>) {
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    s.write_all(format!("GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").as_bytes()).await.unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).await.unwrap();
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("a header");
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let status = head.split(' ').nth(1).unwrap().parse().unwrap();
    let content_type = head
        .lines()
        .find_map(|l| l.to_ascii_lowercase().strip_prefix("content-type: ").map(str::to_owned))
        .unwrap_or_default();
    (status, content_type, raw[split + 4..].to_vec())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_its_assets_the_drawing_and_the_json_views_are_served_on_loopback() {
    let served = serve("test-finger").await;
    assert!(served.addr.ip().is_loopback(), "{}", served.addr);
    let (status, ct, body) = get(served.addr, "/").await;
    assert_eq!((status, ct.as_str()), (200, "text/html; charset=utf-8"));
    let page = String::from_utf8(body).unwrap();
    assert!(page.contains("assets/app.js") && page.contains("E-STOP"), "the real page: {page}");
    // Every asset the page names is there, with its type.
    for (path, kind) in [
        ("/assets/app.js", "text/javascript"),
        ("/assets/style.css", "text/css"),
        ("/assets/vendor/three/three.module.js", "text/javascript"),
        ("/assets/vendor/uplot/uPlot.min.css", "text/css"),
    ] {
        let (status, ct, body) = get(served.addr, path).await;
        assert_eq!(status, 200, "{path}");
        assert!(ct.starts_with(kind) && !body.is_empty(), "{path}: {ct}");
    }
    assert_eq!(get(served.addr, "/assets/nothing.js").await.0, 404);
    let (status, ct, svg) = get(served.addr, "/render.svg").await;
    assert_eq!((status, ct.as_str()), (200, "image/svg+xml"));
    let svg = String::from_utf8(svg).unwrap();
    assert!(svg.starts_with("<?xml") && svg.contains("test-finger"), "{}", &svg[..200.min(svg.len())]);
    let (status, _, body) = get(served.addr, "/api/state").await;
    let state: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!((status, state["type"].as_str()), (200, Some("state")));
    assert_eq!(state["commanded_deg"].as_array().unwrap().len(), served.hand.joint_count());
    let (status, _, body) = get(served.addr, "/api/sim").await;
    let sim: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(status, 200);
    let ids: Vec<u64> = sim["servos"].as_array().unwrap().iter().map(|s| s["id"].as_u64().unwrap()).collect();
    let mut want: Vec<u64> = served.hand.tendons.iter().map(|t| u64::from(t.spool.servo_id)).collect();
    want.sort_unstable();
    assert_eq!(ids, want);
    assert!(sim["servos"].as_array().unwrap().iter().all(|s| s["torque_on"] == true), "armed: {sim}");
    served.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hello_describes_the_hand_and_states_arrive_at_30_a_second_or_more() {
    let served = serve("test-finger").await;
    let (mut c, hello) = served.client().await;
    let hand = &hello["hand"];
    assert_eq!(hand["name"], "test-finger");
    assert_eq!(hand["joints"].as_array().unwrap().len(), 4);
    assert_eq!(hand["joints"][2]["name"], "index.pip");
    assert_eq!(hand["joints"][2]["max_deg"].as_f64().unwrap().round(), 100.0);
    assert_eq!(hand["tendons"][0]["name"], "fdp");
    assert_eq!(hand["chains"][0]["abduction_limit"]["k"], 0.6);
    assert!(hand["poses"].as_array().unwrap().iter().any(|p| p == "fist"));
    assert_eq!(hello["calibration"].as_array().unwrap().len(), 5);
    assert_eq!(hello["calibration"][0]["measured_over"], "plant truth");
    assert!(hello["source"].as_str().unwrap().starts_with("sim "));
    assert_eq!(hello["rate_hz"], 100.0);
    assert!(hello["keyboard"]["keys"].as_array().unwrap().len() > 26);
    let start = Instant::now();
    let mut states = 0;
    let mut last = None;
    while start.elapsed() < Duration::from_secs(2) {
        let m = c.next(Duration::from_secs(1)).await.unwrap();
        if m["type"] == "state" {
            states += 1;
            last = Some(m);
        }
    }
    let rate = f64::from(states) / start.elapsed().as_secs_f64();
    assert!(rate >= 30.0, "{rate:.1} states/s");
    let last = last.unwrap();
    let l = &last["loop"];
    // At most the 100 Hz asked for (a loaded host runs it slower: the benchmark measures it).
    assert!(l["rate_hz"].as_f64().unwrap() > 10.0 && l["rate_hz"].as_f64().unwrap() < 105.0, "loop {l}");
    assert!(l["cycles"].as_u64().unwrap() > 50, "loop {l}");
    assert!(l["p99_ms"].as_f64().unwrap() >= l["p50_ms"].as_f64().unwrap());
    assert_eq!(last["estop"], false);
    assert!(last["estimate"]["chains"][0].as_array().unwrap().len() >= 5, "base, joints, tip");
    assert_eq!(last["slack"].as_array().unwrap().len(), 5);
    assert!(last["tension_n"][0].as_f64().unwrap() > 0.0, "pretensioned: {}", last["tension_n"]);
    served.shutdown().await;
}
