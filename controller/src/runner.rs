//! Running one experiment: the period loop on its own thread, with the
//! realtime setup when the clock is realtime. This is what `srx-controller
//! run` and the embedded demo call.
//!
//! ```no_run
//! use srx_controller::{config::ControllerConfig, cycle::{ClockMode, NullSink}, paper_law::PaperLaw, runner};
//! # fn bus() -> Box<dyn srx_driver::bus::Bus> { unimplemented!() }
//! let cfg = ControllerConfig::load("experiments/setpoint.toml".as_ref())?;
//! for w in &cfg.warnings { eprintln!("{w}"); }
//! let law = PaperLaw::new(cfg.law()?);
//! let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
//! let mut spec = runner::RunSpec::new(&cfg, ClockMode::Lockstep, false);
//! spec.loop_cfg.confirmed = true; // the operator confirmed enabling
//! let handle = runner::spawn(spec, bus(), Box::new(law), Box::new(NullSink), stop)?;
//! let result = handle.join()?;
//! println!("{}", result.stats);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::config::ControllerConfig;
use crate::cycle::{self, ClockMode, Confirmation, ControlLaw, LoopConfig, RecordSink, RunResult};
use crate::rt;
use crate::safety::SafetyLimits;
use srx_driver::bus::Bus;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::thread::JoinHandle;

/// Everything the loop needs besides the bus, the law and the sink.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// Loop settings (period, cycles, clock, dry run, ...).
    pub loop_cfg: LoopConfig,
    /// Safety limits.
    pub limits: SafetyLimits,
    /// Realtime clock: SCHED_FIFO priority for the loop thread.
    pub realtime_priority: Option<i32>,
    /// Realtime clock: mlockall.
    pub lock_memory: bool,
    /// The operator's confirmation, when it is given during the run (the
    /// terminal prompt); `None`: `loop_cfg.confirmed` decides.
    pub confirmation: Option<Arc<Confirmation>>,
}

impl RunSpec {
    /// The spec of a run of `cfg`'s experiment.
    pub fn new(cfg: &ControllerConfig, clock: ClockMode, dry_run: bool) -> Self {
        RunSpec {
            loop_cfg: cfg.loop_config(clock, dry_run),
            limits: cfg.safety_limits(),
            realtime_priority: cfg.controller.cycle.realtime_priority,
            lock_memory: cfg.controller.cycle.lock_memory,
            confirmation: None,
        }
    }
}

/// Why a run produced no result.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The loop thread could not be started.
    #[error("cannot start the control-loop thread: {0}")]
    Spawn(#[source] std::io::Error),
    /// The loop thread panicked (a bug).
    #[error("the control-loop thread panicked: {0}")]
    Panicked(String),
}

/// A running loop.
pub struct LoopHandle {
    thread: JoinHandle<RunResult>,
}

impl LoopHandle {
    /// Wait for the run to end.
    pub fn join(self) -> Result<RunResult, RunError> {
        self.thread.join().map_err(|p| {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            RunError::Panicked(msg)
        })
    }
}

/// Start the loop on a dedicated thread (`srx-ctl-loop`). With the realtime
/// clock the thread asks for SCHED_FIFO and mlockall as configured and logs a
/// warning for each that is not permitted. Set `stop` to end the run cleanly
/// (the arm is disabled).
pub fn spawn(
    spec: RunSpec,
    mut bus: Box<dyn Bus>,
    mut law: Box<dyn ControlLaw>,
    mut sink: Box<dyn RecordSink>,
    stop: Arc<AtomicBool>,
) -> Result<LoopHandle, RunError> {
    let thread = std::thread::Builder::new()
        .name("srx-ctl-loop".into())
        .spawn(move || {
            if spec.loop_cfg.clock.paces() {
                let setup = rt::setup_thread(spec.realtime_priority, spec.lock_memory);
                for w in &setup.warnings {
                    tracing::warn!("{w}");
                }
                if spec.realtime_priority.is_none() {
                    tracing::info!("realtime clock without SCHED_FIFO (set controller.cycle.realtime_priority)");
                }
                if spec.loop_cfg.clock == ClockMode::Realtime
                    && let Some(model) = rt::weak_preemption()
                {
                    tracing::warn!(
                        "this kernel runs with preempt={model}: a SCHED_FIFO thread waits for the task on its CPU to leave the kernel, so on a busy machine cycles stall for milliseconds whatever the priority (a PREEMPT or PREEMPT_RT kernel, or preempt=full on the kernel's command line, holds; --clock paced pauses instead of faulting)"
                    );
                }
            }
            cycle::run_with(
                &mut *bus,
                &mut *law,
                &mut *sink,
                spec.limits,
                &spec.loop_cfg,
                &stop,
                spec.confirmation.as_deref(),
            )
        })
        .map_err(RunError::Spawn)?;
    Ok(LoopHandle { thread })
}
