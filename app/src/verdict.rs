//! How `srx-controller run` ends, in one line and an exit status
//! ([`RunVerdict`]): completed, stopped by a signal, a fault, or **not
//! enabled**. A run whose operator declined the confirmation, did not answer
//! it in time ([`Refusal`]), or whose arm never reached Enabled for any other
//! reason was no run of the experiment: it says "not enabled: ..." and exits
//! [`EXIT_NOT_ENABLED`], and is never called completed (a dry run, which
//! never enables by design, is the exception).

use crate::analysis::outcome_name;
use srx_controller::cycle::{Outcome, RunResult};
use std::time::Duration;

/// Exit status of a run that ended in a fault.
pub const EXIT_FAULT: u8 = 3;
/// Exit status of a run that never enabled the arm (declined, unanswered,
/// never Enabled).
pub const EXIT_NOT_ENABLED: u8 = 5;

/// Why the operator's confirmation did not come.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// The operator answered something other than `enable` (the answer, trimmed).
    Declined(String),
    /// No answer within this long.
    Unanswered(Duration),
    /// The prompt's input ended (end of file) or failed.
    NoInput,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Declined(a) if a.is_empty() => {
                f.write_str("the operator declined (an empty answer, not 'enable')")
            }
            Refusal::Declined(a) => write!(f, "the operator declined (answered {a:?}, not 'enable')"),
            Refusal::Unanswered(d) => write!(f, "no answer at the prompt within {:.0} s", d.as_secs_f64()),
            Refusal::NoInput => f.write_str("the prompt's input ended before an answer"),
        }
    }
}

/// How a run ended: the line for stdout (or stderr for a fault) and the exit status.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunVerdict {
    /// "completed", "stopped by signal", "not enabled: ..." or "fault: ...".
    pub outcome: String,
    /// The process's exit status.
    pub exit: u8,
}

impl RunVerdict {
    /// Whether the run is one of the experiment that ran to its end.
    pub fn completed(&self) -> bool {
        self.outcome == "completed"
    }
}

/// The verdict on `result`: `refusal` the confirmation that did not come (if
/// the prompt said so), `signal` the exit status of a signal that stopped it
/// (128 + its number), `dry_run` a run that never enables by design.
pub fn verdict(result: &RunResult, refusal: Option<&Refusal>, signal: Option<u8>, dry_run: bool) -> RunVerdict {
    let not_enabled = |why: String| RunVerdict {
        outcome: format!("not enabled: {why}; nothing was driven"),
        exit: EXIT_NOT_ENABLED,
    };
    match result.outcome {
        Outcome::Faulted(_) => RunVerdict {
            outcome: outcome_name(&result.outcome),
            exit: EXIT_FAULT,
        },
        // The refusal first: a run the operator never confirmed is not
        // enabled, whatever ended it.
        _ if !result.reached_enabled && refusal.is_some() => {
            not_enabled(refusal.map(|r| r.to_string()).unwrap_or_default())
        }
        Outcome::Stopped => match signal {
            Some(code) => RunVerdict {
                outcome: crate::stop::STOPPED_BY_SIGNAL.into(),
                exit: code,
            },
            None => RunVerdict {
                outcome: outcome_name(&result.outcome),
                exit: 0,
            },
        },
        Outcome::Completed if !result.reached_enabled && !dry_run => not_enabled(format!(
            "the arm never reached Enabled in the run's {} cycles (no confirmation before its end?)",
            result.stats.cycles
        )),
        Outcome::Completed => RunVerdict {
            outcome: outcome_name(&result.outcome),
            exit: 0,
        },
    }
}
