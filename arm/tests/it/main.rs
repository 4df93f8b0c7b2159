//! The integration tests of srx-arm, one module per concern, in one test
//! binary: the crate and its dependencies are linked once, not once per
//! test file. All of them: `cargo test -p srx-arm --test it`; one module:
//! `cargo test -p srx-arm --test it MODULE::`.

mod model;
