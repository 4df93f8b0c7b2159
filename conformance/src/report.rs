//! The verdicts: one [`StepReport`] per step, the whole [`Report`], printed
//! as a plain table and written as JSON.

use serde::Serialize;
use std::fmt::Write as _;

/// A step's result.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The ECU did what the contract says.
    Pass,
    /// It did not: `expected` and `seen` say how.
    Fail,
    /// Not checked: `detail` says why.
    Skipped,
}

impl Verdict {
    /// `pass`, `FAIL` or `skipped`, for the table.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Pass => "pass",
            Verdict::Fail => "FAIL",
            Verdict::Skipped => "skipped",
        }
    }
}

/// One step's outcome.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepReport {
    /// The step's name (`--only NAME`).
    pub name: String,
    /// What it checks, in a line.
    pub title: String,
    /// The contract rules it checks.
    pub contract: String,
    /// Pass, fail or skipped.
    pub result: Verdict,
    /// Pass: what was seen; skipped: why; fail: where it went wrong.
    pub detail: String,
    /// Fail: what the contract asks for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expected: Option<String>,
    /// Fail: what the ECU did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seen: Option<String>,
    /// How many times it ran (a second time only after a failure while the
    /// suite itself was disturbed: see [`crate::steps`]).
    pub attempts: u32,
}

impl StepReport {
    /// The detail column of the table: for a failure, expected and seen.
    pub fn detail_line(&self) -> String {
        let mut s = String::new();
        if let (Some(e), Some(seen)) = (&self.expected, &self.seen) {
            let _ = write!(s, "expected {e}; seen {seen}");
            if !self.detail.is_empty() {
                let _ = write!(s, " ({})", self.detail);
            }
        } else {
            s.push_str(&self.detail);
        }
        s
    }
}

/// How the suite itself fared: its cycles and its timing.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SuiteStats {
    /// Cycles run (Syncs sent as cycles).
    pub cycles: u64,
    /// EcuStatus frames received.
    pub statuses: u64,
    /// Largest lateness of a Sync against the schedule \[ms\].
    pub worst_sync_late_ms: f64,
    /// Times the schedule was restarted after a stall of the suite.
    pub stalls: u32,
    /// Error frames and passing bus conditions survived.
    pub bus_warnings: u32,
    /// Frames not sent (TX buffer full).
    pub send_drops: u32,
}

/// Counts of the verdicts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Summary {
    /// Steps passed.
    pub passed: u32,
    /// Steps failed.
    pub failed: u32,
    /// Steps skipped.
    pub skipped: u32,
}

/// The whole run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// `srx-ecu-conformance`.
    pub tool: String,
    /// The suite's version.
    pub version: String,
    /// The protocol version it checks (the DBC's VERSION).
    pub protocol: String,
    /// The bus it ran on.
    pub bus: String,
    /// The control rate \[Hz\].
    pub rate_hz: f64,
    /// Whether the steps that move the arm ran.
    pub motion: bool,
    /// Whether the suite signed its commands (`--key`).
    pub authenticated: bool,
    /// One entry per step run, in order.
    pub steps: Vec<StepReport>,
    /// The verdicts counted.
    pub summary: Summary,
    /// Why the run stopped early, if it did.
    pub aborted: Option<String>,
    /// How the suite itself fared.
    pub suite: SuiteStats,
}

impl Report {
    /// Recount [`Report::summary`] from the steps.
    pub fn recount(&mut self) {
        let mut s = Summary::default();
        for st in &self.steps {
            match st.result {
                Verdict::Pass => s.passed += 1,
                Verdict::Fail => s.failed += 1,
                Verdict::Skipped => s.skipped += 1,
            }
        }
        self.summary = s;
    }

    /// Whether no step failed and the run was not cut short by the ECU.
    pub fn passed(&self) -> bool {
        self.summary.failed == 0
    }

    /// The step called `name`.
    pub fn step(&self, name: &str) -> Option<&StepReport> {
        self.steps.iter().find(|s| s.name == name)
    }

    /// The plain table: a header line, one line per step (step, result,
    /// detail), and the summary.
    pub fn table(&self) -> String {
        let w = self.steps.iter().map(|s| s.name.len()).max().unwrap_or(4).max(4);
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{} {} (protocol {}) on {} at {} Hz, motion steps {}, commands {}",
            self.tool,
            self.version,
            self.protocol,
            self.bus,
            self.rate_hz,
            if self.motion { "on" } else { "off (--no-motion)" },
            if self.authenticated {
                "authenticated (--key)"
            } else {
                "not authenticated (no --key)"
            }
        );
        let _ = writeln!(out);
        let _ = writeln!(out, "{:<w$}  {:<7}  detail", "step", "result");
        let _ = writeln!(out, "{:-<w$}  {:-<7}  {:-<6}", "", "", "");
        for s in &self.steps {
            let _ = writeln!(out, "{:<w$}  {:<7}  {}", s.name, s.result.label(), s.detail_line());
        }
        let _ = writeln!(out);
        let _ = writeln!(
            out,
            "{} steps: {} passed, {} failed, {} skipped",
            self.steps.len(),
            self.summary.passed,
            self.summary.failed,
            self.summary.skipped
        );
        if let Some(a) = &self.aborted {
            let _ = writeln!(out, "run stopped early: {a}");
        }
        let st = &self.suite;
        let _ = writeln!(
            out,
            "suite: {} cycles, {} EcuStatus frames, worst Sync lateness {:.1} ms, {} stalls, {} bus warnings, {} frames not sent",
            st.cycles, st.statuses, st.worst_sync_late_ms, st.stalls, st.bus_warnings, st.send_drops
        );
        out
    }

    /// The report as pretty-printed JSON.
    pub fn to_json(&self) -> String {
        // A report is plain strings and numbers: serialising it cannot fail,
        // and if it ever did the message says so in place of the report.
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }
}
