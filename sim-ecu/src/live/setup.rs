//! What the page draws that does not change during a run ([`LiveSetup`],
//! sent once as the `setup` message), and the simulated ECU's estimate of
//! where the law is ([`LiveSetup::region_of`]) for a controller that runs in
//! another process. The law's part is `[controller.law]` as the controller
//! reads it ([`SimConfig::law`](crate::SimConfig::law)).

use super::view::{LiveRegion, PlantView};
use crate::config::SimConfig;
use serde::Serialize;
use srx_arm::experiment::law::{Scenario, TaskSpace};
use srx_arm::trajectory::Trajectory;

/// The law's region as the experiment file describes it, for display and for
/// the simulated ECU's own estimate of the region when the controller runs in
/// another process.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "bounds", rename_all = "lowercase")]
pub enum RegionShape {
    /// x_b fixed in task space, by the side of x_d.
    Absolute {
        /// x_b where x_i <= x_di.
        lower: [f64; 2],
        /// x_b where x_i > x_di.
        upper: [f64; 2],
        /// Order of f (4).
        n_x: u32,
        /// Order of f_h (6), the high-order reference region (human-robot scenario).
        #[serde(skip_serializing_if = "Option::is_none")]
        n_h: Option<u32>,
    },
    /// x_b - x_d fixed: the region moves with x_d.
    Relative {
        /// Half-widths \[task units\].
        radius: [f64; 2],
        /// Order of f (4).
        n_x: u32,
    },
}

/// The page's view of the desired trajectory: the law's fields, plus the
/// circle's `radius` and `period_s` that the page draws with.
fn serialize_trajectory<S: serde::Serializer>(tr: &Option<Trajectory>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let Some(tr) = tr else {
        return s.serialize_none();
    };
    let mut m = s.serialize_map(None)?;
    match *tr {
        Trajectory::Setpoint { position } => {
            m.serialize_entry("kind", "setpoint")?;
            m.serialize_entry("position", &position)?;
        }
        Trajectory::Circle {
            center,
            amplitude,
            omega,
        } => {
            m.serialize_entry("kind", "circle")?;
            m.serialize_entry("center", &center)?;
            m.serialize_entry("radius", &amplitude)?;
            m.serialize_entry("omega", &omega)?;
            let period = if omega != 0.0 {
                std::f64::consts::TAU / omega.abs()
            } else {
                0.0
            };
            m.serialize_entry("period_s", &period)?;
        }
    }
    m.end()
}

/// The camera as the page maps it: x_I = k R(phi) r + offset.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LiveCamera {
    /// \[V/m\].
    pub k: f64,
    /// \[rad\].
    pub phi: f64,
    /// \[V\].
    pub offset: [f64; 2],
}

/// What the page needs to draw the run: static for the run. Built from the
/// experiment file ([`LiveSetup::from_config`]); the law's keys are the
/// controller's, read for display only (the simulated ECU does not run the law).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LiveSetup {
    /// Always `"setup"`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The experiment's name.
    pub experiment: String,
    /// `"human-robot"` or `"robot-human"`; absent where the file has no law.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario: Option<Scenario>,
    /// `"image"` or `"cartesian"`; absent where the file has no law.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub task_space: Option<TaskSpace>,
    /// \[s\].
    pub duration_s: f64,
    /// \[Hz\].
    pub rate_hz: f64,
    /// Link 1 \[m\].
    pub l1: f64,
    /// Link 2 \[m\].
    pub l2: f64,
    /// The true camera.
    pub camera: LiveCamera,
    /// The field of view in image space, per axis (lower, upper) \[V\].
    pub fov_v: [[f64; 2]; 2],
    /// The law's region, if the file describes one this page can draw.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub region: Option<RegionShape>,
    /// The desired trajectory, if the file gives one the law would take.
    #[serde(skip_serializing_if = "Option::is_none", serialize_with = "serialize_trajectory")]
    pub trajectory: Option<Trajectory>,
    /// The person's force limit \[N\].
    pub force_max_n: f64,
    /// Where the simulated person would guide the arm \[m\] (robot-human).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_m: Option<[f64; 2]>,
}

impl LiveSetup {
    /// The setup of `cfg`'s experiment. The law's part (scenario, task space,
    /// region, trajectory) is `[controller.law]` as the controller reads it
    /// ([`SimConfig::law`]); a file without a law draws none.
    pub fn from_config(cfg: &SimConfig) -> LiveSetup {
        let law = cfg.law();
        let scenario = law.map(|l| l.scenario);
        let region = law.and_then(|l| {
            let r = &l.region;
            let n_x = r.n_x;
            if let Some(radius) = r.radius {
                Some(RegionShape::Relative { radius, n_x })
            } else {
                Some(RegionShape::Absolute {
                    lower: r.lower?,
                    upper: r.upper?,
                    n_x,
                    n_h: if l.scenario == Scenario::HumanRobot {
                        l.n_h
                    } else {
                        None
                    },
                })
            }
        });
        let c = &cfg.camera;
        LiveSetup {
            kind: "setup",
            experiment: cfg.experiment.name.clone(),
            scenario,
            task_space: law.map(|l| l.task_space),
            duration_s: cfg.experiment.duration_s,
            rate_hz: cfg.experiment.rate_hz,
            l1: cfg.plant.arm.l1,
            l2: cfg.plant.arm.l2,
            camera: LiveCamera {
                k: c.k_v_per_m,
                phi: c.phi_rad,
                offset: c.offset_v,
            },
            fov_v: [
                [c.centre_v[0] - c.fov_half_v[0], c.centre_v[0] + c.fov_half_v[0]],
                [c.centre_v[1] - c.fov_half_v[1], c.centre_v[1] + c.fov_half_v[1]],
            ],
            region,
            trajectory: law.map(|l| l.trajectory),
            force_max_n: cfg.person.force_max_n,
            target_m: (scenario == Some(Scenario::RobotHuman)).then_some(cfg.person.target_m),
        }
    }

    /// The region function f(x) of (4) at `x` around `x_d`, of order `n`:
    /// sum_i ((x_i - x_di) / D_i)^n - 1.
    fn f(&self, x: [f64; 2], x_d: [f64; 2], n: u32) -> Option<f64> {
        let region = self.region?;
        let mut f = -1.0;
        for i in 0..2 {
            let d = match region {
                RegionShape::Absolute { lower, upper, .. } => {
                    if x[i] <= x_d[i] {
                        lower[i] - x_d[i]
                    } else {
                        upper[i] - x_d[i]
                    }
                }
                RegionShape::Relative { radius, .. } => radius[i],
            };
            if d.abs() < 1e-12 {
                return None;
            }
            f += ((x[i] - x_d[i]) / d).powi(n as i32);
        }
        Some(f)
    }

    /// The simulated ECU's estimate of where the law is, from what it knows
    /// (the true position, and the law's region from the file), and x_d: for
    /// the page when the controller runs in another process. The law itself
    /// decides from its own (noisy, estimated) x; near a boundary the two may
    /// differ for a moment.
    pub fn region_of(&self, p: &PlantView) -> (LiveRegion, [f64; 2], [f64; 2]) {
        let x_d = self.trajectory.map(|tr| {
            let x = tr.at(p.t).x;
            [x[0], x[1]]
        });
        let x_d = x_d.unwrap_or([0.0; 2]);
        let image = self.task_space == Some(TaskSpace::Image);
        if image && !p.x_valid {
            return (LiveRegion::NoView, x_d, [0.0; 2]);
        }
        let x = if image { p.x_image } else { p.r };
        let err = [x[0] - x_d[0], x[1] - x_d[1]];
        let (n_x, n_h) = match self.region {
            Some(RegionShape::Absolute { n_x, n_h, .. }) => (n_x, n_h),
            Some(RegionShape::Relative { n_x, .. }) => (n_x, None),
            None => return (LiveRegion::NoView, x_d, err),
        };
        let region = if self.scenario == Some(Scenario::RobotHuman) {
            match self.f(x, x_d, n_x) {
                Some(f) if f > 0.0 => LiveRegion::Robot,
                Some(_) => LiveRegion::Human,
                None => LiveRegion::NoView,
            }
        } else {
            match self.f(x, x_d, n_h.unwrap_or(n_x)) {
                Some(f) if f > 0.0 => LiveRegion::Human,
                Some(_) => LiveRegion::Robot,
                None => LiveRegion::NoView,
            }
        };
        (region, x_d, err)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn shipped(name: &str) -> SimConfig {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments").join(name);
        SimConfig::load(&file).unwrap_or_else(|e| panic!("{e}"))
    }

    fn json(setup: &LiveSetup) -> serde_json::Value {
        serde_json::to_value(setup).expect("the setup serialises")
    }

    #[test]
    fn the_setup_draws_the_law_the_file_gives() {
        let vt = LiveSetup::from_config(&shipped("visual-tracking.toml"));
        assert_eq!(
            (vt.scenario, vt.task_space),
            (Some(Scenario::HumanRobot), Some(TaskSpace::Image))
        );
        let law = shipped("visual-tracking.toml").law().cloned().expect("a law");
        match vt.region {
            Some(RegionShape::Absolute { n_x, n_h, .. }) => assert_eq!((n_x, n_h), (law.region.n_x, law.n_h)),
            other => panic!("{other:?}"),
        }
        let v = json(&vt);
        assert_eq!(
            (v["scenario"].as_str(), v["task_space"].as_str()),
            (Some("human-robot"), Some("image"))
        );
        assert_eq!(v["region"]["bounds"], "absolute");
        assert_eq!(v["trajectory"]["kind"], "circle");
        assert!(v["trajectory"]["period_s"].as_f64().is_some_and(|p| p > 0.0), "{v}");
        assert!(v.get("target_m").is_none());

        let sp = LiveSetup::from_config(&shipped("setpoint.toml"));
        let v = json(&sp);
        assert_eq!(v["scenario"], "robot-human");
        assert_eq!(v["region"]["bounds"], "relative");
        assert_eq!(v["trajectory"]["kind"], "setpoint");
        assert!(v["target_m"].is_array(), "{v}");
    }

    #[test]
    fn a_file_without_a_law_draws_no_law_and_estimates_no_region() {
        let mut cfg = SimConfig::with_experiment(shipped("setpoint.toml").experiment);
        cfg.person.target_m = [0.1, 0.2];
        let setup = LiveSetup::from_config(&cfg);
        let v = json(&setup);
        for key in ["scenario", "task_space", "region", "trajectory", "target_m"] {
            assert!(v.get(key).is_none(), "{key}: {v}");
        }
        let (region, _, _) = setup.region_of(&PlantView {
            x_valid: true,
            ..PlantView::default()
        });
        assert_eq!(region, LiveRegion::NoView);
    }
}
