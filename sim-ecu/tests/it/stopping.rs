//! How far the arm goes when the ECU must stop: the quick stop (SS1, the
//! default) against the coast of protocol 1.0 (`plant.stop = "coast"`), in the
//! two cases of issue #16: the watchdog firing while a person guides the arm
//! at about 0.26 m/s (the controller stops sending, the model person keeps
//! pulling), and a fault at a joint speed near 6 rad/s.
//!
//! The numbers: `cargo test -p srx-sim-ecu --release --test it stopping:: -- --nocapture`.

use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::messages::{
    ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand, EcuStatusFaultCode, EcuStatusState, Sync, TorqueCmd,
    TorqueCmdEnable,
};
use srx_sim_ecu::config::{PersonTask, StopMode};
use srx_sim_ecu::{PhysicsClock, SimConfig, SimEcu};

/// The longest a measurement runs after the fault \[s\].
const WINDOW_S: f64 = 3.0;
/// The tip has come to a stop below this speed \[m/s\].
const STOPPED_TIP_M_S: f64 = 0.05;
/// The tip is at rest below this speed \[m/s\] (the end of a measurement).
const REST_TIP_M_S: f64 = 0.01;

/// A lockstep controller driving the ECU directly.
struct Ctl {
    ecu: SimEcu,
    k: u64,
    seq: u64,
    t_ns: u64,
}

impl Ctl {
    fn new(cfg: &SimConfig) -> Ctl {
        let mut c = Ctl {
            ecu: SimEcu::new(cfg, 1, PhysicsClock::Lockstep),
            k: 0,
            seq: 0,
            t_ns: (cfg.period_s() * 1e9).round() as u64,
        };
        c.sync();
        c.command(ControllerCmdCommand::ResetFaults, ControllerCmdAckFault::PowerUp);
        c.command(ControllerCmdCommand::Enable, ControllerCmdAckFault::None);
        assert_eq!(c.ecu.state(), EcuStatusState::Enabled);
        c
    }
    fn feed(&mut self, f: Frame) {
        let tf = TimedFrame {
            t: Timestamp(self.k * self.t_ns),
            frame: f,
        };
        self.ecu.handle(&tf, &mut |_| {});
    }
    fn command(&mut self, c: ControllerCmdCommand, ack: ControllerCmdAckFault) {
        self.seq += 1;
        let f = ControllerCmd::new(c, self.seq as f64, ack)
            .unwrap()
            .sealed(self.seq)
            .to_frame();
        self.feed(f);
    }
    fn sync(&mut self) {
        self.feed(Sync::new(self.k as f64).unwrap().to_frame());
        self.k += 1;
    }
    fn torque(&mut self, tau: [f64; 2]) {
        let f = TorqueCmd::new(TorqueCmdEnable::On, tau[0], tau[1])
            .unwrap()
            .sealed(self.k - 1)
            .to_frame();
        self.feed(f);
    }
}

/// What one stop did, from the last command before the fault.
#[derive(Clone, Copy, Debug)]
struct Stop {
    /// Tip speed when the controller went silent \[m/s\].
    tip_speed0: f64,
    /// Largest joint speed then \[rad/s\].
    joint_speed0: f64,
    /// Time until the tip first moved slower than [`STOPPED_TIP_M_S`] \[s\];
    /// `None`: not within the window.
    stopped_after_s: Option<f64>,
    /// Path length of the tip until then \[m\].
    stop_distance_m: f64,
    /// Largest tip speed until then \[m/s\].
    stop_peak_m_s: f64,
    /// Path length of the tip until it came to rest (a person may move the
    /// unpowered arm on after the stop), or the window ended \[m\].
    distance_m: f64,
    /// Largest tip speed in that time \[m/s\].
    peak_m_s: f64,
    /// Time until the tip came to rest \[s\]; `None`: not within the window.
    rest_after_s: Option<f64>,
    /// Whether a joint reached its end stop.
    hit_end_stop: bool,
    /// The ECU's state and code at the end.
    end: (EcuStatusState, EcuStatusFaultCode),
}

/// Drive with `law` until `go_silent` says so, then send nothing more and
/// follow the tip until it rests (or [`WINDOW_S`]).
fn measure(cfg: &SimConfig, mut law: impl FnMut(&SimEcu) -> [f64; 2], go_silent: impl Fn(&SimEcu) -> bool) -> Stop {
    let mut c = Ctl::new(cfg);
    let period = cfg.period_s();
    let mut cycles = 0;
    loop {
        c.sync();
        if go_silent(&c.ecu) {
            break;
        }
        let tau = law(&c.ecu);
        c.torque(tau);
        cycles += 1;
        assert!(cycles < 20_000, "never reached the speed to measure from");
    }
    let t0 = c.ecu.truth();
    let (q_min, q_max) = (cfg.plant.q_min_rad, cfg.plant.q_max_rad);
    let mut stop = Stop {
        tip_speed0: t0.world.rd.norm(),
        joint_speed0: t0.world.qd.amax(),
        stopped_after_s: None,
        stop_distance_m: 0.0,
        stop_peak_m_s: 0.0,
        distance_m: 0.0,
        peak_m_s: 0.0,
        rest_after_s: None,
        hit_end_stop: false,
        end: (t0.state, t0.fault),
    };
    let mut last = t0.world.r;
    let steps = (WINDOW_S / period).round() as u64;
    for i in 1..=steps {
        c.sync();
        let t = c.ecu.truth();
        stop.distance_m += (t.world.r - last).norm();
        last = t.world.r;
        let v = t.world.rd.norm();
        stop.peak_m_s = stop.peak_m_s.max(v);
        stop.hit_end_stop |= (0..2).any(|j| t.world.q[j] <= q_min[j] || t.world.q[j] >= q_max[j]);
        stop.end = (t.state, t.fault);
        if stop.stopped_after_s.is_none() {
            stop.stop_distance_m = stop.distance_m;
            stop.stop_peak_m_s = stop.peak_m_s;
            if v < STOPPED_TIP_M_S {
                stop.stopped_after_s = Some(i as f64 * period);
            }
        }
        if v < REST_TIP_M_S && t.state != EcuStatusState::QuickStop {
            stop.rest_after_s = Some(i as f64 * period);
            break;
        }
    }
    stop
}

/// The coast is protocol 1.0's stop, the baseline these measurements compare
/// with: a free arm, without the dynamic brake of protocol 3.0's hold.
fn baseline_without_hold(cfg: &mut SimConfig, mode: StopMode) {
    if mode == StopMode::Coast {
        cfg.plant.hold_damping_nms_per_rad = [0.0, 0.0];
    }
}

fn guiding_config(mode: StopMode) -> SimConfig {
    let mut cfg = SimConfig::load(&srx_testkit::experiment_path("visual-tracking.toml")).unwrap();
    cfg.experiment.duration_s = 60.0;
    cfg.plant.stop = mode;
    baseline_without_hold(&mut cfg, mode);
    // A brisk pull into the view: the person moves the arm at about 0.26 m/s.
    cfg.person.task = PersonTask::PullIntoView;
    cfg.person.approach_speed_m_s = 0.3;
    cfg
}

/// The person guides a transparent arm (zero torque); the controller stops
/// sending once the tip moves at 0.26 m/s.
fn guiding(mode: StopMode) -> Stop {
    measure(
        &guiding_config(mode),
        |_| [0.0, 0.0],
        |e| e.truth().world.rd.norm() >= 0.26,
    )
}

/// No person; joint 1 is driven to 6 rad/s from near its lower limit, then
/// the controller goes silent.
fn fast(mode: StopMode) -> Stop {
    let mut cfg = SimConfig::load(&srx_testkit::experiment_path("setpoint.toml")).unwrap();
    cfg.experiment.duration_s = 60.0;
    cfg.plant.stop = mode;
    baseline_without_hold(&mut cfg, mode);
    cfg.person.task = PersonTask::None;
    cfg.plant.q0_rad = [-2.4, 1.0];
    measure(&cfg, |_| [25.0, 0.0], |e| e.truth().world.qd.amax() >= 6.0)
}

fn report(case: &str, mode: &str, s: &Stop) {
    let secs = |t: Option<f64>| t.map_or(format!("not within {WINDOW_S} s"), |t| format!("{t:.3} s"));
    eprintln!(
        "{case}, {mode}: at the fault tip {:.3} m/s, joints up to {:.2} rad/s; below {STOPPED_TIP_M_S} m/s after {} \
         and {:.3} m (peak {:.3} m/s); at rest after {} and {:.3} m in all (peak {:.3} m/s); end stop {}; ECU {:?} {:?}",
        s.tip_speed0,
        s.joint_speed0,
        secs(s.stopped_after_s),
        s.stop_distance_m,
        s.stop_peak_m_s,
        secs(s.rest_after_s),
        s.distance_m,
        s.peak_m_s,
        if s.hit_end_stop { "hit" } else { "not reached" },
        s.end.0,
        s.end.1
    );
}

#[test]
fn a_watchdog_fault_while_a_person_guides_at_a_quarter_metre_per_second_stops_the_tip_within_2_cm() {
    let quick = guiding(StopMode::Quick);
    let coast = guiding(StopMode::Coast);
    report("guiding at 0.26 m/s, watchdog", "quick stop", &quick);
    report("guiding at 0.26 m/s, watchdog", "coast", &coast);
    assert!((0.26..0.3).contains(&quick.tip_speed0), "{quick:?}");
    assert_eq!(quick.end, (EcuStatusState::Fault, EcuStatusFaultCode::CommandTimeout));
    // The quick stop: the tip never speeds up and stops within 2 cm and 0.1 s ...
    assert!(quick.stop_peak_m_s <= quick.tip_speed0 + 0.005, "{quick:?}");
    assert!(quick.stop_distance_m <= 0.02, "{quick:?}");
    assert!(quick.stopped_after_s.is_some_and(|t| t <= 0.1), "{quick:?}");
    // ... where the coast does not stop at all while the person pulls.
    assert!(
        coast.stop_distance_m > 10.0 * quick.stop_distance_m,
        "{coast:?} vs {quick:?}"
    );
    // After the stop the torque is off (Fault) and the model person, still
    // pulling, moves the arm on against the dynamic brake's hold: slowly
    // (`the_hold_after_every_kind_of_stop_lets_a_pulling_person_move_the_tip_slowly`).
    assert!(quick.peak_m_s <= 1.25 * coast.peak_m_s, "{quick:?} vs {coast:?}");
}

#[test]
fn a_fault_at_six_radians_per_second_brakes_to_rest_before_the_end_stop() {
    let quick = fast(StopMode::Quick);
    let coast = fast(StopMode::Coast);
    report("joint 1 at 6 rad/s, watchdog", "quick stop", &quick);
    report("joint 1 at 6 rad/s, watchdog", "coast", &coast);
    assert!(quick.joint_speed0 >= 6.0 && quick.joint_speed0 < 6.3, "{quick:?}");
    assert_eq!(quick.end, (EcuStatusState::Fault, EcuStatusFaultCode::CommandTimeout));
    // Joint-space braking at 20 rad/s^2: T_stop = 0.3 s, 0.9 rad on joint 1
    // (0.1 m of tip path at 0.7 m/s), plus the brake's lag.
    assert!(quick.peak_m_s <= quick.tip_speed0 * 1.02, "{quick:?}");
    assert!(quick.distance_m <= 0.15, "{quick:?}");
    assert!(quick.rest_after_s.is_some_and(|t| t <= 0.5), "{quick:?}");
    assert!(!quick.hit_end_stop, "{quick:?}");
    assert!(coast.distance_m > 5.0 * quick.distance_m, "{coast:?} vs {quick:?}");
}

#[test]
fn the_quick_stop_brakes_along_the_path() {
    // Joint-space reference qd0 (1 - t / T_stop): the joint velocity vector
    // keeps its direction, so the tip brakes near the line it was moving on
    // (the brake's lag and the links' coupling bend it a little).
    let mut cfg = SimConfig::load(&srx_testkit::experiment_path("setpoint.toml")).unwrap();
    cfg.experiment.duration_s = 60.0;
    cfg.person.task = PersonTask::None;
    cfg.plant.q0_rad = [-1.5, -1.0];
    let mut c = Ctl::new(&cfg);
    for _ in 0..150 {
        c.sync();
        c.torque([10.0, 3.0]);
    }
    for _ in 0..3 {
        c.sync(); // the watchdog fires in the third
    }
    assert_eq!(c.ecu.state(), EcuStatusState::QuickStop);
    let t0 = c.ecu.truth().world;
    let dir = t0.rd / t0.rd.norm();
    let (mut off_line, mut along) = (0.0f64, 0.0f64);
    while c.ecu.state() == EcuStatusState::QuickStop {
        c.sync();
        let d = c.ecu.truth().world.r - t0.r;
        along = d.dot(&dir);
        off_line = off_line.max((d - dir * along).norm());
    }
    eprintln!(
        "tip at {:.3} m/s: braked over {along:.3} m along its path, {off_line:.4} m off it",
        t0.rd.norm()
    );
    let q = c.ecu.truth().world.q;
    assert!(q[1] < cfg.plant.q_max_rad[1] - 0.2, "clear of the end stops: {q:?}");
    assert!(
        along > 0.0 && off_line <= 0.25 * along,
        "{off_line} m off the line over {along} m"
    );
}

/// How a stop is brought about in [`hold_after`].
#[derive(Clone, Copy, Debug, PartialEq)]
enum StopKind {
    /// The controller goes silent: the watchdog's quick stop.
    Watchdog,
    /// The watchdog with `plant.stop = "coast"`: torque off at once.
    WatchdogCoast,
    /// A QuickStop command.
    QuickStopCommand,
    /// An EmergencyStop command.
    EmergencyStop,
    /// A Disable command: torque off at once, Ready.
    Disable,
}

/// What the tip did after a stop while a person kept pulling with `pull_n`.
#[derive(Clone, Copy, Debug)]
struct Held {
    /// Tip speed when the stop began \[m/s\].
    tip_speed0: f64,
    /// The fastest the tip moved in the first 50 ms of the hold (the torque
    /// off at once catches the arm at its speed) \[m/s\].
    catch_peak_m_s: f64,
    /// The fastest the tip moved after that, while the torque was off \[m/s\].
    hold_peak_m_s: f64,
    /// How far it moved meanwhile \[m\].
    hold_distance_m: f64,
    /// Times the ECU reported motion while stopped.
    reported: u32,
    /// The ECU's state at the end.
    end: EcuStatusState,
}

/// A person pulls a transparent (zero torque) arm with up to `pull_n`
/// towards a point 0.5 m away; once the tip moves at 0.1 m/s the stop `kind`
/// comes, and the person keeps pulling for 1 s. (The measurement
/// without the hold: up to 0.54 / 1.06 / 1.34 m/s at 15 / 20 / 25 N.)
fn hold_after(kind: StopKind, pull_n: f64) -> Held {
    let mut cfg = SimConfig::load(&srx_testkit::experiment_path("visual-tracking.toml")).unwrap();
    cfg.experiment.duration_s = 60.0;
    if kind == StopKind::WatchdogCoast {
        cfg.plant.stop = StopMode::Coast;
    }
    cfg.person.task = PersonTask::PullIntoView;
    cfg.person.force_max_n = pull_n;
    cfg.person.approach_speed_m_s = 0.5;
    cfg.person.release_after_s = 1e3;
    let r0 = SimEcu::new(&cfg, 1, PhysicsClock::Lockstep).truth().world.r;
    let far = r0
        + (srx_arm::model::Vec2::new(cfg.person.intended_point_m[0], cfg.person.intended_point_m[1]) - r0).normalize()
            * 0.5;
    let mut cfg2 = cfg.clone();
    cfg2.person.intended_point_m = [far[0], far[1]];
    let mut c = Ctl::new(&cfg2);
    let mut cycles = 0;
    while c.ecu.truth().world.rd.norm() < 0.1 {
        c.sync();
        c.torque([0.0, 0.0]);
        cycles += 1;
        assert!(cycles < 5_000, "the person never got the arm moving");
    }
    let tip_speed0 = c.ecu.truth().world.rd.norm();
    match kind {
        StopKind::QuickStopCommand => c.command(ControllerCmdCommand::QuickStop, ControllerCmdAckFault::None),
        StopKind::EmergencyStop => c.command(ControllerCmdCommand::EmergencyStop, ControllerCmdAckFault::None),
        StopKind::Disable => c.command(ControllerCmdCommand::Disable, ControllerCmdAckFault::None),
        StopKind::Watchdog | StopKind::WatchdogCoast => {}
    }
    let period = cfg.period_s();
    let mut held = Held {
        tip_speed0,
        catch_peak_m_s: 0.0,
        hold_peak_m_s: 0.0,
        hold_distance_m: 0.0,
        reported: 0,
        end: c.ecu.state(),
    };
    let mut last = c.ecu.truth().world.r;
    let mut held_for_s = 0.0;
    for _ in 0..(1.0 / period).round() as u64 {
        c.sync();
        let t = c.ecu.truth();
        if c.ecu.core().dynamic_brake() {
            let v = t.world.rd.norm();
            if held_for_s < 0.05 {
                held.catch_peak_m_s = held.catch_peak_m_s.max(v);
            } else {
                held.hold_peak_m_s = held.hold_peak_m_s.max(v);
            }
            held.hold_distance_m += (t.world.r - last).norm();
            held_for_s += period;
        }
        last = t.world.r;
    }
    held.reported = c.ecu.core().motion_while_stopped();
    held.end = c.ecu.state();
    held
}

#[test]
fn the_hold_after_every_kind_of_stop_lets_a_pulling_person_move_the_tip_slowly() {
    for kind in [
        StopKind::Watchdog,
        StopKind::WatchdogCoast,
        StopKind::QuickStopCommand,
        StopKind::EmergencyStop,
        StopKind::Disable,
    ] {
        for pull in [15.0, 20.0, 25.0] {
            let h = hold_after(kind, pull);
            eprintln!("{kind:?}, {pull} N: {h:?}");
            assert!(h.tip_speed0 >= 0.1, "{kind:?} {pull} N: {h:?}");
            assert!(
                h.catch_peak_m_s <= h.tip_speed0 + 0.02,
                "{kind:?} {pull} N: the tip is flung as the torque goes off: {h:?}"
            );
            assert!(
                h.hold_peak_m_s < 0.1,
                "{kind:?} {pull} N: the person drags the held arm fast: {h:?}"
            );
            assert!(
                h.hold_distance_m > 0.01,
                "{kind:?} {pull} N: the person can still move it: {h:?}"
            );
            assert!(h.reported >= 1, "{kind:?} {pull} N: the motion is reported: {h:?}");
            assert_ne!(h.end, EcuStatusState::Enabled);
        }
    }
}
