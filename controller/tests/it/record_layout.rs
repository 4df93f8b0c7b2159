//! The layout of what the recorder and `srxcan convert` write: every schema
//! follows the rules of Foxglove's JSON-schema parser
//! ([`srx_testkit::foxglove`]), no message has a `null`, a frame decoded by
//! the recorder is the same JSON, on the same topic with the same schema, as
//! that frame converted from the recording's `bus.log` by the converter
//! `srxcan convert` runs, and the scene channels carry Foxglove's own schemas
//! with an arm that is where the kinematics put it.

use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;

use serde_json::Value;
use srx_controller::record::scene::{self, SCENE_TOPICS};
use srx_controller::record::{
    CANDUMP_FILE, FrameDir, MCAP_FILE, Recorder, RecorderConfig, Region, SafetyState, SceneConfig, StateRecord,
    StatsRecord,
};
use srx_driver::convert::Converter;
use srx_driver::dbc::Database;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::CandumpReader;
use srx_driver::log::mcap::{McapWriter, McapWriterOptions};
use srx_testkit::Experiment;
use srx_testkit::foxglove::{Topics, nulls, read_checked, schema_problems};

fn run_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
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
    schema_problems(&bad, "bad", &mut problems);
    assert_eq!(problems.len(), 7, "{problems:#?}");
    assert!(problems.iter().all(|p| !p.starts_with("bad.ok")), "{problems:#?}");
    let mut found = Vec::new();
    nulls(&serde_json::json!({"a": [1, null], "b": {"c": null}}), "m", &mut found);
    assert_eq!(found, ["m.a[1]", "m.b.c"]);
}

/// The ids of the entities of a scene message (JSON).
fn entity_ids(message: &str) -> Vec<String> {
    let v: Value = serde_json::from_str(message).expect("json");
    v["entities"]
        .as_array()
        .expect("entities")
        .iter()
        .map(|e| e["id"].as_str().expect("id").to_string())
        .collect()
}

/// The scene of a shipped experiment, as the demo and `run` configure it.
fn scene_of(exp: Experiment) -> SceneConfig {
    let cfg = exp.controller_config();
    let law = cfg.law().expect("the shipped law");
    SceneConfig::of_run(&cfg, law.params(), None)
}

#[test]
fn the_scene_channels_have_foxglove_schemas_and_show_the_arm_where_it_is() {
    for (exp, tag) in [
        (Experiment::VisualTracking, "scene-vt"),
        (Experiment::Setpoint, "scene-sp"),
    ] {
        let dir = run_dir(tag);
        let scene = scene_of(exp);
        let kin = scene.kinematics;
        let mut cfg = RecorderConfig::new(&dir);
        cfg.scene = Some(scene);
        let rec = Recorder::start(cfg).expect("start");
        let h = rec.handle();
        // 2 s at 500 Hz: the arm turning, the safety state going through
        // arming and enabled, a region change, and one fault at the end.
        let n = 1000u64;
        for k in 0..n {
            let t = k as f64 * 0.002;
            let safety = match k {
                0 => SafetyState::Disabled,
                1 => SafetyState::Arming,
                k if k == n - 1 => SafetyState::Faulted,
                _ => SafetyState::Enabled,
            };
            h.state(&StateRecord {
                t: Timestamp(k * 2_000_000),
                cycle: k,
                q: [1.0 + 0.3 * t, 1.5 - 0.2 * t],
                x: [0.1, 0.2],
                x_valid: k % 2 == 0,
                x_d: [-1.0 + (0.4 * t).sin(), 1.0 + (0.4 * t).cos()],
                region: if k < 500 { Region::Human } else { Region::Robot },
                safety,
                fault: (k == n - 1).then_some(srx_controller::safety::Fault::JointLimit {
                    joint: 1,
                    q: 2.7,
                    min: -2.6,
                    max: 2.6,
                }),
                ..StateRecord::default()
            });
        }
        rec.finish().expect("finish");
        let topics = read_checked(&dir.join(MCAP_FILE));
        for (topic, name) in SCENE_TOPICS {
            let ((schema, _), msgs) = topics.get(topic).unwrap_or_else(|| panic!("{tag}: no {topic}"));
            assert_eq!(schema, name, "{tag}: {topic}");
            assert!(!msgs.is_empty(), "{tag}: {topic} has no messages");
        }
        // A transform per state; composed, they put the end effector at r(q) (1).
        let tf = &topics[scene::TF_TOPIC].1;
        assert_eq!(tf.len(), n as usize, "{tag}");
        let (t, json) = &tf[700];
        let v: Value = serde_json::from_str(json).expect("json");
        let (mut x, mut y, mut a) = (0.0, 0.0, 0.0f64);
        let mut chain = Vec::new();
        for tr in v["transforms"].as_array().expect("transforms") {
            chain.push(format!(
                "{}->{}",
                tr["parent_frame_id"].as_str().expect("parent"),
                tr["child_frame_id"].as_str().expect("child")
            ));
            let d = tr["translation"]["x"].as_f64().expect("x");
            x += d * a.cos();
            y += d * a.sin();
            a += 2.0
                * tr["rotation"]["z"]
                    .as_f64()
                    .expect("z")
                    .atan2(tr["rotation"]["w"].as_f64().expect("w"));
            assert_eq!(
                tr["timestamp"]["sec"].as_u64().expect("sec") * 1_000_000_000
                    + tr["timestamp"]["nsec"].as_u64().expect("nsec"),
                t.as_nanos()
            );
        }
        assert_eq!(chain, ["base->link1", "link1->link2", "link2->end_effector"]);
        let q = [1.0 + 0.3 * 1.4, 1.5 - 0.2 * 1.4];
        let r = kin.position(&srx_arm::Vec2::new(q[0], q[1]));
        assert!(
            (x - r[0]).abs() < 1e-9 && (y - r[1]).abs() < 1e-9,
            "{tag}: ({x}, {y}) vs {r:?}"
        );
        // The log tells the story: start, arming, enabled, region change, fault.
        let log: Vec<String> = topics[scene::LOG_TOPIC]
            .1
            .iter()
            .map(|(_, j)| {
                serde_json::from_str::<Value>(j).expect("json")["message"]
                    .as_str()
                    .expect("message")
                    .to_owned()
            })
            .collect();
        let has = |w: &str| log.iter().any(|m| m.contains(w));
        assert!(
            has("safety disabled -> arming") && has("safety arming -> enabled"),
            "{tag}: {log:#?}"
        );
        assert!(has("region human -> robot"), "{tag}: {log:#?}");
        assert!(
            has("safety enabled -> faulted") && has("fault: ") && has("joint 1"),
            "{tag}: {log:#?}"
        );
        // The regions: f = 0 (and f_h = 0 in experiment 1) round x_d.
        let ids = entity_ids(&topics[scene::REGIONS_TOPIC].1[0].1);
        match exp {
            Experiment::VisualTracking => assert_eq!(ids, ["f_zero", "f_h_zero"]),
            _ => assert_eq!(ids, ["f_zero"]),
        }
        // The field of view in experiment 1 (the law's image region), a
        // circle's trajectory there; nothing of either for the setpoint.
        let ids = entity_ids(&topics[scene::WORKSPACE_TOPIC].1[0].1);
        match exp {
            Experiment::VisualTracking => assert_eq!(ids, ["camera_fov", "desired_trajectory"]),
            _ => assert!(ids.is_empty(), "{ids:?}"),
        }
    }
}
