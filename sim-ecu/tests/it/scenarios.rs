//! The shipped experiment files played through the ECU's frames with a
//! simple stand-in controller (not the paper's law: that is the
//! controller's; this one only has to do the robot's part of each story).

use srx_arm::model::{Kinematics, Vec2};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::messages::{
    ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand, EcuStatusState, Message, PsdCameraSpotValid, Sync,
    TorqueCmd, TorqueCmdEnable, decode,
};
use srx_sim_ecu::person::PersonPhase;
use srx_sim_ecu::{PhysicsClock, SimConfig, SimEcu, Truth};

#[derive(Default, Clone, Copy)]
struct Measured {
    q: Vec2,
    qd: Vec2,
    x: Option<Vec2>,
}

/// Run `cfg` for its whole duration; `law` maps what the ECU reported to a torque.
fn play(cfg: &SimConfig, mut law: impl FnMut(f64, &Measured) -> Vec2, mut watch: impl FnMut(&Truth)) -> Truth {
    let mut ecu = SimEcu::new(cfg, 3, PhysicsClock::Lockstep);
    let t_ns = (cfg.period_s() * 1e9).round() as u64;
    let cycles = (cfg.experiment.duration_s / cfg.period_s()).round() as u64;
    let mut out: Vec<Frame> = Vec::new();
    let feed = |ecu: &mut SimEcu, k: u64, f: Frame, out: &mut Vec<Frame>| {
        ecu.handle(
            &TimedFrame {
                t: Timestamp(k * t_ns),
                frame: f,
            },
            &mut |f| out.push(f),
        );
    };
    // The operator's reset of the power-up latch, then Enable.
    for (seq, c, ack) in [
        (1u64, ControllerCmdCommand::ResetFaults, ControllerCmdAckFault::PowerUp),
        (2, ControllerCmdCommand::Enable, ControllerCmdAckFault::None),
    ] {
        let f = ControllerCmd::new(c, seq as f64, ack).unwrap().sealed(seq).to_frame();
        feed(&mut ecu, 0, f, &mut out);
    }
    for k in 0..cycles {
        out.clear();
        feed(&mut ecu, k, Sync::new(k as f64).unwrap().to_frame(), &mut out);
        let mut m = Measured::default();
        for f in &out {
            match decode(f.id, f.data()).unwrap() {
                Message::JointState(j) => m.q = Vec2::new(j.q1(), j.q2()),
                Message::JointVelocity(v) => m.qd = Vec2::new(v.qd1(), v.qd2()),
                Message::PsdCamera(p) if p.spot_valid() == PsdCameraSpotValid::Seen => {
                    m.x = Some(Vec2::new(p.x1(), p.x2()))
                }
                _ => {}
            }
        }
        let tau = law(k as f64 * cfg.period_s(), &m);
        let cmd = TorqueCmd::new(TorqueCmdEnable::On, tau[0], tau[1]).unwrap().sealed(k);
        feed(&mut ecu, k, cmd.to_frame(), &mut out);
        watch(&ecu.truth());
    }
    ecu.truth()
}

fn load(name: &str) -> SimConfig {
    SimConfig::load(&srx_testkit::experiment_path(name)).unwrap()
}

#[test]
fn setpoint_robot_drives_into_the_circle_and_the_person_guides_to_the_target() {
    let cfg = load("setpoint.toml");
    let kin = Kinematics { l1: 0.35, l2: 0.25 };
    let goal = Vec2::new(-0.4, 0.2);
    let target = Vec2::new(cfg.person.target_m[0], cfg.person.target_m[1]);
    // Robot region outside the 0.1 m circle: a saturated pull toward r_d that
    // fades to zero at the circle (like the gradient of P_R-H), plus damping.
    let law = |_t: f64, m: &Measured| {
        let r = kin.position(&m.q);
        let e = goal - r;
        let f_region = (e.norm_squared() / 0.01 - 1.0).max(0.0);
        let pull = if e.norm() > 0.0 {
            e / e.norm() * (40.0 * f_region).min(15.0)
        } else {
            Vec2::zeros()
        };
        kin.jacobian(&m.q).transpose() * pull - m.qd * 1.0
    };
    let mut engaged_at = None;
    let end = play(&cfg, law, |t| {
        if engaged_at.is_none() && t.world.phase == PersonPhase::Guiding {
            engaged_at = Some((t.world.t, (t.world.r - goal).norm()));
        }
    });
    let (t_engaged, dist) = engaged_at.expect("the person never took over");
    assert!(
        dist < 0.16 && t_engaged < 15.0,
        "engaged at {t_engaged} s, {dist} m from r_d"
    );
    assert_eq!(end.state, EcuStatusState::Enabled);
    assert!(
        (end.world.r - target).norm() < 0.01,
        "ended at {:?}, target {target:?}",
        end.world.r
    );
}

#[test]
fn visual_tracking_person_brings_the_spot_into_view_and_the_robot_takes_it_from_there() {
    let cfg = load("visual-tracking.toml");
    let cam = cfg.camera.camera();
    let kin = Kinematics { l1: 0.35, l2: 0.25 };
    let x_d = Vec2::new(-1.0, 1.0);
    // Passive (damping) while the PSD sees nothing; image-space PD toward x_d once it does.
    let law = |_t: f64, m: &Measured| match m.x {
        None => -m.qd * 0.5,
        Some(x) => {
            let j = cam.joint_jacobian(&kin, &m.q);
            j.transpose() * ((x_d - x) * 2.0) - m.qd * 4.0
        }
    };
    let mut released = false;
    let end = play(&cfg, law, |t| released |= t.world.phase == PersonPhase::Released);
    assert!(released, "the person never let go");
    // A PD stand-in leaves a static error against friction and the bias torque.
    assert!(
        end.world.in_view && (end.world.x_i - x_d).norm() < 0.1,
        "{:?}",
        end.world.x_i
    );
}
