//! The `dbc_decode` fuzz target's checks (fuzz/fuzz_targets/dbc_decode.rs): see [`dbc_decode`].

use srx_driver::dbc::{Database, Lookup};
use srx_driver::frame::{CANFD_MAX_LEN, Frame};
use srx_driver::messages;
use std::sync::LazyLock;

static SRX: LazyLock<Database> = LazyLock::new(|| Database::parse(srx_driver::SRX4CH_DBC).expect("shipped DBC loads"));
static MOTOROLA: LazyLock<Database> = LazyLock::new(|| {
    Database::parse(include_str!("../../dbc-tool/tests/data/motorola_float.dbc")).expect("test DBC loads")
});

/// The run-time (DBC-driven) decoder on arbitrary frames, with the shipped
/// protocol and a Motorola/float test DBC. Asserts: a frame of a known id and
/// the DBC's length decodes; raw values stay inside their bits; the physical
/// value is raw * factor + offset; labels come from the value table; for the
/// shipped protocol, every signal agrees with the generated typed decoder,
/// and a value that encodes gives back the raw value it came from.
pub fn dbc_decode(data: &[u8]) {
    if data.len() < 4 {
        return;
    }
    let which = data[0];
    let sel = u16::from_le_bytes([data[1], data[2]]);
    let flags = data[3];
    let payload = &data[4..data.len().min(4 + CANFD_MAX_LEN)];
    let (db, shipped) = if which & 1 == 0 {
        (&*SRX, true)
    } else {
        (&*MOTOROLA, false)
    };
    // Mostly ids of the DBC (so that decoding is reached), sometimes any id.
    let (id, extended) = if flags & 0x80 == 0 && !db.messages().is_empty() {
        let m = &db.messages()[sel as usize % db.messages().len()];
        (m.id, m.extended)
    } else {
        let ext = flags & 1 == 1;
        let id = u32::from_le_bytes([data[1], data[2], flags & 0x1f, 0]);
        (if ext { id } else { id & 0x7ff }, ext)
    };
    let frame = match if extended {
        Frame::new_extended(id, payload)
    } else {
        Frame::new(id, payload)
    } {
        Ok(f) => f,
        Err(_) => match Frame::new_fd(id, extended, 0, payload) {
            Ok(f) => f,
            Err(_) => return,
        },
    };
    let d = match db.decode(&frame) {
        Ok(Lookup::Known(d)) => d,
        Ok(Lookup::Unknown) => {
            assert!(db.message(id, extended).is_none());
            return;
        }
        Err(e) => {
            let m = db.message(id, extended).expect("only a known id has a wrong length");
            assert!(frame.len() < m.size, "only a shorter frame is refused: {e}");
            return;
        }
    };
    // A longer frame decodes from the message's bytes.
    assert_eq!(d.data, &frame.data()[..d.message.size]);
    let exact = frame.len() == d.message.size;
    let typed = if shipped && exact {
        messages::decode_frame(&frame).ok()
    } else {
        None
    };
    if shipped && exact {
        assert!(
            typed.is_some(),
            "the run-time decoder knows {id:#x}, the typed one does not"
        );
    }
    for v in d.signals() {
        let s = &v.def.spec;
        assert!(
            s.len == 64 || v.raw >> s.len == 0,
            "{}: raw beyond its bits",
            v.def.name
        );
        let phys = s.raw_to_physical(v.raw);
        assert!(phys.to_bits() == v.value.to_bits() || (phys.is_nan() && v.value.is_nan()));
        if let Some(label) = v.label {
            assert_eq!(v.def.label(s.raw_to_i64(v.raw)), Some(label));
        }
        if shipped && exact {
            // The typed decoder reads the same raw bits with the same layout.
            let typed = typed.as_ref().expect("checked above");
            let m = typed_spec(typed, &v.def.name).expect("every DBC signal is in the typed message");
            assert_eq!(m, *s, "{}: typed and run-time layouts differ", v.def.name);
            let mut word = [0u8; 8];
            word[..typed.payload().len()].copy_from_slice(typed.payload());
            assert_eq!(
                m.extract8(&word),
                v.raw,
                "{}: typed and run-time raw values differ",
                v.def.name
            );
            // Our protocol's scalings are exact enough that a decoded value
            // encodes to the raw value it came from.
            if let Ok(raw) = s.physical_to_raw(v.value) {
                assert_eq!(raw, v.raw, "{}: {} encodes to another raw value", v.def.name, v.value);
            }
        }
    }
}

fn typed_spec(m: &messages::Message, signal: &str) -> Option<srx_driver::codec::SignalSpec> {
    use messages::Message as M;
    let signals: &[(&str, srx_driver::codec::SignalSpec)] = match m {
        M::ControllerCmd(_) => &messages::ControllerCmd::SIGNALS,
        M::Sync(_) => &messages::Sync::SIGNALS,
        M::TorqueCmd(_) => &messages::TorqueCmd::SIGNALS,
        M::JointState(_) => &messages::JointState::SIGNALS,
        M::JointVelocity(_) => &messages::JointVelocity::SIGNALS,
        M::ForceSensor(_) => &messages::ForceSensor::SIGNALS,
        M::PsdCamera(_) => &messages::PsdCamera::SIGNALS,
        M::EcuStatus(_) => &messages::EcuStatus::SIGNALS,
    };
    signals.iter().find(|(n, _)| *n == signal).map(|(_, s)| *s)
}
