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

fn best_of<F: FnMut()>(runs: usize, mut f: F) -> Duration {
    (0..runs)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed()
        })
        .min()
        .unwrap_or_default()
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
    let rate = |d: Duration| LINES as f64 / d.as_secs_f64();
    println!("candump log: {LINES} lines, {mb:.1} MB");
    println!("candump read  (&[u8]):     {:>6.2} M lines/s", rate(read) / 1e6);
    println!(
        "candump read  (BufReader): {:>6.2} M lines/s",
        rate(read_buffered) / 1e6
    );
    println!("candump write (Vec):       {:>6.2} M lines/s", rate(write) / 1e6);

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
