//! The region function (4) and the reference vector x_dot_a defined under (11).
//!
//! f(x) = sum_i ((x_i - x_di) / (x_bi - x_di))^n - 1, with an even order n:
//! n = n_x for f (4), n = n_h for the high-order reference region f_h under (6).
//! Write e = x - x_d, D_i = x_bi - x_di and u_i = e_i / D_i.
//!
//! The bound x_b comes in two forms ([`Bounds`]):
//! - [`Bounds::Absolute`]: x_b fixed in task space, with a value that depends on
//!   the side of x_d (experiment 1: x_b1 = -3 V if x_1 <= x_d1 else +3 V, same
//!   for axis 2). Then D_i = x_bi - x_di changes as x_d moves.
//! - [`Bounds::Relative`]: x_b moves with x_d, D_i = radius_i constant
//!   (experiment 2, (26): a circle of radius 0.1 m around r_d).
//!
//! "Gradient" here is the partial derivative with respect to x - x_d at fixed
//! D, which is the partial derivative with respect to x at fixed x_d: the
//! paper's d/d(x - x_d) of (8) and (10). The side switch of an absolute bound
//! happens at e_i = 0, where the term, its gradient (n >= 2) and x_dot_a are
//! continuous, but (for n = 2) the gradient's slope 2 / D_i^2 is not: D_i
//! jumps from x_bi^lower - x_di to x_bi^upper - x_di. So d(Delta eps)/dt,
//! qddot_r and the feed-forward Y_d theta_hat of (13) jump when x_i crosses
//! x_di: near x_d the step of qddot_r is about J^-1 alpha k_t 2 |e_dot_i|
//! |1/D_upper^2 - 1/D_lower^2| (experiment 1: 1/D^2 changes by up to 25x
//! when x_d2 is near a bound; at alpha = 50 and 1 V/s that is tens of
//! rad/s^2, times M in N m). V stays monotone (Vdot is continuous);
//! a simulation must locate these events, and a discrete loop sees one
//! period of a torque step. The paper's "continuous without hard switching"
//! holds for tau's position terms, not for this feed-forward.
//!
//! The time derivatives ([`RegionGeometry`], [`RegionFn::eval`]) account for
//! the motion of both x and x_d (through D): u_dot_i = (e_dot_i D_i - e_i
//! D_dot_i) / D_i^2. The reference vector x_dot_a of (11) is exactly the
//! velocity that makes f_dot = grad f . (x_dot - x_dot_a), which is what the
//! Lyapunov derivative (16) needs: x_dot_a,i = x_dot_di + e_i D_dot_i / D_i,
//! i.e. x_dot_di (x_bi - x_i) / (x_bi - x_di) for fixed bounds (the paper's
//! formula) and x_dot_di for bounds that move with x_d.

use super::Vec2;
use super::trajectory::Desired;

/// The smallest |x_b - x_d| used in a division. Validation keeps x_d strictly
/// inside absolute bounds, so this guard never acts on a validated config; it
/// only keeps the arithmetic finite.
pub const MIN_DENOMINATOR: f64 = 1e-9;

/// The bound x_b of a region function (4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bounds {
    /// x_b fixed in task space: x_bi = lower_i where x_i <= x_di, upper_i
    /// where x_i > x_di (experiment 1: lower = (-3, -3) V, upper = (3, 3) V).
    Absolute {
        /// x_b on the side x_i <= x_di.
        lower: Vec2,
        /// x_b on the side x_i > x_di.
        upper: Vec2,
    },
    /// x_b - x_d = radius, fixed: the region moves with x_d (experiment 2:
    /// radius = (0.1, 0.1) m). With an even order the side does not matter.
    Relative {
        /// The half-widths x_bi - x_di (> 0).
        radius: Vec2,
    },
}

impl Bounds {
    /// D_i = x_bi - x_di on the side of x_i, with its first two time
    /// derivatives (D_dot, D_ddot): (-xdot_di, -xddot_di) for absolute bounds,
    /// zero for relative ones.
    #[inline]
    pub fn denominator(&self, i: usize, x_i: f64, xd: &Desired) -> (f64, f64, f64) {
        match self {
            Bounds::Absolute { lower, upper } => {
                let b = if x_i <= xd.x[i] { lower[i] } else { upper[i] };
                let d = b - xd.x[i];
                let d = if d.abs() < MIN_DENOMINATOR {
                    if x_i <= xd.x[i] {
                        -MIN_DENOMINATOR
                    } else {
                        MIN_DENOMINATOR
                    }
                } else {
                    d
                };
                (d, -xd.xdot[i], -xd.xddot[i])
            }
            Bounds::Relative { radius } => (radius[i].max(MIN_DENOMINATOR), 0.0, 0.0),
        }
    }
}

/// Where x is relative to the region and how fast that changes: e = x - x_d,
/// e_dot, and D = x_b - x_d with its derivatives, per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionGeometry {
    /// e = x - x_d.
    pub e: Vec2,
    /// e_dot = x_dot - x_dot_d.
    pub e_dot: Vec2,
    /// D = x_b - x_d (side of x).
    pub d: Vec2,
    /// D_dot.
    pub d_dot: Vec2,
    /// D_ddot.
    pub d_ddot: Vec2,
}

impl RegionGeometry {
    /// The geometry at task-space position `x` moving at `xdot` (from
    /// x_dot = J q_dot, (2)), against the desired motion `xd`.
    #[inline]
    pub fn new(bounds: &Bounds, x: &Vec2, xdot: &Vec2, xd: &Desired) -> Self {
        let (d0, dd0, ddd0) = bounds.denominator(0, x[0], xd);
        let (d1, dd1, ddd1) = bounds.denominator(1, x[1], xd);
        RegionGeometry {
            e: x - xd.x,
            e_dot: xdot - xd.xdot,
            d: Vec2::new(d0, d1),
            d_dot: Vec2::new(dd0, dd1),
            d_ddot: Vec2::new(ddd0, ddd1),
        }
    }

    /// The reference vector x_dot_a defined under (11):
    /// x_dot_a,i = x_dot_di (x_bi - x_i) / (x_bi - x_di) for fixed bounds,
    /// x_dot_di for bounds that move with x_d (general form
    /// x_dot_di + e_i D_dot_i / D_i, see the module doc).
    #[inline]
    pub fn xdot_a(&self, xd: &Desired) -> Vec2 {
        Vec2::new(
            xd.xdot[0] + self.e[0] * self.d_dot[0] / self.d[0],
            xd.xdot[1] + self.e[1] * self.d_dot[1] / self.d[1],
        )
    }

    /// The time derivative of x_dot_a (for qddot_r):
    /// xddot_di + (e_dot_i D_dot_i + e_i D_ddot_i) / D_i - e_i D_dot_i^2 / D_i^2.
    #[inline]
    pub fn xddot_a(&self, xd: &Desired) -> Vec2 {
        let c = |i: usize| {
            let d = self.d[i];
            xd.xddot[i] + (self.e_dot[i] * self.d_dot[i] + self.e[i] * self.d_ddot[i]) / d
                - self.e[i] * self.d_dot[i] * self.d_dot[i] / (d * d)
        };
        Vec2::new(c(0), c(1))
    }
}

/// A region function (4) of even order n with bounds x_b.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionFn {
    /// The order n (n_x for f, n_h for f_h): even, >= 2.
    pub order: i32,
    /// The bound x_b.
    pub bounds: Bounds,
}

/// f, its gradient with respect to x - x_d, and their time derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RegionEval {
    /// f(x) of (4).
    pub f: f64,
    /// (df / d(x - x_d))^T: grad_i = n u_i^(n-1) / D_i.
    pub grad: Vec2,
    /// df/dt = grad . (x_dot - x_dot_a) = sum n u_i^(n-1) u_dot_i.
    pub f_dot: f64,
    /// d(grad)/dt: n (n-1) u_i^(n-2) u_dot_i / D_i - n u_i^(n-1) D_dot_i / D_i^2.
    pub grad_dot: Vec2,
}

impl RegionFn {
    /// f(x) of (4) for desired position x_d (at rest: bounds as at x_d).
    pub fn value(&self, x: &Vec2, x_d: &Vec2) -> f64 {
        let xd = Desired {
            x: *x_d,
            xdot: Vec2::zeros(),
            xddot: Vec2::zeros(),
        };
        self.eval(&RegionGeometry::new(&self.bounds, x, &Vec2::zeros(), &xd)).f
    }

    /// The analytic gradient (df / d(x - x_d))^T of (4).
    pub fn gradient(&self, x: &Vec2, x_d: &Vec2) -> Vec2 {
        let xd = Desired {
            x: *x_d,
            xdot: Vec2::zeros(),
            xddot: Vec2::zeros(),
        };
        self.eval(&RegionGeometry::new(&self.bounds, x, &Vec2::zeros(), &xd))
            .grad
    }

    /// f, grad f and their time derivatives at the given geometry.
    #[inline]
    pub fn eval(&self, g: &RegionGeometry) -> RegionEval {
        let n = self.order;
        let nf = f64::from(n);
        let mut f = -1.0;
        let mut f_dot = 0.0;
        let mut grad = Vec2::zeros();
        let mut grad_dot = Vec2::zeros();
        for i in 0..2 {
            let d = g.d[i];
            let u = g.e[i] / d;
            let u_dot = (g.e_dot[i] * d - g.e[i] * g.d_dot[i]) / (d * d);
            let u_n2 = u.powi(n - 2);
            let u_n1 = u_n2 * u;
            f += u_n1 * u;
            f_dot += nf * u_n1 * u_dot;
            grad[i] = nf * u_n1 / d;
            grad_dot[i] = nf * (nf - 1.0) * u_n2 * u_dot / d - nf * u_n1 * g.d_dot[i] / (d * d);
        }
        RegionEval {
            f,
            grad,
            f_dot,
            grad_dot,
        }
    }
}
