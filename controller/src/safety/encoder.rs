//! The encoder check: the joints' positions (JointState) against the
//! integral of their velocities (JointVelocity), over a sliding window
//! ([`Fault::EncoderMismatch`]) and since a signal last changed
//! ([`Fault::EncoderFrozen`]). Fixed-size, allocation-free.

use super::{Fault, SafetyLimits};

/// Samples the encoder check keeps (its window is at most one less).
const ENCODER_RING: usize = 128;

/// One cycle with both joint frames valid, for the encoder check.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct EncoderSample {
    cycle: u64,
    q: [f64; 2],
    qd: [f64; 2],
    /// The running integral of qdot up to this sample (trapezoid rule) \[rad\].
    integral: [f64; 2],
}

/// Where a signal last changed: its value then and the sample then.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Anchor {
    value: f64,
    at: EncoderSample,
}

/// The encoders' positions against their integrated velocities, over a
/// sliding window and since a signal last changed. Fixed-size: no allocation.
#[derive(Clone, Debug)]
pub(super) struct EncoderCheck {
    ring: [EncoderSample; ENCODER_RING],
    /// Valid samples in the ring.
    len: usize,
    /// Index of the newest.
    head: usize,
    /// Per joint, where q last changed.
    q_changed: [Anchor; 2],
    /// Per joint, where qdot last changed.
    qd_changed: [Anchor; 2],
}

impl EncoderCheck {
    pub(super) fn new() -> Self {
        EncoderCheck {
            ring: [EncoderSample::default(); ENCODER_RING],
            len: 0,
            head: 0,
            q_changed: [Anchor::default(); 2],
            qd_changed: [Anchor::default(); 2],
        }
    }

    pub(super) fn reset(&mut self) {
        self.len = 0;
    }

    /// Take cycle `cycle`'s q and qdot (both valid); a fault when they disagree.
    ///
    /// The integral of qdot uses the trapezoid rule between consecutive
    /// samples, I_k = I_{k-1} + T (k - k') (qdot_k + qdot_{k'}) / 2; a gap
    /// longer than the sample age limit starts the check afresh. Checked:
    /// |(q_k - q_{k-W}) - (I_k - I_{k-W})| <= `encoder_tolerance` over the
    /// last W samples; while q_j has not changed since sample a,
    /// |I_k - I_a| <= `encoder_frozen`; while qdot_j has not changed since a,
    /// |(q_k - q_a) - (I_k - I_a)| <= `encoder_frozen`.
    pub(super) fn update(&mut self, cycle: u64, q: [f64; 2], qd: [f64; 2], lim: &SafetyLimits) -> Option<Fault> {
        let prev = (self.len > 0).then(|| self.ring[self.head]);
        let max_gap = u64::from(lim.sample_age_max_periods.max(1));
        let integral = match prev {
            Some(p) if cycle > p.cycle && cycle - p.cycle <= max_gap => {
                let dt = (cycle - p.cycle) as f64 * lim.period_s;
                [
                    p.integral[0] + dt * 0.5 * (p.qd[0] + qd[0]),
                    p.integral[1] + dt * 0.5 * (p.qd[1] + qd[1]),
                ]
            }
            _ => {
                self.len = 0;
                [0.0; 2]
            }
        };
        let now = EncoderSample { cycle, q, qd, integral };
        self.head = (self.head + 1) % ENCODER_RING;
        self.ring[self.head] = now;
        self.len = (self.len + 1).min(ENCODER_RING);
        if self.len == 1 {
            for j in 0..2 {
                self.q_changed[j] = Anchor { value: q[j], at: now };
                self.qd_changed[j] = Anchor { value: qd[j], at: now };
            }
            return None;
        }
        let periods = |a: &Anchor| (cycle - a.at.cycle).min(u64::from(u32::MAX)) as u32;
        for j in 0..2 {
            // Bit for bit the same value: the encoder frame did not change.
            let a = self.q_changed[j];
            if q[j].to_bits() != a.value.to_bits() {
                self.q_changed[j] = Anchor { value: q[j], at: now };
            } else {
                let implied = integral[j] - a.at.integral[j];
                if implied.abs() > lim.encoder_frozen {
                    return Some(Fault::EncoderFrozen {
                        signal: ["Q1", "Q2"][j],
                        periods: periods(&a),
                        implied,
                        limit: lim.encoder_frozen,
                    });
                }
            }
            let a = self.qd_changed[j];
            if qd[j].to_bits() != a.value.to_bits() {
                self.qd_changed[j] = Anchor { value: qd[j], at: now };
            } else {
                let unexplained = (q[j] - a.at.q[j]) - (integral[j] - a.at.integral[j]);
                if unexplained.abs() > lim.encoder_frozen {
                    return Some(Fault::EncoderFrozen {
                        signal: ["Qd1", "Qd2"][j],
                        periods: periods(&a),
                        implied: unexplained,
                        limit: lim.encoder_frozen,
                    });
                }
            }
        }
        let w = (lim.encoder_window_periods as usize).clamp(1, ENCODER_RING - 1);
        if self.len > w {
            let old = self.ring[(self.head + ENCODER_RING - w) % ENCODER_RING];
            for j in 0..2 {
                let residual = (q[j] - old.q[j]) - (integral[j] - old.integral[j]);
                if residual.abs() > lim.encoder_tolerance {
                    return Some(Fault::EncoderMismatch {
                        joint: j as u8 + 1,
                        residual,
                        tolerance: lim.encoder_tolerance,
                        window: w as u32,
                    });
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{assert_trips, enabled, moving};
    use super::*;

    /// Runs `n` cycles of q(t), qd(t) from an enabled machine; the first fault.
    fn run_motion(n: u64, q: impl Fn(f64) -> [f64; 2], qd: impl Fn(f64) -> [f64; 2]) -> Option<(u64, Fault)> {
        let (mut s, k0) = enabled(false);
        for i in 0..n {
            let t = i as f64 * 0.002;
            let v = s.observe(&moving(k0 + i, q(t), qd(t)));
            if v.new_fault.is_some() {
                return Some((i, assert_trips(v, false)));
            }
        }
        None
    }

    /// A joint swinging by 0.5 rad at 4 rad/s (up to 2 rad/s), quantised like the encoder (1e-5 rad).
    fn swing(t: f64) -> f64 {
        ((0.5 * (4.0 * t).sin()) / 1e-5).round() * 1e-5
    }

    fn swing_rate(t: f64) -> f64 {
        2.0 * (4.0 * t).cos()
    }

    #[test]
    fn consistent_encoders_do_not_fault_even_with_a_lagging_velocity() {
        // The ECU's velocity is filtered: 3 ms behind the position.
        let r = run_motion(
            2000,
            |t| [0.1 + swing(t), 0.2 - swing(t)],
            |t| [swing_rate(t - 0.003), -swing_rate(t - 0.003)],
        );
        assert_eq!(r, None);
    }

    #[test]
    fn a_frozen_joint_state_faults_while_the_velocity_says_it_moves() {
        // Regression: JointState re-sealed with a valid CRC and counter but
        // the same angle, cycle after cycle, passed every check.
        let (i, f) = run_motion(2000, |_| [0.1, 0.2], |_| [0.0, 0.5]).expect("no fault");
        assert!(matches!(f, Fault::EncoderFrozen { signal: "Q2", .. }), "{f:?}");
        // 0.01 rad at 0.5 rad/s: 20 ms.
        assert!((9..=12).contains(&i), "after {i} cycles");
        assert!(
            f.to_string().contains("Q2 (JointState (0x080))") && f.to_string().contains("encoder_frozen_rad"),
            "{f}"
        );
        // At rest the same frame is right.
        assert_eq!(run_motion(2000, |_| [0.1, 0.2], |_| [0.0, 0.0]), None);
    }

    #[test]
    fn a_frozen_joint_velocity_faults_while_the_position_moves() {
        let (_, f) = run_motion(2000, |t| [0.1 + swing(t), 0.2], |_| [0.0, 0.0]).expect("no fault");
        assert!(matches!(f, Fault::EncoderFrozen { signal: "Qd1", .. }), "{f:?}");
    }

    #[test]
    fn a_velocity_off_by_a_factor_is_an_encoder_mismatch() {
        // A wrong scale (or sign) of JointVelocity: it keeps changing, so no
        // value is frozen, but its integral disagrees with the positions.
        let (i, f) = run_motion(2000, |t| [0.1 + swing(t), 0.2], |t| [1.3 * swing_rate(t), 0.0]).expect("no fault");
        assert!(
            matches!(
                f,
                Fault::EncoderMismatch {
                    joint: 1,
                    window: 50,
                    ..
                }
            ),
            "{f:?}"
        );
        // It needs a window of samples (two were taken while arming).
        assert!(i + 2 >= 50, "{i}");
        assert!(f.to_string().contains("encoder_tolerance_rad"), "{f}");
    }
}
