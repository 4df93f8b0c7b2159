//! The Python peer checks (`tests/peers/*.py`): reference implementations
//! run against what our code writes, with the project's `.venv`.
//!
//! The interpreter is `SRX_PYTHON`, else `.venv/bin/python` at the workspace
//! root. Without one a peer test says so and passes, unless
//! `SRX_REQUIRE_PEERS` is set (the test script sets it), then it fails.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root.
fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The peers' interpreter, or `None` after saying the test is skipped.
/// Panics (the test fails) when there is none and `SRX_REQUIRE_PEERS` is set.
pub fn python() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SRX_PYTHON") {
        return Some(PathBuf::from(p));
    }
    let venv = workspace_root().join(".venv/bin/python");
    if venv.exists() {
        return Some(venv);
    }
    assert!(
        std::env::var_os("SRX_REQUIRE_PEERS").is_none(),
        "no .venv at the workspace root: python3 -m venv .venv && .venv/bin/pip install mcap"
    );
    eprintln!("skipped: no .venv with the mcap library at the workspace root");
    None
}

/// Runs `tests/peers/mcap_check.py` with `py` on `file`, expecting the
/// message counts `expect` (`TOPIC=N`) and the schema names `schema`
/// (`TOPIC=NAME`); asserts that it succeeded and returns what it printed.
pub fn mcap_check(py: &Path, file: &Path, expect: &[&str], schema: &[&str]) -> String {
    let mut cmd = Command::new(py);
    cmd.arg(workspace_root().join("tests/peers/mcap_check.py")).arg(file);
    for e in expect {
        cmd.args(["--expect", e]);
    }
    for s in schema {
        cmd.args(["--schema", s]);
    }
    let out = cmd.output().expect("run the python peer");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "mcap_check.py failed:\n{stdout}\n{stderr}");
    stdout.into_owned()
}

/// The `tmux` binary for the terminal tests of `srxcan monitor`, or `None`
/// after saying the test is skipped. Panics (the test fails) when there is
/// none and `SRX_REQUIRE_PEERS` is set (`scripts/test-all.sh` installs it).
pub fn tmux() -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join("tmux"))
            .find(|p| p.is_file())
    });
    if found.is_none() {
        assert!(
            std::env::var_os("SRX_REQUIRE_PEERS").is_none(),
            "tmux is not installed: apt-get install tmux (scripts/test-all.sh does)"
        );
        eprintln!("skipped: tmux is not installed (apt-get install tmux)");
    }
    found
}
