//! `srxcan convert LOG OUT.log|OUT.asc`: a log of any format read by the
//! one log reader, written as a candump -L log or a Vector ASC log.

use crate::error::{Error, Result};
use crate::{each_record, finish_log, open_log, progress::Progress};
use srx_driver::log::asc::AscWriter;
use srx_driver::log::candump::CandumpWriter;
use std::io::{BufWriter, Write};

/// The output formats `srxcan convert` writes, by extension, for errors and help.
pub const OUTPUTS: &str =
    ".mcap (MCAP with raw and decoded channels), .log (candump -L), .asc (Vector ASC), .blf (Vector BLF)";

/// The text output format named by `out`'s extension, if it is one.
pub fn text_output(out: &str) -> Option<&'static str> {
    let ext = std::path::Path::new(out).extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "log" => Some("log"),
        "asc" => Some("asc"),
        _ => None,
    }
}

pub fn convert_text(log: &str, out: &str, kind: &str, lenient: bool) -> Result<()> {
    let mut reader = open_log(log, lenient)?;
    let file =
        std::fs::File::create(out).map_err(|e| Error::Failed(format!("{out}: cannot create the output: {e}")))?;
    let sink = BufWriter::with_capacity(1 << 20, file);
    let mut progress = Progress::new(&reader, "convert");
    let mut n = 0u64;
    let (read, written) = if kind == "asc" {
        let mut w = AscWriter::new(sink);
        let read = each_record(&mut reader, &mut progress, |rec| {
            n += 1;
            w.write(rec.t, rec.iface, &rec.frame, rec.dir)
                .map_err(|e| Error::Failed(format!("{out}: {e} ({} of {log})", rec.place)))
        });
        let done = w
            .finish()
            .map_err(|e| e.to_string())
            .and_then(|mut b| b.flush().map_err(|e| e.to_string()));
        (read, done.map_err(|e| Error::Failed(format!("{out}: {e}"))))
    } else {
        let mut w = CandumpWriter::new(sink);
        let read = each_record(&mut reader, &mut progress, |rec| {
            n += 1;
            w.write(rec.t, rec.iface, &rec.frame)
                .map_err(|e| Error::Failed(format!("{out}: {e} ({} of {log})", rec.place)))
        });
        let done = w
            .into_inner()
            .map_err(|e| e.to_string())
            .and_then(|mut b| b.flush().map_err(|e| e.to_string()));
        (read, done.map_err(|e| Error::Failed(format!("{out}: {e}"))))
    };
    progress.finish();
    // Finish the file even after a bad input line: what was read stays readable.
    written?;
    if let Err(e) = read {
        return Err(Error::Failed(format!("{e} (the frames before it are in {out})")));
    }
    finish_log(&reader);
    srx_driver::cli::errln(&format!("srxcan: {out}: {n} frames ({kind})"));
    Ok(())
}
