//! A CubeMars AK-series motor in MIT mode, emulated as its vendor documents it.
//!
//! One [`MitMotor`] per joint reads every frame sent to its motor id and
//! answers each with exactly one reply; [`MitMotor::joint_torque`] is the
//! torque it puts on the joint at the plant's present state, for the plant
//! to integrate at every internal step (the impedance law runs in the
//! motor at its own rate, far above the control loop's).
//!
//! Behaviours and the document each follows ("manual": CubeMars AK Series
//! Actuator Driver Manual, chapter "MIT mode"; "firmware": the MIT
//! mini-cheetah motor controller, whose CAN protocol MIT mode is):
//!
//! - **Special frames** (manual, "enter/exit motor mode, set zero"):
//!   `FF..FC` enters motor mode, `FF..FD` exits it (phases open, no
//!   torque), `FF..FE` makes the present position zero. At power-up the
//!   motor is out of motor mode.
//! - **One reply per frame** (manual, "MIT mode reply"; firmware,
//!   `onMsgReceived` answers every frame): every frame to the motor's id,
//!   special or command, in or out of motor mode, gets one reply on the
//!   master id with the motor id in byte 0. A frame of another length gets
//!   none (the firmware reads only 8-byte frames).
//! - **The command** (manual, "MIT mode control command"): the motor
//!   applies `kp (p_des - p) + kd (v_des - v) + t_ff` in motor mode only;
//!   out of motor mode a command is answered but not applied.
//! - **Saturation** (manual, range table; firmware `float_to_uint`): every
//!   field arrives clamped to the model's ranges by the packing itself, and
//!   the applied torque is clamped to `T_MIN..T_MAX`.
//! - **No watchdog** (manual: no command timeout in MIT mode; firmware: the
//!   last command is held): the motor applies the last command for ever.
//!   When the controller dies, a torque-only command keeps its last torque:
//!   only power removed from the motors (an E-stop relay or contactor in
//!   the motor supply) or the builder's own watchdog stops the arm. See
//!   docs/backends/mit.md.
//! - **Faults** (manual, "error code" table): a fault (injected by tests,
//!   [`MitMotor::inject_fault`]) stops the torque and is reported in byte 7
//!   of every reply; the manual does not say how one clears, so the
//!   emulation clears it on exit motor mode (the power cycle a builder
//!   would do).
//! - **Temperature** (manual, reply byte 6): reported; not modelled (a
//!   constant driver temperature).
//!
//! [`MitArm`] is the bus side: two motors on the plant (`crate::world`),
//! and the force sensor and PSD camera, which stay SRX-4CH nodes answering
//! each Sync (`dbc/srx4ch.dbc`). On `Sync(k)` the physics advances to
//! t = (k - k0) T (lockstep; paced by the wall clock: to the Sync's bus
//! stamp, [`super::SyncClock`]), every internal step with the torque the
//! motors apply at that step's state (the damping of a quick stop follows
//! the velocity); then `ForceSensor` and `PsdCamera` of cycle k go out. A
//! frame to a motor's id is answered at once, on the master id.
//!
//! The joint <-> motor mapping is the experiment file's: the motor output
//! turns `gear_ratio` times per joint turn in the sense `direction`, and
//! reads 0 at the joint angle `zero_offset_rad` (until a set-zero).

use super::{EmulatedArm, SyncClock};
use crate::config::SimConfig;
use crate::world::World;
use srx_arm::model::Vec2;
use srx_driver::frame::{Frame, FrameKind, TimedFrame, Timestamp};
use srx_driver::messages::{self, Message};
use srx_drives::mit::{
    Command, Limits, MitError, MotorError, MotorFrame, Reply, ReplyBytes, Special, decode_command, encode_reply,
};

/// The driver temperature every reply reports \[degC\] (not modelled).
pub const DRIVER_TEMPERATURE_C: i8 = 30;

/// How one motor sits on its joint, and its model's limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MitJoint {
    /// The motor's CAN id.
    pub motor_id: u8,
    /// Motor output turns per joint turn (1: the joint on the actuator's output).
    pub gear_ratio: f64,
    /// +1 or -1: the motor's positive sense on the joint.
    pub direction: f64,
    /// The joint angle at which the motor reads 0 \[rad\].
    pub zero_offset_rad: f64,
    /// The model's MIT-mode ranges.
    pub limits: Limits,
}

/// What one frame did to the motor, beside the reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Received {
    /// A special frame, acted on.
    Special(Special),
    /// A command, held (applied if in motor mode).
    Command(Command),
}

/// What a test can break in one emulated motor (a fake motor for the
/// conformance suite: one rule of the manual broken).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MitInjection {
    /// Exit motor mode is answered but ignored: the motor keeps applying
    /// its command (the torque-off rule broken).
    IgnoresExit,
    /// A watchdog the manual does not have: the command is dropped (zero
    /// torque) once this many Syncs passed without a frame to the motor.
    DropsCommandAfterSyncs(u32),
}

/// One emulated MIT-mode motor.
#[derive(Clone, Debug)]
pub struct MitMotor {
    joint: MitJoint,
    injection: Option<MitInjection>,
    /// Syncs since the last frame to this motor (for [`MitInjection::DropsCommandAfterSyncs`]).
    quiet_syncs: u32,
    motor_mode: bool,
    command: Command,
    /// Motor-side offset: motor position = direction * gear * q - zero.
    zero: f64,
    fault: MotorError,
    frames: u64,
    replies: u64,
}

impl MitMotor {
    /// A motor at power-up: out of motor mode, no command, no fault.
    pub fn new(joint: MitJoint) -> MitMotor {
        MitMotor {
            zero: joint.direction * joint.gear_ratio * joint.zero_offset_rad,
            joint,
            injection: None,
            quiet_syncs: 0,
            motor_mode: false,
            command: Command::torque_only(0.0),
            fault: MotorError::NoFault,
            frames: 0,
            replies: 0,
        }
    }

    /// How the motor sits on its joint.
    pub fn joint(&self) -> &MitJoint {
        &self.joint
    }

    /// Whether the motor is in motor mode (applying its command).
    pub fn in_motor_mode(&self) -> bool {
        self.motor_mode
    }

    /// The command it holds.
    pub fn command(&self) -> Command {
        self.command
    }

    /// The fault it reports.
    pub fn fault(&self) -> MotorError {
        self.fault
    }

    /// Frames received for its id, and replies sent.
    pub fn counts(&self) -> (u64, u64) {
        (self.frames, self.replies)
    }

    /// Break one rule of the manual (tests, conformance).
    pub fn inject(&mut self, injection: MitInjection) {
        self.injection = Some(injection);
    }

    /// A Sync passed (the bus's clock): a motor with an injected watchdog
    /// drops its command after enough of them without a frame.
    pub fn on_sync(&mut self) {
        self.quiet_syncs = self.quiet_syncs.saturating_add(1);
        if let Some(MitInjection::DropsCommandAfterSyncs(n)) = self.injection
            && self.quiet_syncs >= n
        {
            self.command = Command::torque_only(0.0);
        }
    }

    /// Make the motor report `fault` and stop its torque (tests, conformance).
    pub fn inject_fault(&mut self, fault: MotorError) {
        self.fault = fault;
    }

    /// The motor's output position \[rad\] at joint angle `q`.
    pub fn motor_position(&self, q: f64) -> f64 {
        self.joint.direction * self.joint.gear_ratio * q - self.zero
    }

    /// The motor's output velocity \[rad/s\] at joint velocity `qd`.
    pub fn motor_velocity(&self, qd: f64) -> f64 {
        self.joint.direction * self.joint.gear_ratio * qd
    }

    /// The torque the motor applies at its output \[N m\] with the joint at
    /// `q`, `qd`: its command's impedance law clamped to T_MIN..T_MAX in
    /// motor mode without a fault, else 0.
    pub fn motor_torque(&self, q: f64, qd: f64) -> f64 {
        if !self.motor_mode || self.fault.is_fault() {
            return 0.0;
        }
        let c = self.command;
        let p = self.motor_position(q);
        let v = self.motor_velocity(qd);
        let tau = f64::from(c.kp) * (f64::from(c.position) - p)
            + f64::from(c.kd) * (f64::from(c.velocity) - v)
            + f64::from(c.torque);
        let t = self.joint.limits.torque;
        tau.clamp(f64::from(t.min), f64::from(t.max))
    }

    /// The torque on the joint \[N m\] (the motor's through the gear).
    pub fn joint_torque(&self, q: f64, qd: f64) -> f64 {
        self.joint.direction * self.joint.gear_ratio * self.motor_torque(q, qd)
    }

    /// Reads one frame sent to this motor's id with the joint at `q`, `qd`
    /// (the encoder's reading): acts on it and returns what it was and the
    /// one reply, or the error for a frame the motor ignores (no reply).
    pub fn receive(&mut self, data: &[u8], q: f64, qd: f64) -> Result<(Received, ReplyBytes), MitError> {
        self.frames += 1;
        self.quiet_syncs = 0;
        let what = match decode_command(data, &self.joint.limits)? {
            MotorFrame::Special(s) => {
                match s {
                    Special::EnterMotorMode => self.motor_mode = true,
                    Special::ExitMotorMode if self.injection == Some(MitInjection::IgnoresExit) => {}
                    Special::ExitMotorMode => {
                        self.motor_mode = false;
                        self.fault = MotorError::NoFault;
                    }
                    Special::SetZero => {
                        self.zero = self.joint.direction * self.joint.gear_ratio * q;
                    }
                }
                Received::Special(s)
            }
            MotorFrame::Command(c) => {
                self.command = c;
                Received::Command(c)
            }
        };
        self.replies += 1;
        Ok((what, self.reply(q, qd)))
    }

    /// The reply with the joint at `q`, `qd`: position, velocity, the torque
    /// applied now, the driver temperature and the fault code.
    pub fn reply(&self, q: f64, qd: f64) -> ReplyBytes {
        encode_reply(
            &Reply {
                motor_id: self.joint.motor_id,
                position: self.motor_position(q) as f32,
                velocity: self.motor_velocity(qd) as f32,
                torque: self.motor_torque(q, qd) as f32,
                temperature_c: Some(DRIVER_TEMPERATURE_C),
                error: Some(self.fault),
            },
            &self.joint.limits,
        )
    }
}

/// Frames the emulation did not answer, by reason (tests, the summary).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MitCounters {
    /// Frames to a motor id that are no MIT frame (wrong length): no reply.
    pub ignored: u64,
    /// Sensor frames that could not be encoded (the physics failed).
    pub encode_errors: u64,
}

/// The arm of two MIT-mode motors with its sensor nodes, on the bus.
#[derive(Clone, Debug)]
pub struct MitArm {
    world: World,
    motors: [MitMotor; 2],
    master_id: u32,
    clock: SyncClock,
    counters: MitCounters,
}

impl MitArm {
    /// The arm of a validated configuration ([`SimConfig::load`] checks
    /// `[arm]` and `[arm.mit]`), noise seeded with `seed`, in lockstep time.
    pub fn new(cfg: &SimConfig, seed: u64) -> MitArm {
        let mit = cfg.arm.mit(std::path::Path::new("[arm.mit]")).unwrap_or_default();
        // Validated: a known model, two joints.
        let limits = mit.limits().unwrap_or(srx_drives::mit::AK80_9.limits);
        let joint = |i: usize| {
            let j = cfg.arm.joint.get(i).copied();
            MitMotor::new(MitJoint {
                motor_id: j.map_or(i as u8 + 1, |j| j.node_id),
                gear_ratio: j.map_or(1.0, |j| j.gear_ratio),
                direction: j.map_or(1.0, |j| f64::from(j.direction)),
                zero_offset_rad: j.map_or(0.0, |j| j.zero_offset_rad),
                limits,
            })
        };
        MitArm {
            world: World::new(cfg, seed),
            motors: [joint(0), joint(1)],
            master_id: u32::from(mit.master_id),
            clock: SyncClock::new(cfg),
            counters: MitCounters::default(),
        }
    }

    /// Motor `j` (0: joint 1).
    pub fn motor(&self, j: usize) -> &MitMotor {
        &self.motors[j]
    }

    /// Motor `j`, mutably (fault injection).
    pub fn motor_mut(&mut self, j: usize) -> &mut MitMotor {
        &mut self.motors[j]
    }

    /// This arm with motor `j` breaking one rule of the manual.
    pub fn inject(mut self, j: usize, injection: MitInjection) -> MitArm {
        self.motors[j].inject(injection);
        self
    }

    /// What was not answered.
    pub fn counters(&self) -> MitCounters {
        self.counters
    }

    /// The torque the motors put on the joints now \[N m\].
    fn torque_now(&self) -> Vec2 {
        let q = self.world.plant().q();
        let qd = self.world.plant().qd();
        Vec2::new(
            self.motors[0].joint_torque(q[0], qd[0]),
            self.motors[1].joint_torque(q[1], qd[1]),
        )
    }

    fn on_motor_frame(&mut self, j: usize, f: &Frame, out: &mut dyn FnMut(Frame)) {
        let q = self.world.encoder_position();
        let qd = self.world.encoder_velocity();
        match self.motors[j].receive(f.data(), q[j], qd[j]) {
            Ok((_, reply)) => match Frame::new(self.master_id, reply.as_slice()) {
                Ok(r) => out(r),
                Err(_) => self.counters.encode_errors += 1,
            },
            Err(_) => self.counters.ignored += 1,
        }
    }

    /// Step the physics to `target`, each internal step with the torque the
    /// motors apply at its state (the motors' law runs far above the loop rate).
    fn advance_to_step(&mut self, target: u64) {
        while self.world.steps() < target {
            let tau = self.torque_now();
            self.world.step(&tau);
        }
    }

    fn on_sync(&mut self, k: u64, t: Timestamp, out: &mut dyn FnMut(Frame)) {
        let Some(target) = self.clock.on_sync(k, t) else {
            return;
        };
        self.advance_to_step(target);
        for m in &mut self.motors {
            m.on_sync();
        }
        let frames = self.world.sensor_node_frames(k);
        for f in frames {
            match f {
                Ok(f) => out(f),
                Err(_) => self.counters.encode_errors += 1,
            }
        }
    }
}

impl EmulatedArm for MitArm {
    /// A frame to a motor's id is answered at once on the master id; a
    /// Sync advances the physics and brings the sensor nodes' frames; other
    /// frames are ignored.
    fn handle(&mut self, frame: &TimedFrame, out: &mut dyn FnMut(Frame)) {
        let f = &frame.frame;
        if f.kind != FrameKind::Data || f.extended {
            return;
        }
        if let Some(j) = (0..2).find(|&j| u32::from(self.motors[j].joint().motor_id) == f.id) {
            self.on_motor_frame(j, f, out);
            return;
        }
        if f.id == messages::Sync::ID
            && let Ok(Message::Sync(s)) = messages::decode(f.id, f.data())
        {
            self.on_sync(s.cycle_raw(), frame.t, out);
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
        self.torque_now()
    }

    fn pace_by_wall_clock(&mut self) {
        self.clock.pace_by_wall_clock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_drives::mit::{AK80_9, decode_reply, encode_command, scale::step};

    fn joint(gear: f64, direction: f64) -> MitJoint {
        MitJoint {
            motor_id: 1,
            gear_ratio: gear,
            direction,
            zero_offset_rad: 0.5,
            limits: AK80_9.limits,
        }
    }

    fn cmd(c: Command) -> [u8; 8] {
        encode_command(&c, &AK80_9.limits).unwrap()
    }

    /// `dbc/cubemars-mit.dbc` reads the frames this emulation and the
    /// controller's backend exchange (srx-drives' codec) as they mean them.
    #[test]
    fn the_mit_dbc_decodes_the_codecs_frames_to_the_same_values() {
        use srx_driver::dbc::{Database, Lookup};
        let db = Database::parse(include_str!("../../../dbc/cubemars-mit.dbc")).unwrap();
        let value = |id: u32, data: &[u8], name: &str| -> f64 {
            let Ok(Lookup::Known(d)) = db.decode_data(id, false, data) else {
                panic!("id {id} unknown")
            };
            d.signals()
                .find(|s| s.name() == name)
                .unwrap_or_else(|| panic!("{name}"))
                .value
        };
        let c = Command {
            position: 1.25,
            velocity: -3.0,
            kp: 0.0,
            kd: 1.5,
            torque: 7.5,
        };
        let data = cmd(c);
        let close =
            |a: f64, b: f32, step: f32| assert!((a - f64::from(b)).abs() <= f64::from(step) / 2.0 + 1e-6, "{a} {b}");
        let l = AK80_9.limits;
        close(value(2, &data, "Position"), c.position, step(l.position, 16));
        close(value(2, &data, "Velocity"), c.velocity, step(l.velocity, 12));
        close(value(2, &data, "Kd"), c.kd, step(l.kd, 12));
        close(value(2, &data, "TorqueFF"), c.torque, step(l.torque, 12));
        assert_eq!(value(2, &data, "Kp"), 0.0);
        let mut m = MitMotor::new(MitJoint {
            motor_id: 2,
            ..joint(1.0, 1.0)
        });
        m.receive(&Special::EnterMotorMode.data(), 0.5, 0.0).unwrap();
        let (_, reply) = m.receive(&data, 1.5, 2.0).unwrap();
        let r = decode_reply(reply.as_slice(), &l).unwrap();
        assert_eq!(value(0, reply.as_slice(), "MotorId"), 2.0);
        assert!((value(0, reply.as_slice(), "Position2") - f64::from(r.position)).abs() < 1e-5);
        assert!((value(0, reply.as_slice(), "Velocity2") - f64::from(r.velocity)).abs() < 1e-5);
        assert!((value(0, reply.as_slice(), "Torque2") - f64::from(r.torque)).abs() < 1e-5);
        assert_eq!(
            value(0, reply.as_slice(), "Temperature"),
            f64::from(DRIVER_TEMPERATURE_C)
        );
    }

    #[test]
    fn a_command_before_enter_motor_mode_is_answered_but_not_applied() {
        let mut m = MitMotor::new(joint(1.0, 1.0));
        let (_, reply) = m.receive(&cmd(Command::torque_only(5.0)), 0.5, 0.0).unwrap();
        assert_eq!(m.joint_torque(0.5, 0.0), 0.0);
        let r = decode_reply(reply.as_slice(), &AK80_9.limits).unwrap();
        assert_eq!(r.motor_id, 1);
        assert!(r.torque.abs() <= step(AK80_9.limits.torque, 12));
        m.receive(&Special::EnterMotorMode.data(), 0.5, 0.0).unwrap();
        assert!((m.joint_torque(0.5, 0.0) - 5.0).abs() < 0.01);
        m.receive(&Special::ExitMotorMode.data(), 0.5, 0.0).unwrap();
        assert_eq!(m.joint_torque(0.5, 0.0), 0.0);
    }

    #[test]
    fn every_eight_byte_frame_gets_exactly_one_reply_and_others_none() {
        let mut m = MitMotor::new(joint(1.0, 1.0));
        for d in [
            Special::EnterMotorMode.data(),
            cmd(Command::damping(1.0)),
            Special::SetZero.data(),
        ] {
            m.receive(&d, 0.0, 0.0).unwrap();
        }
        assert_eq!(m.counts(), (3, 3));
        assert_eq!(
            m.receive(&[0; 6], 0.0, 0.0).unwrap_err(),
            MitError::CommandLength { len: 6 }
        );
        assert_eq!(m.counts(), (4, 3));
    }

    #[test]
    fn the_command_is_held_for_ever_there_is_no_watchdog() {
        let mut m = MitMotor::new(joint(1.0, 1.0));
        m.receive(&Special::EnterMotorMode.data(), 0.0, 0.0).unwrap();
        m.receive(&cmd(Command::torque_only(-4.0)), 0.0, 0.0).unwrap();
        // However long no frame comes, the torque stays (time is not an input).
        assert!((m.joint_torque(1.0, 2.0) + 4.0).abs() < 0.01);
    }

    #[test]
    fn the_torque_saturates_at_the_models_limit_and_goes_through_gear_and_direction() {
        let mut m = MitMotor::new(joint(2.0, -1.0));
        m.receive(&Special::EnterMotorMode.data(), 0.0, 0.0).unwrap();
        m.receive(&cmd(Command::damping(5.0)), 0.0, 0.0).unwrap();
        // Joint at 10 rad/s: motor at -20 rad/s, kd 5 asks +100 N m, clamped to 18;
        // on the joint -2 * 18.
        assert!((m.motor_torque(0.0, 10.0) - 18.0).abs() < 1e-6);
        assert!((m.joint_torque(0.0, 10.0) + 36.0).abs() < 1e-6);
    }

    #[test]
    fn positions_read_from_the_zero_offset_until_a_set_zero() {
        let mut m = MitMotor::new(joint(2.0, 1.0));
        assert!((m.motor_position(0.5)).abs() < 1e-12);
        assert!((m.motor_position(1.0) - 1.0).abs() < 1e-12);
        m.receive(&Special::SetZero.data(), 1.0, 0.0).unwrap();
        assert!(m.motor_position(1.0).abs() < 1e-12);
    }

    #[test]
    fn a_fault_stops_the_torque_is_reported_and_clears_on_exit() {
        let mut m = MitMotor::new(joint(1.0, 1.0));
        m.receive(&Special::EnterMotorMode.data(), 0.0, 0.0).unwrap();
        m.receive(&cmd(Command::torque_only(3.0)), 0.0, 0.0).unwrap();
        m.inject_fault(MotorError::OverTemperature);
        assert_eq!(m.joint_torque(0.0, 0.0), 0.0);
        let (_, reply) = m.receive(&cmd(Command::torque_only(3.0)), 0.0, 0.0).unwrap();
        let r = decode_reply(reply.as_slice(), &AK80_9.limits).unwrap();
        assert_eq!(r.error, Some(MotorError::OverTemperature));
        m.receive(&Special::ExitMotorMode.data(), 0.0, 0.0).unwrap();
        assert_eq!(m.fault(), MotorError::NoFault);
    }
}
