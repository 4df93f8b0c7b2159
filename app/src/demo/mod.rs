//! The embedded demo: the paper's two experiments, each with the controller
//! and the simulated ECU in one process on a memory bus (lockstep clock), so
//! it needs no CAN hardware and no setup.
//!
//! This is the same code path as `srx-controller run`: the same period loop
//! ([`srx_controller::cycle`]), the same law, the same recorder; only the bus is
//! `mem:` and the arm is [`srx_sim_ecu::SimEcu`] on a thread of its own.
//!
//! For each experiment, `OUT/<name>/` receives `run.mcap`, `bus.log`
//! (candump -L), `summary.json` and the figures (`fig3_*` or `fig4_*`, PNG
//! and SVG). [`run_experiment`] is the entry point; [`Summary`] is what
//! `summary.json` holds.
//!
//! The parts:
//!
//! - `experiments`: the experiment files built into the binary
//!   ([`EXPERIMENTS`], [`BuiltinExperiment`]) and [`total_cycles`].
//! - `runner`: the runs. [`run_experiment`] and [`run_parsed`] (the
//!   simulated ECU on a thread of its own, recorded), [`run_headless`] (the
//!   sweep's run: the simulated ECU inside the bus, nothing recorded) and
//!   [`run_on_bus`] (that run on a bus the caller builds: the fault
//!   campaign's, with faults injected on the way); [`DemoOptions`] says how.
//! - `buses`: the two [`Bus`](srx_driver::bus::Bus) adapters the runs put
//!   between the loop and the simulated ECU: one that stamps the memory bus
//!   with experiment time k T at each `Sync(k)`, and one that is the
//!   simulated ECU itself, stepped in line.
//! - `outputs`: what a recorded run writes beside it (the recorder, then the
//!   figures and `summary.json`), which the offline replay
//!   ([`crate::replay`]) writes with too.
//! - `ui`: the terminal's side: [`progress_bar`], [`progress_line`] and the
//!   closing [`table`].
//!
//! The analysis behind the summary (the Lyapunov check, the counts, the
//! acceptance metrics) is [`crate::analysis`]'s, apart from any recording, so
//! that every run above computes the same metrics the same way; [`Summary`],
//! [`Progress`] and [`outcome_name`] are re-exported here from there.

mod buses;
mod experiments;
mod outputs;
mod runner;
mod ui;

pub use crate::analysis::{Jitter, PeakTorque, Progress, Summary, ThreadStalls, outcome_name};
pub use experiments::{BuiltinExperiment, EXPERIMENTS, total_cycles};
pub(crate) use outputs::{RecordExtras, RunOutputs};
pub use runner::{
    DemoOptions, run_experiment, run_experiment_until, run_experiment_with, run_headless, run_headless_until,
    run_on_bus, run_parsed, run_parsed_until,
};
pub use ui::{LogLines, progress_bar, progress_line, table};

use std::path::PathBuf;

/// Why a demo run failed.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The experiment file is not usable.
    #[error(transparent)]
    Config(#[from] srx_arm::experiment::ConfigError),
    /// The recorder could not start or finish.
    #[error(transparent)]
    Record(#[from] srx_controller::record::RecordError),
    /// The loop thread could not run.
    #[error(transparent)]
    Run(#[from] srx_controller::runner::RunError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// The simulated ECU's bus failed (other than by the controller's end
    /// closing it, which ends the run).
    #[error("simulated ECU: {0}")]
    Sim(#[source] srx_driver::bus::BusError),
    /// The simulated ECU's thread panicked (a bug).
    #[error("simulated ECU: the simulated ECU thread panicked")]
    SimPanicked,
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file that could not be written.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The browser person's page could not be served.
    #[error(transparent)]
    Live(#[from] srx_sim_ecu::live::LiveError),
    /// A browser person asked for in a run that is not paced by the wall
    /// clock (lockstep): a person moves in wall time.
    #[error("--person browser needs --clock realtime or --clock paced: a person moves in wall time")]
    BrowserPersonNeedsWallClock,
    /// Stopped while waiting for the browser person's Start: nothing ran.
    #[error("stopped before the person pressed Start on the page: nothing ran")]
    NotStarted,
    /// The emulated drives run the model person, and their protocols carry
    /// no authentication: no browser person, no key.
    #[error(
        "[arm] joints = \"{joints}\": the emulated drives run with the experiment's model person and no key ({what} is not available; --clock lockstep, paced and realtime are)"
    )]
    EmulationUnsupported {
        /// The backend.
        joints: &'static str,
        /// The option asked for.
        what: &'static str,
    },
}
