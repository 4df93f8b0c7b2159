//! A log read on its own thread, frame by frame, so that a command can act
//! on time (print a running summary, redraw a screen) while the read blocks
//! on a quiet pipe. Used by `stats` and `monitor` on live input.

use crate::error::Result;
use crate::log_err;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::read::LogReader;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// What the reader thread sends.
pub enum Item {
    /// A frame and its log time.
    Frame(Timestamp, Frame),
    /// Something to show that does not end the input (an error frame on a bus).
    Note(String),
    /// The end of the log: `Ok` at its end, or the error (worded by [`log_err`]).
    End(Result<()>),
}

/// Items in flight between the threads at most (so memory stays constant
/// when the consumer is slower than the log).
const QUEUE: usize = 8192;

/// The queue between a reader thread and its consumer: a vector behind a
/// lock, taken whole by the consumer. Per frame that costs an uncontended
/// lock, and the consumer is woken only when the queue was empty (a channel
/// would wake it per frame); still no frame waits for a batch to fill. On
/// 2 M frames (debug build, loaded machine) `cat LOG | srxcan stats -` took
/// 3.9 to 4.3 s of user and 0.7 s of system CPU against 3.25 s and 0.05 s for
/// the file read directly.
struct Shared {
    state: Mutex<State>,
    /// Signalled when the queue gets its first item or the sender goes.
    ready: Condvar,
    /// Signalled when the consumer empties the queue or goes.
    space: Condvar,
}

struct State {
    items: Vec<Item>,
    sender_gone: bool,
    receiver_gone: bool,
}

/// The producing end (one reader thread).
pub struct Sender(Arc<Shared>);

/// The consuming end.
pub struct Receiver(Arc<Shared>);

/// A new queue.
pub fn queue() -> (Sender, Receiver) {
    let shared = Arc::new(Shared {
        state: Mutex::new(State {
            items: Vec::new(),
            sender_gone: false,
            receiver_gone: false,
        }),
        ready: Condvar::new(),
        space: Condvar::new(),
    });
    (Sender(shared.clone()), Receiver(shared))
}

fn lock(m: &Mutex<State>) -> MutexGuard<'_, State> {
    // A panicking peer leaves the vector consistent: go on with it.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Sender {
    /// Queues `item`, waiting while the queue is full; `Err` when the receiver is gone.
    pub fn send(&self, item: Item) -> Result<(), ()> {
        let mut st = lock(&self.0.state);
        while st.items.len() >= QUEUE && !st.receiver_gone {
            st = self.0.space.wait(st).unwrap_or_else(|p| p.into_inner());
        }
        if st.receiver_gone {
            return Err(());
        }
        st.items.push(item);
        if st.items.len() == 1 {
            self.0.ready.notify_one();
        }
        Ok(())
    }
}

impl Drop for Sender {
    fn drop(&mut self) {
        lock(&self.0.state).sender_gone = true;
        self.0.ready.notify_one();
    }
}

/// What [`Receiver::take`] found.
#[derive(Debug, PartialEq, Eq)]
pub enum Took {
    /// Items were moved out (or the wait ended without any).
    Some,
    /// Nothing within the wait.
    Timeout,
    /// Nothing, and the sender is gone.
    Disconnected,
}

impl Receiver {
    /// Moves every queued item to the end of `out`, first waiting up to
    /// `wait` for one if the queue is empty (`Duration::ZERO`: no wait).
    pub fn take(&self, out: &mut Vec<Item>, wait: Duration) -> Took {
        let mut st = lock(&self.0.state);
        if st.items.is_empty() && !st.sender_gone && !wait.is_zero() {
            let deadline = Instant::now() + wait;
            while st.items.is_empty() && !st.sender_gone {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    break;
                }
                st = self
                    .0
                    .ready
                    .wait_timeout(st, left)
                    .map(|(g, _)| g)
                    .unwrap_or_else(|p| p.into_inner().0);
            }
        }
        if st.items.is_empty() {
            return if st.sender_gone {
                Took::Disconnected
            } else {
                Took::Timeout
            };
        }
        out.append(&mut st.items);
        self.0.space.notify_one();
        Took::Some
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        lock(&self.0.state).receiver_gone = true;
        self.0.space.notify_one();
    }
}

/// The slowest and fastest `--speed` a log is played at: below 1/1000 a second of log takes
/// over a quarter of an hour, so a typo like `1e-320` would look like a hang; above 1000 the
/// pace is no longer the log's and `--max` says so honestly.
pub const SPEED_RANGE: std::ops::RangeInclusive<f64> = 1e-3..=1e3;

/// `--speed` of `cmd` checked against [`SPEED_RANGE`]: the value, or one line naming the
/// flag and its range.
pub fn check_speed(cmd: &str, speed: f64) -> Result<f64> {
    if SPEED_RANGE.contains(&speed) {
        Ok(speed)
    } else {
        // 1e-320 as written, not as its 320 digits.
        let shown = if speed != 0.0 && !(1e-4..1e6).contains(&speed.abs()) {
            format!("{speed:e}")
        } else {
            format!("{speed}")
        };
        Err(format!(
            "{cmd}: --speed {shown} is outside {}..={} (use --max for as fast as possible)",
            SPEED_RANGE.start(),
            SPEED_RANGE.end()
        )
        .into())
    }
}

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
pub fn spawn(reader: LogReader, pace: Option<f64>) -> (Receiver, JoinHandle<LogReader>) {
    let (tx, rx) = queue();
    let h = std::thread::spawn(move || run(reader, pace, &tx));
    (rx, h)
}

fn run(mut reader: LogReader, pace: Option<f64>, tx: &Sender) -> LogReader {
    let mut start: Option<(Timestamp, Instant)> = None;
    loop {
        let (t, frame) = match reader.next_record() {
            Some(Ok(rec)) => (rec.t, rec.frame),
            Some(Err(e)) => {
                let lenient = reader.lenient();
                let _ = tx.send(Item::End(Err(log_err(e, lenient))));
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_queue_hands_over_every_item_in_order_and_ends() {
        let (tx, rx) = queue();
        let h = std::thread::spawn(move || {
            for k in 0..3 * QUEUE as u64 {
                tx.send(Item::Frame(Timestamp(k), Frame::new(1, &[]).unwrap())).unwrap();
            }
            tx.send(Item::End(Ok(()))).unwrap();
        });
        let mut got = Vec::new();
        let mut next = 0u64;
        loop {
            match rx.take(&mut got, Duration::from_secs(30)) {
                Took::Disconnected => break,
                Took::Timeout => panic!("no item within 30 s"),
                Took::Some => {}
            }
            for it in got.drain(..) {
                match it {
                    Item::Frame(t, _) => {
                        assert_eq!(t.0, next);
                        next += 1;
                    }
                    Item::End(r) => assert!(r.is_ok() && next == 3 * QUEUE as u64),
                    Item::Note(_) => panic!("no notes sent"),
                }
            }
        }
        h.join().unwrap();
        assert_eq!(next, 3 * QUEUE as u64);
    }

    #[test]
    fn a_sender_stops_when_the_receiver_is_gone() {
        let (tx, rx) = queue();
        drop(rx);
        assert!(tx.send(Item::Note(String::new())).is_err());
    }
}
