//! The stateful controller: holds theta_hat and does one step of (11), (13)
//! and the update law per control period.
//!
//! Per step: x_d from the trajectory; x from the PSD (image space) or r(q)
//! (Cartesian); J = J_I J_r (2) or J_r (1); x_dot = J qdot; the region
//! functions and the region error (8)/(10); x_dot_a; qdot_r (11) and its
//! analytic derivative (with the optional reference-speed limit, alpha
//! Delta eps in (11) becomes alpha g(Delta eps), see the reference module;
//! tau (13) keeps -J^T Delta eps); s; Y_d; tau (13); theta_hat_dot; then
//! theta_hat is advanced by forward Euler over dt.
//!
//! ## No spot: no x
//!
//! In image space with no valid PSD spot there is no x. Then the region
//! error is zero, and x_dot_a is taken as zero too (there is no x to form
//! (x_b - x)/(x_b - x_d), and a feed-forward velocity without position
//! feedback would drive the arm blind). So qdot_r = 0, qddot_r = 0, s = qdot,
//! Y_d = Y_d(q, qdot, 0, 0) = 0 and tau = -K_s qdot: pure damping, passive
//! (s^T tau <= 0), and theta_hat does not move. When the spot reappears,
//! qdot_r jumps to its value at that x (the paper's law has the same jump at
//! the edge of the field of view in its x_dot_a term).

use super::adaptive::{kinetic_term_at, lyapunov, parameter_term, sliding, theta_hat_dot, torque_terms};
use super::camera::{self, CameraTheta};
use super::config::{AdaptIn, LawConfig, LawConfigError, LawParams, LawWarning, Scenario, TaskSpace};
use super::friction::{self, FrictionTheta};
use super::handover::Blend;
use super::reference::{feedback, qddot_r, qdot_r};
use super::region::RegionGeometry;
use super::trajectory::Desired;
use super::{Mat2, Vec2, Vec3};
use srx_arm::model::{ArmParams, Camera, Kinematics, regressor_at};

/// Which region the end effector is in (recorded as is: `record::Region`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum ActiveRegion {
    /// The human region: region error zero by construction
    /// (H-R: f_h > 0; R-H: f <= 0).
    #[default]
    Human,
    /// The robot region (H-R: f_h <= 0; R-H: f > 0).
    Robot,
    /// Image space and the PSD sees no spot: no x, robot passive.
    NoView,
}

impl ActiveRegion {
    /// Short name for records (`"human"`, `"robot"`, `"no_view"`).
    pub fn name(self) -> &'static str {
        match self {
            ActiveRegion::Human => "human",
            ActiveRegion::Robot => "robot",
            ActiveRegion::NoView => "no_view",
        }
    }
}

/// One period's measurements.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawInput {
    /// Experiment time t \[s\] (the trajectory's clock).
    pub t: f64,
    /// Joint angles q \[rad\].
    pub q: Vec2,
    /// Joint velocities qdot [rad/s].
    pub qdot: Vec2,
    /// The PSD spot x_I \[V\], `None` when not seen. Ignored in Cartesian space.
    pub psd: Option<Vec2>,
}

/// Everything one step computed (what a recorder wants).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawOutput {
    /// Task-space position x (`None`: no spot in image space).
    pub x: Option<Vec2>,
    /// x_dot = J qdot (2) (zero with no x).
    pub xdot: Vec2,
    /// Desired x_d, xdot_d, xddot_d.
    pub desired: Desired,
    /// f(x) of (4) (`None` with no x).
    pub f: Option<f64>,
    /// f_h(x) under (6) (`None` with no x or in scenario robot-human).
    pub f_h: Option<f64>,
    /// The region the end effector is in.
    pub region: ActiveRegion,
    /// P(x): (7) or (9) (zero with no x).
    pub potential: f64,
    /// The region error Delta eps, (8) or (10).
    pub eps: Vec2,
    /// Its time derivative.
    pub eps_dot: Vec2,
    /// The reference vector x_dot_a (under (11)).
    pub xdot_a: Vec2,
    /// The reference velocity qdot_r (11).
    pub qdot_r: Vec2,
    /// Its time derivative qddot_r.
    pub qddot_r: Vec2,
    /// 1 / rho(Delta eps) of the reference-speed limit, in (0, 1]: the factor
    /// on alpha Delta eps in qdot_r (1 without a limit or where it is inactive).
    pub speed_scale: f64,
    /// The sliding vector s = qdot - qdot_r.
    pub s: Vec2,
    /// The torque tau of (13) [N m].
    pub tau: Vec2,
    /// Its three terms: -J^T Delta eps, -K_s s, Y theta_hat [N m]
    /// ([`torque_terms`]; with friction adaptation the third includes
    /// `friction_tau`); `tau` is their sum.
    pub tau_terms: [Vec2; 3],
    /// Y_f(qdot_r) theta_f_hat, the friction compensation [N m] (zero without
    /// `[controller.law.friction]`).
    pub friction_tau: Vec2,
    /// theta_f_hat used for it (before this step's update).
    pub theta_f_hat: FrictionTheta,
    /// theta_f_hat_dot = -L_f Y_f^T s.
    pub theta_f_hat_dot: FrictionTheta,
    /// theta_c_hat = (k cos phi, k sin phi, o_1, o_2), the camera estimate
    /// J_I is formed with (before this step's update; the fixed estimate's
    /// without `[controller.law.camera_adapt]`).
    pub camera_hat: CameraTheta,
    /// theta_c_hat_dot of the camera module's update law (zero without
    /// adaptation or without a spot).
    pub camera_hat_dot: CameraTheta,
    /// theta_hat used for tau (before this step's update).
    pub theta_hat: Vec3,
    /// theta_hat_dot = -L_d Y_d^T s.
    pub theta_hat_dot: Vec3,
    /// lambda^2 of the damped pseudo-inverse (0 away from singularity).
    pub pinv_lambda2: f64,
    /// sigma_min / sigma_max of J.
    pub sigma_ratio: f64,
    /// 1/2 s^T M(q; theta_hat) s: the kinetic term of (15) with the estimate.
    pub kinetic_hat: f64,
}

impl LawOutput {
    /// The part of V (15) computable without the true parameters:
    /// 1/2 s^T M(theta_hat) s + P(x).
    pub fn v_known(&self) -> f64 {
        self.kinetic_hat + self.potential
    }
}

/// The law with its state theta_hat.
#[derive(Clone, Debug)]
pub struct TrackingLaw {
    params: LawParams,
    kin: Kinematics,
    camera: Camera,
    /// J_I of the fixed camera estimate (image space), computed once, not per
    /// step; with `camera_adapt` J_I follows `camera_hat` instead.
    camera_jacobian: Mat2,
    theta_hat: Vec3,
    /// The friction estimate (zeros and unused without `[controller.law.friction]`).
    theta_f_hat: FrictionTheta,
    /// The camera estimate theta_c_hat (the fixed one's without adaptation).
    camera_hat: CameraTheta,
    warnings: Vec<LawWarning>,
}

impl TrackingLaw {
    /// A controller from the `[controller.law]` section and the controller's
    /// estimates of the arm (kinematics; theta_hat(0) unless the config gives
    /// `theta_hat0`) and of the camera (J_I in image space).
    pub fn new(cfg: &LawConfig, arm: &ArmParams, camera: &Camera) -> Result<Self, LawConfigError> {
        let params = cfg.validate()?;
        for (key, v) in [("arm.l1", arm.l1), ("arm.l2", arm.l2)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LawConfigError::Invalid {
                    key,
                    reason: format!("link length must be > 0, got {v}"),
                });
            }
        }
        if params.task_space == TaskSpace::Image && !(camera.k.is_finite() && camera.k > 0.0) {
            return Err(LawConfigError::Invalid {
                key: "camera.k",
                reason: format!("the camera scale must be > 0 in image space, got {}", camera.k),
            });
        }
        Ok(TrackingLaw {
            theta_hat: params.theta_hat0.unwrap_or_else(|| arm.theta()),
            theta_f_hat: params.friction.map(|f| f.theta_f0).unwrap_or_else(FrictionTheta::zeros),
            params,
            kin: arm.kinematics(),
            camera_jacobian: camera.jacobian(),
            camera: *camera,
            camera_hat: camera::theta_of(camera),
            warnings: cfg.warnings(),
        })
    }

    /// Warnings found at configuration time (theorem 1's (19)); log them.
    pub fn warnings(&self) -> &[LawWarning] {
        &self.warnings
    }

    /// The validated parameters.
    pub fn params(&self) -> &LawParams {
        &self.params
    }

    /// The current estimate theta_hat.
    pub fn theta_hat(&self) -> Vec3 {
        self.theta_hat
    }

    /// The current friction estimate theta_f_hat = (b_1, b_2, c_1, c_2)
    /// (zeros without friction adaptation).
    pub fn theta_f_hat(&self) -> FrictionTheta {
        self.theta_f_hat
    }

    /// The camera estimate the law runs with now (the adapted one with
    /// `[controller.law.camera_adapt]`, else the fixed `[controller.camera]`).
    pub fn camera_estimate(&self) -> Camera {
        match self.params.camera_adapt {
            Some(_) => camera::camera_of(&self.camera_hat),
            None => self.camera,
        }
    }

    /// The image Jacobian J_I of (2) the law uses now.
    fn image_jacobian(&self) -> Mat2 {
        match self.params.camera_adapt {
            Some(_) => camera::image_jacobian(&self.camera_hat),
            None => self.camera_jacobian,
        }
    }

    /// Replace theta_hat (e.g. to restart adaptation).
    pub fn set_theta_hat(&mut self, theta_hat: Vec3) {
        self.theta_hat = theta_hat;
    }

    /// The task-space Jacobian J(q): J_I J_r (2) or J_r (1).
    pub fn jacobian(&self, q: &Vec2) -> Mat2 {
        match self.params.task_space {
            TaskSpace::Image => self.image_jacobian() * self.kin.jacobian(q),
            TaskSpace::Cartesian => self.kin.jacobian(q),
        }
    }

    /// One control period: evaluate the law with the held theta_hat, then
    /// theta_hat += dt theta_hat_dot (forward Euler). A non-positive or
    /// non-finite dt, or a non-finite theta_hat_dot (bad input), leaves
    /// theta_hat unchanged. Allocates nothing.
    pub fn step(&mut self, input: &LawInput, dt: f64) -> LawOutput {
        self.step_blended(input, Blend::ROBOT, dt)
    }

    /// [`step`](Self::step) with the robot region's potential scaled by the
    /// hand-over's beta ([`super::handover`]: a hand on the handle).
    pub fn step_blended(&mut self, input: &LawInput, blend: Blend, dt: f64) -> LawOutput {
        let out = self.evaluate_blended(&self.theta_hat, input, blend);
        let adapt = dt.is_finite()
            && dt > 0.0
            && match self.params.adapt_in {
                AdaptIn::Everywhere => true,
                AdaptIn::RobotRegion => out.region == ActiveRegion::Robot,
            };
        if adapt && out.theta_hat_dot.iter().all(|v| v.is_finite()) {
            self.theta_hat += out.theta_hat_dot * dt;
            // Projection onto the box [theta_min, theta_max]: with a diagonal
            // L_d, clipping a coordinate toward a box that holds the true
            // value shrinks its term (theta_hat_i - theta_i)^2 / L_i of V, so
            // (16) still holds; the estimate cannot drift without bound
            // where the model is wrong.
            for i in 0..3 {
                if let Some(lo) = self.params.theta_min {
                    self.theta_hat[i] = self.theta_hat[i].max(lo[i]);
                }
                if let Some(hi) = self.params.theta_max {
                    self.theta_hat[i] = self.theta_hat[i].min(hi[i]);
                }
            }
        }
        if adapt && out.theta_f_hat_dot.iter().all(|v| v.is_finite()) {
            // Projection onto 0 <= theta_f <= theta_f_max (friction
            // coefficients are not negative): the same argument.
            let max = self.params.friction.and_then(|f| f.theta_f_max);
            let mut next = self.theta_f_hat + out.theta_f_hat_dot * dt;
            for i in 0..4 {
                next[i] = next[i].max(0.0);
                if let Some(m) = max {
                    next[i] = next[i].min(m[i]);
                }
            }
            self.theta_f_hat = next;
        }
        // The camera's update law uses Delta eps and the prediction error, not
        // s, so a hand on the arm does not drive it: it runs wherever the spot
        // is seen (camera.rs), projected onto its box.
        if let Some(cp) = &self.params.camera_adapt
            && dt.is_finite()
            && dt > 0.0
            && out.x.is_some()
            && out.camera_hat_dot.iter().all(|v| v.is_finite())
        {
            self.camera_hat = camera::project(cp, &(self.camera_hat + out.camera_hat_dot * dt));
        }
        out
    }

    /// The continuous-time law for a given theta_hat (and the held
    /// theta_f_hat): tau and theta_hat_dot (no state change). For simulations
    /// that integrate theta_hat themselves.
    pub fn evaluate(&self, theta_hat: &Vec3, input: &LawInput) -> LawOutput {
        self.evaluate_blended(theta_hat, input, Blend::ROBOT)
    }

    /// [`evaluate`](Self::evaluate) with the potential P of (7)/(9) scaled
    /// by beta: Delta eps of (8)/(10) becomes beta Delta eps and its rate
    /// beta_dot Delta eps + beta d(Delta eps)/dt, in (11) and (13) alike,
    /// so that qddot_r stays the exact derivative of qdot_r and (16) holds
    /// with the one extra term beta_dot P ([`super::handover`]). With
    /// [`Blend::ROBOT`] the arithmetic is the paper's law's, bit for bit.
    pub fn evaluate_blended(&self, theta_hat: &Vec3, input: &LawInput, blend: Blend) -> LawOutput {
        let p = &self.params;
        let q = &input.q;
        let qdot = &input.qdot;
        let desired = p.trajectory.at(input.t);
        // The angles' sines and cosines once for r(q), J_r and its rate, and
        // q2's once for Y_d and M(q): the same values as each function
        // computing its own, without the repeated libm calls.
        let trig = Kinematics::trig(q);
        let (s2, c2) = q[1].sin_cos();
        let j_r = self.kin.jacobian_at(&trig);
        let j = match p.task_space {
            TaskSpace::Image => self.image_jacobian() * j_r,
            TaskSpace::Cartesian => j_r,
        };
        let pinv = p.pinv.pinv(&j);
        let x = match p.task_space {
            TaskSpace::Image => input.psd,
            TaskSpace::Cartesian => Some(self.kin.position_at(&trig)),
        };
        let zero = Vec2::zeros();
        let mut camera_hat_dot = CameraTheta::zeros();
        let (xdot, f, f_h, region, potential, eps, eps_dot, xdot_a, qdot_r_v, qddot_r_v, speed_scale) = match x {
            None => (
                zero,
                None,
                None,
                ActiveRegion::NoView,
                0.0,
                zero,
                zero,
                zero,
                zero,
                zero,
                1.0,
            ),
            Some(x) => {
                let xdot = j * qdot;
                let geom = RegionGeometry::new(&p.region.bounds, &x, &xdot, &desired);
                let fe = p.region.eval(&geom);
                let fhe = match p.scenario {
                    Scenario::HumanRobot => p.region_h.eval(&geom),
                    Scenario::RobotHuman => fe,
                };
                let mut err = p.gains.region_error(&fe, &fhe);
                if !blend.is_full() {
                    // P_beta = beta P: the hand-over (handover.rs).
                    err.eps_dot = err.eps * blend.beta_dot + err.eps_dot * blend.beta;
                    err.eps *= blend.beta;
                    err.potential *= blend.beta;
                }
                let (f_h, region) = match p.scenario {
                    Scenario::HumanRobot => (
                        Some(fhe.f),
                        if fhe.f > 0.0 {
                            ActiveRegion::Human
                        } else {
                            ActiveRegion::Robot
                        },
                    ),
                    Scenario::RobotHuman => (
                        None,
                        if fe.f > 0.0 {
                            ActiveRegion::Robot
                        } else {
                            ActiveRegion::Human
                        },
                    ),
                };
                let xdot_a = geom.xdot_a(&desired);
                let xddot_a = geom.xddot_a(&desired);
                if let Some(cp) = &p.camera_adapt {
                    // The camera's update law (camera.rs) and the rate it gives J_I.
                    let y_k = camera::velocity_regressor(&(j_r * qdot));
                    let w = camera::position_regressor(&self.kin.position_at(&trig));
                    camera_hat_dot = camera::update(cp, &y_k, &err.eps, &w, &x, &self.camera_hat);
                }
                let j_dot = match p.task_space {
                    TaskSpace::Image if p.camera_adapt.is_some() => {
                        self.image_jacobian() * self.kin.jacobian_dot_at(&trig, qdot)
                            + camera::image_jacobian_dot(&camera_hat_dot) * self.kin.jacobian_at(&trig)
                    }
                    TaskSpace::Image => self.camera_jacobian * self.kin.jacobian_dot_at(&trig, qdot),
                    TaskSpace::Cartesian => self.kin.jacobian_dot_at(&trig, qdot),
                };
                let pinv_dot = p.pinv.pinv_dot(&j, &j_dot, &pinv);
                let fb = feedback(p.speed_limit.as_ref(), p.alpha, &err.eps, &err.eps_dot);
                let qr = qdot_r(&pinv.pinv, &xdot_a, p.alpha, &fb.g);
                let qrr = qddot_r(&pinv.pinv, &pinv_dot, &xdot_a, &xddot_a, p.alpha, &fb.g, &fb.g_dot);
                (
                    xdot,
                    Some(fe.f),
                    f_h,
                    region,
                    err.potential,
                    err.eps,
                    err.eps_dot,
                    xdot_a,
                    qr,
                    qrr,
                    fb.scale,
                )
            }
        };
        let s = sliding(qdot, &qdot_r_v);
        let y = regressor_at(s2, c2, qdot, &qdot_r_v, &qddot_r_v);
        let mut tau_terms = torque_terms(&j, &eps, &p.k_s, &s, &y, theta_hat);
        // The friction columns of the extended regressor (friction.rs): their
        // torque joins the feed-forward term Y theta_hat.
        let (friction_tau, theta_f_hat_dot) = match &p.friction {
            Some(fp) => {
                let y_f = friction::regressor(&qdot_r_v, fp.inv_vs);
                (y_f * self.theta_f_hat, friction::update(&fp.l_f, &y_f, &s))
            }
            None => (Vec2::zeros(), FrictionTheta::zeros()),
        };
        tau_terms[2] += friction_tau;
        let tau = tau_terms[0] + tau_terms[1] + tau_terms[2];
        LawOutput {
            x,
            xdot,
            desired,
            f,
            f_h,
            region,
            potential,
            eps,
            eps_dot,
            xdot_a,
            qdot_r: qdot_r_v,
            qddot_r: qddot_r_v,
            speed_scale,
            s,
            tau,
            tau_terms,
            camera_hat: self.camera_hat,
            camera_hat_dot,
            theta_hat: *theta_hat,
            theta_hat_dot: theta_hat_dot(&p.l_d, &y, &s),
            friction_tau,
            theta_f_hat: self.theta_f_hat,
            theta_f_hat_dot,
            pinv_lambda2: pinv.lambda2,
            sigma_ratio: pinv.ratio,
            kinetic_hat: kinetic_term_at(theta_hat, c2, &s),
        }
    }

    /// V of (15) for the true parameters `theta` at the state of `out`
    /// (q is needed for M(q)).
    pub fn lyapunov(&self, out: &LawOutput, q: &Vec2, theta: &Vec3) -> f64 {
        lyapunov(theta, &out.theta_hat, &self.params.l_d, q, &out.s, out.potential)
    }

    /// The parameter term 1/2 Delta theta^T L_d^-1 Delta theta of (15).
    pub fn parameter_term(&self, theta_hat: &Vec3, theta: &Vec3) -> f64 {
        parameter_term(theta, theta_hat, &self.params.l_d)
    }
}
