//! Frames for test doubles of the ECU, and decoders of what the controller
//! sends. The controller itself only builds `Sync`, `ControllerCmd` and
//! `TorqueCmd` (`srx_controller::wire`) and classifies what it receives; the
//! ECU's side lives here, built from contract A's generated messages.

use srx_controller::wire::{EcuState, EncodeError, ForceStatus, HandleSwitch};
use srx_driver::frame::Frame;
use srx_driver::messages::{self as msg, EcuStatusState, ForceSensorStatus, PsdCameraSpotValid, TorqueCmdEnable};

/// `JointState` for cycle `k`, torque echo of joint 1 zero.
pub fn joint_state(cycle: u64, q: [f64; 2]) -> Result<Frame, EncodeError> {
    joint_state_echo(cycle, q, 0.0)
}

/// `JointState` for cycle `k` with `tau_echo1`, the joint-1 torque applied \[N m\].
pub fn joint_state_echo(cycle: u64, q: [f64; 2], tau_echo1: f64) -> Result<Frame, EncodeError> {
    Ok(msg::JointState::new(q[0], q[1], tau_echo1)?.sealed(cycle).to_frame())
}

/// `JointVelocity` for cycle `k`, torque echo of joint 2 zero.
pub fn joint_velocity(cycle: u64, qd: [f64; 2]) -> Result<Frame, EncodeError> {
    joint_velocity_echo(cycle, qd, 0.0)
}

/// `JointVelocity` for cycle `k` with `tau_echo2`, the joint-2 torque applied \[N m\].
pub fn joint_velocity_echo(cycle: u64, qd: [f64; 2], tau_echo2: f64) -> Result<Frame, EncodeError> {
    Ok(msg::JointVelocity::new(qd[0], qd[1], tau_echo2)?
        .sealed(cycle)
        .to_frame())
}

/// `ForceSensor` for cycle `k`, the handle's enabling switch released.
pub fn force_sensor(cycle: u64, status: ForceStatus, f: [f64; 2]) -> Result<Frame, EncodeError> {
    force_sensor_with_handle(cycle, status, HandleSwitch::Released, f)
}

/// `ForceSensor` for cycle `k` with the handle's enabling switch in `handle`.
pub fn force_sensor_with_handle(
    cycle: u64,
    status: ForceStatus,
    handle: HandleSwitch,
    f: [f64; 2],
) -> Result<Frame, EncodeError> {
    let st = match status {
        ForceStatus::Ok => ForceSensorStatus::Ok,
        ForceStatus::Saturated => ForceSensorStatus::Saturated,
        ForceStatus::Fault => ForceSensorStatus::Fault,
        ForceStatus::NotAvailable => ForceSensorStatus::NotAvailable,
    };
    Ok(msg::ForceSensor::new(st, handle.to_signal(), f[0], f[1])?
        .sealed(cycle)
        .to_frame())
}

/// `PsdCamera` for cycle `k`.
pub fn psd_camera(cycle: u64, seen: bool, x: [f64; 2], intensity: f64) -> Result<Frame, EncodeError> {
    let sv = if seen {
        PsdCameraSpotValid::Seen
    } else {
        PsdCameraSpotValid::NotSeen
    };
    Ok(msg::PsdCamera::new(sv, x[0], x[1], intensity)?.sealed(cycle).to_frame())
}

/// `EcuStatus` with the rejection counters zero, no torque active and the
/// arm at rest, sealed with the ECU's status count `counter`.
pub fn ecu_status(state: EcuState, fault_code: u8, counter: u8) -> Frame {
    ecu_status_with(state, fault_code, counter, false)
}

/// `EcuStatus` with the rejection counters zero, the arm at rest;
/// `TorqueActive` as given.
pub fn ecu_status_with(state: EcuState, fault_code: u8, counter: u8, torque_active: bool) -> Frame {
    ecu_status_full(&StatusFields {
        state,
        fault_code,
        counter,
        torque_active,
        ..StatusFields::default()
    })
}

/// Every field of an `EcuStatus` a test double sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StatusFields {
    /// State.
    pub state: EcuState,
    /// Raw FaultCode.
    pub fault_code: u8,
    /// The ECU's status count (AliveCounter = counter mod 16).
    pub counter: u8,
    /// TorqueActive.
    pub torque_active: bool,
    /// AtRest.
    pub at_rest: bool,
    /// RejectedCrc, RejectedCounter, RejectedLimit, RejectedState.
    pub rejected: [u8; 4],
    /// CommandTimeouts.
    pub command_timeouts: u8,
}

impl Default for StatusFields {
    fn default() -> Self {
        StatusFields {
            state: EcuState::Ready,
            fault_code: 0,
            counter: 0,
            torque_active: false,
            at_rest: true,
            rejected: [0; 4],
            command_timeouts: 0,
        }
    }
}

/// `EcuStatus` with every field as given, sealed.
pub fn ecu_status_full(s: &StatusFields) -> Frame {
    let st = match s.state {
        EcuState::Init => EcuStatusState::Init,
        EcuState::Ready => EcuStatusState::Ready,
        EcuState::Enabled => EcuStatusState::Enabled,
        EcuState::Fault => EcuStatusState::Fault,
        EcuState::Estop => EcuStatusState::Estop,
        EcuState::QuickStop => EcuStatusState::QuickStop,
        EcuState::Other(v) => EcuStatusState::Other((v & 0x0F) as u64),
    };
    let mut m = msg::EcuStatus::zeroed();
    // 1-, 4- and 8-bit raw values are always in range.
    let _ = m.set_state_raw(st.to_raw());
    let _ = m.set_fault_code_raw((s.fault_code & 0x0F) as u64);
    let _ = m.set_torque_active_raw(s.torque_active as u64);
    let _ = m.set_at_rest_raw(s.at_rest as u64);
    let _ = m.set_rejected_crc_raw(s.rejected[0] as u64);
    let _ = m.set_rejected_counter_raw(s.rejected[1] as u64);
    let _ = m.set_rejected_limit_raw(s.rejected[2] as u64);
    let _ = m.set_rejected_state_raw(s.rejected[3] as u64);
    let _ = m.set_command_timeouts_raw(s.command_timeouts as u64);
    m.sealed(s.counter as u64).to_frame()
}

/// Decoded content of a `TorqueCmd`: (alive counter, enable, tau, CRC ok).
pub fn decode_torque_cmd(f: &Frame) -> Option<(u8, bool, [f64; 2], bool)> {
    let m = msg::TorqueCmd::from_frame(f).ok()?;
    Some((
        m.alive_counter_raw() as u8,
        m.enable() == TorqueCmdEnable::On,
        [m.tau1(), m.tau2()],
        m.crc_ok(),
    ))
}

/// Decoded `Sync.Cycle`.
pub fn decode_sync(f: &Frame) -> Option<u32> {
    msg::Sync::from_frame(f).ok().map(|m| m.cycle_raw() as u32)
}

/// Decoded `ControllerCmd` (command raw value, sequence) of a frame that
/// passes its E2E check (CRC, AliveCounter = Sequence mod 16, Reserved 0).
pub fn decode_controller_cmd(f: &Frame) -> Option<(u8, u8)> {
    decode_controller_cmd_full(f).map(|c| (c.command, c.sequence))
}

/// A decoded `ControllerCmd`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cmd {
    /// Command (raw).
    pub command: u8,
    /// Sequence.
    pub sequence: u8,
    /// AckFault (raw).
    pub ack_fault: u8,
}

/// Decoded `ControllerCmd` with its AckFault, if its E2E check passes.
pub fn decode_controller_cmd_full(f: &Frame) -> Option<Cmd> {
    let m = msg::ControllerCmd::from_frame(f).ok()?;
    let ok = m.crc_ok() && m.alive_counter_raw() == m.sequence_raw() % 16;
    ok.then_some(Cmd {
        command: m.command_raw() as u8,
        sequence: m.sequence_raw() as u8,
        ack_fault: m.ack_fault_raw() as u8,
    })
}
