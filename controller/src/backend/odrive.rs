//! Two ODrive drives on CANSimple (firmware 0.6) as a [`JointBackend`].
//!
//! What goes out (ODrive docs, "CAN Protocol" > "Messages"; "CAN Bus
//! Guide" for the sequence):
//! - every cycle, `Set_Input_Torque` per joint: the law's joint torque
//!   through the joint's gear and direction (zero unless enabled); it also
//!   feeds the drive's watchdog (`axis0.config.enable_watchdog`), which
//!   disarms the axis with `WATCHDOG_TIMER_EXPIRED` when the controller stops;
//! - Enable: `Set_Input_Torque` 0, `Set_Controller_Mode` (TORQUE_CONTROL,
//!   PASSTHROUGH), `Set_Axis_State` CLOSED_LOOP_CONTROL; the safety machine
//!   calls it enabled once both Heartbeats say CLOSED_LOOP_CONTROL;
//! - Disable: `Set_Axis_State` IDLE; ResetFaults: `Clear_Errors`;
//!   EmergencyStop: `Estop`; QuickStop: `Set_Controller_Mode`
//!   (VELOCITY_CONTROL, VEL_RAMP) and `Set_Input_Vel` 0, so the drive ramps
//!   to rest at its `vel_ramp_rate`, then (at rest, or after
//!   [`OdriveConfig::stop_max_s`]) `Set_Axis_State` IDLE.
//!
//! What comes in: the cyclic `Heartbeat` (axis error, state, procedure
//! result), `Get_Encoder_Estimates` (positions and velocities, at the loop
//! rate) and `Get_Torques` (the torque echo: `Torque_Estimate`); the force
//! sensor's and the PSD camera's frames as before. The drives have no ECU:
//! an [`EcuStatus`](crate::wire::EcuStatus) is made from their Heartbeats
//! ([`Odrive::status`]), and what the ECU's fault code cannot say (which
//! drive, which vendor error) is a [`DriveFault`] from [`JointBackend::tick`].

use super::{DriveFault, DriveIssue, JointBackend, OdriveConfig, RxList, TxList, synthetic_status};
use crate::wire::{self, Command, Decoder, EcuState, EcuStatus, EncodeError, Rx, SensorId, SensorValue};
use srx_arm::experiment::joints::JointsKind;
use srx_driver::frame::{Frame, FrameKind};
use srx_driver::secoc::Authenticator;
use srx_drives::odrive::{
    AxisState, ControlMode, Heartbeat, InputMode, Message, OdriveError, ProcedureResult, decode, encode, split_id,
};

/// Torque_Target mismatches in a row before the drive is judged not in torque control.
const MODE_MISMATCH_IN_ROW: u32 = 3;
/// |Torque_Target - commanded| below this is a match \[N m at the motor\] ...
const MODE_TOLERANCE_NM: f32 = 0.02;
/// ... plus this fraction of |commanded|.
const MODE_TOLERANCE_REL: f32 = 0.1;
/// A cyclic message is too slow below this fraction of its configured count.
const RATE_FRACTION: f64 = 0.8;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// Not commanded (idle, or not yet enabled).
    Idle,
    /// Enable sent in this cycle; waiting for CLOSED_LOOP_CONTROL.
    Enabling { since: u64 },
    /// Both drives reported CLOSED_LOOP_CONTROL after Enable.
    Enabled,
    /// Ramping to rest in velocity control, since this cycle.
    QuickStop { since: u64 },
    /// Estop sent.
    Estopped,
}

#[derive(Clone, Copy, Debug, Default)]
struct JointRx {
    heartbeat: Option<Heartbeat>,
    heartbeat_cycle: u64,
    heartbeats: u32,
    /// Joint angle and speed \[rad, rad/s\] of the latest Get_Encoder_Estimates, and its cycle.
    estimate: Option<(f64, f64, u64)>,
    estimates: u32,
    /// Torque_Target and Torque_Estimate \[N m at the motor\].
    torques: Option<(f32, f32)>,
    torque_frames: u32,
    mode_mismatch: u32,
    /// Set_Input_Torque sent last \[N m at the motor\].
    sent_nm: f32,
}

/// The ODrive backend (see the module's guide).
#[derive(Clone, Debug)]
pub struct Odrive {
    cfg: OdriveConfig,
    dry_run: bool,
    /// E2E state of the force sensor's and the PSD camera's frames.
    sensors: Decoder,
    joints: [JointRx; 2],
    mode: Mode,
    start: Option<u64>,
    emitted_cycle: Option<u64>,
    unexpected: Option<(u8, u8)>,
    rates_checked: bool,
    status_count: u8,
    /// The cycle of the last tick (commands follow it in the same cycle).
    cycle: u64,
}

impl Odrive {
    /// A backend for `cfg` that has seen nothing (`dry_run`: never asks to send).
    pub fn new(cfg: &OdriveConfig, dry_run: bool) -> Self {
        Odrive {
            cfg: *cfg,
            dry_run,
            sensors: Decoder::new(),
            joints: [JointRx::default(); 2],
            mode: Mode::Idle,
            start: None,
            emitted_cycle: None,
            unexpected: None,
            rates_checked: false,
            status_count: 0,
            cycle: 0,
        }
    }

    fn joint_of(&self, node: u8) -> Option<usize> {
        self.cfg.joints.iter().position(|j| j.node == node)
    }

    /// The drives' state as the safety machine reads an ECU's: Enabled when
    /// both are in CLOSED_LOOP_CONTROL, Ready when both are IDLE without
    /// errors, Fault (Estop for ESTOP_REQUESTED) when either reports an
    /// error, QuickStop while ramping to rest, Init otherwise.
    pub fn status(&self) -> EcuStatus {
        let hb = [self.joints[0].heartbeat, self.joints[1].heartbeat];
        let error = hb.iter().flatten().fold(0u32, |e, h| e | h.axis_error.0);
        let both = |s: AxisState| hb.iter().all(|h| h.is_some_and(|h| h.axis_state == s));
        let state = if hb.iter().any(Option::is_none) {
            EcuState::Init
        } else if error & OdriveError::ESTOP_REQUESTED != 0 {
            EcuState::Estop
        } else if error != 0 {
            EcuState::Fault
        } else if matches!(self.mode, Mode::QuickStop { .. }) {
            EcuState::QuickStop
        } else if both(AxisState::ClosedLoopControl) {
            EcuState::Enabled
        } else if both(AxisState::Idle) {
            EcuState::Ready
        } else {
            EcuState::Init
        };
        let fault_code = if error & OdriveError::ESTOP_REQUESTED != 0 {
            wire::fault_code_of("EmergencyStop")
        } else if error & OdriveError::WATCHDOG_TIMER_EXPIRED != 0 {
            wire::fault_code_of("CommandTimeout")
        } else if error != 0 {
            wire::fault_code_of("Internal")
        } else {
            Some(0)
        };
        let mut st = synthetic_status(state, fault_code.unwrap_or(0), self.status_count);
        st.at_rest = self
            .joints
            .iter()
            .all(|j| j.estimate.is_some_and(|(_, qd, _)| qd.abs() < self.cfg.rest_qd));
        st.torque_active = state == EcuState::Enabled && self.joints.iter().any(|j| j.sent_nm != 0.0);
        st
    }

    fn on_message(&mut self, j: usize, m: Message, frame: &Frame, cycle: Option<u64>, out: &mut RxList) {
        let k = cycle.unwrap_or(0);
        match m {
            Message::Heartbeat(h) => {
                let jr = &mut self.joints[j];
                jr.heartbeat = Some(h);
                jr.heartbeat_cycle = k;
                jr.heartbeats = jr.heartbeats.saturating_add(1);
                if matches!(self.mode, Mode::Enabling { .. }) {
                    let closed = self.joints.iter().all(|x| {
                        x.heartbeat
                            .is_some_and(|h| h.axis_state == AxisState::ClosedLoopControl)
                    });
                    if closed {
                        self.mode = Mode::Enabled;
                    }
                }
                self.status_count = self.status_count.wrapping_add(1);
                out.push(Rx::Status(self.status()));
            }
            Message::EncoderEstimates { pos_turns, vel_turns_s } => {
                let map = self.cfg.joints[j].map;
                let jr = &mut self.joints[j];
                jr.estimates = jr.estimates.saturating_add(1);
                let Some(k) = cycle else {
                    out.push(Rx::Other { id: frame.id });
                    return;
                };
                jr.estimate = Some((
                    map.joint_angle(f64::from(pos_turns)),
                    map.joint_velocity(f64::from(vel_turns_s)),
                    k,
                ));
                let both = self.joints.iter().all(|x| x.estimate.is_some_and(|(_, _, c)| c == k));
                if both && self.emitted_cycle != Some(k) {
                    self.emitted_cycle = Some(k);
                    let [a, b] = self.joints;
                    let (Some((q1, qd1, _)), Some((q2, qd2, _))) = (a.estimate, b.estimate) else {
                        return;
                    };
                    let echo = |i: usize| {
                        let t = self.joints[i].torques.map_or(0.0, |(_, est)| est);
                        self.cfg.joints[i].map.joint_torque(f64::from(t))
                    };
                    out.push(Rx::Sensor {
                        id: SensorId::JointState,
                        value: SensorValue::JointState {
                            q: [q1, q2],
                            tau_echo: echo(0),
                        },
                    });
                    out.push(Rx::Sensor {
                        id: SensorId::JointVelocity,
                        value: SensorValue::JointVelocity {
                            qd: [qd1, qd2],
                            tau_echo: echo(1),
                        },
                    });
                } else {
                    out.push(Rx::Other { id: frame.id });
                }
            }
            Message::Torques { target_nm, estimate_nm } => {
                let watching = matches!(self.mode, Mode::Enabling { .. } | Mode::Enabled);
                let jr = &mut self.joints[j];
                jr.torques = Some((target_nm, estimate_nm));
                jr.torque_frames = jr.torque_frames.saturating_add(1);
                // Not waiting for a Heartbeat to say CLOSED_LOOP_CONTROL: an
                // idle drive's Torque_Target is 0, what is sent until enabled.
                if watching {
                    let tol = MODE_TOLERANCE_NM + MODE_TOLERANCE_REL * jr.sent_nm.abs();
                    if (target_nm - jr.sent_nm).abs() > tol || !target_nm.is_finite() {
                        jr.mode_mismatch += 1;
                    } else {
                        jr.mode_mismatch = 0;
                    }
                }
                out.push(Rx::Other { id: frame.id });
            }
            // What a host sends to a drive: another master on the bus.
            Message::Estop
            | Message::SetAxisState(_)
            | Message::SetControllerMode { .. }
            | Message::SetInputVel { .. }
            | Message::SetInputTorque(_)
            | Message::SetLimits { .. }
            | Message::Reboot(_)
            | Message::ClearErrors { .. }
            | Message::SetAxisNodeId(_) => out.push(Rx::ForeignMaster { id: frame.id }),
            Message::GetError { .. } | Message::Iq { .. } => out.push(Rx::Other { id: frame.id }),
        }
    }

    fn fault(&self, j: usize, issue: DriveIssue) -> DriveFault {
        DriveFault {
            joint: j as u8 + 1,
            node: self.cfg.joints[j].node,
            issue,
        }
    }

    fn both(&self, tx: &mut TxList, m: Message) {
        for j in &self.cfg.joints {
            tx.push(encode(j.node, &m));
        }
    }
}

impl JointBackend for Odrive {
    fn kind(&self) -> JointsKind {
        JointsKind::Odrive
    }

    fn classify(&mut self, frame: &Frame, cycle: Option<u64>, out: &mut RxList) {
        let srx = matches!(
            frame.id,
            wire::SYNC_ID | wire::CONTROLLER_CMD_ID | wire::TORQUE_CMD_ID | wire::FORCE_SENSOR_ID | wire::PSD_CAMERA_ID
        );
        if frame.kind == FrameKind::Error || frame.extended || srx {
            out.push(self.sensors.classify(frame, cycle));
            return;
        }
        if matches!(
            frame.id,
            wire::JOINT_STATE_ID | wire::JOINT_VELOCITY_ID | wire::ECU_STATUS_ID
        ) {
            // An SRX-4CH ECU's frames have no meaning on a bus of drives.
            out.push(Rx::Other { id: frame.id });
            return;
        }
        let (node, cmd) = split_id(frame.id);
        let Some(j) = self.joint_of(node) else {
            if self.unexpected.is_none() {
                self.unexpected = Some((node, cmd));
            }
            out.push(Rx::Other { id: frame.id });
            return;
        };
        match decode(frame) {
            Ok((_, m)) => self.on_message(j, m, frame, cycle, out),
            Err(_) => out.push(Rx::Other { id: frame.id }),
        }
    }

    fn tick(&mut self, k: u64, tx: &mut TxList) -> Option<DriveFault> {
        let start = *self.start.get_or_insert(k);
        self.cycle = k;
        let t = self.cfg.period_s;
        let elapsed = (k - start) as f64 * t;
        let ms = |s: f64| (s * 1000.0).round().min(f64::from(u32::MAX)) as u32;
        // Errors and refusals, by the vendor's name.
        for j in 0..2 {
            let Some(h) = self.joints[j].heartbeat else { continue };
            if h.axis_error.is_err() {
                return Some(self.fault(
                    j,
                    DriveIssue::OdriveError {
                        error: h.axis_error.0,
                        state: h.axis_state.to_raw(),
                    },
                ));
            }
            if let Mode::Enabling { since } = self.mode {
                let refused = !matches!(h.procedure_result, ProcedureResult::Success | ProcedureResult::Busy);
                if self.joints[j].heartbeat_cycle > since && h.axis_state == AxisState::Idle && refused {
                    return Some(self.fault(
                        j,
                        DriveIssue::OdriveRefused {
                            state: h.axis_state.to_raw(),
                            result: h.procedure_result.to_raw(),
                        },
                    ));
                }
            }
            if self.mode == Mode::Enabled && h.axis_state != AxisState::ClosedLoopControl {
                return Some(self.fault(
                    j,
                    DriveIssue::OdriveLeftClosedLoop {
                        state: h.axis_state.to_raw(),
                    },
                ));
            }
            let jr = &self.joints[j];
            // While enabling only zero is sent: one Torque_Target that is not
            // zero is a drive that controls something else. Once enabled the
            // set point moves, and a frame may answer an older one.
            let in_row = if matches!(self.mode, Mode::Enabling { .. }) {
                1
            } else {
                MODE_MISMATCH_IN_ROW
            };
            if jr.mode_mismatch >= in_row {
                return Some(self.fault(
                    j,
                    DriveIssue::OdriveNotTorqueMode {
                        commanded_nm: jr.sent_nm,
                        target_nm: jr.torques.map_or(f32::NAN, |(target, _)| target),
                    },
                ));
            }
        }
        // Silence: no first Heartbeat within the answer timeout, or none for
        // three Heartbeat periods since.
        for j in 0..2 {
            let jr = &self.joints[j];
            if jr.heartbeat.is_none() {
                if elapsed >= self.cfg.answer_timeout_s {
                    return Some(self.fault(
                        j,
                        DriveIssue::NoAnswer {
                            waited_ms: ms(elapsed),
                            instead: self.unexpected.map(|(n, _)| n),
                        },
                    ));
                }
            } else {
                let since = (k - jr.heartbeat_cycle.max(start)) as f64 * t;
                if since > (3.0 * self.cfg.heartbeat_s).max(self.cfg.answer_timeout_s) {
                    return Some(self.fault(j, DriveIssue::Silent { since_ms: ms(since) }));
                }
            }
        }
        // A stray node once every joint has answered (before that, a silent
        // joint's NoAnswer names it as the node that answers instead).
        let all_answered = self.joints.iter().all(|j| j.heartbeat.is_some());
        if let Some((node, cmd)) = self.unexpected.filter(|_| all_answered) {
            return Some(DriveFault {
                joint: 0,
                node,
                issue: DriveIssue::UnexpectedNode { node, cmd },
            });
        }
        // The cyclic rates, once, over the answer timeout from the start.
        if !self.rates_checked && elapsed >= self.cfg.answer_timeout_s {
            self.rates_checked = true;
            let window = elapsed;
            let expect = |every: f64| ((window / every.max(t)).floor() * RATE_FRACTION).floor().max(1.0) as u32;
            for j in 0..2 {
                let jr = &self.joints[j];
                for (message, got, every) in [
                    ("Heartbeat", jr.heartbeats, self.cfg.heartbeat_s),
                    ("Get_Encoder_Estimates", jr.estimates, self.cfg.encoder_s),
                    ("Get_Torques", jr.torque_frames, self.cfg.torques_s),
                ] {
                    let expected = expect(every);
                    if got < expected {
                        return Some(self.fault(
                            j,
                            DriveIssue::SlowRate {
                                message,
                                got,
                                expected: (window / every.max(t)).floor() as u32,
                            },
                        ));
                    }
                }
            }
        }
        // The quick stop's end: idle once at rest (or after stop_max_s).
        if let Mode::QuickStop { since } = self.mode {
            let at_rest = self
                .joints
                .iter()
                .all(|j| j.estimate.is_some_and(|(_, qd, _)| qd.abs() < self.cfg.rest_qd));
            if at_rest || (k - since) as f64 * t >= self.cfg.stop_max_s {
                if !self.dry_run {
                    self.both(tx, Message::SetAxisState(AxisState::Idle));
                }
                self.mode = Mode::Idle;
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
        for (j, &tau_j) in tau.iter().enumerate() {
            let motor = if enable {
                self.cfg.joints[j].map.motor_torque(tau_j) as f32
            } else {
                0.0
            };
            self.joints[j].sent_nm = motor;
            tx.push(encode(self.cfg.joints[j].node, &Message::SetInputTorque(motor)));
        }
        Ok(())
    }

    fn command(&mut self, cmd: Command, _counter: u32, _ack_fault: u8, _auth: Option<&Authenticator>, tx: &mut TxList) {
        let now = self.cycle;
        match cmd {
            Command::None => {}
            Command::Enable => {
                for j in 0..2 {
                    self.joints[j].sent_nm = 0.0;
                    self.joints[j].mode_mismatch = 0;
                }
                self.both(tx, Message::SetInputTorque(0.0));
                self.both(
                    tx,
                    Message::SetControllerMode {
                        control: ControlMode::Torque,
                        input: InputMode::Passthrough,
                    },
                );
                self.both(tx, Message::SetAxisState(AxisState::ClosedLoopControl));
                self.mode = Mode::Enabling { since: now };
            }
            Command::Disable => {
                self.both(tx, Message::SetAxisState(AxisState::Idle));
                self.mode = Mode::Idle;
            }
            Command::ResetFaults => self.both(tx, Message::ClearErrors { identify: false }),
            Command::EmergencyStop => {
                self.both(tx, Message::Estop);
                self.mode = Mode::Estopped;
            }
            Command::QuickStop => {
                self.both(
                    tx,
                    Message::SetControllerMode {
                        control: ControlMode::Velocity,
                        input: InputMode::VelRamp,
                    },
                );
                self.both(
                    tx,
                    Message::SetInputVel {
                        vel_turns_s: 0.0,
                        torque_ff_nm: 0.0,
                    },
                );
                self.mode = Mode::QuickStop { since: now };
            }
        }
    }
}
