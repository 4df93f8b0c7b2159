//! ASAM MDF 4 bus logging through the one log reader: files written by
//! python-can and asammdf (committed under tests/data/mf4/, made by
//! `tests/peers/mf4_write.py write tests/data/mf4/source.log DIR`), layouts
//! they do not write (tests/common/mf4_build.rs), and bad input.

use crate::mf4_build;

use mf4_build::{Options, START_NS, Store, build};
use srx_log::candump::CandumpReader;
use srx_log::mcap::FrameDir;
use srx_log::mf4::MdfError;
use srx_log::read::{LogError, LogFormat, LogReader, Place};
use srx_protocol::frame::{Frame, FrameKind, Timestamp};
use std::io::Cursor;
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mf4").join(name)
}

type Rec = (Timestamp, String, Frame, Option<FrameDir>);

/// Every record of a reader, or the error that stopped it.
fn read_all(r: &mut LogReader) -> (Vec<Rec>, Option<LogError>) {
    let mut v = Vec::new();
    while let Some(rec) = r.next_record() {
        match rec {
            Ok(rec) => {
                assert!(matches!(rec.place, Place::Mdf { .. }), "{:?}", rec.place);
                v.push((rec.t, rec.iface.to_owned(), rec.frame, rec.dir));
            }
            Err(e) => return (v, Some(e)),
        }
    }
    (v, None)
}

fn open(bytes: Vec<u8>, lenient: bool) -> Result<LogReader, LogError> {
    LogReader::from_seekable("test.mf4", Box::new(Cursor::new(bytes)), lenient, None)
}

/// The source log of the fixtures as python-can wrote it: every fifth
/// frame sent (Tx); python-can's candump reader keeps of an error frame only
/// that it is one (no class, no data, no interface: bus channel 0).
fn source() -> Vec<Rec> {
    let text = std::fs::read(data("source.log")).expect("source.log");
    let mut r = CandumpReader::new(&text[..]);
    let mut v = Vec::new();
    let mut i = 0;
    while let Some(rec) = r.next_record() {
        let rec = rec.expect("source.log is a candump log");
        let dir = if i % 5 == 0 { FrameDir::Tx } else { FrameDir::Rx };
        let (iface, frame) = if rec.frame.kind == FrameKind::Error {
            ("can0".to_owned(), Frame::new_error(0, &[]).expect("frame"))
        } else {
            (rec.iface.replacen("vcan", "can", 1), rec.frame)
        };
        v.push((rec.t, iface, frame, Some(dir)));
        i += 1;
    }
    v
}

fn assert_same(name: &str, got: &[Rec], want: &[Rec], tol_ns: u64) {
    assert_eq!(got.len(), want.len(), "{name}: frame count");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(
            (&g.1, g.2, g.3),
            (&w.1, w.2, w.3),
            "{name} frame {i}: interface, frame or direction"
        );
        assert!(
            g.0.as_nanos().abs_diff(w.0.as_nanos()) <= tol_ns,
            "{name} frame {i}: {} ns, want {} ns",
            g.0.as_nanos(),
            w.0.as_nanos()
        );
    }
}

#[test]
fn python_can_and_asammdf_files_read_as_the_log_they_were_written_from() {
    let src = source();
    assert_eq!(src.len(), 200);
    // python-can computes its MF4 times in floating point: within 1 us.
    for (file, layout) in [
        ("pycan-c0.mf4", "DT blocks"),
        ("pycan-c2.mf4", "transposed DZ"),
        ("asammdf-list.mf4", "HL list of DZ blocks"),
    ] {
        let mut r = LogReader::open_file(&data(file), false).expect(file);
        assert_eq!(r.format(), LogFormat::Mf4, "{file}");
        let (got, err) = read_all(&mut r);
        assert!(err.is_none(), "{file} ({layout}): {err:?}");
        assert_same(file, &got, &src, 1_000);
    }
    // asammdf's own layout (MDF 4.20, fields in another order): data frames only.
    let want: Vec<Rec> = src
        .iter()
        .filter(|r| matches!(r.2.kind, FrameKind::Data | FrameKind::Fd))
        .cloned()
        .collect();
    let mut r = LogReader::open_file(&data("asammdf-own.mf4"), false).expect("asammdf-own");
    let (got, err) = read_all(&mut r);
    assert!(err.is_none(), "{err:?}");
    assert_same("asammdf-own.mf4", &got, &want, 1_000);
}

/// Every kind of frame, on three bus channels, both directions.
fn frames(n: usize) -> Vec<(u64, u8, Frame, Option<FrameDir>)> {
    (0..n)
        .map(|i| {
            let b = (i as u8).wrapping_mul(37);
            let f = match i % 12 {
                0 => Frame::new_remote(0x321, i % 24 == 0, 8).expect("frame"),
                1 => Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).expect("frame"),
                2 => Frame::new_fd(0x123, false, (i % 4) as u8, &[b; 16]).expect("frame"),
                3 => Frame::new_fd(0x1234_5678, true, 1, &[b; 64]).expect("frame"),
                4 => Frame::new(0x7FF, &[b; 8])
                    .expect("frame")
                    .with_len8_dlc(13)
                    .expect("frame"),
                5..=7 => Frame::new_extended(0x18FF_0000 | i as u32 & 0xFF, &[b, 1, 2]).expect("frame"),
                _ => Frame::new(0x100 + (i % 7) as u32, &[b, b ^ 1, b ^ 2, b ^ 3][..i % 5]).expect("frame"),
            };
            let dir = if i % 3 == 0 { FrameDir::Tx } else { FrameDir::Rx };
            (i as u64 * 250_123, (i % 3) as u8, f, Some(dir))
        })
        .collect()
}

fn want(fs: &[(u64, u8, Frame, Option<FrameDir>)]) -> Vec<Rec> {
    fs.iter()
        .map(|(t, c, f, d)| (Timestamp(START_NS + t), format!("can{c}"), *f, *d))
        .collect()
}

#[test]
fn every_layout_of_the_standard_reads_every_frame_kind_in_time_order() {
    let fs = frames(3000);
    for store in [Store::Plain, Store::Deflate, Store::Transposed] {
        for unsorted in [false, true] {
            for fragment in [1000, 1 << 20] {
                let o = Options {
                    store,
                    fragment,
                    unsorted,
                    int_time: false,
                };
                let (got, err) = read_all(&mut open(build(&fs, &o), false).expect("open"));
                assert!(err.is_none(), "{o:?}: {err:?}");
                // Float seconds of up to 0.75 s: well under 1 ns off.
                assert_same(&format!("{o:?}"), &got, &want(&fs), 1);
            }
        }
    }
}

#[test]
fn integer_times_with_a_linear_conversion_read_to_their_resolution() {
    let fs = frames(100);
    let o = Options {
        int_time: true,
        ..Options::default()
    };
    let (got, err) = read_all(&mut open(build(&fs, &o), false).expect("open"));
    assert!(err.is_none(), "{err:?}");
    let w: Vec<Rec> = want(&fs)
        .into_iter()
        .map(|(t, i, f, d)| (Timestamp(t.0 - t.0 % 1000), i, f, d))
        .collect();
    assert_same("integer us", &got, &w, 0);
}

/// The file offset of the first block `id` in `b`.
fn find(b: &[u8], id: &[u8; 4]) -> usize {
    b.windows(4).position(|w| w == id).expect("block")
}

#[test]
fn a_record_whose_fields_make_no_frame_is_an_error_naming_it_and_skipped_in_lenient_mode() {
    let fs = frames(50);
    let mut bytes = build(&fs, &Options::default());
    // The first data record of the first DT block: DataLength 200.
    let dt = find(&bytes, b"##DT");
    bytes[dt + 24 + 15] = 200;
    let (got, err) = read_all(&mut open(bytes.clone(), false).expect("open"));
    let e = err.expect("an error");
    let msg = e.to_string();
    assert!(
        msg.contains("record 0 of the CAN_DataFrame group") && msg.contains(&format!("offset {dt}")),
        "{msg}"
    );
    assert!(got.len() < 50);
    let mut r = open(bytes, true).expect("open");
    let (got, err) = read_all(&mut r);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(got.len(), 49);
    assert_eq!(r.skipped(), 1);
    assert!(r.last_skipped().unwrap_or_default().contains("data length 200"));
}

#[test]
fn a_damaged_data_block_is_skipped_and_reading_resumes_at_the_next_block() {
    let fs = frames(600);
    let o = Options {
        store: Store::Deflate,
        fragment: 840,
        ..Options::default()
    };
    let mut bytes = build(&fs, &o);
    let dz = find(&bytes, b"##DZ");
    // Damage its zlib data.
    let at = dz + 48 + 10;
    bytes[at] ^= 0xFF;
    bytes[at + 1] ^= 0xFF;
    let (_, err) = read_all(&mut open(bytes.clone(), false).expect("open"));
    let e = err.expect("an error");
    assert!(
        matches!(e, LogError::Mdf { source: MdfError::BadData { offset, .. }, .. } if offset == dz as u64),
        "{e}"
    );
    let mut r = open(bytes, true).expect("open");
    let (got, err) = read_all(&mut r);
    assert!(err.is_none(), "{err:?}");
    // One block of 10 data records lost, no more.
    let data = fs
        .iter()
        .filter(|f| matches!(f.2.kind, FrameKind::Data | FrameKind::Fd))
        .count();
    assert_eq!(got.len(), fs.len() - 10, "{} data frames", data);
    assert_eq!(r.skipped(), 1);
}

#[test]
fn compression_this_reader_lacks_is_named() {
    let mut bytes = build(
        &frames(20),
        &Options {
            store: Store::Deflate,
            ..Options::default()
        },
    );
    let dz = find(&bytes, b"##DZ");
    bytes[dz + 24 + 2] = 2; // zstd (MDF 4.3)
    let (_, err) = read_all(&mut open(bytes.clone(), false).expect("open"));
    let msg = err.expect("an error").to_string();
    assert!(msg.contains("zstd") && msg.contains(&format!("offset {dz}")), "{msg}");
    // Lenient: that group's block is skipped, the others read.
    let mut r = open(bytes, true).expect("open");
    let (got, err) = read_all(&mut r);
    assert!(err.is_none(), "{err:?}");
    assert!(
        !got.is_empty() && got.len() < 20 && r.skipped() == 1,
        "{} {} {:?}",
        got.len(),
        r.skipped(),
        r.last_skipped()
    );
}

#[test]
fn a_cut_file_gives_the_frames_before_the_cut_and_a_truncation() {
    let fs = frames(400);
    let full = build(&fs, &Options::default());
    // Our files put the metadata first: a cut in the last group's data.
    let len = full.len() - 100;
    let (got, err) = read_all(&mut open(full[..len].to_vec(), false).expect("open"));
    let e = err.expect("an error");
    assert!(e.is_truncation() && e.to_string().contains("ends early"), "{e}");
    let mut r = open(full[..len].to_vec(), true).expect("open");
    let (lgot, err) = read_all(&mut r);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(lgot, got, "lenient and strict read the same frames");
    let (offset, file_len) = r.truncation().expect("a truncation");
    assert!(offset < len as u64 && file_len == len as u64);
    // Every record wholly before the cut: all but the last 6 remote frames
    // (17-byte records; the last group's data ends the file).
    assert_eq!(lgot.len(), fs.len() - 6);
    let remote = |v: &[Rec]| v.iter().filter(|f| f.2.kind == FrameKind::Remote).count();
    assert_eq!(remote(&lgot), remote(&want(&fs)) - 6);
    // python-can's files keep their metadata last: cut, nothing is left.
    let pc = std::fs::read(data("pycan-c0.mf4")).expect("fixture");
    let cut = pc[..pc.len() / 2].to_vec();
    let e = open(cut.clone(), false).err().expect("refused");
    assert!(e.is_truncation(), "{e}");
    let mut r = open(cut, true).expect("lenient");
    assert!(read_all(&mut r).0.is_empty());
    assert!(r.truncation().is_some());
}

#[test]
fn files_that_are_not_mdf4_are_refused_saying_what_they_are() {
    // A name of MDF without the identification.
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mf4-bad");
    std::fs::create_dir_all(&dir).expect("dir");
    let p = dir.join("not.mf4");
    std::fs::write(&p, "(1.0) can0 123#\n").expect("write");
    let e = LogReader::open_file(&p, true).err().expect("refused");
    assert!(
        matches!(e, LogError::NotMdf { .. }) && e.to_string().contains("MDF identification"),
        "{e}"
    );
    // MDF 3.
    let mut b = std::fs::read(data("pycan-c0.mf4")).expect("fixture");
    b[8..12].copy_from_slice(b"3.30");
    b[28..30].copy_from_slice(&330u16.to_le_bytes());
    let e = open(b, true).err().expect("refused");
    assert!(e.to_string().contains("only MDF 4 is read"), "{e}");
    // A header block that is not one.
    let mut b = std::fs::read(data("pycan-c0.mf4")).expect("fixture");
    b[64..68].copy_from_slice(b"##XX");
    let e = open(b, true).err().expect("refused");
    assert!(e.to_string().contains("offset 64"), "{e}");
}
