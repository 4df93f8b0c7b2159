//! The `typed_decode` fuzz target's checks (fuzz/fuzz_targets/typed_decode.rs): see [`typed_decode`].

use srx_driver::codec::SignalSpec;
use srx_driver::messages::{self, DecodeError, Message};

fn check_signals(name: &str, signals: &[(&str, SignalSpec)], payload: &[u8]) {
    let mut word = [0u8; 8];
    word[..payload.len()].copy_from_slice(payload);
    for (signal, spec) in signals {
        let raw = spec.extract8(&word);
        let v = spec.decode8(&word);
        let mut again = word;
        if spec.encode8(&mut again, v).is_ok() {
            assert_eq!(
                spec.extract8(&again),
                raw,
                "{name}.{signal}: {v} encodes to other raw bits"
            );
            assert_eq!(
                again, word,
                "{name}.{signal}: re-encoding its own value changed the payload"
            );
            assert_eq!(spec.decode8(&again).to_bits(), v.to_bits());
        } else {
            // Only values outside the DBC range (raw bits the sender should
            // not use) are refused, never one inside it.
            assert!(
                spec.has_range() && (v < spec.min || v > spec.max),
                "{name}.{signal}: in-range value {v} (raw {raw}) does not encode"
            );
        }
    }
}

macro_rules! check {
    ($t:ident, $data:expr, seal) => {{
        check!($t, $data);
        if let Ok(mut m) = messages::$t::from_payload(&$data[..messages::$t::DLC]) {
            let before = m;
            let cycle = u64::from($data[8]);
            m.seal(cycle);
            assert!(m.crc_ok(), "{}: sealed but crc_ok is false", messages::$t::NAME);
            assert_eq!(m.alive_counter_raw(), cycle % 16);
            for (signal, spec) in messages::$t::SIGNALS {
                if signal != "Crc" && signal != "AliveCounter" {
                    let mut a = [0u8; 8];
                    a[..messages::$t::DLC].copy_from_slice(before.payload());
                    let mut b = [0u8; 8];
                    b[..messages::$t::DLC].copy_from_slice(m.payload());
                    assert_eq!(spec.extract8(&a), spec.extract8(&b), "seal changed {signal}");
                }
            }
        }
    }};
    ($t:ident, $data:expr) => {{
        let dlc = messages::$t::DLC;
        let m = messages::$t::from_payload(&$data[..dlc]).expect("the DBC's length decodes");
        assert_eq!(m.payload(), &$data[..dlc]);
        let f = m.to_frame();
        assert_eq!(f.id, messages::$t::ID);
        match messages::decode_frame(&f) {
            Ok(Message::$t(back)) => assert_eq!(back, m),
            other => panic!("{}: to_frame decodes as {other:?}", messages::$t::NAME),
        }
        check_signals(messages::$t::NAME, &messages::$t::SIGNALS, m.payload());
        let short = usize::from($data[8]) % 9;
        if short != dlc {
            match messages::$t::from_payload(&$data[..short]) {
                Err(DecodeError::WrongLength { id, expected, got }) => {
                    assert_eq!((id, expected, got), (messages::$t::ID, dlc, short));
                }
                other => panic!("{}: {short} bytes gave {other:?}", messages::$t::NAME),
            }
        }
    }};
}

/// The generated typed decoders (`srx_driver::messages`): every message's
/// `from_payload` on arbitrary 8 bytes. Asserts: the payload is kept as given
/// (`payload()`), `to_frame` decodes back to the same message through the
/// dispatcher; every signal's decoded value, encoded again, gives the same
/// raw bits and decodes to the same value (decode -> encode -> decode is
/// stable); a wrong length is a `WrongLength` error naming both lengths;
/// `seal` makes `crc_ok` true and changes only the CRC and alive counter.
pub fn typed_decode(data: &[u8]) {
    if data.len() < 10 {
        return;
    }
    match data[9] % 8 {
        0 => check!(ControllerCmd, data, seal),
        1 => check!(Sync, data),
        2 => check!(TorqueCmd, data, seal),
        3 => check!(JointState, data, seal),
        4 => check!(JointVelocity, data, seal),
        5 => check!(ForceSensor, data, seal),
        6 => check!(PsdCamera, data, seal),
        _ => check!(EcuStatus, data, seal),
    }
    // The dispatcher on any id and length.
    let id = u32::from(u16::from_le_bytes([data[8], data[9]]) & 0x7ff);
    let len = usize::from(data[9] >> 4).min(8);
    match messages::decode(id, &data[..len]) {
        Ok(m) => {
            assert_eq!(m.id(), id);
            assert_eq!(m.payload(), &data[..len]);
        }
        Err(DecodeError::UnknownId { id: got }) => {
            assert_eq!(got, id);
            assert!(!messages::IDS.contains(&id));
        }
        Err(DecodeError::WrongLength { expected, got, .. }) => {
            assert_eq!(got, len);
            assert_ne!(expected, len);
        }
        Err(e) => panic!("decode gave {e}"),
    }
}
