//! Byte-damaged MCAP files: the reader returns messages and then at most one
//! error naming the offset, never panics, never aborts the process and never
//! sizes an allocation by a damaged length. The reads run in this process, so
//! an abort (as a failed allocation is) would kill the test binary.

use srx_testkit_io::alloc::{LargestAlloc, largest, reset_largest};
use std::io::Cursor;
use std::sync::OnceLock;

use proptest::prelude::*;
use srx_log::mcap::{
    FrameDir, McapError, McapFrameReader, McapReader, McapWriter, McapWriterOptions, RECORD_LENGTH_LIMIT, ReadEnd,
};
use srx_protocol::frame::{Frame, Timestamp};

#[global_allocator]
static ALLOC: LargestAlloc = LargestAlloc;

/// Largest allocation a read may make: a chunk's decompressed size is taken
/// from its header only up to the reader's limit; everything else is bounded
/// by the (small) file.
const ALLOC_BOUND: usize = RECORD_LENGTH_LIMIT + 1024 * 1024;

/// A recording like the recorder's: a JSON channel and raw frames, six zstd
/// chunks, summary and footer.
fn recording() -> &'static [u8] {
    static R: OnceLock<Vec<u8>> = OnceLock::new();
    R.get_or_init(|| {
        let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("mcap-damage.mcap");
        let mut w = McapWriter::create(&path, McapWriterOptions::default()).expect("create");
        let state = w
            .add_json_channel("/controller/state", "srx.State", r#"{"type":"object"}"#)
            .expect("channel");
        for i in 0..600u64 {
            let t = Timestamp(1_000_000_000 + i * 2_000_000);
            let b = (i % 251) as u8;
            let f = Frame::new(0x080 + (i as u32 % 8), &[b, b ^ 0x5A, 3, 4, 5, 6, 7, 8]).expect("frame");
            w.write_frame(t, &f, Some(if i % 2 == 0 { FrameDir::Rx } else { FrameDir::Tx }))
                .expect("frame");
            w.write_serialize(
                state,
                t,
                &serde_json::json!({ "cycle": i, "q": [0.1 * i as f64, -0.2] }),
            )
            .expect("state");
            if (i + 1) % 100 == 0 {
                w.flush().expect("flush");
            }
        }
        w.finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read back");
        let _ = std::fs::remove_file(&path);
        bytes
    })
}

/// What a whole read gave.
#[derive(Debug)]
struct Outcome {
    messages: usize,
    error: Option<McapError>,
    end: Option<ReadEnd>,
}

/// Reads every message, checking that an error is the last item.
fn read_all(bytes: &[u8]) -> Result<Outcome, TestCaseError> {
    let mut r = McapReader::new(Cursor::new(bytes));
    let mut messages = 0;
    let mut error = None;
    for m in r.by_ref() {
        prop_assert!(error.is_none(), "an item after the error {error:?}");
        match m {
            Ok(_) => messages += 1,
            Err(e) => error = Some(e),
        }
    }
    prop_assert!(r.next().is_none(), "the reader goes on after its end");
    let end = r.end();
    if error.is_some() {
        prop_assert!(end.is_none(), "an error and an end {end:?}");
    }
    Ok(Outcome { messages, error, end })
}

/// One change to the file.
#[derive(Clone, Debug)]
enum Edit {
    /// XOR one byte with a non-zero value.
    Flip(prop::sample::Index, u8),
    /// Overwrite a range with one value (0xFF and 0x6C make huge lengths).
    Fill(prop::sample::Index, usize, u8),
    /// Overwrite a range with random bytes.
    Random(prop::sample::Index, Vec<u8>),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        4 => (any::<prop::sample::Index>(), 1u8..=255).prop_map(|(i, v)| Edit::Flip(i, v)),
        2 => (
            any::<prop::sample::Index>(),
            1usize..40,
            prop_oneof![Just(0xFFu8), Just(0x6C), Just(0), any::<u8>()]
        )
            .prop_map(|(i, n, v)| Edit::Fill(i, n, v)),
        1 => (any::<prop::sample::Index>(), prop::collection::vec(any::<u8>(), 1..64))
            .prop_map(|(i, b)| Edit::Random(i, b)),
    ]
}

fn apply(bytes: &mut [u8], e: &Edit) {
    match e {
        Edit::Flip(i, v) => bytes[i.index(bytes.len())] ^= v,
        Edit::Fill(i, n, v) => {
            let s = i.index(bytes.len());
            let end = (s + n).min(bytes.len());
            bytes[s..end].fill(*v);
        }
        Edit::Random(i, b) => {
            let s = i.index(bytes.len());
            let end = (s + b.len()).min(bytes.len());
            bytes[s..end].copy_from_slice(&b[..end - s]);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    /// Any bytes changed (and maybe the file cut): messages, then the end or
    /// one error naming the offset; no panic, no abort, no absurd allocation.
    #[test]
    fn damaged_files_give_an_error_or_messages_never_a_crash(
        edits in prop::collection::vec(edit(), 1..5),
        cut in prop::option::weighted(0.2, any::<prop::sample::Index>()),
    ) {
        let mut bytes = recording().to_vec();
        reset_largest();
        for e in &edits {
            apply(&mut bytes, e);
        }
        if let Some(c) = cut {
            bytes.truncate(c.index(bytes.len() + 1));
        }
        let o = read_all(&bytes)?;
        if let Some(e) = &o.error {
            prop_assert!(e.to_string().contains("offset"), "{e}");
        } else {
            prop_assert!(o.end.is_some(), "{o:?}");
        }
        // The frame reader on top: the same, frame by frame.
        let frames = McapFrameReader::new(Cursor::new(&bytes)).take(10_000).count();
        prop_assert!(frames <= o.messages + 1);
        let largest = largest();
        prop_assert!(largest <= ALLOC_BOUND, "an allocation of {largest} bytes");
    }
}

/// A hand-made MCAP with one zstd chunk whose only record claims
/// 0x6C6C6C6C6C6C6C6C bytes (what the damaged recording that aborted the
/// process had). `with_crc`: the chunk header carries the decompressed bytes'
/// CRC (so it passes and the record length must be caught on its own).
fn chunk_with_a_huge_record(with_crc: bool) -> (Vec<u8>, u64) {
    let mut records = vec![0x05u8];
    records.extend_from_slice(&0x6C6C_6C6C_6C6C_6C6Cu64.to_le_bytes());
    records.extend_from_slice(&[0u8; 22]);
    // A zstd frame of one raw (stored) block: single segment, 1-byte content size.
    let mut zstd = vec![0x28, 0xB5, 0x2F, 0xFD, 0x20, records.len() as u8];
    let block = ((records.len() as u32) << 3) | 1;
    zstd.extend_from_slice(&block.to_le_bytes()[..3]);
    zstd.extend_from_slice(&records);

    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message start time
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message end time
    chunk.extend_from_slice(&(records.len() as u64).to_le_bytes());
    let crc = if with_crc { crc32(&records) } else { 0 };
    chunk.extend_from_slice(&crc.to_le_bytes());
    chunk.extend_from_slice(&4u32.to_le_bytes());
    chunk.extend_from_slice(b"zstd");
    chunk.extend_from_slice(&(zstd.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&zstd);

    let magic = [0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n'];
    let mut f = magic.to_vec();
    f.push(0x01); // header: empty profile and library
    f.extend_from_slice(&8u64.to_le_bytes());
    f.extend_from_slice(&[0u8; 8]);
    let chunk_at = f.len() as u64;
    f.push(0x06);
    f.extend_from_slice(&(chunk.len() as u64).to_le_bytes());
    f.extend_from_slice(&chunk);
    f.push(0x0F); // data end
    f.extend_from_slice(&4u64.to_le_bytes());
    f.extend_from_slice(&[0u8; 4]);
    f.push(0x02); // footer
    f.extend_from_slice(&20u64.to_le_bytes());
    f.extend_from_slice(&[0u8; 20]);
    f.extend_from_slice(&magic);
    (f, chunk_at)
}

/// CRC-32 (IEEE), as MCAP uses it.
fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn a_record_in_a_chunk_claiming_exabytes_is_an_error_naming_the_chunk() {
    for with_crc in [false, true] {
        let (bytes, chunk_at) = chunk_with_a_huge_record(with_crc);
        let o = read_all(&bytes).expect("one error at the end");
        assert_eq!(o.messages, 0);
        let e = o.error.expect("an error");
        assert!(
            matches!(e, McapError::Malformed { offset, .. } if offset == chunk_at),
            "crc {with_crc}: {e}"
        );
        assert!(e.to_string().contains(&format!("offset {chunk_at}")), "{e}");
        assert!(largest() <= ALLOC_BOUND);
    }
}

#[test]
fn a_chunk_with_a_wrong_crc_yields_none_of_its_messages() {
    let bytes = recording();
    // The first chunk's compressed data: somewhere after its header.
    let first_chunk = bytes.windows(4).position(|w| w == b"zstd").expect("a zstd chunk");
    let mut damaged = bytes.to_vec();
    damaged[first_chunk + 40] ^= 0x01;
    let o = read_all(&damaged).expect("one error at the end");
    assert_eq!(o.messages, 0, "{o:?}");
    let e = o.error.expect("an error");
    assert!(matches!(e, McapError::Malformed { .. }), "{e}");
}

#[test]
fn the_undamaged_recording_reads_whole() {
    let o = read_all(recording()).expect("read");
    assert!(o.error.is_none(), "{o:?}");
    assert_eq!(o.messages, 1200);
    assert_eq!(o.end, Some(ReadEnd::Complete));
    let frames = McapFrameReader::new(Cursor::new(recording()))
        .collect::<Result<Vec<_>, _>>()
        .expect("frames");
    assert_eq!(frames.len(), 600);
}

#[test]
fn an_error_quoting_a_damaged_chunk_is_one_short_printable_line() {
    // Found by the `mcap` fuzz target: a chunk whose compression name runs
    // into its compressed bytes was reported with those bytes (2 KB of
    // binary, control characters included) in the message.
    let bytes = recording();
    let name_at = bytes.windows(4).position(|w| w == b"zstd").expect("a zstd chunk");
    let mut damaged = bytes.to_vec();
    damaged[name_at - 4..name_at].copy_from_slice(&200u32.to_le_bytes());
    let o = read_all(&damaged).expect("one error at the end");
    let e = o.error.expect("an error").to_string();
    assert!(e.len() < 300, "{} bytes: {e}", e.len());
    assert!(!e.chars().any(char::is_control), "{e:?}");
    assert!(e.starts_with("malformed MCAP record at offset"), "{e}");
}
