//! [`DbcDecoder`]: raw frames to JSON objects of physical signal values, with
//! the run-time DBC decoder ([`srx_driver::dbc`]), on the recorder's thread.

use std::io::Write;

use srx_driver::dbc::{Database, DbcError, Lookup};
use srx_driver::frame::{Frame, Timestamp};

use super::FrameDecoder;

/// Decodes every frame the DBC defines into
/// `{"t": <s>, "<Signal>": <value>, "<Signal>_label": "<value-table label>", ...}`
/// (labels only for signals with a value table; a non-finite value is `null`).
/// Frames of unknown ids, or with a length the DBC does not give, stay raw only.
pub struct DbcDecoder {
    db: Database,
}

impl DbcDecoder {
    /// With the protocol this crate was built with (`dbc/srx4ch.dbc`).
    pub fn srx4ch() -> Result<Self, DbcError> {
        Database::parse(srx_driver::SRX4CH_DBC).map(Self::new)
    }

    /// With any DBC.
    pub fn new(db: Database) -> Self {
        DbcDecoder { db }
    }
}

impl FrameDecoder for DbcDecoder {
    fn decode(&mut self, t: Timestamp, frame: &Frame, out: &mut Vec<u8>) -> Option<usize> {
        let Ok(Lookup::Known(d)) = self.db.decode(frame) else {
            return None;
        };
        let ns = t.as_nanos();
        // Writing into a Vec cannot fail.
        let _ = write!(out, "{{\"t\":{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000);
        for s in d.signals() {
            let _ = write!(out, ",\"{}\":", s.name());
            if !s.value.is_finite() {
                out.extend_from_slice(b"null");
            } else if let Some(dp) = s.def.decimals {
                let _ = write!(out, "{:.*}", usize::from(dp), s.value);
            } else {
                let _ = write!(out, "{}", s.value);
            }
            if let Some(label) = s.label {
                let _ = write!(out, ",\"{}_label\":", s.name());
                // Labels are DBC identifiers or quoted strings: escape them as JSON.
                let _ = serde_json::to_writer(&mut *out, label);
            }
        }
        out.push(b'}');
        Some(d.message.index)
    }

    fn describe(&self, key: usize) -> (String, String) {
        let Some(m) = self.db.messages().get(key) else {
            return (format!("unknown{key}"), r#"{"type":"object"}"#.to_owned());
        };
        let mut props = serde_json::Map::new();
        props.insert(
            "t".into(),
            serde_json::json!({"type": "number", "description": "bus time [s]"}),
        );
        for s in &m.signals {
            let mut desc = if s.unit.is_empty() {
                String::new()
            } else {
                format!("[{}]", s.unit)
            };
            if let Some(c) = &s.comment {
                if !desc.is_empty() {
                    desc.push(' ');
                }
                desc.push_str(c);
            }
            props.insert(
                s.name.clone(),
                serde_json::json!({"type": ["number", "null"], "description": desc}),
            );
            if !s.values.is_empty() {
                let labels: Vec<&str> = s.values.iter().map(|(_, l)| l.as_str()).collect();
                props.insert(
                    format!("{}_label", s.name),
                    serde_json::json!({"type": "string", "enum": labels}),
                );
            }
        }
        let schema = serde_json::json!({
            "title": format!("srx.{}", m.name),
            "description": m.comment.clone().unwrap_or_else(|| format!("CAN message 0x{:X}", m.id)),
            "type": "object",
            "properties": props,
        });
        (m.name.clone(), schema.to_string())
    }
}
