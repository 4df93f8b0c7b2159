//! Closed-loop simulations ([`srx_testkit::closed_loop`]): the true two-link
//! model (3), the continuous-time law (13) with the update law, RK4 on
//! [q, qdot, theta_hat] (plus running integrals for theorem 1), the law
//! evaluated in every stage, for the laws of the shipped experiment files.
//!
//! With the true model, no human and no disturbance, (16) says
//! Vdot = -s^T K_s s - alpha |Delta eps|^2 <= 0: V(t) must not rise (beyond the
//! integration error) and the region error must converge. With a constant
//! external torque, theorem 1 bounds the sliding vector: (22)-(23)
//! int |s|^2 <= gamma^2 int |tau_e - d|^2 + 2 gamma^2 V(0).
//!
//! Gains for the simulated plant (the shipped files with the law tests'
//! K_s, no reference-speed limit): K_s = diag(2, 2) N m s/rad (the paper's
//! 1e-4 fails (19), 2 lambda_min - 1 > 0; 2 gives 1/gamma^2 = 3, and sliding
//! time constants M/K_s of about 0.6 s (joint 1) and 0.06 s (joint 2)),
//! L_d = diag(0.1, 0.1, 0.1) (adaptation visible within a run; the proof
//! holds for any positive L_d).

use nalgebra::Vector2;
use srx_controller::law::LawOutput;
use srx_testkit::closed_loop::{ClosedLoop, State};
use srx_testkit::experiments::Experiment::{self, Setpoint, VisualTracking};

type V2 = Vector2<f64>;

/// The loop of `exp`'s law with the law tests' gains
/// ([`Experiment::law_test_config`]); theorem 1 (19) holds for them.
fn sim(exp: Experiment, tau_e: V2) -> ClosedLoop {
    let sim = ClosedLoop::new(exp, &exp.law_test_config(), tau_e);
    assert!(sim.ctl.warnings().is_empty(), "{:?}", sim.ctl.warnings());
    sim
}

struct Run {
    v: Vec<f64>,
    eps: Vec<f64>,
    err: Vec<f64>,
    s: Vec<f64>,
    max_rise: f64,
    last: State,
    last_out: LawOutput,
}

impl Run {
    /// How V and the region error went over the run, for the test log.
    fn summary(&self) -> String {
        format!(
            "V {} -> {}, max rise {:e}, |eps| {} -> {}",
            self.v[0],
            self.v.last().unwrap(),
            self.max_rise,
            self.eps[0],
            self.eps.last().unwrap()
        )
    }

    /// V never rises over the run, to rounding (theorem 2).
    fn assert_v_never_rises(&self) {
        let v0 = self.v[0];
        assert!(self.max_rise <= 1e-9 * v0, "V rose by {} (V0 {v0})", self.max_rise);
    }
}

fn run(sim: &ClosedLoop, x0: V2, t_end: f64, h: f64) -> Run {
    let mut y = sim.start(x0);
    let mut t = 0.0;
    let steps = (t_end / h).round() as usize;
    let mut r = Run {
        v: Vec::with_capacity(steps + 1),
        eps: Vec::with_capacity(steps + 1),
        err: Vec::with_capacity(steps + 1),
        s: Vec::with_capacity(steps + 1),
        max_rise: f64::NEG_INFINITY,
        last: y,
        last_out: sim.law(0.0, &y),
    };
    for _ in 0..=steps {
        let out = sim.law(t, &y);
        let v = sim.v(t, &y);
        if let Some(prev) = r.v.last() {
            r.max_rise = r.max_rise.max(v - prev);
        }
        r.v.push(v);
        r.eps.push(out.eps.norm());
        r.err.push((out.x.expect("x") - out.desired.x).norm());
        r.s.push(out.s.norm());
        r.last = y;
        r.last_out = out;
        y = sim.step(t, &y, h);
        t += h;
    }
    r
}

/// Experiment 1 (H-R, image space, circle): from rest at two starts in the
/// robot region, V never rises and the region error converges (theorem 2).
/// From inside f <= 0 the end effector converges onto the moving x_d. From the
/// P_h shell near the edge of the view (f > 0, P_t flat) the pull of P_h with
/// N = 4, k_h = 3.5 is weak (|Delta eps| ~ 1e-2) and decays as x leaves the
/// shell, so within the run x does not reach x_d: Delta eps -> 0 is all the
/// theorem promises there.
#[test]
fn experiment1_lyapunov_decreases_and_tracking_converges() {
    let sim = sim(VisualTracking, V2::zeros());
    for (x0, tracks) in [(V2::new(0.0, 0.5), true), (V2::new(2.4, -2.2), false)] {
        let r = run(&sim, x0, 15.0, 2e-3);
        eprintln!(
            "exp1 from {x0:?}: {}, |x - x_d| {} -> {}",
            r.summary(),
            r.err[0],
            r.err.last().unwrap()
        );
        r.assert_v_never_rises();
        let n = r.eps.len();
        let top = r.eps.iter().cloned().fold(0.0, f64::max);
        assert!(
            r.eps[n - 1] <= 1e-2 * top,
            "region error did not converge: {} of {top}",
            r.eps[n - 1]
        );
        if tracks {
            assert!(r.err[n - 1] <= 0.01, "tracking error {} V", r.err[n - 1]);
        }
    }
}

/// Experiment 2 (R-H, Cartesian, setpoint): from rest outside the circle of
/// 0.1 m, V never rises, the end effector enters the human region and the
/// region error goes to zero.
#[test]
fn experiment2_lyapunov_decreases_and_region_error_vanishes() {
    let sim = sim(Setpoint, V2::zeros());
    for x0 in [V2::new(-0.4 + 0.105, 0.2), V2::new(-0.4 - 0.06, 0.2 + 0.085)] {
        let r = run(&sim, x0, 10.0, 2e-3);
        eprintln!("exp2 from {x0:?}: {}, f -> {:?}", r.summary(), r.last_out.f);
        r.assert_v_never_rises();
        assert!(
            *r.eps.last().unwrap() <= 1e-2 * r.eps[0],
            "region error did not converge"
        );
    }
}

/// Theorem 1 with a constant external torque tau_e (a human pushing steadily,
/// or an unmodelled load): at every instant
/// int_0^t |s|^2 <= gamma^2 int_0^t |tau_e|^2 + 2 gamma^2 V(0) (23), with
/// 1/gamma^2 = 2 lambda_min(K_s) - 1 = 3, and |s| stays bounded (it does not
/// grow from the first half of the run to the second).
#[test]
fn sliding_vector_stays_bounded_under_constant_torque() {
    for (exp, x0, tau_e) in [
        (VisualTracking, V2::new(0.0, 0.5), V2::new(0.3, -0.2)),
        (Setpoint, V2::new(-0.4 + 0.105, 0.2), V2::new(-0.2, 0.15)),
    ] {
        let sim = sim(exp, tau_e);
        let ks_min = sim.ctl.params().k_s.min();
        let gamma2 = 1.0 / (2.0 * ks_min - 1.0);
        let h = 2e-3;
        let mut y = sim.start(x0);
        let v0 = sim.v(0.0, &y);
        let mut t = 0.0;
        let steps = 5000;
        let (mut first, mut second) = (0.0f64, 0.0f64);
        for k in 0..=steps {
            let bound = gamma2 * y[8] + 2.0 * gamma2 * v0;
            assert!(y[7] <= bound * (1.0 + 1e-9), "t {t}: int |s|^2 = {} > {bound}", y[7]);
            let s = sim.law(t, &y).s.norm();
            if k < steps / 2 {
                first = first.max(s)
            } else {
                second = second.max(s)
            }
            y = sim.step(t, &y, h);
            t += h;
        }
        eprintln!(
            "tau_e {tau_e:?}: sup |s| {first} then {second}; int |s|^2 = {} <= {}",
            y[7],
            gamma2 * y[8] + 2.0 * gamma2 * v0
        );
        assert!(
            second.is_finite() && second <= first.max(1e-3),
            "|s| grew: {first} then {second}"
        );
    }
}
