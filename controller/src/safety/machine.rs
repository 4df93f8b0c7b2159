//! The state machine itself ([`Safety`]): its states, what it observes each
//! cycle and what it answers ([`Observation`], [`Verdict`]), the operator's
//! requests, and the order of the checks in [`Safety::observe`]. The enable
//! sequence, the per-cycle checks and the torque limits are its parts below.

mod checks;
mod enable;
mod torque;

pub use enable::{FAULT_POWER_UP, Unmet};

use super::encoder::EncoderCheck;
use super::window::{Rejections, count_in_window};
use super::{BusFault, Fault, SafetyLimits};
use crate::wire::{Command, EcuState, EcuStatus, ForceStatus, HandleSwitch, SensorId};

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
    /// The handle's enabling switch in this cycle's ForceSensor, if fresh.
    pub handle: Option<HandleSwitch>,
    /// Image coordinates of this cycle's PsdCamera, if fresh and seen.
    pub psd: Option<[f64; 2]>,
    /// The torque this cycle's echo (JointState.TauEcho1, JointVelocity.TauEcho2) says is applied, if both are fresh.
    pub echo: Option<[f64; 2]>,
    /// The id of a master-only frame somebody else sent.
    pub foreign_master: Option<u32>,
    /// A bus error seen this cycle.
    pub bus_error: Option<BusFault>,
    /// A fault the joint backend sees at a drive (its error by the vendor's
    /// name, a silent or unexpected node): trips in every state.
    pub drive_fault: Option<crate::backend::DriveFault>,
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

/// This many bad EcuStatus frames in a row are a fault.
const STATUS_E2E_IN_ROW: u32 = 3;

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
    /// The latest handle switch (held across missing frames).
    handle: HandleSwitch,
    /// Periods since the switch last read Enabling (`None`: never).
    since_enabling: Option<u32>,
    /// Periods since the last sign of a person at the arm: the switch
    /// Enabling or |F| >= `touch_force` (`None`: never).
    since_person: Option<u32>,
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
    /// The ECU's rejection counters, and the commands lost while arming or enabled.
    rejections: Rejections,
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
            handle: HandleSwitch::Released,
            since_enabling: None,
            since_person: None,
            encoders: EncoderCheck::new(),
            last_tau: [0.0; 2],
            last_tip_speed: 0.0,
            last_status: None,
            periods_since_status: 0,
            periods_in_state: 0,
            since_reset: None,
            unmet: Unmet::NotConfirmed,
            rejections: Rejections::default(),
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

    /// The handle's enabling switch as last received.
    pub fn handle(&self) -> HandleSwitch {
        self.handle
    }

    /// Whether the force at the tip counts as a guiding hand's: the
    /// handle's switch is in its middle position now, or left it at most
    /// `enabling_grace_periods` ago. Then there is no contact check.
    pub fn guided(&self) -> bool {
        self.since_enabling
            .is_some_and(|n| n <= self.limits.enabling_grace_periods)
    }

    /// Whether a person may be at the arm: the switch held, or a force of
    /// at least `touch_force`, now or within `enabling_grace_periods`. Then
    /// the tip-speed limit applies in the robot region too.
    pub fn person_near(&self) -> bool {
        self.since_person
            .is_some_and(|n| n <= self.limits.enabling_grace_periods)
    }

    /// Count the periods since the switch was held and since a person was
    /// sensed (once per observed cycle).
    fn track_person(&mut self) {
        let tick = |n: Option<u32>| n.map(|n| n.saturating_add(1));
        let enabling = self.handle.enabling();
        let touched = self.force.is_some_and(|f| f[0].hypot(f[1]) >= self.limits.touch_force);
        self.since_enabling = if enabling { Some(0) } else { tick(self.since_enabling) };
        self.since_person = if enabling || touched {
            Some(0)
        } else {
            tick(self.since_person)
        };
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
            self.rejections.restart_window();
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
        let driving = matches!(self.state, State::Arming | State::Enabled);
        let mut status_rise = None;
        if let Some(st) = obs.status {
            status_rise = self.rejections.update(&st, obs.cycle, driving, &self.limits);
            // Motion while the ECU holds the arm with the torque off (its
            // dynamic brake): a hand or gravity moves it. Logged when it
            // begins (docs/ecu-contract.md, 5.2); not a fault of this run.
            let held = |s: &EcuStatus| matches!(s.state, EcuState::Ready | EcuState::Fault | EcuState::Estop);
            let moving_held = |s: &EcuStatus| held(s) && !s.at_rest;
            if moving_held(&st) && !self.last_status.as_ref().is_some_and(moving_held) {
                tracing::warn!(
                    cycle = obs.cycle,
                    "the arm moves while the ECU holds it with the torque off ({:?}, fault code {})",
                    st.state,
                    st.fault_code
                );
            }
            self.last_status = Some(st);
            self.periods_since_status = 0;
        } else {
            self.periods_since_status = self.periods_since_status.saturating_add(1);
        }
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
        self.handle = obs.handle.unwrap_or(self.handle);
        self.track_person();

        // Faults that count in every state.
        if let Some(id) = obs.foreign_master {
            return self.trip(Fault::ForeignMaster { id });
        }
        if let Some(b) = obs.bus_error {
            return self.trip(Fault::Bus(b));
        }
        if let Some(d) = obs.drive_fault {
            return self.trip(Fault::Drive(d));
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
    use crate::safety::test_support::{assert_trips, enabled, good, status};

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
}
