//! qddot_r against differences in time: the law evaluated along sampled
//! motions of the arm (q = q0 + v dt + a dt^2 / 2, x_dot = J qdot) and of
//! x_d, where qddot_r (11) must be d(qdot_r)/dt.

use crate::experiments::Experiment;
use nalgebra::Vector2;
use rand::Rng;
use srx_controller::law::{LawConfig, LawInput, LawOutput};

type V2 = Vector2<f64>;

/// The difference step and the tolerance of the check: at every active
/// point |qddot_r - fd| <= `tol` max(|qddot_r|, |fd|) + `floor` max(|qdot_r|, 1),
/// componentwise.
#[derive(Clone, Copy, Debug)]
pub struct Richardson {
    /// The outer time step h (the inner one is h / 2).
    pub h: f64,
    /// Relative tolerance.
    pub tol: f64,
    /// Absolute floor, relative to |qdot_r| (at least 1).
    pub floor: f64,
}

impl Richardson {
    /// What the law tests check qddot_r with: h = 2e-6 s, 1e-6 relative,
    /// floor 1e-7 |qdot_r|.
    pub const LAW_TESTS: Richardson = Richardson {
        h: 2e-6,
        tol: 1e-6,
        floor: 1e-7,
    };
}

/// The law's outputs at one checked point: at t0 and at t0 +- h.
pub struct Point<'a> {
    pub o0: &'a LawOutput,
    pub op: &'a LawOutput,
    pub om: &'a LawOutput,
    pub h: f64,
}

/// Samples `samples` motions of `exp`'s arm with `law` (in experiment 1
/// (`image`) from points of the field of view through inverse kinematics,
/// in experiment 2 a quarter of them near the q2 = 0 singularity), and at
/// every point where the region error is active, away from the side switch
/// of absolute bounds and from the edge of the pseudo-inverse's damping
/// band, asserts qddot_r against the Richardson-extrapolated central
/// difference of qdot_r in time, O(h^4) (near the top of P_h the high orders,
/// n_h = 20, make the O(h^2) error visible). Each checked point is handed to
/// `each`; returns how many were checked.
pub fn check_qddot_r(
    exp: Experiment,
    law: &LawConfig,
    image: bool,
    rng: &mut impl Rng,
    samples: usize,
    steps: Richardson,
    mut each: impl FnMut(&Point),
) -> usize {
    let (arm, cam) = (exp.arm(), exp.camera());
    let kin = arm.kinematics();
    let ctl = exp.tracking_law(law);
    let th = arm.theta();
    let mut checked = 0;
    for k in 0..samples {
        let q0 = if image {
            // a point in the field of view, through inverse kinematics
            let x = V2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
            match kin.inverse(&cam.to_plane(&x), k % 2 == 0) {
                Some(q) => q,
                None => continue,
            }
        } else if k % 4 == 0 {
            V2::new(rng.random_range(-3.0..3.0), rng.random_range(0.01..0.12))
        } else {
            V2::new(rng.random_range(-3.0..3.0), rng.random_range(0.3..2.8))
        };
        let v = V2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let a = V2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
        let t0 = rng.random_range(0.0..20.0);
        let input = |t: f64| {
            let dt = t - t0;
            let q = q0 + v * dt + a * (0.5 * dt * dt);
            LawInput {
                t,
                q,
                qdot: v + a * dt,
                psd: Some(cam.image(&kin.position(&q))),
            }
        };
        let o0 = ctl.evaluate(&th, &input(t0));
        let x0 = o0.x.expect("x");
        // only where the region error is active and away from the side switch
        if o0.eps.norm() < 1e-9
            || (x0 - o0.desired.x)
                .iter()
                .any(|e| e.abs() < if image { 1e-2 } else { 1e-3 })
        {
            continue;
        }
        let h = steps.h;
        let op = ctl.evaluate(&th, &input(t0 + h));
        let om = ctl.evaluate(&th, &input(t0 - h));
        if (op.sigma_ratio - 0.05).abs() < 1e-3 || (om.sigma_ratio - 0.05).abs() < 1e-3 {
            continue;
        }
        let oph = ctl.evaluate(&th, &input(t0 + 0.5 * h));
        let omh = ctl.evaluate(&th, &input(t0 - 0.5 * h));
        let fd = ((oph.qdot_r - omh.qdot_r) / h * 4.0 - (op.qdot_r - om.qdot_r) / (2.0 * h)) / 3.0;
        let floor = steps.floor * o0.qdot_r.norm().max(1.0);
        for i in 0..2 {
            let scale = o0.qddot_r[i].abs().max(fd[i].abs());
            assert!(
                (o0.qddot_r[i] - fd[i]).abs() <= steps.tol * scale + floor,
                "qddot_r (speed scale {}): analytic {} vs differences {fd}",
                o0.speed_scale,
                o0.qddot_r
            );
        }
        each(&Point {
            o0: &o0,
            op: &op,
            om: &om,
            h,
        });
        checked += 1;
    }
    checked
}
