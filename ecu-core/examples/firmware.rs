//! The main loop an arm's firmware writes around srx-ecu-core, over the
//! `embedded-can` traits and a small HAL trait, with a mock board so it builds
//! and runs here: `cargo run -p srx-ecu-core --example firmware` prints what
//! the ECU did (power-up, reset, enable, torque, the watchdog's quick stop,
//! the hardware E-stop). `ecu-core/README.md` ("On a board") says what a real
//! board needs behind each call.
//!
//! What a firmware author keeps: [`Hal`], [`Firmware`] and its
//! [`Firmware::step`], and the two frame conversions. What they replace: the
//! `mock` module (their board's drivers) and `main` (their reset handler and
//! interrupt setup).
//!
//! It keeps the core's deny list: no unwrap, expect, panic or indexing.

#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)]

use embedded_can::{Frame as CanFrame, Id, StandardId};
use srx_ecu_core::{BusState, Ecu, EcuConfig, Encoders, Frames};
use srx_protocol::frame::{Frame, Timestamp};
use srx_protocol::messages::EcuStatusState;

/// What the firmware needs of its board besides the CAN controller.
pub trait Hal {
    /// The ECU's own monotonic clock \[ns\]: a hardware timer, independent of
    /// the bus (the watchdog runs on it).
    fn now(&mut self) -> Timestamp;
    /// The joint encoders: angles, the velocity estimate and whether it is valid.
    fn encoders(&mut self) -> Encoders;
    /// The hardware E-stop input (the STO chain has already cut the
    /// amplifiers in hardware when it reads pressed).
    fn estop_pressed(&mut self) -> bool;
    /// The CAN controller's state (error active, passive, bus-off) from its
    /// status register or error interrupt.
    fn bus_state(&mut self) -> BusState;
    /// The amplifiers' enable (the software side of the STO line): off means
    /// no torque whatever `set_torque` said.
    fn set_amplifier_enable(&mut self, on: bool);
    /// The motor torque to apply until the next call \[N m\].
    fn set_torque(&mut self, tau: [f64; 2]);
}

/// A received `embedded-can` frame as the core's frame (standard ids, data
/// frames: anything else is not the contract's and is dropped).
pub fn to_core<F: CanFrame>(f: &F) -> Option<Frame> {
    match f.id() {
        Id::Standard(id) if f.is_data_frame() => Frame::new(u32::from(id.as_raw()), f.data()).ok(),
        _ => None,
    }
}

/// A core frame as the CAN driver's frame type.
pub fn from_core<F: CanFrame>(f: &Frame) -> Option<F> {
    let id = StandardId::new(u16::try_from(f.id).ok()?)?;
    F::new(id, f.data())
}

/// What one pass of the loop did (for a log; a firmware may drop it).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pass {
    /// Frames received and handed to the core.
    pub received: usize,
    /// Frames sent.
    pub sent: usize,
    /// Frames that found no room in the CAN controller's mailboxes.
    pub tx_dropped: usize,
    /// The torque applied.
    pub torque: [f64; 2],
    /// Whether the amplifiers are enabled.
    pub amplifier_on: bool,
}

/// The firmware: the core, the CAN controller, the board.
pub struct Firmware<C, H> {
    pub ecu: Ecu,
    pub can: C,
    pub hal: H,
}

impl<C, H> Firmware<C, H>
where
    C: embedded_can::nb::Can,
    H: Hal,
{
    /// One pass of the main loop: call it from the control timer's interrupt
    /// (or a loop woken by it) at least once per period, and more often for
    /// a smoother quick stop. It never blocks and allocates nothing.
    pub fn step(&mut self) -> Pass {
        let mut pass = Pass::default();
        let now = self.hal.now();
        let mut out = Frames::new();
        // 1. Every frame received since the last pass (the receive interrupt
        //    or DMA filled the controller's FIFO), in order, at this time.
        while let Ok(rx) = self.can.receive() {
            if let Some(f) = to_core(&rx) {
                self.ecu.on_frame(now, &f, &mut out);
                pass.received += 1;
                self.send(&mut out, &mut pass);
            }
        }
        // 2. The hardware E-stop input.
        let estop = self.hal.estop_pressed();
        self.ecu.set_estop_input(now, estop, &mut out);
        //    The CAN controller's state: bus-off is a stop on the ECU's own.
        let bus = self.hal.bus_state();
        self.ecu.on_bus_state(now, bus, &mut out);
        // 3. Time passes on the ECU's clock with the encoders just read: the
        //    watchdog, the quick stop, the status schedule.
        let enc = self.hal.encoders();
        let output = self.ecu.tick(now, &enc);
        for f in &output.frames {
            let _ = out.push(*f);
        }
        // 4. The torque, and the STO line's software side: amplifiers on only
        //    while the core may apply torque and the E-stop is released.
        let may_torque = matches!(self.ecu.state(), EcuStatusState::Enabled | EcuStatusState::QuickStop);
        pass.amplifier_on = may_torque && !estop;
        pass.torque = if pass.amplifier_on { output.torque } else { [0.0; 2] };
        self.hal.set_amplifier_enable(pass.amplifier_on);
        self.hal.set_torque(pass.torque);
        // 5. The frames due.
        self.send(&mut out, &mut pass);
        pass
    }

    fn send(&mut self, out: &mut Frames, pass: &mut Pass) {
        for f in out.iter() {
            let Some(tx) = from_core::<C::Frame>(f) else {
                continue;
            };
            match self.can.transmit(&tx) {
                Ok(_) => pass.sent += 1,
                // All mailboxes busy: a board with a TX queue keeps it; this
                // one counts it (EcuStatus goes out again on its period).
                Err(_) => pass.tx_dropped += 1,
            }
        }
        out.clear();
    }
}

/// A mock board and bus: a scripted controller, a one-joint-pair arm, a clock.
pub mod mock {
    use super::Hal;
    use srx_ecu_core::{BusState, Encoders};
    use srx_protocol::frame::{Frame, Timestamp};
    use srx_protocol::messages::{
        ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand, EcuStatus, Sync, TorqueCmd, TorqueCmdEnable,
    };
    use std::collections::VecDeque;

    /// An `embedded-can` frame of the mock controller.
    #[derive(Clone, Debug, PartialEq)]
    pub struct MockFrame {
        id: embedded_can::Id,
        data: Vec<u8>,
    }

    impl embedded_can::Frame for MockFrame {
        fn new(id: impl Into<embedded_can::Id>, data: &[u8]) -> Option<Self> {
            (data.len() <= 8).then(|| MockFrame {
                id: id.into(),
                data: data.to_vec(),
            })
        }
        fn new_remote(_id: impl Into<embedded_can::Id>, _dlc: usize) -> Option<Self> {
            None
        }
        fn is_extended(&self) -> bool {
            matches!(self.id, embedded_can::Id::Extended(_))
        }
        fn is_remote_frame(&self) -> bool {
            false
        }
        fn id(&self) -> embedded_can::Id {
            self.id
        }
        fn dlc(&self) -> usize {
            self.data.len()
        }
        fn data(&self) -> &[u8] {
            &self.data
        }
    }

    /// The CAN controller: what the controller sent, what the ECU sent.
    #[derive(Default)]
    pub struct MockCan {
        pub rx: VecDeque<MockFrame>,
        pub tx: Vec<MockFrame>,
    }

    impl embedded_can::nb::Can for MockCan {
        type Frame = MockFrame;
        type Error = embedded_can::ErrorKind;
        fn transmit(&mut self, frame: &MockFrame) -> nb::Result<Option<MockFrame>, Self::Error> {
            self.tx.push(frame.clone());
            Ok(None)
        }
        fn receive(&mut self) -> nb::Result<MockFrame, Self::Error> {
            self.rx.pop_front().ok_or(nb::Error::WouldBlock)
        }
    }

    /// The board: a clock, an arm that the torque accelerates, an E-stop.
    pub struct MockBoard {
        pub now_ns: u64,
        pub q: [f64; 2],
        pub qd: [f64; 2],
        pub estop: bool,
        pub bus_off: bool,
        pub amplifier_on: bool,
        pub torque: [f64; 2],
        /// Joint inertias \[kg m^2\].
        inertia: [f64; 2],
    }

    impl Default for MockBoard {
        fn default() -> Self {
            MockBoard::new()
        }
    }

    impl MockBoard {
        pub fn new() -> MockBoard {
            MockBoard {
                now_ns: 0,
                q: [0.1, 1.0],
                qd: [0.0; 2],
                estop: false,
                bus_off: false,
                amplifier_on: false,
                torque: [0.0; 2],
                inertia: [0.5, 0.2],
            }
        }

        /// The arm moves for `dt_ns` under the torque applied.
        pub fn advance(&mut self, dt_ns: u64) {
            let dt = dt_ns as f64 * 1e-9;
            for ((q, qd), (tau, j)) in self
                .q
                .iter_mut()
                .zip(&mut self.qd)
                .zip(self.torque.iter().zip(self.inertia))
            {
                *qd += tau / j * dt;
                *q += *qd * dt;
            }
            self.now_ns += dt_ns;
        }
    }

    impl Hal for MockBoard {
        fn now(&mut self) -> Timestamp {
            Timestamp(self.now_ns)
        }
        fn encoders(&mut self) -> Encoders {
            Encoders {
                position: self.q,
                velocity: self.qd,
                velocity_valid: true,
                position_valid: true,
            }
        }
        fn estop_pressed(&mut self) -> bool {
            self.estop
        }
        fn bus_state(&mut self) -> BusState {
            if self.bus_off { BusState::Off } else { BusState::Active }
        }
        fn set_amplifier_enable(&mut self, on: bool) {
            self.amplifier_on = on;
        }
        fn set_torque(&mut self, tau: [f64; 2]) {
            self.torque = tau;
        }
    }

    /// The controller's frame for cycle `k` of the script.
    pub fn controller_frames(k: u64, last_status: Option<&EcuStatus>) -> Vec<Frame> {
        let mut v = Vec::new();
        if let Ok(s) = Sync::new(k as f64) {
            v.push(s.to_frame());
        }
        let cmd = |c, seq: u64, ack| {
            ControllerCmd::new(c, seq as f64, ControllerCmdAckFault::from_raw(ack))
                .ok()
                .map(|m| m.sealed(seq).to_frame())
        };
        match k {
            2 => {
                let ack = last_status.map_or(0, |s| s.fault_code().to_raw());
                v.extend(cmd(ControllerCmdCommand::ResetFaults, 1, ack));
            }
            3 => v.extend(cmd(ControllerCmdCommand::Enable, 2, 0)),
            // Torque for 40 cycles, then the controller falls silent.
            4..=43 => {
                if let Ok(t) = TorqueCmd::new(TorqueCmdEnable::On, 10.0, -2.0) {
                    v.push(t.sealed(k).to_frame());
                }
            }
            _ => {}
        }
        v
    }
}

/// Runs the mock board for `cycles` periods and returns the log it prints.
pub fn run(cycles: u64) -> String {
    use embedded_can::Frame as _;
    use srx_protocol::messages::EcuStatus;
    use std::fmt::Write;

    let cfg = EcuConfig::default();
    let mut log = String::new();
    let Ok(ecu) = Ecu::new(&cfg) else {
        return "the default configuration was refused".into();
    };
    let mut fw = Firmware {
        ecu,
        can: mock::MockCan::default(),
        hal: mock::MockBoard::new(),
    };
    let mut last = (fw.ecu.state(), fw.ecu.fault());
    let mut last_status: Option<EcuStatus> = None;
    let mut sent_total = 0;
    let mut received_total = 0;
    let mut peak_brake = 0.0_f64;
    for k in 1..=cycles {
        // The E-stop is pressed late in the run.
        fw.hal.estop = k >= cycles.saturating_sub(5);
        for f in mock::controller_frames(k, last_status.as_ref()) {
            if let Some(m) = from_core::<mock::MockFrame>(&f) {
                fw.can.rx.push_back(m);
            }
        }
        // Two passes per period: on the Sync, and half a period later.
        for _ in 0..2 {
            let pass = fw.step();
            sent_total += pass.sent;
            received_total += pass.received;
            if fw.ecu.state() == EcuStatusState::QuickStop {
                peak_brake = peak_brake.max(pass.torque[0].abs());
            }
            fw.hal.advance(cfg.period_ns / 2);
        }
        for f in fw.can.tx.drain(..) {
            if let Some(core) = to_core(&f)
                && core.id == EcuStatus::ID
            {
                last_status = EcuStatus::from_frame(&core).ok();
            }
            let _ = f.dlc();
        }
        let now = (fw.ecu.state(), fw.ecu.fault());
        if now != last {
            let _ = writeln!(
                log,
                "cycle {k:3}: {:?} -> {:?} ({:?}), torque [{:.2}, {:.2}] N m, amplifiers {}, qd [{:.3}, {:.3}] rad/s",
                last.0,
                now.0,
                now.1,
                fw.hal.torque[0],
                fw.hal.torque[1],
                if fw.hal.amplifier_on { "on" } else { "off" },
                fw.hal.qd[0],
                fw.hal.qd[1]
            );
            last = now;
        }
    }
    let c = fw.ecu.counters();
    let _ = writeln!(
        log,
        "done: {cycles} cycles, {received_total} frames received, {sent_total} sent; peak braking torque {peak_brake:.2} N m; \
         command timeouts {}, rejected state {}; final {:?} {:?}, amplifiers {}",
        c.command_timeouts,
        c.rejected_state,
        fw.ecu.state(),
        fw.ecu.fault(),
        if fw.hal.amplifier_on { "on" } else { "off" }
    );
    log
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    print!("{}", run(120));
}
