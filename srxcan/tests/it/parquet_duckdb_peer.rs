//! Peer check: DuckDB (in-process, from the project's `.venv`) queries three
//! runs' Parquet archives at once (`archive/run=NAME/`, one
//! `srxcan convert ... --to parquet` each) and its counts per message and
//! per run, and the mean of a signal per run, equal what `srxcan decode`
//! prints for the same logs (`tests/peers/duckdb_archive.py` runs the
//! queries; the expected answers are computed here from decode's output).
//!
//! Needs `.venv` with `duckdb` at the workspace root (`scripts/peers.sh`
//! makes it) or the interpreter in `SRX_PYTHON`; without it the test says
//! so and passes, unless `SRX_REQUIRE_PEERS` is set, then it fails.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;
use srx_testkit_io::peers;

/// `srxcan ARGS`, which must succeed; its output.
fn srxcan(args: &[&str]) -> String {
    let o = crate::support::run(args);
    assert!(
        o.status.success(),
        "srxcan {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).expect("utf-8")
}

fn has_duckdb(py: &std::path::Path) -> bool {
    let ok = Command::new(py)
        .args(["-c", "import duckdb"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("SRX_REQUIRE_PEERS").is_none(),
            "the .venv has no duckdb: bash scripts/peers.sh installs it"
        );
        eprintln!("skipped: the .venv has no duckdb (bash scripts/peers.sh installs it)");
    }
    ok
}

#[derive(Default, Debug)]
struct Expected {
    /// message -> run -> rows
    message_rows: BTreeMap<String, BTreeMap<String, u64>>,
    /// run -> (TorqueCmd rows, sum of Tau1)
    torque: BTreeMap<String, (u64, f64)>,
    /// run -> EcuStatus rows with State "Enabled"
    enabled: BTreeMap<String, u64>,
    /// run -> total frames
    frames: BTreeMap<String, u64>,
}

#[test]
fn duckdb_counts_and_means_across_runs_equal_our_decode() {
    let Some(py) = peers::python() else {
        return;
    };
    if !has_duckdb(&py) {
        return;
    }
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("parquet-duckdb");
    let _ = std::fs::remove_dir_all(&root);
    let archive = root.join("archive");
    std::fs::create_dir_all(&archive).unwrap();

    // Three runs of different lengths, seeds and start times.
    let mut want = Expected::default();
    for (run, frames, seed, start) in [
        ("r1", 30_000, 1, "1700000000"),
        ("r2", 52_345, 2, "1700100000"),
        ("r3", 7_001, 3, "1700200000.5"),
    ] {
        let log = root.join(format!("{run}.log"));
        let l = log.to_str().unwrap();
        srxcan(&[
            "gen-log",
            "--frames",
            &frames.to_string(),
            "--seed",
            &seed.to_string(),
            "--start",
            start,
            l,
        ]);
        let dir = archive.join(format!("run={run}"));
        srxcan(&["convert", l, dir.to_str().unwrap(), "--to", "parquet"]);
        *want.frames.entry(run.into()).or_default() = frames;
        for line in srxcan(&["decode", l]).lines() {
            let v: Value = serde_json::from_str(line).unwrap();
            // gen-log writes only frames of the protocol, each decoded.
            assert!(v["signals"].is_object(), "{line}");
            let name = v["name"].as_str().unwrap().to_string();
            *want
                .message_rows
                .entry(name.clone())
                .or_default()
                .entry(run.into())
                .or_default() += 1;
            if name == "TorqueCmd" {
                let e = want.torque.entry(run.into()).or_default();
                e.0 += 1;
                e.1 += v["signals"]["Tau1"].as_f64().unwrap();
            }
            if name == "EcuStatus" && v["labels"]["State"] == "Enabled" {
                *want.enabled.entry(run.into()).or_default() += 1;
            }
        }
    }

    let o = Command::new(&py)
        .arg(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/peers/duckdb_archive.py"))
        .arg(&archive)
        .output()
        .expect("run the DuckDB peer");
    assert!(
        o.status.success(),
        "duckdb_archive.py: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let got: Value = serde_json::from_slice(&o.stdout).unwrap();
    eprintln!("DuckDB {}", got["duckdb"]);

    // Rows per message and per run, from the message files.
    let mut got_rows: BTreeMap<String, BTreeMap<String, u64>> = BTreeMap::new();
    for (m, runs) in got["message_rows"].as_object().unwrap() {
        for (run, n) in runs.as_object().unwrap() {
            got_rows
                .entry(m.clone())
                .or_default()
                .insert(run.clone(), n.as_u64().unwrap());
        }
    }
    assert_eq!(got_rows, want.message_rows);
    assert!(want.message_rows.len() >= 6, "{:?}", want.message_rows.keys());
    // The same from frames.parquet's message column, and every frame counted.
    for (run, total) in &want.frames {
        let per: &serde_json::Map<String, Value> = got["frames"][run].as_object().unwrap();
        let sum: u64 = per.values().map(|n| n.as_u64().unwrap()).sum();
        assert_eq!(sum, *total, "{run}: frames");
        for (m, runs) in &want.message_rows {
            assert_eq!(per[m].as_u64(), runs.get(run).copied(), "{run}: {m} in frames.parquet");
        }
    }
    // Mean of TorqueCmd.Tau1 per run.
    for (run, (n, sum)) in &want.torque {
        let t = &got["torque"][run];
        assert_eq!(t["count"].as_u64(), Some(*n), "{run}");
        let (mean, want_mean) = (t["mean_tau1"].as_f64().unwrap(), sum / *n as f64);
        assert!(
            (mean - want_mean).abs() < 1e-9,
            "{run}: mean Tau1 {mean} vs {want_mean}"
        );
    }
    let means: Vec<f64> = want.torque.values().map(|(n, s)| s / *n as f64).collect();
    assert!(
        means.windows(2).all(|w| (w[0] - w[1]).abs() > 1e-3),
        "runs differ: {means:?}"
    );
    // A label column in a WHERE clause.
    for (run, n) in &want.enabled {
        assert_eq!(got["enabled"][run].as_u64(), Some(*n), "{run}: Enabled");
    }
    // The timestamps are the log's, in ns since the epoch: run r3 starts half a second in.
    let first = got["span"]["r3"][0].as_i64().unwrap();
    assert!((first - 1_700_200_000_500_000_000).abs() < 1_000_000, "{first}");
}
