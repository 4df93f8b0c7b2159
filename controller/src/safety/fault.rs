//! The typed faults ([`Fault`]), the bus problems among them ([`BusFault`]),
//! and how the arm is stopped on each ([`Fault::reaction`], a [`Reaction`]).
//! Their one-line messages are in `message.rs`.

use super::Unmet;
use crate::wire::{Command, EcuState, ForceStatus, SensorId};

/// A bus-level problem, as a `Copy` summary of the driver's `BusError`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BusFault {
    /// The CAN controller went bus-off.
    BusOff,
    /// The CAN controller is error-passive.
    ErrorPassive,
    /// The CAN controller restarted after bus-off.
    Restarted,
    /// An error frame with these class bits.
    ErrorFrame {
        /// The error class bits (`CAN_ERR_*` in the error frame's id).
        class: u32,
    },
    /// Transmit buffer full: bus overloaded or nobody acknowledges.
    TxBufferFull,
    /// The bus is closed (memory bus without peers).
    Closed,
    /// The interface went down (ENETDOWN) or disappeared (ENODEV) under the run.
    InterfaceDown,
    /// An operating-system error on send or receive.
    Io,
    /// A frame we built could not be encoded (a bug or a limit above the DBC range).
    Encode,
}

impl BusFault {
    /// Classify a driver bus error.
    pub fn from_error(e: &srx_driver::bus::BusError) -> Self {
        use srx_driver::bus::BusError as E;
        match e {
            E::BusOff { .. } => BusFault::BusOff,
            E::ErrorPassive { .. } => BusFault::ErrorPassive,
            E::Restarted { .. } => BusFault::Restarted,
            E::ErrorFrame { class, .. } => BusFault::ErrorFrame { class: *class },
            E::TxBufferFull { .. } => BusFault::TxBufferFull,
            E::Closed { .. } => BusFault::Closed,
            E::InterfaceDown { .. } | E::NoSuchInterface { .. } => BusFault::InterfaceDown,
            _ => BusFault::Io,
        }
    }
}

/// How the controller stops the arm on a fault ([`Fault::reaction`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reaction {
    /// The ECU's braking can be trusted (its encoders and itself are fine):
    /// ControllerCmd QuickStop, the ECU brakes to rest on its own encoders
    /// (SS1), then torque off, latched in Fault ControllerStop.
    QuickStop,
    /// The encoders or the ECU itself are in doubt, so braking on them is
    /// too: ControllerCmd Disable, torque off at once (STO).
    TorqueOff,
    /// Someone else is on the bus, or the controller is dying: ControllerCmd
    /// EmergencyStop (a quick stop if enabled, then Estop, latched).
    EmergencyStop,
}

impl Reaction {
    /// The ControllerCmd that carries it out.
    pub fn command(self) -> Command {
        match self {
            Reaction::QuickStop => Command::QuickStop,
            Reaction::TorqueOff => Command::Disable,
            Reaction::EmergencyStop => Command::EmergencyStop,
        }
    }
    /// Short name for messages.
    pub fn name(self) -> &'static str {
        match self {
            Reaction::QuickStop => "quick stop",
            Reaction::TorqueOff => "torque off",
            Reaction::EmergencyStop => "emergency stop",
        }
    }
}

/// Why the controller stopped driving the arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// No valid frame of a sensor id for `periods` consecutive periods.
    MissingFrames {
        /// The sensor message that stayed missing.
        id: SensorId,
        /// Consecutive periods without a valid frame of it.
        periods: u32,
        /// The first cycle of those periods.
        since_cycle: u64,
    },
    /// Too many E2E errors of one id inside the window.
    E2eErrors {
        /// The sensor message whose frames failed the E2E check.
        id: SensorId,
        /// Frames that failed (CRC, counter or length) inside the window.
        errors: u32,
        /// Length of the window \[periods\].
        window: u32,
    },
    /// A sensor value that is NaN, infinite or out of its limit.
    BadValue {
        /// The sensor message the value came in.
        id: SensorId,
        /// The DBC name of the signal, e.g. `Qd1`.
        signal: &'static str,
        /// The decoded value, in the signal's unit.
        value: f64,
        /// The largest allowed magnitude, in the signal's unit.
        limit: f64,
    },
    /// A joint outside its limits (`controller.safety.q_min_rad`,
    /// `q_max_rad`). Reaction: QuickStop.
    JointLimit {
        /// The joint, 1 or 2.
        joint: u8,
        /// Its measured angle \[rad\].
        q: f64,
        /// The lower limit \[rad\].
        min: f64,
        /// The upper limit \[rad\].
        max: f64,
    },
    /// The force sensor reports a status other than Ok: Fault, Saturated
    /// (over its range: the reading is the range, not the force) or
    /// NotAvailable (no measurement). Reaction: QuickStop.
    ForceSensorFault {
        /// The status it reports.
        status: ForceStatus,
    },
    /// The measured force |F| is above `controller.safety.force_max_n`.
    /// Reaction: QuickStop.
    ForceLimit {
        /// |F| \[N\].
        force: f64,
        /// The limit \[N\].
        limit: f64,
    },
    /// The tip speed in the human region exceeded
    /// `controller.safety.tip_speed_max_m_s` by more than
    /// `tip_speed_tolerance_m_s`, the speed limiter notwithstanding (a push
    /// harder than it may brake). Reaction: QuickStop.
    TipSpeed {
        /// The tip speed |J_r(q) qdot| \[m/s\].
        speed: f64,
        /// The limit \[m/s\].
        limit: f64,
        /// The tolerance above the limit \[m/s\].
        tolerance: f64,
    },
    /// A force on the tip above `controller.safety.contact_force_max_n`
    /// while the law is in the robot region and no hand holds the handle's
    /// enabling switch (nor let go of it within `enabling_grace_s`): a
    /// collision, or a person in the robot's way. Reaction: QuickStop.
    Contact {
        /// |F| \[N\].
        force: f64,
        /// The limit \[N\].
        limit: f64,
    },
    /// The handle's 3-position enabling switch was squeezed past its middle
    /// position (ISO 10218: the panic position of an enabling device).
    /// Reaction: QuickStop.
    HandlePressedThrough,
    /// The value of a sensor id that the law would use is older than
    /// `controller.safety.sample_age_max_s`. Reaction: TorqueOff when `id`
    /// is JointState or JointVelocity (the joint frames), else QuickStop.
    SampleAge {
        /// The sensor message.
        id: SensorId,
        /// How old its latest valid value is \[periods\].
        age_periods: u32,
        /// The largest age allowed \[periods\].
        limit_periods: u32,
        /// The period \[s\] (for the message).
        period_s: f64,
    },
    /// More frames of a sensor id missing inside the window than
    /// `controller.safety.missing_max_in_window` (not necessarily in a row).
    /// Reaction: TorqueOff when `id` is JointState or JointVelocity (the
    /// joint frames), else QuickStop.
    MissingFrameRate {
        /// The sensor message.
        id: SensorId,
        /// Frames missing inside the window.
        missing: u32,
        /// The window \[periods\] (`controller.safety.missing_window_periods`).
        window: u32,
    },
    /// The encoder positions disagree with the integral of the joint
    /// velocities over `controller.safety.encoder_window_s` by more than
    /// `encoder_tolerance_rad`: one of JointState and JointVelocity is wrong.
    /// Reaction: TorqueOff.
    EncoderMismatch {
        /// The joint, 1 or 2.
        joint: u8,
        /// (q_k - q_{k-W}) - the integral of qdot over the window \[rad\].
        residual: f64,
        /// The tolerance \[rad\].
        tolerance: f64,
        /// The window \[periods\].
        window: u32,
    },
    /// A joint signal stays frozen (the same value, frame after valid
    /// frame) while the other one says the joint moved more than
    /// `controller.safety.encoder_frozen_rad`: a position frozen while the
    /// velocity says it moves, or a velocity frozen while the position
    /// moves otherwise. Reaction: TorqueOff.
    EncoderFrozen {
        /// The frozen signal's DBC name: `Q1`, `Q2` (JointState) or `Qd1`, `Qd2` (JointVelocity).
        signal: &'static str,
        /// How long it has been frozen \[periods\].
        periods: u32,
        /// The motion the other signal implies meanwhile \[rad\].
        implied: f64,
        /// The limit \[rad\].
        limit: f64,
    },
    /// The law asked for more torque than allowed (`controller.safety.torque_max_nm`).
    /// Reaction: QuickStop.
    TorqueOverLimit {
        /// The joint, 1 or 2.
        joint: u8,
        /// The torque the law asked for \[N m\].
        tau: f64,
        /// The largest allowed magnitude \[N m\] (`controller.safety.torque_max_nm`).
        limit: f64,
    },
    /// The law produced a NaN or infinite torque.
    TorqueNotFinite {
        /// The joint, 1 or 2.
        joint: u8,
    },
    /// The ECU reports Fault or Estop.
    EcuFault {
        /// The state the ECU reports (Fault or Estop).
        state: EcuState,
        /// The fault code in its EcuStatus (0x300).
        code: u8,
    },
    /// The ECU left Enabled without being told (now in `state`).
    EcuLeftEnabled {
        /// The state the ECU reports instead of Enabled.
        state: EcuState,
    },
    /// No EcuStatus for `periods` periods.
    EcuSilent {
        /// Periods since the last EcuStatus.
        periods: u32,
    },
    /// The conditions for Enable were not met in time after the operator
    /// confirmed (`ready_timeout_s`).
    EcuNotReady {
        /// Periods waited.
        periods: u32,
        /// The state of the last EcuStatus seen; `None` if none came.
        last: Option<EcuState>,
        /// The condition that was not met.
        unmet: Unmet,
    },
    /// Before enabling, the ECU is latched in Fault or Estop with a fault
    /// code the operator has not acknowledged (`--ack-fault NAME`).
    LatchedFault {
        /// Fault or Estop.
        state: EcuState,
        /// The fault code.
        code: u8,
    },
    /// RejectedLimit or RejectedState rose while arming or enabled (the
    /// ECU refused a command on its own terms: the controller and the ECU
    /// disagree), or RejectedCrc / RejectedCounter did with
    /// `rejected_max_in_window` = 0. A rejected command leaves an old
    /// torque applied.
    EcuRejected {
        /// The EcuStatus counter, e.g. `RejectedCrc`.
        counter: &'static str,
        /// Its value before.
        from: u8,
        /// Its value now.
        to: u8,
    },
    /// More commands rejected as damaged or out of their cycle (EcuStatus
    /// RejectedCrc + RejectedCounter) within `rejected_window_periods` than
    /// `rejected_max_in_window`: isolated ones are lost commands (the ECU
    /// keeps the previous torque for that cycle, as for a command that never
    /// arrived), more are a bus or timing problem.
    EcuRejectedRate {
        /// Rejections counted inside the window.
        rejected: u32,
        /// The window \[periods\].
        window: u32,
        /// The limit (`controller.safety.rejected_max_in_window`).
        max: u32,
    },
    /// A rejection counter of the ECU stands at its wire maximum (127)
    /// while arming or enabled: further rejections can no longer be seen.
    EcuCounterSaturated {
        /// The EcuStatus counter, e.g. `RejectedCounter`.
        counter: &'static str,
    },
    /// The torque the ECU applies (JointState.TauEcho1, JointVelocity.TauEcho2) differs from the torque the
    /// controller commanded for `echo_mismatch_cycles` cycles in a row.
    TorqueEcho {
        /// The joint, 1 or 2.
        joint: u8,
        /// The torque commanded for the cycle before \[N m\].
        commanded: f64,
        /// The torque echoed \[N m\].
        echoed: f64,
        /// Cycles in a row that mismatched.
        cycles: u32,
    },
    /// Several EcuStatus frames in a row failed their E2E check (CRC, a
    /// repeated or skipped AliveCounter).
    StatusE2e {
        /// Bad statuses in a row.
        in_row: u32,
    },
    /// The ECU did not report Enabled in time after Enable.
    EcuDidNotEnable {
        /// Periods waited for Enabled after Enable.
        periods: u32,
        /// The state of the last EcuStatus seen; `None` if none came.
        last: Option<EcuState>,
    },
    /// A bus error.
    Bus(BusFault),
    /// A frame only a bus master sends (TorqueCmd, Sync, ControllerCmd)
    /// arrived: a second master or a spoofer is on the bus.
    ForeignMaster {
        /// The CAN id of the frame that arrived.
        id: u32,
    },
    /// The loop ended `cycles` periods in a row after their end (realtime):
    /// it cannot keep up (`controller.cycle.max_consecutive_overruns`).
    Overruns {
        /// Cycles in a row that overran.
        cycles: u32,
    },
    /// A joint's drive reports or shows a fault ([`crate::backend`]): its
    /// joint, node and the vendor's error name.
    Drive(crate::backend::DriveFault),
}

impl Fault {
    /// How the arm is stopped on this fault: [`Reaction::QuickStop`] where
    /// the ECU's braking on its own encoders can be trusted,
    /// [`Reaction::TorqueOff`] where the encoders or the ECU are in doubt
    /// (joint frames missing, bad or out of range, the torque echo, an ECU
    /// internal fault), [`Reaction::EmergencyStop`] for a foreign master.
    pub fn reaction(&self) -> Reaction {
        let joint_frames = |id: SensorId| {
            if matches!(id, SensorId::JointState | SensorId::JointVelocity) {
                Reaction::TorqueOff
            } else {
                Reaction::QuickStop
            }
        };
        match *self {
            Fault::MissingFrames { id, .. }
            | Fault::E2eErrors { id, .. }
            | Fault::BadValue { id, .. }
            | Fault::SampleAge { id, .. }
            | Fault::MissingFrameRate { id, .. } => joint_frames(id),
            Fault::TorqueEcho { .. } | Fault::EncoderMismatch { .. } | Fault::EncoderFrozen { .. } => {
                Reaction::TorqueOff
            }
            // A drive in doubt is set idle: its own braking is not trusted.
            Fault::Drive(_) => Reaction::TorqueOff,
            // FaultCode 7: the ECU cannot trust itself (it has cut the torque already).
            Fault::EcuFault { code: 7, .. } => Reaction::TorqueOff,
            Fault::ForeignMaster { .. } => Reaction::EmergencyStop,
            Fault::JointLimit { .. }
            | Fault::ForceSensorFault { .. }
            | Fault::ForceLimit { .. }
            | Fault::TipSpeed { .. }
            | Fault::Contact { .. }
            | Fault::HandlePressedThrough
            | Fault::TorqueOverLimit { .. }
            | Fault::TorqueNotFinite { .. }
            | Fault::EcuFault { .. }
            | Fault::EcuLeftEnabled { .. }
            | Fault::EcuSilent { .. }
            | Fault::EcuNotReady { .. }
            | Fault::LatchedFault { .. }
            | Fault::EcuDidNotEnable { .. }
            | Fault::EcuRejected { .. }
            | Fault::EcuRejectedRate { .. }
            | Fault::EcuCounterSaturated { .. }
            | Fault::StatusE2e { .. }
            | Fault::Bus(_)
            | Fault::Overruns { .. } => Reaction::QuickStop,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reactions_brake_where_the_encoders_are_trusted_and_cut_the_torque_where_not() {
        let missing = |id| Fault::MissingFrames {
            id,
            periods: 3,
            since_cycle: 0,
        };
        assert_eq!(missing(SensorId::ForceSensor).reaction(), Reaction::QuickStop);
        assert_eq!(missing(SensorId::PsdCamera).reaction(), Reaction::QuickStop);
        for id in [SensorId::JointState, SensorId::JointVelocity] {
            assert_eq!(missing(id).reaction(), Reaction::TorqueOff, "{id}");
        }
        assert_eq!(
            Fault::EcuFault {
                state: EcuState::Fault,
                code: 7
            }
            .reaction(),
            Reaction::TorqueOff
        );
        assert_eq!(Fault::ForeignMaster { id: 0x44 }.reaction(), Reaction::EmergencyStop);
        assert_eq!(
            Fault::ForeignMaster { id: 0x44 }.reaction().command(),
            Command::EmergencyStop
        );
        assert_eq!(Fault::Bus(BusFault::BusOff).reaction(), Reaction::QuickStop);
    }
}
