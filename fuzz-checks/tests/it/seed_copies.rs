//! The fuzz seeds that are copies of shipped files (the protocol, the
//! experiment files, the peers' MF4 files) stay copies: a shipped file that
//! changes without its seed would leave the fuzzers starting from an input
//! nothing ships any more.

use std::path::Path;

/// `(seed, the shipped file it copies)`, from the repository's root.
const SEED_COPIES: &[(&str, &str)] = &[
    ("fuzz/seeds/dbc_load/srx4ch.dbc", "dbc/srx4ch.dbc"),
    (
        "fuzz/seeds/dbc_load/motorola_float.dbc",
        "dbc-tool/tests/data/motorola_float.dbc",
    ),
    ("fuzz/seeds/experiment/conformance.toml", "tests/data/conformance.toml"),
    (
        "fuzz/seeds/experiment/e2e-realtime.toml",
        "tests/data/e2e-realtime.toml",
    ),
    ("fuzz/seeds/experiment/payload.toml", "experiments/payload.toml"),
    (
        "fuzz/seeds/experiment/setpoint-hidden-target.toml",
        "experiments/setpoint-hidden-target.toml",
    ),
    ("fuzz/seeds/experiment/setpoint.toml", "experiments/setpoint.toml"),
    (
        "fuzz/seeds/experiment/visual-tracking.toml",
        "experiments/visual-tracking.toml",
    ),
    (
        "fuzz/seeds/log_read/asammdf-own.mf4",
        "log/tests/data/mf4/asammdf-own.mf4",
    ),
    ("fuzz/seeds/log_read/pycan-c2.mf4", "log/tests/data/mf4/pycan-c2.mf4"),
    ("fuzz/seeds/mf4/asammdf-own.mf4", "log/tests/data/mf4/asammdf-own.mf4"),
    ("fuzz/seeds/mf4/pycan-c2.mf4", "log/tests/data/mf4/pycan-c2.mf4"),
];

#[test]
fn seeds_that_copy_shipped_files_are_byte_identical_to_them() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let read = |p: &str| std::fs::read(root.join(p)).unwrap_or_else(|e| panic!("{p}: {e}"));
    let stale: Vec<String> = SEED_COPIES
        .iter()
        .filter(|(seed, shipped)| read(seed) != read(shipped))
        .map(|(seed, shipped)| format!("{seed} differs from {shipped}: cp {shipped} {seed}"))
        .collect();
    assert!(stale.is_empty(), "fuzz seeds out of date:\n{}", stale.join("\n"));
}
