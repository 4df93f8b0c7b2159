//! The experiment file: one TOML file that both processes read, each taking
//! its own sections.
//!
//! ```toml
//! [experiment]   # shared by both processes: see ExperimentSection
//! [arm]          # shared: the joint drives (joints::ArmSection; default the SRX-4CH's ECU)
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
//!
//! One exception: the arm's own hard limits, [`ArmLimits`] (where its end
//! stops begin, where its amplifiers saturate, the force sensor's range), are
//! stated once, in `[plant]` and `[sensors]`, and srx-controller reads those
//! few keys too, to check its own limits against them when the file loads.
//! The other way round, srx-sim-ecu reads the keys of `[controller.law]`
//! that say where the law is ([`law::LawGeometry`]), to draw the run on its
//! person page; [`law`] holds their types, which the controller's law
//! section is made of.

use crate::model::{ArmParams, Camera};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub mod joints;
pub mod law;
pub mod mit;
pub mod ranges;

/// The names of all top-level sections an experiment file may have.
pub const SECTIONS: &[&str] = &[
    "experiment",
    "arm",
    "controller",
    "plant",
    "camera",
    "sensors",
    "person",
];

/// A section that belongs to the other process: kept as a table, not checked here.
pub type OtherSection = Option<toml::Table>;

/// The longest `experiment.duration_s` \[s\]: one day. The paper's runs last
/// seconds; a day of 1 kHz cycles still counts in a `u32`.
pub const MAX_DURATION_S: f64 = 86_400.0;

/// The largest experiment file either process reads \[bytes\]. The shipped
/// files are a few kilobytes; a larger one is the wrong file (`/dev/zero`),
/// refused before it is read whole.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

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
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= MAX_DURATION_S) {
            return Err(ConfigError::invalid(
                file,
                "experiment.duration_s",
                &format!("must be a positive number of seconds, at most {MAX_DURATION_S} (one day)"),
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

/// The arm's own hard limits as the experiment file states them: where its
/// end stops begin, where its amplifiers saturate, and the range of its force
/// sensor. The keys are `[plant] q_min_rad`, `q_max_rad`, `torque_max_nm` and
/// `[sensors] force_range_n`: the simulated ECU simulates them, and
/// srx-controller checks its `[controller.safety]` limits against them (a
/// joint limit inside the end stops, a torque limit below the saturation, a
/// force limit below the range). A file for a real arm states the arm's data
/// sheet values under the same keys. A key that is absent takes the value
/// of [`ArmLimits::default`], which is also the simulated ECU's default.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmLimits {
    /// Where the end stops begin, lower side, per joint \[rad\] (`plant.q_min_rad`).
    pub end_stop_min_rad: [f64; 2],
    /// Where the end stops begin, upper side, per joint \[rad\] (`plant.q_max_rad`).
    pub end_stop_max_rad: [f64; 2],
    /// The amplifiers' saturation per joint \[N m\] (`plant.torque_max_nm`).
    pub torque_saturation_nm: [f64; 2],
    /// The force sensor's range per axis \[N\] (`sensors.force_range_n`);
    /// beyond it the sensor clips and reports Saturated.
    pub force_range_n: f64,
}

impl Default for ArmLimits {
    /// The SRX-4CH estimates (the joint stops and the amplifiers are not
    /// measured on a real arm; the force sensor is a 100 N class sensor).
    fn default() -> Self {
        ArmLimits {
            end_stop_min_rad: [-2.6, -2.5],
            end_stop_max_rad: [2.6, 2.5],
            torque_saturation_nm: [60.0, 30.0],
            force_range_n: 100.0,
        }
    }
}

impl ArmLimits {
    /// The limits stated in `plant` and `sensors` (the file's `[plant]` and
    /// `[sensors]` tables, as the controller keeps them); absent keys take the
    /// defaults. A key of the wrong shape or a non-finite value is an error
    /// naming the file and the key.
    pub fn from_sections(plant: &OtherSection, sensors: &OtherSection, file: &Path) -> Result<Self, ConfigError> {
        let d = ArmLimits::default();
        let pair = |key: &str, default: [f64; 2]| -> Result<[f64; 2], ConfigError> {
            let Some(v) = plant.as_ref().and_then(|t| t.get(key)) else {
                return Ok(default);
            };
            match v.clone().try_into::<[f64; 2]>() {
                Ok(p) if p.iter().all(|x| x.is_finite()) => Ok(p),
                _ => Err(ConfigError::invalid(
                    file,
                    &format!("plant.{key}"),
                    "must be two finite numbers [joint 1, joint 2]",
                )),
            }
        };
        let force_range_n = match sensors.as_ref().and_then(|t| t.get("force_range_n")) {
            None => d.force_range_n,
            Some(v) => match v.clone().try_into::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => x,
                _ => {
                    return Err(ConfigError::invalid(
                        file,
                        "sensors.force_range_n",
                        "must be a positive number of newtons",
                    ));
                }
            },
        };
        Ok(ArmLimits {
            end_stop_min_rad: pair("q_min_rad", d.end_stop_min_rad)?,
            end_stop_max_rad: pair("q_max_rad", d.end_stop_max_rad)?,
            torque_saturation_nm: pair("torque_max_nm", d.torque_saturation_nm)?,
            force_range_n,
        })
    }
}

impl ArmLimits {
    /// The keys of the arm's hard limits that `plant` and `sensors` do not
    /// state (dotted: `plant.q_min_rad`), which [`ArmLimits::from_sections`]
    /// takes from [`ArmLimits::default`]: a file for a real arm should state
    /// them all, so the controller says which it defaulted.
    pub fn absent_keys(plant: &OtherSection, sensors: &OtherSection) -> Vec<&'static str> {
        let has = |t: &OtherSection, k: &str| t.as_ref().is_some_and(|t| t.contains_key(k));
        let mut out = Vec::new();
        for (key, dotted) in [
            ("q_min_rad", "plant.q_min_rad"),
            ("q_max_rad", "plant.q_max_rad"),
            ("torque_max_nm", "plant.torque_max_nm"),
        ] {
            if !has(plant, key) {
                out.push(dotted);
            }
        }
        if !has(sensors, "force_range_n") {
            out.push("sensors.force_range_n");
        }
        out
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
/// A file larger than [`MAX_FILE_BYTES`] is refused after reading at most one
/// byte more than that.
pub fn load<T: DeserializeOwned + Serialize>(file: &Path) -> Result<T, ConfigError> {
    parse(&read_text(file)?, file)
}

/// The text of an experiment file, at most [`MAX_FILE_BYTES`] long (read with
/// `take`, so an endless file such as `/dev/zero` ends at the limit).
pub fn read_text(file: &Path) -> Result<String, ConfigError> {
    use std::io::Read;
    let read_err = |source| ConfigError::Read {
        file: file.display().to_string(),
        source,
    };
    let f = std::fs::File::open(file).map_err(read_err)?;
    let mut bytes = Vec::new();
    f.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(read_err)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(ConfigError::Parse {
            file: file.display().to_string(),
            message: format!(
                "larger than {MAX_FILE_BYTES} bytes, the most an experiment file may be: is it the right file?"
            ),
        });
    }
    String::from_utf8(bytes).map_err(|e| ConfigError::Parse {
        file: file.display().to_string(),
        message: format!(
            "not UTF-8 text (byte {} is invalid): is it an experiment file?",
            e.utf8_error().valid_up_to()
        ),
    })
}

/// Checks `[controller.arm]` or `[plant.arm]` (`prefix` is the section's
/// dotted name): positive finite lengths and masses, centre-of-mass
/// distances, inertias and rotor inertias finite and not negative, and an
/// inertia matrix M(q) of (3) that is positive definite for every q2 (th3 > 0
/// and th1 th3 - th3^2 - th2^2 > 0, its determinant at cos^2 q2 = 1).
pub fn check_arm(file: &Path, prefix: &str, a: &ArmParams) -> Result<(), ConfigError> {
    for (key, v) in [("l1", a.l1), ("l2", a.l2), ("m1", a.m1), ("m2", a.m2)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(ConfigError::invalid(
                file,
                &format!("{prefix}.{key}"),
                &format!("= {v}: must be a positive finite number"),
            ));
        }
    }
    for (key, v) in [
        ("lc1", a.lc1),
        ("lc2", a.lc2),
        ("i1", a.i1),
        ("i2", a.i2),
        ("rotor1", a.rotor1),
        ("rotor2", a.rotor2),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(ConfigError::invalid(
                file,
                &format!("{prefix}.{key}"),
                &format!("= {v}: must be a finite number, zero or positive"),
            ));
        }
    }
    let th = a.theta();
    if !(th.iter().all(|x| x.is_finite()) && th[2] > 0.0 && th[0] * th[2] - th[2] * th[2] - th[1] * th[1] > 0.0) {
        return Err(ConfigError::invalid(
            file,
            prefix,
            "gives an inertia matrix that is not positive definite (link 2 needs mass or inertia)",
        ));
    }
    Ok(())
}

/// Checks a camera mapping (`prefix`: `controller.camera`): a positive
/// finite scale `k`, a finite angle `phi` and finite `offset`.
pub fn check_camera(file: &Path, prefix: &str, c: &Camera) -> Result<(), ConfigError> {
    if !(c.k.is_finite() && c.k > 0.0) {
        return Err(ConfigError::invalid(
            file,
            &format!("{prefix}.k"),
            "must be positive (V/m)",
        ));
    }
    if !c.phi.is_finite() {
        return Err(ConfigError::invalid(
            file,
            &format!("{prefix}.phi"),
            "must be a finite angle in rad",
        ));
    }
    if !c.offset.iter().all(|x| x.is_finite()) {
        return Err(ConfigError::invalid(
            file,
            &format!("{prefix}.offset"),
            "must be two finite numbers [V]",
        ));
    }
    Ok(())
}

/// Deserialise experiment text; `file` is only used to name the source in errors.
///
/// An array longer than its key takes (`torque_max_nm = [5, 2, 1]`) is
/// refused with the key: serde reads the first two of a `[f64; 2]` and drops
/// the rest without a word, so the typed value is written back and every
/// array compared with the file's.
pub fn parse<T: DeserializeOwned + Serialize>(text: &str, file: &Path) -> Result<T, ConfigError> {
    let typed: T = parse_only(text, file)?;
    if let (Ok(raw), Ok(toml::Value::Table(back))) =
        (toml::from_str::<toml::Table>(text), toml::Value::try_from(&typed))
    {
        let mut path = String::new();
        if let Some((key, got, want)) = array_length_mismatch(&raw, &back, &mut path) {
            return Err(ConfigError::invalid(
                file,
                &key,
                &format!("has {got} elements: must have exactly {want}"),
            ));
        }
    }
    Ok(typed)
}

/// The first array of `raw` whose length differs from the same key's in
/// `typed`: (dotted key, length in the file, length the key takes).
fn array_length_mismatch(raw: &toml::Table, typed: &toml::Table, path: &mut String) -> Option<(String, usize, usize)> {
    for (k, v) in raw {
        let Some(t) = typed.get(k) else { continue };
        let len = path.len();
        if !path.is_empty() {
            path.push('.');
        }
        path.push_str(k);
        let found = match (v, t) {
            (toml::Value::Array(a), toml::Value::Array(b)) if a.len() != b.len() => {
                Some((path.clone(), a.len(), b.len()))
            }
            (toml::Value::Table(a), toml::Value::Table(b)) => array_length_mismatch(a, b, path),
            _ => None,
        };
        path.truncate(len);
        if found.is_some() {
            return found;
        }
    }
    None
}

fn parse_only<T: DeserializeOwned>(text: &str, file: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        file: file.display().to_string(),
        message: one_line(&e.to_string()),
    })
}

/// toml's error, which draws the offending line of the file under a header
/// (`TOML parse error at line 3, column 9`, the line, a caret, the message),
/// as one line: `header: message (line: TEXT)`, the file's text made
/// printable and cut short ([`printable`]).
fn one_line(msg: &str) -> String {
    let mut head: Option<&str> = None;
    let mut source: Option<&str> = None;
    let mut what: Vec<&str> = Vec::new();
    for l in msg.lines() {
        let t = l.trim();
        if t.is_empty() {
            continue;
        }
        if head.is_none() {
            head = Some(t);
            continue;
        }
        if t.starts_with('|') {
            continue;
        }
        match t.split_once('|') {
            Some((n, rest)) if !n.trim().is_empty() && n.trim().bytes().all(|b| b.is_ascii_digit()) => {
                source.get_or_insert(rest.strip_prefix(' ').unwrap_or(rest));
            }
            _ => what.push(t),
        }
    }
    let mut out = printable(head.unwrap_or("cannot parse the file"));
    if !what.is_empty() {
        out.push_str(": ");
        out.push_str(&printable(&what.join("; ")));
    }
    if let Some(src) = source {
        out.push_str(&format!(" (line: {})", printable(src.trim_end())));
    }
    out
}

/// The longest piece of a parse error shown \[chars\]: toml quotes the
/// offending line of the file, which may be 100 KB long.
const ERROR_LINE_MAX_CHARS: usize = 160;

/// One line of an error that quotes the file, safe for a terminal: control
/// characters (ANSI escapes, carriage returns) escaped, cut after
/// [`ERROR_LINE_MAX_CHARS`] characters of what is shown (an escaped
/// character counts as its escape: `\u{11}` is six).
fn printable(line: &str) -> String {
    let mut out = String::new();
    let mut shown = 0;
    for c in line.chars() {
        let width = if c.is_control() { c.escape_default().count() } else { 1 };
        if shown + width > ERROR_LINE_MAX_CHARS {
            out.push_str("...");
            break;
        }
        shown += width;
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize, Serialize, Debug)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct View {
        experiment: ExperimentSection,
        controller: OtherSection,
    }

    /// Found by the `experiment` fuzz target: a line of control characters
    /// quoted by toml's error grew sixfold when escaped, past 1 KB.
    #[test]
    fn a_quoted_line_of_control_characters_stays_short_once_escaped() {
        let text = format!("xp{}\n", "\u{11}".repeat(400));
        let e = parse::<View>(&text, Path::new("exp.toml")).unwrap_err().to_string();
        assert!(e.len() < 600, "{} bytes: {e}", e.len());
        assert!(!e.chars().any(|c| c.is_control()), "{e:?}");
        assert!(e.contains("\\u{11}") && e.ends_with("...)"), "{e}");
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

    #[derive(Deserialize, Serialize, Debug)]
    #[allow(dead_code)]
    struct Both {
        plant: OtherSection,
        sensors: OtherSection,
    }

    fn arm_limits(text: &str) -> Result<ArmLimits, String> {
        let b: Both = parse(text, Path::new("e.toml")).map_err(|e| e.to_string())?;
        ArmLimits::from_sections(&b.plant, &b.sensors, Path::new("e.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn arm_limits_come_from_plant_and_sensors_with_defaults_for_absent_keys() {
        let l = arm_limits(
            "[plant]\nq_max_rad = [2.0, 1.5]\ntorque_max_nm = [40, 20]\nmass = 1\n[sensors]\nforce_range_n = 50.0\n",
        )
        .unwrap();
        assert_eq!(l.end_stop_max_rad, [2.0, 1.5]);
        assert_eq!(l.end_stop_min_rad, ArmLimits::default().end_stop_min_rad);
        assert_eq!(l.torque_saturation_nm, [40.0, 20.0]);
        assert_eq!(l.force_range_n, 50.0);
        assert_eq!(arm_limits("").unwrap(), ArmLimits::default());
    }

    #[test]
    fn malformed_arm_limits_name_the_key() {
        for (text, key) in [
            ("[plant]\nq_min_rad = [1.0]\n", "plant.q_min_rad"),
            ("[plant]\ntorque_max_nm = \"big\"\n", "plant.torque_max_nm"),
            ("[sensors]\nforce_range_n = -3.0\n", "sensors.force_range_n"),
        ] {
            let e = arm_limits(text).unwrap_err();
            assert!(e.contains("e.toml") && e.contains(key), "{e}");
        }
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
