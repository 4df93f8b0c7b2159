//! Replaying the logs people have: a demo's `bus.log` written by python-can
//! (the tool people convert logs with) as Vector ASC and BLF, PEAK TRC, its
//! CSV and ASAM MDF4 (python-can's MF4 writer, asammdf underneath) replays in
//! `srx-controller replay` exactly as the original does: every cycle
//! compared, torque deviation 0, the same summary. Each file is also read by
//! the one log reader with the original's frames.
//!
//! Needs the project's `.venv` with python-can and asammdf (or
//! `SRX_PYTHON`); without one the test says so and passes, unless
//! `SRX_REQUIRE_PEERS` is set. python-can writes ASC dates in local time, so
//! it runs with `TZ=UTC`.

use crate::support::{shipped, shortened};
use srx_app::demo::{self, Progress};
use srx_app::replay::{self, ReplayOptions};
use srx_driver::log::read::LogReader;
use srx_testkit::peers;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

/// (id, data) of every frame the reader gives, in order.
fn frames(path: &Path) -> Vec<(u32, Vec<u8>)> {
    let mut r = LogReader::open_file(path, false).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut v = Vec::new();
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        v.push((rec.frame.id, rec.frame.data().to_vec()));
    }
    v
}

#[test]
fn logs_python_can_writes_in_every_format_replay_exactly() {
    let Some(py) = peers::python() else { return };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("replay-peer-logs");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let exp = shortened(shipped("setpoint"), 1.5);
    let summary = demo::run_experiment(&exp, &dir.join("run"), 1, Arc::new(Progress::default())).unwrap();
    let file = dir.join("exp.toml");
    std::fs::write(&file, exp.text).unwrap();
    let log = dir.join("run/bus.log");
    let original = frames(&log);
    assert!(summary.cycles > 700, "{} cycles", summary.cycles);

    for ext in ["asc", "blf", "trc", "csv", "mf4"] {
        let peer = dir.join(format!("bus.{ext}"));
        let o = Command::new(&py)
            .env("TZ", "UTC")
            .args(["-m", "can.logconvert"])
            .arg(&log)
            .arg(&peer)
            .output()
            .expect("run python-can's logconvert");
        assert!(
            o.status.success(),
            "python -m can.logconvert bus.log bus.{ext}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        // The reader gives the log's frames back, in order.
        assert!(frames(&peer) == original, "bus.{ext}: the frames differ from bus.log's");
        // The replay reproduces the run from it.
        let opts = ReplayOptions {
            out: Some(dir.join(format!("replay-{ext}"))),
            ..ReplayOptions::new(&peer, &file)
        };
        let r = replay::replay(&opts).unwrap_or_else(|e| panic!("replay bus.{ext}: {e}"));
        assert!(r.passed(), "bus.{ext}: {r}");
        assert_eq!(r.comparison.max_deviation_nm(), 0.0, "bus.{ext}: {r}");
        assert_eq!(r.comparison.enable_mismatches, 0, "bus.{ext}: {r}");
        assert_eq!(r.cycles_logged, summary.cycles, "bus.{ext}: {r}");
        assert_eq!(r.comparison.cycles_compared, summary.cycles, "bus.{ext}: {r}");
        assert_eq!(r.cycles_not_replayed, 0, "bus.{ext}: {r}");
        let s = r.summary.as_ref().unwrap();
        assert_eq!(s.max_torque_nm, summary.max_torque_nm, "bus.{ext}");
        assert_eq!(s.final_error, summary.final_error, "bus.{ext}");
    }
}
