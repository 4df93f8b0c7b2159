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

#[derive(Clone, Copy, Debug, Default)]
struct JointRx {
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

    fn both(&self, tx: &mut TxList, data: [u8; 8]) {
        for j in 0..2 {
            if let Ok(f) = Frame::new(self.motor_id(j), &data) {
                tx.push(f);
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
        let Some(k) = cycle else {
            out.push(Rx::Other { id: frame.id });
            return;
        };
        // The first reply of a joint in a cycle answers the poll: the sample.
        if self.joints[j].state.is_some_and(|(_, _, _, c)| c == k) {
            out.push(Rx::Other { id: frame.id });
            return;
        }
        let q = map.zero_offset + map.direction * f64::from(r.position) / map.gear;
        let qd = map.direction * f64::from(r.velocity) / map.gear;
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
        if self.dry_run {
            self.both(tx, Special::ExitMotorMode.data());
            return;
        }
        for j in 0..2 {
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
                tx.push(f);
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
        if let Some((motor, id)) = self.unexpected {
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
        for j in 0..2 {
            let motor = if enable {
                self.cfg.joints[j].map.motor_torque(tau[j]) as f32
            } else {
                0.0
            };
            let f = self.command_frame(j, &mitp::Command::torque_only(motor))?;
            self.joints[j].sent_nm = motor;
            tx.push(f);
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
                        tx.push(f);
                    }
                    self.joints[j].sent_nm = 0.0;
                }
                self.mode = Mode::QuickStop { since: now };
            }
        }
    }
}
