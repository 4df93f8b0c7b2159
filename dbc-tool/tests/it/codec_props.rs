//! The signal codec against an independent bit-by-bit reference of the DBC
//! bit numbering, on every signal of a small test DBC with Motorola, float,
//! 64-bit, extended-id and CAN FD signals (`tests/data/motorola_float.dbc`),
//! and on random specs.

use proptest::prelude::*;
use srx_dbc::{Database, Lookup};
use srx_protocol::codec::{ByteOrder, SignalSpec, ValueType};
use srx_protocol::frame::Frame;

fn test_db() -> Database {
    Database::from_file(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/motorola_float.dbc")).unwrap()
}

/// The payload bit positions (byte * 8 + bit, bit 0 = LSB) of a signal, from its
/// LSB to its MSB, walked one bit at a time the way the DBC format defines them.
fn reference_bits(spec: &SignalSpec) -> Vec<usize> {
    let len = spec.len as usize;
    let start = spec.start_bit as usize;
    match spec.order {
        ByteOrder::LittleEndian => (0..len).map(|i| start + i).collect(),
        ByteOrder::BigEndian => {
            // Start bit is the MSB; moving towards the LSB goes down within a
            // byte, then to bit 7 of the next byte.
            let mut msb_first = Vec::with_capacity(len);
            let mut pos = start;
            for _ in 0..len {
                msb_first.push(pos);
                pos = if pos % 8 == 0 { pos + 15 } else { pos - 1 };
            }
            msb_first.reverse();
            msb_first
        }
    }
}

fn reference_extract(spec: &SignalSpec, data: &[u8]) -> u64 {
    reference_bits(spec)
        .iter()
        .enumerate()
        .map(|(i, &p)| (((data[p / 8] >> (p % 8)) & 1) as u64) << i)
        .sum()
}

fn reference_insert(spec: &SignalSpec, data: &mut [u8], raw: u64) {
    for (i, &p) in reference_bits(spec).iter().enumerate() {
        let bit = (raw >> i) & 1;
        data[p / 8] = (data[p / 8] & !(1 << (p % 8))) | ((bit as u8) << (p % 8));
    }
}

#[test]
fn known_motorola_layouts() {
    let db = test_db();
    let m = db.message_by_name("MotoMix").unwrap();
    let m12 = m.signal("M12").unwrap().spec;
    let mut d = [0u8; 8];
    m12.insert(&mut d, 0xABC);
    assert_eq!(d, [0xAB, 0xC0, 0, 0, 0, 0, 0, 0]);
    let tail = m.signal("MTail").unwrap().spec;
    let mut d = [0u8; 8];
    tail.insert(&mut d, 0x1234);
    // MSB at byte 5 bit 3: byte 5 low nibble, byte 6, byte 7 high nibble.
    assert_eq!(d, [0, 0, 0, 0, 0, 0x01, 0x23, 0x40]);
    let m64 = db.message_by_name("Moto64").unwrap().signal("M64").unwrap().spec;
    let mut d = [0u8; 8];
    m64.insert(&mut d, 0x0102_0304_0506_0708);
    assert_eq!(d, [1, 2, 3, 4, 5, 6, 7, 8]);
    assert_eq!(m64.extract(&d), 0x0102_0304_0506_0708);
}

#[test]
fn float_signals() {
    let db = test_db();
    let f = db.message_by_name("Floats").unwrap();
    let mut d = [0u8; 8];
    f.signal("F32Intel").unwrap().spec.encode(&mut d, 1.5).unwrap();
    assert_eq!(&d[..4], &1.5f32.to_le_bytes());
    let moto = f.signal("F32Moto").unwrap().spec;
    moto.encode(&mut d, 7.0).unwrap(); // raw = (7 - 1) / 2 = 3.0f32
    assert_eq!(&d[4..], &3.0f32.to_be_bytes());
    assert_eq!(moto.decode(&d), 7.0);
    assert!(moto.encode(&mut d, 1000.5).is_err());
    let f64s = db.message_by_name("Double").unwrap().signal("F64").unwrap().spec;
    f64s.encode(&mut d, -2.0e-300).unwrap();
    assert_eq!(d, (-2.0e-300f64).to_le_bytes());
    assert_eq!(f64s.decode(&d), -2.0e-300);
    assert!(f64s.encode(&mut d, f64::INFINITY).is_err());
}

#[test]
fn runtime_decode_unknown_and_wrong_length() {
    let db = test_db();
    let f = Frame::new_extended(1024, &[0; 8]).unwrap();
    assert!(matches!(db.decode(&f), Ok(Lookup::Known(d)) if d.name() == "ExtendedMoto"));
    // The same id as a standard frame is not that message.
    let f = Frame::new(1024, &[0; 8]).unwrap();
    assert!(matches!(db.decode(&f), Ok(Lookup::Unknown)));
    let f = Frame::new(256, &[0; 7]).unwrap();
    assert!(db.decode(&f).is_err());
    let f = Frame::new_fd(1200, false, 0, &[0; 16]).unwrap();
    let Ok(Lookup::Known(d)) = db.decode(&f) else { panic!() };
    assert_eq!(d.signals().count(), 2);
    let ext = db.message_by_name("ExtendedMoto").unwrap();
    assert_eq!(ext.cycle_time_ms, Some(20));
    let labels: Vec<_> = ext
        .signal("State")
        .unwrap()
        .values
        .iter()
        .map(|(v, l)| (*v, l.as_str()))
        .collect();
    assert_eq!(labels, [(0, "Off"), (1, "Idle"), (2, "Run"), (7, "Error")]);
}

fn all_specs() -> Vec<(String, usize, SignalSpec)> {
    let db = test_db();
    db.messages()
        .iter()
        .flat_map(|m| {
            m.signals
                .iter()
                .map(move |s| (format!("{}.{}", m.name, s.name), m.size, s.spec))
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Every signal of the test DBC: extract/insert agree with the bit-by-bit
    /// reference, and insert leaves every other bit alone.
    #[test]
    fn test_dbc_signals_match_reference(payload in proptest::collection::vec(any::<u8>(), 16), raw in any::<u64>()) {
        for (name, size, spec) in all_specs() {
            let data = &payload[..size];
            prop_assert_eq!(spec.extract(data), reference_extract(&spec, data), "{}", name);
            let mut a = data.to_vec();
            let mut b = data.to_vec();
            spec.insert(&mut a, raw);
            reference_insert(&spec, &mut b, raw);
            prop_assert_eq!(&a, &b, "{}", name);
            // Decode then encode gives back the same bits.
            let mut c = data.to_vec();
            spec.insert(&mut c, spec.extract(data));
            prop_assert_eq!(&c[..], data, "{}", name);
        }
    }

    /// Every integer signal of the test DBC: an in-range value encodes and decodes
    /// back within half a resolution step; beyond the range is an error and
    /// leaves the payload unchanged.
    #[test]
    fn test_dbc_values_round_trip(u in 0.0f64..=1.0, beyond in 1.01f64..100.0, payload in proptest::collection::vec(any::<u8>(), 16)) {
        for (name, size, spec) in all_specs() {
            let mut d = payload[..size].to_vec();
            let (lo, hi) = if spec.has_range() { (spec.min, spec.max) } else { (-1.0e6, 1.0e6) };
            let v = lo + u * (hi - lo);
            match spec.value_type {
                ValueType::Float32 => {
                    spec.encode(&mut d, v).unwrap();
                    let back = spec.decode(&d);
                    prop_assert!((back - v).abs() <= v.abs() * 1e-6 * spec.factor.abs() + 1e-6, "{} {} {}", name, v, back);
                }
                ValueType::Float64 => {
                    spec.encode(&mut d, v).unwrap();
                    prop_assert_eq!(spec.decode(&d), v, "{}", name);
                }
                _ => {
                    if !spec.has_range() { continue; }
                    spec.encode(&mut d, v).unwrap();
                    let back = spec.decode(&d);
                    prop_assert!((back - v).abs() <= spec.factor.abs() / 2.0 + 1e-9, "{} {} {}", name, v, back);
                }
            }
            if spec.has_range() {
                let before = d.clone();
                let step = spec.factor.abs();
                prop_assert!(spec.encode(&mut d, hi + beyond * step).is_err(), "{}", name);
                prop_assert!(spec.encode(&mut d, lo - beyond * step).is_err(), "{}", name);
                prop_assert_eq!(&d, &before);
            }
        }
    }

    /// Random specs (any start, length, order) against the reference.
    #[test]
    fn random_specs_match_reference(
        start in 0u16..64, len in 1u8..=64, moto in any::<bool>(), signed in any::<bool>(),
        payload in any::<[u8; 8]>(), raw in any::<u64>(),
    ) {
        let spec = SignalSpec {
            start_bit: start,
            len,
            order: if moto { ByteOrder::BigEndian } else { ByteOrder::LittleEndian },
            value_type: if signed { ValueType::Signed } else { ValueType::Unsigned },
            factor: 1.0, offset: 0.0, min: 0.0, max: 0.0,
        };
        prop_assume!(spec.check_layout(8).is_ok());
        prop_assert_eq!(spec.extract(&payload), reference_extract(&spec, &payload));
        let mut a = payload;
        let mut b = payload;
        spec.insert(&mut a, raw);
        reference_insert(&spec, &mut b, raw);
        prop_assert_eq!(a, b);
        // Sign extension.
        let r = spec.extract(&a);
        let v = spec.raw_to_i64(r);
        if signed && len < 64 {
            let half = 1i64 << (len - 1);
            prop_assert!(v >= -half && v < half);
            prop_assert_eq!(spec.int_to_raw(v as i128).unwrap(), r);
        }
    }
}

#[test]
fn layout_checker_agrees_with_reference() {
    // check_layout accepts exactly the specs whose reference bits stay inside the payload.
    for start in 0u16..64 {
        for len in 1u8..=64 {
            for order in [ByteOrder::LittleEndian, ByteOrder::BigEndian] {
                let spec = SignalSpec {
                    start_bit: start,
                    len,
                    order,
                    value_type: ValueType::Unsigned,
                    factor: 1.0,
                    offset: 0.0,
                    min: 0.0,
                    max: 0.0,
                };
                let inside = {
                    // Walk without overflowing the payload.
                    let mut ok = true;
                    let mut pos = start as usize;
                    for i in 0..len as usize {
                        if pos >= 64 {
                            ok = false;
                            break;
                        }
                        if i + 1 < len as usize {
                            pos = match order {
                                ByteOrder::LittleEndian => pos + 1,
                                ByteOrder::BigEndian => {
                                    if pos % 8 == 0 {
                                        pos + 15
                                    } else {
                                        pos - 1
                                    }
                                }
                            };
                        }
                    }
                    ok
                };
                assert_eq!(spec.check_layout(8).is_ok(), inside, "{start}|{len} {order:?}");
            }
        }
    }
}
