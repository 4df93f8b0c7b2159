//! `srxcan stats LOG`: the per-id table and the bus load of a log.

use crate::{each_record, finish_log, load_db, open_log, out_err, progress::Progress};
use srx_driver::busload::Stuffing;
use srx_driver::dbc::{Database, Multiplex};
use srx_driver::stats::{LogStats, StatsReport};
use std::io::{self, BufWriter, Write};

/// Whether a message carries the E2E header (Crc at 0|8, AliveCounter at 8|4).
fn is_e2e(m: &srx_driver::dbc::MessageDef) -> bool {
    let plain = |name: &str, start: u32, len: u32| {
        m.signal(name).is_some_and(|s| {
            s.multiplex == Multiplex::Plain && s.spec.start_bit as u32 == start && s.spec.len as u32 == len
        })
    };
    !m.extended && plain("Crc", 0, 8) && plain("AliveCounter", 8, 4)
}

pub fn stats_cmd(
    dbc: Option<&str>,
    log: &str,
    bitrate: Option<u32>,
    stuffing: Stuffing,
    json: bool,
    lenient: bool,
) -> Result<(), String> {
    let db = load_db(dbc)?;
    let bitrate = bitrate
        .or(db.baudrate.and_then(|b| u32::try_from(b).ok()))
        .unwrap_or(1_000_000);
    if bitrate == 0 {
        return Err("--bitrate must be above 0".into());
    }
    let mut reader = open_log(log, lenient)?;
    let mut st = LogStats::new(bitrate, stuffing);
    for m in db.messages().iter().filter(|m| is_e2e(m)) {
        st.set_e2e(m.id);
    }
    let mut progress = Progress::new(&reader, "stats");
    let read = each_record(&mut reader, &mut progress, |rec| {
        st.add(rec.t, &rec.frame);
        Ok(())
    });
    progress.finish();
    read?;
    finish_log(&reader);
    let rep = st.finish(|id, ext| db.message(id, ext).map(|m| m.name.clone()));
    let r = if json {
        print_json(&rep)
    } else {
        print_table(&rep, reader.name(), &db)
    };
    r.map_err(out_err)
        .or_else(|e| if e.is_empty() { Ok(()) } else { Err(e) })
}

fn print_json(rep: &StatsReport) -> io::Result<()> {
    let mut out = BufWriter::new(io::stdout().lock());
    serde_json::to_writer_pretty(&mut out, rep).map_err(io::Error::other)?;
    writeln!(out)?;
    out.flush()
}

fn opt(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(v) => format!("{v:.prec$}"),
        None => "-".into(),
    }
}

fn print_table(rep: &StatsReport, name: &str, _db: &Database) -> io::Result<()> {
    let mut out = BufWriter::new(io::stdout().lock());
    writeln!(
        out,
        "{name}: {} frames over {:.3} s (log time {:.6} to {:.6}), {} ids",
        rep.frames,
        rep.duration_s,
        rep.first_t,
        rep.last_t,
        rep.ids.len()
    )?;
    writeln!(
        out,
        "{:>10} {:<14} {:>10} {:>9} {:>10} {:>9} {:>9} {:>9} {:>6} {:>10} {:>8}",
        "id",
        "name",
        "count",
        "rate/Hz",
        "period/ms",
        "jit50/us",
        "jit99/us",
        "jitmax/us",
        "gaps",
        "maxgap/ms",
        "e2e_err"
    )?;
    for s in &rep.ids {
        let id = if s.extended {
            format!("0x{:08X}", s.id)
        } else {
            format!("0x{:03X}", s.id)
        };
        let e2e = if s.e2e { s.e2e_errors().to_string() } else { "-".into() };
        writeln!(
            out,
            "{:>10} {:<14} {:>10} {:>9.2} {:>10} {:>9} {:>9} {:>9} {:>6} {:>10} {:>8}",
            id,
            s.name.as_deref().unwrap_or("?"),
            s.count,
            s.rate_hz,
            opt(s.period_ms, 3),
            opt(s.jitter_p50_us, 1),
            opt(s.jitter_p99_us, 1),
            opt(s.jitter_max_us, 1),
            s.gaps,
            opt(s.max_gap_ms, 3),
            e2e
        )?;
    }
    for s in rep.ids.iter().filter(|s| s.e2e && s.e2e_errors() > 0) {
        writeln!(
            out,
            "e2e {}: {} CRC errors, {} repeated counters, {} counter jumps ({} frames lost), {} too short",
            s.name.as_deref().unwrap_or("?"),
            s.crc_errors,
            s.repeated,
            s.counter_jumps,
            s.lost,
            s.bad_length
        )?;
    }
    for s in rep.ids.iter().filter(|s| s.backwards > 0) {
        writeln!(
            out,
            "0x{:X}: {} frames with a log time before the previous frame (not counted in the periods)",
            s.id, s.backwards
        )?;
    }
    if rep.error_frames > 0 {
        writeln!(out, "error frames: {}", rep.error_frames)?;
    }
    if rep.other_frames > 0 {
        writeln!(out, "frames of ids beyond the first 4096: {}", rep.other_frames)?;
    }
    writeln!(
        out,
        "bus load: {:.2} % average, {:.2} % peak (1 s windows) at {} bit/s ({} bits)",
        rep.load_percent, rep.peak_load_percent, rep.bitrate, rep.bits
    )?;
    out.flush()
}
