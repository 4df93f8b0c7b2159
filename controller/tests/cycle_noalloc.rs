//! The hot loop allocates nothing: a run of 1000 cycles makes exactly as many
//! heap allocations as a run of 100 (the fixed set-up cost), counted by a
//! global allocator on the loop's thread.

use srx_controller::cycle::{self, LoopConfig, NullSink, Outcome};
use srx_controller::safety::SafetyLimits;
use srx_testkit::fake::{FakeBus, FakeEcu, FakeLaw, Readings};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::AtomicBool;

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarding to the system allocator with the caller's layout.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarding to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The fake ECU's sensors: joint 2 turning at a steady 0.01 rad/s (below the
/// rest speed, so the controller enables; its angle moving with its velocity,
/// as the encoder check wants), the spot seen.
fn sensors(k: u64) -> Readings {
    Readings {
        q: [0.1, 0.2 + 0.01 * 0.002 * k as f64],
        qd: [0.0, 0.01],
        force: [1.0, 0.0],
        psd: Some(([0.1, 0.1], 50.0)),
    }
}

fn allocations_of_a_run(cycles: u64) -> u64 {
    // Neither the bus (keeping nothing it is sent) nor the law (keeping no inputs) allocates per cycle.
    let mut bus = FakeBus::new(FakeEcu::new(sensors));
    let mut law = FakeLaw::new([0.05, -0.1]);
    let cfg = LoopConfig {
        cycles,
        // The test confirms enabling for the operator.
        confirmed: true,
        ..LoopConfig::new(500.0, 1.0)
    };
    let stop = AtomicBool::new(false);
    let before = ALLOCS.with(|c| c.get());
    let r = cycle::run(&mut bus, &mut law, &mut NullSink, SafetyLimits::default(), &cfg, &stop);
    let after = ALLOCS.with(|c| c.get());
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert!(r.reached_enabled);
    after - before
}

#[test]
fn the_period_loop_allocates_nothing_per_cycle() {
    let short = allocations_of_a_run(100);
    let long = allocations_of_a_run(1000);
    // (The counter works: set-up allocates, e.g. the E2E table.)
    assert!(short > 0);
    assert_eq!(short, long, "allocations: {short} for 100 cycles, {long} for 1000");
}
