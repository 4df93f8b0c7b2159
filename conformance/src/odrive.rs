//! `--backend odrive`: the steps of the suite that apply to two ODrive
//! drives on CANSimple (firmware 0.6), checked as the joint backend
//! (`srx_controller::backend::odrive`) relies on them: the cyclic rates,
//! enabling (TORQUE_CONTROL, PASSTHROUGH, CLOSED_LOOP_CONTROL through the
//! Heartbeat), torque off (IDLE), the drive's watchdog, the E-stop, and the
//! error reporting and clearing.
//!
//! The suite is the only bus master: it sends the Sync each period (the
//! clock of the force sensor and the PSD camera, and of the emulated
//! drives' physics) and, while a step feeds the drives, `Set_Input_Torque`
//! of 0 N m to each: the only torque it ever commands.

use crate::report::{Report, StepReport, SuiteStats, Verdict};
use srx_driver::bus::Bus;
use srx_driver::frame::Frame;
use srx_driver::messages::Sync;
use srx_drives::odrive::{
    AxisError, AxisState, ControlMode, Heartbeat, InputMode, Message, OdriveError, decode, encode, split_id,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// What the suite needs to know of the drives (`[arm]` of the experiment file).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdriveOptions {
    /// The two drives' node ids (joint 1, joint 2).
    pub nodes: [u8; 2],
    /// The loop rate the Sync goes at \[Hz\].
    pub rate_hz: f64,
    /// The drives' Heartbeat period \[ms\].
    pub heartbeat_ms: u32,
    /// Get_Encoder_Estimates period \[ms\].
    pub encoder_ms: u32,
    /// Get_Torques period \[ms\].
    pub torques_ms: u32,
    /// The drives' watchdog timeout \[s\].
    pub watchdog_timeout_s: f64,
}

impl Default for OdriveOptions {
    /// The shipped `experiments/odrive/*.toml`'s.
    fn default() -> Self {
        OdriveOptions {
            nodes: [8, 9],
            rate_hz: 500.0,
            heartbeat_ms: 100,
            encoder_ms: 2,
            torques_ms: 2,
            watchdog_timeout_s: 0.1,
        }
    }
}

/// The steps, in order: (name, title, the vendor document section it checks).
pub const ODRIVE_STEPS: [(&str, &str, &str); 6] = [
    (
        "cyclic-rates",
        "Heartbeat, Get_Encoder_Estimates and Get_Torques come at their configured rates",
        "ODrive docs, CAN Protocol > Cyclic messages",
    ),
    (
        "enable",
        "Set_Controller_Mode (TORQUE_CONTROL, PASSTHROUGH) and Set_Axis_State CLOSED_LOOP_CONTROL arm both drives",
        "ODrive docs, CAN Bus Guide; Commands > State machine",
    ),
    (
        "torque-off",
        "Set_Axis_State IDLE disarms both drives; Torque_Estimate 0",
        "ODrive docs, Commands > State machine",
    ),
    (
        "watchdog",
        "without messages for the watchdog timeout an armed drive disarms with WATCHDOG_TIMER_EXPIRED",
        "ODrive docs, Commands > Watchdog timer",
    ),
    (
        "error-clearing",
        "Clear_Errors clears the error word of the Heartbeat",
        "ODrive docs, CAN Protocol > Messages (Clear_Errors); API reference ODriveError",
    ),
    (
        "estop",
        "Estop disarms an armed drive with ESTOP_REQUESTED",
        "ODrive docs, CAN Protocol > Messages (Estop)",
    ),
];

struct Master<'a> {
    bus: &'a mut dyn Bus,
    opts: OdriveOptions,
    stop: &'a AtomicBool,
    k: u64,
    heartbeat: [Option<Heartbeat>; 2],
    torque_estimate: [f32; 2],
    /// Frames per node: heartbeat, encoder, torques.
    counts: [[u32; 3]; 2],
    stats: SuiteStats,
    stray: Option<u32>,
}

impl Master<'_> {
    fn period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.opts.rate_hz)
    }

    fn send(&mut self, f: &Frame) {
        if self.bus.send(f).is_err() {
            self.stats.send_drops += 1;
        }
    }

    fn both(&mut self, m: Message) {
        for n in self.opts.nodes {
            self.send(&encode(n, &m));
        }
    }

    /// One period: Sync, the feed (`Set_Input_Torque` 0 N m) if `feed`,
    /// and what the drives say until the period ends.
    fn cycle(&mut self, feed: bool) -> bool {
        if self.stop.load(Ordering::Relaxed) {
            return false;
        }
        let end = Instant::now() + self.period();
        let mut s = Sync::zeroed();
        let _ = s.set_cycle_raw(self.k & 0xFFFF_FFFF);
        self.send(&s.to_frame());
        self.k += 1;
        self.stats.cycles += 1;
        if feed {
            self.both(Message::SetInputTorque(0.0));
        }
        loop {
            let now = Instant::now();
            if now >= end {
                return true;
            }
            match self.bus.recv(end - now) {
                Ok(Some(tf)) => self.seen(&tf.frame),
                Ok(None) => return true,
                Err(_) => {
                    self.stats.bus_warnings += 1;
                    return true;
                }
            }
        }
    }

    fn seen(&mut self, f: &Frame) {
        let (node, _) = split_id(f.id);
        let Some(j) = self.opts.nodes.iter().position(|&n| n == node) else {
            if f.id > 0x0FF && f.id != 0x300 && self.stray.is_none() {
                self.stray = Some(f.id);
            }
            return;
        };
        match decode(f) {
            Ok((_, Message::Heartbeat(h))) => {
                self.heartbeat[j] = Some(h);
                self.counts[j][0] += 1;
                self.stats.statuses += 1;
            }
            Ok((_, Message::EncoderEstimates { .. })) => self.counts[j][1] += 1,
            Ok((_, Message::Torques { estimate_nm, .. })) => {
                self.torque_estimate[j] = estimate_nm;
                self.counts[j][2] += 1;
            }
            _ => {}
        }
    }

    /// Cycle (feeding or not) until `done` holds for both drives' Heartbeats
    /// or `within_s` passed; the Heartbeats last seen.
    fn until(
        &mut self,
        feed: bool,
        within_s: f64,
        done: impl Fn(&Heartbeat) -> bool,
    ) -> (bool, [Option<Heartbeat>; 2]) {
        let cycles = (within_s * self.opts.rate_hz).ceil() as u64;
        // Heartbeats from before the command do not count.
        self.heartbeat = [None; 2];
        for _ in 0..cycles {
            if !self.cycle(feed) {
                break;
            }
            if self.heartbeat.iter().all(|h| h.is_some_and(|h| done(&h))) {
                return (true, self.heartbeat);
            }
        }
        (false, self.heartbeat)
    }

    fn heartbeat_s(&self) -> f64 {
        f64::from(self.opts.heartbeat_ms) / 1000.0
    }

    fn enable(&mut self) {
        self.both(Message::SetInputTorque(0.0));
        self.both(Message::SetControllerMode {
            control: ControlMode::Torque,
            input: InputMode::Passthrough,
        });
        self.both(Message::SetAxisState(AxisState::ClosedLoopControl));
    }
}

fn seen(hb: &[Option<Heartbeat>; 2], nodes: [u8; 2]) -> String {
    hb.iter()
        .zip(nodes)
        .map(|(h, n)| match h {
            Some(h) => format!("node {n}: {} {}", h.axis_state.name(), h.axis_error),
            None => format!("node {n}: no Heartbeat"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Run the ODrive steps (`only`: these names; empty: all) and report.
pub fn run_odrive(bus: &mut dyn Bus, opts: &OdriveOptions, only: &[String], stop: &AtomicBool) -> Report {
    let name = bus.name().to_string();
    let mut m = Master {
        bus,
        opts: *opts,
        stop,
        k: 0,
        heartbeat: [None; 2],
        torque_estimate: [0.0; 2],
        counts: [[0; 3]; 2],
        stats: SuiteStats::default(),
        stray: None,
    };
    let nodes = opts.nodes;
    let hb_wait = 3.0 * m.heartbeat_s() + 0.05;
    let mut steps = Vec::new();
    for (step, title, contract) in ODRIVE_STEPS {
        if !only.is_empty() && !only.iter().any(|o| o == step) {
            continue;
        }
        let (ok, expected, seen_text) = match step {
            "cyclic-rates" => {
                m.counts = [[0; 3]; 2];
                let window = 1.0;
                for _ in 0..(window * opts.rate_hz) as u64 {
                    if !m.cycle(true) {
                        break;
                    }
                }
                let t = 1.0 / opts.rate_hz;
                let want = |ms: u32| (window / (f64::from(ms) / 1000.0).max(t)).floor() as u32;
                let expect = [want(opts.heartbeat_ms), want(opts.encoder_ms), want(opts.torques_ms)];
                let ok = m.counts.iter().all(|c| {
                    c.iter()
                        .zip(expect)
                        .all(|(&got, e)| f64::from(got) >= 0.8 * f64::from(e))
                });
                (
                    ok,
                    format!(
                        "per node in 1 s: {} Heartbeat, {} Get_Encoder_Estimates, {} Get_Torques",
                        expect[0], expect[1], expect[2]
                    ),
                    m.counts
                        .iter()
                        .zip(nodes)
                        .map(|(c, n)| format!("node {n}: {} / {} / {}", c[0], c[1], c[2]))
                        .collect::<Vec<_>>()
                        .join(", "),
                )
            }
            "enable" => {
                m.enable();
                let (ok, hb) = m.until(true, hb_wait, |h| {
                    h.axis_state == AxisState::ClosedLoopControl && !h.axis_error.is_err()
                });
                (ok, "both CLOSED_LOOP_CONTROL, no error".into(), seen(&hb, nodes))
            }
            "torque-off" => {
                m.enable();
                let _ = m.until(true, hb_wait, |h| h.axis_state == AxisState::ClosedLoopControl);
                m.both(Message::SetAxisState(AxisState::Idle));
                let (ok, hb) = m.until(true, hb_wait, |h| h.axis_state == AxisState::Idle);
                let ok = ok && m.torque_estimate.iter().all(|t| *t == 0.0);
                (
                    ok,
                    "both IDLE, Torque_Estimate 0".into(),
                    format!("{}; Torque_Estimate {:?}", seen(&hb, nodes), m.torque_estimate),
                )
            }
            "watchdog" => {
                m.enable();
                let _ = m.until(true, hb_wait, |h| h.axis_state == AxisState::ClosedLoopControl);
                // Only the Sync from now on: nothing addressed to the drives.
                let (ok, hb) = m.until(false, 3.0 * opts.watchdog_timeout_s + hb_wait, |h| {
                    h.axis_state == AxisState::Idle && h.axis_error.has(OdriveError::WATCHDOG_TIMER_EXPIRED)
                });
                m.both(Message::SetAxisState(AxisState::Idle));
                (ok, "both IDLE with WATCHDOG_TIMER_EXPIRED".into(), seen(&hb, nodes))
            }
            "error-clearing" => {
                m.both(Message::ClearErrors { identify: false });
                let (ok, hb) = m.until(true, hb_wait, |h| h.axis_error == AxisError::NONE);
                (ok, "both error NONE".into(), seen(&hb, nodes))
            }
            "estop" => {
                m.both(Message::ClearErrors { identify: false });
                let _ = m.until(true, hb_wait, |h| !h.axis_error.is_err());
                m.enable();
                let _ = m.until(true, hb_wait, |h| h.axis_state == AxisState::ClosedLoopControl);
                m.both(Message::Estop);
                let (ok, hb) = m.until(true, hb_wait, |h| {
                    h.axis_state == AxisState::Idle && h.axis_error.has(OdriveError::ESTOP_REQUESTED)
                });
                m.both(Message::ClearErrors { identify: false });
                let _ = m.until(true, hb_wait, |h| !h.axis_error.is_err());
                (ok, "both IDLE with ESTOP_REQUESTED".into(), seen(&hb, nodes))
            }
            _ => continue,
        };
        steps.push(StepReport {
            name: step.into(),
            title: title.into(),
            contract: contract.into(),
            result: if ok { Verdict::Pass } else { Verdict::Fail },
            detail: String::new(),
            expected: Some(expected),
            seen: Some(seen_text),
            attempts: 1,
        });
    }
    // Leave the drives idle, whatever a step did.
    m.both(Message::SetAxisState(AxisState::Idle));
    let aborted = stop.load(Ordering::Relaxed).then(|| "stopped".to_string());
    let mut report = Report {
        tool: env!("CARGO_PKG_NAME").into(),
        version: env!("CARGO_PKG_VERSION").into(),
        protocol: "ODrive CANSimple (firmware 0.6)".into(),
        bus: name,
        rate_hz: opts.rate_hz,
        motion: false,
        authenticated: false,
        steps,
        summary: Default::default(),
        aborted,
        suite: m.stats,
    };
    report.recount();
    report
}
