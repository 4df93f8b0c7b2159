//! `srxcan decode`: a log of either format to JSON lines, CSV or text,
//! streaming in constant memory.

use crate::{Format, finish_log, load_db, log_err, open_log, out_err, progress::Progress};
use srx_driver::convert::{push_json_str, push_number, push_u64};
use srx_driver::dbc::{Database, FrameDecodeError, Lookup};
use srx_driver::frame::{Frame, FrameKind, Timestamp};
use std::io::{self, BufWriter, Write};

pub fn decode_cmd(dbc: Option<&str>, log: &str, format: Format, lenient: bool) -> Result<(), String> {
    let db = load_db(dbc)?;
    let mut reader = open_log(log, lenient)?;
    let stdout = io::stdout().lock();
    let mut out = BufWriter::with_capacity(1 << 20, stdout);
    let mut enc = Encoder::new(&db, format);
    let mut progress = Progress::new(&reader, "decode");
    let r = (|| -> Result<(), String> {
        if format == Format::Csv {
            out.write_all(b"t,iface,id,name,signal,value,unit,label,data\n")
                .map_err(out_err)?;
        }
        let mut n = 0u32;
        while let Some(rec) = reader.next_record() {
            match rec {
                Ok(rec) => enc.record(&mut out, rec.t, rec.iface, &rec.frame).map_err(out_err)?,
                Err(e) => {
                    out.flush().map_err(out_err)?;
                    return Err(log_err(e));
                }
            }
            n += 1;
            if n == 1 << 16 {
                n = 0;
                progress.update(&reader);
            }
        }
        out.flush().map_err(out_err)
    })();
    progress.finish();
    match r {
        Ok(()) => {
            finish_log(&reader);
            Ok(())
        }
        // A closed pipe (`| head`) ends the run quietly.
        Err(e) if e.is_empty() => Ok(()),
        Err(e) => Err(e),
    }
}

/// Per-message output pieces, built once.
struct MsgKeys {
    /// `, "id": 68, "name": "TorqueCmd", "signals": {`
    json_head: Vec<u8>,
    /// `"Tau1": ` per signal.
    json_keys: Vec<Vec<u8>>,
    /// Whether any signal has a value table.
    has_labels: bool,
}

/// Formats decoded frames; reuses one line buffer.
pub struct Encoder<'db> {
    db: &'db Database,
    format: Format,
    keys: Vec<MsgKeys>,
    line: Vec<u8>,
}

impl<'db> Encoder<'db> {
    pub fn new(db: &'db Database, format: Format) -> Self {
        let keys = db
            .messages()
            .iter()
            .map(|m| {
                let mut json_head = Vec::new();
                json_head.extend_from_slice(b", \"id\": ");
                push_u64(&mut json_head, m.id as u64);
                if m.extended {
                    json_head.extend_from_slice(b", \"extended\": true");
                }
                json_head.extend_from_slice(b", \"name\": ");
                push_json_str(&mut json_head, &m.name);
                json_head.extend_from_slice(b", \"signals\": {");
                let json_keys = m
                    .signals
                    .iter()
                    .map(|s| {
                        let mut k = Vec::new();
                        push_json_str(&mut k, &s.name);
                        k.extend_from_slice(b": ");
                        k
                    })
                    .collect();
                MsgKeys {
                    json_head,
                    json_keys,
                    has_labels: m.signals.iter().any(|s| !s.values.is_empty()),
                }
            })
            .collect();
        Encoder {
            db,
            format,
            keys,
            line: Vec::with_capacity(1024),
        }
    }

    pub fn record<W: Write>(&mut self, out: &mut W, t: Timestamp, iface: &str, frame: &Frame) -> io::Result<()> {
        self.line.clear();
        let r = self.db.decode(frame);
        match self.format {
            Format::Jsonl => self.jsonl(t, iface, frame, r),
            Format::Csv => self.csv(t, iface, frame, r),
            Format::Text => self.text(t, iface, frame, r),
        }
        out.write_all(&self.line)
    }

    fn jsonl(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.line;
        b.extend_from_slice(b"{\"t\": ");
        push_time(b, t);
        b.extend_from_slice(b", \"iface\": ");
        push_json_str(b, iface);
        match r {
            Ok(Lookup::Known(d)) => {
                let k = &self.keys[d.message.index];
                b.extend_from_slice(&k.json_head);
                let mut first = true;
                for s in d.signals() {
                    if !first {
                        b.extend_from_slice(b", ");
                    }
                    first = false;
                    b.extend_from_slice(&k.json_keys[s.index]);
                    push_number(b, s.value, s.def.decimals);
                }
                b.push(b'}');
                if k.has_labels {
                    b.extend_from_slice(b", \"labels\": {");
                    let mut first = true;
                    for s in d.signals() {
                        if let Some(l) = s.label {
                            if !first {
                                b.extend_from_slice(b", ");
                            }
                            first = false;
                            b.extend_from_slice(&k.json_keys[s.index]);
                            push_json_str(b, l);
                        }
                    }
                    b.push(b'}');
                }
                b.extend_from_slice(b"}\n");
            }
            other => {
                b.extend_from_slice(b", \"id\": ");
                push_u64(b, frame.id as u64);
                if frame.extended {
                    b.extend_from_slice(b", \"extended\": true");
                }
                match &other {
                    Err(FrameDecodeError::WrongLength { name, .. }) => {
                        b.extend_from_slice(b", \"name\": ");
                        push_json_str(b, name);
                    }
                    _ => b.extend_from_slice(b", \"name\": null"),
                }
                if frame.kind != FrameKind::Data {
                    b.extend_from_slice(b", \"kind\": ");
                    push_json_str(
                        b,
                        match frame.kind {
                            FrameKind::Remote => "remote",
                            FrameKind::Error => "error",
                            FrameKind::Fd => "fd",
                            FrameKind::Data => "data",
                        },
                    );
                }
                b.extend_from_slice(b", \"data\": \"");
                push_hex(b, frame.data());
                b.push(b'"');
                if let Err(e @ FrameDecodeError::WrongLength { .. }) = &other {
                    b.extend_from_slice(b", \"error\": ");
                    push_json_str(b, &e.to_string());
                }
                b.extend_from_slice(b"}\n");
            }
        }
    }

    fn csv(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.line;
        let head = |b: &mut Vec<u8>, name: &str| {
            push_time(b, t);
            b.push(b',');
            push_csv(b, iface);
            b.push(b',');
            push_u64(b, frame.id as u64);
            b.push(b',');
            push_csv(b, name);
            b.push(b',');
        };
        match r {
            Ok(Lookup::Known(d)) => {
                for s in d.signals() {
                    head(b, &d.message.name);
                    push_csv(b, &s.def.name);
                    b.push(b',');
                    push_number(b, s.value, s.def.decimals);
                    b.push(b',');
                    push_csv(b, &s.def.unit);
                    b.push(b',');
                    if let Some(l) = s.label {
                        push_csv(b, l);
                    }
                    b.extend_from_slice(b",\n");
                }
            }
            other => {
                let name = match &other {
                    Err(FrameDecodeError::WrongLength { name, .. }) => name.as_str(),
                    _ => "",
                };
                head(b, name);
                b.extend_from_slice(b",,,,");
                push_hex(b, frame.data());
                b.push(b'\n');
            }
        }
    }

    fn text(&mut self, t: Timestamp, iface: &str, frame: &Frame, r: Result<Lookup, FrameDecodeError>) {
        let b = &mut self.line;
        b.push(b'(');
        push_time(b, t);
        b.extend_from_slice(b") ");
        b.extend_from_slice(iface.as_bytes());
        b.push(b' ');
        let w = if frame.extended { 8 } else { 3 };
        let _ = write!(b, "{:0w$X}", frame.id);
        match r {
            Ok(Lookup::Known(d)) => {
                b.push(b' ');
                b.extend_from_slice(d.message.name.as_bytes());
                b.push(b'(');
                for (i, s) in d.signals().enumerate() {
                    if i > 0 {
                        b.extend_from_slice(b", ");
                    }
                    b.extend_from_slice(s.def.name.as_bytes());
                    b.extend_from_slice(b": ");
                    match s.label {
                        Some(l) => b.extend_from_slice(l.as_bytes()),
                        None => {
                            push_number(b, s.value, s.def.decimals);
                            if !s.def.unit.is_empty() {
                                b.push(b' ');
                                b.extend_from_slice(s.def.unit.as_bytes());
                            }
                        }
                    }
                }
                b.extend_from_slice(b")\n");
            }
            Ok(Lookup::Unknown) => {
                b.extend_from_slice(b" ? [");
                push_hex(b, frame.data());
                b.extend_from_slice(b"]\n");
            }
            Err(e) => {
                let _ = write!(b, " ! {e} [");
                push_hex(b, frame.data());
                b.extend_from_slice(b"]\n");
            }
        }
    }
}

/// `secs.micros` (candump's resolution).
#[inline]
fn push_time(b: &mut Vec<u8>, t: Timestamp) {
    let us = t.as_micros();
    push_u64(b, us / 1_000_000);
    b.push(b'.');
    let f = us % 1_000_000;
    let mut tmp = [b'0'; 6];
    let mut x = f;
    for i in (0..6).rev() {
        tmp[i] = b'0' + (x % 10) as u8;
        x /= 10;
    }
    b.extend_from_slice(&tmp);
}

#[inline]
fn push_hex(b: &mut Vec<u8>, data: &[u8]) {
    const H: &[u8; 16] = b"0123456789ABCDEF";
    for &x in data {
        b.push(H[(x >> 4) as usize]);
        b.push(H[(x & 15) as usize]);
    }
}

fn push_csv(b: &mut Vec<u8>, s: &str) {
    if s.contains([',', '"', '\n', '\r']) {
        b.push(b'"');
        b.extend_from_slice(s.replace('"', "\"\"").as_bytes());
        b.push(b'"');
    } else {
        b.extend_from_slice(s.as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short_and_exact() {
        let mut b = Vec::new();
        for (v, d, s) in [
            (1.5, Some(3), "1.5"),
            (-0.0005, Some(4), "-0.0005"),
            (0.1 + 0.2, Some(1), "0.3"),
            (0.0, Some(5), "0"),
            (262.143, Some(3), "262.143"),
            (4294967295.0, Some(0), "4294967295"),
            (f64::NAN, None, "null"),
            (1.25, None, "1.25"),
        ] {
            b.clear();
            push_number(&mut b, v, d);
            assert_eq!(std::str::from_utf8(&b).unwrap(), s);
        }
    }

    #[test]
    fn jsonl_for_known_unknown_and_wrong_length() {
        let db = Database::parse(srx_driver::SRX4CH_DBC).unwrap();
        let mut e = Encoder::new(&db, Format::Jsonl);
        let mut out = Vec::new();
        let cmd = srx_driver::messages::TorqueCmd::new(srx_driver::messages::TorqueCmdEnable::On, 1.5, -0.25)
            .unwrap()
            .sealed(3);
        let t = Timestamp(1_436_509_052_249_713_000);
        e.record(&mut out, t, "vcan0", &cmd.to_frame()).unwrap();
        e.record(&mut out, t, "vcan0", &Frame::new(0x7FF, &[0xAB]).unwrap())
            .unwrap();
        e.record(&mut out, t, "vcan0", &Frame::new(68, &[1, 2]).unwrap())
            .unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines[0]["t"].as_f64().unwrap(), 1436509052.249713);
        assert_eq!(lines[0]["name"], "TorqueCmd");
        assert_eq!(lines[0]["signals"]["Tau1"], 1.5);
        assert_eq!(lines[0]["signals"]["Tau2"], -0.25);
        assert_eq!(lines[0]["signals"]["AliveCounter"], 3);
        assert_eq!(lines[0]["labels"]["Enable"], "On");
        assert!(lines[1]["name"].is_null());
        assert_eq!(lines[1]["data"], "AB");
        assert_eq!(lines[2]["name"], "TorqueCmd");
        assert!(lines[2]["error"].as_str().unwrap().contains("2 data bytes"));
    }
}
