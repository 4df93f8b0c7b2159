//! The demo's runs: [`run_experiment`] and [`run_parsed`] with the
//! simulated ECU on a thread of its own over a memory bus, recorded
//! ([`RunOutputs`]); [`run_headless`] with the simulated ECU stepped inside
//! the bus, nothing recorded (the sweep's); [`run_on_bus`] on a bus the
//! caller builds. All of them run the same loop, law and analysis, so their
//! [`Summary`] agrees for the same frames.

use super::buses::InlineEcuBus;
use super::outputs::{RecordExtras, RunOutputs};
use super::{BuiltinExperiment, DemoError};
use crate::analysis::{Analysis, AnalysisSink, Progress, Summary, ThreadStalls};
use crate::stop::StopRequest;
use crate::sync_clocked::SyncClockedBus;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{ClockMode, CycleRecord, FrameDir, Outcome, RecordSink, RunResult};
use srx_controller::paper_law::PaperLaw;
use srx_controller::record::epoch_now;
use srx_controller::runner::{self, RunSpec};
use srx_controller::stats::RunStats;
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, BusError, ManualClock, SystemClock};
use srx_driver::frame::{Frame, Timestamp};
use srx_sim_ecu::{PhysicsClock, RunOptions, SimConfig, SimEcu, TruthTap};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The demo's lockstep collect timeout (wall time per cycle) at the least.
const DEMO_LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(10);

/// SCHED_FIFO priority of the realtime demo's loop thread, unless the
/// experiment file sets `[controller.cycle] realtime_priority`.
const DEMO_FIFO_PRIORITY: i32 = 50;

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
    /// instead of the experiment's model person (realtime or paced). The run
    /// waits for the person's Start on the page unless `start_now`.
    pub browser_person: Option<SocketAddr>,
    /// With a browser person: start at once instead of waiting for the
    /// page's Start (`--start-now`, for scripts).
    pub start_now: bool,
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
            start_now: false,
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

/// [`run_experiment_with`] that a signal may stop ([`StopRequest`]): the loop
/// ends its cycle and disables the arm, the recording is finished, and the
/// summary (outcome "stopped by signal", `stopped_by`) and the figures cover
/// the part that ran.
pub fn run_experiment_until(
    exp: &BuiltinExperiment,
    out: &Path,
    opts: &DemoOptions,
    progress: Arc<Progress>,
    stop: &StopRequest,
) -> Result<Summary, DemoError> {
    let file = Path::new(exp.file);
    let cfg = ControllerConfig::parse(exp.text, file)?;
    for w in &cfg.warnings {
        tracing::warn!("{w}");
    }
    let sim_cfg = SimConfig::parse(exp.text, file)?;
    run_parsed_until(exp.name, &cfg, &sim_cfg, out, opts, progress, stop)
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
    run_parsed_until(name, cfg, sim_cfg, out, opts, progress, &StopRequest::new())
}

/// [`run_parsed`] that `stop` may stop (see [`run_experiment_until`]).
pub fn run_parsed_until(
    name: &str,
    cfg: &ControllerConfig,
    sim_cfg: &SimConfig,
    out: &Path,
    opts: &DemoOptions,
    progress: Arc<Progress>,
    stop: &StopRequest,
) -> Result<Summary, DemoError> {
    let law = cfg.law()?;
    let mut started = Instant::now();
    let realtime = opts.clock == ClockMode::Realtime;
    let wall_paced = opts.clock.paces();
    if opts.browser_person.is_some() && !wall_paced {
        return Err(DemoError::BrowserPersonNeedsWallClock);
    }

    std::fs::create_dir_all(out).map_err(|source| DemoError::Io {
        path: out.to_path_buf(),
        source,
    })?;

    let period_ns = (cfg.period_s() * 1e9).round() as u64;
    let bus_name = format!("demo-{name}");
    // Lockstep and paced: frames are stamped with experiment time k T, set
    // when Sync(k) goes out. Realtime: with the system clock, as on a real bus.
    // The bus handle is held until the simulated ECU's thread has ended on
    // `sim_stop`, so that it ends with its summary (the stalls it measured),
    // not on a closed bus; returning early drops it, which ends that thread.
    let (ctl_bus, mut sim_bus, _bus_held): (Box<dyn Bus>, MemEndpoint, MemBus) = if realtime {
        let bus = MemBus::new(&bus_name, Arc::new(SystemClock));
        (Box::new(bus.endpoint()) as Box<dyn Bus>, bus.endpoint(), bus)
    } else {
        let clock = ManualClock::new(Timestamp(0));
        let bus = MemBus::new(&bus_name, Arc::new(clock.clone()));
        let ctl = SyncClockedBus::new(bus.endpoint(), clock, period_ns);
        (Box::new(ctl) as Box<dyn Bus>, bus.endpoint(), bus)
    };

    // The simulated arm, on its own thread; a real person's hand in place of
    // the model where the options ask for one. It stops once the loop has
    // ended (and sent its Disable), never before.
    let sim_stop = Arc::new(AtomicBool::new(false));
    if let Some(arm) = srx_sim_ecu::drives::emulation(sim_cfg, opts.seed) {
        let joints = sim_cfg.arm.joints.name();
        let unsupported = if opts.browser_person.is_some() {
            Some("--person browser")
        } else if opts.key.is_some() {
            Some("--key")
        } else {
            None
        };
        if let Some(what) = unsupported {
            return Err(DemoError::EmulationUnsupported { joints, what });
        }
        return run_with_emulation(
            name, cfg, sim_cfg, out, opts, progress, arm, ctl_bus, sim_bus, stop, started,
        );
    }
    let physics = if realtime {
        PhysicsClock::Realtime
    } else {
        PhysicsClock::Lockstep
    };
    // The plant's true state goes to the analysis beside the bus.
    let truth = Arc::new(TruthTap::default());
    let mut ecu = SimEcu::new(sim_cfg, opts.seed, physics).with_truth_tap(truth.clone());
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
    // A person at the page: nothing of the experiment runs until they press
    // Start (the page shows the arm at rest and the regions meanwhile).
    if let Some((hub, server)) = &live {
        if !opts.start_now {
            tracing::info!(
                "{name}: waiting for the person: open http://{}/ and press Start",
                server.addr()
            );
            if !hub.await_start(&srx_sim_ecu::run::plant_view(&ecu), stop.flag()) {
                return Err(DemoError::NotStarted);
            }
            tracing::info!("{name}: the person pressed Start");
            started = Instant::now();
        }
    }
    let sim_hub = live.as_ref().map(|(h, _)| h.clone());
    let sim_stop_thread = sim_stop.clone();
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
            match srx_sim_ecu::run_with_live(&mut sim_bus, &mut ecu, &opts, &sim_stop_thread, sim_hub.as_deref()) {
                Ok(s) => Ok(s),
                // The controller's endpoint goes when its run ends: that ends ours too.
                Err(BusError::Closed { .. }) => Ok(srx_sim_ecu::RunSummary::default()),
                Err(e) => Err(e),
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
    sink.watch_truth(truth, cfg, sim_cfg);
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
        stop.flag().clone(),
    )?;
    let result = handle.join()?;
    sim_stop.store(true, Ordering::Release);
    let faulted = matches!(result.outcome, Outcome::Faulted(_));
    // The page learns how the run ended at once, the figures once drawn.
    if let Some((hub, _)) = &live {
        hub.end_run(&crate::analysis::outcome_name(&result.outcome), faulted, None);
    }
    let sim_result = sim.join().map_err(|_| DemoError::SimPanicked)?;
    let sim_summary = sim_result.map_err(DemoError::Sim)?;
    let mut outputs = outputs;
    if realtime {
        for (what, s) in [
            (
                "hand-off: a controller frame's bus stamp to its receipt",
                sim_summary.handoff,
            ),
            ("wake-up lateness after a receive timed out", sim_summary.wake),
            ("work: handling one frame or moving the physics on", sim_summary.work),
        ] {
            outputs
                .thread_stalls
                .push(ThreadStalls::new("srx-sim-ecu", what, s.samples, s.at_least, s.max_ns));
        }
    }
    outputs.analysis.authenticated = opts.key.is_some();
    outputs.stopped_by = stop.signal_name();
    let summary = outputs.finish(name, &result, started)?;
    if let Some((hub, _)) = &live {
        hub.end_run(&summary.outcome, faulted, serde_json::to_value(&summary).ok().as_ref());
        if hub.await_end_seen(srx_sim_ecu::live::END_SHOWN_MAX) {
            tracing::info!("{name}: the page has shown the run's end");
        }
    }
    drop(live);
    Ok(summary)
}

/// [`run_parsed`] with emulated drives ([`srx_sim_ecu::drives`]) in place
/// of the simulated SRX-4CH ECU: the same loop, law, recorder and analysis.
#[allow(clippy::too_many_arguments)]
fn run_with_emulation(
    name: &str,
    cfg: &ControllerConfig,
    sim_cfg: &SimConfig,
    out: &Path,
    opts: &DemoOptions,
    progress: Arc<Progress>,
    mut arm: Box<dyn srx_sim_ecu::drives::EmulatedArm>,
    ctl_bus: Box<dyn Bus>,
    mut sim_bus: MemEndpoint,
    stop: &StopRequest,
    started: Instant,
) -> Result<Summary, DemoError> {
    let law = cfg.law()?;
    let wall_paced = opts.clock.paces();
    let realtime = opts.clock == ClockMode::Realtime;
    if realtime {
        // The bus is stamped with the system clock: the arm moves in wall time.
        arm.pace_by_wall_clock();
    }
    // The emulation's thread ends on its own flag once the loop has ended;
    // the loop on the signal's (SIGINT/SIGTERM) or its own.
    let sim_stop_flag = Arc::new(AtomicBool::new(false));
    let sim_stop = sim_stop_flag.clone();
    let sim = std::thread::Builder::new()
        .name("srx-sim-drives".into())
        .spawn(move || {
            if wall_paced {
                // As the simulated ECU's thread: one step below the loop.
                for w in srx_controller::rt::setup_thread(Some(DEMO_FIFO_PRIORITY - 1), false).warnings {
                    tracing::warn!("emulated drives' thread: {w}");
                }
            }
            match srx_sim_ecu::drives::run(&mut sim_bus, &mut *arm, Duration::from_millis(200), &sim_stop) {
                Ok(_) | Err(BusError::Closed { .. }) => Ok(()),
                Err(e) => Err(e),
            }
        })
        .map_err(|source| DemoError::Io {
            path: PathBuf::from("<thread>"),
            source,
        })?;
    let (outputs, sink) = RunOutputs::start(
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
            // As with the simulated ECU: realtime logs carry the system clock.
            epoch: if realtime { Timestamp(0) } else { epoch_now() },
            frames_absolute: false,
        },
    )?;
    let mut spec = RunSpec::new(cfg, opts.clock, false);
    // As with the simulated ECU: the emulated arm starts at rest, nobody touching it.
    spec.loop_cfg.confirmed = true;
    if wall_paced {
        // SCHED_FIFO and mlockall where permitted (one warning where not).
        spec.realtime_priority = spec.realtime_priority.or(Some(DEMO_FIFO_PRIORITY));
        spec.lock_memory = true;
    }
    if !realtime {
        spec.loop_cfg.lockstep_timeout = spec.loop_cfg.lockstep_timeout.max(DEMO_LOCKSTEP_TIMEOUT);
    }
    let handle = runner::spawn(
        spec,
        ctl_bus,
        Box::new(PaperLaw::new(law)),
        Box::new(sink),
        stop.flag().clone(),
    )?;
    let result = handle.join()?;
    sim_stop_flag.store(true, Ordering::Release);
    let sim_result = sim.join().map_err(|_| DemoError::SimPanicked)?;
    sim_result.map_err(DemoError::Sim)?;
    let mut outputs = outputs;
    outputs.stopped_by = stop.signal_name();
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
    run_headless_until(name, cfg, sim_cfg, seed, &AtomicBool::new(false))
}

/// [`run_headless`] that ends early when `stop` is set (the sweep's signal):
/// its summary's outcome is then "stopped".
pub fn run_headless_until(
    name: &str,
    cfg: &ControllerConfig,
    sim_cfg: &SimConfig,
    seed: u64,
    stop: &AtomicBool,
) -> Result<Summary, DemoError> {
    let started = Instant::now();
    let law = cfg.law()?;
    let period_ns = (cfg.period_s() * 1e9).round() as u64;
    let truth = Arc::new(TruthTap::default());
    let ecu = SimEcu::new(sim_cfg, seed, PhysicsClock::Lockstep).with_truth_tap(truth.clone());
    let mut bus = InlineEcuBus::new(ecu, period_ns);
    let (analysis, mut sink) =
        Analysis::start(cfg, law.params(), sim_cfg, None, Arc::new(Progress::default()), true, 0);
    sink.watch_truth(truth, cfg, sim_cfg);
    let mut spec = RunSpec::new(cfg, ClockMode::Lockstep, false);
    // As in the demo: the simulated arm starts at rest, nobody touching it.
    spec.loop_cfg.confirmed = true;
    spec.loop_cfg.lockstep_timeout = spec.loop_cfg.lockstep_timeout.max(DEMO_LOCKSTEP_TIMEOUT);
    let mut law = PaperLaw::new(law);
    let result = srx_controller::cycle::run(&mut bus, &mut law, &mut sink, spec.limits, &spec.loop_cfg, stop);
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
    first: AnalysisSink,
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
