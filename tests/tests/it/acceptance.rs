//! User-level acceptance of the paper's two experiments and of the loop's
//! safety, on the in-process memory bus with the real simulated ECU.
//!
//! - The shipped experiment files, run whole by the embedded demo
//!   ([`srx_app::demo::run_experiment`], lockstep, deterministic), meet
//!   their acceptance numbers (summary.json and `/controller/state` in run.mcap).
//! - The Lyapunov check (16) of the demo holds where the theorem's
//!   assumptions hold on the running system.
//! - Faults seen by a user: the ECU falls silent, one id's frames arrive
//!   corrupted, a third node sends TorqueCmd. Each ends the run in a fault with
//!   zero torque. (`controller/tests/cycle_*.rs` cover the same faults
//!   against a scripted ECU and the loop's protocol details; these run the
//!   real ECU and the paper's law.)

use serde_json::Value;
use srx_app::acceptance;
use srx_app::demo::{self, BuiltinExperiment, Progress, Summary};
use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{self, ClockMode, CycleRecord, FrameDir, Outcome, RecordSink, RunResult};
use srx_controller::paper_law::PaperLaw;
use srx_controller::safety::Fault;
use srx_controller::wire::{self, SensorId};
use srx_driver::bus::fault::{Direction, FaultConfig, FaultyBus};
use srx_driver::bus::mem::{MemBus, MemEndpoint};
use srx_driver::bus::{Bus, BusError, SystemClock};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use srx_driver::log::mcap::McapReader;
use srx_driver::messages::{TorqueCmd, TorqueCmdEnable};
use srx_sim_ecu::SimConfig;
use srx_testkit::{EcuThread, frames};
use srx_tests::states::{SetpointRegion, assert_setpoint_run, num, pair};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

// ---------------------------------------------------------------------------
// The experiments, run whole.

fn shipped(name: &str) -> BuiltinExperiment {
    *demo::EXPERIMENTS
        .iter()
        .find(|e| e.name == name)
        .unwrap_or_else(|| panic!("no built-in experiment {name}"))
}

/// Runs `exp` into a fresh folder under the target's temp dir.
fn run_demo(exp: &BuiltinExperiment, tag: &str) -> (Summary, PathBuf) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("acceptance").join(tag);
    let _ = std::fs::remove_dir_all(&dir);
    let s = demo::run_experiment(exp, &dir, 1, Arc::new(Progress::default()))
        .unwrap_or_else(|e| panic!("{}: {e}", exp.name));
    (s, dir)
}

/// Every `/controller/state` message of the run in `dir`, as JSON.
fn states(dir: &Path) -> Vec<Value> {
    let reader = McapReader::open(dir.join("run.mcap")).unwrap();
    reader
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == srx_controller::record::STATE_TOPIC)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect()
}

/// The run ended cleanly, without lost, late or corrupted frames, and no
/// applied torque exceeded the controller's safety limit, which itself is no
/// more than the plant's amplifier saturation (so no command is clipped
/// silently by the amplifier either).
fn assert_clean_run(s: &Summary, exp: &BuiltinExperiment) {
    assert_eq!(s.outcome, "completed", "{s:#?}");
    let cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let expected = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64;
    assert_eq!(s.cycles, expected);
    assert_eq!(
        (s.late_cycles, s.missed_cycles, s.e2e_errors, s.records_dropped),
        (0, 0, 0, 0)
    );
    let sim = SimConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    for j in 0..2 {
        assert!(
            s.max_torque_per_joint_nm[j] <= s.torque_limit_nm[j],
            "joint {}: |tau| reached {} N m, limit {} N m",
            j + 1,
            s.max_torque_per_joint_nm[j],
            s.torque_limit_nm[j]
        );
        assert!(s.torque_limit_nm[j] <= sim.plant.torque_max_nm[j]);
    }
    assert!(s.max_torque_nm > 0.0);
}

/// The criteria `srx-controller sweep` counts (`srx_app::acceptance`) all
/// hold for the shipped file: the sweep's success rate measures against
/// what this file's tests accept.
fn assert_sweep_criteria(s: &Summary, exp: &BuiltinExperiment) {
    let cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let scenario = cfg.law().unwrap().params().scenario;
    let expected = (cfg.experiment.duration_s * cfg.experiment.rate_hz).round() as u64;
    let criteria = acceptance::evaluate(s, scenario, expected);
    assert!(acceptance::all_pass(&criteria), "{criteria:#?}");
}

#[test]
fn visual_tracking_converges_to_the_circle_after_the_person_brings_the_spot_into_view() {
    let exp = shipped("visual-tracking");
    let (s, dir) = run_demo(&exp, "visual-tracking");
    assert_clean_run(&s, &exp);
    assert_sweep_criteria(&s, &exp);
    let entry = s.region_entry_time_s.expect("the spot never entered the robot region");
    // The person needs a moment to pull the arm into the view.
    assert!(entry > 0.5, "{entry}");
    let settle = s.settle_time_s.expect("|x - x_d| never fell below 0.05 V");
    assert!(
        settle < 5.0,
        "|x - x_d| < 0.05 V only {settle} s after entering the robot region"
    );
    assert_eq!(s.x_lost_last_10s, 0, "the spot left the view in the last 10 s");
    let rms = s.rms_error_last_10s.unwrap();
    assert!(rms < 0.02, "RMS of |x - x_d| over the last 10 s: {rms} V");
    // Passive where the robot has no view or is in the human region (f_h > 0).
    assert!(s.human_region_cycles > 0);
    assert_eq!(s.human_region_max_abs_region_error, 0.0);

    // The same from the recording: x is measured from the entry to the end.
    let st = states(&dir);
    assert_eq!(st.len() as u64, s.cycles);
    let first_robot = st.iter().position(|r| r["region"] == "robot").unwrap();
    assert!((num(&st[first_robot]["t"]) - entry).abs() < 1e-9);
    // Cycle k is recorded at its experiment time k T.
    let k = st[first_robot]["cycle"].as_u64().unwrap() as f64;
    assert!((k * 0.002 - entry).abs() < 1e-9, "cycle {k} at {entry} s");
    let last_10s: Vec<&Value> = st
        .iter()
        .filter(|r| num(&r["t"]) >= num(&st[st.len() - 1]["t"]) - 10.0)
        .collect();
    assert!(last_10s.iter().all(|r| r["x_valid"] == true && r["region"] == "robot"));
}

#[test]
fn setpoint_robot_drives_into_the_circle_then_the_person_guides_it_to_r_d() {
    // Experiment 2 as printed: the person identifies r_d and guides the end
    // effector to it; Fig. 4(b)'s errors to r_d converge to small bounds.
    let exp = shipped("setpoint");
    let (s, dir) = run_demo(&exp, "setpoint");
    assert_clean_run(&s, &exp);
    assert_sweep_criteria(&s, &exp);
    let st = states(&dir);
    assert_eq!(st.len() as u64, s.cycles);
    // Starts outside the circle; the robot alone drives into it; zero region
    // error in the human region beyond the entry margin's shell, every cycle.
    let run = assert_setpoint_run(&st, SetpointRegion::shipped());
    assert!(s.region_entry_time_s.is_some(), "never entered the human region");
    assert_eq!(s.human_region_cycles, run.human_cycles as u64);
    assert!(s.human_region_max_abs_region_error <= SetpointRegion::shipped().shell_bound());
    assert_eq!(s.human_region_max_abs_region_error_beyond_margin, 0.0);

    // The errors to r_d, from the joint angles that crossed the bus (the
    // controller's recorded r), at the end of the run.
    let last = &st[st.len() - 1];
    let r = pair(&last["x"]);
    let to_rd = (r[0] + 0.4).hypot(r[1] - 0.2);
    assert!(to_rd < 0.002, "final |r - r_d| = {to_rd} m");
    assert!((s.final_error_to_r_d.unwrap() - to_rd).abs() < 1e-12);
    let err = s.final_error.unwrap();
    assert!(err < 0.002, "final |r - the person's target| = {err} m");
    // V (15) with the true theta: no rise beyond the tolerance in the robot
    // region while the person is absent (Cartesian x has no PSD noise).
    assert!(s.lyapunov_cycles_checked > 100);
    assert!(s.lyapunov_nonincreasing_in_robot_region, "{s:#?}");
    // (17): Vdot = -W - s^T d. The largest rise of V comes where the plant's
    // friction and bias feed energy in (s^T d < 0); adding the integral of
    // s^T d, as the theorem has it, takes that part out.
    assert!(
        s.lyapunov_max_rise_with_d < s.lyapunov_max_rise,
        "V + int s^T d rose by {} against {} for V alone",
        s.lyapunov_max_rise_with_d,
        s.lyapunov_max_rise
    );
}

#[test]
fn setpoint_hidden_target_the_person_guides_the_arm_to_a_target_the_robot_does_not_know() {
    // Scenario 2's story: the robot knows its goal only approximately; the
    // person takes over inside the circle and brings the arm 36 mm away.
    let exp = srx_tests::files::experiment("setpoint-hidden-target.toml", "setpoint-hidden-target");
    let (s, dir) = run_demo(&exp, "setpoint-hidden-target");
    assert_clean_run(&s, &exp);
    let st = states(&dir);
    let run = assert_setpoint_run(&st, SetpointRegion::shipped());
    assert_eq!(s.human_region_cycles, run.human_cycles as u64);
    let err = s.final_error.unwrap();
    assert!(err < 0.002, "final |r - target| = {err} m");
    let to_rd = s.final_error_to_r_d.unwrap();
    assert!((0.03..0.04).contains(&to_rd), "final |r - r_d| = {to_rd} m");
}

#[test]
fn lyapunov_function_does_not_rise_in_the_robot_region_without_measurement_noise() {
    // (17): without the person, Vdot = -W - s^T d, so V + int s^T d must not
    // rise. The plant's friction d stays in (the check integrates it); only
    // the PSD noise is switched off, which otherwise moves V through the
    // measured x (see Summary::lyapunov_nonincreasing_in_robot_region).
    let exp = shipped("visual-tracking");
    let noisy = "noise_v = 0.002";
    assert_eq!(exp.text.matches(noisy).count(), 1);
    let text: &'static str = Box::leak(exp.text.replace(noisy, "noise_v = 0.0").into_boxed_str());
    let quiet = BuiltinExperiment { text, ..exp };
    let (s, _) = run_demo(&quiet, "visual-tracking-no-psd-noise");
    assert_eq!(s.outcome, "completed");
    assert!(s.lyapunov_cycles_checked > 10_000, "{s:#?}");
    assert!(
        s.lyapunov_nonincreasing_in_robot_region,
        "V rose in {} of {} cycles, by up to {}",
        s.lyapunov_cycles_rising, s.lyapunov_cycles_checked, s.lyapunov_max_rise
    );
}

// ---------------------------------------------------------------------------
// Faults, with the real simulated ECU and the paper's law.

/// Keeps every cycle record and every frame the controller sent.
#[derive(Default)]
struct Keep {
    states: Vec<CycleRecord>,
    sent: Vec<Frame>,
}

impl RecordSink for Keep {
    fn frame(&mut self, dir: FrameDir, _t: Timestamp, frame: &Frame) {
        if dir == FrameDir::Tx {
            self.sent.push(*frame);
        }
    }
    fn state(&mut self, rec: &CycleRecord) {
        self.states.push(*rec);
    }
}

/// The ECU's endpoint, falling silent once it has seen `Sync(mute_at)`: it
/// still receives, but nothing it sends reaches the bus.
struct Mute {
    inner: MemEndpoint,
    mute_at: u32,
    muted: bool,
}

impl Bus for Mute {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if self.muted { Ok(()) } else { self.inner.send(frame) }
    }
    fn recv(&mut self, timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        let r = self.inner.recv(timeout)?;
        if let Some(tf) = &r
            && frames::decode_sync(&tf.frame).is_some_and(|k| k >= self.mute_at)
        {
            self.muted = true;
        }
        Ok(r)
    }
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn now(&self) -> Timestamp {
        self.inner.now()
    }
}

/// The setpoint experiment (2 s) with the sim ECU on its own thread: the
/// ECU's endpoint goes through `ecu_bus`, the controller's through `ctl_bus`;
/// `third` may start another node on the bus.
fn run_faulted(
    name: &str,
    ecu_bus: impl FnOnce(MemEndpoint) -> Box<dyn Bus + Send>,
    ctl_bus: impl FnOnce(MemEndpoint) -> Box<dyn Bus>,
    third: impl FnOnce(&MemBus) -> Option<std::thread::JoinHandle<()>>,
) -> (RunResult, Keep) {
    let exp = shipped("setpoint");
    let ctl_cfg = ControllerConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let sim_cfg = SimConfig::parse(exp.text, Path::new(exp.file)).unwrap();
    let bus = MemBus::with_queue_len(name, Arc::new(SystemClock), 1 << 16);
    let mut ctl = ctl_bus(bus.endpoint());
    let ecu_ep = ecu_bus(bus.endpoint());
    let other = third(&bus);
    // The ECU's run may end in a bus error (the fault tests break its bus).
    let ecu = EcuThread::spawn(ecu_ep, sim_cfg);
    let mut law = PaperLaw::new(ctl_cfg.law().unwrap());
    let mut keep = Keep::default();
    let mut loop_cfg = ctl_cfg.loop_config(ClockMode::Lockstep, false);
    loop_cfg.cycles = 1000;
    loop_cfg.confirmed = true; // the test confirms enabling for the operator
    let stop = AtomicBool::new(false);
    let r = cycle::run(
        ctl.as_mut(),
        &mut law,
        &mut keep,
        ctl_cfg.safety_limits(),
        &loop_cfg,
        &stop,
    );
    drop(ctl);
    let _ = ecu.stop();
    if let Some(h) = other {
        h.join().unwrap();
    }
    (r, keep)
}

/// After a fault: no torque applied from the fault's cycle on, every
/// TorqueCmd sent from then on is zero with Enable off, and the run's last
/// controller command is the fault's reaction (QuickStop, Disable or
/// EmergencyStop).
fn assert_safe_after(r: &RunResult, keep: &Keep) -> u64 {
    let fc = r.fault_cycle.expect("a fault cycle");
    assert!(r.reached_enabled, "the arm was never enabled");
    for s in keep.states.iter().filter(|s| s.cycle >= fc) {
        assert_eq!(s.tau_applied, None, "cycle {}", s.cycle);
    }
    let last_sync = keep
        .sent
        .iter()
        .rposition(|f| f.id == wire::SYNC_ID && frames::decode_sync(f) == Some(fc as u32))
        .expect("the fault cycle's Sync");
    for f in keep.sent[last_sync..].iter().filter(|f| f.id == wire::TORQUE_CMD_ID) {
        let (_, enable, tau, _) = frames::decode_torque_cmd(f).unwrap();
        assert!(!enable && tau == [0.0, 0.0], "{tau:?} enable {enable}");
    }
    let last_cmd = keep
        .sent
        .iter()
        .rev()
        .find_map(frames::decode_controller_cmd)
        .expect("a ControllerCmd");
    let srx_controller::cycle::Outcome::Faulted(f) = r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert_eq!(
        last_cmd.0,
        f.reaction().command() as u8,
        "the last command is not the reaction to {f:?}"
    );
    fc
}

#[test]
fn ecu_that_falls_silent_faults_within_five_periods_with_zero_torque() {
    let mute_at = 300;
    let (r, keep) = run_faulted(
        "acc-mute",
        move |ep| {
            Box::new(Mute {
                inner: ep,
                mute_at,
                muted: false,
            })
        },
        |ep| Box::new(ep),
        |_| None,
    );
    let Outcome::Faulted(f) = &r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!(matches!(f, Fault::MissingFrames { .. }), "{f:?}: {f}");
    let fc = assert_safe_after(&r, &keep);
    assert!(
        (u64::from(mute_at)..=u64::from(mute_at) + 5).contains(&fc),
        "ECU silent from cycle {mute_at}, fault at {fc}"
    );
    // Until then the law drove the arm.
    assert!(keep.states.iter().any(|s| s.tau_applied.is_some()));
}

#[test]
fn corrupted_joint_velocity_frames_fault_and_the_message_names_the_id() {
    let cfg = FaultConfig {
        flip: 0.1,
        direction: Direction::Recv,
        only_ids: vec![wire::JOINT_VELOCITY_ID],
        ..FaultConfig::default()
    };
    let (r, keep) = run_faulted(
        "acc-flip",
        |ep| Box::new(ep),
        move |ep| Box::new(FaultyBus::new(ep, cfg, 11).unwrap()),
        |_| None,
    );
    let Outcome::Faulted(f) = &r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!(
        matches!(
            f,
            Fault::E2eErrors {
                id: SensorId::JointVelocity,
                ..
            }
        ),
        "{f:?}: {f}"
    );
    let msg = f.to_string();
    assert!(msg.contains(&format!("0x{:03X}", wire::JOINT_VELOCITY_ID)), "{msg}");
    assert!(msg.contains("JointVelocity"), "{msg}");
    assert_safe_after(&r, &keep);
}

#[test]
fn torque_cmd_from_a_third_node_faults() {
    let spoof_at = 200u32;
    let (r, keep) = run_faulted(
        "acc-spoof",
        |ep| Box::new(ep),
        |ep| Box::new(ep),
        |bus| {
            let mut ep = bus.endpoint();
            Some(std::thread::spawn(move || {
                // Wait for Sync(spoof_at), then command a torque of our own.
                let give_up = std::time::Instant::now() + Duration::from_secs(60);
                while std::time::Instant::now() < give_up {
                    match ep.recv(Duration::from_millis(50)) {
                        Ok(Some(tf)) if frames::decode_sync(&tf.frame) == Some(spoof_at) => {
                            let cmd = TorqueCmd::new(TorqueCmdEnable::On, 5.0, 0.0)
                                .unwrap()
                                .sealed(u64::from(spoof_at));
                            ep.send(&cmd.to_frame()).unwrap();
                            return;
                        }
                        Ok(_) => {}
                        Err(_) => return,
                    }
                }
            }))
        },
    );
    let Outcome::Faulted(f) = &r.outcome else {
        panic!("{:?}", r.outcome)
    };
    assert!(
        matches!(f, Fault::ForeignMaster { id } if *id == wire::TORQUE_CMD_ID),
        "{f:?}: {f}"
    );
    assert!(f.to_string().contains(&format!("0x{:03X}", wire::TORQUE_CMD_ID)), "{f}");
    let fc = assert_safe_after(&r, &keep);
    // The spoofer is a thread of its own: on a loaded machine it may send a
    // few lockstep cycles (microseconds each) after Sync(spoof_at); the
    // controller faults in the cycle the frame reaches it, never before.
    assert!(
        (u64::from(spoof_at)..=u64::from(spoof_at) + 50).contains(&fc),
        "fault at {fc}"
    );
}
