//! `--backend mit` against the emulated MIT-mode motors: every step passes
//! against motors that follow the manual, and the step of the one rule a
//! fake motor breaks fails.

use srx_driver::bus::SystemClock;
use srx_driver::bus::mem::MemBus;
use srx_drives::mit::MotorError;
use srx_ecu_conformance::mit::{MIT_STEPS, MitOptions, run_mit};
use srx_ecu_conformance::report::{Report, Verdict};
use srx_sim_ecu::SimConfig;
use srx_sim_ecu::drives::mit::{MitArm, MitInjection};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

const TEXT: &str = include_str!("../../../experiments/mit/setpoint.toml");

fn check(arm: impl FnOnce(MitArm) -> MitArm) -> Report {
    let cfg = SimConfig::parse(TEXT, Path::new("experiments/mit/setpoint.toml")).expect("config");
    let bus = MemBus::new("mit-conformance", Arc::new(SystemClock));
    let mut suite = bus.endpoint();
    let mut sim = bus.endpoint();
    drop(bus);
    let stop = Arc::new(AtomicBool::new(false));
    let mut emulated = arm(MitArm::new(&cfg, 3));
    let sim_stop = stop.clone();
    let t = std::thread::spawn(move || {
        let _ = srx_sim_ecu::drives::run(&mut sim, &mut emulated, Duration::from_millis(10), &sim_stop);
    });
    let never = AtomicBool::new(false);
    let report = run_mit(&mut suite, &MitOptions::default(), &[], &never);
    stop.store(true, Ordering::Release);
    drop(suite);
    t.join().expect("emulation");
    report
}

fn failed(r: &Report) -> Vec<&str> {
    r.steps
        .iter()
        .filter(|s| s.result == Verdict::Fail)
        .map(|s| s.name.as_str())
        .collect()
}

#[test]
fn the_emulated_motors_pass_every_step() {
    let r = check(|a| a);
    assert_eq!(r.steps.len(), MIT_STEPS.len(), "{}", r.table());
    assert!(r.passed(), "{}", r.table());
    assert!(r.steps.iter().all(|s| s.result == Verdict::Pass), "{}", r.table());
    // The replies were counted: one per frame, both motors.
    let one = r.step("one-reply").expect("one-reply");
    assert!(
        one.seen
            .as_deref()
            .unwrap_or("")
            .contains("motor 2: 500 frames, 500 replies"),
        "{}",
        r.table()
    );
}

#[test]
fn a_motor_that_keeps_its_torque_after_exit_fails_the_torque_off_step_only() {
    let r = check(|a| a.inject(1, MitInjection::IgnoresExit));
    assert_eq!(failed(&r), ["torque-off"], "{}", r.table());
    let seen = r.step("torque-off").and_then(|s| s.seen.clone()).unwrap_or_default();
    assert!(seen.contains("motor 2: law"), "{seen}");
}

#[test]
fn a_motor_with_a_watchdog_the_manual_does_not_have_fails_the_held_command_step_only() {
    // 50 ms at 500 Hz: shorter than the step's 300 ms of silence.
    let r = check(|a| a.inject(0, MitInjection::DropsCommandAfterSyncs(25)));
    assert_eq!(failed(&r), ["held-command"], "{}", r.table());
}

#[test]
fn a_motor_reporting_a_fault_fails_the_error_code_step_naming_the_manuals_name() {
    let r = check(|mut a| {
        a.motor_mut(0).inject_fault(MotorError::OverTemperature);
        a
    });
    let step = r.step("error-code").expect("error-code step");
    assert_eq!(step.result, Verdict::Fail, "{}", r.table());
    let seen = step.seen.as_deref().unwrap_or("");
    assert!(seen.contains("motor 1: over temperature"), "{seen}");
}
