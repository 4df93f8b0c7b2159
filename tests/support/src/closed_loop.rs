//! Closed-loop simulation for the law tests: the true two-link model (3)
//! (the controller's own arm estimate taken as the truth), the
//! continuous-time law (13) with the update law, RK4 on
//! [q, qdot, theta_hat] plus the running integrals int |s|^2 and
//! int |tau_e|^2 of theorem 1 (22)-(23), the law evaluated in every stage.

use crate::experiments::Experiment;
use nalgebra::{SVector, Vector2, Vector3};
use srx_arm::model::{ArmParams, Camera, forward_dynamics};
use srx_controller::law::{LawConfig, LawInput, LawOutput, TaskSpace, TrackingLaw};

type V2 = Vector2<f64>;
type V3 = Vector3<f64>;

/// [q1, q2, qd1, qd2, th1, th2, th3, int |s|^2, int |tau_e|^2]
pub type State = SVector<f64, 9>;

/// One law on one plant, with a constant external torque tau_e.
pub struct ClosedLoop {
    /// The law (its estimate theta_hat lives in the state, not here).
    pub ctl: TrackingLaw,
    /// The camera; the controller's estimate is exact here.
    pub cam: Camera,
    /// The arm; the plant's true parameters are the controller's estimate.
    pub arm: ArmParams,
    /// The plant's true theta_d.
    pub theta: V3,
    /// Constant external torque on the joints \[N m\].
    pub tau_e: V2,
}

impl ClosedLoop {
    /// `law` on the arm and camera of `exp`'s `[controller]` section.
    pub fn new(exp: Experiment, law: &LawConfig, tau_e: V2) -> Self {
        let c = exp.controller_config().controller;
        let ctl = TrackingLaw::new(law, &c.arm, &c.camera).expect("valid config");
        ClosedLoop {
            ctl,
            cam: c.camera,
            arm: c.arm,
            theta: c.arm.theta(),
            tau_e,
        }
    }

    /// The law at state `y` and time t (the PSD sees the true image of r(q)).
    pub fn law(&self, t: f64, y: &State) -> LawOutput {
        let q = V2::new(y[0], y[1]);
        let psd = match self.ctl.params().task_space {
            TaskSpace::Image => Some(self.cam.image(&self.arm.kinematics().position(&q))),
            TaskSpace::Cartesian => None,
        };
        let input = LawInput {
            t,
            q,
            qdot: V2::new(y[2], y[3]),
            psd,
        };
        self.ctl.evaluate(&V3::new(y[4], y[5], y[6]), &input)
    }

    /// dy/dt: the dynamics (3) under tau + tau_e, the update law, the integrands.
    pub fn deriv(&self, t: f64, y: &State) -> State {
        let out = self.law(t, y);
        let q = V2::new(y[0], y[1]);
        let qd = V2::new(y[2], y[3]);
        let qdd = forward_dynamics(&self.theta, &q, &qd, &(out.tau + self.tau_e)).expect("M regular");
        let th = out.theta_hat_dot;
        State::from_column_slice(&[
            qd[0],
            qd[1],
            qdd[0],
            qdd[1],
            th[0],
            th[1],
            th[2],
            out.s.norm_squared(),
            self.tau_e.norm_squared(),
        ])
    }

    /// One classical RK4 step of length h.
    pub fn rk4(&self, t: f64, y: &State, h: f64) -> State {
        let k1 = self.deriv(t, y);
        let k2 = self.deriv(t + 0.5 * h, &(y + k1 * (0.5 * h)));
        let k3 = self.deriv(t + 0.5 * h, &(y + k2 * (0.5 * h)));
        let k4 = self.deriv(t + h, &(y + k3 * h));
        y + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
    }

    /// The sides of x_d that x is on (sign of e_i). With fixed bounds that
    /// depend on the side (experiment 1), D = x_b - x_d jumps where e_i
    /// changes sign: Delta eps stays continuous but its rate, hence qddot_r
    /// and tau, jump there. RK4 across such a jump loses its order, so
    /// [`Self::step`] locates these events.
    pub fn sides(&self, t: f64, y: &State) -> [bool; 2] {
        let out = self.law(t, y);
        let e = out.x.expect("x") - out.desired.x;
        [e[0] <= 0.0, e[1] <= 0.0]
    }

    /// One step of length h, stopping at each side switch (bisection to
    /// 1e-13 s) and restarting RK4 on the far side.
    pub fn step(&self, t: f64, y: &State, h: f64) -> State {
        let (mut t, mut y, mut left) = (t, *y, h);
        for _ in 0..8 {
            let s0 = self.sides(t, &y);
            let y1 = self.rk4(t, &y, left);
            if self.sides(t + left, &y1) == s0 {
                return y1;
            }
            let (mut a, mut b) = (0.0, left);
            while b - a > 1e-13 {
                let m = 0.5 * (a + b);
                if self.sides(t + m, &self.rk4(t, &y, m)) == s0 {
                    a = m
                } else {
                    b = m
                }
            }
            let ya = self.rk4(t, &y, a);
            y = ya + self.deriv(t + a, &ya) * (b - a);
            t += b;
            left -= b;
        }
        self.rk4(t, &y, left)
    }

    /// The Lyapunov function V (15) at state `y`.
    pub fn v(&self, t: f64, y: &State) -> f64 {
        let out = self.law(t, y);
        self.ctl.lyapunov(&out, &V2::new(y[0], y[1]), &self.theta)
    }

    /// Start at rest at task-space point `x0` (V or m), theta_hat from the config.
    pub fn start(&self, x0: V2) -> State {
        let r = match self.ctl.params().task_space {
            TaskSpace::Image => self.cam.to_plane(&x0),
            TaskSpace::Cartesian => x0,
        };
        let q = self.arm.kinematics().inverse(&r, true).expect("reachable start");
        let th = self.ctl.theta_hat();
        State::from_column_slice(&[q[0], q[1], 0.0, 0.0, th[0], th[1], th[2], 0.0, 0.0])
    }
}
