//! MCAP recordings read back: what the writer wrote is what the readers yield,
//! also from a file cut short by a crash.

use std::io::Cursor;
use std::path::PathBuf;

use proptest::prelude::*;
use srx_log::mcap::{
    CAN_FRAME_SCHEMA_NAME, CAN_RAW_TOPIC, FrameDir, McapError, McapFrameReader, McapReader, McapWriter,
    McapWriterOptions, ReadEnd, parse_frame_json,
};
use srx_protocol::frame::{Frame, Timestamp};

fn tmp(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name)
}

fn sample_frames(n: usize) -> Vec<(Timestamp, Frame)> {
    (0..n)
        .map(|i| {
            let t = Timestamp(1_700_000_000_000_000_000 + i as u64 * 1_000_000);
            let b = (i % 256) as u8;
            let f = match i % 5 {
                0 => Frame::new(0x100 + (i as u32 % 0x600), &[b, b ^ 0xFF, 3, 4, 5, 6, 7, 8]),
                1 => Frame::new_extended(0x1ABC_0000 + i as u32, &[b]),
                2 => Frame::new_remote(0x7FF, false, 4),
                3 => Frame::new_fd(0x123, true, 1, &[b; 12]),
                _ => Frame::new(0x080, &[]),
            };
            (t, f.expect("valid sample frame"))
        })
        .collect()
}

/// Writes `frames` to a memory MCAP, closing a chunk every `per_chunk`
/// frames; returns the bytes and, after each flush, (file length, frames so far).
fn write_chunked(frames: &[(Timestamp, Frame)], per_chunk: usize) -> (Vec<u8>, Vec<(u64, usize)>) {
    let path = tmp(&format!("chunked-{}-{per_chunk}.mcap", frames.len()));
    let mut w = McapWriter::create(&path, McapWriterOptions::default()).expect("create");
    let mut bounds = Vec::new();
    for (i, (t, f)) in frames.iter().enumerate() {
        w.write_frame(*t, f, Some(FrameDir::Rx)).expect("write");
        if (i + 1) % per_chunk == 0 {
            w.flush().expect("flush");
            let len = std::fs::metadata(&path).expect("metadata").len();
            bounds.push((len, i + 1));
        }
    }
    let stats = w.finish().expect("finish");
    assert_eq!(stats.frames, frames.len() as u64);
    assert_eq!(stats.messages, frames.len() as u64);
    (std::fs::read(&path).expect("read back"), bounds)
}

#[test]
fn frames_round_trip_through_a_file() {
    let frames = sample_frames(2000);
    let (bytes, bounds) = write_chunked(&frames, 300);
    assert!(bounds.len() >= 6, "several chunks were written");
    let mut r = McapFrameReader::new(Cursor::new(&bytes));
    let back: Vec<_> = r.by_ref().collect::<Result<_, _>>().expect("read");
    assert_eq!(back, frames);
    assert_eq!(r.end(), Some(ReadEnd::Complete));
}

#[test]
fn channels_and_schemas_are_json_for_foxglove() {
    let path = tmp("channels.mcap");
    let mut w = McapWriter::create(&path, McapWriterOptions::default()).expect("create");
    let state = w
        .add_json_channel(
            "/controller/state",
            "srx.State",
            r#"{"type":"object","properties":{"v":{"type":"number"}}}"#,
        )
        .expect("channel");
    w.write_json_checked(state, Timestamp(5), br#"{"v":1.5}"#)
        .expect("json");
    assert!(matches!(
        w.write_json_checked(state, Timestamp(6), b"{not json"),
        Err(McapError::NotJson { .. })
    ));
    w.write_frame(
        Timestamp(7),
        &Frame::new(0x10, &[1, 2]).expect("frame"),
        Some(FrameDir::Tx),
    )
    .expect("frame");
    w.finish().expect("finish");

    let msgs: Vec<_> = McapReader::open(&path)
        .expect("open")
        .collect::<Result<_, _>>()
        .expect("read");
    assert_eq!(msgs.len(), 2);
    assert_eq!(msgs[0].channel.topic, "/controller/state");
    assert_eq!(msgs[0].data, br#"{"v":1.5}"#);
    assert_eq!(msgs[0].log_time, Timestamp(5));
    let can = &msgs[1].channel;
    assert_eq!(can.topic, CAN_RAW_TOPIC);
    assert_eq!(can.message_encoding, "json");
    let schema = can.schema.as_ref().expect("schema");
    assert_eq!(schema.name, CAN_FRAME_SCHEMA_NAME);
    assert_eq!(schema.encoding, "jsonschema");
    let _: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema is JSON");
    let v: serde_json::Value = serde_json::from_slice(&msgs[1].data).expect("frame is JSON");
    assert_eq!(v["id"], 16);
    assert_eq!(v["dir"], "tx");
    assert_eq!(v["hex"], "0102");
    assert_eq!(v["data"], serde_json::json!([1, 2]));
    assert_eq!(v["t"], 7e-9);
}

#[test]
fn a_truncated_file_yields_every_complete_chunk_and_says_where_it_stopped() {
    let frames = sample_frames(1000);
    let (bytes, bounds) = write_chunked(&frames, 100);
    let mut cuts: Vec<u64> = vec![0, 4, 8, 20, bounds[0].0 - 1];
    for &(len, _) in &bounds {
        cuts.extend([len, len + 1, len + 30]);
    }
    for w in bounds.windows(2) {
        cuts.push((w[0].0 + w[1].0) / 2);
    }
    let total = bytes.len() as u64;
    cuts.extend([total - 1, total - 8, total - 40]);
    let counts: Vec<usize> = std::iter::once(0).chain(bounds.iter().map(|b| b.1)).collect();

    for cut in cuts {
        let cut_bytes = &bytes[..cut as usize];
        let mut r = McapFrameReader::new(Cursor::new(cut_bytes));
        let got: Vec<_> = r.by_ref().collect::<Result<_, _>>().expect("a cut file is no error");
        // Everything flushed before the cut is there, in order, in whole chunks.
        let flushed = bounds.iter().filter(|b| b.0 <= cut).map(|b| b.1).max().unwrap_or(0);
        assert!(
            got.len() >= flushed,
            "cut {cut}: {} frames, {flushed} were flushed",
            got.len()
        );
        assert!(
            counts.contains(&got.len()) || got.len() == frames.len(),
            "cut {cut}: {} is not a chunk boundary",
            got.len()
        );
        assert_eq!(got[..], frames[..got.len()], "cut {cut}");
        match r.end() {
            Some(ReadEnd::Truncated { offset, file_len, .. }) => {
                assert!(offset <= cut, "cut {cut}: stopped at {offset}");
                assert_eq!(file_len, cut);
            }
            other => panic!("cut {cut}: expected Truncated, got {other:?}"),
        }
    }
}

#[test]
fn a_file_cut_in_the_summary_still_has_all_messages() {
    let frames = sample_frames(50);
    let (bytes, _) = write_chunked(&frames, 1000);
    let cut = &bytes[..bytes.len() - 30];
    let mut r = McapFrameReader::new(Cursor::new(cut));
    assert_eq!(r.by_ref().count(), 50);
    assert!(matches!(
        r.end(),
        Some(ReadEnd::Truncated {
            data_end_seen: true,
            ..
        })
    ));
}

#[test]
fn errors_name_the_offset() {
    let not_mcap = b"this is not an mcap file at all";
    let err = McapReader::new(Cursor::new(&not_mcap[..]))
        .next()
        .expect("an item")
        .expect_err("bad magic");
    assert!(matches!(err, McapError::Malformed { offset: 0, .. }), "{err}");
    assert!(err.to_string().contains("offset 0"));

    // Flip a byte inside the compressed data of the first chunk.
    let frames = sample_frames(200);
    let (mut bytes, bounds) = write_chunked(&frames, 100);
    let mid = (bounds[0].0 / 2) as usize;
    bytes[mid] ^= 0x55;
    let errs: Vec<_> = McapFrameReader::new(Cursor::new(&bytes))
        .filter_map(Result::err)
        .collect();
    assert_eq!(errs.len(), 1, "reading stops at the first error");
    let msg = errs[0].to_string();
    assert!(msg.contains("offset "), "{msg}");
}

#[test]
fn a_corrupt_frame_message_is_reported_with_its_offset() {
    let path = tmp("badframe.mcap");
    let mut w = McapWriter::create(&path, McapWriterOptions::default()).expect("create");
    let can = w.can_channel().expect("channel");
    w.write_json(
        can,
        Timestamp(1),
        br#"{"id":4096,"extended":false,"kind":"data","dlc":0,"data":[],"hex":""}"#,
    )
    .expect("write");
    w.finish().expect("finish");
    let err = McapFrameReader::open(&path)
        .expect("open")
        .next()
        .expect("item")
        .expect_err("id too large for 11 bits");
    assert!(matches!(err, McapError::BadFrame { .. }), "{err}");
    assert!(err.to_string().contains("offset"), "{err}");
}

#[test]
fn chunks_close_after_a_second_of_recording_time() {
    let path = tmp("span.mcap");
    let mut w = McapWriter::create(&path, McapWriterOptions::default()).expect("create");
    let f = Frame::new(0x1, &[1]).expect("frame");
    // 10 s of frames at 100 Hz: at least 10 chunks without any explicit flush.
    for i in 0..1000u64 {
        w.write_frame(Timestamp(i * 10_000_000), &f, None).expect("write");
    }
    let stats = w.finish().expect("finish");
    assert!(stats.chunks >= 10, "{} chunks", stats.chunks);
}

#[test]
fn open_names_the_missing_file() {
    let err = McapReader::open("/nonexistent/dir/run.mcap").err().expect("error");
    assert!(err.to_string().contains("/nonexistent/dir/run.mcap"), "{err}");
}

fn any_frame() -> impl Strategy<Value = Frame> {
    prop_oneof![
        (0u32..=0x7FF, proptest::collection::vec(any::<u8>(), 0..=8))
            .prop_map(|(id, d)| Frame::new(id, &d).expect("valid")),
        (0u32..=0x1FFF_FFFF, proptest::collection::vec(any::<u8>(), 0..=8))
            .prop_map(|(id, d)| Frame::new_extended(id, &d).expect("valid")),
        (0u32..=0x7FF, any::<bool>(), 0usize..=8).prop_map(|(id, e, n)| Frame::new_remote(id, e, n).expect("valid")),
        (
            0u32..=0x7FF,
            0u8..4,
            prop_oneof![Just(0usize), Just(8), Just(12), Just(64)],
            any::<u8>()
        )
            .prop_map(|(id, fl, n, b)| Frame::new_fd(id, false, fl, &vec![b; n]).expect("valid")),
        (0u32..=0x1FFF_FFFF, proptest::collection::vec(any::<u8>(), 0..=8))
            .prop_map(|(c, d)| Frame::new_error(c, &d).expect("valid")),
    ]
}

proptest! {
    #[test]
    fn any_frame_survives_its_json(f in any_frame(), t in any::<u64>()) {
        let mut buf = Vec::new();
        srx_log::mcap::frame_json(&mut buf, Timestamp(t), &f, None);
        let v: serde_json::Value = serde_json::from_slice(&buf).expect("valid JSON");
        prop_assert!(v.is_object());
        prop_assert_eq!(parse_frame_json(&buf), Ok(f));
    }
}

#[test]
fn the_direction_survives_its_json_and_only_rx_or_tx_is_one() {
    use srx_log::mcap::parse_can_frame_json;
    let f = Frame::new(0x20, &[1, 2]).expect("valid");
    for dir in [None, Some(FrameDir::Rx), Some(FrameDir::Tx)] {
        let mut buf = Vec::new();
        srx_log::mcap::frame_json(&mut buf, Timestamp(5), &f, dir);
        assert_eq!(parse_can_frame_json(&buf), Ok((f, dir)));
    }
    let e = parse_can_frame_json(br#"{"id":32,"dir":"sideways","data":[1,2]}"#).unwrap_err();
    assert!(e.to_string().contains("sideways"), "{e}");
}

/// The `/can/raw` JSON as `frame_json` wrote it with `write!` before it
/// took its numbers from the digit tables: the reference its output must
/// equal byte for byte.
fn frame_json_by_format(t: Timestamp, frame: &Frame, dir: Option<FrameDir>) -> String {
    use srx_protocol::frame::FrameKind;
    let kind = match frame.kind {
        FrameKind::Data => "data",
        FrameKind::Remote => "remote",
        FrameKind::Error => "error",
        FrameKind::Fd => "fd",
    };
    let (secs, nanos) = (t.as_nanos() / 1_000_000_000, t.as_nanos() % 1_000_000_000);
    let mut s = format!(
        "{{\"t\":{secs}.{nanos:09},\"id\":{},\"extended\":{},\"kind\":\"{kind}\",\"dlc\":{},\"fd_flags\":{}",
        frame.id,
        frame.extended,
        frame.len(),
        frame.fd_flags
    );
    if let Some(d) = dir {
        s += &format!(",\"dir\":\"{}\"", d.as_str());
    }
    let data: Vec<String> = frame.data().iter().map(|b| b.to_string()).collect();
    let hex: String = frame.data().iter().map(|b| format!("{b:02x}")).collect();
    s + &format!(",\"data\":[{}],\"hex\":\"{hex}\"}}", data.join(","))
}

proptest! {
    /// Every frame kind, id, payload, time and direction gives the JSON the
    /// formatter-based writer gave.
    #[test]
    fn frame_json_is_what_the_formatter_wrote(
        nanos in any::<u64>(),
        id in 0u32..0x800,
        ext_id in 0u32..0x2000_0000,
        extended in any::<bool>(),
        data in prop::collection::vec(any::<u8>(), 0..=8),
        fd_data in prop::collection::vec(any::<u8>(), 0..=64),
        kind in 0u8..4,
        fd_flags in 0u8..4,
        dir in prop::option::of(prop::sample::select(vec![FrameDir::Rx, FrameDir::Tx])),
    ) {
        let frame = match kind {
            0 if extended => Frame::new_extended(ext_id, &data),
            0 => Frame::new(id, &data),
            1 => Frame::new_remote(id, false, data.len()),
            2 => Frame::new_error(ext_id, &data),
            _ => {
                let n = [0, 1, 8, 12, 16, 20, 24, 32, 48, 64].into_iter().filter(|&n| n <= fd_data.len()).max().unwrap_or(0);
                Frame::new_fd(id, false, fd_flags, &fd_data[..n])
            }
        };
        let Ok(frame) = frame else { return Ok(()) };
        let t = Timestamp(nanos);
        let mut out = Vec::new();
        srx_log::mcap::frame_json(&mut out, t, &frame, dir);
        prop_assert_eq!(String::from_utf8(out).unwrap(), frame_json_by_format(t, &frame, dir));
    }
}
