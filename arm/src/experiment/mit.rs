//! `[arm.mit]`: the MIT-mode backend's settings, shared by the controller
//! (which drives the motors) and the simulator (which emulates them).
//!
//! ```toml
//! [arm.mit]
//! model = "AK80-9"             # the motors' model: its firmware's ranges (srx_drives::mit::MODELS)
//! master_id = 0                # the CAN id the motors reply on (CubeMars' tool sets it)
//! quick_stop_kd = 2.0          # the quick stop's damping at the motor [N m s/rad]
//! quick_stop_s = 1.0           # how long it brakes before exit motor mode [s]
//! answer_timeout_s = 0.05      # a motor silent this long after a frame is lost [s]
//! torque_max_nm = 18.0         # optional: override the model's T_MAX (other firmware)
//! ```
//!
//! The ranges must be the ones the motors' firmware was built with; an
//! override is for a firmware whose table differs from the model's default.

use super::ConfigError;
use super::joints::ArmSection;
use serde::{Deserialize, Serialize};
use srx_drives::mit::{Limits, Range, model_by_name};
use std::path::Path;

/// `[arm.mit]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmMit {
    /// The motors' model (both joints): `"AK80-9"`.
    pub model: String,
    /// The CAN id the replies come on.
    pub master_id: u16,
    /// The quick stop's damping gain at the motor \[N m s/rad\] (kd > 0,
    /// kp = 0, zero torque), within the model's KD range.
    pub quick_stop_kd: f64,
    /// How long the quick stop brakes before exit motor mode \[s\] (sooner
    /// when the arm is at rest).
    pub quick_stop_s: f64,
    /// A motor that has not answered a frame for this long is lost \[s\].
    pub answer_timeout_s: f64,
    /// Overrides of the model's T_MAX (symmetric) \[N m\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_max_nm: Option<f64>,
    /// Overrides of the model's V_MAX (symmetric) \[rad/s\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity_max_rad_s: Option<f64>,
    /// Overrides of the model's P_MAX (symmetric) \[rad\].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_max_rad: Option<f64>,
}

impl Default for ArmMit {
    fn default() -> Self {
        ArmMit {
            model: "AK80-9".into(),
            master_id: 0,
            quick_stop_kd: 2.0,
            quick_stop_s: 1.0,
            answer_timeout_s: 0.05,
            torque_max_nm: None,
            velocity_max_rad_s: None,
            position_max_rad: None,
        }
    }
}

impl ArmMit {
    /// The MIT-mode ranges: the model's, with the overrides. `None` for an
    /// unknown model (refused by [`ArmSection::mit`]).
    pub fn limits(&self) -> Option<Limits> {
        let mut l = model_by_name(&self.model)?.limits;
        if let Some(t) = self.torque_max_nm {
            l.torque = Range::symmetric(t as f32);
        }
        if let Some(v) = self.velocity_max_rad_s {
            l.velocity = Range::symmetric(v as f32);
        }
        if let Some(p) = self.position_max_rad {
            l.position = Range::symmetric(p as f32);
        }
        Some(l)
    }
}

/// Standard ids of `dbc/srx4ch.dbc` that stay on a bus of MIT-mode motors
/// (ControllerCmd, Sync, TorqueCmd of the last gasp), below the motor ids'
/// limit: no motor may sit there.
pub const MIT_IDS_TAKEN_BY_SRX4CH: [u16; 3] = [0x010, 0x020, 0x044];

impl ArmSection {
    /// `[arm.mit]`, typed and checked (defaults where absent): a known
    /// model, motor ids 1..=127 (CubeMars' tool) apart from the master id
    /// and the SRX-4CH ids, a kd within the model's range, positive times.
    pub fn mit(&self, file: &Path) -> Result<ArmMit, ConfigError> {
        let bad = |key: &str, why: String| Err(ConfigError::invalid(file, key, &why));
        let m: ArmMit = match &self.mit {
            None => ArmMit::default(),
            Some(t) => toml::Value::Table(t.clone())
                .try_into()
                .map_err(|e| ConfigError::invalid(file, "arm.mit", &e.to_string()))?,
        };
        let Some(limits) = m.limits() else {
            let known: Vec<_> = srx_drives::mit::MODELS.iter().map(|m| m.name).collect();
            return bad(
                "arm.mit.model",
                format!("= \"{}\": not a known model ({known:?})", m.model),
            );
        };
        if let Some(f) = limits.invalid_field() {
            return bad("arm.mit", format!("the {f} range override must be a positive number"));
        }
        if m.master_id > 0x7FF {
            return bad(
                "arm.mit.master_id",
                format!("= {}: an 11-bit CAN id is at most 2047", m.master_id),
            );
        }
        let kd = limits.kd;
        if !(m.quick_stop_kd.is_finite() && m.quick_stop_kd > 0.0 && m.quick_stop_kd <= f64::from(kd.max)) {
            return bad(
                "arm.mit.quick_stop_kd",
                format!(
                    "= {}: must be > 0 and at most the model's KD_MAX {}",
                    m.quick_stop_kd, kd.max
                ),
            );
        }
        for (k, v) in [
            ("quick_stop_s", m.quick_stop_s),
            ("answer_timeout_s", m.answer_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                return bad(&format!("arm.mit.{k}"), format!("= {v}: must be between 0 and 10 s"));
            }
        }
        for (i, j) in self.joint.iter().enumerate() {
            let key = format!("arm.joint[{}].node_id", i + 1);
            let id = u16::from(j.node_id);
            if !(1..=127).contains(&id) {
                return bad(&key, format!("= {id}: CubeMars motor ids are 1..=127"));
            }
            if id == m.master_id {
                return bad(
                    &key,
                    format!("= {id}: the master id the replies come on (arm.mit.master_id)"),
                );
            }
            if MIT_IDS_TAKEN_BY_SRX4CH.contains(&id) {
                return bad(
                    &key,
                    format!("= {id}: an SRX-4CH id (ControllerCmd 16, Sync 32, TorqueCmd 68) that stays on the bus"),
                );
            }
        }
        Ok(m)
    }
}
