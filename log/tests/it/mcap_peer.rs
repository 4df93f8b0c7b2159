//! Peer check: the reference `mcap` Python library reads our recordings
//! (`tests/peers/mcap_check.py`, run with the project's `.venv`).
//!
//! Needs `.venv` with `pip install mcap` at the workspace root (or the
//! interpreter in `SRX_PYTHON`). Without one the test says so and passes,
//! unless `SRX_REQUIRE_PEERS` is set (the test script sets it), then it fails.

use std::path::PathBuf;

use srx_log::mcap::{FrameDir, McapWriter, McapWriterOptions};
use srx_protocol::frame::{Frame, Timestamp};
use srx_testkit_io::peers;

#[test]
fn python_mcap_reads_our_file() {
    let Some(py) = peers::python() else {
        return;
    };
    let path = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("peer.mcap");
    let mut w = McapWriter::create(&path, McapWriterOptions::default()).expect("create");
    let state = w
        .add_json_channel(
            "/controller/state",
            "srx.ControllerState",
            r#"{"type":"object","properties":{"v":{"type":"number"}}}"#,
        )
        .expect("channel");
    for i in 0..3000u64 {
        let t = Timestamp(i * 1_000_000);
        let f = Frame::new((i % 0x800) as u32, &i.to_le_bytes()).expect("frame");
        w.write_frame(t, &f, Some(if i % 2 == 0 { FrameDir::Rx } else { FrameDir::Tx }))
            .expect("frame");
        if i % 3 == 0 {
            w.write_json(state, t, format!("{{\"v\":{i}}}").as_bytes())
                .expect("state");
        }
        if i % 700 == 0 {
            w.flush().expect("flush");
        }
    }
    let stats = w.finish().expect("finish");
    assert!(stats.chunks > 3);

    let stdout = peers::mcap_check(
        &py,
        &path,
        &["/can/raw=3000", "/controller/state=1000"],
        &["/can/raw=srx.CanFrame"],
    );
    assert!(stdout.contains("\"/can/raw\": 3000"), "{stdout}");
}
