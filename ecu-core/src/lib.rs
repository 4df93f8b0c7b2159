//! # srx-ecu-core: the SRX-4CH arm ECU as a `no_std` state machine
//!
//! `docs/ecu-contract.md` as code: what the arm's ECU does with the frames it
//! receives and the time that passes, with nothing of the hardware in it. The
//! simulator (srx-sim-ecu) runs it around its plant; an arm's firmware links
//! it and feeds it the bus, its clock and its encoders. `#![no_std]`, no
//! allocation, no panic on any input (`scripts/check-no-panic.sh` checks the
//! object code).
//!
//! Start here:
//!
//! - [`EcuConfig`]: every number a real arm sets (limits, braking gains,
//!   periods), checked by [`Ecu::new`] ([`ConfigError`] names the field).
//! - [`Ecu`]: the state machine. [`Ecu::on_frame`] takes one received frame
//!   (Sync, TorqueCmd, ControllerCmd) and pushes the answers to a
//!   [`Frames`] list; [`Ecu::tick`] lets time pass with the [`Encoders`] the
//!   shell just read and returns the [`Output`]: the torque to apply until the
//!   next tick and the frames due (EcuStatus on its period and on events).
//! - [`Counters`]: the rejection and watchdog counters EcuStatus reports.
//!
//! The ECU builds and sends `EcuStatus`, `JointState` and `JointVelocity`
//! (with the torque echo); the force sensor and the PSD camera are other
//! nodes on the bus and not part of it.
//!
//! A shell's loop, in outline:
//!
//! ```
//! use srx_ecu_core::{Ecu, EcuConfig, Encoders, Frames};
//! use srx_protocol::frame::{Frame, Timestamp};
//! use srx_protocol::messages::Sync;
//!
//! let mut ecu = Ecu::new(&EcuConfig::default()).expect("a valid configuration");
//! let enc = Encoders::at_rest([0.0, 1.0]);
//! // Power-up: the first call sends EcuStatus (Fault PowerUp).
//! let out = ecu.tick(Timestamp(0), &enc);
//! assert_eq!(out.frames.len(), 1);
//! // A Sync: the ECU answers with JointState and JointVelocity.
//! let sync: Frame = Sync::new(0.0).expect("in range").to_frame();
//! let mut frames = Frames::new();
//! ecu.on_frame(Timestamp(1_000_000), &sync, &mut frames);
//! assert_eq!(frames.len(), 2);
//! // Apply out.torque to the amplifiers, send the frames, tick again.
//! ```

#![no_std]
#![warn(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)]

#[cfg(test)]
extern crate std;

pub mod config;
pub mod ecu;

pub use config::{ConfigError, E2E_ERRORS_MAX, EcuConfig, StatusOnChange, StopMode};
pub use ecu::{BusState, Counters, Ecu, Encoders, Frames, MAX_FRAMES, Output};
