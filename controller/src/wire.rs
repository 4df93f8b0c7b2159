//! The controller's view of the wire: the handful of frames the period loop
//! sends and receives, as plain `Copy` values.
//!
//! The loop never touches bit layouts itself: it calls [`classify`] on every
//! received frame and the builders ([`sync`], [`torque_cmd`],
//! [`controller_cmd`]) for what it sends. Sensor builders
//! ([`joint_state`], ...) exist for test doubles of the ECU.
//!
//! This module is the one place that knows the layouts of `dbc/srx4ch.dbc`.
//! It carries a small codec of its own (little-endian signals, CRC-8 SAE
//! J1850 E2E as the DBC comment specifies) so the loop could be written and
//! tested before the generated `srx_driver::messages` landed; when it does,
//! the bodies here become thin calls into it and nothing else changes.
//! Nothing here allocates.

use srx_driver::frame::{Frame, FrameKind};

/// `ControllerCmd` id.
pub const CONTROLLER_CMD_ID: u32 = 0x10;
/// `Sync` id.
pub const SYNC_ID: u32 = 0x20;
/// `TorqueCmd` id.
pub const TORQUE_CMD_ID: u32 = 0x44;
/// `JointState` id.
pub const JOINT_STATE_ID: u32 = 0x80;
/// `JointVelocity` id.
pub const JOINT_VELOCITY_ID: u32 = 0x81;
/// `ForceSensor` id.
pub const FORCE_SENSOR_ID: u32 = 0x90;
/// `PsdCamera` id.
pub const PSD_CAMERA_ID: u32 = 0xA0;
/// `EcuStatus` id.
pub const ECU_STATUS_ID: u32 = 0x300;

/// The four per-cycle sensor messages the controller waits for each period.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SensorId {
    /// Joint positions (0x080).
    JointState = 0,
    /// Joint velocities (0x081).
    JointVelocity = 1,
    /// End-effector force (0x090).
    ForceSensor = 2,
    /// PSD camera spot (0x0A0).
    PsdCamera = 3,
}

impl SensorId {
    /// All sensor ids, in index order.
    pub const ALL: [SensorId; 4] = [
        SensorId::JointState,
        SensorId::JointVelocity,
        SensorId::ForceSensor,
        SensorId::PsdCamera,
    ];
    /// Number of sensor ids.
    pub const COUNT: usize = 4;

    /// Index 0..4 for per-id arrays.
    pub fn index(self) -> usize {
        self as usize
    }
    /// The CAN id.
    pub fn can_id(self) -> u32 {
        match self {
            SensorId::JointState => JOINT_STATE_ID,
            SensorId::JointVelocity => JOINT_VELOCITY_ID,
            SensorId::ForceSensor => FORCE_SENSOR_ID,
            SensorId::PsdCamera => PSD_CAMERA_ID,
        }
    }
    /// The DBC message name.
    pub fn name(self) -> &'static str {
        match self {
            SensorId::JointState => "JointState",
            SensorId::JointVelocity => "JointVelocity",
            SensorId::ForceSensor => "ForceSensor",
            SensorId::PsdCamera => "PsdCamera",
        }
    }
    /// The DLC the DBC gives the message.
    pub fn dlc(self) -> usize {
        match self {
            SensorId::ForceSensor => 6,
            _ => 7,
        }
    }
    fn from_can_id(id: u32) -> Option<Self> {
        SensorId::ALL.into_iter().find(|s| s.can_id() == id)
    }
}

impl std::fmt::Display for SensorId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (0x{:03X})", self.name(), self.can_id())
    }
}

/// `ForceSensor.Status`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceStatus {
    /// Measuring.
    Ok,
    /// Over range: the value is the range limit.
    Saturated,
    /// The sensor reports a fault.
    Fault,
    /// No sensor fitted.
    NotAvailable,
}

/// `EcuStatus.State`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EcuState {
    /// Starting up.
    Init,
    /// Ready to be enabled.
    Ready,
    /// Amplifiers enabled, torque commands applied.
    Enabled,
    /// Faulted (see the fault code).
    Fault,
    /// Emergency stop.
    Estop,
    /// A value the DBC does not define.
    Other(u8),
}

/// `ControllerCmd.Command`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// Nothing.
    None = 0,
    /// Enable the amplifiers.
    Enable = 1,
    /// Disable the amplifiers.
    Disable = 2,
    /// Clear the ECU's faults.
    ResetFaults = 3,
    /// Emergency stop.
    EmergencyStop = 4,
}

/// One decoded `EcuStatus`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EcuStatus {
    /// The ECU's state.
    pub state: EcuState,
    /// Raw `FaultCode` (0 none, 1 command timeout, 2 E2E error, 3 torque limit,
    /// 4 joint limit, 5 sensor fault, 6 emergency stop, 7 internal).
    pub fault_code: u8,
    /// TorqueCmd frames the ECU rejected for a wrong CRC.
    pub rejected_crc: u8,
    /// ... for a repeated or out-of-cycle alive counter.
    pub rejected_counter: u8,
    /// ... for a torque over the ECU's limit.
    pub rejected_limit: u8,
    /// ... with Enable=1 while not enabled.
    pub rejected_state: u8,
    /// Times the ECU's command watchdog fired.
    pub command_timeouts: u8,
    /// Amplifiers apply a nonzero torque.
    pub torque_active: bool,
    /// Increments with every status frame.
    pub status_counter: u8,
}

/// The name of an `EcuStatus.FaultCode` value.
pub fn fault_code_name(code: u8) -> &'static str {
    match code {
        0 => "None",
        1 => "CommandTimeout",
        2 => "E2eError",
        3 => "TorqueLimit",
        4 => "JointLimit",
        5 => "SensorFault",
        6 => "EmergencyStop",
        7 => "Internal",
        _ => "undefined",
    }
}

/// The physical content of one sensor frame (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SensorValue {
    /// q [rad].
    JointState { q: [f64; 2] },
    /// qdot [rad/s].
    JointVelocity { qd: [f64; 2] },
    /// Force at the end effector in the base frame [N].
    ForceSensor { status: ForceStatus, f: [f64; 2] },
    /// Image coordinates [V], valid when `seen`; intensity [%].
    PsdCamera { seen: bool, x: [f64; 2], intensity: f64 },
}

/// Why a protected frame is not usable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum E2eError {
    /// The CRC does not match.
    Crc,
    /// The alive counter is not the one of the cycle expected (late, repeated or lost frames).
    Counter { got: u8, expected: u8 },
    /// A second valid frame of the same id in one cycle.
    Repeated,
    /// The frame length is not the DBC's DLC.
    Length { got: u8, expected: u8 },
}

/// What one received frame means to the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rx {
    /// A sensor frame that passed E2E for the expected cycle.
    Sensor { id: SensorId, value: SensorValue },
    /// A sensor frame that failed E2E.
    BadSensor { id: SensorId, error: E2eError },
    /// An ECU status frame.
    Status(EcuStatus),
    /// An `EcuStatus` of the wrong length.
    BadStatus { len: u8 },
    /// A frame only a bus master sends (Sync, ControllerCmd, TorqueCmd):
    /// since SocketCAN does not loop our own frames back, another node sent it.
    ForeignMaster { id: u32 },
    /// A SocketCAN error frame (class bits).
    ErrorFrame { class: u32 },
    /// Some other id: ignored (recorded).
    Other { id: u32 },
}

/// A value that does not fit its signal.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{signal} = {value} does not fit the DBC range [{min}, {max}]")]
pub struct EncodeError {
    /// DBC signal name.
    pub signal: &'static str,
    /// The value asked for.
    pub value: f64,
    /// DBC minimum.
    pub min: f64,
    /// DBC maximum.
    pub max: f64,
}

/// Classify a received frame for cycle `cycle` (sensor frames are E2E-checked
/// against `cycle % 16`).
pub fn classify(frame: &Frame, cycle: u64) -> Rx {
    if frame.kind == FrameKind::Error {
        return Rx::ErrorFrame { class: frame.id };
    }
    if !frame.is_data() || frame.extended {
        return Rx::Other { id: frame.id };
    }
    let d = frame.data();
    match frame.id {
        SYNC_ID | CONTROLLER_CMD_ID | TORQUE_CMD_ID => Rx::ForeignMaster { id: frame.id },
        ECU_STATUS_ID => {
            if d.len() != 8 {
                return Rx::BadStatus { len: d.len() as u8 };
            }
            let state = match get_u(d, 0, 4) {
                0 => EcuState::Init,
                1 => EcuState::Ready,
                2 => EcuState::Enabled,
                3 => EcuState::Fault,
                4 => EcuState::Estop,
                v => EcuState::Other(v as u8),
            };
            Rx::Status(EcuStatus {
                state,
                fault_code: get_u(d, 4, 4) as u8,
                rejected_crc: d[1],
                rejected_counter: d[2],
                rejected_limit: d[3],
                rejected_state: d[4],
                command_timeouts: d[5],
                torque_active: d[6] & 1 == 1,
                status_counter: d[7],
            })
        }
        id => match SensorId::from_can_id(id) {
            None => Rx::Other { id },
            Some(s) => match check(s, d, cycle) {
                Err(error) => Rx::BadSensor { id: s, error },
                Ok(()) => Rx::Sensor {
                    id: s,
                    value: decode_sensor(s, d),
                },
            },
        },
    }
}

fn check(s: SensorId, d: &[u8], cycle: u64) -> Result<(), E2eError> {
    if d.len() != s.dlc() {
        return Err(E2eError::Length {
            got: d.len() as u8,
            expected: s.dlc() as u8,
        });
    }
    if d[0] != e2e_crc(s.can_id(), d) {
        return Err(E2eError::Crc);
    }
    let got = d[1] & 0x0F;
    let expected = (cycle % 16) as u8;
    if got != expected {
        return Err(E2eError::Counter { got, expected });
    }
    Ok(())
}

fn decode_sensor(s: SensorId, d: &[u8]) -> SensorValue {
    match s {
        SensorId::JointState => SensorValue::JointState {
            q: [get_i(d, 16, 20) as f64 * 1e-5, get_i(d, 36, 20) as f64 * 1e-5],
        },
        SensorId::JointVelocity => SensorValue::JointVelocity {
            qd: [get_i(d, 16, 19) as f64 * 1e-4, get_i(d, 35, 19) as f64 * 1e-4],
        },
        SensorId::ForceSensor => SensorValue::ForceSensor {
            status: match get_u(d, 12, 2) {
                0 => ForceStatus::Ok,
                1 => ForceStatus::Saturated,
                2 => ForceStatus::Fault,
                _ => ForceStatus::NotAvailable,
            },
            f: [get_i(d, 16, 16) as f64 * 0.01, get_i(d, 32, 16) as f64 * 0.01],
        },
        SensorId::PsdCamera => SensorValue::PsdCamera {
            seen: get_u(d, 12, 1) == 1,
            x: [get_i(d, 16, 16) as f64 * 0.0005, get_i(d, 32, 16) as f64 * 0.0005],
            intensity: get_u(d, 48, 8) as f64 * 0.4,
        },
    }
}

/// `Sync(k)`: the cycle number is sent modulo 2^32 (the signal's width).
pub fn sync(cycle: u64) -> Frame {
    let mut d = [0u8; 4];
    put(&mut d, 0, 32, cycle & 0xFFFF_FFFF);
    frame(SYNC_ID, &d)
}

/// `ControllerCmd` with a sequence number.
pub fn controller_cmd(cmd: Command, sequence: u8) -> Frame {
    frame(CONTROLLER_CMD_ID, &[cmd as u8, sequence])
}

/// `TorqueCmd(k)`, sealed for cycle `k`. Torques outside the DBC range are an
/// error, never clamped.
pub fn torque_cmd(cycle: u64, enable: bool, tau: [f64; 2]) -> Result<Frame, EncodeError> {
    let mut d = [0u8; 7];
    put(&mut d, 12, 1, enable as u64);
    put_phys(&mut d, 16, 19, 0.001, tau[0], "TorqueCmd.Tau1")?;
    put_phys(&mut d, 35, 19, 0.001, tau[1], "TorqueCmd.Tau2")?;
    Ok(seal(TORQUE_CMD_ID, d, cycle))
}

/// Largest torque magnitude a `TorqueCmd` can carry [N m].
pub const TORQUE_CMD_MAX: f64 = 262.143;

/// `JointState` for cycle `k` (for test doubles of the ECU).
pub fn joint_state(cycle: u64, q: [f64; 2]) -> Result<Frame, EncodeError> {
    let mut d = [0u8; 7];
    put_phys(&mut d, 16, 20, 1e-5, q[0], "JointState.Q1")?;
    put_phys(&mut d, 36, 20, 1e-5, q[1], "JointState.Q2")?;
    Ok(seal(JOINT_STATE_ID, d, cycle))
}

/// `JointVelocity` for cycle `k` (for test doubles of the ECU).
pub fn joint_velocity(cycle: u64, qd: [f64; 2]) -> Result<Frame, EncodeError> {
    let mut d = [0u8; 7];
    put_phys(&mut d, 16, 19, 1e-4, qd[0], "JointVelocity.Qd1")?;
    put_phys(&mut d, 35, 19, 1e-4, qd[1], "JointVelocity.Qd2")?;
    Ok(seal(JOINT_VELOCITY_ID, d, cycle))
}

/// `ForceSensor` for cycle `k` (for test doubles of the ECU).
pub fn force_sensor(cycle: u64, status: ForceStatus, f: [f64; 2]) -> Result<Frame, EncodeError> {
    let mut d = [0u8; 6];
    put(&mut d, 12, 2, status as u64);
    put_phys(&mut d, 16, 16, 0.01, f[0], "ForceSensor.Fx")?;
    put_phys(&mut d, 32, 16, 0.01, f[1], "ForceSensor.Fy")?;
    Ok(seal(FORCE_SENSOR_ID, d, cycle))
}

/// `PsdCamera` for cycle `k` (for test doubles of the ECU).
pub fn psd_camera(cycle: u64, seen: bool, x: [f64; 2], intensity: f64) -> Result<Frame, EncodeError> {
    let mut d = [0u8; 7];
    put(&mut d, 12, 1, seen as u64);
    put_phys(&mut d, 16, 16, 0.0005, x[0], "PsdCamera.X1")?;
    put_phys(&mut d, 32, 16, 0.0005, x[1], "PsdCamera.X2")?;
    let raw = (intensity / 0.4).round();
    if !(0.0..=255.0).contains(&raw) {
        return Err(EncodeError {
            signal: "PsdCamera.Intensity",
            value: intensity,
            min: 0.0,
            max: 102.0,
        });
    }
    put(&mut d, 48, 8, raw as u64);
    Ok(seal(PSD_CAMERA_ID, d, cycle))
}

/// `EcuStatus` (for test doubles of the ECU); counters zero.
pub fn ecu_status(state: EcuState, fault_code: u8, counter: u8) -> Frame {
    let s = match state {
        EcuState::Init => 0,
        EcuState::Ready => 1,
        EcuState::Enabled => 2,
        EcuState::Fault => 3,
        EcuState::Estop => 4,
        EcuState::Other(v) => v & 0x0F,
    };
    frame(
        ECU_STATUS_ID,
        &[s | (fault_code & 0x0F) << 4, 0, 0, 0, 0, 0, 0, counter],
    )
}

/// Decoded content of a `TorqueCmd` (what test doubles check): (counter, enable, tau, crc ok).
pub fn decode_torque_cmd(f: &Frame) -> Option<(u8, bool, [f64; 2], bool)> {
    let d = f.data();
    if f.id != TORQUE_CMD_ID || d.len() != 7 {
        return None;
    }
    Some((
        d[1] & 0x0F,
        get_u(d, 12, 1) == 1,
        [get_i(d, 16, 19) as f64 * 0.001, get_i(d, 35, 19) as f64 * 0.001],
        d[0] == e2e_crc(TORQUE_CMD_ID, d),
    ))
}

/// Decoded `Sync.Cycle`.
pub fn decode_sync(f: &Frame) -> Option<u32> {
    let d = f.data();
    (f.id == SYNC_ID && d.len() == 4).then(|| get_u(d, 0, 32) as u32)
}

/// Decoded `ControllerCmd` (command raw value, sequence).
pub fn decode_controller_cmd(f: &Frame) -> Option<(u8, u8)> {
    let d = f.data();
    (f.id == CONTROLLER_CMD_ID && d.len() == 2).then(|| (d[0] & 0x0F, d[1]))
}

fn frame(id: u32, d: &[u8]) -> Frame {
    // Only called with the constant 11-bit ids above and payloads of at most
    // 8 bytes, so this cannot fail on any input.
    Frame::new(id, d).expect("constant 11-bit id and at most 8 bytes")
}

fn seal<const N: usize>(id: u32, mut d: [u8; N], cycle: u64) -> Frame {
    d[1] = (d[1] & 0xF0) | (cycle % 16) as u8;
    d[0] = e2e_crc(id, &d);
    frame(id, &d)
}

/// CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xorout 0xFF).
pub fn crc8_j1850(data: impl IntoIterator<Item = u8>) -> u8 {
    let mut crc = 0xFFu8;
    for b in data {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 { (crc << 1) ^ 0x1D } else { crc << 1 };
        }
    }
    crc ^ 0xFF
}

/// The E2E CRC of a protected frame: over the id as two bytes little-endian,
/// then payload bytes 1.. (byte 0 is the CRC itself).
pub fn e2e_crc(id: u32, payload: &[u8]) -> u8 {
    let head = [(id & 0xFF) as u8, (id >> 8) as u8];
    crc8_j1850(head.into_iter().chain(payload.iter().skip(1).copied()))
}

fn get_u(d: &[u8], start: usize, len: usize) -> u64 {
    let mut v = 0u64;
    for i in 0..len {
        let bit = start + i;
        if d[bit / 8] >> (bit % 8) & 1 == 1 {
            v |= 1 << i;
        }
    }
    v
}

fn get_i(d: &[u8], start: usize, len: usize) -> i64 {
    let v = get_u(d, start, len) as i64;
    let shift = 64 - len;
    (v << shift) >> shift
}

fn put(d: &mut [u8], start: usize, len: usize, v: u64) {
    for i in 0..len {
        let bit = start + i;
        let mask = 1u8 << (bit % 8);
        if v >> i & 1 == 1 {
            d[bit / 8] |= mask;
        } else {
            d[bit / 8] &= !mask;
        }
    }
}

fn put_phys(
    d: &mut [u8],
    start: usize,
    len: usize,
    scale: f64,
    v: f64,
    signal: &'static str,
) -> Result<(), EncodeError> {
    let half = 1i64 << (len - 1);
    let raw = (v / scale).round();
    if !(raw >= -(half as f64) && raw <= (half - 1) as f64) {
        return Err(EncodeError {
            signal,
            value: v,
            min: -(half as f64) * scale,
            max: (half - 1) as f64 * scale,
        });
    }
    put(d, start, len, (raw as i64) as u64 & ((1u64 << len) - 1));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_check_value() {
        assert_eq!(crc8_j1850(*b"123456789"), 0x4B);
    }

    #[test]
    fn sensor_frames_round_trip_and_check_the_cycle() {
        let f = joint_state(21, [0.5, -1.25]).unwrap();
        match classify(&f, 21) {
            Rx::Sensor {
                id: SensorId::JointState,
                value: SensorValue::JointState { q },
            } => {
                assert!((q[0] - 0.5).abs() < 1e-9 && (q[1] + 1.25).abs() < 1e-9);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            classify(&f, 22),
            Rx::BadSensor {
                id: SensorId::JointState,
                error: E2eError::Counter { got: 5, expected: 6 }
            }
        );
        let mut d = [0u8; 7];
        d.copy_from_slice(f.data());
        d[3] ^= 0x10;
        let bad = Frame::new(JOINT_STATE_ID, &d).unwrap();
        assert_eq!(
            classify(&bad, 21),
            Rx::BadSensor {
                id: SensorId::JointState,
                error: E2eError::Crc
            }
        );
    }

    #[test]
    fn torque_cmd_encodes_signed_values_and_refuses_out_of_range() {
        let f = torque_cmd(33, true, [-1.5, 2.25]).unwrap();
        let (c, en, tau, ok) = decode_torque_cmd(&f).unwrap();
        assert_eq!((c, en, ok), (1, true, true));
        assert!((tau[0] + 1.5).abs() < 1e-9 && (tau[1] - 2.25).abs() < 1e-9);
        assert!(torque_cmd(0, true, [300.0, 0.0]).is_err());
        assert!(torque_cmd(0, true, [f64::NAN, 0.0]).is_err());
        assert_eq!(classify(&f, 33), Rx::ForeignMaster { id: TORQUE_CMD_ID });
    }

    #[test]
    fn status_and_psd_decode() {
        let s = ecu_status(EcuState::Fault, 1, 9);
        match classify(&s, 0) {
            Rx::Status(st) => {
                assert_eq!(st.state, EcuState::Fault);
                assert_eq!(st.fault_code, 1);
                assert_eq!(st.status_counter, 9);
            }
            o => panic!("{o:?}"),
        }
        let p = psd_camera(3, true, [-2.5, 1.0], 80.0).unwrap();
        match classify(&p, 3) {
            Rx::Sensor {
                value: SensorValue::PsdCamera { seen, x, intensity },
                ..
            } => {
                assert!(seen);
                assert!((x[0] + 2.5).abs() < 1e-9 && (x[1] - 1.0).abs() < 1e-9);
                assert!((intensity - 80.0).abs() < 1e-9);
            }
            o => panic!("{o:?}"),
        }
        assert_eq!(decode_sync(&sync(1 << 33 | 7)), Some(7));
    }
}
