//! `srxcan decode --jobs N` on a file: decoding and formatting on N worker
//! threads, the output written in the log's order.
//!
//! A candump log is cut on this thread into blocks of whole lines (about
//! 1 MiB); each worker parses its block with the candump parser (line
//! numbers offset by the lines before the block, so errors name the same
//! line as a single-threaded read) and formats it. Any other format is
//! parsed on this thread (those readers keep state from record to record:
//! ASC's base and relative times, BLF and MF4 containers) and batches of
//! frames are formatted by the workers. One writer thread puts the blocks'
//! output out in order. At most `2N + 2` blocks are in flight, so memory
//! stays bounded whatever the file's size. A pipe never comes here: it is
//! decoded frame by frame as it arrives (`decode::decode_cmd`), which calls
//! this; the two share only the formatting (`decode_format`).

use crate::decode_format::{Encoder, Format};
use crate::error::{Error, Result};
use crate::log_err;
use crate::progress::Progress;
use srx_driver::dbc::Database;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::{CandumpError, CandumpReader, LineErrorKind, MAX_LINE_LEN};
use srx_driver::log::read::{BATCH, LogError, LogFormat, LogReader, Stop};
use std::collections::BTreeMap;
use std::io::{self, Read, Write};
use std::sync::{Arc, Mutex, mpsc};

/// Bytes of a candump block handed to one worker.
const BLOCK: usize = 1 << 20;

enum Work {
    /// Whole candump lines; the first is line `first_line` (1-based) of the log.
    Lines { text: Vec<u8>, first_line: u64 },
    /// Parsed frames, each with its interface as an index into `ifaces`.
    Frames {
        items: Vec<(Timestamp, u16, Frame)>,
        ifaces: Arc<Vec<String>>,
    },
}

/// A worker's result for block `seq`.
struct Done {
    seq: u64,
    out: Vec<u8>,
    skipped: u64,
    last_skip: Option<(u64, LineErrorKind)>,
    /// The first bad line (strict mode): the block's output ends before it.
    error: Option<CandumpError>,
}

/// Decodes the file `log`, already opened as `reader` (for its format),
/// on `jobs` workers.
pub fn decode_parallel(
    db: &Database,
    log: &str,
    reader: LogReader,
    format: Format,
    lenient: bool,
    jobs: usize,
) -> Result<()> {
    let mut progress = Progress::new(&reader, "decode");
    let name = reader.name().to_owned();
    let (work_tx, work_rx) = mpsc::sync_channel::<(u64, Work)>(jobs);
    let work_rx = Arc::new(Mutex::new(work_rx));
    let (done_tx, done_rx) = mpsc::sync_channel::<Done>(jobs);
    // One token per block in flight; the writer gives one back per block written.
    let (token_tx, token_rx) = mpsc::sync_channel::<()>(2 * jobs + 2);
    for _ in 0..2 * jobs + 2 {
        let _ = token_tx.send(());
    }
    let candump = reader.format() == LogFormat::Candump;
    let (read_result, write_result, reader) = std::thread::scope(|s| {
        for _ in 0..jobs {
            let (work_rx, done_tx) = (work_rx.clone(), done_tx.clone());
            s.spawn(move || worker(db, format, lenient, &work_rx, &done_tx));
        }
        drop(done_tx);
        let name = &name;
        let writer = s.spawn(move || write_in_order(name, format, lenient, &done_rx, &token_tx));
        let (read_result, reader) = if candump {
            drop(reader);
            (send_lines(log, name, &work_tx, &token_rx, &mut progress), None)
        } else {
            let mut reader = reader;
            let r = send_frames(&mut reader, &work_tx, &token_rx, &mut progress);
            (r, Some(reader))
        };
        drop(work_tx);
        let write_result = writer.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
        (read_result, write_result, reader)
    });
    progress.finish();
    // What the writer met first comes first in the log (or is a write error).
    let (skipped, last_skip) = write_result?;
    read_result.map_err(|e| log_err(e, lenient))?;
    match reader {
        Some(reader) => crate::finish_log(&reader),
        None if skipped > 0 => srx_driver::cli::errln(&format!(
            "srxcan: {name}: skipped {skipped} bad lines (last: {})",
            last_skip
                .map(|(line, kind)| format!("line {line}: {kind}"))
                .unwrap_or_default()
        )),
        None => {}
    }
    Ok(())
}

/// Takes blocks off the queue until it is closed (or the writer is gone).
fn worker(
    db: &Database,
    format: Format,
    lenient: bool,
    work: &Mutex<mpsc::Receiver<(u64, Work)>>,
    done: &mpsc::SyncSender<Done>,
) {
    let mut enc = Encoder::new(db, format);
    loop {
        let job = match work.lock() {
            Ok(rx) => rx.recv(),
            Err(_) => return,
        };
        let Ok((seq, work)) = job else { return };
        let mut d = Done {
            seq,
            out: Vec::new(),
            skipped: 0,
            last_skip: None,
            error: None,
        };
        match work {
            Work::Lines { text, first_line } => {
                let at = |line: u64| line + first_line - 1;
                let mut r = CandumpReader::new(&text[..]);
                r.set_lenient(lenient);
                loop {
                    match r.next_record() {
                        Some(Ok(rec)) => enc.append(rec.t, rec.iface, &rec.frame),
                        Some(Err(CandumpError::Line { line, kind })) => {
                            d.error = Some(CandumpError::Line { line: at(line), kind });
                            break;
                        }
                        Some(Err(e)) => {
                            d.error = Some(e);
                            break;
                        }
                        None => break,
                    }
                }
                d.skipped = r.skipped();
                d.last_skip = r.last_skipped().map(|(line, kind)| (at(line), kind));
            }
            Work::Frames { items, ifaces } => {
                for (t, ix, frame) in &items {
                    let iface = ifaces.get(*ix as usize).map(String::as_str).unwrap_or("");
                    enc.append(*t, iface, frame);
                }
            }
        }
        d.out = enc.take_output();
        if done.send(d).is_err() {
            return;
        }
    }
}

/// Writes the blocks in order; returns the lines skipped (candump blocks)
/// and the last skip, or the first error in log order.
fn write_in_order(
    name: &str,
    format: Format,
    lenient: bool,
    done: &mpsc::Receiver<Done>,
    tokens: &mpsc::SyncSender<()>,
) -> Result<(u64, Option<(u64, LineErrorKind)>)> {
    let mut out = io::stdout().lock();
    if let Some(header) = format.header() {
        out.write_all(header).map_err(Error::stdout)?;
    }
    let mut waiting: BTreeMap<u64, Done> = BTreeMap::new();
    let mut next = 0u64;
    let mut skipped = 0u64;
    let mut last_skip = None;
    while let Ok(d) = done.recv() {
        waiting.insert(d.seq, d);
        while let Some(d) = waiting.remove(&next) {
            out.write_all(&d.out).map_err(Error::stdout)?;
            skipped += d.skipped;
            last_skip = d.last_skip.or(last_skip);
            if let Some(source) = d.error {
                out.flush().map_err(Error::stdout)?;
                return Err(log_err(
                    LogError::Candump {
                        name: name.to_owned(),
                        source,
                    },
                    lenient,
                ));
            }
            next += 1;
            let _ = tokens.send(());
        }
    }
    out.flush().map_err(Error::stdout)?;
    Ok((skipped, last_skip))
}

/// Cuts the candump file `path` into blocks of whole lines and queues them.
/// A line longer than the reader takes is cut to [`MAX_LINE_LEN`] + 1 bytes
/// as it is read (the worker then reports it as too long), so no line is
/// held whole however long it is.
fn send_lines(
    path: &str,
    name: &str,
    work: &mpsc::SyncSender<(u64, Work)>,
    tokens: &mpsc::Receiver<()>,
    progress: &mut Progress,
) -> Result<(), LogError> {
    let open = |source| LogError::Open {
        name: name.to_owned(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(open)?;
    let mut carry: Vec<u8> = Vec::new();
    let mut line = 1u64;
    let mut seq = 0u64;
    let mut read = 0u64;
    let mut eof = false;
    while !eof {
        let mut buf = Vec::with_capacity(BLOCK + carry.len());
        buf.append(&mut carry);
        let start = buf.len();
        buf.resize(start + BLOCK, 0);
        let mut n = start;
        while n < buf.len() {
            match file.read(&mut buf[n..]) {
                Ok(0) => {
                    eof = true;
                    break;
                }
                Ok(k) => n += k,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(source) => {
                    return Err(LogError::Candump {
                        name: name.to_owned(),
                        source: CandumpError::Read { line, source },
                    });
                }
            }
        }
        buf.truncate(n);
        read += (n - start) as u64;
        progress.update_bytes(read);
        let cut = if eof {
            buf.len()
        } else {
            match memchr::memrchr(b'\n', &buf) {
                Some(i) => i + 1,
                None => {
                    // One line fills the block: keep only what shows it is too long.
                    buf.truncate(MAX_LINE_LEN + 1);
                    carry = buf;
                    continue;
                }
            }
        };
        carry = buf[cut..].to_vec();
        buf.truncate(cut);
        if buf.is_empty() {
            continue;
        }
        let lines = memchr::memchr_iter(b'\n', &buf).count() as u64;
        if tokens.recv().is_err() {
            return Ok(());
        }
        let job = (
            seq,
            Work::Lines {
                text: buf,
                first_line: line,
            },
        );
        if work.send(job).is_err() {
            // The writer stopped (an error it reports, or a closed pipe).
            return Ok(());
        }
        seq += 1;
        line += lines;
    }
    Ok(())
}

/// Reads the log on this thread and queues its frames in batches.
fn send_frames(
    reader: &mut LogReader,
    work: &mpsc::SyncSender<(u64, Work)>,
    tokens: &mpsc::Receiver<()>,
    progress: &mut Progress,
) -> Result<(), LogError> {
    let bytes = reader.byte_counter();
    let mut names: Vec<String> = Vec::new();
    let mut shared = Arc::new(Vec::new());
    let mut last = usize::MAX;
    let mut items = Vec::with_capacity(BATCH);
    let mut seq = 0u64;
    let mut send = |items: Vec<_>, ifaces: Arc<Vec<String>>| -> Result<(), ()> {
        tokens.recv().map_err(|_| ())?;
        work.send((seq, Work::Frames { items, ifaces })).map_err(|_| ())?;
        seq += 1;
        Ok(())
    };
    let r = reader.for_each(|t, iface, frame| {
        if names.get(last).is_none_or(|n| n != iface) {
            last = match names.iter().position(|n| n == iface) {
                Some(i) => i,
                None => {
                    names.push(iface.to_owned());
                    shared = Arc::new(names.clone());
                    names.len() - 1
                }
            };
        }
        items.push((t, last.min(u16::MAX as usize) as u16, *frame));
        if items.len() == BATCH {
            let full = std::mem::replace(&mut items, Vec::with_capacity(BATCH));
            send(full, shared.clone())?;
            progress.update_bytes(bytes.get());
        }
        Ok(())
    });
    match r {
        Ok(()) => {
            let _ = send(items, shared);
            Ok(())
        }
        Err(Stop::Log(e)) => {
            // The frames before the bad record are still written.
            let _ = send(items, shared);
            Err(e)
        }
        // The writer stopped: it reports why.
        Err(Stop::Callback(())) => Ok(()),
    }
}
