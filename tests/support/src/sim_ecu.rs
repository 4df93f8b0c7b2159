//! The real simulated ECU (`srx_sim_ecu`) on its own thread, for the tests
//! that run the period loop or the conformance suite against it over the
//! in-process memory bus (or one with a rule broken, for the suite); and
//! the plant's energy along an unforced motion, for the energy tests.

use srx_arm::model::Vec2;
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::TimedFrame;
use srx_driver::secoc::Key;
use srx_sim_ecu::plant::Plant;
use srx_sim_ecu::{PhysicsClock, RunOptions, RunSummary, SimConfig, SimEcu};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// A simulated ECU serving one bus endpoint until [`EcuThread::stop`]: the
/// real one ([`EcuThread::spawn`], with its I/O shell [`srx_sim_ecu::run`]) or
/// one with a rule broken ([`EcuThread::broken`]).
pub struct EcuThread {
    quit: Arc<AtomicBool>,
    handle: JoinHandle<Result<RunSummary, BusError>>,
}

impl EcuThread {
    /// Starts the ECU of `cfg` (noise seed 7, lockstep physics, not ending
    /// by itself at the experiment's end) answering on `ep`.
    pub fn spawn<B: Bus + Send + 'static>(ep: B, cfg: SimConfig) -> Self {
        Self::spawn_with(ep, cfg, PhysicsClock::Lockstep, None)
    }

    /// The same, authenticating commands with `key` when given (`--key`).
    pub fn spawn_keyed<B: Bus + Send + 'static>(ep: B, cfg: SimConfig, key: Option<Key>) -> Self {
        Self::spawn_with(ep, cfg, PhysicsClock::Lockstep, key)
    }

    /// The same, its physics keeping time by `clock` (`--clock`).
    pub fn spawn_with<B: Bus + Send + 'static>(
        mut ep: B,
        cfg: SimConfig,
        clock: PhysicsClock,
        key: Option<Key>,
    ) -> Self {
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
            srx_sim_ecu::run(&mut ep, &mut ecu, &opts, &stop)
        });
        EcuThread { quit, handle }
    }

    /// A broken ECU: the simulated one (lockstep, authenticating with `key`
    /// when given) behind `filter`, which sees each frame the ECU would
    /// receive (and the ECU as it is) and returns the frames the ECU receives
    /// instead. Its summary counts the frames in and out; a bus error ends it.
    pub fn broken<B, F>(mut ep: B, cfg: SimConfig, key: Option<Key>, mut filter: F) -> Self
    where
        B: Bus + Send + 'static,
        F: FnMut(&SimEcu, TimedFrame) -> Vec<TimedFrame> + Send + 'static,
    {
        let quit = Arc::new(AtomicBool::new(false));
        let stop = quit.clone();
        let handle = std::thread::spawn(move || {
            let mut ecu = SimEcu::new(&cfg, 7, PhysicsClock::Lockstep);
            if let Some(k) = &key {
                ecu = ecu.with_key(k);
            }
            let mut summary = RunSummary::default();
            let mut out = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                if let Some(tf) = ep.recv(Duration::from_millis(20))? {
                    summary.frames_in += 1;
                    for f in filter(&ecu, tf) {
                        ecu.handle(&f, &mut |x| out.push(x));
                    }
                    for f in out.drain(..) {
                        ep.send(&f)?;
                        summary.frames_out += 1;
                    }
                }
            }
            Ok(summary)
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
