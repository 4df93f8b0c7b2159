//! The enable sequence: in Disabled, once the operator confirmed, reset a
//! latch that may be reset (PowerUp or the acknowledged code) and enable when
//! every condition holds; else say which does not ([`Unmet`]) and give up
//! after `ready_timeout_periods`.

use super::{Observation, Safety, State, Verdict};
use crate::safety::Fault;
use crate::wire::{Command, EcuState, ForceStatus, SensorId, fault_code_name};
use std::fmt;

/// `EcuStatus.FaultCode` PowerUp: the latch of a freshly powered ECU.
pub const FAULT_POWER_UP: u8 = 8;

/// How often a ResetFaults is repeated while the ECU stays latched \[periods\].
const RESET_RETRY_PERIODS: u32 = 250;

/// Why the controller did not enable the arm (yet): the first condition of
/// the enable sequence that is not met.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unmet {
    /// The operator has not confirmed.
    NotConfirmed,
    /// No E2E-valid EcuStatus has arrived.
    NoStatus,
    /// The last EcuStatus is older than `status_fresh_periods`.
    StaleStatus {
        /// Its age \[periods\].
        periods: u32,
    },
    /// The ECU is not Ready.
    EcuState {
        /// The state it reports.
        state: EcuState,
        /// Its fault code.
        code: u8,
    },
    /// The ECU says the arm moves (EcuStatus AtRest = 0).
    EcuNotAtRest,
    /// A sample frame missing this cycle.
    Missing(SensorId),
    /// A joint outside the controller's limits.
    JointOutside {
        /// The joint, 1 or 2.
        joint: u8,
        /// Its angle \[rad\].
        q: f64,
    },
    /// A joint moving.
    JointMoving {
        /// The joint, 1 or 2.
        joint: u8,
        /// Its speed \[rad/s\].
        qd: f64,
        /// `rest_qd` \[rad/s\].
        limit: f64,
    },
    /// The force sensor does not say Ok.
    ForceStatus(ForceStatus),
    /// A force on the end effector: somebody pushes or pulls it.
    Force {
        /// |F| \[N\].
        f: f64,
        /// `enable_force_max` \[N\].
        limit: f64,
    },
}

impl fmt::Display for Unmet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Unmet::NotConfirmed => write!(f, "the operator has not confirmed enabling"),
            Unmet::NoStatus => write!(f, "no valid EcuStatus (0x300) has arrived"),
            Unmet::StaleStatus { periods } => write!(f, "the last valid EcuStatus is {periods} periods old"),
            Unmet::EcuState { state, code } => write!(
                f,
                "the ECU reports {state:?} (fault code {code}, {}), not Ready",
                fault_code_name(code)
            ),
            Unmet::EcuNotAtRest => write!(f, "the ECU reports the arm moving (EcuStatus AtRest = 0)"),
            Unmet::Missing(id) => write!(f, "no valid {id} this cycle"),
            Unmet::JointOutside { joint, q } => {
                write!(f, "joint {joint} at {q:.4} rad is outside controller.safety's limits")
            }
            Unmet::JointMoving { joint, qd, limit } => write!(
                f,
                "joint {joint} moves at {qd:.3} rad/s (enabling needs below {limit} rad/s, controller.safety.rest_qd_rad_s)"
            ),
            Unmet::ForceStatus(st) => write!(f, "the force sensor {} reports {st:?}, not Ok", SensorId::ForceSensor),
            Unmet::Force { f: n, limit } => write!(
                f,
                "a force of {n:.1} N on the end effector (enabling needs below {limit} N, controller.safety.enable_force_max_n): hands off the arm"
            ),
        }
    }
}

impl Safety {
    /// Disabled: observe; once the operator confirmed, reset a latch that
    /// may be reset, and enable when every condition holds.
    pub(super) fn disabled(&mut self, obs: &Observation) -> Verdict {
        if !self.arm_requested {
            self.unmet = Unmet::NotConfirmed;
            return self.quiet();
        }
        if self.dry_run {
            // Nothing is sent: observe once every sample is there.
            let unmet = self.sample_unmet(obs);
            return match unmet {
                Some(u) => self.wait(u),
                None => {
                    self.enter(State::Enabled);
                    self.quiet()
                }
            };
        }
        let Some(st) = self.last_status else {
            return self.wait(Unmet::NoStatus);
        };
        if matches!(st.state, EcuState::Fault | EcuState::Estop) {
            let resettable = st.fault_code == FAULT_POWER_UP || self.ack_fault == Some(st.fault_code);
            if !resettable {
                return self.trip(Fault::LatchedFault {
                    state: st.state,
                    code: st.fault_code,
                });
            }
            let unmet = Unmet::EcuState {
                state: st.state,
                code: st.fault_code,
            };
            if let Some(v) = self.timed_out(unmet) {
                return v;
            }
            self.unmet = unmet;
            let due = self.since_reset.is_none_or(|n| n >= RESET_RETRY_PERIODS);
            // The ECU resets only at rest: wait for it to say so.
            if due && st.at_rest && self.periods_since_status <= self.limits.status_fresh_periods {
                self.since_reset = Some(0);
                return self.command(Command::ResetFaults, st.fault_code);
            }
            if let Some(n) = self.since_reset.as_mut() {
                *n = n.saturating_add(1);
            }
            return self.quiet();
        }
        let unmet = if st.state != EcuState::Ready {
            Some(Unmet::EcuState {
                state: st.state,
                code: st.fault_code,
            })
        } else if self.periods_since_status > self.limits.status_fresh_periods {
            Some(Unmet::StaleStatus {
                periods: self.periods_since_status,
            })
        } else if !st.at_rest {
            Some(Unmet::EcuNotAtRest)
        } else {
            self.sample_unmet(obs)
        };
        match unmet {
            Some(u) => self.wait(u),
            None => {
                self.enter(State::Arming);
                self.command(Command::Enable, 0)
            }
        }
    }

    /// Not enabling this cycle because of `u`: a fault once the wait is too long.
    fn wait(&mut self, u: Unmet) -> Verdict {
        self.unmet = u;
        self.timed_out(u).unwrap_or_else(|| self.quiet())
    }

    fn timed_out(&mut self, u: Unmet) -> Option<Verdict> {
        (self.periods_in_state > self.limits.ready_timeout_periods).then(|| {
            self.trip(Fault::EcuNotReady {
                periods: self.limits.ready_timeout_periods,
                last: self.last_status.map(|s| s.state),
                unmet: u,
            })
        })
    }

    /// The first enable condition on this cycle's samples that does not hold.
    pub(super) fn sample_unmet(&self, obs: &Observation) -> Option<Unmet> {
        if let Some(id) = SensorId::ALL.into_iter().find(|s| !obs.fresh[s.index()]) {
            return Some(Unmet::Missing(id));
        }
        let q = obs.q?;
        if let Some(Fault::JointLimit { joint, q, .. }) = self.joint_fault(q) {
            return Some(Unmet::JointOutside { joint, q });
        }
        if self.dry_run {
            return None;
        }
        let qd = obs.qd?;
        // (NaN counts as moving.)
        let still = |v: f64| v.abs() < self.limits.rest_qd;
        if let Some(j) = (0..2).find(|&j| !still(qd[j])) {
            return Some(Unmet::JointMoving {
                joint: j as u8 + 1,
                qd: qd[j],
                limit: self.limits.rest_qd,
            });
        }
        let (status, f) = obs.force?;
        if status != ForceStatus::Ok {
            return Some(Unmet::ForceStatus(status));
        }
        let n = f[0].hypot(f[1]);
        let light = n < self.limits.enable_force_max;
        if !light {
            return Some(Unmet::Force {
                f: n,
                limit: self.limits.enable_force_max,
            });
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::safety::test_support::{assert_trips, good, status};
    use crate::safety::{Reaction, SafetyLimits, State};
    use crate::wire::EcuStatus;

    #[test]
    fn arms_only_when_ready_fresh_and_inside_limits() {
        let mut s = Safety::new(SafetyLimits::default(), false);
        s.request_arm();
        // Not ready yet.
        assert_eq!(s.observe(&good(0, Some(EcuState::Init))).state, State::Disabled);
        // Ready but one sensor id missing.
        let mut o = good(1, Some(EcuState::Ready));
        o.fresh[SensorId::PsdCamera.index()] = false;
        assert_eq!(s.observe(&o).state, State::Disabled);
        // Ready, all fresh, but a joint outside its limits.
        let mut o = good(2, None);
        o.q = Some([3.0, 0.0]);
        assert_eq!(s.observe(&o).state, State::Disabled);
        // Everything fine: arm.
        let v = s.observe(&good(3, None));
        assert_eq!((v.state, v.command), (State::Arming, Some(Command::Enable)));
    }

    #[test]
    fn not_arming_without_request() {
        let mut s = Safety::new(SafetyLimits::default(), false);
        for k in 0..10 {
            assert_eq!(s.observe(&good(k, Some(EcuState::Ready))).state, State::Disabled);
        }
    }

    /// A machine confirmed by the operator, fed `o` until it stops waiting
    /// or `n` cycles; returns the last verdict.
    fn confirmed_until(n: u64, o: impl Fn(u64) -> Observation) -> (Safety, Verdict) {
        let mut s = Safety::new(SafetyLimits::default(), false);
        s.request_arm();
        let mut v = s.observe(&o(0));
        for k in 1..n {
            if v.command.is_some() || v.state != State::Disabled {
                break;
            }
            v = s.observe(&o(k));
        }
        (s, v)
    }

    #[test]
    fn enabling_while_the_arm_moves_is_refused_and_the_timeout_names_it() {
        let moving = |k| Observation {
            qd: Some([0.0, 0.2]),
            ..good(k, Some(EcuState::Ready))
        };
        let (s, v) = confirmed_until(50, moving);
        assert_eq!((v.state, v.command), (State::Disabled, None), "no Enable while moving");
        assert!(
            matches!(s.unmet(), Unmet::JointMoving { joint: 2, .. }),
            "{:?}",
            s.unmet()
        );
        // The ECU's own judgement counts too.
        let ecu_moving = |k| Observation {
            status: Some(EcuStatus {
                at_rest: false,
                ..status(EcuState::Ready)
            }),
            ..good(k, None)
        };
        let (s, v) = confirmed_until(50, ecu_moving);
        assert_eq!(v.command, None);
        assert_eq!(s.unmet(), Unmet::EcuNotAtRest);
        // After ready_timeout the fault names the condition.
        let limits = SafetyLimits {
            ready_timeout_periods: 10,
            ..Default::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        let mut v = s.observe(&moving(0));
        for k in 1..20 {
            v = s.observe(&moving(k));
            if v.state == State::Faulted {
                break;
            }
        }
        let f = assert_trips(v, false);
        assert!(f.to_string().contains("joint 2 moves at 0.200 rad/s"), "{f}");
        assert_eq!(f.reaction(), Reaction::QuickStop);
    }

    #[test]
    fn enabling_with_a_saturated_missing_or_loaded_force_sensor_is_refused() {
        // A sensor that is not Ok, or a force above the force limit, is a
        // fault whatever the state: no Enable, ever.
        for force in [
            (ForceStatus::Saturated, [0.0, 0.0]),
            (ForceStatus::NotAvailable, [0.0, 0.0]),
            (ForceStatus::Ok, [149.0, 0.0]),
        ] {
            let (s, v) = confirmed_until(20, |k| Observation {
                force: Some(force),
                ..good(k, Some(EcuState::Ready))
            });
            assert_eq!(v.state, State::Faulted, "{force:?}");
            assert_ne!(v.command, Some(Command::Enable), "{force:?}");
            let f = s.fault().map(|f| f.to_string()).unwrap_or_default();
            assert!(f.contains("force"), "{force:?}: {f}");
        }
        // A load under the force limit but above the enable limit holds the
        // enable back and says why.
        let (s, v) = confirmed_until(20, |k| Observation {
            force: Some((ForceStatus::Ok, [3.0, 4.0])),
            ..good(k, Some(EcuState::Ready))
        });
        assert_eq!((v.state, v.command), (State::Disabled, None));
        assert_eq!(s.unmet(), Unmet::Force { f: 5.0, limit: 5.0 });
        // A light touch below 5 N does not stop it.
        let (_, v) = confirmed_until(20, |k| Observation {
            force: Some((ForceStatus::Ok, [2.0, -2.0])),
            ..good(k, Some(EcuState::Ready))
        });
        assert_eq!(v.command, Some(Command::Enable));
    }

    #[test]
    fn nothing_is_reset_or_enabled_without_the_operator() {
        let mut s = Safety::new(SafetyLimits::default(), false);
        for k in 0..600 {
            let v = s.observe(&good(k, Some(EcuState::Ready)));
            assert_eq!((v.state, v.command), (State::Disabled, None));
            let v = s.observe(&Observation {
                status: Some(EcuStatus {
                    fault_code: FAULT_POWER_UP,
                    ..status(EcuState::Fault)
                }),
                ..good(k, None)
            });
            assert_eq!((v.state, v.command), (State::Disabled, None));
        }
        assert_eq!(s.unmet(), Unmet::NotConfirmed);
    }

    #[test]
    fn the_power_up_latch_is_reset_on_confirmation_and_other_codes_need_an_acknowledgement() {
        let latched = |code| {
            move |k| Observation {
                status: Some(EcuStatus {
                    fault_code: code,
                    ..status(EcuState::Fault)
                }),
                ..good(k, None)
            }
        };
        let (_, v) = confirmed_until(5, latched(FAULT_POWER_UP));
        assert_eq!((v.command, v.ack_fault), (Some(Command::ResetFaults), FAULT_POWER_UP));
        // CommandTimeout from an earlier run: not without --ack-fault.
        let (_, v) = confirmed_until(5, latched(1));
        let f = assert_trips(v, false);
        assert_eq!(
            f,
            Fault::LatchedFault {
                state: EcuState::Fault,
                code: 1
            }
        );
        assert!(f.to_string().contains("--ack-fault CommandTimeout"), "{f}");
        let mut s = Safety::new(SafetyLimits::default(), false);
        s.acknowledge(1);
        s.request_arm();
        let v = s.observe(&latched(1)(0));
        assert_eq!((v.command, v.ack_fault), (Some(Command::ResetFaults), 1));
        // Not resent every cycle; Ready afterwards: Enable.
        assert_eq!(s.observe(&latched(1)(1)).command, None);
        let v = s.observe(&good(2, Some(EcuState::Ready)));
        assert_eq!((v.state, v.command), (State::Arming, Some(Command::Enable)));
    }
}
