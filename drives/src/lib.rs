//! # srx-drives: commodity joint drives on CAN, without std
//!
//! The frames, scaling and drive-side state of the actuators people build
//! arms from, as pure `no_std` code that both ends share: the controller's
//! joint backends encode commands and decode feedback with it, and the
//! simulator's emulations answer with it.
//!
//! - [`odrive`]: ODrive CANSimple (firmware 0.6), ids `node << 5 | cmd`.
//! - [`mit`]: the MIT-mode packed command and reply (CubeMars AK series).
//! - [`JointMap`]: a joint seen through its drive (gear, direction, zero
//!   offset): the same conversion on both ends.

#![no_std]
#![warn(missing_docs)]

pub mod mit;
pub mod odrive;

/// One joint as its drive sees it: the motor turns `gear` times per joint
/// turn, in `direction`, and reads zero at the joint angle `zero_offset`.
///
/// q = zero_offset + direction 2 pi turns / gear, qdot = direction 2 pi
/// turns_s / gear, and with an ideal gearbox the joint torque is
/// tau = direction gear tau_motor (no efficiency: a real gearbox's losses
/// are friction the law does not model).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointMap {
    /// Motor turns per joint turn (> 0).
    pub gear: f64,
    /// +1 or -1.
    pub direction: f64,
    /// The joint angle where the motor's position reads zero \[rad\].
    pub zero_offset: f64,
}

impl JointMap {
    /// A direct drive turning with the joint.
    pub const DIRECT: JointMap = JointMap {
        gear: 1.0,
        direction: 1.0,
        zero_offset: 0.0,
    };

    /// The joint angle \[rad\] of a motor position \[turns\].
    pub fn joint_angle(&self, motor_turns: f64) -> f64 {
        self.zero_offset + self.direction * core::f64::consts::TAU * motor_turns / self.gear
    }
    /// The motor position \[turns\] of a joint angle \[rad\].
    pub fn motor_turns(&self, q: f64) -> f64 {
        self.direction * (q - self.zero_offset) * self.gear / core::f64::consts::TAU
    }
    /// The joint velocity \[rad/s\] of a motor velocity \[turns/s\].
    pub fn joint_velocity(&self, motor_turns_s: f64) -> f64 {
        self.direction * core::f64::consts::TAU * motor_turns_s / self.gear
    }
    /// The motor velocity \[turns/s\] of a joint velocity \[rad/s\].
    pub fn motor_velocity(&self, qd: f64) -> f64 {
        self.direction * qd * self.gear / core::f64::consts::TAU
    }
    /// The joint torque \[N m\] of a motor torque \[N m\].
    pub fn joint_torque(&self, motor_nm: f64) -> f64 {
        self.direction * self.gear * motor_nm
    }
    /// The motor torque \[N m\] of a joint torque \[N m\].
    pub fn motor_torque(&self, tau: f64) -> f64 {
        self.direction * tau / self.gear
    }
}
