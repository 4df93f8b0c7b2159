//! `srx-controller run` never enables the arm without the operator: without
//! `--confirm-enable` and without a terminal to ask on, it refuses in one
//! line before it opens the bus, and a bad `--ack-fault` is named.

use std::process::{Command, Stdio};

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_srx-controller"))
        .arg("run")
        .args(["--bus", "socketcan:srx-no-such-if", "--experiment"])
        .arg(srx_testkit::experiment_path("setpoint.toml"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

#[test]
fn run_without_a_confirmation_and_without_a_terminal_refuses_before_sending() {
    let out = run(&[]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err.lines().last().unwrap_or("");
    assert!(
        line.starts_with("srx-controller: error:")
            && line.contains("--confirm-enable")
            && line.contains("nothing was sent"),
        "{err}"
    );
    // Not a word about the bus: it was never opened.
    assert!(!err.contains("srx-no-such-if"), "{err}");
}

#[test]
fn an_unknown_ack_fault_is_named_with_the_codes_there_are() {
    let out = run(&["--confirm-enable", "--ack-fault", "Bogus"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--ack-fault Bogus") && err.contains("CommandTimeout") && err.contains("PowerUp"),
        "{err}"
    );
}

#[test]
fn with_the_confirmation_it_gets_as_far_as_the_bus() {
    // The confirmation passes the gate; the missing interface is then the error.
    let out = run(&["--confirm-enable", "--ack-fault", "commandtimeout"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("srx-no-such-if"), "{err}");
}
