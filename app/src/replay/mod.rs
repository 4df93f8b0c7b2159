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
//!   MCAP's `/can/raw` `dir` field: `tx` is the controller's; a BLF's Tx/Rx
//!   flag is the logging tool's, not the controller's, and is not used);
//!   else the id:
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
//!   as the [`BusError`](srx_driver::bus::BusError) a SocketCAN bus would return.
//! - **What is compared**: the `TorqueCmd(k)` the loop sends is paired with
//!   the logged `TorqueCmd(k)`; the deviation per joint is counted in raw
//!   steps of `Tau` (0.02 N m, [`TAU_STEP_NM`]), so a deterministic replay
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
//! The parts: [`bus`] (the [`ReplayBus`] that plays the recorded ECU side
//! to the real loop), [`compare`] (the torque comparison), [`report`]
//! ([`ReplayReport`], its text and `replay.json`); this module has the
//! entry point [`replay`], its options and its errors. The log is read by
//! the driver's one reader, [`srx_driver::log::read`].
//!
//! Limits: the loop's wall-clock limits (the lockstep collect timeout, the
//! ECU-ready timeout in wall time) are put out of reach, since the bus never
//! waits and the result must not depend on the machine's speed; a live run
//! that tripped one of them does not replay (the safety machine's limits in
//! periods do). The replay is open-loop: a changed law sees the recorded
//! sensor frames, not an arm that answers its torque, so it shows where the
//! law's answers differ, not the trajectory the change would give. The read
//! ahead allocates for MCAP messages (the reader's), never for candump lines.

pub mod bus;
pub mod compare;
pub mod report;

pub use bus::{BusReport, LogEnd, MAX_CYCLE_FRAMES, ReplayBus};
pub use compare::{Comparison, DEFAULT_TOLERANCE_NM, JointDeviation, TAU_STEP_NM, TorqueValue};
pub use report::{REPORT_FILE, ReplayReport};
/// Where a frame is in its log (the driver's log reader says).
pub use srx_driver::log::read::Place;

use crate::analysis::{self, Progress, Summary};
use crate::demo::{DemoError, RecordExtras, RunOutputs};
use crate::stop::StopRequest;
use srx_arm::experiment::ConfigError;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{self, ClockMode, ControlLaw, NullSink, RecordSink, RunResult};
use srx_controller::paper_law::PaperLaw;
use srx_controller::record::{CANDUMP_FILE, MCAP_FILE};
use srx_controller::wire::SYNC_ID;
use srx_driver::log::mcap::CAN_RAW_TOPIC;
use srx_driver::log::read::{LogError, LogReader};
use srx_driver::messages::DecodeError;
use srx_sim_ecu::SimConfig;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// The loop's wall-clock limits during a replay (see [`replay`]).
const WALL_LIMIT: Duration = Duration::from_secs(24 * 3600);

/// Why a replay could not run (or could not finish reading its log).
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The experiment file is not usable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The log cannot be opened or read: the message names the line or offset.
    #[error("{source}{}", hint(source, *.cycle, *.lenient))]
    Log {
        /// What the reader reported.
        #[source]
        source: LogError,
        /// The logged cycle being read when it happened (`None`: before the first Sync).
        cycle: Option<u64>,
        /// Whether the log was read with `--lenient` (then the error gets no hint to pass it).
        lenient: bool,
    },
    /// A controller frame (Sync, TorqueCmd) that does not decode.
    #[error("{name}: {place}: {what}; use --lenient to skip such frames")]
    BadFrame {
        /// The log.
        name: String,
        /// Where.
        place: Place,
        /// What is wrong.
        #[source]
        what: BadControllerFrame,
    },
    /// The log was recorded with an older protocol, which this controller
    /// cannot replay: 1.0 (its ControllerCmd and EcuStatus carry no E2E
    /// protection) or 2.0 (TorqueCmd without a MAC, the torque echo in a frame
    /// of its own).
    #[error(
        "{name}: {place}: this log was recorded with protocol {version} ({what}); the controller of this version speaks protocol 3.0 and cannot replay it: record the run again with this version, or replay it with the version that recorded it"
    )]
    OldProtocol {
        /// The log.
        name: String,
        /// Where.
        place: Place,
        /// The protocol version the log was recorded with.
        version: &'static str,
        /// What gave it away.
        what: &'static str,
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

/// A frame of the controller's in the log (by its id) that does not decode
/// as that message: the replay cannot tell its cycle or its torque.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BadControllerFrame {
    /// A `Sync` frame.
    #[error("Sync does not decode: {0}")]
    Sync(#[source] DecodeError),
    /// A `TorqueCmd` frame.
    #[error("TorqueCmd does not decode: {0}")]
    TorqueCmd(#[source] DecodeError),
}

fn hint(e: &LogError, cycle: Option<u64>, lenient_given: bool) -> String {
    let at = cycle.map_or(String::new(), |k| format!(" (while reading cycle {k})"));
    let lenient = match e {
        LogError::Candump {
            source: srx_driver::log::candump::CandumpError::Line { .. },
            ..
        }
        | LogError::Mcap { .. }
            if !lenient_given =>
        {
            "; --lenient skips bad lines and messages and counts them"
        }
        _ => "",
    };
    format!("{at}{lenient}")
}

/// What `srx-controller replay` was asked to do.
#[derive(Clone, Debug)]
pub struct ReplayOptions {
    /// The recorded run (candump log, our MCAP, or an ASC, BLF, TRC, python-can CSV or MF4 capture).
    pub log: PathBuf,
    /// The experiment file: the law and limits to replay with.
    pub experiment: PathBuf,
    /// Largest allowed deviation per joint and cycle [N m].
    pub tolerance_nm: f64,
    /// Write the summary, figures and the replayed recording here.
    pub out: Option<PathBuf>,
    /// Skip and count bad lines, messages and frames; accept a truncated MCAP.
    pub lenient: bool,
    /// The ECU fault code the live run acknowledged (its `--ack-fault`).
    pub ack_fault: Option<u8>,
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
            ack_fault: None,
        }
    }
}

/// Replay a recorded run with an experiment's law and compare the torques
/// (see the [module docs](self)). `Err` when the replay cannot run or the log
/// cannot be read (strict mode); a deviation is a report that did not pass.
pub fn replay(opts: &ReplayOptions) -> Result<ReplayReport, ReplayError> {
    replay_until(opts, &StopRequest::new())
}

/// [`replay`] that a signal may stop ([`StopRequest`]): the loop ends its
/// cycle, the replayed recording and summary are finished for the cycles
/// replayed, and the report's outcome is "stopped by signal".
pub fn replay_until(opts: &ReplayOptions, stop_request: &StopRequest) -> Result<ReplayReport, ReplayError> {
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
    let src = LogReader::open_file(&opts.log, opts.lenient).map_err(|source| ReplayError::Log {
        source,
        cycle: None,
        lenient: opts.lenient,
    })?;
    let format = src.format().short_name();
    // One flag for the loop: the bus sets it at the end of the log, a signal
    // through `stop_request` (which also says which signal it was).
    let stop: Arc<AtomicBool> = stop_request.flag().clone();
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
    // Offline, no arm: the replay confirms enabling itself, from the first
    // cycle, and acknowledges what the live run acknowledged (`ack_fault`).
    // The replayed loop still enables only when the logged EcuStatus says so.
    loop_cfg.confirmed = true;
    loop_cfg.ack_fault = opts.ack_fault;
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
            let (outputs, sink) = RunOutputs::start(
                &cfg,
                &params,
                &sim_cfg,
                out,
                &iface,
                Arc::new(Progress::default()),
                true,
                true,
                // The log's own stamps: its frames are recorded as they
                // were, the states at its first Sync + k T.
                RecordExtras {
                    live: None,
                    epoch: bus.start(),
                    frames_absolute: true,
                },
            )?;
            let mut sink: Box<dyn RecordSink> = Box::new(sink);
            let result = cycle::run(&mut bus, &mut *law, &mut *sink, limits, &loop_cfg, &stop);
            drop(sink);
            let name = cfg.experiment.name.clone();
            let mut outputs = outputs;
            outputs.stopped_by = stop_request.signal_name();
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
        outcome: match stop_request.signal_name() {
            Some(_) if result.outcome == cycle::Outcome::Stopped => crate::stop::STOPPED_BY_SIGNAL.into(),
            _ => analysis::outcome_name(&result.outcome),
        },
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
        report.write_json(out)?;
    }
    Ok(report)
}

/// Refuse an output folder whose recording or report would overwrite `log`
/// (by device and inode: a hard link or symlink to the log counts too).
fn check_out(out: &Path, log: &Path) -> Result<(), ReplayError> {
    for file in [CANDUMP_FILE, MCAP_FILE, REPORT_FILE, "summary.json"] {
        if srx_driver::cli::same_file(&out.join(file), log) {
            return Err(ReplayError::OutOverwritesLog {
                out: out.to_path_buf(),
                file,
                log: log.display().to_string(),
            });
        }
    }
    Ok(())
}
