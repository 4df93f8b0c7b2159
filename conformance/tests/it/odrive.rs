//! `--backend odrive` against the emulated ODrive drives: every step passes
//! against drives that follow the vendor's documents, and the step of the
//! one rule a fake drive breaks fails.

use srx_driver::bus::SystemClock;
use srx_driver::bus::mem::MemBus;
use srx_ecu_conformance::odrive::{OdriveOptions, run_odrive};
use srx_ecu_conformance::report::{Report, Verdict};
use srx_sim_ecu::SimConfig;
use srx_sim_ecu::drives::odrive::{Injection, OdriveArm};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

const TEXT: &str = include_str!("../../../experiments/odrive/setpoint.toml");

fn check(arm: impl FnOnce(OdriveArm) -> OdriveArm) -> Report {
    let cfg = SimConfig::parse(TEXT, Path::new("experiments/odrive/setpoint.toml")).expect("config");
    let bus = MemBus::new("odrive-conformance", Arc::new(SystemClock));
    let mut suite = bus.endpoint();
    let mut sim = bus.endpoint();
    drop(bus);
    let stop = Arc::new(AtomicBool::new(false));
    let mut emulated = arm(OdriveArm::new(&cfg, 3));
    let sim_stop = stop.clone();
    let t = std::thread::spawn(move || {
        let _ = srx_sim_ecu::drives::run(&mut sim, &mut emulated, Duration::from_millis(10), &sim_stop);
    });
    let never = AtomicBool::new(false);
    let report = run_odrive(&mut suite, &OdriveOptions::default(), &[], &never);
    stop.store(true, Ordering::Release);
    drop(suite);
    t.join().expect("emulation");
    report
}

#[test]
fn the_emulated_odrives_pass_every_step() {
    let r = check(|a| a);
    assert_eq!(r.steps.len(), 6, "{}", r.table());
    assert!(r.passed(), "{}", r.table());
    assert!(r.steps.iter().all(|s| s.result == Verdict::Pass), "{}", r.table());
}

#[test]
fn a_drive_without_its_watchdog_fails_the_watchdog_step_only() {
    let r = check(|a| a.inject(1, Injection::NoWatchdog));
    assert!(!r.passed(), "{}", r.table());
    let failed: Vec<&str> = r
        .steps
        .iter()
        .filter(|s| s.result == Verdict::Fail)
        .map(|s| s.name.as_str())
        .collect();
    assert_eq!(failed, ["watchdog"], "{}", r.table());
}

#[test]
fn a_drive_that_ignores_estop_fails_the_estop_step() {
    let r = check(|a| a.inject(0, Injection::IgnoresEstop));
    let estop = r.step("estop").expect("estop step");
    assert_eq!(estop.result, Verdict::Fail, "{}", r.table());
    assert!(estop.seen.as_deref().unwrap_or("").contains("node 8"), "{}", r.table());
}
