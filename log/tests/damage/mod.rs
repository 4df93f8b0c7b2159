//! What the damage tests (blf_damage, mf4_damage) share: damaging a file's
//! bytes after its header, and the one check every damaged read must pass.
//! Each test binary includes it with `mod damage;`.

use proptest::prelude::*;
use proptest::sample::Index;
use srx_log::read::LogError;
use srx_testkit_io::alloc::{largest, reset_largest};

/// Sets each of `edits` (an index into the bytes after `header_end`, a
/// value) and, with `cut`, truncates the file at a point after `header_end`.
pub fn damage(bytes: &mut Vec<u8>, header_end: usize, edits: &[(Index, u8)], cut: Option<Index>) {
    for (at, v) in edits {
        let i = header_end + at.index(bytes.len() - header_end);
        bytes[i] = *v;
    }
    if let Some(c) = cut {
        bytes.truncate(header_end + c.index(bytes.len() - header_end));
    }
}

/// `bytes` read strictly, then leniently, with `read(bytes, lenient)` (the
/// read's error, if any): a strict error names the byte offset, a lenient
/// read has none, and neither allocates more than `alloc_bound` bytes at once.
pub fn strict_names_the_offset_lenient_has_no_error(
    bytes: Vec<u8>,
    alloc_bound: usize,
    read: impl Fn(Vec<u8>, bool) -> Option<LogError>,
) -> Result<(), TestCaseError> {
    reset_largest();
    if let Some(e) = read(bytes.clone(), false) {
        prop_assert!(e.to_string().contains("offset"), "{}", e);
    }
    let lenient = read(bytes, true);
    prop_assert!(lenient.is_none(), "lenient: {:?}", lenient);
    prop_assert!(largest() <= alloc_bound, "allocated {}", largest());
    Ok(())
}
