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

pub mod config;
pub mod person;
pub mod plant;
pub mod sensors;
pub mod world;

pub use config::SimConfig;
pub use world::{World, WorldTruth};
