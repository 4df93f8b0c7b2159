//! The safety state machine: pure, no I/O, no allocation, `Copy` values in and out.
//!
//! ```text
//!   Disabled --(operator confirmed [request_arm]; the ECU latched in Fault/Estop
//!               with PowerUp or the acknowledged code)--> sends ResetFaults (AckFault)
//!   Disabled --(operator confirmed, ECU Ready with a fresh EcuStatus at rest,
//!               a fresh frame of every sample id, joints inside limits and
//!               below rest_qd, force Ok and below enable_force_max)--> Arming
//!                                                   [controller sends Enable]
//!   Arming   --(ECU reports Enabled; dry run: at once)--> Enabled
//!                                                   [torque ramps in over ramp_s]
//!   any      --(fault)--> Faulted     [zero torque; sends the fault's Reaction:
//!                                      QuickStop, Disable or EmergencyStop]
//!   Faulted  --(explicit reset())--> Disabled
//!   Arming/Enabled --(disable())--> Disabled         [end of run, sends Disable]
//! ```
//!
//! The controller never resets or enables the ECU on its own: without the
//! operator's confirmation ([`Safety::request_arm`]) it only observes, and a
//! latched fault other than PowerUp needs the operator to name it
//! ([`Safety::acknowledge`]).
//!
//! The period loop calls [`Safety::observe`] once per cycle with what reached
//! the bus in that cycle ([`Observation`]), runs the law only to get a torque,
//! then calls [`Safety::limit_torque`] with it and the region the law found,
//! and after sending tells the machine what it commanded ([`Safety::sent`],
//! for the torque echo check). A
//! [`Verdict`] says whether a nonzero torque may go out, scaled by how much
//! (the ramp), and which `ControllerCmd` to send. Torque goes out only in
//! `Enabled` outside dry run; every fault is a typed [`Fault`] whose
//! `Display` says what happened and which id, in one line, and whose
//! [`Fault::reaction`] says how the arm is stopped.
//!
//! ## The collaborative limits (a person at the arm)
//!
//! - **Tip speed in the human region** ([`SafetyLimits::tip_speed_max`]): the
//!   tip speed |J_r(q) qdot| (1) with the controller's link lengths. A
//!   limiter adds a Cartesian damping force -c(v) v_tip at the tip (joint
//!   torque -c(v) J_r^T J_r qdot), with c rising from 0 at 0.8 v_max to
//!   `tip_speed_damping` at v_max (quadratically, so it starts smoothly);
//!   it is passive (qdot^T tau_lim = -c |v_tip|^2 <= 0) and scaled down, never
//!   turned around, where it would push a joint past `torque_max`. Above
//!   v_max + `tip_speed_tolerance` the run stops: [`Fault::TipSpeed`].
//! - **Joint, torque and force limits** inside the arm's end stops, below
//!   the amplifier saturation and the force sensor's range (checked when
//!   the file loads, `config.rs`); a torque **slew limit** bounds the change
//!   of the command per cycle (it never faults: it shapes the command).
//! - **Contact**: a measured force above `contact_force_max` while the law
//!   is in the robot region (where no hand is expected): [`Fault::Contact`].
//! - **Sensor diagnostics**: the age of every value the law uses
//!   ([`Fault::SampleAge`]); missing frames counted in a sliding window, not
//!   only in a row ([`Fault::MissingFrameRate`]); the encoders' positions
//!   against their integrated velocities ([`Fault::EncoderMismatch`]) and a
//!   value that stays frozen while the other signal says the joint moves
//!   ([`Fault::EncoderFrozen`]).

use crate::law::ActiveRegion;
use crate::wire::{Command, EcuState, EcuStatus, ForceStatus, SensorId, fault_code_name};

/// `EcuStatus.FaultCode` PowerUp: the latch of a freshly powered ECU.
pub const FAULT_POWER_UP: u8 = 8;
use std::fmt;

/// The limits the state machine enforces, in periods where time matters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyLimits {
    /// Largest |tau_i| the controller will command \[N m\]; more is a fault.
    pub torque_max: [f64; 2],
    /// Largest change of the command per cycle \[N m\] (the slew limit; the
    /// command is bounded, not faulted).
    pub torque_slew_max: [f64; 2],
    /// Joint lower limits \[rad\].
    pub q_min: [f64; 2],
    /// Joint upper limits \[rad\].
    pub q_max: [f64; 2],
    /// Largest |qdot_i| \[rad/s\].
    pub qd_max: [f64; 2],
    /// Largest |F| from the force sensor \[N\].
    pub force_max: f64,
    /// Largest tip speed in the human region \[m/s\].
    pub tip_speed_max: f64,
    /// How far the tip speed may exceed `tip_speed_max` before the run stops \[m/s\].
    pub tip_speed_tolerance: f64,
    /// The speed limiter's damping at `tip_speed_max` \[N s/m\] (0: no limiter, only the fault).
    pub tip_speed_damping: f64,
    /// The controller's link lengths l1, l2 for the tip speed \[m\].
    pub link_lengths: [f64; 2],
    /// Largest |F| while the law is in the robot region \[N\].
    pub contact_force_max: f64,
    /// A sensor id with no valid frame for this many consecutive periods is a fault.
    pub missing_frame_periods: u32,
    /// The window for counting missing frames per id \[periods\], 1..=128.
    pub missing_window_periods: u32,
    /// More than this many missing frames of one id inside the window is a fault.
    pub missing_max_in_window: u32,
    /// The value of a sensor id that the law uses may be at most this many
    /// periods old (counted in cycle numbers, so skipped periods count).
    pub sample_age_max_periods: u32,
    /// The encoder consistency window \[samples\], 2..=127.
    pub encoder_window_periods: u32,
    /// Largest |(q_k - q_{k-W}) - integral of qdot| over the window \[rad\].
    pub encoder_tolerance: f64,
    /// Largest motion one signal implies while the other stays frozen \[rad\].
    pub encoder_frozen: f64,
    /// The control period T \[s\] (for the integral of qdot).
    pub period_s: f64,
    /// Window for counting E2E errors per id \[periods\], 1..=128.
    pub e2e_window_periods: u32,
    /// More than this many E2E errors of one id inside the window is a fault.
    pub e2e_max_errors: u32,
    /// No EcuStatus for this many periods while arming or enabled is a fault
    /// (the ECU sends it at 10 Hz).
    pub status_timeout_periods: u32,
    /// Waiting for the ECU to report Ready longer than this is a fault.
    pub ready_timeout_periods: u32,
    /// Waiting for the ECU to report Enabled after Enable longer than this is a fault.
    pub enable_timeout_periods: u32,
    /// Enable only while every |qdot_i| is below this \[rad/s\] (the ECU's own
    /// `rest_qd` judgement, EcuStatus AtRest, is required too).
    pub rest_qd: f64,
    /// Enable only while the force sensor says Ok and |F| is below this \[N\]:
    /// nobody pushes or pulls the arm when it is enabled.
    pub enable_force_max: f64,
    /// Enable only on an EcuStatus at most this many periods old.
    pub status_fresh_periods: u32,
    /// After Enabled, the law's torque is scaled by min(1, n / ramp_periods)
    /// in the n-th enabled period (0: no ramp).
    pub ramp_periods: u32,
    /// Torque echo tolerance: |echo - commanded| above `echo_tolerance_nm +
    /// echo_tolerance_rel |commanded|` is a mismatch \[N m\], \[1\].
    pub echo_tolerance_nm: f64,
    /// See [`echo_tolerance_nm`](Self::echo_tolerance_nm).
    pub echo_tolerance_rel: f64,
    /// This many mismatching cycles in a row are `Fault::TorqueEcho`.
    pub echo_mismatch_cycles: u32,
    /// The window for counting commands the ECU rejected as damaged or out
    /// of their cycle (EcuStatus RejectedCrc and RejectedCounter) \[periods\].
    pub rejected_window_periods: u32,
    /// More such rejections than this inside the window is
    /// [`Fault::EcuRejectedRate`]; 0 faults on the first one.
    pub rejected_max_in_window: u32,
}

impl Default for SafetyLimits {
    /// Limits for the default 500 Hz cycle and the SRX-4CH estimates
    /// ([`srx_arm::experiment::ArmLimits::default`]): joint limits 0.1 rad
    /// inside the end stops, torque limits a third of the saturation, the
    /// force limit 80 % of the sensor's range (see `config.rs` for why).
    fn default() -> Self {
        SafetyLimits {
            torque_max: [20.0, 10.0],
            torque_slew_max: [2.0, 1.0],
            q_min: [-2.5, -2.4],
            q_max: [2.5, 2.4],
            qd_max: [6.0, 6.0],
            force_max: 80.0,
            tip_speed_max: 0.25,
            tip_speed_tolerance: 0.02,
            tip_speed_damping: 200.0,
            link_lengths: [0.35, 0.25],
            contact_force_max: 10.0,
            missing_frame_periods: 3,
            missing_window_periods: 100,
            missing_max_in_window: 10,
            sample_age_max_periods: 10,
            encoder_window_periods: 50,
            encoder_tolerance: 0.02,
            encoder_frozen: 0.01,
            period_s: 0.002,
            e2e_window_periods: 100,
            e2e_max_errors: 5,
            status_timeout_periods: 250,
            ready_timeout_periods: 2500,
            enable_timeout_periods: 500,
            rest_qd: 0.05,
            enable_force_max: 5.0,
            status_fresh_periods: 75,
            ramp_periods: 100,
            echo_tolerance_nm: 0.05,
            echo_tolerance_rel: 0.02,
            echo_mismatch_cycles: 3,
            rejected_window_periods: 500,
            rejected_max_in_window: 5,
        }
    }
}

/// The controller's safety state (recorded as is: `record::SafetyState`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum State {
    /// Not driving the arm; waiting for an arm request and a ready ECU.
    #[default]
    Disabled,
    /// Enable sent; waiting for the ECU to report Enabled.
    Arming,
    /// Torque commands are applied.
    Enabled,
    /// A fault happened: torque zero, arm disabled, until [`Safety::reset`].
    Faulted,
}

impl State {
    /// Short name for records.
    pub fn name(self) -> &'static str {
        match self {
            State::Disabled => "disabled",
            State::Arming => "arming",
            State::Enabled => "enabled",
            State::Faulted => "faulted",
        }
    }
}

/// A bus-level problem, as a `Copy` summary of the driver's `BusError`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BusFault {
    /// The CAN controller went bus-off.
    BusOff,
    /// The CAN controller is error-passive.
    ErrorPassive,
    /// The CAN controller restarted after bus-off.
    Restarted,
    /// An error frame with these class bits.
    ErrorFrame {
        /// The error class bits (`CAN_ERR_*` in the error frame's id).
        class: u32,
    },
    /// Transmit buffer full: bus overloaded or nobody acknowledges.
    TxBufferFull,
    /// The bus is closed (memory bus without peers).
    Closed,
    /// The interface went down (ENETDOWN) or disappeared (ENODEV) under the run.
    InterfaceDown,
    /// An operating-system error on send or receive.
    Io,
    /// A frame we built could not be encoded (a bug or a limit above the DBC range).
    Encode,
}

impl BusFault {
    /// Classify a driver bus error.
    pub fn from_error(e: &srx_driver::bus::BusError) -> Self {
        use srx_driver::bus::BusError as E;
        match e {
            E::BusOff { .. } => BusFault::BusOff,
            E::ErrorPassive { .. } => BusFault::ErrorPassive,
            E::Restarted { .. } => BusFault::Restarted,
            E::ErrorFrame { class, .. } => BusFault::ErrorFrame { class: *class },
            E::TxBufferFull { .. } => BusFault::TxBufferFull,
            E::Closed { .. } => BusFault::Closed,
            E::InterfaceDown { .. } | E::NoSuchInterface { .. } => BusFault::InterfaceDown,
            _ => BusFault::Io,
        }
    }
}

/// How the controller stops the arm on a fault ([`Fault::reaction`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reaction {
    /// The ECU's braking can be trusted (its encoders and itself are fine):
    /// ControllerCmd QuickStop, the ECU brakes to rest on its own encoders
    /// (SS1), then torque off, latched in Fault ControllerStop.
    QuickStop,
    /// The encoders or the ECU itself are in doubt, so braking on them is
    /// too: ControllerCmd Disable, torque off at once (STO).
    TorqueOff,
    /// Someone else is on the bus, or the controller is dying: ControllerCmd
    /// EmergencyStop (a quick stop if enabled, then Estop, latched).
    EmergencyStop,
}

impl Reaction {
    /// The ControllerCmd that carries it out.
    pub fn command(self) -> Command {
        match self {
            Reaction::QuickStop => Command::QuickStop,
            Reaction::TorqueOff => Command::Disable,
            Reaction::EmergencyStop => Command::EmergencyStop,
        }
    }
    /// Short name for messages.
    pub fn name(self) -> &'static str {
        match self {
            Reaction::QuickStop => "quick stop",
            Reaction::TorqueOff => "torque off",
            Reaction::EmergencyStop => "emergency stop",
        }
    }
}

/// Why the controller did not enable the arm (yet): the first condition of
/// the enable sequence that is not met.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unmet {
    /// The operator has not confirmed.
    NotConfirmed,
    /// No E2E-valid EcuStatus has arrived.
    NoStatus,
    /// The last EcuStatus is older than `status_fresh_periods`.
    StaleStatus {
        /// Its age \[periods\].
        periods: u32,
    },
    /// The ECU is not Ready.
    EcuState {
        /// The state it reports.
        state: EcuState,
        /// Its fault code.
        code: u8,
    },
    /// The ECU says the arm moves (EcuStatus AtRest = 0).
    EcuNotAtRest,
    /// A sample frame missing this cycle.
    Missing(SensorId),
    /// A joint outside the controller's limits.
    JointOutside {
        /// The joint, 1 or 2.
        joint: u8,
        /// Its angle \[rad\].
        q: f64,
    },
    /// A joint moving.
    JointMoving {
        /// The joint, 1 or 2.
        joint: u8,
        /// Its speed \[rad/s\].
        qd: f64,
        /// `rest_qd` \[rad/s\].
        limit: f64,
    },
    /// The force sensor does not say Ok.
    ForceStatus(ForceStatus),
    /// A force on the end effector: somebody pushes or pulls it.
    Force {
        /// |F| \[N\].
        f: f64,
        /// `enable_force_max` \[N\].
        limit: f64,
    },
}

impl fmt::Display for Unmet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Unmet::NotConfirmed => write!(f, "the operator has not confirmed enabling"),
            Unmet::NoStatus => write!(f, "no valid EcuStatus (0x300) has arrived"),
            Unmet::StaleStatus { periods } => write!(f, "the last valid EcuStatus is {periods} periods old"),
            Unmet::EcuState { state, code } => write!(
                f,
                "the ECU reports {state:?} (fault code {code}, {}), not Ready",
                fault_code_name(code)
            ),
            Unmet::EcuNotAtRest => write!(f, "the ECU reports the arm moving (EcuStatus AtRest = 0)"),
            Unmet::Missing(id) => write!(f, "no valid {id} this cycle"),
            Unmet::JointOutside { joint, q } => {
                write!(f, "joint {joint} at {q:.4} rad is outside controller.safety's limits")
            }
            Unmet::JointMoving { joint, qd, limit } => write!(
                f,
                "joint {joint} moves at {qd:.3} rad/s (enabling needs below {limit} rad/s, controller.safety.rest_qd_rad_s)"
            ),
            Unmet::ForceStatus(st) => write!(f, "the force sensor {} reports {st:?}, not Ok", SensorId::ForceSensor),
            Unmet::Force { f: n, limit } => write!(
                f,
                "a force of {n:.1} N on the end effector (enabling needs below {limit} N, controller.safety.enable_force_max_n): hands off the arm"
            ),
        }
    }
}

/// Why the controller stopped driving the arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fault {
    /// No valid frame of a sensor id for `periods` consecutive periods.
    MissingFrames {
        /// The sensor message that stayed missing.
        id: SensorId,
        /// Consecutive periods without a valid frame of it.
        periods: u32,
        /// The first cycle of those periods.
        since_cycle: u64,
    },
    /// Too many E2E errors of one id inside the window.
    E2eErrors {
        /// The sensor message whose frames failed the E2E check.
        id: SensorId,
        /// Frames that failed (CRC, counter or length) inside the window.
        errors: u32,
        /// Length of the window \[periods\].
        window: u32,
    },
    /// A sensor value that is NaN, infinite or out of its limit.
    BadValue {
        /// The sensor message the value came in.
        id: SensorId,
        /// The DBC name of the signal, e.g. `Qd1`.
        signal: &'static str,
        /// The decoded value, in the signal's unit.
        value: f64,
        /// The largest allowed magnitude, in the signal's unit.
        limit: f64,
    },
    /// A joint outside its limits (`controller.safety.q_min_rad`,
    /// `q_max_rad`). Reaction: QuickStop.
    JointLimit {
        /// The joint, 1 or 2.
        joint: u8,
        /// Its measured angle \[rad\].
        q: f64,
        /// The lower limit \[rad\].
        min: f64,
        /// The upper limit \[rad\].
        max: f64,
    },
    /// The force sensor reports a status other than Ok: Fault, Saturated
    /// (over its range: the reading is the range, not the force) or
    /// NotAvailable (no measurement). Reaction: QuickStop.
    ForceSensorFault {
        /// The status it reports.
        status: ForceStatus,
    },
    /// The measured force |F| is above `controller.safety.force_max_n`.
    /// Reaction: QuickStop.
    ForceLimit {
        /// |F| \[N\].
        force: f64,
        /// The limit \[N\].
        limit: f64,
    },
    /// The tip speed in the human region exceeded
    /// `controller.safety.tip_speed_max_m_s` by more than
    /// `tip_speed_tolerance_m_s`, the speed limiter notwithstanding (a push
    /// harder than it may brake). Reaction: QuickStop.
    TipSpeed {
        /// The tip speed |J_r(q) qdot| \[m/s\].
        speed: f64,
        /// The limit \[m/s\].
        limit: f64,
        /// The tolerance above the limit \[m/s\].
        tolerance: f64,
    },
    /// A force on the tip above `controller.safety.contact_force_max_n`
    /// while the law is in the robot region, where no hand is expected: a
    /// collision, or a person in the robot's way. Reaction: QuickStop.
    Contact {
        /// |F| \[N\].
        force: f64,
        /// The limit \[N\].
        limit: f64,
    },
    /// The value of a sensor id that the law would use is older than
    /// `controller.safety.sample_age_max_s`. Reaction: TorqueOff when `id`
    /// is JointState or JointVelocity (the joint frames), else QuickStop.
    SampleAge {
        /// The sensor message.
        id: SensorId,
        /// How old its latest valid value is \[periods\].
        age_periods: u32,
        /// The largest age allowed \[periods\].
        limit_periods: u32,
        /// The period \[s\] (for the message).
        period_s: f64,
    },
    /// More frames of a sensor id missing inside the window than
    /// `controller.safety.missing_max_in_window` (not necessarily in a row).
    /// Reaction: TorqueOff when `id` is JointState or JointVelocity (the
    /// joint frames), else QuickStop.
    MissingFrameRate {
        /// The sensor message.
        id: SensorId,
        /// Frames missing inside the window.
        missing: u32,
        /// The window \[periods\] (`controller.safety.missing_window_periods`).
        window: u32,
    },
    /// The encoder positions disagree with the integral of the joint
    /// velocities over `controller.safety.encoder_window_s` by more than
    /// `encoder_tolerance_rad`: one of JointState and JointVelocity is wrong.
    /// Reaction: TorqueOff.
    EncoderMismatch {
        /// The joint, 1 or 2.
        joint: u8,
        /// (q_k - q_{k-W}) - the integral of qdot over the window \[rad\].
        residual: f64,
        /// The tolerance \[rad\].
        tolerance: f64,
        /// The window \[periods\].
        window: u32,
    },
    /// A joint signal stays frozen (the same value, frame after valid
    /// frame) while the other one says the joint moved more than
    /// `controller.safety.encoder_frozen_rad`: a position frozen while the
    /// velocity says it moves, or a velocity frozen while the position
    /// moves otherwise. Reaction: TorqueOff.
    EncoderFrozen {
        /// The frozen signal's DBC name: `Q1`, `Q2` (JointState) or `Qd1`, `Qd2` (JointVelocity).
        signal: &'static str,
        /// How long it has been frozen \[periods\].
        periods: u32,
        /// The motion the other signal implies meanwhile \[rad\].
        implied: f64,
        /// The limit \[rad\].
        limit: f64,
    },
    /// The law asked for more torque than allowed (`controller.safety.torque_max_nm`).
    /// Reaction: QuickStop.
    TorqueOverLimit {
        /// The joint, 1 or 2.
        joint: u8,
        /// The torque the law asked for \[N m\].
        tau: f64,
        /// The largest allowed magnitude \[N m\] (`controller.safety.torque_max_nm`).
        limit: f64,
    },
    /// The law produced a NaN or infinite torque.
    TorqueNotFinite {
        /// The joint, 1 or 2.
        joint: u8,
    },
    /// The ECU reports Fault or Estop.
    EcuFault {
        /// The state the ECU reports (Fault or Estop).
        state: EcuState,
        /// The fault code in its EcuStatus (0x300).
        code: u8,
    },
    /// The ECU left Enabled without being told (now in `state`).
    EcuLeftEnabled {
        /// The state the ECU reports instead of Enabled.
        state: EcuState,
    },
    /// No EcuStatus for `periods` periods.
    EcuSilent {
        /// Periods since the last EcuStatus.
        periods: u32,
    },
    /// The conditions for Enable were not met in time after the operator
    /// confirmed (`ready_timeout_s`).
    EcuNotReady {
        /// Periods waited.
        periods: u32,
        /// The state of the last EcuStatus seen; `None` if none came.
        last: Option<EcuState>,
        /// The condition that was not met.
        unmet: Unmet,
    },
    /// Before enabling, the ECU is latched in Fault or Estop with a fault
    /// code the operator has not acknowledged (`--ack-fault NAME`).
    LatchedFault {
        /// Fault or Estop.
        state: EcuState,
        /// The fault code.
        code: u8,
    },
    /// RejectedLimit or RejectedState rose while arming or enabled (the
    /// ECU refused a command on its own terms: the controller and the ECU
    /// disagree), or RejectedCrc / RejectedCounter did with
    /// `rejected_max_in_window` = 0. A rejected command leaves an old
    /// torque applied.
    EcuRejected {
        /// The EcuStatus counter, e.g. `RejectedCrc`.
        counter: &'static str,
        /// Its value before.
        from: u8,
        /// Its value now.
        to: u8,
    },
    /// More commands rejected as damaged or out of their cycle (EcuStatus
    /// RejectedCrc + RejectedCounter) within `rejected_window_periods` than
    /// `rejected_max_in_window`: isolated ones are lost commands (the ECU
    /// keeps the previous torque for that cycle, as for a command that never
    /// arrived), more are a bus or timing problem.
    EcuRejectedRate {
        /// Rejections counted inside the window.
        rejected: u32,
        /// The window \[periods\].
        window: u32,
        /// The limit (`controller.safety.rejected_max_in_window`).
        max: u32,
    },
    /// A rejection counter of the ECU stands at its wire maximum (127)
    /// while arming or enabled: further rejections can no longer be seen.
    EcuCounterSaturated {
        /// The EcuStatus counter, e.g. `RejectedCounter`.
        counter: &'static str,
    },
    /// The torque the ECU applies (JointState.TauEcho1, JointVelocity.TauEcho2) differs from the torque the
    /// controller commanded for `echo_mismatch_cycles` cycles in a row.
    TorqueEcho {
        /// The joint, 1 or 2.
        joint: u8,
        /// The torque commanded for the cycle before \[N m\].
        commanded: f64,
        /// The torque echoed \[N m\].
        echoed: f64,
        /// Cycles in a row that mismatched.
        cycles: u32,
    },
    /// Several EcuStatus frames in a row failed their E2E check (CRC, a
    /// repeated or skipped AliveCounter).
    StatusE2e {
        /// Bad statuses in a row.
        in_row: u32,
    },
    /// The ECU did not report Enabled in time after Enable.
    EcuDidNotEnable {
        /// Periods waited for Enabled after Enable.
        periods: u32,
        /// The state of the last EcuStatus seen; `None` if none came.
        last: Option<EcuState>,
    },
    /// A bus error.
    Bus(BusFault),
    /// A frame only a bus master sends (TorqueCmd, Sync, ControllerCmd)
    /// arrived: a second master or a spoofer is on the bus.
    ForeignMaster {
        /// The CAN id of the frame that arrived.
        id: u32,
    },
    /// The loop ended `cycles` periods in a row after their end (realtime):
    /// it cannot keep up (`controller.cycle.max_consecutive_overruns`).
    Overruns {
        /// Cycles in a row that overran.
        cycles: u32,
    },
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Fault::MissingFrames {
                id,
                periods,
                since_cycle,
            } => write!(
                f,
                "sensor frames missing: no valid {id} for {periods} periods (since cycle {since_cycle}; controller.safety.missing_frame_periods); is the ECU running and answering Sync?"
            ),
            Fault::E2eErrors { id, errors, window } => write!(
                f,
                "E2E errors on {id}: {errors} bad frames (CRC, counter or length) within {window} periods; check the bus and the sender"
            ),
            Fault::BadValue {
                id,
                signal,
                value,
                limit,
            } => {
                write!(
                    f,
                    "value out of range in {id}: {signal} = {value} (limit {limit}{})",
                    if signal.starts_with("Qd") {
                        ", controller.safety.qd_max_rad_s"
                    } else {
                        ""
                    }
                )
            }
            Fault::JointLimit { joint, q, min, max } => {
                write!(
                    f,
                    "joint {joint} at {q:.4} rad is outside its limits [{min}, {max}] rad (controller.safety.q_min_rad, q_max_rad)"
                )
            }
            Fault::ForceSensorFault { status } => write!(
                f,
                "force sensor {} reports Status={status:?}: {}",
                SensorId::ForceSensor,
                match status {
                    ForceStatus::Saturated => "the force is beyond its range, the reading is not the force",
                    ForceStatus::NotAvailable => "no force measurement, so no force or contact limit can be kept",
                    _ => "the sensor reports a fault",
                }
            ),
            Fault::ForceLimit { force, limit } => write!(
                f,
                "force at the tip |F| = {force:.1} N exceeds controller.safety.force_max_n = {limit} N"
            ),
            Fault::TipSpeed {
                speed,
                limit,
                tolerance,
            } => write!(
                f,
                "tip speed {speed:.3} m/s in the human region exceeds controller.safety.tip_speed_max_m_s = {limit} m/s \
                 by more than tip_speed_tolerance_m_s = {tolerance} m/s (pushed harder than the speed limiter brakes)"
            ),
            Fault::Contact { force, limit } => write!(
                f,
                "contact in the robot region: |F| = {force:.1} N at the tip exceeds controller.safety.contact_force_max_n = {limit} N"
            ),
            Fault::SampleAge {
                id,
                age_periods,
                limit_periods,
                period_s,
            } => write!(
                f,
                "sample too old: the latest valid {id} is {:.1} ms old, more than controller.safety.sample_age_max_s = {:.1} ms",
                age_periods as f64 * period_s * 1e3,
                limit_periods as f64 * period_s * 1e3
            ),
            Fault::MissingFrameRate { id, missing, window } => write!(
                f,
                "sensor frames missing: {missing} {id} frames missing within {window} periods \
                 (controller.safety.missing_max_in_window, missing_window_periods); check the bus and the ECU's load"
            ),
            Fault::EncoderMismatch {
                joint,
                residual,
                tolerance,
                window,
            } => write!(
                f,
                "encoder mismatch on joint {joint}: JointState (0x080) moved {residual:+.4} rad more than the integral of \
                 JointVelocity (0x081) over {window} periods, beyond controller.safety.encoder_tolerance_rad = {tolerance} rad"
            ),
            Fault::EncoderFrozen {
                signal,
                periods,
                implied,
                limit,
            } => write!(
                f,
                "frozen encoder value: {signal} ({}) has not changed for {periods} periods while {} implies {implied:+.4} rad of motion, \
                 beyond controller.safety.encoder_frozen_rad = {limit} rad",
                if signal.starts_with("Qd") {
                    SensorId::JointVelocity
                } else {
                    SensorId::JointState
                },
                if signal.starts_with("Qd") {
                    "JointState"
                } else {
                    "the integral of JointVelocity"
                }
            ),
            Fault::TorqueOverLimit { joint, tau, limit } => write!(
                f,
                "commanded torque over limit: tau{joint} = {tau:.3} N m exceeds {limit} N m (controller.safety.torque_max_nm)"
            ),
            Fault::TorqueNotFinite { joint } => {
                write!(f, "the control law produced a non-finite torque for joint {joint}")
            }
            Fault::EcuFault { state, code } => write!(
                f,
                "ECU reports {state:?} with fault code {code} ({}) in EcuStatus (0x300)",
                fault_code_name(code)
            ),
            Fault::EcuLeftEnabled { state } => {
                write!(
                    f,
                    "ECU left Enabled without a command (EcuStatus 0x300 reports {state:?})"
                )
            }
            Fault::EcuSilent { periods } => {
                write!(
                    f,
                    "no EcuStatus (0x300) for {periods} periods: the ECU is silent or its status is lost"
                )
            }
            Fault::EcuNotReady { periods, last, unmet } => write!(
                f,
                "not enabled within {periods} periods of the confirmation: {unmet} (last EcuStatus: {}); is an ECU on this bus, the arm at rest and nobody touching it?",
                state_name(last)
            ),
            Fault::LatchedFault { state, code } => write!(
                f,
                "the ECU is latched in {state:?} with fault code {code} ({name}) from before this run; find its cause, and when the arm is safe acknowledge it: --ack-fault {name}",
                name = fault_code_name(code)
            ),
            Fault::EcuRejected { counter, from, to } => write!(
                f,
                "the ECU rejected commands: EcuStatus {counter} rose from {from} to {to} (a rejected command leaves an old torque applied); check the bus and the controller's timing"
            ),
            Fault::EcuRejectedRate { rejected, window, max } => write!(
                f,
                "the ECU rejected {rejected} commands as damaged or out of their cycle (EcuStatus RejectedCrc + RejectedCounter) within {window} periods, more than controller.safety.rejected_max_in_window = {max}; check the bus (errors, load, a node sending on the controller's ids) and the controller's timing"
            ),
            Fault::EcuCounterSaturated { counter } => write!(
                f,
                "EcuStatus {counter} stands at 127, its largest value: the ECU's further rejections cannot be seen; power-cycle the ECU to reset its counters"
            ),
            Fault::TorqueEcho {
                joint,
                commanded,
                echoed,
                cycles,
            } => write!(
                f,
                "torque echo mismatch on joint {joint}: commanded {commanded:.3} N m, the ECU applies {echoed:.3} N m ({}.TauEcho{joint} (0x{:03X}), {cycles} cycles in a row); the amplifiers do not do what they are told",
                if joint == 1 {
                    SensorId::JointState
                } else {
                    SensorId::JointVelocity
                }
                .name(),
                if joint == 1 {
                    SensorId::JointState
                } else {
                    SensorId::JointVelocity
                }
                .can_id()
            ),
            Fault::StatusE2e { in_row } => write!(
                f,
                "{in_row} EcuStatus (0x300) frames in a row failed their E2E check (CRC or alive counter): the ECU's reports cannot be trusted"
            ),
            Fault::EcuDidNotEnable { periods, last } => write!(
                f,
                "the ECU did not report Enabled within {periods} periods after Enable (last EcuStatus: {})",
                state_name(last)
            ),
            Fault::Bus(b) => match b {
                BusFault::BusOff => write!(f, "bus error: bus-off; check wiring, termination and bitrate"),
                BusFault::ErrorPassive => write!(f, "bus error: error-passive; check wiring, termination and bitrate"),
                BusFault::Restarted => write!(f, "bus error: the CAN controller restarted after bus-off"),
                BusFault::ErrorFrame { class } => write!(f, "bus error: CAN error frame, class 0x{class:08X}"),
                BusFault::TxBufferFull => {
                    write!(
                        f,
                        "bus error: transmit buffer full (bus overloaded or no node acknowledges)"
                    )
                }
                BusFault::Closed => write!(f, "bus error: the bus is closed (no other endpoint)"),
                BusFault::InterfaceDown => write!(
                    f,
                    "bus error: the CAN interface went down or disappeared; bring it up ('ip link set up IFACE') and start a new run"
                ),
                BusFault::Io => write!(
                    f,
                    "bus error: an operating-system error on send or receive (the log line before this one has the details)"
                ),
                BusFault::Encode => write!(f, "a command frame could not be encoded (value outside the DBC range)"),
            },
            Fault::ForeignMaster { id } => write!(
                f,
                "foreign frame 0x{id:03X} ({}) on the bus: another master or a spoofer is sending; this controller's own frames do not loop back",
                match id {
                    crate::wire::TORQUE_CMD_ID => "TorqueCmd",
                    crate::wire::SYNC_ID => "Sync",
                    crate::wire::CONTROLLER_CMD_ID => "ControllerCmd",
                    _ => "?",
                }
            ),
            Fault::Overruns { cycles } => write!(
                f,
                "the loop overran its period {cycles} cycles in a row (controller.cycle.max_consecutive_overruns): \
                 it cannot keep up on this machine; look at the compute times in the statistics, the load, and SCHED_FIFO"
            ),
        }
    }
}

impl Fault {
    /// How the arm is stopped on this fault: [`Reaction::QuickStop`] where
    /// the ECU's braking on its own encoders can be trusted,
    /// [`Reaction::TorqueOff`] where the encoders or the ECU are in doubt
    /// (joint frames missing, bad or out of range, the torque echo, an ECU
    /// internal fault), [`Reaction::EmergencyStop`] for a foreign master.
    pub fn reaction(&self) -> Reaction {
        let joint_frames = |id: SensorId| {
            if matches!(id, SensorId::JointState | SensorId::JointVelocity) {
                Reaction::TorqueOff
            } else {
                Reaction::QuickStop
            }
        };
        match *self {
            Fault::MissingFrames { id, .. }
            | Fault::E2eErrors { id, .. }
            | Fault::BadValue { id, .. }
            | Fault::SampleAge { id, .. }
            | Fault::MissingFrameRate { id, .. } => joint_frames(id),
            Fault::TorqueEcho { .. } | Fault::EncoderMismatch { .. } | Fault::EncoderFrozen { .. } => {
                Reaction::TorqueOff
            }
            // FaultCode 7: the ECU cannot trust itself (it has cut the torque already).
            Fault::EcuFault { code: 7, .. } => Reaction::TorqueOff,
            Fault::ForeignMaster { .. } => Reaction::EmergencyStop,
            Fault::JointLimit { .. }
            | Fault::ForceSensorFault { .. }
            | Fault::ForceLimit { .. }
            | Fault::TipSpeed { .. }
            | Fault::Contact { .. }
            | Fault::TorqueOverLimit { .. }
            | Fault::TorqueNotFinite { .. }
            | Fault::EcuFault { .. }
            | Fault::EcuLeftEnabled { .. }
            | Fault::EcuSilent { .. }
            | Fault::EcuNotReady { .. }
            | Fault::LatchedFault { .. }
            | Fault::EcuDidNotEnable { .. }
            | Fault::EcuRejected { .. }
            | Fault::EcuRejectedRate { .. }
            | Fault::EcuCounterSaturated { .. }
            | Fault::StatusE2e { .. }
            | Fault::Bus(_)
            | Fault::Overruns { .. } => Reaction::QuickStop,
        }
    }
}

fn state_name(s: Option<EcuState>) -> String {
    match s {
        None => "none received".to_string(),
        Some(s) => format!("{s:?}"),
    }
}

/// What reached the bus in one cycle, as the safety layer needs it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Observation {
    /// The cycle number k.
    pub cycle: u64,
    /// A valid frame for this cycle arrived, per sample id (index: [`SensorId::index`]).
    pub fresh: [bool; SensorId::COUNT],
    /// E2E failures this cycle, per sample id.
    pub e2e_errors: [u16; SensorId::COUNT],
    /// The last E2E-valid EcuStatus received in this cycle.
    pub status: Option<EcuStatus>,
    /// An EcuStatus failed its E2E check this cycle, or a valid one said
    /// statuses were lost before it.
    pub status_e2e_error: bool,
    /// q of this cycle's JointState, if fresh.
    pub q: Option<[f64; 2]>,
    /// qdot of this cycle's JointVelocity, if fresh.
    pub qd: Option<[f64; 2]>,
    /// Force and status of this cycle's ForceSensor, if fresh.
    pub force: Option<(ForceStatus, [f64; 2])>,
    /// Image coordinates of this cycle's PsdCamera, if fresh and seen.
    pub psd: Option<[f64; 2]>,
    /// The torque this cycle's echo (JointState.TauEcho1, JointVelocity.TauEcho2) says is applied, if both are fresh.
    pub echo: Option<[f64; 2]>,
    /// The id of a master-only frame somebody else sent.
    pub foreign_master: Option<u32>,
    /// A bus error seen this cycle.
    pub bus_error: Option<BusFault>,
}

/// What the loop must do this cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// The state after this observation.
    pub state: State,
    /// Whether a nonzero, enabled TorqueCmd may go out (Enabled and not dry run).
    pub torque_allowed: bool,
    /// The factor on the law's torque: the ramp after enabling, min(1, n /
    /// ramp_periods) in the n-th enabled period; 1 afterwards.
    pub torque_scale: f64,
    /// A ControllerCmd to send this cycle.
    pub command: Option<Command>,
    /// Its AckFault (the fault code a ResetFaults acknowledges; 0 otherwise).
    pub ack_fault: u8,
    /// Set in the cycle a fault happened.
    pub new_fault: Option<Fault>,
}

/// Samples the encoder check keeps (its window is at most one less).
const ENCODER_RING: usize = 128;

/// Where the speed limiter's damping starts, as a fraction of the limit.
const LIMITER_ONSET: f64 = 0.8;

/// One cycle with both joint frames valid, for the encoder check.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct EncoderSample {
    cycle: u64,
    q: [f64; 2],
    qd: [f64; 2],
    /// The running integral of qdot up to this sample (trapezoid rule) \[rad\].
    integral: [f64; 2],
}

/// Where a signal last changed: its value then and the sample then.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Anchor {
    value: f64,
    at: EncoderSample,
}

/// The encoders' positions against their integrated velocities, over a
/// sliding window and since a signal last changed. Fixed-size: no allocation.
#[derive(Clone, Debug)]
struct EncoderCheck {
    ring: [EncoderSample; ENCODER_RING],
    /// Valid samples in the ring.
    len: usize,
    /// Index of the newest.
    head: usize,
    /// Per joint, where q last changed.
    q_changed: [Anchor; 2],
    /// Per joint, where qdot last changed.
    qd_changed: [Anchor; 2],
}

impl EncoderCheck {
    fn new() -> Self {
        EncoderCheck {
            ring: [EncoderSample::default(); ENCODER_RING],
            len: 0,
            head: 0,
            q_changed: [Anchor::default(); 2],
            qd_changed: [Anchor::default(); 2],
        }
    }

    fn reset(&mut self) {
        self.len = 0;
    }

    /// Take cycle `cycle`'s q and qdot (both valid); a fault when they disagree.
    ///
    /// The integral of qdot uses the trapezoid rule between consecutive
    /// samples, I_k = I_{k-1} + T (k - k') (qdot_k + qdot_{k'}) / 2; a gap
    /// longer than the sample age limit starts the check afresh. Checked:
    /// |(q_k - q_{k-W}) - (I_k - I_{k-W})| <= `encoder_tolerance` over the
    /// last W samples; while q_j has not changed since sample a,
    /// |I_k - I_a| <= `encoder_frozen`; while qdot_j has not changed since a,
    /// |(q_k - q_a) - (I_k - I_a)| <= `encoder_frozen`.
    fn update(&mut self, cycle: u64, q: [f64; 2], qd: [f64; 2], lim: &SafetyLimits) -> Option<Fault> {
        let prev = (self.len > 0).then(|| self.ring[self.head]);
        let max_gap = u64::from(lim.sample_age_max_periods.max(1));
        let integral = match prev {
            Some(p) if cycle > p.cycle && cycle - p.cycle <= max_gap => {
                let dt = (cycle - p.cycle) as f64 * lim.period_s;
                [
                    p.integral[0] + dt * 0.5 * (p.qd[0] + qd[0]),
                    p.integral[1] + dt * 0.5 * (p.qd[1] + qd[1]),
                ]
            }
            _ => {
                self.len = 0;
                [0.0; 2]
            }
        };
        let now = EncoderSample { cycle, q, qd, integral };
        self.head = (self.head + 1) % ENCODER_RING;
        self.ring[self.head] = now;
        self.len = (self.len + 1).min(ENCODER_RING);
        if self.len == 1 {
            for j in 0..2 {
                self.q_changed[j] = Anchor { value: q[j], at: now };
                self.qd_changed[j] = Anchor { value: qd[j], at: now };
            }
            return None;
        }
        let periods = |a: &Anchor| (cycle - a.at.cycle).min(u64::from(u32::MAX)) as u32;
        for j in 0..2 {
            // Bit for bit the same value: the encoder frame did not change.
            let a = self.q_changed[j];
            if q[j].to_bits() != a.value.to_bits() {
                self.q_changed[j] = Anchor { value: q[j], at: now };
            } else {
                let implied = integral[j] - a.at.integral[j];
                if implied.abs() > lim.encoder_frozen {
                    return Some(Fault::EncoderFrozen {
                        signal: ["Q1", "Q2"][j],
                        periods: periods(&a),
                        implied,
                        limit: lim.encoder_frozen,
                    });
                }
            }
            let a = self.qd_changed[j];
            if qd[j].to_bits() != a.value.to_bits() {
                self.qd_changed[j] = Anchor { value: qd[j], at: now };
            } else {
                let unexplained = (q[j] - a.at.q[j]) - (integral[j] - a.at.integral[j]);
                if unexplained.abs() > lim.encoder_frozen {
                    return Some(Fault::EncoderFrozen {
                        signal: ["Qd1", "Qd2"][j],
                        periods: periods(&a),
                        implied: unexplained,
                        limit: lim.encoder_frozen,
                    });
                }
            }
        }
        let w = (lim.encoder_window_periods as usize).clamp(1, ENCODER_RING - 1);
        if self.len > w {
            let old = self.ring[(self.head + ENCODER_RING - w) % ENCODER_RING];
            for j in 0..2 {
                let residual = (q[j] - old.q[j]) - (integral[j] - old.integral[j]);
                if residual.abs() > lim.encoder_tolerance {
                    return Some(Fault::EncoderMismatch {
                        joint: j as u8 + 1,
                        residual,
                        tolerance: lim.encoder_tolerance,
                        window: w as u32,
                    });
                }
            }
        }
        None
    }
}

/// The tip velocity v = J_r(q) qdot (1) and J_r itself, for links `l` \[m\].
fn tip_velocity(l: [f64; 2], q: [f64; 2], qd: [f64; 2]) -> ([f64; 2], [[f64; 2]; 2]) {
    let (s1, c1) = q[0].sin_cos();
    let (s12, c12) = (q[0] + q[1]).sin_cos();
    let j = [
        [-l[0] * s1 - l[1] * s12, -l[1] * s12],
        [l[0] * c1 + l[1] * c12, l[1] * c12],
    ];
    (
        [j[0][0] * qd[0] + j[0][1] * qd[1], j[1][0] * qd[0] + j[1][1] * qd[1]],
        j,
    )
}
/// How often a ResetFaults is repeated while the ECU stays latched \[periods\].
const RESET_RETRY_PERIODS: u32 = 250;
/// This many bad EcuStatus frames in a row are a fault.
const STATUS_E2E_IN_ROW: u32 = 3;

/// How many of the last `window` (1..=128) cycles are set in `hist`, a
/// history with one bit per cycle, the newest in bit 0.
fn count_in_window(hist: u128, window: u32) -> u32 {
    let mask = if window >= 128 {
        u128::MAX
    } else {
        (1u128 << window) - 1
    };
    (hist & mask).count_ones()
}

/// The largest value of an EcuStatus rejection counter (7 bits; the ECU
/// saturates there, so a counter standing at it hides further rejections).
pub const REJECTED_WIRE_MAX: u8 = 127;

/// Buckets of [`RejectWindow`].
const REJECT_BUCKETS: usize = 16;

/// Rejections counted over a sliding window of cycles, in 16 buckets of
/// ceil(window / 16) cycles each, so any rate of EcuStatus frames fits.
/// The window counted is up to one bucket longer than asked (never
/// shorter). Fixed-size: no allocation.
#[derive(Clone, Copy, Debug, Default)]
struct RejectWindow {
    /// Rejections per bucket.
    count: [u32; REJECT_BUCKETS],
    /// The bucket number (cycle / bucket length) each slot holds.
    bucket: [u64; REJECT_BUCKETS],
}

impl RejectWindow {
    fn bucket_len(window: u32) -> u64 {
        u64::from(window).div_ceil(REJECT_BUCKETS as u64).max(1)
    }

    fn add(&mut self, cycle: u64, n: u32, window: u32) {
        let b = cycle / Self::bucket_len(window);
        let slot = (b % REJECT_BUCKETS as u64) as usize;
        if self.bucket[slot] != b || self.count[slot] == 0 {
            self.bucket[slot] = b;
            self.count[slot] = 0;
        }
        self.count[slot] = self.count[slot].saturating_add(n);
    }

    /// Rejections in the window that ends at `cycle`.
    fn count(&self, cycle: u64, window: u32) -> u32 {
        let b = cycle / Self::bucket_len(window);
        (0..REJECT_BUCKETS)
            .filter(|&i| self.count[i] > 0 && self.bucket[i] <= b && b - self.bucket[i] < REJECT_BUCKETS as u64)
            .map(|i| self.count[i])
            .fold(0u32, u32::saturating_add)
    }
}

/// The state machine.
#[derive(Clone, Debug)]
pub struct Safety {
    limits: SafetyLimits,
    dry_run: bool,
    state: State,
    fault: Option<Fault>,
    arm_requested: bool,
    ack_fault: Option<u8>,
    missing: [u32; SensorId::COUNT],
    e2e_hist: [u128; SensorId::COUNT],
    /// Missing frames per id, one bit per cycle while arming or enabled.
    missing_hist: [u128; SensorId::COUNT],
    /// The cycle of the latest valid frame per id.
    last_fresh: [Option<u64>; SensorId::COUNT],
    /// The latest valid q, qdot and force (held across missing frames).
    q: Option<[f64; 2]>,
    qd: Option<[f64; 2]>,
    force: Option<[f64; 2]>,
    encoders: EncoderCheck,
    /// The torque command of the last cycle (zero unless Enabled), for the slew limit.
    last_tau: [f64; 2],
    last_tip_speed: f64,
    last_status: Option<EcuStatus>,
    periods_since_status: u32,
    periods_in_state: u32,
    /// Periods since the last ResetFaults was sent (`None`: none sent).
    since_reset: Option<u32>,
    /// The first unmet enable condition of the last cycle.
    unmet: Unmet,
    /// The rejection counters of the previous valid EcuStatus.
    rejected: Option<[u8; 4]>,
    /// RejectedCrc + RejectedCounter rises while arming or enabled.
    rejected_window: RejectWindow,
    status_bad_in_row: u32,
    /// What the loop commanded last cycle (Enable On torque, or zero).
    commanded: Option<[f64; 2]>,
    echo_mismatch: [u32; 2],
}

impl Safety {
    /// A machine in `Disabled`. In dry run it never allows torque and never
    /// sends a command: it goes to Enabled (observing) as soon as every
    /// sample is fresh and the joints are inside their limits, whatever the
    /// ECU's state, so the law runs and is recorded while the arm stays passive.
    pub fn new(limits: SafetyLimits, dry_run: bool) -> Self {
        Safety {
            limits,
            dry_run,
            state: State::Disabled,
            fault: None,
            arm_requested: false,
            ack_fault: None,
            missing: [0; SensorId::COUNT],
            e2e_hist: [0; SensorId::COUNT],
            missing_hist: [0; SensorId::COUNT],
            last_fresh: [None; SensorId::COUNT],
            q: None,
            qd: None,
            force: None,
            encoders: EncoderCheck::new(),
            last_tau: [0.0; 2],
            last_tip_speed: 0.0,
            last_status: None,
            periods_since_status: 0,
            periods_in_state: 0,
            since_reset: None,
            unmet: Unmet::NotConfirmed,
            rejected: None,
            rejected_window: RejectWindow::default(),
            status_bad_in_row: 0,
            commanded: None,
            echo_mismatch: [0; 2],
        }
    }

    /// The state now.
    pub fn state(&self) -> State {
        self.state
    }
    /// The fault that put the machine into `Faulted`.
    pub fn fault(&self) -> Option<Fault> {
        self.fault
    }
    /// The limits in force.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }
    /// Whether this is a dry run.
    pub fn dry_run(&self) -> bool {
        self.dry_run
    }
    /// The last E2E-valid EcuStatus seen.
    pub fn last_status(&self) -> Option<EcuStatus> {
        self.last_status
    }
    /// The tip speed |J_r(q) qdot| of the last [`Safety::limit_torque`] \[m/s\].
    pub fn tip_speed(&self) -> f64 {
        self.last_tip_speed
    }

    /// The first enable condition that was not met in the last cycle.
    pub fn unmet(&self) -> Unmet {
        self.unmet
    }

    /// The operator confirmed enabling: from now on the machine resets a
    /// PowerUp latch (and an acknowledged fault, [`acknowledge`](Self::acknowledge)),
    /// and goes to Arming when the enable conditions hold. The wait for them
    /// (`ready_timeout_periods`) starts now.
    pub fn request_arm(&mut self) {
        if !self.arm_requested && self.state == State::Disabled {
            self.periods_in_state = 0;
        }
        self.arm_requested = true;
    }

    /// The operator acknowledged the ECU's latched fault `code` (besides
    /// PowerUp, which the confirmation resets): a ResetFaults naming it may go out.
    pub fn acknowledge(&mut self, code: u8) {
        self.ack_fault = Some(code);
    }

    /// The loop sent this cycle's TorqueCmd: `Some(tau)` with Enable On
    /// (after the ramp), `Some([0, 0])` with Enable Off, `None` when no
    /// TorqueCmd went out. The next cycle's torque echo is compared with it.
    pub fn sent(&mut self, tau: Option<[f64; 2]>) {
        self.commanded = tau;
    }

    /// Leave Arming/Enabled on purpose (end of run). Returns the command to
    /// send (Disable), or `None` when nothing was enabled.
    pub fn disable(&mut self) -> Option<Command> {
        self.arm_requested = false;
        match self.state {
            State::Arming | State::Enabled => {
                self.enter(State::Disabled);
                (!self.dry_run).then_some(Command::Disable)
            }
            _ => None,
        }
    }

    /// Leave Faulted (explicitly). Clears the fault, the counters, the arm
    /// request and the acknowledgement; returns false when not faulted.
    pub fn reset(&mut self) -> bool {
        if self.state != State::Faulted {
            return false;
        }
        *self = Safety::new(self.limits, self.dry_run);
        true
    }

    fn enter(&mut self, s: State) {
        if s == State::Arming {
            // The diagnostics count from here: before, the ECU may not have been running.
            self.missing_hist = [0; SensorId::COUNT];
            self.rejected_window = RejectWindow::default();
            self.encoders.reset();
        }
        if s != State::Enabled {
            self.last_tau = [0.0; 2];
        }
        self.state = s;
        self.periods_in_state = 0;
    }

    fn trip(&mut self, f: Fault) -> Verdict {
        self.fault = Some(f);
        self.arm_requested = false;
        self.enter(State::Faulted);
        Verdict {
            state: State::Faulted,
            torque_allowed: false,
            torque_scale: 0.0,
            // Even from Disabled: the ECU may have been enabled by someone else.
            command: (!self.dry_run).then_some(f.reaction().command()),
            ack_fault: 0,
            new_fault: Some(f),
        }
    }

    fn quiet(&self) -> Verdict {
        let allowed = self.state == State::Enabled && !self.dry_run;
        let scale = if !allowed {
            0.0
        } else if self.limits.ramp_periods == 0 {
            1.0
        } else {
            (f64::from(self.periods_in_state) / f64::from(self.limits.ramp_periods)).min(1.0)
        };
        Verdict {
            state: self.state,
            torque_allowed: allowed,
            torque_scale: scale,
            command: None,
            ack_fault: 0,
            new_fault: None,
        }
    }

    fn command(&self, c: Command, ack_fault: u8) -> Verdict {
        Verdict {
            command: Some(c),
            ack_fault,
            ..self.quiet()
        }
    }

    /// Feed one cycle's observation; returns what to do this cycle.
    pub fn observe(&mut self, obs: &Observation) -> Verdict {
        if self.state == State::Faulted {
            return self.quiet();
        }
        self.periods_in_state = self.periods_in_state.saturating_add(1);
        let commanded = self.commanded.take();
        let mut status_rise = None;
        if let Some(st) = obs.status {
            let now = [
                st.rejected_crc,
                st.rejected_counter,
                st.rejected_limit,
                st.rejected_state,
            ];
            const NAMES: [&str; 4] = ["RejectedCrc", "RejectedCounter", "RejectedLimit", "RejectedState"];
            if let Some(before) = self.rejected {
                // Crc and Counter: commands lost on the way (damaged, or a
                // cycle late); counted in a window. Limit and State: the ECU
                // refused a command on its own terms, a fault at once.
                let tolerant = self.limits.rejected_max_in_window > 0;
                status_rise =
                    (0..4)
                        .find(|&i| now[i] > before[i] && (i >= 2 || !tolerant))
                        .map(|i| Fault::EcuRejected {
                            counter: NAMES[i],
                            from: before[i],
                            to: now[i],
                        });
                let lost = u32::from(now[0].saturating_sub(before[0])) + u32::from(now[1].saturating_sub(before[1]));
                let window = self.limits.rejected_window_periods.max(1);
                if lost > 0 && matches!(self.state, State::Arming | State::Enabled) {
                    self.rejected_window.add(obs.cycle, lost, window);
                }
                let rejected = self.rejected_window.count(obs.cycle, window);
                if status_rise.is_none() && tolerant && rejected > self.limits.rejected_max_in_window {
                    status_rise = Some(Fault::EcuRejectedRate {
                        rejected,
                        window,
                        max: self.limits.rejected_max_in_window,
                    });
                }
            }
            if status_rise.is_none() {
                status_rise = (0..4)
                    .find(|&i| now[i] >= REJECTED_WIRE_MAX)
                    .map(|i| Fault::EcuCounterSaturated { counter: NAMES[i] });
            }
            self.rejected = Some(now);
            self.last_status = Some(st);
            self.periods_since_status = 0;
        } else {
            self.periods_since_status = self.periods_since_status.saturating_add(1);
        }
        let driving = matches!(self.state, State::Arming | State::Enabled);
        if obs.status_e2e_error {
            self.status_bad_in_row += 1;
        } else if obs.status.is_some() {
            self.status_bad_in_row = 0;
        }
        for s in SensorId::ALL {
            let i = s.index();
            self.missing[i] = if obs.fresh[i] {
                0
            } else {
                self.missing[i].saturating_add(1)
            };
            self.e2e_hist[i] = (self.e2e_hist[i] << 1) | (obs.e2e_errors[i] > 0) as u128;
            if driving {
                self.missing_hist[i] = (self.missing_hist[i] << 1) | (!obs.fresh[i]) as u128;
            }
            if obs.fresh[i] {
                self.last_fresh[i] = Some(obs.cycle);
            }
        }
        self.q = obs.q.or(self.q);
        self.qd = obs.qd.or(self.qd);
        self.force = obs.force.map(|(_, f)| f).or(self.force);

        // Faults that count in every state.
        if let Some(id) = obs.foreign_master {
            return self.trip(Fault::ForeignMaster { id });
        }
        if let Some(b) = obs.bus_error {
            return self.trip(Fault::Bus(b));
        }
        let window = self.limits.e2e_window_periods.clamp(1, 128);
        for s in SensorId::ALL {
            let errors = count_in_window(self.e2e_hist[s.index()], window);
            if errors > self.limits.e2e_max_errors {
                return self.trip(Fault::E2eErrors { id: s, errors, window });
            }
        }
        if self.status_bad_in_row >= STATUS_E2E_IN_ROW {
            return self.trip(Fault::StatusE2e {
                in_row: self.status_bad_in_row,
            });
        }
        if let Err(f) = self.check_values(obs) {
            return self.trip(f);
        }
        let status_state = self.last_status.map(|s| s.state);
        let driving = matches!(self.state, State::Arming | State::Enabled);
        if driving && !self.dry_run {
            if let Some(f) = status_rise {
                return self.trip(f);
            }
        }
        if driving && !self.dry_run {
            if let Some(st) = obs.status {
                if matches!(st.state, EcuState::Fault | EcuState::Estop) {
                    return self.trip(Fault::EcuFault {
                        state: st.state,
                        code: st.fault_code,
                    });
                }
            }
        }
        if self.state == State::Enabled && !self.dry_run {
            if let Some(f) = self.echo_fault(commanded, obs.echo) {
                return self.trip(f);
            }
        }

        match self.state {
            State::Faulted => self.quiet(),
            State::Disabled => self.disabled(obs),
            State::Arming | State::Enabled => {
                if let Some(f) = self.missing_fault(obs.cycle) {
                    return self.trip(f);
                }
                if let Some(f) = self.diagnostics_fault(obs) {
                    return self.trip(f);
                }
                if self.periods_since_status >= self.limits.status_timeout_periods {
                    return self.trip(Fault::EcuSilent {
                        periods: self.periods_since_status,
                    });
                }
                if self.state == State::Arming {
                    if status_state == Some(EcuState::Enabled) {
                        self.enter(State::Enabled);
                        self.periods_in_state = 1;
                    } else if self.periods_in_state > self.limits.enable_timeout_periods {
                        return self.trip(Fault::EcuDidNotEnable {
                            periods: self.limits.enable_timeout_periods,
                            last: status_state,
                        });
                    }
                } else if !self.dry_run {
                    if let Some(s) = status_state {
                        if s != EcuState::Enabled {
                            return self.trip(Fault::EcuLeftEnabled { state: s });
                        }
                    }
                }
                self.quiet()
            }
        }
    }

    /// Disabled: observe; once the operator confirmed, reset a latch that
    /// may be reset, and enable when every condition holds.
    fn disabled(&mut self, obs: &Observation) -> Verdict {
        if !self.arm_requested {
            self.unmet = Unmet::NotConfirmed;
            return self.quiet();
        }
        if self.dry_run {
            // Nothing is sent: observe once every sample is there.
            let unmet = self.sample_unmet(obs);
            return match unmet {
                Some(u) => self.wait(u),
                None => {
                    self.enter(State::Enabled);
                    self.quiet()
                }
            };
        }
        let Some(st) = self.last_status else {
            return self.wait(Unmet::NoStatus);
        };
        if matches!(st.state, EcuState::Fault | EcuState::Estop) {
            let resettable = st.fault_code == FAULT_POWER_UP || self.ack_fault == Some(st.fault_code);
            if !resettable {
                return self.trip(Fault::LatchedFault {
                    state: st.state,
                    code: st.fault_code,
                });
            }
            let unmet = Unmet::EcuState {
                state: st.state,
                code: st.fault_code,
            };
            if let Some(v) = self.timed_out(unmet) {
                return v;
            }
            self.unmet = unmet;
            let due = self.since_reset.is_none_or(|n| n >= RESET_RETRY_PERIODS);
            // The ECU resets only at rest: wait for it to say so.
            if due && st.at_rest && self.periods_since_status <= self.limits.status_fresh_periods {
                self.since_reset = Some(0);
                return self.command(Command::ResetFaults, st.fault_code);
            }
            if let Some(n) = self.since_reset.as_mut() {
                *n = n.saturating_add(1);
            }
            return self.quiet();
        }
        let unmet = if st.state != EcuState::Ready {
            Some(Unmet::EcuState {
                state: st.state,
                code: st.fault_code,
            })
        } else if self.periods_since_status > self.limits.status_fresh_periods {
            Some(Unmet::StaleStatus {
                periods: self.periods_since_status,
            })
        } else if !st.at_rest {
            Some(Unmet::EcuNotAtRest)
        } else {
            self.sample_unmet(obs)
        };
        match unmet {
            Some(u) => self.wait(u),
            None => {
                self.enter(State::Arming);
                self.command(Command::Enable, 0)
            }
        }
    }

    /// Not enabling this cycle because of `u`: a fault once the wait is too long.
    fn wait(&mut self, u: Unmet) -> Verdict {
        self.unmet = u;
        self.timed_out(u).unwrap_or_else(|| self.quiet())
    }

    fn timed_out(&mut self, u: Unmet) -> Option<Verdict> {
        (self.periods_in_state > self.limits.ready_timeout_periods).then(|| {
            self.trip(Fault::EcuNotReady {
                periods: self.limits.ready_timeout_periods,
                last: self.last_status.map(|s| s.state),
                unmet: u,
            })
        })
    }

    /// The first enable condition on this cycle's samples that does not hold.
    fn sample_unmet(&self, obs: &Observation) -> Option<Unmet> {
        if let Some(id) = SensorId::ALL.into_iter().find(|s| !obs.fresh[s.index()]) {
            return Some(Unmet::Missing(id));
        }
        let q = obs.q?;
        if let Some(Fault::JointLimit { joint, q, .. }) = self.joint_fault(q) {
            return Some(Unmet::JointOutside { joint, q });
        }
        if self.dry_run {
            return None;
        }
        let qd = obs.qd?;
        // (NaN counts as moving.)
        let still = |v: f64| v.abs() < self.limits.rest_qd;
        if let Some(j) = (0..2).find(|&j| !still(qd[j])) {
            return Some(Unmet::JointMoving {
                joint: j as u8 + 1,
                qd: qd[j],
                limit: self.limits.rest_qd,
            });
        }
        let (status, f) = obs.force?;
        if status != ForceStatus::Ok {
            return Some(Unmet::ForceStatus(status));
        }
        let n = f[0].hypot(f[1]);
        let light = n < self.limits.enable_force_max;
        if !light {
            return Some(Unmet::Force {
                f: n,
                limit: self.limits.enable_force_max,
            });
        }
        None
    }

    /// The echo of cycle k against the torque commanded for cycle k-1.
    fn echo_fault(&mut self, commanded: Option<[f64; 2]>, echo: Option<[f64; 2]>) -> Option<Fault> {
        let (Some(cmd), Some(echo)) = (commanded, echo) else {
            return None;
        };
        for j in 0..2 {
            let tol = self.limits.echo_tolerance_nm + self.limits.echo_tolerance_rel * cmd[j].abs();
            if (echo[j] - cmd[j]).abs() > tol || !echo[j].is_finite() {
                self.echo_mismatch[j] += 1;
                if self.echo_mismatch[j] >= self.limits.echo_mismatch_cycles.max(1) {
                    return Some(Fault::TorqueEcho {
                        joint: j as u8 + 1,
                        commanded: cmd[j],
                        echoed: echo[j],
                        cycles: self.echo_mismatch[j],
                    });
                }
            } else {
                self.echo_mismatch[j] = 0;
            }
        }
        None
    }

    fn missing_fault(&self, cycle: u64) -> Option<Fault> {
        let n = self.limits.missing_frame_periods.max(1);
        SensorId::ALL.into_iter().find_map(|s| {
            let m = self.missing[s.index()];
            (m >= n).then(|| Fault::MissingFrames {
                id: s,
                periods: m,
                since_cycle: (cycle + 1).saturating_sub(m as u64),
            })
        })
    }

    /// Sample age, the missing-frame rate and the encoder check (arming or enabled).
    fn diagnostics_fault(&mut self, obs: &Observation) -> Option<Fault> {
        let l = self.limits;
        for s in SensorId::ALL {
            let i = s.index();
            let age = match self.last_fresh[i] {
                Some(c) => obs.cycle.saturating_sub(c).min(u64::from(u32::MAX)) as u32,
                None => u32::MAX,
            };
            if age > l.sample_age_max_periods {
                return Some(Fault::SampleAge {
                    id: s,
                    age_periods: age,
                    limit_periods: l.sample_age_max_periods,
                    period_s: l.period_s,
                });
            }
        }
        let window = l.missing_window_periods.clamp(1, 128);
        for s in SensorId::ALL {
            let missing = count_in_window(self.missing_hist[s.index()], window);
            if missing > l.missing_max_in_window {
                return Some(Fault::MissingFrameRate { id: s, missing, window });
            }
        }
        if let (Some(q), Some(qd)) = (obs.q, obs.qd) {
            return self.encoders.update(obs.cycle, q, qd, &l);
        }
        None
    }

    fn joint_fault(&self, q: [f64; 2]) -> Option<Fault> {
        (0..2).find_map(|j| {
            let (min, max) = (self.limits.q_min[j], self.limits.q_max[j]);
            (!(q[j] >= min && q[j] <= max)).then_some(Fault::JointLimit {
                joint: j as u8 + 1,
                q: q[j],
                min,
                max,
            })
        })
    }

    fn check_values(&self, obs: &Observation) -> Result<(), Fault> {
        fn bad(id: SensorId, signal: &'static str, v: f64, limit: f64) -> Result<(), Fault> {
            if v.is_finite() && v.abs() <= limit {
                Ok(())
            } else {
                Err(Fault::BadValue {
                    id,
                    signal,
                    value: v,
                    limit,
                })
            }
        }
        if let Some(q) = obs.q {
            for (j, sig) in [(0, "Q1"), (1, "Q2")] {
                bad(SensorId::JointState, sig, q[j], f64::MAX)?;
            }
            // Joint limits count only while driving: the ECU may start anywhere.
            if matches!(self.state, State::Arming | State::Enabled) {
                if let Some(f) = self.joint_fault(q) {
                    return Err(f);
                }
            }
        }
        if let Some(qd) = obs.qd {
            bad(SensorId::JointVelocity, "Qd1", qd[0], self.limits.qd_max[0])?;
            bad(SensorId::JointVelocity, "Qd2", qd[1], self.limits.qd_max[1])?;
        }
        if let Some((status, f)) = obs.force {
            if status != ForceStatus::Ok {
                return Err(Fault::ForceSensorFault { status });
            }
            bad(SensorId::ForceSensor, "Fx", f[0], f64::MAX)?;
            bad(SensorId::ForceSensor, "Fy", f[1], f64::MAX)?;
            let force = f[0].hypot(f[1]);
            if force > self.limits.force_max {
                return Err(Fault::ForceLimit {
                    force,
                    limit: self.limits.force_max,
                });
            }
        }
        if let Some(x) = obs.psd {
            bad(SensorId::PsdCamera, "X1", x[0], f64::MAX)?;
            bad(SensorId::PsdCamera, "X2", x[1], f64::MAX)?;
        }
        Ok(())
    }

    /// Check the law's torque. Outside `Enabled` (or in dry run) the torque is
    /// only recorded, but a non-finite or over-limit value is a fault in every
    /// driving state. Returns the fault verdict when it trips.
    pub fn check_torque(&mut self, tau: [f64; 2]) -> Option<Verdict> {
        if self.state != State::Enabled {
            return None;
        }
        for (j, (&t, &limit)) in tau.iter().zip(&self.limits.torque_max).enumerate() {
            let joint = j as u8 + 1;
            if !t.is_finite() {
                return Some(self.trip(Fault::TorqueNotFinite { joint }));
            }
            if t.abs() > limit {
                return Some(self.trip(Fault::TorqueOverLimit { joint, tau: t, limit }));
            }
        }
        None
    }

    /// The collaborative limits on this cycle's torque `tau`, the law's, with
    /// the region the law found the tip in (`Human` and `NoView` count as
    /// the human region: the robot is passive there and a person guides it).
    /// Returns the torque to send and the fault verdict when one trips.
    ///
    /// In `Enabled` (also in dry run, where nothing is sent):
    /// 1. [`Safety::check_torque`] on `tau` (over `torque_max` or not finite: a fault);
    /// 2. in the human region, the tip speed v = |J_r(q) qdot| (1) above
    ///    `tip_speed_max + tip_speed_tolerance`: [`Fault::TipSpeed`];
    ///    in the robot region, |F| above `contact_force_max`: [`Fault::Contact`];
    /// 3. in the human region, the speed limiter adds
    ///    tau_lim = -c(v) J_r^T v_tip, c(v) = `tip_speed_damping` * min(1,
    ///    max(0, (v - 0.8 v_max) / (0.2 v_max)))^2, scaled by the largest
    ///    lambda in [0, 1] that keeps every |tau_i + lambda tau_lim_i| within
    ///    `torque_max` (a Cartesian damper at the tip: passive,
    ///    qdot^T tau_lim = -c |v_tip|^2 <= 0);
    /// 4. the slew limit: each tau_i within `torque_slew_max` of the last
    ///    cycle's command (zero after any other state).
    ///
    /// Outside `Enabled`, `tau` is returned as it is (nothing is applied).
    /// Allocates nothing.
    pub fn limit_torque(&mut self, tau: [f64; 2], region: ActiveRegion) -> ([f64; 2], Option<Verdict>) {
        if self.state != State::Enabled {
            self.last_tau = [0.0; 2];
            return (tau, None);
        }
        if let Some(v) = self.check_torque(tau) {
            return (tau, Some(v));
        }
        let l = self.limits;
        let human = region != ActiveRegion::Robot;
        let mut out = tau;
        if let (Some(q), Some(qd)) = (self.q, self.qd) {
            let (v, j) = tip_velocity(l.link_lengths, q, qd);
            let speed = v[0].hypot(v[1]);
            self.last_tip_speed = speed;
            if human && speed > l.tip_speed_max + l.tip_speed_tolerance {
                return (
                    tau,
                    Some(self.trip(Fault::TipSpeed {
                        speed,
                        limit: l.tip_speed_max,
                        tolerance: l.tip_speed_tolerance,
                    })),
                );
            }
            if human && l.tip_speed_damping > 0.0 {
                let onset = LIMITER_ONSET * l.tip_speed_max;
                let r = ((speed - onset) / (l.tip_speed_max - onset)).clamp(0.0, 1.0);
                let c = l.tip_speed_damping * r * r;
                if c > 0.0 {
                    // tau_lim = -c J_r^T v.
                    let add = [
                        -c * (j[0][0] * v[0] + j[1][0] * v[1]),
                        -c * (j[0][1] * v[0] + j[1][1] * v[1]),
                    ];
                    let mut lambda: f64 = 1.0;
                    for i in 0..2 {
                        let t = tau[i] + add[i];
                        if t.abs() > l.torque_max[i] && add[i] != 0.0 {
                            let bound = l.torque_max[i].copysign(t);
                            lambda = lambda.min(((bound - tau[i]) / add[i]).clamp(0.0, 1.0));
                        }
                    }
                    out = [tau[0] + lambda * add[0], tau[1] + lambda * add[1]];
                }
            }
        }
        if !human && let Some(f) = self.force {
            let force = f[0].hypot(f[1]);
            if force > l.contact_force_max {
                return (
                    tau,
                    Some(self.trip(Fault::Contact {
                        force,
                        limit: l.contact_force_max,
                    })),
                );
            }
        }
        for ((t, &last), &step) in out.iter_mut().zip(&self.last_tau).zip(&l.torque_slew_max) {
            *t = t.clamp(last - step, last + step);
        }
        self.last_tau = out;
        (out, None)
    }

    /// Record a bus error outside `observe` (e.g. on send) and trip.
    pub fn bus_error(&mut self, b: BusFault) -> Verdict {
        self.fault_now(Fault::Bus(b))
    }

    /// Trip on a fault found outside `observe` (e.g. a wall-clock timeout the
    /// loop measures). No effect when already faulted.
    pub fn fault_now(&mut self, f: Fault) -> Verdict {
        if self.state == State::Faulted {
            return self.quiet();
        }
        self.trip(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(state: EcuState) -> EcuStatus {
        EcuStatus {
            state,
            fault_code: 0,
            rejected_crc: 0,
            rejected_counter: 0,
            rejected_limit: 0,
            rejected_state: 0,
            rejected_auth: 0,
            command_timeouts: 0,
            torque_active: false,
            at_rest: true,
            alive_counter: 0,
            lost: 0,
        }
    }

    fn good(cycle: u64, st: Option<EcuState>) -> Observation {
        Observation {
            cycle,
            fresh: [true; SensorId::COUNT],
            status: st.map(status),
            q: Some([0.1, 0.2]),
            qd: Some([0.0, 0.0]),
            force: Some((ForceStatus::Ok, [1.0, -1.0])),
            psd: Some([0.5, 0.5]),
            echo: Some([0.0, 0.0]),
            ..Default::default()
        }
    }

    /// Drive a machine to Enabled; returns the next cycle number.
    fn enabled(dry_run: bool) -> (Safety, u64) {
        let mut s = Safety::new(SafetyLimits::default(), dry_run);
        assert_eq!(s.observe(&good(0, Some(EcuState::Init))).state, State::Disabled);
        s.request_arm();
        let v = s.observe(&good(1, Some(EcuState::Ready)));
        if dry_run {
            assert_eq!((v.state, v.command, v.torque_allowed), (State::Enabled, None, false));
            return (s, 2);
        }
        assert_eq!((v.state, v.command), (State::Arming, Some(Command::Enable)));
        assert!(!v.torque_allowed);
        assert_eq!(s.observe(&good(2, None)).state, State::Arming);
        let v = s.observe(&good(3, Some(EcuState::Enabled)));
        assert_eq!(v.state, State::Enabled);
        assert!(v.torque_allowed);
        (s, 4)
    }

    fn assert_trips(v: Verdict, dry: bool) -> Fault {
        assert_eq!(v.state, State::Faulted);
        assert!(!v.torque_allowed);
        let f = v.new_fault.expect("a fault");
        assert_eq!(v.command, if dry { None } else { Some(f.reaction().command()) });
        f
    }

    #[test]
    fn arms_only_when_ready_fresh_and_inside_limits() {
        let mut s = Safety::new(SafetyLimits::default(), false);
        s.request_arm();
        // Not ready yet.
        assert_eq!(s.observe(&good(0, Some(EcuState::Init))).state, State::Disabled);
        // Ready but one sensor id missing.
        let mut o = good(1, Some(EcuState::Ready));
        o.fresh[SensorId::PsdCamera.index()] = false;
        assert_eq!(s.observe(&o).state, State::Disabled);
        // Ready, all fresh, but a joint outside its limits.
        let mut o = good(2, None);
        o.q = Some([3.0, 0.0]);
        assert_eq!(s.observe(&o).state, State::Disabled);
        // Everything fine: arm.
        let v = s.observe(&good(3, None));
        assert_eq!((v.state, v.command), (State::Arming, Some(Command::Enable)));
    }

    #[test]
    fn not_arming_without_request() {
        let mut s = Safety::new(SafetyLimits::default(), false);
        for k in 0..10 {
            assert_eq!(s.observe(&good(k, Some(EcuState::Ready))).state, State::Disabled);
        }
    }

    #[test]
    fn missing_frames_fault_names_the_id_after_n_periods() {
        let (mut s, k) = enabled(false);
        let n = s.limits().missing_frame_periods as u64;
        for i in 0..n {
            let mut o = good(k + i, None);
            o.fresh[SensorId::ForceSensor.index()] = false;
            o.force = None;
            let v = s.observe(&o);
            if i + 1 < n {
                assert_eq!(v.state, State::Enabled);
            } else {
                let f = assert_trips(v, false);
                assert!(
                    matches!(
                        f,
                        Fault::MissingFrames {
                            id: SensorId::ForceSensor,
                            ..
                        }
                    ),
                    "{f:?}"
                );
                assert!(f.to_string().contains("ForceSensor (0x090)"), "{f}");
            }
        }
    }

    #[test]
    fn e2e_errors_over_threshold_in_window_fault() {
        let (mut s, mut k) = enabled(false);
        let max = s.limits().e2e_max_errors;
        // Errors spread out within the window, the valid frame still arriving.
        for i in 0..=max {
            let mut o = good(k, None);
            o.e2e_errors[SensorId::JointVelocity.index()] = 1;
            let v = s.observe(&o);
            k += 1;
            if i < max {
                assert_eq!(v.state, State::Enabled, "error {i}");
                for _ in 0..3 {
                    assert_eq!(s.observe(&good(k, None)).state, State::Enabled);
                    k += 1;
                }
            } else {
                let f = assert_trips(v, false);
                assert!(f.to_string().contains("JointVelocity (0x081)"), "{f}");
            }
        }
    }

    #[test]
    fn e2e_errors_spread_wider_than_the_window_are_tolerated() {
        let (mut s, mut k) = enabled(false);
        let w = s.limits().e2e_window_periods as u64;
        for _ in 0..20 {
            let mut o = good(k, None);
            o.e2e_errors[0] = 1;
            assert_eq!(s.observe(&o).state, State::Enabled);
            k += 1;
            for _ in 0..w {
                // (status keeps coming, so the ECU is not silent)
                assert_eq!(s.observe(&good(k, Some(EcuState::Enabled))).state, State::Enabled);
                k += 1;
            }
        }
    }

    #[test]
    fn out_of_range_and_nan_values_fault() {
        type Mutation = fn(&mut Observation);
        let cases: [(Mutation, &str); 5] = [
            (|o| o.qd = Some([0.0, 100.0]), "Qd2"),
            (|o| o.force = Some((ForceStatus::Ok, [f64::NAN, 0.0])), "Fx"),
            (|o| o.force = Some((ForceStatus::Ok, [0.0, 1000.0])), "force_max_n"),
            (|o| o.q = Some([f64::INFINITY, 0.0]), "Q1"),
            (|o| o.q = Some([0.0, -3.0]), "joint 2"),
        ];
        for (mutate, needle) in cases {
            let (mut s, k) = enabled(false);
            let mut o = good(k, None);
            mutate(&mut o);
            let f = assert_trips(s.observe(&o), false);
            assert!(f.to_string().contains(needle), "{f}");
        }
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.force = Some((ForceStatus::Fault, [0.0, 0.0]));
        assert_eq!(
            assert_trips(s.observe(&o), false),
            Fault::ForceSensorFault {
                status: ForceStatus::Fault
            }
        );
    }

    #[test]
    fn force_sensor_saturated_or_not_available_is_a_fault() {
        // Regression: both used to be accepted, the reading taken as the force.
        for status in [ForceStatus::Saturated, ForceStatus::NotAvailable] {
            let (mut s, k) = enabled(false);
            let mut o = good(k, None);
            o.force = Some((status, [100.0, 0.0]));
            let f = assert_trips(s.observe(&o), false);
            assert_eq!(f, Fault::ForceSensorFault { status });
            assert!(f.to_string().contains(&format!("Status={status:?}")), "{f}");
        }
    }

    #[test]
    fn force_limit_is_on_the_magnitude_and_80_n_by_default() {
        // 60 N on each axis: 85 N at the tip; the old per-axis 150 N let it through.
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.force = Some((ForceStatus::Ok, [60.0, 60.0]));
        let f = assert_trips(s.observe(&o), false);
        assert!(matches!(f, Fault::ForceLimit { limit: 80.0, .. }), "{f:?}");
        assert!(f.to_string().contains("controller.safety.force_max_n = 80 N"), "{f}");
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.force = Some((ForceStatus::Ok, [55.0, -55.0]));
        assert_eq!(s.observe(&o).state, State::Enabled);
    }

    /// An observation of an arm at q moving with qd, everything else good.
    fn moving(cycle: u64, q: [f64; 2], qd: [f64; 2]) -> Observation {
        Observation {
            q: Some(q),
            qd: Some(qd),
            ..good(cycle, Some(EcuState::Enabled))
        }
    }

    /// qd giving a tip speed `v` at q = [0.1, 0.2]: joint 1 alone, whose
    /// lever there is |r(q)| (the links' lengths 0.35 and 0.25 m).
    fn qd_for_tip_speed(v: f64) -> [f64; 2] {
        let (l1, l2) = (0.35f64, 0.25f64);
        let r = (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * 0.2f64.cos()).sqrt();
        [v / r, 0.0]
    }

    #[test]
    fn tip_speed_over_the_limit_faults_in_the_human_region_only() {
        let qd = qd_for_tip_speed(0.3);
        for (region, trips) in [
            (ActiveRegion::Human, true),
            (ActiveRegion::NoView, true),
            (ActiveRegion::Robot, false),
        ] {
            let (mut s, k) = enabled(false);
            assert_eq!(s.observe(&moving(k, [0.1, 0.2], qd)).state, State::Enabled);
            let (_, v) = s.limit_torque([0.0, 0.0], region);
            assert!((s.tip_speed() - 0.3).abs() < 1e-9, "{}", s.tip_speed());
            assert_eq!(v.is_some(), trips, "{region:?}");
            if let Some(v) = v {
                let f = assert_trips(v, false);
                assert!(matches!(f, Fault::TipSpeed { .. }), "{f:?}");
                assert!(f.to_string().contains("tip_speed_max_m_s = 0.25"), "{f}");
            }
        }
        // Within the tolerance: limited, not faulted.
        let (mut s, k) = enabled(false);
        s.observe(&moving(k, [0.1, 0.2], qd_for_tip_speed(0.265)));
        assert!(s.limit_torque([0.0, 0.0], ActiveRegion::Human).1.is_none());
    }

    #[test]
    fn speed_limiter_damps_only_near_the_limit_and_never_drives() {
        for (v, damps) in [(0.15, false), (0.199, false), (0.22, true), (0.25, true), (0.26, true)] {
            let (mut s, k) = enabled(false);
            let qd = qd_for_tip_speed(v);
            s.observe(&moving(k, [0.1, 0.2], qd));
            let tau = [0.5, -0.25];
            let (out, fault) = s.limit_torque(tau, ActiveRegion::Human);
            assert!(fault.is_none());
            let added = [out[0] - tau[0], out[1] - tau[1]];
            let power = added[0] * qd[0] + added[1] * qd[1];
            if damps {
                assert!(power < 0.0, "v {v}: {added:?}");
            } else {
                assert_eq!(out, tau, "v {v}");
            }
            // Robot region: no limiter.
            let (mut s, k) = enabled(false);
            s.observe(&moving(k, [0.1, 0.2], qd));
            assert_eq!(s.limit_torque(tau, ActiveRegion::Robot).0, tau);
        }
        // At the limit its damping is 200 N s/m: 50 N at the tip against the
        // motion, tau_lim = -J^T (50 N along v); with joint 1 alone moving,
        // tau_lim_1 = -50 N * |r(q)| (no torque or slew limit in the way here).
        let limits = SafetyLimits {
            torque_max: [100.0, 100.0],
            torque_slew_max: [100.0, 100.0],
            ..SafetyLimits::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        s.observe(&good(0, Some(EcuState::Ready)));
        s.observe(&good(1, Some(EcuState::Enabled)));
        let qd = qd_for_tip_speed(0.25);
        s.observe(&moving(2, [0.1, 0.2], qd));
        let (out, _) = s.limit_torque([0.0, 0.0], ActiveRegion::Human);
        let r = 0.25 / qd[0];
        assert!((out[0] + 50.0 * r).abs() < 1e-9, "{out:?}");
    }

    #[test]
    fn speed_limiter_is_scaled_down_to_stay_within_the_torque_limit() {
        let limits = SafetyLimits {
            torque_slew_max: [100.0, 100.0],
            ..SafetyLimits::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        s.observe(&good(0, Some(EcuState::Ready)));
        s.observe(&good(1, Some(EcuState::Enabled)));
        s.observe(&moving(2, [0.1, 0.2], qd_for_tip_speed(0.25)));
        // The law already asks for -15 N m on joint 1; the limiter wants about -29 more.
        let (out, fault) = s.limit_torque([-15.0, 0.0], ActiveRegion::Human);
        assert!(fault.is_none());
        assert!((out[0] + 20.0).abs() < 1e-9, "{out:?}");
        assert!(out[1].abs() <= 10.0);
    }

    #[test]
    fn slew_limit_bounds_the_change_of_the_command_per_cycle() {
        let (mut s, mut k) = enabled(false);
        let mut sent = Vec::new();
        for _ in 0..6 {
            s.observe(&good(k, None));
            sent.push(s.limit_torque([9.0, -3.0], ActiveRegion::Robot).0);
            k += 1;
        }
        // 2 and 1 N m per cycle by default (1000 and 500 N m/s at 500 Hz).
        assert_eq!(sent[0], [2.0, -1.0]);
        assert_eq!(sent[1], [4.0, -2.0]);
        assert_eq!(sent[2], [6.0, -3.0]);
        assert_eq!(sent[5], [9.0, -3.0]);
        s.observe(&good(k, None));
        assert_eq!(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).0, [7.0, -2.0]);
        // Out of Enabled the history is gone: the next enable starts from zero.
        assert_eq!(s.disable(), Some(Command::Disable));
        assert_eq!(s.limit_torque([5.0, 5.0], ActiveRegion::Robot), ([5.0, 5.0], None));
    }

    #[test]
    fn a_force_in_the_robot_region_is_a_contact_fault() {
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.force = Some((ForceStatus::Ok, [8.0, 8.0]));
        s.observe(&o);
        // The same force is the person's guiding in the human region.
        assert!(s.limit_torque([0.0, 0.0], ActiveRegion::Human).1.is_none());
        let f = assert_trips(s.limit_torque([0.0, 0.0], ActiveRegion::Robot).1.unwrap(), false);
        assert!(matches!(f, Fault::Contact { limit: 10.0, .. }), "{f:?}");
        assert!(f.to_string().contains("contact_force_max_n = 10 N"), "{f}");
    }

    #[test]
    fn frames_missing_two_of_every_three_cycles_fault_by_their_rate() {
        // Regression: never three in a row, so the consecutive count never tripped.
        let (mut s, mut k) = enabled(false);
        let mut fault = None;
        for i in 0..200 {
            let mut o = good(k, Some(EcuState::Enabled));
            if i % 3 != 0 {
                o.fresh[SensorId::JointState.index()] = false;
                o.q = None;
            }
            let v = s.observe(&o);
            k += 1;
            if v.new_fault.is_some() {
                fault = Some((i, assert_trips(v, false)));
                break;
            }
        }
        let (i, f) = fault.expect("no fault");
        assert_eq!(
            f,
            Fault::MissingFrameRate {
                id: SensorId::JointState,
                missing: 11,
                window: 100
            }
        );
        assert!(i < 20, "after {i} cycles");
        assert!(f.to_string().contains("JointState (0x080)") && f.to_string().contains("missing_max_in_window"));
        // Ten in a hundred are tolerated.
        let (mut s, mut k) = enabled(false);
        for i in 0..300 {
            let mut o = good(k, Some(EcuState::Enabled));
            if i % 10 == 0 {
                o.fresh[SensorId::JointState.index()] = false;
                o.q = None;
            }
            assert_eq!(s.observe(&o).state, State::Enabled, "cycle {i}");
            k += 1;
        }
    }

    #[test]
    fn a_value_older_than_the_sample_age_limit_faults_when_periods_are_skipped() {
        // The loop skips cycle numbers after an overrun: one missing frame then
        // means a value 12 periods old, not 1.
        let (mut s, k) = enabled(false);
        assert_eq!(s.observe(&good(k, None)).state, State::Enabled);
        let mut o = good(k + 12, None);
        o.fresh[SensorId::PsdCamera.index()] = false;
        o.psd = None;
        let f = assert_trips(s.observe(&o), false);
        assert_eq!(
            f,
            Fault::SampleAge {
                id: SensorId::PsdCamera,
                age_periods: 12,
                limit_periods: 10,
                period_s: 0.002
            }
        );
        assert!(
            f.to_string().contains("24.0 ms old") && f.to_string().contains("sample_age_max_s = 20.0 ms"),
            "{f}"
        );
    }

    /// Runs `n` cycles of q(t), qd(t) from an enabled machine; the first fault.
    fn run_motion(n: u64, q: impl Fn(f64) -> [f64; 2], qd: impl Fn(f64) -> [f64; 2]) -> Option<(u64, Fault)> {
        let (mut s, k0) = enabled(false);
        for i in 0..n {
            let t = i as f64 * 0.002;
            let v = s.observe(&moving(k0 + i, q(t), qd(t)));
            if v.new_fault.is_some() {
                return Some((i, assert_trips(v, false)));
            }
        }
        None
    }

    /// A joint swinging by 0.5 rad at 4 rad/s (up to 2 rad/s), quantised like the encoder (1e-5 rad).
    fn swing(t: f64) -> f64 {
        ((0.5 * (4.0 * t).sin()) / 1e-5).round() * 1e-5
    }
    fn swing_rate(t: f64) -> f64 {
        2.0 * (4.0 * t).cos()
    }

    #[test]
    fn consistent_encoders_do_not_fault_even_with_a_lagging_velocity() {
        // The ECU's velocity is filtered: 3 ms behind the position.
        let r = run_motion(
            2000,
            |t| [0.1 + swing(t), 0.2 - swing(t)],
            |t| [swing_rate(t - 0.003), -swing_rate(t - 0.003)],
        );
        assert_eq!(r, None);
    }

    #[test]
    fn a_frozen_joint_state_faults_while_the_velocity_says_it_moves() {
        // Regression: JointState re-sealed with a valid CRC and counter but
        // the same angle, cycle after cycle, passed every check.
        let (i, f) = run_motion(2000, |_| [0.1, 0.2], |_| [0.0, 0.5]).expect("no fault");
        assert!(matches!(f, Fault::EncoderFrozen { signal: "Q2", .. }), "{f:?}");
        // 0.01 rad at 0.5 rad/s: 20 ms.
        assert!((9..=12).contains(&i), "after {i} cycles");
        assert!(
            f.to_string().contains("Q2 (JointState (0x080))") && f.to_string().contains("encoder_frozen_rad"),
            "{f}"
        );
        // At rest the same frame is right.
        assert_eq!(run_motion(2000, |_| [0.1, 0.2], |_| [0.0, 0.0]), None);
    }

    #[test]
    fn a_frozen_joint_velocity_faults_while_the_position_moves() {
        let (_, f) = run_motion(2000, |t| [0.1 + swing(t), 0.2], |_| [0.0, 0.0]).expect("no fault");
        assert!(matches!(f, Fault::EncoderFrozen { signal: "Qd1", .. }), "{f:?}");
    }

    #[test]
    fn a_velocity_off_by_a_factor_is_an_encoder_mismatch() {
        // A wrong scale (or sign) of JointVelocity: it keeps changing, so no
        // value is frozen, but its integral disagrees with the positions.
        let (i, f) = run_motion(2000, |t| [0.1 + swing(t), 0.2], |t| [1.3 * swing_rate(t), 0.0]).expect("no fault");
        assert!(
            matches!(
                f,
                Fault::EncoderMismatch {
                    joint: 1,
                    window: 50,
                    ..
                }
            ),
            "{f:?}"
        );
        // It needs a window of samples (two were taken while arming).
        assert!(i + 2 >= 50, "{i}");
        assert!(f.to_string().contains("encoder_tolerance_rad"), "{f}");
    }

    #[test]
    fn torque_over_limit_or_nan_faults() {
        let (mut s, _) = enabled(false);
        assert!(s.check_torque([1.0, -1.0]).is_none());
        let f = assert_trips(s.check_torque([0.0, -11.0]).unwrap(), false);
        assert!(matches!(f, Fault::TorqueOverLimit { joint: 2, .. }), "{f:?}");
        assert!(f.to_string().contains("tau2"), "{f}");
        let (mut s, _) = enabled(false);
        let f = assert_trips(s.check_torque([f64::NAN, 0.0]).unwrap(), false);
        assert_eq!(f, Fault::TorqueNotFinite { joint: 1 });
    }

    #[test]
    fn ecu_fault_estop_and_leaving_enabled_fault() {
        for st in [EcuState::Fault, EcuState::Estop] {
            let (mut s, k) = enabled(false);
            let mut o = good(k, None);
            o.status = Some(EcuStatus {
                fault_code: 1,
                ..status(st)
            });
            let f = assert_trips(s.observe(&o), false);
            assert!(f.to_string().contains("CommandTimeout"), "{f}");
        }
        let (mut s, k) = enabled(false);
        let f = assert_trips(s.observe(&good(k, Some(EcuState::Ready))), false);
        assert_eq!(f, Fault::EcuLeftEnabled { state: EcuState::Ready });
    }

    #[test]
    fn bus_error_and_foreign_master_fault_in_any_state() {
        let mut s = Safety::new(SafetyLimits::default(), false);
        let mut o = good(0, None);
        o.foreign_master = Some(crate::wire::TORQUE_CMD_ID);
        let f = assert_trips(s.observe(&o), false);
        assert!(f.to_string().contains("TorqueCmd"), "{f}");
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.bus_error = Some(BusFault::BusOff);
        assert_eq!(assert_trips(s.observe(&o), false), Fault::Bus(BusFault::BusOff));
    }

    #[test]
    fn silent_ecu_and_timeouts_fault() {
        let (mut s, mut k) = enabled(false);
        let n = s.limits().status_timeout_periods;
        let mut last = None;
        for _ in 0..n {
            last = Some(s.observe(&good(k, None)));
            k += 1;
        }
        assert_eq!(assert_trips(last.unwrap(), false), Fault::EcuSilent { periods: n });

        let limits = SafetyLimits {
            ready_timeout_periods: 5,
            ..Default::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        let mut v = None;
        for k in 0..7 {
            v = Some(s.observe(&good(k, Some(EcuState::Init))));
            if v.unwrap().state == State::Faulted {
                break;
            }
        }
        let f = assert_trips(v.unwrap(), false);
        assert!(matches!(f, Fault::EcuNotReady { .. }), "{f:?}");

        let limits = SafetyLimits {
            enable_timeout_periods: 3,
            ..Default::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        assert_eq!(s.observe(&good(0, Some(EcuState::Ready))).state, State::Arming);
        let mut v = None;
        for k in 1..6 {
            v = Some(s.observe(&good(k, Some(EcuState::Ready))));
            if v.unwrap().state == State::Faulted {
                break;
            }
        }
        assert!(matches!(assert_trips(v.unwrap(), false), Fault::EcuDidNotEnable { .. }));
    }

    #[test]
    fn faulted_stays_until_explicit_reset() {
        let (mut s, k) = enabled(false);
        let mut o = good(k, None);
        o.bus_error = Some(BusFault::Closed);
        s.observe(&o);
        for i in 1..10 {
            let v = s.observe(&good(k + i, Some(EcuState::Enabled)));
            assert_eq!((v.state, v.torque_allowed, v.command), (State::Faulted, false, None));
        }
        assert!(s.check_torque([100.0, 100.0]).is_none());
        assert_eq!(s.fault(), Some(Fault::Bus(BusFault::Closed)));
        assert!(s.reset());
        assert_eq!((s.state(), s.fault()), (State::Disabled, None));
        assert!(!s.reset());
    }

    #[test]
    fn disable_returns_to_disabled_and_sends_disable() {
        let (mut s, _) = enabled(false);
        assert_eq!(s.disable(), Some(Command::Disable));
        assert_eq!(s.state(), State::Disabled);
        assert_eq!(s.disable(), None);
    }

    #[test]
    fn dry_run_never_allows_torque_nor_commands() {
        let (mut s, k) = enabled(true);
        assert_eq!(s.state(), State::Enabled);
        for i in 0..5 {
            assert!(!s.observe(&good(k + i, Some(EcuState::Ready))).torque_allowed);
        }
        let f = assert_trips(s.check_torque([50.0, 0.0]).unwrap(), true);
        assert!(matches!(f, Fault::TorqueOverLimit { .. }));
        let (mut s, _) = enabled(true);
        assert_eq!(s.disable(), None);
    }

    /// A machine confirmed by the operator, fed `o` until it stops waiting
    /// or `n` cycles; returns the last verdict.
    fn confirmed_until(n: u64, o: impl Fn(u64) -> Observation) -> (Safety, Verdict) {
        let mut s = Safety::new(SafetyLimits::default(), false);
        s.request_arm();
        let mut v = s.observe(&o(0));
        for k in 1..n {
            if v.command.is_some() || v.state != State::Disabled {
                break;
            }
            v = s.observe(&o(k));
        }
        (s, v)
    }

    #[test]
    fn enabling_while_the_arm_moves_is_refused_and_the_timeout_names_it() {
        let moving = |k| Observation {
            qd: Some([0.0, 0.2]),
            ..good(k, Some(EcuState::Ready))
        };
        let (s, v) = confirmed_until(50, moving);
        assert_eq!((v.state, v.command), (State::Disabled, None), "no Enable while moving");
        assert!(
            matches!(s.unmet(), Unmet::JointMoving { joint: 2, .. }),
            "{:?}",
            s.unmet()
        );
        // The ECU's own judgement counts too.
        let ecu_moving = |k| Observation {
            status: Some(EcuStatus {
                at_rest: false,
                ..status(EcuState::Ready)
            }),
            ..good(k, None)
        };
        let (s, v) = confirmed_until(50, ecu_moving);
        assert_eq!(v.command, None);
        assert_eq!(s.unmet(), Unmet::EcuNotAtRest);
        // After ready_timeout the fault names the condition.
        let limits = SafetyLimits {
            ready_timeout_periods: 10,
            ..Default::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        let mut v = s.observe(&moving(0));
        for k in 1..20 {
            v = s.observe(&moving(k));
            if v.state == State::Faulted {
                break;
            }
        }
        let f = assert_trips(v, false);
        assert!(f.to_string().contains("joint 2 moves at 0.200 rad/s"), "{f}");
        assert_eq!(f.reaction(), Reaction::QuickStop);
    }

    #[test]
    fn enabling_with_a_saturated_missing_or_loaded_force_sensor_is_refused() {
        // A sensor that is not Ok, or a force above the force limit, is a
        // fault whatever the state: no Enable, ever.
        for force in [
            (ForceStatus::Saturated, [0.0, 0.0]),
            (ForceStatus::NotAvailable, [0.0, 0.0]),
            (ForceStatus::Ok, [149.0, 0.0]),
        ] {
            let (s, v) = confirmed_until(20, |k| Observation {
                force: Some(force),
                ..good(k, Some(EcuState::Ready))
            });
            assert_eq!(v.state, State::Faulted, "{force:?}");
            assert_ne!(v.command, Some(Command::Enable), "{force:?}");
            let f = s.fault().map(|f| f.to_string()).unwrap_or_default();
            assert!(f.contains("force"), "{force:?}: {f}");
        }
        // A load under the force limit but above the enable limit holds the
        // enable back and says why.
        let (s, v) = confirmed_until(20, |k| Observation {
            force: Some((ForceStatus::Ok, [3.0, 4.0])),
            ..good(k, Some(EcuState::Ready))
        });
        assert_eq!((v.state, v.command), (State::Disabled, None));
        assert_eq!(s.unmet(), Unmet::Force { f: 5.0, limit: 5.0 });
        // A light touch below 5 N does not stop it.
        let (_, v) = confirmed_until(20, |k| Observation {
            force: Some((ForceStatus::Ok, [2.0, -2.0])),
            ..good(k, Some(EcuState::Ready))
        });
        assert_eq!(v.command, Some(Command::Enable));
    }

    #[test]
    fn nothing_is_reset_or_enabled_without_the_operator() {
        let mut s = Safety::new(SafetyLimits::default(), false);
        for k in 0..600 {
            let v = s.observe(&good(k, Some(EcuState::Ready)));
            assert_eq!((v.state, v.command), (State::Disabled, None));
            let v = s.observe(&Observation {
                status: Some(EcuStatus {
                    fault_code: FAULT_POWER_UP,
                    ..status(EcuState::Fault)
                }),
                ..good(k, None)
            });
            assert_eq!((v.state, v.command), (State::Disabled, None));
        }
        assert_eq!(s.unmet(), Unmet::NotConfirmed);
    }

    #[test]
    fn the_power_up_latch_is_reset_on_confirmation_and_other_codes_need_an_acknowledgement() {
        let latched = |code| {
            move |k| Observation {
                status: Some(EcuStatus {
                    fault_code: code,
                    ..status(EcuState::Fault)
                }),
                ..good(k, None)
            }
        };
        let (_, v) = confirmed_until(5, latched(FAULT_POWER_UP));
        assert_eq!((v.command, v.ack_fault), (Some(Command::ResetFaults), FAULT_POWER_UP));
        // CommandTimeout from an earlier run: not without --ack-fault.
        let (_, v) = confirmed_until(5, latched(1));
        let f = assert_trips(v, false);
        assert_eq!(
            f,
            Fault::LatchedFault {
                state: EcuState::Fault,
                code: 1
            }
        );
        assert!(f.to_string().contains("--ack-fault CommandTimeout"), "{f}");
        let mut s = Safety::new(SafetyLimits::default(), false);
        s.acknowledge(1);
        s.request_arm();
        let v = s.observe(&latched(1)(0));
        assert_eq!((v.command, v.ack_fault), (Some(Command::ResetFaults), 1));
        // Not resent every cycle; Ready afterwards: Enable.
        assert_eq!(s.observe(&latched(1)(1)).command, None);
        let v = s.observe(&good(2, Some(EcuState::Ready)));
        assert_eq!((v.state, v.command), (State::Arming, Some(Command::Enable)));
    }

    #[test]
    fn torque_ramps_in_after_enabling() {
        let (mut s, k) = enabled(false);
        let mut scales = Vec::new();
        for i in 0..120 {
            let v = s.observe(&good(k + i, Some(EcuState::Enabled)));
            assert!(v.torque_allowed);
            scales.push(v.torque_scale);
        }
        // The first enabled cycle (in `enabled`) was 1/100; then 2/100, ...
        assert!((scales[0] - 0.02).abs() < 1e-12, "{scales:?}");
        assert!(scales.windows(2).all(|w| w[1] >= w[0]));
        assert!(scales.iter().all(|&x| x <= 1.0));
        assert_eq!(scales[119], 1.0);
        // From 0 to 6 N m: no step larger than 6/100 N m per cycle.
        assert!(scales.windows(2).all(|w| (w[1] - w[0]) * 6.0 <= 0.06 + 1e-12));
    }

    #[test]
    fn a_torque_echo_mismatch_for_three_cycles_turns_the_torque_off() {
        let (mut s, mut k) = enabled(false);
        s.sent(Some([2.0, 1.0]));
        assert_eq!(
            s.observe(&Observation {
                echo: Some([2.0, 1.01]),
                ..good(k, None)
            })
            .state,
            State::Enabled,
            "within 0.05 N m + 2 %"
        );
        k += 1;
        let mut v = None;
        for i in 0..3 {
            s.sent(Some([2.0, 1.0]));
            let x = s.observe(&Observation {
                echo: Some([2.0, 0.5]),
                ..good(k + i, None)
            });
            if i < 2 {
                assert_eq!(x.state, State::Enabled);
            }
            v = Some(x);
        }
        let f = assert_trips(v.unwrap(), false);
        assert!(
            matches!(
                f,
                Fault::TorqueEcho {
                    joint: 2,
                    cycles: 3,
                    ..
                }
            ),
            "{f:?}"
        );
        assert_eq!(f.reaction(), Reaction::TorqueOff);
        assert_eq!(f.reaction().command(), Command::Disable);
    }

    #[test]
    fn a_command_the_ecu_refused_on_its_own_terms_is_a_fault_naming_the_counter() {
        let (mut s, k) = enabled(false);
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                rejected_limit: 1,
                ..status(EcuState::Enabled)
            }),
            ..good(k, None)
        });
        let f = assert_trips(v, false);
        assert_eq!(
            f,
            Fault::EcuRejected {
                counter: "RejectedLimit",
                from: 0,
                to: 1
            }
        );
        assert_eq!(f.reaction(), Reaction::QuickStop);
        assert_eq!(f.reaction().command(), Command::QuickStop);
        // Counts from before the run (the ECU's are cumulative) are no fault.
        let mut s = Safety::new(SafetyLimits::default(), false);
        let old = EcuStatus {
            rejected_crc: 40,
            ..status(EcuState::Ready)
        };
        s.request_arm();
        assert_eq!(
            s.observe(&Observation {
                status: Some(old),
                ..good(0, None)
            })
            .command,
            Some(Command::Enable)
        );
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                state: EcuState::Enabled,
                ..old
            }),
            ..good(1, None)
        });
        assert_eq!(v.state, State::Enabled);
    }

    /// Enabled at cycle `k`, EcuStatus every 50 cycles (10 Hz at 500 Hz)
    /// reporting `crc` and `counter` as given per status; the verdicts.
    fn statuses(s: &mut Safety, k: u64, counts: &[(u8, u8)]) -> Vec<Verdict> {
        counts
            .iter()
            .enumerate()
            .map(|(i, &(crc, counter))| {
                s.observe(&Observation {
                    status: Some(EcuStatus {
                        rejected_crc: crc,
                        rejected_counter: counter,
                        ..status(EcuState::Enabled)
                    }),
                    ..good(k + 50 * i as u64, None)
                })
            })
            .collect()
    }

    #[test]
    fn isolated_commands_lost_to_the_bus_are_tolerated_within_the_window() {
        // Defaults: at most 5 rejected as damaged or late in 500 periods.
        let (mut s, k) = enabled(false);
        // Two rejections a second (one every fifth EcuStatus, RejectedCrc
        // and RejectedCounter in turn), for a minute.
        let counts: Vec<(u8, u8)> = (0..600u32).map(|i| ((i / 10) as u8, ((i + 5) / 10) as u8)).collect();
        for v in statuses(&mut s, k, &counts) {
            assert_eq!((v.state, v.new_fault), (State::Enabled, None));
            assert!(v.torque_allowed);
        }
    }

    #[test]
    fn more_rejected_commands_than_the_window_allows_are_a_fault() {
        let (mut s, k) = enabled(false);
        // 2 + 3 = 5 within 100 periods: still running; the sixth trips.
        let v = statuses(&mut s, k, &[(0, 0), (1, 1), (2, 3)]);
        assert!(v.iter().all(|v| v.state == State::Enabled && v.new_fault.is_none()));
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                rejected_crc: 2,
                rejected_counter: 4,
                ..status(EcuState::Enabled)
            }),
            ..good(k + 150, None)
        });
        let f = assert_trips(v, false);
        assert_eq!(
            f,
            Fault::EcuRejectedRate {
                rejected: 6,
                window: 500,
                max: 5
            }
        );
        assert_eq!(f.reaction(), Reaction::QuickStop);
        assert!(
            f.to_string().contains("controller.safety.rejected_max_in_window = 5"),
            "{f}"
        );
    }

    #[test]
    fn rejections_older_than_the_window_no_longer_count() {
        let (mut s, k) = enabled(false);
        // 5 at once, then 5 more 600 periods later (the first five out of
        // the window by then): no fault.
        let mut counts = vec![(0, 0), (0, 5)];
        counts.extend(std::iter::repeat_n((0, 5), 11));
        counts.push((0, 10));
        let v = statuses(&mut s, k, &counts);
        assert!(v.iter().all(|v| v.state == State::Enabled), "{:?}", v.last());
    }

    #[test]
    fn with_no_tolerance_the_first_rejected_command_is_a_fault() {
        let limits = SafetyLimits {
            rejected_max_in_window: 0,
            ..SafetyLimits::default()
        };
        let mut s = Safety::new(limits, false);
        s.request_arm();
        s.observe(&good(0, Some(EcuState::Ready)));
        assert_eq!(s.observe(&good(1, Some(EcuState::Enabled))).state, State::Enabled);
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                rejected_counter: 1,
                ..status(EcuState::Enabled)
            }),
            ..good(2, None)
        });
        assert_eq!(
            assert_trips(v, false),
            Fault::EcuRejected {
                counter: "RejectedCounter",
                from: 0,
                to: 1
            }
        );
    }

    #[test]
    fn a_rejection_counter_at_its_wire_maximum_is_a_fault_as_it_hides_further_rejections() {
        // Already saturated before the run (the ECU's counts are cumulative):
        // arming faults, naming the counter and the remedy.
        let mut s = Safety::new(SafetyLimits::default(), false);
        s.request_arm();
        let saturated = EcuStatus {
            rejected_counter: REJECTED_WIRE_MAX,
            ..status(EcuState::Ready)
        };
        let v = s.observe(&Observation {
            status: Some(saturated),
            ..good(0, None)
        });
        assert_eq!(v.state, State::Arming);
        let v = s.observe(&Observation {
            status: Some(EcuStatus {
                state: EcuState::Enabled,
                ..saturated
            }),
            ..good(1, None)
        });
        let f = assert_trips(v, false);
        assert_eq!(
            f,
            Fault::EcuCounterSaturated {
                counter: "RejectedCounter"
            }
        );
        assert!(f.to_string().contains("power-cycle the ECU"), "{f}");
        // Reaching it during the run, within the tolerance, faults too.
        // One rejection every 12 EcuStatus frames (1.2 s), alone in its window.
        let (mut s, k) = enabled(false);
        let counts: Vec<(u8, u8)> = (0..=12 * u32::from(REJECTED_WIRE_MAX))
            .map(|i| (0, (i / 12) as u8))
            .collect();
        let v = statuses(&mut s, k, &counts);
        assert!(v[..v.len() - 1].iter().all(|v| v.new_fault.is_none()));
        let last = v.iter().find(|v| v.new_fault.is_some()).expect("a fault");
        assert_eq!(
            last.new_fault,
            Some(Fault::EcuCounterSaturated {
                counter: "RejectedCounter"
            })
        );
    }

    #[test]
    fn bad_ecu_status_frames_in_a_row_are_a_fault() {
        let (mut s, k) = enabled(false);
        let mut last = None;
        for i in 0..3 {
            last = Some(s.observe(&Observation {
                status_e2e_error: true,
                ..good(k + i, None)
            }));
        }
        assert_eq!(assert_trips(last.unwrap(), false), Fault::StatusE2e { in_row: 3 });
    }

    #[test]
    fn reactions_brake_where_the_encoders_are_trusted_and_cut_the_torque_where_not() {
        let missing = |id| Fault::MissingFrames {
            id,
            periods: 3,
            since_cycle: 0,
        };
        assert_eq!(missing(SensorId::ForceSensor).reaction(), Reaction::QuickStop);
        assert_eq!(missing(SensorId::PsdCamera).reaction(), Reaction::QuickStop);
        for id in [SensorId::JointState, SensorId::JointVelocity] {
            assert_eq!(missing(id).reaction(), Reaction::TorqueOff, "{id}");
        }
        assert_eq!(
            Fault::EcuFault {
                state: EcuState::Fault,
                code: 7
            }
            .reaction(),
            Reaction::TorqueOff
        );
        assert_eq!(Fault::ForeignMaster { id: 0x44 }.reaction(), Reaction::EmergencyStop);
        assert_eq!(
            Fault::ForeignMaster { id: 0x44 }.reaction().command(),
            Command::EmergencyStop
        );
        assert_eq!(Fault::Bus(BusFault::BusOff).reaction(), Reaction::QuickStop);
    }
}
