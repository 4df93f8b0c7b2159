//! # srx-arm: the SRX-4CH SCARA arm as math
//!
//! What both the controller and the simulated ECU need to know about the first
//! two joints of the arm and its camera, and nothing else: pure functions on
//! nalgebra's fixed-size types, no I/O but loading the experiment file. The
//! controller holds an *estimate* of these parameters, the simulator the
//! "true" ones; both depend on this crate and neither on the other.
//!
//! Start here:
//!
//! - [`model`]: [`Kinematics`](model::Kinematics) (r(q), the Jacobian and its
//!   derivative), [`ArmParams`](model::ArmParams) and the dynamics in the
//!   paper's form (3) with its linear parameterisation Y_d theta_d
//!   ([`regressor`](model::regressor)), and the PSD [`Camera`](model::Camera)'s
//!   image mapping and image Jacobian (2).
//! - [`trajectory`]: the desired trajectory x_d(t) of `[controller.law]`
//!   (setpoint or circle) with its derivatives; the law tracks it, the
//!   simulator's person page draws it.
//! - [`experiment`]: the experiment file that both processes read, each taking
//!   its own sections; errors name the file, line and key.
//!
//! [`Vec2`] and [`Mat2`] are the project's one spelling of a 2-vector and a
//! 2x2 matrix.

#![warn(missing_docs)]

pub mod experiment;
pub mod model;
pub mod trajectory;

pub use model::{Mat2, Vec2};
