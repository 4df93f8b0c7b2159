//! `srxcan convert LOG... DIR --to parquet`: a Parquet archive of one run
//! ([`srx_driver::archive`]): `DIR/frames.parquet` with every raw frame and
//! `DIR/<Message>.parquet` per DBC message, decoded. Several LOGs (the
//! rotated pieces of one capture) go into the one file set, in the order
//! given; several runs go into one DIR each.

use crate::error::{Error, Result};
use crate::{each_record, finish_log, load_db, open_log, progress::Progress};
use srx_driver::archive::{ArchiveStats, ArchiveWriter, FRAMES_FILE, prepare_dir};
use std::path::Path;

pub fn convert_parquet(dbc: &[String], logs: &[String], out: &str, lenient: bool, overwrite: bool) -> Result<()> {
    let db = load_db(dbc)?;
    let dir = Path::new(out);
    check_logs(logs, dir, lenient, overwrite)?;
    prepare_dir(dir, overwrite).map_err(|e| e.to_string())?;
    let mut w = ArchiveWriter::create(&db, dir).map_err(|e| e.to_string())?;
    let mut failed = None;
    for log in logs {
        let mut reader = match open_log(log, lenient) {
            Ok(r) => r,
            Err(e) => {
                failed = Some(e);
                break;
            }
        };
        let mut progress = Progress::new(&reader, "convert");
        let read = each_record(&mut reader, &mut progress, |rec| {
            w.add(rec.t, rec.iface, &rec.frame, rec.dir)
                .map_err(|e| Error::Failed(format!("{log}: {}: {e}", rec.place)))
        });
        progress.finish();
        if let Err(e) = read {
            failed = Some(e);
            break;
        }
        finish_log(&reader);
    }
    // Finish the files even after a bad input: what was read stays readable.
    let frames_before = w.stats().frames;
    let s = match (failed, w.finish()) {
        (None, Ok(s)) => s,
        (None, Err(e)) => return Err(Error::Failed(e.to_string())),
        (Some(e), Ok(_)) => {
            return Err(Error::Failed(format!(
                "{e} (the {frames_before} frames before it are in {out})"
            )));
        }
        // The first failure says what happened (a full disk, a bad line).
        (Some(e), Err(_)) => return Err(e),
    };
    srx_driver::cli::errln(&summary(out, &s));
    if dbc.is_empty() && s.frames > 0 && s.decoded == 0 {
        return Err(Error::Failed(format!(
            "none of the {} frames is a message of the built-in SRX-4CH protocol, so {out} has only {FRAMES_FILE}; pass --dbc FILE with this bus's DBC",
            s.frames
        )));
    }
    Ok(())
}

/// Refuses, before anything is written: a LOG that cannot be opened or is
/// not a log (its format is detected here), standard input named twice, and
/// with --overwrite a LOG inside DIR.
fn check_logs(logs: &[String], dir: &Path, lenient: bool, overwrite: bool) -> Result<()> {
    if logs.iter().filter(|l| *l == "-").count() > 1 {
        return Err("standard input (-) can be read only once; name it once".into());
    }
    let dir_real = std::fs::canonicalize(dir).ok();
    for log in logs.iter().filter(|l| *l != "-") {
        let path = Path::new(log);
        if path.is_dir() {
            return Err(Error::Failed(format!(
                "{log}: is a directory, not a log (the output directory goes last; nothing was written)"
            )));
        }
        let inside = path
            .canonicalize()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .is_some_and(|p| Some(p) == dir_real);
        if inside && overwrite {
            return Err(Error::Failed(format!(
                "{log}: the log is inside the output directory, which --overwrite clears; move it or choose another directory (nothing was written)"
            )));
        }
        // Opening reads the first bytes and detects the format: a missing
        // file or an unknown format stops here, with nothing written. A
        // named pipe is only checked to exist (its first bytes, once read,
        // would be gone).
        match std::fs::metadata(path) {
            Ok(m) if !m.is_file() => continue,
            _ => {}
        }
        open_log(log, lenient).map_err(|e| Error::Failed(format!("{e} (nothing was written)")))?;
    }
    Ok(())
}

fn summary(out: &str, s: &ArchiveStats) -> String {
    let files: Vec<String> = s.messages.iter().map(|(m, n)| format!("{m} {n}")).collect();
    format!(
        "srxcan: {out}: {} frames in {FRAMES_FILE}; {} decoded into {} message files ({}); {} unknown ids, {} wrong length, {} remote/error; {} row groups",
        s.frames,
        s.decoded,
        s.messages.len(),
        if files.is_empty() {
            "none".to_string()
        } else {
            files.join(", ")
        },
        s.unknown,
        s.wrong_length,
        s.not_data,
        s.row_groups
    )
}
