//! The lockstep bus endpoint of the demo and the soak: a memory-bus endpoint
//! whose bus clock is experiment time. When it sends `Sync(k)` it sets the
//! bus's [`ManualClock`] to k T, so every frame of cycle k is stamped k T and
//! `bus.log` has the timing of a real run, however fast the run goes.

use srx_driver::bus::mem::MemEndpoint;
use srx_driver::bus::{Bus, BusError, ManualClock};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::messages::Sync;
use std::time::Duration;

/// A bus endpoint that sets the memory bus's clock to k T when it sends
/// `Sync(k)` (T the period).
pub struct SyncClockedBus {
    inner: MemEndpoint,
    clock: ManualClock,
    period_ns: u64,
}

impl SyncClockedBus {
    /// `inner`, an endpoint of a memory bus stamping with `clock`, setting
    /// `clock` to k `period_ns` at each `Sync(k)` it sends.
    pub fn new(inner: MemEndpoint, clock: ManualClock, period_ns: u64) -> Self {
        SyncClockedBus {
            inner,
            clock,
            period_ns,
        }
    }
}

impl Bus for SyncClockedBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if frame.id == Sync::ID
            && !frame.extended
            && let Ok(sync) = Sync::from_frame(frame)
        {
            self.clock
                .set(Timestamp(sync.cycle_raw().saturating_mul(self.period_ns)));
        }
        self.inner.send(frame)
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        self.inner.recv(timeout)
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn now(&self) -> Timestamp {
        self.inner.now()
    }
    fn receive_drops(&self) -> Option<u64> {
        self.inner.receive_drops()
    }
}
