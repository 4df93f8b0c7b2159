//! The layout of what the recorder and `srxcan convert` write: every schema
//! follows the rules of Foxglove's JSON-schema parser, no message has a
//! `null`, and a frame decoded by the recorder is the same JSON, on the same
//! topic with the same schema, as that frame converted from the recording's
//! `bus.log` by the converter `srxcan convert` runs.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use serde_json::Value;
use srx_controller::record::{
    CANDUMP_FILE, FrameDir, MCAP_FILE, Recorder, RecorderConfig, Region, SafetyState, StateRecord, StatsRecord,
};
use srx_driver::convert::Converter;
use srx_driver::dbc::Database;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::CandumpReader;
use srx_driver::log::mcap::{McapReader, McapWriter, McapWriterOptions};

fn run_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The rules of Foxglove's JSON-schema parser, restated: `parseJsonSchema`
/// in foxglove/studio `packages/mcap-support/src/parseJsonSchema.ts`
/// (`addFieldsRecursive`). An object schema has `"type": "object"` and
/// `properties`; each property is either a `oneOf` whose alternatives all
/// have a numeric `const`, or has one `type` string: `boolean`, `number`,
/// `integer`, `string` (with no `contentEncoding` or `"base64"`), `object`
/// (checked the same way) or `array` whose `items` has one `type` string of
/// `boolean`, `number`, `integer`, `string` (no `contentEncoding`) or
/// `object`. Anything else (`"null"`, a list of types such as
/// `["number", "null"]`, no type) makes the parser throw.
fn foxglove_problems(schema: &Value, path: &str, out: &mut Vec<String>) {
    if schema.get("type").and_then(Value::as_str) != Some("object") {
        out.push(format!("{path}: \"type\" is {:?}, not \"object\"", schema.get("type")));
        return;
    }
    let Some(props) = schema.get("properties").and_then(Value::as_object) else {
        out.push(format!("{path}: an object without \"properties\""));
        return;
    };
    for (name, field) in props {
        let p = format!("{path}.{name}");
        if let Some(alts) = field.get("oneOf") {
            let numeric = alts
                .as_array()
                .is_some_and(|a| a.iter().all(|alt| alt.get("const").is_some_and(Value::is_number)));
            if !numeric {
                out.push(format!("{p}: oneOf alternatives must all have a numeric const"));
            }
            continue;
        }
        match field.get("type").and_then(Value::as_str) {
            Some("boolean" | "number" | "integer") => {}
            Some("string") => match field.get("contentEncoding") {
                None => {}
                Some(e) if e == "base64" => {}
                Some(e) => out.push(format!("{p}: unsupported contentEncoding {e}")),
            },
            Some("object") => foxglove_problems(field, &p, out),
            Some("array") => {
                let items = field.get("items").unwrap_or(&Value::Null);
                match items.get("type").and_then(Value::as_str) {
                    Some("boolean" | "number" | "integer") => {}
                    Some("string") if items.get("contentEncoding").is_none() => {}
                    Some("object") => foxglove_problems(items, &format!("{p}[]"), out),
                    _ => out.push(format!("{p}: unsupported array items {items}")),
                }
            }
            _ => out.push(format!("{p}: unsupported type {:?}", field.get("type"))),
        }
    }
}

/// Where a JSON value holds a `null` (an absent value must be an absent field).
fn nulls(v: &Value, path: &str, out: &mut Vec<String>) {
    match v {
        Value::Null => out.push(path.to_owned()),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| nulls(x, &format!("{path}[{i}]"), out)),
        Value::Object(o) => o.iter().for_each(|(k, x)| nulls(x, &format!("{path}.{k}"), out)),
        _ => {}
    }
}

/// Per topic: the schema (name, text) and every message (log time, JSON text).
type Topics = BTreeMap<String, ((String, String), Vec<(Timestamp, String)>)>;

/// Reads an MCAP file, checking every schema against Foxglove's rules and
/// every message for nulls.
fn read_checked(path: &Path) -> Topics {
    let mut topics = Topics::new();
    let mut problems = Vec::new();
    for m in McapReader::open(path).expect("open") {
        let m = m.expect("message");
        let schema = m.channel.schema.as_ref().expect("every channel has a schema");
        let text = String::from_utf8(schema.data.clone()).expect("utf-8 schema");
        let entry = topics.entry(m.channel.topic.clone()).or_insert_with(|| {
            let s: Value = serde_json::from_str(&text).expect("schema json");
            foxglove_problems(&s, &format!("{} ({})", m.channel.topic, schema.name), &mut problems);
            ((schema.name.clone(), text.clone()), Vec::new())
        });
        let v: Value = serde_json::from_slice(&m.data).expect("message json");
        nulls(&v, &m.channel.topic, &mut problems);
        entry
            .1
            .push((m.log_time, String::from_utf8(m.data).expect("utf-8 message")));
    }
    assert!(problems.is_empty(), "{}: {problems:#?}", path.display());
    topics
}

/// One frame of every message the DBC defines, with varied payloads (random
/// bits make non-finite float signals too), in time order.
fn frames_of_every_message(db: &Database) -> Vec<(Timestamp, Frame)> {
    let mut out = Vec::new();
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    for k in 0..20u64 {
        for m in db.messages() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let bytes = x.to_le_bytes();
            let t = Timestamp(k * 2_000_000 + out.len() as u64 * 1000);
            out.push((t, Frame::new(m.id, &bytes[..m.size.min(8)]).expect("frame")));
        }
    }
    out
}

#[test]
fn recorder_and_convert_write_foxglove_schemas_and_the_same_decoded_messages() {
    let db = Database::parse(srx_driver::SRX4CH_DBC).expect("dbc");
    let dir = run_dir("rec-layout");
    let mut cfg = RecorderConfig::new(&dir);
    cfg.iface = "vcan0".to_owned();
    let rec = Recorder::start(cfg).expect("start");
    let h = rec.handle();
    let frames = frames_of_every_message(&db);
    for (t, f) in &frames {
        h.frame(*t, f, FrameDir::Rx);
    }
    h.state(&StateRecord {
        t: Timestamp(1_000_000),
        cycle: 1,
        f: f64::NAN,
        theta_hat: [0.1, f64::INFINITY, 0.3],
        region: Region::NoView,
        safety: SafetyState::Arming,
        ..StateRecord::default()
    });
    h.stats(&StatsRecord {
        t: Timestamp(2_000_000),
        cycles: 2,
        ..StatsRecord::default()
    });
    let summary = rec.finish().expect("finish");
    assert_eq!(summary.decoded, frames.len() as u64);

    // What `srxcan convert bus.log conv.mcap` does.
    let conv_path = dir.join("conv.mcap");
    let w = McapWriter::create(&conv_path, McapWriterOptions::default()).expect("create");
    let mut conv = Converter::new(&db, w);
    let mut reader = CandumpReader::new(BufReader::new(File::open(dir.join(CANDUMP_FILE)).expect("bus.log")));
    while let Some(r) = reader.next_record() {
        let r = r.expect("a bus.log line");
        conv.add(r.t, r.iface, &r.frame).expect("convert");
    }
    conv.finish().expect("finish the conversion");

    let recorded = read_checked(&dir.join(MCAP_FILE));
    let converted = read_checked(&conv_path);
    let state = &recorded["/controller/state"].1[0].1;
    assert!(state.contains("\"region\":\"no_view\""), "{state}");
    assert!(state.contains("\"safety\":\"arming\""), "{state}");

    let decoded = |t: &Topics| -> Topics {
        t.iter()
            .filter(|(k, _)| k.starts_with("/can/decoded/"))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect()
    };
    let (a, b) = (decoded(&recorded), decoded(&converted));
    assert_eq!(
        a.len(),
        db.messages().len(),
        "a decoded topic per message: {:?}",
        a.keys()
    );
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (topic, (schema, msgs)) in &a {
        let (other_schema, other_msgs) = &b[topic];
        assert_eq!(schema, other_schema, "{topic}: the same schema name and text");
        assert!(schema.0.starts_with("srx.decoded."), "{topic}: {}", schema.0);
        assert_eq!(msgs, other_msgs, "{topic}: the same messages");
    }
}

#[test]
fn the_rule_checker_rejects_what_foxglove_rejects() {
    let bad = serde_json::json!({
        "type": "object",
        "properties": {
            "union": { "type": ["number", "null"] },
            "null": { "type": "null" },
            "untyped": { "description": "no type" },
            "hex": { "type": "string", "contentEncoding": "base16" },
            "nested": { "type": "object" },
            "matrix": { "type": "array", "items": { "type": "array", "items": { "type": "number" } } },
            "named": { "oneOf": [{ "const": "a", "title": "A" }] },
            "ok": { "type": "string", "contentEncoding": "base64" }
        }
    });
    let mut problems = Vec::new();
    foxglove_problems(&bad, "bad", &mut problems);
    assert_eq!(problems.len(), 7, "{problems:#?}");
    assert!(problems.iter().all(|p| !p.starts_with("bad.ok")), "{problems:#?}");
    let mut found = Vec::new();
    nulls(&serde_json::json!({"a": [1, null], "b": {"c": null}}), "m", &mut found);
    assert_eq!(found, ["m.a[1]", "m.b.c"]);
}
