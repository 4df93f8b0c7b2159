//! The simulated ECU on a thread, answering on a memory bus, for the suite's tests.

use srx_arm::experiment::ExperimentSection;
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, SystemClock};
use srx_driver::frame::TimedFrame;
use srx_driver::secoc::Key;
use srx_sim_ecu::{PhysicsClock, RunOptions, SimConfig, SimEcu};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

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

/// An ECU answering on its endpoint until stopped.
pub struct EcuThread {
    quit: Arc<AtomicBool>,
    handle: JoinHandle<()>,
}

impl EcuThread {
    /// The real simulated ECU and its I/O shell ([`srx_sim_ecu::run`]), lockstep.
    pub fn sim(ep: MemEndpoint, cfg: SimConfig) -> EcuThread {
        EcuThread::sim_with(ep, cfg, PhysicsClock::Lockstep)
    }

    /// The same, keeping time by `clock`.
    pub fn sim_with(ep: MemEndpoint, cfg: SimConfig, clock: PhysicsClock) -> EcuThread {
        EcuThread::sim_keyed(ep, cfg, clock, None)
    }

    /// The same, authenticating commands with `key` if given (`srx-sim-ecu --key`).
    pub fn sim_keyed(mut ep: MemEndpoint, cfg: SimConfig, clock: PhysicsClock, key: Option<Key>) -> EcuThread {
        let quit = Arc::new(AtomicBool::new(false));
        let stop = quit.clone();
        let handle = std::thread::spawn(move || {
            let mut ecu = SimEcu::new(&cfg, 7, clock);
            if let Some(k) = &key {
                ecu = ecu.with_key(k);
            }
            let opts = RunOptions {
                exit_at_end: false,
                ..RunOptions::default()
            };
            if let Err(e) = srx_sim_ecu::run(&mut ep, &mut ecu, &opts, &stop) {
                eprintln!("the simulated ECU's bus failed: {e}");
            }
        });
        EcuThread { quit, handle }
    }

    /// A broken ECU: the simulated one behind `filter`, which sees each frame
    /// the ECU would receive (and the ECU as it is) and returns the frames the
    /// ECU receives instead.
    pub fn broken<F>(ep: MemEndpoint, cfg: SimConfig, filter: F) -> EcuThread
    where
        F: FnMut(&SimEcu, TimedFrame) -> Vec<TimedFrame> + Send + 'static,
    {
        EcuThread::broken_keyed(ep, cfg, None, filter)
    }

    /// The same, the ECU authenticating commands with `key` if given.
    pub fn broken_keyed<F>(mut ep: MemEndpoint, cfg: SimConfig, key: Option<Key>, mut filter: F) -> EcuThread
    where
        F: FnMut(&SimEcu, TimedFrame) -> Vec<TimedFrame> + Send + 'static,
    {
        let quit = Arc::new(AtomicBool::new(false));
        let stop = quit.clone();
        let handle = std::thread::spawn(move || {
            let mut ecu = SimEcu::new(&cfg, 7, PhysicsClock::Lockstep);
            if let Some(k) = &key {
                ecu = ecu.with_key(k);
            }
            let mut out = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                match ep.recv(Duration::from_millis(20)) {
                    Ok(Some(tf)) => {
                        for f in filter(&ecu, tf) {
                            ecu.handle(&f, &mut |x| out.push(x));
                        }
                        for f in out.drain(..) {
                            if ep.send(&f).is_err() {
                                return;
                            }
                        }
                    }
                    Ok(None) => {}
                    Err(_) => return,
                }
            }
        });
        EcuThread { quit, handle }
    }

    /// Stop the ECU and wait for its thread.
    pub fn stop(self) {
        self.quit.store(true, Ordering::Relaxed);
        let _ = self.handle.join();
    }
}
