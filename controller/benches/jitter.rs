//! Wake-up jitter of the realtime loop's pacing against its alternatives, in
//! one run on one machine: `cargo bench -p srx-controller --bench jitter`
//! (`-- --quick` or `SRX_JITTER_SECONDS=1` for about 1 s per case instead
//! of 10 s).
//!
//! At 500 Hz and 1 kHz each case sleeps to its next deadline and records the
//! lateness (wake time minus deadline):
//! a) the period loop's pacing (`rt::sleep_until_ns` to `t0 + k T`, after
//!    `rt::setup_thread` with SCHED_FIFO and mlockall as the runner does);
//! b) the same with `rt::setup_thread(None, true)`, i.e. without SCHED_FIFO;
//! c) `tokio::time::interval` with `MissedTickBehavior::Burst` and
//! d) with `MissedTickBehavior::Delay` (current-thread runtime; lateness
//!    against the deadline the tick reports, which Delay moves after a late
//!    tick, so one stall is one late sample where the others count every
//!    period it missed);
//! e) `std::thread::sleep(T)` in a loop, against the ideal schedule `k T`;
//! f) a bare `clock_nanosleep(TIMER_ABSTIME)` loop written with libc alone,
//!    with SCHED_FIFO and mlockall also asked for with libc: the floor.
//! Every case runs on a fresh thread; memory is unlocked after each case that
//! locked it, so a case's settings never leak into the next. The samples go
//! into a buffer allocated and touched before the timed loop. Pure
//! measurement: nothing is asserted.

#[path = "jitter/stats.rs"]
mod stats;

use srx_controller::rt;
use stats::{Summary, summarize};
use std::process::ExitCode;
use std::time::{Duration, Instant};
use tokio::time::MissedTickBehavior;

/// SCHED_FIFO priority of cases a and f (as in the realtime e2e configuration).
const FIFO_PRIORITY: i32 = 50;
/// Run length per case by default and with `--quick` \[s\].
const SECONDS_FULL: f64 = 10.0;
const SECONDS_QUICK: f64 = 1.0;
/// Environment variable that sets the run length per case \[s\].
const SECONDS_ENV: &str = "SRX_JITTER_SECONDS";

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
enum BenchError {
    #[error("cannot start the thread of case {case}: {source}; free some threads or memory and run again")]
    Spawn { case: &'static str, source: std::io::Error },
    #[error("the thread of case {case} panicked; run it again with RUST_BACKTRACE=1 to see where")]
    Panicked { case: &'static str },
    #[error("cannot build the tokio runtime of case {case}: {source}")]
    Runtime { case: &'static str, source: std::io::Error },
    #[error("{SECONDS_ENV}={value:?} is not a positive number of seconds; give e.g. {SECONDS_ENV}=2.5")]
    Seconds { value: String },
}

/// The cases, in the order of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Case {
    Ours,
    OursNoFifo,
    TokioBurst,
    TokioDelay,
    StdSleep,
    BareFloor,
}

impl Case {
    const ALL: [Case; 6] = [
        Case::Ours,
        Case::OursNoFifo,
        Case::TokioBurst,
        Case::TokioDelay,
        Case::StdSleep,
        Case::BareFloor,
    ];

    fn label(self) -> &'static str {
        match self {
            Case::Ours => "a) rt::sleep_until_ns (ours)",
            Case::OursNoFifo => "b) ours without SCHED_FIFO",
            Case::TokioBurst => "c) tokio interval, Burst",
            Case::TokioDelay => "d) tokio interval, Delay",
            Case::StdSleep => "e) std::thread::sleep(T)",
            Case::BareFloor => "f) bare clock_nanosleep",
        }
    }
}

/// What a case's thread ran with, besides its samples.
#[derive(Debug, Default)]
struct Setup {
    fifo: Option<i32>,
    locked: bool,
    warnings: Vec<String>,
}

/// One finished case.
struct Row {
    case: Case,
    setup: Setup,
    summary: Summary,
    /// For std sleep: the mean overshoot of one `sleep(T)` (the drift per period) \[ns\].
    drift_per_period_ns: Option<u64>,
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("jitter: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), BenchError> {
    let seconds = run_seconds()?;
    println!("wake-up lateness (wake time - deadline), {seconds} s per case");
    print_machine("start");
    let mut printed_warnings: Vec<String> = Vec::new();
    let mut tables = Vec::new();
    for hz in [500u64, 1000] {
        let period_ns = 1_000_000_000 / hz;
        let n = ((seconds * hz as f64).round() as usize).max(1);
        let mut rows = Vec::new();
        for case in Case::ALL {
            let row = run_case(case, period_ns, n)?;
            for w in &row.setup.warnings {
                if !printed_warnings.contains(w) {
                    println!("warning: {w}");
                    printed_warnings.push(w.clone());
                }
            }
            rows.push(row);
        }
        tables.push((hz, period_ns, rows));
    }
    println!();
    for (hz, period_ns, rows) in &tables {
        print_table(*hz, *period_ns, rows);
    }
    print_machine("end");
    Ok(())
}

/// Seconds per case: `SRX_JITTER_SECONDS`, else 1 with `--quick`, else 10.
fn run_seconds() -> Result<f64, BenchError> {
    if let Ok(value) = std::env::var(SECONDS_ENV) {
        return match value.trim().parse::<f64>() {
            Ok(s) if s > 0.0 && s.is_finite() => Ok(s),
            _ => Err(BenchError::Seconds { value }),
        };
    }
    let quick = std::env::args().any(|a| a == "--quick");
    Ok(if quick { SECONDS_QUICK } else { SECONDS_FULL })
}

/// Print the load average and the core count.
fn print_machine(when: &str) {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_else(|e| format!("unreadable ({e})"));
    let cores = std::thread::available_parallelism().map_or_else(|e| format!("unknown ({e})"), |n| n.to_string());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    println!(
        "{when}: load average {}, cores {cores}, kernel {}",
        load.trim(),
        kernel.trim()
    );
}

/// Run one case on a fresh thread and summarize its samples.
fn run_case(case: Case, period_ns: u64, n: usize) -> Result<Row, BenchError> {
    let thread = std::thread::Builder::new()
        .name(format!("jitter-{}", &case.label()[..1]))
        .spawn(move || {
            // Allocated and written before the timed loop: no page fault or allocation inside it.
            let mut samples = vec![u64::MAX; n];
            let setup = match case {
                Case::Ours => ours_setup(Some(FIFO_PRIORITY)),
                Case::OursNoFifo => ours_setup(None),
                Case::BareFloor => bare_setup(FIFO_PRIORITY),
                Case::TokioBurst | Case::TokioDelay | Case::StdSleep => Setup::default(),
            };
            let run = match case {
                Case::Ours | Case::OursNoFifo => {
                    ours(period_ns, &mut samples);
                    Ok(())
                }
                Case::TokioBurst => tokio_interval(period_ns, MissedTickBehavior::Burst, &mut samples),
                Case::TokioDelay => tokio_interval(period_ns, MissedTickBehavior::Delay, &mut samples),
                Case::StdSleep => {
                    std_sleep(period_ns, &mut samples);
                    Ok(())
                }
                Case::BareFloor => {
                    bare_clock_nanosleep(period_ns, &mut samples);
                    Ok(())
                }
            };
            (setup, samples, run)
        })
        .map_err(|source| BenchError::Spawn {
            case: case.label(),
            source,
        })?;
    let (setup, mut samples, run) = thread.join().map_err(|_| BenchError::Panicked { case: case.label() })?;
    if setup.locked {
        // mlockall is per process: undo it so the next case runs as it would on its own.
        // SAFETY: plain syscall without arguments.
        unsafe {
            libc::munlockall();
        }
    }
    run.map_err(|source| BenchError::Runtime {
        case: case.label(),
        source,
    })?;
    // With lateness against k T, std sleep's last sample is its whole drift.
    let drift_per_period_ns = (case == Case::StdSleep).then(|| samples.last().copied().unwrap_or(0) / n as u64);
    let summary = summarize(&mut samples, period_ns);
    Ok(Row {
        case,
        setup,
        summary,
        drift_per_period_ns,
    })
}

/// The runner's realtime setup of the loop thread.
fn ours_setup(fifo_priority: Option<i32>) -> Setup {
    let s = rt::setup_thread(fifo_priority, true);
    Setup {
        fifo: s.fifo_priority,
        locked: s.memory_locked,
        warnings: s.warnings,
    }
}

/// The period loop's pacing (`cycle::run` with the realtime clock, without
/// the cycle's work): sleep to `t0 + k T` unless already past it. Every
/// period is one sample: where `cycle::run` skips the numbers of whole
/// overrun periods, this counts each as late, like the other fixed-schedule
/// cases.
fn ours(period_ns: u64, out: &mut [u64]) {
    let t0 = rt::mono_now_ns();
    for (k, slot) in (1u64..).zip(out.iter_mut()) {
        let boundary = t0 + k * period_ns;
        let now = rt::mono_now_ns();
        *slot = if now < boundary {
            rt::sleep_until_ns(boundary);
            rt::mono_now_ns().saturating_sub(boundary)
        } else {
            now - boundary
        };
    }
}

/// `tokio::time::interval` on a current-thread runtime; lateness against the
/// deadline each tick returns.
fn tokio_interval(period_ns: u64, behavior: MissedTickBehavior, out: &mut [u64]) -> std::io::Result<()> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_time().build()?;
    runtime.block_on(async {
        let mut interval = tokio::time::interval(Duration::from_nanos(period_ns));
        interval.set_missed_tick_behavior(behavior);
        interval.tick().await; // The first tick completes at once.
        for slot in out.iter_mut() {
            let deadline = interval.tick().await.into_std();
            *slot = Instant::now().saturating_duration_since(deadline).as_nanos() as u64;
        }
    });
    Ok(())
}

/// `std::thread::sleep(T)` in a loop; lateness against the ideal `t0 + k T`.
fn std_sleep(period_ns: u64, out: &mut [u64]) {
    let period = Duration::from_nanos(period_ns);
    let t0 = Instant::now();
    for (k, slot) in (1u64..).zip(out.iter_mut()) {
        std::thread::sleep(period);
        let ideal = t0 + Duration::from_nanos(k * period_ns);
        *slot = Instant::now().saturating_duration_since(ideal).as_nanos() as u64;
    }
}

/// SCHED_FIFO and mlockall asked for with libc directly (no project code).
fn bare_setup(priority: i32) -> Setup {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    let fifo = (unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0).then_some(priority);
    // SAFETY: plain syscall with flag arguments.
    let locked = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    Setup {
        fifo,
        locked,
        warnings: Vec::new(),
    }
}

/// The floor: a bare absolute-deadline loop on `clock_nanosleep`, with its
/// own timespec arithmetic.
fn bare_clock_nanosleep(period_ns: u64, out: &mut [u64]) {
    let mut deadline = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    let mut now = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `deadline` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut deadline) };
    let ns = |t: &libc::timespec| t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64;
    for slot in out.iter_mut() {
        deadline.tv_nsec += period_ns as libc::c_long;
        while deadline.tv_nsec >= 1_000_000_000 {
            deadline.tv_nsec -= 1_000_000_000;
            deadline.tv_sec += 1;
        }
        // SAFETY: `deadline` is a valid timespec; with TIMER_ABSTIME the remainder is unused.
        while unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &deadline,
                std::ptr::null_mut(),
            )
        } == libc::EINTR
        {}
        // SAFETY: `now` is a valid, writable timespec.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut now) };
        *slot = ns(&now).saturating_sub(ns(&deadline));
    }
}

/// Print one rate's table; the ratio column is each p99 over ours (case a).
fn print_table(hz: u64, period_ns: u64, rows: &[Row]) {
    let us = |ns: u64| ns as f64 / 1000.0;
    let ours_p99 = rows
        .iter()
        .find(|r| r.case == Case::Ours)
        .map_or(0, |r| r.summary.p99_ns);
    println!("{hz} Hz (T = {} us)", us(period_ns));
    println!(
        "  {:<30} {:<8} {:<5} {:>7} {:>10} {:>10} {:>10} {:>7} {:>9}",
        "case", "sched", "mlock", "wakes", "p50 us", "p99 us", "max us", "late>T", "p99/ours"
    );
    for r in rows {
        let s = &r.summary;
        let sched = r
            .setup
            .fifo
            .map_or_else(|| "other".to_string(), |p| format!("FIFO {p}"));
        let ratio = if ours_p99 == 0 {
            "-".to_string()
        } else {
            format!("{:.2}", s.p99_ns as f64 / ours_p99 as f64)
        };
        println!(
            "  {:<30} {:<8} {:<5} {:>7} {:>10.1} {:>10.1} {:>10.1} {:>7} {:>9}",
            r.case.label(),
            sched,
            if r.setup.locked { "yes" } else { "no" },
            s.count,
            us(s.p50_ns),
            us(s.p99_ns),
            us(s.max_ns),
            s.late,
            ratio
        );
    }
    for r in rows {
        if let Some(d) = r.drift_per_period_ns {
            println!(
                "  ({}: each sleep overshoots by {:.1} us on average, and against k T that adds up)",
                r.case.label(),
                us(d)
            );
        }
    }
    println!(
        "  ({}: a late tick moves all later deadlines, so a stall counts as one late wake, not as every period it missed)",
        Case::TokioDelay.label()
    );
    println!();
}
