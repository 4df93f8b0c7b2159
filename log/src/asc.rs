//! Vector ASC logs (CANoe, CANalyzer, python-can's `ASCWriter`): read
//! through [`TextReader`](crate::text::TextReader), written by
//! [`AscWriter`].
//!
//! # The format as read
//!
//! ```text
//! date Thu Dec 17 21:56:48.123 2026
//! base hex  timestamps absolute
//! internal events logged
//! Begin Triggerblock Thu Dec 17 21:56:48.123 2026
//!    0.000000 Start of measurement
//!    0.001000 1  123             Rx   d 8 01 02 03 04 05 06 07 08
//!    0.002000 2  1ABCDEFx        Tx   d 2 AA BB
//!    0.003000 1  321             Rx   r 8
//!    0.004000 1  ErrorFrame
//!    0.005000 CANFD   1 Rx        456                                   1 0 9 12 00 01 02 03 04 05 06 07 08 09 0A 0B        0    0     3000        0        0        0        0        0
//! End TriggerBlock
//! ```
//!
//! - Times are seconds since the start of the measurement, whose wall time
//!   is the `date` line, or a later `Begin Triggerblock <date>` line (python-can
//!   writes the time of the first frame there). ASC dates carry no time
//!   zone; they are the recording machine's local time (as CANoe and
//!   python-can write and python-can reads them), so they are read, and
//!   written, in [`time_zone`]: local time by default, `srxcan --tz utc` or
//!   `--tz +02:00` to say otherwise ([`set_time_zone`]). The date has milliseconds at best, so absolute
//!   times are as exact as the writer's date; times between frames keep the
//!   file's resolution (1 µs as CANoe and python-can write it, up to 1 ns).
//!   A file without a date gives times since the start of the measurement.
//! - `timestamps relative` (a Vector option) makes each time the gap since
//!   the previous event; the reader sums them. `timestamps absolute` (the
//!   default) is the usual time since the start.
//! - `base hex` (the default) or `base dec`: the number base of ids, DLCs and
//!   data bytes.
//! - Channel `N` is interface `can{N-1}` (see [`text`](crate::text)).
//! - `Rx` / `Tx` is the record's direction; `TxRq` (transmit requests) and
//!   every other event (statistics, chip status, system variables, log
//!   triggers, other buses) are skipped and counted by kind ([`AscEvent`]),
//!   never a stop; header lines and comments are ignored.
//! - Ids with an `x` suffix are extended; `r` frames are remote with the DLC
//!   after them (none: 0, also when CANoe's `Length = ... BitCount = ...`
//!   follows `r` directly); a classic DLC of 9-15 is 8 data bytes with that
//!   raw DLC. `ErrorFrame` lines are error frames without class bits or data
//!   (the format records neither in SocketCAN's terms).
//! - `CANFD` lines: channel, direction, id, an optional symbolic name, BRS,
//!   ESI, DLC, data length, data, then the message duration and length and
//!   the flags word; a flags word without the EDL bit (0x1000) marks a
//!   classic frame written in the FD layout (remote when bit 0x10 is set).
//!   Without a flags word the frame is CAN FD.
//! - Text after the data (CANoe's `Length = ... BitCount = ... ID = ...`) is ignored.

use crate::civil_time::CivilTime;
use crate::mcap::FrameDir;
use crate::text_line::{LineResult, Parsed, TextErrorKind, Tokens, add_time, dlc_to_len, len_to_dlc, parse_decimal};
use srx_protocol::frame::{
    CAN_MAX_LEN, CANFD_MAX_LEN, EFF_MAX_ID, Frame, FrameKind, SFF_MAX_ID, Timestamp, is_valid_fd_len,
};
use std::io::{self, BufWriter, Write};

use TextErrorKind as K;

/// What the header lines said so far.
#[derive(Debug)]
pub(crate) struct AscState {
    /// Wall time of the start of the measurement \[ns since the epoch\].
    start: u64,
    hex: bool,
    relative: bool,
    /// The last event's time (for `timestamps relative`).
    last: u64,
    /// Event lines that are no frame, counted by kind ([`AscEvent`]).
    events: [u64; AscEvent::ALL.len()],
}

/// The kinds of ASC event line that carry no CAN frame: skipped, counted
/// ([`crate::text::TextReader::asc_events`]), never a stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AscEvent {
    /// `Start of measurement`.
    StartOfMeasurement,
    /// `CAN 1 Status:chip status error active` and other chip states.
    ChipStatus,
    /// `1 Statistic: D 10 R 0 XD 0 ...` bus statistics.
    Statistics,
    /// A transmit request (`TxRq`) of a frame.
    TransmitRequest,
    /// `SV:` system variables and `EV:` environment variables.
    Variable,
    /// `OverloadFrame` and other bus events on a channel.
    BusEvent,
    /// Other buses and protocols (LIN, FlexRay, Ethernet, J1939 transport,
    /// ...) and everything else with a time and no CAN frame.
    Other,
}

impl AscEvent {
    /// Every kind, in the order of the counts.
    pub const ALL: [AscEvent; 7] = [
        AscEvent::StartOfMeasurement,
        AscEvent::ChipStatus,
        AscEvent::Statistics,
        AscEvent::TransmitRequest,
        AscEvent::Variable,
        AscEvent::BusEvent,
        AscEvent::Other,
    ];

    /// What the kind is, for a summary line.
    pub fn name(self) -> &'static str {
        match self {
            AscEvent::StartOfMeasurement => "start of measurement",
            AscEvent::ChipStatus => "chip status",
            AscEvent::Statistics => "bus statistics",
            AscEvent::TransmitRequest => "transmit requests",
            AscEvent::Variable => "system/environment variables",
            AscEvent::BusEvent => "other CAN bus events",
            AscEvent::Other => "other events",
        }
    }
}

impl Default for AscState {
    fn default() -> Self {
        AscState {
            start: 0,
            hex: true,
            relative: false,
            last: 0,
            events: [0; AscEvent::ALL.len()],
        }
    }
}

fn eq(a: &[u8], b: &str) -> bool {
    a.eq_ignore_ascii_case(b.as_bytes())
}

impl AscState {
    /// The event lines skipped so far, by kind (kinds never seen left out).
    pub(crate) fn events(&self) -> Vec<(AscEvent, u64)> {
        AscEvent::ALL
            .iter()
            .zip(self.events)
            .filter(|(_, n)| *n > 0)
            .map(|(k, n)| (*k, n))
            .collect()
    }

    fn skip(&mut self, kind: AscEvent) -> LineResult {
        self.events[kind as usize] += 1;
        Ok(None)
    }

    pub(crate) fn parse_line(&mut self, line: &[u8]) -> LineResult {
        let Some(&first) = line.first() else {
            return Ok(None);
        };
        let mut tok = Tokens::new(line);
        if !first.is_ascii_digit() {
            return self.header(line);
        }
        let ts = tok.next().ok_or(K::CutShort)?;
        let t = parse_decimal(ts, 9).ok_or(K::BadTimestamp)?;
        let t = if self.relative {
            self.last.checked_add(t).ok_or(K::TimeOutOfRange)?
        } else {
            t
        };
        self.last = t;
        let Some(second) = tok.next() else {
            return Err(K::CutShort);
        };
        if eq(second, "CANFD") {
            return self.fd(t, tok);
        }
        if !second[0].is_ascii_digit() {
            // "Start of measurement", "SV:", "CAN 1 Status:...", "J1939TP" and the like.
            let kind = if eq(second, "Start") {
                AscEvent::StartOfMeasurement
            } else if eq(second, "CAN") {
                AscEvent::ChipStatus
            } else if eq(second, "SV:") || eq(second, "EV:") {
                AscEvent::Variable
            } else {
                AscEvent::Other
            };
            return self.skip(kind);
        }
        let channel = channel(second)?;
        let third = tok.next().ok_or(K::CutShort)?;
        if eq(third, "ErrorFrame") {
            return self.error_frame(t, channel);
        }
        let dir = match tok.next() {
            Some(d) if eq(d, "Rx") => FrameDir::Rx,
            Some(d) if eq(d, "Tx") => FrameDir::Tx,
            None if self.looks_like_id(third) => return Err(K::CutShort),
            Some(d) if eq(d, "TxRq") => return self.skip(AscEvent::TransmitRequest),
            _ if eq(third, "Statistic:") => return self.skip(AscEvent::Statistics),
            // OverloadFrame, error counters and other events on the channel.
            _ => return self.skip(AscEvent::BusEvent),
        };
        let (id, extended) = self.id(third)?;
        let kind = tok.next().ok_or(K::CutShort)?;
        let frame = if eq(kind, "r") {
            // CANoe writes `r 8`, `r` alone, and either followed by
            // `Length = 0 BitCount = 44 ID = 801`: no number after `r` is
            // DLC 0 (as python-can reads it).
            let dlc = match tok.next() {
                Some(d) if d.first().is_some_and(|c| c.is_ascii_hexdigit()) && self.num(d).is_some() => {
                    self.num(d).ok_or(K::BadLength)?
                }
                Some(d) if d.first().is_some_and(|c| c.is_ascii_digit()) => return Err(K::BadLength),
                _ => 0,
            };
            remote(id, extended, dlc)?
        } else if eq(kind, "d") {
            let dlc = self.num(tok.next().ok_or(K::CutShort)?).ok_or(K::BadLength)?;
            if dlc > 15 {
                return Err(K::BadLength);
            }
            let n = (dlc as usize).min(CAN_MAX_LEN);
            let mut data = [0u8; CAN_MAX_LEN];
            self.bytes(&mut tok, &mut data[..n])?;
            let f = if extended {
                Frame::new_extended(id, &data[..n])
            } else {
                Frame::new(id, &data[..n])
            }
            .map_err(|_| K::IdTooLarge(id))?;
            if dlc > 8 {
                f.with_len8_dlc(dlc as u8).map_err(|_| K::BadLength)?
            } else {
                f
            }
        } else {
            return Err(K::BadFrameType);
        };
        Ok(Some(Parsed {
            t: add_time(self.start, t)?,
            channel,
            frame,
            dir: Some(dir),
        }))
    }

    fn error_frame(&self, t: u64, channel: u16) -> LineResult {
        let frame = Frame::new_error(0, &[]).map_err(|_| K::BadLength)?;
        Ok(Some(Parsed {
            t: add_time(self.start, t)?,
            channel,
            frame,
            dir: None,
        }))
    }

    /// `CANFD ch dir id [name] brs esi dlc len data... [duration length flags ...]`.
    fn fd(&self, t: u64, mut tok: Tokens<'_>) -> LineResult {
        let channel = channel(tok.next().ok_or(K::CutShort)?)?;
        let d = tok.next().ok_or(K::CutShort)?;
        if eq(d, "ErrorFrame") {
            return self.error_frame(t, channel);
        }
        let dir = if eq(d, "Rx") {
            FrameDir::Rx
        } else if eq(d, "Tx") {
            FrameDir::Tx
        } else {
            return Err(K::BadDirection);
        };
        let id_tok = tok.next().ok_or(K::CutShort)?;
        if eq(id_tok, "ErrorFrame") {
            return self.error_frame(t, channel);
        }
        let (id, extended) = self.id(id_tok)?;
        let mut brs = tok.next().ok_or(K::CutShort)?;
        if !(brs == b"0" || brs == b"1") {
            // A symbolic message name.
            brs = tok.next().ok_or(K::CutShort)?;
        }
        let esi = tok.next().ok_or(K::CutShort)?;
        let flag = |b: &[u8]| match b {
            b"0" => Ok(0u8),
            b"1" => Ok(1u8),
            _ => Err(K::BadFrameType),
        };
        let (brs, esi) = (flag(brs)?, flag(esi)?);
        let dlc = self.num(tok.next().ok_or(K::CutShort)?).ok_or(K::BadLength)?;
        let len = tok.next().ok_or(K::CutShort)?;
        let len = crate::text_line::parse_dec_u32(len).ok_or(K::BadLength)?;
        if dlc > 15 || len > CANFD_MAX_LEN as u32 {
            return Err(K::BadLength);
        }
        let len = len as usize;
        if !is_valid_fd_len(len) {
            return Err(K::BadFdLength(len as u8));
        }
        let mut data = [0u8; CANFD_MAX_LEN];
        self.bytes(&mut tok, &mut data[..len])?;
        // duration, length, flags.
        let _duration = tok.next();
        let _bits = tok.next();
        let flags = tok.next().and_then(crate::text_line::parse_hex_u32);
        let frame = match flags {
            Some(f) if f & 0x1000 == 0 => {
                if f & 0x10 != 0 {
                    remote(id, extended, dlc)?
                } else if len <= CAN_MAX_LEN {
                    let f = if extended {
                        Frame::new_extended(id, &data[..len])
                    } else {
                        Frame::new(id, &data[..len])
                    }
                    .map_err(|_| K::IdTooLarge(id))?;
                    if dlc > 8 && len == 8 {
                        f.with_len8_dlc(dlc as u8).map_err(|_| K::BadLength)?
                    } else {
                        f
                    }
                } else {
                    return Err(K::BadLength);
                }
            }
            _ => {
                if dlc_to_len(dlc as u8) != Some(len as u8) && len_to_dlc(len) != dlc as u8 {
                    return Err(K::BadLength);
                }
                Frame::new_fd(id, extended, brs | (esi << 1), &data[..len]).map_err(|_| K::IdTooLarge(id))?
            }
        };
        Ok(Some(Parsed {
            t: add_time(self.start, t)?,
            channel,
            frame,
            dir: Some(dir),
        }))
    }

    fn header(&mut self, line: &[u8]) -> LineResult {
        let mut tok = Tokens::new(line);
        let Some(first) = tok.next() else {
            return Ok(None);
        };
        if eq(first, "date") {
            self.start = parse_date(tok.rest()).and_then(wall_to_utc_ns).ok_or(K::BadHeader)?;
        } else if eq(first, "base") {
            match tok.next() {
                Some(b) if eq(b, "hex") => self.hex = true,
                Some(b) if eq(b, "dec") => self.hex = false,
                _ => return Err(K::BadHeader),
            }
            if let Some(w) = tok.next() {
                if !eq(w, "timestamps") {
                    return Err(K::BadHeader);
                }
                match tok.next() {
                    Some(m) if eq(m, "absolute") => self.relative = false,
                    Some(m) if eq(m, "relative") => self.relative = true,
                    _ => return Err(K::BadHeader),
                }
            }
        } else if eq(first, "begin")
            && let Some(w) = tok.next()
            && eq(w, "triggerblock")
        {
            let rest = tok.rest();
            // "Begin Triggerblock" alone keeps the date of the header.
            if !rest.is_empty() {
                self.start = parse_date(rest).and_then(wall_to_utc_ns).ok_or(K::BadHeader)?;
            }
            self.last = 0;
        }
        Ok(None)
    }

    fn num(&self, s: &[u8]) -> Option<u32> {
        if self.hex {
            crate::text_line::parse_hex_u32(s)
        } else {
            crate::text_line::parse_dec_u32(s)
        }
    }

    fn looks_like_id(&self, s: &[u8]) -> bool {
        let s = s.strip_suffix(b"x").or_else(|| s.strip_suffix(b"X")).unwrap_or(s);
        self.num(s).is_some()
    }

    fn id(&self, s: &[u8]) -> Result<(u32, bool), TextErrorKind> {
        let (s, extended) = match s.last() {
            Some(b'x') | Some(b'X') => (&s[..s.len() - 1], true),
            _ => (s, false),
        };
        let id = self.num(s).ok_or(K::BadId)?;
        let max = if extended { EFF_MAX_ID } else { SFF_MAX_ID };
        if id > max {
            return Err(K::IdTooLarge(id));
        }
        Ok((id, extended))
    }

    #[inline]
    fn bytes(&self, tok: &mut Tokens<'_>, out: &mut [u8]) -> Result<(), TextErrorKind> {
        let want = out.len();
        for (i, o) in out.iter_mut().enumerate() {
            let b = tok.next().ok_or(K::MissingBytes {
                want: want as u8,
                got: i as u8,
            })?;
            *o = if self.hex && b.len() == 2 {
                let hi = (b[0] as char).to_digit(16);
                let lo = (b[1] as char).to_digit(16);
                match (hi, lo) {
                    (Some(h), Some(l)) => (h * 16 + l) as u8,
                    _ => return Err(K::BadByte),
                }
            } else {
                let v = self.num(b).ok_or(K::BadByte)?;
                u8::try_from(v).map_err(|_| K::BadByte)?
            };
        }
        Ok(())
    }
}

fn channel(s: &[u8]) -> Result<u16, TextErrorKind> {
    match crate::text_line::parse_dec_u32(s) {
        Some(c) if (1..=u16::MAX as u32).contains(&c) => Ok(c as u16),
        _ => Err(K::BadChannel),
    }
}

fn remote(id: u32, extended: bool, dlc: u32) -> Result<Frame, TextErrorKind> {
    if dlc > 15 {
        return Err(K::BadLength);
    }
    let f = Frame::new_remote(id, extended, (dlc as usize).min(CAN_MAX_LEN)).map_err(|_| K::IdTooLarge(id))?;
    if dlc > 8 {
        f.with_len8_dlc(dlc as u8).map_err(|_| K::BadLength)
    } else {
        Ok(f)
    }
}

/// The time zone of ASC dates, which carry none: what the header's
/// wall-clock time means. Vector's tools (and python-can) write the
/// recording machine's local time, so that is the default: [`Local`](AscTimeZone::Local)
/// is the zone of the machine reading the file (`TZ`, else the system's),
/// which is the recording machine's when the log was made there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AscTimeZone {
    /// The local time of this machine (`TZ` or the system zone), with its
    /// daylight saving time at that date.
    Local,
    /// UTC.
    Utc,
    /// A fixed offset east of UTC \[s\].
    Offset(i32),
}

impl AscTimeZone {
    /// `local`, `utc` (or `UTC`, `Z`), or an offset `+02:00`, `-0530`, `+2`.
    pub fn parse(s: &str) -> Option<AscTimeZone> {
        match s {
            "local" => return Some(AscTimeZone::Local),
            "utc" | "UTC" | "Z" => return Some(AscTimeZone::Utc),
            _ => {}
        }
        let (sign, rest) = match s.as_bytes().first()? {
            b'+' => (1, &s[1..]),
            b'-' => (-1, &s[1..]),
            _ => return None,
        };
        let digits: String = rest.chars().filter(|c| *c != ':').collect();
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) || digits.len() > 4 {
            return None;
        }
        let (h, m) = if digits.len() <= 2 {
            (digits.parse::<i32>().ok()?, 0)
        } else {
            let (h, m) = digits.split_at(digits.len() - 2);
            (h.parse::<i32>().ok()?, m.parse::<i32>().ok()?)
        };
        (h <= 14 && m < 60).then_some(AscTimeZone::Offset(sign * (h * 3600 + m * 60)))
    }
}

/// The zone set by [`set_time_zone`]: `i64::MIN` local, `i64::MIN + 1` UTC,
/// else the offset \[s\].
static TIME_ZONE: std::sync::atomic::AtomicI64 = std::sync::atomic::AtomicI64::new(i64::MIN);

/// Sets the zone every ASC reader and writer of the process uses for dates
/// (`srxcan --tz`); the default is [`AscTimeZone::Local`].
pub fn set_time_zone(zone: AscTimeZone) {
    let v = match zone {
        AscTimeZone::Local => i64::MIN,
        AscTimeZone::Utc => i64::MIN + 1,
        AscTimeZone::Offset(o) => o as i64,
    };
    TIME_ZONE.store(v, std::sync::atomic::Ordering::Relaxed);
}

/// The zone ASC dates are read and written in.
pub fn time_zone() -> AscTimeZone {
    match TIME_ZONE.load(std::sync::atomic::Ordering::Relaxed) {
        i64::MIN => AscTimeZone::Local,
        v if v == i64::MIN + 1 => AscTimeZone::Utc,
        v => AscTimeZone::Offset(v as i32),
    }
}

/// The UTC offset \[s\] of local time at `utc_secs`, from the C library
/// (which reads `TZ` and the zone database).
fn local_offset_at_utc(utc_secs: i64) -> i64 {
    let t: libc::time_t = utc_secs as libc::time_t;
    // SAFETY: `localtime_r` writes only the `tm` it is given.
    let mut tm: libc::tm = unsafe { std::mem::zeroed() };
    let ok = unsafe { !libc::localtime_r(&t, &mut tm).is_null() };
    if ok { tm.tm_gmtoff as i64 } else { 0 }
}

/// A wall-clock time read as if UTC (`parse_date`'s result) \[ns\] to the
/// instant it names in [`time_zone`]; `None` before 1970.
fn wall_to_utc_ns(wall_ns: u64) -> Option<u64> {
    let wall_s = (wall_ns / 1_000_000_000) as i64;
    let offset = match time_zone() {
        AscTimeZone::Utc => 0,
        AscTimeZone::Offset(o) => o as i64,
        // The offset at the instant itself: the offset at wall - offset(wall)
        // (right across a daylight saving change, as `mktime` resolves it).
        AscTimeZone::Local => local_offset_at_utc(wall_s - local_offset_at_utc(wall_s)),
    };
    let ns = wall_ns as i128 - offset as i128 * 1_000_000_000;
    u64::try_from(ns).ok()
}

/// An instant \[ms since the epoch\] to the wall-clock time of [`time_zone`]
/// (as ms since the epoch read as UTC, for `format_date`).
fn utc_to_wall_ms(utc_ms: u64) -> u64 {
    let offset = match time_zone() {
        AscTimeZone::Utc => 0,
        AscTimeZone::Offset(o) => o as i64,
        AscTimeZone::Local => local_offset_at_utc((utc_ms / 1000) as i64),
    };
    (utc_ms as i64 + offset * 1000).max(0) as u64
}

const MONTHS: [&str; 12] = [
    "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
];
const WEEKDAYS: [&str; 7] = ["Sun", "Mon", "Tue", "Wed", "Thu", "Fri", "Sat"];

fn month(s: &[u8]) -> Option<u32> {
    if let Some(i) = MONTHS.iter().position(|m| eq(s, m)) {
        return Some(i as u32 + 1);
    }
    // German month names that python-can also reads.
    match s {
        b"M\xC3\xA4r" => Some(3),
        b"Mai" => Some(5),
        b"Okt" => Some(10),
        b"Dez" => Some(12),
        _ => None,
    }
}

/// An ASC date (`Thu Dec 17 09:12:34.567 pm 2026`, also 24-hour and without
/// milliseconds; the weekday is optional) as nanoseconds since the epoch, read as UTC.
pub fn parse_date(s: &[u8]) -> Option<u64> {
    let mut tok = Tokens::new(s);
    let mut m = tok.next()?;
    if month(m).is_none() {
        m = tok.next()?; // the weekday
    }
    let mon = month(m)?;
    let day = crate::text_line::parse_dec_u32(tok.next()?)?;
    let time = tok.next()?;
    let mut next = tok.next()?;
    let ampm = if eq(next, "am") || eq(next, "pm") {
        let pm = eq(next, "pm");
        next = tok.next()?;
        Some(pm)
    } else {
        None
    };
    let year = crate::text_line::parse_dec_u32(next)?;
    if tok.next().is_some() || !(1..=31).contains(&day) || !(1970..=2500).contains(&year) {
        return None;
    }
    // HH:MM:SS[.mmm]
    let mut parts = time.split(|&b| b == b':');
    let h = crate::text_line::parse_dec_u32(parts.next()?)?;
    let mi = crate::text_line::parse_dec_u32(parts.next()?)?;
    let sec_text = parts.next()?;
    if parts.next().is_some() {
        return None;
    }
    let mut sec_buf = [0u8; 16];
    if sec_text.len() > sec_buf.len() {
        return None;
    }
    // A decimal comma (German locale) reads as a point.
    for (o, &b) in sec_buf.iter_mut().zip(sec_text) {
        *o = if b == b',' { b'.' } else { b };
    }
    let sec_ns = parse_decimal(&sec_buf[..sec_text.len()], 9)?;
    let h = match ampm {
        None if h < 24 => h,
        Some(pm) if (1..=12).contains(&h) => (h % 12) + if pm { 12 } else { 0 },
        _ => return None,
    };
    if mi > 59 || sec_ns >= 61_000_000_000 {
        return None;
    }
    // The year is 1970..=2500: the seconds are positive.
    let secs = crate::civil_time::unix_secs(year as i32, mon, day, h, mi, 0);
    (secs as u64).checked_mul(1_000_000_000)?.checked_add(sec_ns)
}

/// `Thu Dec 17 21:56:48.123 2026` for a time in milliseconds since the epoch (UTC).
fn format_date(ms: u64) -> String {
    let t = CivilTime::from_unix_secs(ms / 1000);
    format!(
        "{} {} {:02} {:02}:{:02}:{:02}.{:03} {}",
        WEEKDAYS[t.weekday as usize],
        MONTHS[(t.month - 1) as usize],
        t.day,
        t.hour,
        t.minute,
        t.second,
        ms % 1000,
        t.year
    )
}

/// Errors writing an ASC log.
#[derive(Debug, thiserror::Error)]
pub enum AscWriteError {
    /// Writing failed.
    #[error("writing the ASC log: {0}")]
    Write(#[from] io::Error),
    /// A frame earlier than the first one: ASC times count from the start.
    #[error(
        "frame at {t_ns} ns is before the first frame ({start_ns} ns): ASC times count from the start of the measurement; sort the log by time first"
    )]
    BeforeStart {
        /// The frame's time \[ns since the epoch\].
        t_ns: u64,
        /// The first frame's time \[ns since the epoch\].
        start_ns: u64,
    },
}

/// Writes a Vector ASC log as python-can's `ASCWriter` does (and CANoe
/// reads): the header with the date of the first frame (UTC, milliseconds),
/// `base hex  timestamps absolute`, one line per frame with 6 decimals of
/// seconds since that date (truncated to the microsecond, as candump logs
/// are), and `End TriggerBlock` from [`finish`](Self::finish).
///
/// Interface `…N` (any name ending in a number, `can0`, `vcan1`) is channel
/// `N+1`, as python-can numbers them; a name without a number is channel 1.
/// A record without a direction is written `Rx`. Error frames become
/// `ErrorFrame` lines (their class bits and data are not kept); CAN FD
/// frames `CANFD` lines with BRS, ESI and the EDL/BRS/ESI flags word.
pub struct AscWriter<W: Write> {
    out: BufWriter<W>,
    start: Option<u64>,
    frames: u64,
}

impl<W: Write> AscWriter<W> {
    /// A writer over `inner`; the header is written with the first frame.
    pub fn new(inner: W) -> Self {
        AscWriter {
            out: BufWriter::with_capacity(64 * 1024, inner),
            start: None,
            frames: 0,
        }
    }

    /// Frames written so far.
    pub fn frames_written(&self) -> u64 {
        self.frames
    }

    fn header(&mut self, start_ms: u64) -> io::Result<()> {
        let date = format_date(utc_to_wall_ms(start_ms));
        write!(
            self.out,
            "date {date}\nbase hex  timestamps absolute\ninternal events logged\n// version 9.0.0\nBegin Triggerblock {date}\n   0.000000 Start of measurement\n"
        )
    }

    /// Writes `frame`, seen at `t` on `iface` in direction `dir` (`None`: `Rx`).
    pub fn write(
        &mut self,
        t: Timestamp,
        iface: &str,
        frame: &Frame,
        dir: Option<FrameDir>,
    ) -> Result<(), AscWriteError> {
        let start = match self.start {
            Some(s) => s,
            None => {
                let s = t.as_nanos() / 1_000_000 * 1_000_000;
                self.header(s / 1_000_000)?;
                self.start = Some(s);
                s
            }
        };
        let rel = t.as_nanos().checked_sub(start).ok_or(AscWriteError::BeforeStart {
            t_ns: t.as_nanos(),
            start_ns: start,
        })?;
        let us = rel / 1000;
        let ch = channel_of(iface);
        let dir = match dir {
            Some(FrameDir::Tx) => "Tx",
            _ => "Rx",
        };
        let o = &mut self.out;
        write!(o, "{:>4}.{:06} ", us / 1_000_000, us % 1_000_000)?;
        let id = if frame.extended {
            format!("{:X}x", frame.id)
        } else {
            format!("{:X}", frame.id)
        };
        match frame.kind {
            FrameKind::Error => write!(o, "{ch}  ErrorFrame")?,
            FrameKind::Remote => {
                let dlc = frame.len8_dlc().map_or(frame.len(), |d| d as usize);
                write!(o, "{ch}  {id:<15} {dir:<4} r {dlc:x}")?
            }
            FrameKind::Data => {
                let dlc = frame.len8_dlc().map_or(frame.len(), |d| d as usize);
                write!(o, "{ch}  {id:<15} {dir:<4} d {dlc:x}")?;
                for b in frame.data() {
                    write!(o, " {b:02X}")?;
                }
            }
            FrameKind::Fd => {
                let brs = frame.fd_flags & 1;
                let esi = (frame.fd_flags >> 1) & 1;
                write!(
                    o,
                    "CANFD {ch:>3} {dir:<4} {id:>8}  {:>32} {brs} {esi} {:x} {:>2}",
                    "",
                    len_to_dlc(frame.len()),
                    frame.len()
                )?;
                for b in frame.data() {
                    write!(o, " {b:02X}")?;
                }
                let flags = 0x1000u32 | (brs as u32) << 13 | (esi as u32) << 14;
                write!(
                    o,
                    " {:>8} {:>4} {flags:>8X} {:>8} {:>8} {:>8} {:>8} {:>8}",
                    0, 0, 0, 0, 0, 0, 0
                )?;
            }
        }
        o.write_all(b"\n")?;
        self.frames += 1;
        Ok(())
    }

    /// Writes `End TriggerBlock` (and a header if no frame was written) and
    /// flushes; returns the inner writer.
    pub fn finish(mut self) -> Result<W, AscWriteError> {
        if self.start.is_none() {
            self.header(0)?;
        }
        self.out.write_all(b"End TriggerBlock\n")?;
        self.out.into_inner().map_err(|e| AscWriteError::Write(e.into_error()))
    }
}

/// The ASC channel of interface `iface`: its trailing number plus one, else 1.
pub fn channel_of(iface: &str) -> u32 {
    let digits = iface.bytes().rev().take_while(|b| b.is_ascii_digit()).count();
    iface[iface.len() - digits..]
        .parse::<u32>()
        .ok()
        .and_then(|n| n.checked_add(1))
        .unwrap_or(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::text::{TextFormat, TextReader};

    fn read(text: &str) -> Vec<(u64, String, Frame, Option<FrameDir>)> {
        // The expected times are UTC; no test here sets another zone.
        set_time_zone(AscTimeZone::Utc);
        let mut r = TextReader::new(text.as_bytes(), TextFormat::Asc);
        let mut v = Vec::new();
        while let Some(rec) = r.next_record() {
            let rec = rec.unwrap();
            v.push((rec.t.as_nanos(), rec.iface.to_owned(), rec.frame, rec.dir));
        }
        v
    }

    #[test]
    fn time_zones_parse_and_shift_the_date_by_their_offset() {
        assert_eq!(AscTimeZone::parse("+02:00"), Some(AscTimeZone::Offset(7200)));
        assert_eq!(AscTimeZone::parse("-0530"), Some(AscTimeZone::Offset(-19800)));
        assert_eq!(AscTimeZone::parse("+2"), Some(AscTimeZone::Offset(7200)));
        assert_eq!(AscTimeZone::parse("utc"), Some(AscTimeZone::Utc));
        assert_eq!(AscTimeZone::parse("local"), Some(AscTimeZone::Local));
        for bad in ["", "+", "+25", "+02:75", "mars", "2"] {
            assert_eq!(AscTimeZone::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn dates_read_as_utc_in_12_and_24_hour_forms() {
        let noon = 1_765_972_800_000_000_000u64; // 2025-12-17 12:00:00 UTC
        assert_eq!(parse_date(b"Wed Dec 17 12:00:00.000 pm 2025"), Some(noon));
        assert_eq!(parse_date(b"Wed Dec 17 12:00:00 2025"), Some(noon));
        assert_eq!(parse_date(b"Dec 17 12:00:00.250 2025"), Some(noon + 250_000_000));
        assert_eq!(
            parse_date(b"Wed Dec 17 12:00:00.000 am 2025"),
            Some(noon - 43_200_000_000_000)
        );
        assert_eq!(parse_date(b"Mi Dez 17 12:00:00,5 2025"), Some(noon + 500_000_000));
        assert_eq!(parse_date(b"Thu Jan 01 00:00:00 1970"), Some(0));
        for bad in [
            "Wed Foo 17 12:00:00 2025",
            "Wed Dec 17 25:00:00 2025",
            "Wed Dec 17 12:00 2025",
            "Dec 17",
        ] {
            assert_eq!(parse_date(bad.as_bytes()), None, "{bad}");
        }
        assert_eq!(format_date(noon / 1_000_000 + 123), "Wed Dec 17 12:00:00.123 2025");
    }

    #[test]
    fn reads_classic_extended_remote_error_and_fd_lines() {
        let log = "date Wed Dec 17 12:00:00.000 2025\nbase hex  timestamps absolute\ninternal events logged\n\
// version 9.0.0\nBegin Triggerblock Wed Dec 17 12:00:00.000 2025\n   0.000000 Start of measurement\n\
   0.001000 1  123             Rx   d 8 01 02 03 04 05 06 07 08\n\
   0.002000 2  1ABCDEFx        Tx   d 2 AA BB  Length = 0 BitCount = 0 ID = 28036591x\n\
   0.003000 1  321             Rx   r 3\n\
   0.004000 1  ErrorFrame\n\
   0.005000 CANFD   3 Rx      456                                   1 0 9 12 00 01 02 03 04 05 06 07 08 09 0A 0B        0    0     3000        0        0        0        0        0\n\
   0.006000 1  Statistic: D 0 R 0 XD 0 XR 0 E 0 O 0 B 0.00%\n\
   0.007000 1  7FF             TxRq d 0\n\
   0.008000 CANFD   1 Tx      10x   Msg  0 1 4  4 01 02 03 04 0 0 0 0 0 0 0 0\n\
   0.009000 1  100             Rx   d F 01 02 03 04 05 06 07 08\n\
End TriggerBlock\n";
        let noon = 1_765_972_800_000_000_000u64;
        let got = read(log);
        let want = vec![
            (
                noon + 1_000_000,
                "can0",
                Frame::new(0x123, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
                Some(FrameDir::Rx),
            ),
            (
                noon + 2_000_000,
                "can1",
                Frame::new_extended(0x1ABCDEF, &[0xAA, 0xBB]).unwrap(),
                Some(FrameDir::Tx),
            ),
            (
                noon + 3_000_000,
                "can0",
                Frame::new_remote(0x321, false, 3).unwrap(),
                Some(FrameDir::Rx),
            ),
            (noon + 4_000_000, "can0", Frame::new_error(0, &[]).unwrap(), None),
            (
                noon + 5_000_000,
                "can2",
                Frame::new_fd(0x456, false, 1, &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]).unwrap(),
                Some(FrameDir::Rx),
            ),
            (
                noon + 8_000_000,
                "can0",
                Frame::new_extended(0x10, &[1, 2, 3, 4]).unwrap(),
                Some(FrameDir::Tx),
            ),
            (
                noon + 9_000_000,
                "can0",
                Frame::new(0x100, &[1, 2, 3, 4, 5, 6, 7, 8])
                    .unwrap()
                    .with_len8_dlc(15)
                    .unwrap(),
                Some(FrameDir::Rx),
            ),
        ];
        let want: Vec<_> = want.into_iter().map(|(t, i, f, d)| (t, i.to_owned(), f, d)).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn base_dec_and_relative_timestamps() {
        let log =
            "base dec  timestamps relative\n   1.000000 1  291  Rx   d 2 255 16\n   0.500000 1  291x Rx   d 1 7\n";
        let got = read(log);
        assert_eq!(got[0].0, 1_000_000_000);
        assert_eq!(got[0].2, Frame::new(291, &[255, 16]).unwrap());
        assert_eq!(got[1].0, 1_500_000_000);
        assert_eq!(got[1].2, Frame::new_extended(291, &[7]).unwrap());
    }

    #[test]
    fn damaged_lines_name_what_is_wrong() {
        let cases: &[(&str, TextErrorKind)] = &[
            (
                "   0.001000 1  123  Rx   d 8 01 02 03",
                K::MissingBytes { want: 8, got: 3 },
            ),
            ("   0.001000 1  123", K::CutShort),
            ("   0.001000 1  800  Rx   d 1 01", K::IdTooLarge(0x800)),
            ("   0.001000 1  12G  Rx   d 1 01", K::BadId),
            ("   0.001000 1  123  Rx   d 1 0G", K::BadByte),
            ("   0.001000 1  123  Rx   q 1 01", K::BadFrameType),
            ("   0.001000 0  123  Rx   d 1 01", K::BadChannel),
            ("   0.00x000 1  123  Rx   d 1 01", K::BadTimestamp),
            ("   0.001000", K::CutShort),
            ("date Wed Dec 99 12:00:00 2025", K::BadHeader),
            ("   0.001 CANFD 1 Rx 123 1 0 9 11 00", K::BadFdLength(11)),
        ];
        for (line, want) in cases {
            let mut s = AscState::default();
            assert_eq!(
                s.parse_line(crate::text_line::trim(line.as_bytes())),
                Err(*want),
                "{line}"
            );
        }
    }

    #[test]
    fn writer_then_reader_gives_back_every_frame_kind() {
        let t0 = 1_765_972_800_123_456_000u64;
        let frames = [
            (Frame::new(0x123, &[1, 2, 3]).unwrap(), "can0", Some(FrameDir::Rx)),
            (
                Frame::new_extended(0x1FFF_FFFF, &[9; 8]).unwrap(),
                "vcan1",
                Some(FrameDir::Tx),
            ),
            (Frame::new_remote(0x7FF, false, 8).unwrap(), "can0", None),
            (
                Frame::new_fd(0x55, true, 3, &[7; 64]).unwrap(),
                "can0",
                Some(FrameDir::Rx),
            ),
            (Frame::new_fd(0x56, false, 0, &[]).unwrap(), "can0", Some(FrameDir::Rx)),
            (
                Frame::new(0x100, &[9; 8]).unwrap().with_len8_dlc(9).unwrap(),
                "can0",
                Some(FrameDir::Rx),
            ),
            (Frame::new_error(0, &[]).unwrap(), "can0", None),
        ];
        let mut w = AscWriter::new(Vec::new());
        for (i, (f, iface, dir)) in frames.iter().enumerate() {
            w.write(Timestamp(t0 + i as u64 * 1_000_500), iface, f, *dir).unwrap();
        }
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let got = read(&text);
        assert_eq!(got.len(), frames.len(), "{text}");
        for (i, ((f, iface, dir), (t, gi, gf, gd))) in frames.iter().zip(&got).enumerate() {
            assert_eq!(gf, f, "frame {i}: {text}");
            assert_eq!(*t, (t0 + i as u64 * 1_000_500) / 1000 * 1000, "frame {i}");
            let want_iface = if *iface == "vcan1" { "can1" } else { "can0" };
            assert_eq!(gi, want_iface);
            if f.kind != FrameKind::Error {
                assert_eq!(*gd, Some(dir.unwrap_or(FrameDir::Rx)));
            }
        }
    }
}
