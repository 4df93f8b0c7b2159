//! The text log formats of other tools, read as streams: Vector ASC
//! ([`asc`](crate::asc)), PEAK PCAN TRC ([`trc`](crate::trc)) and
//! python-can's CSV ([`pycsv`](crate::pycsv)).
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

use crate::mcap::FrameDir;
pub use crate::text_line::{MAX_TEXT_LINE, TextErrorKind};
use crate::text_line::{read_capped_line, trim};
use crate::{asc, pycsv, trc};
use srx_protocol::frame::{Frame, Timestamp};
use std::io::{self, BufRead};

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

    /// The ASC event lines that are no frame, skipped so far by kind
    /// (empty for the other formats).
    pub fn asc_events(&self) -> Vec<(asc::AscEvent, u64)> {
        match &self.state {
            State::Asc(s) => s.events(),
            _ => Vec::new(),
        }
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
        let Some(too_long) = read_capped_line(&mut self.inner, &mut self.line, MAX_TEXT_LINE, |b| {
            memchr::memchr(b'\n', b)
        })?
        else {
            return Ok(None);
        };
        self.line_no += 1;
        if self.line_no == 1 && self.line.starts_with(b"\xEF\xBB\xBF") {
            self.line.drain(..3);
        }
        Ok(Some(too_long))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
