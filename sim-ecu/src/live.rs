//! The person in the browser: a small HTTP and WebSocket server that shows the
//! simulated arm live and lets a real person take hold of it.
//!
//! - `GET /` the page (`sim-ecu/assets/person.html`, built into the binary: no
//!   CDN, nothing fetched at run time);
//! - `GET /setup` the run's geometry as JSON ([`LiveSetup`]);
//! - `GET /state` the latest state as JSON (see [`LiveHub::state_json`]);
//! - `WS /person` sends the setup once, then the state at [`STREAM_HZ`], and
//!   takes JSON text messages `{"hand_m": [x, y]}`, `{"force_n": [fx, fy]}`,
//!   `{"release": true}` into the [`HandInput`] the physics reads. A bad
//!   message gets `{"type": "error", "message": ...}` and changes nothing.
//!
//! The server runs on threads of its own (one per connection, at most
//! [`MAX_CLIENTS`]); what it shares with the physics and with the control loop
//! is lock-free ([`LiveHub`]'s sequence-locked cells, [`HandInput`]), so a slow
//! or hostile client can never delay a physics step or a control cycle.
//! Binding to anything but loopback is the caller's explicit choice.

use crate::config::SimConfig;
use crate::hand::HandInput;
use serde::Serialize;
use srx_arm::experiment::law::{Scenario, TaskSpace};
use srx_arm::trajectory::Trajectory;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// The page, built in.
pub const PAGE_HTML: &str = include_str!("../assets/person.html");
/// How often a connected client gets the state \[Hz\].
pub const STREAM_HZ: f64 = 50.0;
/// Most connections served at once; more get `503`.
pub const MAX_CLIENTS: usize = 16;
/// Largest WebSocket message (and frame) taken \[bytes\].
pub const MAX_MESSAGE_BYTES: usize = 4096;
/// Largest HTTP request head read \[bytes\].
const MAX_REQUEST_BYTES: usize = 8192;

/// A fixed number of `f64` values written by one thread and read by any,
/// without a lock: a sequence lock over atomics (a reader retries while the
/// writer is mid-write, and never sees a torn set).
#[derive(Debug)]
pub struct SeqCell<const N: usize> {
    seq: AtomicU64,
    vals: [AtomicU64; N],
}

impl<const N: usize> Default for SeqCell<N> {
    fn default() -> Self {
        SeqCell {
            seq: AtomicU64::new(0),
            vals: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }
}

impl<const N: usize> SeqCell<N> {
    /// Publishes `v`. One writer at a time (the owner of the cell).
    #[inline]
    pub fn write(&self, v: &[f64; N]) {
        self.seq.fetch_add(1, Ordering::AcqRel);
        for (a, x) in self.vals.iter().zip(v) {
            a.store(x.to_bits(), Ordering::Release);
        }
        self.seq.fetch_add(1, Ordering::AcqRel);
    }

    /// The last published values, and how many writes there were.
    pub fn read(&self) -> ([f64; N], u64) {
        loop {
            let s1 = self.seq.load(Ordering::Acquire);
            if s1 % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let v = std::array::from_fn(|i| f64::from_bits(self.vals[i].load(Ordering::Acquire)));
            if self.seq.load(Ordering::Acquire) == s1 {
                return (v, s1 / 2);
            }
        }
    }
}

/// The plant's side of the state, as the simulated ECU publishes it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlantView {
    /// Experiment time \[s\].
    pub t: f64,
    /// Last cycle number seen in a Sync.
    pub cycle: u64,
    /// Joint angles \[rad\].
    pub q: [f64; 2],
    /// Joint rates \[rad/s\].
    pub qd: [f64; 2],
    /// End effector \[m\].
    pub r: [f64; 2],
    /// The spot in image space \[V\] (true, noiseless).
    pub x_image: [f64; 2],
    /// Whether the camera sees the spot.
    pub x_valid: bool,
    /// The person's force on the end effector \[N\].
    pub f_e: [f64; 2],
    /// The torque the ECU applies \[N m\].
    pub tau: [f64; 2],
    /// Whether the ECU is enabled.
    pub enabled: bool,
    /// Whether the ECU is in a fault or emergency-stop state.
    pub faulted: bool,
}

impl PlantView {
    fn pack(&self) -> [f64; 17] {
        [
            self.t,
            self.cycle as f64,
            self.q[0],
            self.q[1],
            self.qd[0],
            self.qd[1],
            self.r[0],
            self.r[1],
            self.x_image[0],
            self.x_image[1],
            f64::from(u8::from(self.x_valid)),
            self.f_e[0],
            self.f_e[1],
            self.tau[0],
            self.tau[1],
            f64::from(u8::from(self.enabled)),
            f64::from(u8::from(self.faulted)),
        ]
    }
    fn unpack(v: &[f64; 17]) -> Self {
        PlantView {
            t: v[0],
            cycle: v[1] as u64,
            q: [v[2], v[3]],
            qd: [v[4], v[5]],
            r: [v[6], v[7]],
            x_image: [v[8], v[9]],
            x_valid: v[10] != 0.0,
            f_e: [v[11], v[12]],
            tau: [v[13], v[14]],
            enabled: v[15] != 0.0,
            faulted: v[16] != 0.0,
        }
    }
}

/// Where the law is, as the page names it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LiveRegion {
    /// The human region: the robot yields.
    Human,
    /// The robot region: the robot drives.
    Robot,
    /// Image space and the camera does not see the end effector.
    #[default]
    NoView,
}

impl LiveRegion {
    /// `"human"`, `"robot"`, `"no_view"`.
    pub fn name(self) -> &'static str {
        match self {
            LiveRegion::Human => "human",
            LiveRegion::Robot => "robot",
            LiveRegion::NoView => "no_view",
        }
    }
}

/// The controller's safety state, as the page names it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LiveSafety {
    /// Not driving the arm.
    #[default]
    Disabled,
    /// Enable sent, waiting for the ECU.
    Arming,
    /// Torque applied.
    Enabled,
    /// Faulted: zero torque.
    Faulted,
}

impl LiveSafety {
    /// `"disabled"`, `"arming"`, `"enabled"`, `"faulted"`.
    pub fn name(self) -> &'static str {
        match self {
            LiveSafety::Disabled => "disabled",
            LiveSafety::Arming => "arming",
            LiveSafety::Enabled => "enabled",
            LiveSafety::Faulted => "faulted",
        }
    }
}

/// The controller's side of the state: published by the control loop's
/// record sink where the controller runs in this process, else estimated by
/// the simulated ECU from the experiment file ([`LiveSetup::region_of`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlView {
    /// Desired position x_d (task space).
    pub x_d: [f64; 2],
    /// Where the law is.
    pub region: LiveRegion,
    /// The safety state.
    pub safety: LiveSafety,
    /// Commanded torque \[N m\].
    pub tau: [f64; 2],
    /// x - x_d (task space).
    pub error: [f64; 2],
}

impl ControlView {
    fn pack(&self) -> [f64; 8] {
        let region = match self.region {
            LiveRegion::Human => 0.0,
            LiveRegion::Robot => 1.0,
            LiveRegion::NoView => 2.0,
        };
        let safety = match self.safety {
            LiveSafety::Disabled => 0.0,
            LiveSafety::Arming => 1.0,
            LiveSafety::Enabled => 2.0,
            LiveSafety::Faulted => 3.0,
        };
        [
            self.x_d[0],
            self.x_d[1],
            region,
            safety,
            self.tau[0],
            self.tau[1],
            self.error[0],
            self.error[1],
        ]
    }
    fn unpack(v: &[f64; 8]) -> Self {
        ControlView {
            x_d: [v[0], v[1]],
            region: match v[2] as u8 {
                0 => LiveRegion::Human,
                1 => LiveRegion::Robot,
                _ => LiveRegion::NoView,
            },
            safety: match v[3] as u8 {
                1 => LiveSafety::Arming,
                2 => LiveSafety::Enabled,
                3 => LiveSafety::Faulted,
                _ => LiveSafety::Disabled,
            },
            tau: [v[4], v[5]],
            error: [v[6], v[7]],
        }
    }
}

/// The law's region as the experiment file describes it, for display and for
/// the simulated ECU's own estimate of the region when the controller runs in
/// another process.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "bounds", rename_all = "lowercase")]
pub enum RegionShape {
    /// x_b fixed in task space, by the side of x_d.
    Absolute {
        /// x_b where x_i <= x_di.
        lower: [f64; 2],
        /// x_b where x_i > x_di.
        upper: [f64; 2],
        /// Order of f (4).
        n_x: u32,
        /// Order of f_h (6), the high-order reference region (human-robot scenario).
        #[serde(skip_serializing_if = "Option::is_none")]
        n_h: Option<u32>,
    },
    /// x_b - x_d fixed: the region moves with x_d.
    Relative {
        /// Half-widths \[task units\].
        radius: [f64; 2],
        /// Order of f (4).
        n_x: u32,
    },
}

/// The page's view of the desired trajectory: the law's fields, plus the
/// circle's `radius` and `period_s` that the page draws with.
fn serialize_trajectory<S: serde::Serializer>(tr: &Option<Trajectory>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let Some(tr) = tr else {
        return s.serialize_none();
    };
    let mut m = s.serialize_map(None)?;
    match *tr {
        Trajectory::Setpoint { position } => {
            m.serialize_entry("kind", "setpoint")?;
            m.serialize_entry("position", &position)?;
        }
        Trajectory::Circle {
            center,
            amplitude,
            omega,
        } => {
            m.serialize_entry("kind", "circle")?;
            m.serialize_entry("center", &center)?;
            m.serialize_entry("radius", &amplitude)?;
            m.serialize_entry("omega", &omega)?;
            let period = if omega != 0.0 {
                std::f64::consts::TAU / omega.abs()
            } else {
                0.0
            };
            m.serialize_entry("period_s", &period)?;
        }
    }
    m.end()
}

/// The camera as the page maps it: x_I = k R(phi) r + offset.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LiveCamera {
    /// \[V/m\].
    pub k: f64,
    /// \[rad\].
    pub phi: f64,
    /// \[V\].
    pub offset: [f64; 2],
}

/// What the page needs to draw the run: static for the run. Built from the
/// experiment file ([`LiveSetup::from_config`]); the law's keys are the
/// controller's, read for display only (the simulated ECU does not run the law).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LiveSetup {
    /// Always `"setup"`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The experiment's name.
    pub experiment: String,
    /// `"human-robot"` or `"robot-human"`; absent where the file has no law.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scenario: Option<Scenario>,
    /// `"image"` or `"cartesian"`; absent where the file has no law.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub task_space: Option<TaskSpace>,
    /// \[s\].
    pub duration_s: f64,
    /// \[Hz\].
    pub rate_hz: f64,
    /// Link 1 \[m\].
    pub l1: f64,
    /// Link 2 \[m\].
    pub l2: f64,
    /// The true camera.
    pub camera: LiveCamera,
    /// The field of view in image space, per axis (lower, upper) \[V\].
    pub fov_v: [[f64; 2]; 2],
    /// The law's region, if the file describes one this page can draw.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub region: Option<RegionShape>,
    /// The desired trajectory, if the file gives one the law would take.
    #[serde(skip_serializing_if = "Option::is_none", serialize_with = "serialize_trajectory")]
    pub trajectory: Option<Trajectory>,
    /// The person's force limit \[N\].
    pub force_max_n: f64,
    /// Where the simulated person would guide the arm \[m\] (robot-human).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_m: Option<[f64; 2]>,
}

impl LiveSetup {
    /// The setup of `cfg`'s experiment. The law's part (scenario, task space,
    /// region, trajectory) is `[controller.law]` as the controller reads it
    /// ([`SimConfig::law`]); a file without a law draws none.
    pub fn from_config(cfg: &SimConfig) -> LiveSetup {
        let law = cfg.law();
        let scenario = law.map(|l| l.scenario);
        let region = law.and_then(|l| {
            let r = &l.region;
            let n_x = r.n_x;
            if let Some(radius) = r.radius {
                Some(RegionShape::Relative { radius, n_x })
            } else {
                Some(RegionShape::Absolute {
                    lower: r.lower?,
                    upper: r.upper?,
                    n_x,
                    n_h: if l.scenario == Scenario::HumanRobot {
                        l.n_h
                    } else {
                        None
                    },
                })
            }
        });
        let c = &cfg.camera;
        LiveSetup {
            kind: "setup",
            experiment: cfg.experiment.name.clone(),
            scenario,
            task_space: law.map(|l| l.task_space),
            duration_s: cfg.experiment.duration_s,
            rate_hz: cfg.experiment.rate_hz,
            l1: cfg.plant.arm.l1,
            l2: cfg.plant.arm.l2,
            camera: LiveCamera {
                k: c.k_v_per_m,
                phi: c.phi_rad,
                offset: c.offset_v,
            },
            fov_v: [
                [c.centre_v[0] - c.fov_half_v[0], c.centre_v[0] + c.fov_half_v[0]],
                [c.centre_v[1] - c.fov_half_v[1], c.centre_v[1] + c.fov_half_v[1]],
            ],
            region,
            trajectory: law.map(|l| l.trajectory),
            force_max_n: cfg.person.force_max_n,
            target_m: (scenario == Some(Scenario::RobotHuman)).then_some(cfg.person.target_m),
        }
    }

    /// The region function f(x) of (4) at `x` around `x_d`, of order `n`:
    /// sum_i ((x_i - x_di) / D_i)^n - 1.
    fn f(&self, x: [f64; 2], x_d: [f64; 2], n: u32) -> Option<f64> {
        let region = self.region?;
        let mut f = -1.0;
        for i in 0..2 {
            let d = match region {
                RegionShape::Absolute { lower, upper, .. } => {
                    if x[i] <= x_d[i] {
                        lower[i] - x_d[i]
                    } else {
                        upper[i] - x_d[i]
                    }
                }
                RegionShape::Relative { radius, .. } => radius[i],
            };
            if d.abs() < 1e-12 {
                return None;
            }
            f += ((x[i] - x_d[i]) / d).powi(n as i32);
        }
        Some(f)
    }

    /// The simulated ECU's estimate of where the law is, from what it knows
    /// (the true position, and the law's region from the file), and x_d: for
    /// the page when the controller runs in another process. The law itself
    /// decides from its own (noisy, estimated) x; near a boundary the two may
    /// differ for a moment.
    pub fn region_of(&self, p: &PlantView) -> (LiveRegion, [f64; 2], [f64; 2]) {
        let x_d = self.trajectory.map(|tr| {
            let x = tr.at(p.t).x;
            [x[0], x[1]]
        });
        let x_d = x_d.unwrap_or([0.0; 2]);
        let image = self.task_space == Some(TaskSpace::Image);
        if image && !p.x_valid {
            return (LiveRegion::NoView, x_d, [0.0; 2]);
        }
        let x = if image { p.x_image } else { p.r };
        let err = [x[0] - x_d[0], x[1] - x_d[1]];
        let (n_x, n_h) = match self.region {
            Some(RegionShape::Absolute { n_x, n_h, .. }) => (n_x, n_h),
            Some(RegionShape::Relative { n_x, .. }) => (n_x, None),
            None => return (LiveRegion::NoView, x_d, err),
        };
        let region = if self.scenario == Some(Scenario::RobotHuman) {
            match self.f(x, x_d, n_x) {
                Some(f) if f > 0.0 => LiveRegion::Robot,
                Some(_) => LiveRegion::Human,
                None => LiveRegion::NoView,
            }
        } else {
            match self.f(x, x_d, n_h.unwrap_or(n_x)) {
                Some(f) if f > 0.0 => LiveRegion::Human,
                Some(_) => LiveRegion::Robot,
                None => LiveRegion::NoView,
            }
        };
        (region, x_d, err)
    }
}

/// Errors of the live server: each names the address.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address cannot be bound.
    #[error(
        "--http {addr}: cannot listen: {source} (is another program on that port? pick another with --http 127.0.0.1:PORT)"
    )]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// What the OS said.
        source: io::Error,
    },
    /// The server thread could not be started.
    #[error("--http {addr}: cannot start the server thread: {source}")]
    Thread {
        /// The address.
        addr: SocketAddr,
        /// What the OS said.
        source: io::Error,
    },
}

/// What the physics, the control loop and the server share. Cheap to share
/// (`Arc`); every method the physics or the loop calls is wait-free.
#[derive(Debug)]
pub struct LiveHub {
    setup: LiveSetup,
    setup_json: String,
    plant: SeqCell<17>,
    control: SeqCell<8>,
    external_control: AtomicBool,
    hand: Arc<HandInput>,
    next_client: AtomicU64,
    clients: AtomicUsize,
    stop: AtomicBool,
}

impl LiveHub {
    /// A hub for a run of `setup`.
    pub fn new(setup: LiveSetup) -> Arc<LiveHub> {
        let setup_json = serde_json::to_string(&setup).unwrap_or_else(|_| "{\"type\":\"setup\"}".into());
        Arc::new(LiveHub {
            setup,
            setup_json,
            plant: SeqCell::default(),
            control: SeqCell::default(),
            external_control: AtomicBool::new(false),
            hand: Arc::new(HandInput::default()),
            next_client: AtomicU64::new(1),
            clients: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
        })
    }

    /// The run's setup.
    pub fn setup(&self) -> &LiveSetup {
        &self.setup
    }

    /// The hand the page moves (give it to [`crate::hand::RemoteHand::new`]).
    pub fn hand(&self) -> &Arc<HandInput> {
        &self.hand
    }

    /// The simulated ECU publishes the plant's state (wait-free). Unless the
    /// controller publishes its own side ([`publish_control`](Self::publish_control)),
    /// the ECU's estimate of it is published too.
    pub fn publish_plant(&self, p: &PlantView) {
        self.plant.write(&p.pack());
        if !self.external_control.load(Ordering::Relaxed) {
            let (region, x_d, error) = self.setup.region_of(p);
            let safety = if p.faulted {
                LiveSafety::Faulted
            } else if p.enabled {
                LiveSafety::Enabled
            } else {
                LiveSafety::Disabled
            };
            self.control.write(
                &ControlView {
                    x_d,
                    region,
                    safety,
                    tau: p.tau,
                    error,
                }
                .pack(),
            );
        }
    }

    /// The controller publishes its side (wait-free; one thread, the control loop's).
    pub fn publish_control(&self, c: &ControlView) {
        self.external_control.store(true, Ordering::Relaxed);
        self.control.write(&c.pack());
    }

    /// The latest plant and controller views.
    pub fn latest(&self) -> (PlantView, ControlView) {
        (
            PlantView::unpack(&self.plant.read().0),
            ControlView::unpack(&self.control.read().0),
        )
    }

    /// The state message, as `GET /state` and the WebSocket send it, seen by
    /// `client` (0: an HTTP request, which holds nothing).
    pub fn state_json(&self, client: u64) -> String {
        let (p, c) = self.latest();
        let hand = self.hand.read();
        let holder = if hand.holder == 0 || hand.command == crate::hand::HandCommand::Released {
            "none"
        } else if hand.holder == client {
            "you"
        } else {
            "other"
        };
        let hand_m = match hand.command {
            crate::hand::HandCommand::Hand(h) => Some(h),
            _ => None,
        };
        let msg = StateMsg {
            kind: "state",
            t: finite(p.t),
            cycle: p.cycle,
            q: finite2(p.q),
            qd: finite2(p.qd),
            r: finite2(p.r),
            x_image: finite2(p.x_image),
            x_valid: p.x_valid,
            x_d: finite2(c.x_d),
            region: c.region.name(),
            safety: c.safety.name(),
            tau: finite2(c.tau),
            f_e: finite2(p.f_e),
            error: finite2(c.error),
            hand_m,
            holder,
        };
        serde_json::to_string(&msg).unwrap_or_else(|_| "{\"type\":\"state\"}".into())
    }

    /// Asks the server to stop (connections close within a few tens of ms).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Release);
    }
}

fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}
fn finite2(v: [f64; 2]) -> [f64; 2] {
    [finite(v[0]), finite(v[1])]
}

#[derive(Serialize)]
struct StateMsg {
    #[serde(rename = "type")]
    kind: &'static str,
    t: f64,
    cycle: u64,
    q: [f64; 2],
    qd: [f64; 2],
    r: [f64; 2],
    x_image: [f64; 2],
    x_valid: bool,
    x_d: [f64; 2],
    region: &'static str,
    safety: &'static str,
    tau: [f64; 2],
    f_e: [f64; 2],
    error: [f64; 2],
    #[serde(skip_serializing_if = "Option::is_none")]
    hand_m: Option<[f64; 2]>,
    holder: &'static str,
}

/// One message from the page, checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PersonMessage {
    /// `{"hand_m": [x, y]}`.
    Hand([f64; 2]),
    /// `{"force_n": [fx, fy]}`.
    Force([f64; 2]),
    /// `{"release": true}`.
    Release,
}

/// Parses one text message of the `/person` socket. The error says what is
/// wrong in words the sender can act on.
pub fn parse_person_message(text: &str) -> Result<PersonMessage, String> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| format!("not JSON ({e}); send e.g. {{\"hand_m\": [0.3, 0.2]}}"))?;
    let obj = v
        .as_object()
        .ok_or("a message is a JSON object: {\"hand_m\": [x, y]}, {\"force_n\": [fx, fy]} or {\"release\": true}")?;
    if obj.len() != 1 {
        return Err("a message has exactly one key: hand_m, force_n or release".into());
    }
    let pair = |key: &str, v: &serde_json::Value| -> Result<[f64; 2], String> {
        let a = v
            .as_array()
            .filter(|a| a.len() == 2)
            .ok_or_else(|| format!("{key} is an array of two numbers"))?;
        let mut out = [0.0; 2];
        for (o, x) in out.iter_mut().zip(a) {
            *o = x.as_f64().ok_or_else(|| format!("{key} is an array of two numbers"))?;
            if !o.is_finite() {
                return Err(format!("{key}: values must be finite"));
            }
        }
        Ok(out)
    };
    match obj.iter().next() {
        Some((k, v)) if k == "hand_m" => pair(k, v).map(PersonMessage::Hand),
        Some((k, v)) if k == "force_n" => pair(k, v).map(PersonMessage::Force),
        Some((k, v)) if k == "release" => match v.as_bool() {
            Some(true) => Ok(PersonMessage::Release),
            _ => Err("release takes true".into()),
        },
        Some((k, _)) => Err(format!("unknown key {k:?}: use hand_m, force_n or release")),
        None => Err("empty message".into()),
    }
}

/// The running server: stops (and joins its threads) on [`LiveServer::stop`] or drop.
pub struct LiveServer {
    addr: SocketAddr,
    hub: Arc<LiveHub>,
    thread: Option<JoinHandle<()>>,
}

impl LiveServer {
    /// Binds `addr` and serves `hub` on threads of its own.
    pub fn start(addr: SocketAddr, hub: Arc<LiveHub>) -> Result<LiveServer, LiveError> {
        let listener = TcpListener::bind(addr).map_err(|source| LiveError::Bind { addr, source })?;
        let bound = listener.local_addr().unwrap_or(addr);
        listener
            .set_nonblocking(true)
            .map_err(|source| LiveError::Bind { addr, source })?;
        if !bound.ip().is_loopback() {
            tracing::warn!(
                "--http {bound}: the page is reachable from other machines, and whoever opens it can move the arm"
            );
        }
        let h = hub.clone();
        let thread = std::thread::Builder::new()
            .name("srx-live-http".into())
            .spawn(move || accept_loop(listener, h))
            .map_err(|source| LiveError::Thread { addr, source })?;
        Ok(LiveServer {
            addr: bound,
            hub,
            thread: Some(thread),
        })
    }

    /// The address it listens on (with the port the OS chose for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops serving and waits for the accept thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.hub.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn accept_loop(listener: TcpListener, hub: Arc<LiveHub>) {
    let mut workers: Vec<JoinHandle<()>> = Vec::new();
    while !hub.stop.load(Ordering::Acquire) {
        match listener.accept() {
            Ok((stream, _peer)) => {
                workers.retain(|w| !w.is_finished());
                if hub.clients.load(Ordering::Acquire) >= MAX_CLIENTS {
                    let mut s = stream;
                    let _ = respond(&mut s, "503 Service Unavailable", "text/plain", b"too many clients\n");
                    continue;
                }
                hub.clients.fetch_add(1, Ordering::AcqRel);
                let h = hub.clone();
                let spawned = std::thread::Builder::new().name("srx-live-conn".into()).spawn(move || {
                    if let Err(e) = serve(stream, &h) {
                        tracing::debug!("live: connection ended: {e}");
                    }
                    h.clients.fetch_sub(1, Ordering::AcqRel);
                });
                match spawned {
                    Ok(w) => workers.push(w),
                    Err(e) => {
                        hub.clients.fetch_sub(1, Ordering::AcqRel);
                        tracing::warn!("live: cannot start a connection thread: {e}");
                    }
                }
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => {
                tracing::warn!("live: accept: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    for w in workers {
        let _ = w.join();
    }
}

fn respond(s: &mut TcpStream, status: &str, content_type: &str, body: &[u8]) -> io::Result<()> {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes())?;
    s.write_all(body)?;
    s.flush()
}

/// Reads the request head without consuming it (a WebSocket handshake reads it again).
fn peek_head(s: &TcpStream) -> io::Result<Option<String>> {
    let mut buf = vec![0u8; MAX_REQUEST_BYTES];
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let n = s.peek(&mut buf)?;
        if n == 0 {
            return Ok(None);
        }
        if let Some(end) = buf[..n].windows(4).position(|w| w == b"\r\n\r\n") {
            return Ok(Some(String::from_utf8_lossy(&buf[..end]).into_owned()));
        }
        if n == buf.len() || Instant::now() > deadline {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn serve(mut stream: TcpStream, hub: &LiveHub) -> io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    let Some(head) = peek_head(&stream)? else {
        return respond(&mut stream, "400 Bad Request", "text/plain", b"bad request\n");
    };
    let mut lines = head.lines();
    let request = lines.next().unwrap_or("");
    let mut parts = request.split_whitespace();
    let (method, path) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let upgrade = lines.any(|l| {
        let l = l.to_ascii_lowercase();
        l.starts_with("upgrade:") && l.contains("websocket")
    });
    let path = path.split('?').next().unwrap_or(path);
    if method == "GET" && path == "/person" && upgrade {
        return person_socket(stream, hub);
    }
    // Consume the head we peeked (a GET has no body here).
    let mut sink = vec![0u8; head.len() + 4];
    stream.read_exact(&mut sink)?;
    match (method, path) {
        ("GET", "/" | "/index.html") => {
            respond(&mut stream, "200 OK", "text/html; charset=utf-8", PAGE_HTML.as_bytes())
        }
        ("GET", "/state") => respond(&mut stream, "200 OK", "application/json", hub.state_json(0).as_bytes()),
        ("GET", "/setup") => respond(&mut stream, "200 OK", "application/json", hub.setup_json.as_bytes()),
        ("GET", "/person") => respond(
            &mut stream,
            "426 Upgrade Required",
            "text/plain",
            b"/person is a WebSocket: connect with a WebSocket client\n",
        ),
        ("GET", _) => respond(
            &mut stream,
            "404 Not Found",
            "text/plain",
            b"not found: try / , /state or /setup\n",
        ),
        _ => respond(&mut stream, "405 Method Not Allowed", "text/plain", b"only GET\n"),
    }
}

fn error_json(message: &str) -> String {
    serde_json::json!({"type": "error", "message": message}).to_string()
}

fn person_socket(stream: TcpStream, hub: &LiveHub) -> io::Result<()> {
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_MESSAGE_BYTES))
        .max_frame_size(Some(MAX_MESSAGE_BYTES))
        .max_write_buffer_size(1 << 20);
    let mut ws: WebSocket<TcpStream> =
        tungstenite::accept_with_config(stream, Some(config)).map_err(|e| io::Error::other(e.to_string()))?;
    ws.get_mut().set_read_timeout(Some(Duration::from_millis(5)))?;
    ws.get_mut().set_write_timeout(Some(Duration::from_secs(2)))?;
    let client = hub.next_client.fetch_add(1, Ordering::AcqRel);
    let result = person_loop(&mut ws, hub, client);
    // A client that goes away lets go of what it held.
    hub.hand.release(client);
    let _ = ws.close(None);
    let _ = ws.flush();
    result
}

fn person_loop(ws: &mut WebSocket<TcpStream>, hub: &LiveHub, client: u64) -> io::Result<()> {
    let io_err = |e: tungstenite::Error| io::Error::other(e.to_string());
    ws.send(Message::text(hub.setup_json.clone())).map_err(io_err)?;
    let period = Duration::from_secs_f64(1.0 / STREAM_HZ);
    let mut next = Instant::now();
    while !hub.stop.load(Ordering::Acquire) {
        if Instant::now() >= next {
            ws.send(Message::text(hub.state_json(client))).map_err(io_err)?;
            next += period;
            if next < Instant::now() {
                next = Instant::now() + period;
            }
        }
        match ws.read() {
            Ok(Message::Text(t)) => match parse_person_message(t.as_str()) {
                Ok(PersonMessage::Hand(p)) => hub.hand.set_hand(client, p),
                Ok(PersonMessage::Force(f)) => hub.hand.set_force(client, f),
                Ok(PersonMessage::Release) => hub.hand.release(client),
                Err(e) => ws.send(Message::text(error_json(&e))).map_err(io_err)?,
            },
            Ok(Message::Binary(_)) => ws
                .send(Message::text(error_json("send JSON text messages, not binary")))
                .map_err(io_err)?,
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {}
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => return Ok(()),
            Err(tungstenite::Error::Capacity(e)) => {
                let _ = ws.send(Message::text(error_json(&format!("message too large: {e}"))));
                return Ok(());
            }
            Err(e) => return Err(io_err(e)),
        }
    }
    Ok(())
}

/// Who guides the arm, as both processes' command lines take it
/// (`--person model|browser --http ADDR`): flatten it into a clap parser.
#[derive(Clone, Copy, Debug, clap::Args)]
pub struct PersonArgs {
    /// Who guides the arm: the experiment's model person, or a real one in a
    /// browser (open the --http address). A person moves in wall time: use a
    /// realtime or paced clock.
    #[arg(long, value_enum, default_value_t = PersonChoice::Model)]
    pub person: PersonChoice,
    /// Where the browser person's page is served (loopback unless you say otherwise).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub http: SocketAddr,
}

impl PersonArgs {
    /// The page's address when the person is in the browser.
    pub fn browser(&self) -> Option<SocketAddr> {
        (self.person == PersonChoice::Browser).then_some(self.http)
    }
}

/// `--person`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PersonChoice {
    /// The experiment file's `[person]` model.
    Model,
    /// A real person, from the page at --http.
    Browser,
}

/// Puts a real person in `ecu`'s world: a [`LiveHub`] for `cfg`'s run, the
/// hub's hand in place of the model person (with `[person]`'s stiffness,
/// damping and force limit), and the page's server on `addr`. Publish the
/// plant to the hub with [`crate::run_with_live`]. Keep the server for the
/// run: dropping it stops the page.
pub fn browser_person(
    ecu: &mut crate::SimEcu,
    cfg: &SimConfig,
    addr: SocketAddr,
) -> Result<(Arc<LiveHub>, LiveServer), LiveError> {
    let hub = LiveHub::new(LiveSetup::from_config(cfg));
    let p = &cfg.person;
    ecu.world_mut().set_remote_hand(crate::hand::RemoteHand::new(
        hub.hand().clone(),
        p.stiffness_n_per_m,
        p.damping_ns_per_m,
        p.force_max_n,
    ));
    let server = LiveServer::start(addr, hub.clone())?;
    Ok((hub, server))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn person_messages_parse_or_say_what_is_wrong() {
        assert_eq!(
            parse_person_message(r#"{"hand_m": [0.3, -0.2]}"#),
            Ok(PersonMessage::Hand([0.3, -0.2]))
        );
        assert_eq!(
            parse_person_message(r#"{"force_n": [1, 2]}"#),
            Ok(PersonMessage::Force([1.0, 2.0]))
        );
        assert_eq!(parse_person_message(r#"{"release": true}"#), Ok(PersonMessage::Release));
        for bad in [
            "",
            "nonsense",
            "[1, 2]",
            r#"{"hand_m": [1]}"#,
            r#"{"hand_m": [1, "a"]}"#,
            r#"{"hand_m": [NaN, 1]}"#,
            r#"{"force_n": [1e999, 1]}"#,
            r#"{"release": false}"#,
            r#"{"grab": true}"#,
            r#"{"hand_m": [1, 2], "release": true}"#,
        ] {
            let e = parse_person_message(bad).expect_err(bad);
            assert!(!e.is_empty());
        }
    }

    #[test]
    fn a_seq_cell_reads_what_was_written_whole() {
        let c = Arc::new(SeqCell::<4>::default());
        let w = c.clone();
        let writer = std::thread::spawn(move || {
            for i in 0..100_000u32 {
                let v = f64::from(i);
                w.write(&[v, v, v, v]);
            }
        });
        for _ in 0..100_000 {
            let (v, _) = c.read();
            assert!(v.iter().all(|x| *x == v[0]), "torn read {v:?}");
        }
        writer.join().expect("writer");
        assert_eq!(c.read(), ([99_999.0; 4], 100_000));
    }
}
