//! Joint backends: the drives behind the wire boundary.
//!
//! The period loop ([`crate::cycle`]), the law, the safety machine and the
//! recorder are one code path for every arm. What differs is the bus
//! protocol of the joints, and that lives here, behind [`JointBackend`]:
//!
//! - [`JointBackend::classify`] turns a received frame into the loop's
//!   [`Rx`] values: joint samples (`JointState`, `JointVelocity` with the
//!   torque echo), the drive status as an [`EcuStatus`], and the force
//!   sensor's and PSD camera's frames, which stay nodes of their own
//!   (`dbc/srx4ch.dbc`, E2E-checked against the Sync's cycle, as before);
//! - [`JointBackend::torque`] and [`JointBackend::command`] turn the loop's
//!   torque and its [`Command`] (Enable, Disable, ResetFaults, QuickStop,
//!   EmergencyStop) into the drive's frames;
//! - [`JointBackend::tick`], once a cycle after the samples are in, watches
//!   what only the backend can (a silent node, a drive error by its
//!   vendor's name, a refused state change, message rates) and answers a
//!   [`DriveFault`], which the safety machine trips on in every state.
//!
//! - [`JointBackend::after_sync`], right after `Sync(k)`: frames that ask
//!   the drives for cycle k's state (MIT mode answers only what it is sent).
//!
//! Backends: [`srx_ecu`] (the SRX-4CH's ECU, protocol 3.0: today's
//! behaviour, unchanged, the default), [`odrive`] (ODrive CANSimple,
//! firmware 0.6) and [`mit`] (MIT mode, CubeMars AK series). [`build`] makes the one the experiment file's
//! `[arm] joints` names ([`BackendConfig::from_section`]).
//!
//! Nothing here allocates per cycle: the lists are fixed-size, the backend is
//! boxed once before the loop starts.

pub mod mit;
pub mod odrive;
pub mod srx_ecu;

use crate::wire::{Command, EcuStatus, EncodeError, Rx};
use srx_arm::experiment::joints::{ArmSection, JointsKind};
use srx_driver::frame::Frame;
use srx_driver::secoc::Authenticator;
use srx_drives::JointMap;
use std::fmt;

/// The most [`Rx`] values one received frame turns into.
pub const RX_MAX: usize = 4;
/// The most frames one call of the backend asks the loop to send.
pub const TX_MAX: usize = 8;

/// What one received frame means to the loop: up to [`RX_MAX`] values.
#[derive(Clone, Copy, Debug, Default)]
pub struct RxList {
    items: [Option<Rx>; RX_MAX],
    len: usize,
}

impl RxList {
    /// Empty.
    pub fn new() -> Self {
        RxList::default()
    }
    /// Add one (dropped when full: a backend never gives more than [`RX_MAX`]).
    pub fn push(&mut self, rx: Rx) {
        if self.len < RX_MAX {
            self.items[self.len] = Some(rx);
            self.len += 1;
        }
    }
    /// The values, in order.
    pub fn iter(&self) -> impl Iterator<Item = Rx> + '_ {
        self.items[..self.len].iter().flatten().copied()
    }
    /// How many.
    pub fn len(&self) -> usize {
        self.len
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// Frames for the loop to send, in order: up to [`TX_MAX`].
#[derive(Clone, Copy, Debug, Default)]
pub struct TxList {
    frames: [Option<Frame>; TX_MAX],
    len: usize,
}

impl TxList {
    /// Empty.
    pub fn new() -> Self {
        TxList::default()
    }
    /// Add one (dropped when full: a backend never gives more than [`TX_MAX`]).
    pub fn push(&mut self, f: Frame) {
        if self.len < TX_MAX {
            self.frames[self.len] = Some(f);
            self.len += 1;
        }
    }
    /// The frames, in order.
    pub fn iter(&self) -> impl Iterator<Item = &Frame> + '_ {
        self.frames[..self.len].iter().flatten()
    }
    /// How many.
    pub fn len(&self) -> usize {
        self.len
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// The drives behind the wire boundary (see the module's guide).
/// Implementations must not allocate, lock or do I/O.
pub trait JointBackend: Send {
    /// Which backend this is.
    fn kind(&self) -> JointsKind;
    /// What a received frame means: E2E-checked for `cycle` where the
    /// protocol has E2E (`None` before the first Sync: samples belong to no
    /// cycle). Pushes at least one value for every frame.
    fn classify(&mut self, frame: &Frame, cycle: Option<u64>, out: &mut RxList);
    /// Right after `Sync(k)` went out: frames that ask the drives for
    /// cycle k's samples (MIT mode's poll). None by default (the ECU and the
    /// ODrive send theirs by themselves).
    fn after_sync(&mut self, _k: u64, _tx: &mut TxList) {}
    /// Once per cycle `k`, after the samples are collected and before the
    /// safety machine sees them: a fault only the backend can see, and
    /// frames to send now (a stop's next step). Nothing to send in dry run.
    fn tick(&mut self, k: u64, tx: &mut TxList) -> Option<DriveFault>;
    /// The frames of cycle `cycle`'s torque: `tau` \[N m per joint\] when
    /// `enable`, else zero.
    fn torque(
        &mut self,
        cycle: u64,
        enable: bool,
        tau: [f64; 2],
        auth: Option<&Authenticator>,
        tx: &mut TxList,
    ) -> Result<(), EncodeError>;
    /// The frames that carry out `cmd` (`counter`: the loop's 32-bit
    /// command counter; `ack_fault`: the fault code a ResetFaults acknowledges).
    fn command(&mut self, cmd: Command, counter: u32, ack_fault: u8, auth: Option<&Authenticator>, tx: &mut TxList);
}

/// A joint's drive as the controller maps it (from `[[arm.joint]]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointDriveConfig {
    /// The drive's CAN node id.
    pub node: u8,
    /// Gear, direction and zero offset.
    pub map: JointMap,
    /// The motor's torque constant \[N m/A\] for drives that take a current.
    pub torque_constant: Option<f64>,
}

/// The ODrive backend's settings (`[arm.odrive]` at the loop's rate).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdriveConfig {
    /// Joint 1, joint 2.
    pub joints: [JointDriveConfig; 2],
    /// The loop's period \[s\].
    pub period_s: f64,
    /// The drives' Heartbeat period \[s\].
    pub heartbeat_s: f64,
    /// The Get_Encoder_Estimates period \[s\].
    pub encoder_s: f64,
    /// The Get_Torques period \[s\].
    pub torques_s: f64,
    /// How long to wait for each drive's first Heartbeat \[s\].
    pub answer_timeout_s: f64,
    /// Below this joint speed the arm is at rest (EcuStatus AtRest, the end
    /// of a quick stop) \[rad/s\].
    pub rest_qd: f64,
    /// A quick stop ends in idle at the latest after this long \[s\].
    pub stop_max_s: f64,
}

/// Which backend a run uses, with its settings (`Copy`: part of the loop's
/// [`crate::cycle::LoopConfig`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum BackendConfig {
    /// The SRX-4CH's ECU (protocol 3.0).
    #[default]
    SrxEcu,
    /// Two ODrive drives, CANSimple firmware 0.6.
    Odrive(OdriveConfig),
    /// Two MIT-mode motors (CubeMars AK series).
    Mit(mit::MitConfig),
}

impl BackendConfig {
    /// The backend of a checked `[arm]` section at the loop rate `rate_hz`
    /// (`rest_qd`: the safety machine's rest speed). `Err` names the
    /// backend this build cannot run.
    pub fn from_section(arm: &ArmSection, rate_hz: f64, rest_qd: f64) -> Result<Self, &'static str> {
        let joint = |i: usize| {
            let j = arm.joint.get(i).copied();
            JointDriveConfig {
                node: j.map_or(0, |j| j.node_id),
                map: j.map_or(JointMap::DIRECT, |j| JointMap {
                    gear: j.gear_ratio,
                    direction: f64::from(j.direction),
                    zero_offset: j.zero_offset_rad,
                }),
                torque_constant: j.and_then(|j| j.torque_constant_nm_per_a),
            }
        };
        match arm.joints {
            JointsKind::SrxEcu => Ok(BackendConfig::SrxEcu),
            JointsKind::Odrive => {
                let o = &arm.odrive;
                Ok(BackendConfig::Odrive(OdriveConfig {
                    joints: [joint(0), joint(1)],
                    period_s: 1.0 / rate_hz,
                    heartbeat_s: f64::from(o.heartbeat_ms) / 1000.0,
                    encoder_s: f64::from(o.encoder_ms) / 1000.0,
                    torques_s: f64::from(o.torques_ms) / 1000.0,
                    answer_timeout_s: o.answer_timeout_s,
                    rest_qd,
                    stop_max_s: 1.0,
                }))
            }
            JointsKind::Mit => {
                // Checked when the file loaded (ArmSection::validate).
                let m = arm.mit(std::path::Path::new("[arm.mit]")).unwrap_or_default();
                let limits = m.limits().ok_or("mit")?;
                Ok(BackendConfig::Mit(mit::MitConfig {
                    joints: [joint(0), joint(1)],
                    limits,
                    master_id: u32::from(m.master_id),
                    quick_stop_kd: m.quick_stop_kd,
                    quick_stop_s: m.quick_stop_s,
                    answer_timeout_s: m.answer_timeout_s,
                    period_s: 1.0 / rate_hz,
                    rest_qd,
                }))
            }
        }
    }

    /// The file's name of the backend.
    pub fn kind(&self) -> JointsKind {
        match self {
            BackendConfig::SrxEcu => JointsKind::SrxEcu,
            BackendConfig::Odrive(_) => JointsKind::Odrive,
            BackendConfig::Mit(_) => JointsKind::Mit,
        }
    }
}

/// The backend `cfg` names, set up once before the loop (`dry_run`: it
/// never asks to send anything).
pub fn build(cfg: &BackendConfig, dry_run: bool) -> Box<dyn JointBackend> {
    match cfg {
        BackendConfig::SrxEcu => Box::new(srx_ecu::SrxEcu::new()),
        BackendConfig::Odrive(o) => Box::new(odrive::Odrive::new(o, dry_run)),
        BackendConfig::Mit(m) => Box::new(mit::Mit::new(m, dry_run)),
    }
}

/// A fault a joint's drive reports or shows, with the joint, the node and
/// the vendor's name: one line in the fault message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveFault {
    /// The joint, 1 or 2 (0: no joint of this arm, see the issue).
    pub joint: u8,
    /// The node id the joint's drive is configured at.
    pub node: u8,
    /// What is wrong.
    pub issue: DriveIssue,
}

/// What is wrong with a drive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DriveIssue {
    /// No Heartbeat within the answer timeout; `instead`: a node that is no
    /// joint of this arm answered (a wrong node id?).
    NoAnswer {
        /// How long the controller waited \[ms\].
        waited_ms: u32,
        /// A node id that answered instead.
        instead: Option<u8>,
    },
    /// The Heartbeat stopped after the drive had answered.
    Silent {
        /// Time since its last Heartbeat \[ms\].
        since_ms: u32,
    },
    /// The ODrive reports errors (`ODriveError` bits, firmware 0.6).
    OdriveError {
        /// The error word of its Heartbeat.
        error: u32,
        /// Its axis state then (`AxisState`).
        state: u8,
    },
    /// The ODrive did not enter the requested state; its procedure result
    /// says why (`INVALID_STATE`, `NOT_CALIBRATED` ...).
    OdriveRefused {
        /// The state the drive is in (`AxisState`).
        state: u8,
        /// Its `ProcedureResult`.
        result: u8,
    },
    /// The ODrive's controller does not follow the torque set point: its
    /// Get_Torques Torque_Target differs from what was sent, so it is not in
    /// TORQUE_CONTROL with PASSTHROUGH.
    OdriveNotTorqueMode {
        /// What was commanded \[N m at the motor\].
        commanded_nm: f32,
        /// The drive's Torque_Target \[N m at the motor\].
        target_nm: f32,
    },
    /// The ODrive left CLOSED_LOOP_CONTROL without a command and without an error.
    OdriveLeftClosedLoop {
        /// The state it reports (`AxisState`).
        state: u8,
    },
    /// A frame from a node that is no joint of this arm.
    UnexpectedNode {
        /// Its node id.
        node: u8,
        /// Its command id.
        cmd: u8,
    },
    /// An MIT-mode motor never answered; `instead`: a motor id that is no
    /// joint of this arm answered (a wrong id in [[arm.joint]]?).
    MitNoReply {
        /// How long the controller waited \[ms\].
        waited_ms: u32,
        /// A motor id that replied instead.
        instead: Option<u8>,
    },
    /// An MIT-mode motor reports an error code (CubeMars reply byte 7).
    MitMotorError {
        /// The code (`srx_drives::mit::MotorError`).
        code: u8,
    },
    /// A reply from a motor id that is no joint of this arm.
    MitUnexpectedMotor {
        /// The motor id in the reply's byte 0.
        motor: u8,
        /// The CAN id it came on.
        id: u32,
    },
    /// A cyclic message comes slower than configured.
    SlowRate {
        /// The vendor's message name.
        message: &'static str,
        /// Frames seen in the check's window.
        got: u32,
        /// Frames expected there at the configured rate.
        expected: u32,
    },
}

impl fmt::Display for DriveFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use srx_drives::odrive::{AxisError, AxisState, ProcedureResult, can_id};
        let state = |s: u8| AxisState::from_raw(s).name();
        if let DriveIssue::MitUnexpectedMotor { motor, id } = self.issue {
            return write!(
                f,
                "a reply from MIT-mode motor id {motor} (on CAN id 0x{id:03X}), which is no joint of this arm: a wrong node_id in [[arm.joint]] or on a motor (CubeMars' tool sets it), or another motor on the bus"
            );
        }
        if let DriveIssue::UnexpectedNode { node, cmd } = self.issue {
            return write!(
                f,
                "a frame from CAN node {node} (id 0x{:03X}, command 0x{cmd:02X}), which is no joint of this arm: a wrong node id in [[arm.joint]] or on a drive, or another device on the bus",
                can_id(node, cmd)
            );
        }
        write!(f, "joint {} (node {}): ", self.joint, self.node)?;
        match self.issue {
            DriveIssue::NoAnswer { waited_ms, instead } => {
                write!(f, "no Heartbeat in {waited_ms} ms: the drive does not answer")?;
                match instead {
                    Some(n) => write!(
                        f,
                        " (node {n} answers instead: is arm.joint[{}].node_id wrong?)",
                        self.joint
                    ),
                    None => write!(f, " (powered? CAN wired and terminated? node id and bitrate set?)"),
                }
            }
            DriveIssue::Silent { since_ms } => write!(f, "no Heartbeat for {since_ms} ms: the drive went silent"),
            DriveIssue::OdriveError { error, state: s } => write!(
                f,
                "the ODrive reports {} in its Heartbeat (axis state {}); clear it with Clear_Errors once the cause is gone",
                AxisError(error),
                state(s)
            ),
            DriveIssue::OdriveRefused { state: s, result } => write!(
                f,
                "the ODrive refused CLOSED_LOOP_CONTROL: it stays {} with procedure result {}",
                state(s),
                ProcedureResult::from_raw(result)
            ),
            DriveIssue::OdriveNotTorqueMode {
                commanded_nm,
                target_nm,
            } => write!(
                f,
                "the ODrive is not in TORQUE_CONTROL/PASSTHROUGH: Get_Torques Torque_Target {target_nm:.3} N m for a Set_Input_Torque of {commanded_nm:.3} N m"
            ),
            DriveIssue::OdriveLeftClosedLoop { state: s } => write!(
                f,
                "the ODrive left CLOSED_LOOP_CONTROL without a command (now {})",
                state(s)
            ),
            DriveIssue::UnexpectedNode { .. } | DriveIssue::MitUnexpectedMotor { .. } => Ok(()),
            DriveIssue::MitNoReply { waited_ms, instead } => {
                write!(f, "no MIT-mode reply in {waited_ms} ms: the motor does not answer")?;
                match instead {
                    Some(m) => write!(
                        f,
                        " (motor id {m} answers instead: is arm.joint[{}].node_id wrong?)",
                        self.joint
                    ),
                    None => write!(
                        f,
                        " (powered? CAN wired and terminated, 1 Mbit/s? motor id and arm.mit.master_id as set in CubeMars' tool? MIT mode selected?)"
                    ),
                }
            }
            DriveIssue::MitMotorError { code } => write!(
                f,
                "the motor reports {} (MIT reply error code {code}); it stays out of motor mode until its cause is gone and its power is cycled",
                srx_drives::mit::MotorError::from_code(code)
            ),
            DriveIssue::SlowRate { message, got, expected } => write!(
                f,
                "{message} comes too slowly: {got} frames where the configured rate gives {expected} (set axis0.config.can.*_msg_rate_ms as [arm.odrive] says)"
            ),
        }
    }
}

/// An [`EcuStatus`] with everything zero but what the backend sets: the
/// synthesised status of drives that have no ECU.
pub fn synthetic_status(state: crate::wire::EcuState, fault_code: u8, alive: u8) -> EcuStatus {
    EcuStatus {
        state,
        fault_code,
        rejected_crc: 0,
        rejected_counter: 0,
        rejected_limit: 0,
        rejected_state: 0,
        rejected_auth: 0,
        command_timeouts: 0,
        torque_active: false,
        at_rest: false,
        alive_counter: alive & 0x0F,
        lost: 0,
    }
}
