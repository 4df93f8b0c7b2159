//! A demo recording as Foxglove reads it: every channel follows the rules of
//! Foxglove's JSON-schema parser, the scene channels are there in Foxglove's
//! own schemas, the shipped layout (`docs/foxglove-layout.json`) names only
//! topics and fields the recording has, and the logs carry wall-clock time
//! (start + k T) while the state's `t` stays the experiment time k T.

use crate::support::{shipped, shortened};
use serde_json::Value;
use srx_app::demo::{self, Progress};
use srx_controller::record::scene::SCENE_TOPICS;
use srx_driver::log::candump::CandumpReader;
use srx_testkit::foxglove::{Topics, read_checked};
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

/// Run `name` for 2 s into a fresh folder; the wall clock before and after.
fn record(name: &str) -> (PathBuf, u64, u64) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("foxglove-scene-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    let before = now_ns();
    demo::run_experiment(&shortened(shipped(name), 2.0), &dir, 1, Arc::new(Progress::default())).unwrap();
    (dir, before, now_ns())
}

/// `/topic.field[i]` of a layout's message path: the topic and the field.
fn split_path(path: &str) -> (&str, &str) {
    let dot = path.find('.').unwrap_or(path.len());
    let field = path.get(dot + 1..).unwrap_or("");
    let field = field.split('[').next().unwrap_or(field);
    (&path[..dot], field)
}

/// Every problem of the shipped layout against a recording's topics.
fn layout_problems(layout: &Value, topics: &Topics) -> Vec<String> {
    let mut out = Vec::new();
    let mut paths = Vec::new();
    let mut topic_refs = Vec::new();
    let configs = layout["configById"].as_object().expect("configById");
    for (id, c) in configs {
        if id.starts_with("Plot!") {
            for p in c["paths"].as_array().expect("paths") {
                paths.push(p["value"].as_str().expect("a path").to_owned());
            }
            if let Some(x) = c.get("xAxisPath") {
                paths.push(x["value"].as_str().expect("a path").to_owned());
            }
        } else if id.starts_with("3D!") {
            topic_refs.extend(c["topics"].as_object().expect("topics").keys().cloned());
        } else if id.starts_with("RosOut!") {
            topic_refs.push(c["topicToRender"].as_str().expect("topicToRender").to_owned());
        } else {
            out.push(format!("{id}: a panel this test does not know"));
        }
    }
    for t in &topic_refs {
        if !topics.contains_key(t) {
            out.push(format!("{t}: not in the recording"));
        }
    }
    for p in &paths {
        let (topic, field) = split_path(p);
        match topics.get(topic) {
            None => out.push(format!("{p}: topic {topic} not in the recording")),
            Some(((_, schema), _)) => {
                let s: Value = serde_json::from_str(schema).expect("schema json");
                if s["properties"].get(field).is_none() {
                    out.push(format!("{p}: {topic}'s schema has no field {field}"));
                }
            }
        }
    }
    // Every panel the layout tree names has a config, and every config is shown.
    fn leaves(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::String(s) => out.push(s.clone()),
            Value::Object(o) => {
                if let Some(f) = o.get("first") {
                    leaves(f, out);
                }
                if let Some(s) = o.get("second") {
                    leaves(s, out);
                }
            }
            _ => {}
        }
    }
    let mut shown = Vec::new();
    leaves(&layout["layout"], &mut shown);
    shown.sort();
    let mut ids: Vec<String> = configs.keys().cloned().collect();
    ids.sort();
    if shown != ids {
        out.push(format!("panels shown {shown:?} != panels configured {ids:?}"));
    }
    out
}

#[test]
fn a_demo_recording_passes_foxglove_rules_and_the_shipped_layout_shows_it() {
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/foxglove-layout.json")).unwrap(),
    )
    .unwrap();
    for name in ["visual-tracking", "setpoint"] {
        let (dir, before, after) = record(name);
        let topics = read_checked(&dir.join("run.mcap"));
        for (topic, schema) in SCENE_TOPICS {
            let ((got, _), msgs) = topics.get(topic).unwrap_or_else(|| panic!("{name}: no {topic}"));
            assert_eq!(got, schema, "{name}: {topic}");
            assert!(!msgs.is_empty(), "{name}: {topic} is empty");
        }
        let problems = layout_problems(&layout, &topics);
        assert!(problems.is_empty(), "{name}: {problems:#?}");

        // Wall-clock log times: cycle k at start + k T, with the state's own
        // t = k T (2 ms) untouched.
        let states = &topics["/controller/state"].1;
        let start = states[0].0.as_nanos();
        assert!(
            (before..=after).contains(&start),
            "{name}: start {start} not in [{before}, {after}]"
        );
        for (lt, json) in states.iter().step_by(97) {
            let v: Value = serde_json::from_str(json).unwrap();
            let t_ns = (v["t"].as_f64().unwrap() * 1e9).round() as u64;
            assert_eq!(t_ns, v["cycle"].as_u64().unwrap() * 2_000_000, "{name}: {v}");
            assert_eq!(lt.as_nanos() - start, t_ns, "{name}: log time of cycle {}", v["cycle"]);
        }
        // bus.log: the same wall-clock stamps.
        let mut r = CandumpReader::new(BufReader::new(std::fs::File::open(dir.join("bus.log")).unwrap()));
        let first = r.next_record().unwrap().unwrap();
        assert!(
            (before..=after).contains(&first.t.as_nanos()),
            "{name}: bus.log starts at {:?}",
            first.t
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn demo_live_streams_the_recorded_channels_to_a_foxglove_client_during_the_run() {
    use std::io::BufRead;
    use std::process::{Command, Stdio};
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("foxglove-live-demo");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // Paced: wall-clock pace, so the run lasts its 6 s while the client
    // connects (lockstep may be over before a client is there).
    let exp = shortened(shipped("setpoint"), 6.0);
    let file = dir.join("setpoint.toml");
    std::fs::write(&file, exp.text).unwrap();
    let before = now_ns();
    let mut child = Command::new(env!("CARGO_BIN_EXE_srx-controller"))
        .args(["demo", "--clock", "paced", "--live", "127.0.0.1:0", "--experiment"])
        .arg(&file)
        .arg("--out")
        .arg(dir.join("out"))
        .env("RUST_LOG", "info")
        .env("NO_COLOR", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        let mut lines = Vec::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(i) = line.find("ws://") {
                let addr: String = line[i + 5..]
                    .chars()
                    .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == ':')
                    .collect();
                let _ = tx.send(addr);
            }
            lines.push(line);
        }
        lines
    });
    let addr: std::net::SocketAddr = rx.recv().expect("the demo says where it serves live").parse().unwrap();
    let (mut client, protocol, info) = srx_testkit::foxglove::LiveClient::connect(addr);
    assert_eq!(protocol, "foxglove.sdk.v1");
    assert_eq!(info["op"], "serverInfo");
    client.next_json("advertise");
    for (topic, _) in SCENE_TOPICS {
        assert!(client.channel(topic).is_some(), "{topic}: {:#?}", client.channels);
    }
    let state = client
        .channel("/controller/state")
        .expect("/controller/state advertised");
    client.subscribe(1, state);
    let m = client.next_message();
    let v: Value = serde_json::from_slice(&m.payload).unwrap();
    assert!(
        v["t"].is_number() && v["cycle"].is_u64() && v["safety"].is_string(),
        "{v}"
    );
    // Its log time is wall-clock: within the run.
    let now = now_ns();
    assert!(
        (before..=now).contains(&m.log_time),
        "log time {} not in [{before}, {now}]",
        m.log_time
    );
    drop(client);
    let out = child.wait_with_output().unwrap();
    let lines = reader.join().unwrap();
    assert!(out.status.success(), "{lines:#?}");
    assert!(lines.iter().any(|l| l.contains("live_dropped")), "{lines:#?}");
    let _ = std::fs::remove_dir_all(&dir);
}
