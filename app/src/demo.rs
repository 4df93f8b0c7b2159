//! The embedded demo: the paper's two experiments, each with the controller
//! and the simulated ECU in one process on a memory bus (lockstep clock), so
//! it needs no CAN hardware and no setup.
//!
//! This is the same code path as `srx-controller run`: the same period loop
//! ([`srx_controller::cycle`]), the same law, the same recorder; only the bus is
//! `mem:` and the arm is [`srx_sim_ecu::SimEcu`] on a thread of its own.
//!
//! For each experiment, `OUT/<name>/` receives `run.mcap`, `bus.log`
//! (candump -L), `summary.json` and the figures (`fig3_*` or `fig4_*`, PNG
//! and SVG). [`run_experiment`] is the entry point; [`Summary`] is what
//! `summary.json` holds. The recorder, the per-cycle analysis and the
//! summary and figures are one piece (`RunOutputs`) that the offline replay
//! ([`crate::replay`]) writes with too; the analysis and the summary
//! (`Analysis`) stand apart from the recorder, so that [`run_headless`] (the
//! sweep's run: the simulated ECU inside the bus, nothing recorded) computes
//! the same metrics the same way; [`run_on_bus`] is that run on a bus the
//! caller builds (the fault campaign's, with faults injected on the way).

use crate::plot;
use crate::sync_clocked::SyncClockedBus;
use crate::trace::{RunTrace, TraceSetup};
use serde::Serialize;
use srx_arm::model::{self, Kinematics, Theta, Vec2};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{ClockMode, CycleRecord, FrameDir, Outcome, RecordSink, RunResult};
use srx_controller::law::config::LawParams;
use srx_controller::law::friction::{self, FrictionParams, FrictionTheta};
use srx_controller::law::potential::PotentialGains;
use srx_controller::law::{ActiveRegion, Bounds, Scenario};
use srx_controller::paper_law::PaperLaw;
use srx_controller::record::scene::fov_on_table;
use srx_controller::record::sink::state_record;
use srx_controller::record::{Recorder, RecorderConfig, RecorderSink, Region, SceneConfig, StateRecord, epoch_now};
use srx_controller::runner::{self, RunSpec};
use srx_controller::safety::State;
use srx_controller::stats::RunStats;
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, BusError, ManualClock, SystemClock};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::messages::Sync;
use srx_sim_ecu::live::{ControlView, LiveHub, LiveRegion, LiveSafety};
use srx_sim_ecu::plant::Plant;
use srx_sim_ecu::{PhysicsClock, RunOptions, SimConfig, SimEcu};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// An experiment file built into the binary, so the demo runs from anywhere.
#[derive(Clone, Copy, Debug)]
pub struct BuiltinExperiment {
    /// Output folder name.
    pub name: &'static str,
    /// Where the text came from (for error messages).
    pub file: &'static str,
    /// The TOML text.
    pub text: &'static str,
}

/// The paper's two experiments, as shipped in `experiments/`.
pub const EXPERIMENTS: [BuiltinExperiment; 2] = [
    BuiltinExperiment {
        name: "visual-tracking",
        file: "experiments/visual-tracking.toml",
        text: include_str!("../../experiments/visual-tracking.toml"),
    },
    BuiltinExperiment {
        name: "setpoint",
        file: "experiments/setpoint.toml",
        text: include_str!("../../experiments/setpoint.toml"),
    },
];

/// Why a demo run failed.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The experiment file is not usable.
    #[error(transparent)]
    Config(#[from] srx_arm::experiment::ConfigError),
    /// The recorder could not start or finish.
    #[error(transparent)]
    Record(#[from] srx_controller::record::RecordError),
    /// The loop thread could not run.
    #[error(transparent)]
    Run(#[from] srx_controller::runner::RunError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// The simulated ECU failed.
    #[error("simulated ECU: {0}")]
    Sim(String),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file that could not be written.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The browser person's page could not be served.
    #[error(transparent)]
    Live(#[from] srx_sim_ecu::live::LiveError),
    /// Options that do not go together.
    #[error("{0}")]
    Options(String),
}

/// What `summary.json` holds for one experiment.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Experiment name.
    pub experiment: String,
    /// How the run ended ("completed", "stopped" or the fault's message).
    pub outcome: String,
    /// Experiment time of the switch the scenario is about \[s\]: entering the
    /// robot region (human-robot) or the human region (robot-human).
    pub region_entry_time_s: Option<f64>,
    /// The error at the end of the run: |x - x_d| in image space \[V\]
    /// (visual tracking) or |r - target| to the person's true target \[m\] (setpoint).
    pub final_error: Option<f64>,
    /// Setpoint: |r - r_d| at the end of the run, to the law's desired
    /// position r_d (Fig. 4(b)'s errors) rather than the person's target \[m\].
    pub final_error_to_r_d: Option<f64>,
    /// The unit of `final_error` and `rms_error_last_10s`.
    pub error_unit: &'static str,
    /// RMS of that error over the last 10 s of the run.
    pub rms_error_last_10s: Option<f64>,
    /// Visual tracking: seconds from region entry until |x - x_d| < 0.05 V.
    pub settle_time_s: Option<f64>,
    /// Largest |tau| applied, over both joints \[N m\].
    pub max_torque_nm: f64,
    /// Largest |tau| applied, per joint \[N m\].
    pub max_torque_per_joint_nm: [f64; 2],
    /// The controller's safety limit per joint (`controller.safety.torque_max_nm`):
    /// a larger command is a fault, never clamped \[N m\].
    pub torque_limit_nm: [f64; 2],
    /// Largest |f| the force sensor measured over the run: how hard the
    /// person had to push or pull \[N\].
    pub max_person_force_n: f64,
    /// Visual tracking: cycles in the last 10 s in which the PSD saw no spot
    /// (they have no tracking error, so `rms_error_last_10s` leaves them out).
    pub x_lost_last_10s: u64,
    /// Cycles in the human region (the law's region error is zero there by
    /// construction: R-H f <= 0, H-R f_h > 0 or no spot).
    pub human_region_cycles: u64,
    /// The largest |Delta eps| component in those cycles (exactly 0.0 when the
    /// law is the paper's; with an `entry_margin` c, up to k_x c^(N-1) |grad f|
    /// in the shell -c < f <= 0 and 0.0 beyond it).
    pub human_region_max_abs_region_error: f64,
    /// The same, leaving out the entry margin's shell -c < f <= 0 (R-H with
    /// `entry_margin`): exactly 0.0 wherever the law promises passivity.
    pub human_region_max_abs_region_error_beyond_margin: f64,
    /// What (16)-(17) promise, checked: in every cycle in which the arm was
    /// in the robot region, enabled with the law's own torque (not while the
    /// torque ramps in after Enable) and the measured force was below 1 N
    /// (the person absent, tau_e = 0), V (15) computed with the simulated
    /// plant's true theta plus the integral of s^T d over the period (d: the
    /// plant's friction and bias at the measured joint velocity) did not rise
    /// by more than `lyapunov_tolerance`: Vdot = -W - s^T d. What does exceed
    /// it is measurement noise: V is evaluated at the measured x, and in image
    /// space PSD noise (0.002 V) moves P and, through qdot_r = -alpha J^+
    /// Delta eps, s by up to ~0.02 per cycle where x_d is near a bound (the
    /// stiff side). So experiment 1 shows `false` with the shipped noise and
    /// `true` without it (a test holds that); experiment 2 (Cartesian x from
    /// the encoders) `true`.
    pub lyapunov_nonincreasing_in_robot_region: bool,
    /// The largest rise of V alone in one such cycle (d left out: friction
    /// may raise V by s^T d T).
    pub lyapunov_max_rise: f64,
    /// The largest rise of V + integral s^T d dt in one such cycle (what (17)
    /// says is <= 0).
    pub lyapunov_max_rise_with_d: f64,
    /// Cycles checked for the Lyapunov property.
    pub lyapunov_cycles_checked: u64,
    /// Of those, cycles in which V + integral s^T d dt rose by more than the
    /// tolerance (the flag above is `false` when any did).
    pub lyapunov_cycles_rising: u64,
    /// Of those, cycles in which V alone rose by more than the tolerance.
    pub lyapunov_cycles_rising_without_d: u64,
    /// The tolerance per cycle: V is sampled once a period from quantised
    /// encoders, so it wobbles by ~1e-4 even without noise or friction.
    pub lyapunov_tolerance: f64,
    /// The cycle in which the law asked for its largest torque, term by term
    /// (in a run that faulted on the torque limit: the cycle that did).
    pub peak_law_torque: Option<PeakTorque>,
    /// theta_hat at the end of the run.
    pub theta_hat_final: [f64; 3],
    /// The simulated plant's true theta (the arm's, not the controller's
    /// nominal estimate).
    pub theta_true: [f64; 3],
    /// |theta_hat_final - theta_true| (Euclidean), the estimate's error at the end.
    pub theta_error_final: f64,
    /// With friction adaptation: the estimate (b_1, b_2, c_1, c_2) at the end.
    pub theta_f_hat_final: Option<[f64; 4]>,
    /// With friction adaptation: the plant's true (b_1, b_2, c_1, c_2).
    pub theta_f_true: Option<[f64; 4]>,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose sensor frames were not all there by the deadline.
    pub late_cycles: u64,
    /// Cycles with a missing sensor frame.
    pub missed_cycles: u64,
    /// E2E errors over all sensor ids.
    pub e2e_errors: u64,
    /// Records the recorder dropped (0 in lockstep: it is lossless there).
    pub records_dropped: u64,
    /// Authenticated runs only (`--key`): command frames on the bus that the
    /// controller did not send (security events; the ECU refused them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub security_events: Option<u64>,
    /// Realtime runs only: how late the loop woke against its absolute
    /// deadlines (1 us resolution).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jitter_us: Option<Jitter>,
    /// Wall time of the run \[s\].
    pub wall_time_s: f64,
    /// Files written.
    pub files: Vec<String>,
}

/// Wake-up lateness of the realtime loop against its deadlines \[us\].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Jitter {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Wake-ups measured.
    pub samples: u64,
}

impl Jitter {
    /// From the loop's statistics; `None` where it measured none (lockstep).
    pub fn of(stats: &RunStats) -> Option<Jitter> {
        let h = &stats.jitter;
        (h.count() > 0).then(|| Jitter {
            p50: h.quantile_ns(0.5) as f64 * 1e-3,
            p99: h.quantile_ns(0.99) as f64 * 1e-3,
            max: h.max_ns() as f64 * 1e-3,
            samples: h.count(),
        })
    }
}

/// The demo's lockstep collect timeout (wall time per cycle) at the least.
const DEMO_LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(10);

/// Progress of a running experiment, for a progress bar.
#[derive(Debug, Default)]
pub struct Progress {
    /// Cycles done so far.
    pub cycles: AtomicU64,
}

/// How the demo runs an experiment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DemoOptions {
    /// Seed of the simulated sensors' noise.
    pub seed: u64,
    /// Lockstep (default: as fast as the bus allows, deterministic),
    /// realtime (wall-clock pace: the controller loop on absolute deadlines
    /// on its own thread, the simulated arm's physics following wall time on
    /// another), or paced (lockstep physics, one Sync per wall-clock period:
    /// wall-clock pace that a stalled machine pauses instead of faulting).
    pub clock: ClockMode,
    /// A real person from a browser, with the page served at this address,
    /// instead of the experiment's model person (realtime or paced).
    pub browser_person: Option<SocketAddr>,
    /// Serve the run live to Foxglove (WebSocket) on this address.
    pub live: Option<SocketAddr>,
    /// Authenticate TorqueCmd and ControllerCmd with this key, controller
    /// and simulated ECU alike (`demo --key FILE`).
    pub key: Option<srx_driver::secoc::Key>,
}

impl DemoOptions {
    /// Lockstep, the model person, noise seed `seed`.
    pub fn lockstep(seed: u64) -> Self {
        DemoOptions {
            seed,
            clock: ClockMode::Lockstep,
            browser_person: None,
            live: None,
            key: None,
        }
    }
}

/// Run one experiment: controller and simulated ECU on a memory bus in
/// lockstep, recording into `out` (created). `progress` is updated every cycle.
pub fn run_experiment(
    exp: &BuiltinExperiment,
    out: &Path,
    seed: u64,
    progress: Arc<Progress>,
) -> Result<Summary, DemoError> {
    run_experiment_with(exp, out, &DemoOptions::lockstep(seed), progress)
}

/// Run one experiment as `opts` says, recording into `out` (created).
/// `progress` is updated every cycle.
pub fn run_experiment_with(
    exp: &BuiltinExperiment,
    out: &Path,
    opts: &DemoOptions,
    progress: Arc<Progress>,
) -> Result<Summary, DemoError> {
    let file = Path::new(exp.file);
    let cfg = ControllerConfig::parse(exp.text, file)?;
    for w in &cfg.warnings {
        tracing::warn!("{w}");
    }
    let sim_cfg = SimConfig::parse(exp.text, file)?;
    run_parsed(exp.name, &cfg, &sim_cfg, out, opts, progress)
}

/// [`run_experiment_with`] on an experiment already parsed (and, for the
/// sweep, changed): `cfg` the controller's view of the file, `sim_cfg` the
/// simulated ECU's. `name` names the run in logs and the summary.
pub fn run_parsed(
    name: &str,
    cfg: &ControllerConfig,
    sim_cfg: &SimConfig,
    out: &Path,
    opts: &DemoOptions,
    progress: Arc<Progress>,
) -> Result<Summary, DemoError> {
    let law = cfg.law()?;
    let started = Instant::now();
    let realtime = opts.clock == ClockMode::Realtime;
    let wall_paced = opts.clock.paces();
    if opts.browser_person.is_some() && !wall_paced {
        return Err(DemoError::Options(
            "--person browser needs --clock realtime or --clock paced: a person moves in wall time".into(),
        ));
    }

    std::fs::create_dir_all(out).map_err(|source| DemoError::Io {
        path: out.to_path_buf(),
        source,
    })?;

    let period_ns = (cfg.period_s() * 1e9).round() as u64;
    let bus_name = format!("demo-{name}");
    // Lockstep and paced: frames are stamped with experiment time k T, set
    // when Sync(k) goes out. Realtime: with the system clock, as on a real bus.
    let (ctl_bus, mut sim_bus): (Box<dyn Bus>, MemEndpoint) = if realtime {
        let bus = MemBus::new(&bus_name, Arc::new(SystemClock));
        let ends = (Box::new(bus.endpoint()) as Box<dyn Bus>, bus.endpoint());
        drop(bus);
        ends
    } else {
        let clock = ManualClock::new(Timestamp(0));
        let bus = MemBus::new(&bus_name, Arc::new(clock.clone()));
        let ctl = SyncClockedBus::new(bus.endpoint(), clock, period_ns);
        let ends = (Box::new(ctl) as Box<dyn Bus>, bus.endpoint());
        drop(bus);
        ends
    };

    // The simulated arm, on its own thread; a real person's hand in place of
    // the model where the options ask for one.
    let stop = Arc::new(AtomicBool::new(false));
    let physics = if realtime {
        PhysicsClock::Realtime
    } else {
        PhysicsClock::Lockstep
    };
    let mut ecu = SimEcu::new(sim_cfg, opts.seed, physics);
    if let Some(k) = &opts.key {
        ecu = ecu.with_key(k);
    }
    let live = match opts.browser_person {
        Some(addr) => {
            let (hub, server) = srx_sim_ecu::live::browser_person(&mut ecu, sim_cfg, addr)?;
            tracing::info!(
                "{name}: the person's page is at http://{}/ (grab the end effector with the mouse)",
                server.addr()
            );
            Some((hub, server))
        }
        None => None,
    };
    let sim_hub = live.as_ref().map(|(h, _)| h.clone());
    let sim_stop = stop.clone();
    let sim = std::thread::Builder::new()
        .name("srx-sim-ecu".into())
        .spawn(move || {
            let opts = RunOptions {
                grace: Duration::from_millis(200),
                exit_at_end: true,
            };
            if wall_paced {
                // The arm's physics answers every Sync within the collect
                // window: one step below the loop, above everything else.
                for w in srx_controller::rt::setup_thread(Some(DEMO_FIFO_PRIORITY - 1), false).warnings {
                    tracing::warn!("simulated ECU thread: {w}");
                }
            }
            match srx_sim_ecu::run_with_live(&mut sim_bus, &mut ecu, &opts, &sim_stop, sim_hub.as_deref()) {
                // The controller's endpoint goes when its run ends: that ends ours too.
                Ok(_) | Err(BusError::Closed { .. }) => Ok(()),
                Err(e) => Err(e.to_string()),
            }
        })
        .map_err(|source| DemoError::Io {
            path: PathBuf::from("<thread>"),
            source,
        })?;

    // The recorder and the summary's analysis. Lockstep: lossless, a run may
    // go faster than the writer. Wall-clock pace: the loop never waits on it.
    // Lockstep and paced runs stamp experiment time k T: their logs are
    // stamped start + k T (wall clock); realtime ones carry the system clock.
    let epoch = if realtime { Timestamp(0) } else { epoch_now() };
    let (outputs, mut sink) = RunOutputs::start(
        cfg,
        law.params(),
        sim_cfg,
        out,
        "mem0",
        progress,
        !wall_paced,
        !realtime,
        RecordExtras {
            live: opts.live,
            epoch,
            frames_absolute: false,
        },
    )?;
    if let Some(addr) = outputs.recorder.live_addr() {
        tracing::info!("{name}: live in Foxglove at ws://{addr} (Open connection > Foxglove WebSocket)");
    }
    sink.live = live.as_ref().map(|(h, _)| h.clone());
    let mut spec = RunSpec::new(cfg, opts.clock, false);
    // The demo confirms enabling for the operator: its arm is the simulated
    // one in this process, started at rest with nobody touching it (the
    // browser person only takes hold once it runs).
    spec.loop_cfg.confirmed = true;
    spec.loop_cfg.auth = opts.key;
    if wall_paced {
        // SCHED_FIFO and mlockall where permitted (one warning where not).
        spec.realtime_priority = spec.realtime_priority.or(Some(DEMO_FIFO_PRIORITY));
        spec.lock_memory = true;
    }
    if !realtime {
        // In process the simulated ECU cannot vanish unnoticed (its thread's end
        // closes the bus), so a long collect timeout costs nothing, and it keeps
        // a heavily loaded machine (CI, parallel tests) from turning a starved
        // ECU thread into a missed cycle: the demo stays deterministic.
        spec.loop_cfg.lockstep_timeout = spec.loop_cfg.lockstep_timeout.max(DEMO_LOCKSTEP_TIMEOUT);
    }
    let handle = runner::spawn(
        spec,
        ctl_bus,
        Box::new(PaperLaw::new(law)),
        Box::new(sink),
        stop.clone(),
    )?;
    let result = handle.join()?;
    stop.store(true, Ordering::Release);
    let sim_result = sim
        .join()
        .map_err(|_| DemoError::Sim("the simulated ECU thread panicked".into()))?;
    drop(live);
    sim_result.map_err(DemoError::Sim)?;
    let mut outputs = outputs;
    outputs.analysis.authenticated = opts.key.is_some();
    outputs.finish(name, &result, started)
}

/// Run one experiment headless, for the sweep ([`crate::sweep`]): lockstep,
/// with the simulated ECU stepped on this thread inside the bus
/// (`InlineEcuBus`: no bus thread, no hand-over per cycle), nothing
/// recorded and no files written. The same loop, law and analysis as
/// [`run_parsed`], so the [`Summary`] is the demo's for the same `cfg`,
/// `sim_cfg` and noise `seed` (a test holds that); its `files` is empty and
/// `wall_time_s` this run's.
pub fn run_headless(name: &str, cfg: &ControllerConfig, sim_cfg: &SimConfig, seed: u64) -> Result<Summary, DemoError> {
    let started = Instant::now();
    let law = cfg.law()?;
    let period_ns = (cfg.period_s() * 1e9).round() as u64;
    let mut bus = InlineEcuBus::new(SimEcu::new(sim_cfg, seed, PhysicsClock::Lockstep), period_ns);
    let (analysis, mut sink) =
        Analysis::start(cfg, law.params(), sim_cfg, None, Arc::new(Progress::default()), true, 0);
    let mut spec = RunSpec::new(cfg, ClockMode::Lockstep, false);
    // As in the demo: the simulated arm starts at rest, nobody touching it.
    spec.loop_cfg.confirmed = true;
    spec.loop_cfg.lockstep_timeout = spec.loop_cfg.lockstep_timeout.max(DEMO_LOCKSTEP_TIMEOUT);
    let mut law = PaperLaw::new(law);
    let stop = AtomicBool::new(false);
    let result = srx_controller::cycle::run(&mut bus, &mut law, &mut sink, spec.limits, &spec.loop_cfg, &stop);
    Ok(analysis.summary(name, &result, started, 0, Vec::new()))
}

/// Run one experiment lockstep on a bus the caller built (the fault
/// campaign's, `tests/tests/it/fault_campaign.rs`: the simulated ECU inside it
/// and faults injected on the way), with the demo's loop, law and analysis,
/// so that the [`Summary`] (and the criteria of [`crate::acceptance`] on it)
/// are what the demo would report for the same frames. `tap` sees every
/// frame, cycle record and statistics record after the analysis (a
/// recorder, a probe); `adjust` may change the loop's settings (e.g.
/// `stop_on_fault`). Nothing is written here; `files` of the summary is empty.
pub fn run_on_bus(
    name: &str,
    cfg: &ControllerConfig,
    sim_cfg: &SimConfig,
    bus: &mut dyn Bus,
    tap: &mut dyn RecordSink,
    adjust: impl FnOnce(&mut srx_controller::cycle::LoopConfig),
) -> Result<(RunResult, Summary), DemoError> {
    let started = Instant::now();
    let law = cfg.law()?;
    let (analysis, sink) = Analysis::start(cfg, law.params(), sim_cfg, None, Arc::new(Progress::default()), true, 0);
    let mut spec = RunSpec::new(cfg, ClockMode::Lockstep, false);
    // As in the demo: the simulated arm starts at rest, nobody touching it.
    spec.loop_cfg.confirmed = true;
    spec.loop_cfg.lockstep_timeout = spec.loop_cfg.lockstep_timeout.max(DEMO_LOCKSTEP_TIMEOUT);
    adjust(&mut spec.loop_cfg);
    let mut law = PaperLaw::new(law);
    let stop = AtomicBool::new(false);
    let mut tee = Tee { first: sink, then: tap };
    let result = srx_controller::cycle::run(bus, &mut law, &mut tee, spec.limits, &spec.loop_cfg, &stop);
    let summary = analysis.summary(name, &result, started, tee.then.dropped(), Vec::new());
    Ok((result, summary))
}

/// Two sinks, one after the other: the analysis, then the caller's.
struct Tee<'a> {
    first: DemoSink,
    then: &'a mut dyn RecordSink,
}

impl RecordSink for Tee<'_> {
    fn frame(&mut self, dir: FrameDir, t: Timestamp, frame: &Frame) {
        self.first.frame(dir, t, frame);
        self.then.frame(dir, t, frame);
    }
    fn state(&mut self, rec: &CycleRecord) {
        self.first.state(rec);
        self.then.state(rec);
    }
    fn stats(&mut self, t: Timestamp, stats: &RunStats) {
        self.first.stats(t, stats);
        self.then.stats(t, stats);
    }
    fn security(&mut self, event: &srx_controller::cycle::SecurityEvent) {
        self.first.security(event);
        self.then.security(event);
    }
    fn finish(&mut self, stats: &RunStats, outcome: &Outcome) {
        self.first.finish(stats, outcome);
        self.then.finish(stats, outcome);
    }
    fn dropped(&self) -> u64 {
        self.then.dropped()
    }
}

/// The simulated ECU as the bus itself, for a lockstep run on one thread:
/// a frame sent is handled by the ECU at once ([`SimEcu::handle`], the
/// state machine the ECU thread of the demo runs) and its answers queue up
/// for the controller's receives, stamped like the demo's
/// [`SyncClockedBus`]: every frame of cycle k at experiment time k T. In
/// lockstep the ECU moves only with Sync, so this is the demo's exchange,
/// frame for frame, without the thread hand-over.
struct InlineEcuBus {
    ecu: SimEcu,
    /// The ECU's answers not yet received, oldest first (capacity for a
    /// cycle's frames, reserved once).
    queue: std::collections::VecDeque<TimedFrame>,
    now: Timestamp,
    period_ns: u64,
}

impl InlineEcuBus {
    fn new(ecu: SimEcu, period_ns: u64) -> Self {
        InlineEcuBus {
            ecu,
            queue: std::collections::VecDeque::with_capacity(64),
            now: Timestamp(0),
            period_ns,
        }
    }
}

impl Bus for InlineEcuBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if frame.id == Sync::ID
            && !frame.extended
            && let Ok(sync) = Sync::from_frame(frame)
        {
            self.now = Timestamp(sync.cycle_raw().saturating_mul(self.period_ns));
        }
        let now = self.now;
        let queue = &mut self.queue;
        self.ecu.handle(&TimedFrame { t: now, frame: *frame }, &mut |f| {
            queue.push_back(TimedFrame { t: now, frame: f })
        });
        Ok(())
    }
    fn recv(&mut self, _timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        // Everything the ECU will ever answer to what was sent is here already.
        Ok(self.queue.pop_front())
    }
    fn name(&self) -> &str {
        "inline"
    }
    fn now(&self) -> Timestamp {
        self.now
    }
}

/// What a run's recorder does besides the files: serve live, and the
/// wall-clock time of time 0 ([`RecorderConfig::epoch`]).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct RecordExtras {
    /// Serve live to Foxglove here.
    pub(crate) live: Option<SocketAddr>,
    /// Added to the records' times in the logs.
    pub(crate) epoch: Timestamp,
    /// The frames (and the loop's statistics) come stamped with wall-clock
    /// time already (the replay of a log: its own stamps), the states with
    /// k T: those stamps are taken back by `epoch` so that the recorder's
    /// adding it gives them back as they came, and the states are at
    /// epoch + k T.
    pub(crate) frames_absolute: bool,
}

/// SCHED_FIFO priority of the realtime demo's loop thread, unless the
/// experiment file sets `[controller.cycle] realtime_priority`.
const DEMO_FIFO_PRIORITY: i32 = 50;

/// What the demo and the replay write beside a run: the recorder (`run.mcap`,
/// `bus.log`, the trace for the figures), the analysis the summary needs
/// ([`Analysis`]), then the figures and `summary.json`.
pub(crate) struct RunOutputs {
    out: PathBuf,
    recorder: Recorder,
    analysis: Analysis,
    setup: TraceSetup,
}

impl RunOutputs {
    /// Start the recorder into `out` (created), logging frames on `iface`,
    /// and the loop's sink over it. `params`: the law's (scenario, x_d, region,
    /// L_d); `sim_cfg` gives the plant's true theta for the Lyapunov check and
    /// the person's target for the setpoint error. `lossless`: a recorder
    /// that blocks the loop rather than drop (lockstep runs only), else one
    /// that drops and counts; `experiment_time`: states stamped with k T,
    /// else with the bus clock's own stamps (realtime).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn start(
        cfg: &ControllerConfig,
        params: &LawParams,
        sim_cfg: &SimConfig,
        out: &Path,
        iface: &str,
        progress: Arc<Progress>,
        lossless: bool,
        experiment_time: bool,
        extras: RecordExtras,
    ) -> Result<(RunOutputs, DemoSink), DemoError> {
        let kin = cfg.controller.arm.kinematics();
        let setup = match params.scenario {
            Scenario::HumanRobot => TraceSetup::visual_tracking(kin, cfg.controller.camera),
            Scenario::RobotHuman => {
                let r_d = params.trajectory.at(0.0).x;
                let radius = match params.region.bounds {
                    Bounds::Relative { radius } => radius[0],
                    Bounds::Absolute { .. } => 0.1,
                };
                TraceSetup {
                    person_target: Some(sim_cfg.person.target_m),
                    ..TraceSetup::setpoint(kin, [r_d[0], r_d[1]], radius)
                }
            }
        };
        let arm = &sim_cfg.plant.arm;
        let theta0 = arm.theta();
        let setup = TraceSetup {
            theta_true: Some([theta0[0], theta0[1], theta0[2]]),
            payload: sim_cfg.plant.payload.map(|p| {
                let th = theta0 + p.theta_delta(arm.l1, arm.l2);
                (p.at_s, [th[0], th[1], th[2]])
            }),
            ..setup
        };
        let mut rcfg = RecorderConfig::new(out);
        rcfg.iface = iface.into();
        rcfg.lossless = lossless;
        rcfg.observer = Some(Box::new(RunTrace::new(setup)));
        let cam = &sim_cfg.camera;
        let lower = [cam.centre_v[0] - cam.fov_half_v[0], cam.centre_v[1] - cam.fov_half_v[1]];
        let upper = [cam.centre_v[0] + cam.fov_half_v[0], cam.centre_v[1] + cam.fov_half_v[1]];
        rcfg.scene = Some(SceneConfig::new(
            &cfg.controller.arm,
            &cfg.controller.camera,
            params,
            cfg.experiment.duration_s,
            Some(fov_on_table(&sim_cfg.camera.camera(), lower, upper)),
        ));
        rcfg.live = extras.live;
        rcfg.epoch = extras.epoch;
        let recorder = Recorder::start(rcfg)?;
        let frame_base = if extras.frames_absolute { extras.epoch.0 } else { 0 };
        let (analysis, sink) = Analysis::start(
            cfg,
            params,
            sim_cfg,
            Some(RecorderSink::new(recorder.handle())),
            progress,
            experiment_time,
            frame_base,
        );
        let outputs = RunOutputs {
            out: out.to_path_buf(),
            recorder,
            analysis,
            setup,
        };
        Ok((outputs, sink))
    }

    /// After the run: close the recorder, draw the figures, write
    /// `summary.json` and return it. `started`: when the run began (wall time).
    pub(crate) fn finish(self, name: &str, result: &RunResult, started: Instant) -> Result<Summary, DemoError> {
        let out = self.out.as_path();
        let mut recorded = self.recorder.finish()?;
        if let Some(l) = recorded.live {
            tracing::info!("{name}: live: {} messages sent, live_dropped {}", l.sent, l.dropped);
        }
        let scenario = self.analysis.scenario;
        let trace = RunTrace::take_from(&mut recorded).unwrap_or_else(|| RunTrace::new(self.setup));
        match scenario {
            Scenario::HumanRobot => plot::fig3(&trace, out)?,
            Scenario::RobotHuman => plot::fig4(&trace, out)?,
        }
        plot::theta(&trace, out)?;

        let mut files: Vec<String> = recorded.files.iter().map(|p| p.display().to_string()).collect();
        let summary_path = out.join("summary.json");
        files.push(summary_path.display().to_string());
        let prefix = if scenario == Scenario::HumanRobot {
            "fig3"
        } else {
            "fig4"
        };
        if let Ok(dir) = std::fs::read_dir(out) {
            let mut figs: Vec<String> = dir
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with(prefix))
                })
                .map(|p| p.display().to_string())
                .collect();
            figs.sort();
            files.extend(figs);
        }
        let summary = self.analysis.summary(name, result, started, recorded.dropped, files);
        let json = serde_json::to_string_pretty(&summary).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        std::fs::write(&summary_path, json + "\n").map_err(|source| DemoError::Io {
            path: summary_path,
            source,
        })?;
        Ok(summary)
    }
}

/// What the loop's sink hands over at the end of a run: the Lyapunov check,
/// the counts, and the series the acceptance metrics are computed from.
type Analysed = (LyapunovCheck, SinkCounts, MetricSeries);

/// The analysis behind [`Summary`], apart from any recording: the sink
/// ([`DemoSink`]) checks (16)-(17), counts torques and forces and keeps the
/// few numbers per cycle the metrics need; [`Analysis::summary`] turns what
/// it saw into the summary. The demo runs it under its recorder, the sweep
/// ([`crate::sweep`]) without one.
pub(crate) struct Analysis {
    result: Arc<Mutex<Option<Analysed>>>,
    scenario: Scenario,
    person_target: [f64; 2],
    torque_limit: [f64; 2],
    /// The run authenticated its commands (the summary then counts security events).
    pub(crate) authenticated: bool,
}

impl Analysis {
    /// The analysis of a run of `cfg` (its law's `params`) against the plant
    /// of `sim_cfg`, and the loop's sink that feeds it, passing every frame
    /// and state on to `recorder` (`None`: nothing recorded). `restamp`:
    /// states at experiment time k T; `frame_base` is taken off every
    /// frame's stamp (see [`RecordExtras::frames_absolute`]).
    pub(crate) fn start(
        cfg: &ControllerConfig,
        params: &LawParams,
        sim_cfg: &SimConfig,
        recorder: Option<RecorderSink>,
        progress: Arc<Progress>,
        restamp: bool,
        frame_base: u64,
    ) -> (Analysis, DemoSink) {
        let kin = cfg.controller.arm.kinematics();
        let result = Arc::new(Mutex::new(None));
        let cycles = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as usize;
        let sink = DemoSink {
            inner: recorder,
            progress,
            lyapunov: LyapunovCheck::new(
                sim_cfg.plant.arm.theta(),
                [1.0 / params.l_d[0], 1.0 / params.l_d[1], 1.0 / params.l_d[2]],
                Some(Plant::new(&sim_cfg.plant, cfg.period_s())),
                params.friction,
                cfg.period_s(),
            ),
            counts: SinkCounts::default(),
            series: MetricSeries::with_capacity(cycles + 1),
            kin,
            entry_margin: match params.gains {
                PotentialGains::RobotHuman { margin, .. } => margin,
                PotentialGains::HumanRobot { .. } => 0.0,
            },
            period_ns: (cfg.period_s() * 1e9).round() as u64,
            restamp,
            frame_base,
            live: None,
            result: result.clone(),
        };
        let analysis = Analysis {
            result,
            scenario: params.scenario,
            person_target: sim_cfg.person.target_m,
            torque_limit: cfg.controller.safety.torque_max_nm,
            authenticated: false,
        };
        (analysis, sink)
    }

    /// The summary of the finished run `result` (the sink has seen its
    /// end): `started` when it began (wall time), `dropped` the records the
    /// recorder dropped, `files` those written.
    pub(crate) fn summary(
        &self,
        name: &str,
        result: &RunResult,
        started: Instant,
        dropped: u64,
        files: Vec<String>,
    ) -> Summary {
        let (lyap, counts, series) = self.result.lock().ok().and_then(|mut g| g.take()).unwrap_or_else(|| {
            (
                LyapunovCheck::new(Theta::zeros(), [0.0; 3], None, None, 0.0),
                SinkCounts::default(),
                MetricSeries::with_capacity(0),
            )
        });
        let metrics = match self.scenario {
            Scenario::HumanRobot => tracking_metrics(&series),
            Scenario::RobotHuman => setpoint_metrics(&series, self.person_target),
        };
        Summary {
            experiment: name.to_string(),
            outcome: outcome_name(&result.outcome),
            region_entry_time_s: metrics.entry_time,
            final_error: metrics.final_error,
            final_error_to_r_d: metrics.goal_error,
            error_unit: metrics.unit,
            rms_error_last_10s: metrics.rms_last_10s,
            settle_time_s: metrics.settle_time,
            max_torque_nm: counts.max_torque[0].max(counts.max_torque[1]),
            max_torque_per_joint_nm: counts.max_torque,
            torque_limit_nm: self.torque_limit,
            max_person_force_n: counts.max_force,
            x_lost_last_10s: metrics.x_lost_last_10s,
            human_region_cycles: counts.human_cycles,
            human_region_max_abs_region_error: counts.human_max_eps,
            human_region_max_abs_region_error_beyond_margin: counts.human_max_eps_beyond_margin,
            lyapunov_nonincreasing_in_robot_region: lyap.checked > 0 && lyap.rising == 0,
            lyapunov_max_rise: lyap.max_rise,
            lyapunov_max_rise_with_d: lyap.max_rise_with_d,
            lyapunov_cycles_checked: lyap.checked,
            lyapunov_cycles_rising: lyap.rising,
            lyapunov_cycles_rising_without_d: lyap.rising_without_d,
            lyapunov_tolerance: lyap.tolerance,
            peak_law_torque: counts.peak,
            theta_hat_final: lyap.last_theta_hat,
            theta_true: [lyap.theta[0], lyap.theta[1], lyap.theta[2]],
            theta_error_final: (0..3)
                .map(|i| (lyap.last_theta_hat[i] - lyap.theta[i]).powi(2))
                .sum::<f64>()
                .sqrt(),
            theta_f_hat_final: lyap.friction.map(|_| lyap.last_theta_f_hat),
            theta_f_true: lyap
                .friction
                .and(lyap.true_friction())
                .map(|t| [t[0], t[1], t[2], t[3]]),
            cycles: result.stats.cycles,
            late_cycles: result.stats.late,
            missed_cycles: result.stats.missed,
            e2e_errors: e2e_total(&result.stats),
            records_dropped: dropped,
            security_events: self.authenticated.then_some(result.stats.security_events),
            jitter_us: Jitter::of(&result.stats),
            wall_time_s: started.elapsed().as_secs_f64(),
            files,
        }
    }
}

/// How a run ended, as the summary names it: "completed", "stopped" or "fault: ...".
pub fn outcome_name(outcome: &Outcome) -> String {
    match outcome {
        Outcome::Completed => "completed".into(),
        Outcome::Stopped => "stopped".into(),
        Outcome::Faulted(f) => format!("fault: {f}"),
    }
}

fn e2e_total(s: &RunStats) -> u64 {
    s.e2e.iter().map(|e| e.total()).sum()
}

/// Checks (16)-(17) on the running system while the arm is in the robot
/// region, driven by the law's own torque, and nobody pushes (tau_e = 0).
///
/// There (17) reads Vdot = -W - s^T d: V (15), computed with the true theta,
/// may rise by what the unmodelled torque d (friction and bias) puts in, but
/// V + integral of s^T d must not rise. The check keeps both: the rise of V
/// alone (what a reader who leaves d out would test) and the rise of
/// V + integral s^T d dt (the theorem's statement), with d taken from the
/// simulated plant's own friction model at the measured joint velocity and
/// integrated by the trapezoid rule over each period.
#[derive(Clone, Debug)]
pub(crate) struct LyapunovCheck {
    theta: Theta,
    l_d_inv: [f64; 3],
    /// The plant whose d(qd) (3) the check integrates; `None`: d = 0.
    plant: Option<Plant>,
    /// With friction adaptation: the law's friction parameters. V gets the
    /// term 1/2 Dtheta_f^T L_f^-1 Dtheta_f and d becomes d - Y_f(qdot_r) theta_f,
    /// theta_f the plant's true friction (controller/src/law/friction.rs).
    friction: Option<FrictionParams>,
    /// theta_hat and theta_f_hat at the last cycle seen.
    last_theta_hat: [f64; 3],
    last_theta_f_hat: [f64; 4],
    /// (V, s^T d) at the previous checked cycle.
    prev: Option<(f64, f64)>,
    /// The period T [s].
    period_s: f64,
    max_rise: f64,
    max_rise_with_d: f64,
    checked: u64,
    rising: u64,
    rising_without_d: u64,
    tolerance: f64,
}

/// Force below which the person counts as absent [N] (sensor noise is about
/// 0.05 N rms plus a 0.1 N bias).
const PERSON_ABSENT_N: f64 = 1.0;

impl LyapunovCheck {
    fn new(
        theta: Theta,
        l_d_inv: [f64; 3],
        plant: Option<Plant>,
        friction: Option<FrictionParams>,
        period_s: f64,
    ) -> Self {
        LyapunovCheck {
            theta,
            l_d_inv,
            plant,
            friction,
            last_theta_hat: [0.0; 3],
            last_theta_f_hat: [0.0; 4],
            prev: None,
            period_s,
            max_rise: 0.0,
            max_rise_with_d: 0.0,
            checked: 0,
            rising: 0,
            rising_without_d: 0,
            // V is sampled once a period from quantised encoders, so it
            // wobbles by ~1e-4 with d accounted for; friction's s^T d alone
            // raises V by up to ~1.1e-3 in a cycle of experiment 2.
            tolerance: 1.5e-3,
        }
    }

    /// The plant's true (b_1, b_2, c_1, c_2), when there is a plant.
    fn true_friction(&self) -> Option<FrictionTheta> {
        self.plant.as_ref().map(|p| FrictionTheta::from(p.friction()))
    }

    fn observe(&mut self, rec: &CycleRecord) {
        let d = &rec.output.diag;
        let i = &rec.inputs;
        if rec.output.tau.iter().all(|v| v.is_finite()) {
            self.last_theta_hat = d.theta_hat;
            self.last_theta_f_hat = d.theta_f_hat;
        }
        // The true theta now (a payload picked up changes it; V jumps then,
        // which is no rise of the closed loop's: start the comparison anew).
        let theta = self.plant.as_ref().map_or(self.theta, |p| p.theta_at(rec.t));
        if theta != self.theta {
            self.theta = theta;
            self.prev = None;
        }
        let person = (i.force[0].powi(2) + i.force[1].powi(2)).sqrt();
        // (16) holds for the law's own torque: not while it ramps in after Enable.
        let active = d.region == ActiveRegion::Robot
            && rec.tau_applied == Some(rec.output.tau)
            && person < PERSON_ABSENT_N
            && d.lyapunov.is_finite();
        if !active {
            self.prev = None;
            return;
        }
        // d.lyapunov = 1/2 s^T M(theta_hat) s + P; swap in the true M and add
        // the parameter term of (15).
        let q = Vec2::new(i.q[0], i.q[1]);
        let s = Vec2::new(d.s[0], d.s[1]);
        let th_hat = Theta::new(d.theta_hat[0], d.theta_hat[1], d.theta_hat[2]);
        let kin = |th: &Theta| 0.5 * s.dot(&(model::inertia(th, &q) * s));
        let dth = self.theta - th_hat;
        let mut param: f64 = (0..3).map(|j| 0.5 * dth[j] * dth[j] * self.l_d_inv[j]).sum();
        let mut dist = match &self.plant {
            Some(p) => p.disturbance(&Vec2::new(i.qd[0], i.qd[1])),
            None => Vec2::zeros(),
        };
        if let (Some(fp), Some(theta_f)) = (&self.friction, self.true_friction()) {
            let th_f_hat = FrictionTheta::from_column_slice(&d.theta_f_hat);
            param += friction::parameter_term(&theta_f, &th_f_hat, &fp.l_f);
            dist -= friction::regressor(&Vec2::new(d.qdot_r[0], d.qdot_r[1]), fp.inv_vs) * theta_f;
        }
        let v = d.lyapunov - kin(&th_hat) + kin(&self.theta) + param;
        let s_d = s.dot(&dist);
        if let Some((v_prev, s_d_prev)) = self.prev {
            let rise = v - v_prev;
            // (17) with tau_e = 0: V(k) - V(k-1) + integral of s^T d over the period <= 0.
            let rise_with_d = rise + 0.5 * (s_d + s_d_prev) * self.period_s;
            self.checked += 1;
            self.max_rise = self.max_rise.max(rise);
            self.max_rise_with_d = self.max_rise_with_d.max(rise_with_d);
            if rise_with_d > self.tolerance {
                self.rising += 1;
            }
            if rise > self.tolerance {
                self.rising_without_d += 1;
            }
        }
        self.prev = Some((v, s_d));
    }
}

/// What the demo's sink counts over every cycle.
#[derive(Clone, Copy, Debug, Default)]
struct SinkCounts {
    /// Largest |tau| applied per joint \[N m\].
    max_torque: [f64; 2],
    /// Cycles in the human region.
    human_cycles: u64,
    /// Largest |Delta eps| component there.
    human_max_eps: f64,
    /// The same beyond the entry margin's shell (f <= -c, or no x).
    human_max_eps_beyond_margin: f64,
    /// The cycle in which the law asked for its largest torque.
    peak: Option<PeakTorque>,
    /// Largest |f| the force sensor measured (the person's push or pull) \[N\].
    max_force: f64,
}

/// The cycle in which the law asked for its largest torque (the law's own
/// tau (13), before the safety's limits), term by term: which part of the law
/// asks for it, and how fast the reference went.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct PeakTorque {
    /// Experiment time \[s\].
    pub t_s: f64,
    /// The cycle.
    pub cycle: u64,
    /// tau (13) [N m].
    pub tau_nm: [f64; 2],
    /// Its term -J^T Delta eps [N m].
    pub region_term_nm: [f64; 2],
    /// Its term -K_s s [N m].
    pub damping_term_nm: [f64; 2],
    /// Its term Y_d theta_hat (the feed-forward through qddot_r) [N m].
    pub feedforward_term_nm: [f64; 2],
    /// The end effector's speed the reference asks for, |J_r(q) qdot_r| [m/s].
    pub reference_tip_speed_m_s: f64,
}

/// The demo's sink: the recorder, plus the checks that need every cycle.
pub(crate) struct DemoSink {
    /// The recorder's sink; `None`: nothing recorded (the sweep).
    inner: Option<RecorderSink>,
    progress: Arc<Progress>,
    lyapunov: LyapunovCheck,
    counts: SinkCounts,
    /// What the acceptance metrics need of every cycle.
    series: MetricSeries,
    /// The controller's kinematics (for the reference's tip speed).
    kin: Kinematics,
    /// The law's entry margin c (R-H; 0 otherwise): Delta eps may be nonzero
    /// in the human region's shell -c < f <= 0.
    entry_margin: f64,
    /// The control period [ns]: cycle k is at experiment time k T.
    period_ns: u64,
    /// Lockstep: record cycle k at k T (see `state`).
    restamp: bool,
    /// Taken off every frame's and statistics' stamp (see
    /// [`RecordExtras::frames_absolute`]).
    frame_base: u64,
    /// The browser person's page, to which the controller's side of the
    /// state goes (wait-free).
    pub(crate) live: Option<Arc<LiveHub>>,
    result: Arc<Mutex<Option<Analysed>>>,
}

impl RecordSink for DemoSink {
    fn frame(&mut self, dir: FrameDir, t: Timestamp, frame: &Frame) {
        if let Some(inner) = &mut self.inner {
            inner.frame(dir, Timestamp(t.0.saturating_sub(self.frame_base)), frame);
        }
    }
    fn state(&mut self, rec: &CycleRecord) {
        // The loop reads the bus clock just before it sends Sync(k), and this
        // demo's clock is set to k T by that Sync, so `bus_t` is (k-1) T there:
        // record cycle k at its experiment time k T (the time of its frames).
        let mut rec = *rec;
        if self.restamp {
            rec.bus_t = Timestamp(rec.cycle.saturating_mul(self.period_ns));
        }
        if let Some(inner) = &mut self.inner {
            inner.state(&rec);
        }
        let q = Vec2::new(rec.inputs.q[0], rec.inputs.q[1]);
        self.series.push(&state_record(&rec), self.kin.position(&q));
        if let Some(hub) = &self.live {
            hub.publish_control(&control_view(&rec));
        }
        self.lyapunov.observe(&rec);
        let c = &mut self.counts;
        if let Some(tau) = rec.tau_applied {
            c.max_torque = [c.max_torque[0].max(tau[0].abs()), c.max_torque[1].max(tau[1].abs())];
        }
        let force = rec.inputs.force[0].hypot(rec.inputs.force[1]);
        if force.is_finite() {
            c.max_force = c.max_force.max(force);
        }
        let d = &rec.output.diag;
        let tau = rec.output.tau;
        let peak = tau[0].abs().max(tau[1].abs());
        if tau.iter().all(|v| v.is_finite()) && c.peak.is_none_or(|p| peak > p.tau_nm[0].abs().max(p.tau_nm[1].abs())) {
            let q = Vec2::new(rec.inputs.q[0], rec.inputs.q[1]);
            let qdot_r = Vec2::new(d.qdot_r[0], d.qdot_r[1]);
            c.peak = Some(PeakTorque {
                t_s: rec.t,
                cycle: rec.cycle,
                tau_nm: tau,
                region_term_nm: d.tau_terms.region,
                damping_term_nm: d.tau_terms.damping,
                feedforward_term_nm: d.tau_terms.feedforward,
                reference_tip_speed_m_s: (self.kin.jacobian(&q) * qdot_r).norm(),
            });
        }
        // Outside the robot region: the human region, and no view of the
        // spot (the robot is passive there too).
        if d.region != ActiveRegion::Robot {
            c.human_cycles += 1;
            c.human_max_eps = c.human_max_eps.max(d.d_eps[0].abs()).max(d.d_eps[1].abs());
            // f is NaN without a spot: no x, passive by construction.
            if d.f.is_nan() || d.f <= -self.entry_margin {
                c.human_max_eps_beyond_margin = c
                    .human_max_eps_beyond_margin
                    .max(d.d_eps[0].abs())
                    .max(d.d_eps[1].abs());
            }
        }
        self.progress.cycles.store(rec.cycle, Ordering::Relaxed);
    }
    fn stats(&mut self, t: Timestamp, stats: &RunStats) {
        // The bus clock, like the frames' stamps.
        if let Some(inner) = &mut self.inner {
            inner.stats(Timestamp(t.0.saturating_sub(self.frame_base)), stats);
        }
    }
    fn finish(&mut self, stats: &RunStats, outcome: &Outcome) {
        if let Some(inner) = &mut self.inner {
            inner.finish(stats, outcome);
        }
        if let Ok(mut g) = self.result.lock() {
            *g = Some((self.lyapunov.clone(), self.counts, std::mem::take(&mut self.series)));
        }
    }
    fn dropped(&self) -> u64 {
        self.inner.as_ref().map_or(0, |i| i.dropped())
    }
}

/// The controller's side of the live page's state, from one cycle's record.
fn control_view(rec: &CycleRecord) -> ControlView {
    let d = &rec.output.diag;
    let region = match d.region {
        ActiveRegion::NoView => LiveRegion::NoView,
        ActiveRegion::Robot => LiveRegion::Robot,
        ActiveRegion::Human => LiveRegion::Human,
    };
    ControlView {
        x_d: d.x_d,
        region,
        safety: match rec.state {
            State::Disabled => LiveSafety::Disabled,
            State::Arming => LiveSafety::Arming,
            State::Enabled => LiveSafety::Enabled,
            State::Faulted => LiveSafety::Faulted,
        },
        tau: rec.output.tau,
        error: if d.x_measured {
            [d.x[0] - d.x_d[0], d.x[1] - d.x_d[1]]
        } else {
            [0.0; 2]
        },
    }
}

struct Metrics {
    entry_time: Option<f64>,
    final_error: Option<f64>,
    goal_error: Option<f64>,
    rms_last_10s: Option<f64>,
    settle_time: Option<f64>,
    x_lost_last_10s: u64,
    unit: &'static str,
}

/// One cycle as the acceptance metrics see it (from its state record, as
/// the recorder writes it).
#[derive(Clone, Copy, Debug)]
struct MetricSample {
    /// Time since the first cycle \[s\].
    t: f64,
    /// Task-space x (meaningless unless `x_valid`).
    x: [f64; 2],
    /// Whether x was measured.
    x_valid: bool,
    /// Desired x_d.
    x_d: [f64; 2],
    /// End-effector position r(q) \[m\] (the controller's kinematics).
    r: [f64; 2],
    /// The region the law was in.
    region: Region,
}

/// The few numbers per cycle the metrics need, kept by the sink in the
/// loop: allocated once for the run's cycles before it starts (a replay
/// longer than its file's duration grows it).
#[derive(Clone, Debug, Default)]
struct MetricSeries {
    t0: Option<f64>,
    samples: Vec<MetricSample>,
}

impl MetricSeries {
    fn with_capacity(n: usize) -> Self {
        MetricSeries {
            t0: None,
            samples: Vec::with_capacity(n),
        }
    }

    /// One cycle's state record `s`, the end effector at `r`.
    fn push(&mut self, s: &StateRecord, r: Vec2) {
        let ts = s.t.as_secs_f64();
        let t0 = *self.t0.get_or_insert(ts);
        self.samples.push(MetricSample {
            t: ts - t0,
            x: s.x,
            x_valid: s.x_valid,
            x_d: s.x_d,
            r: [r[0], r[1]],
            region: s.region,
        });
    }

    fn len(&self) -> usize {
        self.samples.len()
    }
}

fn norm(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Experiment 1: image-space tracking error |x - x_d| where the camera sees the spot.
fn tracking_metrics(tr: &MetricSeries) -> Metrics {
    let s = &tr.samples;
    // The first cycle in which being in the robot region changed from how the run started.
    let robot = |i: usize| s[i].region == Region::Robot;
    let entry = s.first().and_then(|_| (0..s.len()).position(|i| robot(i) != robot(0)));
    let entry_time = entry.map(|i| s[i].t);
    let err = |i: usize| s[i].x_valid.then(|| norm(s[i].x, s[i].x_d));
    let last = (0..tr.len()).rev().find_map(err);
    let settle_time = entry.and_then(|e| {
        (e..tr.len())
            .find(|&i| err(i).is_some_and(|v| v < 0.05))
            .map(|i| s[i].t - s[e].t)
    });
    let t_end = s.last().map_or(0.0, |x| x.t);
    let x_lost_last_10s = s.iter().filter(|x| x.t >= t_end - 10.0 && !x.x_valid).count() as u64;
    Metrics {
        entry_time,
        final_error: last,
        goal_error: None,
        rms_last_10s: rms_last(tr, 10.0, err),
        settle_time,
        x_lost_last_10s,
        unit: "V",
    }
}

/// Experiment 2: Cartesian error to the person's true target.
fn setpoint_metrics(tr: &MetricSeries, target: [f64; 2]) -> Metrics {
    let s = &tr.samples;
    let entry = (1..tr.len()).find(|&i| s[i].region == Region::Human);
    let err = |i: usize| Some(norm(s[i].r, target));
    Metrics {
        entry_time: entry.map(|i| s[i].t),
        final_error: tr.len().checked_sub(1).and_then(err),
        // x_d is r_d here (Cartesian task space).
        goal_error: tr.len().checked_sub(1).map(|i| norm(s[i].r, s[i].x_d)),
        rms_last_10s: rms_last(tr, 10.0, err),
        settle_time: None,
        x_lost_last_10s: 0,
        unit: "m",
    }
}

fn rms_last(tr: &MetricSeries, window: f64, err: impl Fn(usize) -> Option<f64>) -> Option<f64> {
    let t_end = tr.samples.last()?.t;
    let (sum, n) = (0..tr.len())
        .filter(|&i| tr.samples[i].t >= t_end - window)
        .filter_map(&err)
        .fold((0.0, 0u64), |(s, n), e| (s + e * e, n + 1));
    (n > 0).then(|| (sum / n as f64).sqrt())
}

/// The number of cycles an experiment runs (for the progress bar).
pub fn total_cycles(exp: &BuiltinExperiment) -> Result<u64, DemoError> {
    let cfg = ControllerConfig::parse(exp.text, Path::new(exp.file))?;
    Ok((cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64)
}

/// Draw a progress bar on stderr until `done` (about 10 times a second).
pub fn progress_bar(name: &str, p: &Progress, total: u64, done: &AtomicBool) {
    use std::io::Write;
    let width = 40usize;
    loop {
        let finished = done.load(Ordering::Acquire);
        let k = p.cycles.load(Ordering::Relaxed).min(total);
        let frac = if total > 0 { k as f64 / total as f64 } else { 1.0 };
        let filled = (frac * width as f64).round() as usize;
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r{name:<16} [{}{}] {:>5.1} %  cycle {k}/{total}",
            "#".repeat(filled),
            "-".repeat(width - filled),
            frac * 100.0
        );
        if finished {
            let _ = writeln!(err);
            return;
        }
        let _ = err.flush();
        drop(err);
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// One progress line on stderr, drawn over the last; `""` ends it (a newline).
pub fn progress_line(text: &str) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    if text.is_empty() {
        let _ = writeln!(err);
    } else {
        let _ = write!(err, "\r{text:<72}");
        let _ = err.flush();
    }
}

/// The short table the demo prints at the end.
pub fn table(summaries: &[Summary]) -> String {
    let opt = |v: Option<f64>, digits: usize| v.map_or("-".to_string(), |x| format!("{x:.digits$}"));
    let mut s = String::from(
        "experiment        outcome     entry [s]  final error      rms last 10 s    max |tau| [N m]  V non-increasing  cycles  late  e2e\n",
    );
    for m in summaries {
        let outcome: String = m.outcome.chars().take(10).collect();
        s.push_str(&format!(
            "{:<17} {:<11} {:>9}  {:>10} {:<5} {:>10} {:<5} {:>15.2}  {:>16}  {:>6}  {:>4}  {:>3}\n",
            m.experiment,
            outcome,
            opt(m.region_entry_time_s, 2),
            opt(m.final_error, 4),
            m.error_unit,
            opt(m.rms_error_last_10s, 4),
            m.error_unit,
            m.max_torque_nm,
            if m.lyapunov_nonincreasing_in_robot_region {
                "yes"
            } else {
                "no"
            },
            m.cycles,
            m.late_cycles,
            m.e2e_errors
        ));
    }
    for m in summaries {
        s.push_str(&format!(
            "{}: V (15) in the robot region over {} cycles: largest rise {:.2e} with d left out ({} cycles above {:.1e}), \
             {:.2e} with the integral of s^T d added as (17) has it ({} above)\n",
            m.experiment,
            m.lyapunov_cycles_checked,
            m.lyapunov_max_rise,
            m.lyapunov_cycles_rising_without_d,
            m.lyapunov_tolerance,
            m.lyapunov_max_rise_with_d,
            m.lyapunov_cycles_rising,
        ));
    }
    for m in summaries {
        if let (Some(to_rd), Some(to_target)) = (m.final_error_to_r_d, m.final_error) {
            s.push_str(&format!(
                "{}: at the end |r - r_d| = {:.1} mm, |r - the person's target| = {:.1} mm\n",
                m.experiment,
                to_rd * 1e3,
                to_target * 1e3
            ));
        }
    }
    for m in summaries {
        if let Some(p) = &m.peak_law_torque {
            let n = |v: [f64; 2]| format!("({:.1}, {:.1})", v[0], v[1]);
            s.push_str(&format!(
                "{}: the law's largest torque {} N m at t = {:.3} s (cycle {}): -J^T d_eps {}, -K_s s {}, \
                 Y_d theta_hat {}; reference tip speed {:.2} m/s\n",
                m.experiment,
                n(p.tau_nm),
                p.t_s,
                p.cycle,
                n(p.region_term_nm),
                n(p.damping_term_nm),
                n(p.feedforward_term_nm),
                p.reference_tip_speed_m_s,
            ));
        }
    }
    for m in summaries {
        if let Some(j) = m.jitter_us {
            s.push_str(&format!(
                "{}: loop wake-up lateness p50 {:.0} us, p99 {:.0} us, max {:.0} us over {} cycles; {} late, {} missed\n",
                m.experiment, j.p50, j.p99, j.max, j.samples, m.late_cycles, m.missed_cycles
            ));
        }
    }
    s
}
