//! The hand-over (law/handover.rs): with a hand on the handle the robot
//! region's potential is scaled by beta, so the region term of (13) and the
//! position feedback of (11) go with it, and qddot_r stays the exact time
//! derivative of qdot_r while beta moves (what (12)-(16) need).

use nalgebra::Vector2;
use srx_controller::law::{ActiveRegion, Blend, HandOver, LawInput};
use srx_testkit::experiments::Experiment;

type V2 = Vector2<f64>;

/// Experiment 1's law as shipped (image space, H-R), the spot inside the
/// view, in the robot region, the arm at rest.
fn exp1_input(t: f64) -> LawInput {
    LawInput {
        t,
        q: V2::new(-0.2, 1.3),
        qdot: V2::zeros(),
        psd: Some(V2::new(-0.5, 1.6)),
    }
}

#[test]
fn a_hand_on_the_handle_takes_the_region_term_away_and_the_blend_brings_it_back() {
    let exp = Experiment::VisualTracking;
    let law = exp.tracking_law(&exp.law_config());
    let th = law.theta_hat();
    let full = law.evaluate(&th, &exp1_input(2.0));
    assert_eq!(full.region, ActiveRegion::Robot);
    assert!(full.tau_terms[0].norm() > 1e-3, "{:?}", full.tau_terms[0]);
    // The paper's law, bit for bit, without a hand.
    assert_eq!(law.evaluate_blended(&th, &exp1_input(2.0), Blend::ROBOT), full);
    // beta = 0: no region term and no region feedback in qdot_r.
    let held = law.evaluate_blended(
        &th,
        &exp1_input(2.0),
        Blend {
            beta: 0.0,
            beta_dot: 0.0,
        },
    );
    assert_eq!(held.tau_terms[0], V2::zeros());
    assert_eq!(held.eps, V2::zeros());
    assert_eq!(held.potential, 0.0);
    // Half way: half of it.
    let half = law.evaluate_blended(
        &th,
        &exp1_input(2.0),
        Blend {
            beta: 0.5,
            beta_dot: 0.0,
        },
    );
    assert!((half.tau_terms[0] - full.tau_terms[0] * 0.5).norm() < 1e-12);
}

#[test]
fn qddot_r_is_the_time_derivative_of_qdot_r_while_the_robot_blends_back_in() {
    let exp = Experiment::VisualTracking;
    let law = exp.tracking_law(&exp.law_config());
    let th = law.theta_hat();
    // The hand lets go at t0; beta(t) from the hand-over itself, at 2 ms.
    let dt = 0.002;
    let mut h = HandOver::new(0.3, 0.05);
    for _ in 0..50 {
        h.step(true, dt);
    }
    let t0 = 2.0;
    let mut prev: Option<(f64, V2)> = None;
    let mut worst: f64 = 0.0;
    let mut scale: f64 = 0.0;
    for k in 0..150 {
        let t = t0 + k as f64 * dt;
        let b = h.step(false, dt);
        let out = law.evaluate_blended(&th, &exp1_input(t), b);
        if let Some((t_prev, qr_prev)) = prev {
            // A backward difference: within O(dt) of the analytic rate.
            let numeric = (out.qdot_r - qr_prev) / (t - t_prev);
            worst = worst.max((numeric - out.qddot_r).norm());
            scale = scale.max(out.qddot_r.norm());
        }
        prev = Some((t, out.qdot_r));
    }
    assert!(scale > 0.1, "the blend moves qdot_r: {scale}");
    assert!(worst < 0.05 * scale, "qddot_r off by {worst} (largest {scale})");
}
