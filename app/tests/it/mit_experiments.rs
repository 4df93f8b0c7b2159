//! The paper's two experiments on an arm of two CubeMars AK80-9 in MIT mode
//! (`experiments/mit/`): the controller's MIT backend against the emulated
//! motors (`srx_sim_ecu::drives::mit`), the same acceptance criteria the
//! SRX-4CH files meet (`srx_app::acceptance`), over the files' full
//! durations (lockstep: seconds of wall time).

use srx_app::acceptance;
use srx_app::demo::{self, BuiltinExperiment, Progress};
use srx_controller::config::ControllerConfig;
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

fn assert_meets_acceptance(exp: &BuiltinExperiment) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mit").join(exp.name);
    let _ = std::fs::remove_dir_all(&dir);
    let s = demo::run_experiment(exp, &dir, 1, Arc::new(Progress::default()))
        .unwrap_or_else(|e| panic!("{}: {e}", exp.name));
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
fn the_setpoint_experiment_on_two_ak80_9_meets_its_acceptance() {
    assert_meets_acceptance(&SETPOINT);
}

#[test]
fn the_visual_tracking_experiment_on_two_ak80_9_meets_its_acceptance() {
    assert_meets_acceptance(&VISUAL_TRACKING);
}
