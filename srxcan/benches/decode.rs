//! `srxcan decode` of a candump log file from disk, the whole binary as a
//! user runs it: the synthetic log of `scripts/bench-decode.sh` (1.2 M
//! frames of the protocol's 1 kHz cycle, `srxcan gen-log`) to JSON lines,
//! CSV and text, output to /dev/null.
//!
//! `cargo bench -p srxcan --bench decode`. Criterion reports frames/s as
//! `thrpt` (elements = frames). The codec alone, per frame, is
//! `cargo bench -p srx-dbc --bench codec`.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn log_file(c: &mut Criterion) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let path = dir.join("bench-candump.log");
    let srxcan = env!("CARGO_BIN_EXE_srxcan");
    // The synthetic log of scripts/bench-decode.sh: a 1 kHz cycle of the
    // protocol, E2E sealed, EcuStatus every 100 cycles.
    let frames = 1_200_000u64;
    let st = Command::new(srxcan)
        .args(["gen-log", "--frames", &frames.to_string()])
        .arg(&path)
        .status()
        .unwrap();
    assert!(st.success());
    let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    println!("log file: {} frames, {} bytes, {}", frames, size, path.display());
    let mut g = c.benchmark_group("srxcan decode log file");
    g.sample_size(10);
    g.throughput(Throughput::Elements(frames));
    for format in ["jsonl", "csv", "text"] {
        g.bench_with_input(BenchmarkId::from_parameter(format), &format, |b, format| {
            b.iter(|| {
                let st = Command::new(srxcan)
                    .args(["decode", "--format", format])
                    .arg(&path)
                    .stdout(Stdio::null())
                    .status()
                    .unwrap();
                assert!(st.success());
            })
        });
    }
    g.finish();
}

criterion_group!(benches, log_file);
criterion_main!(benches);
