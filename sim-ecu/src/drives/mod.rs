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
//! [`crate::SimEcu`]). The emulations keep lockstep time: the physics
//! advances one period per Sync.

pub mod mit;
pub mod odrive;

use crate::config::SimConfig;
use crate::run::RunSummary;
use crate::world::World;
use srx_arm::experiment::joints::JointsKind;
use srx_arm::model::Vec2;
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, TimedFrame};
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
