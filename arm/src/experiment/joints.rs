//! `[arm]`: which joint drives the arm is built from, shared by both
//! processes (the controller talks to the drives, the simulator emulates
//! them).
//!
//! ```toml
//! [arm]
//! joints = "odrive"          # "srx-ecu" (default) | "odrive" | "mit"
//! [[arm.joint]]              # joint 1, then joint 2
//! node_id = 8                # the drive's CAN node id
//! gear_ratio = 9.0           # motor turns per joint turn
//! direction = 1              # +1, or -1 when the motor turns against the joint
//! zero_offset_rad = 0.0      # the joint angle where the motor's position reads 0
//! torque_constant_nm_per_a = 0.083   # only for drives that take a current
//! [arm.odrive]               # the ODrive backend's timing (ArmOdrive)
//! [arm.mit]                  # the MIT-mode backend's (super::mit::ArmMit)
//! ```
//!
//! With `joints = "srx-ecu"` (or no `[arm]`) the arm is the SRX-4CH behind its
//! ECU and `[[arm.joint]]` is not used.

use super::{ConfigError, OtherSection};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `arm.joints`: the joint backend.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum JointsKind {
    /// The SRX-4CH's ECU (protocol 3.0: Sync, TorqueCmd, JointState ...).
    #[default]
    SrxEcu,
    /// Two ODrive drives (S1, Pro, Micro) on CANSimple, firmware 0.6.
    Odrive,
    /// Two MIT-mode motors (CubeMars AK series).
    Mit,
}

impl JointsKind {
    /// Every backend, in the order the error message lists them.
    pub const ALL: [JointsKind; 3] = [JointsKind::SrxEcu, JointsKind::Odrive, JointsKind::Mit];

    /// The name in the file.
    pub fn name(self) -> &'static str {
        match self {
            JointsKind::SrxEcu => "srx-ecu",
            JointsKind::Odrive => "odrive",
            JointsKind::Mit => "mit",
        }
    }
}

impl<'de> Deserialize<'de> for JointsKind {
    /// A name of [`JointsKind::ALL`]; any other is refused naming the key.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        JointsKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "arm.joints = \"{s}\" is no joint backend: expected \"srx-ecu\", \"odrive\" or \"mit\""
            ))
        })
    }
}

/// `[[arm.joint]]`: one joint's drive.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointDrive {
    /// The drive's CAN node id.
    pub node_id: u8,
    /// Motor turns per joint turn (> 0).
    #[serde(default = "one")]
    pub gear_ratio: f64,
    /// +1, or -1 when a positive motor turn is a negative joint turn.
    #[serde(default = "plus")]
    pub direction: i8,
    /// The joint angle at which the motor's position reads zero \[rad\].
    #[serde(default)]
    pub zero_offset_rad: f64,
    /// The motor's torque constant \[N m/A\], for drives that take a current
    /// (MIT mode); an ODrive takes N m and converts with its own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_constant_nm_per_a: Option<f64>,
}

fn one() -> f64 {
    1.0
}
fn plus() -> i8 {
    1
}

/// `[arm.odrive]`: the ODrive backend's timing. The rates are the drive's
/// own settings (`axis0.config.can.*_msg_rate_ms`, set with odrivetool);
/// the controller checks them at start and refuses a drive that does not
/// keep them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmOdrive {
    /// Heartbeat period \[ms\] (`heartbeat_msg_rate_ms`; ODrive's default 100).
    pub heartbeat_ms: u32,
    /// Get_Encoder_Estimates period \[ms\] (`encoder_msg_rate_ms`): the loop's period.
    pub encoder_ms: u32,
    /// Get_Torques period \[ms\] (`torques_msg_rate_ms`): the torque echo; the loop's period.
    pub torques_ms: u32,
    /// The drive's watchdog (`axis0.config.watchdog_timeout`, with
    /// `enable_watchdog = True`) \[s\]: without a message for this long in
    /// closed loop the drive disarms with WATCHDOG_TIMER_EXPIRED.
    pub watchdog_timeout_s: f64,
    /// How long the controller waits for each drive's first Heartbeat \[s\].
    pub answer_timeout_s: f64,
    /// The quick stop's velocity ramp (`controller.config.vel_ramp_rate`)
    /// \[motor turns/s^2\]: the drive ramps its velocity set point to zero at
    /// this rate, then the controller sets it idle.
    pub vel_ramp_rate_turns_s2: f64,
}

impl Default for ArmOdrive {
    fn default() -> Self {
        ArmOdrive {
            heartbeat_ms: 100,
            encoder_ms: 2,
            torques_ms: 2,
            watchdog_timeout_s: 0.1,
            answer_timeout_s: 0.5,
            vel_ramp_rate_turns_s2: 50.0,
        }
    }
}

/// `[arm]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSection {
    /// The joint backend.
    #[serde(default)]
    pub joints: JointsKind,
    /// The joints' drives, joint 1 first (two for `odrive` and `mit`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joint: Vec<JointDrive>,
    /// `[arm.odrive]`.
    #[serde(default)]
    pub odrive: ArmOdrive,
    /// `[arm.mit]`: the MIT-mode backend's (not read by the ODrive backend).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mit: OtherSection,
}

/// Node ids whose 32 CANSimple ids hold an id of `dbc/srx4ch.dbc`: the Sync
/// (0x020) and the force sensor and PSD camera (0x090, 0x0A0) stay on the
/// bus, and the last gasp's ControllerCmd and TorqueCmd (0x010, 0x044) and an
/// ECU's EcuStatus (0x300) would be read by a drive there as its own commands.
pub const NODES_TAKEN_BY_SRX4CH: [u8; 6] = [0, 1, 2, 4, 5, 24];

impl ArmSection {
    /// Check the section: two joints with distinct, free node ids, positive
    /// gears, directions of +-1, finite offsets, positive timing; errors
    /// name the file and the dotted key.
    pub fn validate(&self, file: &Path, rate_hz: f64) -> Result<(), ConfigError> {
        if self.joints == JointsKind::SrxEcu {
            return Ok(());
        }
        let bad = |key: String, why: String| Err(ConfigError::invalid(file, &key, &why));
        if self.joint.len() != 2 {
            return bad(
                "arm.joint".into(),
                format!(
                    "has {} entries: joints = \"{}\" needs two [[arm.joint]] (joint 1, then joint 2)",
                    self.joint.len(),
                    self.joints.name()
                ),
            );
        }
        for (i, j) in self.joint.iter().enumerate() {
            let key = |k: &str| format!("arm.joint[{}].{k}", i + 1);
            if self.joints == JointsKind::Odrive {
                if j.node_id > 63 {
                    return bad(
                        key("node_id"),
                        format!("= {}: CANSimple node ids are 0..=63", j.node_id),
                    );
                }
                if NODES_TAKEN_BY_SRX4CH.contains(&j.node_id) {
                    return bad(
                        key("node_id"),
                        format!(
                            "= {}: its ids 0x{:03X}..=0x{:03X} hold an SRX-4CH message (Sync, force sensor, PSD camera, ControllerCmd, TorqueCmd or EcuStatus); nodes {:?} are taken",
                            j.node_id,
                            u32::from(j.node_id) << 5,
                            (u32::from(j.node_id) << 5) | 0x1F,
                            NODES_TAKEN_BY_SRX4CH
                        ),
                    );
                }
            }
            if !(j.gear_ratio.is_finite() && j.gear_ratio > 0.0) {
                return bad(
                    key("gear_ratio"),
                    format!("= {}: must be a positive number", j.gear_ratio),
                );
            }
            if j.direction != 1 && j.direction != -1 {
                return bad(key("direction"), format!("= {}: must be 1 or -1", j.direction));
            }
            if !j.zero_offset_rad.is_finite() {
                return bad(key("zero_offset_rad"), "must be finite".into());
            }
            if let Some(k) = j.torque_constant_nm_per_a {
                if !(k.is_finite() && k > 0.0) {
                    return bad(key("torque_constant_nm_per_a"), format!("= {k}: must be positive"));
                }
            }
        }
        if self.joint[0].node_id == self.joint[1].node_id {
            return bad(
                "arm.joint[2].node_id".into(),
                format!("= {}: the same node id as joint 1", self.joint[1].node_id),
            );
        }
        if self.joints == JointsKind::Mit {
            self.mit(file)?;
        }
        if self.joints == JointsKind::Odrive {
            let o = &self.odrive;
            let period_ms = 1000.0 / rate_hz;
            for (k, v) in [("encoder_ms", o.encoder_ms), ("torques_ms", o.torques_ms)] {
                if v == 0 || f64::from(v) > period_ms + 1e-9 {
                    return bad(
                        format!("arm.odrive.{k}"),
                        format!("= {v}: must be 1 ms or more and at most the loop's period ({period_ms} ms)"),
                    );
                }
            }
            if o.heartbeat_ms == 0 || o.heartbeat_ms > 200 {
                return bad(
                    "arm.odrive.heartbeat_ms".into(),
                    format!(
                        "= {}: must be 1..=200 ms (the controller's status timeout is 0.5 s)",
                        o.heartbeat_ms
                    ),
                );
            }
            for (k, v, lo, hi) in [
                ("watchdog_timeout_s", o.watchdog_timeout_s, 2.0 / rate_hz, 1.0),
                ("answer_timeout_s", o.answer_timeout_s, 0.001, 10.0),
                ("vel_ramp_rate_turns_s2", o.vel_ramp_rate_turns_s2, 1e-3, 1e6),
            ] {
                if !(v.is_finite() && v >= lo && v <= hi) {
                    return bad(
                        format!("arm.odrive.{k}"),
                        format!("= {v}: must be between {lo} and {hi}"),
                    );
                }
            }
        }
        Ok(())
    }
}
