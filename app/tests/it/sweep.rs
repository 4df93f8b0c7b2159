//! `srx-controller sweep` (issue #13, item 7): a small sweep writes one CSV
//! row per run with every column, the same file for one worker and two, a
//! run without perturbation has the demo's own metrics for its seed, and
//! bad options are one line and exit 1.

use crate::support::shortened;
use srx_app::demo::{self, Progress, Summary};
use srx_app::sweep::{self, Design, Perturbation, Ranges, SweepOptions};
use srx_controller::config::ControllerConfig;
use srx_sim_ecu::SimConfig;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Arc;

const BIN: &str = env!("CARGO_BIN_EXE_srx-controller");

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sweep").join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn cmd(args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("sweep")
        .args(args)
        .env("RUST_LOG", "off")
        .stdin(Stdio::null())
        .output()
        .expect("run srx-controller")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn setpoint() -> String {
    srx_testkit::experiment_path("setpoint.toml").display().to_string()
}

/// A sweep of 3 sets x 2 seeds of 1 s of experiment 2 into `out` with `jobs` workers.
fn small_sweep(out: &Path, jobs: &str) -> String {
    let o = cmd(&[
        "--experiment",
        &setpoint(),
        "--runs",
        "3",
        "--seeds",
        "2",
        "--duration",
        "1",
        "--jobs",
        jobs,
        "--out",
        out.to_str().expect("utf-8 path"),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let summary = text(&o.stdout);
    assert!(summary.contains(": 6 runs on"), "{summary}");
    assert!(summary.contains("all criteria"), "{summary}");
    assert!(out.join("heatmap.png").is_file(), "the heatmap is written");
    std::fs::read_to_string(out.join("sweep.csv")).expect("sweep.csv")
}

#[test]
fn a_small_sweep_writes_one_row_per_run_with_every_column_the_same_for_one_and_two_jobs() {
    let one = small_sweep(&tmp("jobs1"), "1");
    let two = small_sweep(&tmp("jobs2"), "2");
    assert_eq!(one, two, "sweep.csv depends on --jobs");

    let mut lines = one.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    for col in [
        "run",
        "seed",
        "friction_scale",
        "camera_k_err_pct",
        "camera_phi_err_deg",
        "camera_offset_err_x_v",
        "person_stiffness_scale",
        "person_target_dx_m",
        "outcome",
        "final_error",
        "rms_error_last_10s",
        "region_entry_time_s",
        "max_person_force_n",
        "pass_completed",
        "pass_final_error",
        "pass_lyapunov",
        "pass",
    ] {
        assert!(header.contains(&col), "no column {col} in {header:?}");
    }
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6);
    let col = |name: &str| header.iter().position(|c| *c == name).expect("column");
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len(), "row {i}: {r:?}");
        assert_eq!(r[col("run")], i.to_string());
        // Two seeds per set: the same perturbation, the next noise seed.
        assert_eq!(r[col("set")], (i / 2).to_string());
        assert_eq!(r[col("seed")], (1 + i).to_string());
        let f: f64 = r[col("friction_scale")].parse().expect("a number");
        assert!((0.5..=2.0).contains(&f), "friction x{f}");
        let k: f64 = r[col("camera_k_err_pct")].parse().expect("a number");
        assert!(k.abs() <= 10.0, "k {k} %");
        assert_eq!(r[col("cycles")], "500", "1 s at 500 Hz");
        assert!(r[col("pass")] == "0" || r[col("pass")] == "1");
    }
    assert_eq!(rows[0][col("friction_scale")], rows[1][col("friction_scale")]);
    assert_ne!(rows[0][col("friction_scale")], rows[2][col("friction_scale")]);
}

/// The metrics a sweep row carries, as one comparable value.
fn metrics(s: &Summary) -> String {
    format!(
        "{} {:?} {:?} {:?} {:?} {} {} {} {} {} {} {} {} {}",
        s.outcome,
        s.region_entry_time_s,
        s.final_error,
        s.rms_error_last_10s,
        s.settle_time_s,
        s.x_lost_last_10s,
        s.max_torque_nm,
        s.max_person_force_n,
        s.lyapunov_max_rise_with_d,
        s.lyapunov_nonincreasing_in_robot_region,
        s.theta_error_final,
        s.human_region_max_abs_region_error,
        s.cycles,
        s.late_cycles + s.missed_cycles + s.e2e_errors,
    )
}

#[test]
fn a_run_without_perturbation_has_the_demos_own_metrics_for_its_seed() {
    // Experiment 1 long enough for the spot to enter the view and the
    // tracking to settle; experiment 2 for the person to take over.
    for (name, duration, seed) in [("visual-tracking", 4.0, 3), ("setpoint", 3.0, 5)] {
        let base = *demo::EXPERIMENTS.iter().find(|e| e.name == name).expect("shipped");
        let exp = shortened(base, duration);
        let dir = tmp(&format!("demo-{name}"));
        let shown = demo::run_experiment(&exp, &dir, seed, Arc::new(Progress::default())).expect("demo run");
        assert!(shown.region_entry_time_s.is_some(), "{name}: {shown:#?}");

        // The sweep's own run of the same file: nominal, run 0 has the base seed.
        let out = tmp(&format!("sweep-{name}"));
        let opts = SweepOptions {
            design: Design::Random { sets: 1 },
            seeds: 1,
            seed,
            ranges: Ranges::nominal(),
            jobs: 1,
            duration_s: Some(duration),
            heatmap: None,
            bins: 5,
            out: out.clone(),
            progress: false,
            shard: None,
        };
        let report = sweep::sweep(base.text, Path::new(base.file), &opts).expect("sweep");
        let row = &report.rows[0];
        assert_eq!(row.perturbation, Perturbation::zero(seed));
        let (swept, _) = row.result.as_ref().expect("the run ran");
        assert_eq!(metrics(swept), metrics(&shown), "{name}");

        // And the headless runner on the file as parsed, with no perturbation applied.
        let cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).expect("config");
        let sim = SimConfig::parse(exp.text, Path::new(exp.file)).expect("config");
        let headless = demo::run_headless(name, &cfg, &sim, seed).expect("headless run");
        assert_eq!(metrics(&headless), metrics(&shown), "{name}");
    }
}

#[test]
fn perturbations_change_the_plants_friction_and_the_controllers_camera_estimate_only() {
    let file = srx_testkit::experiment_path("visual-tracking.toml");
    let text = std::fs::read_to_string(&file).expect("experiment");
    let (cfg0, sim0) = (
        ControllerConfig::parse(&text, &file).expect("config"),
        SimConfig::parse(&text, &file).expect("config"),
    );
    let (mut cfg, mut sim) = (cfg0.clone(), sim0.clone());
    let p = Perturbation {
        friction_scale: 2.0,
        camera_k_err_pct: 10.0,
        camera_phi_err_deg: -3.0,
        camera_offset_err_v: [0.2, -0.2],
        ..Perturbation::zero(1)
    };
    p.apply(&mut cfg, &mut sim, &file).expect("applies");
    assert_eq!(sim.plant.coulomb_nm, [1.2, 0.6]);
    assert_eq!(sim.plant.viscous_nms_per_rad, [1.6, 0.8]);
    assert_eq!(
        sim.plant.bias_torque_nm, sim0.plant.bias_torque_nm,
        "the bias is no friction"
    );
    // The simulated camera stays true; the controller's estimate is off.
    assert_eq!(sim.camera, sim0.camera);
    assert!((cfg.controller.camera.k - 22.0).abs() < 1e-12);
    assert!((cfg.controller.camera.phi - (-3f64).to_radians()).abs() < 1e-12);
    assert!((cfg.controller.camera.offset[0] - (-6.8)).abs() < 1e-12);
    assert!((cfg.controller.camera.offset[1] - (-5.2)).abs() < 1e-12);
    assert_eq!(cfg.controller.arm, cfg0.controller.arm);
    assert_eq!(cfg.controller.law, cfg0.controller.law, "the law is the file's");
}

/// Exit 1 and one line on stderr, `srx-controller: error: ...`; that line.
fn one_error_line(o: &Output) -> String {
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with("srx-controller: error: ") && !err.contains("panicked"),
        "{err}"
    );
    err
}

#[test]
fn bad_sweep_options_are_one_line_naming_the_option_and_exit_1() {
    let exp = setpoint();
    let out = tmp("bad");
    let out = out.to_str().expect("utf-8 path");
    for (args, names) in [
        (vec!["--runs", "0"], "--runs 0"),
        (vec!["--runs", "4", "--grid", "3"], "--runs and --grid"),
        (vec!["--seeds", "0"], "--seeds 0"),
        (vec!["--jobs", "0"], "--jobs 0"),
        (vec!["--friction", "2..0.5"], "--friction"),
        (vec!["--friction", "lots"], "--friction lots"),
        (vec!["--camera-k=-1"], "--camera-k"),
        (vec!["--duration=-1"], "--duration"),
        (vec!["--heatmap", "friction"], "--heatmap friction"),
        (vec!["--heatmap", "friction,colour"], "colour"),
        (vec!["--heatmap", "friction,friction"], "two different axes"),
        (
            vec!["--runs", "3", "--record", "3"],
            "--record 3: the sweep has runs 0 to 2",
        ),
    ] {
        let mut all = vec!["--experiment", exp.as_str(), "--out", out];
        all.extend(&args);
        let err = one_error_line(&cmd(&all));
        assert!(err.contains(names), "{args:?}: {err}");
    }
    let err = one_error_line(&cmd(&["--experiment", "/nonexistent/exp.toml", "--out", out]));
    assert!(err.contains("/nonexistent/exp.toml"), "{err}");
}
