//! The VM harness itself, on a real vcan0: a frame sent with can-utils' `cansend`
//! is seen by `candump -L`, the command's exit status, stderr and `--out` files come
//! back, and a guest that never finishes is a timeout error, not a hang.
//!
//! Run with `bash tests/vm/run-tests.sh` (or, once `tests/vm/setup.sh` has run,
//! `cargo test -p srx-tests --test it vcan_smoke:: -- --ignored`).

use std::fs;
use std::path::PathBuf;
use std::time::Duration;

use srx_tests::vm::{VmError, VmOptions, run_on_vcan, run_on_vcan_with};

const TIMEOUT: Duration = Duration::from_secs(180);

/// Starts `candump -L -n 1 vcan0`, then sends the frame until candump has seen it
/// (candump may not be bound yet when the first frame goes out), bounded to 100
/// tries so a broken bus fails instead of looping.
const CANSEND_CANDUMP: &str = r#"
set -eu
out=$(mktemp)
candump -L -n 1 vcan0 >"$out" &
dump=$!
tries=0
while kill -0 "$dump" 2>/dev/null; do
  tries=$((tries + 1))
  if [ "$tries" -gt 100 ]; then echo "candump saw nothing after 100 frames" >&2; kill "$dump"; exit 1; fi
  cansend vcan0 123#DEADBEEF
  sleep 0.1
done
wait "$dump"
cat "$out"
"#;

/// Splits a `candump -L` line, `(seconds.micros) iface id#data`, into its parts.
fn parse_candump_line(line: &str) -> Option<(&str, &str, &str)> {
    let mut parts = line.split_whitespace();
    let ts = parts.next()?.strip_prefix('(')?.strip_suffix(')')?;
    let iface = parts.next()?;
    let frame = parts.next()?;
    if parts.next().is_some() {
        return None;
    }
    Some((ts, iface, frame))
}

#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn cansend_frame_is_seen_by_candump_on_vcan0() {
    let out = match run_on_vcan(&["bash", "-c", CANSEND_CANDUMP], TIMEOUT) {
        Ok(out) => out,
        Err(e) => panic!("{e}"),
    };
    assert!(
        out.success(),
        "status {}; stderr: {}\nconsole:\n{}",
        out.status,
        out.stderr,
        out.console
    );
    let lines: Vec<&str> = out.stdout_lines().collect();
    assert_eq!(lines.len(), 1, "candump -n 1 prints one line, got {:?}", out.stdout);
    let Some((ts, iface, frame)) = parse_candump_line(lines[0]) else {
        panic!("not a candump -L line: {:?}", lines[0]);
    };
    assert_eq!(iface, "vcan0");
    assert_eq!(frame, "123#DEADBEEF");
    let (secs, micros) = ts.split_once('.').unwrap_or((ts, ""));
    assert!(secs.parse::<u64>().is_ok() && micros.len() == 6, "timestamp {ts:?}");
}

#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn exit_status_stderr_env_and_out_dir_come_back() {
    let out_dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("vcan_smoke_out");
    let _ = fs::remove_file(out_dir.join("note.txt"));
    let script = format!(
        "echo \"$SRX_SMOKE\" > {}/note.txt; echo to-stderr >&2; test -d /sys/class/net/vcan0; exit 7",
        out_dir.display()
    );
    let opts = VmOptions::new(TIMEOUT)
        .out_dir(&out_dir)
        .env("SRX_SMOKE", "hello from the guest");
    let out = match run_on_vcan_with(&["sh", "-c", &script], &opts) {
        Ok(out) => out,
        Err(e) => panic!("{e}"),
    };
    assert_eq!(out.status, 7, "stderr: {}\nconsole:\n{}", out.stderr, out.console);
    assert_eq!(out.stderr.trim(), "to-stderr");
    let note = fs::read_to_string(out_dir.join("note.txt")).unwrap_or_else(|e| panic!("no note.txt in --out: {e}"));
    assert_eq!(note.trim(), "hello from the guest");
}

#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn a_guest_that_never_finishes_is_a_timeout_error() {
    let opts = VmOptions::new(Duration::from_secs(5));
    match run_on_vcan_with(&["sleep", "600"], &opts) {
        Err(VmError::Timeout { timeout, .. }) => assert_eq!(timeout, Duration::from_secs(5)),
        other => panic!("expected a timeout, got {other:?}"),
    }
}

#[test]
fn candump_line_parser_splits_the_fields() {
    assert_eq!(
        parse_candump_line("(1700000000.123456) vcan0 123#DEADBEEF"),
        Some(("1700000000.123456", "vcan0", "123#DEADBEEF"))
    );
    assert_eq!(parse_candump_line("vcan0 123#DEADBEEF"), None);
    assert_eq!(parse_candump_line("(1.0) vcan0 1#00 extra"), None);
}
