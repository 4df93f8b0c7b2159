//! The `srxcan` binary on logs made by our writers: decode, convert, stats
//! and play on either format, stdin, and bad input.

use crate::support::{BIN, feed_line_by_line, gen_log, gen_log_lines, run, scratch, spawn_fed, text};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::CandumpWriter;
use srx_driver::log::mcap::McapReader;
use std::io::Write;
use std::process::{Command, Output, Stdio};

/// `srxcan ARGS` with `input` on its standard input.
fn run_stdin(args: &[&str], input: &[u8]) -> Output {
    let mut c = Command::new(BIN)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    c.stdin.take().unwrap().write_all(input).unwrap();
    c.wait_with_output().unwrap()
}

fn jsonl(out: &[u8]) -> Vec<serde_json::Value> {
    text(out).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn gen_log_writes_the_protocol_at_one_kilohertz() {
    let d = scratch("replay-gen");
    let log = gen_log(&d, 6001);
    let body = std::fs::read_to_string(&log).unwrap();
    assert_eq!(body.lines().count(), 6001);
    let o = run(&["decode", &log]);
    assert!(o.status.success());
    let v = jsonl(&o.stdout);
    let names: Vec<&str> = v[..8].iter().map(|x| x["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "Sync",
            "JointState",
            "JointVelocity",
            "ForceSensor",
            "PsdCamera",
            "TorqueCmd",
            "EcuStatus",
            "Sync"
        ]
    );
}

#[test]
fn convert_then_decode_the_mcap_gives_the_same_signals() {
    let d = scratch("replay-conv");
    let log = gen_log(&d, 3000);
    let out = d.join("out.mcap");
    let o = run(&["convert", &log, out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("3000 frames on /can/raw"),
        "{}",
        text(&o.stderr)
    );
    // Topics: raw and one decoded per message, schemas with units.
    let mut topics = std::collections::BTreeSet::new();
    for m in McapReader::open(&out).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/can/decoded/TorqueCmd" {
            let s: serde_json::Value = serde_json::from_slice(&m.channel.schema.as_ref().unwrap().data).unwrap();
            assert_eq!(s["properties"]["Tau1"]["unit"], "N.m");
        }
        topics.insert(m.channel.topic.clone());
    }
    assert!(
        topics.contains("/can/raw") && topics.contains("/can/decoded/JointState"),
        "{topics:?}"
    );
    let a = jsonl(&run(&["decode", &log]).stdout);
    let b = jsonl(&run(&["decode", out.to_str().unwrap()]).stdout);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x["t"], y["t"]);
        assert_eq!(x["signals"], y["signals"]);
    }
    // MCAP in, MCAP out.
    let again = d.join("again.mcap");
    let o = run(&["convert", out.to_str().unwrap(), again.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
}

#[test]
fn stats_prints_a_row_per_id_and_the_bus_load() {
    let d = scratch("replay-stats");
    let log = gen_log(&d, 6000);
    let o = run(&["stats", &log, "--bitrate", "1000000"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t = text(&o.stdout);
    let row = t.lines().find(|l| l.contains("TorqueCmd")).unwrap();
    let cols: Vec<&str> = row.split_whitespace().collect();
    // id name count rate period p50 p99 max gaps maxgap e2e
    assert_eq!(cols[0], "0x044");
    let n = std::fs::read_to_string(&log).unwrap().matches(" 044#").count();
    assert_eq!(cols[2], n.to_string());
    assert!((cols[3].parse::<f64>().unwrap() - 1000.0).abs() < 5.0, "{row}");
    // The mean period of the jittered stamps (up to 0.1 ms each) [ms].
    assert!((cols[4].parse::<f64>().unwrap() - 1.0).abs() <= 0.002, "{row}");
    assert_eq!(cols[8], "0");
    assert_eq!(cols[10], "0");
    assert!(t.lines().last().unwrap().starts_with("bus load: "), "{t}");
    // JSON for scripts, and the MCAP form of the log gives the same numbers.
    let j: serde_json::Value = serde_json::from_slice(&run(&["stats", &log, "--json"]).stdout).unwrap();
    assert_eq!(j["frames"], 6000);
    let mc = d.join("s.mcap");
    assert!(run(&["convert", &log, mc.to_str().unwrap()]).status.success());
    let k: serde_json::Value = serde_json::from_slice(&run(&["stats", mc.to_str().unwrap(), "--json"]).stdout).unwrap();
    assert_eq!(j["ids"], k["ids"]);
    assert_eq!(j["bits"], k["bits"]);
}

#[test]
fn stats_counts_e2e_errors_of_a_damaged_log() {
    let d = scratch("replay-e2e");
    let log = gen_log(&d, 700);
    // Flip a data bit of the third JointState frame (line 1 + 7*2 + 1).
    let body = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = body.lines().map(str::to_owned).collect();
    let i = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| l.contains(" 080#"))
        .nth(2)
        .unwrap()
        .0;
    let l = &mut lines[i];
    let last = l.pop().unwrap();
    l.push(if last == '0' { '1' } else { '0' });
    let bad = d.join("bad.log");
    std::fs::write(&bad, lines.join("\n") + "\n").unwrap();
    let j: serde_json::Value =
        serde_json::from_slice(&run(&["stats", bad.to_str().unwrap(), "--json"]).stdout).unwrap();
    let js = j["ids"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "JointState")
        .unwrap();
    assert_eq!(js["crc_errors"], 1);
    let t = text(&run(&["stats", bad.to_str().unwrap()]).stdout);
    assert!(t.contains("e2e JointState: 1 CRC errors"), "{t}");
}

#[test]
fn bad_lines_are_named_strictly_and_counted_leniently() {
    let d = scratch("replay-bad");
    let mut w = CandumpWriter::new(Vec::new());
    for k in 0..5u64 {
        w.write(
            Timestamp(1_000_000_000 + k * 1_000_000),
            "vcan0",
            &Frame::new(0x20, &[k as u8, 0, 0, 0]).unwrap(),
        )
        .unwrap();
    }
    let mut bytes = w.into_inner().unwrap();
    bytes.extend_from_slice(b"vcan0  020   [4]  01 02 03 04\n(1.006000) vcan0 020#0100000\n");
    let p = d.join("bad.log");
    std::fs::write(&p, &bytes).unwrap();
    let p = p.to_str().unwrap();
    for cmd in ["decode", "stats"] {
        let o = run(&[cmd, p]);
        assert!(!o.status.success());
        let e = text(&o.stderr);
        assert!(e.contains("line 6") && e.contains("--lenient"), "{cmd}: {e}");
        let o = run(&[cmd, p, "--lenient"]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert!(text(&o.stderr).contains("skipped 2 bad lines"), "{}", text(&o.stderr));
    }
    let o = run(&["decode", p, "--lenient"]);
    assert_eq!(jsonl(&o.stdout).len(), 5);
    let out = d.join("o.mcap");
    let o = run(&["convert", p, out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("line 6"), "{}", text(&o.stderr));
    // What came before the bad line is in a finished, readable file.
    let n = McapReader::open(&out)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/can/raw")
        .count();
    assert_eq!(n, 5);
}

#[test]
fn a_truncated_mcap_is_read_up_to_its_last_complete_chunk() {
    let d = scratch("replay-trunc");
    let log = gen_log(&d, 20_000);
    let full = d.join("full.mcap");
    assert!(run(&["convert", &log, full.to_str().unwrap()]).status.success());
    let bytes = std::fs::read(&full).unwrap();
    let cut = d.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let cut = cut.to_str().unwrap();
    let o = run(&["decode", cut]);
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("ends early") && text(&o.stderr).contains("offset"));
    let strict_n = jsonl(&o.stdout).len();
    let o = run(&["decode", cut, "--lenient"]);
    assert!(o.status.success());
    let n = jsonl(&o.stdout).len();
    assert_eq!(n, strict_n);
    assert!(n > 0 && n < 20_000, "{n}");
}

#[test]
fn decode_reads_standard_input() {
    let d = scratch("replay-stdin");
    let log = gen_log(&d, 50);
    let o = run_stdin(&["decode", "-", "--format", "text"], &std::fs::read(&log).unwrap());
    assert!(o.status.success());
    assert_eq!(text(&o.stdout).lines().count(), 50);
    assert!(text(&o.stdout).contains("TorqueCmd(Crc: "));
}

#[test]
fn decode_of_a_pipe_prints_each_frame_while_the_pipe_is_still_open() {
    // Regression: `candump -L can0 | srxcan decode -` printed nothing until
    // candump ended (frames were held for a batch).
    let d = scratch("replay-live");
    let lines = gen_log_lines(&d, 3);
    let (mut child, mut stdin, rx) = spawn_fed(&["decode", "-", "--format", "text"]);
    // One line in, one decoded line out, with the pipe still open.
    feed_line_by_line(&mut stdin, &rx, &lines, |line, got| {
        assert!(!got.is_empty(), "{line:?}");
    });
    drop(stdin);
    assert!(child.wait().unwrap().success());
}

#[test]
fn play_on_a_memory_bus_sends_every_frame_and_reports() {
    let d = scratch("replay-play");
    let log = gen_log(&d, 2000);
    let o = run(&["play", &log, "--bus", "mem:t", "--max", "--report", "--loop", "2"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t = text(&o.stdout);
    assert!(t.contains("frames: 4000"), "{t}");
    assert!(t.contains("rate: "), "{t}");
    // Paced, 100x: the report has the drift line (its value is not asserted).
    let o = run(&[
        "play",
        &log,
        "--bus",
        "mem:t",
        "--speed",
        "100",
        "--report",
        "--ids",
        "Sync,0x44",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t = text(&o.stdout);
    assert!(t.contains("frames: 665") && t.contains("drift: "), "{t}");
    // From standard input (read once).
    let o = run_stdin(
        &["play", "-", "--bus", "mem:t", "--max", "--report"],
        &std::fs::read(&log).unwrap(),
    );
    assert!(text(&o.stdout).contains("frames: 2000"), "{}", text(&o.stderr));
    // Map: only frames of the mapped interface are sent when there is no --bus.
    let o = run(&["play", &log, "--map", "vcan9=mem:u", "--max"]);
    assert!(o.status.success());
    assert!(text(&o.stderr).contains("played 0 frames") && text(&o.stderr).contains("2000 of unmapped"));
}

#[test]
fn play_errors_are_one_clear_line() {
    let d = scratch("replay-playerr");
    let log = gen_log(&d, 10);
    for (args, want) in [
        (vec!["play", &log], "--bus"),
        (vec!["play", &log, "--bus", "mem:x", "--ids", "Nope"], "Nope"),
        (vec!["play", &log, "--bus", "mem:x", "--map", "vcan0"], "LOG_IFACE=BUS"),
        (vec!["play", &log, "--bus", "bogus:x"], "bogus:x"),
        (vec!["play", &log, "--bus", "mem:a,b"], "mem:a,b"),
        (vec!["play", &log, "--map", "mem0=mem:x=y"], "mem:x=y"),
        (
            vec!["play", &log, "--bus", "mem:x", "--speed", "0"],
            "--speed 0 is outside 0.001..=1000",
        ),
        // A speed this small slept for ever without a word; this large is not the log's pace.
        (
            vec!["play", &log, "--bus", "mem:x", "--speed", "1e-320"],
            "--speed 1e-320 is outside 0.001..=1000",
        ),
        (
            vec!["play", &log, "--bus", "mem:x", "--speed", "1e308"],
            "outside 0.001..=1000",
        ),
        (vec!["monitor", &log, "--speed", "1e-320"], "outside 0.001..=1000"),
        (vec!["play", "-", "--bus", "mem:x", "--loop", "3"], "standard input"),
        (vec!["play", "/nonexistent.log", "--bus", "mem:x"], "/nonexistent.log"),
    ] {
        let o = run(&args);
        assert!(!o.status.success(), "{args:?}");
        let e = text(&o.stderr);
        assert!(e.contains(want), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
    }
}
