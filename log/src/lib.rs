//! # srx-log: CAN bus logs
//!
//! The formats, each as a streaming reader and writer, and the tools over
//! them that do not care which format a log is in. Start with [`read`] (any
//! log as one stream of records) and [`write`] (any format we write, by file
//! name).
//!
//! - [`candump`]: the `candump -L` text format of can-utils.
//! - [`mcap`]: our MCAP recordings (Foxglove-readable), the `/can/raw`
//!   channel of `srx.CanFrame` messages and any JSON channel.
//! - [`blf`]: Vector BLF, the binary logs of Vector's tools (CANoe,
//!   CANalyzer) and python-can: a streaming reader and a writer of its CAN
//!   objects.
//! - [`mf4`]: ASAM MDF 4 bus logging (python-can's and asammdf's MF4): a
//!   streaming reader of its CAN data, remote and error frame groups.
//! - [`read`]: a log of any of these formats, detected from its first bytes, as
//!   one stream of records (frame, time, direction where the log has it,
//!   place in the file). Every reader of a log goes through it: `srxcan
//!   decode`, `convert`, `stats`, `play`, and the controller's offline replay.
//! - [`play`]: playing a log onto buses on absolute deadlines, like
//!   can-utils' `canplayer`.
//! - [`text`]: the text formats of other tools, read as streams: Vector ASC
//!   ([`asc`], also written), PEAK TRC ([`trc`]) and python-can's CSV
//!   ([`pycsv`]); [`read`] detects them by their first line.
//! - [`write`]: one writer for every format we write, by file name, and a
//!   log cut into numbered files by size or time (`srxcan record`).
//! - [`decoded`]: the layout of the DBC-decoded messages in an MCAP file
//!   (`/can/decoded/<Message>`), shared by the recorder and `srxcan convert`.
//! - [`convert`]: a log to MCAP with raw and DBC-decoded channels;
//!   [`json`]: the JSON number and string writers it and `srxcan decode` use.
//! - [`stats`]: per-id count, rate, jitter, gaps, E2E errors and bus load of a log.
//! - `archive` (feature `parquet`): a log to a directory of Parquet files (raw
//!   frames, one typed table per message) for DuckDB, Spark or DataFusion.
//! - [`text_line`]: what the text formats' line parsers share;
//!   [`quote`]: file content made safe for a one-line error; `civil_time`:
//!   dates and Unix time both ways (ASC's date lines, BLF's `SYSTEMTIME`);
//!   `le_bytes`: bounds-checked little-endian numbers out of byte slices
//!   (BLF's objects, MF4's blocks and records).
//! - [`synthetic`]: the protocol's 1 kHz cycle made up (`srxcan gen-log`, the
//!   Parquet bench).

#![warn(missing_docs)]

#[cfg(feature = "parquet")]
pub mod archive;
mod civil_time;
pub mod convert;
pub mod json;
mod le_bytes;
pub mod quote;
pub mod stats;
pub mod synthetic;
pub mod text_line;

pub mod asc;
pub mod blf;
pub mod candump;
pub mod decoded;
pub mod mcap;
pub mod mf4;
pub mod play;
pub mod pycsv;
pub mod read;
mod source;
pub mod text;
pub mod trc;
pub mod write;
