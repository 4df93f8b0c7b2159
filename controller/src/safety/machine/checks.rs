//! The checks [`Safety::observe`] runs on what arrived in a cycle: sensor
//! values and their ranges, the joint and force limits, frames missing in a
//! row, old samples and the missing-frame rate, the encoders, and the
//! torque echo.

use super::{Observation, Safety, State};
use crate::safety::Fault;
use crate::safety::window::count_in_window;
use crate::wire::{ForceStatus, SensorId};

impl Safety {
    /// The echo of cycle k against the torque commanded for cycle k-1.
    pub(super) fn echo_fault(&mut self, commanded: Option<[f64; 2]>, echo: Option<[f64; 2]>) -> Option<Fault> {
        let (Some(cmd), Some(echo)) = (commanded, echo) else {
            return None;
        };
        for j in 0..2 {
            let tol = self.limits.echo_tolerance_nm + self.limits.echo_tolerance_rel * cmd[j].abs();
            if (echo[j] - cmd[j]).abs() > tol || !echo[j].is_finite() {
                self.echo_mismatch[j] += 1;
                if self.echo_mismatch[j] >= self.limits.echo_mismatch_cycles.max(1) {
                    return Some(Fault::TorqueEcho {
                        joint: j as u8 + 1,
                        commanded: cmd[j],
                        echoed: echo[j],
                        cycles: self.echo_mismatch[j],
                    });
                }
            } else {
                self.echo_mismatch[j] = 0;
            }
        }
        None
    }

    pub(super) fn missing_fault(&self, cycle: u64) -> Option<Fault> {
        let n = self.limits.missing_frame_periods.max(1);
        SensorId::ALL.into_iter().find_map(|s| {
            let m = self.missing[s.index()];
            (m >= n).then(|| Fault::MissingFrames {
                id: s,
                periods: m,
                since_cycle: (cycle + 1).saturating_sub(m as u64),
            })
        })
    }

    /// Sample age, the missing-frame rate and the encoder check (arming or enabled).
    pub(super) fn diagnostics_fault(&mut self, obs: &Observation) -> Option<Fault> {
        let l = self.limits;
        for s in SensorId::ALL {
            let i = s.index();
            let age = match self.last_fresh[i] {
                Some(c) => obs.cycle.saturating_sub(c).min(u64::from(u32::MAX)) as u32,
                None => u32::MAX,
            };
            if age > l.sample_age_max_periods {
                return Some(Fault::SampleAge {
                    id: s,
                    age_periods: age,
                    limit_periods: l.sample_age_max_periods,
                    period_s: l.period_s,
                });
            }
        }
        let window = l.missing_window_periods.clamp(1, 128);
        for s in SensorId::ALL {
            let missing = count_in_window(self.missing_hist[s.index()], window);
            if missing > l.missing_max_in_window {
                return Some(Fault::MissingFrameRate { id: s, missing, window });
            }
        }
        if let (Some(q), Some(qd)) = (obs.q, obs.qd) {
            return self.encoders.update(obs.cycle, q, qd, &l);
        }
        None
    }

    pub(super) fn joint_fault(&self, q: [f64; 2]) -> Option<Fault> {
        (0..2).find_map(|j| {
            let (min, max) = (self.limits.q_min[j], self.limits.q_max[j]);
            (!(q[j] >= min && q[j] <= max)).then_some(Fault::JointLimit {
                joint: j as u8 + 1,
                q: q[j],
                min,
                max,
            })
        })
    }

    pub(super) fn check_values(&self, obs: &Observation) -> Result<(), Fault> {
        fn bad(id: SensorId, signal: &'static str, v: f64, limit: f64) -> Result<(), Fault> {
            if v.is_finite() && v.abs() <= limit {
                Ok(())
            } else {
                Err(Fault::BadValue {
                    id,
                    signal,
                    value: v,
                    limit,
                })
            }
        }
        if let Some(q) = obs.q {
            for (j, sig) in [(0, "Q1"), (1, "Q2")] {
                bad(SensorId::JointState, sig, q[j], f64::MAX)?;
            }
            // Joint limits count only while driving: the ECU may start anywhere.
            if matches!(self.state, State::Arming | State::Enabled) {
                if let Some(f) = self.joint_fault(q) {
                    return Err(f);
                }
            }
        }
        if let Some(qd) = obs.qd {
            bad(SensorId::JointVelocity, "Qd1", qd[0], self.limits.qd_max[0])?;
            bad(SensorId::JointVelocity, "Qd2", qd[1], self.limits.qd_max[1])?;
        }
        if let Some((status, f)) = obs.force {
            if status != ForceStatus::Ok {
                return Err(Fault::ForceSensorFault { status });
            }
            bad(SensorId::ForceSensor, "Fx", f[0], f64::MAX)?;
            bad(SensorId::ForceSensor, "Fy", f[1], f64::MAX)?;
            let force = f[0].hypot(f[1]);
            if force > self.limits.force_max {
                return Err(Fault::ForceLimit {
                    force,
                    limit: self.limits.force_max,
                });
            }
        }
        if let Some(x) = obs.psd {
            bad(SensorId::PsdCamera, "X1", x[0], f64::MAX)?;
            bad(SensorId::PsdCamera, "X2", x[1], f64::MAX)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::safety::test_support::{assert_trips, enabled, good};
    use crate::safety::{Fault, Observation, Reaction, State};
    use crate::wire::{Command, EcuState, ForceStatus, SensorId};

    #[test]
    fn missing_frames_fault_names_the_id_after_n_periods() {
        let (mut s, k) = enabled(false);
        let n = s.limits().missing_frame_periods as u64;
        for i in 0..n {
            let mut o = good(k + i, None);
            o.fresh[SensorId::ForceSensor.index()] = false;
            o.force = None;
            let v = s.observe(&o);
            if i + 1 < n {
                assert_eq!(v.state, State::Enabled);
            } else {
                let f = assert_trips(v, false);
                assert!(
                    matches!(
                        f,
                        Fault::MissingFrames {
                            id: SensorId::ForceSensor,
                            ..
                        }
                    ),
                    "{f:?}"
                );
                assert!(f.to_string().contains("ForceSensor (0x090)"), "{f}");
            }
        }
    }

    #[test]
    fn out_of_range_and_nan_values_fault() {
        type Mutation = fn(&mut Observation);
        let cases: [(Mutation, &str); 5] = [
            (|o| o.qd = Some([0.0, 100.0]), "Qd2"),
            (|o| o.force = Some((ForceStatus::Ok, [f64::NAN, 0.0])), "Fx"),
            (|o| o.force = Some((ForceStatus::Ok, [0.0, 1000.0])), "force_max_n"),
            (|o| o.q = Some([f64::INFINITY, 0.0]), "Q1"),
            (|o| o.q = Some([0.0, -3.0]), "joint 2"),
        ];
        for (mutate, needle) in cases {
            let (mut s, k) = enabled(false);
            let mut o = good(k, None);
            mutate(&mut o);
            let f = assert_trips(s.observe(&o), false);
            assert!(f.to_string().contains(needle), "{f}");
        }
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.force = Some((ForceStatus::Fault, [0.0, 0.0]));
        assert_eq!(
            assert_trips(s.observe(&o), false),
            Fault::ForceSensorFault {
                status: ForceStatus::Fault
            }
        );
    }

    #[test]
    fn force_sensor_saturated_or_not_available_is_a_fault() {
        // Regression: both used to be accepted, the reading taken as the force.
        for status in [ForceStatus::Saturated, ForceStatus::NotAvailable] {
            let (mut s, k) = enabled(false);
            let mut o = good(k, None);
            o.force = Some((status, [100.0, 0.0]));
            let f = assert_trips(s.observe(&o), false);
            assert_eq!(f, Fault::ForceSensorFault { status });
            assert!(f.to_string().contains(&format!("Status={status:?}")), "{f}");
        }
    }

    #[test]
    fn force_limit_is_on_the_magnitude_and_80_n_by_default() {
        // 60 N on each axis: 85 N at the tip; the old per-axis 150 N let it through.
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.force = Some((ForceStatus::Ok, [60.0, 60.0]));
        let f = assert_trips(s.observe(&o), false);
        assert!(matches!(f, Fault::ForceLimit { limit: 80.0, .. }), "{f:?}");
        assert!(f.to_string().contains("controller.safety.force_max_n = 80 N"), "{f}");
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.force = Some((ForceStatus::Ok, [55.0, -55.0]));
        assert_eq!(s.observe(&o).state, State::Enabled);
    }

    #[test]
    fn frames_missing_two_of_every_three_cycles_fault_by_their_rate() {
        // Regression: never three in a row, so the consecutive count never tripped.
        let (mut s, mut k) = enabled(false);
        let mut fault = None;
        for i in 0..200 {
            let mut o = good(k, Some(EcuState::Enabled));
            if i % 3 != 0 {
                o.fresh[SensorId::JointState.index()] = false;
                o.q = None;
            }
            let v = s.observe(&o);
            k += 1;
            if v.new_fault.is_some() {
                fault = Some((i, assert_trips(v, false)));
                break;
            }
        }
        let (i, f) = fault.expect("no fault");
        assert_eq!(
            f,
            Fault::MissingFrameRate {
                id: SensorId::JointState,
                missing: 11,
                window: 100
            }
        );
        assert!(i < 20, "after {i} cycles");
        assert!(f.to_string().contains("JointState (0x080)") && f.to_string().contains("missing_max_in_window"));
        // Ten in a hundred are tolerated.
        let (mut s, mut k) = enabled(false);
        for i in 0..300 {
            let mut o = good(k, Some(EcuState::Enabled));
            if i % 10 == 0 {
                o.fresh[SensorId::JointState.index()] = false;
                o.q = None;
            }
            assert_eq!(s.observe(&o).state, State::Enabled, "cycle {i}");
            k += 1;
        }
    }

    #[test]
    fn a_value_older_than_the_sample_age_limit_faults_when_periods_are_skipped() {
        // The loop skips cycle numbers after an overrun: one missing frame then
        // means a value 12 periods old, not 1.
        let (mut s, k) = enabled(false);
        assert_eq!(s.observe(&good(k, None)).state, State::Enabled);
        let mut o = good(k + 12, None);
        o.fresh[SensorId::PsdCamera.index()] = false;
        o.psd = None;
        let f = assert_trips(s.observe(&o), false);
        assert_eq!(
            f,
            Fault::SampleAge {
                id: SensorId::PsdCamera,
                age_periods: 12,
                limit_periods: 10,
                period_s: 0.002
            }
        );
        assert!(
            f.to_string().contains("24.0 ms old") && f.to_string().contains("sample_age_max_s = 20.0 ms"),
            "{f}"
        );
    }

    #[test]
    fn a_torque_echo_mismatch_for_three_cycles_turns_the_torque_off() {
        let (mut s, mut k) = enabled(false);
        s.sent(Some([2.0, 1.0]));
        assert_eq!(
            s.observe(&Observation {
                echo: Some([2.0, 1.01]),
                ..good(k, None)
            })
            .state,
            State::Enabled,
            "within 0.05 N m + 2 %"
        );
        k += 1;
        let mut v = None;
        for i in 0..3 {
            s.sent(Some([2.0, 1.0]));
            let x = s.observe(&Observation {
                echo: Some([2.0, 0.5]),
                ..good(k + i, None)
            });
            if i < 2 {
                assert_eq!(x.state, State::Enabled);
            }
            v = Some(x);
        }
        let f = assert_trips(v.unwrap(), false);
        assert!(
            matches!(
                f,
                Fault::TorqueEcho {
                    joint: 2,
                    cycles: 3,
                    ..
                }
            ),
            "{f:?}"
        );
        assert_eq!(f.reaction(), Reaction::TorqueOff);
        assert_eq!(f.reaction().command(), Command::Disable);
    }
}
