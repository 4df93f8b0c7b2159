//! Converting a bus log to an MCAP file that Foxglove opens and plots: every
//! frame on [`CAN_RAW_TOPIC`](crate::log::mcap::CAN_RAW_TOPIC), and every
//! frame the DBC knows decoded on `/can/decoded/<Message>`.
//!
//! A decoded message is one flat JSON object, signals in physical units as
//! numbers and value-table labels under `labels`, so a Foxglove plot path is
//! `/can/decoded/TorqueCmd.Tau1`:
//!
//! ```text
//! {"t": 12.001, "iface": "vcan0", "Crc": 18, "AliveCounter": 3, "Enable": 1, "Tau1": 1.5, "Tau2": -0.25, "labels": {"Enable": "On"}}
//! ```
//!
//! Each topic has a JSON Schema built from the DBC ([`message_schema`]): one
//! property per signal with its unit (in `unit` and in the description, as
//! `[N.m]`), its range, its comment and its value table.
//!
//! [`Converter`] streams: it holds one reused output buffer and adds a
//! channel the first time a message appears.

use crate::dbc::{Database, Decoded, FrameDecodeError, Lookup, MessageDef, Multiplex};
use crate::frame::{Frame, POW10, Timestamp};
use crate::log::mcap::{ChannelId, McapError, McapStats, McapWriter};
use serde_json::{Map, Value, json};
use std::io::Seek;
use std::io::Write as _;

/// Topic prefix of the decoded channels.
pub const DECODED_TOPIC_PREFIX: &str = "/can/decoded/";

/// The JSON Schema of the decoded messages of `m` (schema name `srx.decoded.<Message>`).
pub fn message_schema(m: &MessageDef) -> String {
    let mut props = Map::new();
    props.insert(
        "t".into(),
        json!({"type": "number", "description": "bus time [s]", "unit": "s"}),
    );
    props.insert(
        "iface".into(),
        json!({"type": "string", "description": "interface the frame was logged on"}),
    );
    let mut required = vec![Value::from("t")];
    let mut labels = Map::new();
    for s in &m.signals {
        let mut p = Map::new();
        let integer = s.spec.factor.fract() == 0.0
            && s.spec.offset.fract() == 0.0
            && !matches!(
                s.spec.value_type,
                crate::codec::ValueType::Float32 | crate::codec::ValueType::Float64
            );
        p.insert("type".into(), Value::from(if integer { "integer" } else { "number" }));
        let mut desc = s.comment.clone().unwrap_or_default();
        if !s.unit.is_empty() {
            if !desc.is_empty() {
                desc.push(' ');
            }
            desc.push_str(&format!("[{}]", s.unit));
            p.insert("unit".into(), Value::from(s.unit.clone()));
        }
        if !desc.is_empty() {
            p.insert("description".into(), Value::from(desc));
        }
        if s.spec.has_range() {
            p.insert("minimum".into(), json!(s.spec.min));
            p.insert("maximum".into(), json!(s.spec.max));
        }
        if !s.values.is_empty() {
            let table: Map<String, Value> = s
                .values
                .iter()
                .map(|(v, l)| (v.to_string(), Value::from(l.clone())))
                .collect();
            p.insert("valueTable".into(), Value::Object(table));
            let names: Vec<Value> = s.values.iter().map(|(_, l)| Value::from(l.clone())).collect();
            labels.insert(s.name.clone(), json!({"type": "string", "enum": names}));
        }
        if s.multiplex == Multiplex::Plain {
            required.push(Value::from(s.name.clone()));
        }
        props.insert(s.name.clone(), Value::Object(p));
    }
    if !labels.is_empty() {
        props.insert(
            "labels".into(),
            json!({"type": "object", "description": "value-table labels of the raw values", "properties": labels}),
        );
    }
    let mut desc = m.comment.clone().unwrap_or_default();
    if !desc.is_empty() {
        desc.push(' ');
    }
    desc.push_str(&format!("(CAN id 0x{:X}, {} bytes", m.id, m.size));
    if let Some(c) = m.cycle_time_ms {
        desc.push_str(&format!(", every {c} ms"));
    }
    desc.push(')');
    let schema = json!({
        "title": format!("srx.decoded.{}", m.name),
        "description": desc,
        "type": "object",
        "properties": props,
        "required": required,
    });
    serde_json::to_string_pretty(&schema).unwrap_or_default()
}

/// Appends the decoded JSON of one frame to `out` (see the [module docs](self)).
pub fn decoded_json(out: &mut Vec<u8>, t: Timestamp, iface: &str, d: &Decoded<'_, '_>) {
    out.extend_from_slice(b"{\"t\": ");
    push_secs(out, t);
    out.extend_from_slice(b", \"iface\": ");
    push_json_str(out, iface);
    let mut any_label = false;
    for s in d.signals() {
        out.extend_from_slice(b", ");
        push_json_str(out, &s.def.name);
        out.extend_from_slice(b": ");
        push_number(out, s.value, s.def.decimals);
        any_label |= s.label.is_some();
    }
    if any_label {
        out.extend_from_slice(b", \"labels\": {");
        let mut first = true;
        for s in d.signals() {
            if let Some(l) = s.label {
                if !first {
                    out.extend_from_slice(b", ");
                }
                first = false;
                push_json_str(out, &s.def.name);
                out.extend_from_slice(b": ");
                push_json_str(out, l);
            }
        }
        out.push(b'}');
    }
    out.push(b'}');
}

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
    channels: Vec<Option<ChannelId>>,
    buf: Vec<u8>,
    stats: ConvertStats,
}

impl<'db, W: std::io::Write + Seek> Converter<'db, W> {
    /// A converter decoding with `db` into `writer`.
    pub fn new(db: &'db Database, writer: McapWriter<W>) -> Self {
        Converter {
            db,
            writer,
            channels: vec![None; db.messages().len()],
            buf: Vec::with_capacity(512),
            stats: ConvertStats::default(),
        }
    }

    /// Writes one frame.
    pub fn add(&mut self, t: Timestamp, iface: &str, frame: &Frame) -> Result<(), McapError> {
        self.writer.write_frame(t, frame, None)?;
        self.stats.frames += 1;
        match self.db.decode(frame) {
            Ok(Lookup::Known(d)) => {
                let ch = match self.channels[d.message.index] {
                    Some(c) => c,
                    None => {
                        let m = d.message;
                        let c = self.writer.add_json_channel(
                            &format!("{DECODED_TOPIC_PREFIX}{}", m.name),
                            &format!("srx.decoded.{}", m.name),
                            &message_schema(m),
                        )?;
                        self.channels[m.index] = Some(c);
                        c
                    }
                };
                self.buf.clear();
                decoded_json(&mut self.buf, t, iface, &d);
                self.writer.write_json(ch, t, &self.buf)?;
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

    #[test]
    fn schema_lists_signals_with_units_and_labels() {
        let db = Database::parse(crate::SRX4CH_DBC).unwrap();
        let m = db.message_by_name("TorqueCmd").unwrap();
        let s: Value = serde_json::from_str(&message_schema(m)).unwrap();
        assert_eq!(s["properties"]["Tau1"]["unit"], "N.m");
        assert_eq!(s["properties"]["Tau1"]["type"], "number");
        assert_eq!(s["properties"]["AliveCounter"]["type"], "integer");
        assert!(
            s["properties"]["Tau1"]["description"]
                .as_str()
                .unwrap()
                .contains("[N.m]")
        );
        assert_eq!(s["properties"]["labels"]["properties"]["Enable"]["enum"][1], "On");
    }

    #[test]
    fn decoded_json_is_flat_and_parses() {
        let db = Database::parse(crate::SRX4CH_DBC).unwrap();
        let cmd = crate::messages::TorqueCmd::new(crate::messages::TorqueCmdEnable::On, 1.5, -0.25)
            .unwrap()
            .sealed(3);
        let f = cmd.to_frame();
        let Ok(Lookup::Known(d)) = db.decode(&f) else {
            panic!("not decoded")
        };
        let mut out = Vec::new();
        decoded_json(&mut out, Timestamp(12_001_000_000), "vcan0", &d);
        let v: Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["t"], 12.001);
        assert_eq!(v["Tau1"], 1.5);
        assert_eq!(v["Tau2"], -0.25);
        assert_eq!(v["AliveCounter"], 3);
        assert_eq!(v["labels"]["Enable"], "On");
    }
}
