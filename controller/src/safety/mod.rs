//! The safety state machine: pure, no I/O, no allocation, `Copy` values in and out.
//!
//! ```text
//!   Disabled --(operator confirmed [request_arm]; the ECU latched in Fault/Estop
//!               with PowerUp or the acknowledged code)--> sends ResetFaults (AckFault)
//!   Disabled --(operator confirmed, ECU Ready with a fresh EcuStatus at rest,
//!               a fresh frame of every sample id, joints inside limits and
//!               below rest_qd, force Ok and below enable_force_max)--> Arming
//!                                                   [controller sends Enable]
//!   Arming   --(ECU reports Enabled; dry run: at once)--> Enabled
//!                                                   [torque ramps in over ramp_s]
//!   any      --(fault)--> Faulted     [zero torque; sends the fault's Reaction:
//!                                      QuickStop, Disable or EmergencyStop]
//!   Faulted  --(explicit reset())--> Disabled
//!   Arming/Enabled --(disable())--> Disabled         [end of run, sends Disable]
//! ```
//!
//! The controller never resets or enables the ECU on its own: without the
//! operator's confirmation ([`Safety::request_arm`]) it only observes, and a
//! latched fault other than PowerUp needs the operator to name it
//! ([`Safety::acknowledge`]).
//!
//! The period loop calls [`Safety::observe`] once per cycle with what reached
//! the bus in that cycle ([`Observation`]), runs the law only to get a torque,
//! then calls [`Safety::limit_torque`] with it and the region the law found,
//! and after sending tells the machine what it commanded ([`Safety::sent`],
//! for the torque echo check). A
//! [`Verdict`] says whether a nonzero torque may go out, scaled by how much
//! (the ramp), and which `ControllerCmd` to send. Torque goes out only in
//! `Enabled` outside dry run; every fault is a typed [`Fault`] whose
//! `Display` says what happened and which id, in one line, and whose
//! [`Fault::reaction`] says how the arm is stopped.
//!
//! ## The collaborative limits (a person at the arm)
//!
//! - **Tip speed in the human region** ([`SafetyLimits::tip_speed_max`]): the
//!   tip speed |J_r(q) qdot| (1) with the controller's link lengths. A
//!   limiter adds a Cartesian damping force -c(v) v_tip at the tip (joint
//!   torque -c(v) J_r^T J_r qdot), with c rising from 0 at 0.8 v_max to
//!   `tip_speed_damping` at v_max (quadratically, so it starts smoothly);
//!   it is passive (qdot^T tau_lim = -c |v_tip|^2 <= 0) and scaled down, never
//!   turned around, where it would push a joint past `torque_max`. Above
//!   v_max + `tip_speed_tolerance` the run stops: [`Fault::TipSpeed`].
//! - **Joint, torque and force limits** inside the arm's end stops, below
//!   the amplifier saturation and the force sensor's range (checked when
//!   the file loads, `config.rs`); a torque **slew limit** bounds the change
//!   of the command per cycle (it never faults: it shapes the command).
//! - **Contact**: a measured force above `contact_force_max` while the law
//!   is in the robot region (where no hand is expected): [`Fault::Contact`].
//! - **Sensor diagnostics**: the age of every value the law uses
//!   ([`Fault::SampleAge`]); missing frames counted in a sliding window, not
//!   only in a row ([`Fault::MissingFrameRate`]); the encoders' positions
//!   against their integrated velocities ([`Fault::EncoderMismatch`]) and a
//!   value that stays frozen while the other signal says the joint moves
//!   ([`Fault::EncoderFrozen`]).
//!
//! ## Where things are
//!
//! - `limits.rs`: [`SafetyLimits`], what the machine enforces, and their defaults.
//! - `fault.rs`: the typed [`Fault`]s, [`BusFault`], and each fault's
//!   [`Reaction`]; `message.rs`: their one-line messages (`Display`).
//! - `machine.rs`: the machine ([`Safety`], [`State`], [`Observation`],
//!   [`Verdict`]) and the order of its checks, with its parts:
//!   `machine/enable.rs` (the enable sequence and [`Unmet`]),
//!   `machine/checks.rs` (sensor values, missing and old frames, the torque
//!   echo) and `machine/torque.rs` (the collaborative limits on the torque).
//! - `encoder.rs`: the encoders' positions against their integrated velocities.
//! - `window.rs`: counting over sliding windows of cycles (missing frames,
//!   E2E errors, the ECU's rejected commands).

mod encoder;
mod fault;
mod limits;
mod machine;
mod message;
#[cfg(test)]
mod test_support;
mod window;

pub use fault::{BusFault, Fault, Reaction};
pub use limits::SafetyLimits;
pub use machine::{FAULT_POWER_UP, Observation, Safety, State, Unmet, Verdict};
pub use window::REJECTED_WIRE_MAX;
