//! The ECU's state machine: [`Ecu`].
//!
//! Two entry points, both with the time injected (`now`, nanoseconds of the
//! ECU's own monotonic clock; an earlier `now` than one already seen counts
//! as that one):
//!
//! - [`Ecu::on_frame`]: one received frame; the frames sent in answer are
//!   pushed to `out`.
//! - [`Ecu::tick`]: time passes; the shell passes the encoders it just read
//!   and gets the torque to apply until the next tick (and the frames due).
//!   Call it at the rate the torque must follow (the quick stop updates its
//!   braking torque on every tick) and at least once per period.
//!
//! `docs/ecu-contract.md` is the contract this implements, rule by rule.
//!
//! # Torque commands
//!
//! A `TorqueCmd` is applied only if its CRC is right, (with a key) its `Mac`
//! is the CMAC for the current Sync cycle, its AliveCounter is the current
//! cycle mod 16 and no command was accepted for this cycle yet, the ECU is
//! Enabled, Enable = On and |tau_i| is within `command_limit_nm`. Rejections
//! are counted per reason ([`Counters`], saturating). A rejected command
//! changes nothing: the torque held so far stays until the watchdog; but
//! while Enabled a torque beyond the limit is a stop (TorqueLimit), and more
//! than `e2e_errors_max` command frames refused for their CRC, length or
//! counter within `e2e_window_ns` are a stop (E2eError). A valid command
//! with Enable = Off sets zero torque and feeds the watchdog.
//!
//! # Commands (`ControllerCmd`)
//!
//! A wrong length, a wrong CRC or (without a key) Mac != 0 is rejected
//! (RejectedCrc); with a key a wrong MAC or a stale counter (RejectedAuth);
//! an AliveCounter that is not Sequence mod 16 (RejectedCounter). Without a
//! key a repeat (the Command and Sequence of the last accepted command) is
//! dropped, except EmergencyStop and QuickStop. Enable needs Ready and the
//! arm at rest; ResetFaults needs Fault or Estop, AckFault equal to the
//! FaultCode and the arm at rest; otherwise they are refused (RejectedState).
//!
//! # States
//!
//! Power-up: Fault with FaultCode PowerUp. Disable: Enabled -> Ready, torque
//! off at once (in QuickStop: the stop ends now, in its final state).
//! QuickStop (command) and the watchdog: Enabled -> QuickStop, braking, then
//! Fault. EmergencyStop: from Enabled -> QuickStop braking, then Estop; from
//! any other state -> Estop at once. The FaultCode keeps the first cause. A
//! sample that cannot be encoded (Internal) and implausible or missing
//! encoders while driving (SensorFault) are a torque off at once; a joint
//! outside its range while Enabled (JointLimit) and a bus-off
//! ([`Ecu::on_bus_state`]: BusOff; from Ready a latch at once) are stops.
//! Every change the ECU makes itself starts a new session for the repeat rule.
//!
//! # Quick stop (SS1), on the ECU's own encoders
//!
//! With qd0 the encoder velocity when the stop begins, qd_ref(t) = qd0
//! max(0, 1 - t / T_stop), T_stop = max_i |qd0_i| / `stop_decel_rad_s2`; the
//! torque is tau = `stop_kv` (qd_ref - qd), clamped to the amplifier
//! saturation. It ends with torque off and the stop's final state once t >=
//! T_stop and the arm is at rest, or after `stop_max_ns` at the latest.

use crate::config::{ConfigError, E2E_ERRORS_MAX, EcuConfig, StatusOnChange, StopMode};
use srx_protocol::codec::SignalSpec;
use srx_protocol::frame::{Frame, FrameKind, Timestamp};
use srx_protocol::messages::{
    self, ControllerCmd, ControllerCmdCommand, EcuStatus, EcuStatusAtRest, EcuStatusFaultCode, EcuStatusState,
    EcuStatusTorqueActive, JointState, JointVelocity, Message, TorqueCmd, TorqueCmdEnable,
};
use srx_protocol::secoc::{self, Authenticator, CounterWindow, Key};

/// The most frames one call emits (a boot status, event statuses, a due and
/// a pending status, the two samples): room to spare.
pub const MAX_FRAMES: usize = 16;

/// The frames one call emits, in the order they go on the bus.
pub type Frames = heapless::Vec<Frame, MAX_FRAMES>;

/// Rejected commands and watchdog events, as EcuStatus reports them
/// (saturating at the wire's 127 there; here at `u32::MAX`).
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
    /// Frames this ECU could not encode (a non-finite value).
    pub encode_errors: u32,
}

/// What the shell read from the joint encoders for this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Encoders {
    /// Joint angles \[rad\].
    pub position: [f64; 2],
    /// Joint velocities, the ECU's estimate \[rad/s\].
    pub velocity: [f64; 2],
    /// Whether `velocity` is an estimate at all (false before the estimator
    /// has two readings): the ECU judges the arm at rest only from a valid one.
    pub velocity_valid: bool,
    /// Whether the encoders answered this read (false: no answer, a
    /// checksum error from the encoder, a broken wire). While Enabled or
    /// braking a missing reading is a SensorFault (torque off at once).
    pub position_valid: bool,
}

impl Encoders {
    /// Readings at `position`, standing still, with a valid estimate.
    pub const fn at_rest(position: [f64; 2]) -> Self {
        Encoders {
            position,
            velocity: [0.0, 0.0],
            velocity_valid: true,
            position_valid: true,
        }
    }
}

/// The CAN controller's state, as the shell (the board's HAL) reports it
/// with [`Ecu::on_bus_state`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BusState {
    /// Error active: taking part in bus traffic normally.
    Active,
    /// Error passive: still sending and receiving, with too many errors
    /// counted (a warning; nothing changes).
    Passive,
    /// Bus-off: the controller has left the bus; no frame goes in or out
    /// until it recovers. A stop and a latched Fault BusOff.
    Off,
}

/// What a tick gives the shell.
#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    /// The motor torque to apply from now until the next tick \[N m\]: the
    /// command (saturated, slew-limited) while Enabled, the braking torque in
    /// QuickStop, zero otherwise.
    pub torque: [f64; 2],
    /// The frames to send, in order.
    pub frames: Frames,
    /// Whether the drive's dynamic brake is to be on (the motor windings
    /// shorted: a passive damping torque against any motion that needs
    /// neither power nor encoders): whenever the torque is off.
    pub dynamic_brake: bool,
}

/// A quick stop in progress.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Braking {
    /// When it began.
    start: Timestamp,
    /// Encoder velocity when it began \[rad/s\].
    qd0: [f64; 2],
    /// T_stop \[s\].
    t_stop: f64,
    /// The state it ends in: Fault or Estop.
    then: EcuStatusState,
}

/// The arm ECU's behaviour on the bus (module doc).
#[derive(Clone, Debug)]
pub struct Ecu {
    cfg: EcuConfig,
    auth: Option<(Authenticator, CounterWindow)>,
    state: EcuStatusState,
    fault: EcuStatusFaultCode,
    braking: Option<Braking>,
    booted: bool,
    now: Timestamp,
    cycle: Option<u64>,
    accepted_this_cycle: bool,
    last_valid: Timestamp,
    tau_cmd: [f64; 2],
    /// The torque applied while Enabled: `tau_cmd` after saturation and the slew limit.
    tau_enabled: [f64; 2],
    /// When `tau_enabled` was last moved toward `tau_cmd`.
    slewed_at: Timestamp,
    encoders: Encoders,
    counters: Counters,
    status_counter: u8,
    next_status: Timestamp,
    /// Raw Command and Sequence of the last accepted ControllerCmd.
    last_command: Option<(u64, u64)>,
    /// A status to send with the next Sync ([`StatusOnChange::WithNextSync`]).
    status_pending: bool,
    /// Frames that did not fit an output list.
    dropped: u32,
    /// The hardware E-stop input is pressed ([`Ecu::set_estop_input`]).
    estop_input: bool,
    /// Whether a stop has left the arm held (dynamic brake) since the last Enable.
    held: bool,
    /// Whether the arm was moving, by the encoders, while the torque was off.
    moving_while_stopped: bool,
    /// Times the arm began to move while the torque was off.
    motion_while_stopped: u32,
    /// When the last status for a change of AtRest went out.
    motion_status_at: Option<Timestamp>,
    /// AtRest as the last EcuStatus sent reported it.
    reported_rest: Option<bool>,
    /// When the last command E2E errors while Enabled came (at most
    /// `e2e_errors_max + 1` kept, oldest first).
    e2e_errors: heapless::Deque<Timestamp, { E2E_ERRORS_MAX as usize + 1 }>,
    /// The CAN controller's state as last reported.
    bus_state: BusState,
    /// Times the CAN controller went bus-off.
    bus_offs: u32,
}

/// `a` clamped to +/- `m` (NaN stays NaN: it must fail to encode).
fn saturate(a: f64, m: f64) -> f64 {
    if a > m {
        m
    } else if a < -m {
        -m
    } else {
        a
    }
}

/// Clamp a physical value into a signal's DBC range, so that a reading at
/// the edge of a sensor's range still encodes (NaN stays NaN and fails).
fn fit(v: f64, spec: &SignalSpec) -> f64 {
    if v < spec.min {
        spec.min
    } else if v > spec.max {
        spec.max
    } else {
        v
    }
}

/// |v| <= limit; false for NaN (not from the wire's integers, but cheap to refuse).
fn within(v: f64, limit: f64) -> bool {
    v.abs() <= limit
}

fn bump(n: &mut u32) {
    *n = n.saturating_add(1);
}

impl Ecu {
    /// An ECU with `cfg` (checked), without a key, not yet powered up: the
    /// first call (a tick or a frame) is its power-up.
    pub fn new(cfg: &EcuConfig) -> Result<Ecu, ConfigError> {
        cfg.check()?;
        Ok(Ecu {
            cfg: *cfg,
            auth: None,
            state: EcuStatusState::Init,
            fault: EcuStatusFaultCode::None,
            braking: None,
            booted: false,
            now: Timestamp(0),
            cycle: None,
            accepted_this_cycle: false,
            last_valid: Timestamp(0),
            tau_cmd: [0.0; 2],
            tau_enabled: [0.0; 2],
            slewed_at: Timestamp(0),
            encoders: Encoders::at_rest([0.0; 2]),
            counters: Counters::default(),
            status_counter: 0,
            next_status: Timestamp(0),
            last_command: None,
            status_pending: false,
            dropped: 0,
            estop_input: false,
            held: false,
            moving_while_stopped: false,
            motion_while_stopped: 0,
            motion_status_at: None,
            reported_rest: None,
            e2e_errors: heapless::Deque::new(),
            bus_state: BusState::Active,
            bus_offs: 0,
        })
    }

    /// The same ECU, authenticating TorqueCmd and ControllerCmd with `key`.
    pub fn with_key(mut self, key: &Key) -> Ecu {
        self.auth = Some((Authenticator::new(key), CounterWindow::new()));
        self
    }

    /// The same ECU with its counters starting at `counters` (a count kept
    /// across a restart, or a check of the saturation near `u32::MAX`).
    pub fn with_counters(mut self, counters: Counters) -> Ecu {
        self.counters = counters;
        self
    }

    /// Whether the ECU authenticates commands.
    pub fn authenticates(&self) -> bool {
        self.auth.is_some()
    }

    /// The configuration.
    pub fn config(&self) -> &EcuConfig {
        &self.cfg
    }

    /// The state (Init until the first call).
    pub fn state(&self) -> EcuStatusState {
        self.state
    }

    /// The fault code (the first cause of the stop that latched).
    pub fn fault(&self) -> EcuStatusFaultCode {
        self.fault
    }

    /// The last Sync cycle accepted.
    pub fn cycle(&self) -> Option<u64> {
        self.cycle
    }

    /// Rejection and watchdog counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Frames that did not fit an output list (none with [`MAX_FRAMES`] as it is).
    pub fn dropped_frames(&self) -> u32 {
        self.dropped
    }

    /// The latest time the ECU has seen.
    pub fn now(&self) -> Timestamp {
        self.now
    }

    /// The encoders of the last tick.
    pub fn encoders(&self) -> &Encoders {
        &self.encoders
    }

    /// Whether the torque is off and the drive's dynamic brake on: from the
    /// moment a stop turns the torque off after Enabled (a quick stop's end,
    /// a coast, a Disable, an internal fault) until the next Enable. Before
    /// the first Enable of a power-up the arm is free (nothing has stopped).
    pub fn dynamic_brake(&self) -> bool {
        self.held && !matches!(self.state, EcuStatusState::Enabled | EcuStatusState::QuickStop)
    }

    /// Times the arm began to move (by the encoders, AtRest = Moving) while
    /// the torque was off: a person or gravity moving the held arm. Each is
    /// reported at once by an EcuStatus with AtRest = Moving.
    pub fn motion_while_stopped(&self) -> u32 {
        self.motion_while_stopped
    }

    /// Whether the arm is moving while the torque is off, now.
    pub fn moving_while_stopped(&self) -> bool {
        self.moving_while_stopped
    }

    /// The CAN controller's state as the shell last reported it.
    pub fn bus_state(&self) -> BusState {
        self.bus_state
    }

    /// Times the CAN controller went bus-off (saturating).
    pub fn bus_offs(&self) -> u32 {
        self.bus_offs
    }

    /// Whether the encoders of the last tick can be trusted: a reading,
    /// a valid velocity estimate, finite values, and no joint faster than
    /// `encoder_speed_max_rad_s`.
    pub fn encoders_plausible(&self) -> bool {
        let e = &self.encoders;
        e.position_valid
            && e.velocity_valid
            && e.position.iter().all(|v| v.is_finite())
            && e.velocity.iter().all(|v| within(*v, self.cfg.encoder_speed_max_rad_s))
    }

    /// Whether every joint of the last tick's encoders is inside
    /// `joint_min_rad..=joint_max_rad` (false for NaN).
    pub fn within_joint_range(&self) -> bool {
        let q = self.encoders.position;
        q.iter()
            .zip(self.cfg.joint_min_rad.iter().zip(self.cfg.joint_max_rad))
            .all(|(q, (lo, hi))| *q >= *lo && *q <= hi)
    }

    /// The ECU's judgement from its own encoders: a valid velocity estimate
    /// with every |qd_i| below `rest_qd_rad_s`.
    pub fn at_rest(&self) -> bool {
        let e = &self.encoders;
        e.velocity_valid && e.velocity.iter().all(|v| v.abs() < self.cfg.rest_qd_rad_s)
    }

    /// The torque the amplifiers apply from now on, after saturation: the
    /// command in Enabled, the braking torque in QuickStop, zero otherwise.
    pub fn torque(&self) -> [f64; 2] {
        match (self.state, self.braking) {
            (EcuStatusState::Enabled, _) => self.tau_enabled,
            (EcuStatusState::QuickStop, Some(b)) => {
                let tau = self.brake_torque(&b);
                [
                    saturate(tau[0], self.cfg.torque_max_nm[0]),
                    saturate(tau[1], self.cfg.torque_max_nm[1]),
                ]
            }
            _ => [0.0; 2],
        }
    }

    /// Time passes to `now` with the encoders read as `enc`: the watchdog, a
    /// quick stop's end and the status schedule are checked, and the torque
    /// to apply until the next tick comes back with the frames due.
    pub fn tick(&mut self, now: Timestamp, enc: &Encoders) -> Output {
        let mut frames = Frames::new();
        self.tick_into(now, enc, &mut frames);
        Output {
            torque: self.torque(),
            frames,
            dynamic_brake: self.dynamic_brake(),
        }
    }

    /// [`tick`](Self::tick) with the frames pushed to `out` (no copy of the
    /// list); returns the torque.
    pub fn tick_into(&mut self, now: Timestamp, enc: &Encoders, out: &mut Frames) -> [f64; 2] {
        self.control_into(now, enc, out);
        self.status_if_due(out);
        self.torque()
    }

    /// The fast part of a tick, without the periodic status: the watchdog,
    /// the quick stop's braking and its end, the slew limit. A board may run
    /// this in its torque loop (every encoder reading) and [`tick`](Self::tick)
    /// in its main loop; a simulator runs it on every physics step. Event
    /// statuses (the watchdog firing, a stop ending) still go to `out`.
    pub fn control_into(&mut self, now: Timestamp, enc: &Encoders, out: &mut Frames) -> [f64; 2] {
        self.set_time(now);
        self.encoders = *enc;
        self.boot(out);
        self.check_encoders(out);
        if self.state == EcuStatusState::Enabled
            && self.now.0 >= self.last_valid.0.saturating_add(self.cfg.watchdog_ns())
        {
            bump(&mut self.counters.command_timeouts);
            self.begin_stop(EcuStatusFaultCode::CommandTimeout, EcuStatusState::Fault);
            self.send_status(out);
        }
        if let (EcuStatusState::QuickStop, Some(b)) = (self.state, self.braking) {
            let elapsed = self.now.0.saturating_sub(b.start.0);
            let t = elapsed as f64 * 1e-9;
            if (t >= b.t_stop && self.at_rest()) || elapsed >= self.cfg.stop_max_ns {
                self.end_stop(b.then);
                self.send_status(out);
            }
        }
        self.slew();
        self.watch_motion(out);
        self.torque()
    }

    /// The encoders while the ECU drives the arm (Enabled or braking): an
    /// implausible or missing reading is a SensorFault with the torque off
    /// at once (braking on such encoders could accelerate the arm); a joint
    /// outside its range while Enabled is a quick stop, Fault JointLimit.
    fn check_encoders(&mut self, out: &mut Frames) {
        if !matches!(self.state, EcuStatusState::Enabled | EcuStatusState::QuickStop) {
            return;
        }
        if !self.encoders_plausible() {
            self.torque_off_fault(EcuStatusFaultCode::SensorFault, out);
        } else if self.state == EcuStatusState::Enabled && !self.within_joint_range() {
            self.begin_stop(EcuStatusFaultCode::JointLimit, EcuStatusState::Fault);
            self.send_status(out);
        }
    }

    /// The CAN controller's state, as the board's HAL reports it (on a
    /// change; repeating the same state changes nothing). Bus-off: the
    /// commands can no longer arrive, so the ECU stops on its own: from
    /// Enabled a quick stop ending in Fault BusOff; from Ready a latched
    /// Fault BusOff at once; in a stop, Fault or Estop the first cause is
    /// kept. Never an automatic return: after recovery (Active) the latch
    /// stays until an acknowledged reset. The EcuStatus of the change goes
    /// to `out` (the shell sends it once the controller is back on the bus).
    /// Error-passive is a warning and changes nothing.
    pub fn on_bus_state(&mut self, now: Timestamp, state: BusState, out: &mut Frames) {
        self.set_time(now);
        self.boot(out);
        let was = self.bus_state;
        self.bus_state = state;
        if state != BusState::Off || was == BusState::Off {
            return;
        }
        bump(&mut self.bus_offs);
        match self.state {
            EcuStatusState::Enabled => self.begin_stop(EcuStatusFaultCode::BusOff, EcuStatusState::Fault),
            EcuStatusState::QuickStop | EcuStatusState::Estop => return,
            _ => {
                self.state = EcuStatusState::Fault;
                if self.fault == EcuStatusFaultCode::None {
                    self.fault = EcuStatusFaultCode::BusOff;
                }
                self.last_command = None;
            }
        }
        self.send_status(out);
    }

    /// A command frame (TorqueCmd, ControllerCmd) refused for its length,
    /// CRC or counter. While Enabled its time is kept; more than
    /// `e2e_errors_max` within `e2e_window_ns` is a quick stop, Fault
    /// E2eError. Outside Enabled nothing depends on the commands' flow.
    fn e2e_error(&mut self, out: &mut Frames) {
        if self.state != EcuStatusState::Enabled {
            return;
        }
        let keep = self.cfg.e2e_errors_max as usize + 1;
        while self.e2e_errors.len() >= keep || self.e2e_errors.is_full() {
            if self.e2e_errors.pop_front().is_none() {
                break;
            }
        }
        let _ = self.e2e_errors.push_back(self.now);
        let oldest = self.e2e_errors.front().copied();
        if self.e2e_errors.len() >= keep
            && oldest.is_some_and(|t| self.now.0.saturating_sub(t.0) <= self.cfg.e2e_window_ns)
        {
            self.begin_stop(EcuStatusFaultCode::E2eError, EcuStatusState::Fault);
            self.report_change(out);
        }
    }

    /// A change a received frame made: reported at once or with the next
    /// Sync ([`StatusOnChange`]).
    fn report_change(&mut self, out: &mut Frames) {
        match self.cfg.status_on_change {
            StatusOnChange::WithNextSync => self.status_pending = true,
            StatusOnChange::Immediate => self.send_status(out),
        }
    }

    /// Motion while the torque is off: counted and reported at once (an
    /// EcuStatus with AtRest = Moving) when it begins; the arm coming to
    /// rest, or the velocity estimate becoming valid, is reported at once
    /// too (the controller resets and enables only on AtRest). At most one
    /// such status a period: a later change waits for the periodic status.
    fn watch_motion(&mut self, out: &mut Frames) {
        let held = self.dynamic_brake();
        let moving = held && self.encoders.velocity_valid && !self.at_rest();
        if moving && !self.moving_while_stopped {
            bump(&mut self.motion_while_stopped);
        }
        self.moving_while_stopped = moving;
        let rest = self.at_rest();
        if held && self.reported_rest != Some(rest) {
            let quiet = self
                .motion_status_at
                .is_none_or(|t| self.now.0 >= t.0.saturating_add(self.cfg.period_ns));
            if quiet {
                self.motion_status_at = Some(self.now);
                self.send_status(out);
            }
        }
    }

    /// One received frame at `now`; the frames to send in answer go to
    /// `out`, in order. Frames the ECU does not listen to (its own, other
    /// nodes', unknown ids, remote and error frames) are ignored.
    pub fn on_frame(&mut self, now: Timestamp, frame: &Frame, out: &mut Frames) {
        self.set_time(now);
        self.boot(out);
        if frame.kind != FrameKind::Data || frame.extended {
            return;
        }
        match messages::decode(frame.id, frame.data()) {
            Ok(Message::Sync(s)) => self.on_sync(s.cycle_raw(), out),
            Ok(Message::TorqueCmd(c)) => self.on_torque(&c, out),
            Ok(Message::ControllerCmd(c)) => self.on_command(&c, out),
            // A command of the wrong length is a broken command: an E2E failure.
            Err(_) if frame.id == TorqueCmd::ID || frame.id == ControllerCmd::ID => {
                bump(&mut self.counters.rejected_crc);
                self.e2e_error(out);
            }
            _ => {}
        }
        self.status_if_due(out);
    }

    /// A frame the shell sends for the ECU (a sensor node's sample in a
    /// simulator) could not be encoded: counted as an encode error and, as
    /// for the ECU's own samples, an internal fault (torque off at once).
    pub fn sample_unencodable(&mut self, now: Timestamp, out: &mut Frames) {
        self.set_time(now);
        self.boot(out);
        bump(&mut self.counters.encode_errors);
        self.torque_off_fault(EcuStatusFaultCode::Internal, out);
    }

    /// The board's hardware E-stop input, read on every pass of the main
    /// loop. Pressed: the STO line has already cut the amplifiers in
    /// hardware, so there is no braking to do: torque off at once (also in a
    /// quick stop), Estop, FaultCode EmergencyStop if no cause is recorded
    /// yet (the first cause kept), EcuStatus on the change. While it is
    /// pressed, ResetFaults is refused (RejectedState); released, the latch
    /// stays until an acknowledged reset.
    pub fn set_estop_input(&mut self, now: Timestamp, pressed: bool, out: &mut Frames) {
        self.set_time(now);
        self.boot(out);
        self.estop_input = pressed;
        if !pressed || self.state == EcuStatusState::Estop {
            return;
        }
        // A stop that turns the torque off after Enabled: the hold begins.
        if matches!(self.state, EcuStatusState::Enabled | EcuStatusState::QuickStop) {
            self.held = true;
        }
        self.braking = None;
        self.zero_torque();
        self.state = EcuStatusState::Estop;
        if self.fault == EcuStatusFaultCode::None {
            self.fault = EcuStatusFaultCode::EmergencyStop;
        }
        self.last_command = None;
        self.send_status(out);
    }

    fn set_time(&mut self, now: Timestamp) {
        if now > self.now || !self.booted {
            self.now = now;
        }
    }

    fn push(&mut self, out: &mut Frames, f: Frame) {
        if out.push(f).is_err() {
            bump(&mut self.dropped);
        }
    }

    fn boot(&mut self, out: &mut Frames) {
        if !self.booted {
            self.booted = true;
            // Latched until a deliberate reset: a power-up never enables by itself.
            self.state = EcuStatusState::Fault;
            self.fault = EcuStatusFaultCode::PowerUp;
            self.send_status(out);
            self.next_status = Timestamp(self.now.0.saturating_add(self.cfg.status_period_ns));
        }
    }

    fn status_if_due(&mut self, out: &mut Frames) {
        if self.now >= self.next_status {
            self.send_status(out);
            // Catch up without a burst after a long gap.
            let p = self.cfg.status_period_ns;
            let behind = (self.now.0.saturating_sub(self.next_status.0))
                .checked_div(p)
                .unwrap_or(0)
                .saturating_add(1);
            self.next_status = Timestamp(self.next_status.0.saturating_add(behind.saturating_mul(p)));
        }
    }

    /// Move the Enabled torque toward the command at the slew limit.
    fn slew(&mut self) {
        let dt = self.now.0.saturating_sub(self.slewed_at.0) as f64 * 1e-9;
        self.slewed_at = self.now;
        for i in 0..2 {
            let (Some(cmd), Some(max), Some(rate), Some(held)) = (
                self.tau_cmd.get(i),
                self.cfg.torque_max_nm.get(i),
                self.cfg.slew_nm_per_s.get(i),
                self.tau_enabled.get_mut(i),
            ) else {
                continue;
            };
            let target = saturate(*cmd, *max);
            *held = if rate.is_infinite() {
                target
            } else {
                let step = rate * dt;
                *held + saturate(target - *held, step)
            };
        }
    }

    /// The quick stop's torque now, before the amplifier saturation.
    fn brake_torque(&self, b: &Braking) -> [f64; 2] {
        let t = self.now.0.saturating_sub(b.start.0) as f64 * 1e-9;
        let scale = if b.t_stop > 0.0 {
            (1.0 - t / b.t_stop).max(0.0)
        } else {
            0.0
        };
        let qd = self.encoders.velocity;
        let kv = self.cfg.stop_kv_nms_per_rad;
        [(b.qd0[0] * scale - qd[0]) * kv[0], (b.qd0[1] * scale - qd[1]) * kv[1]]
    }

    fn zero_torque(&mut self) {
        self.tau_cmd = [0.0; 2];
        self.tau_enabled = [0.0; 2];
    }

    /// Leave Enabled for a stop that ends in `then` (Fault or Estop) with
    /// `code` (kept if a cause is already recorded). Quick: brake first
    /// (state QuickStop); coast: torque off at once. The caller sends the status.
    fn begin_stop(&mut self, code: EcuStatusFaultCode, then: EcuStatusState) {
        self.zero_torque();
        // A new session: the command after a stop is judged, never a repeat.
        self.last_command = None;
        if self.fault == EcuStatusFaultCode::None {
            self.fault = code;
        }
        match self.cfg.stop {
            StopMode::Coast => self.end_stop(then),
            StopMode::Quick => {
                let qd0 = self.encoders.velocity;
                let amax = qd0[0].abs().max(qd0[1].abs());
                self.braking = Some(Braking {
                    start: self.now,
                    qd0,
                    t_stop: amax / self.cfg.stop_decel_rad_s2,
                    then,
                });
                self.state = EcuStatusState::QuickStop;
            }
        }
    }

    /// Torque off (STO) and the final state of a stop. The caller sends the status.
    fn end_stop(&mut self, then: EcuStatusState) {
        self.last_command = None;
        self.held = true;
        self.braking = None;
        self.zero_torque();
        self.state = then;
    }

    fn on_sync(&mut self, k: u64, out: &mut Frames) {
        if self.cycle.is_some_and(|c| k <= c) {
            // A Sync from the past or a repeat: there is no going back.
            return;
        }
        self.cycle = Some(k);
        self.accepted_this_cycle = false;
        // A status that falls due with this Sync goes out before the samples.
        if core::mem::take(&mut self.status_pending) {
            self.send_status(out);
        }
        self.status_if_due(out);
        self.send_samples(k, out);
    }

    fn send_samples(&mut self, k: u64, out: &mut Frames) {
        let q = self.encoders.position;
        let qd = self.encoders.velocity;
        let tau = self.torque();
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
        ];
        for f in frames {
            match f {
                Ok(f) => self.push(out, f),
                Err(_) => {
                    bump(&mut self.counters.encode_errors);
                    self.torque_off_fault(EcuStatusFaultCode::Internal, out);
                }
            }
        }
    }

    fn on_torque(&mut self, c: &TorqueCmd, out: &mut Frames) {
        if !c.crc_ok() {
            bump(&mut self.counters.rejected_crc);
            self.e2e_error(out);
            return;
        }
        let Some(k) = self.cycle else {
            // No cycle yet: nothing this command can answer.
            bump(&mut self.counters.rejected_counter);
            self.e2e_error(out);
            return;
        };
        if let Some((a, _)) = &self.auth {
            // Freshness = the cycle of the last Sync (mod 2^32): a frame made
            // for any other cycle fails, and a cycle is answered only once.
            if a.verify(&secoc::TORQUE_CMD, c.payload(), k as u32).is_err() || self.accepted_this_cycle {
                bump(&mut self.counters.rejected_auth);
                return;
            }
        }
        if c.alive_counter_raw() != k % 16 || self.accepted_this_cycle {
            bump(&mut self.counters.rejected_counter);
            self.e2e_error(out);
            return;
        }
        let on = c.enable() == TorqueCmdEnable::On;
        let enabled = self.state == EcuStatusState::Enabled;
        if on && !enabled {
            bump(&mut self.counters.rejected_state);
            return;
        }
        let tau = [c.tau1(), c.tau2()];
        let limit = self.cfg.command_limit_nm;
        if on && (!within(tau[0], limit[0]) || !within(tau[1], limit[1])) {
            bump(&mut self.counters.rejected_limit);
            // Only an Enabled ECU gets here with Enable = On: a controller
            // asking beyond the drive's limit is broken (a law gone unstable,
            // a unit error); the ECU stops rather than drive on with it.
            self.begin_stop(EcuStatusFaultCode::TorqueLimit, EcuStatusState::Fault);
            self.report_change(out);
            return;
        }
        self.accepted_this_cycle = true;
        if enabled {
            self.tau_cmd = if on { tau } else { [0.0; 2] };
            self.last_valid = self.now;
            self.slew();
        }
    }

    fn on_command(&mut self, c: &ControllerCmd, out: &mut Frames) {
        let keyed = self.auth.is_some();
        if !c.crc_ok() || (!keyed && c.mac_raw() != 0) {
            bump(&mut self.counters.rejected_crc);
            self.e2e_error(out);
            return;
        }
        let seq = c.sequence_raw();
        let mut counter = None;
        if let Some((a, window)) = &self.auth {
            match window.candidate(seq as u8) {
                Some(f) if a.verify(&secoc::CONTROLLER_CMD, c.payload(), f).is_ok() => counter = Some(f),
                _ => {
                    bump(&mut self.counters.rejected_auth);
                    return;
                }
            }
        }
        if c.alive_counter_raw() != seq % 16 {
            bump(&mut self.counters.rejected_counter);
            self.e2e_error(out);
            return;
        }
        if let (Some((_, window)), Some(f)) = (self.auth.as_mut(), counter)
            && window.accept(f).is_err()
        {
            bump(&mut self.counters.rejected_auth);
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
        let before = (self.state, self.fault);
        let mut refused = false;
        let enabled = self.state == EcuStatusState::Enabled;
        match cmd {
            ControllerCmdCommand::Enable => {
                if self.state == EcuStatusState::Ready
                    && self.at_rest()
                    && self.encoders_plausible()
                    && self.within_joint_range()
                {
                    self.e2e_errors.clear();
                    self.state = EcuStatusState::Enabled;
                    self.held = false;
                    self.zero_torque();
                    self.slewed_at = self.now;
                    self.last_valid = self.now;
                } else {
                    refused = true;
                }
            }
            ControllerCmdCommand::Disable => match self.state {
                EcuStatusState::Enabled => {
                    self.state = EcuStatusState::Ready;
                    self.held = true;
                    self.zero_torque();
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
                if latched && c.ack_fault().to_raw() == self.fault.to_raw() && self.at_rest() && !self.estop_input {
                    self.state = EcuStatusState::Ready;
                    self.fault = EcuStatusFaultCode::None;
                } else {
                    refused = true;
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
                    self.zero_torque();
                    if self.fault == EcuStatusFaultCode::None {
                        self.fault = EcuStatusFaultCode::EmergencyStop;
                    }
                }
            },
            _ => {}
        }
        // Only a command the ECU took is remembered for the repeat rule: a
        // refused one (an Enable while moving, say) resent with the same
        // Sequence -- or a new run's first command that happens to equal it
        // -- is judged again, not dropped.
        if refused {
            bump(&mut self.counters.rejected_state);
        } else {
            self.last_command = Some(key);
        }
        if (self.state, self.fault) != before {
            self.report_change(out);
        }
    }

    /// A fault where the ECU cannot trust itself (Internal: a sample that
    /// cannot be encoded) or its encoders (SensorFault): torque off at once,
    /// also in a quick stop, since braking needs both. Fault `code` (the
    /// first cause kept), or the Estop a stop was to end in.
    fn torque_off_fault(&mut self, code: EcuStatusFaultCode, out: &mut Frames) {
        if matches!(self.state, EcuStatusState::Enabled | EcuStatusState::QuickStop) {
            self.held = true;
        }
        self.zero_torque();
        let then = self.braking.take().map(|b| b.then);
        if self.state != EcuStatusState::Estop {
            self.state = then.unwrap_or(EcuStatusState::Fault);
            if self.fault == EcuStatusFaultCode::None {
                self.fault = code;
            }
        }
        self.last_command = None;
        self.send_status(out);
    }

    fn send_status(&mut self, out: &mut Frames) {
        let max = EcuStatus::REJECTED_CRC.max as u32;
        let sat = |n: u32| f64::from(n.min(max));
        let c = self.counters;
        let active = if self.torque() != [0.0; 2] {
            EcuStatusTorqueActive::On
        } else {
            EcuStatusTorqueActive::Off
        };
        self.reported_rest = Some(self.at_rest());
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
                let f = m.sealed(u64::from(self.status_counter)).to_frame();
                self.push(out, f);
                self.status_counter = self.status_counter.wrapping_add(1);
            }
            Err(_) => bump(&mut self.counters.encode_errors),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing, clippy::panic)]
    use super::*;
    use srx_protocol::messages::{ControllerCmdAckFault, Sync};
    use std::vec::Vec;

    const MS: u64 = 1_000_000;

    /// A core on the bench: its clock, its frames, a Sync and command source.
    struct Bench {
        ecu: Ecu,
        now: u64,
        k: u64,
        seq: u64,
        enc: Encoders,
        sent: Vec<Frame>,
    }

    impl Bench {
        fn new(cfg: EcuConfig) -> Bench {
            Bench {
                ecu: Ecu::new(&cfg).unwrap(),
                now: 0,
                k: 0,
                seq: 0,
                enc: Encoders::at_rest([0.0, 1.0]),
                sent: Vec::new(),
            }
        }
        fn frame(&mut self, f: &Frame) {
            let mut out = Frames::new();
            self.ecu.on_frame(Timestamp(self.now), f, &mut out);
            self.sent.extend(out.iter().copied());
        }
        fn tick(&mut self) -> [f64; 2] {
            let o = self.ecu.tick(Timestamp(self.now), &self.enc);
            self.sent.extend(o.frames.iter().copied());
            o.torque
        }
        /// One period: time passes, a tick, then Sync(k).
        fn sync(&mut self) {
            self.now += MS;
            self.tick();
            self.k += 1;
            self.frame(&Sync::new(self.k as f64).unwrap().to_frame());
        }
        fn command(&mut self, c: ControllerCmdCommand, ack: EcuStatusFaultCode) {
            self.seq += 1;
            let f = ControllerCmd::new(c, self.seq as f64, ControllerCmdAckFault::from_raw(ack.to_raw()))
                .unwrap()
                .sealed(self.seq)
                .to_frame();
            self.frame(&f);
        }
        fn torque(&mut self, tau: [f64; 2]) {
            let f = TorqueCmd::new(TorqueCmdEnable::On, tau[0], tau[1])
                .unwrap()
                .sealed(self.k)
                .to_frame();
            self.frame(&f);
        }
        fn enabled(cfg: EcuConfig) -> Bench {
            let mut b = Bench::new(cfg);
            b.sync();
            b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
            b.command(ControllerCmdCommand::Enable, EcuStatusFaultCode::None);
            assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
            b
        }
        fn last_status(&self) -> EcuStatus {
            let f = self
                .sent
                .iter()
                .rev()
                .find(|f| f.id == EcuStatus::ID)
                .expect("a status");
            EcuStatus::from_frame(f).unwrap()
        }
    }

    #[test]
    fn power_up_latches_until_an_acknowledged_reset_at_rest() {
        let mut b = Bench::new(EcuConfig::default());
        b.tick();
        assert_eq!(
            (b.ecu.state(), b.ecu.fault()),
            (EcuStatusState::Fault, EcuStatusFaultCode::PowerUp)
        );
        assert_eq!(b.last_status().state(), EcuStatusState::Fault);
        b.sync();
        b.command(ControllerCmdCommand::Enable, EcuStatusFaultCode::None);
        assert_eq!(
            b.ecu.state(),
            EcuStatusState::Fault,
            "no Enable out of the power-up latch"
        );
        b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::None);
        assert_eq!(b.ecu.state(), EcuStatusState::Fault, "a reset must name the fault");
        b.enc.velocity = [0.5, 0.0];
        b.tick();
        b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
        assert_eq!(b.ecu.state(), EcuStatusState::Fault, "no reset while moving");
        b.enc.velocity = [0.0, 0.0];
        b.tick();
        b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
        assert_eq!(b.ecu.state(), EcuStatusState::Ready);
        assert_eq!(b.ecu.counters().rejected_state, 3);
    }

    #[test]
    fn an_accepted_torque_command_is_applied_saturated_and_echoed() {
        let mut b = Bench::enabled(EcuConfig::default());
        b.torque([80.0, -2.0]);
        assert_eq!(b.tick(), [60.0, -2.0], "saturated at torque_max_nm");
        b.sync();
        let js = b.sent.iter().rev().find(|f| f.id == JointState::ID).unwrap();
        assert!((JointState::from_frame(js).unwrap().tau_echo1() - 60.0).abs() < 0.1);
        // A second command in the same cycle is refused.
        b.torque([1.0, 1.0]);
        b.torque([2.0, 2.0]);
        assert_eq!(b.ecu.counters().rejected_counter, 1);
        assert_eq!(b.tick(), [1.0, 1.0]);
        // Beyond the command limit: refused, counted, and a stop (TorqueLimit).
        b.sync();
        b.torque([101.0, 0.0]);
        assert_eq!(b.ecu.counters().rejected_limit, 1);
        assert_eq!(
            (b.ecu.state(), b.ecu.fault()),
            (EcuStatusState::QuickStop, EcuStatusFaultCode::TorqueLimit)
        );
        assert_eq!(b.tick(), [0.0, 0.0], "at rest the stop ends at once: torque off");
        assert_eq!(b.ecu.state(), EcuStatusState::Fault);
    }

    #[test]
    fn more_bad_commands_than_the_tolerance_within_the_window_stop_with_e2e_error() {
        let mut b = Bench::enabled(EcuConfig::default());
        let mut bad = TorqueCmd::new(TorqueCmdEnable::On, 1.0, 0.0)
            .unwrap()
            .sealed(b.k)
            .to_frame();
        bad.data_mut()[0] ^= 0x5A;
        // Five tolerated (each counted; the watchdog bounds the torque held).
        for _ in 0..5 {
            b.torque([0.0, 0.0]);
            b.frame(&bad);
            b.sync();
        }
        assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
        assert_eq!(b.ecu.counters().rejected_crc, 5);
        // A ControllerCmd with a wrong AliveCounter is an E2E error as well: the sixth.
        let c = ControllerCmd::new(ControllerCmdCommand::None, 40.0, ControllerCmdAckFault::None)
            .unwrap()
            .sealed(41)
            .to_frame();
        b.frame(&c);
        assert_eq!(
            (b.ecu.state(), b.ecu.fault()),
            (EcuStatusState::QuickStop, EcuStatusFaultCode::E2eError)
        );
        assert_eq!(b.last_status().fault_code(), EcuStatusFaultCode::E2eError);
        // Spread out beyond the window, any number is tolerated.
        let mut b = Bench::enabled(EcuConfig::default());
        for _ in 0..12 {
            b.frame(&bad);
            for _ in 0..250 {
                b.sync();
                b.torque([0.0, 0.0]);
            }
        }
        assert_eq!(b.ecu.state(), EcuStatusState::Enabled, "{:?}", b.ecu.fault());
        assert_eq!(b.ecu.counters().rejected_crc, 12);
    }

    #[test]
    fn a_joint_outside_its_range_while_enabled_brakes_to_joint_limit_and_is_no_place_to_enable() {
        let mut b = Bench::enabled(EcuConfig::default());
        b.torque([1.0, 0.0]);
        b.enc.position = [2.61, 1.0];
        b.enc.velocity = [0.5, 0.0];
        b.now += MS / 10;
        b.tick();
        assert_eq!(
            (b.ecu.state(), b.ecu.fault()),
            (EcuStatusState::QuickStop, EcuStatusFaultCode::JointLimit)
        );
        b.now += 10 * MS;
        let tau = b.tick();
        assert!(tau[0] < 0.0, "braking the joint that ran out: {tau:?}");
        b.enc.velocity = [0.0, 0.0];
        b.now += 100 * MS;
        b.tick();
        assert_eq!(b.ecu.state(), EcuStatusState::Fault);
        b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::JointLimit);
        assert_eq!(b.ecu.state(), EcuStatusState::Ready, "reset at rest, outside the range");
        b.command(ControllerCmdCommand::Enable, EcuStatusFaultCode::None);
        assert_eq!(b.ecu.state(), EcuStatusState::Ready, "no Enable outside the range");
        assert_eq!(b.ecu.counters().rejected_state, 1);
    }

    #[test]
    fn missing_or_implausible_encoders_while_driving_turn_the_torque_off_at_once_as_sensor_fault() {
        for broken in [
            Encoders {
                position_valid: false,
                ..Encoders::at_rest([0.0, 1.0])
            },
            Encoders {
                velocity: [f64::NAN, 0.0],
                ..Encoders::at_rest([0.0, 1.0])
            },
            Encoders {
                velocity: [0.0, 40.0],
                ..Encoders::at_rest([0.0, 1.0])
            },
        ] {
            let mut b = Bench::enabled(EcuConfig::default());
            b.torque([5.0, 0.0]);
            assert_eq!(b.tick(), [5.0, 0.0]);
            b.enc = broken;
            b.now += MS / 10;
            assert_eq!(b.tick(), [0.0, 0.0], "{broken:?}: torque off at once, no braking");
            assert_eq!(
                (b.ecu.state(), b.ecu.fault()),
                (EcuStatusState::Fault, EcuStatusFaultCode::SensorFault),
                "{broken:?}"
            );
            assert!(b.ecu.dynamic_brake(), "held by the dynamic brake");
        }
        // During a quick stop too, the first cause kept.
        let mut b = Bench::enabled(EcuConfig::default());
        b.enc.velocity = [2.0, 0.0];
        b.command(ControllerCmdCommand::QuickStop, EcuStatusFaultCode::None);
        b.enc.position_valid = false;
        b.now += MS;
        assert_eq!(b.tick(), [0.0, 0.0]);
        assert_eq!(
            (b.ecu.state(), b.ecu.fault()),
            (EcuStatusState::Fault, EcuStatusFaultCode::ControllerStop)
        );
    }

    #[test]
    fn bus_off_stops_on_the_ecus_own_clock_and_latches_until_an_acknowledged_reset() {
        let mut b = Bench::enabled(EcuConfig::default());
        b.torque([1.0, 0.0]);
        b.enc.velocity = [2.0, 0.0];
        let mut out = Frames::new();
        b.ecu.on_bus_state(Timestamp(b.now), BusState::Off, &mut out);
        assert_eq!(
            (b.ecu.state(), b.ecu.fault()),
            (EcuStatusState::QuickStop, EcuStatusFaultCode::BusOff)
        );
        assert_eq!(b.ecu.bus_offs(), 1);
        // No frame arrives; the ECU's clock alone ends the stop in torque off.
        b.enc.velocity = [0.0, 0.0];
        for _ in 0..101 {
            b.now += MS;
            b.tick();
        }
        assert_eq!((b.ecu.state(), b.tick()), (EcuStatusState::Fault, [0.0, 0.0]));
        // Recovery does not re-enable; the latch needs the acknowledged reset.
        b.ecu.on_bus_state(Timestamp(b.now), BusState::Active, &mut out);
        assert_eq!(b.ecu.state(), EcuStatusState::Fault);
        b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::BusOff);
        assert_eq!(b.ecu.state(), EcuStatusState::Ready);
        // Bus-off in Ready latches at once; error-passive changes nothing.
        b.ecu.on_bus_state(Timestamp(b.now), BusState::Passive, &mut out);
        assert_eq!(b.ecu.state(), EcuStatusState::Ready);
        b.ecu.on_bus_state(Timestamp(b.now), BusState::Off, &mut out);
        assert_eq!(
            (b.ecu.state(), b.ecu.fault()),
            (EcuStatusState::Fault, EcuStatusFaultCode::BusOff)
        );
    }

    #[test]
    fn a_state_change_the_ecu_makes_itself_starts_a_new_session_for_the_repeat_rule() {
        // A run resets the power-up latch with Sequence 1 and ends; the arm
        // is then stopped by the E-stop; the next run's ResetFaults again
        // has Sequence 1: not a repeat, a new request.
        let mut b = Bench::new(EcuConfig::default());
        b.sync();
        b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
        assert_eq!(b.ecu.state(), EcuStatusState::Ready);
        let mut out = Frames::new();
        b.ecu.set_estop_input(Timestamp(b.now), true, &mut out);
        b.ecu.set_estop_input(Timestamp(b.now), false, &mut out);
        b.seq = 0;
        b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::EmergencyStop);
        assert_eq!(b.ecu.state(), EcuStatusState::Ready, "judged, not dropped");
        // Within a session a duplicate is still dropped, not refused.
        b.seq = 0;
        b.command(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::EmergencyStop);
        assert_eq!(b.ecu.counters().rejected_state, 0);
    }

    #[test]
    fn the_watchdog_brakes_on_the_encoders_then_latches_with_torque_off() {
        let mut b = Bench::enabled(EcuConfig::default());
        b.torque([1.0, 0.0]);
        b.enc.velocity = [2.0, -1.0];
        for _ in 0..2 {
            b.sync();
        }
        assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
        b.sync();
        assert_eq!(b.ecu.state(), EcuStatusState::QuickStop, "3 periods without a command");
        assert_eq!(b.ecu.fault(), EcuStatusFaultCode::CommandTimeout);
        // 10 ms on, the reference has fallen by a tenth and the arm has not slowed.
        b.now += 10 * MS;
        let tau = b.tick();
        assert!(tau[0] < 0.0 && tau[1] > 0.0, "braking against the motion: {tau:?}");
        // The arm stops; after T_stop = 2 / 20 = 0.1 s the stop ends.
        b.enc.velocity = [0.0, 0.0];
        for _ in 0..91 {
            b.now += MS;
            b.tick();
        }
        assert_eq!(b.ecu.state(), EcuStatusState::Fault);
        assert_eq!(b.tick(), [0.0, 0.0]);
        assert_eq!(b.ecu.counters().command_timeouts, 1);
    }

    #[test]
    fn the_slew_limit_bounds_how_fast_the_torque_rises() {
        let cfg = EcuConfig {
            slew_nm_per_s: [1000.0, 1000.0],
            ..EcuConfig::default()
        };
        let mut b = Bench::enabled(cfg);
        b.now += MS;
        b.torque([10.0, -10.0]);
        let tau = b.tick();
        assert!((tau[0] - 1.0).abs() < 1e-9 && (tau[1] + 1.0).abs() < 1e-9, "{tau:?}");
        b.now += 2 * MS;
        let tau = b.tick();
        assert!((tau[0] - 3.0).abs() < 1e-9 && (tau[1] + 3.0).abs() < 1e-9, "{tau:?}");
    }

    #[test]
    fn arbitrary_frames_on_every_id_never_enable_and_the_counters_saturate() {
        let mut b = Bench::new(EcuConfig::default());
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for i in 0..200_000u64 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let id = (x % 0x800) as u32;
            let id = if i % 3 == 0 {
                TorqueCmd::ID
            } else if i % 3 == 1 {
                ControllerCmd::ID
            } else {
                id
            };
            let len = (x >> 11) as usize % 9;
            let f = Frame::new(id, &x.to_le_bytes()[..len]).unwrap();
            b.now += 1000;
            b.frame(&f);
            b.tick();
            assert_ne!(b.ecu.state(), EcuStatusState::Enabled);
        }
        assert!(b.ecu.counters().rejected_crc > 60_000);
        let mut at_max = Bench::new(EcuConfig::default());
        at_max.ecu.counters.rejected_crc = u32::MAX;
        at_max.frame(&Frame::new(TorqueCmd::ID, &[0; 3]).unwrap());
        assert_eq!(at_max.ecu.counters().rejected_crc, u32::MAX, "saturates, never wraps");
    }

    #[test]
    fn a_refused_command_is_not_remembered_so_the_same_one_is_judged_again() {
        let mut b = Bench::new(EcuConfig::default());
        b.sync();
        b.enc.velocity = [0.5, 0.0];
        b.tick();
        // A reset refused while the arm moves, then the same frame again
        // (same Command and Sequence) once it rests: acted on, not dropped.
        b.seq += 1;
        let seq = b.seq;
        let reset = ControllerCmd::new(
            ControllerCmdCommand::ResetFaults,
            seq as f64,
            ControllerCmdAckFault::from_raw(EcuStatusFaultCode::PowerUp.to_raw()),
        )
        .unwrap()
        .sealed(seq)
        .to_frame();
        b.frame(&reset);
        assert_eq!(b.ecu.state(), EcuStatusState::Fault);
        b.enc.velocity = [0.0, 0.0];
        b.tick();
        b.frame(&reset);
        assert_eq!(
            b.ecu.state(),
            EcuStatusState::Ready,
            "the repeat of a refused command is judged"
        );
        // An accepted one repeated is still dropped (not refused and counted).
        let before = b.ecu.counters().rejected_state;
        b.frame(&reset);
        assert_eq!(b.ecu.counters().rejected_state, before);
    }

    #[test]
    fn with_the_torque_off_the_dynamic_brake_is_on_and_motion_is_reported_at_once() {
        let mut b = Bench::enabled(EcuConfig::default());
        assert!(!b.ecu.tick(Timestamp(b.now), &b.enc).dynamic_brake, "not while Enabled");
        b.command(ControllerCmdCommand::Disable, EcuStatusFaultCode::None);
        let out = b.ecu.tick(Timestamp(b.now), &b.enc);
        assert!(out.dynamic_brake && out.torque == [0.0, 0.0]);
        let n = b.sent.len();
        // A hand moves the held arm: reported by an EcuStatus at once.
        b.now += MS / 10;
        b.enc.velocity = [0.2, 0.0];
        b.tick();
        assert_eq!(b.ecu.motion_while_stopped(), 1);
        let status = b.sent[n..]
            .iter()
            .find(|f| f.id == EcuStatus::ID)
            .expect("a status at once");
        let st = EcuStatus::from_frame(status).unwrap();
        assert_eq!(
            (st.state(), st.at_rest()),
            (EcuStatusState::Ready, EcuStatusAtRest::Moving)
        );
        // Invalid velocity estimates are never at rest.
        b.enc = Encoders {
            velocity_valid: false,
            ..Encoders::at_rest([0.0, 1.0])
        };
        b.tick();
        assert!(!b.ecu.at_rest());
    }
}
