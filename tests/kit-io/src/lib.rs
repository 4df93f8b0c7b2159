//! # srx-testkit-io: test support without a robot
//!
//! What the tests of the CAN crates (srx-log, srx-dbc, srxcan) need, and
//! nothing that links the controller or the simulator (that is srx-testkit,
//! which re-exports these modules at their old paths):
//!
//! - [`alloc`]: a global allocator that remembers the largest request (the
//!   damaged-log tests: no reader allocates what a damaged length claims).
//! - [`peers`]: the Python peer checks' interpreter (skipped without a
//!   `.venv` unless `SRX_REQUIRE_PEERS` is set) and `mcap_check.py`; `tmux`
//!   for the terminal tests (skipped the same way).
//! - [`fed_inputs`]: the fuzz targets' seeds (damaged too) or a fuzz corpus
//!   fed to a binary, each run ending with exit 0 or one clear line.

#![warn(missing_docs)]

pub mod alloc;
pub mod fed_inputs;
pub mod peers;
