//! The `[controller.law]` section of an experiment file, its validation and
//! theorem 1's condition (19).
//!
//! ```toml
//! [controller.law]
//! scenario = "human-robot"      # or "robot-human"
//! task_space = "image"          # or "cartesian"
//! n = 4                         # N of (5), (6), (9): even, >= 4
//! k_t = 3.5                     # (5)      human-robot only
//! k_h = 3.5                     # (6)      human-robot only
//! kappa_h = 0.7                 # (6)      human-robot only, 0 < kappa_h < 1
//! n_h = 20                      # order of f_h under (6), human-robot only
//! # k_x = 2.0                   # (9)      robot-human only
//! # entry_margin = 0.1          # robot-human only, 0 <= c < 1: (9) bottoms out at f = -c
//!                               # (potential.rs), so the robot crosses into the circle
//! alpha = 50.0                  # (11)
//! k_s = [2.0, 2.0]              # diag K_s of (13)
//! l_d = [0.5, 0.5, 0.5]         # diag L_d of the update law
//! theta_hat0 = [1.2, 0.2, 0.1]  # initial theta_hat (default: the arm estimate)
//! # theta_min = [0.5, 0.0, 0.0] # optional box theta_hat is projected onto (tracking.rs)
//! # theta_max = [3.0, 0.5, 0.4]
//! pinv_threshold = 0.05         # reference.rs: damping starts below this sigma ratio
//! pinv_damping = 0.05           # reference.rs: damping at a singularity / sigma_max
//! # reference_speed_limit = 2.0 # optional v_max > 0 of alpha g(Delta eps) in (11), task-space
//!                               # units per second (V/s here, m/s in Cartesian); reference.rs
//!
//! # adapt_in = "everywhere"    # or "robot-region": hold theta_hat in the human region
//!                               # and while the force sensor reads a push
//! # handover_s = 0.3            # handover.rs: the robot's drive blends back in over this
//!                               # time after a hand lets go of the handle's enabling switch
//! # yield_s = 0.05              # ... and out over this time when a hand takes it
//!
//! # [controller.law.friction]   # optional: adapt joint friction too (friction.rs)
//! # l_f = [1.0, 1.0, 5.0, 5.0]  # diag L_f for (b_1, b_2, c_1, c_2)
//! # theta_f0 = [0.0, 0.0, 0.0, 0.0]
//! # smoothing_rad_s = 0.01      # v_s of tanh(qdot_r / v_s)
//! # theta_f_max = [2.0, 2.0, 2.0, 2.0]  # optional upper bounds (always >= 0)
//!
//! # [controller.law.camera_adapt] # optional, image space: adapt the camera's k, phi
//!                               # and offset online (camera.rs), from [controller.camera]
//! # l_c = [20.0, 20.0, 5.0, 5.0] # diag L_c for (k cos phi, k sin phi, o_1, o_2)
//! # prediction_gain = 1.0       # k_w on the prediction error x - W theta_c_hat
//! # scale_range = [5.0, 60.0]   # k_min, k_max [V/m] of the projection box
//! # rotation_max_rad = 1.0      # |phi| bound of the box (< pi/2)
//!
//! [controller.law.region]       # f of (4); f_h shares the bounds
//! n_x = 2
//! lower = [-3.0, -3.0]          # x_b where x <= x_d   } fixed bounds, or
//! upper = [3.0, 3.0]            # x_b where x > x_d    }
//! # radius = [0.1, 0.1]         # x_b - x_d, moving with x_d
//!
//! [controller.law.trajectory]
//! kind = "circle"               # or kind = "setpoint", position = [x1, x2]
//! center = [-1.0, 1.0]
//! amplitude = 1.0
//! omega = 0.4
//! ```

use super::adaptive::theorem1_margin;
use super::camera::{CameraAdaptParams, CameraTheta};
use super::friction::{FrictionParams, FrictionTheta};
use super::potential::PotentialGains;
use super::reference::{PinvDamping, SpeedLimit};
use super::region::{Bounds, RegionFn};
use super::trajectory::Trajectory;
use super::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// The scenario, the task space and the region's section are the experiment
/// file's types (srx-arm), shared with the simulated ECU, which reads them
/// (with `n_h` and the trajectory: [`LawGeometry`]) to draw the run.
pub use srx_arm::experiment::law::{LawGeometry, RegionConfig, Scenario, TaskSpace};

fn default_n() -> u32 {
    4
}
fn default_pinv_threshold() -> f64 {
    0.05
}
fn default_pinv_damping() -> f64 {
    0.05
}

fn default_handover_s() -> f64 {
    0.3
}

fn default_yield_s() -> f64 {
    0.05
}

/// `[controller.law]`: everything the law needs besides the arm and camera
/// estimates.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LawConfig {
    /// `scenario`: "human-robot" or "robot-human".
    pub scenario: Scenario,
    /// `task_space`: "image" or "cartesian".
    pub task_space: TaskSpace,
    /// `n`: N of (5), (6), (9); even, >= 4. Default 4.
    #[serde(default = "default_n")]
    pub n: u32,
    /// `k_t` of (5) (human-robot).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_t: Option<f64>,
    /// `k_h` of (6) (human-robot).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_h: Option<f64>,
    /// `kappa_h` of (6) (human-robot), 0 < kappa_h < 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kappa_h: Option<f64>,
    /// `n_h`: the order of f_h (human-robot), even, >= n_x.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n_h: Option<u32>,
    /// `k_x` of (9) (robot-human).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_x: Option<f64>,
    /// `entry_margin`: c of the shifted P_R-H, k_x / N max(0, f + c)^N
    /// (robot-human; 0 <= c < 1; absent: 0, the paper's (9)). For a circle
    /// of radius R the potential bottoms out at the distance R sqrt(1 - c).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub entry_margin: Option<f64>,
    /// `alpha` of (11), > 0.
    pub alpha: f64,
    /// `k_s`: the diagonal of K_s (13), > 0.
    pub k_s: [f64; 2],
    /// `l_d`: the diagonal of L_d (update law), > 0.
    pub l_d: [f64; 3],
    /// `theta_hat0`: the initial estimate of theta_d; default: theta of the
    /// controller's arm estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_hat0: Option<[f64; 3]>,
    /// `theta_min`, `theta_max`: a box theta_hat is projected onto after
    /// each update (a robust-adaptive departure: bounded estimates even where
    /// the model is wrong, e.g. a camera misestimated); absent: unbounded, the
    /// paper's update law. It must contain the true theta for (16) to hold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_min: Option<[f64; 3]>,
    /// See `theta_min`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_max: Option<[f64; 3]>,
    /// `pinv_threshold`: the sigma_min/sigma_max ratio below which J^+ is damped
    /// (0 < t < 1; default 0.05).
    #[serde(default = "default_pinv_threshold")]
    pub pinv_threshold: f64,
    /// `pinv_damping`: the damping at a singularity relative to sigma_max
    /// (> 0; default 0.05).
    #[serde(default = "default_pinv_damping")]
    pub pinv_damping: f64,
    /// `reference_speed_limit`: v_max of the smooth limit on alpha g(Delta eps)
    /// in (11) (see the reference module), in task-space units per second
    /// (m/s Cartesian, V/s image); > 0. Absent: the paper's law exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_speed_limit: Option<f64>,
    /// `adapt_in`: where theta_hat (and theta_f_hat) are updated:
    /// `"everywhere"` (the paper's law, the default) or `"robot-region"`
    /// (held while the end effector is in the human region or out of view).
    #[serde(default)]
    pub adapt_in: AdaptIn,
    /// `handover_s`: after a hand lets go of the handle's enabling switch,
    /// the robot region's drive blends back in over this time \[s\]
    /// (handover.rs; 0: at once). Default 0.3.
    #[serde(default = "default_handover_s")]
    pub handover_s: f64,
    /// `yield_s`: when a hand takes the handle, the robot region's drive
    /// blends out over this time \[s\] (0: at once). Default 0.05.
    #[serde(default = "default_yield_s")]
    pub yield_s: f64,
    /// `friction`: adapt per-joint viscous and Coulomb friction too (the
    /// friction module); absent: the paper's regressor alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<FrictionConfig>,
    /// `camera_adapt`: estimate the camera online (image space; the camera
    /// module); absent: the fixed `[controller.camera]` estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_adapt: Option<CameraAdaptConfig>,
    /// `region`: f of (4).
    pub region: RegionConfig,
    /// `trajectory`: x_d(t).
    pub trajectory: Trajectory,
}

/// `[controller.law] adapt_in`: where the update law runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AdaptIn {
    /// Every cycle the torque is applied (the paper's law).
    #[default]
    Everywhere,
    /// Only in the robot region, and (through the loop's law,
    /// `paper_law::PaperLaw`) only while the force sensor reads less than
    /// 1 N. Where the person touches the arm their force
    /// tau_e drives s, and an update then learns the person instead of the
    /// arm: theta_hat drifts (measured with a person dragging the arm in the
    /// browser for 8 s: theta_hat_3 from 0.2 to 1.03 against a true 0.13, and
    /// 33 N m of feed-forward on joint 2 later). Holding theta_hat there keeps
    /// (16) where tau_e = 0; elsewhere V has the extra term
    /// -s^T Y Delta theta with Delta theta constant, a bounded input of the
    /// kind theorem 1 allows.
    RobotRegion,
}

fn default_friction_smoothing() -> f64 {
    0.01
}

/// `[controller.law.friction]`: the friction columns of the regressor
/// (`controller/src/law/friction.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionConfig {
    /// `l_f`: diag L_f for (b_1, b_2, c_1, c_2), > 0.
    pub l_f: [f64; 4],
    /// `theta_f0`: the initial estimate of (b_1, b_2, c_1, c_2) \[N m s/rad, N m\];
    /// default zeros (nothing known).
    #[serde(default)]
    pub theta_f0: [f64; 4],
    /// `smoothing_rad_s`: v_s of the smooth sign tanh(qdot_r / v_s) \[rad/s\], > 0;
    /// default 0.01.
    #[serde(default = "default_friction_smoothing")]
    pub smoothing_rad_s: f64,
    /// `theta_f_max`: upper bounds of (b_1, b_2, c_1, c_2) theta_f_hat is
    /// projected under (it is always kept >= 0); absent: no upper bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub theta_f_max: Option<[f64; 4]>,
}

fn default_prediction_gain() -> f64 {
    1.0
}

/// `[controller.law.camera_adapt]`: the adaptive image Jacobian
/// (`controller/src/law/camera.rs`), starting from `[controller.camera]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraAdaptConfig {
    /// `l_c`: diag L_c for (k cos phi, k sin phi, o_1, o_2), > 0.
    pub l_c: [f64; 4],
    /// `prediction_gain`: k_w on the prediction error x - W theta_c_hat, >= 0
    /// (0: the velocity term alone, which leaves the offset where it is).
    /// Default 1.
    #[serde(default = "default_prediction_gain")]
    pub prediction_gain: f64,
    /// `scale_range`: k_min, k_max \[V/m\] of the projection box,
    /// 0 < k_min < k_max; it must hold the true k.
    pub scale_range: [f64; 2],
    /// `rotation_max_rad`: |phi| bound of the box, 0 < it < pi/2 \[rad\];
    /// it must hold the true phi.
    pub rotation_max_rad: f64,
}

/// A `[controller.law]` that cannot be used; `key` is the full TOML key.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LawConfigError {
    /// A key the scenario needs is absent.
    #[error("{key} is required for scenario {scenario}: add it to the experiment file")]
    Missing {
        /// The TOML key.
        key: &'static str,
        /// The scenario's name.
        scenario: &'static str,
    },
    /// A key the scenario does not use is present (likely a mix-up).
    #[error("{key} is not used by scenario {scenario}: remove it or change the scenario")]
    NotUsed {
        /// The TOML key.
        key: &'static str,
        /// The scenario's name.
        scenario: &'static str,
    },
    /// A value out of range.
    #[error("{key}: {reason}")]
    Invalid {
        /// The TOML key.
        key: &'static str,
        /// What is wrong and what is expected.
        reason: String,
    },
}

fn invalid(key: &'static str, reason: impl Into<String>) -> LawConfigError {
    LawConfigError::Invalid {
        key,
        reason: reason.into(),
    }
}

/// A configuration that works but that the theory does not cover; the caller
/// logs it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LawWarning {
    /// Theorem 1's condition (19), 2 lambda_min(K_s) - 1 > 0, does not hold.
    #[error(
        "{key}: 2 lambda_min(K_s) - 1 = {margin} <= 0, so theorem 1 (19) does not hold: \
         the sliding vector is not guaranteed bounded under a bounded human torque; \
         raise both entries above 0.5"
    )]
    Theorem1 {
        /// The TOML key (`controller.law.k_s`).
        key: &'static str,
        /// 2 lambda_min(K_s) - 1.
        margin: f64,
    },
}

/// The law's parameters, checked and in the types the arithmetic uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawParams {
    /// The scenario.
    pub scenario: Scenario,
    /// The task space.
    pub task_space: TaskSpace,
    /// The potential (7) or (9) with its gains.
    pub gains: PotentialGains,
    /// f of (4).
    pub region: RegionFn,
    /// f_h (under (6)); equal to `region` for robot-human, where it is unused.
    pub region_h: RegionFn,
    /// alpha of (11).
    pub alpha: f64,
    /// diag K_s.
    pub k_s: Vec2,
    /// diag L_d.
    pub l_d: Vec3,
    /// theta_hat(0), if given.
    pub theta_hat0: Option<Vec3>,
    /// The box theta_hat is projected onto (`None`: unbounded).
    pub theta_min: Option<Vec3>,
    /// See `theta_min`.
    pub theta_max: Option<Vec3>,
    /// The pseudo-inverse's damping.
    pub pinv: PinvDamping,
    /// The optional reference-speed limit (`None`: the paper's (11)).
    pub speed_limit: Option<SpeedLimit>,
    /// x_d(t).
    pub trajectory: Trajectory,
    /// Friction adaptation (`None`: off).
    pub friction: Option<FrictionParams>,
    /// The adaptive image Jacobian (`None`: the fixed camera estimate).
    pub camera_adapt: Option<CameraAdaptParams>,
    /// Where the update law runs.
    pub adapt_in: AdaptIn,
    /// The hand-over's blend times back in and out \[s\] (handover.rs).
    pub handover_s: f64,
    /// See `handover_s`.
    pub yield_s: f64,
}

fn positive(key: &'static str, v: f64) -> Result<f64, LawConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, format!("must be a finite number > 0, got {v}")))
    }
}

fn finite2(key: &'static str, v: [f64; 2]) -> Result<Vec2, LawConfigError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vec2::new(v[0], v[1]))
    } else {
        Err(invalid(key, "must be finite numbers"))
    }
}

fn even_order(key: &'static str, v: u32, min: u32) -> Result<i32, LawConfigError> {
    if v % 2 == 0 && v >= min && v <= 64 {
        Ok(v as i32)
    } else {
        Err(invalid(
            key,
            format!("must be an even integer from {min} to 64, got {v}"),
        ))
    }
}

impl LawConfig {
    /// Check every value and return the parameters the law uses.
    pub fn validate(&self) -> Result<LawParams, LawConfigError> {
        let n = even_order("controller.law.n", self.n, 4)?;
        let scen = self.scenario.name();
        let need = |key: &'static str, v: Option<f64>| v.ok_or(LawConfigError::Missing { key, scenario: scen });
        let unused = |key: &'static str, present: bool| {
            if present {
                Err(LawConfigError::NotUsed { key, scenario: scen })
            } else {
                Ok(())
            }
        };
        let n_x = even_order("controller.law.region.n_x", self.region.n_x, 2)?;
        let bounds = self.bounds()?;
        let region = RegionFn { order: n_x, bounds };
        let (gains, region_h) = match self.scenario {
            Scenario::HumanRobot => {
                unused("controller.law.k_x", self.k_x.is_some())?;
                unused("controller.law.entry_margin", self.entry_margin.is_some())?;
                let k_t = positive("controller.law.k_t", need("controller.law.k_t", self.k_t)?)?;
                let k_h = positive("controller.law.k_h", need("controller.law.k_h", self.k_h)?)?;
                let kappa_h = need("controller.law.kappa_h", self.kappa_h)?;
                if !(kappa_h > 0.0 && kappa_h < 1.0) {
                    return Err(invalid(
                        "controller.law.kappa_h",
                        format!("must be strictly between 0 and 1, got {kappa_h}"),
                    ));
                }
                let n_h = self.n_h.ok_or(LawConfigError::Missing {
                    key: "controller.law.n_h",
                    scenario: scen,
                })?;
                let n_h = even_order("controller.law.n_h", n_h, 2)?;
                if n_h < n_x {
                    return Err(invalid(
                        "controller.law.n_h",
                        format!("must be >= region.n_x = {n_x} (f_h is the high-order region), got {n_h}"),
                    ));
                }
                (
                    PotentialGains::HumanRobot {
                        k_t,
                        k_h,
                        kappa_h,
                        n_h,
                        n,
                    },
                    RegionFn { order: n_h, bounds },
                )
            }
            Scenario::RobotHuman => {
                unused("controller.law.k_t", self.k_t.is_some())?;
                unused("controller.law.k_h", self.k_h.is_some())?;
                unused("controller.law.kappa_h", self.kappa_h.is_some())?;
                unused("controller.law.n_h", self.n_h.is_some())?;
                let k_x = positive("controller.law.k_x", need("controller.law.k_x", self.k_x)?)?;
                let margin = self.entry_margin.unwrap_or(0.0);
                if !(margin.is_finite() && (0.0..1.0).contains(&margin)) {
                    return Err(invalid(
                        "controller.law.entry_margin",
                        format!("must be a number from 0 up to (not including) 1, got {margin}"),
                    ));
                }
                (PotentialGains::RobotHuman { k_x, n, margin }, region)
            }
        };
        let alpha = positive("controller.law.alpha", self.alpha)?;
        let k_s = Vec2::new(
            positive("controller.law.k_s", self.k_s[0])?,
            positive("controller.law.k_s", self.k_s[1])?,
        );
        let mut l_d = Vec3::zeros();
        for i in 0..3 {
            l_d[i] = positive("controller.law.l_d", self.l_d[i])?;
        }
        let theta_hat0 = match self.theta_hat0 {
            Some(t) if t.iter().all(|v| v.is_finite()) => Some(Vec3::new(t[0], t[1], t[2])),
            Some(_) => return Err(invalid("controller.law.theta_hat0", "must be finite numbers")),
            None => None,
        };
        let bound = |key: &'static str, v: Option<[f64; 3]>| match v {
            Some(t) if t.iter().all(|x| x.is_finite()) => Ok(Some(Vec3::new(t[0], t[1], t[2]))),
            Some(_) => Err(invalid(key, "must be finite numbers")),
            None => Ok(None),
        };
        let theta_min = bound("controller.law.theta_min", self.theta_min)?;
        let theta_max = bound("controller.law.theta_max", self.theta_max)?;
        if let (Some(lo), Some(hi)) = (theta_min, theta_max)
            && (0..3).any(|i| lo[i] >= hi[i])
        {
            return Err(invalid(
                "controller.law.theta_max",
                "must be above controller.law.theta_min in every entry",
            ));
        }
        if let Some(t0) = theta_hat0
            && (0..3).any(|i| theta_min.is_some_and(|lo| t0[i] < lo[i]) || theta_max.is_some_and(|hi| t0[i] > hi[i]))
        {
            return Err(invalid(
                "controller.law.theta_hat0",
                "must lie within controller.law.theta_min .. theta_max",
            ));
        }
        if !(self.pinv_threshold > 0.0 && self.pinv_threshold < 1.0) {
            return Err(invalid(
                "controller.law.pinv_threshold",
                format!("must be strictly between 0 and 1, got {}", self.pinv_threshold),
            ));
        }
        let pinv_damping = positive("controller.law.pinv_damping", self.pinv_damping)?;
        for (key, v) in [
            ("controller.law.handover_s", self.handover_s),
            ("controller.law.yield_s", self.yield_s),
        ] {
            if !(v.is_finite() && (0.0..=5.0).contains(&v)) {
                return Err(invalid(key, format!("must be a time from 0 to 5 s, got {v}")));
            }
        }
        let speed_limit = match self.reference_speed_limit {
            Some(v) => Some(SpeedLimit {
                v_max: positive("controller.law.reference_speed_limit", v)?,
            }),
            None => None,
        };
        let friction = match &self.friction {
            Some(f) => {
                let mut l_f = FrictionTheta::zeros();
                let mut theta_f0 = FrictionTheta::zeros();
                for i in 0..4 {
                    l_f[i] = positive("controller.law.friction.l_f", f.l_f[i])?;
                    if !f.theta_f0[i].is_finite() {
                        return Err(invalid("controller.law.friction.theta_f0", "must be finite numbers"));
                    }
                    theta_f0[i] = f.theta_f0[i];
                }
                let vs = positive("controller.law.friction.smoothing_rad_s", f.smoothing_rad_s)?;
                let theta_f_max = match f.theta_f_max {
                    Some(m) => {
                        let mut v = FrictionTheta::zeros();
                        for i in 0..4 {
                            v[i] = positive("controller.law.friction.theta_f_max", m[i])?;
                            if theta_f0[i] > v[i] {
                                return Err(invalid(
                                    "controller.law.friction.theta_f0",
                                    "must not exceed controller.law.friction.theta_f_max",
                                ));
                            }
                        }
                        Some(v)
                    }
                    None => None,
                };
                Some(FrictionParams {
                    l_f,
                    theta_f0,
                    inv_vs: 1.0 / vs,
                    theta_f_max,
                })
            }
            None => None,
        };
        let camera_adapt = match &self.camera_adapt {
            Some(c) => Some(self.camera_adapt_params(c)?),
            None => None,
        };
        self.check_trajectory(&bounds)?;
        Ok(LawParams {
            scenario: self.scenario,
            task_space: self.task_space,
            gains,
            region,
            region_h,
            alpha,
            k_s,
            l_d,
            theta_hat0,
            theta_min,
            theta_max,
            pinv: PinvDamping {
                threshold: self.pinv_threshold,
                damping: pinv_damping,
            },
            speed_limit,
            trajectory: self.trajectory,
            friction,
            camera_adapt,
            adapt_in: self.adapt_in,
            handover_s: self.handover_s,
            yield_s: self.yield_s,
        })
    }

    /// Configurations that work but that the theory does not cover (today:
    /// theorem 1's condition (19)). Call after a successful [`validate`](Self::validate).
    pub fn warnings(&self) -> Vec<LawWarning> {
        let margin = theorem1_margin(&Vec2::new(self.k_s[0], self.k_s[1]));
        if margin <= 0.0 {
            vec![LawWarning::Theorem1 {
                key: "controller.law.k_s",
                margin,
            }]
        } else {
            Vec::new()
        }
    }

    /// The keys of this section that the simulated ECU reads too, to draw
    /// the run ([`LawGeometry`]): the same values, from the same file.
    pub fn geometry(&self) -> LawGeometry {
        LawGeometry {
            scenario: self.scenario,
            task_space: self.task_space,
            n_h: self.n_h,
            region: self.region.clone(),
            trajectory: self.trajectory,
        }
    }

    fn camera_adapt_params(&self, c: &CameraAdaptConfig) -> Result<CameraAdaptParams, LawConfigError> {
        if self.task_space != TaskSpace::Image {
            return Err(invalid(
                "controller.law.camera_adapt",
                "adapts the image Jacobian: it needs task_space = \"image\"",
            ));
        }
        let mut l_c = CameraTheta::zeros();
        for i in 0..4 {
            l_c[i] = positive("controller.law.camera_adapt.l_c", c.l_c[i])?;
        }
        let k_w = c.prediction_gain;
        if !(k_w.is_finite() && k_w >= 0.0) {
            return Err(invalid(
                "controller.law.camera_adapt.prediction_gain",
                format!("must be a finite number >= 0, got {k_w}"),
            ));
        }
        let [k_min, k_max] = c.scale_range;
        if !(k_min.is_finite() && k_max.is_finite() && k_min > 0.0 && k_min < k_max) {
            return Err(invalid(
                "controller.law.camera_adapt.scale_range",
                format!("must be [k_min, k_max] with 0 < k_min < k_max, got [{k_min}, {k_max}]"),
            ));
        }
        let phi_max = c.rotation_max_rad;
        if !(phi_max.is_finite() && phi_max > 0.0 && phi_max < std::f64::consts::FRAC_PI_2) {
            return Err(invalid(
                "controller.law.camera_adapt.rotation_max_rad",
                format!("must be between 0 and pi/2 (exclusive), got {phi_max}"),
            ));
        }
        Ok(CameraAdaptParams::with_box(l_c, k_w, k_min, k_max, phi_max))
    }

    fn bounds(&self) -> Result<Bounds, LawConfigError> {
        match (self.region.lower, self.region.upper, self.region.radius) {
            (Some(lo), Some(up), None) => {
                let lower = finite2("controller.law.region.lower", lo)?;
                let upper = finite2("controller.law.region.upper", up)?;
                if lower[0] >= upper[0] || lower[1] >= upper[1] {
                    return Err(invalid(
                        "controller.law.region.lower",
                        "must be below controller.law.region.upper on both axes",
                    ));
                }
                Ok(Bounds::Absolute { lower, upper })
            }
            (None, None, Some(r)) => {
                let radius = finite2("controller.law.region.radius", r)?;
                if radius.iter().any(|v| *v <= 0.0) {
                    return Err(invalid("controller.law.region.radius", "must be > 0 on both axes"));
                }
                Ok(Bounds::Relative { radius })
            }
            (None, None, None) => Err(invalid(
                "controller.law.region",
                "needs either lower and upper (fixed bounds) or radius (bounds moving with x_d)",
            )),
            _ => Err(invalid(
                "controller.law.region",
                "give either both lower and upper, or radius alone",
            )),
        }
    }

    fn check_trajectory(&self, bounds: &Bounds) -> Result<(), LawConfigError> {
        let ok = match self.trajectory {
            Trajectory::Setpoint { position } => position.iter().all(|v| v.is_finite()),
            Trajectory::Circle {
                center,
                amplitude,
                omega,
            } => center.iter().all(|v| v.is_finite()) && amplitude.is_finite() && omega.is_finite(),
        };
        if !ok {
            return Err(invalid("controller.law.trajectory", "must hold finite numbers"));
        }
        if let Bounds::Absolute { lower, upper } = bounds {
            let (lo, hi) = self.trajectory.extent();
            if (0..2).any(|i| lo[i] <= lower[i] || hi[i] >= upper[i]) {
                return Err(invalid(
                    "controller.law.trajectory",
                    format!(
                        "x_d must stay strictly inside region.lower..region.upper (x_b - x_d divides \
                         in (4) and (11)); it spans {lo:?}..{hi:?}",
                        lo = [lo[0], lo[1]],
                        hi = [hi[0], hi[1]]
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::ControllerConfig;
    use srx_arm::experiment::law::LawGeometry;
    use std::path::{Path, PathBuf};

    fn shipped_experiments() -> Vec<PathBuf> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments");
        let mut files = Vec::new();
        let mut dirs = vec![root];
        while let Some(d) = dirs.pop() {
            for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
                let p = e.expect("a directory entry").path();
                if p.is_dir() {
                    dirs.push(p);
                } else if p.extension().is_some_and(|x| x == "toml") {
                    files.push(p);
                }
            }
        }
        files
    }

    /// The simulated ECU's page draws the law from `LawGeometry`: for every
    /// shipped experiment it reads what the law itself runs with.
    #[test]
    fn the_simulators_reading_of_the_law_is_the_laws_own() {
        let files = shipped_experiments();
        assert!(files.len() >= 4, "{files:?}");
        for f in files {
            let text = std::fs::read_to_string(&f).expect("readable");
            let ctl = ControllerConfig::parse(&text, &f).unwrap_or_else(|e| panic!("{e}"));
            let law = ctl.controller.law.as_ref().expect("a shipped experiment has a law");
            let seen = LawGeometry::parse(&text, &f).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(seen.as_ref(), Some(&law.geometry()), "{}", f.display());
        }
    }
}
