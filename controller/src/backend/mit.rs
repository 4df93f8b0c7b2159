//! Two MIT-mode motors (CubeMars AK series) as a [`JointBackend`].
//!
//! MIT mode answers every frame with one reply and sends nothing by itself,
//! so the backend asks for each cycle's state (CubeMars AK-series manual,
//! chapter "MIT mode"; the frames are [`srx_drives::mit`]'s):
//!
//! - right after `Sync(k)` ([`JointBackend::after_sync`]) one frame per
//!   motor, the *poll*: while enabled the command already held (the last
//!   torque: resending it changes nothing), in a quick stop the damping
//!   command, otherwise exit motor mode (a motor out of motor mode stays
//!   limp). The two replies are cycle k's `JointState`/`JointVelocity`
//!   (positions, velocities through gear, direction and zero offset; the
//!   torque each applies at that instant as the torque echo);
//! - after the law ([`JointBackend::torque`]) the packed command with
//!   kp = kd = 0 and the law's torque as feed-forward, at the motor
//!   (through the joint's gear and direction, clamped by the packing to the
//!   model's T_MAX); its reply is counted, not used as a sample;
//! - Enable: enter motor mode (`FF..FC`); Disable, ResetFaults and
//!   EmergencyStop: exit motor mode (`FF..FD`, the torque off: the phases go
//!   open); QuickStop: damping only (kp = 0, kd = `quick_stop_kd`, zero
//!   torque) until at rest or `quick_stop_s`, then exit motor mode.
//!
//! MIT mode reports no state: "enabled" is the controller's own record
//! (enter motor mode sent and each motor answered after it), "at rest" is
//! the replies' velocities below the rest speed, and a motor's error byte
//! (CubeMars firmware) is a [`DriveFault`] by the manual's name. The motors
//! have no watchdog: when this process dies they keep their last command
//! (docs/backends/mit.md says what the builder must add).
//!
//! In dry run the poll is exit motor mode, and nothing else is sent: the
//! motors stay limp and still report where they are.

use super::{DriveFault, DriveIssue, JointBackend, JointDriveConfig, RxList, TxList, synthetic_status};
use crate::wire::{self, Command, Decoder, EcuState, EcuStatus, EncodeError, Rx, SensorId, SensorValue};
use srx_arm::experiment::joints::JointsKind;
use srx_driver::codec::RangeError;
use srx_driver::frame::{Frame, FrameKind};
use srx_driver::secoc::Authenticator;
use srx_drives::mit::{self as mitp, Limits, MotorError, Special, decode_reply, encode_command};

/// The reply's velocity with the two counts either side of zero read as 0.
/// A 12-bit field over a symmetric range has no count for 0 (AK80-9: the
/// counts next to it are +-0.0122 rad/s), so a motor at rest would report a
/// steady creep, which the rest check and the encoder checks would read as
/// motion; both counts mean |v| below one count.
fn at_rest_snapped(v: f32, limits: &Limits) -> f32 {
    let half = srx_drives::mit::scale::step(limits.velocity, 12) / 2.0;
    if v.abs() <= half * 1.001 { 0.0 } else { v }
}

/// The MIT backend's settings (`[arm.mit]` at the loop's rate).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MitConfig {
    /// Joint 1, joint 2 (node = the motor id).
    pub joints: [JointDriveConfig; 2],
    /// The motors' MIT-mode ranges (the model's, with the file's overrides).
    pub limits: Limits,
    /// The CAN id the replies come on.
    pub master_id: u32,
    /// The quick stop's damping at the motor \[N m s/rad\].
    pub quick_stop_kd: f64,
    /// The quick stop's longest braking before exit motor mode \[s\].
    pub quick_stop_s: f64,
    /// A motor silent this long is lost \[s\].
    pub answer_timeout_s: f64,
    /// The loop's period \[s\].
    pub period_s: f64,
    /// Below this joint speed the arm is at rest \[rad/s\].
    pub rest_qd: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// Out of motor mode (power-up, disabled, after a stop).
    Off,
    /// Enter motor mode sent in this cycle; enabled once each motor answers later.
    Enabling { since: u64 },
    /// In motor mode, torque commands applied.
    Enabled,
    /// Damping, since this cycle.
    QuickStop { since: u64 },
}

/// Frames sent to a motor and not yet answered, oldest first: each reply
/// answers the oldest (one reply per frame, in order), so the reply to
/// cycle k's poll is told from the torque command's even when they arrive
/// in another cycle.
#[derive(Clone, Copy, Debug, Default)]
struct Outstanding {
    /// `Some(k)`: the poll of cycle k; `None`: any other frame.
    tags: [Option<u64>; OUTSTANDING_MAX],
    head: usize,
    len: usize,
}

/// Unanswered frames kept per motor (a silent motor is a fault long before).
const OUTSTANDING_MAX: usize = 16;

impl Outstanding {
    fn push(&mut self, tag: Option<u64>) {
        if self.len == OUTSTANDING_MAX {
            self.head = (self.head + 1) % OUTSTANDING_MAX;
            self.len -= 1;
        }
        self.tags[(self.head + self.len) % OUTSTANDING_MAX] = tag;
        self.len += 1;
    }

    /// The oldest unanswered frame's tag; `None` for an unsolicited reply.
    fn pop(&mut self) -> Option<Option<u64>> {
        if self.len == 0 {
            return None;
        }
        let t = self.tags[self.head];
        self.head = (self.head + 1) % OUTSTANDING_MAX;
        self.len -= 1;
        Some(t)
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct JointRx {
    /// What the motor's next replies answer.
    outstanding: Outstanding,
    /// Joint angle, speed, torque echo \[rad, rad/s, N m\] of this cycle's poll reply, and its cycle.
    state: Option<(f64, f64, f64, u64)>,
    /// The cycle of the last reply of any kind.
    last_reply: Option<u64>,
    /// The error byte of the last 8-byte reply.
    error: MotorError,
    /// The torque sent last \[N m at the motor\].
    sent_nm: f32,
}

/// The MIT-mode backend (see the module's guide).
#[derive(Clone, Debug)]
pub struct Mit {
    cfg: MitConfig,
    dry_run: bool,
    sensors: Decoder,
    joints: [JointRx; 2],
    mode: Mode,
    start: Option<u64>,
    cycle: u64,
    emitted: Option<u64>,
    /// A reply naming a motor id that is no joint, and the id it came on.
    unexpected: Option<(u8, u32)>,
    status_count: u8,
}

impl Mit {
    /// A backend for `cfg` that has seen nothing (`dry_run`: only exit motor mode is sent).
    pub fn new(cfg: &MitConfig, dry_run: bool) -> Self {
        Mit {
            cfg: *cfg,
            dry_run,
            sensors: Decoder::new(),
            joints: [JointRx::default(); 2],
            mode: Mode::Off,
            start: None,
            cycle: 0,
            emitted: None,
            unexpected: None,
            status_count: 0,
        }
    }

    fn motor_id(&self, j: usize) -> u32 {
        u32::from(self.cfg.joints[j].node)
    }

    /// The motors' state as the safety machine reads an ECU's: Fault when a
    /// motor reports an error, QuickStop while damping, Enabled once enter
    /// motor mode was answered, Ready when both answer out of motor mode,
    /// Init before.
    pub fn status(&self) -> EcuStatus {
        let answered = self.joints.iter().all(|j| j.last_reply.is_some());
        let fault = self.joints.iter().any(|j| j.error.is_fault());
        let state = if fault {
            EcuState::Fault
        } else if !answered {
            EcuState::Init
        } else {
            match self.mode {
                Mode::QuickStop { .. } => EcuState::QuickStop,
                Mode::Enabled => EcuState::Enabled,
                Mode::Enabling { .. } | Mode::Off => EcuState::Ready,
            }
        };
        let code = if fault {
            wire::fault_code_of("Internal")
        } else {
            Some(0)
        };
        let mut st = synthetic_status(state, code.unwrap_or(0), self.status_count);
        st.at_rest = self
            .joints
            .iter()
            .all(|j| j.state.is_some_and(|(_, qd, _, _)| qd.abs() < self.cfg.rest_qd));
        st.torque_active = state == EcuState::Enabled && self.joints.iter().any(|j| j.sent_nm != 0.0);
        st
    }

    /// Send `f` to motor `j` (`poll`: the poll of that cycle), keeping
    /// count of what its replies will answer.
    fn send(&mut self, tx: &mut TxList, j: usize, f: Frame, poll: Option<u64>) {
        tx.push(f);
        self.joints[j].outstanding.push(poll);
    }

    fn both(&mut self, tx: &mut TxList, data: [u8; 8]) {
        for j in 0..2 {
            if let Ok(f) = Frame::new(self.motor_id(j), &data) {
                self.send(tx, j, f, None);
            }
        }
    }

    fn command_frame(&self, j: usize, c: &mitp::Command) -> Result<Frame, EncodeError> {
        let data = encode_command(c, &self.cfg.limits).map_err(|_| EncodeError {
            message: if j == 0 { "MitCmd1" } else { "MitCmd2" },
            signal: "TorqueFF",
            error: RangeError::NotFinite {
                value: f64::from(c.torque),
            },
        })?;
        Frame::new(self.motor_id(j), &data).map_err(|_| EncodeError {
            message: "MitCmd",
            signal: "id",
            error: RangeError::NotFinite { value: f64::NAN },
        })
    }

    fn on_reply(&mut self, frame: &Frame, cycle: Option<u64>, out: &mut RxList) {
        let Ok(r) = decode_reply(frame.data(), &self.cfg.limits) else {
            out.push(Rx::Other { id: frame.id });
            return;
        };
        let Some(j) = (0..2).find(|&j| self.motor_id(j) == u32::from(r.motor_id)) else {
            if self.unexpected.is_none() {
                self.unexpected = Some((r.motor_id, frame.id));
            }
            out.push(Rx::Other { id: frame.id });
            return;
        };
        let k = cycle.unwrap_or(0);
        let map = self.cfg.joints[j].map;
        let jr = &mut self.joints[j];
        jr.last_reply = Some(k);
        if let Some(e) = r.error {
            jr.error = e;
        }
        if let Mode::Enabling { since } = self.mode
            && k > since
            && self.joints.iter().all(|x| x.last_reply.is_some_and(|c| c > since))
        {
            self.mode = Mode::Enabled;
        }
        // Only the reply to a poll is a sample, of the poll's cycle.
        let Some(Some(k)) = self.joints[j].outstanding.pop() else {
            out.push(Rx::Other { id: frame.id });
            return;
        };
        let q = map.zero_offset + map.direction * f64::from(r.position) / map.gear;
        let qd = map.direction * f64::from(at_rest_snapped(r.velocity, &self.cfg.limits)) / map.gear;
        let tau = map.joint_torque(f64::from(r.torque));
        self.joints[j].state = Some((q, qd, tau, k));
        let both = self.joints.iter().all(|x| x.state.is_some_and(|(_, _, _, c)| c == k));
        if !both || self.emitted == Some(k) {
            out.push(Rx::Other { id: frame.id });
            return;
        }
        self.emitted = Some(k);
        let (Some((q1, qd1, t1, _)), Some((q2, qd2, t2, _))) = (self.joints[0].state, self.joints[1].state) else {
            return;
        };
        out.push(Rx::Sensor {
            id: SensorId::JointState,
            value: SensorValue::JointState {
                q: [q1, q2],
                tau_echo: t1,
            },
        });
        out.push(Rx::Sensor {
            id: SensorId::JointVelocity,
            value: SensorValue::JointVelocity {
                qd: [qd1, qd2],
                tau_echo: t2,
            },
        });
        self.status_count = self.status_count.wrapping_add(1);
        out.push(Rx::Status(self.status()));
    }

    fn fault(&self, j: usize, issue: DriveIssue) -> DriveFault {
        DriveFault {
            joint: j as u8 + 1,
            node: self.cfg.joints[j].node,
            issue,
        }
    }
}

impl JointBackend for Mit {
    fn kind(&self) -> JointsKind {
        JointsKind::Mit
    }

    fn classify(&mut self, frame: &Frame, cycle: Option<u64>, out: &mut RxList) {
        if frame.kind == FrameKind::Error || frame.extended {
            out.push(self.sensors.classify(frame, cycle));
            return;
        }
        if frame.id == self.cfg.master_id {
            self.on_reply(frame, cycle, out);
            return;
        }
        if (0..2).any(|j| self.motor_id(j) == frame.id) {
            // A command to our motors that we did not send: another master.
            out.push(Rx::ForeignMaster { id: frame.id });
            return;
        }
        // The force sensor and PSD camera (E2E as before), a Sync from
        // another master; an ECU's frames mean nothing here.
        out.push(self.sensors.classify(frame, cycle));
    }

    fn after_sync(&mut self, k: u64, tx: &mut TxList) {
        self.start.get_or_insert(k);
        for j in 0..2 {
            if self.dry_run {
                if let Ok(f) = Frame::new(self.motor_id(j), &Special::ExitMotorMode.data()) {
                    self.send(tx, j, f, Some(k));
                }
                continue;
            }
            let poll = match self.mode {
                Mode::Enabled => Some(mitp::Command::torque_only(self.joints[j].sent_nm)),
                Mode::QuickStop { .. } => Some(mitp::Command::damping(self.cfg.quick_stop_kd as f32)),
                Mode::Enabling { .. } => Some(mitp::Command::torque_only(0.0)),
                Mode::Off => None,
            };
            let frame = match poll {
                Some(c) => self.command_frame(j, &c).ok(),
                None => Frame::new(self.motor_id(j), &Special::ExitMotorMode.data()).ok(),
            };
            if let Some(f) = frame {
                self.send(tx, j, f, Some(k));
            }
        }
    }

    fn tick(&mut self, k: u64, tx: &mut TxList) -> Option<DriveFault> {
        let start = *self.start.get_or_insert(k);
        self.cycle = k;
        let t = self.cfg.period_s;
        let ms = |s: f64| (s * 1000.0).round().min(f64::from(u32::MAX)) as u32;
        for j in 0..2 {
            let e = self.joints[j].error;
            if e.is_fault() {
                return Some(self.fault(j, DriveIssue::MitMotorError { code: e.code() }));
            }
        }
        for j in 0..2 {
            let since = self.joints[j].last_reply.unwrap_or(start);
            let silent = (k - since.min(k)) as f64 * t;
            if silent >= self.cfg.answer_timeout_s {
                let issue = match self.joints[j].last_reply {
                    None => DriveIssue::MitNoReply {
                        waited_ms: ms(silent),
                        instead: self.unexpected.map(|(m, _)| m),
                    },
                    Some(_) => DriveIssue::Silent { since_ms: ms(silent) },
                };
                return Some(self.fault(j, issue));
            }
        }
        // A reply from a motor id that is no joint, once both joints answer
        // (while one is silent, the silence names it and this id as a hint).
        if let Some((motor, id)) = self.unexpected
            && self.joints.iter().all(|j| j.last_reply.is_some())
        {
            return Some(DriveFault {
                joint: 0,
                node: motor,
                issue: DriveIssue::MitUnexpectedMotor { motor, id },
            });
        }
        if let Mode::QuickStop { since } = self.mode {
            let at_rest = self.joints.iter().all(|j| {
                j.state
                    .is_some_and(|(_, qd, _, c)| c == k && qd.abs() < self.cfg.rest_qd)
            });
            if at_rest || (k - since) as f64 * t >= self.cfg.quick_stop_s {
                if !self.dry_run {
                    self.both(tx, Special::ExitMotorMode.data());
                }
                self.mode = Mode::Off;
            }
        }
        None
    }

    fn torque(
        &mut self,
        _cycle: u64,
        enable: bool,
        tau: [f64; 2],
        _auth: Option<&Authenticator>,
        tx: &mut TxList,
    ) -> Result<(), EncodeError> {
        if self.mode != Mode::Enabled {
            return Ok(());
        }
        for (j, &tau_j) in tau.iter().enumerate() {
            let motor = if enable {
                self.cfg.joints[j].map.motor_torque(tau_j) as f32
            } else {
                0.0
            };
            let f = self.command_frame(j, &mitp::Command::torque_only(motor))?;
            self.joints[j].sent_nm = motor;
            self.send(tx, j, f, None);
        }
        Ok(())
    }

    fn command(&mut self, cmd: Command, _counter: u32, _ack_fault: u8, _auth: Option<&Authenticator>, tx: &mut TxList) {
        let now = self.cycle;
        match cmd {
            Command::None => {}
            Command::Enable => {
                for j in &mut self.joints {
                    j.sent_nm = 0.0;
                }
                self.both(tx, Special::EnterMotorMode.data());
                self.mode = Mode::Enabling { since: now };
            }
            Command::Disable | Command::EmergencyStop => {
                self.both(tx, Special::ExitMotorMode.data());
                self.mode = Mode::Off;
            }
            Command::ResetFaults => {
                // The emulation clears a fault on exit; a real motor needs its power cycled.
                self.both(tx, Special::ExitMotorMode.data());
                for j in &mut self.joints {
                    j.error = MotorError::NoFault;
                }
                self.mode = Mode::Off;
            }
            Command::QuickStop => {
                for j in 0..2 {
                    if let Ok(f) = self.command_frame(j, &mitp::Command::damping(self.cfg.quick_stop_kd as f32)) {
                        self.send(tx, j, f, None);
                    }
                    self.joints[j].sent_nm = 0.0;
                }
                self.mode = Mode::QuickStop { since: now };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    //! Bad input, one line each naming the joint and the motor id, and
    //! nothing enabled; the poll, the torque law's command and the stops.
    use super::*;
    use srx_drives::JointMap;
    use srx_drives::mit::{AK80_9, MotorFrame, Reply, decode_command, encode_reply};

    fn cfg() -> MitConfig {
        let joint = |node| JointDriveConfig {
            node,
            map: JointMap {
                gear: 2.0,
                direction: -1.0,
                zero_offset: 0.5,
            },
            torque_constant: None,
        };
        MitConfig {
            joints: [joint(1), joint(2)],
            limits: AK80_9.limits,
            master_id: 0,
            quick_stop_kd: 2.0,
            quick_stop_s: 1.0,
            answer_timeout_s: 0.01,
            period_s: 0.002,
            rest_qd: 0.01,
        }
    }

    fn reply(motor: u8, position: f32, velocity: f32, error: MotorError) -> Frame {
        let r = encode_reply(
            &Reply {
                motor_id: motor,
                position,
                velocity,
                torque: 1.0,
                temperature_c: Some(30),
                error: Some(error),
            },
            &AK80_9.limits,
        );
        Frame::new(0, r.as_slice()).unwrap()
    }

    /// Each motor in `answering` replies to every frame of `tx` sent to it
    /// (at rest, no error), as in cycle `k`.
    fn answer(b: &mut Mit, tx: &TxList, answering: &[u8], k: u64) {
        for f in tx.iter() {
            if let Some(&m) = answering.iter().find(|&&m| u32::from(m) == f.id) {
                b.classify(&reply(m, 0.0, 0.0, MotorError::NoFault), Some(k), &mut RxList::new());
            }
        }
    }

    /// Runs `cycles`: the motors in `answering` reply to every frame, the
    /// ids in `extra` send one reply each cycle unasked; returns the first
    /// fault's line and every frame sent.
    fn run(b: &mut Mit, answering: &[u8], extra: &[u8], cycles: std::ops::Range<u64>) -> (Option<String>, Vec<Frame>) {
        let mut sent = Vec::new();
        for k in cycles {
            let mut tx = TxList::new();
            b.after_sync(k, &mut tx);
            sent.extend(tx.iter().copied());
            answer(b, &tx, answering, k);
            for &m in extra {
                b.classify(&reply(m, 0.0, 0.0, MotorError::NoFault), Some(k), &mut RxList::new());
            }
            let mut tx = TxList::new();
            if let Some(f) = b.tick(k, &mut tx) {
                return (Some(f.to_string()), sent);
            }
            answer(b, &tx, answering, k);
            sent.extend(tx.iter().copied());
        }
        (None, sent)
    }

    fn nothing_enabled(b: &Mit, sent: &[Frame]) {
        assert_ne!(b.status().state, EcuState::Enabled);
        assert!(
            sent.iter().all(|f| f.data() == Special::ExitMotorMode.data()),
            "only exit motor mode may go out: {sent:?}"
        );
    }

    #[test]
    fn a_motor_that_does_not_answer_is_one_line_naming_joint_and_motor_id() {
        let mut b = Mit::new(&cfg(), false);
        let (line, sent) = run(&mut b, &[1], &[], 0..50);
        let line = line.expect("a fault");
        assert!(line.starts_with("joint 2 (node 2): no MIT-mode reply in "), "{line}");
        assert!(line.contains("does not answer"), "{line}");
        assert_eq!(line.lines().count(), 1);
        nothing_enabled(&b, &sent);
    }

    #[test]
    fn a_wrong_motor_id_is_named_with_the_id_that_answers_instead() {
        let mut b = Mit::new(&cfg(), false);
        // Joint 2's motor was set to id 3.
        let (line, sent) = run(&mut b, &[1], &[3], 0..50);
        let line = line.expect("a fault");
        assert!(line.starts_with("joint 2 (node 2): no MIT-mode reply"), "{line}");
        assert!(
            line.contains("motor id 3 answers instead: is arm.joint[2].node_id wrong?"),
            "{line}"
        );
        nothing_enabled(&b, &sent);
    }

    #[test]
    fn a_reply_from_an_unexpected_motor_is_one_line_naming_it() {
        let mut b = Mit::new(&cfg(), false);
        let (line, sent) = run(&mut b, &[1, 2], &[9], 0..5);
        let line = line.expect("a fault");
        assert!(
            line.starts_with("a reply from MIT-mode motor id 9 (on CAN id 0x000)"),
            "{line}"
        );
        nothing_enabled(&b, &sent);
    }

    #[test]
    fn a_motor_error_is_named_by_the_manuals_name() {
        let mut b = Mit::new(&cfg(), false);
        b.classify(&reply(1, 0.0, 0.0, MotorError::NoFault), Some(0), &mut RxList::new());
        b.classify(
            &reply(2, 0.0, 0.0, MotorError::OverCurrent),
            Some(0),
            &mut RxList::new(),
        );
        let line = b.tick(0, &mut TxList::new()).expect("a fault").to_string();
        assert!(
            line.starts_with("joint 2 (node 2): the motor reports over current fault (MIT reply error code 2)"),
            "{line}"
        );
        assert_eq!(b.status().state, EcuState::Fault);
    }

    #[test]
    fn both_replies_of_a_cycle_are_its_joint_state_through_gear_direction_and_zero() {
        let mut b = Mit::new(&cfg(), false);
        b.after_sync(3, &mut TxList::new());
        let mut rx = RxList::new();
        b.classify(&reply(1, 1.0, 4.0, MotorError::NoFault), Some(3), &mut rx);
        assert!(rx.iter().all(|r| matches!(r, Rx::Other { .. })));
        let mut rx = RxList::new();
        b.classify(&reply(2, 1.0, 4.0, MotorError::NoFault), Some(3), &mut rx);
        let got: Vec<Rx> = rx.iter().collect();
        let Rx::Sensor {
            value: SensorValue::JointState { q, tau_echo },
            ..
        } = got[0]
        else {
            panic!("{got:?}")
        };
        // q = 0.5 - 1.0 / 2 (within the 16-bit step), the echo -2 x 1 N m.
        assert!((q[0] - 0.0).abs() < 1e-3 && (q[1] - 0.0).abs() < 1e-3, "{q:?}");
        assert!((tau_echo + 2.0).abs() < 0.02, "{tau_echo}");
        let Rx::Sensor {
            value: SensorValue::JointVelocity { qd, .. },
            ..
        } = got[1]
        else {
            panic!("{got:?}")
        };
        assert!((qd[0] + 2.0).abs() < 0.02, "{qd:?}");
        assert!(matches!(got[2], Rx::Status(_)));
        // A reply to no poll (unasked, or the torque command's) is no sample.
        let mut rx = RxList::new();
        b.classify(&reply(1, 2.0, 0.0, MotorError::NoFault), Some(3), &mut rx);
        assert!(rx.iter().all(|r| matches!(r, Rx::Other { .. })));
    }

    #[test]
    fn enabled_sends_the_laws_torque_with_zero_gains_and_the_quick_stop_damps_then_exits() {
        let mut b = Mit::new(&cfg(), false);
        run(&mut b, &[1, 2], &[], 0..2);
        let mut tx = TxList::new();
        b.command(Command::Enable, 0, 0, None, &mut tx);
        assert!(tx.iter().all(|f| f.data() == Special::EnterMotorMode.data()) && tx.len() == 2);
        answer(&mut b, &tx, &[1, 2], 1);
        run(&mut b, &[1, 2], &[], 2..4);
        assert_eq!(b.status().state, EcuState::Enabled);
        let mut tx = TxList::new();
        b.torque(5, true, [4.0, -1.0], None, &mut tx).unwrap();
        let MotorFrame::Command(c) = decode_command(tx.iter().next().unwrap().data(), &AK80_9.limits).unwrap() else {
            panic!("a command")
        };
        assert_eq!((c.kp, c.kd), (0.0, 0.0));
        // 4 N m at the joint through -1 x 2: -2 N m at the motor.
        assert!((c.torque + 2.0).abs() < 0.01, "{c:?}");
        answer(&mut b, &tx, &[1, 2], 3);
        let mut tx = TxList::new();
        b.command(Command::QuickStop, 0, 0, None, &mut tx);
        let MotorFrame::Command(d) = decode_command(tx.iter().next().unwrap().data(), &AK80_9.limits).unwrap() else {
            panic!("a command")
        };
        assert_eq!(d.kp, 0.0);
        assert!(d.kd > 0.0 && d.torque.abs() < 0.01, "{d:?}");
        answer(&mut b, &tx, &[1, 2], 3);
        // At rest (the replies say 0 rad/s): exit motor mode.
        let (_, sent) = run(&mut b, &[1, 2], &[], 4..5);
        assert!(
            sent.iter().any(|f| f.data() == Special::ExitMotorMode.data()),
            "{sent:?}"
        );
        assert_ne!(b.status().state, EcuState::Enabled);
    }

    #[test]
    fn dry_run_polls_with_exit_motor_mode_only() {
        let mut b = Mit::new(&cfg(), true);
        let mut tx = TxList::new();
        b.command(Command::None, 0, 0, None, &mut tx);
        let (line, sent) = run(&mut b, &[1, 2], &[], 0..5);
        assert_eq!(line, None);
        assert_eq!(sent.len(), 10);
        nothing_enabled(&b, &sent);
    }
}
