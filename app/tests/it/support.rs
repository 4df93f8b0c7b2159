//! What several of the modules share: shipped experiments cut short, a
//! record sink that keeps the loop's states, and a lockstep rig in which the
//! test's hand guides the simulated arm.

use srx_app::demo::{self, BuiltinExperiment};
use srx_arm::model::{Kinematics, Vec2};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{self, ClockMode, CycleRecord, FrameDir, RecordSink, RunResult};
use srx_controller::paper_law::PaperLaw;
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, SystemClock};
use srx_driver::frame::{Frame, Timestamp};
use srx_sim_ecu::hand::{HandInput, RemoteHand};
use srx_sim_ecu::{PhysicsClock, RunOptions, SimConfig, SimEcu};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The demo's shipped experiment `name`.
pub fn shipped(name: &str) -> BuiltinExperiment {
    *demo::EXPERIMENTS
        .iter()
        .find(|e| e.name == name)
        .unwrap_or_else(|| panic!("no shipped experiment {name}"))
}

/// `base` with `experiment.duration_s` replaced by `duration_s` and then
/// `edit` applied to its TOML (comments are lost, values kept).
pub fn edited(base: BuiltinExperiment, duration_s: f64, edit: impl FnOnce(&mut toml::Table)) -> BuiltinExperiment {
    let mut t: toml::Table = toml::from_str(base.text).expect("toml");
    t["experiment"]
        .as_table_mut()
        .expect("[experiment]")
        .insert("duration_s".into(), toml::Value::Float(duration_s));
    edit(&mut t);
    BuiltinExperiment {
        text: Box::leak(toml::to_string(&t).expect("toml").into_boxed_str()),
        ..base
    }
}

/// `base` with `experiment.duration_s` replaced by `duration_s`.
pub fn shortened(base: BuiltinExperiment, duration_s: f64) -> BuiltinExperiment {
    edited(base, duration_s, |_| {})
}

/// A record sink that keeps every cycle's state record (and no frames).
#[derive(Default)]
pub struct KeptStates {
    pub states: Vec<CycleRecord>,
}

impl RecordSink for KeptStates {
    fn frame(&mut self, _dir: FrameDir, _t: Timestamp, _frame: &Frame) {}
    fn state(&mut self, rec: &CycleRecord) {
        self.states.push(*rec);
    }
}

/// A lockstep run of the controller's loop against the simulated ECU on an
/// in-process bus, the shipped person replaced by a hand the test drives
/// (`with_hand`) through the bus adapter `wrap` builds.
pub struct HandRig {
    pub cfg: ControllerConfig,
    pub sim: SimConfig,
    pub bus: MemBus,
    pub hand: Arc<HandInput>,
}

impl HandRig {
    /// The experiment `text` cut to `seconds`, named `name` in its errors.
    pub fn new(name: &str, text: &str, seconds: f64) -> HandRig {
        let file = Path::new(name);
        let mut cfg = ControllerConfig::parse(text, file).unwrap_or_else(|e| panic!("{e}"));
        let mut sim = SimConfig::parse(text, file).unwrap_or_else(|e| panic!("{e}"));
        cfg.experiment.duration_s = seconds;
        sim.experiment.duration_s = seconds;
        HandRig {
            cfg,
            sim,
            bus: MemBus::with_queue_len(name, Arc::new(SystemClock), 1 << 16),
            hand: Arc::new(HandInput::default()),
        }
    }

    /// Runs the loop over the bus `wrap` makes of a controller endpoint and
    /// the hand; the simulated ECU takes the hand in place of its model
    /// person when `with_hand`. Returns the loop's result, its states and
    /// the bus adapter (what it saw on the way).
    pub fn run<B: Bus>(
        self,
        with_hand: bool,
        wrap: impl FnOnce(MemEndpoint, Arc<HandInput>) -> B,
    ) -> (RunResult, Vec<CycleRecord>, ControllerConfig, B) {
        let HandRig { cfg, sim, bus, hand } = self;
        let mut ecu = SimEcu::new(&sim, 1, PhysicsClock::Lockstep);
        if with_hand {
            let p = &sim.person;
            ecu.world_mut().set_remote_hand(RemoteHand::new(
                hand.clone(),
                p.stiffness_n_per_m,
                p.damping_ns_per_m,
                p.force_max_n,
            ));
        }
        let mut ecu_ep = bus.endpoint();
        let quit = Arc::new(AtomicBool::new(false));
        let ecu_quit = quit.clone();
        let ecu_thread = std::thread::spawn(move || {
            let opts = RunOptions {
                exit_at_end: false,
                ..RunOptions::default()
            };
            srx_sim_ecu::run(&mut ecu_ep, &mut ecu, &opts, &ecu_quit)
        });
        let mut ctl = wrap(bus.endpoint(), hand);
        let mut law = PaperLaw::new(cfg.law().expect("the law"));
        let mut keep = KeptStates::default();
        let stop = AtomicBool::new(false);
        let mut loop_cfg = cfg.loop_config(ClockMode::Lockstep, false);
        loop_cfg.confirmed = true; // the test confirms enabling for the operator
        let result = cycle::run(&mut ctl, &mut law, &mut keep, cfg.safety_limits(), &loop_cfg, &stop);
        quit.store(true, Ordering::Relaxed);
        let _ = ecu_thread.join();
        (result, keep.states, cfg, ctl)
    }
}

/// The tip speed |J_r(q) qdot| (1) the controller saw in a cycle \[m/s\].
pub fn tip_speed(cfg: &ControllerConfig, s: &CycleRecord) -> f64 {
    let kin = Kinematics {
        l1: cfg.controller.arm.l1,
        l2: cfg.controller.arm.l2,
    };
    let q = Vec2::new(s.inputs.q[0], s.inputs.q[1]);
    let qd = Vec2::new(s.inputs.qd[0], s.inputs.qd[1]);
    (kin.jacobian(&q) * qd).norm()
}

/// The acceptance criteria of `srx_app::acceptance` that a run of the first
/// seconds of an experiment can be held to: all but those that judge a
/// full run's end (experiment 1's settling within 5 s of the entry and its
/// last 10 s; experiment 2's final error).
pub const PREFIX_CRITERIA: [&str; 5] = ["completed", "clean", "entered", "lyapunov", "passive"];

/// Runs `exp` cut to `duration_s` in lockstep and returns the criteria of
/// [`PREFIX_CRITERIA`] that apply to its scenario and that it fails, with
/// the summary (for the message).
pub fn prefix_acceptance(exp: BuiltinExperiment, duration_s: f64, tag: &str) -> (Vec<&'static str>, demo::Summary) {
    let short = shortened(exp, duration_s);
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("prefix")
        .join(tag);
    let _ = std::fs::remove_dir_all(&dir);
    let s = demo::run_experiment(&short, &dir, 1, std::sync::Arc::new(demo::Progress::default()))
        .unwrap_or_else(|e| panic!("{}: {e}", exp.name));
    let cfg = ControllerConfig::parse(short.text, std::path::Path::new(short.file)).expect("config");
    let scenario = cfg.law().expect("law").params().scenario;
    let expected = demo::total_cycles(&short).expect("cycles");
    let failed = srx_app::acceptance::evaluate(&s, scenario, expected)
        .into_iter()
        .filter(|c| PREFIX_CRITERIA.contains(&c.name) && !c.pass)
        .map(|c| c.name)
        .collect();
    (failed, s)
}
