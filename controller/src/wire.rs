//! The controller's view of the wire: the handful of frames the period loop
//! sends and receives, as plain `Copy` values.
//!
//! The loop never touches bit layouts itself: it calls [`Decoder::classify`] on every
//! received frame and the builders ([`sync`], [`torque_cmd`],
//! [`controller_cmd`]) for what it sends. The ECU's side (sensor frames,
//! `EcuStatus`) and decoders of what the loop sends are test doubles' business:
//! `srx_testkit::frames`.
//!
//! Layouts, ranges and E2E come from the generated `srx_driver::messages`
//! (contract A) and `srx_driver::e2e` (contract B): this module only turns
//! them into the few `Copy` values the loop and the safety machine use.
//! Nothing here allocates per frame.

use srx_driver::e2e::{E2eChecker, E2eStatus};
use srx_driver::frame::{Frame, FrameKind};
use srx_driver::messages::{
    self as msg, ControllerCmdCommand, EcuStatusState, ForceSensorHandleSwitch, ForceSensorStatus, Message,
    PsdCameraSpotValid, TorqueCmdEnable,
};
use srx_driver::secoc::{self, Authenticator};

pub use srx_driver::messages::EncodeError;

/// `ControllerCmd` id.
pub const CONTROLLER_CMD_ID: u32 = msg::ControllerCmd::ID;
/// `Sync` id.
pub const SYNC_ID: u32 = msg::Sync::ID;
/// `TorqueCmd` id.
pub const TORQUE_CMD_ID: u32 = msg::TorqueCmd::ID;
/// `JointState` id.
pub const JOINT_STATE_ID: u32 = msg::JointState::ID;
/// `JointVelocity` id.
pub const JOINT_VELOCITY_ID: u32 = msg::JointVelocity::ID;
/// `ForceSensor` id.
pub const FORCE_SENSOR_ID: u32 = msg::ForceSensor::ID;
/// `PsdCamera` id.
pub const PSD_CAMERA_ID: u32 = msg::PsdCamera::ID;
/// `EcuStatus` id.
pub const ECU_STATUS_ID: u32 = msg::EcuStatus::ID;

/// The four per-cycle sample messages the controller waits for each period
/// (the ECU's torque echo rides in JointState and JointVelocity since
/// protocol 3.0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SensorId {
    /// Joint positions (0x080).
    JointState = 0,
    /// Joint velocities (0x081).
    JointVelocity = 1,
    /// End-effector force (0x090).
    ForceSensor = 2,
    /// PSD camera spot (0x0A0).
    PsdCamera = 3,
}

impl SensorId {
    /// All sensor ids, in index order.
    pub const ALL: [SensorId; SensorId::COUNT] = [
        SensorId::JointState,
        SensorId::JointVelocity,
        SensorId::ForceSensor,
        SensorId::PsdCamera,
    ];
    /// Number of sensor ids.
    pub const COUNT: usize = 4;

    /// Index 0..3 for per-id arrays.
    pub fn index(self) -> usize {
        self as usize
    }
    /// The CAN id.
    pub fn can_id(self) -> u32 {
        match self {
            SensorId::JointState => JOINT_STATE_ID,
            SensorId::JointVelocity => JOINT_VELOCITY_ID,
            SensorId::ForceSensor => FORCE_SENSOR_ID,
            SensorId::PsdCamera => PSD_CAMERA_ID,
        }
    }
    /// The DBC message name.
    pub fn name(self) -> &'static str {
        match self {
            SensorId::JointState => "JointState",
            SensorId::JointVelocity => "JointVelocity",
            SensorId::ForceSensor => "ForceSensor",
            SensorId::PsdCamera => "PsdCamera",
        }
    }
    /// The DLC the DBC gives the message.
    pub fn dlc(self) -> usize {
        match self {
            SensorId::JointState => msg::JointState::DLC,
            SensorId::JointVelocity => msg::JointVelocity::DLC,
            SensorId::ForceSensor => msg::ForceSensor::DLC,
            SensorId::PsdCamera => msg::PsdCamera::DLC,
        }
    }
    fn from_can_id(id: u32) -> Option<Self> {
        SensorId::ALL.into_iter().find(|s| s.can_id() == id)
    }
}

impl std::fmt::Display for SensorId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (0x{:03X})", self.name(), self.can_id())
    }
}

/// `ForceSensor.Status`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForceStatus {
    /// Measuring.
    Ok,
    /// Over range: the value is the range limit.
    Saturated,
    /// The sensor reports a fault.
    Fault,
    /// No sensor fitted.
    NotAvailable,
}

/// `ForceSensor.HandleSwitch`: the 3-position enabling switch on the guiding
/// handle (ISO 10218 hand guiding), read by the force sensor node. Only the
/// middle position means a hand is on the handle and wants to guide; a
/// released switch (also what a node without one sends: the bits are zero)
/// and one squeezed past the middle (a person's panic grip) do not.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum HandleSwitch {
    /// Position 1, released: no hand on the handle (or no switch fitted).
    #[default]
    Released,
    /// Position 2, held in the middle: a hand is guiding the arm.
    Enabling,
    /// Position 3, pressed through: the person squeezed in alarm; a
    /// protective stop (`Fault::HandlePressedThrough`).
    PressedThrough,
    /// The switch's channels disagree (or a value the DBC does not name):
    /// treated as released.
    Fault,
}

impl HandleSwitch {
    /// Whether the switch says a hand is on the handle, guiding.
    pub fn enabling(self) -> bool {
        self == HandleSwitch::Enabling
    }
    /// The DBC's label.
    pub fn name(self) -> &'static str {
        match self {
            HandleSwitch::Released => "Released",
            HandleSwitch::Enabling => "Enabling",
            HandleSwitch::PressedThrough => "PressedThrough",
            HandleSwitch::Fault => "Fault",
        }
    }
    /// The value of the generated message's signal.
    pub fn to_signal(self) -> ForceSensorHandleSwitch {
        match self {
            HandleSwitch::Released => ForceSensorHandleSwitch::Released,
            HandleSwitch::Enabling => ForceSensorHandleSwitch::Enabling,
            HandleSwitch::PressedThrough => ForceSensorHandleSwitch::PressedThrough,
            HandleSwitch::Fault => ForceSensorHandleSwitch::Fault,
        }
    }
    /// From the generated message's signal (an unnamed raw value is `Fault`).
    pub fn from_signal(s: ForceSensorHandleSwitch) -> Self {
        match s {
            ForceSensorHandleSwitch::Released => HandleSwitch::Released,
            ForceSensorHandleSwitch::Enabling => HandleSwitch::Enabling,
            ForceSensorHandleSwitch::PressedThrough => HandleSwitch::PressedThrough,
            ForceSensorHandleSwitch::Fault | ForceSensorHandleSwitch::Other(_) => HandleSwitch::Fault,
        }
    }
}

/// `EcuStatus.State`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EcuState {
    /// Starting up.
    Init,
    /// Ready to be enabled.
    Ready,
    /// Amplifiers enabled, torque commands applied.
    Enabled,
    /// Faulted (see the fault code).
    Fault,
    /// Emergency stop (latched until a reset that acknowledges its fault code).
    Estop,
    /// Braking to rest on the ECU's own encoders (SS1), then Fault or Estop.
    QuickStop,
    /// A value the DBC does not define.
    Other(u8),
}

/// `ControllerCmd.Command`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// Nothing.
    None = 0,
    /// Enable the amplifiers.
    Enable = 1,
    /// Disable the amplifiers.
    Disable = 2,
    /// Clear the ECU's latched fault (with `AckFault` naming it).
    ResetFaults = 3,
    /// Emergency stop: a quick stop if enabled, then Estop (latched).
    EmergencyStop = 4,
    /// Quick stop: brake to rest on the ECU's encoders, then Fault ControllerStop.
    QuickStop = 5,
}

/// One decoded `EcuStatus` (E2E-checked: CRC, AliveCounter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EcuStatus {
    /// The ECU's state.
    pub state: EcuState,
    /// Raw `FaultCode` ([`fault_code_name`]).
    pub fault_code: u8,
    /// TorqueCmd / ControllerCmd frames the ECU rejected for a wrong CRC or length.
    pub rejected_crc: u8,
    /// ... for a repeated or out-of-cycle alive counter.
    pub rejected_counter: u8,
    /// ... for a torque over the ECU's limit.
    pub rejected_limit: u8,
    /// ... in a state that does not allow them (TorqueCmd Enable=1 while not
    /// enabled, Enable, ResetFaults).
    pub rejected_state: u8,
    /// ... with authentication: for a wrong MAC or a stale freshness value
    /// (forged, replayed, or from a node without the key).
    pub rejected_auth: u8,
    /// Times the ECU's command watchdog fired.
    pub command_timeouts: u8,
    /// Amplifiers apply a nonzero torque.
    pub torque_active: bool,
    /// The ECU judges the arm at rest (its own encoders).
    pub at_rest: bool,
    /// The frame's AliveCounter (the ECU's status count mod 16).
    pub alive_counter: u8,
    /// EcuStatus frames lost before this one, by the alive counter (0: none).
    pub lost: u8,
}

/// The `EcuStatus.FaultCode` values, by name.
pub const FAULT_CODES: [(u8, &str); 11] = [
    (0, "None"),
    (1, "CommandTimeout"),
    (2, "E2eError"),
    (3, "TorqueLimit"),
    (4, "JointLimit"),
    (5, "SensorFault"),
    (6, "EmergencyStop"),
    (7, "Internal"),
    (8, "PowerUp"),
    (9, "ControllerStop"),
    (10, "BusOff"),
];

/// The name of an `EcuStatus.FaultCode` value.
pub fn fault_code_name(code: u8) -> &'static str {
    FAULT_CODES
        .iter()
        .find(|(c, _)| *c == code)
        .map_or("undefined", |(_, n)| n)
}

/// The `EcuStatus.FaultCode` value of a name (case-insensitive).
pub fn fault_code_of(name: &str) -> Option<u8> {
    FAULT_CODES
        .iter()
        .find(|(_, n)| n.eq_ignore_ascii_case(name))
        .map(|(c, _)| *c)
}

/// The physical content of one sensor frame (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SensorValue {
    /// q \[rad\], and the torque echo of joint 1.
    JointState {
        /// Joint angles q1, q2 \[rad\].
        q: [f64; 2],
        /// The torque the joint-1 amplifier applies at the sample instant \[N m\] (after saturation).
        tau_echo: f64,
    },
    /// qdot \[rad/s\], and the torque echo of joint 2.
    JointVelocity {
        /// Joint velocities qdot1, qdot2 \[rad/s\].
        qd: [f64; 2],
        /// The torque the joint-2 amplifier applies at the sample instant \[N m\] (after saturation).
        tau_echo: f64,
    },
    /// Force at the end effector in the base frame \[N\].
    ForceSensor {
        /// What the sensor says about its measurement.
        status: ForceStatus,
        /// The guiding handle's enabling switch.
        handle: HandleSwitch,
        /// Force (x, y) at the end effector in the base frame \[N\].
        f: [f64; 2],
    },
    /// Image coordinates \[V\], valid when `seen`; intensity \[%\].
    PsdCamera {
        /// The camera sees the light spot (`x` is valid).
        seen: bool,
        /// Image coordinates of the spot \[V\].
        x: [f64; 2],
        /// Intensity of the spot \[%\].
        intensity: f64,
    },
}

/// Why a protected frame is not usable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum E2eError {
    /// The CRC does not match.
    Crc,
    /// The alive counter is not the one of the cycle expected (late, repeated or lost frames).
    Counter {
        /// The alive counter in the frame (0..=15).
        got: u8,
        /// The alive counter of the expected cycle (0..=15).
        expected: u8,
    },
    /// A second valid frame of the same id in one cycle.
    Repeated,
    /// The frame length is not the DBC's DLC.
    Length {
        /// The frame's data length \[bytes\].
        got: u8,
        /// The DBC's DLC \[bytes\].
        expected: u8,
    },
}

/// What one received frame means to the controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rx {
    /// A sensor frame that passed E2E for the expected cycle.
    Sensor {
        /// Which sensor message it is.
        id: SensorId,
        /// Its decoded content.
        value: SensorValue,
    },
    /// A sensor frame that failed E2E.
    BadSensor {
        /// Which sensor message it is.
        id: SensorId,
        /// Why it failed.
        error: E2eError,
    },
    /// An ECU status frame that passed its E2E check (CRC; `lost` counts the
    /// statuses its AliveCounter says were skipped).
    Status(EcuStatus),
    /// An `EcuStatus` that is not usable: wrong length, CRC, or a repeat of
    /// the previous one's AliveCounter.
    BadStatus {
        /// Why.
        error: E2eError,
    },
    /// A frame only a bus master sends (Sync, ControllerCmd, TorqueCmd):
    /// since SocketCAN does not loop our own frames back, another node sent it.
    ForeignMaster {
        /// The frame's CAN id.
        id: u32,
    },
    /// A SocketCAN error frame (class bits).
    ErrorFrame {
        /// The error class bits (`CAN_ERR_*` in the error frame's id).
        class: u32,
    },
    /// Some other id: ignored (recorded).
    Other {
        /// The frame's CAN id.
        id: u32,
    },
}

/// Classifies received frames; holds the receiver-side E2E state (the last
/// accepted cycle of every sample id, the last EcuStatus counter), allocated
/// once at construction.
#[derive(Clone, Debug, Default)]
pub struct Decoder {
    e2e: E2eChecker,
}

impl Decoder {
    /// A decoder that has seen nothing.
    pub fn new() -> Self {
        Decoder { e2e: E2eChecker::new() }
    }

    /// Classify a received frame; sample frames are E2E-checked for `cycle`
    /// (CRC, AliveCounter = cycle % 16, one per cycle), `EcuStatus` against
    /// the previous status (CRC, AliveCounter + 1). With `cycle = None`
    /// (before the first Sync) sample frames belong to nobody and are `Other`.
    pub fn classify(&mut self, frame: &Frame, cycle: Option<u64>) -> Rx {
        if frame.kind == FrameKind::Error {
            return Rx::ErrorFrame { class: frame.id };
        }
        if !frame.is_data() || frame.extended {
            return Rx::Other { id: frame.id };
        }
        let d = frame.data();
        match frame.id {
            SYNC_ID | CONTROLLER_CMD_ID | TORQUE_CMD_ID => return Rx::ForeignMaster { id: frame.id },
            ECU_STATUS_ID => {
                let m = match msg::EcuStatus::from_payload(d) {
                    Ok(m) => m,
                    Err(_) => {
                        return Rx::BadStatus {
                            error: E2eError::Length {
                                got: d.len() as u8,
                                expected: msg::EcuStatus::DLC as u8,
                            },
                        };
                    }
                };
                // The status counter advances by one per EcuStatus.
                return match self.e2e.check(ECU_STATUS_ID, d) {
                    E2eStatus::Ok => Rx::Status(ecu_status_of(&m, 0)),
                    E2eStatus::CounterJump { lost } => Rx::Status(ecu_status_of(&m, lost)),
                    E2eStatus::CrcError => Rx::BadStatus { error: E2eError::Crc },
                    E2eStatus::Repeated | E2eStatus::Stale => Rx::BadStatus {
                        error: E2eError::Repeated,
                    },
                };
            }
            _ => {}
        }
        let Some(id) = SensorId::from_can_id(frame.id) else {
            return Rx::Other { id: frame.id };
        };
        let Some(cycle) = cycle else {
            return Rx::Other { id: frame.id };
        };
        if d.len() != id.dlc() {
            return Rx::BadSensor {
                id,
                error: E2eError::Length {
                    got: d.len() as u8,
                    expected: id.dlc() as u8,
                },
            };
        }
        let expected = (cycle % 16) as u8;
        let error = match self.e2e.check_for_cycle(frame.id, d, cycle) {
            E2eStatus::Ok => None,
            E2eStatus::CrcError => Some(E2eError::Crc),
            E2eStatus::Repeated => Some(E2eError::Repeated),
            E2eStatus::CounterJump { .. } | E2eStatus::Stale => Some(E2eError::Counter {
                got: d[1] & 0x0F,
                expected,
            }),
        };
        if let Some(error) = error {
            return Rx::BadSensor { id, error };
        }
        match msg::decode(frame.id, d) {
            Ok(m) => match sensor_value(&m) {
                Some(value) => Rx::Sensor { id, value },
                None => Rx::Other { id: frame.id },
            },
            Err(_) => Rx::BadSensor {
                id,
                error: E2eError::Length {
                    got: d.len() as u8,
                    expected: id.dlc() as u8,
                },
            },
        }
    }
}

fn sensor_value(m: &Message) -> Option<SensorValue> {
    Some(match m {
        Message::JointState(m) => SensorValue::JointState {
            q: [m.q1(), m.q2()],
            tau_echo: m.tau_echo1(),
        },
        Message::JointVelocity(m) => SensorValue::JointVelocity {
            qd: [m.qd1(), m.qd2()],
            tau_echo: m.tau_echo2(),
        },
        Message::ForceSensor(m) => SensorValue::ForceSensor {
            status: match m.status() {
                ForceSensorStatus::Ok => ForceStatus::Ok,
                ForceSensorStatus::Saturated => ForceStatus::Saturated,
                ForceSensorStatus::Fault => ForceStatus::Fault,
                ForceSensorStatus::NotAvailable | ForceSensorStatus::Other(_) => ForceStatus::NotAvailable,
            },
            handle: HandleSwitch::from_signal(m.handle_switch()),
            f: [m.fx(), m.fy()],
        },
        Message::PsdCamera(m) => SensorValue::PsdCamera {
            seen: m.spot_valid() == PsdCameraSpotValid::Seen,
            x: [m.x1(), m.x2()],
            intensity: m.intensity(),
        },
        _ => return None,
    })
}

fn ecu_status_of(m: &msg::EcuStatus, lost: u8) -> EcuStatus {
    EcuStatus {
        state: match m.state() {
            EcuStatusState::Init => EcuState::Init,
            EcuStatusState::Ready => EcuState::Ready,
            EcuStatusState::Enabled => EcuState::Enabled,
            EcuStatusState::Fault => EcuState::Fault,
            EcuStatusState::Estop => EcuState::Estop,
            EcuStatusState::QuickStop => EcuState::QuickStop,
            EcuStatusState::Other(v) => EcuState::Other(v as u8),
        },
        fault_code: m.fault_code().to_raw() as u8,
        rejected_crc: m.rejected_crc_raw() as u8,
        rejected_counter: m.rejected_counter_raw() as u8,
        rejected_limit: m.rejected_limit_raw() as u8,
        rejected_state: m.rejected_state_raw() as u8,
        rejected_auth: m.rejected_auth_raw() as u8,
        command_timeouts: m.command_timeouts_raw() as u8,
        torque_active: m.torque_active_raw() == 1,
        at_rest: m.at_rest_raw() == 1,
        alive_counter: m.alive_counter_raw() as u8,
        lost,
    }
}

/// `Sync(k)`: the cycle number is sent modulo 2^32 (the signal's width).
pub fn sync(cycle: u64) -> Frame {
    let mut m = msg::Sync::zeroed();
    // Any 32-bit value is in range.
    let _ = m.set_cycle_raw(cycle & 0xFFFF_FFFF);
    m.to_frame()
}

/// `ControllerCmd` with the 32-bit command `counter` (Sequence = counter mod
/// 256), signed with `auth` (freshness = the counter) when given, else with
/// Mac 0 ([`controller_cmd`]).
pub fn controller_cmd_auth(cmd: Command, counter: u32, ack_fault: u8, auth: Option<&Authenticator>) -> Frame {
    let mut f = controller_cmd(cmd, counter as u8, ack_fault);
    if let Some(a) = auth {
        // The frame is the message's DLC: signing cannot fail.
        let _ = a.sign_frame(&secoc::CONTROLLER_CMD, &mut f, counter);
    }
    f
}

/// `TorqueCmd(k)`, signed with `auth` (freshness = k mod 2^32) when given
/// ([`torque_cmd`] otherwise).
pub fn torque_cmd_auth(
    cycle: u64,
    enable: bool,
    tau: [f64; 2],
    auth: Option<&Authenticator>,
) -> Result<Frame, EncodeError> {
    let mut f = torque_cmd(cycle, enable, tau)?;
    if let Some(a) = auth {
        let _ = a.sign_frame(&secoc::TORQUE_CMD, &mut f, cycle as u32);
    }
    Ok(f)
}

/// `ControllerCmd` (protocol 3.0): `cmd` with `sequence`, sealed with
/// AliveCounter = sequence mod 16 and the CRC; `ack_fault` is the FaultCode a
/// ResetFaults acknowledges (give 0 with every other command); Mac 0 (no
/// authentication: [`controller_cmd_auth`] signs).
pub fn controller_cmd(cmd: Command, sequence: u8, ack_fault: u8) -> Frame {
    let c = match cmd {
        Command::None => ControllerCmdCommand::None,
        Command::Enable => ControllerCmdCommand::Enable,
        Command::Disable => ControllerCmdCommand::Disable,
        Command::ResetFaults => ControllerCmdCommand::ResetFaults,
        Command::EmergencyStop => ControllerCmdCommand::EmergencyStop,
        Command::QuickStop => ControllerCmdCommand::QuickStop,
    };
    let mut m = msg::ControllerCmd::zeroed();
    // 4- and 8-bit raw values always fit their signals.
    let _ = m.set_command(c);
    let _ = m.set_sequence_raw(u64::from(sequence));
    let _ = m.set_ack_fault_raw(u64::from(ack_fault & 0x0F));
    m.sealed(u64::from(sequence)).to_frame()
}

/// `TorqueCmd(k)`, sealed for cycle `k`. Torques outside the DBC range are an
/// error, never clamped.
pub fn torque_cmd(cycle: u64, enable: bool, tau: [f64; 2]) -> Result<Frame, EncodeError> {
    let en = if enable {
        TorqueCmdEnable::On
    } else {
        TorqueCmdEnable::Off
    };
    Ok(msg::TorqueCmd::new(en, tau[0], tau[1])?.sealed(cycle).to_frame())
}

/// Largest torque magnitude a `TorqueCmd` can carry \[N m\]: the DBC's
/// maximum of `Tau1` (its minimum is one step further out).
pub const TORQUE_CMD_MAX: f64 = msg::TorqueCmd::TAU1.max;

/// Largest torque magnitude a `TorqueCmd` carries per joint \[N m\] (Tau1, Tau2).
pub const TORQUE_CMD_MAX_NM: [f64; 2] = [msg::TorqueCmd::TAU1.max, msg::TorqueCmd::TAU2.max];
