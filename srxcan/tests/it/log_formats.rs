//! `srxcan` on the log formats as files and streams: an ASAM MF4 file (and
//! the same file on standard input) through decode, play, stats and
//! convert; MF4 files that python-can and asammdf write, converted as
//! python-can reads them (a peer check); and a file of no format srxcan
//! reads, or an output extension it does not write, named with the ones it
//! does. The readers themselves are tested in srx-driver
//! (`log/tests/it/mf4_logs.rs`, `log/tests/it/text_logs.rs`).

use crate::support::{BIN, scratch, text};
use srx_driver::frame::{Frame, FrameKind};
use srx_driver::log::candump::CandumpReader;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A fixture of `log/tests/data/mf4/` (python-can and asammdf files of
/// `source.log`).
fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../log/tests/data/mf4")
        .join(name)
}

/// The frames of the fixtures' source log as python-can keeps them: of an
/// error frame only that it is one (no class, no data).
fn source_frames() -> Vec<Frame> {
    let text = std::fs::read(data("source.log")).expect("source.log");
    let mut r = CandumpReader::new(&text[..]);
    let mut v = Vec::new();
    while let Some(rec) = r.next_record() {
        let rec = rec.expect("source.log is a candump log");
        v.push(if rec.frame.kind == FrameKind::Error {
            Frame::new_error(0, &[]).expect("frame")
        } else {
            rec.frame
        });
    }
    v
}

#[test]
fn srxcan_commands_take_an_mf4_file_and_standard_input() {
    let dir = scratch("mf4-cmds");
    let f = data("pycan-c2.mf4");
    let p = f.to_str().expect("path");
    let o = Command::new(BIN)
        .args(["decode", p, "--format", "text"])
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(text(&o.stdout).lines().count(), 200);
    let o = Command::new(BIN)
        .args(["play", p, "--bus", "mem:mf4", "--max", "--report"])
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("frames: 200"));
    let o = Command::new(BIN).args(["stats", p, "--json"]).output().expect("run");
    assert!(o.status.success(), "{}", text(&o.stderr));
    // Standard input is copied to a temporary file and read the same.
    let back = dir.join("stdin.log");
    let o = Command::new(BIN)
        .args(["convert", "-", back.to_str().expect("path")])
        .stdin(std::fs::File::open(&f).expect("open"))
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", text(&o.stderr));
    let bytes = std::fs::read(&back).expect("read");
    let source = source_frames();
    let mut r = CandumpReader::new(&bytes[..]);
    let mut n = 0;
    while let Some(rec) = r.next_record() {
        let rec = rec.expect("candump");
        assert_eq!(rec.frame, source[n], "frame {n}");
        n += 1;
    }
    assert_eq!(n, 200);
}

/// The peer check of `scripts/peers.sh` (`tests/peers/mf4_write.py check`):
/// python-can's MF4Writer (compression 0, 1, 2) and asammdf (a list of DZ
/// blocks; its own 4.20 layout) write MF4 from two demo logs, and `srxcan
/// convert` reads every file as python-can's MF4Reader and the source log do.
/// Needs the project's `.venv` with python-can and asammdf; skipped without
/// them unless `SRX_REQUIRE_PEERS` is set.
#[test]
fn python_can_and_asammdf_mf4_files_read_back_as_python_can_reads_them() {
    let Some(py) = srx_testkit_io::peers::python() else {
        return;
    };
    let has = Command::new(&py).args(["-c", "import can, asammdf"]).output();
    if !has.is_ok_and(|o| o.status.success()) {
        assert!(
            std::env::var_os("SRX_REQUIRE_PEERS").is_none(),
            "the .venv lacks python-can or asammdf: bash scripts/peers.sh installs them"
        );
        eprintln!("skipped: the .venv lacks python-can or asammdf (bash scripts/peers.sh installs them)");
        return;
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/peers/mf4_write.py");
    let o = Command::new(&py)
        .arg(script)
        .args(["check", "--srxcan", BIN, "--frames", "500"])
        .output()
        .expect("run the peer check");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
    // Two logs, five files each, every one the same.
    assert_eq!(
        out.matches("same as python-can's MF4Reader and the source log").count(),
        10,
        "{out}"
    );
}

/// A Vector ASC log of four frames (standard, extended, remote, CAN FD).
const ASC: &str = "date Wed Dec 17 12:00:00.000 2025\nbase hex  timestamps absolute\ninternal events logged\n\
Begin Triggerblock Wed Dec 17 12:00:00.000 2025\n   0.000000 Start of measurement\n\
   0.001000 1  123             Rx   d 3 01 02 03\n\
   0.002000 2  1ABCDEFx        Tx   d 2 AA BB\n\
   0.003000 1  321             Rx   r 3\n\
   0.004000 CANFD   1 Rx      456                                   1 0 9 12 00 01 02 03 04 05 06 07 08 09 0A 0B        0    0     3000        0        0        0        0        0\n\
End TriggerBlock\n";

/// Regression guard for the user's first contact: a text file that is no
/// log srxcan reads says which formats it does read, and `convert` to an
/// extension it does not write lists the ones it writes.
#[test]
fn unknown_input_and_output_formats_name_the_supported_ones() {
    let dir = scratch("text-logs-cli");
    let notes = dir.join("notes.txt");
    std::fs::write(&notes, "hello world\n").unwrap();
    let o = Command::new(BIN)
        .args(["decode", notes.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    for name in [
        "candump -L",
        "MCAP",
        "Vector BLF",
        "Vector ASC",
        "PEAK TRC",
        "python-can CSV",
    ] {
        assert!(err.contains(name), "{name} missing: {err}");
    }
    let asc = dir.join("in.asc");
    std::fs::write(&asc, ASC).unwrap();
    let o = Command::new(BIN)
        .args(["convert", asc.to_str().unwrap(), dir.join("out.trc").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains(".mcap") && err.contains(".log") && err.contains(".asc") && err.contains(".blf"),
        "{err}"
    );
    assert!(!dir.join("out.trc").exists(), "nothing written");
}
