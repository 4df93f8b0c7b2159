//! The reader and the writer on hand-built and written files: every object
//! kind, containers, damage, torn files, times.

use super::object::*;
use super::reader::{INNER_BUF, INNER_BUF_START};
use super::systemtime::{ns_to_systemtime, systemtime_to_ns};
use super::*;
use crate::le_bytes::u32_at;
use crate::mcap::FrameDir;
use flate2::{Compress, Compression, FlushCompress};
use srx_protocol::frame::{Frame, Timestamp};
use std::io::Cursor;

const T0: [u16; 8] = [2023, 11, 2, 14, 22, 13, 20, 0]; // 1_700_000_000 s
const T0_NS: u64 = 1_700_000_000_000_000_000;

fn file_header(start: [u16; 8]) -> Vec<u8> {
    let mut h = vec![0u8; FILE_HEADER_LEN];
    h[..4].copy_from_slice(BLF_MAGIC);
    h[4..8].copy_from_slice(&(FILE_HEADER_LEN as u32).to_le_bytes());
    for (i, v) in start.iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&v.to_le_bytes());
    }
    h
}

/// An object with a version 1 or 2 header, padded as python-can pads.
fn obj(obj_type: u32, version: u16, flags: u32, ts: u64, body: &[u8]) -> Vec<u8> {
    let hs = if version == 1 { OBJ_V1_LEN } else { OBJ_V2_LEN };
    let size = hs + body.len();
    let mut o = Vec::new();
    o.extend_from_slice(OBJ_MAGIC);
    o.extend_from_slice(&(hs as u16).to_le_bytes());
    o.extend_from_slice(&version.to_le_bytes());
    o.extend_from_slice(&(size as u32).to_le_bytes());
    o.extend_from_slice(&obj_type.to_le_bytes());
    o.extend_from_slice(&flags.to_le_bytes());
    o.extend_from_slice(&[0u8; 4]);
    o.extend_from_slice(&ts.to_le_bytes());
    o.resize(hs, 0);
    o.extend_from_slice(body);
    o.resize(o.len() + size % 4, 0);
    o
}

fn container(method: u16, data: &[u8]) -> Vec<u8> {
    let payload = if method == ZLIB_DEFLATE {
        let mut c = Compress::new(Compression::default(), true);
        let mut out = Vec::with_capacity(data.len() * 2 + 64);
        c.compress_vec(data, &mut out, FlushCompress::Finish).expect("compress");
        out
    } else {
        data.to_vec()
    };
    let size = OBJ_BASE_LEN + CONTAINER_HEADER_LEN + payload.len();
    let mut o = Vec::new();
    o.extend_from_slice(OBJ_MAGIC);
    o.extend_from_slice(&16u16.to_le_bytes());
    o.extend_from_slice(&1u16.to_le_bytes());
    o.extend_from_slice(&(size as u32).to_le_bytes());
    o.extend_from_slice(&LOG_CONTAINER.to_le_bytes());
    o.extend_from_slice(&method.to_le_bytes());
    o.extend_from_slice(&[0u8; 6]);
    o.extend_from_slice(&(data.len() as u32).to_le_bytes());
    o.extend_from_slice(&[0u8; 4]);
    o.extend_from_slice(&payload);
    o.resize(o.len() + size % 4, 0);
    o
}

fn can_msg(channel: u16, flags: u8, dlc: u8, raw_id: u32, data: [u8; 8]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&channel.to_le_bytes());
    b.extend_from_slice(&[flags, dlc]);
    b.extend_from_slice(&raw_id.to_le_bytes());
    b.extend_from_slice(&data);
    b
}

struct Read {
    frames: Vec<BlfFrame>,
    err: Option<BlfError>,
    end: Option<ReadEnd>,
    skipped: u64,
}

fn read(bytes: &[u8], lenient: bool) -> Read {
    let mut r = match BlfReader::new(Cursor::new(bytes), lenient) {
        Ok(r) => r,
        Err(e) => {
            return Read {
                frames: vec![],
                err: Some(e),
                end: None,
                skipped: 0,
            };
        }
    };
    let mut frames = Vec::new();
    let mut err = None;
    while let Some(f) = r.next_frame() {
        match f {
            Ok(f) => frames.push(f),
            Err(e) => err = Some(e),
        }
    }
    Read {
        frames,
        err,
        end: r.end(),
        skipped: r.skipped(),
    }
}

#[test]
fn systemtime_is_utc_wall_time_both_ways() {
    assert_eq!(systemtime_to_ns(T0), Some(T0_NS));
    // A leap day, with milliseconds; the day of week is Thursday (4).
    let st = [2024, 2, 4, 29, 23, 59, 58, 999];
    let ns = systemtime_to_ns(st).expect("valid");
    assert_eq!(ns, 1_709_251_198_999_000_000);
    assert_eq!(ns_to_systemtime(ns + 123_456), st);
    assert_eq!(ns_to_systemtime(T0_NS), T0);
    // Zeros (no start time) and impossible dates give no start.
    assert_eq!(systemtime_to_ns([0; 8]), None);
    assert_eq!(systemtime_to_ns([2023, 2, 0, 29, 0, 0, 0, 0]), None);
    assert_eq!(systemtime_to_ns([2023, 13, 0, 1, 0, 0, 0, 0]), None);
}

#[test]
fn a_start_time_past_2554_is_no_start_not_an_overflow() {
    // Found by the `blf` fuzz target: year 65535 overflowed u64
    // nanoseconds (a panic in debug, a wrapped start time in release).
    assert_eq!(systemtime_to_ns([65535, 12, 0, 31, 23, 59, 59, 999]), None);
    assert_eq!(systemtime_to_ns([2555, 1, 0, 1, 0, 0, 0, 0]), None);
    assert!(systemtime_to_ns([2554, 1, 0, 1, 0, 0, 0, 0]).is_some());
    let file = file_header([65535, 12, 0, 31, 23, 59, 59, 999]);
    let r = BlfReader::new(&file[..], false).expect("a header with an impossible start still reads");
    assert_eq!(r.start(), Timestamp(0));
}

fn every_kind() -> Vec<(Timestamp, &'static str, Frame, Option<FrameDir>)> {
    let t = |us: u64| Timestamp(T0_NS + 123_000_000 + us * 1000 + 7);
    vec![
        (t(0), "vcan0", Frame::new(0x123, &[1, 2, 3]).unwrap(), None),
        (
            t(10),
            "vcan0",
            Frame::new_extended(0x18FF_1234, &[9; 8]).unwrap(),
            Some(FrameDir::Tx),
        ),
        (
            t(20),
            "can3",
            Frame::new_remote(0x7FF, false, 4).unwrap(),
            Some(FrameDir::Rx),
        ),
        (t(30), "can3", Frame::new_remote(0x1_0000, true, 0).unwrap(), None),
        (
            t(40),
            "vcan0",
            Frame::new(0x10, &[0; 8]).unwrap().with_len8_dlc(13).unwrap(),
            None,
        ),
        (
            t(50),
            "vcan0",
            Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).unwrap(),
            None,
        ),
        (
            t(60),
            "mcap",
            Frame::new_fd(0x321, false, 1, &[7; 64]).unwrap(),
            Some(FrameDir::Tx),
        ),
        (
            t(70),
            "mcap",
            Frame::new_fd(0x1ABC_DEF0, true, 3, &[1; 12]).unwrap(),
            None,
        ),
        (t(80), "vcan0", Frame::new_fd(0x5, false, 2, &[]).unwrap(), None),
        (t(90), "vcan0", Frame::new(0x0, &[]).unwrap(), None),
    ]
}

#[test]
fn what_the_writer_writes_reads_back_frame_for_frame() {
    for level in [0, 6] {
        let mut w = BlfWriter::with_level(Cursor::new(Vec::new()), level).unwrap();
        for (t, iface, f, dir) in every_kind() {
            w.write(t, iface, &f, dir).unwrap();
        }
        let (out, stats) = w.finish().unwrap();
        assert_eq!(stats.frames, 10);
        // Numbered names keep their number; "mcap" takes the first free channel.
        assert_eq!(
            stats.channels,
            vec![("vcan0".to_owned(), 1), ("can3".to_owned(), 4), ("mcap".to_owned(), 2)]
        );
        let r = read(out.get_ref(), false);
        assert!(r.err.is_none(), "{:?}", r.err);
        assert_eq!(r.end, Some(ReadEnd::Complete));
        let want: Vec<_> = every_kind()
            .into_iter()
            .map(|(t, iface, f, dir)| {
                let ch = match iface {
                    "vcan0" => 1,
                    "can3" => 4,
                    _ => 2,
                };
                (t, ch, f, dir.unwrap_or(FrameDir::Rx))
            })
            .collect();
        let got: Vec<_> = r.frames.iter().map(|f| (f.t, f.channel, f.frame, f.dir)).collect();
        assert_eq!(got, want, "level {level}");
    }
}

#[test]
fn frames_span_containers_and_places_name_the_container() {
    let n = 3 * CONTAINER_LEN / 48 + 17;
    let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
    for i in 0..n {
        let f = Frame::new((i % 0x800) as u32, &(i as u64).to_le_bytes()).unwrap();
        w.write(Timestamp(T0_NS + i as u64 * 1000), "can0", &f, None).unwrap();
    }
    let (out, stats) = w.finish().unwrap();
    assert_eq!(stats.containers, 4);
    let r = read(out.get_ref(), false);
    assert!(r.err.is_none(), "{:?}", r.err);
    assert_eq!(r.frames.len(), n);
    for (i, f) in r.frames.iter().enumerate() {
        assert_eq!(f.frame.data(), (i as u64).to_le_bytes());
        assert_eq!(f.t, Timestamp(T0_NS + i as u64 * 1000));
    }
    // The object that straddles the first two containers starts in the first.
    let k = CONTAINER_LEN / 48;
    assert_eq!((r.frames[k].container, r.frames[k].offset), (144, (k * 48) as u64));
    assert!(r.frames[k + 1].container > 144);
}

#[test]
fn the_inner_buffer_starts_small_and_grows_to_its_cap_on_a_long_file() {
    // One frame: the reader zeroes 4 KB, not the 256 KB a long file uses.
    let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
    w.write(Timestamp(T0_NS), "can0", &Frame::new(0x10, &[1, 2]).unwrap(), None)
        .unwrap();
    let (out, _) = w.finish().unwrap();
    let mut r = BlfReader::new(out.get_ref().as_slice(), false).unwrap();
    assert!(r.next_frame().unwrap().is_ok());
    assert!(r.next_frame().is_none());
    assert_eq!(r.buf.len(), INNER_BUF_START);
    // Many containers: every frame intact across each growth, and the
    // buffer at its cap, not past it.
    let n = 4 * INNER_BUF / 48;
    let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
    for i in 0..n {
        let f = Frame::new((i % 0x800) as u32, &(i as u64).to_le_bytes()).unwrap();
        w.write(Timestamp(T0_NS + i as u64), "can0", &f, None).unwrap();
    }
    let (out, _) = w.finish().unwrap();
    let mut r = BlfReader::new(out.get_ref().as_slice(), false).unwrap();
    let mut i = 0u64;
    while let Some(f) = r.next_frame() {
        let f = f.unwrap();
        assert_eq!((f.frame.data(), f.t), (&i.to_le_bytes()[..], Timestamp(T0_NS + i)));
        i += 1;
    }
    assert_eq!(i, n as u64);
    assert_eq!(r.end(), Some(ReadEnd::Complete));
    assert_eq!(r.buf.len(), INNER_BUF);
}

#[test]
fn objects_of_vector_tools_read_as_python_can_reads_them() {
    let mut data = Vec::new();
    // CAN_MESSAGE2 with a version 2 header and 10 µs units: 12.345 ms.
    data.extend(obj(CAN_MESSAGE2, 2, TIME_TEN_MICS, 1234, &{
        let mut b = can_msg(2, 0, 2, 0x100, [0xAA, 0xBB, 0, 0, 0, 0, 0, 0]);
        b.extend_from_slice(&[0u8; 8]); // frame length, bit count, reserved
        b
    }));
    // An object of another type (a 13-byte body: padded) is skipped.
    data.extend(obj(65, 1, TIME_ONE_NANS, 0, &[0x55; 13]));
    // CAN_FD_MESSAGE_64: 64 valid bytes of which 16 are present (python-can #1905), BRS.
    let mut b = vec![3u8, 15, 64, 0];
    b.extend_from_slice(&(0x8000_0042u32).to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(&(FD64_EDL | FD64_BRS).to_le_bytes());
    b.extend_from_slice(&[0u8; 18]);
    b.extend_from_slice(&[1, 0]); // dir Tx, no ext data
    b.extend_from_slice(&[0u8; 4]);
    b.extend_from_slice(&[0xCD; 16]);
    data.extend(obj(CAN_FD_MESSAGE_64, 1, TIME_ONE_NANS, 5, &b));
    // CAN_FD_MESSAGE without EDL: a classic frame.
    let mut b = can_msg(1, 0, 3, 0x7, [0; 8]);
    b.truncate(8);
    b.extend_from_slice(&[0u8; 5]);
    b.extend_from_slice(&[0, 3]); // fd flags, valid bytes
    b.extend_from_slice(&[0u8; 5]);
    b.extend_from_slice(&[1, 2, 3]);
    b.resize(84, 0);
    data.extend(obj(CAN_FD_MESSAGE, 1, TIME_ONE_NANS, 6, &b));
    let mut file = file_header(T0);
    // A top-level object that is not a container is skipped.
    file.extend(obj(65, 1, TIME_ONE_NANS, 0, &[1, 2, 3]));
    let (a, b) = data.split_at(50);
    file.extend(container(NO_COMPRESSION, a));
    file.extend(container(ZLIB_DEFLATE, b));
    let r = read(&file, false);
    assert!(r.err.is_none(), "{:?}", r.err);
    let got: Vec<_> = r
        .frames
        .iter()
        .map(|f| (f.t.as_nanos() - T0_NS, f.channel, f.frame, f.dir))
        .collect();
    let mut fd = [0u8; 64];
    fd[..16].fill(0xCD);
    assert_eq!(
        got,
        vec![
            (12_340_000, 2, Frame::new(0x100, &[0xAA, 0xBB]).unwrap(), FrameDir::Rx),
            (5, 3, Frame::new_fd(0x42, true, 1, &fd).unwrap(), FrameDir::Tx),
            (6, 1, Frame::new(0x7, &[1, 2, 3]).unwrap(), FrameDir::Rx),
        ]
    );
}

#[test]
fn a_file_without_start_time_gives_times_from_the_measurement_start() {
    let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
    w.write(Timestamp(2_500_000_123), "can0", &Frame::new(1, &[]).unwrap(), None)
        .unwrap();
    let (out, _) = w.finish().unwrap();
    assert_eq!(&out.get_ref()[40..56], &[0u8; 16]);
    let r = read(out.get_ref(), false);
    assert_eq!(r.frames[0].t, Timestamp(2_500_000_123));
}

#[test]
fn a_damaged_container_size_is_an_error_with_its_offset_and_allocates_nothing() {
    let mut file = file_header(T0);
    let mut c = container(ZLIB_DEFLATE, &obj(CAN_MESSAGE, 1, 2, 0, &can_msg(1, 0, 0, 1, [0; 8])));
    c[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
    file.extend(c);
    let r = read(&file, false);
    let e = r.err.expect("error").to_string();
    assert!(e.contains("at offset 144") && e.contains("exceeds"), "{e}");
    // Lenient: skipped and counted, the read ends.
    let r = read(&file, true);
    assert!(r.err.is_none() && r.frames.is_empty());
    assert_eq!(r.skipped, 1);
}

#[test]
fn a_damaged_inner_object_size_is_an_error_naming_container_and_offset() {
    let good = obj(CAN_MESSAGE, 1, 2, 1, &can_msg(1, 0, 1, 0x11, [5; 8]));
    let mut bad = obj(CAN_MESSAGE, 1, 2, 2, &can_msg(1, 0, 1, 0x12, [6; 8]));
    bad[8..12].copy_from_slice(&0x7FFF_FFF0u32.to_le_bytes());
    let data = [good.clone(), bad, good].concat();
    let mut file = file_header(T0);
    file.extend(container(ZLIB_DEFLATE, &data));
    let r = read(&file, false);
    assert_eq!(r.frames.len(), 1);
    let e = r.err.expect("error").to_string();
    assert!(e.contains("offset 48 of the log container at file offset 144"), "{e}");
    // Lenient: the bad object is skipped, the next one read.
    let r = read(&file, true);
    assert_eq!(r.frames.len(), 2);
    assert_eq!(r.skipped, 1);
}

#[test]
fn a_can_object_that_makes_no_frame_is_skipped_in_lenient_mode() {
    // An 11-bit frame with a 12-bit id.
    let bad = obj(CAN_MESSAGE, 1, 2, 1, &can_msg(1, 0, 1, 0xFFF, [0; 8]));
    let good = obj(CAN_MESSAGE, 1, 2, 1, &can_msg(1, 0, 1, 0x11, [5; 8]));
    let mut file = file_header(T0);
    file.extend(container(NO_COMPRESSION, &[bad, good].concat()));
    let r = read(&file, false);
    assert!(r.frames.is_empty());
    let e = r.err.expect("error").to_string();
    assert!(
        e.contains("offset 0 of the log container at file offset 144") && e.contains("0xFFF"),
        "{e}"
    );
    let r = read(&file, true);
    assert_eq!((r.frames.len(), r.skipped), (1, 1));
}

#[test]
fn damaged_zlib_data_skips_that_container_in_lenient_mode() {
    let one = |id| obj(CAN_MESSAGE, 1, 2, 1, &can_msg(1, 0, 0, id, [0; 8]));
    let mut c1 = container(ZLIB_DEFLATE, &one(1));
    c1[34] = 0x07; // the first deflate block: type 3, which does not exist
    let mut file = file_header(T0);
    file.extend(c1);
    file.extend(container(ZLIB_DEFLATE, &one(2)));
    let e = read(&file, false).err.expect("error").to_string();
    assert!(e.contains("damaged BLF log container at offset 144"), "{e}");
    let r = read(&file, true);
    assert_eq!(r.frames.iter().map(|f| f.frame.id).collect::<Vec<_>>(), vec![2]);
    assert_eq!(r.skipped, 1);
}

#[test]
fn a_torn_file_gives_every_object_before_the_tear() {
    let mut w = BlfWriter::new(Cursor::new(Vec::new())).unwrap();
    let n = CONTAINER_LEN / 48 + 100;
    for i in 0..n {
        w.write(
            Timestamp(T0_NS + i as u64),
            "can0",
            &Frame::new(1, &[i as u8]).unwrap(),
            None,
        )
        .unwrap();
    }
    let file = w.finish().unwrap().0.into_inner();
    let cut = &file[..file.len() - 10];
    // Strict: the frames of the first container and what the torn
    // second one gives, then the error.
    let r = read(cut, false);
    assert!(
        r.frames.len() > CONTAINER_LEN / 48 && r.frames.len() < n,
        "{}",
        r.frames.len()
    );
    for (i, f) in r.frames.iter().enumerate() {
        assert_eq!(f.frame.data(), [i as u8]);
    }
    let second = 144 + u64::from(u32_at(&file, 144 + 8).expect("the first container's size"));
    let second = second + second % 4;
    match r.err {
        Some(BlfError::Truncated { offset, file_len }) => {
            assert_eq!((offset, file_len), (second, cut.len() as u64));
        }
        e => panic!("{e:?}"),
    }
    // Lenient: the same frames, no error, and the end says where.
    let strict = r.frames.len();
    let r = read(cut, true);
    assert!(r.err.is_none());
    assert_eq!(r.frames.len(), strict);
    assert!(matches!(r.end, Some(ReadEnd::Truncated { offset, .. }) if offset == second));
}

#[test]
fn a_file_that_is_not_blf_is_refused_at_the_header() {
    for bad in [&b"LOGG"[..], b"LOGG\xff\xff\xff\xff", b"XXXX"] {
        let mut f = bad.to_vec();
        f.resize(200, 0);
        let e = read(if bad.len() == 4 && bad == b"LOGG" { &f[..20] } else { &f }, false);
        assert!(matches!(e.err, Some(BlfError::BadHeader { .. })), "{:?}", e.err);
    }
}

#[test]
fn interface_names_and_channels_map_both_ways() {
    assert_eq!(iface_channel("can0"), Some(1));
    assert_eq!(iface_channel("vcan12"), Some(13));
    assert_eq!(iface_channel("mcap"), None);
    assert_eq!(iface_channel("can99999"), None);
    assert_eq!(channel_iface(1), "can0");
    assert_eq!(channel_iface(0), "can");
}
