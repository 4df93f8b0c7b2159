//! What the demo prints: on a terminal (a detached tmux session) the log
//! lines never continue the progress bar's line; the closing table names a
//! fault in full; `--live` prints one address; a demo, which confirms
//! enabling for its simulated arm, does not claim an operator did.

use crate::support::{edited, shipped};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// The shipped setpoint experiment cut to `duration_s`, as a file in `dir`.
fn short_experiment(dir: &Path, duration_s: f64) -> std::path::PathBuf {
    let exp = edited(shipped("setpoint"), duration_s, |_| {});
    let path = dir.join("short.toml");
    std::fs::write(&path, exp.text).unwrap();
    path
}

#[test]
fn on_a_terminal_no_log_line_continues_the_progress_bar() {
    let Some(tmux) = srx_testkit::peers::tmux() else { return };
    let dir = tempfile::tempdir().unwrap();
    let exp = short_experiment(dir.path(), 1.5);
    let socket = format!("srx-app-bar-{}", std::process::id());
    let tm = |args: &[&str]| {
        let o = Command::new(&tmux)
            .args(["-L", &socket, "-f", "/dev/null"])
            .args(args)
            .env("TERM", "xterm-256color")
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let cmd = format!(
        "{} demo --clock paced --experiment {} --out {}; echo DEMO-EXIT $?; sleep 30",
        env!("CARGO_BIN_EXE_srx-controller"),
        exp.display(),
        dir.path().join("out").display()
    );
    tm(&["new-session", "-d", "-s", "m", "-x", "220", "-y", "50", &cmd]);
    let t0 = Instant::now();
    let screen = loop {
        let s = tm(&["capture-pane", "-p", "-t", "m"]);
        if s.contains("DEMO-EXIT") {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "the demo did not end:\n{s}");
        std::thread::sleep(Duration::from_millis(100));
    };
    tm(&["kill-server"]);
    assert!(screen.contains("DEMO-EXIT 0"), "{screen}");
    assert!(
        screen.contains("arm disabled"),
        "the run logged while its bar was drawn:\n{screen}"
    );
    for line in screen.lines() {
        assert!(
            !(line.contains("%  cycle") && line.contains("INFO")),
            "a log line on the bar's line: {line:?}\n{screen}"
        );
    }
}

#[test]
fn the_table_names_a_fault_in_full_and_the_demo_claims_no_operator_and_one_address() {
    let dir = tempfile::tempdir().unwrap();
    let exp = short_experiment(dir.path(), 0.3);
    let o = Command::new(env!("CARGO_BIN_EXE_srx-controller"))
        .args(["demo", "--live", "0", "--experiment"])
        .arg(&exp)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{out}{err}");
    assert_eq!(err.matches("127.0.0.1:").count(), 1, "one address:\n{err}");
    assert!(!err.contains("by the operator"), "no operator was asked:\n{err}");

    // The table of a faulted run: the column says "fault", the line below it all of it.
    let short = edited(shipped("setpoint"), 0.2, |_| {});
    let mut s = srx_app::demo::run_headless(
        "setpoint",
        &srx_controller::config::ControllerConfig::parse(short.text, Path::new("setpoint.toml")).unwrap(),
        &srx_sim_ecu::SimConfig::parse(short.text, Path::new("setpoint.toml")).unwrap(),
        1,
    )
    .map(|mut s| {
        s.outcome = "fault: contact in the robot region: |F| = 15.0 N exceeds contact_force_max_n = 10 N".into();
        s
    })
    .unwrap();
    s.cycles = 7;
    let table = srx_app::demo::table(std::slice::from_ref(&s));
    let row = table.lines().nth(1).unwrap();
    assert!(row.contains(" fault ") && !row.contains("fault: con"), "{table}");
    assert!(
        table.contains("setpoint: fault: contact in the robot region: |F| = 15.0 N exceeds contact_force_max_n = 10 N"),
        "{table}"
    );
}
