//! The conformance suite on a real vcan0: `srx-sim-ecu` (lockstep) and
//! `srx-ecu-conformance` as separate processes inside the VM
//! (`tests/vm/scenarios/conformance.sh`), `candump -L` as the witness. The
//! simulated ECU passes every step of the suite, the motion steps included
//! (without keys `auth-rejections` is skipped; with the same `--key` for both,
//! `estop-same-sequence` is, and `auth-rejections` passes); the suite saw every
//! EcuStatus the bus carried.
//!
//! Run with `bash tests/vm/run-tests.sh` (or, after `tests/vm/setup.sh` and
//! `cargo build --release -p srx-app -p srx-ecu-conformance`:
//! `SRX_BIN_DIR=target/release cargo test -p srx-tests --test it vcan_conformance:: -- --ignored --nocapture`).

use std::path::{Path, PathBuf};
use std::time::Duration;

use srx_ecu_conformance::steps::{AUTH_NEEDS_A_KEY, SAME_SEQUENCE_UNDER_A_KEY, STEPS};
use srx_tests::capture::{Capture, ECU_STATUS_ID};
use srx_tests::vm::{VmOptions, bin_dir, run_on_vcan_with, workspace_root};

/// The whole VM run, boot included.
const TIMEOUT: Duration = Duration::from_secs(280);
/// The suite's own run inside it \[s\].
const SUITE_TIMEOUT_S: &str = "200";

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn the_simulated_ecu_passes_every_conformance_step_on_vcan0() {
    conformance_on_vcan0(false);
}

#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn with_the_same_key_the_simulated_ecu_passes_every_conformance_step_on_vcan0_auth_included() {
    conformance_on_vcan0(true);
}

/// One VM run of the scenario, both given a fresh key if `keyed`.
fn conformance_on_vcan0(keyed: bool) {
    let bin = bin_dir(
        &["srx-ecu-conformance", "srx-sim-ecu", "srx-controller"],
        &["srx-app", "srx-ecu-conformance"],
    );
    let root = workspace_root();
    let name = if keyed {
        "vcan_conformance_keyed"
    } else {
        "vcan_conformance"
    };
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let script = root.join("tests/vm/scenarios/conformance.sh");
    let exp = root.join("tests/data/conformance.toml");
    let (out_s, script_s, exp_s) = (
        out.display().to_string(),
        script.display().to_string(),
        exp.display().to_string(),
    );
    let cmd = ["bash", &script_s, &out_s, &exp_s, SUITE_TIMEOUT_S];
    let opts = VmOptions::new(TIMEOUT)
        .out_dir(&out)
        .env("SRX_BIN_DIR", &bin.display().to_string())
        .env("NO_COLOR", "1")
        .env("CONFORMANCE_KEYED", if keyed { "1" } else { "0" })
        .env("RUST_LOG", "info");
    let vm = run_on_vcan_with(&cmd, &opts).unwrap_or_else(|e| panic!("the conformance scenario: {e}"));
    let steps = read(&out.join("steps.log"));
    let table = read(&out.join("suite.stdout"));
    eprintln!(
        "conformance on vcan0: VM wall time {:.1} s ({:?})\n{steps}\n{table}",
        vm.wall.as_secs_f64(),
        vm.mode
    );
    assert!(
        vm.success(),
        "the scenario could not carry out its steps (status {}): {}\nsteps:\n{steps}",
        vm.status,
        vm.stderr
    );
    let ctx = format!(
        "suite stdout:\n{table}\nsuite stderr:\n{}\nECU log tail:\n{}",
        read(&out.join("suite.stderr")),
        read(&out.join("ecu.stderr"))
            .lines()
            .rev()
            .take(5)
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert_eq!(
        read(&out.join("suite.rc")).trim(),
        "0",
        "the suite's exit status\n{ctx}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&read(&out.join("report.json"))).unwrap_or_else(|e| panic!("report.json: {e}\n{ctx}"));
    assert_eq!(report["bus"], "vcan0", "{ctx}");
    assert_eq!(report["authenticated"], keyed, "{ctx}");
    assert_eq!(report["aborted"], serde_json::Value::Null, "{ctx}");
    let ran: Vec<&str> = report["steps"]
        .as_array()
        .map(|a| a.iter().filter_map(|s| s["name"].as_str()).collect())
        .unwrap_or_default();
    let all: Vec<&str> = STEPS.iter().map(|s| s.name).collect();
    assert_eq!(ran, all, "every step ran, in order\n{ctx}");
    // The one step each way that does not apply, with its reason.
    let (skipped, why) = if keyed {
        ("estop-same-sequence", SAME_SEQUENCE_UNDER_A_KEY)
    } else {
        ("auth-rejections", AUTH_NEEDS_A_KEY)
    };
    for s in report["steps"].as_array().into_iter().flatten() {
        if s["name"] == skipped {
            assert_eq!(s["result"], "skipped", "step {}: {}\n{ctx}", s["name"], s["detail"]);
            assert_eq!(s["detail"], why, "{ctx}");
        } else {
            assert_eq!(s["result"], "pass", "step {}: {}\n{ctx}", s["name"], s["detail"]);
        }
    }
    // The witness: candump lost nothing, and the suite saw every EcuStatus on
    // the bus (a lockstep ECU sends none before the first Sync or after the last).
    let cap = Capture::read(out.join("capture.log")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cap.dropped, 0, "candump lost frames");
    let on_bus = cap.frames.iter().filter(|f| f.frame.id == ECU_STATUS_ID).count() as u64;
    assert_eq!(
        report["suite"]["statuses"].as_u64(),
        Some(on_bus),
        "EcuStatus frames: the suite's count against the capture's\n{ctx}"
    );
    eprintln!(
        "conformance on vcan0{}: {} steps passed, 1 skipped ({skipped}); {} cycles, {on_bus} EcuStatus frames (capture and suite agree)",
        if keyed { " with --key" } else { "" },
        all.len() - 1,
        report["suite"]["cycles"]
    );
}
