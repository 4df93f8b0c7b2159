//! The loop's sink of every run ([`AnalysisSink`]): each cycle goes to the
//! recorder, the browser person's page and the analysis from here, in the
//! loop (the metric series is reserved for the run's cycles before it starts).

use super::Analysed;
use super::PeakTorque;
use super::lyapunov::LyapunovCheck;
use super::metrics::MetricSeries;
use super::true_state::TrueStateCheck;
use srx_arm::model::{Kinematics, Vec2};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{CycleRecord, FrameDir, Outcome, RecordSink};
use srx_controller::law::ActiveRegion;
use srx_controller::record::RecorderSink;
use srx_controller::record::sink::state_record;
use srx_controller::safety::State;
use srx_controller::stats::RunStats;
use srx_driver::frame::{Frame, Timestamp};
use srx_sim_ecu::live::{ControlView, LiveHub, LiveRegion, LiveSafety};
use srx_sim_ecu::plant::Plant;
use srx_sim_ecu::{SimConfig, TruthTap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Progress of a running experiment, for a progress bar.
#[derive(Debug, Default)]
pub struct Progress {
    /// Cycles done so far.
    pub cycles: AtomicU64,
}

/// What the sink counts over every cycle.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct SinkCounts {
    /// Largest |tau| applied per joint \[N m\].
    pub(super) max_torque: [f64; 2],
    /// Cycles in the human region.
    pub(super) human_cycles: u64,
    /// Largest |Delta eps| component there.
    pub(super) human_max_eps: f64,
    /// The same beyond the entry margin's shell (f <= -c, or no x).
    pub(super) human_max_eps_beyond_margin: f64,
    /// The cycle in which the law asked for its largest torque.
    pub(super) peak: Option<PeakTorque>,
    /// Largest |f| the force sensor measured (the person's push or pull) \[N\].
    pub(super) max_force: f64,
}

/// The loop's sink of every run: the recorder (if any), plus the checks
/// and counts that need every cycle; [`Analysis::summary`](super::Analysis::summary) reads what it saw.
pub(crate) struct AnalysisSink {
    /// The recorder's sink; `None`: nothing recorded (the sweep).
    pub(super) inner: Option<RecorderSink>,
    pub(super) progress: Arc<Progress>,
    pub(super) lyapunov: LyapunovCheck,
    /// The same on the simulated plant's true state, when the run has one
    /// ([`AnalysisSink::watch_truth`]).
    pub(super) true_state: Option<TrueStateCheck>,
    pub(super) counts: SinkCounts,
    /// What the acceptance metrics need of every cycle.
    pub(super) series: MetricSeries,
    /// The controller's kinematics (for the reference's tip speed).
    pub(super) kin: Kinematics,
    /// The law's entry margin c (R-H; 0 otherwise): Delta eps may be nonzero
    /// in the human region's shell -c < f <= 0.
    pub(super) entry_margin: f64,
    /// The control period \[ns\]: cycle k is at experiment time k T.
    pub(super) period_ns: u64,
    /// Lockstep: record cycle k at k T (see `state`).
    pub(super) restamp: bool,
    /// Taken off every frame's and statistics' stamp (see
    /// [`RecordExtras::frames_absolute`](crate::demo::RecordExtras)).
    pub(super) frame_base: u64,
    /// The browser person's page, to which the controller's side of the
    /// state goes (wait-free).
    pub(crate) live: Option<Arc<LiveHub>>,
    pub(super) result: Arc<Mutex<Option<Analysed>>>,
}

impl AnalysisSink {
    /// Check (17) on the true state too, read from `tap` (the simulated
    /// ECU's, [`srx_sim_ecu::SimEcu::with_truth_tap`]): a simulated run.
    /// `cfg` and `sim_cfg` as given to [`Analysis::start`](super::Analysis::start).
    pub(crate) fn watch_truth(&mut self, tap: Arc<TruthTap>, cfg: &ControllerConfig, sim_cfg: &SimConfig) {
        // The law as the controller runs it, for evaluation only; a
        // configuration the run accepted builds it (else: no check).
        if let Ok(law) = cfg.law() {
            let plant = Plant::new(&sim_cfg.plant, sim_cfg.internal_step_s());
            self.true_state = Some(TrueStateCheck::new(tap, law, plant, cfg.period_s()));
        }
    }
}

impl RecordSink for AnalysisSink {
    fn frame(&mut self, dir: FrameDir, t: Timestamp, frame: &Frame) {
        if let Some(inner) = &mut self.inner {
            inner.frame(dir, Timestamp(t.0.saturating_sub(self.frame_base)), frame);
        }
    }
    fn state(&mut self, rec: &CycleRecord) {
        // The loop reads the bus clock just before it sends Sync(k), and this
        // demo's clock is set to k T by that Sync, so `bus_t` is (k-1) T there:
        // record cycle k at its experiment time k T (the time of its frames).
        let mut rec = *rec;
        if self.restamp {
            rec.bus_t = Timestamp(rec.cycle.saturating_mul(self.period_ns));
        }
        if let Some(inner) = &mut self.inner {
            inner.state(&rec);
        }
        let q = Vec2::new(rec.inputs.q[0], rec.inputs.q[1]);
        self.series.push(&state_record(&rec), self.kin.position(&q));
        if let Some(hub) = &self.live {
            hub.publish_control(&control_view(&rec));
        }
        let measured = self.lyapunov.observe(&rec);
        if let Some(t) = &mut self.true_state {
            t.observe(&rec, measured);
        }
        let c = &mut self.counts;
        if let Some(tau) = rec.tau_applied {
            c.max_torque = [c.max_torque[0].max(tau[0].abs()), c.max_torque[1].max(tau[1].abs())];
        }
        let force = rec.inputs.force[0].hypot(rec.inputs.force[1]);
        if force.is_finite() {
            c.max_force = c.max_force.max(force);
        }
        let d = &rec.output.diag;
        let tau = rec.output.tau;
        let peak = tau[0].abs().max(tau[1].abs());
        if tau.iter().all(|v| v.is_finite()) && c.peak.is_none_or(|p| peak > p.tau_nm[0].abs().max(p.tau_nm[1].abs())) {
            let q = Vec2::new(rec.inputs.q[0], rec.inputs.q[1]);
            let qdot_r = Vec2::new(d.qdot_r[0], d.qdot_r[1]);
            c.peak = Some(PeakTorque {
                t_s: rec.t,
                cycle: rec.cycle,
                tau_nm: tau,
                region_term_nm: d.tau_terms.region,
                damping_term_nm: d.tau_terms.damping,
                feedforward_term_nm: d.tau_terms.feedforward,
                reference_tip_speed_m_s: (self.kin.jacobian(&q) * qdot_r).norm(),
            });
        }
        // Outside the robot region: the human region, and no view of the
        // spot (the robot is passive there too).
        if d.region != ActiveRegion::Robot {
            c.human_cycles += 1;
            c.human_max_eps = c.human_max_eps.max(d.d_eps[0].abs()).max(d.d_eps[1].abs());
            // f is NaN without a spot: no x, passive by construction.
            if d.f.is_nan() || d.f <= -self.entry_margin {
                c.human_max_eps_beyond_margin = c
                    .human_max_eps_beyond_margin
                    .max(d.d_eps[0].abs())
                    .max(d.d_eps[1].abs());
            }
        }
        self.progress.cycles.store(rec.cycle, Ordering::Relaxed);
    }
    fn stats(&mut self, t: Timestamp, stats: &RunStats) {
        // The bus clock, like the frames' stamps.
        if let Some(inner) = &mut self.inner {
            inner.stats(Timestamp(t.0.saturating_sub(self.frame_base)), stats);
        }
    }
    fn finish(&mut self, stats: &RunStats, outcome: &Outcome) {
        if let Some(inner) = &mut self.inner {
            inner.finish(stats, outcome);
        }
        if let Ok(mut g) = self.result.lock() {
            *g = Some((
                self.lyapunov.clone(),
                self.counts,
                std::mem::take(&mut self.series),
                self.true_state.as_ref().map(|t| t.stats),
            ));
        }
    }
    fn dropped(&self) -> u64 {
        self.inner.as_ref().map_or(0, |i| i.dropped())
    }
}

/// The controller's side of the live page's state, from one cycle's record.
fn control_view(rec: &CycleRecord) -> ControlView {
    let d = &rec.output.diag;
    let region = match d.region {
        ActiveRegion::NoView => LiveRegion::NoView,
        ActiveRegion::Robot => LiveRegion::Robot,
        ActiveRegion::Human => LiveRegion::Human,
    };
    ControlView {
        x_d: d.x_d,
        region,
        safety: match rec.state {
            State::Disabled => LiveSafety::Disabled,
            State::Arming => LiveSafety::Arming,
            State::Enabled => LiveSafety::Enabled,
            State::Faulted => LiveSafety::Faulted,
        },
        tau: rec.output.tau,
        error: if d.x_measured {
            [d.x[0] - d.x_d[0], d.x[1] - d.x_d[1]]
        } else {
            [0.0; 2]
        },
    }
}
