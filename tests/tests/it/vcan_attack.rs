//! Issue #15's attack on a real vcan0 (in the VM): `srx-sim-ecu` and
//! `srx-controller run` as processes with the same `--key`, in lockstep,
//! twice with the same seed: once unattacked, once with a third process
//! (`tests/vm/scenarios/inject.py`, python's own CAN socket, no key) that
//! injects forged TorqueCmds (CRC and alive counter right, MAC wrong),
//! replays genuine TorqueCmds captured in earlier cycles and sends
//! ControllerCmd Disable and EmergencyStop without the key. Judged on the
//! host: both runs complete; the ECU refused and counted every injected
//! frame (EcuStatus RejectedAuth, from candump's capture), the controller
//! recorded each as a security event (`/controller/security` in run.mcap);
//! the arm's path equals the unattacked run's to 0.1 mm.
//! `attack_membus.rs` is the same scenario on the memory bus.
//!
//! Run with `bash tests/vm/run-tests.sh` (or, after `tests/vm/setup.sh` and
//! `cargo build --release -p srx-app`:
//! `SRX_BIN_DIR=target/release cargo test -p srx-tests --test it vcan_attack:: -- --ignored --nocapture`).

use std::path::{Path, PathBuf};
use std::time::Duration;

use srx_driver::messages::EcuStatus;
use srx_sim_ecu::SimConfig;
use srx_tests::capture::{Capture, ECU_STATUS_ID, TORQUE_CMD_ID};
use srx_tests::recording::{Recording, read_candump};
use srx_tests::states::{assert_same_path, pair};
use srx_tests::vm::{VmOptions, bin_dir, run_on_vcan_with, workspace_root};

/// The whole VM run, boot and both runs included.
const TIMEOUT: Duration = Duration::from_secs(600);

/// experiments/setpoint.toml for 2 s, with the VM's longer lockstep collect
/// timeout (see vcan_e2e.rs `lockstep_copy`).
fn experiment(dir: &Path) -> PathBuf {
    let src = workspace_root().join("experiments/setpoint.toml");
    let text = std::fs::read_to_string(&src).unwrap_or_else(|e| panic!("{}: {e}", src.display()));
    let line = "duration_s = 25.0 ";
    assert_eq!(text.matches(line).count(), 1, "{} has no '{line}'", src.display());
    let text = text.replace(line, "duration_s = 2.0 ")
        + "\n# vcan_attack (emulated VM): a longer wall-clock collect timeout, no change to the run\n\
           [controller.cycle]\nlockstep_timeout_ms = 2000.0\n";
    let path = dir.join("attack-setpoint.toml");
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    path
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// The end effector's path per cycle \[m\], from the recorded joint angles.
fn path(rec: &Recording, kin: &srx_arm::model::Kinematics) -> Vec<(u64, [f64; 2])> {
    rec.state_json
        .iter()
        .map(|s| {
            let q = pair(&s["q"]);
            let r = kin.position(&srx_arm::model::Vec2::new(q[0], q[1]));
            (s["cycle"].as_u64().unwrap_or(u64::MAX), [r[0], r[1]])
        })
        .collect()
}

#[test]
#[ignore = "needs the VM harness: bash tests/vm/run-tests.sh"]
fn forged_replayed_and_keyless_commands_on_vcan0_are_refused_and_the_path_is_the_unattacked_one() {
    let bin = bin_dir(&["srx-controller", "srx-sim-ecu"], &["srx-app"]);
    let root = workspace_root();
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("vcan_attack");
    std::fs::create_dir_all(&out).unwrap();
    let exp = experiment(&out);
    let script = root.join("tests/vm/scenarios/attack.sh");
    let (out_s, script_s, exp_s) = (
        out.display().to_string(),
        script.display().to_string(),
        exp.display().to_string(),
    );
    let opts = VmOptions::new(TIMEOUT)
        .out_dir(&out)
        .env("SRX_BIN_DIR", &bin.display().to_string())
        .env("NO_COLOR", "1")
        .env("RUST_LOG", "info");
    let vm = run_on_vcan_with(&["bash", &script_s, &out_s, &exp_s], &opts).unwrap_or_else(|e| panic!("{e}"));
    let steps = format!(
        "{}{}",
        read(&out.join("clean/steps.log")),
        read(&out.join("attacked/steps.log"))
    );
    eprintln!("attack scenario: VM wall time {:.1} s\n{steps}", vm.wall.as_secs_f64());
    assert!(
        vm.success(),
        "the scenario could not carry out its steps (status {}): {}\nsteps:\n{steps}",
        vm.status,
        vm.stderr
    );
    let (clean, attacked) = (out.join("clean"), out.join("attacked"));
    for d in [&clean, &attacked] {
        assert_eq!(
            read(&d.join("ctl.rc")).trim(),
            "0",
            "{}: the controller did not complete:\n{}\n{}",
            d.display(),
            read(&d.join("ctl.stdout")),
            read(&d.join("ctl.stderr"))
        );
    }
    assert_eq!(
        read(&attacked.join("inject.rc")).trim(),
        "0",
        "{}",
        read(&attacked.join("inject.stderr"))
    );

    // What the attacker sent: forged and replayed TorqueCmds, Disable and EmergencyStop.
    let sent = read_candump(&attacked.join("inject.log")).unwrap_or_else(|e| panic!("inject.log: {e}"));
    let n = sent.len() as u64;
    let torque = sent.iter().filter(|(_, f)| f.id == TORQUE_CMD_ID).count() as u64;
    assert_eq!(n - torque, 2, "Disable and EmergencyStop");
    assert!(torque >= 30, "{torque} TorqueCmds injected");
    assert!(n < 127, "RejectedAuth below its saturation: exact counts");

    // The ECU refused every one and counted it (its last EcuStatus on the bus).
    let last_status = |dir: &Path| {
        let cap = Capture::read(dir.join("capture.log")).unwrap_or_else(|e| panic!("{e}"));
        let f = cap
            .frames
            .iter()
            .rev()
            .find(|c| c.frame.id == ECU_STATUS_ID)
            .expect("an EcuStatus in the capture")
            .frame;
        EcuStatus::from_frame(&f).unwrap()
    };
    let st = last_status(&attacked);
    assert_eq!(st.rejected_auth_raw(), n, "every injected frame refused as auth");
    assert_eq!(
        (
            st.rejected_crc_raw(),
            st.rejected_counter_raw(),
            st.rejected_limit_raw(),
            st.rejected_state_raw()
        ),
        (0, 0, 0, 0)
    );
    assert_eq!(last_status(&clean).rejected_auth_raw(), 0);

    // The controller recorded each as a security event and said so.
    let (rec_a, rec_c) = (
        Recording::read(&attacked.join("rec")).unwrap_or_else(|e| panic!("{e}")),
        Recording::read(&clean.join("rec")).unwrap_or_else(|e| panic!("{e}")),
    );
    assert_eq!(rec_a.topics.get("/controller/security").copied().unwrap_or(0), n);
    assert_eq!(rec_c.topics.get("/controller/security").copied().unwrap_or(0), 0);
    assert!(
        read(&attacked.join("ctl.stdout")).contains(&format!("security events {n} ")),
        "{}",
        read(&attacked.join("ctl.stdout"))
    );

    // The same path, cycle by cycle, to 0.1 mm.
    let kin = SimConfig::load(&exp).unwrap().plant.arm.kinematics();
    let (a, b) = (path(&rec_a, &kin), path(&rec_c, &kin));
    let worst = assert_same_path(&a, &b);
    eprintln!(
        "attack on vcan0: {n} frames injected ({torque} TorqueCmd), RejectedAuth {}, {} security events recorded, max path deviation {worst:.2e} m over {} cycles",
        st.rejected_auth_raw(),
        n,
        a.len()
    );
}
