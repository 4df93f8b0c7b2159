//! # srx-app: the application layer
//!
//! Everything above the controller core ([`srx_controller`]) and the
//! simulator ([`srx_sim_ecu`]) that a person runs from a terminal, and that
//! must never be linked into the code on the arm's PC: the embedded demo, the
//! offline replay, the paper's figures and the run summary. The
//! `srx-controller` binary (`run`, `demo`, `replay`, `sweep`) is a thin shell over
//! these modules.
//!
//! Start here:
//!
//! - [`demo`]: both of the paper's experiments with the simulated ECU in this
//!   process, on the memory bus: [`demo::run_experiment`] writes `run.mcap`,
//!   `bus.log`, `summary.json` and the figures.
//! - [`analysis`]: what every run (the demo's, the replay's, the sweep's)
//!   computes of its cycles: the Lyapunov check, the acceptance metrics and
//!   the [`analysis::Summary`] that `summary.json` holds.
//! - [`replay`]: a recorded run (candump, MCAP, ASC, TRC, python-can CSV) fed back through the real
//!   period loop and law, its torques compared with the logged ones.
//! - [`trace`]: the time series the figures draw, collected from the
//!   recorder's state records through its [`StateObserver`](srx_controller::record::StateObserver) hook.
//! - [`plot`]: the paper's Fig. 3 and Fig. 4, as PNG and SVG, and the sweep's heatmap.
//! - [`sweep`]: one experiment over many perturbed runs (friction, camera
//!   calibration, the person, seeds), in parallel: `sweep.csv` and a heatmap.
//! - [`stop`]: SIGINT/SIGTERM stop a run like a fault ([`stop::StopRequest`]):
//!   the arm disabled, the files complete, the outcome "stopped by signal".
//! - [`verdict`]: how `srx-controller run` ends; a run that never enabled
//!   says "not enabled: ..." and is never called completed.
//! - [`acceptance`]: the experiments' acceptance criteria on a [`analysis::Summary`].
//! - [`log_filter`]: `RUST_LOG` as the binaries read it.
//! - [`sync_clocked`]: the lockstep bus endpoint ([`sync_clocked::SyncClockedBus`]):
//!   frames stamped with experiment time, for the demo and the soak.

#![warn(missing_docs)]

pub mod acceptance;
pub mod analysis;
pub mod demo;
pub mod log_filter;
pub mod plot;
pub mod replay;
pub mod stop;
pub mod sweep;
pub mod sync_clocked;
pub mod trace;
pub mod verdict;
