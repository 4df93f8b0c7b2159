//! The recorder: what the loop hands it is what the files hold, a full queue
//! drops and counts instead of blocking, and the files read back.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use srx_controller::record::{
    CANDUMP_FILE, FrameDir, MCAP_FILE, Record, RecordError, Recorder, RecorderConfig, Region, STATE_TOPIC, STATS_TOPIC,
    SafetyState, StateObserver, StateRecord, StatsRecord,
};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::mcap::{CAN_RAW_TOPIC, McapFrameReader, McapMessage, McapReader, ReadEnd};

/// A [`StateObserver`] that keeps the region of every state it sees.
#[derive(Debug, Default)]
struct Regions(Vec<Region>);

impl StateObserver for Regions {
    fn observe(&mut self, state: &StateRecord) {
        self.0.push(state.region);
    }
}

fn run_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn state(i: u64) -> StateRecord {
    let t = i as f64 * 1e-3;
    StateRecord {
        t: Timestamp(i * 1_000_000),
        cycle: i,
        q: [0.3 + t, 1.0],
        x: [-1.0 + t.sin(), 1.0 + t.cos()],
        x_valid: i % 7 != 0,
        x_d: [-1.0, 1.0],
        f: if i < 500 { 0.5 } else { -0.5 },
        v: 1.0 / (1.0 + t),
        theta_hat: [0.1, 0.2, f64::NAN],
        region: if i < 500 { Region::Human } else { Region::Robot },
        safety: SafetyState::Enabled,
        ..StateRecord::default()
    }
}

fn frame(i: u64) -> Frame {
    Frame::new((0x100 + i % 0x80) as u32, &i.to_le_bytes()[..(i % 9) as usize]).expect("frame")
}

/// Every message on `topic` in the `run.mcap` of `dir`.
fn messages_on(dir: &Path, topic: &str) -> Vec<McapMessage> {
    McapReader::open(dir.join(MCAP_FILE))
        .expect("open")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == topic)
        .collect()
}

fn topic_counts(path: &Path) -> (HashMap<String, usize>, Option<ReadEnd>) {
    let mut r = McapReader::open(path).expect("open");
    let mut counts = HashMap::new();
    for m in r.by_ref() {
        let m = m.expect("message");
        let _: serde_json::Value = serde_json::from_slice(&m.data).expect("every message is JSON");
        *counts.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    (counts, r.end())
}

#[test]
fn records_in_are_messages_out() {
    let dir = run_dir("rec-in-out");
    let mut cfg = RecorderConfig::new(&dir);
    cfg.iface = "vcan0".into();
    cfg.observer = Some(Box::new(Regions::default()));
    let rec = Recorder::start(cfg).expect("start");
    let h = rec.handle();
    let mut sent = Vec::new();
    for i in 0..1000u64 {
        let t = Timestamp(i * 1_000_000);
        let (f_rx, f_tx) = (frame(i), frame(i + 1));
        assert!(h.frame(t, &f_rx, FrameDir::Rx));
        assert!(h.frame(t, &f_tx, FrameDir::Tx));
        sent.push((t, f_rx));
        sent.push((t, f_tx));
        assert!(h.state(&state(i)));
        if i % 100 == 0 {
            assert!(h.stats(&StatsRecord {
                t,
                cycles: i,
                ..StatsRecord::default()
            }));
        }
    }
    let mut summary = rec.finish().expect("finish");
    assert_eq!(summary.frames, 2000);
    assert_eq!(summary.states, 1000);
    assert_eq!(summary.stats, 10);
    assert_eq!(summary.dropped, 0);
    assert_eq!(summary.candump_lines, 2000);
    assert_eq!(summary.files.len(), 2);
    let observer: Box<dyn std::any::Any> = summary.observer.take().expect("the observer comes back");
    let seen = observer.downcast::<Regions>().expect("a Regions");
    assert_eq!(seen.0.len(), 1000, "the observer sees every state record");
    assert_eq!(seen.0.iter().position(|&r| r != seen.0[0]), Some(500), "in order");

    let (counts, end) = topic_counts(&dir.join(MCAP_FILE));
    assert_eq!(end, Some(ReadEnd::Complete));
    assert_eq!(counts[CAN_RAW_TOPIC], 2000);
    assert_eq!(counts[STATE_TOPIC], 1000);
    // The loop's 10 and at least the recorder's closing one.
    assert!(counts[STATS_TOPIC] > 10, "{counts:?}");

    let back: Vec<_> = McapFrameReader::open(dir.join(MCAP_FILE))
        .expect("open")
        .collect::<Result<_, _>>()
        .expect("frames");
    assert_eq!(back, sent);

    let log = std::fs::read_to_string(dir.join(CANDUMP_FILE)).expect("bus.log");
    let lines: Vec<&str> = log.lines().collect();
    assert_eq!(lines.len(), 2000);
    assert_eq!(lines[0], "(0000000000.000000) vcan0 100#");
    assert_eq!(lines[3], "(0000000000.001000) vcan0 102#0200");
}

#[test]
fn a_state_is_written_as_json_foxglove_can_plot() {
    let dir = run_dir("rec-state-json");
    let rec = Recorder::start(RecorderConfig::new(&dir)).expect("start");
    rec.handle().state(&state(3));
    rec.finish().expect("finish");
    let m = messages_on(&dir, STATE_TOPIC)
        .into_iter()
        .next()
        .expect("a state message");
    let v: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
    assert_eq!(v["cycle"], 3);
    assert_eq!(v["region"], "human");
    assert_eq!(v["safety"], "enabled");
    assert_eq!(v["x_d"], serde_json::json!([-1.0, 1.0]));
    assert!(v["e"][0].is_number());
    // NaN cannot be JSON: a vector with a NaN component is an absent field.
    assert!(v.get("theta_hat").is_none(), "{v}");
    assert_eq!(m.log_time, Timestamp(3_000_000));
}

#[test]
fn a_full_queue_drops_and_counts_and_never_blocks() {
    let dir = run_dir("rec-full");
    let mut cfg = RecorderConfig::new(&dir);
    cfg.queue_capacity = 4;
    // A writer that looks at the queue rarely: the queue fills at once.
    cfg.poll_interval = Duration::from_millis(300);
    let rec = Recorder::start(cfg).expect("start");
    let h = rec.handle();
    let mut accepted = 0u64;
    for i in 0..1000u64 {
        if h.record(Record::Frame {
            t: Timestamp(i),
            frame: frame(i),
            dir: FrameDir::Rx,
        }) {
            accepted += 1;
        }
    }
    assert!(h.dropped() > 0, "1000 records into a queue of 4");
    assert_eq!(accepted + h.dropped(), 1000);
    let summary = rec.finish().expect("finish");
    assert_eq!(summary.frames, accepted);
    assert_eq!(summary.dropped, 1000 - accepted);
    let n = McapFrameReader::open(dir.join(MCAP_FILE)).expect("open").count();
    assert_eq!(n as u64, accepted);
    // After finish the queue is closed: records are counted as dropped.
    assert!(!h.frame(Timestamp(0), &frame(0), FrameDir::Tx));
    assert_eq!(h.dropped(), 1000 - accepted + 1);
}

#[test]
fn dropping_the_recorder_finishes_the_files() {
    let dir = run_dir("rec-drop");
    {
        let rec = Recorder::start(RecorderConfig::new(&dir)).expect("start");
        for i in 0..100 {
            rec.handle().frame(Timestamp(i), &frame(i), FrameDir::Rx);
        }
    }
    let mut r = McapFrameReader::open(dir.join(MCAP_FILE)).expect("open");
    assert_eq!(r.by_ref().count(), 100);
    assert_eq!(r.end(), Some(ReadEnd::Complete));
}

#[test]
fn a_running_recording_is_readable_up_to_its_last_flush() {
    // What a crash leaves: the files as they are while the run goes on.
    let dir = run_dir("rec-live");
    let mut cfg = RecorderConfig::new(&dir);
    cfg.flush_interval = Duration::ZERO;
    let rec = Recorder::start(cfg).expect("start");
    for i in 0..500 {
        rec.handle().frame(Timestamp(i * 1000), &frame(i), FrameDir::Rx);
    }
    // Wait (bounded) until the writer has flushed everything: not a timing
    // assertion, the check below is on content.
    let mut seen = 0;
    for _ in 0..500 {
        let mut r = McapFrameReader::open(dir.join(MCAP_FILE)).expect("open");
        seen = r.by_ref().filter(Result::is_ok).count();
        if seen == 500 {
            assert!(matches!(r.end(), Some(ReadEnd::Truncated { .. })));
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(seen, 500, "an unfinished run.mcap holds every flushed frame");
    let lines = std::fs::read_to_string(dir.join(CANDUMP_FILE))
        .expect("log")
        .lines()
        .count();
    assert_eq!(lines, 500);
    rec.finish().expect("finish");
}

#[test]
fn an_unwritable_directory_is_an_error_naming_it() {
    let file = run_dir("rec-not-a-dir");
    std::fs::write(&file, b"x").expect("file");
    let err = Recorder::start(RecorderConfig::new(file.join("sub")))
        .err()
        .expect("error");
    assert!(matches!(err, RecordError::Dir { .. }), "{err}");
    assert!(err.to_string().contains("rec-not-a-dir"), "{err}");
}

#[test]
fn frames_the_dbc_knows_get_decoded_channels() {
    use srx_driver::messages::JointState;
    let dir = run_dir("rec-decoded");
    let rec = Recorder::start(RecorderConfig::new(&dir)).expect("start");
    let h = rec.handle();
    for i in 0..20u64 {
        let mut js = JointState::new(0.5, -0.25, 1.0).expect("joint state");
        js.seal(i);
        h.frame(Timestamp(i * 1_000_000), &js.to_frame(), FrameDir::Rx);
    }
    let status = srx_testkit::frames::ecu_status(srx_controller::wire::EcuState::Ready, 0, 1);
    h.frame(Timestamp(5), &status, FrameDir::Rx);
    // An id the DBC does not define stays raw only.
    h.frame(Timestamp(0), &frame(3), FrameDir::Rx);
    let summary = rec.finish().expect("finish");
    assert_eq!(summary.decoded, 21);
    let msgs = messages_on(&dir, "/can/decoded/JointState");
    assert_eq!(msgs.len(), 20);
    let v: serde_json::Value = serde_json::from_slice(&msgs[0].data).expect("json");
    assert_eq!(v["Q1"], 0.5);
    assert_eq!(v["Q2"], -0.25);
    assert_eq!(v["AliveCounter"], 0);
    let st = messages_on(&dir, "/can/decoded/EcuStatus");
    assert_eq!(st.len(), 1);
    let v: serde_json::Value = serde_json::from_slice(&st[0].data).expect("json");
    assert!(v["State"].is_number());
    assert!(
        v["State_label"].is_string(),
        "value-table signals carry their label: {v}"
    );
    let schema = msgs[0].channel.schema.as_ref().expect("schema");
    assert_eq!(schema.name, "srx.decoded.JointState");
    let s: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema json");
    assert!(
        s["properties"]["Q1"]["description"]
            .as_str()
            .unwrap_or("")
            .contains("rad")
    );
}
