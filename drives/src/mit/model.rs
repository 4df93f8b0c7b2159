//! Per-model limits: the ranges each MIT-mode field maps onto.
//!
//! The ranges are compiled into the motor's firmware; the controller must
//! use the same ones or every value is misread. CubeMars lists them per
//! model in the MIT-mode chapter of its AK-series driver manual ("range of
//! each parameter" table); the mini-cheetah firmware has them as its
//! `P_MIN .. KD_MAX` constants. An experiment file names its model and may
//! override any range (firmware versions differ).

/// A closed range `[min, max]` of a field, in its unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    /// The value raw 0 means.
    pub min: f32,
    /// The value the largest raw means.
    pub max: f32,
}

impl Range {
    /// `[min, max]`.
    pub const fn new(min: f32, max: f32) -> Self {
        Range { min, max }
    }

    /// `[-limit, limit]`.
    pub const fn symmetric(limit: f32) -> Self {
        Range {
            min: -limit,
            max: limit,
        }
    }

    /// Whether `x` lies inside (ends included).
    pub fn contains(&self, x: f32) -> bool {
        x >= self.min && x <= self.max
    }

    /// Whether the range is usable: finite ends, `min < max`.
    pub fn is_valid(&self) -> bool {
        self.min.is_finite() && self.max.is_finite() && self.min < self.max
    }
}

/// The ranges of the five command fields (the reply uses the first three).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Output position \[rad\] (P_MIN..P_MAX).
    pub position: Range,
    /// Output velocity \[rad/s\] (V_MIN..V_MAX).
    pub velocity: Range,
    /// Output torque \[N m\] (T_MIN..T_MAX), the feed-forward and the reply's.
    pub torque: Range,
    /// Position gain \[N m/rad\] (KP_MIN..KP_MAX).
    pub kp: Range,
    /// Velocity gain \[N m s/rad\] (KD_MIN..KD_MAX).
    pub kd: Range,
}

impl Limits {
    /// The first range that is not usable, by field name.
    pub fn invalid_field(&self) -> Option<&'static str> {
        [
            ("position", self.position),
            ("velocity", self.velocity),
            ("torque", self.torque),
            ("kp", self.kp),
            ("kd", self.kd),
        ]
        .into_iter()
        .find(|(_, r)| !r.is_valid())
        .map(|(name, _)| name)
    }
}

/// A motor model: its name and the ranges its firmware uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    /// The name an experiment file uses (`"AK80-9"`).
    pub name: &'static str,
    /// The MIT-mode ranges.
    pub limits: Limits,
    /// The actuator's internal gear ratio (informative: MIT-mode values are
    /// already at the output).
    pub internal_gear_ratio: f32,
}

/// CubeMars AK80-9 (9:1 planetary, 18 N m peak at the output), MIT mode as
/// the AK-series manual's range table gives it: position +-12.5 rad,
/// velocity +-50 rad/s, torque +-18 N m, kp 0..500, kd 0..5.
pub const AK80_9: Model = Model {
    name: "AK80-9",
    limits: Limits {
        position: Range::symmetric(12.5),
        velocity: Range::symmetric(50.0),
        torque: Range::symmetric(18.0),
        kp: Range::new(0.0, 500.0),
        kd: Range::new(0.0, 5.0),
    },
    internal_gear_ratio: 9.0,
};

/// Every model this crate knows, by name.
pub const MODELS: &[Model] = &[AK80_9];

/// The model of this name (case-insensitive), if known.
pub fn model_by_name(name: &str) -> Option<&'static Model> {
    MODELS.iter().find(|m| m.name.eq_ignore_ascii_case(name))
}
