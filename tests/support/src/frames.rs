//! Frames for test doubles of the ECU, and decoders of what the controller
//! sends. The controller itself only builds `Sync`, `ControllerCmd` and
//! `TorqueCmd` (`srx_controller::wire`) and classifies what it receives; the
//! ECU's side lives here, built from contract A's generated messages.

use srx_controller::wire::{EcuState, EncodeError, ForceStatus};
use srx_driver::frame::Frame;
use srx_driver::messages::{self as msg, EcuStatusState, ForceSensorStatus, PsdCameraSpotValid, TorqueCmdEnable};

/// `JointState` for cycle `k`.
pub fn joint_state(cycle: u64, q: [f64; 2]) -> Result<Frame, EncodeError> {
    Ok(msg::JointState::new(q[0], q[1])?.sealed(cycle).to_frame())
}

/// `JointVelocity` for cycle `k`.
pub fn joint_velocity(cycle: u64, qd: [f64; 2]) -> Result<Frame, EncodeError> {
    Ok(msg::JointVelocity::new(qd[0], qd[1])?.sealed(cycle).to_frame())
}

/// `ForceSensor` for cycle `k`.
pub fn force_sensor(cycle: u64, status: ForceStatus, f: [f64; 2]) -> Result<Frame, EncodeError> {
    let st = match status {
        ForceStatus::Ok => ForceSensorStatus::Ok,
        ForceStatus::Saturated => ForceSensorStatus::Saturated,
        ForceStatus::Fault => ForceSensorStatus::Fault,
        ForceStatus::NotAvailable => ForceSensorStatus::NotAvailable,
    };
    Ok(msg::ForceSensor::new(st, f[0], f[1])?.sealed(cycle).to_frame())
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

/// `EcuStatus` with the rejection counters zero and no torque active.
pub fn ecu_status(state: EcuState, fault_code: u8, counter: u8) -> Frame {
    ecu_status_with(state, fault_code, counter, false)
}

/// `EcuStatus` with the rejection counters zero; `TorqueActive` as given.
pub fn ecu_status_with(state: EcuState, fault_code: u8, counter: u8, torque_active: bool) -> Frame {
    let st = match state {
        EcuState::Init => EcuStatusState::Init,
        EcuState::Ready => EcuStatusState::Ready,
        EcuState::Enabled => EcuStatusState::Enabled,
        EcuState::Fault => EcuStatusState::Fault,
        EcuState::Estop => EcuStatusState::Estop,
        EcuState::Other(v) => EcuStatusState::Other((v & 0x0F) as u64),
    };
    let mut m = msg::EcuStatus::from_payload(&[0; msg::EcuStatus::DLC]).expect("DLC-sized payload");
    // 1-, 4- and 8-bit raw values are always in range.
    let _ = m.set_state_raw(st.to_raw());
    let _ = m.set_fault_code_raw((fault_code & 0x0F) as u64);
    let _ = m.set_torque_active_raw(torque_active as u64);
    let _ = m.set_status_counter_raw(counter as u64);
    m.to_frame()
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

/// Decoded `ControllerCmd` (command raw value, sequence).
pub fn decode_controller_cmd(f: &Frame) -> Option<(u8, u8)> {
    msg::ControllerCmd::from_frame(f)
        .ok()
        .map(|m| (m.command_raw() as u8, m.sequence_raw() as u8))
}
