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
//! - BLF is still named with the python-can conversion that reads it.
//!
//! Needs the project's `.venv` with python-can (or `SRX_PYTHON`); without one
//! the test says so and passes, unless `SRX_REQUIRE_PEERS` is set. python-can
//! reads and writes ASC dates in local time, so it runs with `TZ=UTC`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use srx_driver::frame::{Frame, FrameKind, Timestamp};
use srx_driver::log::candump::{CandumpReader, CandumpWriter};
use srx_testkit::peers;

const BIN: &str = env!("CARGO_BIN_EXE_srxcan");

fn srxcan(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run srxcan")
}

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

#[test]
fn python_can_blf_is_named_with_the_conversion_that_reads_it() {
    let Some(py) = peers::python() else {
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("foreign-logs-blf");
    std::fs::create_dir_all(&dir).expect("dir");
    let log = dir.join("gen.log");
    let frames = 200;
    let o = srxcan(&["gen-log", "--frames", &frames.to_string(), log.to_str().expect("path")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let blf = dir.join("gen.blf");
    logconvert(&py, &log, &blf);
    let o = srxcan(&["decode", blf.to_str().expect("path")]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "BLF read as a log");
    assert!(
        err.contains("this is a Vector BLF log") && err.contains("can.logconvert"),
        "{err}"
    );
    let back = dir.join("back-blf.log");
    logconvert(&py, &blf, &back);
    let o = srxcan(&["decode", back.to_str().expect("path"), "--format", "text"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), frames);
}
