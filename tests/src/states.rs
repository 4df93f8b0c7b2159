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

/// Experiment 2 (setpoint.toml, the human region a circle of `radius` m
/// around r_d, f (26) = |r - r_d|^2 / radius^2 - 1), recorded as `st`:
/// it starts in the robot region outside the circle; the robot alone
/// (before the person's hand is on: measured force < 1 N) drives to the
/// circle (the region error vanishes at f = 0, so against the plant's
/// friction it may stop just outside, within 5 mm); and inside the human
/// region (more than 1000 cycles) the region error is exactly zero, every
/// cycle.
pub fn assert_setpoint_run(st: &[Value], radius: f64) -> SetpointRun {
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
    assert!(
        dist(closest) < radius + 0.005,
        "the robot alone got to {} m of r_d (circle {radius} m)",
        dist(closest)
    );
    let human: Vec<&Value> = st.iter().filter(|r| r["region"] == "human").collect();
    assert!(human.len() > 1000, "{} cycles in the human region", human.len());
    for r in &human {
        assert!(num(&r["f"]) <= 0.0, "{r}");
        assert_eq!(pair(&r["region_error"]), [0.0, 0.0], "cycle {}", r["cycle"]);
    }
    SetpointRun {
        hand_on,
        closest_m: dist(closest),
        human_cycles: human.len(),
    }
}
