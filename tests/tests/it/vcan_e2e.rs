//! End to end on a real vcan0: `srx-sim-ecu` and `srx-controller` as separate
//! processes, with can-utils' `candump -L` capturing the bus as an independent
//! witness (started before the ECU, stopped after both). Each test boots one VM
//! running one scenario script of `tests/vm/scenarios/` and judges, on the host:
//!
//! - from the capture alone ([`srx_tests::capture`]): every cycle is Sync(k), the
//!   four sensor frames in order with AliveCounter = k mod 16, then TorqueCmd(k);
//!   every CRC right (by the driver and by the specification);
//! - against the controller's own recording (`--record`: `bus.log`, `run.mcap`,
//!   read back with the driver's readers): the same frames, id by id;
//! - the run's outcome: exit statuses, the controller's statistics, the ECU's
//!   EcuStatus counters as seen on the bus;
//! - faults on the real interface: a controller killed mid-run (the ECU's
//!   watchdog quick-stops the arm and says CommandTimeout) and the interface taken
//!   down under the controller (a fault with a clear message, a readable recording).
//!
//! The processes come from `SRX_BIN_DIR` (run-tests.sh builds release binaries and
//! sets it: the VM is software-emulated and a debug lockstep run is about 10 times
//! slower), else from this test binary's own profile dir (`target/debug`).
//!
//! Run with `bash tests/vm/run-tests.sh` (or, after `tests/vm/setup.sh` and
//! `cargo build --release -p srx-app`:
//! `SRX_BIN_DIR=target/release cargo test -p srx-tests --test it vcan_e2e:: -- --ignored --nocapture`).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

use srx_driver::frame::Frame;
use srx_driver::messages::{ControllerCmdCommand, EcuStatusFaultCode, EcuStatusState};
use srx_sim_ecu::SimConfig;
use srx_tests::capture::{
    Anomaly, CONTROLLER_CMD_ID, Capture, CaptureReport, ECU_STATUS_ID, SYNC_ID, TORQUE_CMD_ID, analyse, compare_frames,
    id_name,
};
use srx_tests::recording::Recording;
use srx_tests::states::{SetpointRegion, assert_setpoint_run, pair};
use srx_tests::vm::{VmOptions, bin_dir, run_on_vcan_with, workspace_root};

/// One VM at a time: the machine has 2 cores, and realtime runs are judged on
/// their statistics.
static VM: Mutex<()> = Mutex::new(());

/// The whole VM run of one scenario, boot included.
const TIMEOUT: Duration = Duration::from_secs(280);

/// The realtime test experiment (100 Hz, 3 s, tolerances for the emulated machine).
const REALTIME_TEST_EXPERIMENT: &str = "tests/data/e2e-realtime.toml";

/// A status frame reports a state change at once, and the ECU sends one every
/// 100 ms anyway: the fault's EcuStatus must follow the watchdog's deadline within
/// this much on top of the ECU's wake-up latency.
const STATUS_PERIOD_S: f64 = 0.1;

/// What one scenario left behind.
struct Run {
    name: String,
    out: PathBuf,
    experiment: PathBuf,
    ctl_rc: i32,
    ecu_rc: i32,
    ctl_stdout: String,
    ctl_stderr: String,
    capture: Capture,
    report: CaptureReport,
}

impl Run {
    /// Everything a failure message needs.
    fn context(&self) -> String {
        format!(
            "scenario {} (files in {}): controller exit {}, ECU exit {}\ncontroller stdout:\n{}\ncontroller stderr (tail):\n{}\ncapture: {}\n{}",
            self.name,
            self.out.display(),
            self.ctl_rc,
            self.ecu_rc,
            self.ctl_stdout,
            tail(&self.ctl_stderr, 12),
            self.report.summary(),
            self.report.describe(20)
        )
    }

    fn recording(&self) -> Recording {
        Recording::read(&self.out.join("rec"))
            .unwrap_or_else(|e| panic!("the controller's recording does not read: {e}\n{}", self.context()))
    }

    fn sim_config(&self) -> SimConfig {
        SimConfig::load(&self.experiment).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The controller's one line saying which fault stopped it.
    fn fault_line(&self) -> &str {
        self.ctl_stderr
            .lines()
            .find(|l| l.starts_with("srx-controller: fault at cycle"))
            .unwrap_or_else(|| panic!("no fault line\n{}", self.context()))
    }

    /// The number N of "run completed: N cycles", if the controller said it.
    fn completed_cycles(&self) -> Option<u64> {
        self.ctl_stdout
            .lines()
            .find_map(|l| l.strip_prefix("run completed: ")?.strip_suffix(" cycles")?.parse().ok())
    }

    /// A field of the controller's statistics line ("cycles N  frames rx N tx N  late N  missed N
    /// skipped periods N  records dropped N"): `stat("late")`, `stat("skipped periods")`.
    fn stat(&self, name: &str) -> u64 {
        let line = self
            .ctl_stdout
            .lines()
            .find(|l| l.starts_with("cycles "))
            .unwrap_or_else(|| panic!("no statistics line in the controller's stdout\n{}", self.context()));
        line.split("  ")
            .find_map(|field| {
                field
                    .strip_prefix(name)?
                    .strip_prefix(' ')?
                    .split(' ')
                    .next()?
                    .parse()
                    .ok()
            })
            .unwrap_or_else(|| panic!("no '{name} N' in {line:?}"))
    }
}

fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

fn rc(path: &Path) -> i32 {
    read(path).trim().parse().unwrap_or(-1)
}

/// A copy of the realtime test experiment that runs `secs` seconds (the fault
/// scenarios need time for the controller to start and arm under emulation
/// before the fault, and a run that is still going then).
fn realtime_experiment_lasting(secs: u32) -> PathBuf {
    let src = workspace_root().join(REALTIME_TEST_EXPERIMENT);
    let text = std::fs::read_to_string(&src).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    let line = "duration_s = 3.0 ";
    assert_eq!(text.matches(line).count(), 1, "{} has no '{line}'", src.display());
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("vcan_e2e");
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let path = dir.join(format!("e2e-realtime-{secs}s.toml"));
    std::fs::write(&path, text.replace(line, &format!("duration_s = {secs}.0 ")))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    path
}

/// A copy of a shipped experiment file for a lockstep run in the VM: the same
/// file with `[controller.cycle] lockstep_timeout_ms = 2000` (default 200). A
/// lockstep run's results do not depend on it unless it expires; under emulation
/// on a loaded machine an answer took more than 200 ms once in 12 500 cycles, a
/// missed cycle that says nothing about the protocol.
fn lockstep_copy(experiment: &str) -> PathBuf {
    let src = workspace_root().join(experiment);
    let text = std::fs::read_to_string(&src).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    assert!(
        !text.contains("[controller.cycle]"),
        "{} has its own [controller.cycle]: merge the timeout into it",
        src.display()
    );
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("vcan_e2e");
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let name = src
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let path = dir.join(format!("vm-{name}"));
    let extra = "\n# vcan_e2e (emulated VM): a longer wall-clock collect timeout, no change to the run\n\
                 [controller.cycle]\nlockstep_timeout_ms = 2000.0\n";
    std::fs::write(&path, format!("{text}{extra}")).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    path
}

/// Boots the VM and runs `tests/vm/scenarios/<script>` OUT EXPERIMENT ARGS...
/// (EXPERIMENT relative to the workspace root, or absolute).
fn scenario(name: &str, script: &str, experiment: impl AsRef<Path>, args: &[&str]) -> Run {
    let bin = bin_dir(&["srx-controller", "srx-sim-ecu"], &["srx-app"]);
    let root = workspace_root();
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("vcan_e2e").join(name);
    let script = root.join("tests/vm/scenarios").join(script);
    let experiment = root.join(experiment);
    let (out_s, script_s, exp_s) = (
        out.display().to_string(),
        script.display().to_string(),
        experiment.display().to_string(),
    );
    let mut cmd = vec!["bash", &script_s, &out_s, &exp_s];
    cmd.extend_from_slice(args);
    let opts = VmOptions::new(TIMEOUT)
        .out_dir(&out)
        .env("SRX_BIN_DIR", &bin.display().to_string())
        .env("NO_COLOR", "1")
        .env("RUST_LOG", "info");
    let guard = VM.lock().unwrap_or_else(|p| p.into_inner());
    let vm = run_on_vcan_with(&cmd, &opts).unwrap_or_else(|e| panic!("scenario {name}: {e}"));
    drop(guard);
    let steps = read(&out.join("steps.log"));
    eprintln!(
        "scenario {name}: VM wall time {:.1} s ({:?}, binaries from {})\n{steps}",
        vm.wall.as_secs_f64(),
        vm.mode,
        bin.display()
    );
    assert!(
        vm.success(),
        "scenario {name} could not carry out its steps (status {}): {}\nsteps:\n{steps}\nconsole tail:\n{}",
        vm.status,
        vm.stderr,
        tail(&vm.console, 15)
    );
    let capture = Capture::read(out.join("capture.log")).unwrap_or_else(|e| panic!("scenario {name}: {e}"));
    let report = analyse(&capture);
    Run {
        name: name.to_string(),
        ctl_rc: rc(&out.join("ctl.rc")),
        ecu_rc: rc(&out.join("ecu.rc")),
        ctl_stdout: read(&out.join("ctl.stdout")),
        ctl_stderr: read(&out.join("ctl.stderr")),
        out,
        experiment,
        capture,
        report,
    }
}

impl Run {
    /// What the controller reported it lost of what crossed the bus: the
    /// frames its socket's full receive queue dropped before the loop read
    /// them (SO_RXQ_OVFL, from its "recorded ..." line: "none dropped before
    /// reading" or "it dropped N before the controller read them") and the
    /// records its recorder dropped ("(N dropped)").
    fn reported_drops(&self) -> (u64, u64) {
        let line = self
            .ctl_stdout
            .lines()
            .find(|l| l.starts_with("recorded "))
            .unwrap_or_else(|| {
                panic!(
                    "no \"recorded ...\" line in the controller's stdout\n{}",
                    self.context()
                )
            });
        let receive = if line.contains("none dropped before reading") {
            0
        } else {
            line.split("it dropped ")
                .nth(1)
                .and_then(|r| r.split(' ').next())
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("the recorded line reports no receive drops: {line}"))
        };
        let recorder = line
            .split(" dropped) into ")
            .next()
            .and_then(|head| head.rsplit('(').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("the recorded line reports no recorder drops: {line}"));
        (receive, recorder)
    }
}

/// How the frames the controller received (every id it does not send) were
/// recorded, against the capture: each id's recording is a subsequence of
/// its captured frames, found in order from the recording's first frame.
#[derive(Debug, Default, PartialEq, Eq)]
struct Received {
    /// Captured frames between an id's first and last recorded ones.
    captured_in_span: u64,
    /// Frames recorded.
    recorded: u64,
    /// Recorded frames not found among the captured ones, in order.
    unmatched: u64,
    /// Captured frames after an id's last recorded one, per id (the ECU's
    /// status after the controller had gone, a last cycle's late sample).
    tail: Vec<(u32, u64)>,
}

fn received_frames(captured: &[&Frame], recorded: &[&Frame]) -> Received {
    let sent_by_controller = [SYNC_ID, TORQUE_CMD_ID, CONTROLLER_CMD_ID];
    let mut ids: Vec<u32> = recorded.iter().map(|f| f.id).collect();
    ids.sort_unstable();
    ids.dedup();
    let mut r = Received::default();
    for id in ids.into_iter().filter(|id| !sent_by_controller.contains(id)) {
        let cap: Vec<&&Frame> = captured.iter().filter(|f| f.id == id).collect();
        let rec: Vec<&&Frame> = recorded.iter().filter(|f| f.id == id).collect();
        let same = |a: &Frame, b: &Frame| a.data() == b.data() && a.kind == b.kind;
        // From the captured frame the recording starts with (the ECU's
        // status runs before the controller starts), match in order.
        let Some(start) = rec.first().and_then(|first| cap.iter().position(|c| same(c, first))) else {
            r.unmatched += rec.len() as u64;
            continue;
        };
        let mut at = start;
        let mut last = start;
        for f in &rec {
            match cap[at..].iter().position(|c| same(c, f)) {
                Some(i) => {
                    last = at + i;
                    at = last + 1;
                }
                None => r.unmatched += 1,
            }
        }
        r.recorded += rec.len() as u64;
        r.captured_in_span += (last + 1 - start) as u64;
        let tail = (cap.len() - (last + 1)) as u64;
        if tail > 0 {
            r.tail.push((id, tail));
        }
    }
    r
}

/// The recording's completeness claim, exact: of what the controller
/// received, every frame the kernel delivered is recorded, and the frames
/// missing from the recording inside its span are the drops it reported
/// (its socket's SO_RXQ_OVFL and its recorder's own): captured = recorded +
/// reported drops. Past its last recorded frame of an id the capture may go
/// on (`tail_max` frames per sensor id, any EcuStatus: the ECU outlives the
/// controller); a drop there is still a captured frame the recording lacks.
fn assert_capture_is_recording_plus_drops(run: &Run, rec: &Recording, tail_max: u64) -> String {
    let captured: Vec<&Frame> = run.capture.frames.iter().map(|c| &c.frame).collect();
    let recorded: Vec<&Frame> = rec.frames().collect();
    let r = received_frames(&captured, &recorded);
    let (receive_drops, recorder_drops) = run.reported_drops();
    let ctx = run.context();
    assert_eq!(r.unmatched, 0, "recorded frames the bus never carried: {r:?}\n{ctx}");
    let missing = r.captured_in_span - r.recorded;
    let tail: u64 = r.tail.iter().map(|(_, n)| n).sum();
    // Nothing is missing but the reported drops (a recorder's dropped record
    // may be a frame or a state: it bounds, not counts) ...
    assert!(
        missing <= receive_drops + recorder_drops,
        "{missing} received frames the kernel delivered are missing from the recording, \
         {receive_drops} reported dropped by the socket and {recorder_drops} records by the recorder: {r:?}\n{ctx}"
    );
    // ... and every drop the socket reported is a captured frame the
    // recording lacks: inside its span, or after its last frame of an id.
    assert!(
        receive_drops <= missing + tail,
        "{receive_drops} frames reported dropped, but the capture shows {missing} missing and {tail} after the end: {r:?}\n{ctx}"
    );
    if recorder_drops == 0 && tail == 0 {
        assert_eq!(
            r.captured_in_span,
            r.recorded + receive_drops,
            "received frames: captured = recorded + reported drops: {r:?}\n{ctx}"
        );
    }
    for &(id, n) in &r.tail {
        assert!(
            id == ECU_STATUS_ID || n <= tail_max,
            "{}: {n} captured frames after the controller's last recorded one: {r:?}\n{ctx}",
            id_name(id)
        );
    }
    format!(
        "received: captured {} = recorded {} + dropped {receive_drops} (socket) + {recorder_drops} (recorder); after the end {tail}",
        r.captured_in_span, r.recorded
    )
}

/// How the end of a recording may differ from the capture.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Tail {
    /// Lockstep: the controller waits for every frame of its last cycle.
    Exact,
    /// Realtime: a sample of the last cycle that arrives after the controller's
    /// last receive is on the bus but not in the recording (there is no next
    /// cycle to drain it); at most one frame per id.
    LastCycleMayBeMissing,
}

/// The capture and the recording hold the same frames, id by id; the capture may
/// have EcuStatus frames the ECU sent before the controller started (realtime: it
/// reports at 10 Hz from its start) and after it had gone, and the scenario's end
/// marker.
fn assert_capture_matches_recording(run: &Run, rec: &Recording, tail: Tail) -> String {
    let captured: Vec<_> = run.capture.frames.iter().map(|c| &c.frame).collect();
    let cmp = compare_frames(captured.iter().copied(), rec.frames());
    let mut lines = Vec::new();
    // What the controller received: captured = recorded + reported drops. A
    // frame its full socket queue dropped is a gap in its ids' recordings,
    // which the per-id comparison below then leaves to this claim.
    let tail_max = match tail {
        Tail::Exact => 0,
        Tail::LastCycleMayBeMissing => 1,
    };
    lines.push(assert_capture_is_recording_plus_drops(run, rec, tail_max));
    let (receive_drops, recorder_drops) = run.reported_drops();
    let dropped = receive_drops + recorder_drops > 0;
    let received = |id: u32| ![SYNC_ID, TORQUE_CMD_ID, CONTROLLER_CMD_ID].contains(&id);
    for c in &cmp {
        lines.push(c.to_string());
        if dropped && received(c.id) {
            continue;
        }
        if c.id == ECU_STATUS_ID {
            assert!(c.recorded_within_captured(), "EcuStatus: {c}\n{}", run.context());
        } else if srx_tests::capture::protocol_len(c.id).is_some() {
            let whole = c.same();
            let last_cycle_short = tail == Tail::LastCycleMayBeMissing
                && c.recorded_within_captured()
                && c.captured_before == 0
                && c.captured - c.recorded <= 1;
            assert!(whole || last_cycle_short, "{c}\n{}", run.context());
        } else {
            assert_eq!(c.recorded, 0, "the controller recorded a foreign id: {c}");
        }
    }
    lines.join("; ")
}

/// The recording reads, both of its files hold the same frames, one state per cycle.
fn assert_recording_consistent(run: &Run, rec: &Recording, cycles: u64) {
    assert!(
        rec.mcap_complete(),
        "run.mcap ended {:?}\n{}",
        rec.mcap_end,
        run.context()
    );
    assert_eq!(rec.mcap_frames.len(), rec.bus_log.len(), "run.mcap /can/raw vs bus.log");
    for (i, ((ta, a), (tb, b))) in rec.mcap_frames.iter().zip(&rec.bus_log).enumerate() {
        assert_eq!((a.id, a.data()), (b.id, b.data()), "frame {i} of run.mcap vs bus.log");
        assert_eq!(ta.0 / 1000, tb.0 / 1000, "time of frame {i}: run.mcap vs bus.log (us)");
    }
    assert_eq!(rec.states, cycles, "one /controller/state per cycle");
}

/// The acceptance of a lockstep run, as on the memory bus: it completes, every
/// cycle is whole, nothing is rejected or lost, the arm moves, and the witness and
/// the recording agree.
fn check_lockstep(run: &Run) {
    let cfg = run.sim_config();
    let n = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64;
    let ctx = run.context();
    assert_eq!(run.ctl_rc, 0, "controller exit status\n{ctx}");
    assert_eq!(run.completed_cycles(), Some(n), "\n{ctx}");
    assert_eq!(
        run.ecu_rc, 0,
        "ECU exit status (it gets SIGTERM after the controller)\n{ctx}"
    );
    for (field, want) in [("missed", 0), ("late", 0), ("skipped periods", 0)] {
        assert_eq!(run.stat(field), want, "controller statistics: {field}\n{ctx}");
    }

    // The witness, alone.
    let r = &run.report;
    assert_eq!(
        r.capture_dropped, 0,
        "candump lost frames: the witness is incomplete\n{ctx}"
    );
    assert!(r.anomalies.is_empty(), "the capture breaks the protocol:\n{ctx}");
    assert_eq!((r.first_cycle, r.last_cycle), (Some(0), Some(n - 1)), "\n{ctx}");
    assert_eq!((r.cycles, r.complete_cycles, r.skipped_cycles), (n, n, 0), "\n{ctx}");
    assert_eq!(r.count(TORQUE_CMD_ID), n);
    assert_eq!(r.foreign, 1, "only the scenario's end marker is foreign");
    let commands: Vec<_> = r.commands.iter().map(|c| c.1).collect();
    assert_eq!(
        commands,
        [
            ControllerCmdCommand::ResetFaults,
            ControllerCmdCommand::Enable,
            ControllerCmdCommand::Disable
        ],
        "ControllerCmd on the bus: the power-up latch reset, Enable, Disable at the end"
    );
    let last = r
        .statuses
        .last()
        .unwrap_or_else(|| panic!("no EcuStatus on the bus\n{ctx}"));
    assert_eq!(
        (last.rejected, last.command_timeouts),
        ([0; 4], 0),
        "the ECU rejected commands (crc, counter, limit, state) or timed out\n{ctx}"
    );
    assert!(
        r.statuses
            .iter()
            .all(|s| s.state != EcuStatusState::Fault || s.fault == EcuStatusFaultCode::PowerUp),
        "the ECU faulted (other than its power-up latch)\n{ctx}"
    );
    let enabled = r.torque_cmds.iter().filter(|t| t.enable).count() as u64;
    assert!(
        enabled + 5 >= n,
        "only {enabled} of {n} TorqueCmds had Enable=On\n{ctx}"
    );
    let (q0, q1) = (r.joints[0].q, r.joints[r.joints.len() - 1].q);
    let moved = (q1[0] - q0[0]).abs() + (q1[1] - q0[1]).abs();
    assert!(moved > 1e-3, "the arm did not move: {q0:?} -> {q1:?}");

    // The controller's own recording.
    let rec = run.recording();
    assert_recording_consistent(run, &rec, n);
    let stats = rec
        .loop_stats
        .unwrap_or_else(|| panic!("no loop statistics in run.mcap\n{ctx}"));
    assert_eq!(
        (stats.cycles, stats.missed, stats.late, stats.e2e_errors),
        (n, 0, 0, 0),
        "run.mcap statistics"
    );
    let cmp = assert_capture_matches_recording(run, &rec, Tail::Exact);
    eprintln!(
        "{}: {n} cycles checked; capture: {}; recording: {} frames; per id: {cmp}",
        run.name,
        r.summary(),
        rec.bus_log.len()
    );
}

/// No commanded torque above the controller's safety limit (the run would have
/// faulted) and some torque at all.
fn assert_torque_within_limits(run: &Run, states: &[serde_json::Value]) {
    let cfg = srx_controller::config::ControllerConfig::load(&run.experiment).unwrap_or_else(|e| panic!("{e}"));
    let limit = cfg.safety_limits().torque_max;
    let mut max = [0.0f64; 2];
    for st in states {
        let tau = pair(&st["tau"]);
        for j in 0..2 {
            max[j] = max[j].max(tau[j].abs());
        }
    }
    assert!(
        max[0] <= limit[0] && max[1] <= limit[1],
        "|tau| max {max:?}, limit {limit:?}"
    );
    assert!(max[0] + max[1] > 0.0, "no torque");
}

/// Runs experiments/`name`.toml in lockstep on vcan0 and makes the protocol
/// checks above; returns the run and the controller's state records.
fn lockstep_scenario(name: &str) -> (Run, Vec<serde_json::Value>) {
    let run = scenario(
        name,
        "run.sh",
        lockstep_copy(&format!("experiments/{name}.toml")),
        &["lockstep"],
    );
    check_lockstep(&run);
    let st = run.recording().state_json;
    assert_torque_within_limits(&run, &st);
    (run, st)
}

/// Experiment 1 (experiments/visual-tracking.toml, 30 s) in lockstep on vcan0:
/// the protocol checks above, and the numbers the memory-bus acceptance test
/// (tests/tests/it/acceptance.rs) asks of it, from the controller's run.mcap.
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn visual_tracking_lockstep_on_vcan0() {
    let (run, st) = lockstep_scenario("visual-tracking");
    // Experiment time k T (a state's "t" is the bus clock: wall time on SocketCAN).
    let period = run.sim_config().period_s();
    let t = |r: &serde_json::Value| r["cycle"].as_u64().unwrap_or(u64::MAX) as f64 * period;
    let first_robot = st
        .iter()
        .position(|r| r["region"] == "robot")
        .unwrap_or_else(|| panic!("the spot never entered the robot region"));
    let entry = t(&st[first_robot]);
    assert!(
        entry > 0.5,
        "robot region entered at {entry} s: the person needs a moment"
    );
    let err = |r: &serde_json::Value| {
        let e = pair(&r["e"]);
        (r["x_valid"] == true).then(|| e[0].hypot(e[1]))
    };
    let settled = st[first_robot..]
        .iter()
        .find(|r| err(r).is_some_and(|v| v < 0.05))
        .map(|r| t(r) - entry)
        .unwrap_or_else(|| panic!("|x - x_d| never fell below 0.05 V"));
    assert!(settled < 5.0, "|x - x_d| < 0.05 V only {settled} s after entry");
    let t_end = t(&st[st.len() - 1]);
    let last_10s: Vec<_> = st.iter().filter(|r| t(r) >= t_end - 10.0).collect();
    assert!(
        last_10s.iter().all(|r| r["x_valid"] == true && r["region"] == "robot"),
        "the spot left the view or the robot region in the last 10 s"
    );
    let rms = (last_10s.iter().filter_map(|r| err(r)).map(|v| v * v).sum::<f64>() / last_10s.len() as f64).sqrt();
    assert!(rms < 0.02, "RMS of |x - x_d| over the last 10 s: {rms} V");
    // Passive wherever the robot does not drive: out of the camera's view
    // ("no_view", where experiment 1 starts) and in the human region.
    let passive: Vec<_> = st
        .iter()
        .filter(|r| r["region"] == "human" || r["region"] == "no_view")
        .collect();
    assert!(
        !passive.is_empty(),
        "no cycle outside the robot region\n{}",
        run.context()
    );
    assert!(passive.iter().all(|r| pair(&r["region_error"]) == [0.0, 0.0]));
    eprintln!(
        "visual-tracking on vcan0: robot region at {entry:.3} s, settled {settled:.3} s later, \
         RMS |x - x_d| over the last 10 s {rms:.4} V"
    );
}

/// Experiment 2 (experiments/setpoint.toml, 25 s) in lockstep on vcan0: the
/// protocol checks above, and the numbers of the memory-bus acceptance test.
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn setpoint_lockstep_on_vcan0() {
    let (run, st) = lockstep_scenario("setpoint");
    let sp = assert_setpoint_run(&st, SetpointRegion::shipped());
    let target = run.sim_config().person.target_m;
    let x = pair(&st[st.len() - 1]["x"]);
    let err = (x[0] - target[0]).hypot(x[1] - target[1]);
    assert!(err < 0.002, "final |r - target| = {err} m");
    let to_rd = (x[0] + 0.4).hypot(x[1] - 0.2);
    assert!(to_rd < 0.002, "final |r - r_d| = {to_rd} m");
    eprintln!(
        "setpoint on vcan0: the robot alone got to {:.4} m of r_d, the person took over at cycle {}; \
         final |r - target| {:.2} mm, |r - r_d| {:.2} mm",
        sp.closest_m,
        sp.hand_on,
        err * 1e3,
        to_rd * 1e3
    );
}

/// A short realtime run: it completes; late and missed cycles are allowed (the VM
/// is emulated) but must be the ones the witness shows, and nothing else may be
/// wrong on the bus.
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn realtime_run_on_vcan0_completes() {
    let run = scenario("realtime", "run.sh", REALTIME_TEST_EXPERIMENT, &["realtime"]);
    let cfg = run.sim_config();
    let n = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64;
    let ctx = run.context();
    eprintln!("realtime statistics:\n{}", run.ctl_stdout);
    assert_eq!(run.ctl_rc, 0, "controller exit status\n{ctx}");
    let ran = run
        .completed_cycles()
        .unwrap_or_else(|| panic!("the run did not complete\n{ctx}"));
    let skipped = run.stat("skipped periods");
    assert_eq!(
        ran + skipped,
        n,
        "cycles run + skipped periods = the experiment's cycles\n{ctx}"
    );
    assert_eq!(run.ecu_rc, 0, "ECU exit status (it ends by itself in realtime)\n{ctx}");

    let r = &run.report;
    assert_eq!(r.capture_dropped, 0, "candump lost frames\n{ctx}");
    assert_eq!((r.cycles, r.skipped_cycles), (ran, skipped), "Syncs on the bus\n{ctx}");
    // Timing may put a cycle's sensor frames after its TorqueCmd (or after the next
    // Sync); nothing else may go wrong.
    let timing = |a: &Anomaly| matches!(a, Anomaly::MissingSensor { .. } | Anomaly::SensorAfterTorqueCmd { .. });
    let other: Vec<_> = r.anomalies.iter().filter(|a| !timing(a)).collect();
    assert!(other.is_empty(), "not timing: {other:?}\n{ctx}");
    let mut missed_cycles: Vec<u64> = r
        .anomalies
        .iter()
        .filter_map(|a| match a {
            Anomaly::MissingSensor { cycle, .. } => Some(*cycle),
            _ => None,
        })
        .collect();
    missed_cycles.dedup();
    // A cycle whose sensor frames the bus shows after its TorqueCmd was missed by
    // the controller (it sends TorqueCmd once it has all four, or at the deadline);
    // it may also miss frames that were on the bus in time but that it read late.
    assert!(
        missed_cycles.len() as u64 <= run.stat("missed"),
        "{} cycles on the bus have sensor frames after their TorqueCmd, the controller counted {} missed\n{ctx}",
        missed_cycles.len(),
        run.stat("missed")
    );
    assert_eq!(r.complete_cycles + missed_cycles.len() as u64, ran, "\n{ctx}");
    let last = r.statuses.last().unwrap_or_else(|| panic!("no EcuStatus\n{ctx}"));
    assert_eq!(
        (last.rejected[0], last.command_timeouts),
        (0, 0),
        "ECU: CRC rejections, timeouts\n{ctx}"
    );

    let rec = run.recording();
    assert_recording_consistent(&run, &rec, ran);
    let cmp = assert_capture_matches_recording(&run, &rec, Tail::LastCycleMayBeMissing);
    eprintln!(
        "realtime: {ran} cycles run, {skipped} skipped, {} missed ({} of them visible on the bus), {} late; \
         capture: {}; per id: {cmp}",
        run.stat("missed"),
        missed_cycles.len(),
        run.stat("late"),
        r.summary()
    );
}

/// The browser person over two processes: `srx-sim-ecu --clock lockstep
/// --person browser` serves the page, `srx-controller run --clock paced` runs
/// the experiment at wall-clock pace. It completes, and the page answered
/// `GET /setup` and `GET /state` while it ran (nobody pulls: completion, not
/// the person, is what this checks; the person is `tests/browser_person.rs`).
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn browser_person_over_two_processes_completes_and_serves_its_page() {
    let run = scenario("browser", "browser.sh", REALTIME_TEST_EXPERIMENT, &[]);
    let ctx = run.context();
    assert_eq!(run.ctl_rc, 0, "controller exit status\n{ctx}");
    assert!(run.completed_cycles().is_some(), "the run did not complete\n{ctx}");
    let body = |f: &str| {
        let text = read(&run.out.join(f));
        assert!(text.starts_with("HTTP/1.1 200"), "{f}: {}\n{ctx}", tail(&text, 5));
        let json = text.split("\r\n\r\n").nth(1).unwrap_or_default().to_string();
        serde_json::from_str::<serde_json::Value>(&json).unwrap_or_else(|e| panic!("{f}: {e}: {json}\n{ctx}"))
    };
    let setup = body("setup.http");
    assert_eq!(setup["type"], "setup");
    assert!(setup["l1"].as_f64().is_some_and(|l| l > 0.0), "{setup}");
    let state = body("state.http");
    assert_eq!(state["type"], "state");
    assert!(
        state["cycle"].as_u64().is_some_and(|c| c > 0),
        "the page saw the run: {state}"
    );
    assert_eq!(state["holder"], "none");
}

/// SIGKILL to the controller mid-run: after the last TorqueCmd on the bus the ECU
/// reports QuickStop / CommandTimeout within its watchdog (plus one status
/// period), brakes, and then reports Fault with TorqueActive Off and stays there.
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn killed_controller_makes_the_ecu_zero_torque_and_report_command_timeout() {
    let run = scenario(
        "kill-controller",
        "kill-controller.sh",
        realtime_experiment_lasting(6),
        &["1"],
    );
    let cfg = run.sim_config();
    let ctx = run.context();
    assert_eq!(run.ctl_rc, 137, "the controller dies of SIGKILL\n{ctx}");
    assert_eq!(run.ecu_rc, 0, "the ECU runs on to the end of the experiment\n{ctx}");
    let r = &run.report;
    assert_eq!(r.capture_dropped, 0, "candump lost frames\n{ctx}");
    assert!(
        !r.anomalies
            .iter()
            .any(|a| matches!(a, Anomaly::BadCrc { .. } | Anomaly::WrongLength { .. })),
        "\n{ctx}"
    );
    let last_cmd = r.torque_cmds.last().unwrap_or_else(|| panic!("no TorqueCmd\n{ctx}"));
    assert!(last_cmd.enable, "the controller was driving the arm when killed\n{ctx}");
    let before: Vec<_> = r.statuses.iter().filter(|s| s.t <= last_cmd.t).collect();
    assert!(
        before
            .iter()
            .any(|s| s.state == EcuStatusState::Enabled && s.torque_active),
        "the ECU applied torque before the kill\n{ctx}"
    );
    assert!(
        before
            .iter()
            .all(|s| s.state != EcuStatusState::Fault || s.fault == EcuStatusFaultCode::PowerUp),
        "the ECU faulted before the kill (other than its power-up latch)\n{ctx}"
    );
    let after: Vec<_> = r.statuses.iter().filter(|s| s.t > last_cmd.t).collect();
    let fault = after
        .iter()
        .find(|s| s.fault == EcuStatusFaultCode::CommandTimeout)
        .unwrap_or_else(|| panic!("no EcuStatus with CommandTimeout after the last TorqueCmd\n{ctx}"));
    // The watchdog starts the quick stop: the ECU brakes on its own encoders ...
    assert_eq!(
        (fault.state, fault.command_timeouts),
        (EcuStatusState::QuickStop, 1),
        "\n{ctx}"
    );
    // ... and ends it at rest, or after stop_max_s at the latest, latched in Fault.
    let latched = after
        .iter()
        .find(|s| s.state == EcuStatusState::Fault)
        .unwrap_or_else(|| panic!("no Fault after the quick stop\n{ctx}"));
    assert_eq!(
        (latched.fault, latched.torque_active),
        (EcuStatusFaultCode::CommandTimeout, false),
        "\n{ctx}"
    );
    let stop_s = (latched.t.0 - fault.t.0) as f64 * 1e-9;
    assert!(
        stop_s <= cfg.plant.stop_max_s + 0.01,
        "the quick stop took {stop_s} s, longer than stop_max_s\n{ctx}"
    );
    let latency = (fault.t.0 - last_cmd.t.0) as f64 * 1e-9;
    let watchdog = f64::from(cfg.plant.watchdog_periods) * cfg.period_s();
    eprintln!(
        "kill: last TorqueCmd (cycle {}, line {}) -> EcuStatus CommandTimeout (line {}) after {:.1} ms; \
         watchdog {} periods = {:.0} ms; {} statuses after it",
        last_cmd.cycle,
        last_cmd.line,
        fault.line,
        latency * 1e3,
        cfg.plant.watchdog_periods,
        watchdog * 1e3,
        after.len()
    );
    assert!(
        latency >= watchdog * 0.99,
        "the ECU gave up before its watchdog: {latency} s < {watchdog} s"
    );
    assert!(
        latency <= watchdog + STATUS_PERIOD_S,
        "the CommandTimeout EcuStatus came {:.1} ms after the last TorqueCmd (watchdog {:.0} ms + one status period)\n{ctx}",
        latency * 1e3,
        watchdog * 1e3
    );
    assert!(
        after
            .iter()
            .filter(|s| s.t >= latched.t)
            .all(|s| !s.torque_active && s.state == EcuStatusState::Fault),
        "after the quick stop every EcuStatus says Fault, TorqueActive Off\n{ctx}"
    );
    assert!(
        after.len() >= 5,
        "the ECU kept reporting at 10 Hz: {} statuses",
        after.len()
    );
    assert!(r.count(SYNC_ID) > 0);
}

/// The fault campaign's "ECU restarts" row on a real vcan0: SIGKILL to a
/// realtime srx-sim-ecu while the controller drives the arm, a new one 50 ms
/// later (a power cycle). The controller faults on what it sees first: the
/// missing samples, the missing EcuStatus, or the restarted ECU's power-up
/// latch (the test experiment tolerates 0.5 s of missing frames, for the
/// emulated machine's stalls, so which one comes first varies). It sends its
/// reaction with zero torque and never enables the restarted ECU, which stays
/// latched in Fault PowerUp with no torque.
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn restarted_ecu_faults_the_controller_and_stays_latched_without_torque() {
    let run = scenario(
        "restart-ecu",
        "restart-ecu.sh",
        realtime_experiment_lasting(6),
        &["1", "0.05"],
    );
    let ctx = run.context();
    assert_eq!(run.ecu_rc, 137, "the first ECU dies of SIGKILL\n{ctx}");
    assert_eq!(run.ctl_rc, 3, "the controller's fault exit status\n{ctx}");
    let fault_line = run.fault_line();
    assert!(
        [
            "sensor frames missing",
            "no EcuStatus (0x300) for",
            "fault code 8 (PowerUp)"
        ]
        .iter()
        .any(|cause| fault_line.contains(cause)),
        "the controller faults on the frames the dead ECU no longer sends or on the new one's latch: {fault_line}\n{ctx}"
    );
    let reaction = [
        ("(ControllerCmd Disable)", ControllerCmdCommand::Disable),
        ("(ControllerCmd QuickStop)", ControllerCmdCommand::QuickStop),
    ]
    .into_iter()
    .find(|(name, _)| fault_line.contains(name))
    .map(|(_, c)| c)
    .unwrap_or_else(|| panic!("the fault line names no Disable or QuickStop reaction: {fault_line}\n{ctx}"));
    let r = &run.report;
    assert_eq!(r.capture_dropped, 0, "candump lost frames\n{ctx}");
    let last_enabled = r
        .torque_cmds
        .iter()
        .rposition(|c| c.enable)
        .unwrap_or_else(|| panic!("the controller never drove the arm\n{ctx}"));
    let killed_at = r.torque_cmds[last_enabled].t;
    // From the fault on: every TorqueCmd zero with Enable off, no Enable or
    // ResetFaults, and the reaction (torque off) sent.
    assert!(
        r.torque_cmds[last_enabled + 1..]
            .iter()
            .all(|c| !c.enable && c.tau == [0.0, 0.0]),
        "a TorqueCmd after the fault was not zero and off\n{ctx}"
    );
    let after: Vec<_> = r
        .commands
        .iter()
        .filter(|(t, _)| *t > killed_at)
        .map(|(_, c)| *c)
        .collect();
    assert!(
        after.contains(&reaction),
        "the controller did not send its reaction {reaction:?} after the fault: {after:?}\n{ctx}"
    );
    assert!(
        !after
            .iter()
            .any(|c| matches!(c, ControllerCmdCommand::Enable | ControllerCmdCommand::ResetFaults)),
        "the controller tried to enable the restarted ECU: {after:?}\n{ctx}"
    );
    // The restarted ECU: latched in Fault PowerUp from its first status on,
    // never Enabled, never a torque.
    let restarted = r
        .statuses
        .iter()
        .position(|s| s.t > killed_at && s.fault == EcuStatusFaultCode::PowerUp)
        .unwrap_or_else(|| panic!("no EcuStatus of the restarted ECU (Fault PowerUp)\n{ctx}"));
    let latched = &r.statuses[restarted..];
    assert!(
        latched
            .iter()
            .all(|s| s.state == EcuStatusState::Fault && s.fault == EcuStatusFaultCode::PowerUp && !s.torque_active),
        "the restarted ECU left its power-up latch: {:?}\n{ctx}",
        latched
            .iter()
            .find(|s| s.state != EcuStatusState::Fault || s.torque_active)
    );
    assert!(
        latched.len() >= 5,
        "the restarted ECU reported for a second at 10 Hz: {} statuses\n{ctx}",
        latched.len()
    );
    let off_s = (r.statuses[restarted].t.0 - killed_at.0) as f64 * 1e-9;
    eprintln!(
        "restart-ecu: controller says: {fault_line}\n  last enabled TorqueCmd -> first status of the restarted ECU {:.0} ms; {} statuses latched; commands after: {after:?}",
        off_s * 1e3,
        latched.len()
    );
}

/// `ip link set vcan0 down` under a running controller: it faults with a message
/// naming the interface, its recording is complete and readable, and what it
/// recorded is what the bus carried up to then.
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn interface_down_faults_the_controller_and_keeps_its_recording() {
    let run = scenario(
        "iface-down",
        "iface-down.sh",
        realtime_experiment_lasting(6),
        &["realtime", "1"],
    );
    let ctx = run.context();
    assert_eq!(run.ctl_rc, 3, "the controller's fault exit status\n{ctx}");
    let fault_line = run.fault_line();
    assert!(
        run.ctl_stderr
            .contains("interface vcan0 is down: bring it up with 'ip link set up vcan0'"),
        "the log names the interface and the remedy\n{ctx}"
    );
    eprintln!(
        "iface-down: controller says: {fault_line}\n  ECU exit status {}",
        run.ecu_rc
    );
    let cycles = run.stat("cycles");
    let rec = run.recording();
    assert_recording_consistent(&run, &rec, cycles);
    // The bus carried what the controller recorded, except at the very end: frames
    // the socket took just before the interface went down (recorded as sent, never
    // on the bus) and frames the ECU sent that the controller no longer read.
    let captured: Vec<_> = run.capture.frames.iter().map(|c| &c.frame).collect();
    for c in compare_frames(captured.iter().copied(), rec.frames()) {
        if srx_tests::capture::protocol_len(c.id).is_none() {
            continue;
        }
        let captured_after = c.captured - c.captured_before;
        assert_eq!(
            c.common_prefix,
            captured_after.min(c.recorded),
            "{}: {c}\n{ctx}",
            id_name(c.id)
        );
        if c.id != ECU_STATUS_ID {
            assert_eq!(c.captured_before, 0, "{c}");
        }
        assert!(captured_after.abs_diff(c.recorded) <= 2, "{c}\n{ctx}");
        eprintln!("  {c}");
    }
    assert!(
        cycles > 10,
        "the run was under way when the interface went down: {cycles} cycles"
    );
}

/// How long the drive pairs' runs in the VM last (experiment time): enough
/// to enable, drive the arm and enter the human region, short enough for
/// the emulated VM. The full-length acceptance runs in process
/// (`app/tests/it/{odrive_backend,mit_experiments}.rs`).
const DRIVE_RUN_S: f64 = 4.0;

/// `experiments/<backend>/setpoint.toml` for the VM: [`DRIVE_RUN_S`] long,
/// with [`lockstep_copy`]'s longer collect timeout.
fn drive_experiment(backend: &str) -> PathBuf {
    let path = lockstep_copy(&format!("experiments/{backend}/setpoint.toml"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let line = "duration_s = 25.0 ";
    assert_eq!(text.matches(line).count(), 1, "{} has no '{line}'", path.display());
    let short = path.with_file_name(format!("vm-{backend}-setpoint-{DRIVE_RUN_S}s.toml"));
    std::fs::write(&short, text.replace(line, &format!("duration_s = {DRIVE_RUN_S} ")))
        .unwrap_or_else(|e| panic!("{}: {e}", short.display()));
    short
}

/// What both drive runs share: both processes ended cleanly, every cycle's
/// Sync and the force sensor's and PSD camera's frames are on the bus, the
/// controller completed every cycle without a miss, and its recording shows
/// the law driving the arm into the human region (the setpoint
/// experiment's "entered" criterion).
fn check_drive_run(run: &Run) -> u64 {
    let cfg = run.sim_config();
    let n = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64;
    let ctx = run.context();
    assert_eq!(run.ctl_rc, 0, "controller exit status\n{ctx}");
    assert_eq!(run.completed_cycles(), Some(n), "\n{ctx}");
    assert_eq!(run.ecu_rc, 0, "emulation exit status\n{ctx}");
    assert_eq!(run.stat("missed"), 0, "controller statistics\n{ctx}");
    assert_eq!(run.capture.dropped, 0, "candump lost frames\n{ctx}");
    let count = |id: u32| run.capture.frames.iter().filter(|f| f.frame.id == id).count() as u64;
    // Sync, ForceSensor 0x090, PsdCamera 0x0A0 (dbc/srx4ch.dbc).
    for (id, what) in [(SYNC_ID, "Sync"), (0x090, "ForceSensor"), (0x0A0, "PsdCamera")] {
        assert_eq!(count(id), n, "{what} frames on the bus\n{ctx}");
    }
    // No SRX-4CH command on a bus of drives.
    assert_eq!(
        count(TORQUE_CMD_ID) + count(CONTROLLER_CMD_ID) + count(ECU_STATUS_ID),
        0,
        "TorqueCmd, ControllerCmd or EcuStatus on a bus of drives\n{ctx}"
    );
    let st = run.recording().state_json;
    assert_eq!(st.len() as u64, n, "state records\n{ctx}");
    assert!(
        st.iter().any(|r| pair(&r["tau"]) != [0.0, 0.0]),
        "the law never commanded a torque\n{ctx}"
    );
    assert!(
        st.iter().any(|r| r["region"] == "human"),
        "the arm never entered the human region within {DRIVE_RUN_S} s\n{ctx}"
    );
    n
}

/// Two processes on vcan0: `srx-sim-ecu` emulating two ODrive S1 drives
/// (nodes 8 and 9, CANSimple 0.6) beside the sensor nodes, and `srx-controller
/// run` with `experiments/odrive/setpoint.toml`, lockstep. The capture shows
/// the enabling sequence, a Set_Input_Torque per drive per cycle (the
/// watchdog fed), the drives' cyclic messages at their rates, and the drives
/// left idle.
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn odrive_pair_over_two_processes_on_vcan0() {
    use srx_drives::odrive::{AxisState, ControlMode, InputMode, Message, decode, split_id};
    let run = scenario("odrive", "run.sh", drive_experiment("odrive"), &["lockstep"]);
    let n = check_drive_run(&run);
    let ctx = run.context();
    for node in [8u8, 9] {
        let msgs: Vec<Message> = run
            .capture
            .frames
            .iter()
            .filter(|f| split_id(f.frame.id).0 == node)
            .filter_map(|f| decode(&f.frame).ok().map(|(_, m)| m))
            .collect();
        let at = |want: &dyn Fn(&Message) -> bool| msgs.iter().position(want);
        let mode = at(&|m| {
            *m == Message::SetControllerMode {
                control: ControlMode::Torque,
                input: InputMode::Passthrough,
            }
        });
        let closed = at(&|m| *m == Message::SetAxisState(AxisState::ClosedLoopControl));
        let torque = at(&|m| matches!(m, Message::SetInputTorque(t) if *t != 0.0));
        assert!(
            matches!((mode, closed, torque), (Some(a), Some(b), Some(c)) if a < b && b < c),
            "node {node}: Set_Controller_Mode {mode:?}, CLOSED_LOOP {closed:?}, first torque {torque:?}\n{ctx}"
        );
        let of = |want: &dyn Fn(&Message) -> bool| msgs.iter().filter(|m| want(m)).count() as u64;
        // One per cycle, and Enable's zero before CLOSED_LOOP_CONTROL.
        assert_eq!(
            of(&|m| matches!(m, Message::SetInputTorque(_))),
            n + 1,
            "node {node}\n{ctx}"
        );
        // The drive's cyclic messages: every 2 ms (one per Sync) and every 100 ms.
        let encoder = of(&|m| matches!(m, Message::EncoderEstimates { .. }));
        assert!(
            encoder + 2 >= n,
            "node {node}: {encoder} Get_Encoder_Estimates in {n} cycles\n{ctx}"
        );
        let heartbeats = of(&|m| matches!(m, Message::Heartbeat(_)));
        let want = (DRIVE_RUN_S / 0.1) as u64;
        assert!(
            heartbeats + 1 >= want,
            "node {node}: {heartbeats} Heartbeats, {want} expected\n{ctx}"
        );
        // Armed during the run, idle at the end.
        assert!(
            msgs.iter()
                .any(|m| matches!(m, Message::Heartbeat(h) if h.axis_state == AxisState::ClosedLoopControl))
        );
        let last_state = msgs.iter().rev().find_map(|m| match m {
            Message::SetAxisState(s) => Some(*s),
            _ => None,
        });
        assert_eq!(last_state, Some(AxisState::Idle), "node {node}\n{ctx}");
    }
}

/// Two processes on vcan0: `srx-sim-ecu` emulating two CubeMars AK80-9 in MIT
/// mode (motor ids 1 and 2, replies on id 0) beside the sensor nodes, and
/// `srx-controller run` with `experiments/mit/setpoint.toml`, lockstep. The
/// capture shows enter motor mode, the law's torque with kp = kd = 0,
/// exactly one reply per frame to each motor, and exit motor mode at the end.
#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn mit_pair_over_two_processes_on_vcan0() {
    use srx_drives::mit::{AK80_9, MotorError, MotorFrame, Special, decode_command, decode_reply};
    let run = scenario("mit", "run.sh", drive_experiment("mit"), &["lockstep"]);
    let n = check_drive_run(&run);
    let ctx = run.context();
    let limits = AK80_9.limits;
    for motor in [1u8, 2] {
        let sent: Vec<&[u8]> = run
            .capture
            .frames
            .iter()
            .filter(|f| f.frame.id == u32::from(motor))
            .map(|f| f.frame.data())
            .collect();
        let replies: Vec<_> = run
            .capture
            .frames
            .iter()
            .filter(|f| f.frame.id == 0 && f.frame.data().first() == Some(&motor))
            .filter_map(|f| decode_reply(f.frame.data(), &limits).ok())
            .collect();
        assert_eq!(replies.len(), sent.len(), "motor {motor}: one reply per frame\n{ctx}");
        // A poll after each Sync and the torque command after the law.
        assert!(
            sent.len() as u64 >= 2 * (n - 5),
            "motor {motor}: {} frames in {n} cycles\n{ctx}",
            sent.len()
        );
        assert!(
            replies.iter().all(|r| r.error == Some(MotorError::NoFault)),
            "motor {motor}\n{ctx}"
        );
        let enter = sent.iter().position(|d| *d == Special::EnterMotorMode.data());
        let commands: Vec<_> = sent
            .iter()
            .filter_map(|d| match decode_command(d, &limits) {
                Ok(MotorFrame::Command(c)) => Some(c),
                _ => None,
            })
            .collect();
        assert!(enter.is_some(), "motor {motor}: no enter motor mode\n{ctx}");
        assert!(
            commands.iter().all(|c| c.kp == 0.0 && c.kd == 0.0),
            "motor {motor}: a command with gains while the law runs (no quick stop in this run)\n{ctx}"
        );
        assert!(
            commands.iter().any(|c| c.torque.abs() > 0.1),
            "motor {motor}: the law's torque never went out\n{ctx}"
        );
        assert_eq!(
            sent.last().copied(),
            Some(&Special::ExitMotorMode.data()[..]),
            "motor {motor}: the run ends with exit motor mode\n{ctx}"
        );
    }
}
