//! The simulated ECU (srx-sim-ecu, lockstep, on a memory bus) passes every
//! step of the suite, the motion steps included: without keys (the
//! authentication step skipped) and with the ECU's key (the authentication
//! step run); with another key than the ECU's the suite fails, saying why,
//! and ends.

use crate::support::{bus, config};
use srx_driver::bus::mem::MemEndpoint;
use srx_driver::secoc::Key;
use srx_ecu_conformance::report::{Report, Verdict};
use srx_ecu_conformance::steps::{AUTH_NEEDS_A_KEY, SAME_SEQUENCE_UNDER_A_KEY, STEPS};
use srx_ecu_conformance::{Options, run};
use srx_sim_ecu::PhysicsClock;
use srx_testkit::EcuThread;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

const ECU_KEY: Key = Key::from_bytes([
    0x2b, 0x7e, 0x15, 0x16, 0x28, 0xae, 0xd2, 0xa6, 0xab, 0xf7, 0x15, 0x88, 0x09, 0xcf, 0x4f, 0x3c,
]);
const OTHER_KEY: Key = Key::from_bytes([0x5a; 16]);

/// The longest a run may take before the test calls it a hang (the whole
/// suite takes well under a minute in process).
const HANG: Duration = Duration::from_secs(300);

/// Runs the suite with `opts` on the suite's endpoint, on a thread, and
/// fails the test if it has not ended within [`HANG`].
fn run_bounded(mut ep: MemEndpoint, opts: Options) -> Report {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let r = run(&mut ep, &opts, &AtomicBool::new(false));
        let _ = tx.send(r);
    });
    let report = rx
        .recv_timeout(HANG)
        .unwrap_or_else(|_| panic!("the suite did not end within {HANG:?}"));
    let report = report.unwrap_or_else(|e| panic!("{e}"));
    println!("{}", report.table());
    report
}

/// Runs the whole suite against the simulated ECU, each with its key (or none).
fn run_keyed(name: &str, ecu_key: Option<Key>, suite_key: Option<Key>, only: &[&str]) -> Report {
    let (_bus, ecu_ep, ep) = bus(name);
    let ecu = EcuThread::spawn_keyed(ecu_ep, config(), ecu_key);
    let opts = Options {
        key: suite_key,
        only: only.iter().map(|s| s.to_string()).collect(),
        ..Options::default()
    };
    let report = run_bounded(ep, opts);
    let _ = ecu.stop();
    report
}

/// Every step ran, in order, and each passed but `skipped` (name, reason).
fn assert_all_pass_but(report: &Report, skipped: (&str, &str)) {
    let table = report.table();
    assert_eq!(report.aborted, None, "{table}");
    let names: Vec<&str> = report.steps.iter().map(|s| s.name.as_str()).collect();
    let all: Vec<&str> = STEPS.iter().map(|s| s.name).collect();
    assert_eq!(names, all, "every step ran, in order");
    for s in &report.steps {
        if s.name == skipped.0 {
            assert_eq!(
                s.result,
                Verdict::Skipped,
                "step {}: {}\n{table}",
                s.name,
                s.detail_line()
            );
            assert_eq!(s.detail, skipped.1, "{table}");
        } else {
            assert_eq!(s.result, Verdict::Pass, "step {}: {}\n{table}", s.name, s.detail_line());
        }
    }
    assert!(report.passed());
}

#[test]
fn without_keys_the_simulated_ecu_passes_every_step_and_the_auth_step_is_skipped() {
    let report = run_keyed("conformance-sim", None, None, &[]);
    assert!(!report.authenticated);
    assert_all_pass_but(&report, ("auth-rejections", AUTH_NEEDS_A_KEY));
}

#[test]
fn with_the_ecus_key_the_suite_passes_every_step_the_auth_step_included() {
    let report = run_keyed("conformance-sim-keyed", Some(ECU_KEY), Some(ECU_KEY), &[]);
    assert!(report.authenticated);
    assert!(report.table().contains("commands authenticated (--key)"));
    // The one step whose point is a repeated Sequence, which a key makes a replay.
    assert_all_pass_but(&report, ("estop-same-sequence", SAME_SEQUENCE_UNDER_A_KEY));
    let auth = report
        .step("auth-rejections")
        .map(|s| s.detail.clone())
        .unwrap_or_default();
    assert!(
        auth.contains("RejectedAuth +1 each") && auth.contains("still Ready"),
        "{auth}"
    );
}

#[test]
fn with_another_key_than_the_ecus_the_suite_fails_saying_so_and_ends() {
    let only = ["power-up-latch", "reset-ack", "auth-rejections", "e2e-whole-run"];
    let report = run_keyed("conformance-sim-wrong-key", Some(ECU_KEY), Some(OTHER_KEY), &only);
    let table = report.table();
    assert_eq!(report.aborted, None, "the ECU answered throughout: {table}");
    assert!(!report.passed(), "{table}");
    for name in ["power-up-latch", "reset-ack", "auth-rejections"] {
        let s = report.step(name).unwrap_or_else(|| panic!("no {name}: {table}"));
        assert_eq!(s.result, Verdict::Fail, "{name}: {table}");
        let seen = s.seen.clone().unwrap_or_default();
        assert!(
            seen.contains("RejectedAuth") && seen.contains("give the suite the ECU's key with --key"),
            "{name} names the cause and the remedy: {seen}"
        );
    }
    // What does not depend on commands still passes: the suite itself is sound.
    assert_eq!(
        report.step("e2e-whole-run").map(|s| s.result),
        Some(Verdict::Pass),
        "{table}"
    );
}

#[test]
fn a_keyed_ecu_refuses_the_unkeyed_suite_and_the_suite_says_to_give_it_the_key() {
    let only = ["power-up-latch", "auth-rejections"];
    let report = run_keyed("conformance-sim-no-suite-key", Some(ECU_KEY), None, &only);
    let table = report.table();
    let s = report.step("power-up-latch").unwrap_or_else(|| panic!("{table}"));
    assert_eq!(s.result, Verdict::Fail, "{table}");
    assert!(s.seen.clone().unwrap_or_default().contains("--key"), "{table}");
    assert_eq!(
        report.step("auth-rejections").map(|s| s.result),
        Some(Verdict::Skipped),
        "{table}"
    );
}

/// The same ECU keeping realtime physics (wall time, as a real ECU does), at
/// 100 Hz (a 30 ms watchdog). Ignored: it shares this machine's cores with
/// the suite, and on a loaded machine a stall of the suite longer than the
/// watchdog rightly stops it, whatever the suite's retries.
#[test]
#[ignore = "timing: a realtime ECU on the same machine as the suite; run on an unloaded machine with --ignored"]
fn the_realtime_simulated_ecu_passes_every_step_at_100_hz() {
    let (_bus, ecu_ep, mut ep) = bus("conformance-sim-realtime");
    let mut cfg = config();
    cfg.experiment.rate_hz = 100.0;
    let ecu = EcuThread::spawn_with(ecu_ep, cfg, PhysicsClock::Realtime, None);
    let opts = Options {
        rate_hz: 100.0,
        ..Options::default()
    };
    let report = run(&mut ep, &opts, &AtomicBool::new(false));
    let _ = ecu.stop();
    let report = report.unwrap_or_else(|e| panic!("{e}"));
    let table = report.table();
    println!("{table}");
    for s in &report.steps {
        if s.name == "auth-rejections" {
            continue;
        }
        assert_eq!(s.result, Verdict::Pass, "step {}: {}\n{table}", s.name, s.detail_line());
    }
}
