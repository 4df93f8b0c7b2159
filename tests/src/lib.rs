//! Helpers for the end-to-end tests in `tests/tests/it/`.
//!
//! - [`vm`]: run a command on a real `vcan0` inside a small VM (the host kernel has
//!   no CAN), for the tests that need SocketCAN; see `tests/vm/README.md`.
//! - [`capture`]: check a `candump -L` capture of the protocol (the cycle's frame
//!   order, alive counters, CRCs) and compare it with a recording of the same run.
//! - [`recording`]: read what `srx-controller run --record DIR` wrote (`run.mcap`,
//!   `bus.log`).
//! - [`states`]: checks on the recorded `/controller/state` messages (JSON).
//! - [`files`]: experiment files as demo runs, with one line or table changed.

pub mod capture;
pub mod files;
pub mod recording;
pub mod states;
pub mod vm;
