//! # srx-driver: the SRX-4CH arm over CAN
//!
//! Everything that speaks the arm's protocol: the frames and signals of
//! `dbc/srx4ch.dbc`, the buses they travel on and the logs they are kept in.
//! No robot in it (the arm's math is `srx-arm`). Start here:
//!
//! - [`frame`]: [`Frame`](frame::Frame) and [`TimedFrame`](frame::TimedFrame),
//!   plain `Copy` values, no allocation.
//! - [`messages`]: one typed struct per message of `dbc/srx4ch.dbc`, generated
//!   by `build.rs`, and the `messages::decode` dispatcher.
//! - [`codec`]: the bit-level signal codec shared by the generated types and by
//!   [`dbc`], the run-time decoder that takes any DBC file.
//! - [`e2e`]: alive counter and CRC-8 (SAE J1850) protection and the
//!   receiver-side checker.
//! - [`bus`]: the [`Bus`](bus::Bus) trait and its transports (SocketCAN,
//!   memory, fault injection) and the [`Clock`](bus::Clock) they stamp with.
//! - [`log`]: candump (`candump -L`), MCAP and Vector BLF logs, read and written as
//!   streams; [`log::read`], the one reader of any of them every tool
//!   goes through, and [`log::play`], playing a log onto buses on absolute
//!   deadlines (canplayer).
//! - [`secoc`]: SecOC-style authentication of the commands: the key file,
//!   AES-128-CMAC truncated into TorqueCmd and ControllerCmd, freshness.
//! - [`busload`]: worst-case bus load as can-utils' canbusload computes it.
//! - [`stats`]: per-id count, rate, jitter, gaps, E2E errors and bus load of a log.
//! - [`convert`]: a log to MCAP with raw and DBC-decoded channels.
//! - [`archive`]: a log to a directory of Parquet files (raw frames, one
//!   typed table per message) for DuckDB, Spark or DataFusion.
//!
//! - [`cli`]: what the binaries share at their edge: checked output and
//!   durations, the same-file check, bounded reads, quoting file content.
//!
//! The command-line tool over these, `srxcan` (decode, convert, stats, monitor,
//! play, record, busload), is a crate of its own (`srxcan/`), so that its
//! terminal UI, argument parser and signal handling are no dependency here.

#![warn(missing_docs)]

#[cfg(feature = "parquet")]
pub mod archive;
pub mod bus;
pub mod busload;
pub mod cli;
pub mod codec;
pub mod convert;
pub mod dbc;
pub mod e2e;
pub mod frame;
pub mod log;
pub mod messages;
pub mod secoc;
pub mod stats;

/// The protocol definition this crate was generated from, for tools that need
/// it at run time (the same bytes as `dbc/srx4ch.dbc`).
pub const SRX4CH_DBC: &str = include_str!("../../dbc/srx4ch.dbc");
