//! One control step (law + update law) allocates nothing: a counting global
//! allocator around `TrackingLaw::step` for both experiments' configurations
//! (and experiment 2 with the reference-speed limit), in the robot region, the
//! human region and with no spot.

use nalgebra::Vector2;
use srx_arm::model::{ArmParams, Camera};
use srx_controller::law::{LawConfig, LawInput, TrackingLaw};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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

#[test]
fn one_step_allocates_nothing() {
    let cam = Camera {
        k: 20.0,
        phi: 0.0,
        offset: [-7.0, -5.0],
    };
    let arm = ArmParams::default();
    let mut ctls = Vec::new();
    // experiment 2 with the reference-speed limit (active at these inputs)
    let exp2_limited = EXP2.replace("alpha = 10.0", "alpha = 10.0\nreference_speed_limit = 0.15");
    for text in [EXP1, EXP2, exp2_limited.as_str()] {
        let cfg: LawConfig = toml::from_str(text).expect("parses");
        ctls.push(TrackingLaw::new(&cfg, &arm, &cam).expect("valid"));
    }
    let inputs = [
        LawInput {
            t: 1.3,
            q: Vector2::new(0.4, 1.1),
            qdot: Vector2::new(0.2, -0.3),
            psd: Some(Vector2::new(-0.5, 1.2)),
        },
        LawInput {
            t: 2.0,
            q: Vector2::new(0.4, 1.1),
            qdot: Vector2::new(0.2, -0.3),
            psd: Some(Vector2::new(3.5, 1.2)),
        },
        LawInput {
            t: 2.5,
            q: Vector2::new(2.0, 0.02),
            qdot: Vector2::new(0.2, -0.3),
            psd: None,
        },
    ];
    let mut sink = 0.0;
    for ctl in &mut ctls {
        for input in &inputs {
            let before = ALLOCS.load(Ordering::SeqCst);
            let out = ctl.step(std::hint::black_box(input), 0.002);
            let after = ALLOCS.load(Ordering::SeqCst);
            sink += out.tau[0];
            assert_eq!(after - before, 0, "a step allocated {} times", after - before);
        }
    }
    assert!(sink.is_finite());
}
