//! `--backend mit`: the steps of the suite that apply to two MIT-mode
//! motors (CubeMars AK series), checked as the joint backend
//! (`srx_controller::backend::mit`) relies on them: one reply per frame
//! (MIT mode has no cyclic messages: the reply is the sample), the error
//! byte, enabling (enter motor mode), torque off (exit motor mode, which is
//! also the backend's E-stop), and the missing watchdog (the motor holds
//! its last command through a silence, as the manual says: the builder's
//! power relay must stop the arm when the controller dies).
//!
//! MIT mode reports no state, so what "enabled" means is read from the
//! torque the reply reports: the suite sends a **hold** command (kp =
//! [`HOLD_KP`] towards [`HOLD_OFFSET_RAD`] from the present position, kd =
//! [`HOLD_KD`], no feed-forward) and compares the reply's torque with the
//! impedance law `kp (p_des - p) + kd (0 - v)` at the reply's own position
//! and velocity: a motor in motor mode applies it, one out of motor mode
//! reports zero.
//!
//! The suite is the only bus master: it sends the Sync each period (the
//! clock of the force sensor and the PSD camera, and of the emulation's
//! physics). The torques it commands: the hold (at most [`HOLD_KP`] x
//! [`HOLD_OFFSET_RAD`] = 0.2 N m at the motor; a free motor turns by at most
//! 0.04 rad towards it) and zero. It never sends set zero (that would move
//! the arm's calibration).

use crate::report::{Report, StepReport, SuiteStats, Verdict};
use srx_driver::bus::Bus;
use srx_driver::frame::{Frame, FrameKind};
use srx_driver::messages::Sync;
use srx_drives::mit::{AK80_9, Command, Limits, MotorError, Reply, Special, decode_reply, encode_command, scale};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The hold command's stiffness \[N m/rad at the motor\].
pub const HOLD_KP: f32 = 5.0;
/// The hold command's damping \[N m s/rad at the motor\].
pub const HOLD_KD: f32 = 0.1;
/// How far from the present position the hold command's target is \[rad at the motor\].
pub const HOLD_OFFSET_RAD: f32 = 0.04;
/// How long the `held-command` step keeps silent \[s\].
pub const SILENCE_S: f64 = 0.3;

/// What the suite needs to know of the motors (`[arm]` of the experiment file).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MitOptions {
    /// The two motors' CAN ids (joint 1, joint 2).
    pub motors: [u8; 2],
    /// The CAN id the replies come on.
    pub master_id: u32,
    /// The firmware's MIT-mode ranges (the model's).
    pub limits: Limits,
    /// The rate the Sync (and the polls) go at \[Hz\].
    pub rate_hz: f64,
}

impl Default for MitOptions {
    /// The shipped `experiments/mit/*.toml`'s.
    fn default() -> Self {
        MitOptions {
            motors: [1, 2],
            master_id: srx_drives::mit::DEFAULT_MASTER_ID,
            limits: AK80_9.limits,
            rate_hz: 500.0,
        }
    }
}

/// The steps, in order: (name, title, the vendor document section it checks).
pub const MIT_STEPS: [(&str, &str, &str); 5] = [
    (
        "one-reply",
        "every 8-byte frame to a motor gets exactly one reply on the master id, with the motor id in byte 0",
        "CubeMars AK manual, MIT mode: reply; mini-cheetah firmware onMsgReceived",
    ),
    (
        "error-code",
        "the replies' error byte reads no fault (the first replies, before any exit motor mode)",
        "CubeMars AK manual, MIT mode: reply byte 7, error code table",
    ),
    (
        "enable",
        "after enter motor mode the motor applies the command: the reply's torque is kp (p_des - p) + kd (v_des - v) + t_ff",
        "CubeMars AK manual, MIT mode: enter motor mode, control command",
    ),
    (
        "held-command",
        "no watchdog: after a silence the motor still applies its last command (the builder's relay must stop the arm)",
        "CubeMars AK manual, MIT mode (no command timeout); mini-cheetah firmware holds the last command",
    ),
    (
        "torque-off",
        "after exit motor mode a command is answered but not applied: the reply's torque is 0 (also the E-stop)",
        "CubeMars AK manual, MIT mode: exit motor mode",
    ),
];

/// Per motor: frames sent, replies seen, the last reply.
#[derive(Clone, Copy, Debug, Default)]
struct MotorSeen {
    sent: u32,
    replies: u32,
    /// Replies that came after the period their frame went out in.
    late: u32,
    /// Frames of this period not yet answered.
    pending: u32,
    last: Option<Reply>,
    /// Replies of another length than 8 or 6 bytes.
    malformed: u32,
}

struct Master<'a> {
    bus: &'a mut dyn Bus,
    opts: MitOptions,
    stop: &'a AtomicBool,
    k: u64,
    seen: [MotorSeen; 2],
    /// A reply on the master id from a motor id that is none of ours.
    stray: Option<u8>,
    stats: SuiteStats,
}

impl Master<'_> {
    fn period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.opts.rate_hz)
    }

    fn send(&mut self, j: usize, data: [u8; 8]) {
        let Ok(f) = Frame::new(u32::from(self.opts.motors[j]), &data) else {
            return;
        };
        if self.bus.send(&f).is_err() {
            self.stats.send_drops += 1;
            return;
        }
        self.seen[j].sent += 1;
        self.seen[j].pending += 1;
    }

    fn both(&mut self, data: [u8; 8]) {
        for j in 0..2 {
            self.send(j, data);
        }
    }

    /// The hold command for motor `j`: [`HOLD_OFFSET_RAD`] beyond its last
    /// reported position (0 if none yet).
    fn hold(&self, j: usize) -> Command {
        let p = self.seen[j].last.map_or(0.0, |r| r.position);
        Command {
            position: p + HOLD_OFFSET_RAD,
            velocity: 0.0,
            kp: HOLD_KP,
            kd: HOLD_KD,
            torque: 0.0,
        }
    }

    fn command(&mut self, j: usize, c: &Command) {
        // A hold near a range's end or a zero torque cannot collide with a
        // special frame; if it did, nothing is sent (and the step sees no reply).
        if let Ok(data) = encode_command(c, &self.opts.limits) {
            self.send(j, data);
        }
    }

    /// One period: the Sync, then `frames` (what to send this period), then
    /// what the motors answer until the period ends.
    fn cycle(&mut self, frames: impl FnOnce(&mut Self)) -> bool {
        if self.stop.load(Ordering::Relaxed) {
            return false;
        }
        let end = Instant::now() + self.period();
        for s in &mut self.seen {
            s.late += s.pending;
            s.pending = 0;
        }
        let mut s = Sync::zeroed();
        let _ = s.set_cycle_raw(self.k & 0xFFFF_FFFF);
        if self.bus.send(&s.to_frame()).is_err() {
            self.stats.send_drops += 1;
        }
        self.k += 1;
        self.stats.cycles += 1;
        frames(self);
        loop {
            let now = Instant::now();
            if now >= end {
                return true;
            }
            match self.bus.recv(end - now) {
                Ok(Some(tf)) => self.on_frame(&tf.frame),
                Ok(None) => return true,
                Err(_) => {
                    self.stats.bus_warnings += 1;
                    return true;
                }
            }
        }
    }

    fn on_frame(&mut self, f: &Frame) {
        if f.kind != FrameKind::Data || f.extended || f.id != self.opts.master_id {
            return;
        }
        let Some(&motor) = f.data().first() else {
            return;
        };
        let Some(j) = self.opts.motors.iter().position(|&m| m == motor) else {
            self.stray.get_or_insert(motor);
            return;
        };
        self.stats.statuses += 1;
        let s = &mut self.seen[j];
        s.replies += 1;
        // An answer to a frame of an earlier period was counted late then;
        // one to no frame at all shows as more replies than frames.
        s.pending = s.pending.saturating_sub(1);
        match decode_reply(f.data(), &self.opts.limits) {
            Ok(r) => s.last = Some(r),
            Err(_) => s.malformed += 1,
        }
    }

    /// `n` periods of `frames`.
    fn cycles(&mut self, n: u64, mut frames: impl FnMut(&mut Self)) {
        for _ in 0..n {
            if !self.cycle(&mut frames) {
                break;
            }
        }
    }

    /// Periods without frames until every frame sent has had its reply (at
    /// most 0.2 s): a step counts only its own frames' replies.
    fn settle(&mut self) {
        for _ in 0..self.n(0.2) {
            if self.seen.iter().all(|s| s.replies >= s.sent) || !self.cycle(|_| {}) {
                break;
            }
        }
    }

    fn n(&self, seconds: f64) -> u64 {
        (seconds * self.opts.rate_hz).ceil().max(1.0) as u64
    }

    /// Both motors out of motor mode, answered.
    fn exit(&mut self) {
        self.cycles(2, |m| m.both(Special::ExitMotorMode.data()));
    }

    /// Both motors in motor mode with zero torque, answered.
    fn enter(&mut self) {
        self.cycles(1, |m| m.both(Special::EnterMotorMode.data()));
        self.cycles(2, |m| {
            for j in 0..2 {
                m.command(j, &Command::torque_only(0.0));
            }
        });
    }

    /// Holds both motors for `seconds`, each period towards the target the
    /// first hold set; the targets.
    fn hold_for(&mut self, seconds: f64) -> [Command; 2] {
        let target = [self.hold(0), self.hold(1)];
        self.cycles(self.n(seconds), |m| {
            for (j, c) in target.iter().enumerate() {
                m.command(j, c);
            }
        });
        target
    }

    /// The tolerance on a reported torque: three counts of the torque field,
    /// or a fifth of the expected torque (a real motor's current reading).
    fn tolerance(&self, expected: f32) -> f32 {
        (3.0 * scale::step(self.opts.limits.torque, 12)).max(0.2 * expected.abs())
    }
}

/// What the last replies say about the hold `target`: per motor, the law's
/// torque at the reply's position and velocity and the torque reported.
fn law_vs_reply(m: &Master<'_>, target: &[Command; 2]) -> [Option<(f32, f32)>; 2] {
    let mut out = [None; 2];
    for j in 0..2 {
        out[j] = m.seen[j].last.map(|r| {
            let law = target[j]
                .applied_torque(r.position, r.velocity)
                .clamp(m.opts.limits.torque.min, m.opts.limits.torque.max);
            (law, r.torque)
        });
    }
    out
}

fn describe(motors: [u8; 2], v: &[Option<(f32, f32)>; 2]) -> String {
    v.iter()
        .zip(motors)
        .map(|(x, id)| match x {
            Some((law, t)) => format!("motor {id}: law {law:.3} N m, reply {t:.3} N m"),
            None => format!("motor {id}: no reply"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Run the MIT-mode steps (`only`: these names; empty: all) and report.
pub fn run_mit(bus: &mut dyn Bus, opts: &MitOptions, only: &[String], stop: &AtomicBool) -> Report {
    let name = bus.name().to_string();
    let mut m = Master {
        bus,
        opts: *opts,
        stop,
        k: 0,
        seen: [MotorSeen::default(); 2],
        stray: None,
        stats: SuiteStats::default(),
    };
    let motors = opts.motors;
    // First a zero torque command (answered in any mode, and harmless in
    // motor mode): its replies' error bytes are what the motors report
    // before anything else (exit motor mode may clear a fault).
    m.cycles(2, |m| {
        for j in 0..2 {
            m.command(j, &Command::torque_only(0.0));
        }
    });
    let first_errors: Vec<Option<Option<MotorError>>> = m.seen.iter().map(|s| s.last.map(|r| r.error)).collect();
    // Then out of motor mode, whatever state the motors were left in.
    m.exit();
    let mut steps = Vec::new();
    for (step, title, contract) in MIT_STEPS {
        if !only.is_empty() && !only.iter().any(|o| o == step) {
            continue;
        }
        let mut result: Option<Verdict> = None;
        let (ok, expected, seen_text) = match step {
            "one-reply" => {
                m.settle();
                m.seen = [MotorSeen::default(); 2];
                m.stray = None;
                // One second of polls out of motor mode: exit motor mode and a
                // zero command in turn (both are answered, neither applied).
                let mut special = true;
                m.cycles(m.n(1.0), |m| {
                    for j in 0..2 {
                        if special {
                            m.send(j, Special::ExitMotorMode.data());
                        } else {
                            m.command(j, &Command::torque_only(0.0));
                        }
                    }
                    special = !special;
                });
                // The last periods' answers.
                m.settle();
                // Late answers are reported, not judged: on a loaded host
                // the suite's own reading is late as often as the motor.
                let ok = m
                    .seen
                    .iter()
                    .all(|s| s.sent > 0 && s.replies == s.sent && s.malformed == 0)
                    && m.stray.is_none();
                let mut seen_text = m
                    .seen
                    .iter()
                    .zip(motors)
                    .map(|(s, id)| {
                        format!(
                            "motor {id}: {} frames, {} replies ({} late, {} malformed)",
                            s.sent, s.replies, s.late, s.malformed
                        )
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                if let Some(id) = m.stray {
                    seen_text.push_str(&format!("; a reply from motor id {id}, which is none of --nodes"));
                }
                (
                    ok,
                    "per motor one reply per frame (those read after their period counted as late), none from another id".into(),
                    seen_text,
                )
            }
            "error-code" => {
                let errors = &first_errors;
                if errors.iter().all(|e| matches!(e, Some(None))) {
                    result = Some(Verdict::Skipped);
                }
                let ok = errors.iter().all(|e| matches!(e, Some(Some(MotorError::NoFault))));
                let seen_text = errors
                    .iter()
                    .zip(motors)
                    .map(|(e, id)| match e {
                        None => format!("motor {id}: no reply"),
                        Some(None) => format!("motor {id}: a 6-byte reply (mini-cheetah): no error byte"),
                        Some(Some(e)) => format!("motor {id}: {e}"),
                    })
                    .collect::<Vec<_>>()
                    .join(", ");
                (ok, "both no fault".into(), seen_text)
            }
            "enable" => {
                m.enter();
                let target = m.hold_for(0.1);
                let v = law_vs_reply(&m, &target);
                let ok = v.iter().all(|x| {
                    x.is_some_and(|(law, t)| (t - law).abs() <= m.tolerance(law) && law.abs() > m.tolerance(0.0))
                });
                m.enter();
                m.exit();
                (
                    ok,
                    "both apply the hold command (reply torque = the law's, not zero)".into(),
                    describe(motors, &v),
                )
            }
            "held-command" => {
                m.enter();
                let target = m.hold_for(2.0 / opts.rate_hz);
                // Only the Sync from now on: nothing addressed to the motors.
                m.cycles(m.n(SILENCE_S), |_| {});
                // Enter motor mode again: a frame that is answered and
                // replaces no command, so the reply shows the held one.
                m.cycles(1, |m| m.both(Special::EnterMotorMode.data()));
                let v = law_vs_reply(&m, &target);
                let ok = v.iter().all(|x| {
                    x.is_some_and(|(law, t)| (t - law).abs() <= m.tolerance(law) && law.abs() > m.tolerance(0.0))
                });
                m.enter();
                m.exit();
                (
                    ok,
                    format!(
                        "after {:.0} ms without a frame both still apply the hold (reply torque = the law's)",
                        SILENCE_S * 1e3
                    ),
                    describe(motors, &v),
                )
            }
            "torque-off" => {
                m.enter();
                m.exit();
                let target = m.hold_for(0.1);
                let v = law_vs_reply(&m, &target);
                let ok = v.iter().all(|x| {
                    x.is_some_and(|(law, t)| t.abs() <= m.tolerance(0.0) && law.abs() > 2.0 * m.tolerance(0.0))
                });
                m.exit();
                (
                    ok,
                    "both answer the hold command with zero torque".into(),
                    describe(motors, &v),
                )
            }
            _ => continue,
        };
        let result = result.unwrap_or(if ok { Verdict::Pass } else { Verdict::Fail });
        steps.push(StepReport {
            name: step.into(),
            title: title.into(),
            contract: contract.into(),
            result,
            detail: String::new(),
            expected: Some(expected),
            seen: Some(seen_text),
            attempts: 1,
        });
    }
    // Leave the motors out of motor mode, whatever a step did (the frame
    // goes out even after a stop: the cycle does not run then, so send it here).
    for j in 0..2 {
        if let Ok(f) = Frame::new(u32::from(opts.motors[j]), &Special::ExitMotorMode.data()) {
            let _ = m.bus.send(&f);
        }
    }
    let aborted = stop.load(Ordering::Relaxed).then(|| "stopped".to_string());
    let mut report = Report {
        tool: env!("CARGO_PKG_NAME").into(),
        version: env!("CARGO_PKG_VERSION").into(),
        protocol: "MIT mode (CubeMars AK series)".into(),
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
