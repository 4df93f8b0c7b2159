//! The `log_read` fuzz target's checks (fuzz/fuzz_targets/log_read.rs): see [`log_read`].

use crate::{check_error_text, check_log_reader};
use srx_driver::log::read::{ForeignFormat, LogReader, detect_foreign_format};
use std::io::Cursor;

fn open(data: &[u8], lenient: bool, seekable: bool) -> Option<LogReader> {
    let total = Some(data.len() as u64);
    let r = if seekable {
        LogReader::from_seekable("fuzz", Box::new(Cursor::new(data.to_vec())), lenient, total)
    } else {
        LogReader::from_reader("fuzz", Box::new(Cursor::new(data.to_vec())), lenient, total)
    };
    match r {
        Ok(r) => Some(r),
        Err(e) => {
            let s = check_error_text(&e);
            assert!(s.starts_with("fuzz:"), "the error does not name the log: {s}");
            None
        }
    }
}

/// The one log reader (`LogReader`), which detects the format from the first
/// bytes, on arbitrary bytes: from a seekable source (a file; MDF is read in
/// place) and from a pipe (standard input), strict and lenient. Asserts what
/// [`crate::check_log_reader`] does, and that the lenient reader reads at
/// least as many frames as the strict one, and a pipe as many as a file.
pub fn log_read(data: &[u8]) {
    let strict = open(data, false, true).map(|r| check_log_reader(r, data));
    let lenient = open(data, true, true).map(|r| check_log_reader(r, data));
    if let (Some(s), Some(l)) = (strict, lenient) {
        assert!(l >= s, "lenient read {l} frames, strict {s}");
    }
    // A pipe: an MDF file would be spooled to a temporary file, which only
    // costs time here; the MDF reader itself is the `mf4` target.
    if detect_foreign_format(data) != Some(ForeignFormat::AsamMdf) {
        let piped = open(data, true, false).map(|r| check_log_reader(r, data));
        assert_eq!(piped, lenient, "a pipe and a file read differently");
    }
}
