//! # srx-driver: what a controller uses to reach the arm
//!
//! The facade over the CAN crates: one dependency gives a controller, the
//! simulated ECU or a tool the protocol, the buses and the logs, at the paths
//! they have always had (`srx_driver::frame`, `srx_driver::bus`,
//! `srx_driver::log::read`, ...). No robot in it (the arm's math is
//! `srx-arm`). The crates behind it, each owning one concern:
//!
//! - `srx-protocol` (`no_std`, what a board's firmware links): [`frame`],
//!   [`codec`], [`messages`] (generated from `dbc/srx4ch.dbc`), [`e2e`],
//!   [`secoc`].
//! - `srx-dbc`: [`dbc`], the run-time DBC database (any DBC file), and
//!   [`busload`], worst-case bus load as can-utils' canbusload computes it.
//! - `srx-bus`: [`bus`], the [`Bus`](bus::Bus) trait and its transports
//!   (SocketCAN, memory, fault injection) and the [`Clock`](bus::Clock) they
//!   stamp with.
//! - `srx-log`: [`log`], every log format behind one reader
//!   ([`log::read`]) and the writers, [`log::play`] (canplayer), and the tools
//!   over logs, [`convert`] (to MCAP), [`stats`] and `archive` (Parquet,
//!   feature `parquet`).
//!
//! Its own module is [`cli`]: what the binaries share at their edge with a
//! user (checked output and durations, the same-file check, bounded reads,
//! quoting file content).

#![warn(missing_docs)]

pub mod cli;

/// The buses (srx-bus): the [`Bus`](bus::Bus) trait, SocketCAN, memory, fault injection.
pub use srx_bus as bus;
/// The run-time DBC database (srx-dbc): any DBC file, decoded lazily.
pub use srx_dbc as dbc;
pub use srx_dbc::busload;
/// The log formats and the one reader (srx-log).
pub use srx_log as log;
#[cfg(feature = "parquet")]
pub use srx_log::archive;
pub use srx_log::{convert, stats};
pub use srx_protocol::{SRX4CH_DBC, codec, e2e, frame, messages, secoc};
