//! `srxcan` on bad input (issue #15, "Bad input"): every case is one clear
//! line on stderr and exit 1, never a panic (101) or an abort (134), and
//! never a destroyed input.

use crate::support::{BIN, gen_log, one_error_line, run, scratch, text};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn dbc(d: &Path, name: &str, body: &str) -> PathBuf {
    let p = d.join(name);
    std::fs::write(&p, format!("VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\n{body}\n")).unwrap();
    p
}

const MSG: &str = "BO_ 256 M: 8 ECU\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" ECU\n";

fn cycle_time(v: &str) -> String {
    format!("{MSG}\nBA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\nBA_ \"GenMsgCycleTime\" BO_ 256 {v};\n")
}

#[test]
fn convert_refuses_a_hard_link_to_its_input_and_leaves_the_input_intact() {
    let d = scratch("bad-hardlink");
    let log = gen_log(&d, 300);
    let before = std::fs::read(&log).unwrap();
    let out = d.join("b.mcap");
    std::fs::hard_link(&log, &out).unwrap();
    let o = run(&["convert", log.as_str(), out.to_str().unwrap()]);
    let err = one_error_line(&o);
    assert!(err.contains("the output is the input log"), "{err}");
    assert_eq!(std::fs::read(&log).unwrap(), before);
}

#[test]
fn convert_refuses_to_write_the_file_it_reads_on_stdin() {
    let d = scratch("bad-stdin");
    let log = gen_log(&d, 300);
    let before = std::fs::read(&log).unwrap();
    let o = Command::new(BIN)
        .args(["convert", "-", log.as_str()])
        .stdin(std::fs::File::open(&log).unwrap())
        .output()
        .unwrap();
    let err = one_error_line(&o);
    assert!(err.contains("standard input"), "{err}");
    assert_eq!(std::fs::read(&log).unwrap(), before);
}

#[test]
fn a_full_disk_on_stdout_is_one_line_naming_it_and_exit_1() {
    let d = scratch("bad-full");
    let log = gen_log(&d, 300);
    for args in [
        vec!["decode", log.as_str()],
        vec!["stats", log.as_str()],
        vec!["busload", "--bitrate", "1000000"],
    ] {
        let o = Command::new(BIN)
            .args(&args)
            .stdout(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap())
            .output()
            .unwrap();
        let err = one_error_line(&o);
        assert!(err.contains("No space left on device"), "{args:?}: {err}");
    }
}

#[test]
fn a_closed_stdout_pipe_ends_quietly_with_status_0() {
    let d = scratch("bad-pipe");
    let log = gen_log(&d, 20_000);
    for args in [vec!["decode", log.as_str()], vec!["gen-log", "--frames", "200000", "-"]] {
        let mut c = Command::new(BIN)
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(c.stdout.take());
        let o = c.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", text(&o.stderr));
        assert_eq!(text(&o.stderr), "", "{args:?}");
    }
}

#[test]
fn dbc_ids_beyond_29_bits_and_lengths_that_are_no_frame_are_refused_not_masked() {
    let d = scratch("bad-ids");
    for (body, what) in [
        (
            "BO_ 4294967295 M: 8 ECU\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" ECU\n",
            "id 4294967295",
        ),
        (
            "BO_ 70000 M: 8 ECU\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" ECU\n",
            "id 70000",
        ),
        (
            "BO_ 256 M: 65 ECU\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" ECU\n",
            "length 65",
        ),
    ] {
        let f = dbc(&d, "t.dbc", body);
        let err = one_error_line(&run(&["busload", "--dbc", f.to_str().unwrap(), "--bitrate", "500000"]));
        assert!(err.contains("t.dbc:9:1") && err.contains(what), "{err}");
    }
    // A length that is no frame length loads (as cantools loads it), with a
    // note naming the message.
    let f = dbc(&d, "nine.dbc", &MSG.replace(": 8 ECU", ": 9 ECU"));
    let o = run(&["busload", "--dbc", f.to_str().unwrap(), "--bitrate", "500000"]);
    let note = String::from_utf8_lossy(&o.stderr);
    assert!(note.contains("has length 9 bytes, no CAN frame length"), "{note}");
    // A 64-byte message is a CAN FD one, counted as an FD frame, not as 8 bytes.
    let f = dbc(&d, "fd.dbc", &MSG.replace(": 8 ECU", ": 64 ECU"));
    let o = run(&["busload", "--dbc", f.to_str().unwrap(), "--bitrate", "500000"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("(FD)"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn cycle_times_that_are_no_whole_milliseconds_are_refused_not_dropped_from_busload() {
    let d = scratch("bad-cycle");
    for v in ["-2", "\"two\"", "2.5"] {
        let f = dbc(&d, "t.dbc", &cycle_time(v));
        let err = one_error_line(&run(&["busload", "--dbc", f.to_str().unwrap(), "--bitrate", "500000"]));
        assert!(err.contains("GenMsgCycleTime") && err.contains(v), "{err}");
    }
    // 0 is "not cyclic": allowed, and said when nothing is counted.
    let f = dbc(&d, "t.dbc", &cycle_time("0"));
    let o = run(&["busload", "--dbc", f.to_str().unwrap(), "--bitrate", "500000"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stderr).contains("none of the DBC's 1 messages has a GenMsgCycleTime"));
}

#[test]
fn busload_refuses_an_empty_dbc_and_an_absurd_rate_instead_of_printing_0_or_inf() {
    let d = scratch("bad-busload");
    let f = dbc(&d, "empty.dbc", "");
    let err = one_error_line(&run(&["busload", "--dbc", f.to_str().unwrap(), "--bitrate", "500000"]));
    assert!(err.contains("defines no message"), "{err}");
    let o = run(&["busload", "--bitrate", "500000", "--rate-hz", "1e308"]);
    let err = one_error_line(&o);
    assert!(err.contains("1e308") && !text(&o.stdout).contains("inf"), "{err}");
}

#[test]
fn a_bus_load_above_100_percent_is_an_error_naming_the_bitrate_not_a_figure() {
    let o = run(&["busload", "--bitrate", "1"]);
    let err = one_error_line(&o);
    assert!(err.contains("--bitrate 1 bit/s") && !err.contains('%'), "{err}");
    assert!(text(&o.stdout).is_empty(), "{}", text(&o.stdout));
    // The same DBC on a real bus is still a figure.
    let o = run(&["busload", "--bitrate", "1000000"]);
    assert!(
        o.status.success() && text(&o.stdout).contains("total: "),
        "{}",
        text(&o.stderr)
    );
}

#[test]
fn help_and_version_to_a_full_disk_are_one_line_and_exit_1() {
    for args in [&["--help"][..], &["--version"], &["decode", "--help"]] {
        let o = Command::new(BIN)
            .args(args)
            .stdout(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap())
            .output()
            .unwrap();
        let err = one_error_line(&o);
        assert!(err.contains("No space left on device"), "{args:?}: {err}");
    }
}

#[test]
fn interface_names_from_a_log_reach_the_terminal_escaped_on_one_line() {
    let d = scratch("bad-iface-esc");
    let log = d.join("esc.log");
    std::fs::write(&log, "(0.000000) a\x1b[31mred 123#00\n").unwrap();
    let o = run(&["convert", log.to_str().unwrap(), d.join("o.blf").to_str().unwrap()]);
    let err = text(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("channels: a\\u{1b}[31mred -> 1"), "{err}");
    assert!(!err.contains('\x1b') && err.lines().count() == 1, "{err}");
    // The candump writer refuses the name, naming it escaped.
    let err = one_error_line(&run(&[
        "convert",
        log.to_str().unwrap(),
        d.join("o.log").to_str().unwrap(),
    ]));
    assert!(err.contains("'a\\u{1b}[31mred'") && !err.contains('\x1b'), "{err}");
    // decode's text lines: the interface, a DBC label and a unit, each escaped, one line a frame.
    let f = dbc(
        &d,
        "esc.dbc",
        "BO_ 291 M: 2 ECU\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" ECU\n SG_ B : 8|8@1+ (1,0) [0|255] \"u\x1b[33m\nz\" ECU\n\nVAL_ 291 A 0 \"zero\x1b[35m\" ;\n",
    );
    std::fs::write(&log, "(0.000000) a\x1b[31mred 123#0005\n").unwrap();
    let o = run(&[
        "decode",
        "--dbc",
        f.to_str().unwrap(),
        log.to_str().unwrap(),
        "--format",
        "text",
    ]);
    let out = text(&o.stdout);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert_eq!(
        out,
        "(0.000000) a\\u{1b}[31mred 123 M(A: zero\\u{1b}[35m, B: 5 u\\u{1b}[33m\\nz)\n"
    );
}

#[test]
fn a_dbc_baudrate_of_0_is_named_as_the_dbcs_not_as_a_bitrate_flag() {
    let d = scratch("bad-baud");
    let log = gen_log(&d, 100);
    let f = dbc(
        &d,
        "t.dbc",
        &format!("{MSG}\nBA_DEF_ \"Baudrate\" INT 0 1000000;\nBA_ \"Baudrate\" 0;\n"),
    );
    let err = one_error_line(&run(&["stats", log.as_str(), "--dbc", f.to_str().unwrap()]));
    assert!(err.contains("t.dbc:13:1") && err.contains("Baudrate 0"), "{err}");
    assert!(!err.contains("--bitrate"), "{err}");
}

#[test]
fn an_endless_dbc_file_is_refused_at_the_size_limit() {
    let err = one_error_line(&run(&["busload", "--dbc", "/dev/zero", "--bitrate", "500000"]));
    assert!(err.contains("/dev/zero") && err.contains("larger than"), "{err}");
}

#[test]
fn a_dbc_syntax_error_quotes_the_line_without_control_bytes_and_cut_short() {
    let d = scratch("bad-syntax");
    let f = dbc(
        &d,
        "t.dbc",
        &format!("BO_ 256 M: 8 ECU\n SG_ \x1b[31m{}\n", "x".repeat(100_000)),
    );
    let err = one_error_line(&run(&["busload", "--dbc", f.to_str().unwrap(), "--bitrate", "500000"]));
    assert!(!err.contains('\x1b') && err.len() < 400, "{err}");
}

#[test]
fn the_lenient_hint_is_not_given_to_a_run_that_was_lenient() {
    let d = scratch("bad-lenient");
    // The MCAP magic, then a record no reader can skip.
    let p = d.join("bad.mcap");
    std::fs::write(&p, b"\x89MCAP0\r\nXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXXX").unwrap();
    let err = one_error_line(&run(&["decode", p.to_str().unwrap()]));
    assert!(err.contains("pass --lenient"), "{err}");
    let err = one_error_line(&run(&["decode", "--lenient", p.to_str().unwrap()]));
    assert!(
        err.contains("malformed MCAP record") && !err.contains("--lenient"),
        "{err}"
    );
}

#[test]
fn convert_to_a_full_disk_names_the_disk_full_not_a_later_write() {
    let d = scratch("bad-convert-full");
    let log = gen_log(&d, 30_000);
    // convert picks the format by the output's name: an .mcap name for the full disk.
    let full = d.join("full.mcap");
    let _ = std::fs::remove_file(&full);
    std::os::unix::fs::symlink("/dev/full", &full).unwrap();
    let err = one_error_line(&run(&["convert", log.as_str(), full.to_str().unwrap()]));
    assert!(err.contains("No space left on device"), "{err}");
    assert!(!err.contains("attempted another write"), "{err}");
}

/// The loop of the issue: a handful of bad inputs, each one line and exit 1.
#[test]
fn no_bad_input_makes_srxcan_panic_or_abort() {
    let d = scratch("bad-loop");
    let log = gen_log(&d, 200);
    let log = log.as_str();
    let link = d.join("link.mcap");
    std::fs::hard_link(log, &link).unwrap();
    let zero_dbc = dbc(&d, "empty.dbc", "");
    let neg = dbc(&d, "neg.dbc", &cycle_time("-2"));
    let cases: Vec<Vec<&str>> = vec![
        vec!["convert", log, link.to_str().unwrap()],
        vec!["busload", "--bitrate", "1000000", "--rate-hz", "1e308"],
        vec!["busload", "--bitrate", "1000000", "--rate-hz", "NaN"],
        vec!["busload", "--bitrate", "1000000", "--dbc", zero_dbc.to_str().unwrap()],
        vec!["busload", "--bitrate", "1000000", "--data-bitrate", "500000"],
        vec!["busload", "--bitrate", "1000000", "--dbc", neg.to_str().unwrap()],
        vec!["busload", "--bitrate", "1000000", "--dbc", "/dev/zero"],
        vec!["stats", log, "--bitrate", "0"],
        vec!["decode", "/dev/null/nothing"],
    ];
    for args in cases {
        let o = run(&args);
        assert!(
            !matches!(o.status.code(), Some(101) | Some(134) | None),
            "{args:?}: {}",
            text(&o.stderr)
        );
        one_error_line(&o);
    }
}

/// A usage error (the command line, not a file) is exit 2 and one line
/// `srxcan: error: ... (see srxcan [COMMAND] --help)` that keeps what
/// clap knew: the bad argument, the missing ones, the possible values, a
/// near miss.
#[test]
fn usage_errors_are_one_line_with_exit_2_and_a_pointer_to_help() {
    let cases: [(&[&str], &[&str], &str); 6] = [
        (
            &["decode", "--x"],
            &["unexpected argument '--x'"],
            "(see srxcan decode --help)",
        ),
        (&["busload"], &["--bitrate"], "(see srxcan busload --help)"),
        (
            &["decode", "--format", "xml"],
            &["'xml'", "--format", "jsonl", "csv", "text"],
            "(see srxcan decode --help)",
        ),
        (&["decod", "x.log"], &["'decod'", "decode"], "(see srxcan --help)"),
        (
            &["stats", "a.log", "--lenent"],
            &["'--lenent'", "--lenient"],
            "(see srxcan stats --help)",
        ),
        (
            &["busload", "--bitrate", "fast"],
            &["'fast'", "--bitrate"],
            "(see srxcan busload --help)",
        ),
    ];
    for (args, names, pointer) in cases {
        let o = run(args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(err.starts_with("srxcan: error: "), "{args:?}: {err}");
        assert!(err.trim_end().ends_with(pointer), "{args:?}: {err}");
        for name in names {
            assert!(err.contains(name), "{args:?}: {name} missing: {err}");
        }
        assert!(!err.contains("Usage:") && !err.contains('\x1b'), "{args:?}: {err}");
        assert!(o.stdout.is_empty(), "{args:?}");
    }
    // A control character in the command line is escaped, not printed.
    let o = run(&["decode", "--x\nsecond line"]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(text(&o.stderr).lines().count(), 1, "{}", text(&o.stderr));
}

/// The help states the exit statuses; `--help` and `--version` are no
/// errors, and srxcan without a command shows the help on stderr, exit 2.
#[test]
fn help_states_the_exit_statuses_and_a_bare_srxcan_shows_it() {
    let o = run(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    let help = text(&o.stdout);
    assert!(
        help.contains("Exit status") && help.contains("2  a usage error"),
        "{help}"
    );
    let o = run(&["--version"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(text(&o.stdout).starts_with("srxcan "), "{}", text(&o.stdout));
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(o.stdout.is_empty());
    assert!(text(&o.stderr).contains("Exit status"), "{}", text(&o.stderr));
}

/// The red-team run of issue #30, bounded: hostile DBCs (absurd scalings,
/// duplicate names and ids, ids and lengths no frame has, control bytes)
/// under every command that reads one, and absurd option values: each is
/// refused with one line on stderr, the DBC's file and line named, nothing
/// raw from the file on the terminal, exit 1 (2 for what clap refuses),
/// never accepted, never a panic or an abort. A few hundred runs.
#[test]
fn red_team_hostile_dbcs_and_absurd_options_are_each_refused_in_one_line() {
    let d = scratch("red-team");
    let log = gen_log(&d, 200);
    let log = log.as_str();
    let sig = |layout: &str, scale: &str| format!("BO_ 256 M: 8 ECU\n SG_ A : {layout} ({scale}) [0|255] \"\" ECU\n");
    let mut dbcs: Vec<(String, String)> = Vec::new();
    for scale in ["1e300,0", "-1e300,0", "1e39,0", "1,1e300", "1,-1e39", "1e308,1e308"] {
        dbcs.push((format!("scale {scale}"), sig("0|8@1+", scale)));
    }
    for layout in ["512|8@1+", "0|0@1+", "0|65@1+", "4294967296|8@1+", "0|8@2+"] {
        dbcs.push((format!("layout {layout}"), sig(layout, "1,0")));
    }
    for id in ["2048", "4294967295", "99999999999", "-1"] {
        dbcs.push((format!("id {id}"), MSG.replace("BO_ 256", &format!("BO_ {id}"))));
    }
    for len in ["65", "100", "4294967296", "-8"] {
        dbcs.push((format!("length {len}"), MSG.replace(": 8 ECU", &format!(": {len} ECU"))));
    }
    dbcs.push((
        "duplicate name".into(),
        format!("{MSG}\nBO_ 257 M: 8 ECU\n SG_ B : 0|8@1+ (1,0) [0|255] \"\" ECU\n"),
    ));
    dbcs.push((
        "duplicate id".into(),
        format!("{MSG}\nBO_ 256 N: 8 ECU\n SG_ B : 0|8@1+ (1,0) [0|255] \"\" ECU\n"),
    ));
    for v in ["-2", "1.5", "1e20"] {
        dbcs.push((format!("cycle time {v}"), cycle_time(v)));
    }
    for v in ["0", "-1", "1e20"] {
        dbcs.push((
            format!("baudrate {v}"),
            format!("{MSG}\nBA_DEF_  \"Baudrate\" INT 0 1000000;\nBA_ \"Baudrate\" {v};\n"),
        ));
    }
    for bad in ["\u{1b}[31m", "\u{0}", "\u{7}", "\r"] {
        dbcs.push((
            format!("control {bad:?} in a name"),
            MSG.replace("M:", &format!("M{bad}:")),
        ));
    }
    let mut cases: Vec<(String, Vec<String>, Option<String>, i32)> = Vec::new();
    for (i, (what, body)) in dbcs.iter().enumerate() {
        let name = format!("red{i}.dbc");
        let p = dbc(&d, &name, body).display().to_string();
        for cmd in [
            vec!["busload", "--bitrate", "1000000"],
            vec!["decode", log],
            vec!["stats", log],
            vec!["convert", log],
            vec!["play", log, "--bus", "mem:x", "--ids", "M"],
        ] {
            let mut args: Vec<String> = cmd.iter().map(|s| s.to_string()).collect();
            if args[0] == "convert" {
                args.push(d.join(format!("red{i}.mcap")).display().to_string());
            }
            args.push("--dbc".into());
            args.push(p.clone());
            cases.push((what.clone(), args, Some(format!("{name}:")), 1));
        }
    }
    let opt = |what: &str, args: &[&str], code: i32| {
        (
            what.to_string(),
            args.iter().map(|s| s.to_string()).collect(),
            None,
            code,
        )
    };
    for s in ["0", "1e-320", "1e308", "NaN", "inf", "0.0001", "1001"] {
        cases.push(opt("--speed", &["play", log, "--bus", "mem:x", "--speed", s], 1));
    }
    for s in ["-1", "-1e308", "-inf"] {
        cases.push(opt("--speed", &["play", log, "--bus", "mem:x", "--speed", s], 2));
    }
    for b in ["1", "10", "1000", "0"] {
        cases.push(opt("--bitrate", &["busload", "--bitrate", b], 1));
    }
    for r in ["0", "1e308", "NaN", "inf", "100001"] {
        cases.push(opt(
            "--rate-hz",
            &["busload", "--bitrate", "1000000", "--rate-hz", r],
            1,
        ));
    }
    for e in ["NaN", "inf"] {
        cases.push(opt("--every", &["stats", log, "--every", e], 1));
    }
    for g in ["NaN", "inf"] {
        cases.push(opt(
            "--skip-gaps",
            &["play", log, "--bus", "mem:x", "--skip-gaps", g],
            1,
        ));
    }
    for bus in ["mem:a,b", "mem:a=b", "mem:", "nonsense:x", "socketcan:"] {
        cases.push(opt("--bus", &["play", log, "--bus", bus], 1));
    }
    for map in ["mem0=mem:x=y", "=x", "can0=", "can0", "can0=mem:a,b"] {
        cases.push(opt("--map", &["play", log, "--map", map], 1));
    }
    for ids in ["0xFFFFFFFFFF", "5-2", "Nonexistent", ",", "0x"] {
        cases.push(opt("--ids", &["play", log, "--bus", "mem:x", "--ids", ids], 1));
    }
    for z in ["mars", "+99:00", "+25:00", ""] {
        cases.push(opt("--tz", &["decode", log, "--tz", z], 2));
    }
    for j in ["257", "1000000000", "18446744073709551615"] {
        cases.push(opt("--jobs", &["decode", log, "--jobs", j], 1));
    }
    assert!(cases.len() >= 190, "{}", cases.len());
    let failures = std::sync::Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..4 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some((what, args, names, want)) = cases.get(i) else {
                        break;
                    };
                    let o = Command::new(BIN).args(args).stdin(Stdio::null()).output().unwrap();
                    let err = text(&o.stderr);
                    let ok = o.status.code() == Some(*want)
                        && err.lines().count() == 1
                        && err.starts_with("srxcan: ")
                        && !err.bytes().any(|b| b < 0x20 && b != b'\n')
                        && names.as_ref().is_none_or(|n| err.contains(n.as_str()))
                        && o.stdout.is_empty();
                    if !ok {
                        failures.lock().unwrap().push(format!(
                            "{what}: {args:?}: exit {:?}: {err:?} (stdout {} bytes)",
                            o.status.code(),
                            o.stdout.len()
                        ));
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
