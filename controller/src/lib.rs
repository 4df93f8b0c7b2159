//! # srx-controller: the human-guided manipulation controller
//!
//! - [`law`]: the paper's region-based adaptive tracking law as a pure library
//!   (region functions (4), potentials (5)-(9), region errors (8), (10),
//!   reference and sliding vectors (11), control law (13), update law,
//!   Lyapunov function (15)). No I/O.
//! - [`paper_law`]: the law behind the loop's `ControlLaw` trait.
//! - [`wire`]: the frames the period loop sends and receives, as `Copy` values.
//! - [`safety`]: the safety state machine (Disabled, Arming, Enabled, Faulted)
//!   and its typed faults; pure.
//! - [`cycle`]: the period loop (Sync, collect, law, TorqueCmd) over any bus,
//!   with a realtime or a lockstep clock, handing records to a [`cycle::RecordSink`].
//! - [`sink`]: the loop's record sink over the recorder's queue.
//! - [`stats`]: per-run timing and E2E statistics in fixed-size histograms.
//! - [`rt`]: the monotonic clock, absolute-deadline sleeps, SCHED_FIFO and mlockall.
//! - [`runner`]: a run of one experiment on a dedicated loop thread (what the binary and the demo call).
//! - [`config`]: the controller's view of the experiment file.
//! - [`record`]: the recorder: the loop hands `Copy` records to a bounded
//!   queue; a writer thread writes `run.mcap` and `bus.log`.
//! - [`trace`]: the time series of a run, collected on the recorder's thread.
//! - [`plot`]: the paper's Fig. 3 and Fig. 4 from a trace, as PNG and SVG.
//! - [`replay`]: a recorded run (candump or MCAP) replayed through the real loop
//!   and law over a [`replay::ReplayBus`], its torques compared with the logged ones.

pub mod config;
pub mod cycle;
pub mod demo;
pub mod law;
pub mod paper_law;
pub mod plot;
pub mod record;
pub mod replay;
pub mod rt;
pub mod runner;
pub mod safety;
pub mod sink;
pub mod stats;
pub mod trace;
pub mod wire;
