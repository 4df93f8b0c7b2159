//! The regions of the law: the region error is exactly zero in the human
//! region and continuous across f = 0 and f_h = 0; no spot means a passive
//! robot; the configuration is checked with errors that name the key, and
//! theorem 1's condition (19) is reported.

use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srx_controller::law::config::LawParams;
use srx_controller::law::region::RegionGeometry;
use srx_controller::law::{ActiveRegion, Desired, LawConfig, LawConfigError, LawInput, LawWarning};
use srx_testkit::experiments::{Experiment, LawToml};

type V2 = Vector2<f64>;

const EXP1: Experiment = Experiment::VisualTracking;
const EXP2: Experiment = Experiment::Setpoint;

/// The law tests' law of `exp` ([`Experiment::law_test_config`]).
fn cfg(exp: Experiment) -> LawConfig {
    exp.law_test_config()
}

struct Eval {
    f: f64,
    f_h: f64,
    eps: V2,
    potential: f64,
}

fn eval(p: &LawParams, x: &V2, xd: &V2) -> Eval {
    let d = Desired {
        x: *xd,
        xdot: V2::zeros(),
        xddot: V2::zeros(),
    };
    let g = RegionGeometry::new(&p.region.bounds, x, &V2::zeros(), &d);
    let fe = p.region.eval(&g);
    let fh = p.region_h.eval(&g);
    let e = p.gains.region_error(&fe, &fh);
    Eval {
        f: fe.f,
        f_h: fh.f,
        eps: e.eps,
        potential: e.potential,
    }
}

/// On a fine grid around x_d, wherever the end effector is in the human
/// region (H-R: f_h > 0; R-H: f <= 0) the region error is exactly zero, and
/// the potential is constant there (H-R: its top; R-H: zero). In the robot
/// region it is nonzero except at x_d (H-R) or on f = 0 (R-H).
#[test]
fn region_error_is_exactly_zero_in_the_human_region() {
    for (exp, span, t) in [(EXP1, 4.0, 2.0), (EXP2, 0.2, 0.0)] {
        let p = cfg(exp).validate().expect("valid");
        let xd = p.trajectory.at(t).x;
        let top = eval(&p, &(xd + V2::new(span * 0.999, span * 0.999)), &xd).potential;
        let (mut human, mut robot) = (0, 0);
        let n = 600;
        for i in 0..=n {
            for j in 0..=n {
                let x = xd
                    + V2::new(
                        span * (2.0 * i as f64 / n as f64 - 1.0),
                        span * (2.0 * j as f64 / n as f64 - 1.0),
                    );
                let e = eval(&p, &x, &xd);
                let in_human = if exp == EXP1 { e.f_h > 0.0 } else { e.f <= 0.0 };
                if in_human {
                    human += 1;
                    assert_eq!(e.eps, V2::zeros(), "x = {x}: f {} f_h {}", e.f, e.f_h);
                    let want = if exp == EXP1 { top } else { 0.0 };
                    assert_eq!(e.potential, want, "x = {x}");
                } else {
                    robot += 1;
                }
            }
        }
        assert!(human > 10_000 && robot > 10_000, "grid covers both: {human} {robot}");
    }
}

/// Along rays from x_d, across f = 0 and f_h = 0: the jump of Delta eps over
/// [s* - delta, s* + delta] shrinks with delta (no step at the boundary), and
/// Delta eps at the boundary itself is continuous from both sides.
#[test]
fn region_error_is_continuous_across_the_boundaries() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for exp in [EXP1, EXP2] {
        let p = cfg(exp).validate().expect("valid");
        for _ in 0..300 {
            let xd = p.trajectory.at(rng.random_range(0.0..20.0)).x;
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let dir = V2::new(a.cos(), a.sin());
            let at = |s: f64| eval(&p, &(xd + dir * s), &xd);
            for use_h in [false, true] {
                if use_h && exp == EXP2 {
                    continue;
                }
                let val = |s: f64| if use_h { at(s).f_h } else { at(s).f };
                // f is monotone along the ray: bisect for f(s*) = 0
                let (mut lo, mut hi) = (0.0, 1.0);
                while val(hi) < 0.0 {
                    hi *= 2.0;
                }
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if val(mid) < 0.0 { lo = mid } else { hi = mid }
                }
                let s = 0.5 * (lo + hi);
                let scale = s;
                let jump = |d: f64| (at(s + d * scale).eps - at(s - d * scale).eps).norm();
                // a step would not shrink; a continuous Delta eps shrinks at least
                // linearly (factor 0.01 per two decades of delta)
                let j3 = jump(1e-3);
                let j5 = jump(1e-5);
                let j7 = jump(1e-7);
                assert!(
                    j5 <= 0.05 * j3 + 1e-12 && j7 <= 0.05 * j5 + 1e-12,
                    "ray {dir}: jumps {j3} {j5} {j7}"
                );
            }
        }
    }
}

fn input(q: V2, qdot: V2, psd: Option<V2>) -> LawInput {
    LawInput { t: 1.0, q, qdot, psd }
}

/// No valid PSD spot: no x, region error zero, qdot_r = 0, tau = -K_s qdot
/// (passive), theta_hat frozen.
#[test]
fn no_spot_means_a_passive_robot() {
    let mut ctl = EXP1.tracking_law(&cfg(EXP1));
    let th0 = ctl.theta_hat();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for _ in 0..200 {
        let q = V2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        let qd = V2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
        let out = ctl.step(&input(q, qd, None), 0.002);
        assert_eq!(out.region, ActiveRegion::NoView);
        assert_eq!(out.x, None);
        assert_eq!(out.eps, V2::zeros());
        assert_eq!(out.qdot_r, V2::zeros());
        assert_eq!(out.tau, -qd * 2.0);
        assert!(out.tau.dot(&qd) <= 0.0);
    }
    assert_eq!(ctl.theta_hat(), th0);
}

/// Experiment 2 (setpoint, R-H): inside the human region the robot only damps:
/// tau = -K_s qdot, whatever the position.
#[test]
fn setpoint_human_region_only_damps() {
    let arm = EXP2.arm();
    let ctl = EXP2.tracking_law(&cfg(EXP2));
    let kin = arm.kinematics();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for _ in 0..200 {
        let r = V2::new(-0.4, 0.2) + V2::new(rng.random_range(-0.07..0.07), rng.random_range(-0.07..0.07));
        let q = kin.inverse(&r, true).expect("reachable");
        let qd = V2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
        let out = ctl.evaluate(&ctl.theta_hat(), &input(q, qd, None));
        assert_eq!(out.region, ActiveRegion::Human);
        assert_eq!(out.eps, V2::zeros());
        assert!((out.tau + qd * 2.0).norm() <= 1e-12, "{}", out.tau);
    }
}

/// In image space the region reported follows f_h: robot at x_d, human
/// beyond the bounds.
#[test]
fn reported_region_follows_the_scenario() {
    let (arm, cam) = (EXP1.arm(), EXP1.camera());
    let ctl = EXP1.tracking_law(&cfg(EXP1));
    let q = arm
        .kinematics()
        .inverse(&cam.to_plane(&V2::new(0.0, 0.0)), true)
        .expect("reachable");
    let xd = ctl.params().trajectory.at(1.0).x;
    let robot = ctl.evaluate(&ctl.theta_hat(), &input(q, V2::zeros(), Some(xd)));
    assert_eq!(robot.region, ActiveRegion::Robot);
    assert_eq!(robot.eps, V2::zeros());
    let human = ctl.evaluate(&ctl.theta_hat(), &input(q, V2::zeros(), Some(V2::new(3.5, 0.0))));
    assert_eq!(human.region, ActiveRegion::Human);
    assert!(human.f_h.expect("f_h") > 0.0);
}

fn err_of(law: &LawToml) -> LawConfigError {
    law.config().validate().expect_err("invalid config")
}

/// `law` with the value of an existing (dotted) key replaced by `toml_text`.
fn replaced(law: LawToml, key: &str, toml_text: &str) -> LawToml {
    assert!(law.has(key), "{key}");
    law.set(toml_text)
}

fn key_of(e: &LawConfigError) -> &'static str {
    match e {
        LawConfigError::Missing { key, .. }
        | LawConfigError::NotUsed { key, .. }
        | LawConfigError::Invalid { key, .. } => key,
    }
}

/// Each bad value is refused with the key named.
#[test]
fn validation_names_the_key() {
    let exp1 = || EXP1.law_test_toml();
    let cases: Vec<(LawToml, &str)> = vec![
        (replaced(exp1(), "n", "n = 5"), "controller.law.n"),
        (replaced(exp1(), "n", "n = 2"), "controller.law.n"),
        (replaced(exp1(), "kappa_h", "kappa_h = 1.0"), "controller.law.kappa_h"),
        (exp1().remove("kappa_h"), "controller.law.kappa_h"),
        (replaced(exp1(), "n_h", "n_h = 19"), "controller.law.n_h"),
        (replaced(exp1(), "alpha", "alpha = -1.0"), "controller.law.alpha"),
        (replaced(exp1(), "k_s", "k_s = [2.0, 0.0]"), "controller.law.k_s"),
        (replaced(exp1(), "l_d", "l_d = [0.1, nan, 0.1]"), "controller.law.l_d"),
        (exp1().set("k_x = 2.0"), "controller.law.k_x"),
        (
            replaced(exp1(), "region.upper", "region.upper = [-3.5, 3.0]"),
            "controller.law.region.lower",
        ),
        (
            exp1().remove("region.upper").set("region.radius = [0.1, 0.1]"),
            "controller.law.region",
        ),
        (
            replaced(exp1(), "trajectory.amplitude", "trajectory.amplitude = 2.5"),
            "controller.law.trajectory",
        ),
        (
            replaced(exp1(), "region.n_x", "region.n_x = 3"),
            "controller.law.region.n_x",
        ),
    ];
    for (law, key) in &cases {
        let e = err_of(law);
        assert_eq!(key_of(&e), *key, "{}: {e}", law.text());
        assert!(e.to_string().contains(key), "{e}");
    }
    let e = err_of(&EXP2.law_test_toml().remove("k_x"));
    assert_eq!(key_of(&e), "controller.law.k_x");
    let e = err_of(&EXP2.law_test_toml().set("k_t = 1.0"));
    assert!(
        matches!(
            e,
            LawConfigError::NotUsed {
                key: "controller.law.k_t",
                ..
            }
        ),
        "{e}"
    );
    let e = err_of(&EXP2.law_test_toml().set("pinv_threshold = 1.0"));
    assert_eq!(key_of(&e), "controller.law.pinv_threshold");
    // The entry margin: 0 <= c < 1 (f >= -1, so c >= 1 would leave no human
    // region), robot-human only.
    for bad in ["entry_margin = 1.0", "entry_margin = -0.1", "entry_margin = nan"] {
        let e = err_of(&EXP2.law_test_toml().set(bad));
        assert_eq!(key_of(&e), "controller.law.entry_margin", "{bad}: {e}");
    }
    let e = err_of(&exp1().set("entry_margin = 0.1"));
    assert!(
        matches!(
            e,
            LawConfigError::NotUsed {
                key: "controller.law.entry_margin",
                ..
            }
        ),
        "{e}"
    );
}

/// Unknown keys are refused by serde (deny_unknown_fields), in every table.
#[test]
fn unknown_keys_are_refused() {
    let exp1 = || EXP1.law_test_toml();
    for bad in [
        exp1().set("alfa = 1.0"),
        exp1().set("region.order = 2"),
        exp1().set("trajectory.phase = 1.0"),
        replaced(exp1(), "trajectory.kind", "trajectory.kind = \"ellipse\""),
        replaced(exp1(), "task_space", "task_space = \"joint\""),
    ] {
        let r = bad.parse();
        assert!(r.is_err(), "accepted: {}", bad.text());
    }
}

/// The config survives a TOML round trip.
#[test]
fn config_round_trips_through_toml() {
    for exp in [EXP1, EXP2] {
        let c = cfg(exp);
        let back: LawConfig = toml::from_str(&toml::to_string(&c).expect("serialises")).expect("parses");
        assert_eq!(back, c);
    }
}

/// Theorem 1's (19): the paper's K_s = 1e-4 gives a warning naming k_s; ours does not.
#[test]
fn theorem1_condition_is_reported() {
    let paper = EXP1.law_test_toml().set("k_s = [0.0001, 0.0001]").config();
    let ctl = EXP1.tracking_law(&paper); // works, with a warning
    match ctl.warnings() {
        [LawWarning::Theorem1 { key, margin }] => {
            assert_eq!(*key, "controller.law.k_s");
            assert!((margin - (2e-4 - 1.0)).abs() < 1e-12);
        }
        w => panic!("expected one theorem-1 warning, got {w:?}"),
    }
    assert!(ctl.warnings()[0].to_string().contains("controller.law.k_s"));
    let edge = EXP1.law_test_toml().set("k_s = [0.5, 3.0]").config();
    assert_eq!(edge.warnings().len(), 1, "2 * 0.5 - 1 = 0 is not > 0");
    let ours = EXP1.tracking_law(&cfg(EXP1));
    assert!(ours.warnings().is_empty());
}
