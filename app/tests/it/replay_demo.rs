//! Replaying the demo's own recordings: the controller reproduces its torques
//! exactly from `bus.log`, from `run.mcap` and from `bus.log` converted to
//! Vector BLF (deviation 0, and the replayed
//! run's `bus.log` is the recorded one byte for byte), a faulted run replays
//! up to its fault, and a changed gain is caught by `srx-controller replay`
//! with a non-zero exit.

use crate::support::{edited, shipped, shortened};
use srx_app::demo::{self, BuiltinExperiment, Progress, Summary};
use srx_app::replay::{self, ReplayOptions, ReplayReport};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use tempfile::TempDir;

/// A fresh scratch folder under the target's temp dir, removed when dropped.
fn scratch(tag: &str) -> TempDir {
    tempfile::Builder::new()
        .prefix(&format!("replay-demo-{tag}-"))
        .tempdir_in(env!("CARGO_TARGET_TMPDIR"))
        .unwrap()
}

/// Run the demo of `exp` into `dir/run` and write its experiment file to
/// `dir/exp.toml`.
fn record(exp: &BuiltinExperiment, dir: &Path) -> (Summary, PathBuf) {
    let summary = demo::run_experiment(exp, &dir.join("run"), 1, Arc::new(Progress::default())).unwrap();
    let file = dir.join("exp.toml");
    std::fs::write(&file, exp.text).unwrap();
    (summary, file)
}

fn replay_into(log: PathBuf, exp: &Path, out: Option<PathBuf>) -> ReplayReport {
    let opts = ReplayOptions {
        out,
        ..ReplayOptions::new(log, exp)
    };
    replay::replay(&opts).unwrap()
}

/// Writes the log `from` as the BLF file `to`, as `srxcan convert` does.
fn to_blf(from: &Path, to: &Path) {
    use srx_driver::log::blf::BlfWriter;
    use srx_driver::log::read::LogReader;
    let mut r = LogReader::open_file(from, false).unwrap();
    let mut w = BlfWriter::new(std::io::BufWriter::new(std::fs::File::create(to).unwrap())).unwrap();
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap();
        w.write(rec.t, rec.iface, &rec.frame, rec.dir).unwrap();
    }
    w.finish().unwrap();
}

/// Cycles, outcome and the analysis agree; wall time and paths differ.
fn same_summary(a: &Summary, b: &Summary) {
    assert_eq!(a.cycles, b.cycles);
    assert_eq!(a.outcome, b.outcome);
    assert_eq!(a.max_torque_nm, b.max_torque_nm);
    assert_eq!(a.final_error, b.final_error);
    assert_eq!(a.region_entry_time_s, b.region_entry_time_s);
    assert_eq!(a.lyapunov_max_rise, b.lyapunov_max_rise);
    assert_eq!(a.e2e_errors, b.e2e_errors);
}

fn exact_replay(name: &str, duration_s: f64) {
    let tmp = scratch(name);
    let exp = shortened(shipped(name), duration_s);
    let (summary, file) = record(&exp, tmp.path());
    let recorded = std::fs::read_to_string(tmp.path().join("run/bus.log")).unwrap();
    to_blf(&tmp.path().join("run/bus.log"), &tmp.path().join("run/bus.blf"));
    // BLF channel 1 (mem0's) reads back as can0.
    for (log, iface) in [("bus.log", "mem0"), ("run.mcap", "mcap"), ("bus.blf", "can0")] {
        let out = tmp.path().join(format!("replay-{log}"));
        let r = replay_into(tmp.path().join("run").join(log), &file, Some(out.clone()));
        assert!(r.passed(), "{log}: {r}");
        assert_eq!(r.comparison.max_deviation_nm(), 0.0, "{log}: {r}");
        assert_eq!(r.comparison.joints[0].cycle, None);
        assert_eq!(r.comparison.enable_mismatches, 0);
        // Every cycle the demo ran was compared (the TorqueCmd of each).
        assert_eq!(r.cycles_logged, summary.cycles, "{log}: {r}");
        assert_eq!(r.comparison.cycles_compared, summary.cycles, "{log}: {r}");
        assert_eq!(r.cycles_not_replayed, 0);
        // The replay saw the frames the demo saw and sent what it sent.
        let replayed = std::fs::read_to_string(out.join("bus.log")).unwrap();
        assert!(
            replayed == recorded.replace(" mem0 ", &format!(" {iface} ")),
            "{log}: the replayed bus.log differs from the recording"
        );
        same_summary(r.summary.as_ref().unwrap(), &summary);
        // Its run.mcap has the run's states and scene at the run's own
        // wall-clock times (the log's first Sync + k T), the same JSON.
        let topics = |p: &Path| {
            let mut t = srx_testkit::foxglove::read_checked(p);
            t.retain(|k, _| k == "/controller/state" || k == "/tf" || k.starts_with("/scene/") || k == "/log");
            t
        };
        let (a, b) = (topics(&tmp.path().join("run/run.mcap")), topics(&out.join("run.mcap")));
        assert_eq!(a.len(), 8, "{:?}", a.keys());
        assert!(
            a == b,
            "{log}: the replayed run.mcap's states and scene differ from the run's"
        );
        for f in ["summary.json", "replay.json"] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        assert!(
            std::fs::read_dir(&out)
                .unwrap()
                .filter_map(|e| e.ok())
                .any(|e| e.file_name().to_string_lossy().ends_with(".png")),
            "no figure written"
        );
    }
}

#[test]
fn the_visual_tracking_demo_replays_exactly_from_both_logs() {
    exact_replay("visual-tracking", 6.0);
}

#[test]
fn the_setpoint_demo_replays_exactly_from_both_logs() {
    exact_replay("setpoint", 6.0);
}

#[test]
fn a_faulted_run_replays_up_to_its_fault() {
    let tmp = scratch("fault");
    // A torque limit the law exceeds soon after it is enabled.
    let exp = edited(shipped("visual-tracking"), 6.0, |t| {
        let c = t["controller"].as_table_mut().unwrap();
        let s = c.entry("safety").or_insert(toml::Value::Table(toml::Table::new()));
        let tm = toml::Value::Array(vec![toml::Value::Float(0.05), toml::Value::Float(0.05)]);
        s.as_table_mut().unwrap().insert("torque_max_nm".into(), tm);
    });
    let (summary, file) = record(&exp, tmp.path());
    assert!(summary.outcome.starts_with("fault"), "{}", summary.outcome);
    for log in ["bus.log", "run.mcap"] {
        let r = replay_into(tmp.path().join("run").join(log), &file, None);
        assert!(r.passed(), "{log}: {r}");
        assert_eq!(r.outcome, summary.outcome);
        assert_eq!(r.comparison.cycles_compared, summary.cycles);
        assert_eq!(r.comparison.max_deviation_nm(), 0.0);
    }
}

/// Runs `srx-controller replay LOG --experiment EXP`; returns its exit code,
/// stdout and stderr.
fn replay_bin(log: &Path, exp: &Path) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_srx-controller"))
        .arg("replay")
        .arg(log)
        .arg("--experiment")
        .arg(exp)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_changed_gain_is_a_deviation_and_the_binary_exits_non_zero() {
    let tmp = scratch("gain");
    let exp = shortened(shipped("visual-tracking"), 4.0);
    let (_, file) = record(&exp, tmp.path());
    let log = tmp.path().join("run/bus.log");

    let (code, stdout, stderr) = replay_bin(&log, &file);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    assert!(
        stdout.contains("joint 1: max |tau_replayed - tau_logged| = 0 N m"),
        "{stdout}"
    );
    assert!(stdout.contains("result: OK"), "{stdout}");

    // K_s doubled: the law's torque changes wherever s is not zero.
    let changed = edited(shipped("visual-tracking"), 4.0, |t| {
        let law = t["controller"]["law"].as_table_mut().unwrap();
        let k_s: Vec<toml::Value> = law["k_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| toml::Value::Float(2.0 * v.as_float().unwrap_or(v.as_integer().unwrap_or(1) as f64)))
            .collect();
        law.insert("k_s".into(), toml::Value::Array(k_s));
    });
    let changed_file = tmp.path().join("changed.toml");
    std::fs::write(&changed_file, changed.text).unwrap();
    let (code, stdout, stderr) = replay_bin(&log, &changed_file);
    assert_eq!(code, Some(4), "{stdout}{stderr}");
    assert!(stdout.contains("result: FAILED"), "{stdout}");
    assert!(stdout.contains("deviate by more than 0.02 N m"), "{stdout}");
    // The per-joint line names the cycle of the largest deviation.
    assert!(stdout.contains(" at cycle "), "{stdout}");

    // The same through the library: the deviation is several raw steps
    // (0.02 N m each) before the replayed run's echo check stops it.
    let r = replay_into(log, &changed_file, None);
    assert!(!r.passed());
    assert!(r.comparison.max_deviation_nm() > 2.0 * replay::TAU_STEP_NM, "{r}");
}

/// A log source that stalls on every read, longer than the loop's lockstep
/// collect timeout.
struct Slow {
    data: std::io::Cursor<Vec<u8>>,
}

impl std::io::Read for Slow {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        std::thread::sleep(std::time::Duration::from_millis(250));
        let n = buf.len().min(16 * 1024);
        self.data.read(&mut buf[..n])
    }
}

#[test]
fn a_slow_log_source_does_not_change_what_the_loop_sees() {
    use srx_app::replay::ReplayBus;
    use srx_controller::config::ControllerConfig;
    use srx_controller::cycle::{self, ClockMode, NullSink};
    use srx_controller::paper_law::PaperLaw;
    use srx_driver::log::read::LogReader;
    use std::sync::atomic::AtomicBool;

    let tmp = scratch("slow");
    let exp = shortened(shipped("visual-tracking"), 1.5);
    let (summary, file) = record(&exp, tmp.path());
    let bytes = std::fs::read(tmp.path().join("run/bus.log")).unwrap();
    let src = LogReader::from_reader(
        "slow.log",
        Box::new(Slow {
            data: std::io::Cursor::new(bytes),
        }),
        false,
        None,
    )
    .unwrap();
    let cfg = ControllerConfig::load(&file).unwrap();
    // The experiment's own lockstep timeout (shorter than one stalled read):
    // the bus reads the log only between the loop's TorqueCmd and its next
    // cycle, never while the loop collects.
    let mut loop_cfg = cfg.loop_config(ClockMode::Lockstep, false);
    loop_cfg.confirmed = true; // as `srx-controller replay` does
    assert!(loop_cfg.lockstep_timeout < std::time::Duration::from_millis(250));
    let stop = Arc::new(AtomicBool::new(false));
    let mut bus = ReplayBus::new(src, replay::DEFAULT_TOLERANCE_NM, stop.clone()).unwrap();
    let mut law = PaperLaw::new(cfg.law().unwrap());
    let r = cycle::run(&mut bus, &mut law, &mut NullSink, cfg.safety_limits(), &loop_cfg, &stop);
    let b = bus.finish().unwrap();
    assert_eq!(r.stats.missed, 0, "a cycle lost sensor frames to the stalls");
    assert_eq!(b.comparison.cycles_compared, summary.cycles);
    assert_eq!(b.comparison.max_deviation_nm(), 0.0);
    assert_eq!(b.comparison.enable_mismatches, 0);
}

/// A capture in Vector ASC (here: the recording converted by our ASC
/// writer, as a CANoe user would bring it) replays as exactly as the
/// candump log it came from.
#[test]
fn a_recording_in_vector_asc_replays_exactly() {
    use srx_driver::log::asc::AscWriter;
    use srx_driver::log::candump::CandumpReader;
    let tmp = scratch("asc");
    let exp = shortened(shipped("setpoint"), 1.0);
    let (summary, file) = record(&exp, tmp.path());
    let recorded = std::fs::read(tmp.path().join("run/bus.log")).unwrap();
    let mut r = CandumpReader::new(&recorded[..]);
    let mut w = AscWriter::new(Vec::new());
    while let Some(rec) = r.next_record() {
        let rec = rec.unwrap();
        w.write(rec.t, rec.iface, &rec.frame, None).unwrap();
    }
    let asc = tmp.path().join("capture.asc");
    std::fs::write(&asc, w.finish().unwrap()).unwrap();
    let rep = replay_into(asc, &file, Some(tmp.path().join("replay-asc")));
    assert!(rep.passed(), "{rep}");
    assert_eq!(rep.comparison.max_deviation_nm(), 0.0, "{rep}");
    assert_eq!(rep.comparison.cycles_compared, summary.cycles, "{rep}");
    assert_eq!(rep.cycles_not_replayed, 0);
    same_summary(rep.summary.as_ref().unwrap(), &summary);
}

#[test]
fn a_log_replayed_with_another_experiments_file_is_said_not_to_match_it() {
    let dir = scratch("wrong-file");
    let (_, _) = record(&shortened(shipped("setpoint"), 1.0), dir.path());
    let other = dir.path().join("other.toml");
    std::fs::write(&other, shipped("visual-tracking").text).unwrap();
    let r = replay_into(dir.path().join("run/bus.log"), &other, None);
    assert!(!r.passed());
    let text = r.to_string();
    assert!(
        text.contains("does not look like the experiment file this log was recorded with")
            && text.contains("replay with the recorded run's own file"),
        "{text}"
    );
    // Its own file replays it exactly, with no such line.
    let own = replay_into(dir.path().join("run/bus.log"), &dir.path().join("exp.toml"), None);
    assert!(own.passed() && !own.to_string().contains("does not look like"), "{own}");
}
