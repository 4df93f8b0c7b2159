//! Foxglove's rules for what the recorder and `srxcan convert` write, as
//! checks: [`schema_problems`] restates the rules of Foxglove's JSON-schema
//! parser, [`nulls`] finds `null`s (an absent value must be an absent field),
//! and [`read_checked`] reads an MCAP file checking both on every channel
//! and message.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;
use srx_driver::frame::Timestamp;
use srx_driver::log::mcap::McapReader;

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
pub fn schema_problems(schema: &Value, path: &str, out: &mut Vec<String>) {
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
            Some("object") => schema_problems(field, &p, out),
            Some("array") => {
                let items = field.get("items").unwrap_or(&Value::Null);
                match items.get("type").and_then(Value::as_str) {
                    Some("boolean" | "number" | "integer") => {}
                    Some("string") if items.get("contentEncoding").is_none() => {}
                    Some("object") => schema_problems(items, &format!("{p}[]"), out),
                    _ => out.push(format!("{p}: unsupported array items {items}")),
                }
            }
            _ => out.push(format!("{p}: unsupported type {:?}", field.get("type"))),
        }
    }
}

/// Where a JSON value holds a `null` (an absent value must be an absent field).
pub fn nulls(v: &Value, path: &str, out: &mut Vec<String>) {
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
pub type Topics = BTreeMap<String, ((String, String), Vec<(Timestamp, String)>)>;

/// Reads an MCAP file, checking every schema against Foxglove's rules and
/// every message for nulls.
pub fn read_checked(path: &Path) -> Topics {
    let mut topics = Topics::new();
    let mut problems = Vec::new();
    for m in McapReader::open(path).expect("open") {
        let m = m.expect("message");
        let schema = m.channel.schema.as_ref().expect("every channel has a schema");
        let text = String::from_utf8(schema.data.clone()).expect("utf-8 schema");
        let entry = topics.entry(m.channel.topic.clone()).or_insert_with(|| {
            let s: Value = serde_json::from_str(&text).expect("schema json");
            schema_problems(&s, &format!("{} ({})", m.channel.topic, schema.name), &mut problems);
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

/// A minimal client of the Foxglove WebSocket protocol, as Foxglove
/// connects: it offers the subprotocols `foxglove.sdk.v1` (the protocol's
/// current name, the `foxglove` crate's) and `foxglove.websocket.v1` (its
/// old name: the same messages), reads `serverInfo`
/// and `advertise`, subscribes, and reads `messageData`. Blocking; every read
/// gives up after [`LiveClient::READ_TIMEOUT`] so that a broken server fails
/// the test instead of hanging it.
pub struct LiveClient {
    ws: tungstenite::WebSocket<std::net::TcpStream>,
    /// The channels advertised so far: id -> the advertised channel object.
    pub channels: BTreeMap<u64, Value>,
}

/// One `messageData` frame.
#[derive(Debug)]
pub struct LiveMessage {
    /// The subscription id it came on.
    pub subscription: u32,
    /// Its log time \[ns since the epoch\].
    pub log_time: u64,
    /// The payload (JSON, for our channels).
    pub payload: Vec<u8>,
}

impl LiveClient {
    /// How long one read waits before the test fails.
    pub const READ_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(60);

    /// Connects to `ws://addr` offering both subprotocol names and returns
    /// the client, the subprotocol the server chose and its `serverInfo`.
    pub fn connect(addr: std::net::SocketAddr) -> (LiveClient, String, Value) {
        Self::connect_offering(addr, "foxglove.sdk.v1, foxglove.websocket.v1")
    }

    /// Connects offering the subprotocols `protocols` (a header value, e.g.
    /// `"foxglove.websocket.v1"` as older clients send it).
    pub fn connect_offering(addr: std::net::SocketAddr, protocols: &'static str) -> (LiveClient, String, Value) {
        use tungstenite::client::IntoClientRequest;
        let stream = std::net::TcpStream::connect(addr).expect("connect to the live server");
        stream
            .set_read_timeout(Some(Self::READ_TIMEOUT))
            .expect("a read timeout");
        let mut req = format!("ws://{addr}/").into_client_request().expect("a request");
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            tungstenite::http::HeaderValue::from_static(protocols),
        );
        let (ws, resp) = tungstenite::client(req, stream).expect("the WebSocket handshake");
        let protocol = resp
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default()
            .to_owned();
        let mut c = LiveClient {
            ws,
            channels: BTreeMap::new(),
        };
        let info = c.next_json("serverInfo");
        (c, protocol, info)
    }

    /// Reads until a JSON message with `op` arrives (taking note of every
    /// `advertise` on the way; binary frames are skipped).
    pub fn next_json(&mut self, op: &str) -> Value {
        loop {
            let msg = self.ws.read().expect("a message from the live server");
            if let tungstenite::Message::Text(t) = msg {
                let v: Value = serde_json::from_str(t.as_str()).expect("JSON from the server");
                if v["op"] == "advertise" {
                    for ch in v["channels"].as_array().expect("channels") {
                        self.channels
                            .insert(ch["id"].as_u64().expect("a channel id"), ch.clone());
                    }
                }
                if v["op"] == op {
                    return v;
                }
            }
        }
    }

    /// The id of the advertised channel on `topic`.
    pub fn channel(&self, topic: &str) -> Option<u64> {
        self.channels
            .iter()
            .find(|(_, c)| c["topic"] == topic)
            .map(|(id, _)| *id)
    }

    /// Subscribes to channel `channel` as subscription `id`.
    pub fn subscribe(&mut self, id: u32, channel: u64) {
        let msg = serde_json::json!({ "op": "subscribe", "subscriptions": [{ "id": id, "channelId": channel }] });
        self.ws
            .send(tungstenite::Message::Text(msg.to_string().into()))
            .expect("send subscribe");
    }

    /// Reads until a `messageData` frame arrives (opcode 1: subscription id
    /// u32 LE, log time u64 LE, payload).
    pub fn next_message(&mut self) -> LiveMessage {
        loop {
            let msg = self.ws.read().expect("a message from the live server");
            match msg {
                tungstenite::Message::Binary(b) if b.first() == Some(&1) && b.len() >= 13 => {
                    let sub = u32::from_le_bytes(b[1..5].try_into().expect("4 bytes"));
                    let t = u64::from_le_bytes(b[5..13].try_into().expect("8 bytes"));
                    return LiveMessage {
                        subscription: sub,
                        log_time: t,
                        payload: b[13..].to_vec(),
                    };
                }
                tungstenite::Message::Text(t) => {
                    let v: Value = serde_json::from_str(t.as_str()).expect("JSON from the server");
                    if v["op"] == "advertise" {
                        for ch in v["channels"].as_array().expect("channels") {
                            self.channels
                                .insert(ch["id"].as_u64().expect("a channel id"), ch.clone());
                        }
                    }
                }
                _ => {}
            }
        }
    }
}
