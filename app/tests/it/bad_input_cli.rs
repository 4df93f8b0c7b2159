//! `srx-controller` on bad input (issue #15, "Bad input"): every case is one
//! clear line on stderr and exit 1, never a panic (101) or an abort (134).
//! Output that cannot be written (a full disk) is an error line too; a closed
//! stdout pipe ends the output quietly and keeps the command's exit status.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;

const BIN: &str = env!("CARGO_BIN_EXE_srx-controller");

fn tmp() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("srx-controller-bad-input")
}

/// The shipped setpoint experiment shortened to 0.3 s.
fn short_experiment() -> PathBuf {
    let p = tmp().join("short.toml");
    if !p.exists() {
        std::fs::create_dir_all(tmp()).unwrap();
        let text = std::fs::read_to_string(srx_testkit::experiment_path("setpoint.toml")).unwrap();
        let text: String = text
            .lines()
            .map(|l| {
                if l.starts_with("duration_s") {
                    "duration_s = 0.3"
                } else {
                    l
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(&p, text + "\n").unwrap();
    }
    p
}

/// A recording of the short experiment, made once by `demo`: (bus.log, experiment).
fn recording() -> &'static (PathBuf, PathBuf) {
    static R: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    R.get_or_init(|| {
        let exp = short_experiment();
        let out = tmp().join("demo");
        let _ = std::fs::remove_dir_all(&out);
        let o = cmd(&[
            "demo",
            "--experiment",
            exp.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
        assert!(o.status.success(), "{}", text(&o.stderr));
        (out.join("setpoint/bus.log"), exp)
    })
}

/// The binary with the logs off (only its own lines on stderr).
fn cmd(args: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.args(args).env("RUST_LOG", "off").stdin(Stdio::null());
    c
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn dev_full() -> std::fs::File {
    std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap()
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

fn replay_args(log: &Path, exp: &Path) -> Vec<String> {
    vec![
        "replay".into(),
        log.display().to_string(),
        "--experiment".into(),
        exp.display().to_string(),
    ]
}

#[test]
fn replay_and_demo_to_a_full_disk_are_one_line_and_exit_1() {
    let (log, exp) = recording();
    let args = replay_args(log, exp);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = cmd(&args).stdout(dev_full()).output().unwrap();
    let err = one_error_line(&o);
    assert!(err.contains("No space left on device"), "{err}");
    let out = tmp().join("demo-full");
    let o = cmd(&[
        "demo",
        "--experiment",
        exp.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .stdout(dev_full())
    .stderr(Stdio::piped())
    .output()
    .unwrap();
    // The progress line goes to stderr first; the error is the last line.
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.trim_end()
            .lines()
            .last()
            .unwrap_or("")
            .contains("No space left on device"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_full_stderr_is_no_panic() {
    let (log, exp) = recording();
    let args = replay_args(log, exp);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = Command::new(BIN)
        .args(&args)
        .stdin(Stdio::null())
        .stderr(dev_full())
        .output()
        .unwrap();
    // The replay agrees with its recording; the lost log lines change nothing.
    assert_eq!(o.status.code(), Some(0));
    assert!(text(&o.stdout).contains("result: OK"), "{}", text(&o.stdout));
}

#[test]
fn a_closed_stdout_pipe_keeps_the_replays_exit_status_quietly() {
    let (log, exp) = recording();
    let args = replay_args(log, exp);
    let mut c = cmd(&args.iter().map(String::as_str).collect::<Vec<_>>())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(c.stdout.take());
    let o = c.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(text(&o.stderr), "");
}

#[test]
fn replay_out_refuses_a_folder_whose_bus_log_is_a_hard_link_to_the_log() {
    let (log, exp) = recording();
    let out = tmp().join("linked-out");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    std::fs::hard_link(log, out.join("bus.log")).unwrap();
    let before = std::fs::read(log).unwrap();
    let mut args = replay_args(log, exp);
    args.extend(["--out".into(), out.display().to_string()]);
    let o = cmd(&args.iter().map(String::as_str).collect::<Vec<_>>())
        .output()
        .unwrap();
    let err = one_error_line(&o);
    assert!(err.contains("overwrite the log"), "{err}");
    assert_eq!(std::fs::read(log).unwrap(), before);
}

#[test]
fn logs_on_a_stderr_that_is_no_terminal_carry_no_colour_codes() {
    let (log, exp) = recording();
    let args = replay_args(log, exp);
    let o = Command::new(BIN)
        .args(&args)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let err = text(&o.stderr);
    assert!(err.contains("INFO"), "{err}");
    assert!(!err.contains('\u{1b}'), "{err}");
}

/// An experiment file of this test: the short experiment with `key = value`
/// set on the first line that sets `key`, or added to `[section]`.
fn experiment_with(name: &str, section: &str, key: &str, value: &str) -> PathBuf {
    let text = std::fs::read_to_string(short_experiment()).unwrap();
    let mut done = false;
    let mut current = String::new();
    let mut out = Vec::new();
    for l in text.lines() {
        if l.starts_with('[') {
            if !done && current == section {
                out.push(format!("{key} = {value}"));
                done = true;
            }
            current = l.trim_matches(['[', ']']).to_string();
        }
        if !done && current == section && l.split('=').next().is_some_and(|k| k.trim() == key) {
            out.push(format!("{key} = {value}"));
            done = true;
            continue;
        }
        out.push(l.to_string());
    }
    if !done && current == section {
        out.push(format!("{key} = {value}"));
    } else if !done {
        out.push(format!("[{section}]\n{key} = {value}"));
    }
    let p = tmp().join(name);
    std::fs::write(&p, out.join("\n") + "\n").unwrap();
    p
}

/// The loop of the issue: a handful of bad inputs, each one line and exit 1.
#[test]
fn no_bad_input_makes_srx_controller_panic_or_abort() {
    let (log, _) = recording();
    let bad: Vec<(PathBuf, &str)> = vec![
        (
            experiment_with("lockstep.toml", "controller.cycle", "lockstep_timeout_ms", "1e300"),
            "controller.cycle.lockstep_timeout_ms",
        ),
        (
            experiment_with("ready.toml", "controller.safety", "ready_timeout_s", "1e20"),
            "controller.safety.ready_timeout_s",
        ),
        (
            experiment_with("mass.toml", "controller.arm", "m2", "nan"),
            "controller.arm.m2",
        ),
        (
            experiment_with("inertia.toml", "controller.arm", "i1", "-1.0"),
            "controller.arm.i1",
        ),
        (
            experiment_with("phi.toml", "controller.camera", "phi", "nan"),
            "controller.camera.phi",
        ),
        (
            experiment_with("pair.toml", "controller.safety", "torque_max_nm", "[5.0, 2.0, 1.0]"),
            "controller.safety.torque_max_nm",
        ),
        (
            experiment_with("duration.toml", "experiment", "duration_s", "1e308"),
            "experiment.duration_s",
        ),
        (PathBuf::from("/dev/zero"), "larger than"),
    ];
    for (exp, what) in &bad {
        let e = exp.to_str().unwrap();
        for args in [
            vec!["replay", log.to_str().unwrap(), "--experiment", e],
            vec![
                "demo",
                "--experiment",
                e,
                "--out",
                tmp().join("never").to_str().unwrap(),
            ],
            vec!["run", "--bus", "socketcan:srxnone0", "--dry-run", "--experiment", e],
        ] {
            let o = cmd(&args).output().unwrap();
            assert!(
                !matches!(o.status.code(), Some(101) | Some(134) | None),
                "{args:?}: {}",
                text(&o.stderr)
            );
            let err = one_error_line(&o);
            assert!(err.contains(what), "{args:?}: {err}");
        }
    }
}

#[cfg(unix)]
#[test]
fn demo_with_a_private_key_runs_authenticated_and_a_readable_key_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let exp = short_experiment();
    let key = tmp().join("demo-key.hex");
    std::fs::write(&key, "8899aabbccddeeff0011223344556677").unwrap();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = tmp().join("demo-keyed");
    let _ = std::fs::remove_dir_all(&out);
    let args = [
        "demo",
        "--experiment",
        exp.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--key",
        key.to_str().unwrap(),
    ];
    let err = one_error_line(&cmd(&args).output().unwrap());
    assert!(err.contains("demo-key.hex") && err.contains("chmod 600"), "{err}");
    assert!(!err.contains("8899aabb"), "the key leaked: {err}");
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
    let o = cmd(&args).output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("setpoint/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["outcome"], "completed");
    assert_eq!(
        summary["security_events"], 0,
        "authenticated, and nobody else on the bus"
    );
}

#[test]
fn a_usage_error_is_one_line_with_exit_2_and_help_states_the_exit_statuses() {
    for (args, pointer) in [
        (&["run", "--bogus"][..], "(see srx-controller run --help)"),
        (
            &["sweep", "--experiment", "x.toml"][..],
            "(see srx-controller sweep --help)",
        ),
        (&["dmeo"][..], "(see srx-controller --help)"),
    ] {
        let o = cmd(args).output().unwrap();
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("srx-controller: error: "), "{args:?}: {err}");
        assert!(err.trim_end().ends_with(pointer), "{args:?}: {err}");
        assert!(o.stdout.is_empty(), "{args:?}");
    }
    for flag in ["--help", "--version"] {
        let o = cmd(&[flag]).output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{flag}: {}", text(&o.stderr));
    }
    let help = text(&cmd(&["--help"]).output().unwrap().stdout);
    assert!(
        help.contains("Exit status:") && help.contains("  2  a usage error"),
        "{help}"
    );
}

/// The absurd finite values of issue #30 that both processes took without a
/// word: each refused in one line naming the key, the value and the range.
#[test]
fn absurd_finite_values_are_refused_naming_the_key_the_value_and_the_range() {
    let cases = [
        ("controller.arm", "m1", "1e308", "[0.01, 100] kg"),
        ("controller.arm", "m1", "1e-300", "[0.01, 100] kg"),
        ("controller.arm", "l1", "1e9", "[0.01, 2] m"),
        ("controller.camera", "k", "1e308", "V/m"),
        ("controller.law", "k_s", "[1e308, 1e308]", "[0, 10000]"),
        ("controller.law", "k_x", "1e308", "[0, 10000]"),
        ("controller.law", "alpha", "1e308", "[0, 10000] 1/s"),
        ("controller.law", "reference_speed_limit", "1e308", "[0, 10000]"),
        ("experiment", "duration_s", "1e-300", "[0.01, 86400] s"),
        ("plant.arm", "m1", "1e308", "[0.01, 100] kg"),
        ("sensors", "encoder_resolution_rad", "1e9", "[0, 0.1] rad"),
        ("sensors", "velocity_filter_s", "1e308", "[0, 1] s"),
        ("sensors", "force_noise_n", "1e308", "[0, 100] N"),
        ("camera", "noise_v", "1e308", "[0, 10] V"),
        ("person", "muscle_time_s", "1e308", "[0, 10] s"),
    ];
    for (section, key, value, range) in cases {
        let name = format!("absurd-{section}-{key}-{}.toml", value.len());
        let exp = experiment_with(&name, section, key, value);
        let e = exp.to_str().unwrap();
        let shown = value.trim_matches(['[', ']']).split(',').next().unwrap_or(value).trim();
        let dotted = format!("`{section}.{key}");
        // Both processes refuse it, whichever section it is in.
        let o = cmd(&["run", "--bus", "socketcan:srxnone0", "--dry-run", "--experiment", e])
            .output()
            .unwrap();
        let err = one_error_line(&o);
        assert!(
            err.contains(&name)
                && err.contains(&dotted)
                && err.contains(&format!("= {shown}: out of range"))
                && err.contains(range),
            "{err}"
        );
        let (code, err) = sim_ecu_bounded(e);
        assert_eq!(code, Some(2), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(&dotted) && err.contains(range), "{err}");
    }
}

/// `srx-sim-ecu --bus mem:x --experiment FILE`, killed after 20 s (a file it
/// accepts would run): its exit code and stderr.
fn sim_ecu_bounded(exp: &str) -> (Option<i32>, String) {
    use std::time::{Duration, Instant};
    let mut child = Command::new(env!("CARGO_BIN_EXE_srx-sim-ecu"))
        .args(["--bus", "mem:x", "--experiment", exp])
        .env("RUST_LOG", "off")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if start.elapsed() > Duration::from_secs(20) {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let o = child.wait_with_output().unwrap();
    (o.status.code(), text(&o.stderr))
}

/// The red-team run of issue #30, bounded: every number of the experiment
/// file (each of its 80-odd keys, arrays element for element) set to values
/// no desk-sized arm has, in both processes: a few hundred runs, each
/// refused in one line that names the key, with the process's exit status
/// (srx-controller 1, srx-sim-ecu 2), never accepted, never a panic.
#[test]
fn red_team_every_number_of_an_experiment_file_set_absurd_is_refused_in_one_line() {
    let file = std::fs::read_to_string(short_experiment()).unwrap();
    // (section, key, the value's shape: how many numbers, if an array)
    let mut keys: Vec<(String, String, Option<usize>)> = Vec::new();
    let mut section = String::new();
    for l in file.lines() {
        let l = l.split('#').next().unwrap_or("").trim();
        if l.starts_with('[') {
            section = l.trim_matches(['[', ']']).to_string();
            continue;
        }
        let Some((k, v)) = l.split_once('=') else { continue };
        let v = v.trim();
        let shape = if v.starts_with('[') {
            Some(v.split(',').count())
        } else if v.starts_with(|c: char| c.is_ascii_digit() || c == '-') {
            None
        } else {
            continue;
        };
        keys.push((section.clone(), k.trim().to_string(), shape));
    }
    assert!(keys.len() >= 60, "{keys:?}");
    let mut cases = Vec::new();
    for (section, key, shape) in &keys {
        for (i, absurd) in ["1e308", "-1e308", "1e30"].iter().enumerate() {
            let value = match shape {
                None => absurd.to_string(),
                Some(n) => format!("[{}]", vec![*absurd; *n].join(", ")),
            };
            let name = format!("red-{section}-{key}-{i}.toml");
            // srx-controller for the first two, srx-sim-ecu for the third.
            cases.push((experiment_with(&name, section, key, &value), key.clone(), i == 2));
        }
    }
    assert!(cases.len() >= 180, "{}", cases.len());
    let failures = std::sync::Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some((exp, key, sim)) = cases.get(i) else { break };
                    let e = exp.to_str().unwrap();
                    let (code, err, want) = if *sim {
                        let (c, e) = sim_ecu_bounded(e);
                        (c, e, 2)
                    } else {
                        let o = cmd(&["run", "--bus", "socketcan:srxnone0", "--dry-run", "--experiment", e])
                            .output()
                            .unwrap();
                        (o.status.code(), text(&o.stderr), 1)
                    };
                    let ok = code == Some(want) && err.lines().count() == 1 && err.contains(key.as_str());
                    if !ok {
                        failures
                            .lock()
                            .unwrap()
                            .push(format!("{}: exit {code:?}: {err}", exp.display()));
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
