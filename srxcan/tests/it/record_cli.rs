//! `srxcan record` without a CAN bus: what it refuses (one clear line, exit
//! 1, nothing written over). The captures of a real bus are in
//! record_vcan.rs (run in the VM).

use crate::support::{BIN, one_error_line, scratch};
use std::process::{Command, Output};

fn record(args: &[&str]) -> Output {
    Command::new(BIN).arg("record").args(args).output().unwrap()
}

#[test]
fn record_refuses_bad_options_with_one_line_naming_the_remedy() {
    let d = scratch("record-bad");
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
    let d = scratch("record-exists");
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
