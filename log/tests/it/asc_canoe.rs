//! Vector ASC in the forms CANoe writes: remote frames with and without a
//! DLC and with CANoe's `Length = ... BitCount = ...` fields, error frames
//! with their details, CAN FD data, remote and error lines, and every other
//! event line (chip status, statistics, transmit requests, system
//! variables, overload frames) skipped by kind and counted, never a stop.
//!
//! The fixture `canoe_events.asc` copies the lines of CANoe 9.0 logs (the
//! forms python-can 4.6's test logs hold); the expected frames are what
//! python-can 4.6.1's `ASCReader` reads from it, but for the `TxRq` line
//! (a transmit request, not a frame on the bus: python-can reads it as a
//! data frame) and the FD error frame (a classic error frame here: the
//! frame type has no FD error frames).

use srx_log::read::LogReader;
use srx_protocol::frame::FrameKind;
use std::io::Cursor;

/// (interface, id, extended, kind, DLC or length, data).
type Row<'a> = (&'a str, u32, bool, FrameKind, usize, Vec<u8>);

const CANOE: &[u8] = include_bytes!("canoe_events.asc");

#[test]
fn every_canoe_line_kind_is_read_or_counted_and_remote_frames_keep_their_dlc() {
    let mut r = LogReader::from_reader("canoe.asc", Box::new(Cursor::new(CANOE.to_vec())), false, None).unwrap();
    let mut got = Vec::new();
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap_or_else(|e| panic!("{e}"));
        let f = &rec.frame;
        got.push((
            rec.iface.to_owned(),
            f.id,
            f.extended,
            f.kind,
            f.len(),
            f.data().to_vec(),
        ));
    }
    let d = |s: &str| -> Vec<u8> {
        (0..s.len() / 2)
            .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
            .collect()
    };
    use FrameKind::*;
    // (channel, id, extended, kind, DLC or length, data) as python-can reads them.
    let want: Vec<Row<'_>> = vec![
        ("can0", 0, false, Error, 0, vec![]),
        ("can0", 0, false, Error, 0, vec![]),
        ("can1", 0, false, Error, 0, vec![]),
        ("can0", 0x18EBFF00, true, Data, 8, d("01a00fa6603bd140")),
        ("can0", 0x18EBFF00, true, Data, 8, d("021fde8025dfc02b")),
        ("can0", 0x123, false, Remote, 0, vec![]),
        ("can0", 0x124, false, Remote, 8, vec![]),
        ("can0", 0x1FF, true, Remote, 3, vec![]),
        ("can1", 0x125, false, Remote, 0, vec![]),
        ("can0", 0x126, false, Data, 8, d("0102030405060708")),
        ("can0", 0, false, Error, 0, vec![]),
        ("can1", 0x18EBFF00, true, Data, 8, d("01a00fa6603bd140")),
        ("can0", 0x300, false, Fd, 64, (0..64u8).collect()),
        ("can0", 0x301, false, Remote, 0, vec![]),
        ("can0", 0, false, Error, 0, vec![]),
    ];
    let want: Vec<_> = want
        .into_iter()
        .map(|(i, id, x, k, n, v)| (i.to_owned(), id, x, k, n, v))
        .collect();
    assert_eq!(got, want);
    let events = r.events();
    let count = |k: &str| events.iter().find(|(n, _)| *n == k).map_or(0, |e| e.1);
    assert_eq!(count("start of measurement"), 1, "{events:?}");
    assert_eq!(count("chip status"), 3, "{events:?}");
    assert_eq!(count("bus statistics"), 2, "{events:?}");
    assert_eq!(count("transmit requests"), 1, "{events:?}");
    assert_eq!(count("system/environment variables"), 1, "{events:?}");
    assert_eq!(count("other CAN bus events"), 1, "{events:?}");
}
