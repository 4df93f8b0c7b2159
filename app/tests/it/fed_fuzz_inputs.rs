//! `srx-controller` fed the fuzz targets' inputs (issue #15, "Bad input"):
//! every experiment seed, cut short and with bytes flipped, as `run
//! --experiment` (it loads and checks the file before it opens the bus, here
//! a bus that is not there), and every log seed as the log of `replay`. Each
//! run ends with exit 0 or one clear line, never a panic, an abort, a signal
//! or a run past its data limit.
//!
//! `SRX_FEED_CORPUS=fuzz/corpus cargo test -p srx-app --test
//! fed_fuzz_inputs` feeds a fuzz run's whole corpus instead.

use srx_testkit::fed_inputs::{Feed, inputs};
use std::path::{Path, PathBuf};

const BIN: &str = env!("CARGO_BIN_EXE_srx-controller");

fn dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("controller-fed-{name}"))
}

#[test]
fn experiment_inputs_end_in_one_clear_line() {
    let args = ["run", "--experiment", "{}", "--bus", "socketcan:nosuch0", "--dry-run"];
    let feed = Feed {
        bin: BIN,
        args: &args,
        prefix: "srx-controller: ",
    };
    let (ok, refused) = feed.run(&dir("experiment"), &inputs("experiment"));
    // No bus: a run cannot succeed, so every input ends refused.
    assert_eq!(ok, 0);
    eprintln!("experiment: {refused} refused with one line");
}

#[test]
fn log_inputs_of_every_format_end_in_one_clear_line_in_replay() {
    let experiment = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/visual-tracking.toml");
    let experiment = experiment.to_str().unwrap();
    let args = ["replay", "{}", "--experiment", experiment];
    let feed = Feed {
        bin: BIN,
        args: &args,
        prefix: "srx-controller: ",
    };
    let (ok, refused) = feed.run(&dir("log_read"), &inputs("log_read"));
    eprintln!("log_read: {ok} replayed, {refused} refused with one line");
}
