//! Friction adaptation: the regressor of (12) extended by per-joint viscous
//! and Coulomb friction, adapted by the same update law (an option,
//! `[controller.law.friction]`).
//!
//! ## The extension
//!
//! The plant of (3) has an unmodelled torque d; on an SRX-style arm most of it
//! is joint friction, d_i = b_i qdot_i + c_i sigma(qdot_i) (+ a bias), with
//! sigma a smooth sign (tanh(v / v_s)). With theta_f = (b_1, b_2, c_1, c_2) the
//! law (13) gets one more feed-forward term,
//!
//! ```text
//! tau = -J^T Delta eps - K_s s + Y_d theta_hat + Y_f(qdot_r) theta_f_hat,
//! Y_f(qdot_r) = [ qdot_r1  0        sigma(qdot_r1)  0
//!                 0        qdot_r2  0               sigma(qdot_r2) ],
//! theta_f_hat_dot = -L_f Y_f^T s,
//! ```
//!
//! and V (15) one more term, 1/2 Delta theta_f^T L_f^-1 Delta theta_f.
//!
//! ## (16) still holds
//!
//! The closed loop (14) becomes
//!
//! ```text
//! M sdot + (1/2 Mdot + S) s + K_s s + J^T Delta eps + Y_d Delta theta_d + Y_f Delta theta_f = tau_e - d_r,
//! d_r = d - Y_f(qdot_r) theta_f.
//! ```
//!
//! Differentiating V as for (16), the new parameter term's derivative,
//! -theta_f_hat_dot^T L_f^-1 Delta theta_f = s^T Y_f Delta theta_f, cancels
//! the new term of the closed loop exactly as the update law's does for Y_d:
//!
//! ```text
//! Vdot = -s^T K_s s - alpha Delta eps^T Delta eps + s^T (tau_e - d_r).
//! ```
//!
//! That is (16) with d replaced by d_r. And d_r is passive where d is
//! friction of the assumed form: with s = qdot - qdot_r,
//! s_i d_r,i = b_i s_i^2 + c_i (qdot_i - qdot_r,i)(sigma(qdot_i) - sigma(qdot_r,i)) >= 0,
//! because sigma is non-decreasing. So the friction the law compensates no
//! longer feeds energy in (s^T d_r >= 0: Vdot <= -W + s^T tau_e), whereas
//! s^T d of the paper's law has either sign. What remains of d is what the
//! regressor does not model (a bias, a v_s other than the plant's), bounded
//! as theorem 1 asks.
//!
//! The regressor uses qdot_r, not qdot: it compensates the friction of the
//! motion the law asks for (which is what breaks an arm free when it sticks:
//! at qdot = 0, sigma(qdot) = 0 would compensate nothing), and it is zero
//! where qdot_r is (a setpoint's human region, no view of the spot), so the
//! robot stays passive there (tau = -K_s qdot, theta_f_hat frozen).
//!
//! [`regressor`] is Y_f, [`update`] the update law.

use super::Vec2;
use nalgebra::{Matrix2x4, Vector4};

/// theta_f = (b_1, b_2, c_1, c_2): viscous \[N m s/rad\] and Coulomb \[N m\].
pub type FrictionTheta = Vector4<f64>;
/// Y_f, 2 x 4.
pub type FrictionRegressor = Matrix2x4<f64>;

/// The smooth sign tanh(v / v_s) the regressor uses; `inv_vs` = 1 / v_s.
#[inline]
pub fn smooth_sign(v: f64, inv_vs: f64) -> f64 {
    (v * inv_vs).tanh()
}

/// Y_f(qdot_r): the friction columns of the extended regressor, so that
/// Y_f theta_f = (b_1 qdot_r1 + c_1 sigma(qdot_r1), b_2 qdot_r2 + c_2 sigma(qdot_r2)).
#[inline]
pub fn regressor(qdot_r: &Vec2, inv_vs: f64) -> FrictionRegressor {
    let (a, b) = (qdot_r[0], qdot_r[1]);
    FrictionRegressor::new(a, 0.0, smooth_sign(a, inv_vs), 0.0, 0.0, b, 0.0, smooth_sign(b, inv_vs))
}

/// The update law theta_f_hat_dot = -L_f Y_f^T s; `l_f` is the diagonal of L_f.
#[inline]
pub fn update(l_f: &FrictionTheta, y_f: &FrictionRegressor, s: &Vec2) -> FrictionTheta {
    -l_f.component_mul(&(y_f.transpose() * s))
}

/// The parameter term 1/2 Delta theta_f^T L_f^-1 Delta theta_f of V.
#[inline]
pub fn parameter_term(theta_f: &FrictionTheta, theta_f_hat: &FrictionTheta, l_f: &FrictionTheta) -> f64 {
    let d = theta_f - theta_f_hat;
    0.5 * d.component_div(l_f).dot(&d)
}

/// The checked `[controller.law.friction]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrictionParams {
    /// diag L_f.
    pub l_f: FrictionTheta,
    /// theta_f_hat(0).
    pub theta_f0: FrictionTheta,
    /// 1 / v_s of the smooth sign \[s/rad\].
    pub inv_vs: f64,
    /// Upper bounds theta_f_hat is projected under (`None`: none).
    pub theta_f_max: Option<FrictionTheta>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regressor_times_theta_is_the_friction_model_at_the_reference_velocity() {
        let th = FrictionTheta::new(0.8, 0.4, 0.6, 0.3);
        let qr = Vec2::new(0.02, -0.5);
        let inv_vs = 1.0 / 0.01;
        let t = regressor(&qr, inv_vs) * th;
        assert!((t[0] - (0.8 * 0.02 + 0.6 * (2.0f64).tanh())).abs() < 1e-12);
        assert!((t[1] - (0.4 * -0.5 + 0.3 * (-50.0f64).tanh())).abs() < 1e-12);
    }

    proptest::proptest! {
        /// The derivation's step: with d = b qdot + c sigma(qdot) and the true
        /// theta_f, s^T (d - Y_f(qdot_r) theta_f) >= 0 for every qdot, qdot_r
        /// (the compensated friction cannot feed energy in).
        #[test]
        fn residual_friction_is_passive(
            qd0 in -5.0f64..5.0, qd1 in -5.0f64..5.0,
            qr0 in -5.0f64..5.0, qr1 in -5.0f64..5.0,
            b0 in 0.0f64..3.0, b1 in 0.0f64..3.0, c0 in 0.0f64..3.0, c1 in 0.0f64..3.0,
            vs in 1e-4f64..0.5,
        ) {
            let qd = Vec2::new(qd0, qd1);
            let qr = Vec2::new(qr0, qr1);
            let th = FrictionTheta::new(b0, b1, c0, c1);
            let inv_vs = 1.0 / vs;
            let d = Vec2::new(
                b0 * qd0 + c0 * smooth_sign(qd0, inv_vs),
                b1 * qd1 + c1 * smooth_sign(qd1, inv_vs),
            );
            let s = qd - qr;
            let power = s.dot(&(d - regressor(&qr, inv_vs) * th));
            proptest::prop_assert!(power >= -1e-12, "s^T d_r = {}", power);
        }

        /// The update law drives the parameter term down at the rate the
        /// derivation cancels: d/dt (1/2 Dtheta^T L^-1 Dtheta) = s^T Y_f Dtheta.
        #[test]
        fn update_law_cancels_the_regressor_term(
            qr0 in -2.0f64..2.0, qr1 in -2.0f64..2.0, s0 in -2.0f64..2.0, s1 in -2.0f64..2.0,
            e0 in -1.0f64..1.0, e1 in -1.0f64..1.0, e2 in -1.0f64..1.0, e3 in -1.0f64..1.0,
        ) {
            let l_f = FrictionTheta::new(0.5, 2.0, 1.0, 3.0);
            let theta_f = FrictionTheta::new(0.8, 0.4, 0.6, 0.3);
            let theta_f_hat = theta_f - FrictionTheta::new(e0, e1, e2, e3);
            let y = regressor(&Vec2::new(qr0, qr1), 100.0);
            let s = Vec2::new(s0, s1);
            let rate = update(&l_f, &y, &s);
            // Finite difference of the parameter term along theta_f_hat_dot.
            let h = 1e-6;
            let fd = (parameter_term(&theta_f, &(theta_f_hat + rate * h), &l_f)
                - parameter_term(&theta_f, &(theta_f_hat - rate * h), &l_f))
                / (2.0 * h);
            let want = s.dot(&(y * (theta_f - theta_f_hat)));
            proptest::prop_assert!((fd - want).abs() < 1e-6 * (1.0 + want.abs()), "{} vs {}", fd, want);
        }
    }
}
