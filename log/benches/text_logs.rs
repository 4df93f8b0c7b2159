//! Throughput of every log reader through the one log reader
//! (`LogReader`, as `srxcan` reads): candump -L, Vector ASC, PEAK TRC 2.1,
//! python-can CSV, Vector BLF (zlib containers, python-can's level 6), ASAM
//! MDF4 (python-can's layout, transposed `DZ` blocks), each of
//! the same 1 M frames (mostly classic 8-byte frames, some short, extended,
//! remote and CAN FD ones), beside two floors measured in the same run: a
//! copy of the log's bytes (what a bare read to memory costs) and a count of
//! its lines (the least a text reader does).
//!
//! `cargo bench -p srx-log --bench text_logs` prints frames/s per format
//! (best of 5, wall clock and CPU time of this thread) and the target
//! (text >= 1 M frames/s, BLF and MF4 >= 5 M). No criterion run: the
//! numbers are the result.

#[path = "../tests/it/mf4_build.rs"]
mod mf4_build;

mod common;

use common::{best_of, frames, mega_per_s, t};
use srx_log::asc::AscWriter;
use srx_log::blf::BlfWriter;
use srx_log::candump::CandumpWriter;
use srx_log::read::LogReader;
use srx_protocol::frame::{Frame, FrameKind};
use std::fmt::Write as _;
use std::hint::black_box;
use std::io::Cursor;

const FRAMES: usize = 1_000_000;

fn candump(frames: &[Frame]) -> Vec<u8> {
    let mut w = CandumpWriter::new(Vec::new());
    for (i, f) in frames.iter().enumerate() {
        w.write(t(i), "can0", f).unwrap();
    }
    w.into_inner().unwrap()
}

fn asc(frames: &[Frame]) -> Vec<u8> {
    let mut w = AscWriter::new(Vec::new());
    for (i, f) in frames.iter().enumerate() {
        w.write(t(i), "can0", f, None).unwrap();
    }
    w.finish().unwrap()
}

/// TRC 2.1 as python-can writes it (FD frames as `FB`).
fn trc(frames: &[Frame]) -> Vec<u8> {
    let mut s = String::from(";$FILEVERSION=2.1\r\n;$STARTTIME=45992.253472222222\r\n;$COLUMNS=N,O,T,B,I,d,R,L,D\r\n");
    for (i, f) in frames.iter().enumerate() {
        let ms = i as f64 * 0.25;
        let (typ, dlc) = match f.kind {
            FrameKind::Fd => ("FB", 10),
            FrameKind::Remote => ("RR", f.len()),
            _ => ("DT", f.len()),
        };
        let id = if f.extended {
            format!("{:08X}", f.id)
        } else {
            format!("{:04X}", f.id)
        };
        let _ = write!(s, "{:>7} {ms:13.3} {typ}  1 {id:>8} Rx -  {dlc:<4}", i + 1);
        for b in f.data() {
            let _ = write!(s, " {b:02X}");
        }
        s.push_str("\r\n");
    }
    s.into_bytes()
}

fn b64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in data.chunks(3) {
        let v = (c[0] as u32) << 16 | (*c.get(1).unwrap_or(&0) as u32) << 8 | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(v >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// python-can's CSV.
fn csv(frames: &[Frame]) -> Vec<u8> {
    let mut s = String::from("timestamp,arbitration_id,extended,remote,error,dlc,data\n");
    for (i, f) in frames.iter().enumerate() {
        let ns = t(i).as_nanos();
        let _ = writeln!(
            s,
            "{}.{:06},{:#x},{},{},0,{},{}",
            ns / 1_000_000_000,
            ns % 1_000_000_000 / 1000,
            f.id,
            f.extended as u8,
            (f.kind == FrameKind::Remote) as u8,
            f.len(),
            b64(f.data())
        );
    }
    s.into_bytes()
}

fn blf(frames: &[Frame]) -> Vec<u8> {
    let mut w = BlfWriter::with_level(Cursor::new(Vec::new()), 6).unwrap();
    for (i, f) in frames.iter().enumerate() {
        w.write(t(i), "can0", f, None).unwrap();
    }
    w.finish().unwrap().0.into_inner()
}

fn mf4(frames: &[Frame]) -> Vec<u8> {
    let records: Vec<_> = frames
        .iter()
        .enumerate()
        .map(|(i, f)| (i as u64 * 250_000, 0, *f, None))
        .collect();
    let o = mf4_build::Options {
        store: mf4_build::Store::Transposed,
        fragment: 4 << 20,
        ..mf4_build::Options::default()
    };
    mf4_build::build(&records, &o)
}

/// Every frame of `log` through the one log reader, from a copy of it (as
/// from a file read to memory; MF4 needs seeks: read in place); (frames, a
/// checksum so that nothing is optimised away).
fn read_all(log: &[u8], seekable: bool) -> (u64, u64) {
    let src = Cursor::new(log.to_vec());
    let mut r = if seekable {
        LogReader::from_seekable("bench", Box::new(src), false, None).unwrap()
    } else {
        LogReader::from_reader("bench", Box::new(src), false, None).unwrap()
    };
    let mut n = 0u64;
    let mut sum = 0u64;
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap();
        n += 1;
        sum = sum.wrapping_add(rec.frame.id as u64 ^ rec.t.0 ^ rec.iface.len() as u64);
    }
    (n, sum)
}

fn main() {
    let with_errors = frames(FRAMES, true);
    // python-can's TRC and CSV writers have no error frames of this shape.
    let text_frames = frames(FRAMES, false);
    println!(
        "log readers (LogReader, as srxcan reads): {FRAMES} frames each; best of 5, wall clock and CPU time of this thread"
    );
    let logs = [
        ("candump -L", candump(&text_frames), 1.0, false),
        ("Vector ASC", asc(&text_frames), 1.0, false),
        ("PEAK TRC 2.1", trc(&text_frames), 1.0, false),
        ("python-can CSV", csv(&text_frames), 1.0, false),
        ("Vector BLF zlib", blf(&with_errors), 5.0, false),
        ("MF4 trans. DZ", mf4(&with_errors), 5.0, true),
    ];
    for (name, log, target, seekable) in &logs {
        // Floors: the copy read_all makes (a read to memory), and a count of lines.
        let copy = best_of(5, || drop(black_box(black_box(&log[..]).to_vec())));
        let lines = best_of(5, || {
            black_box(memchr::memchr_iter(b'\n', black_box(&log[..])).count());
        });
        let read = best_of(5, || {
            let (n, sum) = read_all(black_box(log), *seekable);
            assert_eq!(n as usize, FRAMES, "{name}: every frame read");
            black_box(sum);
        });
        println!(
            "{name:<15} {:>6.1} MB: {:>6.2} M frames/s wall, {:>6.2} M frames/s per CPU-second (target >= {target} M); floors: copy {:>7.1} M frames/s, line count {:>7.1} M frames/s",
            log.len() as f64 / 1e6,
            mega_per_s(FRAMES, read.0),
            mega_per_s(FRAMES, read.1),
            mega_per_s(FRAMES, copy.1),
            mega_per_s(FRAMES, lines.1),
        );
    }
}
