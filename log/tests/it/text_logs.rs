//! Vector ASC, PEAK TRC and python-can CSV through the one log reader:
//! detection by the first line, errors that name the line, lenient skipping,
//! bounded memory on a huge line, and random damage that never panics.

use proptest::prelude::*;
use srx_log::asc::AscWriter;
use srx_log::read::{FrameDir, LogError, LogFormat, LogReader, Place};
use srx_protocol::frame::{Frame, Timestamp};
use std::io::{Cursor, Read};

fn reader(bytes: Vec<u8>, lenient: bool) -> Result<LogReader, LogError> {
    LogReader::from_reader("capture", Box::new(Cursor::new(bytes)), lenient, None)
}

const ASC: &str = "date Wed Dec 17 12:00:00.000 2025\nbase hex  timestamps absolute\ninternal events logged\n\
Begin Triggerblock Wed Dec 17 12:00:00.000 2025\n   0.000000 Start of measurement\n\
   0.001000 1  123             Rx   d 3 01 02 03\n\
   0.002000 2  1ABCDEFx        Tx   d 2 AA BB\n\
   0.003000 1  321             Rx   r 3\n\
   0.004000 CANFD   1 Rx      456                                   1 0 9 12 00 01 02 03 04 05 06 07 08 09 0A 0B        0    0     3000        0        0        0        0        0\n\
End TriggerBlock\n";

const TRC: &str = ";$FILEVERSION=2.1\r\n;$STARTTIME=46008.5\r\n;$COLUMNS=N,O,T,B,I,d,R,L,D\r\n;\r\n\
      1         1.234 DT  1     0123 Rx -  3    01 02 03\r\n\
      2         2.000 DT  2  1ABCDEF Tx -  2    AA BB\r\n\
      3         3.000 RR  1     0321 Rx -  3    \r\n\
      4         4.000 FB  1     0456 Rx -  9    00 01 02 03 04 05 06 07 08 09 0A 0B\r\n";

const CSV: &str = "timestamp,arbitration_id,extended,remote,error,dlc,data\n\
1765972800.001,0x123,0,0,0,3,AQID\n\
1765972800.002,0x1abcdef,1,0,0,2,qrs=\n\
1765972800.003,0x321,0,1,0,3,\n\
1765972800.004,0x456,0,0,0,12,AAECAwQFBgcICQoL\n";

/// A record as the tests compare it.
type Rec = (Timestamp, String, Frame, Option<FrameDir>, Place);

fn all(r: &mut LogReader) -> (Vec<Rec>, Option<LogError>) {
    let mut v = Vec::new();
    while let Some(rec) = r.next_record() {
        match rec {
            Ok(rec) => v.push((rec.t, rec.iface.to_owned(), rec.frame, rec.dir, rec.place)),
            Err(e) => return (v, Some(e)),
        }
    }
    (v, None)
}

#[test]
fn asc_trc_and_csv_are_detected_by_their_first_line_whatever_the_name() {
    let noon = 1_765_972_800_000_000_000u64;
    for (text, format) in [(ASC, LogFormat::Asc), (TRC, LogFormat::Trc), (CSV, LogFormat::Csv)] {
        let mut r = reader(text.as_bytes().to_vec(), false).expect("read");
        assert_eq!(r.format(), format);
        let (recs, err) = all(&mut r);
        assert!(err.is_none(), "{format:?}: {err:?}");
        assert_eq!(recs.len(), 4, "{format:?}");
        assert_eq!(recs[0].2, Frame::new(0x123, &[1, 2, 3]).unwrap(), "{format:?}");
        assert_eq!(
            recs[1].2,
            Frame::new_extended(0x1ABCDEF, &[0xAA, 0xBB]).unwrap(),
            "{format:?}"
        );
        assert_eq!(recs[2].2, Frame::new_remote(0x321, false, 3).unwrap(), "{format:?}");
        assert_eq!(recs[3].2.data(), &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11], "{format:?}");
        assert!(
            recs[0].0.as_nanos() >= noon && recs[0].0.as_nanos() < noon + 2_000_000,
            "{format:?}"
        );
        if format != LogFormat::Csv {
            assert_eq!(
                (recs[1].1.as_str(), recs[1].3),
                ("can1", Some(FrameDir::Tx)),
                "{format:?}"
            );
        }
    }
}

/// Regression guard: a file cut in the middle of a frame line is an error
/// naming the format and the line, not a frame with made-up bytes.
#[test]
fn a_cut_short_file_names_the_line_and_lenient_mode_skips_it() {
    for (text, format, line, at) in [
        (ASC, "Vector ASC", 9, " 0A"),
        (TRC, "PEAK PCAN TRC", 8, " 0A"),
        (CSV, "python-can CSV", 5, "QFBg"),
    ] {
        let cut = text.rfind(at).expect("the last line has the cut mark");
        let bytes = text.as_bytes()[..cut].to_vec();
        let mut r = reader(bytes.clone(), false).expect("open");
        let (recs, err) = all(&mut r);
        let err = err.unwrap_or_else(|| panic!("{format}: no error"));
        assert_eq!(recs.len(), 3, "{format}");
        let msg = err.to_string();
        assert!(msg.starts_with(&format!("capture: {format} line {line}: ")), "{msg}");
        let mut r = reader(bytes, true).expect("open");
        let (recs, err) = all(&mut r);
        assert!(err.is_none(), "{format}: {err:?}");
        assert_eq!((recs.len(), r.skipped()), (3, 1), "{format}");
        assert!(
            r.last_skipped()
                .unwrap_or_default()
                .starts_with(&format!("line {line}:")),
            "{format}"
        );
    }
}

/// A source that yields a header, one 100 MB line and a good line, without
/// ever holding the long line.
struct HugeLine {
    head: Vec<u8>,
    tail: Vec<u8>,
    pos: u64,
    long: u64,
}

impl Read for HugeLine {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let h = self.head.len() as u64;
        let mut n = 0;
        while n < buf.len() {
            let p = self.pos;
            let b = if p < h {
                self.head[p as usize]
            } else if p < h + self.long {
                b'7'
            } else if p < h + self.long + 1 {
                b'\n'
            } else if let Some(&b) = self.tail.get((p - h - self.long - 1) as usize) {
                b
            } else {
                break;
            };
            buf[n] = b;
            n += 1;
            self.pos += 1;
        }
        Ok(n)
    }
}

#[test]
fn a_100_mb_line_is_an_error_in_strict_mode_and_skipped_in_lenient_mode() {
    for lenient in [false, true] {
        let src = HugeLine {
            head: b"date Wed Dec 17 12:00:00.000 2025\n   0.001000 1  123  Rx   d 3 ".to_vec(),
            tail: b"   0.002000 1  124  Rx   d 1 05\n".to_vec(),
            pos: 0,
            long: 100_000_000,
        };
        let mut r = LogReader::from_reader("huge.asc", Box::new(src), lenient, None).expect("open");
        let (recs, err) = all(&mut r);
        if lenient {
            assert!(err.is_none());
            assert_eq!(recs.len(), 1);
            assert_eq!(recs[0].2.id, 0x124);
            assert_eq!(r.skipped(), 1);
        } else {
            let msg = err.expect("an error").to_string();
            assert!(msg.contains("Vector ASC line 2: line longer than 4096 bytes"), "{msg}");
        }
    }
}

#[test]
fn asc_written_by_us_is_read_back_with_times_ids_and_directions() {
    let t0 = 1_765_972_800_123_456_789u64;
    let mut w = AscWriter::new(Vec::new());
    let frames = [
        Frame::new(0x10, &[1]).unwrap(),
        Frame::new_fd(0x11, true, 1, &[2; 24]).unwrap(),
        Frame::new_remote(0x12, false, 2).unwrap(),
    ];
    for (i, f) in frames.iter().enumerate() {
        w.write(Timestamp(t0 + i as u64 * 1_500_000), "can3", f, Some(FrameDir::Tx))
            .unwrap();
    }
    let bytes = w.finish().unwrap();
    let mut r = reader(bytes, false).unwrap();
    let (recs, err) = all(&mut r);
    assert!(err.is_none(), "{err:?}");
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(recs[i].2, *f);
        assert_eq!(recs[i].1, "can3");
        assert_eq!(recs[i].3, Some(FrameDir::Tx));
        assert_eq!(recs[i].0.as_nanos(), (t0 + i as u64 * 1_500_000) / 1000 * 1000);
    }
}

#[derive(Clone, Debug)]
enum Damage {
    Flip(usize, u8),
    Delete(usize, usize),
    Insert(usize, Vec<u8>),
    Truncate(usize),
}

fn damage() -> impl Strategy<Value = Damage> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Damage::Flip(i, b)),
        (any::<usize>(), 1usize..20).prop_map(|(i, n)| Damage::Delete(i, n)),
        (any::<usize>(), proptest::collection::vec(any::<u8>(), 1..12)).prop_map(|(i, v)| Damage::Insert(i, v)),
        any::<usize>().prop_map(Damage::Truncate),
    ]
}

fn apply(mut v: Vec<u8>, ds: &[Damage]) -> Vec<u8> {
    for d in ds {
        if v.is_empty() {
            break;
        }
        match d {
            Damage::Flip(i, b) => {
                let i = i % v.len();
                v[i] = *b;
            }
            Damage::Delete(i, n) => {
                let i = i % v.len();
                let end = (i + n).min(v.len());
                v.drain(i..end);
            }
            Damage::Insert(i, bytes) => {
                let i = i % v.len();
                v.splice(i..i, bytes.iter().copied());
            }
            Damage::Truncate(i) => v.truncate(i % v.len()),
        }
    }
    v
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Randomly damaged ASC, TRC and CSV never panic; strict mode stops at an
    /// error that names a line of the file; lenient mode never errors and
    /// accounts for every line it did not take.
    #[test]
    fn damaged_text_logs_give_errors_with_their_line_or_lenient_skips(
        which in 0usize..3,
        ds in proptest::collection::vec(damage(), 1..6),
    ) {
        let text = [ASC, TRC, CSV][which];
        let bytes = apply(text.as_bytes().to_vec(), &ds);
        let lines = bytes.split(|&b| b == b'\n').count() as u64;
        if let Ok(mut r) = reader(bytes.clone(), false) {
            let (recs, err) = all(&mut r);
            for rec in &recs {
                let in_file = match rec.4 {
                    Place::Line(l) => l <= lines,
                    _ => true,
                };
                prop_assert!(in_file);
            }
            if let Some(LogError::Text { source, .. }) = &err {
                prop_assert!(source.line() >= 1 && source.line() <= lines);
            }
        }
        if let Ok(mut r) = reader(bytes, true) {
            let (recs, err) = all(&mut r);
            if r.format() != LogFormat::Mcap && r.format() != LogFormat::Candump {
                prop_assert!(err.is_none(), "{:?}", err);
                prop_assert!(recs.len() as u64 + r.skipped() <= lines);
            }
        }
    }
}
