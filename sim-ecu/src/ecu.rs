//! The arm ECU's behaviour on the bus, as a pure state machine.
//!
//! [`SimEcu::handle`] takes one received frame and emits the frames the ECU
//! sends in answer through a callback; [`SimEcu::poll`] lets time pass
//! without a frame (realtime clock only). No I/O, no allocation, no locks:
//! the I/O shell is [`crate::run()`]. `docs/ecu-contract.md` is the contract
//! this implements, rule by rule.
//!
//! # The cycle
//!
//! On `Sync(k)` the ECU
//! 1. (lockstep) advances the physics to t = (k - k0) T with the torque it
//!    holds, k0 being the first cycle it saw (experiment time starts at the
//!    first Sync); (realtime) advances it to the frame's receive time;
//! 2. sends `EcuStatus` when one is due (every 100 ms of ECU time, and after
//!    a change made by a command);
//! 3. sends `JointState`, `JointVelocity`, `ForceSensor`, `PsdCamera`, in
//!    that order, each sealed with cycle k (AliveCounter = k mod 16, CRC).
//!    `JointState.TauEcho1` and `JointVelocity.TauEcho2` (the torque echo)
//!    are the torque the amplifiers apply at the sample instant (after
//!    saturation; the braking torque in QuickStop; zero when not applying).
//!
//! Before the first Sync the physics stands still.
//!
//! # Torque commands
//!
//! A `TorqueCmd` is applied only if its CRC is right, its AliveCounter is the
//! current cycle mod 16 and no command was accepted for this cycle yet, the
//! ECU is Enabled, Enable = On and |tau_i| is within `plant.command_limit_nm`.
//! Rejections are counted per reason (EcuStatus RejectedCrc, RejectedCounter,
//! RejectedState, RejectedLimit, RejectedAuth; saturating at 127 on the wire). A rejected
//! command changes nothing: the torque held so far stays until the watchdog.
//! A valid command with Enable = Off sets zero torque and feeds the watchdog.
//!
//! # Authentication (`--key`, [`SimEcu::with_key`])
//!
//! With a key, a TorqueCmd whose `Mac` is not the CMAC for the current Sync
//! cycle, or a second one for a cycle already answered, is rejected
//! (RejectedAuth) right after the CRC check: a forged frame, a replayed
//! frame from an earlier cycle, a late one, a frame from a node without the
//! key. A ControllerCmd whose `Mac` does not match the counter its Sequence
//! stands for, or whose counter is not above the last accepted one (at most
//! 255 ahead), is rejected the same way (`srx_driver::secoc::CounterWindow`);
//! the repeat rule below is then not needed. No such frame alone changes the
//! state. Without a key, ControllerCmd's `Mac` must be 0 (RejectedCrc).
//!
//! # Commands (`ControllerCmd`, E2E protected)
//!
//! A wrong length, a wrong CRC or (without a key) Mac != 0 is rejected (RejectedCrc); an
//! AliveCounter that is not Sequence mod 16 too (RejectedCounter). A repeat
//! (the Command and Sequence of the last accepted command) is dropped, except
//! EmergencyStop and QuickStop, which are always acted on. Enable needs Ready
//! and the arm at rest; ResetFaults needs Fault or Estop, AckFault equal to
//! the FaultCode and the arm at rest; otherwise they are refused
//! (RejectedState).
//!
//! # States
//!
//! Power-up: Fault with FaultCode PowerUp, latched until a deliberate reset.
//! Disable: Enabled -> Ready, torque off at once. QuickStop (command) and the
//! watchdog (CommandTimeout): Enabled -> QuickStop, braking, then Fault.
//! EmergencyStop: from Enabled -> QuickStop braking, then Estop; from any
//! other state -> Estop at once. The FaultCode keeps the first cause. A
//! sample that cannot be encoded (Internal) is a torque off at once.
//!
//! # Quick stop (SS1), on the ECU's own encoders
//!
//! With qd0 the encoder velocity when the stop begins, the velocity reference
//! is qd_ref(t) = qd0 max(0, 1 - t / T_stop), T_stop = max_i |qd0_i| /
//! `stop_decel`: the joint velocity vector shrinks uniformly, so the tip
//! brakes along its path. The torque is tau = `stop_kv` (qd_ref - qd),
//! clamped to the amplifier saturation, updated every internal step. It ends
//! with torque off and the stop's final state once t >= T_stop and the arm is
//! at rest, or at `stop_max_s` at the latest. TorqueCmds are not applied
//! meanwhile. `plant.stop = "coast"` turns the stop into a torque off at once
//! (the behaviour of protocol 1.0), for before/after measurements.
//!
//! # Watchdog
//!
//! While Enabled, `plant.watchdog_periods` (3) periods without a valid
//! command (counted from the last one, or from enabling) start a quick stop
//! that ends in Fault CommandTimeout. The deadline is checked inside the
//! physics, so a late or missing Sync cannot stretch it.

use crate::config::{SimConfig, StopMode};
use crate::plant::v2;
use crate::world::{World, WorldTruth};
use srx_arm::model::Vec2;
use srx_driver::codec::SignalSpec;
use srx_driver::frame::{Frame, FrameKind, TimedFrame, Timestamp};
use srx_driver::messages::{
    self, ControllerCmd, ControllerCmdCommand, EcuStatus, EcuStatusAtRest, EcuStatusFaultCode, EcuStatusState,
    EcuStatusTorqueActive, ForceSensor, ForceSensorStatus, JointState, JointVelocity, Message, PsdCamera,
    PsdCameraSpotValid, TorqueCmd, TorqueCmdEnable,
};
use srx_driver::secoc::{self, Authenticator, CounterWindow, Key};

/// Period of the cyclic EcuStatus frame \[s\].
pub const STATUS_PERIOD_S: f64 = 0.1;

/// How the ECU's physics keeps time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhysicsClock {
    /// Physics advances to t = k T on Sync(k), with the torque held:
    /// deterministic and as fast as the bus allows.
    Lockstep,
    /// Physics follows the bus clock (wall time) on its own schedule; a Sync
    /// samples the state at its receive time.
    Realtime,
}

/// Rejected commands and watchdog events, as EcuStatus reports them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// TorqueCmd or ControllerCmd with a wrong CRC or a wrong length, or (no
    /// key) a ControllerCmd with Mac != 0.
    pub rejected_crc: u32,
    /// TorqueCmd with an alive counter that is not the current cycle's, or a
    /// repeat; ControllerCmd whose AliveCounter is not Sequence mod 16.
    pub rejected_counter: u32,
    /// TorqueCmd with a torque beyond the command limit.
    pub rejected_limit: u32,
    /// TorqueCmd with Enable = On while the ECU was not Enabled; Enable or
    /// ResetFaults refused in the ECU's state.
    pub rejected_state: u32,
    /// With a key: TorqueCmd or ControllerCmd with a wrong MAC or a stale
    /// freshness value.
    pub rejected_auth: u32,
    /// Times the command watchdog fired.
    pub command_timeouts: u32,
    /// Frames this ECU could not encode (a non-finite value: the physics failed).
    pub encode_errors: u32,
}

/// The true state of the simulation and the ECU, for tests, plots and the demo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Truth {
    /// Plant, person and sensors; `t` is the experiment time since the first
    /// Sync, and `tau_applied` the motor torque the amplifiers apply from now
    /// on (the ECU's command after saturation, or its braking torque).
    pub world: WorldTruth,
    /// ECU state.
    pub state: EcuStatusState,
    /// ECU fault code.
    pub fault: EcuStatusFaultCode,
    /// The ECU's own judgement that the arm is at rest (EcuStatus AtRest).
    pub at_rest: bool,
    /// The last cycle number seen in a Sync.
    pub cycle: Option<u64>,
    /// Rejection and watchdog counters.
    pub counters: Counters,
}

/// A quick stop in progress.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Braking {
    /// Internal step at which it began.
    start_step: u64,
    /// Encoder velocity when it began \[rad/s\].
    qd0: Vec2,
    /// T_stop = max_i |qd0_i| / stop_decel \[s\].
    t_stop: f64,
    /// The state it ends in: Fault or Estop.
    then: EcuStatusState,
}

/// The quick-stop parameters of `[plant]`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct StopParams {
    mode: StopMode,
    decel: f64,
    kv: Vec2,
    max_steps: u64,
    rest_qd: f64,
}

/// The simulated arm ECU: the world plus the ECU's state machine.
#[derive(Clone, Debug)]
pub struct SimEcu {
    world: World,
    mode: PhysicsClock,
    period_s: f64,
    steps_per_period: u64,
    duration_s: f64,
    limit: Vec2,
    watchdog_steps: u64,
    stop: StopParams,
    state: EcuStatusState,
    fault: EcuStatusFaultCode,
    braking: Option<Braking>,
    /// Bus time of the first call (realtime status schedule).
    boot: Option<Timestamp>,
    /// First cycle seen, and its receive time.
    epoch: Option<(u64, Timestamp)>,
    cycle: Option<u64>,
    accepted_this_cycle: bool,
    last_valid_step: u64,
    tau_cmd: Vec2,
    counters: Counters,
    status_counter: u8,
    next_status_s: f64,
    /// Raw Command and Sequence of the last accepted ControllerCmd.
    last_command: Option<(u64, u64)>,
    /// Lockstep: a status to send with the next Sync (a state change by a command).
    status_pending: bool,
    /// With a key: the authenticator and the ControllerCmd counter window.
    auth: Option<(Authenticator, CounterWindow)>,
}

impl SimEcu {
    /// An ECU for a validated configuration ([`SimConfig::load`] validates),
    /// with noise seeded by `seed`, keeping time by `mode`.
    pub fn new(cfg: &SimConfig, seed: u64, mode: PhysicsClock) -> SimEcu {
        let period_s = cfg.period_s();
        let dt = cfg.internal_step_s();
        let steps_per_period = ((period_s / dt).round() as u64).max(1);
        let p = &cfg.plant;
        SimEcu {
            world: World::new(cfg, seed),
            mode,
            period_s,
            steps_per_period,
            duration_s: cfg.experiment.duration_s,
            limit: v2(p.command_limit_nm),
            watchdog_steps: u64::from(p.watchdog_periods) * steps_per_period,
            stop: StopParams {
                mode: p.stop,
                decel: p.stop_decel_rad_s2,
                kv: v2(p.stop_kv_nms_per_rad),
                max_steps: ((p.stop_max_s / dt).round() as u64).max(1),
                rest_qd: p.rest_qd_rad_s,
            },
            state: EcuStatusState::Init,
            fault: EcuStatusFaultCode::None,
            braking: None,
            boot: None,
            epoch: None,
            cycle: None,
            accepted_this_cycle: false,
            last_valid_step: 0,
            tau_cmd: Vec2::zeros(),
            counters: Counters::default(),
            status_counter: 0,
            next_status_s: 0.0,
            last_command: None,
            status_pending: false,
            auth: None,
        }
    }

    /// The same ECU, authenticating TorqueCmd and ControllerCmd with `key`
    /// (module doc, "Authentication").
    pub fn with_key(mut self, key: &Key) -> SimEcu {
        self.auth = Some((Authenticator::new(key), CounterWindow::new()));
        self
    }

    /// Whether the ECU authenticates commands.
    pub fn authenticates(&self) -> bool {
        self.auth.is_some()
    }

    /// The world (plant, person, sensors).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The world, mutably (tests that set up a state).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// How the ECU keeps time.
    pub fn mode(&self) -> PhysicsClock {
        self.mode
    }

    /// The control period T \[s\].
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The ECU state.
    pub fn state(&self) -> EcuStatusState {
        self.state
    }

    /// The ECU's fault code.
    pub fn fault(&self) -> EcuStatusFaultCode {
        self.fault
    }

    /// Whether the experiment's duration has passed since the first Sync.
    pub fn finished(&self) -> bool {
        // The controller's last cycle is N - 1 (t = (N - 1) T), so a lockstep
        // world never reaches t = duration: the half period is the margin.
        self.epoch.is_some() && self.world.time() >= self.duration_s - 0.5 * self.period_s
    }

    /// The true state.
    pub fn truth(&self) -> Truth {
        Truth {
            world: WorldTruth {
                tau_applied: self.applied(),
                ..self.world.truth()
            },
            state: self.state,
            fault: self.fault,
            at_rest: self.at_rest(),
            cycle: self.cycle,
            counters: self.counters,
        }
    }

    /// The ECU's judgement from its own encoders: every |qd_i| below `rest_qd`.
    pub fn at_rest(&self) -> bool {
        let qd = self.world.encoder_velocity();
        qd.iter().all(|v| v.abs() < self.stop.rest_qd)
    }

    /// The torque the amplifiers apply from now on, after saturation: the
    /// command in Enabled, the braking torque in QuickStop, zero otherwise.
    fn applied(&self) -> Vec2 {
        let plant = self.world.plant();
        match (self.state, self.braking) {
            (EcuStatusState::Enabled, _) => plant.saturate(&self.tau_cmd),
            (EcuStatusState::QuickStop, Some(b)) => plant.saturate(&self.brake_torque(&b)),
            _ => Vec2::zeros(),
        }
    }

    /// The quick stop's torque now: tau = kv (qd_ref - qd) with qd_ref(t) =
    /// qd0 max(0, 1 - t / T_stop) (the module docs' SS1 reference), before
    /// the amplifier saturation.
    fn brake_torque(&self, b: &Braking) -> Vec2 {
        let t = (self.world.steps() - b.start_step) as f64 * self.world.dt();
        let scale = if b.t_stop > 0.0 {
            (1.0 - t / b.t_stop).max(0.0)
        } else {
            0.0
        };
        let qd_ref = b.qd0 * scale;
        (qd_ref - self.world.encoder_velocity()).component_mul(&self.stop.kv)
    }

    /// Handle one received frame; frames to send go to `out`, in order.
    /// Frames the ECU does not listen to (its own, other nodes', unknown ids,
    /// remote and error frames) are ignored.
    pub fn handle(&mut self, frame: &TimedFrame, out: &mut impl FnMut(Frame)) {
        self.boot(frame.t, out);
        if self.mode == PhysicsClock::Realtime {
            self.advance_realtime(frame.t, out);
        }
        let f = &frame.frame;
        if f.kind != FrameKind::Data || f.extended {
            return;
        }
        match messages::decode(f.id, f.data()) {
            Ok(Message::Sync(s)) => self.on_sync(s.cycle_raw(), frame.t, out),
            Ok(Message::TorqueCmd(c)) => self.on_torque(&c),
            Ok(Message::ControllerCmd(c)) => self.on_command(&c, out),
            // A command of the wrong length is a broken command: an E2E failure.
            Err(_) if f.id == TorqueCmd::ID || f.id == ControllerCmd::ID => self.counters.rejected_crc += 1,
            _ => {}
        }
        self.status_if_due(frame.t, out);
    }

    /// Let time pass to `now` (bus time) without a frame. In realtime mode the
    /// physics, the watchdog, a quick stop and the status schedule follow; in
    /// lockstep mode time moves only with Sync and this does nothing.
    pub fn poll(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) {
        if self.mode == PhysicsClock::Lockstep {
            return;
        }
        self.boot(now, out);
        self.advance_realtime(now, out);
        self.status_if_due(now, out);
    }

    fn boot(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) {
        if self.boot.is_none() {
            self.boot = Some(now);
            // Latched until a deliberate reset: a power-up never enables by itself.
            self.state = EcuStatusState::Fault;
            self.fault = EcuStatusFaultCode::PowerUp;
            self.send_status(out);
            self.next_status_s = STATUS_PERIOD_S;
        }
    }

    /// Seconds on the status schedule: physics time in lockstep, bus time
    /// since boot in realtime.
    fn status_clock(&self, now: Timestamp) -> f64 {
        match self.mode {
            PhysicsClock::Lockstep => self.world.time(),
            PhysicsClock::Realtime => {
                let b = self.boot.unwrap_or(now);
                now.0.saturating_sub(b.0) as f64 * 1e-9
            }
        }
    }

    fn status_if_due(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) {
        let t = self.status_clock(now);
        if t + 1e-9 >= self.next_status_s {
            self.send_status(out);
            // Catch up without a burst after a long gap.
            while self.next_status_s <= t + 1e-9 {
                self.next_status_s += STATUS_PERIOD_S;
            }
        }
    }

    fn advance_realtime(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) {
        if let Some((_, t0)) = self.epoch {
            let secs = now.0.saturating_sub(t0.0) as f64 * 1e-9;
            let target = (secs / self.world.dt()).floor() as u64;
            self.advance_to_step(target, out);
        }
    }

    /// Step the physics to `target`, holding the torque, with the watchdog
    /// firing exactly at its deadline and a quick stop updating its torque
    /// every internal step.
    fn advance_to_step(&mut self, target: u64, out: &mut impl FnMut(Frame)) {
        loop {
            let now = self.world.steps();
            match (self.state, self.braking) {
                (EcuStatusState::Enabled, _) => {
                    let deadline = self.last_valid_step + self.watchdog_steps;
                    if now >= deadline {
                        self.counters.command_timeouts += 1;
                        self.begin_stop(EcuStatusFaultCode::CommandTimeout, EcuStatusState::Fault);
                        self.send_status(out);
                        continue;
                    }
                    if now >= target {
                        break;
                    }
                    let tau = self.tau_cmd;
                    self.world.advance_to_step(target.min(deadline), &tau);
                }
                (EcuStatusState::QuickStop, Some(b)) => {
                    let elapsed = now - b.start_step;
                    let t = elapsed as f64 * self.world.dt();
                    if (t >= b.t_stop && self.at_rest()) || elapsed >= self.stop.max_steps {
                        self.end_stop(b.then);
                        self.send_status(out);
                        continue;
                    }
                    if now >= target {
                        break;
                    }
                    let tau = self.brake_torque(&b);
                    self.world.step(&tau);
                }
                _ => {
                    if now < target {
                        self.world.advance_to_step(target, &Vec2::zeros());
                    }
                    break;
                }
            }
        }
    }

    /// Leave Enabled for a stop that ends in `then` (Fault or Estop) with
    /// `code` (kept if a cause is already recorded). Quick: brake first
    /// (state QuickStop); coast: torque off at once. The caller sends the status.
    fn begin_stop(&mut self, code: EcuStatusFaultCode, then: EcuStatusState) {
        self.tau_cmd = Vec2::zeros();
        if self.fault == EcuStatusFaultCode::None {
            self.fault = code;
        }
        match self.stop.mode {
            StopMode::Coast => self.end_stop(then),
            StopMode::Quick => {
                let qd0 = self.world.encoder_velocity();
                self.braking = Some(Braking {
                    start_step: self.world.steps(),
                    qd0,
                    t_stop: qd0.amax() / self.stop.decel,
                    then,
                });
                self.state = EcuStatusState::QuickStop;
            }
        }
    }

    /// Torque off (STO) and the final state of a stop. The caller sends the status.
    fn end_stop(&mut self, then: EcuStatusState) {
        self.braking = None;
        self.tau_cmd = Vec2::zeros();
        self.state = then;
    }

    fn on_sync(&mut self, k: u64, t: Timestamp, out: &mut impl FnMut(Frame)) {
        let (k0, _) = *self.epoch.get_or_insert((k, t));
        if k < k0 || self.cycle.is_some_and(|c| k <= c) {
            // A Sync from the past or a repeat: there is no going back.
            return;
        }
        if self.mode == PhysicsClock::Lockstep {
            self.advance_to_step((k - k0) * self.steps_per_period, out);
        }
        self.cycle = Some(k);
        self.accepted_this_cycle = false;
        // A status that falls due with this Sync goes out before the samples:
        // the controller waits for the samples, so the status always reaches
        // it within cycle k (after them, it raced the controller's next Sync,
        // and a lockstep bus.log differed from run to run in its stamps).
        if std::mem::take(&mut self.status_pending) {
            self.send_status(out);
        }
        self.status_if_due(t, out);
        self.send_samples(k, out);
    }

    fn send_samples(&mut self, k: u64, out: &mut impl FnMut(Frame)) {
        let q = self.world.encoder_position();
        let qd = self.world.encoder_velocity();
        let tau = self.applied();
        let force = self.world.sample_force();
        let psd = self.world.sample_psd();
        let frames = [
            JointState::new(
                fit(q[0], &JointState::Q1),
                fit(q[1], &JointState::Q2),
                fit(tau[0], &JointState::TAU_ECHO1),
            )
            .map(|m| m.sealed(k).to_frame()),
            JointVelocity::new(
                fit(qd[0], &JointVelocity::QD1),
                fit(qd[1], &JointVelocity::QD2),
                fit(tau[1], &JointVelocity::TAU_ECHO2),
            )
            .map(|m| m.sealed(k).to_frame()),
            ForceSensor::new(
                if force.saturated {
                    ForceSensorStatus::Saturated
                } else {
                    ForceSensorStatus::Ok
                },
                force.handle,
                fit(force.f[0], &ForceSensor::FX),
                fit(force.f[1], &ForceSensor::FY),
            )
            .map(|m| m.sealed(k).to_frame()),
            PsdCamera::new(
                if psd.seen {
                    PsdCameraSpotValid::Seen
                } else {
                    PsdCameraSpotValid::NotSeen
                },
                fit(psd.x[0], &PsdCamera::X1),
                fit(psd.x[1], &PsdCamera::X2),
                fit(psd.intensity, &PsdCamera::INTENSITY),
            )
            .map(|m| m.sealed(k).to_frame()),
        ];
        for f in frames {
            match f {
                Ok(f) => out(f),
                Err(_) => {
                    self.counters.encode_errors += 1;
                    self.enter_internal_fault(out);
                }
            }
        }
    }

    fn on_torque(&mut self, c: &TorqueCmd) {
        if !c.crc_ok() {
            self.counters.rejected_crc += 1;
            return;
        }
        let Some(k) = self.cycle else {
            // No cycle yet: nothing this command can answer.
            self.counters.rejected_counter += 1;
            return;
        };
        if let Some((a, _)) = &self.auth {
            // Freshness = the cycle of the last Sync (mod 2^32): a frame made
            // for any other cycle fails, and a cycle is answered only once.
            if a.verify(&secoc::TORQUE_CMD, c.payload(), k as u32).is_err() || self.accepted_this_cycle {
                self.counters.rejected_auth += 1;
                return;
            }
        }
        if c.alive_counter_raw() != k % 16 || self.accepted_this_cycle {
            self.counters.rejected_counter += 1;
            return;
        }
        let on = c.enable() == TorqueCmdEnable::On;
        let enabled = self.state == EcuStatusState::Enabled;
        if on && !enabled {
            self.counters.rejected_state += 1;
            return;
        }
        let tau = Vec2::new(c.tau1(), c.tau2());
        if on && (tau[0].abs() > self.limit[0] || tau[1].abs() > self.limit[1]) {
            self.counters.rejected_limit += 1;
            return;
        }
        self.accepted_this_cycle = true;
        if enabled {
            self.tau_cmd = if on { tau } else { Vec2::zeros() };
            self.last_valid_step = self.world.steps();
        }
    }

    fn on_command(&mut self, c: &ControllerCmd, out: &mut impl FnMut(Frame)) {
        let keyed = self.auth.is_some();
        if !c.crc_ok() || (!keyed && c.mac_raw() != 0) {
            self.counters.rejected_crc += 1;
            return;
        }
        let seq = c.sequence_raw();
        let mut counter = None;
        if let Some((a, window)) = &self.auth {
            let fresh = window.candidate(seq as u8);
            match fresh {
                Some(f) if a.verify(&secoc::CONTROLLER_CMD, c.payload(), f).is_ok() => counter = Some(f),
                _ => {
                    self.counters.rejected_auth += 1;
                    return;
                }
            }
        }
        if c.alive_counter_raw() != seq % 16 {
            self.counters.rejected_counter += 1;
            return;
        }
        if let (Some((_, window)), Some(f)) = (self.auth.as_mut(), counter)
            && window.accept(f).is_err()
        {
            self.counters.rejected_auth += 1;
            return;
        }
        let cmd = c.command();
        let key = (cmd.to_raw(), seq);
        let always = matches!(
            cmd,
            ControllerCmdCommand::EmergencyStop | ControllerCmdCommand::QuickStop
        );
        if !keyed && self.last_command == Some(key) && !always {
            // A repeat of the last accepted command: the same request again.
            return;
        }
        self.last_command = Some(key);
        let before = (self.state, self.fault);
        let enabled = self.state == EcuStatusState::Enabled;
        match cmd {
            ControllerCmdCommand::Enable => {
                if self.state == EcuStatusState::Ready && self.at_rest() {
                    self.state = EcuStatusState::Enabled;
                    self.tau_cmd = Vec2::zeros();
                    self.last_valid_step = self.world.steps();
                } else {
                    self.counters.rejected_state += 1;
                }
            }
            ControllerCmdCommand::Disable => match self.state {
                EcuStatusState::Enabled => {
                    self.state = EcuStatusState::Ready;
                    self.tau_cmd = Vec2::zeros();
                }
                // Disable asks for the torque off: a quick stop in progress
                // ends now, in the state it was to end in.
                EcuStatusState::QuickStop => {
                    let then = self.braking.map_or(EcuStatusState::Fault, |b| b.then);
                    self.end_stop(then);
                }
                _ => {}
            },
            ControllerCmdCommand::ResetFaults => {
                let latched = matches!(self.state, EcuStatusState::Fault | EcuStatusState::Estop);
                if latched && c.ack_fault().to_raw() == self.fault.to_raw() && self.at_rest() {
                    self.state = EcuStatusState::Ready;
                    self.fault = EcuStatusFaultCode::None;
                } else {
                    self.counters.rejected_state += 1;
                }
            }
            ControllerCmdCommand::QuickStop if enabled => {
                self.begin_stop(EcuStatusFaultCode::ControllerStop, EcuStatusState::Fault);
            }
            ControllerCmdCommand::EmergencyStop => match self.state {
                EcuStatusState::Enabled => {
                    self.begin_stop(EcuStatusFaultCode::EmergencyStop, EcuStatusState::Estop);
                }
                EcuStatusState::QuickStop => {
                    if let Some(b) = self.braking.as_mut() {
                        b.then = EcuStatusState::Estop;
                    }
                }
                EcuStatusState::Estop => {}
                _ => {
                    self.state = EcuStatusState::Estop;
                    self.tau_cmd = Vec2::zeros();
                    if self.fault == EcuStatusFaultCode::None {
                        self.fault = EcuStatusFaultCode::EmergencyStop;
                    }
                }
            },
            _ => {}
        }
        if (self.state, self.fault) != before {
            if self.mode == PhysicsClock::Lockstep {
                // Lockstep: with the next Sync, before its samples (see
                // `on_sync`), so its stamp does not race that Sync.
                self.status_pending = true;
            } else {
                self.send_status(out);
            }
        }
    }

    /// A sample that cannot be encoded: the ECU cannot trust itself. Torque
    /// off at once (also in a quick stop), Fault Internal (the first cause kept).
    fn enter_internal_fault(&mut self, out: &mut impl FnMut(Frame)) {
        self.tau_cmd = Vec2::zeros();
        let then = self.braking.take().map(|b| b.then);
        if self.state != EcuStatusState::Estop {
            self.state = then.unwrap_or(EcuStatusState::Fault);
            if self.fault == EcuStatusFaultCode::None {
                self.fault = EcuStatusFaultCode::Internal;
            }
        }
        self.send_status(out);
    }

    fn send_status(&mut self, out: &mut impl FnMut(Frame)) {
        let max = EcuStatus::REJECTED_CRC.max as u32;
        let sat = |n: u32| f64::from(n.min(max));
        let c = &self.counters;
        let active = if self.applied() != Vec2::zeros() {
            EcuStatusTorqueActive::On
        } else {
            EcuStatusTorqueActive::Off
        };
        let rest = if self.at_rest() {
            EcuStatusAtRest::AtRest
        } else {
            EcuStatusAtRest::Moving
        };
        match EcuStatus::new(
            self.state,
            self.fault,
            active,
            rest,
            sat(c.rejected_crc),
            sat(c.rejected_counter),
            sat(c.rejected_limit),
            sat(c.rejected_state),
            sat(c.rejected_auth),
            sat(c.command_timeouts),
        ) {
            Ok(m) => {
                out(m.sealed(u64::from(self.status_counter)).to_frame());
                self.status_counter = self.status_counter.wrapping_add(1);
            }
            Err(_) => self.counters.encode_errors += 1,
        }
    }
}

/// Clamp a physical value into a signal's DBC range, so that a reading at
/// the edge of a sensor's range still encodes (NaN stays NaN and fails).
fn fit(v: f64, spec: &SignalSpec) -> f64 {
    v.clamp(spec.min, spec.max)
}
