//! The desired trajectory x_d(t) with its first two derivatives, in task-space
//! units (volts in image space, metres in Cartesian space).
//!
//! - setpoint: x_d = const (experiment 2: r_d = (-0.4, 0.2) m);
//! - circle: x_d = c + a [sin(w t), cos(w t)] (experiment 1: c = (-1, 1) V,
//!   a = 1 V, w = 0.4 rad/s).

use crate::Vec2;
use serde::{Deserialize, Serialize};

/// A desired trajectory, as written in `[controller.law.trajectory]`
/// (`kind = "setpoint"` or `kind = "circle"`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Trajectory {
    /// A fixed desired position.
    Setpoint {
        /// x_d [task units].
        position: [f64; 2],
    },
    /// x_d = center + amplitude [sin(omega t), cos(omega t)].
    Circle {
        /// c [task units].
        center: [f64; 2],
        /// a [task units].
        amplitude: f64,
        /// w [rad/s].
        omega: f64,
    },
}

/// x_d, xdot_d and xddot_d at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Desired {
    /// Desired position x_d.
    pub x: Vec2,
    /// Desired velocity xdot_d.
    pub xdot: Vec2,
    /// Desired acceleration xddot_d.
    pub xddot: Vec2,
}

impl Trajectory {
    /// x_d(t), xdot_d(t), xddot_d(t).
    pub fn at(&self, t: f64) -> Desired {
        match *self {
            Trajectory::Setpoint { position } => Desired {
                x: Vec2::new(position[0], position[1]),
                xdot: Vec2::zeros(),
                xddot: Vec2::zeros(),
            },
            Trajectory::Circle {
                center,
                amplitude: a,
                omega: w,
            } => {
                let (s, c) = (w * t).sin_cos();
                Desired {
                    x: Vec2::new(center[0] + a * s, center[1] + a * c),
                    xdot: Vec2::new(a * w * c, -a * w * s),
                    xddot: Vec2::new(-a * w * w * s, -a * w * w * c),
                }
            }
        }
    }

    /// The smallest axis-aligned box that holds every x_d(t): (min, max).
    pub fn extent(&self) -> (Vec2, Vec2) {
        match *self {
            Trajectory::Setpoint { position } => {
                let p = Vec2::new(position[0], position[1]);
                (p, p)
            }
            Trajectory::Circle { center, amplitude, .. } => {
                let c = Vec2::new(center[0], center[1]);
                let a = Vec2::repeat(amplitude.abs());
                (c - a, c + a)
            }
        }
    }
}
