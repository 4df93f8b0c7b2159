//! The acceptance criteria of the paper's two experiments, as numbers on a
//! run's [`Summary`]: what `tests/tests/it/acceptance.rs` asks of the shipped
//! files, and what `srx-controller sweep` counts over perturbed runs.
//!
//! Which criteria apply follows the law's scenario:
//!
//! - H-R (experiment 1, visual tracking): the run completed cleanly; the
//!   person brought the spot into the view (after [`ENTRY_MIN_S`]); the
//!   tracking error fell below 0.05 V within [`SETTLE_MAX_S`] of the entry;
//!   the spot stayed in view over the last 10 s; the RMS of |x - x_d| over
//!   the last 10 s is below [`TRACKING_RMS_MAX_V`]; the law was passive
//!   (zero region error) in the human region.
//! - R-H (experiment 2, setpoint): the run completed cleanly; the arm
//!   entered the human region; the final |r - target| to the person's true
//!   target is below [`SETPOINT_FINAL_ERROR_MAX_M`]; V (15) plus the integral
//!   of s^T d did not rise in the robot region (17); the law was passive in
//!   the human region.

use crate::analysis::Summary;
use srx_controller::law::Scenario;

/// Experiment 1: the person needs a moment to pull the arm into the view \[s\].
pub const ENTRY_MIN_S: f64 = 0.5;
/// Experiment 1: |x - x_d| < 0.05 V within this long after entering the robot region \[s\].
pub const SETTLE_MAX_S: f64 = 5.0;
/// Experiment 1: RMS of |x - x_d| over the last 10 s \[V\].
pub const TRACKING_RMS_MAX_V: f64 = 0.02;
/// Experiment 2: |r - target| at the end \[m\].
pub const SETPOINT_FINAL_ERROR_MAX_M: f64 = 0.002;

/// One criterion on one run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Criterion {
    /// Short name (a CSV column is `pass_<name>`).
    pub name: &'static str,
    /// What it asks, in words.
    pub what: &'static str,
    /// Whether the run meets it.
    pub pass: bool,
}

/// Experiment 1's criteria (H-R): (name, what it asks), in column order.
const HUMAN_ROBOT: [(&str, &str); 7] = [
    ("completed", "the run completed without a fault"),
    ("clean", "no late or missed cycle, no E2E error"),
    ("entered", "the spot entered the robot region, after 0.5 s"),
    ("settled", "|x - x_d| < 0.05 V within 5 s of the entry"),
    ("in_view", "the spot stayed in view over the last 10 s"),
    ("rms", "RMS |x - x_d| over the last 10 s < 0.02 V"),
    ("passive", "zero region error in the human region"),
];

/// Experiment 2's criteria (R-H), in column order.
const ROBOT_HUMAN: [(&str, &str); 6] = [
    ("completed", "the run completed without a fault"),
    ("clean", "no late or missed cycle, no E2E error"),
    ("entered", "the arm entered the human region"),
    ("final_error", "|r - target| at the end < 2 mm"),
    ("lyapunov", "V + int s^T d did not rise in the robot region (17)"),
    (
        "passive",
        "zero region error in the human region beyond the entry margin's shell",
    ),
];

/// The criteria that apply to a run of `scenario`: (name, what it asks).
pub fn criteria(scenario: Scenario) -> &'static [(&'static str, &'static str)] {
    match scenario {
        Scenario::HumanRobot => &HUMAN_ROBOT,
        Scenario::RobotHuman => &ROBOT_HUMAN,
    }
}

/// The criteria of [`criteria`] checked on the summary `s` of a run of
/// `scenario` that should have run `expected_cycles` cycles, in that order.
pub fn evaluate(s: &Summary, scenario: Scenario, expected_cycles: u64) -> Vec<Criterion> {
    let completed = s.outcome == "completed" && s.cycles == expected_cycles;
    let clean = s.late_cycles == 0 && s.missed_cycles == 0 && s.e2e_errors == 0 && s.records_dropped == 0;
    let passive = s.human_region_cycles > 0 && s.human_region_max_abs_region_error_beyond_margin == 0.0;
    let passes: Vec<bool> = match scenario {
        Scenario::HumanRobot => vec![
            completed,
            clean,
            s.region_entry_time_s.is_some_and(|t| t > ENTRY_MIN_S),
            s.settle_time_s.is_some_and(|t| t < SETTLE_MAX_S),
            s.x_lost_last_10s == 0 && s.rms_error_last_10s.is_some(),
            s.rms_error_last_10s.is_some_and(|e| e < TRACKING_RMS_MAX_V),
            passive,
        ],
        Scenario::RobotHuman => vec![
            completed,
            clean,
            s.region_entry_time_s.is_some(),
            s.final_error.is_some_and(|e| e < SETPOINT_FINAL_ERROR_MAX_M),
            s.lyapunov_nonincreasing_in_robot_region,
            passive,
        ],
    };
    criteria(scenario)
        .iter()
        .zip(passes)
        .map(|(&(name, what), pass)| Criterion { name, what, pass })
        .collect()
}

/// Whether every criterion holds.
pub fn all_pass(criteria: &[Criterion]) -> bool {
    criteria.iter().all(|c| c.pass)
}
