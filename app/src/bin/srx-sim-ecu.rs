//! `srx-sim-ecu`: the simulated arm ECU process.
//!
//! ```text
//! srx-sim-ecu --bus socketcan:vcan0 --experiment experiments/visual-tracking.toml [--clock lockstep|realtime] [--seed N]
//!             [--person model|browser] [--http 127.0.0.1:8080] [--key FILE]
//! ```
//!
//! With `--key FILE` (32 hex digits, a file only its owner may read) the ECU
//! authenticates TorqueCmd and ControllerCmd (SecOC-style, AES-128-CMAC) and
//! counts what fails in EcuStatus RejectedAuth (docs/ecu-contract.md 2.2).
//!
//! With `--person browser` a real person guides the arm from the page served
//! at `--http` instead of the experiment's model person (with `--clock
//! realtime`, or `--clock lockstep` under `srx-controller run --clock paced`).
//!
//! With an experiment whose `[arm] joints` is `"odrive"` or `"mit"` it
//! emulates that pair of drives instead of the SRX-4CH's ECU (beside the
//! force sensor and PSD camera nodes; `--clock realtime` paces the physics
//! by the Syncs' bus stamps); `--key` and `--person browser` are refused
//! there, in one line.
//!
//! Runs until SIGINT/SIGTERM or until the experiment's duration has passed
//! since the first Sync (plus a short grace). Logs with tracing (`RUST_LOG`).
//! Bad input (a missing file, a bad key, a bus that does not exist) gives one
//! line on stderr and exit status 2; a bus that fails while running, 1. A
//! usage error (an unknown option, a missing or bad argument) is one line
//! too, `srx-sim-ecu: error: ... (see srx-sim-ecu --help)`, exit 2; `--help`
//! states the exit statuses.

use clap::{Parser, ValueEnum};
use srx_arm::experiment::ConfigError;
use srx_driver::bus::SystemClock;
use srx_driver::bus::addr::BusAddr;
use srx_driver::bus::mem::MemBus;
use srx_driver::cli::{duration_from_secs, errln};
use srx_sim_ecu::{PhysicsClock, RunOptions, SimConfig, SimEcu};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use tracing_subscriber::layer::SubscriberExt as _;
use tracing_subscriber::util::SubscriberInitExt as _;

/// A simulated SRX-4CH arm ECU (joints, force sensor, PSD camera and a guiding person) on a CAN bus.
#[derive(Parser)]
#[command(version, about, after_help = EXIT_STATUS)]
struct Cli {
    /// The bus: socketcan:IFACE (e.g. socketcan:vcan0), where the controller is. (mem:NAME is a
    /// bus inside this process, which no controller can join: it only tries the options.)
    #[arg(long)]
    bus: String,
    /// The experiment file (its [experiment], [plant], [camera], [sensors], [person] sections).
    #[arg(long)]
    experiment: PathBuf,
    /// lockstep: physics advances to k*T on Sync(k), deterministic; realtime: physics follows wall time.
    #[arg(long, value_enum, default_value_t = Clock::Lockstep)]
    clock: Clock,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Authenticate TorqueCmd and ControllerCmd with the 128-bit key in FILE
    /// (32 hex digits; the file must not be readable by group or others).
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// Seconds to keep answering after the experiment is over (0 to one year).
    #[arg(long, default_value_t = 0.5)]
    grace_s: f64,
    /// With --person browser: --clock realtime, or lockstep under a controller
    /// run with --clock paced.
    #[command(flatten)]
    person: srx_sim_ecu::live::PersonArgs,
}

const EXIT_STATUS: &str = "\
Exit status:
  0  the experiment's duration passed (or SIGINT/SIGTERM stopped it)
  1  the bus failed while running: one line on stderr, `srx-sim-ecu: ...`
  2  bad input (a missing or bad experiment file, a bad key, a bus that does not exist): one line,
     `srx-sim-ecu: ...`; or a usage error (an unknown option, a missing or bad argument): one line,
     `srx-sim-ecu: error: ... (see srx-sim-ecu --help)`";

/// Why the ECU did not run or stopped early: `main` prints it as one line,
/// `srx-sim-ecu: ...`, and exits with [`Error::exit_code`].
#[derive(Debug, thiserror::Error)]
enum Error {
    /// The experiment file (missing, unreadable, a bad value).
    #[error(transparent)]
    Experiment(#[from] ConfigError),
    /// The person's page could not be served.
    #[error(transparent)]
    Live(#[from] srx_sim_ecu::live::LiveError),
    /// Other bad input, naming the option (`--key`, `--bus`, `--grace-s`).
    #[error("{0}")]
    Input(String),
    /// What failed while running (the bus, the signal handler).
    #[error("{0}")]
    Running(String),
}

impl Error {
    /// 2 for bad input (what the user can fix before the run), 1 for a
    /// failure while running.
    fn exit_code(&self) -> ExitCode {
        match self {
            Error::Experiment(_) | Error::Live(_) | Error::Input(_) => ExitCode::from(srx_driver::cli::USAGE_EXIT),
            Error::Running(_) => ExitCode::FAILURE,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum Clock {
    Lockstep,
    Realtime,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        // Its report of a failed write is an eprintln!, which panics on a
        // full or closed stderr; a lost log line is not worth a crash.
        .log_internal_errors(false)
        .finish()
        .with(srx_app::log_filter::from_env("info"))
        .init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return srx_driver::cli::usage_exit("srx-sim-ecu", &e, None),
    };
    match serve(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            errln(&format!("srx-sim-ecu: {e}"));
            e.exit_code()
        }
    }
}

fn serve(cli: &Cli) -> Result<(), Error> {
    let grace = duration_from_secs(cli.grace_s).map_err(|e| Error::Input(format!("--grace-s: {e}")))?;
    let key = match &cli.key {
        Some(p) => Some(srx_driver::secoc::Key::load(p).map_err(|e| Error::Input(format!("--key: {e}")))?),
        None => None,
    };
    let text = srx_arm::experiment::read_text(&cli.experiment)?;
    let cfg = SimConfig::parse(&text, &cli.experiment)?;
    let absent = SimConfig::absent_sections(&text);
    if !absent.is_empty() {
        errln(&format!(
            "srx-sim-ecu: warning: {} has no [{}]: the defaults of sim-ecu/src/config.rs are used",
            cli.experiment.display(),
            absent.join("], [")
        ));
    }
    if cfg.arm.joints != srx_arm::experiment::joints::JointsKind::SrxEcu {
        // Refused before the bus opens: what the drive emulations do not do.
        let joints = cfg.arm.joints.name();
        if key.is_some() {
            return Err(Error::Input(format!(
                "--key: [arm] joints = \"{joints}\" has no authenticated commands (the drives' protocols carry no MAC): leave --key out"
            )));
        }
        if cli.person.browser().is_some() {
            return Err(Error::Input(format!(
                "--person browser: not available with [arm] joints = \"{joints}\" (the emulated drives run the experiment's model person)"
            )));
        }
    }
    let bus_err = |e: &dyn std::fmt::Display| Error::Input(format!("--bus {}: {e}", cli.bus));
    let addr = BusAddr::parse(&cli.bus).map_err(|e| bus_err(&e))?;
    let clock: Arc<dyn srx_driver::bus::Clock> = Arc::new(SystemClock);
    // A mem: bus lives only inside this process; hold it open so the ECU waits
    // for peers (none can come, but the process behaves as on an idle bus:
    // useful to try the command line and the signal handling).
    let _hold = match &addr {
        BusAddr::Mem(name) => Some(MemBus::named(name, Arc::clone(&clock))),
        BusAddr::SocketCan(_) => None,
    };
    let mut bus = addr.open(clock).map_err(|e| bus_err(&e))?;

    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| Error::Running(format!("cannot install the signal handler: {e}")))?;
    }

    let mode = match cli.clock {
        Clock::Lockstep => PhysicsClock::Lockstep,
        Clock::Realtime => PhysicsClock::Realtime,
    };
    if let Some(arm) = srx_sim_ecu::drives::emulation(&cfg, cli.seed) {
        return serve_drives(cli, &cfg, arm, &mut *bus, &addr, mode, grace, &stop);
    }
    let mut ecu = SimEcu::new(&cfg, cli.seed, mode);
    if let Some(k) = &key {
        ecu = ecu.with_key(k);
    }
    let live = if let Some(http) = cli.person.browser() {
        if mode == PhysicsClock::Lockstep {
            tracing::info!(
                "browser person with lockstep physics: run the controller with --clock paced, so that the arm moves at wall-clock pace"
            );
        }
        let (hub, server) = srx_sim_ecu::live::browser_person(&mut ecu, &cfg, http)?;
        errln(&format!(
            "srx-sim-ecu: the person's page is at http://{}/ (grab the end effector with the mouse)",
            server.addr()
        ));
        Some((hub, server))
    } else {
        None
    };
    tracing::info!(
        "{} on {addr} ({:?} clock, seed {}, T = {} ms, {} s{}), waiting for Sync",
        cfg.experiment.name,
        mode,
        cli.seed,
        cfg.period_s() * 1e3,
        cfg.experiment.duration_s,
        if key.is_some() { ", commands authenticated" } else { "" }
    );
    let opts = RunOptions {
        grace,
        exit_at_end: true,
    };
    let hub = live.as_ref().map(|(h, _)| &**h);
    let summary = srx_sim_ecu::run_with_live(&mut *bus, &mut ecu, &opts, &stop, hub)
        .map_err(|e| Error::Running(format!("--bus {addr}: {e}")))?;
    let t = ecu.truth();
    tracing::info!(
        "{}: t = {:.3} s, {} frames in, {} out, {} dropped; state {:?}, r = ({:.4}, {:.4}) m; {} commands rejected by authentication",
        if summary.completed { "done" } else { "stopped" },
        summary.sim_time_s,
        summary.frames_in,
        summary.frames_out,
        summary.send_drops,
        t.state,
        t.world.r[0],
        t.world.r[1],
        t.counters.rejected_auth
    );
    if let Some((hub, _)) = &live {
        // The page shows how the arm's side ended (the controller's own
        // outcome is in its process), and the server waits for it, bounded.
        let faulted = matches!(
            t.state,
            srx_driver::messages::EcuStatusState::Fault | srx_driver::messages::EcuStatusState::Estop
        );
        let outcome = if faulted {
            format!(
                "the simulated ECU stopped in {:?} at t = {:.3} s",
                t.state, summary.sim_time_s
            )
        } else if summary.completed {
            "completed".to_string()
        } else {
            "stopped".to_string()
        };
        hub.end_run(&outcome, faulted, None);
        hub.await_end_seen(srx_sim_ecu::live::END_SHOWN_MAX);
    }
    Ok(())
}

/// The experiment's `[arm] joints` are commodity drives (ODrive, MIT mode):
/// serve their emulation ([`srx_sim_ecu::drives`]) with the force sensor
/// and PSD camera nodes, lockstep or (`--clock realtime`) paced by the
/// Syncs' bus stamps.
#[allow(clippy::too_many_arguments)]
fn serve_drives(
    cli: &Cli,
    cfg: &SimConfig,
    mut arm: Box<dyn srx_sim_ecu::drives::EmulatedArm>,
    bus: &mut dyn srx_driver::bus::Bus,
    addr: &BusAddr,
    mode: PhysicsClock,
    grace: std::time::Duration,
    stop: &AtomicBool,
) -> Result<(), Error> {
    if mode == PhysicsClock::Realtime {
        arm.pace_by_wall_clock();
    }
    let nodes: Vec<String> = cfg.arm.joint.iter().map(|j| j.node_id.to_string()).collect();
    tracing::info!(
        "{} on {addr}: two emulated {} drives (nodes {}) with the force sensor and PSD camera nodes ({:?} clock, seed {}, T = {} ms, {} s), waiting for Sync",
        cfg.experiment.name,
        cfg.arm.joints.name(),
        nodes.join(", "),
        mode,
        cli.seed,
        cfg.period_s() * 1e3,
        cfg.experiment.duration_s,
    );
    let summary = srx_sim_ecu::drives::run(bus, &mut *arm, grace, stop)
        .map_err(|e| Error::Running(format!("--bus {addr}: {e}")))?;
    let r = arm.world().truth().r;
    tracing::info!(
        "{}: t = {:.3} s, {} frames in, {} out, {} dropped; r = ({:.4}, {:.4}) m",
        if summary.completed { "done" } else { "stopped" },
        summary.sim_time_s,
        summary.frames_in,
        summary.frames_out,
        summary.send_drops,
        r[0],
        r[1]
    );
    Ok(())
}
