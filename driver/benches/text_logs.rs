//! Throughput of the log readers, all through the one log reader
//! (`LogReader`, as `srxcan` reads): candump -L, Vector ASC, PEAK TRC 2.1
//! and python-can CSV, each of the same 1 M frames (mostly classic 8-byte
//! frames, some short, extended, remote and CAN FD ones).
//!
//! `cargo bench -p srx-driver --bench text_logs` prints frames/s per format
//! (best of 5, wall clock and CPU time of this thread). No criterion run:
//! the numbers above are the result.

use srx_driver::frame::{Frame, FrameKind, Timestamp};
use srx_driver::log::asc::AscWriter;
use srx_driver::log::candump::CandumpWriter;
use srx_driver::log::read::LogReader;
use std::fmt::Write as _;
use std::hint::black_box;
use std::time::{Duration, Instant};

const FRAMES: usize = 1_000_000;
const T0: u64 = 1_765_000_000_000_000_000;

fn frames() -> Vec<Frame> {
    (0..FRAMES)
        .map(|i| {
            let b = (i as u8).wrapping_mul(37);
            match i % 100 {
                0 => Frame::new_remote(0x321, false, 8).unwrap(),
                2 => Frame::new_fd(0x123, false, 1, &[b; 16]).unwrap(),
                3..=10 => Frame::new_extended(0x18FF_0000 | i as u32 & 0xFF, &[b, 1, 2]).unwrap(),
                11..=30 => Frame::new(0x080, &[b]).unwrap(),
                _ => Frame::new(0x100 + (i % 7) as u32, &[b, b ^ 1, b ^ 2, b ^ 3, 4, 5, 6, 7]).unwrap(),
            }
        })
        .collect()
}

fn t(i: usize) -> Timestamp {
    Timestamp(T0 + i as u64 * 250_000)
}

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

fn read_all(log: Vec<u8>) -> (u64, u64) {
    let mut r = LogReader::from_reader("bench", Box::new(std::io::Cursor::new(log)), false, None).unwrap();
    let mut n = 0u64;
    let mut sum = 0u64;
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap();
        n += 1;
        sum = sum.wrapping_add(rec.frame.id as u64 ^ rec.t.0 ^ rec.iface.len() as u64);
    }
    (n, sum)
}

/// CPU time this thread has used: on a shared machine this is what "frames/s
/// on one core" means, whatever else competes for the cores.
fn thread_cpu_time() -> Duration {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: valid clock id and a valid timespec to write.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

fn main() {
    let frames = frames();
    println!(
        "log readers (LogReader, as srxcan reads): {FRAMES} frames each; best of 5, wall clock and CPU time of this thread"
    );
    for (name, log) in [
        ("candump -L", candump(&frames)),
        ("Vector ASC", asc(&frames)),
        ("PEAK TRC 2.1", trc(&frames)),
        ("python-can CSV", csv(&frames)),
    ] {
        let mut best = (Duration::MAX, Duration::MAX);
        for _ in 0..5 {
            let copy = log.clone();
            let (w0, c0) = (Instant::now(), thread_cpu_time());
            let (n, sum) = read_all(black_box(copy));
            let (w, c) = (w0.elapsed(), thread_cpu_time().saturating_sub(c0));
            assert_eq!(n as usize, FRAMES, "{name}: every frame read");
            black_box(sum);
            best = (best.0.min(w), best.1.min(c));
        }
        let rate = |d: Duration| FRAMES as f64 / d.as_secs_f64() / 1e6;
        println!(
            "{name:<15} {:>6.1} MB: {:>6.2} M frames/s wall, {:>6.2} M frames/s per CPU-second",
            log.len() as f64 / 1e6,
            rate(best.0),
            rate(best.1)
        );
    }
}
