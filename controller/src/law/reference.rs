//! The reference velocity qdot_r of (11), its time derivative qddot_r, the
//! damped pseudo-inverse J^+ they use, and the optional reference-speed limit.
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
//!
//! ## The reference-speed limit (optional, not in the paper)
//!
//! With N = 4 the region error of (10) grows like f^(N-1) grad f, so far from
//! the region alpha |Delta eps| (the task-space speed (11) asks for) is huge:
//! for experiment 2 (k_x = 2, alpha = 10, radius 0.1 m) 0.2 m from r_d it is
//! of order 1e3..1e4 m/s, while near the boundary the same potential is flat.
//! `reference_speed_limit` = v_max replaces alpha Delta eps in (11) by
//! alpha g(Delta eps), a smooth saturation along Delta eps:
//!
//! qdot_r = J^+ (x_dot_a - alpha g(Delta eps)),
//! g(e) = e / rho(e),  rho(e) = sqrt(1 + (alpha |e| / v_max)^2) >= 1,
//!
//! so |alpha g(e)| = alpha |e| / rho < v_max everywhere, g is smooth (C^inf),
//! g(e) ~ e for alpha |e| << v_max (the paper's law near the boundary) and
//! g(e) is a positive scalar times e. Its rate, for qddot_r, is analytic:
//!
//! d/dt g(e) = (I / rho - alpha^2 e e^T / (v_max^2 rho^3)) e_dot
//!           = (I - u u^T) e_dot / rho,   u = alpha e / (v_max rho), |u| < 1.
//!
//! **Why the Lyapunov argument survives.** Only the reference (11) changes;
//! the torque (13) keeps -J^T Delta eps with the true gradient of P, and
//! qddot_r stays the exact time derivative of qdot_r, so (12) and the closed
//! loop (14) hold as before. Where J J^+ = I (outside the damping band), the
//! sliding vector gives J s = x_dot - x_dot_a + alpha g(Delta eps), so with
//! dP/dt = Delta eps^T (x_dot - x_dot_a) (the identity f_dot = grad f .
//! (x_dot - x_dot_a) of the region module, which makes x_d's motion drop out):
//!
//! dP/dt = Delta eps^T J s - alpha Delta eps^T g(Delta eps).
//!
//! Differentiating V (15) along (14) with the update law, the s^T J^T Delta eps
//! of (14) still cancels Delta eps^T J s, and the parameter terms still cancel,
//! so (16) becomes
//!
//! Vdot = -s^T K_s s - alpha Delta eps^T g(Delta eps) + s^T (tau_e - d)
//!      = -s^T K_s s - alpha |Delta eps|^2 / rho(Delta eps) + s^T (tau_e - d).
//!
//! Without the human and disturbance Vdot <= 0: V is non-increasing, and
//! W = s^T K_s s + alpha |Delta eps|^2 / rho is zero exactly where s = 0 and
//! Delta eps = 0 (rho is finite and >= 1), the same set as in (17). Theorem 1
//! is untouched: W >= s^T K_s s is all (21)-(23) use. Theorem 2: V bounded
//! bounds x and so |Delta eps| <= E, hence rho <= rho_E = sqrt(1 + (alpha E /
//! v_max)^2) and int alpha |Delta eps|^2 <= rho_E int W < infinity: Delta eps
//! is still in L_2 and, being uniformly continuous, still converges to 0. The
//! price is speed, not stability: far from the region the robot approaches at
//! about v_max instead of alpha |Delta eps|. Without the key the law is (11)
//! exactly (the same arithmetic, bit for bit).
//!
//! **What it does not bound.** It bounds the *reference* speed |J qdot_r -
//! x_dot_a| = alpha |g| < v_max, and with it the terms -K_s s and Y_d theta_hat
//! of (13) that grow with qdot_r and qddot_r. It leaves the potential force
//! -J^T Delta eps of (13) and the energy P(x) as they are: a start far from
//! the region releases P(x0) into kinetic energy, which only K_s dissipates.
//! Simulated (tests/it/law_speed_limit.rs, true model, K_s = 2): experiment 2
//! from 0.25 m (P = 381 J) with v_max = 0.15 m/s keeps V non-increasing but
//! the end effector still reaches 14..16 m/s, |tau| 3e3..9e3 N m, and
//! overshoots deep into f < 0 (the paper's law there asks for ~1e5 m/s and
//! ~1e6 N m and the simulation diverges). With adaptation on (L_d = 0.1) the
//! transient also throws theta_hat far off (the parameter term of (15) grows
//! from 0.8 J to ~58 J and stays), after which the flat near field needs ~10 s
//! to hold the end effector within 1 mm of f = 0. Bounding the actual speed needs a
//! potential with a bounded gradient far from the region (a change to (9)),
//! or torque limits outside the Lyapunov argument.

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

/// The reference-speed limit v_max of the module doc (task-space units per
/// second: m/s in Cartesian space, V/s in image space).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedLimit {
    /// v_max > 0: alpha |g(Delta eps)| stays below it.
    pub v_max: f64,
}

/// The region feedback that enters (11): g(Delta eps), its rate, and 1/rho.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feedback {
    /// g(Delta eps) (Delta eps itself without a limit).
    pub g: Vec2,
    /// d/dt g(Delta eps).
    pub g_dot: Vec2,
    /// 1 / rho(Delta eps) in (0, 1]: 1 is the paper's law, small means limited.
    pub scale: f64,
}

impl SpeedLimit {
    /// g(e) = e / rho(e) and its rate (I - u u^T) e_dot / rho, with
    /// rho = sqrt(1 + (alpha |e| / v_max)^2) and u = alpha e / (v_max rho).
    /// `hypot` keeps rho finite for any finite e.
    #[inline]
    pub fn feedback(&self, alpha: f64, eps: &Vec2, eps_dot: &Vec2) -> Feedback {
        let c = alpha / self.v_max;
        let rho = 1.0f64.hypot(c * eps.norm());
        let inv = 1.0 / rho;
        let u = eps * (c * inv);
        Feedback {
            g: eps * inv,
            g_dot: (eps_dot - u * u.dot(eps_dot)) * inv,
            scale: inv,
        }
    }
}

/// The feedback of (11) for an optional limit: without one, exactly
/// (Delta eps, d(Delta eps)/dt, 1).
#[inline]
pub fn feedback(limit: Option<&SpeedLimit>, alpha: f64, eps: &Vec2, eps_dot: &Vec2) -> Feedback {
    match limit {
        None => Feedback {
            g: *eps,
            g_dot: *eps_dot,
            scale: 1.0,
        },
        Some(l) => l.feedback(alpha, eps, eps_dot),
    }
}

/// qdot_r of (11): J^+ x_dot_a - alpha J^+ Delta eps. With the speed limit,
/// pass g(Delta eps) as `eps` (see [`feedback`]).
#[inline]
pub fn qdot_r(pinv: &Mat2, xdot_a: &Vec2, alpha: f64, eps: &Vec2) -> Vec2 {
    pinv * (xdot_a - eps * alpha)
}

/// qddot_r, the time derivative of (11):
/// d(J^+)/dt (x_dot_a - alpha Delta eps) + J^+ (xddot_a - alpha d(Delta eps)/dt).
/// With the speed limit, pass g(Delta eps) and its rate as `eps`, `eps_dot`.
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
