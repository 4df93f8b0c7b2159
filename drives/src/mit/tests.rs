//! MIT-mode codec tests: the byte layout against the manual's table written
//! out byte by byte, round trips within the quantisation bound, saturation,
//! the special frames and the typed errors.

use super::scale::{step, to_float, to_uint};
use super::*;
use proptest::prelude::*;
extern crate std;
use std::string::ToString;
use std::vec;

const L: Limits = AK80_9.limits;

/// The command packed byte by byte as the manual's table lays it out
/// (independent of the 64-bit-word packing the codec uses).
fn pack_by_table(p: u16, v: u16, kp: u16, kd: u16, t: u16) -> [u8; 8] {
    [
        (p >> 8) as u8,
        (p & 0xFF) as u8,
        (v >> 4) as u8,
        (((v & 0xF) << 4) | (kp >> 8)) as u8,
        (kp & 0xFF) as u8,
        (kd >> 4) as u8,
        (((kd & 0xF) << 4) | (t >> 8)) as u8,
        (t & 0xFF) as u8,
    ]
}

/// Slack for f32 arithmetic on top of the half-step bound.
const EPS: f32 = 1e-5;

#[test]
fn the_special_frames_are_seven_ff_and_their_code() {
    assert_eq!(
        Special::EnterMotorMode.data(),
        [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFC]
    );
    assert_eq!(Special::ExitMotorMode.data()[7], 0xFD);
    assert_eq!(Special::SetZero.data()[7], 0xFE);
    for s in [Special::EnterMotorMode, Special::ExitMotorMode, Special::SetZero] {
        assert_eq!(Special::from_data(&s.data()), Some(s));
        assert_eq!(decode_command(&s.data(), &L), Ok(MotorFrame::Special(s)));
    }
    // All ones with another last byte is a command, not a special frame.
    let mut d = [0xFF; 8];
    d[7] = 0xFB;
    assert_eq!(Special::from_data(&d), None);
    assert!(matches!(decode_command(&d, &L), Ok(MotorFrame::Command(_))));
    d[7] = 0xFC;
    d[3] = 0xFE;
    assert_eq!(Special::from_data(&d), None);
}

#[test]
fn a_zero_torque_command_packs_as_the_table_says() {
    let data = encode_command(&Command::torque_only(0.0), &L).unwrap();
    // Position 0 of +-12.5 rounds to 32768, velocity and torque 0 to 2048, gains 0 to 0.
    assert_eq!(data, pack_by_table(0x8000, 0x800, 0, 0, 0x800));
    assert_eq!(data, [0x80, 0x00, 0x80, 0x00, 0x00, 0x00, 0x08, 0x00]);
}

#[test]
fn a_torque_only_command_has_exactly_zero_gains_so_the_motor_applies_the_torque_alone() {
    let data = encode_command(&Command::torque_only(3.0), &L).unwrap();
    let MotorFrame::Command(c) = decode_command(&data, &L).unwrap() else {
        panic!("a command")
    };
    assert_eq!((c.kp, c.kd), (0.0, 0.0));
    // Wherever the arm is, the motor applies the same torque: the law's.
    let at_rest = c.applied_torque(0.0, 0.0);
    let moving = c.applied_torque(7.0, -20.0);
    assert_eq!(at_rest, moving);
    assert!((at_rest - 3.0).abs() <= step(L.torque, 12) / 2.0 + EPS);
}

#[test]
fn damping_brakes_against_the_velocity_with_no_torque() {
    let data = encode_command(&Command::damping(2.0), &L).unwrap();
    let MotorFrame::Command(c) = decode_command(&data, &L).unwrap() else {
        panic!("a command")
    };
    assert_eq!(c.kp, 0.0);
    let t = c.applied_torque(1.0, 3.0);
    // -kd v within the quantisation of kd, velocity 0 and torque 0.
    let bound = 3.0 * step(L.kd, 12) / 2.0 + 2.0 * step(L.velocity, 12) / 2.0 + step(L.torque, 12) / 2.0;
    assert!((t - (-6.0)).abs() <= bound + EPS, "{t}");
}

#[test]
fn nan_and_infinity_are_named_not_sent() {
    let mut c = Command::torque_only(1.0);
    c.kd = f32::NAN;
    assert_eq!(encode_command(&c, &L), Err(MitError::NotFinite { field: Field::Kd }));
    let c = Command::torque_only(f32::INFINITY);
    assert_eq!(
        encode_command(&c, &L),
        Err(MitError::NotFinite { field: Field::Torque })
    );
}

#[test]
fn a_command_that_would_read_as_enter_motor_mode_is_refused() {
    // Every field at its top and the torque's last count 0xFFC.
    let top = L.torque.max - 3.0 * step(L.torque, 12);
    let c = Command {
        position: L.position.max,
        velocity: L.velocity.max,
        kp: L.kp.max,
        kd: L.kd.max,
        torque: top,
    };
    assert_eq!(
        encode_command(&c, &L),
        Err(MitError::CollidesWithSpecial {
            special: Special::EnterMotorMode
        })
    );
    // One count less torque is a command again.
    let c = Command {
        torque: top - step(L.torque, 12),
        ..c
    };
    assert!(encode_command(&c, &L).is_ok());
}

#[test]
fn wrong_lengths_are_typed_errors() {
    assert_eq!(decode_command(&[0; 7], &L), Err(MitError::CommandLength { len: 7 }));
    assert_eq!(decode_reply(&[0; 7], &L), Err(MitError::ReplyLength { len: 7 }));
    assert_eq!(decode_reply(&[], &L), Err(MitError::ReplyLength { len: 0 }));
}

#[test]
fn a_cubemars_reply_carries_temperature_and_error_a_cheetah_reply_does_not() {
    let r = Reply {
        motor_id: 2,
        position: 1.0,
        velocity: -2.0,
        torque: 4.0,
        temperature_c: Some(41),
        error: Some(MotorError::OverCurrent),
    };
    let bytes = encode_reply(&r, &L);
    assert_eq!(bytes.len, 8);
    assert_eq!(bytes.data[0], 2);
    assert_eq!(&bytes.data[6..], &[41, 2]);
    let back = decode_reply(bytes.as_slice(), &L).unwrap();
    assert_eq!(back.temperature_c, Some(41));
    assert_eq!(back.error, Some(MotorError::OverCurrent));
    let short = encode_reply(
        &Reply {
            temperature_c: None,
            error: None,
            ..r
        },
        &L,
    );
    assert_eq!(short.len, 6);
    let back = decode_reply(short.as_slice(), &L).unwrap();
    assert_eq!((back.temperature_c, back.error), (None, None));
    assert!((back.position - 1.0).abs() <= step(L.position, 16) / 2.0 + EPS);
}

#[test]
fn the_reply_layout_follows_the_table() {
    // Position raw 0x1234, velocity 0xABC, torque 0x567.
    let data = [7, 0x12, 0x34, 0xAB, 0xC5, 0x67, 30, 0];
    let r = decode_reply(&data, &L).unwrap();
    assert_eq!(r.motor_id, 7);
    assert_eq!(r.position, to_float(0x1234, L.position, 16));
    assert_eq!(r.velocity, to_float(0xABC, L.velocity, 12));
    assert_eq!(r.torque, to_float(0x567, L.torque, 12));
    assert_eq!(encode_reply(&r, &L).data, data);
}

#[test]
fn error_codes_keep_their_number_and_the_manuals_name() {
    for code in 0..=255u8 {
        assert_eq!(MotorError::from_code(code).code(), code);
    }
    assert!(!MotorError::NoFault.is_fault());
    assert!(MotorError::from_code(5).is_fault());
    assert_eq!(MotorError::from_code(1).to_string(), "over temperature fault");
    assert_eq!(MotorError::from_code(9).to_string(), "error code 9 (not in the manual)");
}

#[test]
fn models_are_found_by_name_and_their_limits_are_usable() {
    assert_eq!(model_by_name("ak80-9"), Some(&AK80_9));
    assert_eq!(model_by_name("AK99-1"), None);
    for m in MODELS {
        assert_eq!(m.limits.invalid_field(), None, "{}", m.name);
    }
    let mut bad = L;
    bad.kd = Range::new(5.0, 0.0);
    assert_eq!(bad.invalid_field(), Some("kd"));
}

fn in_range(r: Range) -> impl Strategy<Value = f32> {
    r.min..=r.max
}

proptest! {
    #[test]
    fn a_value_in_range_comes_back_within_half_a_count(x in -1.0f32..=1.0, bits in prop::sample::select(vec![12u32, 16])) {
        for r in [L.position, L.velocity, L.torque, L.kp, L.kd] {
            let v = r.min + (x + 1.0) / 2.0 * (r.max - r.min);
            let back = to_float(to_uint(v, r, bits), r, bits);
            // Half a count, plus f32's own rounding of v and back at their
            // magnitude (kp's 0..500 in 12 bits: 0.061 +/- 3e-5).
            let rounding = 4.0 * f32::EPSILON * v.abs().max(1.0);
            prop_assert!((back - v).abs() <= step(r, bits) / 2.0 + EPS + rounding, "{v} -> {back}");
        }
    }

    #[test]
    fn a_value_out_of_range_saturates_to_the_limit(over in 0.0f32..1e6) {
        for r in [L.position, L.velocity, L.torque, L.kp, L.kd] {
            prop_assert_eq!(to_float(to_uint(r.max + over, r, 12), r, 12), r.max);
            prop_assert_eq!(to_float(to_uint(r.min - over, r, 12), r, 12), r.min);
        }
    }

    #[test]
    fn a_command_round_trips_within_the_quantisation(
        p in in_range(L.position), v in in_range(L.velocity), kp in in_range(L.kp),
        kd in in_range(L.kd), t in in_range(L.torque),
    ) {
        let c = Command { position: p, velocity: v, kp, kd, torque: t };
        let Ok(data) = encode_command(&c, &L) else {
            // Only the all-ones corner is refused.
            prop_assert!(p > L.position.max - 0.01 && t > L.torque.max - 0.1);
            return Ok(());
        };
        let raw = |x, r, bits| to_uint(x, r, bits);
        prop_assert_eq!(data, pack_by_table(raw(p, L.position, 16), raw(v, L.velocity, 12),
            raw(kp, L.kp, 12), raw(kd, L.kd, 12), raw(t, L.torque, 12)));
        let MotorFrame::Command(back) = decode_command(&data, &L).unwrap() else {
            return Err(TestCaseError::fail("a command read as special"));
        };
        prop_assert!((back.position - p).abs() <= step(L.position, 16) / 2.0 + EPS);
        prop_assert!((back.velocity - v).abs() <= step(L.velocity, 12) / 2.0 + EPS);
        prop_assert!((back.kp - kp).abs() <= step(L.kp, 12) / 2.0 + 1e-3);
        prop_assert!((back.kd - kd).abs() <= step(L.kd, 12) / 2.0 + EPS);
        prop_assert!((back.torque - t).abs() <= step(L.torque, 12) / 2.0 + EPS);
    }

    #[test]
    fn a_command_beyond_the_limits_reads_as_the_saturated_command(
        p in -100.0f32..100.0, v in -500.0f32..500.0, t in -100.0f32..100.0, kd in -10.0f32..10.0,
    ) {
        let c = Command { position: p, velocity: v, kp: 0.0, kd, torque: t };
        let data = encode_command(&c, &L).unwrap();
        let MotorFrame::Command(back) = decode_command(&data, &L).unwrap() else {
            return Err(TestCaseError::fail("a command read as special"));
        };
        let s = c.saturated(&L);
        prop_assert!(L.torque.contains(back.torque) && L.position.contains(back.position));
        prop_assert!((back.torque - s.torque).abs() <= step(L.torque, 12) / 2.0 + EPS);
        prop_assert!((back.velocity - s.velocity).abs() <= step(L.velocity, 12) / 2.0 + EPS);
        prop_assert!((back.kd - s.kd).abs() <= step(L.kd, 12) / 2.0 + EPS);
    }

    #[test]
    fn any_eight_bytes_decode_and_re_encode_to_themselves(data in any::<[u8; 8]>()) {
        match decode_command(&data, &L).unwrap() {
            MotorFrame::Special(s) => prop_assert_eq!(s.data(), data),
            MotorFrame::Command(c) => prop_assert_eq!(encode_command(&c, &L).unwrap(), data),
        }
        let r = decode_reply(&data, &L).unwrap();
        prop_assert_eq!(encode_reply(&r, &L).data, data);
    }
}
