//! The integration tests of srx-app, one module per concern, in one test
//! binary: the crate and its dependencies are linked once, not once per
//! test file. All of them: `cargo test -p srx-app --test it`; one module:
//! `cargo test -p srx-app --test it MODULE::`.

mod bad_input_cli;
mod collaborative_safety;
mod cycle_sim_ecu;
mod demo_determinism;
mod demo_terminal;
mod fed_fuzz_inputs;
mod foxglove_scene;
mod hand_guiding;
mod lyapunov_true_state;
mod mit_experiments;
mod not_enabled;
mod odrive_backend;
mod plot_figures;
mod replay_bad_input;
mod replay_demo;
mod replay_peer_logs;
mod run_cli;
mod signal_stop;
mod sim_ecu_cli;
mod sim_ecu_fed_inputs;
mod support;
mod sweep;
// Needs the Parquet tables: on in the workspace's test build (srx-tests
// turns the feature on), or `cargo test -p srx-app --features parquet`.
#[cfg(feature = "parquet")]
mod sweep_shards;
