//! The paper's own control parameters (`experiments/paper/*.toml`), and why
//! each departure of the shipped files from them is there.
//!
//! - The paper files are the shipped files with exactly the printed gains and
//!   without the reference speed limit (nothing else differs).
//! - What the printed gains do on this plant, pinned: which term of (13)
//!   asks for how many N m, and when, before the controller faults on its
//!   torque limit.
//! - Each departure of the shipped files, taken out alone: the run without it
//!   misses its acceptance (or, where it does not, the test says so).

use srx_app::demo::{BuiltinExperiment, Summary};
use srx_controller::config::ControllerConfig;
use srx_tests::files::{self, experiment as file_experiment, experiments_dir, without_table};
use std::path::{Path, PathBuf};
use toml::Value;

/// The shipped `file` with its `key = ` line replaced (`Some(line)`) or
/// removed (`None`).
fn shipped_with(file: &str, key: &str, line: Option<&str>, name: &'static str) -> BuiltinExperiment {
    files::with_line(file_experiment(file, name), &format!("{key} = "), line)
}

fn run(exp: &BuiltinExperiment) -> Summary {
    files::run_in(&PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("paper-gains"), exp)
}

/// A run of the shipped `file` with the paper's K_s (`k_s_line`), asserted to
/// complete.
fn completed_run_with_papers_k_s(file: &str, k_s_line: &str, name: &'static str) -> Summary {
    let s = run(&shipped_with(file, "k_s", Some(k_s_line), name));
    assert_eq!(s.outcome, "completed", "{file} with {k_s_line}");
    s
}

fn torque_limit(exp: &BuiltinExperiment) -> [f64; 2] {
    let cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    cfg.controller.safety.torque_max_nm
}

fn law<'a>(v: &'a Value, file: &str) -> &'a toml::Table {
    v.get("controller")
        .and_then(|c| c.get("law"))
        .and_then(Value::as_table)
        .unwrap_or_else(|| panic!("{file}: no [controller.law]"))
}

/// A file and its printed gains: (key, value(s)).
type Printed = (&'static str, &'static [(&'static str, &'static [f64])]);

#[test]
fn paper_files_are_the_shipped_ones_with_the_printed_gains_and_no_speed_limit() {
    let printed: [Printed; 2] = [
        (
            "visual-tracking.toml",
            &[
                ("alpha", &[50.0]),
                ("k_t", &[3.5]),
                ("k_h", &[3.5]),
                ("kappa_h", &[0.7]),
                ("k_s", &[1e-4, 1e-4]),
                ("l_d", &[1e-4, 1e-4, 1e-4]),
            ],
        ),
        (
            "setpoint.toml",
            &[
                ("alpha", &[10.0]),
                ("k_x", &[2.0]),
                ("k_s", &[0.05, 0.05]),
                ("l_d", &[1e-4, 1e-4, 1e-4]),
            ],
        ),
    ];
    for (file, gains) in printed {
        let read = |p: &Path| -> Value {
            toml::from_str(&std::fs::read_to_string(p).unwrap()).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        };
        let mut shipped = read(&experiments_dir().join(file));
        let mut paper = read(&experiments_dir().join("paper").join(file));
        for (key, want) in gains {
            let got: Vec<f64> = match &law(&paper, file)[*key] {
                Value::Array(a) => a.iter().map(|v| v.as_float().unwrap()).collect(),
                v => vec![v.as_float().unwrap()],
            };
            assert_eq!(got, *want, "paper/{file}: {key}");
        }
        assert!(!law(&paper, file).contains_key("reference_speed_limit"), "paper/{file}");
        assert!(!law(&paper, file).contains_key("friction"), "paper/{file}");
        assert!(!law(&paper, file).contains_key("adapt_in"), "paper/{file}");
        assert!(!law(&paper, file).contains_key("entry_margin"), "paper/{file}");
        assert!(!law(&paper, file).contains_key("theta_max"), "paper/{file}");
        let person = paper.get("person").and_then(Value::as_table);
        assert_eq!(
            person.and_then(|p| p.get("enabling_switch")),
            Some(&Value::Boolean(false)),
            "paper/{file}: the paper's person has no enabling switch"
        );
        // Nothing else differs: drop the gains and the names and compare.
        for v in [&mut shipped, &mut paper] {
            let t = v.as_table_mut().unwrap();
            let e = t.get_mut("experiment").and_then(Value::as_table_mut).unwrap();
            e.remove("name");
            e.remove("description");
            let l = t
                .get_mut("controller")
                .and_then(|c| c.get_mut("law"))
                .and_then(Value::as_table_mut)
                .unwrap();
            for (key, _) in gains {
                l.remove(*key);
            }
            l.remove("reference_speed_limit");
            l.remove("friction");
            l.remove("adapt_in");
            l.remove("entry_margin");
            l.remove("theta_min");
            l.remove("theta_max");
            // The paper's person has no handle switch (the shipped one does).
            if let Some(p) = t.get_mut("person").and_then(Value::as_table_mut) {
                p.remove("enabling_switch");
            }
        }
        assert_eq!(
            shipped, paper,
            "paper/{file} differs from {file} beyond the printed gains"
        );
    }
}

#[test]
fn papers_gains_in_experiment_1_fault_on_the_feedforward_across_the_field_of_view_edge() {
    let exp = file_experiment("paper/visual-tracking.toml", "paper-visual-tracking");
    let limit = torque_limit(&exp);
    let s = run(&exp);
    assert!(
        s.outcome.starts_with("fault: commanded torque over limit"),
        "{}",
        s.outcome
    );
    // The person brings the spot into the view at ~1.0 s; within 0.05 s the
    // law asks for more than joint 1's limit.
    let entry = s.region_entry_time_s.expect("the spot entered the view");
    let p = s.peak_law_torque.expect("a peak torque");
    assert!((0.9..1.1).contains(&entry), "entry at {entry} s");
    assert!(
        p.t_s >= entry && p.t_s - entry < 0.05,
        "peak at {} s, entry {entry} s",
        p.t_s
    );
    assert!(p.tau_nm[0].abs() > limit[0], "{p:?}");
    // It is the feed-forward Y_d theta_hat (through qddot_r across the steep
    // f_h shell): > 95 % of tau1; K_s s is negligible at K_s = 1e-4.
    assert!(p.feedforward_term_nm[0].abs() > 0.95 * p.tau_nm[0].abs(), "{p:?}");
    assert!(p.damping_term_nm[0].abs() < 0.01, "{p:?}");
    // The arm had barely started: the reference tip speed is modest.
    assert!(p.reference_tip_speed_m_s < 1.0, "{p:?}");
    assert_eq!(s.cycles, p.cycle + 1, "the run ends in the cycle that asked for it");
}

#[test]
fn papers_gains_in_experiment_2_fault_in_the_first_cycles_on_the_damping_of_a_171_m_s_reference() {
    let exp = file_experiment("paper/setpoint.toml", "paper-setpoint");
    let limit = torque_limit(&exp);
    let s = run(&exp);
    assert!(
        s.outcome.starts_with("fault: commanded torque over limit"),
        "{}",
        s.outcome
    );
    assert!(s.cycles <= 5, "faulted after {} cycles", s.cycles);
    assert!(s.region_entry_time_s.is_none());
    let p = s.peak_law_torque.expect("a peak torque");
    assert!(p.tau_nm[0].abs() > limit[0], "{p:?}");
    // 0.13 m from r_d, alpha J^+ Delta eps asks the tip for > 100 m/s, and
    // -K_s s turns that into most of tau1 even at K_s = 0.05.
    assert!(p.reference_tip_speed_m_s > 100.0, "{p:?}");
    assert!(p.damping_term_nm[0].abs() > 0.75 * p.tau_nm[0].abs(), "{p:?}");
}

#[test]
fn shipped_experiments_fault_without_the_reference_speed_limit() {
    for (file, name) in [
        ("visual-tracking.toml", "visual-tracking-no-speed-limit"),
        ("setpoint.toml", "setpoint-no-speed-limit"),
    ] {
        // The paper's person, without the handle's enabling switch: with
        // it the robot yields at entry and blends its drive in, which is
        // another way the shipped files keep the torque in range.
        let exp = files::with_line(
            shipped_with(file, "reference_speed_limit", None, name),
            "[person]",
            Some("[person]\nenabling_switch = false"),
        );
        let s = run(&exp);
        assert!(
            s.outcome.starts_with("fault: commanded torque over limit"),
            "{name}: {}",
            s.outcome
        );
    }
}

#[test]
fn setpoint_robot_stops_outside_the_circle_without_the_entry_margin() {
    // The paper's (9): Delta eps (10) vanishes at the circle's edge like f^3,
    // so the robot only approaches it and the plant's friction holds the arm
    // short of it. The shipped person takes over only inside the circle, so
    // the run ends with the arm outside, never having entered.
    let exp = shipped_with("setpoint.toml", "entry_margin", None, "setpoint-no-entry-margin");
    let s = run(&exp);
    assert_eq!(s.outcome, "completed");
    assert_eq!(s.region_entry_time_s, None, "{s:#?}");
    let to_rd = s.final_error_to_r_d.expect("an error to r_d");
    assert!(
        (0.1..0.105).contains(&to_rd),
        "stopped {to_rd} m from r_d (circle 0.1 m)"
    );
    // As shipped, the robot enters by itself and the person brings it to r_d.
    let with = run(&file_experiment("setpoint.toml", "setpoint-as-shipped"));
    assert!(with.region_entry_time_s.is_some_and(|t| t < 1.0), "{with:#?}");
    assert!(with.final_error_to_r_d.is_some_and(|e| e < 0.002), "{with:#?}");
}

/// Experiment 1 for 60 s with the controller's camera misestimated (k 10 %
/// low, phi 3 deg off) and the plant's friction at 0.58x: the worst corner
/// `srx-controller sweep` found.
fn misestimated_camera(exp: BuiltinExperiment) -> BuiltinExperiment {
    let mut exp = exp;
    for (prefix, line) in [
        ("duration_s = ", "duration_s = 60.0"),
        ("k = ", "k = 18.0"),
        ("phi = ", "phi = 0.05236"),
        ("viscous_nms_per_rad = ", "viscous_nms_per_rad = [0.466, 0.233]"),
        ("coulomb_nm = ", "coulomb_nm = [0.35, 0.175]"),
    ] {
        exp = files::with_line(exp, prefix, Some(line));
    }
    exp
}

#[test]
fn visual_tracking_with_a_misestimated_camera_faults_without_the_parameter_box() {
    // The update law learns the camera's model error into theta_hat and
    // theta_f_hat until the feed-forward passes the torque limit; projected
    // onto the shipped box, the estimates stay bounded and the run completes.
    let boxed = misestimated_camera(file_experiment(
        "visual-tracking.toml",
        "visual-tracking-camera-off-boxed",
    ));
    let s = run(&boxed);
    assert_eq!(s.outcome, "completed", "{s:#?}");
    let mut unboxed = file_experiment("visual-tracking.toml", "visual-tracking-camera-off-unboxed");
    for prefix in ["theta_min = ", "theta_max = ", "theta_f_max = "] {
        unboxed = files::with_line(unboxed, prefix, None);
    }
    let s = run(&misestimated_camera(unboxed));
    assert!(
        s.outcome.starts_with("fault: commanded torque over limit"),
        "{}",
        s.outcome
    );
    let p = s.peak_law_torque.expect("the peak torque");
    // The feed-forward Y theta_hat (with the friction columns) is the term that grew.
    assert!(p.feedforward_term_nm[1].abs() > 0.9 * p.tau_nm[1].abs(), "{p:?}");
}

#[test]
fn visual_tracking_misses_its_acceptance_without_friction_adaptation() {
    // K_s = 1 as shipped, no friction columns: the plant's friction is held
    // only by the weak region-error field where x_d nears one bound, and the
    // error swings to tenths of a volt once a lap (acceptance: RMS < 0.02 V).
    let exp = without_table(
        file_experiment("visual-tracking.toml", "visual-tracking-no-friction-adaptation"),
        "[controller.law.friction]",
    );
    let s = run(&exp);
    assert_eq!(s.outcome, "completed");
    let rms = s.rms_error_last_10s.expect("an RMS error");
    assert!(rms > 0.1, "RMS over the last 10 s {rms} V");
    let with = run(&file_experiment("visual-tracking.toml", "visual-tracking-as-shipped"));
    let rms_with = with.rms_error_last_10s.expect("an RMS error");
    assert!(rms_with < 0.02, "as shipped: RMS over the last 10 s {rms_with} V");
    // The friction estimate moved from zero to carry the Coulomb friction.
    let th_f = with.theta_f_hat_final.expect("friction adaptation on");
    assert!(th_f[2] > 0.3 && th_f[3] > 0.2, "theta_f_hat {th_f:?}");
}

#[test]
fn visual_tracking_meets_its_acceptance_with_the_papers_k_s_once_friction_is_adapted() {
    // A finding, pinned: with friction adaptation, K_s is not needed for the
    // tracking at all; the shipped K_s = 1 is for theorem 1's (19).
    let s = completed_run_with_papers_k_s(
        "visual-tracking.toml",
        "k_s = [1e-4, 1e-4]",
        "visual-tracking-papers-k-s",
    );
    let rms = s.rms_error_last_10s.expect("an RMS error");
    assert!(rms < 0.02, "RMS over the last 10 s {rms} V");
}

#[test]
fn shipped_gains_satisfy_theorem_1() {
    // The reason for the shipped K_s: (19), 2 lambda_min(K_s) - 1 > 0, which
    // the paper's gains break (the controller warns about them).
    for file in ["visual-tracking.toml", "setpoint.toml"] {
        let shipped = ControllerConfig::load(&experiments_dir().join(file)).unwrap();
        assert!(shipped.warnings.is_empty(), "{file}: {:?}", shipped.warnings);
        let paper = ControllerConfig::load(&experiments_dir().join("paper").join(file)).unwrap();
        assert!(
            paper.warnings.iter().any(|w| w.to_string().contains("theorem 1 (19)")),
            "paper/{file}: {:?}",
            paper.warnings
        );
    }
}

#[test]
fn setpoint_meets_its_position_acceptance_with_the_papers_k_s_too() {
    // A finding, pinned: with the speed limit kept, the paper's K_s = 0.05
    // brings the person to within 2 mm of the target as K_s = 2 does. The
    // shipped 2.0 is for theorem 1's (19) and the tip-speed limiter against a
    // 25 N push (app/tests/it/collaborative_safety.rs), not for this acceptance.
    let s = completed_run_with_papers_k_s("setpoint.toml", "k_s = [0.05, 0.05]", "setpoint-papers-k-s");
    let err = s.final_error.expect("a final error");
    assert!(err < 0.002, "final error {err} m");
}
