//! What a recorded run writes beside it, the demo's and the offline
//! replay's alike: the recorder (`run.mcap`, `bus.log`, the trace for the
//! figures) under the loop's analysis sink, then the figures and
//! `summary.json` ([`RunOutputs`]).

use super::DemoError;
use crate::analysis::{Analysis, AnalysisSink, Progress, Summary};
use crate::plot;
use crate::trace::{RunTrace, TraceSetup};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{Outcome, RunResult};
use srx_controller::law::config::LawParams;
use srx_controller::law::{Bounds, Scenario};
use srx_controller::record::scene::fov_on_table;
use srx_controller::record::{Recorder, RecorderConfig, RecorderSink, SceneConfig};
use srx_driver::frame::Timestamp;
use srx_sim_ecu::SimConfig;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// What a run's recorder does besides the files: serve live, and the
/// wall-clock time of time 0 ([`RecorderConfig::epoch`]).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct RecordExtras {
    /// Serve live to Foxglove here.
    pub(crate) live: Option<SocketAddr>,
    /// Added to the records' times in the logs.
    pub(crate) epoch: Timestamp,
    /// The frames (and the loop's statistics) come stamped with wall-clock
    /// time already (the replay of a log: its own stamps), the states with
    /// k T: those stamps are taken back by `epoch` so that the recorder's
    /// adding it gives them back as they came, and the states are at
    /// epoch + k T.
    pub(crate) frames_absolute: bool,
}

/// What the demo and the replay write beside a run: the recorder (`run.mcap`,
/// `bus.log`, the trace for the figures), the analysis the summary needs
/// ([`Analysis`]), then the figures and `summary.json`.
pub(crate) struct RunOutputs {
    out: PathBuf,
    /// The recorder (the runner asks it where it serves live).
    pub(super) recorder: Recorder,
    /// The analysis the summary needs (the runner marks an authenticated run).
    pub(super) analysis: Analysis,
    setup: TraceSetup,
    /// The signal that stopped the run (its name), when one did: the summary
    /// says so (set by the runner before [`finish`](Self::finish)).
    pub(crate) stopped_by: Option<String>,
    /// Delays measured on the run's other threads (the simulated ECU's),
    /// added to the summary's `stalls`.
    pub(crate) thread_stalls: Vec<crate::analysis::ThreadStalls>,
}

impl RunOutputs {
    /// Start the recorder into `out` (created), logging frames on `iface`,
    /// and the loop's sink over it. `params`: the law's (scenario, x_d, region,
    /// L_d); `sim_cfg` gives the plant's true theta for the Lyapunov check and
    /// the person's target for the setpoint error. `lossless`: a recorder
    /// that blocks the loop rather than drop (lockstep runs only), else one
    /// that drops and counts; `experiment_time`: states stamped with k T,
    /// else with the bus clock's own stamps (realtime).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn start(
        cfg: &ControllerConfig,
        params: &LawParams,
        sim_cfg: &SimConfig,
        out: &Path,
        iface: &str,
        progress: Arc<Progress>,
        lossless: bool,
        experiment_time: bool,
        extras: RecordExtras,
    ) -> Result<(RunOutputs, AnalysisSink), DemoError> {
        let kin = cfg.controller.arm.kinematics();
        let setup = match params.scenario {
            Scenario::HumanRobot => TraceSetup::visual_tracking(kin, cfg.controller.camera),
            Scenario::RobotHuman => {
                let r_d = params.trajectory.at(0.0).x;
                let radius = match params.region.bounds {
                    Bounds::Relative { radius } => radius[0],
                    Bounds::Absolute { .. } => 0.1,
                };
                TraceSetup {
                    person_target: Some(sim_cfg.person.target_m),
                    ..TraceSetup::setpoint(kin, [r_d[0], r_d[1]], radius)
                }
            }
        };
        let arm = &sim_cfg.plant.arm;
        let theta0 = arm.theta();
        let setup = TraceSetup {
            theta_true: Some([theta0[0], theta0[1], theta0[2]]),
            payload: sim_cfg.plant.payload.map(|p| {
                let th = theta0 + p.theta_delta(arm.l1, arm.l2);
                (p.at_s, [th[0], th[1], th[2]])
            }),
            ..setup
        };
        let mut rcfg = RecorderConfig::new(out);
        rcfg.iface = iface.into();
        rcfg.lossless = lossless;
        rcfg.observer = Some(Box::new(RunTrace::new(setup)));
        let cam = &sim_cfg.camera;
        let lower = [cam.centre_v[0] - cam.fov_half_v[0], cam.centre_v[1] - cam.fov_half_v[1]];
        let upper = [cam.centre_v[0] + cam.fov_half_v[0], cam.centre_v[1] + cam.fov_half_v[1]];
        rcfg.scene = Some(SceneConfig::new(
            &cfg.controller.arm,
            &cfg.controller.camera,
            params,
            cfg.experiment.duration_s,
            Some(fov_on_table(&sim_cfg.camera.camera(), lower, upper)),
        ));
        rcfg.live = extras.live;
        rcfg.epoch = extras.epoch;
        let recorder = Recorder::start(rcfg)?;
        let frame_base = if extras.frames_absolute { extras.epoch.0 } else { 0 };
        let (analysis, sink) = Analysis::start(
            cfg,
            params,
            sim_cfg,
            Some(RecorderSink::new(recorder.handle())),
            progress,
            experiment_time,
            frame_base,
        );
        let outputs = RunOutputs {
            out: out.to_path_buf(),
            recorder,
            analysis,
            setup,
            stopped_by: None,
            thread_stalls: Vec::new(),
        };
        Ok((outputs, sink))
    }

    /// After the run: close the recorder, draw the figures, write
    /// `summary.json` and return it. `started`: when the run began (wall time).
    pub(crate) fn finish(self, name: &str, result: &RunResult, started: Instant) -> Result<Summary, DemoError> {
        let out = self.out.as_path();
        let mut recorded = self.recorder.finish()?;
        if let Some(l) = recorded.live {
            tracing::info!("{name}: live: {} messages sent, live_dropped {}", l.sent, l.dropped);
        }
        let scenario = self.analysis.scenario;
        let trace = RunTrace::take_from(&mut recorded).unwrap_or_else(|| RunTrace::new(self.setup));
        match scenario {
            Scenario::HumanRobot => plot::fig3(&trace, out)?,
            Scenario::RobotHuman => plot::fig4(&trace, out)?,
        }
        plot::theta(&trace, out)?;

        let mut files: Vec<String> = recorded.files.iter().map(|p| p.display().to_string()).collect();
        let summary_path = out.join("summary.json");
        files.push(summary_path.display().to_string());
        let prefix = if scenario == Scenario::HumanRobot {
            "fig3"
        } else {
            "fig4"
        };
        if let Ok(dir) = std::fs::read_dir(out) {
            let mut figs: Vec<String> = dir
                .filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with(prefix))
                })
                .map(|p| p.display().to_string())
                .collect();
            figs.sort();
            files.extend(figs);
        }
        let mut summary = self.analysis.summary(name, result, started, recorded.dropped, files);
        summary.stalls.extend(self.thread_stalls);
        if result.outcome == Outcome::Stopped && self.stopped_by.is_some() {
            summary.outcome = crate::stop::STOPPED_BY_SIGNAL.into();
            summary.stopped_by = self.stopped_by;
        }
        let json = serde_json::to_string_pretty(&summary).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        std::fs::write(&summary_path, json + "\n").map_err(|source| DemoError::Io {
            path: summary_path,
            source,
        })?;
        Ok(summary)
    }
}
