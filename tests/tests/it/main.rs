//! The integration tests of srx-tests, one module per concern, in one test
//! binary: the crate and its dependencies are linked once, not once per
//! test file. All of them: `cargo test -p srx-tests --test it`; one module:
//! `cargo test -p srx-tests --test it MODULE::`.
//!
//! The tests of the `vcan_*` modules are `#[ignore]`d: they need a real vcan0,
//! in the VM. `bash tests/vm/run-tests.sh` runs them, with `--ignored`, each
//! module on its own (`srx-tests --test it vcan_smoke` and so on in its list).
//!
//! `browser_person` stays a binary of its own: its realtime demo asserts the
//! wall-clock pace of a run (its duration plus at most 3 s), which the other
//! modules' CPU-heavy runs beside it in this binary would slow past that.

mod acceptance;
mod adaptation;
mod attack_membus;
mod browser_page;
mod docs_links;
mod fault_campaign;
mod paper_gains;
mod person_adapts;
mod vcan_attack;
mod vcan_conformance;
mod vcan_e2e;
mod vcan_smoke;
