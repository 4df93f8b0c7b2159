//! The period loop over the real in-process memory bus, with the fake ECU
//! (srx_testkit::fake) on its own thread (the real simulated ECU has its own
//! test in srx-app) and a third endpoint listening like `candump` would.

use srx_controller::cycle::{self, LoopConfig, NullSink, Outcome, RunResult};
use srx_controller::safety::{Fault, SafetyLimits};
use srx_controller::wire;
use srx_driver::bus::mem::MemBus;
use srx_driver::bus::{Bus, SystemClock};
use srx_driver::frame::Frame;
use srx_testkit::fake::{EcuScript, FakeEcu, FakeLaw, Readings};
use srx_testkit::frames;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The ECU's sensors: the arm at rest, the spot not seen.
fn at_rest(_k: u64) -> Readings {
    Readings {
        q: [0.3, 0.4],
        qd: [0.0, 0.0],
        force: [0.0, 0.0],
        psd: None,
    }
}

/// A fake ECU on its own endpoint: answers Sync(k) with cycle k's frames and
/// a status, follows Enable/Disable, and stops answering after `answer_until`
/// Syncs. Returns how many it answered.
fn spawn_ecu(bus: &MemBus, answer_until: u64, quit: Arc<AtomicBool>) -> JoinHandle<u64> {
    let mut ep = bus.endpoint();
    let mut ecu = FakeEcu::new(at_rest).with_script(EcuScript {
        silent_from: Some(answer_until),
        ..EcuScript::default()
    });
    std::thread::spawn(move || {
        while !quit.load(Ordering::Relaxed) {
            let Ok(Some(tf)) = ep.recv(Duration::from_millis(20)) else {
                continue;
            };
            ecu.on_frame(&tf.frame, &mut |f| ep.send(&f).unwrap());
        }
        ecu.answered
    })
}

/// The law: a constant torque.
fn law() -> FakeLaw {
    FakeLaw::new([0.25, -0.25])
}

/// The loop with [`law`], no recording and default safety limits, to its end.
fn run_loop(ctl: &mut dyn Bus, cfg: &LoopConfig) -> RunResult {
    let stop = AtomicBool::new(false);
    cycle::run(ctl, &mut law(), &mut NullSink, SafetyLimits::default(), cfg, &stop)
}

/// A bus `name` with a sniffer endpoint and a fake ECU that answers
/// `answer_until` Syncs: runs the loop with `cfg` on its own endpoint, stops
/// the ECU, and returns the loop's result, how many Syncs the ECU answered
/// and every frame the sniffer saw.
fn run_with_ecu(name: &str, answer_until: u64, cfg: &LoopConfig) -> (RunResult, u64, Vec<Frame>) {
    let bus = MemBus::with_queue_len(name, Arc::new(SystemClock), 8192);
    let mut sniffer = bus.endpoint();
    let mut ctl = bus.endpoint();
    let quit = Arc::new(AtomicBool::new(false));
    let ecu = spawn_ecu(&bus, answer_until, quit.clone());
    let r = run_loop(&mut ctl, cfg);
    quit.store(true, Ordering::Relaxed);
    let answered = ecu.join().unwrap();
    (r, answered, sniff(&mut sniffer))
}

fn sniff(ep: &mut impl Bus) -> Vec<Frame> {
    let mut out = Vec::new();
    while let Ok(Some(tf)) = ep.recv(Duration::ZERO) {
        out.push(tf.frame);
    }
    out
}

#[test]
fn lockstep_run_over_the_memory_bus_pairs_every_sync_with_its_torque_cmd() {
    let cfg = LoopConfig {
        cycles: 300,
        // The test confirms enabling for the operator.
        confirmed: true,
        ..LoopConfig::new(500.0, 1.0)
    };
    let (r, answered, frames) = run_with_ecu("ctl-test-ok", u64::MAX, &cfg);
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert!(r.reached_enabled);
    assert_eq!(answered, 300);
    assert_eq!(r.stats.missed, 0, "{}", r.stats);

    // What crossed the bus, as a third node saw it.
    let mut expect_cycle = 0u64;
    let mut last_sync = None;
    let mut last_tau = [0.0; 2];
    for f in &frames {
        if let Some(k) = frames::decode_sync(f) {
            assert_eq!(k as u64, expect_cycle);
            last_sync = Some(k as u64);
            expect_cycle += 1;
        } else if let Some((counter, enable, tau, crc_ok)) = frames::decode_torque_cmd(f) {
            let k = last_sync.expect("TorqueCmd before Sync");
            assert!(crc_ok);
            assert_eq!(counter as u64, k % 16);
            if enable {
                // Ramped in after Enable, then the law's torque (to a raw
                // step of 0.02 N m: the ramp's first cycles round to 0).
                assert!(tau[0] >= 0.0 && tau[0] <= 0.26 && tau[1] == -tau[0], "{tau:?}");
                last_tau = tau;
            }
        }
    }
    assert_eq!(expect_cycle, 300);
    assert!(
        (last_tau[0] - 0.25).abs() <= 0.01 + 1e-9 && last_tau[1] == -last_tau[0],
        "{last_tau:?}"
    );
    let torques = frames.iter().filter(|f| f.id == wire::TORQUE_CMD_ID).count();
    assert_eq!(torques, 300);
}

#[test]
fn ecu_that_dies_on_the_memory_bus_faults_within_five_periods() {
    let cfg = LoopConfig {
        cycles: 300,
        lockstep_timeout: Duration::from_millis(50),
        // The test confirms enabling for the operator.
        confirmed: true,
        ..LoopConfig::new(500.0, 1.0)
    };
    let (r, _, sniffed) = run_with_ecu("ctl-test-dies", 50, &cfg);
    let Outcome::Faulted(f) = r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!(matches!(f, Fault::MissingFrames { .. }), "{f:?}");
    let fc = r.fault_cycle.unwrap();
    assert!((50..55).contains(&fc), "fault at {fc}");
    // The last two frames from the controller: zero torque with Enable=Off,
    // then Disable (JointState is missing: the encoders are in doubt, so no braking on them).
    let from_ctl: Vec<Frame> = sniffed
        .into_iter()
        .filter(|f| [wire::TORQUE_CMD_ID, wire::CONTROLLER_CMD_ID, wire::SYNC_ID].contains(&f.id))
        .collect();
    let n = from_ctl.len();
    let (_, enable, tau, _) = frames::decode_torque_cmd(&from_ctl[n - 2]).unwrap();
    assert!(!enable && tau == [0.0, 0.0]);
    assert_eq!(frames::decode_controller_cmd(&from_ctl[n - 1]).unwrap().0, 2);
}

#[test]
fn no_ecu_on_the_bus_faults_after_the_wall_clock_ready_timeout() {
    let bus = MemBus::new("ctl-test-empty", Arc::new(SystemClock));
    let mut ctl = bus.endpoint();
    let cfg = LoopConfig {
        cycles: 100_000,
        lockstep_timeout: Duration::from_millis(10),
        ready_timeout: Duration::from_millis(100),
        // The test confirms enabling for the operator.
        confirmed: true,
        ..LoopConfig::new(500.0, 1.0)
    };
    let r = run_loop(&mut ctl, &cfg);
    let Outcome::Faulted(f) = r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!(matches!(f, Fault::EcuNotReady { last: None, .. }), "{f:?}");
    // Each silent cycle waits the lockstep timeout, so the wall-clock limit
    // trips long before the safety machine's limit in periods (2500).
    assert!(r.fault_cycle.unwrap() < 2500);
    assert!(f.to_string().contains("none received"), "{f}");
    drop(bus);
}
