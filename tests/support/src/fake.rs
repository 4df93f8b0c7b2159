//! Test doubles of the period loop's surroundings: a law with a constant
//! torque, a scripted ECU and a bus whose other side is that ECU.
//!
//! [`FakeEcu`] answers every `Sync(k)` with cycle k's four sensor frames
//! (from [`crate::frames`], contract A's layout) and an `EcuStatus`, follows
//! `ControllerCmd` Enable/Disable, and misbehaves as its [`EcuScript`] says.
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
    status_counter: u8,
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
            status_counter: 0,
        }
    }

    /// The same ECU misbehaving as `script` says.
    pub fn with_script(mut self, script: EcuScript) -> Self {
        self.script = script;
        self
    }

    /// React to one frame from the controller, sending answers to `out`:
    /// Sync(k) gets cycle k's frames, Enable/Disable change the state (not
    /// out of Fault).
    pub fn on_frame(&mut self, frame: &Frame, out: &mut impl FnMut(Frame)) {
        if let Some(k) = frames::decode_sync(frame) {
            self.answer(k as u64, out);
        } else if let Some((cmd, _)) = frames::decode_controller_cmd(frame)
            && self.state != EcuState::Fault
        {
            match cmd {
                1 => self.state = EcuState::Enabled,
                2 => self.state = EcuState::Ready,
                _ => {}
            }
        }
    }

    fn answer(&mut self, k: u64, out: &mut impl FnMut(Frame)) {
        self.cycle = k;
        if self.script.silent_from.is_some_and(|s| k >= s) {
            return;
        }
        if self.script.ecu_fault_at.is_some_and(|s| k >= s) {
            self.state = EcuState::Fault;
        }
        let r = (self.sensors)(k);
        let (seen, x, intensity) = match r.psd {
            Some((x, i)) => (true, x, i),
            None => (false, [0.0, 0.0], 0.0),
        };
        let mut sensor_frames = [
            frames::joint_state(k, r.q).expect("q in range"),
            frames::joint_velocity(k, r.qd).expect("qd in range"),
            frames::force_sensor(k, ForceStatus::Ok, r.force).expect("force in range"),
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
        for f in sensor_frames {
            out(f);
        }
        let state = if self.script.never_ready {
            EcuState::Init
        } else {
            self.state
        };
        let code = if state == EcuState::Fault { 1 } else { 0 };
        out(frames::ecu_status(state, code, self.status_counter));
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
