//! The srx-sim-ecu binary on bad input: one line naming the problem, exit 2, no panic.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_srx-sim-ecu"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn experiment() -> String {
    srx_testkit::experiment_path("setpoint.toml").display().to_string()
}

#[test]
fn a_missing_experiment_file_is_named() {
    let (code, err) = run(&["--bus", "mem:x", "--experiment", "no/such.toml"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.starts_with("srx-sim-ecu: no/such.toml"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_bad_key_is_named_with_the_file() {
    let dir = std::env::temp_dir().join(format!("srx-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        "[experiment]\nname = \"x\"\nduration_s = 1.0\n[camera]\nfov_v = 3.0\n",
    )
    .unwrap();
    let (code, err) = run(&["--bus", "mem:x", "--experiment", file.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.toml") && err.contains("fov_v"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_bad_bus_address_says_what_is_expected() {
    let (code, err) = run(&["--bus", "vcan0", "--experiment", &experiment()]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("socketcan:IFACE"), "{err}");
}

#[test]
fn a_bus_that_does_not_exist_is_one_line() {
    let (code, err) = run(&["--bus", "socketcan:srxnone0", "--experiment", &experiment()]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("srxnone0") || err.contains("SocketCAN"), "{err}");
}

#[test]
fn sigterm_ends_a_run_cleanly() {
    let child = Command::new(env!("CARGO_BIN_EXE_srx-sim-ecu"))
        .args(["--bus", "mem:alone", "--experiment", &experiment()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Give it time to install its handlers; the check below does not depend on how long.
    std::thread::sleep(std::time::Duration::from_millis(300));
    // SAFETY: kill(2) on our own child's pid.
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    assert_eq!(rc, 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {err}", out.status);
    assert!(err.contains("stopped"), "{err}");
}
