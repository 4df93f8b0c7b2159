//! [`LiveHub`]: what the physics, the control loop and the page's server
//! share. The physics and the loop only write to it, wait-free (sequence-locked
//! cells and atomics); the server only reads the views and writes the hand.

use super::protocol::{PersonMessage, StateMessage};
use super::setup::LiveSetup;
use super::view::{ControlView, LiveSafety, PlantView, SeqCell};
use crate::hand::HandInput;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

/// Most WebSocket clients connected at once; the server answers more with `503`.
pub const MAX_CLIENTS: usize = 16;

/// What the physics, the control loop and the server share. Cheap to share
/// (`Arc`); every method the physics or the loop calls is wait-free.
#[derive(Debug)]
pub struct LiveHub {
    setup: LiveSetup,
    setup_json: String,
    plant: SeqCell<17>,
    control: SeqCell<8>,
    external_control: AtomicBool,
    hand: Arc<HandInput>,
    next_client: AtomicU64,
    clients: AtomicUsize,
    stop: AtomicBool,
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
            next_client: AtomicU64::new(1),
            clients: AtomicUsize::new(0),
            stop: AtomicBool::new(false),
        })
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
        StateMessage::new(&p, &c, &self.hand.read(), client).to_json()
    }

    /// What a message from `client` does to the hand.
    pub fn apply(&self, client: u64, message: PersonMessage) {
        match message {
            PersonMessage::Hand(p) => self.hand.set_hand(client, p),
            PersonMessage::Force(f) => self.hand.set_force(client, f),
            PersonMessage::Release => self.hand.release(client),
            PersonMessage::Enabling(on) => self.hand.set_enabling(client, on),
        }
    }

    /// Asks the server to stop (connections close within a few tens of ms).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Release);
    }

    /// Whether [`stop`](Self::stop) was asked for.
    pub fn stopped(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// A new client's number, if fewer than [`MAX_CLIENTS`] are connected;
    /// give it back with [`leave`](Self::leave).
    pub(super) fn join(&self) -> Option<u64> {
        self.clients
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < MAX_CLIENTS).then_some(n + 1)
            })
            .ok()?;
        Some(self.next_client.fetch_add(1, Ordering::AcqRel))
    }

    /// `client` is gone: it lets go of what it held.
    pub(super) fn leave(&self, client: u64) {
        self.hand.release(client);
        self.clients.fetch_sub(1, Ordering::AcqRel);
    }

    /// How many clients are connected.
    pub fn clients(&self) -> usize {
        self.clients.load(Ordering::Acquire)
    }
}
