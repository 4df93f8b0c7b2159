//! The JSON records of `/controller/state` and `/controller/stats` and their
//! JSON Schemas.
//!
//! The schemas follow the rules of Foxglove's JSON-schema parser (the
//! decoded CAN messages' layout, [`srx_driver::log::decoded`], does too): an
//! object root with `properties`, one `type` string per field, and an absent
//! value is an absent field, never `null`: a quantity that is not finite
//! (JSON has no NaN) is left out of the message, and a vector with a
//! component that is not finite is left out whole.

use serde::Serialize;

use super::{StateRecord, StatsRecord};

/// Topic of the controller state snapshots.
pub const STATE_TOPIC: &str = "/controller/state";
/// Schema name of [`STATE_TOPIC`].
pub const STATE_SCHEMA_NAME: &str = "srx.ControllerState";
/// Topic of the loop's and the recorder's statistics.
pub const STATS_TOPIC: &str = "/controller/stats";
/// Schema name of [`STATS_TOPIC`].
pub const STATS_SCHEMA_NAME: &str = "srx.ControllerStats";

/// Topic of the security events (authentication on: a command frame this
/// controller did not send, refused by the ECU).
pub const SECURITY_TOPIC: &str = "/controller/security";
/// Schema name of [`SECURITY_TOPIC`].
pub const SECURITY_SCHEMA_NAME: &str = "srx.SecurityEvent";
/// JSON Schema of `/controller/security`.
pub const SECURITY_SCHEMA: &str = r#"{
  "title": "srx.SecurityEvent",
  "description": "With authentication on: a TorqueCmd or ControllerCmd on the bus that this controller did not send (forged, replayed, or from a node without the key); the ECU refuses it and counts it in EcuStatus RejectedAuth",
  "type": "object",
  "properties": {
    "cycle": { "type": "integer", "description": "the controller's cycle when it arrived" },
    "id": { "type": "integer", "description": "CAN id" },
    "message": { "type": "string", "description": "DBC message name" },
    "count": { "type": "integer", "description": "foreign command frames so far in the run, this one included" }
  },
  "required": ["cycle", "id", "message", "count"]
}"#;

/// One security event as JSON.
#[derive(Serialize)]
pub(super) struct SecurityJson {
    cycle: u64,
    id: u32,
    message: &'static str,
    count: u64,
}

impl From<&crate::cycle::SecurityEvent> for SecurityJson {
    fn from(e: &crate::cycle::SecurityEvent) -> Self {
        SecurityJson {
            cycle: e.cycle,
            id: e.id,
            message: match e.id {
                srx_driver::messages::TorqueCmd::ID => srx_driver::messages::TorqueCmd::NAME,
                srx_driver::messages::ControllerCmd::ID => srx_driver::messages::ControllerCmd::NAME,
                _ => "unknown",
            },
            count: e.count,
        }
    }
}

/// JSON Schema of `/controller/state`.
pub const STATE_SCHEMA: &str = r#"{
  "title": "srx.ControllerState",
  "description": "One snapshot of the controller per cycle; a quantity that is not finite is absent",
  "type": "object",
  "properties": {
    "t": { "type": "number", "description": "cycle time [s]" },
    "cycle": { "type": "integer" },
    "q": { "type": "array", "items": { "type": "number" }, "description": "joint angles [rad]" },
    "qd": { "type": "array", "items": { "type": "number" }, "description": "joint velocities [rad/s]" },
    "x": { "type": "array", "items": { "type": "number" }, "description": "task-space position (image [V] or Cartesian [m])" },
    "x_valid": { "type": "boolean", "description": "x measured this cycle" },
    "x_d": { "type": "array", "items": { "type": "number" }, "description": "desired position" },
    "e": { "type": "array", "items": { "type": "number" }, "description": "tracking error x - x_d" },
    "f": { "type": "number", "description": "region function f(x) (4)" },
    "region_error": { "type": "array", "items": { "type": "number" }, "description": "region error (8)/(10)" },
    "s": { "type": "array", "items": { "type": "number" }, "description": "sliding vector (11)" },
    "tau": { "type": "array", "items": { "type": "number" }, "description": "torque [N m]" },
    "theta_hat": { "type": "array", "items": { "type": "number" }, "description": "parameter estimate" },
    "v": { "type": "number", "description": "Lyapunov function V (15)" },
    "force": { "type": "array", "items": { "type": "number" }, "description": "measured force [N]" },
    "region": { "type": "string", "enum": ["human", "robot", "no_view"], "description": "region of the law (no_view: image space, no spot)" },
    "safety": { "type": "string", "enum": ["disabled", "arming", "enabled", "faulted"] }
  },
  "required": ["t", "cycle", "x_valid", "region", "safety"]
}"#;

/// JSON Schema of `/controller/stats`.
pub const STATS_SCHEMA: &str = r#"{
  "title": "srx.ControllerStats",
  "type": "object",
  "properties": {
    "source": { "type": "string", "enum": ["loop", "recorder"] },
    "loop": {
      "type": "object",
      "description": "present when source is loop",
      "properties": {
        "cycles": { "type": "integer" }, "frames_rx": { "type": "integer" }, "frames_tx": { "type": "integer" },
        "late": { "type": "integer" }, "missed": { "type": "integer" }, "e2e_errors": { "type": "integer" },
        "compute_max_ns": { "type": "integer" }, "jitter_max_ns": { "type": "integer" }
      }
    },
    "recorder": {
      "type": "object",
      "description": "present when source is recorder",
      "properties": {
        "frames": { "type": "integer" }, "states": { "type": "integer" }, "decoded": { "type": "integer" },
        "dropped": { "type": "integer" }, "queue_high_water": { "type": "integer" }
      }
    }
  },
  "required": ["source"]
}"#;

/// A finite value, or `None` (written as an absent field).
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// A vector whose components are all finite, or `None` (an absent field).
fn finite_n<const N: usize>(v: [f64; N]) -> Option<[f64; N]> {
    v.iter().all(|c| c.is_finite()).then_some(v)
}

/// The JSON of one `/controller/state` message.
#[derive(Serialize)]
pub(super) struct StateJson {
    t: f64,
    cycle: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    q: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    qd: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    x: Option<[f64; 2]>,
    x_valid: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    x_d: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    e: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    f: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    region_error: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    s: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    tau: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    theta_hat: Option<[f64; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    v: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    force: Option<[f64; 2]>,
    region: &'static str,
    safety: &'static str,
}

impl From<&StateRecord> for StateJson {
    fn from(s: &StateRecord) -> Self {
        StateJson {
            t: s.t.as_secs_f64(),
            cycle: s.cycle,
            q: finite_n(s.q),
            qd: finite_n(s.qd),
            x: finite_n(s.x),
            x_valid: s.x_valid,
            x_d: finite_n(s.x_d),
            e: finite_n([s.x[0] - s.x_d[0], s.x[1] - s.x_d[1]]),
            f: finite(s.f),
            region_error: finite_n(s.region_error),
            s: finite_n(s.s),
            tau: finite_n(s.tau),
            theta_hat: finite_n(s.theta_hat),
            v: finite(s.v),
            force: finite_n(s.force),
            region: s.region.name(),
            safety: s.safety.name(),
        }
    }
}

/// The recorder's own counts in a `/controller/stats` message.
#[derive(Serialize)]
pub(super) struct RecorderStatsJson {
    pub(super) frames: u64,
    pub(super) states: u64,
    pub(super) decoded: u64,
    pub(super) dropped: u64,
    pub(super) queue_high_water: u64,
}

/// The JSON of one `/controller/stats` message: the loop's or the recorder's.
#[derive(Serialize)]
pub(super) struct StatsJson {
    source: &'static str,
    #[serde(rename = "loop", skip_serializing_if = "Option::is_none")]
    loop_stats: Option<StatsRecord>,
    #[serde(skip_serializing_if = "Option::is_none")]
    recorder: Option<RecorderStatsJson>,
}

impl StatsJson {
    /// A message of the loop's counters.
    pub(super) fn from_loop(s: StatsRecord) -> Self {
        StatsJson {
            source: "loop",
            loop_stats: Some(s),
            recorder: None,
        }
    }

    /// A message of the recorder's counts.
    pub(super) fn from_recorder(r: RecorderStatsJson) -> Self {
        StatsJson {
            source: "recorder",
            loop_stats: None,
            recorder: Some(r),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{Region, SafetyState};

    fn schema_enum(schema: &str, field: &str) -> Vec<String> {
        let v: serde_json::Value = serde_json::from_str(schema).expect("schema json");
        v["properties"][field]["enum"]
            .as_array()
            .expect("an enum")
            .iter()
            .map(|s| s.as_str().expect("a string").to_owned())
            .collect()
    }

    #[test]
    fn every_region_and_safety_state_is_in_the_state_schema() {
        let regions = schema_enum(STATE_SCHEMA, "region");
        let names: Vec<_> = [Region::Human, Region::Robot, Region::NoView]
            .map(|r| r.name().to_owned())
            .into();
        assert_eq!(regions, names);
        let states = schema_enum(STATE_SCHEMA, "safety");
        let names: Vec<_> = [
            SafetyState::Disabled,
            SafetyState::Arming,
            SafetyState::Enabled,
            SafetyState::Faulted,
        ]
        .map(|s| s.name().to_owned())
        .into();
        assert_eq!(states, names);
    }

    #[test]
    fn a_quantity_that_is_not_finite_is_an_absent_field() {
        let s = StateRecord {
            f: f64::NAN,
            theta_hat: [1.0, 2.0, f64::INFINITY],
            region: Region::NoView,
            ..StateRecord::default()
        };
        let v = serde_json::to_value(StateJson::from(&s)).expect("json");
        assert!(v.get("f").is_none(), "{v}");
        assert!(v.get("theta_hat").is_none(), "{v}");
        assert_eq!(v["q"], serde_json::json!([0.0, 0.0]));
        assert_eq!(v["region"], "no_view");
    }
}
