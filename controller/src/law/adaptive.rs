//! The sliding vector, the control law (13), the update law and the Lyapunov
//! function (15).
//!
//! With s = qdot - qdot_r the dynamics (3) read (12):
//! M sdot + (1/2 Mdot + S) s + Y_d(q, qdot, qdot_r, qddot_r) theta_d = tau + tau_e - d,
//! and the law (13) with the update law gives the closed loop (14) along which
//! Vdot = -s^T K_s s - alpha |Delta eps|^2 + s^T (tau_e - d)   (16).
//! With the optional reference-speed limit (reference module) the middle term
//! is -alpha |Delta eps|^2 / rho(Delta eps) <= 0 and nothing here changes.

use super::{Mat2, Vec2, Vec3};
use srx_arm::model::{Regressor, inertia, inertia_at};

/// The sliding vector s = qdot - qdot_r (defined under (11)).
#[inline]
pub fn sliding(qdot: &Vec2, qdot_r: &Vec2) -> Vec2 {
    qdot - qdot_r
}

/// The control law (13): tau = -J^T Delta eps - K_s s + Y_d theta_hat.
/// `k_s` is the diagonal of K_s.
#[inline]
pub fn torque(j: &Mat2, eps: &Vec2, k_s: &Vec2, s: &Vec2, y: &Regressor, theta_hat: &Vec3) -> Vec2 {
    let [region, damping, feedforward] = torque_terms(j, eps, k_s, s, y, theta_hat);
    region + damping + feedforward
}

/// The three terms of (13), in the order -J^T Delta eps, -K_s s and
/// Y_d theta_hat; [`torque`] is their sum.
#[inline]
pub fn torque_terms(j: &Mat2, eps: &Vec2, k_s: &Vec2, s: &Vec2, y: &Regressor, theta_hat: &Vec3) -> [Vec2; 3] {
    [-(j.transpose() * eps), -k_s.component_mul(s), y * theta_hat]
}

/// The update law under (13): theta_hat_dot = -L_d Y_d^T s. `l_d` is the
/// diagonal of L_d.
#[inline]
pub fn theta_hat_dot(l_d: &Vec3, y: &Regressor, s: &Vec2) -> Vec3 {
    -l_d.component_mul(&(y.transpose() * s))
}

/// The kinetic term 1/2 s^T M(q) s of (15) for parameters `theta` (the true
/// ones for V; the estimate gives the part a controller can compute).
#[inline]
pub fn kinetic_term(theta: &Vec3, q: &Vec2, s: &Vec2) -> f64 {
    0.5 * s.dot(&(inertia(theta, q) * s))
}

/// [`kinetic_term`] from c2 = cos q2 (the control step has it already).
#[inline]
pub fn kinetic_term_at(theta: &Vec3, c2: f64, s: &Vec2) -> f64 {
    0.5 * s.dot(&(inertia_at(theta, c2) * s))
}

/// The parameter term 1/2 Delta theta^T L_d^-1 Delta theta of (15),
/// Delta theta = theta - theta_hat. Needs the true theta.
#[inline]
pub fn parameter_term(theta: &Vec3, theta_hat: &Vec3, l_d: &Vec3) -> f64 {
    let dt = theta - theta_hat;
    0.5 * dt.component_div(l_d).dot(&dt)
}

/// The Lyapunov function (15): V = 1/2 s^T M s + P(x) + 1/2 Delta theta^T L_d^-1 Delta theta,
/// for the true parameters `theta`.
#[inline]
pub fn lyapunov(theta: &Vec3, theta_hat: &Vec3, l_d: &Vec3, q: &Vec2, s: &Vec2, potential: f64) -> f64 {
    kinetic_term(theta, q, s) + potential + parameter_term(theta, theta_hat, l_d)
}

/// 1/(gamma^2) = 2 lambda_min(K_s) - 1 of (19) for a diagonal K_s; theorem 1
/// needs it > 0.
#[inline]
pub fn theorem1_margin(k_s: &Vec2) -> f64 {
    2.0 * k_s.min() - 1.0
}
