//! The safety state machine: pure, no I/O, no allocation, `Copy` values in and out.
//!
//! ```text
//!   Disabled --(arm requested, ECU Ready, a fresh frame of every sensor id,
//!               joints inside limits)--> Arming      [controller sends Enable]
//!   Arming   --(ECU reports Enabled; dry run: at once)--> Enabled
//!   any      --(fault)--> Faulted                    [zero torque, sends Disable]
//!   Faulted  --(explicit reset())--> Disabled
//!   Arming/Enabled --(disable())--> Disabled         [end of run, sends Disable]
//! ```
//!
//! The period loop calls [`Safety::observe`] once per cycle with what reached
//! the bus in that cycle ([`Observation`]), runs the law only to get a torque,
//! then calls [`Safety::check_torque`]. A [`Verdict`] says whether a nonzero
//! torque may go out and which `ControllerCmd` to send. Torque goes out only
//! in `Enabled` outside dry run; every fault is a typed [`Fault`] whose
//! `Display` says what happened and which id, in one line.

use crate::wire::{Command, EcuState, EcuStatus, ForceStatus, SensorId, fault_code_name};
use std::fmt;

/// The limits the state machine enforces, in periods where time matters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyLimits {
    /// Largest |tau_i| the controller will command \[N m\]; more is a fault.
    pub torque_max: [f64; 2],
    /// Joint lower limits \[rad\].
    pub q_min: [f64; 2],
    /// Joint upper limits \[rad\].
    pub q_max: [f64; 2],
    /// Largest |qdot_i| \[rad/s\].
    pub qd_max: [f64; 2],
    /// Largest |F| component from the force sensor \[N\].
    pub force_max: f64,
    /// A sensor id with no valid frame for this many consecutive periods is a fault.
    pub missing_frame_periods: u32,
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
}

impl Default for SafetyLimits {
    /// Limits for the default 500 Hz cycle.
    fn default() -> Self {
        SafetyLimits {
            torque_max: [20.0, 10.0],
            q_min: [-2.6, -2.6],
            q_max: [2.6, 2.6],
            qd_max: [6.0, 6.0],
            force_max: 150.0,
            missing_frame_periods: 3,
            e2e_window_periods: 100,
            e2e_max_errors: 5,
            status_timeout_periods: 250,
            ready_timeout_periods: 2500,
            enable_timeout_periods: 500,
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
    /// A joint outside its limits.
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
    /// The force sensor reports a fault.
    ForceSensorFault,
    /// The law asked for more torque than allowed.
    TorqueOverLimit {
        /// The joint, 1 or 2.
        joint: u8,
        /// The torque the law asked for \[N m\].
        tau: f64,
        /// The largest allowed magnitude \[N m\] (`controller.safety.torque_max`).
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
    /// The ECU did not report Ready in time.
    EcuNotReady {
        /// Periods waited for Ready.
        periods: u32,
        /// The state of the last EcuStatus seen; `None` if none came.
        last: Option<EcuState>,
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
                "sensor frames missing: no valid {id} for {periods} periods (since cycle {since_cycle}); is the ECU running and answering Sync?"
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
                write!(f, "value out of range in {id}: {signal} = {value} (limit {limit})")
            }
            Fault::JointLimit { joint, q, min, max } => {
                write!(
                    f,
                    "joint {joint} at {q:.4} rad is outside its limits [{min}, {max}] rad"
                )
            }
            Fault::ForceSensorFault => write!(f, "force sensor {} reports Status=Fault", SensorId::ForceSensor),
            Fault::TorqueOverLimit { joint, tau, limit } => write!(
                f,
                "commanded torque over limit: tau{joint} = {tau:.3} N m exceeds {limit} N m (controller.safety.torque_max)"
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
            Fault::EcuNotReady { periods, last } => write!(
                f,
                "the ECU did not report Ready within {periods} periods (last EcuStatus: {}); is an ECU on this bus?",
                state_name(last)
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
    /// A valid frame for this cycle arrived, per sensor id (index: [`SensorId::index`]).
    pub fresh: [bool; 4],
    /// E2E failures this cycle, per sensor id.
    pub e2e_errors: [u16; 4],
    /// The last EcuStatus received in this cycle.
    pub status: Option<EcuStatus>,
    /// q of this cycle's JointState, if fresh.
    pub q: Option<[f64; 2]>,
    /// qdot of this cycle's JointVelocity, if fresh.
    pub qd: Option<[f64; 2]>,
    /// Force and status of this cycle's ForceSensor, if fresh.
    pub force: Option<(ForceStatus, [f64; 2])>,
    /// Image coordinates of this cycle's PsdCamera, if fresh and seen.
    pub psd: Option<[f64; 2]>,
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
    /// A ControllerCmd to send this cycle.
    pub command: Option<Command>,
    /// Set in the cycle a fault happened.
    pub new_fault: Option<Fault>,
}

/// The state machine.
#[derive(Clone, Debug)]
pub struct Safety {
    limits: SafetyLimits,
    dry_run: bool,
    state: State,
    fault: Option<Fault>,
    arm_requested: bool,
    missing: [u32; 4],
    e2e_hist: [u128; 4],
    last_status: Option<EcuStatus>,
    periods_since_status: u32,
    periods_in_state: u32,
}

impl Safety {
    /// A machine in `Disabled`. In dry run it never allows torque and never
    /// asks the ECU to enable: Arming goes to Enabled at once, so the law runs
    /// and is recorded while the arm stays passive.
    pub fn new(limits: SafetyLimits, dry_run: bool) -> Self {
        Safety {
            limits,
            dry_run,
            state: State::Disabled,
            fault: None,
            arm_requested: false,
            missing: [0; 4],
            e2e_hist: [0; 4],
            last_status: None,
            periods_since_status: 0,
            periods_in_state: 0,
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
    /// The last EcuStatus seen.
    pub fn last_status(&self) -> Option<EcuStatus> {
        self.last_status
    }

    /// Ask to arm: from now on, the machine goes to Arming when the ECU is ready.
    pub fn request_arm(&mut self) {
        self.arm_requested = true;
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

    /// Leave Faulted (explicitly). Clears the fault, the counters and the arm
    /// request; returns false when not faulted.
    pub fn reset(&mut self) -> bool {
        if self.state != State::Faulted {
            return false;
        }
        *self = Safety::new(self.limits, self.dry_run);
        true
    }

    fn enter(&mut self, s: State) {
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
            // Disable even from Disabled: the ECU may have been enabled by someone else.
            command: (!self.dry_run).then_some(Command::Disable),
            new_fault: Some(f),
        }
    }

    fn quiet(&self) -> Verdict {
        Verdict {
            state: self.state,
            torque_allowed: self.state == State::Enabled && !self.dry_run,
            command: None,
            new_fault: None,
        }
    }

    /// Feed one cycle's observation; returns what to do this cycle.
    pub fn observe(&mut self, obs: &Observation) -> Verdict {
        if self.state == State::Faulted {
            return self.quiet();
        }
        self.periods_in_state = self.periods_in_state.saturating_add(1);
        if let Some(st) = obs.status {
            self.last_status = Some(st);
            self.periods_since_status = 0;
        } else {
            self.periods_since_status = self.periods_since_status.saturating_add(1);
        }
        for s in SensorId::ALL {
            let i = s.index();
            self.missing[i] = if obs.fresh[i] {
                0
            } else {
                self.missing[i].saturating_add(1)
            };
            self.e2e_hist[i] = (self.e2e_hist[i] << 1) | (obs.e2e_errors[i] > 0) as u128;
        }

        // Faults that count in every state.
        if let Some(id) = obs.foreign_master {
            return self.trip(Fault::ForeignMaster { id });
        }
        if let Some(b) = obs.bus_error {
            return self.trip(Fault::Bus(b));
        }
        let window = self.limits.e2e_window_periods.clamp(1, 128);
        let mask = if window >= 128 {
            u128::MAX
        } else {
            (1u128 << window) - 1
        };
        for s in SensorId::ALL {
            let errors = (self.e2e_hist[s.index()] & mask).count_ones();
            if errors > self.limits.e2e_max_errors {
                return self.trip(Fault::E2eErrors { id: s, errors, window });
            }
        }
        if let Err(f) = self.check_values(obs) {
            return self.trip(f);
        }
        let status_state = self.last_status.map(|s| s.state);
        if self.arm_requested || matches!(self.state, State::Arming | State::Enabled) {
            if let Some(st) = obs.status {
                if matches!(st.state, EcuState::Fault | EcuState::Estop) {
                    return self.trip(Fault::EcuFault {
                        state: st.state,
                        code: st.fault_code,
                    });
                }
            }
        }

        match self.state {
            State::Faulted => self.quiet(),
            State::Disabled => {
                if !self.arm_requested {
                    return self.quiet();
                }
                if self.periods_in_state > self.limits.ready_timeout_periods && status_state != Some(EcuState::Ready) {
                    return self.trip(Fault::EcuNotReady {
                        periods: self.limits.ready_timeout_periods,
                        last: status_state,
                    });
                }
                let all_fresh = obs.fresh.iter().all(|&b| b);
                let inside = obs.q.is_some_and(|q| self.joint_fault(q).is_none());
                if status_state == Some(EcuState::Ready) && all_fresh && inside {
                    self.enter(State::Arming);
                    if self.dry_run {
                        self.enter(State::Enabled);
                        return self.quiet();
                    }
                    return Verdict {
                        state: State::Arming,
                        torque_allowed: false,
                        command: Some(Command::Enable),
                        new_fault: None,
                    };
                }
                self.quiet()
            }
            State::Arming | State::Enabled => {
                if let Some(f) = self.missing_fault(obs.cycle) {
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
            if status == ForceStatus::Fault {
                return Err(Fault::ForceSensorFault);
            }
            bad(SensorId::ForceSensor, "Fx", f[0], self.limits.force_max)?;
            bad(SensorId::ForceSensor, "Fy", f[1], self.limits.force_max)?;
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
            fresh: [true; 4],
            status: st.map(status),
            q: Some([0.1, 0.2]),
            qd: Some([0.0, 0.0]),
            force: Some((ForceStatus::Ok, [1.0, -1.0])),
            psd: Some([0.5, 0.5]),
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
        assert_eq!(v.command, if dry { None } else { Some(Command::Disable) });
        v.new_fault.expect("a fault")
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
            (|o| o.force = Some((ForceStatus::Ok, [0.0, 1000.0])), "Fy"),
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
        assert_eq!(assert_trips(s.observe(&o), false), Fault::ForceSensorFault);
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
}
