//! One control step of the law (region functions, region error, qdot_r and
//! qddot_r, tau (13), the update law), also with the reference-speed limit:
//! `cargo bench -p srx-controller --bench law_step`.
//! Target: 1 microsecond or less.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;
use srx_arm::model::{ArmParams, Camera};
use srx_controller::law::{LawConfig, LawInput, TrackingLaw};
use std::hint::black_box;

const EXP1: &str = r#"
scenario = "human-robot"
task_space = "image"
k_t = 3.5
k_h = 3.5
kappa_h = 0.7
n_h = 20
alpha = 50.0
k_s = [2.0, 2.0]
l_d = [0.1, 0.1, 0.1]
region = { n_x = 2, lower = [-3.0, -3.0], upper = [3.0, 3.0] }
trajectory = { kind = "circle", center = [-1.0, 1.0], amplitude = 1.0, omega = 0.4 }
"#;

const EXP2: &str = r#"
scenario = "robot-human"
task_space = "cartesian"
k_x = 2.0
alpha = 10.0
k_s = [2.0, 2.0]
l_d = [0.1, 0.1, 0.1]
region = { n_x = 2, radius = [0.1, 0.1] }
trajectory = { kind = "setpoint", position = [-0.4, 0.2] }
"#;

fn bench(c: &mut Criterion) {
    let cam = Camera {
        k: 20.0,
        phi: 0.0,
        offset: [-7.0, -5.0],
    };
    let arm = ArmParams::default();
    // the reference-speed limit active: q is far outside the 0.1 m circle
    let exp2_limited = EXP2.replace("alpha = 10.0", "alpha = 10.0\nreference_speed_limit = 0.15");
    for (name, text, psd) in [
        ("law_step/exp1_image_hr", EXP1, Some(Vector2::new(-0.5, 1.2))),
        ("law_step/exp2_cartesian_rh", EXP2, None),
        ("law_step/exp2_cartesian_rh_speed_limit", exp2_limited.as_str(), None),
    ] {
        let cfg: LawConfig = match toml::from_str(text) {
            Ok(c) => c,
            Err(e) => panic!("bench config: {e}"),
        };
        let mut ctl = match TrackingLaw::new(&cfg, &arm, &cam) {
            Ok(c) => c,
            Err(e) => panic!("bench config: {e}"),
        };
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

criterion_group!(benches, bench);
criterion_main!(benches);
