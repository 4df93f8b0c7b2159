//! Throughput of the candump reader and writer.
//!
//! `cargo bench -p srx-log --bench candump` prints lines/s for reading and
//! writing a synthetic log shaped like an SRX-4CH recording (classic 8-byte
//! frames on a handful of ids, some short frames, a few remote, error and FD
//! frames), then runs the same through criterion for its statistics.

mod common;

use common::{best_of, frames};
use criterion::Throughput;
use srx_log::candump::{CandumpReader, CandumpWriter};
use srx_protocol::frame::Frame;
use std::hint::black_box;

const LINES: usize = 1_000_000;

fn write_log(frames: &[Frame]) -> Vec<u8> {
    let mut w = CandumpWriter::new(Vec::with_capacity(frames.len() * 48));
    for (i, f) in frames.iter().enumerate() {
        w.write(common::t(i), "vcan0", f).unwrap();
    }
    w.into_inner().unwrap()
}

fn read_all(log: &[u8]) -> u64 {
    let mut r = CandumpReader::new(log);
    let mut sum = 0u64;
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap();
        sum = sum.wrapping_add(rec.frame.id as u64 ^ rec.t.0 ^ rec.iface.len() as u64);
    }
    sum
}

fn main() {
    let frames = frames(LINES, true);
    let log = write_log(&frames);
    let mb = log.len() as f64 / 1e6;

    let read = best_of(5, || {
        black_box(read_all(black_box(&log)));
    });
    let read_buffered = best_of(5, || {
        let r = std::io::BufReader::with_capacity(64 * 1024, std::io::Cursor::new(&log));
        let mut r = CandumpReader::new(r);
        while let Some(rec) = r.next_record() {
            black_box(rec.unwrap());
        }
    });
    let write = best_of(5, || {
        black_box(write_log(black_box(&frames)));
    });
    println!("candump log: {LINES} lines, {mb:.1} MB; best of 5, wall clock and CPU time of this thread");
    common::print_rates(
        "candump ",
        "lines",
        LINES,
        [
            ("read  (&[u8])    ", read),
            ("read  (BufReader)", read_buffered),
            ("write (Vec)      ", write),
        ],
    );

    let mut c = common::criterion();
    let mut g = c.benchmark_group("candump");
    g.throughput(Throughput::Elements(LINES as u64));
    g.bench_function("read", |b| b.iter(|| read_all(black_box(&log))));
    g.bench_function("write", |b| b.iter(|| write_log(black_box(&frames))));
    g.finish();
    c.final_summary();
}
