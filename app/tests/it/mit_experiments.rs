//! The paper's two experiments on an arm of two CubeMars AK80-9 in MIT mode
//! (`experiments/mit/`): the controller's MIT backend against the emulated
//! motors (`srx_sim_ecu::drives::mit`), the same acceptance criteria the
//! SRX-4CH files meet (`srx_app::acceptance`).
//!
//! The short tests run the first 2.5 s of each file and hold them to the
//! acceptance criteria that apply to a run's beginning
//! (`support::PREFIX_CRITERIA`: completed, clean, the region switch, (17),
//! passive in the human region); the
//! acceptance over the files' full durations takes a minute or two each in
//! a debug build and is `#[ignore]`d here: `cargo test --release -p srx-app
//! --test it mit_experiments -- --ignored`, or the demo command itself.

use crate::support::{edited, prefix_acceptance};
use srx_app::acceptance;
use srx_app::demo::{self, BuiltinExperiment, DemoOptions, Progress};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::ClockMode;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const SETPOINT: BuiltinExperiment = BuiltinExperiment {
    name: "mit-setpoint",
    file: "experiments/mit/setpoint.toml",
    text: include_str!("../../../experiments/mit/setpoint.toml"),
};

const VISUAL_TRACKING: BuiltinExperiment = BuiltinExperiment {
    name: "mit-visual-tracking",
    file: "experiments/mit/visual-tracking.toml",
    text: include_str!("../../../experiments/mit/visual-tracking.toml"),
};

fn run(exp: &BuiltinExperiment, tag: &str) -> demo::Summary {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mit").join(tag);
    let _ = std::fs::remove_dir_all(&dir);
    demo::run_experiment(exp, &dir, 1, Arc::new(Progress::default())).unwrap_or_else(|e| panic!("{}: {e}", exp.name))
}

/// The first 2.5 s meet the acceptance criteria that apply to a run's
/// beginning (completed, clean, the region switch, (17) in the robot
/// region, passive in the human region: `support::PREFIX_CRITERIA`), and
/// the motors were driven.
fn assert_starts_cleanly(exp: BuiltinExperiment) {
    let (failed, s) = prefix_acceptance(exp, 2.5, exp.name);
    assert!(failed.is_empty(), "{}: fails {failed:?}\n{s:#?}", exp.name);
    assert!(s.region_entry_time_s.is_some(), "{s:#?}");
    assert!(s.max_torque_nm > 0.0, "{s:#?}");
}

fn assert_meets_acceptance(exp: &BuiltinExperiment) {
    let s = run(exp, exp.name);
    let cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let scenario = cfg.law().unwrap().params().scenario;
    let expected = demo::total_cycles(exp).unwrap();
    let criteria = acceptance::evaluate(&s, scenario, expected);
    assert!(acceptance::all_pass(&criteria), "{}: {criteria:#?}\n{s:#?}", exp.name);
    // The drives are MIT-mode motors: the torques stayed within what two AK80-9 give.
    assert!(
        s.max_torque_per_joint_nm[0] <= 36.0 && s.max_torque_per_joint_nm[1] <= 18.0,
        "{s:#?}"
    );
}

#[test]
fn the_setpoint_experiment_on_two_ak80_9_enables_and_enters_the_robot_region() {
    assert_starts_cleanly(SETPOINT);
}

#[test]
fn the_visual_tracking_experiment_on_two_ak80_9_enables_and_enters_the_robot_region() {
    assert_starts_cleanly(VISUAL_TRACKING);
}

/// `--clock realtime` with the emulated motors: the loop on wall-clock
/// deadlines, the motors' physics paced by the Syncs' stamps; the run takes
/// its duration in wall time and drives the arm.
#[test]
fn a_short_realtime_run_on_two_ak80_9_completes_at_wall_clock_pace() {
    // What is tested is the pace, not the missing-frame latency: on a test
    // machine running the other tests beside it, a 2 ms loop in a debug build
    // can miss 3 periods (the shipped tolerance) without anything being
    // wrong with the emulation, so this run tolerates 50 (0.1 s).
    let short = edited(SETPOINT, 1.5, |t| {
        t["controller"]["safety"]
            .as_table_mut()
            .expect("[controller.safety]")
            .insert("missing_frame_periods".into(), toml::Value::Integer(50));
    });
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mit").join("realtime");
    let _ = std::fs::remove_dir_all(&dir);
    let opts = DemoOptions {
        clock: ClockMode::Realtime,
        ..DemoOptions::lockstep(1)
    };
    let s = demo::run_experiment_with(&short, &dir, &opts, Arc::new(Progress::default())).expect("realtime run");
    assert_eq!(s.outcome, "completed", "{s:#?}");
    assert!(s.wall_time_s >= 1.4, "faster than wall time: {s:#?}");
    assert!(s.max_torque_nm > 0.0, "{s:#?}");
}

/// What the emulations do not do is refused before anything runs, in one line.
#[test]
fn a_key_or_a_browser_person_with_the_emulated_motors_is_refused_naming_the_option() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mit").join("refused");
    for (opts, what) in [
        (
            DemoOptions {
                key: Some(srx_driver::secoc::Key::from_bytes([7; 16])),
                ..DemoOptions::lockstep(1)
            },
            "--key",
        ),
        (
            DemoOptions {
                clock: ClockMode::Paced,
                browser_person: Some("127.0.0.1:0".parse().expect("addr")),
                ..DemoOptions::lockstep(1)
            },
            "--person browser",
        ),
    ] {
        let e = demo::run_experiment_with(&SETPOINT, &dir, &opts, Arc::new(Progress::default()))
            .expect_err("refused")
            .to_string();
        assert!(
            e.starts_with("[arm] joints = \"mit\": ") && e.contains(&format!("({what} is not available")),
            "{e}"
        );
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

#[test]
#[ignore = "a full run: about a minute in a debug build; --ignored (or --release)"]
fn the_setpoint_experiment_on_two_ak80_9_meets_its_acceptance() {
    assert_meets_acceptance(&SETPOINT);
}

#[test]
#[ignore = "a full run: about two minutes in a debug build; --ignored (or --release)"]
fn the_visual_tracking_experiment_on_two_ak80_9_meets_its_acceptance() {
    assert_meets_acceptance(&VISUAL_TRACKING);
}
