//! The Lyapunov check on the true state (issue #28, item 1): a simulated run
//! judges Theorem 1's claim on the plant's true state, which the simulated
//! ECU hands to the analysis beside the bus; the measured V's rises come
//! with the noise in V that explains them; a run without a true state says n/a.

use srx_app::analysis::TrueStateLyapunov;
use srx_app::demo::{self, BuiltinExperiment};
use srx_controller::config::ControllerConfig;
use srx_sim_ecu::SimConfig;
use std::path::Path;

fn headless(exp: &BuiltinExperiment, seed: u64) -> srx_app::demo::Summary {
    let cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).expect("config");
    let sim = SimConfig::parse(exp.text, Path::new(exp.file)).expect("config");
    demo::run_headless(exp.name, &cfg, &sim, seed).expect("run")
}

fn report(s: &srx_app::demo::Summary) -> srx_app::analysis::TrueStateReport {
    match &s.lyapunov_true_state {
        TrueStateLyapunov::Checked(r) => *r,
        TrueStateLyapunov::NotAvailable(why) => panic!("a simulated run has a true state: {why}"),
    }
}

#[test]
fn experiment_1_judges_theorem_1_on_the_true_state_and_explains_the_measured_rises() {
    let exp = crate::support::shortened(crate::support::shipped("visual-tracking"), 10.0);
    let s = headless(&exp, 1);
    assert_eq!(s.outcome, "completed");
    let r = report(&s);
    assert!(r.periods_checked > 3000, "{r:#?}");
    // The measured V rises (PSD noise moves P and s): the true V far less.
    assert!(s.lyapunov_cycles_rising > 0, "{s:#?}");
    assert!(r.max_rise < 0.1 * s.lyapunov_max_rise, "{r:#?}");
    // The measured V's rises are the noise in V: it is off the true V by
    // more than they rise, and in nearly all of their periods the true V
    // kept to its bound.
    assert!(r.measured_v_noise_max > s.lyapunov_tolerance, "{r:#?}");
    assert!(r.measured_periods_rising > 0);
    assert!(
        r.measured_rises_true_state_within * 10 >= r.measured_periods_rising * 9,
        "{r:#?}"
    );
    // With the digital controller's departures (held torque from noisy
    // measurements, the stepped adaptation) credited as inputs, the
    // excess over the bound is a small part of what V moves by in a period;
    // without, V rises above the strict bound by as much as they do.
    assert!(r.max_excess_over_bound < 0.05 * r.max_rise, "{r:#?}");
    assert!(r.max_excess_over_strict_bound > 0.1 * r.max_departure_work, "{r:#?}");
    // The verdict is what the counts say.
    assert_eq!(r.nonincreasing, r.periods_rising == 0);
    let json = serde_json::to_value(&s).expect("json");
    assert!(json["lyapunov_true_state"]["periods_checked"].as_u64() == Some(r.periods_checked));
}

#[test]
fn a_run_without_a_true_state_says_not_available() {
    let na = TrueStateLyapunov::NotAvailable(srx_app::analysis::NO_TRUE_STATE.to_string());
    assert_eq!(na.nonincreasing(), None);
    let json = serde_json::to_value(&na).expect("json");
    assert!(json.as_str().is_some_and(|t| t.starts_with("n/a")), "{json}");
    // The demo's table says n/a in the true-state column and on its line.
    let exp = crate::support::shortened(crate::support::shipped("setpoint"), 1.0);
    let mut s = headless(&exp, 1);
    assert!(matches!(s.lyapunov_true_state, TrueStateLyapunov::Checked(_)));
    s.lyapunov_true_state = na;
    let table = demo::table(std::slice::from_ref(&s));
    assert!(table.lines().nth(1).is_some_and(|row| row.contains("n/a /")), "{table}");
    assert!(table.contains("V (15) on the true state: n/a"), "{table}");
}
