//! The experiment file: one TOML file that both processes read, each taking
//! its own sections.
//!
//! ```toml
//! [experiment]   # shared by both processes: see ExperimentSection
//! [controller]   # srx-controller only: law, gains, estimates, safety limits
//! [plant]        # srx-sim-ecu only: the "true" arm, friction, limits, start
//! [camera]       # srx-sim-ecu only: the true camera mapping, field of view, noise
//! [sensors]      # srx-sim-ecu only: encoder, velocity filter, force sensor
//! [person]       # srx-sim-ecu only: the person who guides the arm
//! ```
//!
//! Each process deserialises the whole file into its own struct with
//! `#[serde(deny_unknown_fields)]` in which the other process's sections are
//! typed [`OtherSection`] (accepted, not interpreted). So a typo in a key or
//! a section name is refused by both, with the file, line and key named.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The names of all top-level sections an experiment file may have.
pub const SECTIONS: &[&str] = &["experiment", "controller", "plant", "camera", "sensors", "person"];

/// A section that belongs to the other process: kept as a table, not checked here.
pub type OtherSection = Option<toml::Table>;

/// `[experiment]`: what both processes must agree on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSection {
    /// Short name, used for output folders (`visual-tracking`).
    pub name: String,
    /// One line on what the experiment shows.
    #[serde(default)]
    pub description: String,
    /// How long a run lasts \[s\]; experiment time starts at the first Sync.
    pub duration_s: f64,
    /// Control rate \[Hz\] (100 to 1000; the default cycle is 500 Hz).
    #[serde(default = "default_rate_hz")]
    pub rate_hz: f64,
}

fn default_rate_hz() -> f64 {
    500.0
}

impl ExperimentSection {
    /// The control period T \[s\].
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Check the values that the type cannot: a positive duration, a rate in range.
    pub fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(ConfigError::invalid(
                file,
                "experiment.duration_s",
                "must be a positive number of seconds",
            ));
        }
        if !(100.0..=1000.0).contains(&self.rate_hz) {
            return Err(ConfigError::invalid(
                file,
                "experiment.rate_hz",
                "must be between 100 and 1000 Hz (the bus load sets the top)",
            ));
        }
        Ok(())
    }
}

/// An experiment file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file cannot be read.
    #[error("{file}: cannot read the experiment file: {source}")]
    Read {
        /// The file.
        file: String,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// The TOML does not parse or does not match the expected sections and keys.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The TOML parser's message (it names the line and the key).
        message: String,
    },
    /// A value parses but is not allowed.
    #[error("{file}: key `{key}` {why}")]
    Invalid {
        /// The file.
        file: String,
        /// The dotted key (`controller.law.k_s`).
        key: String,
        /// Why the value is refused.
        why: String,
    },
}

impl ConfigError {
    /// A value error naming the file and the dotted key.
    pub fn invalid(file: &Path, key: &str, why: &str) -> Self {
        ConfigError::Invalid {
            file: file.display().to_string(),
            key: key.to_string(),
            why: why.to_string(),
        }
    }
}

/// Read and deserialise an experiment file into `T` (the process's own view of it).
/// Errors name the file; parse errors also give the line, column and key
/// (toml's messages do).
pub fn load<T: DeserializeOwned>(file: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
        file: file.display().to_string(),
        source,
    })?;
    parse(&text, file)
}

/// Deserialise experiment text; `file` is only used to name the source in errors.
pub fn parse<T: DeserializeOwned>(text: &str, file: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        file: file.display().to_string(),
        message: e.to_string().trim_end().replace('\n', "\n  "),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct View {
        experiment: ExperimentSection,
        controller: OtherSection,
    }

    #[test]
    fn unknown_key_is_refused_with_its_name() {
        let text = "[experiment]\nname = \"x\"\nduration_s = 1.0\nrate_hz = 500.0\nbogus = 1\n";
        let e = parse::<View>(text, Path::new("exp.toml")).unwrap_err().to_string();
        assert!(e.starts_with("exp.toml:"), "{e}");
        assert!(e.contains("bogus"), "{e}");
    }

    #[test]
    fn other_process_sections_are_accepted_but_unknown_sections_are_not() {
        let ok = "[experiment]\nname = \"x\"\nduration_s = 1.0\n[controller]\nanything = 3\n";
        assert!(parse::<View>(ok, Path::new("e.toml")).is_ok());
        let bad = "[experiment]\nname = \"x\"\nduration_s = 1.0\n[controler]\n";
        let e = parse::<View>(bad, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.contains("controler"), "{e}");
    }

    #[test]
    fn rate_out_of_range_names_the_key() {
        let s = ExperimentSection {
            name: "x".into(),
            description: String::new(),
            duration_s: 1.0,
            rate_hz: 5000.0,
        };
        let e = s.validate(Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.contains("experiment.rate_hz"), "{e}");
    }
}
