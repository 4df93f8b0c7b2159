//! The hot loop allocates nothing: a run of 1000 cycles makes exactly as many
//! heap allocations as a run of 100 (the fixed set-up cost), counted by a
//! global allocator on the loop's thread.

use srx_controller::cycle::{self, ControlLaw, CycleInputs, CycleOutput, LoopConfig, NullSink, Outcome};
use srx_controller::safety::SafetyLimits;
use srx_controller::wire::{self, EcuState, ForceStatus};
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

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

/// A fake ECU with a fixed-size ring for its replies: allocates nothing per frame.
struct RingBus {
    ring: [Option<Frame>; 16],
    head: usize,
    len: usize,
    ecu: EcuState,
    k: u64,
}

impl RingBus {
    fn push(&mut self, f: Frame) {
        let i = (self.head + self.len) % self.ring.len();
        self.ring[i] = Some(f);
        self.len += 1;
    }
}

impl Bus for RingBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if let Some(k) = wire::decode_sync(frame) {
            let k = k as u64;
            self.k = k;
            self.push(wire::joint_state(k, [0.1, 0.2]).unwrap());
            self.push(wire::joint_velocity(k, [0.0, 0.1]).unwrap());
            self.push(wire::force_sensor(k, ForceStatus::Ok, [1.0, 0.0]).unwrap());
            self.push(wire::psd_camera(k, true, [0.1, 0.1], 50.0).unwrap());
            self.push(wire::ecu_status(self.ecu, 0, k as u8));
        } else if let Some((1, _)) = wire::decode_controller_cmd(frame) {
            self.ecu = EcuState::Enabled;
        }
        Ok(())
    }
    fn recv(&mut self, _timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        if self.len == 0 {
            return Ok(None);
        }
        let f = self.ring[self.head].take();
        self.head = (self.head + 1) % self.ring.len();
        self.len -= 1;
        Ok(f.map(|frame| TimedFrame {
            t: Timestamp(self.k),
            frame,
        }))
    }
    fn name(&self) -> &str {
        "ring"
    }
    fn now(&self) -> Timestamp {
        Timestamp(self.k)
    }
}

struct Law;
impl ControlLaw for Law {
    fn update(&mut self, inp: &CycleInputs) -> CycleOutput {
        CycleOutput {
            tau: [inp.q[0] * 0.5, -inp.qd[1]],
            ..CycleOutput::default()
        }
    }
}

fn allocations_of_a_run(cycles: u64) -> u64 {
    let mut bus = RingBus {
        ring: [None; 16],
        head: 0,
        len: 0,
        ecu: EcuState::Ready,
        k: 0,
    };
    let cfg = LoopConfig {
        cycles,
        ..LoopConfig::new(500.0, 1.0)
    };
    let stop = AtomicBool::new(false);
    let before = ALLOCS.with(|c| c.get());
    let r = cycle::run(&mut bus, &mut Law, &mut NullSink, SafetyLimits::default(), &cfg, &stop);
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
