//! Every number a real arm sets, in one struct, checked when the ECU is made.
//!
//! [`EcuConfig`] holds the limits, periods and braking gains;
//! [`EcuConfig::check`] refuses a value the state machine cannot work with
//! and names the field ([`ConfigError`]). [`crate::Ecu::new`] checks, so an
//! [`Ecu`](crate::Ecu) never runs with a bad configuration.

/// What the ECU does with the torque when it must stop while Enabled (the
/// watchdog, a QuickStop or an EmergencyStop command).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopMode {
    /// SS1: brake along the path on the ECU's own encoders, then torque off.
    Quick,
    /// Torque off at once (STO): the arm coasts on friction. For before/after
    /// measurements only (the behaviour of protocol 1.0).
    Coast,
}

/// When the EcuStatus that a command's state change causes goes out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StatusOnChange {
    /// At once, in answer to the command (a firmware, a realtime simulator).
    Immediate,
    /// With the next Sync, before its samples: a lockstep simulator, whose
    /// controller waits for the samples, so the status's stamp cannot race
    /// that Sync and a run's bus log is the same on every run.
    WithNextSync,
}

/// The ECU's numbers. Times are in nanoseconds of the ECU's own clock (the
/// `now` passed to [`crate::Ecu::tick`] and [`crate::Ecu::on_frame`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EcuConfig {
    /// The control period T \[ns\]: the watchdog counts in it. > 0.
    pub period_ns: u64,
    /// Periods without a valid TorqueCmd, while Enabled, before the watchdog
    /// fires (a stop, then Fault CommandTimeout). >= 1.
    pub watchdog_periods: u32,
    /// A TorqueCmd with |tau_i| above this is rejected (RejectedLimit)
    /// \[N m\]. Finite, > 0.
    pub command_limit_nm: [f64; 2],
    /// The amplifiers' saturation per joint \[N m\]: the applied torque (and
    /// its echo) is clamped to +/- this. Finite, > 0.
    pub torque_max_nm: [f64; 2],
    /// The fastest the applied torque may change while Enabled \[N m/s\]: a
    /// command further away is approached at this rate. > 0; infinity for
    /// no slew limit.
    pub slew_nm_per_s: [f64; 2],
    /// How the ECU stops.
    pub stop: StopMode,
    /// Quick stop: deceleration of the velocity reference \[rad/s^2\]:
    /// T_stop = max_i |qd0_i| / this. Finite, > 0.
    pub stop_decel_rad_s2: f64,
    /// Quick stop: velocity gain per joint of tau = kv (qd_ref - qd)
    /// \[N m s/rad\]. Finite, >= 0.
    pub stop_kv_nms_per_rad: [f64; 2],
    /// Quick stop: the longest it brakes before torque off \[ns\]. > 0.
    pub stop_max_ns: u64,
    /// The arm is at rest when every |qd_i| from the encoders is below this
    /// \[rad/s\]. Finite, > 0.
    pub rest_qd_rad_s: f64,
    /// Period of the cyclic EcuStatus \[ns\]. > 0.
    pub status_period_ns: u64,
    /// When a command's state change is reported.
    pub status_on_change: StatusOnChange,
    /// The joint range per joint \[rad\]: an encoder position outside
    /// `joint_min_rad..=joint_max_rad` while Enabled is a quick stop, Fault
    /// JointLimit; Enable is refused outside it. Not NaN, min < max
    /// (infinite for no limit).
    pub joint_min_rad: [f64; 2],
    /// The upper end of the joint range \[rad\] (`joint_min_rad`).
    pub joint_max_rad: [f64; 2],
    /// The fastest a joint can plausibly turn \[rad/s\]: an encoder velocity
    /// beyond it (or a non-finite reading, or a reading the shell marks
    /// missing) while Enabled or braking is a SensorFault. Finite, > 0.
    pub encoder_speed_max_rad_s: f64,
    /// E2E tolerance: while Enabled, more than this many command frames
    /// (TorqueCmd, ControllerCmd) refused for their CRC, length or counter
    /// within `e2e_window_ns` are a quick stop, Fault E2eError. 0..=15.
    pub e2e_errors_max: u32,
    /// The window of `e2e_errors_max` \[ns\]. > 0.
    pub e2e_window_ns: u64,
}

/// The most command E2E errors [`EcuConfig::e2e_errors_max`] may tolerate
/// (the ECU keeps the times of the last `e2e_errors_max + 1`).
pub const E2E_ERRORS_MAX: u32 = 15;

impl Default for EcuConfig {
    /// The SRX-4CH's numbers as the shipped experiments set them (1 ms
    /// period, 3-period watchdog, the simulator's default plant).
    fn default() -> Self {
        EcuConfig {
            period_ns: 1_000_000,
            watchdog_periods: 3,
            command_limit_nm: [100.0, 50.0],
            torque_max_nm: [60.0, 30.0],
            slew_nm_per_s: [f64::INFINITY, f64::INFINITY],
            stop: StopMode::Quick,
            stop_decel_rad_s2: 20.0,
            stop_kv_nms_per_rad: [250.0, 40.0],
            stop_max_ns: 500_000_000,
            rest_qd_rad_s: 0.05,
            status_period_ns: 100_000_000,
            status_on_change: StatusOnChange::Immediate,
            joint_min_rad: [-2.6, -2.5],
            joint_max_rad: [2.6, 2.5],
            encoder_speed_max_rad_s: 25.0,
            e2e_errors_max: 5,
            e2e_window_ns: 1_000_000_000,
        }
    }
}

/// A configuration value the ECU cannot work with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    /// A value that must be above zero is zero (or negative).
    #[error("{field} must be > 0")]
    NotPositive {
        /// The field of [`EcuConfig`].
        field: &'static str,
    },
    /// A value that must be a finite number is NaN or infinite.
    #[error("{field} must be a finite number")]
    NotFinite {
        /// The field of [`EcuConfig`].
        field: &'static str,
    },
    /// A value that must not be negative is.
    #[error("{field} must be >= 0")]
    Negative {
        /// The field of [`EcuConfig`].
        field: &'static str,
    },
    /// A value above what the ECU has room for.
    #[error("{field} must be <= {max}")]
    TooLarge {
        /// The field of [`EcuConfig`].
        field: &'static str,
        /// The largest allowed value.
        max: u32,
    },
    /// A range whose lower end is not below its upper end (or NaN).
    #[error("{field}: the minimum must be below the maximum")]
    EmptyRange {
        /// The field of [`EcuConfig`].
        field: &'static str,
    },
}

impl ConfigError {
    /// The field of [`EcuConfig`] the error names.
    pub fn field(&self) -> &'static str {
        match self {
            ConfigError::NotPositive { field }
            | ConfigError::NotFinite { field }
            | ConfigError::Negative { field }
            | ConfigError::TooLarge { field, .. }
            | ConfigError::EmptyRange { field } => field,
        }
    }
}

fn finite_positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if !v.is_finite() {
        return Err(ConfigError::NotFinite { field });
    }
    if v <= 0.0 {
        return Err(ConfigError::NotPositive { field });
    }
    Ok(())
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    // NaN is neither > 0 nor finite: call it not finite.
    if v.is_nan() {
        return Err(ConfigError::NotFinite { field });
    }
    if v <= 0.0 {
        return Err(ConfigError::NotPositive { field });
    }
    Ok(())
}

fn finite_non_negative(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if !v.is_finite() {
        return Err(ConfigError::NotFinite { field });
    }
    if v < 0.0 {
        return Err(ConfigError::Negative { field });
    }
    Ok(())
}

fn nonzero(field: &'static str, v: u64) -> Result<(), ConfigError> {
    if v == 0 {
        return Err(ConfigError::NotPositive { field });
    }
    Ok(())
}

impl EcuConfig {
    /// Check every field; the first bad one is named.
    pub fn check(&self) -> Result<(), ConfigError> {
        nonzero("period_ns", self.period_ns)?;
        nonzero("watchdog_periods", u64::from(self.watchdog_periods))?;
        for v in self.command_limit_nm {
            finite_positive("command_limit_nm", v)?;
        }
        for v in self.torque_max_nm {
            finite_positive("torque_max_nm", v)?;
        }
        for v in self.slew_nm_per_s {
            positive("slew_nm_per_s", v)?;
        }
        finite_positive("stop_decel_rad_s2", self.stop_decel_rad_s2)?;
        for v in self.stop_kv_nms_per_rad {
            finite_non_negative("stop_kv_nms_per_rad", v)?;
        }
        nonzero("stop_max_ns", self.stop_max_ns)?;
        finite_positive("rest_qd_rad_s", self.rest_qd_rad_s)?;
        nonzero("status_period_ns", self.status_period_ns)?;
        for (lo, hi) in self.joint_min_rad.iter().zip(self.joint_max_rad) {
            // NaN at either end is no range either.
            if lo.partial_cmp(&hi) != Some(core::cmp::Ordering::Less) {
                return Err(ConfigError::EmptyRange { field: "joint_min_rad" });
            }
        }
        finite_positive("encoder_speed_max_rad_s", self.encoder_speed_max_rad_s)?;
        if self.e2e_errors_max > E2E_ERRORS_MAX {
            return Err(ConfigError::TooLarge {
                field: "e2e_errors_max",
                max: E2E_ERRORS_MAX,
            });
        }
        nonzero("e2e_window_ns", self.e2e_window_ns)?;
        Ok(())
    }

    /// The watchdog's time: `watchdog_periods` periods \[ns\] (saturating).
    pub fn watchdog_ns(&self) -> u64 {
        self.period_ns.saturating_mul(u64::from(self.watchdog_periods))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_accepted() {
        assert_eq!(EcuConfig::default().check(), Ok(()));
    }

    #[test]
    fn each_bad_value_is_refused_by_its_field_name() {
        let d = EcuConfig::default();
        let cases: [(EcuConfig, &str); 16] = [
            (
                EcuConfig {
                    joint_min_rad: [1.0, -1.0],
                    joint_max_rad: [1.0, 1.0],
                    ..d
                },
                "joint_min_rad",
            ),
            (
                EcuConfig {
                    joint_max_rad: [f64::NAN, 1.0],
                    ..d
                },
                "joint_min_rad",
            ),
            (
                EcuConfig {
                    encoder_speed_max_rad_s: 0.0,
                    ..d
                },
                "encoder_speed_max_rad_s",
            ),
            (
                EcuConfig {
                    e2e_errors_max: 16,
                    ..d
                },
                "e2e_errors_max",
            ),
            (EcuConfig { period_ns: 0, ..d }, "period_ns"),
            (
                EcuConfig {
                    watchdog_periods: 0,
                    ..d
                },
                "watchdog_periods",
            ),
            (
                EcuConfig {
                    command_limit_nm: [1.0, 0.0],
                    ..d
                },
                "command_limit_nm",
            ),
            (
                EcuConfig {
                    command_limit_nm: [f64::NAN, 1.0],
                    ..d
                },
                "command_limit_nm",
            ),
            (
                EcuConfig {
                    torque_max_nm: [f64::INFINITY, 1.0],
                    ..d
                },
                "torque_max_nm",
            ),
            (
                EcuConfig {
                    slew_nm_per_s: [-1.0, 1.0],
                    ..d
                },
                "slew_nm_per_s",
            ),
            (
                EcuConfig {
                    stop_decel_rad_s2: 0.0,
                    ..d
                },
                "stop_decel_rad_s2",
            ),
            (
                EcuConfig {
                    stop_kv_nms_per_rad: [1.0, -1.0],
                    ..d
                },
                "stop_kv_nms_per_rad",
            ),
            (EcuConfig { stop_max_ns: 0, ..d }, "stop_max_ns"),
            (
                EcuConfig {
                    rest_qd_rad_s: f64::NAN,
                    ..d
                },
                "rest_qd_rad_s",
            ),
            (
                EcuConfig {
                    status_period_ns: 0,
                    ..d
                },
                "status_period_ns",
            ),
            (
                EcuConfig {
                    slew_nm_per_s: [f64::NAN, 1.0],
                    ..d
                },
                "slew_nm_per_s",
            ),
        ];
        for (cfg, field) in cases {
            assert_eq!(cfg.check().map_err(|e| e.field()), Err(field));
        }
    }
}
