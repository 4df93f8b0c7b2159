//! srx-bus's integration tests, one binary: SocketCAN on a real vcan0
//! (ignored outside the VM: `tests/vm/run-tests.sh`), and CAN FD frames on the
//! memory and fault buses.

mod fd_frames;
mod socketcan_vcan;
