//! The controller's collaborative limits and sensor diagnostics in closed
//! loop: the period loop and the paper's law against the real simulated ECU
//! on the in-process memory bus (lockstep, seed 1), the person's hand played
//! through the browser-person API ([`RemoteHand`]) and the bus between them
//! tampered with where a test says so.
//!
//! - A person pushing hard in the human region: the tip speed stays within
//!   `[controller.safety] tip_speed_max_m_s` (plus its tolerance), or the run
//!   stops with `Fault::TipSpeed`. (Before the limiter a 25 N push took the
//!   tip to 0.86 m/s.)
//! - A hand on the tip while the robot drives in the robot region: `Fault::Contact`.
//! - JointState missing 2 of every 3 cycles: `Fault::MissingFrameRate`.
//!   (Before: 28 s without a fault.)
//! - JointState frozen, re-sealed with a valid CRC and alive counter, while
//!   the arm moves: `Fault::EncoderFrozen`. (Before: 24 s without a fault.)
//! - The torque sent changes by at most the slew limit per cycle, at Enable
//!   and where the spot enters the view too. (Before: 6.3 N m within 2 ms.)

use crate::support::{HandRig, tip_speed};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{CycleRecord, Outcome, RunResult};
use srx_controller::law::ActiveRegion;
use srx_controller::safety::{Fault, State};
use srx_controller::wire::{self, SensorId};
use srx_driver::bus::mem::MemEndpoint;
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_sim_ecu::hand::HandInput;
use srx_testkit::{Experiment, frames};
use std::sync::Arc;
use std::time::Duration;

/// What the controller's side of the bus does to the frames it receives.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Tamper {
    None,
    /// From this cycle on, drop JointState in 2 of every 3 cycles.
    DropJointState {
        from: u64,
    },
    /// From this cycle on, replace JointState by the last one before it,
    /// sealed afresh for each cycle (valid CRC and alive counter).
    FreezeJointState {
        from: u64,
    },
}

/// The controller's endpoint: pushes with the hand from a cycle on (the
/// hand's input is refreshed every cycle, so it never goes stale), and
/// tampers with what arrives.
struct CtlBus {
    inner: MemEndpoint,
    hand: Arc<HandInput>,
    push: Option<(u64, [f64; 2])>,
    tamper: Tamper,
    cycle: u64,
    frozen: Option<[f64; 2]>,
    /// The true angles of the frames replaced, the last one.
    true_q: Option<[f64; 2]>,
}

impl Bus for CtlBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if let Some(k) = frames::decode_sync(frame) {
            self.cycle = u64::from(k);
            if let Some((from, f)) = self.push
                && self.cycle >= from
            {
                self.hand.set_force(1, f);
            }
        }
        self.inner.send(frame)
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        loop {
            let Some(mut tf) = self.inner.recv(timeout)? else {
                return Ok(None);
            };
            if tf.frame.id != wire::JOINT_STATE_ID {
                return Ok(Some(tf));
            }
            let k = self.cycle;
            let q = joint_state_q(&tf.frame);
            match self.tamper {
                Tamper::DropJointState { from } if k >= from && k % 3 != 0 => continue,
                Tamper::FreezeJointState { from } => {
                    if k < from {
                        self.frozen = Some(q);
                    } else if let Some(frozen) = self.frozen {
                        self.true_q = Some(q);
                        // The angles frozen, the torque echo (TauEcho1) live.
                        let echo = srx_driver::messages::JointState::from_frame(&tf.frame)
                            .expect("a JointState")
                            .tau_echo1();
                        tf.frame = frames::joint_state_echo(k, frozen, echo).expect("values that came in a JointState");
                    }
                }
                _ => {}
            }
            return Ok(Some(tf));
        }
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn now(&self) -> Timestamp {
        self.inner.now()
    }
}

fn joint_state_q(f: &Frame) -> [f64; 2] {
    let m = srx_driver::messages::JointState::from_frame(f).expect("a JointState");
    [m.q1(), m.q2()]
}

struct Run {
    result: RunResult,
    states: Vec<CycleRecord>,
    cfg: ControllerConfig,
    /// The true q behind the last frozen JointState.
    true_q: Option<[f64; 2]>,
    frozen: Option<[f64; 2]>,
}

/// Runs the experiment `text` (a shipped file, changed as the test says) for
/// `seconds`, the hand pushing with `push` (from a cycle on) in place of the
/// model person if given.
fn run(name: &str, text: &str, seconds: f64, push: Option<(u64, [f64; 2])>, tamper: Tamper) -> Run {
    let (result, states, cfg, ctl) = HandRig::new(name, text, seconds).run(push.is_some(), |inner, hand| CtlBus {
        inner,
        hand,
        push,
        tamper,
        cycle: 0,
        frozen: None,
        true_q: None,
    });
    Run {
        result,
        states,
        cfg,
        true_q: ctl.true_q,
        frozen: ctl.frozen,
    }
}

/// The shipped setpoint experiment, starting at rest at r_d = (-0.4, 0.2) m,
/// the centre of the 0.1 m circle (the human region), with `edit` applied.
fn setpoint_at_rd(edit: &[(&str, &str)]) -> String {
    let mut text = Experiment::Setpoint.text();
    // r_d by inverse kinematics (l1 0.35 m, l2 0.25 m, elbow positive).
    let start = "q0_rad = [1.7123, 1.8255]";
    assert_eq!(text.matches(start).count(), 1);
    text = text.replace(start, "q0_rad = [2.0872, 1.4850]");
    for (from, to) in edit {
        assert_eq!(text.matches(from).count(), 1, "{from}");
        text = text.replace(from, to);
    }
    text
}

/// The largest tip speed in the human region while the torque was applied.
fn human_region_max_speed(r: &Run) -> f64 {
    r.states
        .iter()
        .filter(|s| s.state == State::Enabled && s.output.diag.region != ActiveRegion::Robot)
        .map(|s| tip_speed(&r.cfg, s))
        .fold(0.0, f64::max)
}

/// Eight directions, 25 N (the shipped person's `force_max_n`).
const PUSHES: [[f64; 2]; 8] = [
    [25.0, 0.0],
    [-25.0, 0.0],
    [0.0, 25.0],
    [0.0, -25.0],
    [17.7, 17.7],
    [-17.7, 17.7],
    [17.7, -17.7],
    [-17.7, -17.7],
];

#[test]
fn a_hard_push_in_the_human_region_keeps_the_tip_within_the_speed_limit() {
    let text = setpoint_at_rd(&[]);
    let mut fastest = 0.0f64;
    for (i, f) in PUSHES.into_iter().enumerate() {
        // Enabled from cycle 2; the push starts at 0.5 s and goes on until the
        // arm leaves the circle, where the hand is a contact in the robot region.
        let r = run(&format!("push-{i}"), &text, 2.0, Some((250, f)), Tamper::None);
        let l = r.cfg.safety_limits();
        let v = human_region_max_speed(&r);
        assert!(
            v <= l.tip_speed_max,
            "push {f:?} N: {v} m/s in the human region, limit {}",
            l.tip_speed_max
        );
        // It did push the arm out of the circle: the hand on the tip there is a contact.
        let Outcome::Faulted(fault) = r.result.outcome else {
            panic!("push {f:?}: {:?}", r.result.outcome)
        };
        assert!(matches!(fault, Fault::Contact { .. }), "push {f:?}: {fault}");
        fastest = fastest.max(v);
    }
    // The limiter, not a weak push, kept it there (without it: 0.86 m/s).
    assert!(fastest > 0.2, "{fastest}");
}

#[test]
fn a_push_harder_than_the_limiter_brakes_stops_the_run_with_the_tip_speed_fault() {
    // 60 N: more than the limiter's 50 N at the limit (200 N s/m * 0.25 m/s).
    let text = setpoint_at_rd(&[("force_max_n = 25.0", "force_max_n = 60.0")]);
    let r = run("push-hard", &text, 2.0, Some((250, [0.0, 60.0])), Tamper::None);
    let Outcome::Faulted(fault) = r.result.outcome else {
        panic!("{:?}", r.result.outcome)
    };
    assert!(matches!(fault, Fault::TipSpeed { .. }), "{fault}");
    assert!(
        fault.to_string().contains("controller.safety.tip_speed_max_m_s = 0.25"),
        "{fault}"
    );
    let l = r.cfg.safety_limits();
    let v = human_region_max_speed(&r);
    assert!(v <= l.tip_speed_max + l.tip_speed_tolerance, "{v}");
    // From the fault on, no torque is applied.
    let fc = r.result.fault_cycle.expect("a fault cycle");
    assert!(
        r.states
            .iter()
            .filter(|s| s.cycle >= fc)
            .all(|s| s.tau_applied.is_none())
    );
}

#[test]
fn a_hand_on_the_tip_while_the_robot_drives_in_the_robot_region_is_a_contact_fault() {
    // The shipped start, 3 cm outside the circle: the robot drives in. A 25 N
    // hand from 0.3 s on (above the 10 N contact limit; the person of this file takes
    // over only at the circle).
    let text = Experiment::Setpoint.text();
    let r = run("contact", &text, 1.0, Some((150, [25.0, 0.0])), Tamper::None);
    let Outcome::Faulted(fault) = r.result.outcome else {
        panic!("{:?}", r.result.outcome)
    };
    assert!(matches!(fault, Fault::Contact { limit: 10.0, .. }), "{fault}");
    let fc = r.result.fault_cycle.unwrap();
    assert!(r.states[fc as usize].output.diag.region == ActiveRegion::Robot);
    // Within a few cycles of the hand's force rising above the limit.
    assert!((150..170).contains(&fc), "{fc}");
}

#[test]
fn joint_state_missing_two_of_every_three_cycles_faults_by_the_missing_frame_rate() {
    // Regression: never three missing in a row, so it ran 28 s without a fault.
    let text = Experiment::Setpoint.text();
    let r = run("drop-2-of-3", &text, 4.0, None, Tamper::DropJointState { from: 500 });
    let Outcome::Faulted(fault) = r.result.outcome else {
        panic!("{:?}", r.result.outcome)
    };
    assert_eq!(
        fault,
        Fault::MissingFrameRate {
            id: SensorId::JointState,
            missing: 11,
            window: 100
        },
        "{fault}"
    );
    let fc = r.result.fault_cycle.unwrap();
    assert!((500..520).contains(&fc), "{fc}");
}

#[test]
fn a_frozen_joint_state_with_a_valid_crc_and_counter_faults_while_the_arm_moves() {
    // Regression: frozen from 1.2 s on (the person guides the arm into the
    // circle then), it ran 24 s without a fault while the true q drifted 0.43 rad.
    let text = Experiment::Setpoint.text();
    let r = run("freeze", &text, 4.0, None, Tamper::FreezeJointState { from: 600 });
    let Outcome::Faulted(fault) = r.result.outcome else {
        panic!("{:?}", r.result.outcome)
    };
    assert!(
        matches!(
            fault,
            Fault::EncoderFrozen {
                signal: "Q1" | "Q2",
                ..
            }
        ),
        "{fault}"
    );
    let fc = r.result.fault_cycle.unwrap();
    // Caught within 0.2 s, before the true angle moved 0.02 rad from the frozen one.
    assert!((600..700).contains(&fc), "{fc}");
    let (frozen, truth) = (r.frozen.unwrap(), r.true_q.unwrap());
    let drift = (truth[0] - frozen[0]).abs().max((truth[1] - frozen[1]).abs());
    assert!(drift > 0.0 && drift < 0.02, "{drift}");
}

#[test]
fn the_torque_sent_changes_by_at_most_the_slew_limit_per_cycle() {
    // Setpoint: the law asks for 6.4 N m at once when the arm is enabled.
    // Visual tracking: its torque stepped by 6.3 N m within 2 ms where the
    // spot entered the view (1.45 s) before the hand-over; the PSD noise
    // moves it by a few N m.
    for (e, seconds) in [(Experiment::Setpoint, 1.0), (Experiment::VisualTracking, 2.5)] {
        let r = run(e.file_name(), &e.text(), seconds, None, Tamper::None);
        assert_eq!(r.result.outcome, Outcome::Completed, "{}", e.file_name());
        let slew = r.cfg.safety_limits().torque_slew_max;
        let mut last = [0.0; 2];
        let mut largest = [0.0f64; 2];
        // Cycles where the law asked for a larger step than the limit.
        let mut limited = 0;
        for s in &r.states {
            let tau = s.tau_applied.unwrap_or([0.0; 2]);
            for j in 0..2 {
                largest[j] = largest[j].max((tau[j] - last[j]).abs());
                if s.tau_applied.is_some() && (s.output.tau[j] - last[j]).abs() > slew[j] {
                    limited += 1;
                }
            }
            last = tau;
        }
        for j in 0..2 {
            assert!(
                largest[j] <= slew[j] + 1e-9,
                "{}: joint {} stepped {} N m in one cycle, slew limit {} N m",
                e.file_name(),
                j + 1,
                largest[j],
                slew[j]
            );
        }
        // The limit did act (at Enable in experiment 2; in experiment 1 the
        // step where the spot entered the view is gone: the model person
        // holds the handle's enabling switch there and the robot's drive
        // blends in smoothly after it lets go, law/handover.rs).
        if e == Experiment::Setpoint {
            assert!(limited > 0, "{}", e.file_name());
        }
    }
}
