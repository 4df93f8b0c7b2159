//! A real person in the loop, scripted over the page's own socket: the demo
//! in one process at wall-clock pace (`srx-controller demo --clock paced
//! --person browser`, and once `--clock realtime`) with a client that plays
//! the person exactly as the page does, over `WS /person`, and reads
//! `GET /state`.
//!
//! - Experiment 1: push the arm up into the camera's view with a constant
//!   force, let go; the robot takes over (region robot) and the tracking
//!   error falls below 0.05 V within 5 s, in the state stream and in the
//!   recording.
//! - Experiment 2: the script guides the arm to r_d; inside the circle the
//!   robot yields: region error exactly 0 and torque only the damping term
//!   (tau = -K_s qdot: with a setpoint and bounds that move with x_d,
//!   qdot_r = 0, so s = qdot and the feed-forward Y_d theta_hat vanishes).
//! - Bad input on the socket never crashes the run nor moves the arm beyond
//!   the saturated force.
//!
//! These run in wall time (about 10 s each) and one at a time. They use the
//! paced clock (lockstep physics, one Sync per wall-clock period): this
//! machine is a small VM whose vCPUs the host deschedules for several ms at
//! a time (up to ~100 ms under load: `cargo bench -p srx-controller --bench
//! jitter`), which in true realtime the arm's 6 ms watchdog rightly calls a
//! fault; paced, such a stall pauses the experiment instead. The realtime
//! clock gets one run of its own here, with its limits widened.

use srx_app::demo::{self, BuiltinExperiment, DemoOptions, Progress, Summary};
use srx_controller::cycle::ClockMode;
use srx_sim_ecu::SimConfig;
use srx_tests::recording::Recording;
use srx_tests::states::SetpointRegion;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

static SERIAL: Mutex<()> = Mutex::new(());

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("browser-person")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A free loopback address (bound and released: the demo binds it next).
fn free_addr() -> SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr")
}

/// The shipped experiment `name`, shortened to `duration_s`.
fn shortened(name: &str, duration_s: f64) -> BuiltinExperiment {
    edited(name, |t| {
        t["experiment"]
            .as_table_mut()
            .expect("[experiment]")
            .insert("duration_s".into(), toml::Value::Float(duration_s));
    })
}

/// The shipped experiment `name` with `edit` applied to its TOML.
fn edited(name: &str, edit: impl FnOnce(&mut toml::Table)) -> BuiltinExperiment {
    let base = *demo::EXPERIMENTS.iter().find(|e| e.name == name).expect("shipped");
    let mut t: toml::Table = toml::from_str(base.text).expect("toml");
    edit(&mut t);
    BuiltinExperiment {
        text: Box::leak(toml::to_string(&t).expect("toml").into_boxed_str()),
        ..base
    }
}

fn table<'a>(t: &'a mut toml::Table, key: &str) -> &'a mut toml::Table {
    t.entry(key.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .expect("a table")
}

/// The ECU's watchdog and the controller's missing-frame, sample-age and E2E
/// limits widened to 200 ms, for a true-realtime run on this VM (see the
/// module docs): the real arm's 6 ms limits would rightly fault on the host's stalls.
fn widen_limits(t: &mut toml::Table) {
    table(t, "plant").insert("watchdog_periods".into(), toml::Value::Integer(100));
    let safety = table(table(t, "controller"), "safety");
    safety.insert("missing_frame_periods".into(), toml::Value::Integer(100));
    safety.insert("sample_age_max_s".into(), toml::Value::Float(0.2));
    safety.insert("missing_window_periods".into(), toml::Value::Integer(128));
    safety.insert("missing_max_in_window".into(), toml::Value::Integer(120));
    safety.insert("e2e_window_periods".into(), toml::Value::Integer(128));
    safety.insert("e2e_max_errors".into(), toml::Value::Integer(120));
}

fn start_demo(exp: BuiltinExperiment, dir: &Path, addr: SocketAddr) -> JoinHandle<Result<Summary, String>> {
    start_demo_clocked(exp, dir, addr, ClockMode::Paced)
}

fn start_demo_clocked(
    exp: BuiltinExperiment,
    dir: &Path,
    addr: SocketAddr,
    clock: ClockMode,
) -> JoinHandle<Result<Summary, String>> {
    let dir = dir.to_path_buf();
    std::thread::spawn(move || {
        let opts = DemoOptions {
            seed: 1,
            clock,
            browser_person: Some(addr),
            start_now: false,
            live: None,
            key: None,
        };
        demo::run_experiment_with(&exp, &dir, &opts, Arc::new(Progress::default())).map_err(|e| e.to_string())
    })
}

fn connect(addr: SocketAddr) -> Client {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        match tungstenite::connect(format!("ws://{addr}/person")) {
            Ok((ws, _)) => {
                if let MaybeTlsStream::Plain(s) = ws.get_ref() {
                    s.set_read_timeout(Some(Duration::from_secs(2))).expect("timeout");
                }
                return ws;
            }
            Err(e) if Instant::now() < deadline => {
                let _ = e;
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => panic!("cannot connect to the person page at {addr}: {e}"),
        }
    }
}

/// The next message of `kind` ("setup", "state", "error"), or `None` when
/// the run is over (the `end` message with the summary, which the script
/// acknowledges as the page does, or the socket's end).
fn next(ws: &mut Client, kind: &str) -> Option<serde_json::Value> {
    loop {
        match ws.read() {
            Ok(Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).expect("the server sends JSON");
                if v["type"] == kind {
                    return Some(v);
                }
                if v["type"] == "end" && !v["summary"].is_null() {
                    let _ = ws.send(Message::text(r#"{"seen_end": true}"#));
                    return None;
                }
            }
            Ok(_) => {}
            Err(_) => return None,
        }
    }
}

/// The setup, then the person's Start (the run waits for it).
fn setup_and_start(ws: &mut Client) -> serde_json::Value {
    let setup = next(ws, "setup").expect("setup first");
    send(ws, r#"{"start": true}"#);
    setup
}

fn send(ws: &mut Client, text: &str) {
    ws.send(Message::text(text.to_string())).expect("send");
}

fn pair(v: &serde_json::Value) -> [f64; 2] {
    [v[0].as_f64().expect("number"), v[1].as_f64().expect("number")]
}

fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

fn http_get(addr: SocketAddr, path: &str) -> String {
    use std::io::{Read, Write};
    let mut s = TcpStream::connect(addr).expect("connect");
    write!(s, "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").expect("write");
    let mut out = String::new();
    s.read_to_string(&mut out).expect("read");
    out
}

#[test]
fn experiment1_a_pushed_arm_enters_the_view_and_the_robot_takes_over() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let exp = shortened("visual-tracking", 12.0);
    let sim = SimConfig::parse(exp.text, Path::new(exp.file)).expect("sim config");
    let intended = sim.person.intended_point_m;
    // A steady push, as a person would give it: a quarter of the force
    // limit moves the arm (against the robot's damping K_s qdot and the
    // friction) at about the model person's 0.15 m/s, so the spot crosses the
    // steep f_h shell at the edge of the view no faster than the file's
    // reference-speed limit is tuned for.
    let f_push = 0.25 * sim.person.force_max_n;
    let release_after = Duration::from_secs_f64(sim.person.release_after_s);
    let dir = out_dir("exp1");
    let addr = free_addr();
    let run = start_demo(exp, &dir, addr);
    let mut ws = connect(addr);
    let setup = setup_and_start(&mut ws);
    assert_eq!(setup["experiment"], "visual-tracking");
    assert_eq!(setup["task_space"], "image");

    // Push toward where the model person would pull (up, into the view),
    // with a constant force, resent as the page does.
    let started = Instant::now();
    let mut in_robot_since: Option<Instant> = None;
    let mut released_at: Option<Instant> = None;
    let mut settled_after: Option<f64> = None;
    let mut regions = Vec::new();
    while let Some(st) = next(&mut ws, "state") {
        let region = st["region"].as_str().unwrap_or("").to_string();
        if regions.last() != Some(&region) {
            regions.push(region.clone());
        }
        match released_at {
            None => {
                let r = pair(&st["r"]);
                let d = [intended[0] - r[0], intended[1] - r[1]];
                let n = norm(d).max(1e-9);
                send(
                    &mut ws,
                    &format!(r#"{{"force_n": [{}, {}]}}"#, f_push * d[0] / n, f_push * d[1] / n),
                );
                if region == "robot" && st["x_valid"] == true {
                    let since = *in_robot_since.get_or_insert_with(Instant::now);
                    if since.elapsed() > release_after {
                        send(&mut ws, r#"{"release": true}"#);
                        released_at = Some(Instant::now());
                    }
                } else {
                    in_robot_since = None;
                }
                assert!(
                    started.elapsed() < Duration::from_secs(9),
                    "never reached the robot region: {regions:?}"
                );
            }
            Some(at) => {
                let f_e = norm(pair(&st["f_e"]));
                if at.elapsed() > Duration::from_millis(100) {
                    assert!(f_e < 1e-6, "after the release the person applies nothing: {f_e} N");
                }
                let err = norm(pair(&st["error"]));
                if settled_after.is_none() && st["x_valid"] == true && err < 0.05 {
                    settled_after = Some(at.elapsed().as_secs_f64());
                }
            }
        }
    }
    let summary = run.join().expect("demo thread").expect("demo run");
    assert_eq!(summary.outcome, "completed", "{summary:?}");
    assert!(released_at.is_some(), "{regions:?}");
    let settle = settled_after.expect("the tracking error fell below 0.05 V after the release");
    assert!(settle < 5.0, "settled {settle:.2} s after the release");
    assert!(regions.contains(&"robot".to_string()), "{regions:?}");
    let jitter = summary.jitter_us.expect("a realtime run reports its jitter");
    assert!(jitter.samples > 0 && jitter.p50 <= jitter.p99 && jitter.p99 <= jitter.max);

    // The recording tells the same story: the person's force on the force
    // sensor, the switch to the robot region, the error below 0.05 V.
    let rec = Recording::read(&dir).expect("recording");
    assert!(rec.mcap_complete());
    let states = &rec.state_json;
    let first_robot = states
        .iter()
        .position(|s| s["region"] == "robot")
        .expect("the recording has the robot region");
    let pushed = states[..first_robot]
        .iter()
        .any(|s| norm(pair(&s["force"])) > 0.5 * f_push);
    assert!(pushed, "the person's push is in the recording (force sensor)");
    let tracked = states[first_robot..].iter().any(|s| {
        s["x_valid"] == true && {
            let (x, xd) = (pair(&s["x"]), pair(&s["x_d"]));
            norm([x[0] - xd[0], x[1] - xd[1]]) < 0.05
        }
    });
    assert!(tracked, "the recorded error falls below 0.05 V in the robot region");
}

#[test]
fn experiment2_inside_the_circle_the_robot_yields_while_the_person_guides_to_r_d() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let exp = shortened("setpoint", 10.0);
    let ctl = srx_controller::config::ControllerConfig::parse(exp.text, Path::new(exp.file)).expect("ctl config");
    let k_s = ctl.controller.law.as_ref().expect("[controller.law]").k_s;
    let dir = out_dir("exp2");
    let addr = free_addr();
    let run = start_demo(exp, &dir, addr);
    let mut ws = connect(addr);
    let setup = setup_and_start(&mut ws);
    let r_d = pair(&setup["trajectory"]["position"]);
    let radius = setup["region"]["radius"][0].as_f64().expect("radius");

    // Hands off while the robot drives; once it is at the circle (it comes
    // to rest just inside it, where the region error vanishes), take hold and
    // move the pointer to r_d at a hand's pace, as a person dragging the
    // mouse would.
    const HAND_SPEED_M_S: f64 = 0.05;
    const HAND_CORRECTION_PER_S: f64 = 3.0;
    let mut hand: Option<[f64; 2]> = None;
    let mut last_t = 0.0;
    let mut last_r = [f64::NAN; 2];
    let mut saw_human = false;
    while let Some(st) = next(&mut ws, "state") {
        let r = pair(&st["r"]);
        let t = st["t"].as_f64().unwrap_or(0.0);
        let dt = (t - last_t).clamp(0.0, 0.1);
        last_t = t;
        last_r = r;
        if st["region"] == "human" {
            saw_human = true;
        }
        let speed = norm(pair(&st["qd"]));
        if hand.is_none() && norm([r[0] - r_d[0], r[1] - r_d[1]]) < radius + 0.005 && speed < 0.05 {
            hand = Some(r);
        }
        if let Some(p) = hand.as_mut() {
            // Toward r_d at a hand's pace; where friction holds the arm short
            // of it, a person pulls a little further (an integral of the miss).
            let d = [r_d[0] - p[0], r_d[1] - p[1]];
            let n = norm(d);
            let step = (HAND_SPEED_M_S * dt).min(n);
            if n > 1e-9 {
                p[0] += d[0] / n * step;
                p[1] += d[1] / n * step;
            }
            let miss = [r_d[0] - r[0], r_d[1] - r[1]];
            p[0] += HAND_CORRECTION_PER_S * miss[0] * dt;
            p[1] += HAND_CORRECTION_PER_S * miss[1] * dt;
            send(&mut ws, &format!(r#"{{"hand_m": [{}, {}]}}"#, p[0], p[1]));
        }
    }
    let summary = run.join().expect("demo thread").expect("demo run");
    assert_eq!(summary.outcome, "completed", "{summary:?}");
    assert!(hand.is_some(), "the robot never brought the arm to the circle");
    assert!(saw_human, "the person's pull never reached the human region");
    let miss = norm([last_r[0] - r_d[0], last_r[1] - r_d[1]]);
    assert!(
        miss < 0.005,
        "the person brought the arm to r_d: {:.1} mm off",
        miss * 1e3
    );
    assert!(summary.human_region_cycles > 0);
    // The robot yields: no region error beyond the entry margin's thin shell
    // inside the circle (the recorded cycles are checked below).
    assert!(summary.human_region_max_abs_region_error <= SetpointRegion::shipped().shell_bound());

    let rec = Recording::read(&dir).expect("recording");
    let human: Vec<_> = rec
        .state_json
        .iter()
        .filter(|s| s["region"] == "human" && s["safety"] == "enabled")
        .filter(|s| {
            s["f"]
                .as_f64()
                .is_some_and(|f| f <= -SetpointRegion::shipped().entry_margin)
        })
        .collect();
    assert!(human.len() > 100, "{} human-region cycles recorded", human.len());
    for s in human {
        let (tau, qd) = (pair(&s["tau"]), pair(&s["qd"]));
        for i in 0..2 {
            let damping = -k_s[i] * qd[i];
            assert!(
                (tau[i] - damping).abs() < 1e-6 * (1.0 + damping.abs()),
                "joint {}: tau {} is not the damping term {damping}",
                i + 1,
                tau[i]
            );
        }
    }
}

#[test]
fn bad_messages_get_an_error_and_never_move_the_arm_beyond_the_force_limit() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    // The flood below pushes with the saturated force while the robot drives
    // in the robot region. The controller may rightly stop such a run (the
    // contact check, or the law's torque against the push over its limit,
    // depending on when the flood lands): this test is about the socket, so
    // it accepts a stop that names its limit, and asks its HTTP questions
    // before the flood.
    // Its contact limit is above the hand's saturation, so that the pushes
    // last long enough to be seen.
    let exp = edited("setpoint", |t| {
        t["experiment"]
            .as_table_mut()
            .expect("[experiment]")
            .insert("duration_s".into(), toml::Value::Float(6.0));
        let safety = table(table(t, "controller"), "safety");
        safety.insert("contact_force_max_n".into(), toml::Value::Float(30.0));
    });
    let sim = SimConfig::parse(exp.text, Path::new(exp.file)).expect("sim config");
    let f_max = sim.person.force_max_n;
    assert!(f_max < 30.0);
    let dir = out_dir("bad-input");
    let addr = free_addr();
    let run = start_demo(exp, &dir, addr);
    let mut ws = connect(addr);
    let mut other = connect(addr);
    setup_and_start(&mut ws);
    next(&mut other, "setup").expect("setup");
    let state = http_get(addr, "/state");
    assert!(state.starts_with("HTTP/1.1 200"), "{state}");
    assert!(http_get(addr, "/nowhere").starts_with("HTTP/1.1 404"));
    for bad in [
        "not json",
        "[1, 2]",
        r#"{"force_n": [1]}"#,
        r#"{"force_n": ["a", "b"]}"#,
        r#"{"force_n": [NaN, 0]}"#,
        r#"{"hand_m": [1e999, 0]}"#,
        r#"{"release": false}"#,
        r#"{"grab": true}"#,
    ] {
        send(&mut ws, bad);
        let e = next(&mut ws, "error").expect("an error answer");
        assert!(e["message"].as_str().is_some_and(|m| !m.is_empty()), "{bad}: {e}");
    }
    let big = "x".repeat(10_000);
    // A flood of huge forces from two clients: last writer wins, never more than the limit.
    // (A run that a safety limit stops closes the sockets: the flood ends there.)
    for i in 0..2000 {
        let c = if i % 2 == 0 { &mut ws } else { &mut other };
        if c.send(Message::text(r#"{"force_n": [1e300, -1e300]}"#)).is_err() {
            break;
        }
    }
    // The other client cannot release what the first holds... and a huge message ends only its sender.
    let mut max_f: f64 = 0.0;
    let mut seen = Vec::new();
    let until = Instant::now() + Duration::from_millis(1000);
    while Instant::now() < until {
        let Some(st) = next(&mut ws, "state") else { break };
        max_f = max_f.max(norm(pair(&st["f_e"])));
        seen.push((st["t"].clone(), st["holder"].clone(), st["f_e"].clone()));
    }
    assert!(
        max_f > 0.9 * f_max,
        "the pushes arrived: {max_f} N; states seen: {seen:?}"
    );
    assert!(max_f <= f_max * (1.0 + 1e-9), "saturated at {f_max} N: {max_f} N");
    let _ = ws.send(Message::text(big));
    drop(ws);
    drop(other);
    // The process survived it all: the run ended by itself, completed or
    // stopped by a named safety limit (never a crash or an I/O error).
    let summary = run.join().expect("demo thread").expect("demo run");
    let stopped_by_a_limit = summary.outcome.starts_with("fault: ") && summary.outcome.contains("controller.safety.");
    assert!(summary.outcome == "completed" || stopped_by_a_limit, "{summary:?}");
}

#[test]
fn the_realtime_demo_keeps_wall_clock_pace_and_reports_its_jitter() {
    let _serial = SERIAL.lock().unwrap_or_else(|p| p.into_inner());
    let duration = 4.0;
    let exp = edited("setpoint", |t| {
        t["experiment"]
            .as_table_mut()
            .expect("[experiment]")
            .insert("duration_s".into(), toml::Value::Float(duration));
        widen_limits(t);
    });
    let started = Instant::now();
    let opts = DemoOptions {
        seed: 1,
        clock: ClockMode::Realtime,
        browser_person: None,
        start_now: false,
        live: None,
        key: None,
    };
    let rt = demo::run_experiment_with(&exp, &out_dir("realtime"), &opts, Arc::new(Progress::default()))
        .expect("realtime run");
    let wall = started.elapsed().as_secs_f64();
    assert_eq!(rt.outcome, "completed", "{rt:?}");
    assert!(wall >= duration, "a realtime run takes its duration: {wall:.2} s");
    assert!(
        wall < duration + 3.0,
        "plus a short start-up and the figures: {wall:.2} s"
    );
    let j = rt.jitter_us.expect("jitter figures");
    assert!(j.samples + 10 >= rt.cycles && j.p50 <= j.p99 && j.p99 <= j.max, "{j:?}");
    // The same file in lockstep: the robot reaches the circle at the same
    // time (to 0.1 s: a realtime run samples at receive times and may lose a
    // late frame; the lockstep one is exact).
    let ls = demo::run_experiment(&exp, &out_dir("realtime-lockstep"), 1, Arc::new(Progress::default()))
        .expect("lockstep run");
    assert!(ls.jitter_us.is_none(), "lockstep measures no wake-ups");
    let (a, b) = (rt.region_entry_time_s, ls.region_entry_time_s);
    match (a, b) {
        (Some(a), Some(b)) => assert!((a - b).abs() < 0.1, "realtime {a:.3} s, lockstep {b:.3} s"),
        (None, None) => {}
        other => panic!("region entry differs: {other:?}"),
    }
}
