//! The checked-in `protocol/src/messages_gen.rs` is what the generator makes of
//! `dbc/srx4ch.dbc` today: a DBC edit without regenerating fails here.

use srx_dbc::{Database, codegen};
use std::path::Path;

#[test]
fn generated_messages_match_the_dbc() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dbc = root.join("dbc/srx4ch.dbc");
    let db = Database::from_file(&dbc).unwrap_or_else(|e| panic!("{e}"));
    let code = codegen::generate(&db).unwrap_or_else(|e| panic!("dbc/srx4ch.dbc:{}:1: {}", e.line, e.what));
    let out = root.join("protocol/src/messages_gen.rs");
    if std::env::var_os("SRX_REGENERATE").is_some() {
        std::fs::write(&out, &code).unwrap_or_else(|e| panic!("cannot write {}: {e}", out.display()));
        return;
    }
    let checked_in = std::fs::read_to_string(&out).unwrap_or_default();
    if checked_in != code {
        let line = checked_in
            .lines()
            .zip(code.lines())
            .position(|(a, b)| a != b)
            .map_or_else(|| checked_in.lines().count().min(code.lines().count()) + 1, |i| i + 1);
        panic!(
            "protocol/src/messages_gen.rs differs from what dbc/srx4ch.dbc generates (first at line {line}); \
             regenerate it with `SRX_REGENERATE=1 cargo test -p srx-dbc generated_messages_match_the_dbc`"
        );
    }
}

#[test]
fn the_generator_names_the_dbc_line_of_what_it_does_not_support() {
    let text = srx_protocol::SRX4CH_DBC.replacen("BO_ 16 ", "BO_ 2147483664 ", 1);
    let db = Database::parse(&text).unwrap_or_else(|e| panic!("{e}"));
    let err = codegen::generate(&db).expect_err("a 29-bit id is not supported by the generated types");
    assert!(err.what.contains("11-bit ids only"), "{err}");
    let line = text
        .lines()
        .position(|l| l.starts_with("BO_ 2147483664 "))
        .map(|i| i + 1);
    assert_eq!(Some(err.line), line, "{err}");
}

/// The generator's CAN FD output, checked in as srx-protocol's test-only
/// `fd_example_gen.rs` (compiled and exercised by `fd_example`'s tests
/// there), is what `dbc-tool/tests/data/fd_codegen.dbc` generates today.
#[test]
fn generated_fd_example_matches_its_dbc() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let db = Database::from_file(root.join("dbc-tool/tests/data/fd_codegen.dbc")).unwrap_or_else(|e| panic!("{e}"));
    let code = codegen::generate_from(
        &db,
        "dbc-tool/tests/data/fd_codegen.dbc",
        "SRX_REGENERATE=1 cargo test -p srx-dbc generated_fd_example_matches_its_dbc",
    )
    .unwrap_or_else(|e| panic!("fd_codegen.dbc:{}:1: {}", e.line, e.what));
    assert!(code.contains("Frame::fd::<64, 24, { crate::frame::FD_BRS }, 24>(&self.data)"));
    assert!(code.contains("Frame::fd::<129, 12, 0, 12>(&self.data)"));
    let out = root.join("protocol/src/fd_example_gen.rs");
    if std::env::var_os("SRX_REGENERATE").is_some() {
        std::fs::write(&out, &code).unwrap_or_else(|e| panic!("cannot write {}: {e}", out.display()));
        return;
    }
    let checked_in = std::fs::read_to_string(&out).unwrap_or_default();
    assert!(
        checked_in == code,
        "protocol/src/fd_example_gen.rs differs from what fd_codegen.dbc generates; regenerate it with \
         `SRX_REGENERATE=1 cargo test -p srx-dbc generated_fd_example_matches_its_dbc`"
    );
}

/// An FD message whose length no DLC has is refused by the generator with its line.
#[test]
fn the_generator_refuses_an_fd_message_of_no_fd_length() {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fd_codegen.dbc"))
        .unwrap()
        .replace("BO_ 129 NoBrs: 12 ARM", "BO_ 129 NoBrs: 14 ARM");
    let db = Database::parse(&text).unwrap_or_else(|e| panic!("{e}"));
    let err = codegen::generate(&db).expect_err("14 bytes is no FD length");
    assert!(err.what.contains("no CAN FD length"), "{err}");
}
