//! Offline replay of a recorded run: the controller's own period loop over a
//! bus log, to check a change to the law against real captures.
//!
//! One code path (deterministic replay in the style of copper-rs): a
//! [`ReplayBus`] plays the ECU's side of a recorded run and the real
//! [`cycle::run`] runs over it in lockstep with the real law, exactly as in a
//! live run. Nothing of the loop, the safety machine or the law is mocked.
//!
//! How the bus plays the log:
//! - **Cycles** are delimited by the controller's logged `Sync` frames (their
//!   `Cycle` signal). The log must start at cycle 0 (the law's state at a
//!   later cycle is unknown) and count up by one; where it jumps (a realtime
//!   overrun skipped periods, the controller restarted) the replay stops,
//!   since a lockstep loop numbers every cycle.
//! - **Who sent a frame**: the recorded direction where the log has one (our
//!   MCAP's `/can/raw` `dir` field: `tx` is the controller's); else the id:
//!   `Sync`, `TorqueCmd` and `ControllerCmd` are the controller's, everything
//!   else (JointState, JointVelocity, ForceSensor, PsdCamera, EcuStatus, any
//!   foreign frame) is the bus's and is delivered to the loop.
//! - **When a frame is delivered**: when the loop sends `Sync(k)`, the bus
//!   releases cycle k's frames (those logged between `Sync(k)` and
//!   `Sync(k+1)`) in logged order, stamped with their logged timestamps. The
//!   log is streamed: cycle k+1 is read ahead when the loop sends
//!   `TorqueCmd(k)`, so at most two cycles are in memory, and the reading
//!   happens outside the loop's collect phase. The logged `TorqueCmd(k)` is a gate: frames
//!   logged after it (what the live loop drained before `Sync(k+1)`: a late
//!   frame, an EcuStatus) are delivered only once the loop has sent its own
//!   `TorqueCmd(k)`. So the replayed loop sees every frame in the phase of the
//!   cycle in which the live loop saw it. Error frames in a capture come back
//!   as the [`BusError`] a SocketCAN bus would return.
//! - **What is compared**: the `TorqueCmd(k)` the loop sends is paired with
//!   the logged `TorqueCmd(k)`; the deviation per joint is counted in raw
//!   steps of `Tau` (0.001 N m, [`TAU_STEP_NM`]), so a deterministic replay
//!   gives exactly 0, and `Enable` must agree. `ControllerCmd`s the loop sends
//!   are accepted and ignored (the safety machine's commands follow from the
//!   same frames, and a divergence shows up in the torque and `Enable`).
//! - `now()` is the logged time of the last frame passed, so the replayed
//!   records carry the logged times.
//!
//! [`replay`] is the entry point of `srx-controller replay`: it runs the
//! replay, and with an output folder writes the demo's `summary.json` and
//! figures (plus `run.mcap` and `bus.log` of the replayed run, and
//! `replay.json` with the comparison). A deterministic controller reproduces
//! its own recording: the replayed `bus.log` of a demo run equals the
//! demo's, byte for byte (the tests check it).
//!
//! Bad input: every read error names the log and the line (candump) or the
//! record offset (MCAP) and what was wrong; `lenient` skips bad lines, bad
//! `/can/raw` messages and undecodable controller frames and counts them, and
//! accepts an MCAP file that ends early. A log with no `Sync` is an error
//! that says so. Nothing here panics on any input.
//!
//! Limits: the loop's wall-clock limits (the lockstep collect timeout, the
//! ECU-ready timeout in wall time) are put out of reach, since the bus never
//! waits and the result must not depend on the machine's speed; a live run
//! that tripped one of them does not replay (the safety machine's limits in
//! periods do). The replay is open-loop: a changed law sees the recorded
//! sensor frames, not an arm that answers its torque, so it shows where the
//! law's answers differ, not the trajectory the change would give. The read
//! ahead allocates for MCAP messages (the reader's), never for candump lines.

use crate::demo::{self, DemoError, Progress, RunOutputs, Summary};
use serde::Serialize;
use srx_arm::experiment::ConfigError;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{self, ClockMode, ControlLaw, NullSink, RecordSink, RunResult};
use srx_controller::paper_law::PaperLaw;
use srx_controller::record::{CANDUMP_FILE, MCAP_FILE};
use srx_controller::wire::{CONTROLLER_CMD_ID, SYNC_ID, TORQUE_CMD_ID};
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, FrameKind, TimedFrame, Timestamp};
use srx_driver::log::mcap::CAN_RAW_TOPIC;
use srx_driver::log::read::{FrameDir, LogError, LogFormat, LogReader};
use srx_driver::messages::{Sync as SyncMsg, TorqueCmd, TorqueCmdEnable};
use srx_sim_ecu::SimConfig;
use std::collections::VecDeque;
use std::fmt;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// One raw step of `TorqueCmd.Tau1` / `Tau2` [N m] (the DBC's factor).
pub const TAU_STEP_NM: f64 = 0.001;
/// The default tolerance of [`replay`]: one raw step of `Tau` [N m].
pub const DEFAULT_TOLERANCE_NM: f64 = TAU_STEP_NM;
/// Most frames one cycle of a log may hold (a 2 ms cycle at 1 Mbit/s holds
/// about 20); more means the Sync frames are missing or filtered out, and
/// the replay refuses rather than buffer without bound.
pub const MAX_CYCLE_FRAMES: usize = 65_536;
/// Name of the comparison file in the output folder.
pub const REPORT_FILE: &str = "replay.json";
/// The loop's wall-clock limits during a replay (see [`replay`]).
const WALL_LIMIT: Duration = Duration::from_secs(24 * 3600);

/// Where a frame is in its log (the driver's log reader says).
pub use srx_driver::log::read::Place;

/// Why a replay could not run (or could not finish reading its log).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The experiment file is not usable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The log cannot be opened or read: the message names the line or offset.
    #[error("{source}{}", hint(source, *.cycle))]
    Log {
        /// What the reader reported.
        #[source]
        source: LogError,
        /// The logged cycle being read when it happened (`None`: before the first Sync).
        cycle: Option<u64>,
    },
    /// A controller frame (Sync, TorqueCmd) that does not decode.
    #[error("{name}: {place}: {what}; use --lenient to skip such frames")]
    BadFrame {
        /// The log.
        name: String,
        /// Where.
        place: Place,
        /// What is wrong.
        what: String,
    },
    /// The log has no Sync frame, so no cycles.
    #[error(
        "{name}: no Sync frame (id 0x{SYNC_ID:03X}) in {frames} CAN frames: replay needs a recording of a controller's run (its Sync frames mark the cycles); was the capture filtered, or is it only the ECU's side?"
    )]
    NoSync {
        /// The log.
        name: String,
        /// Frames read.
        frames: u64,
    },
    /// The log has no CAN frames at all.
    #[error(
        "{name}: no CAN frames (an MCAP file needs the {CAN_RAW_TOPIC} channel; a candump log lines like '(1.0) can0 020#00000000')"
    )]
    Empty {
        /// The log.
        name: String,
    },
    /// The first Sync is not cycle 0.
    #[error(
        "{name}: the first Sync ({place}) is cycle {cycle}, not 0: the capture starts in the middle of a run, where the law's state (its estimate, the time t = k T) is unknown; replay needs a capture from the run's first Sync"
    )]
    StartsMidRun {
        /// The log.
        name: String,
        /// Where the first Sync is.
        place: Place,
        /// Its cycle number.
        cycle: u64,
    },
    /// Too many frames between two Syncs.
    #[error(
        "{name}: more than {MAX_CYCLE_FRAMES} frames after the Sync of cycle {cycle} ({place}) without another Sync: Sync frames are missing from the capture (filtered out?)"
    )]
    CycleTooLong {
        /// The log.
        name: String,
        /// Where the cycle's Sync is.
        place: Place,
        /// The cycle.
        cycle: u64,
    },
    /// The output folder is where the log is: the replay's recording would overwrite it.
    #[error("--out {}: the replay writes its own {} there, which would overwrite the log being replayed ({log}); choose another folder", out.display(), file)]
    OutOverwritesLog {
        /// The output folder.
        out: PathBuf,
        /// The file that would be overwritten.
        file: &'static str,
        /// The log.
        log: String,
    },
    /// A tolerance that is not a finite non-negative number.
    #[error("--tolerance {0}: must be a finite number of N m, 0 or more")]
    BadTolerance(f64),
    /// Writing the summary, figures or recording failed.
    #[error(transparent)]
    Output(#[from] DemoError),
    /// Writing the comparison file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        #[source]
        source: io::Error,
    },
}

fn hint(e: &LogError, cycle: Option<u64>) -> String {
    let at = cycle.map_or(String::new(), |k| format!(" (while reading cycle {k})"));
    let lenient = match e {
        LogError::Candump { .. } | LogError::Mcap { .. } => "; --lenient skips bad lines and messages and counts them",
        _ => "",
    };
    format!("{at}{lenient}")
}

/// A `TorqueCmd` as compared: `Enable` and the raw torques.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct TorqueValue {
    /// `Enable` = On.
    pub enable: bool,
    /// Raw `Tau1`, `Tau2` (steps of [`TAU_STEP_NM`]).
    pub raw: [i64; 2],
}

impl TorqueValue {
    /// Decode a `TorqueCmd` frame.
    pub fn of(frame: &Frame) -> Result<Self, String> {
        let m = TorqueCmd::from_frame(frame).map_err(|e| format!("TorqueCmd does not decode: {e}"))?;
        Ok(TorqueValue {
            enable: m.enable() == TorqueCmdEnable::On,
            raw: [m.tau1_raw(), m.tau2_raw()],
        })
    }

    /// The torques [N m].
    pub fn tau(&self) -> [f64; 2] {
        [self.raw[0] as f64 * TAU_STEP_NM, self.raw[1] as f64 * TAU_STEP_NM]
    }
}

/// The largest deviation of one joint's torque.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct JointDeviation {
    /// max |tau_replayed - tau_logged| [N m].
    pub max_nm: f64,
    /// The cycle where it happened (`None`: no deviation at all).
    pub cycle: Option<u64>,
    /// The replayed torque in that cycle [N m].
    pub replayed_nm: f64,
    /// The logged torque in that cycle [N m].
    pub logged_nm: f64,
}

/// The replayed `TorqueCmd`s against the logged ones.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Comparison {
    /// Cycles with a TorqueCmd on both sides.
    pub cycles_compared: u64,
    /// Per joint.
    pub joints: [JointDeviation; 2],
    /// Cycles in which a joint deviated by more than the tolerance, and the first.
    pub cycles_over_tolerance: u64,
    /// The first cycle over the tolerance.
    pub first_over_tolerance: Option<u64>,
    /// Cycles whose `Enable` differs, and the first.
    pub enable_mismatches: u64,
    /// The first cycle whose `Enable` differs.
    pub first_enable_mismatch: Option<u64>,
    /// Logged TorqueCmds the replay did not send, and the first cycle.
    pub missing_in_replay: u64,
    /// The first cycle with a logged TorqueCmd the replay did not send.
    pub first_missing_in_replay: Option<u64>,
    /// TorqueCmds the replay sent that the log does not have, and the first cycle.
    pub missing_in_log: u64,
    /// The first cycle with a replayed TorqueCmd the log does not have.
    pub first_missing_in_log: Option<u64>,
    /// The log ends inside this cycle, before its TorqueCmd (not compared).
    pub cut_off_cycle: Option<u64>,
}

impl Comparison {
    fn compare(&mut self, k: u64, replayed: &TorqueValue, logged: &TorqueValue, tolerance: f64) {
        self.cycles_compared += 1;
        let mut over = false;
        for j in 0..2 {
            let steps = replayed.raw[j].abs_diff(logged.raw[j]);
            let dev = steps as f64 * TAU_STEP_NM;
            let d = &mut self.joints[j];
            if steps > 0 && dev > d.max_nm {
                *d = JointDeviation {
                    max_nm: dev,
                    cycle: Some(k),
                    replayed_nm: replayed.tau()[j],
                    logged_nm: logged.tau()[j],
                };
            }
            over |= exceeds(dev, tolerance);
        }
        if over {
            self.cycles_over_tolerance += 1;
            self.first_over_tolerance.get_or_insert(k);
        }
        if replayed.enable != logged.enable {
            self.enable_mismatches += 1;
            self.first_enable_mismatch.get_or_insert(k);
        }
    }

    /// The largest deviation over both joints [N m].
    pub fn max_deviation_nm(&self) -> f64 {
        self.joints[0].max_nm.max(self.joints[1].max_nm)
    }
}

/// `dev > tolerance`, with room for the decimal tolerance not being exactly
/// a multiple of the step in binary (1e-3 vs 1 * 0.001).
fn exceeds(dev: f64, tolerance: f64) -> bool {
    dev > tolerance + TAU_STEP_NM * 1e-6
}

/// How the log ended for the replay.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum LogEnd {
    /// Read to its end.
    Complete,
    /// The cycle numbers jump: the replay stopped there.
    Jump {
        /// The last cycle replayed.
        after: u64,
        /// The Sync's cycle number after it (32-bit, as logged).
        next: u64,
        /// Where that Sync is.
        place: String,
    },
}

/// What the bus keeps of a log record (no borrow of the reader).
struct Entry {
    t: Timestamp,
    frame: Frame,
    dir: Option<FrameDir>,
    place: Place,
}

/// A logged Sync.
#[derive(Clone, Copy, Debug)]
struct SyncEntry {
    t: Timestamp,
    raw: u32,
    place: Place,
}

/// A logged frame waiting in the queue.
#[derive(Clone, Copy, Debug)]
enum Pending {
    /// Delivered to the loop.
    Rx { t: Timestamp, frame: Frame },
    /// The controller's TorqueCmd: compared with the loop's; nothing behind
    /// it is delivered before the loop has sent its own.
    Torque { t: Timestamp, cmd: TorqueValue },
    /// The controller's ControllerCmd.
    Cmd { t: Timestamp },
    /// The logged Sync that starts the next cycle: nothing behind it is
    /// delivered before the loop sends that Sync.
    Gate(SyncEntry),
}

/// What the bus found once the run is over.
#[derive(Clone, Debug)]
pub struct BusReport {
    /// The comparison.
    pub comparison: Comparison,
    /// Logged cycles (Sync frames of the one run), read or not.
    pub cycles_logged: u64,
    /// Logged cycles the loop never started (it ended first).
    pub cycles_not_replayed: u64,
    /// How the log ended.
    pub end: LogEnd,
    /// Bad lines, messages and undecodable controller frames skipped (lenient).
    pub skipped: u64,
    /// Where and why the last skip happened.
    pub last_skipped: Option<String>,
    /// Frames before the first Sync dropped to keep memory bounded.
    pub pre_roll_dropped: u64,
    /// An MCAP file that ended early: `(offset of the torn record, file length)`.
    pub truncation: Option<(u64, u64)>,
    /// The interface of the first frame ([`MCAP_IFACE`](srx_driver::log::read::MCAP_IFACE) for MCAP).
    pub iface: Option<String>,
    /// Frames read.
    pub frames: u64,
}

/// A [`Bus`] over a log that plays the ECU's side of a recorded run (see the
/// [module docs](self)): the loop's `Sync(k)` releases the logged frames of
/// cycle k, its `TorqueCmd(k)` is compared with the logged one.
///
/// The queue holds at most the current cycle and the next one, read ahead
/// when the loop sends its `TorqueCmd` (after the loop's collect phase, so
/// that reading, decompressing and parsing the log never eats into the
/// loop's wall-clock collect window).
pub struct ReplayBus {
    src: LogReader,
    name: String,
    /// The interface of the first frame read.
    iface: Option<String>,
    /// Frames read.
    frames: u64,
    tolerance: f64,
    queue: VecDeque<Pending>,
    /// The cycle of the last gate read: the entries behind it are not read yet.
    last_gate: u64,
    /// The log is read to its end (or a jump, or an error).
    reading_done: bool,
    /// The logged cycle the loop is in.
    cycle: Option<u64>,
    now: Timestamp,
    stop: Arc<AtomicBool>,
    cmp: Comparison,
    end: Option<LogEnd>,
    error: Option<ReplayError>,
    /// Gates read (logged cycles of the run).
    syncs: u64,
    bad_frames: u64,
    last_bad_frame: Option<String>,
    pre_roll_dropped: u64,
}

impl ReplayBus {
    /// Read the log up to its first Sync (an error if there is none, or if it
    /// is not cycle 0) and cycle 0 ahead. `stop` is set when the loop starts
    /// the last logged cycle, so that it ends after it; pass it to [`cycle::run`].
    pub fn new(src: LogReader, tolerance: f64, stop: Arc<AtomicBool>) -> Result<Self, ReplayError> {
        let name = format!("replay:{}", src.name());
        let mut bus = ReplayBus {
            src,
            name,
            iface: None,
            frames: 0,
            tolerance,
            queue: VecDeque::new(),
            last_gate: 0,
            reading_done: false,
            cycle: None,
            now: Timestamp(0),
            stop,
            cmp: Comparison::default(),
            end: None,
            error: None,
            syncs: 0,
            bad_frames: 0,
            last_bad_frame: None,
            pre_roll_dropped: 0,
        };
        let Some(first) = bus.read_segment(None)? else {
            let name = bus.src.name().to_owned();
            return Err(match bus.frames {
                0 => ReplayError::Empty { name },
                frames => ReplayError::NoSync { name, frames },
            });
        };
        if first.raw != 0 {
            return Err(ReplayError::StartsMidRun {
                name: bus.src.name().to_owned(),
                place: first.place,
                cycle: first.raw as u64,
            });
        }
        bus.now = first.t;
        bus.queue.push_back(Pending::Gate(first));
        bus.syncs = 1;
        bus.read_ahead();
        match bus.error.take() {
            Some(e) => Err(e),
            None => Ok(bus),
        }
    }

    /// The comparison so far.
    pub fn comparison(&self) -> &Comparison {
        &self.cmp
    }

    /// The interface of the first frame of the log ([`MCAP_IFACE`](srx_driver::log::read::MCAP_IFACE) for MCAP).
    pub fn iface(&self) -> Option<&str> {
        self.iface.as_deref()
    }

    /// Read entries into the queue up to the next Sync (returned, not
    /// queued), or the end of the log (`None`). `cycle`: the cycle being read
    /// (`None`: the frames before the first Sync, of which only the latest
    /// [`MAX_CYCLE_FRAMES`] are kept).
    fn read_segment(&mut self, cycle: Option<u64>) -> Result<Option<SyncEntry>, ReplayError> {
        let mut n = 0usize;
        loop {
            let e = match self.src.next_record() {
                None => return Ok(None),
                Some(Ok(rec)) => {
                    self.frames += 1;
                    if self.iface.is_none() {
                        self.iface = Some(rec.iface.to_owned());
                    }
                    Entry {
                        t: rec.t,
                        frame: rec.frame,
                        dir: rec.dir,
                        place: rec.place,
                    }
                }
                Some(Err(source)) => return Err(ReplayError::Log { source, cycle }),
            };
            let f = &e.frame;
            let ours = match e.dir {
                Some(FrameDir::Tx) => true,
                Some(FrameDir::Rx) => false,
                None => {
                    f.kind == FrameKind::Data
                        && !f.extended
                        && matches!(f.id, SYNC_ID | TORQUE_CMD_ID | CONTROLLER_CMD_ID)
                }
            };
            let item = if !ours {
                Pending::Rx { t: e.t, frame: e.frame }
            } else if f.kind != FrameKind::Data || f.extended {
                continue;
            } else {
                match f.id {
                    SYNC_ID => match SyncMsg::from_frame(f) {
                        Ok(m) => {
                            return Ok(Some(SyncEntry {
                                t: e.t,
                                raw: m.cycle_raw() as u32,
                                place: e.place,
                            }));
                        }
                        Err(err) => {
                            self.bad_frame(e.place, format!("Sync does not decode: {err}"))?;
                            continue;
                        }
                    },
                    TORQUE_CMD_ID => match TorqueValue::of(f) {
                        Ok(cmd) => Pending::Torque { t: e.t, cmd },
                        Err(what) => {
                            self.bad_frame(e.place, what)?;
                            continue;
                        }
                    },
                    CONTROLLER_CMD_ID => Pending::Cmd { t: e.t },
                    // Something else the recording process sent: not the loop's.
                    _ => continue,
                }
            };
            n += 1;
            if n > MAX_CYCLE_FRAMES {
                match cycle {
                    None => {
                        self.queue.pop_front();
                        self.pre_roll_dropped += 1;
                    }
                    Some(k) => {
                        return Err(ReplayError::CycleTooLong {
                            name: self.src.name().to_owned(),
                            place: e.place,
                            cycle: k,
                        });
                    }
                }
            }
            self.queue.push_back(item);
        }
    }

    /// Read the entries of cycle `last_gate` and the gate of the cycle after
    /// it; at the end of the log, a jump in the cycle numbers or a read
    /// error, reading stops for good.
    fn read_ahead(&mut self) {
        if self.reading_done {
            return;
        }
        let k = self.last_gate;
        match self.read_segment(Some(k)) {
            Ok(Some(next)) => {
                if next.raw == (k.wrapping_add(1) & 0xFFFF_FFFF) as u32 {
                    self.queue.push_back(Pending::Gate(next));
                    self.last_gate = k + 1;
                    self.syncs += 1;
                } else {
                    self.end = Some(LogEnd::Jump {
                        after: k,
                        next: next.raw as u64,
                        place: next.place.to_string(),
                    });
                    self.reading_done = true;
                }
            }
            Ok(None) => {
                self.end = Some(LogEnd::Complete);
                self.reading_done = true;
            }
            Err(e) => {
                self.error = Some(e);
                self.reading_done = true;
            }
        }
    }

    /// An undecodable controller frame: skipped and counted when lenient, else an error.
    fn bad_frame(&mut self, place: Place, what: String) -> Result<(), ReplayError> {
        if self.src.lenient() {
            self.bad_frames += 1;
            self.last_bad_frame = Some(format!("{place}: {what}"));
            return Ok(());
        }
        Err(ReplayError::BadFrame {
            name: self.src.name().to_owned(),
            place,
            what,
        })
    }

    /// Where the first gate is (the end of the current cycle's entries).
    fn first_gate(&self) -> Option<usize> {
        self.queue.iter().position(|p| matches!(p, Pending::Gate(_)))
    }

    /// The end of the current cycle (the loop is about to start the next
    /// one, or has ended): logged TorqueCmds of it the loop did not answer
    /// count as missing; logged ControllerCmds are dropped; received frames
    /// stay queued, in order, ahead of the next cycle's.
    fn close_cycle(&mut self) {
        let end = self.first_gate().unwrap_or(self.queue.len());
        let (mut i, mut missing) = (0, 0);
        self.queue.retain(|p| {
            let before = i < end;
            i += 1;
            match p {
                _ if !before => true,
                Pending::Rx { .. } | Pending::Gate(_) => true,
                Pending::Torque { .. } => {
                    missing += 1;
                    false
                }
                Pending::Cmd { .. } => false,
            }
        });
        if let Some(k) = self.cycle
            && missing > 0
        {
            self.cmp.missing_in_replay += missing;
            self.cmp.first_missing_in_replay.get_or_insert(k);
        }
    }

    /// The loop sent `Sync(k)`: release cycle k.
    fn sync_sent(&mut self) {
        self.close_cycle();
        let Some(g) = self.first_gate() else {
            // Past the end of the log (the loop was told to stop).
            self.stop.store(true, Ordering::Release);
            return;
        };
        if let Some(Pending::Gate(s)) = self.queue.remove(g) {
            self.now = s.t;
        }
        let k = self.cycle.map_or(0, |c| c + 1);
        self.cycle = Some(k);
        if self.last_gate == k {
            // Not read ahead (the loop sent no TorqueCmd last cycle): read now.
            self.read_ahead();
        }
        if self.first_gate().is_none() {
            // No cycle after this one: end the run after it.
            self.stop.store(true, Ordering::Release);
        }
    }

    /// The loop sent `TorqueCmd(k)`: pair it with the logged one, then read
    /// the next cycle ahead.
    fn torque_sent(&mut self, frame: &Frame) {
        let (Some(k), Ok(replayed)) = (self.cycle, TorqueValue::of(frame)) else {
            return;
        };
        let end = self.first_gate().unwrap_or(self.queue.len());
        let logged = self
            .queue
            .iter()
            .take(end)
            .position(|p| matches!(p, Pending::Torque { .. }));
        match logged.and_then(|i| self.queue.remove(i)) {
            Some(Pending::Torque { t, cmd }) => {
                self.now = t;
                self.cmp.compare(k, &replayed, &cmd, self.tolerance);
            }
            _ if end == self.queue.len() && self.reading_done && self.end == Some(LogEnd::Complete) => {
                // The log ends inside this cycle, before its TorqueCmd.
                self.cmp.cut_off_cycle = Some(k);
            }
            _ => {
                self.cmp.missing_in_log += 1;
                self.cmp.first_missing_in_log.get_or_insert(k);
            }
        }
        if self.last_gate == k + 1 {
            self.read_ahead();
        }
    }

    /// The loop sent a ControllerCmd: accepted, ignored (the logged one of
    /// this cycle is passed so that `now` follows the log).
    fn command_sent(&mut self) {
        let end = self.first_gate().unwrap_or(self.queue.len());
        let logged = self
            .queue
            .iter()
            .take(end)
            .position(|p| matches!(p, Pending::Cmd { .. }));
        if let Some(Pending::Cmd { t }) = logged.and_then(|i| self.queue.remove(i)) {
            self.now = t;
        }
    }

    /// After the run: close the last cycle, count the logged cycles the loop
    /// never reached, and report. A read error met during the run (or while
    /// counting) is returned as the error.
    pub fn finish(mut self) -> Result<BusReport, ReplayError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.close_cycle();
        // The loop may have ended before the log did: read on to count what
        // it left, in constant memory.
        while !self.reading_done {
            self.queue.clear();
            self.read_ahead();
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let started = self.cycle.map_or(0, |c| c + 1);
        let skipped = self.src.skipped() + self.bad_frames;
        let last_skipped = self.last_bad_frame.clone().or_else(|| self.src.last_skipped());
        Ok(BusReport {
            comparison: self.cmp,
            cycles_logged: self.syncs,
            cycles_not_replayed: self.syncs.saturating_sub(started),
            end: self.end.unwrap_or(LogEnd::Complete),
            skipped,
            last_skipped,
            pre_roll_dropped: self.pre_roll_dropped,
            truncation: self.src.truncation(),
            iface: self.iface.clone(),
            frames: self.frames,
        })
    }
}

impl Bus for ReplayBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if frame.kind != FrameKind::Data || frame.extended {
            return Ok(());
        }
        match frame.id {
            SYNC_ID => self.sync_sent(),
            TORQUE_CMD_ID => self.torque_sent(frame),
            CONTROLLER_CMD_ID => self.command_sent(),
            _ => {}
        }
        Ok(())
    }

    /// The next released frame, at once; `Ok(None)` when the loop must send
    /// first (its TorqueCmd, or the next Sync). Never waits.
    fn recv(&mut self, _timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        loop {
            match self.queue.front() {
                None | Some(Pending::Torque { .. }) | Some(Pending::Gate(_)) => return Ok(None),
                // A logged ControllerCmd the loop has not sent (yet): no gate.
                Some(Pending::Cmd { .. }) => {
                    self.queue.pop_front();
                }
                Some(&Pending::Rx { t, frame }) => {
                    self.queue.pop_front();
                    self.now = t;
                    if frame.kind == FrameKind::Error {
                        return Err(BusError::from_error_frame(&self.name, &frame));
                    }
                    return Ok(Some(TimedFrame { t, frame }));
                }
            }
        }
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn now(&self) -> Timestamp {
        self.now
    }
}

/// What `srx-controller replay` was asked to do.
#[derive(Clone, Debug)]
pub struct ReplayOptions {
    /// The recorded run (candump log or our MCAP).
    pub log: PathBuf,
    /// The experiment file: the law and limits to replay with.
    pub experiment: PathBuf,
    /// Largest allowed deviation per joint and cycle [N m].
    pub tolerance_nm: f64,
    /// Write the summary, figures and the replayed recording here.
    pub out: Option<PathBuf>,
    /// Skip and count bad lines, messages and frames; accept a truncated MCAP.
    pub lenient: bool,
}

impl ReplayOptions {
    /// Replay `log` with `experiment` at the default tolerance, strict, no output.
    pub fn new(log: impl Into<PathBuf>, experiment: impl Into<PathBuf>) -> Self {
        ReplayOptions {
            log: log.into(),
            experiment: experiment.into(),
            tolerance_nm: DEFAULT_TOLERANCE_NM,
            out: None,
            lenient: false,
        }
    }
}

/// The result of a replay.
#[derive(Clone, Debug, Serialize)]
pub struct ReplayReport {
    /// The log.
    pub log: String,
    /// "candump" or "mcap".
    pub format: &'static str,
    /// The experiment file.
    pub experiment: String,
    /// The tolerance [N m].
    pub tolerance_nm: f64,
    /// Cycles in the log (its Sync frames, up to a jump).
    pub cycles_logged: u64,
    /// Cycles the replayed loop ran.
    pub cycles_replayed: u64,
    /// Logged cycles the replayed loop never reached.
    pub cycles_not_replayed: u64,
    /// The torques compared.
    pub comparison: Comparison,
    /// How the log ended.
    pub log_end: LogEnd,
    /// How the replayed run ended ("completed", "stopped" at the end of the
    /// log, or the fault).
    pub outcome: String,
    /// The replayed run's fault cycle.
    pub fault_cycle: Option<u64>,
    /// Skipped lines, messages and frames (lenient).
    pub skipped: u64,
    /// The last skip.
    pub last_skipped: Option<String>,
    /// Frames before the first Sync dropped to bound memory.
    pub pre_roll_dropped: u64,
    /// An MCAP file that ended early: the offset of the torn record.
    pub truncated_at: Option<u64>,
    /// Why the replay did not pass (empty: it passed).
    pub failures: Vec<String>,
    /// The demo-style summary (with an output folder).
    pub summary: Option<Summary>,
}

impl ReplayReport {
    /// Every logged cycle replayed and compared, within the tolerance, with
    /// the same `Enable` and no TorqueCmd missing on either side.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    fn judge(&mut self) {
        let c = &self.comparison;
        let mut f = Vec::new();
        let at = |k: Option<u64>| k.map_or(String::new(), |k| format!(" (first at cycle {k})"));
        if c.cycles_over_tolerance > 0 {
            f.push(format!(
                "{} cycles deviate by more than {} N m{}",
                c.cycles_over_tolerance,
                self.tolerance_nm,
                at(c.first_over_tolerance)
            ));
        }
        if c.enable_mismatches > 0 {
            f.push(format!(
                "Enable differs in {} cycles{}",
                c.enable_mismatches,
                at(c.first_enable_mismatch)
            ));
        }
        if c.missing_in_replay > 0 {
            f.push(format!(
                "{} logged TorqueCmds the replay did not send{}",
                c.missing_in_replay,
                at(c.first_missing_in_replay)
            ));
        }
        if c.missing_in_log > 0 {
            f.push(format!(
                "{} TorqueCmds the replay sent are not in the log{}",
                c.missing_in_log,
                at(c.first_missing_in_log)
            ));
        }
        if self.cycles_not_replayed > 0 {
            f.push(format!(
                "the replay ended ({}) {} cycles before the log did",
                self.outcome, self.cycles_not_replayed
            ));
        }
        if let LogEnd::Jump { after, next, place } = &self.log_end {
            f.push(format!(
                "the log's cycle numbers jump from {after} to {next} at {place} (a realtime overrun, a restart or a garbled line): a lockstep replay numbers every cycle, so it stopped there"
            ));
        }
        if c.cycles_compared == 0 {
            f.push("no TorqueCmd to compare (a dry-run recording?)".into());
        }
        self.failures = f;
    }
}

impl fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.comparison;
        writeln!(f, "replay of {} ({}) with {}", self.log, self.format, self.experiment)?;
        writeln!(
            f,
            "cycles: {} logged, {} replayed, {} compared; replayed run: {}",
            self.cycles_logged, self.cycles_replayed, c.cycles_compared, self.outcome
        )?;
        for (j, d) in c.joints.iter().enumerate() {
            match d.cycle {
                Some(k) => writeln!(
                    f,
                    "joint {}: max |tau_replayed - tau_logged| = {:.3} N m at cycle {k} (replayed {:.3}, logged {:.3})",
                    j + 1,
                    d.max_nm,
                    d.replayed_nm,
                    d.logged_nm
                )?,
                None => writeln!(f, "joint {}: max |tau_replayed - tau_logged| = 0 N m", j + 1)?,
            }
        }
        if let Some(k) = c.cut_off_cycle {
            writeln!(f, "the log ends inside cycle {k}, before its TorqueCmd: not compared")?;
        }
        if self.skipped > 0 {
            writeln!(
                f,
                "skipped {} bad lines/messages/frames (last: {})",
                self.skipped,
                self.last_skipped.as_deref().unwrap_or("-")
            )?;
        }
        if let Some(o) = self.truncated_at {
            writeln!(
                f,
                "the MCAP file ends early at offset {o}: read every complete chunk before it"
            )?;
        }
        if self.pre_roll_dropped > 0 {
            writeln!(
                f,
                "dropped the {} oldest frames before the first Sync",
                self.pre_roll_dropped
            )?;
        }
        if self.passed() {
            write!(f, "result: OK, within {} N m", self.tolerance_nm)
        } else {
            write!(f, "result: FAILED: {}", self.failures.join("; "))
        }
    }
}

/// Replay a recorded run with an experiment's law and compare the torques
/// (see the [module docs](self)). `Err` when the replay cannot run or the log
/// cannot be read (strict mode); a deviation is a report that did not pass.
pub fn replay(opts: &ReplayOptions) -> Result<ReplayReport, ReplayError> {
    if !(opts.tolerance_nm.is_finite() && opts.tolerance_nm >= 0.0) {
        return Err(ReplayError::BadTolerance(opts.tolerance_nm));
    }
    if let Some(out) = &opts.out {
        check_out(out, &opts.log)?;
    }
    let started = Instant::now();
    let cfg = ControllerConfig::load(&opts.experiment)?;
    for w in &cfg.warnings {
        tracing::warn!("{w}");
    }
    let ctl = cfg.law()?;
    let src =
        LogReader::open_file(&opts.log, opts.lenient).map_err(|source| ReplayError::Log { source, cycle: None })?;
    let format = match src.format() {
        LogFormat::Candump => "candump",
        LogFormat::Mcap => "mcap",
    };
    let stop = Arc::new(AtomicBool::new(false));
    let mut bus = ReplayBus::new(src, opts.tolerance_nm, stop.clone())?;
    let iface = bus.iface().unwrap_or("replay").to_owned();
    let params = *ctl.params();
    let mut law: Box<dyn ControlLaw> = Box::new(PaperLaw::new(ctl));
    let mut loop_cfg = cfg.loop_config(ClockMode::Lockstep, false);
    // The replay bus never waits (a frame is there or the loop must send
    // first), so the loop's two wall-clock limits only matter if this machine
    // stalls: put them out of reach, so that what the replay computes never
    // depends on how fast or loaded the machine is. The safety machine's
    // limits in periods apply as configured.
    loop_cfg.lockstep_timeout = WALL_LIMIT;
    loop_cfg.ready_timeout = WALL_LIMIT;
    let limits = cfg.safety_limits();

    let (result, summary): (RunResult, Option<Summary>) = match &opts.out {
        None => {
            let mut sink = NullSink;
            (
                cycle::run(&mut bus, &mut *law, &mut sink, limits, &loop_cfg, &stop),
                None,
            )
        }
        Some(out) => {
            let sim_cfg = SimConfig::load(&opts.experiment)?;
            let (outputs, sink) =
                RunOutputs::start(&cfg, &params, &sim_cfg, out, &iface, Arc::new(Progress::default()))?;
            let mut sink: Box<dyn RecordSink> = Box::new(sink);
            let result = cycle::run(&mut bus, &mut *law, &mut *sink, limits, &loop_cfg, &stop);
            drop(sink);
            let name = cfg.experiment.name.clone();
            let summary = outputs.finish(&name, &result, started)?;
            (result, Some(summary))
        }
    };
    let b = bus.finish()?;
    let mut report = ReplayReport {
        log: opts.log.display().to_string(),
        format,
        experiment: opts.experiment.display().to_string(),
        tolerance_nm: opts.tolerance_nm,
        cycles_logged: b.cycles_logged,
        cycles_replayed: result.stats.cycles,
        cycles_not_replayed: b.cycles_not_replayed,
        comparison: b.comparison,
        log_end: b.end,
        outcome: demo::outcome_name(&result.outcome),
        fault_cycle: result.fault_cycle,
        skipped: b.skipped,
        last_skipped: b.last_skipped,
        pre_roll_dropped: b.pre_roll_dropped,
        truncated_at: b.truncation.map(|(o, _)| o),
        failures: Vec::new(),
        summary,
    };
    report.judge();
    if let Some(out) = &opts.out {
        let path = out.join(REPORT_FILE);
        let json = serde_json::to_string_pretty(&report).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        std::fs::write(&path, json + "\n").map_err(|source| ReplayError::Io { path, source })?;
    }
    Ok(report)
}

/// Refuse an output folder whose recording or report would overwrite `log`.
fn check_out(out: &Path, log: &Path) -> Result<(), ReplayError> {
    let Ok(log_abs) = std::fs::canonicalize(log) else {
        // A log that does not exist is reported when it is opened.
        return Ok(());
    };
    for file in [CANDUMP_FILE, MCAP_FILE, REPORT_FILE, "summary.json"] {
        if std::fs::canonicalize(out.join(file)).is_ok_and(|p| p == log_abs) {
            return Err(ReplayError::OutOverwritesLog {
                out: out.to_path_buf(),
                file,
                log: log.display().to_string(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_controller::wire;

    #[test]
    fn tau_step_is_the_dbc_factor() {
        let mut m = TorqueCmd::new(TorqueCmdEnable::On, 0.0, 0.0).unwrap();
        m.set_tau1_raw(1).unwrap();
        assert_eq!(m.tau1(), TAU_STEP_NM);
    }

    #[test]
    fn one_raw_step_is_within_the_default_tolerance_and_two_are_not() {
        assert!(!exceeds(TAU_STEP_NM, DEFAULT_TOLERANCE_NM));
        assert!(!exceeds(1.0 * 0.001, 1e-3));
        assert!(exceeds(2.0 * TAU_STEP_NM, DEFAULT_TOLERANCE_NM));
        assert!(exceeds(TAU_STEP_NM, 0.0));
        assert!(!exceeds(0.0, 0.0));
    }

    fn log(lines: &[String]) -> LogReader {
        let text = lines.join("\n") + "\n";
        LogReader::from_reader("t.log", Box::new(io::Cursor::new(text.into_bytes())), false, None).unwrap()
    }

    fn line(t_ms: u64, f: &Frame) -> String {
        let hex: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
        format!("({}.{:06}) can0 {:03X}#{hex}", t_ms / 1000, (t_ms % 1000) * 1000, f.id)
    }

    #[test]
    fn the_bus_releases_frames_by_phase_and_compares_torque() {
        let status = wire::ecu_status(wire::EcuState::Ready, 0, 1);
        let lines = vec![
            line(0, &status),
            line(0, &wire::sync(0)),
            line(0, &wire::joint_state(0, [0.1, 0.2]).unwrap()),
            line(0, &wire::torque_cmd(0, true, [1.0, -2.0]).unwrap()),
            line(0, &status),
            line(2, &wire::sync(1)),
            line(2, &wire::torque_cmd(1, true, [1.0, -2.0]).unwrap()),
        ];
        let stop = Arc::new(AtomicBool::new(false));
        let mut bus = ReplayBus::new(log(&lines), DEFAULT_TOLERANCE_NM, stop.clone()).unwrap();
        // Before Sync(0): the pre-roll.
        assert_eq!(bus.recv(Duration::ZERO).unwrap().unwrap().frame, status);
        assert!(bus.recv(Duration::ZERO).unwrap().is_none());
        bus.send(&wire::sync(0)).unwrap();
        assert_eq!(
            bus.recv(Duration::ZERO).unwrap().unwrap().frame.id,
            wire::JOINT_STATE_ID
        );
        // The status after the logged TorqueCmd waits for ours.
        assert!(bus.recv(Duration::ZERO).unwrap().is_none());
        bus.send(&wire::torque_cmd(0, true, [1.0, -2.003]).unwrap()).unwrap();
        assert_eq!(bus.recv(Duration::ZERO).unwrap().unwrap().frame, status);
        assert!(!stop.load(Ordering::Acquire));
        bus.send(&wire::sync(1)).unwrap();
        // No cycle after 1: the loop is told to stop.
        assert!(stop.load(Ordering::Acquire));
        bus.send(&wire::torque_cmd(1, false, [0.0, 0.0]).unwrap()).unwrap();
        let r = bus.finish().unwrap();
        let c = &r.comparison;
        assert_eq!(c.cycles_compared, 2);
        assert_eq!(c.joints[0].max_nm, 1.0);
        assert_eq!(c.joints[0].cycle, Some(1));
        assert!((c.joints[1].max_nm - 2.0).abs() < 1e-12);
        assert_eq!(c.cycles_over_tolerance, 2);
        assert_eq!(c.first_over_tolerance, Some(0));
        assert_eq!(c.enable_mismatches, 1);
        assert_eq!(r.cycles_logged, 2);
        assert_eq!(r.cycles_not_replayed, 0);
    }

    #[test]
    fn logs_without_sync_or_starting_mid_run_are_refused() {
        let status = wire::ecu_status(wire::EcuState::Ready, 0, 1);
        let stop = Arc::new(AtomicBool::new(false));
        let e = ReplayBus::new(log(&[line(0, &status)]), 1e-3, stop.clone())
            .err()
            .unwrap();
        assert!(matches!(e, ReplayError::NoSync { frames: 1, .. }), "{e}");
        let e = ReplayBus::new(log(&[line(0, &wire::sync(7))]), 1e-3, stop.clone())
            .err()
            .unwrap();
        assert!(
            e.to_string().contains("line 1") && e.to_string().contains("cycle 7"),
            "{e}"
        );
        let empty = LogReader::from_reader("e.log", Box::new(io::Cursor::new(Vec::new())), false, None).unwrap();
        let e = ReplayBus::new(empty, 1e-3, stop).err().unwrap();
        assert!(matches!(e, ReplayError::Empty { .. }), "{e}");
    }
}
