//! python-can's CSV logs (`can.CSVWriter`), read through
//! [`TextReader`](crate::text::TextReader).
//!
//! ```text
//! timestamp,arbitration_id,extended,remote,error,dlc,data
//! 1700000000.001234,0x123,0,0,0,3,AQID
//! ```
//!
//! - `timestamp`: seconds since the epoch as python-can's `repr(float)`
//!   writes them (digits past the nanosecond are dropped).
//! - `arbitration_id`: hex, with or without `0x`; `extended`, `remote`,
//!   `error`: `0` or `1`; `dlc`: decimal; `data`: base64.
//! - A data frame's `dlc` must be its number of data bytes; a remote frame's
//!   is the requested length. More than 8 data bytes make a CAN FD frame
//!   (the format has no FD, BRS or ESI flag; python-can writes FD frames
//!   this way). An error frame keeps the id as its class bits and its data.
//! - The format has no channel or direction: every frame is on `can0`.
//! - The header line is required (it is how the format is detected) and
//!   may appear only first.

use crate::text_line::{LineResult, Parsed, TextErrorKind, parse_dec_u32, parse_decimal, parse_hex_u32};
use srx_protocol::frame::{CAN_MAX_LEN, CANFD_MAX_LEN, EFF_MAX_ID, Frame, SFF_MAX_ID, Timestamp, is_valid_fd_len};

use TextErrorKind as K;

/// The header line python-can writes.
pub const CSV_HEADER: &[u8] = b"timestamp,arbitration_id,extended,remote,error,dlc,data";

#[derive(Debug, Default)]
pub(crate) struct CsvState {
    header_seen: bool,
}

/// Base64 digit values (standard alphabet); 0xFF for anything else.
static B64: [u8; 256] = {
    let mut t = [0xFFu8; 256];
    let alphabet = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut i = 0;
    while i < 64 {
        t[alphabet[i] as usize] = i as u8;
        i += 1;
    }
    t
};

/// Standard base64 (RFC 4648, section 4, padded) into `out`; the byte count.
fn base64(s: &[u8], out: &mut [u8; CANFD_MAX_LEN]) -> Option<usize> {
    if s.len() % 4 != 0 {
        return None;
    }
    let mut n = 0;
    for (q, quad) in s.chunks_exact(4).enumerate() {
        let last = q + 1 == s.len() / 4;
        let pad = quad.iter().rev().take_while(|&&b| b == b'=').count();
        if pad > 2 || (pad > 0 && !last) {
            return None;
        }
        let mut v = 0u32;
        for &b in &quad[..4 - pad] {
            let d = B64[b as usize];
            if d == 0xFF {
                return None;
            }
            v = (v << 6) | d as u32;
        }
        v <<= 6 * pad as u32;
        let bytes = [(v >> 16) as u8, (v >> 8) as u8, v as u8];
        for &b in &bytes[..3 - pad] {
            if n == CANFD_MAX_LEN {
                return None;
            }
            out[n] = b;
            n += 1;
        }
    }
    Some(n)
}

fn flag(s: &[u8]) -> Result<bool, TextErrorKind> {
    match s {
        b"0" => Ok(false),
        b"1" => Ok(true),
        _ => Err(K::BadFlag),
    }
}

impl CsvState {
    pub(crate) fn parse_line(&mut self, line: &[u8]) -> LineResult {
        if line.is_empty() {
            return Ok(None);
        }
        if !self.header_seen {
            self.header_seen = true;
            if line == CSV_HEADER {
                return Ok(None);
            }
            return Err(K::BadHeader);
        }
        let mut f: [&[u8]; 7] = [&[]; 7];
        let mut it = line.split(|&b| b == b',');
        for slot in &mut f {
            *slot = it.next().ok_or(K::CsvFields)?;
        }
        if it.next().is_some() {
            return Err(K::CsvFields);
        }
        let t = parse_decimal(f[0], 9).ok_or(K::BadTimestamp)?;
        let hex = f[1]
            .strip_prefix(b"0x")
            .or_else(|| f[1].strip_prefix(b"0X"))
            .unwrap_or(f[1]);
        let id = parse_hex_u32(hex).ok_or(K::BadId)?;
        let (extended, remote, error) = (flag(f[2])?, flag(f[3])?, flag(f[4])?);
        let dlc = parse_dec_u32(f[5]).ok_or(K::BadLength)?;
        let mut data = [0u8; CANFD_MAX_LEN];
        let n = base64(f[6], &mut data).ok_or(K::BadBase64)?;
        let data = &data[..n];
        let frame = if error {
            Frame::new_error(id, data).map_err(|_| K::BadLength)?
        } else {
            let max = if extended { EFF_MAX_ID } else { SFF_MAX_ID };
            if id > max {
                return Err(K::IdTooLarge(id));
            }
            if remote {
                if dlc > CAN_MAX_LEN as u32 || n != 0 {
                    return Err(K::BadLength);
                }
                Frame::new_remote(id, extended, dlc as usize).map_err(|_| K::BadLength)?
            } else {
                if dlc as usize != n {
                    return Err(K::DlcMismatch);
                }
                if n > CAN_MAX_LEN {
                    if !is_valid_fd_len(n) {
                        return Err(K::BadFdLength(n as u8));
                    }
                    Frame::new_fd(id, extended, 0, data)
                } else if extended {
                    Frame::new_extended(id, data)
                } else {
                    Frame::new(id, data)
                }
                .map_err(|_| K::BadLength)?
            }
        };
        Ok(Some(Parsed {
            t: Timestamp(t),
            channel: 1,
            frame,
            dir: None,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_protocol::frame::FrameKind;

    fn one(line: &str) -> LineResult {
        let mut s = CsvState::default();
        assert_eq!(s.parse_line(CSV_HEADER), Ok(None));
        s.parse_line(line.as_bytes())
    }

    #[test]
    fn base64_decodes_rfc4648_examples() {
        let mut out = [0u8; CANFD_MAX_LEN];
        for (enc, dec) in [
            ("", ""),
            ("Zg==", "f"),
            ("Zm8=", "fo"),
            ("Zm9v", "foo"),
            ("Zm9vYmFy", "foobar"),
        ] {
            let n = base64(enc.as_bytes(), &mut out).unwrap();
            assert_eq!(&out[..n], dec.as_bytes(), "{enc}");
        }
        for bad in ["Zg=", "Z===", "Zg==Zg==", "Z!8=", "Zm9"] {
            assert_eq!(base64(bad.as_bytes(), &mut out), None, "{bad}");
        }
    }

    #[test]
    fn reads_python_can_rows() {
        let p = one("1700000000.0012341,0x123,0,0,0,3,AQID").unwrap().unwrap();
        assert_eq!(p.t, Timestamp(1_700_000_000_001_234_100));
        assert_eq!(p.frame, Frame::new(0x123, &[1, 2, 3]).unwrap());
        let p = one("1.5,0x1abcdef,1,1,0,4,").unwrap().unwrap();
        assert_eq!(p.frame, Frame::new_remote(0x1ABCDEF, true, 4).unwrap());
        let p = one("1.5,0x80,0,0,1,8,AAAAAAAAAAA=").unwrap().unwrap();
        assert_eq!((p.frame.kind, p.frame.id, p.frame.len()), (FrameKind::Error, 0x80, 8));
        let p = one("1.5,0x10,0,0,0,12,AAECAwQFBgcICQoL").unwrap().unwrap();
        assert_eq!(p.frame.kind, FrameKind::Fd);
    }

    #[test]
    fn damaged_rows_name_what_is_wrong() {
        let cases: &[(&str, TextErrorKind)] = &[
            ("1.5,0x123,0,0,0,3", K::CsvFields),
            ("1.5,0x123,0,0,0,3,AQID,x", K::CsvFields),
            ("1.x,0x123,0,0,0,3,AQID", K::BadTimestamp),
            ("1.5,0xZZ,0,0,0,3,AQID", K::BadId),
            ("1.5,0x923,0,0,0,3,AQID", K::IdTooLarge(0x923)),
            ("1.5,0x123,2,0,0,3,AQID", K::BadFlag),
            ("1.5,0x123,0,0,0,4,AQID", K::DlcMismatch),
            ("1.5,0x123,0,0,0,3,AQI", K::BadBase64),
        ];
        for (line, want) in cases {
            assert_eq!(one(line), Err(*want), "{line}");
        }
        let mut s = CsvState::default();
        assert_eq!(s.parse_line(b"1.5,0x123,0,0,0,3,AQID"), Err(K::BadHeader));
    }
}
