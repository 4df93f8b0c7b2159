//! The text log formats of other tools, read as streams: Vector ASC
//! ([`asc`](crate::log::asc)), PEAK PCAN TRC ([`trc`](crate::log::trc)) and
//! python-can's CSV ([`pycsv`](crate::log::pycsv)).
//!
//! [`TextReader`] reads any [`BufRead`] in constant memory, as the candump
//! reader does: one line buffer is reused, a line longer than
//! [`MAX_TEXT_LINE`] bytes is consumed without being kept (an error, or a
//! skip in lenient mode), and each [`TextRecord`] borrows its interface name
//! from the reader.
//!
//! # Interfaces
//!
//! ASC channels and TRC buses are numbered from 1; channel (bus) `N` is read
//! as interface `can{N-1}`: channel 1 is `can0`, as python-can's
//! `can.logconvert` names it when it converts such a file to a candump log.
//! Formats without a channel (TRC 1.0 and 1.1, python-can CSV) put every
//! frame on `can0`.
//!
//! # Errors and lenient mode
//!
//! A line that should be a frame but is not (a bad id, fewer data bytes than
//! its length says: a file cut short, a bad timestamp) is a
//! [`TextError::Line`] naming the format, the line number and what is wrong.
//! In lenient mode such lines are skipped and counted
//! ([`TextReader::skipped`]). Lines that are not frames in the format's own
//! terms (ASC comments, header keywords, statistics, system variables and
//! other events; TRC comments and status, error-counter and event records)
//! are ignored in both modes, as the tools that write them expect.

use crate::frame::{Frame, Timestamp};
use crate::log::mcap::FrameDir;
use crate::log::{asc, pycsv, trc};
use std::fmt;
use std::io::{self, BufRead};

/// Longest line the text readers take, in bytes. The longest valid line, an
/// ASC CAN FD frame of 64 bytes with a message name and all trailing fields,
/// is well under 1000 bytes.
pub const MAX_TEXT_LINE: usize = 4096;

/// The text formats of other tools that [`TextReader`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TextFormat {
    /// Vector ASC.
    Asc,
    /// PEAK PCAN TRC (1.0, 1.1, 1.3, 2.0, 2.1).
    Trc,
    /// python-can's CSV.
    Csv,
}

impl TextFormat {
    /// What a user calls it.
    pub fn name(self) -> &'static str {
        match self {
            TextFormat::Asc => "Vector ASC",
            TextFormat::Trc => "PEAK PCAN TRC",
            TextFormat::Csv => "python-can CSV",
        }
    }
}

/// The text format `head` (the first bytes of a log) is in, from its first
/// line: `date ` (ASC; also `// ` comment or `base ` header lines, which
/// some tools write first), `;$FILEVERSION` or `;###` (TRC), the
/// `timestamp,arbitration_id` header (python-can CSV).
pub fn detect_text_format(head: &[u8]) -> Option<TextFormat> {
    let head = head.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(head);
    let starts =
        |prefix: &str| head.len() >= prefix.len() && head[..prefix.len()].eq_ignore_ascii_case(prefix.as_bytes());
    if starts("date ") || (starts("base ") && (contains(head, b"timestamps") || contains(head, b"Timestamps"))) {
        Some(TextFormat::Asc)
    } else if head.starts_with(b";$FILEVERSION") || head.starts_with(b";###") {
        Some(TextFormat::Trc)
    } else if starts("timestamp,arbitration_id") {
        Some(TextFormat::Csv)
    } else {
        None
    }
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    let first_line = &hay[..memchr::memchr(b'\n', hay).unwrap_or(hay.len())];
    first_line.windows(needle.len()).any(|w| w == needle)
}

/// What is wrong with a line of a text log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TextErrorKind {
    /// The line is longer than [`MAX_TEXT_LINE`].
    LineTooLong,
    /// The timestamp is not a decimal number of the format's unit.
    BadTimestamp,
    /// The time does not fit (before 1970 or after 2554).
    TimeOutOfRange,
    /// The line ends where more fields are needed (a file cut short?).
    CutShort,
    /// A channel or bus number that is not a number from 1 to 65535.
    BadChannel,
    /// An identifier that is not a number of the format's base.
    BadId,
    /// An identifier above 0x7FF for a standard or 0x1FFFFFFF for an extended frame.
    IdTooLarge(u32),
    /// A direction other than `Rx` / `Tx`.
    BadDirection,
    /// A frame type other than the format's (`d` / `r` in ASC, `DT`, `RR`, `FD`, ... in TRC).
    BadFrameType,
    /// A DLC or length that is not a number, or too large for the frame.
    BadLength,
    /// A length that no CAN FD DLC encodes.
    BadFdLength(u8),
    /// A data byte that is not a number of the format's base (0-255).
    BadByte,
    /// Fewer data bytes than the length says.
    MissingBytes {
        /// Bytes the length says.
        want: u8,
        /// Bytes on the line.
        got: u8,
    },
    /// Text after the data where the format has none.
    TrailingText,
    /// A header line (ASC `date`, `base`; TRC `$STARTTIME`, `$COLUMNS`) that is not understood.
    BadHeader,
    /// A TRC file version this reader does not read (1.2 and anything unknown).
    UnsupportedVersion,
    /// A python-can CSV line without its 7 comma-separated fields.
    CsvFields,
    /// A 0/1 flag field of python-can CSV that is neither.
    BadFlag,
    /// python-can CSV data that is not base64.
    BadBase64,
    /// A python-can CSV line whose `dlc` is not the number of data bytes.
    DlcMismatch,
}

impl fmt::Display for TextErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use TextErrorKind::*;
        match *self {
            LineTooLong => write!(f, "line longer than {MAX_TEXT_LINE} bytes"),
            BadTimestamp => write!(f, "the timestamp is not a decimal number"),
            TimeOutOfRange => write!(f, "the time is out of range (before 1970 or after 2554)"),
            CutShort => write!(f, "the line ends early (the file cut short?)"),
            BadChannel => write!(f, "the channel is not a number from 1 to 65535"),
            BadId => write!(f, "the identifier is not a number"),
            IdTooLarge(id) => write!(
                f,
                "identifier 0x{id:X} is too large (standard ids go to 0x7FF, extended to 0x1FFFFFFF)"
            ),
            BadDirection => write!(f, "the direction is not Rx or Tx"),
            BadFrameType => write!(f, "unknown frame type"),
            BadLength => write!(f, "the DLC or length is not a number the frame can have"),
            BadFdLength(n) => write!(f, "{n} bytes is not a CAN FD length (0-8, 12, 16, 20, 24, 32, 48, 64)"),
            BadByte => write!(f, "a data byte is not a number from 0 to 255"),
            MissingBytes { want, got } => {
                write!(f, "{got} data bytes where the length says {want} (the file cut short?)")
            }
            TrailingText => write!(f, "unexpected text after the data"),
            BadHeader => write!(f, "header line not understood"),
            UnsupportedVersion => write!(f, "TRC file version not supported (supported: 1.0, 1.1, 1.3, 2.0, 2.1)"),
            CsvFields => write!(
                f,
                "expected 7 comma-separated fields: timestamp,arbitration_id,extended,remote,error,dlc,data"
            ),
            BadFlag => write!(f, "the extended/remote/error fields must be 0 or 1"),
            BadBase64 => write!(f, "the data field is not base64"),
            DlcMismatch => write!(f, "the dlc field is not the number of data bytes"),
        }
    }
}

/// Errors reading a text log.
#[derive(Debug, thiserror::Error)]
pub enum TextError {
    /// A line that is not what the format says.
    #[error("{} line {line}: {kind}", format.name())]
    Line {
        /// The format.
        format: TextFormat,
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        kind: TextErrorKind,
    },
    /// Reading failed.
    #[error("reading the {} log at line {line}: {source}", format.name())]
    Read {
        /// The format.
        format: TextFormat,
        /// The line being read (1-based).
        line: u64,
        /// What the OS said.
        #[source]
        source: io::Error,
    },
}

impl TextError {
    /// The 1-based line number this error is about.
    pub fn line(&self) -> u64 {
        match self {
            TextError::Line { line, .. } | TextError::Read { line, .. } => *line,
        }
    }
}

/// One frame of a text log. The interface name borrows the reader.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TextRecord<'a> {
    /// When it was seen: time since the Unix epoch where the log says when
    /// it started (ASC `date`, TRC `$STARTTIME`, python-can CSV), else time
    /// since the start of the log.
    pub t: Timestamp,
    /// The interface: `can{N-1}` for channel `N` (see the [module docs](self)).
    pub iface: &'a str,
    /// The frame.
    pub frame: Frame,
    /// Received or sent, where the format says (ASC, TRC 1.1 and later).
    pub dir: Option<FrameDir>,
}

/// A frame as a format's line parser gives it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Parsed {
    pub t: Timestamp,
    /// 1-based channel number.
    pub channel: u16,
    pub frame: Frame,
    pub dir: Option<FrameDir>,
}

/// What a line is.
pub(crate) type LineResult = Result<Option<Parsed>, TextErrorKind>;

enum State {
    Asc(asc::AscState),
    Trc(trc::TrcState),
    Csv(pycsv::CsvState),
}

/// A streaming reader of ASC, TRC or python-can CSV logs (see the [module docs](self)).
pub struct TextReader<R> {
    inner: R,
    format: TextFormat,
    state: State,
    line: Vec<u8>,
    line_no: u64,
    lenient: bool,
    skipped: u64,
    last_skip: Option<(u64, TextErrorKind)>,
    channel: u16,
    iface: [u8; 8],
    iface_len: usize,
}

impl<R: BufRead> TextReader<R> {
    /// A strict reader of `format`: the first bad line is an error.
    pub fn new(inner: R, format: TextFormat) -> Self {
        let state = match format {
            TextFormat::Asc => State::Asc(asc::AscState::default()),
            TextFormat::Trc => State::Trc(trc::TrcState::default()),
            TextFormat::Csv => State::Csv(pycsv::CsvState::default()),
        };
        let mut r = TextReader {
            inner,
            format,
            state,
            line: Vec::with_capacity(MAX_TEXT_LINE),
            line_no: 0,
            lenient: false,
            skipped: 0,
            last_skip: None,
            channel: 0,
            iface: [0; 8],
            iface_len: 0,
        };
        r.set_iface(1);
        r
    }

    /// Switch lenient mode on or off: bad lines are skipped and counted.
    pub fn set_lenient(&mut self, lenient: bool) {
        self.lenient = lenient;
    }

    /// The format read.
    pub fn format(&self) -> TextFormat {
        self.format
    }

    /// Bad lines skipped so far (lenient mode).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The line number and reason of the last skipped line (lenient mode).
    pub fn last_skipped(&self) -> Option<(u64, TextErrorKind)> {
        self.last_skip
    }

    /// The next frame with its line number, `None` at the end. In strict
    /// mode a bad line is an error and the next call goes on after it.
    pub fn next_numbered(&mut self) -> Option<Result<(u64, TextRecord<'_>), TextError>> {
        let p = loop {
            let too_long = match self.read_line() {
                Ok(None) => return None,
                Ok(Some(t)) => t,
                Err(source) => {
                    return Some(Err(TextError::Read {
                        format: self.format,
                        line: self.line_no + 1,
                        source,
                    }));
                }
            };
            let r = if too_long {
                Err(TextErrorKind::LineTooLong)
            } else {
                let line = trim(&self.line);
                match &mut self.state {
                    State::Asc(s) => s.parse_line(line),
                    State::Trc(s) => s.parse_line(line),
                    State::Csv(s) => s.parse_line(line),
                }
            };
            match r {
                Ok(Some(p)) => break p,
                Ok(None) => continue,
                Err(kind) if self.lenient => {
                    self.skipped += 1;
                    self.last_skip = Some((self.line_no, kind));
                }
                Err(kind) => {
                    return Some(Err(TextError::Line {
                        format: self.format,
                        line: self.line_no,
                        kind,
                    }));
                }
            }
        };
        if p.channel != self.channel {
            self.set_iface(p.channel);
        }
        // The name is ASCII written by set_iface.
        let iface = std::str::from_utf8(&self.iface[..self.iface_len]).unwrap_or("can");
        Some(Ok((
            self.line_no,
            TextRecord {
                t: p.t,
                iface,
                frame: p.frame,
                dir: p.dir,
            },
        )))
    }

    /// The next frame, `None` at the end.
    pub fn next_record(&mut self) -> Option<Result<TextRecord<'_>, TextError>> {
        self.next_numbered().map(|r| r.map(|(_, rec)| rec))
    }

    /// `can{channel-1}` into the interface buffer (channel >= 1).
    fn set_iface(&mut self, channel: u16) {
        self.channel = channel;
        let mut n = channel.saturating_sub(1);
        let mut digits = [0u8; 5];
        let mut k = 0;
        loop {
            digits[k] = b'0' + (n % 10) as u8;
            k += 1;
            n /= 10;
            if n == 0 {
                break;
            }
        }
        self.iface[..3].copy_from_slice(b"can");
        for i in 0..k {
            self.iface[3 + i] = digits[k - 1 - i];
        }
        self.iface_len = 3 + k;
    }

    /// One line into `self.line` (without `\n`); `Ok(Some(true))` when it
    /// was too long (consumed, not kept).
    fn read_line(&mut self) -> io::Result<Option<bool>> {
        self.line.clear();
        let mut too_long = false;
        let mut any = false;
        loop {
            let buf = match self.inner.fill_buf() {
                Ok(b) => b,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            if buf.is_empty() {
                if !any {
                    return Ok(None);
                }
                break;
            }
            any = true;
            let (chunk, used, done) = match memchr::memchr(b'\n', buf) {
                Some(i) => (&buf[..i], i + 1, true),
                None => (buf, buf.len(), false),
            };
            if !too_long {
                if self.line.len() + chunk.len() > MAX_TEXT_LINE {
                    too_long = true;
                } else {
                    self.line.extend_from_slice(chunk);
                }
            }
            self.inner.consume(used);
            if done {
                break;
            }
        }
        self.line_no += 1;
        if self.line_no == 1 && self.line.starts_with(b"\xEF\xBB\xBF") {
            self.line.drain(..3);
        }
        Ok(Some(too_long))
    }
}

/// `s` without leading and trailing ASCII whitespace (`\r` included).
#[inline]
pub(crate) fn trim(s: &[u8]) -> &[u8] {
    let mut a = 0;
    let mut b = s.len();
    while a < b && s[a].is_ascii_whitespace() {
        a += 1;
    }
    while b > a && s[b - 1].is_ascii_whitespace() {
        b -= 1;
    }
    &s[a..b]
}

/// Whitespace-separated tokens of a line, without allocating.
pub(crate) struct Tokens<'a> {
    s: &'a [u8],
    i: usize,
}

impl<'a> Tokens<'a> {
    pub fn new(s: &'a [u8]) -> Self {
        Tokens { s, i: 0 }
    }

    /// The rest of the line after the tokens taken so far, trimmed.
    pub fn rest(&self) -> &'a [u8] {
        trim(&self.s[self.i.min(self.s.len())..])
    }
}

impl<'a> Iterator for Tokens<'a> {
    type Item = &'a [u8];

    #[inline]
    fn next(&mut self) -> Option<&'a [u8]> {
        let s = self.s;
        let mut i = self.i;
        while i < s.len() && (s[i] == b' ' || s[i] == b'\t') {
            i += 1;
        }
        if i == s.len() {
            self.i = i;
            return None;
        }
        let start = i;
        while i < s.len() && s[i] != b' ' && s[i] != b'\t' {
            i += 1;
        }
        self.i = i;
        Some(&s[start..i])
    }
}

/// A decimal number `DIGITS[.DIGITS]` scaled by `10^scale` to an integer
/// (nanoseconds for seconds with `scale` 9, for milliseconds with 6); digits
/// past the scale are dropped (truncation, as the writers of these formats
/// truncate). `None` for anything else or on overflow.
#[inline]
pub(crate) fn parse_decimal(s: &[u8], scale: u32) -> Option<u64> {
    let mut i = 0;
    let mut int: u64 = 0;
    while i < s.len() && s[i].is_ascii_digit() {
        int = int.checked_mul(10)?.checked_add((s[i] - b'0') as u64)?;
        i += 1;
    }
    let int_digits = i;
    let mut frac: u64 = 0;
    let mut nfrac = 0u32;
    if i < s.len() && s[i] == b'.' {
        i += 1;
        while i < s.len() && s[i].is_ascii_digit() {
            if nfrac < scale {
                frac = frac * 10 + (s[i] - b'0') as u64;
                nfrac += 1;
            }
            i += 1;
        }
    }
    if i != s.len() || (int_digits == 0 && nfrac == 0) {
        return None;
    }
    int.checked_mul(10u64.pow(scale))?
        .checked_add(frac * 10u64.pow(scale - nfrac))
}

/// A hex number of up to 8 digits.
#[inline]
pub(crate) fn parse_hex_u32(s: &[u8]) -> Option<u32> {
    if s.is_empty() || s.len() > 8 {
        return None;
    }
    let mut v = 0u32;
    for &b in s {
        let d = (b as char).to_digit(16)?;
        v = (v << 4) | d;
    }
    Some(v)
}

/// A decimal number that fits a `u32`.
#[inline]
pub(crate) fn parse_dec_u32(s: &[u8]) -> Option<u32> {
    if s.is_empty() || s.len() > 10 {
        return None;
    }
    let mut v = 0u64;
    for &b in s {
        if !b.is_ascii_digit() {
            return None;
        }
        v = v * 10 + (b - b'0') as u64;
    }
    u32::try_from(v).ok()
}

/// The payload length of CAN FD DLC `dlc` (ISO 11898-1:2015, table 5).
pub(crate) fn dlc_to_len(dlc: u8) -> Option<u8> {
    const LEN: [u8; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];
    LEN.get(dlc as usize).copied()
}

/// The DLC of CAN FD payload length `len` (ISO 11898-1:2015, table 5).
pub(crate) fn len_to_dlc(len: usize) -> u8 {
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

/// `base + rel`, or [`TextErrorKind::TimeOutOfRange`].
#[inline]
pub(crate) fn add_time(base: u64, rel: u64) -> Result<Timestamp, TextErrorKind> {
    base.checked_add(rel)
        .map(Timestamp)
        .ok_or(TextErrorKind::TimeOutOfRange)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimals_scale_and_truncate() {
        assert_eq!(parse_decimal(b"1.5", 9), Some(1_500_000_000));
        assert_eq!(parse_decimal(b"12", 6), Some(12_000_000));
        assert_eq!(parse_decimal(b"0.1234567891", 9), Some(123_456_789));
        assert_eq!(parse_decimal(b"1841.3", 6), Some(1_841_300_000));
        assert_eq!(parse_decimal(b".5", 3), Some(500));
        for bad in [&b""[..], b".", b"1.2.3", b"-1.0", b"1e5", b"99999999999999999999.0"] {
            assert_eq!(parse_decimal(bad, 9), None, "{:?}", String::from_utf8_lossy(bad));
        }
    }

    #[test]
    fn detects_the_text_formats_by_their_first_line() {
        assert_eq!(
            detect_text_format(b"date Thu Dec 17 09:12:34.567 pm 2026\n"),
            Some(TextFormat::Asc)
        );
        assert_eq!(
            detect_text_format(b"base hex  timestamps absolute\n"),
            Some(TextFormat::Asc)
        );
        assert_eq!(detect_text_format(b";$FILEVERSION=2.1\n"), Some(TextFormat::Trc));
        assert_eq!(detect_text_format(b";##########\n"), Some(TextFormat::Trc));
        assert_eq!(
            detect_text_format(b"timestamp,arbitration_id,extended,remote,error,dlc,data\n"),
            Some(TextFormat::Csv)
        );
        assert_eq!(detect_text_format(b"(1.0) can0 123#\n"), None);
        assert_eq!(detect_text_format(b"based on nothing\n"), None);
    }

    #[test]
    fn fd_dlcs_and_lengths_agree() {
        for dlc in 0..16u8 {
            let len = dlc_to_len(dlc).unwrap_or(0);
            assert_eq!(len_to_dlc(len as usize), dlc);
        }
    }
}
