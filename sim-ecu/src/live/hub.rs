//! [`LiveHub`]: what the physics, the control loop and the page's server
//! share. The physics and the loop only write to it, wait-free (sequence-locked
//! cells and atomics); the server only reads the views and writes the hand.
//!
//! It also holds the run's phase as the page sees it ([`RunPhase`]): a run
//! that waits for its person ([`LiveHub::await_start`]: nothing of the
//! experiment runs until a page sends `start`), runs, and ends
//! ([`LiveHub::end_run`]: the outcome and the summary go to every page, and
//! [`LiveHub::await_end_seen`] keeps the server up, bounded, until a page
//! says it has shown them). The runner's thread calls those, before and
//! after the loop, never the loop itself.
//!
//! The seats: at most [`MAX_CLIENTS`] sockets at once, and a socket that has
//! never answered (a half-open or idle connection: no message, no pong)
//! within [`EVICT_NEVER_ANSWERED`] is the first to give its seat up to a new
//! client, then one silent for [`EVICT_SILENT`]; the holder of the arm never. So a crowd of idle sockets
//! cannot lock the person out.

use super::protocol::{PersonMessage, StateMessage, end_message};
use super::setup::LiveSetup;
use super::view::{ControlView, LiveSafety, PlantView, RunPhase, SeqCell};
use crate::ecu::EstopButton;
use crate::hand::HandInput;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Most WebSocket clients connected at once. A new client takes the seat of
/// one that never answered, or of one silent for [`EVICT_SILENT`]; past
/// that, the server answers `503`.
pub const MAX_CLIENTS: usize = 16;
/// A client that has answered before but is silent this long (no message, no
/// pong to the server's pings) gives its seat up to a new client.
pub const EVICT_SILENT: Duration = Duration::from_secs(2);
/// A client that has never answered gives its seat up once it has had this
/// long to answer the server's first ping (a live page answers within ms).
pub const EVICT_NEVER_ANSWERED: Duration = Duration::from_millis(500);
/// How often [`LiveHub::await_start`] and [`LiveHub::await_end_seen`] look again.
const AWAIT_POLL: Duration = Duration::from_millis(20);
/// Once no page is connected for this long, [`LiveHub::await_end_seen`]
/// stops waiting for one (a page that retries comes back within it).
const NO_PAGE_GRACE: Duration = Duration::from_secs(3);

/// A connected client's seat.
#[derive(Debug)]
struct SeatEntry {
    client: u64,
    joined: Instant,
    heard: Option<Instant>,
    evict: Arc<AtomicBool>,
}

/// What a seat's session needs: its number, and the flag that tells it to
/// give the seat up.
#[derive(Debug)]
pub(super) struct Joined {
    pub(super) client: u64,
    pub(super) evicted: Arc<AtomicBool>,
}

/// What the physics, the control loop and the server share. Cheap to share
/// (`Arc`); every method the physics or the loop calls is wait-free.
#[derive(Debug)]
pub struct LiveHub {
    setup: LiveSetup,
    setup_json: String,
    plant: SeqCell<19>,
    control: SeqCell<8>,
    external_control: AtomicBool,
    hand: Arc<HandInput>,
    estop: Arc<EstopButton>,
    next_client: AtomicU64,
    clients: AtomicUsize,
    stop: AtomicBool,
    phase: AtomicU8,
    start_asked: AtomicBool,
    end: Mutex<Option<String>>,
    end_version: AtomicU64,
    end_seen: AtomicBool,
    ever_joined: AtomicBool,
    seats: Mutex<Vec<SeatEntry>>,
}

impl LiveHub {
    /// A hub for a run of `setup`.
    pub fn new(setup: LiveSetup) -> Arc<LiveHub> {
        let setup_json = serde_json::to_string(&setup).unwrap_or_else(|_| "{\"type\":\"setup\"}".into());
        Arc::new(LiveHub {
            setup,
            setup_json,
            plant: SeqCell::default(),
            control: SeqCell::default(),
            external_control: AtomicBool::new(false),
            hand: Arc::new(HandInput::default()),
            estop: Arc::new(EstopButton::default()),
            next_client: AtomicU64::new(1),
            clients: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
            phase: AtomicU8::new(RunPhase::Running.to_u8()),
            start_asked: AtomicBool::new(false),
            end: Mutex::new(None),
            end_version: AtomicU64::new(0),
            end_seen: AtomicBool::new(false),
            ever_joined: AtomicBool::new(false),
            seats: Mutex::new(Vec::new()),
        })
    }

    /// Where the run is. A hub starts [`RunPhase::Running`] (a run that does
    /// not wait, e.g. with its controller in another process);
    /// [`await_start`](Self::await_start) makes it wait.
    pub fn phase(&self) -> RunPhase {
        RunPhase::from_u8(self.phase.load(Ordering::Acquire))
    }

    fn set_phase(&self, phase: RunPhase) {
        self.phase.store(phase.to_u8(), Ordering::Release);
    }

    /// The run waits for its person: the phase is [`RunPhase::Waiting`]
    /// (the page shows `plant`, the arm at rest, and the regions, and offers
    /// Start) until a page sends `start`, or `stop` is set. Returns whether
    /// the person started it (then the phase is [`RunPhase::Running`]).
    pub fn await_start(&self, plant: &PlantView, stop: &AtomicBool) -> bool {
        self.publish_plant(plant);
        self.set_phase(RunPhase::Waiting);
        while !self.start_asked.load(Ordering::Acquire) {
            if stop.load(Ordering::Acquire) || self.stopped() {
                return false;
            }
            std::thread::sleep(AWAIT_POLL);
        }
        self.set_phase(RunPhase::Running);
        true
    }

    /// The run is over: every page gets the `end` message with `outcome`
    /// (`"completed"` or the fault's line) and, when given, the summary (as
    /// `summary.json` has it). Call it again with the summary once the
    /// figures are drawn: the pages get the new one.
    pub fn end_run(&self, outcome: &str, faulted: bool, summary: Option<&serde_json::Value>) {
        *lock(&self.end) = Some(end_message(outcome, faulted, summary));
        self.end_version.fetch_add(1, Ordering::AcqRel);
        self.set_phase(RunPhase::Ended);
    }

    /// The latest `end` message and its version (0: none yet).
    pub(super) fn end_json(&self) -> (u64, Option<String>) {
        let g = lock(&self.end);
        (self.end_version.load(Ordering::Acquire), g.clone())
    }

    /// Keeps the page's server up after [`end_run`](Self::end_run) until a
    /// page has said it showed the end (`seen_end`), at most `max`; at once
    /// when no page ever connected, and after a few seconds without any.
    /// Returns whether a page saw the end.
    pub fn await_end_seen(&self, max: Duration) -> bool {
        let deadline = Instant::now() + max;
        let mut no_page_since: Option<Instant> = None;
        loop {
            if self.end_seen.load(Ordering::Acquire) {
                return true;
            }
            if !self.ever_joined.load(Ordering::Acquire) || self.stopped() || Instant::now() >= deadline {
                return false;
            }
            if self.clients() == 0 {
                let since = *no_page_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= NO_PAGE_GRACE {
                    return false;
                }
            } else {
                no_page_since = None;
            }
            std::thread::sleep(AWAIT_POLL);
        }
    }

    /// The run's setup.
    pub fn setup(&self) -> &LiveSetup {
        &self.setup
    }

    /// The setup message, as `GET /setup` and the WebSocket send it.
    pub fn setup_json(&self) -> &str {
        &self.setup_json
    }

    /// The hand the page moves (give it to [`crate::hand::RemoteHand::new`]).
    pub fn hand(&self) -> &Arc<HandInput> {
        &self.hand
    }

    /// The page's emergency-stop button (give it to
    /// [`crate::SimEcu::set_estop_button`]).
    pub fn estop(&self) -> &Arc<EstopButton> {
        &self.estop
    }

    /// The simulated ECU publishes the plant's state (wait-free). Unless the
    /// controller publishes its own side ([`publish_control`](Self::publish_control)),
    /// the ECU's estimate of it is published too.
    pub fn publish_plant(&self, p: &PlantView) {
        self.plant.write(&p.pack());
        if !self.external_control.load(Ordering::Relaxed) {
            let (region, x_d, error) = self.setup.region_of(p);
            let safety = if p.faulted {
                LiveSafety::Faulted
            } else if p.enabled {
                LiveSafety::Enabled
            } else {
                LiveSafety::Disabled
            };
            self.control.write(
                &ControlView {
                    x_d,
                    region,
                    safety,
                    tau: p.tau,
                    error,
                }
                .pack(),
            );
        }
    }

    /// The controller publishes its side (wait-free; one thread, the control loop's).
    pub fn publish_control(&self, c: &ControlView) {
        self.external_control.store(true, Ordering::Relaxed);
        self.control.write(&c.pack());
    }

    /// The latest plant and controller views.
    pub fn latest(&self) -> (PlantView, ControlView) {
        (
            PlantView::unpack(&self.plant.read().0),
            ControlView::unpack(&self.control.read().0),
        )
    }

    /// The state message, as `GET /state` and the WebSocket send it, seen by
    /// `client` (0: an HTTP request, which holds nothing).
    pub fn state_json(&self, client: u64) -> String {
        let (p, c) = self.latest();
        let mut m = StateMessage::in_phase(&p, &c, &self.hand.read(), client, self.phase());
        m.estop = self.estop.pressed();
        m.to_json()
    }

    /// What a message from `client` does: to the hand while the run runs,
    /// to the run's phase (`start`, `seen_end`), to the E-stop button in any
    /// phase (any page may push it in or pull it out). A message the phase
    /// has no use for is refused in words (the server sends them back), and
    /// so is a Start while the E-stop is pushed in.
    pub fn apply(&self, client: u64, message: PersonMessage) -> Result<(), &'static str> {
        // A Start already asked for counts as started (the runner flips the
        // phase within a poll).
        let phase = match self.phase() {
            RunPhase::Waiting if self.start_asked.load(Ordering::Acquire) => RunPhase::Running,
            p => p,
        };
        match message {
            PersonMessage::Hand(_) | PersonMessage::Force(_) if phase == RunPhase::Waiting => {
                return Err("the run has not started: press Start first");
            }
            PersonMessage::Hand(_) | PersonMessage::Force(_) if phase == RunPhase::Ended => {
                return Err("the run is over: the arm no longer moves");
            }
            PersonMessage::Hand(p) => self.hand.set_hand(client, p),
            PersonMessage::Force(f) => self.hand.set_force(client, f),
            PersonMessage::Release => self.hand.release(client),
            PersonMessage::Estop(true) => {
                self.estop.press();
                tracing::warn!("live: client {client} pressed the E-stop");
            }
            PersonMessage::Estop(false) => {
                if self.estop.pressed() {
                    tracing::info!("live: client {client} released the E-stop (the ECU stays latched until its reset)");
                }
                self.estop.release();
            }
            PersonMessage::Start if phase == RunPhase::Waiting && self.estop.pressed() => {
                return Err("the E-stop is pressed: release it before you start");
            }
            PersonMessage::Start if phase == RunPhase::Waiting => {
                self.start_asked.store(true, Ordering::Release);
                tracing::info!("live: client {client} pressed Start");
            }
            PersonMessage::Start => return Err("the run has already started"),
            PersonMessage::SeenEnd if phase == RunPhase::Ended => self.end_seen.store(true, Ordering::Release),
            PersonMessage::SeenEnd => return Err("the run has not ended yet"),
            PersonMessage::Enabling(on) => self.hand.set_enabling(client, on),
        }
        Ok(())
    }

    /// Asks the server to stop (connections close within a few tens of ms).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Release);
    }

    /// Whether [`stop`](Self::stop) was asked for.
    pub fn stopped(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// A seat for a new client: a free one, else the seat of the client that
    /// joined first among those that never answered (within
    /// [`EVICT_NEVER_ANSWERED`]), else of the one silent
    /// longest past [`EVICT_SILENT`] (never the arm's holder), which is told
    /// to go. `None`: every seat is taken by a live client. Give it back with
    /// [`leave`](Self::leave).
    pub(super) fn join(&self) -> Option<Joined> {
        let mut seats = lock(&self.seats);
        if seats.len() >= MAX_CLIENTS {
            let holder = self.hand.read().holder;
            let now = Instant::now();
            let never = seats
                .iter()
                .enumerate()
                .filter(|(_, s)| s.client != holder && s.heard.is_none())
                .filter(|(_, s)| now.duration_since(s.joined) >= EVICT_NEVER_ANSWERED)
                .min_by_key(|(_, s)| s.joined)
                .map(|(i, _)| i);
            let silent = || {
                seats
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| s.client != holder)
                    .filter_map(|(i, s)| s.heard.map(|h| (i, h)))
                    .filter(|(_, h)| now.duration_since(*h) >= EVICT_SILENT)
                    .min_by_key(|(_, h)| *h)
                    .map(|(i, _)| i)
            };
            let victim = never.or_else(silent)?;
            let gone = seats.swap_remove(victim);
            gone.evict.store(true, Ordering::Release);
            self.hand.release(gone.client);
            tracing::debug!("live: client {} gave its seat up (silent)", gone.client);
        }
        let client = self.next_client.fetch_add(1, Ordering::AcqRel);
        let evicted = Arc::new(AtomicBool::new(false));
        seats.push(SeatEntry {
            client,
            joined: Instant::now(),
            heard: None,
            evict: evicted.clone(),
        });
        self.clients.store(seats.len(), Ordering::Release);
        self.ever_joined.store(true, Ordering::Release);
        Some(Joined { client, evicted })
    }

    /// `client` answered (a message or a pong): it is alive.
    pub(super) fn heard(&self, client: u64) {
        let mut seats = lock(&self.seats);
        if let Some(s) = seats.iter_mut().find(|s| s.client == client) {
            s.heard = Some(Instant::now());
        }
    }

    /// `client` is gone: it lets go of what it held.
    pub(super) fn leave(&self, client: u64) {
        self.hand.release(client);
        let mut seats = lock(&self.seats);
        seats.retain(|s| s.client != client);
        self.clients.store(seats.len(), Ordering::Release);
    }

    /// How many clients are connected.
    pub fn clients(&self) -> usize {
        self.clients.load(Ordering::Acquire)
    }
}

/// The server's own locks (never taken by the physics or the loop): a
/// poisoned one only means a server task panicked mid-update; the data is
/// whole (plain values), so go on with it.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}
