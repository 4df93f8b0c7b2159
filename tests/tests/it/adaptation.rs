//! Adaptation that shows (`experiments/payload.toml`): the end effector picks
//! up 5 kg at 15 s while the robot tracks a 3 rad/s circle in image space. The
//! adaptive law's theta_hat follows the plant's new theta and the tracking
//! recovers; the same run with theta_hat frozen does not.

use srx_app::demo::{BuiltinExperiment, Summary};
use srx_tests::files;
use std::path::PathBuf;

fn payload(l_d: Option<&str>, name: &'static str) -> BuiltinExperiment {
    let exp = files::experiment("payload.toml", name);
    match l_d {
        Some(line) => files::with_line(exp, "l_d = ", Some(line)),
        None => exp,
    }
}

fn run(exp: &BuiltinExperiment) -> Summary {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("adaptation");
    let s = files::run_in(&dir, exp);
    assert!(
        dir.join(exp.name).join("theta_hat.png").is_file(),
        "the theta_hat figure is written"
    );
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
