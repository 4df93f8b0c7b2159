//! The integration tests of srx-ecu-conformance, one module per concern, in one test
//! binary: the crate and its dependencies are linked once, not once per
//! test file. All of them: `cargo test -p srx-ecu-conformance --test it`; one module:
//! `cargo test -p srx-ecu-conformance --test it MODULE::`.

mod broken_ecu;
mod cli;
mod mit;
mod odrive;
mod sim_ecu;
mod support;
