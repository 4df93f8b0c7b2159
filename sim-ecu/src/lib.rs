//! # srx-sim-ecu: the simulated SRX-4CH arm
//!
//! Stands in for the real arm on the bus: the controller cannot tell it from
//! the SRX-4CH's ECU with its force sensor and PSD camera nodes.
//!
//! - [`config`]: the simulator's sections of the experiment file
//!   (`[plant]`, `[camera]`, `[sensors]`, `[person]`), checked with key names.
//! - [`plant`]: the two-joint dynamics with the "true" parameters, friction
//!   and a steady disturbance the controller does not model, end stops,
//!   torque saturation; RK4 at a fixed step.
//! - [`sensors`]: quantised encoders and the ECU's velocity estimate, the
//!   force sensor, the PSD camera with its field of view; seeded noise.
//! - [`person`]: the person who pulls the arm into the camera's view
//!   (experiment 1) or guides it to the true target (experiment 2).
//! - [`world`]: plant, person and sensors stepped together.
//! - [`hand`]: a real person's hand (from the browser) as a force on the end
//!   effector, in place of the model person.
//! - [`live`]: the person page (`--person browser`): its view model, the
//!   person protocol and the HTTP/WebSocket server (axum), apart.
//! - [`ecu`]: the ECU on the bus as a pure state machine: [`SimEcu::handle`]
//!   one frame, emit the answers; [`SimEcu::truth`] for tests and plots.
//! - [`truth_tap`]: the plant's true state at each cycle's sampling instant,
//!   for the run's analysis in the same process (never over the bus).
//! - [`run`](mod@run): the I/O shell, [`run()`] on any [`Bus`](srx_driver::bus::Bus).
//! - [`drives`]: commodity joint drives emulated on the same world (ODrive
//!   CANSimple), chosen by the experiment file's `[arm] joints`.
//!
//! ```no_run
//! use srx_sim_ecu::{PhysicsClock, RunOptions, SimConfig, SimEcu};
//! use srx_driver::bus::{addr::BusAddr, SystemClock};
//! use std::sync::{Arc, atomic::AtomicBool};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let cfg = SimConfig::load("experiments/visual-tracking.toml".as_ref())?;
//! let mut ecu = SimEcu::new(&cfg, 42, PhysicsClock::Lockstep);
//! let mut bus = BusAddr::parse("socketcan:vcan0")?.open(Arc::new(SystemClock))?;
//! let stop = AtomicBool::new(false);
//! let summary = srx_sim_ecu::run(&mut *bus, &mut ecu, &RunOptions::default(), &stop)?;
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

pub mod config;
pub mod drives;
pub mod ecu;
pub mod hand;
pub mod live;
pub mod person;
pub mod plant;
pub mod run;
pub mod sensors;
pub mod truth_tap;
pub mod world;

pub use config::SimConfig;
pub use ecu::{Counters, EstopButton, PhysicsClock, SimEcu, Truth};
pub use run::{RunOptions, RunSummary, STALL_THRESHOLDS_NS, Stalls, run, run_with_live};
pub use truth_tap::{TrueSample, TruthTap};
pub use world::{World, WorldTruth};
