//! `srxcan convert LOG... DIR --to parquet`, read back with the parquet
//! crate: every message file holds, row for row, what `srxcan decode` prints
//! for that message (values in physical units, labels), `frames.parquet`
//! every frame of the logs with its flags and bytes, and the refusals
//! (a non-empty DIR, a missing LOG, a log of another bus without --dbc)
//! write nothing.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;
use std::process::Output;

use crate::support::{run as srxcan, scratch};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int64Type, TimestampNanosecondType, UInt8Type, UInt32Type, UInt64Type};
use arrow_array::{Array, RecordBatch};
use arrow_schema::{DataType, TimeUnit};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::Value;
use srx_driver::frame::{Frame, Timestamp};
use srx_driver::log::candump::CandumpWriter;

fn ok(o: Output, what: &str) -> String {
    assert!(
        o.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).expect("utf-8")
}

fn read_parquet(path: &Path) -> (arrow_schema::SchemaRef, Vec<RecordBatch>, usize) {
    let file = File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).unwrap();
    let groups = builder.metadata().num_row_groups();
    let schema = builder.schema().clone();
    let batches = builder.build().unwrap().collect::<Result<Vec<_>, _>>().unwrap();
    (schema, batches, groups)
}

/// The frames of a second log: other ids, kinds and lengths, at times that
/// follow the generated log's.
fn odd_frames() -> Vec<(Timestamp, &'static str, Frame)> {
    let t0 = 1_700_000_100_000_000_000u64;
    let mut v = Vec::new();
    for i in 0..50u64 {
        let b = i as u8;
        let f = match i % 5 {
            0 => Frame::new_extended(0x18FF_0000 | i as u32, &[b, 1, 2]).unwrap(),
            1 => Frame::new_remote(0x321, false, 4).unwrap(),
            2 => Frame::new_error(0x80, &[0, 0, 0, 0, 0, 0, 0, b]).unwrap(),
            3 => Frame::new_fd(0x123, false, 1, &[b; 16]).unwrap(),
            // TorqueCmd (0x44) with 3 bytes instead of 8: raw only.
            _ => Frame::new(0x44, &[b, 2, 3]).unwrap(),
        };
        v.push((Timestamp(t0 + i * 1_000_000), "vcan1", f));
    }
    v
}

#[test]
fn message_files_hold_what_decode_prints_and_frames_parquet_every_frame() {
    let dir = scratch("parquet-two-logs");
    let a = dir.join("a.log");
    // 150,000 frames: several row groups of frames.parquet, several batches
    // of each message file, labelled signals (TorqueCmd.Enable, EcuStatus.State).
    ok(
        srxcan(&["gen-log", "--frames", "150000", a.to_str().unwrap()]),
        "gen-log",
    );
    let b = dir.join("b.log");
    let mut w = CandumpWriter::new(File::create(&b).unwrap());
    for (t, iface, f) in odd_frames() {
        w.write(t, iface, &f).unwrap();
    }
    w.flush().unwrap();
    drop(w);

    let out = dir.join("run");
    let o = srxcan(&[
        "convert",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        out.to_str().unwrap(),
        "--to",
        "parquet",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "convert: {stderr}");
    assert!(stderr.contains("150050 frames in frames.parquet"), "{stderr}");

    let compared = compare_with_decode(&out, &[&a, &b], &[]);
    assert!(compared > 500_000, "{compared} values compared");
    // Scaled signals are doubles with their unit; raw integers are integers.
    let (schema, ..) = read_parquet(&out.join("TorqueCmd.parquet"));
    let tau = schema.field_with_name("Tau1").unwrap();
    assert_eq!(tau.data_type(), &DataType::Float64);
    assert_eq!(tau.metadata().get("unit").map(String::as_str), Some("N.m"));
    assert_eq!(
        schema.field_with_name("AliveCounter").unwrap().data_type(),
        &DataType::Int64
    );
    assert_eq!(
        schema.field_with_name("Enable_label").unwrap().data_type(),
        &DataType::Utf8
    );

    // frames.parquet: every frame of both logs, in order, with its kind.
    let (_, batches, _) = read_parquet(&out.join("frames.parquet"));
    let all: Vec<RecordBatch> = batches;
    let rows: usize = all.iter().map(|b| b.num_rows()).sum();
    assert_eq!(rows, 150_050);
    let last = arrow_select_last(&all, 50);
    for (i, (row, (t, iface, f))) in last.iter().zip(odd_frames()).enumerate() {
        assert_eq!(row.t, t.as_nanos() as i64, "frame {i}");
        assert_eq!(row.iface, iface);
        assert_eq!(row.id, f.id);
        assert_eq!(
            row.flags,
            [f.extended, i % 5 == 1, i % 5 == 2, i % 5 == 3, i % 5 == 3, false]
        );
        assert_eq!(row.dlc as usize, if i % 5 == 3 { 10 } else { f.len() });
        assert_eq!(row.data, f.data());
        assert_eq!(row.message.as_deref(), (i % 5 == 4).then_some("TorqueCmd"));
    }
}

/// Compares every message file in `out` with what `srxcan decode` (with
/// `dbc_args`) prints for `logs`: the same messages, rows in order, times,
/// interfaces, values (a signal decode leaves out is null; decode's `null`,
/// a non-finite float, is NaN) and labels. Returns the values compared.
fn compare_with_decode(out: &Path, logs: &[&Path], dbc_args: &[&str]) -> usize {
    let mut decoded: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for log in logs {
        let mut args = vec!["decode", log.to_str().unwrap()];
        args.extend_from_slice(dbc_args);
        for line in ok(srxcan(&args), "decode").lines() {
            let v: Value = serde_json::from_str(line).unwrap();
            // Decoded frames only: not unknown ids (name null) nor known
            // ids of the wrong length (an "error" and no "signals").
            if let (Some(name), true) = (v["name"].as_str(), v["signals"].is_object()) {
                decoded.entry(name.to_string()).or_default().push(v);
            }
        }
    }
    let mut names: Vec<String> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "frames.parquet")
        .map(|f| f.trim_end_matches(".parquet").to_string())
        .collect();
    names.sort();
    assert_eq!(names, decoded.keys().cloned().collect::<Vec<_>>());

    let mut compared = 0usize;
    for (name, lines) in &decoded {
        let (schema, batches, groups) = read_parquet(&out.join(format!("{name}.parquet")));
        let rows: usize = batches.iter().map(|b| b.num_rows()).sum();
        assert_eq!(rows, lines.len(), "{name}: rows");
        assert_eq!(
            groups,
            rows.div_ceil(srx_driver::archive::ROW_GROUP_ROWS),
            "{name}: row groups"
        );
        assert_eq!(
            schema.field_with_name("t").unwrap().data_type(),
            &DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into()))
        );
        let signal_fields: Vec<String> = schema
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .filter(|n| n != "t" && n != "iface" && !n.ends_with("_label"))
            .collect();
        let mut line = lines.iter();
        for batch in &batches {
            let t = batch
                .column_by_name("t")
                .unwrap()
                .as_primitive::<TimestampNanosecondType>();
            let iface = batch.column_by_name("iface").unwrap().as_string::<i32>();
            for row in 0..batch.num_rows() {
                let want = line.next().unwrap();
                let want_t = want["t"].as_f64().unwrap();
                assert!(
                    (t.value(row) as f64 * 1e-9 - want_t).abs() < 1e-6,
                    "{name} row {row}: t {} vs {want_t}",
                    t.value(row)
                );
                assert_eq!(iface.value(row), want["iface"].as_str().unwrap());
                let signals = want["signals"].as_object().unwrap();
                for signal in &signal_fields {
                    let col = batch.column_by_name(signal).unwrap();
                    let Some(value) = signals.get(signal) else {
                        assert!(col.is_null(row), "{name}.{signal}: not in decode's output, so null");
                        continue;
                    };
                    assert!(!col.is_null(row), "{name}.{signal}: null");
                    match col.data_type() {
                        // Decode prints doubles: exact below 2^53, the
                        // nearest double above (the Parquet column is exact).
                        DataType::Int64 => {
                            let got = col.as_primitive::<Int64Type>().value(row);
                            assert_eq!(got as f64, value.as_f64().unwrap(), "{name}.{signal}");
                            if got.unsigned_abs() < 1 << 53 {
                                assert_eq!(Some(got), value.as_i64(), "{name}.{signal}");
                            }
                        }
                        DataType::UInt64 => {
                            let got = col.as_primitive::<UInt64Type>().value(row);
                            assert_eq!(got as f64, value.as_f64().unwrap(), "{name}.{signal}");
                        }
                        DataType::Float64 => {
                            let got = col.as_primitive::<Float64Type>().value(row);
                            match value.as_f64() {
                                None => {
                                    assert!(!got.is_finite() && value.is_null(), "{name}.{signal}: {got} vs {value}")
                                }
                                Some(want) => assert!(
                                    (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                                    "{name}.{signal}: {got} vs {want}"
                                ),
                            }
                        }
                        other => panic!("{name}.{signal}: unexpected column type {other}"),
                    }
                    compared += 1;
                }
                let labels = want["labels"].as_object();
                for field in schema.fields().iter().filter(|f| f.name().ends_with("_label")) {
                    let col = batch.column_by_name(field.name()).unwrap().as_string::<i32>();
                    let signal = field.name().trim_end_matches("_label");
                    let want = labels.and_then(|l| l.get(signal)).and_then(Value::as_str);
                    let got = (!col.is_null(row)).then(|| col.value(row));
                    assert_eq!(got, want, "{name}.{}", field.name());
                }
            }
        }
        assert!(line.next().is_none());
    }
    compared
}

/// A DBC with what the SRX-4CH protocol lacks: a multiplexed message, IEEE
/// float signals, a 64-bit unsigned signal and a whole factor and offset.
const MUX_DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: A B

BO_ 512 Mux: 8 A
 SG_ Page M : 0|2@1+ (1,0) [0|3] "" B
 SG_ Temp m0 : 8|16@1- (0.1,-40) [-3316.8|3236.7] "degC" B
 SG_ Mode m0 : 24|3@1+ (1,0) [0|7] "" B
 SG_ Speed m1 : 8|16@1+ (2,100) [100|131170] "rpm" B
 SG_ Gain m2 : 32|32@1- (1,0) [0|0] "" B

BO_ 513 Wide: 8 A
 SG_ Counter : 0|64@1+ (1,0) [0|0] "" B

BO_ 514 Dbl: 8 A
 SG_ Value : 0|64@1- (1,0) [0|0] "m" B

VAL_ 512 Mode 0 "Off" 1 "Low" 2 "High" ;
SIG_VALTYPE_ 512 Gain : 1;
SIG_VALTYPE_ 514 Value : 2;
"#;

#[test]
fn multiplexed_float_and_wide_signals_match_decode_with_nulls_and_nan() {
    let dir = scratch("parquet-mux");
    let dbc = dir.join("mux.dbc");
    std::fs::write(&dbc, MUX_DBC).unwrap();
    let log = dir.join("mux.log");
    let mut w = CandumpWriter::new(File::create(&log).unwrap());
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    for i in 0..30_000u64 {
        // xorshift: every bit pattern, NaN and infinities among the floats.
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let mut data = x.to_le_bytes();
        if i % 500 == 0 {
            data = f64::NAN.to_le_bytes();
        }
        let id = 512 + (i % 3) as u32;
        w.write(
            Timestamp(1_000_000_000 + i * 1000),
            "can0",
            &Frame::new(id, &data).unwrap(),
        )
        .unwrap();
    }
    w.flush().unwrap();
    drop(w);
    let out = dir.join("run");
    let (l, o, d) = (log.to_str().unwrap(), out.to_str().unwrap(), dbc.to_str().unwrap());
    let r = srxcan(&["convert", l, o, "--to", "parquet", "--dbc", d]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let compared = compare_with_decode(&out, &[&log], &["--dbc", d]);
    // Every frame has at least one signal (Page, Counter, Value) compared.
    assert!(compared > 30_000, "{compared}");

    let (schema, ..) = read_parquet(&out.join("Mux.parquet"));
    let ty = |f: &str| schema.field_with_name(f).unwrap().data_type().clone();
    assert_eq!(ty("Page"), DataType::Int64);
    assert_eq!(ty("Temp"), DataType::Float64);
    assert_eq!(ty("Speed"), DataType::Int64, "whole factor 2 and offset 100");
    assert_eq!(ty("Gain"), DataType::Float64);
    assert_eq!(ty("Mode_label"), DataType::Utf8);
    assert!(schema.field_with_name("Temp").unwrap().is_nullable());
    assert!(!schema.field_with_name("Page").unwrap().is_nullable());
    let (schema, ..) = read_parquet(&out.join("Wide.parquet"));
    assert_eq!(
        schema.field_with_name("Counter").unwrap().data_type(),
        &DataType::UInt64
    );
}

struct RawRow {
    t: i64,
    iface: String,
    id: u32,
    flags: [bool; 6],
    dlc: u8,
    data: Vec<u8>,
    message: Option<String>,
}

/// The last `n` rows of frames.parquet's batches.
fn arrow_select_last(batches: &[RecordBatch], n: usize) -> Vec<RawRow> {
    let mut rows = Vec::new();
    for b in batches {
        let col = |name: &str| b.column_by_name(name).unwrap().clone();
        let flags: Vec<_> = ["extended", "remote", "error", "fd", "brs", "esi"]
            .iter()
            .map(|f| col(f).as_boolean().clone())
            .collect();
        let (t, iface, id, dlc, data, message) = (
            col("t"),
            col("iface"),
            col("id"),
            col("dlc"),
            col("data"),
            col("message"),
        );
        for r in 0..b.num_rows() {
            rows.push(RawRow {
                t: t.as_primitive::<TimestampNanosecondType>().value(r),
                iface: iface.as_string::<i32>().value(r).to_string(),
                id: id.as_primitive::<UInt32Type>().value(r),
                flags: std::array::from_fn(|k| flags[k].value(r)),
                dlc: dlc.as_primitive::<UInt8Type>().value(r),
                data: data.as_binary::<i32>().value(r).to_vec(),
                message: (!message.is_null(r)).then(|| message.as_string::<i32>().value(r).to_string()),
            });
        }
    }
    rows.split_off(rows.len() - n)
}

#[test]
fn refusals_name_the_problem_and_write_nothing() {
    let dir = scratch("parquet-refusals");
    let log = dir.join("a.log");
    ok(
        srxcan(&["gen-log", "--frames", "100", log.to_str().unwrap()]),
        "gen-log",
    );
    let l = log.to_str().unwrap();

    // A non-empty directory, without --overwrite: its files stay.
    let full = dir.join("full");
    std::fs::create_dir(&full).unwrap();
    std::fs::write(full.join("notes.txt"), "keep").unwrap();
    let o = srxcan(&["convert", l, full.to_str().unwrap(), "--to", "parquet"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("not empty") && e.contains("--overwrite"), "{e}");
    assert_eq!(std::fs::read_dir(&full).unwrap().count(), 1);

    // --overwrite replaces the old run's .parquet files and keeps the rest.
    std::fs::write(full.join("Stale.parquet"), "old").unwrap();
    let o = srxcan(&["convert", l, full.to_str().unwrap(), "--to", "parquet", "--overwrite"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!full.join("Stale.parquet").exists());
    assert!(full.join("notes.txt").exists() && full.join("Sync.parquet").exists());

    // A missing second LOG: refused before the directory is made.
    let fresh = dir.join("fresh");
    let o = srxcan(&["convert", l, "nope.log", fresh.to_str().unwrap(), "--to", "parquet"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("nope.log") && e.contains("nothing was written"), "{e}");
    assert!(!fresh.exists());

    // A log of another bus without --dbc: frames.parquet, and an error saying to pass --dbc.
    let other = dir.join("other.log");
    let mut w = CandumpWriter::new(File::create(&other).unwrap());
    for i in 0..20u64 {
        w.write(Timestamp(i * 1000), "can0", &Frame::new(0x7A0, &[1, 2]).unwrap())
            .unwrap();
    }
    w.flush().unwrap();
    drop(w);
    let o = srxcan(&[
        "convert",
        other.to_str().unwrap(),
        fresh.to_str().unwrap(),
        "--to",
        "parquet",
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--dbc") && e.contains("20 frames"), "{e}");
    assert!(fresh.join("frames.parquet").exists());

    // Several logs or a .parquet name without --to parquet.
    let o = srxcan(&["convert", l, l, "x.mcap"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--to parquet"), "{e}");
    let o = srxcan(&["convert", l, "x.parquet"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("--to parquet"), "{e}");
}
