//! The controller's view of the experiment file.
//!
//! ```toml
//! [experiment]          # shared: name, duration_s, rate_hz
//! [arm]                 # shared: the joint backend and drives (crate::backend)
//! [controller.law]      # the control law's parameters (crate::law::LawConfig)
//! [controller.safety]   # limits the safety state machine enforces
//! [controller.camera]   # the controller's estimate of the camera (k, phi, offset)
//! [controller.arm]      # the controller's estimate of the arm (ArmParams)
//! [controller.cycle]    # collect deadline, lockstep timeout, realtime priority
//! [plant] [camera] [sensors] [person]   # the simulated ECU's: accepted; only the
//!                       # arm's hard limits are read from them (ArmLimits)
//! ```
//!
//! Unknown keys and sections are refused (`deny_unknown_fields`); every error
//! names the file and the dotted key. Everything under `[controller]` has a
//! default, so a file with only `[experiment]` runs with default limits.
//!
//! `[controller.safety]` is checked against the arm's own hard limits
//! ([`ArmLimits`]: `[plant] q_min_rad`, `q_max_rad`, `torque_max_nm`,
//! `[sensors] force_range_n`) when the file loads: joint limits at least
//! [`JOINT_STOP_MARGIN_RAD`] inside the end stops, torque limits at most
//! [`TORQUE_SATURATION_FRACTION`] of the amplifier saturation, the force
//! limit at most [`FORCE_RANGE_FRACTION`] of the sensor's range; an error
//! names the key, the arm's value it conflicts with, and the largest value
//! allowed.

use crate::backend::BackendConfig;
use crate::cycle::{ClockMode, LoopConfig};
use crate::law::{LawConfig, TrackingLaw};
use crate::safety::SafetyLimits;
use serde::{Deserialize, Serialize};
use srx_arm::experiment::joints::ArmSection;
use srx_arm::experiment::{self, ArmLimits, ConfigError, ExperimentSection, OtherSection};
use srx_arm::model::{ArmParams, Camera};
use srx_driver::cli::duration_from_secs;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The whole experiment file as the controller reads it.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    /// Shared with the simulated ECU.
    pub experiment: ExperimentSection,
    /// `[arm]`: the joint drives (shared with the simulator).
    #[serde(default)]
    pub arm: ArmSection,
    /// The controller's own section.
    #[serde(default)]
    pub controller: ControllerSection,
    /// The simulated ECU's (not read here).
    #[serde(default)]
    pub plant: OtherSection,
    /// The simulated ECU's true camera (not read here).
    #[serde(default)]
    pub camera: OtherSection,
    /// The simulated ECU's sensors (not read here).
    #[serde(default)]
    pub sensors: OtherSection,
    /// The simulated person (not read here).
    #[serde(default)]
    pub person: OtherSection,
}

/// `[controller]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSection {
    /// `[controller.law]`: required to run the law (a run without it is refused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub law: Option<LawConfig>,
    /// `[controller.safety]`.
    pub safety: SafetySection,
    /// `[controller.camera]`: the controller's estimate of the camera mapping.
    pub camera: Camera,
    /// `[controller.arm]`: the controller's estimate of the arm.
    pub arm: ArmParams,
    /// `[controller.cycle]`.
    pub cycle: CycleSection,
}

/// How far inside the arm's end stops the controller's joint limits must lie
/// at least \[rad\]. WHY 0.05: a joint-limit fault asks the ECU for a quick
/// stop; at the human region's tip speed (0.25 m/s, at most ~1 rad/s on a
/// joint) and the ECU's 20 rad/s^2 stop deceleration the joint comes to rest
/// within 0.025 rad, plus 0.002 rad for the cycle it takes to see it.
pub const JOINT_STOP_MARGIN_RAD: f64 = 0.05;

/// The largest fraction of the amplifier saturation a torque limit may be.
/// WHY 0.9: a command the amplifier clips is not the command the law asked
/// for, and the saturation of a real arm is known to ~10 %.
pub const TORQUE_SATURATION_FRACTION: f64 = 0.9;

/// The largest fraction of the force sensor's range the force limit may be.
/// WHY 0.9: at its range the sensor clips (Status Saturated), and near it
/// noise and calibration error grow; the limit must trip before that.
pub const FORCE_RANGE_FRACTION: f64 = 0.9;

/// `[controller.safety]`: what the safety state machine enforces.
///
/// The defaults are safe for a person at the SRX-4CH (see `README.md`, the
/// table of `[controller.safety]` keys, for why each value).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// Largest |tau| per joint \[N m\]; a larger command is a fault (never
    /// clamped). At most 90 % of the amplifier saturation (`plant.torque_max_nm`).
    pub torque_max_nm: [f64; 2],
    /// Largest rate of change of the torque command per joint \[N m/s\]
    /// (bounded per cycle: `/ rate_hz`; the command is slewed, not faulted).
    pub torque_slew_max_nm_per_s: [f64; 2],
    /// Joint lower limits \[rad\]; at least 0.05 rad inside `plant.q_min_rad`.
    pub q_min_rad: [f64; 2],
    /// Joint upper limits \[rad\]; at least 0.05 rad inside `plant.q_max_rad`.
    pub q_max_rad: [f64; 2],
    /// Largest |qdot| per joint \[rad/s\].
    pub qd_max_rad_s: [f64; 2],
    /// Largest force |F| from the force sensor \[N\]; at most 90 % of
    /// `sensors.force_range_n`.
    pub force_max_n: f64,
    /// Largest tip speed in the human region \[m/s\] (the speed limiter's target).
    pub tip_speed_max_m_s: f64,
    /// The tip speed may exceed `tip_speed_max_m_s` by this much before the
    /// run stops \[m/s\].
    pub tip_speed_tolerance_m_s: f64,
    /// The speed limiter's damping at `tip_speed_max_m_s` \[N s/m\]; 0 turns
    /// the limiter off (the fault stays).
    pub tip_speed_damping_ns_per_m: f64,
    /// Largest force |F| while the law is in the robot region \[N\] (a
    /// contact), unless a hand holds the handle's enabling switch (or let it
    /// go less than `enabling_grace_s` ago).
    pub contact_force_max_n: f64,
    /// The grace after the handle's enabling switch is released \[s\]: for
    /// this long the force still counts as the guiding hand letting go, not
    /// as contact, and the tip-speed limit stays on in the robot region
    /// after the last sign of a person (0 to 2 s).
    pub enabling_grace_s: f64,
    /// A force at least this large means a person touches the arm: the
    /// tip-speed limit then applies in the robot region too \[N\] (above the
    /// force sensor's noise, at most `contact_force_max_n`).
    pub touch_force_n: f64,
    /// A sensor id missing this many consecutive periods is a fault.
    pub missing_frame_periods: u32,
    /// The window for counting missing frames per id \[periods\], 1..=128.
    pub missing_window_periods: u32,
    /// More missing frames than this of one id within the window is a fault.
    pub missing_max_in_window: u32,
    /// The value of a sensor id the law uses may be at most this old \[s\]
    /// (at least one period).
    pub sample_age_max_s: f64,
    /// The window of the encoder consistency check \[s\] (2 to 127 periods).
    pub encoder_window_s: f64,
    /// Largest |(q_k - q_{k-W}) - integral of qdot| over the window \[rad\].
    pub encoder_tolerance_rad: f64,
    /// Largest motion one joint signal implies while the other stays frozen \[rad\]
    /// (above the encoder's resolution).
    pub encoder_frozen_rad: f64,
    /// Window for counting E2E errors per id \[periods\], 1..=128.
    pub e2e_window_periods: u32,
    /// More E2E errors than this of one id within the window is a fault.
    pub e2e_max_errors: u32,
    /// No EcuStatus (sent at 10 Hz) for this long while armed is a fault \[s\].
    pub status_timeout_s: f64,
    /// Longest wait for the ECU to report Ready \[s\].
    pub ready_timeout_s: f64,
    /// Longest wait for the ECU to report Enabled after Enable \[s\].
    pub enable_timeout_s: f64,
    /// Enable only while every joint moves slower than this \[rad/s\] (and
    /// the ECU reports AtRest).
    pub rest_qd_rad_s: f64,
    /// Enable only while the force sensor says Ok and reads less than this \[N\].
    pub enable_force_max_n: f64,
    /// After Enabled the law's torque ramps in over this time \[s\] (0: at once).
    pub ramp_s: f64,
    /// Torque echo: a mismatch is |echo - commanded| above this plus
    /// `torque_echo_tolerance_rel` |commanded| \[N m\].
    pub torque_echo_tolerance_nm: f64,
    /// Torque echo: the relative part of the tolerance \[1\].
    pub torque_echo_tolerance_rel: f64,
    /// Torque echo: this many mismatching cycles in a row are a fault.
    pub torque_echo_cycles: u32,
    /// The window for counting commands the ECU rejected as damaged or out
    /// of their cycle (EcuStatus RejectedCrc + RejectedCounter) \[s\], 0.1 to 60.
    pub rejected_window_s: f64,
    /// More such rejections than this within the window is a fault; each
    /// one alone is a lost command (the ECU keeps the previous torque for
    /// that cycle). 0: the first one is a fault. Below 127.
    pub rejected_max_in_window: u32,
}

impl Default for SafetySection {
    fn default() -> Self {
        let l = SafetyLimits::default();
        let rate = 1.0 / l.period_s;
        SafetySection {
            torque_max_nm: l.torque_max,
            torque_slew_max_nm_per_s: [l.torque_slew_max[0] * rate, l.torque_slew_max[1] * rate],
            q_min_rad: l.q_min,
            q_max_rad: l.q_max,
            qd_max_rad_s: l.qd_max,
            force_max_n: l.force_max,
            tip_speed_max_m_s: l.tip_speed_max,
            tip_speed_tolerance_m_s: l.tip_speed_tolerance,
            tip_speed_damping_ns_per_m: l.tip_speed_damping,
            contact_force_max_n: l.contact_force_max,
            enabling_grace_s: f64::from(l.enabling_grace_periods) * l.period_s,
            touch_force_n: l.touch_force,
            missing_frame_periods: l.missing_frame_periods,
            missing_window_periods: l.missing_window_periods,
            missing_max_in_window: l.missing_max_in_window,
            sample_age_max_s: 0.02,
            encoder_window_s: 0.1,
            encoder_tolerance_rad: l.encoder_tolerance,
            encoder_frozen_rad: l.encoder_frozen,
            e2e_window_periods: l.e2e_window_periods,
            e2e_max_errors: l.e2e_max_errors,
            status_timeout_s: 0.5,
            ready_timeout_s: 5.0,
            enable_timeout_s: 1.0,
            rest_qd_rad_s: l.rest_qd,
            enable_force_max_n: l.enable_force_max,
            ramp_s: 0.2,
            torque_echo_tolerance_nm: l.echo_tolerance_nm,
            torque_echo_tolerance_rel: l.echo_tolerance_rel,
            torque_echo_cycles: l.echo_mismatch_cycles,
            rejected_window_s: f64::from(l.rejected_window_periods) * l.period_s,
            rejected_max_in_window: l.rejected_max_in_window,
        }
    }
}

/// `[controller.cycle]`: how the period loop runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CycleSection {
    /// Realtime clock: stop collecting sensor frames this fraction of the
    /// period after its start (0.05..=0.95).
    pub deadline_fraction: f64,
    /// Lockstep clock: stop collecting after this much wall time \[ms\].
    pub lockstep_timeout_ms: f64,
    /// Realtime clock: SCHED_FIFO priority of the loop thread (1..=99); none: normal scheduling.
    pub realtime_priority: Option<i32>,
    /// Realtime clock: lock all memory (mlockall).
    pub lock_memory: bool,
    /// End the run at the first fault (else keep cycling with zero torque).
    pub stop_on_fault: bool,
    /// Realtime clock: this many cycles in a row that end after their period
    /// are a fault (0: only counted). Paced runs only count them: there the
    /// simulated arm's physics waits for the loop.
    pub max_consecutive_overruns: u32,
}

impl Default for CycleSection {
    fn default() -> Self {
        CycleSection {
            deadline_fraction: 0.6,
            lockstep_timeout_ms: 200.0,
            realtime_priority: None,
            lock_memory: false,
            stop_on_fault: true,
            max_consecutive_overruns: crate::cycle::DEFAULT_MAX_CONSECUTIVE_OVERRUNS,
        }
    }
}

/// A loaded, checked controller configuration.
#[derive(Clone, Debug)]
pub struct ControllerConfig {
    /// The file it came from.
    pub file: PathBuf,
    /// `[experiment]`.
    pub experiment: ExperimentSection,
    /// `[arm]`: the joint backend and its drives.
    pub arm: ArmSection,
    /// `[controller]`.
    pub controller: ControllerSection,
    /// The arm's own hard limits (from `[plant]` and `[sensors]`), which
    /// `[controller.safety]` was checked against.
    pub arm_limits: ArmLimits,
    /// One line per thing that is allowed but unwise (Theorem 1 (19) not met, ...).
    pub warnings: Vec<String>,
}

impl ControllerConfig {
    /// Read, parse and check an experiment file.
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        let f: ExperimentFile = experiment::load(file)?;
        Self::from_file(f, file)
    }

    /// Parse and check experiment text; `file` names the source in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Self, ConfigError> {
        let f: ExperimentFile = experiment::parse(text, file)?;
        Self::from_file(f, file)
    }

    fn from_file(f: ExperimentFile, file: &Path) -> Result<Self, ConfigError> {
        f.experiment.validate(file)?;
        f.arm.validate(file, f.experiment.rate_hz)?;
        let arm_limits = ArmLimits::from_sections(&f.plant, &f.sensors, file)?;
        validate(&f.controller, file)?;
        validate_safety(&f.controller.safety, &arm_limits, f.experiment.rate_hz, file)?;
        let mut warnings = Vec::new();
        let absent = ArmLimits::absent_keys(&f.plant, &f.sensors);
        if !absent.is_empty() {
            warnings.push(format!(
                "warning: {}: {} not given: [controller.safety] was checked against the SRX-4CH defaults; state the arm's own",
                file.display(),
                absent.join(", ")
            ));
        }
        if let Some(law) = &f.controller.law {
            // The law checks its own section; its errors name the key, we add the file.
            law.validate().map_err(|e| law_error(file, e))?;
            warnings.extend(law.warnings().iter().map(|w| format!("warning: {w}")));
        }
        // Every number of every section (the simulator's too) within the
        // physical ranges of a desk-sized arm, after the sections' own checks.
        experiment::ranges::check(&f, file)?;
        let cfg = ControllerConfig {
            file: file.to_path_buf(),
            experiment: f.experiment,
            arm: f.arm,
            controller: f.controller,
            arm_limits,
            warnings,
        };
        cfg.backend()?;
        Ok(cfg)
    }

    /// The configured law with the controller's arm and camera estimates;
    /// an error naming the file when `[controller.law]` is missing.
    pub fn law(&self) -> Result<TrackingLaw, ConfigError> {
        let Some(law) = &self.controller.law else {
            return Err(ConfigError::invalid(
                &self.file,
                "controller.law",
                "is missing: add a [controller.law] section (scenario, task_space, gains, region, trajectory)",
            ));
        };
        TrackingLaw::new(law, &self.controller.arm, &self.controller.camera).map_err(|e| law_error(&self.file, e))
    }

    /// The period T \[s\].
    pub fn period_s(&self) -> f64 {
        self.experiment.period_s()
    }

    /// The safety limits, with times converted to periods at the experiment's rate.
    pub fn safety_limits(&self) -> SafetyLimits {
        let s = &self.controller.safety;
        let rate = self.experiment.rate_hz;
        let periods = |t: f64| ((t * rate).ceil() as u64).clamp(1, u32::MAX as u64) as u32;
        let arm = &self.controller.arm;
        SafetyLimits {
            torque_max: s.torque_max_nm,
            torque_slew_max: [
                s.torque_slew_max_nm_per_s[0] / rate,
                s.torque_slew_max_nm_per_s[1] / rate,
            ],
            q_min: s.q_min_rad,
            q_max: s.q_max_rad,
            qd_max: s.qd_max_rad_s,
            force_max: s.force_max_n,
            tip_speed_max: s.tip_speed_max_m_s,
            tip_speed_tolerance: s.tip_speed_tolerance_m_s,
            tip_speed_damping: s.tip_speed_damping_ns_per_m,
            link_lengths: [arm.l1, arm.l2],
            contact_force_max: s.contact_force_max_n,
            enabling_grace_periods: whole_periods(s.enabling_grace_s, rate),
            touch_force: s.touch_force_n,
            missing_frame_periods: s.missing_frame_periods,
            missing_window_periods: s.missing_window_periods,
            missing_max_in_window: s.missing_max_in_window,
            sample_age_max_periods: whole_periods(s.sample_age_max_s, rate),
            encoder_window_periods: (s.encoder_window_s * rate).round() as u32,
            encoder_tolerance: s.encoder_tolerance_rad,
            encoder_frozen: s.encoder_frozen_rad,
            period_s: 1.0 / rate,
            e2e_window_periods: s.e2e_window_periods,
            e2e_max_errors: s.e2e_max_errors,
            status_timeout_periods: periods(s.status_timeout_s),
            ready_timeout_periods: periods(s.ready_timeout_s),
            enable_timeout_periods: periods(s.enable_timeout_s),
            rest_qd: s.rest_qd_rad_s,
            enable_force_max: s.enable_force_max_n,
            // A status is fresh for 1.5 of its 100 ms periods.
            status_fresh_periods: periods(0.15),
            ramp_periods: if s.ramp_s > 0.0 { periods(s.ramp_s) } else { 0 },
            echo_tolerance_nm: s.torque_echo_tolerance_nm,
            echo_tolerance_rel: s.torque_echo_tolerance_rel,
            echo_mismatch_cycles: s.torque_echo_cycles,
            rejected_window_periods: periods(s.rejected_window_s),
            rejected_max_in_window: s.rejected_max_in_window,
        }
    }

    /// The joint backend `[arm] joints` names, with its drives; `Err` for a
    /// backend this build does not have (refused when the file loads).
    pub fn backend(&self) -> Result<BackendConfig, ConfigError> {
        BackendConfig::from_section(&self.arm, self.experiment.rate_hz, self.controller.safety.rest_qd_rad_s).map_err(
            |name| {
                ConfigError::invalid(
                    &self.file,
                    "arm.joints",
                    &format!("= \"{name}\": this build of srx-controller has no such joint backend"),
                )
            },
        )
    }

    /// The loop settings for a run of the experiment's duration.
    pub fn loop_config(&self, clock: ClockMode, dry_run: bool) -> LoopConfig {
        let c = &self.controller.cycle;
        LoopConfig {
            clock,
            deadline_fraction: c.deadline_fraction,
            // Both checked at load to lie within MAX_TIMEOUT_S; the fallback is never taken.
            lockstep_timeout: duration_from_secs(c.lockstep_timeout_ms / 1000.0).unwrap_or(Duration::from_secs(3600)),
            dry_run,
            stop_on_fault: c.stop_on_fault,
            ready_timeout: duration_from_secs(self.controller.safety.ready_timeout_s)
                .unwrap_or(Duration::from_secs(3600)),
            max_consecutive_overruns: (c.max_consecutive_overruns > 0).then_some(c.max_consecutive_overruns),
            // Checked when the file loaded: every backend named there is built in.
            backend: self.backend().unwrap_or_default(),
            ..LoopConfig::new(self.experiment.rate_hz, self.experiment.duration_s)
        }
    }
}

/// The longest timeout a key of `[controller.safety]` or `[controller.cycle]`
/// may give \[s\]: an hour. Every real one is a fraction of a second to a few
/// seconds; a larger value is a typo (and `1e20` is no `Duration`).
pub const MAX_TIMEOUT_S: f64 = 3600.0;

fn validate(c: &ControllerSection, file: &Path) -> Result<(), ConfigError> {
    let bad = |key: &str, why: &str| Err(ConfigError::invalid(file, key, why));
    let s = &c.safety;
    for (j, &t) in s.torque_max_nm.iter().enumerate() {
        let max = crate::wire::TORQUE_CMD_MAX_NM[j];
        if !(t.is_finite() && t > 0.0 && t <= max) {
            return bad(
                "controller.safety.torque_max_nm",
                &format!(
                    "joint {}: must be > 0 and at most {} N m (the TorqueCmd range)",
                    j + 1,
                    max
                ),
            );
        }
    }
    for j in 0..2 {
        let (lo, hi) = (s.q_min_rad[j], s.q_max_rad[j]);
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return bad(
                "controller.safety.q_min_rad",
                &format!("joint {}: must be finite and below controller.safety.q_max_rad", j + 1),
            );
        }
        if !(s.qd_max_rad_s[j].is_finite() && s.qd_max_rad_s[j] > 0.0) {
            return bad("controller.safety.qd_max_rad_s", "must be positive");
        }
    }
    if !(s.force_max_n.is_finite() && s.force_max_n > 0.0) {
        return bad("controller.safety.force_max_n", "must be positive");
    }

    if s.missing_frame_periods == 0 {
        return bad("controller.safety.missing_frame_periods", "must be at least 1");
    }
    if !(1..=128).contains(&s.e2e_window_periods) {
        return bad("controller.safety.e2e_window_periods", "must be between 1 and 128");
    }
    if s.e2e_max_errors >= s.e2e_window_periods {
        return bad(
            "controller.safety.e2e_max_errors",
            "must be below controller.safety.e2e_window_periods (else it never trips)",
        );
    }
    for (key, v) in [
        ("controller.safety.status_timeout_s", s.status_timeout_s),
        ("controller.safety.ready_timeout_s", s.ready_timeout_s),
        ("controller.safety.enable_timeout_s", s.enable_timeout_s),
    ] {
        if !(v.is_finite() && v > 0.0 && v <= MAX_TIMEOUT_S) {
            return bad(key, "must be a positive number of seconds, at most 3600");
        }
    }
    for (key, v) in [
        ("controller.safety.rest_qd_rad_s", s.rest_qd_rad_s),
        ("controller.safety.enable_force_max_n", s.enable_force_max_n),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return bad(key, "must be a positive number");
        }
    }
    if !(s.ramp_s.is_finite() && (0.0..=5.0).contains(&s.ramp_s)) {
        return bad("controller.safety.ramp_s", "must be between 0 and 5 s");
    }
    if !(s.torque_echo_tolerance_nm.is_finite() && s.torque_echo_tolerance_nm > 0.0) {
        return bad(
            "controller.safety.torque_echo_tolerance_nm",
            "must be a positive torque",
        );
    }
    if !(s.torque_echo_tolerance_rel.is_finite() && (0.0..1.0).contains(&s.torque_echo_tolerance_rel)) {
        return bad(
            "controller.safety.torque_echo_tolerance_rel",
            "must be at least 0 and below 1",
        );
    }
    if s.torque_echo_cycles == 0 {
        return bad("controller.safety.torque_echo_cycles", "must be at least 1");
    }
    if !(s.rejected_window_s.is_finite() && (0.1..=60.0).contains(&s.rejected_window_s)) {
        return bad(
            "controller.safety.rejected_window_s",
            "must be between 0.1 and 60 seconds (EcuStatus comes every 0.1 s)",
        );
    }
    if s.rejected_max_in_window >= u32::from(crate::safety::REJECTED_WIRE_MAX) {
        return bad(
            "controller.safety.rejected_max_in_window",
            "must be below 127, the largest count EcuStatus can carry (0: the first rejected command is a fault)",
        );
    }
    let cy = &c.cycle;
    if !(0.05..=0.95).contains(&cy.deadline_fraction) {
        return bad("controller.cycle.deadline_fraction", "must be between 0.05 and 0.95");
    }
    if !(cy.lockstep_timeout_ms.is_finite()
        && cy.lockstep_timeout_ms > 0.0
        && cy.lockstep_timeout_ms <= 1000.0 * MAX_TIMEOUT_S)
    {
        return bad(
            "controller.cycle.lockstep_timeout_ms",
            "must be a positive number of milliseconds, at most 3600000 (an hour)",
        );
    }
    if let Some(p) = cy.realtime_priority {
        if !(1..=99).contains(&p) {
            return bad("controller.cycle.realtime_priority", "must be between 1 and 99");
        }
    }
    experiment::check_camera(file, "controller.camera", &c.camera)?;
    experiment::check_arm(file, "controller.arm", &c.arm)?;
    Ok(())
}

/// Whole periods in `t` seconds at `rate` Hz (rounded down; a hair below a
/// whole number, from the decimal, counts as it).
fn whole_periods(t: f64, rate: f64) -> u32 {
    ((t * rate + 1e-9).floor() as u64).min(u32::MAX as u64) as u32
}

/// `[controller.safety]` against the arm's hard limits and itself.
fn validate_safety(s: &SafetySection, arm: &ArmLimits, rate: f64, file: &Path) -> Result<(), ConfigError> {
    let bad = |key: &str, why: String| Err(ConfigError::invalid(file, key, &why));
    for j in 0..2 {
        let joint = j + 1;
        let hi = arm.end_stop_max_rad[j] - JOINT_STOP_MARGIN_RAD;
        if s.q_max_rad[j] > hi + 1e-12 {
            return bad(
                "controller.safety.q_max_rad",
                format!(
                    "joint {joint}: {} rad is not {JOINT_STOP_MARGIN_RAD} rad inside the end stop (plant.q_max_rad = {} rad): \
                     set it to at most {hi:.3} rad",
                    s.q_max_rad[j], arm.end_stop_max_rad[j]
                ),
            );
        }
        let lo = arm.end_stop_min_rad[j] + JOINT_STOP_MARGIN_RAD;
        if s.q_min_rad[j] < lo - 1e-12 {
            return bad(
                "controller.safety.q_min_rad",
                format!(
                    "joint {joint}: {} rad is not {JOINT_STOP_MARGIN_RAD} rad inside the end stop (plant.q_min_rad = {} rad): \
                     set it to at least {lo:.3} rad",
                    s.q_min_rad[j], arm.end_stop_min_rad[j]
                ),
            );
        }
        let t_hi = TORQUE_SATURATION_FRACTION * arm.torque_saturation_nm[j];
        if s.torque_max_nm[j] > t_hi + 1e-12 {
            return bad(
                "controller.safety.torque_max_nm",
                format!(
                    "joint {joint}: {} N m is above {:.0} % of the amplifier saturation (plant.torque_max_nm = {} N m): \
                     set it to at most {t_hi:.3} N m",
                    s.torque_max_nm[j],
                    TORQUE_SATURATION_FRACTION * 100.0,
                    arm.torque_saturation_nm[j]
                ),
            );
        }
        let slew = s.torque_slew_max_nm_per_s[j];
        if !(slew.is_finite() && slew > 0.0) {
            return bad(
                "controller.safety.torque_slew_max_nm_per_s",
                format!("joint {joint}: must be a positive rate in N m/s (e.g. 1000: 2 N m per cycle at 500 Hz)"),
            );
        }
    }
    let f_hi = FORCE_RANGE_FRACTION * arm.force_range_n;
    if s.force_max_n > f_hi + 1e-12 {
        return bad(
            "controller.safety.force_max_n",
            format!(
                "{} N is above {:.0} % of the force sensor's range (sensors.force_range_n = {} N): set it to at most {f_hi:.1} N",
                s.force_max_n,
                FORCE_RANGE_FRACTION * 100.0,
                arm.force_range_n
            ),
        );
    }
    if !(s.tip_speed_max_m_s.is_finite() && s.tip_speed_max_m_s > 0.0) {
        return bad(
            "controller.safety.tip_speed_max_m_s",
            "must be a positive speed in m/s (0.25: the reduced speed of ISO 10218-1)".into(),
        );
    }
    if !(s.tip_speed_tolerance_m_s.is_finite() && s.tip_speed_tolerance_m_s >= 0.0) {
        return bad(
            "controller.safety.tip_speed_tolerance_m_s",
            "must be a speed of 0 or more in m/s".into(),
        );
    }
    if !(s.tip_speed_damping_ns_per_m.is_finite() && s.tip_speed_damping_ns_per_m >= 0.0) {
        return bad(
            "controller.safety.tip_speed_damping_ns_per_m",
            "must be 0 (no limiter) or a positive damping in N s/m".into(),
        );
    }
    if !(s.contact_force_max_n.is_finite() && s.contact_force_max_n > 0.0 && s.contact_force_max_n <= s.force_max_n) {
        return bad(
            "controller.safety.contact_force_max_n",
            format!(
                "must be positive and at most controller.safety.force_max_n = {} N",
                s.force_max_n
            ),
        );
    }
    if !(s.enabling_grace_s.is_finite() && (0.0..=2.0).contains(&s.enabling_grace_s)) {
        return bad(
            "controller.safety.enabling_grace_s",
            "must be a time from 0 to 2 s (how long a hand takes to let go of the handle)".into(),
        );
    }
    if !(s.touch_force_n.is_finite() && s.touch_force_n > 0.0 && s.touch_force_n <= s.contact_force_max_n) {
        return bad(
            "controller.safety.touch_force_n",
            format!(
                "must be positive and at most controller.safety.contact_force_max_n = {} N",
                s.contact_force_max_n
            ),
        );
    }
    if !(1..=128).contains(&s.missing_window_periods) {
        return bad(
            "controller.safety.missing_window_periods",
            "must be between 1 and 128".into(),
        );
    }
    if s.missing_max_in_window >= s.missing_window_periods {
        return bad(
            "controller.safety.missing_max_in_window",
            "must be below controller.safety.missing_window_periods (else it never trips)".into(),
        );
    }
    if !(s.sample_age_max_s.is_finite() && whole_periods(s.sample_age_max_s, rate) >= 1) {
        return bad(
            "controller.safety.sample_age_max_s",
            format!(
                "must be at least one period ({:.4} s at experiment.rate_hz = {rate} Hz)",
                1.0 / rate
            ),
        );
    }
    let w = s.encoder_window_s * rate;
    if !(w.is_finite() && (2.0..=127.0).contains(&w.round())) {
        return bad(
            "controller.safety.encoder_window_s",
            format!(
                "must be 2 to 127 periods long ({:.4} s to {:.3} s at experiment.rate_hz = {rate} Hz)",
                2.0 / rate,
                127.0 / rate
            ),
        );
    }
    for (key, v) in [
        ("controller.safety.encoder_tolerance_rad", s.encoder_tolerance_rad),
        ("controller.safety.encoder_frozen_rad", s.encoder_frozen_rad),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return bad(key, "must be a positive angle in rad".into());
        }
    }
    Ok(())
}

fn law_error(file: &Path, e: crate::law::LawConfigError) -> ConfigError {
    ConfigError::Parse {
        file: file.display().to_string(),
        message: e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = "[experiment]\nname = \"t\"\nduration_s = 2.0\nrate_hz = 500.0\n";

    fn parse(extra: &str) -> Result<ControllerConfig, String> {
        ControllerConfig::parse(&format!("{MIN}{extra}"), Path::new("exp.toml")).map_err(|e| e.to_string())
    }

    #[test]
    fn minimal_file_gets_defaults_and_other_sections_are_accepted() {
        let c = parse("[plant]\nmass = 3\n[camera]\nk = 1\n[sensors]\n[person]\nx = 1\n").unwrap();
        assert_eq!(c.controller, ControllerSection::default());
        let l = c.loop_config(ClockMode::Lockstep, false);
        assert_eq!(l.cycles, 1000);
        assert_eq!(l.period, Duration::from_millis(2));
        assert_eq!(c.safety_limits().status_timeout_periods, 250);
        // The arm's hard limits were not stated: said in one line, not silently defaulted.
        assert_eq!(c.warnings.len(), 1, "{:?}", c.warnings);
        assert!(
            c.warnings[0]
                .contains("plant.q_min_rad, plant.q_max_rad, plant.torque_max_nm, sensors.force_range_n not given"),
            "{:?}",
            c.warnings
        );
        let stated = parse("[plant]\nq_min_rad = [-2.6, -2.5]\nq_max_rad = [2.6, 2.5]\ntorque_max_nm = [60, 30]\n[sensors]\nforce_range_n = 100.0\n").unwrap();
        assert!(stated.warnings.is_empty(), "{:?}", stated.warnings);
    }

    #[test]
    fn sections_parse_into_limits() {
        let c = parse(
            "[controller.safety]\ntorque_max_nm = [5.0, 2.5]\nmissing_frame_periods = 4\nready_timeout_s = 1.0\n\
             [controller.arm]\nl1 = 0.4\n[controller.camera]\nk = 10.0\n[controller.cycle]\ndeadline_fraction = 0.5\n",
        )
        .unwrap();
        let l = c.safety_limits();
        assert_eq!(l.torque_max, [5.0, 2.5]);
        assert_eq!(l.missing_frame_periods, 4);
        assert_eq!(l.ready_timeout_periods, 500);
        assert_eq!(c.controller.arm.l1, 0.4);
        assert_eq!(c.controller.camera.k, 10.0);
        assert_eq!(c.loop_config(ClockMode::Realtime, true).deadline_fraction, 0.5);
    }

    #[test]
    fn unknown_keys_are_refused_with_file_and_key() {
        for (extra, key) in [
            ("[controller.safety]\ntorque_max = 3.0\n", "torque_max"),
            ("[controller.cycle]\nrate = 3\n", "rate"),
            ("[controller]\ngains = 3\n", "gains"),
            ("[controler]\n", "controler"),
        ] {
            let e = parse(extra).unwrap_err();
            assert!(e.starts_with("exp.toml:"), "{e}");
            assert!(e.contains(key), "{e}");
        }
    }

    #[test]
    fn bad_values_name_the_key() {
        for (extra, key) in [
            (
                "[controller.safety]\ntorque_max_nm = [500.0, 1.0]\n",
                "controller.safety.torque_max_nm",
            ),
            (
                "[controller.safety]\nq_min_rad = [1.0, 0.0]\nq_max_rad = [0.0, 1.0]\n",
                "controller.safety.q_min_rad",
            ),
            (
                "[controller.safety]\ne2e_window_periods = 500\n",
                "controller.safety.e2e_window_periods",
            ),
            (
                "[controller.cycle]\ndeadline_fraction = 1.5\n",
                "controller.cycle.deadline_fraction",
            ),
            (
                "[controller.cycle]\nrealtime_priority = 0\n",
                "controller.cycle.realtime_priority",
            ),
            ("[controller.camera]\nk = 0.0\n", "controller.camera.k"),
        ] {
            let e = parse(extra).unwrap_err();
            assert!(e.contains("exp.toml") && e.contains(key), "{e}");
        }
        let e = ControllerConfig::parse("[experiment]\nname = \"x\"\nduration_s = -1.0\n", Path::new("e.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("experiment.duration_s"), "{e}");
    }

    #[test]
    fn limits_beyond_the_arms_end_stops_saturation_or_sensor_range_are_refused_with_the_remedy() {
        // Regression: the old default joint 2 limit (2.6 rad) lay beyond the
        // 2.5 rad end stop, and a torque limit equal to the saturation passed.
        for (extra, key, remedy) in [
            (
                "[controller.safety]\nq_max_rad = [2.5, 2.6]\n",
                "controller.safety.q_max_rad",
                "joint 2: 2.6 rad is not 0.05 rad inside the end stop (plant.q_max_rad = 2.5 rad): set it to at most 2.450 rad",
            ),
            (
                "[controller.safety]\nq_min_rad = [-2.6, -2.4]\n",
                "controller.safety.q_min_rad",
                "joint 1: -2.6 rad is not 0.05 rad inside the end stop (plant.q_min_rad = -2.6 rad): set it to at least -2.550 rad",
            ),
            (
                "[controller.safety]\ntorque_max_nm = [60.0, 10.0]\n",
                "controller.safety.torque_max_nm",
                "above 90 % of the amplifier saturation (plant.torque_max_nm = 60 N m): set it to at most 54.000 N m",
            ),
            (
                "[controller.safety]\nforce_max_n = 95.0\n",
                "controller.safety.force_max_n",
                "(sensors.force_range_n = 100 N): set it to at most 90.0 N",
            ),
            (
                "[plant]\nq_max_rad = [2.0, 2.5]\n",
                "controller.safety.q_max_rad",
                "joint 1: 2.5 rad is not 0.05 rad inside the end stop (plant.q_max_rad = 2 rad)",
            ),
            (
                "[sensors]\nforce_range_n = 50.0\n",
                "controller.safety.force_max_n",
                "set it to at most 45.0 N",
            ),
        ] {
            let e = parse(extra).unwrap_err();
            assert!(e.contains("exp.toml") && e.contains(key) && e.contains(remedy), "{e}");
        }
        // Exactly at the margins is allowed.
        let c = parse(
            "[controller.safety]\nq_max_rad = [2.55, 2.45]\nq_min_rad = [-2.55, -2.45]\ntorque_max_nm = [54.0, 27.0]\nforce_max_n = 90.0\n",
        )
        .unwrap();
        assert_eq!(c.safety_limits().torque_max, [54.0, 27.0]);
        assert_eq!(c.arm_limits, ArmLimits::default());
    }

    #[test]
    fn the_default_limits_are_valid_at_every_allowed_rate() {
        for rate in [100.0, 250.0, 500.0, 1000.0] {
            let text = format!("[experiment]\nname = \"t\"\nduration_s = 2.0\nrate_hz = {rate}\n");
            let c = ControllerConfig::parse(&text, Path::new("exp.toml")).unwrap_or_else(|e| panic!("{rate} Hz: {e}"));
            let l = c.safety_limits();
            assert!(
                l.sample_age_max_periods >= 1 && l.encoder_window_periods >= 2,
                "{rate} Hz: {l:?}"
            );
        }
    }

    #[test]
    fn collaborative_limits_convert_to_periods_and_bad_ones_name_the_key() {
        let c = parse("").unwrap();
        let l = c.safety_limits();
        assert_eq!((l.tip_speed_max, l.force_max, l.contact_force_max), (0.25, 80.0, 10.0));
        assert_eq!(l.torque_slew_max, [2.0, 1.0]);
        assert_eq!(l.sample_age_max_periods, 10);
        assert_eq!(l.encoder_window_periods, 50);
        assert_eq!(l.link_lengths, [0.35, 0.25]);
        for (extra, key) in [
            ("tip_speed_max_m_s = 0.0", "controller.safety.tip_speed_max_m_s"),
            (
                "tip_speed_tolerance_m_s = -0.1",
                "controller.safety.tip_speed_tolerance_m_s",
            ),
            (
                "tip_speed_damping_ns_per_m = -1.0",
                "controller.safety.tip_speed_damping_ns_per_m",
            ),
            ("contact_force_max_n = 90.0", "controller.safety.contact_force_max_n"),
            (
                "torque_slew_max_nm_per_s = [0.0, 500.0]",
                "controller.safety.torque_slew_max_nm_per_s",
            ),
            (
                "missing_window_periods = 200",
                "controller.safety.missing_window_periods",
            ),
            ("missing_max_in_window = 100", "controller.safety.missing_max_in_window"),
            ("rejected_window_s = 0.01", "controller.safety.rejected_window_s"),
            ("rejected_window_s = nan", "controller.safety.rejected_window_s"),
            (
                "rejected_max_in_window = 127",
                "controller.safety.rejected_max_in_window",
            ),
            ("sample_age_max_s = 0.001", "controller.safety.sample_age_max_s"),
            ("sample_age_max_s = -1.0", "controller.safety.sample_age_max_s"),
            ("encoder_window_s = 1.0", "controller.safety.encoder_window_s"),
            ("encoder_frozen_rad = 0.0", "controller.safety.encoder_frozen_rad"),
        ] {
            let e = parse(&format!("[controller.safety]\n{extra}\n")).unwrap_err();
            assert!(e.contains("exp.toml") && e.contains(key), "{e}");
        }
    }

    #[test]
    fn huge_timeouts_and_durations_are_refused_with_the_key_not_a_panic_at_run() {
        // Regression: these reached Duration::from_secs_f64 and panicked.
        for (extra, key) in [
            (
                "[controller.cycle]\nlockstep_timeout_ms = 1e300\n",
                "controller.cycle.lockstep_timeout_ms",
            ),
            (
                "[controller.safety]\nready_timeout_s = 1e20\n",
                "controller.safety.ready_timeout_s",
            ),
            (
                "[controller.safety]\nstatus_timeout_s = inf\n",
                "controller.safety.status_timeout_s",
            ),
        ] {
            let e = parse(extra).unwrap_err();
            assert!(e.contains("exp.toml") && e.contains(key), "{e}");
        }
        let e = ControllerConfig::parse("[experiment]\nname = \"x\"\nduration_s = 1e308\n", Path::new("e.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("experiment.duration_s") && e.contains("one day"), "{e}");
        // The largest allowed values convert.
        let c = parse(
            "[controller.cycle]\nlockstep_timeout_ms = 3600000.0\n[controller.safety]\nready_timeout_s = 3600.0\n",
        )
        .unwrap();
        assert_eq!(
            c.loop_config(ClockMode::Lockstep, false).ready_timeout,
            Duration::from_secs(3600)
        );
    }

    #[test]
    fn arm_and_camera_estimates_that_are_nan_infinite_negative_or_zero_are_refused_with_the_key() {
        // Regression: only controller.arm.l1 and l2 were checked.
        for (extra, key) in [
            ("[controller.arm]\nm1 = nan\n", "controller.arm.m1"),
            ("[controller.arm]\nm2 = 0.0\n", "controller.arm.m2"),
            ("[controller.arm]\ni1 = -0.1\n", "controller.arm.i1"),
            ("[controller.arm]\nlc2 = inf\n", "controller.arm.lc2"),
            ("[controller.arm]\nrotor2 = -1.0\n", "controller.arm.rotor2"),
            ("[controller.arm]\nl2 = -0.25\n", "controller.arm.l2"),
            (
                "[controller.arm]\nlc2 = 0.0\ni2 = 0.0\nrotor2 = 0.0\n",
                "controller.arm",
            ),
            ("[controller.camera]\nphi = nan\n", "controller.camera.phi"),
            ("[controller.camera]\noffset = [nan, 0.0]\n", "controller.camera.offset"),
            ("[controller.camera]\nk = inf\n", "controller.camera.k"),
        ] {
            let e = parse(extra).unwrap_err();
            assert!(
                e.contains("exp.toml") && e.contains(&format!("`{key}`")),
                "{extra}: {e}"
            );
        }
    }

    #[test]
    fn arrays_of_the_wrong_length_are_refused_with_the_key() {
        for (extra, key) in [
            ("[controller.safety]\ntorque_max_nm = [5.0]\n", "torque_max_nm"),
            (
                "[controller.safety]\ntorque_max_nm = [5.0, 2.0, 1.0]\n",
                "torque_max_nm",
            ),
            ("[controller.camera]\noffset = [0.0, 0.0, 0.0]\n", "offset"),
        ] {
            let e = parse(extra).unwrap_err();
            assert!(e.contains("exp.toml") && e.contains(key), "{extra}: {e}");
        }
    }

    #[test]
    fn missing_file_names_the_file() {
        let e = ControllerConfig::load(Path::new("/nonexistent/exp.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/exp.toml"), "{e}");
    }

    const LAW: &str = "[controller.law]\nscenario = \"robot-human\"\ntask_space = \"cartesian\"\nn = 4\nk_x = 2.0\n\
        alpha = 10.0\nk_s = [0.05, 0.05]\nl_d = [0.5, 0.5, 0.5]\n\
        trajectory = { kind = \"setpoint\", position = [-0.4, 0.2] }\nregion = { n_x = 2, radius = [0.1, 0.1] }\n";

    #[test]
    fn theorem1_warning_names_the_gain_in_one_line() {
        // The paper's own experiment 2 uses K_s = diag(0.05, 0.05).
        let c = parse(LAW).unwrap();
        let law: Vec<_> = c.warnings.iter().filter(|w| w.contains("controller.law")).collect();
        assert_eq!(law.len(), 1, "{:?}", c.warnings);
        let w = law[0];
        assert!(w.contains("controller.law.k_s") && w.contains("theorem 1"), "{w}");
        assert!(!w.contains('\n'));
        assert!(c.law().is_ok());
    }

    #[test]
    fn law_errors_name_file_and_key_and_a_missing_law_is_refused_at_use() {
        let e = parse(&LAW.replace("alpha = 10.0", "alpha = -1.0")).unwrap_err();
        assert!(e.contains("exp.toml") && e.contains("controller.law.alpha"), "{e}");
        let e = parse(&LAW.replace("alpha = 10.0", "alpha = 10.0\nbogus = 1")).unwrap_err();
        assert!(e.contains("exp.toml") && e.contains("bogus"), "{e}");
        let c = parse("").unwrap();
        let e = c.law().unwrap_err().to_string();
        assert!(e.contains("exp.toml") && e.contains("controller.law"), "{e}");
    }
}
