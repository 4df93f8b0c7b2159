//! # srx-ecu-conformance: check an arm ECU against the contract, on its bus
//!
//! The suite is the bus master: it sends `Sync(k)` every period, the
//! cycle's `TorqueCmd` and, where a step needs them, `ControllerCmd`s, and
//! judges what the ECU answers, step by step, against the rules of
//! `docs/ecu-contract.md` (protocol 3.0 of `dbc/srx4ch.dbc`). Any ECU on any
//! [`Bus`] can be checked: the real SRX-4CH's on `can0`, the simulated one
//! (`srx-sim-ecu`) on `vcan0` or in process on a memory bus.
//!
//! With the ECU's key ([`Options::key`], `--key FILE`) the suite signs every
//! TorqueCmd and ControllerCmd it means (AES-128-CMAC, `srx_driver::secoc`:
//! TorqueCmd with the 32-bit cycle, ControllerCmd with a 32-bit command
//! counter whose low 8 bits are the Sequence) and runs `auth-rejections`;
//! without one that step is skipped. [`steps`] says what else changes.
//!
//! **It enables the drive and commands torque.** Run it against a real arm
//! only with the motors powered off or the arm clamped, and `--no-motion`
//! for a clamped arm. The torques are small and bounded ([`steps`] lists
//! them).
//!
//! - [`master`]: the bus master: cycles on absolute deadlines, the log of
//!   every cycle and EcuStatus, waits and time measured on two clocks (the
//!   bus's and the Syncs'), so that a loaded machine does not fail an ECU.
//! - [`steps`]: the steps, [`steps::STEPS`], in the order they run; each
//!   brings the ECU to Ready itself, so any can run alone.
//! - [`report`]: the verdicts, the table and the JSON report.
//! - [`run`]: all of it.
//! - [`odrive`] (`--backend odrive`) and [`mit`] (`--backend mit`): the
//!   steps that apply to a pair of ODrive drives or MIT-mode motors, each
//!   with its own master and report.
//!
//! ```no_run
//! use srx_driver::bus::{addr::BusAddr, SystemClock};
//! use std::sync::{Arc, atomic::AtomicBool};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut bus = BusAddr::parse("socketcan:vcan0")?.open(Arc::new(SystemClock))?;
//! let opts = srx_ecu_conformance::Options::default();
//! let report = srx_ecu_conformance::run(&mut *bus, &opts, &AtomicBool::new(false))?;
//! print!("{}", report.table());
//! std::process::exit(if report.passed() { 0 } else { 1 });
//! # }
//! ```
//!
//! The binary `srx-ecu-conformance` is a thin shell over [`run`]; its
//! `--help` says the same, and `docs/conformance.md` lists the steps with
//! the contract rules they check.

#![warn(missing_docs)]

pub mod master;
pub mod mit;
pub mod odrive;
pub mod report;
pub mod steps;

use master::{Master, Plan, RunError};
use report::{Report, StepReport, SuiteStats, Verdict};
use srx_driver::bus::Bus;
use srx_driver::messages::{ControllerCmdCommand, EcuStatusFaultCode, EcuStatusState};
use srx_driver::secoc::Key;
use std::sync::atomic::AtomicBool;
use std::time::Duration;
use steps::{STEPS, Step, Stop};

/// How to run the suite.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// The control rate \[Hz\]: the ECU's (100 to 1000).
    pub rate_hz: f64,
    /// Run the steps that move the arm (false: `--no-motion`, for a clamped arm).
    pub motion: bool,
    /// Run only these steps (empty: all), in the suite's order.
    pub only: Vec<String>,
    /// How long to wait for a Sync's four answers before counting them missing.
    pub answer_timeout: Duration,
    /// The ECU's key (`--key FILE`): sign every command the suite means, and
    /// run the authentication step (`steps` says what changes under a key).
    pub key: Option<Key>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rate_hz: 500.0,
            motion: true,
            only: Vec::new(),
            answer_timeout: Duration::from_millis(500),
            key: None,
        }
    }
}

/// Options that do not make a run.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum OptionsError {
    /// A rate outside 100..1000 Hz.
    #[error("--rate-hz {0}: the rate must be between 100 and 1000 Hz (the ECU's control rate)")]
    Rate(f64),
    /// An unknown step name.
    #[error("--only {0}: no such step (--list shows them)")]
    UnknownStep(String),
    /// A non-positive or absurd answer timeout.
    #[error("--answer-timeout-ms: must be between 1 ms and 10 s")]
    AnswerTimeout,
}

impl Options {
    /// Check the options; the steps to run, in order.
    pub fn selected(&self) -> Result<Vec<&'static Step>, OptionsError> {
        if !(self.rate_hz.is_finite() && (100.0..=1000.0).contains(&self.rate_hz)) {
            return Err(OptionsError::Rate(self.rate_hz));
        }
        if self.answer_timeout < Duration::from_millis(1) || self.answer_timeout > Duration::from_secs(10) {
            return Err(OptionsError::AnswerTimeout);
        }
        for name in &self.only {
            if steps::find(name).is_none() {
                return Err(OptionsError::UnknownStep(name.clone()));
            }
        }
        Ok(STEPS
            .iter()
            .filter(|s| self.only.is_empty() || self.only.iter().any(|o| o == s.name))
            .collect())
    }
}

/// The protocol version the suite checks: the DBC's `VERSION`.
pub fn protocol_version() -> String {
    srx_driver::SRX4CH_DBC
        .lines()
        .find_map(|l| l.strip_prefix("VERSION "))
        .map_or_else(|| "?".into(), |v| v.trim().trim_matches('"').to_string())
}

fn step_report(step: &Step, result: Verdict, detail: String) -> StepReport {
    StepReport {
        name: step.name.into(),
        title: step.title.into(),
        contract: step.contract.into(),
        result,
        detail,
        expected: None,
        seen: None,
        attempts: 1,
    }
}

/// Run the selected steps on `bus` and report. `stop` (SIGINT, say) ends
/// the run after the current cycle; the ECU is then left disabled. An error
/// only for options that do not make a run: everything that goes wrong on the
/// bus is in the report ([`Report::aborted`]).
pub fn run(bus: &mut dyn Bus, opts: &Options, stop: &AtomicBool) -> Result<Report, OptionsError> {
    let selected = opts.selected()?;
    let mut m = Master::new(bus, opts.rate_hz, opts.answer_timeout, stop);
    if let Some(key) = &opts.key {
        m.authenticate(key);
    }
    let mut report = Report {
        tool: env!("CARGO_PKG_NAME").into(),
        version: env!("CARGO_PKG_VERSION").into(),
        protocol: protocol_version(),
        bus: m.bus_name(),
        rate_hz: opts.rate_hz,
        motion: opts.motion,
        authenticated: opts.key.is_some(),
        steps: Vec::new(),
        summary: Default::default(),
        aborted: None,
        suite: SuiteStats::default(),
    };
    let t = m.period_s();
    for step in selected {
        if let Some(why) = &report.aborted {
            report
                .steps
                .push(step_report(step, Verdict::Skipped, format!("not run: {why}")));
            continue;
        }
        if step.motion && !opts.motion {
            report.steps.push(step_report(
                step,
                Verdict::Skipped,
                "--no-motion: this step moves the arm".into(),
            ));
            continue;
        }
        let mut attempts = 0;
        let mut disturbed_before: Vec<String> = Vec::new();
        // What earlier failed attempts saw: a retry starts from the state the
        // failure left, so the first failure is often the telling one.
        let mut failed_before: Vec<String> = Vec::new();
        let rep = loop {
            attempts += 1;
            let from = m.cycles.len();
            let r = (step.run)(&mut m);
            m.set_plan(Plan::Zero);
            let d = m.disturbance_since(from);
            let disturbed = (d.sync_late_s >= 2.0 * t || d.torque_gap_s >= 2.5 * t).then(|| {
                format!(
                    "a Sync {:.1} ms late, {:.1} ms between two TorqueCmds",
                    d.sync_late_s * 1e3,
                    d.torque_gap_s * 1e3
                )
            });
            let note = || {
                if disturbed_before.is_empty() {
                    String::new()
                } else {
                    format!(
                        "attempt {attempts}: the earlier ones did not pass while the suite itself was disturbed ({})",
                        disturbed_before.join("; ")
                    )
                }
            };
            match r {
                Ok(detail) => {
                    let n = note();
                    break step_report(
                        step,
                        Verdict::Pass,
                        if n.is_empty() {
                            detail
                        } else {
                            format!("{detail} ({n})")
                        },
                    );
                }
                Err(Stop::Fail { expected, seen }) => {
                    if let Some(why) = disturbed
                        .as_ref()
                        .filter(|_| step.retry && attempts < steps::MAX_ATTEMPTS)
                    {
                        disturbed_before.push(why.clone());
                        failed_before.push(format!("attempt {attempts}: expected {expected}, saw {seen}"));
                        continue;
                    }
                    let seen = if failed_before.is_empty() {
                        seen
                    } else {
                        format!("{seen} (earlier: {})", failed_before.join("; "))
                    };
                    let mut n = note();
                    if let Some(why) = disturbed {
                        n = format!(
                            "{}the suite was disturbed in this attempt too ({why}): rerun on an unloaded machine",
                            if n.is_empty() { String::new() } else { format!("{n}; ") }
                        );
                    }
                    let mut r = step_report(step, Verdict::Fail, n);
                    r.expected = Some(expected);
                    r.seen = Some(seen);
                    break r;
                }
                // A step that could not check what it checks (the motion
                // steps' drive-up too slow) while the suite itself was
                // disturbed runs again, as a failure does: the stall, not the
                // ECU, may have kept the arm from speed.
                Err(Stop::Skip(why)) => {
                    if let Some(d) = disturbed
                        .as_ref()
                        .filter(|_| step.retry && attempts < steps::MAX_ATTEMPTS)
                    {
                        disturbed_before.push(d.clone());
                        continue;
                    }
                    let n = note();
                    break step_report(
                        step,
                        Verdict::Skipped,
                        if n.is_empty() { why } else { format!("{why} ({n})") },
                    );
                }
                Err(Stop::Run(e)) => {
                    let r = if e.is_ecu_failure() {
                        let mut r = step_report(step, Verdict::Fail, String::new());
                        r.expected = Some("an answer to every Sync".into());
                        r.seen = Some(e.to_string());
                        r
                    } else {
                        step_report(step, Verdict::Skipped, format!("run stopped: {e}"))
                    };
                    report.aborted = Some(e.to_string());
                    break r;
                }
            }
        };
        report.steps.push(StepReport { attempts, ..rep });
    }
    leave_safe(&mut m, report.aborted.is_some());
    report.suite = SuiteStats {
        cycles: m.cycles.len() as u64,
        statuses: m.statuses.len() as u64,
        worst_sync_late_ms: m.cycles.iter().map(|c| c.late_s).fold(0.0, f64::max) * 1e3,
        stalls: m.stalls,
        bus_warnings: m.bus_warnings,
        send_drops: m.send_drops,
    };
    report.recount();
    Ok(report)
}

/// Leave the ECU without torque: Disable if it may be enabled, then a few
/// cycles of zero TorqueCmd with Enable = Off (none if the run was cut short:
/// the Disable is sent, the ECU's watchdog does the rest).
fn leave_safe(m: &mut Master<'_>, aborted: bool) {
    m.set_plan(Plan::Zero);
    let may_be_enabled = m
        .latest()
        .is_none_or(|s| matches!(s.state, EcuStatusState::Enabled | EcuStatusState::QuickStop));
    if may_be_enabled {
        // Best effort: on a failed bus there is nothing more to do.
        let _ = m.command(ControllerCmdCommand::Disable, EcuStatusFaultCode::None);
    }
    if !aborted {
        let _: Result<(), RunError> = m.run_cycles(3);
    }
}
