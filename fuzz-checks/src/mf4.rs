//! The `mf4` fuzz target's checks (fuzz/fuzz_targets/mf4.rs): see [`mf4`].

use crate::{MAX_RECORDS, check_error_text, check_logged_frame};
use srx_driver::log::mf4::{MdfReader, ReadEnd, mdf_iface};
use std::io::Cursor;

fn read(data: &[u8], lenient: bool) -> usize {
    let len = data.len() as u64;
    let mut r = match MdfReader::new(Cursor::new(data), lenient) {
        Ok(r) => r,
        Err(e) => {
            check_error_text(&e);
            return 0;
        }
    };
    let _ = r.groups();
    let mut n = 0;
    for _ in 0..MAX_RECORDS {
        match r.next_frame() {
            None => break,
            Some(Ok(f)) => {
                check_logged_frame(f.t, &mdf_iface(f.channel), &f.frame);
                assert!(f.block < len, "data block at {} of {len}", f.block);
                n += 1;
            }
            Some(Err(e)) => {
                let s = check_error_text(&e);
                assert!(s.contains("offset"), "an MDF error without an offset: {s}");
                if !lenient {
                    break;
                }
            }
        }
    }
    // A file cut short may end before the block a link names, so the
    // offset may lie past the end; the length is the file's.
    if let Some(ReadEnd::Truncated { file_len, .. }) = r.end() {
        assert_eq!(file_len, len);
    }
    if let Some(s) = r.last_skipped() {
        check_error_text(&s);
    }
    n
}

/// The ASAM MDF 4 reader (`MdfReader`) directly, on arbitrary bytes, strict
/// and lenient. Asserts: valid frames that survive a candump round trip,
/// each in a data block inside the file; errors are one printable line that
/// names an offset; the lenient reader reads at least the strict one's frames.
pub fn mf4(data: &[u8]) {
    let strict = read(data, false);
    let lenient = read(data, true);
    assert!(lenient >= strict, "lenient {lenient} < strict {strict}");
}
