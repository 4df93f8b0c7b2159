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
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        "[experiment]\nname = \"x\"\nduration_s = 1.0\n[camera]\nfov_v = 3.0\n",
    )
    .unwrap();
    let (code, err) = run(&["--bus", "mem:x", "--experiment", file.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.toml") && err.contains("fov_v"), "{err}");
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

/// Exit 2 and one line on stderr starting `srx-sim-ecu: `, no panic.
fn one_error_line(code: i32, err: &str) {
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("srx-sim-ecu: ") && !err.contains("panicked"), "{err}");
}

/// An experiment file of this test: the shipped setpoint file with `edit` applied.
fn edited(name: &str, edit: impl Fn(&str) -> String) -> String {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("sim-cli-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(name);
    std::fs::write(&file, edit(&std::fs::read_to_string(experiment()).unwrap())).unwrap();
    file.display().to_string()
}

#[test]
fn a_huge_grace_is_one_line_not_a_duration_panic() {
    for g in ["1e20", "inf", "NaN", "-1"] {
        let (code, err) = run(&[
            "--bus",
            "mem:x",
            "--experiment",
            &experiment(),
            &format!("--grace-s={g}"),
        ]);
        one_error_line(code, &err);
        assert!(err.contains("--grace-s"), "{err}");
    }
}

#[test]
fn bus_errors_name_the_bus_flag_and_address() {
    let (code, err) = run(&["--bus", "socketcan:srxnone0", "--experiment", &experiment()]);
    one_error_line(code, &err);
    assert!(err.starts_with("srx-sim-ecu: --bus socketcan:srxnone0: "), "{err}");
}

#[test]
fn an_endless_experiment_file_is_refused_at_the_size_limit() {
    let (code, err) = run(&["--bus", "mem:x", "--experiment", "/dev/zero"]);
    one_error_line(code, &err);
    assert!(err.contains("/dev/zero") && err.contains("larger than"), "{err}");
}

/// `text` with the first line that sets `key` setting it to `value` instead.
fn set(text: &str, key: &str, value: &str) -> String {
    let mut done = false;
    let mut out: Vec<String> = Vec::new();
    for l in text.lines() {
        if !done && l.split('=').next().is_some_and(|k| k.trim() == key) {
            out.push(format!("{key} = {value}"));
            done = true;
        } else {
            out.push(l.to_string());
        }
    }
    assert!(done, "{key} is not in the file");
    out.join("\n") + "\n"
}

#[test]
fn a_tiny_integration_step_an_endless_duration_a_nan_mass_or_a_long_pair_is_refused_with_the_key() {
    for (name, key, value, dotted) in [
        ("step.toml", "max_step_s", "1e-300", "plant.max_step_s"),
        ("long.toml", "duration_s", "1e308", "experiment.duration_s"),
        ("mass.toml", "m1", "nan", "plant.arm.m1"),
        ("pair.toml", "centre_v", "[0.0, 0.0, 0.0]", "camera.centre_v"),
    ] {
        let file = edited(name, |t| set(t, key, value));
        let (code, err) = run(&["--bus", "mem:x", "--experiment", &file]);
        one_error_line(code, &err);
        assert!(err.contains(name) && err.contains(dotted), "{err}");
    }
}

/// The loop of the issue: a handful of bad inputs, each one line and exit 2.
#[test]
fn no_bad_input_makes_srx_sim_ecu_panic_or_abort() {
    let exp = experiment();
    let control = edited("control.toml", |t| {
        t.replace("[experiment]\n", "[experiment]\nname = \"\u{1b}[31m\"\n")
    });
    let cases: Vec<Vec<&str>> = vec![
        vec!["--bus", "mem:x", "--experiment", &exp, "--grace-s", "1e20"],
        vec!["--bus", "mem:x", "--experiment", &exp, "--grace-s", "1e300"],
        vec!["--bus", "mem:x", "--experiment", "/dev/zero"],
        vec!["--bus", "mem:x", "--experiment", "/dev/null/none"],
        vec!["--bus", "mem:x", "--experiment", &control],
        vec!["--bus", "socketcan:srxnone0", "--experiment", &exp],
        vec!["--bus", "nonsense", "--experiment", &exp],
    ];
    for args in cases {
        let (code, err) = run(&args);
        assert!(!matches!(code, 101 | 134 | -1), "{args:?}: {err}");
        one_error_line(code, &err);
        assert!(!err.contains('\u{1b}'), "{args:?}: {err}");
    }
}

#[cfg(unix)]
#[test]
fn a_key_file_others_can_read_or_that_is_malformed_is_refused_with_the_remedy() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let key = dir.join("key.hex");
    std::fs::write(&key, "00112233445566778899aabbccddeeff\n").unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o640)).unwrap();
    let exp = experiment();
    let args = ["--bus", "mem:x", "--experiment", &exp, "--key", key.to_str().unwrap()];
    let (code, err) = run(&args);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("key.hex") && err.contains("chmod 600"), "{err}");
    assert!(!err.contains("00112233"), "the key leaked: {err}");
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    std::fs::write(&key, "0011\n").unwrap();
    let (code, err) = run(&args);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("key.hex") && err.contains("32 hex digits"), "{err}");
}

#[cfg(unix)]
#[test]
fn a_key_path_that_is_a_fifo_or_a_weak_key_is_refused_at_once_not_a_hang() {
    use std::os::unix::fs::PermissionsExt;
    use std::time::{Duration, Instant};
    let tmp = tempfile::tempdir().unwrap();
    let fifo = tmp.path().join("key.fifo");
    assert!(
        Command::new("mkfifo")
            .args(["-m", "600"])
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let exp = experiment();
    let mut child = Command::new(env!("CARGO_BIN_EXE_srx-sim-ecu"))
        .args(["--bus", "mem:x", "--experiment", &exp, "--key", fifo.to_str().unwrap()])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Opening a FIFO nobody writes blocks for ever: bounded here, so a regression fails, not hangs.
    let deadline = Instant::now() + Duration::from_secs(10);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            child.kill().unwrap();
            panic!("srx-sim-ecu hung on a FIFO as its key file");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("key.fifo") && err.contains("a FIFO"), "{err}");
    one_error_line(2, &err);
    let key = tmp.path().join("zero.hex");
    std::fs::write(&key, "00000000000000000000000000000000\n").unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let (code, err) = run(&["--bus", "mem:x", "--experiment", &exp, "--key", key.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("zero.hex") && err.contains("guess"), "{err}");
}

#[test]
fn a_usage_error_is_one_line_with_exit_2_and_help_states_the_exit_statuses() {
    for args in [
        &["--bogus"][..],
        &["--bus", "mem:x"][..],
        &["--bus", "mem:x", "--experiment", "x.toml", "--clock", "fast"][..],
    ] {
        let (code, err) = run(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("srx-sim-ecu: error: "), "{args:?}: {err}");
        assert!(err.trim_end().ends_with("(see srx-sim-ecu --help)"), "{args:?}: {err}");
    }
    for flag in ["--help", "--version"] {
        assert_eq!(run(&[flag]).0, 0, "{flag}");
    }
    let help = Command::new(env!("CARGO_BIN_EXE_srx-sim-ecu"))
        .arg("--help")
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains("Exit status:") && help.contains("  2  bad input"),
        "{help}"
    );
}

/// A shipped file of `experiments/` by its path there.
fn shipped_file(rel: &str) -> String {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../experiments")
        .join(rel)
        .display()
        .to_string()
}

#[test]
fn drive_emulations_refuse_a_key_and_the_browser_person_in_one_line() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let key = tmp.path().join("key.hex");
    std::fs::write(&key, "0f1e2d3c4b5a69788796a5b4c3d2e1f0\n").unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    for (file, joints) in [("mit/setpoint.toml", "mit"), ("odrive/visual-tracking.toml", "odrive")] {
        let exp = shipped_file(file);
        let (code, err) = run(&["--bus", "mem:x", "--experiment", &exp, "--key", key.to_str().unwrap()]);
        one_error_line(code, &err);
        assert!(
            err.contains(&format!(
                "--key: [arm] joints = \"{joints}\" has no authenticated commands"
            )),
            "{err}"
        );
        let (code, err) = run(&["--bus", "mem:x", "--experiment", &exp, "--person", "browser"]);
        one_error_line(code, &err);
        assert!(
            err.contains("--person browser: not available with [arm] joints"),
            "{err}"
        );
    }
}

#[test]
fn an_odrive_or_mit_experiment_serves_the_emulated_drives_until_sigterm() {
    for (file, joints, clock) in [
        ("mit/setpoint.toml", "mit", "lockstep"),
        ("odrive/setpoint.toml", "odrive", "realtime"),
    ] {
        let exp = shipped_file(file);
        let child = Command::new(env!("CARGO_BIN_EXE_srx-sim-ecu"))
            .args(["--bus", "mem:alone", "--experiment", &exp, "--clock", clock])
            .env("NO_COLOR", "1")
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(300));
        // SAFETY: kill(2) on our own child's pid.
        let rc = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        assert_eq!(rc, 0);
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{:?}: {err}", out.status);
        assert!(
            err.contains(&format!("two emulated {joints} drives")) && err.contains("waiting for Sync"),
            "{err}"
        );
        assert!(err.contains("stopped: t = 0.000 s"), "{err}");
    }
}
