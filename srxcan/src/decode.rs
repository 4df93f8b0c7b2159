//! `srxcan decode`: a log of either format to JSON lines, CSV or text,
//! streaming in constant memory.

use crate::decode_format::{Encoder, Format};
use crate::error::{Error, Result};
use crate::{finish_log, load_db_for_log, log_err, open_log, progress::Progress};
use srx_driver::log::read::Stop;
use std::io::{self, Write};

/// Decodes `log`; on a file with `jobs` > 1, on that many worker threads
/// ([`crate::decode_jobs`]); a pipe always frame by frame as it arrives.
pub fn decode_cmd(dbc: &[String], log: &str, format: Format, lenient: bool, jobs: usize) -> Result<()> {
    use std::io::IsTerminal;
    // `srxcan decode` alone on a terminal would wait, silently, for a log
    // typed in: say what it wanted instead.
    if log == "-" && io::stdin().is_terminal() {
        return Err(Error::Failed(
            "no log given, and standard input is a terminal: give a log file (srxcan decode run.mcap) or pipe one (candump -L can0 | srxcan decode -)".into(),
        ));
    }
    let (db, _) = load_db_for_log(dbc, log)?;
    let reader = open_log(log, lenient)?;
    if jobs > 1 && !is_live(log) {
        return match crate::decode_jobs::decode_parallel(&db, log, reader, format, lenient, jobs) {
            // A closed pipe (`| head`) ends the run quietly.
            Err(Error::OutputClosed) => Ok(()),
            r => r,
        };
    }
    let mut out = io::stdout().lock();
    let mut enc = Encoder::new(&db, format);
    let mut progress = Progress::new(&reader, "decode");
    let mut reader_back = None;
    let r = (|| -> Result<()> {
        if let Some(header) = format.header() {
            out.write_all(header).map_err(Error::stdout)?;
        }
        if is_live(log) {
            // A pipe (`candump -L can0 | srxcan decode -`): every frame is
            // printed and flushed as it arrives, none held for a batch.
            let mut reader = reader;
            let r = reader.for_each(|t, iface, frame| {
                enc.append(t, iface, frame);
                enc.drain_to(&mut out).map_err(Error::stdout)?;
                out.flush().map_err(Error::stdout)
            });
            reader_back = Some(reader);
            return match r {
                Ok(()) => Ok(()),
                Err(Stop::Callback(e)) => Err(e),
                Err(Stop::Log(e)) => Err(log_err(e, lenient)),
            };
        }
        let mut n = 0u32;
        let bytes = reader.byte_counter();
        // One thread: parsing, decoding and formatting one frame after the
        // other, each record straight from the read buffer to the output
        // buffer. (Parsing on a second thread halved the wall time on an idle
        // machine but cost more CPU than it saved: every frame copied into a
        // batch, and the hand-over between the threads; `--jobs N` is the
        // way to more cores.)
        let mut reader = reader;
        let r = reader.for_each(|t, iface, frame| {
            enc.append(t, iface, frame);
            if enc.pending() >= 1 << 18 {
                enc.drain_to(&mut out).map_err(Error::stdout)?;
            }
            n += 1;
            if n == 1 << 16 {
                n = 0;
                progress.update_bytes(bytes.get());
            }
            Ok::<(), Error>(())
        });
        reader_back = Some(reader);
        match r {
            Ok(()) => {}
            Err(Stop::Callback(e)) => return Err(e),
            Err(Stop::Log(e)) => {
                enc.drain_to(&mut out).map_err(Error::stdout)?;
                out.flush().map_err(Error::stdout)?;
                return Err(log_err(e, lenient));
            }
        }
        enc.drain_to(&mut out).map_err(Error::stdout)?;
        out.flush().map_err(Error::stdout)
    })();
    progress.finish();
    match r {
        Ok(()) => {
            if let Some(reader) = &reader_back {
                finish_log(reader);
            }
            Ok(())
        }
        // A closed pipe (`| head`) ends the run quietly.
        Err(Error::OutputClosed) => Ok(()),
        Err(e) => Err(e),
    }
}

/// Whether `log` is a live stream (standard input or a named pipe) rather
/// than a file: then frames are printed as they arrive.
fn is_live(log: &str) -> bool {
    if log == "-" {
        return true;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        std::fs::metadata(log).is_ok_and(|m| m.file_type().is_fifo())
    }
    #[cfg(not(unix))]
    {
        false
    }
}
