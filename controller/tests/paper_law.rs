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
