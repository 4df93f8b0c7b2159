//! Reading logs of either format, bad input, `stats` and `convert`, on logs
//! written by our own writers.

use srx_dbc::Database;
use srx_dbc::busload::{Stuffing, frame_bits};
use srx_log::candump::CandumpWriter;
use srx_log::convert::Converter;
use srx_log::mcap::{McapReader, McapWriter, McapWriterOptions};
use srx_log::read::{FrameDir, LogError, LogFormat, LogReader, MCAP_IFACE, Place};
use srx_log::stats::LogStats;
use srx_protocol::frame::{Frame, Timestamp};
use srx_protocol::messages::{JointState, Sync};
use std::io::Cursor;

const T0: u64 = 1_700_000_000_000_000_000;

fn reader(bytes: Vec<u8>, lenient: bool) -> LogReader {
    LogReader::from_reader("t", Box::new(Cursor::new(bytes)), lenient, None).unwrap()
}

/// All records, or the error that stopped the read.
fn read_all(r: &mut LogReader) -> (Vec<(u64, String, Frame)>, Option<LogError>) {
    let mut v = Vec::new();
    while let Some(rec) = r.next_record() {
        match rec {
            Ok(rec) => v.push((rec.t.as_nanos(), rec.iface.to_owned(), rec.frame)),
            Err(e) => return (v, Some(e)),
        }
    }
    (v, None)
}

fn sample_frames(n: u64) -> Vec<(u64, Frame)> {
    (0..n)
        .map(|k| {
            let f = if k % 2 == 0 {
                Sync::new((k / 2) as f64).unwrap().to_frame()
            } else {
                JointState::new(0.001 * (k % 1000) as f64, -0.5, 0.0)
                    .unwrap()
                    .sealed(k / 2)
                    .to_frame()
            };
            (T0 + k * 500_000, f)
        })
        .collect()
}

fn candump(frames: &[(u64, Frame)]) -> Vec<u8> {
    let mut w = CandumpWriter::new(Vec::new());
    for (t, f) in frames {
        w.write(Timestamp(*t), "vcan0", f).unwrap();
    }
    w.into_inner().unwrap()
}

#[test]
fn both_formats_give_the_same_frames() {
    let frames = sample_frames(1000);
    let mut c = reader(candump(&frames), false);
    assert_eq!(c.format(), LogFormat::Candump);
    let (a, e) = read_all(&mut c);
    assert!(e.is_none());
    let dir = tempdir();
    let path = dir.join("x.mcap");
    write_mcap_file(&path, &frames, 100);
    let mut m = LogReader::open(path.to_str().unwrap(), false).unwrap();
    assert_eq!(m.format(), LogFormat::Mcap);
    let (b, e) = read_all(&mut m);
    assert!(e.is_none(), "{e:?}");
    assert_eq!(a.len(), 1000);
    assert_eq!(b.len(), 1000);
    for ((ta, ia, fa), (tb, ib, fb)) in a.iter().zip(&b) {
        assert_eq!((ta, fa), (tb, fb));
        assert_eq!(ia, "vcan0");
        assert_eq!(ib, MCAP_IFACE);
    }
}

#[test]
fn records_carry_the_recorded_direction_and_their_place() {
    // candump: no direction; the place is the line, blank and comment lines counted.
    let text = "(1.000000) vcan0 020#01000000\n\n(1.001000) vcan0 020#02000000\n";
    let mut c = reader(text.as_bytes().to_vec(), false);
    let mut got = Vec::new();
    while let Some(rec) = c.next_record() {
        let rec = rec.unwrap();
        got.push((rec.dir, rec.place));
    }
    assert_eq!(got, vec![(None, Place::Line(1)), (None, Place::Line(3))]);
    assert_eq!(Place::Line(3).to_string(), "line 3");

    // MCAP: the `dir` of each /can/raw message, and its record and sequence number.
    let frames = sample_frames(6);
    let path = tempdir().join("dir.mcap");
    let mut w = McapWriter::create(&path, McapWriterOptions::default()).unwrap();
    for (i, (t, f)) in frames.iter().enumerate() {
        let dir = [Some(FrameDir::Tx), Some(FrameDir::Rx), None][i % 3];
        w.write_frame(Timestamp(*t), f, dir).unwrap();
    }
    w.finish().unwrap();
    let mut m = LogReader::open_file(&path, false).unwrap();
    let mut n = 0;
    let mut offsets = Vec::new();
    while let Some(rec) = m.next_record() {
        let rec = rec.unwrap();
        assert_eq!(rec.dir, [Some(FrameDir::Tx), Some(FrameDir::Rx), None][n % 3]);
        assert_eq!(rec.frame, frames[n].1);
        let Place::Mcap { offset, sequence } = rec.place else {
            panic!("{:?}", rec.place)
        };
        assert_eq!(sequence as usize, n);
        offsets.push(offset);
        n += 1;
    }
    assert_eq!(n, 6);
    // One chunk, past the magic and the header.
    assert!(offsets.iter().all(|&o| o == offsets[0] && o > 8), "{offsets:?}");
    let p = Place::Mcap {
        offset: 17,
        sequence: 4,
    };
    assert_eq!(p.to_string(), "/can/raw message 4 in the MCAP record at offset 17");
}

fn tempdir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!(
        "srx-replay-logs-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_mcap_file(path: &std::path::Path, frames: &[(u64, Frame)], chunk_span_ms: u64) {
    let opts = McapWriterOptions {
        max_chunk_span: Some(chunk_span_ms * 1_000_000),
        ..McapWriterOptions::default()
    };
    let mut w = McapWriter::create(path, opts).unwrap();
    for (t, f) in frames {
        w.write_frame(Timestamp(*t), f, None).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn a_truncated_mcap_yields_every_complete_chunk() {
    // 1000 frames at 0.5 ms: 500 ms of log in 100 ms chunks = 5 chunks of 200 frames.
    let frames = sample_frames(1000);
    let dir = tempdir();
    let path = dir.join("full.mcap");
    write_mcap_file(&path, &frames, 100);
    let bytes = std::fs::read(&path).unwrap();
    // Cut in the middle of the file: some chunks complete, one torn.
    let cut = bytes[..bytes.len() / 2].to_vec();
    let mut strict = reader(cut.clone(), false);
    let (got, err) = read_all(&mut strict);
    assert!(!got.is_empty() && got.len() < 1000);
    assert_eq!(got.len() % 200, 0, "whole chunks only");
    for (i, (t, _, f)) in got.iter().enumerate() {
        assert_eq!((*t, *f), frames[i]);
    }
    let err = err.expect("strict mode reports the truncation");
    assert!(err.is_truncation());
    assert!(err.to_string().contains("offset"), "{err}");
    let mut lenient = reader(cut, true);
    let (got2, err2) = read_all(&mut lenient);
    assert!(err2.is_none());
    assert_eq!(got2.len(), got.len());
    assert!(lenient.truncation().is_some());
}

#[test]
fn garbled_candump_lines_name_the_line_and_lenient_mode_counts_them() {
    let frames = sample_frames(10);
    let mut bytes = candump(&frames[..4]);
    bytes.extend_from_slice(b"this is not a candump line\n");
    bytes.extend_from_slice(&candump(&frames[4..8]));
    bytes.extend_from_slice(b"(1700000000.100000) vcan0 080#01020\n");
    bytes.extend_from_slice(&candump(&frames[8..]));
    bytes.extend_from_slice(b"(1700000000.200000) vcan0 08"); // truncated last line
    let (got, err) = read_all(&mut reader(bytes.clone(), false));
    assert_eq!(got.len(), 4);
    let e = err.unwrap().to_string();
    assert!(e.contains("line 5"), "{e}");
    let mut r = reader(bytes, true);
    let (got, err) = read_all(&mut r);
    assert!(err.is_none());
    assert_eq!(got.len(), 10);
    assert_eq!(r.skipped(), 3);
    assert!(r.last_skipped().unwrap().contains("line 13"), "{:?}", r.last_skipped());
}

#[test]
fn an_mcap_name_without_the_magic_is_refused_and_mcap_on_stdin_style_input_is_detected() {
    let dir = tempdir();
    let p = dir.join("fake.mcap");
    std::fs::write(&p, candump(&sample_frames(3))).unwrap();
    let e = LogReader::open(p.to_str().unwrap(), false).err().unwrap();
    assert!(matches!(e, LogError::NotMcap { .. }), "{e}");
    // The magic decides, whatever the name.
    let real = dir.join("real.mcap");
    write_mcap_file(&real, &sample_frames(3), 100);
    let r = reader(std::fs::read(&real).unwrap(), false);
    assert_eq!(r.format(), LogFormat::Mcap);
    // A missing file names itself.
    let e = LogReader::open("/nonexistent/x.log", false).err().unwrap();
    assert!(e.to_string().contains("/nonexistent/x.log"));
}

#[test]
fn garbage_after_the_mcap_magic_names_an_offset() {
    let mut bytes = b"\x89MCAP0\r\n".to_vec();
    bytes.extend_from_slice(&[0xFFu8; 64]);
    let (got, err) = read_all(&mut reader(bytes, false));
    assert!(got.is_empty());
    let e = err.unwrap().to_string();
    assert!(e.contains("offset"), "{e}");
}

#[test]
fn stats_find_the_period_jitter_gaps_e2e_errors_and_the_load() {
    let mut st = LogStats::new(500_000, Stuffing::WorstCase);
    st.set_e2e(JointState::ID);
    let mut bits = 0u64;
    let mut t = T0;
    let mut n = 0;
    for k in 0..10_000u64 {
        // 1 ms period, every fifth frame 30 us late, one 5 ms hole at k = 5000.
        t = T0 + k * 1_000_000 + if k % 5 == 0 { 30_000 } else { 0 } + if k >= 5000 { 4_000_000 } else { 0 };
        let mut f = JointState::new(0.1, 0.2, 0.0).unwrap().sealed(k).to_frame();
        if k == 100 {
            f.data_mut()[3] ^= 1; // CRC error
        }
        if k == 200 {
            continue; // a lost frame: one counter jump, 1 lost
        }
        bits += frame_bits(f.len(), false, Stuffing::WorstCase) as u64;
        st.add(Timestamp(t), &f);
        n += 1;
    }
    let rep = st.finish(|id, _| (id == JointState::ID).then(|| "JointState".to_string()));
    assert_eq!(rep.frames, n);
    assert_eq!(rep.bits, bits);
    let s = &rep.ids[0];
    assert_eq!(s.name.as_deref(), Some("JointState"));
    assert_eq!(s.count, n);
    assert_eq!(s.period_ms, Some(1.0));
    // Inter-arrivals are 1000 us (3 in 5), 1030 and 970 us (+ the hole and the lost frame).
    assert_eq!(s.jitter_p50_us, Some(0.0));
    assert_eq!(s.jitter_p99_us, Some(30.0));
    assert!(s.jitter_max_us.unwrap() >= 3970.0, "{:?}", s.jitter_max_us);
    assert_eq!(s.gaps, 2, "the lost frame (2 ms) and the hole (5 ms)");
    assert!((s.max_gap_ms.unwrap() - 5.0).abs() < 0.05);
    assert_eq!(s.crc_errors, 1);
    // The frame after the CRC error jumps 2 (its predecessor was not accepted), the lost one 2.
    assert_eq!(s.counter_jumps, 2);
    let dur = (t - (T0 + 30_000)) as f64 * 1e-9; // the first frame (k = 0) is 30 us late
    assert!((rep.load_percent - bits as f64 / dur / 500_000.0 * 100.0).abs() < 1e-9);
}

#[test]
fn stats_memory_does_not_grow_with_the_log() {
    // Same ids, 10x the frames: the same accumulators (checked by the report shape).
    let mut st = LogStats::new(1_000_000, Stuffing::WorstCase);
    for k in 0..200_000u64 {
        st.add(
            Timestamp(T0 + k * 100_000),
            &Frame::new((k % 3) as u32, &[0; 8]).unwrap(),
        );
    }
    let rep = st.finish(|_, _| None);
    assert_eq!(rep.ids.len(), 3);
    for s in &rep.ids {
        assert!((s.period_ms.unwrap() - 0.3).abs() < 0.001);
        assert_eq!(s.jitter_max_us.unwrap(), 0.0);
        assert_eq!(s.gaps, 0);
    }
}

#[test]
fn stats_of_frames_at_the_end_of_u64_nanoseconds_do_not_overflow() {
    // Found by feeding the blf fuzz corpus to `srxcan stats`: a BLF start
    // date near 2554 puts frames within a second of u64::MAX ns, where the
    // load window's end overflowed (a panic in a debug build, a wrapped
    // window in release).
    let mut st = LogStats::new(500_000, Stuffing::WorstCase);
    let t0 = u64::MAX - 1_500_000_000;
    for k in 0..4u64 {
        st.add(Timestamp(t0 + k * 500_000_000), &Frame::new(0x10, &[0; 8]).unwrap());
    }
    // The last at u64::MAX itself. The last complete window (t0 to
    // t0 + 1 s) held two frames; the one from t0 + 1 s would end past
    // u64::MAX, so it never ends and holds the other two.
    let now = Timestamp(u64::MAX);
    let bits = frame_bits(8, false, Stuffing::WorstCase) as f64;
    let recent = st.recent_load_percent(now).unwrap();
    assert!((recent - 2.0 * bits / 500_000.0 * 100.0).abs() < 1e-9, "{recent}");
    let rep = st.finish(|_, _| None);
    assert_eq!(rep.frames, 4);
    assert_eq!(rep.ids[0].count, 4);
    assert!((rep.duration_s - 1.5).abs() < 1e-6, "{}", rep.duration_s);
    assert!(rep.load_percent.is_finite() && rep.peak_load_percent.is_finite());
}

#[test]
fn convert_writes_raw_and_decoded_channels_with_schemas() {
    let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
    let dir = tempdir();
    let out = dir.join("conv.mcap");
    let w = McapWriter::create(&out, McapWriterOptions::default()).unwrap();
    let mut c = Converter::new(&db, w);
    let frames = sample_frames(20);
    for (t, f) in &frames {
        c.add(Timestamp(*t), "vcan0", f).unwrap();
    }
    c.add(Timestamp(T0 + 99), "vcan0", &Frame::new(0x7FF, &[1]).unwrap())
        .unwrap();
    c.add(Timestamp(T0 + 100), "vcan0", &Frame::new(0x80, &[1]).unwrap())
        .unwrap();
    let (m, s) = c.finish().unwrap();
    assert_eq!((s.frames, s.decoded, s.unknown, s.wrong_length), (22, 20, 1, 1));
    assert_eq!(m.messages, 42);
    let mut raw = 0;
    let mut js = Vec::new();
    let mut r = McapReader::open(&out).unwrap();
    for msg in &mut r {
        let msg = msg.unwrap();
        match msg.channel.topic.as_str() {
            "/can/raw" => raw += 1,
            "/can/decoded/JointState" => {
                let schema = msg.channel.schema.as_ref().unwrap();
                let sch: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
                assert_eq!(sch["properties"]["Q1"]["unit"], "rad");
                js.push(serde_json::from_slice::<serde_json::Value>(&msg.data).unwrap());
            }
            "/can/decoded/Sync" => {}
            other => panic!("unexpected topic {other}"),
        }
    }
    assert_eq!(raw, 22);
    assert_eq!(js.len(), 10);
    assert_eq!(js[0]["Q1"], 0.001);
    assert_eq!(js[0]["Q2"], -0.5);
    assert_eq!(js[0]["iface"], "vcan0");
}

#[test]
fn threaded_reading_gives_the_same_frames_errors_and_early_stops() {
    use srx_log::read::Stop;
    let frames = sample_frames(10_000);
    let mut bytes = candump(&frames);
    bytes.extend_from_slice(b"garbage\n");
    bytes.extend_from_slice(&candump(&frames[..5]));
    let mut got = Vec::new();
    let (_, res) = reader(bytes.clone(), false).for_each_threaded(|t, i, f| {
        got.push((t.as_nanos(), i.to_owned(), *f));
        Ok::<(), ()>(())
    });
    assert_eq!(got.len(), 10_000);
    for (g, (t, f)) in got.iter().zip(&frames) {
        assert_eq!((g.0, &g.1[..], g.2), (*t, "vcan0", *f));
    }
    match res {
        Err(Stop::Log(e)) => assert!(e.to_string().contains("line 10001"), "{e}"),
        other => panic!("{other:?}"),
    }
    let mut n = 0;
    let (r, res) = reader(bytes.clone(), true).for_each_threaded(|_, _, _| {
        n += 1;
        Ok::<(), ()>(())
    });
    assert!(res.is_ok());
    assert_eq!((n, r.skipped()), (10_005, 1));
    // A consumer that stops early does not hang the parsing thread.
    let mut n = 0;
    let (_, res) = reader(bytes, false).for_each_threaded(|_, _, _| {
        n += 1;
        if n == 5000 { Err("enough") } else { Ok(()) }
    });
    assert!(matches!(res, Err(Stop::Callback("enough"))));
}

/// Regression: an MF4 log failed with "candump log line 1: expected '('",
/// with no hint of what the file really is. MF4 is now read (src/log/mf4.rs,
/// tests/mf4_logs.rs), so a head too short to be a whole MDF file is refused
/// by the MDF reader, saying what it lacks. (ASC, TRC and python-can CSV
/// are read: tests/text_logs.rs; BLF: src/log/blf.rs and tests/blf_damage.rs.)
#[test]
fn binary_logs_of_other_tools_are_read_by_their_own_reader_not_as_candump() {
    let mdf = b"MDF     4.10    amdf".to_vec();
    for lenient in [false, true] {
        let e = LogReader::from_reader("capture", Box::new(Cursor::new(mdf.clone())), lenient, None)
            .err()
            .expect("a 20-byte MDF file is refused");
        assert!(
            matches!(e, LogError::Mdf { .. }) && e.to_string().contains("64-byte identification block"),
            "{e}"
        );
    }
    // A BLF file is read as BLF: this 12-byte head is too short for its header.
    let blf = b"LOGG\x90\x00\x00\x00\x01\x01\x00\x00".to_vec();
    let e = LogReader::from_reader("capture", Box::new(Cursor::new(blf)), false, None)
        .err()
        .expect("a 12-byte BLF is refused");
    assert!(
        matches!(e, LogError::Blf { .. }) && e.to_string().contains("shorter than a BLF file header"),
        "{e}"
    );
    // A candump log and an MCAP file are still what they are.
    let frames = sample_frames(3);
    let mut r = reader(candump(&frames), false);
    assert_eq!(r.format(), LogFormat::Candump);
    assert_eq!(read_all(&mut r).0.len(), 3);
}
