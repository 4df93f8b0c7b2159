//! `srxcan decode` of DBCs in the forms other tools write, against cantools:
//!
//! - a DBC with extended multiplexing (`SG_MUL_VAL_` ranges, several ranges
//!   per signal, a cascaded switch) as cantools 45 writes it, decoded on
//!   random frames, equals cantools' decoding signal for signal (frames
//!   cantools refuses for a switch value no signal has decode to the
//!   switches alone here);
//! - 64-bit integer signals are written exactly in JSON lines, CSV and text.
//!
//! The cantools half needs the peers' Python (`SRX_PYTHON`, or the
//! project's `.venv`) with cantools; without one it says so and passes,
//! unless `SRX_REQUIRE_PEERS` is set.

use crate::support::{run as srxcan, text};
use srx_testkit_io::peers;
use std::path::PathBuf;
use std::process::Command;

const EXT_MUX_DBC: &str = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\n\
BO_ 100 ExtMux: 8 ECU
 SG_ D m5 : 24|8@1+ (1,0) [0|255] \"\"  ECU
 SG_ C m9 : 16|16@1+ (0.5,-10) [0|65535] \"\"  ECU
 SG_ B m2 : 16|16@1- (1,0) [0|65535] \"\"  ECU
 SG_ A m0 : 8|16@1+ (1,0) [0|65535] \"\"  ECU
 SG_ Mux1 M : 8|8@1+ (1,0) [0|255] \"\"  ECU
 SG_ Mux0 M : 0|8@1+ (1,0) [0|255] \"\"  ECU
 SG_ Always : 56|8@1+ (1,0) [0|255] \"\"  ECU

SG_MUL_VAL_ 100 Mux1 Mux0 1-1;
SG_MUL_VAL_ 100 A Mux0 0-0, 4-6;
SG_MUL_VAL_ 100 B Mux1 2-2;
SG_MUL_VAL_ 100 C Mux1 3-4, 9-9;
SG_MUL_VAL_ 100 D Mux0 5-5;
";

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("srxcan-dbc-peer-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `(signal, value)` pairs of each decoded line, sorted by name.
fn srxcan_signals(out: &str) -> Vec<Vec<(String, f64)>> {
    out.lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"));
            let mut s: Vec<(String, f64)> = v["signals"]
                .as_object()
                .map(|o| o.iter().map(|(k, x)| (k.clone(), x.as_f64().unwrap())).collect())
                .unwrap_or_default();
            s.sort_by(|a, b| a.0.cmp(&b.0));
            s
        })
        .collect()
}

#[test]
fn extended_multiplexing_decodes_as_cantools_does_on_random_frames() {
    let dir = scratch("extmux");
    let dbc = dir.join("ext.dbc");
    std::fs::write(&dbc, EXT_MUX_DBC).unwrap();
    // Random payloads; the switches mostly take values some signal has.
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut log = String::new();
    let mut hexes = Vec::new();
    for i in 0..400 {
        let mut d = next().to_le_bytes();
        let r = next();
        d[0] = [0, 1, 4, 5, 6, 1, 1, 7][(r % 8) as usize];
        d[1] = [2, 3, 4, 9, 2, 3, 4, 8][((r >> 8) % 8) as usize];
        let hex: String = d.iter().map(|b| format!("{b:02X}")).collect();
        log.push_str(&format!("({}.000000) can0 064#{hex}\n", 1000 + i));
        hexes.push(hex);
    }
    let log_path = dir.join("frames.log");
    std::fs::write(&log_path, &log).unwrap();
    let o = srxcan(&["decode", "--dbc", dbc.to_str().unwrap(), log_path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let ours = srxcan_signals(&text(&o.stdout));
    assert_eq!(ours.len(), hexes.len());
    // Every frame has Always and Mux0; Mux1 exactly when Mux0 = 1.
    for (s, h) in ours.iter().zip(&hexes) {
        let has = |n: &str| s.iter().any(|(k, _)| k == n);
        assert!(has("Always") && has("Mux0"), "{h}: {s:?}");
        assert_eq!(has("Mux1"), &h[..2] == "01", "{h}: {s:?}");
    }
    let Some(py) = peers::python() else { return };
    let script = r#"
import sys, json, cantools
db = cantools.database.load_file(sys.argv[1], strict=True)
m = db.get_message_by_name('ExtMux')
for h in sys.argv[2:]:
    try:
        print(json.dumps(m.decode(bytes.fromhex(h), decode_choices=False)))
    except cantools.database.errors.DecodeError:
        print('null')
"#;
    let py_out = Command::new(&py)
        .arg("-c")
        .arg(script)
        .arg(&dbc)
        .args(&hexes)
        .output()
        .expect("run the peers' python");
    if !py_out.status.success() && String::from_utf8_lossy(&py_out.stderr).contains("No module named 'cantools'") {
        assert!(
            std::env::var_os("SRX_REQUIRE_PEERS").is_none(),
            "cantools missing: pip install cantools"
        );
        eprintln!("skipped: no cantools");
        return;
    }
    assert!(py_out.status.success(), "{}", text(&py_out.stderr));
    let mut compared = 0;
    for ((line, s), h) in text(&py_out.stdout).lines().zip(&ours).zip(&hexes) {
        if line == "null" {
            // cantools refuses a switch value no signal has; srxcan decodes
            // what is present (the switches and Always).
            continue;
        }
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let mut want: Vec<(String, f64)> = v
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, x)| (k.clone(), x.as_f64().unwrap()))
            .collect();
        want.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(s, &want, "frame {h}");
        compared += 1;
    }
    assert!(compared > 200, "only {compared} frames compared");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sixty_four_bit_integers_are_written_exactly_in_every_format() {
    let dir = scratch("u64");
    let dbc = dir.join("wide.dbc");
    std::fs::write(
        &dbc,
        "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\nBO_ 1 Wide: 8 ECU\n SG_ U : 0|64@1+ (1,0) [0|0] \"\" ECU\n\nBO_ 2 Signed: 8 ECU\n SG_ S : 0|64@1- (1,0) [0|0] \"\" ECU\n",
    )
    .unwrap();
    let log = dir.join("wide.log");
    // 2^53 + 1, 2^64 - 1, and -2^63 + 1 in a signed signal.
    std::fs::write(
        &log,
        "(1.000000) can0 001#0100000000002000\n(2.000000) can0 001#FFFFFFFFFFFFFFFF\n(3.000000) can0 002#0100000000000080\n",
    )
    .unwrap();
    let want = ["9007199254740993", "18446744073709551615", "-9223372036854775807"];
    for format in ["jsonl", "csv", "text"] {
        let o = srxcan(&[
            "decode",
            "--format",
            format,
            "--dbc",
            dbc.to_str().unwrap(),
            log.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let out = text(&o.stdout);
        for w in want {
            assert!(out.contains(w), "{format}: {w} missing in\n{out}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_built_in_protocol_applies_to_our_logs_only_and_stats_says_which_dbc_it_used() {
    let dir = scratch("builtin");
    // A foreign log: ids the protocol has (0x010 ControllerCmd, 0x300
    // EcuStatus) with other tools' payloads, which fail the E2E checks.
    let foreign = dir.join("foreign.log");
    let mut log = String::new();
    for i in 0..100u32 {
        log.push_str(&format!(
            "({}.{:06}) can0 010#{:02X}11223344556677\n",
            100 + i / 100,
            (i % 100) * 10_000,
            i
        ));
        log.push_str(&format!(
            "({}.{:06}) can0 300#{:02X}AABBCCDDEEFF00\n",
            100 + i / 100,
            (i % 100) * 10_000 + 5,
            i
        ));
    }
    std::fs::write(&foreign, log).unwrap();
    let f = foreign.to_str().unwrap();
    let o = srxcan(&["stats", f]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t = text(&o.stdout);
    assert!(!t.contains("ControllerCmd") && !t.contains("e2e "), "{t}");
    assert!(t.contains("DBC: none"), "{t}");
    let j: serde_json::Value =
        serde_json::from_slice(&srxcan(&["stats", "--json", f]).stdout).expect("stats --json is JSON");
    assert!(
        j["dbc"]
            .as_str()
            .is_some_and(|d| d.starts_with("none: the log is not SRX-4CH's")),
        "{j}"
    );
    let o = srxcan(&["decode", f]);
    assert!(!text(&o.stdout).contains("ControllerCmd"), "{}", text(&o.stdout));
    // Named, it applies.
    let t = text(&srxcan(&["stats", "--dbc", "builtin", f]).stdout);
    assert!(
        t.contains("ControllerCmd") && t.contains("DBC: the built-in SRX-4CH protocol (--dbc builtin)"),
        "{t}"
    );
    // Our own log is detected.
    let ours = dir.join("ours.log");
    let o = srxcan(&["gen-log", "--frames", "2000", ours.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t = text(&srxcan(&["stats", ours.to_str().unwrap()]).stdout);
    assert!(
        t.contains("TorqueCmd") && t.contains("DBC: the built-in SRX-4CH protocol (detected"),
        "{t}"
    );
    let j: serde_json::Value =
        serde_json::from_slice(&srxcan(&["stats", "--json", ours.to_str().unwrap()]).stdout).expect("JSON");
    assert!(
        j["dbc"]
            .as_str()
            .is_some_and(|d| d.starts_with("the built-in SRX-4CH protocol (detected")),
        "{j}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn stats_counts_frames_longer_than_their_message_which_decode() {
    let dir = scratch("longer");
    let dbc = dir.join("five.dbc");
    std::fs::write(
        &dbc,
        "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\nBO_ 16 Five: 5 ECU\n SG_ V : 32|8@1+ (1,0) [0|255] \"\" ECU\n",
    )
    .unwrap();
    let log = dir.join("padded.log");
    // ECUs pad to 8 bytes; one frame is short.
    std::fs::write(
        &log,
        "(1.000000) can0 010#0000000007AAAAAA\n(1.001000) can0 010#0000000009AAAAAA\n(1.002000) can0 010#00000000\n",
    )
    .unwrap();
    let (d, l) = (dbc.to_str().unwrap(), log.to_str().unwrap());
    let out = text(&srxcan(&["decode", "--dbc", d, l]).stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert!(lines[0].contains("\"V\": 7") && lines[1].contains("\"V\": 9"), "{out}");
    assert!(lines[2].contains("has 4 data bytes, the DBC says 5"), "{out}");
    let t = text(&srxcan(&["stats", "--dbc", d, l]).stdout);
    assert!(
        t.contains("frames longer than their DBC message (extra bytes ignored): 2"),
        "{t}"
    );
    assert!(
        t.contains("frames shorter than their DBC message (not decoded): 1"),
        "{t}"
    );
    // --json gives the same counts and names the DBC.
    let o = srxcan(&["stats", "--json", "--dbc", d, l]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("stats --json is JSON");
    assert_eq!(j["frames_longer_than_dbc"], 2, "{j}");
    assert_eq!(j["frames_shorter_than_dbc"], 1, "{j}");
    assert_eq!(j["dbc"].as_str(), Some(d), "{j}");
    std::fs::remove_dir_all(&dir).ok();
}

/// An ASC as CANoe writes it: the date is the recording machine's local time.
const ASC_BERLIN: &str = "date Sat Sep 30 15:06:13.191 2017\nbase hex  timestamps absolute\ninternal events logged\n\
Begin Triggerblock Sat Sep 30 15:06:13.191 2017\n   0.000000 Start of measurement\n\
   0.500000 1  123             Rx   d 2 01 02\nEnd TriggerBlock\n";

fn first_time(args: &[&str], tz: &str) -> f64 {
    let o = Command::new(crate::support::BIN)
        .env("TZ", tz)
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    let v: serde_json::Value = serde_json::from_str(out.lines().next().unwrap()).unwrap();
    v["t"].as_f64().unwrap()
}

#[test]
fn asc_dates_are_local_time_by_default_and_tz_says_otherwise_as_python_can_reads_them() {
    let dir = scratch("tz");
    let asc = dir.join("berlin.asc");
    std::fs::write(&asc, ASC_BERLIN).unwrap();
    let a = asc.to_str().unwrap();
    let dec = ["decode", "--dbc", "builtin", a];
    // 15:06:13.191 CEST (+02:00) is 13:06:13.191 UTC.
    let utc_instant = 1_506_776_773.191 + 0.5;
    let local = first_time(&dec, "Europe/Berlin");
    assert!((local - utc_instant).abs() < 1e-6, "{local}");
    let offset = first_time(&["decode", "--tz", "+02:00", "--dbc", "builtin", a], "UTC");
    assert!((offset - utc_instant).abs() < 1e-6, "{offset}");
    let utc = first_time(&["decode", "--tz", "utc", "--dbc", "builtin", a], "Europe/Berlin");
    assert!((utc - (utc_instant + 7200.0)).abs() < 1e-6, "{utc}");
    let bad = Command::new(crate::support::BIN)
        .args(["decode", "--tz", "mars", a])
        .output()
        .unwrap();
    assert!(
        !bad.status.success() && text(&bad.stderr).contains("no time zone"),
        "{}",
        text(&bad.stderr)
    );
    // python-can reads the date as local time too.
    let Some(py) = peers::python() else { return };
    let o = Command::new(&py)
        .env("TZ", "Europe/Berlin")
        .args([
            "-c",
            "import sys, can; print(next(iter(can.ASCReader(sys.argv[1], relative_timestamp=False))).timestamp)",
            a,
        ])
        .output()
        .unwrap();
    if !o.status.success() && text(&o.stderr).contains("No module named") {
        assert!(std::env::var_os("SRX_REQUIRE_PEERS").is_none(), "python-can missing");
        return;
    }
    let theirs: f64 = text(&o.stdout)
        .trim()
        .parse()
        .unwrap_or_else(|e| panic!("{e}: {}", text(&o.stderr)));
    assert!((theirs - local).abs() < 1e-6, "python-can {theirs}, srxcan {local}");
    std::fs::remove_dir_all(&dir).ok();
}
