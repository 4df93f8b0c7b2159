//! `srxcan record` without a CAN bus: what it refuses (one clear line, exit
//! 1, nothing written over). The captures of a real bus are in
//! srxcan_record_vcan.rs (VM).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_srxcan");

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("srxcan-record-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn record(args: &[&str]) -> Output {
    Command::new(BIN).arg("record").args(args).output().unwrap()
}

/// Exit 1 and exactly one line on stderr, starting `srxcan: `; that line.
fn one_error_line(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("srxcan: ") && !err.contains("panicked"), "{err}");
    err
}

#[test]
fn record_refuses_bad_options_with_one_line_naming_the_remedy() {
    let d = dir("bad");
    let out = d.join("cap.log");
    let o = out.to_str().unwrap();
    let txt = d.join("cap.txt");
    let cases: [(&[&str], &str); 7] = [
        (&["--bus", "vcan0", txt.to_str().unwrap()], ".blf (Vector BLF)"),
        (
            &["--bus", "vcan0", o, "--rotate-mb", "0"],
            "--rotate-mb must be above 0",
        ),
        (
            &["--bus", "vcan0", o, "--rotate-mb", "nan"],
            "--rotate-mb must be above 0",
        ),
        (&["--bus", "vcan0", o, "--rotate-s=-1"], "--rotate-s must be above 0"),
        (
            &["--bus", "vcan0", o, "--duration", "1e300"],
            "--duration must be a number of seconds",
        ),
        (&["--bus", "nonsense:x", o], "--bus nonsense:x"),
        (&["--bus", "mem:r", o], "record a SocketCAN interface"),
    ];
    for (args, want) in cases {
        let e = one_error_line(&record(args));
        assert!(e.contains(want), "{args:?}: {e}");
    }
}

#[test]
fn record_does_not_overwrite_an_existing_capture_unless_told() {
    let d = dir("exists");
    let out = d.join("cap.log");
    let old = "(1.000000) vcan0 123#00\n";
    std::fs::write(&out, old).unwrap();
    let o = out.to_str().unwrap();
    let e = one_error_line(&record(&["--bus", "vcan0", o]));
    assert!(e.contains("--overwrite") && e.contains("nothing was recorded"), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), old);
    // With --overwrite, a bus that cannot be opened (here: no such
    // interface, or no CAN in this kernel) still leaves the old file alone.
    let e = one_error_line(&record(&["--bus", "nosuchcan9", o, "--overwrite"]));
    assert!(e.contains("--bus nosuchcan9"), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), old);
}
