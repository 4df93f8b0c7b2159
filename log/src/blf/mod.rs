//! Vector BLF (binary logging format): a streaming reader and a writer of
//! the CAN objects in it.
//!
//! A BLF file is a file header (signature `LOGG`, 144 bytes as written by
//! Vector's tools and python-can) followed by objects, each starting with the
//! signature `LOBJ`. Almost all are `LOG_CONTAINER` objects (type 10) whose
//! payload, zlib-compressed or stored, is a stream of further objects; an
//! inner object may start in one container and end in the next. No
//! specification is published; the layout here follows python-can's
//! `can/io/blf.py` and Toby Lorenz' `vector_blf` library, which it cites.
//!
//! # Reading
//!
//! [`BlfReader`] yields the CAN objects as [`BlfFrame`]s and skips every
//! other object type:
//!
//! | object | type | becomes |
//! |---|---|---|
//! | `CAN_MESSAGE`, `CAN_MESSAGE2` | 1, 86 | classic data or remote frame (a DLC 9..=15 is kept as [`Frame::len8_dlc`]) |
//! | `CAN_ERROR_EXT` | 73 | an error frame whose class bits are the object's id field, as python-can maps it |
//! | `CAN_FD_MESSAGE`, `CAN_FD_MESSAGE_64` | 100, 101 | an FD frame (BRS, ESI kept), or a classic frame when the EDL bit is clear |
//!
//! The id's bit 31 marks a 29-bit id; the direction flag (Tx) becomes
//! [`FrameDir::Tx`], its absence [`FrameDir::Rx`]. The object's channel
//! (1-based) is [`BlfFrame::channel`]; the [one log reader](crate::read)
//! names channel `c` interface `can{c-1}` ([`channel_iface`]), the name
//! python-can gives the same frame when it converts a BLF to a candump log.
//!
//! Times: the file header's measurement start (a Windows `SYSTEMTIME`, read
//! as UTC, to the millisecond) plus the object's timestamp, in units of
//! 10 µs when the object's flags are exactly 1 and of 1 ns otherwise (as
//! python-can reads them). A file whose start time is zero or not a valid
//! date after 1970 gives times relative to the measurement start.
//!
//! Memory is constant whatever the file says: one 256 KiB buffer of
//! decompressed data, filled from the current container as parsing needs it
//! (a container is never held whole, so its size fields allocate nothing).
//! Sizes are still capped, to catch damage early: a container object may be
//! at most [`MAX_CONTAINER`] bytes, a container's data
//! [`MAX_UNCOMPRESSED`], any inner object [`MAX_OBJECT`] and a CAN object
//! [`MAX_CAN_OBJECT`]. Every error names the byte offset: the file offset
//! for the file header and the top-level objects, the container's file
//! offset and the offset in its decompressed data for an inner object.
//!
//! In lenient mode damage is skipped and counted ([`BlfReader::skipped`]):
//! a CAN object whose fields make no frame is dropped; after a damaged
//! inner object reading resumes at the next `LOBJ` signature in the
//! decompressed stream; a container whose zlib data is damaged, or a top-level object
//! without its signature, is skipped by scanning the file for the next
//! `LOBJ`. A file that ends inside an object (a crashed recording) is not an
//! error in lenient mode: every object before the tear is read and
//! [`BlfReader::end`] says where it stopped. In strict mode (the default)
//! the first damage is an error, and a truncated file an error after the last
//! complete object's frame. Frames are given as their container is
//! decompressed, so those before a damaged spot in a container (or a wrong
//! zlib checksum at its end) have been given when the damage is found.
//!
//! # Writing
//!
//! [`BlfWriter`] writes what python-can's `BLFWriter` writes: a 144-byte
//! header (rewritten at the end with the sizes, the object count and the
//! start and stop times), and zlib-compressed containers of 128 KiB of
//! objects each (the last one shorter), objects spanning containers.
//! Classic frames become `CAN_MESSAGE`, FD frames `CAN_FD_MESSAGE`, error
//! frames `CAN_ERROR_EXT` (class bits in the id field), every object with a
//! nanosecond timestamp relative to the first frame's time truncated to the
//! millisecond (the header's start time). Interfaces become channels by
//! [`iface_channel`]: a name ending in a number `N` (`can0`, `vcan1`) is
//! channel `N + 1`, any other name the first channel no numbered name took.
//!
//! ```
//! use srx_protocol::frame::{Frame, Timestamp};
//! use srx_log::blf::{BlfReader, BlfWriter};
//! use srx_log::mcap::FrameDir;
//! let t = Timestamp(1_765_000_000_123_456_000);
//! let mut w = BlfWriter::new(std::io::Cursor::new(Vec::new()))?;
//! w.write(t, "can1", &Frame::new(0x123, &[1, 2, 3])?, Some(FrameDir::Tx))?;
//! let (file, _) = w.finish()?;
//! let mut r = BlfReader::new(std::io::Cursor::new(file.into_inner()), false)?;
//! let f = r.next_frame().expect("one frame")?;
//! assert_eq!((f.t, f.channel, f.frame.id, f.dir), (t, 2, 0x123, FrameDir::Tx));
//! assert!(r.next_frame().is_none());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::mcap::FrameDir;
use flate2::{Compress, Compression, Decompress, FlushCompress, FlushDecompress, Status};
use srx_protocol::frame::{CANFD_MAX_LEN, EFF_MAX_ID, Frame, FrameError, FrameKind, Timestamp};
use std::fmt;
use std::io::{self, BufRead, Seek, SeekFrom, Write};

/// The 4 bytes a BLF file starts with.
pub const BLF_MAGIC: &[u8; 4] = b"LOGG";
/// The 4 bytes every object starts with.
const OBJ_MAGIC: &[u8; 4] = b"LOBJ";
/// Size of the file header as written \[bytes\].
const FILE_HEADER_LEN: usize = 144;
/// The fields of the file header that are read \[bytes\].
const FILE_HEADER_FIELDS: usize = 72;
/// Largest file header accepted \[bytes\].
const MAX_FILE_HEADER: u32 = 1 << 16;
/// Object header base: signature, header size, header version, object size, type.
const OBJ_BASE_LEN: usize = 16;
/// Object header base plus the version 1 header (flags, client, version, time).
const OBJ_V1_LEN: usize = 32;
/// Object header base plus the version 2 header.
const OBJ_V2_LEN: usize = 40;
/// Container header after the object header base: method, sizes.
const CONTAINER_HEADER_LEN: usize = 16;
/// Largest container object accepted (its compressed size) \[bytes\].
pub const MAX_CONTAINER: u64 = 64 << 20;
/// Largest decompressed container accepted \[bytes\].
pub const MAX_UNCOMPRESSED: u64 = 64 << 20;
/// Largest inner object accepted (objects of other types are skipped
/// without being held) \[bytes\].
pub const MAX_OBJECT: u32 = 16 << 20;
/// Largest CAN object accepted \[bytes\] (the largest real one,
/// `CAN_FD_MESSAGE_64` with 64 data bytes, is about 150).
pub const MAX_CAN_OBJECT: u32 = 4096;
/// The decompressed-data buffer at its largest \[bytes\].
const INNER_BUF: usize = 256 << 10;
/// The decompressed-data buffer at the start \[bytes\]: it doubles each
/// time it has been used up, to [`INNER_BUF`], so a small file (or a
/// fuzzer's input) does not pay for zeroing the whole buffer.
const INNER_BUF_START: usize = 4 << 10;
/// Decompressed data per container the writer puts in one container \[bytes\].
pub const CONTAINER_LEN: usize = 128 << 10;

const CAN_MESSAGE: u32 = 1;
const LOG_CONTAINER: u32 = 10;
const CAN_ERROR_EXT: u32 = 73;
const CAN_MESSAGE2: u32 = 86;
const CAN_FD_MESSAGE: u32 = 100;
const CAN_FD_MESSAGE_64: u32 = 101;

const NO_COMPRESSION: u16 = 0;
const ZLIB_DEFLATE: u16 = 2;

/// Bit 31 of an object's id: a 29-bit id.
const CAN_MSG_EXT: u32 = 0x8000_0000;
/// `CAN_MESSAGE` flags: sent (Tx).
const DIR_TX: u8 = 0x01;
/// `CAN_MESSAGE` flags: remote frame.
const REMOTE_FLAG: u8 = 0x80;
/// `CAN_FD_MESSAGE` FD flags.
const EDL: u8 = 0x1;
const BRS: u8 = 0x2;
const ESI: u8 = 0x4;
/// `CAN_FD_MESSAGE_64` flags.
const FD64_REMOTE: u32 = 0x0010;
const FD64_EDL: u32 = 0x1000;
const FD64_BRS: u32 = 0x2000;
const FD64_ESI: u32 = 0x4000;
/// Object flags: timestamp in 10 µs units (otherwise 1 ns).
const TIME_TEN_MICS: u32 = 1;
const TIME_ONE_NANS: u32 = 2;
/// Unix time of 1990-01-01: earlier first frames are written with no start
/// time (as python-can does), their times as they are.
const MIN_START_SECS: u64 = 631_152_000;

/// The interface name the log reader gives BLF channel `channel` (1-based):
/// `can{channel-1}`, and `can` for channel 0 (no channel).
pub fn channel_iface(channel: u16) -> String {
    match channel {
        0 => "can".to_owned(),
        c => format!("can{}", c - 1),
    }
}

/// The BLF channel (1-based) of an interface named `iface` when its name
/// ends in a number `N` (`can0`, `vcan1`): `N + 1`. `None` for other names
/// (the writer gives those the first free channel).
pub fn iface_channel(iface: &str) -> Option<u16> {
    let digits = iface.len() - iface.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    if digits == 0 {
        return None;
    }
    let n: u32 = iface[iface.len() - digits..].parse().ok()?;
    u16::try_from(n + 1).ok()
}

/// A CAN frame read from a BLF file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlfFrame {
    /// Measurement start plus the object's timestamp (see the module docs).
    pub t: Timestamp,
    /// The object's channel (1-based; 0 when the writer gave none).
    pub channel: u16,
    /// The frame.
    pub frame: Frame,
    /// Sent (Tx) or received (Rx), from the object's direction flag.
    pub dir: FrameDir,
    /// File offset \[bytes\] of the log container the object starts in.
    pub container: u64,
    /// Offset \[bytes\] of the object in that container's decompressed data.
    pub offset: u64,
}

/// How a read ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReadEnd {
    /// The whole file was read.
    Complete,
    /// The file ends inside the object (a container, or an object inside the
    /// last container) that starts at file offset `offset`: every object
    /// before it was read.
    Truncated {
        /// File offset \[bytes\] of the torn object (for an inner object: of
        /// the container it starts in).
        offset: u64,
        /// Length of the file \[bytes\] (the bytes read).
        file_len: u64,
    },
}

/// Errors reading a BLF file; each names the byte offset.
#[derive(Debug, thiserror::Error)]
pub enum BlfError {
    /// Reading the file failed.
    #[error("reading BLF at offset {offset}: {source}")]
    Io {
        /// File offset \[bytes\] of the read.
        offset: u64,
        /// What the OS said.
        source: io::Error,
    },
    /// The file header is not a BLF header.
    #[error("not a BLF file header: {what}")]
    BadHeader {
        /// What is wrong.
        what: String,
    },
    /// A top-level object is malformed.
    #[error("malformed BLF object at offset {offset}: {what}")]
    BadObject {
        /// File offset \[bytes\] of the object.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A log container cannot be decompressed.
    #[error("damaged BLF log container at offset {offset}: {what}")]
    BadContainer {
        /// File offset \[bytes\] of the container object.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// An object inside a container is malformed.
    #[error("malformed BLF object at offset {offset} of the log container at file offset {container}: {what}")]
    BadInner {
        /// File offset \[bytes\] of the container.
        container: u64,
        /// Offset \[bytes\] in its decompressed data.
        offset: u64,
        /// What is wrong.
        what: String,
    },
    /// A CAN object whose fields make no frame (skipped in lenient mode).
    #[error(
        "BLF CAN object (type {obj_type}) at offset {offset} of the log container at file offset {container}: {what}"
    )]
    BadFrame {
        /// File offset \[bytes\] of the container.
        container: u64,
        /// Offset \[bytes\] in its decompressed data.
        offset: u64,
        /// The object type.
        obj_type: u32,
        /// What is wrong.
        what: String,
    },
    /// The file ends inside an object (strict mode).
    #[error(
        "the BLF file ends early, inside the object at offset {offset} (file length {file_len}): every object before it was read"
    )]
    Truncated {
        /// File offset \[bytes\] of the torn object (see [`ReadEnd::Truncated`]).
        offset: u64,
        /// Length of the file \[bytes\].
        file_len: u64,
    },
}

/// The container being read.
#[derive(Clone, Copy)]
enum Cur {
    None,
    Stored,
    Zlib,
}

/// What [`BlfReader::fill`] found.
enum Fill {
    /// The bytes asked for are in the buffer.
    Ready,
    /// The stream of objects ended first.
    End,
    /// Damage was skipped (lenient): the buffer was emptied.
    Gap,
}

/// A streaming reader of the CAN frames of a BLF file (see the
/// [module docs](self)).
pub struct BlfReader<R: BufRead> {
    src: R,
    /// Bytes consumed from `src`.
    file_pos: u64,
    /// Measurement start \[ns since the Unix epoch\], 0 when none.
    start_ns: u64,
    lenient: bool,
    cur: Cur,
    /// File offset of the current container object.
    cur_offset: u64,
    /// Compressed (or stored) bytes of the current container not yet read.
    cur_remaining: u64,
    /// Padding after the current container.
    cur_padding: u64,
    /// Decompressed bytes the current container has given.
    cur_out: u64,
    /// (file offset, position in the object stream) of the current and the
    /// previous container, for places.
    containers: [(u64, u64); 2],
    inflate: Decompress,
    buf: Vec<u8>,
    pos: usize,
    end: usize,
    /// Position in the object stream of `buf[0]`.
    base: u64,
    /// After damage: look for the next `LOBJ` before parsing.
    resync: bool,
    /// `src` has ended (or was torn).
    src_done: bool,
    skipped: u64,
    last_skip: Option<String>,
    end_state: Option<ReadEnd>,
    done: bool,
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

fn u64_at(b: &[u8], i: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[i..i + 8]);
    u64::from_le_bytes(a)
}

/// Days since 1970-01-01 of the proleptic Gregorian date `y-m-d`: Howard
/// Hinnant's `days_from_civil` ("chrono-Compatible Low-Level Date
/// Algorithms", 2013).
fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m as i64 + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d as i64 - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The date `(y, m, d)` of day `z` since 1970-01-01: Hinnant's
/// `civil_from_days` (same source).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// A `SYSTEMTIME` (year, month, day of week, day, hour, minute, second,
/// millisecond) as nanoseconds since the Unix epoch, read as UTC; `None`
/// when it is not a valid date from 1970 on (the zeros of a file without a
/// start time) or lies past 2554, beyond u64 nanoseconds.
fn systemtime_to_ns(st: [u16; 8]) -> Option<u64> {
    let [year, month, _, day, hour, minute, second, ms] = st;
    let leap = (year % 4 == 0 && year % 100 != 0) || year % 400 == 0;
    let mdays = [31, if leap { 29 } else { 28 }, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    let valid = year >= 1970
        && (1..=12).contains(&month)
        && day >= 1
        && day <= mdays[usize::from(month - 1).min(11)]
        && hour < 24
        && minute < 60
        && second < 60
        && ms < 1000;
    if !valid {
        return None;
    }
    let days = days_from_civil(i64::from(year), u32::from(month), u32::from(day));
    let secs = days as u64 * 86_400 + u64::from(hour) * 3600 + u64::from(minute) * 60 + u64::from(second);
    secs.checked_mul(1_000_000_000)?.checked_add(u64::from(ms) * 1_000_000)
}

/// Nanoseconds since the Unix epoch as a `SYSTEMTIME` (UTC; truncated to the
/// millisecond; day of week 0 = Sunday).
fn ns_to_systemtime(ns: u64) -> [u16; 8] {
    let secs = ns / 1_000_000_000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let (y, m, d) = civil_from_days(days);
    let dow = (days + 4).rem_euclid(7); // 1970-01-01 was a Thursday
    [
        y.clamp(0, i64::from(u16::MAX)) as u16,
        m as u16,
        dow as u16,
        d as u16,
        (rem / 3600) as u16,
        (rem % 3600 / 60) as u16,
        (rem % 60) as u16,
        (ns / 1_000_000 % 1000) as u16,
    ]
}

impl<R: BufRead> BlfReader<R> {
    /// Reads the file header from `src`; `lenient` skips damage (see the
    /// [module docs](self)).
    pub fn new(mut src: R, lenient: bool) -> Result<Self, BlfError> {
        let mut h = [0u8; FILE_HEADER_FIELDS];
        let n = read_upto(&mut src, &mut h).map_err(|source| BlfError::Io { offset: 0, source })?;
        if n < h.len() {
            return Err(BlfError::BadHeader {
                what: format!(
                    "the file is {n} bytes long, shorter than a BLF file header ({FILE_HEADER_FIELDS} bytes)"
                ),
            });
        }
        if &h[..4] != BLF_MAGIC {
            return Err(BlfError::BadHeader {
                what: "it does not start with LOGG".to_owned(),
            });
        }
        let header_size = u32_at(&h, 4);
        if !(FILE_HEADER_FIELDS as u32..=MAX_FILE_HEADER).contains(&header_size) {
            return Err(BlfError::BadHeader {
                what: format!(
                    "header size {header_size} at offset 4 is not in {FILE_HEADER_FIELDS}..={MAX_FILE_HEADER}: damaged at the start"
                ),
            });
        }
        let mut st = [0u16; 8];
        for (i, v) in st.iter_mut().enumerate() {
            *v = u16_at(&h, 40 + 2 * i);
        }
        let start_ns = systemtime_to_ns(st).unwrap_or(0);
        let rest = u64::from(header_size) - FILE_HEADER_FIELDS as u64;
        let skipped = skip(&mut src, rest).map_err(|source| BlfError::Io {
            offset: FILE_HEADER_FIELDS as u64,
            source,
        })?;
        if skipped < rest {
            return Err(BlfError::BadHeader {
                what: format!("the file ends inside its {header_size}-byte header"),
            });
        }
        Ok(BlfReader {
            src,
            file_pos: u64::from(header_size),
            start_ns,
            lenient,
            cur: Cur::None,
            cur_offset: 0,
            cur_remaining: 0,
            cur_padding: 0,
            cur_out: 0,
            containers: [(0, 0); 2],
            inflate: Decompress::new(true),
            buf: vec![0u8; INNER_BUF_START],
            pos: 0,
            end: 0,
            base: 0,
            resync: false,
            src_done: false,
            skipped: 0,
            last_skip: None,
            end_state: None,
            done: false,
        })
    }

    /// The measurement start from the file header \[ns since the Unix
    /// epoch\]; 0 when the file has none.
    pub fn start(&self) -> Timestamp {
        Timestamp(self.start_ns)
    }

    /// Damaged objects and containers skipped so far (lenient mode).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// What the last skip was (lenient mode).
    pub fn last_skipped(&self) -> Option<&str> {
        self.last_skip.as_deref()
    }

    /// How the read ended, once [`next_frame`](Self::next_frame) has returned `None`.
    pub fn end(&self) -> Option<ReadEnd> {
        self.end_state
    }

    /// Bytes of the file read so far.
    pub fn position(&self) -> u64 {
        self.file_pos
    }

    /// The next frame; `None` at the end (then see [`end`](Self::end)). After
    /// an error the reader yields `None`.
    pub fn next_frame(&mut self) -> Option<Result<BlfFrame, BlfError>> {
        loop {
            if self.done {
                return None;
            }
            match self.step() {
                Ok(Some(f)) => return Some(Ok(f)),
                Ok(None) => {}
                Err(e @ (BlfError::BadFrame { .. } | BlfError::BadInner { .. })) if self.lenient => {
                    if matches!(e, BlfError::BadInner { .. }) {
                        self.resync = true;
                        self.pos = (self.pos + 1).min(self.end);
                    }
                    self.note_skip(&e);
                }
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
    }

    fn note_skip(&mut self, e: &BlfError) {
        self.skipped += 1;
        self.last_skip = Some(e.to_string());
    }

    /// Where the object at stream position `p` is: (container file offset,
    /// offset in its data).
    fn place(&self, p: u64) -> (u64, u64) {
        let [prev, cur] = self.containers;
        if p >= cur.1 {
            (cur.0, p - cur.1)
        } else {
            (prev.0, p.saturating_sub(prev.1))
        }
    }

    fn inner_err(&self, p: u64, what: String) -> BlfError {
        let (container, offset) = self.place(p);
        BlfError::BadInner {
            container,
            offset,
            what,
        }
    }

    /// Ends the read at a torn object that starts at stream position `p`
    /// (unless the file itself was found torn first).
    fn torn(&mut self, p: u64) -> Result<Option<BlfFrame>, BlfError> {
        self.done = true;
        let end = match self.end_state {
            Some(e @ ReadEnd::Truncated { .. }) => e,
            _ => ReadEnd::Truncated {
                offset: self.place(p).0,
                file_len: self.file_pos,
            },
        };
        self.end_state = Some(end);
        self.truncation_result(end)
    }

    fn truncation_result(&self, end: ReadEnd) -> Result<Option<BlfFrame>, BlfError> {
        match end {
            ReadEnd::Truncated { offset, file_len } if !self.lenient => Err(BlfError::Truncated { offset, file_len }),
            _ => Ok(None),
        }
    }

    /// One object: `Ok(Some)` a frame, `Ok(None)` nothing yet (an object of
    /// another type, a skip) or the end (then `done` is set).
    fn step(&mut self) -> Result<Option<BlfFrame>, BlfError> {
        if self.resync && !self.resync_scan()? {
            return self.finish_stream();
        }
        match self.fill(OBJ_BASE_LEN + 4)? {
            Fill::Ready => {}
            Fill::Gap => return Ok(None),
            Fill::End => {
                // Fewer than 20 bytes are left: padding, or a torn object.
                let rest = &self.buf[self.pos..self.end];
                if rest.len() >= 8 || rest.windows(4).any(|w| w == OBJ_MAGIC) {
                    let p = self.base + self.pos as u64;
                    return self.torn(p);
                }
                return self.finish_stream();
            }
        }
        // Objects are padded to 4 bytes; python-can looks for the signature
        // up to 4 bytes on.
        let b = &self.buf[self.pos..self.end];
        let Some(k) = (0..=4).find(|&k| &b[k..k + 4] == OBJ_MAGIC) else {
            let p = self.base + self.pos as u64;
            return Err(self.inner_err(
                p,
                "no object signature (LOBJ) where the next object should start".to_owned(),
            ));
        };
        self.pos += k;
        let p = self.base + self.pos as u64;
        let b = &self.buf[self.pos..self.end];
        let header_size = u16_at(b, 4) as u32;
        let header_version = u16_at(b, 6);
        let obj_size = u32_at(b, 8);
        let obj_type = u32_at(b, 12);
        if header_size < OBJ_BASE_LEN as u32 || obj_size < header_size {
            return Err(self.inner_err(
                p,
                format!("object size {obj_size} with header size {header_size}: damaged sizes"),
            ));
        }
        if obj_size > MAX_OBJECT {
            return Err(self.inner_err(
                p,
                format!("object size {obj_size} exceeds the {MAX_OBJECT}-byte cap: damaged size"),
            ));
        }
        let is_can = matches!(
            obj_type,
            CAN_MESSAGE | CAN_MESSAGE2 | CAN_ERROR_EXT | CAN_FD_MESSAGE | CAN_FD_MESSAGE_64
        );
        if !is_can {
            return match self.skip_inner(obj_size as u64)? {
                Fill::Ready | Fill::Gap => Ok(None),
                Fill::End => self.torn(p),
            };
        }
        if obj_size > MAX_CAN_OBJECT {
            return Err(self.inner_err(
                p,
                format!("CAN object (type {obj_type}) of {obj_size} bytes exceeds the {MAX_CAN_OBJECT}-byte cap: damaged size"),
            ));
        }
        match self.fill(obj_size as usize)? {
            Fill::Ready => {}
            Fill::Gap => return Ok(None),
            Fill::End => return self.torn(p),
        }
        let start = self.pos;
        self.pos += obj_size as usize;
        let min_header = match header_version {
            1 => OBJ_V1_LEN as u32,
            2 => OBJ_V2_LEN as u32,
            v => {
                return Err(self.frame_err(p, obj_type, format!("unknown object header version {v}")));
            }
        };
        if header_size < min_header {
            return Err(self.frame_err(
                p,
                obj_type,
                format!("header size {header_size} is too small for header version {header_version}"),
            ));
        }
        let o = &self.buf[start..start + obj_size as usize];
        let flags = u32_at(o, 16);
        let ts = u64_at(o, 24);
        let rel = if flags == TIME_TEN_MICS {
            ts.saturating_mul(10_000)
        } else {
            ts
        };
        let t = Timestamp(self.start_ns.saturating_add(rel));
        match parse_can(obj_type, o, header_size as usize) {
            Ok((channel, frame, dir)) => {
                let (container, offset) = self.place(p);
                Ok(Some(BlfFrame {
                    t,
                    channel,
                    frame,
                    dir,
                    container,
                    offset,
                }))
            }
            Err(what) => Err(self.frame_err(p, obj_type, what)),
        }
    }

    fn frame_err(&self, p: u64, obj_type: u32, what: String) -> BlfError {
        let (container, offset) = self.place(p);
        BlfError::BadFrame {
            container,
            offset,
            obj_type,
            what,
        }
    }

    /// The object stream has ended cleanly (or after a torn file: see
    /// `end_state`).
    fn finish_stream(&mut self) -> Result<Option<BlfFrame>, BlfError> {
        self.done = true;
        match self.end_state {
            Some(e @ ReadEnd::Truncated { .. }) => self.truncation_result(e),
            _ => {
                self.end_state = Some(ReadEnd::Complete);
                Ok(None)
            }
        }
    }

    /// Skips `n` bytes of the object stream without holding them.
    fn skip_inner(&mut self, mut n: u64) -> Result<Fill, BlfError> {
        loop {
            let have = (self.end - self.pos) as u64;
            if have >= n {
                self.pos += n as usize;
                return Ok(Fill::Ready);
            }
            n -= have;
            self.pos = self.end;
            match self.fill(1)? {
                Fill::Ready => {}
                other => return Ok(other),
            }
        }
    }

    /// After damage: moves to the next `LOBJ` in the stream. False when the
    /// stream ended first.
    fn resync_scan(&mut self) -> Result<bool, BlfError> {
        loop {
            if let Some(i) = memchr::memmem::find(&self.buf[self.pos..self.end], OBJ_MAGIC) {
                self.pos += i;
                self.resync = false;
                return Ok(true);
            }
            // Keep the last 3 bytes: a signature may straddle the refill.
            self.pos = self.pos.max(self.end.saturating_sub(3));
            let want = self.end - self.pos + 1;
            match self.fill(want)? {
                Fill::Ready | Fill::Gap => {}
                Fill::End => return Ok(false),
            }
        }
    }

    /// Makes at least `need` bytes (at most [`INNER_BUF`]) available at `pos`,
    /// reading containers as needed.
    fn fill(&mut self, need: usize) -> Result<Fill, BlfError> {
        if self.end - self.pos >= need {
            return Ok(Fill::Ready);
        }
        if self.pos + need > self.buf.len() {
            self.buf.copy_within(self.pos..self.end, 0);
            self.base += self.pos as u64;
            self.end -= self.pos;
            self.pos = 0;
            // A buffer used up: the file is longer than it, so it grows
            // (amortised, as a Vec does), up to INNER_BUF.
            if self.buf.len() < INNER_BUF {
                let grown = (self.buf.len() * 2).max(need).min(INNER_BUF);
                self.buf.resize(grown, 0);
            }
        }
        while self.end - self.pos < need {
            match self.cur {
                Cur::None => {
                    if self.src_done {
                        return Ok(Fill::End);
                    }
                    match self.next_container()? {
                        Fill::Ready => {}
                        Fill::End => return Ok(Fill::End),
                        Fill::Gap => return Ok(self.gap()),
                    }
                }
                Cur::Stored | Cur::Zlib => match self.read_container() {
                    Ok(()) => {}
                    Err(e @ BlfError::BadContainer { .. }) if self.lenient => {
                        self.note_skip(&e);
                        let rest = self.cur_remaining + self.cur_padding;
                        self.cur = Cur::None;
                        self.skip_src(rest, self.cur_padding, self.cur_offset)?;
                        return Ok(self.gap());
                    }
                    Err(e) => return Err(e),
                },
            }
        }
        Ok(Fill::Ready)
    }

    /// Drops what the buffer holds (it belongs to damaged data) and looks
    /// for the next object signature.
    fn gap(&mut self) -> Fill {
        self.base += self.end as u64;
        self.pos = 0;
        self.end = 0;
        self.resync = true;
        Fill::Gap
    }

    /// Decompresses (or copies) more of the current container into the buffer.
    fn read_container(&mut self) -> Result<(), BlfError> {
        let input = match self.src.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => return Ok(()),
            Err(source) => {
                return Err(BlfError::Io {
                    offset: self.file_pos,
                    source,
                });
            }
        };
        let avail = input.len().min(self.cur_remaining.min(usize::MAX as u64) as usize);
        let input = &input[..avail];
        let out = &mut self.buf[self.end..];
        let (consumed, produced, stream_end) = match self.cur {
            Cur::Stored => {
                if avail == 0 && self.cur_remaining == 0 {
                    (0, 0, true)
                } else {
                    let k = avail.min(out.len());
                    out[..k].copy_from_slice(&input[..k]);
                    (k, k, false)
                }
            }
            _ => {
                let (i0, o0) = (self.inflate.total_in(), self.inflate.total_out());
                let status = self
                    .inflate
                    .decompress(input, out, FlushDecompress::None)
                    .map_err(|e| BlfError::BadContainer {
                        offset: self.cur_offset,
                        what: format!("zlib data: {e}"),
                    })?;
                let consumed = (self.inflate.total_in() - i0) as usize;
                let produced = (self.inflate.total_out() - o0) as usize;
                if consumed == 0 && produced == 0 && status != Status::StreamEnd && avail > 0 {
                    return Err(BlfError::BadContainer {
                        offset: self.cur_offset,
                        what: "the zlib stream makes no progress".to_owned(),
                    });
                }
                (consumed, produced, status == Status::StreamEnd)
            }
        };
        self.src.consume(consumed);
        self.file_pos += consumed as u64;
        self.cur_remaining -= consumed as u64;
        self.end += produced;
        self.cur_out += produced as u64;
        if self.cur_out > MAX_UNCOMPRESSED {
            return Err(BlfError::BadContainer {
                offset: self.cur_offset,
                what: format!("it decompresses to more than {MAX_UNCOMPRESSED} bytes"),
            });
        }
        if stream_end {
            // Done: skip any bytes after the zlib stream, and the padding.
            let rest = self.cur_remaining + self.cur_padding;
            self.cur = Cur::None;
            self.skip_src(rest, self.cur_padding, self.cur_offset)?;
            return Ok(());
        }
        if avail == 0 && produced == 0 {
            if self.cur_remaining == 0 {
                // The object's bytes are all read but zlib wants more.
                return Err(BlfError::BadContainer {
                    offset: self.cur_offset,
                    what: "the compressed data ends before the zlib stream does".to_owned(),
                });
            }
            // The file ends inside the container.
            self.tear(self.cur_offset);
        } else if matches!(self.cur, Cur::Stored) && self.cur_remaining == 0 {
            let pad = self.cur_padding;
            self.cur = Cur::None;
            self.skip_src(pad, pad, self.cur_offset)?;
        }
        Ok(())
    }

    /// The file ends inside the top-level object at `offset`.
    fn tear(&mut self, offset: u64) {
        self.cur = Cur::None;
        self.src_done = true;
        self.end_state = Some(ReadEnd::Truncated {
            offset,
            file_len: self.file_pos,
        });
    }

    /// Skips `n` bytes of the file, the last `pad` of them padding, of the
    /// object at `offset`. A file that ends before the padding is torn there;
    /// one that ends in the padding has simply ended.
    fn skip_src(&mut self, n: u64, pad: u64, offset: u64) -> Result<(), BlfError> {
        let k = skip(&mut self.src, n).map_err(|source| BlfError::Io {
            offset: self.file_pos,
            source,
        })?;
        self.file_pos += k;
        if k < n.saturating_sub(pad) {
            self.tear(offset);
        } else if k < n {
            self.src_done = true;
        }
        Ok(())
    }

    /// Reads top-level objects up to the next log container and starts it.
    /// `Ready`: a container started; `End`: the file ended (cleanly or torn);
    /// `Gap`: damage was skipped (lenient).
    fn next_container(&mut self) -> Result<Fill, BlfError> {
        let mut gap = false;
        loop {
            let offset = self.file_pos;
            let mut h = [0u8; OBJ_BASE_LEN + CONTAINER_HEADER_LEN];
            let n =
                read_upto(&mut self.src, &mut h[..OBJ_BASE_LEN]).map_err(|source| BlfError::Io { offset, source })?;
            self.file_pos += n as u64;
            if n == 0 {
                self.src_done = true;
                return Ok(if gap { Fill::Gap } else { Fill::End });
            }
            if n < OBJ_BASE_LEN {
                if h[..n].iter().all(|&b| b == 0) {
                    // Zero padding at the end of the file.
                    self.src_done = true;
                    return Ok(if gap { Fill::Gap } else { Fill::End });
                }
                self.tear(offset);
                return Ok(Fill::End);
            }
            let header_size = u16_at(&h, 4) as u64;
            let obj_size = u32_at(&h, 8) as u64;
            let obj_type = u32_at(&h, 12);
            let bad = if &h[..4] != OBJ_MAGIC {
                Some("no object signature (LOBJ)".to_owned())
            } else if obj_size < OBJ_BASE_LEN as u64 || obj_size < header_size {
                Some(format!(
                    "object size {obj_size} with header size {header_size}: damaged sizes"
                ))
            } else if obj_size > MAX_CONTAINER {
                Some(format!(
                    "object size {obj_size} exceeds the {MAX_CONTAINER}-byte cap: damaged size"
                ))
            } else if obj_type == LOG_CONTAINER && obj_size < (OBJ_BASE_LEN + CONTAINER_HEADER_LEN) as u64 {
                Some(format!("log container of {obj_size} bytes is shorter than its header"))
            } else {
                None
            };
            if let Some(what) = bad {
                let e = BlfError::BadObject { offset, what };
                if !self.lenient {
                    return Err(e);
                }
                self.note_skip(&e);
                gap = true;
                if !self.scan_src()? {
                    self.src_done = true;
                    return Ok(Fill::Gap);
                }
                continue;
            }
            let padding = obj_size % 4;
            if obj_type != LOG_CONTAINER {
                // A top-level object of another kind: not read.
                let rest = obj_size - OBJ_BASE_LEN as u64 + padding;
                self.skip_src(rest, padding, offset)?;
                if self.src_done {
                    return Ok(if gap { Fill::Gap } else { Fill::End });
                }
                continue;
            }
            let k = read_upto(&mut self.src, &mut h[OBJ_BASE_LEN..]).map_err(|source| BlfError::Io {
                offset: self.file_pos,
                source,
            })?;
            self.file_pos += k as u64;
            if k < CONTAINER_HEADER_LEN {
                self.tear(offset);
                return Ok(Fill::End);
            }
            let method = u16_at(&h, OBJ_BASE_LEN);
            self.cur_offset = offset;
            self.cur_remaining = obj_size - (OBJ_BASE_LEN + CONTAINER_HEADER_LEN) as u64;
            self.cur_padding = padding;
            self.cur_out = 0;
            let stream_pos = self.base + self.end as u64;
            self.containers = [self.containers[1], (offset, stream_pos)];
            self.cur = match method {
                NO_COMPRESSION => Cur::Stored,
                ZLIB_DEFLATE => {
                    self.inflate.reset(true);
                    Cur::Zlib
                }
                m => {
                    let e = BlfError::BadContainer {
                        offset,
                        what: format!("unknown compression method {m} (0: none and 2: zlib are known)"),
                    };
                    if !self.lenient {
                        return Err(e);
                    }
                    self.note_skip(&e);
                    self.skip_src(self.cur_remaining + padding, padding, offset)?;
                    self.cur = Cur::None;
                    gap = true;
                    continue;
                }
            };
            if matches!(self.cur, Cur::Stored) && self.cur_remaining == 0 {
                self.cur = Cur::None;
                self.skip_src(padding, padding, offset)?;
                continue;
            }
            return Ok(if gap { Fill::Gap } else { Fill::Ready });
        }
    }

    /// Lenient: skips file bytes up to the next `LOBJ` (left unread). False
    /// when the file ends first. A signature that straddles two reads of the
    /// buffered source is missed (the container after it is then skipped too).
    fn scan_src(&mut self) -> Result<bool, BlfError> {
        loop {
            let buf = match self.src.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(BlfError::Io {
                        offset: self.file_pos,
                        source,
                    });
                }
            };
            if buf.is_empty() {
                return Ok(false);
            }
            let (k, found) = match memchr::memmem::find(buf, OBJ_MAGIC) {
                Some(i) => (i, true),
                None => (buf.len(), false),
            };
            self.src.consume(k);
            self.file_pos += k as u64;
            if found {
                return Ok(true);
            }
        }
    }
}

/// The channel, frame and direction of CAN object `o` of type `obj_type`
/// whose header is `h` bytes (layouts: python-can's `CAN_MSG_STRUCT`,
/// `CAN_ERROR_EXT_STRUCT`, `CAN_FD_MSG_STRUCT`, `CAN_FD_MSG_64_STRUCT`).
fn parse_can(obj_type: u32, o: &[u8], h: usize) -> Result<(u16, Frame, FrameDir), String> {
    let body = &o[h..];
    let short = |need: usize| {
        if body.len() < need {
            Err(format!(
                "{} bytes after the header, fewer than the {need} this object type has",
                body.len()
            ))
        } else {
            Ok(())
        }
    };
    let ferr = |e: FrameError| e.to_string();
    let dir = |tx: bool| if tx { FrameDir::Tx } else { FrameDir::Rx };
    match obj_type {
        CAN_MESSAGE | CAN_MESSAGE2 => {
            short(16)?;
            let channel = u16_at(body, 0);
            let flags = body[2];
            let dlc = body[3];
            let raw_id = u32_at(body, 4);
            let frame = classic(raw_id, flags & REMOTE_FLAG != 0, dlc, &body[8..16])?;
            Ok((channel, frame, dir(flags & DIR_TX != 0)))
        }
        CAN_ERROR_EXT => {
            short(32)?;
            let channel = u16_at(body, 0);
            let dlc = usize::from(body[10]).min(8);
            let id = u32_at(body, 16) & EFF_MAX_ID;
            let frame = Frame::new_error(id, &body[24..24 + dlc]).map_err(ferr)?;
            Ok((channel, frame, FrameDir::Rx))
        }
        CAN_FD_MESSAGE => {
            short(84)?;
            let channel = u16_at(body, 0);
            let flags = body[2];
            let dlc = body[3];
            let raw_id = u32_at(body, 4);
            let fd_flags = body[13];
            let valid = usize::from(body[14]);
            let frame = if fd_flags & EDL != 0 {
                if valid > CANFD_MAX_LEN {
                    return Err(format!("{valid} valid data bytes, more than an FD frame has"));
                }
                fd(raw_id, fd_flags & BRS != 0, fd_flags & ESI != 0, &body[20..20 + valid])?
            } else {
                if valid > 8 && flags & REMOTE_FLAG == 0 {
                    return Err(format!("{valid} valid data bytes in a classic frame"));
                }
                let dlc = if flags & REMOTE_FLAG != 0 { dlc } else { valid as u8 };
                classic(raw_id, flags & REMOTE_FLAG != 0, dlc, &body[20..28])?
            };
            Ok((channel, frame, dir(flags & DIR_TX != 0)))
        }
        CAN_FD_MESSAGE_64 => {
            short(40)?;
            let channel = u16::from(body[0]);
            let dlc = body[1];
            let valid = usize::from(body[2]);
            let raw_id = u32_at(body, 4);
            let flags = u32_at(body, 12);
            let tx = body[34] != 0;
            let ext_data_offset = usize::from(body[35]);
            if valid > CANFD_MAX_LEN {
                return Err(format!("{valid} valid data bytes, more than an FD frame has"));
            }
            // python-can issue 1905: valid_bytes may exceed the data
            // present; the rest reads as zeros, as CANoe does.
            let field_end = if ext_data_offset != 0 { ext_data_offset } else { o.len() };
            let present = field_end.saturating_sub(h + 40).min(valid).min(body.len() - 40);
            let mut data = [0u8; CANFD_MAX_LEN];
            data[..present].copy_from_slice(&body[40..40 + present]);
            let frame = if flags & FD64_EDL != 0 {
                fd(raw_id, flags & FD64_BRS != 0, flags & FD64_ESI != 0, &data[..valid])?
            } else {
                let remote = flags & FD64_REMOTE != 0;
                if valid > 8 && !remote {
                    return Err(format!("{valid} valid data bytes in a classic frame"));
                }
                classic(raw_id, remote, if remote { dlc } else { valid as u8 }, &data[..8])?
            };
            Ok((channel, frame, dir(tx)))
        }
        t => Err(format!("object type {t} is not a CAN frame")),
    }
}

/// A classic data or remote frame from an object's raw id (bit 31: 29-bit),
/// DLC and 8 data bytes.
fn classic(raw_id: u32, remote: bool, dlc: u8, data: &[u8]) -> Result<Frame, String> {
    let ext = raw_id & CAN_MSG_EXT != 0;
    let id = raw_id & EFF_MAX_ID;
    if dlc > 15 {
        return Err(format!("DLC {dlc} is more than 15"));
    }
    let len = usize::from(dlc).min(8);
    let f = if remote {
        Frame::new_remote(id, ext, len)
    } else if ext {
        Frame::new_extended(id, &data[..len])
    } else {
        Frame::new(id, &data[..len])
    }
    .map_err(|e| e.to_string())?;
    if dlc > 8 {
        f.with_len8_dlc(dlc).map_err(|e| e.to_string())
    } else {
        Ok(f)
    }
}

fn fd(raw_id: u32, brs: bool, esi: bool, data: &[u8]) -> Result<Frame, String> {
    let flags = u8::from(brs) | u8::from(esi) << 1;
    Frame::new_fd(raw_id & EFF_MAX_ID, raw_id & CAN_MSG_EXT != 0, flags, data).map_err(|e| e.to_string())
}

/// Reads until `buf` is full or the source ends; the bytes read.
fn read_upto<R: BufRead>(src: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match src.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Skips up to `n` bytes; the bytes skipped (fewer when the source ends).
fn skip<R: BufRead>(src: &mut R, n: u64) -> io::Result<u64> {
    let mut left = n;
    while left > 0 {
        let buf = match src.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if buf.is_empty() {
            break;
        }
        let k = buf.len().min(left.min(usize::MAX as u64) as usize);
        src.consume(k);
        left -= k as u64;
    }
    Ok(n - left)
}

/// What a [`BlfWriter`] wrote.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BlfStats {
    /// Frames written.
    pub frames: u64,
    /// Log containers written.
    pub containers: u64,
    /// Frames earlier than the first frame's time (truncated to the
    /// millisecond), written at that time: BLF times cannot go before the
    /// measurement start.
    pub clamped: u64,
    /// The interfaces and the channels they were given, in order of first use.
    pub channels: Vec<(String, u16)>,
}

/// Errors writing a BLF file.
#[derive(Debug, thiserror::Error)]
pub enum BlfWriteError {
    /// Writing failed (disk full, ...).
    #[error("writing BLF failed: {0}")]
    Io(#[from] io::Error),
    /// Compressing a container failed.
    #[error("compressing a BLF log container failed: {0}")]
    Compress(String),
    /// More interfaces than BLF channels.
    #[error("interface {iface}: no BLF channel left (at most 65535)")]
    NoChannel {
        /// The interface that found none.
        iface: String,
    },
}

/// Writes CAN frames as a BLF file like python-can's (see the
/// [module docs](self)). Call [`finish`](Self::finish): it writes the last
/// container and the header's sizes and times.
pub struct BlfWriter<W: Write + Seek> {
    out: W,
    /// Objects not yet in a container.
    pending: Vec<u8>,
    zbuf: Vec<u8>,
    deflate: Compress,
    /// Write stored containers.
    stored: bool,
    /// Measurement start \[ns\], once the first frame fixed it.
    start: Option<u64>,
    stop: u64,
    file_size: u64,
    uncompressed: u64,
    objects: u64,
    stats: BlfStats,
    last: usize,
}

impl<W: Write + Seek> fmt::Debug for BlfWriter<W> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("BlfWriter")
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl<W: Write + Seek> BlfWriter<W> {
    /// Starts a BLF file in `out` (its header is rewritten by
    /// [`finish`](Self::finish), so `out` must be seekable), with zlib
    /// level 1: about six times as fast as python-can's default level 6
    /// (`cargo bench -p srx-driver --bench blf`), for somewhat larger files;
    /// readers see no difference. [`with_level`](Self::with_level) chooses.
    pub fn new(out: W) -> Result<Self, BlfWriteError> {
        Self::with_level(out, 1)
    }

    /// Like [`new`](Self::new) with zlib level `level` (1 fastest ..= 9
    /// smallest); 0 writes stored (uncompressed) containers.
    pub fn with_level(mut out: W, level: u32) -> Result<Self, BlfWriteError> {
        out.write_all(&[0u8; FILE_HEADER_LEN])?;
        Ok(BlfWriter {
            out,
            pending: Vec::with_capacity(CONTAINER_LEN + 256),
            zbuf: Vec::with_capacity(CONTAINER_LEN + CONTAINER_LEN / 8 + 1024),
            deflate: Compress::new(Compression::new(level.min(9)), true),
            stored: level == 0,
            start: None,
            stop: 0,
            file_size: FILE_HEADER_LEN as u64,
            uncompressed: FILE_HEADER_LEN as u64,
            objects: 0,
            stats: BlfStats::default(),
            last: usize::MAX,
        })
    }

    /// What was written so far.
    pub fn stats(&self) -> &BlfStats {
        &self.stats
    }

    fn channel(&mut self, iface: &str) -> Result<u16, BlfWriteError> {
        if let Some((name, c)) = self.stats.channels.get(self.last)
            && name == iface
        {
            return Ok(*c);
        }
        if let Some(i) = self.stats.channels.iter().position(|(n, _)| n == iface) {
            self.last = i;
            return Ok(self.stats.channels[i].1);
        }
        let c = match iface_channel(iface) {
            Some(c) => c,
            None => (1..=u16::MAX)
                .find(|c| !self.stats.channels.iter().any(|(_, k)| k == c))
                .ok_or_else(|| BlfWriteError::NoChannel {
                    iface: iface.to_owned(),
                })?,
        };
        self.stats.channels.push((iface.to_owned(), c));
        self.last = self.stats.channels.len() - 1;
        Ok(c)
    }

    /// Adds one frame seen at `t` on `iface`; `dir` `None` is written as received.
    pub fn write(
        &mut self,
        t: Timestamp,
        iface: &str,
        frame: &Frame,
        dir: Option<FrameDir>,
    ) -> Result<(), BlfWriteError> {
        let channel = self.channel(iface)?;
        let t = t.as_nanos();
        let start = *self.start.get_or_insert(if t / 1_000_000_000 < MIN_START_SECS {
            0
        } else {
            t - t % 1_000_000
        });
        if t < start {
            self.stats.clamped += 1;
        }
        self.stop = self.stop.max(t);
        let rel = t.saturating_sub(start);
        let mut raw_id = frame.id;
        if frame.extended {
            raw_id |= CAN_MSG_EXT;
        }
        let mut flags = if dir == Some(FrameDir::Tx) { DIR_TX } else { 0 };
        let mut body = [0u8; 84];
        let (obj_type, body_len) = match frame.kind {
            FrameKind::Data | FrameKind::Remote => {
                if frame.kind == FrameKind::Remote {
                    flags |= REMOTE_FLAG;
                }
                body[0..2].copy_from_slice(&channel.to_le_bytes());
                body[2] = flags;
                body[3] = frame.len8_dlc().unwrap_or(frame.len() as u8);
                body[4..8].copy_from_slice(&raw_id.to_le_bytes());
                body[8..8 + frame.data().len()].copy_from_slice(frame.data());
                (CAN_MESSAGE, 16)
            }
            FrameKind::Error => {
                body[0..2].copy_from_slice(&channel.to_le_bytes());
                body[10] = frame.len() as u8;
                body[16..20].copy_from_slice(&frame.id.to_le_bytes());
                body[24..24 + frame.data().len()].copy_from_slice(frame.data());
                (CAN_ERROR_EXT, 32)
            }
            FrameKind::Fd => {
                body[0..2].copy_from_slice(&channel.to_le_bytes());
                body[2] = flags;
                body[3] = fd_dlc(frame.len());
                body[4..8].copy_from_slice(&raw_id.to_le_bytes());
                let mut fdf = EDL;
                if frame.fd_flags & 1 != 0 {
                    fdf |= BRS;
                }
                if frame.fd_flags & 2 != 0 {
                    fdf |= ESI;
                }
                body[13] = fdf;
                body[14] = frame.len() as u8;
                body[20..20 + frame.len()].copy_from_slice(frame.data());
                (CAN_FD_MESSAGE, 84)
            }
        };
        let obj_size = (OBJ_V1_LEN + body_len) as u32;
        let p = &mut self.pending;
        p.extend_from_slice(OBJ_MAGIC);
        p.extend_from_slice(&(OBJ_V1_LEN as u16).to_le_bytes());
        p.extend_from_slice(&1u16.to_le_bytes());
        p.extend_from_slice(&obj_size.to_le_bytes());
        p.extend_from_slice(&obj_type.to_le_bytes());
        p.extend_from_slice(&TIME_ONE_NANS.to_le_bytes());
        p.extend_from_slice(&[0u8; 4]); // client index, object version
        p.extend_from_slice(&rel.to_le_bytes());
        p.extend_from_slice(&body[..body_len]);
        // Padding as python-can writes it (all these sizes are multiples of 4).
        p.resize(p.len() + body_len % 4, 0);
        self.objects += 1;
        self.stats.frames += 1;
        while self.pending.len() >= CONTAINER_LEN {
            self.flush_container(CONTAINER_LEN)?;
        }
        Ok(())
    }

    /// Compresses the first `len` pending bytes into one container.
    fn flush_container(&mut self, len: usize) -> Result<(), BlfWriteError> {
        if len == 0 {
            return Ok(());
        }
        self.zbuf.clear();
        self.deflate.reset();
        let input = &self.pending[..len];
        let mut consumed = 0usize;
        if self.stored {
            self.zbuf.extend_from_slice(input);
        }
        while !self.stored {
            if self.zbuf.capacity() - self.zbuf.len() < 1024 {
                self.zbuf.reserve(len / 4 + 1024);
            }
            let i0 = self.deflate.total_in();
            let status = self
                .deflate
                .compress_vec(&input[consumed..], &mut self.zbuf, FlushCompress::Finish)
                .map_err(|e| BlfWriteError::Compress(e.to_string()))?;
            consumed += (self.deflate.total_in() - i0) as usize;
            if status == Status::StreamEnd {
                break;
            }
        }
        let obj_size = (OBJ_BASE_LEN + CONTAINER_HEADER_LEN + self.zbuf.len()) as u32;
        let mut h = [0u8; OBJ_BASE_LEN + CONTAINER_HEADER_LEN];
        h[..4].copy_from_slice(OBJ_MAGIC);
        h[4..6].copy_from_slice(&(OBJ_BASE_LEN as u16).to_le_bytes());
        h[6..8].copy_from_slice(&1u16.to_le_bytes());
        h[8..12].copy_from_slice(&obj_size.to_le_bytes());
        h[12..16].copy_from_slice(&LOG_CONTAINER.to_le_bytes());
        let method = if self.stored { NO_COMPRESSION } else { ZLIB_DEFLATE };
        h[16..18].copy_from_slice(&method.to_le_bytes());
        h[24..28].copy_from_slice(&(len as u32).to_le_bytes());
        self.out.write_all(&h)?;
        self.out.write_all(&self.zbuf)?;
        let pad = [0u8; 3];
        self.out.write_all(&pad[..obj_size as usize % 4])?;
        self.file_size += u64::from(obj_size) + u64::from(obj_size % 4);
        self.uncompressed += (OBJ_BASE_LEN + CONTAINER_HEADER_LEN + len) as u64;
        self.pending.drain(..len);
        self.stats.containers += 1;
        Ok(())
    }

    /// Writes the last container and the file header; returns the output
    /// and what was written.
    pub fn finish(mut self) -> Result<(W, BlfStats), BlfWriteError> {
        let len = self.pending.len();
        self.flush_container(len)?;
        let mut h = [0u8; FILE_HEADER_LEN];
        h[..4].copy_from_slice(BLF_MAGIC);
        h[4..8].copy_from_slice(&(FILE_HEADER_LEN as u32).to_le_bytes());
        // Application id 0 (unknown) 0.0.0; binary log format 2.6.8.1, as python-can writes.
        h[12..16].copy_from_slice(&[2, 6, 8, 1]);
        h[16..24].copy_from_slice(&self.file_size.to_le_bytes());
        h[24..32].copy_from_slice(&self.uncompressed.to_le_bytes());
        h[32..36].copy_from_slice(&(self.objects.min(u64::from(u32::MAX)) as u32).to_le_bytes());
        let (start, stop) = match self.start {
            Some(s) if s > 0 => (ns_to_systemtime(s), ns_to_systemtime(self.stop)),
            _ => ([0; 8], [0; 8]),
        };
        for (i, v) in start.iter().chain(stop.iter()).enumerate() {
            h[40 + 2 * i..42 + 2 * i].copy_from_slice(&v.to_le_bytes());
        }
        self.out.seek(SeekFrom::Start(0))?;
        self.out.write_all(&h)?;
        self.out.seek(SeekFrom::End(0))?;
        self.out.flush()?;
        Ok((self.out, self.stats))
    }
}

/// The CAN FD DLC of a payload of `len` bytes (a valid FD length).
fn fd_dlc(len: usize) -> u8 {
    match len {
        0..=8 => len as u8,
        9..=12 => 9,
        13..=16 => 10,
        17..=20 => 11,
        21..=24 => 12,
        25..=32 => 13,
        33..=48 => 14,
        _ => 15,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    const T0: [u16; 8] = [2023, 11, 2, 14, 22, 13, 20, 0]; // 1_700_000_000 s
    const T0_NS: u64 = 1_700_000_000_000_000_000;

    fn file_header(start: [u16; 8]) -> Vec<u8> {
        let mut h = vec![0u8; FILE_HEADER_LEN];
        h[..4].copy_from_slice(BLF_MAGIC);
        h[4..8].copy_from_slice(&(FILE_HEADER_LEN as u32).to_le_bytes());
        for (i, v) in start.iter().enumerate() {
            h[40 + 2 * i..42 + 2 * i].copy_from_slice(&v.to_le_bytes());
        }
        h
    }

    /// An object with a version 1 or 2 header, padded as python-can pads.
    fn obj(obj_type: u32, version: u16, flags: u32, ts: u64, body: &[u8]) -> Vec<u8> {
        let hs = if version == 1 { OBJ_V1_LEN } else { OBJ_V2_LEN };
        let size = hs + body.len();
        let mut o = Vec::new();
        o.extend_from_slice(OBJ_MAGIC);
        o.extend_from_slice(&(hs as u16).to_le_bytes());
        o.extend_from_slice(&version.to_le_bytes());
        o.extend_from_slice(&(size as u32).to_le_bytes());
        o.extend_from_slice(&obj_type.to_le_bytes());
        o.extend_from_slice(&flags.to_le_bytes());
        o.extend_from_slice(&[0u8; 4]);
        o.extend_from_slice(&ts.to_le_bytes());
        o.resize(hs, 0);
        o.extend_from_slice(body);
        o.resize(o.len() + size % 4, 0);
        o
    }

    fn container(method: u16, data: &[u8]) -> Vec<u8> {
        let payload = if method == ZLIB_DEFLATE {
            let mut c = Compress::new(Compression::default(), true);
            let mut out = Vec::with_capacity(data.len() * 2 + 64);
            c.compress_vec(data, &mut out, FlushCompress::Finish).expect("compress");
            out
        } else {
            data.to_vec()
        };
        let size = OBJ_BASE_LEN + CONTAINER_HEADER_LEN + payload.len();
        let mut o = Vec::new();
        o.extend_from_slice(OBJ_MAGIC);
        o.extend_from_slice(&16u16.to_le_bytes());
        o.extend_from_slice(&1u16.to_le_bytes());
        o.extend_from_slice(&(size as u32).to_le_bytes());
        o.extend_from_slice(&LOG_CONTAINER.to_le_bytes());
        o.extend_from_slice(&method.to_le_bytes());
        o.extend_from_slice(&[0u8; 6]);
        o.extend_from_slice(&(data.len() as u32).to_le_bytes());
        o.extend_from_slice(&[0u8; 4]);
        o.extend_from_slice(&payload);
        o.resize(o.len() + size % 4, 0);
        o
    }

    fn can_msg(channel: u16, flags: u8, dlc: u8, raw_id: u32, data: [u8; 8]) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(&channel.to_le_bytes());
        b.extend_from_slice(&[flags, dlc]);
        b.extend_from_slice(&raw_id.to_le_bytes());
        b.extend_from_slice(&data);
        b
    }

    struct Read {
        frames: Vec<BlfFrame>,
        err: Option<BlfError>,
        end: Option<ReadEnd>,
        skipped: u64,
    }

    fn read(bytes: &[u8], lenient: bool) -> Read {
        let mut r = match BlfReader::new(Cursor::new(bytes), lenient) {
            Ok(r) => r,
            Err(e) => {
                return Read {
                    frames: vec![],
                    err: Some(e),
                    end: None,
                    skipped: 0,
                };
            }
        };
        let mut frames = Vec::new();
        let mut err = None;
        while let Some(f) = r.next_frame() {
            match f {
                Ok(f) => frames.push(f),
                Err(e) => err = Some(e),
            }
        }
        Read {
            frames,
            err,
            end: r.end(),
            skipped: r.skipped(),
        }
    }

    #[test]
    fn systemtime_is_utc_wall_time_both_ways() {
        assert_eq!(systemtime_to_ns(T0), Some(T0_NS));
        // A leap day, with milliseconds; the day of week is Thursday (4).
        let st = [2024, 2, 4, 29, 23, 59, 58, 999];
        let ns = systemtime_to_ns(st).expect("valid");
        assert_eq!(ns, 1_709_251_198_999_000_000);
        assert_eq!(ns_to_systemtime(ns + 123_456), st);
        assert_eq!(ns_to_systemtime(T0_NS), T0);
        // Zeros (no start time) and impossible dates give no start.
        assert_eq!(systemtime_to_ns([0; 8]), None);
        assert_eq!(systemtime_to_ns([2023, 2, 0, 29, 0, 0, 0, 0]), None);
        assert_eq!(systemtime_to_ns([2023, 13, 0, 1, 0, 0, 0, 0]), None);
    }

    #[test]
    fn a_start_time_past_2554_is_no_start_not_an_overflow() {
        // Found by the `blf` fuzz target: year 65535 overflowed u64
        // nanoseconds (a panic in debug, a wrapped start time in release).
        assert_eq!(systemtime_to_ns([65535, 12, 0, 31, 23, 59, 59, 999]), None);
        assert_eq!(systemtime_to_ns([2555, 1, 0, 1, 0, 0, 0, 0]), None);
        assert!(systemtime_to_ns([2554, 1, 0, 1, 0, 0, 0, 0]).is_some());
        let file = file_header([65535, 12, 0, 31, 23, 59, 59, 999]);
        let r = BlfReader::new(&file[..], false).expect("a header with an impossible start still reads");
        assert_eq!(r.start(), Timestamp(0));
    }

    fn every_kind() -> Vec<(Timestamp, &'static str, Frame, Option<FrameDir>)> {
        let t = |us: u64| Timestamp(T0_NS + 123_000_000 + us * 1000 + 7);
        vec![
            (t(0), "vcan0", Frame::new(0x123, &[1, 2, 3]).unwrap(), None),
            (
                t(10),
                "vcan0",
                Frame::new_extended(0x18FF_1234, &[9; 8]).unwrap(),
                Some(FrameDir::Tx),
            ),
            (
                t(20),
                "can3",
                Frame::new_remote(0x7FF, false, 4).unwrap(),
                Some(FrameDir::Rx),
            ),
            (t(30), "can3", Frame::new_remote(0x1_0000, true, 0).unwrap(), None),
            (
                t(40),
                "vcan0",
                Frame::new(0x10, &[0; 8]).unwrap().with_len8_dlc(13).unwrap(),
                None,
            ),
            (
                t(50),
                "vcan0",
                Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).unwrap(),
                None,
            ),
            (
                t(60),
                "mcap",
                Frame::new_fd(0x321, false, 1, &[7; 64]).unwrap(),
                Some(FrameDir::Tx),
            ),
            (
                t(70),
                "mcap",
                Frame::new_fd(0x1ABC_DEF0, true, 3, &[1; 12]).unwrap(),
                None,
            ),
            (t(80), "vcan0", Frame::new_fd(0x5, false, 2, &[]).unwrap(), None),
            (t(90), "vcan0", Frame::new(0x0, &[]).unwrap(), None),
        ]
    }

    #[test]
    fn what_the_writer_writes_reads_back_frame_for_frame() {
        for level in [0, 6] {
            let mut w = BlfWriter::with_level(Cursor::new(Vec::new()), level).unwrap();
            for (t, iface, f, dir) in every_kind() {
                w.write(t, iface, &f, dir).unwrap();
            }
            let (out, stats) = w.finish().unwrap();
            assert_eq!(stats.frames, 10);
            // Numbered names keep their number; "mcap" takes the first free channel.
            assert_eq!(
                stats.channels,
                vec![("vcan0".to_owned(), 1), ("can3".to_owned(), 4), ("mcap".to_owned(), 2)]
            );
            let r = read(out.get_ref(), false);
            assert!(r.err.is_none(), "{:?}", r.err);
            assert_eq!(r.end, Some(ReadEnd::Complete));
            let want: Vec<_> = every_kind()
                .into_iter()
                .map(|(t, iface, f, dir)| {
                    let ch = match iface {
                        "vcan0" => 1,
                        "can3" => 4,
                        _ => 2,
                    };
                    (t, ch, f, dir.unwrap_or(FrameDir::Rx))
                })
                .collect();
            let got: Vec<_> = r.frames.iter().map(|f| (f.t, f.channel, f.frame, f.dir)).collect();
            assert_eq!(got, want, "level {level}");
        }
    }

    #[test]
    fn frames_span_containers_and_places_name_the_container() {
        let n = 3 * CONTAINER_LEN / 48 + 17;
        let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
        for i in 0..n {
            let f = Frame::new((i % 0x800) as u32, &(i as u64).to_le_bytes()).unwrap();
            w.write(Timestamp(T0_NS + i as u64 * 1000), "can0", &f, None).unwrap();
        }
        let (out, stats) = w.finish().unwrap();
        assert_eq!(stats.containers, 4);
        let r = read(out.get_ref(), false);
        assert!(r.err.is_none(), "{:?}", r.err);
        assert_eq!(r.frames.len(), n);
        for (i, f) in r.frames.iter().enumerate() {
            assert_eq!(f.frame.data(), (i as u64).to_le_bytes());
            assert_eq!(f.t, Timestamp(T0_NS + i as u64 * 1000));
        }
        // The object that straddles the first two containers starts in the first.
        let k = CONTAINER_LEN / 48;
        assert_eq!((r.frames[k].container, r.frames[k].offset), (144, (k * 48) as u64));
        assert!(r.frames[k + 1].container > 144);
    }

    #[test]
    fn the_inner_buffer_starts_small_and_grows_to_its_cap_on_a_long_file() {
        // One frame: the reader zeroes 4 KB, not the 256 KB a long file uses.
        let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
        w.write(Timestamp(T0_NS), "can0", &Frame::new(0x10, &[1, 2]).unwrap(), None)
            .unwrap();
        let (out, _) = w.finish().unwrap();
        let mut r = BlfReader::new(out.get_ref().as_slice(), false).unwrap();
        assert!(r.next_frame().unwrap().is_ok());
        assert!(r.next_frame().is_none());
        assert_eq!(r.buf.len(), INNER_BUF_START);
        // Many containers: every frame intact across each growth, and the
        // buffer at its cap, not past it.
        let n = 4 * INNER_BUF / 48;
        let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
        for i in 0..n {
            let f = Frame::new((i % 0x800) as u32, &(i as u64).to_le_bytes()).unwrap();
            w.write(Timestamp(T0_NS + i as u64), "can0", &f, None).unwrap();
        }
        let (out, _) = w.finish().unwrap();
        let mut r = BlfReader::new(out.get_ref().as_slice(), false).unwrap();
        let mut i = 0u64;
        while let Some(f) = r.next_frame() {
            let f = f.unwrap();
            assert_eq!((f.frame.data(), f.t), (&i.to_le_bytes()[..], Timestamp(T0_NS + i)));
            i += 1;
        }
        assert_eq!(i, n as u64);
        assert_eq!(r.end(), Some(ReadEnd::Complete));
        assert_eq!(r.buf.len(), INNER_BUF);
    }

    #[test]
    fn objects_of_vector_tools_read_as_python_can_reads_them() {
        let mut data = Vec::new();
        // CAN_MESSAGE2 with a version 2 header and 10 µs units: 12.345 ms.
        data.extend(obj(CAN_MESSAGE2, 2, TIME_TEN_MICS, 1234, &{
            let mut b = can_msg(2, 0, 2, 0x100, [0xAA, 0xBB, 0, 0, 0, 0, 0, 0]);
            b.extend_from_slice(&[0u8; 8]); // frame length, bit count, reserved
            b
        }));
        // An object of another type (a 13-byte body: padded) is skipped.
        data.extend(obj(65, 1, TIME_ONE_NANS, 0, &[0x55; 13]));
        // CAN_FD_MESSAGE_64: 64 valid bytes of which 16 are present (python-can #1905), BRS.
        let mut b = vec![3u8, 15, 64, 0];
        b.extend_from_slice(&(0x8000_0042u32).to_le_bytes());
        b.extend_from_slice(&0u32.to_le_bytes());
        b.extend_from_slice(&(FD64_EDL | FD64_BRS).to_le_bytes());
        b.extend_from_slice(&[0u8; 18]);
        b.extend_from_slice(&[1, 0]); // dir Tx, no ext data
        b.extend_from_slice(&[0u8; 4]);
        b.extend_from_slice(&[0xCD; 16]);
        data.extend(obj(CAN_FD_MESSAGE_64, 1, TIME_ONE_NANS, 5, &b));
        // CAN_FD_MESSAGE without EDL: a classic frame.
        let mut b = can_msg(1, 0, 3, 0x7, [0; 8]);
        b.truncate(8);
        b.extend_from_slice(&[0u8; 5]);
        b.extend_from_slice(&[0, 3]); // fd flags, valid bytes
        b.extend_from_slice(&[0u8; 5]);
        b.extend_from_slice(&[1, 2, 3]);
        b.resize(84, 0);
        data.extend(obj(CAN_FD_MESSAGE, 1, TIME_ONE_NANS, 6, &b));
        let mut file = file_header(T0);
        // A top-level object that is not a container is skipped.
        file.extend(obj(65, 1, TIME_ONE_NANS, 0, &[1, 2, 3]));
        let (a, b) = data.split_at(50);
        file.extend(container(NO_COMPRESSION, a));
        file.extend(container(ZLIB_DEFLATE, b));
        let r = read(&file, false);
        assert!(r.err.is_none(), "{:?}", r.err);
        let got: Vec<_> = r
            .frames
            .iter()
            .map(|f| (f.t.as_nanos() - T0_NS, f.channel, f.frame, f.dir))
            .collect();
        let mut fd = [0u8; 64];
        fd[..16].fill(0xCD);
        assert_eq!(
            got,
            vec![
                (12_340_000, 2, Frame::new(0x100, &[0xAA, 0xBB]).unwrap(), FrameDir::Rx),
                (5, 3, Frame::new_fd(0x42, true, 1, &fd).unwrap(), FrameDir::Tx),
                (6, 1, Frame::new(0x7, &[1, 2, 3]).unwrap(), FrameDir::Rx),
            ]
        );
    }

    #[test]
    fn a_file_without_start_time_gives_times_from_the_measurement_start() {
        let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
        w.write(Timestamp(2_500_000_123), "can0", &Frame::new(1, &[]).unwrap(), None)
            .unwrap();
        let (out, _) = w.finish().unwrap();
        assert_eq!(&out.get_ref()[40..56], &[0u8; 16]);
        let r = read(out.get_ref(), false);
        assert_eq!(r.frames[0].t, Timestamp(2_500_000_123));
    }

    #[test]
    fn a_damaged_container_size_is_an_error_with_its_offset_and_allocates_nothing() {
        let mut file = file_header(T0);
        let mut c = container(ZLIB_DEFLATE, &obj(CAN_MESSAGE, 1, 2, 0, &can_msg(1, 0, 0, 1, [0; 8])));
        c[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        file.extend(c);
        let r = read(&file, false);
        let e = r.err.expect("error").to_string();
        assert!(e.contains("at offset 144") && e.contains("exceeds"), "{e}");
        // Lenient: skipped and counted, the read ends.
        let r = read(&file, true);
        assert!(r.err.is_none() && r.frames.is_empty());
        assert_eq!(r.skipped, 1);
    }

    #[test]
    fn a_damaged_inner_object_size_is_an_error_naming_container_and_offset() {
        let good = obj(CAN_MESSAGE, 1, 2, 1, &can_msg(1, 0, 1, 0x11, [5; 8]));
        let mut bad = obj(CAN_MESSAGE, 1, 2, 2, &can_msg(1, 0, 1, 0x12, [6; 8]));
        bad[8..12].copy_from_slice(&0x7FFF_FFF0u32.to_le_bytes());
        let data = [good.clone(), bad, good].concat();
        let mut file = file_header(T0);
        file.extend(container(ZLIB_DEFLATE, &data));
        let r = read(&file, false);
        assert_eq!(r.frames.len(), 1);
        let e = r.err.expect("error").to_string();
        assert!(e.contains("offset 48 of the log container at file offset 144"), "{e}");
        // Lenient: the bad object is skipped, the next one read.
        let r = read(&file, true);
        assert_eq!(r.frames.len(), 2);
        assert_eq!(r.skipped, 1);
    }

    #[test]
    fn a_can_object_that_makes_no_frame_is_skipped_in_lenient_mode() {
        // An 11-bit frame with a 12-bit id.
        let bad = obj(CAN_MESSAGE, 1, 2, 1, &can_msg(1, 0, 1, 0xFFF, [0; 8]));
        let good = obj(CAN_MESSAGE, 1, 2, 1, &can_msg(1, 0, 1, 0x11, [5; 8]));
        let mut file = file_header(T0);
        file.extend(container(NO_COMPRESSION, &[bad, good].concat()));
        let r = read(&file, false);
        assert!(r.frames.is_empty());
        let e = r.err.expect("error").to_string();
        assert!(
            e.contains("offset 0 of the log container at file offset 144") && e.contains("0xFFF"),
            "{e}"
        );
        let r = read(&file, true);
        assert_eq!((r.frames.len(), r.skipped), (1, 1));
    }

    #[test]
    fn damaged_zlib_data_skips_that_container_in_lenient_mode() {
        let one = |id| obj(CAN_MESSAGE, 1, 2, 1, &can_msg(1, 0, 0, id, [0; 8]));
        let mut c1 = container(ZLIB_DEFLATE, &one(1));
        c1[34] = 0x07; // the first deflate block: type 3, which does not exist
        let mut file = file_header(T0);
        file.extend(c1);
        file.extend(container(ZLIB_DEFLATE, &one(2)));
        let e = read(&file, false).err.expect("error").to_string();
        assert!(e.contains("damaged BLF log container at offset 144"), "{e}");
        let r = read(&file, true);
        assert_eq!(r.frames.iter().map(|f| f.frame.id).collect::<Vec<_>>(), vec![2]);
        assert_eq!(r.skipped, 1);
    }

    #[test]
    fn a_torn_file_gives_every_object_before_the_tear() {
        let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
        let n = CONTAINER_LEN / 48 + 100;
        for i in 0..n {
            w.write(
                Timestamp(T0_NS + i as u64),
                "can0",
                &Frame::new(1, &[i as u8]).unwrap(),
                None,
            )
            .unwrap();
        }
        let file = w.finish().unwrap().0.into_inner();
        let cut = &file[..file.len() - 10];
        // Strict: the frames of the first container and what the torn
        // second one gives, then the error.
        let r = read(cut, false);
        assert!(
            r.frames.len() > CONTAINER_LEN / 48 && r.frames.len() < n,
            "{}",
            r.frames.len()
        );
        for (i, f) in r.frames.iter().enumerate() {
            assert_eq!(f.frame.data(), [i as u8]);
        }
        let second = 144 + u32_at(&file, 144 + 8) as u64;
        let second = second + second % 4;
        match r.err {
            Some(BlfError::Truncated { offset, file_len }) => {
                assert_eq!((offset, file_len), (second, cut.len() as u64));
            }
            e => panic!("{e:?}"),
        }
        // Lenient: the same frames, no error, and the end says where.
        let strict = r.frames.len();
        let r = read(cut, true);
        assert!(r.err.is_none());
        assert_eq!(r.frames.len(), strict);
        assert!(matches!(r.end, Some(ReadEnd::Truncated { offset, .. }) if offset == second));
    }

    #[test]
    fn a_file_that_is_not_blf_is_refused_at_the_header() {
        for bad in [&b"LOGG"[..], b"LOGG\xff\xff\xff\xff", b"XXXX"] {
            let mut f = bad.to_vec();
            f.resize(200, 0);
            let e = read(if bad.len() == 4 && bad == b"LOGG" { &f[..20] } else { &f }, false);
            assert!(matches!(e.err, Some(BlfError::BadHeader { .. })), "{:?}", e.err);
        }
    }

    #[test]
    fn interface_names_and_channels_map_both_ways() {
        assert_eq!(iface_channel("can0"), Some(1));
        assert_eq!(iface_channel("vcan12"), Some(13));
        assert_eq!(iface_channel("mcap"), None);
        assert_eq!(iface_channel("can99999"), None);
        assert_eq!(channel_iface(1), "can0");
        assert_eq!(channel_iface(0), "can");
    }
}
