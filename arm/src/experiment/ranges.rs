//! Physical ranges of the numbers in an experiment file, for a desk-sized
//! arm (links of centimetres to a metre or two, a few kilograms, a person's
//! forces): a value outside its key's range is a typo or a hostile file,
//! never an experiment, and is refused when the file loads, naming the key,
//! the value and the range (`docs/experiments.md`, "Ranges", lists them).
//!
//! [`check`] walks the file's values as the process typed them (so keys left
//! out are checked at their defaults too) and both processes check every
//! section, theirs and the other's, so they refuse the same files. The
//! checks that need more than one key (an inertia matrix that is positive
//! definite, limits inside the end stops, a positive duration) stay with the
//! sections' own `validate`. A number whose key has no entry in [`RANGES`]
//! (a key added later) must still be within ±[`ANY_MAX`].
//!
//! The sweep checks its perturbed configurations again
//! ([`check_section`]), so its perturbations stay inside the same ranges.

use super::ConfigError;
use serde::Serialize;
use std::path::Path;

/// The bound of a number whose key has no range of its own.
pub const ANY_MAX: f64 = 1e6;

/// One key's range: `pattern` is the dotted key, a `*` standing for any one
/// section name, the index of an array of tables left out
/// (`arm.joint.gear_ratio` is every joint's). Arrays of numbers are checked
/// element by element.
#[derive(Clone, Copy, Debug)]
pub struct Range {
    /// The dotted key, `*` for any one part.
    pub pattern: &'static str,
    /// Lowest allowed value.
    pub lo: f64,
    /// Highest allowed value.
    pub hi: f64,
    /// The unit, for the message (empty: none).
    pub unit: &'static str,
}

const fn r(pattern: &'static str, lo: f64, hi: f64, unit: &'static str) -> Range {
    Range { pattern, lo, hi, unit }
}

/// Where positions in the law's task space may be: image space is the PSD's
/// volts, Cartesian space metres, both a few units on a desk.
const POS: f64 = 1e3;

/// Every key's range. The first entry whose pattern matches is used.
pub const RANGES: &[Range] = &[
    // [experiment]
    r("experiment.duration_s", 0.01, super::MAX_DURATION_S, "s"),
    r("experiment.rate_hz", 100.0, 1000.0, "Hz"),
    // [controller.arm], [plant.arm]: the link parameters of (3)
    r("*.arm.l1", 0.01, 2.0, "m"),
    r("*.arm.l2", 0.01, 2.0, "m"),
    r("*.arm.lc1", 0.0, 2.0, "m"),
    r("*.arm.lc2", 0.0, 2.0, "m"),
    r("*.arm.m1", 0.01, 100.0, "kg"),
    r("*.arm.m2", 0.01, 100.0, "kg"),
    r("*.arm.i1", 0.0, 10.0, "kg m^2"),
    r("*.arm.i2", 0.0, 10.0, "kg m^2"),
    r("*.arm.rotor1", 0.0, 10.0, "kg m^2"),
    r("*.arm.rotor2", 0.0, 10.0, "kg m^2"),
    // [arm]: the joint drives
    r("arm.joint.node_id", 0.0, 127.0, ""),
    r("arm.joint.gear_ratio", 0.01, 1000.0, ""),
    r("arm.joint.direction", -1.0, 1.0, ""),
    r("arm.joint.zero_offset_rad", -20.0, 20.0, "rad"),
    r("arm.joint.torque_constant_nm_per_a", 0.0, 100.0, "N m/A"),
    r("arm.*.answer_timeout_s", 0.0, 60.0, "s"),
    r("arm.*.watchdog_timeout_s", 0.0, 60.0, "s"),
    r("arm.odrive.*_ms", 1.0, 10_000.0, "ms"),
    r("arm.odrive.vel_ramp_rate_turns_s2", 0.0, 10_000.0, "turns/s^2"),
    r("arm.mit.quick_stop_s", 0.0, 60.0, "s"),
    r("arm.mit.master_id", 0.0, 2047.0, ""),
    r("arm.mit.quick_stop_kd", 0.0, 100.0, "N m s/rad"),
    r("arm.mit.torque_max_nm", 0.0, 1e3, "N m"),
    r("arm.mit.velocity_max_rad_s", 0.0, 1e3, "rad/s"),
    r("arm.mit.position_max_rad", 0.0, 1e3, "rad"),
    // [controller.camera], [camera]: x_I = k R(phi) r + o (2)
    r("controller.camera.k", 1e-3, 1e5, "V/m"),
    r("camera.k_v_per_m", 1e-3, 1e5, "V/m"),
    r("controller.camera.phi", -7.0, 7.0, "rad"),
    r("camera.phi_rad", -7.0, 7.0, "rad"),
    r("controller.camera.offset", -1e4, 1e4, "V"),
    r("camera.offset_v", -1e4, 1e4, "V"),
    r("camera.centre_v", -POS, POS, "V"),
    r("camera.fov_half_v", 0.0, POS, "V"),
    r("camera.noise_v", 0.0, 10.0, "V"),
    r("camera.intensity_pct", 0.0, 100.0, "%"),
    // [controller.law]: the law (13) and its regions (5)-(8)
    r("controller.law.n", 2.0, 64.0, ""),
    r("controller.law.n_h", 2.0, 64.0, ""),
    r("controller.law.region.n_x", 2.0, 64.0, ""),
    r("controller.law.k_t", 0.0, 1e4, ""),
    r("controller.law.k_h", 0.0, 1e4, ""),
    r("controller.law.kappa_h", 0.0, 1e4, ""),
    r("controller.law.k_x", 0.0, 1e4, ""),
    r("controller.law.alpha", 0.0, 1e4, "1/s"),
    r("controller.law.k_s", 0.0, 1e4, ""),
    r("controller.law.l_d", 0.0, 1e4, ""),
    r("controller.law.theta_hat0", -1e3, 1e3, ""),
    r("controller.law.theta_min", -1e3, 1e3, ""),
    r("controller.law.theta_max", -1e3, 1e3, ""),
    r("controller.law.entry_margin", 0.0, POS, ""),
    r("controller.law.pinv_threshold", 0.0, 1.0, ""),
    r("controller.law.pinv_damping", 0.0, 1.0, ""),
    r("controller.law.reference_speed_limit", 0.0, 1e4, "/s"),
    r("controller.law.handover_s", 0.0, 60.0, "s"),
    r("controller.law.yield_s", 0.0, 60.0, "s"),
    r("controller.law.friction.l_f", 0.0, 1e4, ""),
    r("controller.law.friction.theta_f0", -1e3, 1e3, "N m"),
    r("controller.law.friction.theta_f_max", 0.0, 1e3, "N m"),
    r("controller.law.friction.smoothing_rad_s", 1e-6, 100.0, "rad/s"),
    r("controller.law.camera_adapt.l_c", 0.0, 1e4, ""),
    r("controller.law.camera_adapt.prediction_gain", 0.0, 1e4, ""),
    r("controller.law.camera_adapt.scale_range", 1e-6, 1e6, "V/m"),
    r("controller.law.camera_adapt.rotation_max_rad", 0.0, 1.6, "rad"),
    r("controller.law.region.lower", -POS, POS, ""),
    r("controller.law.region.upper", -POS, POS, ""),
    r("controller.law.region.radius", 0.0, POS, ""),
    r("controller.law.trajectory.omega", 0.0, 1e3, "rad/s"),
    r("controller.law.trajectory.*", -POS, POS, ""),
    // [controller.safety]
    r("controller.safety.*torque*_nm", 0.0, 1e3, "N m"),
    r("controller.safety.torque_slew_max_nm_per_s", 0.0, 1e7, "N m/s"),
    r("controller.safety.q_min_rad", -20.0, 20.0, "rad"),
    r("controller.safety.q_max_rad", -20.0, 20.0, "rad"),
    r("controller.safety.*_rad_s", 0.0, 1e3, "rad/s"),
    r("controller.safety.*_m_s", 0.0, 100.0, "m/s"),
    r("controller.safety.*_ns_per_m", 0.0, 1e5, "N s/m"),
    r("controller.safety.*_n", 0.0, 1e4, "N"),
    r("controller.safety.*_rad", 0.0, 20.0, "rad"),
    r("controller.safety.*_s", 0.0, 3600.0, "s"),
    r("controller.safety.*_periods", 0.0, 1e6, "periods"),
    r("controller.safety.*_rel", 0.0, 10.0, ""),
    // [controller.cycle]
    r("controller.cycle.deadline_fraction", 0.0, 1.0, ""),
    r("controller.cycle.lockstep_timeout_ms", 0.0, 3.6e6, "ms"),
    r("controller.cycle.realtime_priority", 1.0, 99.0, ""),
    // [plant]
    r("plant.q0_rad", -20.0, 20.0, "rad"),
    r("plant.qd0_rad_s", -100.0, 100.0, "rad/s"),
    r("plant.q_min_rad", -20.0, 20.0, "rad"),
    r("plant.q_max_rad", -20.0, 20.0, "rad"),
    r("plant.viscous_nms_per_rad", 0.0, 1e3, "N m s/rad"),
    r("plant.coulomb_nm", 0.0, 1e3, "N m"),
    r("plant.coulomb_smoothing_rad_s", 1e-6, 100.0, "rad/s"),
    r("plant.bias_torque_nm", -1e3, 1e3, "N m"),
    r("plant.stop_stiffness_nm_per_rad", 0.0, 1e7, "N m/rad"),
    r("plant.stop_damping_nms_per_rad", 0.0, 1e5, "N m s/rad"),
    r("plant.torque_max_nm", 0.0, 1e3, "N m"),
    r("plant.command_limit_nm", 0.0, 1e4, "N m"),
    r("plant.watchdog_periods", 1.0, 1000.0, "periods"),
    r("plant.max_step_s", 1e-7, 0.01, "s"),
    r("plant.payload.mass_kg", 0.0, 100.0, "kg"),
    r("plant.payload.at_s", 0.0, super::MAX_DURATION_S, "s"),
    r("plant.stop.*_rad_s2", 0.0, 1e5, "rad/s^2"),
    r("plant.stop.*_nms_per_rad", 0.0, 1e5, "N m s/rad"),
    r("plant.stop.*_nm", 0.0, 1e3, "N m"),
    r("plant.stop.*_rad_s", 0.0, 100.0, "rad/s"),
    r("plant.stop.*_s", 0.0, 3600.0, "s"),
    // [sensors]
    r("sensors.encoder_resolution_rad", 0.0, 0.1, "rad"),
    r("sensors.velocity_filter_s", 0.0, 1.0, "s"),
    r("sensors.force_noise_n", 0.0, 100.0, "N"),
    r("sensors.force_bias_n", -1e3, 1e3, "N"),
    r("sensors.force_range_n", 0.0, 1e4, "N"),
    // [person]
    r("person.stiffness_n_per_m", 0.0, 1e5, "N/m"),
    r("person.damping_ns_per_m", 0.0, 1e4, "N s/m"),
    r("person.intrinsic_damping_ns_per_m", 0.0, 1e4, "N s/m"),
    r("person.force_max_n", 0.0, 1e3, "N"),
    r("person.approach_speed_m_s", 0.0, 10.0, "m/s"),
    r("person.reaction_delay_s", 0.0, 10.0, "s"),
    r("person.muscle_time_s", 0.0, 10.0, "s"),
    r("person.integral_gain_n_per_m_s", 0.0, 1e5, "N/(m s)"),
    r("person.release_after_s", 0.0, 3600.0, "s"),
    r("person.*_m", -10.0, 10.0, "m"),
    r("person.adapt.stiffening_n_per_m2_s", 0.0, 1e8, "N/(m^2 s)"),
    r("person.adapt.error_dead_m", 0.0, 10.0, "m"),
    r("person.adapt.relax_time_s", 0.0, 3600.0, "s"),
    r("person.adapt.stiffness_max_n_per_m", 0.0, 1e6, "N/m"),
    r("person.adapt.damping_per_stiffness_s", 0.0, 10.0, "s"),
    r("person.adapt.velocity_weight_s", 0.0, 100.0, "s"),
];

/// Whether dotted `key` matches `pattern` part for part; a part of the
/// pattern with a `*` matches any part with the text around the `*`
/// (`*_s` matches `ramp_s`, `*torque*_nm` matches `torque_max_nm`).
fn matches(pattern: &str, key: &str) -> bool {
    let (mut p, mut k) = (pattern.split('.'), key.split('.'));
    loop {
        match (p.next(), k.next()) {
            (None, None) => return true,
            (Some(pp), Some(kk)) if part_matches(pp, kk) => {}
            _ => return false,
        }
    }
}

fn part_matches(pattern: &str, part: &str) -> bool {
    let mut pieces = pattern.split('*');
    let Some(first) = pieces.next() else {
        return pattern == part;
    };
    let Some(mut rest) = part.strip_prefix(first) else {
        return false;
    };
    let pieces: Vec<&str> = pieces.collect();
    if pieces.is_empty() {
        return rest.is_empty();
    }
    for (i, piece) in pieces.iter().enumerate() {
        if i + 1 == pieces.len() {
            return rest.ends_with(piece);
        }
        match rest.find(piece) {
            Some(at) => rest = &rest[at + piece.len()..],
            None => return false,
        }
    }
    true
}

/// The range of dotted `key` (array indices left out), if it has one.
pub fn range_of(key: &str) -> Option<&'static Range> {
    RANGES.iter().find(|r| matches(r.pattern, key))
}

/// Checks every number of `typed` (the file as the process typed it).
pub fn check<T: Serialize>(typed: &T, file: &Path) -> Result<(), ConfigError> {
    check_section(typed, "", file)
}

/// Checks every number of `value`, a section whose dotted key is `prefix`
/// (`""`: the whole file).
pub fn check_section<T: Serialize + ?Sized>(value: &T, prefix: &str, file: &Path) -> Result<(), ConfigError> {
    match toml::Value::try_from(value) {
        Ok(v) => walk(&v, prefix, prefix, file),
        // A value toml cannot hold has no numbers to check here.
        Err(_) => Ok(()),
    }
}

/// `key` is the dotted key shown (with array indices), `pattern_key` the one
/// matched against [`RANGES`] (without them).
fn walk(v: &toml::Value, key: &str, pattern_key: &str, file: &Path) -> Result<(), ConfigError> {
    let join = |a: &str, b: &str| if a.is_empty() { b.to_owned() } else { format!("{a}.{b}") };
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                walk(v, &join(key, k), &join(pattern_key, k), file)?;
            }
            Ok(())
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                walk(v, &format!("{key}[{i}]"), pattern_key, file)?;
            }
            Ok(())
        }
        toml::Value::Float(x) => check_number(*x, key, pattern_key, file),
        // An i64 beyond 2^53 rounds, but stays beyond every bound here.
        toml::Value::Integer(x) => check_number(*x as f64, key, pattern_key, file),
        _ => Ok(()),
    }
}

fn check_number(x: f64, key: &str, pattern_key: &str, file: &Path) -> Result<(), ConfigError> {
    // NaN and infinities are the sections' own checks' to name.
    if !x.is_finite() {
        return Ok(());
    }
    let (lo, hi, unit) = match range_of(pattern_key) {
        Some(r) => (r.lo, r.hi, r.unit),
        None => (-ANY_MAX, ANY_MAX, ""),
    };
    if (lo..=hi).contains(&x) {
        return Ok(());
    }
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    Err(ConfigError::invalid(
        file,
        key,
        &format!(
            "= {}: out of range, must be within [{}, {}]{unit} (the ranges for a desk-sized arm: docs/experiments.md, \"Ranges\")",
            short(x),
            short(lo),
            short(hi)
        ),
    ))
}

/// A number as a person writes it: `1e308`, not its 309 digits.
fn short(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-4..1e6).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_match_whole_parts_and_stars() {
        assert!(matches("*.arm.m1", "plant.arm.m1"));
        assert!(matches("*.arm.m1", "controller.arm.m1"));
        assert!(!matches("*.arm.m1", "plant.arm.m12"));
        assert!(!matches("*.arm.m1", "arm.m1"));
        assert!(matches("controller.safety.*_s", "controller.safety.ramp_s"));
        assert!(!matches("controller.safety.*_s", "controller.safety.ramp_m"));
        assert!(matches(
            "controller.safety.*torque*_nm",
            "controller.safety.torque_max_nm"
        ));
        assert!(matches("arm.odrive.*_ms", "arm.odrive.heartbeat_ms"));
    }

    #[test]
    fn a_value_out_of_its_range_names_the_key_the_value_and_the_range() {
        let t: toml::Table = toml::from_str("[plant.arm]\nm1 = 1e308\n").unwrap();
        let e = check(&t, Path::new("x.toml")).unwrap_err().to_string();
        assert!(
            e.starts_with("x.toml: key `plant.arm.m1` = 1e308: out of range")
                && e.contains("must be within [0.01, 100] kg"),
            "{e}"
        );
        let t: toml::Table = toml::from_str("[experiment]\nduration_s = 1e-300\n").unwrap();
        let e = check(&t, Path::new("x.toml")).unwrap_err().to_string();
        assert!(
            e.contains("`experiment.duration_s` = 1e-300:") && e.contains("[0.01, 86400] s"),
            "{e}"
        );
        let t: toml::Table = toml::from_str("[controller.law]\nk_s = [1.0, 1e308]\n").unwrap();
        let e = check(&t, Path::new("x.toml")).unwrap_err().to_string();
        assert!(e.contains("`controller.law.k_s[1]`"), "{e}");
        let t: toml::Table = toml::from_str("[[arm.joint]]\ngear_ratio = 1e9\n").unwrap();
        let e = check(&t, Path::new("x.toml")).unwrap_err().to_string();
        assert!(e.contains("`arm.joint[0].gear_ratio`"), "{e}");
    }

    #[test]
    fn a_key_without_a_range_of_its_own_is_still_bounded() {
        let t: toml::Table = toml::from_str("[controller.law]\nsome_new_gain = 1e9\n").unwrap();
        let e = check(&t, Path::new("x.toml")).unwrap_err().to_string();
        assert!(
            e.contains("`controller.law.some_new_gain`")
                && e.contains("= 1e9: out of range, must be within [-1e6, 1e6] ("),
            "{e}"
        );
        let t: toml::Table = toml::from_str("[controller.law]\nsome_new_gain = 3.0\n").unwrap();
        assert!(check(&t, Path::new("x.toml")).is_ok());
    }

    /// Every number in the shipped experiment files has a range of its own
    /// (a new key gets one when it is added), and the file's value is inside it.
    #[test]
    fn every_number_of_the_shipped_experiments_has_a_range_and_is_in_it() {
        fn numbers(v: &toml::Value, key: &str, out: &mut Vec<(String, f64)>) {
            match v {
                toml::Value::Table(t) => {
                    for (k, v) in t {
                        let key = if key.is_empty() {
                            k.clone()
                        } else {
                            format!("{key}.{k}")
                        };
                        numbers(v, &key, out);
                    }
                }
                toml::Value::Array(a) => a.iter().for_each(|v| numbers(v, key, out)),
                toml::Value::Float(x) => out.push((key.to_owned(), *x)),
                toml::Value::Integer(x) => out.push((key.to_owned(), *x as f64)),
                _ => {}
            }
        }
        fn files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
            for e in std::fs::read_dir(dir).unwrap().flatten() {
                let p = e.path();
                if p.is_dir() {
                    files(&p, out);
                } else if p.extension().is_some_and(|x| x == "toml") {
                    out.push(p);
                }
            }
        }
        let mut all = Vec::new();
        files(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments"), &mut all);
        assert!(all.len() >= 5, "{all:?}");
        let mut checked = 0;
        for f in &all {
            let v: toml::Value = toml::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
            let mut out = Vec::new();
            numbers(&v, "", &mut out);
            for (key, x) in out {
                let r = range_of(&key).unwrap_or_else(|| panic!("{}: {key} has no range in RANGES", f.display()));
                assert!((r.lo..=r.hi).contains(&x), "{}: {key} = {x} outside {r:?}", f.display());
                checked += 1;
            }
        }
        assert!(checked > 300, "{checked}");
    }
}
