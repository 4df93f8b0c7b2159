//! Replaying damaged logs: every error names the line (candump) or the MCAP
//! offset and what was wrong, `lenient` skips and counts, a log without Sync
//! frames is refused clearly, and no input makes the replay panic.

use crate::support::{shipped, shortened};
use proptest::prelude::*;
use srx_app::demo::{self, Progress};
use srx_app::replay::{self, BadControllerFrame, ReplayError, ReplayOptions, ReplayReport};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::CandumpReader;
use srx_driver::log::mcap::{McapWriter, McapWriterOptions};
use srx_driver::messages::{DecodeError, TorqueCmd};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, OnceLock};

/// A demo recording shared by the tests of this file (kept for the process).
struct Recording {
    dir: PathBuf,
    exp: PathBuf,
    cycles: u64,
}

/// The visual-tracking demo, 3 s (1500 cycles; three MCAP chunks of 1 s).
fn recording() -> &'static Recording {
    static R: OnceLock<Recording> = OnceLock::new();
    R.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("replay-bad-input");
        let _ = std::fs::remove_dir_all(&dir);
        let exp = shortened(shipped("visual-tracking"), 3.0);
        let s = demo::run_experiment(&exp, &dir.join("run"), 1, Arc::new(Progress::default())).unwrap();
        let file = dir.join("exp.toml");
        std::fs::write(&file, exp.text).unwrap();
        Recording {
            dir,
            exp: file,
            cycles: s.cycles,
        }
    })
}

fn bus_log() -> String {
    std::fs::read_to_string(recording().dir.join("run/bus.log")).unwrap()
}

/// Write `bytes` to a file of this test called `name`.
fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = recording().dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn run(log: &Path, lenient: bool) -> Result<ReplayReport, ReplayError> {
    let opts = ReplayOptions {
        lenient,
        ..ReplayOptions::new(log, &recording().exp)
    };
    replay::replay(&opts)
}

#[test]
fn a_garbled_line_is_named_and_lenient_mode_skips_it() {
    let text = bus_log();
    let mut lines: Vec<&str> = text.lines().collect();
    // A JointState line in the middle of the run.
    let i = (500..lines.len()).find(|&i| lines[i].contains(" 080#")).unwrap();
    lines[i] = "(0000000001.000000) mem0 08#nonsense";
    let line = format!("line {}", i + 1);
    let p = write("garbled.log", (lines.join("\n") + "\n").as_bytes());
    let e = run(&p, false).unwrap_err().to_string();
    assert!(e.contains("garbled.log") && e.contains(&line), "{e}");
    assert!(e.contains("--lenient"), "{e}");
    let r = run(&p, true).unwrap();
    assert_eq!(r.skipped, 1, "{r}");
    assert!(r.last_skipped.as_deref().unwrap_or("").contains(&line), "{r}");
    // Every cycle still replayed and compared (the skipped frame may change a torque).
    assert_eq!(r.cycles_logged, recording().cycles);
    assert_eq!(r.comparison.cycles_compared, recording().cycles);
}

#[test]
fn a_torque_cmd_that_does_not_decode_is_named_and_lenient_mode_skips_it() {
    let text = bus_log();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    // A TorqueCmd in the middle of the run, cut to 4 of its 8 data bytes (7
    // would be protocol 2.0's TorqueCmd, refused as such).
    let id = format!(" {:03X}#", TorqueCmd::ID);
    let i = (500..lines.len()).find(|&i| lines[i].contains(&id)).unwrap();
    let short = lines[i].len() - 8;
    lines[i].truncate(short);
    let line = format!("line {}", i + 1);
    let p = write("short-torque-cmd.log", (lines.join("\n") + "\n").as_bytes());
    let e = run(&p, false).unwrap_err();
    assert!(
        matches!(
            e,
            ReplayError::BadFrame {
                what: BadControllerFrame::TorqueCmd(DecodeError::WrongLength { .. }),
                ..
            }
        ),
        "{e:?}"
    );
    let e = e.to_string();
    assert!(e.contains("short-torque-cmd.log") && e.contains(&line), "{e}");
    assert!(
        e.contains("TorqueCmd does not decode") && e.contains("--lenient"),
        "{e}"
    );
    let r = run(&p, true).unwrap();
    assert_eq!(r.skipped, 1, "{r}");
    let skipped = r.last_skipped.as_deref().unwrap_or("");
    assert!(
        skipped.contains(&line) && skipped.contains("TorqueCmd does not decode"),
        "{r}"
    );
}

#[test]
fn a_candump_log_cut_in_the_middle_of_a_line() {
    let text = bus_log();
    let cut = text.len() / 2 + 7;
    let p = write("cut.log", &text.as_bytes()[..cut]);
    let last_line = text[..cut].lines().count();
    let strict = run(&p, false);
    let lenient = run(&p, true);
    match strict {
        // The torn last line does not parse: the error names it.
        Err(e) => {
            let e = e.to_string();
            assert!(e.contains(&format!("line {last_line}")), "{e}");
            let r = lenient.unwrap();
            assert_eq!(r.skipped, 1, "{r}");
            assert!(r.comparison.cycles_compared > 0 && r.comparison.cycles_compared < recording().cycles);
        }
        // The torn line still parsed as a shorter frame: a deviation or a cut-off, never a panic.
        Ok(r) => assert!(r.comparison.cycles_compared > 0, "{r}"),
    }
}

#[test]
fn a_truncated_mcap_names_the_offset_and_lenient_mode_reads_the_complete_chunks() {
    let bytes = std::fs::read(recording().dir.join("run/run.mcap")).unwrap();
    let p = write("cut.mcap", &bytes[..bytes.len() * 2 / 3]);
    let e = run(&p, false).unwrap_err().to_string();
    assert!(
        e.contains("cut.mcap") && e.contains("ends early") && e.contains("offset"),
        "{e}"
    );
    let r = run(&p, true).unwrap();
    assert!(r.truncated_at.is_some(), "{r}");
    let n = r.comparison.cycles_compared;
    assert!(n > 0 && n < recording().cycles, "{r}");
    // What was read replays exactly; a cycle cut before its TorqueCmd is not compared.
    assert_eq!(r.comparison.max_deviation_nm(), 0.0, "{r}");
    assert!(r.passed(), "{r}");
}

/// The demo's frames as an MCAP without directions (as `srxcan convert`
/// writes it), with one `/can/raw` message that is not a frame.
fn converted_mcap(bad_at: Option<usize>) -> PathBuf {
    let name = if bad_at.is_some() { "bad.mcap" } else { "converted.mcap" };
    let p = recording().dir.join(name);
    let mut w = McapWriter::create(&p, McapWriterOptions::default()).unwrap();
    let ch = w.can_channel().unwrap();
    let text = bus_log();
    let mut r = CandumpReader::new(text.as_bytes());
    let mut i = 0;
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap();
        if Some(i) == bad_at {
            w.write_json(ch, rec.t, br#"{"id":"not a number","extended":false}"#)
                .unwrap();
        }
        let f: Frame = rec.frame;
        let t: Timestamp = rec.t;
        w.write_frame(t, &f, None).unwrap();
        i += 1;
    }
    w.finish().unwrap();
    p
}

#[test]
fn an_mcap_without_directions_replays_by_message_id() {
    let r = run(&converted_mcap(None), false).unwrap();
    assert!(r.passed(), "{r}");
    assert_eq!(r.comparison.cycles_compared, recording().cycles);
    assert_eq!(r.comparison.max_deviation_nm(), 0.0);
}

#[test]
fn a_bad_mcap_message_is_named_and_lenient_mode_skips_it() {
    let p = converted_mcap(Some(300));
    let e = run(&p, false).unwrap_err().to_string();
    assert!(
        e.contains("bad.mcap") && e.contains("offset") && e.contains("/can/raw message"),
        "{e}"
    );
    let r = run(&p, true).unwrap();
    assert_eq!(r.skipped, 1, "{r}");
    assert!(r.passed(), "{r}");
}

#[test]
fn a_log_without_sync_frames_is_refused_clearly() {
    let text: String = bus_log()
        .lines()
        .filter(|l| !l.contains(" 020#"))
        .map(|l| format!("{l}\n"))
        .collect();
    let p = write("nosync.log", text.as_bytes());
    let e = run(&p, false).unwrap_err();
    assert!(matches!(e, ReplayError::NoSync { .. }), "{e}");
    let e = e.to_string();
    assert!(e.contains("nosync.log") && e.contains("no Sync frame"), "{e}");
    let e = run(&write("empty.log", b""), false).unwrap_err().to_string();
    assert!(e.contains("no CAN frames"), "{e}");
}

#[test]
fn a_log_starting_mid_run_is_refused() {
    let text: String = bus_log().lines().skip(1000).map(|l| format!("{l}\n")).collect();
    let e = run(&write("midrun.log", text.as_bytes()), false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not 0") && e.contains("middle of a run"), "{e}");
}

/// Runs `srx-controller replay LOG --experiment EXP EXTRA...` on the
/// recording's experiment and returns what it did.
fn replay_bin(log: impl AsRef<std::ffi::OsStr>, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_srx-controller"))
        .arg("replay")
        .arg(log)
        .arg("--experiment")
        .arg(&recording().exp)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn the_binary_gives_one_line_and_exit_1_on_bad_input() {
    let missing = recording().dir.join("does-not-exist.log");
    let out = replay_bin(&missing, &[]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err.lines().last().unwrap_or("");
    assert!(
        line.starts_with("srx-controller: error:") && line.contains("does-not-exist.log"),
        "{err}"
    );

    let nosync = write("nosync-bin.log", b"(0.000000) can0 300#0100000000000000\n");
    let out = replay_bin(&nosync, &[]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no Sync frame"));

    let out = replay_bin(recording().dir.join("run/bus.log"), &["--tolerance=-1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--tolerance"));
}

#[test]
fn an_output_folder_that_would_overwrite_the_log_is_refused() {
    let run_dir = recording().dir.join("run");
    let before = std::fs::read(run_dir.join("bus.log")).unwrap();
    for log in ["bus.log", "run.mcap"] {
        let opts = ReplayOptions {
            out: Some(run_dir.clone()),
            ..ReplayOptions::new(run_dir.join(log), &recording().exp)
        };
        let e = replay::replay(&opts).unwrap_err().to_string();
        assert!(e.contains("--out") && e.contains("overwrite"), "{e}");
    }
    assert_eq!(std::fs::read(run_dir.join("bus.log")).unwrap(), before);
}

/// The first 80 cycles of the recording as candump text, and the whole
/// recording's MCAP (the recorder's, with every channel).
fn short_logs() -> &'static (Vec<u8>, Vec<u8>) {
    static S: OnceLock<(Vec<u8>, Vec<u8>)> = OnceLock::new();
    S.get_or_init(|| {
        let text = bus_log();
        let n = text
            .lines()
            .position(|l| l.contains(" 020#50000000"))
            .unwrap_or(text.lines().count());
        let short: String = text.lines().take(n).map(|l| format!("{l}\n")).collect();
        let mcap = std::fs::read(recording().dir.join("run/run.mcap")).unwrap();
        (short.into_bytes(), mcap)
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Any edit of a candump log: an error or a report, never a panic.
    #[test]
    fn damaged_candump_logs_never_panic(
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        cut in any::<prop::sample::Index>(),
        lenient in any::<bool>(),
    ) {
        let mut b = short_logs().0.clone();
        for (i, v) in &edits {
            let i = i.index(b.len());
            b[i] = *v;
        }
        b.truncate(cut.index(b.len() + 1).max(1));
        let p = write(&format!("fuzz-{}.log", std::thread::current().name().unwrap_or("t").replace("::", "-")), &b);
        let _ = run(&p, lenient);
    }

    /// An MCAP recording cut anywhere: an error naming the offset, or (lenient)
    /// a report of the complete chunks; never a panic.
    #[test]
    fn cut_mcap_files_never_panic(cut in any::<prop::sample::Index>(), lenient in any::<bool>()) {
        let b = &short_logs().1;
        let b = &b[..cut.index(b.len() + 1).max(1)];
        let p = write(&format!("fuzz-cut-{}.mcap", std::thread::current().name().unwrap_or("t").replace("::", "-")), b);
        check_mcap_result(run(&p, lenient))?;
    }
}

fn check_mcap_result(r: Result<ReplayReport, ReplayError>) -> Result<(), TestCaseError> {
    if let Err(ReplayError::Log { source, .. }) = r {
        // A read error names the place.
        let e = source.to_string();
        prop_assert!(e.contains("offset") || e.contains("MCAP"), "{}", e);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Any byte of an MCAP recording changed: an error or a report, never a
    /// panic, and never an abort (the replay runs in this process).
    #[test]
    fn damaged_mcap_files_never_panic(
        edit in any::<prop::sample::Index>(),
        value in any::<u8>(),
        lenient in any::<bool>(),
    ) {
        let mut b = short_logs().1.clone();
        let i = edit.index(b.len());
        b[i] = value;
        let p = write(&format!("fuzz-edit-{}.mcap", std::thread::current().name().unwrap_or("t").replace("::", "-")), &b);
        check_mcap_result(run(&p, lenient))?;
    }
}

#[test]
fn a_log_of_protocol_1_0_is_refused_as_such() {
    // Sync(0), an old 2-byte ControllerCmd Enable, then an old EcuStatus.
    let old_cmd = write(
        "old-cmd.log",
        b"(0.000000) can0 020#00000000\n(0.000100) can0 010#0100\n(0.000200) can0 300#0100000000000000\n",
    );
    let opts = ReplayOptions::new(&old_cmd, &recording().exp);
    let e = replay::replay(&opts).unwrap_err();
    assert!(matches!(e, ReplayError::OldProtocol { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("recorded with protocol 1.0") && msg.contains("line 2"),
        "{msg}"
    );
    // A dry run's log has no ControllerCmd: its first EcuStatus gives it away.
    let old_status = write(
        "old-status.log",
        b"(0.000000) can0 020#00000000\n(0.000200) can0 300#0100000000000000\n",
    );
    let e = replay::replay(&ReplayOptions::new(&old_status, &recording().exp)).unwrap_err();
    assert!(e.to_string().contains("recorded with protocol 1.0"), "{e}");
    // The binary: one line, exit 1.
    let out = replay_bin(&old_cmd, &[]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("recorded with protocol 1.0"));
}

#[test]
fn a_log_of_protocol_2_0_is_refused_as_such() {
    // Sync(0), a 2.0 JointState (7 bytes), a 2.0 TorqueCmd (7 bytes, no MAC).
    let old_state = write(
        "old-2-0-state.log",
        b"(0.000000) can0 020#00000000\n(0.000100) can0 080#00000000000000\n(0.000200) can0 044#00000000000000\n",
    );
    let e = replay::replay(&ReplayOptions::new(&old_state, &recording().exp)).unwrap_err();
    assert!(matches!(e, ReplayError::OldProtocol { version: "2.0", .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("recorded with protocol 2.0") && msg.contains("JointState") && msg.contains("line 2"),
        "{msg}"
    );
    // A capture of the controller's side only: its TorqueCmd gives it away.
    let old_cmd = write(
        "old-2-0-cmd.log",
        b"(0.000000) can0 020#00000000\n(0.000200) can0 044#00000000000000\n",
    );
    let e = replay::replay(&ReplayOptions::new(&old_cmd, &recording().exp)).unwrap_err();
    assert!(e.to_string().contains("TorqueCmd has 7 data bytes"), "{e}");
    // 2.0's TorqueEcho frame.
    let echo = write(
        "old-2-0-echo.log",
        b"(0.000000) can0 020#00000000\n(0.000100) can0 082#00000000000000\n",
    );
    let e = replay::replay(&ReplayOptions::new(&echo, &recording().exp)).unwrap_err();
    assert!(e.to_string().contains("TorqueEcho"), "{e}");
    // The binary: one line naming the version, exit 1.
    let out = replay_bin(&old_state, &[]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("recorded with protocol 2.0") && stderr.lines().count() == 1,
        "{stderr}"
    );
}
