//! The `mcap` fuzz target's checks (fuzz/fuzz_targets/mcap.rs): see [`mcap`].

use crate::{MAX_RECORDS, check_error_text, check_logged_frame};
use srx_driver::log::mcap::{McapError, McapFrameReader, McapReader, ReadEnd};

fn error_offset(e: &McapError) -> Option<u64> {
    match e {
        McapError::Io { offset, .. }
        | McapError::Malformed { offset, .. }
        | McapError::BadRecord { offset, .. }
        | McapError::MissingChannel { offset, .. }
        | McapError::BadFrame { offset, .. } => Some(*offset),
        _ => None,
    }
}

/// The MCAP reader: every message of any channel (`McapReader`) and the
/// `/can/raw` frames (`McapFrameReader`), on arbitrary bytes. Asserts: every
/// frame is valid and survives a candump round trip; every record offset an
/// error or a message names lies inside the input; errors are one printable
/// line; a truncation names an offset inside the file and the file's length.
pub fn mcap(data: &[u8]) {
    let len = data.len() as u64;
    let mut all = McapReader::new(data);
    for _ in 0..MAX_RECORDS {
        match all.next() {
            None => break,
            Some(Ok(m)) => assert!(m.offset < len, "message at offset {} of {len}", m.offset),
            Some(Err(e)) => {
                check_error_text(&e);
                let off = error_offset(&e).expect("a read error names its offset");
                assert!(off <= len, "error at offset {off} of {len}: {e}");
            }
        }
    }
    if let Some(ReadEnd::Truncated { offset, file_len, .. }) = all.end() {
        assert_eq!(file_len, len);
        assert!(offset <= len);
    }
    let mut frames = McapFrameReader::new(data);
    for _ in 0..MAX_RECORDS {
        match frames.next_message() {
            None => break,
            Some(Ok(m)) => {
                check_logged_frame(m.t, "mcap", &m.frame);
                assert!(m.offset < len);
            }
            Some(Err(e)) => {
                check_error_text(&e);
                let off = error_offset(&e).expect("a read error names its offset");
                assert!(off <= len, "error at offset {off} of {len}: {e}");
            }
        }
    }
}
