//! The monitor's table, without a terminal: frames go in with
//! [`Model::add`], [`Model::table`] gives the rows to draw.
//!
//! Rate, period, jitter and E2E errors come from [`LogStats`] (the same
//! numbers as `srxcan stats`): the rate and period are over everything seen
//! of the message so far, so a message that stops keeps its rate and shows
//! it in its growing age. The bus load is that of the last complete second
//! of log time, with the mean over the whole input beside it.

use crate::error::Result;
use crate::stats::{is_e2e, is_event_driven, new_stats};
use srx_driver::busload::Stuffing;
use srx_driver::convert::push_number;
use srx_driver::dbc::{Database, Lookup};
use srx_driver::frame::{Frame, FrameKind, Timestamp};
use srx_driver::stats::LogStats;
use std::collections::HashMap;

/// The message and signals the ECU's state is read from.
pub const ECU_MESSAGE: &str = "EcuStatus";
/// The state signal of [`ECU_MESSAGE`] (labels `Init`, `Ready`, `Enabled`, ...).
pub const ECU_STATE: &str = "State";
/// The fault signal of [`ECU_MESSAGE`], shown beside the state.
pub const ECU_FAULT: &str = "FaultCode";

/// The latest frame of one id.
struct Last {
    t: Timestamp,
    frame: Frame,
}

/// Everything seen so far.
pub struct Model<'db> {
    db: &'db Database,
    stats: LogStats,
    last: HashMap<(u32, bool), Last>,
    latest: Option<Timestamp>,
}

/// One row: a message (or an id the DBC does not know).
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// CAN id.
    pub id: u32,
    /// 29-bit id.
    pub extended: bool,
    /// Message name, `?` for an id the DBC does not define.
    pub name: String,
    /// Frames seen.
    pub count: u64,
    /// Sent on events, not cyclically (the DBC gives it no cycle time:
    /// ControllerCmd): its rate, period and jitter mean nothing and are not
    /// shown; its count and age are.
    pub event_driven: bool,
    /// Mean rate since the first frame of the id.
    pub rate_hz: f64,
    /// Median period.
    pub period_ms: Option<f64>,
    /// 99th percentile of `|period - median|`.
    pub jitter_p99_us: Option<f64>,
    /// E2E errors (CRC, repeated counter, counter jump, too short); `None` if not an E2E message.
    pub e2e_errors: Option<u64>,
    /// Log time since the latest frame of the id.
    pub age_s: f64,
    /// The latest frame's signals, `Name: value unit` (labels where the DBC
    /// has them), the E2E header (`Crc`, `AliveCounter`) left out; the data
    /// bytes in hex for an unknown id; the error for a wrong length.
    pub signals: String,
}

/// The ECU's state from its latest status frame.
#[derive(Clone, Debug, PartialEq)]
pub enum EcuState {
    /// The DBC has no `EcuStatus` message with a `State` signal.
    NotInDbc,
    /// No status frame yet.
    NotSeen,
    /// The `State` label (or number) and the `FaultCode` label (or number, if the signal exists).
    Seen {
        /// `Enabled`, `Fault`, ...
        state: String,
        /// `None`, `CommandTimeout`, ...
        fault: Option<String>,
    },
}

/// The whole table at one moment.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// By id (standard ids first).
    pub rows: Vec<Row>,
    /// Frames of every kind.
    pub frames: u64,
    /// Error frames.
    pub error_frames: u64,
    /// Bus load of the last complete second of log time, percent; `None` before one second.
    pub load_percent: Option<f64>,
    /// Mean bus load over the whole input, percent.
    pub mean_load_percent: f64,
    /// Bit rate the loads are computed for.
    pub bitrate: u32,
    /// The ECU's state.
    pub ecu: EcuState,
}

impl<'db> Model<'db> {
    /// An empty table for `db` on a bus of `bitrate` bit/s (default: the
    /// DBC's `Baudrate`, else 1 Mbit/s).
    pub fn new(db: &'db Database, bitrate: Option<u32>) -> Result<Self> {
        Ok(Model {
            db,
            stats: new_stats(db, bitrate, Stuffing::WorstCase)?,
            last: HashMap::new(),
            latest: None,
        })
    }

    /// Adds a frame seen at log time `t`.
    pub fn add(&mut self, t: Timestamp, frame: &Frame) {
        self.stats.add(t, frame);
        self.latest = Some(self.latest.map_or(t, |l| l.max(t)));
        if frame.kind != FrameKind::Error {
            self.last.insert((frame.id, frame.extended), Last { t, frame: *frame });
        }
    }

    /// Log time of the latest frame.
    pub fn latest(&self) -> Option<Timestamp> {
        self.latest
    }

    /// The table at log time `now` (ages are `now - last frame`).
    pub fn table(&self, now: Timestamp) -> Table {
        let db = self.db;
        let rep = self.stats.report(|id, ext| db.message(id, ext).map(|m| m.name.clone()));
        let rows = rep
            .ids
            .iter()
            .map(|s| {
                let last = self.last.get(&(s.id, s.extended));
                Row {
                    id: s.id,
                    extended: s.extended,
                    name: s.name.clone().unwrap_or_else(|| "?".into()),
                    count: s.count,
                    event_driven: is_event_driven(db, s.id, s.extended),
                    rate_hz: s.rate_hz,
                    period_ms: s.period_ms,
                    jitter_p99_us: s.jitter_p99_us,
                    e2e_errors: s.e2e.then(|| s.e2e_errors()),
                    age_s: last.map_or(0.0, |l| now.as_nanos().saturating_sub(l.t.as_nanos()) as f64 * 1e-9),
                    signals: last.map(|l| self.signals(&l.frame)).unwrap_or_default(),
                }
            })
            .collect();
        Table {
            rows,
            frames: rep.frames,
            error_frames: rep.error_frames,
            load_percent: self.stats.recent_load_percent(now),
            mean_load_percent: rep.load_percent,
            bitrate: rep.bitrate,
            ecu: self.ecu(),
        }
    }

    fn signals(&self, frame: &Frame) -> String {
        let mut b = Vec::new();
        match self.db.decode(frame) {
            Ok(Lookup::Known(d)) => {
                let e2e = is_e2e(d.message);
                for s in d.signals() {
                    if e2e && (s.def.name == "Crc" || s.def.name == "AliveCounter") {
                        continue;
                    }
                    if !b.is_empty() {
                        b.extend_from_slice(b"  ");
                    }
                    b.extend_from_slice(s.def.name.as_bytes());
                    b.extend_from_slice(b": ");
                    match s.label {
                        Some(l) => b.extend_from_slice(l.as_bytes()),
                        None => {
                            push_number(&mut b, s.value, s.def.decimals);
                            if !s.def.unit.is_empty() {
                                b.push(b' ');
                                b.extend_from_slice(s.def.unit.as_bytes());
                            }
                        }
                    }
                }
            }
            Ok(Lookup::Unknown) => {
                for x in frame.data() {
                    if !b.is_empty() {
                        b.push(b' ');
                    }
                    b.extend_from_slice(format!("{x:02X}").as_bytes());
                }
            }
            Err(e) => b.extend_from_slice(e.to_string().as_bytes()),
        }
        String::from_utf8_lossy(&b).into_owned()
    }

    fn ecu(&self) -> EcuState {
        let Some(m) = self.db.message_by_name(ECU_MESSAGE) else {
            return EcuState::NotInDbc;
        };
        if m.signal(ECU_STATE).is_none() {
            return EcuState::NotInDbc;
        }
        let Some(last) = self.last.get(&(m.id, m.extended)) else {
            return EcuState::NotSeen;
        };
        let Ok(Lookup::Known(d)) = self.db.decode(&last.frame) else {
            return EcuState::Seen {
                state: "? (bad frame)".into(),
                fault: None,
            };
        };
        let text = |name: &str| {
            d.signals().find(|s| s.def.name == name).map(|s| match s.label {
                Some(l) => l.to_owned(),
                None => {
                    let mut b = Vec::new();
                    push_number(&mut b, s.value, s.def.decimals);
                    String::from_utf8_lossy(&b).into_owned()
                }
            })
        };
        EcuState::Seen {
            state: text(ECU_STATE).unwrap_or_else(|| "?".into()),
            fault: text(ECU_FAULT),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_driver::messages::*;

    fn db() -> Database {
        Database::parse(srx_driver::SRX4CH_DBC).unwrap()
    }

    const T0: u64 = 1_700_000_000_000_000_000;
    const MS: u64 = 1_000_000;

    fn torque(k: u64) -> Frame {
        TorqueCmd::new(TorqueCmdEnable::On, 1.5, -0.24)
            .unwrap()
            .sealed(k)
            .to_frame()
    }

    #[test]
    fn one_row_per_message_with_its_latest_signals_rate_and_age() {
        let db = db();
        let mut m = Model::new(&db, None).unwrap();
        for k in 0..101u64 {
            let t = Timestamp(T0 + k * 2 * MS);
            m.add(t, &Sync::new(k as f64).unwrap().to_frame());
            m.add(t, &torque(k));
        }
        let last = Timestamp(T0 + 200 * MS);
        let t = m.table(Timestamp(last.0 + 50 * MS));
        assert_eq!(t.frames, 202);
        let names: Vec<&str> = t.rows.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["Sync", "TorqueCmd"]);
        let cmd = &t.rows[1];
        assert_eq!(cmd.id, 0x44);
        assert_eq!(cmd.count, 101);
        assert!((cmd.rate_hz - 500.0).abs() < 1e-6, "{}", cmd.rate_hz);
        assert!((cmd.period_ms.unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(cmd.jitter_p99_us, Some(0.0));
        assert_eq!(cmd.e2e_errors, Some(0));
        assert!((cmd.age_s - 0.05).abs() < 1e-9, "{}", cmd.age_s);
        // The E2E header is left out; labels replace numbers.
        assert_eq!(cmd.signals, "Enable: On  Tau1: 1.5 N.m  Tau2: -0.24 N.m  Mac: 0");
        assert_eq!(t.rows[0].signals, "Cycle: 100");
        assert_eq!(t.rows[0].e2e_errors, None, "Sync carries no E2E header");
    }

    #[test]
    fn a_damaged_frame_counts_as_an_e2e_error_of_its_row() {
        let db = db();
        let mut m = Model::new(&db, None).unwrap();
        for k in 0..10u64 {
            let mut f = torque(k);
            if k == 5 {
                f.data_mut()[3] ^= 1;
            }
            m.add(Timestamp(T0 + k * MS), &f);
        }
        let t = m.table(Timestamp(T0 + 10 * MS));
        // The CRC error, and the counter jump over the frame it threw away
        // (what `srxcan stats` counts too).
        assert_eq!(t.rows[0].e2e_errors, Some(2));
    }

    #[test]
    fn ecu_state_is_the_label_of_the_latest_status_frame() {
        let db = db();
        let mut m = Model::new(&db, None).unwrap();
        assert_eq!(m.table(Timestamp(T0)).ecu, EcuState::NotSeen);
        let status = |state: EcuStatusState, fault: EcuStatusFaultCode, n: u64| {
            EcuStatus::new(
                state,
                fault,
                EcuStatusTorqueActive::Off,
                EcuStatusAtRest::AtRest,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            )
            .unwrap()
            .sealed(n)
            .to_frame()
        };
        m.add(
            Timestamp(T0),
            &status(EcuStatusState::Ready, EcuStatusFaultCode::None, 0),
        );
        m.add(
            Timestamp(T0 + 100 * MS),
            &status(EcuStatusState::Fault, EcuStatusFaultCode::CommandTimeout, 1),
        );
        assert_eq!(
            m.table(Timestamp(T0 + 100 * MS)).ecu,
            EcuState::Seen {
                state: "Fault".into(),
                fault: Some("CommandTimeout".into())
            }
        );
        let other =
            Database::parse("VERSION \"\"\nBU_: A\nBO_ 1 M: 1 A\n SG_ S : 0|8@1+ (1,0) [0|255] \"\" A\n").unwrap();
        assert_eq!(
            Model::new(&other, None).unwrap().table(Timestamp(0)).ecu,
            EcuState::NotInDbc
        );
    }

    #[test]
    fn unknown_ids_show_their_bytes_and_error_frames_get_no_row() {
        let db = db();
        let mut m = Model::new(&db, None).unwrap();
        m.add(Timestamp(T0), &Frame::new(0x7FF, &[0xAB, 0x01]).unwrap());
        m.add(Timestamp(T0), &Frame::new(0x44, &[1, 2]).unwrap());
        let mut err = Frame::new(0x40, &[0; 8]).unwrap();
        err.kind = FrameKind::Error;
        m.add(Timestamp(T0), &err);
        let t = m.table(Timestamp(T0));
        assert_eq!(t.frames, 3);
        assert_eq!(t.error_frames, 1);
        assert_eq!(t.rows.len(), 2);
        assert_eq!(t.rows[0].name, "TorqueCmd");
        assert!(t.rows[0].signals.contains("2 data bytes"), "{}", t.rows[0].signals);
        assert_eq!(t.rows[1].name, "?");
        assert_eq!(t.rows[1].signals, "AB 01");
    }

    #[test]
    fn bus_load_is_that_of_the_last_complete_second() {
        let db = db();
        let mut m = Model::new(&db, Some(1_000_000)).unwrap();
        // 1000 frames of 8 bytes (135 bits worst case) in each of two seconds.
        for k in 0..1000u64 {
            m.add(Timestamp(T0 + k * MS), &torque(k));
        }
        assert_eq!(m.table(Timestamp(T0 + 999 * MS)).load_percent, None);
        for k in 1000..2000u64 {
            m.add(Timestamp(T0 + k * MS), &torque(k));
        }
        // The first second is complete, the second not yet.
        let t = m.table(Timestamp(T0 + 1999 * MS));
        assert!((t.load_percent.unwrap() - 13.5).abs() < 1e-9, "{:?}", t.load_percent);
        let t = m.table(Timestamp(T0 + 2500 * MS));
        assert!((t.load_percent.unwrap() - 13.5).abs() < 1e-9, "{:?}", t.load_percent);
        // Two quiet seconds later the bus is idle.
        assert_eq!(m.table(Timestamp(T0 + 4000 * MS)).load_percent, Some(0.0));
        assert_eq!(t.bitrate, 1_000_000);
    }
}
