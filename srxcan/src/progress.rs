//! A progress bar on stderr for large logs, only when stderr is a terminal.

use srx_driver::log::read::LogReader;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Logs smaller than this get no bar.
const MIN_BYTES: u64 = 64 << 20;
const EVERY: Duration = Duration::from_millis(200);

/// Draws `label [#####     ]  45%  180/400 MiB` at most five times a second.
pub struct Progress {
    enabled: bool,
    drawn: bool,
    total: u64,
    label: &'static str,
    started: Instant,
    last: Instant,
}

impl Progress {
    /// A bar for `reader`; disabled unless stderr is a terminal and the log's size is known and large.
    pub fn new(reader: &LogReader, label: &'static str) -> Self {
        let total = reader.total_bytes().unwrap_or(0);
        let now = Instant::now();
        Progress {
            enabled: total >= MIN_BYTES && std::io::stderr().is_terminal(),
            drawn: false,
            total,
            label,
            started: now,
            last: now,
        }
    }

    /// Redraws if enough time has passed. Cheap when disabled.
    pub fn update(&mut self, reader: &LogReader) {
        self.update_bytes(reader.bytes_read());
    }

    /// Redraws for `done` bytes read if enough time has passed.
    pub fn update_bytes(&mut self, done: u64) {
        if !self.enabled {
            return;
        }
        let now = Instant::now();
        if now.duration_since(self.last) < EVERY {
            return;
        }
        self.last = now;
        let done = done.min(self.total);
        let frac = done as f64 / self.total as f64;
        let width = 30;
        let fill = (frac * width as f64) as usize;
        let secs = now.duration_since(self.started).as_secs_f64();
        let rate = done as f64 / secs.max(1e-3) / (1 << 20) as f64;
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r{} [{}{}] {:3.0}%  {}/{} MiB  {:.0} MiB/s",
            self.label,
            "#".repeat(fill),
            " ".repeat(width - fill),
            frac * 100.0,
            done >> 20,
            self.total >> 20,
            rate
        );
        let _ = err.flush();
        self.drawn = true;
    }

    /// Clears the bar.
    pub fn finish(&mut self) {
        if self.drawn {
            let _ = write!(std::io::stderr(), "\r\x1b[K");
            self.drawn = false;
        }
    }
}
