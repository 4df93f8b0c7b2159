//! A sweep's runs as a table ([`RunRecord`], one row a run), written and
//! read as Parquet ([`write_parquet`], [`read_parquet`]) so that the shards
//! of a sweep run apart (on a cluster: `sweep --shard I/N`) and merge into
//! the table and heatmap one machine would have written ([`merge`]).
//!
//! One row a run: `run`, `set`, `seed`, `commit` (the build's git commit),
//! every drawn parameter (the axes' columns of `sweep.csv`), every metric,
//! `pass_<criterion>` and `pass`. Runs that could not run have a null
//! `outcome` and their reason in `not_run`. No wall times: a row depends on
//! the run only, never on the machine, the shard or the worker that ran it.
//! The sweep's design (ranges, axes, bins, criteria) rides along in the
//! file's key-value metadata (`srx.sweep`, JSON: [`SweepMeta`]), which the
//! merge checks is the same in every file.
//!
//! Parquet needs the crate's `parquet` feature (arrow and parquet cost the
//! demo's build more than the rest of its dependencies): without it an
//! unsharded sweep writes no `sweep.parquet`, and `--shard` and `merge` say
//! in one line how to build with it.

use super::{Axis, Design, Ranges, RunRow, Shard, SweepError};
use crate::analysis::Summary;
#[cfg(feature = "parquet")]
use arrow_array::builder::{BooleanBuilder, Float64Builder, StringBuilder, UInt64Builder};
#[cfg(feature = "parquet")]
use arrow_array::{Array, ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, UInt64Array};
#[cfg(feature = "parquet")]
use arrow_schema::{DataType, Field, Schema};
#[cfg(feature = "parquet")]
use parquet::arrow::ArrowWriter;
#[cfg(feature = "parquet")]
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
#[cfg(feature = "parquet")]
use parquet::file::metadata::KeyValue;
#[cfg(feature = "parquet")]
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
#[cfg(feature = "parquet")]
use std::sync::Arc;

/// The git commit the binary was built from (`SRX_COMMIT` at build time
/// overrides it; "unknown" outside a git checkout).
pub const COMMIT: &str = env!("SRX_COMMIT");

/// The key of the design's JSON in a shard file's key-value metadata.
pub const META_KEY: &str = "srx.sweep";

/// What a sweep was: the same for every shard of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepMeta {
    /// The experiment's name.
    pub experiment: String,
    /// The experiment file as given.
    pub file: String,
    /// "H-R" (experiment 1's criteria) or "R-H" (experiment 2's).
    pub scenario: String,
    /// The criteria's names and descriptions, in column order.
    pub criteria: Vec<(String, String)>,
    /// The heatmap's axes (names as on the command line).
    pub heatmap: (String, String),
    /// "random" or "grid", and its number (sets, or points per axis).
    pub design: (String, usize),
    /// Noise seeds per set.
    pub seeds: usize,
    /// The base seed.
    pub seed: u64,
    /// The ranges: friction (lo, hi), camera k, phi, offset, person, person target.
    pub ranges: [f64; 7],
    /// Heatmap bins per axis (random design).
    pub bins: usize,
    /// The duration override \[s\].
    pub duration_s: Option<f64>,
    /// Runs in the whole sweep (every shard together).
    pub planned: usize,
    /// The git commit of the binary.
    pub commit: String,
}

impl SweepMeta {
    /// The design as the options have it.
    pub(super) fn design(&self) -> Option<Design> {
        match self.design.0.as_str() {
            "random" => Some(Design::Random { sets: self.design.1 }),
            "grid" => Some(Design::Grid { n: self.design.1 }),
            _ => None,
        }
    }

    /// The ranges as the options have them.
    pub(super) fn ranges(&self) -> Ranges {
        let r = self.ranges;
        Ranges {
            friction: (r[0], r[1]),
            camera_k_pct: r[2],
            camera_phi_deg: r[3],
            camera_offset_v: r[4],
            person_pct: r[5],
            person_target_m: r[6],
        }
    }

    /// The heatmap's axes.
    pub(super) fn heatmap_axes(&self) -> Option<(Axis, Axis)> {
        Some((Axis::parse(&self.heatmap.0)?, Axis::parse(&self.heatmap.1)?))
    }

    /// The ranges as the metadata has them.
    pub(super) fn ranges_of(r: &Ranges) -> [f64; 7] {
        [
            r.friction.0,
            r.friction.1,
            r.camera_k_pct,
            r.camera_phi_deg,
            r.camera_offset_v,
            r.person_pct,
            r.person_target_m,
        ]
    }
}

/// A run's metrics as the table has them.
#[derive(Clone, Debug, PartialEq)]
pub struct MetricValues {
    /// How the run ended.
    pub outcome: String,
    /// Region entry \[s\].
    pub region_entry_time_s: Option<f64>,
    /// The final error (unit: `error_unit`).
    pub final_error: Option<f64>,
    /// "V" or "m".
    pub error_unit: String,
    /// RMS error over the last 10 s.
    pub rms_error_last_10s: Option<f64>,
    /// Settling time \[s\].
    pub settle_time_s: Option<f64>,
    /// Cycles without the spot in the last 10 s.
    pub x_lost_last_10s: u64,
    /// Largest |tau| \[N m\].
    pub max_torque_nm: f64,
    /// Largest person force \[N\].
    pub max_person_force_n: f64,
    /// The measured state's largest rise of V + integral s^T d.
    pub lyapunov_max_rise_with_d: f64,
    /// Theorem 1's claim on the true state (`None`: no true state).
    pub lyapunov_true_nonincreasing: Option<bool>,
    /// The true state's largest excess of V over its bound.
    pub lyapunov_true_max_excess: Option<f64>,
    /// |theta_hat - theta| at the end.
    pub theta_error_final: f64,
    /// Cycles run.
    pub cycles: u64,
    /// Late cycles.
    pub late_cycles: u64,
    /// Missed cycles.
    pub missed_cycles: u64,
    /// E2E errors.
    pub e2e_errors: u64,
}

impl MetricValues {
    fn of(m: &Summary) -> Self {
        let truth = match &m.lyapunov_true_state {
            crate::analysis::TrueStateLyapunov::Checked(t) => Some(t),
            crate::analysis::TrueStateLyapunov::NotAvailable(_) => None,
        };
        MetricValues {
            outcome: m.outcome.clone(),
            region_entry_time_s: m.region_entry_time_s,
            final_error: m.final_error,
            error_unit: m.error_unit.to_string(),
            rms_error_last_10s: m.rms_error_last_10s,
            settle_time_s: m.settle_time_s,
            x_lost_last_10s: m.x_lost_last_10s,
            max_torque_nm: m.max_torque_nm,
            max_person_force_n: m.max_person_force_n,
            lyapunov_max_rise_with_d: m.lyapunov_max_rise_with_d,
            lyapunov_true_nonincreasing: truth.map(|t| t.nonincreasing),
            lyapunov_true_max_excess: truth.map(|t| t.max_excess_over_bound),
            theta_error_final: m.theta_error_final,
            cycles: m.cycles,
            late_cycles: m.late_cycles,
            missed_cycles: m.missed_cycles,
            e2e_errors: m.e2e_errors,
        }
    }
}

/// One run of a sweep, as a row of its table.
#[derive(Clone, Debug, PartialEq)]
pub struct RunRecord {
    /// Run index in the whole sweep.
    pub run: u64,
    /// Perturbation set.
    pub set: u64,
    /// Noise seed.
    pub seed: u64,
    /// The git commit of the binary that ran it.
    pub commit: String,
    /// The drawn parameters, in [`Axis::ALL`]'s order.
    pub axes: [f64; 11],
    /// The metrics, or why the run could not run.
    pub metrics: Result<MetricValues, String>,
    /// Each criterion's pass, in the criteria's order (all false when not run).
    pub criteria: Vec<bool>,
    /// Every criterion passed.
    pub pass: bool,
}

impl RunRecord {
    /// The record of a run the sweep ran here.
    pub(super) fn of(r: &RunRow, n_criteria: usize) -> Self {
        let p = &r.perturbation;
        let (metrics, criteria) = match &r.result {
            Ok((m, c)) => (Ok(MetricValues::of(m)), c.iter().map(|c| c.pass).collect()),
            Err(e) => (Err(format!("not run: {e}")), vec![false; n_criteria]),
        };
        RunRecord {
            run: r.index as u64,
            set: r.set as u64,
            seed: p.seed,
            commit: COMMIT.to_string(),
            axes: Axis::ALL.map(|a| p.get(a)),
            metrics,
            criteria,
            pass: r.passed(),
        }
    }

    /// The value of axis `a`.
    pub fn axis(&self, a: Axis) -> f64 {
        Axis::ALL
            .iter()
            .position(|&b| b == a)
            .map_or(f64::NAN, |i| self.axes[i])
    }
}

fn pq_err(path: &Path, e: impl std::fmt::Display) -> SweepError {
    SweepError::Table {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

#[cfg(feature = "parquet")]
/// The table's Arrow schema for criteria `criteria` (names).
fn schema(criteria: &[&str]) -> Schema {
    let f = |n: &str, t: DataType, null: bool| Field::new(n, t, null);
    let mut fields = vec![
        f("run", DataType::UInt64, false),
        f("set", DataType::UInt64, false),
        f("seed", DataType::UInt64, false),
        f("commit", DataType::Utf8, false),
    ];
    fields.extend(Axis::ALL.map(|a| f(a.column(), DataType::Float64, false)));
    use DataType::{Boolean, Float64, UInt64, Utf8};
    for (n, t) in [
        ("outcome", Utf8),
        ("not_run", Utf8),
        ("region_entry_time_s", Float64),
        ("final_error", Float64),
        ("error_unit", Utf8),
        ("rms_error_last_10s", Float64),
        ("settle_time_s", Float64),
        ("x_lost_last_10s", UInt64),
        ("max_torque_nm", Float64),
        ("max_person_force_n", Float64),
        ("lyapunov_max_rise_with_d", Float64),
        ("lyapunov_true_nonincreasing", Boolean),
        ("lyapunov_true_max_excess", Float64),
        ("theta_error_final", Float64),
        ("cycles", UInt64),
        ("late_cycles", UInt64),
        ("missed_cycles", UInt64),
        ("e2e_errors", UInt64),
    ] {
        fields.push(f(n, t, true));
    }
    for c in criteria {
        fields.push(f(&format!("pass_{c}"), DataType::Boolean, false));
    }
    fields.push(f("pass", DataType::Boolean, false));
    Schema::new(fields)
}

#[cfg(feature = "parquet")]
/// Write `records` of the sweep `meta` to `path` as Parquet (one row group).
pub fn write_parquet(path: &Path, meta: &SweepMeta, records: &[RunRecord]) -> Result<(), SweepError> {
    let names: Vec<&str> = meta.criteria.iter().map(|c| c.0.as_str()).collect();
    let schema = Arc::new(schema(&names));
    let u64s = |f: &dyn Fn(&RunRecord) -> u64| -> ArrayRef {
        let mut b = UInt64Builder::with_capacity(records.len());
        records.iter().for_each(|r| b.append_value(f(r)));
        Arc::new(b.finish())
    };
    let m = |r: &RunRecord| r.metrics.as_ref().ok().cloned();
    let opt_u64s = |f: &dyn Fn(&MetricValues) -> u64| -> ArrayRef {
        let mut b = UInt64Builder::with_capacity(records.len());
        records.iter().for_each(|r| b.append_option(m(r).map(|v| f(&v))));
        Arc::new(b.finish())
    };
    let f64s = |f: &dyn Fn(&RunRecord) -> Option<f64>| -> ArrayRef {
        let mut b = Float64Builder::with_capacity(records.len());
        records.iter().for_each(|r| b.append_option(f(r)));
        Arc::new(b.finish())
    };
    let strs = |f: &dyn Fn(&RunRecord) -> Option<String>| -> ArrayRef {
        let mut b = StringBuilder::new();
        records.iter().for_each(|r| b.append_option(f(r)));
        Arc::new(b.finish())
    };
    let bools = |f: &dyn Fn(&RunRecord) -> Option<bool>| -> ArrayRef {
        let mut b = BooleanBuilder::with_capacity(records.len());
        records.iter().for_each(|r| b.append_option(f(r)));
        Arc::new(b.finish())
    };
    let mut cols: Vec<ArrayRef> = vec![
        u64s(&|r| r.run),
        u64s(&|r| r.set),
        u64s(&|r| r.seed),
        strs(&|r| Some(r.commit.clone())),
    ];
    for i in 0..Axis::ALL.len() {
        cols.push(f64s(&|r| Some(r.axes[i])));
    }
    cols.push(strs(&|r| m(r).map(|v| v.outcome)));
    cols.push(strs(&|r| r.metrics.as_ref().err().cloned()));
    cols.push(f64s(&|r| m(r).and_then(|v| v.region_entry_time_s)));
    cols.push(f64s(&|r| m(r).and_then(|v| v.final_error)));
    cols.push(strs(&|r| m(r).map(|v| v.error_unit)));
    cols.push(f64s(&|r| m(r).and_then(|v| v.rms_error_last_10s)));
    cols.push(f64s(&|r| m(r).and_then(|v| v.settle_time_s)));
    cols.push(opt_u64s(&|v| v.x_lost_last_10s));
    cols.push(f64s(&|r| m(r).map(|v| v.max_torque_nm)));
    cols.push(f64s(&|r| m(r).map(|v| v.max_person_force_n)));
    cols.push(f64s(&|r| m(r).map(|v| v.lyapunov_max_rise_with_d)));
    cols.push(bools(&|r| m(r).and_then(|v| v.lyapunov_true_nonincreasing)));
    cols.push(f64s(&|r| m(r).and_then(|v| v.lyapunov_true_max_excess)));
    cols.push(f64s(&|r| m(r).map(|v| v.theta_error_final)));
    cols.push(opt_u64s(&|v| v.cycles));
    cols.push(opt_u64s(&|v| v.late_cycles));
    cols.push(opt_u64s(&|v| v.missed_cycles));
    cols.push(opt_u64s(&|v| v.e2e_errors));
    for i in 0..names.len() {
        cols.push(bools(&|r| Some(r.criteria.get(i).copied().unwrap_or(false))));
    }
    cols.push(bools(&|r| Some(r.pass)));
    let batch = RecordBatch::try_new(schema.clone(), cols).map_err(|e| pq_err(path, e))?;
    let json = serde_json::to_string(meta).map_err(|e| pq_err(path, e))?;
    let props = WriterProperties::builder()
        .set_key_value_metadata(Some(vec![KeyValue::new(META_KEY.to_string(), json)]))
        .build();
    let file = std::fs::File::create(path).map_err(|source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut w = ArrowWriter::try_new(file, schema, Some(props)).map_err(|e| pq_err(path, e))?;
    w.write(&batch).map_err(|e| pq_err(path, e))?;
    w.close().map_err(|e| pq_err(path, e))?;
    Ok(())
}

#[cfg(feature = "parquet")]
/// A column of `batch` by name, of type `T`.
fn col<'a, T: 'static>(batch: &'a RecordBatch, name: &str, path: &Path) -> Result<&'a T, SweepError> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| {
            pq_err(
                path,
                format!("no column {name} of the expected type: not a sweep's table"),
            )
        })
}

#[cfg(feature = "parquet")]
/// Read a shard's (or a whole sweep's) table: its design and its rows.
pub fn read_parquet(path: &Path) -> Result<(SweepMeta, Vec<RunRecord>), SweepError> {
    let file = std::fs::File::open(path).map_err(|source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| pq_err(path, e))?;
    let meta_json = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .and_then(|kv| kv.iter().find(|k| k.key == META_KEY))
        .and_then(|k| k.value.clone())
        .ok_or_else(|| pq_err(path, format!("no {META_KEY} metadata: not a sweep's table")))?;
    let meta: SweepMeta = serde_json::from_str(&meta_json).map_err(|e| pq_err(path, e))?;
    let reader = builder.build().map_err(|e| pq_err(path, e))?;
    let mut out = Vec::new();
    for batch in reader {
        let b = batch.map_err(|e| pq_err(path, e))?;
        let u = |n: &str| col::<UInt64Array>(&b, n, path);
        let fl = |n: &str| col::<Float64Array>(&b, n, path);
        let s = |n: &str| col::<StringArray>(&b, n, path);
        let bo = |n: &str| col::<BooleanArray>(&b, n, path);
        let (run, set, seed, commit) = (u("run")?, u("set")?, u("seed")?, s("commit")?);
        let axes: Vec<&Float64Array> = Axis::ALL.iter().map(|a| fl(a.column())).collect::<Result<_, _>>()?;
        let (outcome, not_run, unit) = (s("outcome")?, s("not_run")?, s("error_unit")?);
        let f_names = [
            "region_entry_time_s",
            "final_error",
            "rms_error_last_10s",
            "settle_time_s",
            "max_torque_nm",
            "max_person_force_n",
            "lyapunov_max_rise_with_d",
            "lyapunov_true_max_excess",
            "theta_error_final",
        ];
        let fs: Vec<&Float64Array> = f_names.iter().map(|n| fl(n)).collect::<Result<_, _>>()?;
        let u_names = [
            "x_lost_last_10s",
            "cycles",
            "late_cycles",
            "missed_cycles",
            "e2e_errors",
        ];
        let us: Vec<&UInt64Array> = u_names.iter().map(|n| u(n)).collect::<Result<_, _>>()?;
        let lyap_true = bo("lyapunov_true_nonincreasing")?;
        let crits: Vec<&BooleanArray> = meta
            .criteria
            .iter()
            .map(|c| bo(&format!("pass_{}", c.0)))
            .collect::<Result<_, _>>()?;
        let pass = bo("pass")?;
        for i in 0..b.num_rows() {
            let of = |a: &Float64Array| (!a.is_null(i)).then(|| a.value(i));
            let metrics = if outcome.is_null(i) {
                Err(if not_run.is_null(i) {
                    String::new()
                } else {
                    not_run.value(i).to_string()
                })
            } else {
                Ok(MetricValues {
                    outcome: outcome.value(i).to_string(),
                    region_entry_time_s: of(fs[0]),
                    final_error: of(fs[1]),
                    error_unit: unit.value(i).to_string(),
                    rms_error_last_10s: of(fs[2]),
                    settle_time_s: of(fs[3]),
                    x_lost_last_10s: us[0].value(i),
                    max_torque_nm: fs[4].value(i),
                    max_person_force_n: fs[5].value(i),
                    lyapunov_max_rise_with_d: fs[6].value(i),
                    lyapunov_true_nonincreasing: (!lyap_true.is_null(i)).then(|| lyap_true.value(i)),
                    lyapunov_true_max_excess: of(fs[7]),
                    theta_error_final: fs[8].value(i),
                    cycles: us[1].value(i),
                    late_cycles: us[2].value(i),
                    missed_cycles: us[3].value(i),
                    e2e_errors: us[4].value(i),
                })
            };
            out.push(RunRecord {
                run: run.value(i),
                set: set.value(i),
                seed: seed.value(i),
                commit: commit.value(i).to_string(),
                axes: std::array::from_fn(|k| axes[k].value(i)),
                metrics,
                criteria: crits.iter().map(|c| c.value(i)).collect(),
                pass: pass.value(i),
            });
        }
    }
    Ok((meta, out))
}

/// Without the `parquet` feature: the one line that says how to get it.
#[cfg(not(feature = "parquet"))]
fn no_parquet(path: &Path) -> SweepError {
    SweepError::Table {
        path: path.to_path_buf(),
        message: "this srx-controller was built without Parquet tables (sweep --shard, sweep merge): \
                  build it with cargo build --release -p srx-app --features parquet"
            .into(),
    }
}

/// [`write_parquet`] of a build without the `parquet` feature: refuses.
#[cfg(not(feature = "parquet"))]
pub fn write_parquet(path: &Path, _meta: &SweepMeta, _records: &[RunRecord]) -> Result<(), SweepError> {
    Err(no_parquet(path))
}

/// [`read_parquet`] of a build without the `parquet` feature: refuses.
#[cfg(not(feature = "parquet"))]
pub fn read_parquet(path: &Path) -> Result<(SweepMeta, Vec<RunRecord>), SweepError> {
    Err(no_parquet(path))
}

/// Whether this build writes Parquet tables (the `parquet` feature).
pub const HAS_PARQUET: bool = cfg!(feature = "parquet");

/// The Parquet file of shard `shard` (or of the whole sweep) in `dir`.
pub fn shard_file(dir: &Path, shard: Option<Shard>) -> PathBuf {
    match shard {
        Some(s) => dir.join(format!("sweep-shard-{}-of-{}.parquet", s.index, s.count)),
        None => dir.join("sweep.parquet"),
    }
}

/// The shard files among `paths`: each a Parquet file, or a folder whose
/// `sweep-shard-*.parquet` files (or `sweep.parquet`) are taken.
pub fn shard_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, SweepError> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let rd = std::fs::read_dir(p).map_err(|source| SweepError::Io {
                path: p.clone(),
                source,
            })?;
            let mut found: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                        (n.starts_with("sweep-shard-") && n.ends_with(".parquet")) || n == "sweep.parquet"
                    })
                })
                .collect();
            found.sort();
            out.extend(found);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// The runs of the shard files `files` as one table in run order, and the
/// sweep's design: every file must be of the same sweep (the same design);
/// a run in two files (a shard run twice) must be the same row in both.
pub fn merge(files: &[PathBuf]) -> Result<(SweepMeta, Vec<RunRecord>), SweepError> {
    let mut meta: Option<SweepMeta> = None;
    let mut rows: Vec<RunRecord> = Vec::new();
    for f in files {
        let (m, r) = read_parquet(f)?;
        match &meta {
            None => meta = Some(m),
            Some(first) => {
                // The commit may differ between shards (a fix in between): the
                // rows say which ran which; the design must not.
                let same = SweepMeta {
                    commit: first.commit.clone(),
                    ..m.clone()
                };
                if &same != first {
                    return Err(pq_err(
                        f,
                        "is of another sweep (its design differs from the first file's)",
                    ));
                }
            }
        }
        rows.extend(r);
    }
    let meta = meta.ok_or_else(|| pq_err(Path::new("sweep merge"), "no shard files given"))?;
    rows.sort_by_key(|r| r.run);
    let mut deduped: Vec<RunRecord> = Vec::with_capacity(rows.len());
    for r in rows {
        match deduped.last() {
            Some(last) if last.run == r.run => {
                if last.metrics != r.metrics || last.axes != r.axes || last.seed != r.seed {
                    return Err(pq_err(
                        Path::new("sweep merge"),
                        format!("run {} is in two files with different results", r.run),
                    ));
                }
            }
            _ => deduped.push(r),
        }
    }
    Ok((meta, deduped))
}
