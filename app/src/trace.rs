//! Time series of one run for the plots ([`crate::plot`]), collected from the
//! recorder's state records on its writer thread (never in the hot loop).
//!
//! A [`RunTrace`] holds what the paper's figures show: the task-space position
//! x and the desired x_d, the end effector's Cartesian position r (from q with
//! [`TraceSetup::kinematics`]), the region the law was in, and the geometry
//! needed to draw the regions ([`TraceSetup`]).

use srx_arm::model::{Camera, Kinematics, Vec2};

use srx_controller::record::{RecordSummary, Region, StateObserver, StateRecord};

/// The geometry the figures draw. Plain values, filled from the experiment file.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceSetup {
    /// Which of the paper's experiments this run is.
    pub experiment: Experiment,
    /// Arm lengths, to compute r(q) for the Cartesian paths.
    pub kinematics: Kinematics,
    /// The camera: maps the image-space regions to the plane (experiment 1).
    pub camera: Camera,
    /// Region bounds x_b of (25) per image axis: (lower, upper) \[V\]; the
    /// camera's field of view (experiment 1).
    pub bounds: [[f64; 2]; 2],
    /// Order of the region function f (2 in both experiments).
    pub order_f: u32,
    /// Order of the high-order reference region f_h (20 in experiment 1).
    pub order_h: u32,
    /// Centre of the Cartesian region r_d \[m\] (experiment 2).
    pub target: [f64; 2],
    /// Radius of the Cartesian region \[m\] (0.1 in experiment 2).
    pub radius: f64,
    /// Where the person guides the arm in the human region \[m\] (experiment
    /// 2: the true target, which the robot does not know), if known.
    pub person_target: Option<[f64; 2]>,
    /// The simulated plant's true theta_d at the start, if known.
    pub theta_true: Option<[f64; 3]>,
    /// A payload picked up mid-run: (time \[s\], the true theta_d after it).
    pub payload: Option<(f64, [f64; 3])>,
}

/// The paper's two experiments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Experiment {
    /// Experiment 1 (Fig. 3): human guides the arm into the camera's view (H-R).
    VisualTracking,
    /// Experiment 2 (Fig. 4): robot drives to a region around r_d, human finishes (R-H).
    Setpoint,
}

impl TraceSetup {
    /// Experiment 1 of the paper: x_b = -/+3 V on both image axes, orders 2 and 20.
    pub fn visual_tracking(kinematics: Kinematics, camera: Camera) -> Self {
        TraceSetup {
            experiment: Experiment::VisualTracking,
            kinematics,
            camera,
            bounds: [[-3.0, 3.0], [-3.0, 3.0]],
            order_f: 2,
            order_h: 20,
            target: [0.0, 0.0],
            radius: 0.0,
            person_target: None,
            theta_true: None,
            payload: None,
        }
    }

    /// Experiment 2 of the paper: a circle of `radius` around `target`.
    pub fn setpoint(kinematics: Kinematics, target: [f64; 2], radius: f64) -> Self {
        TraceSetup {
            experiment: Experiment::Setpoint,
            kinematics,
            camera: Camera::default(),
            bounds: [[-3.0, 3.0], [-3.0, 3.0]],
            order_f: 2,
            order_h: 2,
            target,
            radius,
            person_target: None,
            theta_true: None,
            payload: None,
        }
    }
}

/// The time series of one run (one entry per kept state record).
#[derive(Clone, Debug, PartialEq)]
pub struct RunTrace {
    /// Geometry for the figures.
    pub setup: TraceSetup,
    /// Time since the first record \[s\].
    pub t: Vec<f64>,
    /// Task-space position x (image \[V\] in experiment 1, Cartesian \[m\] in 2).
    pub x: Vec<[f64; 2]>,
    /// Whether x was measured (the PSD saw the spot).
    pub x_valid: Vec<bool>,
    /// Desired position x_d.
    pub x_d: Vec<[f64; 2]>,
    /// End-effector position r(q) in the plane \[m\].
    pub r: Vec<[f64; 2]>,
    /// Region function f(x).
    pub f: Vec<f64>,
    /// Region the law was in.
    pub region: Vec<Region>,
    /// Lyapunov function V (15).
    pub v: Vec<f64>,
    /// Torques \[N m\].
    pub tau: Vec<[f64; 2]>,
    /// The estimate theta_hat.
    pub theta_hat: Vec<[f64; 3]>,
    /// Time of the first record \[s of the record clock\].
    pub t0: Option<f64>,
    /// Keep one record in `decimate` (1: all).
    pub decimate: u32,
    seen: u64,
}

impl RunTrace {
    /// An empty trace keeping every state record.
    pub fn new(setup: TraceSetup) -> Self {
        Self::with_decimation(setup, 1)
    }

    /// An empty trace keeping one state record in `decimate`.
    pub fn with_decimation(setup: TraceSetup, decimate: u32) -> Self {
        RunTrace {
            setup,
            t: Vec::new(),
            x: Vec::new(),
            x_valid: Vec::new(),
            x_d: Vec::new(),
            r: Vec::new(),
            f: Vec::new(),
            region: Vec::new(),
            v: Vec::new(),
            tau: Vec::new(),
            theta_hat: Vec::new(),
            t0: None,
            decimate: decimate.max(1),
            seen: 0,
        }
    }

    /// Adds one state record (or skips it, by the decimation).
    pub fn push(&mut self, s: &StateRecord) {
        let keep = self.seen % u64::from(self.decimate) == 0;
        self.seen += 1;
        if !keep {
            return;
        }
        let ts = s.t.as_secs_f64();
        let t0 = *self.t0.get_or_insert(ts);
        let r = self.setup.kinematics.position(&Vec2::new(s.q[0], s.q[1]));
        self.t.push(ts - t0);
        self.x.push(s.x);
        self.x_valid.push(s.x_valid);
        self.x_d.push(s.x_d);
        self.r.push([r[0], r[1]]);
        self.f.push(s.f);
        self.region.push(s.region);
        self.v.push(s.v);
        self.tau.push(s.tau);
        self.theta_hat.push(s.theta_hat);
    }

    /// Number of kept samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when nothing was kept.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Index of the first sample in which being in the robot region changed
    /// from how the run started (experiment 1: entry into the robot region,
    /// from the human region or no view; experiment 2: entry into the human
    /// region).
    pub fn region_entry(&self) -> Option<usize> {
        let robot = |r: &Region| *r == Region::Robot;
        let first = robot(self.region.first()?);
        self.region.iter().position(|r| robot(r) != first)
    }

    /// Time of [`region_entry`](Self::region_entry) \[s\].
    pub fn region_entry_time(&self) -> Option<f64> {
        self.region_entry().map(|i| self.t[i])
    }
}

impl StateObserver for RunTrace {
    fn observe(&mut self, state: &StateRecord) {
        self.push(state);
    }
}

impl RunTrace {
    /// Takes the trace back out of a finished recording whose
    /// [`RecorderConfig::observer`](srx_controller::record::RecorderConfig::observer)
    /// was a `RunTrace`; `None` if it had another observer or none.
    pub fn take_from(summary: &mut RecordSummary) -> Option<RunTrace> {
        let any: Box<dyn std::any::Any> = summary.observer.take()?;
        any.downcast::<RunTrace>().ok().map(|b| *b)
    }
}
