//! The plant, the sensors and the person without the bus.

use srx_arm::experiment::ExperimentSection;
use srx_arm::model::Vec2;
use srx_sim_ecu::config::{PersonTask, SimConfig};
use srx_sim_ecu::person::PersonPhase;
use srx_sim_ecu::plant::Plant;
use srx_sim_ecu::sensors::{Encoders, Gaussian, PsdCamera, quantise};
use srx_sim_ecu::world::World;
use srx_testkit::sim_ecu::unforced_energies;

fn config(duration_s: f64) -> SimConfig {
    SimConfig::with_experiment(ExperimentSection {
        name: "test".into(),
        description: String::new(),
        duration_s,
        rate_hz: 500.0,
    })
}

/// Free motion of the frictionless arm: no torque, no person, no friction.
fn frictionless() -> SimConfig {
    let mut c = config(10.0);
    c.plant.viscous_nms_per_rad = [0.0, 0.0];
    c.plant.coulomb_nm = [0.0, 0.0];
    c.plant.bias_torque_nm = [0.0, 0.0];
    // No end stop within reach of this motion.
    c.plant.q_min_rad = [-5.0, -5.0];
    c.plant.q_max_rad = [5.0, 5.0];
    c.plant.q0_rad = [0.2, 0.9];
    c.plant.qd0_rad_s = [0.4, -0.3];
    c
}

#[test]
fn energy_is_conserved_without_torque_friction_or_person() {
    let c = frictionless();
    let mut p = Plant::new(&c.plant, c.internal_step_s());
    let e0 = p.energy();
    let steps = (10.0 / p.dt()).round() as u64;
    let (mut lo, mut hi) = (e0, e0);
    for _ in 0..steps {
        p.step(&Vec2::zeros(), &Vec2::zeros());
        let e = p.energy();
        lo = lo.min(e);
        hi = hi.max(e);
    }
    // The motion is not trivial: both joints turn.
    assert!((p.q() - Vec2::new(0.2, 0.9)).norm() > 0.5, "{:?}", p.q());
    let drift = (hi - lo) / e0;
    assert!(drift < 1e-6, "relative energy drift {drift:e}");
}

#[test]
fn friction_only_takes_energy_out() {
    let mut c = frictionless();
    c.plant.viscous_nms_per_rad = [0.5, 0.3];
    c.plant.coulomb_nm = [0.4, 0.2];
    for w in unforced_energies(&c, 20_000).windows(2) {
        let (e, e1) = (w[0], w[1]);
        assert!(e1 <= e + 1e-12, "energy rose from {e} to {e1}");
    }
}

#[test]
fn the_plant_is_deterministic() {
    let c = frictionless();
    let run = || {
        let mut p = Plant::new(&c.plant, c.internal_step_s());
        for i in 0..5000 {
            let tau = Vec2::new((i as f64 * 1e-3).sin(), 0.3);
            p.step(&tau, &Vec2::new(1.0, -2.0));
        }
        (p.q(), p.qd())
    };
    assert_eq!(run(), run());
}

#[test]
fn end_stops_hold_the_joint_near_its_limit() {
    let mut c = frictionless();
    c.plant.q_min_rad = [-2.6, -2.5];
    c.plant.q_max_rad = [2.6, 2.5];
    c.plant.q0_rad = [0.0, 2.3];
    c.plant.qd0_rad_s = [0.0, 0.0];
    let mut p = Plant::new(&c.plant, c.internal_step_s());
    // Push joint 2 into its upper stop with the full amplifier torque.
    for _ in 0..20_000 {
        p.step(&Vec2::new(0.0, 1000.0), &Vec2::zeros());
        // The impact at full torque overshoots a little ...
        assert!(p.q()[1] < c.plant.q_max_rad[1] + 0.1, "{:?}", p.q());
    }
    // ... and it settles where the stop spring balances the saturated torque.
    let pen = p.q()[1] - c.plant.q_max_rad[1];
    let expected = c.plant.torque_max_nm[1] / c.plant.stop_stiffness_nm_per_rad;
    assert!((pen - expected).abs() < 1e-3, "{pen} vs {expected}");
}

#[test]
fn torque_saturates_at_the_amplifier_limit() {
    let c = frictionless();
    let p = Plant::new(&c.plant, c.internal_step_s());
    let s = p.saturate(&Vec2::new(1e3, -1e3));
    assert_eq!(s, Vec2::new(c.plant.torque_max_nm[0], -c.plant.torque_max_nm[1]));
}

#[test]
fn encoders_report_multiples_of_their_resolution() {
    let c = config(1.0);
    let res = c.sensors.encoder_resolution_rad;
    let mut e = Encoders::new(&c.sensors, 1e-4, &Vec2::zeros());
    for &x in &[0.0, 1.234_567_89, -0.000_004_9, 0.000_005_1, -2.5] {
        let q = e.quantised(&Vec2::new(x, -x));
        assert!((q[0] - x).abs() <= res / 2.0 + 1e-15, "{x} -> {}", q[0]);
        assert!(((q[0] / res) - (q[0] / res).round()).abs() < 1e-6);
    }
    assert_eq!(quantise(0.000_004_9, 1e-5), 0.0);
    assert_eq!(quantise(0.000_005_1, 1e-5), 1e-5);
    // A constant velocity is reported (after the filter settles) to within one count per step.
    let w = 0.37;
    for i in 1..=2000 {
        e.update(&Vec2::new(w * i as f64 * 1e-4, 0.0));
    }
    assert!((e.velocity()[0] - w).abs() < 0.02, "{:?}", e.velocity());
    assert_eq!(e.velocity()[1], 0.0);
}

#[test]
fn psd_sees_exactly_the_field_of_view() {
    let mut c = config(1.0);
    c.camera.noise_v = 0.0;
    let mut cam = PsdCamera::new(&c.camera, Gaussian::new(3, 0));
    let view = *cam.view();
    // r0 = (0.35, 0.25) m is the image centre; +/-3 V is +/-0.15 m at 20 V/m.
    let centre = Vec2::new(0.35, 0.25);
    let x = cam.measure(&centre);
    assert!(x.seen && x.x.norm() < 1e-12, "{x:?}");
    for (dx, dy, seen) in [
        (0.1499, 0.0, true),
        (0.1501, 0.0, false),
        (-0.1499, 0.0, true),
        (-0.1501, 0.0, false),
        (0.0, 0.1499, true),
        (0.0, 0.1501, false),
        (0.0, -0.1501, false),
        (0.1499, -0.1499, true),
    ] {
        let r = centre + Vec2::new(dx, dy);
        let m = cam.measure(&r);
        assert_eq!(m.seen, seen, "at {r:?}: {m:?}");
        assert_eq!(view.sees(&r), seen);
        if !seen {
            assert_eq!(m.x, Vec2::zeros());
        }
    }
}

#[test]
fn psd_noise_has_the_configured_rms() {
    let c = config(1.0);
    let mut cam = PsdCamera::new(&c.camera, Gaussian::new(11, 0));
    let r = Vec2::new(0.4, 0.3);
    let truth = cam.view().image(&r);
    let n = 5000;
    let ms: f64 = (0..n).map(|_| (cam.measure(&r).x - truth).norm_squared()).sum::<f64>() / (2 * n) as f64;
    let rms = ms.sqrt();
    assert!((rms - c.camera.noise_v).abs() < 0.1 * c.camera.noise_v, "rms {rms}");
}

#[test]
fn the_person_pulls_the_passive_arm_into_the_view_and_lets_go() {
    let mut c = config(30.0);
    c.plant.q0_rad = [-0.5857, 1.4706]; // r = (0.45, 0.0) m: 0.1 m below the view
    c.person.task = PersonTask::PullIntoView;
    let mut w = World::new(&c, 1);
    assert!(!w.truth().in_view);
    let mut entered = None;
    let mut released = None;
    let steps = (10.0 / w.dt()) as u64;
    for _ in 0..steps {
        w.step(&Vec2::zeros());
        let t = w.truth();
        if entered.is_none() && t.in_view {
            entered = Some(t.t);
        }
        if released.is_none() && t.phase == PersonPhase::Released {
            released = Some(t.t);
        }
        assert!(t.f_person.norm() <= c.person.force_max_n + 1e-9);
    }
    let (entered, released) = (
        entered.expect("never entered the view"),
        released.expect("never let go"),
    );
    assert!(released > entered + c.person.release_after_s, "{entered} {released}");
    let end = w.truth();
    assert!(end.in_view, "{end:?}");
    assert!(end.f_person.norm() < 1e-3, "{end:?}");
}

#[test]
fn the_person_guides_to_the_target_and_ends_up_balancing_the_disturbance() {
    let mut c = config(30.0);
    let goal = Vec2::new(-0.43, 0.18);
    // Start inside the circle round the robot's goal, so the person takes over at once.
    c.plant.q0_rad = [2.0872, 1.4850]; // r = (-0.4, 0.2) m
    c.plant.bias_torque_nm = [0.4, -0.2];
    c.person.task = PersonTask::GuideToTarget;
    c.person.integral_gain_n_per_m_s = 100.0;
    let mut w = World::new(&c, 1);
    let steps = (20.0 / w.dt()) as u64;
    for _ in 0..steps {
        w.step(&Vec2::zeros());
    }
    let t = w.truth();
    assert_eq!(t.phase, PersonPhase::Guiding);
    assert!((t.r - goal).norm() < 3e-3, "{:?}", t.r);
    // tau_e -> d: the person's joint torque holds the steady disturbance.
    assert!(
        (t.tau_person - t.disturbance).norm() < 0.05,
        "{:?} vs {:?}",
        t.tau_person,
        t.disturbance
    );
}

#[test]
fn fast_dynamics_match_the_shared_model() {
    let mut c = frictionless();
    c.plant.viscous_nms_per_rad = [0.5, 0.3];
    c.plant.coulomb_nm = [0.4, 0.2];
    c.plant.bias_torque_nm = [0.1, -0.2];
    let p = Plant::new(&c.plant, c.internal_step_s());
    for i in 0..200 {
        let x = i as f64 * 0.37;
        let q = Vec2::new(x.sin() * 2.7, (1.3 * x).cos() * 2.7); // also inside the end stops
        let qd = Vec2::new((0.7 * x).cos() * 3.0, (2.1 * x).sin() * 3.0);
        let tau = Vec2::new(x.cos() * 10.0, -x.sin() * 5.0);
        let a = p.acceleration(&q, &qd, &tau);
        let b = p.acceleration_reference(&q, &qd, &tau);
        assert!(
            (a - b).norm() <= 1e-9 * (1.0 + b.norm()),
            "{a:?} vs {b:?} at {q:?} {qd:?}"
        );
    }
}
