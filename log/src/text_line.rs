//! What the line parsers of the text formats share: the line a parser
//! returns ([`Parsed`], [`LineResult`]), what can be wrong with a line
//! ([`TextErrorKind`]), and the byte-level lexing helpers (trimming, tokens,
//! decimal and hex numbers, DLCs, times), and reading one length-capped line
//! ([`read_capped_line`], for this and the candump reader). The formats ([`crate::asc`],
//! [`crate::trc`], [`crate::pycsv`]) build on this; [`crate::text`]'s reader
//! drives them, so neither imports the other.

use crate::mcap::FrameDir;
use srx_protocol::frame::{Frame, Timestamp};
use std::fmt;
use std::io::{self, BufRead};

/// Longest line the text readers take, in bytes. The longest valid line, an
/// ASC CAN FD frame of 64 bytes with a message name and all trailing fields,
/// is well under 1000 bytes.
pub const MAX_TEXT_LINE: usize = 4096;

/// Reads one line of `input` into `line` (emptied first; without its `\n`,
/// found by `find_newline`). `Ok(None)` at the end of input, `Ok(Some(true))`
/// when the line was longer than `max` bytes: it is consumed, not kept, so
/// a damaged file without newlines never grows `line` beyond `max`.
#[inline]
pub(crate) fn read_capped_line<R: BufRead>(
    input: &mut R,
    line: &mut Vec<u8>,
    max: usize,
    find_newline: impl Fn(&[u8]) -> Option<usize>,
) -> io::Result<Option<bool>> {
    line.clear();
    let mut too_long = false;
    let mut any = false;
    loop {
        let buf = match input.fill_buf() {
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
        let (chunk, used, done) = match find_newline(buf) {
            Some(i) => (&buf[..i], i + 1, true),
            None => (buf, buf.len(), false),
        };
        if !too_long {
            if line.len() + chunk.len() > max {
                too_long = true;
            } else {
                line.extend_from_slice(chunk);
            }
        }
        input.consume(used);
        if done {
            break;
        }
    }
    Ok(Some(too_long))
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
    fn fd_dlcs_and_lengths_agree() {
        for dlc in 0..16u8 {
            let len = dlc_to_len(dlc).unwrap_or(0);
            assert_eq!(len_to_dlc(len as usize), dlc);
        }
    }
}
