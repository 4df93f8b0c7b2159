//! Issue #15's attack scenario on the in-process memory bus (runs
//! everywhere; `vcan_attack.rs` is the same between processes on vcan0):
//! during an authenticated lockstep run of the setpoint experiment, a third
//! node injects forged TorqueCmd frames (CRC and alive counter right, MAC
//! wrong), replays genuine TorqueCmds captured in earlier cycles, and sends
//! ControllerCmd Disable and EmergencyStop without the key. The ECU refuses
//! every one of them and counts it (EcuStatus RejectedAuth), the controller
//! records each as a security event and completes the run, and the arm's
//! path is the unattacked run's.

use srx_arm::model::Kinematics;
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{self, ClockMode, CycleRecord, Outcome, RecordSink, RunResult, SecurityEvent};
use srx_controller::paper_law::PaperLaw;
use srx_controller::wire::{self, Command};
use srx_driver::bus::mem::MemBus;
use srx_driver::bus::{Bus, SystemClock};
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::secoc::{self, Authenticator, Key};
use srx_sim_ecu::SimConfig;
use srx_testkit::{EcuThread, frames};
use srx_tests::states::assert_same_path;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// The key both ends hold.
const KEY: Key = Key::from_bytes([0x3C; 16]);
/// The attacker's own key (a node without ours).
const WRONG_KEY: Key = Key::from_bytes([0xC3; 16]);
/// Cycles of the run (2 s at 500 Hz).
const CYCLES: u64 = 1000;

#[derive(Default)]
struct Keep {
    states: Vec<CycleRecord>,
    security: Vec<SecurityEvent>,
}

impl RecordSink for Keep {
    fn frame(&mut self, _dir: cycle::FrameDir, _t: Timestamp, _frame: &Frame) {}
    fn state(&mut self, rec: &CycleRecord) {
        self.states.push(*rec);
    }
    fn security(&mut self, event: &SecurityEvent) {
        self.security.push(*event);
    }
}

/// What the attacker sends, from the Sync of `from` to that of `until`,
/// every `every` cycles: a forged TorqueCmd for the cycle, the genuine
/// TorqueCmd of `replay_lag` cycles before, and at `disable_at` and
/// `estop_at` a keyless ControllerCmd Disable / EmergencyStop.
#[derive(Clone, Copy)]
struct Attack {
    from: u32,
    until: u32,
    every: u32,
    replay_lag: u32,
    disable_at: u32,
    estop_at: u32,
}

const ATTACK: Attack = Attack {
    from: 150,
    until: 750,
    every: 20,
    replay_lag: 5,
    disable_at: 400,
    estop_at: 600,
};

/// Runs the attacker on its own endpoint until Sync(`until`); returns the
/// frames it sent.
fn attacker(mut ep: impl Bus, a: Attack) -> Vec<Frame> {
    let wrong = Authenticator::new(&WRONG_KEY);
    let mut captured: Vec<(u32, Frame)> = Vec::new();
    let mut last_seq = 0u8;
    let mut current = None;
    let mut sent = Vec::new();
    let give_up = Instant::now() + Duration::from_secs(120);
    while Instant::now() < give_up {
        let tf = match ep.recv(Duration::from_millis(50)) {
            Ok(Some(tf)) => tf,
            Ok(None) => continue,
            Err(_) => break,
        };
        let f = tf.frame;
        if f.id == wire::TORQUE_CMD_ID {
            if let Some(k) = current {
                captured.push((k, f));
            }
            continue;
        }
        if let Some(c) = frames::decode_controller_cmd_full(&f) {
            last_seq = c.sequence;
            continue;
        }
        let Some(k) = frames::decode_sync(&f) else { continue };
        current = Some(k);
        if k >= a.until {
            break;
        }
        if k < a.from {
            continue;
        }
        let mut out = Vec::new();
        if (k - a.from) % a.every == 0 {
            // Forged: a large torque, sealed right for cycle k, MAC of another key.
            let mut forged = wire::torque_cmd(u64::from(k), true, [20.0, -10.0]).unwrap();
            wrong.sign_frame(&secoc::TORQUE_CMD, &mut forged, k).unwrap();
            out.push(forged);
            // Replayed: the genuine command of an earlier cycle, unchanged.
            if let Some((_, old)) = captured.iter().rev().find(|(c, _)| *c + a.replay_lag <= k) {
                out.push(*old);
            }
        }
        if k == a.disable_at {
            out.push(wire::controller_cmd(Command::Disable, last_seq.wrapping_add(1), 0));
        }
        if k == a.estop_at {
            out.push(wire::controller_cmd(
                Command::EmergencyStop,
                last_seq.wrapping_add(1),
                0,
            ));
        }
        for f in out {
            if ep.send(&f).is_ok() {
                sent.push(f);
            }
        }
    }
    sent
}

/// One authenticated lockstep run of the setpoint experiment on a memory
/// bus, attacked when `attack` is given; the ECU's noise seed is the same.
fn run(name: &str, attack: Option<Attack>) -> (RunResult, Keep, Vec<Frame>, Kinematics) {
    let exp = srx_app::demo::EXPERIMENTS
        .iter()
        .find(|e| e.name == "setpoint")
        .expect("the setpoint experiment");
    let ctl_cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let sim_cfg = SimConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let kin = sim_cfg.plant.arm.kinematics();
    let bus = MemBus::with_queue_len(name, Arc::new(SystemClock), 1 << 16);
    let mut ctl = bus.endpoint();
    let ecu = EcuThread::spawn_keyed(bus.endpoint(), sim_cfg, Some(KEY));
    let third = attack.map(|a| {
        let ep = bus.endpoint();
        std::thread::spawn(move || attacker(ep, a))
    });
    let mut law = PaperLaw::new(ctl_cfg.law().unwrap());
    let mut keep = Keep::default();
    let mut loop_cfg = ctl_cfg.loop_config(ClockMode::Lockstep, false);
    loop_cfg.cycles = CYCLES;
    loop_cfg.confirmed = true; // the test confirms enabling for the operator
    loop_cfg.auth = Some(KEY);
    let stop = AtomicBool::new(false);
    let r = cycle::run(&mut ctl, &mut law, &mut keep, ctl_cfg.safety_limits(), &loop_cfg, &stop);
    drop(ctl);
    let _ = ecu.stop();
    let sent = third.map(|h| h.join().unwrap()).unwrap_or_default();
    (r, keep, sent, kin)
}

/// The end effector's path from the measured joint angles, per cycle \[m\].
fn path(keep: &Keep, kin: &Kinematics) -> Vec<(u64, [f64; 2])> {
    keep.states
        .iter()
        .map(|s| {
            let r = kin.position(&srx_arm::model::Vec2::new(s.inputs.q[0], s.inputs.q[1]));
            (s.cycle, [r[0], r[1]])
        })
        .collect()
}

#[test]
fn forged_replayed_and_keyless_commands_are_refused_and_the_path_is_the_unattacked_one() {
    let (clean, clean_keep, _, kin) = run("attack-clean", None);
    let (attacked, keep, sent, _) = run("attack-on", Some(ATTACK));

    for (r, what) in [(&clean, "unattacked"), (&attacked, "attacked")] {
        assert_eq!(r.outcome, Outcome::Completed, "{what}: {:?}", r.outcome);
        assert_eq!(r.stats.cycles, CYCLES, "{what}");
        assert!(r.reached_enabled, "{what}: the arm was never enabled");
    }

    // The attack as sent: forged and replayed TorqueCmds, Disable, EmergencyStop.
    let n = sent.len() as u64;
    let forged = ((ATTACK.until - ATTACK.from) / ATTACK.every) as usize;
    let cmds: Vec<_> = sent.iter().filter_map(frames::decode_controller_cmd_full).collect();
    assert_eq!(cmds.len(), 2, "Disable and EmergencyStop went out");
    assert!(sent.len() >= 2 * forged, "{} frames sent", sent.len());
    assert!(n < 127, "RejectedAuth below its saturation: exact counts");

    // Every one refused and counted by the ECU, nothing else rejected.
    let st = attacked.stats.last_ecu_status.expect("an EcuStatus after the attack");
    assert_eq!(u64::from(st.rejected_auth), n, "{st:?}");
    assert_eq!(
        (
            st.rejected_crc,
            st.rejected_counter,
            st.rejected_limit,
            st.rejected_state
        ),
        (0, 0, 0, 0)
    );
    let clean_st = clean.stats.last_ecu_status.expect("an EcuStatus");
    assert_eq!(clean_st.rejected_auth, 0);

    // Every one a security event of the controller, with its id.
    assert_eq!(attacked.stats.security_events, n);
    assert_eq!(keep.security.len() as u64, n);
    assert_eq!(keep.security.last().map(|e| e.count), Some(n));
    let torque_events = keep.security.iter().filter(|e| e.id == wire::TORQUE_CMD_ID).count();
    assert_eq!(torque_events, sent.len() - 2);
    assert_eq!(clean.stats.security_events, 0);

    // The arm went the same way: the attacked path equals the unattacked
    // run's to 0.1 mm in every cycle (and the arm did move under the law, so
    // the comparison means something).
    let (a, b) = (path(&keep, &kin), path(&clean_keep, &kin));
    let worst = assert_same_path(&a, &b);
    eprintln!(
        "attack on the memory bus: {n} frames injected ({torque_events} TorqueCmd), RejectedAuth {}, {} security events, max path deviation {worst:.2e} m over {} cycles",
        st.rejected_auth,
        keep.security.len(),
        a.len()
    );
}
