//! The ODrive joint backend end to end: the controller's loop against two
//! emulated ODrive S1 drives (CANSimple 0.6) and the force sensor and PSD
//! camera nodes, on a memory bus, lockstep. Short runs of
//! `experiments/odrive/setpoint.toml`; the bad inputs each give their one
//! line naming the joint, the node and the vendor's name, with nothing enabled.
//! Both experiment files' first seconds through the demo are held to the
//! acceptance criteria that apply to a run's beginning
//! (`support::PREFIX_CRITERIA`); the full runs are the demo command's.

use srx_controller::config::ControllerConfig;
use srx_controller::cycle::{self, ClockMode, CycleRecord, FrameDir, Outcome, RecordSink, RunResult};
use srx_controller::paper_law::PaperLaw;
use srx_controller::runner::RunSpec;
use srx_controller::safety::{Fault, State};
use srx_driver::bus::SystemClock;
use srx_driver::bus::mem::MemBus;
use srx_driver::frame::{Frame, Timestamp};
use srx_drives::odrive::{AxisState, ControlMode, InputMode, Message, OdriveError, decode};
use srx_sim_ecu::SimConfig;
use srx_sim_ecu::drives::odrive::{Injection, OdriveArm};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

const FILE: &str = "experiments/odrive/setpoint.toml";
const TEXT: &str = include_str!("../../../experiments/odrive/setpoint.toml");

/// The frames the controller sent and its cycle records.
#[derive(Default)]
struct Kept {
    tx: Vec<Frame>,
    states: Vec<CycleRecord>,
}

impl RecordSink for Kept {
    fn frame(&mut self, dir: FrameDir, _t: Timestamp, frame: &Frame) {
        if dir == FrameDir::Tx {
            self.tx.push(*frame);
        }
    }
    fn state(&mut self, rec: &CycleRecord) {
        self.states.push(*rec);
    }
}

fn shortened(duration_s: f64, answer_timeout_s: f64) -> String {
    TEXT.replacen("duration_s = 25.0", &format!("duration_s = {duration_s}"), 1)
        .replacen(
            "answer_timeout_s = 0.5 ",
            &format!("answer_timeout_s = {answer_timeout_s} "),
            1,
        )
}

/// Run the controller `duration_s` against the emulation `arm` makes of the
/// file, waiting up to `collect` per lockstep cycle.
fn run(
    duration_s: f64,
    answer_timeout_s: f64,
    collect: Duration,
    arm: impl FnOnce(OdriveArm) -> OdriveArm,
) -> (RunResult, Kept) {
    let text = shortened(duration_s, answer_timeout_s);
    let cfg = ControllerConfig::parse(&text, Path::new(FILE)).expect("controller config");
    let sim_cfg = SimConfig::parse(&text, Path::new(FILE)).expect("sim config");
    let bus = MemBus::new("odrive-test", Arc::new(SystemClock));
    let mut ctl = bus.endpoint();
    let mut sim = bus.endpoint();
    drop(bus);
    let stop = Arc::new(AtomicBool::new(false));
    let mut emulated = arm(OdriveArm::new(&sim_cfg, 7));
    let sim_stop = stop.clone();
    let thread = std::thread::spawn(move || {
        let _ = srx_sim_ecu::drives::run(&mut sim, &mut emulated, Duration::from_millis(50), &sim_stop);
    });
    let mut spec = RunSpec::new(&cfg, ClockMode::Lockstep, false);
    spec.loop_cfg.confirmed = true;
    spec.loop_cfg.lockstep_timeout = collect;
    spec.loop_cfg.ready_timeout = Duration::from_secs(60);
    let mut law = PaperLaw::new(cfg.law().expect("law"));
    let mut kept = Kept::default();
    let never = AtomicBool::new(false);
    let r = cycle::run(&mut ctl, &mut law, &mut kept, spec.limits, &spec.loop_cfg, &never);
    stop.store(true, Ordering::Release);
    drop(ctl);
    thread.join().expect("emulation thread");
    (r, kept)
}

fn messages(tx: &[Frame]) -> Vec<(u8, Message)> {
    tx.iter().filter_map(|f| decode(f).ok()).collect()
}

#[test]
fn a_short_setpoint_run_enables_both_drives_and_drives_them_with_set_input_torque() {
    let (r, kept) = run(1.5, 0.5, Duration::from_secs(5), |a| a);
    assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.outcome);
    assert!(r.reached_enabled);
    assert_eq!(r.stats.missed, 0, "{}", r.stats);
    // No SRX-4CH command frame goes out on a bus of drives.
    assert!(
        kept.tx.iter().all(|f| f.id != 0x044 && f.id != 0x010),
        "TorqueCmd or ControllerCmd sent"
    );
    let m = messages(&kept.tx);
    for node in [8, 9] {
        let of = |want: &dyn Fn(&Message) -> bool| m.iter().position(|(n, x)| *n == node && want(x));
        let mode = of(&|x| {
            *x == Message::SetControllerMode {
                control: ControlMode::Torque,
                input: InputMode::Passthrough,
            }
        })
        .expect("Set_Controller_Mode torque/passthrough");
        let closed = of(&|x| *x == Message::SetAxisState(AxisState::ClosedLoopControl)).expect("closed loop");
        let first_torque = of(&|x| matches!(x, Message::SetInputTorque(t) if *t != 0.0)).expect("a torque");
        assert!(
            mode < closed && closed < first_torque,
            "node {node}: {mode} {closed} {first_torque}"
        );
        // Every cycle feeds the drive's watchdog with a Set_Input_Torque
        // (and Enable sends one more, zero, before CLOSED_LOOP_CONTROL).
        let torques = m
            .iter()
            .filter(|(n, x)| *n == node && matches!(x, Message::SetInputTorque(_)))
            .count() as u64;
        assert_eq!(torques, r.stats.cycles + 1, "node {node}");
        // The run ends with the drive idle.
        let last = m
            .iter()
            .rev()
            .find(|(n, x)| *n == node && matches!(x, Message::SetAxisState(_)));
        assert_eq!(last.map(|(_, x)| *x), Some(Message::SetAxisState(AxisState::Idle)));
    }
    // The law moved the arm: the joint angles (through gear, direction and
    // offset) left the start, and the torque sent is the law's through the gear.
    let first = kept.states.first().expect("states").inputs.q;
    let last = kept.states.last().expect("states").inputs.q;
    assert!(
        (first[0] - 1.7123).abs() < 1e-3 && (first[1] - 1.8255).abs() < 1e-3,
        "{first:?}"
    );
    assert!(
        (last[0] - first[0]).abs() + (last[1] - first[1]).abs() > 0.01,
        "{first:?} -> {last:?}"
    );
    let rec = kept
        .states
        .iter()
        .rev()
        .find(|s| s.tau_applied.is_some())
        .expect("a torque applied");
    let tau = rec.tau_applied.expect("tau");
    let sent: Vec<f32> = m
        .iter()
        .filter_map(|(_, x)| match x {
            Message::SetInputTorque(t) => Some(*t),
            _ => None,
        })
        .collect();
    // Joint 1: 15:1, joint 2: 6:1 mounted mirrored.
    assert!(
        sent.iter().any(|t| (f64::from(*t) - tau[0] / 15.0).abs() < 1e-5),
        "{tau:?}"
    );
    assert!(
        sent.iter().any(|t| (f64::from(*t) + tau[1] / 6.0).abs() < 1e-5),
        "{tau:?}"
    );
}

/// The run faulted on a drive before anything was enabled, with one line.
/// `silent`: a joint never answers, which holds every lockstep cycle for
/// the whole collect timeout; its answer timeout counts cycles (experiment
/// time), so a short one (50 ms) keeps the run to seconds.
fn bad(what: &str, silent: bool, arm: impl FnOnce(OdriveArm) -> OdriveArm, needles: &[&str]) {
    let (r, kept) = if silent {
        run(2.0, 0.05, Duration::from_millis(50), arm)
    } else {
        run(2.0, 0.5, Duration::from_secs(5), arm)
    };
    let Outcome::Faulted(f @ Fault::Drive(_)) = r.outcome else {
        panic!("{what}: {:?} (reached enabled: {})", r.outcome, r.reached_enabled);
    };
    assert!(!r.reached_enabled, "{what}");
    assert!(kept.states.iter().all(|s| s.state != State::Enabled), "{what}");
    let line = f.to_string();
    assert!(!line.contains('\n'), "{what}: {line}");
    for n in needles {
        assert!(line.contains(n), "{what}: {line:?} lacks {n:?}");
    }
}

#[test]
fn a_node_that_does_not_answer_is_named_with_its_joint() {
    bad(
        "silent",
        true,
        |a| a.inject(1, Injection::Silent),
        &["joint 2 (node 9)", "no Heartbeat in 50 ms"],
    );
}

#[test]
fn a_drive_in_error_at_start_is_named_by_the_vendors_error() {
    bad(
        "error at start",
        false,
        |a| a.inject(0, Injection::ErrorAtStart(OdriveError::DRV_FAULT)),
        &["joint 1 (node 8)", "DRV_FAULT"],
    );
}

#[test]
fn a_wrong_node_id_names_the_node_that_answers_instead() {
    bad(
        "wrong node id",
        true,
        |a| a.inject(1, Injection::NodeId(10)),
        &["joint 2 (node 9)", "node 10 answers instead", "arm.joint[2].node_id"],
    );
}

#[test]
fn a_drive_in_the_wrong_control_mode_is_caught_before_enabled() {
    bad(
        "position control",
        false,
        |a| a.inject(0, Injection::StuckInMode(ControlMode::Position)),
        &["joint 1 (node 8)", "not in TORQUE_CONTROL/PASSTHROUGH", "Torque_Target"],
    );
}

#[test]
fn a_reply_from_an_unexpected_node_is_a_fault() {
    bad(
        "unexpected node",
        false,
        |a| a.with_extra_node(12),
        &["CAN node 12", "no joint of this arm"],
    );
}

#[test]
fn a_drive_that_refuses_closed_loop_is_named_with_its_procedure_result() {
    bad(
        "not calibrated",
        false,
        |a| a.inject(0, Injection::NotCalibrated),
        &["joint 1 (node 8)", "refused CLOSED_LOOP_CONTROL", "NOT_CALIBRATED"],
    );
}

#[test]
fn bad_arm_sections_are_one_line_naming_the_key() {
    for (from, to, key) in [
        ("joints = \"odrive\"", "joints = \"odrv\"", "arm.joints"),
        ("node_id = 8 ", "node_id = 1 ", "arm.joint[1].node_id"),
        ("node_id = 9 ", "node_id = 8 ", "arm.joint[2].node_id"),
        ("gear_ratio = 6.0", "gear_ratio = 0.0", "arm.joint[2].gear_ratio"),
        ("encoder_ms = 2 ", "encoder_ms = 5 ", "arm.odrive.encoder_ms"),
    ] {
        let text = TEXT.replacen(from, to, 1);
        assert_ne!(text, TEXT, "{from}");
        let e = ControllerConfig::parse(&text, Path::new(FILE))
            .expect_err(to)
            .to_string();
        assert!(e.contains(key) && !e.contains('\n'), "{to}: {e}");
        let e = SimConfig::parse(&text, Path::new(FILE)).expect_err(to).to_string();
        assert!(e.contains(key) && !e.contains('\n'), "{to}: {e}");
    }
}

/// `dbc/odrive-cansimple.dbc`, read by our loader: every frame the backend
/// and the emulation exchange decodes to the values and names they mean.
#[test]
fn the_cansimple_dbc_decodes_what_backend_and_drives_exchange() {
    use srx_driver::dbc::{Database, Lookup};
    use srx_drives::odrive::{AxisError, Heartbeat, ProcedureResult, encode};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../dbc/odrive-cansimple.dbc");
    let db = Database::from_file(&path).expect("our loader reads the CANSimple DBC");
    let hb = Message::Heartbeat(Heartbeat {
        axis_error: AxisError(OdriveError::WATCHDOG_TIMER_EXPIRED),
        axis_state: AxisState::Idle,
        procedure_result: ProcedureResult::Success,
        trajectory_done: true,
    });
    // (node, message, DBC message name, [(signal, value, value-table label)])
    type Case<'a> = (u8, Message, &'a str, &'a [(&'a str, f64, Option<&'a str>)]);
    let cases: [Case; 4] = [
        (
            9,
            hb,
            "J2_Heartbeat",
            &[
                (
                    "Axis_Error",
                    f64::from(OdriveError::WATCHDOG_TIMER_EXPIRED),
                    Some("WATCHDOG_TIMER_EXPIRED"),
                ),
                ("Axis_State", 1.0, Some("IDLE")),
            ],
        ),
        (
            8,
            Message::SetInputTorque(-0.75),
            "J1_Set_Input_Torque",
            &[("Input_Torque", -0.75, None)],
        ),
        (
            8,
            Message::SetControllerMode {
                control: ControlMode::Torque,
                input: InputMode::Passthrough,
            },
            "J1_Set_Controller_Mode",
            &[
                ("Control_Mode", 1.0, Some("TORQUE_CONTROL")),
                ("Input_Mode", 1.0, Some("PASSTHROUGH")),
            ],
        ),
        (
            9,
            Message::EncoderEstimates {
                pos_turns: 4.5,
                vel_turns_s: -0.125,
            },
            "J2_Get_Encoder_Estimates",
            &[("Pos_Estimate", 4.5, None), ("Vel_Estimate", -0.125, None)],
        ),
    ];
    for (node, m, name, want) in cases {
        let f = encode(node, &m);
        let Ok(Lookup::Known(d)) = db.decode(&f) else {
            panic!("{name}: 0x{:03X} not in the DBC", f.id);
        };
        assert_eq!(d.name(), name);
        for (sig, value, label) in want {
            let s = d.signals().find(|s| s.name() == *sig).expect(sig);
            assert_eq!((s.value, s.label), (*value, *label), "{name}.{sig}");
        }
    }
    // The peer: cantools loads it strictly and decodes a Heartbeat the same way.
    let Some(py) = srx_testkit::peers::python() else { return };
    let script = format!(
        "import cantools; db = cantools.database.load_file({:?}, strict=True); \
         m = db.get_message_by_name('J2_Heartbeat'); \
         print(len(db.messages), hex(m.frame_id), m.decode(bytes({:?}))['Axis_Error'])",
        path.display().to_string(),
        encode(9, &hb).data()
    );
    let out = std::process::Command::new(py)
        .args(["-c", &script])
        .output()
        .expect("python");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(text.trim(), "24 0x121 WATCHDOG_TIMER_EXPIRED");
}

const ODRIVE_SETPOINT: srx_app::demo::BuiltinExperiment = srx_app::demo::BuiltinExperiment {
    name: "odrive-setpoint",
    file: FILE,
    text: TEXT,
};

const ODRIVE_VISUAL_TRACKING: srx_app::demo::BuiltinExperiment = srx_app::demo::BuiltinExperiment {
    name: "odrive-visual-tracking",
    file: "experiments/odrive/visual-tracking.toml",
    text: include_str!("../../../experiments/odrive/visual-tracking.toml"),
};

#[test]
fn the_first_seconds_of_both_experiments_on_two_odrive_s1_meet_the_criteria_that_apply() {
    for exp in [ODRIVE_SETPOINT, ODRIVE_VISUAL_TRACKING] {
        let (failed, s) = crate::support::prefix_acceptance(exp, 2.5, exp.name);
        assert!(failed.is_empty(), "{}: fails {failed:?}\n{s:#?}", exp.name);
        assert!(s.region_entry_time_s.is_some(), "{}: {s:#?}", exp.name);
        assert!(s.max_torque_nm > 0.0, "{s:#?}");
    }
}
