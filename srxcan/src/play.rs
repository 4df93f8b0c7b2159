//! `srxcan play LOG --bus ADDR`: canplayer on absolute deadlines.

use crate::error::{Error, Result};
use crate::{load_db, log_err, open_log, progress::Progress};
use srx_driver::bus::addr::BusAddr;
use srx_driver::bus::{Bus, BusError, Clock, SystemClock};
use srx_driver::log::play::{IdFilter, MonotonicSleeper, Pace, PlayError, PlayOptions, Routes, parse_map, play};
use std::sync::Arc;

// The command line of `srxcan play` (its help text is the variant's in main.rs).
#[derive(clap::Args)]
pub struct PlayArgs {
    /// The log file (candump -L, MCAP, ASC, BLF, TRC, python-can CSV or MF4), or `-` for standard input.
    pub log: String,
    /// The bus for frames of interfaces not named in --map: socketcan:IFACE (mem:NAME is a bus
    /// inside this process that nothing else receives: for timing a log with --report only).
    #[arg(long)]
    pub bus: Option<String>,
    /// Speed factor: 2 plays twice as fast, 0.5 half as fast.
    #[arg(long, default_value_t = 1.0, conflicts_with = "max")]
    pub speed: f64,
    /// As fast as the bus takes frames, ignoring the log's times (canplayer -t; full transmit
    /// queues are retried and counted).
    #[arg(long, short = 't')]
    pub max: bool,
    /// Shorten gaps in the log longer than SECONDS to SECONDS (canplayer -s; a log with pauses plays without them).
    #[arg(long, short = 's', value_name = "SECONDS", conflicts_with = "max")]
    pub skip_gaps: Option<f64>,
    /// Play the log N times; 0 plays forever.
    #[arg(long = "loop", default_value_t = 1, value_name = "N")]
    pub loops: u32,
    /// Only these ids: 0xHEX, decimal, ranges A-B, or DBC message names, comma separated.
    #[arg(long)]
    pub ids: Option<String>,
    /// Send frames logged on FROM to bus TO (socketcan:IFACE or a bare interface name); repeatable.
    /// Frames of MCAP recordings are on interface `mcap`. Without --bus, unmapped interfaces are not sent.
    #[arg(long = "map", value_name = "FROM=TO")]
    pub map: Vec<String>,
    /// DBC file for message names in --ids, repeatable; default: the built-in SRX-4CH protocol.
    #[arg(long)]
    pub dbc: Vec<String>,
    /// Print the measured timing: scheduled and actual duration, drift, lateness.
    #[arg(long)]
    pub report: bool,
    /// Skip bad lines (counted on stderr) instead of stopping; accept a truncated MCAP.
    #[arg(long)]
    pub lenient: bool,
}

/// Opens `socketcan:IFACE` or `mem:NAME` (contract C); a bare name is a
/// SocketCAN interface, as in canplayer's mappings.
pub fn open_bus(addr: &str, clock: Arc<dyn Clock>) -> Result<Box<dyn Bus>, BusError> {
    BusAddr::parse(&full_addr(addr))?.open(clock)
}

/// `addr` with its scheme: a bare name is a SocketCAN interface.
pub fn full_addr(addr: &str) -> String {
    if addr.contains(':') {
        addr.to_owned()
    } else {
        format!("socketcan:{addr}")
    }
}

pub fn play_cmd(a: PlayArgs) -> Result<()> {
    if a.bus.is_none() && a.map.is_empty() {
        return Err("play: say where to send: --bus socketcan:IFACE (or mem:NAME), and/or --map LOG_IFACE=BUS".into());
    }
    if a.log == "-" && a.loops != 1 {
        return Err("play: standard input cannot be played more than once; give a file to use --loop".into());
    }
    let pace = if a.max {
        Pace::Max
    } else {
        Pace::Speed(crate::feed::check_speed("play", a.speed)?)
    };
    let max_gap = match a.skip_gaps {
        None => None,
        Some(g) if g.is_finite() && g >= 0.0 => Some(std::time::Duration::from_secs_f64(g.min(1e9))),
        Some(g) => {
            return Err(Error::Failed(format!(
                "play: --skip-gaps {g} must be a number of seconds >= 0"
            )));
        }
    };
    let ids = match &a.ids {
        None => None,
        Some(list) => {
            let db = load_db(&a.dbc)?;
            Some(
                IdFilter::parse(list, |name| db.message_by_name(name).map(|m| m.id))
                    .map_err(|e| Error::Failed(format!("play: --ids: {e}")))?,
            )
        }
    };
    let clock: Arc<dyn Clock> = Arc::new(SystemClock);
    let mut buses: Vec<Box<dyn Bus>> = Vec::new();
    let mut names: Vec<String> = Vec::new();
    let mut bus_index = |addr: &str, buses: &mut Vec<Box<dyn Bus>>| -> Result<usize> {
        if let Some(i) = names.iter().position(|n| n == addr) {
            return Ok(i);
        }
        let b = open_bus(addr, clock.clone()).map_err(|e| Error::Failed(format!("play: opening {addr}: {e}")))?;
        buses.push(b);
        names.push(addr.to_owned());
        Ok(buses.len() - 1)
    };
    let default = match &a.bus {
        Some(b) => Some(bus_index(b, &mut buses)?),
        None => None,
    };
    let mut routes = Routes::default().with_default(default);
    for m in &a.map {
        let (from, to) = parse_map(m).map_err(|e| Error::Failed(format!("play: --map: {e}")))?;
        let ix = bus_index(to, &mut buses)?;
        routes = routes.map(from, ix);
    }
    let opts = PlayOptions {
        pace,
        loops: a.loops,
        ids,
        routes,
        max_gap,
        ..PlayOptions::default()
    };
    // Open once up front so that a bad path fails before any bus traffic;
    // that reader plays the first loop (standard input can be read only once).
    let first = open_log(&a.log, a.lenient)?;
    let mut pb = Progress::new(&first, "play");
    let mut first = Some(first);
    let mut open = || match first.take() {
        Some(r) => Ok(r),
        None => srx_driver::log::read::LogReader::open(&a.log, a.lenient),
    };
    let mut on_progress = |r: &srx_driver::log::read::LogReader| pb.update(r);
    MonotonicSleeper::set_precise_timer_slack();
    let result = play(&mut open, &mut buses, &opts, &mut MonotonicSleeper, &mut on_progress);
    pb.finish();
    let rep = match result {
        Ok(r) => r,
        Err(PlayError::Log(e)) => return Err(log_err(e, a.lenient)),
        Err(e) => return Err(Error::Failed(format!("play: {e}"))),
    };
    if rep.skipped > 0 {
        srx_driver::cli::errln(&format!(
            "srxcan: {}: skipped {} bad records over {} loop(s)",
            a.log, rep.skipped, rep.loops
        ));
    }
    if let Some((offset, len)) = rep.truncation {
        srx_driver::cli::errln(&format!(
            "srxcan: {}: the MCAP file ends early (torn record at offset {offset} of {len} bytes); every complete chunk was played",
            a.log
        ));
    }
    srx_driver::cli::errln(&format!(
        "srxcan: played {} frames in {:.3} s ({} loop(s); {} filtered by --ids, {} of unmapped interfaces, {} retries on a full transmit queue)",
        rep.sent,
        rep.actual_secs(),
        rep.loops,
        rep.filtered,
        rep.unrouted,
        rep.retries
    ));
    if a.report {
        crate::out(&format!("frames: {}", rep.sent))?;
        crate::out(&format!("actual: {:.6} s", rep.actual_secs()))?;
        if a.max {
            let fps = rep.sent as f64 / rep.actual_secs().max(1e-9);
            crate::out(&format!("rate: {fps:.0} frames/s"))?;
        } else {
            crate::out(&format!("scheduled: {:.6} s", rep.scheduled_secs()))?;
            crate::out(&format!(
                "drift: {:+.4} % ({:+.3} ms at the last frame)",
                rep.drift_percent(),
                (rep.finished as f64 - rep.last_deadline as f64) * 1e-6
            ))?;
            let l = &rep.lateness;
            crate::out(&format!(
                "lateness after send: mean {:.1} us, p50 <= {:.1} us, p99 <= {:.1} us, max {:.1} us",
                l.mean() * 1e-3,
                l.quantile_upper(0.5) as f64 * 1e-3,
                l.quantile_upper(0.99) as f64 * 1e-3,
                l.max() as f64 * 1e-3
            ))?;
        }
        crate::out(&format!("retries: {}", rep.retries))?;
    }
    Ok(())
}
