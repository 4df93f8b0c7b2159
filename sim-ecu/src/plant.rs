//! The plant: the first two joints of the arm with their "true" parameters.
//!
//! The dynamics are the paper's (3) with g = 0 (horizontal plane):
//!
//! M(q) qdd + C(q, qd) qd + d(qd) = sat(tau) + J_r(q)^T f_e + tau_stop(q, qd)
//!
//! - M and C come from [`srx_driver::model`] with the plant's own
//!   [`ArmParams`](srx_driver::model::ArmParams) (`[plant.arm]`);
//! - d is the torque the controller does not model: viscous friction b qd,
//!   Coulomb friction smoothed as c tanh(qd / v_s), and a constant bias torque;
//! - sat clips each commanded torque to the amplifier limit;
//! - f_e is the person's force at the end effector (base frame);
//! - tau_stop is a stiff one-sided spring-damper at each joint limit that
//!   only ever pushes the joint back (it never pulls it into the stop).
//!
//! Integration is classic RK4 at a fixed step (0.1 ms or finer). Within one
//! step the motor torque and the person's force are held (zero-order hold, as
//! amplifiers and muscles give them), and the person's joint torque
//! J_r(q)^T f_e is taken at the start of the step. Everything is plain f64
//! arithmetic in a fixed order: the same inputs give the same trajectory.

use crate::config::PlantConfig;
use srx_driver::model::{self, Kinematics, Mat2, Theta, Vec2};

/// The arm's state and its true parameters.
#[derive(Clone, Debug)]
pub struct Plant {
    theta: Theta,
    kin: Kinematics,
    viscous: Vec2,
    coulomb: Vec2,
    inv_vs: f64,
    bias: Vec2,
    q_min: Vec2,
    q_max: Vec2,
    k_stop: f64,
    c_stop: f64,
    tau_max: Vec2,
    dt: f64,
    q: Vec2,
    qd: Vec2,
    steps: u64,
}

impl Plant {
    /// A plant from the `[plant]` section, integrating at step `dt` [s].
    /// The configuration is expected to be validated ([`crate::config::SimConfig::validate`]).
    pub fn new(cfg: &PlantConfig, dt: f64) -> Plant {
        Plant {
            theta: cfg.arm.theta(),
            kin: cfg.arm.kinematics(),
            viscous: v2(cfg.viscous_nms_per_rad),
            coulomb: v2(cfg.coulomb_nm),
            inv_vs: 1.0 / cfg.coulomb_smoothing_rad_s,
            bias: v2(cfg.bias_torque_nm),
            q_min: v2(cfg.q_min_rad),
            q_max: v2(cfg.q_max_rad),
            k_stop: cfg.stop_stiffness_nm_per_rad,
            c_stop: cfg.stop_damping_nms_per_rad,
            tau_max: v2(cfg.torque_max_nm),
            dt,
            q: v2(cfg.q0_rad),
            qd: v2(cfg.qd0_rad_s),
            steps: 0,
        }
    }

    /// The true dynamic parameters theta_d.
    pub fn theta(&self) -> Theta {
        self.theta
    }

    /// The arm's kinematics.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// The integration step [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Steps taken since the start.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Time since the start [s] (steps times the step).
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// Joint angles [rad].
    pub fn q(&self) -> Vec2 {
        self.q
    }

    /// Joint velocities [rad/s].
    pub fn qd(&self) -> Vec2 {
        self.qd
    }

    /// End-effector position r(q) [m].
    pub fn position(&self) -> Vec2 {
        self.kin.position(&self.q)
    }

    /// End-effector velocity J_r(q) qd [m/s].
    pub fn velocity(&self) -> Vec2 {
        self.kin.jacobian(&self.q) * self.qd
    }

    /// Set the state (tests).
    pub fn set_state(&mut self, q: Vec2, qd: Vec2) {
        self.q = q;
        self.qd = qd;
    }

    /// The commanded torque after amplifier saturation.
    pub fn saturate(&self, tau: &Vec2) -> Vec2 {
        Vec2::new(
            tau[0].clamp(-self.tau_max[0], self.tau_max[0]),
            tau[1].clamp(-self.tau_max[1], self.tau_max[1]),
        )
    }

    /// The unmodelled torque d(qd) of (3): viscous + smoothed Coulomb friction + bias.
    #[inline]
    pub fn disturbance(&self, qd: &Vec2) -> Vec2 {
        Vec2::new(
            self.viscous[0] * qd[0] + self.coulomb[0] * (qd[0] * self.inv_vs).tanh() + self.bias[0],
            self.viscous[1] * qd[1] + self.coulomb[1] * (qd[1] * self.inv_vs).tanh() + self.bias[1],
        )
    }

    /// The end stops' torque: a one-sided spring-damper past each limit.
    #[inline]
    pub fn stop_torque(&self, q: &Vec2, qd: &Vec2) -> Vec2 {
        Vec2::new(self.stop_1(0, q[0], qd[0]), self.stop_1(1, q[1], qd[1]))
    }

    #[inline]
    fn stop_1(&self, i: usize, q: f64, qd: f64) -> f64 {
        if q < self.q_min[i] {
            (self.k_stop * (self.q_min[i] - q) - self.c_stop * qd).max(0.0)
        } else if q > self.q_max[i] {
            (self.k_stop * (self.q_max[i] - q) - self.c_stop * qd).min(0.0)
        } else {
            0.0
        }
    }

    /// Joint accelerations for applied (already saturated) motor torque plus
    /// external joint torque `tau_in`: M^-1 (tau_in - C qd - d + tau_stop).
    ///
    /// This is the hot path: M(q) and C(q, qd) of [`model::inertia`] and
    /// [`model::coriolis`] written out with one `sin_cos` and the 2x2 inverse
    /// in closed form. [`Plant::acceleration_reference`] computes the same
    /// through [`model::forward_dynamics`]; a test holds them equal.
    pub fn acceleration(&self, q: &Vec2, qd: &Vec2, tau_in: &Vec2) -> Vec2 {
        let th = &self.theta;
        let (s2, c2) = q[1].sin_cos();
        let m11 = th[0] + 2.0 * th[1] * c2;
        let m12 = th[2] + th[1] * c2;
        let m22 = th[2];
        let h = -th[1] * s2;
        let cqd1 = h * qd[1] * qd[0] + h * (qd[0] + qd[1]) * qd[1];
        let cqd2 = -h * qd[0] * qd[0];
        let d = self.disturbance(qd);
        let stop = self.stop_torque(q, qd);
        let r1 = tau_in[0] - cqd1 - d[0] + stop[0];
        let r2 = tau_in[1] - cqd2 - d[1] + stop[1];
        // det > 0 for validated parameters (see SimConfig::validate).
        let inv_det = 1.0 / (m11 * m22 - m12 * m12);
        Vec2::new((m22 * r1 - m12 * r2) * inv_det, (m11 * r2 - m12 * r1) * inv_det)
    }

    /// The same as [`Plant::acceleration`], through [`model::forward_dynamics`].
    pub fn acceleration_reference(&self, q: &Vec2, qd: &Vec2, tau_in: &Vec2) -> Vec2 {
        let tau = tau_in - self.disturbance(qd) + self.stop_torque(q, qd);
        // M is positive definite for validated parameters, so this never fails.
        model::forward_dynamics(&self.theta, q, qd, &tau).unwrap_or_else(Vec2::zeros)
    }

    /// The person's joint torque tau_e = J_r(q)^T f_e.
    pub fn person_torque(&self, f_e: &Vec2) -> Vec2 {
        self.kin.jacobian(&self.q).transpose() * f_e
    }

    /// One RK4 step with the commanded torque `tau_cmd` (saturated here) and the
    /// person's force `f_e` [N] held over the step.
    pub fn step(&mut self, tau_cmd: &Vec2, f_e: &Vec2) {
        let tau_in = self.saturate(tau_cmd) + self.person_torque(f_e);
        self.step_joint_torque(&tau_in);
    }

    /// One RK4 step with a total applied joint torque (motor + external) held over the step.
    pub fn step_joint_torque(&mut self, tau_in: &Vec2) {
        let h = self.dt;
        let (q, qd) = (self.q, self.qd);
        let a1 = self.acceleration(&q, &qd, tau_in);
        let (q2, qd2) = (q + qd * (0.5 * h), qd + a1 * (0.5 * h));
        let a2 = self.acceleration(&q2, &qd2, tau_in);
        let (q3, qd3) = (q + qd2 * (0.5 * h), qd + a2 * (0.5 * h));
        let a3 = self.acceleration(&q3, &qd3, tau_in);
        let (q4, qd4) = (q + qd3 * h, qd + a3 * h);
        let a4 = self.acceleration(&q4, &qd4, tau_in);
        self.q = q + (qd + (qd2 + qd3) * 2.0 + qd4) * (h / 6.0);
        self.qd = qd + (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
        self.steps += 1;
    }

    /// Kinetic energy 1/2 qd^T M qd plus the energy stored in the end-stop springs [J].
    pub fn energy(&self) -> f64 {
        let mut e = model::kinetic_energy(&self.theta, &self.q, &self.qd);
        for i in 0..2 {
            let pen = if self.q[i] < self.q_min[i] {
                self.q_min[i] - self.q[i]
            } else if self.q[i] > self.q_max[i] {
                self.q[i] - self.q_max[i]
            } else {
                0.0
            };
            e += 0.5 * self.k_stop * pen * pen;
        }
        e
    }

    /// The inertia matrix at the current pose.
    pub fn inertia(&self) -> Mat2 {
        model::inertia(&self.theta, &self.q)
    }
}

pub(crate) fn v2(a: [f64; 2]) -> Vec2 {
    Vec2::new(a[0], a[1])
}
