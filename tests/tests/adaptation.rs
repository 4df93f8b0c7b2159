//! Adaptation that shows (`experiments/payload.toml`): the end effector picks
//! up 5 kg at 15 s while the robot tracks a 3 rad/s circle in image space. The
//! adaptive law's theta_hat follows the plant's new theta and the tracking
//! recovers; the same run with theta_hat frozen does not.

use srx_app::demo::{self, BuiltinExperiment, Progress, Summary};
use srx_testkit::experiments::experiment_path;
use std::path::PathBuf;
use std::sync::Arc;

fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

fn payload(l_d: Option<&str>, name: &'static str) -> BuiltinExperiment {
    let path = experiment_path("payload.toml");
    let mut text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    if let Some(l_d) = l_d {
        let line = text
            .lines()
            .find(|l| l.starts_with("l_d = "))
            .expect("an l_d line")
            .to_string();
        text = text.replacen(&line, l_d, 1);
    }
    BuiltinExperiment {
        name,
        file: leak(path.display().to_string()),
        text: leak(text),
    }
}

fn run(exp: &BuiltinExperiment) -> Summary {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("adaptation")
        .join(exp.name);
    let _ = std::fs::remove_dir_all(&dir);
    let s = demo::run_experiment(exp, &dir, 1, Arc::new(Progress::default()))
        .unwrap_or_else(|e| panic!("{}: {e}", exp.name));
    assert!(dir.join("theta_hat.png").is_file(), "the theta_hat figure is written");
    s
}

#[test]
fn adaptive_law_follows_a_payload_and_recovers_the_tracking_a_frozen_estimate_does_not() {
    let adaptive = run(&payload(None, "payload-adaptive"));
    let frozen = run(&payload(Some("l_d = [1e-9, 1e-9, 1e-9]"), "payload-frozen"));
    for s in [&adaptive, &frozen] {
        assert_eq!(s.outcome, "completed", "{}: {}", s.experiment, s.outcome);
    }
    // The plant's theta after the pick-up (5 kg at the tip).
    let th = adaptive.theta_true;
    assert!(th[0] > 2.0 && th[1] > 0.6 && th[2] > 0.4, "true theta {th:?}");
    // The estimate moved most of the way there; the frozen one stayed put.
    let start = [0.8, 0.1, 0.2]; // theta_hat0 of the file
    let initial_error = (0..3).map(|i| (start[i] - th[i]).powi(2)).sum::<f64>().sqrt();
    assert!(
        adaptive.theta_error_final < 0.5 * initial_error,
        "adaptive: |theta_hat - theta| = {} at the end, {initial_error} at the start",
        adaptive.theta_error_final
    );
    assert!(
        (frozen.theta_error_final - initial_error).abs() < 1e-3,
        "frozen: {}",
        frozen.theta_error_final
    );
    // Tracking over the last 10 s (15 s after the pick-up).
    let (a, f) = (
        adaptive.rms_error_last_10s.expect("RMS"),
        frozen.rms_error_last_10s.expect("RMS"),
    );
    assert!(a < 0.5 * f, "RMS over the last 10 s: adaptive {a} V, frozen {f} V");
    assert!(a < 0.05, "adaptive RMS {a} V");
}
