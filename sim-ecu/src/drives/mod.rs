//! Emulated commodity joint drives on the simulated arm: the same plant,
//! person and sensors ([`World`]) behind the drives' own protocols, so the
//! controller's joint backends (`srx_controller::backend`) can be run and
//! conformance-checked without hardware.
//!
//! - [`odrive`]: two ODrive drives, CANSimple firmware 0.6.
//! - [`mit`]: two MIT-mode motors (CubeMars AK series).
//!
//! [`EmulatedArm`] is what the I/O shell ([`run`]) drives: one received
//! frame in, the answers out. [`emulation`] builds the arm the experiment
//! file's `[arm] joints` names (`None` for `"srx-ecu"`: that is
//! [`crate::SimEcu`]). Both keep their time with a [`SyncClock`]: lockstep
//! by default (the physics advances one period per Sync), or paced by the
//! wall clock ([`EmulatedArm::pace_by_wall_clock`]: at each Sync the
//! physics catches up with the Sync's bus stamp, so that a controller
//! running `--clock realtime` drives an arm that moves in wall time).

pub mod mit;
pub mod odrive;

use crate::config::SimConfig;
use crate::run::RunSummary;
use crate::world::World;
use srx_arm::experiment::joints::JointsKind;
use srx_arm::model::Vec2;
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// An arm of emulated drives on the bus, as a pure state machine.
pub trait EmulatedArm: Send {
    /// Handle one received frame; `out` sends the answers.
    fn handle(&mut self, frame: &TimedFrame, out: &mut dyn FnMut(Frame));
    /// Whether the experiment's duration has passed since the first Sync.
    fn finished(&self) -> bool;
    /// The simulated world.
    fn world(&self) -> &World;
    /// The simulated world, mutably (a browser person's hand).
    fn world_mut(&mut self) -> &mut World;
    /// The joint torque the drives apply now \[N m\].
    fn joint_torque(&self) -> Vec2;
    /// From now on, the physics follows the Syncs' bus stamps (wall time on
    /// a real bus), not their count ([`SyncClock::pace_by_wall_clock`]).
    fn pace_by_wall_clock(&mut self);
}

/// The emulations' time, set by the Sync: which internal step of the
/// physics Sync(k) brings, and whether the experiment is over.
///
/// Lockstep (the default): Sync(k) means t = (k - k0) T, k0 the first
/// Sync's cycle, whatever the wall clock says: deterministic. Paced by the
/// wall clock: Sync(k) means t = its bus stamp minus the first Sync's, so a
/// late Sync finds the arm where the real one would be (the physics
/// catches up), and a lost one loses no time.
#[derive(Clone, Copy, Debug)]
pub struct SyncClock {
    period_s: f64,
    step_s: f64,
    steps_per_period: u64,
    duration_s: f64,
    wall: bool,
    /// The first Sync's cycle and bus stamp.
    first: Option<(u64, Timestamp)>,
    cycle: Option<u64>,
}

impl SyncClock {
    /// The clock of `cfg`'s experiment (its rate, internal step, duration), lockstep.
    pub fn new(cfg: &SimConfig) -> SyncClock {
        let period_s = cfg.period_s();
        let step_s = cfg.internal_step_s();
        SyncClock {
            period_s,
            step_s,
            steps_per_period: ((period_s / step_s).round() as u64).max(1),
            duration_s: cfg.experiment.duration_s,
            wall: false,
            first: None,
            cycle: None,
        }
    }

    /// Follow the Syncs' bus stamps from now on.
    pub fn pace_by_wall_clock(&mut self) {
        self.wall = true;
    }

    /// Whether the Syncs' stamps set the time.
    pub fn paced_by_wall_clock(&self) -> bool {
        self.wall
    }

    /// `Sync(k)`, stamped `t` on the bus: the internal step the physics
    /// must reach now, or `None` for a Sync that is not newer than the last
    /// (a repeat, an older cycle: ignored).
    pub fn on_sync(&mut self, k: u64, t: Timestamp) -> Option<u64> {
        let (k0, t0) = *self.first.get_or_insert((k, t));
        if k < k0 || self.cycle.is_some_and(|c| k <= c) {
            return None;
        }
        self.cycle = Some(k);
        Some(if self.wall {
            let elapsed_s = t.0.saturating_sub(t0.0) as f64 * 1e-9;
            (elapsed_s / self.step_s + 1e-6).floor() as u64
        } else {
            (k - k0) * self.steps_per_period
        })
    }

    /// The last Sync's cycle (`None` before the first).
    pub fn cycle(&self) -> Option<u64> {
        self.cycle
    }

    /// The loop's period \[s\].
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Internal steps per period.
    pub fn steps_per_period(&self) -> u64 {
        self.steps_per_period
    }

    /// Whether the experiment's duration has passed, with the physics at `time_s`.
    pub fn finished(&self, time_s: f64) -> bool {
        self.cycle.is_some() && time_s >= self.duration_s - 0.5 * self.period_s
    }
}

/// The emulated arm `cfg`'s `[arm] joints` names, noise seeded with
/// `seed`; `None` for the SRX-4CH's ECU ([`crate::SimEcu`]) and for a
/// backend this build does not emulate.
pub fn emulation(cfg: &SimConfig, seed: u64) -> Option<Box<dyn EmulatedArm>> {
    match cfg.arm.joints {
        JointsKind::SrxEcu => None,
        JointsKind::Odrive => Some(Box::new(odrive::OdriveArm::new(cfg, seed))),
        JointsKind::Mit => Some(Box::new(mit::MitArm::new(cfg, seed))),
    }
}

/// Serve `arm` on `bus` until `stop` is set, or `grace` (wall time) after
/// the experiment is over. Returns the first bus error that is not a
/// passing one (a full transmit queue is counted and survived).
pub fn run(
    bus: &mut dyn Bus,
    arm: &mut dyn EmulatedArm,
    grace: Duration,
    stop: &AtomicBool,
) -> Result<RunSummary, BusError> {
    let mut summary = RunSummary::default();
    let mut end_at: Option<Instant> = None;
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        if end_at.is_some_and(|d| Instant::now() >= d) {
            summary.completed = true;
            break;
        }
        let received = match bus.recv(Duration::from_millis(20)) {
            Ok(r) => r,
            Err(e @ (BusError::ErrorFrame { .. } | BusError::ErrorPassive { .. } | BusError::Restarted { .. })) => {
                summary.bus_warnings += 1;
                tracing::warn!("{}: {e}", bus.name());
                None
            }
            Err(e) => return Err(e),
        };
        if let Some(tf) = received {
            summary.frames_in += 1;
            let mut fatal = None;
            let mut send = |f: Frame| {
                if fatal.is_some() {
                    return;
                }
                match bus.send(&f) {
                    Ok(()) => summary.frames_out += 1,
                    Err(BusError::TxBufferFull { .. }) => summary.send_drops += 1,
                    Err(e) => fatal = Some(e),
                }
            };
            arm.handle(&tf, &mut send);
            if let Some(e) = fatal {
                return Err(e);
            }
        }
        if end_at.is_none() && arm.finished() {
            end_at = Some(Instant::now() + grace);
        }
    }
    summary.sim_time_s = arm.world().time();
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_arm::experiment::ExperimentSection;

    fn clock() -> SyncClock {
        SyncClock::new(&SimConfig::with_experiment(ExperimentSection {
            name: "clock".into(),
            description: String::new(),
            duration_s: 1.0,
            rate_hz: 500.0,
        }))
    }

    #[test]
    fn lockstep_counts_syncs_and_ignores_their_stamps_and_repeats() {
        let mut c = clock();
        let n = c.steps_per_period();
        assert_eq!(c.on_sync(10, Timestamp(5_000_000_000)), Some(0));
        assert_eq!(c.on_sync(12, Timestamp(5_000_000_001)), Some(2 * n));
        assert_eq!(c.on_sync(12, Timestamp(9_000_000_000)), None);
        assert_eq!(c.on_sync(11, Timestamp(9_000_000_000)), None);
        assert_eq!(c.cycle(), Some(12));
    }

    #[test]
    fn paced_by_the_wall_clock_a_late_sync_finds_the_physics_caught_up() {
        let mut c = clock();
        c.pace_by_wall_clock();
        let n = c.steps_per_period();
        assert_eq!(c.on_sync(0, Timestamp(1_000_000_000)), Some(0));
        // Sync(1) 2 ms on: one period; Sync(2) 10 ms after the first: five.
        assert_eq!(c.on_sync(1, Timestamp(1_002_000_000)), Some(n));
        assert_eq!(c.on_sync(2, Timestamp(1_010_000_000)), Some(5 * n));
        assert!(!c.finished(0.5) && c.finished(1.0));
    }
}
