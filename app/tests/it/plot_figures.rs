//! The figures are written as PNG and SVG, from traces shaped like the
//! paper's two experiments.

use std::path::{Path, PathBuf};

use srx_app::plot::{self, PlotError};
use srx_app::trace::{RunTrace, TraceSetup};
use srx_arm::model::{ArmParams, Camera, Vec2};
use srx_controller::record::{Region, StateRecord};
use srx_driver::frame::Timestamp;

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn camera() -> Camera {
    Camera {
        offset: [-7.0, -5.0],
        ..Camera::default()
    }
}

fn record(t: f64, r: Vec2, x: [f64; 2], x_valid: bool, x_d: [f64; 2], f: f64, region: Region) -> StateRecord {
    let q = ArmParams::default().kinematics().inverse(&r, true).expect("reachable");
    StateRecord {
        t: Timestamp::from_secs_f64(t),
        q: [q[0], q[1]],
        x,
        x_valid,
        x_d,
        f,
        region,
        ..StateRecord::default()
    }
}

/// Experiment 1: a human pushes the arm into the camera's view, then the
/// robot tracks the circle x_d = (-1 + sin 0.4t, 1 + cos 0.4t) V.
fn experiment1() -> RunTrace {
    let cam = camera();
    let setup = TraceSetup::visual_tracking(ArmParams::default().kinematics(), cam);
    let mut tr = RunTrace::new(setup);
    let start = Vec2::new(0.58, -0.02);
    let guided_to = Vec2::new(0.42, 0.22);
    let mut entry: Option<(f64, [f64; 2])> = None;
    for k in 0..=2000 {
        let t = k as f64 * 0.01;
        let x_d = [-1.0 + (0.4 * t).sin(), 1.0 + (0.4 * t).cos()];
        let f_of = |x: [f64; 2]| {
            let b = |i: usize| if x[i] <= x_d[i] { -3.0 } else { 3.0 };
            ((x[0] - x_d[0]) / (b(0) - x_d[0])).powi(2) + ((x[1] - x_d[1]) / (b(1) - x_d[1])).powi(2) - 1.0
        };
        let (r, x) = match entry {
            None => {
                let u = (t / 5.0).min(1.0);
                let r = start + (guided_to - start) * u + Vec2::new(0.0, 0.03 * (PI_F * u).sin());
                let x = cam.image(&r);
                let x = [x[0], x[1]];
                if x[0].abs() <= 3.0 && x[1].abs() <= 3.0 && f_of(x) <= 0.0 {
                    entry = Some((t, [x[0] - x_d[0], x[1] - x_d[1]]));
                }
                (r, x)
            }
            Some((te, e0)) => {
                let decay = (-(t - te) / 1.2).exp();
                let x = [x_d[0] + e0[0] * decay, x_d[1] + e0[1] * decay];
                (cam.to_plane(&Vec2::new(x[0], x[1])), x)
            }
        };
        let seen = x[0].abs() <= 3.0 && x[1].abs() <= 3.0;
        let region = if entry.is_some() { Region::Robot } else { Region::Human };
        tr.push(&record(t, r, x, seen, x_d, f_of(x), region));
    }
    tr
}

const PI_F: f64 = std::f64::consts::PI;

/// Experiment 2: the robot drives towards r_d = (-0.4, 0.2) m until it is
/// within 0.1 m, then the human guides it the rest of the way.
fn experiment2() -> RunTrace {
    let target = [-0.4, 0.2];
    let setup = TraceSetup::setpoint(ArmParams::default().kinematics(), target, 0.1);
    let mut tr = RunTrace::new(setup);
    let rd = Vec2::new(target[0], target[1]);
    let mut r = Vec2::new(0.25, 0.45);
    let mut inside = false;
    for k in 0..=1500 {
        let t = k as f64 * 0.01;
        let e = r - rd;
        let f = e.norm_squared() / 0.01 - 1.0;
        inside |= f <= 0.0;
        // Robot: along an arc around the base; human: a wobbly approach.
        let step = if inside {
            -e * 0.02 + Vec2::new(0.0008 * (3.0 * t).sin(), 0.0006 * (2.0 * t).cos())
        } else {
            let radial = -e * 0.012;
            radial + Vec2::new(-r[1], r[0]) * 0.004
        };
        tr.push(&record(
            t,
            r,
            [r[0], r[1]],
            true,
            target,
            f,
            if inside { Region::Human } else { Region::Robot },
        ));
        r += step;
    }
    tr
}

fn check_files(dir: &Path, stems: &[&str]) {
    for stem in stems {
        let png = std::fs::read(dir.join(format!("{stem}.png"))).expect("png written");
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png is a PNG");
        assert!(png.len() > 20_000, "{stem}.png has content ({} bytes)", png.len());
        let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).expect("svg written");
        assert!(svg.starts_with("<svg"), "{stem}.svg is SVG");
        assert!(
            svg.matches("<path").count() + svg.matches("<polyline").count() > 3,
            "{stem}.svg has lines"
        );
        assert!(svg.contains("<text"), "{stem}.svg has text");
        assert!(
            svg.contains("[s]") || svg.contains("[m]") || svg.contains("[V]"),
            "{stem}.svg has units"
        );
    }
}

/// Draws figure `name` of `tr`, a run that enters the `region` region, and
/// checks each of its `panels`.
fn check_figure(
    tr: RunTrace,
    region: &str,
    name: &str,
    draw: fn(&RunTrace, &Path) -> Result<(), PlotError>,
    panels: &[&str],
) {
    assert!(
        tr.region_entry().is_some(),
        "the synthetic run enters the {region} region"
    );
    let dir = out_dir(name);
    draw(&tr, &dir).expect(name);
    check_files(&dir, panels);
}

#[test]
fn fig3_writes_the_three_panels() {
    check_figure(
        experiment1(),
        "robot",
        "fig3",
        plot::fig3,
        &["fig3_cartesian", "fig3_image", "fig3_errors"],
    );
}

#[test]
fn fig4_writes_the_two_panels() {
    check_figure(
        experiment2(),
        "human",
        "fig4",
        plot::fig4,
        &["fig4_cartesian", "fig4_errors"],
    );
}

#[test]
fn an_empty_trace_is_an_error_not_a_blank_picture() {
    let tr = RunTrace::new(TraceSetup::visual_tracking(ArmParams::default().kinematics(), camera()));
    let dir = out_dir("fig-empty");
    assert!(matches!(plot::fig3(&tr, &dir), Err(PlotError::Empty)));
}

#[test]
fn a_run_that_never_changes_region_still_plots() {
    let mut tr = experiment2();
    let n = 50;
    tr.region.truncate(n);
    tr.t.truncate(n);
    tr.x.truncate(n);
    tr.x_valid.truncate(n);
    tr.x_d.truncate(n);
    tr.r.truncate(n);
    tr.f.truncate(n);
    tr.v.truncate(n);
    tr.tau.truncate(n);
    assert!(tr.region_entry().is_none());
    let dir = out_dir("fig4-no-entry");
    plot::fig4(&tr, &dir).expect("fig4");
    check_files(&dir, &["fig4_cartesian", "fig4_errors"]);
}

#[test]
fn a_recorded_run_plots_from_the_recorders_trace() {
    use srx_controller::record::{Recorder, RecorderConfig};
    let source = experiment2();
    let dir = out_dir("fig4-recorded");
    let mut cfg = RecorderConfig::new(dir.join("run"));
    cfg.observer = Some(Box::new(RunTrace::new(source.setup)));
    let rec = Recorder::start(cfg).expect("recorder");
    let h = rec.handle();
    for k in 0..source.len() {
        let r = Vec2::new(source.r[k][0], source.r[k][1]);
        let mut s = record(
            source.t[k],
            r,
            source.x[k],
            true,
            source.x_d[k],
            source.f[k],
            source.region[k],
        );
        s.cycle = k as u64;
        assert!(h.state(&s));
    }
    let mut summary = rec.finish().expect("finish");
    let trace = RunTrace::take_from(&mut summary).expect("trace");
    assert_eq!(trace.len(), source.len());
    assert_eq!(trace.region_entry(), source.region_entry());
    plot::fig4(&trace, &dir).expect("fig4");
    check_files(&dir, &["fig4_cartesian", "fig4_errors"]);
}
