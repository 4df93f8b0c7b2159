//! The optional reference-speed limit `reference_speed_limit` (reference
//! module): qdot_r = J^+ (x_dot_a - alpha g(Delta eps)), g(e) = e / rho(e),
//! rho = sqrt(1 + (alpha |e| / v_max)^2).
//!
//! - |alpha g| < v_max for any region error, g is a positive multiple of e;
//! - qddot_r is still the time derivative of qdot_r (Richardson differences)
//!   with the limit active;
//! - the key is validated with its name in the error, and absent it changes
//!   nothing (the other law_* tests run without it);
//! - closed loop (RK4 on the true model, as in law_closed_loop.rs):
//!   experiment 2 started 0.25 m from r_d and experiment 1 with a limit keep
//!   V (15) non-increasing, as the derivation in the reference module says.

use nalgebra::Vector2;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srx_controller::law::reference::SpeedLimit;
use srx_controller::law::{LawConfig, LawConfigError, LawInput, LawOutput};
use srx_testkit::closed_loop::ClosedLoop;
use srx_testkit::experiments::{Experiment, LawToml};
use srx_testkit::motion::{Richardson, check_qddot_r};

type V2 = Vector2<f64>;

const EXP1: Experiment = Experiment::VisualTracking;
const EXP2: Experiment = Experiment::Setpoint;

/// The law tests' law ([`Experiment::law_test_toml`]) with the limit this
/// file tests: 2 V/s in experiment 1 (as shipped), 0.15 m/s in experiment 2
/// (shipped: 0.1; 0.15 is what the far start below was worked out with).
fn limited(exp: Experiment) -> LawToml {
    let v_max = match exp {
        Experiment::VisualTracking => "reference_speed_limit = 2.0",
        Experiment::Setpoint => "reference_speed_limit = 0.15",
    };
    exp.law_test_toml().set(v_max)
}

fn cfg(exp: Experiment) -> LawConfig {
    limited(exp).config()
}

fn sim(exp: Experiment) -> ClosedLoop {
    ClosedLoop::new(exp, &cfg(exp), V2::zeros())
}

/// What a closed-loop run saw.
#[derive(Debug)]
struct Run {
    v0: f64,
    max_rise: f64,
    peak_xdot: f64,
    peak_tau: f64,
    peak_eps: f64,
    last_eps: f64,
    min_f: f64,
    last_f: f64,
    /// first time |x - x_d| - radius <= 1 mm (experiment 2)
    t_near: Option<f64>,
    /// the time after which |x - x_d| - radius stays <= 1 mm (experiment 2)
    t_settled: Option<f64>,
    /// |x - x_d| at the end
    last_err: f64,
    /// sup |J qdot_r - x_dot_a| = sup |alpha g(Delta eps)| (where J J^+ = I)
    peak_ref_speed: f64,
}

fn run(sim: &ClosedLoop, x0: V2, t_end: f64, h: f64, radius: f64) -> Run {
    let mut y = sim.start(x0);
    let mut t = 0.0;
    let steps = (t_end / h).round() as usize;
    let out0 = sim.law(0.0, &y);
    let mut r = Run {
        v0: sim.ctl.lyapunov(&out0, &V2::new(y[0], y[1]), &sim.theta),
        max_rise: f64::NEG_INFINITY,
        peak_xdot: 0.0,
        peak_tau: 0.0,
        peak_eps: 0.0,
        last_eps: 0.0,
        min_f: f64::INFINITY,
        last_f: 0.0,
        t_near: None,
        t_settled: None,
        last_err: 0.0,
        peak_ref_speed: 0.0,
    };
    let mut prev = r.v0;
    for _ in 0..=steps {
        let out = sim.law(t, &y);
        let v = sim.ctl.lyapunov(&out, &V2::new(y[0], y[1]), &sim.theta);
        r.max_rise = r.max_rise.max(v - prev);
        prev = v;
        r.peak_xdot = r.peak_xdot.max(out.xdot.norm());
        r.peak_tau = r.peak_tau.max(out.tau.abs().max());
        r.peak_eps = r.peak_eps.max(out.eps.norm());
        r.last_eps = out.eps.norm();
        let f = out.f.expect("f");
        r.min_f = r.min_f.min(f);
        r.last_f = f;
        if out.pinv_lambda2 == 0.0 {
            let j = sim.ctl.jacobian(&V2::new(y[0], y[1]));
            r.peak_ref_speed = r.peak_ref_speed.max((j * out.qdot_r - out.xdot_a).norm());
        }
        let err = (out.x.expect("x") - out.desired.x).norm();
        r.last_err = err;
        if err - radius <= 1e-3 {
            r.t_near = r.t_near.or(Some(t));
            r.t_settled = r.t_settled.or(Some(t));
        } else {
            r.t_settled = None;
        }
        y = sim.step(t, &y, h);
        t += h;
    }
    r
}

proptest! {
    /// |alpha g(e)| < v_max for region errors from 1e-12 to 1e12, g(e) is a
    /// positive multiple of e (at most e itself), and g(e) ~ e where
    /// alpha |e| << v_max (the paper's law near the boundary).
    #[test]
    fn limited_feedback_stays_below_v_max_along_eps(
        exp in -12.0f64..12.0,
        angle in 0.0f64..std::f64::consts::TAU,
        alpha in 0.1f64..100.0,
        v_max in 1e-3f64..10.0,
        de in prop::array::uniform2(-1.0f64..1.0),
    ) {
        let e = V2::new(angle.cos(), angle.sin()) * 10f64.powf(exp);
        let fb = SpeedLimit { v_max }.feedback(alpha, &e, &V2::new(de[0], de[1]));
        let speed = alpha * fb.g.norm();
        // saturated (rho ~ 1e13) the bound holds up to rounding
        prop_assert!(speed <= v_max * (1.0 + 4.0 * f64::EPSILON), "{speed} > {v_max}");
        if alpha * e.norm() < 1e6 * v_max {
            prop_assert!(speed < v_max, "{speed} not below {v_max}");
        }
        prop_assert!(fb.scale > 0.0 && fb.scale <= 1.0);
        let cross = fb.g[0] * e[1] - fb.g[1] * e[0];
        prop_assert!(cross.abs() <= 1e-15 * fb.g.norm() * e.norm());
        prop_assert!(fb.g.dot(&e) > 0.0 && fb.g.norm() <= e.norm());
        if alpha * e.norm() < 1e-5 * v_max {
            prop_assert!((fb.g - e).norm() <= 1e-9 * e.norm());
        }
        prop_assert!(fb.g_dot.iter().all(|v| v.is_finite()));
    }
}

/// d/dt g(e) = (I / rho - alpha^2 e e^T / (v_max^2 rho^3)) e_dot, against a
/// Richardson-extrapolated central difference of g along e(t) = e0 + t e1.
#[test]
fn limited_feedback_rate_matches_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for _ in 0..2000 {
        let lim = SpeedLimit {
            v_max: rng.random_range(0.01..5.0),
        };
        let alpha = rng.random_range(1.0..60.0);
        let scale = 10f64.powf(rng.random_range(-4.0..3.0));
        let e0 = V2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * scale;
        let e1 = V2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * scale;
        let g = |t: f64| lim.feedback(alpha, &(e0 + e1 * t), &e1).g;
        let h = 1e-4;
        let fd = ((g(0.5 * h) - g(-0.5 * h)) / h * 4.0 - (g(h) - g(-h)) / (2.0 * h)) / 3.0;
        let an = lim.feedback(alpha, &e0, &e1).g_dot;
        assert!(
            (an - fd).norm() <= 1e-7 * e1.norm(),
            "alpha {alpha} v_max {} e {e0}: {an} vs {fd}",
            lim.v_max
        );
        // and the paper's identity: the explicit form of the brief
        let rho = (1.0 + (alpha * e0.norm() / lim.v_max).powi(2)).sqrt();
        let explicit = e1 / rho - e0 * (alpha * alpha * e0.dot(&e1) / (lim.v_max * lim.v_max * rho.powi(3)));
        assert!((an - explicit).norm() <= 1e-12 * e1.norm() / rho + 1e-300);
    }
}

/// qddot_r from TrackingLaw::evaluate is d(qdot_r)/dt with the limit active,
/// in both experiments (Richardson differences in time along a motion of the
/// arm and of x_d), including the pseudo-inverse's damping band.
#[test]
fn qddot_r_is_the_time_derivative_of_qdot_r_with_the_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for (exp, image) in [(EXP1, true), (EXP2, false)] {
        let mut limited = 0;
        let checked = check_qddot_r(exp, &cfg(exp), image, &mut rng, 3000, Richardson::LAW_TESTS, |p| {
            if p.o0.speed_scale < 0.5 {
                limited += 1;
            }
        });
        assert!(checked > 300 && limited > 100, "active {checked}, limited {limited}");
    }
}

fn err_of(law: &LawToml) -> LawConfigError {
    law.config().validate().expect_err("invalid config")
}

/// The key is optional, must be finite and > 0, and is named when it is not;
/// it survives a TOML round trip; absent, the law has no limit.
#[test]
fn reference_speed_limit_is_validated() {
    for bad in ["0.0", "-0.15", "nan", "inf"] {
        let e = err_of(&limited(EXP2).set(&format!("reference_speed_limit = {bad}")));
        match &e {
            LawConfigError::Invalid { key, .. } => assert_eq!(*key, "controller.law.reference_speed_limit"),
            other => panic!("{bad}: {other}"),
        }
        assert!(e.to_string().contains("controller.law.reference_speed_limit"), "{e}");
    }
    let c = cfg(EXP2);
    assert_eq!(
        c.validate().expect("valid").speed_limit,
        Some(SpeedLimit { v_max: 0.15 })
    );
    let back: LawConfig = toml::from_str(&toml::to_string(&c).expect("serialises")).expect("parses");
    assert_eq!(back, c);
    let none = limited(EXP2).remove("reference_speed_limit").config();
    assert_eq!(none.reference_speed_limit, None);
    assert_eq!(none.validate().expect("valid").speed_limit, None);
    assert!(
        !toml::to_string(&none)
            .expect("serialises")
            .contains("reference_speed_limit")
    );
}

/// Where alpha |Delta eps| << v_max the limited law is the paper's; in the
/// human region (Delta eps = 0) it is identical.
#[test]
fn a_slack_limit_is_the_papers_law() {
    let arm = EXP2.arm();
    let paper = EXP2.tracking_law(&limited(EXP2).remove("reference_speed_limit").config());
    let slack = EXP2.tracking_law(&limited(EXP2).set("reference_speed_limit = 1e12").config());
    let kin = arm.kinematics();
    let th = arm.theta();
    for (r, qdot) in [
        (V2::new(-0.4 + 0.25, 0.2), V2::new(0.3, -0.2)),
        (V2::new(-0.4, 0.2 - 0.12), V2::new(-0.1, 0.4)),
        (V2::new(-0.4 + 0.05, 0.2), V2::new(0.2, 0.1)),
    ] {
        let input = LawInput {
            t: 0.0,
            q: kin.inverse(&r, true).expect("reachable"),
            qdot,
            psd: None,
        };
        let (a, b) = (paper.evaluate(&th, &input), slack.evaluate(&th, &input));
        for (x, y) in [(a.qdot_r, b.qdot_r), (a.qddot_r, b.qddot_r), (a.tau, b.tau)] {
            assert!((x - y).norm() <= 1e-9 * x.norm().max(1e-300), "{x} vs {y}");
        }
        if a.eps == V2::zeros() {
            assert_eq!(a, LawOutput { ..b });
        }
    }
}

/// Experiment 2 (R-H, Cartesian, k_x = 2, alpha = 10, radius 0.1 m) with
/// v_max = 0.15 m/s, from rest 0.25 m from r_d in three directions, where the
/// paper's law asks for ~1e5 m/s and its simulation diverges: V (15) never
/// rises, the reference speed |alpha g| stays below v_max, the end effector
/// comes within 1 mm of the boundary f = 0, and the region error decays.
///
/// What the limit does *not* bound (printed, see the reference module): the
/// potential force -J^T Delta eps of (13) is unchanged, so P(x0) = k_x/N f^N
/// ~ 381 J is released as kinetic energy; the arm moves at ~1e1 m/s, overshoots
/// deep into f < 0 and needs torques of ~1e3..1e4 N m.
#[test]
fn experiment2_far_start_keeps_v_non_increasing() {
    let sim = sim(EXP2);
    let v_max = 0.15;
    let xd = V2::new(-0.4, 0.2);
    for dir in [V2::new(1.0, 0.0), V2::new(0.0, -1.0), V2::new(1.0, 1.0).normalize()] {
        let r = run(&sim, xd + dir * 0.25, 5.0, 2e-4, 0.1);
        eprintln!(
            "exp2 v_max {v_max} from r_d + 0.25 {:?}: V0 {:.1}, max rise {:e}, sup|alpha g| {:.4}, \
             sup|xdot| {:.2} m/s, sup|tau| {:.0} N m, within 1 mm of f = 0 first at t = {:?} s, for good from {:?} s, min f {:.3}, \
             |eps| {:.3e} -> {:.3e}, f(end) {:.4}, |r - r_d|(end) {:.4}",
            [dir[0], dir[1]],
            r.v0,
            r.max_rise,
            r.peak_ref_speed,
            r.peak_xdot,
            r.peak_tau,
            r.t_near,
            r.t_settled,
            r.min_f,
            r.peak_eps,
            r.last_eps,
            r.last_f,
            r.last_err
        );
        assert!(r.max_rise <= 1e-9 * r.v0, "V rose by {} (V0 {})", r.max_rise, r.v0);
        assert!(r.peak_ref_speed <= v_max * (1.0 + 1e-12), "{}", r.peak_ref_speed);
        assert!(r.t_near.is_some(), "never within 1 mm of the boundary: {r:?}");
        assert!(r.last_eps <= 1e-5 * r.peak_eps, "region error did not decay: {r:?}");
    }
}

/// Experiment 1 (H-R, image space, circle) with v_max = 2 V/s: V never rises
/// and the region error converges, from the two starts of law_closed_loop.rs.
#[test]
fn experiment1_with_a_limit_keeps_v_non_increasing() {
    let sim = sim(EXP1);
    for x0 in [V2::new(0.0, 0.5), V2::new(2.4, -2.2)] {
        let r = run(&sim, x0, 15.0, 2e-3, 0.0);
        eprintln!(
            "exp1 v_max 2 V/s from {:?}: V0 {:.4}, max rise {:e}, sup|alpha g| {:.3} V/s, sup|xdot| {:.3} V/s, \
             sup|tau| {:.2} N m, |eps| {:.3e} -> {:.3e}, |x - x_d|(end) {:.4} V",
            [x0[0], x0[1]],
            r.v0,
            r.max_rise,
            r.peak_ref_speed,
            r.peak_xdot,
            r.peak_tau,
            r.peak_eps,
            r.last_eps,
            r.last_err
        );
        assert!(r.max_rise <= 1e-9 * r.v0, "V rose by {} (V0 {})", r.max_rise, r.v0);
        assert!(r.peak_ref_speed <= 2.0 * (1.0 + 1e-12));
        assert!(r.last_eps <= 1e-2 * r.peak_eps, "region error did not converge: {r:?}");
    }
}

/// Experiment 2's shipped law: the 0.1 m/s limit and the entry margin c =
/// 0.1 of (9) (potential.rs). From rest 2-3 cm outside the circle, V (15)
/// never rises, and the end effector crosses the circle's edge f = 0 by
/// itself (with c = 0 it only approaches it, law_closed_loop.rs) and comes
/// to rest at or beyond the margin's contour f = -c (5 mm inside; on this
/// frictionless model, damped only by K_s s, the arm coasts on past it),
/// where the region error is zero.
#[test]
fn experiment2_with_the_entry_margin_crosses_into_the_circle() {
    let law = EXP2
        .law_test_toml()
        .set("reference_speed_limit = 0.1")
        .set("entry_margin = 0.1")
        .config();
    let sim = ClosedLoop::new(EXP2, &law, V2::zeros());
    let xd = V2::new(-0.4, 0.2);
    for dir in [V2::new(1.0, 0.0), V2::new(-0.6, 0.8)] {
        let r = run(&sim, xd + dir * 0.125, 6.0, 1e-3, 0.1);
        eprintln!("exp2 with c = 0.1 from r_d + 0.125 {:?}: {r:?}", [dir[0], dir[1]]);
        assert!(r.max_rise <= 1e-9 * r.v0, "V rose by {} (V0 {})", r.max_rise, r.v0);
        assert!(r.min_f < 0.0, "never crossed into the circle: {r:?}");
        // At rest on or beyond f = -c: |r - r_d| <= 0.1 sqrt(1 - c) = 0.0949 m.
        assert!(r.last_f <= -0.1 + 1e-3, "f(end) {}", r.last_f);
        assert!(r.last_eps <= 1e-6 * r.peak_eps, "region error did not vanish: {r:?}");
    }
}
