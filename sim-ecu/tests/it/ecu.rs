//! The ECU state machine through its pure interface: frames in, frames out.

use srx_arm::experiment::ExperimentSection;
use srx_arm::model::Vec2;
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::messages::{
    ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand, EcuStatus, EcuStatusAtRest, EcuStatusFaultCode,
    EcuStatusState, EcuStatusTorqueActive, ForceSensor, JointState, JointVelocity, PsdCamera, PsdCameraSpotValid, Sync,
    TorqueCmd, TorqueCmdEnable,
};
use srx_driver::secoc::{self, Authenticator, Key};
use srx_sim_ecu::config::StopMode;
use srx_sim_ecu::{PhysicsClock, SimConfig, SimEcu};

const T_NS: u64 = 2_000_000;

/// The key of the authenticated benches.
const KEY: Key = Key::from_bytes([0x5A; 16]);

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
    /// With a key: commands are signed (SecOC-style), the ECU authenticates.
    auth: Option<Authenticator>,
}

/// A protected ControllerCmd (protocol 2.0).
fn cmd_frame(c: ControllerCmdCommand, seq: u64, ack: EcuStatusFaultCode) -> Frame {
    ControllerCmd::new(c, seq as f64, ControllerCmdAckFault::from_raw(ack.to_raw()))
        .unwrap()
        .sealed(seq)
        .to_frame()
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
            auth: None,
        }
    }
    /// A bench whose ECU and controller share `KEY`.
    fn keyed() -> Bench {
        let mut b = Bench::with(config());
        b.ecu = b.ecu.with_key(&KEY);
        b.auth = Some(Authenticator::new(&KEY));
        b
    }
    /// Asserts the ECU's state and latched fault code.
    #[track_caller]
    fn assert_status(&self, state: EcuStatusState, fault: EcuStatusFaultCode) {
        assert_eq!((self.ecu.state(), self.ecu.fault()), (state, fault));
    }
    fn feed(&mut self, f: Frame) {
        let tf = TimedFrame {
            t: Timestamp(self.k * T_NS),
            frame: f,
        };
        let out = &mut self.out;
        self.ecu.handle(&tf, &mut |f| out.push(f));
    }
    /// A bench whose ECU has seen Sync(0) and the operator's reset of the
    /// power-up latch: Ready.
    fn ready_with(cfg: SimConfig) -> Bench {
        let mut b = Bench::with(cfg);
        b.sync();
        b.assert_status(EcuStatusState::Fault, EcuStatusFaultCode::PowerUp);
        b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
        assert_eq!(b.ecu.state(), EcuStatusState::Ready);
        b
    }
    fn ready() -> Bench {
        Bench::ready_with(config())
    }
    /// A bench whose ECU is Ready and then got Enable.
    fn enabled() -> Bench {
        Bench::enabled_with(config())
    }
    fn enabled_with(cfg: SimConfig) -> Bench {
        let mut b = Bench::ready_with(cfg);
        b.command(ControllerCmdCommand::Enable);
        assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
        b
    }
    /// A new command (next Sequence), AckFault None.
    fn command(&mut self, c: ControllerCmdCommand) {
        self.command_ack(c, EcuStatusFaultCode::None);
    }
    /// A new command (next Sequence) acknowledging `ack`.
    fn command_ack(&mut self, c: ControllerCmdCommand, ack: EcuStatusFaultCode) {
        self.seq += 1;
        let mut f = cmd_frame(c, self.seq, ack);
        if let Some(a) = &self.auth {
            a.sign_frame(&secoc::CONTROLLER_CMD, &mut f, self.seq as u32).unwrap();
        }
        self.feed(f);
    }
    /// A ControllerCmd with the Sequence given (a repeat when it is the last one).
    fn command_with_seq(&mut self, c: ControllerCmdCommand, seq: u64) {
        self.feed(cmd_frame(c, seq, EcuStatusFaultCode::None));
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
        let mut f = c.to_frame();
        if let Some(a) = &self.auth {
            a.sign_frame(&secoc::TORQUE_CMD, &mut f, (self.k - 1) as u32).unwrap();
        }
        self.feed(f);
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

/// The torque echo of a cycle's frames: JointState.TauEcho1, JointVelocity.TauEcho2.
fn echo_of(frames: &[Frame]) -> (f64, f64) {
    let js = JointState::from_frame(frames.iter().find(|f| f.id == JointState::ID).unwrap()).unwrap();
    let jv = JointVelocity::from_frame(frames.iter().find(|f| f.id == JointVelocity::ID).unwrap()).unwrap();
    (js.tau_echo1(), jv.tau_echo2())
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
    assert_eq!(s.state(), EcuStatusState::Fault);
    let mut count = 0;
    for _ in 0..500 {
        count += b.sync().iter().filter(|f| f.id == EcuStatus::ID).count();
    }
    assert_eq!(count, 10, "1 s of cycles at 500 Hz");
    b.out.clear();
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
    // Lockstep: the status of a change goes out with the next Sync, ahead of
    // its samples, so its stamp never races that Sync (a deterministic bus.log).
    let next = b.sync();
    let s = b.status_after(&next).expect("status on change");
    assert_eq!(s.state(), EcuStatusState::Ready);
    assert_eq!(next.first().map(|f| f.id), Some(EcuStatus::ID), "ahead of the samples");
    b.command(ControllerCmdCommand::Enable);
    let next = b.sync();
    assert_eq!(b.status_after(&next).map(|s| s.state()), Some(EcuStatusState::Enabled));
}

#[test]
fn power_up_is_a_latched_fault_until_a_reset_that_acknowledges_it() {
    let mut b = Bench::new();
    let first = b.sync();
    let s = b.status_after(&first).expect("status at boot");
    assert_eq!(
        (s.state(), s.fault_code()),
        (EcuStatusState::Fault, EcuStatusFaultCode::PowerUp)
    );
    // Enable is refused: a power-up never enables by itself.
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Fault);
    // A reset that acknowledges another code (or none) is refused.
    b.command(ControllerCmdCommand::ResetFaults);
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::CommandTimeout);
    b.assert_status(EcuStatusState::Fault, EcuStatusFaultCode::PowerUp);
    assert_eq!(b.ecu.truth().counters.rejected_state, 3);
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
    b.assert_status(EcuStatusState::Ready, EcuStatusFaultCode::None);
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
}

#[test]
fn ecu_status_is_sealed_with_its_own_counter_and_reports_at_rest() {
    let mut b = Bench::new();
    let mut statuses = Vec::new();
    for _ in 0..300 {
        statuses.extend(
            b.sync()
                .into_iter()
                .filter(|f| f.id == EcuStatus::ID)
                .map(|f| EcuStatus::from_frame(&f).unwrap()),
        );
        if b.k == 100 {
            b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
        }
    }
    assert!(statuses.len() >= 6);
    for (n, s) in statuses.iter().enumerate() {
        assert!(s.crc_ok(), "status {n}");
        assert_eq!(s.alive_counter_raw(), n as u64 % 16, "+1 per status sent");
        assert_eq!(s.at_rest(), EcuStatusAtRest::AtRest);
    }
    // Moving: AtRest says so.
    let mut b = Bench::ready();
    b.ecu
        .world_mut()
        .plant_mut()
        .set_state(Vec2::new(0.0, 1.0), Vec2::new(1.0, 0.0));
    b.command(ControllerCmdCommand::Enable); // refused: moving; its change-less status is the periodic one
    let s = b.run_cycles_until_status(|_| {});
    assert_eq!(s.at_rest(), EcuStatusAtRest::Moving);
    assert!(!b.ecu.truth().at_rest);
}

#[test]
fn a_controller_cmd_with_a_bad_crc_length_or_reserved_is_rejected_and_counted() {
    let mut b = Bench::ready();
    let good = cmd_frame(ControllerCmdCommand::Enable, 50, EcuStatusFaultCode::None);
    // Wrong CRC.
    let mut d = [0u8; 8];
    d.copy_from_slice(good.data());
    d[0] ^= 0x21;
    b.feed(Frame::new(ControllerCmd::ID, &d).unwrap());
    // Mac not 0 at an ECU without a key, sealed (the CRC right).
    let mut m = ControllerCmd::new(ControllerCmdCommand::Enable, 51.0, ControllerCmdAckFault::None).unwrap();
    m.set_mac_raw(1).unwrap();
    m.seal(51);
    b.feed(m.to_frame());
    // The old 2-byte layout of protocol 1.0.
    b.feed(Frame::new(ControllerCmd::ID, &[1, 52]).unwrap());
    // AliveCounter not Sequence mod 16.
    b.feed(
        ControllerCmd::new(ControllerCmdCommand::Enable, 53.0, ControllerCmdAckFault::None)
            .unwrap()
            .sealed(54)
            .to_frame(),
    );
    assert_eq!(b.ecu.state(), EcuStatusState::Ready, "none of them enabled");
    let c = b.ecu.truth().counters;
    assert_eq!((c.rejected_crc, c.rejected_counter), (3, 1));
    let s = b.run_cycles_until_status(|_| {});
    assert_eq!((s.rejected_crc_raw(), s.rejected_counter_raw()), (3, 1));
    // The good one still works.
    b.feed(good);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
}

#[test]
fn a_repeated_command_is_dropped_but_an_emergency_stop_never_is() {
    // The dropped-E-stop probe of protocol 1.0: EmergencyStop with the same
    // Sequence as the Enable before it must stop the arm.
    let mut b = Bench::ready();
    b.command_with_seq(ControllerCmdCommand::Enable, 77);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
    b.drive(3, 2.0, 1.0);
    b.command_with_seq(ControllerCmdCommand::EmergencyStop, 77);
    assert_ne!(b.ecu.state(), EcuStatusState::Enabled, "the E-stop was acted on");
    for _ in 0..300 {
        b.sync();
    }
    b.assert_status(EcuStatusState::Estop, EcuStatusFaultCode::EmergencyStop);
    // And once more, with the very same frame: still Estop, no change.
    b.command_with_seq(ControllerCmdCommand::EmergencyStop, 77);
    assert_eq!(b.ecu.state(), EcuStatusState::Estop);

    // Other commands: a repeat (same Command, same Sequence) is dropped.
    let mut b = Bench::ready();
    b.command_with_seq(ControllerCmdCommand::Enable, 9);
    b.command_with_seq(ControllerCmdCommand::Disable, 10);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready);
    b.command_with_seq(ControllerCmdCommand::Disable, 10);
    b.command_with_seq(ControllerCmdCommand::Enable, 10);
    assert_eq!(
        b.ecu.state(),
        EcuStatusState::Enabled,
        "another command with that Sequence is new"
    );
    b.command_with_seq(ControllerCmdCommand::Enable, 10);
    assert_eq!(
        b.ecu.truth().counters.rejected_state,
        0,
        "the repeat was dropped, not refused"
    );
    // A QuickStop is never dropped either.
    b.command_with_seq(ControllerCmdCommand::QuickStop, 10);
    assert_eq!(b.ecu.state(), EcuStatusState::QuickStop);
}

#[test]
fn enable_while_moving_or_outside_ready_is_refused_and_counted() {
    let mut b = Bench::ready();
    b.ecu
        .world_mut()
        .plant_mut()
        .set_state(Vec2::new(0.0, 1.0), Vec2::new(0.5, 0.0));
    b.sync();
    b.sync();
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready, "moving: no Enable");
    assert_eq!(b.ecu.truth().counters.rejected_state, 1);
    // Once friction has brought it to rest, Enable is accepted.
    for _ in 0..3000 {
        b.sync();
        if b.ecu.at_rest() {
            break;
        }
    }
    assert!(b.ecu.at_rest());
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
    // Enable while Enabled (a new Sequence) is refused too.
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.truth().counters.rejected_state, 2);
}

#[test]
fn disable_turns_the_torque_off_at_once_and_returns_to_ready() {
    let mut b = Bench::enabled();
    b.drive(5, 3.0, 1.0);
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::new(3.0, 1.0));
    b.command(ControllerCmdCommand::Disable);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready);
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::zeros());
}

#[test]
fn a_valid_command_is_applied_while_enabled_and_echoed_after_saturation() {
    let mut b = Bench::enabled();
    b.drive(10, 1.5, -0.5);
    let frames = b.sync();
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::new(1.5, -0.5));
    assert_eq!(echo_of(&frames), (1.5, -0.5), "echo(k) is the command of k-1");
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
    // 80 N m is within the command limit (100) but over the amplifiers' 60:
    // the echo says what is applied.
    b.sync();
    let c = b.torque(TorqueCmdEnable::On, 80.0, -40.0);
    b.send_torque(c);
    let frames = b.sync();
    assert_eq!(echo_of(&frames), (60.0, -30.0));
    // Not enabled: the echo is zero.
    b.command(ControllerCmdCommand::Disable);
    let frames = b.sync();
    assert_eq!(echo_of(&frames), (0.0, 0.0));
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
    // Truncated.
    b.sync();
    b.feed(Frame::new(TorqueCmd::ID, &[0, 0, 0]).unwrap());
    b.sync();
    assert_eq!(
        b.ecu.truth().world.tau_applied,
        Vec2::new(2.0, 2.0),
        "only the good command was applied"
    );

    let c = b.ecu.truth().counters;
    assert_eq!((c.rejected_crc, c.rejected_counter, c.rejected_limit), (2, 2, 0));
    let s = b.run_cycles_until_status(|b| {
        let c = b.torque(TorqueCmdEnable::On, 2.0, 2.0);
        b.send_torque(c);
    });
    assert_eq!(s.rejected_crc_raw(), 2);
    assert_eq!(s.rejected_counter_raw(), 2);
    assert_eq!(s.rejected_state_raw(), 0);
    assert_ne!(
        s.fault_code(),
        EcuStatusFaultCode::E2eError,
        "four E2E errors are tolerated"
    );
    // Over the limit: counted, and a stop (TorqueLimit), never applied.
    let mut b = Bench::enabled();
    b.drive(1, 1.0, 1.0);
    b.sync();
    b.send_torque(b.torque(TorqueCmdEnable::On, 150.0, 0.0));
    let t = b.ecu.truth();
    assert_eq!(t.counters.rejected_limit, 1);
    assert_eq!(t.fault, EcuStatusFaultCode::TorqueLimit);
    assert!(matches!(t.state, EcuStatusState::QuickStop | EcuStatusState::Fault));
    assert!(t.world.tau_applied.x.abs() <= 60.0 && t.world.tau_applied.x != 150.0);
}

#[test]
fn torque_before_enabling_is_refused_and_counted() {
    let mut b = Bench::ready();
    b.drive(3, 1.0, 0.0);
    b.sync();
    let t = b.ecu.truth();
    assert_eq!(t.world.tau_applied, Vec2::zeros());
    assert_eq!(t.counters.rejected_state, 3);
}

/// Drives the arm up to speed with `tau`, then stops commanding; returns the
/// bench in the cycle the watchdog fired.
fn moving_then_silent(cfg: SimConfig, cycles: usize, tau: [f64; 2]) -> Bench {
    let mut b = Bench::enabled_with(cfg);
    b.drive(cycles, tau[0], tau[1]);
    for _ in 0..3 {
        b.sync();
    }
    b
}

#[test]
fn the_watchdog_quick_stops_after_three_silent_periods_then_faults() {
    let mut b = Bench::enabled();
    b.drive(5, 2.0, 1.0);
    // Cycle j was the last one commanded; j+1 and j+2 pass with the torque held.
    for _ in 0..2 {
        b.sync();
        assert_eq!(b.ecu.truth().world.tau_applied, Vec2::new(2.0, 1.0));
        assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
    }
    // At j+3 the watchdog has fired: braking, the command no longer applied.
    let frames = b.sync();
    let t = b.ecu.truth();
    assert_eq!(
        (t.state, t.fault),
        (EcuStatusState::QuickStop, EcuStatusFaultCode::CommandTimeout)
    );
    let s = b.status_after(&frames).expect("status on the watchdog");
    assert_eq!(s.state(), EcuStatusState::QuickStop);
    assert_eq!(s.command_timeouts_raw(), 1);
    // The braking torque opposes the motion (from the next cycle: the
    // reference starts at the speed the encoders read).
    b.sync();
    let t = b.ecu.truth();
    let qd = t.world.qd;
    assert!(
        t.world.tau_applied.dot(&qd) < 0.0,
        "{:?} against {qd:?}",
        t.world.tau_applied
    );
    // TorqueCmds are not applied while braking.
    b.send_torque(b.torque(TorqueCmdEnable::On, 2.0, 1.0));
    assert_eq!(b.ecu.truth().counters.rejected_state, 1);
    // A reset is refused in QuickStop.
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::CommandTimeout);
    assert_eq!(b.ecu.state(), EcuStatusState::QuickStop);
    // It ends at rest, torque off, latched in Fault CommandTimeout.
    let mut frames = Vec::new();
    for _ in 0..300 {
        frames.extend(b.sync());
    }
    let t = b.ecu.truth();
    assert_eq!(
        (t.state, t.fault),
        (EcuStatusState::Fault, EcuStatusFaultCode::CommandTimeout)
    );
    assert_eq!(t.world.tau_applied, Vec2::zeros());
    assert!(t.at_rest);
    let last = b.status_after(&frames).unwrap();
    assert_eq!(
        (last.state(), last.torque_active()),
        (EcuStatusState::Fault, EcuStatusTorqueActive::Off)
    );
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::CommandTimeout);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready);
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
}

#[test]
fn a_quick_stop_command_brakes_to_rest_then_latches_controller_stop() {
    let mut b = Bench::enabled();
    b.drive(100, 8.0, 2.0);
    let speed = b.ecu.truth().world.qd.amax();
    assert!(speed > 0.5, "{speed}");
    b.command(ControllerCmdCommand::QuickStop);
    b.assert_status(EcuStatusState::QuickStop, EcuStatusFaultCode::ControllerStop);
    let mut cycles = 0;
    while b.ecu.state() == EcuStatusState::QuickStop && cycles < 1000 {
        b.sync();
        cycles += 1;
    }
    b.assert_status(EcuStatusState::Fault, EcuStatusFaultCode::ControllerStop);
    assert!(b.ecu.truth().world.qd.amax() < 0.06, "{:?}", b.ecu.truth().world.qd);
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::zeros());
    // T_stop = speed / 20 rad/s^2, and at most stop_max_s = 0.5 s.
    assert!(cycles as f64 * 0.002 <= 0.5 + 0.002, "{cycles} cycles");
    // QuickStop outside Enabled does nothing.
    let mut b = Bench::ready();
    b.command(ControllerCmdCommand::QuickStop);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready);
}

#[test]
fn emergency_stop_from_enabled_brakes_then_estop_and_needs_an_acknowledged_reset_at_rest() {
    let mut b = Bench::enabled();
    b.drive(100, 8.0, 2.0);
    b.command(ControllerCmdCommand::EmergencyStop);
    b.assert_status(EcuStatusState::QuickStop, EcuStatusFaultCode::EmergencyStop);
    // One ResetFaults without the ack, or while still moving, must not clear it.
    b.command(ControllerCmdCommand::ResetFaults);
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::EmergencyStop);
    assert_ne!(b.ecu.state(), EcuStatusState::Ready);
    for _ in 0..300 {
        b.sync();
    }
    b.assert_status(EcuStatusState::Estop, EcuStatusFaultCode::EmergencyStop);
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::zeros());
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Estop, "enable does not leave Estop");
    b.command(ControllerCmdCommand::ResetFaults);
    assert_eq!(
        b.ecu.state(),
        EcuStatusState::Estop,
        "a reset without the ack does not clear Estop"
    );
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::CommandTimeout);
    assert_eq!(
        b.ecu.state(),
        EcuStatusState::Estop,
        "nor one that acknowledges another code"
    );
    // At rest and acknowledged: Ready.
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::EmergencyStop);
    b.assert_status(EcuStatusState::Ready, EcuStatusFaultCode::None);
}

#[test]
fn a_reset_of_estop_while_the_arm_moves_is_refused() {
    let mut b = Bench::ready();
    b.command(ControllerCmdCommand::EmergencyStop);
    b.assert_status(EcuStatusState::Estop, EcuStatusFaultCode::EmergencyStop);
    // Someone pushes the unpowered arm.
    b.ecu
        .world_mut()
        .plant_mut()
        .set_state(Vec2::new(0.0, 1.0), Vec2::new(0.5, 0.0));
    b.sync();
    b.sync();
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::EmergencyStop);
    assert_eq!(b.ecu.state(), EcuStatusState::Estop);
    assert_eq!(b.ecu.truth().counters.rejected_state, 1);
}

#[test]
fn emergency_stop_keeps_the_first_cause() {
    // Estop from a latched fault keeps its code.
    let mut b = moving_then_silent(config(), 5, [1.0, 0.5]);
    assert_eq!(b.ecu.fault(), EcuStatusFaultCode::CommandTimeout);
    b.command(ControllerCmdCommand::EmergencyStop);
    for _ in 0..300 {
        b.sync();
    }
    b.assert_status(EcuStatusState::Estop, EcuStatusFaultCode::CommandTimeout);
    // From the power-up latch too.
    let mut b = Bench::new();
    b.sync();
    b.command(ControllerCmdCommand::EmergencyStop);
    b.assert_status(EcuStatusState::Estop, EcuStatusFaultCode::PowerUp);
    // From Ready, the cause is the E-stop.
    let mut b = Bench::ready();
    b.command(ControllerCmdCommand::EmergencyStop);
    b.assert_status(EcuStatusState::Estop, EcuStatusFaultCode::EmergencyStop);
}

#[test]
fn disable_during_a_quick_stop_turns_the_torque_off_and_keeps_the_latch() {
    let mut b = Bench::enabled();
    b.drive(50, 8.0, 2.0);
    b.command(ControllerCmdCommand::QuickStop);
    b.sync();
    assert_ne!(b.ecu.truth().world.tau_applied, Vec2::zeros(), "braking");
    b.command(ControllerCmdCommand::Disable);
    b.assert_status(EcuStatusState::Fault, EcuStatusFaultCode::ControllerStop);
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::zeros());
}

#[test]
fn coast_turns_the_torque_off_at_once_on_the_watchdog() {
    let mut cfg = config();
    cfg.plant.stop = StopMode::Coast;
    let b = moving_then_silent(cfg, 5, [2.0, 1.0]);
    let t = b.ecu.truth();
    assert_eq!(
        (t.state, t.fault),
        (EcuStatusState::Fault, EcuStatusFaultCode::CommandTimeout)
    );
    assert_eq!(t.world.tau_applied, Vec2::zeros());
}

#[test]
fn an_internal_fault_turns_the_torque_off_at_once() {
    let mut b = Bench::enabled();
    b.drive(5, 2.0, 1.0);
    b.command(ControllerCmdCommand::QuickStop);
    // The physics fails: samples cannot be encoded.
    b.ecu
        .world_mut()
        .plant_mut()
        .set_state(Vec2::new(f64::NAN, 1.0), Vec2::new(f64::NAN, 0.0));
    b.sync();
    let t = b.ecu.truth();
    assert_eq!(t.state, EcuStatusState::Fault);
    assert_eq!(t.fault, EcuStatusFaultCode::ControllerStop, "the first cause is kept");
    assert_eq!(t.world.tau_applied, Vec2::zeros());
    assert!(t.counters.encode_errors > 0);
    // Enabled, the same readings are first the encoders' fault: the torque
    // goes off at once as SensorFault (checked before the samples are made).
    let mut b = Bench::enabled();
    b.ecu
        .world_mut()
        .plant_mut()
        .set_state(Vec2::new(f64::NAN, 1.0), Vec2::new(f64::NAN, 0.0));
    b.sync();
    b.assert_status(EcuStatusState::Fault, EcuStatusFaultCode::SensorFault);
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::zeros());
}

#[test]
fn lockstep_runs_are_reproduced_by_their_seed() {
    let run = |seed: u64| {
        let mut cfg = config();
        cfg.person.task = srx_sim_ecu::config::PersonTask::PullIntoView;
        cfg.plant.q0_rad = [-0.5857, 1.4706];
        // Without the dynamic brake's hold: the person pulls the free arm
        // of the never-enabled ECU into the view within the run.
        cfg.plant.hold_damping_nms_per_rad = [0.0, 0.0];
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
            cmd_frame(ControllerCmdCommand::ResetFaults, 1, EcuStatusFaultCode::PowerUp),
        ),
        &mut |f| out.push(f),
    );
    ecu.handle(
        &at(
            500_000_000,
            cmd_frame(ControllerCmdCommand::Enable, 2, EcuStatusFaultCode::None),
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
    assert_eq!(ecu.state(), EcuStatusState::QuickStop);
    // Status frames: at boot, one (not a burst) at the poll 500 ms later, on
    // the reset, on enable, on the watchdog.
    let n = out.iter().filter(|f| f.id == EcuStatus::ID).count();
    assert_eq!(n, 5, "{n}");
    // The quick stop ends on the ECU's own clock, without any frame.
    ecu.poll(Timestamp(t0 + 1_100_000_000), &mut |f| out.push(f));
    assert_eq!(ecu.state(), EcuStatusState::Fault);
    assert_eq!(ecu.truth().world.tau_applied, Vec2::zeros());
}

/// A keyed ECU, Ready then Enabled by signed commands, driving 20 cycles.
fn keyed_enabled_driving() -> Bench {
    let mut b = Bench::keyed();
    b.sync();
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready, "a signed reset is accepted");
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled, "a signed Enable is accepted");
    b.drive(20, 2.0, -1.0);
    assert_eq!(b.ecu.truth().world.tau_applied, Vec2::new(2.0, -1.0));
    assert_eq!(b.ecu.truth().counters.rejected_auth, 0);
    b
}

#[test]
fn with_a_key_forged_replayed_and_unsigned_torque_commands_are_rejected_as_auth_and_never_applied() {
    let mut b = keyed_enabled_driving();
    // A genuine command captured in this cycle, for replay later.
    b.sync();
    let k_old = b.k - 1;
    let mut captured = b.torque(TorqueCmdEnable::On, 2.0, -1.0).to_frame();
    b.auth
        .as_ref()
        .unwrap()
        .sign_frame(&secoc::TORQUE_CMD, &mut captured, k_old as u32)
        .unwrap();
    b.feed(captured);
    let other = Authenticator::new(&Key::from_bytes([0x33; 16]));
    for i in 0..40u64 {
        b.sync();
        let k = b.k - 1;
        // Forged: CRC and alive counter right, MAC wrong (another key), a
        // dangerous torque, sent before the genuine command.
        let mut forged = b.torque(TorqueCmdEnable::On, 50.0, 25.0).to_frame();
        other.sign_frame(&secoc::TORQUE_CMD, &mut forged, k as u32).unwrap();
        b.feed(forged);
        // Unsigned (a node without the key): Mac 0, CRC right.
        b.feed(b.torque(TorqueCmdEnable::On, -50.0, 0.0).to_frame());
        // The genuine one.
        b.send_torque(b.torque(TorqueCmdEnable::On, 2.0, -1.0));
        // Replays: of this cycle's genuine frame, and of the one from k_old
        // (every 16 cycles its alive counter is right again).
        let mut again = b.torque(TorqueCmdEnable::On, 2.0, -1.0).to_frame();
        b.auth
            .as_ref()
            .unwrap()
            .sign_frame(&secoc::TORQUE_CMD, &mut again, k as u32)
            .unwrap();
        b.feed(again);
        b.feed(captured);
        assert_eq!(
            b.ecu.truth().world.tau_applied,
            Vec2::new(2.0, -1.0),
            "cycle {k}: only the genuine torque"
        );
        assert_eq!(b.ecu.state(), EcuStatusState::Enabled, "no fault from refused frames");
        assert_eq!(u64::from(b.ecu.truth().counters.rejected_auth), 4 * (i + 1));
    }
    let c = b.ecu.truth().counters;
    assert_eq!(
        (c.rejected_crc, c.rejected_counter, c.rejected_state, c.rejected_limit),
        (0, 0, 0, 0)
    );
    // EcuStatus carries the count, saturated at the signal's 127.
    let s = b.run_cycles_until_status(|b| b.send_torque(b.torque(TorqueCmdEnable::On, 2.0, -1.0)));
    assert_eq!(s.rejected_auth_raw(), 127);
}

#[test]
fn with_a_key_an_unsigned_or_replayed_controller_cmd_is_rejected_and_counted() {
    let mut b = keyed_enabled_driving();
    // Disable and EmergencyStop from a node without the key (Mac 0, CRC and
    // alive counter right, the next Sequence).
    for (i, c) in [ControllerCmdCommand::Disable, ControllerCmdCommand::EmergencyStop]
        .into_iter()
        .enumerate()
    {
        b.sync();
        b.feed(cmd_frame(c, b.seq + 1, EcuStatusFaultCode::None));
        b.send_torque(b.torque(TorqueCmdEnable::On, 2.0, -1.0));
        assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
        assert_eq!(b.ecu.truth().counters.rejected_auth, i as u32 + 1);
    }
    // A genuine signed Disable captured with counter 1 (an earlier run's, or
    // this one's ResetFaults counter): stale, since counter 2 was accepted.
    let a = b.auth.clone().unwrap();
    let mut replay = cmd_frame(ControllerCmdCommand::Disable, 1, EcuStatusFaultCode::None);
    a.sign_frame(&secoc::CONTROLLER_CMD, &mut replay, 1).unwrap();
    b.feed(replay);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled);
    assert_eq!(b.ecu.truth().counters.rejected_auth, 3);
    // The controller's own next command still works.
    b.command(ControllerCmdCommand::Disable);
    assert_eq!(b.ecu.state(), EcuStatusState::Ready);
    assert_eq!(b.ecu.truth().counters.rejected_crc, 0);
}

#[test]
fn without_a_key_the_ecu_refuses_signed_controller_cmds_and_a_keyed_one_unsigned() {
    // Mismatched ends never enable: a keyless ECU sees Mac != 0 (RejectedCrc),
    // a keyed ECU an unsigned command (RejectedAuth).
    let mut b = Bench::new();
    b.auth = Some(Authenticator::new(&KEY));
    b.sync();
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
    assert_eq!(b.ecu.state(), EcuStatusState::Fault);
    assert_eq!(b.ecu.truth().counters.rejected_crc, 1);
    let mut b = Bench::keyed();
    b.auth = None;
    b.sync();
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::PowerUp);
    assert_eq!(b.ecu.state(), EcuStatusState::Fault);
    assert_eq!(b.ecu.truth().counters.rejected_auth, 1);
}

#[test]
fn lockstep_with_syncs_stopped_while_enabled_the_ecus_own_clock_ends_in_braking_and_torque_off() {
    let mut ecu = SimEcu::new(&config(), 5, PhysicsClock::Lockstep);
    let mut out = Vec::new();
    let t0 = 1_700_000_000_000_000_000u64;
    let at = |ns: u64, f: Frame| TimedFrame {
        t: Timestamp(t0 + ns),
        frame: f,
    };
    ecu.handle(&at(0, Sync::new(1.0).unwrap().to_frame()), &mut |f| out.push(f));
    let reset = cmd_frame(ControllerCmdCommand::ResetFaults, 1, EcuStatusFaultCode::PowerUp);
    ecu.handle(&at(100_000, reset), &mut |f| out.push(f));
    let enable = cmd_frame(ControllerCmdCommand::Enable, 2, EcuStatusFaultCode::None);
    ecu.handle(&at(200_000, enable), &mut |f| out.push(f));
    ecu.handle(&at(2_000_000, Sync::new(2.0).unwrap().to_frame()), &mut |f| out.push(f));
    let cmd = TorqueCmd::new(TorqueCmdEnable::On, 1.0, 0.0)
        .unwrap()
        .sealed(2)
        .to_frame();
    ecu.handle(&at(2_100_000, cmd), &mut |f| out.push(f));
    assert_eq!(ecu.state(), EcuStatusState::Enabled);
    // The Syncs stop. A slow controller is waited for: nothing moves.
    let stall_ns = (srx_sim_ecu::ecu::LOCKSTEP_STALL_S * 1e9) as u64;
    ecu.poll(Timestamp(t0 + stall_ns), &mut |f| out.push(f));
    assert_eq!(ecu.state(), EcuStatusState::Enabled);
    assert!(!ecu.stalled());
    // Past the stall time, the physics follows the bus clock: the watchdog
    // fires 3 T later and the quick stop ends in torque off within its time.
    let mut t = 2_000_000 + stall_ns;
    let mut timed_out_at = None;
    while t < 2_000_000 + stall_ns + 600_000_000 {
        t += 1_000_000;
        ecu.poll(Timestamp(t0 + t), &mut |f| out.push(f));
        if timed_out_at.is_none() && ecu.fault() == EcuStatusFaultCode::CommandTimeout {
            timed_out_at = Some(t);
        }
    }
    assert!(ecu.stalled());
    let fired = timed_out_at.expect("the watchdog fired without any Sync");
    assert!(
        fired <= 2_000_000 + stall_ns + 8_000_000,
        "fired {} ms after the stall",
        (fired - 2_000_000 - stall_ns) / 1_000_000
    );
    assert_eq!(ecu.state(), EcuStatusState::Fault);
    assert_eq!(ecu.truth().world.tau_applied, Vec2::zeros());
    assert!(
        out.iter()
            .any(|f| f.id == EcuStatus::ID && EcuStatus::from_frame(f).unwrap().state() == EcuStatusState::Fault)
    );
}

#[test]
fn a_bus_off_while_enabled_stops_and_latches_bus_off() {
    let mut ecu = SimEcu::new(&config(), 5, PhysicsClock::Realtime);
    let t0 = 1_700_000_000_000_000_000u64;
    let at = |ns: u64, f: Frame| TimedFrame {
        t: Timestamp(t0 + ns),
        frame: f,
    };
    let mut out = Vec::new();
    ecu.handle(&at(0, Sync::new(1.0).unwrap().to_frame()), &mut |f| out.push(f));
    let reset = cmd_frame(ControllerCmdCommand::ResetFaults, 1, EcuStatusFaultCode::PowerUp);
    ecu.handle(&at(100_000, reset), &mut |f| out.push(f));
    let enable = cmd_frame(ControllerCmdCommand::Enable, 2, EcuStatusFaultCode::None);
    ecu.handle(&at(200_000, enable), &mut |f| out.push(f));
    assert_eq!(ecu.state(), EcuStatusState::Enabled);
    ecu.on_bus_state(Timestamp(t0 + 300_000), srx_ecu_core::BusState::Off, &mut |f| {
        out.push(f)
    });
    assert_eq!(ecu.fault(), EcuStatusFaultCode::BusOff);
    ecu.poll(Timestamp(t0 + 600_000_000), &mut |f| out.push(f));
    assert_eq!(ecu.state(), EcuStatusState::Fault);
    assert_eq!(ecu.truth().world.tau_applied, Vec2::zeros());
}

#[test]
fn the_estop_button_latches_estop_cuts_the_torque_and_needs_its_release_and_an_acknowledged_reset() {
    // The person page's E-stop, wired to the ECU's hardware E-stop input: it
    // acts whatever the controller sends, and the reset is the acknowledged one.
    let button = std::sync::Arc::new(srx_sim_ecu::EstopButton::default());
    let mut b = Bench::enabled();
    b.ecu.set_estop_button(button.clone());
    b.drive(100, 8.0, 2.0);
    assert_eq!(b.ecu.state(), EcuStatusState::Enabled, "a released button does nothing");
    button.press();
    // The controller goes on commanding torque: the next cycle is already
    // latched, its EcuStatus sent on the change, the torque echo at zero.
    let frames = b.sync();
    let status = b.status_after(&frames).expect("an EcuStatus on the change");
    assert_eq!(
        (status.state(), status.fault_code(), status.torque_active()),
        (
            EcuStatusState::Estop,
            EcuStatusFaultCode::EmergencyStop,
            EcuStatusTorqueActive::Off
        )
    );
    b.send_torque(b.torque(TorqueCmdEnable::On, 8.0, 2.0));
    let frames = b.sync();
    assert_eq!(echo_of(&frames), (0.0, 0.0), "torque off at once");
    assert_eq!(
        b.ecu.truth().world.tau_applied,
        Vec2::zeros(),
        "the controller's torque is refused"
    );
    assert!(b.ecu.core().dynamic_brake(), "the dynamic brake holds the arm");
    assert!(b.ecu.estop_pressed());
    // Brought to rest by the dynamic brake and friction.
    for _ in 0..1500 {
        b.sync();
    }
    assert!(b.ecu.at_rest(), "the held arm comes to rest");
    // Pressed: even the acknowledged reset at rest is refused.
    let refused = b.ecu.truth().counters.rejected_state;
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::EmergencyStop);
    b.assert_status(EcuStatusState::Estop, EcuStatusFaultCode::EmergencyStop);
    assert_eq!(b.ecu.truth().counters.rejected_state, refused + 1);
    // Released: the latch stays ...
    button.release();
    b.sync();
    b.assert_status(EcuStatusState::Estop, EcuStatusFaultCode::EmergencyStop);
    b.command(ControllerCmdCommand::Enable);
    assert_eq!(b.ecu.state(), EcuStatusState::Estop, "Enable does not leave Estop");
    // ... until a reset that acknowledges EmergencyStop.
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::CommandTimeout);
    assert_eq!(b.ecu.state(), EcuStatusState::Estop, "another code is not acknowledged");
    b.command_ack(ControllerCmdCommand::ResetFaults, EcuStatusFaultCode::EmergencyStop);
    b.assert_status(EcuStatusState::Ready, EcuStatusFaultCode::None);
    assert_eq!(button.presses(), 1);
}
