//! The result of a replay: [`ReplayReport`], its text (what
//! `srx-controller replay` prints) and `replay.json` ([`REPORT_FILE`]).

use super::ReplayError;
use super::bus::LogEnd;
use super::compare::Comparison;
use crate::analysis::Summary;
use serde::Serialize;
use std::fmt;
use std::path::Path;

/// Name of the comparison file in the output folder.
pub const REPORT_FILE: &str = "replay.json";

/// The result of a replay.
#[derive(Clone, Debug, Serialize)]
pub struct ReplayReport {
    /// The log.
    pub log: String,
    /// "candump" or "mcap".
    pub format: &'static str,
    /// The experiment file.
    pub experiment: String,
    /// The tolerance [N m].
    pub tolerance_nm: f64,
    /// Cycles in the log (its Sync frames, up to a jump).
    pub cycles_logged: u64,
    /// Cycles the replayed loop ran.
    pub cycles_replayed: u64,
    /// Logged cycles the replayed loop never reached.
    pub cycles_not_replayed: u64,
    /// The torques compared.
    pub comparison: Comparison,
    /// How the log ended.
    pub log_end: LogEnd,
    /// How the replayed run ended ("completed", "stopped" at the end of the
    /// log, or the fault).
    pub outcome: String,
    /// The replayed run's fault cycle.
    pub fault_cycle: Option<u64>,
    /// Skipped lines, messages and frames (lenient).
    pub skipped: u64,
    /// The last skip.
    pub last_skipped: Option<String>,
    /// Frames before the first Sync dropped to bound memory.
    pub pre_roll_dropped: u64,
    /// An MCAP file that ended early: the offset of the torn record.
    pub truncated_at: Option<u64>,
    /// Why the replay did not pass (empty: it passed).
    pub failures: Vec<String>,
    /// The demo-style summary (with an output folder).
    pub summary: Option<Summary>,
}

/// A replayed torque beyond this is no arm's [N m]: the law of another
/// experiment's arm or camera on this log's frames.
const MISMATCH_TORQUE_NM: f64 = 1000.0;

impl ReplayReport {
    /// Every logged cycle replayed and compared, within the tolerance, with
    /// the same `Enable` and no TorqueCmd missing on either side.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }

    /// Fills in [`failures`](Self::failures) from the comparison and how the log ended.
    pub(super) fn judge(&mut self) {
        let c = &self.comparison;
        let mut f = Vec::new();
        let at = |k: Option<u64>| k.map_or(String::new(), |k| format!(" (first at cycle {k})"));
        // The counted mismatches: how many, the first cycle, what they are.
        type Counted<'a> = (u64, Option<u64>, &'a dyn Fn(u64) -> String);
        let tol = self.tolerance_nm;
        let counted: [Counted; 4] = [
            (c.cycles_over_tolerance, c.first_over_tolerance, &|n| {
                format!("{n} cycles deviate by more than {tol} N m")
            }),
            (c.enable_mismatches, c.first_enable_mismatch, &|n| {
                format!("Enable differs in {n} cycles")
            }),
            (c.missing_in_replay, c.first_missing_in_replay, &|n| {
                format!("{n} logged TorqueCmds the replay did not send")
            }),
            (c.missing_in_log, c.first_missing_in_log, &|n| {
                format!("{n} TorqueCmds the replay sent are not in the log")
            }),
        ];
        // Torques that differ in most cycles from the start, or a replayed
        // law asking for a torque no arm takes, are what an experiment file
        // other than the recorded run's gives (another arm, camera or law):
        // say so before the numbers.
        let worst_replayed = c.joints.iter().map(|j| j.replayed_nm.abs()).fold(0.0, f64::max);
        if c.cycles_over_tolerance > 0
            && (2 * c.cycles_over_tolerance >= c.cycles_compared || worst_replayed > MISMATCH_TORQUE_NM)
        {
            f.push(format!(
                "{} does not look like the experiment file this log was recorded with: the torques differ in {} of {} cycles{}{}; replay with the recorded run's own file (a changed law differs only where it changed)",
                self.experiment,
                c.cycles_over_tolerance,
                c.cycles_compared,
                at(c.first_over_tolerance),
                if worst_replayed > MISMATCH_TORQUE_NM {
                    format!(", the replayed law asking for up to {worst_replayed:.0} N m")
                } else {
                    String::new()
                }
            ));
        }
        for (n, first, what) in counted {
            if n > 0 {
                f.push(format!("{}{}", what(n), at(first)));
            }
        }
        if self.cycles_not_replayed > 0 {
            f.push(format!(
                "the replay ended ({}) {} cycles before the log did",
                self.outcome, self.cycles_not_replayed
            ));
        }
        if let LogEnd::Jump { after, next, place } = &self.log_end {
            f.push(format!(
                "the log's cycle numbers jump from {after} to {next} at {place} (a realtime overrun, a restart or a garbled line): a lockstep replay numbers every cycle, so it stopped there"
            ));
        }
        if c.cycles_compared == 0 {
            f.push("no TorqueCmd to compare (a dry-run recording?)".into());
        }
        self.failures = f;
    }
}

impl fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.comparison;
        writeln!(f, "replay of {} ({}) with {}", self.log, self.format, self.experiment)?;
        writeln!(
            f,
            "cycles: {} logged, {} replayed, {} compared; replayed run: {}",
            self.cycles_logged, self.cycles_replayed, c.cycles_compared, self.outcome
        )?;
        for (j, d) in c.joints.iter().enumerate() {
            match d.cycle {
                Some(k) => writeln!(
                    f,
                    "joint {}: max |tau_replayed - tau_logged| = {:.3} N m at cycle {k} (replayed {:.3}, logged {:.3})",
                    j + 1,
                    d.max_nm,
                    d.replayed_nm,
                    d.logged_nm
                )?,
                None => writeln!(f, "joint {}: max |tau_replayed - tau_logged| = 0 N m", j + 1)?,
            }
        }
        if let Some(k) = c.cut_off_cycle {
            writeln!(f, "the log ends inside cycle {k}, before its TorqueCmd: not compared")?;
        }
        if self.skipped > 0 {
            writeln!(
                f,
                "skipped {} bad lines/messages/frames (last: {})",
                self.skipped,
                self.last_skipped.as_deref().unwrap_or("-")
            )?;
        }
        if let Some(o) = self.truncated_at {
            writeln!(
                f,
                "the MCAP file ends early at offset {o}: read every complete chunk before it"
            )?;
        }
        if self.pre_roll_dropped > 0 {
            writeln!(
                f,
                "dropped the {} oldest frames before the first Sync",
                self.pre_roll_dropped
            )?;
        }
        if self.passed() {
            write!(f, "result: OK, within {} N m", self.tolerance_nm)
        } else {
            write!(f, "result: FAILED: {}", self.failures.join("; "))
        }
    }
}

impl ReplayReport {
    /// Writes the report as pretty JSON to [`REPORT_FILE`] in `out`.
    pub fn write_json(&self, out: &Path) -> Result<(), ReplayError> {
        let path = out.join(REPORT_FILE);
        let json = serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        std::fs::write(&path, json + "\n").map_err(|source| ReplayError::Io { path, source })
    }
}
