//! A live view of the run: a Foxglove WebSocket server (the `foxglove`
//! crate's implementation; it negotiates the subprotocol `foxglove.sdk.v1`,
//! the current name of `foxglove.websocket.v1`, whose messages it speaks;
//! [`super::live_compat`] in front of it takes clients of the old name) that
//! advertises every channel `run.mcap` gets and streams its messages while
//! the run goes.
//!
//! It sits behind the MCAP writer as its [`McapTap`]: every channel the
//! writer adds is advertised (so every recorded channel is live, with the same
//! topic, schema and JSON), and every message it writes is queued for the
//! server. The queue is bounded and the writer thread only `try_send`s on it:
//! a full queue drops the message and counts it ([`LiveCounts::dropped`]);
//! neither the loop nor the MCAP writing ever waits for a viewer. A thread of
//! its own hands the queued messages to the server, which keeps a bounded
//! backlog per client (dropping the oldest) in turn.
//!
//! Foxglove keeps no "latest message" for a client that connects late: the
//! static scene ([`super::scene`]) is re-sent once a second, so a late client
//! sees it within a second.

use super::live_compat::CompatProxy;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use srx_driver::frame::Timestamp;
use srx_driver::log::mcap::{ChannelId, McapTap};

/// Default port of `--live` (Foxglove's usual WebSocket port).
pub const DEFAULT_PORT: u16 = 8765;
/// Messages the queue to the server holds.
pub const QUEUE_CAPACITY: usize = 4096;
/// Messages the server keeps per client before it drops the oldest.
pub const CLIENT_BACKLOG: usize = 4096;

/// Why the live server did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The server could not bind or start.
    #[error(
        "--live {addr}: cannot start the Foxglove WebSocket server: {reason} (is the port in use? pick another with --live HOST:PORT)"
    )]
    Start {
        /// The address asked for.
        addr: SocketAddr,
        /// What the server said.
        reason: String,
    },
}

/// What the live server passed on and dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LiveCounts {
    /// Messages handed to the server.
    pub sent: u64,
    /// Messages dropped because the queue to the server was full.
    pub dropped: u64,
}

enum LiveMsg {
    Message(Arc<foxglove::RawChannel>, Timestamp, Vec<u8>),
}

/// The running server. Dropping it (or [`LiveServer::finish`]) stops it.
pub struct LiveServer {
    addr: SocketAddr,
    ctx: Arc<foxglove::Context>,
    server: Option<foxglove::WebSocketServerHandle>,
    /// The listener on `addr`, in front of the server, which takes both
    /// names of the subprotocol ([`super::live_compat`]).
    proxy: Option<CompatProxy>,
    tx: Option<SyncSender<LiveMsg>>,
    counts: Arc<Counts>,
    thread: Option<JoinHandle<()>>,
}

#[derive(Default)]
struct Counts {
    sent: AtomicU64,
    dropped: AtomicU64,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer").field("addr", &self.addr).finish()
    }
}

impl LiveServer {
    /// Starts a server on `addr` (port 0: any free port; see [`addr`](Self::addr)).
    pub fn start(addr: SocketAddr) -> Result<Self, LiveError> {
        let ctx = foxglove::Context::new();
        // The crate's server listens on a loopback port of its own; the
        // user's address gets the proxy that also takes the old subprotocol name.
        let builder = ctx
            .websocket_server()
            .name("srx-controller")
            .bind("127.0.0.1", 0)
            .message_backlog_size(CLIENT_BACKLOG);
        // `start_blocking` makes a runtime of its own, and must not run inside
        // one (the caller may be in one): start it from a plain thread.
        let started = std::thread::Builder::new()
            .name("srx-live-start".into())
            .spawn(move || builder.start_blocking().map_err(|e| e.to_string()))
            .map_err(|e| LiveError::Start {
                addr,
                reason: e.to_string(),
            })?
            .join()
            .map_err(|_| LiveError::Start {
                addr,
                reason: "the server's start panicked".into(),
            })?;
        let server = started.map_err(|reason| LiveError::Start { addr, reason })?;
        let inner = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let proxy = CompatProxy::start(addr, inner).map_err(|e| LiveError::Start {
            addr,
            reason: e.to_string(),
        })?;
        let bound = proxy.addr();
        let (tx, rx) = sync_channel(QUEUE_CAPACITY);
        let counts = Arc::new(Counts::default());
        let c = counts.clone();
        let thread = std::thread::Builder::new()
            .name("srx-live".into())
            .spawn(move || forward(rx, &c))
            .map_err(|e| LiveError::Start {
                addr,
                reason: e.to_string(),
            })?;
        Ok(LiveServer {
            addr: bound,
            ctx,
            server: Some(server),
            proxy: Some(proxy),
            tx: Some(tx),
            counts,
            thread: Some(thread),
        })
    }

    /// The address the server listens on (with the port it got).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The MCAP writer's tap that feeds this server (see the module docs).
    pub fn tap(&self) -> Box<dyn McapTap> {
        match &self.tx {
            Some(tx) => Box::new(LiveTap {
                ctx: self.ctx.clone(),
                tx: tx.clone(),
                channels: Vec::new(),
                counts: self.counts.clone(),
            }),
            None => Box::new(NoTap),
        }
    }

    /// What was passed on and dropped so far.
    pub fn counts(&self) -> LiveCounts {
        LiveCounts {
            sent: self.counts.sent.load(Ordering::Relaxed),
            dropped: self.counts.dropped.load(Ordering::Relaxed),
        }
    }

    /// Sends what is queued, stops the server and returns the counts. The
    /// taps must be gone (the MCAP writer finished) for the queue to end.
    pub fn finish(mut self) -> LiveCounts {
        self.stop();
        self.counts()
    }

    fn stop(&mut self) {
        drop(self.tx.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(mut p) = self.proxy.take() {
            p.stop();
        }
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.stop();
    }
}

fn forward(rx: Receiver<LiveMsg>, counts: &Counts) {
    while let Ok(LiveMsg::Message(ch, t, data)) = rx.recv() {
        ch.log_with_meta(&data, foxglove::PartialMetadata::with_log_time(t.as_nanos()));
        counts.sent.fetch_add(1, Ordering::Relaxed);
    }
}

/// The MCAP writer's side: advertises channels at once (they are few), queues messages.
struct LiveTap {
    ctx: Arc<foxglove::Context>,
    tx: SyncSender<LiveMsg>,
    /// The server's channel of each MCAP channel id.
    channels: Vec<Option<Arc<foxglove::RawChannel>>>,
    counts: Arc<Counts>,
}

impl McapTap for LiveTap {
    fn channel(&mut self, id: ChannelId, topic: &str, schema_name: &str, schema: &str) {
        let built = self
            .ctx
            .channel_builder(topic)
            .message_encoding("json")
            .schema(foxglove::Schema::new(
                schema_name,
                "jsonschema",
                schema.as_bytes().to_vec(),
            ))
            .build_raw();
        match built {
            Ok(ch) => {
                let i = usize::from(id.0);
                if self.channels.len() <= i {
                    self.channels.resize(i + 1, None);
                }
                self.channels[i] = Some(ch);
            }
            Err(e) => tracing::warn!("live: {topic} is not streamed: {e}"),
        }
    }

    fn message(&mut self, id: ChannelId, t: Timestamp, json: &[u8]) {
        let Some(Some(ch)) = self.channels.get(usize::from(id.0)) else {
            return;
        };
        if !ch.has_sinks() {
            // Nobody is subscribed: nothing to queue.
            return;
        }
        let ch = ch.clone();
        self.enqueue(ch, t, json);
    }
}

impl LiveTap {
    /// Queues a message for the server, or drops and counts it: never waits.
    fn enqueue(&self, ch: Arc<foxglove::RawChannel>, t: Timestamp, json: &[u8]) {
        match self.tx.try_send(LiveMsg::Message(ch, t, json.to_vec())) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.counts.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

struct NoTap;

impl McapTap for NoTap {
    fn channel(&mut self, _: ChannelId, _: &str, _: &str, _: &str) {}
    fn message(&mut self, _: ChannelId, _: Timestamp, _: &[u8]) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_queue_drops_and_counts_instead_of_waiting() {
        // A queue of one that nobody drains: the writer's second message
        // must come back at once, dropped and counted.
        let ctx = foxglove::Context::new();
        let (tx, rx) = sync_channel(1);
        let counts = Arc::new(Counts::default());
        let mut tap = LiveTap {
            ctx: ctx.clone(),
            tx,
            channels: Vec::new(),
            counts: counts.clone(),
        };
        tap.channel(ChannelId(3), "/t", "s", r#"{"type":"object","properties":{}}"#);
        let ch = tap.channels[3].clone().expect("the channel");
        tap.enqueue(ch.clone(), Timestamp(1), b"{}");
        tap.enqueue(ch.clone(), Timestamp(2), b"{}");
        tap.enqueue(ch, Timestamp(3), b"{}");
        assert_eq!(counts.dropped.load(Ordering::Relaxed), 2);
        let LiveMsg::Message(_, t, _) = rx.try_recv().expect("the first message");
        assert_eq!(t, Timestamp(1));
    }
}
