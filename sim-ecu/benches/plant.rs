//! How fast the plant integrates: RK4 steps per second at the internal step,
//! alone and with the person and the encoders (one world step), and the
//! factor over real time on one core.
//!
//! `cargo bench -p srx-sim-ecu --bench plant`

use criterion::{Criterion, criterion_group, criterion_main};
use srx_driver::experiment::ExperimentSection;
use srx_driver::model::Vec2;
use srx_sim_ecu::config::{PersonTask, SimConfig};
use srx_sim_ecu::plant::Plant;
use srx_sim_ecu::world::World;
use std::hint::black_box;
use std::time::Instant;

fn config() -> SimConfig {
    let mut c = SimConfig::with_experiment(ExperimentSection {
        name: "bench".into(),
        description: String::new(),
        duration_s: 1.0,
        rate_hz: 500.0,
    });
    c.plant.qd0_rad_s = [0.5, -0.5];
    c.person.task = PersonTask::PullIntoView;
    c
}

/// Steps per second over a fixed run, printed with the factor over real time.
fn report(name: &str, dt: f64, n: u64, mut step: impl FnMut()) {
    let t0 = Instant::now();
    for _ in 0..n {
        step();
    }
    let secs = t0.elapsed().as_secs_f64();
    let rate = n as f64 / secs;
    println!(
        "{name}: {:.2} M steps/s at dt = {:.0} us: {:.0}x real time on one core",
        rate / 1e6,
        dt * 1e6,
        rate * dt
    );
}

fn bench(c: &mut Criterion) {
    let cfg = config();
    let dt = cfg.internal_step_s();
    let tau = Vec2::new(0.3, -0.1);
    let f = Vec2::new(2.0, 1.0);

    let mut plant = Plant::new(&cfg.plant, dt);
    report("plant RK4 step", dt, 2_000_000, || {
        plant.step(black_box(&tau), black_box(&f))
    });
    let mut world = World::new(&cfg, 1);
    report("world step (plant + person + encoders)", dt, 2_000_000, || {
        world.step(black_box(&tau))
    });

    let mut plant = Plant::new(&cfg.plant, dt);
    c.bench_function("plant_rk4_step", |b| {
        b.iter(|| plant.step(black_box(&tau), black_box(&f)))
    });
    let mut world = World::new(&cfg, 1);
    c.bench_function("world_step", |b| b.iter(|| world.step(black_box(&tau))));
}

criterion_group!(benches, bench);
criterion_main!(benches);
