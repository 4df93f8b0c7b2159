//! # srx-controller: the human-guided manipulation controller
//!
//! - [`law`]: the paper's region-based adaptive tracking law as a pure library
//!   (region functions (4), potentials (5)-(9), region errors (8), (10),
//!   reference and sliding vectors (11), control law (13), update law,
//!   Lyapunov function (15)). No I/O.
//! - [`record`]: the recorder: the loop hands `Copy` records to a bounded
//!   queue; a writer thread writes `run.mcap` and `bus.log`.
//! - [`trace`]: the time series of a run, collected on the recorder's thread.
//! - [`plot`]: the paper's Fig. 3 and Fig. 4 from a trace, as PNG and SVG.

pub mod law;
pub mod plot;
pub mod record;
pub mod trace;
