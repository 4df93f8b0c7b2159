//! The suite's side of the bus: a bus master that sends `Sync(k)` every
//! period on absolute deadlines, collects the ECU's answers, sends the
//! cycle's `TorqueCmd` and, between cycles, `ControllerCmd`s; and keeps a log
//! of every cycle and every `EcuStatus` for the steps to judge.
//!
//! # Two clocks
//!
//! A real ECU keeps time on its own clock (wall time); a simulated ECU in
//! lockstep keeps the Syncs' time, k T. Where the suite is on time both agree.
//! When the suite falls behind (a loaded machine), the Sync clock runs slow
//! against the wall. So every time the steps measure is taken on both: the
//! bus clock (send and receive stamps) and the cycle clock (Syncs sent in
//! between, times T) ([`Elapsed`]). A "within D" check fails only if both
//! clocks say it took longer than D; a "not before D" check only if both say
//! it came earlier. Waits ([`Budget`]) end only once both their cycle count
//! and their wall time have passed.
//!
//! # Pacing
//!
//! Cycle k is due at t0 + k T (monotonic clock). A late cycle goes out at
//! once, and the next ones follow as fast as the answers allow until the
//! schedule is caught up, so no cycle number is ever skipped (a lockstep ECU
//! would advance its physics over the gap and its watchdog with it). More than
//! [`MAX_CATCH_UP`] periods behind, the schedule restarts from now: a stall of
//! the suite, counted in [`Master::stalls`].
//!
//! # Authentication
//!
//! With a key ([`Master::authenticate`]) every command the suite means is
//! signed (`srx_driver::secoc`): the regular TorqueCmd of cycle k with
//! freshness k mod 2^32, each ControllerCmd with the 32-bit command counter
//! ([`Master::next_counter`]; its low 8 bits are the Sequence). A probe's MAC
//! is what [`ProbeMac`] says; a replay ([`TorqueProbe::replay`]) sends a frame
//! kept from earlier as it was ([`TorqueSent::frame`]).

use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, FrameError, FrameKind, TimedFrame, Timestamp};
use srx_driver::messages::{
    ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand, EcuStatus, EcuStatusFaultCode, EcuStatusState,
    EncodeError, ForceSensor, JointState, JointVelocity, PsdCamera, Sync, TorqueCmd, TorqueCmdEnable,
};
use srx_driver::secoc::{self, AuthError, Authenticator, Key};
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The sample frames every Sync is answered with, in the contract's order.
pub const SAMPLE_IDS: [u32; 4] = [JointState::ID, JointVelocity::ID, ForceSensor::ID, PsdCamera::ID];
/// Their names, in the same order.
pub const SAMPLE_NAMES: [&str; 4] = [
    JointState::NAME,
    JointVelocity::NAME,
    ForceSensor::NAME,
    PsdCamera::NAME,
];
/// Their lengths (DBC DLC), in the same order.
pub const SAMPLE_DLC: [usize; 4] = [JointState::DLC, JointVelocity::DLC, ForceSensor::DLC, PsdCamera::DLC];

/// Periods the suite may fall behind its schedule before it restarts it.
pub const MAX_CATCH_UP: u32 = 10;

/// Syncs in a row without a single answer before the run gives up.
pub const MAX_UNANSWERED: u32 = 10;

/// Why a run could not go on.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The bus failed (gone, down, bus-off): the suite cannot go on.
    #[error("the bus failed: {0}")]
    Bus(#[from] BusError),
    /// A frame only a bus master sends, that the suite did not send.
    #[error(
        "another bus master is on the bus: a {name} frame (id 0x{id:03X}) the suite did not send; stop the controller (or any other tool sending it) and run the suite alone"
    )]
    ForeignMaster {
        /// The frame's id.
        id: u32,
        /// The message's name.
        name: &'static str,
    },
    /// The ECU answered no Sync for [`MAX_UNANSWERED`] cycles.
    #[error(
        "the ECU answered none of {0} Syncs in a row (no JointState, JointVelocity, ForceSensor or PsdCamera): is it on this bus, powered, at the same bitrate?"
    )]
    NoAnswer(u32),
    /// SIGINT or SIGTERM.
    #[error("interrupted")]
    Interrupted,
    /// A frame the suite builds could not be encoded (a bug of the suite).
    #[error("the suite could not build a frame: {0}")]
    Encode(#[from] EncodeError),
    /// A frame the suite builds does not fit CAN (a bug of the suite).
    #[error("the suite could not build a frame: {0}")]
    Frame(#[from] FrameError),
    /// A frame the suite builds could not be signed (a bug of the suite).
    #[error("the suite could not sign a frame: {0}")]
    Sign(#[from] AuthError),
}

impl RunError {
    /// Whether the ECU is to blame (the run's verdict is a failure), rather
    /// than the bus or the operator.
    pub fn is_ecu_failure(&self) -> bool {
        matches!(self, RunError::NoAnswer(_))
    }
}

/// The index of a sample frame's id in [`SAMPLE_IDS`].
pub fn sample_index(id: u32) -> Option<usize> {
    SAMPLE_IDS.iter().position(|&s| s == id)
}

/// One sample frame as received.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Index in [`SAMPLE_IDS`].
    pub index: usize,
    /// Receive stamp (bus clock).
    pub t: Timestamp,
    /// Data length.
    pub len: usize,
    /// CRC right (false also when the length is wrong).
    pub crc_ok: bool,
    /// AliveCounter (low nibble of byte 1), if the frame has a byte 1.
    pub counter: Option<u8>,
}

impl Sample {
    /// The message's name.
    pub fn name(&self) -> &'static str {
        SAMPLE_NAMES[self.index]
    }
    /// Right length and CRC.
    pub fn valid(&self) -> bool {
        self.crc_ok && self.len == SAMPLE_DLC[self.index]
    }
}

/// Sample frames of one cycle, kept without allocating (the cycle loop
/// allocates nothing): the first [`SampleList::CAP`] are kept, the rest only
/// counted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleList {
    items: [Option<Sample>; SampleList::CAP],
    kept: usize,
    total: usize,
}

impl Default for SampleList {
    fn default() -> Self {
        SampleList {
            items: [None; SampleList::CAP],
            kept: 0,
            total: 0,
        }
    }
}

impl SampleList {
    /// How many are kept.
    pub const CAP: usize = 8;

    /// Add one (kept if there is room).
    pub fn push(&mut self, s: Sample) {
        if let Some(slot) = self.items.get_mut(self.kept) {
            *slot = Some(s);
            self.kept += 1;
        }
        self.total += 1;
    }

    /// How many were added (kept or not).
    pub fn len(&self) -> usize {
        self.total
    }

    /// None added.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// The kept ones, in order.
    pub fn iter(&self) -> impl Iterator<Item = &Sample> {
        self.items[..self.kept].iter().flatten()
    }

    /// The first.
    pub fn first(&self) -> Option<&Sample> {
        self.iter().next()
    }

    /// The last kept.
    pub fn last(&self) -> Option<&Sample> {
        self.iter().last()
    }
}

/// The TorqueCmd the suite sent as a cycle's regular command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorqueSent {
    /// Send stamp (bus clock).
    pub t: Timestamp,
    /// Enable = On.
    pub enable: bool,
    /// The torques \[N m\] (zero with Enable = Off).
    pub tau: [f64; 2],
    /// The frame as sent (signed with a key): what a replay sends again.
    pub frame: Frame,
}

/// One cycle as the suite saw it: from sending Sync(k) to sending Sync(k+1).
#[derive(Clone, Debug, PartialEq)]
pub struct Cycle {
    /// The cycle number.
    pub k: u64,
    /// When Sync(k) went out (bus clock).
    pub sync_t: Timestamp,
    /// How late Sync(k) went out against the schedule \[s\].
    pub late_s: f64,
    /// Sample frames sealed with k (AliveCounter = k mod 16), the first of
    /// each id, in receive order.
    pub samples: SampleList,
    /// Sample frames with another AliveCounter (answers to another Sync, or
    /// late ones) or a second one of an id, received in this cycle's window.
    pub strays: SampleList,
    /// JointState of k \[rad\], if received valid.
    pub q: Option<[f64; 2]>,
    /// JointVelocity of k \[rad/s\], if received valid.
    pub qd: Option<[f64; 2]>,
    /// The torque echo of k (JointState.TauEcho1, JointVelocity.TauEcho2)
    /// \[N m\], if both were received valid.
    pub echo: Option<[f64; 2]>,
    /// The halves of `echo` as they come in.
    echo_parts: (Option<f64>, Option<f64>),
    /// The regular TorqueCmd sent for k, if any.
    pub torque: Option<TorqueSent>,
}

impl Cycle {
    /// All four samples, once each, in the contract's order, each with the
    /// right length and CRC.
    pub fn whole(&self) -> bool {
        self.samples.len() == SAMPLE_IDS.len()
            && self.samples.iter().enumerate().all(|(i, s)| s.index == i && s.valid())
    }

    /// The samples as received, e.g. `JointState, JointVelocity (bad CRC), ...`.
    pub fn describe(&self) -> String {
        if self.samples.is_empty() {
            return "no sample frame".into();
        }
        let mut parts: Vec<String> = self
            .samples
            .iter()
            .map(|s| {
                let mut p = s.name().to_string();
                if s.len != SAMPLE_DLC[s.index] {
                    p.push_str(&format!(" ({} bytes)", s.len));
                } else if !s.crc_ok {
                    p.push_str(" (bad CRC)");
                }
                p
            })
            .collect();
        let missing: Vec<&str> = (0..SAMPLE_IDS.len())
            .filter(|i| !self.samples.iter().any(|s| s.index == *i))
            .map(|i| SAMPLE_NAMES[i])
            .collect();
        if !missing.is_empty() {
            parts.push(format!("missing {}", missing.join(", ")));
        }
        parts.join(", ")
    }

    /// Time from Sync(k) to the last of its samples (bus clock) \[s\].
    pub fn answer_s(&self) -> Option<f64> {
        self.samples.last().map(|s| secs_between(self.sync_t, s.t))
    }
}

/// The rejection and watchdog counters of an EcuStatus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// RejectedCrc.
    pub crc: u8,
    /// RejectedCounter.
    pub counter: u8,
    /// RejectedLimit.
    pub limit: u8,
    /// RejectedState.
    pub state: u8,
    /// RejectedAuth (protocol 3.0: a wrong MAC or a stale freshness value).
    pub auth: u8,
    /// CommandTimeouts.
    pub timeouts: u8,
}

impl Counters {
    /// How many counters there are.
    pub const LEN: usize = 6;

    /// The signal names, in the order of [`Counters::values`].
    pub const NAMES: [&'static str; Counters::LEN] = [
        "RejectedCrc",
        "RejectedCounter",
        "RejectedLimit",
        "RejectedState",
        "RejectedAuth",
        "CommandTimeouts",
    ];

    /// The values in the order of [`Counters::NAMES`].
    pub fn values(&self) -> [u8; Counters::LEN] {
        [self.crc, self.counter, self.limit, self.state, self.auth, self.timeouts]
    }

    /// Rises since `before` (the counters saturate, so a fall is a
    /// counter that went backwards: shown negative).
    pub fn since(&self, before: &Counters) -> [i16; Counters::LEN] {
        let (a, b) = (self.values(), before.values());
        std::array::from_fn(|i| i16::from(a[i]) - i16::from(b[i]))
    }

    /// A description of rises, e.g. `RejectedCrc +1, RejectedState +2`, or `no change`.
    pub fn describe_delta(d: &[i16; Counters::LEN]) -> String {
        let parts: Vec<String> = d
            .iter()
            .zip(Counters::NAMES)
            .filter(|(v, _)| **v != 0)
            .map(|(v, n)| format!("{n} {v:+}"))
            .collect();
        if parts.is_empty() {
            "no counter change".into()
        } else {
            parts.join(", ")
        }
    }
}

/// One EcuStatus as received.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Status {
    /// Its index in [`Master::statuses`].
    pub index: usize,
    /// Receive stamp (bus clock).
    pub t: Timestamp,
    /// The last cycle whose Sync had been sent when it arrived.
    pub after_sync: Option<u64>,
    /// The last cycle whose JointState had arrived before it.
    pub answered: Option<u64>,
    /// CRC right.
    pub crc_ok: bool,
    /// AliveCounter.
    pub counter: u8,
    /// State.
    pub state: EcuStatusState,
    /// FaultCode.
    pub fault: EcuStatusFaultCode,
    /// TorqueActive = 1.
    pub torque_active: bool,
    /// AtRest = 1.
    pub at_rest: bool,
    /// The counters.
    pub counters: Counters,
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.counters;
        write!(
            f,
            "{}/{} ({}, torque {}, rejected crc {} counter {} limit {} state {} auth {}, timeouts {}{})",
            state_name(self.state),
            fault_name(self.fault),
            if self.at_rest { "AtRest" } else { "Moving" },
            if self.torque_active { "active" } else { "off" },
            c.crc,
            c.counter,
            c.limit,
            c.state,
            c.auth,
            c.timeouts,
            if self.crc_ok { "" } else { ", bad CRC" }
        )
    }
}

/// The DBC label of a state (or its raw value).
pub fn state_name(s: EcuStatusState) -> String {
    s.label()
        .map_or_else(|| format!("State {}", s.to_raw()), str::to_string)
}

/// The DBC label of a fault code (or its raw value).
pub fn fault_name(s: EcuStatusFaultCode) -> String {
    s.label()
        .map_or_else(|| format!("FaultCode {}", s.to_raw()), str::to_string)
}

/// The DBC label of a command (or its raw value).
pub fn command_name(c: ControllerCmdCommand) -> String {
    c.label()
        .map_or_else(|| format!("Command {}", c.to_raw()), str::to_string)
}

/// What the suite sends as each cycle's regular TorqueCmd.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Plan {
    /// Zero torque: Enable = On while the ECU is (believed) Enabled, Off otherwise.
    Zero,
    /// These torques \[N m\] while the ECU is (believed) Enabled; zero, Enable
    /// = Off, otherwise.
    Torque([f64; 2]),
    /// No TorqueCmd at all (the watchdog steps).
    Silent,
}

/// How a probe's TorqueCmd carries its MAC when the suite has a key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProbeMac {
    /// Signed for the cycle its AliveCounter stands for (k + `counter_offset`):
    /// a frame the suite means, or one made for another cycle. Mac 0 without a key.
    Genuine,
    /// The genuine MAC with its first byte inverted, the CRC computed over it:
    /// a forgery with a right CRC and AliveCounter.
    Forged,
    /// Mac 0 and a right CRC: what a node without the key sends.
    Unsigned,
}

/// A TorqueCmd the suite sends on purpose wrong, around a cycle's regular one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorqueProbe {
    /// Enable = On.
    pub enable: bool,
    /// The torques \[N m\].
    pub tau: [f64; 2],
    /// Sealed with k + this (0: the cycle's own counter).
    pub counter_offset: i64,
    /// XORed into the CRC byte after sealing (0: the right CRC).
    pub crc_xor: u8,
    /// Data length (7: the right one; shorter cuts the frame).
    pub len: usize,
    /// Sent after the regular TorqueCmd instead of before it.
    pub after_regular: bool,
    /// Its MAC, with a key.
    pub mac: ProbeMac,
    /// Send this frame as it is instead (a replay of a genuine frame sent
    /// earlier); the fields above but `after_regular` are then unused.
    pub replay: Option<Frame>,
}

impl TorqueProbe {
    /// A correct command for the cycle, Enable = On with `tau`.
    pub fn on(tau: [f64; 2]) -> TorqueProbe {
        TorqueProbe {
            enable: true,
            tau,
            counter_offset: 0,
            crc_xor: 0,
            len: TorqueCmd::DLC,
            after_regular: false,
            mac: ProbeMac::Genuine,
            replay: None,
        }
    }

    /// The frame for cycle `k`, its MAC made with `auth` (the suite's key) as
    /// [`TorqueProbe::mac`] says.
    pub fn frame(&self, k: u64, auth: Option<&Authenticator>) -> Result<Frame, RunError> {
        if let Some(f) = self.replay {
            return Ok(f);
        }
        let enable = if self.enable {
            TorqueCmdEnable::On
        } else {
            TorqueCmdEnable::Off
        };
        let counter = k.wrapping_add_signed(self.counter_offset);
        let mut f = TorqueCmd::new(enable, self.tau[0], self.tau[1])?
            .sealed(counter)
            .to_frame();
        if let Some(a) = auth {
            match self.mac {
                // Freshness: the 32-bit cycle the counter stands for.
                ProbeMac::Genuine => a.sign_frame(&secoc::TORQUE_CMD, &mut f, counter as u32)?,
                ProbeMac::Forged => {
                    a.sign_frame(&secoc::TORQUE_CMD, &mut f, counter as u32)?;
                    let d = f.data_mut();
                    d[secoc::TORQUE_CMD.offset] ^= 0xFF;
                    d[0] = srx_driver::e2e::e2e_crc(TorqueCmd::ID, d);
                }
                ProbeMac::Unsigned => {}
            }
        }
        let mut data = [0u8; 8];
        data[..TorqueCmd::DLC].copy_from_slice(f.data());
        data[0] ^= self.crc_xor;
        raw_frame(TorqueCmd::ID, &data[..self.len.min(8)])
    }
}

/// A classic data frame from bytes the suite chose.
pub fn raw_frame(id: u32, data: &[u8]) -> Result<Frame, RunError> {
    Ok(Frame::new(id, data)?)
}

/// A protected ControllerCmd, unsigned: AliveCounter = Sequence mod 16, Mac 0
/// (what an ECU without a key takes; [`Master::controller_frame`] signs).
pub fn controller_cmd(c: ControllerCmdCommand, seq: u8, ack: EcuStatusFaultCode) -> Result<Frame, RunError> {
    Ok(
        ControllerCmd::new(c, f64::from(seq), ControllerCmdAckFault::from_raw(ack.to_raw()))?
            .sealed(u64::from(seq))
            .to_frame(),
    )
}

/// A point in the run that later events are measured from.
#[derive(Clone, Copy, Debug)]
pub struct Mark {
    /// The next cycle to be sent at the mark.
    pub k: u64,
    /// Bus clock at the mark.
    pub t: Timestamp,
    /// Monotonic clock at the mark.
    pub at: Instant,
    /// Statuses received before the mark.
    pub status: usize,
    /// Cycles logged before the mark.
    pub cycle: usize,
}

/// How long a wait may take: it ends once both have passed.
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    /// Cycles sent since the mark.
    pub cycles: u64,
    /// Wall time since the mark.
    pub wall: Duration,
}

impl Budget {
    /// At least `cycles` Syncs and `ms` milliseconds.
    pub const fn new(cycles: u64, ms: u64) -> Budget {
        Budget {
            cycles,
            wall: Duration::from_millis(ms),
        }
    }
}

/// A time measured on both clocks (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Elapsed {
    /// On the bus clock \[s\].
    pub bus_s: f64,
    /// On the cycle clock: Syncs sent in between, times T \[s\].
    pub cycle_s: f64,
}

impl Elapsed {
    /// The shorter of the two: a "within" check passes if this is within.
    pub fn lo(&self) -> f64 {
        self.bus_s.min(self.cycle_s)
    }
    /// The longer of the two: a "not before" check passes if this is not before.
    pub fn hi(&self) -> f64 {
        self.bus_s.max(self.cycle_s)
    }
}

impl fmt::Display for Elapsed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:.1} ms (bus clock) / {:.1} ms (cycle clock)",
            self.bus_s * 1e3,
            self.cycle_s * 1e3
        )
    }
}

/// Seconds from `a` to `b` (negative if `b` is earlier).
pub fn secs_between(a: Timestamp, b: Timestamp) -> f64 {
    (b.0 as f64 - a.0 as f64) * 1e-9
}

/// The worst the suite itself did over some cycles: how late its Syncs went
/// out and the longest gap between two TorqueCmds it sent.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Disturbance {
    /// Largest lateness of a Sync against the schedule \[s\].
    pub sync_late_s: f64,
    /// Largest gap between two consecutive cycles' TorqueCmds (both sent) \[s\].
    pub torque_gap_s: f64,
}

/// The bus master. See the [module docs](self).
pub struct Master<'b> {
    bus: &'b mut dyn Bus,
    stop: &'b AtomicBool,
    period: Duration,
    period_s: f64,
    answer_timeout: Duration,
    next_due: Option<Instant>,
    k: u64,
    /// The next ControllerCmd counter (its low 8 bits are the Sequence).
    seq: u32,
    /// With a key: signs the suite's TorqueCmds and ControllerCmds.
    auth: Option<Authenticator>,
    plan: Plan,
    pre: Option<TorqueProbe>,
    post: Option<TorqueProbe>,
    /// A command that leaves Enabled was sent before cycle `leave`: the
    /// ECU is not believed Enabled until a status fresh against it says so.
    leave: Option<Mark>,
    unanswered: u32,
    last_js: Option<u64>,
    /// Every cycle, in order.
    pub cycles: Vec<Cycle>,
    /// Every EcuStatus that decoded, in order of arrival.
    pub statuses: Vec<Status>,
    /// EcuStatus frames of the wrong length (not decodable).
    pub malformed_statuses: u32,
    /// Times the schedule was restarted after a stall of the suite.
    pub stalls: u32,
    /// Error frames and passing bus conditions survived.
    pub bus_warnings: u32,
    /// Frames the suite could not send for a passing condition (TX buffer full).
    pub send_drops: u32,
}

impl<'b> Master<'b> {
    /// A master on `bus` at `rate_hz`, waiting `answer_timeout` at most for a
    /// Sync's answers; `stop` ends the run (checked every cycle).
    pub fn new(bus: &'b mut dyn Bus, rate_hz: f64, answer_timeout: Duration, stop: &'b AtomicBool) -> Master<'b> {
        let period_s = 1.0 / rate_hz;
        // The Sequence starts somewhere that an earlier run is unlikely to
        // have left as the ECU's last accepted command (a repeat is dropped).
        // Below 256: with a key, the first command an ECU accepts after its
        // power-up must have a counter below 256 (`secoc::CounterWindow`).
        let seq = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| u32::from((d.subsec_nanos() >> 10) as u8));
        Master {
            bus,
            stop,
            period: Duration::from_secs_f64(period_s),
            period_s,
            answer_timeout,
            next_due: None,
            k: 0,
            seq,
            auth: None,
            plan: Plan::Zero,
            pre: None,
            post: None,
            leave: None,
            unanswered: 0,
            last_js: None,
            cycles: Vec::with_capacity(16_384),
            statuses: Vec::with_capacity(512),
            malformed_statuses: 0,
            stalls: 0,
            bus_warnings: 0,
            send_drops: 0,
        }
    }

    /// Sign every TorqueCmd and ControllerCmd the suite means with `key`
    /// (AES-128-CMAC, `srx_driver::secoc`): TorqueCmd with the cycle, ControllerCmd
    /// with the 32-bit command counter.
    pub fn authenticate(&mut self, key: &Key) {
        self.auth = Some(Authenticator::new(key));
    }

    /// Whether the suite signs its commands.
    pub fn authenticates(&self) -> bool {
        self.auth.is_some()
    }

    /// The period T \[s\].
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The bus's name.
    pub fn bus_name(&self) -> String {
        self.bus.name().to_string()
    }

    /// What the regular TorqueCmd of the next cycles is.
    pub fn set_plan(&mut self, plan: Plan) {
        self.plan = plan;
    }

    /// A probe to send with the next cycle (before or after its regular command).
    pub fn probe_next_cycle(&mut self, p: TorqueProbe) {
        if p.after_regular {
            self.post = Some(p);
        } else {
            self.pre = Some(p);
        }
    }

    /// The next ControllerCmd counter (each call a new one); its low 8 bits
    /// are the Sequence.
    pub fn next_counter(&mut self) -> u32 {
        let s = self.seq;
        self.seq = self.seq.wrapping_add(1);
        s
    }

    /// The counter the next command will have, without using it up.
    pub fn peek_counter(&self) -> u32 {
        self.seq
    }

    /// The suite's ControllerCmd with `counter` (Sequence = its low 8 bits),
    /// signed with the key if the suite has one (freshness = the counter).
    pub fn controller_frame(
        &self,
        c: ControllerCmdCommand,
        ack: EcuStatusFaultCode,
        counter: u32,
    ) -> Result<Frame, RunError> {
        let mut f = controller_cmd(c, counter as u8, ack)?;
        self.sign_controller(&mut f, counter)?;
        Ok(f)
    }

    /// Sign a ControllerCmd of the message's length for `counter` (and
    /// recompute its CRC), if the suite has a key.
    pub fn sign_controller(&self, f: &mut Frame, counter: u32) -> Result<(), RunError> {
        if let Some(a) = &self.auth {
            a.sign_frame(&secoc::CONTROLLER_CMD, f, counter)?;
        }
        Ok(())
    }

    /// The latest status with a right CRC.
    pub fn latest(&self) -> Option<Status> {
        self.statuses.iter().rev().find(|s| s.crc_ok).copied()
    }

    /// Whether the ECU is believed Enabled: the latest status says so and no
    /// command that leaves Enabled has been sent since, unless a later status
    /// shows the ECU has handled it.
    pub fn believed_enabled(&self) -> bool {
        self.leave.is_none() && self.latest().is_some_and(|s| s.state == EcuStatusState::Enabled)
    }

    /// A mark at this moment.
    pub fn mark(&self) -> Mark {
        Mark {
            k: self.k,
            t: self.bus.now(),
            at: Instant::now(),
            status: self.statuses.len(),
            cycle: self.cycles.len(),
        }
    }

    /// Whether `s` was certainly sent after the ECU received whatever the
    /// suite sent before `m`: it arrived after the JointState of a cycle sent
    /// after the mark, or after a second Sync sent after the mark (a period
    /// after: a frame in flight at the mark has long arrived).
    pub fn is_fresh(&self, s: &Status, m: &Mark) -> bool {
        s.answered.is_some_and(|a| a >= m.k) || s.after_sync.is_some_and(|a| a > m.k)
    }

    /// The time from `m` to a status, on both clocks.
    pub fn elapsed_to(&self, m: &Mark, s: &Status) -> Elapsed {
        let syncs = s.after_sync.map_or(0, |a| (a + 1).saturating_sub(m.k));
        Elapsed {
            bus_s: secs_between(m.t, s.t),
            cycle_s: syncs as f64 * self.period_s,
        }
    }

    /// The worst lateness and TorqueCmd gap over the cycles from index `from`.
    pub fn disturbance_since(&self, from: usize) -> Disturbance {
        let mut d = Disturbance::default();
        let cycles = self.cycles.get(from..).unwrap_or(&[]);
        for c in cycles {
            d.sync_late_s = d.sync_late_s.max(c.late_s);
        }
        for w in cycles.windows(2) {
            if let (Some(a), Some(b)) = (w[0].torque, w[1].torque) {
                d.torque_gap_s = d.torque_gap_s.max(secs_between(a.t, b.t));
            }
        }
        d
    }

    /// Send a ControllerCmd with the next counter; the mark is taken as it goes out.
    pub fn command(&mut self, c: ControllerCmdCommand, ack: EcuStatusFaultCode) -> Result<Mark, RunError> {
        let counter = self.next_counter();
        self.command_with_counter(c, ack, counter)
    }

    /// Send a ControllerCmd with the counter given (Sequence = its low 8 bits).
    pub fn command_with_counter(
        &mut self,
        c: ControllerCmdCommand,
        ack: EcuStatusFaultCode,
        counter: u32,
    ) -> Result<Mark, RunError> {
        let f = self.controller_frame(c, ack, counter)?;
        self.send_frame(&f, c)
    }

    /// Send any frame as a ControllerCmd would go (between cycles); `meant` is
    /// the command it stands for, so that a command leaving Enabled is
    /// remembered.
    pub fn send_frame(&mut self, f: &Frame, meant: ControllerCmdCommand) -> Result<Mark, RunError> {
        self.drain()?;
        let m = self.mark();
        self.send(f)?;
        match meant {
            ControllerCmdCommand::Disable | ControllerCmdCommand::QuickStop | ControllerCmdCommand::EmergencyStop => {
                self.leave = Some(m)
            }
            // A status that says Enabled after this can only answer it (the
            // leave command before it has been answered by a status that
            // showed the ECU out of Enabled, or it was refused).
            ControllerCmdCommand::Enable => self.leave = None,
            _ => {}
        }
        Ok(Mark { t: self.bus.now(), ..m })
    }

    /// Send a Sync out of turn (the backwards and repeated Sync probes): not a cycle.
    pub fn send_extra_sync(&mut self, k: u64) -> Result<(), RunError> {
        let f = Sync::new(k as f64)?.to_frame();
        self.send(&f)
    }

    /// The cycle number that the next cycle will have.
    pub fn next_k(&self) -> u64 {
        self.k
    }

    /// Run `n` cycles.
    pub fn run_cycles(&mut self, n: u64) -> Result<(), RunError> {
        for _ in 0..n {
            self.cycle()?;
        }
        Ok(())
    }

    /// Run cycles until `done` holds (checked before each) or the budget from
    /// `m` is spent; whether `done` held.
    pub fn run_until(
        &mut self,
        m: &Mark,
        b: Budget,
        mut done: impl FnMut(&Master<'_>) -> bool,
    ) -> Result<bool, RunError> {
        loop {
            if done(self) {
                return Ok(true);
            }
            let spent = self.k.saturating_sub(m.k) >= b.cycles && m.at.elapsed() >= b.wall;
            if spent {
                return Ok(false);
            }
            self.cycle()?;
        }
    }

    /// The first status (right CRC) after `m` that `pred` accepts, running
    /// cycles until it comes or the budget is spent.
    pub fn wait_status(
        &mut self,
        m: &Mark,
        b: Budget,
        pred: impl Fn(&Status) -> bool,
    ) -> Result<Option<Status>, RunError> {
        let find = |me: &Master<'_>| {
            me.statuses
                .get(m.status..)
                .unwrap_or(&[])
                .iter()
                .find(|s| s.crc_ok && pred(s))
                .copied()
        };
        self.run_until(m, b, |me| find(me).is_some())?;
        Ok(find(self))
    }

    /// The first status certainly sent after the ECU received what was sent
    /// before `m` ([`Master::is_fresh`]).
    pub fn wait_fresh_status(&mut self, m: &Mark, b: Budget) -> Result<Option<Status>, RunError> {
        let m2 = *m;
        let find = |me: &Master<'_>| {
            me.statuses
                .get(m2.status..)
                .unwrap_or(&[])
                .iter()
                .find(|s| s.crc_ok && me.is_fresh(s, &m2))
                .copied()
        };
        self.run_until(m, b, |me| find(me).is_some())?;
        Ok(find(self))
    }

    /// The valid statuses received since `m`.
    pub fn statuses_since(&self, m: &Mark) -> impl Iterator<Item = &Status> {
        self.statuses.get(m.status..).unwrap_or(&[]).iter().filter(|s| s.crc_ok)
    }

    /// The cycles logged since `m`.
    pub fn cycles_since(&self, m: &Mark) -> &[Cycle] {
        self.cycles.get(m.cycle..).unwrap_or(&[])
    }

    /// One cycle: wait for its deadline (handling what arrives meanwhile),
    /// Sync(k), its answers, its TorqueCmd.
    pub fn cycle(&mut self) -> Result<(), RunError> {
        if self.stop.load(Ordering::Relaxed) {
            return Err(RunError::Interrupted);
        }
        let now = Instant::now();
        let due = *self.next_due.get_or_insert(now);
        if due > now {
            self.receive_until(due, |_| false)?;
        }
        let now = Instant::now();
        let mut late = now.saturating_duration_since(due);
        if late > self.period * MAX_CATCH_UP {
            self.stalls += 1;
            self.next_due = Some(now);
            late = Duration::ZERO;
        }
        let k = self.k;
        let sync = Sync::new(k as f64)?.to_frame();
        self.send(&sync)?;
        self.cycles.push(Cycle {
            k,
            sync_t: self.bus.now(),
            late_s: late.as_secs_f64(),
            samples: SampleList::default(),
            strays: SampleList::default(),
            q: None,
            qd: None,
            echo: None,
            echo_parts: (None, None),
            torque: None,
        });
        self.k += 1;
        let deadline = Instant::now() + self.answer_timeout;
        self.receive_until(deadline, |c| c.samples.len() >= SAMPLE_IDS.len())?;
        let answered = self.cycles.last().is_some_and(|c| !c.samples.is_empty());
        self.unanswered = if answered { 0 } else { self.unanswered + 1 };
        if self.unanswered >= MAX_UNANSWERED {
            return Err(RunError::NoAnswer(self.unanswered));
        }
        if let Some(p) = self.pre.take() {
            let f = p.frame(k, self.auth.as_ref())?;
            self.send(&f)?;
        }
        let enabled = self.believed_enabled();
        let regular = match self.plan {
            Plan::Silent => None,
            Plan::Zero => Some((enabled, [0.0, 0.0])),
            Plan::Torque(tau) if enabled => Some((true, tau)),
            Plan::Torque(_) => Some((false, [0.0, 0.0])),
        };
        if let Some((on, tau)) = regular {
            let en = if on { TorqueCmdEnable::On } else { TorqueCmdEnable::Off };
            let mut f = TorqueCmd::new(en, tau[0], tau[1])?.sealed(k).to_frame();
            if let Some(a) = &self.auth {
                // Freshness: the 32-bit cycle of the Sync it answers.
                a.sign_frame(&secoc::TORQUE_CMD, &mut f, k as u32)?;
            }
            self.send(&f)?;
            let t = self.bus.now();
            if let Some(c) = self.cycles.last_mut() {
                c.torque = Some(TorqueSent {
                    t,
                    enable: on,
                    tau,
                    frame: f,
                });
            }
        }
        if let Some(p) = self.post.take() {
            let f = p.frame(k, self.auth.as_ref())?;
            self.send(&f)?;
        }
        if let Some(d) = self.next_due.as_mut() {
            *d += self.period;
        }
        Ok(())
    }

    /// Handle whatever has arrived, without waiting.
    pub fn drain(&mut self) -> Result<(), RunError> {
        while let Some(tf) = self.recv(Duration::ZERO)? {
            self.on_frame(&tf)?;
        }
        Ok(())
    }

    fn receive_until(&mut self, deadline: Instant, done: impl Fn(&Cycle) -> bool) -> Result<(), RunError> {
        loop {
            if self.cycles.last().is_some_and(&done) {
                return Ok(());
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(());
            }
            if let Some(tf) = self.recv(deadline - now)? {
                self.on_frame(&tf)?;
            }
        }
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, RunError> {
        match self.bus.recv(timeout) {
            Ok(f) => Ok(f),
            Err(e) if e.is_error_frame() && !matches!(e, BusError::BusOff { .. }) => {
                self.bus_warnings += 1;
                Ok(None)
            }
            Err(e) => Err(e.into()),
        }
    }

    fn send(&mut self, f: &Frame) -> Result<(), RunError> {
        match self.bus.send(f) {
            Ok(()) => Ok(()),
            Err(BusError::TxBufferFull { .. }) => {
                self.send_drops += 1;
                Ok(())
            }
            Err(e) => Err(e.into()),
        }
    }

    fn on_frame(&mut self, tf: &TimedFrame) -> Result<(), RunError> {
        let f = &tf.frame;
        if f.kind != FrameKind::Data || f.extended {
            return Ok(());
        }
        for (id, name) in [
            (Sync::ID, Sync::NAME),
            (TorqueCmd::ID, TorqueCmd::NAME),
            (ControllerCmd::ID, ControllerCmd::NAME),
        ] {
            if f.id == id {
                return Err(RunError::ForeignMaster { id, name });
            }
        }
        if f.id == EcuStatus::ID {
            self.on_status(tf);
            return Ok(());
        }
        let Some(index) = sample_index(f.id) else {
            return Ok(());
        };
        let data = f.data();
        let counter = data.get(1).map(|b| b & 0x0F);
        let len_ok = data.len() == SAMPLE_DLC[index];
        let crc_ok = len_ok && data.first() == Some(&srx_driver::e2e::e2e_crc(f.id, data));
        let sample = Sample {
            index,
            t: tf.t,
            len: data.len(),
            crc_ok,
            counter,
        };
        let Some(c) = self.cycles.last_mut() else {
            return Ok(());
        };
        if counter != Some((c.k % 16) as u8) || c.samples.iter().any(|s| s.index == index) {
            c.strays.push(sample);
            return Ok(());
        }
        c.samples.push(sample);
        if sample.valid() {
            match index {
                // The torque echo rides in the two joint frames (protocol 3.0).
                0 => {
                    if let Ok(m) = JointState::from_frame(f) {
                        c.q = Some([m.q1(), m.q2()]);
                        c.echo_parts.0 = Some(m.tau_echo1());
                    }
                }
                1 => {
                    if let Ok(m) = JointVelocity::from_frame(f) {
                        c.qd = Some([m.qd1(), m.qd2()]);
                        c.echo_parts.1 = Some(m.tau_echo2());
                    }
                }
                _ => {}
            }
            if let (Some(a), Some(b)) = c.echo_parts {
                c.echo = Some([a, b]);
            }
        }
        if index == 0 {
            self.last_js = Some(c.k);
        }
        Ok(())
    }

    fn on_status(&mut self, tf: &TimedFrame) {
        let Ok(m) = EcuStatus::from_frame(&tf.frame) else {
            self.malformed_statuses += 1;
            return;
        };
        let s = Status {
            index: self.statuses.len(),
            t: tf.t,
            after_sync: self.k.checked_sub(1),
            answered: self.last_js,
            crc_ok: m.crc_ok(),
            counter: m.alive_counter_raw() as u8,
            state: m.state(),
            fault: m.fault_code(),
            torque_active: m.torque_active_raw() == 1,
            at_rest: m.at_rest_raw() == 1,
            counters: Counters {
                crc: m.rejected_crc_raw() as u8,
                counter: m.rejected_counter_raw() as u8,
                limit: m.rejected_limit_raw() as u8,
                state: m.rejected_state_raw() as u8,
                auth: m.rejected_auth_raw() as u8,
                timeouts: m.command_timeouts_raw() as u8,
            },
        };
        // The leave command has been handled once a status shows the ECU out
        // of Enabled, or once a status certainly sent after it arrives.
        if let Some(l) = self.leave {
            if s.crc_ok && (s.state != EcuStatusState::Enabled || self.is_fresh(&s, &l)) {
                self.leave = None;
            }
        }
        self.statuses.push(s);
    }
}
