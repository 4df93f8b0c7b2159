//! Experiment files as demo runs, with a named change: a file of
//! `experiments/`, one line of it replaced or removed, or one table left out,
//! run whole by the embedded demo ([`srx_app::demo::run_experiment`],
//! lockstep, seed 1). For the tests that show what a key of a shipped file is
//! for by running the file without it.

use srx_app::demo::{self, BuiltinExperiment, Progress, Summary};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The workspace's `experiments/` folder.
pub fn experiments_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments")
}

fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

/// `experiments/<rel>` as a demo experiment named `name` (its output folder).
pub fn experiment(rel: &str, name: &'static str) -> BuiltinExperiment {
    let path = experiments_dir().join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    BuiltinExperiment {
        name,
        file: leak(path.display().to_string()),
        text: leak(text),
    }
}

/// `exp` with its one line starting with `prefix` (e.g. `"k_s = "`) replaced
/// by `line`, or removed (`None`). Panics unless exactly one line matches.
pub fn with_line(exp: BuiltinExperiment, prefix: &str, line: Option<&str>) -> BuiltinExperiment {
    let hits = exp.text.lines().filter(|l| l.starts_with(prefix)).count();
    assert_eq!(hits, 1, "{}: one line starting with `{prefix}` expected", exp.file);
    let text: String = exp
        .text
        .lines()
        .filter_map(|l| match (l.starts_with(prefix), line) {
            (false, _) => Some(l),
            (true, new) => new,
        })
        .flat_map(|l| [l, "\n"])
        .collect();
    BuiltinExperiment {
        text: leak(text),
        ..exp
    }
}

/// `exp` without the table `header` (e.g. `"[controller.law.friction]"`)
/// and its keys. Panics if it has no such table.
pub fn without_table(exp: BuiltinExperiment, header: &str) -> BuiltinExperiment {
    let mut text = String::new();
    let (mut skipping, mut found) = (false, false);
    for l in exp.text.lines() {
        if l.starts_with('[') {
            skipping = l.trim() == header;
            found |= skipping;
        }
        if !skipping {
            text.push_str(l);
            text.push('\n');
        }
    }
    assert!(found, "{} has no {header}", exp.file);
    BuiltinExperiment {
        text: leak(text),
        ..exp
    }
}

/// Runs `exp` into `dir/<name>` (emptied first) and returns its summary.
pub fn run_in(dir: &Path, exp: &BuiltinExperiment) -> Summary {
    let out = dir.join(exp.name);
    let _ = std::fs::remove_dir_all(&out);
    demo::run_experiment(exp, &out, 1, Arc::new(Progress::default())).unwrap_or_else(|e| panic!("{}: {e}", exp.name))
}
