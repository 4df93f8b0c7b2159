//! The protocol of `dbc/srx4ch.dbc` as typed messages (contract A), generated
//! by srx-dbc (`dbc-tool/src/codegen.rs`) into `messages_gen.rs`, checked in.
//!
//! One `Copy` struct per message holds the payload bytes; signals are read and
//! written through accessors in physical units (`tau1()`, `set_tau1(v)`), raw
//! units (`tau1_raw()`), or value-table enums (`enable()` returns
//! [`TorqueCmdEnable`]). Setting a value outside the DBC range is an
//! [`EncodeError`], never a clamp. E2E messages have `seal(cycle)` and
//! `crc_ok()`. [`decode`] dispatches a payload by id into [`Message`].
//!
//! ```
//! use srx_protocol::messages::{decode, Message, TorqueCmd, TorqueCmdEnable};
//! let mut cmd = TorqueCmd::new(TorqueCmdEnable::On, 1.5, -0.25).unwrap();
//! cmd.seal(42);
//! let frame = cmd.to_frame();
//! match decode(frame.id, frame.data()).unwrap() {
//!     Message::TorqueCmd(c) => {
//!         assert!(c.crc_ok());
//!         assert_eq!(c.alive_counter_raw(), 42 % 16);
//!         assert_eq!(c.tau1(), 1.5);
//!     }
//!     other => panic!("{other:?}"),
//! }
//! ```

use crate::codec::RangeError;

/// A signal value that cannot be encoded (out of the DBC range, not finite,
/// or a raw value that does not fit the bits).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{message}.{signal}: {error}")]
pub struct EncodeError {
    /// Message name.
    pub message: &'static str,
    /// Signal name (as in the DBC).
    pub signal: &'static str,
    /// What is wrong with the value.
    pub error: RangeError,
}

/// A payload or frame that is not the message it was decoded as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The protocol defines no message with this id.
    #[error("id 0x{id:X} is not a message of the SRX-4CH protocol")]
    UnknownId {
        /// The frame's CAN id.
        id: u32,
    },
    /// The payload length differs from the DBC's DLC for this id.
    #[error("frame 0x{id:X} has {got} data bytes, the protocol says {expected}")]
    WrongLength {
        /// The frame's CAN id.
        id: u32,
        /// The DBC's DLC for this id \[bytes\].
        expected: usize,
        /// The payload's length \[bytes\].
        got: usize,
    },
    /// `from_frame` of one message type got a frame with another id.
    #[error("frame id 0x{got:X}{} is not the expected 0x{expected:X}", if *.extended { " (29-bit)" } else { "" })]
    WrongId {
        /// The id of the message type.
        expected: u32,
        /// The frame's CAN id.
        got: u32,
        /// The frame has a 29-bit id.
        extended: bool,
    },
    /// A remote or error frame carries no payload to decode.
    #[error("frame 0x{id:X} is not a data frame")]
    NotData {
        /// The frame's CAN id.
        id: u32,
    },
}

include!("messages_gen.rs");
