//! The thin I/O shell around [`SimEcu`]: receive, handle, send, until stopped
//! or the experiment is over.
//!
//! Lockstep: the loop blocks on the bus (waking every few milliseconds to
//! look at the stop flag) and the physics moves only with Sync frames.
//! Realtime: the loop wakes at least every millisecond and lets the physics
//! follow the bus clock between frames ([`SimEcu::poll`]).
//!
//! Once the experiment's duration has passed since the first Sync, the loop
//! keeps answering for a grace period of wall time (so the controller's last
//! cycles are answered) and then returns.

use crate::ecu::{PhysicsClock, SimEcu};
use crate::live::{LiveHub, PlantView};
use srx_driver::bus::{Bus, BusError};
use srx_driver::messages::EcuStatusState;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How [`run`] ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOptions {
    /// Return this long (wall time) after the experiment's duration has passed.
    pub grace: Duration,
    /// Return at the end of the experiment at all (false: only when stopped).
    pub exit_at_end: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            grace: Duration::from_millis(500),
            exit_at_end: true,
        }
    }
}

/// What a run did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunSummary {
    /// Frames received.
    pub frames_in: u64,
    /// Frames sent.
    pub frames_out: u64,
    /// Sends that failed with a passing condition (transmit buffer full) and were dropped.
    pub send_drops: u64,
    /// Receive errors that were reported and survived (error frames, error-passive).
    pub bus_warnings: u64,
    /// Experiment time reached \[s\].
    pub sim_time_s: f64,
    /// Whether the run ended because the experiment was over (not stopped).
    pub completed: bool,
    /// Realtime physics only: how late this thread took in what the
    /// controller sent (a frame's bus stamp to its receipt here), the
    /// stalls that make the controller miss sensor frames or the ECU's
    /// watchdog fire.
    pub handoff: Stalls,
    /// Realtime physics only: how late this thread woke after a receive
    /// that timed out (it was ready to run and did not).
    pub wake: Stalls,
    /// Realtime physics only: how long handling one frame, or moving the
    /// physics on to the bus time, took (the thread's own work, during
    /// which frames wait).
    pub work: Stalls,
}

/// The thresholds [`Stalls`] counts at \[ns\]: 0.5, 1, 2 and 5 ms (a quarter
/// of the 2 ms period, a half, one, two and a half).
pub const STALL_THRESHOLDS_NS: [u64; 4] = [500_000, 1_000_000, 2_000_000, 5_000_000];

/// Delays of one kind on one thread: how many were measured, how many
/// reached each of [`STALL_THRESHOLDS_NS`], and the longest. Fixed-size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stalls {
    /// Delays measured.
    pub samples: u64,
    /// Of those, how many were at least each of [`STALL_THRESHOLDS_NS`].
    pub at_least: [u64; 4],
    /// The longest \[ns\].
    pub max_ns: u64,
}

impl Stalls {
    /// Count one delay of `ns`.
    pub fn record(&mut self, ns: u64) {
        self.samples += 1;
        for (n, &t) in self.at_least.iter_mut().zip(&STALL_THRESHOLDS_NS) {
            if ns >= t {
                *n += 1;
            }
        }
        self.max_ns = self.max_ns.max(ns);
    }
}

/// Errors that a running ECU lives through (it logs them and goes on).
fn passing(e: &BusError) -> bool {
    matches!(
        e,
        BusError::TxBufferFull { .. }
            | BusError::ErrorPassive { .. }
            | BusError::Restarted { .. }
            | BusError::ErrorFrame { .. }
    )
}

/// Serve `ecu` on `bus` until `stop` is set or the experiment is over.
/// Returns the first bus error that is not passing (the bus is gone).
pub fn run(bus: &mut dyn Bus, ecu: &mut SimEcu, opts: &RunOptions, stop: &AtomicBool) -> Result<RunSummary, BusError> {
    run_with_live(bus, ecu, opts, stop, None)
}

/// How often the plant's state is published to a [`LiveHub`] \[s of experiment time\].
pub const LIVE_PUBLISH_S: f64 = 0.005;

/// The plant's state as the live page shows it.
pub fn plant_view(ecu: &SimEcu) -> PlantView {
    let w = ecu.world().truth();
    let state = ecu.state();
    PlantView {
        t: w.t,
        cycle: ecu.truth().cycle.unwrap_or(0),
        q: [w.q[0], w.q[1]],
        qd: [w.qd[0], w.qd[1]],
        r: [w.r[0], w.r[1]],
        x_image: [w.x_i[0], w.x_i[1]],
        x_valid: w.in_view,
        f_e: [w.f_person[0], w.f_person[1]],
        tau: [w.tau_applied[0], w.tau_applied[1]],
        enabled: state == EcuStatusState::Enabled,
        faulted: matches!(
            state,
            EcuStatusState::Fault | EcuStatusState::Estop | EcuStatusState::QuickStop
        ),
        ecu_state: state.to_raw() as u8,
        ecu_fault: ecu.fault().to_raw() as u8,
    }
}

/// [`run`], publishing the plant's state to `live` every
/// [`LIVE_PUBLISH_S`] of experiment time (wait-free: the page's server can
/// never hold the physics up).
pub fn run_with_live(
    bus: &mut dyn Bus,
    ecu: &mut SimEcu,
    opts: &RunOptions,
    stop: &AtomicBool,
    live: Option<&LiveHub>,
) -> Result<RunSummary, BusError> {
    let mut summary = RunSummary::default();
    let mut published_at = f64::NEG_INFINITY;
    let mut published_latch = (ecu.state(), ecu.fault());
    let wait = match ecu.mode() {
        PhysicsClock::Lockstep => Duration::from_millis(20),
        PhysicsClock::Realtime => Duration::from_millis(1),
    };
    let mut end_at: Option<Instant> = None;
    let mut fatal: Option<BusError> = None;
    let mut warned_drop = false;
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        if end_at.is_some_and(|d| Instant::now() >= d) {
            summary.completed = true;
            break;
        }
        let asked = Instant::now();
        let received = match bus.recv(wait) {
            Ok(r) => r,
            Err(e) if passing(&e) => {
                summary.bus_warnings += 1;
                tracing::warn!("{}: {e}", bus.name());
                None
            }
            Err(e) => {
                if matches!(e, BusError::BusOff { .. }) {
                    // The state machine is told (a stop, Fault BusOff) before the
                    // simulated plant ends with the error.
                    ecu.on_bus_state(bus.now(), srx_ecu_core::BusState::Off, &mut |_| {});
                }
                return Err(e);
            }
        };
        let now = bus.now();
        if ecu.mode() == PhysicsClock::Realtime {
            // The bus stamps with wall time here: a frame's age on receipt is
            // the hand-off's delay (queue and wake-up); a receive that timed
            // out and came back late is a wake-up this thread did not get.
            match &received {
                Some(tf) => summary.handoff.record(now.0.saturating_sub(tf.t.0)),
                None => summary
                    .wake
                    .record((asked.elapsed().saturating_sub(wait)).as_nanos() as u64),
            }
        }
        let work_start = Instant::now();
        {
            let mut send = |f: srx_driver::frame::Frame| {
                if fatal.is_some() {
                    return;
                }
                match bus.send(&f) {
                    Ok(()) => summary.frames_out += 1,
                    Err(e) if passing(&e) => {
                        summary.send_drops += 1;
                        if !warned_drop {
                            tracing::warn!("dropping frames: {e}");
                            warned_drop = true;
                        }
                    }
                    Err(e) => fatal = Some(e),
                }
            };
            match received {
                Some(tf) => {
                    summary.frames_in += 1;
                    ecu.handle(&tf, &mut send);
                }
                // Only an empty queue lets the physics run on to `now`: a
                // thread that woke late must first handle the frames that
                // were sent in the meantime, at their own stamps, or its
                // watchdog fires on TorqueCmds still waiting in the queue.
                // Lockstep: nothing, unless Syncs stopped while the ECU
                // drives the arm (`SimEcu::poll`, `LOCKSTEP_STALL_S`).
                None => ecu.poll(now, &mut send),
            }
            ecu.read_inputs(&mut send);
        }
        if ecu.mode() == PhysicsClock::Realtime {
            summary.work.record(work_start.elapsed().as_nanos() as u64);
        }
        if let Some(e) = fatal.take() {
            return Err(e);
        }
        if let Some(hub) = live {
            // Every LIVE_PUBLISH_S of experiment time, and at once when the
            // ECU's state changes (a latch with no Sync after it: the page
            // still shows it).
            let t = ecu.world().time();
            let latch = (ecu.state(), ecu.fault());
            if t - published_at >= LIVE_PUBLISH_S || t < published_at || latch != published_latch {
                hub.publish_plant(&plant_view(ecu));
                published_at = t;
                published_latch = latch;
            }
        }
        if opts.exit_at_end && end_at.is_none() && ecu.finished() {
            tracing::info!(
                "experiment over at t = {:.3} s; answering for {:?} more",
                ecu.world().time(),
                opts.grace
            );
            end_at = Some(Instant::now() + opts.grace);
        }
    }
    summary.sim_time_s = ecu.world().time();
    Ok(summary)
}
