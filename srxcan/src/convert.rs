//! `srxcan convert LOG OUT.mcap`: raw and decoded channels for Foxglove;
//! `srxcan convert LOG OUT.blf`: a Vector BLF file of the frames
//! (`OUT.log` and `OUT.asc` are written by [`crate::convert_text`], a
//! Parquet archive directory with `--to parquet` by [`crate::convert_parquet`]).

use crate::error::{Error, Result};
use crate::{each_record, finish_log, load_db, open_log, progress::Progress};
use srx_driver::convert::Converter;
use srx_driver::log::mcap::{McapWriter, McapWriterOptions};

/// `srxcan convert LOG OUT` without `--to`: one log to one file, by OUT's extension.
pub fn convert_plain(dbc: &[String], logs: &[String], out: &str, lenient: bool, overwrite: bool) -> Result<()> {
    let parquet_name = out.to_ascii_lowercase().ends_with(".parquet");
    if parquet_name {
        return Err(Error::Failed(format!(
            "{out}: Parquet output is a directory (one file per message): srxcan convert LOG... DIR --to parquet"
        )));
    }
    match logs {
        [log] => convert_cmd(dbc, log, out, lenient, overwrite),
        _ => Err(Error::Failed(format!(
            "{} logs given: srxcan convert writes one log to {out}; several logs go into one Parquet archive with --to parquet",
            logs.len()
        ))),
    }
}

fn convert_cmd(dbc: &[String], log: &str, out: &str, lenient: bool, overwrite: bool) -> Result<()> {
    let db = load_db(dbc)?;
    // By device and inode: a hard link or symlink to the log, or the log
    // fed on standard input (`- x.log < x.log`), is the log too.
    let out_path = std::path::Path::new(out);
    let same = if log == "-" {
        srx_driver::cli::stdin_is(out_path)
    } else {
        srx_driver::cli::same_file(std::path::Path::new(log), out_path)
    };
    if same {
        return Err(Error::Failed(format!(
            "{out}: the output is the input log{}; choose another output file (nothing was written)",
            if log == "-" { " (on standard input)" } else { "" }
        )));
    }
    if dbc
        .iter()
        .any(|d| srx_driver::cli::same_file(std::path::Path::new(d), out_path))
    {
        return Err(Error::Failed(format!(
            "{out}: the output is the --dbc file; choose another output file (nothing was written)"
        )));
    }
    // A file that exists is refused, as `record` refuses it: a capture is
    // not replaced by a typo. A device (/dev/null, /dev/full) is written to.
    if !overwrite && std::fs::metadata(out_path).is_ok_and(|m| m.is_file()) {
        return Err(Error::Failed(format!(
            "{out}: exists; choose another name or pass --overwrite (or --force) to replace it (nothing was written)"
        )));
    }
    if out.to_ascii_lowercase().ends_with(".blf") {
        return convert_blf(log, out, lenient);
    }
    if let Some(kind) = crate::convert_text::text_output(out) {
        return crate::convert_text::convert_text(log, out, kind, lenient);
    }
    if !srx_driver::log::read::named_mcap(std::path::Path::new(out)) {
        return Err(Error::Failed(format!(
            "{out}: cannot tell the output format from the name; srxcan convert writes {}",
            crate::convert_text::OUTPUTS
        )));
    }
    let mut reader = open_log(log, lenient)?;
    let writer = McapWriter::create(out, McapWriterOptions::default()).map_err(|e| e.to_string())?;
    let mut conv = Converter::new(&db, writer);
    let mut progress = Progress::new(&reader, "convert");
    let read = each_record(&mut reader, &mut progress, |rec| {
        conv.add(rec.t, rec.iface, &rec.frame)
            .map_err(|e| Error::Failed(format!("{out}: {e}")))
    });
    progress.finish();
    // Finish the file even after a bad input line: what was read stays readable.
    let (mcap, s) = match (read, conv.finish()) {
        (Ok(()), Ok(done)) => done,
        (Ok(()), Err(e)) => return Err(Error::Failed(format!("{out}: {e}"))),
        (Err(e), Ok((_, s))) => {
            return Err(Error::Failed(format!(
                "{e} (the {} frames before it are in {out})",
                s.frames
            )));
        }
        // The first failure says what happened (ENOSPC); finishing after a
        // failed write only says "attempted another write after a write
        // method failed".
        (Err(e), Err(_)) => return Err(e),
    };
    finish_log(&reader);
    srx_driver::cli::errln(&format!(
        "srxcan: {out}: {} frames on /can/raw, {} decoded on /can/decoded/*, {} unknown ids, {} wrong length, {} remote/error; {} chunks",
        s.frames, s.decoded, s.unknown, s.wrong_length, s.not_data, mcap.chunks
    ));
    Ok(())
}

/// `srxcan convert LOG OUT.blf`: every frame as a CAN object of a BLF file
/// (compressed containers, as python-can writes them); no DBC is needed.
fn convert_blf(log: &str, out: &str, lenient: bool) -> Result<()> {
    use srx_driver::log::blf::BlfWriter;
    let mut reader = open_log(log, lenient)?;
    let file =
        std::fs::File::create(out).map_err(|e| Error::Failed(format!("{out}: cannot create the BLF file: {e}")))?;
    let mut w = BlfWriter::new(std::io::BufWriter::with_capacity(1 << 20, file))
        .map_err(|e| Error::Failed(format!("{out}: {e}")))?;
    let mut progress = Progress::new(&reader, "convert");
    let read = each_record(&mut reader, &mut progress, |rec| {
        w.write(rec.t, rec.iface, &rec.frame, rec.dir)
            .map_err(|e| Error::Failed(format!("{out}: {e}")))
    });
    progress.finish();
    // Finish the file even after a bad input line: what was read stays readable.
    let (_, s) = w.finish().map_err(|e| Error::Failed(format!("{out}: {e}")))?;
    if let Err(e) = read {
        return Err(Error::Failed(format!(
            "{e} (the {} frames before it are in {out})",
            s.frames
        )));
    }
    finish_log(&reader);
    // Interface names come from the log: escaped, so a name cannot drive the terminal.
    let channels: Vec<String> = s
        .channels
        .iter()
        .map(|(i, c)| format!("{} -> {c}", srx_driver::cli::quote(i)))
        .collect();
    srx_driver::cli::errln(&format!(
        "srxcan: {out}: {} frames in {} log containers; channels: {}",
        s.frames,
        s.containers,
        channels.join(", ")
    ));
    if s.clamped > 0 {
        srx_driver::cli::errln(&format!(
            "srxcan: {out}: {} frames were earlier than the first frame and are written at its time (BLF times start at the first frame)",
            s.clamped
        ));
    }
    Ok(())
}
