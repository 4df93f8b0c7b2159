//! Two ODrive drives (firmware 0.6, CANSimple) on the simulated arm, driven
//! by the same plant and sensors ([`World`]) as the SRX-4CH emulation.
//!
//! Each behaviour follows a section of ODrive's documentation for firmware
//! 0.6 (cited inline as "docs: ..."):
//!
//! - ids `node << 5 | cmd`, little-endian layouts (docs: "CAN Protocol" >
//!   "Frame format", "Messages"): [`srx_drives::odrive`];
//! - cyclic messages at `axis0.config.can.heartbeat_msg_rate_ms`,
//!   `encoder_msg_rate_ms`, `torques_msg_rate_ms` (docs: "CAN Protocol" >
//!   "Cyclic messages"), here `[arm.odrive]`'s; a remote (RTR) frame of a
//!   `Get_*` id is answered at once (docs: "CAN Protocol" > "Messages");
//! - the state machine (docs: "Commands" > "State machine", API reference
//!   `AxisState`, `ProcedureResult`): IDLE -> CLOSED_LOOP_CONTROL on
//!   `Set_Axis_State`; refused (stays IDLE) while errors are active
//!   (`INVALID_STATE`) or when the motor is not calibrated (`NOT_CALIBRATED`);
//! - errors (API reference `ODriveError`): any error disarms the axis to
//!   IDLE; `Estop` sets `ESTOP_REQUESTED`; `Clear_Errors` clears them;
//! - the watchdog (docs: "Commands" > "Watchdog timer";
//!   `axis0.config.watchdog_timeout`): every message addressed to the axis
//!   feeds it; in CLOSED_LOOP_CONTROL it disarms the axis with
//!   `WATCHDOG_TIMER_EXPIRED` when not fed for the timeout;
//! - control (docs: "Control modes", "Input modes"): TORQUE_CONTROL /
//!   PASSTHROUGH applies `Set_Input_Torque` \[N m at the motor\];
//!   VELOCITY_CONTROL / VEL_RAMP ramps the set point at `vel_ramp_rate` and
//!   applies vel_gain (v_set - v) + torque feed-forward; POSITION_CONTROL
//!   (only with an injected stuck mode) pos_gain and vel_gain on input_pos;
//!   every torque is clamped to the motor's limit (the plant's
//!   `torque_max_nm` through the gear: `current_lim` times the torque
//!   constant), `Get_Torques` reports the clamped set point as
//!   Torque_Target and the applied torque as Torque_Estimate (an ideal
//!   current loop);
//! - the gearbox and direction ([`JointMap`]): joint torque = direction gear
//!   motor torque; the encoder reads the motor's turns.
//!
//! The force sensor and the PSD camera stay nodes of their own on the same
//! bus and answer every Sync as the SRX-4CH's do (`dbc/srx4ch.dbc`, sealed
//! with the cycle); the Sync is the plant's clock (lockstep: the physics
//! advances one period per Sync; paced by the wall clock: to the Sync's bus
//! stamp, [`super::SyncClock`]; the drives' cyclic messages go out at the
//! Syncs at which they fall due).

use super::{EmulatedArm, SyncClock};
use crate::config::SimConfig;
use crate::plant::v2;
use crate::world::World;
use srx_arm::experiment::joints::ArmOdrive;
use srx_arm::model::Vec2;
use srx_driver::frame::{Frame, FrameKind, TimedFrame, Timestamp};
use srx_driver::messages;
use srx_drives::JointMap;
use srx_drives::odrive::{
    AxisError, AxisState, ControlMode, Heartbeat, InputMode, Message, OdriveError, ProcedureResult, cmd, decode,
    encode, split_id,
};

/// Velocity gain of VELOCITY_CONTROL \[N m per turn/s\] (the drive's
/// `controller.config.vel_gain`; a tuned value for a geared joint).
pub const VEL_GAIN_NM_PER_TURN_S: f64 = 0.5;
/// Position gain of POSITION_CONTROL \[(turn/s) per turn\] (`pos_gain`, ODrive's default 20).
pub const POS_GAIN: f64 = 20.0;

/// What a test can break in one emulated drive (a bad input, a broken rule).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Injection {
    /// The drive sends nothing and ignores everything (unpowered, unwired).
    Silent,
    /// The drive starts with these `ODriveError` bits active.
    ErrorAtStart(u32),
    /// The drive answers at this node id instead of the configured one.
    NodeId(u8),
    /// The drive ignores `Set_Controller_Mode` and stays in this control mode.
    StuckInMode(ControlMode),
    /// The motor is not calibrated: CLOSED_LOOP_CONTROL is refused.
    NotCalibrated,
    /// The drive's watchdog is off (`enable_watchdog = False`).
    NoWatchdog,
    /// Estop is ignored.
    IgnoresEstop,
    /// Errors are not reported in the Heartbeat (always 0).
    HidesErrors,
}

/// One emulated axis.
#[derive(Clone, Debug)]
pub struct OdriveAxis {
    node: u8,
    map: JointMap,
    /// The motor's torque limit \[N m\].
    torque_max: f64,
    state: AxisState,
    error: u32,
    disarm_reason: u32,
    procedure: ProcedureResult,
    control: ControlMode,
    input: InputMode,
    input_torque: f64,
    input_vel: f64,
    torque_ff: f64,
    input_pos: f64,
    vel_setpoint: f64,
    /// Torque_Target and the applied torque \[N m at the motor\].
    target: f64,
    applied: f64,
    last_fed_s: f64,
    injections: [Option<Injection>; 4],
    torque_constant: f64,
}

impl OdriveAxis {
    fn has(&self, f: impl Fn(&Injection) -> bool) -> bool {
        self.injections.iter().flatten().any(f)
    }
    fn silent(&self) -> bool {
        self.has(|i| *i == Injection::Silent)
    }
    /// The node id it answers at.
    pub fn node(&self) -> u8 {
        self.injections
            .iter()
            .flatten()
            .find_map(|i| match i {
                Injection::NodeId(n) => Some(*n),
                _ => None,
            })
            .unwrap_or(self.node)
    }
    /// Its axis state.
    pub fn state(&self) -> AxisState {
        self.state
    }
    /// Its active errors.
    pub fn error(&self) -> AxisError {
        AxisError(self.error)
    }
    /// Its control mode.
    pub fn control_mode(&self) -> ControlMode {
        self.control
    }
    /// The torque it applies \[N m at the motor\].
    pub fn applied_nm(&self) -> f64 {
        self.applied
    }

    /// Disarm with `bits` (docs: API reference `ODriveError`: any error disarms to IDLE).
    fn disarm(&mut self, bits: u32) {
        self.error |= bits;
        self.disarm_reason = bits;
        self.state = AxisState::Idle;
        self.applied = 0.0;
        self.target = 0.0;
    }

    fn heartbeat(&self) -> Message {
        Message::Heartbeat(Heartbeat {
            axis_error: AxisError(if self.has(|i| *i == Injection::HidesErrors) {
                0
            } else {
                self.error
            }),
            axis_state: self.state,
            procedure_result: self.procedure,
            trajectory_done: true,
        })
    }

    /// The motor torque for the current state at motor position `pos` and
    /// velocity `vel` \[turns, turns/s\], with the set point ramped over `dt`.
    fn torque(&mut self, pos: f64, vel: f64, dt: f64, ramp: f64) -> f64 {
        if self.state != AxisState::ClosedLoopControl {
            self.target = 0.0;
            self.applied = 0.0;
            return 0.0;
        }
        let raw = match self.control {
            ControlMode::Torque => self.input_torque,
            ControlMode::Velocity => {
                let step = ramp * dt;
                let goal = self.input_vel;
                self.vel_setpoint = if self.input == InputMode::VelRamp {
                    self.vel_setpoint + (goal - self.vel_setpoint).clamp(-step, step)
                } else {
                    goal
                };
                VEL_GAIN_NM_PER_TURN_S * (self.vel_setpoint - vel) + self.torque_ff
            }
            ControlMode::Position => {
                let v_set = POS_GAIN * (self.input_pos - pos);
                VEL_GAIN_NM_PER_TURN_S * (v_set - vel)
            }
            ControlMode::Voltage | ControlMode::Other(_) => 0.0,
        };
        self.target = raw.clamp(-self.torque_max, self.torque_max);
        self.applied = self.target;
        self.applied
    }
}

/// The arm of two emulated ODrives (see the module's guide).
#[derive(Clone, Debug)]
pub struct OdriveArm {
    world: World,
    axes: [OdriveAxis; 2],
    timing: ArmOdrive,
    clock: SyncClock,
    /// Next due time of heartbeat, encoder, torques per axis \[s\].
    due: [[f64; 3]; 2],
    /// A node that is no joint sends a Heartbeat (a test's stray device).
    extra_node: Option<u8>,
    frames_in: u64,
}

impl OdriveArm {
    /// The arm of a validated configuration with `[arm] joints = "odrive"`;
    /// noise seeded with `seed`. The physics keeps lockstep time (one period
    /// per Sync) until [`EmulatedArm::pace_by_wall_clock`].
    pub fn new(cfg: &SimConfig, seed: u64) -> OdriveArm {
        let axis = |j: usize| {
            let d = cfg.arm.joint.get(j).copied();
            let map = d.map_or(JointMap::DIRECT, |d| JointMap {
                gear: d.gear_ratio,
                direction: f64::from(d.direction),
                zero_offset: d.zero_offset_rad,
            });
            OdriveAxis {
                node: d.map_or(j as u8, |d| d.node_id),
                torque_max: cfg.plant.torque_max_nm[j] / map.gear,
                map,
                state: AxisState::Idle,
                error: 0,
                disarm_reason: 0,
                procedure: ProcedureResult::Success,
                control: ControlMode::Position,
                input: InputMode::Passthrough,
                input_torque: 0.0,
                input_vel: 0.0,
                torque_ff: 0.0,
                input_pos: 0.0,
                vel_setpoint: 0.0,
                target: 0.0,
                applied: 0.0,
                last_fed_s: 0.0,
                injections: [None; 4],
                // A 100 KV motor's 8.27 / KV when the file gives none.
                torque_constant: d.and_then(|d| d.torque_constant_nm_per_a).unwrap_or(0.0827),
            }
        };
        OdriveArm {
            world: World::new(cfg, seed),
            axes: [axis(0), axis(1)],
            timing: cfg.arm.odrive,
            clock: SyncClock::new(cfg),
            due: [[0.0; 3]; 2],
            extra_node: None,
            frames_in: 0,
        }
    }

    /// Break one rule of joint `joint` (0 or 1) (tests: bad inputs, a fake drive).
    pub fn inject(mut self, joint: usize, what: Injection) -> Self {
        let a = &mut self.axes[joint.min(1)];
        if let Some(slot) = a.injections.iter_mut().find(|s| s.is_none()) {
            *slot = Some(what);
        }
        match what {
            Injection::ErrorAtStart(bits) => a.disarm(bits),
            Injection::StuckInMode(m) => a.control = m,
            _ => {}
        }
        self
    }

    /// A device that is no joint sends Heartbeats at node `node` too.
    pub fn with_extra_node(mut self, node: u8) -> Self {
        self.extra_node = Some(node);
        self
    }

    /// The two axes.
    pub fn axes(&self) -> &[OdriveAxis; 2] {
        &self.axes
    }

    fn now(&self) -> f64 {
        self.world.time()
    }

    fn motor_state(&self) -> [(f64, f64); 2] {
        let q = self.world.encoder_position();
        let qd = self.world.encoder_velocity();
        [0, 1].map(|j| {
            let m = self.axes[j].map;
            (m.motor_turns(q[j]), m.motor_velocity(qd[j]))
        })
    }

    /// Advance the physics to internal step `target`, each step's torque from
    /// the axes' control (the velocity ramp needs it per step), the
    /// watchdog checked per period.
    fn advance_to_step(&mut self, target: u64) {
        let dt = self.world.dt();
        let ramp = self.timing.vel_ramp_rate_turns_s2;
        while self.world.steps() < target {
            let now = self.now();
            for a in &mut self.axes {
                let watched = !a.has(|i| *i == Injection::NoWatchdog);
                if watched
                    && a.state == AxisState::ClosedLoopControl
                    && now - a.last_fed_s > self.timing.watchdog_timeout_s
                {
                    a.disarm(OdriveError::WATCHDOG_TIMER_EXPIRED);
                }
            }
            let pos = self.world.plant().q();
            let vel = self.world.plant().qd();
            let mut tau = Vec2::zeros();
            for j in 0..2 {
                let m = self.axes[j].map;
                let motor = self.axes[j].torque(m.motor_turns(pos[j]), m.motor_velocity(vel[j]), dt, ramp);
                tau[j] = m.joint_torque(motor);
            }
            self.world.step(&tau);
        }
    }

    fn on_sync(&mut self, k: u64, t: Timestamp, out: &mut dyn FnMut(Frame)) {
        let first = self.clock.cycle().is_none();
        let Some(target) = self.clock.on_sync(k, t) else {
            return;
        };
        if first {
            // The drives' time starts with the first Sync: fed and due now.
            for a in &mut self.axes {
                a.last_fed_s = 0.0;
            }
        }
        self.advance_to_step(target);
        self.send_sensor_nodes(k, out);
        let t = self.now();
        let every = [
            f64::from(self.timing.heartbeat_ms) / 1000.0,
            f64::from(self.timing.encoder_ms) / 1000.0,
            f64::from(self.timing.torques_ms) / 1000.0,
        ];
        let motor = self.motor_state();
        // Within one Sync: Heartbeat, Get_Torques, then Get_Encoder_Estimates,
        // so the joint samples that complete a cycle carry a current echo.
        #[allow(clippy::needless_range_loop)] // j indexes axes, due and motor alike
        for j in 0..2 {
            if self.axes[j].silent() {
                continue;
            }
            let node = self.axes[j].node();
            for (i, order) in [0usize, 2, 1].into_iter().enumerate() {
                let _ = i;
                if t + 1e-9 < self.due[j][order] {
                    continue;
                }
                self.due[j][order] = if self.due[j][order] + every[order] <= t {
                    t + every[order]
                } else {
                    self.due[j][order] + every[order]
                };
                let m = match order {
                    0 => self.axes[j].heartbeat(),
                    1 => Message::EncoderEstimates {
                        pos_turns: motor[j].0 as f32,
                        vel_turns_s: motor[j].1 as f32,
                    },
                    _ => Message::Torques {
                        target_nm: self.axes[j].target as f32,
                        estimate_nm: self.axes[j].applied as f32,
                    },
                };
                out(encode(node, &m));
            }
        }
        if let Some(n) = self.extra_node {
            if (t / every[0]).fract() < self.clock.period_s() / every[0] {
                out(encode(n, &self.axes[0].heartbeat()));
            }
        }
    }

    fn send_sensor_nodes(&mut self, k: u64, out: &mut dyn FnMut(Frame)) {
        // Values clamped into their ranges encode.
        for f in self.world.sensor_node_frames(k).into_iter().flatten() {
            out(f);
        }
    }

    // The injections are checked inside the arms, beside the behaviour they break.
    #[allow(clippy::collapsible_match)]
    fn on_axis_frame(&mut self, j: usize, frame: &Frame, out: &mut dyn FnMut(Frame)) {
        let now = self.now();
        let (pos, vel) = self.motor_state()[j];
        let a = &mut self.axes[j];
        if a.silent() {
            return;
        }
        // docs: "Watchdog timer": every message to the axis feeds it.
        a.last_fed_s = now;
        let node = a.node();
        if frame.kind == FrameKind::Remote {
            let (_, c) = split_id(frame.id);
            let m = match c {
                cmd::HEARTBEAT => Some(a.heartbeat()),
                cmd::GET_ENCODER_ESTIMATES => Some(Message::EncoderEstimates {
                    pos_turns: pos as f32,
                    vel_turns_s: vel as f32,
                }),
                cmd::GET_TORQUES => Some(Message::Torques {
                    target_nm: a.target as f32,
                    estimate_nm: a.applied as f32,
                }),
                cmd::GET_IQ => Some(Message::Iq {
                    setpoint_a: (a.target / a.torque_constant) as f32,
                    measured_a: (a.applied / a.torque_constant) as f32,
                }),
                cmd::GET_ERROR => Some(Message::GetError {
                    active_errors: AxisError(a.error),
                    disarm_reason: AxisError(a.disarm_reason),
                }),
                _ => None,
            };
            if let Some(m) = m {
                out(encode(node, &m));
            }
            return;
        }
        let Ok((_, m)) = decode(frame) else { return };
        match m {
            Message::SetInputTorque(t) if t.is_finite() => a.input_torque = f64::from(t),
            Message::SetInputVel {
                vel_turns_s,
                torque_ff_nm,
            } if vel_turns_s.is_finite() && torque_ff_nm.is_finite() => {
                a.input_vel = f64::from(vel_turns_s);
                a.torque_ff = f64::from(torque_ff_nm);
            }
            Message::SetControllerMode { control, input } => {
                if !a.has(|i| matches!(i, Injection::StuckInMode(_))) {
                    if control == ControlMode::Velocity && a.control != ControlMode::Velocity {
                        // docs: "Control modes": the ramp starts from the speed now.
                        a.vel_setpoint = vel;
                    }
                    if control == ControlMode::Position {
                        a.input_pos = pos;
                    }
                    a.control = control;
                    a.input = input;
                }
            }
            Message::SetAxisState(AxisState::ClosedLoopControl) => {
                if a.error != 0 {
                    a.procedure = ProcedureResult::InvalidState;
                } else if a.has(|i| *i == Injection::NotCalibrated) {
                    a.procedure = ProcedureResult::NotCalibrated;
                } else {
                    a.procedure = ProcedureResult::Success;
                    a.state = AxisState::ClosedLoopControl;
                    a.vel_setpoint = vel;
                }
            }
            Message::SetAxisState(AxisState::Idle) => {
                a.state = AxisState::Idle;
                a.applied = 0.0;
                a.target = 0.0;
            }
            Message::SetAxisState(_) => a.procedure = ProcedureResult::InvalidState,
            Message::Estop => {
                if !a.has(|i| *i == Injection::IgnoresEstop) {
                    a.disarm(OdriveError::ESTOP_REQUESTED);
                }
            }
            Message::ClearErrors { .. } => {
                a.error = 0;
                a.procedure = ProcedureResult::Success;
            }
            Message::Reboot(0) => {
                a.state = AxisState::Idle;
                a.error = 0;
                a.control = ControlMode::Position;
            }
            _ => {}
        }
    }
}

impl EmulatedArm for OdriveArm {
    fn handle(&mut self, frame: &TimedFrame, out: &mut dyn FnMut(Frame)) {
        self.frames_in += 1;
        let f = &frame.frame;
        if f.extended || !matches!(f.kind, FrameKind::Data | FrameKind::Remote) {
            return;
        }
        if f.id == messages::Sync::ID {
            if let Ok(messages::Message::Sync(s)) = messages::decode(f.id, f.data()) {
                self.on_sync(s.cycle_raw(), frame.t, out);
            }
            return;
        }
        let (node, _) = split_id(f.id);
        if let Some(j) = (0..2).find(|&j| self.axes[j].node() == node) {
            self.on_axis_frame(j, f, out);
        }
    }

    fn finished(&self) -> bool {
        self.clock.finished(self.world.time())
    }

    fn world(&self) -> &World {
        &self.world
    }

    fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    fn joint_torque(&self) -> Vec2 {
        v2([0, 1].map(|j| self.axes[j].map.joint_torque(self.axes[j].applied)))
    }

    fn pace_by_wall_clock(&mut self) {
        self.clock.pace_by_wall_clock();
    }
}
