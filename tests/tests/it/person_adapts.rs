//! The simulated person's impedance adaptation (`[person.adapt]`,
//! sim-ecu/src/person.rs): a hand that co-contracts when the arm does not go
//! where it is meant to is what lets experiment 2 run with the paper's small
//! K_s. The shipped setpoint file, run whole (lockstep, seed 1), with the
//! hand's adaptation and K_s changed one at a time.

use srx_app::demo::{BuiltinExperiment, Summary};
use srx_tests::files::{self, experiment, with_line, without_table};
use std::path::PathBuf;

fn run(exp: &BuiltinExperiment) -> Summary {
    files::run_in(&PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("person-adapts"), exp)
}

fn setpoint(k_s: &str, name: &'static str) -> BuiltinExperiment {
    with_line(experiment("setpoint.toml", name), "k_s = ", Some(k_s))
}

/// RMS of |r - target| over the last 10 s, and |r - r_d| at the end \[m\].
fn errors(s: &Summary) -> (f64, f64) {
    assert_eq!(s.outcome, "completed", "{}: {s:#?}", s.experiment);
    (
        s.rms_error_last_10s.expect("an RMS error"),
        s.final_error_to_r_d.expect("an error to r_d"),
    )
}

#[test]
fn a_co_contracting_hand_settles_at_r_d_with_the_papers_k_s() {
    for (k_s, name) in [
        ("k_s = [0.05, 0.05]", "setpoint-k-s-0.05"),
        ("k_s = [1.0, 1.0]", "setpoint-k-s-1"),
    ] {
        let (rms, to_rd) = errors(&run(&setpoint(k_s, name)));
        assert!(to_rd < 0.002, "{name}: final |r - r_d| {to_rd} m");
        assert!(rms < 0.0015, "{name}: RMS over the last 10 s {rms} m");
    }
}

#[test]
fn a_relaxed_hand_of_fixed_impedance_hunts_round_the_target() {
    // The same hand without co-contraction (150 N/m, delayed 0.15 s) against
    // the plant's Coulomb friction: the arm sticks and slips, and the error
    // keeps swinging by millimetres to the end of the run.
    // Without the robot's friction adaptation either (setpoint.toml turns it
    // on for the sweep's doubled friction): the stick-slip shown is the
    // fixed hand's against the plant's friction, not the adaptation's.
    let exp = without_table(
        without_table(setpoint("k_s = [1.0, 1.0]", "setpoint-fixed-hand"), "[person.adapt]"),
        "[controller.law.friction]",
    );
    let (rms, _) = errors(&run(&exp));
    assert!(rms > 0.002, "RMS over the last 10 s {rms} m");
}
