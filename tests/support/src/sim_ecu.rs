//! The real simulated ECU (`srx_sim_ecu`) on its own thread, for the tests
//! that run the period loop against it over the in-process memory bus; and
//! the plant's energy along an unforced motion, for the energy tests.

use srx_arm::model::Vec2;
use srx_driver::bus::{Bus, BusError};
use srx_driver::secoc::Key;
use srx_sim_ecu::plant::Plant;
use srx_sim_ecu::{PhysicsClock, RunOptions, RunSummary, SimConfig, SimEcu};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

/// A simulated ECU serving one bus endpoint until [`EcuThread::stop`].
pub struct EcuThread {
    quit: Arc<AtomicBool>,
    handle: JoinHandle<Result<RunSummary, BusError>>,
}

impl EcuThread {
    /// Starts the ECU of `cfg` (noise seed 7, lockstep physics, not ending
    /// by itself at the experiment's end) answering on `ep`.
    pub fn spawn<B: Bus + Send + 'static>(ep: B, cfg: SimConfig) -> Self {
        Self::spawn_keyed(ep, cfg, None)
    }

    /// The same, authenticating commands with `key` when given (`--key`).
    pub fn spawn_keyed<B: Bus + Send + 'static>(mut ep: B, cfg: SimConfig, key: Option<Key>) -> Self {
        let quit = Arc::new(AtomicBool::new(false));
        let stop = quit.clone();
        let handle = std::thread::spawn(move || {
            let mut ecu = SimEcu::new(&cfg, 7, PhysicsClock::Lockstep);
            if let Some(k) = &key {
                ecu = ecu.with_key(k);
            }
            let opts = RunOptions {
                exit_at_end: false,
                ..RunOptions::default()
            };
            srx_sim_ecu::run(&mut ep, &mut ecu, &opts, &stop)
        });
        EcuThread { quit, handle }
    }

    /// Tells the ECU to stop and waits for it: what its run returned.
    pub fn stop(self) -> Result<RunSummary, BusError> {
        self.quit.store(true, Ordering::Relaxed);
        self.handle.join().expect("the ECU thread panicked")
    }
}

/// The energy of the plant of `cfg` at its start and after each of `steps`
/// steps with no torque and no person on it.
pub fn unforced_energies(cfg: &SimConfig, steps: usize) -> Vec<f64> {
    let mut p = Plant::new(&cfg.plant, cfg.internal_step_s());
    let mut e = Vec::with_capacity(steps + 1);
    e.push(p.energy());
    for _ in 0..steps {
        p.step(&Vec2::zeros(), &Vec2::zeros());
        e.push(p.energy());
    }
    e
}
