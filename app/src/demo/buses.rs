//! The [`Bus`] adapter the sweep's headless runs put between the loop and the
//! simulated ECU: [`InlineEcuBus`], the simulated ECU itself as the bus,
//! stepped in line on the loop's thread. The recorded runs use
//! [`SyncClockedBus`], a memory bus endpoint that stamps the bus with
//! experiment time k T at each `Sync(k)`, shared with the soak.

#[cfg(doc)]
use crate::sync_clocked::SyncClockedBus;
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::messages::Sync;
use srx_sim_ecu::SimEcu;
use std::time::Duration;

/// The simulated ECU as the bus itself, for a lockstep run on one thread:
/// a frame sent is handled by the ECU at once ([`SimEcu::handle`], the
/// state machine the ECU thread of the demo runs) and its answers queue up
/// for the controller's receives, stamped like the demo's
/// [`SyncClockedBus`]: every frame of cycle k at experiment time k T. In
/// lockstep the ECU moves only with Sync, so this is the demo's exchange,
/// frame for frame, without the thread hand-over.
pub(super) struct InlineEcuBus {
    ecu: SimEcu,
    /// The ECU's answers not yet received, oldest first (capacity for a
    /// cycle's frames, reserved once).
    queue: std::collections::VecDeque<TimedFrame>,
    now: Timestamp,
    period_ns: u64,
}

impl InlineEcuBus {
    /// The ECU `ecu` as a bus whose cycles are `period_ns` apart.
    pub(super) fn new(ecu: SimEcu, period_ns: u64) -> Self {
        InlineEcuBus {
            ecu,
            queue: std::collections::VecDeque::with_capacity(64),
            now: Timestamp(0),
            period_ns,
        }
    }
}

impl Bus for InlineEcuBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if frame.id == Sync::ID
            && !frame.extended
            && let Ok(sync) = Sync::from_frame(frame)
        {
            self.now = Timestamp(sync.cycle_raw().saturating_mul(self.period_ns));
        }
        let now = self.now;
        let queue = &mut self.queue;
        self.ecu.handle(&TimedFrame { t: now, frame: *frame }, &mut |f| {
            queue.push_back(TimedFrame { t: now, frame: f })
        });
        Ok(())
    }
    fn recv(&mut self, _timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        // Everything the ECU will ever answer to what was sent is here already.
        Ok(self.queue.pop_front())
    }
    fn name(&self) -> &str {
        "inline"
    }
    fn now(&self) -> Timestamp {
        self.now
    }
}
