//! What the unit tests of the safety modules share: an ECU status, an
//! observation where everything is fine, and a machine driven to Enabled.

use super::{Fault, Observation, Safety, SafetyLimits, State, Verdict};
use crate::wire::{Command, EcuState, EcuStatus, ForceStatus, SensorId};

/// An EcuStatus in `state`: no fault, no rejections, at rest.
pub(super) fn status(state: EcuState) -> EcuStatus {
    EcuStatus {
        state,
        fault_code: 0,
        rejected_crc: 0,
        rejected_counter: 0,
        rejected_limit: 0,
        rejected_state: 0,
        rejected_auth: 0,
        command_timeouts: 0,
        torque_active: false,
        at_rest: true,
        alive_counter: 0,
        lost: 0,
    }
}

/// Cycle `cycle` with every sample fresh and fine (and an EcuStatus in `st`, if given).
pub(super) fn good(cycle: u64, st: Option<EcuState>) -> Observation {
    Observation {
        cycle,
        fresh: [true; SensorId::COUNT],
        status: st.map(status),
        q: Some([0.1, 0.2]),
        qd: Some([0.0, 0.0]),
        force: Some((ForceStatus::Ok, [1.0, -1.0])),
        psd: Some([0.5, 0.5]),
        echo: Some([0.0, 0.0]),
        ..Default::default()
    }
}

/// Drive a machine to Enabled; returns the next cycle number.
pub(super) fn enabled(dry_run: bool) -> (Safety, u64) {
    let mut s = Safety::new(SafetyLimits::default(), dry_run);
    assert_eq!(s.observe(&good(0, Some(EcuState::Init))).state, State::Disabled);
    s.request_arm();
    let v = s.observe(&good(1, Some(EcuState::Ready)));
    if dry_run {
        assert_eq!((v.state, v.command, v.torque_allowed), (State::Enabled, None, false));
        return (s, 2);
    }
    assert_eq!((v.state, v.command), (State::Arming, Some(Command::Enable)));
    assert!(!v.torque_allowed);
    assert_eq!(s.observe(&good(2, None)).state, State::Arming);
    let v = s.observe(&good(3, Some(EcuState::Enabled)));
    assert_eq!(v.state, State::Enabled);
    assert!(v.torque_allowed);
    (s, 4)
}

/// Asserts that `v` is a fault's verdict (its reaction sent unless `dry`); the fault.
pub(super) fn assert_trips(v: Verdict, dry: bool) -> Fault {
    assert_eq!(v.state, State::Faulted);
    assert!(!v.torque_allowed);
    let f = v.new_fault.expect("a fault");
    assert_eq!(v.command, if dry { None } else { Some(f.reaction().command()) });
    f
}

/// An observation of an arm at q moving with qd, everything else good.
pub(super) fn moving(cycle: u64, q: [f64; 2], qd: [f64; 2]) -> Observation {
    Observation {
        q: Some(q),
        qd: Some(qd),
        ..good(cycle, Some(EcuState::Enabled))
    }
}
