//! # srx-controller: the controller core that runs on the arm's PC
//!
//! The paper's law, the period loop that runs it against an ECU on a bus, the
//! safety state machine, the mapping to and from the wire, and the recorder.
//! It depends on the CAN crates through their facade ([`srx_driver`]: the
//! protocol, the buses, the log writers), the arm's math ([`srx_arm`]) and,
//! for the live Foxglove view, the Foxglove SDK: no simulator, no plotting,
//! no command-line parsing. The demo, the offline replay and the figures are
//! in `srx-app`, above this crate.
//!
//! Start at [`runner`] (one run on its own thread) and [`cycle`] (one
//! period: Sync, collect, law, TorqueCmd), then [`law`] for the math.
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
//! - [`stats`]: per-run timing and E2E statistics in fixed-size histograms.
//! - [`rt`]: the monotonic clock, absolute-deadline sleeps, SCHED_FIFO and mlockall.
//! - [`last_gasp`]: EmergencyStop and zero torque on a panic or a second signal,
//!   on a bus endpoint of its own.
//! - [`runner`]: a run of one experiment on a dedicated loop thread (what the binary and the demo call).
//! - [`config`]: the controller's view of the experiment file.
//! - [`record`]: the recorder, all in one place: the loop hands `Copy`
//!   records to a bounded queue through [`record::sink`] (the loop's record
//!   sink); a writer thread writes `run.mcap` (the JSON of [`record::layout`],
//!   CAN frames decoded in the driver's layout, the same as `srxcan convert`'s)
//!   and `bus.log`.

#![warn(missing_docs)]

pub mod backend;
pub mod config;
pub mod cycle;
pub mod last_gasp;
pub mod law;
pub mod paper_law;
pub mod record;
pub mod rt;
pub mod runner;
pub mod safety;
pub mod stats;

/// The loop's record sink, [`record::sink`] (its old path).
pub use record::sink;
pub mod wire;
