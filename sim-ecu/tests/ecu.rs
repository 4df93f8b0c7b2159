//! The ECU state machine through its pure interface: frames in, frames out.

use srx_arm::experiment::ExperimentSection;
use srx_arm::model::Vec2;
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::messages::{
    ControllerCmd, ControllerCmdCommand, EcuStatus, EcuStatusFaultCode, EcuStatusState, EcuStatusTorqueActive,
    ForceSensor, JointState, JointVelocity, PsdCamera, PsdCameraSpotValid, Sync, TorqueCmd, TorqueCmdEnable,
};
use srx_sim_ecu::{PhysicsClock, SimConfig, SimEcu};

const T_NS: u64 = 2_000_000;

fn config() -> SimConfig {
    SimConfig::with_experiment(ExperimentSection {
        name: "test".into(),
        description: String::new(),
        duration_s: 5.0,
        rate_hz: 500.0,
    })
}

/// A controller driving the ECU directly, collecting what it answers.
struct Bench {
    ecu: SimEcu,
    k: u64,
    seq: u64,
    out: Vec<Frame>,
}

impl Bench {
    fn new() -> Bench {
        Bench::with(config())
    }
    fn with(cfg: SimConfig) -> Bench {
        Bench {
            ecu: SimEcu::new(&cfg, 5, PhysicsClock::Lockstep),
            k: 0,
            seq: 0,
            out: Vec::new(),
        }
    }
    fn feed(&mut self, f: Frame) {
        let tf = TimedFrame {
            t: Timestamp(self.k * T_NS),
            frame: f,
        };
        let out = &mut self.out;
        self.ecu.handle(&tf, &mut |f| out.push(f));
    }
    /// A bench whose ECU has seen Sync(0) and then Enable.
    fn enabled() -> Bench {
        let mut b = Bench::new();
        b.sync();
        b.command(ControllerCmdCommand::Enable);
        b
    }
    fn command(&mut self, c: ControllerCmdCommand) {
        self.seq += 1;
        self.command_with_seq(c, self.seq as f64);
    }
    /// A ControllerCmd with the Sequence given (a repeat when it is the last one).
    fn command_with_seq(&mut self, c: ControllerCmdCommand, seq: f64) {
        self.feed(ControllerCmd::new(c, seq).unwrap().to_frame());
    }
    /// `cycles` cycles of Sync, each answered by a good TorqueCmd On (tau1, tau2).
    fn drive(&mut self, cycles: usize, tau1: f64, tau2: f64) {
        for _ in 0..cycles {
            self.sync();
            self.send_torque(self.torque(TorqueCmdEnable::On, tau1, tau2));
        }
    }
    /// Sync(k) for the next cycle; returns the frames it answered.
    fn sync(&mut self) -> Vec<Frame> {
        self.out.clear();
        let k = self.k;
        self.feed(Sync::new(k as f64).unwrap().to_frame());
        self.k += 1;
        std::mem::take(&mut self.out)
    }
    /// A correctly sealed command for the cycle just synced.
    fn torque(&self, enable: TorqueCmdEnable, tau1: f64, tau2: f64) -> TorqueCmd {
        TorqueCmd::new(enable, tau1, tau2).unwrap().sealed(self.k - 1)
    }
    fn send_torque(&mut self, c: TorqueCmd) {
        self.feed(c.to_frame());
    }
    /// The latest EcuStatus the ECU sent (forcing one by a state change is not
    /// needed: it answers one on every Sync 100 ms apart, and on every change).
    fn status_after(&mut self, frames: &[Frame]) -> Option<EcuStatus> {
        frames
            .iter()
            .rev()
            .find(|f| f.id == EcuStatus::ID)
            .map(|f| EcuStatus::from_frame(f).unwrap())
    }
    fn run_cycles_until_status(&mut self, mut each: impl FnMut(&mut Bench)) -> EcuStatus {
        for _ in 0..60 {
            let frames = self.sync();
            each(self);
            if let Some(s) = self.status_after(&frames) {
                return s;
            }
        }
        panic!("no EcuStatus within 60 cycles");
    }
}

#[test]
fn sync_is_answered_with_the_four_samples_in_order_sealed_with_the_cycle() {
    let mut b = Bench::new();
    for k in 0..40u64 {
        let frames = b.sync();
        let samples: Vec<&Frame> = frames.iter().filter(|f| f.id != EcuStatus::ID).collect();
        let ids: Vec<u32> = samples.iter().map(|f| f.id).collect();
        assert_eq!(ids, [JointState::ID, JointVelocity::ID, ForceSensor::ID, PsdCamera::ID]);
        let js = JointState::from_frame(samples[0]).unwrap();
        let jv = JointVelocity::from_frame(samples[1]).unwrap();
        let fs = ForceSensor::from_frame(samples[2]).unwrap();
        let psd = PsdCamera::from_frame(samples[3]).unwrap();
        assert!(js.crc_ok() && jv.crc_ok() && fs.crc_ok() && psd.crc_ok());
        for c in [
            js.alive_counter_raw(),
            jv.alive_counter_raw(),
            fs.alive_counter_raw(),
            psd.alive_counter_raw(),
        ] {
            assert_eq!(c, k % 16);
        }
    }
}

#[test]
fn lockstep_time_is_k_periods_after_the_first_sync() {
    let mut b = Bench::new();
    b.k = 1000; // the controller was already running
    for _ in 0..51 {
        b.sync();
    }
    assert!(
        (b.ecu.truth().world.t - 50.0 * 0.002).abs() < 1e-12,
        "{}",
        b.ecu.truth().world.t
    );
}

#[test]
fn status_comes_at_boot_every_100_ms_and_on_every_change() {
    let mut b = Bench::new();
    let first = b.sync();
    let s = b.status_after(&first).expect("status at boot");
    assert_eq!(s.state(), EcuStatusState::Ready);
    let mut count = 0;
    for _ in 0..500 {
        count += b.sync().iter().filter(|f| f.id == EcuStatus::ID).count();
    }
    assert_eq!(count, 10, "1 s of cycles at 500 Hz");
    b.out.clear();
    b.command(ControllerCmdCommand::Enable);
    // Lockstep: the status of a change goes out with the next Sync, ahead of
    // its samples, so its stamp never races that Sync (a deterministic bus.log).
    let next = b.sync();
    let s = b.status_after(&next).expect("status on change");
    assert_eq!(s.state(), EcuStatusState::Enabled);
    assert_eq!(next.first().map(|f| f.id), Some(EcuStatus::ID), "ahead of the samples");
}

#[test]
fn a_valid_command_is_applied_while_enabled() {
    let mut b = Bench::enabled();
    b.drive(10, 1.5, -0.5);
    b.sync();
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::new(1.5, -0.5));
    let s = b.run_cycles_until_status(|b| {
        let c = b.torque(TorqueCmdEnable::On, 1.5, -0.5);
        b.send_torque(c);
    });
    assert_eq!(s.state(), EcuStatusState::Enabled);
    assert_eq!(s.torque_active(), EcuStatusTorqueActive::On);
    assert_eq!(
        s.rejected_crc_raw() + s.rejected_counter_raw() + s.rejected_limit_raw(),
        0
    );
}

#[test]
fn bad_commands_are_rejected_and_counted() {
    let mut b = Bench::enabled();
    b.drive(1, 1.0, 1.0);

    // Wrong CRC.
    b.sync();
    let mut bad = b.torque(TorqueCmdEnable::On, 5.0, 5.0);
    bad.set_crc_raw(bad.crc_raw() ^ 0x5A).unwrap();
    b.send_torque(bad);
    // A second, correct one for the same cycle is fine (the first was never accepted) ...
    b.send_torque(b.torque(TorqueCmdEnable::On, 2.0, 2.0));
    // ... but a repeat of it is not.
    b.send_torque(b.torque(TorqueCmdEnable::On, 3.0, 3.0));
    // A counter from another cycle.
    let mut stale = TorqueCmd::new(TorqueCmdEnable::On, 4.0, 4.0).unwrap();
    stale.seal(b.k - 2);
    b.send_torque(stale);
    // Over the limit.
    b.sync();
    b.send_torque(b.torque(TorqueCmdEnable::On, 150.0, 0.0));
    // Truncated.
    b.feed(Frame::new(TorqueCmd::ID, &[0, 0, 0]).unwrap());
    b.sync();
    assert_eq!(
        b.ecu.truth().world.tau_applied,
        Vec2::new(2.0, 2.0),
        "only the good command was applied"
    );

    let c = b.ecu.truth().counters;
    assert_eq!((c.rejected_crc, c.rejected_counter, c.rejected_limit), (2, 2, 1));
    let s = b.run_cycles_until_status(|b| {
        let c = b.torque(TorqueCmdEnable::On, 2.0, 2.0);
        b.send_torque(c);
    });
    assert_eq!(s.rejected_crc_raw(), 2);
    assert_eq!(s.rejected_counter_raw(), 2);
    assert_eq!(s.rejected_limit_raw(), 1);
    assert_eq!(s.rejected_state_raw(), 0);
}

#[test]
fn torque_before_enabling_is_refused_and_counted() {
    let mut b = Bench::new();
    b.drive(3, 1.0, 0.0);
    b.sync();
    let t = b.ecu.truth();
    assert_eq!(t.world.tau_applied, Vec2::zeros());
    assert_eq!(t.counters.rejected_state, 3);
}

#[test]
fn the_watchdog_drops_the_torque_after_three_silent_periods() {
    let mut b = Bench::enabled();
    b.drive(5, 2.0, 1.0);
    // Cycle j was the last one commanded; j+1 and j+2 pass with the torque held.
    for _ in 0..2 {
        b.sync();
        assert_eq!(b.ecu.truth().world.tau_applied, Vec2::new(2.0, 1.0));
        assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
    }
    // At j+3 the watchdog has fired.
    let frames = b.sync();
    let t = b.ecu.truth();
    assert_eq!(t.state, EcuStatusState::Fault);
    assert_eq!(t.fault, EcuStatusFaultCode::CommandTimeout);
    assert_eq!(t.world.tau_applied, Vec2::zeros());
    let s = b.status_after(&frames).expect("status on the fault");
    assert_eq!(s.state(), EcuStatusState::Fault);
    assert_eq!(s.fault_code(), EcuStatusFaultCode::CommandTimeout);
    assert_eq!(s.command_timeouts_raw(), 1);
    // Commands are refused until the fault is reset and the ECU enabled again.
    b.send_torque(b.torque(TorqueCmdEnable::On, 2.0, 1.0));
    assert_eq!(b.ecu.truth().counters.rejected_state, 1);
    b.command(ControllerCmdCommand::ResetFaults);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready);
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
}

#[test]
fn emergency_stop_needs_a_reset_and_repeated_commands_are_ignored() {
    let mut b = Bench::enabled();
    b.drive(1, 2.0, 1.0);
    b.command(ControllerCmdCommand::EmergencyStop);
    let t = b.ecu.truth();
    assert_eq!(
        (t.state, t.fault),
        (EcuStatusState::Estop, EcuStatusFaultCode::EmergencyStop)
    );
    b.sync();
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::zeros());
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Estop, "enable does not leave Estop");
    b.command(ControllerCmdCommand::ResetFaults);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready);
    // The same Sequence again is a repeat, not a new request.
    b.command_with_seq(ControllerCmdCommand::Enable, 77.0);
    b.command(ControllerCmdCommand::Disable);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready);
    b.command_with_seq(ControllerCmdCommand::Enable, 77.0);
    b.command_with_seq(ControllerCmdCommand::Enable, 77.0);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
    b.command_with_seq(ControllerCmdCommand::Disable, 77.0);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled, "a repeat is ignored");
}

#[test]
fn lockstep_runs_are_reproduced_by_their_seed() {
    let run = |seed: u64| {
        let mut cfg = config();
        cfg.person.task = srx_sim_ecu::config::PersonTask::PullIntoView;
        cfg.plant.q0_rad = [-0.5857, 1.4706];
        let mut b = Bench::with(cfg.clone());
        b.ecu = SimEcu::new(&cfg, seed, PhysicsClock::Lockstep);
        let mut all = Vec::new();
        for _ in 0..1500 {
            all.extend(b.sync());
        }
        all
    };
    let a = run(9);
    assert_eq!(a, run(9));
    assert_ne!(a, run(10), "the noise depends on the seed");
    // The person pulled the spot into view.
    assert!(
        a.iter().any(
            |f| f.id == PsdCamera::ID && PsdCamera::from_frame(f).unwrap().spot_valid() == PsdCameraSpotValid::Seen
        )
    );
}

#[test]
fn realtime_physics_follows_the_bus_clock_and_the_watchdog_fires_in_time() {
    let mut ecu = SimEcu::new(&config(), 5, PhysicsClock::Realtime);
    let mut out = Vec::new();
    let t0 = 1_700_000_000_000_000_000u64; // wall time in ns, as SocketCAN stamps
    let at = |ns: u64, f: Frame| TimedFrame {
        t: Timestamp(t0 + ns),
        frame: f,
    };
    ecu.poll(Timestamp(t0), &mut |f| out.push(f));
    assert_eq!(ecu.truth().world.t, 0.0, "no physics before the first Sync");
    ecu.handle(&at(0, Sync::new(7.0).unwrap().to_frame()), &mut |f| out.push(f));
    ecu.poll(Timestamp(t0 + 500_000_000), &mut |f| out.push(f));
    assert!((ecu.truth().world.t - 0.5).abs() < 1e-3, "{}", ecu.truth().world.t);

    let cmd = |k: u64| {
        TorqueCmd::new(TorqueCmdEnable::On, 1.0, 0.0)
            .unwrap()
            .sealed(k)
            .to_frame()
    };
    ecu.handle(
        &at(
            500_000_000,
            ControllerCmd::new(ControllerCmdCommand::Enable, 1.0)
                .unwrap()
                .to_frame(),
        ),
        &mut |f| out.push(f),
    );
    ecu.handle(&at(500_100_000, Sync::new(8.0).unwrap().to_frame()), &mut |f| {
        out.push(f)
    });
    ecu.handle(&at(500_300_000, cmd(8)), &mut |f| out.push(f));
    assert_eq!(ecu.truth().world.tau_applied, Vec2::new(1.0, 0.0));
    // 3 periods (6 ms) after the command, the watchdog has fired.
    ecu.poll(Timestamp(t0 + 505_000_000), &mut |f| out.push(f));
    assert_eq!(ecu.state(), EcuStatusState::Enabled);
    ecu.poll(Timestamp(t0 + 506_400_000), &mut |f| out.push(f));
    assert_eq!(ecu.truth().fault, EcuStatusFaultCode::CommandTimeout);
    assert_eq!(ecu.truth().world.tau_applied, Vec2::zeros());
    // Status frames: at boot, one (not a burst) at the poll 500 ms later, on enable, on the fault.
    let n = out.iter().filter(|f| f.id == EcuStatus::ID).count();
    assert_eq!(n, 4, "{n}");
}
