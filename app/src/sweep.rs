//! `srx-controller sweep`: one experiment over many perturbed runs, in
//! parallel, with the acceptance criteria ([`crate::acceptance`]) counted.
//!
//! Each run is the experiment file with one set of perturbations applied to
//! its parsed values ([`Perturbation::apply`]), run headless
//! ([`demo::run_headless`]: lockstep, the simulated ECU stepped in line, no
//! recording, no figures), then checked. The axes:
//!
//! | axis | what changes | default range |
//! |---|---|---|
//! | seed | the simulated sensors' noise and the person's | `--seeds` per set, from `--seed` on |
//! | friction | the plant's true viscous and Coulomb friction, both joints, one factor (the bias torque is no friction and stays) | x0.5 .. x2, log-uniform |
//! | camera-k | the controller's estimate of the camera scale k | +/-10 % |
//! | camera-phi | the controller's estimate of the camera angle phi | +/-3 deg |
//! | camera-offset | the controller's estimate of the camera offset, each axis | +/-0.2 V |
//! | person | the model person's stiffness, damping (delayed and intrinsic), reaction delay and approach speed, each by its own factor | x(1 +/- 0.3) |
//! | person-target | where the person guides to (`target_m`) or pulls to (`intended_point_m`) | a uniform point in a 2 cm disc |
//!
//! The camera axes change only the controller's estimate, never the
//! simulated camera: a calibration error. A law in Cartesian space
//! (experiment 2) does not use the camera, so they change nothing there.
//!
//! Deterministic: perturbation set i is drawn from stream i of a ChaCha8
//! generator seeded with `--seed`, and run r uses the noise seed
//! `seed + r`, so the rows do not depend on `--jobs` or on the order in
//! which the workers take the runs.
//!
//! On a cluster ([`Shard`]): `--shard I/N` (or a Slurm array's or a
//! Kubernetes Indexed Job's index from the environment, [`Shard::from_env`])
//! runs only the runs r with r mod N = I of the whole sweep's plan, and
//! writes them as `sweep-shard-I-of-N.parquet` ([`table`]); `sweep merge`
//! ([`merge_shards`]) reads any set of shard files back into the table,
//! `sweep.csv` and the heatmap one unsharded sweep writes. Since a run's
//! perturbation and seed depend on its index only, the rows are the same
//! whatever the sharding (a test holds that).

pub mod table;

pub use table::{MetricValues, RunRecord, SweepMeta};

use crate::acceptance::{self, Criterion};
use crate::analysis::{Progress, Summary};
use crate::demo::{self, DemoError};
use crate::plot::{self, Heatmap, PlotError};
use crate::stop::StopRequest;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srx_controller::config::ControllerConfig;
use srx_controller::law::Scenario;
use srx_controller::law::config::TaskSpace;
use srx_sim_ecu::SimConfig;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A perturbation axis (for the heatmap and the grid).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// Plant friction scale factor.
    Friction,
    /// Camera k estimate error \[%\].
    CameraK,
    /// Camera phi estimate error \[deg\].
    CameraPhi,
    /// Camera offset estimate error, image axis 1 \[V\].
    CameraOffsetX,
    /// Camera offset estimate error, image axis 2 \[V\].
    CameraOffsetY,
    /// Person stiffness factor.
    PersonStiffness,
    /// Person damping factor.
    PersonDamping,
    /// Person reaction delay factor.
    PersonDelay,
    /// Person approach speed factor.
    PersonSpeed,
    /// Person target offset, x \[m\].
    PersonTargetX,
    /// Person target offset, y \[m\].
    PersonTargetY,
}

impl Axis {
    /// Every axis, in CSV order.
    pub const ALL: [Axis; 11] = [
        Axis::Friction,
        Axis::CameraK,
        Axis::CameraPhi,
        Axis::CameraOffsetX,
        Axis::CameraOffsetY,
        Axis::PersonStiffness,
        Axis::PersonDamping,
        Axis::PersonDelay,
        Axis::PersonSpeed,
        Axis::PersonTargetX,
        Axis::PersonTargetY,
    ];

    /// The name on the command line (`--heatmap friction,camera-k`).
    pub fn name(self) -> &'static str {
        match self {
            Axis::Friction => "friction",
            Axis::CameraK => "camera-k",
            Axis::CameraPhi => "camera-phi",
            Axis::CameraOffsetX => "camera-offset-x",
            Axis::CameraOffsetY => "camera-offset-y",
            Axis::PersonStiffness => "person-stiffness",
            Axis::PersonDamping => "person-damping",
            Axis::PersonDelay => "person-delay",
            Axis::PersonSpeed => "person-speed",
            Axis::PersonTargetX => "person-target-x",
            Axis::PersonTargetY => "person-target-y",
        }
    }

    /// The CSV column of the axis's value.
    pub fn column(self) -> &'static str {
        match self {
            Axis::Friction => "friction_scale",
            Axis::CameraK => "camera_k_err_pct",
            Axis::CameraPhi => "camera_phi_err_deg",
            Axis::CameraOffsetX => "camera_offset_err_x_v",
            Axis::CameraOffsetY => "camera_offset_err_y_v",
            Axis::PersonStiffness => "person_stiffness_scale",
            Axis::PersonDamping => "person_damping_scale",
            Axis::PersonDelay => "person_reaction_delay_scale",
            Axis::PersonSpeed => "person_speed_scale",
            Axis::PersonTargetX => "person_target_dx_m",
            Axis::PersonTargetY => "person_target_dy_m",
        }
    }

    /// An axis label for the figure.
    pub fn label(self) -> &'static str {
        match self {
            Axis::Friction => "plant friction scale (viscous and Coulomb)",
            Axis::CameraK => "camera k estimate error [%]",
            Axis::CameraPhi => "camera phi estimate error [deg]",
            Axis::CameraOffsetX => "camera offset estimate error, axis 1 [V]",
            Axis::CameraOffsetY => "camera offset estimate error, axis 2 [V]",
            Axis::PersonStiffness => "person stiffness scale",
            Axis::PersonDamping => "person damping scale",
            Axis::PersonDelay => "person reaction delay scale",
            Axis::PersonSpeed => "person approach speed scale",
            Axis::PersonTargetX => "person target offset x [m]",
            Axis::PersonTargetY => "person target offset y [m]",
        }
    }

    /// The axis of a command-line name.
    pub fn parse(name: &str) -> Option<Axis> {
        Axis::ALL.into_iter().find(|a| a.name() == name)
    }

    /// Whether the axis is a factor (binned and gridded geometrically).
    fn is_scale(self) -> bool {
        matches!(
            self,
            Axis::Friction | Axis::PersonStiffness | Axis::PersonDamping | Axis::PersonDelay | Axis::PersonSpeed
        )
    }
}

/// The ranges the perturbations are drawn from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ranges {
    /// Plant friction factor, (low, high), drawn log-uniform.
    pub friction: (f64, f64),
    /// Camera k estimate error, +/- this \[%\].
    pub camera_k_pct: f64,
    /// Camera phi estimate error, +/- this \[deg\].
    pub camera_phi_deg: f64,
    /// Camera offset estimate error, +/- this on each axis \[V\].
    pub camera_offset_v: f64,
    /// Person factors: 1 +/- this / 100.
    pub person_pct: f64,
    /// Person target offset: within a disc of this radius \[m\].
    pub person_target_m: f64,
}

impl Default for Ranges {
    /// The ranges of issue #13: friction 0.5x..2x, k +/-10 %, phi +/-3 deg,
    /// offset +/-0.2 V; the person +/-30 % and 2 cm.
    fn default() -> Self {
        Ranges {
            friction: (0.5, 2.0),
            camera_k_pct: 10.0,
            camera_phi_deg: 3.0,
            camera_offset_v: 0.2,
            person_pct: 30.0,
            person_target_m: 0.02,
        }
    }
}

impl Ranges {
    /// No perturbation at all: only the noise seeds vary.
    pub fn nominal() -> Self {
        Ranges {
            friction: (1.0, 1.0),
            camera_k_pct: 0.0,
            camera_phi_deg: 0.0,
            camera_offset_v: 0.0,
            person_pct: 0.0,
            person_target_m: 0.0,
        }
    }

    /// The interval an axis's values lie in.
    fn span(&self, a: Axis) -> (f64, f64) {
        let sym = |v: f64| (-v, v);
        let p = self.person_pct / 100.0;
        match a {
            Axis::Friction => self.friction,
            Axis::CameraK => sym(self.camera_k_pct),
            Axis::CameraPhi => sym(self.camera_phi_deg),
            Axis::CameraOffsetX | Axis::CameraOffsetY => sym(self.camera_offset_v),
            Axis::PersonStiffness | Axis::PersonDamping | Axis::PersonDelay | Axis::PersonSpeed => (1.0 - p, 1.0 + p),
            Axis::PersonTargetX | Axis::PersonTargetY => sym(self.person_target_m),
        }
    }
}

/// How the perturbation sets are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Design {
    /// This many sets, every axis drawn at random within its range.
    Random {
        /// Number of sets.
        sets: usize,
    },
    /// An n x n grid over the heatmap's two axes (the other axes drawn at random).
    Grid {
        /// Points per axis.
        n: usize,
    },
}

/// Everything a sweep needs besides the experiment.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepOptions {
    /// How the sets are chosen.
    pub design: Design,
    /// Noise seeds per set.
    pub seeds: usize,
    /// The base seed.
    pub seed: u64,
    /// The ranges.
    pub ranges: Ranges,
    /// Worker threads.
    pub jobs: usize,
    /// Run this long instead of the file's `experiment.duration_s` \[s\].
    pub duration_s: Option<f64>,
    /// The heatmap's axes (x, y); `None`: by the law's task space.
    pub heatmap: Option<(Axis, Axis)>,
    /// Bins per heatmap axis in a random design.
    pub bins: usize,
    /// Where `sweep.csv` and `heatmap.png` go.
    pub out: PathBuf,
    /// Show progress on stderr.
    pub progress: bool,
    /// Run only this shard of the sweep (`None`: all of it).
    pub shard: Option<Shard>,
}

/// One of N shards of a sweep: the runs r with r mod N = `index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, 0 to `count` - 1.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

/// Where a shard's index came from, in [`ShardError`]'s line.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// `--shard` that is not I/N with I < N.
    #[error("--shard {0}: give I/N with 0 <= I < N (e.g. 3/100)")]
    Syntax(String),
    /// An environment variable that is not a number.
    #[error("{name}={value}: not a whole number")]
    Env {
        /// The variable.
        name: &'static str,
        /// Its value.
        value: String,
    },
    /// A Slurm array task's index without the array's count.
    #[error("SLURM_ARRAY_TASK_ID={0} is set but not SLURM_ARRAY_TASK_COUNT: give --shard-count N")]
    NoSlurmCount(usize),
    /// A Kubernetes index without the count.
    #[error(
        "JOB_COMPLETION_INDEX={0} is set but not the number of shards: give --shard-count N (the Job's completions)"
    )]
    NoCount(usize),
    /// An index from the environment not below the count.
    #[error("shard {index} of {count}: the index must be below the count")]
    OutOfRange {
        /// The index.
        index: usize,
        /// The count.
        count: usize,
    },
}

impl Shard {
    /// `I/N` as `--shard` takes it.
    pub fn parse(s: &str) -> Result<Shard, ShardError> {
        let bad = || ShardError::Syntax(s.to_string());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The shard a cluster's scheduler gave this task, from `env` (a
    /// lookup such as `std::env::var`): a Slurm job array's
    /// `SLURM_ARRAY_TASK_ID` (less `SLURM_ARRAY_TASK_MIN`, when set) of
    /// `SLURM_ARRAY_TASK_COUNT`, else a Kubernetes Indexed Job's
    /// `JOB_COMPLETION_INDEX` of `count` (`--shard-count`, the Job's
    /// completions; a Slurm array's count may be given that way too).
    /// `Ok(None)`: no scheduler's index is set.
    pub fn from_env(env: impl Fn(&str) -> Option<String>, count: Option<usize>) -> Result<Option<Shard>, ShardError> {
        let num = |name: &'static str| -> Result<Option<usize>, ShardError> {
            match env(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse()
                    .map(Some)
                    .map_err(|_| ShardError::Env { name, value: v }),
            }
        };
        let checked = |index: usize, count: usize| {
            if index < count {
                Ok(Some(Shard { index, count }))
            } else {
                Err(ShardError::OutOfRange { index, count })
            }
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let index = id.saturating_sub(min);
            return match count.or(num("SLURM_ARRAY_TASK_COUNT")?) {
                Some(n) => checked(index, n),
                None => Err(ShardError::NoSlurmCount(index)),
            };
        }
        if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            return match count {
                Some(n) => checked(index, n),
                None => Err(ShardError::NoCount(index)),
            };
        }
        Ok(None)
    }

    /// Whether run `run` of the whole sweep is this shard's.
    pub fn has(&self, run: usize) -> bool {
        run % self.count == self.index
    }
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The experiment file is not usable.
    #[error(transparent)]
    Config(#[from] srx_arm::experiment::ConfigError),
    /// An option is out of range.
    #[error(transparent)]
    Options(#[from] OptionError),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The heatmap could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// A worker thread panicked (a bug).
    #[error("a sweep worker panicked: {0}")]
    Worker(String),
    /// A perturbed run could not be set up or recorded.
    #[error(transparent)]
    Run(#[from] DemoError),
    /// A sweep's Parquet table could not be written or read.
    #[error("{path}: {message}")]
    Table {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The shard is not given right.
    #[error(transparent)]
    Shard(#[from] ShardError),
}

/// A sweep option out of range: its one line names the option and the
/// value, and says what would do.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum OptionError {
    /// `--runs 0`.
    #[error("--runs 0: give at least one run")]
    NoRuns,
    /// `--grid 0`.
    #[error("--grid 0: give at least one point per axis")]
    NoGridPoints,
    /// A grid of more than 100 points per axis.
    #[error("--grid {0}: at most 100 points per axis")]
    TooManyGridPoints(usize),
    /// `--seeds 0`.
    #[error("--seeds 0: give at least one noise seed per set")]
    NoSeeds,
    /// `--jobs 0`.
    #[error("--jobs 0: give at least one worker")]
    NoJobs,
    /// Heatmap bins out of 1 to 50.
    #[error("--bins {0}: give 1 to 50 bins per heatmap axis")]
    Bins(usize),
    /// A friction range that is not 0 < LO <= HI <= 100.
    #[error("--friction {lo}..{hi}: give LO..HI with 0 < LO <= HI <= 100 (a factor on the plant's friction)")]
    Friction {
        /// LO.
        lo: f64,
        /// HI.
        hi: f64,
    },
    /// A half-width (camera, person) out of its range.
    #[error("{option} {value}: give a half-width between 0 and {max}")]
    HalfWidth {
        /// The option, `--camera-k` etc.
        option: &'static str,
        /// Its value.
        value: f64,
        /// The largest it may be.
        max: f64,
    },
    /// A duration that is not a positive number of seconds (up to the
    /// experiment file's limit).
    #[error("--duration {0}: give a positive number of seconds")]
    Duration(f64),
    /// The heatmap's two axes are the same.
    #[error("--heatmap {},{}: give two different axes", .0.name(), .0.name())]
    SameHeatmapAxes(Axis),
    /// More runs than one sweep does.
    #[error("{0} runs: at most 100000 in one sweep")]
    TooManyRuns(usize),
    /// `--record` of a run the sweep does not have.
    #[error("--record {index}: the sweep has runs 0 to {last}")]
    NoSuchRun {
        /// The run asked for.
        index: usize,
        /// The sweep's last run.
        last: usize,
    },
}

impl SweepOptions {
    /// Check the values the types cannot: one line naming the option.
    pub fn validate(&self) -> Result<(), SweepError> {
        let bad = |e: OptionError| Err(SweepError::Options(e));
        match self.design {
            Design::Random { sets: 0 } => return bad(OptionError::NoRuns),
            Design::Grid { n: 0 } => return bad(OptionError::NoGridPoints),
            Design::Grid { n } if n > 100 => return bad(OptionError::TooManyGridPoints(n)),
            _ => {}
        }
        if self.seeds == 0 {
            return bad(OptionError::NoSeeds);
        }
        if self.jobs == 0 {
            return bad(OptionError::NoJobs);
        }
        if self.bins == 0 || self.bins > 50 {
            return bad(OptionError::Bins(self.bins));
        }
        let r = &self.ranges;
        let (lo, hi) = r.friction;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 100.0) {
            return bad(OptionError::Friction { lo, hi });
        }
        for (opt, v, max) in [
            ("--camera-k", r.camera_k_pct, 50.0),
            ("--camera-phi", r.camera_phi_deg, 45.0),
            ("--camera-offset", r.camera_offset_v, 5.0),
            ("--person", r.person_pct, 90.0),
            ("--person-target", r.person_target_m, 0.2),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return bad(OptionError::HalfWidth {
                    option: opt,
                    value: v,
                    max,
                });
            }
        }
        if let Some(d) = self.duration_s
            && !(d.is_finite() && d > 0.0 && d <= srx_arm::experiment::MAX_DURATION_S)
        {
            return bad(OptionError::Duration(d));
        }
        if let Some((x, y)) = self.heatmap
            && x == y
        {
            return bad(OptionError::SameHeatmapAxes(x));
        }
        let total = self.sets().saturating_mul(self.seeds);
        if total > 100_000 {
            return bad(OptionError::TooManyRuns(total));
        }
        Ok(())
    }

    /// The number of perturbation sets.
    pub fn sets(&self) -> usize {
        match self.design {
            Design::Random { sets } => sets,
            Design::Grid { n } => n.saturating_mul(n),
        }
    }
}

/// One run's perturbation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Perturbation {
    /// The simulated sensors' (and person's) noise seed.
    pub seed: u64,
    /// Factor on the plant's viscous and Coulomb friction.
    pub friction_scale: f64,
    /// Error of the controller's camera k \[%\].
    pub camera_k_err_pct: f64,
    /// Error of the controller's camera phi \[deg\].
    pub camera_phi_err_deg: f64,
    /// Error of the controller's camera offset \[V\].
    pub camera_offset_err_v: [f64; 2],
    /// Factor on the person's stiffness.
    pub person_stiffness_scale: f64,
    /// Factor on the person's damping (delayed and intrinsic).
    pub person_damping_scale: f64,
    /// Factor on the person's reaction delay.
    pub person_delay_scale: f64,
    /// Factor on the person's approach speed.
    pub person_speed_scale: f64,
    /// Offset of the person's target or intended point \[m\].
    pub person_target_m: [f64; 2],
}

impl Perturbation {
    /// None: the experiment as its file says, with noise seed `seed`.
    pub fn zero(seed: u64) -> Self {
        Perturbation {
            seed,
            friction_scale: 1.0,
            camera_k_err_pct: 0.0,
            camera_phi_err_deg: 0.0,
            camera_offset_err_v: [0.0; 2],
            person_stiffness_scale: 1.0,
            person_damping_scale: 1.0,
            person_delay_scale: 1.0,
            person_speed_scale: 1.0,
            person_target_m: [0.0; 2],
        }
    }

    /// The value on an axis.
    pub fn get(&self, a: Axis) -> f64 {
        match a {
            Axis::Friction => self.friction_scale,
            Axis::CameraK => self.camera_k_err_pct,
            Axis::CameraPhi => self.camera_phi_err_deg,
            Axis::CameraOffsetX => self.camera_offset_err_v[0],
            Axis::CameraOffsetY => self.camera_offset_err_v[1],
            Axis::PersonStiffness => self.person_stiffness_scale,
            Axis::PersonDamping => self.person_damping_scale,
            Axis::PersonDelay => self.person_delay_scale,
            Axis::PersonSpeed => self.person_speed_scale,
            Axis::PersonTargetX => self.person_target_m[0],
            Axis::PersonTargetY => self.person_target_m[1],
        }
    }

    fn set(&mut self, a: Axis, v: f64) {
        match a {
            Axis::Friction => self.friction_scale = v,
            Axis::CameraK => self.camera_k_err_pct = v,
            Axis::CameraPhi => self.camera_phi_err_deg = v,
            Axis::CameraOffsetX => self.camera_offset_err_v[0] = v,
            Axis::CameraOffsetY => self.camera_offset_err_v[1] = v,
            Axis::PersonStiffness => self.person_stiffness_scale = v,
            Axis::PersonDamping => self.person_damping_scale = v,
            Axis::PersonDelay => self.person_delay_scale = v,
            Axis::PersonSpeed => self.person_speed_scale = v,
            Axis::PersonTargetX => self.person_target_m[0] = v,
            Axis::PersonTargetY => self.person_target_m[1] = v,
        }
    }

    /// Drawn at random within `r` from `rng` (friction log-uniform, the
    /// target offset uniform in its disc, the rest uniform).
    fn draw(r: &Ranges, rng: &mut ChaCha8Rng, seed: u64) -> Self {
        // An empty range is its midpoint (0.0, never -0.0, for a zero half-width).
        let mut u = |lo: f64, hi: f64| {
            if hi > lo {
                rng.random_range(lo..hi)
            } else {
                0.5 * (lo + hi)
            }
        };
        let (flo, fhi) = r.friction;
        let friction_scale = u(flo.ln(), fhi.ln()).exp();
        let camera_k_err_pct = u(-r.camera_k_pct, r.camera_k_pct);
        let camera_phi_err_deg = u(-r.camera_phi_deg, r.camera_phi_deg);
        let camera_offset_err_v = [
            u(-r.camera_offset_v, r.camera_offset_v),
            u(-r.camera_offset_v, r.camera_offset_v),
        ];
        let p = r.person_pct / 100.0;
        let mut scale = || u(1.0 - p, 1.0 + p);
        let (person_stiffness_scale, person_damping_scale, person_delay_scale, person_speed_scale) =
            (scale(), scale(), scale(), scale());
        let radius = r.person_target_m * u(0.0, 1.0).sqrt();
        let angle = u(0.0, std::f64::consts::TAU);
        Perturbation {
            seed,
            friction_scale,
            camera_k_err_pct,
            camera_phi_err_deg,
            camera_offset_err_v,
            person_stiffness_scale,
            person_damping_scale,
            person_delay_scale,
            person_speed_scale,
            person_target_m: [radius * angle.cos(), radius * angle.sin()],
        }
    }

    /// Apply to the parsed experiment: the plant's true friction and the
    /// person (the simulated ECU's view), the camera estimate (the
    /// controller's). `file` names the experiment in errors: a perturbed
    /// value the simulator refuses (a target out of reach) is an error.
    pub fn apply(&self, cfg: &mut ControllerConfig, sim: &mut SimConfig, file: &Path) -> Result<(), DemoError> {
        let pl = &mut sim.plant;
        for j in 0..2 {
            pl.viscous_nms_per_rad[j] *= self.friction_scale;
            pl.coulomb_nm[j] *= self.friction_scale;
        }
        let cam = &mut cfg.controller.camera;
        cam.k *= 1.0 + self.camera_k_err_pct / 100.0;
        cam.phi += self.camera_phi_err_deg.to_radians();
        for i in 0..2 {
            cam.offset[i] += self.camera_offset_err_v[i];
        }
        let h = &mut sim.person;
        h.stiffness_n_per_m *= self.person_stiffness_scale;
        h.damping_ns_per_m *= self.person_damping_scale;
        h.intrinsic_damping_ns_per_m *= self.person_damping_scale;
        h.reaction_delay_s *= self.person_delay_scale;
        h.approach_speed_m_s *= self.person_speed_scale;
        for i in 0..2 {
            h.target_m[i] += self.person_target_m[i];
            h.intended_point_m[i] += self.person_target_m[i];
        }
        sim.validate(file)?;
        srx_arm::experiment::check_camera(file, "controller.camera", &cfg.controller.camera)?;
        // The perturbed values stay inside the experiment file's ranges.
        srx_arm::experiment::ranges::check(sim, file)?;
        srx_arm::experiment::ranges::check_section(&cfg.controller.camera, "controller.camera", file)?;
        Ok(())
    }
}

/// One run of a sweep.
#[derive(Debug)]
pub struct RunRow {
    /// Run index (0-based; the CSV's order).
    pub index: usize,
    /// Perturbation set index.
    pub set: usize,
    /// What was changed.
    pub perturbation: Perturbation,
    /// The run's summary and criteria, or why it could not run.
    pub result: Result<(Summary, Vec<Criterion>), DemoError>,
}

impl RunRow {
    /// Whether every criterion held (a run that could not run did not pass).
    pub fn passed(&self) -> bool {
        self.result.as_ref().is_ok_and(|(_, c)| acceptance::all_pass(c))
    }

    /// Criteria failed (all of them, when it could not run).
    fn failed(&self, names: &[&'static str]) -> Vec<&'static str> {
        match &self.result {
            Ok((_, c)) => c.iter().filter(|c| !c.pass).map(|c| c.name).collect(),
            Err(_) => names.to_vec(),
        }
    }
}

/// What a sweep produced.
#[derive(Debug)]
pub struct SweepReport {
    /// The experiment's name.
    pub experiment: String,
    /// The file.
    pub file: String,
    /// The law's scenario.
    pub scenario: Scenario,
    /// The criteria's names and descriptions, in column order.
    pub criteria: Vec<(&'static str, &'static str)>,
    /// One row per run, by index.
    pub rows: Vec<RunRow>,
    /// The heatmap's axes.
    pub heatmap: (Axis, Axis),
    /// Workers used.
    pub jobs: usize,
    /// Wall time of the whole sweep.
    pub wall: Duration,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Runs planned (`rows` has fewer when a signal stopped the sweep).
    pub planned: usize,
    /// The signal that stopped the sweep (`SIGINT`, `SIGTERM`), if one did:
    /// `rows` (and the files) hold the runs that had finished; the runs a
    /// signal cut short are left out.
    pub stopped_by: Option<String>,
    /// The shard this sweep ran (`None`: all of it).
    pub shard: Option<Shard>,
}

/// The experiment as the sweep runs it: parsed once, the duration overridden.
struct Base {
    name: String,
    file: PathBuf,
    cfg: ControllerConfig,
    sim: SimConfig,
    scenario: Scenario,
    task_space: TaskSpace,
    cycles: u64,
}

fn base(text: &str, file: &Path, duration_s: Option<f64>) -> Result<Base, SweepError> {
    let mut cfg = ControllerConfig::parse(text, file)?;
    let mut sim = SimConfig::parse(text, file)?;
    if let Some(d) = duration_s {
        cfg.experiment.duration_s = d;
        sim.experiment.duration_s = d;
        cfg.experiment.validate(file)?;
    }
    let params = *cfg.law()?.params();
    let cycles = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64;
    Ok(Base {
        name: cfg.experiment.name.clone(),
        file: file.to_path_buf(),
        cfg,
        sim,
        scenario: params.scenario,
        task_space: params.task_space,
        cycles,
    })
}

/// One planned run: its index in the whole sweep, its set, its perturbation.
type Planned = (usize, usize, Perturbation);

/// The perturbation of every run of the whole sweep, in run order (every
/// shard plans all of them and runs its own).
fn plan(opts: &SweepOptions, heatmap: (Axis, Axis)) -> Vec<Planned> {
    let sets = opts.sets();
    let mut out = Vec::with_capacity(sets.saturating_mul(opts.seeds));
    for set in 0..sets {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        rng.set_stream(set as u64);
        let mut p = Perturbation::draw(&opts.ranges, &mut rng, 0);
        if let Design::Grid { n } = opts.design {
            let (ix, iy) = (set % n, set / n);
            p.set(heatmap.0, grid_value(&opts.ranges, heatmap.0, ix, n));
            p.set(heatmap.1, grid_value(&opts.ranges, heatmap.1, iy, n));
        }
        for j in 0..opts.seeds {
            let index = set * opts.seeds + j;
            out.push((
                index,
                set,
                Perturbation {
                    seed: opts.seed.wrapping_add(index as u64),
                    ..p
                },
            ));
        }
    }
    out
}

/// Point `i` of `n` across an axis's range (geometric for factors).
fn grid_value(r: &Ranges, a: Axis, i: usize, n: usize) -> f64 {
    let (lo, hi) = r.span(a);
    let f = if n > 1 { i as f64 / (n - 1) as f64 } else { 0.5 };
    if a.is_scale() && lo > 0.0 {
        (lo.ln() + f * (hi.ln() - lo.ln())).exp()
    } else {
        lo + f * (hi - lo)
    }
}

/// The heatmap's axes unless the options name them: friction against the
/// camera's k for a law in image space, against the person's stiffness for
/// one in Cartesian space (which does not use the camera).
fn heatmap_axes(opts: &SweepOptions, task: TaskSpace) -> (Axis, Axis) {
    opts.heatmap.unwrap_or(match task {
        TaskSpace::Image => (Axis::Friction, Axis::CameraK),
        TaskSpace::Cartesian => (Axis::Friction, Axis::PersonStiffness),
    })
}

/// Run the sweep of the experiment `text` (from `file`) and write
/// `sweep.csv` and `heatmap.png` (and `.svg`) into `opts.out`.
pub fn sweep(text: &str, file: &Path, opts: &SweepOptions) -> Result<SweepReport, SweepError> {
    sweep_until(text, file, opts, &StopRequest::new())
}

/// [`sweep`] that a signal may stop ([`StopRequest`]): no run starts after
/// it, the runs under way end at their next cycle and are left out, and
/// `sweep.csv` and the heatmap are written for the runs that finished
/// ([`SweepReport::stopped_by`] says so).
pub fn sweep_until(
    text: &str,
    file: &Path,
    opts: &SweepOptions,
    stop: &StopRequest,
) -> Result<SweepReport, SweepError> {
    opts.validate()?;
    let started = Instant::now();
    let base = base(text, file, opts.duration_s)?;
    let heatmap = heatmap_axes(opts, base.task_space);
    let plan = plan(opts, heatmap);
    let planned = plan.len();
    let mine: Vec<Planned> = match opts.shard {
        Some(sh) => plan.into_iter().filter(|&(i, _, _)| sh.has(i)).collect(),
        None => plan,
    };
    std::fs::create_dir_all(&opts.out).map_err(|source| SweepError::Io {
        path: opts.out.clone(),
        source,
    })?;
    let rows = run_all(&base, &mine, opts.jobs, opts.progress, stop.flag())?;
    let criteria = acceptance::criteria(base.scenario).to_vec();
    let mut report = SweepReport {
        experiment: base.name.clone(),
        file: base.file.display().to_string(),
        scenario: base.scenario,
        criteria,
        rows,
        heatmap,
        jobs: opts.jobs,
        wall: Duration::ZERO,
        files: Vec::new(),
        planned: mine.len(),
        stopped_by: stop.signal_name(),
        shard: opts.shard,
    };
    let meta = report.meta(opts, planned);
    let records = report.records();
    // An unsharded sweep's table is an extra beside the CSV: a build without
    // Parquet leaves it out; a shard's is its whole output.
    if table::HAS_PARQUET || opts.shard.is_some() {
        let table_path = table::shard_file(&opts.out, opts.shard);
        table::write_parquet(&table_path, &meta, &records)?;
        report.files.push(table_path);
    }
    // A shard's table is a part: the merge writes the CSV and the heatmap.
    if opts.shard.is_none() {
        report.files.extend(write_table(&meta, &records, &opts.out)?);
    }
    report.wall = started.elapsed();
    Ok(report)
}

/// `sweep.csv` and the heatmap of the table `records` of the sweep `meta` into `dir`.
fn write_table(meta: &SweepMeta, records: &[RunRecord], dir: &Path) -> Result<Vec<PathBuf>, SweepError> {
    let csv_path = dir.join("sweep.csv");
    std::fs::write(&csv_path, csv_of(meta, records)).map_err(|source| SweepError::Io {
        path: csv_path.clone(),
        source,
    })?;
    let mut files = vec![csv_path];
    let bad = |what: &str| SweepError::Table {
        path: dir.to_path_buf(),
        message: format!("the sweep's {what} in its metadata is unknown to this binary"),
    };
    let axes = meta.heatmap_axes().ok_or_else(|| bad("heatmap axes"))?;
    let design = meta.design().ok_or_else(|| bad("design"))?;
    let map = heatmap_of(&meta.experiment, axes, design, &meta.ranges(), meta.bins, records);
    files.extend(plot::heatmap(&map, dir)?);
    Ok(files)
}

/// What `sweep merge` produced: the merged table and the files written.
#[derive(Debug)]
pub struct MergeReport {
    /// The sweep.
    pub meta: SweepMeta,
    /// Every run found, in run order.
    pub records: Vec<RunRecord>,
    /// The shard files read.
    pub inputs: Vec<PathBuf>,
    /// Files written (`sweep.parquet`, `sweep.csv`, the heatmap).
    pub files: Vec<PathBuf>,
}

/// `sweep merge`: the shard tables in `paths` (files, or folders of
/// `sweep-shard-*.parquet`) merged into one table in `out`: `sweep.parquet`,
/// `sweep.csv` and the heatmap, as one unsharded sweep writes them.
pub fn merge_shards(paths: &[PathBuf], out: &Path) -> Result<MergeReport, SweepError> {
    let inputs = table::shard_files(paths)?;
    let (meta, records) = table::merge(&inputs)?;
    std::fs::create_dir_all(out).map_err(|source| SweepError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let table_path = table::shard_file(out, None);
    table::write_parquet(&table_path, &meta, &records)?;
    let mut files = vec![table_path];
    files.extend(write_table(&meta, &records, out)?);
    Ok(MergeReport {
        meta,
        records,
        inputs,
        files,
    })
}

impl MergeReport {
    /// The one-screen summary: runs found of those planned, the success
    /// rates per criterion, the files.
    pub fn text(&self) -> String {
        let n = self.records.len();
        let pct = |k: usize| if n > 0 { 100.0 * k as f64 / n as f64 } else { 0.0 };
        let mut s = String::new();
        let _ = writeln!(
            s,
            "sweep merge of {} ({}): {n} of {} runs from {} files",
            self.meta.file,
            self.meta.experiment,
            self.meta.planned,
            self.inputs.len()
        );
        let ok = self.records.iter().filter(|r| r.pass).count();
        let _ = writeln!(s, "  all criteria   {ok:>6}/{n}  {:>5.1} %", pct(ok));
        for (i, (name, what)) in self.meta.criteria.iter().enumerate() {
            let k = self.records.iter().filter(|r| r.criteria.get(i) == Some(&true)).count();
            let _ = writeln!(s, "  {name:<14} {k:>6}/{n}  {:>5.1} %  {what}", pct(k));
        }
        let mut commits: Vec<&str> = self.records.iter().map(|r| r.commit.as_str()).collect();
        commits.sort_unstable();
        commits.dedup();
        let _ = writeln!(s, "  commits: {}", commits.join(", "));
        if n < self.meta.planned {
            let _ = writeln!(
                s,
                "  missing: {} runs (a shard not given, or stopped)",
                self.meta.planned - n
            );
        }
        let files: Vec<String> = self.files.iter().map(|p| p.display().to_string()).collect();
        let _ = write!(s, "  wrote {}", files.join(", "));
        s
    }
}

/// Run `index` of the sweep `opts` describes once more, recorded the way
/// `demo` records (`run.mcap`, `bus.log`, `summary.json`, the figures) into
/// `opts.out/run-<index>/`: to look into a run the sweep's table picked out.
/// Returns its summary and criteria.
pub fn record_run(
    text: &str,
    file: &Path,
    opts: &SweepOptions,
    index: usize,
) -> Result<(Summary, Vec<Criterion>), SweepError> {
    record_run_until(text, file, opts, index, &StopRequest::new())
}

/// [`record_run`] that a signal may stop, like the demo's runs
/// ([`demo::run_parsed_until`]).
pub fn record_run_until(
    text: &str,
    file: &Path,
    opts: &SweepOptions,
    index: usize,
    stop: &StopRequest,
) -> Result<(Summary, Vec<Criterion>), SweepError> {
    opts.validate()?;
    let base = base(text, file, opts.duration_s)?;
    let plan = plan(opts, heatmap_axes(opts, base.task_space));
    let Some(&(_, _, p)) = plan.get(index) else {
        return Err(SweepError::Options(OptionError::NoSuchRun {
            index,
            last: plan.len().saturating_sub(1),
        }));
    };
    let (mut cfg, mut sim) = (base.cfg.clone(), base.sim.clone());
    p.apply(&mut cfg, &mut sim, &base.file)?;
    let dir = opts.out.join(format!("run-{index}"));
    let s = demo::run_parsed_until(
        &base.name,
        &cfg,
        &sim,
        &dir,
        &demo::DemoOptions::lockstep(p.seed),
        Arc::new(Progress::default()),
        stop,
    )?;
    let c = acceptance::evaluate(&s, base.scenario, base.cycles);
    Ok((s, c))
}

/// One run: the base experiment perturbed, headless, checked.
fn run_one(base: &Base, p: &Perturbation, stop: &AtomicBool) -> Result<(Summary, Vec<Criterion>), DemoError> {
    let (mut cfg, mut sim) = (base.cfg.clone(), base.sim.clone());
    p.apply(&mut cfg, &mut sim, &base.file)?;
    let s = demo::run_headless_until(&base.name, &cfg, &sim, p.seed, stop)?;
    let c = acceptance::evaluate(&s, base.scenario, base.cycles);
    Ok((s, c))
}

/// Every run of `plan` on `jobs` workers taking the next run from a shared
/// counter; the rows sorted by run index.
fn run_all(
    base: &Base,
    plan: &[Planned],
    jobs: usize,
    progress: bool,
    stop: &AtomicBool,
) -> Result<Vec<RunRow>, SweepError> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let rows: Mutex<Vec<RunRow>> = Mutex::new(Vec::with_capacity(plan.len()));
    let started = Instant::now();
    let workers = jobs.min(plan.len()).max(1);
    std::thread::scope(|scope| -> Result<(), SweepError> {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    loop {
                        if stop.load(Ordering::Acquire) {
                            break;
                        }
                        let Some(&(index, set, perturbation)) = plan.get(next.fetch_add(1, Ordering::Relaxed)) else {
                            break;
                        };
                        let result = run_one(base, &perturbation, stop);
                        // A run the signal cut short is no sample of the experiment.
                        if stop.load(Ordering::Acquire) && result.as_ref().is_ok_and(|(s, _)| s.outcome == "stopped") {
                            break;
                        }
                        if let Ok(mut r) = rows.lock() {
                            r.push(RunRow {
                                index,
                                set,
                                perturbation,
                                result,
                            });
                        }
                        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                        if progress {
                            let el = started.elapsed().as_secs_f64();
                            crate::demo::progress_line(&format!(
                                "sweep: {n}/{} runs, {el:.1} s, {:.2} runs/s",
                                plan.len(),
                                n as f64 / el.max(1e-9)
                            ));
                        }
                    }
                })
            })
            .collect();
        for h in handles {
            h.join().map_err(|p| {
                SweepError::Worker(
                    p.downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| p.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "unknown panic".into()),
                )
            })?;
        }
        Ok(())
    })?;
    if progress {
        crate::demo::progress_line("");
    }
    let mut rows = rows
        .into_inner()
        .map_err(|_| SweepError::Worker("a worker panicked".into()))?;
    rows.sort_by_key(|r| r.index);
    Ok(rows)
}

/// A CSV field: quoted when it holds a comma, a quote or a line break.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// The metric columns, after the perturbation's.
const METRIC_COLUMNS: [&str; 17] = [
    "outcome",
    "region_entry_time_s",
    "final_error",
    "error_unit",
    "rms_error_last_10s",
    "settle_time_s",
    "x_lost_last_10s",
    "max_torque_nm",
    "max_person_force_n",
    "lyapunov_max_rise_with_d",
    "lyapunov_true_nonincreasing",
    "lyapunov_true_max_excess",
    "theta_error_final",
    "cycles",
    "late_cycles",
    "missed_cycles",
    "e2e_errors",
];

/// `sweep.csv`: a header, then one row per run in run order. Every value
/// at full precision (Rust's shortest round-trip form), so a row can be
/// run again exactly; no wall times, so the file does not depend on the
/// machine or on `--jobs`.
pub fn csv(report: &SweepReport) -> String {
    let criteria: Vec<(String, String)> = report
        .criteria
        .iter()
        .map(|(n, w)| (n.to_string(), w.to_string()))
        .collect();
    csv_rows(&criteria, &report.records())
}

/// `sweep.csv` of a table (a sweep's, or shards' merged).
pub fn csv_of(meta: &SweepMeta, records: &[RunRecord]) -> String {
    csv_rows(&meta.criteria, records)
}

fn csv_rows(criteria: &[(String, String)], records: &[RunRecord]) -> String {
    let mut s = String::from("run,set,seed");
    for a in Axis::ALL {
        s.push(',');
        s.push_str(a.column());
    }
    for c in METRIC_COLUMNS {
        s.push(',');
        s.push_str(c);
    }
    for (name, _) in criteria {
        s.push_str(",pass_");
        s.push_str(name);
    }
    s.push_str(",pass\n");
    let flag = |b: Option<bool>| b.map_or(String::new(), |b| if b { "1".into() } else { "0".into() });
    for r in records {
        let _ = write!(s, "{},{},{}", r.run, r.set, r.seed);
        for v in r.axes {
            let _ = write!(s, ",{v}");
        }
        match &r.metrics {
            Ok(m) => {
                let metrics = [
                    field(&m.outcome),
                    opt(m.region_entry_time_s),
                    opt(m.final_error),
                    m.error_unit.clone(),
                    opt(m.rms_error_last_10s),
                    opt(m.settle_time_s),
                    m.x_lost_last_10s.to_string(),
                    m.max_torque_nm.to_string(),
                    m.max_person_force_n.to_string(),
                    m.lyapunov_max_rise_with_d.to_string(),
                    flag(m.lyapunov_true_nonincreasing),
                    opt(m.lyapunov_true_max_excess),
                    m.theta_error_final.to_string(),
                    m.cycles.to_string(),
                    m.late_cycles.to_string(),
                    m.missed_cycles.to_string(),
                    m.e2e_errors.to_string(),
                ];
                for v in metrics {
                    s.push(',');
                    s.push_str(&v);
                }
            }
            Err(e) => {
                s.push(',');
                s.push_str(&field(e));
                s.push_str(&",".repeat(METRIC_COLUMNS.len() - 1));
            }
        }
        for &c in &r.criteria {
            s.push_str(if c { ",1" } else { ",0" });
        }
        s.push_str(if r.pass { ",1\n" } else { ",0\n" });
    }
    s
}

/// Success rate over the heatmap's two axes: the grid's own points, or
/// `bins` x `bins` cells across the ranges (geometric for factors).
fn heatmap_of(
    experiment: &str,
    (ax, ay): (Axis, Axis),
    design: Design,
    ranges: &Ranges,
    bins: usize,
    records: &[RunRecord],
) -> Heatmap {
    let n = match design {
        Design::Grid { n } => n,
        Design::Random { .. } => bins,
    };
    let edges = |a: Axis| -> Vec<f64> {
        let (lo, hi) = ranges.span(a);
        let n = if hi > lo { n } else { 1 };
        let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 0.5, hi + 0.5) };
        let grid = matches!(design, Design::Grid { .. }) && n > 1;
        // A grid's points sit in the middle of their cells.
        let (m, a0, a1) = if grid {
            (n - 1, -0.5, n as f64 - 0.5)
        } else {
            (n, 0.0, n as f64)
        };
        let at = |f: f64| {
            if a.is_scale() && lo > 0.0 {
                (lo.ln() + f * (hi.ln() - lo.ln())).exp()
            } else {
                lo + f * (hi - lo)
            }
        };
        let steps = m.max(1) as f64;
        let first = a0 / steps;
        let last = a1 / steps;
        (0..=n)
            .map(|i| at(first + (last - first) * i as f64 / n as f64))
            .collect()
    };
    let (xe, ye) = (edges(ax), edges(ay));
    let mut cells = vec![vec![(0u32, 0u32); xe.len() - 1]; ye.len() - 1];
    let bin = |e: &[f64], v: f64| -> usize {
        let k = e.partition_point(|&b| b <= v);
        k.saturating_sub(1).min(e.len() - 2)
    };
    for r in records {
        let (i, j) = (bin(&xe, r.axis(ax)), bin(&ye, r.axis(ay)));
        let c = &mut cells[j][i];
        c.1 += 1;
        if r.pass {
            c.0 += 1;
        }
    }
    Heatmap {
        title: format!("{experiment}: acceptance over {} runs (all criteria)", records.len()),
        x_label: ax.label().to_string(),
        y_label: ay.label().to_string(),
        x_log: ax.is_scale(),
        y_log: ay.is_scale(),
        x_edges: xe,
        y_edges: ye,
        cells,
    }
}

impl SweepReport {
    /// The rows as the sweep's table has them ([`table`]).
    pub fn records(&self) -> Vec<RunRecord> {
        self.rows
            .iter()
            .map(|r| RunRecord::of(r, self.criteria.len()))
            .collect()
    }

    /// The sweep's design as the shard files carry it; `planned` the runs
    /// of the whole sweep.
    fn meta(&self, opts: &SweepOptions, planned: usize) -> SweepMeta {
        SweepMeta {
            experiment: self.experiment.clone(),
            file: self.file.clone(),
            scenario: match self.scenario {
                Scenario::HumanRobot => "H-R".into(),
                Scenario::RobotHuman => "R-H".into(),
            },
            criteria: self
                .criteria
                .iter()
                .map(|(n, w)| (n.to_string(), w.to_string()))
                .collect(),
            heatmap: (self.heatmap.0.name().into(), self.heatmap.1.name().into()),
            design: match opts.design {
                Design::Random { sets } => ("random".into(), sets),
                Design::Grid { n } => ("grid".into(), n),
            },
            seeds: opts.seeds,
            seed: opts.seed,
            ranges: SweepMeta::ranges_of(&opts.ranges),
            bins: opts.bins,
            duration_s: opts.duration_s,
            planned,
            commit: table::COMMIT.to_string(),
        }
    }

    /// Runs that met every criterion.
    pub fn passed(&self) -> usize {
        self.rows.iter().filter(|r| r.passed()).count()
    }

    /// The run that did worst: the most criteria failed (a run that could
    /// not run fails them all), then the largest error metric.
    pub fn worst(&self) -> Option<&RunRow> {
        let names: Vec<&'static str> = self.criteria.iter().map(|c| c.0).collect();
        let metric = |r: &RunRow| match &r.result {
            Ok((s, _)) => match self.scenario {
                Scenario::HumanRobot => s.rms_error_last_10s.unwrap_or(f64::INFINITY),
                Scenario::RobotHuman => s.final_error.unwrap_or(f64::INFINITY),
            },
            Err(_) => f64::INFINITY,
        };
        self.rows.iter().max_by(|a, b| {
            (a.failed(&names).len(), metric(a))
                .partial_cmp(&(b.failed(&names).len(), metric(b)))
                .unwrap_or(std::cmp::Ordering::Equal)
                // The first of equals: max_by keeps the last, so compare indices reversed.
                .then(b.index.cmp(&a.index))
        })
    }

    /// The one-screen summary for stdout.
    pub fn text(&self) -> String {
        let n = self.rows.len();
        let pct = |k: usize| if n > 0 { 100.0 * k as f64 / n as f64 } else { 0.0 };
        let mut s = String::new();
        let _ = writeln!(
            s,
            "sweep of {} ({}, {}): {n} runs on {} workers{}",
            self.file,
            self.experiment,
            match self.scenario {
                Scenario::HumanRobot => "H-R, experiment 1's criteria",
                Scenario::RobotHuman => "R-H, experiment 2's criteria",
            },
            self.jobs,
            self.shard.map_or(String::new(), |sh| format!(
                " (shard {} of {}, runs r with r mod {} = {})",
                sh.index, sh.count, sh.count, sh.index
            ))
        );
        if let Some(sig) = &self.stopped_by {
            let _ = writeln!(
                s,
                "  {}: {sig} after {n} of {} runs; the rates below are of those {n}",
                crate::stop::STOPPED_BY_SIGNAL,
                self.planned
            );
        }
        let ok = self.passed();
        let _ = writeln!(s, "  all criteria   {ok:>6}/{n}  {:>5.1} %", pct(ok));
        for (i, (name, what)) in self.criteria.iter().enumerate() {
            let k = self
                .rows
                .iter()
                .filter(|r| r.result.as_ref().is_ok_and(|(_, c)| c.get(i).is_some_and(|c| c.pass)))
                .count();
            let _ = writeln!(s, "  {name:<14} {k:>6}/{n}  {:>5.1} %  {what}", pct(k));
        }
        let not_run = self.rows.iter().filter(|r| r.result.is_err()).count();
        if not_run > 0 {
            let _ = writeln!(
                s,
                "  not run        {not_run:>6}/{n}  (a perturbed value the simulator refuses)"
            );
        }
        if let Some(w) = self.worst() {
            let p = &w.perturbation;
            let _ = writeln!(
                s,
                "  worst run #{} (seed {}): friction x{:.3}, camera k {:+.2} %, phi {:+.2} deg, offset ({:+.3}, {:+.3}) V, \
                 person stiffness x{:.2} damping x{:.2} delay x{:.2} speed x{:.2} target ({:+.4}, {:+.4}) m",
                w.index,
                p.seed,
                p.friction_scale,
                p.camera_k_err_pct,
                p.camera_phi_err_deg,
                p.camera_offset_err_v[0],
                p.camera_offset_err_v[1],
                p.person_stiffness_scale,
                p.person_damping_scale,
                p.person_delay_scale,
                p.person_speed_scale,
                p.person_target_m[0],
                p.person_target_m[1],
            );
            let what = match &w.result {
                Ok((m, c)) => {
                    let failed: Vec<&str> = c.iter().filter(|c| !c.pass).map(|c| c.name).collect();
                    format!(
                        "    {}; final error {}, rms last 10 s {}, entry {} s; failed: {}",
                        m.outcome,
                        opt_fmt(m.final_error, m.error_unit),
                        opt_fmt(m.rms_error_last_10s, m.error_unit),
                        m.region_entry_time_s.map_or("-".into(), |t| format!("{t:.2}")),
                        if failed.is_empty() {
                            "none".to_string()
                        } else {
                            failed.join(", ")
                        }
                    )
                }
                Err(e) => format!("    not run: {e}"),
            };
            let _ = writeln!(s, "{what}");
        }
        // Where the failures are: each axis's mean over the failed runs against all.
        let failed: Vec<&RunRow> = self.rows.iter().filter(|r| !r.passed()).collect();
        if !failed.is_empty() && failed.len() < n {
            let mean =
                |rows: &[&RunRow], a: Axis| rows.iter().map(|r| r.perturbation.get(a)).sum::<f64>() / rows.len() as f64;
            let all: Vec<&RunRow> = self.rows.iter().collect();
            let parts: Vec<String> = Axis::ALL
                .iter()
                .map(|&a| format!("{} {:.3} ({:.3})", a.name(), mean(&failed, a), mean(&all, a)))
                .collect();
            let _ = writeln!(s, "  failed runs' mean (all runs'): {}", parts.join(", "));
        }
        let single: Vec<f64> = self
            .rows
            .iter()
            .filter_map(|r| r.result.as_ref().ok().map(|(m, _)| m.wall_time_s))
            .collect();
        let wall = self.wall.as_secs_f64();
        let _ = writeln!(
            s,
            "  wall time {wall:.1} s, {:.2} runs/s; one run {:.2} s on average on its worker",
            n as f64 / wall.max(1e-9),
            single.iter().sum::<f64>() / single.len().max(1) as f64
        );
        let files: Vec<String> = self.files.iter().map(|p| p.display().to_string()).collect();
        let _ = write!(s, "  wrote {}", files.join(", "));
        s
    }
}

fn opt_fmt(v: Option<f64>, unit: &str) -> String {
    v.map_or("-".into(), |x| format!("{x:.4} {unit}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shard_comes_from_the_option_or_a_schedulers_environment() {
        assert_eq!(Shard::parse("3/10"), Ok(Shard { index: 3, count: 10 }));
        for bad in ["10/10", "1", "a/2", "0/0", "-1/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
            move |k: &str| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        }
        assert_eq!(Shard::from_env(env(&[]), None), Ok(None));
        // Slurm: the task id less the array's first index, of its count.
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "12"),
            ("SLURM_ARRAY_TASK_MIN", "10"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        assert_eq!(
            Shard::from_env(env(&slurm), None),
            Ok(Some(Shard { index: 2, count: 4 }))
        );
        // Kubernetes: the completion index of the count given.
        let k8s = [("JOB_COMPLETION_INDEX", "99")];
        assert_eq!(
            Shard::from_env(env(&k8s), Some(100)),
            Ok(Some(Shard { index: 99, count: 100 }))
        );
        assert_eq!(Shard::from_env(env(&k8s), None), Err(ShardError::NoCount(99)));
        assert_eq!(
            Shard::from_env(env(&k8s), Some(50)),
            Err(ShardError::OutOfRange { index: 99, count: 50 })
        );
        let junk = [("JOB_COMPLETION_INDEX", "x")];
        assert!(Shard::from_env(env(&junk), Some(2)).is_err());
        // Every run is in exactly one shard.
        let shards: Vec<Shard> = (0..3).map(|index| Shard { index, count: 3 }).collect();
        assert!((0..100).all(|r| shards.iter().filter(|s| s.has(r)).count() == 1));
    }

    #[test]
    fn option_errors_are_one_line_naming_the_option_and_its_value() {
        let line = |e: OptionError| e.to_string();
        assert_eq!(
            line(OptionError::Friction { lo: 2.0, hi: 0.5 }),
            "--friction 2..0.5: give LO..HI with 0 < LO <= HI <= 100 (a factor on the plant's friction)"
        );
        assert_eq!(
            line(OptionError::HalfWidth {
                option: "--camera-k",
                value: -1.0,
                max: 50.0
            }),
            "--camera-k -1: give a half-width between 0 and 50"
        );
        assert_eq!(
            line(OptionError::SameHeatmapAxes(Axis::Friction)),
            "--heatmap friction,friction: give two different axes"
        );
        assert_eq!(
            line(OptionError::NoSuchRun { index: 3, last: 2 }),
            "--record 3: the sweep has runs 0 to 2"
        );
        assert_eq!(
            line(OptionError::TooManyRuns(200_000)),
            "200000 runs: at most 100000 in one sweep"
        );
    }
}
