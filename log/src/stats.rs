//! Per-id statistics of a bus log in constant memory: count, rate, period
//! jitter, gaps, E2E errors and the bus load.
//!
//! Feed frames in log order to [`LogStats::add`]; [`LogStats::finish`]
//! gives a [`StatsReport`]. Every id has a fixed-size accumulator
//! ([`IdAccumulator`], about 9 KiB), so memory depends on the number of
//! distinct ids (at most [`MAX_IDS`]; further ids are counted together), never
//! on the length of the log.
//!
//! # Period and jitter
//!
//! The median period is found from a fixed histogram of inter-arrival times.
//! The first [`WARMUP`] inter-arrivals of an id are kept exactly; their median
//! `P` sets the histogram: [`FINE_BUCKETS`] linear buckets over `[0, 2P)`
//! (width `max(1 us, 2P / FINE_BUCKETS)`, i.e. the candump resolution for
//! periods up to about 1 s) and 64 power-of-two buckets above `2P`. The
//! median period is read from it (interpolated in its bucket) and the jitter
//! is the distribution of `|dt - median|` over the buckets: p50 and p99 are
//! exact to one bucket width, the maximum is exact (the extreme inter-arrivals
//! are kept). An id with at most [`WARMUP`] inter-arrivals is computed exactly.
//! If an id's period changes by more than 2x after its first [`WARMUP`]
//! frames, its median falls in the power-of-two buckets and is only good to
//! that bucket (a factor of about 1.5).
//!
//! A gap is an inter-arrival over 1.5 times the median period; the longest
//! gap and the log time it ended at are kept exactly.
//!
//! # E2E
//!
//! Ids given to [`LogStats::set_e2e`] are checked with
//! [`E2eChecker::check`] frame by frame: CRC errors, repeated counters and
//! counter jumps (with the number of frames lost) are counted.
//!
//! # Bus load
//!
//! Every frame counts [`frame_bits`] bits (can-utils' canbusload worst-case
//! stuffing by default); the load is `bits / duration / bitrate`, with the
//! duration from the first to the last frame of the log. The peak load over
//! one-second windows of log time is kept too, and the load of the last
//! complete window ([`LogStats::recent_load_percent`], for `srxcan monitor`).
//! [`LogStats::report`] gives the report so far without ending the stream
//! (running reports of `srxcan stats -` on a pipe).

use srx_dbc::busload::{Stuffing, frame_bits};
use srx_protocol::e2e::{E2eChecker, E2eStatus};
use srx_protocol::frame::{Frame, FrameKind, Timestamp};
use std::collections::HashMap;

/// Inter-arrivals kept exactly per id before the histogram is set up.
pub const WARMUP: usize = 64;
/// Linear histogram buckets over `[0, 2P)`.
pub const FINE_BUCKETS: usize = 2048;
/// Most distinct ids tracked one by one; frames of further ids count in [`StatsReport::other_frames`].
pub const MAX_IDS: usize = 4096;
const COARSE: usize = 64;
const WINDOW_NS: u64 = 1_000_000_000;

/// Whether time `t` is `n` or more load windows after `start` \[ns\]. A
/// log's times may stand anywhere in u64 nanoseconds (a BLF file's start date
/// reaches 2554): a window whose end is past u64::MAX never ends.
fn windows_passed(start: u64, n: u64, t: u64) -> bool {
    start.checked_add(n * WINDOW_NS).is_some_and(|end| t >= end)
}

/// The fixed-size accumulator of one id.
#[derive(Clone, Debug)]
pub struct IdAccumulator {
    id: u32,
    extended: bool,
    count: u64,
    first: u64,
    last: u64,
    warm: [u64; WARMUP],
    nwarm: usize,
    /// Reference period and bucket width once the histogram is set up.
    reference: u64,
    width: u64,
    fine: Box<[u32; FINE_BUCKETS]>,
    coarse: [u64; COARSE],
    min_dt: u64,
    max_dt: u64,
    max_gap_end: u64,
    backwards: u64,
    e2e: bool,
    crc_errors: u64,
    repeated: u64,
    jumps: u64,
    lost: u64,
    bad_length: u64,
    dlc: usize,
}

impl IdAccumulator {
    fn new(id: u32, extended: bool, t: u64, dlc: usize) -> Self {
        IdAccumulator {
            id,
            extended,
            count: 0,
            first: t,
            last: t,
            warm: [0; WARMUP],
            nwarm: 0,
            reference: 0,
            width: 0,
            fine: Box::new([0; FINE_BUCKETS]),
            coarse: [0; COARSE],
            min_dt: u64::MAX,
            max_dt: 0,
            max_gap_end: 0,
            backwards: 0,
            e2e: false,
            crc_errors: 0,
            repeated: 0,
            jumps: 0,
            lost: 0,
            bad_length: 0,
            dlc,
        }
    }

    #[inline]
    fn add_dt(&mut self, dt: u64, t: u64) {
        if dt < self.min_dt {
            self.min_dt = dt;
        }
        if dt > self.max_dt {
            self.max_dt = dt;
            self.max_gap_end = t;
        }
        if self.width == 0 {
            self.warm[self.nwarm] = dt;
            self.nwarm += 1;
            if self.nwarm == WARMUP {
                self.setup();
            }
        } else {
            self.bucket(dt);
        }
    }

    fn setup(&mut self) {
        let mut w = self.warm;
        w[..self.nwarm].sort_unstable();
        let p = w[self.nwarm / 2].max(1);
        self.reference = p;
        self.width = (2 * p).div_ceil(FINE_BUCKETS as u64).max(1000);
        for i in 0..self.nwarm {
            let dt = self.warm[i];
            self.bucket(dt);
        }
    }

    #[inline]
    fn bucket(&mut self, dt: u64) {
        let b = dt / self.width;
        if (b as usize) < FINE_BUCKETS {
            self.fine[b as usize] += 1;
        } else {
            let top = self.width * FINE_BUCKETS as u64;
            let k = (63 - (dt / top).leading_zeros()) as usize;
            self.coarse[k.min(COARSE - 1)] += 1;
        }
    }

    /// `(lower edge, width, count)` of every non-empty bucket, in order.
    fn buckets(&self) -> Vec<(f64, f64, u64)> {
        let mut v = Vec::new();
        let w = self.width as f64;
        for (i, &c) in self.fine.iter().enumerate() {
            if c > 0 {
                v.push((i as f64 * w, w, c as u64));
            }
        }
        let top = w * FINE_BUCKETS as f64;
        for (k, &c) in self.coarse.iter().enumerate() {
            if c > 0 {
                let lo = top * (1u64 << k) as f64;
                v.push((lo, lo, c));
            }
        }
        v
    }

    fn report(&self) -> IdStats {
        let n_dt = self.count.saturating_sub(1).saturating_sub(self.backwards);
        let span = self.last.saturating_sub(self.first);
        let rate_hz = if span > 0 && self.count > 1 {
            (self.count - 1) as f64 / (span as f64 * 1e-9)
        } else {
            0.0
        };
        let mut s = IdStats {
            id: self.id,
            extended: self.extended,
            name: None,
            dlc: self.dlc,
            count: self.count,
            last_t: Timestamp(self.last).as_secs_f64(),
            rate_hz,
            period_ms: None,
            jitter_p50_us: None,
            jitter_p99_us: None,
            jitter_max_us: None,
            gaps: 0,
            max_gap_ms: None,
            max_gap_at: None,
            backwards: self.backwards,
            e2e: self.e2e,
            crc_errors: self.crc_errors,
            repeated: self.repeated,
            counter_jumps: self.jumps,
            lost: self.lost,
            bad_length: self.bad_length,
        };
        if n_dt == 0 {
            return s;
        }
        // (deviation-able value, count) pairs: exact warm-up samples, or bucket midpoints.
        let (median, points): (f64, Vec<(f64, u64)>) = if self.width == 0 {
            let mut w: Vec<u64> = self.warm[..self.nwarm].to_vec();
            w.sort_unstable();
            let n = w.len();
            let med = if n % 2 == 1 {
                w[n / 2] as f64
            } else {
                (w[n / 2 - 1] as f64 + w[n / 2] as f64) / 2.0
            };
            (med, w.iter().map(|&x| (x as f64, 1)).collect())
        } else {
            let b = self.buckets();
            let total: u64 = b.iter().map(|x| x.2).sum();
            let rank = total.div_ceil(2).max(1);
            let mut acc = 0;
            let mut med = 0.0;
            for &(lo, w, c) in &b {
                acc += c;
                if acc >= rank {
                    med = rep(lo, w);
                    break;
                }
            }
            let med = med.clamp(self.min_dt as f64, self.max_dt as f64);
            (med, b.iter().map(|&(lo, w, c)| (rep(lo, w), c)).collect())
        };
        let threshold = 1.5 * median;
        let mut gaps = 0u64;
        if self.width == 0 {
            gaps = points.iter().filter(|p| p.0 > threshold).count() as u64;
        } else {
            for (lo, w, c) in self.buckets() {
                if lo >= threshold {
                    gaps += c;
                } else if lo + w > threshold {
                    gaps += (c as f64 * (lo + w - threshold) / w).round() as u64;
                }
            }
        }
        if self.max_dt as f64 > threshold {
            gaps = gaps.max(1);
        } else {
            gaps = 0;
        }
        let mut dev: Vec<(f64, u64)> = points.iter().map(|&(x, c)| ((x - median).abs(), c)).collect();
        dev.sort_by(|a, b| a.0.total_cmp(&b.0));
        let total: u64 = dev.iter().map(|d| d.1).sum();
        let q = |q: f64| -> f64 {
            let rank = ((q * total as f64).ceil() as u64).clamp(1, total);
            let mut acc = 0;
            for &(d, c) in &dev {
                acc += c;
                if acc >= rank {
                    return d;
                }
            }
            dev.last().map(|d| d.0).unwrap_or(0.0)
        };
        let max_dev = (self.max_dt as f64 - median)
            .abs()
            .max((median - self.min_dt as f64).abs());
        s.period_ms = Some(median * 1e-6);
        s.jitter_p50_us = Some(q(0.5).min(max_dev) * 1e-3);
        s.jitter_p99_us = Some(q(0.99).min(max_dev) * 1e-3);
        s.jitter_max_us = Some(max_dev * 1e-3);
        s.gaps = gaps;
        if gaps > 0 {
            s.max_gap_ms = Some(self.max_dt as f64 * 1e-6);
            s.max_gap_at = Some(Timestamp(self.max_gap_end).as_secs_f64());
        }
        s
    }
}

/// The value a bucket stands for: its middle, rounded down to whole
/// microseconds, so that microsecond timestamps (candump) come out exact.
fn rep(lo: f64, w: f64) -> f64 {
    lo + ((w / 2.0) / 1000.0).floor() * 1000.0
}

/// The statistics of one id.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct IdStats {
    /// Identifier.
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// Message name from the DBC, if known.
    pub name: Option<String>,
    /// Data length of the first frame.
    pub dlc: usize,
    /// Frames.
    pub count: u64,
    /// Log time of the id's latest frame \[s\] (what an event-driven
    /// message is shown by: a rate means nothing for it).
    pub last_t: f64,
    /// `(count - 1) / (last - first)`.
    pub rate_hz: f64,
    /// Median inter-arrival time.
    pub period_ms: Option<f64>,
    /// Median of `|dt - median period|`.
    pub jitter_p50_us: Option<f64>,
    /// 99th percentile of `|dt - median period|`.
    pub jitter_p99_us: Option<f64>,
    /// Largest `|dt - median period|`.
    pub jitter_max_us: Option<f64>,
    /// Inter-arrivals over 1.5 times the median period.
    pub gaps: u64,
    /// The longest inter-arrival, when there are gaps.
    pub max_gap_ms: Option<f64>,
    /// Log time (s) at the end of the longest gap.
    pub max_gap_at: Option<f64>,
    /// Frames whose log time is before the previous frame of the id.
    pub backwards: u64,
    /// Whether E2E was checked.
    pub e2e: bool,
    /// E2E: CRC wrong.
    pub crc_errors: u64,
    /// E2E: alive counter repeated.
    pub repeated: u64,
    /// E2E: alive counter jumped.
    pub counter_jumps: u64,
    /// E2E: frames lost in those jumps.
    pub lost: u64,
    /// E2E frames too short to carry a CRC and counter.
    pub bad_length: u64,
}

impl IdStats {
    /// CRC errors, repeats and jumps.
    pub fn e2e_errors(&self) -> u64 {
        self.crc_errors + self.repeated + self.counter_jumps + self.bad_length
    }
}

/// The whole report.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StatsReport {
    /// Per id, ordered by id.
    pub ids: Vec<IdStats>,
    /// Frames of all kinds.
    pub frames: u64,
    /// Error frames (not in `ids`).
    pub error_frames: u64,
    /// Frames of ids beyond [`MAX_IDS`].
    pub other_frames: u64,
    /// Log time of the first and last frame (s).
    pub first_t: f64,
    /// See `first_t`.
    pub last_t: f64,
    /// `last_t - first_t`.
    pub duration_s: f64,
    /// Bits of all frames as canbusload counts them.
    pub bits: u64,
    /// Bit rate the load is computed for.
    pub bitrate: u32,
    /// `bits / duration / bitrate`, percent.
    pub load_percent: f64,
    /// Highest load over one-second windows of log time, percent.
    pub peak_load_percent: f64,
}

/// The streaming accumulator of a whole log.
pub struct LogStats {
    index_std: Box<[u32; 2048]>,
    index_ext: HashMap<u32, u32>,
    ids: Vec<IdAccumulator>,
    e2e_std: Box<[bool; 2048]>,
    checker: E2eChecker,
    stuffing: Stuffing,
    bitrate: u32,
    frames: u64,
    error_frames: u64,
    other_frames: u64,
    first: Option<u64>,
    last: u64,
    bits: u64,
    window_start: u64,
    window_bits: u64,
    last_window_bits: u64,
    peak_window_bits: u64,
}

const NONE: u32 = u32::MAX;

impl LogStats {
    /// Statistics for a bus of `bitrate` bit/s, frames counted with `stuffing`.
    pub fn new(bitrate: u32, stuffing: Stuffing) -> Self {
        LogStats {
            index_std: Box::new([NONE; 2048]),
            index_ext: HashMap::new(),
            ids: Vec::new(),
            e2e_std: Box::new([false; 2048]),
            checker: E2eChecker::new(),
            stuffing,
            bitrate: bitrate.max(1),
            frames: 0,
            error_frames: 0,
            other_frames: 0,
            first: None,
            last: 0,
            bits: 0,
            window_start: 0,
            window_bits: 0,
            last_window_bits: 0,
            peak_window_bits: 0,
        }
    }

    /// Checks E2E protection (CRC at byte 0, counter in byte 1) of this standard id.
    pub fn set_e2e(&mut self, id: u32) {
        if let Some(e) = self.e2e_std.get_mut(id as usize) {
            *e = true;
        }
    }

    /// The bus load of the last complete one-second window of log time before
    /// `now` (percent of the bit rate): the bits of the window that ended
    /// last, or of the current one when `now` is a whole window past it (no
    /// frames since: 0 %). `None` before the first full window has passed.
    pub fn recent_load_percent(&self, now: Timestamp) -> Option<f64> {
        let now = now.as_nanos();
        self.first?;
        let pct = |bits: u64| bits as f64 / self.bitrate as f64 * 100.0;
        if windows_passed(self.window_start, 2, now) {
            Some(0.0)
        } else if windows_passed(self.window_start, 1, now) {
            Some(pct(self.window_bits))
        } else if windows_passed(self.first.unwrap_or(0), 1, self.window_start) {
            Some(pct(self.last_window_bits))
        } else {
            None
        }
    }

    /// Adds one frame seen at `t`.
    pub fn add(&mut self, t: Timestamp, frame: &Frame) {
        let t = t.as_nanos();
        self.frames += 1;
        let first = *self.first.get_or_insert(t);
        if self.frames == 1 {
            self.window_start = first;
        }
        self.last = self.last.max(t);
        let bits = frame_bits(frame.len(), frame.extended, self.stuffing) as u64;
        self.bits += bits;
        if windows_passed(self.window_start, 1, t) {
            self.peak_window_bits = self.peak_window_bits.max(self.window_bits);
            // The window just ended was the last complete one only when the
            // frame falls in the window right after it.
            self.last_window_bits = if !windows_passed(self.window_start, 2, t) {
                self.window_bits
            } else {
                0
            };
            self.window_bits = 0;
            self.window_start += (t - self.window_start) / WINDOW_NS * WINDOW_NS;
        }
        self.window_bits += bits;
        if frame.kind == FrameKind::Error {
            self.error_frames += 1;
            return;
        }
        let ix = if !frame.extended && frame.id < 2048 {
            self.index_std[frame.id as usize]
        } else {
            self.index_ext.get(&frame.id).copied().unwrap_or(NONE)
        };
        let ix = if ix == NONE {
            if self.ids.len() >= MAX_IDS {
                self.other_frames += 1;
                return;
            }
            let ix = self.ids.len() as u32;
            let mut acc = IdAccumulator::new(frame.id, frame.extended, t, frame.len());
            acc.e2e = !frame.extended && self.e2e_std.get(frame.id as usize).copied().unwrap_or(false);
            self.ids.push(acc);
            if !frame.extended && frame.id < 2048 {
                self.index_std[frame.id as usize] = ix;
            } else {
                self.index_ext.insert(frame.id, ix);
            }
            ix
        } else {
            ix
        };
        let acc = &mut self.ids[ix as usize];
        if acc.count > 0 {
            if t >= acc.last {
                let dt = t - acc.last;
                acc.last = t;
                acc.add_dt(dt, t);
            } else {
                acc.backwards += 1;
            }
        }
        acc.count += 1;
        if acc.e2e && frame.is_data() {
            if frame.len() < 2 {
                acc.bad_length += 1;
            } else {
                match self.checker.check(frame.id, frame.data()) {
                    E2eStatus::Ok => {}
                    E2eStatus::CrcError => acc.crc_errors += 1,
                    E2eStatus::Repeated | E2eStatus::Stale => acc.repeated += 1,
                    E2eStatus::CounterJump { lost } => {
                        acc.jumps += 1;
                        acc.lost += lost as u64;
                    }
                }
            }
        }
    }

    /// The report; `name` gives message names for ids.
    pub fn finish(self, name: impl Fn(u32, bool) -> Option<String>) -> StatsReport {
        self.report(name)
    }

    /// The report of the frames added so far, leaving the accumulator as it
    /// is (for running summaries of a live stream); [`finish`](Self::finish)
    /// gives the same report.
    pub fn report(&self, name: impl Fn(u32, bool) -> Option<String>) -> StatsReport {
        let peak_window_bits = self.peak_window_bits.max(self.window_bits);
        let mut ids: Vec<IdStats> = self
            .ids
            .iter()
            .map(|a| {
                let mut s = a.report();
                s.name = name(a.id, a.extended);
                s
            })
            .collect();
        ids.sort_by_key(|s| (s.extended, s.id));
        let first = self.first.unwrap_or(0);
        let duration = self.last.saturating_sub(first) as f64 * 1e-9;
        let load = if duration > 0.0 {
            self.bits as f64 / duration / self.bitrate as f64 * 100.0
        } else {
            0.0
        };
        // A log shorter than a window has no full window: use its average.
        let peak = if duration >= 1.0 {
            peak_window_bits as f64 / self.bitrate as f64 * 100.0
        } else {
            load
        };
        StatsReport {
            ids,
            frames: self.frames,
            error_frames: self.error_frames,
            other_frames: self.other_frames,
            first_t: Timestamp(first).as_secs_f64(),
            last_t: Timestamp(self.last).as_secs_f64(),
            duration_s: duration,
            bits: self.bits,
            bitrate: self.bitrate,
            load_percent: load,
            peak_load_percent: peak,
        }
    }
}
