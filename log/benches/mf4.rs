//! Throughput of the MDF 4 (MF4) bus-logging reader.
//!
//! `cargo bench -p srx-log --bench mf4` prints frames/s for reading a
//! synthetic log shaped like an SRX-4CH recording (the frames of the candump
//! and BLF benches: classic 8-byte frames on a handful of ids, some short
//! frames, a few remote, error and FD frames) written in python-can's MF4
//! layout (a data group each for data, error and remote frames; 84-byte
//! records with 64 data bytes; tests/common/mf4_build.rs), with its data in
//! 4 MiB blocks as asammdf writes them: transposed-deflate `DZ` blocks
//! (python-can's default), deflate `DZ` blocks and plain `DT` blocks, through
//! the MDF reader alone and through the one log reader; then the same
//! through criterion for its statistics. Target: reading >= 5 M frames/s.

#[path = "../tests/it/mf4_build.rs"]
mod mf4_build;

mod common;

use common::{best_of, frames};
use criterion::Throughput;
use mf4_build::{Options, Store, build};
use srx_log::mf4::MdfReader;
use srx_log::read::LogReader;
use srx_protocol::frame::Frame;
use std::hint::black_box;
use std::io::Cursor;

const FRAMES: usize = 1_000_000;

/// The shared frames as the MF4 builder takes them: (time since the start \[ns\], bus channel, frame, direction).
fn records() -> Vec<(u64, u8, Frame, Option<srx_log::mcap::FrameDir>)> {
    frames(FRAMES, true)
        .into_iter()
        .enumerate()
        .map(|(i, f)| (common::t(i).as_nanos() - common::t(0).as_nanos(), 0, f, None))
        .collect()
}

fn read_mdf(file: &[u8]) -> u64 {
    let mut r = MdfReader::new(Cursor::new(file), false).unwrap();
    let mut sum = 0u64;
    while let Some(f) = r.next_frame() {
        let f = f.unwrap();
        sum = sum.wrapping_add(f.frame.id as u64 ^ f.t.0 ^ f.channel.unwrap_or(0) as u64);
    }
    sum
}

fn read_log(file: &[u8]) -> u64 {
    let r = LogReader::from_seekable("bench.mf4", Box::new(Cursor::new(file.to_vec())), false, None).unwrap();
    common::sum_records(r)
}

fn main() {
    let fs = records();
    let file = |store| {
        build(
            &fs,
            &Options {
                store,
                fragment: 4 << 20,
                ..Options::default()
            },
        )
    };
    let transposed = file(Store::Transposed);
    let deflate = file(Store::Deflate);
    let plain = file(Store::Plain);
    println!(
        "MF4 log: {FRAMES} frames, {:.1} MB transposed DZ, {:.1} MB DZ, {:.1} MB DT; best of 5, wall clock and CPU time of this thread",
        transposed.len() as f64 / 1e6,
        deflate.len() as f64 / 1e6,
        plain.len() as f64 / 1e6
    );
    let runs = [
        (
            "read transposed DZ (MdfReader)",
            best_of(5, || {
                black_box(read_mdf(black_box(&transposed)));
            }),
        ),
        (
            "read transposed DZ (LogReader)",
            best_of(5, || {
                black_box(read_log(black_box(&transposed)));
            }),
        ),
        (
            "read DZ            (MdfReader)",
            best_of(5, || {
                black_box(read_mdf(black_box(&deflate)));
            }),
        ),
        (
            "read DT            (MdfReader)",
            best_of(5, || {
                black_box(read_mdf(black_box(&plain)));
            }),
        ),
    ];
    common::print_rates("mf4 ", "frames", FRAMES, runs);

    let mut c = common::criterion();
    let mut g = c.benchmark_group("mf4");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("read transposed DZ", |b| b.iter(|| read_mdf(black_box(&transposed))));
    g.bench_function("read DT", |b| b.iter(|| read_mdf(black_box(&plain))));
    g.finish();
    c.final_summary();
}
