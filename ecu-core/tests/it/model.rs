//! The core's state machine explored exhaustively with the `stateright` model
//! checker, against the contract's invariants (docs/ecu-contract.md), and a
//! deliberately broken variant per invariant that the checker must catch.
//!
//! A state of the model is the real [`Ecu`] (cloned, never re-implemented)
//! plus its surroundings: the model's clock, the bus's last Sync cycle and
//! command Sequence, the last fresh commands sent (for repeats and replays),
//! the arm (still or moving), the encoders (valid or faulty), and ghost
//! variables the properties read: what the ECU showed before the last action,
//! the last action, when a TorqueCmd was last accepted and when the quick stop
//! began. Two states are the same when their `Debug` texts are (every field
//! of the core, with its absolute times): no abstraction can merge states
//! whose futures differ.
//!
//! Actions: every ControllerCmd (fresh, a repeat of the last, a replay of an
//! older one, forged), TorqueCmd (on time, twice, late, forged, over the
//! limit, Enable Off), a Sync (or none: Syncs stop whenever the model chooses
//! other actions), the arm starting or stopping, an encoder fault, the
//! hardware E-stop pressed or released (its input read into the core after
//! every action, as the firmware's loop does), the CAN controller going
//! bus-off and back (no frame arrives while it is off), and the
//! passage of time in four steps (less than a period, a period, the watchdog
//! timeout, the stop time), each followed by the ECU's tick.
//!
//! The bounded depth runs in the test command (`SRX_MODEL_DEPTH`, default
//! below); `scripts/model-check.sh` runs it deeper and prints the numbers.

use crate::bus;
use srx_ecu_core::{Counters, Ecu, EcuConfig, Encoders, Frames, StopMode};
use srx_protocol::frame::{Frame, Timestamp};
use srx_protocol::messages::{
    ControllerCmd, ControllerCmdCommand as Cmd, EcuStatusFaultCode as Code, EcuStatusState as St, TorqueCmdEnable,
};
use srx_protocol::secoc::Authenticator;
use stateright::{Checker, HasDiscoveries, Model, Property};
use std::hash::{Hash, Hasher};

const MS: u64 = 1_000_000;
/// The contract's stop time: the longest a quick stop brakes before torque off.
const STOP_TIME_NS: u64 = 500 * MS;
/// The depth the test command explores from each starting state.
const DEFAULT_DEPTH: usize = 3;

/// The ECU's configuration in the model: the defaults (1 ms, 3 periods, SS1).
fn config() -> EcuConfig {
    EcuConfig::default()
}

/// A deliberately broken ECU (or shell around it): each must break one
/// invariant, and the checker must find the counterexample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mutant {
    /// The real core, untouched.
    None,
    /// A shell that keeps a holding torque in Ready (torque while not Enabled).
    HoldTorqueInReady,
    /// A shell that resets a latched fault by itself on every Sync (the latch).
    ResetsBySelf,
    /// A view that reports the latest cause in Estop, not the first.
    LatestCause,
    /// A shell that ticks the core only on Syncs: the watchdog stands still when they stop.
    WatchdogOnBusTime,
    /// A shell that repairs the CRC of every frame before the core sees it (forgeries accepted).
    RepairsCrc,
    /// A core configured to coast (torque off at once) instead of braking.
    Coasts,
    /// A core whose quick stop may brake for ten times the stop time.
    LongStop,
    /// Counters that wrap at `u32::MAX` instead of saturating.
    WrappingCounters,
    /// A shell that lets a quick stop finish before it reports the hardware E-stop.
    EstopAfterBraking,
    /// A drive without the dynamic brake in Fault (a free arm after a stop).
    NoHoldInFault,
    /// A view that never reports motion while stopped.
    MotionUnreported,
    /// A shell that does not tell the core of a bus-off (the old simulator's).
    IgnoresBusOff,
    /// A shell whose ECU clock moves only with Syncs (the old lockstep
    /// simulator's): when they stop, time stands still for the watchdog.
    ClockFromSyncs,
}

/// What the ECU showed at one state: what the properties compare.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seen {
    state: St,
    fault: Code,
    torque: [f64; 2],
    counters: Counters,
    /// The dynamic brake holds the arm (torque off).
    brake: bool,
    /// The arm is moving while the torque is off, as the ECU reports it.
    moving_stopped: bool,
    /// Times motion while stopped began.
    motion_count: u32,
}

/// One thing that can happen to the ECU.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Act {
    /// A fresh ControllerCmd (the next Sequence) with a right acknowledgement.
    Command(CmdKind),
    /// ResetFaults acknowledging a fault code other than the latched one.
    ResetWrongAck,
    /// The last fresh ControllerCmd sent again, unchanged.
    RepeatLast,
    /// The fresh ControllerCmd before the last, sent again (a replay).
    ReplayOlder,
    /// A forged ControllerCmd (Enable or ResetFaults; a wrong CRC, or with a key a wrong MAC).
    ForgedCommand(CmdKind),
    /// TorqueCmd for the current cycle, Enable On, a small torque.
    TorqueOnTime,
    /// TorqueCmd for the previous cycle (late).
    TorqueLate,
    /// A forged TorqueCmd for the current cycle.
    TorqueForged,
    /// TorqueCmd beyond the command limit.
    TorqueOverLimit,
    /// TorqueCmd with Enable Off.
    TorqueOff,
    /// The next Sync.
    Sync,
    /// The arm starts moving or comes to rest (a hand on it).
    ToggleMotion,
    /// The encoder velocity estimate fails (or recovers).
    ToggleSensor,
    /// The hardware E-stop is pressed (or released).
    ToggleEstop,
    /// The CAN controller goes bus-off (or recovers): while off, no frame arrives.
    ToggleBusOff,
    /// Time passes by this many ns, then a tick.
    Wait(u64),
}

/// The commands the model sends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CmdKind {
    Enable,
    Disable,
    ResetFaults,
    QuickStop,
    EmergencyStop,
}

impl CmdKind {
    fn cmd(self) -> Cmd {
        match self {
            CmdKind::Enable => Cmd::Enable,
            CmdKind::Disable => Cmd::Disable,
            CmdKind::ResetFaults => Cmd::ResetFaults,
            CmdKind::QuickStop => Cmd::QuickStop,
            CmdKind::EmergencyStop => Cmd::EmergencyStop,
        }
    }
}

/// A model state (module doc).
#[derive(Clone, Debug)]
pub struct Sys {
    /// Actions since the start state (the depth bound; not part of the identity).
    steps: usize,
    ecu: Ecu,
    now: u64,
    /// Last Sync cycle sent (0: none yet).
    k: u64,
    /// Last fresh Sequence used.
    seq: u64,
    /// The last two fresh ControllerCmd frames sent (newest first), with their command.
    sent: [Option<(Cmd, Frame)>; 2],
    moving: bool,
    sensor_ok: bool,
    /// The hardware E-stop input is pressed.
    estop: bool,
    /// The CAN controller is bus-off.
    bus_off: bool,
    // Ghosts for the properties.
    prev: Seen,
    cur: Seen,
    last: Option<Act>,
    /// The last action was an acknowledged ResetFaults, fresh and authentic, with the arm at rest.
    acked_reset: bool,
    /// The last action could not change the state: forged, a replay, a repeat, a second TorqueCmd.
    inert: bool,
    /// A stop turned the torque off since the last Enable.
    stopped_since_enable: bool,
    /// The last ControllerCmd frame the ECU took (refused by no check).
    last_taken: Option<Frame>,
    /// When the last TorqueCmd (or the Enable) was accepted.
    valid_at: u64,
    /// A TorqueCmd was accepted for the current cycle.
    answered: bool,
    /// When the quick stop in progress began.
    stop_at: Option<u64>,
}

impl Sys {
    /// The state's identity: its `Debug` text without the step count.
    fn identity(&self) -> String {
        let mut s = self.clone();
        s.steps = 0;
        format!("{s:?}")
    }
}

impl Hash for Sys {
    fn hash<H: Hasher>(&self, h: &mut H) {
        self.identity().hash(h);
    }
}

impl PartialEq for Sys {
    fn eq(&self, other: &Sys) -> bool {
        self.identity() == other.identity()
    }
}

/// The model: the core, keyed or not, with one mutant (or none).
#[derive(Clone, Debug)]
pub struct EcuModel {
    pub keyed: bool,
    pub mutant: Mutant,
    /// Actions explored from each start state.
    pub depth: usize,
}

impl EcuModel {
    fn auth(&self) -> Option<Authenticator> {
        self.keyed.then(|| Authenticator::new(&bus::test_key()))
    }

    fn ecu(&self, counters: Counters) -> Ecu {
        let mut cfg = config();
        match self.mutant {
            Mutant::Coasts => cfg.stop = StopMode::Coast,
            Mutant::LongStop => cfg.stop_max_ns = 10 * STOP_TIME_NS,
            _ => {}
        }
        let ecu = Ecu::new(&cfg)
            .expect("the default configuration")
            .with_counters(counters);
        if self.keyed {
            ecu.with_key(&bus::test_key())
        } else {
            ecu
        }
    }

    fn encoders(&self, s: &Sys) -> Encoders {
        Encoders {
            position: [0.1, 1.0],
            velocity: if s.moving { [1.0, -0.5] } else { [0.0, 0.0] },
            velocity_valid: s.sensor_ok,
            position_valid: true,
        }
    }

    /// What the ECU shows, as the mutant's view perturbs it.
    fn seen(&self, s: &Sys) -> Seen {
        let mut seen = Seen {
            state: s.ecu.state(),
            fault: s.ecu.fault(),
            torque: s.ecu.torque(),
            counters: s.ecu.counters(),
            brake: s.ecu.dynamic_brake(),
            moving_stopped: s.ecu.moving_while_stopped(),
            motion_count: s.ecu.motion_while_stopped(),
        };
        match self.mutant {
            Mutant::HoldTorqueInReady if seen.state == St::Ready => seen.torque = [0.5, 0.0],
            Mutant::LatestCause if seen.state == St::Estop => seen.fault = Code::EmergencyStop,
            Mutant::NoHoldInFault if seen.state == St::Fault => seen.brake = false,
            Mutant::MotionUnreported => seen.moving_stopped = false,
            Mutant::WrappingCounters => {
                for n in counter_list_mut(&mut seen.counters) {
                    if *n == u32::MAX {
                        *n = 0;
                    }
                }
            }
            _ => {}
        }
        seen
    }

    fn feed(&self, s: &mut Sys, f: &Frame) {
        let mut f = *f;
        if self.mutant == Mutant::RepairsCrc
            && let Some(&first) = f.data().first()
        {
            let id = f.id;
            let crc = srx_protocol::e2e::e2e_crc(id, f.data());
            if first != crc
                && let Some(b) = f.data_mut().first_mut()
            {
                *b = crc;
            }
        }
        let mut out = Frames::new();
        s.ecu.on_frame(Timestamp(s.now), &f, &mut out);
    }

    fn tick(&self, s: &mut Sys) {
        let enc = self.encoders(s);
        let now = if self.mutant == Mutant::ClockFromSyncs {
            s.ecu.now()
        } else {
            Timestamp(s.now)
        };
        s.ecu.tick(now, &enc);
    }

    /// A state from power-up, driven by `acts` (the starting states below).
    fn start(&self, counters: Counters, acts: &[Act]) -> Sys {
        let mut s = Sys {
            steps: 0,
            ecu: self.ecu(counters),
            now: 0,
            k: 0,
            seq: 0,
            sent: [None, None],
            moving: false,
            sensor_ok: true,
            estop: false,
            bus_off: false,
            prev: Seen {
                state: St::Init,
                fault: Code::None,
                torque: [0.0; 2],
                counters,
                brake: false,
                moving_stopped: false,
                motion_count: 0,
            },
            cur: Seen {
                state: St::Init,
                fault: Code::None,
                torque: [0.0; 2],
                counters,
                brake: false,
                moving_stopped: false,
                motion_count: 0,
            },
            last: None,
            acked_reset: false,
            inert: false,
            last_taken: None,
            stopped_since_enable: false,
            valid_at: 0,
            answered: false,
            stop_at: None,
        };
        self.tick(&mut s);
        s.cur = self.seen(&s);
        s.prev = s.cur;
        for a in acts {
            if let Some(n) = self.next_state(&s, *a) {
                s = n;
            }
        }
        // The exploration starts here: no transition behind it.
        s.prev = s.cur;
        s.last = None;
        s.acked_reset = false;
        s.inert = false;
        s.steps = 0;
        s
    }
}

/// The actions that bring a fresh ECU to Enabled with a torque applied.
const TO_ENABLED: [Act; 5] = [
    Act::Sync,
    Act::Command(CmdKind::ResetFaults),
    Act::Command(CmdKind::Enable),
    Act::Wait(MS),
    Act::TorqueOnTime,
];

impl Model for EcuModel {
    type State = Sys;
    type Action = Act;

    fn init_states(&self) -> Vec<Sys> {
        let near_max = Counters {
            rejected_crc: u32::MAX - 1,
            rejected_counter: u32::MAX - 1,
            rejected_limit: u32::MAX - 1,
            rejected_state: u32::MAX - 1,
            rejected_auth: u32::MAX - 1,
            command_timeouts: u32::MAX - 1,
            encode_errors: 0,
        };
        let zero = Counters::default();
        let mut quick_stop = TO_ENABLED.to_vec();
        quick_stop.extend([Act::ToggleMotion, Act::Wait(3 * MS)]);
        vec![
            // Power-up: Fault PowerUp, no Sync yet.
            self.start(zero, &[]),
            // Enabled with a torque applied, a Sync answered.
            self.start(zero, &TO_ENABLED),
            // In the watchdog's quick stop, the arm moving.
            self.start(zero, &quick_stop),
            // Enabled with every counter one below saturation.
            self.start(near_max, &TO_ENABLED),
        ]
    }

    fn actions(&self, s: &Sys, acts: &mut Vec<Act>) {
        use CmdKind::*;
        if s.steps >= self.depth {
            return;
        }
        for c in [Enable, Disable, ResetFaults, QuickStop, EmergencyStop] {
            acts.push(Act::Command(c));
        }
        acts.extend([
            Act::ResetWrongAck,
            Act::RepeatLast,
            Act::ReplayOlder,
            Act::ForgedCommand(Enable),
            Act::ForgedCommand(ResetFaults),
            Act::TorqueOnTime,
            Act::TorqueLate,
            Act::TorqueForged,
            Act::TorqueOverLimit,
            Act::TorqueOff,
            Act::Sync,
            Act::ToggleMotion,
            Act::ToggleSensor,
            Act::ToggleEstop,
            Act::ToggleBusOff,
            Act::Wait(MS * 4 / 10),
            Act::Wait(MS),
            Act::Wait(3 * MS),
            Act::Wait(STOP_TIME_NS),
        ]);
    }

    fn next_state(&self, s: &Sys, act: Act) -> Option<Sys> {
        let auth = self.auth();
        let a = auth.as_ref();
        let mut n = s.clone();
        n.steps = s.steps + 1;
        n.prev = s.cur;
        n.last = Some(act);
        n.acked_reset = false;
        n.inert = false;
        let before = s.ecu.counters();
        let was_enabled = s.ecu.state() == St::Enabled;
        let at_rest = !s.moving && s.sensor_ok;
        let mut sent_command = None;
        let frame_act = !matches!(
            act,
            Act::ToggleMotion | Act::ToggleSensor | Act::ToggleEstop | Act::ToggleBusOff | Act::Wait(_)
        );
        if s.bus_off && frame_act {
            // Bus-off: no frame reaches the ECU.
            return None;
        }
        match act {
            Act::Command(c) => {
                n.seq += 1;
                let ack = if c == CmdKind::ResetFaults {
                    s.ecu.fault()
                } else {
                    Code::None
                };
                let f = bus::command(a, c.cmd(), n.seq, ack);
                n.sent = [Some((c.cmd(), f)), s.sent[0]];
                self.feed(&mut n, &f);
                sent_command = Some(f);
                n.acked_reset = c == CmdKind::ResetFaults && at_rest && !s.estop;
            }
            Act::ResetWrongAck => {
                n.seq += 1;
                let wrong = if s.ecu.fault() == Code::CommandTimeout {
                    Code::PowerUp
                } else {
                    Code::CommandTimeout
                };
                let f = bus::command(a, Cmd::ResetFaults, n.seq, wrong);
                n.sent = [Some((Cmd::ResetFaults, f)), s.sent[0]];
                self.feed(&mut n, &f);
                sent_command = Some(f);
            }
            Act::RepeatLast | Act::ReplayOlder => {
                let (cmd, f) = match (act, s.sent) {
                    (Act::RepeatLast, [Some(x), _]) => x,
                    (Act::ReplayOlder, [_, Some(x)]) => x,
                    _ => return None,
                };
                // With a key, any frame sent before is refused (freshness);
                // without one, only a repeat of the last command the ECU took
                // (not the stops; a refused one is judged again).
                let stop = matches!(cmd, Cmd::QuickStop | Cmd::EmergencyStop);
                n.inert = self.keyed || (s.last_taken == Some(f) && !stop);
                // Without a key an old ResetFaults is a reset like any other
                // when it names the fault latched now (nothing tells it apart).
                let names_fault =
                    ControllerCmd::from_frame(&f).is_ok_and(|c| c.ack_fault().to_raw() == s.ecu.fault().to_raw());
                n.acked_reset = !self.keyed && cmd == Cmd::ResetFaults && names_fault && at_rest && !s.estop;
                self.feed(&mut n, &f);
                sent_command = Some(f);
            }
            Act::ForgedCommand(c) => {
                let ack = if c == CmdKind::ResetFaults {
                    s.ecu.fault()
                } else {
                    Code::None
                };
                let f = bus::forged(a, &bus::command(a, c.cmd(), s.seq + 1, ack));
                n.inert = true;
                self.feed(&mut n, &f);
            }
            Act::TorqueOnTime | Act::TorqueOff => {
                let (en, tau) = if act == Act::TorqueOff {
                    (TorqueCmdEnable::Off, [0.0; 2])
                } else {
                    (TorqueCmdEnable::On, [2.0, -1.0])
                };
                n.inert = s.answered;
                self.feed(&mut n, &bus::torque(a, s.k, en, tau));
            }
            Act::TorqueLate => {
                if s.k < 2 {
                    return None;
                }
                n.inert = true;
                self.feed(&mut n, &bus::torque(a, s.k - 1, TorqueCmdEnable::On, [2.0, -1.0]));
            }
            Act::TorqueForged => {
                n.inert = true;
                let f = bus::forged(a, &bus::torque(a, s.k, TorqueCmdEnable::On, [2.0, -1.0]));
                self.feed(&mut n, &f);
            }
            Act::TorqueOverLimit => {
                // Refused outside Enabled or after the cycle's command; in
                // Enabled it is a stop (TorqueLimit).
                n.inert = !was_enabled || s.answered;
                self.feed(&mut n, &bus::torque(a, s.k, TorqueCmdEnable::On, [150.0, 0.0]));
            }
            Act::Sync => {
                n.k += 1;
                n.answered = false;
                let f = bus::sync(n.k);
                self.feed(&mut n, &f);
                if self.mutant == Mutant::WatchdogOnBusTime {
                    self.tick(&mut n);
                }
                if self.mutant == Mutant::ResetsBySelf {
                    n.seq += 1;
                    let f = bus::command(a, Cmd::ResetFaults, n.seq, n.ecu.fault());
                    self.feed(&mut n, &f);
                }
            }
            Act::ToggleMotion => {
                n.moving = !s.moving;
                self.tick(&mut n);
            }
            Act::ToggleSensor => {
                n.sensor_ok = !s.sensor_ok;
                self.tick(&mut n);
            }
            Act::ToggleEstop => n.estop = !s.estop,
            Act::ToggleBusOff => {
                n.bus_off = !s.bus_off;
                if self.mutant != Mutant::IgnoresBusOff {
                    let state = if n.bus_off {
                        srx_ecu_core::BusState::Off
                    } else {
                        srx_ecu_core::BusState::Active
                    };
                    let mut out = Frames::new();
                    n.ecu.on_bus_state(Timestamp(n.now), state, &mut out);
                }
            }
            Act::Wait(dt) => {
                n.now += dt;
                if self.mutant != Mutant::WatchdogOnBusTime {
                    self.tick(&mut n);
                }
            }
        }
        // The shell's loop reads the E-stop input after whatever happened.
        let skip = self.mutant == Mutant::EstopAfterBraking && n.ecu.state() == St::QuickStop;
        if !skip {
            let mut out = Frames::new();
            n.ecu.set_estop_input(Timestamp(n.now), n.estop, &mut out);
        }
        // Whether a check refused a frame shows in the counters, except at
        // saturation: then the ghosts claim nothing they cannot see (a
        // weaker check there, never a false alarm).
        let saturated = counter_list(&before).contains(&u32::MAX);
        let refused_none = n.ecu.counters() == before;
        // A ControllerCmd that no check refused is the one a repeat repeats.
        if let Some(f) = sent_command {
            n.last_taken = (refused_none && !saturated).then_some(f);
        } else if (n.ecu.state(), n.ecu.fault()) != (s.ecu.state(), s.ecu.fault()) {
            // A change the ECU made itself starts a new session: the frame
            // taken before it is judged again, no longer a repeat.
            n.last_taken = None;
        }
        // A TorqueCmd that no check refused answers the cycle; while
        // Enabled it also feeds the watchdog.
        if matches!(act, Act::TorqueOnTime | Act::TorqueOff) && refused_none {
            n.answered |= !saturated;
            if was_enabled && n.ecu.state() == St::Enabled {
                n.valid_at = n.now;
            }
        }
        if !was_enabled && n.ecu.state() == St::Enabled {
            n.valid_at = n.now;
        }
        match (s.ecu.state(), n.ecu.state()) {
            (a, St::QuickStop) if a != St::QuickStop => n.stop_at = Some(n.now),
            (_, St::QuickStop) => {}
            _ => n.stop_at = None,
        }
        let driving = |st: St| matches!(st, St::Enabled | St::QuickStop);
        if n.ecu.state() == St::Enabled {
            n.stopped_since_enable = false;
        } else if driving(s.ecu.state()) && !driving(n.ecu.state()) {
            n.stopped_since_enable = true;
        }
        n.cur = self.seen(&n);
        Some(n)
    }

    fn properties(&self) -> Vec<Property<Self>> {
        vec![
            Property::always("torque only while Enabled or braking, bounded", |_, s: &Sys| {
                let max = config().torque_max_nm;
                let bounded = s.cur.torque.iter().zip(max).all(|(t, m)| t.abs() <= m);
                let off = s.cur.torque == [0.0; 2];
                bounded && (off || matches!(s.cur.state, St::Enabled | St::QuickStop))
            }),
            Property::always(
                "a latched stop ends only by an acknowledged reset at rest",
                |_, s: &Sys| {
                    let latched = |st| matches!(st, St::Fault | St::Estop);
                    let left_latch = latched(s.prev.state) && !latched(s.cur.state);
                    let left_stop =
                        s.prev.state == St::QuickStop && !matches!(s.cur.state, St::QuickStop | St::Fault | St::Estop);
                    !left_stop && (!left_latch || (s.acked_reset && s.cur.state == St::Ready))
                },
            ),
            Property::always("the first cause is kept until the reset", |_, s: &Sys| {
                s.prev.fault == Code::None
                    || s.cur.fault == s.prev.fault
                    || (s.acked_reset && s.cur.fault == Code::None)
            }),
            Property::always("no torque beyond the watchdog timeout", |_, s: &Sys| {
                let wd = config().period_ns * u64::from(config().watchdog_periods);
                s.cur.state != St::Enabled || s.now < s.valid_at + wd
            }),
            Property::always("the watchdog brakes before torque off", |_, s: &Sys| {
                // The arm moving when the watchdog fires: braking first (at
                // rest, T_stop = 0 and the stop ends in the same tick).
                let timed_out = s.prev.state == St::Enabled && matches!(s.last, Some(Act::Wait(_)) | Some(Act::Sync));
                let moving = s.moving || !s.sensor_ok;
                !timed_out || !moving || matches!(s.cur.state, St::Enabled | St::QuickStop)
            }),
            Property::always("braking ends in torque off within the stop time", |_, s: &Sys| {
                s.cur.state != St::QuickStop || s.stop_at.is_some_and(|t| s.now - t <= STOP_TIME_NS)
            }),
            Property::always("a forged or replayed command changes nothing", |_, s: &Sys| {
                !s.inert || (s.cur.state, s.cur.fault, s.cur.torque) == (s.prev.state, s.prev.fault, s.prev.torque)
            }),
            Property::always("the hardware E-stop holds Estop with torque off", |_, s: &Sys| {
                !s.estop || (s.cur.state == St::Estop && s.cur.torque == [0.0; 2])
            }),
            Property::always(
                "after a stop the dynamic brake holds the arm until the next Enable",
                |_, s: &Sys| {
                    // From a stop after Enabled until the next Enable; free before the first.
                    let driving = matches!(s.cur.state, St::Enabled | St::QuickStop);
                    let held_when_due = driving || !s.stopped_since_enable || s.cur.brake;
                    held_when_due && (!s.cur.brake || (!driving && s.cur.torque == [0.0; 2]))
                },
            ),
            Property::always("motion while stopped is reported", |_, s: &Sys| {
                // After a tick (the encoders read), a valid estimate of motion with the torque off.
                let ticked = matches!(
                    s.last,
                    Some(Act::Wait(_)) | Some(Act::ToggleMotion) | Some(Act::ToggleSensor)
                );
                let moving = s.moving && s.sensor_ok;
                !(ticked && moving && s.cur.brake) || s.cur.moving_stopped
            }),
            Property::always("bus-off stops the drive and latches", |_, s: &Sys| {
                // While the commands cannot arrive, never Enabled; a bus-off
                // from Ready or Enabled is latched with its code.
                let went_off = s.last == Some(Act::ToggleBusOff) && s.bus_off;
                let from_ready_or_enabled = matches!(s.prev.state, St::Ready | St::Enabled);
                let latched_here = !went_off
                    || !from_ready_or_enabled
                    || (matches!(s.cur.state, St::QuickStop | St::Fault) && s.cur.fault == Code::BusOff);
                !(s.bus_off && s.cur.state == St::Enabled) && latched_here
            }),
            Property::always("the counters never wrap", |_, s: &Sys| {
                let (now, before) = (counter_list(&s.cur.counters), counter_list(&s.prev.counters));
                now.iter().zip(before).all(|(n, b)| *n >= b) && s.cur.motion_count >= s.prev.motion_count
            }),
            // Reachability: the exploration really gets where the invariants matter.
            Property::sometimes("reaches Enabled from power-up", |_, s: &Sys| {
                s.prev.state == St::Ready && s.cur.state == St::Enabled
            }),
            Property::sometimes("the watchdog fires", |_, s: &Sys| {
                s.prev.state == St::Enabled && s.cur.state == St::QuickStop && s.cur.fault == Code::CommandTimeout
            }),
            Property::sometimes("a quick stop ends in a latch", |_, s: &Sys| {
                s.prev.state == St::QuickStop && matches!(s.cur.state, St::Fault | St::Estop)
            }),
            Property::sometimes("a counter saturates", |_, s: &Sys| {
                counter_list(&s.cur.counters).contains(&u32::MAX)
            }),
        ]
    }
}

/// Every counter, in one list.
fn counter_list(c: &Counters) -> [u32; 7] {
    [
        c.rejected_crc,
        c.rejected_counter,
        c.rejected_limit,
        c.rejected_state,
        c.rejected_auth,
        c.command_timeouts,
        c.encode_errors,
    ]
}

/// Every counter, to change.
fn counter_list_mut(c: &mut Counters) -> [&mut u32; 7] {
    [
        &mut c.rejected_crc,
        &mut c.rejected_counter,
        &mut c.rejected_limit,
        &mut c.rejected_state,
        &mut c.rejected_auth,
        &mut c.command_timeouts,
        &mut c.encode_errors,
    ]
}

/// The depth to explore: `SRX_MODEL_DEPTH` or the default.
fn depth() -> usize {
    std::env::var("SRX_MODEL_DEPTH")
        .ok()
        .and_then(|d| d.parse().ok())
        .unwrap_or(DEFAULT_DEPTH)
}

/// The invariant each mutant breaks.
const BROKEN_BY: [(Mutant, &str); 13] = [
    (Mutant::IgnoresBusOff, "bus-off stops the drive and latches"),
    (Mutant::ClockFromSyncs, "no torque beyond the watchdog timeout"),
    (
        Mutant::HoldTorqueInReady,
        "torque only while Enabled or braking, bounded",
    ),
    (
        Mutant::ResetsBySelf,
        "a latched stop ends only by an acknowledged reset at rest",
    ),
    (Mutant::LatestCause, "the first cause is kept until the reset"),
    (Mutant::WatchdogOnBusTime, "no torque beyond the watchdog timeout"),
    (Mutant::Coasts, "the watchdog brakes before torque off"),
    (Mutant::LongStop, "braking ends in torque off within the stop time"),
    (Mutant::RepairsCrc, "a forged or replayed command changes nothing"),
    (Mutant::WrappingCounters, "the counters never wrap"),
    (
        Mutant::EstopAfterBraking,
        "the hardware E-stop holds Estop with torque off",
    ),
    (
        Mutant::NoHoldInFault,
        "after a stop the dynamic brake holds the arm until the next Enable",
    ),
    (Mutant::MotionUnreported, "motion while stopped is reported"),
];

fn run(model: EcuModel) -> impl Checker<EcuModel> {
    model.checker().spawn_bfs().join()
}

fn check_core(keyed: bool) {
    let depth = depth();
    let started = std::time::Instant::now();
    let c = run(EcuModel {
        keyed,
        mutant: Mutant::None,
        depth,
    });
    println!(
        "model check ({}): {} unique states ({} generated), {depth} actions from each of 4 start states (checker depth {}), {:.1} s",
        if keyed { "keyed" } else { "no key" },
        c.unique_state_count(),
        c.state_count(),
        c.max_depth(),
        started.elapsed().as_secs_f64()
    );
    c.assert_properties();
}

#[test]
fn every_invariant_holds_in_every_reachable_state_without_a_key() {
    check_core(false);
}

#[test]
fn every_invariant_holds_in_every_reachable_state_with_a_key() {
    check_core(true);
}

#[test]
fn each_broken_variant_is_caught_by_its_invariant() {
    for (mutant, property) in BROKEN_BY {
        let c = EcuModel {
            keyed: false,
            mutant,
            // Each known counterexample is two actions from a start state.
            depth: 2,
        }
        .checker()
        .finish_when(HasDiscoveries::AnyOf([property].into_iter().collect()))
        .spawn_bfs()
        .join();
        let path = c.discovery(property);
        assert!(path.is_some(), "{mutant:?}: no counterexample to {property:?}");
        let steps = path.map(|p| p.into_actions());
        println!("{mutant:?} breaks {property:?}: {steps:?}");
    }
}
