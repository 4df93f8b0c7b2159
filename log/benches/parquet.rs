//! Throughput of `srxcan convert LOG DIR --to parquet` beside the candump
//! reader it starts from.
//!
//! `cargo bench -p srx-log --features parquet --bench parquet` prints frames/s for reading a
//! synthetic SRX-4CH candump log (the 1 kHz cycle of `srxcan gen-log`),
//! for writing its frames to a Parquet archive ([`srx_log::archive`]:
//! decode with the DBC, frames.parquet and one file per message, snappy),
//! and for the whole conversion (read, decode, write), each best of 3, wall
//! clock and CPU time of this thread (the Parquet writer runs on it).

mod common;

use common::best_of;
use srx_dbc::Database;
use srx_log::archive::{ArchiveWriter, prepare_dir};
use srx_log::candump::{CandumpReader, CandumpWriter};
use srx_log::synthetic::{CYCLE_OFFSETS_NS, CYCLE_PERIOD_NS, cycle_frames};
use srx_protocol::frame::{Frame, Timestamp};
use std::hint::black_box;
use std::path::{Path, PathBuf};

const FRAMES: usize = 1_000_000;

/// The protocol's cycle as `srxcan gen-log` writes it (without its jitter
/// and noise).
fn frames() -> Vec<(Timestamp, Frame)> {
    let mut v = Vec::with_capacity(FRAMES);
    let mut k = 0u64;
    while v.len() < FRAMES {
        let base = 1_700_000_000_000_000_000 + k * CYCLE_PERIOD_NS;
        let cycle = cycle_frames(k, (0.0, 0.0)).unwrap();
        for (i, f) in cycle.into_iter().enumerate() {
            let Some(f) = f else { continue };
            if v.len() < FRAMES {
                v.push((Timestamp(base + CYCLE_OFFSETS_NS[i]), f));
            }
        }
        k += 1;
    }
    v
}

fn write_log(frames: &[(Timestamp, Frame)]) -> Vec<u8> {
    let mut w = CandumpWriter::new(Vec::with_capacity(frames.len() * 40));
    for (t, f) in frames {
        w.write(*t, "vcan0", f).unwrap();
    }
    w.into_inner().unwrap()
}

fn archive(db: &Database, dir: &Path, frames: impl Iterator<Item = (Timestamp, Frame)>) -> u64 {
    prepare_dir(dir, true).unwrap();
    let mut w = ArchiveWriter::create(db, dir).unwrap();
    for (t, f) in frames {
        w.add(t, "vcan0", &f, None).unwrap();
    }
    w.finish().unwrap().decoded
}

fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum()
}

fn main() {
    let db = Database::parse(srx_protocol::SRX4CH_DBC).unwrap();
    let frames = frames();
    let log = write_log(&frames);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bench-parquet");

    let read = best_of(3, || {
        let mut r = CandumpReader::new(black_box(&log[..]));
        while let Some(rec) = r.next_record() {
            black_box(rec.unwrap());
        }
    });
    let write = best_of(3, || {
        black_box(archive(&db, &dir, frames.iter().copied()));
    });
    let convert = best_of(3, || {
        let mut r = CandumpReader::new(black_box(&log[..]));
        let it = std::iter::from_fn(|| r.next_record().map(|rec| rec.map(|rec| (rec.t, rec.frame)).unwrap()));
        black_box(archive(&db, &dir, it));
    });
    println!(
        "{FRAMES} SRX-4CH frames: candump log {:.1} MB, Parquet archive {:.1} MB; best of 3, wall clock and CPU time of this thread",
        log.len() as f64 / 1e6,
        dir_bytes(&dir) as f64 / 1e6
    );
    common::print_rates(
        "",
        "frames",
        FRAMES,
        [
            ("candump read             ", read),
            ("parquet write (decoded)  ", write),
            ("convert candump->parquet ", convert),
        ],
    );
}
