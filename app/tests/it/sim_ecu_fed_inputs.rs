//! `srx-sim-ecu` fed the experiment fuzz target's inputs (issue #15, "Bad
//! input"): every experiment seed, cut short and with bytes flipped, as
//! `--experiment` (loaded and checked before the bus, here one that is not
//! there, is opened). Each run ends in one clear line, never a panic, an
//! abort, a signal or a run past its data limit.
//!
//! `SRX_FEED_CORPUS=fuzz/corpus cargo test -p srx-sim-ecu --test
//! fed_fuzz_inputs` feeds a fuzz run's whole corpus instead.

use srx_testkit::fed_inputs::{Feed, inputs};
use std::path::Path;

#[test]
fn experiment_inputs_end_in_one_clear_line() {
    let args = ["--experiment", "{}", "--bus", "socketcan:nosuch0"];
    let feed = Feed {
        bin: env!("CARGO_BIN_EXE_srx-sim-ecu"),
        args: &args,
        prefix: "srx-sim-ecu: ",
    };
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sim-ecu-fed-experiment");
    let (ok, refused) = feed.run(&dir, &inputs("experiment"));
    assert_eq!(ok, 0, "no bus: no run can succeed");
    eprintln!("experiment: {refused} refused with one line");
}
