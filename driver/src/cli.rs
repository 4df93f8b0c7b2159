//! What the binaries (`srxcan`, `srx-controller`, `srx-sim-ecu`, `srx-ecu-conformance`) share
//! at their edge with the user: checked output, checked durations, the
//! same-file check, bounded reads and quoting file content in errors.
//!
//! - Output: [`outln`] writes a line to standard output and reports a failed
//!   write (a full disk, a closed descriptor) as an [`OutputError`] instead of
//!   panicking as `println!` does. The convention of all three binaries: a
//!   write error is one line on stderr and exit 1; a closed pipe
//!   ([`OutputError::Closed`], `srxcan decode log | head`) ends the output
//!   quietly and the command keeps the exit status it had earned (0 for a
//!   plain listing), as `git log | head` does. [`errln`] writes a line to
//!   standard error and never panics (when stderr itself is gone there is
//!   nowhere left to say so).
//! - [`duration_from_secs`]: a `Duration` from a float the user gave, with an
//!   error for NaN, negative, infinite and absurdly large values (where
//!   `Duration::from_secs_f64` panics).
//! - [`same_file`]: two paths naming one file (by device and inode: hard
//!   links, symlinks, `./`), and [`stdin_is`]: standard input is that file.
//! - [`read_limited`]: a file read whole, refused when larger than a limit,
//!   without reading more than the limit first.
//! - [`quote`]: file content made safe to print in a one-line error.
//! - Usage errors: [`usage_line`] turns clap's rendering of a refused command
//!   line into the one line every binary prints, `NAME: error: ... (see NAME
//!   --help)`, with exit [`USAGE_EXIT`]; `usage_exit` (feature `clap`) ends
//!   a run whose command line clap refused that way, `--help` and
//!   `--version` with exit 0.

use std::io::{self, Read, Write};
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::time::Duration;

/// Standard output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The reader went away (`EPIPE`): not an error to report, the output just ends.
    #[error("standard output was closed")]
    Closed,
    /// Any other write error (`ENOSPC`, `EBADF`, ...).
    #[error("cannot write to standard output: {0}")]
    Io(#[source] io::Error),
}

impl From<io::Error> for OutputError {
    fn from(e: io::Error) -> Self {
        if e.kind() == io::ErrorKind::BrokenPipe {
            OutputError::Closed
        } else {
            OutputError::Io(e)
        }
    }
}

/// Writes `text` and a newline to standard output and flushes it.
pub fn outln(text: &str) -> Result<(), OutputError> {
    let mut out = io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.write_all(b"\n")?;
    out.flush()?;
    Ok(())
}

/// Writes `text` and a newline to standard error; a failure is ignored
/// (stderr is where failures would be reported), never a panic.
pub fn errln(text: &str) {
    let mut err = io::stderr().lock();
    let _ = err.write_all(text.as_bytes());
    let _ = err.write_all(b"\n");
    let _ = err.flush();
}

/// Writes `text` (no newline added) to standard error, like [`errln`].
pub fn err_write(text: &str) {
    let mut err = io::stderr().lock();
    let _ = err.write_all(text.as_bytes());
    let _ = err.flush();
}

/// The longest duration a user-given number of seconds may ask for: one
/// year. No timeout, grace period or run of this project is anywhere near it;
/// a larger value is a typo or an attempt to get "forever".
pub const MAX_DURATION_S: f64 = 365.0 * 24.0 * 3600.0;

/// A number of seconds that cannot be a duration.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{value:?} s is not a duration: give a finite number of seconds from 0 to {MAX_DURATION_S} (one year)")]
pub struct DurationError {
    /// The value given.
    pub value: f64,
}

/// `secs` seconds as a [`Duration`]; an error for NaN, infinite, negative
/// and values above [`MAX_DURATION_S`]. Use it for every duration that comes
/// from a float the user gave (command line, experiment file).
pub fn duration_from_secs(secs: f64) -> Result<Duration, DurationError> {
    if !(secs.is_finite() && (0.0..=MAX_DURATION_S).contains(&secs)) {
        return Err(DurationError { value: secs });
    }
    Duration::try_from_secs_f64(secs).map_err(|_| DurationError { value: secs })
}

/// Whether `a` and `b` are the same file (same device and inode), which
/// catches hard links and symlinks as well as equal paths. `false` when
/// either does not exist (an output about to be created is no input).
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// Whether standard input is the file at `path` (`srxcan convert - x.log < x.log`).
pub fn stdin_is(path: &Path) -> bool {
    use std::os::fd::AsFd;
    let Ok(fd) = io::stdin().as_fd().try_clone_to_owned() else {
        return false;
    };
    let (Ok(i), Ok(p)) = (std::fs::File::from(fd).metadata(), std::fs::metadata(path)) else {
        return false;
    };
    // A pipe or terminal has an inode too, but never the output file's.
    i.dev() == p.dev() && i.ino() == p.ino()
}

/// A file that cannot be read whole.
#[derive(Debug, thiserror::Error)]
pub enum ReadLimitedError {
    /// The OS refused (not found, permission, a directory, ...).
    #[error("{0}")]
    Io(#[from] io::Error),
    /// More than the limit.
    #[error("larger than {limit} bytes, the most this reads (is it the right file?)")]
    TooLarge {
        /// The limit \[bytes\].
        limit: u64,
    },
}

/// Reads the file at `path` whole, refusing it when it is larger than
/// `limit` bytes without reading more than `limit + 1` bytes (`/dev/zero`
/// ends at once).
pub fn read_limited(path: &Path, limit: u64) -> Result<Vec<u8>, ReadLimitedError> {
    let f = std::fs::File::open(path)?;
    let mut buf = Vec::new();
    f.take(limit.saturating_add(1)).read_to_end(&mut buf)?;
    if buf.len() as u64 > limit {
        return Err(ReadLimitedError::TooLarge { limit });
    }
    Ok(buf)
}

pub use srx_log::quote::{QUOTE_MAX_CHARS, push_escaped, quote};

/// The exit status of a usage error (clap's, and the convention of getopt
/// tools); every binary documents it in its `--help`.
pub const USAGE_EXIT: u8 = 2;

/// clap's rendering of a usage error (`e.render().to_string()`) as one line
/// for the binary `bin`: its message (a list it puts on lines of their own,
/// such as the missing arguments or the possible values, joined in) and its
/// tips, without the usage block, then where the help is (`bin --help`, or
/// `bin COMMAND --help` when the error is about a subcommand). Control
/// characters of the command line are escaped, so the line stays one line.
pub fn usage_line(bin: &str, rendered: &str, command: Option<&str>) -> String {
    let mut parts: Vec<String> = Vec::new();
    for paragraph in rendered.split("\n\n") {
        let paragraph = paragraph.trim();
        if paragraph.is_empty() || paragraph.starts_with("Usage:") || paragraph.starts_with("For more information") {
            continue;
        }
        let lines: Vec<&str> = paragraph.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        parts.push(lines.join(" "));
    }
    let message = parts.join("; ");
    let message = message.strip_prefix("error: ").unwrap_or(&message);
    let mut line = format!("{bin}: error: ");
    for c in message.chars() {
        if c.is_control() {
            line.extend(c.escape_default());
        } else {
            line.push(c);
        }
    }
    match command {
        Some(c) => line.push_str(&format!(" (see {bin} {c} --help)")),
        None => line.push_str(&format!(" (see {bin} --help)")),
    }
    line
}

/// Ends a run of the binary `bin` whose command line clap refused:
/// `--help` and `--version` print to stdout (exit 0), a bare command that
/// needs a subcommand prints the help to stderr (exit [`USAGE_EXIT`]), and
/// a usage error is one line on stderr, [`usage_line`], exit [`USAGE_EXIT`].
/// `command` is the subcommand the error is about, if any (for the pointer
/// to its `--help`).
#[cfg(feature = "clap")]
pub fn usage_exit(bin: &str, e: &clap::Error, command: Option<&str>) -> std::process::ExitCode {
    use clap::error::ErrorKind;
    use std::process::ExitCode;
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            // A closed stdout (`BIN --help | head -1`) is no failure; a full disk
            // (`BIN --help > /dev/full`) is: the help never arrived.
            match e.print().and_then(|()| io::stdout().flush()) {
                Err(io) if io.kind() != io::ErrorKind::BrokenPipe => {
                    errln(&format!("{bin}: cannot write to standard output: {io}"));
                    ExitCode::FAILURE
                }
                _ => ExitCode::SUCCESS,
            }
        }
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            ExitCode::from(USAGE_EXIT)
        }
        _ => {
            errln(&usage_line(bin, &e.render().to_string(), command));
            ExitCode::from(USAGE_EXIT)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_from_bad_floats_are_errors_not_panics() {
        for v in [f64::NAN, f64::INFINITY, -1.0, 1e20, 1e300, -0.0001] {
            assert!(duration_from_secs(v).is_err(), "{v}");
        }
        assert_eq!(duration_from_secs(1.5), Ok(Duration::from_millis(1500)));
        assert_eq!(duration_from_secs(0.0), Ok(Duration::ZERO));
    }

    #[test]
    fn same_file_sees_hard_links() {
        let dir = std::env::temp_dir().join(format!("srx-cli-same-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let a = dir.join("a.log");
        std::fs::write(&a, "x").unwrap();
        std::fs::hard_link(&a, dir.join("b.mcap")).unwrap();
        assert!(same_file(&a, &dir.join("b.mcap")));
        assert!(!same_file(&a, &dir.join("c.mcap")));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_usage_error_is_one_line_with_its_list_and_a_pointer_to_help() {
        let rendered = "error: the following required arguments were not provided:\n  --bus <ADDR>\n  <OUT>\n\n\
                        Usage: srxcan record --bus <ADDR> <OUT>\n\nFor more information, try '--help'.\n";
        assert_eq!(
            usage_line("srxcan", rendered, Some("record")),
            "srxcan: error: the following required arguments were not provided: --bus <ADDR> <OUT> \
             (see srxcan record --help)"
        );
        let rendered =
            "error: unexpected argument '--x\u{1b}' found\n\n  tip: to pass '--x' as a value, use '-- --x'\n";
        assert_eq!(
            usage_line("srx-sim-ecu", rendered, None),
            "srx-sim-ecu: error: unexpected argument '--x\\u{1b}' found; tip: to pass '--x' as a value, use '-- --x' \
             (see srx-sim-ecu --help)"
        );
    }

    #[test]
    fn read_limited_refuses_an_endless_file_at_the_limit() {
        let e = read_limited(Path::new("/dev/zero"), 1000).unwrap_err();
        assert!(matches!(e, ReadLimitedError::TooLarge { limit: 1000 }), "{e}");
    }
}
