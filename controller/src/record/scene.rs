//! The arm as a Foxglove scene: channels in Foxglove's own well-known
//! schemas (`foxglove.FrameTransforms`, `foxglove.SceneUpdate`,
//! `foxglove.Log`, JSON-encoded), derived on the recorder's writer thread
//! from the [`StateRecord`]s the loop already sends, so that Foxglove's 3D
//! panel shows the arm moving over its workspace and its log panel the
//! controller's events.
//!
//! - [`TF_TOPIC`]: `base -> link1 -> link2 -> end_effector` every state
//!   record: link 1 turns by q1 about the base's z axis, link 2 by q2 at the
//!   end of link 1 (l1 along link 1's x axis), the end effector sits l2 along
//!   link 2's x axis: the forward kinematics (1), r = (l1 c1 + l2 c12,
//!   l1 s1 + l2 s12).
//! - [`ARM_TOPIC`] (static, once a second): the two links and the joints,
//!   locked to their frames.
//! - [`WORKSPACE_TOPIC`] (static, once a second): the camera's field of view
//!   projected on the table and the desired trajectory's curve.
//! - [`REGIONS_TOPIC`] (every [`SCENE_PERIOD_NS`] of record time): the
//!   contours f = 0 of the region function (4) (the 0.1 m circle of
//!   experiment 2, the ellipse inside the view of experiment 1) and f_h = 0
//!   (the high-order reference region under (6)) round the current x_d.
//! - [`TARGETS_TOPIC`] (every [`SCENE_PERIOD_NS`]): the desired point x_d and
//!   the measured position x (when the PSD sees the spot).
//! - [`PATH_TOPIC`] (every [`PATH_PERIOD_NS`]): the end effector's path so far.
//! - [`LOG_TOPIC`]: the first state, every change of the safety state and of
//!   the law's region, and every fault with its reason.
//!
//! Everything is in the base frame (`base`), on the table plane z = 0, in
//! metres; image-space quantities \[V\] are mapped to the table with the
//! controller's camera estimate ([`Camera::to_plane`]). Message timestamps are
//! the message's log time (wall clock, see [`super::RecorderConfig::epoch`]).

use serde_json::{Value, json};
use srx_arm::Vec2;
use srx_arm::model::{ArmParams, Camera, Kinematics};
use srx_driver::frame::Timestamp;

use super::StateRecord;
use crate::config::ControllerConfig;
use crate::law::config::{LawParams, TaskSpace};
use crate::law::{Bounds, RegionFn};

/// Topic of the arm's frame transforms.
pub const TF_TOPIC: &str = "/tf";
/// Topic of the arm's links and joints.
pub const ARM_TOPIC: &str = "/scene/arm";
/// Topic of the camera's field of view and the desired trajectory.
pub const WORKSPACE_TOPIC: &str = "/scene/workspace";
/// Topic of the f = 0 and f_h = 0 contours.
pub const REGIONS_TOPIC: &str = "/scene/regions";
/// Topic of the desired point and the measured position.
pub const TARGETS_TOPIC: &str = "/scene/targets";
/// Topic of the end effector's path.
pub const PATH_TOPIC: &str = "/scene/path";
/// Topic of the controller's events.
pub const LOG_TOPIC: &str = "/log";
/// Schema name of [`TF_TOPIC`].
pub const FRAME_TRANSFORMS: &str = "foxglove.FrameTransforms";
/// Schema name of the scene topics.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
/// Schema name of [`LOG_TOPIC`].
pub const LOG: &str = "foxglove.Log";
/// The root frame.
pub const BASE_FRAME: &str = "base";
/// Every scene topic with its schema name, in the order they are added.
pub const SCENE_TOPICS: [(&str, &str); 7] = [
    (TF_TOPIC, FRAME_TRANSFORMS),
    (ARM_TOPIC, SCENE_UPDATE),
    (WORKSPACE_TOPIC, SCENE_UPDATE),
    (REGIONS_TOPIC, SCENE_UPDATE),
    (TARGETS_TOPIC, SCENE_UPDATE),
    (PATH_TOPIC, SCENE_UPDATE),
    (LOG_TOPIC, LOG),
];
/// Record time between two region and target updates \[ns\] (20 Hz).
pub const SCENE_PERIOD_NS: u64 = 50_000_000;
/// Record time between two path updates \[ns\] (2 Hz); the path is sampled
/// every [`SCENE_PERIOD_NS`].
pub const PATH_PERIOD_NS: u64 = 500_000_000;
/// Most points the path keeps (the newest; 60 s at 20 Hz).
pub const PATH_POINTS: usize = 1200;
/// Points of a region contour.
const CONTOUR_POINTS: usize = 96;

/// What the scene needs to know of the arm and the law, fixed for the run.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneConfig {
    /// Link lengths l1, l2 \[m\].
    pub kinematics: Kinematics,
    /// The camera estimate that maps image coordinates \[V\] to the table.
    pub camera: Camera,
    /// The task space of x, x_d and the regions.
    pub task_space: TaskSpace,
    /// f of (4).
    pub region: RegionFn,
    /// f_h (under (6)), drawn when the scenario has one (human-robot).
    pub region_h: Option<RegionFn>,
    /// The camera's field of view on the table: its corners \[m\], in order.
    pub fov: Option<[[f64; 2]; 4]>,
    /// The desired trajectory's curve on the table \[m\] (empty for a setpoint).
    pub trajectory: Vec<[f64; 2]>,
}

impl SceneConfig {
    /// The scene of a run of `law` with the controller's arm and camera
    /// estimates, `duration_s` long. `fov`: the camera's field of view on
    /// the table (e.g. the simulated camera's, [`fov_on_table`]); `None`: the
    /// image-space region's fixed bounds when the law has them (experiment 1:
    /// the region is the view), else none.
    pub fn new(arm: &ArmParams, camera: &Camera, law: &LawParams, duration_s: f64, fov: Option<[[f64; 2]; 4]>) -> Self {
        let fov = fov.or(match (law.task_space, law.region.bounds) {
            (TaskSpace::Image, Bounds::Absolute { lower, upper }) => {
                Some(fov_on_table(camera, [lower[0], lower[1]], [upper[0], upper[1]]))
            }
            _ => None,
        });
        let region_h = match law.scenario {
            crate::law::Scenario::HumanRobot => Some(law.region_h),
            crate::law::Scenario::RobotHuman => None,
        };
        let mut cfg = SceneConfig {
            kinematics: arm.kinematics(),
            camera: *camera,
            task_space: law.task_space,
            region: law.region,
            region_h,
            fov,
            trajectory: Vec::new(),
        };
        if let crate::law::Trajectory::Circle { omega, .. } = law.trajectory {
            // One full turn (or the run, if shorter), 2 degrees a point.
            let turn = if omega.abs() > 0.0 {
                std::f64::consts::TAU / omega.abs()
            } else {
                0.0
            };
            let span = turn.min(duration_s.max(0.0));
            let n = 180usize;
            cfg.trajectory = (0..=n)
                .map(|k| cfg.to_table(law.trajectory.at(span * k as f64 / n as f64).x))
                .collect();
        }
        cfg
    }

    /// The scene of a run of the experiment `cfg` with its law's parameters
    /// `law`: [`SceneConfig::new`] with the controller's arm and camera
    /// estimates and the experiment's duration (`fov` as there).
    pub fn of_run(cfg: &ControllerConfig, law: &LawParams, fov: Option<[[f64; 2]; 4]>) -> Self {
        SceneConfig::new(
            &cfg.controller.arm,
            &cfg.controller.camera,
            law,
            cfg.experiment.duration_s,
            fov,
        )
    }

    /// A task-space point on the table \[m\].
    fn to_table(&self, x: Vec2) -> [f64; 2] {
        match self.task_space {
            TaskSpace::Cartesian => [x[0], x[1]],
            TaskSpace::Image => {
                let p = self.camera.to_plane(&x);
                [p[0], p[1]]
            }
        }
    }
}

/// The corners on the table \[m\] of the image rectangle `lower`..`upper`
/// \[V\] that `camera` sees.
pub fn fov_on_table(camera: &Camera, lower: [f64; 2], upper: [f64; 2]) -> [[f64; 2]; 4] {
    [
        [lower[0], lower[1]],
        [upper[0], lower[1]],
        [upper[0], upper[1]],
        [lower[0], upper[1]],
    ]
    .map(|c| {
        let p = camera.to_plane(&Vec2::new(c[0], c[1]));
        [p[0], p[1]]
    })
}

/// The contour f = 0 of a region function (4) round `x_d`, in task space:
/// with u_i = (x_i - x_di) / D_i, f = 0 is sum u_i^n = 1, which
/// u = (sgn(cos a) |cos a|^(2/n), sgn(sin a) |sin a|^(2/n)) traces for a in
/// \[0, 2 pi); D_i is the bound on the side of u_i ([`Bounds::denominator`]).
pub fn contour(region: &RegionFn, x_d: Vec2, points: usize) -> Vec<Vec2> {
    let p = 2.0 / f64::from(region.order.max(2));
    let half = |i: usize, u: f64| -> f64 {
        match region.bounds {
            Bounds::Relative { radius } => radius[i],
            Bounds::Absolute { lower, upper } => {
                if u <= 0.0 {
                    x_d[i] - lower[i]
                } else {
                    upper[i] - x_d[i]
                }
            }
        }
    };
    (0..points)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / points as f64;
            let (s, c) = a.sin_cos();
            let u = [c.signum() * c.abs().powf(p), s.signum() * s.abs().powf(p)];
            Vec2::new(x_d[0] + u[0] * half(0, u[0]), x_d[1] + u[1] * half(1, u[1]))
        })
        .collect()
}

/// A log time as Foxglove's `time` ({sec, nsec}).
fn time(t: Timestamp) -> Value {
    let ns = t.as_nanos();
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn vec3(x: f64, y: f64, z: f64) -> Value {
    json!({ "x": x, "y": y, "z": z })
}

/// The rotation by `a` about z as a quaternion.
fn rot_z(a: f64) -> Value {
    let (s, c) = (a / 2.0).sin_cos();
    json!({ "x": 0.0, "y": 0.0, "z": s, "w": c })
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

fn pose_at(x: f64, y: f64, z: f64) -> Value {
    json!({ "position": vec3(x, y, z), "orientation": rot_z(0.0) })
}

/// A drawing's coordinate rounded to a micrometre (shorter JSON, far below
/// anything the arm or a screen resolves).
fn um(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

/// A `foxglove.LinePrimitive` (0: strip, 1: loop, 2: list) through `points`.
fn line(kind: u8, points: impl IntoIterator<Item = [f64; 3]>, thickness: f64, c: Value) -> Value {
    let pts: Vec<Value> = points.into_iter().map(|p| vec3(um(p[0]), um(p[1]), um(p[2]))).collect();
    json!({
        "type": kind,
        "pose": pose_at(0.0, 0.0, 0.0),
        "thickness": thickness,
        "scale_invisible": false,
        "points": pts,
        "color": c,
        "colors": [],
        "indices": [],
    })
}

fn sphere(p: [f64; 3], d: f64, c: Value) -> Value {
    json!({ "pose": pose_at(um(p[0]), um(p[1]), um(p[2])), "size": vec3(d, d, d), "color": c })
}

/// A `foxglove.SceneEntity` in `frame` (locked to it: it moves with the frame).
fn entity(t: Timestamp, frame: &str, id: &str, lines: Vec<Value>, spheres: Vec<Value>, meta: &[(&str, &str)]) -> Value {
    let metadata: Vec<Value> = meta.iter().map(|(k, v)| json!({ "key": k, "value": v })).collect();
    json!({
        "timestamp": time(t),
        "frame_id": frame,
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": true,
        "metadata": metadata,
        "lines": lines,
        "spheres": spheres,
    })
}

fn update(entities: Vec<Value>) -> Value {
    json!({ "deletions": [], "entities": entities })
}

/// Table height of the drawings a little above the grid, so they stay visible \[m\].
const Z: f64 = 0.001;

/// The messages the scene writes for one state record, in order.
#[derive(Debug, Default)]
pub struct SceneMessages {
    /// (topic, JSON) pairs.
    pub out: Vec<(&'static str, Value)>,
}

/// Turns state records into scene messages (on the writer thread).
#[derive(Debug)]
pub struct Scene {
    cfg: SceneConfig,
    next_scene: Option<u64>,
    next_path: Option<u64>,
    next_static: Option<u64>,
    path: std::collections::VecDeque<[f64; 2]>,
    last: Option<(crate::safety::State, crate::law::ActiveRegion)>,
    /// x_d and the region of the last regions message.
    regions_sent: Option<([f64; 2], crate::law::ActiveRegion)>,
}

impl Scene {
    /// A scene of `cfg`.
    pub fn new(cfg: SceneConfig) -> Self {
        Scene {
            cfg,
            next_scene: None,
            next_path: None,
            next_static: None,
            path: std::collections::VecDeque::new(),
            last: None,
            regions_sent: None,
        }
    }

    /// The messages of state `s`, logged at `lt` (its wall-clock log time).
    pub fn state(&mut self, s: &StateRecord, lt: Timestamp) -> SceneMessages {
        let mut m = SceneMessages::default();
        let rt = s.t.as_nanos();
        let static_due = self.next_static.is_none_or(|n| rt >= n);
        if static_due {
            self.next_static = Some(rt.saturating_add(1_000_000_000));
            m.out.push((ARM_TOPIC, self.arm(lt)));
            m.out.push((WORKSPACE_TOPIC, self.workspace(lt)));
        }
        if let Some(tf) = self.transforms(s, lt) {
            m.out.push((TF_TOPIC, tf));
        }
        if self.next_scene.is_none_or(|n| rt >= n) {
            self.next_scene = Some(rt.saturating_add(SCENE_PERIOD_NS));
            if s.q.iter().all(|q| q.is_finite()) {
                let r = self.cfg.kinematics.position(&Vec2::new(s.q[0], s.q[1]));
                if self.path.len() == PATH_POINTS {
                    self.path.pop_front();
                }
                self.path.push_back([r[0], r[1]]);
            }
            // The contours move only with x_d (and their colour tells the
            // region): sent when either changed, else once a second.
            let now = (s.x_d, s.region);
            if (static_due || self.regions_sent != Some(now))
                && let Some(r) = self.regions(s, lt)
            {
                m.out.push((REGIONS_TOPIC, r));
                self.regions_sent = Some(now);
            }
            m.out.push((TARGETS_TOPIC, self.targets(s, lt)));
        }
        if self.next_path.is_none_or(|n| rt >= n) {
            self.next_path = Some(rt.saturating_add(PATH_PERIOD_NS));
            m.out.push((PATH_TOPIC, self.path_msg(lt)));
        }
        self.events(s, lt, &mut m);
        m
    }

    /// The last path and the static entities again (at the end of a run, so
    /// that the last message of every topic shows the whole run).
    pub fn last(&self, lt: Timestamp) -> SceneMessages {
        SceneMessages {
            out: vec![(PATH_TOPIC, self.path_msg(lt))],
        }
    }

    fn transforms(&self, s: &StateRecord, lt: Timestamp) -> Option<Value> {
        if !s.q.iter().all(|q| q.is_finite()) {
            return None;
        }
        let k = &self.cfg.kinematics;
        let tf = |parent: &str, child: &str, x: f64, a: f64| {
            json!({
                "timestamp": time(lt),
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": vec3(x, 0.0, 0.0),
                "rotation": rot_z(a),
            })
        };
        Some(json!({
            "transforms": [
                tf(BASE_FRAME, "link1", 0.0, s.q[0]),
                tf("link1", "link2", k.l1, s.q[1]),
                tf("link2", "end_effector", k.l2, 0.0),
            ]
        }))
    }

    fn arm(&self, lt: Timestamp) -> Value {
        let k = &self.cfg.kinematics;
        let link = color(0.55, 0.6, 0.65, 1.0);
        let joint = color(0.2, 0.22, 0.25, 1.0);
        update(vec![
            entity(
                lt,
                "link1",
                "link1",
                vec![line(0, [[0.0, 0.0, Z], [k.l1, 0.0, Z]], 0.03, link.clone())],
                vec![sphere([0.0, 0.0, Z], 0.05, joint.clone())],
                &[("what", "link 1 and joint 1")],
            ),
            entity(
                lt,
                "link2",
                "link2",
                vec![line(0, [[0.0, 0.0, Z], [k.l2, 0.0, Z]], 0.02, link)],
                vec![sphere([0.0, 0.0, Z], 0.04, joint)],
                &[("what", "link 2 and joint 2")],
            ),
            entity(
                lt,
                "end_effector",
                "end_effector",
                vec![],
                vec![sphere([0.0, 0.0, Z], 0.025, color(0.1, 0.45, 0.9, 1.0))],
                &[("what", "end effector r(q)")],
            ),
        ])
    }

    fn workspace(&self, lt: Timestamp) -> Value {
        let mut entities = Vec::new();
        if let Some(fov) = self.cfg.fov {
            entities.push(entity(
                lt,
                BASE_FRAME,
                "camera_fov",
                vec![line(1, fov.map(|c| [c[0], c[1], Z]), 0.004, color(0.3, 0.5, 1.0, 0.9))],
                vec![],
                &[("what", "the PSD camera's field of view on the table")],
            ));
        }
        if !self.cfg.trajectory.is_empty() {
            entities.push(entity(
                lt,
                BASE_FRAME,
                "desired_trajectory",
                vec![line(
                    0,
                    self.cfg.trajectory.iter().map(|p| [p[0], p[1], Z]),
                    0.002,
                    color(0.9, 0.2, 0.2, 0.5),
                )],
                vec![],
                &[("what", "the desired trajectory x_d(t)")],
            ));
        }
        update(entities)
    }

    fn regions(&self, s: &StateRecord, lt: Timestamp) -> Option<Value> {
        if !s.x_d.iter().all(|v| v.is_finite()) {
            return None;
        }
        let x_d = Vec2::new(s.x_d[0], s.x_d[1]);
        let draw = |r: &RegionFn, id: &str, what: &str, c: Value| {
            let pts = contour(r, x_d, CONTOUR_POINTS);
            entity(
                lt,
                BASE_FRAME,
                id,
                vec![line(
                    1,
                    pts.into_iter().map(|p| {
                        let q = self.cfg.to_table(p);
                        [q[0], q[1], Z]
                    }),
                    0.003,
                    c,
                )],
                vec![],
                &[("what", what), ("active_region", s.region.name())],
            )
        };
        let mut entities = vec![draw(
            &self.cfg.region,
            "f_zero",
            "f = 0: the region function (4)",
            color(0.1, 0.75, 0.3, 1.0),
        )];
        if let Some(h) = self.cfg.region_h {
            entities.push(draw(
                &h,
                "f_h_zero",
                "f_h = 0: the high-order reference region under (6)",
                color(1.0, 0.6, 0.1, 1.0),
            ));
        }
        Some(update(entities))
    }

    fn targets(&self, s: &StateRecord, lt: Timestamp) -> Value {
        let mut spheres = Vec::new();
        if s.x_d.iter().all(|v| v.is_finite()) {
            let p = self.cfg.to_table(Vec2::new(s.x_d[0], s.x_d[1]));
            spheres.push(sphere([p[0], p[1], Z], 0.02, color(0.9, 0.15, 0.15, 1.0)));
        }
        let mut entities = vec![entity(
            lt,
            BASE_FRAME,
            "desired",
            vec![],
            spheres,
            &[("what", "the desired point x_d")],
        )];
        let mut measured = Vec::new();
        if s.x_valid && s.x.iter().all(|v| v.is_finite()) {
            let p = self.cfg.to_table(Vec2::new(s.x[0], s.x[1]));
            measured.push(sphere([p[0], p[1], 2.0 * Z], 0.015, color(1.0, 0.85, 0.1, 1.0)));
        }
        entities.push(entity(
            lt,
            BASE_FRAME,
            "measured",
            vec![],
            measured,
            &[("what", "the measured position x (absent: not measured)")],
        ));
        update(entities)
    }

    fn path_msg(&self, lt: Timestamp) -> Value {
        let lines = if self.path.len() >= 2 {
            vec![line(
                0,
                self.path.iter().map(|p| [p[0], p[1], Z]),
                0.002,
                color(0.1, 0.8, 0.9, 0.9),
            )]
        } else {
            vec![]
        };
        update(vec![entity(
            lt,
            BASE_FRAME,
            "path",
            lines,
            vec![],
            &[("what", "the end effector's path r(q(t))")],
        )])
    }

    /// A security event as a `/log` warning (with authentication on, a command
    /// frame this controller did not send).
    pub fn security(&self, e: &crate::cycle::SecurityEvent, lt: Timestamp) -> SceneMessages {
        let mut m = SceneMessages::default();
        m.out.push((
            LOG_TOPIC,
            json!({
                "timestamp": time(lt),
                "level": 3,
                "message": format!(
                    "cycle {}: security: foreign command frame 0x{:03X} on the bus ({} so far), refused by the ECU without the key",
                    e.cycle, e.id, e.count
                ),
                "name": "srx-controller",
                "file": "",
                "line": 0,
            }),
        ));
        m
    }

    fn events(&mut self, s: &StateRecord, lt: Timestamp, m: &mut SceneMessages) {
        let log = |level: u8, msg: String| {
            json!({
                "timestamp": time(lt),
                "level": level,
                "message": msg,
                "name": "srx-controller",
                "file": "",
                "line": 0,
            })
        };
        const INFO: u8 = 2;
        const ERROR: u8 = 4;
        let t = s.t.as_secs_f64();
        match self.last {
            None => m.out.push((
                LOG_TOPIC,
                log(
                    INFO,
                    format!("t = {t:.3} s: safety {}, region {}", s.safety.name(), s.region.name()),
                ),
            )),
            Some((safety, region)) => {
                if safety != s.safety {
                    let level = if s.safety == crate::safety::State::Faulted {
                        ERROR
                    } else {
                        INFO
                    };
                    m.out.push((
                        LOG_TOPIC,
                        log(
                            level,
                            format!("t = {t:.3} s: safety {} -> {}", safety.name(), s.safety.name()),
                        ),
                    ));
                }
                if region != s.region {
                    m.out.push((
                        LOG_TOPIC,
                        log(
                            INFO,
                            format!("t = {t:.3} s: region {} -> {}", region.name(), s.region.name()),
                        ),
                    ));
                }
            }
        }
        if let Some(f) = &s.fault {
            m.out.push((LOG_TOPIC, log(ERROR, format!("t = {t:.3} s: fault: {f}"))));
        }
        self.last = Some((s.safety, s.region));
    }
}

/// `foxglove.Time` as a JSON-schema object.
fn time_schema(what: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "description": what,
        "properties": {
            "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
        }
    })
}

fn vec3_schema(title: &str) -> Value {
    json!({
        "type": "object",
        "title": title,
        "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } },
        "required": ["x", "y", "z"]
    })
}

fn quat_schema() -> Value {
    json!({
        "type": "object",
        "title": "foxglove.Quaternion",
        "properties": {
            "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" }, "w": { "type": "number" }
        },
        "required": ["x", "y", "z", "w"]
    })
}

fn color_schema() -> Value {
    json!({
        "type": "object",
        "title": "foxglove.Color",
        "properties": {
            "r": { "type": "number" }, "g": { "type": "number" }, "b": { "type": "number" }, "a": { "type": "number" }
        },
        "required": ["r", "g", "b", "a"]
    })
}

fn pose_schema() -> Value {
    json!({
        "type": "object",
        "title": "foxglove.Pose",
        "properties": { "position": vec3_schema("foxglove.Vector3"), "orientation": quat_schema() },
        "required": ["position", "orientation"]
    })
}

/// The JSON Schema of a scene channel's schema name (`None` for another name).
///
/// These are Foxglove's well-known schemas restricted to the fields this
/// recorder writes (Foxglove fills an absent field with its default): field
/// names, types and enum values as Foxglove defines them.
pub fn schema(name: &str) -> Option<String> {
    let v = match name {
        FRAME_TRANSFORMS => json!({
            "title": FRAME_TRANSFORMS,
            "description": "An array of FrameTransform messages",
            "type": "object",
            "properties": {
                "transforms": {
                    "type": "array",
                    "items": {
                        "title": "foxglove.FrameTransform",
                        "type": "object",
                        "properties": {
                            "timestamp": time_schema("Timestamp of transform"),
                            "parent_frame_id": { "type": "string" },
                            "child_frame_id": { "type": "string" },
                            "translation": vec3_schema("foxglove.Vector3"),
                            "rotation": quat_schema()
                        },
                        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]
                    }
                }
            },
            "required": ["transforms"]
        }),
        SCENE_UPDATE => {
            let line = json!({
                "title": "foxglove.LinePrimitive",
                "type": "object",
                "properties": {
                    "type": {
                        "title": "foxglove.LineType",
                        "oneOf": [
                            { "title": "LINE_STRIP", "const": 0 },
                            { "title": "LINE_LOOP", "const": 1 },
                            { "title": "LINE_LIST", "const": 2 }
                        ]
                    },
                    "pose": pose_schema(),
                    "thickness": { "type": "number" },
                    "scale_invisible": { "type": "boolean" },
                    "points": { "type": "array", "items": vec3_schema("foxglove.Point3") },
                    "color": color_schema(),
                    "colors": { "type": "array", "items": color_schema() },
                    "indices": { "type": "array", "items": { "type": "integer", "minimum": 0 } }
                },
                "required": ["type", "pose", "thickness", "scale_invisible", "points", "color", "colors", "indices"]
            });
            let sphere = json!({
                "title": "foxglove.SpherePrimitive",
                "type": "object",
                "properties": { "pose": pose_schema(), "size": vec3_schema("foxglove.Vector3"), "color": color_schema() },
                "required": ["pose", "size", "color"]
            });
            json!({
                "title": SCENE_UPDATE,
                "description": "An update to the entities displayed in a 3D scene",
                "type": "object",
                "properties": {
                    "deletions": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.SceneEntityDeletion",
                            "type": "object",
                            "properties": {
                                "timestamp": time_schema("Timestamp of the deletion"),
                                "type": {
                                    "title": "foxglove.SceneEntityDeletionType",
                                    "oneOf": [{ "title": "MATCHING_ID", "const": 0 }, { "title": "ALL", "const": 1 }]
                                },
                                "id": { "type": "string" }
                            },
                            "required": ["timestamp", "type", "id"]
                        }
                    },
                    "entities": {
                        "type": "array",
                        "items": {
                            "title": "foxglove.SceneEntity",
                            "type": "object",
                            "properties": {
                                "timestamp": time_schema("Timestamp of the entity"),
                                "frame_id": { "type": "string" },
                                "id": { "type": "string" },
                                "lifetime": {
                                    "type": "object",
                                    "title": "duration",
                                    "properties": {
                                        "sec": { "type": "integer" },
                                        "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
                                    }
                                },
                                "frame_locked": { "type": "boolean" },
                                "metadata": {
                                    "type": "array",
                                    "items": {
                                        "title": "foxglove.KeyValuePair",
                                        "type": "object",
                                        "properties": { "key": { "type": "string" }, "value": { "type": "string" } },
                                        "required": ["key", "value"]
                                    }
                                },
                                "spheres": { "type": "array", "items": sphere },
                                "lines": { "type": "array", "items": line }
                            },
                            "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata"]
                        }
                    }
                },
                "required": ["deletions", "entities"]
            })
        }
        LOG => json!({
            "title": LOG,
            "description": "A log message",
            "type": "object",
            "properties": {
                "timestamp": time_schema("Timestamp of log message"),
                "level": {
                    "title": "foxglove.LogLevel",
                    "oneOf": [
                        { "title": "UNKNOWN", "const": 0 },
                        { "title": "DEBUG", "const": 1 },
                        { "title": "INFO", "const": 2 },
                        { "title": "WARNING", "const": 3 },
                        { "title": "ERROR", "const": 4 },
                        { "title": "FATAL", "const": 5 }
                    ]
                },
                "message": { "type": "string" },
                "name": { "type": "string" },
                "file": { "type": "string" },
                "line": { "type": "integer", "minimum": 0 }
            },
            "required": ["timestamp", "level", "message", "name", "file", "line"]
        }),
        _ => return None,
    };
    serde_json::to_string_pretty(&v).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_contour_is_where_the_region_function_is_zero() {
        let x_d = Vec2::new(0.3, -0.2);
        for region in [
            RegionFn {
                order: 2,
                bounds: Bounds::Relative {
                    radius: Vec2::new(0.1, 0.1),
                },
            },
            RegionFn {
                order: 4,
                bounds: Bounds::Absolute {
                    lower: Vec2::new(-3.0, -2.0),
                    upper: Vec2::new(3.0, 1.0),
                },
            },
        ] {
            for p in contour(&region, x_d, 37) {
                let f = region.value(&p, &x_d);
                assert!(f.abs() < 1e-9, "f = {f} at {p:?} of {region:?}");
            }
        }
    }
}
