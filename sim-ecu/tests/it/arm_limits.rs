//! The controller checks its limits against the arm's end stops, amplifier
//! saturation and force-sensor range as `srx_arm::experiment::ArmLimits`
//! reads them from `[plant]` and `[sensors]`; the simulated ECU simulates the
//! same keys. Both must read the same numbers, defaults included, or the
//! controller's check would guard an arm other than the one simulated.

use srx_arm::experiment::{ArmLimits, ExperimentSection, OtherSection};
use srx_sim_ecu::SimConfig;
use srx_testkit::Experiment;
use std::path::Path;

fn as_sim_reads(sim: &SimConfig) -> ArmLimits {
    ArmLimits {
        end_stop_min_rad: sim.plant.q_min_rad,
        end_stop_max_rad: sim.plant.q_max_rad,
        torque_saturation_nm: sim.plant.torque_max_nm,
        force_range_n: sim.sensors.force_range_n,
    }
}

#[test]
fn arm_limits_defaults_are_the_simulated_arms_defaults() {
    let sim = SimConfig::with_experiment(ExperimentSection {
        name: "x".into(),
        description: String::new(),
        duration_s: 1.0,
        rate_hz: 500.0,
    });
    assert_eq!(as_sim_reads(&sim), ArmLimits::default());
}

#[test]
fn arm_limits_of_the_shipped_files_are_what_the_simulated_ecu_reads() {
    #[derive(serde::Deserialize)]
    struct Sections {
        plant: OtherSection,
        sensors: OtherSection,
    }
    for e in Experiment::ALL {
        let text = e.text();
        let sim = SimConfig::parse(&text, &e.path()).unwrap();
        let s: Sections = toml::from_str(&text).unwrap();
        let read = ArmLimits::from_sections(&s.plant, &s.sensors, Path::new(e.file_name())).unwrap();
        assert_eq!(read, as_sim_reads(&sim), "{}", e.file_name());
    }
}
