//! Byte-damaged and truncated BLF files, read through the one log reader:
//! frames, then at most one error naming the byte offset; never a panic,
//! never an allocation sized by a damaged length field; in lenient mode no
//! error at all (damage is skipped and counted, a tear is reported as the
//! truncation). The reads run in this process, so an abort (as a failed
//! allocation is) would kill the test binary.

mod damage;

use srx_testkit_io::alloc::LargestAlloc;
use std::io::Cursor;
use std::sync::OnceLock;

use proptest::prelude::*;
use srx_log::blf::{BlfWriter, CONTAINER_LEN};
use srx_log::mcap::FrameDir;
use srx_log::read::{LogError, LogReader};
use srx_protocol::frame::{Frame, Timestamp};

#[global_allocator]
static ALLOC: LargestAlloc = LargestAlloc;

/// Largest allocation a read may make: the log reader's 1 MiB read buffer
/// (the BLF reader's own window is 256 KiB); the test's copies of the files
/// are smaller.
const ALLOC_BOUND: usize = 1 << 20;

const T0: u64 = 1_765_000_000_000_000_000;

fn frame(i: usize) -> (Timestamp, &'static str, Frame, Option<FrameDir>) {
    let b = (i as u8).wrapping_mul(37);
    let f = match i % 50 {
        0 => Frame::new_remote(0x321, false, 8).expect("frame"),
        1 => Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).expect("frame"),
        2 => Frame::new_fd(0x123, false, 1, &[b; 16]).expect("frame"),
        3..=10 => Frame::new_extended(0x18FF_0000 | (i as u32 & 0xFF), &[b, 1, 2]).expect("frame"),
        _ => Frame::new(0x100 + (i % 7) as u32, &[b, b ^ 1, b ^ 2, b ^ 3, 4, 5, 6, 7]).expect("frame"),
    };
    let iface = if i % 3 == 0 { "vcan1" } else { "vcan0" };
    let dir = (i % 5 == 0).then_some(FrameDir::Tx);
    (Timestamp(T0 + i as u64 * 250_000), iface, f, dir)
}

/// Frames enough for three containers and a part.
const FRAMES: usize = 3 * CONTAINER_LEN / 48 + 500;

/// The test log, compressed (`level` 6) or stored (0).
fn blf(level: u32) -> &'static [u8] {
    static Z: OnceLock<Vec<u8>> = OnceLock::new();
    static S: OnceLock<Vec<u8>> = OnceLock::new();
    let cell = if level == 0 { &S } else { &Z };
    cell.get_or_init(|| {
        let mut w = BlfWriter::with_level(Cursor::new(Vec::new()), level).expect("writer");
        for i in 0..FRAMES {
            let (t, iface, f, dir) = frame(i);
            w.write(t, iface, &f, dir).expect("write");
        }
        w.finish().expect("finish").0.into_inner()
    })
}

/// How a read went. Frames are compared as they come (a list of them would
/// be the largest allocation of the test).
struct Outcome {
    /// Frames read.
    n: usize,
    /// Every frame read is the test log's frame of that index.
    prefix: bool,
    err: Option<LogError>,
    truncation: Option<(u64, u64)>,
    skipped: u64,
}

fn read(bytes: Vec<u8>, lenient: bool) -> Outcome {
    let mut r = match LogReader::from_reader("damaged.blf", Box::new(Cursor::new(bytes)), lenient, None) {
        Ok(r) => r,
        Err(e) => {
            return Outcome {
                n: 0,
                prefix: true,
                err: Some(e),
                truncation: None,
                skipped: 0,
            };
        }
    };
    let (mut n, mut prefix) = (0, true);
    let mut err = None;
    while let Some(rec) = r.next_record() {
        match rec {
            Ok(rec) => {
                let (t, iface, f, _) = frame(n);
                // vcan0 is channel 1, read back as can0.
                prefix &= (rec.t, rec.iface, rec.frame) == (t, &iface[1..], f);
                n += 1;
            }
            Err(e) => {
                assert!(err.is_none(), "a second error after {:?}", err);
                err = Some(e);
            }
        }
    }
    Outcome {
        n,
        prefix,
        err,
        truncation: r.truncation(),
        skipped: r.skipped(),
    }
}

#[test]
fn the_undamaged_logs_read_back_whole() {
    for level in [0, 6] {
        let o = read(blf(level).to_vec(), false);
        assert!(o.err.is_none(), "{:?}", o.err);
        assert_eq!(o.n, FRAMES);
        assert!(o.prefix, "a frame differs");
    }
}

/// The frames whose objects lie wholly in the first `len` bytes of the
/// stored test log (32-byte container headers, `CONTAINER_LEN` bytes of
/// objects each; a classic frame's object is 48 bytes, an error frame's 64,
/// an FD frame's 116).
fn complete_in_stored(len: usize) -> usize {
    let x = len - 144;
    let per = 32 + CONTAINER_LEN;
    let avail = x / per * CONTAINER_LEN + (x % per).saturating_sub(32);
    let mut end = 0;
    (0..FRAMES)
        .take_while(|&i| {
            end += match frame(i).2.kind {
                srx_protocol::frame::FrameKind::Error => 64,
                srx_protocol::frame::FrameKind::Fd => 116,
                _ => 48,
            };
            end <= avail
        })
        .count()
}

fn edit() -> impl Strategy<Value = (prop::sample::Index, u8)> {
    (any::<prop::sample::Index>(), any::<u8>())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Any bytes after the file header changed (and maybe the file cut):
    /// frames, then the end or one error naming the offset; lenient mode
    /// gives no error; no panic, no absurd allocation.
    #[test]
    fn damaged_files_give_frames_and_an_error_with_the_offset_never_a_crash(
        stored in any::<bool>(),
        edits in prop::collection::vec(edit(), 1..6),
        cut in prop::option::weighted(0.3, any::<prop::sample::Index>()),
    ) {
        let mut bytes = blf(if stored { 0 } else { 6 }).to_vec();
        damage::damage(&mut bytes, 144, &edits, cut);
        damage::strict_names_the_offset_lenient_has_no_error(bytes, ALLOC_BOUND, |b, lenient| read(b, lenient).err)?;
    }

    /// A length field (a container's or an inner object's size) set to any
    /// value: an error naming the offset (or frames, when the value happens
    /// to fit), never an allocation of what it claims.
    #[test]
    fn damaged_length_fields_never_allocate_what_they_claim(
        stored in any::<bool>(),
        inner in any::<bool>(),
        which in any::<prop::sample::Index>(),
        size in prop_oneof![any::<u32>(), Just(u32::MAX), Just(0x7FFF_FFFF), 0u32..64],
    ) {
        let mut bytes = blf(if stored { 0 } else { 6 }).to_vec();
        // The containers' offsets, from their sizes.
        let mut offs = Vec::new();
        let mut at = 144usize;
        while at + 16 <= bytes.len() {
            offs.push(at);
            let n = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().expect("4 bytes")) as usize;
            at += n + n % 4;
        }
        let field = if inner && stored {
            // An inner object of a stored container: after the 32-byte container header.
            let c = offs[which.index(offs.len())];
            c + 32 + 48 * which.index(100) + 8
        } else {
            offs[which.index(offs.len())] + 8
        };
        bytes[field..field + 4].copy_from_slice(&size.to_le_bytes());
        damage::strict_names_the_offset_lenient_has_no_error(bytes, ALLOC_BOUND, |b, lenient| read(b, lenient).err)?;
    }

    /// A file cut anywhere after its header: the frames before the tear,
    /// exactly; strict mode then a truncation error, lenient mode the same
    /// frames and the truncation reported (a cut between two containers
    /// leaves a shorter, whole file).
    #[test]
    fn a_cut_file_gives_exactly_the_frames_before_the_cut(
        stored in any::<bool>(),
        cut in any::<prop::sample::Index>(),
    ) {
        let full = blf(if stored { 0 } else { 6 });
        let len = 144 + cut.index(full.len() - 144);
        let strict = read(full[..len].to_vec(), false);
        prop_assert!(strict.prefix);
        let lenient = read(full[..len].to_vec(), true);
        prop_assert!(lenient.prefix);
        prop_assert!(lenient.err.is_none(), "lenient: {:?}", lenient.err);
        prop_assert_eq!(lenient.n, strict.n);
        prop_assert_eq!(lenient.skipped, 0);
        match &strict.err {
            Some(e) => {
                prop_assert!(e.is_truncation(), "{}", e);
                prop_assert!(e.to_string().contains("--lenient") || e.to_string().contains("ends early"), "{}", e);
                prop_assert!(lenient.truncation.is_some());
                let (offset, file_len) = lenient.truncation.unwrap_or_default();
                prop_assert!(offset < len as u64 && file_len == len as u64, "{offset} {file_len} {len}");
            }
            None => prop_assert!(lenient.truncation.is_none()),
        }
        // Stored: exactly the objects before the cut; compressed: at least
        // those of the whole containers before it.
        if stored {
            prop_assert_eq!(strict.n, complete_in_stored(len));
        } else {
            let whole = complete_in_stored(144 + (len - 144) / (32 + CONTAINER_LEN) * (32 + CONTAINER_LEN));
            prop_assert!(strict.n >= whole, "{} < {}", strict.n, whole);
        }
    }
}

/// Regression guard: a file named `.blf` whose signature is damaged would
/// be read as candump text ("line 1: expected '('"); it is refused as not
/// (or no longer) BLF.
#[test]
fn a_blf_name_without_the_signature_is_refused() {
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("damaged-start.blf");
    let mut bytes = blf(6).to_vec();
    bytes[..4].copy_from_slice(b"LOGX");
    std::fs::write(&path, &bytes).expect("write");
    let e = LogReader::open_file(&path, true).err().expect("refused");
    assert!(matches!(e, LogError::NotBlf { .. }), "{e}");
    assert!(e.to_string().contains("does not start with the BLF signature"), "{e}");
}
