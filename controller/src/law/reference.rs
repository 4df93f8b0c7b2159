//! The reference velocity qdot_r of (11), its time derivative qddot_r, and the
//! damped pseudo-inverse J^+ they use.
//!
//! qdot_r = J^+(q) x_dot_a - alpha J^+(q) Delta eps   (11)
//!
//! ## The pseudo-inverse and its damping
//!
//! J^+ = J^T (J J^T + lambda^2 I)^-1. Away from a singularity lambda = 0, so
//! J^+ = J^-1 exactly (the arm is square, 2x2) and J J^+ = I, which is what
//! the Lyapunov derivative (16) needs. Near a singularity the damping rises
//! continuously from zero (variable damping): with sigma_min <= sigma_max the
//! singular values of J and rho = sigma_min / sigma_max,
//!
//! lambda^2 = d^2 sigma_max^2 (1 - rho^2 / t^2)  if rho < t, else 0,
//!
//! where t = `pinv_threshold` and d = `pinv_damping` (both dimensionless, so
//! the same values serve image space in V/rad and Cartesian space in m/rad).
//! Written with the eigenvalues mu = sigma^2 of J J^T this is
//! lambda^2 = d^2 (mu_max - mu_min / t^2): linear in them, so its time
//! derivative is analytic. At an exact singularity |J^+| <= 1 / (2 d
//! sigma_max): the reference velocity stays bounded, and inside the band the
//! tracking in the weak direction is given up gradually (J J^+ != I there, so
//! (16) holds only up to that defect). For the SCARA, rho is small only near a
//! stretched or folded elbow (q2 near 0 or pi).
//!
//! ## qddot_r
//!
//! qddot_r is the analytic time derivative of (11):
//! qddot_r = d(J^+)/dt v + J^+ v_dot, v = x_dot_a - alpha Delta eps, with
//! v_dot = xddot_a - alpha d(Delta eps)/dt and
//! d(J^+)/dt = Jdot^T A^-1 - J^T A^-1 Adot A^-1, A = J J^T + lambda^2 I,
//! Adot = Jdot J^T + J Jdot^T + d(lambda^2)/dt I.
//! Jdot = J_I Jdot_r(q, qdot) and every x_dot inside (region rates, x_dot_a)
//! is x_dot = J qdot (2) from the *measured* qdot, with the desired
//! acceleration from the trajectory. So no numerical differentiation of a noisy
//! signal is needed, and in continuous time qddot_r is exactly d(qdot_r)/dt,
//! which (12)-(16) assume. (A filtered difference of qdot_r would lag and add
//! a term the proof does not cover; the analytic form costs a few more flops.)

use super::{Mat2, Vec2};

/// The damping settings of the pseudo-inverse (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinvDamping {
    /// t: the ratio sigma_min / sigma_max below which damping starts (0 < t < 1).
    pub threshold: f64,
    /// d: the damping at an exact singularity, relative to sigma_max (> 0).
    pub damping: f64,
}

/// J^+ and what its derivative needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pinv {
    /// J^+ = J^T (J J^T + lambda^2 I)^-1.
    pub pinv: Mat2,
    /// A^-1 = (J J^T + lambda^2 I)^-1.
    pub a_inv: Mat2,
    /// lambda^2 (0 away from singularity).
    pub lambda2: f64,
    /// sigma_min / sigma_max of J.
    pub ratio: f64,
    /// Unit eigenvector of J J^T for mu_min (used by the derivative).
    v_min: Vec2,
}

/// Eigenvalues (max, min) and the unit eigenvector of the smaller one of the
/// symmetric 2x2 matrix `a`.
#[inline]
fn sym_eig(a: &Mat2) -> (f64, f64, Vec2) {
    let (p, b, r) = (a[(0, 0)], a[(0, 1)], a[(1, 1)]);
    let mean = 0.5 * (p + r);
    let rad = (0.25 * (p - r) * (p - r) + b * b).sqrt();
    let (mu_max, mu_min) = (mean + rad, mean - rad);
    // (A - mu I) v = 0: v = (b, mu - p) or (mu - r, b); take the longer one.
    let v1 = Vec2::new(b, mu_min - p);
    let v2 = Vec2::new(mu_min - r, b);
    let v = if v1.norm_squared() >= v2.norm_squared() { v1 } else { v2 };
    let nv = v.norm();
    let v = if nv > 0.0 {
        v / nv
    } else if p <= r {
        Vec2::new(1.0, 0.0)
    } else {
        Vec2::new(0.0, 1.0)
    };
    (mu_max, mu_min, v)
}

impl PinvDamping {
    /// The damped pseudo-inverse of `j`. A zero J gives J^+ = 0.
    #[inline]
    pub fn pinv(&self, j: &Mat2) -> Pinv {
        let a0 = j * j.transpose();
        let (mu_max, mu_min, v_min) = sym_eig(&a0);
        let mu_min = mu_min.max(0.0);
        let t2 = self.threshold * self.threshold;
        let ratio = if mu_max > 0.0 { (mu_min / mu_max).sqrt() } else { 0.0 };
        let lambda2 = if mu_min < t2 * mu_max {
            self.damping * self.damping * (mu_max - mu_min / t2)
        } else {
            0.0
        };
        let a = a0 + Mat2::identity() * lambda2;
        let a_inv = a.try_inverse().unwrap_or_else(Mat2::zeros);
        Pinv {
            pinv: j.transpose() * a_inv,
            a_inv,
            lambda2,
            ratio,
            v_min,
        }
    }

    /// d(J^+)/dt for J moving at `j_dot`, with `p` = self.pinv(j).
    #[inline]
    pub fn pinv_dot(&self, j: &Mat2, j_dot: &Mat2, p: &Pinv) -> Mat2 {
        let a0_dot = j_dot * j.transpose() + j * j_dot.transpose();
        let lambda2_dot = if p.lambda2 > 0.0 {
            // d mu_min = v^T A0dot v; d mu_max = tr(A0dot) - d mu_min.
            let dmu_min = p.v_min.dot(&(a0_dot * p.v_min));
            let dmu_max = a0_dot.trace() - dmu_min;
            let t2 = self.threshold * self.threshold;
            self.damping * self.damping * (dmu_max - dmu_min / t2)
        } else {
            0.0
        };
        let a_dot = a0_dot + Mat2::identity() * lambda2_dot;
        j_dot.transpose() * p.a_inv - j.transpose() * p.a_inv * a_dot * p.a_inv
    }
}

/// qdot_r of (11): J^+ x_dot_a - alpha J^+ Delta eps.
#[inline]
pub fn qdot_r(pinv: &Mat2, xdot_a: &Vec2, alpha: f64, eps: &Vec2) -> Vec2 {
    pinv * (xdot_a - eps * alpha)
}

/// qddot_r, the time derivative of (11):
/// d(J^+)/dt (x_dot_a - alpha Delta eps) + J^+ (xddot_a - alpha d(Delta eps)/dt).
#[inline]
pub fn qddot_r(
    pinv: &Mat2,
    pinv_dot: &Mat2,
    xdot_a: &Vec2,
    xddot_a: &Vec2,
    alpha: f64,
    eps: &Vec2,
    eps_dot: &Vec2,
) -> Vec2 {
    pinv_dot * (xdot_a - eps * alpha) + pinv * (xddot_a - eps_dot * alpha)
}
