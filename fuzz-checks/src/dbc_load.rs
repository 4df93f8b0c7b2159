//! The `dbc_load` fuzz target's checks (fuzz/fuzz_targets/dbc_load.rs): see [`dbc_load`].

use crate::check_error_text;
use srx_driver::dbc::{Database, Lookup, Multiplex};
use srx_driver::frame::{CANFD_MAX_LEN, EFF_MAX_ID, SFF_MAX_ID};

/// The DBC loader (`Database::parse`, on can-dbc) on arbitrary text, then the
/// run-time decoder on the database it loaded. Asserts: an error names a
/// line and column inside the text and is one printable line; a loaded
/// database is what the decoder relies on (every signal lies inside its
/// message, ids fit their format and are unique, lookups find each message);
/// decoding the tail of the input as each message's payload keeps raw values
/// inside their bits, and putting a raw value back leaves the payload as it was.
pub fn dbc_load(data: &[u8]) {
    // The DBC text, then (after a NUL) payload bytes for the decoder.
    let (text, payload) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let text = String::from_utf8_lossy(text);
    let db = match Database::parse(&text) {
        Ok(db) => db,
        Err(e) => {
            check_error_text(&e);
            let (line, column) = e.line_col().expect("a parse error has a place");
            let lines = text.split('\n').count();
            assert!(line >= 1 && line <= lines + 1, "line {line} of {lines}: {e}");
            assert!(column >= 1, "column {column}: {e}");
            return;
        }
    };
    let mut buf = [0u8; CANFD_MAX_LEN];
    let n = payload.len().min(CANFD_MAX_LEN);
    buf[..n].copy_from_slice(&payload[..n]);
    for m in db.messages() {
        assert!(
            m.id <= if m.extended { EFF_MAX_ID } else { SFF_MAX_ID },
            "{}: id {:#x}",
            m.name,
            m.id
        );
        assert!(m.size <= CANFD_MAX_LEN, "{}: size {}", m.name, m.size);
        let found = db
            .message(m.id, m.extended)
            .expect("a loaded message is found by its id");
        assert_eq!(found.name, m.name);
        if let Some(i) = m.multiplexor {
            assert_eq!(m.signals[i].multiplex, Multiplex::Multiplexor);
        }
        for s in &m.signals {
            s.spec
                .check_layout(m.size)
                .expect("a loaded signal lies inside its message");
        }
        let data = &buf[..m.size];
        let Ok(Lookup::Known(d)) = db.decode_data(m.id, m.extended, data) else {
            panic!("{}: its own length does not decode", m.name);
        };
        for v in d.signals() {
            let len = v.def.spec.len;
            assert!(
                len == 64 || v.raw >> len == 0,
                "{}.{}: raw {:#x} beyond {len} bits",
                m.name,
                v.def.name,
                v.raw
            );
            let mut back = data.to_vec();
            v.def.spec.insert(&mut back, v.raw);
            assert_eq!(
                back, data,
                "{}.{}: inserting the raw value read changed the payload",
                m.name, v.def.name
            );
        }
    }
}
