//! Throughput of the candump reader and writer.
//!
//! `cargo bench -p srx-driver --bench candump` prints lines/s for reading and
//! writing a synthetic log shaped like an SRX-4CH recording (classic 8-byte
//! frames on a handful of ids, some short frames, a few remote, error and FD
//! frames), then runs the same through criterion for its statistics.

use criterion::{Criterion, Throughput};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::{CandumpReader, CandumpWriter};
use std::hint::black_box;
use std::time::{Duration, Instant};

const LINES: usize = 1_000_000;

fn frames() -> Vec<Frame> {
    (0..LINES)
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

fn write_log(frames: &[Frame]) -> Vec<u8> {
    let mut w = CandumpWriter::new(Vec::with_capacity(frames.len() * 48));
    for (i, f) in frames.iter().enumerate() {
        w.write(Timestamp(1_765_000_000_000_000_000 + i as u64 * 250_000), "vcan0", f)
            .unwrap();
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

/// CPU time this thread has used: on a shared machine this is what "lines/s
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
    let rate = |d: Duration| LINES as f64 / d.as_secs_f64() / 1e6;
    println!("candump log: {LINES} lines, {mb:.1} MB; best of 5, wall clock and CPU time of this thread");
    for (what, (wall, cpu)) in [
        ("read  (&[u8])    ", read),
        ("read  (BufReader)", read_buffered),
        ("write (Vec)      ", write),
    ] {
        println!(
            "candump {what}: {:>6.2} M lines/s wall, {:>6.2} M lines/s per CPU-second",
            rate(wall),
            rate(cpu)
        );
    }

    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    let mut g = c.benchmark_group("candump");
    g.throughput(Throughput::Elements(LINES as u64));
    g.bench_function("read", |b| b.iter(|| read_all(black_box(&log))));
    g.bench_function("write", |b| b.iter(|| write_log(black_box(&frames))));
    g.finish();
    c.final_summary();
}
