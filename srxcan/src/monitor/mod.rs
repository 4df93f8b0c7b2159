//! `srxcan monitor`: a live table of the bus in the terminal, in the manner
//! of `cansniffer` and `cantools monitor`: one row per message with its
//! latest decoded signals, rate, period jitter, E2E errors and age, the bus
//! load and the ECU's state, redrawn four times a second.
//!
//! The input is read on its own thread ([`crate::feed`], or a bus reader
//! here) and the frames go into a [`model::Model`]; the terminal loop only
//! drains them, draws the model's [`model::Table`] and reads keys. Standard
//! output must be a terminal (an error says so otherwise: a pipe gets
//! `srxcan stats -` or `decode -`); keys are read from the terminal even when
//! standard input is the log (crossterm opens `/dev/tty`).

pub mod model;
pub mod view;

use crate::error::{Error, Result};
use crate::feed::{self, Item, Receiver, Took};
use crate::{finish_log, load_db, open_log};
use model::Model;
use ratatui::Terminal;
use ratatui::backend::CrosstermBackend;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::crossterm::{cursor, execute, terminal};
use srx_driver::bus::{Bus, SystemClock};
use srx_driver::frame::Timestamp;
use srx_driver::log::read::LogReader;
use std::io::{self, IsTerminal};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

// The command line of `srxcan monitor` (its help text is the variant's in main.rs).
#[derive(clap::Args)]
pub struct MonitorArgs {
    /// The log file (candump -L, MCAP, ASC, BLF, TRC, python-can CSV or MF4), or `-` for standard input (`candump -L can0 | srxcan monitor -`).
    #[arg(required_unless_present = "bus", conflicts_with = "bus")]
    pub log: Option<String>,
    /// Watch a live bus instead of a log: socketcan:IFACE (or a bare interface name).
    /// (mem:NAME buses exist inside one process only, so they are refused here.)
    #[arg(long)]
    pub bus: Option<String>,
    /// DBC file; give it again for a bus of several protocols (an id in two is refused); default: the built-in SRX-4CH protocol.
    #[arg(long)]
    pub dbc: Vec<String>,
    /// Bus bit rate in bit/s for the bus load (default: the DBC's Baudrate, else 1000000).
    #[arg(long)]
    pub bitrate: Option<u32>,
    /// Read a log file as fast as possible instead of at its recorded pace.
    #[arg(long, conflicts_with = "speed")]
    pub max: bool,
    /// Speed factor for a log file: 2 plays it twice as fast.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Skip bad lines instead of stopping (counted on stderr after quitting at the end of the log);
    /// accept a truncated MCAP.
    #[arg(long)]
    pub lenient: bool,
}

/// How often the screen is redrawn.
const REDRAW: Duration = Duration::from_millis(250);
/// Longest wait for a key before new frames are taken in.
const POLL: Duration = Duration::from_millis(50);
/// Longest time frames are taken in before keys are looked at again.
const DRAIN: Duration = Duration::from_millis(50);

/// Where the frames come from.
enum Input {
    /// A log read on the feed thread; `paced` when it plays at its recorded pace.
    Log {
        handle: Option<JoinHandle<LogReader>>,
        paced: Option<f64>,
    },
    /// A live bus.
    Bus,
}

pub fn monitor_cmd(a: MonitorArgs) -> Result<()> {
    crate::feed::check_speed("monitor", a.speed)?;
    if let Some(addr) = a.bus.as_deref().filter(|b| b.starts_with("mem:")) {
        return Err(Error::Failed(format!(
            "monitor: --bus {addr}: a mem: bus lives inside one process, so another program's frames never reach it; watch socketcan:IFACE, or pipe a log in"
        )));
    }
    if !io::stdout().is_terminal() {
        return Err(
            "monitor: standard output is not a terminal; run srxcan monitor in a terminal \
                    (for a pipe or a file, srxcan stats - prints a running summary and srxcan decode - every frame)"
                .into(),
        );
    }
    let db = load_db(&a.dbc)?;
    let mut model = Model::new(&db, a.bitrate).map_err(|e| Error::Failed(format!("monitor: {e}")))?;
    let (source, rx, mut input) = match (&a.bus, &a.log) {
        (Some(addr), _) => {
            let bus = crate::play::open_bus(addr, Arc::new(SystemClock))
                .map_err(|e| Error::Failed(format!("monitor: opening {addr}: {e}")))?;
            let name = bus.name().to_owned();
            (name, spawn_bus(bus), Input::Bus)
        }
        (None, Some(log)) => {
            if log == "-" && io::stdin().is_terminal() {
                return Err("monitor: standard input is the terminal; pipe a log in \
                            (candump -L can0 | srxcan monitor -) or give a log file"
                    .into());
            }
            let reader = open_log(log, a.lenient)?;
            let paced = (!a.max && !feed::is_stream(log)).then_some(a.speed);
            let name = reader.name().to_owned();
            let (rx, handle) = feed::spawn(reader, paced);
            (
                name,
                rx,
                Input::Log {
                    handle: Some(handle),
                    paced,
                },
            )
        }
        (None, None) => return Err("monitor: give a log file, `-` for standard input, or --bus ADDR".into()),
    };
    let ended = {
        let _guard = TermGuard::enter()?;
        let backend = CrosstermBackend::new(io::stdout());
        let mut term = Terminal::new(backend).map_err(|e| Error::Failed(format!("monitor: the terminal: {e}")))?;
        ui(&mut term, &mut model, &source, &rx, &input, a.max)?
    };
    // The terminal is back to normal: say what went wrong, if anything.
    if let Input::Log { handle, .. } = &mut input
        && ended.is_some()
        && let Some(h) = handle.take()
        && let Ok(reader) = h.join()
    {
        finish_log(&reader);
    }
    match ended {
        Some(Err(e)) => Err(e),
        _ => Ok(()),
    }
}

/// Raw mode and the alternate screen while it lives; the terminal as it was
/// after it (also when a panic unwinds through it).
struct TermGuard;

/// Leaves the alternate screen and raw mode (idempotent).
fn restore_terminal() {
    let _ = execute!(io::stdout(), terminal::LeaveAlternateScreen, cursor::Show);
    let _ = terminal::disable_raw_mode();
}

impl TermGuard {
    fn enter() -> Result<TermGuard> {
        // A panic's message would be printed on the alternate screen and
        // wiped with it: restore first, then let the usual hook print.
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            restore_terminal();
            hook(info);
        }));
        terminal::enable_raw_mode()
            .map_err(|e| Error::Failed(format!("monitor: cannot put the terminal in raw mode: {e}")))?;
        let g = TermGuard;
        execute!(io::stdout(), terminal::EnterAlternateScreen, cursor::Hide)
            .map_err(|e| Error::Failed(format!("monitor: cannot switch to the alternate screen: {e}")))?;
        Ok(g)
    }
}

impl Drop for TermGuard {
    fn drop(&mut self) {
        restore_terminal();
    }
}

/// Receives from `bus` on a new thread until the receiver is dropped or the
/// bus fails; error frames become notes.
fn spawn_bus(mut bus: Box<dyn Bus>) -> Receiver {
    let (tx, rx) = feed::queue();
    std::thread::spawn(move || {
        let mut errors = 0u64;
        loop {
            let item = match bus.recv(Duration::from_millis(200)) {
                Ok(Some(tf)) => Item::Frame(tf.t, tf.frame),
                Ok(None) => continue,
                Err(e) if e.is_error_frame() => {
                    errors += 1;
                    Item::Note(format!("{errors} bus errors, last: {e}"))
                }
                Err(e) => Item::End(Err(Error::Failed(format!("monitor: {}: {e}", bus.name())))),
            };
            let end = matches!(item, Item::End(_));
            if tx.send(item).is_err() || end {
                return;
            }
        }
    });
    rx
}

/// The terminal loop; returns how the input ended, if it did, when the user quits.
fn ui<B: ratatui::backend::Backend>(
    term: &mut Terminal<B>,
    model: &mut Model<'_>,
    source: &str,
    rx: &Receiver,
    input: &Input,
    max: bool,
) -> Result<Option<Result<()>>>
where
    B::Error: std::fmt::Display,
{
    let mut ended: Option<Result<()>> = None;
    let mut note: Option<String> = None;
    // Log time of the latest frame and when it was taken in: ages run on from there.
    let mut anchor: Option<(Timestamp, Instant)> = None;
    let mut last_draw: Option<Instant> = None;
    let mut items = Vec::new();
    let live_state = match input {
        Input::Bus => "live".to_owned(),
        Input::Log { paced: Some(s), .. } => format!("playing at {s}x"),
        Input::Log { paced: None, .. } if max => "reading as fast as possible".to_owned(),
        Input::Log { paced: None, .. } => "live".to_owned(),
    };
    loop {
        // Take in what has arrived, for a bounded time.
        let t0 = Instant::now();
        let mut got = false;
        while ended.is_none() && t0.elapsed() < DRAIN {
            match rx.take(&mut items, Duration::ZERO) {
                Took::Some => {}
                Took::Timeout => break,
                Took::Disconnected => {
                    ended = Some(Err("monitor: the input stopped".into()));
                    last_draw = None;
                }
            }
            for item in items.drain(..) {
                match item {
                    Item::Frame(t, f) => {
                        model.add(t, &f);
                        got = true;
                    }
                    Item::Note(n) => note = Some(n),
                    Item::End(r) => {
                        if let Err(e) = &r {
                            note = Some(e.to_string());
                        }
                        ended = Some(r);
                        last_draw = None;
                    }
                }
            }
        }
        if got && let Some(t) = model.latest() {
            anchor = Some((t, Instant::now()));
        }
        if last_draw.is_none_or(|d| d.elapsed() >= REDRAW) {
            let now = match anchor {
                // Ages grow in real time while the input runs; they stop at its end.
                Some((t, at)) if ended.is_none() && !max => Timestamp(t.0 + at.elapsed().as_nanos() as u64),
                Some((t, _)) => t,
                None => Timestamp(0),
            };
            let table = model.table(now);
            let state = match &ended {
                None => live_state.as_str(),
                Some(Ok(())) => "end of input",
                Some(Err(_)) => "input stopped",
            };
            let status = view::Status {
                source,
                state,
                note: note.as_deref(),
            };
            term.draw(|f| view::draw(f, &table, &status))
                .map_err(|e| Error::Failed(format!("monitor: drawing: {e}")))?;
            last_draw = Some(Instant::now());
        }
        let wait = if got { Duration::ZERO } else { POLL };
        if event::poll(wait).map_err(|e| Error::Failed(format!("monitor: reading keys: {e}")))? {
            match event::read().map_err(|e| Error::Failed(format!("monitor: reading keys: {e}")))? {
                Event::Key(k) if k.kind != KeyEventKind::Release => {
                    let ctrl_c = k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char('c');
                    if ctrl_c || matches!(k.code, KeyCode::Char('q') | KeyCode::Char('Q') | KeyCode::Esc) {
                        return Ok(ended);
                    }
                }
                Event::Resize(..) => last_draw = None,
                _ => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use srx_driver::bus::mem::MemBus;
    use srx_driver::dbc::Database;

    #[test]
    fn frames_of_a_memory_bus_reach_the_table() {
        // The --bus path in-process: a mem bus has no endpoint outside this
        // process, so the binary cannot be pointed at one from a test.
        let clock = Arc::new(srx_driver::bus::ManualClock::new(Timestamp(5_000_000_000)));
        let net = MemBus::new("monitor-test", clock);
        let mut tx = net.endpoint();
        let rx = spawn_bus(Box::new(net.endpoint()));
        let db = Database::parse(srx_driver::SRX4CH_DBC).unwrap();
        let mut m = Model::new(&db, None).unwrap();
        let f = srx_driver::log::synthetic::enabled_ecu_status(1).unwrap();
        tx.send(&f).unwrap();
        let mut items = Vec::new();
        assert_eq!(rx.take(&mut items, Duration::from_secs(30)), Took::Some);
        match &items[0] {
            Item::Frame(t, f) => m.add(*t, f),
            _ => panic!("expected a frame"),
        }
        let t = m.table(Timestamp(5_000_000_000));
        assert_eq!(t.rows[0].name, "EcuStatus");
        assert_eq!(
            t.ecu,
            model::EcuState::Seen {
                state: "Enabled".into(),
                fault: Some("None".into())
            }
        );
    }
}
