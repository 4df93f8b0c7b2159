//! The torque comparison of a replay: each `TorqueCmd(k)` the replayed loop
//! sends against the logged `TorqueCmd(k)`, in raw steps of `Tau`, and
//! whether `Enable` agrees.

use serde::Serialize;
use srx_driver::frame::Frame;
use srx_driver::messages::{DecodeError, TorqueCmd, TorqueCmdEnable};

/// One raw step of `TorqueCmd.Tau1` / `Tau2` [N m] (the DBC's factor).
pub const TAU_STEP_NM: f64 = srx_driver::messages::TorqueCmd::TAU1.factor;
/// The default tolerance of [`replay`](super::replay()): one raw step of `Tau` [N m].
pub const DEFAULT_TOLERANCE_NM: f64 = TAU_STEP_NM;

/// A `TorqueCmd` as compared: `Enable` and the raw torques.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct TorqueValue {
    /// `Enable` = On.
    pub enable: bool,
    /// Raw `Tau1`, `Tau2` (steps of [`TAU_STEP_NM`]).
    pub raw: [i64; 2],
}

impl TorqueValue {
    /// Decode a `TorqueCmd` frame.
    pub fn of(frame: &Frame) -> Result<Self, DecodeError> {
        let m = TorqueCmd::from_frame(frame)?;
        Ok(TorqueValue {
            enable: m.enable() == TorqueCmdEnable::On,
            raw: [m.tau1_raw(), m.tau2_raw()],
        })
    }

    /// The torques [N m].
    pub fn tau(&self) -> [f64; 2] {
        [self.raw[0] as f64 * TAU_STEP_NM, self.raw[1] as f64 * TAU_STEP_NM]
    }
}

/// The largest deviation of one joint's torque.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct JointDeviation {
    /// max |tau_replayed - tau_logged| [N m].
    pub max_nm: f64,
    /// The cycle where it happened (`None`: no deviation at all).
    pub cycle: Option<u64>,
    /// The replayed torque in that cycle [N m].
    pub replayed_nm: f64,
    /// The logged torque in that cycle [N m].
    pub logged_nm: f64,
}

/// The replayed `TorqueCmd`s against the logged ones.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Comparison {
    /// Cycles with a TorqueCmd on both sides.
    pub cycles_compared: u64,
    /// Per joint.
    pub joints: [JointDeviation; 2],
    /// Cycles in which a joint deviated by more than the tolerance, and the first.
    pub cycles_over_tolerance: u64,
    /// The first cycle over the tolerance.
    pub first_over_tolerance: Option<u64>,
    /// Cycles whose `Enable` differs, and the first.
    pub enable_mismatches: u64,
    /// The first cycle whose `Enable` differs.
    pub first_enable_mismatch: Option<u64>,
    /// Logged TorqueCmds the replay did not send, and the first cycle.
    pub missing_in_replay: u64,
    /// The first cycle with a logged TorqueCmd the replay did not send.
    pub first_missing_in_replay: Option<u64>,
    /// TorqueCmds the replay sent that the log does not have, and the first cycle.
    pub missing_in_log: u64,
    /// The first cycle with a replayed TorqueCmd the log does not have.
    pub first_missing_in_log: Option<u64>,
    /// The log ends inside this cycle, before its TorqueCmd (not compared).
    pub cut_off_cycle: Option<u64>,
}

impl Comparison {
    pub(super) fn compare(&mut self, k: u64, replayed: &TorqueValue, logged: &TorqueValue, tolerance: f64) {
        self.cycles_compared += 1;
        let mut over = false;
        for j in 0..2 {
            let steps = replayed.raw[j].abs_diff(logged.raw[j]);
            let dev = steps as f64 * TAU_STEP_NM;
            let d = &mut self.joints[j];
            if steps > 0 && dev > d.max_nm {
                *d = JointDeviation {
                    max_nm: dev,
                    cycle: Some(k),
                    replayed_nm: replayed.tau()[j],
                    logged_nm: logged.tau()[j],
                };
            }
            over |= exceeds(dev, tolerance);
        }
        if over {
            self.cycles_over_tolerance += 1;
            self.first_over_tolerance.get_or_insert(k);
        }
        if replayed.enable != logged.enable {
            self.enable_mismatches += 1;
            self.first_enable_mismatch.get_or_insert(k);
        }
    }

    /// The largest deviation over both joints [N m].
    pub fn max_deviation_nm(&self) -> f64 {
        self.joints[0].max_nm.max(self.joints[1].max_nm)
    }
}

/// `dev > tolerance`, with room for the decimal tolerance not being exactly
/// a multiple of the step in binary (1e-3 vs 1 * 0.001).
fn exceeds(dev: f64, tolerance: f64) -> bool {
    dev > tolerance + TAU_STEP_NM * 1e-6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tau_step_is_the_dbc_factor() {
        let mut m = TorqueCmd::new(TorqueCmdEnable::On, 0.0, 0.0).unwrap();
        m.set_tau1_raw(1).unwrap();
        assert_eq!(m.tau1(), TAU_STEP_NM);
    }

    #[test]
    fn one_raw_step_is_within_the_default_tolerance_and_two_are_not() {
        assert!(!exceeds(TAU_STEP_NM, DEFAULT_TOLERANCE_NM));
        assert!(!exceeds(1.0 * 0.001, 1e-3));
        assert!(exceeds(2.0 * TAU_STEP_NM, DEFAULT_TOLERANCE_NM));
        assert!(exceeds(TAU_STEP_NM, 0.0));
        assert!(!exceeds(0.0, 0.0));
    }
}
