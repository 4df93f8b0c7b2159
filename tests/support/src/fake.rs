//! Test doubles of the period loop's surroundings: a law with a constant
//! torque, a scripted ECU and a bus whose other side is that ECU.
//!
//! [`FakeEcu`] answers every `Sync(k)` with cycle k's five sample frames
//! (from [`crate::frames`], contract A's layout; the torque echo echoes the last
//! torque it accepted while Enabled) and a sealed `EcuStatus`, follows
//! protected `ControllerCmd` Enable/Disable/ResetFaults/QuickStop/EmergencyStop
//! (a simplified ECU: no braking, a stop latches at once), and misbehaves
//! as its [`EcuScript`] says.
//! [`FakeBus`] puts it behind [`Bus`] in the controller's own thread; on a
//! real bus (the memory bus) call [`FakeEcu::on_frame`] from the ECU's
//! thread. Neither allocates per cycle (the cycle_noalloc test runs on them).

use crate::frames;
use srx_controller::cycle::{ControlLaw, CycleInputs, CycleOutput};
use srx_controller::wire::{self, EcuState, ForceStatus, SensorId};
use srx_driver::bus::{Bus, BusError};
use srx_driver::frame::{Frame, TimedFrame, Timestamp};
use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// A law with a constant torque that counts its calls, can raise a stop flag
/// after some calls and can keep what it saw.
#[derive(Debug, Default)]
pub struct FakeLaw {
    /// The torque it commands every cycle \[N m\].
    pub tau: [f64; 2],
    /// How often `update` ran.
    pub calls: u64,
    /// After this many calls, set the flag (the loop's stop request).
    pub stop_after: Option<(u64, Arc<AtomicBool>)>,
    /// The inputs of every call, when [`Self::recording`].
    pub seen: Vec<CycleInputs>,
    /// Take this long in every call from this cycle on (a law that cannot keep up).
    pub slow: Option<(u64, std::time::Duration)>,
    record: bool,
}

impl FakeLaw {
    /// Commands `tau`; keeps nothing (allocates nothing).
    pub fn new(tau: [f64; 2]) -> Self {
        FakeLaw {
            tau,
            ..FakeLaw::default()
        }
    }

    /// Also keep every cycle's inputs in [`Self::seen`].
    pub fn recording(mut self) -> Self {
        self.record = true;
        self
    }
}

impl ControlLaw for FakeLaw {
    fn update(&mut self, inp: &CycleInputs) -> CycleOutput {
        self.calls += 1;
        if self.record {
            self.seen.push(*inp);
        }
        if let Some((n, flag)) = &self.stop_after
            && self.calls >= *n
        {
            flag.store(true, Ordering::Relaxed);
        }
        if let Some((from, d)) = self.slow
            && inp.cycle >= from
        {
            std::thread::sleep(d);
        }
        CycleOutput {
            tau: self.tau,
            ..CycleOutput::default()
        }
    }
}

/// Which cycles a script step applies to.
pub type CyclePredicate = fn(u64) -> bool;

/// What the fake ECU does wrong, cycle by cycle (default: nothing).
#[derive(Clone, Copy, Debug, Default)]
pub struct EcuScript {
    /// Stop answering Sync from this cycle on.
    pub silent_from: Option<u64>,
    /// Flip a payload bit of this id's frame in the cycles where `pred(k)` holds.
    pub corrupt: Option<(SensorId, CyclePredicate)>,
    /// Put a TorqueCmd of somebody else on the bus in this cycle.
    pub spoof_at: Option<u64>,
    /// Report Fault (code 1, command timeout) from this cycle on.
    pub ecu_fault_at: Option<u64>,
    /// Never report Ready.
    pub never_ready: bool,
    /// Start latched in Fault with this fault code (a ResetFaults that
    /// acknowledges it, at rest, makes it Ready); `None`: start Ready.
    pub latched: Option<u8>,
    /// The force sensor reports this status (default Ok).
    pub force_status: Option<ForceStatus>,
    /// Report AtRest = 0 (the arm moves, by the ECU's judgement).
    pub not_at_rest: bool,
    /// From this cycle on the echo is off by this torque \[N m\].
    pub echo_offset: Option<(u64, [f64; 2])>,
    /// From this cycle on, each EcuStatus reports one more rejected TorqueCmd (RejectedCrc).
    pub reject_from: Option<u64>,
}

/// What the fake ECU's sensors read in one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Readings {
    /// Joint angles \[rad\].
    pub q: [f64; 2],
    /// Joint velocities \[rad/s\].
    pub qd: [f64; 2],
    /// Force sensor \[N\] (status Ok).
    pub force: [f64; 2],
    /// PSD spot \[V\] and intensity \[%\]; `None`: not seen.
    pub psd: Option<([f64; 2], f64)>,
}

/// A scripted ECU: frames from the controller in, its answers out.
#[derive(Clone, Debug)]
pub struct FakeEcu {
    /// What goes wrong.
    pub script: EcuScript,
    /// Its state (what `EcuStatus` reports unless `never_ready`).
    pub state: EcuState,
    /// The sensors, as a function of the cycle.
    pub sensors: fn(u64) -> Readings,
    /// The last Sync's cycle.
    pub cycle: u64,
    /// How many Syncs it answered.
    pub answered: u64,
    /// Its fault code.
    pub fault_code: u8,
    /// The torque it applies (echoed in JointState/JointVelocity TauEcho) \[N m\].
    pub applied: [f64; 2],
    /// Every ControllerCmd it accepted: (command, sequence, AckFault).
    pub commands: Vec<(u8, u8, u8)>,
    status_counter: u8,
    rejected_crc: u8,
}

impl FakeEcu {
    /// A Ready ECU whose sensors read `sensors(k)` in cycle k.
    pub fn new(sensors: fn(u64) -> Readings) -> Self {
        FakeEcu {
            script: EcuScript::default(),
            state: EcuState::Ready,
            sensors,
            cycle: 0,
            answered: 0,
            fault_code: 0,
            applied: [0.0; 2],
            commands: Vec::with_capacity(16),
            status_counter: 0,
            rejected_crc: 0,
        }
    }

    /// The same ECU misbehaving as `script` says.
    pub fn with_script(mut self, script: EcuScript) -> Self {
        self.script = script;
        if let Some(code) = script.latched {
            self.state = EcuState::Fault;
            self.fault_code = code;
        }
        self
    }

    /// React to one frame from the controller, sending answers to `out`:
    /// Sync(k) gets cycle k's frames; a protected ControllerCmd changes the
    /// state (Enable from Ready, Disable from Enabled, ResetFaults with the
    /// right AckFault, QuickStop and EmergencyStop latch at once); a
    /// TorqueCmd for the cycle sets the echoed torque while Enabled.
    pub fn on_frame(&mut self, frame: &Frame, out: &mut impl FnMut(Frame)) {
        if let Some(k) = frames::decode_sync(frame) {
            self.answer(k as u64, out);
        } else if let Some(c) = frames::decode_controller_cmd_full(frame) {
            if self.commands.len() < self.commands.capacity() {
                self.commands.push((c.command, c.sequence, c.ack_fault));
            }
            match (c.command, self.state) {
                (1, EcuState::Ready) if !self.script.not_at_rest => self.state = EcuState::Enabled,
                (2, EcuState::Enabled) => {
                    self.state = EcuState::Ready;
                    self.applied = [0.0; 2];
                }
                (3, EcuState::Fault | EcuState::Estop)
                    if c.ack_fault == self.fault_code && !self.script.not_at_rest =>
                {
                    self.state = EcuState::Ready;
                    self.fault_code = 0;
                }
                (4, _) => {
                    self.state = EcuState::Estop;
                    self.applied = [0.0; 2];
                    if self.fault_code == 0 {
                        self.fault_code = 6;
                    }
                }
                (5, EcuState::Enabled) => {
                    self.state = EcuState::Fault;
                    self.fault_code = 9;
                    self.applied = [0.0; 2];
                }
                _ => {}
            }
        } else if let Some((counter, enable, tau, crc_ok)) = frames::decode_torque_cmd(frame)
            && crc_ok
            && u64::from(counter) == self.cycle % 16
            && self.state == EcuState::Enabled
        {
            self.applied = if enable { tau } else { [0.0; 2] };
        }
    }

    fn answer(&mut self, k: u64, out: &mut impl FnMut(Frame)) {
        self.cycle = k;
        if self.script.silent_from.is_some_and(|s| k >= s) {
            return;
        }
        if self.script.ecu_fault_at.is_some_and(|s| k >= s) && self.state != EcuState::Fault {
            self.state = EcuState::Fault;
            self.fault_code = 1;
            self.applied = [0.0; 2];
        }
        let r = (self.sensors)(k);
        let (seen, x, intensity) = match r.psd {
            Some((x, i)) => (true, x, i),
            None => (false, [0.0, 0.0], 0.0),
        };
        let mut echo = self.applied;
        if let Some((from, off)) = self.script.echo_offset
            && k >= from
        {
            echo = [echo[0] + off[0], echo[1] + off[1]];
        }
        let force_status = self.script.force_status.unwrap_or(ForceStatus::Ok);
        // In SensorId index order.
        let mut sensor_frames = [
            frames::joint_state_echo(k, r.q, echo[0]).expect("q in range"),
            frames::joint_velocity_echo(k, r.qd, echo[1]).expect("qd in range"),
            frames::force_sensor(k, force_status, r.force).expect("force in range"),
            frames::psd_camera(k, seen, x, intensity).expect("spot in range"),
        ];
        if let Some((id, pred)) = self.script.corrupt
            && pred(k)
        {
            let f = &mut sensor_frames[id.index()];
            let mut d = [0u8; 8];
            let n = f.data().len();
            d[..n].copy_from_slice(f.data());
            d[3] ^= 0x04;
            *f = Frame::new(f.id, &d[..n]).expect("same length");
        }
        // In the ECU's bus order: JointState, JointVelocity, ForceSensor, PsdCamera.
        for f in sensor_frames {
            out(f);
        }
        let state = if self.script.never_ready {
            EcuState::Init
        } else {
            self.state
        };
        if self.script.reject_from.is_some_and(|s| k >= s) {
            self.rejected_crc = self.rejected_crc.saturating_add(1);
        }
        out(frames::ecu_status_full(&frames::StatusFields {
            state,
            fault_code: self.fault_code,
            counter: self.status_counter,
            torque_active: self.applied != [0.0; 2],
            at_rest: !self.script.not_at_rest,
            rejected: [self.rejected_crc, 0, 0, 0],
            command_timeouts: 0,
        }));
        self.status_counter = self.status_counter.wrapping_add(1);
        if self.script.spoof_at == Some(k) {
            out(wire::torque_cmd(k, true, [5.0, 5.0]).expect("in range"));
        }
        self.answered += 1;
    }
}

/// A bus whose other side is a [`FakeEcu`]; its clock is the ECU's last
/// cycle times 2 ms.
#[derive(Debug)]
pub struct FakeBus {
    /// The ECU on the other side.
    pub ecu: FakeEcu,
    /// recv fails with bus-off in this cycle.
    pub bus_off_at: Option<u64>,
    /// What the controller sent, when [`Self::recording`].
    pub sent: Vec<Frame>,
    record: bool,
    rx: VecDeque<Frame>,
}

impl FakeBus {
    /// A bus to `ecu`; keeps nothing of what is sent (allocates nothing per cycle).
    pub fn new(ecu: FakeEcu) -> Self {
        FakeBus {
            ecu,
            bus_off_at: None,
            sent: Vec::new(),
            record: false,
            rx: VecDeque::with_capacity(256),
        }
    }

    /// Also keep every frame sent in [`Self::sent`].
    pub fn recording(mut self) -> Self {
        self.record = true;
        self
    }
}

impl Bus for FakeBus {
    fn send(&mut self, frame: &Frame) -> Result<(), BusError> {
        if self.record {
            self.sent.push(*frame);
        }
        let rx = &mut self.rx;
        self.ecu.on_frame(frame, &mut |f| rx.push_back(f));
        Ok(())
    }
    fn recv(&mut self, _timeout: Duration) -> Result<Option<TimedFrame>, BusError> {
        if self.bus_off_at == Some(self.ecu.cycle) {
            return Err(BusError::BusOff { iface: "fake".into() });
        }
        Ok(self.rx.pop_front().map(|frame| TimedFrame { t: self.now(), frame }))
    }
    fn name(&self) -> &str {
        "fake"
    }
    fn now(&self) -> Timestamp {
        Timestamp(self.ecu.cycle * 2_000_000)
    }
}
