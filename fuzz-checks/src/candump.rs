//! The `candump` fuzz target's checks (fuzz/fuzz_targets/candump.rs): see [`candump`].

use crate::{MAX_RECORDS, check_error_text, check_frame, check_logged_frame, line_count};
use srx_driver::log::candump::{CandumpReader, parse_line};

/// The candump (`candump -L`) reader, strict and lenient, on arbitrary bytes.
/// Asserts: every frame is a valid frame and reads back from the candump line
/// the writer makes of it; every error names a line of the input and is one
/// printable line; the lenient reader never fails on a line, and it reads at
/// least the frames the strict one read before its first error.
pub fn candump(data: &[u8]) {
    let lines = line_count(data);
    let mut strict_frames = 0usize;
    let mut r = CandumpReader::new(data);
    for _ in 0..MAX_RECORDS {
        match r.next_record() {
            None => break,
            Some(Ok(rec)) => {
                check_logged_frame(rec.t, rec.iface, &rec.frame);
                strict_frames += 1;
            }
            Some(Err(e)) => {
                check_error_text(&e);
                let line = e.line().expect("a read error names its line");
                assert!((1..=lines).contains(&line), "error at line {line} of {lines}: {e}");
                break;
            }
        }
    }
    let mut lenient = CandumpReader::lenient(data);
    let mut lenient_frames = 0usize;
    for _ in 0..MAX_RECORDS {
        match lenient.next_record() {
            None => break,
            Some(Ok(rec)) => {
                check_frame(&rec.frame);
                lenient_frames += 1;
            }
            Some(Err(e)) => panic!("lenient reader failed on in-memory input: {e}"),
        }
    }
    assert!(
        lenient_frames >= strict_frames,
        "lenient {lenient_frames} < strict {strict_frames}"
    );
    assert!(lenient.skipped() <= lines);
    // One line on its own, as `srxcan` and the tests parse it.
    let first = data.split(|&b| b == b'\n').next().unwrap_or_default();
    if let Ok(Some(rec)) = parse_line(first) {
        check_frame(&rec.frame);
    }
}
