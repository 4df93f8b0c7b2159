//! The collaborative limits on the law's torque, in Enabled: the torque
//! check, the tip speed wherever a person may be and its speed limiter,
//! contact in the robot region when no hand holds the handle's enabling
//! switch, and the slew limit ([`Safety::limit_torque`]).

use super::{Safety, State, Verdict};
use crate::law::ActiveRegion;
use crate::safety::Fault;
use crate::wire::HandleSwitch;

/// Where the speed limiter's damping starts, as a fraction of the limit.
const LIMITER_ONSET: f64 = 0.8;

/// The tip velocity v = J_r(q) qdot (1) and J_r itself, for links `l` \[m\].
fn tip_velocity(l: [f64; 2], q: [f64; 2], qd: [f64; 2]) -> ([f64; 2], [[f64; 2]; 2]) {
    let (s1, c1) = q[0].sin_cos();
    let (s12, c12) = (q[0] + q[1]).sin_cos();
    let j = [
        [-l[0] * s1 - l[1] * s12, -l[1] * s12],
        [l[0] * c1 + l[1] * c12, l[1] * c12],
    ];
    (
        [j[0][0] * qd[0] + j[0][1] * qd[1], j[1][0] * qd[0] + j[1][1] * qd[1]],
        j,
    )
}

impl Safety {
    /// Check the law's torque. Outside `Enabled` (or in dry run) the torque is
    /// only recorded, but a non-finite or over-limit value is a fault in every
    /// driving state. Returns the fault verdict when it trips.
    pub fn check_torque(&mut self, tau: [f64; 2]) -> Option<Verdict> {
        if self.state != State::Enabled {
            return None;
        }
        for (j, (&t, &limit)) in tau.iter().zip(&self.limits.torque_max).enumerate() {
            let joint = j as u8 + 1;
            if !t.is_finite() {
                return Some(self.trip(Fault::TorqueNotFinite { joint }));
            }
            if t.abs() > limit {
                return Some(self.trip(Fault::TorqueOverLimit { joint, tau: t, limit }));
            }
        }
        None
    }

    /// The collaborative limits on this cycle's torque `tau`, the law's, with
    /// the region the law found the tip in (`Human` and `NoView` count as
    /// the human region: the robot is passive there and a person guides it).
    /// Returns the torque to send and the fault verdict when one trips.
    ///
    /// A person *may be at the arm* in the human region, and in the robot
    /// region while the handle's enabling switch is held or a force of at
    /// least `touch_force` is sensed, and for `enabling_grace_periods` after
    /// either ([`Safety::person_near`]). The force is a *guiding hand's*
    /// while the switch is held and for the same grace after it is
    /// released ([`Safety::guided`]).
    ///
    /// In `Enabled` (also in dry run, where nothing is sent):
    /// 1. [`Safety::check_torque`] on `tau` (over `torque_max` or not finite:
    ///    a fault); the switch pressed through: [`Fault::HandlePressedThrough`];
    /// 2. where a person may be, the tip speed v = |J_r(q) qdot| (1) above
    ///    `tip_speed_max + tip_speed_tolerance`: [`Fault::TipSpeed`];
    ///    in the robot region and not guided, |F| above `contact_force_max`:
    ///    [`Fault::Contact`];
    /// 3. where a person may be, the speed limiter adds
    ///    tau_lim = -c(v) J_r^T v_tip, c(v) = `tip_speed_damping` * min(1,
    ///    max(0, (v - 0.8 v_max) / (0.2 v_max)))^2, scaled by the largest
    ///    lambda in [0, 1] that keeps every |tau_i + lambda tau_lim_i| within
    ///    `torque_max` (a Cartesian damper at the tip: passive,
    ///    qdot^T tau_lim = -c |v_tip|^2 <= 0);
    /// 4. the slew limit: each tau_i within `torque_slew_max` of the last
    ///    cycle's command (zero after any other state).
    ///
    /// Outside `Enabled`, `tau` is returned as it is (nothing is applied).
    /// Allocates nothing.
    pub fn limit_torque(&mut self, tau: [f64; 2], region: ActiveRegion) -> ([f64; 2], Option<Verdict>) {
        if self.state != State::Enabled {
            self.last_tau = [0.0; 2];
            return (tau, None);
        }
        if let Some(v) = self.check_torque(tau) {
            return (tau, Some(v));
        }
        if self.handle == HandleSwitch::PressedThrough {
            return (tau, Some(self.trip(Fault::HandlePressedThrough)));
        }
        let l = self.limits;
        let robot = region == ActiveRegion::Robot;
        // Where the collaborative speed limit holds: wherever a person may be.
        let human = !robot || self.person_near();
        let mut out = tau;
        if let (Some(q), Some(qd)) = (self.q, self.qd) {
            let (v, j) = tip_velocity(l.link_lengths, q, qd);
            let speed = v[0].hypot(v[1]);
            self.last_tip_speed = speed;
            if human && speed > l.tip_speed_max + l.tip_speed_tolerance {
                return (
                    tau,
                    Some(self.trip(Fault::TipSpeed {
                        speed,
                        limit: l.tip_speed_max,
                        tolerance: l.tip_speed_tolerance,
                    })),
                );
            }
            if human && l.tip_speed_damping > 0.0 {
                let onset = LIMITER_ONSET * l.tip_speed_max;
                let r = ((speed - onset) / (l.tip_speed_max - onset)).clamp(0.0, 1.0);
                let c = l.tip_speed_damping * r * r;
                if c > 0.0 {
                    // tau_lim = -c J_r^T v.
                    let add = [
                        -c * (j[0][0] * v[0] + j[1][0] * v[1]),
                        -c * (j[0][1] * v[0] + j[1][1] * v[1]),
                    ];
                    let mut lambda: f64 = 1.0;
                    for i in 0..2 {
                        let t = tau[i] + add[i];
                        if t.abs() > l.torque_max[i] && add[i] != 0.0 {
                            let bound = l.torque_max[i].copysign(t);
                            lambda = lambda.min(((bound - tau[i]) / add[i]).clamp(0.0, 1.0));
                        }
                    }
                    out = [tau[0] + lambda * add[0], tau[1] + lambda * add[1]];
                }
            }
        }
        if robot
            && !self.guided()
            && let Some(f) = self.force
        {
            let force = f[0].hypot(f[1]);
            if force > l.contact_force_max {
                return (
                    tau,
                    Some(self.trip(Fault::Contact {
                        force,
                        limit: l.contact_force_max,
                    })),
                );
            }
        }
        for ((t, &last), &step) in out.iter_mut().zip(&self.last_tau).zip(&l.torque_slew_max) {
            *t = t.clamp(last - step, last + step);
        }
        self.last_tau = out;
        (out, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::Observation;
    use crate::safety::SafetyLimits;
    use crate::safety::test_support::{assert_trips, enabled, good, moving};
    use crate::wire::{Command, EcuState, ForceStatus};

    /// qd giving a tip speed `v` at q = [0.1, 0.2]: joint 1 alone, whose
    /// lever there is |r(q)| (the links' lengths 0.35 and 0.25 m).
    fn qd_for_tip_speed(v: f64) -> [f64; 2] {
        let (l1, l2) = (0.35f64, 0.25f64);
        let r = (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * 0.2f64.cos()).sqrt();
        [v / r, 0.0]
    }

    #[test]
    fn tip_speed_over_the_limit_faults_in_the_human_region_only() {
        let qd = qd_for_tip_speed(0.3);
        for (region, trips) in [
            (ActiveRegion::Human, true),
            (ActiveRegion::NoView, true),
            (ActiveRegion::Robot, false),
        ] {
            let (mut s, k) = enabled(false);
            assert_eq!(s.observe(&moving(k, [0.1, 0.2], qd)).state, State::Enabled);
            let (_, v) = s.limit_torque([0.0, 0.0], region);
            assert!((s.tip_speed() - 0.3).abs() < 1e-9, "{}", s.tip_speed());
            assert_eq!(v.is_some(), trips, "{region:?}");
            if let Some(v) = v {
                let f = assert_trips(v, false);
                assert!(matches!(f, Fault::TipSpeed { .. }), "{f:?}");
                assert!(f.to_string().contains("tip_speed_max_m_s = 0.25"), "{f}");
            }
        }
        // Within the tolerance: limited, not faulted.
        let (mut s, k) = enabled(false);
        s.observe(&moving(k, [0.1, 0.2], qd_for_tip_speed(0.265)));
        assert!(s.limit_torque([0.0, 0.0], ActiveRegion::Human).1.is_none());
    }

    #[test]
    fn speed_limiter_damps_only_near_the_limit_and_never_drives() {
        for (v, damps) in [(0.15, false), (0.199, false), (0.22, true), (0.25, true), (0.26, true)] {
            let (mut s, k) = enabled(false);
            let qd = qd_for_tip_speed(v);
            s.observe(&moving(k, [0.1, 0.2], qd));
            let tau = [0.5, -0.25];
            let (out, fault) = s.limit_torque(tau, ActiveRegion::Human);
            assert!(fault.is_none());
            let added = [out[0] - tau[0], out[1] - tau[1]];
            let power = added[0] * qd[0] + added[1] * qd[1];
            if damps {
                assert!(power < 0.0, "v {v}: {added:?}");
            } else {
                assert_eq!(out, tau, "v {v}");
            }
            // Robot region: no limiter.
            let (mut s, k) = enabled(false);
            s.observe(&moving(k, [0.1, 0.2], qd));
            assert_eq!(s.limit_torque(tau, ActiveRegion::Robot).0, tau);
        }
        // At the limit its damping is 200 N s/m: 50 N at the tip against the
        // motion, tau_lim = -J^T (50 N along v); with joint 1 alone moving,
        // tau_lim_1 = -50 N * |r(q)| (no torque or slew limit in the way here).
        let limits = SafetyLimits {
            torque_max: [100.0, 100.0],
            torque_slew_max: [100.0, 100.0],
            ..SafetyLimits::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        s.observe(&good(0, Some(EcuState::Ready)));
        s.observe(&good(1, Some(EcuState::Enabled)));
        let qd = qd_for_tip_speed(0.25);
        s.observe(&moving(2, [0.1, 0.2], qd));
        let (out, _) = s.limit_torque([0.0, 0.0], ActiveRegion::Human);
        let r = 0.25 / qd[0];
        assert!((out[0] + 50.0 * r).abs() < 1e-9, "{out:?}");
    }

    #[test]
    fn speed_limiter_is_scaled_down_to_stay_within_the_torque_limit() {
        let limits = SafetyLimits {
            torque_slew_max: [100.0, 100.0],
            ..SafetyLimits::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        s.observe(&good(0, Some(EcuState::Ready)));
        s.observe(&good(1, Some(EcuState::Enabled)));
        s.observe(&moving(2, [0.1, 0.2], qd_for_tip_speed(0.25)));
        // The law already asks for -15 N m on joint 1; the limiter wants about -29 more.
        let (out, fault) = s.limit_torque([-15.0, 0.0], ActiveRegion::Human);
        assert!(fault.is_none());
        assert!((out[0] + 20.0).abs() < 1e-9, "{out:?}");
        assert!(out[1].abs() <= 10.0);
    }

    #[test]
    fn slew_limit_bounds_the_change_of_the_command_per_cycle() {
        let (mut s, mut k) = enabled(false);
        let mut sent = Vec::new();
        for _ in 0..6 {
            s.observe(&good(k, None));
            sent.push(s.limit_torque([9.0, -3.0], ActiveRegion::Robot).0);
            k += 1;
        }
        // 2 and 1 N m per cycle by default (1000 and 500 N m/s at 500 Hz).
        assert_eq!(sent[0], [2.0, -1.0]);
        assert_eq!(sent[1], [4.0, -2.0]);
        assert_eq!(sent[2], [6.0, -3.0]);
        assert_eq!(sent[5], [9.0, -3.0]);
        s.observe(&good(k, None));
        assert_eq!(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).0, [7.0, -2.0]);
        // Out of Enabled the history is gone: the next enable starts from zero.
        assert_eq!(s.disable(), Some(Command::Disable));
        assert_eq!(s.limit_torque([5.0, 5.0], ActiveRegion::Robot), ([5.0, 5.0], None));
    }

    #[test]
    fn a_force_in_the_robot_region_is_a_contact_fault() {
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.force = Some((ForceStatus::Ok, [8.0, 8.0]));
        s.observe(&o);
        // The same force is the person's guiding in the human region.
        assert!(s.limit_torque([0.0, 0.0], ActiveRegion::Human).1.is_none());
        let f = assert_trips(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).1.unwrap(), false);
        assert!(matches!(f, Fault::Contact { limit: 10.0, .. }), "{f:?}");
        assert!(f.to_string().contains("contact_force_max_n = 10 N"), "{f}");
    }

    /// An Enabled machine observing `f` at the tip and the switch in `handle`.
    fn with_hand(s: &mut Safety, k: u64, f: [f64; 2], handle: HandleSwitch) {
        let mut o = good(k, Some(EcuState::Enabled));
        o.force = Some((ForceStatus::Ok, f));
        o.handle = Some(handle);
        s.observe(&o);
    }

    #[test]
    fn a_held_enabling_switch_makes_the_force_guidance_until_the_grace_after_release() {
        let (mut s, mut k) = enabled(false);
        let grace = s.limits().enabling_grace_periods as u64;
        // 20 N in the robot region with the switch held: guidance, no contact.
        for _ in 0..50 {
            with_hand(&mut s, k, [0.0, 20.0], HandleSwitch::Enabling);
            assert!(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).1.is_none());
            k += 1;
        }
        // Released, the hand still on it: guidance for the grace, then contact.
        for i in 0..grace {
            with_hand(&mut s, k, [0.0, 20.0], HandleSwitch::Released);
            assert!(s.guided(), "{i}");
            assert!(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).1.is_none(), "{i}");
            k += 1;
        }
        with_hand(&mut s, k, [0.0, 20.0], HandleSwitch::Released);
        let f = assert_trips(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).1.unwrap(), false);
        assert!(matches!(f, Fault::Contact { .. }), "{f:?}");
        // Never held: the contact check applies at once, as before.
        let (mut s, k) = enabled(false);
        with_hand(&mut s, k, [0.0, 20.0], HandleSwitch::Released);
        assert!(matches!(
            assert_trips(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).1.unwrap(), false),
            Fault::Contact { .. }
        ));
        // A switch in Fault counts as released.
        let (mut s, k) = enabled(false);
        with_hand(&mut s, k, [0.0, 20.0], HandleSwitch::Fault);
        assert!(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).1.is_some());
    }

    #[test]
    fn the_tip_speed_limit_holds_in_the_robot_region_while_a_person_may_be_there() {
        let qd = qd_for_tip_speed(0.3);
        let fast = |s: &mut Safety, k, f, handle| {
            let mut o = moving(k, [0.1, 0.2], qd);
            o.force = Some((ForceStatus::Ok, f));
            o.handle = Some(handle);
            s.observe(&o);
            s.limit_torque([0.0, 0.0], ActiveRegion::Robot).1
        };
        // No hand, no touch: the robot region's own speed is not limited here.
        let (mut s, k) = enabled(false);
        assert!(fast(&mut s, k, [0.5, 0.0], HandleSwitch::Released).is_none());
        // The switch held, or a touch of 2 N or more: the same TipSpeed fault.
        for (f, handle) in [
            ([0.0, 0.0], HandleSwitch::Enabling),
            ([2.5, 0.0], HandleSwitch::Released),
        ] {
            let (mut s, k) = enabled(false);
            let v = fast(&mut s, k, f, handle).expect("a fault");
            assert!(
                matches!(assert_trips(v, false), Fault::TipSpeed { .. }),
                "{f:?} {handle:?}"
            );
        }
        // And the limiter brakes there (near the limit, within the tolerance).
        let (mut s, k) = enabled(false);
        let qd = qd_for_tip_speed(0.24);
        let mut o = moving(k, [0.1, 0.2], qd);
        o.handle = Some(HandleSwitch::Enabling);
        s.observe(&o);
        let (out, fault) = s.limit_torque([0.0, 0.0], ActiveRegion::Robot);
        assert!(fault.is_none());
        assert!(out[0] * qd[0] + out[1] * qd[1] < 0.0, "{out:?}");
        // The grace after the person is gone, then not limited again.
        let (mut s, mut k) = enabled(false);
        // At rest (a moving arm with a fixed q would be an encoder mismatch).
        let slow = [0.0, 0.0];
        let mut o = moving(k, [0.1, 0.2], slow);
        o.handle = Some(HandleSwitch::Enabling);
        s.observe(&o);
        k += 1;
        let released = |k| Observation {
            handle: Some(HandleSwitch::Released),
            ..moving(k, [0.1, 0.2], slow)
        };
        for _ in 0..s.limits().enabling_grace_periods {
            s.observe(&released(k));
            assert!(s.person_near());
            k += 1;
        }
        s.observe(&released(k));
        assert!(!s.person_near());
    }

    #[test]
    fn the_switch_pressed_through_is_a_protective_stop() {
        let (mut s, k) = enabled(false);
        with_hand(&mut s, k, [0.0, 1.0], HandleSwitch::PressedThrough);
        let f = assert_trips(s.limit_torque([0.0, 0.0], ActiveRegion::Human).1.unwrap(), false);
        assert_eq!(f, Fault::HandlePressedThrough);
        assert_eq!(f.reaction().command(), Command::QuickStop);
    }

    #[test]
    fn torque_over_limit_or_nan_faults() {
        let (mut s, _) = enabled(false);
        assert!(s.check_torque([1.0, -1.0]).is_none());
        let f = assert_trips(s.check_torque([0.0, -11.0]).unwrap(), false);
        assert!(matches!(f, Fault::TorqueOverLimit { joint: 2, .. }), "{f:?}");
        assert!(f.to_string().contains("tau2"), "{f}");
        let (mut s, _) = enabled(false);
        let f = assert_trips(s.check_torque([f64::NAN, 0.0]).unwrap(), false);
        assert_eq!(f, Fault::TorqueNotFinite { joint: 1 });
    }
}
