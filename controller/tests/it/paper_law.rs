//! The paper's law behind the loop's `ControlLaw` trait (paper_law.rs): the
//! estimate adapts only in cycles whose torque is applied.

use srx_controller::cycle::{ControlLaw, CycleInputs};
use srx_controller::paper_law::PaperLaw;
use srx_controller::safety::State;
use srx_testkit::experiments::Experiment;

/// Experiment 2's law as shipped.
fn law() -> PaperLaw {
    let exp = Experiment::Setpoint;
    PaperLaw::new(exp.tracking_law(&exp.law_config()))
}

fn inputs(applied: bool) -> CycleInputs {
    CycleInputs {
        cycle: 1,
        t: 0.002,
        dt: 0.002,
        q: [0.5, 1.2],
        qd: [0.3, -0.2],
        fresh: [true; srx_controller::wire::SensorId::COUNT],
        state: if applied { State::Enabled } else { State::Disabled },
        torque_applied: applied,
        ..CycleInputs::default()
    }
}

#[test]
fn estimate_adapts_only_when_the_torque_is_applied() {
    let mut l = law();
    let th0 = l.inner().theta_hat();
    let out = l.update(&inputs(false));
    assert_eq!(l.inner().theta_hat(), th0);
    assert!(out.tau.iter().all(|t| t.is_finite()));
    // Far from the target, in the robot region: the law drives.
    assert_eq!(out.diag.region, srx_controller::law::ActiveRegion::Robot);
    assert!(out.tau != [0.0, 0.0]);
    l.update(&inputs(true));
    assert_ne!(l.inner().theta_hat(), th0);
}

/// `theta_min` / `theta_max` (and the friction's `theta_f_max`): however hard
/// the update pushes, the estimates stay in their box, and reach its edge.
#[test]
fn estimates_are_projected_onto_their_bounds() {
    let exp = Experiment::VisualTracking;
    let cfg = exp
        .law_toml()
        .set("l_d = [100.0, 100.0, 100.0]")
        .set("theta_min = [0.79, 0.09, 0.19]")
        .set("theta_max = [0.81, 0.11, 0.21]")
        .set("friction.l_f = [100.0, 100.0, 100.0, 100.0]")
        .set("friction.theta_f_max = [0.01, 0.01, 0.01, 0.01]")
        .config();
    let mut l = PaperLaw::new(exp.tracking_law(&cfg));
    let (lo, hi) = ([0.79, 0.09, 0.19], [0.81, 0.11, 0.21]);
    let mut at_edge = false;
    for k in 0..200u64 {
        let mut i = inputs(true);
        i.cycle = k + 1;
        i.psd = Some([0.5 + 0.001 * k as f64, 0.4]);
        i.qd = [0.3 + 0.01 * (k % 7) as f64, -0.2];
        l.update(&i);
        let th = l.inner().theta_hat();
        for j in 0..3 {
            assert!(th[j] >= lo[j] && th[j] <= hi[j], "cycle {k}: theta_hat {th:?}");
            at_edge |= th[j] == lo[j] || th[j] == hi[j];
        }
        let tf = l.inner().theta_f_hat();
        assert!(
            tf.iter().all(|v| (0.0..=0.01).contains(v)),
            "cycle {k}: theta_f_hat {tf:?}"
        );
    }
    assert!(at_edge, "the update never reached the box's edge");
}

#[test]
fn bounds_that_exclude_the_start_or_are_empty_are_refused_with_the_key() {
    let exp = Experiment::VisualTracking;
    let bad = [
        ("theta_max = [0.5, 0.5, 0.5]", "controller.law.theta_hat0"),
        (
            "theta_min = [1.0, 0.0, 0.0]\ntheta_max = [0.9, 1.0, 1.0]",
            "controller.law.theta_max",
        ),
        ("theta_min = [nan, 0.0, 0.0]", "controller.law.theta_min"),
        (
            "friction.theta_f_max = [1.0, 1.0, 0.0, 1.0]",
            "controller.law.friction.theta_f_max",
        ),
    ];
    for (set, key) in bad {
        let e = exp
            .law_toml()
            .set(set)
            .config()
            .validate()
            .err()
            .unwrap_or_else(|| panic!("{set}: accepted"));
        assert!(e.to_string().contains(key), "{set}: {e}");
    }
}
