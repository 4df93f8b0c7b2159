//! Bus logs of either format as one stream of frames: the source every
//! `srxcan` command that takes a LOG reads (`decode`, `convert`, `stats`,
//! `play`).
//!
//! [`LogReader::open`] takes a path (or `-` for standard input) and detects
//! the format from the first bytes: the MCAP magic `\x89MCAP0\r\n` means
//! [MCAP](crate::log::mcap) (the `/can/raw` channel is read), anything else
//! is a [`candump -L`](crate::log::candump) log. A file named `*.mcap` that
//! lacks the magic is refused rather than misread as text.
//!
//! Reading streams in constant memory: one line buffer for candump, one
//! chunk at a time for MCAP. [`LogReader::next_record`] yields
//! [`LogRecord`]s that borrow the interface name from the reader; no record
//! allocates for candump input.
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
//! MCAP recordings carry no interface name; their frames report
//! [`MCAP_IFACE`].
//!
//! ```
//! use srx_driver::replay::LogReader;
//! let log = "(1.000000) vcan0 020#01000000\n(1.001000) vcan0 020#02000000\n";
//! let mut r = LogReader::from_reader("example", Box::new(std::io::Cursor::new(log)), false, None).unwrap();
//! let mut n = 0;
//! while let Some(rec) = r.next_record() {
//!     let rec = rec?;
//!     assert_eq!(rec.iface, "vcan0");
//!     n += 1;
//! }
//! assert_eq!(n, 2);
//! # Ok::<(), srx_driver::replay::LogError>(())
//! ```

use crate::frame::{Frame, Timestamp};
use crate::log::candump::{CandumpError, CandumpReader, LineErrorKind};
use crate::log::mcap::{McapError, McapFrameReader, ReadEnd};
use std::io::{self, BufRead, BufReader, Read};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// The 8 bytes every MCAP file starts (and ends) with.
pub const MCAP_MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// The interface name reported for frames read from an MCAP recording.
pub const MCAP_IFACE: &str = "mcap";
/// Read buffer size.
const BUF_LEN: usize = 1 << 20;

/// The two log formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogFormat {
    /// `candump -L` text.
    Candump,
    /// MCAP with a `/can/raw` channel.
    Mcap,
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
}

/// Errors reading a log. Each names the log and the place in it.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file cannot be opened.
    #[error("{name}: cannot open the log: {source}")]
    Open {
        name: String,
        #[source]
        source: io::Error,
    },
    /// A file named `.mcap` without the MCAP magic.
    #[error(
        "{name}: named .mcap but does not start with the MCAP magic (\\x89MCAP0\\r\\n): not an MCAP file, or damaged at the start"
    )]
    NotMcap { name: String },
    /// A bad candump line or a read error.
    #[error("{name}: {source}")]
    Candump {
        name: String,
        #[source]
        source: CandumpError,
    },
    /// A malformed MCAP record or `/can/raw` message.
    #[error("{name}: {source}")]
    Mcap {
        name: String,
        #[source]
        source: McapError,
    },
    /// The MCAP file ends inside a record (strict mode).
    #[error(
        "{name}: the MCAP file ends early, inside the record at offset {offset} (file length {file_len}): every complete chunk before it was read; use --lenient to accept a truncated recording"
    )]
    Truncated { name: String, offset: u64, file_len: u64 },
}

impl LogError {
    /// True for an error that only says the file ended early.
    pub fn is_truncation(&self) -> bool {
        matches!(self, LogError::Truncated { .. })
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

enum Source {
    Candump(CandumpReader<BufReader<Counting>>),
    Mcap(Box<McapFrameReader<BufReader<Counting>>>),
}

/// A streaming reader of either log format (see the [module docs](self)).
pub struct LogReader {
    name: String,
    src: Source,
    lenient: bool,
    read: Arc<AtomicU64>,
    total: Option<u64>,
    mcap_skipped: u64,
    mcap_last_skip: Option<String>,
    truncation: Option<(u64, u64)>,
    done: bool,
}

impl LogReader {
    /// Opens `path` (`-` is standard input) and detects its format.
    pub fn open(path: &str, lenient: bool) -> Result<Self, LogError> {
        if path == "-" {
            return Self::from_reader("<stdin>", Box::new(io::stdin()), lenient, None);
        }
        let file = std::fs::File::open(path).map_err(|source| LogError::Open {
            name: path.to_owned(),
            source,
        })?;
        let total = file.metadata().ok().map(|m| m.len());
        let named_mcap = std::path::Path::new(path)
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
        let r = Self::from_reader(path, Box::new(file), lenient, total)?;
        if named_mcap && r.format() != LogFormat::Mcap {
            return Err(LogError::NotMcap { name: path.to_owned() });
        }
        Ok(r)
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
        let is_mcap = if head.len() >= MCAP_MAGIC.len() {
            head.starts_with(MCAP_MAGIC)
        } else {
            !head.is_empty() && MCAP_MAGIC.starts_with(head)
        };
        let src = if is_mcap {
            Source::Mcap(Box::new(McapFrameReader::new(buf)))
        } else {
            let mut r = CandumpReader::new(buf);
            r.set_lenient(lenient);
            Source::Candump(r)
        };
        Ok(LogReader {
            name: name.to_owned(),
            src,
            lenient,
            read,
            total,
            mcap_skipped: 0,
            mcap_last_skip: None,
            truncation: None,
            done: false,
        })
    }

    /// The log's name as used in errors.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The detected format.
    pub fn format(&self) -> LogFormat {
        match self.src {
            Source::Candump(_) => LogFormat::Candump,
            Source::Mcap(_) => LogFormat::Mcap,
        }
    }

    /// Bytes read from the source so far (read-ahead included).
    pub fn bytes_read(&self) -> u64 {
        self.read.load(Ordering::Relaxed)
    }

    /// The size of the source in bytes, when known.
    pub fn total_bytes(&self) -> Option<u64> {
        self.total
    }

    /// Bad candump lines or bad `/can/raw` messages skipped so far (lenient mode).
    pub fn skipped(&self) -> u64 {
        match &self.src {
            Source::Candump(r) => r.skipped(),
            Source::Mcap(_) => self.mcap_skipped,
        }
    }

    /// Where and why the last skip happened (lenient mode).
    pub fn last_skipped(&self) -> Option<String> {
        match &self.src {
            Source::Candump(r) => r
                .last_skipped()
                .map(|(line, kind): (u64, LineErrorKind)| format!("line {line}: {kind}")),
            Source::Mcap(_) => self.mcap_last_skip.clone(),
        }
    }

    /// For an MCAP file that ended early: `(offset of the torn record, file length)`.
    pub fn truncation(&self) -> Option<(u64, u64)> {
        self.truncation
    }

    /// The next frame, `None` at the end. After an error (strict mode) the
    /// reader yields `None`.
    pub fn next_record(&mut self) -> Option<Result<LogRecord<'_>, LogError>> {
        if self.done {
            return None;
        }
        let LogReader {
            name,
            src,
            lenient,
            mcap_skipped,
            mcap_last_skip,
            truncation,
            done,
            ..
        } = self;
        match src {
            Source::Candump(r) => match r.next_record() {
                Some(Ok(rec)) => Some(Ok(LogRecord {
                    t: rec.t,
                    iface: rec.iface,
                    frame: rec.frame,
                })),
                Some(Err(source)) => {
                    *done = true;
                    Some(Err(LogError::Candump {
                        name: name.clone(),
                        source,
                    }))
                }
                None => {
                    *done = true;
                    None
                }
            },
            Source::Mcap(r) => loop {
                match r.next() {
                    Some(Ok((t, frame))) => {
                        return Some(Ok(LogRecord {
                            t,
                            iface: MCAP_IFACE,
                            frame,
                        }));
                    }
                    Some(Err(e @ McapError::BadFrame { .. })) if *lenient => {
                        *mcap_skipped += 1;
                        *mcap_last_skip = Some(e.to_string());
                    }
                    Some(Err(source)) => {
                        *done = true;
                        return Some(Err(LogError::Mcap {
                            name: name.clone(),
                            source,
                        }));
                    }
                    None => {
                        *done = true;
                        if let Some(ReadEnd::Truncated {
                            offset,
                            file_len,
                            data_end_seen,
                        }) = r.end()
                        {
                            *truncation = Some((offset, file_len));
                            // Only the summary missing: every message was read.
                            if !*lenient && !data_end_seen {
                                return Some(Err(LogError::Truncated {
                                    name: name.clone(),
                                    offset,
                                    file_len,
                                }));
                            }
                        }
                        return None;
                    }
                }
            },
        }
    }
}
