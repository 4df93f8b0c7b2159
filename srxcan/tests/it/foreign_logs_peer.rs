//! Peer check against python-can, the tool people convert logs with:
//!
//! - every text format python-can writes (Vector ASC, PEAK TRC, its CSV),
//!   made by python-can from a candump log with standard, extended, remote,
//!   error and CAN FD frames, is read by `srxcan` directly (`convert` to a
//!   candump log, `decode`, `play`) with the same ids, data, flags,
//!   directions and times (to the format's resolution), less what the
//!   format or python-can's writer drops (said per format below);
//! - the ASC that `srxcan convert` writes is read by python-can's
//!   `ASCReader` frame for frame;
//! - Vector BLF is read directly: python-can's BLF of a log reads as that
//!   log, frame for frame, and python-can reads the BLF that `srxcan convert`
//!   writes as the log it came from.
//!
//! Needs the project's `.venv` with python-can (or `SRX_PYTHON`); without one
//! the test says so and passes, unless `SRX_REQUIRE_PEERS` is set. python-can
//! reads and writes ASC dates in local time, so it runs with `TZ=UTC`.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::run as srxcan;
use srx_driver::frame::{Frame, FrameKind, Timestamp};
use srx_driver::log::candump::{CandumpReader, CandumpWriter};
use srx_driver::log::read::LogReader;
use srx_testkit_io::peers;

fn python(py: &Path) -> Command {
    let mut c = Command::new(py);
    c.env("TZ", "UTC");
    c
}

fn logconvert(py: &Path, from: &Path, to: &Path) {
    let o = python(py)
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

/// A log of every frame kind on two interfaces, 1-3 ms apart, starting at a
/// time that is not a whole millisecond. The first frame is a data frame
/// (python-can's TRC writer dates the file by the first frame it writes).
fn source_frames() -> Vec<(Timestamp, &'static str, Frame)> {
    let mut v = Vec::new();
    let mut t = 1_765_972_800_123_456_000u64;
    for i in 0..300u32 {
        let b = (i as u8).wrapping_mul(37);
        let f = match i % 10 {
            3 => Frame::new_extended(0x18FF_0000 | i, &[b, 1, 2]).unwrap(),
            4 => Frame::new_remote(0x321, false, (i % 9) as usize).unwrap(),
            5 => Frame::new_error(0x80, &[0; 8]).unwrap(),
            6 => Frame::new_fd(0x123, false, (i % 4) as u8 & 1, &[b; 16]).unwrap(),
            7 => Frame::new_extended(0x55, &[]).unwrap(),
            8 => Frame::new_fd(0x1234, true, 1, &[b; 64]).unwrap(),
            _ => Frame::new(0x100 + i % 7, &[b, b ^ 1, b ^ 2, b ^ 3, 4, 5, 6, 7][..(i % 9) as usize]).unwrap(),
        };
        let iface = if i % 3 == 0 { "vcan1" } else { "vcan0" };
        v.push((Timestamp(t), iface, f));
        t += 1_000_000 + (i as u64 % 3) * 1_000_000 + (i as u64 * 7919 % 1000) * 1000;
    }
    v
}

fn read_candump(path: &Path) -> Vec<(Timestamp, String, Frame)> {
    let bytes = std::fs::read(path).expect("read the converted log");
    let mut r = CandumpReader::new(&bytes[..]);
    let mut v = Vec::new();
    while let Some(rec) = r.next_record() {
        let rec = rec.expect("srxcan writes candump lines");
        v.push((rec.t, rec.iface.to_owned(), rec.frame));
    }
    v
}

/// What python-can keeps of a frame in a format, and how it comes back.
fn expected(format: &str, f: &Frame) -> Option<Frame> {
    match (format, f.kind) {
        // python-can's candump reader turns an error frame into one without
        // class or data; ASC and CSV keep just that it was an error frame.
        (_, FrameKind::Error) if format != "trc" => Some(Frame::new_error(0, &[]).unwrap()),
        // python-can's TRC writer skips error, remote and CAN FD frames.
        ("trc", FrameKind::Error | FrameKind::Remote | FrameKind::Fd) => None,
        // CSV has no FD flags: more than 8 bytes read as FD without BRS/ESI.
        ("csv", FrameKind::Fd) => Some(Frame::new_fd(f.id, f.extended, 0, f.data()).unwrap()),
        _ => Some(*f),
    }
}

#[test]
fn python_can_text_logs_are_read_directly_with_every_frame_and_our_asc_reads_back_in_python_can() {
    let Some(py) = peers::python() else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("foreign-logs");
    // A fresh folder: convert refuses to replace the outputs of an earlier run.
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let src = source_frames();
    let log = dir.join("src.log");
    {
        let mut w = CandumpWriter::new(std::fs::File::create(&log).expect("create"));
        for (t, iface, f) in &src {
            w.write(*t, iface, f).expect("write");
        }
        w.into_inner().expect("flush");
    }
    let path = |p: &Path| p.to_str().expect("utf-8 path").to_owned();
    let t0 = src[0].0.as_nanos() as i64;
    for format in ["asc", "trc", "csv"] {
        let foreign = dir.join(format!("py.{format}"));
        logconvert(&py, &log, &foreign);
        // Read directly: convert to a candump log and compare frame by frame.
        let back = dir.join(format!("back-{format}.log"));
        let o = srxcan(&["convert", &path(&foreign), &path(&back)]);
        assert!(o.status.success(), "{format}: {}", String::from_utf8_lossy(&o.stderr));
        let got = read_candump(&back);
        let want: Vec<_> = src
            .iter()
            .filter_map(|(t, iface, f)| expected(format, f).map(|e| (*t, *iface, e)))
            .collect();
        assert_eq!(got.len(), want.len(), "{format}: frame count");
        let g0 = got[0].0.as_nanos() as i64;
        for (i, ((gt, giface, gf), (wt, wiface, wf))) in got.iter().zip(&want).enumerate() {
            assert_eq!(gf, wf, "{format} frame {i}: flags, id or data differ");
            // Channel N of ASC and TRC reads as can{N-1}; python-can numbers
            // vcanK as channel K+1. CSV has no channel: can0; python-can's
            // candump reader drops the channel of error frames.
            let iface = if format == "csv" || wf.kind == FrameKind::Error {
                "can0"
            } else {
                &wiface[1..]
            };
            assert_eq!(giface, iface, "{format} frame {i}");
            // Times since the first frame: to the microsecond (python-can
            // goes through a float, which may round the last digit).
            let rel = (gt.as_nanos() as i64 - g0) - (wt.as_nanos() as i64 - t0);
            assert!(
                rel.abs() <= 1_000,
                "{format} frame {i}: {rel} ns off since the first frame"
            );
            // Wall time: ASC dates the file to the millisecond; TRC's start is
            // a float of days (well under 2 us); CSV a float of seconds.
            let abs = gt.as_nanos() as i64 - wt.as_nanos() as i64;
            let tol = if format == "asc" { 1_000_000 } else { 2_000 };
            assert!(abs.abs() < tol, "{format} frame {i}: {abs} ns off");
        }
        // decode and play read it as well.
        let o = srxcan(&["decode", &path(&foreign), "--format", "text"]);
        assert!(o.status.success(), "{format}: {}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            String::from_utf8_lossy(&o.stdout).lines().count(),
            want.len(),
            "{format}: decode"
        );
        let o = srxcan(&["play", &path(&foreign), "--bus", "mem:peer", "--max", "--report"]);
        assert!(o.status.success(), "{format}: {}", String::from_utf8_lossy(&o.stderr));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            out.contains(&format!("frames: {}", want.len())),
            "{format}: play: {out}"
        );
    }

    // Our ASC, read by python-can.
    let ours = dir.join("ours.asc");
    let o = srxcan(&["convert", &path(&log), &path(&ours)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = python(&py)
        .arg("-c")
        .arg(
            r#"
import sys, can
for m in can.ASCReader(sys.argv[1], relative_timestamp=False):
    print(f"{round(m.timestamp * 1e6)} {m.channel} {m.arbitration_id:x} {int(m.is_extended_id)} {int(m.is_remote_frame)} "
          f"{int(m.is_error_frame)} {int(m.is_fd)} {int(m.bitrate_switch)} {int(m.error_state_indicator)} {m.dlc} {m.data.hex()} {int(m.is_rx)}")
"#,
        )
        .arg(&ours)
        .output()
        .expect("run python-can");
    assert!(
        o.status.success(),
        "python-can ASCReader: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let lines: Vec<String> = String::from_utf8_lossy(&o.stdout).lines().map(str::to_owned).collect();
    assert_eq!(lines.len(), src.len(), "python-can read every frame of our ASC");
    for (i, ((t, iface, f), line)) in src.iter().zip(&lines).enumerate() {
        let channel = iface[4..].parse::<u32>().expect("vcanN");
        let want = if f.kind == FrameKind::Error {
            // Our ASC keeps only that it was an error frame.
            // (python-can's Message defaults to an extended id.)
            format!("{} {channel} 0 1 0 1 0 0 0 0  1", t.as_micros())
        } else {
            let hex: String = f.data().iter().map(|b| format!("{b:02x}")).collect();
            format!(
                "{} {channel} {:x} {} {} 0 {} {} {} {} {hex} 1",
                t.as_micros(),
                f.id,
                f.extended as u8,
                (f.kind == FrameKind::Remote) as u8,
                (f.kind == FrameKind::Fd) as u8,
                f.fd_flags & 1,
                (f.fd_flags >> 1) & 1,
                f.len()
            )
        };
        assert_eq!(line, &want, "frame {i} as python-can reads our ASC");
    }
}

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
    // A fresh folder: convert refuses to replace the outputs of an earlier run.
    let _ = std::fs::remove_dir_all(dir);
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
