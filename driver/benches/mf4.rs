//! Throughput of the MDF 4 (MF4) bus-logging reader.
//!
//! `cargo bench -p srx-driver --bench mf4` prints frames/s for reading a
//! synthetic log shaped like an SRX-4CH recording (the frames of the candump
//! and BLF benches: classic 8-byte frames on a handful of ids, some short
//! frames, a few remote, error and FD frames) written in python-can's MF4
//! layout (a data group each for data, error and remote frames; 84-byte
//! records with 64 data bytes; tests/common/mf4_build.rs), with its data in
//! 4 MiB blocks as asammdf writes them: transposed-deflate `DZ` blocks
//! (python-can's default), deflate `DZ` blocks and plain `DT` blocks, through
//! the MDF reader alone and through the one log reader; then the same
//! through criterion for its statistics. Target: reading >= 5 M frames/s.

#[path = "../tests/common/mf4_build.rs"]
mod mf4_build;

use criterion::{Criterion, Throughput};
use mf4_build::{Options, Store, build};
use srx_driver::frame::Frame;
use srx_driver::log::mf4::MdfReader;
use srx_driver::log::read::LogReader;
use std::hint::black_box;
use std::io::Cursor;
use std::time::{Duration, Instant};

const FRAMES: usize = 1_000_000;

fn frames() -> Vec<(u64, u8, Frame, Option<srx_driver::log::mcap::FrameDir>)> {
    (0..FRAMES)
        .map(|i| {
            let b = (i as u8).wrapping_mul(37);
            let f = match i % 100 {
                0 => Frame::new_remote(0x321, false, 8).unwrap(),
                1 => Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).unwrap(),
                2 => Frame::new_fd(0x123, false, 1, &[b; 16]).unwrap(),
                3..=10 => Frame::new_extended(0x18FF_0000 | i as u32 & 0xFF, &[b, 1, 2]).unwrap(),
                11..=30 => Frame::new(0x080, &[b]).unwrap(),
                _ => Frame::new(0x100 + (i % 7) as u32, &[b, b ^ 1, b ^ 2, b ^ 3, 4, 5, 6, 7]).unwrap(),
            };
            (i as u64 * 250_000, 0, f, None)
        })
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
    let mut r = LogReader::from_seekable("bench.mf4", Box::new(Cursor::new(file.to_vec())), false, None).unwrap();
    let mut sum = 0u64;
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap();
        sum = sum.wrapping_add(rec.frame.id as u64 ^ rec.t.0 ^ rec.iface.len() as u64);
    }
    sum
}

/// CPU time this thread has used: on a shared machine this is what "frames/s
/// on one core" means, whatever else competes for the cores.
fn thread_cpu_time() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid clock id and a valid timespec to write.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Best of `runs`: (wall time, thread CPU time).
fn best_of<F: FnMut()>(runs: usize, mut f: F) -> (Duration, Duration) {
    let mut best = (Duration::MAX, Duration::MAX);
    for _ in 0..runs {
        let (w0, c0) = (Instant::now(), thread_cpu_time());
        f();
        let (w, c) = (w0.elapsed(), thread_cpu_time().saturating_sub(c0));
        best = (best.0.min(w), best.1.min(c));
    }
    best
}

fn main() {
    let fs = frames();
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
    let rate = |d: Duration| FRAMES as f64 / d.as_secs_f64() / 1e6;
    for (what, (wall, cpu)) in runs {
        println!(
            "mf4 {what}: {:>6.2} M frames/s wall, {:>6.2} M frames/s per CPU-second",
            rate(wall),
            rate(cpu)
        );
    }

    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    let mut g = c.benchmark_group("mf4");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("read transposed DZ", |b| b.iter(|| read_mdf(black_box(&transposed))));
    g.bench_function("read DT", |b| b.iter(|| read_mdf(black_box(&plain))));
    g.finish();
    c.final_summary();
}
