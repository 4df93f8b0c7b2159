//! Throughput of the BLF reader and writer.
//!
//! `cargo bench -p srx-driver --bench blf` prints frames/s for reading a
//! synthetic log shaped like an SRX-4CH recording (the frames of the candump
//! bench: classic 8-byte frames on a handful of ids, some short frames, a few
//! remote, error and FD frames) written as BLF with zlib-compressed
//! containers (python-can's default level 6) and with stored ones, through
//! the BLF reader alone and through the one log reader; then writing it;
//! then the same through criterion for its statistics. Target: reading
//! >= 5 M frames/s.

use criterion::{Criterion, Throughput};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::blf::{BlfReader, BlfWriter};
use srx_driver::log::read::LogReader;
use std::hint::black_box;
use std::io::Cursor;
use std::time::{Duration, Instant};

const FRAMES: usize = 1_000_000;

fn frames() -> Vec<Frame> {
    (0..FRAMES)
        .map(|i| {
            let b = (i as u8).wrapping_mul(37);
            match i % 100 {
                0 => Frame::new_remote(0x321, false, 8).unwrap(),
                1 => Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).unwrap(),
                2 => Frame::new_fd(0x123, false, 1, &[b; 16]).unwrap(),
                3..=10 => Frame::new_extended(0x18FF_0000 | i as u32 & 0xFF, &[b, 1, 2]).unwrap(),
                11..=30 => Frame::new(0x080, &[b]).unwrap(),
                _ => Frame::new(0x100 + (i % 7) as u32, &[b, b ^ 1, b ^ 2, b ^ 3, 4, 5, 6, 7]).unwrap(),
            }
        })
        .collect()
}

fn write_blf(frames: &[Frame], level: u32) -> Vec<u8> {
    let mut w = BlfWriter::with_level(Cursor::new(Vec::with_capacity(frames.len() * 50)), level).unwrap();
    for (i, f) in frames.iter().enumerate() {
        w.write(
            Timestamp(1_765_000_000_000_000_000 + i as u64 * 250_000),
            "vcan0",
            f,
            None,
        )
        .unwrap();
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
    let mut r = LogReader::from_reader("bench.blf", Box::new(Cursor::new(file.to_vec())), false, None).unwrap();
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
    let frames = frames();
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
    let rate = |d: Duration| FRAMES as f64 / d.as_secs_f64() / 1e6;
    for (what, (wall, cpu)) in runs {
        println!(
            "blf {what}: {:>6.2} M frames/s wall, {:>6.2} M frames/s per CPU-second",
            rate(wall),
            rate(cpu)
        );
    }

    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    let mut g = c.benchmark_group("blf");
    g.throughput(Throughput::Elements(FRAMES as u64));
    g.bench_function("read zlib", |b| b.iter(|| read_blf(black_box(&zlib))));
    g.bench_function("read stored", |b| b.iter(|| read_blf(black_box(&stored))));
    g.finish();
    c.final_summary();
}
