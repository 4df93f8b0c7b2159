//! A log read on its own thread, frame by frame, so that a command can act
//! on time (print a running summary, redraw a screen) while the read blocks
//! on a quiet pipe. Used by `stats` and `monitor` on live input.

use crate::log_err;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::read::LogReader;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the reader thread sends.
pub enum Item {
    /// A frame and its log time.
    Frame(Timestamp, Frame),
    /// Something to show that does not end the input (an error frame on a bus).
    Note(String),
    /// The end of the log: `Ok` at its end, or the error (worded by [`log_err`]).
    End(Result<(), String>),
}

/// Frames in flight between the threads (bounded, so memory stays constant
/// when the consumer is slower than the log).
const QUEUE: usize = 8192;

/// Whether `log` is a stream that may go quiet and come back (standard input
/// when it is a pipe, socket or terminal; a named pipe), rather than a file
/// that can be read to its end at once.
pub fn is_stream(log: &str) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let meta = if log == "-" {
            use std::os::fd::AsFd;
            std::io::stdin()
                .as_fd()
                .try_clone_to_owned()
                .map(std::fs::File::from)
                .and_then(|f| f.metadata())
        } else {
            std::fs::metadata(log)
        };
        match meta {
            Ok(m) => {
                let t = m.file_type();
                t.is_fifo() || t.is_socket() || t.is_char_device()
            }
            // Standard input we cannot look at: treat it as a stream.
            Err(_) => log == "-",
        }
    }
    #[cfg(not(unix))]
    {
        log == "-"
    }
}

/// Reads `reader` on a new thread. With `pace`, frames are sent at their
/// recorded pace divided by the factor (the first frame at once, every later
/// one when `(t - t_first) / pace` has passed on the monotonic clock); without
/// it, as fast as they are read. The thread ends at the end of the log, at
/// its first error (strict mode), or when the receiver is dropped; it hands
/// the reader back for its skip counts.
pub fn spawn(reader: LogReader, pace: Option<f64>) -> (Receiver<Item>, JoinHandle<LogReader>) {
    let (tx, rx) = sync_channel(QUEUE);
    let h = std::thread::spawn(move || run(reader, pace, &tx));
    (rx, h)
}

fn run(mut reader: LogReader, pace: Option<f64>, tx: &SyncSender<Item>) -> LogReader {
    let mut start: Option<(Timestamp, Instant)> = None;
    loop {
        let (t, frame) = match reader.next_record() {
            Some(Ok(rec)) => (rec.t, rec.frame),
            Some(Err(e)) => {
                let _ = tx.send(Item::End(Err(log_err(e))));
                return reader;
            }
            None => {
                let _ = tx.send(Item::End(Ok(())));
                return reader;
            }
        };
        if let Some(speed) = pace {
            let (t0, w0) = *start.get_or_insert((t, Instant::now()));
            let log_dt = t.as_nanos().saturating_sub(t0.as_nanos()) as f64 * 1e-9;
            let due = w0 + Duration::from_secs_f64((log_dt / speed).min(1e9));
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        if tx.send(Item::Frame(t, frame)).is_err() {
            return reader;
        }
    }
}
