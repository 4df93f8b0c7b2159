//! The [`ReplayBus`]: a [`Bus`] that plays the ECU's side of a recorded
//! run to the real period loop, cycle by cycle, and compares the loop's
//! torques with the logged ones (see the [replay module docs](super)).

use super::compare::{Comparison, TorqueValue};
use super::{BadControllerFrame, ReplayError};
use serde::Serialize;
use srx_controller::wire::{
    CONTROLLER_CMD_ID, ECU_STATUS_ID, JOINT_STATE_ID, JOINT_VELOCITY_ID, SYNC_ID, TORQUE_CMD_ID,
};
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, FrameKind, TimedFrame, Timestamp};
use srx_driver::log::read::{FrameDir, LogReader, Place};
use srx_driver::messages::{ControllerCmd, EcuStatus, Sync as SyncMsg};
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Id of protocol 2.0's TorqueEcho, which protocol 3.0 folded into JointState
/// and JointVelocity (the id is unused since).
const PROTOCOL_2_0_TORQUE_ECHO_ID: u32 = 0x082;

/// What marks a data frame as protocol 2.0's (before the re-pack for
/// authentication): a 7-byte TorqueCmd, JointState or JointVelocity (3.0's are
/// 8 bytes: the MAC, the torque echo), or a TorqueEcho frame. `None` for a
/// frame that protocol 3.0 could have sent.
fn protocol_2_0_sign(f: &Frame, ours: bool) -> Option<&'static str> {
    let len = f.data().len();
    match f.id {
        TORQUE_CMD_ID if ours && len == 7 => Some("its TorqueCmd has 7 data bytes and no MAC, protocol 3.0's 8"),
        JOINT_STATE_ID if !ours && len == 7 => {
            Some("its JointState has 7 data bytes, protocol 3.0's 8 with the torque echo")
        }
        JOINT_VELOCITY_ID if !ours && len == 7 => {
            Some("its JointVelocity has 7 data bytes, protocol 3.0's 8 with the torque echo")
        }
        PROTOCOL_2_0_TORQUE_ECHO_ID if !ours => {
            Some("it has TorqueEcho frames (id 0x082), which protocol 3.0 folded into JointState and JointVelocity")
        }
        _ => None,
    }
}

/// Most frames one cycle of a log may hold (a 2 ms cycle at 1 Mbit/s holds
/// about 20); more means the Sync frames are missing or filtered out, and
/// the replay refuses rather than buffer without bound.
pub const MAX_CYCLE_FRAMES: usize = 65_536;

/// How the log ended for the replay.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum LogEnd {
    /// Read to its end.
    Complete,
    /// The cycle numbers jump: the replay stopped there.
    Jump {
        /// The last cycle replayed.
        after: u64,
        /// The Sync's cycle number after it (32-bit, as logged).
        next: u64,
        /// Where that Sync is.
        place: String,
    },
}

/// What the bus keeps of a log record (no borrow of the reader).
struct Entry {
    t: Timestamp,
    frame: Frame,
    dir: Option<FrameDir>,
    place: Place,
}

/// A logged Sync.
#[derive(Clone, Copy, Debug)]
struct SyncEntry {
    t: Timestamp,
    raw: u32,
    place: Place,
}

/// A logged frame waiting in the queue.
#[derive(Clone, Copy, Debug)]
enum Pending {
    /// Delivered to the loop.
    Rx { t: Timestamp, frame: Frame },
    /// The controller's TorqueCmd: compared with the loop's; nothing behind
    /// it is delivered before the loop has sent its own.
    Torque { t: Timestamp, cmd: TorqueValue },
    /// The controller's ControllerCmd.
    Cmd { t: Timestamp },
    /// The logged Sync that starts the next cycle: nothing behind it is
    /// delivered before the loop sends that Sync.
    Gate(SyncEntry),
}

/// What the bus found once the run is over.
#[derive(Clone, Debug)]
pub struct BusReport {
    /// The comparison.
    pub comparison: Comparison,
    /// Logged cycles (Sync frames of the one run), read or not.
    pub cycles_logged: u64,
    /// Logged cycles the loop never started (it ended first).
    pub cycles_not_replayed: u64,
    /// How the log ended.
    pub end: LogEnd,
    /// Bad lines, messages and undecodable controller frames skipped (lenient).
    pub skipped: u64,
    /// Where and why the last skip happened.
    pub last_skipped: Option<String>,
    /// Frames before the first Sync dropped to keep memory bounded.
    pub pre_roll_dropped: u64,
    /// An MCAP file that ended early: `(offset of the torn record, file length)`.
    pub truncation: Option<(u64, u64)>,
    /// The interface of the first frame ([`MCAP_IFACE`](srx_driver::log::read::MCAP_IFACE) for MCAP).
    pub iface: Option<String>,
    /// Frames read.
    pub frames: u64,
}

/// A [`Bus`] over a log that plays the ECU's side of a recorded run (see the
/// [replay module docs](super)): the loop's `Sync(k)` releases the logged frames of
/// cycle k, its `TorqueCmd(k)` is compared with the logged one.
///
/// The queue holds at most the current cycle and the next one, read ahead
/// when the loop sends its `TorqueCmd` (after the loop's collect phase, so
/// that reading, decompressing and parsing the log never eats into the
/// loop's wall-clock collect window).
pub struct ReplayBus {
    src: LogReader,
    name: String,
    /// The interface of the first frame read.
    iface: Option<String>,
    /// Frames read.
    frames: u64,
    tolerance: f64,
    queue: VecDeque<Pending>,
    /// The cycle of the last gate read: the entries behind it are not read yet.
    last_gate: u64,
    /// The log is read to its end (or a jump, or an error).
    reading_done: bool,
    /// Whether the first EcuStatus after the first Sync was checked for protocol 2.0.
    status_checked: bool,
    /// The logged cycle the loop is in.
    cycle: Option<u64>,
    now: Timestamp,
    /// The logged time of the first Sync.
    start: Timestamp,
    stop: Arc<AtomicBool>,
    cmp: Comparison,
    end: Option<LogEnd>,
    error: Option<ReplayError>,
    /// Gates read (logged cycles of the run).
    syncs: u64,
    bad_frames: u64,
    last_bad_frame: Option<String>,
    pre_roll_dropped: u64,
    /// Whether the log's directions are the controller's own (our MCAP
    /// recordings). Rx/Tx in ASC and TRC captures are the capturing tool's
    /// view, so there, as in candump logs, the frame id says whose it is.
    own_dirs: bool,
}

impl ReplayBus {
    /// Read the log up to its first Sync (an error if there is none, or if it
    /// is not cycle 0) and cycle 0 ahead. `stop` is set when the loop starts
    /// the last logged cycle, so that it ends after it; pass it to [`cycle::run`](srx_controller::cycle::run).
    pub fn new(src: LogReader, tolerance: f64, stop: Arc<AtomicBool>) -> Result<Self, ReplayError> {
        let name = format!("replay:{}", src.name());
        let mut bus = ReplayBus {
            src,
            name,
            iface: None,
            frames: 0,
            tolerance,
            queue: VecDeque::new(),
            last_gate: 0,
            reading_done: false,
            status_checked: false,
            cycle: None,
            now: Timestamp(0),
            start: Timestamp(0),
            stop,
            cmp: Comparison::default(),
            end: None,
            error: None,
            syncs: 0,
            bad_frames: 0,
            last_bad_frame: None,
            pre_roll_dropped: 0,
            own_dirs: false,
        };
        bus.own_dirs = bus.src.format() == srx_driver::log::read::LogFormat::Mcap;
        let Some(first) = bus.read_segment(None)? else {
            let name = bus.src.name().to_owned();
            return Err(match bus.frames {
                0 => ReplayError::Empty { name },
                frames => ReplayError::NoSync { name, frames },
            });
        };
        if first.raw != 0 {
            return Err(ReplayError::StartsMidRun {
                name: bus.src.name().to_owned(),
                place: first.place,
                cycle: first.raw as u64,
            });
        }
        bus.now = first.t;
        bus.start = first.t;
        bus.queue.push_back(Pending::Gate(first));
        bus.syncs = 1;
        bus.read_ahead();
        match bus.error.take() {
            Some(e) => Err(e),
            None => Ok(bus),
        }
    }

    /// The logged time of the log's first Sync (cycle 0).
    pub fn start(&self) -> Timestamp {
        self.start
    }

    /// The comparison so far.
    pub fn comparison(&self) -> &Comparison {
        &self.cmp
    }

    /// The interface of the first frame of the log ([`MCAP_IFACE`](srx_driver::log::read::MCAP_IFACE) for MCAP).
    pub fn iface(&self) -> Option<&str> {
        self.iface.as_deref()
    }

    /// Read entries into the queue up to the next Sync (returned, not
    /// queued), or the end of the log (`None`). `cycle`: the cycle being read
    /// (`None`: the frames before the first Sync, of which only the latest
    /// [`MAX_CYCLE_FRAMES`] are kept).
    fn read_segment(&mut self, cycle: Option<u64>) -> Result<Option<SyncEntry>, ReplayError> {
        let mut n = 0usize;
        loop {
            let e = match self.src.next_record() {
                None => return Ok(None),
                Some(Ok(rec)) => {
                    self.frames += 1;
                    if self.iface.is_none() {
                        self.iface = Some(rec.iface.to_owned());
                    }
                    Entry {
                        t: rec.t,
                        frame: rec.frame,
                        dir: rec.dir,
                        place: rec.place,
                    }
                }
                Some(Err(source)) => {
                    return Err(ReplayError::Log {
                        lenient: self.src.lenient(),
                        source,
                        cycle,
                    });
                }
            };
            let f = &e.frame;
            let dir = if self.own_dirs { e.dir } else { None };
            let ours = match dir {
                Some(FrameDir::Tx) => true,
                Some(FrameDir::Rx) => false,
                None => {
                    f.kind == FrameKind::Data
                        && !f.extended
                        && matches!(f.id, SYNC_ID | TORQUE_CMD_ID | CONTROLLER_CMD_ID)
                }
            };
            // A log of protocol 1.0 or 2.0 does not replay: say so, before
            // the loop fails on it in a way that names something else.
            let old = if f.kind != FrameKind::Data || f.extended {
                None
            } else if ours && f.id == CONTROLLER_CMD_ID && f.data().len() != ControllerCmd::DLC {
                Some(("1.0", "its ControllerCmd has 2 data bytes, protocol 3.0's 8"))
            } else if !ours && f.id == ECU_STATUS_ID && !self.status_checked && cycle.is_some() {
                self.status_checked = true;
                EcuStatus::from_frame(f).map_or(true, |m| !m.crc_ok()).then_some((
                    "1.0",
                    "its first EcuStatus has no valid CRC (protocol 1.0 had none), or it is corrupt",
                ))
            } else {
                protocol_2_0_sign(f, ours).map(|what| ("2.0", what))
            };
            if let Some((version, what)) = old {
                return Err(ReplayError::OldProtocol {
                    name: self.src.name().to_owned(),
                    place: e.place,
                    version,
                    what,
                });
            }
            let item = if !ours {
                Pending::Rx { t: e.t, frame: e.frame }
            } else if f.kind != FrameKind::Data || f.extended {
                continue;
            } else {
                match f.id {
                    SYNC_ID => match SyncMsg::from_frame(f) {
                        Ok(m) => {
                            return Ok(Some(SyncEntry {
                                t: e.t,
                                raw: m.cycle_raw() as u32,
                                place: e.place,
                            }));
                        }
                        Err(err) => {
                            self.bad_frame(e.place, BadControllerFrame::Sync(err))?;
                            continue;
                        }
                    },
                    TORQUE_CMD_ID => match TorqueValue::of(f) {
                        Ok(cmd) => Pending::Torque { t: e.t, cmd },
                        Err(err) => {
                            self.bad_frame(e.place, BadControllerFrame::TorqueCmd(err))?;
                            continue;
                        }
                    },
                    CONTROLLER_CMD_ID => Pending::Cmd { t: e.t },
                    // Something else the recording process sent: not the loop's.
                    _ => continue,
                }
            };
            n += 1;
            if n > MAX_CYCLE_FRAMES {
                match cycle {
                    None => {
                        self.queue.pop_front();
                        self.pre_roll_dropped += 1;
                    }
                    Some(k) => {
                        return Err(ReplayError::CycleTooLong {
                            name: self.src.name().to_owned(),
                            place: e.place,
                            cycle: k,
                        });
                    }
                }
            }
            self.queue.push_back(item);
        }
    }

    /// Read the entries of cycle `last_gate` and the gate of the cycle after
    /// it; at the end of the log, a jump in the cycle numbers or a read
    /// error, reading stops for good.
    fn read_ahead(&mut self) {
        if self.reading_done {
            return;
        }
        let k = self.last_gate;
        match self.read_segment(Some(k)) {
            Ok(Some(next)) => {
                if next.raw == (k.wrapping_add(1) & 0xFFFF_FFFF) as u32 {
                    self.queue.push_back(Pending::Gate(next));
                    self.last_gate = k + 1;
                    self.syncs += 1;
                } else {
                    self.end = Some(LogEnd::Jump {
                        after: k,
                        next: next.raw as u64,
                        place: next.place.to_string(),
                    });
                    self.reading_done = true;
                }
            }
            Ok(None) => {
                self.end = Some(LogEnd::Complete);
                self.reading_done = true;
            }
            Err(e) => {
                self.error = Some(e);
                self.reading_done = true;
            }
        }
    }

    /// An undecodable controller frame: skipped and counted when lenient, else an error.
    fn bad_frame(&mut self, place: Place, what: BadControllerFrame) -> Result<(), ReplayError> {
        if self.src.lenient() {
            self.bad_frames += 1;
            self.last_bad_frame = Some(format!("{place}: {what}"));
            return Ok(());
        }
        Err(ReplayError::BadFrame {
            name: self.src.name().to_owned(),
            place,
            what,
        })
    }

    /// Where the first gate is (the end of the current cycle's entries).
    fn first_gate(&self) -> Option<usize> {
        self.queue.iter().position(|p| matches!(p, Pending::Gate(_)))
    }

    /// The end of the current cycle (the loop is about to start the next
    /// one, or has ended): logged TorqueCmds of it the loop did not answer
    /// count as missing; logged ControllerCmds are dropped; received frames
    /// stay queued, in order, ahead of the next cycle's.
    fn close_cycle(&mut self) {
        let end = self.first_gate().unwrap_or(self.queue.len());
        let (mut i, mut missing) = (0, 0);
        self.queue.retain(|p| {
            let before = i < end;
            i += 1;
            match p {
                _ if !before => true,
                Pending::Rx { .. } | Pending::Gate(_) => true,
                Pending::Torque { .. } => {
                    missing += 1;
                    false
                }
                Pending::Cmd { .. } => false,
            }
        });
        if let Some(k) = self.cycle
            && missing > 0
        {
            self.cmp.missing_in_replay += missing;
            self.cmp.first_missing_in_replay.get_or_insert(k);
        }
    }

    /// The loop sent `Sync(k)`: release cycle k.
    fn sync_sent(&mut self) {
        self.close_cycle();
        let Some(g) = self.first_gate() else {
            // Past the end of the log (the loop was told to stop).
            self.stop.store(true, Ordering::Release);
            return;
        };
        if let Some(Pending::Gate(s)) = self.queue.remove(g) {
            self.now = s.t;
        }
        let k = self.cycle.map_or(0, |c| c + 1);
        self.cycle = Some(k);
        if self.last_gate == k {
            // Not read ahead (the loop sent no TorqueCmd last cycle): read now.
            self.read_ahead();
        }
        if self.first_gate().is_none() {
            // No cycle after this one: end the run after it.
            self.stop.store(true, Ordering::Release);
        }
    }

    /// Takes out the first logged frame that `is` picks in this cycle's part
    /// of the queue (before the next gate); returns where that part ends too.
    fn take_logged(&mut self, is: fn(&Pending) -> bool) -> (usize, Option<Pending>) {
        let end = self.first_gate().unwrap_or(self.queue.len());
        let i = self.queue.iter().take(end).position(is);
        (end, i.and_then(|i| self.queue.remove(i)))
    }

    /// The loop sent `TorqueCmd(k)`: pair it with the logged one, then read
    /// the next cycle ahead.
    fn torque_sent(&mut self, frame: &Frame) {
        let (Some(k), Ok(replayed)) = (self.cycle, TorqueValue::of(frame)) else {
            return;
        };
        let (end, logged) = self.take_logged(|p| matches!(p, Pending::Torque { .. }));
        match logged {
            Some(Pending::Torque { t, cmd }) => {
                self.now = t;
                self.cmp.compare(k, &replayed, &cmd, self.tolerance);
            }
            _ if end == self.queue.len() && self.reading_done && self.end == Some(LogEnd::Complete) => {
                // The log ends inside this cycle, before its TorqueCmd.
                self.cmp.cut_off_cycle = Some(k);
            }
            _ => {
                self.cmp.missing_in_log += 1;
                self.cmp.first_missing_in_log.get_or_insert(k);
            }
        }
        if self.last_gate == k + 1 {
            self.read_ahead();
        }
    }

    /// The loop sent a ControllerCmd: accepted, ignored (the logged one of
    /// this cycle is passed so that `now` follows the log).
    fn command_sent(&mut self) {
        if let (_, Some(Pending::Cmd { t })) = self.take_logged(|p| matches!(p, Pending::Cmd { .. })) {
            self.now = t;
        }
    }

    /// After the run: close the last cycle, count the logged cycles the loop
    /// never reached, and report. A read error met during the run (or while
    /// counting) is returned as the error.
    pub fn finish(mut self) -> Result<BusReport, ReplayError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.close_cycle();
        // The loop may have ended before the log did: read on to count what
        // it left, in constant memory.
        while !self.reading_done {
            self.queue.clear();
            self.read_ahead();
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let started = self.cycle.map_or(0, |c| c + 1);
        let skipped = self.src.skipped() + self.bad_frames;
        let last_skipped = self.last_bad_frame.clone().or_else(|| self.src.last_skipped());
        Ok(BusReport {
            comparison: self.cmp,
            cycles_logged: self.syncs,
            cycles_not_replayed: self.syncs.saturating_sub(started),
            end: self.end.unwrap_or(LogEnd::Complete),
            skipped,
            last_skipped,
            pre_roll_dropped: self.pre_roll_dropped,
            truncation: self.src.truncation(),
            iface: self.iface.clone(),
            frames: self.frames,
        })
    }
}

impl Bus for ReplayBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if frame.kind != FrameKind::Data || frame.extended {
            return Ok(());
        }
        match frame.id {
            SYNC_ID => self.sync_sent(),
            TORQUE_CMD_ID => self.torque_sent(frame),
            CONTROLLER_CMD_ID => self.command_sent(),
            _ => {}
        }
        Ok(())
    }

    /// The next released frame, at once; `Ok(None)` when the loop must send
    /// first (its TorqueCmd, or the next Sync). Never waits.
    fn recv(&mut self, _timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        loop {
            match self.queue.front() {
                None | Some(Pending::Torque { .. }) | Some(Pending::Gate(_)) => return Ok(None),
                // A logged ControllerCmd the loop has not sent (yet): no gate.
                Some(Pending::Cmd { .. }) => {
                    self.queue.pop_front();
                }
                Some(&Pending::Rx { t, frame }) => {
                    self.queue.pop_front();
                    self.now = t;
                    if frame.kind == FrameKind::Error {
                        return Err(BusError::from_error_frame(&self.name, &frame));
                    }
                    return Ok(Some(TimedFrame { t, frame }));
                }
            }
        }
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn now(&self) -> Timestamp {
        self.now
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::replay::DEFAULT_TOLERANCE_NM;
    use srx_controller::wire;
    use std::io;

    fn log(lines: &[String]) -> LogReader {
        let text = lines.join("\n") + "\n";
        LogReader::from_reader("t.log", Box::new(io::Cursor::new(text.into_bytes())), false, None).unwrap()
    }

    fn line(t_ms: u64, f: &Frame) -> String {
        let hex: String = f.data().iter().map(|b| format!("{b:02X}")).collect();
        format!("({}.{:06}) can0 {:03X}#{hex}", t_ms / 1000, (t_ms % 1000) * 1000, f.id)
    }

    #[test]
    fn the_bus_releases_frames_by_phase_and_compares_torque() {
        let status = srx_testkit::frames::ecu_status(wire::EcuState::Ready, 0, 1);
        let lines = vec![
            line(0, &status),
            line(0, &wire::sync(0)),
            line(0, &srx_testkit::frames::joint_state(0, [0.1, 0.2]).unwrap()),
            line(0, &wire::torque_cmd(0, true, [1.0, -2.0]).unwrap()),
            line(0, &status),
            line(2, &wire::sync(1)),
            line(2, &wire::torque_cmd(1, true, [1.0, -2.0]).unwrap()),
        ];
        let stop = Arc::new(AtomicBool::new(false));
        let mut bus = ReplayBus::new(log(&lines), DEFAULT_TOLERANCE_NM, stop.clone()).unwrap();
        // Before Sync(0): the pre-roll.
        assert_eq!(bus.recv(Duration::ZERO).unwrap().unwrap().frame, status);
        assert!(bus.recv(Duration::ZERO).unwrap().is_none());
        bus.send(&wire::sync(0)).unwrap();
        assert_eq!(
            bus.recv(Duration::ZERO).unwrap().unwrap().frame.id,
            wire::JOINT_STATE_ID
        );
        // The status after the logged TorqueCmd waits for ours.
        assert!(bus.recv(Duration::ZERO).unwrap().is_none());
        bus.send(&wire::torque_cmd(0, true, [1.0, -2.06]).unwrap()).unwrap();
        assert_eq!(bus.recv(Duration::ZERO).unwrap().unwrap().frame, status);
        assert!(!stop.load(Ordering::Acquire));
        bus.send(&wire::sync(1)).unwrap();
        // No cycle after 1: the loop is told to stop.
        assert!(stop.load(Ordering::Acquire));
        bus.send(&wire::torque_cmd(1, false, [0.0, 0.0]).unwrap()).unwrap();
        let r = bus.finish().unwrap();
        let c = &r.comparison;
        assert_eq!(c.cycles_compared, 2);
        assert_eq!(c.joints[0].max_nm, 1.0);
        assert_eq!(c.joints[0].cycle, Some(1));
        assert!((c.joints[1].max_nm - 2.0).abs() < 1e-12);
        assert_eq!(c.cycles_over_tolerance, 2);
        assert_eq!(c.first_over_tolerance, Some(0));
        assert_eq!(c.enable_mismatches, 1);
        assert_eq!(r.cycles_logged, 2);
        assert_eq!(r.cycles_not_replayed, 0);
    }

    #[test]
    fn logs_without_sync_or_starting_mid_run_are_refused() {
        let status = srx_testkit::frames::ecu_status(wire::EcuState::Ready, 0, 1);
        let stop = Arc::new(AtomicBool::new(false));
        let e = ReplayBus::new(log(&[line(0, &status)]), 1e-3, stop.clone())
            .err()
            .unwrap();
        assert!(matches!(e, ReplayError::NoSync { frames: 1, .. }), "{e}");
        let e = ReplayBus::new(log(&[line(0, &wire::sync(7))]), 1e-3, stop.clone())
            .err()
            .unwrap();
        assert!(
            e.to_string().contains("line 1") && e.to_string().contains("cycle 7"),
            "{e}"
        );
        let empty = LogReader::from_reader("e.log", Box::new(io::Cursor::new(Vec::new())), false, None).unwrap();
        let e = ReplayBus::new(empty, 1e-3, stop).err().unwrap();
        assert!(matches!(e, ReplayError::Empty { .. }), "{e}");
    }
}
