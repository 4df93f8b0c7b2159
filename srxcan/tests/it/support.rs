//! What the modules share: the binary under test, running it (to the end,
//! or fed through a pipe while it prints), a scratch folder per test and a
//! generated log.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Output, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::Duration;

/// The `srxcan` binary this package builds.
pub const BIN: &str = env!("CARGO_BIN_EXE_srxcan");

/// `srxcan ARGS`, run to the end, in UTC (`TZ`: ASC dates are local time,
/// so the tests do not depend on the machine's zone).
pub fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .env("TZ", "UTC")
        .args(args)
        .output()
        .expect("srxcan runs")
}

/// `srxcan ARGS` with a pipe on its standard input, kept open: the child,
/// that pipe, and the lines of its standard output as they come (standard
/// error is dropped).
pub fn spawn_fed(args: &[&str]) -> (Child, ChildStdin, Receiver<String>) {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("srxcan runs");
    let stdin = child.stdin.take().expect("a piped stdin");
    let stdout = child.stdout.take().expect("a piped stdout");
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            if tx.send(line.unwrap_or_default()).is_err() {
                break;
            }
        }
    });
    (child, stdin, rx)
}

/// Writes `lines` one at a time to `stdin`, the pipe left open, and after
/// each waits (30 s at most) for the line of output it makes, which
/// `check(input line, output line)` asserts on.
pub fn feed_line_by_line(stdin: &mut ChildStdin, out: &Receiver<String>, lines: &[String], check: impl Fn(&str, &str)) {
    for line in lines {
        writeln!(stdin, "{line}").unwrap();
        stdin.flush().unwrap();
        let got = out
            .recv_timeout(Duration::from_secs(30))
            .unwrap_or_else(|_| panic!("no output for {line:?} while the pipe is open"));
        check(line, &got);
    }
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

/// The lines of a `d/gen.log` of `n` frames ([`gen_log`]), for feeding one
/// at a time.
pub fn gen_log_lines(d: &Path, n: u64) -> Vec<String> {
    let log = gen_log(d, n);
    let body = std::fs::read_to_string(&log).unwrap_or_else(|e| panic!("{log}: {e}"));
    body.lines().map(str::to_owned).collect()
}

/// Exit 1 and exactly one line on stderr, starting `srxcan: `; that line.
pub fn one_error_line(o: &Output) -> String {
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("srxcan: ") && !err.contains("panicked"), "{err}");
    err
}
