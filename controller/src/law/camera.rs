//! The adaptive image Jacobian: the camera's scale k, rotation phi and
//! offset o estimated online (an option, `[controller.law.camera_adapt]`,
//! image space only).
//!
//! ## The camera as a linear model
//!
//! The PSD sees x = k R(phi) r(q) + o (2). With a = k cos phi, b = k sin phi
//! and E the rotation by +90 degrees, k R(phi) v = a v + b E v, so both the
//! spot and its velocity are linear in theta_c = (a, b, o_1, o_2):
//!
//! ```text
//! x     = W(q) theta_c,          W(q)        = [ r   E r   I ],
//! x_dot = Y_k(q, qdot) theta_c,  Y_k(q, qdot) = [ v   E v   0 ],   v = J_r(q) qdot,
//! ```
//!
//! and the law runs with the estimated Jacobian J_hat = J_I(theta_c_hat) J_r
//! in (11) and (13) (x_dot_hat = J_hat qdot = Y_k theta_c_hat). This is the
//! adaptive Jacobian of Cheah, Liu and Slotine ("Adaptive tracking control
//! for robots with unknown kinematic and dynamic properties", Int. J. Robotics
//! Research 25(3), 2006; "Adaptive Jacobian tracking control of robots with
//! uncertainties in kinematic, dynamic and actuator models", IEEE Trans.
//! Automatic Control 51(6), 2006): the kinematic parameters enter the
//! Jacobian linearly and are updated by the task-space error, with their own
//! term in V. The second term of the update law below, on the prediction
//! error x - W theta_c_hat, is Slotine and Li's composite adaptation
//! ("Composite adaptive control of robot manipulators", Automatica 25(4),
//! 1989); it is what estimates the offset o, which x_dot does not contain.
//!
//! ## The update law and the extension of (15)-(16)
//!
//! ```text
//! theta_c_hat_dot = L_c ( Y_k^T Delta eps + k_w W^T (x - W theta_c_hat) ),
//! V_c = V (15) + 1/2 Delta theta_c^T L_c^-1 Delta theta_c,   Delta theta_c = theta_c - theta_c_hat.
//! ```
//!
//! Where J_hat J_hat^+ = I (away from the damping band), the sliding vector
//! gives J_hat s = x_dot_hat - x_dot_a + alpha g(Delta eps), so the
//! potential's rate along the true motion is
//!
//! ```text
//! dP/dt = Delta eps^T (x_dot - x_dot_a)
//!       = Delta eps^T J_hat s - alpha Delta eps^T g(Delta eps) + Delta eps^T Y_k Delta theta_c.
//! ```
//!
//! The first term cancels against s^T J_hat^T Delta eps of (14) as in (16)
//! (the torque (13) uses J_hat too). The last is new; the parameter term's
//! rate along the update law is
//! -Delta theta_c^T L_c^-1 theta_c_hat_dot
//! = -Delta theta_c^T Y_k^T Delta eps - k_w |W Delta theta_c|^2 (x - W theta_c_hat = W Delta theta_c),
//! which cancels it and adds one more negative term:
//!
//! ```text
//! Vdot_c = -s^T K_s s - alpha Delta eps^T g(Delta eps) - k_w |W Delta theta_c|^2 + s^T (tau_e - d).
//! ```
//!
//! That is (16) with W = s^T K_s s + alpha |Delta eps|^2 / rho + k_w |W
//! Delta theta_c|^2 >= s^T K_s s, so theorem 1's (21)-(23) go through as
//! before. The projection onto the box of `scale_range` and
//! `rotation_max_rad` (a convex set that holds the true theta_c, with a
//! diagonal L_c) only shrinks the new term, and keeps a > 0, so J_hat is as
//! regular as J_r.
//!
//! **What the argument assumes that the law cannot do exactly.** The step
//! dP/dt above uses the true x_dot, and qddot_r (for Y_d) is the exact rate
//! of qdot_r only if d(Delta eps)/dt is formed with it. The true x_dot is
//! not measured (only the PSD's noisy x), so the law forms the region
//! rates with x_dot_hat = J_hat qdot, the estimate Cheah et al. use; the
//! closed loop then carries M times the rate error of qdot_r,
//! alpha J_hat^+ d(g)/d(Delta eps) H (x_dot - x_dot_hat) with H the Hessian
//! of P, a term of the size of Y_k Delta theta_c that the proof does not
//! cancel and that vanishes as the estimate's velocity error does. The
//! property tests check the two steps that are exact (the identity for
//! dP/dt and the update law's cancellation); the closed-loop runs of the
//! sweep show what the remainder does.
//!
//! [`velocity_regressor`] is Y_k, [`position_regressor`] W, [`update`] the
//! update law, [`project`] the projection.

use super::{Mat2, Vec2};
use nalgebra::{Matrix2x4, Vector4};
use srx_arm::model::Camera;

/// theta_c = (a, b, o_1, o_2) = (k cos phi, k sin phi, o_1, o_2) \[V/m, V/m, V, V\].
pub type CameraTheta = Vector4<f64>;
/// Y_k or W, 2 x 4.
pub type CameraRegressor = Matrix2x4<f64>;

/// theta_c of a camera.
#[inline]
pub fn theta_of(camera: &Camera) -> CameraTheta {
    let (s, c) = camera.phi.sin_cos();
    CameraTheta::new(camera.k * c, camera.k * s, camera.offset[0], camera.offset[1])
}

/// The camera of theta_c: k = |(a, b)|, phi = atan2(b, a).
#[inline]
pub fn camera_of(theta: &CameraTheta) -> Camera {
    Camera {
        k: theta[0].hypot(theta[1]),
        phi: theta[1].atan2(theta[0]),
        offset: [theta[2], theta[3]],
    }
}

/// J_I(theta_c) = k R(phi) = [[a, -b], [b, a]] of (2).
#[inline]
pub fn image_jacobian(theta: &CameraTheta) -> Mat2 {
    Mat2::new(theta[0], -theta[1], theta[1], theta[0])
}

/// Its rate for theta_c moving at `theta_dot`.
#[inline]
pub fn image_jacobian_dot(theta_dot: &CameraTheta) -> Mat2 {
    image_jacobian(theta_dot)
}

/// Y_k(q, qdot) with v = J_r(q) qdot: Y_k theta_c = J_I(theta_c) v.
#[inline]
pub fn velocity_regressor(v: &Vec2) -> CameraRegressor {
    CameraRegressor::new(v[0], -v[1], 0.0, 0.0, v[1], v[0], 0.0, 0.0)
}

/// W(q) with r = r(q): W theta_c = J_I(theta_c) r + o, the spot the camera
/// theta_c would show.
#[inline]
pub fn position_regressor(r: &Vec2) -> CameraRegressor {
    CameraRegressor::new(r[0], -r[1], 1.0, 0.0, r[1], r[0], 0.0, 1.0)
}

/// The checked `[controller.law.camera_adapt]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraAdaptParams {
    /// diag L_c for (a, b, o_1, o_2).
    pub l_c: CameraTheta,
    /// k_w, the prediction error's weight.
    pub k_w: f64,
    /// The box theta_c_hat is projected onto: lower corner.
    pub theta_min: CameraTheta,
    /// Upper corner.
    pub theta_max: CameraTheta,
}

impl CameraAdaptParams {
    /// The box of scales k_min..k_max and rotations |phi| <= phi_max
    /// (< 90 degrees): a in [k_min cos phi_max, k_max], |b| <= k_max sin phi_max;
    /// the offsets are not bounded.
    pub fn with_box(l_c: CameraTheta, k_w: f64, k_min: f64, k_max: f64, phi_max: f64) -> Self {
        let (s, c) = phi_max.sin_cos();
        CameraAdaptParams {
            l_c,
            k_w,
            theta_min: CameraTheta::new(k_min * c, -k_max * s, f64::NEG_INFINITY, f64::NEG_INFINITY),
            theta_max: CameraTheta::new(k_max, k_max * s, f64::INFINITY, f64::INFINITY),
        }
    }
}

/// The update law theta_c_hat_dot = L_c (Y_k^T Delta eps + k_w W^T (x - W theta_c_hat)).
#[inline]
pub fn update(
    p: &CameraAdaptParams,
    y_k: &CameraRegressor,
    eps: &Vec2,
    w: &CameraRegressor,
    x: &Vec2,
    theta_hat: &CameraTheta,
) -> CameraTheta {
    let prediction = x - w * theta_hat;
    p.l_c
        .component_mul(&(y_k.transpose() * eps + w.transpose() * prediction * p.k_w))
}

/// theta_c_hat clipped into the box (each coordinate alone: with a diagonal
/// L_c this never raises the parameter term for a truth inside the box).
#[inline]
pub fn project(p: &CameraAdaptParams, theta: &CameraTheta) -> CameraTheta {
    let mut t = *theta;
    for i in 0..4 {
        t[i] = t[i].clamp(p.theta_min[i], p.theta_max[i]);
    }
    t
}

/// The parameter term 1/2 Delta theta_c^T L_c^-1 Delta theta_c of V_c.
#[inline]
pub fn parameter_term(theta: &CameraTheta, theta_hat: &CameraTheta, l_c: &CameraTheta) -> f64 {
    let d = theta - theta_hat;
    0.5 * d.component_div(l_c).dot(&d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_arm::model::ArmParams;

    #[test]
    fn the_linear_model_is_the_camera() {
        let cam = Camera {
            k: 17.0,
            phi: 0.4,
            offset: [-6.0, -4.5],
        };
        let th = theta_of(&cam);
        let r = Vec2::new(0.31, 0.27);
        let v = Vec2::new(-0.2, 0.05);
        assert!((position_regressor(&r) * th - cam.image(&r)).norm() < 1e-12);
        assert!((velocity_regressor(&v) * th - cam.jacobian() * v).norm() < 1e-12);
        assert!((image_jacobian(&th) - cam.jacobian()).norm() < 1e-12);
        let back = camera_of(&th);
        assert!((back.k - 17.0).abs() < 1e-12 && (back.phi - 0.4).abs() < 1e-12);
    }

    proptest::proptest! {
        /// The derivation's first step: with the law's s = qdot - J_hat^+ (x_dot_a - alpha g),
        /// Delta eps^T (x_dot - x_dot_a) = Delta eps^T J_hat s - alpha Delta eps^T g + Delta eps^T Y_k Delta theta_c,
        /// for the true x_dot = J_I(theta_c) J_r qdot.
        #[test]
        fn potential_rate_splits_into_the_estimate_and_the_parameter_error(
            q0 in -2.0f64..2.0, q1 in 0.3f64..2.8, qd0 in -2.0f64..2.0, qd1 in -2.0f64..2.0,
            k in 8.0f64..40.0, phi in -0.8f64..0.8, k_hat in 8.0f64..40.0, phi_hat in -0.8f64..0.8,
            e0 in -1.0f64..1.0, e1 in -1.0f64..1.0, xa0 in -1.0f64..1.0, xa1 in -1.0f64..1.0,
        ) {
            let kin = ArmParams::default().kinematics();
            let q = Vec2::new(q0, q1);
            let qd = Vec2::new(qd0, qd1);
            let th = theta_of(&Camera { k, phi, offset: [0.0, 0.0] });
            let th_hat = theta_of(&Camera { k: k_hat, phi: phi_hat, offset: [1.0, -2.0] });
            let j_r = kin.jacobian(&q);
            let j_hat = image_jacobian(&th_hat) * j_r;
            let j_hat_inv = j_hat.try_inverse().expect("regular away from q2 = 0");
            let eps = Vec2::new(e0, e1);
            let xdot_a = Vec2::new(xa0, xa1);
            let alpha = 7.0;
            let g = eps * 0.6; // g(Delta eps) is a positive multiple of Delta eps
            let qdot_r = j_hat_inv * (xdot_a - g * alpha);
            let s = qd - qdot_r;
            let xdot = image_jacobian(&th) * j_r * qd;
            let lhs = eps.dot(&(xdot - xdot_a));
            let y_k = velocity_regressor(&(j_r * qd));
            let rhs = eps.dot(&(j_hat * s)) - alpha * eps.dot(&g) + eps.dot(&(y_k * (th - th_hat)));
            proptest::prop_assert!((lhs - rhs).abs() < 1e-9 * (1.0 + lhs.abs()), "{} vs {}", lhs, rhs);
        }

        /// The second step: along the update law, d/dt of the parameter term is
        /// -Delta theta_c^T Y_k^T Delta eps - k_w |W Delta theta_c|^2 (finite difference),
        /// so it cancels the new term of dP/dt and adds one that is never positive.
        #[test]
        fn update_law_cancels_the_parameter_error_term(
            r0 in 0.1f64..0.6, r1 in -0.3f64..0.5, v0 in -1.0f64..1.0, v1 in -1.0f64..1.0,
            e0 in -1.0f64..1.0, e1 in -1.0f64..1.0,
            d0 in -8.0f64..8.0, d1 in -8.0f64..8.0, d2 in -3.0f64..3.0, d3 in -3.0f64..3.0,
        ) {
            let p = CameraAdaptParams::with_box(CameraTheta::new(20.0, 20.0, 5.0, 5.0), 2.0, 5.0, 60.0, 1.2);
            let th = theta_of(&Camera { k: 20.0, phi: 0.1, offset: [-7.0, -5.0] });
            let th_hat = th - CameraTheta::new(d0, d1, d2, d3);
            let r = Vec2::new(r0, r1);
            let w = position_regressor(&r);
            let x = w * th; // the spot, noise-free
            let y_k = velocity_regressor(&Vec2::new(v0, v1));
            let eps = Vec2::new(e0, e1);
            let rate = update(&p, &y_k, &eps, &w, &x, &th_hat);
            let h = 1e-6;
            let fd = (parameter_term(&th, &(th_hat + rate * h), &p.l_c)
                - parameter_term(&th, &(th_hat - rate * h), &p.l_c))
                / (2.0 * h);
            let d = th - th_hat;
            let want = -eps.dot(&(y_k * d)) - p.k_w * (w * d).norm_squared();
            proptest::prop_assert!((fd - want).abs() < 1e-6 * (1.0 + want.abs()), "{} vs {}", fd, want);
        }

        /// The projection never raises the parameter term when the truth is in the box.
        #[test]
        fn projection_never_raises_the_parameter_term(
            k in 10.0f64..40.0, phi in -0.6f64..0.6,
            a in -80.0f64..80.0, b in -80.0f64..80.0, o0 in -20.0f64..20.0, o1 in -20.0f64..20.0,
        ) {
            let p = CameraAdaptParams::with_box(CameraTheta::new(20.0, 20.0, 5.0, 5.0), 2.0, 10.0, 40.0, 0.6);
            let th = theta_of(&Camera { k, phi, offset: [-7.0, -5.0] });
            let raw = CameraTheta::new(a, b, o0, o1);
            let clipped = project(&p, &raw);
            proptest::prop_assert!(clipped[0] > 0.0);
            proptest::prop_assert!(
                parameter_term(&th, &clipped, &p.l_c) <= parameter_term(&th, &raw, &p.l_c) + 1e-12
            );
        }
    }
}
