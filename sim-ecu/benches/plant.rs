//! How fast the plant integrates: RK4 steps per second at the internal step,
//! alone and with the person and the encoders (one world step), and the
//! factor over real time on one core.
//!
//! `cargo bench -p srx-sim-ecu --bench plant`

use criterion::{Criterion, criterion_group, criterion_main};
use srx_arm::experiment::ExperimentSection;
use srx_arm::model::Vec2;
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
    c.plant.q0_rad = [-0.5857, 1.4706]; // experiment 1's start
    c.person.task = PersonTask::PullIntoView;
    c
}

/// CPU time this thread has used [s]: on a machine shared with other work it
/// is the figure for one core of our own, where wall time is not.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Steps per second over a fixed run, printed with the factor over real
/// time, by wall time and by this thread's CPU time.
fn report(name: &str, dt: f64, n: u64, mut step: impl FnMut()) {
    let (w0, c0) = (Instant::now(), thread_cpu_s());
    for _ in 0..n {
        step();
    }
    let (wall, cpu) = (w0.elapsed().as_secs_f64(), thread_cpu_s() - c0);
    for (clock, secs) in [("wall", wall), ("cpu", cpu)] {
        let rate = n as f64 / secs;
        println!(
            "{name} [{clock} time]: {:.2} M steps/s at dt = {:.0} us = {:.0}x real time on one core",
            rate / 1e6,
            dt * 1e6,
            rate * dt
        );
    }
}

fn bench(c: &mut Criterion) {
    let cfg = config();
    let dt = cfg.internal_step_s();
    let tau = Vec2::new(3.0, -1.0);
    let f = Vec2::new(2.0, 1.0);

    // For scale: one libm sin_cos on this machine, now.
    let mut x = 0.1f64;
    report("(for scale) one sin_cos call", dt, 5_000_000, || {
        let (s, c) = black_box(x).sin_cos();
        x = black_box(s + c * 1e-3);
    });

    // The arm moving under a varying torque, the person's force on it.
    let mut plant = Plant::new(&cfg.plant, dt);
    let mut i = 0u64;
    let mut tau_held = Vec2::zeros();
    report("plant RK4 step, arm moving", dt, 2_000_000, || {
        // A new command every control period (20 steps), held in between as the ECU does.
        if i % 20 == 0 {
            let t = i as f64 * dt;
            tau_held = Vec2::new((0.5 * t).sin() * 3.0, (0.7 * t).cos());
        }
        i += 1;
        plant.step(black_box(&tau_held), black_box(&f))
    });
    // The arm pressed into an end stop: nearly at rest, friction in its smooth part.
    let mut plant = Plant::new(&cfg.plant, dt);
    report("plant RK4 step, arm held in an end stop", dt, 2_000_000, || {
        plant.step(black_box(&tau), black_box(&f))
    });
    // Experiment 1's start: the person pulls the arm into the view.
    let mut world = World::new(&cfg, 1);
    report("world step (plant + person + encoders)", dt, 2_000_000, || {
        world.step(black_box(&Vec2::zeros()))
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
