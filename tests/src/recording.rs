//! What `srx-controller run --record DIR` left in `DIR`, read back with the
//! driver's own readers: `bus.log` with [`CandumpReader`] (strict: a bad line is
//! an error) and `run.mcap` with [`McapReader`] (every message; how the file
//! ended: complete, or truncated at an offset).
//!
//! ```no_run
//! let rec = srx_tests::recording::Recording::read("target/tmp/run/rec".as_ref())?;
//! assert!(rec.mcap_complete());
//! println!("{} frames, {} states", rec.bus_log.len(), rec.states);
//! # Ok::<(), srx_tests::recording::RecordingError>(())
//! ```

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::{CandumpError, CandumpReader};
use srx_driver::log::mcap::{CAN_RAW_TOPIC, McapError, McapReader, ReadEnd, parse_frame_json};

pub use srx_controller::record::{CANDUMP_FILE, MCAP_FILE, STATE_TOPIC, STATS_TOPIC};

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A file could not be opened.
    #[error("{path}: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// `bus.log` has a bad line or could not be read.
    #[error("{path}: {source}")]
    Candump {
        /// The file.
        path: PathBuf,
        /// Why.
        source: CandumpError,
    },
    /// `run.mcap` could not be read.
    #[error("{path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// Why.
        source: McapError,
    },
    /// A message of `run.mcap` is not what its topic promises.
    #[error("{path}: {topic} message {index}: {reason}")]
    Message {
        /// The file.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// Its index among the file's messages.
        index: u64,
        /// What is wrong.
        reason: String,
    },
}

/// The loop's counters as the last `/controller/stats` message from the loop
/// has them (the recorder's own record, read back; a missing count is zero).
pub type LoopStats = srx_controller::record::StatsRecord;

/// A recording as read.
#[derive(Clone, Debug, Default)]
pub struct Recording {
    /// The frames of `bus.log`, in file order.
    pub bus_log: Vec<(Timestamp, Frame)>,
    /// The frames of `run.mcap`'s `/can/raw`, in file order.
    pub mcap_frames: Vec<(Timestamp, Frame)>,
    /// How the MCAP read ended.
    pub mcap_end: Option<ReadEnd>,
    /// Messages per topic in `run.mcap`.
    pub topics: BTreeMap<String, u64>,
    /// `/controller/state` messages (one per cycle).
    pub states: u64,
    /// Those messages' JSON (`srx.ControllerState`: t, cycle, q, x, x_valid, x_d,
    /// e, f, region_error, tau, force, region, safety, ...), in file order.
    pub state_json: Vec<serde_json::Value>,
    /// The last loop statistics in `/controller/stats`.
    pub loop_stats: Option<LoopStats>,
}

impl Recording {
    /// Reads `dir/bus.log` and `dir/run.mcap`.
    pub fn read(dir: &Path) -> Result<Recording, RecordingError> {
        let mut rec = Recording {
            bus_log: read_candump(&dir.join(CANDUMP_FILE))?,
            ..Recording::default()
        };
        let path = dir.join(MCAP_FILE);
        let mut reader = McapReader::open(&path).map_err(|source| RecordingError::Mcap {
            path: path.clone(),
            source,
        })?;
        for (index, m) in reader.by_ref().enumerate() {
            let m = m.map_err(|source| RecordingError::Mcap {
                path: path.clone(),
                source,
            })?;
            let topic = m.channel.topic.as_str();
            *rec.topics.entry(topic.to_string()).or_insert(0) += 1;
            let bad = |reason: String| RecordingError::Message {
                path: path.clone(),
                topic: topic.to_string(),
                index: index as u64,
                reason,
            };
            match topic {
                CAN_RAW_TOPIC => rec
                    .mcap_frames
                    .push((m.log_time, parse_frame_json(&m.data).map_err(|e| bad(e.to_string()))?)),
                STATE_TOPIC => {
                    rec.states += 1;
                    rec.state_json
                        .push(serde_json::from_slice(&m.data).map_err(|e| bad(e.to_string()))?);
                }
                STATS_TOPIC => {
                    let v: serde_json::Value = serde_json::from_slice(&m.data).map_err(|e| bad(e.to_string()))?;
                    if let Some(l) = v.get("loop") {
                        let mut stats =
                            serde_json::from_value::<LoopStats>(l.clone()).map_err(|e| bad(e.to_string()))?;
                        stats.t = m.log_time;
                        rec.loop_stats = Some(stats);
                    }
                }
                _ => {}
            }
        }
        rec.mcap_end = reader.end();
        Ok(rec)
    }

    /// Whether `run.mcap` was read to its closing magic.
    pub fn mcap_complete(&self) -> bool {
        self.mcap_end == Some(ReadEnd::Complete)
    }

    /// The frames of `bus.log`.
    pub fn frames(&self) -> impl Iterator<Item = &Frame> {
        self.bus_log.iter().map(|(_, f)| f)
    }
}

/// Reads a candump log strictly: every line must be a frame.
pub fn read_candump(path: &Path) -> Result<Vec<(Timestamp, Frame)>, RecordingError> {
    let file = File::open(path).map_err(|source| RecordingError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = CandumpReader::new(BufReader::new(file));
    let mut out = Vec::new();
    while let Some(r) = reader.next_record() {
        let r = r.map_err(|source| RecordingError::Candump {
            path: path.to_path_buf(),
            source,
        })?;
        out.push((r.t, r.frame));
    }
    Ok(out)
}
