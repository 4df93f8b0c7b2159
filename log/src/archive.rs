//! Parquet archives of bus logs: one directory per run, that any engine that
//! reads Parquet (DuckDB, Spark, DataFusion, pandas) can query across runs.
//!
//! [`ArchiveWriter`] streams frames into a directory:
//!
//! - `frames.parquet`: every frame of the log, raw ([`FRAMES_FILE`]): `t`,
//!   `iface`, `dir`, `id`, `extended`, `remote`, `error`, `fd`, `brs`, `esi`,
//!   `dlc`, `data`, and `message` (the DBC's name of the id, also for a
//!   remote frame or one of the wrong length; null when the DBC does not
//!   define the id, and for error frames);
//! - `<Message>.parquet`: the frames of one DBC message decoded with
//!   [`Database::decode`] (the decoder of `srxcan decode`): `t`, `iface`, then
//!   one column per signal in physical units and a `<Signal>_label` column
//!   ([`LABEL_SUFFIX`]) right after each signal that has a value table.
//!   Only messages that occur get a file. Frames of a known id with the wrong
//!   length, and remote and error frames, are in `frames.parquet` only.
//!
//! Column types ([`SignalColumn`]):
//!
//! - `t`: `TIMESTAMP(NANOS, isAdjustedToUTC=true)`, nanoseconds since the
//!   Unix epoch (UTC) as the log has them (a memory-bus run's simulated time
//!   counts from the epoch too);
//! - a signal whose physical value is always a whole number (integer raw
//!   value, whole factor and offset) is `INT64` (`UINT64` for a 64-bit
//!   unsigned raw value that `INT64` cannot hold); every other signal
//!   (scaled, or IEEE float) is `DOUBLE`, `raw * factor + offset` as
//!   [`SignalSpec::raw_to_physical`](srx_protocol::codec::SignalSpec::raw_to_physical)
//!   computes it (a float signal's NaN stays NaN);
//! - a multiplexed signal the switch does not select is null, with its label;
//!   a label is null when its value has none.
//!
//! Each file carries its units and origin in its key-value metadata:
//! `srx.t` (the time base), `srx.message` and `srx.can_id`, and `srx.units`
//! (a JSON object: signal to unit); each signal's Arrow field also has
//! `unit` and `comment` metadata.
//!
//! Memory is bounded whatever the log's length: each file buffers at most
//! [`BATCH_ROWS`] rows in Arrow builders, which go to its Parquet writer as
//! one batch; the writer closes a row group every [`ROW_GROUP_ROWS`] rows
//! (snappy-compressed column chunks), or earlier when its encoded row group
//! passes [`ROW_GROUP_BYTES`].

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{
    BinaryBuilder, BooleanBuilder, Float64Builder, Int64Builder, StringBuilder, TimestampNanosecondBuilder,
    UInt8Builder, UInt32Builder, UInt64Builder,
};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef, TimeUnit};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use crate::decoded::LABEL_SUFFIX;
use crate::mcap::FrameDir;
use srx_dbc::{Database, FrameDecodeError, Lookup, MessageDef, SignalDef};
use srx_protocol::codec::ValueType;
use srx_protocol::frame::{Frame, FrameKind, Timestamp};

/// The file of the raw frames in an archive directory.
pub const FRAMES_FILE: &str = "frames.parquet";
/// Rows a file buffers before they go to its Parquet writer.
pub const BATCH_ROWS: usize = 8192;
/// Rows of a full row group.
pub const ROW_GROUP_ROWS: usize = 65_536;
/// A row group is closed early when its encoded columns pass this size \[bytes\].
pub const ROW_GROUP_BYTES: usize = 32 << 20;
/// The time base of `t`, as written in each file's `srx.t` metadata.
pub const TIME_BASE: &str = "nanoseconds since the Unix epoch, UTC";

/// What went wrong writing an archive.
#[derive(Debug, thiserror::Error)]
pub enum ArchiveError {
    /// A file or the directory could not be created, read or removed.
    #[error("{path}: {what}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The output directory holds files and overwriting was not asked for.
    #[error("{path}: the directory is not empty; choose a new directory (one per run) or pass --overwrite")]
    NotEmpty {
        /// The directory.
        path: PathBuf,
    },
    /// The output path exists and is not a directory.
    #[error("{path}: exists and is not a directory; Parquet output is a directory, one file per message")]
    NotADirectory {
        /// The path.
        path: PathBuf,
    },
    /// A DBC message is named so that its file would be `frames.parquet`.
    #[error(
        "the DBC has a message named {name}, whose file would be the raw frames' {FRAMES_FILE}; rename the message"
    )]
    NameClash {
        /// The message name.
        name: String,
    },
    /// The Parquet writer failed (most often: the disk is full).
    #[error("{path}: cannot write Parquet: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The writer's error.
        #[source]
        source: parquet::errors::ParquetError,
    },
    /// Arrow refused a batch (a bug: the columns do not fit the schema).
    #[error("{path}: cannot build a batch: {source}")]
    Arrow {
        /// The file.
        path: PathBuf,
        /// Arrow's error.
        #[source]
        source: arrow_schema::ArrowError,
    },
    /// A time past what a signed 64-bit nanosecond count holds (year 2262).
    #[error("time {ns} ns is past 2262-04-11, the last time Parquet's nanosecond timestamps hold")]
    TimeOutOfRange {
        /// The time \[ns\].
        ns: u64,
    },
}

/// Makes `dir` ready for an archive: creates it (and its parents) if it is
/// missing; an existing directory must be empty, unless `overwrite`, which
/// removes the `*.parquet` files directly in it (a message missing from the
/// new log must not keep the old run's file) and leaves anything else.
pub fn prepare_dir(dir: &Path, overwrite: bool) -> Result<(), ArchiveError> {
    let io = |what, source| ArchiveError::Io {
        path: dir.to_path_buf(),
        what,
        source,
    };
    match std::fs::metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return std::fs::create_dir_all(dir).map_err(|e| io("cannot create the directory", e));
        }
        Err(e) => return Err(io("cannot read", e)),
        Ok(m) if !m.is_dir() => {
            return Err(ArchiveError::NotADirectory {
                path: dir.to_path_buf(),
            });
        }
        Ok(_) => {}
    }
    let entries: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| io("cannot list the directory", e))?
        .collect::<Result<_, _>>()
        .map_err(|e| io("cannot list the directory", e))?;
    if entries.is_empty() {
        return Ok(());
    }
    if !overwrite {
        return Err(ArchiveError::NotEmpty {
            path: dir.to_path_buf(),
        });
    }
    for e in entries {
        let p = e.path();
        let parquet = p.extension().is_some_and(|x| x == "parquet");
        if parquet && e.file_type().is_ok_and(|t| t.is_file() || t.is_symlink()) {
            std::fs::remove_file(&p).map_err(|err| ArchiveError::Io {
                path: p.clone(),
                what: "cannot remove the old file",
                source: err,
            })?;
        }
    }
    Ok(())
}

/// What an archive holds.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ArchiveStats {
    /// Frames in `frames.parquet`.
    pub frames: u64,
    /// Frames also written to their message's file.
    pub decoded: u64,
    /// Frames of ids the DBC does not define.
    pub unknown: u64,
    /// Frames of known ids with the wrong length (raw only).
    pub wrong_length: u64,
    /// Remote and error frames (raw only).
    pub not_data: u64,
    /// Per message file, in DBC order: the message name and its rows.
    pub messages: Vec<(String, u64)>,
    /// Row groups written, over all files.
    pub row_groups: u64,
}

/// How a signal is stored: its Parquet column type and how the physical
/// value is computed from the raw bits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SignalColumn {
    /// `INT64`: `raw * factor + offset` in integers (whole factor and
    /// offset, every value of the bits fits).
    Int {
        /// The whole factor.
        factor: i64,
        /// The whole offset.
        offset: i64,
    },
    /// `UINT64`: the raw bits of an unsigned signal (factor 1, offset 0)
    /// too wide for `INT64`.
    UInt,
    /// `DOUBLE`: the physical value as the decoder computes it.
    Float,
}

impl SignalColumn {
    /// The column of a signal (see the [module docs](self)).
    pub fn of(s: &SignalDef) -> SignalColumn {
        let spec = &s.spec;
        let whole = |x: f64| x.fract() == 0.0 && x.abs() < 9.0e18;
        if matches!(spec.value_type, ValueType::Float32 | ValueType::Float64)
            || !whole(spec.factor)
            || !whole(spec.offset)
        {
            return SignalColumn::Float;
        }
        let (factor, offset) = (spec.factor as i64, spec.offset as i64);
        let (lo, hi) = spec.raw_limits();
        let ends = [lo, hi].map(|r| {
            r.checked_mul(factor as i128)
                .and_then(|v| v.checked_add(offset as i128))
        });
        let fits = |v: Option<i128>| v.is_some_and(|v| i64::try_from(v).is_ok());
        if ends.iter().all(|&v| fits(v)) {
            SignalColumn::Int { factor, offset }
        } else if factor == 1 && offset == 0 && lo == 0 {
            SignalColumn::UInt
        } else {
            SignalColumn::Float
        }
    }

    fn data_type(self) -> DataType {
        match self {
            SignalColumn::Int { .. } => DataType::Int64,
            SignalColumn::UInt => DataType::UInt64,
            SignalColumn::Float => DataType::Float64,
        }
    }
}

fn time_type() -> DataType {
    DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into()))
}

fn field_meta(pairs: &[(&str, &str)]) -> HashMap<String, String> {
    pairs
        .iter()
        .filter(|(_, v)| !v.is_empty())
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// The Arrow schema of message `m`'s file (see the [module docs](self)).
pub fn message_schema(m: &MessageDef) -> Schema {
    let mut fields = vec![
        Field::new("t", time_type(), false).with_metadata(field_meta(&[("unit", TIME_BASE)])),
        Field::new("iface", DataType::Utf8, false),
    ];
    for s in &m.signals {
        let always = s.mux_switch.is_none();
        let comment = s.comment.as_deref().unwrap_or("");
        fields.push(
            Field::new(&s.name, SignalColumn::of(s).data_type(), !always)
                .with_metadata(field_meta(&[("unit", &s.unit), ("comment", comment)])),
        );
        if !s.values.is_empty() {
            fields.push(Field::new(format!("{}{LABEL_SUFFIX}", s.name), DataType::Utf8, true));
        }
    }
    Schema::new(fields)
}

/// The Arrow schema of `frames.parquet` (see the [module docs](self)).
pub fn frames_schema() -> Schema {
    let flag = |name: &str| Field::new(name, DataType::Boolean, false);
    Schema::new(vec![
        Field::new("t", time_type(), false).with_metadata(field_meta(&[("unit", TIME_BASE)])),
        Field::new("iface", DataType::Utf8, false),
        Field::new("dir", DataType::Utf8, true),
        Field::new("id", DataType::UInt32, false),
        flag("extended"),
        flag("remote"),
        flag("error"),
        flag("fd"),
        flag("brs"),
        flag("esi"),
        Field::new("dlc", DataType::UInt8, false),
        Field::new("data", DataType::Binary, false),
        Field::new("message", DataType::Utf8, true),
    ])
}

/// The DLC code of a frame on the wire: the length for classic frames (or
/// the raw DLC 9..=15 the sender used, `len8_dlc`), the requested length of
/// a remote frame, and the CAN FD code (ISO 11898-1 table of DLC 9..=15:
/// 12, 16, 20, 24, 32, 48, 64 bytes) for FD frames.
pub fn dlc(frame: &Frame) -> u8 {
    if let Some(d) = frame.len8_dlc() {
        return d;
    }
    if frame.kind != FrameKind::Fd {
        return frame.len() as u8;
    }
    crate::text_line::len_to_dlc(frame.len())
}

fn timestamp(t: Timestamp) -> Result<i64, ArchiveError> {
    i64::try_from(t.as_nanos()).map_err(|_| ArchiveError::TimeOutOfRange { ns: t.as_nanos() })
}

/// One Parquet file being written, with its rows not yet handed to the writer.
struct Table {
    path: PathBuf,
    schema: SchemaRef,
    writer: ArrowWriter<BufWriter<File>>,
    rows: usize,
    total: u64,
}

impl Table {
    fn create(path: PathBuf, schema: Schema, props: WriterProperties) -> Result<Table, ArchiveError> {
        let file = File::create(&path).map_err(|e| ArchiveError::Io {
            path: path.clone(),
            what: "cannot create the file",
            source: e,
        })?;
        let schema = Arc::new(schema);
        let writer = ArrowWriter::try_new(BufWriter::with_capacity(1 << 20, file), schema.clone(), Some(props))
            .map_err(|e| ArchiveError::Parquet {
                path: path.clone(),
                source: e,
            })?;
        Ok(Table {
            path,
            schema,
            writer,
            rows: 0,
            total: 0,
        })
    }

    fn write(&mut self, columns: Vec<ArrayRef>) -> Result<(), ArchiveError> {
        let batch = RecordBatch::try_new(self.schema.clone(), columns).map_err(|e| ArchiveError::Arrow {
            path: self.path.clone(),
            source: e,
        })?;
        let perr = |e| ArchiveError::Parquet {
            path: self.path.clone(),
            source: e,
        };
        self.writer.write(&batch).map_err(perr)?;
        self.total += self.rows as u64;
        self.rows = 0;
        Ok(())
    }

    fn close(self) -> Result<u64, ArchiveError> {
        let path = self.path;
        let meta = self
            .writer
            .close()
            .map_err(|e| ArchiveError::Parquet { path, source: e })?;
        Ok(meta.row_groups().len() as u64)
    }
}

/// The builders of `frames.parquet`'s columns.
struct FrameColumns {
    t: TimestampNanosecondBuilder,
    iface: StringBuilder,
    dir: StringBuilder,
    id: UInt32Builder,
    flags: [BooleanBuilder; 6],
    dlc: UInt8Builder,
    data: BinaryBuilder,
    message: StringBuilder,
}

impl FrameColumns {
    fn new() -> Self {
        FrameColumns {
            t: TimestampNanosecondBuilder::with_capacity(BATCH_ROWS).with_timezone("UTC"),
            iface: StringBuilder::with_capacity(BATCH_ROWS, BATCH_ROWS * 8),
            dir: StringBuilder::with_capacity(BATCH_ROWS, BATCH_ROWS * 2),
            id: UInt32Builder::with_capacity(BATCH_ROWS),
            flags: std::array::from_fn(|_| BooleanBuilder::with_capacity(BATCH_ROWS)),
            dlc: UInt8Builder::with_capacity(BATCH_ROWS),
            data: BinaryBuilder::with_capacity(BATCH_ROWS, BATCH_ROWS * 8),
            message: StringBuilder::with_capacity(BATCH_ROWS, BATCH_ROWS * 12),
        }
    }

    fn push(&mut self, t: i64, iface: &str, frame: &Frame, dir: Option<FrameDir>, message: Option<&str>) {
        self.t.append_value(t);
        self.iface.append_value(iface);
        self.dir.append_option(dir.map(FrameDir::as_str));
        self.id.append_value(frame.id);
        let fd = frame.kind == FrameKind::Fd;
        let flags = [
            frame.extended,
            frame.kind == FrameKind::Remote,
            frame.kind == FrameKind::Error,
            fd,
            fd && frame.fd_flags & 1 != 0,
            fd && frame.fd_flags & 2 != 0,
        ];
        for (b, v) in self.flags.iter_mut().zip(flags) {
            b.append_value(v);
        }
        self.dlc.append_value(dlc(frame));
        self.data.append_value(frame.data());
        self.message.append_option(message);
    }

    fn finish(&mut self) -> Vec<ArrayRef> {
        let mut v: Vec<ArrayRef> = vec![
            Arc::new(self.t.finish()),
            Arc::new(self.iface.finish()),
            Arc::new(self.dir.finish()),
            Arc::new(self.id.finish()),
        ];
        for b in &mut self.flags {
            v.push(Arc::new(b.finish()));
        }
        v.push(Arc::new(self.dlc.finish()));
        v.push(Arc::new(self.data.finish()));
        v.push(Arc::new(self.message.finish()));
        v
    }
}

/// The builder of one signal's column.
enum ValueBuilder {
    Int(Int64Builder, i64, i64),
    UInt(UInt64Builder),
    Float(Float64Builder),
}

struct SignalBuilder {
    value: ValueBuilder,
    label: Option<StringBuilder>,
}

impl SignalBuilder {
    fn new(s: &SignalDef) -> Self {
        let value = match SignalColumn::of(s) {
            SignalColumn::Int { factor, offset } => {
                ValueBuilder::Int(Int64Builder::with_capacity(BATCH_ROWS), factor, offset)
            }
            SignalColumn::UInt => ValueBuilder::UInt(UInt64Builder::with_capacity(BATCH_ROWS)),
            SignalColumn::Float => ValueBuilder::Float(Float64Builder::with_capacity(BATCH_ROWS)),
        };
        let label = (!s.values.is_empty()).then(|| StringBuilder::with_capacity(BATCH_ROWS, BATCH_ROWS * 8));
        SignalBuilder { value, label }
    }

    fn push_null(&mut self) {
        match &mut self.value {
            ValueBuilder::Int(b, ..) => b.append_null(),
            ValueBuilder::UInt(b) => b.append_null(),
            ValueBuilder::Float(b) => b.append_null(),
        }
        if let Some(l) = &mut self.label {
            l.append_null();
        }
    }

    #[inline]
    fn push(&mut self, s: &srx_dbc::SignalValue<'_>) {
        match &mut self.value {
            // `raw * factor + offset` in integers; SignalColumn::of checked
            // that no raw value overflows.
            ValueBuilder::Int(b, factor, offset) => {
                b.append_value(s.def.spec.raw_to_i64(s.raw).wrapping_mul(*factor).wrapping_add(*offset))
            }
            ValueBuilder::UInt(b) => b.append_value(s.raw),
            ValueBuilder::Float(b) => b.append_value(s.value),
        }
        if let Some(l) = &mut self.label {
            l.append_option(s.label);
        }
    }

    fn finish(&mut self, out: &mut Vec<ArrayRef>) {
        out.push(match &mut self.value {
            ValueBuilder::Int(b, ..) => Arc::new(b.finish()),
            ValueBuilder::UInt(b) => Arc::new(b.finish()),
            ValueBuilder::Float(b) => Arc::new(b.finish()),
        });
        if let Some(l) = &mut self.label {
            out.push(Arc::new(l.finish()));
        }
    }
}

/// One message's file and its column builders.
struct MessageTable {
    table: Table,
    t: TimestampNanosecondBuilder,
    iface: StringBuilder,
    signals: Vec<SignalBuilder>,
}

impl MessageTable {
    fn finish_batch(&mut self) -> Result<(), ArchiveError> {
        if self.table.rows == 0 {
            return Ok(());
        }
        let mut cols: Vec<ArrayRef> = vec![Arc::new(self.t.finish()), Arc::new(self.iface.finish())];
        for s in &mut self.signals {
            s.finish(&mut cols);
        }
        self.table.write(cols)
    }
}

/// Writes the frames of a log (or of several logs, in order) to an archive
/// directory (see the [module docs](self)).
pub struct ArchiveWriter<'db> {
    db: &'db Database,
    dir: PathBuf,
    props: WriterProperties,
    frames: Table,
    frame_cols: FrameColumns,
    messages: Vec<Option<MessageTable>>,
    stats: ArchiveStats,
}

impl<'db> ArchiveWriter<'db> {
    /// Starts an archive in `dir`, which must exist (see [`prepare_dir`]);
    /// creates `frames.parquet` at once, a message's file when its first
    /// frame comes.
    pub fn create(db: &'db Database, dir: &Path) -> Result<Self, ArchiveError> {
        if let Some(m) = db
            .messages()
            .iter()
            .find(|m| format!("{}.parquet", m.name) == FRAMES_FILE)
        {
            return Err(ArchiveError::NameClash { name: m.name.clone() });
        }
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .set_max_row_group_bytes(Some(ROW_GROUP_BYTES))
            .set_created_by(format!("srxcan {}", env!("CARGO_PKG_VERSION")))
            .build();
        let frames_props = with_metadata(props.clone(), vec![kv("srx.t", TIME_BASE)]);
        let frames = Table::create(dir.join(FRAMES_FILE), frames_schema(), frames_props)?;
        Ok(ArchiveWriter {
            db,
            dir: dir.to_path_buf(),
            props,
            frames,
            frame_cols: FrameColumns::new(),
            messages: (0..db.messages().len()).map(|_| None).collect(),
            stats: ArchiveStats::default(),
        })
    }

    /// Adds one frame seen at `t` on `iface` (`dir`: received or sent, where
    /// the log says).
    pub fn add(&mut self, t: Timestamp, iface: &str, frame: &Frame, dir: Option<FrameDir>) -> Result<(), ArchiveError> {
        let ns = timestamp(t)?;
        let decoded = self.db.decode(frame);
        let name = match &decoded {
            Ok(Lookup::Known(d)) => Some(d.message.name.as_str()),
            // An error frame's id is its error class, not a CAN id.
            Err(_) if frame.kind == FrameKind::Error => None,
            Err(FrameDecodeError::WrongLength { .. }) | Err(FrameDecodeError::NotData { .. }) => {
                self.db.message(frame.id, frame.extended).map(|m| m.name.as_str())
            }
            Ok(Lookup::Unknown) => None,
        };
        self.frame_cols.push(ns, iface, frame, dir, name);
        self.frames.rows += 1;
        self.stats.frames += 1;
        if self.frames.rows == BATCH_ROWS {
            let cols = self.frame_cols.finish();
            self.frames.write(cols)?;
        }
        match decoded {
            Ok(Lookup::Known(d)) => {
                self.stats.decoded += 1;
                let m = d.message;
                let table = match &mut self.messages[m.index] {
                    Some(t) => t,
                    slot @ None => slot.insert(open_message(&self.dir, &self.props, m)?),
                };
                table.t.append_value(ns);
                table.iface.append_value(iface);
                let mut next = 0;
                for s in d.signals() {
                    for b in &mut table.signals[next..s.index] {
                        b.push_null();
                    }
                    table.signals[s.index].push(&s);
                    next = s.index + 1;
                }
                for b in &mut table.signals[next..] {
                    b.push_null();
                }
                table.table.rows += 1;
                if table.table.rows == BATCH_ROWS {
                    table.finish_batch()?;
                }
            }
            Ok(Lookup::Unknown) => self.stats.unknown += 1,
            Err(FrameDecodeError::WrongLength { .. }) => self.stats.wrong_length += 1,
            Err(FrameDecodeError::NotData { .. }) => self.stats.not_data += 1,
        }
        Ok(())
    }

    /// Counts so far.
    pub fn stats(&self) -> &ArchiveStats {
        &self.stats
    }

    /// Writes what is buffered and closes every file: each is complete
    /// Parquet, also after a log that stopped early. On an error the
    /// remaining files are still closed and the first error returned.
    pub fn finish(mut self) -> Result<ArchiveStats, ArchiveError> {
        let mut first: Option<ArchiveError> = None;
        let mut note = |r: Result<u64, ArchiveError>, stats: &mut ArchiveStats| match r {
            Ok(groups) => stats.row_groups += groups,
            Err(e) => {
                first.get_or_insert(e);
            }
        };
        if self.frames.rows > 0 {
            let cols = self.frame_cols.finish();
            if let Err(e) = self.frames.write(cols) {
                note(Err(e), &mut self.stats);
            }
        }
        note(self.frames.close(), &mut self.stats);
        for (m, table) in self.db.messages().iter().zip(self.messages) {
            let Some(mut table) = table else { continue };
            if let Err(e) = table.finish_batch() {
                note(Err(e), &mut self.stats);
            }
            self.stats.messages.push((m.name.clone(), table.table.total));
            note(table.table.close(), &mut self.stats);
        }
        match first {
            Some(e) => Err(e),
            None => Ok(self.stats),
        }
    }
}

/// Creates message `m`'s file in `dir`, with its metadata.
fn open_message(dir: &Path, props: &WriterProperties, m: &MessageDef) -> Result<MessageTable, ArchiveError> {
    let units: serde_json::Map<String, serde_json::Value> = m
        .signals
        .iter()
        .filter(|s| !s.unit.is_empty())
        .map(|s| (s.name.clone(), serde_json::Value::from(s.unit.clone())))
        .collect();
    let id = if m.extended {
        format!("0x{:08X} (extended)", m.id)
    } else {
        format!("0x{:03X}", m.id)
    };
    let props = with_metadata(
        props.clone(),
        vec![
            kv("srx.t", TIME_BASE),
            kv("srx.message", &m.name),
            kv("srx.can_id", &id),
            kv("srx.units", &serde_json::Value::Object(units).to_string()),
        ],
    );
    let table = Table::create(dir.join(format!("{}.parquet", m.name)), message_schema(m), props)?;
    Ok(MessageTable {
        table,
        t: TimestampNanosecondBuilder::with_capacity(BATCH_ROWS).with_timezone("UTC"),
        iface: StringBuilder::with_capacity(BATCH_ROWS, BATCH_ROWS * 8),
        signals: m.signals.iter().map(SignalBuilder::new).collect(),
    })
}

fn kv(key: &str, value: &str) -> KeyValue {
    KeyValue::new(key.to_string(), value.to_string())
}

fn with_metadata(props: WriterProperties, meta: Vec<KeyValue>) -> WriterProperties {
    props.into_builder().set_key_value_metadata(Some(meta)).build()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signal_columns_are_integers_only_when_every_value_is_whole_and_fits() {
        let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
        let sig = |m: &str, s: &str| SignalColumn::of(db.message_by_name(m).unwrap().signal(s).unwrap());
        assert_eq!(sig("TorqueCmd", "Tau1"), SignalColumn::Float);
        assert_eq!(sig("TorqueCmd", "Enable"), SignalColumn::Int { factor: 1, offset: 0 });
        assert_eq!(sig("Sync", "Cycle"), SignalColumn::Int { factor: 1, offset: 0 });
        let mut wide = db.message_by_name("Sync").unwrap().signal("Cycle").unwrap().clone();
        wide.spec.len = 64;
        assert_eq!(SignalColumn::of(&wide), SignalColumn::UInt);
        wide.spec.factor = 2.0;
        assert_eq!(SignalColumn::of(&wide), SignalColumn::Float);
        wide.spec.len = 32;
        assert_eq!(SignalColumn::of(&wide), SignalColumn::Int { factor: 2, offset: 0 });
    }

    #[test]
    fn fd_dlc_codes_follow_the_length_table() {
        let fd = |n: usize| dlc(&Frame::new_fd(1, false, 0, &vec![0; n]).unwrap());
        assert_eq!(
            [fd(0), fd(8), fd(12), fd(16), fd(20), fd(24), fd(32), fd(48), fd(64)],
            [0, 8, 9, 10, 11, 12, 13, 14, 15]
        );
        assert_eq!(dlc(&Frame::new_remote(0x10, false, 5).unwrap()), 5);
        let long = Frame::new(0x10, &[0; 8]).unwrap().with_len8_dlc(12).unwrap();
        assert_eq!(dlc(&long), 12);
    }
}
