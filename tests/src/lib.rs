//! Helpers for the end-to-end tests in `tests/tests/`.
//!
//! - [`vm`]: run a command on a real `vcan0` inside a small VM (the host kernel has
//!   no CAN), for the tests that need SocketCAN; see `tests/vm/README.md`.

pub mod vm;
