//! The drive's error word (`ODriveError`, firmware 0.6: one 32-bit word per
//! axis, the Heartbeat's `Axis_Error` and `Get_Error`'s `Active_Errors`) and
//! the result of the last procedure (`ProcedureResult`), by name.

use core::fmt;

/// One `ODriveError` bit: its value and the vendor's name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OdriveError {
    /// The bit.
    pub bit: u32,
    /// The vendor's name (`WATCHDOG_TIMER_EXPIRED`).
    pub name: &'static str,
}

impl OdriveError {
    /// `INITIALIZING`: the drive is starting up.
    pub const INITIALIZING: u32 = 0x0000_0001;
    /// `SYSTEM_LEVEL`: an unexpected system error (firmware, memory).
    pub const SYSTEM_LEVEL: u32 = 0x0000_0002;
    /// `TIMING_ERROR`: the control loop missed its deadline.
    pub const TIMING_ERROR: u32 = 0x0000_0004;
    /// `MISSING_ESTIMATE`: no position or velocity estimate (encoder).
    pub const MISSING_ESTIMATE: u32 = 0x0000_0008;
    /// `BAD_CONFIG`: the configuration is invalid or incomplete.
    pub const BAD_CONFIG: u32 = 0x0000_0010;
    /// `DRV_FAULT`: the gate driver reports a fault.
    pub const DRV_FAULT: u32 = 0x0000_0020;
    /// `MISSING_INPUT`: no set point came for the selected input mode.
    pub const MISSING_INPUT: u32 = 0x0000_0040;
    /// `DC_BUS_OVER_VOLTAGE`.
    pub const DC_BUS_OVER_VOLTAGE: u32 = 0x0000_0100;
    /// `DC_BUS_UNDER_VOLTAGE`.
    pub const DC_BUS_UNDER_VOLTAGE: u32 = 0x0000_0200;
    /// `DC_BUS_OVER_CURRENT`.
    pub const DC_BUS_OVER_CURRENT: u32 = 0x0000_0400;
    /// `DC_BUS_OVER_REGEN_CURRENT`.
    pub const DC_BUS_OVER_REGEN_CURRENT: u32 = 0x0000_0800;
    /// `CURRENT_LIMIT_VIOLATION`: the motor current exceeded its hard limit.
    pub const CURRENT_LIMIT_VIOLATION: u32 = 0x0000_1000;
    /// `MOTOR_OVER_TEMP`.
    pub const MOTOR_OVER_TEMP: u32 = 0x0000_2000;
    /// `INVERTER_OVER_TEMP`.
    pub const INVERTER_OVER_TEMP: u32 = 0x0000_4000;
    /// `VELOCITY_LIMIT_VIOLATION`: the velocity exceeded its hard limit.
    pub const VELOCITY_LIMIT_VIOLATION: u32 = 0x0000_8000;
    /// `POSITION_LIMIT_VIOLATION`.
    pub const POSITION_LIMIT_VIOLATION: u32 = 0x0001_0000;
    /// `WATCHDOG_TIMER_EXPIRED`: no message fed the axis watchdog in time.
    pub const WATCHDOG_TIMER_EXPIRED: u32 = 0x0100_0000;
    /// `ESTOP_REQUESTED`: an Estop message or the estop input.
    pub const ESTOP_REQUESTED: u32 = 0x0200_0000;
    /// `SPINOUT_DETECTED`: mechanical and electrical power disagree.
    pub const SPINOUT_DETECTED: u32 = 0x0400_0000;
    /// `BRAKE_RESISTOR_DISARMED`.
    pub const BRAKE_RESISTOR_DISARMED: u32 = 0x0800_0000;
    /// `THERMISTOR_DISCONNECTED`.
    pub const THERMISTOR_DISCONNECTED: u32 = 0x1000_0000;
    /// `CALIBRATION_ERROR`: a calibration procedure failed (see the procedure result).
    pub const CALIBRATION_ERROR: u32 = 0x4000_0000;

    /// Every bit firmware 0.6 defines, in bit order.
    pub const ALL: [OdriveError; 22] = [
        OdriveError::named(Self::INITIALIZING, "INITIALIZING"),
        OdriveError::named(Self::SYSTEM_LEVEL, "SYSTEM_LEVEL"),
        OdriveError::named(Self::TIMING_ERROR, "TIMING_ERROR"),
        OdriveError::named(Self::MISSING_ESTIMATE, "MISSING_ESTIMATE"),
        OdriveError::named(Self::BAD_CONFIG, "BAD_CONFIG"),
        OdriveError::named(Self::DRV_FAULT, "DRV_FAULT"),
        OdriveError::named(Self::MISSING_INPUT, "MISSING_INPUT"),
        OdriveError::named(Self::DC_BUS_OVER_VOLTAGE, "DC_BUS_OVER_VOLTAGE"),
        OdriveError::named(Self::DC_BUS_UNDER_VOLTAGE, "DC_BUS_UNDER_VOLTAGE"),
        OdriveError::named(Self::DC_BUS_OVER_CURRENT, "DC_BUS_OVER_CURRENT"),
        OdriveError::named(Self::DC_BUS_OVER_REGEN_CURRENT, "DC_BUS_OVER_REGEN_CURRENT"),
        OdriveError::named(Self::CURRENT_LIMIT_VIOLATION, "CURRENT_LIMIT_VIOLATION"),
        OdriveError::named(Self::MOTOR_OVER_TEMP, "MOTOR_OVER_TEMP"),
        OdriveError::named(Self::INVERTER_OVER_TEMP, "INVERTER_OVER_TEMP"),
        OdriveError::named(Self::VELOCITY_LIMIT_VIOLATION, "VELOCITY_LIMIT_VIOLATION"),
        OdriveError::named(Self::POSITION_LIMIT_VIOLATION, "POSITION_LIMIT_VIOLATION"),
        OdriveError::named(Self::WATCHDOG_TIMER_EXPIRED, "WATCHDOG_TIMER_EXPIRED"),
        OdriveError::named(Self::ESTOP_REQUESTED, "ESTOP_REQUESTED"),
        OdriveError::named(Self::SPINOUT_DETECTED, "SPINOUT_DETECTED"),
        OdriveError::named(Self::BRAKE_RESISTOR_DISARMED, "BRAKE_RESISTOR_DISARMED"),
        OdriveError::named(Self::THERMISTOR_DISCONNECTED, "THERMISTOR_DISCONNECTED"),
        OdriveError::named(Self::CALIBRATION_ERROR, "CALIBRATION_ERROR"),
    ];

    const fn named(bit: u32, name: &'static str) -> Self {
        OdriveError { bit, name }
    }

    /// The vendor's name of `bit` (one bit), `None` for a bit 0.6 does not define.
    pub fn name_of(bit: u32) -> Option<&'static str> {
        Self::ALL.iter().find(|e| e.bit == bit).map(|e| e.name)
    }

    /// The bit of a vendor name (case-insensitive).
    pub fn bit_of(name: &str) -> Option<u32> {
        Self::ALL
            .iter()
            .find(|e| e.name.eq_ignore_ascii_case(name))
            .map(|e| e.bit)
    }
}

/// An axis error word (`Axis_Error` of the Heartbeat, `Active_Errors` of
/// `Get_Error`). Displays as its bits' names joined by `|` (`NONE` for 0,
/// `UNKNOWN_0x...` for bits 0.6 does not define).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct AxisError(pub u32);

impl AxisError {
    /// No error.
    pub const NONE: AxisError = AxisError(0);

    /// Whether any bit is set.
    pub fn is_err(self) -> bool {
        self.0 != 0
    }

    /// Whether `bit` is set.
    pub fn has(self, bit: u32) -> bool {
        self.0 & bit != 0
    }

    /// The named bits that are set, in bit order.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        OdriveError::ALL
            .into_iter()
            .filter(move |e| self.0 & e.bit != 0)
            .map(|e| e.name)
    }

    /// The set bits 0.6 does not name.
    pub fn unknown_bits(self) -> u32 {
        OdriveError::ALL.iter().fold(self.0, |rest, e| rest & !e.bit)
    }
}

impl fmt::Display for AxisError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0 == 0 {
            return f.write_str("NONE");
        }
        let mut first = true;
        for n in self.names() {
            if !first {
                f.write_str("|")?;
            }
            f.write_str(n)?;
            first = false;
        }
        let unknown = self.unknown_bits();
        if unknown != 0 {
            if !first {
                f.write_str("|")?;
            }
            write!(f, "UNKNOWN_0x{unknown:08X}")?;
        }
        Ok(())
    }
}

/// The result of the last procedure (calibration, state change), the
/// Heartbeat's byte 5 (firmware 0.6; absent in 0.5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ProcedureResult {
    /// `SUCCESS`.
    Success,
    /// `BUSY`: a procedure is running.
    Busy,
    /// `CANCELLED`.
    Cancelled,
    /// `DISARMED`: the axis was disarmed (see the error word).
    Disarmed,
    /// `NO_RESPONSE`.
    NoResponse,
    /// `POLE_PAIR_CPR_MISMATCH`.
    PolePairCprMismatch,
    /// `PHASE_RESISTANCE_OUT_OF_RANGE`.
    PhaseResistanceOutOfRange,
    /// `PHASE_INDUCTANCE_OUT_OF_RANGE`.
    PhaseInductanceOutOfRange,
    /// `UNBALANCED_PHASES`.
    UnbalancedPhases,
    /// `INVALID_MOTOR_TYPE`.
    InvalidMotorType,
    /// `ILLEGAL_HALL_STATE`.
    IllegalHallState,
    /// `TIMEOUT`.
    Timeout,
    /// `HOMING_WITHOUT_ENDSTOP`.
    HomingWithoutEndstop,
    /// `INVALID_STATE`: the requested state was refused (e.g. closed loop while not calibrated).
    InvalidState,
    /// `NOT_CALIBRATED`.
    NotCalibrated,
    /// `NOT_CONVERGING`.
    NotConverging,
    /// A value 0.6 does not define.
    Other(u8),
}

impl ProcedureResult {
    const NAMES: [&'static str; 16] = [
        "SUCCESS",
        "BUSY",
        "CANCELLED",
        "DISARMED",
        "NO_RESPONSE",
        "POLE_PAIR_CPR_MISMATCH",
        "PHASE_RESISTANCE_OUT_OF_RANGE",
        "PHASE_INDUCTANCE_OUT_OF_RANGE",
        "UNBALANCED_PHASES",
        "INVALID_MOTOR_TYPE",
        "ILLEGAL_HALL_STATE",
        "TIMEOUT",
        "HOMING_WITHOUT_ENDSTOP",
        "INVALID_STATE",
        "NOT_CALIBRATED",
        "NOT_CONVERGING",
    ];

    /// From the wire byte.
    pub fn from_raw(v: u8) -> Self {
        use ProcedureResult::*;
        match v {
            0 => Success,
            1 => Busy,
            2 => Cancelled,
            3 => Disarmed,
            4 => NoResponse,
            5 => PolePairCprMismatch,
            6 => PhaseResistanceOutOfRange,
            7 => PhaseInductanceOutOfRange,
            8 => UnbalancedPhases,
            9 => InvalidMotorType,
            10 => IllegalHallState,
            11 => Timeout,
            12 => HomingWithoutEndstop,
            13 => InvalidState,
            14 => NotCalibrated,
            15 => NotConverging,
            o => Other(o),
        }
    }

    /// The wire byte.
    pub fn to_raw(self) -> u8 {
        use ProcedureResult::*;
        match self {
            Success => 0,
            Busy => 1,
            Cancelled => 2,
            Disarmed => 3,
            NoResponse => 4,
            PolePairCprMismatch => 5,
            PhaseResistanceOutOfRange => 6,
            PhaseInductanceOutOfRange => 7,
            UnbalancedPhases => 8,
            InvalidMotorType => 9,
            IllegalHallState => 10,
            Timeout => 11,
            HomingWithoutEndstop => 12,
            InvalidState => 13,
            NotCalibrated => 14,
            NotConverging => 15,
            Other(o) => o,
        }
    }

    /// The vendor's name (`UNDEFINED` for a value 0.6 does not define).
    pub fn name(self) -> &'static str {
        Self::NAMES.get(self.to_raw() as usize).copied().unwrap_or("UNDEFINED")
    }
}

impl fmt::Display for ProcedureResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
