//! The acceptance metrics of a run: the few numbers per cycle they need
//! ([`MetricSeries`], kept by the sink in the loop), and each experiment's
//! metrics from them: the tracking error, its RMS and settling in image space
//! (experiment 1), the Cartesian error to the person's target (experiment 2).

use srx_arm::model::Vec2;
use srx_controller::record::{Region, StateRecord};

/// A run's error as the summary reports it (experiment 1's or 2's).
pub(super) struct Metrics {
    pub(super) entry_time: Option<f64>,
    pub(super) final_error: Option<f64>,
    pub(super) goal_error: Option<f64>,
    pub(super) rms_last_10s: Option<f64>,
    pub(super) settle_time: Option<f64>,
    pub(super) x_lost_last_10s: u64,
    pub(super) unit: &'static str,
}

/// One cycle as the acceptance metrics see it (from its state record, as
/// the recorder writes it).
#[derive(Clone, Copy, Debug)]
struct MetricSample {
    /// Time since the first cycle \[s\].
    t: f64,
    /// Task-space x (meaningless unless `x_valid`).
    x: [f64; 2],
    /// Whether x was measured.
    x_valid: bool,
    /// Desired x_d.
    x_d: [f64; 2],
    /// End-effector position r(q) \[m\] (the controller's kinematics).
    r: [f64; 2],
    /// The region the law was in.
    region: Region,
}

/// The few numbers per cycle the metrics need, kept by the sink in the
/// loop: allocated once for the run's cycles before it starts (a replay
/// longer than its file's duration grows it).
#[derive(Clone, Debug, Default)]
pub(super) struct MetricSeries {
    t0: Option<f64>,
    samples: Vec<MetricSample>,
}

impl MetricSeries {
    /// Room for `n` cycles.
    pub(super) fn with_capacity(n: usize) -> Self {
        MetricSeries {
            t0: None,
            samples: Vec::with_capacity(n),
        }
    }

    /// One cycle's state record `s`, the end effector at `r`.
    pub(super) fn push(&mut self, s: &StateRecord, r: Vec2) {
        let ts = s.t.as_secs_f64();
        let t0 = *self.t0.get_or_insert(ts);
        self.samples.push(MetricSample {
            t: ts - t0,
            x: s.x,
            x_valid: s.x_valid,
            x_d: s.x_d,
            r: [r[0], r[1]],
            region: s.region,
        });
    }

    fn len(&self) -> usize {
        self.samples.len()
    }
}

fn norm(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Experiment 1: image-space tracking error |x - x_d| where the camera sees the spot.
pub(super) fn tracking_metrics(tr: &MetricSeries) -> Metrics {
    let s = &tr.samples;
    // The first cycle in which being in the robot region changed from how the run started.
    let robot = |i: usize| s[i].region == Region::Robot;
    let entry = s.first().and_then(|_| (0..s.len()).position(|i| robot(i) != robot(0)));
    let entry_time = entry.map(|i| s[i].t);
    let err = |i: usize| s[i].x_valid.then(|| norm(s[i].x, s[i].x_d));
    let last = (0..tr.len()).rev().find_map(err);
    let settle_time = entry.and_then(|e| {
        (e..tr.len())
            .find(|&i| err(i).is_some_and(|v| v < 0.05))
            .map(|i| s[i].t - s[e].t)
    });
    let t_end = s.last().map_or(0.0, |x| x.t);
    let x_lost_last_10s = s.iter().filter(|x| x.t >= t_end - 10.0 && !x.x_valid).count() as u64;
    Metrics {
        entry_time,
        final_error: last,
        goal_error: None,
        rms_last_10s: rms_last(tr, 10.0, err),
        settle_time,
        x_lost_last_10s,
        unit: "V",
    }
}

/// Experiment 2: Cartesian error to the person's true target.
pub(super) fn setpoint_metrics(tr: &MetricSeries, target: [f64; 2]) -> Metrics {
    let s = &tr.samples;
    let entry = (1..tr.len()).find(|&i| s[i].region == Region::Human);
    let err = |i: usize| Some(norm(s[i].r, target));
    Metrics {
        entry_time: entry.map(|i| s[i].t),
        final_error: tr.len().checked_sub(1).and_then(err),
        // x_d is r_d here (Cartesian task space).
        goal_error: tr.len().checked_sub(1).map(|i| norm(s[i].r, s[i].x_d)),
        rms_last_10s: rms_last(tr, 10.0, err),
        settle_time: None,
        x_lost_last_10s: 0,
        unit: "m",
    }
}

fn rms_last(tr: &MetricSeries, window: f64, err: impl Fn(usize) -> Option<f64>) -> Option<f64> {
    let t_end = tr.samples.last()?.t;
    let (sum, n) = (0..tr.len())
        .filter(|&i| tr.samples[i].t >= t_end - window)
        .filter_map(&err)
        .fold((0.0, 0u64), |(s, n), e| (s + e * e, n + 1));
    (n > 0).then(|| (sum / n as f64).sqrt())
}
