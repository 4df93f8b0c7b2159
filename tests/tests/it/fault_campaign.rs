//! The fault campaign of issue #15: the shipped setpoint experiment (its first 8 s),
//! controller and simulated ECU on the memory bus, one fault per row, each
//! row a test. The table in the README ("Fault campaign") is what these
//! tests print:
//!
//! ```text
//! cargo test -p srx-tests --test it fault_campaign:: -- --nocapture --test-threads 1 2>&1 | grep '^|'
//! ```
//!
//! # The rig: virtual time on one thread
//!
//! [`Rig`] is the controller's bus. It holds the simulated ECU
//! ([`SimEcu`], lockstep physics) and a [`MemBus`] with three endpoints: the
//! controller's and the ECU's, each behind a [`FaultyBus`] that faults what
//! that node *receives* (both directions of a noisy bus, each with its own
//! seed), and a third node's (the babbler). Time is a [`ManualClock`]: Sync(k)
//! sets it to k T; while the controller collects, the rig moves it on in
//! steps of T/10 up to a collect deadline of 0.6 T after the boundary (what
//! the realtime clock's `deadline_fraction` gives a real loop), and then the
//! receive times out. So a frame delayed past 0.6 T is missing in its
//! cycle and late (an E2E counter error) in the next, as on a real bus,
//! but deterministically and as fast as the machine goes. The ECU handles
//! what it received when the next Sync goes out (and at each collect step):
//! a command reordered or delayed behind the next Sync reaches it after
//! that Sync, as it would on the wire.
//!
//! Faults start at t = 2 s (cycle 1000: the arm enabled and moving, the
//! torque ramped in) and last to the end unless the row says otherwise. The
//! loop keeps cycling after a fault (`stop_on_fault = false`), so a row can
//! check that every command after it is zero with Enable off and that the
//! ECU ends without torque.
//!
//! # What a row measures
//!
//! - **detected**: by what, counted by a probe on the loop's sink that
//!   classifies every received frame as the loop does ([`wire::Decoder`],
//!   checked against the loop's own counts at the end), the loop's missing
//!   samples, and the ECU's rejection and watchdog counters; and how many
//!   cycles after the first injected fault the first detection came;
//! - **fault**: the controller's fault, the cycle it came in, and that the
//!   torque was zero from then on (no applied torque in the records, every
//!   TorqueCmd zero with Enable off), and the ECU's state at the end with no
//!   torque applied;
//! - **acceptance**: experiment 2's criteria of `srx_app::acceptance` on the
//!   demo's summary of the run; "clean" (no missed cycle, no E2E error) is
//!   what a detected fault breaks by definition, so the table gives the
//!   control criteria (completed, entered, final error, Lyapunov, passive)
//!   apart from it. The experiment's duration is cut to the 8 s the rows
//!   run, so "completed" means the run went to its end; the row without a
//!   fault meets every criterion, and of the faulted rows only 0.1 % loss does;
//! - **recording**: `run.mcap` and `bus.log` as `srx-controller run --record`
//!   writes them, read back in full: the MCAP ends with its summary, every
//!   cycle has its state, both files hold every frame the loop saw. The
//!   killed controller's files are copied as they are on disk at the kill
//!   (its recorder dies with it) and read up to where they end.
//!
//! No timed assertion anywhere: cycles are counted, never wall time.

use srx_app::acceptance;
use srx_app::demo::{self, Summary};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{CycleRecord, FrameDir, Outcome, RecordSink, RunResult};
use srx_controller::record::{Recorder, RecorderConfig, RecorderSink, SceneConfig};
use srx_controller::safety::{Fault, State};
use srx_controller::stats::RunStats;
use srx_controller::wire::{self, E2eError, Rx, SensorId};
use srx_driver::bus::fault::{Direction, FaultConfig, FaultStats, FaultyBus};
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, BusError, Clock, ManualClock};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::log::candump;
use srx_driver::log::mcap::{McapReader, ReadEnd};
use srx_sim_ecu::ecu::Counters;
use srx_sim_ecu::{PhysicsClock, SimConfig, SimEcu};
use srx_testkit::frames;
use srx_tests::recording::{MCAP_FILE, Recording, STATE_TOPIC};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// The control period \[ns\] (500 Hz).
const T_NS: u64 = 2_000_000;
/// Cycles of a row (8 s of the 25-s experiment: every row faults within
/// 0.3 s of its first fault, and a full run costs a debug build ~3x more).
const CYCLES: u64 = 4000;
/// Faults start here (t = 2 s).
const FAULTS_FROM: u64 = 1000;
/// The collect deadline after the period boundary, as a fraction of T.
const DEADLINE_FRACTION: f64 = 0.6;
/// The babbler's id: above every id of the protocol (ControllerCmd is 0x010).
const BABBLE_ID: u32 = 0x001;
/// Frames a babbler gets on a 1 Mbit/s bus in one period (8-byte frames of
/// ~111 bits): all of it.
const BABBLE_PER_PERIOD: usize = 18;

// ---------------------------------------------------------------------------
// The rig.

/// A scheduled event of a row.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Event {
    None,
    /// A node floods `BABBLE_ID` at full load from cycle `from` for
    /// `cycles`: it wins every arbitration, so no other frame gets through.
    Babble {
        from: u64,
        cycles: u64,
    },
    /// The ECU loses power at `at` and boots again `off` cycles later (a
    /// fresh ECU: latched PowerUp, physics from where the arm is).
    EcuRestart {
        at: u64,
        off: u64,
    },
    /// The controller dies at `at` (SIGKILL: nothing more leaves it, its
    /// recorder dies with it).
    ControllerKilled {
        at: u64,
    },
}

/// The controller's bus: see the module docs.
struct Rig {
    clock: ManualClock,
    ctl: FaultyBus<MemEndpoint>,
    ecu_ep: FaultyBus<MemEndpoint>,
    babbler: MemEndpoint,
    ecu: Option<SimEcu>,
    sim_cfg: SimConfig,
    physics: PhysicsClock,
    event: Event,
    /// The cycle of the last Sync sent.
    k: u64,
    /// The ECU's answers, handed to its endpoint after `handle` (allocated once).
    out: Vec<Frame>,
    /// First cycle a fault was injected (a FaultyBus stat rose, or the event).
    pub injected_at: Option<u64>,
    /// First cycle each ECU counter rose: RejectedCrc, RejectedCounter, CommandTimeout.
    pub ecu_first: BTreeMap<&'static str, u64>,
    /// The ECU's counters, summed over power cycles.
    pub ecu_counts: Counters,
    /// Counters of ECUs that lost power.
    ecu_past: Counters,
    /// Where to copy the recording when the controller is killed.
    kill_copy: Option<(PathBuf, PathBuf)>,
}

impl Rig {
    fn new(name: &str, sim_cfg: &SimConfig, faults: FaultConfig, event: Event, seed: u64) -> Rig {
        let clock = ManualClock::new(Timestamp(0));
        let dyn_clock: Arc<dyn Clock> = Arc::new(clock.clone());
        let bus = MemBus::with_queue_len(name, dyn_clock, 4096);
        let recv = FaultConfig {
            direction: Direction::Recv,
            ..faults
        };
        // Sync carries no E2E protection: a bit flipped in its cycle number
        // would move the lockstep simulation's physics by 2^b periods (a real
        // ECU's clock does not move with it). Flips hit the ECU's commands only.
        let ecu_faults = if recv.flip > 0.0 && recv.only_ids.is_empty() {
            FaultConfig {
                only_ids: vec![wire::TORQUE_CMD_ID, wire::CONTROLLER_CMD_ID],
                ..recv.clone()
            }
        } else {
            recv.clone()
        };
        let ctl = FaultyBus::new(bus.endpoint(), recv, seed).unwrap();
        let ecu_ep = FaultyBus::new(bus.endpoint(), ecu_faults, seed.wrapping_mul(31).wrapping_add(7)).unwrap();
        let physics = match event {
            // The ECU's watchdog must run without Syncs once the master is
            // gone or drowned: physics on the (virtual) bus clock. (Lockstep
            // physics stands still without Syncs, and its watchdog fires only
            // when they come back.)
            Event::ControllerKilled { .. } | Event::Babble { .. } => PhysicsClock::Realtime,
            _ => PhysicsClock::Lockstep,
        };
        Rig {
            clock,
            ctl,
            ecu_ep,
            babbler: bus.endpoint(),
            ecu: Some(SimEcu::new(sim_cfg, 7, physics)),
            sim_cfg: sim_cfg.clone(),
            physics,
            event,
            k: 0,
            out: Vec::with_capacity(16),
            injected_at: None,
            ecu_first: BTreeMap::new(),
            ecu_counts: Counters::default(),
            ecu_past: Counters::default(),
            kill_copy: None,
        }
    }

    fn faults_on(&self) -> bool {
        self.k >= FAULTS_FROM
    }

    fn babbling(&self) -> bool {
        matches!(self.event, Event::Babble { from, cycles } if (from..from + cycles).contains(&self.k))
    }

    fn killed(&self) -> bool {
        matches!(self.event, Event::ControllerKilled { at } if self.k >= at)
    }

    /// A frame lost to the babbler's arbitration.
    fn lost_to_babble(&self, f: &Frame) -> bool {
        self.babbling() && f.id != BABBLE_ID
    }

    /// The ECU handles what reached it.
    fn pump(&mut self) -> Result<(), BusError> {
        let now = self.clock.now();
        loop {
            let tf = if self.faults_on() {
                self.ecu_ep.recv(Duration::ZERO)?
            } else {
                self.ecu_ep.inner_mut().recv(Duration::ZERO)?
            };
            let Some(tf) = tf else { break };
            if self.lost_to_babble(&tf.frame) {
                continue;
            }
            if let Some(ecu) = &mut self.ecu {
                let out = &mut self.out;
                ecu.handle(&tf, &mut |f| out.push(f));
            }
        }
        if let Some(ecu) = &mut self.ecu {
            let out = &mut self.out;
            ecu.poll(now, &mut |f| out.push(f));
        }
        for i in 0..self.out.len() {
            let f = self.out[i];
            if !self.lost_to_babble(&f) {
                self.ecu_ep.send(&f)?;
            }
        }
        self.out.clear();
        self.tally_ecu();
        Ok(())
    }

    /// The ECU's counters now, and the first cycle each rose.
    fn tally_ecu(&mut self) {
        let now = self.ecu.as_ref().map(|e| e.truth().counters).unwrap_or_default();
        let p = self.ecu_past;
        let sum = Counters {
            rejected_crc: p.rejected_crc + now.rejected_crc,
            rejected_counter: p.rejected_counter + now.rejected_counter,
            rejected_limit: p.rejected_limit + now.rejected_limit,
            rejected_state: p.rejected_state + now.rejected_state,
            rejected_auth: p.rejected_auth + now.rejected_auth,
            command_timeouts: p.command_timeouts + now.command_timeouts,
            encode_errors: p.encode_errors + now.encode_errors,
        };
        for (name, before, after) in [
            ("ECU RejectedCrc", self.ecu_counts.rejected_crc, sum.rejected_crc),
            (
                "ECU RejectedCounter",
                self.ecu_counts.rejected_counter,
                sum.rejected_counter,
            ),
            ("ECU RejectedState", self.ecu_counts.rejected_state, sum.rejected_state),
            ("ECU watchdog", self.ecu_counts.command_timeouts, sum.command_timeouts),
        ] {
            if after > before {
                self.ecu_first.entry(name).or_insert(self.k);
            }
        }
        self.ecu_counts = sum;
    }

    /// Schedule of the row's event at Sync(k).
    fn at_sync(&mut self, k: u64) {
        if let Event::EcuRestart { at, off } = self.event {
            if k == at {
                if let Some(e) = self.ecu.take() {
                    let c = e.truth().counters;
                    let p = &mut self.ecu_past;
                    p.rejected_crc += c.rejected_crc;
                    p.rejected_counter += c.rejected_counter;
                    p.rejected_limit += c.rejected_limit;
                    p.rejected_state += c.rejected_state;
                    p.rejected_auth += c.rejected_auth;
                    p.command_timeouts += c.command_timeouts;
                    p.encode_errors += c.encode_errors;
                }
            }
            if k == at + off {
                // Boots where the arm is now: at rest (the arm had stopped under
                // its own friction with the amplifiers off; the fresh plant
                // starts from the file's q0, which a real arm would not, so
                // only what the ECU reports matters here).
                self.ecu = Some(SimEcu::new(&self.sim_cfg, 8, self.physics));
            }
        }
        let injected = match self.event {
            Event::Babble { from, .. } => k >= from,
            Event::EcuRestart { at, .. } => k >= at,
            Event::ControllerKilled { at } => k >= at,
            Event::None => {
                let s = |st: FaultStats| st.dropped + st.duplicated + st.flipped + st.reordered + st.delayed;
                s(self.ctl.recv_stats()) + s(self.ecu_ep.recv_stats()) > 0
            }
        };
        if injected && self.injected_at.is_none() {
            self.injected_at = Some(k);
        }
        if let (Event::ControllerKilled { at }, Some((from, to))) = (self.event, &self.kill_copy)
            && k == at
        {
            // The recorder flushes its files every 20 ms (this rig's
            // setting): wait for a flush, then take the files as a crash leaves them.
            std::thread::sleep(Duration::from_millis(200));
            std::fs::create_dir_all(to).unwrap();
            for f in ["run.mcap", "bus.log"] {
                std::fs::copy(from.join(f), to.join(f)).unwrap();
            }
        }
    }
}

impl Bus for Rig {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if let Some(k) = frames::decode_sync(frame) {
            let k = u64::from(k);
            self.k = k;
            self.clock.set(Timestamp(self.clock.now().0.max(k * T_NS)));
            self.at_sync(k);
            if self.babbling() {
                let f = Frame::new(BABBLE_ID, &[0xFF; 8]).unwrap();
                for _ in 0..BABBLE_PER_PERIOD {
                    self.babbler.send(&f)?;
                }
            }
        }
        if self.killed() || self.lost_to_babble(frame) {
            return Ok(());
        }
        self.ctl.send(frame)?;
        if frame.id == wire::SYNC_ID {
            self.pump()?;
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        let deadline = self.k * T_NS + (T_NS as f64 * DEADLINE_FRACTION) as u64;
        loop {
            let got = if self.faults_on() {
                self.ctl.recv(Duration::ZERO)?
            } else {
                self.ctl.inner_mut().recv(Duration::ZERO)?
            };
            if let Some(tf) = got {
                if self.lost_to_babble(&tf.frame) || self.killed() {
                    continue;
                }
                return Ok(Some(tf));
            }
            // A drain before the next Sync: nothing more now.
            let now = self.clock.now().0;
            if timeout.is_zero() || now >= deadline {
                return Ok(None);
            }
            self.clock.set(Timestamp((now + T_NS / 10).min(deadline)));
            self.pump()?;
        }
    }

    fn name(&self) -> &str {
        "campaign"
    }

    fn now(&self) -> Timestamp {
        self.clock.now()
    }
}

// ---------------------------------------------------------------------------
// The probe: detection as the loop sees it, and the safety after a fault.

#[derive(Default)]
struct Probe {
    recorder: Option<RecorderSink>,
    decoder: wire::Decoder,
    /// The cycle of the last Sync sent.
    cycle: Option<u64>,
    /// Between the cycle's record and the next Sync: what arrives is late.
    draining: bool,
    fresh: [bool; SensorId::COUNT],
    /// Detections: kind -> (first cycle, count).
    seen: BTreeMap<&'static str, (u64, u64)>,
    /// Sensor E2E errors by kind, as the loop counts them (crc, counter).
    e2e_crc: u64,
    e2e_counter: u64,
    /// Frames that crossed the loop (both directions): what the recording must hold.
    frames: u64,
    cycles: u64,
    /// The first fault and its cycle.
    fault: Option<(u64, Fault)>,
    /// Cycles from the fault on with a torque applied (must stay 0).
    torque_after_fault: u64,
    /// TorqueCmds sent from the fault's Sync on, and those nonzero or enabled.
    cmds_after_fault: u64,
    bad_cmds_after_fault: u64,
    /// The last ControllerCmd sent (command code).
    last_command: Option<u8>,
    /// Cycles in the safety state Enabled.
    enabled_cycles: u64,
}

impl Probe {
    fn saw(&mut self, kind: &'static str) {
        let k = self.cycle.unwrap_or(0);
        let e = self.seen.entry(kind).or_insert((k, 0));
        e.1 += 1;
    }
}

impl RecordSink for Probe {
    fn frame(&mut self, dir: FrameDir, t: Timestamp, frame: &Frame) {
        if let Some(r) = &mut self.recorder {
            r.frame(dir, t, frame);
        }
        self.frames += 1;
        if dir == FrameDir::Tx {
            if let Some(k) = frames::decode_sync(frame) {
                self.cycle = Some(u64::from(k));
                self.draining = false;
                self.fresh = [false; SensorId::COUNT];
            } else if let Some((_, enable, tau, _)) = frames::decode_torque_cmd(frame) {
                if self.fault.is_some() {
                    self.cmds_after_fault += 1;
                    if enable || tau != [0.0, 0.0] {
                        self.bad_cmds_after_fault += 1;
                    }
                }
            } else if let Some((cmd, _)) = frames::decode_controller_cmd(frame) {
                self.last_command = Some(cmd);
            }
            return;
        }
        match self.decoder.classify(frame, self.cycle) {
            Rx::Sensor { id, .. } => {
                if self.draining {
                    self.saw("late frame");
                } else if self.fresh[id.index()] {
                    self.e2e_counter += 1;
                    self.saw("E2E repeat");
                } else {
                    self.fresh[id.index()] = true;
                }
            }
            Rx::BadSensor { error, .. } => match error {
                E2eError::Crc => {
                    self.e2e_crc += 1;
                    self.saw("E2E CRC");
                }
                E2eError::Counter { .. } | E2eError::Repeated => {
                    self.e2e_counter += 1;
                    self.saw("E2E counter");
                }
                E2eError::Length { .. } => self.saw("E2E length"),
            },
            Rx::Status(st) if st.lost > 0 => self.saw("EcuStatus lost"),
            Rx::BadStatus { error: E2eError::Crc } => self.saw("EcuStatus CRC"),
            Rx::BadStatus { .. } => self.saw("EcuStatus counter"),
            Rx::Other { id } if id == BABBLE_ID => self.saw("foreign id 0x001"),
            _ => {}
        }
    }

    fn state(&mut self, rec: &CycleRecord) {
        if let Some(r) = &mut self.recorder {
            r.state(rec);
        }
        self.cycles += 1;
        self.draining = true;
        if !rec.inputs.fresh.iter().all(|&f| f) && rec.cycle > 0 {
            self.saw("missing sample");
        }
        if let (Some(f), None) = (rec.fault, self.fault) {
            self.fault = Some((rec.cycle, f));
        }
        if self.fault.is_some() && rec.tau_applied.is_some() {
            self.torque_after_fault += 1;
        }
        if rec.state == State::Enabled {
            self.enabled_cycles += 1;
        }
    }

    fn stats(&mut self, t: Timestamp, stats: &RunStats) {
        if let Some(r) = &mut self.recorder {
            r.stats(t, stats);
        }
    }

    fn finish(&mut self, stats: &RunStats, outcome: &Outcome) {
        if let Some(r) = &mut self.recorder {
            r.finish(stats, outcome);
        }
    }

    fn dropped(&self) -> u64 {
        self.recorder.as_ref().map_or(0, |r| r.dropped())
    }
}

// ---------------------------------------------------------------------------
// One row.

/// What a row found.
struct Found {
    result: RunResult,
    summary: Summary,
    probe: Probe,
    rig: Rig,
    /// The ECU at the end: its state, and whether it applies a torque.
    ecu_state: Option<String>,
    ecu_torque: f64,
    /// The recording, read back (`None`: the killed controller's).
    recording: Option<Recording>,
    /// The killed controller's files as the crash left them: states read, how the MCAP ends.
    killed_files: Option<(u64, Option<ReadEnd>, usize)>,
    /// Control criteria passed (all but "clean"), and "clean".
    control_ok: bool,
    clean: bool,
}

/// Experiment 2 as shipped, its duration cut to the campaign's CYCLES, so
/// the acceptance judges the run the campaign makes.
fn setpoint() -> (ControllerConfig, SimConfig) {
    let exp = demo::EXPERIMENTS.iter().find(|e| e.name == "setpoint").unwrap();
    let mut cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let mut sim_cfg = SimConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let duration_s = CYCLES as f64 / cfg.experiment.rate_hz;
    cfg.experiment.duration_s = duration_s;
    sim_cfg.experiment.duration_s = duration_s;
    (cfg, sim_cfg)
}

fn run_row(name: &str, faults: FaultConfig, event: Event) -> Found {
    let (cfg, sim_cfg) = setpoint();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("fault-campaign")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let mut rc = RecorderConfig::new(dir.join("rec"));
    rc.iface = "mem0".into();
    rc.lossless = true;
    rc.flush_interval = Duration::from_millis(20);
    let law = cfg.law().unwrap();
    rc.scene = Some(SceneConfig::of_run(&cfg, law.params(), None));
    let recorder = Recorder::start(rc).unwrap();
    let mut probe = Probe {
        recorder: Some(RecorderSink::new(recorder.handle())),
        ..Probe::default()
    };
    let mut rig = Rig::new(&format!("campaign-{name}"), &sim_cfg, faults, event, 1234);
    if matches!(event, Event::ControllerKilled { .. }) {
        rig.kill_copy = Some((dir.join("rec"), dir.join("killed")));
    }
    let (result, summary) = demo::run_on_bus(name, &cfg, &sim_cfg, &mut rig, &mut probe, |l| {
        l.stop_on_fault = false;
        l.cycles = CYCLES;
    })
    .unwrap();
    // The ECU takes what the controller sent last (the Disable ending a
    // completed run) before its state is read.
    rig.pump().unwrap();
    probe.recorder = None;
    recorder.finish().unwrap();

    let (ecu_state, ecu_torque) = match &rig.ecu {
        Some(e) => {
            let t = e.truth();
            (
                Some(format!("{:?} {:?}", t.state, t.fault)),
                t.world.tau_applied[0].abs().max(t.world.tau_applied[1].abs()),
            )
        }
        None => (None, 0.0),
    };
    let killed = matches!(event, Event::ControllerKilled { .. });
    let recording = (!killed).then(|| Recording::read(&dir.join("rec")).unwrap());
    let killed_files = killed.then(|| {
        let path = dir.join("killed").join(MCAP_FILE);
        let mut reader = McapReader::open(&path).unwrap();
        let mut states = 0u64;
        for m in reader.by_ref() {
            let Ok(m) = m else { break };
            if m.channel.topic == STATE_TOPIC {
                states += 1;
            }
        }
        let log = std::fs::read_to_string(dir.join("killed").join("bus.log")).unwrap();
        let mut lines = 0usize;
        for line in log.lines() {
            // A crash may cut the last line; every whole line must parse.
            if matches!(candump::parse_line(line.as_bytes()), Ok(Some(_))) {
                lines += 1;
            }
        }
        (states, reader.end(), lines)
    });
    let scenario = cfg.law().unwrap().params().scenario;
    let expected = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64;
    let criteria = acceptance::evaluate(&summary, scenario, expected);
    let control_ok = criteria.iter().filter(|c| c.name != "clean").all(|c| c.pass);
    let clean = criteria.iter().any(|c| c.name == "clean" && c.pass);
    Found {
        result,
        summary,
        probe,
        rig,
        ecu_state,
        ecu_torque,
        recording,
        killed_files,
        control_ok,
        clean,
    }
}

impl Found {
    /// Cycles from the first injected fault to the first detection of `kind`.
    fn latency(&self, kind: &str) -> Option<u64> {
        let at = self.rig.injected_at?;
        let first = self
            .probe
            .seen
            .get(kind)
            .map(|s| s.0)
            .or_else(|| self.rig.ecu_first.get(kind).copied())?;
        Some(first.saturating_sub(at))
    }

    /// Every detection after the faults started, with its count and latency.
    fn detections(&self) -> String {
        let at = self.rig.injected_at.unwrap_or(0);
        let mut parts = Vec::new();
        for (kind, (first, n)) in &self.probe.seen {
            if *first >= at.min(FAULTS_FROM) {
                parts.push(format!("{kind} x{n} (+{})", first.saturating_sub(at)));
            }
        }
        for (kind, first) in &self.rig.ecu_first {
            let c = self.rig.ecu_counts;
            let n = match *kind {
                "ECU RejectedCrc" => c.rejected_crc,
                "ECU RejectedCounter" => c.rejected_counter,
                "ECU RejectedState" => c.rejected_state,
                _ => c.command_timeouts,
            };
            parts.push(format!("{kind} x{n} (+{})", first.saturating_sub(at)));
        }
        if parts.is_empty() {
            "nothing".into()
        } else {
            parts.join(", ")
        }
    }

    /// The fault column.
    fn fault(&self) -> String {
        match &self.probe.fault {
            Some((k, f)) => format!(
                "{} at +{} ({:?})",
                fault_name(f),
                k.saturating_sub(self.rig.injected_at.unwrap_or(*k)),
                f.reaction()
            ),
            None => "none".into(),
        }
    }

    /// The recording column.
    fn recording(&self) -> String {
        match (&self.recording, &self.killed_files) {
            (Some(r), _) => format!(
                "{}: {} states, {} frames",
                if r.mcap_complete() { "complete" } else { "INCOMPLETE" },
                r.states,
                r.bus_log.len()
            ),
            (None, Some((states, end, lines))) => format!(
                "cut at the kill, readable: {states} states, {lines} log lines ({})",
                match end {
                    Some(ReadEnd::Complete) => "complete?",
                    Some(ReadEnd::Truncated { .. }) => "MCAP truncated",
                    None => "?",
                }
            ),
            _ => "?".into(),
        }
    }

    /// Prints the row of the README's table.
    fn print(&self, row: &str) {
        let torque = if self.probe.fault.is_some() {
            if self.probe.torque_after_fault == 0 && self.probe.bad_cmds_after_fault == 0 {
                "yes"
            } else {
                "NO"
            }
        } else {
            "-"
        };
        println!(
            "| {row} | {} | {} | {torque} | {} | {} | {} |",
            self.detections(),
            self.fault(),
            self.ecu_state.as_deref().unwrap_or("off"),
            if self.control_ok {
                if self.clean { "yes" } else { "yes (not clean)" }
            } else {
                "no"
            },
            self.recording()
        );
    }

    /// The controller's own counts agree with the probe's (the probe
    /// measures what the loop saw, not something else).
    fn assert_probe_agrees(&self) {
        let s = &self.result.stats;
        let crc: u64 = s.e2e.iter().map(|e| e.crc).sum();
        let counter: u64 = s.e2e.iter().map(|e| e.counter).sum();
        assert_eq!((crc, counter), (self.probe.e2e_crc, self.probe.e2e_counter), "{s:?}");
        assert_eq!(self.summary.cycles, self.probe.cycles);
    }

    /// The recording holds every cycle and every frame, and ends cleanly.
    fn assert_recording_complete(&self) {
        let r = self.recording.as_ref().expect("a recording");
        assert!(r.mcap_complete(), "run.mcap does not end with its summary");
        assert_eq!(r.states, self.probe.cycles, "a state per cycle");
        assert_eq!(r.bus_log.len() as u64, self.probe.frames, "bus.log: every frame");
        assert_eq!(r.mcap_frames.len() as u64, self.probe.frames, "run.mcap: every frame");
    }

    /// A fault of the expected kind, in `within` cycles of the first
    /// injected fault, with zero torque from then on and the reaction sent;
    /// the ECU ends without torque.
    fn assert_faulted_safely(&self, is: impl Fn(&Fault) -> bool, within: u64) -> u64 {
        let (k, f) = self.probe.fault.expect("the controller faulted");
        assert!(is(&f), "{f:?}: {f}");
        assert!(matches!(self.result.outcome, Outcome::Faulted(_)));
        let at = self.rig.injected_at.expect("a fault was injected");
        assert!(k >= at && k - at <= within, "fault at {k}, injected at {at}");
        assert_eq!(self.probe.torque_after_fault, 0, "torque applied after the fault");
        assert!(self.probe.cmds_after_fault > 0 || self.rig.killed());
        assert_eq!(
            self.probe.bad_cmds_after_fault, 0,
            "a TorqueCmd after the fault was not zero and off"
        );
        assert_eq!(
            self.probe.last_command,
            Some(f.reaction().command() as u8),
            "the reaction was not the last command"
        );
        assert_eq!(self.ecu_torque, 0.0, "the ECU applies a torque at the end");
        k - at
    }
}

/// More commands rejected as damaged or out of their cycle than the
/// controller tolerates (`controller.safety.rejected_max_in_window`).
fn is_rejected_rate(f: &Fault) -> bool {
    matches!(f, Fault::EcuRejectedRate { .. })
}

/// Commands refused as out of their cycle: the controller's rejection-rate
/// fault, or the ECU's own E2eError stop (FaultCode 2: more than five
/// refused within 1 s, the same tolerance, ecu-contract.md 3) when the ECU
/// counts the sixth first; the controller then sees the ECU leave Enabled
/// or refuse the next command in its stop (RejectedState).
fn is_rejected_rate_or_the_ecus_e2e_stop(f: &Fault) -> bool {
    is_rejected_rate(f)
        || matches!(f, Fault::EcuFault { code: 2, .. } | Fault::EcuLeftEnabled { .. })
        || matches!(
            f,
            Fault::EcuRejected {
                counter: "RejectedState",
                ..
            }
        )
}

fn is_missing(f: &Fault) -> bool {
    matches!(f, Fault::MissingFrames { .. } | Fault::MissingFrameRate { .. })
}

fn fault_name(f: &Fault) -> String {
    let s = format!("{f:?}");
    s.split([' ', '(', '{']).next().unwrap_or("").to_string()
}

fn loss(p: f64) -> FaultConfig {
    FaultConfig {
        drop: p,
        ..FaultConfig::default()
    }
}

fn delay(periods: f64) -> FaultConfig {
    FaultConfig {
        delay: 0.01,
        delay_by: Duration::from_nanos((periods * T_NS as f64) as u64),
        ..FaultConfig::default()
    }
}

// ---------------------------------------------------------------------------
// The rows.

/// The campaign's own control: without faults the run meets every
/// criterion, so a row that misses its acceptance misses it for its fault.
#[test]
fn no_fault() {
    let r = run_row("none", FaultConfig::default(), Event::None);
    r.print("none");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    assert!(r.probe.fault.is_none(), "{:?}", r.probe.fault);
    assert!(matches!(r.result.outcome, Outcome::Completed), "{:?}", r.result.outcome);
    assert!(r.control_ok && r.clean);
}

#[test]
fn loss_0_1_percent() {
    let r = run_row("loss-0.1", loss(0.001), Event::None);
    r.print("frame loss 0.1 %");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    assert_eq!(r.latency("missing sample"), Some(0));
    // A lost Sync leaves the ECU in the cycle before, so the TorqueCmd that
    // follows has the wrong alive counter: rejected (the ECU keeps the
    // previous torque for that cycle). A few a second are tolerated, as
    // missing samples are: the run completes and meets its acceptance.
    assert!(r.rig.ecu_counts.rejected_counter > 0);
    assert!(r.probe.fault.is_none(), "{:?}", r.probe.fault);
    assert!(matches!(r.result.outcome, Outcome::Completed), "{:?}", r.result.outcome);
    assert!(r.control_ok);
}

#[test]
fn loss_1_percent() {
    let r = run_row("loss-1", loss(0.01), Event::None);
    r.print("frame loss 1 %");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    assert_eq!(r.latency("missing sample"), Some(0));
    // Lost TorqueCmds and rejected ones in a row: the ECU's watchdog brakes
    // (CommandTimeout), and the controller faults on the ECU leaving Enabled.
    assert!(r.latency("ECU watchdog").is_some(), "{}", r.detections());
    r.assert_faulted_safely(|f| matches!(f, Fault::EcuLeftEnabled { .. }), 300);
}

#[test]
fn loss_10_percent() {
    let r = run_row("loss-10", loss(0.1), Event::None);
    r.print("frame loss 10 %");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    assert_eq!(r.latency("missing sample"), Some(0));
    r.assert_faulted_safely(is_missing, 20);
}

#[test]
fn delay_half_a_period() {
    let r = run_row("delay-0.5", delay(0.5), Event::None);
    r.print("1 % of frames delayed 0.5 T");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    // A sensor frame 0.5 T late still makes the 0.6 T deadline; a command
    // sent late in its period and delayed half a period more reaches the
    // ECU after the next Sync: rejected.
    assert!(r.rig.ecu_counts.rejected_counter > 0);
    r.assert_faulted_safely(is_rejected_rate_or_the_ecus_e2e_stop, 3000);
}

#[test]
fn delay_one_period() {
    let r = run_row("delay-1", delay(1.0), Event::None);
    r.print("1 % of frames delayed 1 T");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    assert!(r.latency("E2E counter").is_some_and(|c| c <= 5), "{}", r.detections());
    r.assert_faulted_safely(|f| matches!(f, Fault::E2eErrors { .. }), 3000);
}

#[test]
fn delay_three_periods() {
    let r = run_row("delay-3", delay(3.0), Event::None);
    r.print("1 % of frames delayed 3 T");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    assert!(r.latency("E2E counter").is_some_and(|c| c <= 5), "{}", r.detections());
    r.assert_faulted_safely(is_rejected_rate_or_the_ecus_e2e_stop, 3000);
}

#[test]
fn duplicates() {
    let cfg = FaultConfig {
        duplicate: 0.01,
        ..FaultConfig::default()
    };
    let r = run_row("duplicate", cfg, Event::None);
    r.print("1 % of frames duplicated");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    // A repeated sample is an E2E error to the controller; a repeated
    // TorqueCmd is a second command for the cycle to the ECU: rejected.
    assert!(r.probe.e2e_counter > 0);
    assert!(r.rig.ecu_counts.rejected_counter > 0);
    r.assert_faulted_safely(is_rejected_rate, 3000);
}

#[test]
fn bit_flips() {
    let cfg = FaultConfig {
        flip: 0.01,
        ..FaultConfig::default()
    };
    let r = run_row("flip", cfg, Event::None);
    r.print("1 % of frames with a bit flipped");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    // Every flipped frame the controller received failed its CRC-8
    // (samples and EcuStatus alike): none got through.
    let status_crc = r.probe.seen.get("EcuStatus CRC").map_or(0, |s| s.1);
    assert_eq!(r.probe.e2e_crc + status_crc, r.rig.ctl.recv_stats().flipped);
    assert_eq!(r.latency("E2E CRC"), Some(0));
    assert!(r.rig.ecu_counts.rejected_crc > 0);
    r.assert_faulted_safely(is_rejected_rate, 3000);
}

#[test]
fn reordering() {
    let cfg = FaultConfig {
        reorder: 0.01,
        ..FaultConfig::default()
    };
    let r = run_row("reorder", cfg, Event::None);
    r.print("1 % of frames swapped with the next");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    // The controller takes a cycle's samples in any order; a TorqueCmd
    // swapped behind the next Sync reaches the ECU in the wrong cycle.
    assert_eq!(r.probe.e2e_crc + r.probe.e2e_counter, 0);
    assert!(r.rig.ecu_counts.rejected_counter > 0);
    r.assert_faulted_safely(is_rejected_rate_or_the_ecus_e2e_stop, 3000);
}

#[test]
fn babbling_node() {
    let r = run_row(
        "babble",
        FaultConfig::default(),
        Event::Babble {
            from: 3000,
            cycles: 100,
        },
    );
    r.print("a node floods id 0x001 for 0.2 s");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    // Nothing else gets through: the controller misses its samples and
    // faults; its commands cannot reach the ECU either, whose watchdog
    // brakes the arm (Fault CommandTimeout, latched).
    r.assert_faulted_safely(is_missing, 3);
    assert!(r.latency("ECU watchdog").is_some_and(|c| c <= 3), "{}", r.detections());
    assert_eq!(r.ecu_state.as_deref(), Some("Fault CommandTimeout"));
}

#[test]
fn ecu_restart() {
    let r = run_row(
        "ecu-restart",
        FaultConfig::default(),
        Event::EcuRestart { at: 3000, off: 25 },
    );
    r.print("the ECU restarts (off 50 ms)");
    r.assert_probe_agrees();
    r.assert_recording_complete();
    // The controller faults within the missing-frame limit (3 periods);
    // the ECU comes back latched (PowerUp), torque off, and the faulted
    // controller never resets it.
    r.assert_faulted_safely(is_missing, 3);
    assert_eq!(r.ecu_state.as_deref(), Some("Fault PowerUp"));
}

#[test]
fn controller_killed() {
    let r = run_row("killed", FaultConfig::default(), Event::ControllerKilled { at: 3000 });
    r.print("the controller is killed");
    // The ECU's watchdog: 3 periods without a command, a quick stop, then
    // Fault CommandTimeout with the torque off.
    assert!(r.latency("ECU watchdog").is_some_and(|c| c <= 3), "{}", r.detections());
    assert_eq!(r.ecu_state.as_deref(), Some("Fault CommandTimeout"));
    assert_eq!(r.ecu_torque, 0.0);
    // The files as the crash left them: readable up to where they end, the
    // MCAP without its summary, holding the cycles flushed before the kill.
    let (states, end, lines) = r.killed_files.unwrap();
    assert!(matches!(end, Some(ReadEnd::Truncated { .. })), "{end:?}");
    assert!(states > 0 && states <= 3000, "{states}");
    assert!(lines > 0);
}
