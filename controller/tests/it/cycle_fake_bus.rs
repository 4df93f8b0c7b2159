//! The period loop against a scripted fake ECU on a fake bus: what crosses
//! the bus each cycle, and how each fault is answered (zero torque, Disable,
//! a message naming the id).

use srx_controller::cycle::{self, CycleRecord, FrameDir, LoopConfig, Outcome, RecordSink, RunResult};
use srx_controller::safety::{Fault, SafetyLimits, State};
use srx_controller::wire::{self, Command, SensorId};
use srx_driver::frame::{Frame, Timestamp};
use srx_testkit::fake::{EcuScript, FakeBus, FakeEcu, FakeLaw, Readings};
use srx_testkit::frames;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// The fake ECU's sensors in cycle k: the arm creeping on joint 1 (below
/// the 0.05 rad/s the enable sequence allows), the spot seen.
fn sensors(k: u64) -> Readings {
    Readings {
        q: [0.1 + 2e-5 * k as f64, -0.2],
        qd: [0.01, 0.0],
        force: [1.0, -2.0],
        psd: Some(([0.5, -0.25], 60.0)),
    }
}

/// A fake bus to a fake ECU misbehaving as `script` says, keeping what the
/// controller sent.
fn fake(script: EcuScript) -> FakeBus {
    FakeBus::new(FakeEcu::new(sensors).with_script(script)).recording()
}

/// What the controller put on the bus, decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Tx {
    Sync(u32),
    Torque { counter: u8, enable: bool, tau: [f64; 2] },
    Cmd(u8),
}

fn transcript(sent: &[Frame]) -> Vec<Tx> {
    sent.iter()
        .map(|f| {
            if let Some(k) = frames::decode_sync(f) {
                Tx::Sync(k)
            } else if let Some((counter, enable, tau, crc_ok)) = frames::decode_torque_cmd(f) {
                assert!(crc_ok, "TorqueCmd with a bad CRC: {f:?}");
                Tx::Torque { counter, enable, tau }
            } else if let Some((cmd, _)) = frames::decode_controller_cmd(f) {
                Tx::Cmd(cmd)
            } else {
                panic!("unexpected frame from the controller: {f:?}")
            }
        })
        .collect()
}

#[derive(Default)]
struct VecSink {
    rx: usize,
    tx: usize,
    states: Vec<CycleRecord>,
    security: Vec<cycle::SecurityEvent>,
    finished: bool,
}

impl RecordSink for VecSink {
    fn frame(&mut self, dir: FrameDir, _t: Timestamp, _frame: &Frame) {
        match dir {
            FrameDir::Rx => self.rx += 1,
            FrameDir::Tx => self.tx += 1,
        }
    }
    fn state(&mut self, rec: &CycleRecord) {
        self.states.push(*rec);
    }
    fn finish(&mut self, _stats: &srx_controller::stats::RunStats, _outcome: &Outcome) {
        self.finished = true;
    }
    fn security(&mut self, event: &cycle::SecurityEvent) {
        self.security.push(*event);
    }
}

fn limits() -> SafetyLimits {
    SafetyLimits {
        ready_timeout_periods: 20,
        ..SafetyLimits::default()
    }
}

fn run_with(script: EcuScript, law: &mut FakeLaw, cfg: LoopConfig) -> (RunResult, Vec<Tx>, VecSink) {
    run_on(fake(script), law, cfg)
}

fn run_on(mut bus: FakeBus, law: &mut FakeLaw, cfg: LoopConfig) -> (RunResult, Vec<Tx>, VecSink) {
    let mut sink = VecSink::default();
    let stop = AtomicBool::new(false);
    let r = cycle::run(&mut bus, law, &mut sink, limits(), &cfg, &stop);
    (r, transcript(&bus.sent), sink)
}

/// Runs the loop against an ECU misbehaving as `misbehave` sets in its
/// script, the law asking for `tau`, for `cycles` periods; the run must end
/// in a fault, which is returned with the cycle it was raised in, the run and
/// the transcript.
fn run_to_fault(
    misbehave: impl FnOnce(&mut EcuScript),
    tau: [f64; 2],
    cycles: u64,
) -> (Fault, u64, RunResult, Vec<Tx>) {
    let mut script = EcuScript::default();
    misbehave(&mut script);
    let mut law = FakeLaw::new(tau).recording();
    let (r, tx, _) = run_with(script, &mut law, cfg(cycles));
    let Outcome::Faulted(f) = r.outcome else {
        panic!("expected a fault, got {:?}", r.outcome)
    };
    let fc = r.fault_cycle.unwrap();
    (f, fc, r, tx)
}

/// The test confirms enabling for the operator.
fn cfg(cycles: u64) -> LoopConfig {
    LoopConfig {
        cycles,
        confirmed: true,
        ..LoopConfig::new(500.0, 1.0)
    }
}

/// The TorqueCmd frames of the transcript, with the cycle of the Sync before each.
fn torques(tx: &[Tx]) -> Vec<(u32, u8, bool, [f64; 2])> {
    let mut k = None;
    let mut out = Vec::new();
    for t in tx {
        match *t {
            Tx::Sync(c) => k = Some(c),
            Tx::Torque { counter, enable, tau } => {
                out.push((k.expect("TorqueCmd before any Sync"), counter, enable, tau))
            }
            Tx::Cmd(_) => {}
        }
    }
    out
}

/// After a fault: the fault cycle's TorqueCmd is zero with Enable=Off, and
/// the fault's reaction (QuickStop, Disable or EmergencyStop) follows it;
/// nothing but that after the fault cycle's Sync.
fn assert_safe_stop(tx: &[Tx], fault_cycle: u64, f: &Fault) {
    let last_sync = tx.iter().rposition(|t| matches!(t, Tx::Sync(_))).unwrap();
    assert_eq!(tx[last_sync], Tx::Sync(fault_cycle as u32));
    let tail = &tx[last_sync + 1..];
    assert_eq!(
        tail,
        &[
            Tx::Torque {
                counter: (fault_cycle % 16) as u8,
                enable: false,
                tau: [0.0, 0.0]
            },
            Tx::Cmd(f.reaction().command() as u8)
        ],
        "after the fault {f:?}"
    );
}

#[test]
fn each_sync_is_answered_by_a_torque_cmd_with_its_counter_and_the_run_ends_disabled() {
    let mut law = FakeLaw::new([1.5, -0.75]).recording();
    let (r, tx, sink) = run_with(EcuScript::default(), &mut law, cfg(60));
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert!(r.reached_enabled);
    // Sync(k), TorqueCmd(k) for every k, in order.
    let t = torques(&tx);
    assert_eq!(t.len(), 60);
    for (i, &(k, counter, _, _)) in t.iter().enumerate() {
        assert_eq!(k as usize, i);
        assert_eq!(counter as u32, k % 16);
    }
    // Enable is sent once, after which (once the ECU reports Enabled) torque flows.
    let enables: Vec<_> = tx.iter().filter(|t| **t == Tx::Cmd(Command::Enable as u8)).collect();
    assert_eq!(enables.len(), 1);
    let first_on = t.iter().position(|x| x.2).expect("torque was applied");
    assert!(first_on <= 3, "enabled at cycle {first_on}");
    for &(_, _, en, tau) in &t[..first_on] {
        assert!(!en && tau == [0.0, 0.0]);
    }
    // The torque ramps in: the law's torque times n / 100 in the n-th
    // enabled cycle (ramp_s 0.2 s at 500 Hz), never a step to the full value.
    for (i, &(_, _, en, tau)) in t[first_on..].iter().enumerate() {
        assert!(en);
        let s = ((i + 1) as f64 / 100.0).min(1.0);
        // Within half a raw step of TorqueCmd.Tau (0.02 N m).
        let q = 0.5 * srx_driver::messages::TorqueCmd::TAU1.factor + 1e-9;
        assert!(
            (tau[0] - 1.5 * s).abs() < q && (tau[1] + 0.75 * s).abs() < q,
            "{i}: {tau:?}"
        );
    }
    assert_eq!(tx.last(), Some(&Tx::Cmd(Command::Disable as u8)));
    // The law ran every cycle on this cycle's values; the record has every cycle.
    assert_eq!(law.calls, 60);
    assert!(law.seen.iter().all(|i| i.fresh == [true; SensorId::COUNT]));
    assert!((law.seen[10].q[0] - (0.1 + 2e-4)).abs() < 1e-5);
    assert!((law.seen[10].t - 10.0 / 500.0).abs() < 1e-12);
    assert_eq!(law.seen[10].psd, Some([0.5, -0.25]));
    assert_eq!(sink.states.len(), 60);
    assert!(sink.finished);
    assert_eq!(sink.tx, tx.len());
    // Every frame received is recorded (the last cycle's status is left unread).
    assert_eq!(sink.rx as u64, r.stats.frames_rx);
    assert!(sink.rx >= 60 * 4 + 59, "{}", sink.rx);
    assert_eq!(r.stats.missed, 0);
    assert_eq!(r.stats.cycles, 60);
}

#[test]
fn ecu_that_stops_answering_faults_within_five_periods_with_zero_torque() {
    let (f, fc, _, tx) = run_to_fault(|s| s.silent_from = Some(30), [1.0, 1.0], 100);
    assert!(matches!(f, Fault::MissingFrames { .. }), "{f:?}");
    assert!((30..30 + 5).contains(&fc), "fault at cycle {fc}");
    assert_safe_stop(&tx, fc, &f);
    assert!(f.to_string().contains("JointState (0x080)"), "{f}");
}

#[test]
fn corrupted_stream_of_one_id_faults_and_names_the_id() {
    let (f, fc, r, tx) = run_to_fault(
        |s| s.corrupt = Some((SensorId::PsdCamera, |k| k >= 25)),
        [0.5, 0.5],
        100,
    );
    assert!((25..30).contains(&fc), "fault at cycle {fc}");
    assert!(f.to_string().contains("PsdCamera (0x0A0)"), "{f}");
    assert_safe_stop(&tx, fc, &f);
    assert!(r.stats.e2e[SensorId::PsdCamera.index()].crc >= 1);
}

#[test]
fn sporadic_e2e_errors_over_the_threshold_fault_as_e2e_errors() {
    let (f, fc, _, tx) = run_to_fault(
        |s| s.corrupt = Some((SensorId::ForceSensor, |k| k >= 10 && k % 2 == 0)),
        [0.5, 0.5],
        200,
    );
    let Fault::E2eErrors { id, .. } = f else {
        panic!("expected E2eErrors, got {f:?}")
    };
    assert_eq!(id, SensorId::ForceSensor);
    assert!(f.to_string().contains("ForceSensor (0x090)"), "{f}");
    assert_safe_stop(&tx, fc, &f);
}

#[test]
fn spoofed_torque_cmd_on_the_bus_faults() {
    let (f, fc, _, tx) = run_to_fault(|s| s.spoof_at = Some(40), [0.5, 0.5], 100);
    assert_eq!(
        f,
        Fault::ForeignMaster {
            id: wire::TORQUE_CMD_ID
        }
    );
    // The foreign frame arrives after cycle 40's frames: seen in cycle 40 or at the start of 41.
    assert!(fc == 40 || fc == 41, "fault at {fc}");
    assert_safe_stop(&tx, fc, &f);
    assert!(f.to_string().contains("another master"), "{f}");
}

#[test]
fn with_authentication_a_foreign_torque_cmd_is_a_security_event_and_the_run_completes() {
    // The ECU refuses a command without the key (RejectedAuth); the
    // controller records it and keeps running, sending signed commands.
    let key = srx_driver::secoc::Key::from_bytes([7; 16]);
    let script = EcuScript {
        spoof_at: Some(40),
        ..EcuScript::default()
    };
    let mut law = FakeLaw::new([0.5, 0.5]).recording();
    let (r, tx, sink) = run_with(
        script,
        &mut law,
        LoopConfig {
            auth: Some(key),
            ..cfg(100)
        },
    );
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert_eq!(r.stats.security_events, 1);
    assert_eq!(sink.security.len(), 1);
    let e = sink.security[0];
    assert_eq!((e.id, e.count), (wire::TORQUE_CMD_ID, 1));
    assert!(e.cycle == 40 || e.cycle == 41, "{e:?}");
    assert!(
        torques(&tx).len() == 100 && torques(&tx).iter().any(|t| t.2),
        "it kept driving"
    );
}

#[test]
fn ecu_fault_status_faults_and_names_the_code() {
    let (f, fc, _, tx) = run_to_fault(|s| s.ecu_fault_at = Some(20), [0.5, 0.5], 100);
    // The status follows cycle 20's sensor frames, so it is read in cycle 20
    // or drained at the start of cycle 21.
    assert!(fc == 20 || fc == 21, "fault at {fc}");
    assert!(f.to_string().contains("CommandTimeout"), "{f}");
    assert_safe_stop(&tx, fc, &f);
}

#[test]
fn bus_error_faults() {
    let mut law = FakeLaw::new([0.5, 0.5]).recording();
    let mut bus = fake(EcuScript::default());
    bus.bus_off_at = Some(15);
    let (r, tx, _) = run_on(bus, &mut law, cfg(100));
    let Outcome::Faulted(f) = r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!(matches!(f, Fault::Bus(_)), "{f:?}");
    assert_safe_stop(&tx, r.fault_cycle.unwrap(), &f);
}

#[test]
fn torque_over_limit_faults_and_is_never_sent() {
    let (f, fc, _, tx) = run_to_fault(|_| {}, [0.0, 50.0], 100);
    assert!(matches!(f, Fault::TorqueOverLimit { joint: 2, .. }), "{f:?}");
    assert!(torques(&tx).iter().all(|t| !t.2), "no enabled TorqueCmd went out");
    assert_safe_stop(&tx, fc, &f);
}

#[test]
fn ecu_that_never_gets_ready_faults_after_the_timeout() {
    let mut law = FakeLaw::new([0.5, 0.5]).recording();
    let script = EcuScript {
        never_ready: true,
        ..EcuScript::default()
    };
    let (r, tx, _) = run_with(script, &mut law, cfg(100));
    assert!(
        matches!(r.outcome, Outcome::Faulted(Fault::EcuNotReady { .. })),
        "{:?}",
        r.outcome
    );
    assert!(!tx.contains(&Tx::Cmd(Command::Enable as u8)));
}

#[test]
fn dry_run_sends_no_torque_cmd_but_runs_and_records_the_law() {
    let mut law = FakeLaw::new([1.0, 1.0]).recording();
    let c = LoopConfig {
        dry_run: true,
        ..cfg(50)
    };
    let (r, tx, sink) = run_with(EcuScript::default(), &mut law, c);
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(tx.iter().all(|t| matches!(t, Tx::Sync(_))), "{tx:?}");
    assert_eq!(tx.len(), 50);
    assert_eq!(law.calls, 50);
    assert_eq!(sink.states.len(), 50);
    assert!(sink.states[10].state == State::Enabled);
    assert_eq!(sink.states[10].output.tau, [1.0, 1.0]);
    assert_eq!(sink.states[10].tau_applied, None);
}

#[test]
fn stop_request_ends_the_run_and_disables() {
    let flag = Arc::new(AtomicBool::new(false));
    let mut law = FakeLaw::new([0.5, 0.5]).recording();
    law.stop_after = Some((20, flag.clone()));
    let mut bus = fake(EcuScript::default());
    let mut sink = VecSink::default();
    let r = cycle::run(&mut bus, &mut law, &mut sink, limits(), &cfg(1000), &flag);
    assert_eq!(r.outcome, Outcome::Stopped);
    assert_eq!(r.stats.cycles, 20);
    let tx = transcript(&bus.sent);
    assert_eq!(tx.last(), Some(&Tx::Cmd(Command::Disable as u8)));
}

#[test]
fn realtime_clock_runs_the_same_protocol() {
    let mut law = FakeLaw::new([0.5, 0.5]).recording();
    let c = LoopConfig {
        clock: cycle::ClockMode::Realtime,
        ..cfg(25)
    };
    let (r, tx, _) = run_with(EcuScript::default(), &mut law, c);
    assert_eq!(r.outcome, Outcome::Completed);
    // On a loaded machine whole periods may be skipped; every cycle run still
    // has its Sync and its TorqueCmd with the matching counter.
    let t = torques(&tx);
    assert_eq!(t.len() as u64, r.stats.cycles);
    assert_eq!(r.stats.cycles + r.stats.skipped_periods, 25);
    assert!(t.iter().all(|&(k, c, _, _)| c as u32 == k % 16));
    assert_eq!(r.stats.jitter.count(), r.stats.cycles - 1);
}

#[test]
fn a_realtime_loop_that_cannot_keep_up_faults_after_its_overrun_limit() {
    // From cycle 30 on the law takes 1.2 periods: every cycle overruns (and
    // the next boundary is skipped), while its sensor frames, collected until
    // 0.95 T after the boundary, still arrive in time.
    let mut law = FakeLaw::new([0.5, 0.5]);
    let period = cfg(1).period;
    law.slow = Some((30, period * 6 / 5));
    let c = LoopConfig {
        clock: cycle::ClockMode::Realtime,
        deadline_fraction: 0.95,
        max_consecutive_overruns: Some(3),
        ..cfg(200)
    };
    let (r, tx, _) = run_with(EcuScript::default(), &mut law, c);
    assert!(
        matches!(
            r.outcome,
            Outcome::Faulted(srx_controller::safety::Fault::Overruns { cycles: 3 })
        ),
        "{:?}, late {}, cycles {}, skipped {}, law calls {}",
        r.outcome,
        r.stats.late,
        r.stats.cycles,
        r.stats.skipped_periods,
        law.calls
    );
    let k = r.fault_cycle.expect("fault cycle");
    assert!((32..80).contains(&k), "faulted at cycle {k}");
    assert_safe_stop(&tx, k, &Fault::Overruns { cycles: 3 });
}

#[test]
fn recorder_sink_gets_every_frame_and_every_cycle() {
    use srx_controller::record::{Recorder, RecorderConfig, RecorderSink};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let mut rc = RecorderConfig::new(&dir);
    rc.lossless = true;
    let rec = Recorder::start(rc).unwrap();
    let mut sink = RecorderSink::new(rec.handle());
    let mut bus = fake(EcuScript::default());
    let mut law = FakeLaw::new([0.5, 0.5]).recording();
    let stop = AtomicBool::new(false);
    let r = cycle::run(&mut bus, &mut law, &mut sink, limits(), &cfg(1200), &stop);
    drop(sink);
    let summary = rec.finish().unwrap();
    assert_eq!(r.outcome, Outcome::Completed);
    assert_eq!(summary.states, 1200);
    assert_eq!(summary.frames, r.stats.frames_rx + r.stats.frames_tx);
    assert_eq!(summary.frames, bus.sent.len() as u64 + r.stats.frames_rx);
    assert_eq!(summary.candump_lines, summary.frames);
    assert_eq!(summary.dropped, 0);
    // Once a second of experiment time (2 at 500 Hz over 1200 cycles) and at the end.
    assert_eq!(summary.stats, 3);
}

/// The controller's commands in the transcript: (command, in the order sent).
fn commands(tx: &[Tx]) -> Vec<u8> {
    tx.iter()
        .filter_map(|t| match t {
            Tx::Cmd(c) => Some(*c),
            _ => None,
        })
        .collect()
}

#[test]
fn without_the_operators_confirmation_nothing_is_reset_or_enabled() {
    let mut law = FakeLaw::new([0.5, 0.5]);
    let script = EcuScript {
        latched: Some(8),
        ..EcuScript::default()
    };
    let c = LoopConfig {
        confirmed: false,
        ..cfg(300)
    };
    let (r, tx, _) = run_with(script, &mut law, c);
    assert_eq!(r.outcome, Outcome::Completed);
    assert!(!r.reached_enabled);
    assert_eq!(commands(&tx), Vec::<u8>::new(), "no ResetFaults, no Enable");
    assert!(torques(&tx).iter().all(|t| !t.2));
}

/// A law that, in cycle `wait_at`, waits for the operator: the loop cannot
/// run past it unconfirmed, whatever the threads' timing.
struct WaitingLaw<'a> {
    conf: &'a cycle::Confirmation,
    wait_at: u64,
}

impl srx_controller::cycle::ControlLaw for WaitingLaw<'_> {
    fn update(&mut self, inp: &srx_controller::cycle::CycleInputs) -> srx_controller::cycle::CycleOutput {
        if inp.cycle == self.wait_at {
            while !self.conf.confirmed() {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
        }
        srx_controller::cycle::CycleOutput {
            tau: [0.5, 0.5],
            ..Default::default()
        }
    }
}

#[test]
fn a_confirmation_given_during_the_run_starts_the_enable_sequence() {
    let conf = cycle::Confirmation::new();
    let mut bus = fake(EcuScript {
        latched: Some(8),
        ..EcuScript::default()
    });
    let stop = AtomicBool::new(false);
    let c = LoopConfig {
        confirmed: false,
        ..cfg(200)
    };
    let mut law = WaitingLaw {
        conf: &conf,
        wait_at: 50,
    };
    // The operator confirms from another thread after seeing the ECU's state.
    let r = std::thread::scope(|s| {
        s.spawn(|| {
            while conf.view().is_none_or(|v| v.ecu.is_none()) {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            let v = conf.view().unwrap();
            assert_eq!(v.ecu.map(|e| (e.state, e.fault_code)), Some((wire::EcuState::Fault, 8)));
            conf.confirm();
        });
        cycle::run_with(
            &mut bus,
            &mut law,
            &mut VecSink::default(),
            limits(),
            &c,
            &stop,
            Some(&conf),
        )
    });
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert!(r.reached_enabled);
    let tx = transcript(&bus.sent);
    assert_eq!(
        commands(&tx),
        vec![
            Command::ResetFaults as u8,
            Command::Enable as u8,
            Command::Disable as u8
        ]
    );
    assert_eq!(
        bus.ecu.commands[0],
        (3, 0, 8),
        "ResetFaults acknowledging PowerUp, Sequence 0"
    );
}

#[test]
fn the_power_up_latch_is_reset_with_the_confirmation_but_another_code_needs_ack_fault() {
    let mut law = FakeLaw::new([0.5, 0.5]);
    let (r, tx, _) = run_with(
        EcuScript {
            latched: Some(8),
            ..EcuScript::default()
        },
        &mut law,
        cfg(60),
    );
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert_eq!(commands(&tx)[..2], [Command::ResetFaults as u8, Command::Enable as u8]);
    // A CommandTimeout latched from an earlier run: a fault naming the code and the option.
    let latched = EcuScript {
        latched: Some(1),
        ..EcuScript::default()
    };
    let (r, tx, _) = run_with(latched, &mut law, cfg(60));
    let Outcome::Faulted(f) = r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!(f.to_string().contains("--ack-fault CommandTimeout"), "{f}");
    assert!(!commands(&tx).contains(&(Command::ResetFaults as u8)));
    assert!(!commands(&tx).contains(&(Command::Enable as u8)));
    // Acknowledged: reset and enabled.
    let c = LoopConfig {
        ack_fault: Some(1),
        ..cfg(60)
    };
    let mut bus = fake(latched);
    let (r, tx, _) = run_on(
        {
            bus.ecu.script = latched;
            bus
        },
        &mut law,
        c,
    );
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert_eq!(commands(&tx)[..2], [Command::ResetFaults as u8, Command::Enable as u8]);
}

/// Sensors of an arm that a person pushes at 0.3 rad/s on joint 2.
fn moving(k: u64) -> Readings {
    Readings {
        qd: [0.0, 0.3],
        ..sensors(k)
    }
}

/// Sensors of an arm somebody leans on with 149 N.
fn leaned_on(k: u64) -> Readings {
    Readings {
        force: [149.0, 0.0],
        ..sensors(k)
    }
}

#[test]
fn enabling_while_moving_or_with_a_bad_force_reading_is_refused() {
    /// The readings, the ECU's script, and what the fault must say.
    type Case = (fn(u64) -> Readings, EcuScript, &'static str);
    let cases: [Case; 5] = [
        (moving, EcuScript::default(), "joint 2 moves at 0.300 rad/s"),
        (
            sensors,
            EcuScript {
                not_at_rest: true,
                ..EcuScript::default()
            },
            "AtRest = 0",
        ),
        (leaned_on, EcuScript::default(), "|F| = 149.0 N"),
        (
            sensors,
            EcuScript {
                force_status: Some(srx_controller::wire::ForceStatus::Saturated),
                ..EcuScript::default()
            },
            "reports Status=Saturated",
        ),
        (
            sensors,
            EcuScript {
                force_status: Some(srx_controller::wire::ForceStatus::NotAvailable),
                ..EcuScript::default()
            },
            "reports Status=NotAvailable",
        ),
    ];
    for (readings, script, why) in cases {
        let mut bus = FakeBus::new(FakeEcu::new(readings).with_script(script)).recording();
        let mut law = FakeLaw::new([6.0, 3.0]);
        let stop = AtomicBool::new(false);
        let r = cycle::run(&mut bus, &mut law, &mut VecSink::default(), limits(), &cfg(100), &stop);
        let Outcome::Faulted(f) = r.outcome else {
            panic!("{why}: {:?}", r.outcome)
        };
        // A force sensor that is not Ok, or a force over the force limit, is
        // a fault of its own before any enabling; the rest hold the enable
        // back until the ready timeout.
        let sensor_fault = matches!(f, Fault::ForceLimit { .. } | Fault::ForceSensorFault { .. });
        assert!(matches!(f, Fault::EcuNotReady { .. }) || sensor_fault, "{why}: {f:?}");
        assert!(f.to_string().contains(why), "{why}: {f}");
        let tx = transcript(&bus.sent);
        assert!(!commands(&tx).contains(&(Command::Enable as u8)), "{why}: no Enable");
        assert!(torques(&tx).iter().all(|t| !t.2), "{why}: no torque");
    }
}

#[test]
fn commands_the_ecu_keeps_rejecting_while_enabled_are_a_fault_and_a_quick_stop() {
    // The fake ECU rejects every command from cycle 30 on and reports it in
    // an EcuStatus each cycle: five are tolerated (a lost command each), the
    // sixth within the window is the fault.
    let (f, fc, _, tx) = run_to_fault(|s| s.reject_from = Some(30), [0.5, 0.5], 100);
    assert_eq!(
        f,
        Fault::EcuRejectedRate {
            rejected: 6,
            window: 500,
            max: 5
        },
        "{f:?}"
    );
    assert!((35..37).contains(&fc), "fault at {fc}");
    assert_safe_stop(&tx, fc, &f);
    assert_eq!(f.reaction().command(), Command::QuickStop);
}

#[test]
fn a_torque_the_ecu_does_not_apply_is_a_fault_and_a_torque_off() {
    let (f, fc, _, tx) = run_to_fault(|s| s.echo_offset = Some((150, [0.0, 0.4])), [0.5, 0.5], 300);
    assert!(
        matches!(
            f,
            Fault::TorqueEcho {
                joint: 2,
                cycles: 3,
                ..
            }
        ),
        "{f:?}"
    );
    assert_eq!(fc, 152, "three mismatching cycles in a row");
    assert_safe_stop(&tx, fc, &f);
    assert_eq!(f.reaction().command(), Command::Disable);
}

#[test]
fn the_torque_ramps_in_without_a_step_after_enable() {
    let mut law = FakeLaw::new([6.0, 3.0]);
    let (r, tx, _) = run_with(EcuScript::default(), &mut law, cfg(200));
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    let t = torques(&tx);
    let mut prev = [0.0f64; 2];
    for &(k, _, _, tau) in &t {
        for j in 0..2 {
            assert!(
                (tau[j] - prev[j]).abs() <= 0.061,
                "cycle {k}: a step {prev:?} -> {tau:?}"
            );
        }
        prev = tau;
    }
    assert!((prev[0] - 6.0).abs() < 1e-9, "full torque once ramped in: {prev:?}");
}
