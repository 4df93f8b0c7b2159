//! Playing a bus log back onto buses, like can-utils' `canplayer`, on
//! absolute deadlines.
//!
//! Each frame's send time is computed from the log, never accumulated from
//! sleeps: with `t0` the first frame's log time and `base` the monotonic time
//! the loop started, frame `i` is due at
//!
//! ```text
//! deadline_i = base + round((t_i - t0) / speed)
//! ```
//!
//! and the player sleeps until that absolute time ([`MonotonicSleeper`] uses
//! `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`). A late wake-up makes
//! that one frame late; it does not shift any later deadline, so a 60 s log
//! takes 60 s however long the run. A frame whose time goes backwards in the
//! log is sent at once. With [`Pace::Max`] nothing sleeps: frames go out as
//! fast as the bus takes them (canplayer's `-t`). With
//! [`PlayOptions::max_gap`] a longer gap in the log is shortened to it
//! (`t_i - t0` less the time cut out of earlier gaps; see [`Schedule`]).
//!
//! Loops: loop `k + 1` starts at the last deadline of loop `k` (its first
//! frame goes out right after the previous loop's last one, as canplayer's
//! `-l` does), and is again computed from that absolute time.
//!
//! Routing: an [`Routes`] maps log interface names to bus indices (`--map
//! vcan0=socketcan:can1`), with an optional default bus for every other
//! interface; frames of an interface with no route are counted and not sent.
//! An [`IdFilter`] keeps only the listed ids.
//!
//! A full transmit queue ([`BusError::TxBufferFull`]) is retried after a
//! short, growing backoff (50 us doubling to 1 ms), counted in
//! [`PlayReport::retries`]; after [`PlayOptions::give_up`] of continuous
//! refusals the player stops with [`PlayError::Stalled`].
//!
//! Time comes from an injected [`Sleeper`], so tests check the deadlines
//! without a wall clock; [`PlayReport`] carries what the run measured (the
//! lateness of each frame after its send and the drift of the whole run).

use crate::read::{LogError, LogReader};
use srx_bus::{Bus, BusError};
use srx_protocol::frame::Timestamp;
use std::time::Duration;

/// The monotonic time source and sleeper the player runs on.
pub trait Sleeper {
    /// Monotonic time now, in nanoseconds.
    fn now(&mut self) -> u64;
    /// Sleep until monotonic time `deadline` (ns); return at once if it has passed.
    fn sleep_until(&mut self, deadline: u64);
}

/// The real clock: `CLOCK_MONOTONIC`, absolute sleeps with `TIMER_ABSTIME`.
#[derive(Clone, Copy, Debug, Default)]
pub struct MonotonicSleeper;

impl Sleeper for MonotonicSleeper {
    fn now(&mut self) -> u64 {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
        unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }

    fn sleep_until(&mut self, deadline: u64) {
        // Past deadlines (frames due at once after a late wake-up) cost no syscall.
        if self.now() >= deadline {
            return;
        }
        let ts = libc::timespec {
            tv_sec: (deadline / 1_000_000_000) as libc::time_t,
            tv_nsec: (deadline % 1_000_000_000) as libc::c_long,
        };
        loop {
            // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
            let r =
                unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
            // Interrupted by a signal: sleep again to the same absolute time.
            if r != libc::EINTR {
                return;
            }
        }
    }
}

impl MonotonicSleeper {
    /// Asks the kernel for 1 ns timer slack on this thread (default 50 us),
    /// so that absolute sleeps wake as close to their deadline as the
    /// scheduler allows. Best effort: failure leaves the default.
    pub fn set_precise_timer_slack() {
        // SAFETY: PR_SET_TIMERSLACK takes an integer argument and touches no memory.
        unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
    }
}

/// How fast to play.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pace {
    /// Log time divided by this factor (1.0: real time, 2.0: twice as fast).
    Speed(f64),
    /// As fast as the bus takes frames, no sleeping.
    Max,
}

/// Deadlines of one loop: `base + round((t - t0 - skipped) / speed)`,
/// where `skipped` is the log time cut out of gaps longer than the
/// [`max_gap`](Schedule::with_max_gap) (zero without one).
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    base: u64,
    speed: f64,
    t0: Option<u64>,
    last: u64,
    max_gap: Option<u64>,
    prev: u64,
    skipped: u64,
}

impl Schedule {
    /// A schedule whose first frame is due at `base` (monotonic ns).
    /// `speed` must be finite and positive.
    pub fn new(base: u64, speed: f64) -> Self {
        Schedule {
            base,
            speed,
            t0: None,
            last: base,
            max_gap: None,
            prev: 0,
            skipped: 0,
        }
    }

    /// This schedule with gaps in the log longer than `gap` ns shortened to
    /// `gap` (log time; `srxcan play --skip-gaps`): a gap `t_i - t_{i-1} > gap`
    /// adds `t_i - t_{i-1} - gap` to the time cut out of every later deadline.
    pub fn with_max_gap(mut self, gap: Option<u64>) -> Self {
        self.max_gap = gap;
        self
    }

    /// The deadline of the frame logged at `t`; the first call fixes `t0`.
    pub fn deadline(&mut self, t: Timestamp) -> u64 {
        let t = t.as_nanos();
        let t0 = *self.t0.get_or_insert(t);
        if let Some(g) = self.max_gap
            && t > self.prev
            && self.prev >= t0
        {
            let gap = t - self.prev;
            if gap > g {
                self.skipped += gap - g;
            }
        }
        self.prev = self.prev.max(t);
        let dt = t.saturating_sub(t0).saturating_sub(self.skipped);
        // f64 holds integers exactly up to 2^53 ns (104 days); the rounding
        // error of one division is below a nanosecond and never accumulates.
        let off = if self.speed == 1.0 {
            dt
        } else {
            (dt as f64 / self.speed).round() as u64
        };
        let d = self.base.saturating_add(off);
        self.last = self.last.max(d);
        d
    }

    /// The latest deadline handed out (the base before the first).
    pub fn last_deadline(&self) -> u64 {
        self.last
    }

    /// The schedule of the next loop: it starts at this loop's last deadline.
    pub fn next_loop(&self) -> Schedule {
        Schedule::new(self.last, self.speed).with_max_gap(self.max_gap)
    }
}

/// Errors parsing `--ids` or `--map`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpecError {
    /// An id list entry that is neither a number, a range nor a known name.
    #[error(
        "bad id '{entry}' in the id list: expected 0xHEX, a decimal number, a range A-B, or a message name of the DBC"
    )]
    BadId {
        /// The entry as given.
        entry: String,
    },
    /// A map entry that is not `FROM=TO`.
    #[error("bad interface mapping '{entry}': expected LOG_IFACE=BUS (e.g. vcan0=socketcan:can1)")]
    BadMap {
        /// The entry as given.
        entry: String,
    },
}

/// The ids to keep (`--ids 0x20,0x44,0x80-0x8F,TorqueCmd`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct IdFilter {
    ranges: Vec<(u32, u32)>,
}

impl IdFilter {
    /// Parses a comma-separated list: `0x44` (hex), `68` (decimal), `A-B`
    /// ranges of either, or names that `resolve` maps to an id.
    pub fn parse(list: &str, resolve: impl Fn(&str) -> Option<u32>) -> Result<Self, SpecError> {
        let num = |s: &str| -> Option<u32> {
            let s = s.trim();
            match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
                Some(h) => u32::from_str_radix(h, 16).ok(),
                None => s.parse().ok(),
            }
        };
        let mut ranges = Vec::new();
        for entry in list.split(',').map(str::trim).filter(|e| !e.is_empty()) {
            let bad = || SpecError::BadId {
                entry: entry.to_owned(),
            };
            let r = if let Some(id) = num(entry) {
                (id, id)
            } else if let Some((a, b)) = entry.split_once('-')
                && let (Some(a), Some(b)) = (num(a), num(b))
            {
                if a > b {
                    return Err(bad());
                }
                (a, b)
            } else {
                let id = resolve(entry).ok_or_else(bad)?;
                (id, id)
            };
            ranges.push(r);
        }
        if ranges.is_empty() {
            return Err(SpecError::BadId { entry: list.to_owned() });
        }
        Ok(IdFilter { ranges })
    }

    /// Whether `id` is kept.
    #[inline]
    pub fn matches(&self, id: u32) -> bool {
        self.ranges.iter().any(|&(a, b)| id >= a && id <= b)
    }
}

/// Which bus each log interface goes to.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Routes {
    map: Vec<(String, usize)>,
    default: Option<usize>,
}

impl Routes {
    /// Everything to bus `index`.
    pub fn all_to(index: usize) -> Self {
        Routes {
            map: Vec::new(),
            default: Some(index),
        }
    }

    /// Interfaces not named in a mapping go to bus `index` (`None`: not sent).
    pub fn with_default(mut self, index: Option<usize>) -> Self {
        self.default = index;
        self
    }

    /// Frames logged on `iface` go to bus `index`.
    pub fn map(mut self, iface: &str, index: usize) -> Self {
        match self.map.iter_mut().find(|(i, _)| i == iface) {
            Some(e) => e.1 = index,
            None => self.map.push((iface.to_owned(), index)),
        }
        self
    }

    /// The bus for a frame logged on `iface`.
    #[inline]
    pub fn route(&self, iface: &str) -> Option<usize> {
        for (i, b) in &self.map {
            if i == iface {
                return Some(*b);
            }
        }
        self.default
    }
}

/// Splits one `--map FROM=TO` argument.
pub fn parse_map(entry: &str) -> Result<(&str, &str), SpecError> {
    match entry.split_once('=') {
        Some((a, b)) if !a.is_empty() && !b.is_empty() => Ok((a, b)),
        _ => Err(SpecError::BadMap {
            entry: entry.to_owned(),
        }),
    }
}

/// What to play and how.
#[derive(Clone, Debug)]
pub struct PlayOptions {
    /// Speed factor or as fast as possible.
    pub pace: Pace,
    /// Times through the log; 0 plays forever.
    pub loops: u32,
    /// Keep only these ids (`None`: all).
    pub ids: Option<IdFilter>,
    /// Interface to bus.
    pub routes: Routes,
    /// First backoff after a full transmit queue (doubles up to 1 ms).
    pub backoff: Duration,
    /// Continuous refusals for this long stop the run.
    pub give_up: Duration,
    /// Gaps in the log longer than this are shortened to it (`None`: played as logged).
    pub max_gap: Option<Duration>,
}

impl Default for PlayOptions {
    fn default() -> Self {
        PlayOptions {
            pace: Pace::Speed(1.0),
            loops: 1,
            ids: None,
            routes: Routes::all_to(0),
            backoff: Duration::from_micros(50),
            give_up: Duration::from_secs(5),
            max_gap: None,
        }
    }
}

/// Errors of a play run.
#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    /// The log could not be read.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A bus refused a frame with an error other than a full queue.
    #[error("sending frame {frame} (log {log}) on {bus}: {source}")]
    Bus {
        /// The bus's name.
        bus: String,
        /// The log's name: its path, or `<stdin>`.
        log: String,
        /// Frames sent before this one (its 0-based number in the run).
        frame: u64,
        /// What the bus said.
        #[source]
        source: BusError,
    },
    /// A bus kept its transmit queue full.
    #[error(
        "{bus} took no frame for {waited:?} ({retries} retries): its transmit queue stays full; is another node acknowledging frames?"
    )]
    Stalled {
        /// The bus's name.
        bus: String,
        /// How often the frame was offered again.
        retries: u64,
        /// How long the bus refused it (at least `give_up`).
        waited: Duration,
    },
    /// A speed that is not a positive finite number.
    #[error("speed {0} must be a positive number")]
    BadSpeed(f64),
}

/// A fixed log2 histogram of nanosecond values (64 buckets, no allocation).
#[derive(Clone, Debug)]
pub struct Log2Histogram {
    counts: [u64; 65],
    n: u64,
    max: u64,
    sum: u128,
}

impl Default for Log2Histogram {
    fn default() -> Self {
        Log2Histogram {
            counts: [0; 65],
            n: 0,
            max: 0,
            sum: 0,
        }
    }
}

impl Log2Histogram {
    /// Adds one value.
    #[inline]
    pub fn add(&mut self, v: u64) {
        let b = 64 - v.leading_zeros() as usize;
        self.counts[b] += 1;
        self.n += 1;
        self.max = self.max.max(v);
        self.sum += v as u128;
    }
    /// Values added.
    pub fn count(&self) -> u64 {
        self.n
    }
    /// The largest value.
    pub fn max(&self) -> u64 {
        self.max
    }
    /// The mean.
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum as f64 / self.n as f64
        }
    }
    /// An upper bound of quantile `q` (the top of its power-of-two bucket, capped at the maximum).
    pub fn quantile_upper(&self, q: f64) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut acc = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            acc += c;
            if acc >= rank {
                let top = if b == 0 { 0 } else { (1u128 << b) as u64 - 1 };
                return top.min(self.max);
            }
        }
        self.max
    }
}

/// What a play run did and measured.
#[derive(Clone, Debug, Default)]
pub struct PlayReport {
    /// Frames sent.
    pub sent: u64,
    /// Frames left out by the id filter.
    pub filtered: u64,
    /// Frames of interfaces with no route.
    pub unrouted: u64,
    /// Sends retried after a full transmit queue.
    pub retries: u64,
    /// Loops completed.
    pub loops: u32,
    /// Bad log lines or messages skipped (lenient mode), over all loops.
    pub skipped: u64,
    /// For an MCAP file that ended early: `(offset, file length)`.
    pub truncation: Option<(u64, u64)>,
    /// Monotonic time the run started (ns).
    pub started: u64,
    /// Monotonic time right after the last send (ns).
    pub finished: u64,
    /// The last deadline of the run (ns): `finished - last_deadline` is the drift.
    pub last_deadline: u64,
    /// How late each frame left, measured after its send (ns); empty with [`Pace::Max`].
    pub lateness: Log2Histogram,
}

impl PlayReport {
    /// Scheduled duration of the run (first deadline to last), seconds.
    pub fn scheduled_secs(&self) -> f64 {
        self.last_deadline.saturating_sub(self.started) as f64 * 1e-9
    }
    /// Measured duration of the run (start to after the last send), seconds.
    pub fn actual_secs(&self) -> f64 {
        self.finished.saturating_sub(self.started) as f64 * 1e-9
    }
    /// `(actual - scheduled) / scheduled` in percent (0 for an empty schedule).
    pub fn drift_percent(&self) -> f64 {
        let s = self.scheduled_secs();
        if s > 0.0 {
            (self.actual_secs() - s) / s * 100.0
        } else {
            0.0
        }
    }
}

/// Plays the log that `open` opens (once per loop) onto `buses`.
///
/// `progress` is called every 4096 frames with the reader (for a progress bar).
pub fn play<S: Sleeper>(
    open: &mut dyn FnMut() -> Result<LogReader, LogError>,
    buses: &mut [Box<dyn Bus>],
    opts: &PlayOptions,
    sleeper: &mut S,
    progress: &mut dyn FnMut(&LogReader),
) -> Result<PlayReport, PlayError> {
    let speed = match opts.pace {
        Pace::Speed(s) if !(s.is_finite() && s > 0.0) => return Err(PlayError::BadSpeed(s)),
        Pace::Speed(s) => Some(s),
        Pace::Max => None,
    };
    let mut rep = PlayReport::default();
    let start = sleeper.now();
    rep.started = start;
    let max_gap = opts.max_gap.map(|g| u64::try_from(g.as_nanos()).unwrap_or(u64::MAX));
    let mut sched = Schedule::new(start, speed.unwrap_or(1.0)).with_max_gap(max_gap);
    let mut loop_no = 0u32;
    while opts.loops == 0 || loop_no < opts.loops {
        if loop_no > 0 {
            sched = sched.next_loop();
        }
        let mut reader = open()?;
        let mut since_progress = 0u32;
        let mut sent_this_loop = 0u64;
        while let Some(rec) = reader.next_record() {
            let rec = rec?;
            if let Some(f) = &opts.ids
                && !f.matches(rec.frame.id)
            {
                rep.filtered += 1;
                continue;
            }
            let Some(bus_ix) = opts.routes.route(rec.iface) else {
                rep.unrouted += 1;
                continue;
            };
            let frame = rec.frame;
            let deadline = if speed.is_some() {
                let d = sched.deadline(rec.t);
                sleeper.sleep_until(d);
                Some(d)
            } else {
                None
            };
            let Some(bus) = buses.get_mut(bus_ix) else {
                rep.unrouted += 1;
                continue;
            };
            send_retrying(bus.as_mut(), &frame, opts, sleeper, &mut rep, reader.name())?;
            sent_this_loop += 1;
            if let Some(d) = deadline {
                let now = sleeper.now();
                rep.lateness.add(now.saturating_sub(d));
                rep.finished = now;
            }
            since_progress += 1;
            if since_progress == 4096 {
                since_progress = 0;
                progress(&reader);
            }
        }
        progress(&reader);
        rep.skipped += reader.skipped();
        if reader.truncation().is_some() {
            rep.truncation = reader.truncation();
        }
        loop_no += 1;
        rep.loops = loop_no;
        // An empty (or fully filtered) log played forever would spin.
        if sent_this_loop == 0 && opts.loops == 0 {
            break;
        }
    }
    if speed.is_some() {
        rep.last_deadline = sched.last_deadline();
    } else {
        rep.finished = sleeper.now();
        rep.last_deadline = rep.started;
    }
    if rep.sent == 0 {
        rep.finished = rep.finished.max(rep.started);
    }
    Ok(rep)
}

fn send_retrying<S: Sleeper>(
    bus: &mut dyn Bus,
    frame: &srx_protocol::frame::Frame,
    opts: &PlayOptions,
    sleeper: &mut S,
    rep: &mut PlayReport,
    log: &str,
) -> Result<(), PlayError> {
    let mut backoff = opts.backoff.as_nanos() as u64;
    let mut first_refusal = None;
    let mut retries = 0u64;
    loop {
        match bus.send(frame) {
            Ok(()) => {
                rep.sent += 1;
                return Ok(());
            }
            Err(BusError::TxBufferFull { .. }) => {
                let now = sleeper.now();
                let since = *first_refusal.get_or_insert(now);
                let waited = now.saturating_sub(since);
                if waited >= opts.give_up.as_nanos() as u64 {
                    return Err(PlayError::Stalled {
                        bus: bus.name().to_owned(),
                        retries,
                        waited: Duration::from_nanos(waited),
                    });
                }
                rep.retries += 1;
                retries += 1;
                sleeper.sleep_until(now + backoff);
                backoff = (backoff * 2).min(1_000_000);
            }
            Err(source) => {
                return Err(PlayError::Bus {
                    bus: bus.name().to_owned(),
                    log: log.to_owned(),
                    frame: rep.sent,
                    source,
                });
            }
        }
    }
}
