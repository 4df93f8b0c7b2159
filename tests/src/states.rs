//! Checks on the controller's recorded `/controller/state` messages, read as
//! JSON (the memory-bus acceptance test and the vcan0 end-to-end test ask the
//! same of experiment 2).

use serde_json::Value;

/// A number of a state record; NaN where it is null or missing.
pub fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// A two-element array of a state record.
pub fn pair(v: &Value) -> [f64; 2] {
    [num(&v[0]), num(&v[1])]
}

/// What [`assert_setpoint_run`] found.
#[derive(Clone, Copy, Debug)]
pub struct SetpointRun {
    /// The first state with the person's hand on (measured force > 1 N).
    pub hand_on: usize,
    /// The distance from r_d the robot alone got to \[m\].
    pub closest_m: f64,
    /// How many states are in the human region.
    pub human_cycles: usize,
}

/// The region function's shape in experiment 2 (setpoint.toml): the human
/// region is the circle of `radius` m round r_d, f (26) = |r - r_d|^2 /
/// radius^2 - 1, and the law's P_R-H (9) is shifted by `entry_margin` c
/// (`[controller.law] entry_margin`, 0 for the paper's), with gain `k_x`
/// and order `n`.
#[derive(Clone, Copy, Debug)]
pub struct SetpointRegion {
    /// The circle's radius \[m\].
    pub radius: f64,
    /// c of k_x / N max(0, f + c)^N.
    pub entry_margin: f64,
    /// k_x of (9).
    pub k_x: f64,
    /// N of (9).
    pub n: i32,
}

impl SetpointRegion {
    /// Read from the shipped `experiments/setpoint.toml` (the hidden-target
    /// file shares its law): the radius of `[controller.law.region]`, k_x,
    /// N and the entry margin of `[controller.law]`.
    pub fn shipped() -> SetpointRegion {
        use srx_controller::law::potential::PotentialGains;
        use srx_controller::law::region::Bounds;
        let file = crate::files::experiments_dir().join("setpoint.toml");
        let law = srx_controller::config::ControllerConfig::load(&file)
            .and_then(|c| c.law())
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let p = law.params();
        let (PotentialGains::RobotHuman { k_x, n, margin }, Bounds::Relative { radius }) = (p.gains, p.region.bounds)
        else {
            panic!("{}: not a robot-human law with a circle", file.display());
        };
        SetpointRegion {
            radius: radius[0],
            entry_margin: margin,
            k_x,
            n,
        }
    }

    /// The largest |Delta eps| component (10) can have in the human region:
    /// k_x c^(N-1) |grad f|, with |grad f| <= 2 / radius on the circle's edge
    /// (0 for the paper's unshifted potential).
    pub fn shell_bound(&self) -> f64 {
        self.k_x * self.entry_margin.powi(self.n - 1) * 2.0 / self.radius
    }
}

/// Experiment 2 recorded as `st`: it starts in the robot region outside
/// the circle; the robot alone (before the person's hand is on: measured
/// force > 1 N) drives the end effector *into* the circle (with the
/// shipped entry margin; within 5 mm of its edge without one, where the
/// region error vanishes at f = 0 and friction may stop the arm short);
/// and inside the human region (more than 1000 cycles) the region error is
/// exactly zero beyond the margin's shell (f <= -c) and within
/// [`SetpointRegion::shell_bound`] in it.
pub fn assert_setpoint_run(st: &[Value], region: SetpointRegion) -> SetpointRun {
    let radius = region.radius;
    let dist = |f: f64| radius * (f + 1.0).sqrt();
    let f0 = num(&st[0]["f"]);
    assert!(f0 > 0.5, "start f = {f0}");
    let hand_on = st
        .iter()
        .position(|r| {
            let f = pair(&r["force"]);
            f[0].hypot(f[1]) > 1.0
        })
        .expect("the person never took over");
    let closest = st[..hand_on].iter().map(|r| num(&r["f"])).fold(f64::INFINITY, f64::min);
    if region.entry_margin > 0.0 {
        assert!(
            closest < 0.0,
            "the robot alone got to {} m of r_d: not into the circle of {radius} m",
            dist(closest)
        );
    } else {
        assert!(
            dist(closest) < radius + 0.005,
            "the robot alone got to {} m of r_d (circle {radius} m)",
            dist(closest)
        );
    }
    let human: Vec<&Value> = st.iter().filter(|r| r["region"] == "human").collect();
    assert!(human.len() > 1000, "{} cycles in the human region", human.len());
    let bound = region.shell_bound();
    for r in &human {
        let f = num(&r["f"]);
        assert!(f <= 0.0, "{r}");
        let eps = pair(&r["region_error"]);
        if f <= -region.entry_margin {
            assert_eq!(eps, [0.0, 0.0], "cycle {}", r["cycle"]);
        } else {
            assert!(
                eps[0].abs() <= bound && eps[1].abs() <= bound,
                "cycle {}: region error {eps:?} beyond the shell's bound {bound}",
                r["cycle"]
            );
        }
    }
    SetpointRun {
        hand_on,
        closest_m: dist(closest),
        human_cycles: human.len(),
    }
}

/// Asserts that an attacked run's end-effector path `attacked` is the clean
/// run's `clean`, cycle by cycle (`(cycle, position [m])`), to 0.1 mm, and that
/// the arm did move (over 1 cm), so that the comparison means something.
/// Returns the largest deviation \[m\].
pub fn assert_same_path(attacked: &[(u64, [f64; 2])], clean: &[(u64, [f64; 2])]) -> f64 {
    assert_eq!(attacked.len(), clean.len(), "both runs recorded every cycle");
    let mut worst = 0.0f64;
    for ((ka, pa), (kb, pb)) in attacked.iter().zip(clean) {
        assert_eq!(ka, kb);
        worst = worst.max((pa[0] - pb[0]).hypot(pa[1] - pb[1]));
    }
    assert!(worst <= 1e-4, "the attacked path deviates by {worst:.6} m");
    let moved = clean
        .iter()
        .map(|(_, p)| (p[0] - clean[0].1[0]).hypot(p[1] - clean[0].1[1]))
        .fold(0.0, f64::max);
    assert!(moved > 0.01, "the arm moved only {moved} m");
    worst
}
