//! # The paper's region-based adaptive tracking law, as a pure library
//!
//! Equation numbers are those of the paper, *Human-Guided Robotic
//! Manipulation: Theory and Experiments* (equations (4)-(16) and (19)).
//! Everything here is pure arithmetic on fixed-size nalgebra types: no I/O, no
//! allocation and no locks on the per-period path ([`TrackingLaw::step`]); only
//! configuration ([`LawConfig::validate`], [`TrackingLaw::new`]) allocates, for
//! error and warning messages.
//!
//! One module per concern:
//! - [`region`]: the region function f(x) of (4) (and the high-order f_h under
//!   (6)), its bounds x_b (fixed in task space with a side-dependent value, or
//!   moving with x_d), its analytic gradient and time derivatives, and the
//!   reference vector x_dot_a defined under (11);
//! - [`potential`]: the potentials P_t (5), P_h (6), P_H-R (7), P_R-H (9) and the
//!   region errors Delta eps_H-R (8) and Delta eps_R-H (10);
//! - [`reference`](mod@reference): the damped pseudo-inverse J^+, the reference velocity
//!   qdot_r (11) and its analytic time derivative qddot_r, with the optional
//!   smooth reference-speed limit (`reference_speed_limit`) and why (15)-(16)
//!   still hold with it;
//! - [`adaptive`]: the sliding vector s, the control law (13), the update law
//!   and the Lyapunov function (15);
//! - [`camera`]: the adaptive image Jacobian (the camera's k, phi and offset
//!   estimated online, an option) and how (15)-(16) extend to it;
//! - [`trajectory`]: the desired trajectory (setpoint or circle);
//! - [`config`]: the `[controller.law]` section (serde), validation with typed
//!   errors naming the key, and theorem 1's condition (19) as a warning;
//! - [`handover`]: the hand-over between a hand on the handle's enabling
//!   switch and the robot's drive (beta P in place of P, and why (15)-(16)
//!   still hold);
//! - [`tracking`]: the stateful [`TrackingLaw`] that holds theta_hat and does
//!   one step per period.
//!
//! Typical use by the period loop:
//!
//! ```
//! use srx_controller::law::{TrackingLaw, LawConfig, LawInput};
//! use srx_arm::model::{ArmParams, Camera};
//! let cfg: LawConfig = toml::from_str(r#"
//!     scenario = "robot-human"
//!     task_space = "cartesian"
//!     n = 4
//!     k_x = 2.0
//!     alpha = 10.0
//!     k_s = [2.0, 2.0]
//!     l_d = [0.5, 0.5, 0.5]
//!     trajectory = { kind = "setpoint", position = [-0.4, 0.2] }
//!     region = { n_x = 2, radius = [0.1, 0.1] }
//! "#).unwrap();
//! let mut ctl = TrackingLaw::new(&cfg, &ArmParams::default(), &Camera::default()).unwrap();
//! for w in ctl.warnings() { eprintln!("{w}"); }
//! let q = nalgebra::Vector2::new(0.5, 1.2);
//! let input = LawInput { t: 0.0, q, qdot: nalgebra::Vector2::zeros(), psd: None };
//! let out = ctl.step(&input, 0.002);
//! assert!(out.tau.iter().all(|v| v.is_finite()));
//! ```

pub mod adaptive;
pub mod camera;
pub mod config;
pub mod friction;
pub mod handover;
pub mod potential;
pub mod reference;
pub mod region;
pub mod tracking;
/// The desired trajectory (setpoint or circle): in `srx-arm`, which the
/// simulator also reads it from (for the person page).
pub use srx_arm::trajectory;

pub use config::{LawConfig, LawConfigError, LawWarning, Scenario, TaskSpace};
pub use handover::{Blend, HandOver};
pub use region::{Bounds, RegionFn};
pub use tracking::{ActiveRegion, LawInput, LawOutput, TrackingLaw};
pub use trajectory::{Desired, Trajectory};

pub use srx_arm::{Mat2, Vec2};
/// 3-vector of f64: the dynamic parameters theta_d and their estimate.
pub type Vec3 = nalgebra::Vector3<f64>;
