//! Closed-loop simulations inside the test: the true two-link model (3), the
//! continuous-time law (13) with the update law, RK4 on [q, qdot, theta_hat]
//! (plus running integrals for theorem 1), the law evaluated in every stage.
//!
//! With the true model, no human and no disturbance, (16) says
//! Vdot = -s^T K_s s - alpha |Delta eps|^2 <= 0: V(t) must not rise (beyond the
//! integration error) and the region error must converge. With a constant
//! external torque, theorem 1 bounds the sliding vector: (22)-(23)
//! int |s|^2 <= gamma^2 int |tau_e - d|^2 + 2 gamma^2 V(0).
//!
//! Gains for the simulated plant: K_s = diag(2, 2) N m s/rad (the paper's
//! 1e-4 fails (19), 2 lambda_min - 1 > 0; 2 gives 1/gamma^2 = 3, and sliding
//! time constants M/K_s of about 0.6 s (joint 1) and 0.06 s (joint 2)),
//! L_d = diag(0.1, 0.1, 0.1) (adaptation visible within a run; the proof
//! holds for any positive L_d).

use nalgebra::{SVector, Vector2, Vector3};
use srx_arm::model::{ArmParams, Camera, forward_dynamics};
use srx_controller::law::{LawConfig, LawInput, LawOutput, TaskSpace, TrackingLaw};

type V2 = Vector2<f64>;
type V3 = Vector3<f64>;
/// [q1, q2, qd1, qd2, th1, th2, th3, int |s|^2, int |tau_e|^2]
type State = SVector<f64, 9>;

const EXP1: &str = r#"
scenario = "human-robot"
task_space = "image"
n = 4
k_t = 3.5
k_h = 3.5
kappa_h = 0.7
n_h = 20
alpha = 50.0
k_s = [2.0, 2.0]
l_d = [0.1, 0.1, 0.1]
theta_hat0 = [0.8, 0.1, 0.2]
region = { n_x = 2, lower = [-3.0, -3.0], upper = [3.0, 3.0] }
trajectory = { kind = "circle", center = [-1.0, 1.0], amplitude = 1.0, omega = 0.4 }
"#;

const EXP2: &str = r#"
scenario = "robot-human"
task_space = "cartesian"
n = 4
k_x = 2.0
alpha = 10.0
k_s = [2.0, 2.0]
l_d = [0.1, 0.1, 0.1]
theta_hat0 = [0.8, 0.1, 0.2]
region = { n_x = 2, radius = [0.1, 0.1] }
trajectory = { kind = "setpoint", position = [-0.4, 0.2] }
"#;

fn camera() -> Camera {
    Camera {
        k: 20.0,
        phi: 0.0,
        offset: [-7.0, -5.0],
    }
}

struct Sim {
    ctl: TrackingLaw,
    cam: Camera,
    arm: ArmParams,
    theta: V3,
    tau_e: V2,
}

impl Sim {
    fn new(text: &str, tau_e: V2) -> Self {
        let cfg: LawConfig = toml::from_str(text).expect("test config parses");
        let arm = ArmParams::default();
        let cam = camera();
        let ctl = TrackingLaw::new(&cfg, &arm, &cam).expect("valid config");
        assert!(ctl.warnings().is_empty(), "{:?}", ctl.warnings());
        Sim {
            ctl,
            cam,
            arm,
            theta: arm.theta(),
            tau_e,
        }
    }

    /// The law at state `y` and time t (the PSD sees the true image of r(q);
    /// the controller's camera is exact here).
    fn law(&self, t: f64, y: &State) -> LawOutput {
        let q = V2::new(y[0], y[1]);
        let psd = match self.ctl.params().task_space {
            TaskSpace::Image => Some(self.cam.image(&self.arm.kinematics().position(&q))),
            TaskSpace::Cartesian => None,
        };
        let input = LawInput {
            t,
            q,
            qdot: V2::new(y[2], y[3]),
            psd,
        };
        self.ctl.evaluate(&V3::new(y[4], y[5], y[6]), &input)
    }

    fn deriv(&self, t: f64, y: &State) -> State {
        let out = self.law(t, y);
        let q = V2::new(y[0], y[1]);
        let qd = V2::new(y[2], y[3]);
        let qdd = forward_dynamics(&self.theta, &q, &qd, &(out.tau + self.tau_e)).expect("M regular");
        let th = out.theta_hat_dot;
        State::from_column_slice(&[
            qd[0],
            qd[1],
            qdd[0],
            qdd[1],
            th[0],
            th[1],
            th[2],
            out.s.norm_squared(),
            self.tau_e.norm_squared(),
        ])
    }

    fn rk4(&self, t: f64, y: &State, h: f64) -> State {
        let k1 = self.deriv(t, y);
        let k2 = self.deriv(t + 0.5 * h, &(y + k1 * (0.5 * h)));
        let k3 = self.deriv(t + 0.5 * h, &(y + k2 * (0.5 * h)));
        let k4 = self.deriv(t + h, &(y + k3 * h));
        y + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
    }

    /// The sides of x_d that x is on (sign of e_i). With fixed bounds that
    /// depend on the side (experiment 1), D = x_b - x_d jumps where e_i
    /// changes sign: Delta eps stays continuous but its rate, hence qddot_r
    /// and tau, jump there. RK4 across such a jump loses its order, so the
    /// integrator locates these events.
    fn sides(&self, t: f64, y: &State) -> [bool; 2] {
        let out = self.law(t, y);
        let e = out.x.expect("x") - out.desired.x;
        [e[0] <= 0.0, e[1] <= 0.0]
    }

    /// One step of length h, stopping at each side switch (bisection to
    /// 1e-13 s) and restarting RK4 on the far side.
    fn step(&self, t: f64, y: &State, h: f64) -> State {
        let (mut t, mut y, mut left) = (t, *y, h);
        for _ in 0..8 {
            let s0 = self.sides(t, &y);
            let y1 = self.rk4(t, &y, left);
            if self.sides(t + left, &y1) == s0 {
                return y1;
            }
            let (mut a, mut b) = (0.0, left);
            while b - a > 1e-13 {
                let m = 0.5 * (a + b);
                if self.sides(t + m, &self.rk4(t, &y, m)) == s0 {
                    a = m
                } else {
                    b = m
                }
            }
            let ya = self.rk4(t, &y, a);
            y = ya + self.deriv(t + a, &ya) * (b - a);
            t += b;
            left -= b;
        }
        self.rk4(t, &y, left)
    }

    fn v(&self, t: f64, y: &State) -> f64 {
        let out = self.law(t, y);
        self.ctl.lyapunov(&out, &V2::new(y[0], y[1]), &self.theta)
    }

    /// Start at rest at task-space point `x0` (V or m), theta_hat from the config.
    fn start(&self, x0: V2) -> State {
        let r = match self.ctl.params().task_space {
            TaskSpace::Image => self.cam.to_plane(&x0),
            TaskSpace::Cartesian => x0,
        };
        let q = self.arm.kinematics().inverse(&r, true).expect("reachable start");
        let th = self.ctl.theta_hat();
        State::from_column_slice(&[q[0], q[1], 0.0, 0.0, th[0], th[1], th[2], 0.0, 0.0])
    }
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

fn run(sim: &Sim, x0: V2, t_end: f64, h: f64) -> Run {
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
    let sim = Sim::new(EXP1, V2::zeros());
    for (x0, tracks) in [(V2::new(0.0, 0.5), true), (V2::new(2.4, -2.2), false)] {
        let r = run(&sim, x0, 15.0, 2e-3);
        let v0 = r.v[0];
        eprintln!(
            "exp1 from {x0:?}: V {v0} -> {}, max rise {:e}, |eps| {} -> {}, |x - x_d| {} -> {}",
            r.v.last().unwrap(),
            r.max_rise,
            r.eps[0],
            r.eps.last().unwrap(),
            r.err[0],
            r.err.last().unwrap()
        );
        assert!(r.max_rise <= 1e-9 * v0, "V rose by {} (V0 {v0})", r.max_rise);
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
    let sim = Sim::new(EXP2, V2::zeros());
    for x0 in [V2::new(-0.4 + 0.105, 0.2), V2::new(-0.4 - 0.06, 0.2 + 0.085)] {
        let r = run(&sim, x0, 10.0, 2e-3);
        let v0 = r.v[0];
        eprintln!(
            "exp2 from {x0:?}: V {v0} -> {}, max rise {:e}, |eps| {} -> {}, f -> {:?}",
            r.v.last().unwrap(),
            r.max_rise,
            r.eps[0],
            r.eps.last().unwrap(),
            r.last_out.f
        );
        assert!(r.max_rise <= 1e-9 * v0, "V rose by {} (V0 {v0})", r.max_rise);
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
    for (text, x0, tau_e) in [
        (EXP1, V2::new(0.0, 0.5), V2::new(0.3, -0.2)),
        (EXP2, V2::new(-0.4 + 0.105, 0.2), V2::new(-0.2, 0.15)),
    ] {
        let sim = Sim::new(text, tau_e);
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
