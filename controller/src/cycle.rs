//! The period loop: read -> update -> write, once a period, over any
//! [`Bus`].
//!
//! Cycle k (experiment time t = k T, counted from the first Sync):
//! 1. drain what arrived since the last command (late frames of cycle k-1,
//!    EcuStatus), then send `Sync(k)`;
//! 2. collect cycle k's JointState, JointVelocity, ForceSensor and
//!    PsdCamera (E2E-checked: AliveCounter = k mod 16, CRC) and any EcuStatus
//!    (E2E-checked against the previous one), until all four arrived or the
//!    collect deadline passed;
//! 3. hand the observation to the [`Safety`] machine, run the [`ControlLaw`]
//!    on the latest values (held from earlier cycles where a frame is missing:
//!    [`CycleInputs::fresh`] says which), ramp it in after enabling, check
//!    and limit it ([`Safety::limit_torque`]: torque limit, tip speed,
//!    contact, slew);
//! 4. send `TorqueCmd(k)` sealed with k (zero and Enable=Off unless Enabled;
//!    never in dry run), and a protected `ControllerCmd` when the state
//!    machine asks (ResetFaults, Enable, and a fault's reaction: QuickStop,
//!    Disable, EmergencyStop);
//! 5. hand the cycle's record to the [`RecordSink`].
//!
//! Clocks ([`ClockMode`]): **Realtime** sleeps to absolute period boundaries
//! on CLOCK_MONOTONIC (see [`crate::rt`]); the collect deadline is a fraction
//! of the period after the boundary; overruns of whole periods skip cycle
//! numbers so that t = k T stays true. **Lockstep** sends the next Sync as
//! soon as the command is out; the collect deadline is a wall-clock timeout
//! per cycle, so a simulated run is deterministic and as fast as the bus allows.
//!
//! The loop allocates nothing, never waits for a lock (it publishes what the
//! operator sees before confirming with a `try_lock`) and does no I/O but the bus;
//! tracing happens only on state changes and at the end.

use crate::backend::{self, BackendConfig, JointBackend, RxList, TxList};
use crate::law::ActiveRegion;
use crate::rt;
use crate::safety::{BusFault, Fault, Observation, Safety, SafetyLimits, State, Verdict};
use crate::stats::RunStats;
use crate::wire::{self, Command, EcuStatus, ForceStatus, HandleSwitch, Rx, SensorId, SensorValue};
use srx_driver::bus::Bus;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::secoc::{Authenticator, Key};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// What the law sees in one cycle (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleInputs {
    /// Cycle number k.
    pub cycle: u64,
    /// Experiment time t = k T \[s\].
    pub t: f64,
    /// The period T \[s\].
    pub dt: f64,
    /// Joint angles \[rad\] (latest received).
    pub q: [f64; 2],
    /// Joint velocities \[rad/s\] (latest received).
    pub qd: [f64; 2],
    /// Force the person applies at the end effector, base frame \[N\] (latest received).
    pub force: [f64; 2],
    /// Force sensor status of the latest ForceSensor frame.
    pub force_status: ForceStatus,
    /// The guiding handle's enabling switch in the latest ForceSensor frame
    /// (`Enabling`: a hand is on the handle; the law yields to it).
    pub handle: HandleSwitch,
    /// Image position of the spot \[V\]; `None` when the camera does not see it
    /// (or no PsdCamera frame has arrived yet).
    pub psd: Option<[f64; 2]>,
    /// Spot intensity [%].
    pub psd_intensity: f64,
    /// Whether each sample id's value is from this cycle (index [`SensorId::index`]).
    pub fresh: [bool; SensorId::COUNT],
    /// The safety state this cycle.
    pub state: State,
    /// Whether this cycle's torque will be applied in full (Enabled, not dry
    /// run, and not while the torque ramps in after Enable). A law should
    /// adapt its estimates only then: otherwise the arm does not answer its
    /// torque and the adaptation would drift.
    pub torque_applied: bool,
}

impl Default for CycleInputs {
    fn default() -> Self {
        CycleInputs {
            cycle: 0,
            t: 0.0,
            dt: 0.0,
            q: [0.0; 2],
            qd: [0.0; 2],
            force: [0.0; 2],
            force_status: ForceStatus::NotAvailable,
            handle: HandleSwitch::Released,
            psd: None,
            psd_intensity: 0.0,
            fresh: [false; SensorId::COUNT],
            state: State::Disabled,
            torque_applied: false,
        }
    }
}

/// What the law reports besides the torque, for the record (zero where a law
/// has no such quantity).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LawDiag {
    /// Task-space position x used this cycle (image \[V\] or plane \[m\]).
    pub x: [f64; 2],
    /// Desired position x_d.
    pub x_d: [f64; 2],
    /// Region error d_eps (8), (10).
    pub d_eps: [f64; 2],
    /// Sliding vector s = qdot - qdot_r (11).
    pub s: [f64; 2],
    /// Parameter estimate theta_hat.
    pub theta_hat: [f64; 3],
    /// Lyapunov function V (15).
    pub lyapunov: f64,
    /// Region function value f(x) (4).
    pub f: f64,
    /// The region the end effector is in (human, robot, or no view of the spot).
    pub region: ActiveRegion,
    /// Whether x is image-space (the PSD sees the spot).
    pub image_space: bool,
    /// Whether the law had a task-space position x this cycle (image space:
    /// the PSD saw the spot; Cartesian: always, from the encoders).
    pub x_measured: bool,
    /// The three terms of tau (13), which add up to it \[N m\].
    pub tau_terms: TorqueTerms,
    /// The joint reference velocity qdot_r (11) \[rad/s\].
    pub qdot_r: [f64; 2],
    /// The friction estimate (b_1, b_2, c_1, c_2) (zeros without friction
    /// adaptation).
    pub theta_f_hat: [f64; 4],
    /// Whether the robot region's drive is scaled for a hand on the handle
    /// this cycle (beta < 1 or moving, `law/handover.rs`): (15)-(16) then
    /// hold for V_beta with its beta_dot P term, not for the paper's V.
    pub handing_over: bool,
}

/// tau (13) = -J^T Delta eps - K_s s + Y_d theta_hat, term by term \[N m\]:
/// which part of the law asks for a torque.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TorqueTerms {
    /// -J^T Delta eps: the region error's pull.
    pub region: [f64; 2],
    /// -K_s s: the sliding vector's damping.
    pub damping: [f64; 2],
    /// Y_d(q, qdot, qdot_r, qddot_r) theta_hat: the model's feed-forward.
    pub feedforward: [f64; 2],
}

/// The law's answer for one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CycleOutput {
    /// Joint torques \[N m\].
    pub tau: [f64; 2],
    /// Quantities for the record.
    pub diag: LawDiag,
}

/// The control law as the loop sees it. Implementations must not allocate,
/// lock or do I/O in `update`.
pub trait ControlLaw: Send {
    /// Compute this cycle's torque.
    fn update(&mut self, inp: &CycleInputs) -> CycleOutput;
}

/// Which way a frame crossed the bus (the recorder's type).
pub use srx_driver::log::mcap::FrameDir;

/// One cycle, as recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleRecord {
    /// Cycle number k.
    pub cycle: u64,
    /// Experiment time t = k T \[s\].
    pub t: f64,
    /// The bus's clock when the cycle's Sync went out.
    pub bus_t: Timestamp,
    /// Safety state at the end of the cycle.
    pub state: State,
    /// What the law saw.
    pub inputs: CycleInputs,
    /// What the law computed (also in dry run and when torque is not allowed).
    pub output: CycleOutput,
    /// The torque actually sent with Enable=On; `None` when zero/Off or not sent.
    pub tau_applied: Option<[f64; 2]>,
    /// Whether a TorqueCmd went out this cycle.
    pub torque_cmd_sent: bool,
    /// The ControllerCmd sent this cycle.
    pub command: Option<Command>,
    /// The last EcuStatus seen (any cycle).
    pub ecu: Option<EcuStatus>,
    /// The fault that happened in this cycle.
    pub fault: Option<Fault>,
    /// Sync-to-TorqueCmd time \[ns\].
    pub compute_ns: u64,
}

/// A command frame (TorqueCmd, ControllerCmd) on the bus that this
/// controller did not send, seen with authentication on: another node
/// without the key, a replay or a forgery. The ECU refuses it (EcuStatus
/// RejectedAuth); the controller records it and keeps running.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SecurityEvent {
    /// Bus time the frame was received.
    pub t: Timestamp,
    /// The cycle the loop was in.
    pub cycle: u64,
    /// The frame's CAN id.
    pub id: u32,
    /// Foreign command frames seen so far in this run, this one included.
    pub count: u64,
}

/// Where the loop hands its records. Implementations must never block, lock
/// for long or allocate (a bounded queue that drops and counts when full).
pub trait RecordSink: Send {
    /// A frame that crossed the bus, with the bus's timestamp.
    fn frame(&mut self, dir: FrameDir, t: Timestamp, frame: &Frame);
    /// One cycle's record.
    fn state(&mut self, rec: &CycleRecord);
    /// The run's statistics so far, about once a second of experiment time
    /// (and once at the end, before `finish`).
    fn stats(&mut self, _t: Timestamp, _stats: &RunStats) {}
    /// A command frame on the bus that this controller did not send, seen
    /// while authenticating (the ECU refuses it): a security event.
    fn security(&mut self, _event: &SecurityEvent) {}
    /// The end of the run (off the hot path): statistics and how it ended.
    fn finish(&mut self, _stats: &RunStats, _outcome: &Outcome) {}
    /// Records dropped so far because the sink was full.
    fn dropped(&self) -> u64 {
        0
    }
}

/// A sink that keeps nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NullSink;

impl RecordSink for NullSink {
    fn frame(&mut self, _dir: FrameDir, _t: Timestamp, _frame: &Frame) {}
    fn state(&mut self, _rec: &CycleRecord) {}
}

/// How the loop paces its cycles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClockMode {
    /// Absolute period boundaries on CLOCK_MONOTONIC.
    Realtime,
    /// Next Sync as soon as the command is out.
    Lockstep,
    /// Lockstep (the ECU's physics advances one period per Sync, and the loop
    /// waits for every frame of the cycle), but each Sync goes out on a
    /// wall-clock period boundary: wall-clock pace for a person in the loop
    /// on a machine that cannot promise realtime. A stall of the machine
    /// pauses the experiment (the boundaries move on with it) instead of
    /// losing frames.
    Paced,
}

impl ClockMode {
    /// Whether cycles wait for wall-clock period boundaries.
    pub fn paces(self) -> bool {
        matches!(self, ClockMode::Realtime | ClockMode::Paced)
    }
}

/// The loop's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopConfig {
    /// The period T.
    pub period: Duration,
    /// Cycles to run (the experiment's duration / T).
    pub cycles: u64,
    /// Realtime or lockstep.
    pub clock: ClockMode,
    /// Realtime: stop collecting this fraction of T after the boundary (0 < f < 1).
    pub deadline_fraction: f64,
    /// Lockstep: stop collecting after this much wall time per cycle.
    pub lockstep_timeout: Duration,
    /// Compute and record, never send TorqueCmd nor ControllerCmd.
    pub dry_run: bool,
    /// Drive the arm (else the loop only observes).
    pub arm: bool,
    /// The operator confirmed enabling before the run (`--confirm-enable`;
    /// the demo and test helpers confirm for themselves). Without it the
    /// loop observes until a [`Confirmation`] given to [`run_with`] says so.
    /// The controller never resets or enables the ECU without one of them.
    pub confirmed: bool,
    /// The ECU fault code the operator acknowledged (`--ack-fault NAME`): a
    /// latched Fault/Estop with this code is reset on confirmation (PowerUp
    /// needs no acknowledgement).
    pub ack_fault: Option<u8>,
    /// End the run at the first fault (else keep cycling with zero torque).
    pub stop_on_fault: bool,
    /// Wall-clock limit for the enable conditions to hold (ECU Ready and at
    /// rest, all sample frames, ...) from the operator's confirmation. In lockstep a silent ECU costs a whole
    /// `lockstep_timeout` per cycle, so the safety machine's limit in periods
    /// alone could take minutes; this bounds it in real time.
    pub ready_timeout: Duration,
    /// Authenticate TorqueCmd and ControllerCmd with this key (`--key`);
    /// `None`: unauthenticated, protocol 2.0's behaviour (Mac 0, and a
    /// foreign command is `Fault::ForeignMaster`).
    pub auth: Option<Key>,
    /// Realtime clock: this many cycles in a row that end after their period
    /// (an overrun: compute, a stall, a slow bus) are a fault; `None`, and
    /// the paced clock (whose simulated physics waits for the loop): counted only.
    pub max_consecutive_overruns: Option<u32>,
    /// The joint backend: the SRX-4CH's ECU (default) or the drives the
    /// experiment file's `[arm] joints` names ([`crate::backend`]).
    pub backend: BackendConfig,
}

impl LoopConfig {
    /// A config for `duration_s` at `rate_hz`, lockstep, stopping on fault,
    /// driving the arm once confirmed (not confirmed: set `confirmed` or give
    /// a [`Confirmation`]).
    pub fn new(rate_hz: f64, duration_s: f64) -> Self {
        let period = Duration::from_secs_f64(1.0 / rate_hz);
        LoopConfig {
            period,
            cycles: (duration_s * rate_hz).round() as u64,
            clock: ClockMode::Lockstep,
            deadline_fraction: 0.6,
            lockstep_timeout: Duration::from_millis(200),
            dry_run: false,
            arm: true,
            confirmed: false,
            ack_fault: None,
            stop_on_fault: true,
            ready_timeout: Duration::from_secs(5),
            max_consecutive_overruns: Some(DEFAULT_MAX_CONSECUTIVE_OVERRUNS),
            auth: None,
            backend: BackendConfig::SrxEcu,
        }
    }
}

/// Default of [`LoopConfig::max_consecutive_overruns`]: 10 periods (20 ms at
/// 500 Hz) of a loop that cannot keep up is not a loop that controls the arm.
pub const DEFAULT_MAX_CONSECUTIVE_OVERRUNS: u32 = 10;

/// What the operator sees before confirming (the terminal prompt of
/// `srx-controller run`): the ECU's last status and this cycle's samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreEnableView {
    /// The cycle.
    pub cycle: u64,
    /// The last E2E-valid EcuStatus.
    pub ecu: Option<EcuStatus>,
    /// Joint angles \[rad\] (latest received).
    pub q: [f64; 2],
    /// Joint speeds \[rad/s\] (latest received).
    pub qd: [f64; 2],
    /// Force on the end effector \[N\] and the sensor's status (latest received).
    pub force: [f64; 2],
    /// The force sensor's status.
    pub force_status: ForceStatus,
}

/// The operator's confirmation during a run: the loop publishes what the
/// operator should see ([`view`](Self::view), without ever waiting for the
/// lock) and starts the enable sequence once [`confirm`](Self::confirm) is called.
#[derive(Debug, Default)]
pub struct Confirmation {
    confirmed: AtomicBool,
    view: Mutex<Option<PreEnableView>>,
}

impl Confirmation {
    /// Not confirmed yet.
    pub fn new() -> Self {
        Confirmation::default()
    }
    /// The operator confirms enabling.
    pub fn confirm(&self) {
        self.confirmed.store(true, Ordering::Release);
    }
    /// Whether the operator has confirmed.
    pub fn confirmed(&self) -> bool {
        self.confirmed.load(Ordering::Acquire)
    }
    /// What the loop saw last (`None` before its first cycle).
    pub fn view(&self) -> Option<PreEnableView> {
        match self.view.lock() {
            Ok(v) => *v,
            Err(p) => *p.into_inner(),
        }
    }
    /// Publish, if the lock is free (the loop never waits for it).
    fn publish(&self, v: PreEnableView) {
        if let Ok(mut g) = self.view.try_lock() {
            *g = Some(v);
        }
    }
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// All cycles ran; the arm was disabled at the end.
    Completed,
    /// Stopped by request (SIGINT/SIGTERM); the arm was disabled.
    Stopped,
    /// A fault: torque zeroed, Disable sent.
    Faulted(Fault),
}

/// The result of a run.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// How it ended.
    pub outcome: Outcome,
    /// The cycle the run ended in.
    pub last_cycle: u64,
    /// The fault's cycle, if any.
    pub fault_cycle: Option<u64>,
    /// Statistics.
    pub stats: RunStats,
    /// Whether the machine ever reached Enabled.
    pub reached_enabled: bool,
}

/// Run the loop until `cfg.cycles` cycles ran, `stop` is set, or a fault
/// (with `stop_on_fault`). Run it on a dedicated thread for the realtime
/// clock (see [`rt::setup_thread`]). The arm is driven only if
/// `cfg.confirmed`; [`run_with`] takes a confirmation given later.
pub fn run(
    bus: &mut dyn Bus,
    law: &mut dyn ControlLaw,
    sink: &mut dyn RecordSink,
    limits: SafetyLimits,
    cfg: &LoopConfig,
    stop: &AtomicBool,
) -> RunResult {
    run_with(bus, law, sink, limits, cfg, stop, None)
}

/// [`run`], with the operator's confirmation possibly given while the loop
/// runs (`confirmation`; the wait for the enable conditions starts with it).
pub fn run_with(
    bus: &mut dyn Bus,
    law: &mut dyn ControlLaw,
    sink: &mut dyn RecordSink,
    limits: SafetyLimits,
    cfg: &LoopConfig,
    stop: &AtomicBool,
    confirmation: Option<&Confirmation>,
) -> RunResult {
    let mut lp = Loop {
        confirmation,
        armed_at: None,
        bus,
        sink,
        safety: Safety::new(limits, cfg.dry_run),
        cfg: *cfg,
        stats: RunStats::default(),
        inputs: CycleInputs {
            dt: cfg.period.as_secs_f64(),
            ..CycleInputs::default()
        },
        obs: Observation::default(),
        seq: 0,
        auth: cfg.auth.as_ref().map(Authenticator::new),
        echo_parts: [0.0; 2],
        backend: backend::build(&cfg.backend, cfg.dry_run),
        t0: 0,
        stats_every: (1.0 / cfg.period.as_secs_f64()).round().max(1.0) as u64,
        fault_cycle: None,
        reached_enabled: false,
        consecutive_overruns: 0,
    };
    let outcome = lp.run(law, stop);
    lp.stats.records_dropped = lp.sink.dropped();
    lp.stats.receive_drops = lp.bus.receive_drops();
    lp.stats.last_ecu_status = lp.safety.last_status();
    let t_end = lp.bus.now();
    lp.sink.stats(t_end, &lp.stats);
    lp.sink.finish(&lp.stats, &outcome);
    RunResult {
        outcome,
        last_cycle: lp.inputs.cycle,
        fault_cycle: lp.fault_cycle,
        stats: lp.stats,
        reached_enabled: lp.reached_enabled,
    }
}

/// A cycle's verdict where the first fault wins. It starts as the safety
/// machine's verdict on the observation; each later check in the cycle (the
/// overrun count, the ready timeout, the torque checks, a failed send) runs
/// and replaces it only while nothing has faulted in this cycle. After a
/// fault no check runs: its verdict (zero torque, its reaction) is what is
/// sent and recorded. (A second `fault_now` on the faulted machine would
/// even answer a verdict without a fault.) Copy-only: allocates nothing.
#[derive(Clone, Copy, Debug)]
struct FirstFault {
    verdict: Verdict,
}

impl FirstFault {
    fn new(verdict: Verdict) -> Self {
        FirstFault { verdict }
    }

    /// The verdict so far.
    fn verdict(&self) -> Verdict {
        self.verdict
    }

    /// Runs `check` unless this cycle has faulted already; the verdict it
    /// returns, if any, takes over. Returns whether one did.
    fn unless_faulted(&mut self, check: impl FnOnce() -> Option<Verdict>) -> bool {
        if self.verdict.new_fault.is_some() {
            return false;
        }
        match check() {
            Some(v) => {
                self.verdict = v;
                true
            }
            None => false,
        }
    }
}

struct Loop<'a> {
    confirmation: Option<&'a Confirmation>,
    /// CLOCK_MONOTONIC when the operator's confirmation took effect \[ns\].
    armed_at: Option<u64>,
    bus: &'a mut dyn Bus,
    sink: &'a mut dyn RecordSink,
    safety: Safety,
    cfg: LoopConfig,
    stats: RunStats,
    inputs: CycleInputs,
    obs: Observation,
    /// The ControllerCmd counter: Sequence is its low 8 bits, and with
    /// authentication it is the freshness value.
    seq: u32,
    /// `cfg.auth`'s CMAC state, set up once.
    auth: Option<Authenticator>,
    /// The torque echo of joints 1 and 2 from this cycle's JointState and
    /// JointVelocity, as they come in.
    echo_parts: [f64; 2],
    /// The joints' protocol at the wire boundary (boxed once, before the loop).
    backend: Box<dyn JointBackend>,
    /// CLOCK_MONOTONIC at the start of the run \[ns\].
    t0: u64,
    /// Hand the statistics to the sink every this many cycles (about 1 s).
    stats_every: u64,
    fault_cycle: Option<u64>,
    reached_enabled: bool,
    /// Cycles in a row that ended after their period (realtime, paced).
    consecutive_overruns: u32,
}

impl Loop<'_> {
    fn run(&mut self, law: &mut dyn ControlLaw, stop: &AtomicBool) -> Outcome {
        if let Some(code) = self.cfg.ack_fault {
            self.safety.acknowledge(code);
        }
        let period_ns = self.cfg.period.as_nanos() as u64;
        let mut t0 = rt::mono_now_ns();
        self.t0 = t0;
        let mut k: u64 = 0;
        let mut fault: Option<Fault> = None;
        while k < self.cfg.cycles {
            if stop.load(Ordering::Relaxed) {
                self.finish_disabled();
                return Outcome::Stopped;
            }
            // Pace.
            if self.cfg.clock == ClockMode::Paced && k > 0 {
                let boundary = t0 + k * period_ns;
                let now = rt::mono_now_ns();
                if now < boundary {
                    rt::sleep_until_ns(boundary);
                    self.stats.jitter.record(rt::mono_now_ns().saturating_sub(boundary));
                } else {
                    // Behind: the experiment waited for the machine. Move the
                    // boundaries on, so it goes on at wall-clock pace rather
                    // than catching up in a burst.
                    self.stats.jitter.record(now - boundary);
                    if now - boundary >= period_ns {
                        self.stats.skipped_periods += (now - boundary) / period_ns;
                        t0 = now - k * period_ns;
                    }
                }
            }
            let boundary = t0 + k * period_ns;
            if self.cfg.clock == ClockMode::Realtime && k > 0 {
                let now = rt::mono_now_ns();
                if now < boundary {
                    rt::sleep_until_ns(boundary);
                    self.stats.jitter.record(rt::mono_now_ns().saturating_sub(boundary));
                } else {
                    let behind = (now - boundary) / period_ns;
                    if behind > 0 {
                        // Overran whole periods: skip their numbers so t = k T stays true.
                        let skip = behind.min(self.cfg.cycles - k);
                        self.stats.skipped_periods += skip;
                        k += skip;
                        if k >= self.cfg.cycles {
                            break;
                        }
                    }
                    self.stats.jitter.record(now.saturating_sub(t0 + k * period_ns));
                }
            }
            let cycle_start = rt::mono_now_ns();
            let deadline = match self.cfg.clock {
                ClockMode::Realtime => {
                    t0 + k * period_ns + (period_ns as f64 * self.cfg.deadline_fraction.clamp(0.05, 0.95)) as u64
                }
                ClockMode::Lockstep | ClockMode::Paced => cycle_start + self.cfg.lockstep_timeout.as_nanos() as u64,
            };
            let period_end = t0 + (k + 1) * period_ns;

            match self.cycle(k, law, cycle_start, deadline, period_end) {
                Ok(()) => {}
                Err(f) => {
                    if fault.is_none() {
                        fault = Some(f);
                        self.fault_cycle = Some(k);
                        tracing::error!(cycle = k, "fault: {f}");
                    }
                    if self.cfg.stop_on_fault {
                        self.stats.cycles += 1;
                        return Outcome::Faulted(f);
                    }
                }
            }
            self.stats.cycles += 1;
            k += 1;
        }
        match fault {
            Some(f) => Outcome::Faulted(f),
            None => {
                self.finish_disabled();
                Outcome::Completed
            }
        }
    }

    /// End of run: disable the arm if it was driven.
    fn finish_disabled(&mut self) {
        if let Some(cmd) = self.safety.disable() {
            // A failed send at the very end is only logged: the ECU's watchdog
            // zeroes the torque anyway once TorqueCmds stop.
            if let Err(e) = self.send_command(cmd, 0) {
                tracing::warn!("could not send Disable at the end of the run: {e}");
            }
            self.seq = self.seq.wrapping_add(1);
            tracing::info!("arm disabled");
        }
    }

    /// Send `cmd` as the backend carries it out (the SRX-4CH's ECU: one
    /// ControllerCmd with the current counter, signed when authenticating).
    fn send_command(&mut self, cmd: Command, ack_fault: u8) -> Result<(), srx_driver::bus::BusError> {
        let mut tx = TxList::new();
        self.backend
            .command(cmd, self.seq, ack_fault, self.auth.as_ref(), &mut tx);
        self.send_all(&tx)
    }

    fn send_all(&mut self, tx: &TxList) -> Result<(), srx_driver::bus::BusError> {
        for f in tx.iter() {
            self.send(f)?;
        }
        Ok(())
    }

    fn send(&mut self, f: &Frame) -> Result<(), srx_driver::bus::BusError> {
        self.bus.send(f)?;
        self.stats.frames_tx += 1;
        let t = self.bus.now();
        self.sink.frame(FrameDir::Tx, t, f);
        Ok(())
    }

    /// One cycle. `Err` is a fault that happened in it (already acted on:
    /// zero torque and Disable sent).
    fn cycle(
        &mut self,
        k: u64,
        law: &mut dyn ControlLaw,
        cycle_start: u64,
        deadline: u64,
        period_end: u64,
    ) -> Result<(), Fault> {
        self.obs = Observation {
            cycle: k,
            ..Observation::default()
        };
        // 1. Drain what arrived since the last command (late frames of cycle k-1).
        self.drain(k);
        let bus_t = self.bus.now();
        if let Err(e) = self.send(&wire::sync(k)) {
            tracing::error!("sending Sync({k}) on {}: {e}", self.bus.name());
            self.obs.bus_error = Some(BusFault::from_error(&e));
        }
        // What asks the drives for this cycle's samples (MIT mode's poll).
        if self.obs.bus_error.is_none() {
            let mut tx = TxList::new();
            self.backend.after_sync(k, &mut tx);
            if let Err(e) = self.send_all(&tx) {
                self.obs.bus_error = Some(BusFault::from_error(&e));
            }
        }
        // 2. Collect.
        if self.obs.bus_error.is_none() {
            self.collect(k, deadline);
        }
        // What only the backend sees (a drive's error by name, a silent node),
        // and a stop's next step.
        let mut tx = TxList::new();
        self.obs.drive_fault = self.backend.tick(k, &mut tx);
        if !tx.is_empty() && !self.cfg.dry_run {
            if let Err(e) = self.send_all(&tx) {
                self.obs.bus_error = Some(BusFault::from_error(&e));
            }
        }
        for s in SensorId::ALL {
            if !self.obs.fresh[s.index()] {
                self.stats.missing_frames[s.index()] += 1;
            }
        }
        if !self.obs.fresh.iter().all(|&b| b) {
            self.stats.missed += 1;
        }
        // 3. Safety, law, torque check. The operator's confirmation starts
        // the enable sequence (and the wait for its conditions).
        if self.cfg.arm && self.armed_at.is_none() {
            if self.cfg.confirmed || self.confirmation.is_some_and(|c| c.confirmed()) {
                self.safety.request_arm();
                self.armed_at = Some(cycle_start);
                if self.cfg.confirmed {
                    // `--confirm-enable`, or a caller that confirms for itself
                    // (the demo's simulated arm, a replay): no operator was asked.
                    tracing::info!(cycle = k, "enabling: confirmed before the run");
                } else {
                    tracing::info!(cycle = k, "enabling confirmed by the operator at the prompt");
                }
            } else if let Some(c) = self.confirmation {
                c.publish(PreEnableView {
                    cycle: k,
                    ecu: self.safety.last_status().or(self.obs.status),
                    q: self.inputs.q,
                    qd: self.inputs.qd,
                    force: self.inputs.force,
                    force_status: self.inputs.force_status,
                });
            }
        }
        let before = self.safety.state();
        let mut first = FirstFault::new(self.safety.observe(&self.obs));
        if let Some(n) = self.cfg.max_consecutive_overruns
            && self.cfg.clock == ClockMode::Realtime
            && self.consecutive_overruns >= n
        {
            first.unless_faulted(|| {
                Some(self.safety.fault_now(Fault::Overruns {
                    cycles: self.consecutive_overruns,
                }))
            });
        }
        if first.verdict().state == State::Disabled
            && !self.reached_enabled
            && let Some(armed_at) = self.armed_at
            && cycle_start.saturating_sub(armed_at) > self.cfg.ready_timeout.as_nanos() as u64
        {
            first.unless_faulted(|| {
                Some(self.safety.fault_now(Fault::EcuNotReady {
                    periods: k.min(u32::MAX as u64) as u32,
                    last: self.safety.last_status().map(|s| s.state),
                    unmet: self.safety.unmet(),
                }))
            });
        }
        // The verdict on what reached the bus; the torque checks below may still fault.
        let observed = first.verdict();
        self.inputs.cycle = k;
        self.inputs.t = k as f64 * self.inputs.dt;
        self.inputs.fresh = self.obs.fresh;
        self.inputs.state = observed.state;
        // While the torque ramps in the arm answers only part of the law's
        // torque: the law must not adapt on it.
        self.inputs.torque_applied = observed.torque_allowed && observed.torque_scale >= 1.0;
        let law_start = rt::mono_now_ns();
        let output = law.update(&self.inputs);
        self.stats.law.record(rt::mono_now_ns().saturating_sub(law_start));
        // The collaborative limits: torque check, tip speed and contact, the
        // speed limiter and the slew limit (`output` keeps the law's own torque).
        // The ramp after enabling scales the law's torque first, so that the
        // limits and the slew limit see what will be sent.
        let s = observed.torque_scale;
        let ramped = [output.tau[0] * s, output.tau[1] * s];
        let mut tau_cmd = ramped;
        // The law's own torque over the limit is a fault at once, ramp or not.
        first.unless_faulted(|| self.safety.check_torque(output.tau));
        first.unless_faulted(|| {
            let (tau, v) = self.safety.limit_torque(ramped, output.diag.region);
            tau_cmd = tau;
            v
        });
        // 4. Write: the torque (zero unless allowed; ramped in after
        // enabling), then any ControllerCmd.
        let (mut tau_applied, mut sent) = (None, false);
        match self.write(k, first.verdict().torque_allowed, tau_cmd) {
            Ok((a, s)) => (tau_applied, sent) = (a, s),
            Err(b) => {
                first.unless_faulted(|| Some(self.safety.bus_error(b)));
            }
        }
        self.safety.sent(sent.then(|| tau_applied.unwrap_or([0.0; 2])));
        let mut command = None;
        if let Some(cmd) = first.verdict().command {
            match self.send_command(cmd, first.verdict().ack_fault) {
                Ok(()) => command = Some(cmd),
                Err(e) => {
                    tracing::error!("sending ControllerCmd {cmd:?} on {}: {e}", self.bus.name());
                    // A command failed to go out: fault, zero torque and try its reaction.
                    if first.unless_faulted(|| Some(self.safety.bus_error(BusFault::from_error(&e)))) {
                        let _ = self.write(k, false, [0.0; 2]);
                        if let Some(r) = first.verdict().command {
                            self.seq = self.seq.wrapping_add(1);
                            if self.send_command(r, 0).is_ok() {
                                command = Some(r);
                            }
                        }
                    }
                }
            }
            self.seq = self.seq.wrapping_add(1);
        }
        // The cycle's verdict, final: what is recorded and returned.
        let verdict = first.verdict();
        let now = rt::mono_now_ns();
        let compute_ns = now.saturating_sub(cycle_start);
        self.stats.compute.record(compute_ns);
        if self.cfg.clock.paces() && now > period_end {
            self.stats.late += 1;
            self.consecutive_overruns = self.consecutive_overruns.saturating_add(1);
        } else {
            self.consecutive_overruns = 0;
        }
        if verdict.state == State::Enabled {
            self.reached_enabled = true;
        }
        if verdict.state != before {
            tracing::info!(cycle = k, "safety: {} -> {}", before.name(), verdict.state.name());
        }
        // 5. Record.
        let rec = CycleRecord {
            cycle: k,
            t: self.inputs.t,
            bus_t,
            state: verdict.state,
            inputs: self.inputs,
            output,
            tau_applied,
            torque_cmd_sent: sent,
            command,
            ecu: self.safety.last_status(),
            fault: verdict.new_fault,
            compute_ns,
        };
        self.sink.state(&rec);
        if self.stats_every > 0 && (k + 1) % self.stats_every == 0 {
            self.stats.records_dropped = self.sink.dropped();
            self.stats.receive_drops = self.bus.receive_drops();
            self.sink.stats(bus_t, &self.stats);
        }
        match verdict.new_fault {
            Some(f) => Err(f),
            None => Ok(()),
        }
    }

    /// Send TorqueCmd(k): `tau` with Enable=On when allowed, else zero with
    /// Enable=Off. Nothing in dry run. Returns (torque applied, whether a frame went out).
    fn write(&mut self, k: u64, allowed: bool, tau: [f64; 2]) -> Result<(Option<[f64; 2]>, bool), BusFault> {
        if self.cfg.dry_run {
            return Ok((None, false));
        }
        let (enable, tau) = if allowed { (true, tau) } else { (false, [0.0; 2]) };
        // The safety check keeps |tau| under limits inside the DBC range, so
        // encoding fails only on a misconfiguration: treat it as a fault.
        let mut tx = TxList::new();
        self.backend
            .torque(k, enable, tau, self.auth.as_ref(), &mut tx)
            .map_err(|e| {
                tracing::error!("TorqueCmd({k}) not encodable: {e}");
                BusFault::Encode
            })?;
        match self.send_all(&tx) {
            Ok(()) => Ok((enable.then_some(tau), true)),
            Err(e) => {
                tracing::error!("sending TorqueCmd({k}) on {}: {e}", self.bus.name());
                Err(BusFault::from_error(&e))
            }
        }
    }

    fn drain(&mut self, k: u64) {
        // Before the first Sync there is no cycle for sensor frames to belong to.
        let prev = k.checked_sub(1);
        loop {
            match self.bus.recv(Duration::ZERO) {
                Ok(Some(tf)) => self.handle(tf.t, &tf.frame, prev, true),
                Ok(None) => return,
                Err(e) => {
                    self.obs.bus_error = Some(BusFault::from_error(&e));
                    return;
                }
            }
        }
    }

    fn collect(&mut self, k: u64, deadline: u64) {
        while !self.obs.fresh.iter().all(|&b| b) {
            let now = rt::mono_now_ns();
            if now >= deadline {
                return;
            }
            match self.bus.recv(Duration::from_nanos(deadline - now)) {
                Ok(Some(tf)) => self.handle(tf.t, &tf.frame, Some(k), false),
                Ok(None) => return,
                Err(e) => {
                    tracing::error!("receiving on {}: {e}", self.bus.name());
                    self.obs.bus_error = Some(BusFault::from_error(&e));
                    return;
                }
            }
        }
    }

    /// Handle one received frame, E2E-checked for `cycle`. `late`: the frame
    /// was drained before Sync(cycle + 1), so a valid sensor frame is late
    /// (counted, not used) rather than fresh.
    fn handle(&mut self, t: Timestamp, frame: &Frame, cycle: Option<u64>, late: bool) {
        self.stats.frames_rx += 1;
        self.sink.frame(FrameDir::Rx, t, frame);
        let mut rx = RxList::new();
        self.backend.classify(frame, cycle, &mut rx);
        for r in rx.iter() {
            self.handle_rx(t, r, late);
        }
    }

    /// Act on one value a received frame meant.
    fn handle_rx(&mut self, t: Timestamp, rx: Rx, late: bool) {
        match rx {
            Rx::Sensor { id, value } => {
                if late {
                    self.stats.late_frames[id.index()] += 1;
                    return;
                }
                if self.obs.fresh[id.index()] {
                    // A second valid frame for the same cycle: a repeat.
                    self.obs.e2e_errors[id.index()] = self.obs.e2e_errors[id.index()].saturating_add(1);
                    self.stats.e2e_error(id, wire::E2eError::Repeated);
                    return;
                }
                self.obs.fresh[id.index()] = true;
                match value {
                    SensorValue::JointState { q, tau_echo } => {
                        self.inputs.q = q;
                        self.obs.q = Some(q);
                        self.echo_parts[0] = tau_echo;
                    }
                    SensorValue::JointVelocity { qd, tau_echo } => {
                        self.inputs.qd = qd;
                        self.obs.qd = Some(qd);
                        self.echo_parts[1] = tau_echo;
                    }
                    SensorValue::ForceSensor { status, handle, f } => {
                        self.inputs.force = f;
                        self.inputs.force_status = status;
                        self.inputs.handle = handle;
                        self.obs.force = Some((status, f));
                        self.obs.handle = Some(handle);
                    }
                    SensorValue::PsdCamera { seen, x, intensity } => {
                        self.inputs.psd = seen.then_some(x);
                        self.inputs.psd_intensity = intensity;
                        self.obs.psd = seen.then_some(x);
                    }
                }
                // The torque echo is whole once both joint frames of this
                // cycle are in (`fresh` is cleared every cycle).
                if self.obs.fresh[SensorId::JointState.index()] && self.obs.fresh[SensorId::JointVelocity.index()] {
                    self.obs.echo = Some(self.echo_parts);
                }
            }
            Rx::BadSensor { id, error } => {
                self.obs.e2e_errors[id.index()] = self.obs.e2e_errors[id.index()].saturating_add(1);
                self.stats.e2e_error(id, error);
            }
            Rx::Status(st) => {
                if st.lost > 0 {
                    self.obs.status_e2e_error = true;
                    self.stats.status_e2e_error(wire::E2eError::Counter {
                        got: st.alive_counter,
                        expected: st.alive_counter.wrapping_sub(st.lost) & 0x0F,
                    });
                }
                self.obs.status = Some(st);
            }
            Rx::BadStatus { error } => {
                self.obs.status_e2e_error = true;
                self.stats.status_e2e_error(error);
            }
            Rx::Other { .. } => {}
            Rx::ForeignMaster { id } if self.auth.is_some() && id != wire::SYNC_ID => {
                // Authenticated: the ECU refuses a command without our key
                // (RejectedAuth). Record it and keep running. A Sync is not
                // authenticated: a second one stays a ForeignMaster fault.
                self.stats.security_events += 1;
                let n = self.stats.security_events;
                if n <= 10 || n % 100 == 0 {
                    tracing::warn!(
                        cycle = self.inputs.cycle,
                        "security: foreign command frame 0x{id:03X} on the bus ({n} so far): not sent by this controller; the ECU refuses it without the key"
                    );
                }
                self.sink.security(&SecurityEvent {
                    t,
                    cycle: self.inputs.cycle,
                    id,
                    count: n,
                });
            }
            Rx::ForeignMaster { id } => self.obs.foreign_master = Some(id),
            Rx::ErrorFrame { class } => self.obs.bus_error = Some(BusFault::ErrorFrame { class }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_fault_of_a_cycle_wins_and_no_check_runs_after_it() {
        let mut safety = Safety::new(SafetyLimits::default(), false);
        let mut first = FirstFault::new(safety.observe(&Observation::default()));
        // Checks that find nothing leave the verdict as it is.
        let quiet = first.verdict();
        assert!(!first.unless_faulted(|| None));
        assert_eq!(first.verdict(), quiet);
        // The first fault takes over, with its reaction.
        let overruns = Fault::Overruns { cycles: 10 };
        assert!(first.unless_faulted(|| Some(safety.fault_now(overruns))));
        // A later check does not run, so neither its fault nor the quiet
        // verdict a faulted machine would answer replaces the first.
        let mut ran = false;
        assert!(!first.unless_faulted(|| {
            ran = true;
            Some(safety.bus_error(BusFault::Io))
        }));
        assert!(!ran);
        let v = first.verdict();
        assert_eq!(
            (v.state, v.new_fault, v.torque_allowed),
            (State::Faulted, Some(overruns), false)
        );
        assert_eq!(v.command, Some(overruns.reaction().command()));
        assert_eq!(safety.fault(), Some(overruns));
    }
}
