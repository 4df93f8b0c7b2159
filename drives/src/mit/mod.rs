//! MIT mode (CubeMars AK series): the packed 8-byte command, the reply, and the per-model limits.
//!
//! "MIT mode" is the CAN protocol of the MIT mini-cheetah motor controller,
//! which CubeMars' AK actuators (and several copies) speak. Every value on
//! the wire is an unsigned integer that maps linearly onto a range the
//! firmware was built with (the model's [`Limits`]); the frame carries no
//! units and no model, so both ends must agree on the model.
//!
//! - [`Special`]: the three 8-byte frames that are not commands: enter motor
//!   mode (`FF FF FF FF FF FF FF FC`), exit motor mode (`.. FD`), set the
//!   current position as zero (`.. FE`).
//! - [`Command`] / [`encode_command`] / [`decode_command`]: the packed
//!   command, position 16 bit, velocity 12, kp 12, kd 12, feed-forward
//!   torque 12, big-endian (most significant bits first). The motor applies
//!   `tau = kp (p_des - p) + kd (v_des - v) + tau_ff`; the paper's torque law
//!   sends kp = kd = 0 ([`Command::torque_only`]).
//! - [`Reply`] / [`decode_reply`] / [`encode_reply`]: the answer to every
//!   frame: the motor id in byte 0, position 16 bit, velocity 12, torque 12;
//!   CubeMars firmware adds the temperature (byte 6) and an error code
//!   ([`MotorError`], byte 7), the mini-cheetah sends 6 bytes.
//! - [`scale`]: the float <-> unsigned mapping ([`scale::to_uint`],
//!   [`scale::to_float`]) with its quantisation step.
//! - [`Model`] / [`AK80_9`] / [`model_by_name`]: the per-model limits.
//!
//! Ids: a command goes to the motor's CAN id (11 bit); the reply comes on
//! the master id (0 unless the builder set another in CubeMars' tool), with
//! the motor's id in byte 0. Values are at the actuator's output, after its
//! own gearbox.
//!
//! Sources (read, not copied): CubeMars "AK Series Actuator Driver Manual",
//! chapter "MIT mode" (special frames, the command and reply layouts, the
//! error codes, the per-model ranges table); the MIT mini-cheetah motor
//! controller firmware (`math_ops` float/uint scaling, `CAN_com` packing).

mod frame;
mod model;
pub mod scale;
#[cfg(test)]
mod tests;

pub use frame::{
    COMMAND_LEN, Command, Field, MotorError, MotorFrame, REPLY_LEN_CHEETAH, REPLY_LEN_CUBEMARS, Reply, ReplyBytes,
    Special, decode_command, decode_reply, encode_command, encode_reply,
};
pub use model::{AK80_9, Limits, MODELS, Model, Range, model_by_name};

/// The CAN id a reply comes on unless the builder set another master id.
pub const DEFAULT_MASTER_ID: u32 = 0;

/// The largest motor id (an 11-bit standard id; CubeMars' tool offers 1..=127,
/// the mini-cheetah any byte).
pub const MAX_MOTOR_ID: u32 = 0x7FF;

/// A frame that is not valid MIT mode.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum MitError {
    /// A command must be exactly 8 bytes.
    #[error("an MIT command has 8 data bytes, this frame {len}")]
    CommandLength {
        /// The frame's length.
        len: usize,
    },
    /// A reply has 6 (mini-cheetah) or 8 (CubeMars) bytes.
    #[error("an MIT reply has 6 or 8 data bytes, this frame {len}")]
    ReplyLength {
        /// The frame's length.
        len: usize,
    },
    /// A command field was NaN or infinite: it has no packed value.
    #[error("the command's {field} is not a finite number")]
    NotFinite {
        /// Which field.
        field: Field,
    },
    /// The packed command would be all ones bar the last nibble, which the
    /// motor reads as a special frame (enter/exit motor mode, set zero).
    #[error("this command packs to the special frame {special:?}; the motor would not read it as a command")]
    CollidesWithSpecial {
        /// The special frame it would be.
        special: Special,
    },
}
