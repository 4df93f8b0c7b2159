//! The CANSimple messages (firmware 0.6) as typed values: [`encode`] one
//! into a frame for a node, [`decode`] a frame into its node and message.
//!
//! Layouts (ODrive docs, "CAN Protocol" > "Messages"): every field little-
//! endian at the byte offset given; `f32` for physical values.

use super::MAX_NODE_ID;
use super::cmd;
use super::error::{AxisError, ProcedureResult};
use srx_protocol::frame::{Frame, FrameKind};

/// The CAN id of command `cmd` for node `node`: `node << 5 | cmd` (ODrive
/// docs, "CAN Protocol" > "Frame format"). Node ids above 63 and commands
/// above 31 are masked to their 6 and 5 bits.
pub const fn can_id(node: u8, cmd: u8) -> u32 {
    ((node as u32 & MAX_NODE_ID as u32) << 5) | (cmd as u32 & 0x1F)
}

/// The (node, command) of an 11-bit CANSimple id.
pub const fn split_id(id: u32) -> (u8, u8) {
    (((id >> 5) & 0x3F) as u8, (id & 0x1F) as u8)
}

/// `AxisState` (the Heartbeat's `Axis_State`, `Set_Axis_State`'s request).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxisState {
    /// `UNDEFINED` (0).
    Undefined,
    /// `IDLE` (1): the bridge is off, no torque.
    Idle,
    /// `STARTUP_SEQUENCE` (2).
    StartupSequence,
    /// `FULL_CALIBRATION_SEQUENCE` (3).
    FullCalibrationSequence,
    /// `MOTOR_CALIBRATION` (4).
    MotorCalibration,
    /// `ENCODER_INDEX_SEARCH` (6).
    EncoderIndexSearch,
    /// `ENCODER_OFFSET_CALIBRATION` (7).
    EncoderOffsetCalibration,
    /// `CLOSED_LOOP_CONTROL` (8): the controller runs and applies torque.
    ClosedLoopControl,
    /// `LOCKIN_SPIN` (9).
    LockinSpin,
    /// `ENCODER_DIR_FIND` (10).
    EncoderDirFind,
    /// `HOMING` (11).
    Homing,
    /// `ENCODER_HALL_POLARITY_CALIBRATION` (12).
    EncoderHallPolarityCalibration,
    /// `ENCODER_HALL_PHASE_CALIBRATION` (13).
    EncoderHallPhaseCalibration,
    /// `ANTICOGGING_CALIBRATION` (14).
    AnticoggingCalibration,
    /// A value 0.6 does not define.
    Other(u8),
}

impl AxisState {
    /// From the wire value.
    pub fn from_raw(v: u8) -> Self {
        use AxisState::*;
        match v {
            0 => Undefined,
            1 => Idle,
            2 => StartupSequence,
            3 => FullCalibrationSequence,
            4 => MotorCalibration,
            6 => EncoderIndexSearch,
            7 => EncoderOffsetCalibration,
            8 => ClosedLoopControl,
            9 => LockinSpin,
            10 => EncoderDirFind,
            11 => Homing,
            12 => EncoderHallPolarityCalibration,
            13 => EncoderHallPhaseCalibration,
            14 => AnticoggingCalibration,
            o => Other(o),
        }
    }

    /// The wire value.
    pub fn to_raw(self) -> u8 {
        use AxisState::*;
        match self {
            Undefined => 0,
            Idle => 1,
            StartupSequence => 2,
            FullCalibrationSequence => 3,
            MotorCalibration => 4,
            EncoderIndexSearch => 6,
            EncoderOffsetCalibration => 7,
            ClosedLoopControl => 8,
            LockinSpin => 9,
            EncoderDirFind => 10,
            Homing => 11,
            EncoderHallPolarityCalibration => 12,
            EncoderHallPhaseCalibration => 13,
            AnticoggingCalibration => 14,
            Other(o) => o,
        }
    }

    /// The vendor's name (`CLOSED_LOOP_CONTROL`).
    pub fn name(self) -> &'static str {
        use AxisState::*;
        match self {
            Undefined => "UNDEFINED",
            Idle => "IDLE",
            StartupSequence => "STARTUP_SEQUENCE",
            FullCalibrationSequence => "FULL_CALIBRATION_SEQUENCE",
            MotorCalibration => "MOTOR_CALIBRATION",
            EncoderIndexSearch => "ENCODER_INDEX_SEARCH",
            EncoderOffsetCalibration => "ENCODER_OFFSET_CALIBRATION",
            ClosedLoopControl => "CLOSED_LOOP_CONTROL",
            LockinSpin => "LOCKIN_SPIN",
            EncoderDirFind => "ENCODER_DIR_FIND",
            Homing => "HOMING",
            EncoderHallPolarityCalibration => "ENCODER_HALL_POLARITY_CALIBRATION",
            EncoderHallPhaseCalibration => "ENCODER_HALL_PHASE_CALIBRATION",
            AnticoggingCalibration => "ANTICOGGING_CALIBRATION",
            Other(_) => "UNDEFINED_STATE",
        }
    }
}

/// `ControlMode` (`Set_Controller_Mode`'s first field).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlMode {
    /// `VOLTAGE_CONTROL` (0).
    Voltage,
    /// `TORQUE_CONTROL` (1): the set point is a torque \[N m\].
    Torque,
    /// `VELOCITY_CONTROL` (2).
    Velocity,
    /// `POSITION_CONTROL` (3).
    Position,
    /// A value 0.6 does not define.
    Other(u32),
}

impl ControlMode {
    /// From the wire value.
    pub fn from_raw(v: u32) -> Self {
        match v {
            0 => ControlMode::Voltage,
            1 => ControlMode::Torque,
            2 => ControlMode::Velocity,
            3 => ControlMode::Position,
            o => ControlMode::Other(o),
        }
    }
    /// The wire value.
    pub fn to_raw(self) -> u32 {
        match self {
            ControlMode::Voltage => 0,
            ControlMode::Torque => 1,
            ControlMode::Velocity => 2,
            ControlMode::Position => 3,
            ControlMode::Other(o) => o,
        }
    }
    /// The vendor's name.
    pub fn name(self) -> &'static str {
        match self {
            ControlMode::Voltage => "VOLTAGE_CONTROL",
            ControlMode::Torque => "TORQUE_CONTROL",
            ControlMode::Velocity => "VELOCITY_CONTROL",
            ControlMode::Position => "POSITION_CONTROL",
            ControlMode::Other(_) => "UNDEFINED_CONTROL_MODE",
        }
    }
}

/// `InputMode` (`Set_Controller_Mode`'s second field).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputMode {
    /// `INACTIVE` (0).
    Inactive,
    /// `PASSTHROUGH` (1): the set point is applied as it comes.
    Passthrough,
    /// `VEL_RAMP` (2): the velocity set point is ramped at `vel_ramp_rate`.
    VelRamp,
    /// `POS_FILTER` (3).
    PosFilter,
    /// `MIX_CHANNELS` (4).
    MixChannels,
    /// `TRAP_TRAJ` (5).
    TrapTraj,
    /// `TORQUE_RAMP` (6).
    TorqueRamp,
    /// `MIRROR` (7).
    Mirror,
    /// `TUNING` (8).
    Tuning,
    /// A value 0.6 does not define.
    Other(u32),
}

impl InputMode {
    /// From the wire value.
    pub fn from_raw(v: u32) -> Self {
        use InputMode::*;
        match v {
            0 => Inactive,
            1 => Passthrough,
            2 => VelRamp,
            3 => PosFilter,
            4 => MixChannels,
            5 => TrapTraj,
            6 => TorqueRamp,
            7 => Mirror,
            8 => Tuning,
            o => Other(o),
        }
    }
    /// The wire value.
    pub fn to_raw(self) -> u32 {
        use InputMode::*;
        match self {
            Inactive => 0,
            Passthrough => 1,
            VelRamp => 2,
            PosFilter => 3,
            MixChannels => 4,
            TrapTraj => 5,
            TorqueRamp => 6,
            Mirror => 7,
            Tuning => 8,
            Other(o) => o,
        }
    }
    /// The vendor's name.
    pub fn name(self) -> &'static str {
        use InputMode::*;
        match self {
            Inactive => "INACTIVE",
            Passthrough => "PASSTHROUGH",
            VelRamp => "VEL_RAMP",
            PosFilter => "POS_FILTER",
            MixChannels => "MIX_CHANNELS",
            TrapTraj => "TRAP_TRAJ",
            TorqueRamp => "TORQUE_RAMP",
            Mirror => "MIRROR",
            Tuning => "TUNING",
            Other(_) => "UNDEFINED_INPUT_MODE",
        }
    }
}

/// `Heartbeat` (0x001, 8 bytes): `Axis_Error` u32 @0, `Axis_State` u8 @4,
/// `Procedure_Result` u8 @5, `Trajectory_Done_Flag` bit 0 of byte 6.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Heartbeat {
    /// The axis' active errors.
    pub axis_error: AxisError,
    /// The axis' current state.
    pub axis_state: AxisState,
    /// The result of the last procedure.
    pub procedure_result: ProcedureResult,
    /// The trajectory planner has finished its move.
    pub trajectory_done: bool,
}

/// One CANSimple message (firmware 0.6), with its fields in the vendor's units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    /// 0x001 (drive -> host).
    Heartbeat(Heartbeat),
    /// 0x002: disarm with `ESTOP_REQUESTED` (no payload).
    Estop,
    /// 0x003 (drive -> host): `Active_Errors` u32 @0, `Disarm_Reason` u32 @4.
    GetError {
        /// The errors active now.
        active_errors: AxisError,
        /// The errors that disarmed the axis last.
        disarm_reason: AxisError,
    },
    /// 0x007: `Axis_Requested_State` u32 @0.
    SetAxisState(AxisState),
    /// 0x009 (drive -> host): `Pos_Estimate` f32 @0 \[turns\], `Vel_Estimate` f32 @4 \[turns/s\].
    EncoderEstimates {
        /// Position \[turns of the motor\].
        pos_turns: f32,
        /// Velocity \[turns/s\].
        vel_turns_s: f32,
    },
    /// 0x00B: `Control_Mode` u32 @0, `Input_Mode` u32 @4.
    SetControllerMode {
        /// The control mode.
        control: ControlMode,
        /// The input mode.
        input: InputMode,
    },
    /// 0x00D: `Input_Vel` f32 @0 \[turns/s\], `Input_Torque_FF` f32 @4 \[N m\].
    SetInputVel {
        /// Velocity set point \[turns/s\].
        vel_turns_s: f32,
        /// Torque feed-forward \[N m\].
        torque_ff_nm: f32,
    },
    /// 0x00E: `Input_Torque` f32 @0 \[N m at the motor\] (4 bytes).
    SetInputTorque(f32),
    /// 0x00F: `Velocity_Limit` f32 @0 \[turns/s\], `Current_Limit` f32 @4 \[A\].
    SetLimits {
        /// Velocity limit \[turns/s\].
        vel_limit_turns_s: f32,
        /// Current limit \[A\].
        current_limit_a: f32,
    },
    /// 0x014 (drive -> host): `Iq_Setpoint` f32 @0, `Iq_Measured` f32 @4 \[A\].
    Iq {
        /// The commanded q-axis current \[A\].
        setpoint_a: f32,
        /// The measured q-axis current \[A\].
        measured_a: f32,
    },
    /// 0x016: `Action` u8 @0 (0 reboot, 1 save configuration, 2 erase
    /// configuration, 3 enter DFU; 0.5 and early 0.6 take no payload).
    Reboot(u8),
    /// 0x018: `Identify` u8 @0 (1: blink the LED).
    ClearErrors {
        /// Blink the drive's LED to identify it.
        identify: bool,
    },
    /// 0x01C (drive -> host): `Torque_Target` f32 @0, `Torque_Estimate` f32 @4 \[N m\].
    Torques {
        /// The torque the controller asks for \[N m at the motor\] (after its limits).
        target_nm: f32,
        /// The torque from the measured current \[N m\].
        estimate_nm: f32,
    },
    /// 0x006 in firmware 0.5 (`Set_Axis_Node_ID`): `Axis_Node_ID` u32 @0.
    /// (0.6's `Address` also carries the serial number: not used here.)
    SetAxisNodeId(u32),
}

impl Message {
    /// The command id (5 low bits of the CAN id).
    pub fn cmd(&self) -> u8 {
        match self {
            Message::Heartbeat(_) => cmd::HEARTBEAT,
            Message::Estop => cmd::ESTOP,
            Message::GetError { .. } => cmd::GET_ERROR,
            Message::SetAxisState(_) => cmd::SET_AXIS_STATE,
            Message::EncoderEstimates { .. } => cmd::GET_ENCODER_ESTIMATES,
            Message::SetControllerMode { .. } => cmd::SET_CONTROLLER_MODE,
            Message::SetInputVel { .. } => cmd::SET_INPUT_VEL,
            Message::SetInputTorque(_) => cmd::SET_INPUT_TORQUE,
            Message::SetLimits { .. } => cmd::SET_LIMITS,
            Message::Iq { .. } => cmd::GET_IQ,
            Message::Reboot(_) => cmd::REBOOT,
            Message::ClearErrors { .. } => cmd::CLEAR_ERRORS,
            Message::Torques { .. } => cmd::GET_TORQUES,
            Message::SetAxisNodeId(_) => cmd::SET_AXIS_NODE_ID,
        }
    }

    /// The vendor's message name (`Set_Input_Torque`).
    pub fn name(&self) -> &'static str {
        match self {
            Message::Heartbeat(_) => "Heartbeat",
            Message::Estop => "Estop",
            Message::GetError { .. } => "Get_Error",
            Message::SetAxisState(_) => "Set_Axis_State",
            Message::EncoderEstimates { .. } => "Get_Encoder_Estimates",
            Message::SetControllerMode { .. } => "Set_Controller_Mode",
            Message::SetInputVel { .. } => "Set_Input_Vel",
            Message::SetInputTorque(_) => "Set_Input_Torque",
            Message::SetLimits { .. } => "Set_Limits",
            Message::Iq { .. } => "Get_Iq",
            Message::Reboot(_) => "Reboot",
            Message::ClearErrors { .. } => "Clear_Errors",
            Message::Torques { .. } => "Get_Torques",
            Message::SetAxisNodeId(_) => "Set_Axis_Node_ID",
        }
    }
}

/// Why a frame is not a CANSimple message this module knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// An extended id, an error frame or a CAN FD frame: CANSimple uses classic 11-bit frames.
    #[error("not a classic 11-bit CAN frame (id 0x{id:X})")]
    NotCanSimple {
        /// The frame's id.
        id: u32,
    },
    /// A remote (RTR) frame: a request for command `cmd`, not a message.
    #[error("a request (RTR) for command 0x{cmd:02X} of node {node}")]
    Request {
        /// The node asked.
        node: u8,
        /// The command requested.
        cmd: u8,
    },
    /// A command this module does not decode.
    #[error("command 0x{cmd:02X} of node {node} is not decoded here")]
    Unknown {
        /// The node.
        node: u8,
        /// The command id.
        cmd: u8,
    },
    /// The payload is shorter than the command's layout.
    #[error("{name} of node {node}: {got} bytes, needs {need}")]
    Short {
        /// The message's vendor name.
        name: &'static str,
        /// The node.
        node: u8,
        /// The frame's length.
        got: u8,
        /// The layout's length.
        need: u8,
    },
}

fn put_u32(b: &mut [u8; 8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}
fn put_f32(b: &mut [u8; 8], at: usize, v: f32) {
    put_u32(b, at, v.to_bits());
}
fn get_u32(d: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}
fn get_f32(d: &[u8], at: usize) -> f32 {
    f32::from_bits(get_u32(d, at))
}

/// The payload of `m` and its length.
pub fn payload(m: &Message) -> ([u8; 8], usize) {
    let mut b = [0u8; 8];
    let len = match *m {
        Message::Heartbeat(h) => {
            put_u32(&mut b, 0, h.axis_error.0);
            b[4] = h.axis_state.to_raw();
            b[5] = h.procedure_result.to_raw();
            b[6] = h.trajectory_done as u8;
            8
        }
        Message::Estop => 0,
        Message::GetError {
            active_errors,
            disarm_reason,
        } => {
            put_u32(&mut b, 0, active_errors.0);
            put_u32(&mut b, 4, disarm_reason.0);
            8
        }
        Message::SetAxisState(s) => {
            put_u32(&mut b, 0, u32::from(s.to_raw()));
            4
        }
        Message::EncoderEstimates { pos_turns, vel_turns_s } => {
            put_f32(&mut b, 0, pos_turns);
            put_f32(&mut b, 4, vel_turns_s);
            8
        }
        Message::SetControllerMode { control, input } => {
            put_u32(&mut b, 0, control.to_raw());
            put_u32(&mut b, 4, input.to_raw());
            8
        }
        Message::SetInputVel {
            vel_turns_s,
            torque_ff_nm,
        } => {
            put_f32(&mut b, 0, vel_turns_s);
            put_f32(&mut b, 4, torque_ff_nm);
            8
        }
        Message::SetInputTorque(t) => {
            put_f32(&mut b, 0, t);
            4
        }
        Message::SetLimits {
            vel_limit_turns_s,
            current_limit_a,
        } => {
            put_f32(&mut b, 0, vel_limit_turns_s);
            put_f32(&mut b, 4, current_limit_a);
            8
        }
        Message::Iq { setpoint_a, measured_a } => {
            put_f32(&mut b, 0, setpoint_a);
            put_f32(&mut b, 4, measured_a);
            8
        }
        Message::Reboot(a) => {
            b[0] = a;
            1
        }
        Message::ClearErrors { identify } => {
            b[0] = identify as u8;
            1
        }
        Message::Torques { target_nm, estimate_nm } => {
            put_f32(&mut b, 0, target_nm);
            put_f32(&mut b, 4, estimate_nm);
            8
        }
        Message::SetAxisNodeId(n) => {
            put_u32(&mut b, 0, n);
            4
        }
    };
    (b, len)
}

/// `m` as a classic frame to or from `node`.
pub fn encode(node: u8, m: &Message) -> Frame {
    let (b, len) = payload(m);
    // An id of 11 bits and at most 8 bytes: a classic frame cannot refuse them.
    Frame::new(can_id(node, m.cmd()), &b[..len]).unwrap_or_else(|_| empty(can_id(node, m.cmd())))
}

/// A remote (RTR) frame asking `node` for the `Get_*` message `cmd`.
pub fn request(node: u8, cmd: u8) -> Frame {
    let id = can_id(node, cmd);
    Frame::new_remote(id, false, 8).unwrap_or_else(|_| empty(id))
}

fn empty(id: u32) -> Frame {
    // Unreachable for 11-bit ids: `Frame::new` with no data never fails for them.
    match Frame::new(id & 0x7FF, &[]) {
        Ok(f) => f,
        Err(_) => empty(0),
    }
}

/// The node and message of a received frame.
pub fn decode(f: &Frame) -> Result<(u8, Message), DecodeError> {
    if f.extended || !matches!(f.kind, FrameKind::Data | FrameKind::Remote) || f.id > 0x7FF {
        return Err(DecodeError::NotCanSimple { id: f.id });
    }
    let (node, c) = split_id(f.id);
    if f.kind == FrameKind::Remote {
        return Err(DecodeError::Request { node, cmd: c });
    }
    let d = f.data();
    let need = |name: &'static str, n: usize| -> Result<(), DecodeError> {
        if d.len() < n {
            Err(DecodeError::Short {
                name,
                node,
                got: d.len() as u8,
                need: n as u8,
            })
        } else {
            Ok(())
        }
    };
    let m = match c {
        cmd::HEARTBEAT => {
            // 0.5 sends 8 bytes with the state as a u32 at byte 4; its upper
            // bytes are 0 for every state, so the 0.6 reading agrees.
            need("Heartbeat", 5)?;
            Message::Heartbeat(Heartbeat {
                axis_error: AxisError(get_u32(d, 0)),
                axis_state: AxisState::from_raw(d[4]),
                procedure_result: ProcedureResult::from_raw(d.get(5).copied().unwrap_or(0)),
                trajectory_done: d.get(6).is_some_and(|b| b & 1 == 1),
            })
        }
        cmd::ESTOP => Message::Estop,
        cmd::GET_ERROR => {
            need("Get_Error", 8)?;
            Message::GetError {
                active_errors: AxisError(get_u32(d, 0)),
                disarm_reason: AxisError(get_u32(d, 4)),
            }
        }
        cmd::SET_AXIS_STATE => {
            need("Set_Axis_State", 4)?;
            Message::SetAxisState(AxisState::from_raw(get_u32(d, 0).min(255) as u8))
        }
        cmd::GET_ENCODER_ESTIMATES => {
            need("Get_Encoder_Estimates", 8)?;
            Message::EncoderEstimates {
                pos_turns: get_f32(d, 0),
                vel_turns_s: get_f32(d, 4),
            }
        }
        cmd::SET_CONTROLLER_MODE => {
            need("Set_Controller_Mode", 8)?;
            Message::SetControllerMode {
                control: ControlMode::from_raw(get_u32(d, 0)),
                input: InputMode::from_raw(get_u32(d, 4)),
            }
        }
        cmd::SET_INPUT_VEL => {
            need("Set_Input_Vel", 8)?;
            Message::SetInputVel {
                vel_turns_s: get_f32(d, 0),
                torque_ff_nm: get_f32(d, 4),
            }
        }
        cmd::SET_INPUT_TORQUE => {
            need("Set_Input_Torque", 4)?;
            Message::SetInputTorque(get_f32(d, 0))
        }
        cmd::SET_LIMITS => {
            need("Set_Limits", 8)?;
            Message::SetLimits {
                vel_limit_turns_s: get_f32(d, 0),
                current_limit_a: get_f32(d, 4),
            }
        }
        cmd::GET_IQ => {
            need("Get_Iq", 8)?;
            Message::Iq {
                setpoint_a: get_f32(d, 0),
                measured_a: get_f32(d, 4),
            }
        }
        cmd::REBOOT => Message::Reboot(d.first().copied().unwrap_or(0)),
        cmd::CLEAR_ERRORS => Message::ClearErrors {
            identify: d.first().is_some_and(|b| *b != 0),
        },
        cmd::GET_TORQUES => {
            need("Get_Torques", 8)?;
            Message::Torques {
                target_nm: get_f32(d, 0),
                estimate_nm: get_f32(d, 4),
            }
        }
        _ => return Err(DecodeError::Unknown { node, cmd: c }),
    };
    Ok((node, m))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_put_the_node_above_the_command() {
        assert_eq!(can_id(0, cmd::HEARTBEAT), 0x001);
        assert_eq!(can_id(1, cmd::SET_INPUT_TORQUE), 0x02E);
        assert_eq!(can_id(63, cmd::GET_TORQUES), 0x7FC);
        assert_eq!(split_id(0x02E), (1, cmd::SET_INPUT_TORQUE));
    }

    #[test]
    fn a_heartbeat_lays_out_error_state_result_and_flag() {
        let h = Heartbeat {
            axis_error: AxisError(0x0100_0000),
            axis_state: AxisState::ClosedLoopControl,
            procedure_result: ProcedureResult::Success,
            trajectory_done: true,
        };
        let f = encode(3, &Message::Heartbeat(h));
        assert_eq!(f.id, 0x061);
        assert_eq!(f.data(), &[0, 0, 0, 1, 8, 0, 1, 0]);
        assert_eq!(decode(&f), Ok((3, Message::Heartbeat(h))));
    }

    #[test]
    fn set_input_torque_is_a_little_endian_float_of_four_bytes() {
        let f = encode(0, &Message::SetInputTorque(1.5));
        assert_eq!(f.data(), &1.5f32.to_le_bytes());
        assert_eq!(decode(&f), Ok((0, Message::SetInputTorque(1.5))));
    }

    #[test]
    fn short_frames_and_requests_are_typed_errors() {
        let f = Frame::new(can_id(2, cmd::GET_ENCODER_ESTIMATES), &[0; 4]).unwrap();
        assert!(matches!(
            decode(&f),
            Err(DecodeError::Short {
                node: 2,
                got: 4,
                need: 8,
                ..
            })
        ));
        let r = request(2, cmd::GET_ENCODER_ESTIMATES);
        assert_eq!(
            decode(&r),
            Err(DecodeError::Request {
                node: 2,
                cmd: cmd::GET_ENCODER_ESTIMATES
            })
        );
    }
}
