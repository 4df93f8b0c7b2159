//! One control step (law + update law) allocates nothing: a counting global
//! allocator around `TrackingLaw::step` for both experiments' configurations
//! (the shipped files, with and without their reference-speed limit), in the
//! robot region, the human region and with no spot.

use nalgebra::Vector2;
use srx_controller::law::LawInput;
use srx_testkit::experiments::Experiment;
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

#[test]
fn one_step_allocates_nothing() {
    // Both experiments' laws as the law tests use them (the paper's law) and
    // as shipped (with the reference-speed limit, active at these inputs).
    let mut ctls = Vec::new();
    for exp in Experiment::ALL {
        ctls.push(exp.tracking_law(&exp.law_test_config()));
        ctls.push(exp.tracking_law(&exp.law_config()));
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
