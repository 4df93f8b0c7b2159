//! What the modules share: the binary under test, running it, a scratch
//! folder per test and a generated log.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `srxcan` binary this package builds.
pub const BIN: &str = env!("CARGO_BIN_EXE_srxcan");

/// `srxcan ARGS`, run to the end.
pub fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("srxcan runs")
}

/// Output bytes as text (lossy).
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// An empty folder `srxcan-NAME` under the target's temporary directory
/// (emptied if an earlier run left it); each test names its own.
pub fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("srxcan-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

/// `d/gen.log`: `n` frames of the protocol from `srxcan gen-log`; its path.
pub fn gen_log(d: &Path, n: u64) -> String {
    let p = d.join("gen.log");
    let p = p.to_str().expect("a UTF-8 scratch path").to_owned();
    let o = run(&["gen-log", "--frames", &n.to_string(), &p]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    p
}

/// Exit 1 and exactly one line on stderr, starting `srxcan: `; that line.
pub fn one_error_line(o: &Output) -> String {
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("srxcan: ") && !err.contains("panicked"), "{err}");
    err
}
