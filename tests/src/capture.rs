//! Checks of a `candump -L` capture of the SRX-4CH protocol, from the capture alone:
//! the independent witness of an end-to-end run on a real bus.
//!
//! [`Capture::parse`] reads what `candump -L -d` wrote (its `DROPCOUNT` lines,
//! frames the kernel dropped for candump, are counted, so an incomplete witness is
//! told apart from a broken run); [`analyse`] walks the frames and checks the cycle
//! of the protocol:
//!
//! ```text
//! Sync(k), JointState, JointVelocity, ForceSensor, PsdCamera
//! (AliveCounter = k mod 16), TorqueCmd(k) (AliveCounter = k mod 16), Sync(k')
//! with k' > k, ...
//! ```
//!
//! with EcuStatus and ControllerCmd allowed anywhere, every E2E frame's CRC
//! right (protocol 2.0: EcuStatus and ControllerCmd too) and every frame of
//! the protocol of its length.
//!
//! The order is that of the kernel's timestamps (a stable sort of the capture by
//! time), not the order of the lines: on an SMP machine, frames sent from two
//! CPUs can reach candump's socket in another order than they were stamped on
//! entering the stack (seen on vcan0 in the VM: an ECU's answer written before the
//! Sync it answers, with a later timestamp, a few times in 100 000 frames).
//! [`CaptureReport::delivered_out_of_time_order`] counts such lines. What it finds wrong is a list of
//! [`Anomaly`]s naming the cycle and the capture's line; what it sees is kept for
//! the tests' own questions (the EcuStatus frames, the TorqueCmds, the joint
//! angles). [`compare_frames`] compares the capture with a recording of the same
//! run, id by id.
//!
//! The checker holds its own copy of what the protocol's contract fixes (ids,
//! lengths, the E2E layout: CRC in byte 0, AliveCounter in the low nibble of byte
//! 1, Sync's cycle a little-endian u32 in bytes 0..4) and checks every CRC both
//! with [`srx_driver::e2e::e2e_crc`] and with a bitwise CRC-8 SAE J1850 written
//! from the specification ([`spec_crc`]), so a change of the protocol that both
//! processes make alike (they share the driver) still shows here.
//!
//! ```
//! use srx_tests::capture::{analyse, Capture};
//! let cap = Capture::parse("(1.000000) vcan0 020#00000000\n").unwrap();
//! let report = analyse(&cap);
//! assert_eq!(report.cycles, 1);
//! // Sync(0) was never answered (four samples) nor commanded:
//! assert_eq!(report.anomalies.len(), 5);
//! ```

use std::collections::BTreeMap;
use std::fmt;
use std::io;
use std::path::{Path, PathBuf};

use srx_driver::e2e::e2e_crc;
use srx_driver::frame::{Frame, FrameKind, Timestamp};
use srx_driver::log::candump::{LineErrorKind, parse_line};
use srx_driver::messages::{
    self, ControllerCmdCommand, EcuStatusFaultCode, EcuStatusState, EcuStatusTorqueActive, Message, TorqueCmdEnable,
};

/// Id of Sync.
pub const SYNC_ID: u32 = 0x020;
/// Id of ControllerCmd.
pub const CONTROLLER_CMD_ID: u32 = 0x010;
/// Id of TorqueCmd.
pub const TORQUE_CMD_ID: u32 = 0x044;
/// Id of EcuStatus.
pub const ECU_STATUS_ID: u32 = 0x300;
/// The sensor frames of a cycle, in the order the ECU sends them: (id, name, length).
pub const SENSORS: [(u32, &str, usize); 4] = [
    (0x080, "JointState", 8),
    (0x081, "JointVelocity", 8),
    (0x090, "ForceSensor", 6),
    (0x0A0, "PsdCamera", 7),
];

/// The length of each message of the protocol, by id (`None`: not the protocol's).
pub fn protocol_len(id: u32) -> Option<usize> {
    match id {
        SYNC_ID => Some(4),
        CONTROLLER_CMD_ID => Some(8),
        TORQUE_CMD_ID => Some(8),
        ECU_STATUS_ID => Some(8),
        _ => SENSORS.iter().find(|s| s.0 == id).map(|s| s.2),
    }
}

/// A name for an id, for messages.
pub fn id_name(id: u32) -> String {
    match id {
        SYNC_ID => "Sync".into(),
        CONTROLLER_CMD_ID => "ControllerCmd".into(),
        TORQUE_CMD_ID => "TorqueCmd".into(),
        ECU_STATUS_ID => "EcuStatus".into(),
        _ => match SENSORS.iter().find(|s| s.0 == id) {
            Some(s) => s.1.into(),
            None => format!("0x{id:03X}"),
        },
    }
}

/// CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xorout 0xFF), bit by bit, over the id
/// as two bytes little-endian and then `payload[1..]`: the E2E CRC as the DBC's
/// comment specifies it, independent of the driver's table-driven one.
pub fn spec_crc(id: u32, payload: &[u8]) -> u8 {
    let head = [(id & 0xFF) as u8, ((id >> 8) & 0xFF) as u8];
    let mut crc: u8 = 0xFF;
    for &b in head.iter().chain(payload.iter().skip(1)) {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 { (crc << 1) ^ 0x1D } else { crc << 1 };
        }
    }
    crc ^ 0xFF
}

/// One frame of the capture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CapturedFrame {
    /// Line number in the capture (1-based).
    pub line: u64,
    /// candump's (kernel receive) timestamp.
    pub t: Timestamp,
    /// The frame.
    pub frame: Frame,
}

/// A capture as read.
#[derive(Clone, Debug, Default)]
pub struct Capture {
    /// The frames, in capture order.
    pub frames: Vec<CapturedFrame>,
    /// Frames the kernel dropped for candump (its `DROPCOUNT` lines, the total).
    pub dropped: u64,
}

/// Why a capture could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: io::Error,
    },
    /// A line that is neither a candump -L frame nor a DROPCOUNT line.
    #[error("capture line {line}: {kind} ({text:?})")]
    Line {
        /// 1-based line number.
        line: u64,
        /// What is wrong.
        kind: LineErrorKind,
        /// The line.
        text: String,
    },
}

impl Capture {
    /// Reads a capture file.
    pub fn read(path: impl AsRef<Path>) -> Result<Capture, CaptureError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| CaptureError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Capture::parse(&text)
    }

    /// Parses what `candump -L [-d]` wrote.
    pub fn parse(text: &str) -> Result<Capture, CaptureError> {
        let mut cap = Capture::default();
        for (i, line) in text.lines().enumerate() {
            let no = i as u64 + 1;
            if let Some(rest) = line.strip_prefix("DROPCOUNT:") {
                // "DROPCOUNT: dropped N CAN frames on 'vcan0' socket (total drops M)"
                let total = rest
                    .rsplit_once("total drops ")
                    .and_then(|(_, m)| m.trim_end_matches(')').trim().parse::<u64>().ok())
                    .unwrap_or(u64::MAX);
                cap.dropped = cap.dropped.max(total);
                continue;
            }
            match parse_line(line.as_bytes()) {
                Ok(Some(rec)) => cap.frames.push(CapturedFrame {
                    line: no,
                    t: rec.t,
                    frame: rec.frame,
                }),
                Ok(None) => {}
                Err(kind) => {
                    return Err(CaptureError::Line {
                        line: no,
                        kind,
                        text: line.to_string(),
                    });
                }
            }
        }
        Ok(cap)
    }
}

/// Something in a capture that the protocol does not allow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anomaly {
    /// A sensor frame or a TorqueCmd before the first Sync.
    BeforeFirstSync { id: u32, line: u64 },
    /// A Sync whose cycle is not above the previous one.
    CycleNotIncreasing { previous: u64, cycle: u64, line: u64 },
    /// A frame of the protocol with the wrong number of data bytes (or not a
    /// classic 11-bit data frame).
    WrongLength {
        id: u32,
        line: u64,
        expected: usize,
        got: usize,
    },
    /// An E2E frame whose CRC byte is not what the driver's `e2e_crc` or the
    /// specification's CRC ([`spec_crc`]) gives.
    BadCrc {
        cycle: Option<u64>,
        id: u32,
        line: u64,
        got: u8,
        driver: u8,
        spec: u8,
    },
    /// An E2E frame whose AliveCounter is not its cycle mod 16.
    WrongCounter { cycle: u64, id: u32, line: u64, got: u8 },
    /// A sensor frame after one that the ECU sends after it.
    OutOfOrder { cycle: u64, id: u32, line: u64, after: u32 },
    /// A second frame of the same sensor in one cycle.
    Repeated { cycle: u64, id: u32, line: u64 },
    /// A sensor frame that had not come when the cycle's TorqueCmd went out (or
    /// by the next Sync, or the end of the capture).
    MissingSensor { cycle: u64, id: u32 },
    /// A sensor frame after its cycle's TorqueCmd (also after the next Syncs: a
    /// sensor frame whose AliveCounter is that of one of the last 15 cycles, not
    /// the current one, belongs to the latest such cycle).
    SensorAfterTorqueCmd { cycle: u64, id: u32, line: u64 },
    /// A cycle without TorqueCmd before the next Sync (or the end).
    MissingTorqueCmd { cycle: u64 },
    /// A second TorqueCmd in one cycle.
    RepeatedTorqueCmd { cycle: u64, line: u64 },
}

impl Anomaly {
    /// The cycle it is about, if any.
    pub fn cycle(&self) -> Option<u64> {
        match *self {
            Anomaly::BeforeFirstSync { .. } | Anomaly::WrongLength { .. } => None,
            Anomaly::BadCrc { cycle, .. } => cycle,
            Anomaly::CycleNotIncreasing { cycle, .. }
            | Anomaly::WrongCounter { cycle, .. }
            | Anomaly::OutOfOrder { cycle, .. }
            | Anomaly::Repeated { cycle, .. }
            | Anomaly::MissingSensor { cycle, .. }
            | Anomaly::SensorAfterTorqueCmd { cycle, .. }
            | Anomaly::MissingTorqueCmd { cycle }
            | Anomaly::RepeatedTorqueCmd { cycle, .. } => Some(cycle),
        }
    }
}

impl fmt::Display for Anomaly {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Anomaly::BeforeFirstSync { id, line } => write!(f, "line {line}: {} before the first Sync", id_name(id)),
            Anomaly::CycleNotIncreasing { previous, cycle, line } => {
                write!(f, "line {line}: Sync({cycle}) after Sync({previous})")
            }
            Anomaly::WrongLength {
                id,
                line,
                expected,
                got,
            } => write!(
                f,
                "line {line}: {} with {got} data bytes, the protocol says {expected}",
                id_name(id)
            ),
            Anomaly::BadCrc {
                cycle,
                id,
                line,
                got,
                driver,
                spec,
            } => write!(
                f,
                "line {line}: {} of cycle {}: CRC 0x{got:02X}, srx_driver::e2e gives 0x{driver:02X}, \
                 the specification (CRC-8 SAE J1850) 0x{spec:02X}",
                id_name(id),
                cycle.map_or("-".into(), |c| c.to_string())
            ),
            Anomaly::WrongCounter { cycle, id, line, got } => write!(
                f,
                "line {line}: {} in cycle {cycle} has AliveCounter {got}, expected {}",
                id_name(id),
                cycle % 16
            ),
            Anomaly::OutOfOrder { cycle, id, line, after } => write!(
                f,
                "line {line}: {} of cycle {cycle} came after {}",
                id_name(id),
                id_name(after)
            ),
            Anomaly::Repeated { cycle, id, line } => {
                write!(f, "line {line}: a second {} in cycle {cycle}", id_name(id))
            }
            Anomaly::MissingSensor { cycle, id } => write!(
                f,
                "cycle {cycle}: no {} before the cycle's TorqueCmd (or its end)",
                id_name(id)
            ),
            Anomaly::SensorAfterTorqueCmd { cycle, id, line } => {
                write!(f, "line {line}: {} of cycle {cycle} after its TorqueCmd", id_name(id))
            }
            Anomaly::MissingTorqueCmd { cycle } => write!(f, "cycle {cycle}: no TorqueCmd before the next Sync"),
            Anomaly::RepeatedTorqueCmd { cycle, line } => {
                write!(f, "line {line}: a second TorqueCmd in cycle {cycle}")
            }
        }
    }
}

/// One TorqueCmd as seen on the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorqueSample {
    /// The cycle it was sent in (the last Sync before it).
    pub cycle: u64,
    /// Capture time.
    pub t: Timestamp,
    /// Capture line.
    pub line: u64,
    /// Enable = On.
    pub enable: bool,
    /// Tau1, Tau2 [N m].
    pub tau: [f64; 2],
}

/// One EcuStatus as seen on the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StatusSample {
    /// Capture time.
    pub t: Timestamp,
    /// Capture line.
    pub line: u64,
    /// State.
    pub state: EcuStatusState,
    /// FaultCode.
    pub fault: EcuStatusFaultCode,
    /// TorqueActive = On.
    pub torque_active: bool,
    /// RejectedCrc, RejectedCounter, RejectedLimit, RejectedState.
    pub rejected: [u64; 4],
    /// CommandTimeouts.
    pub command_timeouts: u64,
}

/// One JointState as seen on the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSample {
    /// Its cycle.
    pub cycle: u64,
    /// Q1, Q2 \[rad\].
    pub q: [f64; 2],
}

/// What [`analyse`] found.
#[derive(Clone, Debug, Default)]
pub struct CaptureReport {
    /// Syncs seen.
    pub cycles: u64,
    /// The first and the last cycle number.
    pub first_cycle: Option<u64>,
    /// The last cycle number.
    pub last_cycle: Option<u64>,
    /// Cycle numbers skipped between consecutive Syncs (realtime overruns).
    pub skipped_cycles: u64,
    /// Cycles with Sync, the four sensor frames in order with the right counter
    /// and CRC, and one TorqueCmd after them, and nothing wrong.
    pub complete_cycles: u64,
    /// Frames per id (all ids, the protocol's and others).
    pub counts: BTreeMap<u32, u64>,
    /// Frames with ids outside the protocol (e.g. the scenario's end marker).
    pub foreign: u64,
    /// Frames the kernel dropped for candump.
    pub capture_dropped: u64,
    /// Lines whose timestamp is earlier than the line before (delivered to candump
    /// out of the order they were stamped in; analysed in timestamp order).
    pub delivered_out_of_time_order: u64,
    /// What is wrong, in capture order.
    pub anomalies: Vec<Anomaly>,
    /// Every TorqueCmd.
    pub torque_cmds: Vec<TorqueSample>,
    /// Every EcuStatus.
    pub statuses: Vec<StatusSample>,
    /// Every ControllerCmd: time and command.
    pub commands: Vec<(Timestamp, ControllerCmdCommand)>,
    /// Every JointState.
    pub joints: Vec<JointSample>,
}

impl CaptureReport {
    /// Frames of `id`.
    pub fn count(&self, id: u32) -> u64 {
        self.counts.get(&id).copied().unwrap_or(0)
    }

    /// The anomalies, one a line (at most `max`, then how many more).
    pub fn describe(&self, max: usize) -> String {
        let mut s = String::new();
        for a in self.anomalies.iter().take(max) {
            s.push_str(&a.to_string());
            s.push('\n');
        }
        if self.anomalies.len() > max {
            s.push_str(&format!("... and {} more\n", self.anomalies.len() - max));
        }
        s
    }

    /// A one-line account: cycles, complete cycles, frames per id.
    pub fn summary(&self) -> String {
        let counts: Vec<String> = self
            .counts
            .iter()
            .map(|(id, n)| format!("{} {n}", id_name(*id)))
            .collect();
        format!(
            "{} cycles ({}..{}), {} complete, {} skipped numbers, {} anomalies, {} dropped by candump, \
             {} lines out of time order; frames: {}",
            self.cycles,
            self.first_cycle.map_or("-".into(), |c| c.to_string()),
            self.last_cycle.map_or("-".into(), |c| c.to_string()),
            self.complete_cycles,
            self.skipped_cycles,
            self.anomalies.len(),
            self.capture_dropped,
            self.delivered_out_of_time_order,
            counts.join(", ")
        )
    }
}

/// The cycle being walked.
struct Open {
    cycle: u64,
    seen: [bool; SENSORS.len()],
    last_sensor: Option<usize>,
    torque: bool,
    clean: bool,
}

impl Open {
    /// Reports `a` against this cycle, which is then not clean.
    fn flag(&mut self, r: &mut CaptureReport, a: Anomaly) {
        self.clean = false;
        r.anomalies.push(a);
    }
}

/// Walks a capture and checks the protocol's cycle (see the [module docs](self)).
pub fn analyse(cap: &Capture) -> CaptureReport {
    let mut r = CaptureReport {
        capture_dropped: cap.dropped,
        delivered_out_of_time_order: cap.frames.windows(2).filter(|w| w[1].t < w[0].t).count() as u64,
        ..CaptureReport::default()
    };
    let mut frames: Vec<&CapturedFrame> = cap.frames.iter().collect();
    frames.sort_by_key(|cf| cf.t); // stable: equal times keep their lines' order
    let mut open: Option<Open> = None;
    // The last cycles before the open one, newest first.
    let mut recent: std::collections::VecDeque<u64> = std::collections::VecDeque::with_capacity(16);
    for cf in frames {
        let f = &cf.frame;
        *r.counts.entry(f.id).or_insert(0) += 1;
        let Some(len) = protocol_len(f.id) else {
            r.foreign += 1;
            continue;
        };
        if f.kind != FrameKind::Data || f.extended || f.len() != len {
            r.anomalies.push(Anomaly::WrongLength {
                id: f.id,
                line: cf.line,
                expected: len,
                got: f.len(),
            });
            if let Some(o) = open.as_mut() {
                o.clean = false;
            }
            continue;
        }
        let data = f.data();
        match f.id {
            SYNC_ID => {
                let k = u64::from(u32::from_le_bytes([data[0], data[1], data[2], data[3]]));
                if let Some(o) = open.take() {
                    recent.push_front(o.cycle);
                    recent.truncate(15);
                    close(&mut r, o);
                    let prev = r.last_cycle.unwrap_or(0);
                    if k <= prev {
                        r.anomalies.push(Anomaly::CycleNotIncreasing {
                            previous: prev,
                            cycle: k,
                            line: cf.line,
                        });
                    } else {
                        r.skipped_cycles += k - prev - 1;
                    }
                }
                r.cycles += 1;
                r.first_cycle.get_or_insert(k);
                r.last_cycle = Some(k);
                open = Some(Open {
                    cycle: k,
                    seen: [false; SENSORS.len()],
                    last_sensor: None,
                    torque: false,
                    clean: true,
                });
            }
            ECU_STATUS_ID | CONTROLLER_CMD_ID if data[0] != e2e_crc(f.id, data) || data[0] != spec_crc(f.id, data) => {
                // Protected since protocol 2.0; a bad one is not read.
                r.anomalies.push(Anomaly::BadCrc {
                    cycle: open.as_ref().map(|o| o.cycle),
                    id: f.id,
                    line: cf.line,
                    got: data[0],
                    driver: e2e_crc(f.id, data),
                    spec: spec_crc(f.id, data),
                });
            }
            ECU_STATUS_ID => {
                if let Ok(Message::EcuStatus(s)) = messages::decode(f.id, data) {
                    r.statuses.push(StatusSample {
                        t: cf.t,
                        line: cf.line,
                        state: s.state(),
                        fault: s.fault_code(),
                        torque_active: s.torque_active() == EcuStatusTorqueActive::On,
                        rejected: [
                            s.rejected_crc_raw(),
                            s.rejected_counter_raw(),
                            s.rejected_limit_raw(),
                            s.rejected_state_raw(),
                        ],
                        command_timeouts: s.command_timeouts_raw(),
                    });
                }
            }
            CONTROLLER_CMD_ID => {
                if let Ok(Message::ControllerCmd(c)) = messages::decode(f.id, data) {
                    r.commands.push((cf.t, c.command()));
                }
            }
            id => {
                // The E2E frames of a cycle: TorqueCmd and the four samples.
                let cycle = open.as_ref().map(|o| o.cycle);
                let (driver, spec) = (e2e_crc(id, data), spec_crc(id, data));
                let crc_ok = data[0] == driver && data[0] == spec;
                if !crc_ok {
                    r.anomalies.push(Anomaly::BadCrc {
                        cycle,
                        id,
                        line: cf.line,
                        got: data[0],
                        driver,
                        spec,
                    });
                }
                let Some(o) = open.as_mut() else {
                    r.anomalies.push(Anomaly::BeforeFirstSync { id, line: cf.line });
                    continue;
                };
                o.clean &= crc_ok;
                let counter = data[1] & 0x0F;
                let sensor_index = SENSORS.iter().position(|s| s.0 == id);
                if let (Some(_), Some(&p)) = (sensor_index, recent.iter().find(|&&c| c % 16 == u64::from(counter)))
                    && u64::from(counter) != o.cycle % 16
                {
                    // An earlier cycle's frame, after the next Sync.
                    r.anomalies.push(Anomaly::SensorAfterTorqueCmd {
                        cycle: p,
                        id,
                        line: cf.line,
                    });
                    continue;
                }
                if u64::from(counter) != o.cycle % 16 {
                    o.flag(
                        &mut r,
                        Anomaly::WrongCounter {
                            cycle: o.cycle,
                            id,
                            line: cf.line,
                            got: counter,
                        },
                    );
                }
                if id == TORQUE_CMD_ID {
                    torque(&mut r, o, cf);
                } else if let Some(i) = sensor_index {
                    sensor(&mut r, o, cf, i);
                }
            }
        }
    }
    if let Some(o) = open.take() {
        close(&mut r, o);
    }
    r
}

fn torque(r: &mut CaptureReport, o: &mut Open, cf: &CapturedFrame) {
    if o.torque {
        o.flag(
            r,
            Anomaly::RepeatedTorqueCmd {
                cycle: o.cycle,
                line: cf.line,
            },
        );
        return;
    }
    o.torque = true;
    for (i, s) in SENSORS.iter().enumerate() {
        if !o.seen[i] {
            o.flag(
                r,
                Anomaly::MissingSensor {
                    cycle: o.cycle,
                    id: s.0,
                },
            );
            // Reported once: a late arrival is SensorAfterTorqueCmd.
            o.seen[i] = true;
        }
    }
    if let Ok(Message::TorqueCmd(c)) = messages::decode(cf.frame.id, cf.frame.data()) {
        r.torque_cmds.push(TorqueSample {
            cycle: o.cycle,
            t: cf.t,
            line: cf.line,
            enable: c.enable() == TorqueCmdEnable::On,
            tau: [c.tau1(), c.tau2()],
        });
    }
}

fn sensor(r: &mut CaptureReport, o: &mut Open, cf: &CapturedFrame, i: usize) {
    let id = SENSORS[i].0;
    if o.torque {
        o.flag(
            r,
            Anomaly::SensorAfterTorqueCmd {
                cycle: o.cycle,
                id,
                line: cf.line,
            },
        );
        return;
    }
    if o.seen[i] {
        o.flag(
            r,
            Anomaly::Repeated {
                cycle: o.cycle,
                id,
                line: cf.line,
            },
        );
        return;
    }
    o.seen[i] = true;
    match o.last_sensor {
        Some(l) if l > i => {
            o.flag(
                r,
                Anomaly::OutOfOrder {
                    cycle: o.cycle,
                    id,
                    line: cf.line,
                    after: SENSORS[l].0,
                },
            );
        }
        _ => o.last_sensor = Some(i),
    }
    if i == 0
        && let Ok(Message::JointState(j)) = messages::decode(id, cf.frame.data())
    {
        r.joints.push(JointSample {
            cycle: o.cycle,
            q: [j.q1(), j.q2()],
        });
    }
}

fn close(r: &mut CaptureReport, o: Open) {
    if !o.torque {
        for (i, s) in SENSORS.iter().enumerate() {
            if !o.seen[i] {
                r.anomalies.push(Anomaly::MissingSensor {
                    cycle: o.cycle,
                    id: s.0,
                });
            }
        }
        r.anomalies.push(Anomaly::MissingTorqueCmd { cycle: o.cycle });
        return;
    }
    if o.clean {
        r.complete_cycles += 1;
    }
}

/// How the frames of one id compare between a capture and a recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IdComparison {
    /// The id.
    pub id: u32,
    /// Frames of it in the capture.
    pub captured: u64,
    /// Frames of it in the recording.
    pub recorded: u64,
    /// Captured frames of it before the one the recording starts with (a recorder
    /// started after the sender: 0 when the recording's first frame is not
    /// captured at all, or there is none).
    pub captured_before: u64,
    /// How many frames are the same (id and data) in both from there on.
    pub common_prefix: u64,
}

impl IdComparison {
    /// Both hold the same frames of this id, in the same order.
    pub fn same(&self) -> bool {
        self.captured == self.recorded && self.common_prefix == self.captured && self.captured_before == 0
    }

    /// The recording holds a contiguous run of the captured frames of this id.
    pub fn recorded_within_captured(&self) -> bool {
        self.common_prefix == self.recorded
    }
}

impl fmt::Display for IdComparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: captured {}, recorded {}, same for {}",
            id_name(self.id),
            self.captured,
            self.recorded,
            self.common_prefix
        )?;
        if self.captured_before > 0 {
            write!(f, " from captured frame {}", self.captured_before + 1)?;
        }
        Ok(())
    }
}

/// Compares, id by id, the frames of a capture with those of a recording of the
/// same run (each id has one sender, so its frames keep their order on the bus;
/// frames of different ids may be interleaved differently by a recorder that logs
/// its own sends when they leave and its receptions when it reads them).
pub fn compare_frames<'a>(
    captured: impl IntoIterator<Item = &'a Frame>,
    recorded: impl IntoIterator<Item = &'a Frame>,
) -> Vec<IdComparison> {
    let mut a: BTreeMap<u32, Vec<&Frame>> = BTreeMap::new();
    let mut b: BTreeMap<u32, Vec<&Frame>> = BTreeMap::new();
    for f in captured {
        a.entry(f.id).or_default().push(f);
    }
    for f in recorded {
        b.entry(f.id).or_default().push(f);
    }
    let ids: std::collections::BTreeSet<u32> = a.keys().chain(b.keys()).copied().collect();
    ids.into_iter()
        .map(|id| {
            let (x, y) = (a.get(&id).map_or(&[][..], |v| v), b.get(&id).map_or(&[][..], |v| v));
            let same = |p: &Frame, q: &Frame| p.data() == q.data() && p.kind == q.kind;
            let before = y
                .first()
                .and_then(|first| x.iter().position(|p| same(p, first)))
                .unwrap_or(0);
            let common = x[before..].iter().zip(y.iter()).take_while(|(p, q)| same(p, q)).count();
            IdComparison {
                id,
                captured: x.len() as u64,
                recorded: y.len() as u64,
                captured_before: before as u64,
                common_prefix: common as u64,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_driver::messages::{
        ControllerCmd, EcuStatus, ForceSensor, ForceSensorHandleSwitch, ForceSensorStatus, JointState, JointVelocity,
        PsdCamera, PsdCameraSpotValid, Sync, TorqueCmd,
    };

    /// Frames of one well-formed cycle k, as the processes send them.
    fn cycle_frames(k: u64) -> Vec<Frame> {
        vec![
            Sync::new(k as f64).map(|m| m.to_frame()).unwrap(),
            JointState::new(0.1, 0.2, 0.5).map(|m| m.sealed(k).to_frame()).unwrap(),
            JointVelocity::new(0.0, 0.0, -0.24)
                .map(|m| m.sealed(k).to_frame())
                .unwrap(),
            ForceSensor::new(ForceSensorStatus::Ok, ForceSensorHandleSwitch::Released, 1.0, -1.0)
                .map(|m| m.sealed(k).to_frame())
                .unwrap(),
            PsdCamera::new(PsdCameraSpotValid::NotSeen, 0.0, 0.0, 0.0)
                .map(|m| m.sealed(k).to_frame())
                .unwrap(),
            TorqueCmd::new(TorqueCmdEnable::On, 0.5, -0.24)
                .map(|m| m.sealed(k).to_frame())
                .unwrap(),
        ]
    }

    fn status() -> Frame {
        srx_testkit::frames::ecu_status_with(srx_controller::wire::EcuState::Enabled, 0, 0, true)
    }

    /// A capture of these frames, 1 ms apart, as candump -L writes it.
    fn capture_text(frames: &[Frame]) -> String {
        let mut s = String::new();
        for (i, f) in frames.iter().enumerate() {
            let hex: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
            s.push_str(&format!("(1700000000.{:06}) vcan0 {:03X}#{hex}\n", i * 1000, f.id));
        }
        s
    }

    #[test]
    fn the_order_is_the_timestamps_not_the_lines() {
        // A JointState written after the TorqueCmd but stamped before it is in
        // order; one stamped after it is not, wherever it is written.
        let v = cycle_frames(9);
        let text = format!(
            "(1.000000) vcan0 020#{}\n(1.000200) vcan0 080#{}\n(1.000100) vcan0 044#{}\n",
            hex(&v[0]),
            hex(&v[1]),
            hex(&v[5])
        );
        let r = analyse(&Capture::parse(&text).unwrap());
        assert_eq!(r.delivered_out_of_time_order, 1);
        // JointState after TorqueCmd by time: flagged as such.
        assert!(
            r.anomalies.contains(&Anomaly::SensorAfterTorqueCmd {
                cycle: 9,
                id: 0x080,
                line: 2
            }),
            "{}",
            r.describe(10)
        );
        let mut text = String::new();
        let order = [1usize, 0, 2, 3, 4, 5]; // JointState written before Sync
        let times = [1u64, 0, 2, 3, 4, 5];
        for (&i, &t) in order.iter().zip(&times) {
            text.push_str(&format!("(1.{:06}) vcan0 {:03X}#{}\n", t * 100, v[i].id, hex(&v[i])));
        }
        let r = analyse(&Capture::parse(&text).unwrap());
        assert_eq!(r.delivered_out_of_time_order, 1);
        assert!(r.anomalies.is_empty(), "{}", r.describe(10));
        assert_eq!(r.complete_cycles, 1);
    }

    fn hex(f: &Frame) -> String {
        f.data().iter().map(|b| format!("{b:02X}")).collect()
    }

    /// The report of `frames`, which must find exactly the anomalies `want`.
    fn assert_anomalies(frames: &[Frame], want: &[Anomaly]) -> CaptureReport {
        let r = report_of(frames);
        assert_eq!(r.anomalies, want, "{}", r.describe(10));
        r
    }

    fn report_of(frames: &[Frame]) -> CaptureReport {
        analyse(&Capture::parse(&capture_text(frames)).unwrap())
    }

    /// Where the `n`-th (from 0) frame with `id` stands in `frames`.
    fn nth_index(frames: &[Frame], id: u32, n: usize) -> usize {
        frames
            .iter()
            .enumerate()
            .filter(|(_, f)| f.id == id)
            .nth(n)
            .map(|(i, _)| i)
            .unwrap()
    }

    /// What the report says when cycle 0's PsdCamera comes after its
    /// TorqueCmd, on capture line `line`: missing from the cycle, and late.
    fn psd_of_cycle_0_after_its_torque_cmd(line: u64) -> Vec<Anomaly> {
        vec![
            Anomaly::MissingSensor { cycle: 0, id: 0x0A0 },
            Anomaly::SensorAfterTorqueCmd {
                cycle: 0,
                id: 0x0A0,
                line,
            },
        ]
    }

    fn good_run(cycles: u64) -> Vec<Frame> {
        let mut v = Vec::new();
        for k in 0..cycles {
            v.extend(cycle_frames(k));
            if k % 3 == 1 {
                v.push(status());
            }
        }
        v
    }

    #[test]
    fn the_pinned_protocol_is_the_dbc_s() {
        assert_eq!((Sync::ID, Sync::DLC), (SYNC_ID, 4));
        assert_eq!((TorqueCmd::ID, TorqueCmd::DLC), (TORQUE_CMD_ID, 8));
        assert_eq!((EcuStatus::ID, EcuStatus::DLC), (ECU_STATUS_ID, 8));
        assert_eq!((ControllerCmd::ID, ControllerCmd::DLC), (CONTROLLER_CMD_ID, 8));
        assert_eq!(
            [JointState::ID, JointVelocity::ID, ForceSensor::ID, PsdCamera::ID],
            SENSORS.map(|s| s.0)
        );
        assert_eq!(
            [JointState::DLC, JointVelocity::DLC, ForceSensor::DLC, PsdCamera::DLC],
            SENSORS.map(|s| s.2)
        );
    }

    #[test]
    fn the_spec_crc_has_the_j1850_check_value_and_agrees_with_the_driver() {
        // Check value of "123456789": as the id bytes 0x31 0x32 and the rest after a CRC byte.
        let payload = [0u8, 0x33, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39];
        assert_eq!(spec_crc(0x3231, &payload), 0x4B);
        for k in 0..40 {
            for f in cycle_frames(k).iter().skip(1) {
                assert_eq!(spec_crc(f.id, f.data()), e2e_crc(f.id, f.data()));
            }
        }
    }

    #[test]
    fn a_well_formed_run_has_no_anomaly() {
        let r = report_of(&good_run(40));
        assert!(r.anomalies.is_empty(), "{}", r.describe(10));
        assert_eq!((r.cycles, r.complete_cycles, r.skipped_cycles), (40, 40, 0));
        assert_eq!((r.first_cycle, r.last_cycle), (Some(0), Some(39)));
        assert_eq!(r.count(TORQUE_CMD_ID), 40);
        assert_eq!(r.statuses.len(), 13);
        assert_eq!(r.torque_cmds.len(), 40);
        assert!(r.torque_cmds.iter().all(|t| t.enable && t.tau == [0.5, -0.24]));
        assert_eq!(r.joints.len(), 40);
    }

    #[test]
    fn skipped_cycle_numbers_are_counted_not_flagged() {
        let mut v = cycle_frames(0);
        v.extend(cycle_frames(3));
        let r = report_of(&v);
        assert!(r.anomalies.is_empty(), "{}", r.describe(10));
        assert_eq!((r.cycles, r.skipped_cycles), (2, 2));
    }

    #[test]
    fn a_reordered_sensor_frame_is_detected() {
        let mut v = good_run(10);
        // Cycle 4: swap JointVelocity and ForceSensor.
        let start = v.iter().position(|f| f.id == SYNC_ID && f.data()[0] == 4).unwrap();
        v.swap(start + 2, start + 3);
        let r = assert_anomalies(
            &v,
            &[Anomaly::OutOfOrder {
                cycle: 4,
                id: 0x081,
                line: start as u64 + 4,
                after: 0x090,
            }],
        );
        assert_eq!(r.complete_cycles, 9);
    }

    #[test]
    fn a_sensor_frame_after_the_torque_command_is_detected() {
        let mut v = cycle_frames(0);
        v.swap(4, 5); // PsdCamera after TorqueCmd
        assert_anomalies(&v, &psd_of_cycle_0_after_its_torque_cmd(6));
    }

    #[test]
    fn a_frame_of_the_previous_cycle_after_the_next_sync_is_late_not_a_repeat() {
        // Cycle 0's PsdCamera comes after Sync(1) (the ECU was slow): cycle 0 missed
        // it, cycle 1 is whole.
        let mut v = cycle_frames(0);
        let psd0 = v.remove(4);
        let c1 = cycle_frames(1);
        v.push(c1[0]);
        v.push(psd0);
        v.extend_from_slice(&c1[1..]);
        let r = assert_anomalies(&v, &psd_of_cycle_0_after_its_torque_cmd(7));
        assert_eq!(r.complete_cycles, 1);
    }

    #[test]
    fn frames_two_cycles_late_belong_to_their_cycle() {
        // The controller sent Sync(5), TorqueCmd(5), Sync(6), TorqueCmd(6), Sync(7)
        // before the ECU answered Sync(5).
        let c5 = cycle_frames(5);
        let c6 = cycle_frames(6);
        let mut v = vec![c5[0], c5[5], c6[0], c6[5]];
        v.extend_from_slice(&cycle_frames(7)[..1]);
        v.extend_from_slice(&c5[1..5]);
        v.extend_from_slice(&cycle_frames(7)[1..]);
        let r = report_of(&v);
        let late: Vec<_> = r
            .anomalies
            .iter()
            .filter(|a| matches!(a, Anomaly::SensorAfterTorqueCmd { cycle: 5, .. }))
            .collect();
        assert_eq!(late.len(), 4, "{}", r.describe(20));
        assert_eq!(r.anomalies.len(), 12, "{}", r.describe(20)); // 4 missing in 5 and 6, 4 late
        assert_eq!(r.complete_cycles, 1);
    }

    #[test]
    fn a_missing_torque_command_is_detected() {
        let mut v = good_run(6);
        let i = nth_index(&v, TORQUE_CMD_ID, 2);
        v.remove(i);
        let r = assert_anomalies(&v, &[Anomaly::MissingTorqueCmd { cycle: 2 }]);
        assert_eq!(r.complete_cycles, 5);
    }

    #[test]
    fn a_missing_sensor_frame_is_detected() {
        let mut v = cycle_frames(0);
        v.remove(3);
        assert_anomalies(&v, &[Anomaly::MissingSensor { cycle: 0, id: 0x090 }]);
    }

    #[test]
    fn a_bad_crc_is_detected() {
        let mut v = good_run(5);
        // The JointVelocity of cycle 1.
        let i = nth_index(&v, 0x081, 1);
        let mut f = v[i];
        f.data_mut()[0] ^= 0x01;
        v[i] = f;
        let r = report_of(&v);
        assert_eq!(r.anomalies.len(), 1, "{}", r.describe(10));
        assert!(
            matches!(r.anomalies[0], Anomaly::BadCrc { cycle: Some(1), id: 0x081, got, driver, spec, .. }
                if got != driver && driver == spec),
            "{:?}",
            r.anomalies
        );
        assert_eq!(r.complete_cycles, 4);
    }

    #[test]
    fn a_crc_that_the_driver_accepts_but_the_specification_does_not_is_detected() {
        // What both processes would send if the driver's CRC init changed: sealed
        // consistently, wrong by the specification.
        let mut v = cycle_frames(3);
        for f in v.iter_mut().skip(1) {
            let mut d = f.data().to_vec();
            let mut crc: u8 = 0x00; // init 0x00 instead of 0xFF
            for &b in [(f.id & 0xFF) as u8, (f.id >> 8) as u8].iter().chain(d.iter().skip(1)) {
                crc ^= b;
                for _ in 0..8 {
                    crc = if crc & 0x80 != 0 { (crc << 1) ^ 0x1D } else { crc << 1 };
                }
            }
            d[0] = crc ^ 0xFF;
            *f = Frame::new(f.id, &d).unwrap();
        }
        let r = report_of(&v);
        assert_eq!(r.anomalies.len(), 5, "{}", r.describe(10));
        assert!(r.anomalies.iter().all(|a| matches!(a, Anomaly::BadCrc { .. })));
    }

    #[test]
    fn a_wrong_alive_counter_is_detected() {
        let mut v = cycle_frames(5);
        v[2] = JointVelocity::new(0.0, 0.0, -0.24)
            .map(|m| m.sealed(6).to_frame())
            .unwrap();
        assert_anomalies(
            &v,
            &[Anomaly::WrongCounter {
                cycle: 5,
                id: 0x081,
                line: 3,
                got: 6,
            }],
        );
    }

    #[test]
    fn a_wrong_length_a_repeat_and_a_cycle_going_back_are_detected() {
        let mut v = cycle_frames(2);
        v.insert(2, v[1]); // JointState twice
        v.push(Frame::new(TORQUE_CMD_ID, &[0, 1, 2]).unwrap());
        v.extend(cycle_frames(1));
        assert_anomalies(
            &v,
            &[
                Anomaly::Repeated {
                    cycle: 2,
                    id: 0x080,
                    line: 3,
                },
                Anomaly::WrongLength {
                    id: TORQUE_CMD_ID,
                    line: 8,
                    expected: 8,
                    got: 3,
                },
                Anomaly::CycleNotIncreasing {
                    previous: 2,
                    cycle: 1,
                    line: 9,
                },
            ],
        );
    }

    #[test]
    fn frames_before_the_first_sync_and_foreign_ids_are_told_apart() {
        let mut v = vec![Frame::new(0x7FF, &[1]).unwrap(), cycle_frames(0)[5]];
        v.extend(cycle_frames(0));
        let r = assert_anomalies(&v, &[Anomaly::BeforeFirstSync { id: 0x044, line: 2 }]);
        assert_eq!(r.foreign, 1);
    }

    #[test]
    fn dropcount_lines_are_counted_and_other_text_is_an_error() {
        let mut text = capture_text(&cycle_frames(0));
        text.push_str("DROPCOUNT: dropped 3 CAN frames on 'vcan0' socket (total drops 3)\n");
        text.push_str("DROPCOUNT: dropped 1 CAN frame on 'vcan0' socket (total drops 4)\n");
        let cap = Capture::parse(&text).unwrap();
        assert_eq!((cap.frames.len(), cap.dropped), (6, 4));
        match Capture::parse("(1.000000) vcan0 020#00000000\nhello\n") {
            Err(CaptureError::Line { line: 2, .. }) => {}
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn comparison_finds_a_missing_and_a_changed_frame() {
        let a = good_run(4);
        let mut b = a.clone();
        assert!(compare_frames(&a, &b).iter().all(|c| c.same()));
        b.retain(|f| !(f.id == 0x090 && f.data()[1] & 0x0F == 2));
        let c = compare_frames(&a, &b);
        let fs = c.iter().find(|c| c.id == 0x090).unwrap();
        assert_eq!((fs.captured, fs.recorded, fs.common_prefix), (4, 3, 2));
        assert!(!fs.same());
        assert!(c.iter().filter(|c| c.id != 0x090).all(|c| c.same()));
        // A recording that starts after the sender: a contiguous run, not the same.
        let late: Vec<Frame> = a.iter().skip(13).copied().collect();
        let sync = compare_frames(&a, &late).into_iter().find(|c| c.id == SYNC_ID).unwrap();
        assert_eq!((sync.captured_before, sync.common_prefix, sync.recorded), (2, 2, 2));
        assert!(sync.recorded_within_captured() && !sync.same());
    }

    #[test]
    fn an_ecu_status_or_controller_cmd_without_a_valid_crc_is_detected() {
        let mut v = good_run(3);
        // Protocol 1.0's EcuStatus: no CRC.
        v.push(Frame::new(ECU_STATUS_ID, &[0x01, 0, 0, 0, 0, 0, 0, 7]).unwrap());
        let cmd = srx_controller::wire::controller_cmd(srx_controller::wire::Command::Enable, 3, 0);
        let mut bad = cmd;
        bad.data_mut()[2] ^= 1; // the Sequence, under the CRC
        v.push(cmd);
        v.push(bad);
        let r = report_of(&v);
        let bad_crc: Vec<u32> = r
            .anomalies
            .iter()
            .filter_map(|a| match a {
                Anomaly::BadCrc { id, .. } => Some(*id),
                _ => None,
            })
            .collect();
        assert_eq!(bad_crc, [ECU_STATUS_ID, CONTROLLER_CMD_ID], "{}", r.describe(10));
        assert_eq!(r.commands.len(), 1, "only the valid command is read");
    }
}
