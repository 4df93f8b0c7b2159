//! The controller's side of the bus, as the tests need it: the frames a
//! controller sends (Sync, TorqueCmd, ControllerCmd), sealed and, with a key,
//! signed; and their forged variants (a wrong CRC, a wrong MAC with a right CRC).

use srx_protocol::e2e::e2e_crc;
use srx_protocol::frame::Frame;
use srx_protocol::messages::{
    ControllerCmd, ControllerCmdAckFault, ControllerCmdCommand, EcuStatusFaultCode, Sync, TorqueCmd, TorqueCmdEnable,
};
use srx_protocol::secoc::{self, Authenticator, Key};

/// The key of the keyed runs (a test key, nothing secret).
pub fn test_key() -> Key {
    Key::from_hex("000102030405060708090a0b0c0d0e0f").expect("a 16-byte hex key")
}

/// Sync for cycle `k`.
pub fn sync(k: u64) -> Frame {
    Sync::new(k as f64).expect("a cycle in range").to_frame()
}

/// TorqueCmd for cycle `k` (its AliveCounter and, with `auth`, its MAC's freshness).
pub fn torque(auth: Option<&Authenticator>, k: u64, enable: TorqueCmdEnable, tau: [f64; 2]) -> Frame {
    let mut f = TorqueCmd::new(enable, tau[0], tau[1])
        .expect("a torque in the DBC range")
        .sealed(k)
        .to_frame();
    if let Some(a) = auth {
        a.sign_frame(&secoc::TORQUE_CMD, &mut f, k as u32)
            .expect("a TorqueCmd frame");
    }
    f
}

/// ControllerCmd number `seq` (Sequence = seq mod 256, AliveCounter = seq mod 16,
/// with `auth` the MAC for freshness `seq`).
pub fn command(auth: Option<&Authenticator>, cmd: ControllerCmdCommand, seq: u64, ack: EcuStatusFaultCode) -> Frame {
    let mut f = ControllerCmd::new(cmd, (seq % 256) as f64, ControllerCmdAckFault::from_raw(ack.to_raw()))
        .expect("a command in the DBC range")
        .sealed(seq)
        .to_frame();
    if let Some(a) = auth {
        a.sign_frame(&secoc::CONTROLLER_CMD, &mut f, seq as u32)
            .expect("a ControllerCmd frame");
    }
    f
}

/// `f` with its E2E CRC broken (a bit flipped on the wire).
pub fn bad_crc(f: &Frame) -> Frame {
    let mut g = *f;
    if let Some(b) = g.data_mut().first_mut() {
        *b ^= 0x01;
    }
    g
}

/// `f` with its last byte (MAC bytes in both commands) changed and the CRC made
/// right again: what a sender without the key can forge.
pub fn bad_mac(f: &Frame) -> Frame {
    let mut g = *f;
    let id = g.id;
    let data = g.data_mut();
    if let Some(b) = data.last_mut() {
        *b ^= 0x5A;
    }
    if !data.is_empty() {
        data[0] = e2e_crc(id, data);
    }
    g
}

/// A forged copy of `f`: a wrong CRC without a key, a wrong MAC (right CRC) with one.
pub fn forged(auth: Option<&Authenticator>, f: &Frame) -> Frame {
    if auth.is_some() { bad_mac(f) } else { bad_crc(f) }
}
