//! The person in the browser: a small HTTP and WebSocket server that shows the
//! simulated arm live and lets a real person take hold of it.
//!
//! - `GET /` the page (`sim-ecu/assets/person.html`, built into the binary: no
//!   CDN, nothing fetched at run time);
//! - `GET /setup` the run's geometry as JSON ([`LiveSetup`]);
//! - `GET /state` the latest state as JSON ([`StateMessage`]);
//! - `WS /person` sends the setup once, then the state at [`STREAM_HZ`], and
//!   takes JSON text messages `{"hand_m": [x, y]}`, `{"force_n": [fx, fy]}`,
//!   `{"release": true}` into the [`HandInput`](crate::hand::HandInput) the
//!   physics reads, `{"estop": true|false}` into the simulated ECU's E-stop
//!   input ([`EstopButton`](crate::EstopButton)), and `{"start": true}`, `{"seen_end": true}` for the run's
//!   phase ([`RunPhase`]: a run that waits for its person starts on the
//!   page's Start; once it is over the page gets the `end` message). A bad
//!   message gets `{"type": "error", "message": ...}` and changes nothing.
//!
//! One module per concern:
//! - [`view`]: the live state, the plant's side ([`PlantView`]) and the
//!   controller's ([`ControlView`]), in lock-free [`SeqCell`]s;
//! - [`setup`](mod@setup): what the page draws that does not change in a run
//!   ([`LiveSetup`]), with the law's part as the controller reads it, and the
//!   simulated ECU's estimate of the law's region;
//! - [`hub`]: [`LiveHub`], what the physics, the control loop and the server share;
//! - [`protocol`]: the messages of the page and the server ([`PersonMessage`],
//!   [`StateMessage`]) and their parsing;
//! - [`server`]: [`LiveServer`], the HTTP and WebSocket serving (axum, on a
//!   thread and a tokio runtime of its own).
//!
//! What the server shares with the physics and with the control loop is
//! lock-free ([`LiveHub`]'s sequence-locked cells, the hand's atomics), so a
//! slow or hostile client can never delay a physics step or a control cycle:
//! the live views are sinks. Binding to anything but loopback is the
//! caller's explicit choice.

pub mod hub;
pub mod protocol;
pub mod server;
pub mod setup;
pub mod view;

pub use hub::{EVICT_NEVER_ANSWERED, EVICT_SILENT, LiveHub, MAX_CLIENTS};
pub use protocol::{
    MAX_HAND_M, MAX_MESSAGE_BYTES, PersonMessage, PersonMessageError, STREAM_HZ, StateMessage, end_message,
    parse_person_message,
};
pub use server::{LiveError, LiveServer, PAGE_HTML, PING_EVERY, SILENT_DROP};
pub use setup::{LiveCamera, LiveSetup, RegionShape};
pub use view::{ControlView, LiveRegion, LiveSafety, PlantView, RunPhase, SeqCell};

/// How long a run's page server stays up after the run, for a page to show
/// its end ([`LiveHub::await_end_seen`]).
pub const END_SHOWN_MAX: std::time::Duration = std::time::Duration::from_secs(10);

use crate::config::SimConfig;
use std::net::SocketAddr;
use std::sync::Arc;

/// Who guides the arm, as both processes' command lines take it
/// (`--person model|browser --http ADDR`): flatten it into a clap parser
/// (feature `cli`).
#[derive(Clone, Copy, Debug)]
#[cfg_attr(feature = "cli", derive(clap::Args))]
pub struct PersonArgs {
    /// Who guides the arm: the experiment's model person, or a real one in a
    /// browser (open the --http address). A person moves in wall time: use a
    /// realtime or paced clock.
    #[cfg_attr(feature = "cli", arg(long, value_enum, default_value_t = PersonChoice::Model))]
    pub person: PersonChoice,
    /// Where the browser person's page is served (loopback unless you say otherwise).
    #[cfg_attr(feature = "cli", arg(long, default_value = "127.0.0.1:8080"))]
    pub http: SocketAddr,
    /// With --person browser: start the experiment at once, without waiting
    /// for a page's Start (for scripts that play the person).
    #[cfg_attr(feature = "cli", arg(long))]
    pub start_now: bool,
}

impl PersonArgs {
    /// The page's address when the person is in the browser.
    pub fn browser(&self) -> Option<SocketAddr> {
        (self.person == PersonChoice::Browser).then_some(self.http)
    }
}

/// `--person`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum PersonChoice {
    /// The experiment file's `[person]` model.
    Model,
    /// A real person, from the page at --http.
    Browser,
}

/// Puts a real person in `ecu`'s world: a [`LiveHub`] for `cfg`'s run, the
/// hub's hand in place of the model person (with `[person]`'s stiffness,
/// damping and force limit), the page's E-stop wired to the ECU's hardware
/// E-stop input, and the page's server on `addr`. Publish the
/// plant to the hub with [`crate::run_with_live`]. Keep the server for the
/// run: dropping it stops the page.
pub fn browser_person(
    ecu: &mut crate::SimEcu,
    cfg: &SimConfig,
    addr: SocketAddr,
) -> Result<(Arc<LiveHub>, LiveServer), LiveError> {
    let hub = LiveHub::new(LiveSetup::from_config(cfg));
    let p = &cfg.person;
    ecu.set_estop_button(hub.estop().clone());
    ecu.world_mut().set_remote_hand(crate::hand::RemoteHand::new(
        hub.hand().clone(),
        p.stiffness_n_per_m,
        p.damping_ns_per_m,
        p.force_max_n,
    ));
    let server = LiveServer::start(addr, hub.clone())?;
    Ok((hub, server))
}
