//! The jitter benchmark's percentile helper (`benches/jitter/stats.rs`) on
//! sample sets whose percentiles are known.

#[path = "../../benches/jitter/stats.rs"]
mod stats;

use stats::{Summary, percentile, summarize};

#[test]
fn nearest_rank_percentiles_of_one_to_a_hundred() {
    let sorted: Vec<u64> = (1..=100).collect();
    assert_eq!(percentile(&sorted, 500), 50);
    assert_eq!(percentile(&sorted, 990), 99);
    assert_eq!(percentile(&sorted, 1000), 100);
    assert_eq!(percentile(&sorted, 0), 1);
    // 7 % of 100 is rank 7 exactly (a float 0.07 * 100 would round up to 8).
    assert_eq!(percentile(&sorted, 70), 7);
}

#[test]
fn percentiles_of_a_small_set_round_the_rank_up() {
    let sorted = [10, 20, 30, 40];
    assert_eq!(percentile(&sorted, 500), 20);
    assert_eq!(percentile(&sorted, 510), 30);
    assert_eq!(percentile(&sorted, 990), 40);
    assert_eq!(percentile(&[], 500), 0);
}

#[test]
fn summarize_sorts_and_counts_the_samples_above_the_threshold() {
    let mut samples = vec![2_500, 40, 1_000, 7, 1_001, 300];
    let s = summarize(&mut samples, 1_000);
    assert_eq!(samples, [7, 40, 300, 1_000, 1_001, 2_500]);
    assert_eq!(
        s,
        Summary {
            count: 6,
            p50_ns: 300,
            p99_ns: 2_500,
            max_ns: 2_500,
            late: 2,
        }
    );
    assert_eq!(
        summarize(&mut [], 1_000),
        Summary {
            count: 0,
            p50_ns: 0,
            p99_ns: 0,
            max_ns: 0,
            late: 0
        }
    );
}
