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
