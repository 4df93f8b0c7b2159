//! The `experiment` fuzz target's checks (fuzz/fuzz_targets/experiment.rs): see [`experiment`].

use crate::check_error_text;
use srx_arm::experiment::MAX_DURATION_S;
use srx_controller::config::ControllerConfig;
use srx_sim_ecu::SimConfig;
use std::path::Path;

/// The experiment-file loader as both processes use it: the controller's
/// `ControllerConfig::parse` and the simulator's `SimConfig::parse`, on
/// arbitrary text. Asserts: an error names the file and is one printable
/// line of bounded length (toml's message, made one line); a file either
/// process accepts has the numbers every run relies on finite and in range
/// (duration, rate), and accepting it twice gives the same answer.
pub fn experiment(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let file = Path::new("fuzz.toml");
    match ControllerConfig::parse(text, file) {
        Ok(c) => {
            let e = &c.experiment;
            assert!(e.duration_s.is_finite() && e.duration_s > 0.0 && e.duration_s <= MAX_DURATION_S);
            assert!(e.rate_hz.is_finite() && e.rate_hz > 0.0, "rate {}", e.rate_hz);
            assert!(e.period_s().is_finite() && e.period_s() > 0.0);
            for w in &c.warnings {
                check_error_text(w);
            }
            if let Some(law) = &c.controller.law {
                law.validate().expect("an accepted file's law validates");
            }
        }
        Err(e) => {
            let s = check_error_text(&e);
            assert!(s.starts_with("fuzz.toml"), "the error does not name the file: {s}");
        }
    }
    match SimConfig::parse(text, file) {
        Ok(c) => {
            let e = &c.experiment;
            assert!(e.duration_s.is_finite() && e.duration_s > 0.0 && e.duration_s <= MAX_DURATION_S);
            assert!(e.rate_hz.is_finite() && e.rate_hz > 0.0);
            c.validate(file).expect("an accepted configuration validates again");
        }
        Err(e) => {
            let s = check_error_text(&e);
            assert!(s.starts_with("fuzz.toml"), "the error does not name the file: {s}");
        }
    }
    let _ = SimConfig::absent_sections(text);
}
