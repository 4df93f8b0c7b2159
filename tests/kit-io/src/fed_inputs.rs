//! The binaries fed what the fuzzers are fed (issue #15: "every binary, fed
//! the fuzzers' corpus and these cases, exits with one clear line and no
//! panic, abort or unbounded memory").
//!
//! [`inputs`] gives the files of one fuzz target: the committed seeds
//! (`fuzz/seeds/TARGET/`) with damaged copies of each (cut short, bytes
//! flipped), or, with `SRX_FEED_CORPUS=DIR`, every file of `DIR/TARGET/` (a
//! fuzz run's working corpus, `fuzz/corpus` after `scripts/fuzz.sh`).
//! [`Feed::run`] runs a binary once per input, under a data-size limit and a
//! time limit, and collects every run that did not end as a binary should on
//! bad input: exit 0, or a failure exit with exactly one error line on stderr
//! (after any `NAME: warning: ` lines) that starts with the binary's name, is
//! at most [`MAX_LINE`] long and holds no control characters; never a panic,
//! an abort or a signal.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What a run may map for its data (`ulimit -d`, RLIMIT_DATA: heap and
/// private writable mappings) \[KiB\]. The readers cap what they hold far
/// below this; a reader that believed a damaged length would hit it.
pub const DATA_LIMIT_KIB: u64 = 1 << 20;
/// The longest error line accepted \[bytes\]: the message and the places
/// it names (paths included), never a quoted file.
pub const MAX_LINE: usize = 2048;
/// A run that takes longer is a failure (a reader that never ends).
pub const RUN_TIMEOUT: Duration = Duration::from_secs(30);

/// One file to feed.
pub struct Input {
    /// Where it came from, with the damage done to it.
    pub name: String,
    /// Its bytes, damaged as the name says.
    pub bytes: Vec<u8>,
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The inputs of fuzz target `target`: every file of `$SRX_FEED_CORPUS/target`
/// when that is set (relative to the workspace root), else the committed
/// seeds and damaged copies of each.
pub fn inputs(target: &str) -> Vec<Input> {
    match std::env::var_os("SRX_FEED_CORPUS") {
        // A relative DIR is taken from the workspace root (a test runs in
        // its package's folder).
        Some(dir) => read_dir(&workspace_root().join(dir).join(target)),
        None => {
            let seeds = read_dir(&workspace_root().join("fuzz/seeds").join(target));
            assert!(!seeds.is_empty(), "fuzz/seeds/{target} has no seeds");
            seeds.iter().flat_map(damaged).collect()
        }
    }
}

fn read_dir(dir: &Path) -> Vec<Input> {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut v: Vec<Input> = entries
        .map(|e| e.unwrap_or_else(|e| panic!("{}: {e}", dir.display())).path())
        .filter(|p| p.is_file())
        .map(|p| Input {
            name: p.display().to_string(),
            bytes: std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
        })
        .collect();
    v.sort_by(|a, b| a.name.cmp(&b.name));
    v
}

/// The input itself, cut at a third, at two thirds and one byte short, and
/// with every 97th byte inverted: the damage a copy, a crash or a bad disk
/// does, at places that differ from file to file.
fn damaged(i: &Input) -> Vec<Input> {
    let n = i.bytes.len();
    let mut v = vec![Input {
        name: i.name.clone(),
        bytes: i.bytes.clone(),
    }];
    for (what, len) in [
        ("a third", n / 3),
        ("two thirds", 2 * n / 3),
        ("one byte short", n.saturating_sub(1)),
    ] {
        v.push(Input {
            name: format!("{} cut to {what} ({len} of {n} bytes)", i.name),
            bytes: i.bytes[..len].to_vec(),
        });
    }
    let mut flipped = i.bytes.clone();
    for b in flipped.iter_mut().skip(11).step_by(97) {
        *b = !*b;
    }
    v.push(Input {
        name: format!("{} with every 97th byte inverted", i.name),
        bytes: flipped,
    });
    v
}

/// One binary and how it is run on an input.
pub struct Feed<'a> {
    /// The binary (`env!("CARGO_BIN_EXE_...")`).
    pub bin: &'a str,
    /// Its arguments; `{}` stands for the input's path.
    pub args: &'a [&'a str],
    /// The start of every error line (`"srxcan: "`).
    pub prefix: &'a str,
}

impl Feed<'_> {
    /// Runs the binary once per input (written to a file in `dir`); returns
    /// how many runs succeeded and how many were refused with one line.
    /// Panics (the test fails) listing every run that did not end so.
    pub fn run(&self, dir: &Path, inputs: &[Input]) -> (usize, usize) {
        std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        let path = dir.join("input");
        let (mut ok, mut refused) = (0, 0);
        let mut bad = Vec::new();
        for i in inputs {
            std::fs::write(&path, &i.bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            match self.one(&path) {
                Ok(true) => ok += 1,
                Ok(false) => refused += 1,
                Err(why) => bad.push(format!("{}: {}", i.name, why)),
            }
        }
        assert!(
            bad.is_empty(),
            "{} {:?}: {} of {} inputs did not end with exit 0 or one clear line:\n{}",
            self.bin,
            self.args,
            bad.len(),
            inputs.len(),
            bad.iter().take(10).cloned().collect::<Vec<_>>().join("\n")
        );
        (ok, refused)
    }

    /// True for exit 0, false for a failure with one clear line, else why not.
    fn one(&self, input: &Path) -> Result<bool, String> {
        let input = input.display().to_string();
        let args: Vec<String> = self.args.iter().map(|a| a.replace("{}", &input)).collect();
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(format!("ulimit -d {DATA_LIMIT_KIB} && exec \"$0\" \"$@\""))
            .arg(self.bin)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start: {e}"))?;
        // A reader thread, so that a long stderr cannot block the child.
        let Some(mut stderr) = child.stderr.take() else {
            return Err("no stderr pipe".into());
        };
        let reader = std::thread::spawn(move || {
            let mut s = Vec::new();
            let _ = stderr.read_to_end(&mut s);
            s
        });
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
                break s;
            }
            if t0.elapsed() > RUN_TIMEOUT {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!("still running after {RUN_TIMEOUT:?}"));
            }
            std::thread::sleep(Duration::from_millis(2));
        };
        let err = String::from_utf8_lossy(&reader.join().unwrap_or_default()).into_owned();
        let short: String = err.chars().take(400).collect();
        match status.code() {
            None => Err(format!("killed by a signal ({status}); stderr: {short}")),
            Some(0) if err.contains("panicked") => Err(format!("exit 0 after a panic: {short}")),
            Some(0) => Ok(true),
            Some(101 | 134) => Err(format!("{status} (a panic or an abort): {short}")),
            Some(_) => {
                // Warnings first (`NAME: warning: ...`, e.g. defaults used),
                // then the one line that says why the run stopped.
                let warning = format!("{}warning: ", self.prefix);
                let lines: Vec<&str> = err.lines().collect();
                let errors = lines.iter().filter(|l| !l.starts_with(&warning)).count();
                let last = lines.last().copied().unwrap_or("");
                if errors != 1 || last.starts_with(&warning) {
                    return Err(format!(
                        "{status} with {errors} error lines on stderr (warnings aside): {short}"
                    ));
                }
                if !last.starts_with(self.prefix) || err.contains("panicked") {
                    return Err(format!("{status}, a line not from {}: {short}", self.prefix.trim_end()));
                }
                if let Some(l) = lines.iter().find(|l| l.len() > MAX_LINE) {
                    return Err(format!("{status}, a line of {} bytes: {short}", l.len()));
                }
                if lines.iter().any(|l| l.chars().any(char::is_control)) {
                    return Err(format!("{status}, control characters in a line: {short:?}"));
                }
                Ok(false)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(script: &str) -> Result<bool, String> {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("input");
        std::fs::write(&input, b"x").unwrap();
        let args = ["-c", script];
        Feed {
            bin: "sh",
            args: &args,
            prefix: "tool: ",
        }
        .one(&input)
    }

    #[test]
    fn exit_0_and_one_clear_line_pass_and_everything_else_fails() {
        assert_eq!(outcome("exit 0"), Ok(true));
        assert_eq!(outcome("echo 'tool: bad input' >&2; exit 1"), Ok(false));
        assert_eq!(
            outcome("echo 'tool: warning: a default' >&2; echo 'tool: bad' >&2; exit 2"),
            Ok(false)
        );
        let fails = [
            ("echo 'tool: a' >&2; echo 'tool: b' >&2; exit 1", "2 error lines"),
            (
                "echo 'tool: a' >&2; echo 'tool: warning: b' >&2; exit 1",
                "1 error lines",
            ),
            ("echo 'other: bad' >&2; exit 1", "a line not from tool:"),
            ("echo \"thread 'main' panicked at x\" >&2; exit 101", "a panic"),
            ("kill -ABRT $$", "signal"),
            (
                "printf 'tool: \\033[31mred\\033[0m\\n' >&2; exit 1",
                "control characters",
            ),
            ("printf 'tool: %03000d\\n' 1 >&2; exit 1", "a line of 3006 bytes"),
        ];
        for (script, why) in fails {
            let e = outcome(script).expect_err(script);
            assert!(e.contains(why), "{script}: {e}");
        }
    }

    #[test]
    fn the_data_limit_is_in_force() {
        let e = outcome("echo tool: $(ulimit -d) >&2; echo two >&2; exit 1").unwrap_err();
        assert!(e.contains(&format!("tool: {DATA_LIMIT_KIB}")), "{e}");
    }

    #[test]
    fn damaged_copies_are_cut_and_flipped_where_they_say() {
        let i = Input {
            name: "s".into(),
            bytes: (0..=255u8).collect(),
        };
        let d = damaged(&i);
        let lens: Vec<usize> = d.iter().map(|i| i.bytes.len()).collect();
        assert_eq!(lens, [256, 85, 170, 255, 256]);
        let flipped: Vec<usize> = (0..256).filter(|&k| d[4].bytes[k] != k as u8).collect();
        assert_eq!(flipped, [11, 108, 205]);
    }
}
