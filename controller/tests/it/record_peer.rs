//! Peer check: the reference `mcap` Python library reads a recorder's
//! `run.mcap` (`tests/peers/mcap_check.py` in the project's `.venv`). Without
//! a `.venv` the test says so and passes, unless `SRX_REQUIRE_PEERS` is set.

use std::path::PathBuf;

use srx_controller::record::{FrameDir, MCAP_FILE, Recorder, RecorderConfig, StateRecord};
use srx_driver::frame::Timestamp;
use srx_driver::messages::JointState;
use srx_testkit::peers;

#[test]
fn python_mcap_reads_a_recorded_run() {
    let Some(py) = peers::python() else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("rec-peer");
    let _ = std::fs::remove_dir_all(&dir);
    let rec = Recorder::start(RecorderConfig::new(&dir)).expect("start");
    let h = rec.handle();
    for i in 0..500u64 {
        let t = Timestamp(i * 1_000_000);
        let mut js = JointState::new(0.001 * i as f64, 0.2, 0.0).expect("joint state");
        js.seal(i);
        h.frame(t, &js.to_frame(), FrameDir::Rx);
        h.state(&StateRecord {
            t,
            cycle: i,
            f: f64::NAN,
            ..StateRecord::default()
        });
    }
    let summary = rec.finish().expect("finish");
    assert_eq!(summary.dropped, 0);
    peers::mcap_check(
        &py,
        &dir.join(MCAP_FILE),
        &["/can/raw=500", "/can/decoded/JointState=500", "/controller/state=500"],
        &["/can/raw=srx.CanFrame", "/controller/state=srx.ControllerState"],
    );
}
