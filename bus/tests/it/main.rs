//! srx-bus's integration tests, one binary: SocketCAN on a real vcan0
//! (ignored outside the VM: `tests/vm/run-tests.sh`).

mod socketcan_vcan;
