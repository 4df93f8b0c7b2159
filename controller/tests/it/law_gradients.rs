//! Every analytic derivative of the law against central finite differences:
//! grad f (4), the region errors (8) and (10) as gradients of the potentials
//! (7) and (9), the rates f_dot and d(Delta eps)/dt, x_dot_a's defining
//! property, the damped pseudo-inverse's derivative, and qddot_r = d(qdot_r)/dt
//! (11) along a motion of the arm and of x_d. Both scenarios, seeded RNG.

use nalgebra::{Matrix2, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srx_arm::model::ArmParams;
use srx_controller::law::reference::PinvDamping;
use srx_controller::law::region::{RegionFn, RegionGeometry};
use srx_controller::law::{Bounds, Desired, LawConfig, Trajectory};
use srx_testkit::experiments::Experiment;
use srx_testkit::motion::{Richardson, check_qddot_r};

type V2 = Vector2<f64>;
type M2 = Matrix2<f64>;

const EXP1: Experiment = Experiment::VisualTracking;
const EXP2: Experiment = Experiment::Setpoint;

/// The law tests' law of `exp` ([`Experiment::law_test_config`]).
fn cfg(exp: Experiment) -> LawConfig {
    exp.law_test_config()
}

fn at_rest(x: V2) -> Desired {
    Desired {
        x,
        xdot: V2::zeros(),
        xddot: V2::zeros(),
    }
}

/// |a - b| <= tol max(|a|, |b|) + floor, componentwise.
fn assert_close(a: &V2, b: &V2, tol: f64, floor: f64, what: &str) {
    for i in 0..2 {
        let scale = a[i].abs().max(b[i].abs());
        assert!(
            (a[i] - b[i]).abs() <= tol * scale + floor,
            "{what}: analytic {a} vs finite differences {b}"
        );
    }
}

fn fd_grad(f: impl Fn(&V2) -> f64, x: &V2, h: f64) -> V2 {
    let e0 = V2::new(h, 0.0);
    let e1 = V2::new(0.0, h);
    V2::new(
        (f(&(x + e0)) - f(&(x - e0))) / (2.0 * h),
        (f(&(x + e1)) - f(&(x - e1))) / (2.0 * h),
    )
}

/// Away from the side switch of absolute bounds (e_i = 0), where the second
/// derivative of an order-2 term jumps.
fn away_from_kinks(x: &V2, xd: &V2, h: f64) -> bool {
    (x - xd).iter().all(|e| e.abs() > 1e3 * h)
}

#[test]
fn region_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let bounds = [
        Bounds::Absolute {
            lower: V2::new(-3.0, -3.0),
            upper: V2::new(3.0, 3.0),
        },
        Bounds::Relative {
            radius: V2::new(0.7, 1.3),
        },
    ];
    for b in bounds {
        for order in [2, 4, 8, 20] {
            let rf = RegionFn { order, bounds: b };
            for _ in 0..500 {
                let xd = V2::new(rng.random_range(-2.0..0.0), rng.random_range(0.0..2.0));
                let x = V2::new(rng.random_range(-3.2..3.2), rng.random_range(-3.2..3.2));
                let h = 1e-6;
                if !away_from_kinks(&x, &xd, h) {
                    continue;
                }
                let fd = fd_grad(|y| rf.value(y, &xd), &x, h);
                // central differences lose about eps |f| / h to rounding
                let floor = 100.0 * f64::EPSILON * (1.0 + rf.value(&x, &xd).abs()) / h;
                assert_close(&rf.gradient(&x, &xd), &fd, 1e-6, floor, "grad f");
            }
        }
    }
}

/// Delta eps (8), (10) is the gradient of P (7), (9), at random points of
/// both experiments' scenarios.
#[test]
fn region_errors_are_gradients_of_the_potentials() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for (exp, span, h) in [(EXP1, 3.3, 1e-6), (EXP2, 0.25, 1e-7)] {
        let p = cfg(exp).validate().expect("valid");
        let mut checked = 0;
        for _ in 0..4000 {
            let xd = p.trajectory.at(rng.random_range(0.0..20.0)).x;
            let x = xd + V2::new(rng.random_range(-span..span), rng.random_range(-span..span));
            if !away_from_kinks(&x, &xd, h) {
                continue;
            }
            let pot = |y: &V2| p.gains.potential(p.region.value(y, &xd), p.region_h.value(y, &xd));
            let g = RegionGeometry::new(&p.region.bounds, &x, &V2::zeros(), &at_rest(xd));
            let err = p.gains.region_error(&p.region.eval(&g), &p.region_h.eval(&g));
            assert!((err.potential - pot(&x)).abs() <= 1e-14 * (1.0 + pot(&x).abs()));
            let fd = fd_grad(pot, &x, h);
            let floor = 1e-9 * (1.0 + pot(&x).abs());
            assert_close(&err.eps, &fd, 1e-6, floor, "Delta eps");
            if err.eps.norm() > 1e-6 {
                checked += 1;
            }
        }
        assert!(checked > 500, "too few points with a nonzero region error: {checked}");
    }
}

/// f_dot, d(grad f)/dt, d(Delta eps)/dt and x_dot_a: along a random motion of
/// x and of x_d (through the trajectory's time), against differences in time;
/// and f_dot = grad f . (x_dot - x_dot_a), the identity (16) rests on.
#[test]
fn region_rates_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (exp, span) in [(EXP1, 3.3), (EXP2, 0.25)] {
        let mut p = cfg(exp).validate().expect("valid");
        // a moving x_d also for the setpoint experiment's moving bounds
        if let Trajectory::Setpoint { position } = p.trajectory {
            p.trajectory = Trajectory::Circle {
                center: position,
                amplitude: 0.05,
                omega: 1.3,
            };
        }
        for _ in 0..2000 {
            let t0 = rng.random_range(0.0..20.0);
            let x0 = p.trajectory.at(t0).x + V2::new(rng.random_range(-span..span), rng.random_range(-span..span));
            let v = V2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * span;
            let a = V2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * span;
            let xt = |t: f64| x0 + v * (t - t0) + a * (0.5 * (t - t0) * (t - t0));
            let vt = |t: f64| v + a * (t - t0);
            let h = 1e-6;
            let kink = |t: f64| (xt(t) - p.trajectory.at(t).x).iter().any(|e| e.abs() < 1e-3 * span);
            if kink(t0) {
                continue;
            }
            let eval = |t: f64| {
                let d = p.trajectory.at(t);
                let g = RegionGeometry::new(&p.region.bounds, &xt(t), &vt(t), &d);
                let fe = p.region.eval(&g);
                let fh = p.region_h.eval(&g);
                (fe, fh, p.gains.region_error(&fe, &fh), g.xdot_a(&d), g.xddot_a(&d))
            };
            let (f0, fh0, e0, xa0, xaa0) = eval(t0);
            let (fp, fhp, ep, xap, _) = eval(t0 + h);
            let (fm, fhm, em, xam, _) = eval(t0 - h);
            let d = |p: f64, m: f64| (p - m) / (2.0 * h);
            let dv = |p: V2, m: V2| (p - m) / (2.0 * h);
            let s = |x: f64| V2::new(x, 0.0);
            assert_close(&s(f0.f_dot), &s(d(fp.f, fm.f)), 1e-6, 1e-9, "f_dot");
            assert_close(&s(fh0.f_dot), &s(d(fhp.f, fhm.f)), 1e-6, 1e-9, "f_h dot");
            assert_close(&f0.grad_dot, &dv(fp.grad, fm.grad), 1e-6, 1e-8, "grad f dot");
            assert_close(&e0.eps_dot, &dv(ep.eps, em.eps), 1e-6, 1e-8, "Delta eps dot");
            assert_close(&xaa0, &dv(xap, xam), 1e-6, 1e-9, "xddot_a");
            let via_xa = f0.grad.dot(&(vt(t0) - xa0));
            assert!(
                (via_xa - f0.f_dot).abs() <= 1e-9 * (1.0 + f0.f_dot.abs()),
                "f_dot != grad f (xdot - xdot_a)"
            );
        }
    }
}

/// The damped pseudo-inverse: J^+ = J^-1 away from singularity, bounded at
/// it, continuous across the band edge, and d(J^+)/dt matches differences,
/// inside and outside the damping band.
#[test]
fn pseudo_inverse_and_its_derivative() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let pd = PinvDamping {
        threshold: 0.05,
        damping: 0.05,
    };
    let kin = ArmParams::default().kinematics();
    let mut damped = 0;
    for _ in 0..3000 {
        let q = V2::new(rng.random_range(-3.0..3.0), rng.random_range(-0.2..0.2));
        let qd = V2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let jt = |t: f64| kin.jacobian(&(q + qd * t)) * 20.0;
        let j = jt(0.0);
        let p = pd.pinv(&j);
        if p.lambda2 == 0.0 {
            let inv = j.try_inverse().expect("regular");
            assert!((p.pinv - inv).abs().max() <= 1e-9 * inv.abs().max());
        } else {
            damped += 1;
            // sigma / (sigma^2 + lambda^2) <= 1 / (2 lambda)
            let top = p.pinv.singular_values().max();
            assert!(
                top <= 1.0 / (2.0 * p.lambda2.sqrt()) * (1.0 + 1e-9),
                "{top} vs lambda^2 {}",
                p.lambda2
            );
        }
        // stay clear of the band edge, where d(lambda^2)/dt jumps
        if (p.ratio - pd.threshold).abs() < 1e-3 {
            continue;
        }
        let h = 1e-7;
        let j_dot = kin.jacobian_dot(&q, &qd) * 20.0;
        let fd: M2 = (pd.pinv(&jt(h)).pinv - pd.pinv(&jt(-h)).pinv) / (2.0 * h);
        let an = pd.pinv_dot(&j, &j_dot, &p);
        assert!(
            (an - fd).abs().max() <= 1e-5 * fd.abs().max() + 1e-9,
            "ratio {}: {an} vs {fd}",
            p.ratio
        );
    }
    assert!(damped > 100, "the sample should cover the damping band: {damped}");
    // continuity across the band edge
    let q_edge = |q2: f64| pd.pinv(&(kin.jacobian(&V2::new(0.3, q2)) * 20.0));
    let mut last = q_edge(0.2);
    for i in 1..=20000 {
        let cur = q_edge(0.2 - i as f64 * 1e-5);
        assert!((cur.pinv - last.pinv).abs().max() <= 1e-2 * last.pinv.abs().max().max(1.0));
        last = cur;
    }
}

/// qddot_r from TrackingLaw::evaluate is d(qdot_r)/dt along a motion of the
/// arm (x_dot = J qdot) and of x_d, in both experiments, including near a
/// singularity of the arm (damped band).
#[test]
fn qddot_r_is_the_time_derivative_of_qdot_r() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for (exp, image) in [(EXP1, true), (EXP2, false)] {
        let mut damped = 0;
        let checked = check_qddot_r(exp, &cfg(exp), image, &mut rng, 3000, Richardson::LAW_TESTS, |p| {
            let fdx = (p.op.x.expect("x") - p.om.x.expect("x")) / (2.0 * p.h);
            assert_close(&p.o0.xdot, &fdx, 1e-6, 1e-9, "xdot = J qdot");
            if p.o0.pinv_lambda2 > 0.0 {
                damped += 1;
            }
        });
        assert!(checked > 300, "too few active points: {checked}");
        if !image {
            assert!(damped > 10, "too few points in the damping band: {damped}");
        }
    }
}
