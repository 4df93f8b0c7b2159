//! Per-run statistics: period jitter, compute time, late and missed cycles,
//! E2E errors per id. Fixed-size, allocation-free: the loop updates them in
//! place every cycle; [`RunStats`]'s `Display` prints the end-of-run summary.

use crate::wire::{E2eError, SensorId};
use std::fmt;

/// Number of buckets of a [`Histogram`].
pub const HIST_BUCKETS: usize = 4096;

/// A histogram of durations with 1 microsecond buckets from 0 to 4.095 ms and
/// an overflow bucket; min, max and sum are exact. No allocation.
#[derive(Clone, Debug)]
pub struct Histogram {
    buckets: [u32; HIST_BUCKETS],
    overflow: u32,
    count: u64,
    sum_ns: u128,
    min_ns: u64,
    max_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            buckets: [0; HIST_BUCKETS],
            overflow: 0,
            count: 0,
            sum_ns: 0,
            min_ns: u64::MAX,
            max_ns: 0,
        }
    }
}

impl Histogram {
    /// Add one sample \[ns\].
    pub fn record(&mut self, ns: u64) {
        let us = (ns / 1000) as usize;
        match self.buckets.get_mut(us) {
            Some(b) => *b = b.saturating_add(1),
            None => self.overflow = self.overflow.saturating_add(1),
        }
        self.count += 1;
        self.sum_ns += ns as u128;
        self.min_ns = self.min_ns.min(ns);
        self.max_ns = self.max_ns.max(ns);
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }
    /// Largest sample \[ns\] (0 when empty).
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }
    /// Samples of at least `ns` (to the 1 us bucket below `ns`; the
    /// overflow bucket counts for every `ns` beyond the buckets).
    pub fn count_at_least_ns(&self, ns: u64) -> u64 {
        let from = (ns / 1000) as usize;
        let above: u64 = self.buckets.iter().skip(from).map(|&b| b as u64).sum();
        above + self.overflow as u64
    }
    /// Smallest sample \[ns\] (0 when empty).
    pub fn min_ns(&self) -> u64 {
        if self.count == 0 { 0 } else { self.min_ns }
    }
    /// Mean \[ns\] (0 when empty).
    pub fn mean_ns(&self) -> u64 {
        if self.count == 0 {
            0
        } else {
            (self.sum_ns / self.count as u128) as u64
        }
    }

    /// The `p`-quantile (0..=1) \[ns\], as the upper edge of its 1 us bucket
    /// (capped at the exact max); samples in the overflow bucket count as max.
    pub fn quantile_ns(&self, p: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((p.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &b) in self.buckets.iter().enumerate() {
            seen += b as u64;
            if seen >= rank {
                return ((i as u64 + 1) * 1000).min(self.max_ns);
            }
        }
        self.max_ns
    }
}

/// E2E errors of one sensor id, by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct E2eCounts {
    /// Wrong CRC.
    pub crc: u64,
    /// Wrong alive counter (late, repeated, lost).
    pub counter: u64,
    /// Wrong length.
    pub length: u64,
}

impl E2eCounts {
    /// All errors.
    pub fn total(&self) -> u64 {
        self.crc + self.counter + self.length
    }
}

/// Statistics of one run.
#[derive(Clone, Debug, Default)]
pub struct RunStats {
    /// Cycles run (Syncs sent).
    pub cycles: u64,
    /// Periods skipped because the loop overran by a whole period or more (realtime).
    pub skipped_periods: u64,
    /// |actual wake-up - period boundary| (realtime clock only).
    pub jitter: Histogram,
    /// Sync sent to TorqueCmd sent (the part of the period the controller uses).
    pub compute: Histogram,
    /// Time the law's update took.
    pub law: Histogram,
    /// Cycles whose TorqueCmd left after the collect deadline (realtime) .
    pub late: u64,
    /// Cycles in which not all sample frames arrived before the deadline.
    pub missed: u64,
    /// Sample frames that did not arrive in their cycle, per id.
    pub missing_frames: [u64; SensorId::COUNT],
    /// Valid sample frames that arrived after their cycle's deadline (not used), per id.
    pub late_frames: [u64; SensorId::COUNT],
    /// E2E errors per sample id.
    pub e2e: [E2eCounts; SensorId::COUNT],
    /// EcuStatus E2E errors: frames with a wrong CRC or length, repeated
    /// alive counters, and statuses the alive counter says were lost.
    pub status_e2e: E2eCounts,
    /// Command frames (TorqueCmd, ControllerCmd) this controller did not
    /// send, seen with authentication on (security events; the ECU refuses them).
    pub security_events: u64,
    /// Frames received in total.
    pub frames_rx: u64,
    /// Frames sent in total.
    pub frames_tx: u64,
    /// Records the sink dropped (its queue was full).
    pub records_dropped: u64,
    /// Frames meant for the controller that its bus dropped before the loop
    /// could receive them, its receive queue full (SocketCAN: the kernel's
    /// `SO_RXQ_OVFL` count): every frame the bus delivered was received and
    /// recorded, these were not. `None`: the bus cannot tell.
    pub receive_drops: Option<u64>,
    /// The last EcuStatus of the run: the ECU's own counts of rejected commands.
    pub last_ecu_status: Option<crate::wire::EcuStatus>,
}

impl RunStats {
    /// Count one EcuStatus E2E error.
    pub fn status_e2e_error(&mut self, e: E2eError) {
        let c = &mut self.status_e2e;
        match e {
            E2eError::Crc => c.crc += 1,
            E2eError::Counter { .. } | E2eError::Repeated => c.counter += 1,
            E2eError::Length { .. } => c.length += 1,
        }
    }

    /// Count one E2E error.
    pub fn e2e_error(&mut self, id: SensorId, e: E2eError) {
        let c = &mut self.e2e[id.index()];
        match e {
            E2eError::Crc => c.crc += 1,
            E2eError::Counter { .. } | E2eError::Repeated => c.counter += 1,
            E2eError::Length { .. } => c.length += 1,
        }
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

impl fmt::Display for RunStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "cycles {}  frames rx {} tx {}  late {}  missed {}  skipped periods {}  records dropped {}",
            self.cycles,
            self.frames_rx,
            self.frames_tx,
            self.late,
            self.missed,
            self.skipped_periods,
            self.records_dropped
        )?;
        if let Some(d) = self.receive_drops.filter(|&d| d > 0) {
            writeln!(
                f,
                "receive drops {d}: frames the bus dropped before the loop read them (receive queue full, SO_RXQ_OVFL); they are in no recording"
            )?;
        }
        for (name, h) in [
            ("period jitter", &self.jitter),
            ("compute (Sync->TorqueCmd)", &self.compute),
            ("law update", &self.law),
        ] {
            if h.count() == 0 {
                writeln!(f, "{name:<26} n/a")?;
            } else {
                writeln!(
                    f,
                    "{name:<26} p50 {:>8.1} us  p99 {:>8.1} us  max {:>8.1} us  (n {})",
                    us(h.quantile_ns(0.5)),
                    us(h.quantile_ns(0.99)),
                    us(h.max_ns()),
                    h.count()
                )?;
            }
        }
        if let Some(e) = self.last_ecu_status {
            writeln!(
                f,
                "ECU last reported {:?} (fault code {}, {}); it rejected commands: crc {}, counter {}, limit {}, state {}, auth {}; command timeouts {}",
                e.state,
                e.fault_code,
                crate::wire::fault_code_name(e.fault_code),
                e.rejected_crc,
                e.rejected_counter,
                e.rejected_limit,
                e.rejected_state,
                e.rejected_auth,
                e.command_timeouts
            )?;
        }
        if self.security_events > 0 {
            writeln!(
                f,
                "security events {} (command frames this controller did not send; the ECU refuses them without the key)",
                self.security_events
            )?;
        }
        let st = self.status_e2e;
        writeln!(
            f,
            "{:<26} e2e errors {:>6} (crc {}, counter {}, length {})",
            "EcuStatus (0x300)",
            st.total(),
            st.crc,
            st.counter,
            st.length
        )?;
        for s in SensorId::ALL {
            let e = self.e2e[s.index()];
            writeln!(
                f,
                "{:<26} missing {:>6}  late {:>6}  e2e errors {:>6} (crc {}, counter {}, length {})",
                s.to_string(),
                self.missing_frames[s.index()],
                self.late_frames[s.index()],
                e.total(),
                e.crc,
                e.counter,
                e.length
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut h = Histogram::default();
        for i in 1..=100u64 {
            h.record(i * 1000 + 500);
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.quantile_ns(0.5), 51_000);
        assert_eq!(h.quantile_ns(0.99), 100_000);
        assert_eq!(h.max_ns(), 100_500);
        assert_eq!(h.min_ns(), 1_500);
        h.record(10_000_000);
        assert_eq!(h.quantile_ns(1.0), 10_000_000);
    }

    proptest! {
        #[test]
        fn quantile_is_within_a_bucket_of_the_exact_one(mut xs in proptest::collection::vec(0u64..5_000_000, 1..200), p in 0.0f64..1.0) {
            let mut h = Histogram::default();
            for &x in &xs { h.record(x); }
            xs.sort();
            let rank = ((p * xs.len() as f64).ceil() as usize).max(1);
            let exact = xs[rank - 1];
            let q = h.quantile_ns(p);
            prop_assert!(q >= exact.min(h.max_ns()));
            prop_assert!(q <= h.max_ns());
            if exact < (HIST_BUCKETS as u64) * 1000 {
                prop_assert!(q <= exact + 1000);
            }
        }
    }

    #[test]
    fn summary_names_every_sensor_id() {
        let mut s = RunStats::default();
        s.e2e_error(SensorId::PsdCamera, E2eError::Crc);
        let text = s.to_string();
        assert!(text.contains("PsdCamera (0x0A0)"));
        assert!(text.contains("e2e errors      1 (crc 1"), "{text}");
    }
}
