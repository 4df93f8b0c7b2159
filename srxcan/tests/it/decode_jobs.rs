//! `srxcan decode --jobs N`: the output of N workers is byte for byte that
//! of one thread (every format, candump blocks and batches of frames of the
//! other readers), bad lines are named and counted as one thread names and
//! counts them, and a pipe is still decoded frame by frame.

use crate::support::{BIN, feed_line_by_line, gen_log, gen_log_lines, run, scratch, spawn_fed, text};
use std::process::{Command, Output, Stdio};

/// `decode` with and without `--jobs 3` give the same output, errors and status.
fn same_with_jobs(args: &[&str]) -> Output {
    let one = run(args);
    let mut more = args.to_vec();
    more.extend(["--jobs", "3"]);
    let three = run(&more);
    assert_eq!(
        one.status.code(),
        three.status.code(),
        "{args:?}: {}",
        text(&three.stderr)
    );
    assert!(one.stdout == three.stdout, "{args:?}: the outputs differ");
    assert_eq!(text(&one.stderr), text(&three.stderr), "{args:?}");
    three
}

#[test]
fn jobs_give_the_output_of_one_thread_in_every_format() {
    let d = scratch("jobs-same");
    // 50 000 frames: about 2.2 MB of candump, three blocks.
    let log = gen_log(&d, 50_000);
    for format in ["jsonl", "csv", "text"] {
        let o = same_with_jobs(&["decode", &log, "--format", format]);
        assert!(o.status.success());
        assert!(text(&o.stdout).lines().count() >= 50_000, "{format}");
    }
    // Readers that keep state (BLF containers, ASC): batches of frames.
    for ext in ["blf", "asc", "mcap"] {
        let out = d.join(format!("gen.{ext}"));
        let o = run(&["convert", &log, out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let o = same_with_jobs(&["decode", out.to_str().unwrap()]);
        assert!(o.status.success());
        assert_eq!(text(&o.stdout).lines().count(), 50_000, "{ext}");
    }
}

#[test]
fn jobs_name_the_same_bad_line_and_count_the_same_skips() {
    let d = scratch("jobs-bad");
    let log = gen_log(&d, 40_000);
    let body = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<&str> = body.lines().collect();
    // Bad lines far apart (in different blocks), a line longer than the
    // reader takes, one longer than a whole block, a comment, a blank line,
    // CRLF endings and no newline at the end.
    let mut s = String::new();
    for (i, l) in lines.iter().enumerate() {
        match i {
            100 => s.push_str("(1.0) vcan0 12#00\n"),
            12_000 => s.push_str(&"x".repeat(5000)),
            20_000 => s.push_str(&"y".repeat(3 << 20)),
            30_000 => s.push_str("# a comment\n\n"),
            35_000 => s.push_str("(1700000035.000000) vcan0 020#0\n"),
            _ => {}
        }
        s.push_str(l);
        s.push_str(if i % 7 == 0 { "\r\n" } else { "\n" });
    }
    s.pop();
    let p = d.join("bad.log");
    std::fs::write(&p, &s).unwrap();
    let p = p.to_str().unwrap();
    let o = same_with_jobs(&["decode", p]);
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("line 101"), "{}", text(&o.stderr));
    assert_eq!(text(&o.stdout).lines().count(), 100);
    let o = same_with_jobs(&["decode", p, "--lenient"]);
    assert!(o.status.success());
    assert!(text(&o.stderr).contains("skipped 4 bad lines"), "{}", text(&o.stderr));
    // The two long lines took the frames they were put before with them.
    assert_eq!(text(&o.stdout).lines().count(), 39_998);
}

#[test]
fn jobs_on_a_closed_pipe_end_quietly() {
    let d = scratch("jobs-head");
    let log = gen_log(&d, 100_000);
    let mut child = Command::new(BIN)
        .args(["decode", &log, "--jobs", "2"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = child.stdout.take().unwrap();
    let mut first = [0u8; 4096];
    std::io::Read::read_exact(&mut out, &mut first).unwrap();
    drop(out);
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(o.stderr.is_empty(), "{}", text(&o.stderr));
}

#[test]
fn jobs_on_a_pipe_still_print_each_frame_as_it_arrives() {
    let d = scratch("jobs-live");
    let lines = gen_log_lines(&d, 3);
    let (mut child, mut stdin, rx) = spawn_fed(&["decode", "-", "--jobs", "4"]);
    feed_line_by_line(&mut stdin, &rx, &lines, |_line, got| {
        assert!(got.starts_with("{\"t\": "), "{got:?}");
    });
    drop(stdin);
    assert!(child.wait().unwrap().success());
}
