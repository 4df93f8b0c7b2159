//! Peer check: logs that python-can writes in other tools' formats (Vector
//! ASC, PEAK TRC, its own CSV) are named by `srxcan decode`, with the
//! conversion it suggests, and that conversion (python-can's
//! `can.logconvert` to a `.log`) gives back every frame. Vector BLF is read
//! directly: python-can's BLF of a log reads as that log, frame for frame,
//! and python-can reads the BLF that `srxcan convert` writes as the log it
//! came from.
//!
//! Needs the project's `.venv` with python-can (or `SRX_PYTHON`); without one
//! the test says so and passes, unless `SRX_REQUIRE_PEERS` is set.

use std::path::{Path, PathBuf};

use srx_driver::log::read::LogReader;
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

/// A log of every kind of frame python-can's candump reader and BLF writer
/// both carry: 11- and 29-bit ids, remote frames with and without a DLC, CAN
/// FD with BRS and ESI up to 64 bytes, an empty frame, three interfaces.
const MIXED: &str = "\
(1765000000.000100) vcan0 123#0102
(1765000000.000200) vcan1 18FF1234#0102030405060708
(1765000000.000300) vcan0 321#R4
(1765000000.000400) vcan0 456##1000102030405060708090A0B0C0D0E0F
(1765000000.000500) vcan2 1ABCDEF0##3ABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABABAB
(1765000000.000600) vcan0 7FF#R
(1765000000.000700) vcan0 000#
(1765000000.123456) vcan1 00000001##0
";

/// The generated log (our protocol, 2000 frames) and [`MIXED`], in `dir`.
fn peer_logs(dir: &Path) -> Vec<PathBuf> {
    std::fs::create_dir_all(dir).expect("dir");
    let gen_log = dir.join("gen.log");
    let o = srxcan(&["gen-log", "--frames", "2000", gen_log.to_str().expect("path")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mixed = dir.join("mixed.log");
    std::fs::write(&mixed, MIXED).expect("write");
    vec![gen_log, mixed]
}

/// (time \[ns\], interface, frame) of every record of `path`.
fn records(path: &Path) -> Vec<(u64, String, srx_driver::frame::Frame)> {
    let mut r = LogReader::open_file(path, false).expect("open");
    let mut v = Vec::new();
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        v.push((rec.t.as_nanos(), rec.iface.to_owned(), rec.frame));
    }
    v
}

#[test]
fn python_can_blf_reads_as_the_log_it_was_written_from() {
    let Some(py) = peers::python() else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("blf-from-python-can");
    for log in peer_logs(&dir) {
        let blf = log.with_extension("blf");
        logconvert(&py, &log, &blf);
        let want = records(&log);
        let got = records(&blf);
        assert_eq!(got.len(), want.len(), "{}", blf.display());
        for (i, ((tw, iw, fw), (tg, ig, fg))) in want.iter().zip(&got).enumerate() {
            assert_eq!(fg, fw, "{} frame {i}", blf.display());
            // python-can computes BLF times in floating point: within 1 µs.
            assert!(
                tg.abs_diff(*tw) < 1000,
                "{} frame {i}: {tg} ns, want {tw} ns",
                blf.display()
            );
            // vcanN is BLF channel N+1, read back as canN.
            assert_eq!(ig, &iw[1..], "{} frame {i}", blf.display());
        }
        // And the srxcan commands take it: decode prints every frame.
        let o = srxcan(&["decode", blf.to_str().expect("path"), "--format", "text"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), want.len());
    }
}

/// python-can reads a candump log and a BLF file and compares their messages
/// field by field; prints `ok N` or the first differences and fails.
const PY_COMPARE: &str = r#"
import sys, can
log, blf = sys.argv[1], sys.argv[2]
want = list(can.CanutilsLogReader(log))
got = list(can.BLFReader(blf))
bad = []
if len(got) != len(want):
    bad.append(f"{len(got)} messages in the BLF, {len(want)} in the log")
for i, (w, g) in enumerate(zip(want, got)):
    ch = int(w.channel.lstrip("vcan"))
    fields = ["arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "is_fd",
              "bitrate_switch", "error_state_indicator", "dlc", "is_rx"]
    for f in fields:
        if getattr(w, f) != getattr(g, f):
            bad.append(f"message {i}: {f} {getattr(g, f)!r}, want {getattr(w, f)!r}")
    if not w.is_remote_frame and bytes(w.data) != bytes(g.data):
        bad.append(f"message {i}: data {bytes(g.data).hex()}, want {bytes(w.data).hex()}")
    if g.channel != ch:
        bad.append(f"message {i}: channel {g.channel!r}, want {ch}")
    if abs(g.timestamp - w.timestamp) >= 1e-6:
        bad.append(f"message {i}: time {g.timestamp!r}, want {w.timestamp!r}")
if bad:
    print("\n".join(bad[:20]))
    sys.exit(1)
print(f"ok {len(got)}")
"#;

#[test]
fn python_can_reads_our_blf_frame_for_frame() {
    let Some(py) = peers::python() else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("blf-to-python-can");
    for log in peer_logs(&dir) {
        let blf = log.with_extension("blf");
        let o = srxcan(&["convert", log.to_str().expect("path"), blf.to_str().expect("path")]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let o = Command::new(&py)
            .args(["-c", PY_COMPARE])
            .arg(&log)
            .arg(&blf)
            .output()
            .expect("run python");
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{}: {out}{}",
            blf.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        let n = records(&log).len();
        assert_eq!(out.trim(), format!("ok {n}"), "{}", blf.display());
    }
}
