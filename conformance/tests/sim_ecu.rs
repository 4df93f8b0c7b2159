//! The simulated ECU (srx-sim-ecu, lockstep, on a memory bus) passes every
//! step of the suite, the motion steps included.

mod support;

use srx_ecu_conformance::report::Verdict;
use srx_ecu_conformance::steps::STEPS;
use srx_ecu_conformance::{Options, run};
use std::sync::atomic::AtomicBool;
use support::{EcuThread, bus, config};

#[test]
fn the_simulated_ecu_passes_every_step() {
    let (_bus, ecu_ep, mut ep) = bus("conformance-sim");
    let ecu = EcuThread::sim(ecu_ep, config());
    let report = run(&mut ep, &Options::default(), &AtomicBool::new(false));
    ecu.stop();
    let report = report.unwrap_or_else(|e| panic!("{e}"));
    let table = report.table();
    println!("{table}");
    assert_eq!(report.aborted, None, "{table}");
    let names: Vec<&str> = report.steps.iter().map(|s| s.name.as_str()).collect();
    let all: Vec<&str> = STEPS.iter().map(|s| s.name).collect();
    assert_eq!(names, all, "every step ran, in order");
    for s in &report.steps {
        assert_eq!(s.result, Verdict::Pass, "step {}: {}\n{table}", s.name, s.detail_line());
    }
    assert!(report.passed());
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
    let ecu = EcuThread::sim_with(ecu_ep, cfg, srx_sim_ecu::PhysicsClock::Realtime);
    let opts = Options {
        rate_hz: 100.0,
        ..Options::default()
    };
    let report = run(&mut ep, &opts, &AtomicBool::new(false));
    ecu.stop();
    let report = report.unwrap_or_else(|e| panic!("{e}"));
    let table = report.table();
    println!("{table}");
    for s in &report.steps {
        assert_eq!(s.result, Verdict::Pass, "step {}: {}\n{table}", s.name, s.detail_line());
    }
}
