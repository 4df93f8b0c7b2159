//! The page's HTTP and WebSocket server ([`LiveServer`]), on axum, in a
//! thread of its own with a single-threaded tokio runtime: the physics and
//! the control loop never wait on it (they only write to the [`LiveHub`]).
//!
//! - `GET /` (and `/index.html`) the page;
//! - `GET /setup`, `GET /state` the setup and state messages as JSON;
//! - `WS /person` the person protocol ([`super::protocol`]); a plain
//!   `GET /person` gets `426`, an upgrade with a missing or malformed
//!   `Sec-WebSocket-Key` (or a version other than 13) `400`, a client past
//!   [`MAX_CLIENTS`](super::MAX_CLIENTS) live ones `503`;
//! - any other path `404`, any other method `405`.
//!
//! Every session pings its client every [`PING_EVERY`] (browsers answer by
//! themselves); one that answers nothing for [`SILENT_DROP`] is closed, and
//! one that never answered gives its seat up to a new client first
//! ([`LiveHub`]'s seats), so half-open sockets never lock the person out.
//! Once the run is over, each session sends the `end` message (again when
//! the summary follows).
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
/// How often a session pings its client.
pub const PING_EVERY: Duration = Duration::from_secs(1);
/// A client that answers nothing (no message, no pong) for this long is closed.
pub const SILENT_DROP: Duration = Duration::from_secs(5);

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

/// Whether `key` is a Sec-WebSocket-Key as RFC 6455 4.1 has it: 16 bytes
/// in base64 (22 characters, the last of which carries 2 bits, then `==`).
fn valid_websocket_key(key: &[u8]) -> bool {
    const B64: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    key.len() == 24 && key.ends_with(b"==") && key[..22].iter().all(|c| B64.contains(c)) && b"AQgw".contains(&key[21])
}

async fn person(
    State(hub): State<Arc<LiveHub>>,
    headers: axum::http::HeaderMap,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let upgrade = match upgrade {
        Ok(u) => u,
        Err(
            WebSocketUpgradeRejection::WebSocketKeyHeaderMissing(_)
            | WebSocketUpgradeRejection::InvalidWebSocketVersionHeader(_),
        ) => {
            return text(
                StatusCode::BAD_REQUEST,
                "/person: a WebSocket upgrade needs Sec-WebSocket-Key and Sec-WebSocket-Version: 13\n",
            );
        }
        Err(_) => {
            return text(
                StatusCode::UPGRADE_REQUIRED,
                "/person is a WebSocket: connect with a WebSocket client\n",
            );
        }
    };
    let key_ok = headers
        .get(header::SEC_WEBSOCKET_KEY)
        .is_some_and(|k| valid_websocket_key(k.as_bytes()));
    if !key_ok {
        return text(
            StatusCode::BAD_REQUEST,
            "/person: Sec-WebSocket-Key must be 16 bytes in base64 (RFC 6455)\n",
        );
    }
    let Some(seat) = Seat::take(hub) else {
        return text(
            StatusCode::SERVICE_UNAVAILABLE,
            "too many clients: every seat is taken by a live page\n",
        );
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
    evicted: Arc<std::sync::atomic::AtomicBool>,
}

impl Seat {
    fn take(hub: Arc<LiveHub>) -> Option<Seat> {
        let j = hub.join()?;
        Some(Seat {
            hub,
            client: j.client,
            evicted: j.evicted,
        })
    }

    fn evicted(&self) -> bool {
        self.evicted.load(std::sync::atomic::Ordering::Acquire)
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
    #[error("the client answered nothing for {SILENT_DROP:?}")]
    Silent,
    #[error("the client gave its seat up to a new one (it never answered, or was silent)")]
    Evicted,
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
/// move the hand, and the `end` message once the run is over, until the
/// client goes (or falls silent, or gives its seat up) or the hub stops.
async fn talk(socket: &mut WebSocket, seat: &Seat) -> Result<(), SessionEnd> {
    let (hub, client) = (&seat.hub, seat.client);
    send(socket, hub.setup_json().to_owned()).await?;
    let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / STREAM_HZ));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut ping = tokio::time::interval(PING_EVERY);
    ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut heard = tokio::time::Instant::now();
    let mut end_sent = 0;
    while !hub.stopped() {
        tokio::select! {
            _ = tick.tick() => {
                if seat.evicted() {
                    return Err(SessionEnd::Evicted);
                }
                if heard.elapsed() >= SILENT_DROP {
                    return Err(SessionEnd::Silent);
                }
                send(socket, hub.state_json(client)).await?;
                let (version, end) = hub.end_json();
                if version != end_sent {
                    if let Some(end) = end {
                        send(socket, end).await?;
                    }
                    end_sent = version;
                }
            }
            _ = ping.tick() => {
                let sent = socket.send(Message::Ping(Vec::new().into()));
                match tokio::time::timeout(SEND_TIMEOUT, sent).await {
                    Ok(r) => r?,
                    Err(_) => return Err(SessionEnd::SendTimeout),
                }
            }
            received = socket.recv() => {
                if matches!(received, Some(Ok(_))) {
                    heard = tokio::time::Instant::now();
                    hub.heard(client);
                }
                match received {
                None | Some(Ok(Message::Close(_))) => return Ok(()),
                Some(Ok(Message::Text(t))) => match parse_person_message(t.as_str()) {
                    Ok(m) => {
                        if let Err(why) = hub.apply(client, m) {
                            send(socket, error_message(why)).await?;
                        }
                    }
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
                }
            }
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

    const UPGRADE: &str =
        "GET /person HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n";

    /// The status line of the answer to a WebSocket upgrade with `key` (or none).
    fn upgrade_status(addr: SocketAddr, key: Option<&str>) -> String {
        let mut s = TcpStream::connect(addr).expect("connect");
        s.set_read_timeout(Some(Duration::from_secs(3))).expect("timeout");
        let key = key.map(|k| format!("Sec-WebSocket-Key: {k}\r\n")).unwrap_or_default();
        write!(s, "{UPGRADE}{key}\r\n").expect("write");
        let mut buf = [0u8; 512];
        let n = s.read(&mut buf).unwrap_or(0);
        String::from_utf8_lossy(&buf[..n])
            .lines()
            .next()
            .unwrap_or("")
            .to_string()
    }

    #[test]
    fn an_upgrade_with_a_missing_or_malformed_key_gets_400_and_a_good_one_101() {
        let (_hub, server) = start();
        let addr = server.addr();
        for key in [
            None,
            Some("bad"),
            Some("dGhlIHNhbXBsZSBub25jZQ"),
            Some("!!!!!!!!!!!!!!!!!!!!!!=="),
        ] {
            let status = upgrade_status(addr, key);
            assert!(status.starts_with("HTTP/1.1 400"), "key {key:?}: {status:?}");
        }
        let ok = upgrade_status(addr, Some("dGhlIHNhbXBsZSBub25jZQ=="));
        assert!(ok.starts_with("HTTP/1.1 101"), "{ok:?}");
    }

    #[test]
    fn idle_half_open_sockets_never_lock_the_person_out() {
        let (hub, server) = start();
        let addr = server.addr();
        // 30 sockets that upgrade and then neither read nor answer a ping, and 30
        // that connect and send nothing at all.
        let mut idle: Vec<TcpStream> = Vec::new();
        for _ in 0..30 {
            let mut s = TcpStream::connect(addr).expect("connect");
            write!(s, "{UPGRADE}Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n").expect("write");
            idle.push(s);
            idle.push(TcpStream::connect(addr).expect("connect"));
        }
        std::thread::sleep(crate::live::hub::EVICT_NEVER_ANSWERED + Duration::from_millis(200));
        assert!(hub.clients() <= MAX_CLIENTS);
        // The person gets in at once, and keeps the seat while more idle sockets arrive.
        let mut person = connect(addr).expect("the person is let in past the idle sockets");
        assert!(next(&mut person, "setup").is_some());
        for _ in 0..30 {
            let mut s = TcpStream::connect(addr).expect("connect");
            write!(s, "{UPGRADE}Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n").expect("write");
            idle.push(s);
        }
        let until = Instant::now() + Duration::from_secs(3);
        while Instant::now() < until {
            assert!(next(&mut person, "state").is_some(), "the person lost the seat");
        }
        for _ in 0..20 {
            let r = request(addr, "GET", "/state");
            assert!(r.starts_with("HTTP/1.1 200"), "{r:.80}");
        }
        person
            .send(tungstenite::Message::text(r#"{"hand_m": [0.3, 0.2]}"#))
            .expect("send");
        let until = Instant::now() + Duration::from_secs(3);
        loop {
            let st = next(&mut person, "state").expect("states");
            if st["holder"] == "you" {
                break;
            }
            assert!(Instant::now() < until, "the hand never arrived");
        }
        drop(idle);
    }

    #[test]
    fn the_run_waits_for_the_pages_start_and_every_page_gets_its_end() {
        let (hub, server) = start();
        let waiter = {
            let hub = hub.clone();
            std::thread::spawn(move || {
                let stop = std::sync::atomic::AtomicBool::new(false);
                hub.await_start(&crate::live::PlantView::default(), &stop)
            })
        };
        let mut ws = connect(server.addr()).expect("connects");
        next(&mut ws, "setup").expect("setup");
        let deadline = Instant::now() + Duration::from_secs(5);
        while next(&mut ws, "state").expect("state")["phase"] != "waiting" {
            assert!(Instant::now() < deadline, "never waiting");
        }
        ws.send(tungstenite::Message::text(r#"{"hand_m": [0.3, 0.2]}"#))
            .expect("send");
        let e = next(&mut ws, "error").expect("refused before Start");
        assert!(e["message"].as_str().is_some_and(|m| m.contains("Start")), "{e}");
        assert_eq!(hub.hand().read().command, HandCommand::Released);
        ws.send(tungstenite::Message::text(r#"{"start": true}"#)).expect("send");
        assert!(waiter.join().expect("waiter"), "Start starts the run");
        assert_eq!(hub.phase(), crate::live::RunPhase::Running);
        // The end, first without the summary, then with it; the page says it saw it.
        let seen = {
            let hub = hub.clone();
            std::thread::spawn(move || {
                hub.end_run("fault: contact", true, None);
                std::thread::sleep(Duration::from_millis(100));
                hub.end_run("fault: contact", true, Some(&serde_json::json!({"max_torque_nm": 3.0})));
                hub.await_end_seen(Duration::from_secs(5))
            })
        };
        let end = next(&mut ws, "end").expect("the end");
        assert_eq!(
            (end["outcome"].as_str(), end["faulted"].as_bool()),
            (Some("fault: contact"), Some(true))
        );
        let end = if end["summary"].is_null() {
            next(&mut ws, "end").expect("the end with its summary")
        } else {
            end
        };
        assert_eq!(end["summary"]["max_torque_nm"], 3.0);
        ws.send(tungstenite::Message::text(r#"{"seen_end": true}"#))
            .expect("send");
        assert!(
            seen.join().expect("thread"),
            "the server learnt that the page saw the end"
        );
    }

    #[test]
    fn past_max_clients_a_client_gets_503_and_stop_ends_every_session_at_once() {
        let (hub, server) = start();
        let addr = server.addr();
        let mut clients: Vec<Client> = (0..MAX_CLIENTS).map(|_| connect(addr).expect("connects")).collect();
        // Live clients: each has answered (a message), so none gives its seat up.
        for ws in &mut clients {
            ws.send(tungstenite::Message::text(r#"{"release": true}"#))
                .expect("send");
            next(ws, "state").expect("state");
        }
        std::thread::sleep(Duration::from_millis(100));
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
