//! Converting a bus log to an MCAP file that Foxglove opens and plots: every
//! frame on [`CAN_RAW_TOPIC`](crate::log::mcap::CAN_RAW_TOPIC), and every
//! frame the DBC knows decoded on `/can/decoded/<Message>`, in the layout of
//! [`crate::log::decoded`] (the controller's recorder writes the same).
//!
//! [`Converter`] streams: it holds one reused output buffer and adds a
//! channel the first time a message appears. The module also has the JSON
//! number and string writers the decoded layout and `srxcan decode` use.

use crate::dbc::{Database, FrameDecodeError, Lookup};
use crate::frame::{Frame, POW10, Timestamp};
use crate::log::decoded::DecodedChannels;
use crate::log::mcap::{McapError, McapStats, McapWriter};
use std::io::Seek;
use std::io::Write as _;

/// What a conversion wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ConvertStats {
    /// Frames written to `/can/raw`.
    pub frames: u64,
    /// Frames also written decoded.
    pub decoded: u64,
    /// Frames of ids the DBC does not define.
    pub unknown: u64,
    /// Frames of known ids with the wrong length (raw only).
    pub wrong_length: u64,
    /// Remote and error frames (raw only).
    pub not_data: u64,
}

/// Writes frames raw and decoded to an MCAP writer.
pub struct Converter<'db, W: std::io::Write + Seek> {
    db: &'db Database,
    writer: McapWriter<W>,
    decoded: DecodedChannels,
    stats: ConvertStats,
}

impl<'db, W: std::io::Write + Seek> Converter<'db, W> {
    /// A converter decoding with `db` into `writer`.
    pub fn new(db: &'db Database, writer: McapWriter<W>) -> Self {
        Converter {
            db,
            writer,
            decoded: DecodedChannels::new(db),
            stats: ConvertStats::default(),
        }
    }

    /// Writes one frame.
    pub fn add(&mut self, t: Timestamp, iface: &str, frame: &Frame) -> Result<(), McapError> {
        self.add_with_dir(t, iface, frame, None)
    }

    /// Writes one frame with its direction on `/can/raw` (`None`: not known).
    pub fn add_with_dir(
        &mut self,
        t: Timestamp,
        iface: &str,
        frame: &Frame,
        dir: Option<crate::log::mcap::FrameDir>,
    ) -> Result<(), McapError> {
        self.writer.write_frame(t, frame, dir)?;
        self.stats.frames += 1;
        match self.db.decode(frame) {
            Ok(Lookup::Known(d)) => {
                self.decoded.write(&mut self.writer, t, iface, &d)?;
                self.stats.decoded += 1;
            }
            Ok(Lookup::Unknown) => self.stats.unknown += 1,
            Err(FrameDecodeError::WrongLength { .. }) => self.stats.wrong_length += 1,
            Err(FrameDecodeError::NotData { .. }) => self.stats.not_data += 1,
        }
        Ok(())
    }

    /// Counts so far.
    pub fn stats(&self) -> ConvertStats {
        self.stats
    }

    /// Finishes the MCAP file.
    pub fn finish(self) -> Result<(McapStats, ConvertStats), McapError> {
        let s = self.stats;
        Ok((self.writer.finish()?, s))
    }
}

const POW10F: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// Appends the decimal digits of `v`.
#[inline]
pub fn push_u64(b: &mut Vec<u8>, mut v: u64) {
    if v < 10 {
        b.push(b'0' + v as u8);
        return;
    }
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    loop {
        i -= 1;
        tmp[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    b.extend_from_slice(&tmp[i..]);
}

/// Appends `v / 10^d` (d <= 9) as the shortest exact decimal.
#[inline]
pub fn push_fixed(b: &mut Vec<u8>, v: i64, d: u8) {
    if v < 0 {
        b.push(b'-');
    }
    let a = v.unsigned_abs();
    let p = POW10[d as usize];
    push_u64(b, a / p);
    push_fraction(b, a % p, d as usize);
}

/// Appends `.` and the `digits`-digit decimal fraction `frac` (`frac <
/// 10^digits`, `digits <= 9`) without its trailing zeros; nothing for 0.
#[inline]
fn push_fraction(b: &mut Vec<u8>, mut frac: u64, mut digits: usize) {
    if frac == 0 {
        return;
    }
    while frac % 10 == 0 {
        frac /= 10;
        digits -= 1;
    }
    b.push(b'.');
    let mut tmp = [b'0'; 9];
    let mut i = digits;
    while i > 0 {
        i -= 1;
        tmp[i] = b'0' + (frac % 10) as u8;
        frac /= 10;
    }
    b.extend_from_slice(&tmp[..digits]);
}

/// A JSON number: the exact short decimal when the signal's scaling has
/// `decimals` digits, else the shortest round-trip form; `null` for NaN and
/// infinities.
#[inline]
pub fn push_number(b: &mut Vec<u8>, v: f64, decimals: Option<u8>) {
    if !v.is_finite() {
        b.extend_from_slice(b"null");
        return;
    }
    if let Some(d) = decimals {
        let d = (d as usize).min(9);
        let scaled = (v * POW10F[d]).round();
        if scaled.abs() < 9.0e15 {
            push_fixed(b, scaled as i64, d as u8);
            return;
        }
    }
    let _ = write!(b, "{v}");
}

/// `seconds.nanoseconds` with trailing zeros dropped (`12.001`).
#[inline]
pub fn push_secs(b: &mut Vec<u8>, t: Timestamp) {
    let ns = t.as_nanos();
    push_u64(b, ns / 1_000_000_000);
    push_fraction(b, ns % 1_000_000_000, 9);
}

/// A JSON string literal.
pub fn push_json_str(b: &mut Vec<u8>, s: &str) {
    b.push(b'"');
    if s.bytes().all(|c| c >= 0x20 && c != b'"' && c != b'\\') {
        b.extend_from_slice(s.as_bytes());
        b.push(b'"');
        return;
    }
    for c in s.chars() {
        match c {
            '"' => b.extend_from_slice(b"\\\""),
            '\\' => b.extend_from_slice(b"\\\\"),
            '\n' => b.extend_from_slice(b"\\n"),
            '\r' => b.extend_from_slice(b"\\r"),
            '\t' => b.extend_from_slice(b"\\t"),
            c if (c as u32) < 0x20 => {
                let _ = write!(b, "\\u{:04x}", c as u32);
            }
            c => {
                let mut tmp = [0u8; 4];
                b.extend_from_slice(c.encode_utf8(&mut tmp).as_bytes());
            }
        }
    }
    b.push(b'"');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_and_fixed_point_numbers_drop_trailing_zeros_only() {
        let secs = |ns| {
            let mut b = Vec::new();
            push_secs(&mut b, Timestamp(ns));
            String::from_utf8(b).unwrap()
        };
        assert_eq!(secs(12_001_000_000), "12.001");
        assert_eq!(secs(12_000_000_000), "12");
        assert_eq!(secs(1_700_000_000_000_000_001), "1700000000.000000001");
        assert_eq!(secs(999_999_999), "0.999999999");
        let fixed = |v, d| {
            let mut b = Vec::new();
            push_fixed(&mut b, v, d);
            String::from_utf8(b).unwrap()
        };
        assert_eq!(fixed(-5, 4), "-0.0005");
        assert_eq!(fixed(262_143, 3), "262.143");
        assert_eq!(fixed(1_000_000_000, 9), "1");
        assert_eq!(fixed(-1_234_567_890, 9), "-1.23456789");
        assert_eq!(fixed(7, 0), "7");
    }
}
