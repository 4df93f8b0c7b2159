//! The recorder live: a Foxglove WebSocket client that connects while the
//! recorder runs gets `serverInfo`, an `advertise` of the channels
//! `run.mcap` gets (the state, the statistics, the scene, the raw CAN
//! frames), and, once subscribed, the same JSON the file gets.

use serde_json::Value;
use srx_controller::record::scene::SCENE_TOPICS;
use srx_controller::record::{MCAP_FILE, Recorder, RecorderConfig, SafetyState, SceneConfig, StateRecord};
use srx_driver::frame::Timestamp;
use srx_testkit::Experiment;
use srx_testkit::foxglove::{LiveClient, read_checked};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[test]
fn a_client_connecting_during_a_recording_sees_every_channel_and_the_state_messages() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("record-live");
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = Experiment::Setpoint.controller_config();
    let law = cfg.law().expect("the shipped law");
    let mut rc = RecorderConfig::new(&dir);
    rc.scene = Some(SceneConfig::of_run(&cfg, law.params(), None));
    rc.live = Some("127.0.0.1:0".parse().expect("an address"));
    rc.epoch = Timestamp(1_700_000_000_000_000_000);
    let rec = Recorder::start(rc).expect("start");
    let addr = rec.live_addr().expect("a live address");
    assert_ne!(addr.port(), 0, "the port the server got");

    // The loop's side: a state every millisecond until the client has what
    // it needs (how many go by before it subscribes does not matter).
    let h = rec.handle();
    let stop = Arc::new(AtomicBool::new(false));
    let sender = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let mut k = 0u64;
            while !stop.load(Ordering::Acquire) {
                h.state(&StateRecord {
                    t: Timestamp(k * 2_000_000),
                    cycle: k,
                    q: [1.7, 1.8],
                    x_d: [-0.4, 0.2],
                    safety: SafetyState::Enabled,
                    ..StateRecord::default()
                });
                k += 1;
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            k
        })
    };

    // A client of the protocol's old name only (Lichtblick, older Foxglove
    // Studio) is taken too, and told the name it asked for.
    let (mut old, old_protocol, old_info) = LiveClient::connect_offering(addr, "foxglove.websocket.v1");
    assert_eq!(old_protocol, "foxglove.websocket.v1");
    assert_eq!(old_info["op"], "serverInfo");
    old.next_json("advertise");
    assert!(old.channel("/controller/state").is_some(), "{:#?}", old.channels);
    drop(old);

    let (mut client, protocol, info) = LiveClient::connect(addr);
    // The Foxglove WebSocket protocol by its current name (the foxglove
    // crate's; foxglove.websocket.v1 is its old name for the same messages).
    assert_eq!(protocol, "foxglove.sdk.v1");
    assert_eq!(info["op"], "serverInfo");
    assert_eq!(info["name"], "srx-controller");
    client.next_json("advertise");
    for topic in ["/controller/state", "/controller/stats", "/can/raw"]
        .into_iter()
        .chain(SCENE_TOPICS.map(|(t, _)| t))
    {
        let Some(id) = client.channel(topic) else {
            panic!("{topic} not advertised: {:#?}", client.channels)
        };
        let ch = &client.channels[&id];
        assert_eq!(ch["encoding"], "json", "{topic}");
        assert_eq!(ch["schemaEncoding"], "jsonschema", "{topic}");
    }
    let state = client.channel("/controller/state").expect("advertised");
    assert_eq!(client.channels[&state]["schemaName"], "srx.ControllerState");
    let tf = client.channel("/tf").expect("advertised");
    client.subscribe(7, state);
    client.subscribe(8, tf);
    let mut got_state = None;
    let mut got_tf = None;
    while got_state.is_none() || got_tf.is_none() {
        let m = client.next_message();
        let v: Value = serde_json::from_slice(&m.payload).expect("a JSON payload");
        match m.subscription {
            7 => got_state = Some((m.log_time, v)),
            8 => got_tf = Some(v),
            other => panic!("a message on subscription {other}"),
        }
    }
    stop.store(true, Ordering::Release);
    let sent = sender.join().expect("the sender");
    let summary = rec.finish().expect("finish");
    let live = summary.live.expect("live counts");
    assert!(live.sent >= 2, "{live:?}");

    // The state decodes as the state layout; its log time is the epoch plus
    // its t, which stays the record's own time.
    let (log_time, v) = got_state.expect("a state");
    assert_eq!(v["safety"], "enabled");
    assert!(v["region"].is_string() && v["x_valid"].is_boolean(), "{v}");
    let cycle = v["cycle"].as_u64().expect("cycle");
    assert!(cycle < sent);
    assert_eq!(log_time, 1_700_000_000_000_000_000 + cycle * 2_000_000);
    assert_eq!((v["t"].as_f64().expect("t") * 1e9).round() as u64, cycle * 2_000_000);
    assert_eq!(got_tf.expect("a transform")["transforms"][0]["child_frame_id"], "link1");
    // And it is the JSON the file got for that cycle.
    let topics = read_checked(&dir.join(MCAP_FILE));
    let in_file = topics["/controller/state"]
        .1
        .iter()
        .find(|(t, _)| t.as_nanos() == log_time)
        .expect("the same cycle in run.mcap");
    assert_eq!(serde_json::from_str::<Value>(&in_file.1).expect("json"), v);
}
