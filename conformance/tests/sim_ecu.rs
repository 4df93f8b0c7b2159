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
