//! Peer check: the reference `mcap` Python library reads a recorder's
//! `run.mcap` (`tests/peers/mcap_check.py` in the project's `.venv`). Without
//! a `.venv` the test says so and passes, unless `SRX_REQUIRE_PEERS` is set.

use std::path::{Path, PathBuf};
use std::process::Command;

use srx_controller::record::{FrameDir, MCAP_FILE, Recorder, RecorderConfig, StateRecord};
use srx_driver::frame::Timestamp;
use srx_driver::messages::JointState;

fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SRX_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    venv.exists().then_some(venv)
}

#[test]
fn python_mcap_reads_a_recorded_run() {
    let Some(py) = python() else {
        assert!(
            std::env::var_os("SRX_REQUIRE_PEERS").is_none(),
            "no .venv at the workspace root: python3 -m venv .venv && .venv/bin/pip install mcap"
        );
        eprintln!("skipped: no .venv with the mcap library at the workspace root");
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("rec-peer");
    let _ = std::fs::remove_dir_all(&dir);
    let rec = Recorder::start(RecorderConfig::new(&dir)).expect("start");
    let h = rec.handle();
    for i in 0..500u64 {
        let t = Timestamp(i * 1_000_000);
        let mut js = JointState::new(0.001 * i as f64, 0.2).expect("joint state");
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
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/peers/mcap_check.py");
    let out = Command::new(&py)
        .arg(&script)
        .arg(dir.join(MCAP_FILE))
        .args(["--expect", "/can/raw=500", "--expect", "/can/decoded/JointState=500"])
        .args(["--expect", "/controller/state=500"])
        .args([
            "--schema",
            "/can/raw=srx.CanFrame",
            "--schema",
            "/controller/state=srx.ControllerState",
        ])
        .output()
        .expect("run the python peer");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "mcap_check.py failed:\n{stdout}\n{stderr}");
}
