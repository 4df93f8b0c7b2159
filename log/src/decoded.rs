//! The layout of the decoded CAN messages on `/can/decoded/<Message>`, one for
//! every tool that writes them: `srxcan convert` ([`crate::convert::Converter`])
//! and the controller's recorder both call this module, so a Foxglove layout
//! made for one file works on the other.
//!
//! Message `M` goes to topic `/can/decoded/M` ([`topic`]) with the JSON Schema
//! named `srx.decoded.M` ([`schema_name`], [`message_schema`]). One decoded
//! frame is one flat JSON object ([`decoded_json`]):
//!
//! ```text
//! {"t": 12.001, "iface": "vcan0", "Crc": 18, "AliveCounter": 3, "Enable": 1, "Enable_label": "On", "Tau1": 1.5, "Tau2": -0.25}
//! ```
//!
//! - `t`: the bus time \[s\]; `iface`: the interface the frame was seen on;
//! - one field per signal present in the frame, in physical units, so a
//!   Foxglove plot path is `/can/decoded/TorqueCmd.Tau1`;
//! - `<Signal>_label`: the value-table label of the value, right after a
//!   signal that has a value table (absent when the value has no label);
//! - an absent value is an absent field: a signal another multiplexer value
//!   selects, and a float signal whose value is not finite (JSON has no NaN),
//!   are left out, with their label.
//!
//! The schema follows the rules of Foxglove's JSON-schema parser: an object
//! root with `properties`, one `type` string per field (`number` for `t`,
//! `integer` or `number` for a signal, `string` for `iface` and the labels),
//! never a union with `null`.
//! Each signal's property also has its unit (`unit`, and `[N.m]` in the
//! description), its comment, its range (`minimum`, `maximum`) and its value
//! table (`valueTable`: raw value to label).

use std::io::{Seek, Write};

use serde_json::{Map, Value, json};

use crate::json::{push_json_str, push_secs, push_signal};
use crate::mcap::{ChannelId, McapError, McapWriter};
use srx_dbc::{Database, Decoded, MessageDef, Multiplex, SignalDef};
use srx_protocol::codec::ValueType;
use srx_protocol::frame::Timestamp;

/// Topic prefix of the decoded channels.
pub const DECODED_TOPIC_PREFIX: &str = "/can/decoded/";
/// Schema name prefix of the decoded channels.
pub const DECODED_SCHEMA_PREFIX: &str = "srx.decoded.";
/// Suffix of the field that carries a signal's value-table label.
pub const LABEL_SUFFIX: &str = "_label";

/// The topic of message `m`'s decoded frames: `/can/decoded/<Message>`.
pub fn topic(m: &MessageDef) -> String {
    format!("{DECODED_TOPIC_PREFIX}{}", m.name)
}

/// The schema name of message `m`'s decoded frames: `srx.decoded.<Message>`.
pub fn schema_name(m: &MessageDef) -> String {
    format!("{DECODED_SCHEMA_PREFIX}{}", m.name)
}

/// Whether a signal's physical value is always a whole number (integer raw
/// value, whole factor and offset).
fn integer_valued(s: &SignalDef) -> bool {
    s.spec.factor.fract() == 0.0
        && s.spec.offset.fract() == 0.0
        && !matches!(s.spec.value_type, ValueType::Float32 | ValueType::Float64)
}

/// Whether a signal's value can be non-finite (and so absent from a message).
fn may_be_non_finite(s: &SignalDef) -> bool {
    matches!(s.spec.value_type, ValueType::Float32 | ValueType::Float64)
}

/// The JSON Schema of message `m`'s decoded frames (see the [module docs](self)).
pub fn message_schema(m: &MessageDef) -> String {
    let mut props = Map::new();
    props.insert(
        "t".into(),
        json!({"type": "number", "description": "bus time [s]", "unit": "s"}),
    );
    props.insert(
        "iface".into(),
        json!({"type": "string", "description": "interface the frame was seen on"}),
    );
    let mut required = vec![Value::from("t"), Value::from("iface")];
    for s in &m.signals {
        let mut p = Map::new();
        p.insert(
            "type".into(),
            Value::from(if integer_valued(s) { "integer" } else { "number" }),
        );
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
        if s.multiplex == Multiplex::Plain && !may_be_non_finite(s) {
            required.push(Value::from(s.name.clone()));
        }
        if s.values.is_empty() {
            props.insert(s.name.clone(), Value::Object(p));
            continue;
        }
        let table: Map<String, Value> = s
            .values
            .iter()
            .map(|(v, l)| (v.to_string(), Value::from(l.clone())))
            .collect();
        p.insert("valueTable".into(), Value::Object(table));
        props.insert(s.name.clone(), Value::Object(p));
        let names: Vec<Value> = s.values.iter().map(|(_, l)| Value::from(l.clone())).collect();
        props.insert(
            format!("{}{LABEL_SUFFIX}", s.name),
            json!({
                "type": "string",
                "description": format!("value-table label of {}", s.name),
                "enum": names,
            }),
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
        "title": schema_name(m),
        "description": desc,
        "type": "object",
        "properties": props,
        "required": required,
    });
    serde_json::to_string_pretty(&schema).unwrap_or_default()
}

/// Appends the decoded JSON object of one frame to `out` (see the [module docs](self)).
pub fn decoded_json(out: &mut Vec<u8>, t: Timestamp, iface: &str, d: &Decoded<'_, '_>) {
    out.extend_from_slice(b"{\"t\": ");
    push_secs(out, t);
    out.extend_from_slice(b", \"iface\": ");
    push_json_str(out, iface);
    for s in d.signals() {
        if !s.value.is_finite() {
            continue;
        }
        out.extend_from_slice(b", ");
        push_json_str(out, &s.def.name);
        out.extend_from_slice(b": ");
        push_signal(out, &s.def.spec, s.raw, s.value, s.def.decimals);
        if let Some(l) = s.label {
            out.extend_from_slice(b", ");
            push_json_str(out, &s.def.name);
            // Reopen the key's closing quote to append the suffix.
            out.pop();
            out.extend_from_slice(LABEL_SUFFIX.as_bytes());
            out.extend_from_slice(b"\": ");
            push_json_str(out, l);
        }
    }
    out.push(b'}');
}

/// The decoded channels of one MCAP file, each added (with its schema) the
/// first time its message appears; one reused output buffer.
#[derive(Debug, Default)]
pub struct DecodedChannels {
    channels: Vec<Option<ChannelId>>,
    buf: Vec<u8>,
}

impl DecodedChannels {
    /// No channels yet, room for the messages of `db`.
    pub fn new(db: &Database) -> Self {
        DecodedChannels {
            channels: vec![None; db.messages().len()],
            buf: Vec::with_capacity(512),
        }
    }

    /// Writes the decoded frame `d` seen at `t` on `iface` to its channel of `w`.
    pub fn write<W: Write + Seek>(
        &mut self,
        w: &mut McapWriter<W>,
        t: Timestamp,
        iface: &str,
        d: &Decoded<'_, '_>,
    ) -> Result<(), McapError> {
        let m = d.message;
        if self.channels.len() <= m.index {
            self.channels.resize(m.index + 1, None);
        }
        let ch = match self.channels[m.index] {
            Some(c) => c,
            None => {
                let c = w.add_json_channel(&topic(m), &schema_name(m), &message_schema(m))?;
                self.channels[m.index] = Some(c);
                c
            }
        };
        self.buf.clear();
        decoded_json(&mut self.buf, t, iface, d);
        w.write_json(ch, t, &self.buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_dbc::Lookup;

    #[test]
    fn schema_lists_signals_with_units_and_labels() {
        let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
        let m = db.message_by_name("TorqueCmd").unwrap();
        let s: Value = serde_json::from_str(&message_schema(m)).unwrap();
        assert_eq!(s["title"], "srx.decoded.TorqueCmd");
        assert_eq!(s["properties"]["Tau1"]["unit"], "N.m");
        assert_eq!(s["properties"]["Tau1"]["type"], "number");
        assert_eq!(s["properties"]["AliveCounter"]["type"], "integer");
        assert!(
            s["properties"]["Tau1"]["description"]
                .as_str()
                .unwrap()
                .contains("[N.m]")
        );
        assert_eq!(s["properties"]["Enable_label"]["type"], "string");
        assert_eq!(s["properties"]["Enable_label"]["enum"][1], "On");
    }

    #[test]
    fn decoded_json_is_flat_and_parses() {
        let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
        let cmd = srx_protocol::messages::TorqueCmd::new(srx_protocol::messages::TorqueCmdEnable::On, 1.5, -0.24)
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
        assert_eq!(v["iface"], "vcan0");
        assert_eq!(v["Tau1"], 1.5);
        assert_eq!(v["Tau2"], -0.24);
        assert_eq!(v["AliveCounter"], 3);
        assert_eq!(v["Enable"], 1);
        assert_eq!(v["Enable_label"], "On");
        assert_eq!(topic(d.message), "/can/decoded/TorqueCmd");
    }
}
