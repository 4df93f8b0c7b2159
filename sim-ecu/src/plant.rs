//! The plant: the first two joints of the arm with their "true" parameters.
//!
//! The dynamics are the paper's (3) with g = 0 (horizontal plane):
//!
//! M(q) qdd + C(q, qd) qd + d(qd) = sat(tau) + J_r(q)^T f_e + tau_stop(q, qd)
//!
//! - M and C come from [`srx_arm::model`] with the plant's own
//!   [`ArmParams`](srx_arm::model::ArmParams) (`[plant.arm]`);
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
use srx_arm::model::{self, Kinematics, Mat2, Theta, Vec2};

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
    trig: TrigCache,
    /// A payload still to be picked up: (time \[s\], what it adds to theta).
    payload: Option<(f64, Theta)>,
}

impl Plant {
    /// A plant from the `[plant]` section, integrating at step `dt` \[s\].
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
            trig: TrigCache::default(),
            payload: cfg.payload.map(|p| (p.at_s, p.theta_delta(cfg.arm.l1, cfg.arm.l2))),
        }
    }

    /// The true theta_d at experiment time `t` \[s\] (the payload included
    /// from its pick-up time), whatever the plant's own time.
    pub fn theta_at(&self, t: f64) -> Theta {
        match self.payload {
            Some((at, delta)) if t >= at => self.theta + delta,
            _ => self.theta,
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

    /// The integration step \[s\].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Steps taken since the start.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Time since the start \[s\] (steps times the step).
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// Joint angles \[rad\].
    pub fn q(&self) -> Vec2 {
        self.q
    }

    /// Joint velocities \[rad/s\].
    pub fn qd(&self) -> Vec2 {
        self.qd
    }

    /// End-effector position r(q) \[m\].
    pub fn position(&self) -> Vec2 {
        self.kin.position(&self.q)
    }

    /// End-effector velocity J_r(q) qd \[m/s\].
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

    /// The friction coefficients (b_1, b_2, c_1, c_2) of [`disturbance`](Self::disturbance):
    /// viscous \[N m s/rad\] and Coulomb \[N m\] per joint.
    pub fn friction(&self) -> [f64; 4] {
        [self.viscous[0], self.viscous[1], self.coulomb[0], self.coulomb[1]]
    }

    /// The unmodelled torque d(qd) of (3): viscous + smoothed Coulomb friction + bias.
    #[inline]
    pub fn disturbance(&self, qd: &Vec2) -> Vec2 {
        Vec2::new(
            self.viscous[0] * qd[0] + self.coulomb[0] * smooth_sign(qd[0] * self.inv_vs) + self.bias[0],
            self.viscous[1] * qd[1] + self.coulomb[1] * smooth_sign(qd[1] * self.inv_vs) + self.bias[1],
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
        let (s2, c2) = q[1].sin_cos();
        self.acceleration_sc(q, qd, tau_in, s2, c2)
    }

    /// [`Plant::acceleration`] with sin q2 and cos q2 given.
    #[inline]
    fn acceleration_sc(&self, q: &Vec2, qd: &Vec2, tau_in: &Vec2, s2: f64, c2: f64) -> Vec2 {
        let th = &self.theta;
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
    /// person's force `f_e` \[N\] held over the step.
    pub fn step(&mut self, tau_cmd: &Vec2, f_e: &Vec2) {
        let mut tau_in = self.saturate(tau_cmd);
        if *f_e != Vec2::zeros() {
            // J_r(q)^T f_e with the cached sines (same values as kin.jacobian to rounding).
            let (s1, c1) = self.trig.get(0, self.q[0]);
            let (s12, c12) = self.trig.get(2, self.q[0] + self.q[1]);
            let (l1, l2) = (self.kin.l1, self.kin.l2);
            let (j11, j12) = (-l1 * s1 - l2 * s12, -l2 * s12);
            let (j21, j22) = (l1 * c1 + l2 * c12, l2 * c12);
            tau_in += Vec2::new(j11 * f_e[0] + j21 * f_e[1], j12 * f_e[0] + j22 * f_e[1]);
        }
        self.step_joint_torque(&tau_in);
    }

    /// One RK4 step with a total applied joint torque (motor + external) held over the step.
    pub fn step_joint_torque(&mut self, tau_in: &Vec2) {
        if let Some((at, delta)) = self.payload
            && self.time() >= at
        {
            // The end effector picks the payload up: the true theta changes.
            self.theta += delta;
            self.payload = None;
        }
        let h = self.dt;
        let (q, qd) = (self.q, self.qd);
        // sin and cos of q2 once per step; the stages are a small angle away
        // and get theirs by rotation (exact to rounding, see `rotate`).
        let (s, c) = self.trig.get(1, q[1]);
        let a1 = self.acceleration_sc(&q, &qd, tau_in, s, c);
        let (q2, qd2) = (q + qd * (0.5 * h), qd + a1 * (0.5 * h));
        let (s2, c2) = rotate(s, c, q2[1] - q[1]);
        let a2 = self.acceleration_sc(&q2, &qd2, tau_in, s2, c2);
        let (q3, qd3) = (q + qd2 * (0.5 * h), qd + a2 * (0.5 * h));
        let (s3, c3) = rotate(s, c, q3[1] - q[1]);
        let a3 = self.acceleration_sc(&q3, &qd3, tau_in, s3, c3);
        let (q4, qd4) = (q + qd3 * h, qd + a3 * h);
        let (s4, c4) = rotate(s, c, q4[1] - q[1]);
        let a4 = self.acceleration_sc(&q4, &qd4, tau_in, s4, c4);
        self.q = q + (qd + (qd2 + qd3) * 2.0 + qd4) * (h / 6.0);
        let qd_new = qd + (a1 + (a2 + a3) * 2.0 + a4) * (h / 6.0);
        // A velocity decaying at rest would reach subnormal numbers, which cost
        // a hundred times more per operation; below 1e-100 rad/s it is zero.
        self.qd = qd_new.map(flush_tiny);
        self.steps += 1;
    }

    /// Kinetic energy 1/2 qd^T M qd plus the energy stored in the end-stop springs \[J\].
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

/// Values below this magnitude are flushed to zero (see [`flush_tiny`]).
pub const TINY: f64 = 1e-100;

/// `x`, or zero if |x| < [`TINY`]: keeps decaying states (velocities at rest,
/// filters after their input stopped) out of the slow subnormal range.
#[inline]
pub fn flush_tiny(x: f64) -> f64 {
    if x.abs() < TINY { 0.0 } else { x }
}

/// sin and cos of three angles (q1, q2, q1 + q2), each kept from the last
/// exact `sin_cos` and carried to nearby angles by [`rotate`]: the per-step
/// trigonometry of the plant without a libm call per step.
#[derive(Clone, Debug, Default)]
struct TrigCache {
    at: [f64; 3],
    sc: [(f64, f64); 3],
    valid: [bool; 3],
}

impl TrigCache {
    #[inline]
    fn get(&mut self, i: usize, x: f64) -> (f64, f64) {
        let d = x - self.at[i];
        if self.valid[i] && d.abs() < ROTATE_MAX {
            let (s, c) = self.sc[i];
            return rotate(s, c, d);
        }
        let sc = x.sin_cos();
        self.at[i] = x;
        self.sc[i] = sc;
        self.valid[i] = true;
        sc
    }
}

/// Largest angle step [`rotate`] takes by its series.
const ROTATE_MAX: f64 = 1e-2;

/// tanh(x), the smoothed sign of the Coulomb term, as e / (e + 2) with
/// e = expm1(2x): within a few ulp of libm's tanh at a seventh of its cost
/// (this is the hot path at rest). For |x| > 19.1 tanh is exactly +/-1 in f64
/// (1 - tanh x < 2e-17 is below half an ulp of 1).
#[inline]
pub fn smooth_sign(x: f64) -> f64 {
    if x > 19.1 {
        1.0
    } else if x < -19.1 {
        -1.0
    } else {
        let e = (2.0 * x).exp_m1();
        e / (e + 2.0)
    }
}

/// (sin, cos) of a + d from (sin a, cos a) = (s, c). For |d| < 1e-2 the
/// Taylor series of sin d and cos d, to as many terms as |d| needs, are exact
/// in f64 (the first term left out is below 1e-18); otherwise sin_cos is called.
#[inline]
fn rotate(s: f64, c: f64, d: f64) -> (f64, f64) {
    let a = d.abs();
    let (sd, cd) = if a < 1e-3 {
        // The usual case (a stage is a fraction of a step away): next terms below 1e-20.
        let d2 = d * d;
        (d * (1.0 - d2 * (1.0 / 6.0)), 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0)))
    } else if a < ROTATE_MAX {
        let d2 = d * d;
        (
            d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0))),
            1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0))),
        )
    } else {
        d.sin_cos()
    };
    (s * cd + c * sd, c * cd - s * sd)
}

pub(crate) fn v2(a: [f64; 2]) -> Vec2 {
    Vec2::new(a[0], a[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_matches_sin_cos() {
        for i in 0..1000 {
            let a = i as f64 * 0.0137 - 7.0;
            let (s, c) = a.sin_cos();
            for d in [0.0, 1e-6, -3e-4, 9.9e-3, -9.9e-3, 0.02, -0.5] {
                let (s2, c2) = rotate(s, c, d);
                let (se, ce) = (a + d).sin_cos();
                // a + d itself rounds by up to an ulp of 7 (9e-16).
                assert!((s2 - se).abs() < 2e-15 && (c2 - ce).abs() < 2e-15, "{a} {d}");
            }
        }
    }

    #[test]
    fn smooth_sign_is_tanh() {
        for i in -4000..4000 {
            let x = i as f64 * 0.01 + 1e-7;
            let (a, b) = (smooth_sign(x), x.tanh());
            assert!((a - b).abs() <= 4.0 * f64::EPSILON * b.abs(), "{x}: {a} vs {b}");
        }
        assert_eq!(smooth_sign(0.0), 0.0);
        assert_eq!(smooth_sign(25.0), 1.0);
        assert_eq!(smooth_sign(-25.0), -1.0);
    }
}
