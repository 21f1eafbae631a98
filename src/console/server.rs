//! The console's HTTP and WebSocket server (axum on tokio): the page and its assets
//! compiled in, `/ws` carrying the messages of [`super::protocol`] to and from
//! [`Console::handle`], `/render.svg`, `/api/state`, `/api/sim`. One task builds the `state`
//! message at [`STATE_HZ`] for every client (a `watch` channel: a slow client skips states,
//! it never holds the others or the loop back); when an E-STOP waits past
//! [`super::worker::STALL_AFTER`] for the loop's read-back, it says so and puts the hand
//! safe from the server's side ([`Console::safe_from_server`]).

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path as UrlPath, State as AxumState};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use tokio::sync::{broadcast, watch};

use super::protocol::ServerMessage;
use super::session::Console;
use super::worker::STALL_AFTER;
use super::ConsoleError;

/// `state` messages a second, to every client.
pub const STATE_HZ: f64 = 50.0;

/// The page's files, compiled in from `web/` (see `build.rs`): (path under `web/`, bytes).
pub const ASSETS: &[(&str, &[u8])] = include!(concat!(env!("OUT_DIR"), "/web_assets.rs"));

#[derive(Clone)]
struct App {
    console: Arc<Console>,
    state: watch::Receiver<Arc<str>>,
}

/// Serves `console` on `listener` until `shutdown` completes.
pub async fn serve(
    console: Arc<Console>,
    listener: tokio::net::TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ConsoleError> {
    let (tx, rx) = watch::channel::<Arc<str>>(Arc::from(console.state().to_json()));
    tokio::spawn(publish_state(console.clone(), tx));
    let app = Router::new()
        .route("/", get(index))
        .route("/assets/{*file}", get(asset))
        .route("/ws", get(ws))
        .route("/render.svg", get(render_svg))
        .route("/api/state", get(api_state))
        .route("/api/sim", get(api_sim))
        .with_state(App { console, state: rx });
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await
        .map_err(|e| ConsoleError::Server(e.to_string()))
}

/// The state for every client, and the stalled loop said once per E-STOP.
async fn publish_state(console: Arc<Console>, tx: watch::Sender<Arc<str>>) {
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / STATE_HZ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut stall_said = false;
    loop {
        tick.tick().await;
        let state = console.state().to_json();
        if tx.send(Arc::from(state)).is_err() && tx.is_closed() {
            // No receiver left at all: the server is gone.
            return;
        }
        match console.estop_pending_for() {
            Some(waited) if waited >= STALL_AFTER && !stall_said => {
                stall_said = true;
                console.broadcast(&ServerMessage::error(format!(
                    "the control loop has not answered the E-STOP for {} ms: the server puts the hand in its safe state",
                    waited.as_millis()
                )));
                let console = console.clone();
                // Bus I/O: off the reactor.
                tokio::task::spawn_blocking(move || console.safe_from_server());
            }
            None => stall_said = false,
            _ => {}
        }
    }
}

fn content_type(path: &str) -> &'static str {
    match path.rsplit('.').next() {
        Some("html") => "text/html; charset=utf-8",
        Some("js" | "mjs") => "text/javascript; charset=utf-8",
        Some("css") => "text/css; charset=utf-8",
        Some("svg") => "image/svg+xml",
        Some("png") => "image/png",
        Some("json") => "application/json",
        Some("txt" | "md") => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

fn asset_response(path: &str) -> Response {
    match ASSETS.iter().find(|(p, _)| *p == path) {
        Some((p, bytes)) => ([(header::CONTENT_TYPE, content_type(p))], *bytes).into_response(),
        None => (StatusCode::NOT_FOUND, format!("no asset {path}")).into_response(),
    }
}

async fn index() -> Response {
    asset_response("index.html")
}

async fn asset(UrlPath(file): UrlPath<String>) -> Response {
    asset_response(&file)
}

async fn api_state(AxumState(app): AxumState<App>) -> Response {
    let json = app.state.borrow().to_string();
    ([(header::CONTENT_TYPE, "application/json")], json).into_response()
}

async fn api_sim(AxumState(app): AxumState<App>) -> Response {
    match app.console.sim_truth() {
        Some(truth) => match serde_json::to_string(&truth) {
            Ok(json) => ([(header::CONTENT_TYPE, "application/json")], json).into_response(),
            Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response(),
        },
        None => (StatusCode::NOT_FOUND, "no simulator: the console drives a real bus").into_response(),
    }
}

async fn render_svg(AxumState(app): AxumState<App>) -> Response {
    match app.console.render_svg() {
        Ok(svg) => ([(header::CONTENT_TYPE, "image/svg+xml")], svg).into_response(),
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response(),
    }
}

async fn ws(upgrade: WebSocketUpgrade, AxumState(app): AxumState<App>) -> Response {
    upgrade.on_upgrade(move |socket| client(socket, app))
}

/// One client: `hello`, then the states, the events, and the answers to its requests.
async fn client(mut socket: WebSocket, app: App) {
    let App { console, mut state } = app;
    let (id, hello) = console.connect();
    let mut events = console.subscribe();
    if socket.send(Message::Text(hello.to_json().into())).await.is_ok() {
        let first = state.borrow_and_update().to_string();
        let _ = socket.send(Message::Text(first.into())).await;
        loop {
            tokio::select! {
                changed = state.changed() => {
                    if changed.is_err() { break; }
                    let text = state.borrow_and_update().to_string();
                    if socket.send(Message::Text(text.into())).await.is_err() { break; }
                }
                event = events.recv() => match event {
                    Ok(text) => if socket.send(Message::Text(text.to_string().into())).await.is_err() { break; },
                    Err(broadcast::error::RecvError::Lagged(_)) => {}
                    Err(broadcast::error::RecvError::Closed) => break,
                },
                incoming = socket.recv() => match incoming {
                    Some(Ok(Message::Text(text))) => {
                        let console = console.clone();
                        let text = text.to_string();
                        // The solvers (IK, typing's plan) take milliseconds: off the reactor.
                        let replies = tokio::task::spawn_blocking(move || console.handle_text(id, &text))
                            .await
                            .unwrap_or_else(|e| vec![ServerMessage::error(format!("request failed: {e}"))]);
                        let mut failed = false;
                        for r in replies {
                            if socket.send(Message::Text(r.to_json().into())).await.is_err() { failed = true; break; }
                        }
                        if failed { break; }
                    }
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                    Some(Ok(_)) => {}
                },
            }
        }
    }
    console.disconnect(id);
}
