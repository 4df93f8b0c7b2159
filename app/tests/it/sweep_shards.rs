//! `sweep --shard I/N` and `sweep merge` (issue #28, item 4): the shards of
//! a sweep, run apart (one by `--shard`, one by a Slurm array's environment)
//! and merged, give the table one unsharded sweep writes, row for row, and
//! the merge refuses a shard of another sweep.

use srx_app::sweep::table;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_srx-controller");

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sweep-shards").join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn sweep(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(BIN);
    c.arg("sweep")
        .args(args)
        .env("RUST_LOG", "off")
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("SLURM_ARRAY_TASK_COUNT")
        .env_remove("SLURM_ARRAY_TASK_MIN")
        .env_remove("JOB_COMPLETION_INDEX")
        .stdin(Stdio::null());
    for (k, v) in env {
        c.env(k, v);
    }
    let o = c.output().expect("run srx-controller");
    assert!(
        o.status.success(),
        "sweep {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The sweep of 5 runs of 1 s of experiment 2 into `out`, with `extra` options.
fn small(out: &Path, seed: &str, extra: &[&str], env: &[(&str, &str)]) -> Output {
    let file = srx_testkit::experiment_path("setpoint.toml");
    let mut args = vec![
        "--experiment",
        file.to_str().expect("utf-8 path"),
        "--runs",
        "5",
        "--duration",
        "1",
        "--seed",
        seed,
        "--jobs",
        "2",
        "--out",
        out.to_str().expect("utf-8 path"),
    ];
    args.extend_from_slice(extra);
    sweep(&args, env)
}

#[test]
fn two_shards_merged_are_the_unsharded_sweep_row_for_row() {
    let whole = tmp("whole");
    small(&whole, "7", &[], &[]);
    let (a, b) = (tmp("shard-0"), tmp("shard-1"));
    small(&a, "7", &["--shard", "0/2"], &[]);
    // The second shard as a Slurm array task gets it: index from the environment.
    let o = small(
        &b,
        "7",
        &[],
        &[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_COUNT", "2")],
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("shard 1 of 2"));
    let (fa, fb) = (
        a.join("sweep-shard-0-of-2.parquet"),
        b.join("sweep-shard-1-of-2.parquet"),
    );
    assert!(fa.is_file() && fb.is_file(), "each shard writes its table");
    assert!(!a.join("sweep.csv").exists(), "a shard leaves the CSV to the merge");

    // Each shard ran its own runs only: 0, 2, 4 and 1, 3.
    let runs = |f: &Path| -> Vec<u64> { table::read_parquet(f).expect("shard").1.iter().map(|r| r.run).collect() };
    assert_eq!(runs(&fa), vec![0, 2, 4]);
    assert_eq!(runs(&fb), vec![1, 3]);

    let merged = tmp("merged");
    let o = sweep(
        &[
            "merge",
            "--out",
            merged.to_str().expect("utf-8"),
            fb.to_str().expect("utf-8"),
            a.to_str().expect("utf-8"),
        ],
        &[],
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("5 of 5 runs from 2 files"), "{text}");

    let (_, one) = table::read_parquet(&whole.join("sweep.parquet")).expect("unsharded table");
    let (_, two) = table::read_parquet(&merged.join("sweep.parquet")).expect("merged table");
    assert_eq!(one.len(), 5);
    for (x, y) in one.iter().zip(&two) {
        assert_eq!(x, y, "run {}", x.run);
    }
    assert_eq!(one.len(), two.len());
    let csv = |d: &Path| std::fs::read_to_string(d.join("sweep.csv")).expect("sweep.csv");
    assert_eq!(csv(&whole), csv(&merged), "the merged CSV is the unsharded one");
    assert!(merged.join("heatmap.png").is_file());

    // A shard of another sweep (another base seed: other draws) is refused.
    let other = tmp("other");
    small(&other, "8", &["--shard", "1/2"], &[]);
    let o = Command::new(BIN)
        .args(["sweep", "merge", "--out"])
        .arg(tmp("refused"))
        .arg(&fa)
        .arg(other.join("sweep-shard-1-of-2.parquet"))
        .env("RUST_LOG", "off")
        .output()
        .expect("run srx-controller");
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("is of another sweep"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
