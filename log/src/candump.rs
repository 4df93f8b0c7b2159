//! The `candump -L` log format of can-utils, read and written as streams.
//!
//! One frame per line:
//!
//! ```text
//! (1436509052.249713) vcan0 044#2A366C2BBA
//! ```
//!
//! that is `(SECONDS.MICROSECONDS) INTERFACE FRAME`, where `FRAME` is
//!
//! | text                     | frame                                               |
//! |--------------------------|-----------------------------------------------------|
//! | `123#11223344`           | standard (11-bit) id: exactly 3 hex digits          |
//! | `12345678#11223344`      | extended (29-bit) id: exactly 8 hex digits          |
//! | `123#`                   | data frame with no data                             |
//! | `123#R`, `123#R5`        | remote frame, requested length 0 or 5               |
//! | `20000080#0000000000000000` | error frame: `CAN_ERR_FLAG` (0x20000000) in an 8-digit id, class bits below it |
//! | `123##1112233`           | CAN FD frame: `##`, one hex digit of flags (BRS 1, ESI 2, FDF 4), then data |
//! | `123#1122334455667788_C` | classic 8-byte frame with raw DLC 12 (`len8_dlc`)   |
//! | `123#R8_C`               | remote frame of length 8 with raw DLC 12            |
//!
//! # Reading
//!
//! [`CandumpReader`] reads any [`BufRead`] with constant memory: a line is
//! parsed where it lies in the source's buffer (one line buffer, reused,
//! gathers a line split between two reads), and each [`Record`] borrows its
//! interface name from the reader, so no line allocates. The usual loop:
//!
//! ```
//! use srx_log::candump::CandumpReader;
//! let log = "(1436509052.249713) vcan0 044#2A366C2BBA\n(1436509052.449847) vcan0 123#R\n";
//! let mut reader = CandumpReader::new(log.as_bytes());
//! while let Some(rec) = reader.next_record() {
//!     let rec = rec?; // a CandumpError names the line and what is wrong
//!     println!("{} {} {:?}", rec.t.as_micros(), rec.iface, rec.frame);
//! }
//! # Ok::<(), srx_log::candump::CandumpError>(())
//! ```
//!
//! A strict reader (the default) stops at the first bad line with an error
//! naming its line number; [`CandumpReader::lenient`] skips bad lines instead
//! and counts them ([`CandumpReader::skipped`]). Either way blank lines and
//! lines starting with `#` are ignored, runs of spaces between fields are
//! accepted (candump pads interface names when it logs several), and the
//! optional direction token candump `-x` appends (` R` / ` T`) is accepted and
//! ignored. Data bytes may be separated by `.` as in `cansend` syntax; hex is
//! accepted in either case. Timestamps may have 1 to 9 fractional digits.
//! CAN XL lines are refused with an error saying so.
//!
//! [`parse_line`] parses a single line, for tools that get lines elsewhere.
//!
//! # Writing
//!
//! [`CandumpWriter`] buffers and writes exactly what `candump -L` prints:
//! seconds zero-padded to 10 digits, 6 digits of microseconds (the timestamp
//! is truncated, as the kernel's `SO_TIMESTAMP` is), upper-case hex, and a
//! `\n` after each line. `canplayer`, `log2asc` and python-can read it.

use crate::text_line::read_capped_line;
use srx_protocol::frame::{
    CAN_MAX_LEN, CANFD_MAX_LEN, EFF_MAX_ID, Frame, FrameError, FrameKind, POW10, SFF_MAX_ID, Timestamp, is_valid_fd_len,
};
use std::fmt;
use std::io::{self, BufRead, BufWriter, Write};

/// `CAN_ERR_FLAG`: marks an error frame in the 32-bit SocketCAN id.
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// Longest line the reader takes, in bytes; longer lines are an error
/// ([`LineErrorKind::LineTooLong`]) and are skipped without being buffered.
/// The longest valid line (a 64-byte FD frame) is under 200 bytes.
pub const MAX_LINE_LEN: usize = 1024;
/// Longest interface name the writer writes. Kernel names are at most 15
/// bytes; can-utils' log tools read up to 21.
pub const MAX_IFACE_LEN: usize = 21;

/// One frame from a log: when it was seen, on which interface, and the frame.
/// The interface name borrows the reader (its copy of the last name seen).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Record<'a> {
    /// Time since the Unix epoch (microsecond resolution in candump logs).
    pub t: Timestamp,
    /// Interface name as logged (`vcan0`, `can0`, ...).
    pub iface: &'a str,
    /// The frame.
    pub frame: Frame,
}

/// What is wrong with a line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineErrorKind {
    /// The line does not start with `(`.
    NoTimestamp,
    /// The timestamp is not `(SECONDS.FRACTION)` with digits (1-9 fractional).
    BadTimestamp,
    /// Nothing after the timestamp.
    NoInterface,
    /// Nothing after the interface name.
    NoFrame,
    /// The interface name is not UTF-8.
    InterfaceNotUtf8,
    /// No `#` after 3 or 8 hex digits of id.
    BadIdLength,
    /// A CAN XL frame (5-digit priority id), which this reader does not take.
    CanXl,
    /// A character that is not a hex digit where one is needed.
    NotHex,
    /// A 3-digit id above 0x7FF.
    StandardIdTooLarge(u32),
    /// An 8-digit id with the RTR or EFF flag bits (0xC0000000) set.
    IdFlagBits(u32),
    /// An odd number of hex digits in the data.
    OddHexDigits,
    /// More data bytes than the frame kind holds.
    TooManyBytes {
        /// The most data bytes the frame kind holds.
        max: usize,
    },
    /// A CAN FD length that no DLC encodes.
    BadFdLength(usize),
    /// `##` with no flags digit after it.
    NoFdFlags,
    /// A remote frame's length digit is above 8.
    BadRemoteLength(u8),
    /// A `_` raw DLC suffix that is not one hex digit 9..F after 8 bytes.
    BadRawDlc,
    /// An error frame written as remote or FD.
    BadErrorFrame,
    /// Something after the frame other than the direction `R` / `T`.
    TrailingText,
    /// The line is longer than [`MAX_LINE_LEN`].
    LineTooLong,
}

impl fmt::Display for LineErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use LineErrorKind::*;
        match *self {
            NoTimestamp => write!(f, "expected '(' and a timestamp at the start of the line"),
            BadTimestamp => write!(f, "timestamp is not (SECONDS.FRACTION) with 1-9 fractional digits"),
            NoInterface => write!(f, "no interface name after the timestamp"),
            NoFrame => write!(f, "no frame after the interface name"),
            InterfaceNotUtf8 => write!(f, "interface name is not UTF-8"),
            BadIdLength => write!(
                f,
                "frame id must be 3 (standard) or 8 (extended) hex digits followed by '#'"
            ),
            CanXl => write!(f, "CAN XL frames are not supported"),
            NotHex => write!(f, "expected a hex digit"),
            StandardIdTooLarge(id) => write!(f, "3-digit id 0x{id:03X} is above 0x7FF"),
            IdFlagBits(id) => write!(f, "8-digit id 0x{id:08X} has RTR/EFF flag bits (0xC0000000) set"),
            OddHexDigits => write!(f, "odd number of hex digits in the data"),
            TooManyBytes { max } => write!(f, "more than {max} data bytes"),
            BadFdLength(len) => write!(
                f,
                "{len} bytes is not a valid CAN FD length (0-8, 12, 16, 20, 24, 32, 48, 64)"
            ),
            NoFdFlags => write!(f, "expected one hex digit of CAN FD flags after '##'"),
            BadRemoteLength(len) => write!(f, "remote frame length {len} is above 8"),
            BadRawDlc => write!(
                f,
                "raw DLC suffix must be '_' and one hex digit 9-F, after exactly 8 bytes"
            ),
            BadErrorFrame => write!(f, "an error frame (id with 0x20000000) cannot be remote or CAN FD"),
            TrailingText => write!(
                f,
                "unexpected text after the frame (only a direction R or T may follow)"
            ),
            LineTooLong => write!(f, "line longer than {MAX_LINE_LEN} bytes"),
        }
    }
}

/// Errors reading or writing candump logs.
#[derive(Debug, thiserror::Error)]
pub enum CandumpError {
    /// A line that is not a candump frame line.
    #[error("candump log line {line}: {kind}")]
    Line {
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        kind: LineErrorKind,
    },
    /// Reading failed.
    #[error("reading candump log at line {line}: {source}")]
    Read {
        /// The line being read (1-based).
        line: u64,
        /// What the OS said.
        #[source]
        source: io::Error,
    },
    /// Writing failed.
    #[error("writing candump log: {0}")]
    Write(#[source] io::Error),
    /// An interface name the format cannot carry.
    #[error(
        "interface name '{}' cannot be written to a candump log: it must be 1-{MAX_IFACE_LEN} bytes without spaces or control characters",
        crate::quote::quote(name)
    )]
    BadInterface {
        /// The name.
        name: String,
    },
}

impl CandumpError {
    /// The 1-based line number this error is about, if any.
    pub fn line(&self) -> Option<u64> {
        match self {
            CandumpError::Line { line, .. } | CandumpError::Read { line, .. } => Some(*line),
            _ => None,
        }
    }
}

/// A streaming candump log reader. See the [module docs](self).
pub struct CandumpReader<R> {
    inner: R,
    /// Bytes of `inner`'s buffer holding the line returned last, consumed
    /// on the next read.
    pending: usize,
    line: Vec<u8>,
    /// The interface name of the last record (records borrow it): checked
    /// for UTF-8 only when it changes.
    iface: String,
    line_no: u64,
    lenient: bool,
    skipped: u64,
    last_skip: Option<(u64, LineErrorKind)>,
}

impl<R: BufRead> CandumpReader<R> {
    /// A strict reader: the first bad line is an error.
    pub fn new(inner: R) -> Self {
        CandumpReader {
            inner,
            pending: 0,
            line: Vec::with_capacity(MAX_LINE_LEN),
            iface: String::new(),
            line_no: 0,
            lenient: false,
            skipped: 0,
            last_skip: None,
        }
    }

    /// A lenient reader: bad lines are skipped and counted, read errors still
    /// reported.
    pub fn lenient(inner: R) -> Self {
        let mut r = Self::new(inner);
        r.lenient = true;
        r
    }

    /// Switch lenient mode on or off.
    pub fn set_lenient(&mut self, lenient: bool) {
        self.lenient = lenient;
    }

    /// Bad lines skipped so far (lenient mode).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The line number and reason of the last skipped line (lenient mode).
    pub fn last_skipped(&self) -> Option<(u64, LineErrorKind)> {
        self.last_skip
    }

    /// The number of the line last read (1-based; 0 before the first).
    pub fn line_number(&self) -> u64 {
        self.line_no
    }

    /// The underlying reader.
    pub fn into_inner(mut self) -> R {
        self.inner.consume(self.pending);
        self.inner
    }

    /// The next record, `None` at the end of the input.
    ///
    /// In strict mode a bad line yields `Some(Err(CandumpError::Line { .. }))`
    /// and the next call goes on with the line after it.
    pub fn next_record(&mut self) -> Option<Result<Record<'_>, CandumpError>> {
        self.next_numbered().map(|r| r.map(|(_, rec)| rec))
    }

    /// Like [`next_record`](Self::next_record), with the record's line
    /// number (1-based), for readers that report where a frame is.
    ///
    /// A line that lies whole in the source's buffer is parsed where it is
    /// (no copy); only a line split across two fills of the buffer is
    /// gathered into the reader's own line buffer first. The record's
    /// interface name is the reader's copy of the last one seen.
    pub fn next_numbered(&mut self) -> Option<Result<(u64, Record<'_>), CandumpError>> {
        let fields = loop {
            if self.pending > 0 {
                self.inner.consume(self.pending);
                self.pending = 0;
            }
            let iface = &mut self.iface;
            let whole = match self.inner.fill_buf() {
                Ok(buf) => find_newline(buf).map(|i| {
                    let line = &buf[..i];
                    let line = line.strip_suffix(b"\r").unwrap_or(line);
                    let result = if i > MAX_LINE_LEN {
                        Err(LineErrorKind::LineTooLong)
                    } else {
                        check_fields(line, iface)
                    };
                    (result, i + 1)
                }),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(_) => None,
            };
            let result = match whole {
                Some((result, len)) => {
                    self.pending = len;
                    self.line_no += 1;
                    result
                }
                None => {
                    let too_long = match self.read_line() {
                        Ok(None) => return None,
                        Ok(Some(too_long)) => too_long,
                        Err(source) => {
                            return Some(Err(CandumpError::Read {
                                line: self.line_no + 1,
                                source,
                            }));
                        }
                    };
                    if too_long {
                        Err(LineErrorKind::LineTooLong)
                    } else {
                        check_fields(&self.line, &mut self.iface)
                    }
                }
            };
            match result {
                Ok(None) => continue,
                Ok(Some(f)) => break f,
                Err(kind) if self.lenient => self.skip(kind),
                Err(kind) => {
                    return Some(Err(CandumpError::Line {
                        line: self.line_no,
                        kind,
                    }));
                }
            }
        };
        Some(Ok((
            self.line_no,
            Record {
                t: fields.t,
                iface: &self.iface,
                frame: fields.frame,
            },
        )))
    }

    fn skip(&mut self, kind: LineErrorKind) {
        self.skipped += 1;
        self.last_skip = Some((self.line_no, kind));
    }

    /// Read one line into `self.line` (without `\n` / `\r\n`). `Ok(None)` at
    /// the end of input, `Ok(Some(true))` when the line was too long (its
    /// bytes are consumed but not kept).
    fn read_line(&mut self) -> io::Result<Option<bool>> {
        let Some(too_long) = read_capped_line(&mut self.inner, &mut self.line, MAX_LINE_LEN, find_newline)? else {
            return Ok(None);
        };
        self.line_no += 1;
        if self.line.last() == Some(&b'\r') {
            self.line.pop();
        }
        Ok(Some(too_long))
    }
}

#[inline]
fn find_newline(buf: &[u8]) -> Option<usize> {
    // Word-at-a-time scan: candump lines are 30-60 bytes, and this keeps the
    // reader free of an extra dependency.
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    const NL: u64 = LO * b'\n' as u64;
    let mut i = 0;
    while i + 8 <= buf.len() {
        let mut w = [0u8; 8];
        w.copy_from_slice(&buf[i..i + 8]);
        let x = u64::from_le_bytes(w) ^ NL;
        if (x.wrapping_sub(LO) & !x & HI) != 0 {
            break;
        }
        i += 8;
    }
    buf[i..].iter().position(|&b| b == b'\n').map(|p| p + i)
}

/// [`parse_fields`], with the interface name put in `iface` (checked for
/// UTF-8 only when it differs from the one there).
#[inline]
fn check_fields(line: &[u8], iface: &mut String) -> Result<Option<Fields>, LineErrorKind> {
    match parse_fields(line)? {
        Some(f) => {
            let name = &line[f.iface.0..f.iface.1];
            if name != iface.as_bytes() {
                let name = std::str::from_utf8(name).map_err(|_| LineErrorKind::InterfaceNotUtf8)?;
                iface.clear();
                iface.push_str(name);
            }
            Ok(Some(f))
        }
        None => Ok(None),
    }
}

/// The parsed parts of a line; the interface as a byte range of the line.
struct Fields {
    t: Timestamp,
    iface: (usize, usize),
    frame: Frame,
}

/// Parse one line (without its newline). `Ok(None)` for a blank line or a
/// `#` comment.
pub fn parse_line(line: &[u8]) -> Result<Option<Record<'_>>, LineErrorKind> {
    let line = line.strip_suffix(b"\n").unwrap_or(line);
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    match parse_fields(line)? {
        None => Ok(None),
        Some(f) => {
            let iface =
                std::str::from_utf8(&line[f.iface.0..f.iface.1]).map_err(|_| LineErrorKind::InterfaceNotUtf8)?;
            Ok(Some(Record {
                t: f.t,
                iface,
                frame: f.frame,
            }))
        }
    }
}

#[inline]
fn is_space(b: u8) -> bool {
    b == b' ' || b == b'\t'
}

#[inline]
fn skip_spaces(s: &[u8], mut i: usize) -> usize {
    while i < s.len() && is_space(s[i]) {
        i += 1;
    }
    i
}

/// The end of the token at `i`: the next space or tab, or the end of `s`.
/// Eight bytes at a time (the frame token is 5 to 150 bytes).
#[inline]
fn token_end(s: &[u8], mut i: usize) -> usize {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    while i + 8 <= s.len() {
        let mut w = [0u8; 8];
        w.copy_from_slice(&s[i..i + 8]);
        let x = u64::from_le_bytes(w);
        let (sp, tab) = (x ^ (LO * b' ' as u64), x ^ (LO * b'\t' as u64));
        // High bit of each byte equal to ' ' or '\t'; the lowest set bit is
        // exact (false positives only lie above a true match).
        let m = ((sp.wrapping_sub(LO) & !sp) | (tab.wrapping_sub(LO) & !tab)) & HI;
        if m != 0 {
            return i + (m.trailing_zeros() / 8) as usize;
        }
        i += 8;
    }
    while i < s.len() && !is_space(s[i]) {
        i += 1;
    }
    i
}

fn parse_fields(s: &[u8]) -> Result<Option<Fields>, LineErrorKind> {
    let mut i = skip_spaces(s, 0);
    if i == s.len() || s[i] == b'#' {
        return Ok(None);
    }
    if s[i] != b'(' {
        return Err(LineErrorKind::NoTimestamp);
    }
    i += 1;
    let (nanos, i) = match canonical_timestamp(s, i) {
        Some(v) => v,
        None => timestamp(s, i)?,
    };
    // Interface.
    let j = skip_spaces(s, i);
    if j == s.len() {
        return Err(LineErrorKind::NoInterface);
    }
    if j == i {
        return Err(LineErrorKind::BadTimestamp);
    }
    let iface_end = token_end(s, j);
    let iface = (j, iface_end);
    // Frame.
    let k = skip_spaces(s, iface_end);
    if k == s.len() {
        return Err(LineErrorKind::NoFrame);
    }
    let frame_end = token_end(s, k);
    let frame = parse_frame(&s[k..frame_end])?;
    // Optional direction, then nothing.
    let m = skip_spaces(s, frame_end);
    if m < s.len() {
        let n = token_end(s, m);
        let dir = &s[m..n];
        if !(dir == b"R" || dir == b"T") || skip_spaces(s, n) != s.len() {
            return Err(LineErrorKind::TrailingText);
        }
    }
    Ok(Some(Fields {
        t: Timestamp(nanos),
        iface,
        frame,
    }))
}

/// The timestamp after `(` at `i`: its nanoseconds and the index after `)`.
fn timestamp(s: &[u8], mut i: usize) -> Result<(u64, usize), LineErrorKind> {
    // Seconds.
    let start = i;
    let mut secs: u64 = 0;
    // The first eight digits at once (candump writes ten).
    if let Some(v) = s.get(i..i + 8).and_then(eight_digits) {
        secs = v;
        i += 8;
    }
    while i < s.len() && s[i].is_ascii_digit() {
        let c = s[i];
        // 19 digits always fit a u64; only longer runs need the checks.
        secs = if i - start < 19 {
            secs * 10 + (c - b'0') as u64
        } else {
            secs.checked_mul(10)
                .and_then(|v| v.checked_add((c - b'0') as u64))
                .ok_or(LineErrorKind::BadTimestamp)?
        };
        i += 1;
    }
    if i == start || i >= s.len() || s[i] != b'.' {
        return Err(LineErrorKind::BadTimestamp);
    }
    i += 1;
    let start = i;
    let mut frac: u64 = 0;
    while i < s.len() && s[i].is_ascii_digit() {
        let c = s[i];
        frac = frac * 10 + (c - b'0') as u64;
        i += 1;
        if i - start > 9 {
            return Err(LineErrorKind::BadTimestamp);
        }
    }
    let ndig = i - start;
    if ndig == 0 || i >= s.len() || s[i] != b')' {
        return Err(LineErrorKind::BadTimestamp);
    }
    i += 1;
    let nanos = secs
        .checked_mul(1_000_000_000)
        .and_then(|v| v.checked_add(frac * POW10[9 - ndig]))
        .ok_or(LineErrorKind::BadTimestamp)?;
    Ok((nanos, i))
}

/// The timestamp as candump writes it, ten digits of seconds and six of
/// microseconds (`1700000000.000011)`), read as words of digits ([`eight_digits`]);
/// `None` for any other shape, which [`timestamp`] then reads (to the
/// same value for this shape).
#[inline]
fn canonical_timestamp(s: &[u8], i: usize) -> Option<(u64, usize)> {
    let t: &[u8; 18] = s.get(i..i + 18)?.try_into().ok()?;
    if t[10] != b'.' || t[17] != b')' || !t[8].is_ascii_digit() || !t[9].is_ascii_digit() {
        return None;
    }
    let secs = eight_digits(&t[..8])? * 100 + ((t[8] - b'0') * 10 + (t[9] - b'0')) as u64;
    let mut frac = *b"00000000";
    frac[2..].copy_from_slice(&t[11..17]);
    let micros = eight_digits(&frac)?;
    Some((secs * 1_000_000_000 + micros * 1_000, i + 18))
}

/// The value of eight ASCII decimal digits, `None` if any byte is not one:
/// the digits as one word, combined in pairs, fours and eights (SWAR).
#[inline]
fn eight_digits(b: &[u8]) -> Option<u64> {
    let mut w = [0u8; 8];
    w.copy_from_slice(b.get(..8)?);
    // The first digit in the low byte.
    let x = u64::from_le_bytes(w).wrapping_sub(0x3030_3030_3030_3030);
    // A byte below '0' has its high bit set now; one above '9' gets it from + 0x76.
    if (x | x.wrapping_add(0x7676_7676_7676_7676)) & 0x8080_8080_8080_8080 != 0 {
        return None;
    }
    let x = (x.wrapping_mul(10) + (x >> 8)) & 0x00FF_00FF_00FF_00FF;
    let x = (x.wrapping_mul(100) + (x >> 16)) & 0x0000_FFFF_0000_FFFF;
    Some((x.wrapping_mul(10_000) + (x >> 32)) & 0xFFFF_FFFF)
}

/// Hex digit values; 0xFF for anything else.
static HEX: [u8; 256] = {
    let mut t = [0xFFu8; 256];
    let mut c = 0;
    while c < 10 {
        t[b'0' as usize + c] = c as u8;
        c += 1;
    }
    let mut c = 0;
    while c < 6 {
        t[b'A' as usize + c] = 10 + c as u8;
        t[b'a' as usize + c] = 10 + c as u8;
        c += 1;
    }
    t
};

#[inline]
fn hex(b: u8) -> Result<u8, LineErrorKind> {
    let v = HEX[b as usize];
    if v == 0xFF { Err(LineErrorKind::NotHex) } else { Ok(v) }
}

fn parse_frame(s: &[u8]) -> Result<Frame, LineErrorKind> {
    let hash = match s.iter().position(|&b| b == b'#') {
        Some(p) => p,
        None => return Err(LineErrorKind::BadIdLength),
    };
    if hash == 5 {
        return Err(LineErrorKind::CanXl);
    }
    if hash != 3 && hash != 8 {
        return Err(LineErrorKind::BadIdLength);
    }
    let mut raw: u32 = 0;
    for &b in &s[..hash] {
        raw = (raw << 4) | hex(b)? as u32;
    }
    let (id, extended, error) = if hash == 3 {
        if raw > SFF_MAX_ID {
            return Err(LineErrorKind::StandardIdTooLarge(raw));
        }
        (raw, false, false)
    } else {
        if raw & 0xC000_0000 != 0 {
            return Err(LineErrorKind::IdFlagBits(raw));
        }
        (raw & EFF_MAX_ID, raw & CAN_ERR_FLAG == 0, raw & CAN_ERR_FLAG != 0)
    };
    let rest = &s[hash + 1..];
    let mut data = [0u8; CANFD_MAX_LEN];
    match rest.first() {
        Some(b'R') | Some(b'r') => {
            if error {
                return Err(LineErrorKind::BadErrorFrame);
            }
            let (len, raw_dlc) = match &rest[1..] {
                [] => (0, None),
                [d] => (hex(*d)?, None),
                [d, b'_', r] => {
                    let len = hex(*d)?;
                    if len as usize != CAN_MAX_LEN {
                        return Err(LineErrorKind::BadRawDlc);
                    }
                    (len, Some(raw_dlc(*r)?))
                }
                _ => return Err(LineErrorKind::TrailingText),
            };
            if len as usize > CAN_MAX_LEN {
                return Err(LineErrorKind::BadRemoteLength(len));
            }
            let f = Frame::new_remote(id, extended, len as usize).map_err(frame_err)?;
            match raw_dlc {
                Some(d) => f.with_len8_dlc(d).map_err(frame_err),
                None => Ok(f),
            }
        }
        Some(b'#') => {
            if error {
                return Err(LineErrorKind::BadErrorFrame);
            }
            let flags = match rest.get(1) {
                Some(&b) => hex(b).map_err(|_| LineErrorKind::NoFdFlags)?,
                None => return Err(LineErrorKind::NoFdFlags),
            };
            let (n, tail) = parse_data(&rest[2..], &mut data, CANFD_MAX_LEN)?;
            if !tail.is_empty() {
                return Err(LineErrorKind::NotHex);
            }
            if !is_valid_fd_len(n) {
                return Err(LineErrorKind::BadFdLength(n));
            }
            Frame::new_fd(id, extended, flags, &data[..n]).map_err(frame_err)
        }
        _ => {
            let (n, tail) = parse_data(rest, &mut data, CAN_MAX_LEN)?;
            let raw_dlc = match tail {
                [] => None,
                [b'_', r] if n == CAN_MAX_LEN && !error => Some(raw_dlc(*r)?),
                [b'_', ..] => return Err(LineErrorKind::BadRawDlc),
                _ => return Err(LineErrorKind::NotHex),
            };
            let f = if error {
                Frame::new_error(id, &data[..n])
            } else {
                // `data` is zero past the `n` bytes parse_data wrote.
                Frame::from_padded(id, extended, FrameKind::Data, data, n)
            }
            .map_err(frame_err)?;
            match raw_dlc {
                Some(d) => f.with_len8_dlc(d).map_err(frame_err),
                None => Ok(f),
            }
        }
    }
}

fn raw_dlc(b: u8) -> Result<u8, LineErrorKind> {
    match HEX[b as usize] {
        v @ 9..=15 => Ok(v),
        _ => Err(LineErrorKind::BadRawDlc),
    }
}

/// The parser checks everything a `Frame` constructor checks, so this is
/// only reached if the two disagree; map it to the nearest line error.
fn frame_err(e: FrameError) -> LineErrorKind {
    match e {
        FrameError::IdTooLarge { id, .. } => LineErrorKind::StandardIdTooLarge(id),
        FrameError::TooLong { max, .. } => LineErrorKind::TooManyBytes { max },
        FrameError::BadFdLength { len } => LineErrorKind::BadFdLength(len),
        FrameError::BadLen8Dlc { .. } => LineErrorKind::BadRawDlc,
    }
}

/// Parse hex bytes (optionally `.`-separated) into `out`; returns the count
/// and whatever follows the last byte that is not hex (e.g. a `_` suffix).
#[inline]
fn parse_data<'a>(s: &'a [u8], out: &mut [u8; CANFD_MAX_LEN], max: usize) -> Result<(usize, &'a [u8]), LineErrorKind> {
    let mut i = 0;
    let mut n = 0;
    // Eight bytes (sixteen hex digits, no separators) at a time while they
    // fit; the first bad digit sends the rest to the byte loop, which
    // reads the same bytes to the same values (or names the error).
    while let (Some(chunk), Some(dst)) = (s.get(i..i + 16), out.get_mut(n..(n + 8).min(max))) {
        let Ok(dst) = <&mut [u8; 8]>::try_from(dst) else {
            break;
        };
        let mut bytes = [0u8; 8];
        let mut bad = 0u8;
        for (k, pair) in chunk.chunks_exact(2).enumerate() {
            let (hi, lo) = (HEX[pair[0] as usize], HEX[pair[1] as usize]);
            bad |= hi | lo;
            bytes[k] = (hi << 4) | (lo & 0x0F);
        }
        if bad & 0xF0 != 0 {
            break;
        }
        *dst = bytes;
        n += 8;
        i += 16;
    }
    while i < s.len() {
        let b = s[i];
        if b == b'.' {
            i += 1;
            continue;
        }
        let hi = HEX[b as usize];
        if hi == 0xFF {
            break;
        }
        let lo = match s.get(i + 1) {
            Some(&c) if HEX[c as usize] != 0xFF => HEX[c as usize],
            _ => return Err(LineErrorKind::OddHexDigits),
        };
        if n == max {
            return Err(LineErrorKind::TooManyBytes { max });
        }
        out[n] = (hi << 4) | lo;
        n += 1;
        i += 2;
    }
    Ok((n, &s[i..]))
}

/// A buffered candump log writer. See the [module docs](self).
pub struct CandumpWriter<W: Write> {
    out: BufWriter<W>,
    lines: u64,
}

const HEX_UPPER: &[u8; 16] = b"0123456789ABCDEF";

impl<W: Write> CandumpWriter<W> {
    /// A writer with a 64 KiB buffer over `inner`.
    pub fn new(inner: W) -> Self {
        CandumpWriter {
            out: BufWriter::with_capacity(64 * 1024, inner),
            lines: 0,
        }
    }

    /// Write one line: `frame` seen at `t` on `iface`.
    pub fn write(&mut self, t: Timestamp, iface: &str, frame: &Frame) -> Result<(), CandumpError> {
        let mut buf = [0u8; 256];
        let n = format_line(&mut buf, t, iface, frame)?;
        self.out.write_all(&buf[..n]).map_err(CandumpError::Write)?;
        self.lines += 1;
        Ok(())
    }

    /// Write a record read from another log.
    pub fn write_record(&mut self, rec: &Record<'_>) -> Result<(), CandumpError> {
        self.write(rec.t, rec.iface, &rec.frame)
    }

    /// Lines written so far.
    pub fn lines_written(&self) -> u64 {
        self.lines
    }

    /// Push buffered lines to the underlying writer (and flush it).
    pub fn flush(&mut self) -> Result<(), CandumpError> {
        self.out.flush().map_err(CandumpError::Write)
    }

    /// Flush and return the underlying writer.
    pub fn into_inner(self) -> Result<W, CandumpError> {
        self.out.into_inner().map_err(|e| CandumpError::Write(e.into_error()))
    }
}

fn check_iface(iface: &str) -> Result<(), CandumpError> {
    let ok = !iface.is_empty()
        && iface.len() <= MAX_IFACE_LEN
        && iface.bytes().all(|b| b > b' ' && b != 0x7F)
        && !iface.starts_with('#');
    if ok {
        Ok(())
    } else {
        Err(CandumpError::BadInterface { name: iface.to_owned() })
    }
}

/// Format one candump line (with its `\n`) into `buf`; returns its length.
/// `buf` must hold 256 bytes (the longest line is under 200).
pub fn format_line(buf: &mut [u8; 256], t: Timestamp, iface: &str, frame: &Frame) -> Result<usize, CandumpError> {
    check_iface(iface)?;
    let micros = t.as_micros();
    let secs = micros / 1_000_000;
    let usec = micros % 1_000_000;
    let mut n = 0;
    buf[n] = b'(';
    n += 1;
    // Seconds, zero-padded to at least 10 digits.
    let mut digits = [0u8; 20];
    let mut d = 0;
    let mut v = secs;
    loop {
        digits[d] = b'0' + (v % 10) as u8;
        d += 1;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    for _ in d..10 {
        buf[n] = b'0';
        n += 1;
    }
    for k in (0..d).rev() {
        buf[n] = digits[k];
        n += 1;
    }
    buf[n] = b'.';
    n += 1;
    let mut v = usec;
    for k in (0..6).rev() {
        buf[n + k] = b'0' + (v % 10) as u8;
        v /= 10;
    }
    n += 6;
    buf[n] = b')';
    buf[n + 1] = b' ';
    n += 2;
    buf[n..n + iface.len()].copy_from_slice(iface.as_bytes());
    n += iface.len();
    buf[n] = b' ';
    n += 1;
    // Id.
    let (id, digits) = match frame.kind {
        FrameKind::Error => ((frame.id & EFF_MAX_ID) | CAN_ERR_FLAG, 8),
        _ if frame.extended => (frame.id & EFF_MAX_ID, 8),
        _ => (frame.id & SFF_MAX_ID, 3),
    };
    for k in 0..digits {
        buf[n + k] = HEX_UPPER[((id >> (4 * (digits - 1 - k))) & 0xF) as usize];
    }
    n += digits;
    buf[n] = b'#';
    n += 1;
    let put_raw_dlc = |buf: &mut [u8; 256], n: &mut usize| {
        if let Some(dlc) = frame.len8_dlc() {
            buf[*n] = b'_';
            buf[*n + 1] = HEX_UPPER[(dlc & 0xF) as usize];
            *n += 2;
        }
    };
    match frame.kind {
        FrameKind::Remote => {
            buf[n] = b'R';
            n += 1;
            let len = frame.len();
            if len > 0 {
                buf[n] = HEX_UPPER[len & 0xF];
                n += 1;
                put_raw_dlc(buf, &mut n);
            }
        }
        FrameKind::Fd => {
            buf[n] = b'#';
            buf[n + 1] = HEX_UPPER[(frame.fd_flags & 0xF) as usize];
            n += 2;
            for &b in frame.data() {
                buf[n] = HEX_UPPER[(b >> 4) as usize];
                buf[n + 1] = HEX_UPPER[(b & 0xF) as usize];
                n += 2;
            }
        }
        FrameKind::Data | FrameKind::Error => {
            for &b in frame.data() {
                buf[n] = HEX_UPPER[(b >> 4) as usize];
                buf[n + 1] = HEX_UPPER[(b & 0xF) as usize];
                n += 2;
            }
            put_raw_dlc(buf, &mut n);
        }
    }
    buf[n] = b'\n';
    Ok(n + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(line: &str) -> Record<'_> {
        parse_line(line.as_bytes()).unwrap().unwrap()
    }

    fn write_one(t: Timestamp, iface: &str, f: &Frame) -> String {
        let mut w = CandumpWriter::new(Vec::new());
        w.write(t, iface, f).unwrap();
        String::from_utf8(w.into_inner().unwrap()).unwrap()
    }

    /// The word-at-a-time readings (candump's own timestamp shape, eight
    /// data bytes at once) give what the general digit loops give, for
    /// timestamps of every width and payloads in either case, with and
    /// without separators and bad digits at every place.
    #[test]
    fn fast_timestamp_and_data_paths_read_as_the_digit_loops_do() {
        use proptest::prelude::*;
        use proptest::test_runner::TestRunner;
        let mut runner = TestRunner::default();
        runner
            .run(&(0u64..10_000_000_000, 0u32..1_000_000), |(secs, us)| {
                let line = format!("({secs:010}.{us:06}) can0 123#");
                let s = line.as_bytes();
                let fast = canonical_timestamp(s, 1);
                prop_assert!(fast.is_some());
                prop_assert_eq!(fast, timestamp(s, 1).ok());
                prop_assert_eq!(fast.map(|f| f.0), Some(secs * 1_000_000_000 + us as u64 * 1000));
                Ok(())
            })
            .unwrap();
        // Other shapes are the general loop's.
        for t in [
            "(1.5) ",
            "(12345678901.000001) ",
            "(1700000000.0000011) ",
            "(170000000x.000001) ",
            "(1700000000.00000x) ",
        ] {
            assert_eq!(canonical_timestamp(t.as_bytes(), 1), None, "{t}");
        }
        let mixed = prop::collection::vec(prop::sample::select(b"0123456789abcdefABCDEF.xg_".to_vec()), 0..40);
        // Runs of hex digits (sixteen and more take the word path) and a tail.
        let runs = (
            prop::collection::vec(prop::sample::select(b"0123456789abcdefABCDEF".to_vec()), 0..24),
            prop::sample::select(vec![&b""[..], b"_9", b".", b"x", b"0"]),
        )
            .prop_map(|(mut v, tail)| {
                v.extend_from_slice(tail);
                v
            });
        runner
            .run(&prop_oneof![mixed, runs], |text| {
                let mut fast = [0u8; CANFD_MAX_LEN];
                let got = parse_data(&text, &mut fast, CAN_MAX_LEN).map(|(n, tail)| (n, tail.to_vec()));
                // The byte loop alone: no chunk of sixteen digits to take.
                let mut want = Vec::new();
                let mut i = 0;
                let expect = loop {
                    match text.get(i) {
                        Some(b'.') => i += 1,
                        Some(&c) if HEX[c as usize] != 0xFF => match text.get(i + 1) {
                            Some(&d) if HEX[d as usize] != 0xFF => {
                                if want.len() == CAN_MAX_LEN {
                                    break Err(LineErrorKind::TooManyBytes { max: CAN_MAX_LEN });
                                }
                                want.push((HEX[c as usize] << 4) | HEX[d as usize]);
                                i += 2;
                            }
                            _ => break Err(LineErrorKind::OddHexDigits),
                        },
                        _ => break Ok((want.len(), text[i..].to_vec())),
                    }
                };
                prop_assert_eq!(&got, &expect);
                if let Ok((n, _)) = got {
                    prop_assert_eq!(&fast[..n], &want[..]);
                }
                Ok(())
            })
            .unwrap();
    }

    #[test]
    fn eight_digits_at_once_match_a_digit_loop() {
        for v in [
            0u64, 1, 9, 10, 12_345_678, 99_999_999, 17_000_000, 10_000_001, 90_909_090,
        ] {
            assert_eq!(eight_digits(format!("{v:08}").as_bytes()), Some(v), "{v}");
        }
        for bad in [
            "1234567/",
            "1234567:",
            "/2345678",
            ":2345678",
            "1234 678",
            "12.45678",
            "1234567\u{7f}",
            "1234567",
        ] {
            assert_eq!(eight_digits(bad.as_bytes()), None, "{bad:?}");
        }
        // Every byte value in every position.
        for pos in 0..8 {
            for c in 0..=255u8 {
                let mut b = *b"12345678";
                b[pos] = c;
                let want = std::str::from_utf8(&b)
                    .ok()
                    .filter(|s| s.bytes().all(|c| c.is_ascii_digit()))
                    .and_then(|s| s.parse().ok());
                assert_eq!(eight_digits(&b), want, "{b:?}");
            }
        }
    }

    #[test]
    fn reads_the_line_from_the_can_utils_documentation() {
        let r = one("(1436509052.249713) vcan0 044#2A366C2BBA");
        assert_eq!(r.t, Timestamp(1_436_509_052_249_713_000));
        assert_eq!(r.iface, "vcan0");
        assert_eq!(r.frame, Frame::new(0x044, &[0x2A, 0x36, 0x6C, 0x2B, 0xBA]).unwrap());
    }

    #[test]
    fn reads_every_frame_kind() {
        let ext = one("(0000000001.000000) can0 1F334455#1122334455667788");
        assert_eq!(
            ext.frame,
            Frame::new_extended(0x1F33_4455, &[0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88]).unwrap()
        );
        assert_eq!(
            one("(1.0) can0 123#R").frame,
            Frame::new_remote(0x123, false, 0).unwrap()
        );
        assert_eq!(
            one("(1.0) can0 123#R5").frame,
            Frame::new_remote(0x123, false, 5).unwrap()
        );
        assert_eq!(
            one("(1.0) can0 12345678#R").frame,
            Frame::new_remote(0x1234_5678, true, 0).unwrap()
        );
        let err = one("(1.0) can0 20000004#0004000000000000").frame;
        assert_eq!(err.kind, FrameKind::Error);
        assert_eq!(err.id, 0x4);
        assert_eq!(err.data(), &[0, 4, 0, 0, 0, 0, 0, 0]);
        let fd = one("(1.0) can0 123##1112233").frame;
        assert_eq!(fd, Frame::new_fd(0x123, false, 1, &[0x11, 0x22, 0x33]).unwrap());
        let fd_ext = one("(1.0) can0 00000123##5").frame;
        assert_eq!(fd_ext, Frame::new_fd(0x123, true, 5, &[]).unwrap());
        assert_eq!(one("(1.0) can0 123#").frame, Frame::new(0x123, &[]).unwrap());
        let raw = one("(1.0) can0 123#1122334455667788_E").frame;
        assert_eq!(raw.len8_dlc(), Some(14));
        assert_eq!(one("(1.0) can0 123#R8_9").frame.len8_dlc(), Some(9));
    }

    #[test]
    fn reads_the_frame_examples_of_can_utils_lib_h() {
        // The examples documented for parse_canframe, each as a log line.
        let t = |frame: &str| format!("(1700000000.000001) can0 {frame}");
        let f = |s: &str| one(&t(s)).frame;
        assert_eq!(f("123#DEADBEEF"), Frame::new(0x123, &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap());
        assert_eq!(f("5AA#"), Frame::new(0x5AA, &[]).unwrap());
        assert_eq!(
            f("1F334455#1122334455667788"),
            Frame::new_extended(0x1F33_4455, &[0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88]).unwrap()
        );
        assert_eq!(f("123#R"), Frame::new_remote(0x123, false, 0).unwrap());
        assert_eq!(f("00000123#R3"), Frame::new_remote(0x123, true, 3).unwrap());
        assert_eq!(f("333#R8_E").len8_dlc(), Some(0xE));
        assert_eq!(
            f("123#11.22.33.44.55.66.77.88"),
            Frame::new(0x123, &[0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88]).unwrap()
        );
        let e = f("32345678#112233");
        assert_eq!(
            (e.kind, e.id, e.data()),
            (FrameKind::Error, 0x1234_5678, &[0x11u8, 0x22, 0x33][..])
        );
        assert_eq!(
            f("123##0112233"),
            Frame::new_fd(0x123, false, 0, &[0x11, 0x22, 0x33]).unwrap()
        );
        assert_eq!(f("123##2112233").fd_flags, 2);
        // cansend's separators, also after the FD flags.
        assert_eq!(
            f("123##1.11.22.33"),
            Frame::new_fd(0x123, false, 1, &[0x11, 0x22, 0x33]).unwrap()
        );
        assert_eq!(f("123#1122334455667788_E").len8_dlc(), Some(0xE));
    }

    #[test]
    fn lines_split_across_small_read_buffers_read_the_same() {
        let log = "(1.000001) can0 001#0102\r\n(2.000002) vcan10 12345678#R\n\n(3.0) can0 123##1AABBCCDDEEFF0011\n(4.5) x 7FF#";
        let expected: Vec<(Timestamp, String, Frame)> = {
            let mut r = CandumpReader::new(log.as_bytes());
            std::iter::from_fn(|| {
                r.next_record()
                    .map(|x| x.map(|r| (r.t, r.iface.to_owned(), r.frame)).unwrap())
            })
            .collect()
        };
        assert_eq!(expected.len(), 4);
        for cap in 1..=16 {
            let mut r = CandumpReader::new(std::io::BufReader::with_capacity(cap, log.as_bytes()));
            let got: Vec<_> = std::iter::from_fn(|| {
                r.next_record()
                    .map(|x| x.map(|r| (r.t, r.iface.to_owned(), r.frame)).unwrap())
            })
            .collect();
            assert_eq!(got, expected, "buffer of {cap} bytes");
        }
    }

    #[test]
    fn accepts_cansend_separators_lowercase_padding_direction_and_crlf() {
        let r = one("(1436509052.249713)   vcan0  044#2a.36.6c  T\r");
        assert_eq!(r.frame, Frame::new(0x044, &[0x2A, 0x36, 0x6C]).unwrap());
        assert_eq!(one("(1.5) can0 7FF#00").t, Timestamp(1_500_000_000));
        assert_eq!(one("(1.123456789) can0 7FF#00").t, Timestamp(1_123_456_789));
        assert_eq!(parse_line(b"").unwrap(), None);
        assert_eq!(parse_line(b"   ").unwrap(), None);
        assert_eq!(parse_line(b"# comment").unwrap(), None);
    }

    #[test]
    fn names_what_is_wrong_with_a_bad_line() {
        use LineErrorKind::*;
        let cases: &[(&str, LineErrorKind)] = &[
            ("1436509052.249713 vcan0 044#2A", NoTimestamp),
            ("(1436509052) vcan0 044#2A", BadTimestamp),
            ("(1436509052.x) vcan0 044#2A", BadTimestamp),
            ("(1.0123456789) vcan0 044#2A", BadTimestamp),
            ("(99999999999999999999.0) vcan0 044#2A", BadTimestamp),
            ("(1.0)", NoInterface),
            ("(1.0) vcan0", NoFrame),
            ("(1.0) vcan0 44#2A", BadIdLength),
            ("(1.0) vcan0 0440#2A", BadIdLength),
            ("(1.0) vcan0 044", BadIdLength),
            ("(1.0) vcan0 12345#80:00:11223344#AA", CanXl),
            ("(1.0) vcan0 G44#2A", NotHex),
            ("(1.0) vcan0 800#2A", StandardIdTooLarge(0x800)),
            ("(1.0) vcan0 80000123#2A", IdFlagBits(0x8000_0123)),
            ("(1.0) vcan0 044#2A3", OddHexDigits),
            ("(1.0) vcan0 044#2AZZ", NotHex),
            ("(1.0) vcan0 044#112233445566778899", TooManyBytes { max: 8 }),
            ("(1.0) vcan0 044##0112233445566778899", BadFdLength(9)),
            ("(1.0) vcan0 044##", NoFdFlags),
            ("(1.0) vcan0 044#R9", BadRemoteLength(9)),
            ("(1.0) vcan0 044#R5_9", BadRawDlc),
            ("(1.0) vcan0 044#11_9", BadRawDlc),
            ("(1.0) vcan0 044#1122334455667788_8", BadRawDlc),
            ("(1.0) vcan0 20000004#R", BadErrorFrame),
            ("(1.0) vcan0 044#2A extra", TrailingText),
        ];
        for (line, want) in cases {
            assert_eq!(parse_line(line.as_bytes()), Err(*want), "line {line:?}");
        }
    }

    #[test]
    fn strict_reader_reports_the_line_number_and_goes_on_after_it() {
        let log = "(1.0) can0 001#01\n\n(2.0) can0 zzz#01\n(3.0) can0 003#03\n";
        let mut r = CandumpReader::new(log.as_bytes());
        assert_eq!(r.next_record().unwrap().unwrap().frame.id, 1);
        let e = r.next_record().unwrap().unwrap_err();
        assert_eq!(e.line(), Some(3));
        assert_eq!(e.to_string(), "candump log line 3: expected a hex digit");
        assert_eq!(r.next_record().unwrap().unwrap().frame.id, 3);
        assert!(r.next_record().is_none());
    }

    #[test]
    fn lenient_reader_skips_and_counts_bad_lines() {
        let long = format!("(1.0) can0 001#{}\n", "0".repeat(2000));
        let log = format!("(1.0) can0 001#01\ngarbage\n{long}(2.0) can0 002#02\n(3.0) can0 800#\n(4.0) can0 004#04");
        let mut r = CandumpReader::lenient(log.as_bytes());
        let mut ids = Vec::new();
        while let Some(rec) = r.next_record() {
            ids.push(rec.unwrap().frame.id);
        }
        assert_eq!(ids, vec![1, 2, 4]);
        assert_eq!(r.skipped(), 3);
        assert_eq!(r.last_skipped(), Some((5, LineErrorKind::StandardIdTooLarge(0x800))));
        assert_eq!(r.line_number(), 6);
    }

    #[test]
    fn too_long_line_is_an_error_in_strict_mode() {
        let log = format!("(1.0) can0 001#{}\n(2.0) can0 002#02\n", "0".repeat(2000));
        let mut r = CandumpReader::new(std::io::BufReader::with_capacity(16, log.as_bytes()));
        let e = r.next_record().unwrap().unwrap_err();
        assert!(
            matches!(
                e,
                CandumpError::Line {
                    line: 1,
                    kind: LineErrorKind::LineTooLong
                }
            ),
            "{e}"
        );
        assert_eq!(r.next_record().unwrap().unwrap().frame.id, 2);
    }

    #[test]
    fn a_read_error_names_the_line_being_read() {
        struct Failing(usize);
        impl std::io::Read for Failing {
            fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
                let log = b"(1.0) can0 001#01\n(2.0) can0 00";
                if self.0 >= log.len() {
                    return Err(std::io::Error::other("disk on fire"));
                }
                let n = buf.len().min(log.len() - self.0);
                buf[..n].copy_from_slice(&log[self.0..self.0 + n]);
                self.0 += n;
                Ok(n)
            }
        }
        let mut r = CandumpReader::new(std::io::BufReader::new(Failing(0)));
        assert_eq!(r.next_record().unwrap().unwrap().frame.id, 1);
        let e = r.next_record().unwrap().unwrap_err();
        assert_eq!(e.to_string(), "reading candump log at line 2: disk on fire");
    }

    #[test]
    fn non_utf8_interface_is_named() {
        let mut r = CandumpReader::new(&b"(1.0) ca\xFFn0 001#01\n"[..]);
        let e = r.next_record().unwrap().unwrap_err();
        assert!(matches!(
            e,
            CandumpError::Line {
                line: 1,
                kind: LineErrorKind::InterfaceNotUtf8
            }
        ));
    }

    #[test]
    fn writes_exactly_what_candump_prints() {
        let t = Timestamp(1_436_509_052_249_713_999);
        let f = Frame::new(0x044, &[0x2A, 0x36, 0x6C, 0x2B, 0xBA]).unwrap();
        assert_eq!(write_one(t, "vcan0", &f), "(1436509052.249713) vcan0 044#2A366C2BBA\n");
        let t = Timestamp(12_000_001_000);
        let cases = [
            (
                Frame::new_extended(0x1F, &[0xAB]).unwrap(),
                "(0000000012.000001) can0 0000001F#AB\n",
            ),
            (
                Frame::new_remote(0x7FF, false, 0).unwrap(),
                "(0000000012.000001) can0 7FF#R\n",
            ),
            (
                Frame::new_remote(0x001, true, 3).unwrap(),
                "(0000000012.000001) can0 00000001#R3\n",
            ),
            (
                Frame::new_remote(0x001, false, 8).unwrap().with_len8_dlc(0xC).unwrap(),
                "(0000000012.000001) can0 001#R8_C\n",
            ),
            (
                Frame::new_error(0x40, &[0; 8]).unwrap(),
                "(0000000012.000001) can0 20000040#0000000000000000\n",
            ),
            (
                Frame::new_fd(0x123, false, 0x5, &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]).unwrap(),
                "(0000000012.000001) can0 123##50102030405060708090A0B0C\n",
            ),
            (
                Frame::new(0x10, &[0xFF; 8]).unwrap().with_len8_dlc(15).unwrap(),
                "(0000000012.000001) can0 010#FFFFFFFFFFFFFFFF_F\n",
            ),
            (Frame::new(0x10, &[]).unwrap(), "(0000000012.000001) can0 010#\n"),
        ];
        for (f, want) in cases {
            assert_eq!(write_one(t, "can0", &f), want);
        }
    }

    #[test]
    fn writer_refuses_interface_names_the_format_cannot_carry() {
        let f = Frame::new(1, &[]).unwrap();
        for bad in ["", "two words", "a-name-longer-than-21-bytes", "tab\there", "#x"] {
            let mut w = CandumpWriter::new(Vec::new());
            let e = w.write(Timestamp(0), bad, &f).unwrap_err();
            assert!(matches!(e, CandumpError::BadInterface { .. }), "{bad:?}: {e}");
        }
    }

    #[test]
    fn round_trips_every_frame_kind_through_writer_and_reader() {
        let frames = [
            Frame::new(0x123, &[1, 2, 3]).unwrap(),
            Frame::new(0, &[]).unwrap(),
            Frame::new_extended(0x1FFF_FFFF, &[0xDE, 0xAD, 0xBE, 0xEF, 0, 1, 2, 3]).unwrap(),
            Frame::new_remote(0x7FF, false, 8).unwrap(),
            Frame::new_remote(0x7FF, false, 8).unwrap().with_len8_dlc(10).unwrap(),
            Frame::new_remote(0x1234, true, 2).unwrap(),
            Frame::new_error(0x0000_0204, &[0, 0x10, 0, 0, 0, 0, 0x80, 0x7F]).unwrap(),
            Frame::new_fd(0x55, false, 1, &[0x77; 64]).unwrap(),
            Frame::new_fd(0x1ABC_DEF0, true, 6, &[0x01; 20]).unwrap(),
            Frame::new(0x100, &[9; 8]).unwrap().with_len8_dlc(9).unwrap(),
        ];
        let mut w = CandumpWriter::new(Vec::new());
        for (i, f) in frames.iter().enumerate() {
            w.write(Timestamp(1_700_000_000_000_000_000 + i as u64 * 1000), "vcan0", f)
                .unwrap();
        }
        assert_eq!(w.lines_written(), frames.len() as u64);
        let bytes = w.into_inner().unwrap();
        let mut r = CandumpReader::new(&bytes[..]);
        for (i, f) in frames.iter().enumerate() {
            let rec = r.next_record().unwrap().unwrap();
            assert_eq!(rec.frame, *f, "frame {i}");
            assert_eq!(rec.t, Timestamp(1_700_000_000_000_000_000 + i as u64 * 1000));
            assert_eq!(rec.iface, "vcan0");
        }
        assert!(r.next_record().is_none());
    }

    mod props {
        use super::*;
        use proptest::prelude::*;

        fn arb_frame() -> impl Strategy<Value = Frame> {
            let data8 = proptest::collection::vec(any::<u8>(), 0..=8);
            let fd_len = prop::sample::select(vec![0usize, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]);
            prop_oneof![
                (0u32..=SFF_MAX_ID, data8.clone()).prop_map(|(id, d)| Frame::new(id, &d).unwrap()),
                (0u32..=EFF_MAX_ID, data8.clone()).prop_map(|(id, d)| Frame::new_extended(id, &d).unwrap()),
                (0u32..=EFF_MAX_ID, any::<bool>(), 0usize..=8).prop_map(|(id, ext, n)| {
                    Frame::new_remote(if ext { id } else { id & SFF_MAX_ID }, ext, n).unwrap()
                }),
                (0u32..=EFF_MAX_ID, data8).prop_map(|(c, d)| Frame::new_error(c, &d).unwrap()),
                (0u32..=EFF_MAX_ID, any::<bool>(), 0u8..16, fd_len, any::<u8>()).prop_map(|(id, ext, fl, n, seed)| {
                    let d: Vec<u8> = (0..n).map(|i| seed.wrapping_mul(31).wrapping_add(i as u8)).collect();
                    Frame::new_fd(if ext { id } else { id & SFF_MAX_ID }, ext, fl, &d).unwrap()
                }),
                (0u32..=SFF_MAX_ID, any::<[u8; 8]>(), 9u8..=15)
                    .prop_map(|(id, d, dlc)| Frame::new(id, &d).unwrap().with_len8_dlc(dlc).unwrap()),
            ]
        }

        proptest! {
            #[test]
            fn writer_then_reader_gives_back_the_frames(
                recs in proptest::collection::vec((0u64..=u64::MAX / 2, "[a-z][a-z0-9]{0,14}", arb_frame()), 1..20)
            ) {
                let mut w = CandumpWriter::new(Vec::new());
                for (t, iface, f) in &recs {
                    w.write(Timestamp(*t), iface, f).unwrap();
                }
                let bytes = w.into_inner().unwrap();
                let mut r = CandumpReader::new(&bytes[..]);
                for (t, iface, f) in &recs {
                    let rec = r.next_record().unwrap().unwrap();
                    prop_assert_eq!(rec.t, Timestamp(t / 1000 * 1000));
                    prop_assert_eq!(rec.iface, iface.as_str());
                    prop_assert_eq!(rec.frame, *f);
                }
                prop_assert!(r.next_record().is_none());
            }

            #[test]
            fn reader_never_panics_on_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
                let mut r = CandumpReader::lenient(&bytes[..]);
                while let Some(rec) = r.next_record() {
                    let _ = rec;
                }
            }

            #[test]
            fn reader_never_panics_on_near_miss_lines(s in "\\([0-9]{1,12}\\.[0-9]{0,10}\\) [a-z0-9]{1,5} [0-9A-Fa-f#R_.]{0,40}") {
                let _ = parse_line(s.as_bytes());
            }
        }
    }
}
