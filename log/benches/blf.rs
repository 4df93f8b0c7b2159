//! Throughput of the BLF reader and writer.
//!
//! `cargo bench -p srx-log --bench blf` prints frames/s for reading a
//! synthetic log shaped like an SRX-4CH recording (the frames of the candump
//! bench: classic 8-byte frames on a handful of ids, some short frames, a few
//! remote, error and FD frames) written as BLF with zlib-compressed
//! containers (python-can's default level 6) and with stored ones, through
//! the BLF reader alone and through the one log reader; then writing it;
//! then the same through criterion for its statistics. Target: reading
//! >= 5 M frames/s.

mod common;

use common::{best_of, frames};
use criterion::Throughput;
use srx_log::blf::{BlfReader, BlfWriter};
use srx_log::read::LogReader;
use srx_protocol::frame::Frame;
use std::hint::black_box;
use std::io::Cursor;

const FRAMES: usize = 1_000_000;

fn write_blf(frames: &[Frame], level: u32) -> Vec<u8> {
    let mut w = BlfWriter::with_level(Cursor::new(Vec::with_capacity(frames.len() * 50)), level).unwrap();
    for (i, f) in frames.iter().enumerate() {
        w.write(common::t(i), "vcan0", f, None).unwrap();
    }
    w.finish().unwrap().0.into_inner()
}

fn read_blf(file: &[u8]) -> u64 {
    let mut r = BlfReader::new(std::io::BufReader::with_capacity(1 << 20, file), false).unwrap();
    let mut sum = 0u64;
    while let Some(f) = r.next_frame() {
        let f = f.unwrap();
        sum = sum.wrapping_add(f.frame.id as u64 ^ f.t.0 ^ f.channel as u64);
    }
    sum
}

fn read_log(file: &[u8]) -> u64 {
    let r = LogReader::from_reader("bench.blf", Box::new(Cursor::new(file.to_vec())), false, None).unwrap();
    common::sum_records(r)
}

fn main() {
    let frames = frames(FRAMES, true);
    let zlib = write_blf(&frames, 6);
    let stored = write_blf(&frames, 0);
    println!(
        "BLF log: {FRAMES} frames, {:.1} MB compressed, {:.1} MB stored; best of 5, wall clock and CPU time of this thread",
        zlib.len() as f64 / 1e6,
        stored.len() as f64 / 1e6
    );
    let runs = [
        (
            "read  zlib   (BlfReader)",
            best_of(5, || {
                black_box(read_blf(black_box(&zlib)));
            }),
        ),
        (
            "read  zlib   (LogReader)",
            best_of(5, || {
                black_box(read_log(black_box(&zlib)));
            }),
        ),
        (
            "read  stored (BlfReader)",
            best_of(5, || {
                black_box(read_blf(black_box(&stored)));
            }),
        ),
        (
            "write zlib 6            ",
            best_of(3, || drop(black_box(write_blf(black_box(&frames), 6)))),
        ),
        (
            "write zlib 1            ",
            best_of(3, || drop(black_box(write_blf(black_box(&frames), 1)))),
        ),
    ];
    common::print_rates("blf ", "frames", FRAMES, runs);

    let mut c = common::criterion();
    let mut g = c.benchmark_group("blf");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("read zlib", |b| b.iter(|| read_blf(black_box(&zlib))));
    g.bench_function("read stored", |b| b.iter(|| read_blf(black_box(&stored))));
    g.finish();
    c.final_summary();
}
