//! The last thing a dying controller does: EmergencyStop and zero torque, on
//! a bus endpoint of its own, from a panic hook or a second signal.
//!
//! The period loop disables the arm whenever it ends normally (a fault, the
//! end of the experiment, a first SIGINT/SIGTERM). Two ways out skip that: a
//! panic (a bug) and a second signal while the loop is stuck. Without a word
//! on the bus the ECU then holds the last torque until its watchdog fires
//! (three periods in real time; forever in lockstep, where the watchdog
//! counts Syncs). [`LastGasp`] closes that hole:
//!
//! - [`LastGaspSink`] wraps the loop's record sink and notes, wait-free, the
//!   cycle of the last Sync and the last ControllerCmd sequence number the
//!   loop sent;
//! - [`LastGasp::fire`] (from [`install_panic_hook`], or from the binary's
//!   signal thread on a second signal) sends, once, a protected ControllerCmd
//!   EmergencyStop (the ECU acts on every valid one, repeat or not: a quick
//!   stop if enabled, then Estop, latched until an acknowledged reset) with
//!   the next two sequence numbers (a second copy, in case one is lost), and
//!   a TorqueCmd of zero with Enable Off sealed for the current cycle.
//!
//! It uses a bus endpoint of its own (a second SocketCAN socket on the same
//! interface), so it never touches the loop's, and it takes its lock only
//! when it fires: the loop's side is two atomic stores a cycle.

use crate::cycle::{CycleRecord, FrameDir, Outcome, RecordSink, SecurityEvent};
use crate::stats::RunStats;
use crate::wire::{self, Command};
use srx_driver::bus::Bus;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::messages::{ControllerCmd, Sync as SyncMsg};
use srx_driver::secoc::Authenticator;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long [`LastGasp::fire`] waits for its own bus if another thread is
/// firing at the same moment.
const FIRE_WAIT: Duration = Duration::from_millis(50);

/// No ControllerCmd sent yet.
const NO_SEQUENCE: u64 = u64::MAX;

/// See the [module docs](self).
pub struct LastGasp {
    /// Signs the frames when the loop authenticates.
    auth: Option<Authenticator>,
    bus: Mutex<Box<dyn Bus>>,
    cycle: AtomicU64,
    last_sequence: AtomicU64,
    fired: AtomicBool,
}

impl std::fmt::Debug for LastGasp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LastGasp")
            .field("cycle", &self.cycle.load(Ordering::Relaxed))
            .field("fired", &self.fired.load(Ordering::Relaxed))
            .finish()
    }
}

impl LastGasp {
    /// A last gasp that will speak on `bus` (an endpoint of its own on the
    /// arm's bus, not the loop's).
    pub fn new(bus: Box<dyn Bus>) -> Arc<LastGasp> {
        Self::with_auth(bus, None)
    }

    /// The same, signing what it sends with `auth` (the loop's key).
    pub fn with_auth(bus: Box<dyn Bus>, auth: Option<Authenticator>) -> Arc<LastGasp> {
        Arc::new(LastGasp {
            auth,
            bus: Mutex::new(bus),
            cycle: AtomicU64::new(0),
            last_sequence: AtomicU64::new(NO_SEQUENCE),
            fired: AtomicBool::new(false),
        })
    }

    /// The loop is in cycle `cycle` (wait-free).
    #[inline]
    pub fn note_cycle(&self, cycle: u64) {
        self.cycle.store(cycle, Ordering::Relaxed);
    }

    /// The loop sent a ControllerCmd with `sequence` (wait-free): the
    /// command counter is the next value with these low 8 bits (the loop
    /// counts up by one per command).
    #[inline]
    pub fn note_sequence(&self, sequence: u8) {
        let last = self.last_sequence.load(Ordering::Relaxed);
        let counter = if last == NO_SEQUENCE {
            u64::from(sequence)
        } else {
            last + u64::from(sequence.wrapping_sub(last as u8))
        };
        self.last_sequence.store(counter, Ordering::Relaxed);
    }

    /// Whether it has fired.
    pub fn fired(&self) -> bool {
        self.fired.load(Ordering::Acquire)
    }

    /// Sends EmergencyStop (twice, with the next two sequence numbers) and a
    /// zero TorqueCmd with Enable Off for the current cycle, once; later calls
    /// do nothing. Returns how many of the three frames went out.
    pub fn fire(&self) -> usize {
        if self.fired.swap(true, Ordering::AcqRel) {
            return 0;
        }
        let deadline = Instant::now() + FIRE_WAIT;
        let mut bus = loop {
            match self.bus.try_lock() {
                Ok(b) => break b,
                // A panic while holding it cannot leave a bus half-written.
                Err(std::sync::TryLockError::Poisoned(p)) => break p.into_inner(),
                Err(std::sync::TryLockError::WouldBlock) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(1))
                }
                Err(std::sync::TryLockError::WouldBlock) => return 0,
            }
        };
        let next = match self.last_sequence.load(Ordering::Relaxed) {
            NO_SEQUENCE => 0u32,
            s => (s as u32).wrapping_add(1),
        };
        let auth = self.auth.as_ref();
        let cycle = self.cycle.load(Ordering::Relaxed);
        let mut sent = 0;
        for seq in [next, next.wrapping_add(1)] {
            if bus
                .send(&wire::controller_cmd_auth(Command::EmergencyStop, seq, 0, auth))
                .is_ok()
            {
                sent += 1;
            }
        }
        if let Ok(f) = wire::torque_cmd_auth(cycle, false, [0.0; 2], auth)
            && bus.send(&f).is_ok()
        {
            sent += 1;
        }
        sent
    }
}

/// Fires `gasp` from the panic hook, after the hook that was there before
/// (which prints the message). Process-wide: call it once, in the binary.
pub fn install_panic_hook(gasp: Arc<LastGasp>) {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        previous(info);
        let sent = gasp.fire();
        // Not eprintln!: a second panic (stderr full or closed) inside the hook aborts.
        let _ = std::io::Write::write_all(
            &mut std::io::stderr(),
            format!("srx-controller: panic: sent EmergencyStop and zero torque ({sent} of 3 frames)\n").as_bytes(),
        );
    }));
}

/// The loop's record sink with the last gasp's notes taken on the way
/// (wait-free): the cycle of every Sync and the sequence of every
/// ControllerCmd the loop sends.
pub struct LastGaspSink {
    inner: Box<dyn RecordSink>,
    gasp: Arc<LastGasp>,
}

impl LastGaspSink {
    /// Wraps `inner`.
    pub fn new(inner: Box<dyn RecordSink>, gasp: Arc<LastGasp>) -> Self {
        LastGaspSink { inner, gasp }
    }
}

impl RecordSink for LastGaspSink {
    fn frame(&mut self, dir: FrameDir, t: Timestamp, frame: &Frame) {
        if dir == FrameDir::Tx {
            if frame.id == ControllerCmd::ID
                && let Ok(c) = ControllerCmd::from_frame(frame)
            {
                self.gasp.note_sequence(c.sequence_raw() as u8);
            } else if frame.id == SyncMsg::ID
                && let Ok(s) = SyncMsg::from_frame(frame)
            {
                // The cycle the ECU now answers, whose TorqueCmd it awaits.
                self.gasp.note_cycle(s.cycle_raw());
            }
        }
        self.inner.frame(dir, t, frame);
    }
    fn state(&mut self, rec: &CycleRecord) {
        self.inner.state(rec);
    }
    fn stats(&mut self, t: Timestamp, stats: &RunStats) {
        self.inner.stats(t, stats);
    }
    fn security(&mut self, event: &SecurityEvent) {
        self.inner.security(event);
    }
    fn finish(&mut self, stats: &RunStats, outcome: &Outcome) {
        self.inner.finish(stats, outcome);
    }
    fn dropped(&self) -> u64 {
        self.inner.dropped()
    }
}
