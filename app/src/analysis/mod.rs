//! The analysis of a run, shared by the demo ([`crate::demo`]), the offline
//! replay ([`crate::replay`]) and the sweep ([`crate::sweep`]): what the
//! loop's sink sees of every cycle, turned into the run's [`Summary`] (what
//! `summary.json` holds), apart from any recording, so that every kind of
//! run computes the same metrics the same way.
//!
//! The parts:
//!
//! - `sink`: the loop's sink (`AnalysisSink`): it passes every frame and
//!   state on to the recorder (if any), publishes the controller's side to
//!   the browser person's page (if any), counts torques and forces, and
//!   feeds the two below; [`Progress`] is the cycle count it updates.
//! - `lyapunov`: the check of (16)-(17) on the running system, in the robot
//!   region.
//! - `true_state`: the same check on the simulated plant's true state, read
//!   beside the bus from the simulated ECU's [`srx_sim_ecu::TruthTap`]
//!   (Theorem 1's claim is judged there), and the noise the measured V has.
//! - `metrics`: the few numbers per cycle the acceptance metrics need, and
//!   the metrics of each experiment (tracking error, settling, the
//!   setpoint's error to the person's target).
//! - `summary`: [`Summary`] and what it is made of ([`Jitter`],
//!   [`PeakTorque`], [`outcome_name`]).
//!
//! `Analysis` (crate-internal) holds the pieces together: `Analysis::start`
//! makes the sink, `Analysis::summary` turns what it saw into the summary.

mod lyapunov;
mod metrics;
mod sink;
mod summary;
mod true_state;

use lyapunov::LyapunovCheck;
use metrics::{MetricSeries, setpoint_metrics, tracking_metrics};
pub(crate) use sink::AnalysisSink;
pub use sink::Progress;
use sink::SinkCounts;
use summary::e2e_total;
pub use summary::{Jitter, PeakTorque, Summary, ThreadStalls, TrueStateLyapunov, TrueStateReport, outcome_name};
use true_state::TrueStateStats;

use srx_arm::model::Theta;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{Outcome, RunResult};
use srx_controller::law::Scenario;
use srx_controller::law::config::LawParams;
use srx_controller::law::potential::PotentialGains;
use srx_controller::record::RecorderSink;
use srx_sim_ecu::SimConfig;
use srx_sim_ecu::plant::Plant;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// What the loop's sink hands over at the end of a run: the Lyapunov check,
/// the counts, and the series the acceptance metrics are computed from.
type Analysed = (LyapunovCheck, SinkCounts, MetricSeries, Option<TrueStateStats>);

/// The analysis behind [`Summary`], apart from any recording: the sink
/// ([`AnalysisSink`]) checks (16)-(17), counts torques and forces and keeps the
/// few numbers per cycle the metrics need; [`Analysis::summary`] turns what
/// it saw into the summary. The demo runs it under its recorder, the sweep
/// ([`crate::sweep`]) without one.
pub(crate) struct Analysis {
    result: Arc<Mutex<Option<Analysed>>>,
    /// The law's scenario (which figures and metrics the run gets).
    pub(crate) scenario: Scenario,
    person_target: [f64; 2],
    torque_limit: [f64; 2],
    /// The run authenticated its commands (the summary then counts security events).
    pub(crate) authenticated: bool,
}

/// What the summary says where a run has no true state to check.
pub const NO_TRUE_STATE: &str =
    "n/a: no true state (only a simulated run has one; a real arm, a replay and a caller's own bus do not)";

impl Analysis {
    /// The analysis of a run of `cfg` (its law's `params`) against the plant
    /// of `sim_cfg`, and the loop's sink that feeds it, passing every frame
    /// and state on to `recorder` (`None`: nothing recorded). `restamp`:
    /// states at experiment time k T; `frame_base` is taken off every
    /// frame's stamp (see [`RecordExtras::frames_absolute`](crate::demo::RecordExtras)).
    pub(crate) fn start(
        cfg: &ControllerConfig,
        params: &LawParams,
        sim_cfg: &SimConfig,
        recorder: Option<RecorderSink>,
        progress: Arc<Progress>,
        restamp: bool,
        frame_base: u64,
    ) -> (Analysis, AnalysisSink) {
        let kin = cfg.controller.arm.kinematics();
        let result = Arc::new(Mutex::new(None));
        let cycles = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as usize;
        let sink = AnalysisSink {
            inner: recorder,
            progress,
            true_state: None,
            lyapunov: LyapunovCheck::new(
                sim_cfg.plant.arm.theta(),
                [1.0 / params.l_d[0], 1.0 / params.l_d[1], 1.0 / params.l_d[2]],
                Some(Plant::new(&sim_cfg.plant, cfg.period_s())),
                params.friction,
                cfg.period_s(),
            ),
            counts: SinkCounts::default(),
            series: MetricSeries::with_capacity(cycles + 1),
            kin,
            entry_margin: match params.gains {
                PotentialGains::RobotHuman { margin, .. } => margin,
                PotentialGains::HumanRobot { .. } => 0.0,
            },
            period_ns: (cfg.period_s() * 1e9).round() as u64,
            restamp,
            frame_base,
            live: None,
            result: result.clone(),
        };
        let analysis = Analysis {
            result,
            scenario: params.scenario,
            person_target: sim_cfg.person.target_m,
            torque_limit: cfg.controller.safety.torque_max_nm,
            authenticated: false,
        };
        (analysis, sink)
    }

    /// The summary of the finished run `result` (the sink has seen its
    /// end): `started` when it began (wall time), `dropped` the records the
    /// recorder dropped, `files` those written.
    pub(crate) fn summary(
        &self,
        name: &str,
        result: &RunResult,
        started: Instant,
        dropped: u64,
        files: Vec<String>,
    ) -> Summary {
        let (lyap, counts, series, truth) = self.result.lock().ok().and_then(|mut g| g.take()).unwrap_or_else(|| {
            (
                LyapunovCheck::new(Theta::zeros(), [0.0; 3], None, None, 0.0),
                SinkCounts::default(),
                MetricSeries::with_capacity(0),
                None,
            )
        });
        let metrics = match self.scenario {
            Scenario::HumanRobot => tracking_metrics(&series),
            Scenario::RobotHuman => setpoint_metrics(&series, self.person_target),
        };
        Summary {
            experiment: name.to_string(),
            // A run that ran its cycles without the arm ever enabled ran none
            // of the experiment: never "completed".
            outcome: match result.outcome {
                Outcome::Completed if !result.reached_enabled => {
                    format!(
                        "not enabled: the arm never reached Enabled in {} cycles",
                        result.stats.cycles
                    )
                }
                _ => outcome_name(&result.outcome),
            },
            region_entry_time_s: metrics.entry_time,
            final_error: metrics.final_error,
            final_error_to_r_d: metrics.goal_error,
            error_unit: metrics.unit,
            rms_error_last_10s: metrics.rms_last_10s,
            settle_time_s: metrics.settle_time,
            max_torque_nm: counts.max_torque[0].max(counts.max_torque[1]),
            max_torque_per_joint_nm: counts.max_torque,
            torque_limit_nm: self.torque_limit,
            max_person_force_n: counts.max_force,
            x_lost_last_10s: metrics.x_lost_last_10s,
            human_region_cycles: counts.human_cycles,
            human_region_max_abs_region_error: counts.human_max_eps,
            human_region_max_abs_region_error_beyond_margin: counts.human_max_eps_beyond_margin,
            lyapunov_nonincreasing_in_robot_region: lyap.checked > 0 && lyap.rising == 0,
            lyapunov_max_rise: lyap.max_rise,
            lyapunov_max_rise_with_d: lyap.max_rise_with_d,
            lyapunov_cycles_checked: lyap.checked,
            lyapunov_cycles_rising: lyap.rising,
            lyapunov_cycles_rising_without_d: lyap.rising_without_d,
            lyapunov_tolerance: lyap.tolerance,
            lyapunov_true_state: match truth {
                Some(t) => TrueStateLyapunov::Checked(t.report()),
                None => TrueStateLyapunov::NotAvailable(NO_TRUE_STATE.to_string()),
            },
            peak_law_torque: counts.peak,
            theta_hat_final: lyap.last_theta_hat,
            theta_true: [lyap.theta[0], lyap.theta[1], lyap.theta[2]],
            theta_error_final: (0..3)
                .map(|i| (lyap.last_theta_hat[i] - lyap.theta[i]).powi(2))
                .sum::<f64>()
                .sqrt(),
            theta_f_hat_final: lyap.friction.map(|_| lyap.last_theta_f_hat),
            theta_f_true: lyap
                .friction
                .and(lyap.true_friction())
                .map(|t| [t[0], t[1], t[2], t[3]]),
            cycles: result.stats.cycles,
            late_cycles: result.stats.late,
            missed_cycles: result.stats.missed,
            e2e_errors: e2e_total(&result.stats),
            records_dropped: dropped,
            security_events: self.authenticated.then_some(result.stats.security_events),
            jitter_us: Jitter::of(&result.stats),
            stopped_by: None,
            receive_drops: result.stats.receive_drops,
            stalls: summary::ThreadStalls::of_loop(&result.stats).into_iter().collect(),
            wall_time_s: started.elapsed().as_secs_f64(),
            files,
        }
    }
}
