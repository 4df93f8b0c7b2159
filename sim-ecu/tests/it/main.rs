//! The integration tests of srx-sim-ecu, one module per concern, in one test
//! binary: the crate and its dependencies are linked once, not once per
//! test file. All of them: `cargo test -p srx-sim-ecu --test it`; one module:
//! `cargo test -p srx-sim-ecu --test it MODULE::`.

mod arm_limits;
mod ecu;
mod experiment_files;
mod membus;
mod physics;
mod properties;
mod scenarios;
mod stopping;
