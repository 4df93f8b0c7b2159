//! The period loop against the real simulated ECU (`srx_sim_ecu`) on the
//! in-process memory bus, lockstep: the two sides of the protocol agree (the
//! ECU rejects none of our commands, we see no E2E error), the arm moves
//! under the paper's law, and a lockstep run is reproducible.

use crate::support::KeptStates;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{self, ClockMode, Outcome, RecordSink, RunResult};
use srx_controller::paper_law::PaperLaw;
use srx_driver::bus::SystemClock;
use srx_driver::bus::mem::MemBus;
use srx_sim_ecu::SimConfig;
use srx_testkit::EcuThread;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The experiment files the demo and the processes use, run for `duration_s`.
fn configs(file: &str, duration_s: f64) -> (ControllerConfig, SimConfig) {
    let path = srx_testkit::experiment_path(file);
    let mut ctl = ControllerConfig::load(&path).unwrap();
    let mut sim = SimConfig::load(&path).unwrap();
    ctl.experiment.duration_s = duration_s;
    sim.experiment.duration_s = duration_s;
    (ctl, sim)
}

fn run_once(name: &str, file: &str, duration_s: f64, sink: &mut dyn RecordSink) -> RunResult {
    let (ctl_cfg, sim_cfg) = configs(file, duration_s);
    let bus = MemBus::new(name, Arc::new(SystemClock));
    let mut ctl = bus.endpoint();
    let ecu = EcuThread::spawn(bus.endpoint(), sim_cfg);
    let mut law = PaperLaw::new(ctl_cfg.law().unwrap());
    let stop = AtomicBool::new(false);
    let mut loop_cfg = ctl_cfg.loop_config(ClockMode::Lockstep, false);
    loop_cfg.confirmed = true; // the test confirms enabling for the operator
    let r = cycle::run(&mut ctl, &mut law, sink, ctl_cfg.safety_limits(), &loop_cfg, &stop);
    ecu.stop().unwrap();
    r
}

#[test]
fn lockstep_runs_of_both_experiments_against_the_sim_ecu_complete_and_both_sides_agree() {
    // Visual tracking: its first two seconds (arming, the person pulls the
    // passive arm into the camera's view at about 1.45 s, the robot takes over).
    for (file, duration_s) in [("setpoint.toml", 2.0), ("visual-tracking.toml", 2.0)] {
        both_sides_agree(file, duration_s);
    }
}

fn both_sides_agree(file: &str, duration_s: f64) {
    let mut keep = KeptStates::default();
    let r = run_once(&format!("ctl-sim-{file}"), file, duration_s, &mut keep);
    assert_eq!(r.outcome, Outcome::Completed, "{file}: {:?}\n{}", r.outcome, r.stats);
    assert!(r.reached_enabled);
    assert_eq!(r.stats.cycles, (duration_s * 500.0) as u64);
    assert_eq!(r.stats.missed, 0, "{}", r.stats);
    assert!(r.stats.e2e.iter().all(|e| e.total() == 0), "{}", r.stats);
    let ecu = r.stats.last_ecu_status.expect("the ECU reported its status");
    assert_eq!(
        (
            ecu.rejected_crc,
            ecu.rejected_counter,
            ecu.rejected_limit,
            ecu.rejected_state,
            ecu.command_timeouts
        ),
        (0, 0, 0, 0, 0),
        "the ECU rejected some of our commands: {ecu:?}"
    );
    // The arm moved under the law's torque.
    let first = keep
        .states
        .iter()
        .find(|s| s.tau_applied.is_some())
        .expect("torque applied");
    let last = keep.states.last().unwrap();
    let dq = (last.inputs.q[0] - first.inputs.q[0]).abs() + (last.inputs.q[1] - first.inputs.q[1]).abs();
    assert!(dq > 1e-3, "{file}: the arm did not move: {dq}");
}

#[test]
fn lockstep_runs_against_the_sim_ecu_are_reproducible() {
    let (mut a, mut b) = (KeptStates::default(), KeptStates::default());
    let ra = run_once("ctl-sim-b1", "setpoint.toml", 1.0, &mut a);
    let rb = run_once("ctl-sim-b2", "setpoint.toml", 1.0, &mut b);
    assert_eq!(ra.outcome, Outcome::Completed);
    assert_eq!(rb.outcome, Outcome::Completed);
    assert_eq!(a.states.len(), b.states.len());
    for (x, y) in a.states.iter().zip(&b.states) {
        assert_eq!(
            (x.cycle, x.state, x.inputs.q, x.output.tau),
            (y.cycle, y.state, y.inputs.q, y.output.tau)
        );
    }
}
