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
