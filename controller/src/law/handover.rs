//! The hand-over between a guiding hand and the robot's drive: while a hand
//! holds the handle's enabling switch (ISO 10218 hand guiding), the robot
//! region's drive yields; when the hand lets go it is blended back in.
//!
//! ## The blend and why (15)-(16) hold with it
//!
//! A factor beta(t) in [0, 1] scales the potential of the robot region:
//! the law uses P_beta = beta P in place of P ((7) or (9)), so its gradient,
//! the region error of (8) or (10), becomes Delta eps_beta = beta Delta eps,
//! and its rate d(Delta eps_beta)/dt = beta_dot Delta eps + beta
//! d(Delta eps)/dt. Nothing else changes: (11) is
//! qdot_r = J^+ x_dot_a - alpha J^+ Delta eps_beta (with the optional
//! reference-speed limit g(Delta eps_beta), reference.rs), qddot_r stays its
//! exact time derivative (beta_dot is known analytically, below), and (13)
//! keeps its three terms, -J^T Delta eps_beta - K_s s + Y_d theta_hat.
//!
//! With V_beta = 1/2 s^T M s + beta P + 1/2 Delta theta^T L_d^-1 Delta theta
//! in place of (15), the derivation of (16) goes through term by term
//! (J s = x_dot - x_dot_a + alpha Delta eps_beta and
//! dP/dt = Delta eps^T (x_dot - x_dot_a), the region module's identity), and
//! the only new term is the explicit time dependence of beta P:
//!
//! Vdot_beta = -s^T K_s s - alpha Delta eps_beta^T Delta eps_beta
//!             + beta_dot P + s^T (tau_e - d).
//!
//! - beta = 1 (no hand, or the blend done): the paper's law and (16) exactly,
//!   bit for bit (the law skips the scaling).
//! - beta falling (a hand takes the handle): beta_dot P <= 0, only more
//!   dissipation; at beta = 0 the law acts in the robot region as the paper's
//!   law does in the human region (no position term: only -K_s s and
//!   Y_d theta_hat with qdot_r = J^+ x_dot_a remain), so it never fights
//!   the holding hand.
//! - beta rising (the hand has let go): beta_dot P >= 0 for `handover_s`;
//!   the energy it adds is int beta_dot P dt <= max P over the blend, once
//!   per hand-over, so V stays bounded and theorems 1 and 2 (which need V
//!   bounded and W integrable from some time on) still apply after it.
//!
//! beta is a smoothstep of a phase u that moves toward 0 at 1 / `yield_s`
//! while the switch is held and toward 1 at 1 / `handover_s` otherwise:
//! beta = u^2 (3 - 2 u), beta_dot = 6 u (1 - u) u_dot. So beta and the
//! torque are continuous and beta_dot is zero at both ends of a blend.

/// beta and beta_dot for one period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blend {
    /// beta in [0, 1]: the share of the robot region's potential in the law.
    pub beta: f64,
    /// d(beta)/dt \[1/s\].
    pub beta_dot: f64,
}

impl Blend {
    /// The robot's drive in full: the paper's law.
    pub const ROBOT: Blend = Blend {
        beta: 1.0,
        beta_dot: 0.0,
    };

    /// Whether this is exactly the paper's law (beta = 1, not moving).
    pub fn is_full(&self) -> bool {
        self.beta == 1.0 && self.beta_dot == 0.0
    }
}

/// The state of the hand-over: the phase u of the module doc.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandOver {
    u: f64,
    handover_s: f64,
    yield_s: f64,
}

impl HandOver {
    /// No hand at first (beta = 1). `handover_s` and `yield_s` \[s\] are
    /// the blend times back in and out; non-positive means at once.
    pub fn new(handover_s: f64, yield_s: f64) -> Self {
        HandOver {
            u: 1.0,
            handover_s,
            yield_s,
        }
    }

    /// The blend now, without stepping.
    pub fn blend(&self) -> Blend {
        Blend {
            beta: smoothstep(self.u),
            beta_dot: 0.0,
        }
    }

    /// Advance by `dt` \[s\] with the hand on the handle (`hand_on`: the
    /// switch in its middle position) or not; returns this period's beta and
    /// the rate that brought it there (zero once a blend is done).
    pub fn step(&mut self, hand_on: bool, dt: f64) -> Blend {
        let (target, time) = if hand_on {
            (0.0, self.yield_s)
        } else {
            (1.0, self.handover_s)
        };
        if self.u == target || !(dt.is_finite() && dt > 0.0) {
            return self.blend();
        }
        if !(time.is_finite() && time > 0.0) {
            self.u = target;
            return self.blend();
        }
        let u_dot = if hand_on { -1.0 / time } else { 1.0 / time };
        let next = (self.u + u_dot * dt).clamp(0.0, 1.0);
        self.u = next;
        let moving = next != target;
        Blend {
            beta: smoothstep(next),
            beta_dot: if moving { 6.0 * next * (1.0 - next) * u_dot } else { 0.0 },
        }
    }
}

/// u^2 (3 - 2 u) on [0, 1].
fn smoothstep(u: f64) -> f64 {
    u * u * (3.0 - 2.0 * u)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_takes_over_quickly_and_the_robot_comes_back_smoothly() {
        let dt = 0.002;
        let mut h = HandOver::new(0.3, 0.05);
        assert!(h.step(false, dt).is_full());
        // Hand on: beta reaches 0 within yield_s, monotonically.
        let mut last = 1.0;
        for k in 0..25 {
            let b = h.step(true, dt);
            assert!(b.beta <= last && b.beta_dot <= 0.0, "{k}: {b:?}");
            last = b.beta;
        }
        assert_eq!(
            h.step(true, dt),
            Blend {
                beta: 0.0,
                beta_dot: 0.0
            }
        );
        // Released: back to 1 in handover_s, beta_dot the rate of beta.
        let mut prev = h.blend();
        let mut n = 0;
        loop {
            let b = h.step(false, dt);
            n += 1;
            assert!(b.beta >= prev.beta);
            if b.beta_dot != 0.0 {
                let numeric = (b.beta - prev.beta) / dt;
                assert!((numeric - b.beta_dot).abs() < 0.1, "{numeric} vs {b:?}");
            }
            prev = b;
            if b.is_full() {
                break;
            }
            assert!(n < 1000);
        }
        assert_eq!(n, 150, "0.3 s at 2 ms");
    }

    #[test]
    fn zero_blend_times_switch_at_once() {
        let mut h = HandOver::new(0.0, 0.0);
        assert_eq!(h.step(true, 0.002).beta, 0.0);
        assert!(h.step(false, 0.002).is_full());
    }
}
