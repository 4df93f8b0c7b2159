//! The experiment files built into the binary, so the demo runs from anywhere.

use super::DemoError;
use srx_controller::config::ControllerConfig;
use std::path::Path;

/// An experiment file built into the binary, so the demo runs from anywhere.
#[derive(Clone, Copy, Debug)]
pub struct BuiltinExperiment {
    /// Output folder name.
    pub name: &'static str,
    /// Where the text came from (for error messages).
    pub file: &'static str,
    /// The TOML text.
    pub text: &'static str,
}

/// The paper's two experiments, as shipped in `experiments/`.
pub const EXPERIMENTS: [BuiltinExperiment; 2] = [
    BuiltinExperiment {
        name: "visual-tracking",
        file: "experiments/visual-tracking.toml",
        text: include_str!("../../../experiments/visual-tracking.toml"),
    },
    BuiltinExperiment {
        name: "setpoint",
        file: "experiments/setpoint.toml",
        text: include_str!("../../../experiments/setpoint.toml"),
    },
];

/// The number of cycles an experiment runs (for the progress bar).
pub fn total_cycles(exp: &BuiltinExperiment) -> Result<u64, DemoError> {
    let cfg = ControllerConfig::parse(exp.text, Path::new(exp.file))?;
    Ok((cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64)
}
