//! Golden vectors: timed frame sequences in and the frames and torques the
//! core produces, written by the core into `tests/golden/ecu-core.txt` and
//! checked against it here. A change of behaviour shows as a diff of that
//! file; a firmware author replays it on a target (docs/conformance.md,
//! "Golden vectors").
//!
//! Regenerate after a deliberate change:
//! `SRX_REGENERATE=1 cargo test -p srx-ecu-core --test it golden`.
//!
//! The format, one line each: `scenario NAME` opens a scenario (a fresh ECU
//! with the default configuration, `key` or `no key`); `t=NS rx ID [LEN]
//! BYTES` is a frame received at NS; `t=NS tick q=A,B qd=C,D valid|invalid`
//! is a tick with those encoder readings; under each, `  tx ID [LEN] BYTES`
//! is a frame the ECU sends in answer (in order) and `  torque A B` the
//! torque a tick returns (N m, 6 decimals). Text after `#` is a comment for
//! the reader: the message decoded, what the step checks.

use crate::bus;
use srx_ecu_core::{Ecu, EcuConfig, Encoders, Frames};
use srx_protocol::frame::{Frame, Timestamp};
use srx_protocol::messages::{
    self, ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand as Cmd, EcuStatusFaultCode as Code, Message,
    TorqueCmd, TorqueCmdEnable,
};
use srx_protocol::secoc::Authenticator;
use std::fmt::Write;

const MS: u64 = 1_000_000;
const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/ecu-core.txt");

/// A scenario being written: the core, the controller's counters, the text.
struct Script<'a> {
    ecu: Ecu,
    auth: Option<Authenticator>,
    now: u64,
    k: u64,
    seq: u64,
    enc: Encoders,
    text: &'a mut String,
}

fn hex(f: &Frame) -> String {
    let bytes: Vec<String> = f.data().iter().map(|b| format!("{b:02X}")).collect();
    format!("0x{:03X} [{}] {}", f.id, f.data().len(), bytes.join(" "))
}

/// What a frame is, for the reader.
fn describe(f: &Frame) -> String {
    match messages::decode(f.id, f.data()) {
        Ok(Message::Sync(m)) => format!("Sync cycle={}", m.cycle_raw()),
        Ok(Message::TorqueCmd(m)) => format!("TorqueCmd {:?} tau={},{}", m.enable(), m.tau1(), m.tau2()),
        Ok(Message::ControllerCmd(m)) => format!("ControllerCmd {:?} seq={}", m.command(), m.sequence_raw()),
        Ok(Message::EcuStatus(m)) => format!(
            "EcuStatus {:?} {:?} torque={:?} {:?} rejected crc={} counter={} limit={} state={} auth={} timeouts={}",
            m.state(),
            m.fault_code(),
            m.torque_active(),
            m.at_rest(),
            m.rejected_crc(),
            m.rejected_counter(),
            m.rejected_limit(),
            m.rejected_state(),
            m.rejected_auth(),
            m.command_timeouts()
        ),
        Ok(Message::JointState(m)) => format!("JointState tau_echo1={:.2}", m.tau_echo1()),
        Ok(Message::JointVelocity(m)) => format!("JointVelocity tau_echo2={:.2}", m.tau_echo2()),
        Ok(other) => format!("{other:?}"),
        Err(_) => "not decodable".to_string(),
    }
}

impl Script<'_> {
    fn open<'a>(text: &'a mut String, name: &str, keyed: bool, what: &str) -> Script<'a> {
        let ecu = Ecu::new(&EcuConfig::default()).expect("the default configuration");
        let (ecu, auth) = if keyed {
            (
                ecu.with_key(&bus::test_key()),
                Some(Authenticator::new(&bus::test_key())),
            )
        } else {
            (ecu, None)
        };
        let _ = writeln!(
            text,
            "\nscenario {name} {}  # {what}",
            if keyed { "key" } else { "no key" }
        );
        Script {
            ecu,
            auth,
            now: 0,
            k: 0,
            seq: 0,
            enc: Encoders::at_rest([0.1, 1.0]),
            text,
        }
    }

    fn note(&mut self, what: &str) {
        let _ = writeln!(self.text, "# {what}");
    }

    fn sent(&mut self, out: &Frames) {
        for f in out {
            let _ = writeln!(self.text, "  tx {}  # {}", hex(f), describe(f));
        }
    }

    fn rx(&mut self, f: &Frame) {
        let mut out = Frames::new();
        self.ecu.on_frame(Timestamp(self.now), f, &mut out);
        let _ = writeln!(self.text, "t={} rx {}  # {}", self.now, hex(f), describe(f));
        self.sent(&out);
    }

    fn estop(&mut self, pressed: bool) {
        let mut out = Frames::new();
        self.ecu.set_estop_input(Timestamp(self.now), pressed, &mut out);
        let _ = writeln!(
            self.text,
            "t={} estop {}",
            self.now,
            if pressed { "pressed" } else { "released" }
        );
        self.sent(&out);
    }

    fn tick(&mut self) {
        let o = self.ecu.tick(Timestamp(self.now), &self.enc);
        let e = &self.enc;
        let _ = writeln!(
            self.text,
            "t={} tick q={},{} qd={},{} {}",
            self.now,
            e.position[0],
            e.position[1],
            e.velocity[0],
            e.velocity[1],
            if e.velocity_valid { "valid" } else { "invalid" }
        );
        self.sent(&o.frames);
        let _ = writeln!(self.text, "  torque {:.6} {:.6}", o.torque[0], o.torque[1]);
    }

    /// One period passes: a tick, then the next Sync.
    fn period(&mut self) {
        self.now += MS;
        self.tick();
        self.k += 1;
        let f = bus::sync(self.k);
        self.rx(&f);
    }

    fn command_frame(&mut self, c: Cmd, ack: Code) -> Frame {
        self.seq += 1;
        bus::command(self.auth.as_ref(), c, self.seq, ack)
    }

    fn command(&mut self, c: Cmd, ack: Code) {
        let f = self.command_frame(c, ack);
        self.rx(&f);
    }

    fn torque_frame(&self, k: u64, enable: TorqueCmdEnable, tau: [f64; 2]) -> Frame {
        bus::torque(self.auth.as_ref(), k, enable, tau)
    }

    fn torque(&mut self, tau: [f64; 2]) {
        let f = self.torque_frame(self.k, TorqueCmdEnable::On, tau);
        self.rx(&f);
    }

    /// Power-up, the first Sync, the acknowledged reset and Enable.
    fn enable(&mut self) {
        self.tick();
        self.period();
        self.command(Cmd::ResetFaults, Code::PowerUp);
        self.command(Cmd::Enable, Code::None);
    }
}

/// Every scenario, written by the core.
fn generate() -> String {
    let mut text = String::from(
        "# srx-ecu-core golden vectors: frames in, frames and torques out (tests/it/golden.rs says the format).\n\
         # Generated by the core: SRX_REGENERATE=1 cargo test -p srx-ecu-core --test it golden. Do not edit.\n\
         # Configuration: EcuConfig::default() (1 ms period, 3-period watchdog, quick stop 20 rad/s^2, status every 100 ms).\n",
    );
    {
        let mut s = Script::open(
            &mut text,
            "power-up-latch",
            false,
            "the power-up latch and the acknowledged reset at rest",
        );
        s.note("power-up: Fault PowerUp, torque off");
        s.tick();
        s.period();
        s.note("Enable out of the latch: refused (RejectedState)");
        s.command(Cmd::Enable, Code::None);
        s.note("ResetFaults naming another fault: refused");
        s.command(Cmd::ResetFaults, Code::CommandTimeout);
        s.note("ResetFaults while the arm moves: refused");
        s.enc.velocity = [0.5, 0.0];
        s.now += MS / 2;
        s.tick();
        s.command(Cmd::ResetFaults, Code::PowerUp);
        s.note("at rest again: the reset is accepted (Ready), then Enable (Enabled)");
        s.enc.velocity = [0.0, 0.0];
        s.now += MS / 2;
        s.tick();
        s.command(Cmd::ResetFaults, Code::PowerUp);
        s.command(Cmd::Enable, Code::None);
        s.period();
    }
    {
        let mut s = Script::open(
            &mut text,
            "torque-commands",
            false,
            "TorqueCmd accepted, saturated, echoed; each rejection",
        );
        s.enable();
        s.note("on time: applied, saturated at torque_max_nm (80 -> 60), echoed with the next Sync");
        s.torque([80.0, -2.0]);
        s.period();
        s.note("twice in one cycle: the second is refused (RejectedCounter)");
        s.torque([1.0, 1.0]);
        s.torque([2.0, 2.0]);
        s.period();
        s.note("late (made for the previous cycle): refused (RejectedCounter)");
        let late = s.torque_frame(s.k - 1, TorqueCmdEnable::On, [3.0, 3.0]);
        s.rx(&late);
        s.note("a wrong CRC and a wrong length: refused (RejectedCrc)");
        let f = bus::bad_crc(&s.torque_frame(s.k, TorqueCmdEnable::On, [4.0, 4.0]));
        s.rx(&f);
        let short = Frame::new(TorqueCmd::ID, &[0, 1, 2]).expect("a 3-byte frame");
        s.rx(&short);
        s.note("Enable Off: zero torque, the watchdog fed");
        let off = s.torque_frame(s.k, TorqueCmdEnable::Off, [0.0, 0.0]);
        s.rx(&off);
        s.tick();
        s.period();
        s.note("beyond the command limit: refused (RejectedLimit) and a stop: QuickStop TorqueLimit, at rest Fault at once");
        s.torque([101.0, 0.0]);
        s.tick();
        s.period();
        s.note("Disable in Fault: ignored; a TorqueCmd with Enable On is refused (RejectedState)");
        s.command(Cmd::Disable, Code::None);
        s.period();
        s.torque([1.0, 0.0]);
        s.tick();
    }
    {
        let mut s = Script::open(
            &mut text,
            "command-rejections",
            false,
            "ControllerCmd checks in the contract's order",
        );
        s.tick();
        s.period();
        s.note("a wrong CRC: RejectedCrc");
        let f = s.command_frame(Cmd::ResetFaults, Code::PowerUp);
        s.rx(&bus::bad_crc(&f));
        s.note("Mac != 0 without a key: RejectedCrc");
        let f = s.command_frame(Cmd::ResetFaults, Code::PowerUp);
        s.rx(&bus::bad_mac(&f));
        s.note("an AliveCounter that is not Sequence mod 16: RejectedCounter");
        s.seq += 1;
        // Sequence = seq, sealed (AliveCounter, CRC) for seq + 1: the CRC right, the counter wrong.
        let f = ControllerCmd::new(
            Cmd::ResetFaults,
            s.seq as f64,
            ControllerCmdAckFault::from_raw(Code::PowerUp.to_raw()),
        )
        .expect("a command in range")
        .sealed(s.seq + 1)
        .to_frame();
        s.rx(&f);
        s.note("the right reset, then the same frame again: the repeat is dropped (no change, no count)");
        let f = s.command_frame(Cmd::ResetFaults, Code::PowerUp);
        s.rx(&f);
        s.rx(&f);
        s.period();
    }
    {
        let mut s = Script::open(
            &mut text,
            "watchdog-quick-stop",
            false,
            "3 periods without a TorqueCmd: SS1 braking, then Fault",
        );
        s.enable();
        s.torque([1.0, 0.0]);
        s.enc.velocity = [1.0, -0.5];
        s.note("two periods without a command: still Enabled");
        s.period();
        s.period();
        s.note("the third: the watchdog fires, QuickStop CommandTimeout, braking on the ECU's encoders");
        s.period();
        for _ in 0..4 {
            s.now += 10 * MS;
            s.tick();
        }
        s.note("the arm at rest after T_stop = 1 / 20 = 50 ms: torque off, Fault CommandTimeout");
        s.enc.velocity = [0.0, 0.0];
        s.now += 10 * MS;
        s.tick();
        s.period();
        s.note("a hand moves the held arm: motion while stopped, reported at once (Moving); then at rest again");
        s.enc.velocity = [0.3, 0.0];
        s.now += MS;
        s.tick();
        s.enc.velocity = [0.0, 0.0];
        s.now += MS;
        s.tick();
        s.note("the acknowledged reset at rest ends the latch");
        s.command(Cmd::ResetFaults, Code::CommandTimeout);
        s.command(Cmd::Enable, Code::None);
        s.period();
    }
    {
        let mut s = Script::open(
            &mut text,
            "emergency-stop",
            false,
            "QuickStop then EmergencyStop: braking, then Estop (first cause kept)",
        );
        s.enable();
        s.torque([2.0, 1.0]);
        s.enc.velocity = [0.4, 0.0];
        s.tick();
        s.command(Cmd::QuickStop, Code::None);
        s.now += 5 * MS;
        s.tick();
        s.command(Cmd::EmergencyStop, Code::None);
        s.enc.velocity = [0.0, 0.0];
        s.now += 20 * MS;
        s.tick();
        s.note("the reset must name the first cause (ControllerStop)");
        s.command(Cmd::ResetFaults, Code::EmergencyStop);
        s.command(Cmd::ResetFaults, Code::ControllerStop);
        s.period();
    }
    {
        let mut s = Script::open(
            &mut text,
            "hardware-estop",
            false,
            "the E-stop input: torque off at once, no reset while pressed",
        );
        s.enable();
        s.torque([3.0, -1.0]);
        s.tick();
        s.note("pressed: Estop EmergencyStop, torque off at once (STO, no braking)");
        s.estop(true);
        s.tick();
        s.note("a reset while still pressed: refused (RejectedState)");
        s.command(Cmd::ResetFaults, Code::EmergencyStop);
        s.note("released: still latched until the acknowledged reset");
        s.estop(false);
        s.period();
        s.command(Cmd::ResetFaults, Code::EmergencyStop);
        s.tick();
    }
    {
        let mut s = Script::open(
            &mut text,
            "keyed",
            true,
            "with a key: the MAC on both commands, replays refused",
        );
        s.enable();
        s.torque([1.0, 2.0]);
        s.tick();
        s.period();
        s.note("a forged TorqueCmd (wrong MAC, right CRC): RejectedAuth");
        let f = bus::bad_mac(&s.torque_frame(s.k, TorqueCmdEnable::On, [9.0, 9.0]));
        s.rx(&f);
        s.note("a forged and a replayed ControllerCmd: RejectedAuth, no change");
        let f = s.command_frame(Cmd::Disable, Code::None);
        s.rx(&bus::bad_mac(&f));
        let old = bus::command(s.auth.as_ref(), Cmd::Enable, s.seq - 1, Code::None);
        s.rx(&old);
        s.tick();
        s.note("the right Disable: Ready, the status reports the rejections");
        s.command(Cmd::Disable, Code::None);
        s.tick();
    }
    text
}

#[test]
fn the_core_produces_the_golden_vectors() {
    let text = generate();
    if std::env::var_os("SRX_REGENERATE").is_some() {
        std::fs::write(GOLDEN, &text).expect("tests/golden/ecu-core.txt written");
        return;
    }
    let want = std::fs::read_to_string(GOLDEN).expect("tests/golden/ecu-core.txt (SRX_REGENERATE=1 to write it)");
    if want != text {
        let first = want
            .lines()
            .zip(text.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(want.lines().count().min(text.lines().count()));
        panic!(
            "the core's output differs from tests/golden/ecu-core.txt at line {}:\n  golden: {:?}\n  core:   {:?}\n\
             (a deliberate change: SRX_REGENERATE=1 cargo test -p srx-ecu-core --test it golden)",
            first + 1,
            want.lines().nth(first),
            text.lines().nth(first)
        );
    }
}

#[test]
fn the_golden_file_covers_every_rejection_and_stop() {
    let text = std::fs::read_to_string(GOLDEN).expect("tests/golden/ecu-core.txt");
    for needle in [
        "Fault PowerUp",
        "Enabled None",
        "QuickStop CommandTimeout",
        "Fault CommandTimeout",
        "Estop ControllerStop",
        "Estop EmergencyStop",
        "torque 60.000000 -2.000000",
        "scenario keyed key",
    ] {
        assert!(text.contains(needle), "the golden vectors never show {needle:?}");
    }
    // Every rejection counter and the watchdog's reported above zero somewhere.
    for counter in ["crc", "counter", "limit", "state", "auth", "timeouts"] {
        let key = format!(" {counter}=");
        let counted = text.lines().filter(|l| l.contains("# EcuStatus")).any(|l| {
            l.split(key.as_str())
                .nth(1)
                .and_then(|rest| rest.split(' ').next())
                .and_then(|n| n.parse::<f64>().ok())
                .is_some_and(|n| n > 0.0)
        });
        assert!(counted, "no EcuStatus in the golden vectors reports a {counter} count");
    }
}
