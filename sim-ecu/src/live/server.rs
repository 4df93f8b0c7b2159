//! The page's HTTP and WebSocket server ([`LiveServer`]), on axum, in a
//! thread of its own with a single-threaded tokio runtime: the physics and
//! the control loop never wait on it (they only write to the [`LiveHub`]).
//!
//! - `GET /` (and `/index.html`) the page;
//! - `GET /setup`, `GET /state` the setup and state messages as JSON;
//! - `WS /person` the person protocol ([`super::protocol`]); a plain
//!   `GET /person` gets `426`, a client past [`MAX_CLIENTS`](super::MAX_CLIENTS) gets `503`;
//! - any other path `404`, any other method `405`.
//!
//! Every answer says `Cache-Control: no-store`.

use super::hub::LiveHub;
use super::protocol::{MAX_MESSAGE_BYTES, STREAM_HZ, error_message, parse_person_message};
use axum::Router;
use axum::extract::State;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use std::future::IntoFuture;
use std::io;
use std::net::SocketAddr;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// The page, built in (no CDN, nothing fetched at run time).
pub const PAGE_HTML: &str = include_str!("../../assets/person.html");
/// How long a message to a client may take to go out before the client is
/// dropped (a client that does not read).
const SEND_TIMEOUT: Duration = Duration::from_secs(2);
/// The most a client's unsent messages may take \[bytes\].
const MAX_WRITE_BUFFER_BYTES: usize = 1 << 20;
/// How often the server looks for [`LiveHub::stop`].
const STOP_POLL: Duration = Duration::from_millis(20);
/// How long a stopping server waits for its sessions to say goodbye.
const CLOSE_GRACE: Duration = Duration::from_millis(500);

/// Errors of the live server: each names the address.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address cannot be bound.
    #[error(
        "--http {addr}: cannot listen: {source} (is another program on that port? pick another with --http 127.0.0.1:PORT)"
    )]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// What the OS said.
        source: io::Error,
    },
    /// The server thread (or its runtime) could not be started.
    #[error("--http {addr}: cannot start the server thread: {source}")]
    Thread {
        /// The address.
        addr: SocketAddr,
        /// What the OS said.
        source: io::Error,
    },
}

/// The running server: stops (and joins its thread) on [`LiveServer::stop`] or drop.
pub struct LiveServer {
    addr: SocketAddr,
    hub: Arc<LiveHub>,
    thread: Option<JoinHandle<()>>,
}

impl LiveServer {
    /// Binds `addr` and serves `hub` on a thread of its own.
    pub fn start(addr: SocketAddr, hub: Arc<LiveHub>) -> Result<LiveServer, LiveError> {
        let bind = |source| LiveError::Bind { addr, source };
        let thread_err = |source| LiveError::Thread { addr, source };
        let listener = std::net::TcpListener::bind(addr).map_err(bind)?;
        let bound = listener.local_addr().unwrap_or(addr);
        listener.set_nonblocking(true).map_err(bind)?;
        if !bound.ip().is_loopback() {
            tracing::warn!(
                "--http {bound}: the page is reachable from other machines, and whoever opens it can move the arm"
            );
        }
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(thread_err)?;
        let listener = {
            let _in_runtime = runtime.enter();
            tokio::net::TcpListener::from_std(listener).map_err(bind)?
        };
        let h = hub.clone();
        let thread = std::thread::Builder::new()
            .name("srx-live-http".into())
            .spawn(move || runtime.block_on(serve(listener, h)))
            .map_err(thread_err)?;
        Ok(LiveServer {
            addr: bound,
            hub,
            thread: Some(thread),
        })
    }

    /// The address it listens on (with the port the OS chose for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops serving and waits for the server thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.hub.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

async fn stopped(hub: &LiveHub) {
    while !hub.stopped() {
        tokio::time::sleep(STOP_POLL).await;
    }
}

/// Serves until the hub is stopped; then the sessions close their sockets
/// (within one state period) and whatever is left is dropped with the runtime.
async fn serve(listener: tokio::net::TcpListener, hub: Arc<LiveHub>) {
    tokio::select! {
        served = axum::serve(listener, router(hub.clone())).into_future() => {
            if let Err(e) = served {
                tracing::warn!("live: the server stopped: {e}");
            }
        }
        () = stopped(&hub) => {}
    }
    let deadline = tokio::time::Instant::now() + CLOSE_GRACE;
    while hub.clients() > 0 && tokio::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

fn router(hub: Arc<LiveHub>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/index.html", get(page))
        .route("/setup", get(setup))
        .route("/state", get(state))
        .route("/person", get(person))
        .fallback(not_found)
        .method_not_allowed_fallback(only_get)
        .with_state(hub)
}

fn reply(status: StatusCode, content_type: &'static str, body: impl Into<axum::body::Body>) -> Response {
    (
        status,
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
            (header::CACHE_CONTROL, HeaderValue::from_static("no-store")),
        ],
        body.into(),
    )
        .into_response()
}

fn text(status: StatusCode, body: &'static str) -> Response {
    reply(status, "text/plain", body)
}

async fn page() -> Response {
    reply(StatusCode::OK, "text/html; charset=utf-8", PAGE_HTML)
}

async fn setup(State(hub): State<Arc<LiveHub>>) -> Response {
    reply(StatusCode::OK, "application/json", hub.setup_json().to_owned())
}

async fn state(State(hub): State<Arc<LiveHub>>) -> Response {
    reply(StatusCode::OK, "application/json", hub.state_json(0))
}

async fn not_found(method: Method) -> Response {
    if method == Method::GET {
        text(StatusCode::NOT_FOUND, "not found: try / , /state or /setup\n")
    } else {
        only_get().await
    }
}

async fn only_get() -> Response {
    text(StatusCode::METHOD_NOT_ALLOWED, "only GET\n")
}

async fn person(
    State(hub): State<Arc<LiveHub>>,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let Ok(upgrade) = upgrade else {
        return text(
            StatusCode::UPGRADE_REQUIRED,
            "/person is a WebSocket: connect with a WebSocket client\n",
        );
    };
    let Some(seat) = Seat::take(hub) else {
        return text(StatusCode::SERVICE_UNAVAILABLE, "too many clients\n");
    };
    upgrade
        .max_message_size(MAX_MESSAGE_BYTES)
        .max_frame_size(MAX_MESSAGE_BYTES)
        .max_write_buffer_size(MAX_WRITE_BUFFER_BYTES)
        .on_upgrade(move |socket| session(socket, seat))
}

/// A connected client: its number, given back (and what it held let go of)
/// however its session ends, even when the runtime drops it.
struct Seat {
    hub: Arc<LiveHub>,
    client: u64,
}

impl Seat {
    fn take(hub: Arc<LiveHub>) -> Option<Seat> {
        let client = hub.join()?;
        Some(Seat { hub, client })
    }
}

impl Drop for Seat {
    fn drop(&mut self) {
        self.hub.leave(self.client);
    }
}

/// Why a session ended early.
#[derive(Debug, thiserror::Error)]
enum SessionEnd {
    #[error("{0}")]
    Socket(#[from] axum::Error),
    #[error("the client took over {SEND_TIMEOUT:?} to take a message")]
    SendTimeout,
}

async fn send(socket: &mut WebSocket, text: String) -> Result<(), SessionEnd> {
    match tokio::time::timeout(SEND_TIMEOUT, socket.send(Message::text(text))).await {
        Ok(sent) => Ok(sent?),
        Err(_) => Err(SessionEnd::SendTimeout),
    }
}

async fn session(mut socket: WebSocket, seat: Seat) {
    if let Err(e) = talk(&mut socket, &seat).await {
        tracing::debug!("live: client {} ended: {e}", seat.client);
    }
    let _ = tokio::time::timeout(SEND_TIMEOUT, socket.send(Message::Close(None))).await;
}

/// A message over [`MAX_MESSAGE_BYTES`]: tungstenite's capacity error.
fn too_large(e: &axum::Error) -> bool {
    std::error::Error::source(e)
        .and_then(|s| s.downcast_ref::<tungstenite::Error>())
        .is_some_and(|t| matches!(t, tungstenite::Error::Capacity(_)))
}

/// The setup, then the state at [`STREAM_HZ`] while the client's messages
/// move the hand, until the client goes or the hub stops.
async fn talk(socket: &mut WebSocket, seat: &Seat) -> Result<(), SessionEnd> {
    let (hub, client) = (&seat.hub, seat.client);
    send(socket, hub.setup_json().to_owned()).await?;
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / STREAM_HZ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    while !hub.stopped() {
        tokio::select! {
            _ = tick.tick() => send(socket, hub.state_json(client)).await?,
            received = socket.recv() => match received {
                None | Some(Ok(Message::Close(_))) => return Ok(()),
                Some(Ok(Message::Text(t))) => match parse_person_message(t.as_str()) {
                    Ok(m) => hub.apply(client, m),
                    Err(e) => send(socket, error_message(&e.to_string())).await?,
                },
                Some(Ok(Message::Binary(_))) => {
                    send(socket, error_message("send JSON text messages, not binary")).await?;
                }
                Some(Ok(Message::Ping(_) | Message::Pong(_))) => {}
                Some(Err(e)) if too_large(&e) => {
                    let _ = send(socket, error_message(&format!("message too large: {e}"))).await;
                    return Ok(());
                }
                Some(Err(e)) => return Err(e.into()),
            },
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SimConfig;
    use crate::hand::HandCommand;
    use crate::live::{LiveSetup, MAX_CLIENTS};
    use std::io::{Read, Write};
    use std::net::TcpStream;
    use std::path::Path;
    use std::time::Instant;
    use tungstenite::stream::MaybeTlsStream;

    type Client = tungstenite::WebSocket<MaybeTlsStream<TcpStream>>;

    fn start() -> (Arc<LiveHub>, LiveServer) {
        let text = "[experiment]\nname = \"served\"\nduration_s = 1.0\n";
        let cfg = SimConfig::parse(text, Path::new("served.toml")).expect("config");
        let hub = LiveHub::new(LiveSetup::from_config(&cfg));
        let server = LiveServer::start("127.0.0.1:0".parse().expect("addr"), hub.clone()).expect("starts");
        (hub, server)
    }

    fn request(addr: SocketAddr, method: &str, path: &str) -> String {
        let mut s = TcpStream::connect(addr).expect("connect");
        write!(
            s,
            "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
        )
        .expect("write");
        let mut out = String::new();
        s.read_to_string(&mut out).expect("read");
        out
    }

    fn connect(addr: SocketAddr) -> Result<Client, tungstenite::Error> {
        let (ws, _) = tungstenite::connect(format!("ws://{addr}/person"))?;
        if let MaybeTlsStream::Plain(s) = ws.get_ref() {
            s.set_read_timeout(Some(Duration::from_secs(2))).expect("timeout");
        }
        Ok(ws)
    }

    fn next(ws: &mut Client, kind: &str) -> Option<serde_json::Value> {
        loop {
            match ws.read() {
                Ok(tungstenite::Message::Text(t)) => {
                    let v: serde_json::Value = serde_json::from_str(t.as_str()).expect("JSON");
                    if v["type"] == kind {
                        return Some(v);
                    }
                }
                Ok(_) => {}
                Err(_) => return None,
            }
        }
    }

    #[test]
    fn the_page_and_its_json_are_served_and_everything_else_is_refused_in_words() {
        let (_hub, server) = start();
        let addr = server.addr();
        let page = request(addr, "GET", "/");
        assert!(page.starts_with("HTTP/1.1 200"), "{page:.200}");
        let lower = page.to_ascii_lowercase();
        assert!(lower.contains("content-type: text/html") && lower.contains("cache-control: no-store"));
        assert!(page.contains(PAGE_HTML), "the page is the built-in one");
        for (path, kind) in [("/setup", "setup"), ("/state", "state"), ("/state?x=1", "state")] {
            let r = request(addr, "GET", path);
            assert!(r.starts_with("HTTP/1.1 200"), "{path}: {r}");
            let body = r.split("\r\n\r\n").nth(1).unwrap_or_default();
            let v: serde_json::Value = serde_json::from_str(body).unwrap_or_else(|e| panic!("{path}: {e}: {body}"));
            assert_eq!(v["type"], kind, "{path}");
        }
        for (method, path, status, words) in [
            ("GET", "/nowhere", "404", "try /"),
            ("POST", "/state", "405", "only GET"),
            ("DELETE", "/nowhere", "405", "only GET"),
            ("GET", "/person", "426", "WebSocket"),
        ] {
            let r = request(addr, method, path);
            assert!(r.starts_with(&format!("HTTP/1.1 {status}")), "{method} {path}: {r}");
            assert!(r.contains(words), "{method} {path}: {r}");
        }
    }

    #[test]
    fn a_client_gets_the_setup_then_the_state_and_its_messages_move_the_hand() {
        let (hub, server) = start();
        let mut ws = connect(server.addr()).expect("connects");
        let setup = next(&mut ws, "setup").expect("the setup first");
        assert_eq!(setup["experiment"], "served");
        assert!(next(&mut ws, "state").is_some());
        ws.send(tungstenite::Message::text(r#"{"force_n": [1.5, -2.0]}"#))
            .expect("send");
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let st = next(&mut ws, "state").expect("states keep coming");
            if st["holder"] == "you" {
                break;
            }
            assert!(Instant::now() < deadline, "the push never arrived: {st}");
        }
        assert_eq!(hub.hand().read().command, HandCommand::Force([1.5, -2.0]));
        for bad in ["not json", r#"{"grab": true}"#] {
            ws.send(tungstenite::Message::text(bad)).expect("send");
            let e = next(&mut ws, "error").expect("an error answer");
            assert!(e["message"].as_str().is_some_and(|m| !m.is_empty()), "{bad}: {e}");
        }
        ws.send(tungstenite::Message::binary(vec![1u8, 2, 3])).expect("send");
        let e = next(&mut ws, "error").expect("an error answer");
        assert!(e["message"].as_str().is_some_and(|m| m.contains("binary")), "{e}");
        assert_eq!(
            hub.hand().read().command,
            HandCommand::Force([1.5, -2.0]),
            "bad messages change nothing"
        );
        // A message over the limit ends its sender's session, which lets go.
        let _ = ws.send(tungstenite::Message::text("x".repeat(2 * MAX_MESSAGE_BYTES)));
        let deadline = Instant::now() + Duration::from_secs(5);
        while next(&mut ws, "state").is_some() {
            assert!(Instant::now() < deadline, "the session did not end");
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while hub.clients() > 0 || hub.hand().read().command != HandCommand::Released {
            assert!(Instant::now() < deadline, "the gone client still holds the arm");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    #[test]
    fn past_max_clients_a_client_gets_503_and_stop_ends_every_session_at_once() {
        let (hub, server) = start();
        let addr = server.addr();
        let mut clients: Vec<Client> = (0..MAX_CLIENTS).map(|_| connect(addr).expect("connects")).collect();
        match connect(addr) {
            Err(tungstenite::Error::Http(r)) => assert_eq!(r.status().as_u16(), 503),
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("client {} was let in", MAX_CLIENTS + 1),
        }
        // A half-sent request does not hold the server up either.
        let mut slow = TcpStream::connect(addr).expect("connect");
        slow.write_all(b"GET / HTTP/1.1\r\n").expect("write");
        let started = Instant::now();
        server.stop();
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "stop took {:?}",
            started.elapsed()
        );
        assert_eq!(hub.clients(), 0);
        for ws in &mut clients {
            assert!(next(ws, "never").is_none(), "a session outlived the server");
        }
    }
}
