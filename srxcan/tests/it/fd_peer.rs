//! CAN FD through `srxcan`: the bus load of FD messages with a data
//! bitrate, and a DBC of FD messages as cantools writes it
//! (`dbc-tool/tests/data/fd_cantools.dbc`: `VFrameFormat`, `CANFD_BRS`,
//! 12..64-byte messages, one without BRS) cross-checked with cantools and
//! python-can both ways (`tests/peers/cantools_crosscheck.py`: our FD
//! frames decoded by cantools, with its lengths and python-can's DLCs;
//! python-can's FD candump log of cantools' frames decoded by us). The peer
//! half needs the project's `.venv`; without it it says so and passes
//! unless `SRX_REQUIRE_PEERS` is set.

use crate::support::{BIN, run, text};
use srx_testkit_io::peers;
use std::path::Path;

fn repo(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
        .to_str()
        .expect("a UTF-8 path")
        .to_owned()
}

/// The `load` column (percent) of the row of message `name`.
fn load_of(out: &str, name: &str) -> f64 {
    let row = out
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some(name))
        .unwrap_or_else(|| panic!("no row {name} in\n{out}"));
    let cols: Vec<&str> = row.split_whitespace().collect();
    cols[5].parse().unwrap_or_else(|e| panic!("{e}: {row}"))
}

fn total(out: &str) -> f64 {
    let l = out.lines().last().unwrap_or_default();
    l.trim_start_matches("total: ")
        .trim_end_matches(" %")
        .parse()
        .unwrap_or_else(|e| panic!("{e}: {l}"))
}

#[test]
fn busload_counts_the_data_phase_of_fd_messages_at_the_data_bitrate() {
    let dbc = repo("dbc-tool/tests/data/fd_cantools.dbc");
    // The DBC has no cycle times: a copy sends every message every 10 ms.
    let dir = std::env::temp_dir().join(format!("srxcan-fd-busload-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut text_dbc = std::fs::read_to_string(&dbc).unwrap();
    text_dbc.push_str("BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\nBA_DEF_DEF_ \"GenMsgCycleTime\" 10;\n");
    let with_cycles = dir.join("fd.dbc");
    std::fs::write(&with_cycles, text_dbc).unwrap();
    let f = with_cycles.to_str().unwrap();
    let nominal = run(&["busload", "--dbc", f, "--bitrate", "1000000"]);
    assert!(nominal.status.success(), "{}", text(&nominal.stderr));
    let fast = run(&[
        "busload",
        "--dbc",
        f,
        "--bitrate",
        "1000000",
        "--data-bitrate",
        "5000000",
    ]);
    assert!(fast.status.success(), "{}", text(&fast.stderr));
    let (n, d) = (text(&nominal.stdout), text(&fast.stdout));
    assert!(
        d.starts_with("bitrate: 1000000 bit/s, data bitrate: 5000000 bit/s"),
        "{d}"
    );
    // The extended 64-byte FD frame: 736 bits worst case (Linux's count),
    // 56 of them at the nominal rate with BRS; 100 frames/s.
    assert!((load_of(&n, "ExtFd64") - 7.36).abs() < 0.006, "{n}");
    assert!(d.contains("(FD, 680 bits at the data bitrate)"), "{d}");
    assert!(
        (load_of(&d, "ExtFd64") - (56.0 + 680.0 / 5.0) / 100.0).abs() < 0.006,
        "{d}"
    );
    // NoBrs has no bit rate switch and Classic is classic: both unchanged.
    for m in ["NoBrs", "Classic"] {
        assert_eq!(load_of(&n, m), load_of(&d, m), "{m}\n{n}\n{d}");
    }
    assert!(total(&d) < total(&n) / 2.0, "{n}\n{d}");
    // A data bitrate below the nominal one is one line and exit 1.
    let slow = run(&[
        "busload",
        "--dbc",
        f,
        "--bitrate",
        "1000000",
        "--data-bitrate",
        "500000",
    ]);
    assert_eq!(slow.status.code(), Some(1));
    assert!(
        text(&slow.stderr).contains("below the nominal bitrate"),
        "{}",
        text(&slow.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn fd_messages_cross_check_with_cantools_and_python_can_both_ways() {
    let Some(py) = peers::python() else { return };
    let o = std::process::Command::new(py)
        .arg(repo("tests/peers/cantools_crosscheck.py"))
        .args(["--srxcan", BIN, "--count", "500"])
        .arg(repo("dbc-tool/tests/data/fd_cantools.dbc"))
        .output()
        .expect("run the python peer");
    assert!(o.status.success(), "{}\n{}", text(&o.stdout), text(&o.stderr));
    assert!(text(&o.stdout).contains("agree"), "{}", text(&o.stdout));
}
