//! The command line: its help says what it does to an arm, --list names
//! every step, bad input is one clear line and exit status 2, and a run
//! prints the table, writes the JSON report and fails when the ECU does.

use srx_ecu_conformance::steps::STEPS;
use std::process::Command;

fn suite() -> Command {
    Command::new(env!("CARGO_BIN_EXE_srx-ecu-conformance"))
}

#[test]
fn help_says_to_run_it_only_with_the_motors_off_or_the_arm_clamped_and_names_the_torques() {
    let out = suite().arg("--help").output().unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "motors powered off or the arm clamped",
        "--no-motion",
        "0.5 N m on joint 1",
        "81.9 N m",
        "3 N m on",
        "--bus",
        "--rate-hz",
        "--report",
        "--only",
        "--list",
        "--key",
    ] {
        assert!(help.contains(needle), "--help lacks {needle:?}:\n{help}");
    }
}

#[test]
fn list_names_every_step_and_marks_those_that_move_the_arm() {
    let out = suite().arg("--list").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for s in STEPS {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{} ", s.name)))
            .unwrap_or_else(|| panic!("--list lacks {}:\n{text}", s.name));
        assert_eq!(line.contains("[moves the arm]"), s.motion, "{line}");
    }
}

#[test]
fn bad_input_is_one_line_and_exit_status_2() {
    for (args, needle) in [
        (vec!["--bus", "vcan0"], "no scheme"),
        (vec!["--bus", "mem:x", "--only", "no-such-step"], "no such step"),
        (vec!["--bus", "mem:x", "--rate-hz", "5000"], "between 100 and 1000 Hz"),
        (vec![], "--bus is required"),
        (
            vec!["--bus", "mem:x", "--report", "/nonexistent-dir/r.json"],
            "--report /nonexistent-dir/r.json",
        ),
    ] {
        let out = suite().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
}

#[cfg(unix)]
#[test]
fn a_key_file_others_can_read_or_that_is_malformed_is_one_line_with_the_remedy_and_exit_status_2() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let key = dir.join("ecu.key");
    std::fs::write(&key, "00112233445566778899aabbccddeeff\n").unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let args = ["--bus", "mem:x", "--key", key.to_str().unwrap()];
    for (content, mode, needle) in [
        (None, 0o644, "chmod 600"),
        (Some("0011\n"), 0o600, "32 hex digits"),
        (Some("not hex at all, not hex at all!!\n"), 0o600, "hex digit"),
    ] {
        if let Some(c) = content {
            std::fs::write(&key, c).unwrap();
        }
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(mode)).unwrap();
        let out = suite().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(
            err.contains("--key") && err.contains("ecu.key") && err.contains(needle),
            "{err}"
        );
        assert!(
            !err.contains("00112233") && !err.contains("not hex"),
            "the key leaked: {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    let out = suite()
        .args(["--bus", "mem:x", "--key"])
        .arg(dir.join("absent.key"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("absent.key") && err.contains("cannot read"), "{err}");
}

#[test]
fn a_bus_without_an_ecu_fails_the_run_and_the_report_says_so() {
    // mem: inside this process: nothing answers the Syncs.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let json = dir.join("report.json");
    let out = suite()
        .args(["--bus", "mem:nobody", "--answer-timeout-ms", "5", "--report"])
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    let first = stdout
        .lines()
        .find(|l| l.starts_with("power-up-latch "))
        .unwrap_or_else(|| panic!("no table:\n{stdout}"));
    assert!(
        first.contains("FAIL") && first.contains("answered none of 10 Syncs"),
        "{first}"
    );
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["summary"]["failed"], 1);
    assert_eq!(report["steps"][0]["result"], "fail");
    assert_eq!(report["steps"][1]["result"], "skipped");
    assert_eq!(report["steps"].as_array().map(Vec::len), Some(STEPS.len()));
    assert!(report["aborted"].as_str().is_some_and(|a| a.contains("Syncs")));
}

#[test]
fn a_usage_error_is_one_line_with_exit_2_and_a_pointer_to_help() {
    for args in [&["--bogus"][..], &["--bus", "mem:x", "--rate-hz", "fast"][..]] {
        let out = suite().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("srx-ecu-conformance: error: "), "{args:?}: {err}");
        assert!(
            err.trim_end().ends_with("(see srx-ecu-conformance --help)"),
            "{args:?}: {err}"
        );
    }
    assert_eq!(suite().arg("--version").output().unwrap().status.code(), Some(0));
    let help = suite().arg("--help").output().unwrap();
    assert!(String::from_utf8_lossy(&help.stdout).contains("a usage\nerror"));
}

#[test]
fn backend_mit_bad_input_ends_in_one_line_naming_the_option_after_the_safety_note() {
    for (args, needle) in [
        (
            vec!["--nodes", "1,1"],
            "--nodes 1,1 --master-id 0: two different motor ids",
        ),
        (vec!["--nodes", "0,2"], "neither the master id"),
        (vec!["--nodes", "1,2,3"], "--nodes: 3 node ids given, two needed"),
        (
            vec!["--model", "AK10-9"],
            "--model AK10-9: not a known model (known: AK80-9)",
        ),
        (vec!["--master-id", "4096"], "--master-id 4096: an 11-bit CAN id"),
    ] {
        let out = suite()
            .args(["--backend", "mit", "--bus", "mem:x"])
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.starts_with("SAFETY (--backend mit)"), "{args:?}: {err}");
        let last = err.trim().lines().last().unwrap_or("");
        assert!(last.starts_with("srx-ecu-conformance: "), "{args:?}: {err}");
        assert!(last.contains(needle), "{args:?}: {last}");
    }
}
