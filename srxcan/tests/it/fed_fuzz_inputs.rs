//! `srxcan` fed the fuzz targets' inputs (issue #15, "Bad input"): every log
//! and DBC seed, cut short and with bytes flipped, through `decode` (strict
//! and lenient), `stats` and `busload`; each run ends with exit 0 or one clear
//! line, never a panic, an abort, a signal or a run past its data limit.
//!
//! `SRX_FEED_CORPUS=fuzz/corpus cargo test -p srxcan --test it fed_fuzz_inputs`
//! feeds a fuzz run's whole corpus instead.

use crate::support::BIN;
use srx_testkit_io::fed_inputs::{Feed, inputs};
use std::path::{Path, PathBuf};

fn dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("srxcan-fed-{name}"))
}

/// Every reader's target through decode (strict, lenient) and stats.
fn feed_log_target(target: &str) {
    let inputs = inputs(target);
    for args in [&["decode", "{}"][..], &["decode", "--lenient", "{}"], &["stats", "{}"]] {
        let feed = Feed {
            bin: BIN,
            args,
            prefix: "srxcan: ",
        };
        let (ok, refused) = feed.run(&dir(target), &inputs);
        eprintln!("{target} {args:?}: {ok} read, {refused} refused with one line");
    }
}

#[test]
fn candump_inputs_end_in_one_clear_line() {
    feed_log_target("candump");
}

#[test]
fn mcap_inputs_end_in_one_clear_line() {
    feed_log_target("mcap");
}

#[test]
fn asc_inputs_end_in_one_clear_line() {
    feed_log_target("asc");
}

#[test]
fn trc_inputs_end_in_one_clear_line() {
    feed_log_target("trc");
}

#[test]
fn python_can_csv_inputs_end_in_one_clear_line() {
    feed_log_target("pycsv");
}

#[test]
fn blf_inputs_end_in_one_clear_line() {
    feed_log_target("blf");
}

#[test]
fn mf4_inputs_end_in_one_clear_line() {
    feed_log_target("mf4");
}

#[test]
fn inputs_of_every_log_format_end_in_one_clear_line() {
    feed_log_target("log_read");
}

#[test]
fn dbc_inputs_end_in_one_clear_line_in_busload_and_decode() {
    let inputs = inputs("dbc_load");
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds/candump/plain.log");
    let log = log.to_str().unwrap();
    for args in [
        &["busload", "--bitrate", "500000", "--dbc", "{}"][..],
        &["decode", "--dbc", "{}", log],
    ] {
        let feed = Feed {
            bin: BIN,
            args,
            prefix: "srxcan: ",
        };
        let (ok, refused) = feed.run(&dir("dbc_load"), &inputs);
        eprintln!("dbc_load {args:?}: {ok} read, {refused} refused with one line");
    }
}
