//! MCAP recordings that Foxglove opens and plots, written and read as streams.
//!
//! - [`McapWriter`]: zstd-compressed chunks, JSON channels (schema encoding
//!   `jsonschema`, message encoding `json`), and the raw CAN channel
//!   [`CAN_RAW_TOPIC`] with schema [`CAN_FRAME_SCHEMA_NAME`]. A chunk is closed
//!   when it reaches [`McapWriterOptions::chunk_size`] bytes, when its messages
//!   span [`McapWriterOptions::max_chunk_span`] of recording time, and whenever
//!   the owner calls [`McapWriter::flush`] (the recorder does, at least once a
//!   second of wall time), so a crash loses at most the chunk being filled.
//! - [`McapReader`]: every message of a file, one chunk in memory at a time. On
//!   a file that ends early (a run that crashed) it yields every complete chunk
//!   and then reports where it stopped ([`ReadEnd::Truncated`]) instead of failing.
//! - [`McapFrameReader`]: the CAN frames of [`CAN_RAW_TOPIC`] as
//!   `(Timestamp, Frame)`, or with their direction and place as
//!   [`CanRawMessage`]s, so our recordings are a log source
//!   ([`crate::read`]).
//!
//! Every read error names the file offset of the record it happened in.
//!
//! The JSON of one raw frame (`srx.CanFrame`):
//! `{"t":1.5,"id":291,"extended":false,"kind":"data","dlc":2,"fd_flags":0,"dir":"rx","data":[1,2],"hex":"0102"}`.
//! `t` is the bus time in seconds (for plots; the exact nanoseconds are the
//! message's log time), `dlc` the number of data bytes (the requested length
//! for a remote frame), `dir` is `"rx"`, `"tx"` or absent.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use ::mcap::records::{MessageHeader, op};
use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde::Deserialize;

use srx_protocol::frame::{Frame, FrameError, FrameKind, Timestamp};

/// Topic of the raw CAN frame channel.
pub const CAN_RAW_TOPIC: &str = "/can/raw";
/// Schema name of a raw CAN frame.
pub const CAN_FRAME_SCHEMA_NAME: &str = "srx.CanFrame";
/// Schema encoding of every channel we write.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of every channel we write.
pub const MESSAGE_ENCODING: &str = "json";

/// JSON Schema of [`CAN_FRAME_SCHEMA_NAME`].
pub const CAN_FRAME_SCHEMA: &str = r#"{
  "title": "srx.CanFrame",
  "description": "One CAN frame as seen on the bus",
  "type": "object",
  "properties": {
    "t": { "type": "number", "description": "bus time [s]" },
    "id": { "type": "integer", "description": "identifier without flag bits" },
    "extended": { "type": "boolean", "description": "29-bit identifier" },
    "kind": { "type": "string", "enum": ["data", "remote", "error", "fd"] },
    "dlc": { "type": "integer", "description": "number of data bytes (requested length of a remote frame)" },
    "fd_flags": { "type": "integer", "description": "CAN FD flags: bit 0 BRS, bit 1 ESI" },
    "dir": { "type": "string", "enum": ["rx", "tx"], "description": "received or sent by the recording process" },
    "data": { "type": "array", "items": { "type": "integer", "minimum": 0, "maximum": 255 } },
    "hex": { "type": "string", "description": "data as hex digits" }
  },
  "required": ["t", "id", "extended", "kind", "dlc", "data", "hex"]
}"#;

/// Largest record the reader loads (a chunk is one record), and the largest
/// decompressed size of a chunk it accepts.
pub const RECORD_LENGTH_LIMIT: usize = 256 * 1024 * 1024;
/// Most bytes handed to the sans-io reader per read.
const READ_STEP: usize = 64 * 1024;
/// Bytes of the MCAP magic at the start and the end of a file.
const MAGIC_LEN: u64 = 8;
/// Opcode (1 byte) and length (8 bytes) in front of every record.
const RECORD_PREFIX: u64 = 9;

/// Errors of MCAP writing and reading. Read errors name the file offset.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The output file could not be created.
    #[error("{}: cannot create the MCAP file: {source}", path.display())]
    Create {
        /// The MCAP file that was to be created.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
    /// The input file could not be opened.
    #[error("{}: cannot open the MCAP file: {source}", path.display())]
    Open {
        /// The MCAP file that was to be read.
        path: PathBuf,
        /// What the OS said.
        source: io::Error,
    },
    /// Writing failed (disk full, closed pipe, ...).
    #[error("writing MCAP failed: {}", write_cause(.0))]
    Write(#[source] ::mcap::McapError),
    /// The bytes handed to a JSON channel are not one JSON value.
    #[error("message for {topic} is not valid JSON: {source}")]
    NotJson {
        /// Topic of the channel the message was for.
        topic: String,
        /// Where and why the JSON parser rejected it.
        source: serde_json::Error,
    },
    /// A channel id that this writer did not hand out.
    #[error("channel {0} was not added to this MCAP writer")]
    UnknownChannel(u16),
    /// Reading the underlying file failed.
    #[error("reading MCAP at offset {offset}: {source}")]
    Io {
        /// File offset \[bytes\] at which the read was attempted.
        offset: u64,
        /// What the OS said.
        source: io::Error,
    },
    /// The file or a record in it is malformed (or a chunk's CRC is wrong).
    /// (The parser's words are quoted: they may carry bytes of the file.)
    #[error("malformed MCAP record at offset {offset}: {}", crate::quote::quote(&.source.to_string()))]
    Malformed {
        /// File offset \[bytes\] of the malformed record.
        offset: u64,
        /// What the MCAP parser found wrong.
        source: ::mcap::McapError,
    },
    /// A record's fields do not fit in it, or are not what MCAP allows.
    #[error("malformed MCAP record (opcode {opcode:#04x}) at offset {offset}: {what}")]
    BadRecord {
        /// File offset \[bytes\] of the record.
        offset: u64,
        /// The record's MCAP opcode (its type).
        opcode: u8,
        /// Which field is wrong, and how.
        what: &'static str,
    },
    /// A message refers to a channel that was never defined.
    #[error("message in the record at offset {offset} refers to unknown channel {channel}")]
    MissingChannel {
        /// File offset \[bytes\] of the record that holds the message.
        offset: u64,
        /// The channel id the message names.
        channel: u16,
    },
    /// A `/can/raw` message that is not a valid `srx.CanFrame`.
    #[error(
        "{CAN_RAW_TOPIC} message {sequence} in the record at offset {offset} is not a valid {CAN_FRAME_SCHEMA_NAME}: {}",
        crate::quote::quote(&reason.to_string())
    )]
    BadFrame {
        /// File offset \[bytes\] of the record that holds the message.
        offset: u64,
        /// The message's sequence number in its channel.
        sequence: u32,
        /// Why it is not a valid frame (JSON error or a field out of range).
        reason: FrameJsonError,
    },
}

/// Why a `srx.CanFrame` JSON message is not a frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameJsonError {
    /// Not JSON of the `srx.CanFrame` schema (serde's words, position included).
    #[error("{0}")]
    Json(String),
    /// A `hex` field with an odd number of digits.
    #[error("hex {0:?} has an odd number of digits")]
    OddHex(String),
    /// A `hex` field with a character that is not a hex digit.
    #[error("hex {0:?} is not hex digits")]
    NotHex(String),
    /// A `kind` other than data, remote, error and fd.
    #[error("unknown kind {0:?} (data, remote, error, fd)")]
    UnknownKind(String),
    /// The fields do not make a frame (id too large, too many bytes, ...).
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// A `dlc` that is not the number of data bytes.
    #[error("dlc {dlc} but {len} data bytes")]
    DlcMismatch {
        /// The `dlc` field.
        dlc: usize,
        /// The data bytes given.
        len: usize,
    },
}

/// The OS's own words for a failed MCAP write (`No space left on device`):
/// the mcap crate's `Io` says only "I/O error from writing".
fn write_cause(e: &::mcap::McapError) -> String {
    match e {
        ::mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

/// Whether a frame was received or sent by the process that recorded it
/// (`"rx"` / `"tx"` in the `dir` field of an `srx.CanFrame`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameDir {
    /// Received from the bus.
    Rx,
    /// Sent to the bus.
    Tx,
}

impl FrameDir {
    /// `"rx"` or `"tx"`.
    pub fn as_str(self) -> &'static str {
        match self {
            FrameDir::Rx => "rx",
            FrameDir::Tx => "tx",
        }
    }
}

/// A channel of an [`McapWriter`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ChannelId(pub u16);

/// Settings of an [`McapWriter`].
#[derive(Clone, Debug)]
pub struct McapWriterOptions {
    /// Close a chunk once its uncompressed size passes this many bytes.
    pub chunk_size: u64,
    /// Close a chunk once its messages span this much recording (log) time \[ns\];
    /// `None`: by size and [`McapWriter::flush`] only.
    pub max_chunk_span: Option<u64>,
    /// zstd level (0: the library's default, 1 fastest .. 19).
    pub compression_level: u32,
    /// The MCAP header's profile field (empty for none).
    pub profile: String,
}

impl Default for McapWriterOptions {
    fn default() -> Self {
        McapWriterOptions {
            chunk_size: 1024 * 1024,
            max_chunk_span: Some(1_000_000_000),
            compression_level: 3,
            profile: String::new(),
        }
    }
}

/// What a finished writer wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct McapStats {
    /// Messages on all channels.
    pub messages: u64,
    /// Messages on [`CAN_RAW_TOPIC`].
    pub frames: u64,
    /// Chunks.
    pub chunks: u32,
    /// Channels.
    pub channels: u32,
}

/// A streaming MCAP writer (see the [module docs](self)).
///
/// Call [`finish`](Self::finish) at the end: it writes the summary and reports
/// errors. Dropping an unfinished writer still finishes the file, ignoring errors.
pub struct McapWriter<W: Write + Seek> {
    inner: ::mcap::Writer<W>,
    options: McapWriterOptions,
    /// Topic and next sequence number per channel, indexed by channel id.
    channels: HashMap<u16, (String, u32)>,
    can_channel: Option<u16>,
    /// Log time of the first message of the open chunk.
    chunk_start: Option<u64>,
    /// Reused buffer for the JSON of one frame.
    scratch: Vec<u8>,
    frames: u64,
    /// Sees every channel added and every message written.
    tap: Option<Box<dyn McapTap>>,
}

/// Sees every channel an [`McapWriter`] adds and every message it writes, as
/// it writes them: how a second sink (a live viewer) gets exactly what the
/// file gets. Called on the writer's thread; it must not block.
pub trait McapTap: Send {
    /// A channel was added (once per channel).
    fn channel(&mut self, id: ChannelId, topic: &str, schema_name: &str, schema: &str);
    /// A message was written to channel `id` at log time `t`.
    fn message(&mut self, id: ChannelId, t: Timestamp, json: &[u8]);
}

impl McapWriter<BufWriter<File>> {
    /// Creates (or truncates) `path` and starts an MCAP file in it.
    pub fn create(path: impl AsRef<Path>, options: McapWriterOptions) -> Result<Self, McapError> {
        let path = path.as_ref();
        let file = File::create(path).map_err(|source| McapError::Create {
            path: path.to_owned(),
            source,
        })?;
        Self::new(BufWriter::with_capacity(64 * 1024, file), options)
    }
}

impl<W: Write + Seek> McapWriter<W> {
    /// Starts an MCAP file in `w`.
    pub fn new(w: W, options: McapWriterOptions) -> Result<Self, McapError> {
        let inner = ::mcap::WriteOptions::new()
            .compression(Some(::mcap::Compression::Zstd))
            .compression_level(options.compression_level)
            // One thread: the machine's cores belong to the control loop.
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size))
            // Assemble each chunk in memory and write it whole: a crash then
            // leaves complete chunks and at most one torn record at the end.
            .disable_seeking(true)
            .profile(options.profile.clone())
            .library(concat!("srx-driver/", env!("CARGO_PKG_VERSION")))
            .create(w)
            .map_err(McapError::Write)?;
        Ok(McapWriter {
            inner,
            options,
            channels: HashMap::new(),
            can_channel: None,
            chunk_start: None,
            scratch: Vec::with_capacity(256),
            frames: 0,
            tap: None,
        })
    }

    /// Hands every channel added from now on, and every message written, to
    /// `tap` as well (see [`McapTap`]).
    pub fn set_tap(&mut self, tap: Box<dyn McapTap>) {
        self.tap = Some(tap);
    }

    /// Adds a JSON channel on `topic` whose messages follow the JSON Schema
    /// `schema` named `schema_name`. Adding the same channel twice returns the same id.
    pub fn add_json_channel(&mut self, topic: &str, schema_name: &str, schema: &str) -> Result<ChannelId, McapError> {
        let schema_id = self
            .inner
            .add_schema(schema_name, SCHEMA_ENCODING, schema.as_bytes())
            .map_err(McapError::Write)?;
        let id = self
            .inner
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(McapError::Write)?;
        if let std::collections::hash_map::Entry::Vacant(e) = self.channels.entry(id) {
            e.insert((topic.to_owned(), 0));
            if let Some(tap) = self.tap.as_mut() {
                tap.channel(ChannelId(id), topic, schema_name, schema);
            }
        }
        Ok(ChannelId(id))
    }

    /// The raw CAN channel, added on first use.
    pub fn can_channel(&mut self) -> Result<ChannelId, McapError> {
        match self.can_channel {
            Some(id) => Ok(ChannelId(id)),
            None => {
                let id = self.add_json_channel(CAN_RAW_TOPIC, CAN_FRAME_SCHEMA_NAME, CAN_FRAME_SCHEMA)?;
                self.can_channel = Some(id.0);
                Ok(id)
            }
        }
    }

    /// Writes one message (already JSON, not checked: see
    /// [`write_json_checked`](Self::write_json_checked)) at log time `t`.
    pub fn write_json(&mut self, channel: ChannelId, t: Timestamp, json: &[u8]) -> Result<(), McapError> {
        let sequence = match self.channels.get_mut(&channel.0) {
            Some((_, seq)) => {
                let s = *seq;
                *seq = seq.wrapping_add(1);
                s
            }
            None => return Err(McapError::UnknownChannel(channel.0)),
        };
        let log_time = t.as_nanos();
        if let (Some(start), Some(span)) = (self.chunk_start, self.options.max_chunk_span)
            && log_time.saturating_sub(start) >= span
        {
            self.flush()?;
        }
        if self.chunk_start.is_none() {
            self.chunk_start = Some(log_time);
        }
        let header = MessageHeader {
            channel_id: channel.0,
            sequence,
            log_time,
            publish_time: log_time,
        };
        self.inner
            .write_to_known_channel(&header, json)
            .map_err(McapError::Write)?;
        if let Some(tap) = self.tap.as_mut() {
            tap.message(channel, t, json);
        }
        Ok(())
    }

    /// Like [`write_json`](Self::write_json), but refuses bytes that are not JSON.
    pub fn write_json_checked(&mut self, channel: ChannelId, t: Timestamp, json: &[u8]) -> Result<(), McapError> {
        if let Err(source) = serde_json::from_slice::<serde::de::IgnoredAny>(json) {
            let topic = self
                .channels
                .get(&channel.0)
                .map(|(t, _)| t.clone())
                .unwrap_or_default();
            return Err(McapError::NotJson { topic, source });
        }
        self.write_json(channel, t, json)
    }

    /// Serialises `value` as JSON and writes it.
    pub fn write_serialize<T: serde::Serialize>(
        &mut self,
        channel: ChannelId,
        t: Timestamp,
        value: &T,
    ) -> Result<(), McapError> {
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        let r = match serde_json::to_writer(&mut buf, value) {
            Ok(()) => self.write_json(channel, t, &buf),
            Err(source) => Err(McapError::NotJson {
                topic: self
                    .channels
                    .get(&channel.0)
                    .map(|(t, _)| t.clone())
                    .unwrap_or_default(),
                source,
            }),
        };
        self.scratch = buf;
        r
    }

    /// Writes a frame seen (or sent) at `t` to [`CAN_RAW_TOPIC`].
    pub fn write_frame(&mut self, t: Timestamp, frame: &Frame, dir: Option<FrameDir>) -> Result<(), McapError> {
        let channel = self.can_channel()?;
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        frame_json(&mut buf, t, frame, dir);
        let r = self.write_json(channel, t, &buf);
        self.scratch = buf;
        if r.is_ok() {
            self.frames += 1;
        }
        r
    }

    /// Closes the open chunk (if any) and flushes the output, so that
    /// everything written so far survives a crash.
    pub fn flush(&mut self) -> Result<(), McapError> {
        self.chunk_start = None;
        self.inner.flush().map_err(McapError::Write)
    }

    /// Writes the last chunk, the summary and the footer, flushes the output
    /// and returns what was written.
    pub fn finish(mut self) -> Result<McapStats, McapError> {
        let summary = self.inner.finish().map_err(McapError::Write)?;
        let stats = summary.stats.unwrap_or_default();
        let out = McapStats {
            messages: stats.message_count,
            frames: self.frames,
            chunks: stats.chunk_count,
            channels: stats.channel_count,
        };
        let mut w = self.inner.into_inner();
        w.flush().map_err(|e| McapError::Write(e.into()))?;
        Ok(out)
    }
}

/// The `srx.CanFrame` JSON of a frame, appended to `out` (no allocation once
/// `out` has grown to the size of a frame).
pub fn frame_json(out: &mut Vec<u8>, t: Timestamp, frame: &Frame, dir: Option<FrameDir>) {
    use crate::json::{push_6_digits, push_u64};
    const HEX: &[u8; 16] = b"0123456789abcdef";
    let kind: &[u8] = match frame.kind {
        FrameKind::Data => b"data",
        FrameKind::Remote => b"remote",
        FrameKind::Error => b"error",
        FrameKind::Fd => b"fd",
    };
    // The numbers from the JSON writer's digit tables, not `write!`: a
    // formatter call per number and byte was a third of a convert's
    // formatting time.
    let secs = t.as_nanos() / 1_000_000_000;
    let nanos = (t.as_nanos() % 1_000_000_000) as u32;
    out.extend_from_slice(b"{\"t\":");
    push_u64(out, secs);
    out.push(b'.');
    // Nine digits, zero-padded: three, then six.
    let millis = nanos / 1_000_000;
    out.extend_from_slice(&[
        b'0' + (millis / 100) as u8,
        b'0' + (millis / 10 % 10) as u8,
        b'0' + (millis % 10) as u8,
    ]);
    push_6_digits(out, nanos % 1_000_000);
    out.extend_from_slice(b",\"id\":");
    push_u64(out, frame.id as u64);
    out.extend_from_slice(if frame.extended {
        b",\"extended\":true,\"kind\":\""
    } else {
        b",\"extended\":false,\"kind\":\""
    });
    out.extend_from_slice(kind);
    out.extend_from_slice(b"\",\"dlc\":");
    push_u64(out, frame.len() as u64);
    out.extend_from_slice(b",\"fd_flags\":");
    push_u64(out, frame.fd_flags as u64);
    if let Some(d) = dir {
        out.extend_from_slice(b",\"dir\":\"");
        out.extend_from_slice(d.as_str().as_bytes());
        out.push(b'"');
    }
    out.extend_from_slice(b",\"data\":[");
    for (i, &b) in frame.data().iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        push_u64(out, b as u64);
    }
    out.extend_from_slice(b"],\"hex\":\"");
    for b in frame.data() {
        out.push(HEX[(b >> 4) as usize]);
        out.push(HEX[(b & 15) as usize]);
    }
    out.extend_from_slice(b"\"}");
}

/// A schema as read from a file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SchemaInfo {
    /// Schema id, unique in the file (never 0).
    pub id: u16,
    /// Schema name, e.g. [`CAN_FRAME_SCHEMA_NAME`].
    pub name: String,
    /// Schema encoding, e.g. `jsonschema`.
    pub encoding: String,
    /// The schema itself, in its encoding.
    pub data: Vec<u8>,
}

/// A channel as read from a file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id, unique in the file; messages refer to it.
    pub id: u16,
    /// Topic name, e.g. [`CAN_RAW_TOPIC`].
    pub topic: String,
    /// Encoding of the channel's messages, e.g. `json`.
    pub message_encoding: String,
    /// The channel's schema; `None` for schema id 0 (schemaless).
    pub schema: Option<Arc<SchemaInfo>>,
}

/// One message as read from a file.
#[derive(Clone, Debug)]
pub struct McapMessage {
    /// The channel the message was written on.
    pub channel: Arc<ChannelInfo>,
    /// Sequence number in its channel, as the writer set it.
    pub sequence: u32,
    /// Time the message was recorded (for our recordings: the bus time).
    pub log_time: Timestamp,
    /// Time the message was published (our writer sets it to the log time).
    pub publish_time: Timestamp,
    /// The message bytes, in the channel's message encoding.
    pub data: Vec<u8>,
    /// File offset of the record (the chunk, for chunked messages) it came from.
    pub offset: u64,
}

/// How a read ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadEnd {
    /// The whole file was read, up to the closing magic.
    Complete,
    /// The file ends inside the record that starts at `offset`, or right
    /// before it: every record before `offset` was read. `data_end_seen`:
    /// the data section was complete (only the summary is missing).
    Truncated {
        /// File offset \[bytes\] of the first record not read.
        offset: u64,
        /// Length of the file \[bytes\].
        file_len: u64,
        /// A Data End record was read before the file ended.
        data_end_seen: bool,
    },
}

/// Streams the messages of an MCAP file, one chunk in memory at a time (see
/// the [module docs](self)). Iterate; after the iterator returns `None`,
/// [`end`](Self::end) tells whether the file was complete.
///
/// Damaged input is an error, never a panic or an abort: every length a
/// record claims is checked against the bytes that are really there before
/// anything is sized by it, a chunk's CRC (when it has one) is checked before
/// any of its records is decoded, and its decompressed size must be at most
/// [`RECORD_LENGTH_LIMIT`]. Records this reader has no use for (indexes,
/// statistics, attachments, metadata) are skipped unparsed.
pub struct McapReader<R: Read> {
    src: R,
    reader: LinearReader,
    /// Offset of the next top-level record (bytes consumed by whole records).
    offset: u64,
    /// Bytes handed to the sans-io reader so far.
    fed: u64,
    pending: VecDeque<McapMessage>,
    catalog: Catalog,
    end: Option<ReadEnd>,
    data_end_seen: bool,
    failed: bool,
}

/// The schemas and channels seen so far.
#[derive(Default)]
struct Catalog {
    schemas: HashMap<u16, Arc<SchemaInfo>>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
}

impl McapReader<BufReader<File>> {
    /// Opens `path` for reading.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, McapError> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|source| McapError::Open {
            path: path.to_owned(),
            source,
        })?;
        Ok(Self::new(BufReader::with_capacity(64 * 1024, file)))
    }
}

impl<R: Read> McapReader<R> {
    /// Reads MCAP from `src`.
    pub fn new(src: R) -> Self {
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT);
        McapReader {
            src,
            reader: LinearReader::new_with_options(options),
            offset: MAGIC_LEN,
            fed: 0,
            pending: VecDeque::new(),
            catalog: Catalog::default(),
            end: None,
            data_end_seen: false,
            failed: false,
        }
    }

    /// How the read ended; `None` while messages remain or after an error.
    pub fn end(&self) -> Option<ReadEnd> {
        self.end
    }

    /// The channels seen so far, by id.
    pub fn channels(&self) -> &HashMap<u16, Arc<ChannelInfo>> {
        &self.catalog.channels
    }

    /// Reads top-level records until messages are pending or the file ends.
    fn fill(&mut self) -> Result<(), McapError> {
        while self.pending.is_empty() && self.end.is_none() {
            let event = match self.reader.next_event() {
                None => {
                    self.end = Some(ReadEnd::Complete);
                    return Ok(());
                }
                Some(e) => e,
            };
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    // The request is what a record's length field claims: hand
                    // over at most READ_STEP at a time, so that the buffer grows
                    // with the bytes that really arrive, not with a damaged length.
                    let buf = self.reader.insert(need.clamp(1, READ_STEP));
                    let n = loop {
                        match self.src.read(buf) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                            Err(source) => {
                                return Err(McapError::Io {
                                    offset: self.fed,
                                    source,
                                });
                            }
                        }
                    };
                    self.reader.notify_read(n);
                    self.fed += n as u64;
                }
                Ok(LinearReadEvent::Record { data, opcode }) => {
                    let at = self.offset;
                    self.offset = at + RECORD_PREFIX + data.len() as u64;
                    // A chunk yields all of its messages or none of them.
                    let mut out = Vec::new();
                    match opcode {
                        op::CHUNK => decode_chunk(data, at, &mut self.catalog, &mut out)?,
                        op::DATA_END => self.data_end_seen = true,
                        _ => self.catalog.record(opcode, data, at, &mut out)?,
                    }
                    self.pending.extend(out);
                }
                Err(::mcap::McapError::UnexpectedEof) => {
                    let offset = if self.fed < MAGIC_LEN { 0 } else { self.offset };
                    self.end = Some(ReadEnd::Truncated {
                        offset,
                        file_len: self.fed,
                        data_end_seen: self.data_end_seen,
                    });
                }
                Err(source) => {
                    let offset = match source {
                        ::mcap::McapError::BadMagic if self.fed <= MAGIC_LEN => 0,
                        _ => self.offset,
                    };
                    return Err(McapError::Malformed { offset, source });
                }
            }
        }
        Ok(())
    }
}

/// Decodes the records of the chunk whose body (everything after opcode and
/// length) is `body`, found at file offset `at`; messages go to `out`.
///
/// The chunk runs through its own sans-io reader with the chunk's CRC checked
/// before its first record, and with every length bounded by what the chunk
/// can hold: its compressed bytes (in memory) or its decompressed size (at
/// most [`RECORD_LENGTH_LIMIT`]). mcap's `ChunkReader` has no such bound and
/// reserves whatever a damaged record inside the chunk claims.
fn decode_chunk(body: &[u8], at: u64, catalog: &mut Catalog, out: &mut Vec<McapMessage>) -> Result<(), McapError> {
    let malformed = |source| McapError::Malformed { offset: at, source };
    let bad = |what| McapError::BadRecord {
        offset: at,
        opcode: op::CHUNK,
        what,
    };
    let mut f = Fields(body);
    let header = (|| {
        f.u64()?; // message start time
        f.u64()?; // message end time
        let uncompressed_size = f.u64()?;
        f.u32()?; // CRC of the decompressed records
        let compression = f.bytes_u32()?;
        let compressed_size = f.u64()?;
        Some((uncompressed_size, compression, compressed_size))
    })();
    let (uncompressed_size, compression, compressed_size) = header.ok_or(bad("the chunk header is cut short"))?;
    if !matches!(compression, b"" | b"zstd" | b"lz4") {
        let name = String::from_utf8_lossy(compression).into_owned();
        return Err(malformed(::mcap::McapError::UnsupportedCompression(name)));
    }
    let uncompressed = usize::try_from(uncompressed_size)
        .ok()
        .filter(|&n| n <= RECORD_LENGTH_LIMIT)
        .ok_or(malformed(::mcap::McapError::ChunkTooLarge(uncompressed_size)))?;
    // The chunk header, then exactly the compressed bytes: whatever follows
    // them in the record is not handed to the inner reader, so no record
    // inside the chunk can reach into it.
    let header_len = body.len() - f.0.len();
    let records_end = usize::try_from(compressed_size)
        .ok()
        .filter(|&n| n <= f.0.len())
        .map(|n| header_len + n)
        .ok_or(malformed(::mcap::McapError::BadChunkLength {
            header: compressed_size,
            available: f.0.len() as u64,
        }))?;
    let body = &body[..records_end];
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_prevalidate_chunk_crcs(true)
        .with_record_length_limit(uncompressed.max(body.len()));
    let mut reader = LinearReader::new_with_options(options);
    let prefix_bytes = chunk_prefix(body.len());
    let mut src = prefix_bytes.as_slice().chain(body);
    let mut left = prefix_bytes.len() + body.len();
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = reader.insert(need.max(1).min(left));
                let n = src.read(buf).map_err(|e| malformed(e.into()))?;
                left -= n;
                reader.notify_read(n);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => catalog.record(opcode, data, at, out)?,
            // The chunk's bytes are all there: its records overrun it.
            Err(::mcap::McapError::UnexpectedEof) => return Err(malformed(::mcap::McapError::UnexpectedEoc)),
            Err(source) => return Err(malformed(source)),
        }
    }
    Ok(())
}

/// Opcode and length of a chunk record whose body is `len` bytes.
fn chunk_prefix(len: usize) -> [u8; RECORD_PREFIX as usize] {
    let mut p = [0u8; RECORD_PREFIX as usize];
    p[0] = op::CHUNK;
    p[1..].copy_from_slice(&(len as u64).to_le_bytes());
    p
}

/// The fields of a record body, read front to back; `None` once a field
/// (or the length a string or byte array claims) runs past the end.
struct Fields<'a>(&'a [u8]);

impl<'a> Fields<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let (head, rest) = self.0.split_at_checked(n)?;
        self.0 = rest;
        Some(head)
    }
    fn u16(&mut self) -> Option<u16> {
        self.take(2)?.try_into().ok().map(u16::from_le_bytes)
    }
    fn u32(&mut self) -> Option<u32> {
        self.take(4)?.try_into().ok().map(u32::from_le_bytes)
    }
    fn u64(&mut self) -> Option<u64> {
        self.take(8)?.try_into().ok().map(u64::from_le_bytes)
    }
    /// Bytes prefixed by their u32 length.
    fn bytes_u32(&mut self) -> Option<&'a [u8]> {
        let n = usize::try_from(self.u32()?).ok()?;
        self.take(n)
    }
    /// A UTF-8 string prefixed by its u32 length (`Err` names the problem).
    fn string(&mut self, field: &'static str) -> Result<String, &'static str> {
        let b = self.bytes_u32().ok_or(field)?;
        std::str::from_utf8(b).map(str::to_owned).map_err(|_| field)
    }
}

impl Catalog {
    /// Takes in one record other than a chunk, from the record at file offset
    /// `at` (or the chunk there); messages go to `out`. Only schemas,
    /// channels and messages are parsed (by hand: every length is checked
    /// against the bytes of the record before anything is allocated).
    fn record(&mut self, opcode: u8, data: &[u8], at: u64, out: &mut Vec<McapMessage>) -> Result<(), McapError> {
        let bad = |what| McapError::BadRecord {
            offset: at,
            opcode,
            what,
        };
        let mut f = Fields(data);
        match opcode {
            op::SCHEMA => {
                let id = f.u16().ok_or(bad("the schema record is cut short"))?;
                let name = f.string("the schema name is cut short or not UTF-8").map_err(bad)?;
                let encoding = f.string("the schema encoding is cut short or not UTF-8").map_err(bad)?;
                let data = f.bytes_u32().ok_or(bad("the schema data is cut short"))?;
                self.schemas.insert(
                    id,
                    Arc::new(SchemaInfo {
                        id,
                        name,
                        encoding,
                        data: data.to_vec(),
                    }),
                );
            }
            op::CHANNEL => {
                let id = f.u16().ok_or(bad("the channel record is cut short"))?;
                let schema_id = f.u16().ok_or(bad("the channel record is cut short"))?;
                let topic = f.string("the channel topic is cut short or not UTF-8").map_err(bad)?;
                let message_encoding = f
                    .string("the channel's message encoding is cut short or not UTF-8")
                    .map_err(bad)?;
                // The metadata map is not used; its length must still fit.
                f.bytes_u32().ok_or(bad("the channel metadata is cut short"))?;
                let schema = if schema_id == 0 {
                    None
                } else {
                    match self.schemas.get(&schema_id) {
                        Some(s) => Some(s.clone()),
                        None => {
                            return Err(McapError::Malformed {
                                offset: at,
                                source: ::mcap::McapError::UnknownSchema(topic, schema_id),
                            });
                        }
                    }
                };
                self.channels.insert(
                    id,
                    Arc::new(ChannelInfo {
                        id,
                        topic,
                        message_encoding,
                        schema,
                    }),
                );
            }
            op::MESSAGE => {
                let header = (|| {
                    Some(MessageHeader {
                        channel_id: f.u16()?,
                        sequence: f.u32()?,
                        log_time: f.u64()?,
                        publish_time: f.u64()?,
                    })
                })()
                .ok_or(bad("the message header is cut short"))?;
                let channel = self
                    .channels
                    .get(&header.channel_id)
                    .cloned()
                    .ok_or(McapError::MissingChannel {
                        offset: at,
                        channel: header.channel_id,
                    })?;
                out.push(McapMessage {
                    channel,
                    sequence: header.sequence,
                    log_time: Timestamp(header.log_time),
                    publish_time: Timestamp(header.publish_time),
                    data: f.0.to_vec(),
                    offset: at,
                });
            }
            _ => {}
        }
        Ok(())
    }
}

impl<R: Read> Iterator for McapReader<R> {
    type Item = Result<McapMessage, McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        if let Err(e) = self.fill() {
            self.failed = true;
            return Some(Err(e));
        }
        self.pending.pop_front().map(Ok)
    }
}

/// The JSON of an `srx.CanFrame` as read back.
#[derive(Deserialize)]
struct CanFrameJson {
    id: u32,
    #[serde(default)]
    extended: bool,
    #[serde(default)]
    kind: Option<String>,
    #[serde(default)]
    dlc: Option<usize>,
    #[serde(default)]
    fd_flags: u8,
    #[serde(default)]
    dir: Option<FrameDir>,
    #[serde(default)]
    data: Option<Vec<u8>>,
    #[serde(default)]
    hex: Option<String>,
}

fn parse_hex(s: &str) -> Result<Vec<u8>, FrameJsonError> {
    if s.len() % 2 != 0 {
        return Err(FrameJsonError::OddHex(s.to_owned()));
    }
    (0..s.len())
        .step_by(2)
        .map(|i| {
            s.get(i..i + 2)
                .and_then(|d| u8::from_str_radix(d, 16).ok())
                .ok_or_else(|| FrameJsonError::NotHex(s.to_owned()))
        })
        .collect()
}

/// Decodes one `srx.CanFrame` JSON message (its `dir`, when it has one,
/// must be `"rx"` or `"tx"`; [`parse_can_frame_json`] returns it).
pub fn parse_frame_json(json: &[u8]) -> Result<Frame, FrameJsonError> {
    parse_can_frame_json(json).map(|(frame, _)| frame)
}

/// Decodes one `srx.CanFrame` JSON message: the frame and its recorded
/// direction (`None` where the message has no `dir`, as in a converted log).
pub fn parse_can_frame_json(json: &[u8]) -> Result<(Frame, Option<FrameDir>), FrameJsonError> {
    let j: CanFrameJson = serde_json::from_slice(json).map_err(|e| FrameJsonError::Json(e.to_string()))?;
    let data = match (j.data, j.hex) {
        (Some(d), _) => d,
        (None, Some(h)) => parse_hex(&h)?,
        (None, None) => Vec::new(),
    };
    let kind = j.kind.as_deref().unwrap_or("data");
    let frame = match kind {
        "data" if j.extended => Frame::new_extended(j.id, &data),
        "data" => Frame::new(j.id, &data),
        "remote" => Frame::new_remote(j.id, j.extended, j.dlc.unwrap_or(0)),
        "error" => Frame::new_error(j.id, &data),
        "fd" => Frame::new_fd(j.id, j.extended, j.fd_flags, &data),
        other => return Err(FrameJsonError::UnknownKind(other.to_owned())),
    }?;
    if kind != "remote"
        && let Some(dlc) = j.dlc
        && dlc != frame.len()
    {
        return Err(FrameJsonError::DlcMismatch { dlc, len: frame.len() });
    }
    Ok((frame, j.dir))
}

/// One [`CAN_RAW_TOPIC`] message as read back: the frame, its log time and
/// recorded direction, and where it is in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CanRawMessage {
    /// The message's log time.
    pub t: Timestamp,
    /// The frame.
    pub frame: Frame,
    /// Received or sent by the recording process; `None` where the message
    /// does not say (a converted candump log).
    pub dir: Option<FrameDir>,
    /// File offset of the record (the chunk, for chunked messages) it came from.
    pub offset: u64,
    /// The message's sequence number.
    pub sequence: u32,
}

/// The CAN frames of an MCAP file's [`CAN_RAW_TOPIC`] channel, in file order,
/// as `(Timestamp, Frame)` (the timestamp is the message's log time). A log
/// source for replay. Other channels are skipped.
pub struct McapFrameReader<R: Read> {
    inner: McapReader<R>,
}

impl McapFrameReader<BufReader<File>> {
    /// Opens `path` for reading.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, McapError> {
        Ok(McapFrameReader {
            inner: McapReader::open(path)?,
        })
    }
}

impl<R: Read> McapFrameReader<R> {
    /// Reads frames from MCAP in `src`.
    pub fn new(src: R) -> Self {
        McapFrameReader {
            inner: McapReader::new(src),
        }
    }

    /// How the read ended (see [`McapReader::end`]).
    pub fn end(&self) -> Option<ReadEnd> {
        self.inner.end()
    }

    /// The next [`CAN_RAW_TOPIC`] message with its direction and place;
    /// `None` at the end of the file and after a read error. A message that
    /// is not a valid `srx.CanFrame` is a [`McapError::BadFrame`], after
    /// which reading may go on.
    pub fn next_message(&mut self) -> Option<Result<CanRawMessage, McapError>> {
        loop {
            let m = match self.inner.next()? {
                Ok(m) => m,
                Err(e) => return Some(Err(e)),
            };
            if m.channel.topic != CAN_RAW_TOPIC {
                continue;
            }
            return Some(
                parse_can_frame_json(&m.data)
                    .map(|(frame, dir)| CanRawMessage {
                        t: m.log_time,
                        frame,
                        dir,
                        offset: m.offset,
                        sequence: m.sequence,
                    })
                    .map_err(|reason| McapError::BadFrame {
                        offset: m.offset,
                        sequence: m.sequence,
                        reason,
                    }),
            );
        }
    }
}

impl<R: Read> Iterator for McapFrameReader<R> {
    type Item = Result<(Timestamp, Frame), McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_message().map(|r| r.map(|m| (m.t, m.frame)))
    }
}
