//! The keys of `[controller.law]` that say where the law is and what it
//! tracks: its scenario, its task space, its region function (4) and its
//! desired trajectory. srx-controller reads them as part of its whole law
//! section (`srx_controller::law::LawConfig`, whose fields have these types);
//! srx-sim-ecu reads only these ([`LawGeometry`]), to draw the run on the
//! person page and to estimate the law's region where the controller runs in
//! another process. One set of types, one spelling of each key and no
//! defaults of the simulator's own: a key the law needs is needed here too.

use super::{ConfigError, parse};
use crate::trajectory::Trajectory;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which co-manipulation scenario (section III-A).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// Human first, robot in the end: P_H-R (7), Delta eps_H-R (8).
    HumanRobot,
    /// Robot first, human in the end: P_R-H (9), Delta eps_R-H (10).
    RobotHuman,
}

impl Scenario {
    /// The TOML spelling.
    pub fn name(&self) -> &'static str {
        match self {
            Scenario::HumanRobot => "human-robot",
            Scenario::RobotHuman => "robot-human",
        }
    }
}

/// The task space x lives in (section II).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskSpace {
    /// x = x_I from the PSD camera \[V\]; J = J_I J_r (2) with the controller's
    /// camera estimate. No spot: no x.
    Image,
    /// x = r(q) \[m\]; J = J_r (1).
    Cartesian,
}

impl TaskSpace {
    /// The TOML spelling.
    pub fn name(&self) -> &'static str {
        match self {
            TaskSpace::Image => "image",
            TaskSpace::Cartesian => "cartesian",
        }
    }
}

/// `[controller.law.region]`: the region function (4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionConfig {
    /// n_x, the order of f (4): even, >= 2.
    pub n_x: u32,
    /// Fixed bound x_b on the side x_i <= x_di (with `upper`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<[f64; 2]>,
    /// Fixed bound x_b on the side x_i > x_di (with `lower`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<[f64; 2]>,
    /// Bound moving with x_d: x_b - x_d = radius (instead of lower/upper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<[f64; 2]>,
}

/// The keys of `[controller.law]` that the simulated ECU reads (see the
/// module docs); every other key of the section is the controller's alone
/// and is not looked at. Which keys are required, and their types, are the
/// controller's: `scenario`, `task_space`, `region` and `trajectory` are,
/// `n_h` is not. The values are checked by the controller
/// (`LawConfig::validate`), which refuses to run a file whose law is wrong.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LawGeometry {
    /// `scenario`.
    pub scenario: Scenario,
    /// `task_space`.
    pub task_space: TaskSpace,
    /// `n_h`: the order of f_h under (6) (human-robot).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n_h: Option<u32>,
    /// `[controller.law.region]`: f of (4).
    pub region: RegionConfig,
    /// `[controller.law.trajectory]`: x_d(t).
    pub trajectory: Trajectory,
}

/// The file as far as [`LawGeometry`] reads it: every other key is another
/// reader's (so no `deny_unknown_fields` here).
#[derive(Serialize, Deserialize)]
struct LawOnly {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    controller: Option<ControllerLawOnly>,
}

#[derive(Serialize, Deserialize)]
struct ControllerLawOnly {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    law: Option<LawGeometry>,
}

impl LawGeometry {
    /// The geometry keys of experiment `text`'s `[controller.law]`, or
    /// `None` if the file has no such section. A key of the wrong type, a
    /// required key missing or an unknown key in `[controller.law.region]`
    /// or `[controller.law.trajectory]` is an error naming the file, the
    /// line and the key, as the controller's own reading of the file gives.
    pub fn parse(text: &str, file: &Path) -> Result<Option<LawGeometry>, ConfigError> {
        let only: LawOnly = parse(text, file)?;
        Ok(only.controller.and_then(|c| c.law))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "[experiment]\nname = \"x\"\nduration_s = 1.0\n";

    #[test]
    fn the_geometry_keys_are_read_and_the_controllers_other_keys_left_alone() {
        let text = format!(
            "{HEAD}[controller]\nalpha_anything = 1\n[controller.law]\nscenario = \"human-robot\"\n\
             task_space = \"image\"\nn_h = 6\nalpha = 50.0\nk_s = [2.0, 2.0]\n\
             [controller.law.region]\nn_x = 4\nlower = [-3.0, -3.0]\nupper = [3.0, 3.0]\n\
             [controller.law.trajectory]\nkind = \"setpoint\"\nposition = [0.5, 1.0]\n[plant]\nwhatever = 2\n"
        );
        let g = LawGeometry::parse(&text, Path::new("e.toml"))
            .expect("parses")
            .expect("has a law");
        assert_eq!(g.scenario, Scenario::HumanRobot);
        assert_eq!(g.task_space, TaskSpace::Image);
        assert_eq!(g.n_h, Some(6));
        assert_eq!(g.region.n_x, 4);
        assert_eq!(g.region.lower, Some([-3.0, -3.0]));
        assert_eq!(g.region.radius, None);
        assert_eq!(g.trajectory, Trajectory::Setpoint { position: [0.5, 1.0] });
    }

    #[test]
    fn a_file_without_a_law_has_no_geometry() {
        for text in [HEAD.to_string(), format!("{HEAD}[controller]\nalpha = 1.0\n")] {
            assert_eq!(LawGeometry::parse(&text, Path::new("e.toml")).expect("parses"), None);
        }
    }

    #[test]
    fn a_law_missing_a_key_the_law_needs_is_refused_with_the_file_and_key() {
        // No defaults of the simulator's own: the region's order is required,
        // as the controller requires it.
        let text = format!(
            "{HEAD}[controller.law]\nscenario = \"robot-human\"\ntask_space = \"cartesian\"\n\
             trajectory = {{ kind = \"setpoint\", position = [0.0, 0.0] }}\n\
             [controller.law.region]\nradius = [0.1, 0.1]\n"
        );
        let e = LawGeometry::parse(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.starts_with("e.toml:") && e.contains("n_x"), "{e}");
        let text = format!("{HEAD}[controller.law]\nscenario = \"sideways\"\n");
        let e = LawGeometry::parse(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.starts_with("e.toml:") && e.contains("sideways"), "{e}");
    }
}
