//! The checks of the text-log fuzz targets (fuzz/fuzz_targets/asc.rs,
//! trc.rs, pycsv.rs): each runs [`text_reader`] on its format.

use crate::{MAX_RECORDS, check_error_text, check_frame, check_logged_frame, line_count};
use srx_driver::log::text::{TextFormat, TextReader};

/// The Vector ASC reader (`TextReader` in `TextFormat::Asc`): see [`text_reader`].
pub fn asc(data: &[u8]) {
    text_reader(data, TextFormat::Asc);
}

/// The PEAK TRC reader (`TextReader` in `TextFormat::Trc`): see [`text_reader`].
pub fn trc(data: &[u8]) {
    text_reader(data, TextFormat::Trc);
}

/// The python-can CSV reader (`TextReader` in `TextFormat::Csv`): see [`text_reader`].
pub fn pycsv(data: &[u8]) {
    text_reader(data, TextFormat::Csv);
}

/// One text reader directly, on arbitrary bytes, strict and lenient.
/// Asserts: valid frames that survive a candump round trip; a strict error
/// names a line of the input, is one printable line, and ends the read; the
/// lenient reader never fails on in-memory input, skips at most one line per
/// line, and reads at least the frames the strict one read.
fn text_reader(data: &[u8], format: TextFormat) {
    let lines = line_count(data);
    let mut r = TextReader::new(data, format);
    let mut strict = 0usize;
    for _ in 0..MAX_RECORDS {
        match r.next_numbered() {
            None => break,
            Some(Ok((line, rec))) => {
                assert!((1..=lines).contains(&line), "line {line} of {lines}");
                check_logged_frame(rec.t, rec.iface, &rec.frame);
                strict += 1;
            }
            Some(Err(e)) => {
                check_error_text(&e);
                assert!(
                    (1..=lines).contains(&e.line()),
                    "error at line {} of {lines}: {e}",
                    e.line()
                );
                break;
            }
        }
    }
    let mut r = TextReader::new(data, format);
    r.set_lenient(true);
    let mut lenient = 0usize;
    for _ in 0..MAX_RECORDS {
        match r.next_record() {
            None => break,
            Some(Ok(rec)) => {
                check_frame(&rec.frame);
                lenient += 1;
            }
            Some(Err(e)) => panic!("lenient reader failed on in-memory input: {e}"),
        }
    }
    assert!(r.skipped() <= lines);
    assert!(lenient >= strict, "lenient {lenient} < strict {strict}");
}
