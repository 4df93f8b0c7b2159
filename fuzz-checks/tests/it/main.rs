//! The integration tests of srx-fuzz-checks, one module per concern, in one test
//! binary: the crate and its dependencies are linked once, not once per
//! test file. All of them: `cargo test -p srx-fuzz-checks --test it`; one module:
//! `cargo test -p srx-fuzz-checks --test it MODULE::`.

mod seed_copies;
mod seeds;
