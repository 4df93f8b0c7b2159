//! `srxcan record --bus ADDR OUT`: capture a live bus to a log file, like
//! `candump -L` but in any format we write, with rotation.
//!
//! Frames keep their kernel receive timestamps (SO_TIMESTAMPNS); error
//! frames are recorded as error frames. The kernel's count of frames it
//! dropped because the socket's queue was full (SO_RXQ_OVFL) is watched:
//! a rise is reported on stderr at once and in the summary, so nothing is
//! lost silently; the socket asks for an 8 MiB receive queue first
//! (SO_RCVBUFFORCE as root, else SO_RCVBUF up to `net.core.rmem_max`).
//! SIGINT and SIGTERM end the capture between two frames and
//! the file is finished (BLF header, MCAP summary) before the exit.

use crate::error::{Error, Result};
use crate::load_db;
use srx_driver::bus::addr::BusAddr;
use srx_driver::bus::socketcan::SocketCanBus;
use srx_driver::bus::{AddressError, Bus, BusError};
use srx_driver::cli::{MAX_DURATION_S, duration_from_secs, errln};
use srx_driver::log::write::{RotatingLog, Rotation, WriteFormat, rotated_path};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

// The command line of `srxcan record` (its help text is the variant's in main.rs).
#[derive(clap::Args)]
pub struct RecordArgs {
    /// The bus: socketcan:IFACE (or a bare interface name).
    #[arg(long)]
    pub bus: String,
    /// The file to write, by extension: .log (candump -L), .asc, .blf or .mcap.
    pub out: String,
    /// Start a new file once this many MB (10^6 bytes) are written: OUT's name with -000, -001, ...
    #[arg(long, value_name = "MB", conflicts_with = "rotate_s")]
    pub rotate_mb: Option<f64>,
    /// Start a new file every SECONDS of bus time: OUT's name with -000, -001, ...
    #[arg(long, value_name = "SECONDS")]
    pub rotate_s: Option<f64>,
    /// Stop after this many frames.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Replace files that exist (without it, an existing OUT is refused).
    #[arg(long)]
    pub overwrite: bool,
    /// DBC file for the decoded channels of an .mcap capture, repeatable; default: the built-in SRX-4CH protocol.
    #[arg(long)]
    pub dbc: Vec<String>,
}

/// The receive queue asked for: about 10,000 classic frames.
const RECEIVE_BUFFER: usize = 8 << 20;

/// The SocketCAN interface `addr` names, opened for capture: error frames
/// delivered as frames, an [`RECEIVE_BUFFER`] queue. A memory bus is refused:
/// it lives inside one process.
fn open_capture(addr: &str) -> Result<SocketCanBus, BusError> {
    match BusAddr::parse(&crate::play::full_addr(addr))? {
        BusAddr::SocketCan(iface) => {
            let mut b = SocketCanBus::open(&iface)?;
            b.set_raw_error_frames(true);
            // A deep queue rides out a slow disk or a busy machine
            // (candump -r); what still overflows is counted.
            b.set_receive_buffer(RECEIVE_BUFFER)?;
            Ok(b)
        }
        BusAddr::Mem(name) => Err(BusError::BadAddress {
            addr: format!("mem:{name}"),
            why: AddressError::MemNotShared { tool: "srxcan" },
        }),
    }
}

fn rotation(a: &RecordArgs) -> Result<Rotation> {
    match (a.rotate_mb, a.rotate_s) {
        (Some(mb), _) => {
            if !(mb.is_finite() && mb > 0.0 && mb <= 1e6) {
                return Err(Error::Failed(format!(
                    "--rotate-mb must be above 0 and at most 1000000, got {mb}"
                )));
            }
            Ok(Rotation::Bytes((mb * 1e6) as u64))
        }
        (None, Some(s)) => duration_from_secs(s)
            .ok()
            .filter(|d| !d.is_zero())
            .map(Rotation::Every)
            .ok_or_else(|| {
                Error::Failed(format!(
                    "--rotate-s must be above 0 and at most {MAX_DURATION_S} s, got {s}"
                ))
            }),
        (None, None) => Ok(Rotation::Never),
    }
}

pub fn record_cmd(a: RecordArgs) -> Result<()> {
    let out = Path::new(&a.out);
    if WriteFormat::from_path(out).is_none() {
        return Err(Error::Failed(format!(
            "{}: cannot tell the log format from the name; srxcan record writes {}",
            a.out,
            srx_driver::log::write::WRITE_FORMATS
        )));
    }
    let rotation = rotation(&a)?;
    let stop_after = match a.duration {
        None => None,
        Some(s) => Some(duration_from_secs(s).map_err(|_| {
            Error::Failed(format!(
                "--duration must be a number of seconds from 0 to {MAX_DURATION_S}, got {s}"
            ))
        })?),
    };
    let first = rotated_path(out, rotation, 0);
    if first.exists() && !a.overwrite {
        return Err(Error::Failed(format!(
            "{}: exists; choose another name or pass --overwrite (nothing was recorded)",
            first.display()
        )));
    }
    let db = load_db(&a.dbc)?;
    let mut bus = open_capture(&a.bus).map_err(|e| Error::Failed(format!("--bus {}: {e}", a.bus)))?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())
            .map_err(|e| Error::Failed(format!("cannot handle signal {sig}: {e}")))?;
    }
    let mut log = RotatingLog::create(out, &db, rotation).map_err(|e| e.to_string())?;
    let iface = bus.name().to_owned();
    errln(&format!(
        "srxcan: recording {} to {}{}; Ctrl-C stops",
        a.bus,
        first.display(),
        if rotation == Rotation::Never { "" } else { " (rotating)" }
    ));
    let started = Instant::now();
    let mut reported_drops = 0u64;
    let mut last_check = Instant::now();
    let result: Result<()> = loop {
        if stop.load(Ordering::Relaxed) {
            break Ok(());
        }
        if a.count.is_some_and(|n| log.frames() >= n) || stop_after.is_some_and(|d| started.elapsed() >= d) {
            break Ok(());
        }
        let got = match bus.recv(Duration::from_millis(100)) {
            Ok(got) => got,
            // An error frame delivered as an error (memory buses): not data.
            Err(e) if e.is_error_frame() => None,
            Err(e) => break Err(Error::Failed(format!("--bus {}: {e}", a.bus))),
        };
        if let Some(tf) = got
            && let Err(e) = log.write(tf.t, &iface, &tf.frame, None)
        {
            break Err(Error::Failed(e.to_string()));
        }
        if last_check.elapsed() >= Duration::from_millis(500) {
            last_check = Instant::now();
            let d = bus.kernel_drops();
            if d > reported_drops {
                errln(&format!(
                    "srxcan: the kernel dropped {} frames on {iface} (socket receive queue full, SO_RXQ_OVFL); {d} so far",
                    d - reported_drops
                ));
                reported_drops = d;
            }
        }
    };
    // Finish the files whatever ended the loop: what was captured stays readable.
    let files = log.finish().map_err(|e| Error::Failed(e.to_string()));
    let files = match (result, files) {
        (Ok(()), Ok(f)) => f,
        (Err(e), Ok(f)) => {
            let n: u64 = f.iter().map(|f| f.frames).sum();
            return Err(Error::Failed(format!(
                "{e} (the {n} frames before it are in the capture)"
            )));
        }
        (Ok(()), Err(e)) | (Err(_), Err(e)) => return Err(e),
    };
    let frames: u64 = files.iter().map(|f| f.frames).sum();
    let bytes: u64 = files.iter().map(|f| f.bytes).sum();
    let names = match files.as_slice() {
        [one] => one.path.display().to_string(),
        [first, .., last] => format!("{} .. {}", first.path.display(), last.path.display()),
        [] => String::new(),
    };
    let drops = match bus.kernel_drops() {
        0 => "; the kernel dropped none".to_string(),
        d => format!("; WARNING: the kernel dropped {d} frames (socket receive queue full, SO_RXQ_OVFL)"),
    };
    errln(&format!(
        "srxcan: recorded {frames} frames from {} in {:.1} s into {} file{} ({bytes} bytes): {names}{drops}",
        a.bus,
        started.elapsed().as_secs_f64(),
        files.len(),
        if files.len() == 1 { "" } else { "s" }
    ));
    Ok(())
}
