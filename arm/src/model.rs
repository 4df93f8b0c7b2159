//! The robot description of the first two joints of a SONY SRX-4CH SCARA:
//! kinematics, the PSD camera's image mapping, and the dynamics in the
//! paper's form (3) with its linear parameterisation Y_d theta_d.
//!
//! Both the controller (which holds an *estimate* of [`ArmParams`]) and the
//! simulated ECU (which holds the "true" values) use this module, so neither
//! depends on the other. The two joints move in a horizontal plane, so
//! gravity g(q) is zero.
//!
//! Notation: q = [q1, q2] (q2 relative to link 1), c1 = cos q1,
//! c12 = cos(q1 + q2), and so on.

use nalgebra::{Matrix2, Matrix2x3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// 2-vector of f64 (joint or task space).
pub type Vec2 = Vector2<f64>;
/// 2x2 matrix of f64.
pub type Mat2 = Matrix2<f64>;
/// The dynamic parameters theta_d = [th1, th2, th3].
pub type Theta = Vector3<f64>;
/// The dynamic regressor Y_d (2 x 3).
pub type Regressor = Matrix2x3<f64>;

/// Link lengths, masses and inertias of the two-link arm.
///
/// The defaults are **estimates**: l1 = 0.35 m and l2 = 0.25 m are the arm
/// lengths of the SRX-600 series (the SRX-4CH's exact values are not
/// published); masses, centres of mass, link inertias and rotor inertias are
/// plausible values for an arm of that size, not measurements.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmParams {
    /// Length of link 1, joint 1 to joint 2 \[m\].
    pub l1: f64,
    /// Length of link 2, joint 2 to the end effector \[m\].
    pub l2: f64,
    /// Mass of link 1 \[kg\] (estimate).
    pub m1: f64,
    /// Distance from joint 1 to the centre of mass of link 1 \[m\] (estimate).
    pub lc1: f64,
    /// Inertia of link 1 about its centre of mass \[kg m^2\] (estimate).
    pub i1: f64,
    /// Mass of link 2 \[kg\] (estimate).
    pub m2: f64,
    /// Distance from joint 2 to the centre of mass of link 2 \[m\] (estimate).
    pub lc2: f64,
    /// Inertia of link 2 about its centre of mass \[kg m^2\] (estimate).
    pub i2: f64,
    /// Reflected rotor inertia of motor 1 at joint 1 \[kg m^2\] (estimate):
    /// adds to M11 only, so it enters th1.
    pub rotor1: f64,
    /// Reflected rotor inertia of motor 2 \[kg m^2\] (estimate). Modelled as
    /// extra inertia turning with link 2, so it enters th1 and th3; this keeps
    /// the three-parameter form of (3). (A rotor mounted on link 1 would add
    /// to M22 alone, which this form cannot express; the difference is below
    /// the uncertainty of the other estimates.)
    pub rotor2: f64,
}

impl Default for ArmParams {
    fn default() -> Self {
        ArmParams {
            l1: 0.35,
            l2: 0.25,
            m1: 10.0,
            lc1: 0.18,
            i1: 0.12,
            m2: 5.0,
            lc2: 0.12,
            i2: 0.04,
            rotor1: 0.01,
            rotor2: 0.005,
        }
    }
}

impl ArmParams {
    /// The dynamic parameters theta_d of (3):
    /// th1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2) (+ rotor terms),
    /// th2 = m2 l1 lc2, th3 = I2 + m2 lc2^2 (+ rotor 2).
    pub fn theta(&self) -> Theta {
        let th1 = self.i1
            + self.m1 * self.lc1.powi(2)
            + self.i2
            + self.m2 * (self.l1.powi(2) + self.lc2.powi(2))
            + self.rotor1
            + self.rotor2;
        let th2 = self.m2 * self.l1 * self.lc2;
        let th3 = self.i2 + self.m2 * self.lc2.powi(2) + self.rotor2;
        Theta::new(th1, th2, th3)
    }

    /// The arm's kinematics (the lengths only).
    pub fn kinematics(&self) -> Kinematics {
        Kinematics {
            l1: self.l1,
            l2: self.l2,
        }
    }
}

/// Forward kinematics and Cartesian Jacobian of the planar two-link arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics {
    /// Length of link 1 \[m\].
    pub l1: f64,
    /// Length of link 2 \[m\].
    pub l2: f64,
}

/// sin and cos of q1 and of q1 + q2: everything r(q), J_r(q) and its rate
/// need of the angles, computed once per control step ([`Kinematics::trig`])
/// instead of once per function (four libm calls each).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointTrig {
    /// sin q1.
    pub s1: f64,
    /// cos q1.
    pub c1: f64,
    /// sin (q1 + q2).
    pub s12: f64,
    /// cos (q1 + q2).
    pub c12: f64,
}

impl Kinematics {
    /// The sines and cosines of `q` that [`position_at`](Self::position_at),
    /// [`jacobian_at`](Self::jacobian_at) and
    /// [`jacobian_dot_at`](Self::jacobian_dot_at) share.
    #[inline]
    pub fn trig(q: &Vec2) -> JointTrig {
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        JointTrig { s1, c1, s12, c12 }
    }

    /// End-effector position r(q) = [l1 c1 + l2 c12, l1 s1 + l2 s12] \[m\].
    pub fn position(&self, q: &Vec2) -> Vec2 {
        self.position_at(&Self::trig(q))
    }

    /// [`position`](Self::position) from the angles' [`JointTrig`].
    #[inline]
    pub fn position_at(&self, t: &JointTrig) -> Vec2 {
        Vec2::new(self.l1 * t.c1 + self.l2 * t.c12, self.l1 * t.s1 + self.l2 * t.s12)
    }

    /// Cartesian Jacobian J_r(q) = dr/dq of (1).
    pub fn jacobian(&self, q: &Vec2) -> Mat2 {
        self.jacobian_at(&Self::trig(q))
    }

    /// [`jacobian`](Self::jacobian) from the angles' [`JointTrig`].
    #[inline]
    pub fn jacobian_at(&self, t: &JointTrig) -> Mat2 {
        Mat2::new(
            -self.l1 * t.s1 - self.l2 * t.s12,
            -self.l2 * t.s12,
            self.l1 * t.c1 + self.l2 * t.c12,
            self.l2 * t.c12,
        )
    }

    /// Time derivative of J_r along qd (for reference accelerations).
    pub fn jacobian_dot(&self, q: &Vec2, qd: &Vec2) -> Mat2 {
        self.jacobian_dot_at(&Self::trig(q), qd)
    }

    /// [`jacobian_dot`](Self::jacobian_dot) from the angles' [`JointTrig`].
    #[inline]
    pub fn jacobian_dot_at(&self, t: &JointTrig, qd: &Vec2) -> Mat2 {
        let (s1, c1, s12, c12) = (t.s1, t.c1, t.s12, t.c12);
        let w1 = qd[0];
        let w12 = qd[0] + qd[1];
        Mat2::new(
            -self.l1 * c1 * w1 - self.l2 * c12 * w12,
            -self.l2 * c12 * w12,
            -self.l1 * s1 * w1 - self.l2 * s12 * w12,
            -self.l2 * s12 * w12,
        )
    }

    /// Inverse kinematics: the joint angles that put the end effector at `r`;
    /// with `elbow_positive` the solution has q2 >= 0, else q2 <= 0.
    /// `None` when `r` is out of reach.
    pub fn inverse(&self, r: &Vec2, elbow_positive: bool) -> Option<Vec2> {
        let d2 = r.norm_squared();
        let c2 = (d2 - self.l1 * self.l1 - self.l2 * self.l2) / (2.0 * self.l1 * self.l2);
        if !(-1.0..=1.0).contains(&c2) {
            return None;
        }
        let s2 = (1.0 - c2 * c2).sqrt() * if elbow_positive { 1.0 } else { -1.0 };
        let q2 = s2.atan2(c2);
        let q1 = r[1].atan2(r[0]) - (self.l2 * s2).atan2(self.l1 + self.l2 * c2);
        Some(Vec2::new(q1, q2))
    }
}

/// A PSD camera looking straight down at the plane of the arm:
/// x_I = k R(phi) r + o, in volts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// Scale \[V/m\].
    pub k: f64,
    /// Rotation of the image axes against the base axes \[rad\].
    pub phi: f64,
    /// Image coordinates of the base origin \[V\].
    pub offset: [f64; 2],
}

impl Default for Camera {
    fn default() -> Self {
        // An estimate: 20 V/m puts a +/-3 V field of view at +/-0.15 m around
        // the point the camera is centred on.
        Camera {
            k: 20.0,
            phi: 0.0,
            offset: [0.0, 0.0],
        }
    }
}

impl Camera {
    /// The image Jacobian J_I = k R(phi) of (2) (constant for this camera).
    pub fn jacobian(&self) -> Mat2 {
        let (s, c) = self.phi.sin_cos();
        Mat2::new(c, -s, s, c) * self.k
    }
    /// Image coordinates of a point of the plane.
    pub fn image(&self, r: &Vec2) -> Vec2 {
        self.jacobian() * r + Vec2::new(self.offset[0], self.offset[1])
    }
    /// The point of the plane seen at image coordinates `x`.
    pub fn to_plane(&self, x: &Vec2) -> Vec2 {
        let (s, c) = self.phi.sin_cos();
        let rt = Mat2::new(c, s, -s, c) / self.k;
        rt * (x - Vec2::new(self.offset[0], self.offset[1]))
    }
    /// J(q) = J_I J_r(q), the Jacobian from joint space to image space (2).
    pub fn joint_jacobian(&self, kin: &Kinematics, q: &Vec2) -> Mat2 {
        self.jacobian() * kin.jacobian(q)
    }
}

/// Inertia matrix M(q) of (3): M11 = th1 + 2 th2 c2, M12 = M21 = th3 + th2 c2,
/// M22 = th3.
pub fn inertia(theta: &Theta, q: &Vec2) -> Mat2 {
    inertia_at(theta, q[1].cos())
}

/// [`inertia`] from c2 = cos q2.
#[inline]
pub fn inertia_at(theta: &Theta, c2: f64) -> Mat2 {
    let m12 = theta[2] + theta[1] * c2;
    Mat2::new(theta[0] + 2.0 * theta[1] * c2, m12, m12, theta[2])
}

/// Coriolis and centrifugal matrix C(q, qd) = 1/2 Mdot + S of (3), in the
/// Christoffel form C = [[h qd2, h (qd1 + qd2)], [-h qd1, 0]], h = -th2 s2,
/// so that Mdot - 2 C is skew-symmetric.
pub fn coriolis(theta: &Theta, q: &Vec2, qd: &Vec2) -> Mat2 {
    let h = -theta[1] * q[1].sin();
    Mat2::new(h * qd[1], h * (qd[0] + qd[1]), -h * qd[0], 0.0)
}

/// Time derivative of M(q) along qd.
pub fn inertia_dot(theta: &Theta, q: &Vec2, qd: &Vec2) -> Mat2 {
    let d = -theta[1] * q[1].sin() * qd[1];
    Mat2::new(2.0 * d, d, d, 0.0)
}

/// The dynamic regressor Y_d(q, qd, qrd, qrdd) with
/// Y_d theta = M(q) qrdd + C(q, qd) qrd (gravity is zero in the horizontal plane):
/// row 1 = [qrdd1, (2 qrdd1 + qrdd2) c2 - (qd2 qrd1 + (qd1 + qd2) qrd2) s2, qrdd2],
/// row 2 = [0, qrdd1 c2 + qd1 qrd1 s2, qrdd1 + qrdd2].
pub fn regressor(q: &Vec2, qd: &Vec2, qrd: &Vec2, qrdd: &Vec2) -> Regressor {
    let (s2, c2) = q[1].sin_cos();
    regressor_at(s2, c2, qd, qrd, qrdd)
}

/// [`regressor`] from (s2, c2) = (sin q2, cos q2).
#[inline]
pub fn regressor_at(s2: f64, c2: f64, qd: &Vec2, qrd: &Vec2, qrdd: &Vec2) -> Regressor {
    Regressor::new(
        qrdd[0],
        (2.0 * qrdd[0] + qrdd[1]) * c2 - (qd[1] * qrd[0] + (qd[0] + qd[1]) * qrd[1]) * s2,
        qrdd[1],
        0.0,
        qrdd[0] * c2 + qd[0] * qrd[0] * s2,
        qrdd[0] + qrdd[1],
    )
}

/// Joint acceleration of (3) for given torques: qdd = M^-1 (tau - C qd).
/// `None` if M is singular (it never is for physical parameters).
pub fn forward_dynamics(theta: &Theta, q: &Vec2, qd: &Vec2, tau: &Vec2) -> Option<Vec2> {
    let m = inertia(theta, q);
    m.try_inverse().map(|mi| mi * (tau - coriolis(theta, q, qd) * qd))
}

/// Kinetic energy 1/2 qd^T M(q) qd.
pub fn kinetic_energy(theta: &Theta, q: &Vec2, qd: &Vec2) -> f64 {
    0.5 * qd.dot(&(inertia(theta, q) * qd))
}
