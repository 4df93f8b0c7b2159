//! The recorder: everything the loop sees and decides, written off the hot path.
//!
//! The loop holds a [`RecordHandle`] and hands it fixed-size `Copy` records
//! ([`Record`]: raw frames with time and direction, [`StateRecord`]s, loop
//! [`StatsRecord`]s). The handle puts them on a bounded queue
//! (`std::sync::mpsc::sync_channel`, `try_send`): no allocation, no lock, and a
//! full queue drops the record and counts it ([`RecordHandle::dropped`]); it
//! never blocks the loop (unless [`RecorderConfig::lossless`] asks for that,
//! for lockstep simulation runs where completeness matters more than time).
//!
//! A writer thread drains the queue. It polls (sleeping
//! [`RecorderConfig::poll_interval`] when the queue is empty) instead of
//! blocking in `recv`, so that a sender never has to wake it (waking takes a
//! lock). It writes:
//! - `run.mcap` ([`MCAP_FILE`]): `/can/raw` (every frame, `srx.CanFrame`),
//!   `/can/decoded/<Message>` (every frame the [`DbcDecoder`]'s DBC knows, in
//!   the driver's decoded layout [`srx_driver::log::decoded`], the same as
//!   `srxcan convert` writes), `/controller/state` (`srx.ControllerState`)
//!   and `/controller/stats` (`srx.ControllerStats`: the recorder's counts once a
//!   second, and every [`StatsRecord`] the loop sends), in the JSON of [`layout`];
//! - `bus.log` ([`CANDUMP_FILE`]): every frame in `candump -L` format
//!   ([`CandumpWriter`]);
//! - the arm as a Foxglove scene ([`scene`]: `/tf`, `/scene/*`, `/log` in
//!   Foxglove's own schemas), derived from the state records when
//!   [`RecorderConfig::scene`] gives the arm and the law;
//! - and hands every state record to an optional [`StateObserver`] (the
//!   application's figures collect their time series this way).
//!
//! With [`RecorderConfig::live`], a Foxglove WebSocket server ([`live`])
//! advertises every channel of `run.mcap` and streams its messages as they
//! are written (a bounded queue that drops and counts, never waits).
//!
//! Log times (MCAP) and the candump stamps are the records' times plus
//! [`RecorderConfig::epoch`]: wall-clock time, when the loop's clock is
//! experiment time (lockstep runs: k T), so that viewers show real dates; the
//! state's own `t` stays what the loop recorded.
//!
//! Both files are flushed at least every [`RecorderConfig::flush_interval`]
//! (one second): the MCAP writer closes its chunk then, so a crash loses at
//! most the last second. [`Recorder::finish`] (or drop) drains the queue and
//! closes both files; it returns the counts, and write errors as a typed error
//! (the thread never panics on them; after a write error that file is left
//! alone and the rest goes on).
//!
//! The loop's side is [`sink::RecorderSink`]: the loop's
//! [`RecordSink`](crate::cycle::RecordSink) over a [`RecordHandle`].

use std::fs::File;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::{CandumpError, CandumpWriter};
use srx_driver::log::mcap::{ChannelId, McapError, McapStats, McapWriter, McapWriterOptions};

pub use srx_driver::log::decoded::DECODED_TOPIC_PREFIX;
pub use srx_driver::log::mcap::FrameDir;

mod decode;
pub mod layout;
pub mod live;
pub mod live_compat;
pub mod scene;
pub mod sink;
pub use decode::DbcDecoder;
pub use layout::{SECURITY_SCHEMA, SECURITY_TOPIC, STATE_SCHEMA, STATE_TOPIC, STATS_SCHEMA, STATS_TOPIC};
pub use live::{LiveCounts, LiveError, LiveServer};
pub use scene::{Scene, SceneConfig};
pub use sink::RecorderSink;

/// Name of the MCAP file in the run directory.
pub const MCAP_FILE: &str = "run.mcap";
/// Name of the candump log in the run directory.
pub const CANDUMP_FILE: &str = "bus.log";
/// Which region of the paper's law the end effector was in: the law's own
/// [`ActiveRegion`](crate::law::ActiveRegion) (human, robot, no view),
/// recorded as is (`"human"`, `"robot"`, `"no_view"`).
pub use crate::law::ActiveRegion as Region;
/// The controller's safety state: the safety state machine's own
/// [`State`](crate::safety::State), recorded as is (`"disabled"`,
/// `"arming"`, `"enabled"`, `"faulted"`).
pub use crate::safety::State as SafetyState;

/// One snapshot of the controller per cycle. Plain values, `Copy`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StateRecord {
    /// Time of the cycle (the bus clock: simulated time in lockstep runs).
    pub t: Timestamp,
    /// Cycle number (the Sync counter).
    pub cycle: u64,
    /// Joint angles \[rad\].
    pub q: [f64; 2],
    /// Joint velocities \[rad/s\].
    pub qd: [f64; 2],
    /// Task-space position x (image \[V\] or Cartesian \[m\]); meaningless when `!x_valid`.
    pub x: [f64; 2],
    /// Whether x was measured this cycle (the PSD saw the spot).
    pub x_valid: bool,
    /// Desired position x_d.
    pub x_d: [f64; 2],
    /// Region function f(x) (4).
    pub f: f64,
    /// Region error d_eps (8)/(10).
    pub region_error: [f64; 2],
    /// Sliding vector s = qdot - qdot_r (11).
    pub s: [f64; 2],
    /// Commanded torque tau (13) \[N m\].
    pub tau: [f64; 2],
    /// Parameter estimate theta_hat.
    pub theta_hat: [f64; 3],
    /// Lyapunov function V (15).
    pub v: f64,
    /// Measured force on the end effector \[N\].
    pub force: [f64; 2],
    /// Region the law was in.
    pub region: Region,
    /// Safety state.
    pub safety: SafetyState,
    /// The fault that happened in this cycle (logged to `/log` with its reason).
    pub fault: Option<crate::safety::Fault>,
}

/// Counters the loop sends now and then (written to `/controller/stats` as
/// its `loop` object; read back with serde, a missing count is zero).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct StatsRecord {
    /// Time of the snapshot (the message's log time, not in the JSON).
    #[serde(skip)]
    pub t: Timestamp,
    /// Cycles run.
    pub cycles: u64,
    /// Frames received.
    pub frames_rx: u64,
    /// Frames sent.
    pub frames_tx: u64,
    /// Cycles whose command left late.
    pub late: u64,
    /// Cycles with missing sensor frames.
    pub missed: u64,
    /// E2E errors of all sensors.
    pub e2e_errors: u64,
    /// Largest compute time so far \[ns\].
    pub compute_max_ns: u64,
    /// Largest period jitter so far \[ns\].
    pub jitter_max_ns: u64,
}

/// One record for the queue.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Record {
    /// A frame received or sent at `t`.
    Frame {
        /// Bus time the frame was received or sent.
        t: Timestamp,
        /// The frame.
        frame: Frame,
        /// Whether the controller received or sent it.
        dir: FrameDir,
    },
    /// A controller state snapshot.
    State(StateRecord),
    /// Loop statistics.
    Stats(StatsRecord),
    /// A foreign command frame seen with authentication on (`/controller/security`, `/log`).
    Security(crate::cycle::SecurityEvent),
}

// Boxing the record would allocate in the loop: the queue holds records by value.
#[allow(clippy::large_enum_variant)]
enum Msg {
    Rec(Record),
    Finish,
}

/// Sees every [`StateRecord`] on the recorder's writer thread, in order, off
/// the hot path: how the application layer collects the time series of its
/// figures without the recorder knowing about them. `Any` lets the owner take
/// its own type back from [`RecordSummary::observer`] (`Box<dyn Any>` upcast,
/// then `downcast`).
pub trait StateObserver: std::any::Any + Send + std::fmt::Debug {
    /// Called once per state record, in the order the loop sent them.
    fn observe(&mut self, state: &StateRecord);
}

/// Settings of a [`Recorder`].
pub struct RecorderConfig {
    /// Directory the files go to (created if missing).
    pub dir: PathBuf,
    /// Records the queue holds (at least 1).
    pub queue_capacity: usize,
    /// Write [`MCAP_FILE`].
    pub mcap: bool,
    /// Write [`CANDUMP_FILE`].
    pub candump: bool,
    /// Interface name in the candump lines.
    pub iface: String,
    /// Flush both files at least this often (wall time).
    pub flush_interval: Duration,
    /// How long the writer sleeps when the queue is empty.
    pub poll_interval: Duration,
    /// Sees every state record on the writer thread (never in the loop);
    /// handed back in [`RecordSummary::observer`].
    pub observer: Option<Box<dyn StateObserver>>,
    /// Decoder for `/can/decoded/*`; `None`: raw frames only.
    pub decoder: Option<DbcDecoder>,
    /// Block the loop on a full queue instead of dropping (lockstep runs only).
    pub lossless: bool,
    /// The arm and the law, for the Foxglove scene ([`scene`]); `None`: no scene.
    pub scene: Option<SceneConfig>,
    /// Serve the run live to Foxglove on this address ([`live`]; port 0: any
    /// free port, see [`Recorder::live_addr`]). Needs [`mcap`](Self::mcap).
    pub live: Option<std::net::SocketAddr>,
    /// Added to every record's time for the MCAP log times and the candump
    /// stamps \[ns since the Unix epoch\]: the wall-clock time of time 0 when
    /// the records carry experiment time (lockstep), 0 when they carry the
    /// system clock already.
    pub epoch: Timestamp,
}

/// The wall-clock time now, as the epoch of a run whose time starts at 0:
/// in whole microseconds, the resolution of a candump log, so that the
/// stamps of `bus.log` and `run.mcap` agree exactly (and a replay from
/// `bus.log` stamps its recording as the run did).
pub fn epoch_now() -> Timestamp {
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    Timestamp(u64::try_from(d.as_micros()).unwrap_or(u64::MAX / 1000) * 1000)
}

impl RecorderConfig {
    /// Both files in `dir`, a queue of 16384 records, flushed every second,
    /// frames decoded with the built-in DBC ([`DbcDecoder::srx4ch`]).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        let decoder = match DbcDecoder::srx4ch() {
            Ok(d) => Some(d),
            Err(e) => {
                tracing::warn!("recorder: the built-in DBC does not load ({e}); recording raw frames only");
                None
            }
        };
        RecorderConfig {
            dir: dir.into(),
            queue_capacity: 16384,
            mcap: true,
            candump: true,
            iface: "can0".to_owned(),
            flush_interval: Duration::from_secs(1),
            poll_interval: Duration::from_millis(2),
            observer: None,
            decoder,
            lossless: false,
            scene: None,
            live: None,
            epoch: Timestamp(0),
        }
    }
}

/// Errors of the recorder: each names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The run directory could not be created.
    #[error("{}: cannot create the recording directory: {source}", path.display())]
    Dir {
        /// The run directory.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
    /// The candump log could not be created.
    #[error("{}: cannot create the candump log: {source}", path.display())]
    CandumpCreate {
        /// The candump log (`bus.log`).
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
    /// The candump log could not be written (or the interface name cannot be in it).
    #[error("{}: {source}", path.display())]
    Candump {
        /// The candump log (`bus.log`).
        path: PathBuf,
        /// What went wrong writing it.
        source: CandumpError,
    },
    /// The MCAP file could not be created or written.
    #[error("{}: {source}", path.display())]
    Mcap {
        /// The MCAP file (`run.mcap`).
        path: PathBuf,
        /// What went wrong creating or writing it.
        source: McapError,
    },
    /// The writer thread could not be started or died.
    #[error("recorder writer thread: {0}")]
    Thread(String),
    /// The live server did not start.
    #[error(transparent)]
    Live(#[from] LiveError),
    /// Live streaming was asked for without the MCAP recording it streams.
    #[error("--live streams what run.mcap gets: it needs the MCAP recording")]
    LiveWithoutMcap,
    /// The run was recorded, but a file is incomplete: the first error, and
    /// the counts of what was written.
    #[error("recording incomplete ({} frames, {} states, {} dropped): {first}", summary.frames, summary.states, summary.dropped)]
    Incomplete {
        /// The first error the writer met.
        first: Box<RecordError>,
        /// What was written nonetheless.
        summary: Box<RecordSummary>,
    },
}

/// What a finished recorder wrote.
#[derive(Debug, Default)]
pub struct RecordSummary {
    /// Frames taken off the queue.
    pub frames: u64,
    /// State records taken off the queue.
    pub states: u64,
    /// Stats records taken off the queue.
    pub stats: u64,
    /// Frames decoded to `/can/decoded/*`.
    pub decoded: u64,
    /// Records dropped because the queue was full (or the writer was gone).
    pub dropped: u64,
    /// Most records the writer took off the queue in one poll (how full the
    /// queue got, roughly; near `queue_capacity` means it was about to drop).
    pub queue_high_water: usize,
    /// What the MCAP writer wrote (`None` without MCAP or after an error).
    pub mcap: Option<McapStats>,
    /// Lines in the candump log.
    pub candump_lines: u64,
    /// The files written.
    pub files: Vec<PathBuf>,
    /// The observer of [`RecorderConfig::observer`], after it saw every state.
    pub observer: Option<Box<dyn StateObserver>>,
    /// What the live server passed on and dropped (`None`: not live).
    pub live: Option<LiveCounts>,
}

/// The loop's end of the queue. Cheap to clone; every method is wait-free
/// (unless the recorder is lossless), allocates nothing and takes no lock.
#[derive(Clone)]
pub struct RecordHandle {
    tx: SyncSender<Msg>,
    dropped: Arc<AtomicU64>,
    /// Records the queue accepted, over all handles.
    accepted: Arc<AtomicU64>,
    /// Records the writer took off the queue (stored after each batch).
    taken: Arc<AtomicU64>,
    lossless: bool,
}

impl RecordHandle {
    /// Queues a record; `false` (and counted) if the queue was full.
    #[inline]
    pub fn record(&self, rec: Record) -> bool {
        let r = if self.lossless {
            self.tx.send(Msg::Rec(rec)).map_err(|_| ())
        } else {
            self.tx.try_send(Msg::Rec(rec)).map_err(|e| match e {
                TrySendError::Full(_) | TrySendError::Disconnected(_) => (),
            })
        };
        if r.is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            false
        } else {
            self.accepted.fetch_add(1, Ordering::Relaxed);
            true
        }
    }

    /// Queues a frame received (`Rx`) or sent (`Tx`) at `t`.
    #[inline]
    pub fn frame(&self, t: Timestamp, frame: &Frame, dir: FrameDir) -> bool {
        self.record(Record::Frame { t, frame: *frame, dir })
    }

    /// Queues a state snapshot.
    #[inline]
    pub fn state(&self, s: &StateRecord) -> bool {
        self.record(Record::State(*s))
    }

    /// Queues a statistics snapshot.
    #[inline]
    pub fn stats(&self, s: &StatsRecord) -> bool {
        self.record(Record::Stats(*s))
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Records waiting in the queue now, about: accepted minus what the
    /// writer has taken off (which it publishes every 256 records, so this
    /// reads high by up to 255). For soak runs and monitors; the loop never
    /// needs it.
    pub fn queued(&self) -> u64 {
        let taken = self.taken.load(Ordering::Relaxed);
        self.accepted.load(Ordering::Relaxed).saturating_sub(taken)
    }
}

/// The recorder: owns the writer thread. See the [module docs](self).
pub struct Recorder {
    handle: RecordHandle,
    thread: Option<JoinHandle<Result<RecordSummary, RecordError>>>,
    live_addr: Option<std::net::SocketAddr>,
}

impl Recorder {
    /// Creates the run directory and files and starts the writer thread.
    pub fn start(config: RecorderConfig) -> Result<Self, RecordError> {
        std::fs::create_dir_all(&config.dir).map_err(|source| RecordError::Dir {
            path: config.dir.clone(),
            source,
        })?;
        if config.live.is_some() && !config.mcap {
            return Err(RecordError::LiveWithoutMcap);
        }
        let live = config.live.map(LiveServer::start).transpose()?;
        let live_addr = live.as_ref().map(LiveServer::addr);
        let mcap = if config.mcap {
            let path = config.dir.join(MCAP_FILE);
            let mut w =
                McapWriter::create(&path, McapWriterOptions::default()).map_err(|source| RecordError::Mcap {
                    path: path.clone(),
                    source,
                })?;
            if let Some(l) = &live {
                w.set_tap(l.tap());
            }
            Some(McapOut::new(w, path, config.scene.is_some()).map_err(|e| *e)?)
        } else {
            None
        };
        let candump = if config.candump {
            let path = config.dir.join(CANDUMP_FILE);
            // Refuse an interface name the format cannot carry now, not per line.
            let mut probe = [0u8; 256];
            let empty = Frame::new(0, &[]).map_err(|e| RecordError::Thread(e.to_string()))?;
            if let Err(source) = srx_driver::log::candump::format_line(&mut probe, Timestamp(0), &config.iface, &empty)
            {
                return Err(RecordError::Candump { path, source });
            }
            let file = File::create(&path).map_err(|source| RecordError::CandumpCreate {
                path: path.clone(),
                source,
            })?;
            Some((CandumpWriter::new(file), path))
        } else {
            None
        };
        let (tx, rx) = sync_channel(config.queue_capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let taken = Arc::new(AtomicU64::new(0));
        let handle = RecordHandle {
            tx,
            dropped: dropped.clone(),
            accepted: Arc::new(AtomicU64::new(0)),
            taken: taken.clone(),
            lossless: config.lossless,
        };
        let writer = Writer {
            rx,
            dropped,
            taken,
            mcap,
            candump,
            iface: config.iface,
            flush_interval: config.flush_interval,
            poll_interval: config.poll_interval,
            observer: config.observer,
            decoder: config.decoder,
            scene: config.scene.map(Scene::new),
            live,
            epoch: config.epoch.0,
            summary: RecordSummary::default(),
            first_error: None,
        };
        let thread = std::thread::Builder::new()
            .name("srx-recorder".into())
            .spawn(move || writer.run())
            .map_err(|e| RecordError::Thread(e.to_string()))?;
        Ok(Recorder {
            handle,
            thread: Some(thread),
            live_addr,
        })
    }

    /// Where the live server listens (with the port it got), if live.
    pub fn live_addr(&self) -> Option<std::net::SocketAddr> {
        self.live_addr
    }

    /// A handle for the loop (clone it freely).
    pub fn handle(&self) -> RecordHandle {
        self.handle.clone()
    }

    /// Drains the queue, closes the files and returns what was written.
    /// Stop the loop first: records queued after this call are dropped and
    /// counted by the handles (one racing with the very end may be lost uncounted).
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.stop()
    }

    fn stop(&mut self) -> Result<RecordSummary, RecordError> {
        let Some(thread) = self.thread.take() else {
            return Err(RecordError::Thread("already finished".into()));
        };
        // Blocking is fine here: this is the end of the run, not the loop.
        let _ = self.handle.tx.send(Msg::Finish);
        match thread.join() {
            Ok(r) => r,
            Err(_) => Err(RecordError::Thread("the writer thread panicked".into())),
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.thread.is_some() {
            if let Err(e) = self.stop() {
                tracing::error!("recorder: {e}");
            }
        }
    }
}

/// The MCAP side of the writer: the writer and its channels.
struct McapOut {
    w: McapWriter<BufWriter<File>>,
    path: PathBuf,
    state: ChannelId,
    stats: ChannelId,
    security: ChannelId,
    /// The scene's channels by topic ([`scene::SCENE_TOPICS`]).
    scene: Vec<(&'static str, ChannelId)>,
}

impl McapOut {
    fn new(mut w: McapWriter<BufWriter<File>>, path: PathBuf, scene: bool) -> Result<Self, Box<RecordError>> {
        let err = |source| {
            Box::new(RecordError::Mcap {
                path: path.clone(),
                source,
            })
        };
        w.can_channel().map_err(err)?;
        let state = w
            .add_json_channel(STATE_TOPIC, layout::STATE_SCHEMA_NAME, STATE_SCHEMA)
            .map_err(err)?;
        let stats = w
            .add_json_channel(STATS_TOPIC, layout::STATS_SCHEMA_NAME, STATS_SCHEMA)
            .map_err(err)?;
        let security = w
            .add_json_channel(
                layout::SECURITY_TOPIC,
                layout::SECURITY_SCHEMA_NAME,
                layout::SECURITY_SCHEMA,
            )
            .map_err(err)?;
        let mut channels = Vec::new();
        if scene {
            for (topic, name) in scene::SCENE_TOPICS {
                let text = scene::schema(name).unwrap_or_default();
                channels.push((topic, w.add_json_channel(topic, name, &text).map_err(err)?));
            }
        }
        Ok(McapOut {
            w,
            path,
            state,
            stats,
            security,
            scene: channels,
        })
    }
}

struct Writer {
    rx: Receiver<Msg>,
    dropped: Arc<AtomicU64>,
    /// Records taken off the queue so far ([`RecordHandle::queued`]).
    taken: Arc<AtomicU64>,
    mcap: Option<McapOut>,
    candump: Option<(CandumpWriter<File>, PathBuf)>,
    iface: String,
    flush_interval: Duration,
    poll_interval: Duration,
    observer: Option<Box<dyn StateObserver>>,
    decoder: Option<DbcDecoder>,
    scene: Option<Scene>,
    live: Option<LiveServer>,
    /// [`RecorderConfig::epoch`] \[ns\].
    epoch: u64,
    summary: RecordSummary,
    first_error: Option<RecordError>,
}

impl Writer {
    fn run(mut self) -> Result<RecordSummary, RecordError> {
        let mut last_flush = Instant::now();
        let mut last_t = Timestamp(0);
        'outer: loop {
            // Drain what is there, then flush if due, then sleep.
            let mut waiting = 0usize;
            loop {
                match self.rx.try_recv() {
                    Ok(Msg::Rec(rec)) => {
                        waiting += 1;
                        last_t = self.write(rec).max(last_t);
                        // Publish progress now and then within a long batch.
                        if waiting % 256 == 0 {
                            self.taken.fetch_add(256, Ordering::Relaxed);
                        }
                    }
                    Ok(Msg::Finish) | Err(TryRecvError::Disconnected) => break 'outer,
                    Err(TryRecvError::Empty) => break,
                }
                if last_flush.elapsed() >= self.flush_interval {
                    break;
                }
            }
            self.summary.queue_high_water = self.summary.queue_high_water.max(waiting);
            self.taken.fetch_add((waiting % 256) as u64, Ordering::Relaxed);
            if last_flush.elapsed() >= self.flush_interval {
                self.write_own_stats(last_t);
                self.flush();
                last_flush = Instant::now();
            }
            if waiting == 0 {
                std::thread::sleep(self.poll_interval);
            }
        }
        // Other handles may have queued records after Finish: they were
        // accepted, so write them. Anything sent after `close` drops the
        // receiver fails and is counted as dropped.
        while let Ok(msg) = self.rx.try_recv() {
            if let Msg::Rec(rec) = msg {
                last_t = self.write(rec).max(last_t);
            }
        }
        self.write_own_stats(last_t);
        if let Some(scene) = self.scene.as_ref() {
            let msgs = scene.last(last_t);
            self.write_scene(last_t, msgs);
        }
        self.close()
    }

    fn fail(&mut self, e: RecordError) {
        tracing::error!("recorder: {e}");
        if self.first_error.is_none() {
            self.first_error = Some(e);
        }
    }

    /// The log time of a record's time `t`: `t` + [`RecorderConfig::epoch`].
    fn log_time(&self, t: Timestamp) -> Timestamp {
        Timestamp(t.0.saturating_add(self.epoch))
    }

    /// Writes one record; returns its log time.
    fn write(&mut self, rec: Record) -> Timestamp {
        match rec {
            Record::Frame { t, frame, dir } => {
                self.summary.frames += 1;
                let lt = self.log_time(t);
                self.write_frame(lt, &frame, dir);
                lt
            }
            Record::State(s) => {
                self.summary.states += 1;
                let lt = self.log_time(s.t);
                if let Some(o) = self.observer.as_mut() {
                    o.observe(&s);
                }
                if let Some(m) = self.mcap.as_mut() {
                    let r = m.w.write_serialize(m.state, lt, &layout::StateJson::from(&s));
                    self.mcap_result(r);
                }
                if let Some(scene) = self.scene.as_mut() {
                    let msgs = scene.state(&s, lt);
                    self.write_scene(lt, msgs);
                }
                lt
            }
            Record::Security(e) => {
                let lt = self.log_time(e.t);
                if let Some(m) = self.mcap.as_mut() {
                    let r = m.w.write_serialize(m.security, lt, &layout::SecurityJson::from(&e));
                    self.mcap_result(r);
                }
                if let Some(scene) = self.scene.as_ref() {
                    let msgs = scene.security(&e, lt);
                    self.write_scene(lt, msgs);
                }
                lt
            }
            Record::Stats(s) => {
                self.summary.stats += 1;
                let lt = self.log_time(s.t);
                if let Some(m) = self.mcap.as_mut() {
                    let r = m.w.write_serialize(m.stats, lt, &layout::StatsJson::from_loop(s));
                    self.mcap_result(r);
                }
                lt
            }
        }
    }

    /// Writes scene messages, each to its channel, at log time `lt`.
    fn write_scene(&mut self, lt: Timestamp, msgs: scene::SceneMessages) {
        for (topic, v) in msgs.out {
            let Some(m) = self.mcap.as_mut() else { return };
            let Some(&(_, ch)) = m.scene.iter().find(|(t, _)| *t == topic) else {
                continue;
            };
            let r = m.w.write_serialize(ch, lt, &v);
            self.mcap_result(r);
        }
    }

    /// `t` is the log time (epoch added).
    fn write_frame(&mut self, t: Timestamp, frame: &Frame, dir: FrameDir) {
        if let Some(m) = self.mcap.as_mut() {
            let r = m.w.write_frame(t, frame, Some(dir));
            self.mcap_result(r);
        }
        if let Some((c, path)) = self.candump.as_mut()
            && let Err(source) = c.write(t, &self.iface, frame)
        {
            let path = path.clone();
            self.candump = None;
            self.fail(RecordError::Candump { path, source });
        }
        if let (Some(dec), Some(m)) = (self.decoder.as_mut(), self.mcap.as_mut()) {
            let r = dec.write(&mut m.w, t, &self.iface, frame);
            if r.as_ref().is_ok_and(|&decoded| decoded) {
                self.summary.decoded += 1;
            }
            self.mcap_result(r.map(|_| ()));
        }
    }

    fn write_own_stats(&mut self, t: Timestamp) {
        let dropped = self.dropped.load(Ordering::Relaxed);
        if let Some(m) = self.mcap.as_mut() {
            let own = layout::RecorderStatsJson {
                frames: self.summary.frames,
                states: self.summary.states,
                decoded: self.summary.decoded,
                dropped,
                queue_high_water: self.summary.queue_high_water as u64,
            };
            let r = m.w.write_serialize(m.stats, t, &layout::StatsJson::from_recorder(own));
            self.mcap_result(r);
        }
    }

    /// After an MCAP error the MCAP file is closed as far as it goes and left alone.
    fn mcap_result(&mut self, r: Result<(), McapError>) {
        if let Err(source) = r
            && let Some(m) = self.mcap.take()
        {
            let path = m.path.clone();
            drop(m);
            self.fail(RecordError::Mcap { path, source });
        }
    }

    fn flush(&mut self) {
        if let Some(m) = self.mcap.as_mut() {
            let r = m.w.flush();
            self.mcap_result(r);
        }
        if let Some((c, path)) = self.candump.as_mut()
            && let Err(source) = c.flush()
        {
            let path = path.clone();
            self.candump = None;
            self.fail(RecordError::Candump { path, source });
        }
    }

    fn close(mut self) -> Result<RecordSummary, RecordError> {
        if let Some(m) = self.mcap.take() {
            let path = m.path.clone();
            match m.w.finish() {
                Ok(stats) => {
                    self.summary.mcap = Some(stats);
                    self.summary.files.push(path);
                }
                Err(source) => self.fail(RecordError::Mcap { path, source }),
            }
        }
        if let Some((c, path)) = self.candump.take() {
            self.summary.candump_lines = c.lines_written();
            match c.into_inner() {
                Ok(_) => self.summary.files.push(path),
                Err(source) => self.fail(RecordError::Candump { path, source }),
            }
        }
        // The MCAP writer (and with it the live tap) is gone: the live
        // server sends what is queued and stops.
        self.summary.live = self.live.take().map(LiveServer::finish);
        // Drop the receiver first so late senders see a closed queue.
        drop(self.rx);
        self.summary.dropped = self.dropped.load(Ordering::Relaxed);
        self.summary.observer = self.observer.take();
        match self.first_error.take() {
            None => Ok(self.summary),
            Some(first) => Err(RecordError::Incomplete {
                first: Box::new(first),
                summary: Box::new(self.summary),
            }),
        }
    }
}

/// Opens a finished run directory's files for checking: the MCAP path and the candump path.
pub fn run_files(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join(MCAP_FILE), dir.join(CANDUMP_FILE))
}
