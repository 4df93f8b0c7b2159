//! Regression: a lockstep demo is deterministic to the byte. The simulated
//! ECU's EcuStatus used to go out after the cycle's samples and race the
//! controller's next Sync for its stamp, so two runs of the same seed wrote
//! different `bus.log`s. The logs are stamped with wall-clock time (the
//! run's start + k T), so the runs are compared on their stamps relative to
//! the start.

use crate::support::{shipped, shortened};
use srx_app::demo::{self, Progress};
use std::path::PathBuf;
use std::sync::Arc;

/// `bus.log` with each stamp made relative to the first line's, in microseconds.
fn relative(log: &[u8]) -> Vec<String> {
    let text = std::str::from_utf8(log).expect("utf-8");
    let us = |line: &str| -> i64 {
        let stamp = line.trim_start_matches('(').split(')').next().expect("a stamp");
        let (s, u) = stamp.split_once('.').expect("sec.usec");
        s.parse::<i64>().expect("sec") * 1_000_000 + u.parse::<i64>().expect("usec")
    };
    let start = us(text.lines().next().expect("a line"));
    text.lines()
        .map(|l| {
            let (_, rest) = l.split_once(") ").expect("a candump line");
            format!("{} {rest}", us(l) - start)
        })
        .collect()
}

#[test]
fn lockstep_demo_writes_the_same_bus_log_on_every_run() {
    for name in ["visual-tracking", "setpoint"] {
        let exp = shortened(shipped(name), 3.0);
        let logs: Vec<Vec<u8>> = (0..2)
            .map(|i| {
                let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("determinism-{name}-{i}"));
                let _ = std::fs::remove_dir_all(&dir);
                let s = demo::run_experiment(&exp, &dir, 1, Arc::new(Progress::default())).expect("run");
                assert_eq!(s.outcome, "completed");
                std::fs::read(dir.join("bus.log")).expect("bus.log")
            })
            .collect();
        assert!(logs[0].len() > 1000);
        assert!(
            relative(&logs[0]) == relative(&logs[1]),
            "{name}: two lockstep runs of seed 1 wrote different bus.logs"
        );
    }
}
