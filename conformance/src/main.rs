//! `srx-ecu-conformance`: check the ECU on a bus against the ECU contract.
//! See `--help` and `docs/conformance.md`.
//!
//! Exit status: 0 no step failed, 1 a step failed, 2 the suite could not run
//! (bad input, the bus, stopped early; one line, `srx-ecu-conformance: ...`)
//! or a usage error (one line, `srx-ecu-conformance: error: ... (see
//! srx-ecu-conformance --help)`).

use clap::Parser;
use srx_driver::bus::addr::BusAddr;
use srx_driver::bus::mem::MemBus;
use srx_driver::bus::{BusError, SystemClock};
use srx_driver::secoc::Key;
use srx_ecu_conformance::steps::STEPS;
use srx_ecu_conformance::{Options, OptionsError, run};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

const SAFETY: &str = "\
SAFETY: the suite enables the drive and commands torque. Run it against a real
arm only with the motors powered off or the arm clamped, nobody within reach,
and --no-motion (the motion steps need an arm free to move: the simulated ECU,
or a real arm in a guarded cell with nobody inside). The torques it sends: 0.5 N m on joint 1 and
-0.25 N m on joint 2 for a few cycles at a time (echo, disable, watchdog and
stop steps); one command of 81.9 N m on joint 2 while enabled, which a
conforming ECU rejects (one that applies it does so for one period, 2 ms at
500 Hz, before the next zero command); with --key, forged and keyless commands
of -0.5 / 0.25 N m, which a conforming ECU rejects (one that applies one holds
it until the next genuine command, a period); and, unless --no-motion, 3 N m on joint
1 towards q1 = 0 for at most 0.8 s per motion step (until 0.4 rad/s), then a
stop. It resets faults itself, acknowledging each FaultCode the ECU reports
(PowerUp included): you, who start it, are the operator. It must be the only
bus master: stop the controller first (it aborts on a foreign Sync, TorqueCmd
or ControllerCmd). Ctrl-C stops it and sends Disable.";

const SAFETY_ODRIVE: &str = "\
SAFETY (--backend odrive): the suite arms both drives (CLOSED_LOOP_CONTROL in
TORQUE_CONTROL) and commands torque. The torques it sends: Set_Input_Torque of
0 N m only, every period while a step feeds the drives; it sets no velocity or
position. An armed drive still holds the arm (and a drive left in another
control mode moves it): run it with the motors off their load or the arm
clamped and nobody within reach. It sends Estop, Clear_Errors and leaves the
drives IDLE. It must be the only bus master: stop the controller first.";

const SAFETY_MIT: &str = "\
SAFETY (--backend mit): the suite puts both motors in motor mode and commands
torque. The torques it sends: a hold command (kp 5 N m/rad towards 0.04 rad
beyond the present position, kd 0.1 N m s/rad: at most 0.2 N m at the motor,
a free motor turns by 0.04 rad) for up to 0.3 s at a time, and zero. The motor
has no watchdog: if the suite dies mid-step the last command stays applied
until the motor's power is cut. Run it with the motors off their load or the
arm clamped, nobody within reach, the power relay at hand. It never sends set
zero, and leaves the motors out of motor mode. It must be the only bus master:
stop the controller first.";

const AFTER: &str = "\
Exit status: 0 if no step failed (passed or skipped), 1 if a step failed,
2 if it could not run (bad arguments, the bus) or was stopped early; a usage
error (an unknown option, a bad value) is one line, `srx-ecu-conformance:
error: ... (see srx-ecu-conformance --help)`, exit 2 too.

Start the ECU freshly powered (the first step checks its power-up latch).
Against the simulated ECU on vcan0:
  srx-sim-ecu --bus socketcan:vcan0 --experiment tests/data/conformance.toml --clock lockstep &
  srx-ecu-conformance --bus socketcan:vcan0 --report out/conformance.json
An ECU that authenticates commands (protocol 3.0, SecOC-style): give the suite
its key, and start the ECU freshly powered (its command counter starts anew):
  srx-sim-ecu --bus socketcan:vcan0 --experiment tests/data/conformance.toml --clock lockstep --key ecu.key &
  srx-ecu-conformance --bus socketcan:vcan0 --key ecu.key
With --key the suite signs every command it means, and runs auth-rejections
(forged, keyless and replayed commands); without, that step is skipped.";

/// Checks an SRX-4CH arm ECU on a CAN bus against the ECU contract (protocol 3.0), step by step:
/// the power-up latch, resets, the Sync cycle, rejections, enable and torque echo, the watchdog,
/// emergency and quick stops, EcuStatus timing, and with --key the authentication of commands.
/// Prints a table (step, result, detail).
#[derive(Parser)]
#[command(version, before_help = SAFETY, after_help = AFTER)]
struct Cli {
    /// The bus: socketcan:IFACE (e.g. socketcan:can0, socketcan:vcan0), where the ECU is.
    #[arg(long)]
    bus: Option<String>,
    /// The ECU's control rate [Hz] (its period T = 1/rate; 100 to 1000).
    #[arg(long, default_value_t = 500.0)]
    rate_hz: f64,
    /// Also write the report as JSON to this file.
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Run only this step (repeatable); --list shows the names.
    #[arg(long, value_name = "STEP")]
    only: Vec<String>,
    /// Skip the steps that need the arm to move (for a clamped arm).
    #[arg(long)]
    no_motion: bool,
    /// How long to wait for a Sync's four answers before counting them missing [ms].
    #[arg(long, default_value_t = 500)]
    answer_timeout_ms: u64,
    /// The ECU's 128-bit key in FILE (32 hex digits; the file must not be readable by group or
    /// others): sign every TorqueCmd and ControllerCmd the suite means, and run auth-rejections.
    #[arg(long, value_name = "FILE")]
    key: Option<PathBuf>,
    /// List the steps and exit.
    #[arg(long)]
    list: bool,
    /// The joints to check: the SRX-4CH's ECU (srx-ecu, the default), two ODrive drives
    /// (odrive) or two MIT-mode motors (mit): the steps that apply to them; see --nodes.
    #[arg(long, default_value = "srx-ecu", value_parser = ["srx-ecu", "odrive", "mit"])]
    backend: String,
    /// --backend odrive|mit: the two drives' node ids (mit: motor CAN ids), joint 1 first
    /// [default: odrive 8,9; mit 1,2].
    #[arg(long, value_delimiter = ',')]
    nodes: Vec<u8>,
    /// --backend mit: the CAN id the motors reply on (CubeMars' tool sets it).
    #[arg(long, default_value_t = 0)]
    master_id: u32,
    /// --backend mit: the motor model, whose MIT-mode ranges the firmware uses.
    #[arg(long, default_value = "AK80-9")]
    model: String,
    /// --backend odrive: the drives' Heartbeat period [ms] (heartbeat_msg_rate_ms).
    #[arg(long, default_value_t = 100)]
    heartbeat_ms: u32,
    /// --backend odrive: the drives' watchdog timeout [s] (axis0.config.watchdog_timeout).
    #[arg(long, default_value_t = 0.1)]
    watchdog_s: f64,
}

/// The exit status of a suite that could not run (bad input, the bus, stopped
/// early), the same as a usage error's.
const EXIT_NOT_RUN: u8 = srx_driver::cli::USAGE_EXIT;

/// Why the suite could not run: `main` prints it as one line,
/// `srx-ecu-conformance: ...`, and exits [`EXIT_NOT_RUN`].
#[derive(Debug, thiserror::Error)]
enum Error {
    /// A bad value the options check found (rate, step names).
    #[error(transparent)]
    Options(#[from] OptionsError),
    /// The bus address or the bus itself.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// Anything else, naming the option or file.
    #[error("{0}")]
    Failed(String),
}

impl Error {
    fn exit_code(&self) -> ExitCode {
        ExitCode::from(EXIT_NOT_RUN)
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return srx_driver::cli::usage_exit("srx-ecu-conformance", &e, None),
    };
    if cli.list {
        let w = STEPS.iter().map(|s| s.name.len()).max().unwrap_or(4);
        let mut text = String::new();
        for s in STEPS {
            text.push_str(&format!(
                "{:<w$}  {}{}\n{:<w$}  contract: {}\n",
                s.name,
                s.title,
                if s.motion { " [moves the arm]" } else { "" },
                "",
                s.contract
            ));
        }
        out(&text);
        return ExitCode::SUCCESS;
    }
    if cli.backend == "mit" {
        eprintln!("{SAFETY_MIT}");
        return match conform_mit(&cli) {
            Ok(code) => code,
            Err(e) => {
                srx_driver::cli::errln(&format!("srx-ecu-conformance: {e}"));
                e.exit_code()
            }
        };
    }
    if cli.backend == "odrive" {
        eprintln!("{SAFETY_ODRIVE}");
        return match conform_odrive(&cli) {
            Ok(code) => code,
            Err(e) => {
                srx_driver::cli::errln(&format!("srx-ecu-conformance: {e}"));
                e.exit_code()
            }
        };
    }
    match conform(&cli) {
        Ok(code) => code,
        Err(e) => {
            srx_driver::cli::errln(&format!("srx-ecu-conformance: {e}"));
            e.exit_code()
        }
    }
}

/// Write to stdout; a closed pipe (`| head`) is not an error worth a panic.
fn out(text: &str) {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    let _ = o.write_all(text.as_bytes()).and_then(|()| o.flush());
}

fn conform_odrive(cli: &Cli) -> Result<ExitCode, Error> {
    let Some(bus) = &cli.bus else {
        return Err(Error::Failed(
            "--bus is required (socketcan:IFACE); --help says more".into(),
        ));
    };
    let [n1, n2] = two_nodes(&cli.nodes, [8, 9])?;
    if n1 > 63 || n2 > 63 || n1 == n2 {
        return Err(Error::Failed(format!(
            "--nodes {n1},{n2}: two different CANSimple node ids 0..=63 needed"
        )));
    }
    if !(100.0..=1000.0).contains(&cli.rate_hz) {
        return Err(Error::Failed(format!("--rate-hz {}: must be 100 to 1000", cli.rate_hz)));
    }
    let period_ms = (1000.0 / cli.rate_hz).round() as u32;
    let opts = srx_ecu_conformance::odrive::OdriveOptions {
        nodes: [n1, n2],
        rate_hz: cli.rate_hz,
        heartbeat_ms: cli.heartbeat_ms,
        encoder_ms: period_ms,
        torques_ms: period_ms,
        watchdog_timeout_s: cli.watchdog_s,
    };
    drive_suite(cli, bus, |bus, stop| {
        srx_ecu_conformance::odrive::run_odrive(bus, &opts, &cli.only, stop)
    })
}

/// A drive backend's suite on `bus` (opened here, Ctrl-C stopping it):
/// the table on stdout, `--report`'s JSON, exit 0 when every step passed.
fn drive_suite(
    cli: &Cli,
    bus: &str,
    suite: impl FnOnce(&mut dyn srx_driver::bus::Bus, &AtomicBool) -> srx_ecu_conformance::report::Report,
) -> Result<ExitCode, Error> {
    let addr = BusAddr::parse(bus)?;
    let mut bus = addr.open(Arc::new(SystemClock))?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| Error::Failed(format!("cannot install the signal handler: {e}")))?;
    }
    let report = suite(&mut *bus, &stop);
    out(&report.table());
    if let Some(path) = &cli.report {
        std::fs::write(path, report.to_json() + "\n")
            .map_err(|e| Error::Failed(format!("--report {}: {e}", path.display())))?;
    }
    Ok(if report.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The two node ids of `--nodes`, `default` if none are given.
fn two_nodes(nodes: &[u8], default: [u8; 2]) -> Result<[u8; 2], Error> {
    match nodes {
        [] => Ok(default),
        &[a, b] => Ok([a, b]),
        _ => Err(Error::Failed(format!(
            "--nodes: {} node ids given, two needed (joint 1,joint 2)",
            nodes.len()
        ))),
    }
}

fn conform_mit(cli: &Cli) -> Result<ExitCode, Error> {
    let Some(bus) = &cli.bus else {
        return Err(Error::Failed(
            "--bus is required (socketcan:IFACE); --help says more".into(),
        ));
    };
    let [n1, n2] = two_nodes(&cli.nodes, [1, 2])?;
    if n1 == n2 || u32::from(n1) == cli.master_id || u32::from(n2) == cli.master_id {
        return Err(Error::Failed(format!(
            "--nodes {n1},{n2} --master-id {}: two different motor ids, neither the master id, needed",
            cli.master_id
        )));
    }
    if cli.master_id > srx_drives::mit::MAX_MOTOR_ID {
        return Err(Error::Failed(format!(
            "--master-id {}: an 11-bit CAN id (0..=2047) needed",
            cli.master_id
        )));
    }
    let Some(model) = srx_drives::mit::model_by_name(&cli.model) else {
        let known: Vec<&str> = srx_drives::mit::MODELS.iter().map(|m| m.name).collect();
        return Err(Error::Failed(format!(
            "--model {}: not a known model (known: {})",
            cli.model,
            known.join(", ")
        )));
    };
    if !(100.0..=1000.0).contains(&cli.rate_hz) {
        return Err(Error::Failed(format!("--rate-hz {}: must be 100 to 1000", cli.rate_hz)));
    }
    let opts = srx_ecu_conformance::mit::MitOptions {
        motors: [n1, n2],
        master_id: cli.master_id,
        limits: model.limits,
        rate_hz: cli.rate_hz,
    };
    drive_suite(cli, bus, |bus, stop| {
        srx_ecu_conformance::mit::run_mit(bus, &opts, &cli.only, stop)
    })
}

fn conform(cli: &Cli) -> Result<ExitCode, Error> {
    let Some(bus) = &cli.bus else {
        return Err(Error::Failed(
            "--bus is required (socketcan:IFACE); --help says more".into(),
        ));
    };
    let key = match &cli.key {
        Some(p) => Some(Key::load(p).map_err(|e| Error::Failed(format!("--key: {e}")))?),
        None => None,
    };
    let opts = Options {
        rate_hz: cli.rate_hz,
        motion: !cli.no_motion,
        only: cli.only.clone(),
        answer_timeout: Duration::from_millis(cli.answer_timeout_ms),
        key,
    };
    opts.selected()?;
    let addr = BusAddr::parse(bus)?;
    let clock: Arc<dyn srx_driver::bus::Clock> = Arc::new(SystemClock);
    let _hold = match &addr {
        BusAddr::Mem(name) => Some(MemBus::named(name, Arc::clone(&clock))),
        BusAddr::SocketCan(_) => None,
    };
    let mut bus = addr.open(clock)?;
    let name = addr.to_string();
    if let Some(path) = &cli.report {
        // Fail before the run, not after it, on a report that cannot be written.
        std::fs::write(path, "").map_err(|e| Error::Failed(format!("--report {}: {e}", path.display())))?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| Error::Failed(format!("cannot install the signal handler: {e}")))?;
    }
    eprintln!(
        "srx-ecu-conformance: checking the ECU on {name} at {} Hz{}{} (the drive will be enabled; Ctrl-C stops)",
        cli.rate_hz,
        if cli.no_motion { ", no motion" } else { "" },
        if opts.key.is_some() {
            ", commands signed (--key)"
        } else {
            ""
        }
    );
    let report = run(&mut *bus, &opts, &stop)?;
    out(&report.table());
    if let Some(path) = &cli.report {
        std::fs::write(path, report.to_json() + "\n")
            .map_err(|e| Error::Failed(format!("--report {}: {e}", path.display())))?;
    }
    Ok(if report.aborted.is_some() && report.summary.failed == 0 {
        ExitCode::from(EXIT_NOT_RUN)
    } else if report.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
