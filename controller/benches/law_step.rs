//! One control step of the law (region functions, region error, qdot_r and
//! qddot_r, tau (13), the update law) of the shipped experiments' laws (with
//! the law tests' gains, and experiment 2 as shipped, with its reference-speed
//! limit):
//! `cargo bench -p srx-controller --bench law_step`.
//! Target: 100 ns or less (issue 29). Beside the steps, in the same run, the
//! machine's scale: one `f64::sin_cos` (a step of experiment 1 makes three).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;
use srx_controller::law::LawInput;
use srx_testkit::experiments::Experiment;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    use Experiment::{Setpoint, VisualTracking};
    for (name, exp, cfg, psd) in [
        (
            "law_step/exp1_image_hr",
            VisualTracking,
            VisualTracking.law_test_config(),
            Some(Vector2::new(-0.5, 1.2)),
        ),
        ("law_step/exp2_cartesian_rh", Setpoint, Setpoint.law_test_config(), None),
        // as shipped: the reference-speed limit active (q is far outside the 0.1 m circle)
        (
            "law_step/exp2_cartesian_rh_speed_limit",
            Setpoint,
            Setpoint.law_config(),
            None,
        ),
    ] {
        let mut ctl = exp.tracking_law(&cfg);
        let mut input = LawInput {
            t: 1.3,
            q: Vector2::new(0.4, 1.1),
            qdot: Vector2::new(0.2, -0.3),
            psd,
        };
        c.bench_function(name, |b| {
            b.iter(|| {
                input.t += 0.002;
                let out = ctl.step(black_box(&input), black_box(0.002));
                black_box(out.tau)
            })
        });
    }
}

/// One libm sin_cos, timed the same way: the floor a step's figure is read against.
fn floor(c: &mut Criterion) {
    let mut x = 0.3f64;
    c.bench_function("law_step/floor_one_sin_cos", |b| {
        b.iter(|| {
            x += 1e-3;
            black_box(black_box(x).sin_cos())
        })
    });
}

criterion_group!(benches, bench, floor);
criterion_main!(benches);
