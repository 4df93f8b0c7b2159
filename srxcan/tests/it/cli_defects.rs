//! The command line's small promises: `decode` with no log on a terminal
//! says what it wanted instead of waiting silently; `convert` onto a file
//! that exists refuses, as `record` does, unless `--overwrite` (`--force`);
//! `stats` shows an event-driven message (ControllerCmd: no cycle time in
//! the DBC) by its count and last time, not as a rate with a jitter.

use crate::support::{BIN, gen_log, one_error_line, run, scratch};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn decode_with_no_log_on_a_terminal_says_so_instead_of_waiting() {
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes the two descriptors; no name, termios or size.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    if r != 0 {
        eprintln!("skipped: no pseudo-terminal here");
        return;
    }
    // SAFETY: `slave` is a descriptor we own; the Stdio takes it over.
    let tty = unsafe { <Stdio as std::os::fd::FromRawFd>::from_raw_fd(slave) };
    let mut child = Command::new(BIN)
        .arg("decode")
        .stdin(tty)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t0.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            panic!("srxcan decode waited on the terminal");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    // SAFETY: closing our end of the pty.
    unsafe { libc::close(master) };
    let out = child.wait_with_output().unwrap();
    assert_eq!(status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("standard input is a terminal") && err.contains("give a log file"),
        "{err}"
    );
}

#[test]
fn convert_onto_a_file_that_exists_refuses_unless_overwrite_or_force() {
    let d = scratch("convert-exists");
    let log = gen_log(&d, 300);
    for ext in ["asc", "blf", "mcap", "log"] {
        let out = d.join(format!("capture.{ext}"));
        std::fs::write(&out, b"an earlier capture").unwrap();
        let err = one_error_line(&run(&["convert", &log, out.to_str().unwrap()]));
        assert!(err.contains("exists") && err.contains("--overwrite"), "{ext}: {err}");
        assert_eq!(std::fs::read(&out).unwrap(), b"an earlier capture", "{ext}: left alone");
        for flag in ["--overwrite", "--force"] {
            let o = run(&["convert", &log, out.to_str().unwrap(), flag]);
            assert!(
                o.status.success(),
                "{ext} {flag}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert_ne!(std::fs::read(&out).unwrap(), b"an earlier capture", "{ext}: replaced");
        }
    }
}

#[test]
fn stats_shows_an_event_driven_message_by_count_and_last_time_not_a_rate() {
    let d = scratch("stats-event");
    let log = d.join("events.log");
    // TorqueCmd every 2 ms for 20 ms; ControllerCmd (0x010) at Enable and 15 s later.
    let mut text = String::new();
    text.push_str("(1.000000) vcan0 010#0000000000000000\n");
    for k in 0..10 {
        text.push_str(&format!("({:.6}) vcan0 044#0000000000000000\n", 1.0 + 0.002 * k as f64));
    }
    text.push_str("(15.997000) vcan0 010#0000000000000000\n");
    std::fs::write(&log, text).unwrap();
    // All-zero payloads fail the protocol's E2E checks, so the log is not
    // detected as ours: name the built-in DBC.
    let o = run(&["stats", "--dbc", "builtin", log.to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
    let cmd = out
        .lines()
        .find(|l| l.contains("ControllerCmd"))
        .expect("a ControllerCmd row");
    assert!(cmd.contains("event") && cmd.contains("last at 15.997000 s"), "{cmd}");
    assert!(
        !cmd.contains("0.07") && !cmd.contains("14997000"),
        "no rate, no jitter: {cmd}"
    );
    let torque = out.lines().find(|l| l.contains("TorqueCmd")).expect("a TorqueCmd row");
    assert!(torque.contains("500.00"), "a cyclic message keeps its rate: {torque}");
}
