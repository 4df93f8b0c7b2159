//! Peer check: logs that python-can writes in other tools' formats (Vector
//! ASC and BLF, PEAK TRC, its own CSV) are named by `srxcan decode`, with the
//! conversion it suggests, and that conversion (python-can's
//! `can.logconvert` to a `.log`) gives back every frame.
//!
//! Needs the project's `.venv` with python-can (or `SRX_PYTHON`); without one
//! the test says so and passes, unless `SRX_REQUIRE_PEERS` is set.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use srx_testkit::peers;

const BIN: &str = env!("CARGO_BIN_EXE_srxcan");

fn srxcan(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run srxcan")
}

fn logconvert(py: &Path, from: &Path, to: &Path) {
    let o = Command::new(py)
        .args(["-m", "can.logconvert"])
        .arg(from)
        .arg(to)
        .output()
        .expect("run python-can's logconvert");
    assert!(
        o.status.success(),
        "python -m can.logconvert {} {}: {}",
        from.display(),
        to.display(),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn python_can_logs_in_other_formats_are_named_and_their_conversion_reads_back() {
    let Some(py) = peers::python() else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("foreign-logs");
    std::fs::create_dir_all(&dir).expect("dir");
    let log = dir.join("gen.log");
    let frames = 500;
    let o = srxcan(&["gen-log", "--frames", &frames.to_string(), log.to_str().expect("path")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (ext, name) in [
        ("asc", "Vector ASC"),
        ("blf", "Vector BLF"),
        ("trc", "PEAK PCAN TRC"),
        ("csv", "python-can CSV"),
    ] {
        let foreign = dir.join(format!("gen.{ext}"));
        logconvert(&py, &log, &foreign);
        let o = srxcan(&["decode", foreign.to_str().expect("path")]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{ext}: read as a log");
        assert!(
            err.contains(&format!("this is a {name} log")) && err.contains("can.logconvert"),
            "{ext}: {err}"
        );
        // The suggested conversion gives back every frame.
        let back = dir.join(format!("back-{ext}.log"));
        logconvert(&py, &foreign, &back);
        let o = srxcan(&["decode", back.to_str().expect("path"), "--format", "text"]);
        assert!(o.status.success(), "{ext}: {}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), frames, "{ext}");
    }
}
