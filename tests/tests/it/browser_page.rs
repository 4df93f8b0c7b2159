//! The person page in a real browser: the demo serves experiment 1 with the
//! browser person (`--clock paced`), headless Chromium opens the page
//! (`tests/browser/drag.mjs`, playwright-core driving Debian's Chromium),
//! drags the end effector with the mouse into the camera's view and holds it
//! until the robot takes over, then lets go. The test asserts that the
//! browser saw the take-over and that the run recorded it, and leaves the
//! screenshots (`before.png`, `during.png`, `after.png`) in the test's
//! output folder.
//!
//! Needs Node.js, /usr/bin/chromium and `tests/browser/node_modules`
//! (`bash tests/browser/setup.sh` installs them; the README's test command
//! runs it). Without them the test says so and passes, unless
//! `SRX_REQUIRE_PEERS=1` (as the test command sets) makes that a failure.

use srx_app::demo::{self, BuiltinExperiment, DemoOptions, Progress};
use srx_controller::cycle::ClockMode;
use std::net::{SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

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

#[test]
fn a_mouse_drag_in_chromium_brings_the_arm_into_view_and_the_robot_takes_over() {
    if let Some(why) = missing_tools() {
        let msg = format!("browser test skipped: {why} (run bash tests/browser/setup.sh)");
        assert!(std::env::var_os("SRX_REQUIRE_PEERS").is_none(), "{msg}");
        eprintln!("{msg}");
        return;
    }
    let base = *demo::EXPERIMENTS
        .iter()
        .find(|e| e.name == "visual-tracking")
        .expect("shipped");
    let mut t: toml::Table = toml::from_str(base.text).expect("toml");
    t["experiment"]
        .as_table_mut()
        .expect("[experiment]")
        .insert("duration_s".into(), toml::Value::Float(25.0));
    let exp = BuiltinExperiment {
        text: Box::leak(toml::to_string(&t).expect("toml").into_boxed_str()),
        ..base
    };
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("browser-page");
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
    let drag = Command::new("node")
        .arg(repo().join("tests/browser/drag.mjs"))
        .arg(format!("http://{addr}"))
        .arg(&shots)
        .args(["--until", "robot", "--timeout", "15"])
        .output()
        .expect("node runs");
    let stdout = String::from_utf8_lossy(&drag.stdout);
    let stderr = String::from_utf8_lossy(&drag.stderr);
    assert!(
        drag.status.success(),
        "the drag test failed ({}):\n{stdout}\n{stderr}",
        drag.status
    );
    let report: serde_json::Value = stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| panic!("drag.mjs prints one JSON line: {stdout}"));
    assert!(
        report.to_string().contains("robot"),
        "the browser saw the robot region: {report}"
    );
    for f in ["before.png", "during.png", "after.png"] {
        let p = shots.join(f);
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 10_000, "{} is a real screenshot ({len} bytes)", p.display());
    }
    let summary = run.join().expect("demo thread").expect("demo run");
    assert_eq!(summary.outcome, "completed", "{summary:?}");
    let entry = summary
        .region_entry_time_s
        .expect("the recording has the switch to the robot region");
    assert!(entry > 0.0, "entered the view at {entry} s");
    eprintln!("screenshots in {}", shots.display());
}
