//! # srx-drives: commodity joint drives on CAN, without std
//!
//! The frames, scaling and drive-side state of the actuators people build
//! arms from, as pure `no_std` code that both ends share: the controller's
//! joint backends encode commands and decode feedback with it, and the
//! simulator's emulations answer with it.
//!
//! - [`odrive`]: ODrive CANSimple (firmware 0.6), ids `node << 5 | cmd`.
//! - [`mit`]: the MIT-mode packed command and reply (CubeMars AK series).

#![no_std]
#![warn(missing_docs)]

pub mod mit;
pub mod odrive;
