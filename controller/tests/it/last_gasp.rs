//! The last gasp: a controller that panics, or gets a second signal while
//! stuck, still leaves the arm stopped (a protected ControllerCmd
//! EmergencyStop and a zero TorqueCmd on a bus endpoint of its own).

use srx_controller::cycle::{ControlLaw, CycleInputs, CycleOutput, LoopConfig, NullSink};
use srx_controller::last_gasp::{self, LastGasp, LastGaspSink};
use srx_controller::runner::{self, RunError, RunSpec};
use srx_controller::safety::SafetyLimits;
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, SystemClock};
use srx_driver::frame::Frame;
use srx_driver::messages::{ControllerCmd, ControllerCmdCommand, Sync as SyncMsg, TorqueCmd, TorqueCmdEnable};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

fn drain(ep: &mut MemEndpoint) -> Vec<Frame> {
    let mut out = Vec::new();
    while let Ok(Some(tf)) = ep.recv(Duration::from_millis(50)) {
        out.push(tf.frame);
    }
    out
}

/// The Sequence of every E2E-valid EmergencyStop.
fn estops(frames: &[Frame]) -> Vec<u8> {
    frames
        .iter()
        .filter(|f| f.id == ControllerCmd::ID)
        .filter_map(|f| ControllerCmd::from_frame(f).ok())
        .filter(|c| c.crc_ok() && c.alive_counter_raw() == c.sequence_raw() % 16 && c.mac_raw() == 0)
        .filter(|c| c.command() == ControllerCmdCommand::EmergencyStop)
        .map(|c| c.sequence_raw() as u8)
        .collect()
}

#[test]
fn fire_sends_two_protected_emergency_stops_and_a_zero_torque_once() {
    let bus = MemBus::new("gasp-direct", Arc::new(SystemClock));
    let mut observer = bus.endpoint();
    let gasp = LastGasp::new(Box::new(bus.endpoint()));
    gasp.note_cycle(37);
    gasp.note_sequence(255);
    assert_eq!(gasp.fire(), 3);
    assert_eq!(gasp.fire(), 0, "once");
    let frames = drain(&mut observer);
    // The next two numbers after 255 (the ECU acts on either, repeat or not).
    assert_eq!(estops(&frames), vec![0, 1]);
    let t: Vec<_> = frames
        .iter()
        .filter(|f| f.id == TorqueCmd::ID)
        .map(|f| TorqueCmd::from_frame(f).expect("TorqueCmd"))
        .collect();
    assert_eq!(t.len(), 1);
    assert!(t[0].crc_ok());
    assert_eq!(t[0].alive_counter_raw(), 37 % 16, "sealed for the current cycle");
    assert_eq!(t[0].enable(), TorqueCmdEnable::Off);
    assert_eq!((t[0].tau1(), t[0].tau2()), (0.0, 0.0));
}

/// A law with a bug: it panics in cycle `at`.
struct PanickingLaw {
    at: u64,
}

impl ControlLaw for PanickingLaw {
    fn update(&mut self, inp: &CycleInputs) -> CycleOutput {
        assert!(inp.cycle < self.at, "a bug in the law at cycle {}", inp.cycle);
        CycleOutput::default()
    }
}

#[test]
fn a_panicking_loop_leaves_an_emergency_stop_and_zero_torque_on_the_bus() {
    let bus = MemBus::new("gasp-panic", Arc::new(SystemClock));
    let mut observer = bus.endpoint();
    let gasp = LastGasp::new(Box::new(bus.endpoint()));
    last_gasp::install_panic_hook(gasp.clone());
    let spec = RunSpec {
        loop_cfg: LoopConfig {
            arm: false,
            ..LoopConfig::new(500.0, 1.0)
        },
        limits: SafetyLimits::default(),
        realtime_priority: None,
        lock_memory: false,
        confirmation: None,
    };
    let sink = Box::new(LastGaspSink::new(Box::new(NullSink), gasp.clone()));
    let stop = Arc::new(AtomicBool::new(false));
    let handle = runner::spawn(
        spec,
        Box::new(bus.endpoint()),
        Box::new(PanickingLaw { at: 7 }),
        sink,
        stop,
    )
    .expect("spawn");
    let result = handle.join();
    assert!(matches!(result, Err(RunError::Panicked(_))), "{result:?}");
    assert!(gasp.fired(), "the panic hook fired the last gasp");
    let frames = drain(&mut observer);
    let last_sync = frames
        .iter()
        .filter(|f| f.id == SyncMsg::ID)
        .filter_map(|f| SyncMsg::from_frame(f).ok())
        .map(|s| s.cycle_raw())
        .max();
    assert_eq!(last_sync, Some(7), "the loop died in cycle 7");
    assert_eq!(estops(&frames).len(), 2, "EmergencyStop after the panic");
    let zero = frames
        .iter()
        .filter(|f| f.id == TorqueCmd::ID)
        .filter_map(|f| TorqueCmd::from_frame(f).ok())
        .any(|t| t.alive_counter_raw() == 7 && t.enable() == TorqueCmdEnable::Off && t.tau1() == 0.0);
    assert!(zero, "a zero TorqueCmd sealed for the cycle it died in");
}
