//! Set-up the log benches share: frames shaped like an SRX-4CH recording,
//! the CPU time of this thread, best-of-N timing, the rate lines they print
//! and the criterion set-up they run.

// Each bench is its own crate and uses a part of this module.
#![allow(dead_code)]

use criterion::Criterion;
use srx_log::read::LogReader;
use srx_protocol::frame::{Frame, Timestamp};
use std::time::{Duration, Instant};

/// Log time of frame 0 \[ns since the epoch\]; frames are 250 µs apart.
const T0: u64 = 1_765_000_000_000_000_000;

/// The time of frame `i`.
pub fn t(i: usize) -> Timestamp {
    Timestamp(T0 + i as u64 * 250_000)
}

/// `n` frames: mostly classic 8-byte frames on a handful of ids, some short
/// and extended ones, one in a hundred remote, CAN FD and (with
/// `error_frames`; not every text format has them) error frames.
pub fn frames(n: usize, error_frames: bool) -> Vec<Frame> {
    (0..n)
        .map(|i| {
            let b = (i as u8).wrapping_mul(37);
            match i % 100 {
                0 => Frame::new_remote(0x321, false, 8).unwrap(),
                1 if error_frames => Frame::new_error(0x4, &[0, 4, 0, 0, 0, 0, 0, 0]).unwrap(),
                2 => Frame::new_fd(0x123, false, 1, &[b; 16]).unwrap(),
                3..=10 => Frame::new_extended(0x18FF_0000 | i as u32 & 0xFF, &[b, 1, 2]).unwrap(),
                11..=30 => Frame::new(0x080, &[b]).unwrap(),
                _ => Frame::new(0x100 + (i % 7) as u32, &[b, b ^ 1, b ^ 2, b ^ 3, 4, 5, 6, 7]).unwrap(),
            }
        })
        .collect()
}

/// CPU time this thread has used: on a shared machine this is what "frames/s
/// on one core" means, whatever else competes for the cores.
pub fn thread_cpu_time() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid clock id and a valid timespec to write.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

/// Best of `runs`: (wall time, thread CPU time).
pub fn best_of<F: FnMut()>(runs: usize, mut f: F) -> (Duration, Duration) {
    let mut best = (Duration::MAX, Duration::MAX);
    for _ in 0..runs {
        let (w0, c0) = (Instant::now(), thread_cpu_time());
        f();
        let (w, c) = (w0.elapsed(), thread_cpu_time().saturating_sub(c0));
        best = (best.0.min(w), best.1.min(c));
    }
    best
}

/// Millions of `n` per second in `d`.
pub fn mega_per_s(n: usize, d: Duration) -> f64 {
    n as f64 / d.as_secs_f64() / 1e6
}

/// Prints one line a run: `{prefix}{what}: X M {unit}/s wall, Y M {unit}/s
/// per CPU-second`, the rates of `n` items in each run's best times.
pub fn print_rates<'a>(
    prefix: &str,
    unit: &str,
    n: usize,
    runs: impl IntoIterator<Item = (&'a str, (Duration, Duration))>,
) {
    for (what, (wall, cpu)) in runs {
        println!(
            "{prefix}{what}: {:>6.2} M {unit}/s wall, {:>6.2} M {unit}/s per CPU-second",
            mega_per_s(n, wall),
            mega_per_s(n, cpu)
        );
    }
}

/// The criterion set-up of the log benches: 10 samples, 1 s warm-up, 3 s of
/// measurement (a million frames a sample), then the command line's options.
pub fn criterion() -> Criterion {
    Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args()
}

/// Reads every record of `r` through the one log reader, folding each into
/// a checksum (so that the reads cannot be optimised away).
pub fn sum_records(mut r: LogReader) -> u64 {
    let mut sum = 0u64;
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap();
        sum = sum.wrapping_add(rec.frame.id as u64 ^ rec.t.0 ^ rec.iface.len() as u64);
    }
    sum
}
