//! The ECU process loop ([`srx_sim_ecu::run`]) on an in-process memory bus,
//! with the test as the controller. Lockstep, so every run is the same.

use srx_arm::experiment::ExperimentSection;
use srx_arm::model::Vec2;
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, ManualClock};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::messages::{
    ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand, EcuStatus, EcuStatusFaultCode, EcuStatusState,
    EcuStatusTorqueActive, Message, PsdCameraSpotValid, Sync, TorqueCmd, TorqueCmdEnable, decode,
};
use srx_sim_ecu::config::PersonTask;
use srx_sim_ecu::{PhysicsClock, RunOptions, SimConfig, SimEcu, Truth};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

const T: f64 = 0.002;

fn config(duration_s: f64) -> SimConfig {
    SimConfig::with_experiment(ExperimentSection {
        name: "membus".into(),
        description: String::new(),
        duration_s,
        rate_hz: 1.0 / T,
    })
}

/// What the ECU answered to one Sync.
#[derive(Default)]
struct Answer {
    qd: Vec2,
    seen: bool,
    status: Option<EcuStatus>,
}

/// The test's side of the bus: a minimal controller.
struct Controller {
    ep: MemEndpoint,
    clock: ManualClock,
    k: u64,
    seq: u64,
    last_status: Option<EcuStatus>,
    stop: Arc<AtomicBool>,
    ecu: Option<JoinHandle<Truth>>,
}

impl Controller {
    fn start(cfg: SimConfig) -> Controller {
        let clock = ManualClock::new(Timestamp(0));
        let bus = MemBus::new("sim-test", Arc::new(clock.clone()));
        let ep = bus.endpoint();
        let mut ecu_ep = bus.endpoint();
        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = Arc::clone(&stop);
        let ecu = std::thread::spawn(move || {
            let mut ecu = SimEcu::new(&cfg, 1, PhysicsClock::Lockstep);
            let opts = RunOptions {
                exit_at_end: false,
                ..RunOptions::default()
            };
            srx_sim_ecu::run(&mut ecu_ep, &mut ecu, &opts, &stop2).expect("bus failed");
            ecu.truth()
        });
        Controller {
            ep,
            clock,
            k: 0,
            seq: 0,
            last_status: None,
            stop,
            ecu: Some(ecu),
        }
    }

    fn send(&mut self, f: Frame) {
        self.ep.send(&f).unwrap();
    }

    /// A controller that has sent Sync(0), reset the power-up latch and Enable.
    fn enabled(cfg: SimConfig) -> Controller {
        let mut c = Controller::start(cfg);
        c.sync();
        c.reset_power_up();
        c.command(ControllerCmdCommand::Enable);
        c
    }

    fn command(&mut self, c: ControllerCmdCommand) {
        self.command_ack(c, ControllerCmdAckFault::None);
    }

    /// A protected ControllerCmd with the next Sequence, acknowledging `ack`.
    fn command_ack(&mut self, c: ControllerCmdCommand, ack: ControllerCmdAckFault) {
        self.seq += 1;
        let f = ControllerCmd::new(c, self.seq as f64, ack)
            .unwrap()
            .sealed(self.seq)
            .to_frame();
        self.send(f);
    }

    /// The operator's reset of the ECU's power-up latch.
    fn reset_power_up(&mut self) {
        self.command_ack(ControllerCmdCommand::ResetFaults, ControllerCmdAckFault::PowerUp);
    }

    /// Send Sync(k), wait for the four samples of cycle k.
    fn sync(&mut self) -> Answer {
        let k = self.k;
        self.clock.set(Timestamp((k as f64 * T * 1e9) as u64));
        self.send(Sync::new(k as f64).unwrap().to_frame());
        self.k += 1;
        let mut a = Answer::default();
        loop {
            let tf = self
                .ep
                .recv(Duration::from_secs(10))
                .unwrap()
                .expect("the ECU went quiet");
            match decode(tf.frame.id, tf.frame.data()).unwrap() {
                Message::JointVelocity(v) => {
                    assert_eq!(v.alive_counter_raw(), k % 16);
                    a.qd = Vec2::new(v.qd1(), v.qd2());
                }
                Message::EcuStatus(s) => {
                    a.status = Some(s);
                    self.last_status = Some(s);
                }
                Message::PsdCamera(p) => {
                    assert_eq!(p.alive_counter_raw(), k % 16);
                    a.seen = p.spot_valid() == PsdCameraSpotValid::Seen;
                    // PsdCamera is the last sample of the cycle; a status may follow it.
                    if let Ok(Some(tf)) = self.ep.recv(Duration::from_millis(0)) {
                        if let Ok(Message::EcuStatus(s)) = decode(tf.frame.id, tf.frame.data()) {
                            a.status = Some(s);
                            self.last_status = Some(s);
                        }
                    }
                    return a;
                }
                _ => {}
            }
        }
    }

    fn torque(&mut self, tau: Vec2) {
        let c = TorqueCmd::new(TorqueCmdEnable::On, tau[0], tau[1])
            .unwrap()
            .sealed(self.k - 1);
        self.send(c.to_frame());
    }

    /// Stop the ECU and return its final truth.
    fn finish(mut self) -> Truth {
        self.stop.store(true, Ordering::Relaxed);
        self.ecu.take().unwrap().join().unwrap()
    }
}

#[test]
fn the_watchdog_over_the_bus_quick_stops_within_three_periods_then_latches_command_timeout() {
    let mut c = Controller::enabled(config(10.0));
    for _ in 0..100 {
        c.sync();
        c.torque(Vec2::new(1.0, 0.5));
    }
    let active = c.last_status.expect("status seen");
    assert_eq!(active.state(), EcuStatusState::Enabled);
    assert_eq!(active.torque_active(), EcuStatusTorqueActive::On);
    // Stop commanding: within three periods the ECU says QuickStop / CommandTimeout ...
    let mut stop_at = None;
    for i in 1..=3 {
        let a = c.sync();
        if let Some(s) = a.status
            && s.state() == EcuStatusState::QuickStop
        {
            assert_eq!(s.fault_code(), EcuStatusFaultCode::CommandTimeout);
            assert_eq!(s.command_timeouts_raw(), 1);
            stop_at = Some(i);
            break;
        }
    }
    assert!(stop_at.is_some(), "no quick stop within 3 periods");
    // ... and within its longest stop (0.5 s) Fault, torque off.
    let mut fault = None;
    for _ in 0..260 {
        if let Some(s) = c.sync().status
            && s.state() == EcuStatusState::Fault
        {
            fault = Some(s);
            break;
        }
    }
    let s = fault.expect("Fault after the quick stop");
    assert_eq!(s.fault_code(), EcuStatusFaultCode::CommandTimeout);
    assert_eq!(s.torque_active(), EcuStatusTorqueActive::Off);
    let truth = c.finish();
    assert_eq!(truth.world.tau_applied, Vec2::zeros());
    assert_eq!(truth.state, EcuStatusState::Fault);
}

#[test]
fn bad_commands_over_the_bus_are_counted_in_ecu_status() {
    let mut c = Controller::enabled(config(10.0));
    for i in 0..60 {
        c.sync();
        let mut cmd = TorqueCmd::new(TorqueCmdEnable::On, 0.5, 0.0).unwrap().sealed(c.k - 1);
        match i {
            10 => cmd.set_crc_raw(cmd.crc_raw() ^ 1).unwrap(),
            20 => {
                c.send(cmd.to_frame()); // the good one, then its repeat below
            }
            _ => {}
        }
        c.send(cmd.to_frame());
    }
    let s = c.last_status.expect("status seen");
    assert_eq!(s.state(), EcuStatusState::Enabled, "two E2E errors are tolerated");
    assert_eq!(
        (s.rejected_crc_raw(), s.rejected_counter_raw(), s.rejected_limit_raw()),
        (1, 1, 0)
    );
    // Over the command limit while Enabled: counted, and a stop (TorqueLimit).
    c.sync();
    let over = TorqueCmd::new(TorqueCmdEnable::On, 150.0, 0.0).unwrap().sealed(c.k - 1);
    c.send(over.to_frame());
    let mut stopped = None;
    for _ in 0..200 {
        if let Some(s) = c.sync().status
            && s.state() == EcuStatusState::Fault
        {
            stopped = Some(s);
            break;
        }
    }
    let s = stopped.expect("Fault after the over-limit command");
    assert_eq!(s.fault_code(), EcuStatusFaultCode::TorqueLimit);
    assert_eq!(s.rejected_limit_raw(), 1);
    c.finish();
}

#[test]
fn the_person_brings_the_arm_into_the_view_against_a_passive_controller() {
    let mut cfg = config(30.0);
    cfg.plant.q0_rad = [-0.5857, 1.4706]; // r = (0.45, 0.0) m, below the view
    cfg.person.task = PersonTask::PullIntoView;
    let mut c = Controller::start(cfg);
    let first = c.sync();
    assert!(!first.seen);
    c.reset_power_up();
    c.command(ControllerCmdCommand::Enable);
    // Pure joint damping: the controller gives the person nothing but resistance.
    let damping = 2.0;
    let mut seen_for = 0;
    let mut cycles = 0;
    while seen_for < 500 {
        let a = c.sync();
        c.torque(-a.qd * damping);
        seen_for = if a.seen { seen_for + 1 } else { 0 };
        cycles += 1;
        assert!(cycles < 5000, "not in view after 10 s");
    }
    let truth = c.finish();
    assert!(truth.world.in_view, "{truth:?}");
    assert_eq!(truth.state, EcuStatusState::Enabled);
    assert_eq!(truth.counters.command_timeouts, 0);
}
