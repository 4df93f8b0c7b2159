//! The shipped experiment files load and set up the paper's two experiments.

use srx_arm::model::Vec2;
use srx_sim_ecu::config::{PersonTask, SimConfig};
use srx_sim_ecu::world::World;
use std::path::{Path, PathBuf};

fn file(name: &str) -> PathBuf {
    srx_testkit::experiment_path(name)
}

#[test]
fn visual_tracking_starts_outside_the_view() {
    let c = SimConfig::load(&file("visual-tracking.toml")).unwrap();
    assert_eq!(c.person.task, PersonTask::PullIntoView);
    let t = World::new(&c, 0).truth();
    assert!(!t.in_view, "{t:?}");
    assert!((t.r - Vec2::new(0.45, 0.0)).norm() < 1e-3, "{:?}", t.r);
}

#[test]
fn setpoint_starts_outside_the_circle_round_the_robots_goal() {
    // In the robot region, but not so far that the R-H potential's f^4 growth
    // asks for more torque than the controller allows (see the file).
    let c = SimConfig::load(&file("setpoint.toml")).unwrap();
    assert_eq!(c.person.task, PersonTask::GuideToTarget);
    let t = World::new(&c, 0).truth();
    let goal = Vec2::new(c.person.robot_goal_m[0], c.person.robot_goal_m[1]);
    let dist = (t.r - goal).norm();
    assert!(dist > 1.2 * c.person.engage_radius_m, "{:?}", t.r);
}

#[test]
fn a_missing_file_is_named() {
    let e = SimConfig::load(Path::new("no/such/file.toml")).unwrap_err().to_string();
    assert!(e.contains("no/such/file.toml"), "{e}");
}
