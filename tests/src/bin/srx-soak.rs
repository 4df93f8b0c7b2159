//! The soak (issue #15): one long run of the controller and the simulated
//! ECU in one process on the memory bus, recording on (`run.mcap` and
//! `bus.log`, as `srx-controller run --record` writes them: the scene, the
//! decoded frames, lossless in lockstep), with a monitor thread sampling
//! what must stay flat, and the figures printed at the end.
//!
//! ```text
//! srx-soak lockstep --cycles 10000000 --out DIR     # about 5.5 h of experiment time
//! srx-soak realtime --seconds 1800 --out DIR        # 30 min, physics on wall time
//! srx-soak paced --seconds 1800 --out DIR           # 30 min, one Sync per wall-clock period
//! ```
//!
//! `realtime` is `demo --clock realtime`'s set-up: the loop on absolute
//! deadlines, the simulated arm's physics following wall time, so a stall of
//! the machine longer than the ECU's watchdog (3 periods) ends the run in
//! Fault CommandTimeout, as it must on a real arm. `paced` is `--clock
//! paced`'s: the same wall-clock period boundaries, the physics one period
//! per Sync, so a stall pauses the run instead (the mode for a machine that
//! cannot promise realtime, such as a small VM).
//!
//! Sampled once a second of wall time (never from the loop): the resident
//! set (VmRSS of /proc/self/status), the recorder's queue depth (records
//! accepted minus those the writer took off), the cycles done. From the
//! loop's own records: the cycle clock (each cycle's recorded t and bus
//! time) against k T. Realtime also reports the loop's wake-up lateness
//! (p50/p99/max) beside a bare sleep loop's on a thread of its own with the
//! same period and priority, measured over the same minutes (the floor the
//! machine gives any thread). Lockstep reports the simulated arm's physics
//! time at the end against the last cycle's k T.
//!
//! The experiment is `experiments/setpoint.toml` with its duration set to
//! the run's length. Exit 0 when the run completed, 1 on bad arguments or a
//! failed start, 3 when the run faulted (the figures are printed either way).
//! `scripts/soak.sh` builds it in release and calls it.

use srx_app::demo::EXPERIMENTS;
use srx_app::sync_clocked::SyncClockedBus;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{ClockMode, CycleRecord, FrameDir, Outcome, RecordSink, SecurityEvent};
use srx_controller::paper_law::PaperLaw;
use srx_controller::record::{RecordHandle, Recorder, RecorderConfig, RecorderSink, SceneConfig, epoch_now};
use srx_controller::rt;
use srx_controller::runner::{self, RunSpec};
use srx_controller::stats::{Histogram, RunStats};
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, ManualClock, SystemClock};
use srx_driver::frame::{Frame, Timestamp};
use srx_sim_ecu::{PhysicsClock, RunOptions, SimConfig, SimEcu};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// SCHED_FIFO priority of the realtime loop and of the floor's sleep loop
/// (the demo's); the simulated ECU one below.
const FIFO_PRIORITY: i32 = 50;

/// What the command line asks for.
struct Args {
    clock: ClockMode,
    cycles: u64,
    out: PathBuf,
}

fn usage() -> String {
    "usage: srx-soak lockstep --cycles N --out DIR | srx-soak realtime|paced --seconds S --out DIR".into()
}

fn parse_args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let clock = match it.next().as_deref() {
        Some("lockstep") => ClockMode::Lockstep,
        Some("realtime") => ClockMode::Realtime,
        Some("paced") => ClockMode::Paced,
        Some(other) => return Err(format!("srx-soak: unknown mode '{other}'; {}", usage())),
        None => return Err(format!("srx-soak: no mode given; {}", usage())),
    };
    let (mut cycles, mut out) = (None, None);
    while let Some(a) = it.next() {
        let v = it
            .next()
            .ok_or_else(|| format!("srx-soak: {a} needs a value; {}", usage()))?;
        match a.as_str() {
            "--cycles" => {
                cycles = Some(
                    v.parse::<u64>()
                        .ok()
                        .filter(|&n| n > 0)
                        .ok_or_else(|| format!("srx-soak: --cycles {v}: give a whole number above 0"))?,
                )
            }
            "--seconds" => {
                let s = v
                    .parse::<u64>()
                    .ok()
                    .filter(|&s| s > 0)
                    .ok_or_else(|| format!("srx-soak: --seconds {v}: give a whole number of seconds above 0"))?;
                cycles = Some(s * 500);
            }
            "--out" => out = Some(PathBuf::from(v)),
            other => return Err(format!("srx-soak: unknown option {other}; {}", usage())),
        }
    }
    let cycles = cycles.ok_or_else(|| format!("srx-soak: give --cycles or --seconds; {}", usage()))?;
    let out = out.ok_or_else(|| format!("srx-soak: give --out DIR; {}", usage()))?;
    Ok(Args { clock, cycles, out })
}

/// VmRSS of this process \[kB\]; `None` where /proc does not say.
fn rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// What the loop's sink measured; read by the monitor thread.
#[derive(Default)]
struct Gauges {
    /// Cycles recorded so far.
    cycles: AtomicU64,
    /// Largest |recorded t - k T| \[ns\].
    t_drift_ns: AtomicU64,
    /// Largest |bus time before Sync(k) - (k - 1) T| \[ns\] (lockstep, from k = 1).
    bus_drift_ns: AtomicU64,
}

/// The recorder's sink, plus the gauges: one relaxed store per cycle.
struct SoakSink {
    inner: RecorderSink,
    gauges: Arc<Gauges>,
    period_ns: u64,
    bus_t0: Option<u64>,
    max_t_drift: u64,
    max_bus_drift: u64,
    check_bus: bool,
}

impl RecordSink for SoakSink {
    fn frame(&mut self, dir: FrameDir, t: Timestamp, frame: &Frame) {
        self.inner.frame(dir, t, frame);
    }
    fn state(&mut self, rec: &CycleRecord) {
        self.inner.state(rec);
        let kt_ns = rec.cycle as f64 * self.period_ns as f64;
        let d = (rec.t * 1e9 - kt_ns).abs() as u64;
        if d > self.max_t_drift {
            self.max_t_drift = d;
            self.gauges.t_drift_ns.store(d, Ordering::Relaxed);
        }
        // The loop reads the bus clock just before it sends Sync(k), and
        // Sync(k) sets it to k T: cycle k's bus time is (k - 1) T from k = 1.
        if self.check_bus && rec.cycle >= 1 {
            let t0 = *self.bus_t0.get_or_insert(rec.bus_t.0);
            let want = t0 + (rec.cycle - 1) * self.period_ns;
            let d = rec.bus_t.0.abs_diff(want);
            if d > self.max_bus_drift {
                self.max_bus_drift = d;
                self.gauges.bus_drift_ns.store(d, Ordering::Relaxed);
            }
        }
        self.gauges.cycles.store(rec.cycle + 1, Ordering::Relaxed);
    }
    fn stats(&mut self, t: Timestamp, stats: &RunStats) {
        self.inner.stats(t, stats);
    }
    fn security(&mut self, event: &SecurityEvent) {
        self.inner.security(event);
    }
    fn finish(&mut self, stats: &RunStats, outcome: &Outcome) {
        self.inner.finish(stats, outcome);
    }
    fn dropped(&self) -> u64 {
        self.inner.dropped()
    }
}

/// One sample of the monitor.
#[derive(Clone, Copy)]
struct Sample {
    wall_s: f64,
    cycles: u64,
    rss_kb: u64,
    queued: u64,
}

/// Samples once a second until `done`; prints a line every `print_every`.
fn monitor(
    gauges: Arc<Gauges>,
    handle: RecordHandle,
    done: Arc<AtomicBool>,
    total: u64,
    print_every: Duration,
) -> Vec<Sample> {
    let start = Instant::now();
    let mut samples = Vec::with_capacity(4096);
    let mut last_print = Instant::now();
    loop {
        let s = Sample {
            wall_s: start.elapsed().as_secs_f64(),
            cycles: gauges.cycles.load(Ordering::Relaxed),
            rss_kb: rss_kb().unwrap_or(0),
            queued: handle.queued(),
        };
        samples.push(s);
        if last_print.elapsed() >= print_every {
            last_print = Instant::now();
            eprintln!(
                "srx-soak: {:>8.0} s wall, cycle {:>9} of {total}, RSS {} kB, recorder queue {}",
                s.wall_s, s.cycles, s.rss_kb, s.queued
            );
        }
        if done.load(Ordering::Acquire) {
            return samples;
        }
        // Sleep a second in small steps so the end is seen quickly.
        for _ in 0..10 {
            if done.load(Ordering::Acquire) {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// A bare sleep loop on absolute period boundaries, as the realtime loop
/// sleeps, recording how late each wake-up is: the machine's floor.
fn sleep_floor(period_ns: u64, done: Arc<AtomicBool>) -> Histogram {
    let setup = rt::setup_thread(Some(FIFO_PRIORITY), false);
    for w in setup.warnings {
        eprintln!("srx-soak: floor thread: {w}");
    }
    let mut h = Histogram::default();
    let t0 = rt::mono_now_ns();
    let mut k = 1u64;
    while !done.load(Ordering::Acquire) {
        let boundary = t0 + k * period_ns;
        rt::sleep_until_ns(boundary);
        let now = rt::mono_now_ns();
        h.record(now.saturating_sub(boundary));
        // Behind by whole periods: skip them, as the loop does.
        k = (now - t0) / period_ns + 1;
    }
    h
}

fn us(ns: u64) -> f64 {
    ns as f64 * 1e-3
}

fn run(args: &Args) -> Result<bool, String> {
    let exp = EXPERIMENTS
        .iter()
        .find(|e| e.name == "setpoint")
        .ok_or("srx-soak: the setpoint experiment is not built in")?;
    let period_s = 0.002;
    let duration_s = args.cycles as f64 * period_s;
    let shipped_line = "duration_s = 25.0";
    if !exp.text.contains(shipped_line) {
        return Err(format!(
            "srx-soak: {} has no line '{shipped_line}' to set the run's length",
            exp.file
        ));
    }
    let text = exp
        .text
        .replacen(shipped_line, &format!("duration_s = {duration_s:.3}"), 1);
    let file = Path::new(exp.file);
    let cfg = ControllerConfig::parse(&text, file).map_err(|e| format!("srx-soak: {e}"))?;
    let sim_cfg = SimConfig::parse(&text, file).map_err(|e| format!("srx-soak: {e}"))?;
    if (cfg.period_s() - period_s).abs() > 1e-12 {
        return Err(format!("srx-soak: {} is not at 500 Hz", exp.file));
    }
    let law = cfg.law().map_err(|e| format!("srx-soak: {e}"))?;
    let period_ns = (cfg.period_s() * 1e9).round() as u64;
    let realtime = args.clock == ClockMode::Realtime;
    // Realtime and paced: wall-clock period boundaries (jitter, the floor).
    let wall = args.clock.paces();

    // `bus` stays alive until the ECU was told to stop: its endpoint then
    // never reports the bus closed when the loop's endpoint goes first.
    let (bus, ctl_bus, mut ecu_bus): (MemBus, Box<dyn Bus>, MemEndpoint) = if realtime {
        let bus = MemBus::new("soak", Arc::new(SystemClock));
        let (ctl, ecu) = (bus.endpoint(), bus.endpoint());
        (bus, Box::new(ctl), ecu)
    } else {
        let clock = ManualClock::new(Timestamp(0));
        let bus = MemBus::new("soak", Arc::new(clock.clone()));
        let ctl = SyncClockedBus::new(bus.endpoint(), clock, period_ns);
        let ecu = bus.endpoint();
        (bus, Box::new(ctl), ecu)
    };

    // The recorder as `srx-controller run --record` sets it up.
    let mut rc = RecorderConfig::new(&args.out);
    rc.iface = "mem0".into();
    rc.lossless = !wall;
    rc.epoch = if realtime { Timestamp(0) } else { epoch_now() };
    rc.scene = Some(SceneConfig::of_run(&cfg, law.params(), None));
    let recorder = Recorder::start(rc).map_err(|e| format!("srx-soak: --out {}: {e}", args.out.display()))?;
    let gauges = Arc::new(Gauges::default());
    let sink = SoakSink {
        inner: RecorderSink::new(recorder.handle()),
        gauges: gauges.clone(),
        period_ns,
        bus_t0: None,
        max_t_drift: 0,
        max_bus_drift: 0,
        check_bus: !realtime,
    };

    let done = Arc::new(AtomicBool::new(false));
    let mon = {
        let (g, h, d) = (gauges.clone(), recorder.handle(), done.clone());
        let every = Duration::from_secs(if wall { 60 } else { 30 });
        let total = args.cycles;
        std::thread::spawn(move || monitor(g, h, d, total, every))
    };
    let floor = wall.then(|| {
        let d = done.clone();
        std::thread::spawn(move || sleep_floor(period_ns, d))
    });

    let stop = Arc::new(AtomicBool::new(false));
    let physics = if realtime {
        PhysicsClock::Realtime
    } else {
        PhysicsClock::Lockstep
    };
    let mut ecu = SimEcu::new(&sim_cfg, 1, physics);
    let ecu_stop = stop.clone();
    let ecu_thread = std::thread::Builder::new()
        .name("srx-sim-ecu".into())
        .spawn(move || {
            if wall {
                for w in rt::setup_thread(Some(FIFO_PRIORITY - 1), false).warnings {
                    eprintln!("srx-soak: simulated ECU thread: {w}");
                }
            }
            let opts = RunOptions {
                grace: Duration::from_millis(200),
                exit_at_end: false,
            };
            srx_sim_ecu::run(&mut ecu_bus, &mut ecu, &opts, &ecu_stop)
        })
        .map_err(|e| format!("srx-soak: cannot start the simulated ECU: {e}"))?;

    let mut spec = RunSpec::new(&cfg, args.clock, false);
    spec.loop_cfg.confirmed = true; // the simulated arm, at rest, nobody touching it
    if wall {
        spec.realtime_priority = spec.realtime_priority.or(Some(FIFO_PRIORITY));
        spec.lock_memory = true;
    }
    if !realtime {
        // As in the demo: the simulated ECU in this process cannot vanish
        // unnoticed, and a starved ECU thread must not turn into a missed cycle.
        spec.loop_cfg.lockstep_timeout = spec.loop_cfg.lockstep_timeout.max(Duration::from_secs(10));
    }
    let started = Instant::now();
    let handle = runner::spawn(
        spec,
        ctl_bus,
        Box::new(PaperLaw::new(law)),
        Box::new(sink),
        stop.clone(),
    )
    .map_err(|e| format!("srx-soak: {e}"))?;
    let result = handle.join().map_err(|e| format!("srx-soak: {e}"))?;
    let wall_s = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::Release);
    let ecu_summary = ecu_thread
        .join()
        .map_err(|_| "srx-soak: the simulated ECU thread panicked")?;
    drop(bus);
    let queued_at_end = recorder.handle().queued();
    let recorded = recorder.finish();
    done.store(true, Ordering::Release);
    let samples = mon.join().map_err(|_| "srx-soak: the monitor thread panicked")?;
    let floor = match floor {
        Some(h) => Some(h.join().map_err(|_| "srx-soak: the floor thread panicked")?),
        None => None,
    };

    // The figures.
    let s = &result.stats;
    let mode = match args.clock {
        ClockMode::Realtime => "realtime",
        ClockMode::Paced => "paced",
        ClockMode::Lockstep => "lockstep",
    };
    println!(
        "srx-soak {mode} run of {} cycles ({duration_s:.0} s of experiment time at 500 Hz)",
        args.cycles
    );
    println!(
        "  outcome            {:?} after {} cycles, {:.1} s wall ({:.2} us per cycle)",
        result.outcome,
        s.cycles,
        wall_s,
        wall_s * 1e6 / s.cycles.max(1) as f64
    );
    let rss: Vec<u64> = samples.iter().map(|s| s.rss_kb).filter(|&r| r > 0).collect();
    // The first sample is before the loop's first cycle: "start" is the
    // first sample with some cycles done (the files and queue are set up).
    let start_rss = samples
        .iter()
        .find(|s| s.cycles > 0 && s.rss_kb > 0)
        .map_or(0, |s| s.rss_kb);
    let end_rss = rss.last().copied().unwrap_or(0);
    let max_rss = rss.iter().copied().max().unwrap_or(0);
    // RSS over the second half against the first: flat means no trend.
    let half = samples.len() / 2;
    let mean = |xs: &[Sample]| xs.iter().map(|s| s.rss_kb as f64).sum::<f64>() / xs.len().max(1) as f64;
    println!(
        "  RSS                start {start_rss} kB, end {end_rss} kB, max {max_rss} kB; mean of the first half {:.0} kB, second half {:.0} kB ({} samples, 1 s apart)",
        mean(&samples[..half]),
        mean(&samples[half..]),
        samples.len()
    );
    let max_q = samples.iter().map(|s| s.queued).max().unwrap_or(0);
    let mean_q = samples.iter().map(|s| s.queued as f64).sum::<f64>() / samples.len().max(1) as f64;
    println!(
        "  recorder queue     max {max_q} records, mean {mean_q:.0} (capacity 16384), {queued_at_end} left at the loop's end; {} dropped",
        s.records_dropped
    );
    match &recorded {
        Ok(r) => println!(
            "  recording          {} frames, {} states, {} stats records, {} candump lines, queue high water {} per poll; {} bytes run.mcap, {} bytes bus.log",
            r.frames,
            r.states,
            r.stats,
            r.candump_lines,
            r.queue_high_water,
            file_len(&args.out.join("run.mcap")),
            file_len(&args.out.join("bus.log"))
        ),
        Err(e) => println!("  recording          INCOMPLETE: {e}"),
    }
    println!(
        "  cycle clock        max |t - k T| {} ns over the recorded cycles{}",
        gauges.t_drift_ns.load(Ordering::Relaxed),
        if realtime {
            String::new()
        } else {
            format!(
                "; max |bus time before Sync(k) - (k - 1) T| {} ns",
                gauges.bus_drift_ns.load(Ordering::Relaxed)
            )
        }
    );
    match &ecu_summary {
        Ok(e) => {
            let kt = result.last_cycle as f64 * period_s;
            println!(
                "  simulated arm      physics at {:.6} s against the last cycle's k T {:.6} s (difference {:.3e} s)",
                e.sim_time_s,
                kt,
                e.sim_time_s - kt
            );
        }
        Err(e) => println!("  simulated arm      ended with a bus error: {e}"),
    }
    println!(
        "  loop               late {}, missed {}, skipped periods {}, E2E errors {}, compute p99 {:.1} us, max {:.1} us",
        s.late,
        s.missed,
        s.skipped_periods,
        s.e2e.iter().map(|e| e.total()).sum::<u64>(),
        us(s.compute.quantile_ns(0.99)),
        us(s.compute.max_ns())
    );
    if wall {
        let run_span = s.cycles as f64 * period_s + s.skipped_periods as f64 * period_s;
        println!(
            "  wall vs k T        {:.3} s wall for {} cycles + {} skipped periods ({:.3} s): {:+.3} s",
            wall_s,
            s.cycles,
            s.skipped_periods,
            run_span,
            wall_s - run_span
        );
        let j = &s.jitter;
        println!(
            "  loop jitter        p50 {:.0} us, p99 {:.0} us, max {:.0} us ({} wake-ups)",
            us(j.quantile_ns(0.5)),
            us(j.quantile_ns(0.99)),
            us(j.max_ns()),
            j.count()
        );
        if let Some(f) = floor {
            println!(
                "  sleep-loop floor   p50 {:.0} us, p99 {:.0} us, max {:.0} us ({} wake-ups, same period and priority, same minutes)",
                us(f.quantile_ns(0.5)),
                us(f.quantile_ns(0.99)),
                us(f.max_ns()),
                f.count()
            );
        }
    }
    Ok(matches!(result.outcome, Outcome::Completed) && recorded.is_ok())
}

fn file_len(p: &Path) -> u64 {
    std::fs::metadata(p).map_or(0, |m| m.len())
}

fn main() -> ExitCode {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(1);
        }
    };
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(3),
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(1)
        }
    }
}
