//! A bus of several protocols: `--dbc` given once per DBC. The SRX-4CH
//! sensor nodes' frames beside MIT-mode drives (`dbc/cubemars-mit.dbc`)
//! decode in one run; two DBCs that define one id are refused with one line
//! naming both; and the mixed decoding equals cantools' over both files
//! (a peer check, `tests/peers/cantools_crosscheck.py --mixed`).

use crate::support::{BIN, run, scratch, text};
use srx_testkit_io::peers;
use std::path::{Path, PathBuf};

fn repo(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
        .to_str()
        .expect("a UTF-8 path")
        .to_owned()
}

/// A Sync (SRX-4CH), a torque-only command to motor 1, motor 2's reply with
/// an over-current error, and enter-motor-mode to motor 2, as candump -L.
fn mixed_log(d: &Path) -> PathBuf {
    let p = d.join("mixed.log");
    std::fs::write(
        &p,
        "(1700000000.000000) vcan0 020#07000000\n\
         (1700000000.000100) vcan0 001#8000800000000800\n\
         (1700000000.000200) vcan0 000#0280008008001E02\n\
         (1700000000.000300) vcan0 002#FFFFFFFFFFFFFFFC\n",
    )
    .unwrap();
    p
}

fn lines(out: &[u8]) -> Vec<serde_json::Value> {
    text(out)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

#[test]
fn decode_with_two_dbcs_names_the_frames_of_both_protocols() {
    let d = scratch("mixed-bus");
    let log = mixed_log(&d);
    let (srx, mit) = (repo("dbc/srx4ch.dbc"), repo("dbc/cubemars-mit.dbc"));
    let o = run(&["decode", "--dbc", &srx, "--dbc", &mit, log.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v = lines(&o.stdout);
    let names: Vec<_> = v.iter().map(|r| r["name"].as_str().unwrap_or("?")).collect();
    assert_eq!(names, ["Sync", "MitCmd1", "MitReply", "MitCmd2"]);
    assert_eq!(v[0]["signals"]["Cycle"], 7);
    // kp = kd = 0: a torque-only command.
    assert_eq!(v[1]["signals"]["Kp"], 0);
    assert_eq!(v[1]["signals"]["Kd"], 0);
    // The reply's id byte selects motor 2's signals only.
    let reply = v[2]["signals"].as_object().unwrap();
    assert_eq!(reply["MotorId"], 2);
    assert!(
        reply.contains_key("Torque2") && !reply.contains_key("Torque1"),
        "{reply:?}"
    );
    assert_eq!(v[2]["labels"]["Error"], "OverCurrent");
    // With the SRX-4CH DBC alone the drives' frames are foreign.
    let o = run(&["decode", "--dbc", &srx, log.to_str().unwrap()]);
    let v = lines(&o.stdout);
    assert!(v[1]["name"].is_null() && v[2]["name"].is_null(), "{v:?}");
}

#[test]
fn two_dbcs_that_define_one_id_are_one_line_naming_both_messages() {
    let d = scratch("mixed-bus-clash");
    let log = mixed_log(&d);
    let other = d.join("other.dbc");
    std::fs::write(
        &other,
        "VERSION \"\"\nNS_ :\nBS_:\nBU_: X\nBO_ 1 Elsewhere: 8 X\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" X\n",
    )
    .unwrap();
    let o = run(&[
        "decode",
        "--dbc",
        &repo("dbc/cubemars-mit.dbc"),
        "--dbc",
        other.to_str().unwrap(),
        log.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = text(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("id 1") && err.contains("MitCmd1") && err.contains("Elsewhere"),
        "{err}"
    );
    assert!(o.stdout.is_empty());
}

#[test]
fn a_mixed_bus_decodes_as_cantools_decodes_it_with_both_dbcs() {
    let Some(py) = peers::python() else { return };
    let o = std::process::Command::new(py)
        .arg(repo("tests/peers/cantools_crosscheck.py"))
        .args(["--srxcan", BIN, "--count", "300", "--mixed"])
        .args([repo("dbc/srx4ch.dbc"), repo("dbc/cubemars-mit.dbc")])
        .output()
        .expect("run the python peer");
    assert!(o.status.success(), "{}\n{}", text(&o.stdout), text(&o.stderr));
    assert!(text(&o.stdout).contains("agree"), "{}", text(&o.stdout));
}
