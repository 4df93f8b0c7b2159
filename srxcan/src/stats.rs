//! `srxcan stats LOG`: the per-id table and the bus load of a log.

use crate::error::{Error, Result};
use crate::{each_record, feed, finish_log, load_db_for_log, open_log, progress::Progress};
use srx_driver::busload::Stuffing;
use srx_driver::dbc::{Database, Multiplex};
use srx_driver::log::read::LogReader;
use srx_driver::stats::{LogStats, StatsReport};
use std::io::{self, BufWriter, Write};

/// Whether a message carries the E2E header (Crc at 0|8, AliveCounter at 8|4).
pub fn is_e2e(m: &srx_driver::dbc::MessageDef) -> bool {
    let plain = |name: &str, start: u32, len: u32| {
        m.signal(name).is_some_and(|s| {
            s.multiplex == Multiplex::Plain && s.spec.start_bit as u32 == start && s.spec.len as u32 == len
        })
    };
    !m.extended && plain("Crc", 0, 8) && plain("AliveCounter", 8, 4)
}

/// Options of `srxcan stats`.
pub struct StatsOpts<'a> {
    pub dbc: &'a [String],
    pub log: &'a str,
    pub bitrate: Option<u32>,
    pub stuffing: Stuffing,
    pub json: bool,
    pub lenient: bool,
    /// Seconds of wall time between running summaries on a stream; 0: only the final one.
    pub every: f64,
}

/// The accumulator for `db` at the bit rate asked for (or the DBC's).
/// Whether the DBC's message `id` is sent on events, not every cycle: it has
/// no `GenMsgCycleTime` (or 0: `GenMsgSendType` Event in ours) in a DBC that
/// gives other messages one. Its frames come when something happens (a
/// ControllerCmd at Enable, a fault), so a rate, a period and a jitter of it
/// mean nothing: the tables show its count and when it was last seen. An id
/// the DBC does not know, or a DBC without cycle times, is measured like a
/// cyclic one.
pub fn is_event_driven(db: &Database, id: u32, extended: bool) -> bool {
    db.messages().iter().any(|m| m.cycle_time_ms.is_some())
        && db.message(id, extended).is_some_and(|m| m.cycle_time_ms.is_none())
}

pub fn new_stats(db: &Database, bitrate: Option<u32>, stuffing: Stuffing) -> Result<LogStats> {
    let bitrate = bitrate
        .or(db.baudrate.and_then(|b| u32::try_from(b).ok()))
        .unwrap_or(1_000_000);
    if bitrate == 0 {
        return Err("--bitrate must be above 0".into());
    }
    let mut st = LogStats::new(bitrate, stuffing);
    for m in db.messages().iter().filter(|m| is_e2e(m)) {
        st.set_e2e(m.id);
    }
    Ok(st)
}

pub fn stats_cmd(o: StatsOpts<'_>) -> Result<()> {
    if !(o.every.is_finite() && o.every >= 0.0) {
        return Err(Error::Failed(format!(
            "stats: --every {} must be 0 or a positive number of seconds",
            o.every
        )));
    }
    let (db, dbc_shown) = load_db_for_log(o.dbc, o.log)?;
    let mut st = new_stats(&db, o.bitrate, o.stuffing)?;
    let mut reader = open_log(o.log, o.lenient)?;
    let name = |id: u32, ext: bool| db.message(id, ext).map(|m| m.name.clone());
    if feed::is_stream(o.log) {
        return stats_stream(o, reader, st, &db, &dbc_shown);
    }
    let mut progress = Progress::new(&reader, "stats");
    // Frames longer than their message decode (the extra bytes ignored);
    // shorter ones do not.
    let (mut longer, mut shorter) = (0u64, 0u64);
    let read = each_record(&mut reader, &mut progress, |rec| {
        st.add(rec.t, &rec.frame);
        if rec.frame.is_data()
            && let Some(m) = db.message(rec.frame.id, rec.frame.extended)
        {
            let n = rec.frame.data().len();
            longer += (n > m.size) as u64;
            shorter += (n < m.size) as u64;
        }
        Ok(())
    });
    progress.finish();
    read?;
    finish_log(&reader);
    let rep = st.finish(name);
    let r = if o.json {
        let sizes = Some(SizeCounts { longer, shorter });
        print_json(&rep, &dbc_shown, sizes, true)
    } else {
        let mut extra = Vec::new();
        if longer > 0 {
            extra.push(format!(
                "frames longer than their DBC message (extra bytes ignored): {longer}"
            ));
        }
        if shorter > 0 {
            extra.push(format!(
                "frames shorter than their DBC message (not decoded): {shorter}"
            ));
        }
        extra.extend(events_line(&reader));
        extra.push(format!("DBC: {dbc_shown}"));
        print_table(&rep, &db, reader.name(), false, &extra)
    };
    quiet_pipe(r)
}

/// A closed output pipe (`| head`) ends the run quietly.
fn quiet_pipe(r: io::Result<()>) -> Result<()> {
    match r.map_err(Error::stdout) {
        Err(Error::OutputClosed) => Ok(()),
        r => r,
    }
}

/// A pipe (`candump -L can0 | srxcan stats -`): the log is read on a second
/// thread; every `every` seconds of wall time in which frames came, the
/// report so far is printed (and flushed), and the final one at the end.
/// JSON reports are then one line each (JSON Lines), the last the final one.
fn stats_stream(o: StatsOpts<'_>, reader: LogReader, mut st: LogStats, db: &Database, dbc_shown: &str) -> Result<()> {
    use feed::{Item, Took};
    use std::time::{Duration, Instant};
    let name = |id: u32, ext: bool| db.message(id, ext).map(|m| m.name.clone());
    let log_name = reader.name().to_owned();
    let (rx, handle) = feed::spawn(reader, None);
    let every = (o.every > 0.0).then(|| Duration::from_secs_f64(o.every.min(1e6)));
    let print = |rep: &StatsReport, running: bool| {
        quiet_pipe(if o.json {
            print_json(rep, dbc_shown, None, false)
        } else {
            print_table(rep, db, &log_name, running, &[format!("DBC: {dbc_shown}")])
        })
    };
    let mut next = every.map(|e| Instant::now() + e);
    let mut fresh = false;
    let mut items = Vec::new();
    let end = 'read: loop {
        let wait = match next {
            Some(at) => at.saturating_duration_since(Instant::now()),
            None => Duration::from_secs(3600),
        };
        if rx.take(&mut items, wait.max(Duration::from_millis(1))) == Took::Disconnected {
            break Err(Error::Failed("stats: the log reader stopped".to_owned()));
        }
        for item in items.drain(..) {
            match item {
                Item::Frame(t, frame) => {
                    st.add(t, &frame);
                    fresh = true;
                }
                Item::End(r) => break 'read r,
                Item::Note(_) => {}
            }
        }
        if let (Some(at), Some(e)) = (next, every)
            && Instant::now() >= at
        {
            if fresh {
                print(&st.report(name), true)?;
                fresh = false;
            }
            next = Some(Instant::now() + e);
        }
    };
    let reader = handle.join().map_err(|_| "stats: the log reader failed".to_owned())?;
    end?;
    finish_log(&reader);
    print(&st.finish(name), false)
}

/// Data frames of a DBC message whose length differs from the message's:
/// longer ones decode (the extra bytes ignored), shorter ones do not.
struct SizeCounts {
    longer: u64,
    shorter: u64,
}

/// The report as JSON: pretty, or on one line (running reports of a stream).
/// Beside the report: `dbc`, the DBC it was read with (the text output's
/// `DBC:` line), and for a file `frames_longer_than_dbc` /
/// `frames_shorter_than_dbc` (a stream does not count them).
fn print_json(rep: &StatsReport, dbc: &str, sizes: Option<SizeCounts>, pretty: bool) -> io::Result<()> {
    let mut j = serde_json::to_value(rep).map_err(io::Error::other)?;
    if let Some(obj) = j.as_object_mut() {
        obj.insert("dbc".into(), dbc.into());
        if let Some(s) = sizes {
            obj.insert("frames_longer_than_dbc".into(), s.longer.into());
            obj.insert("frames_shorter_than_dbc".into(), s.shorter.into());
        }
    }
    let mut out = BufWriter::new(io::stdout().lock());
    if pretty {
        serde_json::to_writer_pretty(&mut out, &j).map_err(io::Error::other)?;
    } else {
        serde_json::to_writer(&mut out, &j).map_err(io::Error::other)?;
    }
    writeln!(out)?;
    out.flush()
}

fn opt(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(v) => format!("{v:.prec$}"),
        None => "-".into(),
    }
}

/// The log's event lines that are no frames, by kind, on one line (none: nothing).
fn events_line(reader: &LogReader) -> Option<String> {
    let events = reader.events();
    if events.is_empty() {
        return None;
    }
    let parts: Vec<String> = events.iter().map(|(k, n)| format!("{n} {k}")).collect();
    Some(format!("events without a frame (skipped): {}", parts.join(", ")))
}

/// The table; a running report of a stream is marked so and followed by a
/// blank line. `extra` lines come before the bus load, the last line.
fn print_table(rep: &StatsReport, db: &Database, name: &str, running: bool, extra: &[String]) -> io::Result<()> {
    let mut out = BufWriter::new(io::stdout().lock());
    let mark = if running { " (running)" } else { "" };
    writeln!(
        out,
        "{name}{mark}: {} frames over {:.3} s (log time {:.6} to {:.6}), {} ids",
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
        if is_event_driven(db, s.id, s.extended) {
            // No rate, period or jitter for a message sent on events: when it was last seen.
            writeln!(
                out,
                "{:>10} {:<14} {:>10} {:>9} {:>10} {:>9} {:>9} {:>9} {:>6} {:>10} {:>8}  event-driven, last at {:.6} s",
                id,
                s.name.as_deref().unwrap_or("?"),
                s.count,
                "event",
                "-",
                "-",
                "-",
                "-",
                "-",
                "-",
                e2e,
                s.last_t,
            )?;
            continue;
        }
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
    for line in extra {
        writeln!(out, "{line}")?;
    }
    writeln!(
        out,
        "bus load: {:.2} % average, {:.2} % peak (1 s windows) at {} bit/s ({} bits)",
        rep.load_percent, rep.peak_load_percent, rep.bitrate, rep.bits
    )?;
    if running {
        writeln!(out)?;
    }
    out.flush()
}
