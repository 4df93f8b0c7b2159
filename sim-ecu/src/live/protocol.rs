//! The person protocol: what the page and the server say to each other over
//! `WS /person` (and `GET /state`).
//!
//! - server to page: the `setup` message once ([`LiveSetup`](super::LiveSetup),
//!   as JSON), then the `state` message ([`StateMessage`]) at [`STREAM_HZ`];
//!   an `error` message ([`error_message`]) answers a message it cannot take;
//!   once the run is over, the `end` message ([`end_message`]): how it ended
//!   and the summary's figures;
//! - page to server: one JSON text message per action ([`PersonMessage`]):
//!   `{"hand_m": [x, y]}`, `{"force_n": [fx, fy]}`, `{"release": true}`,
//!   `{"start": true}` (the person is there: the run may begin),
//!   `{"seen_end": true}` (the page has shown the end: the server may go) or
//!   `{"enabling": true|false}` (the handle's enabling switch held or let go;
//!   repeated while held) or `{"estop": true|false}` (the emergency-stop
//!   button pushed in, or pulled out again), at most [`MAX_MESSAGE_BYTES`] long.

use super::view::{ControlView, PlantView, RunPhase};
use crate::hand::{HandCommand, HandState};
use serde::Serialize;
use srx_driver::messages::{EcuStatusFaultCode, EcuStatusState};

/// How often a connected client gets the state \[Hz\].
pub const STREAM_HZ: f64 = 50.0;
/// Largest WebSocket message (and frame) taken \[bytes\].
pub const MAX_MESSAGE_BYTES: usize = 4096;
/// The farthest from the base a `hand_m` may be \[m\] (per coordinate): the
/// arm reaches well under a metre; a pointer beyond this is a mistake, and is
/// refused in words rather than pulling with nothing.
pub const MAX_HAND_M: f64 = 10.0;

/// One message from the page, checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PersonMessage {
    /// `{"hand_m": [x, y]}`: the hand's point \[m\], which pulls the end
    /// effector as a spring.
    Hand([f64; 2]),
    /// `{"force_n": [fx, fy]}`: a force on the end effector \[N\].
    Force([f64; 2]),
    /// `{"release": true}`: let go.
    Release,
    /// `{"start": true}`: the person is at the page: start the run.
    Start,
    /// `{"seen_end": true}`: the page has shown the run's end.
    SeenEnd,
    /// `{"enabling": true|false}`: the guiding handle's enabling switch held
    /// in its middle position, or let go.
    Enabling(bool),
    /// `{"estop": true|false}`: the emergency-stop button pushed in (the
    /// simulated ECU's hardware E-stop input: it latches Estop and cuts the
    /// torque), or pulled out again (the latch stays until the controller's
    /// acknowledged reset).
    Estop(bool),
}

/// Why a message from the page is refused, in words the sender can act on
/// (the server sends it back in an `error` message).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PersonMessageError {
    /// The text is not JSON (serde_json's reason).
    #[error("not JSON ({0}); send e.g. {{\"hand_m\": [0.3, 0.2]}}")]
    NotJson(String),
    /// JSON, but not an object.
    #[error("a message is a JSON object: {{\"hand_m\": [x, y]}}, {{\"force_n\": [fx, fy]}} or {{\"release\": true}}")]
    NotAnObject,
    /// An object without exactly one key.
    #[error("a message has exactly one key: hand_m, force_n, release, start, seen_end, enabling or estop")]
    NotOneKey,
    /// `hand_m` or `force_n` is not an array of two numbers.
    #[error("{key} is an array of two numbers")]
    NotAPair {
        /// The key.
        key: &'static str,
    },
    /// `hand_m` or `force_n` holds a number that is not finite.
    #[error("{key}: values must be finite")]
    NotFinite {
        /// The key.
        key: &'static str,
    },
    /// `hand_m` is farther than [`MAX_HAND_M`] from the base.
    #[error("hand_m [{0}] is far outside the arm's reach: each coordinate within ±{MAX_HAND_M} m")]
    HandTooFar(String),
    /// `release`, `start` or `seen_end` is anything but `true`.
    #[error("{key} takes true")]
    NotTrue {
        /// The key.
        key: &'static str,
    },
    /// `enabling` is not a boolean.
    #[error("enabling takes true (held) or false (let go)")]
    EnablingNotBool,
    /// `estop` is not a boolean.
    #[error("estop takes true (pressed) or false (released)")]
    EstopNotBool,
    /// A key the protocol does not have.
    #[error("unknown key {0:?}: use hand_m, force_n, release, start, seen_end, enabling or estop")]
    UnknownKey(String),
}

fn finite_pair(key: &'static str, v: &serde_json::Value) -> Result<[f64; 2], PersonMessageError> {
    let a = v
        .as_array()
        .filter(|a| a.len() == 2)
        .ok_or(PersonMessageError::NotAPair { key })?;
    let mut out = [0.0; 2];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64().ok_or(PersonMessageError::NotAPair { key })?;
        if !o.is_finite() {
            return Err(PersonMessageError::NotFinite { key });
        }
    }
    Ok(out)
}

fn only_true(key: &'static str, v: &serde_json::Value, m: PersonMessage) -> Result<PersonMessage, PersonMessageError> {
    match v.as_bool() {
        Some(true) => Ok(m),
        _ => Err(PersonMessageError::NotTrue { key }),
    }
}

/// Parses one text message of the `/person` socket.
pub fn parse_person_message(text: &str) -> Result<PersonMessage, PersonMessageError> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| PersonMessageError::NotJson(e.to_string()))?;
    let obj = v.as_object().ok_or(PersonMessageError::NotAnObject)?;
    let mut keys = obj.iter();
    let (Some((k, v)), None) = (keys.next(), keys.next()) else {
        return Err(PersonMessageError::NotOneKey);
    };
    match k.as_str() {
        "hand_m" => {
            let p = finite_pair("hand_m", v)?;
            if p.iter().any(|c| c.abs() > MAX_HAND_M) {
                return Err(PersonMessageError::HandTooFar(format!("{:e}, {:e}", p[0], p[1])));
            }
            Ok(PersonMessage::Hand(p))
        }
        "force_n" => finite_pair("force_n", v).map(PersonMessage::Force),
        "release" => only_true("release", v, PersonMessage::Release),
        "start" => only_true("start", v, PersonMessage::Start),
        "seen_end" => only_true("seen_end", v, PersonMessage::SeenEnd),
        "enabling" => v
            .as_bool()
            .map(PersonMessage::Enabling)
            .ok_or(PersonMessageError::EnablingNotBool),
        "estop" => v
            .as_bool()
            .map(PersonMessage::Estop)
            .ok_or(PersonMessageError::EstopNotBool),
        _ => Err(PersonMessageError::UnknownKey(k.clone())),
    }
}

/// The `end` message: `{"type": "end", "outcome": ..., "faulted": bool,
/// "summary": {...} or null}`: how the run ended (`"completed"`, or the
/// fault's line) and, once the figures are drawn, the run's summary (as
/// `summary.json` has it; null until then).
pub fn end_message(outcome: &str, faulted: bool, summary: Option<&serde_json::Value>) -> String {
    serde_json::json!({"type": "end", "outcome": outcome, "faulted": faulted, "summary": summary}).to_string()
}

/// The `error` message: `{"type": "error", "message": ...}`.
pub fn error_message(message: &str) -> String {
    serde_json::json!({"type": "error", "message": message}).to_string()
}

fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}
fn finite2(v: [f64; 2]) -> [f64; 2] {
    [finite(v[0]), finite(v[1])]
}

/// The `state` message the page draws from (`"type": "state"`): the plant's
/// and the controller's views, and who holds the arm. Non-finite numbers are
/// sent as 0 (JSON has no NaN).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StateMessage {
    /// Always `"state"`.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// Experiment time \[s\].
    pub t: f64,
    /// Last cycle number seen in a Sync.
    pub cycle: u64,
    /// Joint angles \[rad\].
    pub q: [f64; 2],
    /// Joint rates \[rad/s\].
    pub qd: [f64; 2],
    /// End effector \[m\].
    pub r: [f64; 2],
    /// The spot in image space \[V\].
    pub x_image: [f64; 2],
    /// Whether the camera sees the spot.
    pub x_valid: bool,
    /// Desired position x_d (task space).
    pub x_d: [f64; 2],
    /// Where the law is ([`LiveRegion::name`](super::LiveRegion::name)).
    pub region: &'static str,
    /// The safety state ([`LiveSafety::name`](super::LiveSafety::name)).
    pub safety: &'static str,
    /// Commanded torque \[N m\].
    pub tau: [f64; 2],
    /// The person's force on the end effector \[N\].
    pub f_e: [f64; 2],
    /// x - x_d (task space).
    pub error: [f64; 2],
    /// The hand's point \[m\], while a hand holds the arm.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hand_m: Option<[f64; 2]>,
    /// Who holds the arm, as `client` sees it: `"you"`, `"other"` or `"none"`.
    pub holder: &'static str,
    /// Where the run is ([`RunPhase::name`]): `"waiting"` for the person's
    /// Start, `"running"`, or `"ended"` (the `end` message says how).
    pub phase: &'static str,
    /// Whether the emergency-stop button is pushed in.
    pub estop: bool,
    /// The simulated ECU's state as its EcuStatus names it (`"Ready"`,
    /// `"Enabled"`, `"Estop"`, ...).
    pub ecu: &'static str,
    /// The ECU's fault code as its EcuStatus names it (`"None"`,
    /// `"EmergencyStop"`, ...).
    pub ecu_fault: &'static str,
}

impl StateMessage {
    /// The state as `client` sees it (0: an HTTP request, which holds nothing).
    pub fn new(p: &PlantView, c: &ControlView, hand: &HandState, client: u64) -> StateMessage {
        StateMessage::in_phase(p, c, hand, client, RunPhase::Running)
    }

    /// [`new`](Self::new), in the run's `phase`.
    pub fn in_phase(p: &PlantView, c: &ControlView, hand: &HandState, client: u64, phase: RunPhase) -> StateMessage {
        let holder = if hand.holder == 0 || hand.command == HandCommand::Released {
            "none"
        } else if hand.holder == client {
            "you"
        } else {
            "other"
        };
        let hand_m = match hand.command {
            HandCommand::Hand(h) => Some(h),
            _ => None,
        };
        StateMessage {
            kind: "state",
            t: finite(p.t),
            cycle: p.cycle,
            q: finite2(p.q),
            qd: finite2(p.qd),
            r: finite2(p.r),
            x_image: finite2(p.x_image),
            x_valid: p.x_valid,
            x_d: finite2(c.x_d),
            region: c.region.name(),
            safety: c.safety.name(),
            tau: finite2(c.tau),
            f_e: finite2(p.f_e),
            error: finite2(c.error),
            hand_m,
            holder,
            phase: phase.name(),
            estop: false,
            ecu: EcuStatusState::from_raw(u64::from(p.ecu_state))
                .label()
                .unwrap_or("unknown"),
            ecu_fault: EcuStatusFaultCode::from_raw(u64::from(p.ecu_fault))
                .label()
                .unwrap_or("unknown"),
        }
    }

    /// As JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|_| "{\"type\":\"state\"}".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn person_messages_parse_or_say_what_is_wrong() {
        assert_eq!(
            parse_person_message(r#"{"hand_m": [0.3, -0.2]}"#),
            Ok(PersonMessage::Hand([0.3, -0.2]))
        );
        assert_eq!(
            parse_person_message(r#"{"force_n": [1, 2]}"#),
            Ok(PersonMessage::Force([1.0, 2.0]))
        );
        assert_eq!(parse_person_message(r#"{"release": true}"#), Ok(PersonMessage::Release));
        assert_eq!(parse_person_message(r#"{"start": true}"#), Ok(PersonMessage::Start));
        assert_eq!(
            parse_person_message(r#"{"seen_end": true}"#),
            Ok(PersonMessage::SeenEnd)
        );
        assert_eq!(
            parse_person_message(r#"{"estop": true}"#),
            Ok(PersonMessage::Estop(true))
        );
        assert_eq!(
            parse_person_message(r#"{"estop": false}"#),
            Ok(PersonMessage::Estop(false))
        );
        assert_eq!(
            parse_person_message(r#"{"estop": "now"}"#),
            Err(PersonMessageError::EstopNotBool)
        );
        let far = parse_person_message(r#"{"hand_m": [1e308, 1e308]}"#).expect_err("refused");
        assert!(far.to_string().contains("reach"), "{far}");
        for bad in [
            "",
            "nonsense",
            "[1, 2]",
            r#"{"hand_m": [1]}"#,
            r#"{"hand_m": [1, "a"]}"#,
            r#"{"hand_m": [NaN, 1]}"#,
            r#"{"force_n": [1e999, 1]}"#,
            r#"{"release": false}"#,
            r#"{"start": 1}"#,
            r#"{"seen_end": "yes"}"#,
            r#"{"hand_m": [1e308, 1e308]}"#,
            r#"{"hand_m": [0.1, -11]}"#,
            r#"{"grab": true}"#,
            r#"{"hand_m": [1, 2], "release": true}"#,
            "{}",
        ] {
            let e = parse_person_message(bad).expect_err(bad);
            assert!(!e.to_string().is_empty());
        }
        assert_eq!(
            parse_person_message(r#"{"hand_m": [1, "a"]}"#),
            Err(PersonMessageError::NotAPair { key: "hand_m" })
        );
        assert_eq!(
            parse_person_message(r#"{"grab": true}"#),
            Err(PersonMessageError::UnknownKey("grab".into()))
        );
    }

    #[test]
    fn the_state_message_names_the_holder_as_each_client_sees_it_and_sends_no_nan() {
        let p = PlantView {
            t: f64::NAN,
            q: [1.0, f64::INFINITY],
            ..PlantView::default()
        };
        let hand = HandState {
            command: HandCommand::Hand([0.3, 0.2]),
            holder: 7,
            age_s: 0.0,
        };
        let c = ControlView::default();
        let mine = StateMessage::new(&p, &c, &hand, 7);
        assert_eq!(
            (mine.holder, mine.hand_m, mine.t, mine.q),
            ("you", Some([0.3, 0.2]), 0.0, [1.0, 0.0])
        );
        assert_eq!(StateMessage::new(&p, &c, &hand, 8).holder, "other");
        assert_eq!(StateMessage::new(&p, &c, &hand, 0).holder, "other");
        let json: serde_json::Value = serde_json::from_str(&mine.to_json()).expect("JSON");
        assert_eq!(json["type"], "state");
        assert_eq!(json["region"], "no_view");
        assert_eq!(
            (json["ecu"].as_str(), json["ecu_fault"].as_str()),
            (Some("Init"), Some("None"))
        );
        let latched = PlantView {
            ecu_state: 4,
            ecu_fault: 6,
            ..p
        };
        let m = StateMessage::new(&latched, &c, &hand, 7);
        assert_eq!((m.ecu, m.ecu_fault), ("Estop", "EmergencyStop"));
        let released = HandState {
            command: HandCommand::Released,
            ..hand
        };
        assert_eq!(StateMessage::new(&p, &c, &released, 7).holder, "none");
    }
}
