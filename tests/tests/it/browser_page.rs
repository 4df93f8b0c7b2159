//! The person page in a real browser, against the real demo: headless
//! Chromium (`tests/browser/person.mjs`, playwright-core driving Debian's
//! Chromium) opens the page while the run waits for its person, presses
//! Start, and guides the arm with the mouse, as a person would:
//!
//! - experiment 1: drags the end effector up into the camera's view, holds
//!   it until the robot region, lets go; the robot tracks (error < 0.05 V
//!   within 5 s of the release);
//! - experiment 2: once the robot has brought the arm to the circle, places
//!   it within 2 mm of r_d (the page's grip firms up and goes fine while the
//!   pointer holds still) and holds it there to the end of the run (the
//!   recording's final |r - r_d| under 2 mm); the labels near r_d stay apart;
//! - a forced fault: a 15 N arrow-key push out of experiment 2's circle
//!   (over its 10 N contact limit); the page shows the fault line, the
//!   safety state and torque off.
//!
//! Each also checks that the run's end appears on the page (the summary),
//! that the server goes once the page has seen it, and that the page then
//! says the run is over, not that the connection was lost. Screenshots
//! (`waiting.png`, `tracking.png`, `placed.png`, `fault.png`, `end.png`,
//! `after-close.png`, ...) are left in the test's output folder. The drag
//! and the placing are `dragTo` and `placeAt` in `tests/browser/person-lib.mjs`.
//!
//! Needs Node.js, /usr/bin/chromium and `tests/browser/node_modules`
//! (`bash tests/browser/setup.sh` installs them; the README's test command
//! runs it). Without them the test says so and passes, unless
//! `SRX_REQUIRE_PEERS=1` (as the test command sets) makes that a failure.

use srx_app::demo::{self, BuiltinExperiment, DemoOptions, Progress, Summary};
use srx_controller::cycle::ClockMode;
use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, Mutex};

/// One browser and one wall-clock demo at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Why the browser test cannot run here, if it cannot.
fn missing_tools() -> Option<String> {
    let browser = repo().join("tests/browser");
    if Command::new("node").arg("--version").output().is_err() {
        return Some("node is not installed".into());
    }
    if !Path::new("/usr/bin/chromium").exists() {
        return Some("/usr/bin/chromium is missing".into());
    }
    if !browser.join("node_modules/playwright-core").exists() {
        return Some("tests/browser/node_modules is missing".into());
    }
    None
}

/// Whether to skip (saying why), or fail where the tools are required.
fn skip() -> bool {
    match missing_tools() {
        Some(why) => {
            let msg = format!("browser test skipped: {why} (run bash tests/browser/setup.sh)");
            assert!(std::env::var_os("SRX_REQUIRE_PEERS").is_none(), "{msg}");
            eprintln!("{msg}");
            true
        }
        None => false,
    }
}

/// The shipped experiment `name`, shortened to `duration_s`.
fn shortened(name: &str, duration_s: f64) -> BuiltinExperiment {
    let base = *demo::EXPERIMENTS.iter().find(|e| e.name == name).expect("shipped");
    let mut t: toml::Table = toml::from_str(base.text).expect("toml");
    t["experiment"]
        .as_table_mut()
        .expect("[experiment]")
        .insert("duration_s".into(), toml::Value::Float(duration_s));
    BuiltinExperiment {
        text: Box::leak(toml::to_string(&t).expect("toml").into_boxed_str()),
        ..base
    }
}

/// Runs `exp` paced with the browser person (waiting for the page's Start),
/// and `person.mjs --scenario scenario` against it; returns the script's
/// JSON report, the run's summary, and the screenshots' folder.
fn run_with_page(exp: BuiltinExperiment, scenario: &str) -> (serde_json::Value, Summary, PathBuf) {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("browser-page")
        .join(scenario);
    let _ = std::fs::remove_dir_all(&out);
    let addr: SocketAddr = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port");
    let run_dir = out.join("run");
    let run = std::thread::spawn(move || {
        let opts = DemoOptions {
            seed: 1,
            clock: ClockMode::Paced,
            browser_person: Some(addr),
            start_now: false,
            live: None,
            key: None,
        };
        demo::run_experiment_with(&exp, &run_dir, &opts, Arc::new(Progress::default()))
    });
    let shots = out.join("screenshots");
    let page = Command::new("node")
        .arg(repo().join("tests/browser/person.mjs"))
        .arg(format!("http://{addr}/"))
        .arg(&shots)
        .args(["--scenario", scenario])
        .output()
        .expect("node runs");
    let stdout = String::from_utf8_lossy(&page.stdout);
    let stderr = String::from_utf8_lossy(&page.stderr);
    let report: serde_json::Value = stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| panic!("person.mjs prints one JSON line: {stdout}\n{stderr}"));
    let summary = run.join().expect("demo thread").expect("demo run");
    eprintln!("{scenario}: screenshots in {}", shots.display());
    assert!(
        page.status.success(),
        "the page's checks failed ({}): {}\n{stderr}",
        page.status,
        serde_json::to_string_pretty(&report["failures"]).unwrap_or_default()
    );
    for f in ["waiting.png", "after-close.png"] {
        let p = shots.join(f);
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 10_000, "{} is a real screenshot ({len} bytes)", p.display());
    }
    (report, summary, shots)
}

#[test]
fn experiment1_the_page_waits_for_start_then_a_drag_into_view_hands_over_and_the_robot_tracks() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    if skip() {
        return;
    }
    let (report, summary, shots) = run_with_page(shortened("visual-tracking", 30.0), "track");
    assert_eq!(report["phase_before_start"], "waiting", "{report}");
    assert!(report["tracked_after_s"].as_f64().is_some_and(|s| s < 5.0), "{report}");
    assert_eq!(summary.outcome, "completed", "{summary:?}");
    let entry = summary
        .region_entry_time_s
        .expect("the recording has the switch to the robot region");
    // The experiment's clock started at Start: the person's drag took its
    // time after it, so the entry is well past the run's first second.
    assert!(entry > 1.0, "entered the view at {entry} s");
    assert!(std::fs::metadata(shots.join("tracking.png")).is_ok_and(|m| m.len() > 10_000));
}

#[test]
fn experiment2_the_page_places_the_arm_within_2_mm_of_r_d() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    if skip() {
        return;
    }
    let (report, summary, shots) = run_with_page(shortened("setpoint", 60.0), "place");
    let miss_mm = report["miss_mm"].as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "placed {miss_mm} mm from r_d at t = {} s ({} corrections), the robot at the circle at t = {} s",
        report["placed_t"], report["place"]["corrections"], report["at_circle_t"]
    );
    assert!(miss_mm < 2.0, "placed {miss_mm} mm from r_d: {report}");
    assert_eq!(summary.outcome, "completed", "{summary:?}");
    // The robot's part happened after Start, in front of the page: its entry
    // into the circle is the shipped 0.41 s of experiment time.
    let entry = summary.region_entry_time_s.expect("entered the circle");
    assert!((0.2..1.0).contains(&entry), "entered the circle at {entry} s");
    // The person held it there to the end: the recording says so too.
    let end = summary.final_error_to_r_d.expect("a setpoint run");
    assert!(
        end < 0.002,
        "at the end of the run the arm is {:.2} mm from r_d",
        end * 1e3
    );
    assert!(std::fs::metadata(shots.join("placed.png")).is_ok_and(|m| m.len() > 10_000));
}

#[test]
fn a_forced_fault_shows_on_the_page_with_its_line_and_torque_off() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    if skip() {
        return;
    }
    let (report, summary, shots) = run_with_page(shortened("setpoint", 15.0), "fault");
    assert!(
        summary.outcome.starts_with("fault: ") && summary.outcome.contains("contact"),
        "{summary:?}"
    );
    assert_eq!(report["outcome"].as_str(), Some(summary.outcome.as_str()), "{report}");
    assert!(std::fs::metadata(shots.join("fault.png")).is_ok_and(|m| m.len() > 10_000));
}
