//! The adaptive image Jacobian (`[controller.law.camera_adapt]`,
//! controller/src/law/camera.rs): its keys are checked with errors naming
//! them, it is off unless the file asks, and in a closed loop with the
//! controller's camera estimate far off (k -40 %, phi +25 deg) it moves the
//! estimate toward the true camera while tracking experiment 1's circle.
//! (In this frictionless loop the fixed estimate tracks the circle too; the
//! uncalibrated-camera grid of docs/experiments.md is where they differ.)

use nalgebra::Vector2;
use srx_arm::model::{Camera, forward_dynamics};
use srx_controller::law::{LawConfig, LawConfigError, LawInput, TrackingLaw};
use srx_testkit::experiments::{Experiment, LawToml};

type V2 = Vector2<f64>;

const EXP1: Experiment = Experiment::VisualTracking;

const ADAPT: &str = "[camera_adapt]\nl_c = [20.0, 20.0, 5.0, 5.0]\nprediction_gain = 1.0\n\
                     scale_range = [5.0, 60.0]\nrotation_max_rad = 1.0\n";

fn key_of(e: &LawConfigError) -> &'static str {
    match e {
        LawConfigError::Missing { key, .. }
        | LawConfigError::NotUsed { key, .. }
        | LawConfigError::Invalid { key, .. } => key,
    }
}

fn err_of(law: &LawToml) -> LawConfigError {
    law.config().validate().expect_err("must be refused")
}

#[test]
fn camera_adapt_keys_are_checked_by_name() {
    let with = |line: &str| EXP1.law_toml().set(ADAPT).set(&format!("[camera_adapt]\n{line}\n"));
    for (line, key) in [
        ("l_c = [20.0, -1.0, 5.0, 5.0]", "controller.law.camera_adapt.l_c"),
        ("prediction_gain = -1.0", "controller.law.camera_adapt.prediction_gain"),
        ("scale_range = [30.0, 10.0]", "controller.law.camera_adapt.scale_range"),
        ("scale_range = [0.0, 10.0]", "controller.law.camera_adapt.scale_range"),
        ("rotation_max_rad = 1.6", "controller.law.camera_adapt.rotation_max_rad"),
    ] {
        let e = err_of(&with(line));
        assert_eq!(key_of(&e), key, "{line}: {e}");
        assert!(e.to_string().contains(key), "{e}");
    }
    // Cartesian space has no image Jacobian to adapt.
    let e = err_of(&Experiment::Setpoint.law_toml().set(ADAPT));
    assert_eq!(key_of(&e), "controller.law.camera_adapt", "{e}");
    assert!(EXP1.law_toml().set(ADAPT).config().validate().is_ok());
}

/// The plant's true camera (`[camera]` of the file) and the true arm
/// (`[plant.arm]`, here the controller's estimate: the test is about the camera).
struct Loop {
    law: TrackingLaw,
    truth: Camera,
}

fn closed_loop(law: &LawConfig, estimate: Camera) -> Loop {
    let arm = EXP1.arm();
    Loop {
        law: TrackingLaw::new(law, &arm, &estimate).expect("valid"),
        truth: EXP1.camera(),
    }
}

/// Run the shipped experiment 1 law from a point inside the view for `t_end`
/// seconds (500 Hz, the torque held over each period, RK4 on the plant);
/// returns the RMS of |x - x_d| over the last 10 s \[V\].
fn rms_tracking_error(l: &mut Loop, t_end: f64) -> f64 {
    let arm = EXP1.arm();
    let kin = arm.kinematics();
    let theta = arm.theta();
    let dt = 0.002;
    let r0 = l.truth.to_plane(&V2::new(-0.2, 1.5));
    let mut q = kin.inverse(&r0, true).expect("reachable");
    let mut qd = V2::zeros();
    let steps = (t_end / dt).round() as usize;
    let (mut sum, mut n) = (0.0, 0usize);
    for k in 0..steps {
        let t = k as f64 * dt;
        let x = l.truth.image(&kin.position(&q));
        let out = l.law.step(
            &LawInput {
                t,
                q,
                qdot: qd,
                psd: Some(x),
            },
            dt,
        );
        if t >= t_end - 10.0 {
            sum += (x - out.desired.x).norm_squared();
            n += 1;
        }
        let f = |q: &V2, qd: &V2| forward_dynamics(&theta, q, qd, &out.tau).expect("M regular");
        let h = dt / 4.0;
        for _ in 0..4 {
            let a1 = f(&q, &qd);
            let (q2, v2) = (q + qd * (h / 2.0), qd + a1 * (h / 2.0));
            let a2 = f(&q2, &v2);
            let (q3, v3) = (q + v2 * (h / 2.0), qd + a2 * (h / 2.0));
            let a3 = f(&q3, &v3);
            let (q4, v4) = (q + v3 * h, qd + a3 * h);
            let a4 = f(&q4, &v4);
            q += (qd + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
            qd += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

#[test]
fn without_the_table_the_camera_estimate_stays_fixed() {
    let cam = Camera {
        k: 12.0,
        phi: 0.4,
        offset: [-6.0, -4.0],
    };
    let mut l = closed_loop(&EXP1.law_config(), cam);
    rms_tracking_error(&mut l, 2.0);
    assert_eq!(l.law.camera_estimate(), cam);
}

#[test]
fn adaptive_jacobian_moves_a_far_off_camera_estimate_toward_the_truth_while_tracking() {
    let truth = EXP1.camera();
    let off = Camera {
        k: truth.k * 0.6,
        phi: truth.phi + 25f64.to_radians(),
        offset: [truth.offset[0] + 1.0, truth.offset[1] - 1.0],
    };
    let t_end = 25.0;
    let mut fixed = closed_loop(&EXP1.law_config(), off);
    let rms_fixed = rms_tracking_error(&mut fixed, t_end);
    let mut adaptive = closed_loop(&EXP1.law_toml().set(ADAPT).config(), off);
    let rms_adaptive = rms_tracking_error(&mut adaptive, t_end);
    let learnt = adaptive.law.camera_estimate();
    eprintln!(
        "RMS over the last 10 s: fixed {rms_fixed} V, adaptive {rms_adaptive} V; learnt k {} phi {} deg offset {:?}",
        learnt.k,
        learnt.phi.to_degrees(),
        learnt.offset
    );
    assert!(rms_adaptive < 0.02, "adaptive: RMS {rms_adaptive} V");
    assert!(rms_fixed < 0.02, "fixed: RMS {rms_fixed} V");
    // Closer to the truth than it started, on k and phi (measured: the
    // errors fall by about a third in 25 s: the circle of 1 V excites
    // (a, b) against the offset only weakly).
    assert!((learnt.k - truth.k).abs() < 0.8 * (off.k - truth.k).abs(), "{learnt:?}");
    assert!(
        (learnt.phi - truth.phi).abs() < 0.8 * (off.phi - truth.phi).abs(),
        "{learnt:?}"
    );
}
