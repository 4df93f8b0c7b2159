//! The one-line messages of the faults (`Display` for [`Fault`]): what
//! happened, which frame or signal, which limit of the configuration, and
//! what to check. Tests and the documentation quote them: change them with care.
//!
//! One `match` over every fault, so that the compiler finds a fault without
//! a message; its arms are grouped as the faults are (sensor frames, the
//! arm's limits, the encoders, the torque, the ECU, the bus, the loop), and
//! what a message works out (a frame's name, what a status means) is in the
//! small functions below it.

use super::{BusFault, Fault};
use crate::wire::{EcuState, ForceStatus, SensorId, fault_code_name};
use std::fmt;

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            // The sensor frames and their values.
            Fault::MissingFrames {
                id,
                periods,
                since_cycle,
            } => write!(
                f,
                "sensor frames missing: no valid {id} for {periods} periods (since cycle {since_cycle}; controller.safety.missing_frame_periods); is the ECU running and answering Sync?"
            ),
            Fault::E2eErrors { id, errors, window } => write!(
                f,
                "E2E errors on {id}: {errors} bad frames (CRC, counter or length) within {window} periods; check the bus and the sender"
            ),
            Fault::BadValue {
                id,
                signal,
                value,
                limit,
            } => write!(
                f,
                "value out of range in {id}: {signal} = {value} (limit {limit}{})",
                limit_setting(signal)
            ),
            Fault::SampleAge {
                id,
                age_periods,
                limit_periods,
                period_s,
            } => write!(
                f,
                "sample too old: the latest valid {id} is {:.1} ms old, more than controller.safety.sample_age_max_s = {:.1} ms",
                ms(age_periods, period_s),
                ms(limit_periods, period_s)
            ),
            Fault::MissingFrameRate { id, missing, window } => write!(
                f,
                "sensor frames missing: {missing} {id} frames missing within {window} periods \
                 (controller.safety.missing_max_in_window, missing_window_periods); check the bus and the ECU's load"
            ),

            // The arm's limits: joints, force, tip speed, contact.
            Fault::JointLimit { joint, q, min, max } => write!(
                f,
                "joint {joint} at {q:.4} rad is outside its limits [{min}, {max}] rad (controller.safety.q_min_rad, q_max_rad)"
            ),
            Fault::ForceSensorFault { status } => write!(
                f,
                "force sensor {} reports Status={status:?}: {}",
                SensorId::ForceSensor,
                force_status_meaning(status)
            ),
            Fault::ForceLimit { force, limit } => write!(
                f,
                "force at the tip |F| = {force:.1} N exceeds controller.safety.force_max_n = {limit} N"
            ),
            Fault::TipSpeed {
                speed,
                limit,
                tolerance,
            } => write!(
                f,
                "tip speed {speed:.3} m/s where a person may be (the human region, a hand on the handle or a force at the tip) \
                 exceeds controller.safety.tip_speed_max_m_s = {limit} m/s by more than tip_speed_tolerance_m_s = {tolerance} m/s \
                 (pushed harder than the speed limiter brakes)"
            ),
            Fault::HandlePressedThrough => write!(
                f,
                "the handle's enabling switch was pressed through (its panic position, ISO 10218): protective stop; \
                 release it and hold it in the middle to guide"
            ),
            Fault::Contact { force, limit } => write!(
                f,
                "contact in the robot region: |F| = {force:.1} N at the tip exceeds controller.safety.contact_force_max_n = {limit} N \
                 and no hand holds the handle's enabling switch"
            ),

            // The encoders.
            Fault::EncoderMismatch {
                joint,
                residual,
                tolerance,
                window,
            } => write!(
                f,
                "encoder mismatch on joint {joint}: JointState (0x080) moved {residual:+.4} rad more than the integral of \
                 JointVelocity (0x081) over {window} periods, beyond controller.safety.encoder_tolerance_rad = {tolerance} rad"
            ),
            Fault::EncoderFrozen {
                signal,
                periods,
                implied,
                limit,
            } => {
                let (frozen, other) = frozen_and_other(signal);
                write!(
                    f,
                    "frozen encoder value: {signal} ({frozen}) has not changed for {periods} periods while {other} implies {implied:+.4} rad of motion, \
                     beyond controller.safety.encoder_frozen_rad = {limit} rad"
                )
            }

            // The torque: the law's and the ECU's echo of it.
            Fault::TorqueOverLimit { joint, tau, limit } => write!(
                f,
                "commanded torque over limit: tau{joint} = {tau:.3} N m exceeds {limit} N m (controller.safety.torque_max_nm)"
            ),
            Fault::TorqueNotFinite { joint } => {
                write!(f, "the control law produced a non-finite torque for joint {joint}")
            }
            Fault::TorqueEcho {
                joint,
                commanded,
                echoed,
                cycles,
            } => {
                let frame = echo_frame(joint);
                write!(
                    f,
                    "torque echo mismatch on joint {joint}: commanded {commanded:.3} N m, the ECU applies {echoed:.3} N m ({}.TauEcho{joint} (0x{:03X}), {cycles} cycles in a row); the amplifiers do not do what they are told",
                    frame.name(),
                    frame.can_id()
                )
            }

            // The ECU: its state, its status frames, the commands it rejected.
            Fault::EcuFault { state, code } => write!(
                f,
                "ECU reports {state:?} with fault code {code} ({}) in EcuStatus (0x300)",
                fault_code_name(code)
            ),
            Fault::EcuLeftEnabled { state } => write!(
                f,
                "ECU left Enabled without a command (EcuStatus 0x300 reports {state:?})"
            ),
            Fault::EcuSilent { periods } => write!(
                f,
                "no EcuStatus (0x300) for {periods} periods: the ECU is silent or its status is lost"
            ),
            Fault::EcuNotReady { periods, last, unmet } => write!(
                f,
                "not enabled within {periods} periods of the confirmation: {unmet} (last EcuStatus: {}); is an ECU on this bus, the arm at rest and nobody touching it?",
                StateName(last)
            ),
            Fault::LatchedFault { state, code } => write!(
                f,
                "the ECU is latched in {state:?} with fault code {code} ({name}) from before this run; find its cause, and when the arm is safe acknowledge it: --ack-fault {name}",
                name = fault_code_name(code)
            ),
            Fault::EcuDidNotEnable { periods, last } => write!(
                f,
                "the ECU did not report Enabled within {periods} periods after Enable (last EcuStatus: {})",
                StateName(last)
            ),
            Fault::EcuRejected { counter, from, to } => write!(
                f,
                "the ECU rejected commands: EcuStatus {counter} rose from {from} to {to} (a rejected command leaves an old torque applied); check the bus and the controller's timing"
            ),
            Fault::EcuRejectedRate { rejected, window, max } => write!(
                f,
                "the ECU rejected {rejected} commands as damaged or out of their cycle (EcuStatus RejectedCrc + RejectedCounter) within {window} periods, more than controller.safety.rejected_max_in_window = {max}; check the bus (errors, load, a node sending on the controller's ids) and the controller's timing"
            ),
            Fault::EcuCounterSaturated { counter } => write!(
                f,
                "EcuStatus {counter} stands at 127, its largest value: the ECU's further rejections cannot be seen; power-cycle the ECU to reset its counters"
            ),
            Fault::StatusE2e { in_row } => write!(
                f,
                "{in_row} EcuStatus (0x300) frames in a row failed their E2E check (CRC or alive counter): the ECU's reports cannot be trusted"
            ),

            // The bus, and who else is on it.
            Fault::Bus(b) => bus_message(b, f),
            Fault::ForeignMaster { id } => write!(
                f,
                "foreign frame 0x{id:03X} ({}) on the bus: another master or a spoofer is sending; this controller's own frames do not loop back",
                master_frame_name(id)
            ),

            // The loop itself.
            Fault::Drive(d) => write!(f, "{d}"),
            Fault::Overruns { cycles } => write!(
                f,
                "the loop overran its period {cycles} cycles in a row (controller.cycle.max_consecutive_overruns): \
                 it cannot keep up on this machine; look at the compute times in the statistics, the load, and SCHED_FIFO"
            ),
        }
    }
}

/// The bus faults' messages.
fn bus_message(b: BusFault, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    match b {
        BusFault::BusOff => write!(f, "bus error: bus-off; check wiring, termination and bitrate"),
        BusFault::ErrorPassive => write!(f, "bus error: error-passive; check wiring, termination and bitrate"),
        BusFault::Restarted => write!(f, "bus error: the CAN controller restarted after bus-off"),
        BusFault::ErrorFrame { class } => write!(f, "bus error: CAN error frame, class 0x{class:08X}"),
        BusFault::TxBufferFull => write!(
            f,
            "bus error: transmit buffer full (bus overloaded or no node acknowledges)"
        ),
        BusFault::Closed => write!(f, "bus error: the bus is closed (no other endpoint)"),
        BusFault::InterfaceDown => write!(
            f,
            "bus error: the CAN interface went down or disappeared; bring it up ('ip link set up IFACE') and start a new run"
        ),
        BusFault::Io => write!(
            f,
            "bus error: an operating-system error on send or receive (the log line before this one has the details)"
        ),
        BusFault::Encode => write!(f, "a command frame could not be encoded (value outside the DBC range)"),
    }
}

/// The setting behind a signal's limit in [`Fault::BadValue`], when it has
/// one (joint velocities; the other signals' limit is finiteness).
fn limit_setting(signal: &str) -> &'static str {
    if signal.starts_with("Qd") {
        ", controller.safety.qd_max_rad_s"
    } else {
        ""
    }
}

/// `periods` periods of `period_s` seconds, in milliseconds.
fn ms(periods: u32, period_s: f64) -> f64 {
    periods as f64 * period_s * 1e3
}

/// What a force sensor status other than Ok means for the limits.
fn force_status_meaning(status: ForceStatus) -> &'static str {
    match status {
        ForceStatus::Saturated => "the force is beyond its range, the reading is not the force",
        ForceStatus::NotAvailable => "no force measurement, so no force or contact limit can be kept",
        _ => "the sensor reports a fault",
    }
}

/// For a frozen signal's DBC name (`Q1`, `Qd2`, ...): the frame it comes
/// in, and what says the joint moves meanwhile.
fn frozen_and_other(signal: &str) -> (SensorId, &'static str) {
    if signal.starts_with("Qd") {
        (SensorId::JointVelocity, "JointState")
    } else {
        (SensorId::JointState, "the integral of JointVelocity")
    }
}

/// The frame that carries joint `joint`'s torque echo (TauEcho1 in
/// JointState, TauEcho2 in JointVelocity).
fn echo_frame(joint: u8) -> SensorId {
    if joint == 1 {
        SensorId::JointState
    } else {
        SensorId::JointVelocity
    }
}

/// The name of a master-only frame by its CAN id.
fn master_frame_name(id: u32) -> &'static str {
    match id {
        crate::wire::TORQUE_CMD_ID => "TorqueCmd",
        crate::wire::SYNC_ID => "Sync",
        crate::wire::CONTROLLER_CMD_ID => "ControllerCmd",
        _ => "?",
    }
}

/// The state of the last EcuStatus, or that none came; formats without allocating.
struct StateName(Option<EcuState>);

impl fmt::Display for StateName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            None => f.write_str("none received"),
            Some(s) => write!(f, "{s:?}"),
        }
    }
}
