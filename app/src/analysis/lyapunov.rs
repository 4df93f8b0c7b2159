//! The check of (16)-(17) on the running system: V (15), computed with the
//! simulated plant's true theta, in the cycles in which the arm is in the
//! robot region under the law's own torque, nobody pushes and no hand-over
//! blends the robot's drive back in.

use srx_arm::model::{self, Theta, Vec2};
use srx_controller::cycle::CycleRecord;
use srx_controller::law::ActiveRegion;
use srx_controller::law::friction::{self, FrictionParams, FrictionTheta};
use srx_sim_ecu::plant::Plant;

/// Checks (16)-(17) on the running system while the arm is in the robot
/// region, driven by the law's own torque, and nobody pushes (tau_e = 0).
///
/// There (17) reads Vdot = -W - s^T d: V (15), computed with the true theta,
/// may rise by what the unmodelled torque d (friction and bias) puts in, but
/// V + integral of s^T d must not rise. The check keeps both: the rise of V
/// alone (what a reader who leaves d out would test) and the rise of
/// V + integral s^T d dt (the theorem's statement), with d taken from the
/// simulated plant's own friction model at the measured joint velocity and
/// integrated by the trapezoid rule over each period.
#[derive(Clone, Debug)]
pub(super) struct LyapunovCheck {
    pub(super) theta: Theta,
    pub(super) l_d_inv: [f64; 3],
    /// The plant whose d(qd) (3) the check integrates; `None`: d = 0.
    pub(super) plant: Option<Plant>,
    /// With friction adaptation: the law's friction parameters. V gets the
    /// term 1/2 Dtheta_f^T L_f^-1 Dtheta_f and d becomes d - Y_f(qdot_r) theta_f,
    /// theta_f the plant's true friction (controller/src/law/friction.rs).
    pub(super) friction: Option<FrictionParams>,
    /// theta_hat and theta_f_hat at the last cycle seen.
    pub(super) last_theta_hat: [f64; 3],
    pub(super) last_theta_f_hat: [f64; 4],
    /// (V, s^T d) at the previous checked cycle.
    pub(super) prev: Option<(f64, f64)>,
    /// The period T \[s\].
    pub(super) period_s: f64,
    pub(super) max_rise: f64,
    pub(super) max_rise_with_d: f64,
    pub(super) checked: u64,
    pub(super) rising: u64,
    pub(super) rising_without_d: u64,
    pub(super) tolerance: f64,
}

/// A cycle the measured check counted.
#[derive(Clone, Copy, Debug)]
pub(super) struct MeasuredCycle {
    /// V (15) at the measured state.
    pub(super) v: f64,
    /// Whether V + integral s^T d rose above the tolerance since the
    /// previous cycle (`None`: the first cycle of a stretch).
    pub(super) rose: Option<bool>,
}

/// Force below which the person counts as absent \[N\] (sensor noise is about
/// 0.05 N rms plus a 0.1 N bias).
const PERSON_ABSENT_N: f64 = 1.0;

impl LyapunovCheck {
    pub(super) fn new(
        theta: Theta,
        l_d_inv: [f64; 3],
        plant: Option<Plant>,
        friction: Option<FrictionParams>,
        period_s: f64,
    ) -> Self {
        LyapunovCheck {
            theta,
            l_d_inv,
            plant,
            friction,
            last_theta_hat: [0.0; 3],
            last_theta_f_hat: [0.0; 4],
            prev: None,
            period_s,
            max_rise: 0.0,
            max_rise_with_d: 0.0,
            checked: 0,
            rising: 0,
            rising_without_d: 0,
            // V is sampled once a period from quantised encoders, so it
            // wobbles by ~1e-4 with d accounted for; friction's s^T d alone
            // raises V by up to ~1.1e-3 in a cycle of experiment 2.
            tolerance: 1.5e-3,
        }
    }

    /// The plant's true (b_1, b_2, c_1, c_2), when there is a plant.
    pub(super) fn true_friction(&self) -> Option<FrictionTheta> {
        self.plant.as_ref().map(|p| FrictionTheta::from(p.friction()))
    }

    /// One cycle's record: check it, if the arm is where (16) holds.
    /// Returns what the check saw of it when it was such a cycle (for the
    /// comparison with the true state's, [`super::true_state`]).
    pub(super) fn observe(&mut self, rec: &CycleRecord) -> Option<MeasuredCycle> {
        let d = &rec.output.diag;
        let i = &rec.inputs;
        if rec.output.tau.iter().all(|v| v.is_finite()) {
            self.last_theta_hat = d.theta_hat;
            self.last_theta_f_hat = d.theta_f_hat;
        }
        // The true theta now (a payload picked up changes it; V jumps then,
        // which is no rise of the closed loop's: start the comparison anew).
        let theta = self.plant.as_ref().map_or(self.theta, |p| p.theta_at(rec.t));
        if theta != self.theta {
            self.theta = theta;
            self.prev = None;
        }
        let person = (i.force[0].powi(2) + i.force[1].powi(2)).sqrt();
        // (16) holds for the law's own torque: not while it ramps in after
        // Enable, and for the paper's V only once a hand-over's blend is done
        // (while it blends back in, V_beta gains beta_dot P >= 0 by design:
        // controller/src/law/handover.rs).
        let active = d.region == ActiveRegion::Robot
            && rec.tau_applied == Some(rec.output.tau)
            && person < PERSON_ABSENT_N
            && !d.handing_over
            && d.lyapunov.is_finite();
        if !active {
            self.prev = None;
            return None;
        }
        // d.lyapunov = 1/2 s^T M(theta_hat) s + P; swap in the true M and add
        // the parameter term of (15).
        let q = Vec2::new(i.q[0], i.q[1]);
        let s = Vec2::new(d.s[0], d.s[1]);
        let th_hat = Theta::new(d.theta_hat[0], d.theta_hat[1], d.theta_hat[2]);
        let kin = |th: &Theta| 0.5 * s.dot(&(model::inertia(th, &q) * s));
        let dth = self.theta - th_hat;
        let mut param: f64 = (0..3).map(|j| 0.5 * dth[j] * dth[j] * self.l_d_inv[j]).sum();
        let mut dist = match &self.plant {
            Some(p) => p.disturbance(&Vec2::new(i.qd[0], i.qd[1])),
            None => Vec2::zeros(),
        };
        if let (Some(fp), Some(theta_f)) = (&self.friction, self.true_friction()) {
            let th_f_hat = FrictionTheta::from_column_slice(&d.theta_f_hat);
            param += friction::parameter_term(&theta_f, &th_f_hat, &fp.l_f);
            dist -= friction::regressor(&Vec2::new(d.qdot_r[0], d.qdot_r[1]), fp.inv_vs) * theta_f;
        }
        let v = d.lyapunov - kin(&th_hat) + kin(&self.theta) + param;
        let s_d = s.dot(&dist);
        let mut rose = None;
        if let Some((v_prev, s_d_prev)) = self.prev {
            let rise = v - v_prev;
            // (17) with tau_e = 0: V(k) - V(k-1) + integral of s^T d over the period <= 0.
            let rise_with_d = rise + 0.5 * (s_d + s_d_prev) * self.period_s;
            self.checked += 1;
            self.max_rise = self.max_rise.max(rise);
            self.max_rise_with_d = self.max_rise_with_d.max(rise_with_d);
            if rise_with_d > self.tolerance {
                self.rising += 1;
            }
            rose = Some(rise_with_d > self.tolerance);
            if rise > self.tolerance {
                self.rising_without_d += 1;
            }
        }
        self.prev = Some((v, s_d));
        Some(MeasuredCycle { v, rose })
    }
}
