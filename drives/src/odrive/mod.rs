//! ODrive CANSimple (firmware 0.6): command ids, frame layouts, the axis
//! state and the error bits, as pure `no_std` code.
//!
//! Learned from ODrive's published documentation for firmware 0.6 ("CAN
//! Protocol" > "Messages", "CAN Bus Guide", the API reference's `AxisState`,
//! `ODriveError`, `ControlMode`, `InputMode` and `ProcedureResult`
//! enumerations). The layout is the same for every axis:
//!
//! - an 11-bit standard id `node << 5 | cmd` ([`can_id`], [`split_id`]):
//!   node ids 0..=63, commands 0..=31;
//! - little-endian fields, IEEE 754 `f32` for physical values; positions in
//!   turns of the motor, velocities in turns/s, torques in N m at the motor
//!   (the drive converts with its own `motor.config.torque_constant`);
//! - requests for the `Get_*` messages are remote (RTR) frames of the same
//!   id; the drive also sends them cyclically at the rates set in
//!   `axis.config.can.*_msg_rate_ms` (0: off).
//!
//! Where firmware 0.5 differs (also in `docs/backends/odrive.md`):
//! the Heartbeat carries `Axis_Error` and `Axis_State` only (no procedure
//! result, no trajectory-done flag in byte 6 before 0.5.4); command 0x006 is
//! `Set_Axis_Node_ID` in 0.5 and `Address` in 0.6; 0x003 is `Get_Motor_Error`
//! in 0.5 and `Get_Error` (active errors, disarm reason) in 0.6; 0x004/0x005
//! are `Get_Encoder_Error`/`Get_Sensorless_Error` in 0.5 and the SDO pair
//! (`RxSdo`, `TxSdo`) in 0.6; 0x01C is `Get_ADC_Voltage` in 0.5 and
//! `Get_Torques` in 0.6; 0x01D is `Get_Controller_Error` in 0.5 and
//! `Get_Powers` in 0.6; and 0.5's error words are per object (axis, motor,
//! encoder, controller) where 0.6 has one `ODriveError` word.

mod error;
mod msg;

pub use error::{AxisError, OdriveError, ProcedureResult};
pub use msg::{
    AxisState, ControlMode, DecodeError, Heartbeat, InputMode, Message, can_id, decode, encode, payload, request,
    split_id,
};

/// The highest node id CANSimple addresses (6 bits).
pub const MAX_NODE_ID: u8 = 0x3F;

/// The command ids of CANSimple (firmware 0.6), in the 5 low bits of the id.
pub mod cmd {
    /// Version of the hardware and firmware (0.6.x; absent in 0.5).
    pub const GET_VERSION: u8 = 0x00;
    /// Heartbeat: axis error, state, procedure result, trajectory done (drive -> host, cyclic).
    pub const HEARTBEAT: u8 = 0x01;
    /// Emergency stop: disarms the axis with `ESTOP_REQUESTED` (host -> drive, no payload).
    pub const ESTOP: u8 = 0x02;
    /// Active errors and disarm reason (drive -> host, cyclic or on request).
    pub const GET_ERROR: u8 = 0x03;
    /// Read or write an endpoint by id (host -> drive; 0.6).
    pub const RX_SDO: u8 = 0x04;
    /// The answer to `RxSdo` (drive -> host; 0.6).
    pub const TX_SDO: u8 = 0x05;
    /// Node id and serial number (0.6: `Address`; 0.5: `Set_Axis_Node_ID`).
    pub const ADDRESS: u8 = 0x06;
    /// 0.5's name of [`ADDRESS`]: set the axis' node id (u32).
    pub const SET_AXIS_NODE_ID: u8 = 0x06;
    /// Request an axis state (host -> drive).
    pub const SET_AXIS_STATE: u8 = 0x07;
    /// Position \[turns\] and velocity \[turns/s\] estimates (drive -> host, cyclic).
    pub const GET_ENCODER_ESTIMATES: u8 = 0x09;
    /// Control mode and input mode (host -> drive).
    pub const SET_CONTROLLER_MODE: u8 = 0x0B;
    /// Position set point with velocity and torque feed-forward (host -> drive).
    pub const SET_INPUT_POS: u8 = 0x0C;
    /// Velocity set point with torque feed-forward (host -> drive).
    pub const SET_INPUT_VEL: u8 = 0x0D;
    /// Torque set point \[N m at the motor\] (host -> drive).
    pub const SET_INPUT_TORQUE: u8 = 0x0E;
    /// Velocity and current limits (host -> drive).
    pub const SET_LIMITS: u8 = 0x0F;
    /// Commanded and measured q-axis current \[A\] (drive -> host, cyclic).
    pub const GET_IQ: u8 = 0x14;
    /// FET and motor temperature (drive -> host, cyclic).
    pub const GET_TEMPERATURE: u8 = 0x15;
    /// Reboot, save or erase the configuration (host -> drive).
    pub const REBOOT: u8 = 0x16;
    /// DC bus voltage and current (drive -> host, cyclic).
    pub const GET_BUS_VOLTAGE_CURRENT: u8 = 0x17;
    /// Clear the active errors (host -> drive).
    pub const CLEAR_ERRORS: u8 = 0x18;
    /// Set the position estimate (host -> drive).
    pub const SET_ABSOLUTE_POSITION: u8 = 0x19;
    /// Torque target and torque estimate \[N m\] (drive -> host, cyclic; 0.6).
    pub const GET_TORQUES: u8 = 0x1C;
    /// Electrical and mechanical power (drive -> host, cyclic; 0.6).
    pub const GET_POWERS: u8 = 0x1D;
}
