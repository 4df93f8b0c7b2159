//! The simulated arm ECU: [`srx_ecu_core::Ecu`], unchanged, around the world.
//!
//! The state machine (the power-up latch, the command checks, E2E and the
//! MAC, the watchdog, the quick stop, EcuStatus) is srx-ecu-core's, the same
//! code an arm's firmware links; this module is its shell, as a board's main
//! loop would be: it keeps the ECU's clock, steps the plant with the torque
//! the core returns, reads the encoders for it, and sends what the other
//! nodes on the bus send (`ForceSensor`, `PsdCamera`). [`SimEcu::handle`]
//! takes one received frame and emits the frames sent in answer through a
//! callback; [`SimEcu::poll`] lets time pass without a frame (realtime clock
//! only). No I/O, no allocation, no locks: the I/O shell is [`crate::run()`].
//! `docs/ecu-contract.md` is the contract.
//!
//! # The cycle
//!
//! On `Sync(k)`
//! 1. (lockstep) the physics advances to t = (k - k0) T, k0 being the first
//!    cycle seen (experiment time starts at the first Sync); (realtime) to
//!    the frame's receive time. The core's control part
//!    ([`Ecu::control_into`]) runs on every internal step (its clock is the
//!    physics time in lockstep, the bus time in realtime): the watchdog fires
//!    at its deadline and a quick stop updates its braking torque every step;
//!    the periodic status is checked when a frame or a poll comes;
//! 2. the core answers: `EcuStatus` when one is due, then `JointState` and
//!    `JointVelocity` sealed with cycle k, with the torque echo;
//! 3. the shell adds `ForceSensor` and `PsdCamera`, sealed with cycle k.
//!
//! # The emergency-stop button
//!
//! [`SimEcu::set_estop_button`] wires an [`EstopButton`] (the person page's
//! E-stop) to the core's hardware E-stop input ([`Ecu::set_estop_input`]), as
//! a board wires its mushroom button to the STO chain and to an input pin:
//! read on every internal step, whatever the controller sends. Pressed, the
//! core latches Estop (FaultCode EmergencyStop unless a cause came first),
//! turns the torque off at once and the dynamic brake holds the arm; released,
//! the latch stays until the controller's acknowledged reset (ResetFaults with
//! AckFault EmergencyStop, the arm at rest), which the core refuses while the
//! button is still pressed.
//!
//! Before the first Sync the physics stands still. A lockstep ECU sends the
//! status that a command's state change causes with the next Sync, before
//! its samples ([`StatusOnChange::WithNextSync`]): its controller waits for
//! the samples, so the status's stamp never races that Sync.

use crate::config::{SimConfig, StopMode};
use crate::truth_tap::{TrueSample, TruthTap};
use crate::world::{World, WorldTruth};
use srx_arm::model::Vec2;
use srx_driver::frame::{Frame, FrameKind, TimedFrame, Timestamp};
use srx_driver::messages::{self, EcuStatusFaultCode, EcuStatusState, Message};
use srx_driver::secoc::Key;
use srx_ecu_core::{Ecu, EcuConfig, Encoders, Frames, StatusOnChange};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

pub use srx_ecu_core::Counters;

/// Period of the cyclic EcuStatus frame \[s\].
pub const STATUS_PERIOD_S: f64 = 0.1;

/// Lockstep: Syncs absent this long (bus time) while the ECU drives the arm
/// (Enabled or braking) hand the physics to the bus clock, so the watchdog
/// and the quick stop run without them \[s\]. Well above the controller's
/// 200 ms wait for a lockstep cycle's samples, and above the pauses of a
/// debug build descheduled on a loaded machine, so a slow but live
/// controller never trips it.
pub const LOCKSTEP_STALL_S: f64 = 2.0;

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

/// The core's numbers for a simulator configuration: `[plant]`'s limits,
/// watchdog and stop, with the times in whole internal steps so that the
/// core's deadlines fall on the physics' steps.
pub fn ecu_config(cfg: &SimConfig, mode: PhysicsClock) -> EcuConfig {
    let (step_ns, steps_per_period) = step_ns(cfg);
    let p = &cfg.plant;
    let stop_steps = ((p.stop_max_s / cfg.internal_step_s()).round() as u64).max(1);
    EcuConfig {
        period_ns: step_ns * steps_per_period,
        watchdog_periods: p.watchdog_periods,
        command_limit_nm: p.command_limit_nm,
        torque_max_nm: p.torque_max_nm,
        slew_nm_per_s: [f64::INFINITY; 2],
        stop: match p.stop {
            StopMode::Quick => srx_ecu_core::StopMode::Quick,
            StopMode::Coast => srx_ecu_core::StopMode::Coast,
        },
        stop_decel_rad_s2: p.stop_decel_rad_s2,
        stop_kv_nms_per_rad: p.stop_kv_nms_per_rad,
        stop_max_ns: stop_steps * step_ns,
        rest_qd_rad_s: p.rest_qd_rad_s,
        status_period_ns: (STATUS_PERIOD_S * 1e9).round() as u64,
        status_on_change: match mode {
            PhysicsClock::Lockstep => StatusOnChange::WithNextSync,
            PhysicsClock::Realtime => StatusOnChange::Immediate,
        },
        // The end stops are a spring the arm presses into: the ECU's joint
        // range (JointLimit) is 0.1 rad past them, an arm through its stop.
        joint_min_rad: [
            p.q_min_rad[0] - JOINT_LIMIT_MARGIN_RAD,
            p.q_min_rad[1] - JOINT_LIMIT_MARGIN_RAD,
        ],
        joint_max_rad: [
            p.q_max_rad[0] + JOINT_LIMIT_MARGIN_RAD,
            p.q_max_rad[1] + JOINT_LIMIT_MARGIN_RAD,
        ],
        // Encoder plausibility and the E2E tolerance: the core's defaults.
        ..EcuConfig::default()
    }
}

/// How far past the end stops the simulated ECU's joint range reaches \[rad\].
pub const JOINT_LIMIT_MARGIN_RAD: f64 = 0.1;

/// The internal step in whole nanoseconds, and the steps per period.
fn step_ns(cfg: &SimConfig) -> (u64, u64) {
    let dt = cfg.internal_step_s();
    let steps_per_period = ((cfg.period_s() / dt).round() as u64).max(1);
    (((dt * 1e9).round() as u64).max(1), steps_per_period)
}

/// An emergency-stop button wired to the simulated ECU's hardware E-stop
/// input (the person page's E-stop): latching, as a mushroom button is. Any
/// thread may press or release it (wait-free); the ECU reads it every
/// internal step ([`SimEcu::set_estop_button`]).
#[derive(Debug, Default)]
pub struct EstopButton {
    pressed: AtomicBool,
    presses: AtomicU64,
}

impl EstopButton {
    /// Pushes the button in: it stays in until [`release`](Self::release).
    pub fn press(&self) {
        if !self.pressed.swap(true, Ordering::AcqRel) {
            self.presses.fetch_add(1, Ordering::AcqRel);
        }
    }

    /// Pulls the button out again (the ECU's latch stays until its reset).
    pub fn release(&self) {
        self.pressed.store(false, Ordering::Release);
    }

    /// Whether the button is in.
    pub fn pressed(&self) -> bool {
        self.pressed.load(Ordering::Acquire)
    }

    /// How many times it was pushed in.
    pub fn presses(&self) -> u64 {
        self.presses.load(Ordering::Acquire)
    }
}

/// The simulated arm ECU: the world around srx-ecu-core's state machine.
#[derive(Clone, Debug)]
pub struct SimEcu {
    world: World,
    core: Ecu,
    mode: PhysicsClock,
    period_s: f64,
    steps_per_period: u64,
    step_ns: u64,
    duration_s: f64,
    /// First cycle seen, and its receive time.
    epoch: Option<(u64, Timestamp)>,
    /// The core's frames of one call, before they go to the callback.
    frames: Frames,
    /// The dynamic brake's damping and bound per joint (`[plant] hold_*`).
    hold_damping: Vec2,
    hold_max: Vec2,
    /// Where each cycle's true state goes, if a run's analysis asked for it.
    truth_tap: Option<Arc<TruthTap>>,
    /// Lockstep: the bus time of the last Sync received.
    last_sync_at: Option<Timestamp>,
    /// Lockstep, Syncs stopped: since when (bus time) and from which step
    /// the physics follows the bus clock.
    stalled: Option<(Timestamp, u64)>,
    /// The E-stop button wired to the core's E-stop input, and what the
    /// input last read.
    estop: Option<Arc<EstopButton>>,
    estop_read: bool,
}

impl SimEcu {
    /// An ECU for a validated configuration ([`SimConfig::load`] validates,
    /// the core's checks among its own), with noise seeded by `seed`,
    /// keeping time by `mode`.
    ///
    /// # Panics
    ///
    /// On a configuration that [`SimConfig::validate`] refuses.
    pub fn new(cfg: &SimConfig, seed: u64, mode: PhysicsClock) -> SimEcu {
        let (step_ns, steps_per_period) = step_ns(cfg);
        let core = match Ecu::new(&ecu_config(cfg, mode)) {
            Ok(c) => c,
            Err(e) => panic!("SimEcu::new takes a validated configuration: {e}"),
        };
        SimEcu {
            world: World::new(cfg, seed),
            core,
            mode,
            period_s: cfg.period_s(),
            steps_per_period,
            step_ns,
            duration_s: cfg.experiment.duration_s,
            epoch: None,
            frames: Frames::new(),
            hold_damping: Vec2::new(
                cfg.plant.hold_damping_nms_per_rad[0],
                cfg.plant.hold_damping_nms_per_rad[1],
            ),
            hold_max: Vec2::new(cfg.plant.hold_torque_max_nm[0], cfg.plant.hold_torque_max_nm[1]),
            truth_tap: None,
            last_sync_at: None,
            stalled: None,
            estop: None,
            estop_read: false,
        }
    }

    /// The same ECU, publishing the plant's true state of every cycle to
    /// `tap` as it samples the cycle's sensors (before it sends their
    /// frames): the run's analysis reads it beside the bus ([`TruthTap`]).
    pub fn with_truth_tap(mut self, tap: Arc<TruthTap>) -> SimEcu {
        self.truth_tap = Some(tap);
        self
    }

    /// Wires `button` to the ECU's hardware E-stop input (see "The
    /// emergency-stop button" above): from the next internal step on, a
    /// pressed button latches Estop and cuts the torque, whatever the
    /// controller sends.
    pub fn set_estop_button(&mut self, button: Arc<EstopButton>) {
        self.estop = Some(button);
    }

    /// Reads the ECU's inputs between frames (the E-stop button), as a
    /// board's main loop does on every pass: in lockstep too, where time
    /// moves only with Sync, so that a press latches even when the
    /// controller has stopped sending. Frames to send go to `out`.
    pub fn read_inputs(&mut self, out: &mut impl FnMut(Frame)) {
        let now = self.step_time();
        self.read_estop(now);
        self.emit(out);
    }

    /// Whether the wired E-stop button is pressed, as the ECU last read it.
    pub fn estop_pressed(&self) -> bool {
        self.estop_read
    }

    /// The same ECU, authenticating TorqueCmd and ControllerCmd with `key`
    /// (srx-ecu-core, "Torque commands" and "Commands").
    pub fn with_key(mut self, key: &Key) -> SimEcu {
        self.core = self.core.with_key(key);
        self
    }

    /// Whether the ECU authenticates commands.
    pub fn authenticates(&self) -> bool {
        self.core.authenticates()
    }

    /// The ECU's state machine.
    pub fn core(&self) -> &Ecu {
        &self.core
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
        self.core.state()
    }

    /// The ECU's fault code.
    pub fn fault(&self) -> EcuStatusFaultCode {
        self.core.fault()
    }

    /// Whether the experiment's duration has passed since the first Sync.
    pub fn finished(&self) -> bool {
        // The controller's last cycle is N - 1 (t = (N - 1) T), so a lockstep
        // world never reaches t = duration: the half period is the margin.
        self.epoch.is_some() && self.world.time() >= self.duration_s - 0.5 * self.period_s
    }

    /// The true state.
    pub fn truth(&self) -> Truth {
        let tau = self.core.torque();
        Truth {
            world: WorldTruth {
                tau_applied: Vec2::new(tau[0], tau[1]),
                ..self.world.truth()
            },
            state: self.core.state(),
            fault: self.core.fault(),
            at_rest: self.at_rest(),
            cycle: self.core.cycle(),
            counters: self.core.counters(),
        }
    }

    /// The plant's true state now, as cycle `k`'s sample for a [`TruthTap`].
    fn true_sample(&self, k: u64) -> TrueSample {
        let w = self.world.truth();
        TrueSample {
            cycle: k,
            t: w.t,
            q: [w.q[0], w.q[1]],
            qd: [w.qd[0], w.qd[1]],
            x_image: [w.x_i[0], w.x_i[1]],
            in_view: w.in_view,
            tau_applied: [w.tau_applied[0], w.tau_applied[1]],
            tau_person: [w.tau_person[0], w.tau_person[1]],
        }
    }

    /// The ECU's judgement from its own encoders: every |qd_i| below `rest_qd`.
    pub fn at_rest(&self) -> bool {
        self.core.at_rest()
    }

    /// What the encoders read now, as the core takes them.
    fn encoders(&self) -> Encoders {
        let q = self.world.encoder_position();
        let qd = self.world.encoder_velocity();
        Encoders {
            position: [q[0], q[1]],
            velocity: [qd[0], qd[1]],
            // Valid from the start: the simulated ECU has read its encoders
            // since before the first Sync, so its estimate starts at the
            // arm's initial velocity (`World::new`), not at zero.
            velocity_valid: true,
            position_valid: true,
        }
    }

    /// The ECU's clock at the current physics step: physics time in
    /// lockstep; in realtime the bus time of the step (the first Sync's
    /// receive time plus the steps since).
    fn step_time(&self) -> Timestamp {
        let since = self.world.steps().saturating_mul(self.step_ns);
        match (self.mode, self.epoch) {
            (PhysicsClock::Realtime, Some((_, t0))) => Timestamp(t0.0.saturating_add(since)),
            _ => Timestamp(since),
        }
    }

    /// The ECU's clock when a frame arrives at bus time `t`.
    fn clock(&self, t: Timestamp) -> Timestamp {
        match self.mode {
            PhysicsClock::Lockstep => self.step_time(),
            PhysicsClock::Realtime => t,
        }
    }

    fn emit(&mut self, out: &mut impl FnMut(Frame)) {
        for f in self.frames.iter() {
            out(*f);
        }
        self.frames.clear();
    }

    /// Run the core's control part at `now` with the encoders as they read
    /// (no periodic status: that goes out only when a frame or a poll comes,
    /// at its time); returns the torque.
    fn control(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) -> Vec2 {
        self.read_estop(now);
        let enc = self.encoders();
        let tau = self.core.control_into(now, &enc, &mut self.frames);
        self.emit(out);
        Vec2::new(tau[0], tau[1])
    }

    /// The E-stop input, as the board's main loop reads it on every pass:
    /// a change goes to the core (its EcuStatus into `frames`).
    fn read_estop(&mut self, now: Timestamp) {
        let Some(button) = &self.estop else { return };
        let pressed = button.pressed();
        if pressed != self.estop_read {
            self.estop_read = pressed;
            self.core.set_estop_input(now, pressed, &mut self.frames);
        }
    }

    /// A full tick of the core at `now`: control and the status schedule.
    fn tick(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) {
        self.read_estop(now);
        let enc = self.encoders();
        self.core.tick_into(now, &enc, &mut self.frames);
        self.emit(out);
    }

    /// Handle one received frame; frames to send go to `out`, in order.
    /// Frames the ECU does not listen to (its own, other nodes', unknown ids,
    /// remote and error frames) are ignored.
    pub fn handle(&mut self, frame: &TimedFrame, out: &mut impl FnMut(Frame)) {
        if self.mode == PhysicsClock::Realtime {
            self.advance_realtime(frame.t, out);
        }
        let f = &frame.frame;
        let sync = match messages::decode(f.id, f.data()) {
            Ok(Message::Sync(s)) if f.kind == FrameKind::Data && !f.extended => Some(s.cycle_raw()),
            _ => None,
        };
        if let Some(k) = sync {
            self.last_sync_at = Some(frame.t);
            self.stalled = None;
            let (k0, _) = *self.epoch.get_or_insert((k, frame.t));
            let new = k >= k0 && self.core.cycle().is_none_or(|c| k > c);
            if new && self.mode == PhysicsClock::Lockstep {
                self.advance_to_step((k - k0) * self.steps_per_period, out);
            }
        }
        let now = self.clock(frame.t);
        self.control(now, out);
        if let (Some(k), Some(tap)) = (sync, &self.truth_tap)
            && self.core.cycle().is_none_or(|c| k > c)
        {
            // Before the core answers with the encoders' frames of cycle k.
            tap.publish(&self.true_sample(k));
        }
        let before = self.core.cycle();
        self.core.on_frame(now, f, &mut self.frames);
        self.emit(out);
        if let Some(k) = sync
            && self.core.cycle() == Some(k)
            && before != Some(k)
        {
            self.send_sensor_nodes(k, now, out);
        }
    }

    /// Let time pass to `now` (bus time) without a frame. In realtime mode the
    /// physics, the watchdog, a quick stop and the status schedule follow. In
    /// lockstep mode time moves only with Sync, unless Syncs have stopped for
    /// [`LOCKSTEP_STALL_S`] while the ECU drives the arm: then the physics
    /// follows the bus clock from there until the next Sync, so that the
    /// watchdog fires and the quick stop ends in torque off without any frame.
    pub fn poll(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) {
        if self.mode == PhysicsClock::Lockstep {
            self.poll_lockstep(now, out);
            return;
        }
        self.advance_realtime(now, out);
        self.tick(now, out);
    }

    fn poll_lockstep(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) {
        let Some(last) = self.last_sync_at else {
            return;
        };
        if self.stalled.is_none() {
            let driving = matches!(self.core.state(), EcuStatusState::Enabled | EcuStatusState::QuickStop);
            let stall_ns = (LOCKSTEP_STALL_S * 1e9) as u64;
            if !driving || now.0 < last.0.saturating_add(stall_ns) {
                return;
            }
            self.stalled = Some((now, self.world.steps()));
        }
        if let Some((t0, s0)) = self.stalled {
            let secs = now.0.saturating_sub(t0.0) as f64 * 1e-9;
            let target = s0.saturating_add((secs / self.world.dt()).floor() as u64);
            self.advance_to_step(target, out);
            let t = self.step_time();
            self.tick(t, out);
        }
    }

    /// Whether the lockstep physics follows the bus clock because Syncs stopped.
    pub fn stalled(&self) -> bool {
        self.stalled.is_some()
    }

    /// The CAN interface's state (the shell's bus reports it): bus-off is a
    /// stop on the ECU's own clock, latched in Fault BusOff (srx-ecu-core
    /// `Ecu::on_bus_state`).
    pub fn on_bus_state(&mut self, now: Timestamp, state: srx_ecu_core::BusState, out: &mut impl FnMut(Frame)) {
        let now = self.clock(now);
        self.core.on_bus_state(now, state, &mut self.frames);
        self.emit(out);
    }

    fn advance_realtime(&mut self, now: Timestamp, out: &mut impl FnMut(Frame)) {
        if let Some((_, t0)) = self.epoch {
            let secs = now.0.saturating_sub(t0.0) as f64 * 1e-9;
            let target = (secs / self.world.dt()).floor() as u64;
            self.advance_to_step(target, out);
        }
    }

    /// Step the physics to `target`, ticking the core at every step (and at
    /// `target`) and applying the torque it returns for the step.
    fn advance_to_step(&mut self, target: u64, out: &mut impl FnMut(Frame)) {
        loop {
            let now = self.step_time();
            let tau = self.control(now, out);
            if self.world.steps() >= target {
                break;
            }
            let tau = if self.core.dynamic_brake() {
                tau + self.dynamic_brake_torque()
            } else {
                tau
            };
            self.world.step(&tau);
        }
    }

    /// The dynamic brake's torque now: -d qd on the true joint velocity (the
    /// windings' back-EMF, no encoder in the loop), bounded per joint.
    pub fn dynamic_brake_torque(&self) -> Vec2 {
        let qd = self.world.plant().qd();
        Vec2::new(
            (-self.hold_damping[0] * qd[0]).clamp(-self.hold_max[0], self.hold_max[0]),
            (-self.hold_damping[1] * qd[1]).clamp(-self.hold_max[1], self.hold_max[1]),
        )
    }

    /// The force sensor's and the PSD camera's samples of cycle k: other
    /// nodes on the real arm; here the shell sends them after the ECU's own.
    fn send_sensor_nodes(&mut self, k: u64, now: Timestamp, out: &mut impl FnMut(Frame)) {
        let frames = self.world.sensor_node_frames(k);
        for f in frames {
            match f {
                Ok(f) => out(f),
                Err(_) => {
                    self.core.sample_unencodable(now, &mut self.frames);
                    self.emit(out);
                }
            }
        }
    }
}
