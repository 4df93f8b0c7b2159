//! The statistics of the jitter benchmark: nearest-rank percentiles of a set
//! of lateness samples. Shared with `tests/it/jitter_stats.rs`, which checks
//! them on known sample sets.

/// What one case's lateness samples come to \[ns\].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// Number of samples.
    pub count: usize,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// Largest sample.
    pub max_ns: u64,
    /// Samples larger than the threshold given to [`summarize`] (one period).
    pub late: usize,
}

/// The nearest-rank percentile of `sorted` (ascending) at `per_mille`
/// (0..=1000): the smallest sample that at least `per_mille`/1000 of all
/// samples are not larger than; 0 for no samples. Integer arithmetic, so
/// e.g. p99 of 100 samples is exactly the 99th.
pub fn percentile(sorted: &[u64], per_mille: u64) -> u64 {
    let n = sorted.len() as u64;
    if n == 0 {
        return 0;
    }
    let rank = (per_mille.min(1000) * n).div_ceil(1000).max(1);
    sorted[(rank - 1) as usize]
}

/// Sort `samples` in place and summarize them; `late_above_ns` is the
/// threshold of [`Summary::late`].
pub fn summarize(samples: &mut [u64], late_above_ns: u64) -> Summary {
    samples.sort_unstable();
    Summary {
        count: samples.len(),
        p50_ns: percentile(samples, 500),
        p99_ns: percentile(samples, 990),
        max_ns: samples.last().copied().unwrap_or(0),
        late: samples.len() - samples.partition_point(|&s| s <= late_above_ns),
    }
}
