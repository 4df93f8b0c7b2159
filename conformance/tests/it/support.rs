//! The suite's set-up: the simulated ECU's configuration and the memory bus
//! it answers on (the ECU on its thread is [`srx_testkit::EcuThread`]).

use srx_arm::experiment::ExperimentSection;
use srx_driver::bus::SystemClock;
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_sim_ecu::SimConfig;
use std::sync::Arc;

/// The simulator's defaults (no person, the arm at rest), a long experiment
/// (the ECU must not end while the suite runs), 500 Hz.
pub fn config() -> SimConfig {
    SimConfig::with_experiment(ExperimentSection {
        name: "conformance".into(),
        description: String::new(),
        duration_s: 3600.0,
        rate_hz: 500.0,
    })
}

/// A memory bus named `name` (wall-clock stamps) with two endpoints: the
/// ECU's and the suite's.
pub fn bus(name: &str) -> (MemBus, MemEndpoint, MemEndpoint) {
    let bus = MemBus::new(name, Arc::new(SystemClock));
    let (a, b) = (bus.endpoint(), bus.endpoint());
    (bus, a, b)
}
