//! The simulated ECU's view of the experiment file.
//!
//! The file is shared with the controller (see [`srx_arm::experiment`]):
//! `[experiment]` is common, `[controller]` belongs to the controller and is
//! accepted here without being read ([`OtherSection`]) but for the keys of
//! `[controller.law]` that say where the law is ([`LawGeometry`]: the
//! person page draws them), and the four sections below are the simulator's own:
//!
//! - `[plant]` ([`PlantConfig`]): the "true" arm (`[plant.arm]`), the friction
//!   and steady disturbance the controller does not model, joint end stops,
//!   amplifier saturation, the ECU's command limit and watchdog, the start pose;
//! - `[camera]` ([`CameraConfig`]): the true PSD camera mapping, field of view, noise;
//! - `[sensors]` ([`SensorConfig`]): encoder resolution, the velocity filter,
//!   force-sensor noise, bias and range;
//! - `[person]` ([`PersonConfig`]): the person who guides the arm.
//!
//! Every section and key is optional except `[experiment]` (defaults are the
//! contract's geometry and plausible values); unknown keys are refused, and
//! every error names the file and the dotted key.

use serde::{Deserialize, Serialize};
use srx_arm::experiment::law::LawGeometry;
use srx_arm::experiment::{self, ConfigError, ExperimentSection, OtherSection};
use srx_arm::model::{ArmParams, Camera, Vec2};
use std::path::Path;

/// The whole experiment file as the simulator reads it.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// `[experiment]`: shared with the controller.
    pub experiment: ExperimentSection,
    /// `[arm]`: the joint drives, shared with the controller (the drives
    /// emulated: `crate::drives`).
    #[serde(default)]
    pub arm: srx_arm::experiment::joints::ArmSection,
    /// `[controller]`: the controller's; not interpreted here.
    #[serde(default)]
    pub controller: OtherSection,
    /// `[plant]`.
    #[serde(default)]
    pub plant: PlantConfig,
    /// `[camera]`.
    #[serde(default)]
    pub camera: CameraConfig,
    /// `[sensors]`.
    #[serde(default)]
    pub sensors: SensorConfig,
    /// `[person]`.
    #[serde(default)]
    pub person: PersonConfig,
    /// The geometry keys of `[controller.law]`, typed as the controller
    /// types them (read from the same text by [`SimConfig::parse`]; not a
    /// section of its own).
    #[serde(skip)]
    law: Option<LawGeometry>,
}

/// `[plant]`: the true arm and what the ECU does with commands.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// `[plant.arm]`: the true link parameters (the controller only has estimates).
    pub arm: ArmParams,
    /// Viscous friction per joint \[N m s/rad\] (part of the unmodelled torque d).
    pub viscous_nms_per_rad: [f64; 2],
    /// Coulomb friction level per joint \[N m\], smoothed as c tanh(qd / v_s).
    pub coulomb_nm: [f64; 2],
    /// Velocity scale v_s of the tanh smoothing of Coulomb friction \[rad/s\].
    pub coulomb_smoothing_rad_s: f64,
    /// Constant disturbance torque per joint \[N m\] (cable carrier, a slight
    /// tilt): the steady part of d that the person learns to cancel.
    pub bias_torque_nm: [f64; 2],
    /// Lower joint limits (where the end stops begin) \[rad\].
    pub q_min_rad: [f64; 2],
    /// Upper joint limits \[rad\].
    pub q_max_rad: [f64; 2],
    /// End-stop stiffness \[N m/rad\].
    pub stop_stiffness_nm_per_rad: f64,
    /// End-stop damping while in contact \[N m s/rad\].
    pub stop_damping_nms_per_rad: f64,
    /// Amplifier saturation per joint \[N m\]: the most torque the motors give.
    pub torque_max_nm: [f64; 2],
    /// The ECU rejects a TorqueCmd with |tau_i| above this \[N m\] (counted as RejectedLimit).
    pub command_limit_nm: [f64; 2],
    /// Periods without a valid command, while enabled, before the watchdog
    /// fires: a stop (`stop`), then Fault CommandTimeout.
    pub watchdog_periods: u32,
    /// How the ECU stops on the watchdog, a QuickStop or an EmergencyStop
    /// while Enabled: `"quick"` (default, an SS1 stop: brake on the ECU's own
    /// encoders, then torque off) or `"coast"` (torque off at once; kept only
    /// to measure what the quick stop buys).
    pub stop: StopMode,
    /// Quick stop: deceleration of the velocity reference \[rad/s^2\]: the
    /// reference falls linearly from the joint speeds at the fault to zero in
    /// T_stop = max_i |qd0_i| / stop_decel_rad_s2. Default 20: 0.3 s from the
    /// controller's 6 rad/s limit, within the amplifiers' torque on both joints.
    pub stop_decel_rad_s2: f64,
    /// Quick stop: velocity gain per joint of the braking torque
    /// tau = kv (qd_ref - qd) \[N m s/rad\] (clamped to `torque_max_nm`).
    /// Default [250, 40]: about 0.7 damping of the loop through the 2 ms
    /// encoder velocity filter with the links' inertias, and a brake that
    /// holds a person's 25 N pull to a few cm/s.
    pub stop_kv_nms_per_rad: [f64; 2],
    /// Quick stop: the longest it brakes before torque off, at rest or not
    /// \[s\]. Default 0.5: T_stop from 6 rad/s plus the brake's settling.
    pub stop_max_s: f64,
    /// The ECU judges the arm at rest (EcuStatus AtRest) when every |qd_i|
    /// from its encoders is below this \[rad/s\]. Enable and ResetFaults need it,
    /// and a quick stop ends on it.
    pub rest_qd_rad_s: f64,
    /// The drive's dynamic brake, on whenever the ECU's torque is off (every
    /// state but Enabled and QuickStop): the shorted windings damp each joint
    /// with tau = -d qd \[N m s/rad\], needing neither power nor encoders, so
    /// a person can move the held arm slowly but not fling it. Default
    /// [150, 30]: a 25 N pull at the tip moves it at most about 0.05 m/s.
    /// [0, 0]: no dynamic brake (a free arm after a stop, protocol 2.0's).
    pub hold_damping_nms_per_rad: [f64; 2],
    /// The most torque the dynamic brake gives per joint \[N m\] (the
    /// windings' current limit): the bound of the hold.
    pub hold_torque_max_nm: [f64; 2],
    /// Largest internal integration step \[s\]; the step used is the control
    /// period divided into equal steps no longer than this. At most 1e-4.
    pub max_step_s: f64,
    /// Joint angles at the start \[rad\].
    pub q0_rad: [f64; 2],
    /// Joint velocities at the start \[rad/s\].
    pub qd0_rad_s: [f64; 2],
    /// `[plant.payload]`: a mass the end effector picks up mid-run (absent:
    /// none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub payload: Option<PayloadConfig>,
}

/// `[plant.payload]`: a point mass picked up at the end effector at a given
/// time, which changes the true theta_d (the controller is not told).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadConfig {
    /// The mass \[kg\], > 0.
    pub mass_kg: f64,
    /// When it is picked up, experiment time \[s\], >= 0.
    pub at_s: f64,
}

impl PayloadConfig {
    /// What the mass adds to theta_d (3) as a point mass at the tip, a
    /// distance l2 from joint 2: m (l1^2 + l2^2), m l1 l2, m l2^2 (the link-2
    /// terms of `ArmParams::theta` with lc2 = l2 and no inertia of its own).
    pub fn theta_delta(&self, l1: f64, l2: f64) -> srx_arm::model::Theta {
        let m = self.mass_kg;
        srx_arm::model::Theta::new(m * (l1 * l1 + l2 * l2), m * l1 * l2, m * l2 * l2)
    }
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            arm: ArmParams::default(),
            viscous_nms_per_rad: [0.8, 0.4],
            coulomb_nm: [0.6, 0.3],
            coulomb_smoothing_rad_s: 0.001,
            bias_torque_nm: [0.0, 0.0],
            q_min_rad: [-2.6, -2.5],
            q_max_rad: [2.6, 2.5],
            stop_stiffness_nm_per_rad: 5000.0,
            stop_damping_nms_per_rad: 20.0,
            torque_max_nm: [60.0, 30.0],
            command_limit_nm: [100.0, 50.0],
            watchdog_periods: 3,
            stop: StopMode::Quick,
            stop_decel_rad_s2: 20.0,
            stop_kv_nms_per_rad: [250.0, 40.0],
            stop_max_s: 0.5,
            rest_qd_rad_s: 0.05,
            hold_damping_nms_per_rad: [150.0, 30.0],
            hold_torque_max_nm: [60.0, 30.0],
            max_step_s: 1e-4,
            q0_rad: [0.0, 1.0],
            qd0_rad_s: [0.0, 0.0],
            payload: None,
        }
    }
}

/// `[plant] stop`: what the ECU does with the torque when it must stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopMode {
    /// SS1: brake along the path on the ECU's own encoders, then torque off.
    Quick,
    /// Torque off at once (STO): the arm coasts on friction. For
    /// before/after measurements only.
    Coast,
}

/// `[camera]`: the true PSD camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Scale k \[V/m\].
    pub k_v_per_m: f64,
    /// Rotation phi of the image axes against the base axes \[rad\].
    pub phi_rad: f64,
    /// Image coordinates o of the base origin \[V\].
    pub offset_v: [f64; 2],
    /// Image centre \[V\]: the field of view is centre +/- fov_half_v per axis.
    pub centre_v: [f64; 2],
    /// Half-width of the field of view on each image axis \[V\].
    pub fov_half_v: [f64; 2],
    /// Measurement noise, rms per axis \[V\].
    pub noise_v: f64,
    /// Reported spot intensity while seen \[%\].
    pub intensity_pct: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            k_v_per_m: 20.0,
            phi_rad: 0.0,
            offset_v: [-7.0, -5.0],
            centre_v: [0.0, 0.0],
            fov_half_v: [3.0, 3.0],
            noise_v: 0.002,
            intensity_pct: 80.0,
        }
    }
}

impl CameraConfig {
    /// The camera mapping x_I = k R(phi) r + o.
    pub fn camera(&self) -> Camera {
        Camera {
            k: self.k_v_per_m,
            phi: self.phi_rad,
            offset: self.offset_v,
        }
    }
}

/// `[sensors]`: encoders, velocity and force sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Encoder resolution \[rad\] (positions are reported quantised to this).
    pub encoder_resolution_rad: f64,
    /// Time constant of the first-order filter on the difference of quantised
    /// positions that the ECU reports as joint velocity \[s\].
    pub velocity_filter_s: f64,
    /// Force sensor noise, rms per axis \[N\].
    pub force_noise_n: f64,
    /// Force sensor bias per axis \[N\].
    pub force_bias_n: [f64; 2],
    /// Force sensor range per axis \[N\]: beyond it the reading clips and the
    /// status is Saturated.
    pub force_range_n: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig {
            encoder_resolution_rad: 1e-5,
            velocity_filter_s: 0.002,
            force_noise_n: 0.05,
            force_bias_n: [0.0, 0.0],
            force_range_n: 100.0,
        }
    }
}

/// What the simulated person does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PersonTask {
    /// Hands off the whole run.
    None,
    /// Experiment 1 (human first, robot last): pull the end effector into the
    /// camera's view, let go once it has been in view for `release_after_s`.
    PullIntoView,
    /// Experiment 2 (robot first, human last): wait while the robot drives;
    /// once within `engage_radius_m` of `robot_goal_m`, guide it to `target_m`.
    GuideToTarget,
}

/// `[person]`: the person who guides the arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PersonConfig {
    /// What the person does.
    pub task: PersonTask,
    /// Stiffness of the pull toward the intended point \[N/m\].
    pub stiffness_n_per_m: f64,
    /// Damping on the perceived velocity \[N s/m\].
    pub damping_ns_per_m: f64,
    /// Damping of the arm's own tissue, not delayed, while the hand is on \[N s/m\].
    pub intrinsic_damping_ns_per_m: f64,
    /// Largest force the person applies \[N\].
    pub force_max_n: f64,
    /// Speed at which the point the person pulls toward travels to the intended point \[m/s\].
    pub approach_speed_m_s: f64,
    /// Reaction delay: the person acts on what the arm did this long ago \[s\].
    pub reaction_delay_s: f64,
    /// Time constant of the muscle low-pass \[s\].
    pub muscle_time_s: f64,
    /// Gain of the integral (adaptive feed-forward) term [N/(m s)]; 0 disables it.
    pub integral_gain_n_per_m_s: f64,
    /// PullIntoView: where the person pulls to \[m\] (base frame).
    pub intended_point_m: [f64; 2],
    /// PullIntoView: how long the spot must have been in view before letting go \[s\].
    pub release_after_s: f64,
    /// GuideToTarget: the robot's approximate goal r_d that the person watches \[m\].
    pub robot_goal_m: [f64; 2],
    /// GuideToTarget: the person takes over within this distance of `robot_goal_m` \[m\].
    pub engage_radius_m: f64,
    /// GuideToTarget: the true target the person guides to (the robot does not know it) \[m\].
    pub target_m: [f64; 2],
    /// GuideToTarget: the person also takes over when the arm has come to rest
    /// (below 1 cm/s for 0.3 s) within this distance of `robot_goal_m` \[m\]:
    /// a robot whose region error vanishes at the circle may stop just short
    /// of it. 0 turns this off.
    pub engage_at_rest_within_m: f64,
    /// Whether the person guides with the handle's enabling switch held (the
    /// ForceSensor's HandleSwitch, docs/experiments.md "Hand guiding"): true
    /// by default; false is the paper's person, who has no switch, so the
    /// controller sees every force as it did before the switch existed.
    pub enabling_switch: bool,
    /// `[person.adapt]`: the hand adapts its impedance (co-contraction) to
    /// the error it feels (person.rs); absent: a fixed impedance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adapt: Option<ImpedanceAdaptConfig>,
}

/// `[person.adapt]`: impedance adaptation of the hand (person.rs, after
/// Franklin et al. 2008): a co-contraction stiffness K_c, acting without
/// the reaction delay, grows with the size of the error between where the
/// person means the arm to be and where it is, and relaxes back to 0 when
/// that error is small; its damping is `damping_per_stiffness_s` K_c.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImpedanceAdaptConfig {
    /// Stiffening rate: dK/dt per metre of error \[N/m per m s\] (alpha of
    /// the V-shaped rule).
    pub stiffening_n_per_m2_s: f64,
    /// The error a person does not react to \[m\]: below it K_c relaxes
    /// (gamma of the rule, as an error).
    pub error_dead_m: f64,
    /// Time constant of the relaxation of K_c back to 0 \[s\].
    pub relax_time_s: f64,
    /// The largest K_c the hand reaches (full co-contraction) \[N/m\].
    pub stiffness_max_n_per_m: f64,
    /// Intrinsic damping per unit of K_c: D_c = this * K_c \[s\].
    pub damping_per_stiffness_s: f64,
    /// Weight of the velocity error in the felt error \[s\]:
    /// e = |p_v - r| + w |v_v - v| (p_v, v_v: the intended point and its velocity).
    pub velocity_weight_s: f64,
}

impl Default for PersonConfig {
    fn default() -> Self {
        PersonConfig {
            task: PersonTask::None,
            stiffness_n_per_m: 150.0,
            damping_ns_per_m: 20.0,
            intrinsic_damping_ns_per_m: 20.0,
            force_max_n: 25.0,
            approach_speed_m_s: 0.15,
            reaction_delay_s: 0.15,
            muscle_time_s: 0.04,
            integral_gain_n_per_m_s: 0.0,
            intended_point_m: [0.35, 0.25],
            release_after_s: 0.5,
            robot_goal_m: [-0.4, 0.2],
            engage_radius_m: 0.1,
            target_m: [-0.43, 0.18],
            enabling_switch: true,
            engage_at_rest_within_m: 0.15,
            adapt: None,
        }
    }
}

impl SimConfig {
    /// Read, parse and check an experiment file.
    pub fn load(file: &Path) -> Result<SimConfig, ConfigError> {
        SimConfig::parse(&experiment::read_text(file)?, file)
    }

    /// Parse and check experiment text; `file` names the source in errors.
    /// `[controller.law]`'s geometry keys, if the file has that section, are
    /// read with the controller's types ([`SimConfig::law`]): one the
    /// controller would refuse to read is refused here too.
    pub fn parse(text: &str, file: &Path) -> Result<SimConfig, ConfigError> {
        let mut cfg: SimConfig = experiment::parse(text, file)?;
        cfg.validate(file)?;
        // Every number of every section (the controller's too) within the
        // physical ranges of a desk-sized arm, after the sections' own checks.
        experiment::ranges::check(&cfg, file)?;
        cfg.law = LawGeometry::parse(text, file)?;
        Ok(cfg)
    }

    /// Where the law is and what it tracks, as `[controller.law]` says
    /// (`None`: the file has no law, or the configuration was not read from
    /// a file).
    pub fn law(&self) -> Option<&LawGeometry> {
        self.law.as_ref()
    }

    /// The simulator's own sections (`plant`, `camera`, `sensors`, `person`)
    /// that experiment `text` leaves out, so that they take their defaults:
    /// allowed, but worth a word (the binary warns), since a file that forgot
    /// `[person]` runs with a person who does nothing. Empty for text that
    /// does not parse (its error is reported by [`SimConfig::parse`]).
    pub fn absent_sections(text: &str) -> Vec<&'static str> {
        let Ok(t) = toml::from_str::<toml::Table>(text) else {
            return Vec::new();
        };
        ["plant", "camera", "sensors", "person"]
            .into_iter()
            .filter(|s| !t.contains_key(*s))
            .collect()
    }

    /// A configuration with the given `[experiment]` and every other section
    /// at its default (for tests and the demo).
    pub fn with_experiment(experiment: ExperimentSection) -> SimConfig {
        SimConfig {
            experiment,
            arm: Default::default(),
            controller: None,
            plant: PlantConfig::default(),
            camera: CameraConfig::default(),
            sensors: SensorConfig::default(),
            person: PersonConfig::default(),
            law: None,
        }
    }

    /// Check the values the types cannot; errors name the file and the key.
    pub fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        self.experiment.validate(file)?;
        self.arm.validate(file, self.experiment.rate_hz)?;
        let bad = |key: &str, why: &str| Err(ConfigError::invalid(file, key, why));
        let p = &self.plant;
        let a = &p.arm;
        experiment::check_arm(file, "plant.arm", a)?;
        non_negative_pair(file, "plant.viscous_nms_per_rad", p.viscous_nms_per_rad)?;
        non_negative_pair(file, "plant.coulomb_nm", p.coulomb_nm)?;
        positive(file, "plant.coulomb_smoothing_rad_s", p.coulomb_smoothing_rad_s)?;
        finite_pair(file, "plant.bias_torque_nm", p.bias_torque_nm)?;
        finite_pair(file, "plant.q_min_rad", p.q_min_rad)?;
        finite_pair(file, "plant.q_max_rad", p.q_max_rad)?;
        for i in 0..2 {
            if p.q_min_rad[i] >= p.q_max_rad[i] {
                return bad("plant.q_min_rad", "must be below plant.q_max_rad on each joint");
            }
            // The encoder frame carries +/-5.24 rad.
            if p.q_min_rad[i] < -5.0 || p.q_max_rad[i] > 5.0 {
                return bad(
                    "plant.q_min_rad",
                    "joint limits must lie within +/-5 rad (the JointState range)",
                );
            }
            if p.q0_rad[i] < p.q_min_rad[i] || p.q0_rad[i] > p.q_max_rad[i] {
                return bad(
                    "plant.q0_rad",
                    "must lie within the joint limits plant.q_min_rad .. plant.q_max_rad",
                );
            }
        }
        positive(file, "plant.stop_stiffness_nm_per_rad", p.stop_stiffness_nm_per_rad)?;
        non_negative(file, "plant.stop_damping_nms_per_rad", p.stop_damping_nms_per_rad)?;
        positive_pair(file, "plant.torque_max_nm", p.torque_max_nm)?;
        let echo_max = srx_driver::messages::JointState::TAU_ECHO1.max;
        if p.torque_max_nm.iter().any(|&v| v > echo_max) {
            return bad(
                "plant.torque_max_nm",
                &format!(
                    "must be at most {echo_max} N m (the range of the torque echo, JointState.TauEcho1 and JointVelocity.TauEcho2)"
                ),
            );
        }
        positive_pair(file, "plant.command_limit_nm", p.command_limit_nm)?;
        let range = [
            srx_driver::messages::TorqueCmd::TAU1.max,
            srx_driver::messages::TorqueCmd::TAU2.max,
        ];
        if p.command_limit_nm.iter().zip(range).any(|(&v, r)| v > r) {
            return bad(
                "plant.command_limit_nm",
                &format!(
                    "must be at most [{}, {}] N m (the TorqueCmd range of Tau1, Tau2)",
                    range[0], range[1]
                ),
            );
        }
        if p.watchdog_periods == 0 {
            return bad("plant.watchdog_periods", "must be at least 1");
        }
        positive(file, "plant.stop_decel_rad_s2", p.stop_decel_rad_s2)?;
        positive_pair(file, "plant.stop_kv_nms_per_rad", p.stop_kv_nms_per_rad)?;
        if !(p.stop_max_s.is_finite() && p.stop_max_s > 0.0 && p.stop_max_s <= 5.0) {
            return bad("plant.stop_max_s", "must be positive and at most 5 s");
        }
        positive(file, "plant.rest_qd_rad_s", p.rest_qd_rad_s)?;
        non_negative_pair(file, "plant.hold_damping_nms_per_rad", p.hold_damping_nms_per_rad)?;
        non_negative_pair(file, "plant.hold_torque_max_nm", p.hold_torque_max_nm)?;
        // At least 1 us: at most 10,000 internal steps per 10 ms period.
        if !(p.max_step_s.is_finite() && (1e-6..=1e-4).contains(&p.max_step_s)) {
            return bad("plant.max_step_s", "must be between 1e-6 s (1 us) and 1e-4 s (0.1 ms)");
        }
        finite_pair(file, "plant.q0_rad", p.q0_rad)?;
        finite_pair(file, "plant.qd0_rad_s", p.qd0_rad_s)?;
        if let Some(pl) = &p.payload {
            positive(file, "plant.payload.mass_kg", pl.mass_kg)?;
            if !(pl.at_s.is_finite() && pl.at_s >= 0.0) {
                return bad("plant.payload.at_s", "must be a finite time >= 0 s");
            }
        }

        let c = &self.camera;
        positive(file, "camera.k_v_per_m", c.k_v_per_m)?;
        if !c.phi_rad.is_finite() {
            return bad("camera.phi_rad", "must be a finite angle");
        }
        finite_pair(file, "camera.offset_v", c.offset_v)?;
        finite_pair(file, "camera.centre_v", c.centre_v)?;
        positive_pair(file, "camera.fov_half_v", c.fov_half_v)?;
        for i in 0..2 {
            if (c.centre_v[i].abs() + c.fov_half_v[i]) > 16.0 {
                return bad(
                    "camera.fov_half_v",
                    "the field of view must lie within +/-16 V (the PsdCamera range)",
                );
            }
        }
        non_negative(file, "camera.noise_v", c.noise_v)?;
        if !(0.0..=102.0).contains(&c.intensity_pct) {
            return bad("camera.intensity_pct", "must be between 0 and 102 %");
        }

        let s = &self.sensors;
        positive(file, "sensors.encoder_resolution_rad", s.encoder_resolution_rad)?;
        positive(file, "sensors.velocity_filter_s", s.velocity_filter_s)?;
        non_negative(file, "sensors.force_noise_n", s.force_noise_n)?;
        finite_pair(file, "sensors.force_bias_n", s.force_bias_n)?;
        positive(file, "sensors.force_range_n", s.force_range_n)?;
        if s.force_range_n > 327.0 {
            return bad("sensors.force_range_n", "must be at most 327 N (the ForceSensor range)");
        }

        let h = &self.person;
        non_negative(file, "person.stiffness_n_per_m", h.stiffness_n_per_m)?;
        non_negative(file, "person.damping_ns_per_m", h.damping_ns_per_m)?;
        non_negative(file, "person.intrinsic_damping_ns_per_m", h.intrinsic_damping_ns_per_m)?;
        positive(file, "person.force_max_n", h.force_max_n)?;
        positive(file, "person.approach_speed_m_s", h.approach_speed_m_s)?;
        if !(h.reaction_delay_s.is_finite() && (0.0..=2.0).contains(&h.reaction_delay_s)) {
            return bad("person.reaction_delay_s", "must be between 0 and 2 s");
        }
        positive(file, "person.muscle_time_s", h.muscle_time_s)?;
        non_negative(file, "person.integral_gain_n_per_m_s", h.integral_gain_n_per_m_s)?;
        finite_pair(file, "person.intended_point_m", h.intended_point_m)?;
        non_negative(file, "person.release_after_s", h.release_after_s)?;
        finite_pair(file, "person.robot_goal_m", h.robot_goal_m)?;
        positive(file, "person.engage_radius_m", h.engage_radius_m)?;
        finite_pair(file, "person.target_m", h.target_m)?;
        non_negative(file, "person.engage_at_rest_within_m", h.engage_at_rest_within_m)?;
        if let Some(a) = &h.adapt {
            non_negative(file, "person.adapt.stiffening_n_per_m2_s", a.stiffening_n_per_m2_s)?;
            non_negative(file, "person.adapt.error_dead_m", a.error_dead_m)?;
            positive(file, "person.adapt.relax_time_s", a.relax_time_s)?;
            non_negative(file, "person.adapt.velocity_weight_s", a.velocity_weight_s)?;
            positive(file, "person.adapt.stiffness_max_n_per_m", a.stiffness_max_n_per_m)?;
            non_negative(file, "person.adapt.damping_per_stiffness_s", a.damping_per_stiffness_s)?;
        }
        let reach = a.l1 + a.l2;
        for (key, pt) in [
            ("person.intended_point_m", h.intended_point_m),
            ("person.target_m", h.target_m),
        ] {
            let n = Vec2::new(pt[0], pt[1]).norm();
            if n > reach || n < (a.l1 - a.l2).abs() {
                return bad(key, "is out of the arm's reach");
            }
        }
        Ok(())
    }

    /// The control period T \[s\].
    pub fn period_s(&self) -> f64 {
        self.experiment.period_s()
    }

    /// The internal integration step: T divided into the fewest equal steps
    /// no longer than `plant.max_step_s`.
    pub fn internal_step_s(&self) -> f64 {
        let t = self.period_s();
        let n = (t / self.plant.max_step_s).ceil().max(1.0);
        t / n
    }
}

fn positive(file: &Path, key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(file, key, "must be a positive number"))
    }
}

fn non_negative(file: &Path, key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::invalid(file, key, "must be zero or a positive number"))
    }
}

fn finite_pair(file: &Path, key: &str, v: [f64; 2]) -> Result<(), ConfigError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ConfigError::invalid(file, key, "must be two finite numbers"))
    }
}

fn positive_pair(file: &Path, key: &str, v: [f64; 2]) -> Result<(), ConfigError> {
    if v.iter().all(|x| x.is_finite() && *x > 0.0) {
        Ok(())
    } else {
        Err(ConfigError::invalid(file, key, "must be two positive numbers"))
    }
}

fn non_negative_pair(file: &Path, key: &str, v: [f64; 2]) -> Result<(), ConfigError> {
    if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
        Ok(())
    } else {
        Err(ConfigError::invalid(file, key, "must be two numbers, zero or positive"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = "[experiment]\nname = \"t\"\nduration_s = 1.0\n";

    #[test]
    fn defaults_are_valid() {
        let c = SimConfig::parse(MIN, Path::new("e.toml")).unwrap();
        assert_eq!(c.camera.offset_v, [-7.0, -5.0]);
        assert!((c.internal_step_s() - 1e-4).abs() < 1e-12);
    }

    #[test]
    fn unknown_key_in_a_sim_section_is_named() {
        let text = format!("{MIN}[person]\nstifness_n_per_m = 3.0\n");
        let e = SimConfig::parse(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.starts_with("e.toml:") && e.contains("stifness_n_per_m"), "{e}");
    }

    #[test]
    fn controller_section_is_accepted() {
        let text = format!("{MIN}[controller]\nalpha = 50.0\n");
        let c = SimConfig::parse(&text, Path::new("e.toml")).expect("accepted");
        assert_eq!(c.law(), None, "no [controller.law], nothing to draw");
    }

    #[test]
    fn the_laws_geometry_is_read_as_the_controller_reads_it_and_a_bad_one_refused() {
        let law = "[controller.law]\nscenario = \"robot-human\"\ntask_space = \"cartesian\"\nk_x = 2.0\n\
                   region = { n_x = 2, radius = [0.1, 0.1] }\n\
                   trajectory = { kind = \"setpoint\", position = [-0.4, 0.2] }\n";
        let c = SimConfig::parse(&format!("{MIN}{law}"), Path::new("e.toml")).expect("accepted");
        let g = c.law().expect("the law's geometry");
        assert_eq!(g.region.radius, Some([0.1, 0.1]));
        assert_eq!(g.scenario, srx_arm::experiment::law::Scenario::RobotHuman);
        // The region's order has no default here, as it has none in the law.
        let text = format!("{MIN}{}", law.replace("n_x = 2, ", ""));
        let e = SimConfig::parse(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.starts_with("e.toml:") && e.contains("n_x"), "{e}");
    }

    #[test]
    fn bad_values_name_the_key() {
        let text = format!("{MIN}[plant]\nmax_step_s = 0.001\n");
        let e = SimConfig::parse(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.contains("plant.max_step_s"), "{e}");
        let text = format!("{MIN}[plant]\nq0_rad = [3.0, 0.0]\n");
        let e = SimConfig::parse(&text, Path::new("e.toml")).unwrap_err().to_string();
        assert!(e.contains("plant.q0_rad"), "{e}");
    }

    #[test]
    fn sections_left_out_are_named_so_their_defaults_are_not_silent() {
        assert_eq!(
            SimConfig::absent_sections(&format!("{MIN}[plant]\n[sensors]\n")),
            ["camera", "person"]
        );
        let all = format!("{MIN}[plant]\n[camera]\n[sensors]\n[person]\n");
        assert!(SimConfig::absent_sections(&all).is_empty());
    }

    #[test]
    fn internal_step_divides_the_period() {
        let text = "[experiment]\nname = \"t\"\nduration_s = 1.0\nrate_hz = 300.0\n";
        let c = SimConfig::parse(text, Path::new("e.toml")).unwrap();
        let n = c.period_s() / c.internal_step_s();
        assert!((n - n.round()).abs() < 1e-9 && c.internal_step_s() <= 1e-4);
    }
}
