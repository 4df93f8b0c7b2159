//! Hand guiding with the handle's 3-position enabling switch (ISO 10218), in
//! closed loop: the period loop and the paper's law against the simulated ECU
//! on the in-process memory bus (lockstep, seed 1), experiment 1 (the person
//! pulls the arm into the camera's view, then the robot tracks).
//!
//! - With the switch held, a 20 N pull through the human-to-robot transition,
//!   still pulling for 0.5 s after entry, neither faults nor takes the tip
//!   past the collaborative 0.25 m/s; the robot tracks once the hand let go.
//!   (Before: a Contact fault 0-78 ms after entry, or TorqueOverLimit and
//!   0.69 m/s.)
//! - The model person of the shipped file (holds the switch while guiding,
//!   lets go 0.5 s after entry): no fault, the tip under 0.25 m/s after entry
//!   too. (Before: 0.288 m/s.)
//! - The same pull with the switch released: the contact check faults in the
//!   robot region as before.
//! - With the switch held, a push harder than the speed limiter brakes in the
//!   robot region: the TipSpeed fault, as in the human region.
//! - The switch pressed through (its panic position): a protective stop.

use crate::support::{HandRig, tip_speed};
use srx_arm::model::Vec2;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{CycleRecord, Outcome, RunResult};
use srx_controller::law::ActiveRegion;
use srx_controller::safety::{Fault, State};
use srx_controller::wire;
use srx_driver::bus::mem::MemEndpoint;
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::messages::{ForceSensor, ForceSensorHandleSwitch, PsdCamera, PsdCameraSpotValid};
use srx_sim_ecu::hand::HandInput;
use srx_testkit::{Experiment, frames};
use std::sync::Arc;
use std::time::Duration;

/// The collaborative tip-speed limit of the shipped files \[m/s\].
const LIMIT: f64 = 0.25;

/// The scripted hand takes hold from this cycle on: 0.5 s, after the arm is
/// enabled (Enable needs a force below 5 N) and the torque has ramped in.
const HOLD_FROM: u64 = 250;

/// What the scripted hand does.
#[derive(Clone, Copy, Debug)]
struct Pull {
    /// The force from [`HOLD_FROM`] on \[N\].
    force: [f64; 2],
    /// Whether the hand holds the enabling switch while it pulls.
    enabling: bool,
    /// Let go (force and switch) this many cycles after the spot entered the view.
    release_after_entry: u64,
    /// From entry on, push with this force instead \[N\].
    push_after_entry: Option<[f64; 2]>,
    /// Override the switch: send this position in every ForceSensor frame.
    switch_override: Option<ForceSensorHandleSwitch>,
}

/// The controller's endpoint: drives the remote hand every cycle by the
/// script, notes the cycle the camera first sees the spot.
struct HandBus {
    inner: MemEndpoint,
    hand: Arc<HandInput>,
    pull: Option<Pull>,
    cycle: u64,
    entry: Option<u64>,
}

impl Bus for HandBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if let Some(k) = frames::decode_sync(frame) {
            self.cycle = u64::from(k);
            if let Some(p) = self.pull
                && self.cycle >= HOLD_FROM
            {
                let released = self.entry.is_some_and(|e| self.cycle >= e + p.release_after_entry);
                if released {
                    self.hand.release(1);
                } else {
                    let f = match (self.entry, p.push_after_entry) {
                        (Some(_), Some(f)) => f,
                        _ => p.force,
                    };
                    self.hand.set_force(1, f);
                    self.hand.set_enabling(1, p.enabling);
                }
            }
        }
        self.inner.send(frame)
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        let Some(mut tf) = self.inner.recv(timeout)? else {
            return Ok(None);
        };
        if tf.frame.id == PsdCamera::ID
            && self.entry.is_none()
            && PsdCamera::from_frame(&tf.frame).is_ok_and(|m| m.spot_valid() == PsdCameraSpotValid::Seen)
        {
            self.entry = Some(self.cycle);
        }
        if let Some(sw) = self.pull.and_then(|p| p.switch_override)
            && tf.frame.id == ForceSensor::ID
            && let Ok(mut m) = ForceSensor::from_frame(&tf.frame)
        {
            m.set_handle_switch(sw).expect("a named switch position");
            tf.frame = m.sealed(self.cycle).to_frame();
        }
        Ok(Some(tf))
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn now(&self) -> Timestamp {
        self.inner.now()
    }
}

struct Run {
    result: RunResult,
    states: Vec<CycleRecord>,
    cfg: ControllerConfig,
    /// The cycle the camera first saw the spot.
    entry: Option<u64>,
}

/// Experiment 1 as shipped (with `edit` applied) for `seconds`, the scripted
/// hand in place of the model person if `pull` is given.
fn run(name: &str, edit: &[(&str, &str)], seconds: f64, pull: Option<Pull>) -> Run {
    let mut text = Experiment::VisualTracking.text();
    for (from, to) in edit {
        assert_eq!(text.matches(from).count(), 1, "{from}");
        text = text.replace(from, to);
    }
    let (result, states, cfg, ctl) = HandRig::new(name, &text, seconds).run(pull.is_some(), |inner, hand| HandBus {
        inner,
        hand,
        pull,
        cycle: 0,
        entry: None,
    });
    Run {
        result,
        states,
        cfg,
        entry: ctl.entry,
    }
}

/// Peak tip speed and cycles above the limit, while enabled, from `from` on.
fn speeds_from(r: &Run, from: u64) -> (f64, usize) {
    let v: Vec<f64> = r
        .states
        .iter()
        .filter(|s| s.state == State::Enabled && s.cycle >= from)
        .map(|s| tip_speed(&r.cfg, s))
        .collect();
    (
        v.iter().copied().fold(0.0, f64::max),
        v.iter().filter(|&&x| x > LIMIT).count(),
    )
}

/// Pulls the spot up into the view at 20 N.
const UP_20N: [f64; 2] = [0.0, 20.0];

#[test]
fn a_20n_pull_through_the_transition_with_the_switch_held_neither_faults_nor_speeds() {
    // Held on, still pulling 20 N, for 0.5 s (250 cycles) after entry; then let go.
    let pull = Pull {
        force: UP_20N,
        enabling: true,
        release_after_entry: 250,
        push_after_entry: None,
        switch_override: None,
    };
    let r = run("hold-20n", &[], 4.0, Some(pull));
    assert_eq!(r.result.outcome, Outcome::Completed, "{:?}", r.result.outcome);
    let entry = r.entry.expect("the pull brings the spot into the view");
    let (all, above) = speeds_from(&r, 0);
    let (after, _) = speeds_from(&r, entry);
    eprintln!(
        "hold-20n: entry at cycle {entry}, peak tip speed {all:.4} m/s ({after:.4} after entry), {above} cycles above {LIMIT}"
    );
    assert!(all <= LIMIT, "peak {all} m/s");
    assert_eq!(above, 0);
    // It was the robot region with the hand on for those 0.5 s, and a real pull.
    let held_in_robot = r
        .states
        .iter()
        .filter(|s| s.cycle >= entry && s.cycle < entry + 250 && s.output.diag.region == ActiveRegion::Robot)
        .filter(|s| s.inputs.handle.enabling() && s.inputs.force[1] > 15.0)
        .count();
    assert!(held_in_robot > 200, "{held_in_robot} cycles held in the robot region");
    // The robot yields to the holding hand: no region force while it holds
    // (after the 50 ms yield), and it tracks once the hand has let go.
    let yielded = r
        .states
        .iter()
        .filter(|s| s.cycle >= entry + 30 && s.cycle < entry + 250)
        .all(|s| s.output.diag.tau_terms.region == [0.0, 0.0]);
    assert!(yielded, "the region term pushed against the holding hand");
    let last = r.states.last().expect("states");
    let e = Vec2::new(
        last.output.diag.x[0] - last.output.diag.x_d[0],
        last.output.diag.x[1] - last.output.diag.x_d[1],
    );
    assert_eq!(last.output.diag.region, ActiveRegion::Robot);
    assert!(e.norm() < 0.3, "tracking error {} V at the end", e.norm());
}

#[test]
fn the_model_person_holding_on_after_entry_keeps_the_tip_under_the_limit() {
    // The shipped person: holds the switch while guiding, lets go 0.5 s after entry.
    let r = run("model-person", &[], 5.0, None);
    assert_eq!(r.result.outcome, Outcome::Completed, "{:?}", r.result.outcome);
    let entry = r.entry.expect("the person brings the spot into the view");
    let held = r.states.iter().filter(|s| s.inputs.handle.enabling()).count();
    assert!(
        held > 100,
        "the model person holds the switch while guiding ({held} cycles)"
    );
    let (after, above) = speeds_from(&r, entry);
    eprintln!(
        "model-person: entry at cycle {entry}, peak tip speed after entry {after:.4} m/s, {above} cycles above {LIMIT}"
    );
    assert!(after < LIMIT, "peak after entry {after} m/s");
    assert_eq!(above, 0);
}

#[test]
fn the_same_pull_with_the_switch_released_is_a_contact_in_the_robot_region() {
    // 25 N, above experiment 1's 20 N contact limit, without the switch.
    let pull = Pull {
        force: [0.0, 25.0],
        enabling: false,
        release_after_entry: 250,
        push_after_entry: None,
        switch_override: None,
    };
    let r = run("no-switch", &[], 3.0, Some(pull));
    let Outcome::Faulted(fault) = r.result.outcome else {
        panic!("{:?}", r.result.outcome)
    };
    assert!(matches!(fault, Fault::Contact { limit: 20.0, .. }), "{fault}");
    let (fc, entry) = (r.result.fault_cycle.expect("a fault cycle"), r.entry.expect("entry"));
    assert!(fc >= entry && fc < entry + 20, "fault at {fc}, entry at {entry}");
}

#[test]
fn with_the_switch_held_a_push_harder_than_the_limiter_is_the_tip_speed_fault_in_the_robot_region() {
    // 20 N into the view, then 60 N (more than the limiter's 50 N at the
    // limit) from entry on, the switch held throughout.
    let pull = Pull {
        force: UP_20N,
        enabling: true,
        release_after_entry: 10_000,
        push_after_entry: Some([0.0, 60.0]),
        switch_override: None,
    };
    let r = run(
        "push-60n",
        &[("force_max_n = 25.0", "force_max_n = 60.0")],
        3.0,
        Some(pull),
    );
    let Outcome::Faulted(fault) = r.result.outcome else {
        panic!("{:?}", r.result.outcome)
    };
    assert!(matches!(fault, Fault::TipSpeed { .. }), "{fault}");
    let fc = r.result.fault_cycle.expect("a fault cycle");
    let at = r.states.iter().find(|s| s.cycle == fc).expect("the fault's cycle");
    assert_eq!(at.output.diag.region, ActiveRegion::Robot);
    assert!(at.inputs.handle.enabling());
    let l = r.cfg.safety_limits();
    let (peak, _) = speeds_from(&r, 0);
    assert!(peak <= l.tip_speed_max + l.tip_speed_tolerance, "{peak}");
}

#[test]
fn the_switch_pressed_through_is_a_protective_stop() {
    let pull = Pull {
        force: [0.0, 1.0],
        enabling: true,
        release_after_entry: 10_000,
        push_after_entry: None,
        switch_override: Some(ForceSensorHandleSwitch::PressedThrough),
    };
    let r = run("pressed-through", &[], 1.0, Some(pull));
    assert_eq!(r.result.outcome, Outcome::Faulted(Fault::HandlePressedThrough));
    let f = Fault::HandlePressedThrough;
    assert!(f.to_string().contains("pressed through"), "{f}");
    assert_eq!(f.reaction().command(), wire::Command::QuickStop);
}
