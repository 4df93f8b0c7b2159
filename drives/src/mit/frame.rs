//! The MIT-mode frames: special frames, the packed command and the reply.
//!
//! Layouts (CubeMars AK-series driver manual, MIT mode, "control command"
//! and "reply" tables; the mini-cheetah firmware's `pack_cmd`/`unpack_reply`):
//!
//! ```text
//! command  byte 0..1  position  16 bit    reply  byte 0     motor id
//!          byte 2..3h velocity  12 bit           byte 1..2  position 16 bit
//!          byte 3l..4 kp        12 bit           byte 3..4h velocity 12 bit
//!          byte 5..6h kd        12 bit           byte 4l..5 torque   12 bit
//!          byte 6l..7 torque ff 12 bit           byte 6     temperature (CubeMars)
//!                                                byte 7     error code  (CubeMars)
//! ```
//!
//! Every field is most significant bits first (Motorola order): the command
//! is one big-endian 64-bit word `p << 48 | v << 36 | kp << 24 | kd << 12 | t`.

use super::MitError;
use super::model::Limits;
use super::scale::{to_float, to_uint};
use core::fmt;

/// The length of a command and of a special frame \[bytes\].
pub const COMMAND_LEN: usize = 8;
/// The length of a CubeMars reply (with temperature and error) \[bytes\].
pub const REPLY_LEN_CUBEMARS: usize = 8;
/// The length of a mini-cheetah reply (no temperature, no error) \[bytes\].
pub const REPLY_LEN_CHEETAH: usize = 6;

const POSITION_BITS: u32 = 16;
const VELOCITY_BITS: u32 = 12;
const GAIN_BITS: u32 = 12;
const TORQUE_BITS: u32 = 12;

/// The frames that are not commands: seven 0xFF bytes and a code.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Special {
    /// `FF .. FC`: enter motor mode (the motor starts applying commands).
    EnterMotorMode,
    /// `FF .. FD`: exit motor mode (the phases go open: no torque).
    ExitMotorMode,
    /// `FF .. FE`: the present position becomes zero.
    SetZero,
}

impl Special {
    /// The last byte that tells the three apart.
    pub const fn code(self) -> u8 {
        match self {
            Special::EnterMotorMode => 0xFC,
            Special::ExitMotorMode => 0xFD,
            Special::SetZero => 0xFE,
        }
    }

    /// The frame's 8 data bytes.
    pub const fn data(self) -> [u8; COMMAND_LEN] {
        let mut d = [0xFF; COMMAND_LEN];
        d[7] = self.code();
        d
    }

    /// The special frame these bytes are, if any.
    pub fn from_data(data: &[u8]) -> Option<Special> {
        if data.len() != COMMAND_LEN || data[..7].iter().any(|&b| b != 0xFF) {
            return None;
        }
        match data[7] {
            0xFC => Some(Special::EnterMotorMode),
            0xFD => Some(Special::ExitMotorMode),
            0xFE => Some(Special::SetZero),
            _ => None,
        }
    }
}

/// The five fields of a command, to name one in an error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// Desired position.
    Position,
    /// Desired velocity.
    Velocity,
    /// Position gain.
    Kp,
    /// Velocity gain.
    Kd,
    /// Feed-forward torque.
    Torque,
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Field::Position => "position",
            Field::Velocity => "velocity",
            Field::Kp => "kp",
            Field::Kd => "kd",
            Field::Torque => "feed-forward torque",
        })
    }
}

/// One MIT-mode command at the actuator's output: the motor applies
/// `kp (position - p) + kd (velocity - v) + torque`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Desired position \[rad\].
    pub position: f32,
    /// Desired velocity \[rad/s\].
    pub velocity: f32,
    /// Position gain \[N m/rad\].
    pub kp: f32,
    /// Velocity gain \[N m s/rad\].
    pub kd: f32,
    /// Feed-forward torque \[N m\].
    pub torque: f32,
}

impl Command {
    /// A pure torque command: kp = kd = 0, so the motor applies `torque`
    /// alone (the paper's law computes the whole torque itself).
    pub const fn torque_only(torque: f32) -> Self {
        Command {
            position: 0.0,
            velocity: 0.0,
            kp: 0.0,
            kd: 0.0,
            torque,
        }
    }

    /// Damping only: zero torque, kp = 0, the motor applies `-kd v`: the
    /// quick stop's brake.
    pub const fn damping(kd: f32) -> Self {
        Command {
            position: 0.0,
            velocity: 0.0,
            kp: 0.0,
            kd,
            torque: 0.0,
        }
    }

    /// The torque the motor applies at `position`/`velocity` for this
    /// command (the MIT-mode impedance law), before the motor's own limit.
    pub fn applied_torque(&self, position: f32, velocity: f32) -> f32 {
        self.kp * (self.position - position) + self.kd * (self.velocity - velocity) + self.torque
    }

    /// This command with every field clamped to `limits`, as the motor reads
    /// it (the packed fields cannot say more).
    pub fn saturated(&self, limits: &Limits) -> Command {
        Command {
            position: self.position.clamp(limits.position.min, limits.position.max),
            velocity: self.velocity.clamp(limits.velocity.min, limits.velocity.max),
            kp: self.kp.clamp(limits.kp.min, limits.kp.max),
            kd: self.kd.clamp(limits.kd.min, limits.kd.max),
            torque: self.torque.clamp(limits.torque.min, limits.torque.max),
        }
    }

    fn first_not_finite(&self) -> Option<Field> {
        [
            (Field::Position, self.position),
            (Field::Velocity, self.velocity),
            (Field::Kp, self.kp),
            (Field::Kd, self.kd),
            (Field::Torque, self.torque),
        ]
        .into_iter()
        .find(|(_, x)| !x.is_finite())
        .map(|(f, _)| f)
    }
}

/// Packs a command for a motor with `limits`. Out-of-range fields are
/// clamped to the range (the motor's saturation); NaN or infinite fields
/// and a command that would read as a [`Special`] frame are errors.
pub fn encode_command(cmd: &Command, limits: &Limits) -> Result<[u8; COMMAND_LEN], MitError> {
    if let Some(field) = cmd.first_not_finite() {
        return Err(MitError::NotFinite { field });
    }
    let p = u64::from(to_uint(cmd.position, limits.position, POSITION_BITS));
    let v = u64::from(to_uint(cmd.velocity, limits.velocity, VELOCITY_BITS));
    let kp = u64::from(to_uint(cmd.kp, limits.kp, GAIN_BITS));
    let kd = u64::from(to_uint(cmd.kd, limits.kd, GAIN_BITS));
    let t = u64::from(to_uint(cmd.torque, limits.torque, TORQUE_BITS));
    let data = (p << 48 | v << 36 | kp << 24 | kd << 12 | t).to_be_bytes();
    if let Some(special) = Special::from_data(&data) {
        return Err(MitError::CollidesWithSpecial { special });
    }
    Ok(data)
}

/// What a motor reads from a frame sent to its id.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MotorFrame {
    /// Enter/exit motor mode or set zero.
    Special(Special),
    /// A command, its fields as the motor's `limits` scale them.
    Command(Command),
}

/// Reads a frame sent to a motor with `limits` (the emulation's side).
pub fn decode_command(data: &[u8], limits: &Limits) -> Result<MotorFrame, MitError> {
    let bytes: [u8; COMMAND_LEN] = data
        .try_into()
        .map_err(|_| MitError::CommandLength { len: data.len() })?;
    if let Some(special) = Special::from_data(&bytes) {
        return Ok(MotorFrame::Special(special));
    }
    let w = u64::from_be_bytes(bytes);
    let field = |shift: u32, bits: u32| ((w >> shift) & ((1u64 << bits) - 1)) as u16;
    Ok(MotorFrame::Command(Command {
        position: to_float(field(48, POSITION_BITS), limits.position, POSITION_BITS),
        velocity: to_float(field(36, VELOCITY_BITS), limits.velocity, VELOCITY_BITS),
        kp: to_float(field(24, GAIN_BITS), limits.kp, GAIN_BITS),
        kd: to_float(field(12, GAIN_BITS), limits.kd, GAIN_BITS),
        torque: to_float(field(0, TORQUE_BITS), limits.torque, TORQUE_BITS),
    }))
}

/// The error code of a CubeMars reply (byte 7), named as the AK-series
/// manual's MIT-mode error table names them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum MotorError {
    /// 0: no fault.
    #[default]
    NoFault,
    /// 1: over temperature.
    OverTemperature,
    /// 2: over current.
    OverCurrent,
    /// 3: over voltage.
    OverVoltage,
    /// 4: under voltage.
    UnderVoltage,
    /// 5: encoder fault.
    EncoderFault,
    /// 6: phase current unbalance (the hardware may be damaged).
    PhaseCurrentUnbalance,
    /// A code the manual does not list.
    Unknown(u8),
}

impl MotorError {
    /// The code's value on the wire.
    pub const fn code(self) -> u8 {
        match self {
            MotorError::NoFault => 0,
            MotorError::OverTemperature => 1,
            MotorError::OverCurrent => 2,
            MotorError::OverVoltage => 3,
            MotorError::UnderVoltage => 4,
            MotorError::EncoderFault => 5,
            MotorError::PhaseCurrentUnbalance => 6,
            MotorError::Unknown(c) => c,
        }
    }

    /// The error of a code.
    pub const fn from_code(code: u8) -> Self {
        match code {
            0 => MotorError::NoFault,
            1 => MotorError::OverTemperature,
            2 => MotorError::OverCurrent,
            3 => MotorError::OverVoltage,
            4 => MotorError::UnderVoltage,
            5 => MotorError::EncoderFault,
            6 => MotorError::PhaseCurrentUnbalance,
            c => MotorError::Unknown(c),
        }
    }

    /// Whether this is a fault (anything but [`MotorError::NoFault`]).
    pub const fn is_fault(self) -> bool {
        !matches!(self, MotorError::NoFault)
    }
}

impl fmt::Display for MotorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MotorError::NoFault => f.write_str("no fault"),
            MotorError::OverTemperature => f.write_str("over temperature fault"),
            MotorError::OverCurrent => f.write_str("over current fault"),
            MotorError::OverVoltage => f.write_str("over voltage fault"),
            MotorError::UnderVoltage => f.write_str("under voltage fault"),
            MotorError::EncoderFault => f.write_str("encoder fault"),
            MotorError::PhaseCurrentUnbalance => f.write_str("phase current unbalance fault"),
            MotorError::Unknown(c) => write!(f, "error code {c} (not in the manual)"),
        }
    }
}

/// The motor's answer to a frame, at the output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reply {
    /// The replying motor's id (byte 0).
    pub motor_id: u8,
    /// Position \[rad\].
    pub position: f32,
    /// Velocity \[rad/s\].
    pub velocity: f32,
    /// The applied torque \[N m\]: CubeMars' manual calls the field current
    /// but scales it over the torque range.
    pub torque: f32,
    /// Driver temperature \[degC\] (CubeMars; `None` in a 6-byte reply).
    pub temperature_c: Option<i8>,
    /// The error code (CubeMars; `None` in a 6-byte reply).
    pub error: Option<MotorError>,
}

/// Reads a reply from a motor with `limits`: 8 bytes (CubeMars) or 6
/// (mini-cheetah: no temperature, no error).
pub fn decode_reply(data: &[u8], limits: &Limits) -> Result<Reply, MitError> {
    if data.len() != REPLY_LEN_CUBEMARS && data.len() != REPLY_LEN_CHEETAH {
        return Err(MitError::ReplyLength { len: data.len() });
    }
    let w = u64::from(data[1]) << 40
        | u64::from(data[2]) << 32
        | u64::from(data[3]) << 24
        | u64::from(data[4]) << 16
        | u64::from(data[5]) << 8;
    let field = |shift: u32, bits: u32| ((w >> shift) & ((1u64 << bits) - 1)) as u16;
    let long = data.len() == REPLY_LEN_CUBEMARS;
    Ok(Reply {
        motor_id: data[0],
        position: to_float(field(32, POSITION_BITS), limits.position, POSITION_BITS),
        velocity: to_float(field(20, VELOCITY_BITS), limits.velocity, VELOCITY_BITS),
        torque: to_float(field(8, TORQUE_BITS), limits.torque, TORQUE_BITS),
        temperature_c: long.then(|| data[6] as i8),
        error: long.then(|| MotorError::from_code(data[7])),
    })
}

/// An encoded reply: 8 bytes, of which `len` are sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReplyBytes {
    /// The bytes (the last two zero in a 6-byte reply).
    pub data: [u8; REPLY_LEN_CUBEMARS],
    /// 8 with temperature and error, 6 without.
    pub len: usize,
}

impl ReplyBytes {
    /// The bytes to send.
    pub fn as_slice(&self) -> &[u8] {
        &self.data[..self.len]
    }
}

/// Packs a reply (the emulation's side): values clamped to `limits` (NaN
/// reads as the range's low end); 8 bytes when both temperature and error
/// are given, else the mini-cheetah's 6.
pub fn encode_reply(reply: &Reply, limits: &Limits) -> ReplyBytes {
    let finite = |x: f32, min: f32| if x.is_finite() { x } else { min };
    let p = u64::from(to_uint(
        finite(reply.position, limits.position.min),
        limits.position,
        POSITION_BITS,
    ));
    let v = u64::from(to_uint(
        finite(reply.velocity, limits.velocity.min),
        limits.velocity,
        VELOCITY_BITS,
    ));
    let t = u64::from(to_uint(
        finite(reply.torque, limits.torque.min),
        limits.torque,
        TORQUE_BITS,
    ));
    let w = (p << 24 | v << 12 | t).to_be_bytes();
    let mut data = [0u8; REPLY_LEN_CUBEMARS];
    data[0] = reply.motor_id;
    data[1..6].copy_from_slice(&w[3..8]);
    let len = match (reply.temperature_c, reply.error) {
        (Some(temp), Some(err)) => {
            data[6] = temp as u8;
            data[7] = err.code();
            REPLY_LEN_CUBEMARS
        }
        _ => REPLY_LEN_CHEETAH,
    };
    ReplyBytes { data, len }
}
