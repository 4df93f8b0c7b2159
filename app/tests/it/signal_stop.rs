//! SIGINT or SIGTERM mid-run stops `srx-controller demo` like a fault: the
//! arm disabled on the bus, `run.mcap` complete (the Python `mcap` peer
//! reads it where the project's `.venv` has it, and our own reader without
//! `--lenient` always), `bus.log` and `summary.json` and the figures of the
//! part that ran, the outcome "stopped by signal" and exit 128 + the signal.
//! Lockstep (SIGINT) and paced (SIGTERM, the clock a browser person uses).

use srx_driver::log::read::LogReader;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Start the demo of the shipped setpoint experiment (25 s) into `out`,
/// wait until it is under way (its run.mcap is growing), send `signal` and
/// return its exit status and stderr.
fn demo_stopped_by(out: &Path, clock: &str, signal: i32) -> (Option<i32>, String) {
    let child = Command::new(env!("CARGO_BIN_EXE_srx-controller"))
        .args(["demo", "--only", "setpoint", "--clock", clock, "--out"])
        .arg(out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start srx-controller demo");
    let mcap = out.join("setpoint/run.mcap");
    let t0 = Instant::now();
    while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 64 * 1024 {
        assert!(t0.elapsed() < Duration::from_secs(60), "the demo never got under way");
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, signal) }, 0);
    let done = child.wait_with_output().expect("wait for the demo");
    (done.status.code(), String::from_utf8_lossy(&done.stderr).into_owned())
}

/// What a stopped run left in `dir`: the summary's outcome and signal, its
/// cycles, and the files read back strictly.
fn check_stopped_run(dir: &Path, signal_name: &str) {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    let summary: serde_json::Value = serde_json::from_str(&text).expect("summary.json parses");
    assert_eq!(summary["outcome"], "stopped by signal", "{text}");
    assert_eq!(summary["stopped_by"], signal_name, "{text}");
    let cycles = summary["cycles"].as_u64().expect("cycles");
    assert!(cycles > 0 && cycles < 12_500, "stopped mid-run: {cycles} cycles");
    for fig in ["fig4_cartesian.png", "fig4_errors.svg", "theta_hat.png"] {
        assert!(dir.join(fig).is_file(), "{fig} drawn for the part that ran");
    }

    // Our reader, strict: a file that ends early is an error here.
    for file in ["run.mcap", "bus.log"] {
        let mut reader = LogReader::open_file(&dir.join(file), false).expect("open");
        let mut last_command = None;
        let mut frames = 0u64;
        reader
            .for_each(|_, _, f| {
                frames += 1;
                if f.id == srx_driver::messages::ControllerCmd::ID && !f.extended {
                    last_command = Some(f.data()[1] >> 4);
                }
                Ok::<(), ()>(())
            })
            .unwrap_or_else(|_| panic!("{file} reads to its end without --lenient"));
        assert!(frames > cycles, "{file}: {frames} frames");
        // The loop's last word to the ECU: Disable (2) or a quick stop (5).
        assert!(
            matches!(last_command, Some(2 | 5)),
            "{file}: last ControllerCmd {last_command:?}, not Disable or QuickStop"
        );
    }
    if let Some(py) = srx_testkit::peers::python() {
        let printed = srx_testkit::peers::mcap_check(&py, &dir.join("run.mcap"), &[], &[]);
        assert!(printed.contains("/can/raw"), "{printed}");
    }
}

#[test]
fn sigint_on_a_lockstep_demo_stops_it_like_a_fault_with_complete_files() {
    let out = tempfile::tempdir().unwrap();
    let (code, stderr) = demo_stopped_by(out.path(), "lockstep", libc::SIGINT);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("SIGINT: stopping"), "{stderr}");
    check_stopped_run(&out.path().join("setpoint"), "SIGINT");
}

#[test]
fn sigterm_on_a_paced_demo_stops_it_like_a_fault_with_complete_files() {
    let out = tempfile::tempdir().unwrap();
    let (code, stderr) = demo_stopped_by(out.path(), "paced", libc::SIGTERM);
    assert_eq!(code, Some(143), "{stderr}");
    check_stopped_run(&out.path().join("setpoint"), "SIGTERM");
}
