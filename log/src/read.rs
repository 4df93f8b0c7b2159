//! Bus logs of either format as one stream of records: the one log reader,
//! which every reader of a log goes through (`srxcan decode`, `convert`,
//! `stats`, `play`, and the controller's offline replay).
//!
//! [`LogReader::open`] takes a path (or `-` for standard input;
//! [`LogReader::open_file`] takes a path as it is) and detects the format
//! from the first bytes: the MCAP magic `\x89MCAP0\r\n` means
//! [MCAP](crate::mcap) (the `/can/raw` channel is read), `LOGG` means
//! [Vector BLF](crate::blf) (its CAN objects are read), `MDF     ` (or
//! `UnFinMF `) means [ASAM MDF 4](crate::mf4) (its bus-logging CAN
//! channel groups are read), anything else
//! is a [`candump -L`](crate::candump) log, unless its first line is
//! that of a [text format of another tool](crate::text) (Vector ASC,
//! PEAK TRC, python-can CSV; [`detect_text_format`]), which is read as such.
//! A file named `*.mcap` (or `*.blf`, `*.mf4`, `*.mdf`) that lacks its magic
//! is refused rather than misread as text.
//!
//! MDF links its blocks by file offset, so it is read with seeks:
//! [`LogReader::open_file`] (and [`LogReader::from_seekable`]) read it in
//! place; an MDF file given on a pipe ([`LogReader::from_reader`], standard
//! input) is first copied to an unnamed temporary file (disk, not memory).
//!
//! Reading streams in constant memory: one line buffer for candump, one
//! chunk at a time for MCAP, one 256 KiB window of decompressed data for BLF. [`LogReader::next_record`] yields
//! [`LogRecord`]s: the frame, its time, its recorded direction where the
//! log has one (the `dir` of our MCAP's `/can/raw` messages) and its
//! [`Place`] in the file (the candump line; the MCAP record and message
//! sequence number). A record borrows the interface name from the reader;
//! no record allocates for candump input. [`LogReader::for_each`] is the
//! fast path for tools that need only time, interface and frame.
//!
//! Errors name the place: `run.log: candump log line 17: expected a hex
//! digit`, `run.mcap: malformed MCAP record at offset 5012: ...`. In lenient
//! mode bad candump lines and bad `/can/raw` messages are skipped and counted
//! ([`LogReader::skipped`]), and an MCAP file that ends early (a crashed
//! recording) is not an error: every complete chunk is read and
//! [`LogReader::truncation`] says where it stopped. In strict mode (the
//! default) the truncation is reported as a [`LogError::Truncated`] after the
//! last complete chunk's frames.
//!
//! The detection alone is [`detect_format`] (and [`named_mcap`] for the
//! `*.mcap` rule).
//!
//! MCAP recordings carry no interface name; their frames report
//! [`MCAP_IFACE`]. BLF files number their channels from 1: channel `c` is
//! reported as interface `can{c-1}` ([`channel_iface`](crate::blf::channel_iface)),
//! the name python-can gives it, and each frame's Tx/Rx flag as its `dir`.
//! In lenient mode damaged BLF objects and containers are skipped and
//! counted and a truncated BLF file is accepted like a truncated MCAP file.
//! MDF bus channel `n` is reported as interface `can{n}`
//! ([`mdf_iface`](crate::mf4::mdf_iface), python-can's name; `can0`
//! when the group has no `BusChannel`), its `Dir` as `dir`; damaged MDF
//! records, blocks and groups are skipped and counted in lenient mode, and a
//! truncated MDF file is accepted.
//!
//! ```
//! use srx_log::read::{LogReader, Place};
//! let log = "(1.000000) vcan0 020#01000000\n(1.001000) vcan0 020#02000000\n";
//! let mut r = LogReader::from_reader("example", Box::new(std::io::Cursor::new(log)), false, None).unwrap();
//! let mut n = 0;
//! while let Some(rec) = r.next_record() {
//!     let rec = rec?;
//!     assert_eq!(rec.iface, "vcan0");
//!     n += 1;
//!     assert_eq!(rec.place, Place::Line(n));
//!     assert_eq!(rec.dir, None);
//! }
//! assert_eq!(n, 2);
//! # Ok::<(), srx_log::read::LogError>(())
//! ```

use crate::blf::{BlfError, BlfReader};
use crate::candump::{CandumpError, CandumpReader};
use crate::mcap::{CAN_RAW_TOPIC, McapError, McapFrameReader};
use crate::mf4::{MdfError, MdfReader};
use crate::source::{CandumpSource, ChannelSource, FormatSource, McapSource, TextSource};
use crate::text::{TextError, TextReader};
pub use crate::text::{TextFormat, detect_text_format};
use srx_protocol::frame::{Frame, Timestamp};
use std::fmt;
use std::io::{self, BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

pub use crate::mcap::FrameDir;

/// The 8 bytes every MCAP file starts (and ends) with.
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// The interface name reported for frames read from an MCAP recording.
pub const MCAP_IFACE: &str = "mcap";
/// Frames per batch of [`LogReader::for_each_threaded`].
pub const BATCH: usize = 4096;
/// Read buffer size.
const BUF_LEN: usize = 1 << 20;

/// The two log formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogFormat {
    /// `candump -L` text.
    Candump,
    /// MCAP with a `/can/raw` channel.
    Mcap,
    /// Vector ASC text.
    Asc,
    /// PEAK PCAN TRC text.
    Trc,
    /// python-can CSV.
    Csv,
    /// Vector BLF.
    Blf,
    /// ASAM MDF 4 bus logging.
    Mf4,
}

impl LogFormat {
    /// Its short name (`candump`, `mcap`, `asc`, `trc`, `csv`, `blf`, `mf4`).
    pub fn short_name(self) -> &'static str {
        match self {
            LogFormat::Candump => "candump",
            LogFormat::Mcap => "mcap",
            LogFormat::Asc => "asc",
            LogFormat::Trc => "trc",
            LogFormat::Csv => "csv",
            LogFormat::Blf => "blf",
            LogFormat::Mf4 => "mf4",
        }
    }
}

/// The format of a log from its first bytes: [`LogFormat::Mcap`] when they
/// are the MCAP magic (or, for a file shorter than the magic, a prefix of
/// it), else [`LogFormat::Candump`]. `head` is what one `fill_buf` of the
/// source gave (at least the 8 bytes of the magic unless the file is shorter).
pub fn detect_format(head: &[u8]) -> LogFormat {
    let is_mcap = if head.len() >= MCAP_MAGIC.len() {
        head.starts_with(MCAP_MAGIC)
    } else {
        !head.is_empty() && MCAP_MAGIC.starts_with(head)
    };
    if is_mcap { LogFormat::Mcap } else { LogFormat::Candump }
}

/// Another tool's log format, recognised by its first bytes so that a user
/// is told what the file is instead of a parse error on line 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForeignFormat {
    /// Vector BLF (binary; starts with `LOGG`): read by [`LogReader`]
    /// ([`LogFormat::Blf`]), so never a [`LogError::ForeignFormat`].
    VectorBlf,
    /// ASAM MDF (binary; starts with `MDF     ` or `UnFinMF `): MDF 4 bus
    /// logging is read by [`LogReader`] ([`LogFormat::Mf4`]), so never a
    /// [`LogError::ForeignFormat`].
    AsamMdf,
    /// Vector ASC (text; starts with `date `).
    VectorAsc,
    /// PEAK PCAN TRC (text; starts with `;$FILEVERSION` or `;####`).
    PeakTrc,
    /// python-can's CSV (starts with its header `timestamp,arbitration_id`).
    PythonCanCsv,
}

impl ForeignFormat {
    /// What a user calls it.
    pub fn name(self) -> &'static str {
        match self {
            ForeignFormat::VectorBlf => "Vector BLF",
            ForeignFormat::AsamMdf => "ASAM MDF",
            ForeignFormat::VectorAsc => "Vector ASC",
            ForeignFormat::PeakTrc => "PEAK PCAN TRC",
            ForeignFormat::PythonCanCsv => "python-can CSV",
        }
    }
}

/// The foreign format `head` (the first bytes of a log) is in, if any.
pub fn detect_foreign_format(head: &[u8]) -> Option<ForeignFormat> {
    let text =
        |prefix: &str| head.len() >= prefix.len() && head[..prefix.len()].eq_ignore_ascii_case(prefix.as_bytes());
    if head.starts_with(b"LOGG") {
        Some(ForeignFormat::VectorBlf)
    } else if head.starts_with(crate::mf4::MDF_MAGIC) || head.starts_with(crate::mf4::UNFINISHED_MAGIC) {
        Some(ForeignFormat::AsamMdf)
    } else if text("date ") {
        Some(ForeignFormat::VectorAsc)
    } else if head.starts_with(b";$FILEVERSION") || head.starts_with(b";####") {
        Some(ForeignFormat::PeakTrc)
    } else if text("timestamp,arbitration_id") {
        Some(ForeignFormat::PythonCanCsv)
    } else {
        None
    }
}

/// Whether `path` is named `*.mcap` (any case): such a file without the MCAP
/// magic is refused ([`LogError::NotMcap`]) rather than read as candump text.
pub fn named_mcap(path: &std::path::Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Whether `path` is named `*.blf` (any case): such a file without the BLF
/// signature is refused ([`LogError::NotBlf`]) rather than read as candump text.
pub fn named_blf(path: &std::path::Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("blf"))
}

/// Whether `path` is named `*.mf4` or `*.mdf` (any case): such a file without
/// the MDF identification is refused ([`LogError::NotMdf`]) rather than read
/// as candump text.
pub fn named_mdf(path: &std::path::Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mf4") || e.eq_ignore_ascii_case("mdf"))
}

/// A source that can also seek: what [`LogReader::from_seekable`] reads
/// (files, in-memory buffers).
pub trait ReadSeek: Read + Seek + Send {}

impl<T: Read + Seek + Send> ReadSeek for T {}

/// Where a record is in its log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Place {
    /// A candump log's line (1-based).
    Line(u64),
    /// An MCAP file's `/can/raw` message `sequence`, in the record (the
    /// chunk, for chunked messages) at file offset `offset`.
    Mcap {
        /// File offset of the record.
        offset: u64,
        /// The message's sequence number.
        sequence: u32,
    },
    /// A BLF object at `offset` in the decompressed data of the log
    /// container at file offset `container`.
    Blf {
        /// File offset \[bytes\] of the log container.
        container: u64,
        /// Offset \[bytes\] of the object in the container's data.
        offset: u64,
    },
    /// Record `record` (0-based) of its MDF channel group, in the data block
    /// at file offset `block`.
    Mdf {
        /// File offset \[bytes\] of the data block.
        block: u64,
        /// Index of the record in its channel group.
        record: u64,
    },
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Place::Line(l) => write!(f, "line {l}"),
            Place::Mcap { offset, sequence } => {
                write!(
                    f,
                    "{CAN_RAW_TOPIC} message {sequence} in the MCAP record at offset {offset}"
                )
            }
            Place::Blf { container, offset } => {
                write!(
                    f,
                    "BLF object at offset {offset} of the log container at file offset {container}"
                )
            }
            Place::Mdf { block, record } => {
                write!(f, "MDF record {record} in the data block at offset {block}")
            }
        }
    }
}

/// One frame of a log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LogRecord<'a> {
    /// When it was seen (time since the Unix epoch in recordings of a real bus).
    pub t: Timestamp,
    /// The interface it was seen on ([`MCAP_IFACE`] for MCAP).
    pub iface: &'a str,
    /// The frame.
    pub frame: Frame,
    /// Received (`Rx`) or sent (`Tx`) by the recording process, where the
    /// log says (our MCAP recordings, ASC, TRC 1.1 and later, BLF); `None`
    /// for candump logs, python-can CSV and MCAP files converted from them.
    pub dir: Option<FrameDir>,
    /// Where it is in the log.
    pub place: Place,
}

/// Errors reading a log. Each names the log and the place in it.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file cannot be opened.
    #[error("{name}: cannot open the log: {source}")]
    Open {
        /// The log's name: its path, or `<stdin>`.
        name: String,
        /// What the OS said (on open, or on the first read).
        #[source]
        source: io::Error,
    },
    /// A file named `.mcap` without the MCAP magic.
    #[error(
        "{name}: named .mcap but does not start with the MCAP magic (\\x89MCAP0\\r\\n): not an MCAP file, or damaged at the start"
    )]
    NotMcap {
        /// The log's path.
        name: String,
    },
    /// A file named `.blf` without the BLF signature.
    #[error(
        "{name}: named .blf but does not start with the BLF signature (LOGG): not a BLF file, or damaged at the start"
    )]
    NotBlf {
        /// The log's path.
        name: String,
    },
    /// A file named `.mf4` or `.mdf` without the MDF identification.
    #[error(
        "{name}: named .{ext} but does not start with the MDF identification (\"MDF     \"): not an MDF file, or damaged at the start"
    )]
    NotMdf {
        /// The log's path.
        name: String,
        /// Its extension as given.
        ext: String,
    },
    /// A log in another tool's format, which this reader does not read.
    #[error(
        "{name}: this is a {} log; srxcan reads candump -L, MCAP, Vector ASC and BLF, PEAK TRC, python-can CSV and ASAM MDF 4: convert it with python-can, e.g. 'python -m can.logconvert {name} out.log', and read out.log",
        format.name()
    )]
    ForeignFormat {
        /// The log's name: its path, or `<stdin>`.
        name: String,
        /// What it looks like.
        format: ForeignFormat,
    },
    /// A bad candump line or a read error.
    #[error("{name}: {source}")]
    Candump {
        /// The log's name: its path, or `<stdin>`.
        name: String,
        /// The line and what is wrong in it, or the read error.
        #[source]
        source: CandumpError,
    },
    /// A bad line of an ASC, TRC or python-can CSV log, or a read error.
    #[error("{name}: {source}")]
    Text {
        /// The log's name: its path, or `<stdin>`.
        name: String,
        /// The format, the line and what is wrong in it, or the read error.
        #[source]
        source: TextError,
    },
    /// A malformed MCAP record or `/can/raw` message.
    #[error("{name}: {source}")]
    Mcap {
        /// The log's name: its path, or `<stdin>`.
        name: String,
        /// The offset and what is wrong there.
        #[source]
        source: McapError,
    },
    /// A damaged or truncated BLF file.
    #[error("{name}: {source}")]
    Blf {
        /// The log's name: its path, or `<stdin>`.
        name: String,
        /// The offset and what is wrong there.
        #[source]
        source: BlfError,
    },
    /// A damaged, truncated or unsupported MDF file.
    #[error("{name}: {source}")]
    Mdf {
        /// The log's name: its path, or `<stdin>`.
        name: String,
        /// The offset and what is wrong there.
        #[source]
        source: MdfError,
    },
    /// The MDF data could not be copied to a temporary file (an MDF file on
    /// a pipe is read from one).
    #[error(
        "{name}: an MDF file on a pipe is read from a temporary copy, which failed: {source}; give the file's path instead"
    )]
    Spool {
        /// The log's name.
        name: String,
        /// What the OS said.
        #[source]
        source: io::Error,
    },
    /// The MCAP file ends inside a record (strict mode).
    #[error(
        "{name}: the MCAP file ends early, inside the record at offset {offset} (file length {file_len}): every complete chunk before it was read; use --lenient to accept a truncated recording"
    )]
    Truncated {
        /// The log's name: its path, or `<stdin>`.
        name: String,
        /// File offset \[bytes\] of the record the file ends in.
        offset: u64,
        /// Length of the file \[bytes\].
        file_len: u64,
    },
}

impl LogError {
    /// True for an error that only says the file ended early.
    pub fn is_truncation(&self) -> bool {
        matches!(
            self,
            LogError::Truncated { .. }
                | LogError::Blf {
                    source: BlfError::Truncated { .. },
                    ..
                }
                | LogError::Mdf {
                    source: MdfError::Truncated { .. },
                    ..
                }
        )
    }
}

/// How a read of a BLF or MDF 4 file ended ([`crate::blf::BlfReader::end`],
/// [`crate::mf4::MdfReader::end`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadEnd {
    /// The whole file was read.
    Complete,
    /// The file ends inside (or right before) the unit at file offset
    /// `offset`, a BLF container (also for a torn object inside the last
    /// container) or an MDF block: everything before it was read.
    Truncated {
        /// File offset \[bytes\] of the torn container or block.
        offset: u64,
        /// Length of the file \[bytes\] (the bytes read).
        file_len: u64,
    },
}

impl ReadEnd {
    /// `(offset, file_len)` of a truncated read; `None` for a complete one.
    pub fn truncation(self) -> Option<(u64, u64)> {
        match self {
            ReadEnd::Truncated { offset, file_len } => Some((offset, file_len)),
            ReadEnd::Complete => None,
        }
    }
}

/// Why [`LogReader::for_each`] stopped early.
#[derive(Debug)]
pub enum Stop<E> {
    /// The log could not be read further.
    Log(LogError),
    /// The callback returned an error.
    Callback(E),
}

/// A handle on the number of bytes a [`LogReader`] has read, usable while
/// the reader is borrowed (for progress bars).
#[derive(Clone, Debug)]
pub struct ByteCounter(Arc<AtomicU64>);

impl ByteCounter {
    /// Bytes read so far.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Counts bytes read, for progress reporting.
struct Counting {
    inner: Box<dyn Read + Send>,
    n: Arc<AtomicU64>,
}

impl Read for Counting {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let k = self.inner.read(buf)?;
        self.n.fetch_add(k as u64, Ordering::Relaxed);
        Ok(k)
    }
}

/// Counts bytes read from a seekable source.
struct CountingSeek {
    inner: Box<dyn ReadSeek>,
    n: Arc<AtomicU64>,
}

impl Read for CountingSeek {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let k = self.inner.read(buf)?;
        self.n.fetch_add(k as u64, Ordering::Relaxed);
        Ok(k)
    }
}

impl Seek for CountingSeek {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// A seekable source read as a plain one.
struct Plain(Box<dyn ReadSeek>);

impl Read for Plain {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.0.read(buf)
    }
}

/// An unnamed temporary file (created in the temporary directory and
/// unlinked at once) holding `head` and the rest of `src`.
fn spool(head: &[u8], src: &mut impl Read) -> io::Result<std::fs::File> {
    static N: AtomicU64 = AtomicU64::new(0);
    let dir = std::env::temp_dir();
    let path = dir.join(format!(
        "srxcan-mdf-{}-{}.mf4",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create_new(true)
        .open(&path)?;
    let _ = std::fs::remove_file(&path);
    f.write_all(head)?;
    io::copy(src, &mut f)?;
    f.seek(SeekFrom::Start(0))?;
    Ok(f)
}

/// The format's reader: candump on its own for [`LogReader::for_each`]'s
/// fast path, every other format behind [`FormatSource`].
enum Source {
    Candump(CandumpSource<BufReader<Counting>>),
    Other(Box<dyn FormatSource + Send>),
}

/// A streaming reader of any log format (see the [module docs](self)).
pub struct LogReader {
    name: String,
    src: Source,
    lenient: bool,
    read: Arc<AtomicU64>,
    total: Option<u64>,
    done: bool,
}

impl LogReader {
    /// Opens `path` (`-` is standard input) and detects its format.
    pub fn open(path: &str, lenient: bool) -> Result<Self, LogError> {
        if path == "-" {
            return Self::from_reader("<stdin>", Box::new(io::stdin()), lenient, None);
        }
        Self::open_file(Path::new(path), lenient)
    }

    /// Opens the file `path` (no name is special) and detects its format.
    pub fn open_file(path: &Path, lenient: bool) -> Result<Self, LogError> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|source| LogError::Open {
            name: name.clone(),
            source,
        })?;
        let total = file.metadata().ok().map(|m| m.len());
        let r = Self::from_seekable(&name, Box::new(file), lenient, total)?;
        if named_mcap(path) && r.format() != LogFormat::Mcap {
            return Err(LogError::NotMcap { name });
        }
        if named_blf(path) && r.format() != LogFormat::Blf {
            return Err(LogError::NotBlf { name });
        }
        if named_mdf(path) && r.format() != LogFormat::Mf4 {
            let ext = path
                .extension()
                .map(|e| e.to_string_lossy().into_owned())
                .unwrap_or_default();
            return Err(LogError::NotMdf { name, ext });
        }
        Ok(r)
    }

    /// Reads a log from the seekable `src` (its start is the log's start),
    /// called `name` in errors; `total` is its size in bytes when known. An
    /// MDF file is read in place; every other format as by
    /// [`from_reader`](Self::from_reader).
    pub fn from_seekable(
        name: &str,
        mut src: Box<dyn ReadSeek>,
        lenient: bool,
        total: Option<u64>,
    ) -> Result<Self, LogError> {
        let open = |source| LogError::Open {
            name: name.to_owned(),
            source,
        };
        let mut head = [0u8; 8];
        let mut n = 0;
        while n < head.len() {
            match src.read(&mut head[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(open(e)),
            }
        }
        src.seek(SeekFrom::Start(0)).map_err(open)?;
        if detect_foreign_format(&head[..n]) == Some(ForeignFormat::AsamMdf) {
            let read = Arc::new(AtomicU64::new(0));
            let src = CountingSeek {
                inner: src,
                n: read.clone(),
            };
            return Self::mdf(name, src, read, lenient, total);
        }
        Self::from_reader(name, Box::new(Plain(src)), lenient, total)
    }

    fn mdf(
        name: &str,
        src: CountingSeek,
        read: Arc<AtomicU64>,
        lenient: bool,
        total: Option<u64>,
    ) -> Result<Self, LogError> {
        let r = MdfReader::new(src, lenient).map_err(|source| LogError::Mdf {
            name: name.to_owned(),
            source,
        })?;
        Ok(LogReader {
            name: name.to_owned(),
            src: Source::Other(Box::new(ChannelSource::new(r))),
            lenient,
            read,
            total,
            done: false,
        })
    }

    /// Reads a log from `src`, called `name` in errors; `total` is its size
    /// in bytes when known (for progress).
    pub fn from_reader(
        name: &str,
        src: Box<dyn Read + Send>,
        lenient: bool,
        total: Option<u64>,
    ) -> Result<Self, LogError> {
        let read = Arc::new(AtomicU64::new(0));
        let mut buf = BufReader::with_capacity(
            BUF_LEN,
            Counting {
                inner: src,
                n: read.clone(),
            },
        );
        let head = loop {
            match buf.fill_buf() {
                Ok(h) => break h,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(LogError::Open {
                        name: name.to_owned(),
                        source,
                    });
                }
            }
        };
        let text = detect_text_format(head);
        let blf = detect_foreign_format(head) == Some(ForeignFormat::VectorBlf);
        if detect_foreign_format(head) == Some(ForeignFormat::AsamMdf) {
            // MDF needs seeks: read it from a temporary copy.
            let head = head.to_vec();
            let len = head.len();
            buf.consume(len);
            let file = spool(&head, &mut buf).map_err(|source| LogError::Spool {
                name: name.to_owned(),
                source,
            })?;
            let count = Arc::new(AtomicU64::new(0));
            let src = CountingSeek {
                inner: Box::new(file),
                n: count.clone(),
            };
            return Self::mdf(name, src, count, lenient, total);
        }
        if let (None, Some(format)) = (text, detect_foreign_format(head).filter(|_| !blf)) {
            return Err(LogError::ForeignFormat {
                name: name.to_owned(),
                format,
            });
        }
        let src = if blf {
            let r = BlfReader::new(buf, lenient).map_err(|source| LogError::Blf {
                name: name.to_owned(),
                source,
            })?;
            Source::Other(Box::new(ChannelSource::new(r)))
        } else if let Some(format) = text {
            let mut r = TextReader::new(buf, format);
            r.set_lenient(lenient);
            Source::Other(Box::new(TextSource(r)))
        } else if detect_format(head) == LogFormat::Mcap {
            Source::Other(Box::new(McapSource::new(McapFrameReader::new(buf), lenient)))
        } else {
            let mut r = CandumpReader::new(buf);
            r.set_lenient(lenient);
            Source::Candump(CandumpSource(r))
        };
        Ok(LogReader {
            name: name.to_owned(),
            src,
            lenient,
            read,
            total,
            done: false,
        })
    }

    /// The log's name as used in errors.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Whether bad lines and messages are skipped (and a truncated MCAP
    /// file accepted) rather than reported.
    pub fn lenient(&self) -> bool {
        self.lenient
    }

    /// The detected format.
    pub fn format(&self) -> LogFormat {
        self.source().format()
    }

    fn source(&self) -> &dyn FormatSource {
        match &self.src {
            Source::Candump(r) => r,
            Source::Other(r) => r.as_ref(),
        }
    }

    /// Bytes read from the source so far (read-ahead included).
    pub fn bytes_read(&self) -> u64 {
        self.read.load(Ordering::Relaxed)
    }

    /// A handle on [`bytes_read`](Self::bytes_read) that outlives borrows of the reader.
    pub fn byte_counter(&self) -> ByteCounter {
        ByteCounter(self.read.clone())
    }

    /// Calls `f` with every frame, in order; the fast path for whole-log
    /// tools (no record is moved through an `Option<Result<..>>`).
    pub fn for_each<E>(&mut self, mut f: impl FnMut(Timestamp, &str, &Frame) -> Result<(), E>) -> Result<(), Stop<E>> {
        if let Source::Candump(CandumpSource(r)) = &mut self.src {
            if self.done {
                return Ok(());
            }
            loop {
                match r.next_record() {
                    Some(Ok(rec)) => f(rec.t, rec.iface, &rec.frame).map_err(Stop::Callback)?,
                    Some(Err(source)) => {
                        self.done = true;
                        return Err(Stop::Log(LogError::Candump {
                            name: self.name.clone(),
                            source,
                        }));
                    }
                    None => {
                        self.done = true;
                        return Ok(());
                    }
                }
            }
        }
        while let Some(rec) = self.next_record() {
            let rec = rec.map_err(Stop::Log)?;
            f(rec.t, rec.iface, &rec.frame).map_err(Stop::Callback)?;
        }
        Ok(())
    }

    /// Like [`for_each`](Self::for_each), with the log parsed on a second
    /// thread: batches of [`BATCH`] frames go over a bounded queue (at most
    /// four in flight, so memory stays constant) while `f` runs on the
    /// calling thread. Worth it when `f` costs about as much as parsing
    /// (decoding to JSON does). Returns the reader (for its counts) and how
    /// the read ended.
    pub fn for_each_threaded<E>(
        self,
        mut f: impl FnMut(Timestamp, &str, &Frame) -> Result<(), E>,
    ) -> (LogReader, Result<(), Stop<E>>) {
        use std::sync::mpsc::{TryRecvError, channel, sync_channel};
        type Item = (Timestamp, u16, Frame);
        struct Batch {
            items: Vec<Item>,
            new_ifaces: Vec<String>,
            end: Option<Result<(), LogError>>,
        }
        let (tx, rx) = sync_channel::<Batch>(4);
        let (back_tx, back_rx) = channel::<Vec<Item>>();
        for _ in 0..5 {
            let _ = back_tx.send(Vec::with_capacity(BATCH));
        }
        let mut reader = self;
        let worker = std::thread::spawn(move || {
            let mut names: Vec<String> = Vec::new();
            let mut items = back_rx.recv().unwrap_or_default();
            let mut new_ifaces = Vec::new();
            // The interface of the frame before: most logs have one, so the
            // search of `names` is seldom needed.
            let mut last = usize::MAX;
            let r = reader.for_each(|t, iface, frame| {
                let ix = if names.get(last).is_some_and(|n| n == iface) {
                    last
                } else {
                    last = match names.iter().position(|n| n == iface) {
                        Some(i) => i,
                        None => {
                            names.push(iface.to_owned());
                            new_ifaces.push(iface.to_owned());
                            names.len() - 1
                        }
                    };
                    last
                };
                items.push((t, ix.min(u16::MAX as usize) as u16, *frame));
                if items.len() == BATCH {
                    let next = match back_rx.try_recv() {
                        Ok(v) => v,
                        Err(TryRecvError::Empty) => back_rx.recv().map_err(|_| ())?,
                        Err(TryRecvError::Disconnected) => return Err(()),
                    };
                    let full = std::mem::replace(&mut items, next);
                    tx.send(Batch {
                        items: full,
                        new_ifaces: std::mem::take(&mut new_ifaces),
                        end: None,
                    })
                    .map_err(|_| ())?;
                }
                Ok(())
            });
            let end = match r {
                Ok(()) => Some(Ok(())),
                Err(Stop::Log(e)) => Some(Err(e)),
                // The consumer stopped: nobody is listening any more.
                Err(Stop::Callback(())) => None,
            };
            if end.is_some() {
                let _ = tx.send(Batch { items, new_ifaces, end });
            }
            reader
        });
        let mut names: Vec<String> = Vec::new();
        let mut result = Ok(());
        'outer: while let Ok(b) = rx.recv() {
            names.extend(b.new_ifaces);
            for (t, ix, frame) in &b.items {
                let iface = names.get(*ix as usize).map(String::as_str).unwrap_or("");
                if let Err(e) = f(*t, iface, frame) {
                    result = Err(Stop::Callback(e));
                    break 'outer;
                }
            }
            match b.end {
                Some(Ok(())) => break,
                Some(Err(e)) => {
                    result = Err(Stop::Log(e));
                    break;
                }
                None => {
                    let mut v = b.items;
                    v.clear();
                    let _ = back_tx.send(v);
                }
            }
        }
        drop(rx);
        drop(back_tx);
        match worker.join() {
            Ok(reader) => (reader, result),
            Err(p) => std::panic::resume_unwind(p),
        }
    }

    /// The size of the source in bytes, when known.
    pub fn total_bytes(&self) -> Option<u64> {
        self.total
    }

    /// Bad lines, messages, objects or records skipped so far (lenient mode).
    pub fn skipped(&self) -> u64 {
        self.source().skipped()
    }

    /// Event lines that carry no frame (ASC's chip status, statistics,
    /// transmit requests, ...), skipped so far by kind: (kind, count).
    pub fn events(&self) -> Vec<(&'static str, u64)> {
        self.source().events()
    }

    /// Where and why the last skip happened (lenient mode).
    pub fn last_skipped(&self) -> Option<String> {
        self.source().last_skipped()
    }

    /// For an MCAP, BLF or MDF file that ended early: `(offset of the torn
    /// record, object or block, file length)`.
    pub fn truncation(&self) -> Option<(u64, u64)> {
        self.source().truncation()
    }

    /// The next frame, `None` at the end. After an error (strict mode) the
    /// reader yields `None`.
    pub fn next_record(&mut self) -> Option<Result<LogRecord<'_>, LogError>> {
        if self.done {
            return None;
        }
        let src: &mut dyn FormatSource = match &mut self.src {
            Source::Candump(r) => r,
            Source::Other(r) => r.as_mut(),
        };
        let next = src.next_record(&self.name);
        if !matches!(next, Some(Ok(_))) {
            self.done = true;
        }
        next
    }
}
