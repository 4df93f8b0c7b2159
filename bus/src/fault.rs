//! A fault-injecting wrapper over any [`Bus`]: drops, delays, duplicates,
//! bit flips and reordering, drawn from a seeded ChaCha generator so that a
//! seed and the same input frames give the same faults every run.
//!
//! ```
//! use srx_bus::fault::{Direction, FaultConfig, FaultyBus};
//! use srx_bus::mem::MemBus;
//! use srx_bus::{Bus, ManualClock};
//! use std::sync::Arc;
//! let bus = MemBus::new("faults-doc", Arc::new(ManualClock::default()));
//! let cfg = FaultConfig { drop: 0.05, flip: 0.01, direction: Direction::Recv, ..FaultConfig::default() };
//! let mut ecu_side = FaultyBus::new(bus.endpoint(), cfg, 42).unwrap();
//! # let _ = ecu_side.name();
//! ```
//!
//! # Where faults apply
//!
//! [`FaultConfig::direction`] says whether the faults hit frames this
//! endpoint *receives* (the default: what a node on a noisy bus sees), frames
//! it *sends*, or both (each direction with its own generator, so the faults
//! on one side do not depend on how traffic interleaves with the other).
//! Error frames reported as [`BusError`]s pass through untouched.
//!
//! # The faults, per frame, in this order
//!
//! 1. **drop** (`drop`): the frame is lost; nothing else applies.
//! 2. **bit flip** (`flip`): one data bit, chosen uniformly, is inverted
//!    (frames without data are left alone).
//! 3. **duplicate** (`duplicate`): the frame is delivered twice in a row,
//!    both copies with the same timestamp.
//! 4. **delay** (`delay`): the frame (and its duplicate) is held back for
//!    `delay_by` of the bus clock; frames behind it overtake it. A received
//!    delayed frame carries the time it is released (`t + delay_by`).
//! 5. **reorder** (`reorder`, only if not delayed): the frame is held and
//!    delivered right after the next frame, i.e. the two swap. A received
//!    swapped frame carries the timestamp of the frame it fell behind. If no
//!    next frame comes before a receive times out, the held frame is
//!    delivered then.
//!
//! Every frame draws the same fixed set of random numbers whatever happens to
//! it, so the fault sequence depends only on the seed and the frame count.
//!
//! On the send side, held frames (delayed, reordered) go out on a later
//! [`Bus::send`] or [`Bus::recv`] call once due, or on [`FaultyBus::flush`].
//!
//! No allocation per frame: held frames live in queues allocated once.

use super::{Bus, BusError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srx_protocol::frame::{Frame, TimedFrame, Timestamp};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Frames held back (delayed or reordered) at most, per direction; beyond
/// this the oldest held frame is released early.
pub const MAX_HELD: usize = 256;

/// Which frames the faults hit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Direction {
    /// Frames this endpoint receives.
    #[default]
    Recv,
    /// Frames this endpoint sends.
    Send,
    /// Both, each with its own random stream.
    Both,
}

/// Fault probabilities (each 0.0..=1.0, per frame) and parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultConfig {
    /// Probability a frame is lost.
    pub drop: f64,
    /// Probability a frame is delivered twice.
    pub duplicate: f64,
    /// Probability one data bit of a frame is inverted.
    pub flip: f64,
    /// Probability a frame swaps places with the next one.
    pub reorder: f64,
    /// Probability a frame is held back for `delay_by`.
    pub delay: f64,
    /// How long a delayed frame is held (bus clock).
    pub delay_by: Duration,
    /// Which frames the faults hit.
    pub direction: Direction,
    /// Only frames with these ids are faulted (empty: all frames). Other
    /// frames pass unchanged but still draw their random numbers.
    pub only_ids: Vec<u32>,
}

impl Default for FaultConfig {
    /// No faults, receive side, 5 ms delay when delays are switched on.
    fn default() -> Self {
        FaultConfig {
            drop: 0.0,
            duplicate: 0.0,
            flip: 0.0,
            reorder: 0.0,
            delay: 0.0,
            delay_by: Duration::from_millis(5),
            direction: Direction::Recv,
            only_ids: Vec::new(),
        }
    }
}

/// A fault configuration that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultConfigError {
    /// A probability outside 0..=1 (or NaN).
    #[error("fault probability '{name}' is {value}: it must be between 0 and 1")]
    BadProbability {
        /// The [`FaultConfig`] field, e.g. `drop`.
        name: &'static str,
        /// The value it has.
        value: f64,
    },
}

impl FaultConfig {
    /// Check that every probability is in 0..=1.
    pub fn validate(&self) -> Result<(), FaultConfigError> {
        for (name, value) in [
            ("drop", self.drop),
            ("duplicate", self.duplicate),
            ("flip", self.flip),
            ("reorder", self.reorder),
            ("delay", self.delay),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(FaultConfigError::BadProbability { name, value });
            }
        }
        Ok(())
    }
}

/// How many frames met each fault, for one direction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// Frames that went through the fault stage.
    pub frames: u64,
    /// Frames lost.
    pub dropped: u64,
    /// Frames delivered twice.
    pub duplicated: u64,
    /// Frames with one data bit inverted.
    pub flipped: u64,
    /// Frames that swapped places with the next one.
    pub reordered: u64,
    /// Frames held back for `delay_by`.
    pub delayed: u64,
}

/// What the dice said for one frame.
struct Decision {
    drop: bool,
    flip_bit: Option<u32>,
    duplicate: bool,
    delay: bool,
    reorder: bool,
}

/// One direction's generator, holding areas and counters.
struct Stage {
    rng: ChaCha8Rng,
    stats: FaultStats,
    /// Delayed frames with their release time (FIFO: one fixed delay).
    delayed: VecDeque<(Timestamp, TimedFrame)>,
    /// Frames waiting to fall in behind the next frame.
    behind: VecDeque<TimedFrame>,
}

impl Stage {
    fn new(seed: u64) -> Self {
        Stage {
            rng: ChaCha8Rng::seed_from_u64(seed),
            stats: FaultStats::default(),
            delayed: VecDeque::with_capacity(MAX_HELD),
            behind: VecDeque::with_capacity(4),
        }
    }

    fn decide(&mut self, cfg: &FaultConfig, frame: &Frame) -> Decision {
        // Always the same draws, in the same order.
        let u_drop: f64 = self.rng.random();
        let u_flip: f64 = self.rng.random();
        let bit: u32 = self.rng.random();
        let u_dup: f64 = self.rng.random();
        let u_delay: f64 = self.rng.random();
        let u_reorder: f64 = self.rng.random();
        self.stats.frames += 1;
        if !cfg.only_ids.is_empty() && !cfg.only_ids.contains(&frame.id) {
            return Decision {
                drop: false,
                flip_bit: None,
                duplicate: false,
                delay: false,
                reorder: false,
            };
        }
        let nbits = (frame.data().len() * 8) as u32;
        let d = Decision {
            drop: u_drop < cfg.drop,
            flip_bit: (u_flip < cfg.flip && nbits > 0).then_some(bit % nbits.max(1)),
            duplicate: u_dup < cfg.duplicate,
            delay: u_delay < cfg.delay,
            reorder: u_delay >= cfg.delay && u_reorder < cfg.reorder,
        };
        if d.drop {
            self.stats.dropped += 1;
            return Decision {
                drop: true,
                flip_bit: None,
                duplicate: false,
                delay: false,
                reorder: false,
            };
        }
        self.stats.flipped += d.flip_bit.is_some() as u64;
        self.stats.duplicated += d.duplicate as u64;
        self.stats.delayed += d.delay as u64;
        self.stats.reordered += d.reorder as u64;
        d
    }

    /// Run one frame through the faults; frames ready to go out now are
    /// passed to `out` in order.
    fn process(&mut self, cfg: &FaultConfig, mut tf: TimedFrame, now: Timestamp, out: &mut impl FnMut(TimedFrame)) {
        let d = self.decide(cfg, &tf.frame);
        if d.drop {
            return;
        }
        if let Some(bit) = d.flip_bit {
            let data = tf.frame.data_mut();
            data[(bit / 8) as usize] ^= 0x80 >> (bit % 8);
        }
        let copies = if d.duplicate { 2 } else { 1 };
        if d.delay {
            let release = Timestamp(now.0.saturating_add(cfg.delay_by.as_nanos() as u64));
            for _ in 0..copies {
                if self.delayed.len() == MAX_HELD {
                    if let Some((_, old)) = self.delayed.pop_front() {
                        out(old);
                    }
                }
                self.delayed.push_back((release, tf));
            }
            return;
        }
        if d.reorder {
            for _ in 0..copies {
                if self.behind.len() == MAX_HELD {
                    if let Some(old) = self.behind.pop_front() {
                        out(old);
                    }
                }
                self.behind.push_back(tf);
            }
            return;
        }
        for _ in 0..copies {
            out(tf);
        }
        // Frames that were waiting fall in behind this one.
        while let Some(mut held) = self.behind.pop_front() {
            held.t = held.t.max(tf.t);
            out(held);
        }
    }

    /// Release delayed frames that are due at `now`.
    fn due(&mut self, now: Timestamp, out: &mut impl FnMut(TimedFrame)) {
        while let Some(&(release, _)) = self.delayed.front() {
            if release > now {
                break;
            }
            if let Some((release, mut tf)) = self.delayed.pop_front() {
                tf.t = tf.t.max(release);
                out(tf);
            }
        }
    }

    fn next_release(&self) -> Option<Timestamp> {
        self.delayed.front().map(|&(r, _)| r)
    }
}

/// A [`Bus`] that injects faults into another. See the [module docs](self).
pub struct FaultyBus<B: Bus> {
    inner: B,
    cfg: FaultConfig,
    recv_stage: Stage,
    send_stage: Stage,
    /// Received frames ready to hand out.
    ready: VecDeque<TimedFrame>,
}

impl<B: Bus> FaultyBus<B> {
    /// Wrap `inner`; `seed` fixes the fault sequence.
    pub fn new(inner: B, cfg: FaultConfig, seed: u64) -> Result<Self, FaultConfigError> {
        cfg.validate()?;
        Ok(FaultyBus {
            inner,
            cfg,
            recv_stage: Stage::new(seed),
            // A different stream for the other direction.
            send_stage: Stage::new(seed ^ 0x5EED_0F5E_7D00_0001),
            ready: VecDeque::with_capacity(2 * MAX_HELD + 8),
        })
    }

    /// Faults met by received frames so far.
    pub fn recv_stats(&self) -> FaultStats {
        self.recv_stage.stats
    }

    /// Faults met by sent frames so far.
    pub fn send_stats(&self) -> FaultStats {
        self.send_stage.stats
    }

    /// The configuration.
    pub fn config(&self) -> &FaultConfig {
        &self.cfg
    }

    /// The wrapped bus.
    pub fn inner(&self) -> &B {
        &self.inner
    }

    /// The wrapped bus, mutably (frames sent on it bypass the faults).
    pub fn inner_mut(&mut self) -> &mut B {
        &mut self.inner
    }

    /// Unwrap; frames still held are lost.
    pub fn into_inner(self) -> B {
        self.inner
    }

    /// Send every held frame now (delayed or waiting to be reordered), in
    /// the order they were held.
    pub fn flush(&mut self) -> Result<(), BusError> {
        let FaultyBus { inner, send_stage, .. } = self;
        while let Some((_, tf)) = send_stage.delayed.pop_front() {
            inner.send(&tf.frame)?;
        }
        while let Some(tf) = send_stage.behind.pop_front() {
            inner.send(&tf.frame)?;
        }
        Ok(())
    }

    fn faults_on_send(&self) -> bool {
        matches!(self.cfg.direction, Direction::Send | Direction::Both)
    }

    fn faults_on_recv(&self) -> bool {
        matches!(self.cfg.direction, Direction::Recv | Direction::Both)
    }

    /// Send delayed frames that are due.
    fn pump_send(&mut self) -> Result<(), BusError> {
        let now = self.inner.now();
        let FaultyBus { inner, send_stage, .. } = self;
        let mut result = Ok(());
        send_stage.due(now, &mut |tf| {
            if result.is_ok() {
                result = inner.send(&tf.frame);
            }
        });
        result
    }
}

impl<B: Bus> Bus for FaultyBus<B> {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if !self.faults_on_send() {
            return self.inner.send(frame);
        }
        self.pump_send()?;
        let now = self.inner.now();
        let tf = TimedFrame { t: now, frame: *frame };
        let FaultyBus {
            inner, cfg, send_stage, ..
        } = self;
        let mut result = Ok(());
        send_stage.process(cfg, tf, now, &mut |tf| {
            if result.is_ok() {
                result = inner.send(&tf.frame);
            }
        });
        result
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        if self.faults_on_send() {
            self.pump_send()?;
        }
        if !self.faults_on_recv() {
            return self.inner.recv(timeout);
        }
        let start = Instant::now();
        loop {
            let now = self.inner.now();
            let FaultyBus { recv_stage, ready, .. } = self;
            recv_stage.due(now, &mut |tf| ready.push_back(tf));
            if let Some(tf) = self.ready.pop_front() {
                return Ok(Some(tf));
            }
            let left = timeout.saturating_sub(start.elapsed());
            let wait = match self.recv_stage.next_release() {
                Some(r) => left.min(Duration::from_nanos(r.0.saturating_sub(now.0))),
                None => left,
            };
            match self.inner.recv(wait)? {
                Some(tf) => {
                    let now = self.inner.now();
                    let FaultyBus {
                        cfg, recv_stage, ready, ..
                    } = self;
                    recv_stage.process(cfg, tf, now, &mut |tf| ready.push_back(tf));
                }
                None => {
                    if start.elapsed() >= timeout {
                        // Nothing came to swap with: the held frame goes now.
                        if let Some(tf) = self.recv_stage.behind.pop_front() {
                            return Ok(Some(tf));
                        }
                        return Ok(None);
                    }
                }
            }
        }
    }

    fn name(&self) -> &str {
        self.inner.name()
    }

    fn now(&self) -> Timestamp {
        self.inner.now()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mem::{MemBus, MemEndpoint};
    use crate::{Clock, ManualClock};
    use std::sync::Arc;

    const N: usize = 20_000;

    fn frame(i: usize) -> Frame {
        Frame::new(0x100 + (i % 4) as u32, &(i as u64).to_le_bytes()).unwrap()
    }

    fn seq(f: &Frame) -> u64 {
        let mut b = [0u8; 8];
        b.copy_from_slice(f.data());
        u64::from_le_bytes(b)
    }

    /// Send N numbered frames from a clean endpoint and read them all through
    /// a faulty receiver.
    fn run(cfg: FaultConfig, seed: u64) -> (Vec<TimedFrame>, FaultStats) {
        let clock = ManualClock::new(Timestamp(1_000_000));
        let dyn_clock: Arc<dyn Clock> = Arc::new(clock.clone());
        let bus = MemBus::with_queue_len("fault-test", dyn_clock, N + 10);
        let mut tx = bus.endpoint();
        let mut rx = FaultyBus::new(bus.endpoint(), cfg, seed).unwrap();
        for i in 0..N {
            clock.advance(Duration::from_micros(100));
            tx.send(&frame(i)).unwrap();
        }
        let mut got = Vec::new();
        while let Some(tf) = rx.recv(Duration::ZERO).unwrap() {
            got.push(tf);
        }
        (got, rx.recv_stats())
    }

    /// `run` with one fault set by `set` on an otherwise clean config.
    fn run_with(set: impl FnOnce(&mut FaultConfig), seed: u64) -> (Vec<TimedFrame>, FaultStats) {
        let mut cfg = FaultConfig::default();
        set(&mut cfg);
        run(cfg, seed)
    }

    fn near(count: u64, p: f64) -> bool {
        let expected = p * N as f64;
        let sd = (N as f64 * p * (1.0 - p)).sqrt();
        (count as f64 - expected).abs() <= 5.0 * sd
    }

    #[test]
    fn no_faults_passes_everything_unchanged() {
        let (got, stats) = run(FaultConfig::default(), 1);
        assert_eq!(got.len(), N);
        assert!(got.iter().enumerate().all(|(i, tf)| tf.frame == frame(i)));
        assert_eq!(stats.frames, N as u64);
    }

    #[test]
    fn drops_happen_at_about_their_rate() {
        let (got, stats) = run_with(|c| c.drop = 0.1, 7);
        let lost = N - got.len();
        assert_eq!(lost as u64, stats.dropped);
        assert!(near(stats.dropped, 0.1), "dropped {}", stats.dropped);
        // What survives is in order.
        assert!(got.windows(2).all(|w| seq(&w[0].frame) < seq(&w[1].frame)));
    }

    #[test]
    fn duplicates_happen_at_about_their_rate_and_follow_the_original() {
        let (got, stats) = run_with(|c| c.duplicate = 0.05, 8);
        assert_eq!(got.len(), N + stats.duplicated as usize);
        assert!(near(stats.duplicated, 0.05), "duplicated {}", stats.duplicated);
        let pairs = got.windows(2).filter(|w| w[0] == w[1]).count();
        assert_eq!(pairs as u64, stats.duplicated);
    }

    #[test]
    fn bit_flips_change_exactly_one_bit_at_about_their_rate() {
        let (got, stats) = run_with(|c| c.flip = 0.02, 9);
        assert_eq!(got.len(), N);
        let mut flipped = 0;
        for (i, tf) in got.iter().enumerate() {
            let diff = seq(&tf.frame) ^ i as u64;
            if diff != 0 {
                assert_eq!(diff.count_ones(), 1, "frame {i}");
                flipped += 1;
            }
        }
        assert_eq!(flipped, stats.flipped);
        assert!(near(stats.flipped, 0.02), "flipped {}", stats.flipped);
    }

    #[test]
    fn reordering_swaps_neighbours_at_about_its_rate_and_loses_nothing() {
        let (got, stats) = run_with(|c| c.reorder = 0.05, 10);
        assert_eq!(got.len(), N);
        let mut seen: Vec<u64> = got.iter().map(|tf| seq(&tf.frame)).collect();
        let inversions = seen.windows(2).filter(|w| w[0] > w[1]).count();
        assert!(inversions as u64 <= stats.reordered);
        assert!(near(stats.reordered, 0.05), "reordered {}", stats.reordered);
        // Timestamps never go back for a receiver.
        assert!(got.windows(2).all(|w| w[0].t <= w[1].t));
        seen.sort_unstable();
        assert!(seen.iter().enumerate().all(|(i, &s)| s == i as u64));
    }

    #[test]
    fn delayed_frames_wait_for_the_bus_clock_and_carry_their_release_time() {
        let clock = ManualClock::new(Timestamp(0));
        let dyn_clock: Arc<dyn Clock> = Arc::new(clock.clone());
        let bus = MemBus::new("fault-delay", dyn_clock);
        let mut tx = bus.endpoint();
        let cfg = FaultConfig {
            delay: 1.0,
            delay_by: Duration::from_millis(5),
            ..Default::default()
        };
        let mut rx = FaultyBus::new(bus.endpoint(), cfg, 3).unwrap();
        tx.send(&frame(0)).unwrap();
        assert_eq!(rx.recv(Duration::ZERO).unwrap(), None, "held back");
        clock.advance(Duration::from_millis(4));
        assert_eq!(rx.recv(Duration::ZERO).unwrap(), None, "still held");
        clock.advance(Duration::from_millis(1));
        let tf = rx.recv(Duration::ZERO).unwrap().unwrap();
        assert_eq!(tf.frame, frame(0));
        assert_eq!(tf.t, Timestamp(5_000_000));
        assert_eq!(rx.recv_stats().delayed, 1);
    }

    #[test]
    fn delays_happen_at_about_their_rate() {
        // Zero delay: a delayed frame is due at once but still counted.
        let cfg = FaultConfig {
            delay: 0.1,
            delay_by: Duration::ZERO,
            ..Default::default()
        };
        let (got, stats) = run(cfg, 11);
        assert_eq!(got.len(), N);
        assert!(near(stats.delayed, 0.1), "delayed {}", stats.delayed);
    }

    #[test]
    fn a_seed_reproduces_the_same_faults_and_another_seed_does_not() {
        let cfg = FaultConfig {
            drop: 0.05,
            duplicate: 0.05,
            flip: 0.05,
            reorder: 0.05,
            ..Default::default()
        };
        let (a, sa) = run(cfg.clone(), 1234);
        let (b, sb) = run(cfg.clone(), 1234);
        let (c, _) = run(cfg, 1235);
        assert_eq!(a, b);
        assert_eq!(sa, sb);
        assert_ne!(a, c);
    }

    #[test]
    fn send_side_faults_hit_what_the_others_receive() {
        let clock: Arc<dyn Clock> = Arc::new(ManualClock::default());
        let bus = MemBus::with_queue_len("fault-send", clock, N + 10);
        let cfg = FaultConfig {
            drop: 0.2,
            direction: Direction::Send,
            ..Default::default()
        };
        let mut tx = FaultyBus::new(bus.endpoint(), cfg, 5).unwrap();
        let mut rx: MemEndpoint = bus.endpoint();
        for i in 0..N {
            tx.send(&frame(i)).unwrap();
        }
        tx.flush().unwrap();
        let mut n = 0u64;
        while rx.recv(Duration::ZERO).unwrap().is_some() {
            n += 1;
        }
        assert_eq!(n, N as u64 - tx.send_stats().dropped);
        assert!(near(tx.send_stats().dropped, 0.2));
        assert_eq!(tx.recv_stats().frames, 0, "receive side untouched");
    }

    #[test]
    fn send_side_reorder_goes_out_behind_the_next_frame() {
        let clock: Arc<dyn Clock> = Arc::new(ManualClock::default());
        let bus = MemBus::new("fault-send-reorder", clock);
        let cfg = FaultConfig {
            reorder: 1.0,
            direction: Direction::Send,
            only_ids: vec![0x100],
            ..Default::default()
        };
        let mut tx = FaultyBus::new(bus.endpoint(), cfg, 5).unwrap();
        let mut rx = bus.endpoint();
        tx.send(&frame(0)).unwrap(); // id 0x100: held
        tx.send(&frame(1)).unwrap(); // id 0x101: passes, then 0 behind it
        let ids: Vec<u64> = std::iter::from_fn(|| rx.recv(Duration::ZERO).unwrap())
            .map(|tf| seq(&tf.frame))
            .collect();
        assert_eq!(ids, vec![1, 0]);
    }

    #[test]
    fn probabilities_outside_0_1_are_refused() {
        let clock: Arc<dyn Clock> = Arc::new(ManualClock::default());
        let bus = MemBus::new("fault-bad", clock);
        for cfg in [
            FaultConfig {
                drop: 1.5,
                ..Default::default()
            },
            FaultConfig {
                flip: -0.1,
                ..Default::default()
            },
            FaultConfig {
                delay: f64::NAN,
                ..Default::default()
            },
        ] {
            let e = FaultyBus::new(bus.endpoint(), cfg, 0).err().unwrap();
            assert!(e.to_string().contains("must be between 0 and 1"), "{e}");
        }
    }
}
