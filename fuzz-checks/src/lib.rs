//! The checks of every fuzz target, one `pub fn TARGET(data: &[u8])` each
//! (fuzz/fuzz_targets/TARGET.rs is a one-line libFuzzer wrapper around it),
//! and what they share: the properties any frame read from any log must
//! have, and the shape of every error a user sees. A violated property
//! panics, which libFuzzer reports as a crash and `cargo test` as a failure.
//!
//! A member of the main workspace, so that `cargo test` runs every check
//! over its committed seeds (fuzz/seeds/TARGET/) and a bounded number of
//! deterministic mutations of each (tests/it/seeds.rs) without building the
//! coverage-guided engine; scripts/fuzz.sh runs that engine on the same
//! functions.

mod blf;
mod candump;
mod dbc_decode;
mod dbc_load;
mod experiment;
mod log_read;
mod mcap;
mod mf4;
mod text;
mod typed_decode;

pub use blf::blf;
pub use candump::candump;
pub use dbc_decode::dbc_decode;
pub use dbc_load::dbc_load;
pub use experiment::experiment;
pub use log_read::log_read;
pub use mcap::mcap;
pub use mf4::mf4;
pub use text::{asc, pycsv, trc};
pub use typed_decode::typed_decode;

/// A target's check: panics on an input that breaks a property.
pub type Check = fn(&[u8]);

/// Every target, by the name of its fuzz/fuzz_targets/ file and seed
/// directory, with its check.
pub const TARGETS: &[(&str, Check)] = &[
    ("asc", asc),
    ("blf", blf),
    ("candump", candump),
    ("dbc_decode", dbc_decode),
    ("dbc_load", dbc_load),
    ("experiment", experiment),
    ("log_read", log_read),
    ("mcap", mcap),
    ("mf4", mf4),
    ("pycsv", pycsv),
    ("trc", trc),
    ("typed_decode", typed_decode),
];

use srx_driver::frame::{CAN_MAX_LEN, EFF_MAX_ID, Frame, FrameKind, SFF_MAX_ID, Timestamp, is_valid_fd_len};
use srx_driver::log::candump::{format_line, parse_line};

/// The most reads of one log a target makes: every reader must end (or
/// fail) well before this on inputs of the sizes libFuzzer makes.
pub const MAX_RECORDS: usize = 1 << 20;

/// A frame as the [`Frame`] type promises it: an id of 11 bits unless
/// extended (29 bits), at most 8 data bytes for classic frames (the DLC of a
/// remote frame too), a valid CAN FD length for FD frames, a raw DLC 9..=15
/// only on an 8-byte classic frame, FD flags only on FD frames.
pub fn check_frame(f: &Frame) {
    let max_id = if f.extended { EFF_MAX_ID } else { SFF_MAX_ID };
    match f.kind {
        FrameKind::Data | FrameKind::Remote => {
            assert!(f.id <= max_id, "id {:#x} beyond its format: {f:?}", f.id);
            assert!(f.len() <= CAN_MAX_LEN, "classic frame with DLC {}: {f:?}", f.len());
            assert_eq!(f.fd_flags, 0, "FD flags on a classic frame: {f:?}");
        }
        FrameKind::Fd => {
            assert!(f.id <= max_id, "id {:#x} beyond its format: {f:?}", f.id);
            assert!(is_valid_fd_len(f.len()), "FD frame of length {}: {f:?}", f.len());
        }
        FrameKind::Error => {
            assert!(f.id <= EFF_MAX_ID, "error class {:#x} beyond 29 bits: {f:?}", f.id);
            assert!(f.len() <= CAN_MAX_LEN, "error frame with {} data bytes: {f:?}", f.len());
        }
    }
    if let Some(dlc) = f.len8_dlc() {
        assert!((9..=15).contains(&dlc), "raw DLC {dlc}: {f:?}");
        assert!(
            f.len() == CAN_MAX_LEN && matches!(f.kind, FrameKind::Data | FrameKind::Remote),
            "raw DLC on a frame it does not apply to: {f:?}"
        );
    }
    if f.kind == FrameKind::Remote {
        assert!(f.data().is_empty(), "remote frame with data: {f:?}");
    } else {
        assert_eq!(f.data().len(), f.len());
    }
}

/// A frame a log reader gave at `t` on `iface`: valid ([`check_frame`]) and
/// the same after a candump round trip ([`check_candump_roundtrip`]).
pub fn check_logged_frame(t: Timestamp, iface: &str, f: &Frame) {
    check_frame(f);
    check_candump_roundtrip(t, iface, f);
}

/// A frame read from any log survives being written as a candump line and
/// read back: the same time (to the microsecond candump keeps), interface and
/// frame. Interfaces the candump writer refuses (too long, spaces) are skipped.
pub fn check_candump_roundtrip(t: Timestamp, iface: &str, f: &Frame) {
    let mut buf = [0u8; 256];
    let Ok(n) = format_line(&mut buf, t, iface, f) else {
        return;
    };
    let rec = match parse_line(&buf[..n]) {
        Ok(Some(rec)) => rec,
        other => panic!(
            "the candump line written for {f:?} does not read back: {other:?}: {:?}",
            String::from_utf8_lossy(&buf[..n])
        ),
    };
    assert_eq!(rec.frame, *f, "candump round trip changed the frame");
    assert_eq!(rec.iface, iface, "candump round trip changed the interface");
    assert_eq!(rec.t.as_micros(), t.as_micros(), "candump round trip changed the time");
}

/// The longest error line a target accepts \[bytes\]: errors quote the file
/// only in short, escaped pieces, never a whole 100 KB line.
pub const MAX_ERROR_LEN: usize = 1024;

/// An error as a user sees it: one line, no control characters (an error
/// that quotes a bad file must escape what it quotes), of bounded length.
pub fn check_error_text(e: &dyn std::fmt::Display) -> String {
    let s = e.to_string();
    assert!(!s.is_empty(), "an empty error message");
    assert!(s.len() <= MAX_ERROR_LEN, "an error of {} bytes: {s:.300}...", s.len());
    assert!(
        !s.chars().any(|c| c.is_control()),
        "an error with control characters: {s:?}"
    );
    s
}

/// Number of lines of `data` as the text readers count them.
pub fn line_count(data: &[u8]) -> u64 {
    data.iter().filter(|&&b| b == b'\n').count() as u64 + 1
}

/// Reads `data` to its end with the one log reader (`LogReader`), as every
/// tool does, and asserts what any log must give: valid frames that survive a
/// candump round trip, places inside the input, errors that are one
/// printable line naming the log, and (strict mode) nothing after an error.
/// Returns the number of frames read.
pub fn check_log_reader(mut r: srx_driver::log::read::LogReader, data: &[u8]) -> usize {
    use srx_driver::log::read::Place;
    let len = data.len() as u64;
    let lines = line_count(data);
    let strict = !r.lenient();
    let mut frames = 0;
    for _ in 0..MAX_RECORDS {
        match r.next_record() {
            None => break,
            Some(Ok(rec)) => {
                check_logged_frame(rec.t, rec.iface, &rec.frame);
                match rec.place {
                    Place::Line(l) => assert!((1..=lines).contains(&l), "line {l} of {lines}"),
                    Place::Mcap { offset, .. } => assert!(offset < len, "MCAP offset {offset} of {len}"),
                    Place::Blf { container, .. } => assert!(container < len, "BLF container {container} of {len}"),
                    Place::Mdf { block, .. } => assert!(block < len, "MDF block {block} of {len}"),
                }
                frames += 1;
            }
            Some(Err(e)) => {
                let s = check_error_text(&e);
                assert!(s.starts_with("fuzz:"), "the error does not name the log: {s}");
                if strict {
                    assert!(r.next_record().is_none(), "a strict reader went on after: {s}");
                    break;
                }
            }
        }
    }
    if let Some((offset, file_len)) = r.truncation() {
        assert_eq!(file_len, len, "truncation names another file length");
        // MDF links blocks by offset: a file cut short may end before the
        // block a link names ("inside (or before) the block at offset").
        if r.format() != srx_driver::log::read::LogFormat::Mf4 {
            assert!(offset <= len, "truncated at {offset} of {len}");
        }
    }
    if let Some(s) = r.last_skipped() {
        check_error_text(&s);
    }
    frames
}
