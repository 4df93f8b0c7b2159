//! Potentials (5), (6), (7), (9) and the region errors (8), (10).
//!
//! Each potential is a function of the region function value(s); its gradient
//! with respect to x - x_d is the chain rule dP/df grad f, and the time
//! derivative of the region error (for qddot_r) is
//! d2P/df2 f_dot grad f + dP/df grad_dot. N is an even integer >= 4.
//!
//! Scenario H-R (human first, robot in the end; experiment 1): the robot
//! region is f_h <= 0. P_H-R = P_t + P_h (7) and Delta eps_H-R (8) vanish
//! exactly wherever f_h > 0 (there f > 0 too, since |u| <= 1 makes
//! u^n_h <= u^n_x for n_h >= n_x), so the robot is passive in the human region.
//!
//! Scenario R-H (robot first, human in the end; experiment 2): the robot
//! region is f > 0. P_R-H (9) and Delta eps_R-H (10) vanish wherever f <= 0.

use super::Vec2;
use super::region::RegionEval;

/// P_t of (5): k_t / N (1 - min(0, f)^N).
#[inline]
pub fn p_t(f: f64, k_t: f64, n: i32) -> f64 {
    k_t / f64::from(n) * (1.0 - f.min(0.0).powi(n))
}

/// dP_t/df and d2P_t/df2 (from (5)): -k_t min(0, f)^(N-1) and
/// -k_t (N-1) min(0, f)^(N-2).
#[inline]
pub fn p_t_derivs(f: f64, k_t: f64, n: i32) -> (f64, f64) {
    let m = f.min(0.0);
    let m2 = m.powi(n - 2);
    (-k_t * m2 * m, -k_t * f64::from(n - 1) * m2)
}

/// The constant (kappa_h^n_h - 1)^N of (6).
#[inline]
pub fn p_h_offset(kappa_h: f64, n_h: i32, n: i32) -> f64 {
    (kappa_h.powi(n_h) - 1.0).powi(n)
}

/// P_h of (6): k_h / N^2 {min[0, min(0, f_h)^N - (kappa_h^n_h - 1)^N]}^N.
/// Zero where f_h <= kappa_h^n_h - 1 (inside kappa_h times the bounds),
/// rising through the shell, constant k_h/N^2 (1 - kappa_h^n_h)^(N^2) where
/// f_h >= 0.
#[inline]
pub fn p_h(f_h: f64, k_h: f64, kappa_h: f64, n_h: i32, n: i32) -> f64 {
    let g = f_h.min(0.0).powi(n) - p_h_offset(kappa_h, n_h, n);
    k_h / f64::from(n * n) * g.min(0.0).powi(n)
}

/// dP_h/df_h and d2P_h/df_h2 (from (6)). With m = min(0, f_h) and
/// w = min(0, m^N - (kappa_h^n_h - 1)^N):
/// dP_h/df_h = k_h w^(N-1) m^(N-1),
/// d2P_h/df_h2 = k_h (N-1) [N w^(N-2) m^(2N-2) + w^(N-1) m^(N-2)].
#[inline]
pub fn p_h_derivs(f_h: f64, k_h: f64, kappa_h: f64, n_h: i32, n: i32) -> (f64, f64) {
    let m = f_h.min(0.0);
    let w = (m.powi(n) - p_h_offset(kappa_h, n_h, n)).min(0.0);
    let m2 = m.powi(n - 2);
    let w2 = w.powi(n - 2);
    let d1 = k_h * w2 * w * m2 * m;
    let d2 = k_h * f64::from(n - 1) * (f64::from(n) * w2 * m2 * m2 * m * m + w2 * w * m2);
    (d1, d2)
}

/// P_R-H of (9): k_x / N max(0, f)^N.
#[inline]
pub fn p_rh(f: f64, k_x: f64, n: i32) -> f64 {
    k_x / f64::from(n) * f.max(0.0).powi(n)
}

/// dP_R-H/df and d2P_R-H/df2 (from (9), (10)): k_x max(0, f)^(N-1) and
/// k_x (N-1) max(0, f)^(N-2).
#[inline]
pub fn p_rh_derivs(f: f64, k_x: f64, n: i32) -> (f64, f64) {
    let m = f.max(0.0);
    let m2 = m.powi(n - 2);
    (k_x * m2 * m, k_x * f64::from(n - 1) * m2)
}

/// The gains of the potential of one scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PotentialGains {
    /// P_H-R = P_t + P_h (7).
    HumanRobot {
        /// k_t of (5).
        k_t: f64,
        /// k_h of (6).
        k_h: f64,
        /// kappa_h of (6), 0 < kappa_h < 1.
        kappa_h: f64,
        /// n_h, the order of f_h.
        n_h: i32,
        /// N, even, >= 4.
        n: i32,
    },
    /// P_R-H (9), optionally shifted by an entry margin c >= 0:
    /// k_x / N max(0, f + c)^N.
    ///
    /// With c = 0 (the paper) the region error (10) vanishes at the edge f = 0
    /// like f^(N-1), so the end effector only approaches the circle (and friction
    /// stops it short). With c > 0 the potential bottoms out on the contour
    /// f = -c inside the human region: the robot carries the end effector across
    /// f = 0 and the region error fades out over the thin shell -c < f <= 0.
    /// P stays smooth (C^(N-1)), lower bounded by 0 and a function of x - x_d
    /// alone, and Delta eps is still its gradient, so (16) and theorem 1 are
    /// unchanged; theorem 2's limit Delta eps -> 0 then means f -> -c or below.
    /// In the shell the robot is not fully passive: its region force is at most
    /// k_x c^(N-1) |grad f| there.
    RobotHuman {
        /// k_x of (9).
        k_x: f64,
        /// N, even, >= 4.
        n: i32,
        /// The entry margin c, 0 <= c < 1 (0: the paper's (9)).
        margin: f64,
    },
}

/// A potential, its region error and the region error's time derivative.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionError {
    /// P(x): P_H-R (7) or P_R-H (9).
    pub potential: f64,
    /// Delta eps = (dP / d(x - x_d))^T: (8) or (10).
    pub eps: Vec2,
    /// d(Delta eps)/dt along the motion of x and x_d.
    pub eps_dot: Vec2,
}

impl PotentialGains {
    /// P, Delta eps and its rate. `f` is the region function (4) of order
    /// n_x; `f_h` the high-order reference region (used by H-R only; R-H
    /// ignores it).
    #[inline]
    pub fn region_error(&self, f: &RegionEval, f_h: &RegionEval) -> RegionError {
        match *self {
            PotentialGains::HumanRobot {
                k_t,
                k_h,
                kappa_h,
                n_h,
                n,
            } => {
                // (8): Delta eps_H-R = dP_t/df grad f + dP_h/df_h grad f_h.
                let (a1, a2) = p_t_derivs(f.f, k_t, n);
                let (b1, b2) = p_h_derivs(f_h.f, k_h, kappa_h, n_h, n);
                RegionError {
                    potential: p_t(f.f, k_t, n) + p_h(f_h.f, k_h, kappa_h, n_h, n),
                    eps: f.grad * a1 + f_h.grad * b1,
                    eps_dot: f.grad * (a2 * f.f_dot)
                        + f.grad_dot * a1
                        + f_h.grad * (b2 * f_h.f_dot)
                        + f_h.grad_dot * b1,
                }
            }
            PotentialGains::RobotHuman { k_x, n, margin } => {
                // (10): Delta eps_R-H = k_x max(0, f + c)^(N-1) grad f.
                let (a1, a2) = p_rh_derivs(f.f + margin, k_x, n);
                RegionError {
                    potential: p_rh(f.f + margin, k_x, n),
                    eps: f.grad * a1,
                    eps_dot: f.grad * (a2 * f.f_dot) + f.grad_dot * a1,
                }
            }
        }
    }

    /// The potential P(x) alone, from f and f_h.
    #[inline]
    pub fn potential(&self, f: f64, f_h: f64) -> f64 {
        match *self {
            PotentialGains::HumanRobot {
                k_t,
                k_h,
                kappa_h,
                n_h,
                n,
            } => p_t(f, k_t, n) + p_h(f_h, k_h, kappa_h, n_h, n),
            PotentialGains::RobotHuman { k_x, n, margin } => p_rh(f + margin, k_x, n),
        }
    }
}
