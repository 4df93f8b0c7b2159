//! Byte-damaged and truncated MDF 4 files, read through the one log reader:
//! frames, then at most one error naming the byte offset; never a panic,
//! never an allocation sized by a damaged length field; in lenient mode no
//! error at all (damage is skipped and counted, a tear is reported as the
//! truncation). The files: python-can's and asammdf's (tests/data/mf4/:
//! DT blocks, transposed DZ, an HL list of DZ blocks; their metadata after
//! the data) and ours (tests/common/mf4_build.rs: metadata first, an
//! unsorted data group, a DL list). The reads run in this process, so an
//! abort (as a failed allocation is) would kill the test binary.

#[path = "it/mf4_build.rs"]
mod mf4_build;

mod damage;

use srx_testkit_io::alloc::LargestAlloc;
use std::io::Cursor;
use std::sync::OnceLock;

use mf4_build::{Options, Store, build};
use proptest::prelude::*;
use srx_log::mcap::FrameDir;
use srx_log::read::{LogError, LogReader};
use srx_protocol::frame::Frame;

#[global_allocator]
static ALLOC: LargestAlloc = LargestAlloc;

/// Largest allocation a read may make when a length field is damaged: the
/// MDF reader's 256 KiB window per data group, with room; the test's copies
/// of the files are smaller.
const ALLOC_BOUND: usize = 512 << 10;

/// Largest allocation when any bytes are damaged: a damaged deflate stream
/// may expand up to its block's stated size, which is capped (twice the cap:
/// the decompressed block and its untransposed copy).
const DATA_BOUND: usize = 2 * srx_log::mf4::MAX_DZ as usize;

/// The end of the header block: damage before it is refused outright.
const HEADER_END: usize = 64 + 104;

fn fixture(name: &str) -> Vec<u8> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/mf4")
        .join(name);
    std::fs::read(p).expect("fixture")
}

fn frames() -> Vec<(u64, u8, Frame, Option<FrameDir>)> {
    (0..600)
        .map(|i| {
            let b = (i as u8).wrapping_mul(37);
            let f = match i % 20 {
                0 => Frame::new_remote(0x321, false, 8).expect("frame"),
                1 => Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).expect("frame"),
                2 => Frame::new_fd(0x123, false, 1, &[b; 16]).expect("frame"),
                3..=6 => Frame::new_extended(0x18FF_0000 | i as u32 & 0xFF, &[b, 1, 2]).expect("frame"),
                _ => Frame::new(0x100 + (i % 7) as u32, &[b, b ^ 1, 4, 5, 6, 7]).expect("frame"),
            };
            (i as u64 * 1_000_000, (i % 2) as u8, f, Some(FrameDir::Rx))
        })
        .collect()
}

/// The test files: python-can DT, python-can transposed DZ, asammdf HL
/// list, ours unsorted in a DL of DZ blocks, ours sorted plain.
fn files() -> &'static [Vec<u8>] {
    static F: OnceLock<Vec<Vec<u8>>> = OnceLock::new();
    F.get_or_init(|| {
        let fs = frames();
        vec![
            fixture("pycan-c0.mf4"),
            fixture("pycan-c2.mf4"),
            fixture("asammdf-list.mf4"),
            build(
                &fs,
                &Options {
                    store: Store::Deflate,
                    fragment: 4000,
                    unsorted: true,
                    int_time: false,
                },
            ),
            build(&fs, &Options::default()),
        ]
    })
}

/// How a read went.
struct Outcome {
    n: usize,
    err: Option<LogError>,
    truncation: Option<(u64, u64)>,
    skipped: u64,
    /// Times never go back.
    ordered: bool,
}

fn read(bytes: Vec<u8>, lenient: bool) -> Outcome {
    let mut r = match LogReader::from_seekable("damaged.mf4", Box::new(Cursor::new(bytes)), lenient, None) {
        Ok(r) => r,
        Err(e) => {
            return Outcome {
                n: 0,
                err: Some(e),
                truncation: None,
                skipped: 0,
                ordered: true,
            };
        }
    };
    let (mut n, mut err, mut last, mut ordered) = (0, None, 0, true);
    while let Some(rec) = r.next_record() {
        match rec {
            Ok(rec) => {
                n += 1;
                ordered &= rec.t.as_nanos() >= last;
                last = rec.t.as_nanos();
            }
            Err(e) => {
                assert!(err.is_none(), "a second error after {err:?}");
                err = Some(e);
            }
        }
    }
    Outcome {
        n,
        err,
        truncation: r.truncation(),
        skipped: r.skipped(),
        ordered,
    }
}

#[test]
fn the_undamaged_files_read_whole() {
    for (i, f) in files().iter().enumerate() {
        let o = read(f.clone(), false);
        assert!(o.err.is_none(), "file {i}: {:?}", o.err);
        assert_eq!(o.n, if i < 3 { 200 } else { 600 }, "file {i}");
        assert!(o.ordered, "file {i}");
    }
}

/// Offsets of the blocks of `b` (an `##XX` id at an 8-byte boundary).
fn blocks(b: &[u8]) -> Vec<usize> {
    (HEADER_END..b.len().saturating_sub(24))
        .step_by(8)
        .filter(|&i| b[i..i + 2] == *b"##" && b[i + 2].is_ascii_uppercase() && b[i + 3].is_ascii_uppercase())
        .collect()
}

fn edit() -> impl Strategy<Value = (prop::sample::Index, u8)> {
    (any::<prop::sample::Index>(), any::<u8>())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 160, ..ProptestConfig::default() })]

    /// Any bytes after the header block changed (and maybe the file cut):
    /// frames, then the end or one error naming the offset; lenient mode
    /// gives no error; no panic, no absurd allocation.
    #[test]
    fn damaged_files_give_frames_and_an_error_with_the_offset_never_a_crash(
        which in 0usize..5,
        edits in prop::collection::vec(edit(), 1..6),
        cut in prop::option::weighted(0.3, any::<prop::sample::Index>()),
    ) {
        let mut bytes = files()[which].clone();
        damage::damage(&mut bytes, HEADER_END, &edits, cut);
        damage::strict_names_the_offset_lenient_has_no_error(bytes, DATA_BOUND, |b, lenient| read(b, lenient).err)?;
    }

    /// A length field (a block's length or link count, a DZ block's sizes,
    /// a DL block's count) set to any value: an error naming the offset (or
    /// frames, when the value happens to fit), never an allocation of what
    /// it claims.
    #[test]
    fn damaged_length_fields_never_allocate_what_they_claim(
        which in 0usize..5,
        block in any::<prop::sample::Index>(),
        field in 0usize..4,
        size in prop_oneof![any::<u64>(), Just(u64::MAX), Just(u32::MAX as u64), Just(1 << 40), 0u64..200],
    ) {
        let mut bytes = files()[which].clone();
        let bs = blocks(&bytes);
        let at = bs[block.index(bs.len())];
        let id = [bytes[at + 2], bytes[at + 3]];
        let links = u64::from_le_bytes(bytes[at + 16..at + 24].try_into().expect("8 bytes")) as usize;
        let data = at + 24 + 8 * links;
        // The field: the length, the link count, or (DZ) the original and
        // compressed sizes, (DL) the count.
        let (p, w) = match (field, &id) {
            (0, _) => (at + 8, 8),
            (1, _) => (at + 16, 8),
            (2, b"DZ") => (data + 8, 8),
            (3, b"DZ") => (data + 16, 8),
            (_, b"DL") => (data + 4, 4),
            _ => (at + 8, 8),
        };
        if p + w <= bytes.len() {
            bytes[p..p + w].copy_from_slice(&size.to_le_bytes()[..w]);
        }
        damage::strict_names_the_offset_lenient_has_no_error(bytes, ALLOC_BOUND, |b, lenient| read(b, lenient).err)?;
    }

    /// Our sorted file (metadata first, then the data of the data, error and
    /// remote frame groups, one DT block each) cut anywhere in its data:
    /// exactly the records wholly before the cut, in time order; strict mode
    /// then a truncation error, lenient mode the same frames and the
    /// truncation reported.
    #[test]
    fn a_cut_file_gives_exactly_the_records_before_the_cut(cut in any::<prop::sample::Index>()) {
        let full = &files()[4];
        let dts: Vec<usize> = blocks(full).into_iter().filter(|&b| full[b + 2..b + 4] == *b"DT").collect();
        prop_assert_eq!(dts.len(), 3);
        let len = dts[0] + cut.index(full.len() - dts[0]);
        let whole: usize = dts
            .iter()
            .zip([84usize, 84, 17])
            .map(|(&b, rec)| {
                let block_len = u64::from_le_bytes(full[b + 8..b + 16].try_into().expect("8 bytes")) as usize;
                let end = (b + block_len).min(len);
                if len < b + 24 { 0 } else { (end - b - 24) / rec }
            })
            .sum();
        let strict = read(full[..len].to_vec(), false);
        let lenient = read(full[..len].to_vec(), true);
        prop_assert!(lenient.err.is_none(), "lenient: {:?}", lenient.err);
        prop_assert_eq!(lenient.n, whole);
        prop_assert_eq!(strict.n, whole);
        prop_assert!(strict.ordered && lenient.ordered);
        prop_assert_eq!(lenient.skipped, 0);
        let e = strict.err.as_ref().map(|e| e.to_string()).unwrap_or_default();
        prop_assert!(strict.err.as_ref().is_some_and(LogError::is_truncation), "{}", e);
        // The block the file ends in, or (a link past the end) before.
        let (_, file_len) = lenient.truncation.unwrap_or_default();
        prop_assert_eq!(file_len, len as u64);
    }
}

/// Regression guard: a file named `.mf4` whose identification is damaged
/// would be read as candump text ("line 1: expected '('"); it is refused as
/// not (or no longer) MDF.
#[test]
fn an_mf4_name_without_the_identification_is_refused() {
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("damaged-start.mf4");
    let mut bytes = files()[1].clone();
    bytes[..4].copy_from_slice(b"MDX ");
    std::fs::write(&path, &bytes).expect("write");
    let e = LogReader::open_file(&path, true).err().expect("refused");
    assert!(matches!(e, LogError::NotMdf { .. }), "{e}");
    assert!(
        e.to_string().contains("does not start with the MDF identification"),
        "{e}"
    );
}

#[test]
fn a_version_of_control_bytes_is_quoted_in_one_printable_line() {
    // Found by the `mf4` fuzz target: the identification block's version
    // text was echoed as it was, NUL and escape bytes included.
    let mut bytes = fixture("pycan-c2.mf4");
    bytes[8..16].copy_from_slice(b"K.\x05\x1b[3\0m");
    bytes[28..30].copy_from_slice(&65535u16.to_le_bytes());
    let e = match LogReader::from_seekable("damaged.mf4", Box::new(Cursor::new(bytes)), false, None) {
        Ok(_) => panic!("a version 65535 file was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("only MDF 4 is read"), "{e}");
    assert!(!e.chars().any(char::is_control), "{e:?}");
}
