//! What several of the modules share: shipped experiments cut short, and a
//! record sink that keeps the loop's states.

use srx_app::demo::{self, BuiltinExperiment};
use srx_controller::cycle::{CycleRecord, FrameDir, RecordSink};
use srx_driver::frame::{Frame, Timestamp};

/// The demo's shipped experiment `name`.
pub fn shipped(name: &str) -> BuiltinExperiment {
    *demo::EXPERIMENTS
        .iter()
        .find(|e| e.name == name)
        .unwrap_or_else(|| panic!("no shipped experiment {name}"))
}

/// `base` with `experiment.duration_s` replaced by `duration_s` and then
/// `edit` applied to its TOML (comments are lost, values kept).
pub fn edited(base: BuiltinExperiment, duration_s: f64, edit: impl FnOnce(&mut toml::Table)) -> BuiltinExperiment {
    let mut t: toml::Table = toml::from_str(base.text).expect("toml");
    t["experiment"]
        .as_table_mut()
        .expect("[experiment]")
        .insert("duration_s".into(), toml::Value::Float(duration_s));
    edit(&mut t);
    BuiltinExperiment {
        text: Box::leak(toml::to_string(&t).expect("toml").into_boxed_str()),
        ..base
    }
}

/// `base` with `experiment.duration_s` replaced by `duration_s`.
pub fn shortened(base: BuiltinExperiment, duration_s: f64) -> BuiltinExperiment {
    edited(base, duration_s, |_| {})
}

/// A record sink that keeps every cycle's state record (and no frames).
#[derive(Default)]
pub struct KeptStates {
    pub states: Vec<CycleRecord>,
}

impl RecordSink for KeptStates {
    fn frame(&mut self, _dir: FrameDir, _t: Timestamp, _frame: &Frame) {}
    fn state(&mut self, rec: &CycleRecord) {
        self.states.push(*rec);
    }
}

/// The acceptance criteria of `srx_app::acceptance` that a run of the first
/// seconds of an experiment can be held to: all but those that judge a
/// full run's end (experiment 1's settling within 5 s of the entry and its
/// last 10 s; experiment 2's final error).
pub const PREFIX_CRITERIA: [&str; 5] = ["completed", "clean", "entered", "lyapunov", "passive"];

/// Runs `exp` cut to `duration_s` in lockstep and returns the criteria of
/// [`PREFIX_CRITERIA`] that apply to its scenario and that it fails, with
/// the summary (for the message).
pub fn prefix_acceptance(exp: BuiltinExperiment, duration_s: f64, tag: &str) -> (Vec<&'static str>, demo::Summary) {
    use srx_controller::config::ControllerConfig;
    let short = shortened(exp, duration_s);
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("prefix")
        .join(tag);
    let _ = std::fs::remove_dir_all(&dir);
    let s = demo::run_experiment(&short, &dir, 1, std::sync::Arc::new(demo::Progress::default()))
        .unwrap_or_else(|e| panic!("{}: {e}", exp.name));
    let cfg = ControllerConfig::parse(short.text, std::path::Path::new(short.file)).expect("config");
    let scenario = cfg.law().expect("law").params().scenario;
    let expected = demo::total_cycles(&short).expect("cycles");
    let failed = srx_app::acceptance::evaluate(&s, scenario, expected)
        .into_iter()
        .filter(|c| PREFIX_CRITERIA.contains(&c.name) && !c.pass)
        .map(|c| c.name)
        .collect();
    (failed, s)
}
