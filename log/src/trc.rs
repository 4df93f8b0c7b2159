//! PEAK PCAN TRC logs (PCAN-View, python-can's `TRCWriter`), read through
//! [`TextReader`](crate::text::TextReader).
//!
//! Versions read (from the `;$FILEVERSION=` header; none means 1.0):
//!
//! | version | frame line | notes |
//! |---------|------------|-------|
//! | 1.0 | `1) 1841 0001 8 00 11 22 33 44 55 66 77` | time offset in whole ms, no direction; `FFFFFFFF` bus-info lines ignored |
//! | 1.1 | `1) 1841.0 Rx 0001 8 00 11 ...` | `Rx`/`Tx`; `Warng`/`Error` status lines ignored |
//! | 1.3 | `1) 1841.0 1 Rx 0001 - 8 00 11 ...` | bus number, reserved column |
//! | 2.0, 2.1 | `;$COLUMNS=N,O,T,B,I,d,R,L,D` then `1 1841.000 DT 1 0001 Rx - 8 00 11 ...` | columns as the header names them; CAN FD |
//!
//! - Times: the offset column is milliseconds (1.0: whole; 1.1, 1.3: 0.1 ms
//!   as PCAN-View writes; 2.x: 1 µs) since `;$STARTTIME=` (days since
//!   1899-12-30, UTC: an OLE automation date), read as wall time; a file
//!   without it (1.0) gives times since the start of the log.
//! - An id of more than 4 hex digits is extended (PEAK writes 4 or 8).
//! - Bus `N` is interface `can{N-1}`; versions without a bus column use `can0`.
//! - 2.x message types: `DT` data, `RR` remote (the `L` column its DLC),
//!   `FD` CAN FD, `FB` FD with BRS, `FE` FD with ESI, `BI` FD with both
//!   (PEAK's definitions); `ST` status, `EC` error counter, `ER` error and
//!   `EV` event records are ignored (no frame a CAN controller would send).
//!   Data length from the `l` column (bytes) or the `L` column (DLC).
//! - 1.x `RTR` in place of the data is a remote frame.
//! - Version 1.2 and unknown versions are refused with the list of those read.

use crate::mcap::FrameDir;
use crate::text_line::{
    LineResult, Parsed, TextErrorKind, Tokens, add_time, dlc_to_len, parse_dec_u32, parse_decimal, parse_hex_u32,
};
use srx_protocol::frame::{CAN_MAX_LEN, CANFD_MAX_LEN, EFF_MAX_ID, Frame, SFF_MAX_ID, is_valid_fd_len};

use TextErrorKind as K;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Version {
    V10,
    V11,
    V13,
    V2,
    Unsupported,
}

/// Column positions of a 2.x file.
#[derive(Clone, Copy, Debug, Default)]
struct Columns {
    o: Option<u8>,
    t: Option<u8>,
    b: Option<u8>,
    i: Option<u8>,
    d: Option<u8>,
    len_bytes: Option<u8>,
    len_dlc: Option<u8>,
    data: Option<u8>,
    count: u8,
}

#[derive(Debug)]
pub(crate) struct TrcState {
    version: Version,
    start: u64,
    cols: Columns,
    in_header: bool,
}

impl Default for TrcState {
    fn default() -> Self {
        TrcState {
            version: Version::V10,
            start: 0,
            cols: Columns::default(),
            in_header: true,
        }
    }
}

/// Fractional digits of `;$STARTTIME=` read; the rest only checked to be digits.
const FRAC_DIGITS: usize = 20;

/// Unix epoch minus the OLE automation epoch (1899-12-30) \[days\].
const OLE_TO_UNIX_DAYS: u64 = 25_569;

/// `;$STARTTIME=` (days since 1899-12-30) as nanoseconds since the Unix
/// epoch, rounded to the nearest nanosecond: `(days - 25569) * 86400 s`.
fn parse_start_time(s: &[u8]) -> Option<u64> {
    let (int, frac) = match s.iter().position(|&b| b == b'.') {
        Some(p) => (&s[..p], &s[p + 1..]),
        None => (s, &b""[..]),
    };
    let days = parse_dec_u32(int)? as u64;
    let days = days.checked_sub(OLE_TO_UNIX_DAYS)?;
    let mut num: u128 = 0;
    let mut den: u128 = 1;
    // 20 digits resolve a day far below a nanosecond, and keep
    // `num * DAY_NS` (< 1e20 * 8.64e13) inside u128.
    for &b in frac.iter().take(FRAC_DIGITS) {
        if !b.is_ascii_digit() {
            return None;
        }
        num = num * 10 + (b - b'0') as u128;
        den *= 10;
    }
    if frac.len() > FRAC_DIGITS && !frac[FRAC_DIGITS..].iter().all(u8::is_ascii_digit) {
        return None;
    }
    const DAY_NS: u128 = 86_400_000_000_000;
    let frac_ns = (num * DAY_NS + den / 2) / den;
    u64::try_from(days as u128 * DAY_NS + frac_ns).ok()
}

fn parse_columns(s: &[u8]) -> Option<Columns> {
    let mut c = Columns::default();
    for (i, name) in s.split(|&b| b == b',').enumerate() {
        // N, O, T, B, I, d, R, L, l, D: a longer list is not a TRC header.
        if i >= 16 {
            return None;
        }
        let i = i as u8;
        let slot = match name {
            b"O" => &mut c.o,
            b"T" => &mut c.t,
            b"B" => &mut c.b,
            b"I" => &mut c.i,
            b"d" => &mut c.d,
            b"l" => &mut c.len_bytes,
            b"L" => &mut c.len_dlc,
            b"D" => &mut c.data,
            b"N" | b"R" => {
                c.count = i + 1;
                continue;
            }
            _ => return None,
        };
        *slot = Some(i);
        c.count = i + 1;
    }
    // The data must be the last column: it is the rest of the line.
    let ok = c.o.is_some()
        && c.t.is_some()
        && c.i.is_some()
        && (c.len_bytes.is_some() || c.len_dlc.is_some())
        && c.data == Some(c.count - 1);
    ok.then_some(c)
}

fn id(s: &[u8]) -> Result<(u32, bool), TextErrorKind> {
    let id = parse_hex_u32(s).ok_or(K::BadId)?;
    let extended = s.len() > 4;
    let max = if extended { EFF_MAX_ID } else { SFF_MAX_ID };
    if id > max {
        return Err(K::IdTooLarge(id));
    }
    Ok((id, extended))
}

fn dir(s: &[u8]) -> Result<FrameDir, TextErrorKind> {
    match s {
        b"Rx" => Ok(FrameDir::Rx),
        b"Tx" => Ok(FrameDir::Tx),
        _ => Err(K::BadDirection),
    }
}

#[inline]
fn bytes(tok: &mut Tokens<'_>, out: &mut [u8]) -> Result<(), TextErrorKind> {
    let want = out.len() as u8;
    for (i, o) in out.iter_mut().enumerate() {
        let b = tok.next().ok_or(K::MissingBytes { want, got: i as u8 })?;
        if b.len() != 2 {
            return Err(K::BadByte);
        }
        *o = parse_hex_u32(b).ok_or(K::BadByte)? as u8;
    }
    if tok.next().is_some() {
        return Err(K::TrailingText);
    }
    Ok(())
}

impl TrcState {
    pub(crate) fn parse_line(&mut self, line: &[u8]) -> LineResult {
        if line.is_empty() {
            return Ok(None);
        }
        if line[0] == b';' {
            if self.in_header {
                self.header(line)?;
            }
            return Ok(None);
        }
        if self.in_header {
            self.in_header = false;
            if self.version == Version::Unsupported {
                return Err(K::UnsupportedVersion);
            }
            if self.version == Version::V2 && self.cols.count == 0 {
                return Err(K::BadHeader);
            }
        }
        match self.version {
            Version::V10 | Version::V11 | Version::V13 => self.v1(line),
            Version::V2 => self.v2(line),
            Version::Unsupported => Err(K::UnsupportedVersion),
        }
    }

    fn header(&mut self, line: &[u8]) -> Result<(), TextErrorKind> {
        let value = |key: &[u8]| line.strip_prefix(key).map(crate::text_line::trim);
        if let Some(v) = value(b";$FILEVERSION=") {
            self.version = match v {
                b"1.0" => Version::V10,
                b"1.1" => Version::V11,
                b"1.3" => Version::V13,
                b"2.0" | b"2.1" => Version::V2,
                _ => Version::Unsupported,
            };
        } else if let Some(v) = value(b";$STARTTIME=") {
            self.start = parse_start_time(v).ok_or(K::BadHeader)?;
        } else if let Some(v) = value(b";$COLUMNS=") {
            self.cols = parse_columns(v).ok_or(K::BadHeader)?;
        }
        Ok(())
    }

    fn v1(&self, line: &[u8]) -> LineResult {
        let mut tok = Tokens::new(line);
        let n = tok.next().ok_or(K::CutShort)?;
        if n.last() != Some(&b')') {
            return Err(K::BadFrameType);
        }
        let t = parse_decimal(tok.next().ok_or(K::CutShort)?, 6).ok_or(K::BadTimestamp)?;
        let mut channel = 1u16;
        let mut direction = None;
        if self.version == Version::V13 {
            channel = match parse_dec_u32(tok.next().ok_or(K::CutShort)?) {
                Some(c) if (1..=u16::MAX as u32).contains(&c) => c as u16,
                _ => return Err(K::BadChannel),
            };
        }
        if self.version != Version::V10 {
            match tok.next().ok_or(K::CutShort)? {
                b"Warng" | b"Error" => return Ok(None),
                d => direction = Some(dir(d)?),
            }
        }
        let id_tok = tok.next().ok_or(K::CutShort)?;
        if self.version == Version::V10 && id_tok == b"FFFFFFFF" {
            return Ok(None);
        }
        let (id, extended) = id(id_tok)?;
        if self.version == Version::V13 {
            tok.next().ok_or(K::CutShort)?; // reserved
        }
        let dlc = parse_dec_u32(tok.next().ok_or(K::CutShort)?).ok_or(K::BadLength)?;
        if dlc > CAN_MAX_LEN as u32 {
            return Err(K::BadLength);
        }
        let mut rest = Tokens::new(tok.rest());
        let frame = if tok.rest() == b"RTR" {
            Frame::new_remote(id, extended, dlc as usize).map_err(|_| K::IdTooLarge(id))?
        } else {
            let mut data = [0u8; CAN_MAX_LEN];
            bytes(&mut rest, &mut data[..dlc as usize])?;
            if extended {
                Frame::new_extended(id, &data[..dlc as usize])
            } else {
                Frame::new(id, &data[..dlc as usize])
            }
            .map_err(|_| K::IdTooLarge(id))?
        };
        Ok(Some(Parsed {
            t: add_time(self.start, t)?,
            channel,
            frame,
            dir: direction,
        }))
    }

    fn v2(&self, line: &[u8]) -> LineResult {
        let c = self.cols;
        if c.count == 0 {
            return Err(K::BadHeader);
        }
        let mut cols: [&[u8]; 16] = [&[]; 16];
        let mut tok = Tokens::new(line);
        let data_col = c.count as usize - 1;
        let mut got = 0;
        for slot in cols.iter_mut().take(data_col.min(16)) {
            match tok.next() {
                Some(t) => {
                    *slot = t;
                    got += 1;
                }
                None => break,
            }
        }
        let col = |ix: Option<u8>| ix.map(|i| cols[i as usize]);
        let typ = col(c.t).unwrap_or(&[]);
        let (fd, flags) = match typ {
            b"DT" | b"RR" => (false, 0),
            b"FD" => (true, 0),
            b"FB" => (true, 1),
            b"FE" => (true, 2),
            b"BI" => (true, 3),
            b"ST" | b"EC" | b"ER" | b"EV" => return Ok(None),
            _ if got < 3 => return Err(K::CutShort),
            _ => return Err(K::BadFrameType),
        };
        if got < data_col {
            return Err(K::CutShort);
        }
        let t = parse_decimal(col(c.o).unwrap_or(&[]), 6).ok_or(K::BadTimestamp)?;
        let channel = match col(c.b) {
            None => 1,
            Some(b) => match parse_dec_u32(b) {
                Some(c) if (1..=u16::MAX as u32).contains(&c) => c as u16,
                _ => return Err(K::BadChannel),
            },
        };
        let direction = match col(c.d) {
            None => None,
            Some(d) => Some(dir(d)?),
        };
        let (id, extended) = id(col(c.i).unwrap_or(&[]))?;
        let (len, dlc) = if let Some(l) = col(c.len_bytes) {
            let l = parse_dec_u32(l).ok_or(K::BadLength)?;
            if l > CANFD_MAX_LEN as u32 {
                return Err(K::BadLength);
            }
            (l as usize, None)
        } else {
            let d = parse_dec_u32(col(c.len_dlc).unwrap_or(&[])).ok_or(K::BadLength)?;
            let d = u8::try_from(d).map_err(|_| K::BadLength)?;
            let len = if fd {
                dlc_to_len(d).ok_or(K::BadLength)?
            } else {
                d.min(CAN_MAX_LEN as u8)
            };
            (len as usize, Some(d))
        };
        let mut data = [0u8; CANFD_MAX_LEN];
        let frame = if typ == b"RR" {
            let d = dlc.unwrap_or(len as u8);
            if d > 15 {
                return Err(K::BadLength);
            }
            let f = Frame::new_remote(id, extended, (d as usize).min(CAN_MAX_LEN)).map_err(|_| K::IdTooLarge(id))?;
            if d > 8 {
                f.with_len8_dlc(d).map_err(|_| K::BadLength)?
            } else {
                f
            }
        } else if fd {
            if !is_valid_fd_len(len) {
                return Err(K::BadFdLength(len as u8));
            }
            bytes(&mut tok, &mut data[..len])?;
            Frame::new_fd(id, extended, flags, &data[..len]).map_err(|_| K::IdTooLarge(id))?
        } else {
            if len > CAN_MAX_LEN {
                return Err(K::BadLength);
            }
            bytes(&mut tok, &mut data[..len])?;
            let f = if extended {
                Frame::new_extended(id, &data[..len])
            } else {
                Frame::new(id, &data[..len])
            }
            .map_err(|_| K::IdTooLarge(id))?;
            match dlc {
                Some(d) if d > 8 => f.with_len8_dlc(d).map_err(|_| K::BadLength)?,
                _ => f,
            }
        };
        Ok(Some(Parsed {
            t: add_time(self.start, t)?,
            channel,
            frame,
            dir: direction,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::text::{TextError, TextFormat, TextReader};

    type Rec = (u64, String, Frame, Option<FrameDir>);

    fn read(text: &str) -> Result<Vec<Rec>, TextError> {
        let mut r = TextReader::new(text.as_bytes(), TextFormat::Trc);
        let mut v = Vec::new();
        while let Some(rec) = r.next_record() {
            let rec = rec?;
            v.push((rec.t.as_nanos(), rec.iface.to_owned(), rec.frame, rec.dir));
        }
        Ok(v)
    }

    #[test]
    fn start_time_is_an_ole_date_in_utc() {
        // 2025-12-17 12:00:00 UTC is OLE day 46008.5.
        assert_eq!(parse_start_time(b"46008.5"), Some(1_765_972_800_000_000_000));
        assert_eq!(parse_start_time(b"25569"), Some(0));
        assert_eq!(parse_start_time(b"25568.9"), None);
        assert_eq!(parse_start_time(b"4600x.5"), None);
    }

    #[test]
    fn start_time_with_a_long_fraction_does_not_overflow() {
        // Found by the `trc` fuzz target: 30 fractional digits overflowed
        // `num * DAY_NS` in u128.
        let long = format!("46008.5{}142889", "0".repeat(60));
        assert_eq!(parse_start_time(long.as_bytes()), Some(1_765_972_800_000_000_000));
        let nines = format!("25569.{}", "9".repeat(40));
        assert_eq!(parse_start_time(nines.as_bytes()), Some(86_400_000_000_000));
        assert_eq!(parse_start_time(format!("25569.{}x", "1".repeat(40)).as_bytes()), None);
        let log = format!(";$FILEVERSION=2.1\n;$STARTTIME={long}\n;$COLUMNS=N,O,T,B,I,d,R,L,D\n");
        assert!(read(&log).is_ok());
    }

    #[test]
    fn reads_version_2_1_as_python_can_writes_it() {
        let log = ";$FILEVERSION=2.1\r\n;$STARTTIME=46008.5\r\n;$COLUMNS=N,O,T,B,I,d,R,L,D\r\n;\r\n\
;---+-- ------+------ +- +- --+----- +- +- +--- +- -- -- -- -- -- -- --\r\n\
      1         1.234 DT  1     0123 Rx -  3    01 02 03\r\n\
      2         2.000 DT  2  1ABCDEF Tx -  0    \r\n\
      3         3.000 RR  1     0321 Rx -  4    \r\n\
      4         4.000 FB  1     0456 Rx -  9    00 01 02 03 04 05 06 07 08 09 0A 0B\r\n\
      5         5.000 ST  1        - Rx -  4    00 00 00 00\r\n";
        let t0 = 1_765_972_800_000_000_000u64;
        let got = read(log).unwrap();
        assert_eq!(
            got,
            vec![
                (
                    t0 + 1_234_000,
                    "can0".into(),
                    Frame::new(0x123, &[1, 2, 3]).unwrap(),
                    Some(FrameDir::Rx)
                ),
                (
                    t0 + 2_000_000,
                    "can1".into(),
                    Frame::new_extended(0x1ABCDEF, &[]).unwrap(),
                    Some(FrameDir::Tx)
                ),
                (
                    t0 + 3_000_000,
                    "can0".into(),
                    Frame::new_remote(0x321, false, 4).unwrap(),
                    Some(FrameDir::Rx)
                ),
                (
                    t0 + 4_000_000,
                    "can0".into(),
                    Frame::new_fd(0x456, false, 1, &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]).unwrap(),
                    Some(FrameDir::Rx)
                ),
            ]
        );
    }

    #[test]
    fn reads_versions_1_0_1_1_1_3_and_2_0() {
        let v10 = ";##########\n;   Start time: x\n   1)      1841 0001 8 00 11 22 33 44 55 66 77\n   2)      1842 FFFFFFFF 4 00 00 00 00\n   3)      1843 12345678 1 AA\n";
        let got = read(v10).unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].0, 1_841_000_000);
        assert_eq!(
            got[0].2,
            Frame::new(1, &[0, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77]).unwrap()
        );
        assert_eq!(got[1].2, Frame::new_extended(0x1234_5678, &[0xAA]).unwrap());
        assert_eq!(got[1].3, None);

        let v11 = ";$FILEVERSION=1.1\n;$STARTTIME=25569.5\n     1)      1841.3  Rx         0001  2  00 11\n     2)      1900.0  Warng      FFFFFFFF  4  00 00 00 08\n     3)      1901.0  Tx     00000002  3  RTR\n";
        let got = read(v11).unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].0, 43_200_000_000_000 + 1_841_300_000);
        assert_eq!(got[0].3, Some(FrameDir::Rx));
        assert_eq!(got[1].2, Frame::new_remote(2, true, 3).unwrap());

        let v13 = ";$FILEVERSION=1.3\n;$STARTTIME=25569\n     1)      1841.0 2  Rx        0001 -  1    7F\n";
        let got = read(v13).unwrap();
        assert_eq!((got[0].1.as_str(), got[0].2), ("can1", Frame::new(1, &[0x7F]).unwrap()));

        let v20 = ";$FILEVERSION=2.0\n;$STARTTIME=25569\n;$COLUMNS=N,O,T,I,d,l,D\n      1      1059.900 DT     0300 Rx 7 00 00 00 00 04 00 00\n      2      1060.000 FE     0300 Tx 12 00 00 00 00 04 00 00 01 02 03 04 05\n";
        let got = read(v20).unwrap();
        assert_eq!(got[0].2, Frame::new(0x300, &[0, 0, 0, 0, 4, 0, 0]).unwrap());
        assert_eq!(got[1].2.fd_flags, 2);
        assert_eq!(got[1].2.data().len(), 12);
    }

    #[test]
    fn damaged_trc_lines_name_what_is_wrong() {
        let head = ";$FILEVERSION=2.1\n;$STARTTIME=46008.5\n;$COLUMNS=N,O,T,B,I,d,R,L,D\n";
        let cases: &[(&str, TextErrorKind)] = &[
            (
                "      1         1.234 DT  1     0123 Rx -  3    01 02",
                K::MissingBytes { want: 3, got: 2 },
            ),
            ("      1         1.234 DT  1     0123", K::CutShort),
            ("      1         1.2x4 DT  1     0123 Rx -  1    01", K::BadTimestamp),
            (
                "      1         1.234 DT  1     0923 Rx -  1    01",
                K::IdTooLarge(0x923),
            ),
            ("      1         1.234 XX  1     0123 Rx -  1    01", K::BadFrameType),
            ("      1         1.234 DT  1     0123 Rx -  1    01 02", K::TrailingText),
            ("      1         1.234 DT  1     0123 Up -  1    01", K::BadDirection),
        ];
        for (line, want) in cases {
            let e = read(&format!("{head}{line}\n")).unwrap_err();
            assert!(
                matches!(e, TextError::Line { line: 4, kind, .. } if kind == *want),
                "{line}: {e}"
            );
        }
        let e = read(";$FILEVERSION=1.2\n;$STARTTIME=25569\n 1) 1.0 1 Rx 0001 1 00\n").unwrap_err();
        assert!(e.to_string().contains("supported: 1.0, 1.1, 1.3, 2.0, 2.1"), "{e}");
    }
}
