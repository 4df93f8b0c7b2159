//! The shipped experiment files as test fixtures.
//!
//! The law tests, benches and end-to-end tests read `experiments/*.toml`
//! rather than a pasted copy of its values, so a change to a shipped file is
//! a change to what they test. Where a test needs other values (a gain the
//! test's derivation assumes, a key to break for a validation test), it loads
//! the file and names the change with [`LawToml::set`] / [`LawToml::remove`].

use srx_arm::model::{ArmParams, Camera};
use srx_controller::config::ControllerConfig;
use srx_controller::law::{LawConfig, TrackingLaw};
use std::path::{Path, PathBuf};

/// The workspace's `experiments/` folder.
pub fn experiments_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments")
}

/// `experiments/<name>` (e.g. `"setpoint.toml"`).
pub fn experiment_path(name: &str) -> PathBuf {
    experiments_dir().join(name)
}

/// The paper's two experiments, as shipped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Experiment {
    /// Experiment 1 (section V.A), `experiments/visual-tracking.toml`:
    /// human-robot, image space, a circle.
    VisualTracking,
    /// Experiment 2 (section V.B), `experiments/setpoint.toml`:
    /// robot-human, Cartesian, a setpoint.
    Setpoint,
}

impl Experiment {
    /// Both, in the paper's order.
    pub const ALL: [Experiment; 2] = [Experiment::VisualTracking, Experiment::Setpoint];

    /// The file's name in `experiments/`.
    pub fn file_name(self) -> &'static str {
        match self {
            Experiment::VisualTracking => "visual-tracking.toml",
            Experiment::Setpoint => "setpoint.toml",
        }
    }

    /// The file's path.
    pub fn path(self) -> PathBuf {
        experiment_path(self.file_name())
    }

    /// The file's text.
    pub fn text(self) -> String {
        let p = self.path();
        std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    }

    /// The file as the controller loads it (parsed and checked).
    pub fn controller_config(self) -> ControllerConfig {
        let p = self.path();
        ControllerConfig::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
    }

    /// `[controller.camera]`: the controller's camera estimate.
    pub fn camera(self) -> Camera {
        self.controller_config().controller.camera
    }

    /// `[controller.arm]`: the controller's arm estimate.
    pub fn arm(self) -> ArmParams {
        self.controller_config().controller.arm
    }

    /// `[controller.law]` as shipped, as a table to change.
    pub fn law_toml(self) -> LawToml {
        let table: toml::Table = toml::from_str(&self.text()).unwrap_or_else(|e| panic!("{}: {e}", self.file_name()));
        match table.get("controller").and_then(|c| c.get("law")) {
            Some(toml::Value::Table(law)) => LawToml(law.clone()),
            _ => panic!("{}: no [controller.law]", self.file_name()),
        }
    }

    /// `[controller.law]` as shipped.
    pub fn law_config(self) -> LawConfig {
        self.law_toml().config()
    }

    /// The law the law_* tests were written for: the shipped
    /// `[controller.law]` with K_s = diag(2, 2) N m s/rad (1/gamma^2 = 3 in
    /// theorem 1, sliding time constants of about 0.6 s and 0.06 s on the
    /// simulated plant; the shipped experiment 1 uses 20 against the sim's
    /// friction) and without `reference_speed_limit` (the paper's law (11)
    /// exactly; law_speed_limit.rs sets it back) or `entry_margin` (the
    /// paper's (9) exactly; law_speed_limit.rs tests the shipped law with both).
    pub fn law_test_toml(self) -> LawToml {
        let law = self.law_toml().set("k_s = [2.0, 2.0]").remove("reference_speed_limit");
        if law.0.contains_key("entry_margin") {
            law.remove("entry_margin")
        } else {
            law
        }
    }

    /// [`Self::law_test_toml`], parsed.
    pub fn law_test_config(self) -> LawConfig {
        self.law_test_toml().config()
    }

    /// `law` with this experiment's arm and camera estimates.
    pub fn tracking_law(self, law: &LawConfig) -> TrackingLaw {
        let c = self.controller_config().controller;
        TrackingLaw::new(law, &c.arm, &c.camera).unwrap_or_else(|e| panic!("{}: {e}", self.file_name()))
    }
}

/// A `[controller.law]` table loaded from a shipped file, to change and parse.
#[derive(Clone, Debug, PartialEq)]
pub struct LawToml(pub toml::Table);

impl LawToml {
    /// Merge TOML text into the table: `set("n = 5")`,
    /// `set("region.upper = [-3.5, 3.0]")`; tables merge, other values replace.
    pub fn set(mut self, toml_text: &str) -> Self {
        let add: toml::Table = toml::from_str(toml_text).unwrap_or_else(|e| panic!("{toml_text}: {e}"));
        merge(&mut self.0, add);
        self
    }

    /// Remove a key (dotted for nested tables: `"region.upper"`); panics when
    /// it is not there, so a test's edit cannot silently miss.
    pub fn remove(mut self, dotted: &str) -> Self {
        let mut keys: Vec<&str> = dotted.split('.').collect();
        let last = keys.pop().expect("a key");
        let mut t = &mut self.0;
        for k in keys {
            t = match t.get_mut(k) {
                Some(toml::Value::Table(inner)) => inner,
                _ => panic!("no table {k} in {dotted}"),
            };
        }
        assert!(t.remove(last).is_some(), "no key {dotted} to remove");
        self
    }

    /// Whether a (dotted) key is present.
    pub fn has(&self, dotted: &str) -> bool {
        let mut v: Option<&toml::Value> = None;
        let mut t = Some(&self.0);
        for k in dotted.split('.') {
            v = t.and_then(|t| t.get(k));
            t = v.and_then(|v| v.as_table());
        }
        v.is_some()
    }

    /// The table as TOML text.
    pub fn text(&self) -> String {
        toml::to_string(&self.0).expect("a TOML table serialises")
    }

    /// Parse as a [`LawConfig`] (serde's checks only; `validate` is the law's).
    pub fn parse(&self) -> Result<LawConfig, toml::de::Error> {
        toml::from_str(&self.text())
    }

    /// [`Self::parse`], which must succeed.
    pub fn config(&self) -> LawConfig {
        self.parse()
            .unwrap_or_else(|e| panic!("test law config: {e}\n{}", self.text()))
    }
}

fn merge(into: &mut toml::Table, add: toml::Table) {
    for (k, v) in add {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}
