//! `srx-controller`: the controller process.
//!
//! `srx-controller run --bus socketcan:vcan0 --experiment FILE [--clock lockstep|realtime|paced]
//! [--record DIR [--live [ADDR]]] [--dry-run] [--confirm-enable] [--ack-fault NAME]`: the ECU
//! (`srx-sim-ecu` or a real arm) is on the bus already; the controller sends
//! Sync from the first cycle and observes. It resets and enables the arm only
//! on the operator's confirmation: `--confirm-enable`, or, on a terminal, the
//! word `enable` typed at the prompt after it shows the ECU's state, fault
//! code, joint speeds and force reading. Without either (and without
//! `--dry-run`) it says so in one line and exits 1 before sending anything.
//! The confirmation resets the ECU's power-up latch (Fault PowerUp); a latch
//! with another fault code, from an earlier run, needs `--ack-fault NAME`
//! naming it. Then, with the ECU Ready and at rest, the joints still and
//! nobody touching the force sensor, it sends Enable, ramps the torque in,
//! runs the experiment's duration, disables the arm and exits 0. A fault
//! exits 3 with the reason and the reaction (quick stop, torque off or
//! emergency stop); bad input (experiment file, bus) exits 1 with one line;
//! an operator who declines at the prompt, or does not answer within
//! `--confirm-timeout` (60 s), ends the run before it drives anything:
//! "not enabled: ...", exit 5 (so does any run whose arm never reached
//! Enabled: it is never called completed). SIGINT/SIGTERM stop the run
//! cleanly (the arm is disabled), exit 130/143.
//!
//! `srx-controller replay LOG --experiment FILE [--tolerance NM] [--out DIR]
//! [--lenient] [--ack-fault NAME]`: replays a recorded run (candump log,
//! MCAP, or a Vector ASC / BLF, ASAM MDF4, PEAK TRC or python-can CSV capture) through the same loop and law in lockstep and compares the torques
//! with the logged ones (see `srx_app::replay`); exits 0 when they agree
//! within the tolerance, 4 when not, 1 on bad input (log, experiment file,
//! a log of protocol 1.0).
//!
//! `srx-controller sweep --experiment FILE --out DIR [--runs N | --grid N]
//! [--seeds N] [--jobs N] [--friction LO..HI] [--camera-k PCT] [--camera-phi DEG]
//! [--camera-offset V] [--person PCT] [--person-target M] [--nominal]
//! [--duration S] [--heatmap X,Y] [--record RUN]`: runs the experiment many
//! times with perturbed values (see `srx_app::sweep`), in process and in
//! parallel, and writes DIR/sweep.csv, DIR/sweep.parquet and DIR/heatmap.png; exits 0 when it
//! ran, 1 on bad options or input. With `--shard I/N` (or a Slurm array's
//! or a Kubernetes Indexed Job's index from the environment, with
//! `--shard-count N` where the environment has no count) it runs only the
//! runs r with r mod N = I and writes DIR/sweep-shard-I-of-N.parquet;
//! `srx-controller sweep merge --out DIR PATH...` merges any set of shard
//! files (or folders of them) into DIR/sweep.parquet, sweep.csv and the heatmap.
//!
//! `--live [ADDR]` (`run` with `--record`, and `demo`) serves the recording
//! live to Foxglove over its WebSocket protocol (default 127.0.0.1:8765).
//!
//! Exit status (`srx-controller --help` states it): 0 done, 1 an error (one
//! line, `srx-controller: error: ...`), 2 a usage error (one line, `...
//! (see srx-controller COMMAND --help)`), 3 a fault, 4 a replay that
//! deviates, 5 not enabled, 130/143 stopped by SIGINT/SIGTERM (`run`,
//! `demo`, `replay`, `sweep`: the arm disabled and, for the last three,
//! `summary.json` and the files of the part that ran written).
//!
//! Logs go to stderr, filtered by RUST_LOG (default `info`), coloured only
//! on a terminal. A failed write to stdout (a full disk) is one line and
//! exit 1; a closed stdout pipe (`| head`) ends the output quietly and the
//! command keeps its exit status.

use clap::{CommandFactory, Parser, Subcommand, ValueEnum};
use srx_app::verdict::Refusal;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{ClockMode, Confirmation, ControlLaw, NullSink, Outcome, RecordSink};
use srx_controller::last_gasp::{self, LastGasp, LastGaspSink};
use srx_controller::law::config::LawParams;
use srx_controller::paper_law::PaperLaw;
use srx_controller::record::{Recorder, RecorderConfig, RecorderSink, SceneConfig};
use srx_controller::runner::{self, RunSpec};
use srx_controller::wire;
use srx_driver::bus::addr::BusAddr;
use srx_driver::bus::{Bus, SystemClock};
use srx_driver::cli::{OutputError, err_write, errln, outln};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use tracing_subscriber::layer::SubscriberExt as _;
use tracing_subscriber::util::SubscriberInitExt as _;

/// Why a command failed: `main` prints it as one line,
/// `srx-controller: error: ...`, and exits 1 (the other exit statuses are
/// outcomes of a command that ran: a fault, a deviation, a refusal).
#[derive(Debug, thiserror::Error)]
enum Error {
    /// Bad input or what would not open, in words that name the option or
    /// file and the remedy.
    #[error("{0}")]
    Failed(String),
    /// The experiment file.
    #[error(transparent)]
    Config(#[from] srx_arm::experiment::ConfigError),
    /// A demo run.
    #[error(transparent)]
    Demo(#[from] srx_app::demo::DemoError),
    /// A replay.
    #[error(transparent)]
    Replay(#[from] srx_app::replay::ReplayError),
    /// A sweep.
    #[error(transparent)]
    Sweep(#[from] srx_app::sweep::SweepError),
    /// Standard output (a full disk).
    #[error(transparent)]
    Output(#[from] OutputError),
}

impl From<String> for Error {
    fn from(message: String) -> Self {
        Error::Failed(message)
    }
}

impl From<&str> for Error {
    fn from(message: &str) -> Self {
        Error::Failed(message.to_owned())
    }
}

impl Error {
    /// The exit status of a command that failed.
    fn exit_code(&self) -> ExitCode {
        ExitCode::FAILURE
    }
}

const EXIT_STATUS: &str = "\
Exit status:
  0  done (run completed, the arm disabled; replay within the tolerance; sweep ran)
  1  an error: one line on stderr, `srx-controller: error: ...` (bad input, a bus or file that would not open)
  2  a usage error (an unknown option, a missing or bad argument): one line on stderr,
     `srx-controller: error: ... (see srx-controller COMMAND --help)`
  3  a run or demo experiment ended in a fault
  4  replay: the torques deviate from the log beyond the tolerance
  5  run: not enabled: the operator declined or did not answer at the prompt, or the arm
     never reached Enabled (\"not enabled: ...\" on stderr; never called completed)
  130, 143  run, demo, replay, sweep: stopped by SIGINT or SIGTERM (the arm disabled, the files and
     summary.json of the part that ran written, outcome \"stopped by signal\")";

/// Exit code of a run that ended in a fault.
const EXIT_FAULT: u8 = srx_app::verdict::EXIT_FAULT;
/// Exit code of a replay whose torques deviate from the log (or that could
/// not replay every logged cycle).
const EXIT_DEVIATION: u8 = 4;

/// The human-guided manipulation controller for the SRX-4CH arm over CAN.
#[derive(Parser)]
#[command(version, about, after_help = EXIT_STATUS)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one experiment against the ECU on the bus.
    Run(RunArgs),
    /// Run the paper's two experiments with the simulated ECU in this process
    /// (memory bus; no CAN hardware or setup needed).
    ///
    /// Writes OUT/<name>/ for each experiment (visual-tracking and setpoint, or
    /// the --experiment files), each with run.mcap (Foxglove), bus.log
    /// (candump -L), summary.json and the figures (PNG, SVG). Lockstep (the
    /// default) is deterministic and as fast as the machine; --clock realtime
    /// runs at wall-clock pace, and --person browser lets you guide the arm.
    Demo(DemoArgs),
    /// Re-run the controller offline over a recorded run and compare its torques.
    ///
    /// Reads LOG (a candump -L log, our MCAP recording, or an ASC, BLF, TRC, python-can CSV or MF4 capture), plays the ECU's side
    /// of it to the real period loop and law (lockstep), and compares every
    /// TorqueCmd the replay sends with the logged one. Prints the largest
    /// deviation per joint and where; exits 0 when every logged cycle was
    /// replayed within the tolerance, 4 when not, 1 on bad input.
    Replay(ReplayArgs),
    /// Run one experiment many times with perturbed values, on all cores,
    /// and count its acceptance criteria: sweep.csv and heatmap.png.
    ///
    /// Each run is the experiment file with one set of perturbations applied
    /// to its parsed values, run in process like `demo` (lockstep,
    /// deterministic) but with nothing recorded and no figures, then checked
    /// against the acceptance criteria of its scenario (experiment 1's for a
    /// human-robot law, experiment 2's for robot-human). The axes and their
    /// default ranges: the noise seed; the plant's true friction (viscous
    /// and Coulomb, one factor, 0.5x..2x, log-uniform); the controller's
    /// camera calibration estimate (k +/-10 %, phi +/-3 deg, offset +/-0.2 V
    /// on each axis: the simulated camera stays true); the model person
    /// (stiffness, damping, reaction delay and approach speed, each x(1 +/- 0.3),
    /// and the point it guides or pulls to moved within 2 cm). A
    /// Cartesian-space law (experiment 2) does not use the camera.
    ///
    /// Writes OUT/sweep.csv (one row per run: every perturbation value, every
    /// metric, pass/fail per criterion and overall; the same for any --jobs)
    /// and OUT/heatmap.png (.svg: the success rate over two axes), and prints
    /// the success rates, the worst run and the wall time. Exits 0 when the
    /// sweep ran (whatever its success rate), 1 on bad options or input.
    Sweep(SweepArgs),
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct SweepArgs {
    /// `merge`: the shards' tables into one.
    #[command(subcommand)]
    cmd: Option<SweepCmd>,
    /// The experiment file (TOML) to perturb and run.
    #[arg(long, value_name = "FILE", required = true)]
    experiment: Option<PathBuf>,
    /// Output folder for sweep.csv, sweep.parquet and heatmap.png (created).
    #[arg(long, value_name = "DIR", required = true)]
    out: Option<PathBuf>,
    /// Random design: this many perturbation sets, every axis drawn within
    /// its range [default: 200].
    #[arg(long, value_name = "N")]
    runs: Option<usize>,
    /// Grid design instead: N x N points over the heatmap's two axes, evenly
    /// across their ranges (geometric for factors), the other axes drawn at random.
    #[arg(long, value_name = "N")]
    grid: Option<usize>,
    /// Noise seeds per perturbation set (runs = sets x seeds).
    #[arg(long, value_name = "N", default_value_t = 1)]
    seeds: usize,
    /// Base seed: run r has noise seed SEED + r, set i is drawn from stream i of SEED.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads [default: all cores].
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Range of the factor on the plant's true viscous and Coulomb friction, LO..HI
    /// (or one value), drawn log-uniform.
    #[arg(long, value_name = "LO..HI", default_value = "0.5..2")]
    friction: String,
    /// Half-width of the error of the controller's camera scale k estimate [%].
    #[arg(long, value_name = "PCT", default_value_t = 10.0)]
    camera_k: f64,
    /// Half-width of the error of the controller's camera angle phi estimate [deg].
    #[arg(long, value_name = "DEG", default_value_t = 3.0)]
    camera_phi: f64,
    /// Half-width of the error of the controller's camera offset estimate, each axis [V].
    #[arg(long, value_name = "V", default_value_t = 0.2)]
    camera_offset: f64,
    /// Half-width of the factors on the person's stiffness, damping, reaction
    /// delay and approach speed [%].
    #[arg(long, value_name = "PCT", default_value_t = 30.0)]
    person: f64,
    /// Radius of the disc the person's target (or intended point) is moved within [m].
    #[arg(long, value_name = "M", default_value_t = 0.02)]
    person_target: f64,
    /// No perturbation: every range zero, only the noise seeds vary.
    #[arg(long)]
    nominal: bool,
    /// Run this long instead of the file's experiment.duration_s [s].
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// The heatmap's axes X,Y, of: friction, camera-k, camera-phi,
    /// camera-offset-x, camera-offset-y, person-stiffness, person-damping,
    /// person-delay, person-speed, person-target-x, person-target-y
    /// [default: friction,camera-k for an image-space law, friction,person-stiffness
    /// for a Cartesian one].
    #[arg(long, value_name = "X,Y")]
    heatmap: Option<String>,
    /// Random design: cells per heatmap axis.
    #[arg(long, value_name = "N", default_value_t = 5)]
    bins: usize,
    /// Instead of the sweep: run only its run RUN (same options, same
    /// perturbation and seed) recorded like `demo` (run.mcap, bus.log,
    /// summary.json, figures) into OUT/run-RUN/, to look into it.
    #[arg(long, value_name = "RUN")]
    record: Option<usize>,
    /// Run only shard I of N of the sweep: the runs r with r mod N = I (of
    /// the whole sweep's plan, so the rows are the same whatever the
    /// sharding), written as OUT/sweep-shard-I-of-N.parquet for `sweep
    /// merge`. Without it, a Slurm array task's SLURM_ARRAY_TASK_ID (less
    /// SLURM_ARRAY_TASK_MIN) of SLURM_ARRAY_TASK_COUNT, or a Kubernetes
    /// Indexed Job's JOB_COMPLETION_INDEX of --shard-count, when set.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// The number of shards where the environment gives only the index
    /// (JOB_COMPLETION_INDEX: the Job's completions).
    #[arg(long, value_name = "N")]
    shard_count: Option<usize>,
}

#[derive(clap::Subcommand)]
enum SweepCmd {
    /// Merge shard tables (sweep-shard-I-of-N.parquet files, or folders of
    /// them) into OUT/sweep.parquet, OUT/sweep.csv and OUT/heatmap.png, as
    /// one unsharded sweep writes them; prints the success rates.
    Merge {
        /// Output folder (created).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Shard files, or folders holding them.
        #[arg(value_name = "PATH", required = true)]
        inputs: Vec<PathBuf>,
    },
}

#[derive(clap::Args)]
struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Seed of the simulated sensors' noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Run only the experiment of this name (of the shipped ones, or of the --experiment files).
    #[arg(long)]
    only: Option<String>,
    /// Run this experiment file instead of the shipped ones (repeatable; no rebuild needed).
    #[arg(long = "experiment", value_name = "FILE")]
    experiments: Vec<PathBuf>,
    /// How cycles are paced: lockstep (deterministic, fast), realtime
    /// (wall-clock pace, physics on wall time) or paced (wall-clock pace,
    /// lockstep physics: a stalled machine pauses the run).
    #[arg(long, value_enum, default_value_t = Clock::Lockstep)]
    clock: Clock,
    /// Serve the run live to Foxglove: a Foxglove WebSocket server
    /// (subprotocol foxglove.websocket.v1 or its current name foxglove.sdk.v1) on ADDR (HOST:PORT or PORT; without a value
    /// 127.0.0.1:8765, port 0 for any free one) that streams every channel
    /// run.mcap gets. In Foxglove: Open connection > Foxglove WebSocket >
    /// ws://ADDR. A slow viewer loses messages (counted), never the run.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    live: Option<String>,
    /// With --person browser: --clock realtime or paced.
    #[command(flatten)]
    person: srx_sim_ecu::live::PersonArgs,
    /// Authenticate TorqueCmd and ControllerCmd (SecOC-style, AES-128-CMAC)
    /// with the 128-bit key in FILE: 32 hex digits, a file that group and
    /// others cannot read (chmod 600). The ECU must hold the same key.
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
}

#[derive(clap::Args)]
struct ReplayArgs {
    /// The recorded run: candump -L, MCAP, Vector ASC or BLF, ASAM MDF4, PEAK TRC or python-can CSV (detected by its first bytes).
    log: PathBuf,
    /// The experiment file whose [experiment] and [controller] (law, limits) to replay with.
    #[arg(long)]
    experiment: PathBuf,
    /// Largest allowed |tau_replayed - tau_logged| per joint and cycle [N m]
    /// (default: one raw step of TorqueCmd.Tau).
    #[arg(long, default_value_t = srx_app::replay::DEFAULT_TOLERANCE_NM)]
    tolerance: f64,
    /// Write summary.json, the figures, replay.json and the replayed run.mcap and bus.log here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skip and count bad lines, bad MCAP messages and undecodable frames; accept a truncated MCAP.
    #[arg(long)]
    lenient: bool,
    /// The ECU fault code the recorded run acknowledged with its --ack-fault.
    #[arg(long, value_name = "NAME")]
    ack_fault: Option<String>,
}

#[derive(clap::Args)]
struct RunArgs {
    /// The bus: socketcan:IFACE (vcan0, can0).
    #[arg(long)]
    bus: String,
    /// The experiment file (TOML): [experiment] and [controller] are read.
    #[arg(long)]
    experiment: PathBuf,
    /// How cycles are paced.
    #[arg(long, value_enum, default_value_t = Clock::Realtime)]
    clock: Clock,
    /// Record every frame and every cycle into this folder (MCAP and candump).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Serve the run live to Foxglove: a Foxglove WebSocket server
    /// (subprotocol foxglove.websocket.v1 or its current name foxglove.sdk.v1) on ADDR (HOST:PORT or PORT; without a value
    /// 127.0.0.1:8765, port 0 for any free one) that streams every channel
    /// run.mcap gets (needs --record). In Foxglove: Open connection > Foxglove WebSocket >
    /// ws://ADDR. A slow viewer loses messages (counted), never the run.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    live: Option<String>,
    /// Compute and record everything, but never send TorqueCmd or ControllerCmd.
    #[arg(long)]
    dry_run: bool,
    /// The operator confirms enabling the arm: reset the ECU's power-up latch
    /// and enable once it is Ready, at rest and untouched. Without it, a
    /// terminal prompt asks (type `enable`); without a terminal the run
    /// refuses to start. Only with the arm's emergency stop at hand.
    #[arg(long)]
    confirm_enable: bool,
    /// How long the terminal prompt waits for `enable` [s]: no answer by
    /// then ends the run, not enabled (exit 5).
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    confirm_timeout: f64,
    /// Acknowledge the ECU's latched fault code NAME (e.g. CommandTimeout,
    /// EmergencyStop) from an earlier run, so that the confirmation resets it.
    /// Find the cause first.
    #[arg(long, value_name = "NAME")]
    ack_fault: Option<String>,
    /// Authenticate TorqueCmd and ControllerCmd (SecOC-style, AES-128-CMAC)
    /// with the 128-bit key in FILE: 32 hex digits, a file that group and
    /// others cannot read (chmod 600). The ECU must hold the same key.
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
}

/// The key of `--key`, or none.
fn load_key(path: Option<&std::path::Path>) -> Result<Option<srx_driver::secoc::Key>, Error> {
    path.map(|p| srx_driver::secoc::Key::load(p).map_err(|e| Error::Failed(format!("--key: {e}"))))
        .transpose()
}

#[derive(Clone, Copy, ValueEnum)]
enum Clock {
    /// Send the next Sync as soon as the command is out (simulated ECU).
    Lockstep,
    /// Absolute period boundaries on the monotonic clock (real arm, realtime sim).
    Realtime,
    /// Lockstep physics, one Sync per wall-clock period (simulated ECU with
    /// --clock lockstep): wall-clock pace for a person in the loop, where a
    /// stalled machine pauses the run instead of losing frames.
    Paced,
}

fn main() -> ExitCode {
    use std::io::IsTerminal;
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // The pointer to the help names the subcommand the error is about.
            let command = std::env::args()
                .nth(1)
                .filter(|a| Cli::command().find_subcommand(a).is_some());
            return srx_driver::cli::usage_exit("srx-controller", &e, command.as_deref());
        }
    };
    // A sweep's runs report their faults in sweep.csv; hundreds of runs'
    // log lines would bury its summary.
    // The Foxglove server's own lines (the inner address behind our proxy,
    // each client) would put a second address beside the one we print.
    let default_filter = if matches!(cli.command, Cmd::Sweep(_)) {
        "off"
    } else {
        "info,foxglove=warn"
    };
    tracing_subscriber::fmt()
        // A log line never continues the progress bar's line.
        .with_writer(srx_app::demo::LogLines)
        .with_ansi(std::io::stderr().is_terminal())
        // Its report of a failed write is an eprintln!, which panics on a
        // full or closed stderr; a lost log line is not worth a crash.
        .log_internal_errors(false)
        .finish()
        .with(srx_app::log_filter::from_env(default_filter))
        .init();
    let result = match cli.command {
        Cmd::Run(a) => run(a),
        Cmd::Demo(a) => demo(a),
        Cmd::Replay(a) => replay(a),
        Cmd::Sweep(a) => sweep(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            errln(&format!("srx-controller: error: {e}"));
            e.exit_code()
        }
    }
}

/// One line to stdout. A write error (a full disk: `> /dev/full`) is an
/// error line and exit 1; a closed pipe (`| head`) ends the output quietly
/// and the command keeps its exit status (see `srx_driver::cli`).
fn out(text: &str) -> Result<(), Error> {
    match outln(text) {
        Ok(()) | Err(OutputError::Closed) => Ok(()),
        Err(e) => Err(e.into()),
    }
}

fn open_bus(addr: &str) -> Result<Box<dyn Bus>, Error> {
    let parsed = BusAddr::parse(addr).map_err(|e| Error::Failed(format!("--bus: {e}")))?;
    if let BusAddr::Mem(_) = parsed {
        return Err(Error::Failed(format!(
            "--bus {addr}: a memory bus exists only inside one process, so no ECU can be on it; use socketcan:IFACE"
        )));
    }
    parsed
        .open(Arc::new(SystemClock))
        .map_err(|e| Error::Failed(format!("--bus {addr}: {e}")))
}

/// `--live ADDR`: HOST:PORT, or a port alone (on the loopback).
fn live_addr(s: &str) -> Result<SocketAddr, Error> {
    if let Ok(port) = s.parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    s.parse().map_err(|_| {
        Error::Failed(format!(
            "--live {s}: not an address; give HOST:PORT (127.0.0.1:8765) or a port (8765)"
        ))
    })
}

/// The recorder writing `run.mcap` and `bus.log` into `dir`, and the loop's
/// sink over it; the scene of `cfg`'s arm and law; live on `live`.
fn open_recorder(
    dir: &Path,
    iface: &str,
    clock: ClockMode,
    cfg: &ControllerConfig,
    params: &LawParams,
    live: Option<SocketAddr>,
) -> Result<(Recorder, Box<dyn RecordSink>), Error> {
    let mut rc = RecorderConfig::new(dir);
    rc.iface = iface.to_string();
    // Lockstep runs are simulations: completeness matters more than time.
    rc.lossless = clock == ClockMode::Lockstep;
    rc.scene = Some(SceneConfig::new(
        &cfg.controller.arm,
        &cfg.controller.camera,
        params,
        cfg.experiment.duration_s,
        None,
    ));
    rc.live = live;
    // The bus clock of `run` is the system clock (wall time) already.
    let rec = Recorder::start(rc).map_err(|e| Error::Failed(format!("--record {}: {e}", dir.display())))?;
    if let Some(addr) = rec.live_addr() {
        eprintln!("srx-controller: live in Foxglove at ws://{addr} (Open connection > Foxglove WebSocket)");
    }
    let sink = Box::new(RecorderSink::new(rec.handle()));
    Ok((rec, sink))
}

/// `--ack-fault NAME` as an EcuStatus FaultCode.
fn ack_fault(name: Option<&str>) -> Result<Option<u8>, Error> {
    let Some(name) = name else { return Ok(None) };
    match wire::fault_code_of(name) {
        Some(0) | None => Err(Error::Failed(format!(
            "--ack-fault {name}: not an ECU fault code to acknowledge; one of: {}",
            wire::FAULT_CODES
                .iter()
                .filter(|(c, _)| *c != 0)
                .map(|(_, n)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        ))),
        Some(c) => Ok(Some(c)),
    }
}

/// The terminal prompt: shows what the loop sees, asks for `enable`.
/// Anything else, no answer within `wait`, or the end of the input stops the
/// run before it drives anything (`refused` says why).
fn prompt(
    conf: Arc<Confirmation>,
    stop: Arc<AtomicBool>,
    refused: Arc<std::sync::Mutex<Option<Refusal>>>,
    ack: Option<u8>,
    wait: std::time::Duration,
) {
    use std::io::BufRead;
    let t0 = std::time::Instant::now();
    // Wait for the ECU's status (or show what there is after 2 s).
    let view = loop {
        if let Some(v) = conf.view()
            && (v.ecu.is_some() || t0.elapsed() > std::time::Duration::from_secs(2))
        {
            break Some(v);
        }
        if stop.load(std::sync::atomic::Ordering::Acquire) || t0.elapsed() > std::time::Duration::from_secs(10) {
            break conf.view();
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    let mut text = String::from("srx-controller: before enabling the arm:\n");
    match view.and_then(|v| v.ecu) {
        None => text.push_str("  ECU: no valid EcuStatus (0x300) received\n"),
        Some(e) => {
            text.push_str(&format!(
                "  ECU: {:?}, fault code {} ({}), {}\n",
                e.state,
                e.fault_code,
                wire::fault_code_name(e.fault_code),
                if e.at_rest { "at rest" } else { "MOVING" }
            ));
            let latched = matches!(e.state, wire::EcuState::Fault | wire::EcuState::Estop);
            if latched && e.fault_code != srx_controller::safety::FAULT_POWER_UP && ack != Some(e.fault_code) {
                text.push_str(&format!(
                    "  the ECU is latched with {name} from before: find its cause; rerun with --ack-fault {name} to reset it\n",
                    name = wire::fault_code_name(e.fault_code)
                ));
            }
        }
    }
    if let Some(v) = view {
        text.push_str(&format!(
            "  joint speeds: {:+.3} {:+.3} rad/s; force: {:+.1} {:+.1} N ({:?})\n",
            v.qd[0], v.qd[1], v.force[0], v.force[1], v.force_status
        ));
    }
    text.push_str(&format!(
        "type 'enable' and Enter within {:.0} s to reset and enable the arm (emergency stop at hand), anything else to stop: ",
        wait.as_secs_f64()
    ));
    err_write(&text);
    // The answer is read on a thread of its own, so that no answer ends the
    // run too (the reader stays blocked on the terminal until the process ends).
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::Builder::new()
        .name("srx-prompt-read".into())
        .spawn(move || {
            let mut line = String::new();
            let answer = match std::io::stdin().lock().read_line(&mut line) {
                Ok(0) | Err(_) => None,
                Ok(_) => Some(line.trim().to_string()),
            };
            let _ = tx.send(answer);
        });
    let refusal = match reader.ok().and_then(|_| rx.recv_timeout(wait).ok()) {
        Some(Some(answer)) if answer == "enable" => {
            conf.confirm();
            return;
        }
        Some(Some(answer)) => Refusal::Declined(answer),
        Some(None) => Refusal::NoInput,
        None => Refusal::Unanswered(wait),
    };
    if stop.load(std::sync::atomic::Ordering::Acquire) {
        return;
    }
    errln(&format!("\nsrx-controller: not enabled: {refusal}; stopping"));
    if let Ok(mut r) = refused.lock() {
        *r = Some(refusal);
    }
    stop.store(true, std::sync::atomic::Ordering::Release);
}

fn run(a: RunArgs) -> Result<ExitCode, Error> {
    use std::io::IsTerminal;
    let ack = ack_fault(a.ack_fault.as_deref())?;
    let key = load_key(a.key.as_deref())?;
    let interactive = !a.dry_run && !a.confirm_enable;
    if interactive && !std::io::stdin().is_terminal() {
        return Err(
            "enabling the arm needs the operator's confirmation: pass --confirm-enable (with the arm's emergency stop at hand), run on a terminal to be asked, or use --dry-run; nothing was sent"
                .into(),
        );
    }
    let cfg = ControllerConfig::load(&a.experiment)?;
    for w in &cfg.warnings {
        errln(&format!("srx-controller: {w}"));
    }
    let clock = match a.clock {
        Clock::Lockstep => ClockMode::Lockstep,
        Clock::Realtime => ClockMode::Realtime,
        Clock::Paced => ClockMode::Paced,
    };
    let tracking = cfg.law()?;
    let params = *tracking.params();
    let law: Box<dyn ControlLaw> = Box::new(PaperLaw::new(tracking));
    let live = a.live.as_deref().map(live_addr).transpose()?;
    if live.is_some() && a.record.is_none() {
        return Err("--live streams what the recording gets: give --record DIR too".into());
    }
    let bus = open_bus(&a.bus)?;
    let (recorder, sink): (Option<Recorder>, Box<dyn RecordSink>) = match &a.record {
        None => (None, Box::new(NullSink)),
        Some(dir) => {
            let (r, s) = open_recorder(dir, bus.name(), clock, &cfg, &params, live)?;
            (Some(r), s)
        }
    };
    // The last gasp: EmergencyStop and zero torque on a bus endpoint of its own,
    // from a panic or a second signal (a dry run never sends).
    let gasp = if a.dry_run {
        None
    } else {
        let g = LastGasp::with_auth(
            open_bus(&a.bus)?,
            key.as_ref().map(srx_driver::secoc::Authenticator::new),
        );
        last_gasp::install_panic_hook(g.clone());
        Some(g)
    };
    let sink: Box<dyn RecordSink> = match &gasp {
        Some(g) => Box::new(LastGaspSink::new(sink, g.clone())),
        None => sink,
    };
    let stop_request = Arc::new(srx_app::stop::StopRequest::new());
    let stop = stop_request.flag().clone();
    // The first signal asks the loop to stop (it disables the arm at the end
    // of its cycle); a second one, if the loop is stuck, sends EmergencyStop
    // and zero torque from here and ends the process (exit 1).
    let mut signals = signal_hook::iterator::Signals::new([signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM])
        .map_err(|e| Error::Failed(format!("cannot install the signal handler: {e}")))?;
    {
        let (stop, gasp) = (stop_request.clone(), gasp.clone());
        std::thread::Builder::new()
            .name("srx-signals".into())
            .spawn(move || {
                for (n, sig) in signals.forever().enumerate() {
                    if n == 0 {
                        stop.request(sig);
                        errln(&format!("srx-controller: signal {sig}: stopping (a second signal stops at once)"));
                        continue;
                    }
                    let sent = gasp.as_ref().map_or(0, |g| g.fire());
                    errln(&format!(
                        "srx-controller: second signal {sig}: sent EmergencyStop and zero torque ({sent} frames), exiting"
                    ));
                    std::process::exit(1);
                }
            })
            .map_err(|e| Error::Failed(format!("cannot start the signal thread: {e}")))?;
    }
    let mut spec = RunSpec::new(&cfg, clock, a.dry_run);
    spec.loop_cfg.confirmed = a.confirm_enable;
    spec.loop_cfg.ack_fault = ack;
    spec.loop_cfg.auth = key;
    let refused: Arc<std::sync::Mutex<Option<Refusal>>> = Arc::default();
    if interactive {
        let conf = Arc::new(Confirmation::new());
        spec.confirmation = Some(conf.clone());
        let (stop, refused) = (stop.clone(), refused.clone());
        let wait = std::time::Duration::from_secs_f64(a.confirm_timeout.max(0.0));
        std::thread::Builder::new()
            .name("srx-prompt".into())
            .spawn(move || prompt(conf, stop, refused, ack, wait))
            .map_err(|e| Error::Failed(format!("cannot start the prompt thread: {e}")))?;
    }
    tracing::info!(
        experiment = %cfg.experiment.name,
        bus = %a.bus,
        cycles = spec.loop_cfg.cycles,
        rate_hz = cfg.experiment.rate_hz,
        dry_run = a.dry_run,
        authenticated = key.is_some(),
        "starting"
    );
    let result = match runner::spawn(spec, bus, law, sink, stop).and_then(|h| h.join()) {
        Ok(r) => r,
        Err(e) => {
            // The panic hook has fired already if the loop panicked; firing is once.
            let sent = gasp.as_ref().map_or(0, |g| g.fire());
            return Err(Error::Failed(format!(
                "{e}; sent EmergencyStop and zero torque ({sent} frames)"
            )));
        }
    };
    // A stdout that fails must not skip finishing the recording: the first
    // write error is kept and returned at the end.
    let mut out_error: Option<Error> = None;
    let mut say = |text: &str| {
        if let Err(e) = out(text) {
            out_error.get_or_insert(e);
        }
    };
    say(&result.stats.to_string());
    if let Some(r) = recorder {
        match r.finish() {
            Ok(summary) => say(&format!(
                "recorded {} frames and {} states ({} dropped) into {}{}{}",
                summary.frames,
                summary.states,
                summary.dropped,
                summary
                    .files
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                summary
                    .live
                    .map(|l| format!("; live: {} messages sent, live_dropped {}", l.sent, l.dropped))
                    .unwrap_or_default(),
                // The completeness claim, exact: what the bus delivered is
                // recorded; what its full receive queue dropped is counted.
                match result.stats.receive_drops {
                    Some(0) => "; every frame the bus delivered is recorded, none dropped before reading".to_string(),
                    Some(d) => format!(
                        "; every frame the bus delivered is recorded, but it dropped {d} before the controller read them (receive queue full, SO_RXQ_OVFL)"
                    ),
                    None => String::new(),
                }
            )),
            Err(e) => errln(&format!("srx-controller: recording: {e}")),
        }
    }
    let refusal = refused.lock().ok().and_then(|r| r.clone());
    let verdict = srx_app::verdict::verdict(&result, refusal.as_ref(), stop_request.exit_code(), a.dry_run);
    let code = match result.outcome {
        _ if verdict.exit == srx_app::verdict::EXIT_NOT_ENABLED => {
            errln(&format!("srx-controller: {}", verdict.outcome));
            ExitCode::from(verdict.exit)
        }
        Outcome::Completed => {
            say(&format!("run completed: {} cycles", result.stats.cycles));
            ExitCode::SUCCESS
        }
        Outcome::Stopped => {
            say(&format!(
                "run {} after {} cycles; arm disabled",
                verdict.outcome, result.stats.cycles
            ));
            ExitCode::from(verdict.exit)
        }
        Outcome::Faulted(f) => {
            let r = f.reaction();
            errln(&format!(
                "srx-controller: fault at cycle {}: {f}; reaction: {} (ControllerCmd {:?}), zero torque",
                result.fault_cycle.unwrap_or(result.last_cycle),
                r.name(),
                r.command()
            ));
            ExitCode::from(EXIT_FAULT)
        }
    };
    match out_error {
        // A fault or a refusal keeps its own exit status; the output error is said too.
        Some(e) if code == ExitCode::SUCCESS => Err(e),
        Some(e) => {
            errln(&format!("srx-controller: error: {e}"));
            Ok(code)
        }
        None => Ok(code),
    }
}

/// SIGINT/SIGTERM stop the demo's, the replay's and the sweep's runs like a
/// fault (see `srx_app::stop`); the exit status is then 128 + the signal.
fn signal_stop() -> Result<Arc<srx_app::stop::StopRequest>, Error> {
    let stop = Arc::new(srx_app::stop::StopRequest::new());
    srx_app::stop::on_signals(stop.clone(), "srx-controller")
        .map_err(|e| Error::Failed(format!("cannot install the signal handler: {e}")))?;
    Ok(stop)
}

/// `srx-controller demo`: both experiments, a progress bar on a terminal, a table at the end.
/// The largest experiment file `--experiment` reads.
const MAX_EXPERIMENT_BYTES: u64 = 1 << 20;

/// An experiment file for the demo. Its text and name live as long as the
/// process (read once at start-up, a few kilobytes each).
fn experiment_file(path: &Path) -> Result<srx_app::demo::BuiltinExperiment, Error> {
    use std::io::Read;
    let shown = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| Error::Failed(format!("--experiment {shown}: {e}")))?;
    let mut text = String::new();
    file.take(MAX_EXPERIMENT_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| Error::Failed(format!("--experiment {shown}: {e}")))?;
    if text.len() as u64 > MAX_EXPERIMENT_BYTES {
        return Err(Error::Failed(format!(
            "--experiment {shown}: larger than {MAX_EXPERIMENT_BYTES} bytes; is it an experiment file?"
        )));
    }
    let cfg = ControllerConfig::parse(&text, path)?;
    let name = cfg.experiment.name.clone();
    if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
        return Err(Error::Failed(format!(
            "{shown}: [experiment] name {name:?} cannot name an output folder"
        )));
    }
    Ok(srx_app::demo::BuiltinExperiment {
        name: Box::leak(name.into_boxed_str()),
        file: Box::leak(shown.into_boxed_str()),
        text: Box::leak(text.into_boxed_str()),
    })
}

fn demo(a: DemoArgs) -> Result<ExitCode, Error> {
    use srx_app::demo::{self, DemoOptions, Progress};
    use std::io::IsTerminal;
    let available: Vec<demo::BuiltinExperiment> = if a.experiments.is_empty() {
        demo::EXPERIMENTS.to_vec()
    } else {
        let mut v: Vec<demo::BuiltinExperiment> = Vec::new();
        for p in &a.experiments {
            let e = experiment_file(p)?;
            if let Some(prev) = v.iter().find(|x| x.name == e.name) {
                return Err(Error::Failed(format!(
                    "--experiment {} and {}: both are named {:?}, and would write the same folder",
                    prev.file, e.file, e.name
                )));
            }
            v.push(e);
        }
        v
    };
    let only = a.only.as_deref();
    let chosen: Vec<_> = available.iter().filter(|e| only.is_none_or(|o| o == e.name)).collect();
    if chosen.is_empty() {
        let names: Vec<_> = available.iter().map(|e| e.name).collect();
        return Err(Error::Failed(format!(
            "--only {}: no such experiment (choose one of: {})",
            only.unwrap_or(""),
            names.join(", ")
        )));
    }
    let clock = match a.clock {
        Clock::Lockstep => ClockMode::Lockstep,
        Clock::Realtime => ClockMode::Realtime,
        Clock::Paced => ClockMode::Paced,
    };
    let browser = a.person.browser().is_some();
    if browser && !clock.paces() {
        return Err("--person browser needs --clock realtime or --clock paced: a person moves in wall time".into());
    }
    let opts = DemoOptions {
        seed: a.seed,
        clock,
        browser_person: a.person.browser(),
        start_now: a.person.start_now,
        live: a.live.as_deref().map(live_addr).transpose()?,
        key: load_key(a.key.as_deref())?,
    };
    if browser {
        errln(&format!(
            "srx-controller: open http://{}/ in a browser{}",
            a.person.http,
            if a.person.start_now {
                " and grab the end effector with the mouse"
            } else {
                ", press Start, and grab the end effector with the mouse"
            }
        ));
    }
    let tty = std::io::stderr().is_terminal();
    let stop = signal_stop()?;
    let mut summaries = Vec::new();
    for exp in chosen {
        if stop.signal().is_some() {
            break;
        }
        let dir = a.out.join(exp.name);
        let progress = Arc::new(Progress::default());
        let cycles = demo::total_cycles(exp)?;
        let done = Arc::new(AtomicBool::new(false));
        let bar = tty.then(|| {
            let (p, d, name) = (progress.clone(), done.clone(), exp.name);
            std::thread::spawn(move || demo::progress_bar(name, &p, cycles, &d))
        });
        let result = demo::run_experiment_until(exp, &dir, &opts, progress, &stop);
        done.store(true, std::sync::atomic::Ordering::Release);
        if let Some(b) = bar {
            let _ = b.join();
        }
        let summary = result.map_err(|e| Error::Failed(format!("demo {}: {e}", exp.name)))?;
        if !tty {
            errln(&format!(
                "demo {}: done in {:.1} s, {}",
                exp.name,
                summary.wall_time_s,
                dir.display()
            ));
        }
        summaries.push(summary);
    }
    out(&demo::table(&summaries))?;
    if let Some(code) = stop.exit_code() {
        errln(&format!(
            "srx-controller: demo stopped by {}: the arm disabled; the files hold the part that ran",
            stop.signal_name().unwrap_or_default()
        ));
        return Ok(ExitCode::from(code));
    }
    let failed = summaries.iter().any(|s| s.outcome != "completed");
    Ok(if failed {
        ExitCode::from(EXIT_FAULT)
    } else {
        ExitCode::SUCCESS
    })
}

/// `srx-controller replay`: the comparison on stdout, exit 4 when it fails.
fn replay(a: ReplayArgs) -> Result<ExitCode, Error> {
    use srx_app::replay::{self, ReplayOptions};
    let opts = ReplayOptions {
        log: a.log,
        experiment: a.experiment,
        tolerance_nm: a.tolerance,
        out: a.out,
        lenient: a.lenient,
        ack_fault: ack_fault(a.ack_fault.as_deref())?,
    };
    let stop = signal_stop()?;
    let report = replay::replay_until(&opts, &stop)?;
    out(&report.to_string())?;
    if let Some(dir) = &opts.out {
        out(&format!("wrote {}", dir.display()))?;
    }
    if let Some(code) = stop.exit_code() {
        return Ok(ExitCode::from(code));
    }
    Ok(if report.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_DEVIATION)
    })
}

/// `--friction LO..HI` or `--friction X`.
fn friction_range(s: &str) -> Result<(f64, f64), Error> {
    let num = |v: &str| v.trim().parse::<f64>().ok();
    let parsed = match s.split_once("..") {
        Some((lo, hi)) => num(lo).zip(num(hi)),
        None => num(s).map(|x| (x, x)),
    };
    parsed.ok_or_else(|| Error::Failed(format!("--friction {s}: give LO..HI (0.5..2) or one factor (1.5)")))
}

/// `--heatmap X,Y`.
fn heatmap_axes(s: &str) -> Result<(srx_app::sweep::Axis, srx_app::sweep::Axis), Error> {
    use srx_app::sweep::Axis;
    let names = || Axis::ALL.iter().map(|a| a.name()).collect::<Vec<_>>().join(", ");
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| Error::Failed(format!("--heatmap {s}: give two axes X,Y (friction,camera-k)")))?;
    let axis = |n: &str| {
        Axis::parse(n.trim())
            .ok_or_else(|| Error::Failed(format!("--heatmap {s}: no axis {:?}; one of: {}", n.trim(), names())))
    };
    Ok((axis(x)?, axis(y)?))
}

/// `srx-controller sweep`: the summary on stdout, the files in --out.
fn sweep(a: SweepArgs) -> Result<ExitCode, Error> {
    use srx_app::sweep::{self, Design, Ranges, Shard, SweepOptions};
    use std::io::IsTerminal;
    if let Some(SweepCmd::Merge { out: dir, inputs }) = &a.cmd {
        let merged = sweep::merge_shards(inputs, dir)?;
        out(&merged.text())?;
        return Ok(ExitCode::SUCCESS);
    }
    let (Some(experiment), Some(out_dir)) = (a.experiment.clone(), a.out.clone()) else {
        return Err("sweep: give --experiment FILE and --out DIR (or `sweep merge`)".into());
    };
    let shard = match &a.shard {
        Some(s) => Some(Shard::parse(s).map_err(sweep::SweepError::from)?),
        None => Shard::from_env(|k| std::env::var(k).ok(), a.shard_count).map_err(sweep::SweepError::from)?,
    };
    let design = match (a.runs, a.grid) {
        (Some(_), Some(_)) => return Err("--runs and --grid: choose one design".into()),
        (_, Some(n)) => Design::Grid { n },
        (runs, None) => Design::Random {
            sets: runs.unwrap_or(200),
        },
    };
    let ranges = if a.nominal {
        Ranges::nominal()
    } else {
        Ranges {
            friction: friction_range(&a.friction)?,
            camera_k_pct: a.camera_k,
            camera_phi_deg: a.camera_phi,
            camera_offset_v: a.camera_offset,
            person_pct: a.person,
            person_target_m: a.person_target,
        }
    };
    let opts = SweepOptions {
        design,
        seeds: a.seeds,
        seed: a.seed,
        ranges,
        jobs: a
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
        duration_s: a.duration,
        heatmap: a.heatmap.as_deref().map(heatmap_axes).transpose()?,
        bins: a.bins,
        out: out_dir,
        progress: std::io::stderr().is_terminal(),
        shard,
    };
    opts.validate()?;
    let text = srx_arm::experiment::read_text(&experiment)?;
    let cfg = ControllerConfig::parse(&text, &experiment)?;
    for w in &cfg.warnings {
        errln(&format!("srx-controller: {w}"));
    }
    let stop = signal_stop()?;
    if let Some(index) = a.record {
        let (summary, criteria) = sweep::record_run_until(&text, &experiment, &opts, index, &stop)?;
        out(&srx_app::demo::table(std::slice::from_ref(&summary)))?;
        let failed: Vec<&str> = criteria.iter().filter(|c| !c.pass).map(|c| c.name).collect();
        out(&format!(
            "run {index}: {}; wrote {}",
            if failed.is_empty() {
                "every criterion met".to_string()
            } else {
                format!("failed: {}", failed.join(", "))
            },
            opts.out.join(format!("run-{index}")).display()
        ))?;
        return Ok(stop.exit_code().map_or(ExitCode::SUCCESS, ExitCode::from));
    }
    let report = sweep::sweep_until(&text, &experiment, &opts, &stop)?;
    out(&report.text())?;
    Ok(stop.exit_code().map_or(ExitCode::SUCCESS, ExitCode::from))
}
