//! `srxcan`: tools for the SRX-4CH bus. Every LOG is a `candump -L` log,
//! one of our MCAP recordings, a Vector ASC or BLF, an ASAM MDF4, PEAK TRC or python-can
//! CSV log (detected from the first bytes; `-` is standard input), read as a
//! stream in constant memory.
//!
//! - `srxcan decode [--dbc FILE]... [LOG|-] [--format jsonl|csv|text] [--jobs N]`:
//!   decode a log with any DBC (default: the built-in protocol); a file on N
//!   worker threads with `--jobs N` (output in order), a pipe frame by frame.
//! - `srxcan convert LOG OUT.mcap [--dbc FILE]`: MCAP with `/can/raw` and
//!   `/can/decoded/<Message>` channels that Foxglove plots; `OUT.log`
//!   (candump -L), `OUT.asc` (Vector ASC) and `OUT.blf` (Vector BLF) by the
//!   extension.
//! - `srxcan convert LOG... DIR --to parquet [--dbc FILE] [--overwrite]`: a
//!   Parquet archive of one run, `DIR/frames.parquet` (every raw frame) and
//!   `DIR/<Message>.parquet` (typed signal columns), for DuckDB and the like.
//! - `srxcan stats LOG [--dbc FILE] [--bitrate N] [--json] [--every S]`: per id
//!   count, rate, period jitter, gaps, E2E errors; the bus load of the log. On
//!   a pipe, a running report every S seconds (default 1) and the final one.
//! - `srxcan monitor [--dbc FILE] (--bus ADDR | LOG | -) [--max | --speed X]`:
//!   a live table in the terminal (cansniffer / cantools monitor).
//! - `srxcan play LOG --bus ADDR [--speed X | --max/-t] [--skip-gaps S] [--loop N] [--ids LIST]
//!   [--map FROM=TO] [--report]`: canplayer on absolute deadlines.
//! - `srxcan record --bus ADDR OUT [--rotate-mb N | --rotate-s N]`: capture a
//!   live bus to OUT (.log, .asc, .blf or .mcap) with kernel timestamps,
//!   reporting the kernel's dropped frames; SIGINT/SIGTERM finish the file.
//! - `srxcan busload [--dbc FILE] --bitrate 1000000 [--data-bitrate 5000000] [--rate-hz N]`:
//!   worst-case bus load as can-utils' canbusload computes it (CAN FD messages
//!   as Linux counts their bits, the data phase of those with BRS at the data
//!   bitrate); last line `total: NN.N %`.
//!
//! Every command that reads a LOG takes `--lenient`: bad lines (or bad MCAP
//! frame messages, damaged BLF objects and containers, damaged MDF records and blocks) are skipped and
//! counted, and a truncated MCAP, BLF or MDF file is accepted; without it the first problem stops the run with its line or
//! offset. A progress bar goes to stderr when it is a terminal and the log
//! is large.
//!
//! Errors: a usage error (an unknown option, a missing or bad argument) is
//! one line, `srxcan: error: ... (see srxcan COMMAND --help)`, and exit 2;
//! any other error one line, `srxcan: ...`, and exit 1 (`srxcan --help`
//! states both).
//!
//! Output goes through a checked path (`srx_driver::cli`): a failed write
//! (a full disk) is one line and exit 1, a closed pipe (`| head`) a quiet
//! exit 0. `convert` refuses an output that is its input (same device and
//! inode: hard links, symlinks, the log on stdin). A DBC file is read up to
//! 16 MiB (`srx_driver::dbc::MAX_DBC_BYTES`), with limits on what it declares.
//!
//! Hidden subcommands: `peer-encode` prints frames encoded by our codec with
//! the values put in, for the cantools cross-check (`scripts/peers.sh`);
//! `peer-mac` prints TorqueCmd and ControllerCmd frames signed by
//! `srx_driver::secoc` with random test keys, for the check against Python
//! `cryptography`'s AES-CMAC (`tests/peers/cmac_crosscheck.py`);
//! `gen-log --frames N OUT` writes a synthetic candump log of our protocol
//! (for `scripts/bench-decode.sh`).

mod convert;
mod convert_parquet;
mod convert_text;
mod decode;
mod decode_format;
mod decode_jobs;
mod error;
mod feed;
mod genlog;
mod misc;
mod monitor;
mod play;
mod progress;
mod record;
mod stats;

use clap::{CommandFactory, Parser, Subcommand, ValueEnum};
use decode_format::Format;
use error::{Error, Result};
use progress::Progress;
use srx_driver::busload::Stuffing;
use srx_driver::dbc::Database;
use srx_driver::log::read::{LogError, LogFormat, LogReader, LogRecord};
use std::process::ExitCode;

/// Tools for the SRX-4CH CAN protocol.
#[derive(Parser)]
#[command(version, about, after_help = EXIT_STATUS)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
    /// The time zone of Vector ASC dates, read and written (they carry
    /// none): `local` (default: the recording machine's local time, as CANoe
    /// and python-can write it, taken to be this machine's zone, `TZ`),
    /// `utc`, or an offset such as `+02:00`.
    #[arg(long, global = true, default_value = "local", value_parser = parse_tz)]
    tz: srx_driver::log::asc::AscTimeZone,
}

/// `--tz`: `local`, `utc` or an offset from UTC.
fn parse_tz(s: &str) -> std::result::Result<srx_driver::log::asc::AscTimeZone, String> {
    srx_driver::log::asc::AscTimeZone::parse(s)
        .ok_or_else(|| format!("'{s}' is no time zone: give local, utc or an offset such as +02:00 or -0530"))
}

#[derive(Subcommand)]
enum Cmd {
    /// Decode a log (candump -L, our MCAP, Vector ASC or BLF, PEAK TRC, python-can CSV, ASAM MDF4) to JSON lines, CSV or text.
    Decode {
        /// DBC file; give it again for a bus of several protocols (an id in two is refused); default: the built-in SRX-4CH protocol.
        #[arg(long)]
        dbc: Vec<String>,
        /// The log file, or `-` (default) for standard input.
        #[arg(default_value = "-")]
        log: String,
        /// Output format.
        #[arg(long, value_enum, default_value_t = Format::Jsonl)]
        format: Format,
        /// Skip bad lines (counted on stderr) instead of stopping; accept a truncated MCAP.
        #[arg(long)]
        lenient: bool,
        /// Decode a file on N worker threads (0: one per core), output in the log's order.
        /// A pipe (`-`, a FIFO) is always decoded frame by frame as it arrives.
        #[arg(long, default_value_t = 1, value_name = "N")]
        jobs: usize,
    },
    /// Convert a log, by OUT's extension: .mcap (raw frames on /can/raw, decoded messages on
    /// /can/decoded/<Message>), .log (candump -L), .asc (Vector ASC) or .blf (Vector BLF).
    ///
    /// With --to parquet, OUT is a directory for one run: OUT/frames.parquet (every raw frame)
    /// and OUT/<Message>.parquet (one typed column per signal, in physical units); several LOGs
    /// (the pieces of one capture) go into the one file set, in order. An OUT file that
    /// exists, or a non-empty OUT directory, is refused unless --overwrite (or --force).
    Convert {
        /// The log file (candump -L, MCAP, ASC, BLF, TRC, python-can CSV or MF4), or `-` for
        /// standard input; several only with --to parquet.
        #[arg(required = true, num_args = 1..)]
        log: Vec<String>,
        /// The file to write: .mcap, .log, .asc or .blf (BLF: channel N+1 for an interface named ...N);
        /// with --to parquet, the directory.
        out: String,
        /// DBC file; give it again for a bus of several protocols (an id in two is refused); default: the built-in SRX-4CH protocol.
        #[arg(long)]
        dbc: Vec<String>,
        /// Skip bad lines (counted on stderr) instead of stopping; accept a truncated MCAP.
        #[arg(long)]
        lenient: bool,
        /// Write a Parquet archive directory instead of one log file.
        #[arg(long, value_enum)]
        to: Option<ConvertTo>,
        /// Replace an OUT file that exists (without it, an existing OUT is refused, as
        /// `record` does); with --to parquet: write into a non-empty OUT, removing the
        /// .parquet files in it first.
        #[arg(long, alias = "force")]
        overwrite: bool,
    },
    /// Per-id statistics of a log: count, rate, period jitter, gaps, E2E errors, bus load.
    ///
    /// On a pipe (`candump -L can0 | srxcan stats -`) or a named pipe, the report so far is
    /// printed every --every seconds of wall time in which frames came, marked "(running)",
    /// and the final one at the end of the input; with --json each report is one line.
    Stats {
        /// The log file (candump -L, MCAP, ASC, BLF, TRC, python-can CSV or MF4), or `-` for standard input.
        log: String,
        /// DBC file for names and E2E ids, repeatable like decode's; default: the built-in SRX-4CH protocol.
        #[arg(long)]
        dbc: Vec<String>,
        /// Bus bit rate in bit/s (default: the DBC's Baudrate, else 1000000).
        #[arg(long)]
        bitrate: Option<u32>,
        /// Stuff-bit estimate per frame: worst-case (canbusload default), none, tindell.
        #[arg(long, value_enum, default_value_t = StuffArg::WorstCase)]
        stuffing: StuffArg,
        /// Print the report as JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Skip bad lines (counted on stderr) instead of stopping; accept a truncated MCAP.
        #[arg(long)]
        lenient: bool,
        /// On a pipe: seconds of wall time between running reports; 0 prints only the final one.
        #[arg(long, default_value_t = 1.0, value_name = "SECS")]
        every: f64,
    },
    /// A live table of a bus or log in the terminal: one row per message with its latest
    /// signals, rate, period jitter, E2E errors and age; the bus load and the ECU's state.
    ///
    /// Reads a live bus (--bus socketcan:can0), a log file at its recorded pace (or as fast
    /// as possible with --max), or a pipe (`candump -L can0 | srxcan monitor -`). Redraws four
    /// times a second; q, Esc or Ctrl-C quits and leaves the terminal as it was. After the end
    /// of a log the last table stays until you quit. Standard output must be a terminal.
    Monitor(monitor::MonitorArgs),
    /// Play a log onto a bus like canplayer, on absolute deadlines.
    Play(play::PlayArgs),
    /// Capture a live bus to a log file, by OUT's extension: .log (candump -L), .asc, .blf or .mcap.
    ///
    /// Frames keep the kernel's receive timestamps; error frames are recorded. With
    /// --rotate-mb or --rotate-s the capture is cut into OUT-000.ext, OUT-001.ext, ... between
    /// two frames (none lost or repeated). Frames the kernel drops because this reader fell
    /// behind (SO_RXQ_OVFL) are reported on stderr as they happen and in the summary.
    /// SIGINT or SIGTERM (Ctrl-C) stops and finishes the file; so do --count and --duration.
    /// An existing OUT is refused unless --overwrite.
    Record(record::RecordArgs),
    /// Worst-case bus load of the DBC's cyclic messages (canbusload's default estimate).
    Busload {
        /// DBC file; give it again for a bus of several protocols (an id in two is refused); default: the built-in SRX-4CH protocol.
        #[arg(long)]
        dbc: Vec<String>,
        /// Bus bit rate in bit/s (on a CAN FD bus the nominal, arbitration bitrate).
        #[arg(long)]
        bitrate: u32,
        /// CAN FD data bitrate in bit/s: the data phase of FD messages with the bit rate switch (default: all at --bitrate).
        #[arg(long)]
        data_bitrate: Option<u32>,
        /// Control-cycle rate in Hz for the fastest cyclic messages (default: GenMsgCycleTime).
        #[arg(long)]
        rate_hz: Option<f64>,
        /// Stuff-bit estimate: worst-case (canbusload default), none (canbusload -i), tindell (older can-utils).
        #[arg(long, value_enum, default_value_t = StuffArg::WorstCase)]
        stuffing: StuffArg,
    },
    /// Print random frames encoded by our codec with their values (peer cross-check).
    #[command(hide = true)]
    PeerEncode {
        #[arg(long)]
        dbc: Vec<String>,
        #[arg(long, default_value_t = 1000)]
        count: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Print signed TorqueCmd / ControllerCmd frames with random test keys
    /// (one JSON object per line), for the AES-CMAC peer check.
    #[command(hide = true)]
    PeerMac {
        #[arg(long, default_value_t = 1000)]
        count: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Write a synthetic candump log of the protocol at 1 kHz (benchmarks).
    #[command(hide = true)]
    GenLog {
        /// Frames to write.
        #[arg(long)]
        frames: u64,
        /// Output file, `-` for standard output.
        out: String,
        /// Seed of the timing jitter and signal noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Log time of the first frame, seconds since the epoch.
        #[arg(long, default_value_t = 1_700_000_000.0)]
        start: f64,
    },
}

/// Output formats of `srxcan convert` that are not told by a file extension.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ConvertTo {
    /// A directory of Parquet files: frames.parquet and one file per message.
    Parquet,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum StuffArg {
    WorstCase,
    None,
    Tindell,
}

impl StuffArg {
    fn stuffing(self) -> Stuffing {
        match self {
            StuffArg::WorstCase => Stuffing::WorstCase,
            StuffArg::None => Stuffing::None,
            StuffArg::Tindell => Stuffing::Tindell,
        }
    }
}

/// The exit statuses, as `srxcan --help` states them.
const EXIT_STATUS: &str = "\
Exit status:
  0  done (also when the reader of standard output went away, as in `| head`)
  1  an error: one line on stderr, `srxcan: ...`, naming the file or bus and the remedy
  2  a usage error (an unknown option, a missing or bad argument): one line on stderr,
     `srxcan: error: ... (see srxcan COMMAND --help)`; srxcan without a command
     prints this help to stderr";

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(&e),
    };
    srx_driver::log::asc::set_time_zone(cli.tz);
    let r = match cli.cmd {
        Cmd::Decode {
            dbc,
            log,
            format,
            lenient,
            jobs,
        } => jobs_or_cores(jobs).and_then(|jobs| decode::decode_cmd(&dbc, &log, format, lenient, jobs)),
        Cmd::Convert {
            log,
            out,
            dbc,
            lenient,
            to,
            overwrite,
        } => match to {
            Some(ConvertTo::Parquet) => convert_parquet::convert_parquet(&dbc, &log, &out, lenient, overwrite),
            None => convert::convert_plain(&dbc, &log, &out, lenient, overwrite),
        },
        Cmd::Stats {
            log,
            dbc,
            bitrate,
            stuffing,
            json,
            lenient,
            every,
        } => stats::stats_cmd(stats::StatsOpts {
            dbc: &dbc,
            log: &log,
            bitrate,
            stuffing: stuffing.stuffing(),
            json,
            lenient,
            every,
        }),
        Cmd::Monitor(args) => monitor::monitor_cmd(args),
        Cmd::Play(args) => play::play_cmd(args),
        Cmd::Record(args) => record::record_cmd(args),
        Cmd::Busload {
            dbc,
            bitrate,
            data_bitrate,
            rate_hz,
            stuffing,
        } => misc::busload_cmd(&dbc, bitrate, data_bitrate, rate_hz, stuffing),
        Cmd::PeerEncode { dbc, count, seed } => misc::peer_encode_cmd(&dbc, count, seed),
        Cmd::PeerMac { count, seed } => misc::peer_mac_cmd(count, seed),
        Cmd::GenLog {
            frames,
            out,
            seed,
            start,
        } => genlog::gen_log_cmd(frames, &out, seed, start),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        // A closed stdout pipe: a quiet end.
        Err(Error::OutputClosed) => ExitCode::SUCCESS,
        Err(e) => {
            srx_driver::cli::errln(&format!("srxcan: {e}"));
            e.exit_code()
        }
    }
}

/// Ends a run whose command line clap refused (see
/// [`srx_driver::cli::usage_exit`]): the pointer to the help names the
/// subcommand when the error is about one.
fn usage_error(e: &clap::Error) -> ExitCode {
    let command = std::env::args()
        .nth(1)
        .filter(|a| Cli::command().find_subcommand(a).is_some());
    srx_driver::cli::usage_exit("srxcan", e, command.as_deref())
}

/// The most worker threads `--jobs` starts: each holds blocks of the log, so
/// a billion of them would be tens of gigabytes before the first line.
const MAX_JOBS: usize = 256;

/// `--jobs N`, with 0 meaning one per core; more than [`MAX_JOBS`] refused.
fn jobs_or_cores(jobs: usize) -> Result<usize> {
    if jobs > MAX_JOBS {
        return Err(Error::Failed(format!(
            "decode: --jobs {jobs} is more than {MAX_JOBS} worker threads (0: one per core)"
        )));
    }
    Ok(if jobs == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        jobs
    })
}

/// The database of the `--dbc` files, merged in the order given (a bus of
/// several protocols); none: the built-in SRX-4CH protocol. What the loader
/// accepted but the user should know (CANdb++'s placeholder message skipped,
/// a length no frame has) goes to stderr, one line a note.
fn load_db(paths: &[String]) -> Result<Database> {
    let load = |p: &String| {
        let db =
            Database::from_file(p).map_err(|e| Error::Failed(format!("{e} (fix the DBC file or leave out --dbc)")))?;
        for note in db.notes() {
            srx_driver::cli::errln(&format!("srxcan: {}: {note}", quote_path(p)));
        }
        Ok::<_, Error>(db)
    };
    let Some((first, rest)) = paths.split_first() else {
        return Database::parse(srx_driver::SRX4CH_DBC).map_err(|e| Error::Failed(format!("built-in DBC: {e}")));
    };
    let mut db = load(first)?;
    for p in rest {
        db = db
            .merge(load(p)?)
            .map_err(|e| Error::Failed(format!("--dbc {p}: {e}")))?;
    }
    Ok(db)
}

/// The DBC `decode` and `stats` apply to `log`, and what it is (for
/// `stats` to print): the file `--dbc` names (`--dbc builtin`: the built-in
/// SRX-4CH protocol); without `--dbc`, the built-in protocol only if the log
/// is ours: its first frames of the protocol's ids have the protocol's
/// lengths and mostly pass its E2E checks (a foreign log's frames of the
/// same ids fail them). A stream (`-`, a FIFO) cannot be read twice: the
/// built-in protocol applies, unchecked.
fn load_db_for_log(dbc: &[String], log: &str) -> Result<(Database, String)> {
    match dbc {
        [p] if p == "builtin" && !std::path::Path::new("builtin").exists() => {
            return Ok((
                load_db(&[])?,
                "the built-in SRX-4CH protocol (--dbc builtin)".to_owned(),
            ));
        }
        [] => {}
        paths => {
            let shown: Vec<String> = paths.iter().map(|p| quote_path(p)).collect();
            return Ok((load_db(paths)?, shown.join(" + ")));
        }
    }
    let builtin = load_db(&[])?;
    let regular = log != "-" && std::fs::metadata(log).is_ok_and(|m| m.is_file());
    if !regular {
        return Ok((
            builtin,
            "the built-in SRX-4CH protocol (a stream: not checked to be ours)".to_owned(),
        ));
    }
    let Ok(mut reader) = LogReader::open(log, true) else {
        return Ok((builtin, "the built-in SRX-4CH protocol".to_owned()));
    };
    let mut st = stats::new_stats(&builtin, None, Stuffing::default())?;
    let (mut known, mut short) = (0u64, 0u64);
    let mut seen = 0;
    while let Some(Ok(rec)) = reader.next_record() {
        let f = &rec.frame;
        if let Some(m) = builtin.message(f.id, f.extended)
            && f.is_data()
        {
            known += 1;
            if f.data().len() < m.size {
                short += 1;
            }
            st.add(rec.t, f);
        }
        seen += 1;
        if seen >= 4096 {
            break;
        }
    }
    let rep = st.finish(|_, _| None);
    let e2e_frames: u64 = rep.ids.iter().filter(|s| s.e2e).map(|s| s.count).sum();
    let e2e_errors: u64 = rep.ids.iter().filter(|s| s.e2e).map(|s| s.e2e_errors()).sum();
    let ours = short * 10 <= known && e2e_errors * 2 <= e2e_frames;
    if ours {
        let why = if known == 0 {
            "no frame of its ids in the log's first frames"
        } else {
            "detected: the log's frames have its lengths and E2E protection"
        };
        return Ok((builtin, format!("the built-in SRX-4CH protocol ({why})")));
    }
    let none = Database::parse("VERSION \"\"\n").map_err(|e| Error::Failed(format!("empty DBC: {e}")))?;
    Ok((
        none,
        format!(
            "none: the log is not SRX-4CH's ({e2e_errors} of {e2e_frames} frames of its E2E messages fail their checks, {short} of {known} are too short); name a DBC with --dbc (--dbc builtin: the built-in protocol)"
        ),
    ))
}

/// A path for a one-line message.
fn quote_path(p: &str) -> String {
    srx_driver::dbc::quote::quote(p)
}

/// One line to stdout through the checked path: a closed pipe is a quiet end
/// (`Ok`), any other write error an error line.
fn out(text: &str) -> Result<()> {
    match srx_driver::cli::outln(text) {
        Ok(()) | Err(srx_driver::cli::OutputError::Closed) => Ok(()),
        Err(e) => Err(e.into()),
    }
}

/// Opens a log of either format.
fn open_log(log: &str, lenient: bool) -> Result<LogReader> {
    LogReader::open(log, lenient).map_err(|e| log_err(e, lenient))
}

/// Calls `f` with every record of `reader`, redrawing `progress` now and
/// then; stops at the first log error (as [`log_err`] words it) or the first
/// error of `f`.
fn each_record(
    reader: &mut LogReader,
    progress: &mut Progress,
    mut f: impl FnMut(&LogRecord<'_>) -> Result<()>,
) -> Result<()> {
    let mut n = 0u32;
    let lenient = reader.lenient();
    while let Some(rec) = reader.next_record() {
        f(&rec.map_err(|e| log_err(e, lenient))?)?;
        n += 1;
        if n == 1 << 15 {
            n = 0;
            progress.update(reader);
        }
    }
    Ok(())
}

/// One line for a log error, with the remedy.
/// The hint to pass `--lenient` only for a bad line or message, and only
/// when it was not given (a read error, or what even `--lenient` stops at,
/// gets none).
fn log_err(e: LogError, lenient: bool) -> Error {
    use srx_driver::log::candump::CandumpError;
    Error::Failed(match e {
        LogError::Candump { ref source, .. } if source.line() == Some(1) && !lenient => format!(
            "{e}; the first line is not that of any log srxcan reads: candump -L '(1.000000) can0 123#11', MCAP (binary magic), Vector BLF (binary magic LOGG), ASAM MDF 4 (binary 'MDF     '), Vector ASC 'date ...', PEAK TRC ';$FILEVERSION=...', python-can CSV 'timestamp,arbitration_id,...' (pass --lenient to skip bad lines)"
        ),
        LogError::Candump {
            source: CandumpError::Line { .. },
            ..
        } if !lenient => format!("{e}; fix or remove the line, or pass --lenient to skip bad lines"),
        LogError::Mcap { .. } if !lenient => format!("{e}; pass --lenient to skip bad frame messages"),
        LogError::Text { .. } if !lenient => {
            format!("{e}; fix or remove the line, or pass --lenient to skip bad lines")
        }
        LogError::Blf { ref source, .. } if matches!(source, srx_driver::log::blf::BlfError::Truncated { .. }) => {
            format!("{e}; use --lenient to accept a truncated recording")
        }
        LogError::Blf { .. } if !lenient => format!("{e}; pass --lenient to skip damaged objects and containers"),
        LogError::Mdf { ref source, .. } if matches!(source, srx_driver::log::mf4::MdfError::Truncated { .. }) => {
            format!("{e}; use --lenient to accept a truncated recording")
        }
        LogError::Mdf {
            source: srx_driver::log::mf4::MdfError::Unsupported { .. } | srx_driver::log::mf4::MdfError::Io { .. },
            ..
        } => e.to_string(),
        LogError::Mdf { .. } if !lenient => format!("{e}; pass --lenient to skip damaged records, blocks and groups"),
        other => other.to_string(),
    })
}

/// Reports what a lenient read skipped or where a truncated MCAP ended.
fn finish_log(reader: &LogReader) {
    let skipped = reader.skipped();
    if skipped > 0 {
        let last = reader.last_skipped().unwrap_or_default();
        srx_driver::cli::errln(&format!(
            "srxcan: {}: skipped {skipped} bad {} (last: {last})",
            reader.name(),
            match reader.format() {
                LogFormat::Mcap => "frame messages",
                LogFormat::Blf => "BLF objects or containers",
                LogFormat::Mf4 => "MDF records, blocks or groups",
                _ => "lines",
            }
        ));
    }
    if let Some((offset, len)) = reader.truncation() {
        let what = if reader.format() == LogFormat::Blf {
            format!(
                "the BLF file ends early (torn object at offset {offset} of {len} bytes); every object before it was read"
            )
        } else if reader.format() == LogFormat::Mf4 {
            format!(
                "the MDF file ends early (inside or before the block at offset {offset} of {len} bytes); what lies before it was read"
            )
        } else {
            format!(
                "the MCAP file ends early (torn record at offset {offset} of {len} bytes); every complete chunk was read"
            )
        };
        srx_driver::cli::errln(&format!("srxcan: {}: {what}", reader.name()));
    }
}
